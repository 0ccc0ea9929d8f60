"""Figures of the main job's report (matplotlib, written as PNG).

Each function takes plain results and writes one figure; none needs a
display (the Agg backend is selected here).
"""

from __future__ import annotations

import textwrap
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from psmkit.demonstration import Demonstration  # noqa: E402
from psmkit.interfaces import Evaluation  # noqa: E402

__all__ = ["reproduction_figure", "penalties_figure", "feedback_figure", "sweep_figure"]

_EXPERT_STYLE = {"color": "black", "lw": 2.0, "label": "expert (held-out)"}
#: Models in the order they were reproduced (the configured one first), then limits.
_MODEL_STYLES = (
    {"color": "tab:blue", "lw": 1.5},
    {"color": "tab:orange", "lw": 1.2},
    {"color": "tab:green", "lw": 1.2, "ls": ":"},
    {"color": "tab:brown", "lw": 1.2, "ls": "-."},
    {"color": "tab:gray", "lw": 1.2, "ls": "--"},
)
_LIMIT_COLORS = ("tab:red", "tab:purple", "tab:olive", "tab:cyan")


def reproduction_figure(
    exercise: str,
    trajectories: Mapping[str, Any],
    joint_names: Sequence[str],
    path: Path,
    primary: str,
) -> Path:
    """Joint trajectories against time: expert and every model, then the primary model under limits."""
    n = len(joint_names)
    fig, axes = plt.subplots(2, n, figsize=(3.2 * n, 5.6), sharex="row", squeeze=False)
    expert: Demonstration = trajectories["expert"]
    for j, joint in enumerate(joint_names):
        for row in range(2):
            ax = axes[row, j]
            ax.plot(expert.t - expert.t[0], expert.q_smooth[:, j], **_EXPERT_STYLE)
            ax.grid(alpha=0.3)
            if row == 1:
                ax.set_xlabel("time [s]")
        axes[0, j].set_title(joint, fontsize=9)
        models = [name for name in trajectories if name != "expert" and "/" not in name]
        for name, style in zip(models, _MODEL_STYLES):
            trajectory = trajectories[name]
            if trajectory is not None:
                axes[0, j].plot(trajectory.t, trajectory.q[:, j], label=name, **style)
        unconstrained = trajectories.get(primary)
        if unconstrained is not None:
            axes[1, j].plot(unconstrained.t, unconstrained.q[:, j], color="tab:blue", ls="--", lw=1.0, label=f"{primary}")
        limited = [(key.split("/", 1)[1], t) for key, t in trajectories.items() if key.startswith(f"{primary}/")]
        for (label, trajectory), color in zip(limited, _LIMIT_COLORS):
            if trajectory is not None:
                axes[1, j].plot(trajectory.t, trajectory.q[:, j], color=color, lw=1.5, label=f"{primary}, {label.replace('_', ' ')}")
    axes[0, 0].set_ylabel("joint angle [rad]")
    axes[1, 0].set_ylabel("under limits [rad]")
    axes[0, -1].legend(fontsize=7, loc="best")
    axes[1, -1].legend(fontsize=7, loc="best")
    fig.suptitle(f"{exercise}: reproduction of a held-out correct demonstration")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def penalties_figure(
    results: Mapping[str, Mapping[str, Any]],
    path: Path,
    negative_label: str = "correct",
    positive_label: str = "erroneous",
) -> Path:
    """Log penalties of correct vs erroneous executions per exercise, one panel per evaluator.

    ``results[exercise][evaluator]["penalties"][label]`` lists the penalties.
    """
    exercises = list(results)
    evaluators = list(dict.fromkeys(e for r in results.values() for e in r))
    fig, axes = plt.subplots(1, len(evaluators), figsize=(4.2 * len(evaluators), 4.0), squeeze=False)
    rng = np.random.default_rng(0)
    for k, evaluator in enumerate(evaluators):
        ax = axes[0, k]
        for i, exercise in enumerate(exercises):
            entry = results[exercise].get(evaluator)
            if entry is None:
                continue
            for offset, label, color in ((-0.15, negative_label, "tab:blue"), (0.15, positive_label, "tab:red")):
                values = np.log(np.maximum(np.asarray(entry["penalties"].get(label, []), dtype=float), 1e-300))
                if values.size == 0:
                    continue
                x = i + offset + rng.uniform(-0.05, 0.05, values.size)
                ax.scatter(x, values, s=10, color=color, alpha=0.6, label=label if i == 0 else None)
                ax.plot([i + offset] * 2, [values.min(), values.max()], color=color, lw=1)
                ax.plot(i + offset, values.mean(), marker="_", color="black", ms=12)
            score = entry.get("auroc")
            if score is not None:
                ax.annotate(f"AUROC {score:.2f}", (i, 1.0), xycoords=("data", "axes fraction"), ha="center", va="bottom", fontsize=7)
        ax.set_xticks(range(len(exercises)), [e.replace("_", "\n") for e in exercises], fontsize=8)
        ax.set_title(evaluator, pad=14)
        ax.set_ylabel("log penalty")
        ax.grid(alpha=0.3, axis="y")
        if k == 0:
            ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def feedback_figure(
    exercise: str,
    demo: Demonstration,
    evaluation: Evaluation,
    path: Path,
    groups: int = 4,
) -> Path:
    """Where along the movement an execution deviates, and by how much per group, with its feedback.

    Left: the instantaneous penalty of the ``groups`` groups with the largest penalties along
    the evaluator's progress; right: every group's penalty; under them the messages.
    """
    fig = plt.figure(figsize=(10, 5.2))
    grid = fig.add_gridspec(2, 2, height_ratios=[4, 1.3], width_ratios=[3, 2])
    left = fig.add_subplot(grid[0, 0])
    ranked = sorted(evaluation.curves, key=lambda g: -evaluation.breakdown.get(g, 0.0))[:groups]
    for group in ranked:
        curve = evaluation.curves[group]
        line = left.plot(curve.phase, curve.values, lw=1.5, label=group.replace("_", " "))[0]
        left.fill_between(curve.phase, 0, curve.values, color=line.get_color(), alpha=0.15)
    left.set_xlabel("progress along the movement (1: the end of the reference's range)")
    left.set_ylabel("instantaneous penalty")
    left.set_title(f"{exercise}: {demo.name} ({demo.metadata.get('error') or demo.label})", fontsize=9)
    if ranked:
        left.legend(fontsize=7)
    left.grid(alpha=0.3)
    right = fig.add_subplot(grid[0, 1])
    names = sorted(evaluation.breakdown, key=lambda g: evaluation.breakdown[g])
    right.barh(range(len(names)), [evaluation.breakdown[g] for g in names], color="tab:red", alpha=0.7)
    right.set_yticks(range(len(names)), [g.replace("_", " ") for g in names], fontsize=7)
    right.set_xlabel("group penalty, ln(1 + mean z)")
    right.grid(alpha=0.3, axis="x")
    text = fig.add_subplot(grid[1, :])
    text.axis("off")
    messages = evaluation.feedback[:4] or ["(no feedback: every group within the reference's range)"]
    text.text(0.0, 1.0, "\n".join(textwrap.shorten(m, 130) for m in messages), va="top", fontsize=8, family="monospace")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def sweep_figure(rows: Sequence[Mapping[str, Any]], path: Path) -> Path:
    """Mean AUROC, and mean reproduction RMSE per model where measured, of every job of a sweep.

    ``rows`` are ``psmkit summarize`` rows: ``run``, ``overrides``, ``mean_auroc``, ``rmse_<model>``.
    """
    labels = [textwrap.shorten(row["overrides"] or row["run"], 60) for row in rows]
    rmse_keys = sorted({k for row in rows for k in row if k.startswith("rmse_")})
    panels = 2 if rmse_keys else 1
    fig, axes = plt.subplots(1, panels, figsize=(5 * panels + 4, 0.35 * len(rows) + 1.8), squeeze=False)
    y = list(range(len(rows)))
    axes[0, 0].barh(y, [row.get("mean_auroc") or 0.0 for row in rows], color="tab:blue")
    axes[0, 0].set_xlabel("mean AUROC (correct vs erroneous)")
    axes[0, 0].set_xlim(0.0, 1.0)
    axes[0, 0].set_yticks(y, labels, fontsize=7)
    if rmse_keys:
        for key in rmse_keys:
            axes[0, 1].plot([row.get(key, float("nan")) for row in rows], y, marker="o", label=key[len("rmse_"):])
        axes[0, 1].set_xlabel("mean reproduction RMSE [rad]")
        axes[0, 1].set_yticks(y, [""] * len(rows))
        axes[0, 1].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
