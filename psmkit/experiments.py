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


def auroc(negatives: Sequence[float], positives: Sequence[float]) -> float | None:
    """Area under the ROC curve of scores: the probability that a positive scores higher.

    ``positives`` are the executions that should score high (erroneous ones),
    ``negatives`` those that should score low (correct ones); ties count one
    half. None if either set is empty.
    """
    negative = np.asarray(negatives, dtype=float)
    positive = np.asarray(positives, dtype=float)
    if negative.size == 0 or positive.size == 0:
        return None
    greater = (positive[:, None] > negative[None, :]).sum()
    ties = (positive[:, None] == negative[None, :]).sum()
    return float((greater + 0.5 * ties) / (positive.size * negative.size))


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
    """Train and grade per exercise; write metrics, evaluations and a report into ``output_dir``.

    Parameters
    ----------
    config : mapping
        A composed config as a plain dict (``experiment`` holds ``exercises``,
        ``negative_label``, ``positive_label``, ``save_models``).
    output_dir : Path
        The run directory.
    progress : callable, optional
        ``progress(description, completed, total)`` after each step.

    Returns
    -------
    dict
        The content of ``metrics.json``.
    """
    started = time.perf_counter()
    experiment = dict(config.get("experiment") or {})
    negative_label = experiment.get("negative_label", "correct")
    positive_label = experiment.get("positive_label", "erroneous")
    if negative_label == positive_label:
        raise ConfigError(f"experiment labels must differ, both are {negative_label!r}")
    output_dir.mkdir(parents=True, exist_ok=True)
    groups = _exercise_groups(config, registry)
    total = 3 * len(groups)
    step = 0

    def advance(description: str) -> None:
        nonlocal step
        step += 1
        if progress is not None:
            progress(description, step, total)

    results: dict[str, Any] = {}
    components: dict[str, Any] = {"model": component(config, "model"), "dataset": config.get("dataset")}
    all_rows: list[dict[str, Any]] = []
    all_evaluations: list[Evaluation] = []
    for exercise, load in groups:
        clock = time.perf_counter()
        demos = load()
        load_s = time.perf_counter() - clock
        advance(f"{exercise}: loaded {len(demos)} demonstrations")
        clock = time.perf_counter()
        trained = train_from_config(config, demos, registry=registry)
        train_s = time.perf_counter() - clock
        advance(f"{exercise}: trained")
        clock = time.perf_counter()
        if trained.evaluator is None:
            raise ConfigError("the main job grades executions: choose an evaluator, e.g. evaluator=psm_penalty")
        evaluations = trained.evaluator.score_many(demos)
        evaluate_s = time.perf_counter() - clock
        advance(f"{exercise}: graded {len(evaluations)} demonstrations")
        # what training actually used (a model without objectives uses no learner)
        components = {k: v for k, v in trained.config.items() if k != "training_demonstrations"}
        if experiment.get("save_models", True):
            trained.save(output_dir / "models" / exercise)
        penalties: dict[str, list[float]] = {}
        for evaluation in evaluations:
            penalties.setdefault(evaluation.label, []).append(float(evaluation.penalty))
        results[exercise] = {
            "auroc": auroc(penalties.get(negative_label, []), penalties.get(positive_label, [])),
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
    scores = [r["auroc"] for r in results.values() if r["auroc"] is not None]
    metrics = {
        "experiment": experiment.get("name", "default"),
        "labels": {"negative": negative_label, "positive": positive_label},
        "components": components,
        "exercises": results,
        "mean_auroc": float(np.mean(scores)) if scores else None,
        "timings_s": {"total": time.perf_counter() - started},
    }
    from psmkit import __version__

    metrics["psmkit_version"] = __version__
    (output_dir / METRICS_FILE).write_text(json.dumps(metrics, indent=2))
    write_evaluations(all_evaluations, output_dir, rows=all_rows)
    write_report(metrics, all_rows, output_dir / REPORT_FILE)
    return metrics


def _fmt(value: float | None, digits: int = 3) -> str:
    return "n/a" if value is None else f"{value:.{digits}f}"


def write_report(metrics: Mapping[str, Any], rows: Sequence[Mapping[str, Any]], path: Path) -> Path:
    """Write the Markdown report of a run of the main job."""
    negative = metrics["labels"]["negative"]
    positive = metrics["labels"]["positive"]
    components = metrics["components"]
    lines = [
        f"# psmkit run: {metrics['experiment']}",
        "",
        f"Model `{components['model']['name']}`, evaluator "
        f"`{(components.get('evaluator') or {}).get('name', 'none')}`, learner "
        f"`{(components.get('learner') or {}).get('name', 'none')}`, dataset "
        f"`{(components.get('dataset') or {}).get('name', '?')}`; psmkit {metrics['psmkit_version']}.",
        "",
        f"AUROC: probability that an {positive} execution has a higher penalty than a "
        f"{negative} one (1 is perfect, 0.5 is chance). Mean over exercises: "
        f"**{_fmt(metrics['mean_auroc'])}**.",
        "",
        f"| exercise | AUROC | n {negative} | n {positive} | mean penalty {negative} | "
        f"mean penalty {positive} | train [s] | grade [ms/demo] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for exercise, result in metrics["exercises"].items():
        counts = result["n_demonstrations"]
        means = result["mean_penalty"]
        timings = result["timings_s"]
        lines.append(
            f"| {exercise} | {_fmt(result['auroc'])} | {counts.get(negative, 0)} | {counts.get(positive, 0)} | "
            f"{_fmt(means.get(negative), 4)} | {_fmt(means.get(positive), 4)} | {timings['train']:.2f} | "
            f"{1000 * timings['evaluate_per_demonstration']:.1f} |"
        )
    flagged = sorted(
        (r for r in rows if r["label"] == positive and r.get("top_feedback")),
        key=lambda r: -r["penalty"],
    )[:10]
    if flagged:
        lines += ["", f"## Feedback on the {positive} executions with the highest penalties", ""]
        lines += [f"- {r.get('exercise', '')} `{r['demonstration']}` ({r['penalty']:.4g}): {r['top_feedback']}" for r in flagged]
    lines += ["", f"Total time {metrics['timings_s']['total']:.1f} s. Files: `{METRICS_FILE}`, "
              f"`{EVALUATIONS_CSV}`, `{EVALUATIONS_JSON}`.", ""]
    path.write_text("\n".join(lines))
    return path
