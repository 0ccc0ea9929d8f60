"""The main job (``psmkit run``) and the result files every command writes.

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
``models/<exercise>/``
    The trained models (with ``experiment.save_models``).
"""

from __future__ import annotations

import csv
import json
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from psmkit.demonstration import Demonstration, Trajectory
from psmkit.errors import ConfigError
from psmkit.interfaces import Evaluation
from psmkit.metrics import auroc
from psmkit.registry import Registry
from psmkit.runconfig import component, load_dataset_from_config, train_from_config

__all__ = [
    "auroc",
    "run_experiment",
    "evaluation_rows",
    "write_evaluations",
    "write_trajectory_csv",
    "write_report",
    "METRICS_FILE",
    "REPORT_FILE",
]

METRICS_FILE = "metrics.json"
REPORT_FILE = "report.md"
EVALUATIONS_CSV = "evaluations.csv"
EVALUATIONS_JSON = "evaluations.json"

#: Called as ``progress(description, completed, total)`` while the job runs.
ProgressCallback = Callable[[str, int, int], None]


def evaluation_rows(evaluations: Sequence[Evaluation], **extra: Any) -> list[dict[str, Any]]:
    """Flat rows (name, label, penalty, top feedback, breakdown) for tables and CSV."""
    rows = []
    for evaluation in evaluations:
        row: dict[str, Any] = {
            **extra,
            "demonstration": evaluation.name,
            "label": evaluation.label,
            "penalty": float(evaluation.penalty),
            "top_feedback": evaluation.feedback[0] if evaluation.feedback else "",
        }
        row.update({f"penalty_{k}": float(v) for k, v in evaluation.breakdown.items()})
        rows.append(row)
    return rows


def write_evaluations(
    evaluations: Sequence[Evaluation], directory: Path, rows: list[dict[str, Any]] | None = None
) -> tuple[Path, Path]:
    """Write ``evaluations.csv`` and ``evaluations.json`` into ``directory``; return both paths."""
    directory.mkdir(parents=True, exist_ok=True)
    rows = evaluation_rows(evaluations) if rows is None else rows
    csv_path = directory / EVALUATIONS_CSV
    columns: list[str] = []
    for row in rows:
        columns.extend(key for key in row if key not in columns)
    with csv_path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=columns)
        writer.writeheader()
        writer.writerows(rows)
    json_path = directory / EVALUATIONS_JSON
    json_path.write_text(json.dumps([e.to_json() for e in evaluations], indent=2))
    return csv_path, json_path


