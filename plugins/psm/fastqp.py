"""The fast re-solve path: a weighted QP built once and re-solved directly as the weights change.

:class:`psmkit.convex.WeightedQP` models the problem in CVXPY; weight learning
re-solves it hundreds of times with new weights, where CVXPY's canonicalisation
and its PROXQP interface (which densifies every call) dominate. :class:`FastQP`
takes the same terms and constraint blocks and keeps

- the stacked map ``M`` (the rows of every ``L_k``; sparse beyond
  :data:`DENSE_LIMIT` parameters) and ``r``, for the basis values;
- the decoupled blocks of the problem: variables linked by a basis or a
  constraint row form one block (connected components), each with the Gram
  matrices ``M_k^T M_k`` and ``M_k^T r_k`` of the bases that touch it, so a
  block's ``H(w)`` and ``g(w)`` are one weighted sum each (a block touches the
  bases of one coordinate, never one dense Gram matrix per basis over all P);
- for the equality-only blocks (the PSM's ``n - 1`` lateral blocks), their
  equalities factorised once: ``x = x0 + Z y`` (least-norm ``x0``, orthonormal
  null-space basis ``Z``), with the per-basis Gram matrices projected on ``Z``.
  A re-solve is a weighted sum and an ``R x R`` solve per block (R = 6 for the
  built-in model, against a 34-row KKT system), blocks of one size batched;
- the timing block ``(k, c)`` with the inequalities: the KKT system of the
  previous optimal active set (only H and g change), kept when every KKT
  condition holds, else a few primal-dual active-set steps, else
  ``proxsuite.proxqp.dense`` warm-started from its previous result
  (proxsuite 0.8.0 crashes if that warm start is enabled before the first
  solve, so the first solve is cold), and where ProxQP does not finish
  within :data:`PROXQP_MAX_ITER` iterations, Clarabel's interior point;
  either result is then polished by active-set steps from its active set.

It minimises the same objective as :class:`~psmkit.convex.WeightedQP`,
``sum_k w_k ||L_k p - r_k||^2 + rho ||p||^2`` with the same ``rho``, and
offers the exact sensitivity of the optimum to the weights
(:meth:`FastQP.weight_gradient`), through the KKT system of the equalities and
the active inequalities (on equality-only blocks through the same null space).

Notation
--------
P : parameters; K : bases; m : stacked rows of all ``L_k``.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.linalg.lapack import dgesv as _gesv
from scipy.linalg.lapack import dposv as _posv
from scipy.sparse.csgraph import connected_components

from psmkit.convex import REGULARISATION, QPSolution
from psmkit.errors import ConfigError, InfeasibleError, SolverError
from psmkit.interfaces import LinearConstraints
from psmkit.threads import one_blas_thread

__all__ = ["FastQP", "QPBlock", "one_blas_thread"]

log = logging.getLogger("psmkit.fastqp")

#: Largest number of parameters for which the stacked map M is kept dense.
DENSE_LIMIT = 500
#: Finite stand-in for an infinite bound (proxsuite takes finite arrays).
_INFINITE = 1e20
#: Multipliers above this (relative to the largest) mark an active inequality.
_ACTIVE = 1e-9
#: ProxQP's outer and inner iteration limits on a block. Forced onto ProxQP, the built-in
#: exercises' timing blocks take at most 10 outer and 14 inner iterations; the badly scaled
#: block of a very slow plan (the published zero desired values on a recording: 141 s of
#: motion) took 5,000 outer and 2.2 million inner iterations, 50 s, where Clarabel's
#: interior point took 14 iterations, 2 ms. Past these limits the block goes to Clarabel,
#: and stays there for its later solves.
PROXQP_MAX_ITER = 100
PROXQP_MAX_ITER_IN = 100


@dataclass
class QPBlock:
    """One decoupled block of variables with its basis rows and constraint rows.

    columns : (P_b,) parameter indices. rows : (m_b,) stacked basis rows touching them.
    A_eq, b_eq : equalities on the block. C, lower, upper : inequalities (may be empty).
    bases : (K_b,) the bases with rows in the block; gram (K_b, P_b, P_b) and linear
    (K_b, P_b) their ``M_k^T M_k`` and ``M_k^T r_k`` on the block, so that a block's
    ``H(w)`` and ``g(w)`` are one weighted sum each (no pass over the rows per solve).
    """

    columns: np.ndarray
    rows: np.ndarray
    M: np.ndarray
    A_eq: np.ndarray
    b_eq: np.ndarray
    C: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    labels: list[str]
    bases: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    gram: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 0)))
    linear: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    #: Tolerance of the inequality check, per row.
    slack: np.ndarray = field(default_factory=lambda: np.zeros(0))
    #: The last optimal active set (rows of C) and their bounds (+1 upper, -1 lower).
    active: np.ndarray | None = None
    side: np.ndarray | None = None

    def __post_init__(self) -> None:
        finite = np.where(np.abs(self.upper) < _INFINITE, self.upper, self.lower)
        self.slack = 1e-9 * np.maximum(1.0, np.abs(finite))
        self.high, self.low = self.upper + self.slack, self.lower - self.slack
        self.diagonal = np.diag_indices(self.columns.size)
        #: ProxQP's form ``H = 2 (sum_k w_k G_k + rho I)``, ``g = -2 sum_k w_k c_k`` as two products.
        n = self.columns.size
        self.hessian_terms = 2.0 * self.gram.reshape(self.gram.shape[0], n * n)
        self.gradient_terms = -2.0 * self.linear
        #: The KKT matrix and right-hand side of the last optimal active set (H, g filled per solve).
        self.warm: tuple | None = None

    @property
    def has_inequalities(self) -> bool:
        """Whether the block needs an iterative QP solver (else one KKT solve)."""
        return self.C.shape[0] > 0


@dataclass
class _NullSpaceGroup:
    """Equality-only blocks of one size, solved together in their equalities' null spaces.

    The equalities ``A_eq x = b_eq`` of a block do not change with the weights, so
    they are factorised once: ``x = x0 + Z y`` with ``x0`` the least-norm solution
    and ``Z`` (P_b, R) an orthonormal null-space basis (``Z^T x0 = 0``). The block's
    objective is then ``y^T (sum_k w_k A_k + rho I) y + 2 y^T sum_k w_k b_k + const``
    with ``A_k = Z^T M_k^T M_k Z`` and ``b_k = Z^T M_k^T (M_k x0 - r_k)`` kept per
    basis: a re-solve is one weighted sum and one R x R solve per block, all blocks of
    the group in one batched call.

    blocks : (B,) indices into :attr:`FastQP.blocks`; columns, offset : (B, P_b);
    null : (B, P_b, R); bases : (B, K_g), padded with the index of a zero weight;
    gram : (B, K_g, R * R); linear : (B, K_g, R).
    """

    blocks: np.ndarray
    columns: np.ndarray
    offset: np.ndarray
    null: np.ndarray
    bases: np.ndarray
    gram: np.ndarray
    linear: np.ndarray
    regularisation: np.ndarray

    @property
    def rank(self) -> int:
        """R, the free directions of each block."""
        return int(self.null.shape[2])

    def __post_init__(self) -> None:
        B, R = self.null.shape[0], self.null.shape[2]
        self._shape = (B, R, R)
        self._stacked = np.concatenate([self.gram, self.linear], axis=2)  # one product per re-solve

    def reduced_system(self, padded: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``sum_k w_k A_k + rho I`` (B, R, R) and ``sum_k w_k b_k`` (B, R) for weights
        ``padded`` (K + 1,: the last one 0)."""
        B, R, _ = self._shape
        both = (padded[self.bases][:, None, :] @ self._stacked)[:, 0, :]
        return both[:, : R * R].reshape(B, R, R) + self.regularisation, both[:, R * R :]


