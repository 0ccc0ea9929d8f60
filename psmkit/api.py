"""The Python API: pipelines without Hydra.

The names and defaults match the Hydra configs in ``conf/``::

    demos = psmkit.load_dataset("synthetic", exercise="lateral_raise")
    trained = psmkit.train(demos)                      # psm + table1 + default learner
    result = psmkit.reproduce(trained, start=demos[5].q[0], goal=demos[5].q[-1])
    scores = psmkit.evaluate(trained, demos)           # list of Evaluation
    trained.save("lateral_raise.psm"); psmkit.load_model("lateral_raise.psm")

A component option (``model``, ``learner``, ``evaluator``, each objective and
constraint) is a registered name, a dict ``{"name": ..., **options}``, or an
instance.
"""

from __future__ import annotations

import logging
import os
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from psmkit.demonstration import (
    MAX_PLAUSIBLE_RADIANS,
    Demonstration,
    Trajectory,
    check_demonstration_set,
)
from psmkit.errors import ConfigError, DatasetError, ModelFormatError, PoseError, PsmkitError
from psmkit.interfaces import (
    BasisObjective,
    ConstraintSet,
    Evaluation,
    Evaluator,
    LearnedWeights,
    TrajectoryModel,
    WeightLearner,
    check_constraint_support,
    check_learner_support,
)
from psmkit.model_io import (
    component_arrays,
    read_model_files,
    require_plugin,
    require_plugins,
    write_model_files,
)
from psmkit.options import create_component
from psmkit.registry import Registry, load_registry
from psmkit_conf.defaults import component_defaults

__all__ = [
    "DEFAULTS",
    "DemonstrationSet",
    "TrainedModel",
    "load_dataset",
    "train",
    "evaluate",
    "reproduce",
    "load_model",
    "training_set",
    "split_training",
    "THERAPIST_LABEL",
]

log = logging.getLogger("psmkit")

#: The defaults of the API: the composed default config's components (``conf/config.yaml``).
DEFAULTS: dict[str, Any] = component_defaults()

Component = str | Mapping[str, Any] | Any

#: The label of the demonstrations models and evaluators are trained on.
THERAPIST_LABEL = "therapist"


def _split(spec: Component, kind: str) -> tuple[str, dict[str, Any]]:
    if isinstance(spec, str):
        return spec, {}
    if isinstance(spec, Mapping):
        options = dict(spec)
        if "name" not in options:
            raise ConfigError(f"a {kind} given as a mapping needs a 'name' key, got keys {sorted(options)}")
        return str(options.pop("name")), options
    raise ConfigError(f"a {kind} must be a registered name, a mapping with 'name', or an instance; got {spec!r}")


_BASES = {
    "model": TrajectoryModel,
    "objective": BasisObjective,
    "constraint": ConstraintSet,
    "evaluator": Evaluator,
    "learner": WeightLearner,
}


def _build(registry: Registry, kind: str, spec: Component) -> tuple[Any, dict[str, Any]]:
    """An instance for ``spec`` and the JSON config that rebuilds it.

    An instance given directly resolves other plugins through ``registry`` unless it has one.
    """
    if isinstance(spec, _BASES[kind]):
        if spec.registry is None:
            spec.registry = registry
        # Objective families declare the options that rebuild them (a loaded model restores them).
        options = dict(spec.options) if isinstance(spec, BasisObjective) else {}
        return spec, {"name": spec.name, **options}
    name, options = _split(spec, kind)
    return create_component(registry, kind, name, options), {"name": name, **options}


def split_training(demos: Sequence[Demonstration]) -> tuple[list[Demonstration], list[Demonstration]]:
    """``(training, rest)``: the demonstrations labelled ``therapist`` and the others."""
    training = [d for d in demos if d.label == THERAPIST_LABEL]
    return training, [d for d in demos if d.label != THERAPIST_LABEL]


def training_set(demos: Sequence[Demonstration]) -> list[Demonstration]:
    """The demonstrations to learn from: those labelled ``therapist``, or all if none is."""
    training, _ = split_training(demos)
    return training if training else list(demos)


