"""The HTML report of a run of the main job: one self-contained file, ``report.html``.

:func:`write_html_report` renders the template ``psmkit/templates/report.html.j2``
(jinja2) with what a run computed: an overview (what was learned, how well the
model reproduces and how well the learned metric grades, against the
baselines), then one section per exercise with its figures and one card per
graded execution. The card places the execution's penalty against the range
of the correct executions' penalties, lists its feedback and draws its
instantaneous penalty along the movement as a small inline SVG (from the
:class:`~psmkit.interfaces.Evaluation`'s curves; no matplotlib per card).

The file needs nothing else: the PNG figures are embedded as data URIs, the
styles are inline and the page has no script, so it opens offline and can be
mailed as it is.
"""

from __future__ import annotations

import base64
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from psmkit.interfaces import Evaluation, PenaltyCurve

__all__ = ["write_html_report", "HTML_REPORT_FILE", "TEMPLATE"]

#: The report's file name in the run directory (beside ``report.md``).
HTML_REPORT_FILE = "report.html"
#: The template, in the package's ``templates`` folder.
TEMPLATE = "report.html.j2"

#: The colours of the groups that reach the highest instantaneous penalty in a card
#: (the others are drawn in grey).
_CURVE_COLOURS = ("#b03a2e", "#1f5fa8", "#b9770e")
_CURVE_OTHER = "#c3cad3"
#: Curves are drawn with at most this many points (bins keep their largest value).
_CURVE_POINTS = 80
#: The inline SVGs' coordinate systems (the page scales them to the card's width).
_BAR_W, _BAR_H = 320.0, 30.0
_PLOT_W, _PLOT_H, _PLOT_TOP, _PLOT_BOTTOM = 320.0, 96.0, 16.0, 16.0


