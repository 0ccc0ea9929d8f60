"""The Hydra config groups, composed through Hydra's Compose API."""

from __future__ import annotations

import math
from importlib.resources import files

import pytest
from hydra import compose, initialize_config_module
from omegaconf import OmegaConf

import psmkit
from psmkit.runconfig import component, component_list

CONF = files("psmkit_conf")
GROUPS = sorted(p.name for p in CONF.iterdir() if p.is_dir() and not p.name.startswith(("_", ".")))
OPTIONS = [(g, p.name[: -len(".yaml")]) for g in GROUPS for p in sorted(CONF.joinpath(g).iterdir(), key=str) if p.name.endswith(".yaml")]


@pytest.fixture(scope="module")
def composer():
    with initialize_config_module(config_module="psmkit_conf", version_base="1.3"):

        def run(*overrides: str, hydra: bool = False):
            return compose("config", overrides=list(overrides), return_hydra_config=hydra)

        yield run


def plain(cfg):
    return OmegaConf.to_container(cfg, resolve=True)


def test_every_group_of_the_defaults_list_exists():
    assert set(GROUPS) >= {"model", "objectives", "learner", "evaluator", "constraints", "dataset", "robot", "experiment"}


def test_default_config_matches_the_api_defaults(composer):
    config = plain(composer())
    assert config["model"]["name"] == "psm"
    # every option the config sets is the model's own default: the API and the CLI agree
    import inspect

    from psmkit_plugins.psm import PhaseSpaceModel

    defaults = {k: p.default for k, p in inspect.signature(PhaseSpaceModel).parameters.items()}
    options = {k: v for k, v in config["model"].items() if k != "name"}
    assert {"n_cut_points", "order", "stiffness", "damping", "map_timing_targets"} <= set(options)
    assert options == {k: defaults[k] for k in options}
    assert config["objectives"] == psmkit.DEFAULTS["objectives"]
    assert component(config, "learner") == psmkit.DEFAULTS["learner"]
    assert component(config, "evaluator") == psmkit.DEFAULTS["evaluator"]
    assert component(config, "dataset") == psmkit.DEFAULTS["dataset"]
    assert component_list(config, "constraints") == psmkit.DEFAULTS["constraints"] == []
    assert config["dataset"]["name"] == "synthetic"
    assert config["robot"]["name"] == "arm4"
    assert config["experiment"]["name"] == "default"
    assert config["experiment"]["exercises"] is None  # every exercise the dataset offers
    assert (config["model_path"], config["demo_index"]) == (None, 0)


@pytest.mark.parametrize(("group", "option"), OPTIONS, ids=[f"{g}={o}" for g, o in OPTIONS])
def test_every_group_option_composes_and_names_a_plugin(composer, group, option):
    config = plain(composer(f"{group}={option}"))
    if group == "experiment":
        assert config["experiment"]["name"] == option
        return
    entries = component_list(config, group)  # refuses _target_ and entries without a name
    if group in ("objectives", "constraints"):
        assert isinstance(config[group], list)
    else:
        assert len(entries) == 1 and entries[0]["name"] == option


def test_no_config_file_uses_target():
    for path in (p for g in GROUPS for p in CONF.joinpath(g).iterdir()):
        if path.name.endswith(".yaml"):
            assert "_target_" not in path.read_text(), path.name


def test_objective_presets(composer):
    paper = plain(composer("objectives=paper"))["objectives"]
    assert [(o["name"], o["desired"]) for o in paper] == [
        ("effort", "zero"),
        ("kinetic_energy", "zero"),
        ("discomfort", [0.0, 0.0, 0.0, math.pi / 2]),
        ("direction", "zero"),
        ("curvature", "zero"),
    ]
    shape = plain(composer("objectives=shape_only"))["objectives"]
    assert shape == [{"name": n, "desired": "expert"} for n in ("discomfort", "direction", "curvature")]


def test_objectives_can_be_edited_from_the_command_line(composer):
    config = plain(composer("objectives=shape_only", "objectives.0.desired=zero"))
    assert config["objectives"][0] == {"name": "discomfort", "desired": "zero"}


def test_model_override_to_a_baseline(composer):
    config = plain(composer("model=dmp", "evaluator=dtw"))
    assert config["model"]["name"] == "dmp"
    assert config["evaluator"]["name"] == "dtw"
    assert config["objectives"] == psmkit.DEFAULTS["objectives"]  # ignored by models without objectives


def test_constraints(composer):
    limit = plain(composer("constraints=phase_velocity_limit"))["constraints"]
    assert limit == [{"name": "phase_velocity_limit", "v_max": math.sqrt(2)}]
    for robot in ("arm4", "ur5", "panda"):
        config = plain(composer("constraints=robot_limits", f"robot={robot}"))
        [entry] = config["constraints"]
        assert entry["robot"] == config["robot"] and entry["robot"]["name"] == robot
        assert {k: entry[k] for k in ("position", "velocity", "acceleration", "torque")} == dict.fromkeys(
            ("position", "velocity", "acceleration", "torque"), True
        )
        assert sorted(entry["robot"]["joint_map"]) == sorted(
            ("shoulder_abduction", "shoulder_flexion", "shoulder_int_rotation", "elbow_flexion")
        )


def test_experiment_presets(composer):
    quick = plain(composer("experiment=quick"))["experiment"]
    assert quick["exercises"] == ["lateral_raise"]
    assert (quick["negative_label"], quick["positive_label"]) == ("correct", "erroneous")
    config = plain(composer("experiment=quick", "experiment.exercises=[scaption]"))
    assert config["experiment"]["exercises"] == ["scaption"]


def test_run_and_sweep_directories_are_set_in_one_place(composer):
    hydra = composer(hydra=True).hydra
    assert OmegaConf.to_container(hydra.run)["dir"] == "outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}"
    sweep = OmegaConf.to_container(hydra.sweep)
    assert sweep == {"dir": "multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}", "subdir": "${hydra.job.num}"}
    assert hydra.job.chdir is False


def test_unknown_keys_are_refused(composer):
    from hydra.errors import ConfigCompositionException

    with pytest.raises(ConfigCompositionException, match="n_cut"):
        composer("model.n_cut=5")


def test_every_option_of_a_configured_plugin_is_a_key_of_its_config_file():
    """So that a documented override ``group.option=value`` works as written and ``--cfg job`` shows it."""
    import inspect
    from importlib import resources

    import yaml

    registry = psmkit.load_registry()
    root = resources.files("psmkit_conf")
    checked = 0
    for group, kind in (("model", "model"), ("evaluator", "evaluator"), ("learner", "learner"), ("dataset", "dataset")):
        for path in sorted(root.joinpath(group).iterdir()):
            if not path.name.endswith(".yaml"):
                continue
            config = yaml.safe_load(path.read_text())
            parameters = inspect.signature(registry.get(kind, config["name"]).__init__).parameters
            options = [p for p, v in parameters.items() if p != "self" and v.kind is inspect.Parameter.KEYWORD_ONLY or
                       (p != "self" and v.kind is inspect.Parameter.POSITIONAL_OR_KEYWORD)]
            assert [o for o in options if o not in config] == [], f"{group}/{path.name} lacks keys"
            assert [k for k in config if k != "name" and k not in options] == [], f"{group}/{path.name} has unknown keys"
            checked += 1
    assert checked >= 12
