"""Fuzz: Hydra overrides, through the guard, to plugins built from the composed config.

Each case picks a config group option (possibly one that does not exist)
and up to three value overrides from psmkit's keys, Hydra's own (callbacks,
logging, env_set, launcher) and made-up ones, with values of every kind
(numbers, text, lists, mappings, interpolations, ``_target_`` mappings).
The config is composed by Hydra (through psmkit's guarded loader: one
composition per group option, cached, since each costs 0.2 s), the value
overrides are parsed and applied as Hydra applies them, the result is
checked by the guard, resolved, and every component is built from it with
its options (no training: the options are what is fuzzed).

Accepted ends: success, a psmkit error (the guard's refusal included), or
Hydra's own error for an override it cannot parse or apply (which the CLI
prints in one line, as for any Hydra app).
"""

from __future__ import annotations

import copy

from conftest import run_case
from hydra import compose, initialize_config_module
from hydra._internal.config_loader_impl import ConfigLoaderImpl
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.errors import HydraException
from hypothesis import given
from hypothesis import strategies as st
from mutations import odd_text
from omegaconf import open_dict

import psmkit
from psmkit.hydra_guard import check_config, guarded, resolved
from psmkit.options import create_component
from psmkit.runconfig import component, component_list, dataset_spec

REGISTRY = psmkit.load_registry(autoload=False)
PARSER = OverridesParser.create()
_COMPOSED: dict[str, object] = {}

GROUPS = {
    "model": ["psm", "dmp", "gmm", "nope"],
    "objectives": ["table1", "paper", "shape_only"],
    "learner": ["consistency", "uniform", "reference", "cutting_plane", "trajectory_matching"],
    "evaluator": ["psm_penalty", "dtw", "gmm_likelihood"],
    "constraints": ["none", "phase_velocity_limit", "robot_limits"],
    "dataset": ["synthetic", "files", "uiprmd", "c3d"],
    "experiment": ["default", "quick", "sweep"],
}
KEYS = [
    "model.n_cut_points", "model.order", "model.stiffness", "model.n_basis", "model.n_components",
    "model.name", "+model.unknown", "evaluator.window", "evaluator.name", "+evaluator.extra",
    "constraints", "constraints.0.v_max", "+constraints.0.vmax", "objectives.0.desired",
    "objectives.1.name", "objectives", "learner.name", "dataset.exercise", "dataset.seed",
    "dataset.path", "dataset.strict", "+dataset.units", "demo_index", "model_path", "robot",
    "+hydra.callbacks.x._target_", "+hydra.job.env_set.LD_PRELOAD", "+hydra.job.env_set.OMP_NUM_THREADS",
    "hydra.job_logging.handlers.console.class", "+hydra.job_logging.formatters.f.()",
    "+hydra.launcher.setup", "+model.nested._target_", "~model", "~evaluator", "+x", "experiment.name",
]
VALUES = st.one_of(
    odd_text.map(lambda text: text.replace("\n", " ")),
    st.sampled_from([
        "1", "0", "-3", "2.5", "1e9", "null", "true", "[]", "[1,2]", "{}", "{a: 1}", "fast",
        "${oc.env:HOME}", "${oc.env:PSMKIT_NOPE}", "${model}", "${nope}", "os.system",
        "{_target_: os.makedirs, name: /tmp/x}", "'${oc.create:{_target_: os.system}}'",
        "[{name: phase_velocity_limit, v_max: fast}]", "[{name: effort, desired: zero}]",
        "lateral_raise", "scaption", "ext://os.environ",
    ]),
)


def composed(group: str | None, option: str | None):
    key = f"{group}={option}" if group else ""
    if key not in _COMPOSED:
        with guarded(), initialize_config_module(config_module="psmkit_conf", version_base="1.3"):
            try:
                _COMPOSED[key] = compose("config", overrides=[key] if key else [], return_hydra_config=True)
            except (HydraException, psmkit.PsmkitError) as error:
                _COMPOSED[key] = error
    return _COMPOSED[key]


def build(config: dict) -> None:
    """Every component of a composed config, as the CLI's commands build them."""
    for kind, key in (("model", "model"), ("learner", "learner"), ("evaluator", "evaluator")):
        if key in config:
            spec = component(config, key)
            if spec is not None:
                create_component(REGISTRY, kind, spec.pop("name"), spec)
    for kind, key in (("objective", "objectives"), ("constraint", "constraints")):
        for spec in component_list(config, key):
            create_component(REGISTRY, kind, spec.pop("name"), spec)
    name, options = dataset_spec(config)  # building a dataset checks its options, reads nothing
    create_component(REGISTRY, "dataset", name, options)


@st.composite
def overrides(draw: st.DrawFn) -> tuple[str | None, str | None, list[str]]:
    group = draw(st.none() | st.sampled_from(sorted(GROUPS)))
    option = draw(st.sampled_from(GROUPS[group])) if group else None
    values = [f"{draw(st.sampled_from(KEYS))}={draw(VALUES)}" for _ in range(draw(st.integers(0, 3)))]
    return group, option, values


@given(case=overrides())
def test_overrides_compose_and_build_or_raise_a_clear_error(case):
    group, option, values = case

    def run():
        base = composed(group, option)
        if isinstance(base, Exception):  # e.g. a group option that does not exist
            raise base
        config = copy.deepcopy(base)
        parsed = PARSER.parse_overrides(values)
        with open_dict(config):
            ConfigLoaderImpl._apply_overrides_to_config(parsed, config)
        check_config(config, f"composed with the overrides {values}")
        with open_dict(config):
            del config["hydra"]
        build(resolved(config))

    # Hydra's own errors (an override it cannot parse or apply) are one-line usage errors in the CLI
    run_case("hydra overrides", run, accepted=(HydraException,))
