"""Comparison metrics used everywhere across models and evaluators.

Notation: T samples, n joints. Every reproduction is compared to a
demonstration after resampling both to 100 points in normalised time
(``(t - t_0) / (t_end - t_0)``), the comparison used for every model alike.
Before that, both lose their settling tail (:func:`settled_end`): models end
their motions differently (a PD that holds the goal, a DMP's extra settling
time), and a tail of rest at the goal would otherwise squeeze the movement
itself into a fraction of the normalised time.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from dtaidistance import dtw_ndim

__all__ = ["RESAMPLE_POINTS", "SETTLED_FRACTION", "settled_end", "resample_normalised", "rmse_normalised", "dtw_distance", "auroc", "log_summary"]

#: Points of the normalised-time comparison.
RESAMPLE_POINTS = 100


#: A trajectory has settled once it stays within this fraction of its range of motion of its final pose.
SETTLED_FRACTION = 0.01


def settled_end(q: np.ndarray, fraction: float = SETTLED_FRACTION) -> int:
    """Samples up to where ``q`` (shape (T, n)) comes to stay within ``fraction`` of its
    range of motion of its final pose: the index one past the last sample outside that band."""
    q = np.asarray(q, dtype=float).reshape(len(q), -1)
    tolerance = fraction * float(np.max(np.ptp(q, axis=0)))
    outside = np.flatnonzero(np.max(np.abs(q - q[-1]), axis=1) > tolerance)
    return int(outside[-1]) + 2 if outside.size else len(q)


def resample_normalised(t: np.ndarray, q: np.ndarray, points: int = RESAMPLE_POINTS) -> np.ndarray:
    """``q`` (shape (T, n)) at ``points`` evenly spaced normalised times, shape (points, n)."""
    t = np.asarray(t, dtype=float)
    q = np.asarray(q, dtype=float).reshape(t.size, -1)
    s = (t - t[0]) / (t[-1] - t[0])
    grid = np.linspace(0.0, 1.0, points)
    return np.column_stack([np.interp(grid, s, q[:, j]) for j in range(q.shape[1])])


def rmse_normalised(t_a: np.ndarray, q_a: np.ndarray, t_b: np.ndarray, q_b: np.ndarray) -> float:
    """Root-mean-square joint difference [rad] of two trajectories in normalised time,
    each without its settling tail."""
    end_a, end_b = min(settled_end(q_a), len(t_a)), min(settled_end(q_b), len(t_b))
    a = resample_normalised(t_a[:end_a], np.asarray(q_a)[:end_a])
    b = resample_normalised(t_b[:end_b], np.asarray(q_b)[:end_b])
    return float(np.sqrt(np.mean((a - b) ** 2)))


def dtw_distance(q_a: np.ndarray, q_b: np.ndarray, points: int = RESAMPLE_POINTS) -> float:
    """Multi-dimensional DTW distance [rad] of two joint paths, each without its settling
    tail and resampled to ``points`` samples."""
    q_a, q_b = np.asarray(q_a)[: settled_end(q_a)], np.asarray(q_b)[: settled_end(q_b)]
    a = resample_normalised(np.arange(len(q_a)), q_a, points)
    b = resample_normalised(np.arange(len(q_b)), q_b, points)
    return float(dtw_ndim.distance(np.ascontiguousarray(a), np.ascontiguousarray(b)))


def auroc(negatives: Sequence[float], positives: Sequence[float]) -> float | None:
    """Probability that a positive (erroneous) scores higher than a negative (correct); ties count 1/2.

    None if either set is empty.
    """
    negative = np.asarray(negatives, dtype=float)
    positive = np.asarray(positives, dtype=float)
    if negative.size == 0 or positive.size == 0:
        return None
    greater = (positive[:, None] > negative[None, :]).sum()
    ties = (positive[:, None] == negative[None, :]).sum()
    return float((greater + 0.5 * ties) / (positive.size * negative.size))


def log_summary(penalties: Sequence[float]) -> dict[str, float]:
    """min, max, mean and standard deviation (the spread) of ``log(penalty)``.

    Penalties are floored at 1e-300 so a zero penalty stays finite.
    """
    values = np.log(np.maximum(np.asarray(penalties, dtype=float), 1e-300))
    if values.size == 0:
        return {}
    return {
        "min": float(values.min()),
        "max": float(values.max()),
        "mean": float(values.mean()),
        "spread": float(values.std()),
    }