def _as_slice(index: np.ndarray) -> slice | np.ndarray:
    """``index`` (sorted, distinct) as a slice when it is a contiguous run (a view, not a gather)."""
    if index.size and int(index[-1]) - int(index[0]) + 1 == index.size:
        return slice(int(index[0]), int(index[-1]) + 1)
    return index


def _take(A: np.ndarray | sp.csr_matrix, rows: np.ndarray, columns: np.ndarray) -> np.ndarray:
    """The dense block ``A[rows][:, columns]`` (a copy); blocks are mostly contiguous runs
    of rows and columns, taken by slicing (np.ix_ cost more than the rest of a small split)."""
    picked = A[_as_slice(rows)]
    picked = picked[:, _as_slice(columns)]
    if sp.issparse(picked):
        return picked.toarray()
    return np.array(picked, dtype=float)


def _dense_parts(
    csr: sp.csr_matrix, keys: np.ndarray, label: np.ndarray, n_blocks: int, repeat: int = 1
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Split a sparse matrix into dense blocks in one pass over its nonzeros.

    Row i goes to part ``keys[i]`` (-1: none), part k holds the columns of block
    ``k // repeat`` (``label == k // repeat``, columns sorted, blocks numbered 0..B-1).
    Returns per part its rows (ascending) and the dense block ``csr[rows][:, columns]``.
    """
    columns_of = [np.flatnonzero(label == b) for b in range(n_blocks)]
    position = np.zeros(label.size, dtype=int)
    for columns in columns_of:
        position[columns] = np.arange(columns.size)
    order = np.argsort(keys, kind="stable")  # each part's rows together, ascending
    ordered = csr[order]
    ordered.sum_duplicates()  # the scatter below assigns, it does not add
    bounds = np.searchsorted(keys[order], np.arange(-1, n_blocks * repeat + 1))  # part k: bounds[k+1]..bounds[k+2]
    parts = []
    for k in range(n_blocks * repeat):
        a, b = int(bounds[k + 1]), int(bounds[k + 2])
        dense = np.zeros((b - a, columns_of[k // repeat].size))
        start, stop = ordered.indptr[a], ordered.indptr[b]
        local = np.repeat(np.arange(b - a), np.diff(ordered.indptr[a : b + 1]))
        # a row of part k has its nonzeros in block k // repeat only (the blocks are its components)
        dense[local, position[ordered.indices[start:stop]]] = ordered.data[start:stop]
        parts.append((order[a:b], dense))
    return parts


def _component_labels(linked: np.ndarray) -> np.ndarray:
    """Connected components of a small symmetric boolean adjacency (P, P): the smallest
    index each variable reaches, by repeated squaring of the reachability matrix."""
    reach = (linked | np.eye(linked.shape[0], dtype=bool)).astype(float)
    while True:
        wider = ((reach @ reach) > 0).astype(float)
        if np.array_equal(wider, reach):
            return np.argmax(reach, axis=1)
        reach = wider


class FastQP:
    """A weighted least-squares QP with fast warm re-solves.

    Parameters
    ----------
    terms : sequence of (L, r)
        Per basis: L shape (m_k, P) (dense or sparse), r shape (m_k,).
    constraints : sequence of LinearConstraints
        Rows ``lower <= A p <= upper`` on p.
    n_params : int
        P.
    context : str
        Describes the start/goal for error messages.
    decouple : bool
        Split into independent blocks (default). With False the whole problem
        is one ProxQP problem (for comparison).
    eps_abs : float
        ProxQP's absolute tolerance (the same as the CVXPY path's).
    polish : bool
        Re-solve the KKT system of ProxQP's active set exactly (default).
    active_set_steps : int
        Before calling ProxQP, start from the previous optimal active set and
        take up to this many primal-dual active-set steps (one small KKT solve
        each); the result is used only when every KKT condition holds, which
        certifies the exact optimum. Otherwise ProxQP, warm-started. 0: always ProxQP.
    stacked : (M, r, row_basis, K), optional
        The terms already stacked, instead of ``terms`` (pass ``[]``): M shape (m, P)
        (dense or sparse), r shape (m,), row_basis shape (m,) the basis of each row
        (non-decreasing: each basis' rows together) and K the number of bases. The
        planner assembles M sparse from the characteristic maps this way.
    rho : float, optional
        The Tikhonov weight; default REGULARISATION times the mean column norm of M,
        as :class:`~psmkit.convex.WeightedQP` has it (a caller that folds the weights
        into M passes the unweighted problem's value to keep the same objective).
    """

    def __init__(
        self,
        terms: Sequence[tuple[np.ndarray, np.ndarray]],
        constraints: Sequence[LinearConstraints],
        n_params: int,
        context: str = "",
        decouple: bool = True,
        eps_abs: float = 1e-9,
        polish: bool = True,
        active_set_steps: int = 8,
        stacked: tuple[np.ndarray | sp.spmatrix, np.ndarray, np.ndarray, int] | None = None,
        rho: float | None = None,
    ) -> None:
        self.active_set_steps = int(active_set_steps)
        self.n_params = int(n_params)
        self.polish = bool(polish)
        self.context = context
        self.eps_abs = float(eps_abs)
        self.constraint_sets = list(constraints)
        if stacked is not None:
            # (M, r, row_basis) already stacked by the caller (the planner assembles them
            # sparse from the characteristic maps, never as one dense (m_k, P) array per basis)
            M, r, row_basis, n_bases = stacked
            if M.shape[1] != self.n_params or M.shape[0] != r.size or row_basis.shape != r.shape:
                raise ConfigError(f"stacked terms of shape {M.shape}, {r.shape}, {row_basis.shape} for {self.n_params} parameters")
            if row_basis.size and np.any(np.diff(row_basis) < 0):
                raise ConfigError("stacked terms must list each basis' rows together, in basis order")
            # the same storage as from terms: dense up to DENSE_LIMIT parameters, sparse beyond
            if self.n_params <= DENSE_LIMIT:
                self.M = M.toarray() if sp.issparse(M) else np.asarray(M, dtype=float)
            else:
                self.M = sp.csr_matrix(M)
            self.r = np.asarray(r, dtype=float)
            self.row_basis = np.asarray(row_basis, dtype=int)
            self.n_bases = int(n_bases)
            if row_basis.size and not 0 <= row_basis[0] <= row_basis[-1] < self.n_bases:
                raise ConfigError(f"stacked rows name bases outside 0..{self.n_bases - 1}")
        else:
            self._stack_terms(terms)
        if rho is None:
            squares = self.M.multiply(self.M) if sp.issparse(self.M) else self.M**2
            column_norms = np.asarray(squares.sum(axis=0)).ravel()
            rho = REGULARISATION * max(float(column_norms.mean()) if column_norms.size else 0.0, 1e-12)
        self.rho = float(rho)
        filled = [c for c in self.constraint_sets if c.A.shape[0]]
        if any(sp.issparse(c.A) for c in filled) and self.n_params > DENSE_LIMIT:
            # kept sparse: the structural rows of a large model are mostly zeros
            A = sp.vstack([sp.csr_matrix(c.A) for c in filled], format="csr")
        else:
            with_rows = [c.A.toarray() if sp.issparse(c.A) else np.asarray(c.A, dtype=float) for c in filled]
            A = (with_rows[0] if len(with_rows) == 1 else np.vstack(with_rows)) if with_rows else np.zeros((0, self.n_params))
        lower = np.concatenate([c.lower for c in self.constraint_sets]) if self.constraint_sets else np.zeros(0)
        upper = np.concatenate([c.upper for c in self.constraint_sets]) if self.constraint_sets else np.zeros(0)
        labels = [label for c in self.constraint_sets for label in c.labels]
        with one_blas_thread():
            self.blocks = self._split(A, lower, upper, labels, decouple)
            self._groups, self._inequality_blocks, self._infeasible = self._null_space_groups()
        self._solvers: list[object | None] = [None] * len(self.blocks)
        # per block: its feasibility checked; ProxQP gave up on it, Clarabel solves it
        self._checked, self._interior = [False] * len(self.blocks), [False] * len(self.blocks)
        self._last: tuple[np.ndarray, list] | None = None
        self.solves = 0
        self.last_solve_time = 0.0
        self.proxqp_solves = 0
        self.clarabel_solves = 0
        self.active_set_hits = 0

    def _stack_terms(self, terms: Sequence[tuple[np.ndarray, np.ndarray]]) -> None:
        """M, r and row_basis from per-basis terms."""
        for k, (L, _) in enumerate(terms):
            if L.shape[1] != self.n_params:
                raise ConfigError(f"basis term {k} has {L.shape[1]} columns, expected {self.n_params}")
        self.n_bases = len(terms)
        # Dense for the small problems of the built-in models (P <= DENSE_LIMIT), sparse beyond.
        dense = self.n_params <= DENSE_LIMIT
        if not terms:
            self.M = np.zeros((0, self.n_params)) if dense else sp.csr_matrix((0, self.n_params))
        elif dense:
            self.M = np.vstack([L.toarray() if sp.issparse(L) else np.asarray(L, dtype=float) for L, _ in terms])
        else:
            # One COO assembly of every term's nonzeros (a csr_matrix per term cost 0.3 ms each,
            # 1.5 s for the 5073 terms of n = 30, s = 20).
            rows, cols, values, offset = [], [], [], 0
            for L, _ in terms:
                if sp.issparse(L):
                    part = sp.coo_matrix(L)
                    r_, c_, v_ = part.row, part.col, part.data
                else:
                    flat = np.ascontiguousarray(L, dtype=float).ravel()
                    where = np.flatnonzero(flat != 0)  # 10x faster than np.nonzero on floats
                    r_, c_ = np.divmod(where, self.n_params)
                    v_ = flat[where]
                rows.append(r_ + offset)
                cols.append(c_)
                values.append(v_)
                offset += L.shape[0]
            self.M = sp.csr_matrix(
                (np.concatenate(values), (np.concatenate(rows), np.concatenate(cols))), shape=(offset, self.n_params)
            )
        self.r = np.concatenate([np.asarray(r, dtype=float) for _, r in terms]) if terms else np.zeros(0)
        self.row_basis = np.repeat(np.arange(self.n_bases), [L.shape[0] for L, _ in terms]).astype(int)

    @classmethod
    def from_weighted_qp(cls, qp: object, decouple: bool = True) -> FastQP:
        """The fast path of an existing :class:`~psmkit.convex.WeightedQP` (same terms and rows)."""
        terms = list(zip(qp._L, qp._r))  # noqa: SLF001 - same package, same problem data
        return cls(terms, qp.constraint_sets, qp.n_params, qp.context, decouple)

    # -- structure ----------------------------------------------------------------
    def _split(self, A, lower, upper, labels, decouple: bool) -> list[QPBlock]:
        P = self.n_params
        sparse = sp.issparse(self.M)
        pattern = self.M != 0
        constraint_pattern = A != 0
        if not decouple:
            label = np.zeros(P, dtype=int)
        elif sparse:
            # Variables are linked when a basis row or a constraint row holds both.
            incidence = sp.vstack([pattern, sp.csr_matrix(constraint_pattern)]).astype(float)
            _, label = connected_components((incidence.T @ incidence) != 0, directed=False)
        else:
            # rows repeat their patterns (a basis' quadrature rows, the grid inequalities): the
            # distinct patterns link the same variables
            rows = np.ascontiguousarray(np.vstack([pattern, constraint_pattern]))
            _, first = np.unique(rows.view(np.dtype((np.void, rows.shape[1]))), return_index=True)
            distinct = rows[first].astype(float)
            label = _component_labels((distinct.T @ distinct) != 0)
        equal = lower == upper
        # Every row lies in one block (its variables are linked by it): the block of any of its
        # columns. A row without nonzeros (an empty basis row) belongs to none.
        if sparse:
            csr = self.M.tocsr()
            filled = np.diff(csr.indptr) > 0
            basis_rows = np.full(csr.shape[0], -1)
            basis_rows[filled] = label[csr.indices[csr.indptr[:-1][filled]]]
        else:
            basis_rows = np.where(pattern.any(axis=1), label[np.argmax(pattern, axis=1)], -1)
        if sp.issparse(constraint_pattern):
            held = constraint_pattern.tocsr()
            has = np.diff(held.indptr) > 0
            constraint_rows = np.full(held.shape[0], -1)
            constraint_rows[has] = label[held.indices[held.indptr[:-1][has]]]
        else:
            constraint_rows = (
                np.where(constraint_pattern.any(axis=1), label[np.argmax(constraint_pattern, axis=1)], -1)
                if A.shape[0] else np.zeros(0, dtype=int)
            )
        blocks = []
        components = np.unique(label)
        if sparse:
            # Only each block's rows are densified (never the whole M beyond DENSE_LIMIT), all
            # blocks in one pass over the nonzeros (a scipy gather per block cost 45 ms at P = 2224).
            n_blocks = components.size
            basis_parts = _dense_parts(csr, basis_rows, label, n_blocks)
            constraint_keys = np.where(constraint_rows >= 0, 2 * constraint_rows + (~equal).astype(int), -1)
            constraint_parts = _dense_parts(sp.csr_matrix(A), constraint_keys, label, n_blocks, repeat=2)
        for c in components:
            columns = np.flatnonzero(label == c)
            if sparse:
                touched, sub = basis_parts[c]
                (eq_rows, A_eq), (in_rows, C) = constraint_parts[2 * c], constraint_parts[2 * c + 1]
            else:
                touched = np.flatnonzero(basis_rows == c)
                sub = _take(self.M, touched, columns)
                inside = constraint_rows == c
                eq_rows = np.flatnonzero(inside & equal)
                in_rows = np.flatnonzero(inside & ~equal)
                A_eq, C = _take(A, eq_rows, columns), _take(A, in_rows, columns)
            # per-basis Gram matrices and linear terms: the rows of M are grouped by basis
            # (row_basis is non-decreasing), so one sum of outer products per run of rows
            owner = self.row_basis[touched]
            if owner.size:
                starts = np.flatnonzero(np.concatenate([[True], owner[1:] != owner[:-1]]))
                bases = owner[starts]
                counts = np.diff(np.append(starts, owner.size))
                target = self.r[touched]
                if np.all(counts == counts[0]):  # every basis has as many rows: batched products
                    stacked = sub.reshape(bases.size, counts[0], columns.size)
                    gram = np.swapaxes(stacked, 1, 2) @ stacked
                    linear = (np.swapaxes(stacked, 1, 2) @ target.reshape(bases.size, counts[0], 1))[..., 0]
                else:
                    gram = np.add.reduceat(sub[:, :, None] * sub[:, None, :], starts, axis=0)
                    linear = np.add.reduceat(sub * target[:, None], starts, axis=0)
            else:
                bases = np.zeros(0, dtype=int)
                gram, linear = np.zeros((0, columns.size, columns.size)), np.zeros((0, columns.size))
            blocks.append(
                QPBlock(
                    columns=columns,
                    rows=touched,
                    M=sub,
                    A_eq=A_eq,
                    b_eq=lower[eq_rows],
                    C=C,
                    lower=np.clip(lower[in_rows], -_INFINITE, _INFINITE),
                    upper=np.clip(upper[in_rows], -_INFINITE, _INFINITE),
                    labels=[labels[i] for i in in_rows],
                    bases=bases,
                    gram=gram,
                    linear=linear,
                )
            )
        return blocks

    def _null_space_groups(self) -> tuple[list[_NullSpaceGroup], list[int], str | None]:
        """Factorise the equalities of every equality-only block once; group blocks of one size."""
        reduced: dict[tuple[int, int], list[tuple[int, np.ndarray, np.ndarray]]] = {}
        inequality, infeasible = [], None
        for index, block in enumerate(self.blocks):
            if block.has_inequalities:
                inequality.append(index)
                continue
            n = block.columns.size
            if block.A_eq.shape[0]:
                u, sigma, vt = np.linalg.svd(block.A_eq, full_matrices=True)
                tolerance = max(block.A_eq.shape) * np.finfo(float).eps * float(sigma.max(initial=0.0))
                rank = int(np.sum(sigma > tolerance))
                offset = vt[:rank].T @ ((u[:, :rank].T @ block.b_eq) / sigma[:rank])
                null = vt[rank:].T
                residual = float(np.abs(block.A_eq @ offset - block.b_eq).max())
                if not residual <= 1e-7 * max(1.0, float(np.abs(block.b_eq).max(initial=0.0))) and infeasible is None:
                    infeasible = (
                        f"the equality constraints cannot all hold ({self._where()}); residual {residual:.3g}"
                    )
            else:
                offset, null = np.zeros(n), np.eye(n)
            reduced.setdefault((n, null.shape[1]), []).append((index, offset, null))
        groups = []
        for (n, rank), members in reduced.items():
            width = max(self.blocks[i].bases.size for i, _, _ in members)
            B = len(members)
            bases = np.full((B, width), self.n_bases, dtype=int)
            gram = np.zeros((B, width, rank * rank))
            linear = np.zeros((B, width, rank))
            for b, (index, offset, null) in enumerate(members):
                block = self.blocks[index]
                K_b = block.bases.size
                bases[b, :K_b] = block.bases
                projected = null.T @ block.gram @ null  # (K_b, R, R)
                gram[b, :K_b] = projected.reshape(K_b, rank * rank)
                linear[b, :K_b] = (block.gram @ offset - block.linear) @ null
            groups.append(
                _NullSpaceGroup(
                    blocks=np.array([i for i, _, _ in members]),
                    columns=np.array([self.blocks[i].columns for i, _, _ in members]).reshape(B, n),
                    offset=np.array([o for _, o, _ in members]).reshape(B, n),
                    null=np.array([z for _, _, z in members]).reshape(B, n, rank),
                    bases=bases,
                    gram=gram,
                    linear=linear,
                    regularisation=self.rho * np.eye(rank),
                )
            )
        return groups, inequality, infeasible

    def _block_system(self, block: QPBlock, row_weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """ProxQP's ``H`` and ``g`` (``1/2 p^T H p + g^T p``) of one block, from per-row weights."""
        weights = row_weights[block.rows]
        weighted = block.M * weights[:, None]
        H = 2.0 * (block.M.T @ weighted)
        H[block.diagonal] += 2.0 * self.rho
        g = -2.0 * (weighted.T @ self.r[block.rows])
        return H, g

    def _block_hessian(self, block: QPBlock, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The same ``H`` and ``g`` from the per-basis weights (K,), by the block's Gram matrices."""
        n = block.columns.size
        w = weights[block.bases]
        H = (w @ block.hessian_terms).reshape(n, n)
        H[block.diagonal] += 2.0 * self.rho
        return H, w @ block.gradient_terms

    # -- solving ------------------------------------------------------------------
    def basis_values(self, p: np.ndarray) -> np.ndarray:
        """``||L_k p - r_k||^2`` for every basis, shape (K,)."""
        residual = self.M @ p - self.r
        return np.bincount(self.row_basis, residual**2, minlength=self.n_bases)

    def _check(self, weights: np.ndarray) -> np.ndarray:
        weights = np.asarray(weights, dtype=float)
        if weights.shape != (self.n_bases,) or not np.isfinite(weights).all() or (weights < 0).any():
            raise ConfigError(
                f"weights must be {self.n_bases} finite nonnegative numbers, got shape {weights.shape}"
                + (f" with min {np.min(weights):.3g}" if weights.size else "")
            )
        return weights

    def solve_params(self, weights: np.ndarray) -> np.ndarray:
        """The optimal parameters for ``weights`` (shape (K,)), shape (P,).

        Raises
        ------
        InfeasibleError
            If the constraints cannot all hold.
        SolverError
            If neither ProxQP nor, past its iteration limits, Clarabel solves a block.
        """
        weights = self._check(weights)
        if self._infeasible is not None:
            raise InfeasibleError(self._infeasible)
        began = time.perf_counter()
        p = np.zeros(self.n_params)
        padded = np.append(weights, 0.0)
        systems: list[np.ndarray | None] = []
        for group in self._groups:
            if group.rank:
                hessian, linear = group.reduced_system(padded)
                step = np.linalg.solve(hessian, -linear[..., None])
                p[group.columns] = group.offset + (group.null @ step)[..., 0]
                systems.append(hessian)
            else:
                p[group.columns] = group.offset
                systems.append(None)
        for index in self._inequality_blocks:
            block = self.blocks[index]
            H, g = self._block_hessian(block, weights)
            p[block.columns] = self._solve_inequality_block(index, block, H, g)
            systems.append(H)
        # kept for weight_gradient, which follows a solve with the same weights
        self._last = (weights.copy(), systems)
        self.last_solve_time = time.perf_counter() - began
        self.solves += 1
        return p

    def solve(self, weights: np.ndarray) -> QPSolution:
        """Solve for ``weights``: the same result type as :meth:`psmkit.convex.WeightedQP.solve`."""
        weights = self._check(weights)
        p = self.solve_params(weights)
        values = self.basis_values(p)
        return QPSolution(p, values, float(weights @ values), self.last_solve_time, "optimal")

    @staticmethod
    def _kkt_solve(H: np.ndarray, rows: np.ndarray, g: np.ndarray, rhs_rows: np.ndarray) -> np.ndarray:
        """``[H rows^T; rows 0] [x; lambda] = [-g; rhs_rows]`` by LAPACK directly (these systems
        have a few to a few dozen unknowns: numpy's wrapper cost more than the solve).

        Raises numpy.linalg.LinAlgError when the system is singular.
        """
        n, m = H.shape[0], rows.shape[0]
        if m == 0:
            _, solution, info = _posv(H, -g)
            if info == 0:
                return solution
            _, _, solution, info = _gesv(H, -g)
        else:
            kkt = np.zeros((n + m, n + m))
            kkt[:n, :n] = H
            kkt[:n, n:] = rows.T
            kkt[n:, :n] = rows
            _, _, solution, info = _gesv(kkt, np.concatenate([-g, rhs_rows]))
        if info != 0:
            raise np.linalg.LinAlgError("singular KKT system")
        return solution

    def _active_set_search(
        self, block: QPBlock, H: np.ndarray, g: np.ndarray, active: np.ndarray, side: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """A few primal-dual active-set steps from a guess; the exact optimum or None.

        Each step solves the KKT system of the equalities and the active rows;
        a multiplier of the wrong sign drops its row, else the most violated
        inequality joins. Returned only once every KKT condition holds.
        """
        active, side = [int(i) for i in active], [float(v) for v in side]
        n, n_eq = H.shape[0], block.A_eq.shape[0]
        C, upper, lower = block.C, block.upper, block.lower
        high, low = block.high, block.low
        steps = self.active_set_steps if block.active is not None else max(self.active_set_steps, 2 * n + 4)
        for _step in range(steps):
            rows_active = np.array(active, dtype=int)
            signs = np.array(side)
            if active:
                bound = np.where(signs > 0, upper[rows_active], lower[rows_active])
                rows = np.vstack([block.A_eq, C[rows_active]]) if n_eq else C[rows_active]
                rhs = np.concatenate([block.b_eq, bound]) if n_eq else bound
            else:
                rows, rhs = block.A_eq, block.b_eq
            try:
                solution = self._kkt_solve(H, rows, g, rhs)
            except np.linalg.LinAlgError:
                return None
            if not np.isfinite(solution).all():
                return None
            x = solution[:n]
            if active:
                multipliers = solution[n + n_eq :] * signs
                worst = int(np.argmin(multipliers))
                if multipliers[worst] < -1e-9 * max(1.0, float(np.abs(multipliers).max())):
                    del active[worst], side[worst]
                    continue
            values = C @ x
            over = values - high
            under = low - values
            violation = np.maximum(over, under)
            row = int(np.argmax(violation))
            if violation[row] <= 0:
                return x, rows_active, signs
            if row in active:
                return None
            active.append(row)
            side.append(1.0 if over[row] > under[row] else -1.0)
        return None

    def _warm_solve(self, block: QPBlock, H: np.ndarray, g: np.ndarray) -> np.ndarray | None:
        """The KKT solve of the previous optimal active set, kept when every KKT condition
        holds (multipliers of the right sign, no inequality violated), else None.

        The first step of :meth:`_active_set_search` from that set, with its KKT matrix
        kept between solves (only H and g change): the common case of a re-solve.
        """
        n, n_eq = H.shape[0], block.A_eq.shape[0]
        if block.warm is None or block.warm[0] is not block.active:
            active = block.active
            bound = np.where(block.side > 0, block.upper[active], block.lower[active])
            rows = np.vstack([block.A_eq, block.C[active]])
            m = rows.shape[0]
            kkt = np.zeros((n + m, n + m))
            kkt[:n, n:] = rows.T
            kkt[n:, :n] = rows
            block.warm = (active, kkt, np.concatenate([np.zeros(n), block.b_eq, bound]), m)
        _, kkt, rhs, m = block.warm
        if m == 0:
            _, x, info = _posv(H, -g)
        else:
            kkt[:n, :n] = H
            rhs[:n] = -g
            _, _, solution, info = _gesv(kkt, rhs)
            x = solution[:n]
            if info == 0 and block.active.size:
                multipliers = solution[n + n_eq :] * block.side
                if multipliers.min() < -1e-9 * max(1.0, float(np.abs(multipliers).max())):
                    return None
        if info != 0:
            return None
        values = block.C @ x
        # NaN fails both comparisons, so a non-finite solution is never kept
        if not ((values <= block.high) & (values >= block.low)).all():
            return None
        return x

    def _solve_inequality_block(self, index: int, block: QPBlock, H: np.ndarray, g: np.ndarray) -> np.ndarray:
        if self.active_set_steps and block.active is not None:
            x = self._warm_solve(block, H, g)
            if x is not None:
                self.active_set_hits += 1
                return x
        if self.active_set_steps:
            # From the previous optimal active set, or on a first solve from none: small
            # blocks with few active rows are solved exactly in a few KKT steps, also
            # where weights near zero leave ProxQP thousands of iterations.
            guess = (block.active, block.side) if block.active is not None else (np.zeros(0, int), np.zeros(0))
            found = self._active_set_search(block, H, g, *guess)
            if found is not None:
                block.active, block.side = found[1], found[2]
                self.active_set_hits += 1
                return found[0]
        if not self._checked[index]:
            self._check_feasible(block)
            self._checked[index] = True
        if self._interior[index]:
            x, z = self._solve_clarabel(block, H, g)
        else:
            x, z = self._solve_proxqp(index, block, H, g)
        scale = max(float(np.abs(z).max(initial=0.0)), 1e-300)
        active = np.flatnonzero(np.abs(z) > _ACTIVE * scale)
        side = np.sign(z[active])
        block.active, block.side = active, side
        if self.polish:
            # ProxQP stops at its tolerance, where directions only the tiny
            # regularisation fixes stay loose: from its active set, solve exactly.
            found = self._active_set_search(block, H, g, active, side)
            if found is not None:
                block.active, block.side = found[1], found[2]
                return found[0]
        return x

    def _where(self) -> str:
        """The constraint sets and the context, as :class:`~psmkit.convex.WeightedQP` names them."""
        sets = ", ".join(sorted({c.source for c in self.constraint_sets if c.source})) or "structural only"
        return f"constraint sets: {sets}; {self.context}" if self.context else f"constraint sets: {sets}"

    def _check_feasible(self, block: QPBlock) -> None:
        """Raise InfeasibleError when the block's rows admit no point (an LP, HiGHS).

        Run once per block before its first ProxQP solve (the active-set steps found no
        optimum): on an infeasible timing block ProxQP's infeasibility test did not fire
        (40,000 iterations, 17 s, then "max iterations"), while HiGHS decides it at once.
        """
        from scipy.optimize import linprog

        finite_upper, finite_lower = block.upper < _INFINITE, block.lower > -_INFINITE
        A_ub = np.vstack([block.C[finite_upper], -block.C[finite_lower]])
        b_ub = np.concatenate([block.upper[finite_upper], -block.lower[finite_lower]])
        n_eq = block.A_eq.shape[0]
        result = linprog(
            np.zeros(block.columns.size), A_ub=A_ub if A_ub.shape[0] else None, b_ub=b_ub if A_ub.shape[0] else None,
            A_eq=block.A_eq if n_eq else None, b_eq=block.b_eq if n_eq else None,
            bounds=(None, None), method="highs",
        )
        if result.status == 2:
            raise InfeasibleError(f"the constraints cannot all hold ({self._where()}); HiGHS: primal infeasible")

    def _solve_proxqp(self, index: int, block: QPBlock, H: np.ndarray, g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        from proxsuite import proxqp

        solver = self._solvers[index]
        if solver is None:
            n, n_eq, n_in = H.shape[0], block.A_eq.shape[0], block.C.shape[0]
            solver = proxqp.dense.QP(n, n_eq, n_in)
            solver.settings.eps_abs = self.eps_abs
            solver.settings.eps_rel = 0.0
            solver.settings.max_iter = PROXQP_MAX_ITER
            solver.settings.max_iter_in = PROXQP_MAX_ITER_IN
            # proxsuite's infeasibility thresholds default to 1e-4, the size of the PSM's
            # xdot^2 >= eps rows: feasible problems would be reported infeasible.
            solver.settings.eps_primal_inf = 1e-10
            solver.settings.eps_dual_inf = 1e-10
            solver.settings.verbose = False
            solver.init(
                H, g,
                block.A_eq if n_eq else None, block.b_eq if n_eq else None,
                block.C, block.lower, block.upper,
            )
            solver.solve()
            # Only now: proxsuite 0.8.0 crashes if this is set before the first solve.
            solver.settings.initial_guess = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            self._solvers[index] = solver
        else:
            solver.update(H=H, g=g)
            solver.solve()
        self.proxqp_solves += 1
        status = solver.results.info.status
        if status == proxqp.QPSolverOutput.PROXQP_PRIMAL_INFEASIBLE:
            raise InfeasibleError(f"the constraints cannot all hold ({self._where()}); ProxQP: primal infeasible")
        if status == proxqp.QPSolverOutput.PROXQP_MAX_ITER_REACHED:
            self._solvers[index], self._interior[index] = None, True
            return self._solve_clarabel(block, H, g)
        if status != proxqp.QPSolverOutput.PROXQP_SOLVED:
            raise SolverError(f"ProxQP did not solve the QP ({self._where()}): status {status}")
        return np.asarray(solver.results.x, dtype=float).copy(), np.asarray(solver.results.z, dtype=float).copy()

    def _solve_clarabel(self, block: QPBlock, H: np.ndarray, g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The block by Clarabel's interior point: x and ProxQP-style multipliers z (one per row
        of C, positive where the upper bound holds, negative where the lower one does)."""
        import clarabel

        finite_upper, finite_lower = np.flatnonzero(block.upper < _INFINITE), np.flatnonzero(block.lower > -_INFINITE)
        n_eq = block.A_eq.shape[0]
        # A x + s = b with s in {0}^n_eq x R+^m: equalities, C x <= upper, -C x <= -lower
        A = np.vstack([block.A_eq, block.C[finite_upper], -block.C[finite_lower]])
        b = np.concatenate([block.b_eq, block.upper[finite_upper], -block.lower[finite_lower]])
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = 1e-10
        cones = [clarabel.ZeroConeT(n_eq)] if n_eq else []
        cones.append(clarabel.NonnegativeConeT(finite_upper.size + finite_lower.size))
        solution = clarabel.DefaultSolver(
            sp.csc_matrix(np.triu(H)), np.asarray(g, dtype=float), sp.csc_matrix(A), b, cones, settings
        ).solve()
        self.clarabel_solves += 1
        status = str(solution.status)
        if status in ("PrimalInfeasible", "AlmostPrimalInfeasible"):
            raise InfeasibleError(f"the constraints cannot all hold ({self._where()}); Clarabel: {status}")
        if status == "AlmostSolved":
            # solved to Clarabel's reduced tolerances only; the polish that follows makes it exact
            # when the active set it names is right
            log.warning("Clarabel solved a block only to its reduced tolerances (%s)", self._where())
        elif status != "Solved":
            raise SolverError(f"neither ProxQP ({PROXQP_MAX_ITER} iterations) nor Clarabel solved the QP ({self._where()}): {status}")
        multipliers = np.asarray(solution.z, dtype=float)[n_eq:]
        z = np.zeros(block.C.shape[0])
        z[finite_upper] += multipliers[: finite_upper.size]
        z[finite_lower] -= multipliers[finite_upper.size :]
        return np.asarray(solution.x, dtype=float).copy(), z

    # -- sensitivity --------------------------------------------------------------
    def weight_gradient(self, weights: np.ndarray, p: np.ndarray, loss_gradient: np.ndarray) -> np.ndarray:
        """``dL/dw`` (shape (K,)) of a loss ``L(p*(w))`` given ``dL/dp`` at the optimum ``p``.

        Differentiates the KKT system of the equalities and the inequalities
        active at the last solve (held as equalities): with ``z`` the adjoint,
        ``K z = [dL/dp; 0]``, ``dL/dw_k = -2 (L_k z)^T (L_k p - r_k)``. On an
        equality-only block the adjoint is ``Z (Z^T H Z)^-1 Z^T dL/dp`` through
        the null space factorised once. ``p`` must be the last solution for these ``weights``.
        """
        weights = self._check(weights)
        loss_gradient = np.asarray(loss_gradient, dtype=float)
        adjoint = np.zeros(self.n_params)
        padded = np.append(weights, 0.0)
        last = self._last
        systems = last[1] if last is not None and np.array_equal(last[0], weights) else None
        for slot, group in enumerate(self._groups):
            if not group.rank:
                continue
            hessian = systems[slot] if systems is not None else group.reduced_system(padded)[0]
            projected = np.swapaxes(group.null, 1, 2) @ loss_gradient[group.columns][..., None]
            adjoint[group.columns] = (group.null @ np.linalg.solve(2.0 * hessian, projected))[..., 0]
        for slot, index in enumerate(self._inequality_blocks, start=len(self._groups)):
            block = self.blocks[index]
            H = systems[slot] if systems is not None else self._block_hessian(block, weights)[0]
            rows = block.A_eq
            if block.active is not None and block.active.size:
                rows = np.vstack([rows, block.C[block.active]])
            n, m = H.shape[0], rows.shape[0]
            kkt = np.zeros((n + m, n + m))
            kkt[:n, :n] = H
            kkt[:n, n:] = rows.T
            kkt[n:, :n] = rows
            rhs = np.concatenate([loss_gradient[block.columns], np.zeros(m)])
            _, _, solution, info = _gesv(kkt, rhs)
            if info != 0 or not np.isfinite(solution).all():
                # degenerate active rows (linearly dependent): the least-squares adjoint
                solution = np.linalg.lstsq(kkt, rhs, rcond=None)[0]
            adjoint[block.columns] = solution[:n]
        residual = self.M @ p - self.r
        return -2.0 * np.bincount(self.row_basis, (self.M @ adjoint) * residual, minlength=self.n_bases)
