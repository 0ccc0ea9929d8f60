"""Composed configs to API calls, without Hydra.

The CLI composes a config with Hydra and hands it here as a plain dict
(``OmegaConf.to_container(cfg, resolve=True)``); a pipeline that builds the
same dict by hand, or reads it from JSON, gets the same runs. The keys are
those of ``conf/config.yaml``::

    {
        "model": {"name": "psm", "n_cut_points": 6, ...},
        "objectives": [{"name": "effort", "desired": "expert"}, ...],
        "learner": {"name": "consistency"},
        "evaluator": {"name": "psm_penalty"},
        "constraints": [{"name": "phase_velocity_limit", "v_max": 1.414}],
        "dataset": {"name": "synthetic", "exercise": "lateral_raise", ...},
        "model_path": None,
        "demo_index": 0,
    }

Every component is a registered plugin's name plus its options; a
``_target_`` key (a Python import path) is refused, so a config file can
never make psmkit run an arbitrary callable.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from psmkit.api import TrainedModel, evaluate, load_dataset, load_model, reproduce, train
from psmkit.demonstration import Demonstration, Trajectory
from psmkit.errors import ConfigError
from psmkit.interfaces import Evaluation
from psmkit.registry import Registry

__all__ = [
    "component",
    "component_list",
    "dataset_spec",
    "load_dataset_from_config",
    "train_from_config",
    "load_model_from_config",
    "evaluate_from_config",
    "reproduce_from_config",
    "dataset_for_model",
]


def component(config: Mapping[str, Any], key: str) -> dict[str, Any] | None:
    """The component at ``config[key]`` as ``{"name": ..., **options}``, or None if null.

    Raises
    ------
    ConfigError
        If the entry is not a mapping with a ``name``, or uses ``_target_``.
    """
    if key not in config:
        raise ConfigError(f"the config has no {key!r} entry; keys are {sorted(config)}")
    return _checked(config[key], key)


def component_list(config: Mapping[str, Any], key: str) -> list[dict[str, Any]]:
    """The components at ``config[key]`` (a list, a single mapping, or null) as a list."""
    value = config.get(key)
    if value is None:
        return []
    if isinstance(value, Mapping):
        value = [value]
    if isinstance(value, str) or not isinstance(value, Sequence):
        raise ConfigError(f"config entry {key!r} must be a list of {{name: ...}} mappings, got {value!r}")
    checked = [_checked(item, f"{key}[{index}]") for index, item in enumerate(value)]
    return [item for item in checked if item is not None]


def _checked(value: Any, where: str) -> dict[str, Any] | None:
    if value is None:
        return None
    if isinstance(value, str):
        return {"name": value}
    if not isinstance(value, Mapping):
        raise ConfigError(f"config entry {where!r} must be a mapping with a 'name', got {value!r}")
    if "_target_" in value:
        raise ConfigError(
            f"config entry {where!r} uses _target_ ({value['_target_']!r}); psmkit configs name a "
            "registered plugin with 'name:' instead (see `psmkit plugins`)"
        )
    if not isinstance(value.get("name"), str) or not value["name"]:
        raise ConfigError(
            f"config entry {where!r} needs a 'name' naming a registered plugin, got keys {sorted(value)}"
        )
    return dict(value)


def dataset_spec(config: Mapping[str, Any], **overrides: Any) -> tuple[str, dict[str, Any]]:
    """``(name, options)`` of the configured dataset, with ``overrides`` applied to the options."""
    spec = component(config, "dataset")
    if spec is None:
        raise ConfigError("the config's dataset is null; choose one, e.g. dataset=synthetic")
    name = spec.pop("name")
    spec.update(overrides)
    return name, spec


def load_dataset_from_config(
    config: Mapping[str, Any], *, registry: Registry | None = None, **overrides: Any
) -> list[Demonstration]:
    """The configured dataset's demonstrations (``overrides`` replace dataset options)."""
    name, options = dataset_spec(config, **overrides)
    return load_dataset(name, registry=registry, **options)


def train_from_config(
    config: Mapping[str, Any],
    demos: Sequence[Demonstration],
    *,
    registry: Registry | None = None,
    fallback_evaluator: bool = False,
) -> TrainedModel:
    """:func:`psmkit.train` with the configured model, objectives, learner and evaluator.

    The dataset's resolved settings (``DemonstrationSet.settings``) are kept
    in the trained model's config, so a saved model records what it was trained on.
    With ``fallback_evaluator`` (the user did not choose the evaluator) a
    configured evaluator that cannot grade the model gives way to the model's
    own default evaluator.
    """
    model = component(config, "model")
    if model is None:
        raise ConfigError("the config's model is null; choose one, e.g. model=psm")
    objectives = component_list(config, "objectives") if "objectives" in config else None
    trained = train(
        demos,
        model,
        objectives=objectives,
        learner=component(config, "learner") if "learner" in config else None,
        evaluator=component(config, "evaluator") if "evaluator" in config else None,
        registry=registry,
        fallback_evaluator=fallback_evaluator,
    )
    if "dataset" not in trained.config and config.get("dataset") is not None:
        # demonstrations that did not come from load_dataset: keep at least the configured options
        trained.config["dataset"] = dict(config["dataset"])
    return trained


