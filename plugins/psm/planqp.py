"""The planning QP's cost terms, stacked in one pass over the characteristic maps (part of plugin ``psm``).

``PhaseSpaceModel.plan`` minimises ``sum_k w_k ||L_k p - r_k||^2`` over the
model-side bases. Asking each basis' family for its ``model_quadratic`` builds
one dense (8, P) ``L_k`` per basis: at n = 30 joints and s = 20 cut points
that is 1691 arrays of 8 x 2224, 240 MB written for 5 % nonzeros, and most of
a plan's time. :func:`stacked_terms` gives the same rows as one matrix:

- the bases of every family that keeps :meth:`BasisObjective.model_quadratic`
  (the default: the basis integral over its segment of the bound context, with
  an 8-node Gauss-Legendre rule) are grouped by characteristic and dimension, and
  each group is one :meth:`PSMSpace.compact_map` call on all its nodes: the
  same nodes, weights, maps and desired values as the default, so the same
  numbers (the rows are equal to the last bit);
- any other family's ``model_quadratic`` is called as before and its rows copied in.

The stack is dense up to :data:`~psmkit_plugins.psm.fastqp.DENSE_LIMIT`
parameters and CSR beyond, the storage :class:`~psmkit_plugins.psm.fastqp.FastQP` keeps.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sp

from psmkit.convex import REGULARISATION
from psmkit.errors import ConfigError
from psmkit.interfaces import BasisObjective
from psmkit.objectives import QUADRATURE_NODES
from psmkit_plugins.psm.fastqp import DENSE_LIMIT

if TYPE_CHECKING:
    from psmkit_plugins.psm.model import PhaseSpaceModel
    from psmkit_plugins.psm.space import PSMSpace

__all__ = ["StackedTerms", "stacked_terms", "assemble_rows", "energy_floor"]

#: The default rule's nodes and weights on [-1, 1] (as in ``psmkit.objectives.segment_quadrature``).
_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(QUADRATURE_NODES)


@dataclass
class StackedTerms:
    """The model-side cost terms of one bound context, stacked.

    M : shape (m, P), dense or CSR; r : shape (m,); row_basis : shape (m,), for each
    row the position in ``index`` of its basis (non-decreasing); index : shape (K,),
    the model-side bases' indices into ``model.bases``. Basis k's term is
    ``||M[rows_k] p - r[rows_k]||^2`` [its characteristic's units squared times phase].
    """

    M: np.ndarray | sp.csr_matrix
    r: np.ndarray
    row_basis: np.ndarray
    index: np.ndarray

    @property
    def n_bases(self) -> int:
        """K."""
        return int(self.index.size)

    def split(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per basis ``(L_k, r_k)``, L_k dense of shape (m_k, P) (views of M when it is dense)."""
        bounds = np.searchsorted(self.row_basis, np.arange(self.n_bases + 1))
        dense = not sp.issparse(self.M)
        return [
            (self.M[a:b] if dense else self.M[a:b].toarray(), self.r[a:b]) for a, b in zip(bounds[:-1], bounds[1:])
        ]

    def regularisation(self) -> float:
        """``rho`` of :class:`~psmkit.convex.WeightedQP` for these terms: REGULARISATION times the
        mean diagonal of the unweighted Hessian ``sum_k L_k^T L_k``."""
        squares = self.M.multiply(self.M) if sp.issparse(self.M) else self.M**2
        diagonal = np.asarray(squares.sum(axis=0)).ravel()
        return REGULARISATION * max(float(diagonal.mean()) if diagonal.size else 0.0, 1e-12)

    def weighted(self, weights: np.ndarray) -> StackedTerms:
        """One term ``||L p - r||^2 = sum_k w_k ||L_k p - r_k||^2`` (weights shape (K,)), same storage.

        For a single solve with known weights: the QP then keeps one Gram matrix per
        block instead of one per basis (at n = 30, s = 20 those were 160 MB of copies).
        """
        root = np.sqrt(np.asarray(weights, dtype=float))[self.row_basis]
        M = sp.diags(root) @ self.M if sp.issparse(self.M) else root[:, None] * self.M
        return StackedTerms(sp.csr_matrix(M) if sp.issparse(M) else M, root * self.r, np.zeros(self.r.size, dtype=int), np.zeros(1, dtype=int))

    def folded(self, weights: np.ndarray, free: np.ndarray, columns: np.ndarray, values: np.ndarray) -> StackedTerms:
        """One term over the ``free`` columns with ``p[columns] = values`` held and the
        ``weights`` (shape (K,)) folded in: ``sum_k w_k ||L_k p - r_k||^2`` as ``||L p_free - r||^2``
        (the timing stage's QP; no re-solve with other weights follows it)."""
        root = np.sqrt(np.asarray(weights, dtype=float))[self.row_basis]
        if sp.issparse(self.M):
            scaled = sp.diags(root) @ self.M
            M = scaled.tocsc()[:, free].toarray()
            r = root * self.r - scaled @ _spread(columns, values, self.M.shape[1])
        else:
            M = root[:, None] * self.M[:, free]
            r = root * (self.r - self.M[:, columns] @ values)
        return StackedTerms(M, r, np.zeros(self.r.size, dtype=int), np.zeros(1, dtype=int))


def _spread(columns: np.ndarray, values: np.ndarray, size: int) -> np.ndarray:
    full = np.zeros(size)
    full[columns] = values
    return full


def _uses_default_quadratic(family: BasisObjective) -> bool:
    return type(family).model_quadratic is BasisObjective.model_quadratic


def stacked_terms(model: PhaseSpaceModel, space: PSMSpace, sparse: bool | None = None) -> StackedTerms:
    """The model-side terms of ``model`` in the bound ``space``, stacked (see the module docstring).

    ``sparse``: CSR (True) or dense (False) M; default dense up to ``DENSE_LIMIT`` parameters.

    Raises
    ------
    ConfigError
        If a model-side basis' family gives no ``model_quadratic`` (as ``model.terms`` does).
    """
    P = space.n_params
    sparse = P > DENSE_LIMIT if sparse is None else bool(sparse)
    index: list[int] = []
    groups: dict[tuple[str, int | None], list[int]] = {}  # positions in index, per map
    other: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    for k, basis in enumerate(model.bases):
        if not basis.model_side:
            continue
        family = model._family_of(k)
        position = len(index)
        index.append(k)
        if family.model_side and _uses_default_quadratic(family):
            groups.setdefault((basis.characteristic, basis.dim), []).append(position)
            continue
        quadratic = family.model_quadratic(basis, space)
        if quadratic is None:
            raise ConfigError(
                f"objective {family.name!r} gave no model_quadratic for its model-side basis {basis.name!r}"
            )
        L, r = quadratic
        other[position] = (L.toarray() if sp.issparse(L) else np.asarray(L, dtype=float), np.asarray(r, dtype=float))
    K = len(index)
    counts = np.full(K, QUADRATURE_NODES)
    for position, (L, _) in other.items():
        counts[position] = L.shape[0]
    offsets = np.concatenate([[0], np.cumsum(counts)])
    m = int(offsets[-1])
    r = np.zeros(m)
    row_basis = np.repeat(np.arange(K), counts)
    pieces: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []  # rows (m_g, 1), columns, values (m_g, w)
    for (characteristic, dim), positions in groups.items():
        domains = np.array([space.segment_domain(model.bases[index[i]].segment) for i in positions]).reshape(-1, 2)
        low, high = domains[:, 0], domains[:, 1]
        half = 0.5 * (high - low)
        empty = high <= low
        # segment_quadrature, for every basis of the group at once
        nodes = np.where(empty[:, None], low[:, None], low[:, None] + half[:, None] * (_GL_NODES + 1.0))
        weights = np.where(empty[:, None], 0.0, half[:, None] * _GL_WEIGHTS)
        columns, values, b = space.compact_map(characteristic, dim, nodes.ravel())
        root = np.sqrt(weights.ravel())
        rows = (offsets[positions][:, None] + np.arange(QUADRATURE_NODES)).ravel()
        targets = np.concatenate(
            [space.desired(model.bases[index[i]], nodes[g]) for g, i in enumerate(positions)]
        ) if positions else np.zeros(0)
        r[rows] = root * (targets - b)
        pieces.append((rows[:, None], columns, root[:, None] * values))
    for position, (L, target) in other.items():
        rows = np.arange(offsets[position], offsets[position + 1])
        r[rows] = target
        pieces.append((rows[:, None], np.broadcast_to(np.arange(P), L.shape), L))
    M = assemble_rows(pieces, m, P, sparse)
    return StackedTerms(M, r, row_basis, np.array(index, dtype=int))


def assemble_rows(
    pieces: list[tuple[np.ndarray, np.ndarray, np.ndarray]], m: int, n_params: int, sparse: bool
) -> np.ndarray | sp.csr_matrix:
    """An (m, P) matrix from compact pieces ``(rows (m_g, 1), columns (m_g, w), values (m_g, w))``:
    ``A[rows[i], columns[i, j]] = values[i, j]`` (each row's columns distinct), dense or CSR."""
    if not sparse:
        A = np.zeros((m, n_params))
        for rows, columns, values in pieces:
            A[rows, columns] = values
        return A
    kept = [(np.broadcast_to(rows, values.shape), columns, values, values != 0) for rows, columns, values in pieces]
    if not kept:
        return sp.csr_matrix((m, n_params))
    return sp.csr_matrix(
        (
            np.concatenate([v[nz] for _, _, v, nz in kept]),
            (np.concatenate([a[nz] for a, _, _, nz in kept]), np.concatenate([c[nz] for _, c, _, nz in kept])),
        ),
        shape=(m, n_params),
    )


def energy_floor(
    x_start: float, x_goal: float, energy_start: float, eps: float, phases: np.ndarray, goal_energy: float | None
) -> tuple[np.ndarray, np.ndarray]:
    """The phases (shape (m',), a prefix of ``phases``) and lower bounds [rad^2/s^2] of the
    structural rows ``xdot^2 >= floor``: ``eps``, lowered near a start at rest and, with a goal
    energy below ``eps`` (``goal_energy``, None for a free final speed), near the goal."""
    floor = np.full(phases.shape, eps)
    if energy_start < eps:
        # A start at rest: with u(x_I) >= eps, xdot^2 can only rise as E_I + 2 eps (x - x_I), so
        # xdot^2 >= eps cannot hold arbitrarily close to x_I (a finer grid would always fail).
        floor = np.minimum(floor, energy_start + 2.0 * eps * (phases - x_start))
    if goal_energy is not None and goal_energy < eps:
        # Ending at rest: xdot^2 falls to the goal value, at least as steeply as u = -eps makes it.
        phases = phases[phases < x_goal - 1e-9 * max(1.0, abs(x_goal))]
        floor = np.minimum(floor[: phases.size], goal_energy + 2.0 * eps * (x_goal - phases))
    return phases, floor