def write_trajectory_csv(trajectory: Trajectory, path: Path) -> Path:
    """Write a trajectory as CSV: ``t`` [s], then ``q_<joint>`` [rad], ``qd_<joint>``, ``qdd_<joint>``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    names = trajectory.joint_names
    header = ["t", *(f"q_{j}" for j in names), *(f"qd_{j}" for j in names), *(f"qdd_{j}" for j in names)]
    table = np.column_stack([trajectory.t, trajectory.q, trajectory.qd, trajectory.qdd])
    np.savetxt(path, table, delimiter=",", header=",".join(header), comments="", fmt="%.9g")
    return path


def _exercise_groups(
    config: Mapping[str, Any], registry: Registry | None
) -> list[tuple[str, Callable[[], list[Demonstration]]]]:
    experiment = config.get("experiment") or {}
    exercises = experiment.get("exercises")
    if exercises:
        if isinstance(exercises, str):
            exercises = [exercises]
        return [
            (str(exercise), lambda exercise=exercise: load_dataset_from_config(config, registry=registry, exercise=exercise))
            for exercise in exercises
        ]
    demos = load_dataset_from_config(config, registry=registry)
    groups: dict[str, list[Demonstration]] = {}
    for demo in demos:
        groups.setdefault(str(demo.metadata.get("exercise", "all")), []).append(demo)
    return [(name, lambda members=members: members) for name, members in groups.items()]


def run_experiment(
    config: Mapping[str, Any],
    output_dir: Path,
    *,
    registry: Registry | None = None,
    progress: ProgressCallback | None = None,
) -> dict[str, Any]:
    """Run both experiments per exercise; write metrics, evaluations, figures and the report.

    Parameters
    ----------
    config : mapping
        A composed config as a plain dict. ``experiment`` holds ``exercises``,
        ``negative_label``, ``positive_label``, ``save_models``, ``figures``,
        ``reproduction`` (see :func:`psmkit.studies.reproduction_study`; null
        skips experiment 1) and ``evaluation`` (``baselines``: evaluator names).
    output_dir : Path
        The run directory.
    progress : callable, optional
        ``progress(description, completed, total)`` after each step.

    Returns
    -------
    dict
        The content of ``metrics.json``.
    """
    from psmkit.studies import evaluation_study, reproduction_study

    started = time.perf_counter()
    experiment = dict(config.get("experiment") or {})
    negative_label = experiment.get("negative_label", "correct")
    positive_label = experiment.get("positive_label", "erroneous")
    if negative_label == positive_label:
        raise ConfigError(f"experiment labels must differ, both are {negative_label!r}")
    reproduction_settings = experiment.get("reproduction")
    evaluation_settings = experiment.get("evaluation") or {}
    output_dir.mkdir(parents=True, exist_ok=True)
    groups = _exercise_groups(config, registry)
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
    figures: dict[str, str] = {}
    figure_data: list[tuple[str, Any, Any, Any]] = []
    for exercise, load in groups:
        clock = time.perf_counter()
        demos = load()
        load_s = time.perf_counter() - clock
        advance(f"{exercise}: loaded {len(demos)} demonstrations")
        clock = time.perf_counter()
        trained = train_from_config(config, demos, registry=registry)
        train_s = time.perf_counter() - clock
        advance(f"{exercise}: trained {trained.model.name}")
        components = {k: v for k, v in trained.config.items() if k != "training_demonstrations"}
        if experiment.get("save_models", True):
            trained.save(output_dir / "models" / exercise)
        if reproduction_settings:
            study = reproduction_study(exercise, demos, trained, reproduction_settings, registry=registry)
            reproduction[exercise] = {k: v for k, v in study.items() if not k.startswith("_")}
            figure_data.append(("reproduction", exercise, study["_trajectories"], trained))
            advance(f"{exercise}: reproduced with {', '.join(study['models'])}")
        clock = time.perf_counter()
        graded = evaluation_study(
            exercise, demos, trained, evaluation_settings,
            negative_label=negative_label, positive_label=positive_label, registry=registry,
        )
        evaluate_s = time.perf_counter() - clock
        evaluation[exercise] = graded["evaluators"]
        primary = trained.evaluator.name
        evaluations = graded["_evaluations"][primary]
        figure_data.append(("feedback", exercise, (graded["_graded"], evaluations), trained))
        advance(f"{exercise}: graded {len(evaluations)} demonstrations with {', '.join(graded['evaluators'])}")
        penalties = graded["evaluators"][primary]["penalties"]
        results[exercise] = {
            "auroc": graded["evaluators"][primary]["auroc"],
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
    if experiment.get("figures", True):
        figures = _write_figures(figure_data, evaluation, output_dir, negative_label, positive_label)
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
        "timings_s": {"total": time.perf_counter() - started},
    }
    from psmkit import __version__

    metrics["psmkit_version"] = __version__
    (output_dir / METRICS_FILE).write_text(json.dumps(metrics, indent=2))
    write_evaluations(all_evaluations, output_dir, rows=all_rows)
    write_report(metrics, all_rows, output_dir / REPORT_FILE)
    return metrics


def _summary(reproduction: Mapping[str, Any], evaluation: Mapping[str, Any]) -> dict[str, Any]:
    """Means over exercises: RMSE, DTW and duration per model, AUROC and spread per evaluator."""
    summary: dict[str, Any] = {"rmse": {}, "dtw": {}, "duration": {}, "auroc": {}, "spread_correct": {}, "limited_duration": {}}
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
            if entry.get("spread_correct") is not None:
                summary["spread_correct"].setdefault(evaluator, []).append(entry["spread_correct"])
    return {key: {name: float(np.mean(values)) for name, values in table.items()} for key, table in summary.items()}


def _write_figures(
    figure_data: Sequence[tuple[str, str, Any, Any]],
    evaluation: Mapping[str, Any],
    output_dir: Path,
    negative_label: str,
    positive_label: str,
) -> dict[str, str]:
    from psmkit.figures import feedback_figure, penalties_figure, reproduction_figure

    written: dict[str, str] = {}
    for kind, exercise, data, trained in figure_data:
        if kind == "reproduction":
            path = reproduction_figure(exercise, data, trained.joint_names, output_dir / f"reproduction_{exercise}.png", trained.model.name)
            written[f"reproduction/{exercise}"] = path.name
        elif kind == "feedback":
            demos, evaluations = data
            chosen = _feedback_example(demos, evaluations, positive_label)
            if chosen is None:
                continue
            path = feedback_figure(exercise, chosen[0], chosen[1], trained.model, output_dir / f"feedback_{exercise}.png")
            if path is not None:
                written[f"feedback/{exercise}"] = path.name
    if evaluation:
        path = penalties_figure(evaluation, output_dir / "penalties.png", negative_label, positive_label)
        written["penalties"] = path.name
    return written


def _feedback_example(demos: Sequence[Demonstration], evaluations: Sequence[Evaluation], positive_label: str) -> tuple[Demonstration, Evaluation] | None:
    """An erroneous execution to explain: a path drift if there is one, else the worst."""
    pairs = [(d, e) for d, e in zip(demos, evaluations) if d.label == positive_label]
    if not pairs:
        return None
    drift = [p for p in pairs if p[0].metadata.get("error") == "path_drift"]
    return max(drift or pairs, key=lambda p: p[1].penalty)


def _fmt(value: float | None, digits: int = 3) -> str:
    return "n/a" if value is None else f"{value:.{digits}f}"


def write_report(metrics: Mapping[str, Any], rows: Sequence[Mapping[str, Any]], path: Path) -> Path:
    """Write the Markdown report of a run of the main job (tables, then the figures)."""
    negative = metrics["labels"]["negative"]
    positive = metrics["labels"]["positive"]
    components = metrics["components"]
    figures = metrics.get("figures", {})
    lines = [
        f"# psmkit run: {metrics['experiment']}",
        "",
        f"Model `{components['model']['name']}`, evaluator "
        f"`{(components.get('evaluator') or {}).get('name', 'none')}`, learner "
        f"`{(components.get('learner') or {}).get('name', 'none')}`, dataset "
        f"`{(components.get('dataset') or {}).get('name', '?')}`; psmkit {metrics['psmkit_version']}. "
        f"Total time {metrics['timings_s']['total']:.1f} s.",
        "",
    ]
    reproduction = metrics.get("reproduction") or {}
    if reproduction:
        lines += [
            "## Experiment 1: reproduction",
            "",
            "Each model is trained on the therapist's demonstrations and reproduces every held-out "
            "correct demonstration from its start to its goal. RMSE [rad]: both trajectories "
            "resampled to 100 points in normalised time; DTW [rad]: multi-dimensional DTW of the "
            "same resampled paths; durations [s].",
            "",
            "| exercise | model | RMSE | DTW | duration | demonstration | failed |",
            "|---|---|---|---|---|---|---|",
        ]
        for exercise, result in reproduction.items():
            for model, entry in result["models"].items():
                lines.append(
                    f"| {exercise} | {model} | {_fmt(entry['rmse'], 4)} | {_fmt(entry['dtw'], 3)} | "
                    f"{_fmt(entry['duration'], 3)} | {_fmt(entry['demonstration_duration'], 3)} | "
                    f"{entry['n_failed']}/{entry['n']} |"
                )
        lines += [
            "",
            "Under limits: the phase-velocity limit and the robot's joint limits (peak phase speed "
            "[rad/s]; worst peak-to-limit fraction over joints and limit kinds; 1 is at the limit).",
            "",
            "| exercise | limit | model | duration | x unconstrained | peak phase speed | worst peak/limit |",
            "|---|---|---|---|---|---|---|",
        ]
        for exercise, result in reproduction.items():
            for limit, entries in result.get("constrained", {}).items():
                for model, entry in entries.items():
                    worst = None
                    if entry.get("peak_to_limit"):
                        worst = max(v for row in entry["peak_to_limit"].values() for v in row.values())
                    note = f" ({entry['n_failed']} not supported/failed)" if entry["n_failed"] else ""
                    lines.append(
                        f"| {exercise} | {limit} | {model}{note} | {_fmt(entry['duration'], 3)} | "
                        f"{_fmt(entry.get('duration_ratio'), 2)} | {_fmt(entry['peak_phase_speed'], 3)} | {_fmt(worst, 3)} |"
                    )
        lines.append("")
        lines += [f"![{key}]({name})" for key, name in figures.items() if key.startswith("reproduction/")]
        lines.append("")
    evaluation = metrics.get("evaluation") or {}
    if evaluation:
        lines += [
            "## Experiment 2: evaluation",
            "",
            f"AUROC: probability that an {positive} execution has a higher penalty than a {negative} "
            f"one (1 is perfect, 0.5 chance). Log penalties per set: min / mean / max; spread: the "
            f"standard deviation of the {negative} set's log penalties.",
            "",
            f"| exercise | evaluator | AUROC | log penalty {negative} | log penalty {positive} | spread {negative} | ms/demo |",
            "|---|---|---|---|---|---|---|",
        ]
        for exercise, result in evaluation.items():
            for evaluator, entry in result.items():
                cells = []
                for label in (negative, positive):
                    summary = entry["log_penalty"].get(label) or {}
                    cells.append(
                        f"{_fmt(summary.get('min'), 2)} / {_fmt(summary.get('mean'), 2)} / {_fmt(summary.get('max'), 2)}"
                        if summary else "n/a"
                    )
                lines.append(
                    f"| {exercise} | {evaluator} | {_fmt(entry['auroc'])} | {cells[0]} | {cells[1]} | "
                    f"{_fmt(entry['spread_correct'], 3)} | {entry['score_ms']:.1f} |"
                )
        lines.append("")
        if "penalties" in figures:
            lines += [f"![log penalties]({figures['penalties']})", ""]
        lines += [f"![{key}]({name})" for key, name in figures.items() if key.startswith("feedback/")]
        lines.append("")
    flagged = sorted(
        (r for r in rows if r["label"] == positive and r.get("top_feedback")),
        key=lambda r: -r["penalty"],
    )[:10]
    if flagged:
        lines += ["", f"## Feedback on the {positive} executions with the highest penalties", ""]
        lines += [f"- {r.get('exercise', '')} `{r['demonstration']}` ({r['penalty']:.4g}): {r['top_feedback']}" for r in flagged]
    lines += ["", f"Files: `{METRICS_FILE}` (every number), `{EVALUATIONS_CSV}`, `{EVALUATIONS_JSON}`, the PNG figures.", ""]
    path.write_text("\n".join(lines))
    return path