class DemonstrationSet(list):
    """A list of demonstrations that remembers where it came from.

    ``settings`` are the dataset's resolved options and preprocessing steps
    (stored with every model trained on it); ``dropped`` lists what was not kept.
    """

    def __init__(self, demos: Sequence[Demonstration], settings: dict[str, Any], dropped: Sequence[Any] = ()) -> None:
        super().__init__(demos)
        self.settings = dict(settings)
        self.dropped = list(dropped)


def load_dataset(name: str | None = None, *, registry: Registry | None = None, **options: Any) -> DemonstrationSet:
    """Load a registered dataset; every dropped item is logged and warned about.

    Parameters
    ----------
    name : str
        Dataset plugin (``synthetic``, ``files``, ``uiprmd``, ``c3d``, ...); default: the
        default config's dataset (``DEFAULTS["dataset"]["name"]``).
    **options
        The dataset's options, as in its config file; a path may be given as ``str`` or
        ``os.PathLike`` (``pathlib.Path``).
    """
    registry = registry or load_registry()
    name = name or DEFAULTS["dataset"]["name"]
    # options are recorded with the models trained on the set (JSON): paths as strings
    options = {k: os.fspath(v) if isinstance(v, os.PathLike) else v for k, v in options.items()}
    source = create_component(registry, "dataset", name, options)
    demos = source.load()
    # each reason once, in the log (the console and run.log of a command); one warning for the count
    for item in source.dropped:
        log.info("dataset %s dropped %s: %s", name, item.name, item.reason)
    if source.dropped:
        warnings.warn(
            f"dataset {name!r} dropped {len(source.dropped)} item(s), kept {len(demos)}; "
            "each reason is logged (by a command, to the log file in its run directory) and listed in "
            "DemonstrationSet.dropped",
            stacklevel=2,
        )
    if not demos:
        raise DatasetError(f"dataset {name!r} with options {options} yielded no demonstrations")
    return DemonstrationSet(demos, source.settings(), source.dropped)


