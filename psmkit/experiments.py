"""The two experiments of the main job, on plain data.

Experiment 1, reproduction: every model (the configured one and the
baselines) is trained on the therapist's demonstrations and reproduces each
held-out correct demonstration from its start to its goal; RMSE in
normalised time and DTW distance against that demonstration, durations, and
the same again under the phase-velocity limit and the robot's limits.

Experiment 2, evaluation: every evaluator (the model's own and the
baselines) scores the correct and the erroneous executions; per set the
min, max, mean and spread of the log penalties, and the AUROC. Where the
demonstrations name several people (``metadata["subject"]``), the grading
protocols of :mod:`psmkit.protocols` too: within a person, across people
(each person as the therapist) and against a cohort of the others.

Both return JSON-friendly dicts, plus the few trajectories and evaluations
the figures need (kept under keys starting with ``_``, which are not
written to metrics.json).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from psmkit.api import TrainedModel, reproduce, split_training, train
from psmkit.demonstration import Demonstration, Trajectory
from psmkit.errors import ConfigError, PsmkitError
from psmkit.metrics import auroc, dtw_distance, log_summary, rmse_normalised
from psmkit.phase import principal_axes
from psmkit.protocols import GradingSet, grading_sets, people_of, protocol_auroc
from psmkit.registry import Registry, load_registry

__all__ = ["reproduction_study", "evaluation_study", "phase_speed"]

log = logging.getLogger("psmkit")


def phase_speed(trajectory: Trajectory, direction: np.ndarray) -> np.ndarray:
    """Phase speed ``qd @ v1`` [rad/s] of a trajectory along the principal direction, shape (T,)."""
    return trajectory.qd @ direction


def _split(demos: Sequence[Demonstration]) -> tuple[list[Demonstration], list[Demonstration]]:
    training, rest = split_training(demos)
    if not training:
        raise ConfigError("the main job needs demonstrations labelled 'therapist' to train on")
    return training, rest


def _reproduce_all(
    model: TrainedModel,
    held_out: Sequence[Demonstration],
    constraints: Sequence[Mapping[str, Any]],
    direction: np.ndarray,
    registry: Registry | None,
) -> tuple[dict[str, Any], list[Trajectory | None]]:
    rmse, dtw, durations, demo_durations, peaks, fractions, failures = [], [], [], [], [], [], []
    trajectories: list[Trajectory | None] = []
    for demo in held_out:
        try:
            trajectory = reproduce(
                model, start=demo.q_smooth[0], goal=demo.q_smooth[-1], constraints=list(constraints), registry=registry
            )
        except (PsmkitError, NotImplementedError) as error:
            failures.append(f"{demo.name}: {error}")
            trajectories.append(None)
            continue
        trajectories.append(trajectory)
        rmse.append(rmse_normalised(trajectory.t, trajectory.q, demo.t, demo.q_smooth))
        dtw.append(dtw_distance(trajectory.q, demo.q_smooth))
        durations.append(trajectory.duration)
        demo_durations.append(demo.duration)
        peaks.append(float(np.max(phase_speed(trajectory, direction))))
        for report in (trajectory.info.get("verification") or {}).values():
            fractions.append(report.fractions)
    result: dict[str, Any] = {
        "n": len(held_out),
        "n_failed": len(failures),
        "failures": failures,
        "rmse": float(np.mean(rmse)) if rmse else None,
        "rmse_all": rmse,
        "dtw": float(np.mean(dtw)) if dtw else None,
        "duration": float(np.mean(durations)) if durations else None,
        "demonstration_duration": float(np.mean(demo_durations)) if demo_durations else None,
        "peak_phase_speed": float(np.max(peaks)) if peaks else None,
    }
    if fractions:
        result["peak_to_limit"] = _worst_fractions(fractions)
    return result, trajectories


def _worst_fractions(tables: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, float]]:
    """The largest peak-to-limit fraction per joint and limit over several reproductions."""
    worst: dict[str, dict[str, float]] = {}
    for table in tables:
        for joint, limits in table.items():
            if not isinstance(limits, Mapping):
                continue
            row = worst.setdefault(str(joint), {})
            for limit, value in limits.items():
                if value is not None and np.isfinite(value):
                    row[str(limit)] = max(row.get(str(limit), 0.0), float(value))
    return worst


def reproduction_study(
    exercise: str,
    demos: Sequence[Demonstration],
    trained: TrainedModel,
    settings: Mapping[str, Any],
    *,
    registry: Registry | None = None,
) -> dict[str, Any]:
    """Experiment 1 on one exercise.

    Parameters
    ----------
    trained : TrainedModel
        The configured model, trained on the therapist's demonstrations.
    settings : mapping
        ``baselines`` (model names), ``held_out`` (how many correct
        demonstrations to reproduce; None for all), ``limits`` (a mapping
        of labels to constraint-set specs, each reproduced under in turn; a
        null spec is skipped), ``constrained_held_out`` (how many under each limit).
    """
    training, rest = _split(demos)
    held_out = [d for d in rest if d.label == "correct"][: settings.get("held_out") or None]
    if not held_out:
        raise ConfigError(f"{exercise}: no correct demonstrations to reproduce")
    direction = principal_axes(training)[:, 0]
    models: dict[str, TrainedModel] = {trained.model.name: trained}
    fit_times: dict[str, float] = {}
    for name in settings.get("baselines", []):
        began = time.perf_counter()
        models[name] = train(training, model=name, evaluator=None, registry=registry)
        fit_times[name] = time.perf_counter() - began
    results: dict[str, Any] = {}
    kept: dict[str, Any] = {"expert": held_out[0]}
    for name, model in models.items():
        began = time.perf_counter()
        result, trajectories = _reproduce_all(model, held_out, [], direction, registry)
        result["reproduce_s"] = (time.perf_counter() - began) / len(held_out)
        if name in fit_times:
            result["fit_s"] = fit_times[name]
        results[name] = result
        kept[name] = trajectories[0]
    limited_count = settings.get("constrained_held_out") or len(held_out)
    constrained: dict[str, Any] = {}
    for label, spec in (settings.get("limits") or {}).items():
        if not spec:
            continue
        constrained[label] = {}
        for name, model in models.items():
            result, trajectories = _reproduce_all(model, held_out[:limited_count], [spec], direction, registry)
            unconstrained = results[name]["duration"]
            if result["duration"] is not None and unconstrained:
                result["duration_ratio"] = result["duration"] / unconstrained
            constrained[label][name] = result
            kept[f"{name}/{label}"] = trajectories[0]
    return {"models": results, "constrained": constrained, "direction": direction.tolist(), "_trajectories": kept}


def evaluation_study(
    exercise: str,
    demos: Sequence[Demonstration],
    trained: TrainedModel,
    settings: Mapping[str, Any],
    *,
    negative_label: str = "correct",
    positive_label: str = "erroneous",
    registry: Registry | None = None,
) -> dict[str, Any]:
    """Experiment 2 on one exercise.

    ``settings["baselines"]`` names the evaluators scored beside the model's own;
    ``settings["protocols"]`` the grading protocols run where several people are
    present (default within, cross and cohort; an empty list runs none).
    """
    if trained.evaluator is None:
        raise ConfigError("the main job grades executions: choose an evaluator (psmkit plugins lists them)")
    training, rest = _split(demos)
    graded = [d for d in rest if d.label in (negative_label, positive_label)]
    scored: dict[str, list] = {}
    timings: dict[str, float] = {}
    began = time.perf_counter()
    scored[trained.evaluator.name] = trained.evaluator.score_many(graded)
    timings[trained.evaluator.name] = (time.perf_counter() - began) / max(len(graded), 1)
    registry = registry or trained.registry or load_registry()
    for name in settings.get("baselines", []):
        if name in scored:
            continue
        began = time.perf_counter()
        evaluator = registry.create("evaluator", name).fit(training, trained.model)
        scored[name] = evaluator.score_many(graded)
        timings[name] = (time.perf_counter() - began) / max(len(graded), 1)
    results: dict[str, Any] = {}
    for name, evaluations in scored.items():
        by_label: dict[str, list[float]] = {}
        for evaluation in evaluations:
            by_label.setdefault(evaluation.label, []).append(float(evaluation.penalty))
        results[name] = {
            "auroc": auroc(by_label.get(negative_label, []), by_label.get(positive_label, [])),
            "log_penalty": {label: log_summary(values) for label, values in by_label.items()},
            "spread_correct": log_summary(by_label.get(negative_label, [])).get("spread"),
            "penalties": by_label,
            "score_ms": 1000.0 * timings[name],
        }
    protocols = settings.get("protocols", ("within", "cross", "cohort"))
    if protocols and len(people_of(demos)) > 1:
        sets = grading_sets(demos, protocols)
        specs = {trained.evaluator.name: trained.config.get("evaluator") or trained.evaluator.name}
        specs.update({name: name for name in settings.get("baselines", []) if name not in specs})
        for name, spec in specs.items():
            refused: list[dict[str, str]] = []
            grade = _protocol_grader(spec, trained, registry, refused)
            results[name]["protocols"] = protocol_auroc(sets, grade, negative_label, positive_label)
            results[name]["refused"] = refused
    return {"evaluators": results, "_evaluations": scored, "_graded": graded}


def _protocol_grader(spec: Any, trained: TrainedModel, registry: Registry, refused: list[dict[str, str]]) -> Any:
    """``grading_set -> penalties``: the evaluator fitted on the set's training demonstrations.

    An evaluator that needs a model gets the configured model trained on them;
    one that grades the demonstrations themselves (``supports_model(None)`` is None) is fitted alone.
    A set it refuses to train on, or a demonstration it refuses to grade, is
    appended to ``refused`` as ``{protocol, person, item, reason}`` (and counts as NaN).
    """
    config = {k: v for k, v in trained.config.items() if k in ("model", "objectives", "learner")}

    def grade(grading_set: GradingSet) -> list[float]:
        training = [d.with_(label="therapist") for d in grading_set.training]
        evaluator = _build_evaluator(spec, registry)
        try:
            if evaluator.supports_model(None) is None:
                evaluator.fit(training)
            else:
                model = train(training, model=config.get("model", trained.model.name), objectives=config.get("objectives"),
                              learner=config.get("learner"), evaluator=None, registry=registry).model
                evaluator.fit(training, model)
        except PsmkitError as error:
            log.warning("grading protocol %s %s: %s", grading_set.protocol, grading_set.person, error)
            refused.append({"protocol": grading_set.protocol, "person": str(grading_set.person),
                            "item": "training set", "reason": f"{type(error).__name__}: {error}"})
            return [float("nan")] * len(grading_set.graded)
        penalties = []
        for demo in grading_set.graded:
            try:
                penalties.append(float(evaluator.score(demo).penalty))
            except PsmkitError as error:
                refused.append({"protocol": grading_set.protocol, "person": str(grading_set.person),
                                "item": demo.name, "reason": f"{type(error).__name__}: {error}"})
                penalties.append(float("nan"))
        return penalties

    return grade


def _build_evaluator(spec: Any, registry: Registry) -> Any:
    if isinstance(spec, str):
        return registry.create("evaluator", spec)
    options = dict(spec)
    return registry.create("evaluator", str(options.pop("name")), **options)