def _finite(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _fmt(value: Any, digits: int = 3) -> str:
    """Fixed-point with ``digits`` decimals; ``n/a`` for None and non-finite values."""
    return f"{value:.{digits}f}" if _finite(value) else "n/a"


def _sig(value: Any, digits: int = 3) -> str:
    """``digits`` significant digits; ``n/a`` for None and non-finite values."""
    return f"{value:.{digits}g}" if _finite(value) else "n/a"


def _pretty(name: str) -> str:
    """``lateral_raise`` -> ``Lateral raise``."""
    text = str(name).replace("_", " ").strip()
    return text[:1].upper() + text[1:]


def _name(component: Any) -> str | None:
    if isinstance(component, Mapping):
        return component.get("name")
    return None if component is None else str(component)


def _mean(values: Sequence[float]) -> float | None:
    kept = [float(v) for v in values if _finite(v)]
    return float(np.mean(kept)) if kept else None


def _image(path: Path) -> str | None:
    """``data:image/png;base64,...`` of a PNG file, or None if it is missing."""
    if not path.is_file():
        return None
    return "data:image/png;base64," + base64.b64encode(path.read_bytes()).decode("ascii")


def _others(values: Mapping[str, Any], primary: str | None, digits: int, unit: str = "") -> str:
    """``dmp 0.029, gmm 0.026``: every entry but the primary one."""
    return ", ".join(f"{name} {_fmt(value, digits)}{unit}" for name, value in values.items() if name != primary)


# ---------------------------------------------------------------- overview


def _reproduction_overview(metrics: Mapping[str, Any], primary: str | None) -> dict[str, Any] | None:
    reproduction = metrics.get("reproduction") or {}
    summary = metrics.get("summary") or {}
    if not reproduction or not summary.get("rmse"):
        return None
    models = list(summary["rmse"])
    demo_durations = [r["models"][m]["demonstration_duration"] for r in reproduction.values()
                      for m in r.get("models", {}) if m == (primary or models[0])]
    limited = summary.get("limited_duration") or {}
    limits = list(dict.fromkeys(key.split("/", 1)[1] for key in limited if "/" in key))
    rows = []
    for model in models:
        rows.append({
            "name": model,
            "primary": model == primary,
            "cells": [
                _fmt(summary["rmse"].get(model), 4),
                _fmt((summary.get("dtw") or {}).get(model), 3),
                _fmt((summary.get("duration") or {}).get(model), 2),
                *(_fmt(limited.get(f"{model}/{limit}"), 2) for limit in limits),
            ],
        })
    head = primary if primary in summary["rmse"] else models[0]
    demo_duration = _mean(demo_durations)
    sentences = [
        f"Trained on the therapist\u2019s demonstrations, {head} reproduces the held-out correct "
        f"demonstrations from their start to their goal with a mean RMSE of {_fmt(summary['rmse'][head], 4)} rad"
        + (f" ({_others(summary['rmse'], head, 4)})" if len(models) > 1 else "") + ".",
    ]
    durations = summary.get("duration") or {}
    if head in durations:
        sentences.append(
            f"Its motion takes {_fmt(durations[head], 2)} s"
            + (f" where the demonstrations took {_fmt(demo_duration, 2)} s" if demo_duration is not None else "")
            + (f" ({_others(durations, head, 2, ' s')})" if len(durations) > 1 else "") + "."
        )
    for limit in limits:
        values = {key.split("/", 1)[0]: value for key, value in limited.items() if key.endswith(f"/{limit}")}
        if head in values:
            missing = [m for m in models if m not in values]
            shown = [_others(values, head, 2, " s")] if len(values) > 1 else []
            if missing:
                shown.append(f"{' and '.join(missing)} not reproduced under it")
            sentences.append(
                f"Under the {limit.replace('_', ' ')} it takes {_fmt(values[head], 2)} s"
                + (f" ({'; '.join(shown)})" if shown else "") + "."
            )
    return {
        "head": head,
        "rmse": _fmt(summary["rmse"][head], 4),
        "rmse_degrees": _fmt(math.degrees(summary["rmse"][head]), 1) if _finite(summary["rmse"][head]) else "n/a",
        "duration": _fmt(durations.get(head), 2),
        "demo_duration": _fmt(demo_duration, 2) if demo_duration is not None else None,
        "baselines_rmse": _others(summary["rmse"], head, 4),
        "sentences": sentences,
        "columns": ["RMSE [rad]", "DTW [rad]", "duration [s]", *(f"{limit.replace('_', ' ')} [s]" for limit in limits)],
        "rows": rows,
    }


_PROTOCOLS = (("within", "within a person"), ("cross", "across people"), ("cohort", "against a cohort"))


def _grading_overview(metrics: Mapping[str, Any], primary: str | None) -> dict[str, Any] | None:
    summary = metrics.get("summary") or {}
    aurocs = summary.get("auroc") or {}
    if not aurocs:
        return None
    head = primary if primary in aurocs else next(iter(aurocs))
    protocols = [(key, words) for key, words in _PROTOCOLS if summary.get(f"auroc_{key}")]
    spread = summary.get("spread_correct") or {}
    rows = [
        {
            "name": name,
            "primary": name == head,
            "cells": [
                _fmt(value),
                *(_fmt(summary[f"auroc_{key}"].get(name)) for key, _ in protocols),
                _fmt(spread.get(name), 3),
            ],
        }
        for name, value in aurocs.items()
    ]
    labels = metrics.get("labels") or {}
    negative, positive = labels.get("negative", "correct"), labels.get("positive", "erroneous")
    sentences = [
        f"{head} gives an {positive} execution a higher penalty than a {negative} one with probability "
        f"{_fmt(aurocs[head])} (AUROC, mean over exercises; 1 is perfect, 0.5 is chance)"
        + (f", against {_others(aurocs, head, 3)} for the baselines" if len(aurocs) > 1 else "") + ".",
    ]
    if protocols:
        parts = [f"{words} {_fmt(summary[f'auroc_{key}'].get(head))}" for key, words in protocols]
        sentences.append(
            "The demonstrations name several people; grading people the reference has never seen, its AUROC is "
            + ", ".join(parts) + "."
        )
    return {
        "head": head,
        "auroc": _fmt(aurocs[head]),
        "baselines": _others(aurocs, head, 3),
        "sentences": sentences,
        "columns": ["AUROC", *(f"{key} AUROC" for key, _ in protocols), f"spread {negative}"],
        "rows": rows,
    }


# ---------------------------------------------------------------- cards


def _scale(values: Sequence[float]) -> tuple[Any, str]:
    """A map of penalties to [0, 1] over ``values`` (log where all are positive) and its name."""
    finite = [v for v in values if _finite(v)]
    if not finite:
        return (lambda v: 0.5), "linear"
    logarithmic = min(finite) > 0
    transformed = [math.log(v) for v in finite] if logarithmic else finite
    low, high = min(transformed), max(transformed)
    pad = 0.06 * (high - low) if high > low else 1.0
    low, high = low - pad, high + pad

    def position(value: float) -> float:
        if not _finite(value):
            return 1.0
        if logarithmic:
            value = math.log(value) if value > 0 else low
        return min(max((value - low) / (high - low), 0.0), 1.0)

    return position, "log" if logarithmic else "linear"


def _bar(penalty: float, position: Any, correct: Sequence[float], colour: str) -> dict[str, Any]:
    """The score bar: the correct range as a band, this penalty as a marker."""
    band = None
    if correct:
        left, right = position(min(correct)), position(max(correct))
        middle = min(max((left + right) / 2 * _BAR_W, 36.0), _BAR_W - 36.0)
        band = {"x": f"{left * _BAR_W:.1f}", "w": f"{max(right - left, 0.004) * _BAR_W:.1f}", "mid": f"{middle:.1f}"}
    return {"w": _BAR_W, "h": _BAR_H, "band": band, "x": f"{position(penalty) * _BAR_W:.1f}", "colour": colour}


def _standing(penalty: float, correct: Sequence[float], negative: str) -> tuple[str, str]:
    """Where the penalty falls against the correct range, in words, and a CSS class."""
    if not correct or not _finite(penalty):
        return "", "neutral"
    low, high = min(correct), max(correct)
    if penalty > high:
        times = f", {penalty / high:.1f}\u00d7 the highest" if high > 0 else ""
        return f"above the {negative} range{times}", "above"
    if penalty < low:
        return f"below the {negative} range", "below"
    return f"within the {negative} range", "within"


def _reduce(curve: PenaltyCurve, points: int = _CURVE_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """Progress through the movement (0 to 1) and the values, at most ``points`` of them (bin maxima)."""
    phase = np.asarray(curve.phase, dtype=float).ravel()
    values = np.nan_to_num(np.asarray(curve.values, dtype=float).ravel(), nan=0.0, posinf=0.0, neginf=0.0)
    n = min(phase.size, values.size)
    phase, values = phase[:n], values[:n]
    span = phase[-1] - phase[0] if n > 1 else 0.0
    progress = (phase - phase[0]) / span if n > 1 and span != 0 else np.linspace(0.0, 1.0, n)
    if n > points:
        edges = np.linspace(0, n, points + 1).astype(int)
        picks = [lo + int(np.argmax(values[lo:hi])) for lo, hi in zip(edges[:-1], edges[1:]) if hi > lo]
        progress, values = progress[picks], values[picks]
    return progress, values


def _curve_peak(curves: Mapping[str, PenaltyCurve]) -> float:
    """The highest finite instantaneous penalty over the groups (0 without any)."""
    peaks = [float(np.max(_reduce(c)[1])) for c in curves.values() if np.size(c.values) > 1]
    return max(peaks, default=0.0)


def _plot(curves: Mapping[str, PenaltyCurve], reference: float | None) -> dict[str, Any] | None:
    """The instantaneous penalty per group as polylines; ``reference``: a dashed level (the correct executions' peak)."""
    reduced = {name: _reduce(curve) for name, curve in curves.items() if np.size(curve.values) > 1}
    if not reduced:
        return None
    peaks = {name: float(np.max(values)) if values.size else 0.0 for name, (_, values) in reduced.items()}
    top = max(max(peaks.values()), reference or 0.0)
    if top <= 0:
        top = 1.0
    ranked = sorted(reduced, key=lambda name: -peaks[name])
    coloured = {name: colour for name, colour in zip(ranked, _CURVE_COLOURS) if peaks[name] > 0}
    height = _PLOT_H - _PLOT_TOP - _PLOT_BOTTOM

    def y(value: float) -> float:
        return _PLOT_TOP + height * (1.0 - max(min(value / top, 1.0), 0.0))

    lines = []
    for name in reversed(ranked):  # the most prominent drawn last, on top
        progress, values = reduced[name]
        points = " ".join(f"{p * _PLOT_W:.1f},{y(v):.1f}" for p, v in zip(progress, values))
        lines.append({
            "name": name,
            "points": points,
            "colour": coloured.get(name, _CURVE_OTHER),
            "width": 1.6 if name in coloured else 1.0,
        })
    duration = [float(np.asarray(c.time)[-1] - np.asarray(c.time)[0]) for c in curves.values() if np.size(c.time) > 1]
    return {
        "w": _PLOT_W,
        "h": _PLOT_H,
        "top": _PLOT_TOP,
        "base": _PLOT_H - _PLOT_BOTTOM,
        "lines": lines,
        "legend": [{"name": name, "colour": colour} for name, colour in coloured.items()],
        "peak": _sig(max(peaks.values())),
        "reference": None if not reference else {"y": f"{y(reference):.1f}", "value": _sig(reference)},
        "duration": _sig(max(duration), 2) if duration else None,
    }


def _cards(
    evaluations: Sequence[Evaluation], negative: str, positive: str
) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """One card per evaluation, highest penalty first, and what the exercise's cards say together."""
    penalties = [float(e.penalty) for e in evaluations]
    correct = [float(e.penalty) for e in evaluations if e.label == negative and _finite(float(e.penalty))]
    position, scale = _scale(penalties)
    correct_peaks = [_curve_peak(e.curves) for e in evaluations if e.label == negative and e.curves]
    reference = max(correct_peaks) if correct_peaks else None
    cards = []
    # highest penalty first; a penalty that is not a number last
    for evaluation in sorted(evaluations, key=lambda e: -float(e.penalty) if _finite(float(e.penalty)) else math.inf):
        penalty = float(evaluation.penalty)
        kind = "negative" if evaluation.label == negative else "positive" if evaluation.label == positive else "other"
        colour = {"negative": "#1e7b55", "positive": "#b03a2e"}.get(kind, "#5d6d7e")
        standing, where = _standing(penalty, correct, negative)
        contributions = sorted(
            ((name, float(value)) for name, value in evaluation.breakdown.items() if _finite(float(value)) and value > 0),
            key=lambda item: -item[1],
        )[:4]
        cards.append({
            "name": evaluation.name.split("/", 1)[-1],
            "full_name": evaluation.name,
            "label": evaluation.label,
            "kind": kind,
            "penalty": _sig(penalty),
            "standing": standing,
            "where": where,
            "bar": _bar(penalty, position, correct, colour),
            "feedback": list(evaluation.feedback),
            "contributions": [f"{name} {_sig(value, 2)}" for name, value in contributions],
            "plot": _plot(evaluation.curves, reference),
        })
    positives = [p for e, p in zip(evaluations, penalties) if e.label == positive and _finite(p)]
    above = sum(p > max(correct) for p in positives) if correct else None
    overview = {
        "n": len(evaluations),
        "n_negative": sum(e.label == negative for e in evaluations),
        "n_positive": sum(e.label == positive for e in evaluations),
        "n_positive_above": above,
        "correct_range": f"{_sig(min(correct))} to {_sig(max(correct))}" if correct else None,
        "scale": scale,
        "has_curves": any(card["plot"] for card in cards),
        "reference": _sig(reference) if reference else None,
    }
    return cards, overview


# ---------------------------------------------------------------- exercises


def _exercise(
    exercise: str,
    metrics: Mapping[str, Any],
    evaluations: Sequence[Evaluation],
    images: Mapping[str, str],
    negative: str,
    positive: str,
    primary_evaluator: str | None,
) -> dict[str, Any]:
    result = (metrics.get("exercises") or {}).get(exercise) or {}
    reproduction = (metrics.get("reproduction") or {}).get(exercise) or {}
    evaluation = (metrics.get("evaluation") or {}).get(exercise) or {}
    models = []
    for model, entry in (reproduction.get("models") or {}).items():
        models.append({
            "name": model,
            "primary": model == _name((metrics.get("components") or {}).get("model")),
            "cells": [
                _fmt(entry.get("rmse"), 4), _fmt(entry.get("dtw"), 3), _fmt(entry.get("duration"), 2),
                _fmt(entry.get("demonstration_duration"), 2), f"{entry.get('n_failed', 0)}/{entry.get('n', 0)}",
            ],
        })
    limits = []
    for limit, entries in (reproduction.get("constrained") or {}).items():
        for model, entry in entries.items():
            fractions = [v for row in (entry.get("peak_to_limit") or {}).values() for v in row.values() if _finite(v)]
            limits.append({
                "limit": limit.replace("_", " "),
                "name": model,
                "cells": [
                    _fmt(entry.get("duration"), 2), _fmt(entry.get("duration_ratio"), 2),
                    _fmt(entry.get("peak_phase_speed"), 2), _fmt(max(fractions), 2) if fractions else "n/a",
                    f"{entry.get('n_failed', 0)}/{entry.get('n', 0)}",
                ],
            })
    protocols = [key for key, _ in _PROTOCOLS if any((e.get("protocols") or {}).get(key) for e in evaluation.values())]
    graders = []
    for name, entry in evaluation.items():
        log_penalty = entry.get("log_penalty") or {}
        graders.append({
            "name": name,
            "primary": name == primary_evaluator,
            "cells": [
                _fmt(entry.get("auroc")),
                *(_fmt(((entry.get("protocols") or {}).get(key) or {}).get("mean")) for key in protocols),
                _fmt((log_penalty.get(negative) or {}).get("mean"), 2),
                _fmt((log_penalty.get(positive) or {}).get("mean"), 2),
            ],
        })
    cards, overview = _cards(evaluations, negative, positive)
    return {
        "id": "exercise-" + "".join(c if c.isalnum() else "-" for c in exercise),
        "name": exercise,
        "title": _pretty(exercise),
        "auroc": _fmt(result.get("auroc")),
        "models": models,
        "limits": limits,
        "graders": graders,
        "grader_columns": ["AUROC", *(f"{key} AUROC" for key in protocols),
                           f"mean log penalty {negative}", f"mean log penalty {positive}"],
        "reproduction_image": images.get(f"reproduction/{exercise}"),
        "feedback_image": images.get(f"feedback/{exercise}"),
        "cards": cards,
        "cards_overview": overview,
    }


def write_html_report(
    metrics: Mapping[str, Any],
    evaluations_by_exercise: Mapping[str, Sequence[Evaluation]],
    figure_paths: Mapping[str, str | Path],
    output_dir: Path,
    *,
    filename: str = HTML_REPORT_FILE,
) -> Path:
    """Write the self-contained HTML report of a run of the main job.

    Parameters
    ----------
    metrics : mapping
        The content of ``metrics.json`` (see :func:`psmkit.job.run_experiment`).
    evaluations_by_exercise : mapping
        Per exercise, the graded executions as scored by the run's evaluator, one card each.
    figure_paths : mapping
        The figures to embed, keyed as ``metrics["figures"]`` (``reproduction/<exercise>``,
        ``feedback/<exercise>``, ``penalties``); paths relative to ``output_dir`` or absolute.
        A missing file is left out.
    output_dir : Path
        The run directory; the report is written into it.
    filename : str
        The report's file name.

    Returns
    -------
    Path
        The written file.
    """
    import jinja2

    output_dir = Path(output_dir)
    labels = metrics.get("labels") or {}
    negative, positive = labels.get("negative", "correct"), labels.get("positive", "erroneous")
    components = metrics.get("components") or {}
    primary_model = _name(components.get("model"))
    primary_evaluator = _name(components.get("evaluator"))
    images = {}
    for key, name in figure_paths.items():
        data = _image(Path(name) if Path(name).is_absolute() else output_dir / name)
        if data is not None:
            images[key] = data
    exercises = list(dict.fromkeys([*(metrics.get("exercises") or {}), *evaluations_by_exercise]))
    sections = [
        _exercise(exercise, metrics, evaluations_by_exercise.get(exercise, []), images, negative, positive, primary_evaluator)
        for exercise in exercises
    ]
    evaluators = list(dict.fromkeys(e for ex in (metrics.get("evaluation") or {}).values() for e in ex))
    glance = []
    for section in sections:
        entry = (metrics.get("evaluation") or {}).get(section["name"]) or {}
        model = ((metrics.get("reproduction") or {}).get(section["name"]) or {}).get("models", {}).get(primary_model) or {}
        overview = section["cards_overview"]
        glance.append({
            "id": section["id"],
            "title": section["title"],
            "rmse": _fmt(model.get("rmse"), 4),
            "aurocs": [_fmt((entry.get(e) or {}).get("auroc")) for e in evaluators],
            "above": "n/a" if overview["n_positive_above"] is None
            else f"{overview['n_positive_above']} of {overview['n_positive']}",
        })
    dataset = components.get("dataset") or {}
    objectives = [_name(o) for o in components.get("objectives") or []]
    counts = {
        "negative": sum(s["cards_overview"]["n_negative"] for s in sections),
        "positive": sum(s["cards_overview"]["n_positive"] for s in sections),
    }
    learned = [
        ("Dataset", _name(dataset) or "?"),
        ("Exercises", ", ".join(_pretty(e).lower() for e in exercises) or "none"),
        ("Model", primary_model or "?"),
        ("Objectives", ", ".join(o for o in objectives if o) or "the model's own"),
        ("Weight learner", _name(components.get("learner")) or "none"),
        ("Evaluator", primary_evaluator or "none"),
        ("Graded", f"{counts['negative']} {negative} and {counts['positive']} {positive} executions"),
    ]
    context = {
        "title": f"psmkit run: {metrics.get('experiment', 'run')}",
        "experiment": metrics.get("experiment", "run"),
        "version": metrics.get("psmkit_version", "?"),
        "total_s": _fmt((metrics.get("timings_s") or {}).get("total"), 1),
        "negative": negative,
        "positive": positive,
        "learned": learned,
        "n_exercises": len(exercises),
        "counts": counts,
        "reproduction": _reproduction_overview(metrics, primary_model),
        "grading": _grading_overview(metrics, primary_evaluator),
        "penalties_image": images.get("penalties"),
        "glance": glance,
        "glance_evaluators": evaluators,
        "exercises": sections,
        "left_out": list(metrics.get("left_out") or []),
    }
    environment = jinja2.Environment(
        loader=jinja2.PackageLoader("psmkit", "templates"),
        autoescape=True,
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
    )
    html = environment.get_template(TEMPLATE).render(**context)
    path = output_dir / filename
    path.write_text(html, encoding="utf-8")
    return path
