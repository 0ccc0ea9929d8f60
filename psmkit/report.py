"""The Markdown report of a run of the main job."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from psmkit.results import EVALUATIONS_CSV, EVALUATIONS_JSON

__all__ = ["write_report", "METRICS_FILE", "REPORT_FILE"]

METRICS_FILE = "metrics.json"
REPORT_FILE = "report.md"


def _fmt(value: float | None, digits: int = 3) -> str:
    return "n/a" if value is None else f"{value:.{digits}f}"


def _cell(text: str) -> str:
    """Text safe in one Markdown table cell."""
    return " ".join(str(text).split()).replace("|", "\\|")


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
        protocols = [(exercise, evaluator, entry["protocols"]) for exercise, result in evaluation.items()
                     for evaluator, entry in result.items() if entry.get("protocols")]
        if protocols:
            lines += [
                "Grading people the reference has never seen (the demonstrations name several people): "
                "AUROC within a person (trained on their own first 3 correct repetitions), across people "
                "(each person in turn as the therapist, graded on everyone else; mean and worst therapist) "
                "and against a cohort (trained on everyone else, graded on the held-out person).",
                "",
                "| exercise | evaluator | within | cross (worst) | cohort |",
                "|---|---|---|---|---|",
            ]
            for exercise, evaluator, result in protocols:
                cross = result.get("cross") or {}
                lines.append(
                    f"| {exercise} | {evaluator} | {_fmt((result.get('within') or {}).get('mean'))} | "
                    f"{_fmt(cross.get('mean'))} ({_fmt(cross.get('min'), 2)}) | {_fmt((result.get('cohort') or {}).get('mean'))} |"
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
    left_out = metrics.get("left_out") or []
    if left_out:
        lines += ["", f"## Left out, and why ({len(left_out)})", "",
                  "| exercise | stage | item | reason |", "|---|---|---|---|"]
        lines += [f"| {e['exercise']} | {e['stage']} | `{e['item']}` | {_cell(e['reason'])} |" for e in left_out]
    lines += ["", f"Files: `{METRICS_FILE}` (every number), `{EVALUATIONS_CSV}`, `{EVALUATIONS_JSON}`, the PNG figures.", ""]
    path.write_text("\n".join(lines))
    return path
