"""The main job (``psmkit run``): both experiments on each exercise, then the files and the report.

:func:`run_experiment` takes a composed config as a plain dict (see
:mod:`psmkit.runconfig`): for each exercise it loads the dataset, trains on
the therapist's demonstrations, scores every demonstration, and measures how
well the penalty separates correct from erroneous executions (AUROC). It
writes into the run directory:

``metrics.json``
    AUROC per exercise and its mean, penalties per label, timings [s].
``evaluations.csv``, ``evaluations.json``
    One row per scored demonstration.
``report.md``
    The same, for a person.
``report.html``
    The same as one self-contained page, with a card per graded execution (:mod:`psmkit.html_report`).
``models/<exercise>/``
    The trained models (with ``experiment.save_models``).
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from psmkit.demonstration import Demonstration
from psmkit.errors import ConfigError
from psmkit.html_report import HTML_REPORT_FILE, write_html_report
from psmkit.interfaces import Evaluation
from psmkit.registry import Registry, load_registry
from psmkit.report import METRICS_FILE, REPORT_FILE, write_report
from psmkit.results import evaluation_rows, write_evaluations
from psmkit.runconfig import component, dataset_spec, load_dataset_from_config, train_from_config

__all__ = ["run_experiment", "METRICS_FILE", "REPORT_FILE"]

#: Called as ``progress(description, completed, total)`` while the job runs.
ProgressCallback = Callable[[str, int, int], None]


def _exercise_groups(
    config: Mapping[str, Any], registry: Registry | None, left_out: list[dict[str, str]] | None = None
) -> list[tuple[str, Callable[[], list[Demonstration]]]]:
    """``(exercise, load)`` for each exercise of the run.

    Items a dataset without an exercise option drops are appended to ``left_out``
    (the loads of one with it carry their own, in ``DemonstrationSet.dropped``).

    ``experiment.exercises`` (null: every exercise the dataset offers). A dataset with an
    :attr:`~psmkit.DatasetSource.exercise_option` is loaded once per exercise with it;
    another is loaded once and split by ``metadata["exercise"]``.
    """
    experiment = config.get("experiment") or {}
    exercises = experiment.get("exercises")
    if isinstance(exercises, str):
        exercises = [exercises]
    registry = registry or load_registry()
    name, options = dataset_spec(config)
    source = registry.create("dataset", name, **options)
    option = source.exercise_option
    if option is not None:
        chosen = list(exercises) if exercises else (source.exercises() or [str(options.get(option))])
        return [
            (str(exercise), lambda exercise=exercise: load_dataset_from_config(config, registry=registry, **{option: exercise}))
            for exercise in chosen
        ]
    demos = load_dataset_from_config(config, registry=registry)
    if left_out is not None:  # the drops belong to no exercise: the file was not read far enough
        left_out += [{"exercise": "(any)", "stage": "dataset", "item": d.name, "reason": d.reason}
                     for d in getattr(demos, "dropped", [])]
    groups: dict[str, list[Demonstration]] = {}
    for demo in demos:
        groups.setdefault(str(demo.metadata.get("exercise", "all")), []).append(demo)
    if exercises:
        unknown = [e for e in exercises if e not in groups]
        if unknown:
            raise ConfigError(
                f"dataset {name!r} has no demonstrations of the exercise(s) {unknown} in metadata['exercise']; "
                f"it has {sorted(groups)}"
            )
        groups = {e: groups[e] for e in exercises}
    return [(exercise, lambda members=members: members) for exercise, members in groups.items()]


def run_experiment(
    config: Mapping[str, Any],
    output_dir: str | os.PathLike[str],
    *,
    registry: Registry | None = None,
    progress: ProgressCallback | None = None,
    fallback_evaluator: bool = False,
) -> dict[str, Any]:
    """Run both experiments per exercise; write metrics, evaluations, figures and the report.

    Parameters
    ----------
    config : mapping
        A composed config as a plain dict. ``experiment`` holds ``exercises``,
        ``negative_label``, ``positive_label``, ``save_models``, ``figures``,
        ``feedback_example`` (metadata the feedback figure's execution should match,
        e.g. ``{error: path_drift}``), ``reproduction`` (see :func:`psmkit.experiments.reproduction_study`; null
        skips experiment 1) and ``evaluation`` (``baselines``: evaluator names).
    output_dir : str or path-like
        The run directory, created if missing.
    progress : callable, optional
        ``progress(description, completed, total)`` after each step.
    fallback_evaluator : bool
        Let a configured evaluator that cannot grade the model give way to the
        model's own default evaluator (the command line sets it when the user
        did not choose the evaluator).

    Returns
    -------
    dict
        The content of ``metrics.json``.
    """
    from psmkit.experiments import evaluation_study, reproduction_study

    started = time.perf_counter()
    output_dir = Path(output_dir)
    experiment = dict(config.get("experiment") or {})
    negative_label = experiment.get("negative_label", "correct")
    positive_label = experiment.get("positive_label", "erroneous")
    if negative_label == positive_label:
        raise ConfigError(f"experiment labels must differ, both are {negative_label!r}")
    reproduction_settings = experiment.get("reproduction")
    evaluation_settings = experiment.get("evaluation") or {}
    output_dir.mkdir(parents=True, exist_ok=True)
    left_out: list[dict[str, str]] = []  # every item a stage did not use, with the reason
    groups = _exercise_groups(config, registry, left_out)
    per_exercise = 3 + (1 if reproduction_settings else 0)
    total = per_exercise * len(groups) + 1
    step = 0

    def advance(description: str) -> None:
        nonlocal step
        step += 1
        if progress is not None:
            progress(description, step, total)

    results: dict[str, Any] = {}
    reproduction: dict[str, Any] = {}
    evaluation: dict[str, Any] = {}
    components: dict[str, Any] = {"model": component(config, "model"), "dataset": config.get("dataset")}
    all_rows: list[dict[str, Any]] = []
    all_evaluations: list[Evaluation] = []
    evaluations_by_exercise: dict[str, list[Evaluation]] = {}
    figures: dict[str, str] = {}
    figure_data: list[tuple[str, Any, Any, Any]] = []
    for exercise, load in groups:
        clock = time.perf_counter()
        demos = load()
        load_s = time.perf_counter() - clock
        left_out += [{"exercise": exercise, "stage": "dataset", "item": d.name, "reason": d.reason}
                     for d in getattr(demos, "dropped", [])]
        advance(f"{exercise}: loaded {len(demos)} demonstrations")
        clock = time.perf_counter()
        trained = train_from_config(config, demos, registry=registry, fallback_evaluator=fallback_evaluator)
        train_s = time.perf_counter() - clock
        advance(f"{exercise}: trained {trained.model.name}")
        components = {k: v for k, v in trained.config.items() if k != "training_demonstrations"}
        if experiment.get("save_models", True):
            trained.save(output_dir / "models" / exercise)
        if reproduction_settings:
            study = reproduction_study(exercise, demos, trained, reproduction_settings, registry=registry)
            reproduction[exercise] = {k: v for k, v in study.items() if not k.startswith("_")}
            for model_name, result in study["models"].items():
                left_out += [{"exercise": exercise, "stage": f"reproduction by {model_name}",
                              "item": failure.split(": ", 1)[0], "reason": failure.split(": ", 1)[-1]}
                             for failure in result.get("failures", [])]
            figure_data.append(("reproduction", exercise, study["_trajectories"], trained))
            advance(f"{exercise}: reproduced with {', '.join(study['models'])}")
        clock = time.perf_counter()
        graded = evaluation_study(
            exercise, demos, trained, evaluation_settings,
            negative_label=negative_label, positive_label=positive_label, registry=registry,
        )
        evaluate_s = time.perf_counter() - clock
        evaluation[exercise] = graded["evaluators"]
        for evaluator_name, result in graded["evaluators"].items():
            left_out += [{"exercise": exercise, "stage": f"grading by {evaluator_name} ({r['protocol']}, person {r['person']})",
                          "item": r["item"], "reason": r["reason"]} for r in result.get("refused", [])]
        primary = trained.evaluator.name
        evaluations = graded["_evaluations"][primary]
        figure_data.append(("feedback", exercise, (graded["_graded"], evaluations), trained))
        advance(f"{exercise}: graded {len(evaluations)} demonstrations with {', '.join(graded['evaluators'])}")
        penalties = graded["evaluators"][primary]["penalties"]
        results[exercise] = {
            "auroc": graded["evaluators"][primary]["auroc"],
            "protocols": {p: v["mean"] for p, v in graded["evaluators"][primary].get("protocols", {}).items()},
            "n_demonstrations": {label: len(values) for label, values in penalties.items()},
            "penalties": penalties,
            "mean_penalty": {label: float(np.mean(values)) for label, values in penalties.items()},
            "timings_s": {
                "load": load_s,
                "train": train_s,
                "evaluate": evaluate_s,
                "evaluate_per_demonstration": evaluate_s / max(len(evaluations), 1),
            },
        }
        all_rows.extend(evaluation_rows(evaluations, exercise=exercise))
        all_evaluations.extend(evaluations)
        evaluations_by_exercise[exercise] = evaluations
    if experiment.get("figures", True):
        figures = _write_figures(
            figure_data, evaluation, output_dir, negative_label, positive_label, experiment.get("feedback_example")
        )
    advance("figures and report")
    scores = [r["auroc"] for r in results.values() if r["auroc"] is not None]
    metrics = {
        "experiment": experiment.get("name", "default"),
        "labels": {"negative": negative_label, "positive": positive_label},
        "components": components,
        "exercises": results,
        "mean_auroc": float(np.mean(scores)) if scores else None,
        "reproduction": reproduction,
        "evaluation": evaluation,
        "summary": _summary(reproduction, evaluation),
        "figures": figures,
        "left_out": left_out,
        "files": {"report": REPORT_FILE, "report_html": HTML_REPORT_FILE},
        "timings_s": {"total": time.perf_counter() - started},
    }
    from psmkit import __version__

    metrics["psmkit_version"] = __version__
    (output_dir / METRICS_FILE).write_text(json.dumps(metrics, indent=2))
    write_evaluations(all_evaluations, output_dir, rows=all_rows)
    write_report(metrics, all_rows, output_dir / REPORT_FILE)
    write_html_report(metrics, evaluations_by_exercise, figures, output_dir)
    return metrics


def _summary(reproduction: Mapping[str, Any], evaluation: Mapping[str, Any]) -> dict[str, Any]:
    """Means over exercises: RMSE, DTW and duration per model, AUROC and spread per evaluator."""
    summary: dict[str, Any] = {
        "rmse": {}, "dtw": {}, "duration": {}, "auroc": {}, "spread_correct": {}, "limited_duration": {},
        "auroc_within": {}, "auroc_cross": {}, "auroc_cohort": {},
    }
    for result in reproduction.values():
        for model, entry in result["models"].items():
            for key in ("rmse", "dtw", "duration"):
                if entry.get(key) is not None:
                    summary[key].setdefault(model, []).append(entry[key])
        for limit, entries in result.get("constrained", {}).items():
            for model, entry in entries.items():
                if entry.get("duration") is not None:
                    summary["limited_duration"].setdefault(f"{model}/{limit}", []).append(entry["duration"])
    for result in evaluation.values():
        for evaluator, entry in result.items():
            if entry.get("auroc") is not None:
                summary["auroc"].setdefault(evaluator, []).append(entry["auroc"])
            for protocol, value in (entry.get("protocols") or {}).items():
                summary[f"auroc_{protocol}"].setdefault(evaluator, []).append(value["mean"])
            if entry.get("spread_correct") is not None:
                summary["spread_correct"].setdefault(evaluator, []).append(entry["spread_correct"])
    return {key: {name: float(np.mean(values)) for name, values in table.items()} for key, table in summary.items()}


def _write_figures(
    figure_data: Sequence[tuple[str, str, Any, Any]],
    evaluation: Mapping[str, Any],
    output_dir: Path,
    negative_label: str,
    positive_label: str,
    feedback_example: Mapping[str, Any] | None = None,
) -> dict[str, str]:
    from psmkit.figures import feedback_figure, penalties_figure, reproduction_figure

    written: dict[str, str] = {}
    for kind, exercise, data, trained in figure_data:
        if kind == "reproduction":
            path = reproduction_figure(exercise, data, trained.joint_names, output_dir / f"reproduction_{exercise}.png", trained.model.name)
            written[f"reproduction/{exercise}"] = path.name
        elif kind == "feedback":
            demos, evaluations = data
            chosen = _feedback_example(demos, evaluations, positive_label, feedback_example)
            if chosen is None:
                continue
            path = feedback_figure(exercise, chosen[0], chosen[1], output_dir / f"feedback_{exercise}.png")
            written[f"feedback/{exercise}"] = path.name
    if evaluation:
        path = penalties_figure(evaluation, output_dir / "penalties.png", negative_label, positive_label)
        written["penalties"] = path.name
    return written


def _feedback_example(
    demos: Sequence[Demonstration],
    evaluations: Sequence[Evaluation],
    positive_label: str,
    preferred: Mapping[str, Any] | None,
) -> tuple[Demonstration, Evaluation] | None:
    """The erroneous execution the feedback figure explains: the worst of those whose metadata
    match ``preferred`` (``experiment.feedback_example``, e.g. ``{error: path_drift}``), else the worst."""
    pairs = [(d, e) for d, e in zip(demos, evaluations) if d.label == positive_label]
    if not pairs:
        return None
    preferred = dict(preferred or {})
    matching = [p for p in pairs if preferred and all(p[0].metadata.get(k) == v for k, v in preferred.items())]
    return max(matching or pairs, key=lambda p: p[1].penalty)