@dataclass
class TrainedModel:
    """A fitted trajectory model with its learned weights and default evaluator.

    This is what :func:`train` returns and :func:`load_model` restores.
    """

    model: TrajectoryModel
    weights: LearnedWeights | None = None
    evaluator: Evaluator | None = None
    config: dict[str, Any] = field(default_factory=dict)
    registry: Registry | None = field(default=None, repr=False, compare=False)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Joint names of the model."""
        return self.model.joint_names

    def save(self, path: str | Path) -> Path:
        """Save as plain data (JSON + NPZ) into directory ``path``; return the path."""
        registry = self.registry or load_registry()
        arrays: dict[str, np.ndarray] = {}
        components: dict[str, Any] = {}
        for role, kind, component in (("model", "model", self.model), ("evaluator", "evaluator", self.evaluator)):
            if component is None:
                continue
            data, meta = component.to_data()
            registration = registry.registration(kind, component.name)
            components[role] = {
                "plugin": component.name,
                "distribution": registration.distribution,
                "version": registration.version,
                "meta": meta,
            }
            arrays.update({f"{role}/{key}": value for key, value in data.items()})
        weights = None
        if self.weights is not None:
            weights = {
                "learner": self.weights.learner,
                "basis_names": list(self.weights.basis_names),
                "converged": self.weights.converged,
                "record": self.weights.record,
            }
            arrays["weights/values"] = np.asarray(self.weights.weights, dtype=float)
        from psmkit import __version__

        # every plugin loading needs, with where it came from, so a missing one is named with its distribution
        plugins = [{"kind": kind, "name": c["plugin"], "distribution": c["distribution"], "version": c["version"]}
                   for kind, c in components.items()]
        for spec in self.config.get("objectives") or []:
            name = spec["name"] if isinstance(spec, Mapping) else str(spec)
            registration = registry.registration("objective", name)
            plugins.append({"kind": "objective", "name": name, "distribution": registration.distribution,
                            "version": registration.version})
        metadata = {
            "psmkit_version": __version__, "components": components, "plugins": plugins,
            "weights": weights, "config": self.config,
        }
        return write_model_files(path, metadata, arrays)


def _rebuilt(path: str | Path, role: str, plugin: str, rebuild: Any) -> Any:
    """``rebuild()``, with anything but a psmkit error reported as a malformed model file.

    A plugin's ``from_data`` reads values that a damaged file may hold in any
    shape; whatever it trips over is the file's fault, not a bug to show as a traceback.
    """
    try:
        return rebuild()
    except ModelFormatError as error:
        if str(path) in str(error):
            raise
        raise ModelFormatError(f"{path}: {error}") from error
    except PsmkitError as error:
        raise ModelFormatError(f"{path}: the saved {role} {plugin!r} is invalid: {error}") from error
    except Exception as error:  # noqa: BLE001 - see the docstring
        raise ModelFormatError(
            f"{path}: the saved {role} {plugin!r} could not be rebuilt from model.json and "
            f"arrays.npz ({type(error).__name__}: {error})"
        ) from error


def _saved_weights(path: str | Path, info: dict[str, Any], arrays: dict[str, np.ndarray]) -> LearnedWeights:
    """The learned weights of a model file: finite, nonnegative, one per basis name."""
    names = tuple(info["basis_names"])
    values = arrays.get("weights/values")
    if values is None:
        raise ModelFormatError(f"{path}: model.json lists learned weights but arrays.npz has no 'weights/values'")
    if values.dtype.kind not in "iuf" or values.shape != (len(names),):
        raise ModelFormatError(
            f"{path}: 'weights/values' has dtype {values.dtype} and shape {values.shape}; expected "
            f"{len(names)} real numbers, one per basis name in model.json"
        )
    if np.any(values < 0):
        raise ModelFormatError(
            f"{path}: 'weights/values' holds negative weights ({float(values.min()):.4g}); learned "
            "weights are nonnegative"
        )
    return LearnedWeights(
        weights=values.astype(float),
        basis_names=names,
        learner=info["learner"],
        record=info.get("record", []),
        converged=bool(info.get("converged", True)),
    )


def load_model(path: str | Path, *, registry: Registry | None = None) -> TrainedModel:
    """Load a model saved by :meth:`TrainedModel.save`; executes no stored code.

    Raises
    ------
    ModelFormatError
        For a malformed or newer-format file, a plugin that is not installed,
        learned weights that are not finite, nonnegative and one per basis, or
        a component whose plugin cannot rebuild it from the saved data.
    """
    registry = registry or load_registry()
    metadata, arrays = read_model_files(path)
    require_plugins(registry, metadata.get("plugins") or [], path)
    components = metadata.get("components", {})
    model_info = components.get("model")
    if model_info is None:
        raise ModelFormatError(f"{path}: the file holds no trajectory model")
    model_cls = require_plugin(registry, "model", model_info["plugin"], path)
    model = _rebuilt(
        path, "model", model_info["plugin"],
        lambda: model_cls.from_data(component_arrays(arrays, "model"), model_info.get("meta", {})),
    )
    model.registry = registry
    config = metadata.get("config", {})
    objectives = config.get("objectives") or []
    if objectives and model.characteristic_space() is not None:
        families = []
        for spec in objectives:
            name, options = _split(spec, "objective")
            require_plugin(registry, "objective", name, path)
            families.append(create_component(registry, "objective", name, options))
        _rebuilt(path, "model", model_info["plugin"], lambda: model.restore_objectives(families))
    weights = None
    if metadata.get("weights"):
        weights = _saved_weights(path, metadata["weights"], arrays)
    evaluator = None
    if "evaluator" in components:
        info = components["evaluator"]
        evaluator_cls = require_plugin(registry, "evaluator", info["plugin"], path)
        evaluator = _rebuilt(
            path, "evaluator", info["plugin"],
            lambda: evaluator_cls.from_data(component_arrays(arrays, "evaluator"), info.get("meta", {}), model=model),
        )
        evaluator.registry = registry
    return TrainedModel(model, weights, evaluator, config, registry)


def train(
    demos: Sequence[Demonstration],
    model: Component = DEFAULTS["model"],
    *,
    objectives: Sequence[Component] | None = None,
    learner: Component | None = DEFAULTS["learner"],
    evaluator: Component | None = DEFAULTS["evaluator"],
    registry: Registry | None = None,
    fallback_evaluator: bool | None = None,
    **model_options: Any,
) -> TrainedModel:
    """Fit a model, learn its basis weights and fit its default evaluator.

    Parameters
    ----------
    demos : sequence of Demonstration
        Training demonstrations; those labelled ``therapist`` are used if any are.
    model : name, mapping or instance
        Trajectory model (default ``psm``); ``model_options`` are passed to it.
    objectives : sequence, optional
        Basis-objective families (default: the five of Table I, with expert desired values).
        Ignored by models without a characteristic space.
    learner : name, mapping or instance, optional
        Weight learner (default ``trajectory_matching``: inverse optimal control, the weights that reproduce the training demonstrations best); None keeps the expert-normalised weights.
    evaluator : name, mapping or instance, optional
        Default evaluator fitted on the same demonstrations; None for none.
    fallback_evaluator : bool, optional
        If ``evaluator`` cannot grade this model (``Evaluator.supports_model``),
        fit the model's own ``default_evaluator`` instead and log why; else such a
        pair is a :class:`ConfigError`. Default: True when ``evaluator`` is left at
        its default, False when it is chosen.
    """
    if fallback_evaluator is None:
        fallback_evaluator = evaluator is DEFAULTS["evaluator"]
    registry = registry or load_registry()
    training = training_set(demos)
    check_demonstration_set(training)
    if isinstance(model, str) and model_options:
        model = {"name": model, **model_options}
    elif model_options:
        raise ConfigError("model options can only be given with a model name")
    model_obj, model_cfg = _build(registry, "model", model)
    config: dict[str, Any] = {"model": model_cfg, "training_demonstrations": [d.name for d in training]}
    if isinstance(demos, DemonstrationSet):
        config["dataset"] = demos.settings
    log.info("fitting %s on %d demonstrations", model_obj.name, len(training))
    model_obj.fit(training)
    weights = None
    if model_obj.characteristic_space() is not None:
        specs = DEFAULTS["objectives"] if objectives is None else objectives
        objective_objs = []
        config["objectives"] = []
        for spec in specs:
            obj, cfg = _build(registry, "objective", spec)
            objective_objs.append(obj)
            config["objectives"].append(cfg)
        problem = model_obj.use_objectives(objective_objs, training)
        if learner is not None and problem is not None:
            learner_obj, config["learner"] = _build(registry, "learner", learner)
            check_learner_support(learner_obj, problem, model_obj.name)
            log.info("learning weights with %s", learner_obj.name)
            weights = learner_obj.learn(problem)
            model_obj.set_weights(weights)
    evaluator_obj = None
    if evaluator is not None:
        evaluator_obj, config["evaluator"] = _build(registry, "evaluator", evaluator)
        reason = evaluator_obj.supports_model(model_obj)
        own = model_obj.default_evaluator
        if reason is not None and fallback_evaluator and own and own != evaluator_obj.name:
            log.warning("evaluator %s cannot grade model %s (%s); fitting the model's default evaluator %s",
                        evaluator_obj.name, model_obj.name, reason, own)
            evaluator_obj, config["evaluator"] = _build(registry, "evaluator", own)
            reason = evaluator_obj.supports_model(model_obj)
        if reason is not None:
            raise ConfigError(f"evaluator {evaluator_obj.name!r} cannot grade model {model_obj.name!r}: {reason}")
        evaluator_obj.fit(training, model_obj)
    return TrainedModel(model_obj, weights, evaluator_obj, config, registry)


def evaluate(
    trained: TrainedModel,
    demos: Sequence[Demonstration],
    evaluator: Component | None = None,
    *,
    registry: Registry | None = None,
) -> list[Evaluation]:
    """Score demonstrations with the model's default evaluator, or with ``evaluator``.

    A new ``evaluator`` is fitted on the model's training demonstrations, which
    must then be passed too (labelled ``therapist``) or the evaluator must be
    given already fitted.
    """
    if evaluator is None:
        if trained.evaluator is None:
            raise ConfigError("this model was trained without an evaluator; pass evaluator=...")
        return trained.evaluator.score_many(list(demos))
    registry = registry or trained.registry or load_registry()
    evaluator_obj, _ = _build(registry, "evaluator", evaluator)
    training, _ = split_training(demos)
    if not training:
        raise ConfigError(
            "a new evaluator must be fitted on training demonstrations: include the demonstrations "
            "labelled 'therapist' in demos"
        )
    evaluator_obj.fit(training, trained.model)
    return evaluator_obj.score_many(list(demos))


#: Largest |q| [rad] of a start or goal pose: the bound a Demonstration puts on
#: joint positions. A pose beyond it is in degrees or a mistake; the models
#: would return a solver status (psm) or a trajectory that far away (dmp, gmm).
MAX_POSE_RADIANS = MAX_PLAUSIBLE_RADIANS


def _pose(value: Any, what: str, joints: tuple[str, ...], bound: float | None = MAX_POSE_RADIANS) -> np.ndarray:
    """``value`` as a finite float vector of one entry per joint, within ``bound`` [rad]."""
    try:
        pose = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise PoseError(f"{what} must be a vector of joint values [rad], got {value!r:.80}") from None
    if pose.ndim != 1 or (joints and pose.shape[0] != len(joints)):
        raise PoseError(
            f"{what} has shape {pose.shape}; the model has {len(joints)} joints {joints}, so expected "
            f"shape ({len(joints)},)"
        )
    if not np.all(np.isfinite(pose)):
        raise PoseError(f"{what} holds NaN or infinite values: {pose.tolist()}")
    if bound is not None and np.any(np.abs(pose) > bound):
        worst = int(np.argmax(np.abs(pose)))
        name = joints[worst] if joints else f"joint {worst}"
        raise PoseError(
            f"{what}: {name} = {pose[worst]:.6g} rad, beyond the bound |q| <= {bound:.4g} rad (2*pi) "
            "of a joint position; give poses in radians"
        )
    return pose


def reproduce(
    trained: TrainedModel | TrajectoryModel,
    start: np.ndarray,
    goal: np.ndarray | None = None,
    *,
    start_velocity: np.ndarray | None = None,
    goal_velocity: np.ndarray | None = None,
    constraints: Sequence[Component] = (),
    registry: Registry | None = None,
) -> Trajectory:
    """Reproduce the motion from ``start`` to ``goal`` (joint positions [rad], shape (n,)).

    ``constraints`` are constraint-set names, mappings or instances, e.g.
    ``[{"name": "phase_velocity_limit", "v_max": 1.414}]``.

    Raises
    ------
    PoseError
        If ``start`` or ``goal`` is not a finite vector of one value per joint
        within |q| <= :data:`MAX_POSE_RADIANS` (2*pi), or a velocity is not
        finite and of that shape.
    ConfigError
        For a constraint option the constraint set does not take, or of the wrong type.
    """
    model = trained.model if isinstance(trained, TrainedModel) else trained
    joints = tuple(getattr(model, "joint_names", ()) or ())
    start = _pose(start, "start", joints)
    goal = None if goal is None else _pose(goal, "goal", joints)
    start_velocity = None if start_velocity is None else _pose(start_velocity, "start_velocity", joints, bound=None)
    goal_velocity = None if goal_velocity is None else _pose(goal_velocity, "goal_velocity", joints, bound=None)
    sets = []
    if constraints:
        registry = registry or (trained.registry if isinstance(trained, TrainedModel) else model.registry) or load_registry()
        sets = [_build(registry, "constraint", spec)[0] for spec in constraints]
    check_constraint_support(model, sets)
    return model.reproduce(
        start,
        goal,
        start_velocity=start_velocity,
        goal_velocity=goal_velocity,
        constraints=sets,
    )