def load_model_from_config(config: Mapping[str, Any], *, registry: Registry | None = None) -> TrainedModel:
    """The saved model at ``config["model_path"]``."""
    path = config.get("model_path")
    if not path:
        raise ConfigError(
            "no model to use: pass model_path=<directory of a saved model>, e.g. the model/ "
            "folder that `psmkit train` wrote into its run directory"
        )
    return load_model(Path(path), registry=registry)


def evaluate_from_config(
    config: Mapping[str, Any],
    trained: TrainedModel,
    demos: Sequence[Demonstration],
    *,
    use_config_evaluator: bool = False,
    registry: Registry | None = None,
) -> list[Evaluation]:
    """Score ``demos`` with the model's saved evaluator, or with the configured one.

    With ``use_config_evaluator`` the config's evaluator is fitted afresh on
    the demonstrations labelled ``therapist`` among ``demos``.
    """
    if use_config_evaluator or trained.evaluator is None:
        spec = component(config, "evaluator")
        if spec is None:
            raise ConfigError("the model has no saved evaluator and the config's evaluator is null")
        return evaluate(trained, demos, evaluator=spec, registry=registry)
    return evaluate(trained, demos)


def reproduce_from_config(
    config: Mapping[str, Any],
    trained: TrainedModel,
    demos: Sequence[Demonstration],
    *,
    registry: Registry | None = None,
) -> tuple[Trajectory, Demonstration]:
    """Reproduce from the first to the last pose of ``demos[config["demo_index"]]``.

    Returns the trajectory and the demonstration it started from. The
    configured ``constraints`` apply.
    """
    index = config.get("demo_index", 0)
    if not isinstance(index, int) or not -len(demos) <= index < len(demos):
        raise ConfigError(
            f"demo_index={index!r} does not name one of the dataset's {len(demos)} demonstrations "
            f"(0 to {len(demos) - 1})"
        )
    demo = demos[index]
    if demo.joint_names != trained.joint_names:
        raise ConfigError(
            f"demonstration {demo.name!r} has joints {demo.joint_names}, the model "
            f"{trained.joint_names}; choose a dataset with the model's joints"
        )
    trajectory = reproduce(
        trained,
        start=np.asarray(demo.q[0]),
        goal=np.asarray(demo.q[-1]),
        constraints=component_list(config, "constraints"),
        registry=registry,
    )
    return trajectory, demo


def dataset_for_model(
    config: Mapping[str, Any], trained: TrainedModel, overridden: Sequence[str] = ()
) -> tuple[dict[str, Any], str | None]:
    """The config with the dataset a saved model should grade, and a note saying why.

    A model records the dataset settings it was trained on. With no dataset key
    among ``overridden`` (the dotted keys the user set, e.g. ``dataset.people``),
    those recorded settings replace the configured dataset: grading a scaption
    model on the default lateral raise would be silently wrong. With some keys
    overridden on the same dataset, the recorded settings fill the others.
    Switching to another dataset (``dataset=uiprmd``) keeps the configured one.
    The note is None when nothing changed, else one line for the user.
    """
    recorded = trained.config.get("dataset")
    configured = config.get("dataset")
    if not isinstance(recorded, Mapping) or not isinstance(configured, Mapping) or "name" not in recorded:
        return dict(config), None
    keys = {key.lstrip("+~") for key in overridden}
    if "dataset" in keys and configured.get("name") != recorded.get("name"):
        return dict(config), (
            f"the model was trained on dataset {recorded['name']!r}; grading dataset {configured.get('name')!r} as asked"
        )
    chosen = {k.split(".", 1)[1].split(".", 1)[0] for k in keys if k.startswith("dataset.")}
    merged = {**copy.deepcopy(dict(recorded)), **{k: v for k, v in configured.items() if k in chosen}}
    if merged == dict(configured):
        return dict(config), None
    differing = sorted(k for k in set(merged) | set(configured) if merged.get(k) != configured.get(k))
    shown = ", ".join(f"{k}={merged.get(k)!r}" for k in differing if k in merged)
    return {**config, "dataset": merged}, (
        f"using the dataset settings recorded with the model ({shown}); override dataset.<key> to choose others"
    )

