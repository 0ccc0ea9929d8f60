"""The result files every command writes: evaluation rows, their CSV and JSON, trajectories as CSV."""

from __future__ import annotations

import csv
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from psmkit.demonstration import Trajectory
from psmkit.interfaces import Evaluation

__all__ = ["evaluation_rows", "write_evaluations", "write_trajectory_csv", "EVALUATIONS_CSV", "EVALUATIONS_JSON"]

EVALUATIONS_CSV = "evaluations.csv"
EVALUATIONS_JSON = "evaluations.json"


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
