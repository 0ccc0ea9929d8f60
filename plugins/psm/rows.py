"""Constraint rows of the PSM's QPs: stacking, fixing a block, locating and explaining violations.

The PSM solves on a phase grid, verifies on a finer one and adds the phases
where rows fail (a cutting-plane scheme); these helpers work on
:class:`psmkit.LinearConstraints` blocks.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from psmkit.errors import InfeasibleError
from psmkit.interfaces import LinearConstraints

__all__ = ["restrict_rows", "worst_phases", "explain_infeasible"]


def restrict_rows(block: LinearConstraints, free: np.ndarray, columns: np.ndarray, values: np.ndarray) -> LinearConstraints:
    """``block`` over the ``free`` parameters with ``p[columns] = values`` held fixed.

    Rows left without a free parameter are dropped when they hold (the fixed block
    was solved with them) and kept, as constant rows, when they do not.
    """
    if not block.A.shape[0]:
        return replace(block, A=np.zeros((0, free.size)))
    constant = block.A[:, columns] @ values
    A = block.A[:, free]
    lower, upper = block.lower - constant, block.upper - constant
    tolerance = 1e-9 * np.maximum(1.0, np.abs(constant))
    empty = ~np.any(A != 0, axis=1)
    holds = (lower <= tolerance) & (upper >= -tolerance)
    keep = ~(empty & holds)
    return replace(block.select(keep), A=A[keep], lower=lower[keep], upper=upper[keep])


def worst_phases(blocks: Sequence[LinearConstraints], p: np.ndarray, fine: np.ndarray) -> np.ndarray:
    """Phases where rows built on the ``fine`` grid fail: per block, each run of failing
    fine-grid phases contributes six spread phases and its worst one (the cuts of a cutting-plane step)."""
    cuts = []
    for block in blocks:
        if not block.A.shape[0]:
            continue
        value = block.A @ p
        scale = np.maximum(1.0, np.abs(np.where(np.isfinite(block.upper), block.upper, block.lower)))
        excess = np.maximum(value - block.upper, block.lower - value) / scale
        bad = np.flatnonzero(excess > 1e-6)
        if not bad.size:
            continue
        worst = np.zeros(fine.size)
        for row in bad:
            phase = block.phases[row]
            if not np.isfinite(phase):
                continue
            k = int(np.argmin(np.abs(fine - phase)))
            worst[k] = max(worst[k], excess[row])
        index = np.flatnonzero(worst > 0)
        if not index.size:
            continue
        runs = np.split(index, np.flatnonzero(np.diff(index) > 1) + 1)
        for run in runs:
            spread = run[np.linspace(0, run.size - 1, min(run.size, 6)).round().astype(int)]
            cuts += [*fine[spread], fine[run[np.argmax(worst[run])]]]
    return np.unique(np.array(cuts))


def explain_infeasible(
    hard: Sequence[LinearConstraints], soft: Sequence[LinearConstraints], n_params: int, error: InfeasibleError
) -> InfeasibleError:
    """An :class:`InfeasibleError` that says which constraint-set rows cannot hold.

    Solves the elastic LP ``min sum s`` with every constraint-set row relaxed by
    ``s >= 0`` (scaled by its bound) and the structural rows kept hard; the rows
    left with slack are described by their block's ``describe(rows, excess)``
    (e.g. ``robot_limits``: joint, limit and part of the movement; by default their labels).
    """
    import cvxpy as cp

    p = cp.Variable(n_params)
    rows: list = []
    for block in hard:
        if not block.A.shape[0]:
            continue
        eq = block.lower == block.upper
        if eq.any():
            rows.append(block.A[eq] @ p == block.lower[eq])
        up, low = ~eq & np.isfinite(block.upper), ~eq & np.isfinite(block.lower)
        if up.any():
            rows.append(block.A[up] @ p <= block.upper[up])
        if low.any():
            rows.append(block.A[low] @ p >= block.lower[low])
    slacks, objective = [], 0
    for block in soft:
        m = block.A.shape[0]
        if not m:
            slacks.append(None)
            continue
        s = cp.Variable(m, nonneg=True)
        scale = np.maximum(1.0, np.abs(np.where(np.isfinite(block.upper), block.upper, block.lower)))
        up, low = np.isfinite(block.upper), np.isfinite(block.lower)
        if up.any():
            rows.append(block.A[up] @ p <= block.upper[up] + cp.multiply(scale[up], s[up]))
        if low.any():
            rows.append(block.A[low] @ p >= block.lower[low] - cp.multiply(scale[low], s[low]))
        slacks.append((s, scale))
        objective = objective + cp.sum(s)
    problem = cp.Problem(cp.Minimize(objective), rows)
    try:
        problem.solve(solver="CLARABEL")
    except cp.error.SolverError:
        return error
    if problem.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
        return InfeasibleError(f"{error}; the structural constraints (start, goal, continuity, xdot^2 > 0) alone cannot hold")
    parts = []
    for block, entry in zip(soft, slacks):
        if entry is None:
            continue
        s, scale = entry
        excess = np.asarray(s.value, dtype=float) * scale
        bad = np.flatnonzero(excess > 1e-7 * scale)
        if not bad.size:
            continue
        parts.append(block.describe(bad, excess[bad]))
    if not parts:
        return error
    return InfeasibleError(f"{error}. " + " ".join(parts))

