"""The fast re-solve path: a weighted QP built once and re-solved directly as the weights change.

:class:`psmkit.convex.WeightedQP` models the problem in CVXPY; weight learning
re-solves it hundreds of times with new weights, where CVXPY's canonicalisation
and its PROXQP interface (which densifies every call) dominate. :class:`FastQP`
takes the same terms and constraint blocks and keeps

- the stacked map ``M`` (the rows of every ``L_k``; sparse beyond
  :data:`DENSE_LIMIT` parameters) and ``r``, so that
  ``H(w) = 2 (M^T diag(w_rows) M + rho I)`` and ``g(w) = -2 M^T (w_rows * r)``
  (never one dense Gram matrix per basis);
- the decoupled blocks of the problem: variables linked by a basis or a
  constraint row form one block (connected components). For the PSM these are
  the ``n - 1`` lateral blocks, each equality-only and solved exactly by one
  KKT linear system, and the timing block ``(k, c)`` with the inequalities,
  solved by ``proxsuite.proxqp.dense``, warm-started from the previous result
  (proxsuite 0.8.0 crashes if that warm start is enabled before the first
  solve, so the first solve is cold).

It minimises the same objective as :class:`~psmkit.convex.WeightedQP`,
``sum_k w_k ||L_k p - r_k||^2 + rho ||p||^2`` with the same ``rho``, and
offers the exact sensitivity of the optimum to the weights
(:meth:`FastQP.weight_gradient`), through the KKT system of the equalities and
the active inequalities.

Notation
--------
P : parameters; K : bases; m : stacked rows of all ``L_k``.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from psmkit.convex import REGULARISATION, QPSolution
from psmkit.errors import ConfigError, InfeasibleError, SolverError
from psmkit.interfaces import LinearConstraints

__all__ = ["FastQP", "QPBlock"]

#: Largest number of parameters for which the stacked map M is kept dense.
DENSE_LIMIT = 500
#: Finite stand-in for an infinite bound (proxsuite takes finite arrays).
_INFINITE = 1e20
#: Multipliers above this (relative to the largest) mark an active inequality.
_ACTIVE = 1e-9


@dataclass
class QPBlock:
    """One decoupled block of variables with its basis rows and constraint rows.

    columns : (P_b,) parameter indices. rows : (m_b,) stacked basis rows touching them.
    A_eq, b_eq : equalities on the block. C, lower, upper : inequalities (may be empty).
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
    #: Tolerance of the inequality check, per row.
    slack: np.ndarray = field(default_factory=lambda: np.zeros(0))
    #: The last optimal active set (rows of C) and their bounds (+1 upper, -1 lower).
    active: np.ndarray | None = None
    side: np.ndarray | None = None

    def __post_init__(self) -> None:
        finite = np.where(np.abs(self.upper) < _INFINITE, self.upper, self.lower)
        self.slack = 1e-9 * np.maximum(1.0, np.abs(finite))
        self.diagonal = np.diag_indices(self.columns.size)

    @property
    def has_inequalities(self) -> bool:
        """Whether the block needs an iterative QP solver (else one KKT solve)."""
        return self.C.shape[0] > 0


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
    ) -> None:
        self.active_set_steps = int(active_set_steps)
        self.n_params = int(n_params)
        self.polish = bool(polish)
        self.context = context
        self.eps_abs = float(eps_abs)
        self.constraint_sets = list(constraints)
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
            self.M = sp.vstack([sp.csr_matrix(L) for L, _ in terms], format="csr")
        self.r = np.concatenate([np.asarray(r, dtype=float) for _, r in terms]) if terms else np.zeros(0)
        self.row_basis = np.repeat(np.arange(self.n_bases), [L.shape[0] for L, _ in terms]).astype(int)
        squares = self.M.multiply(self.M) if sp.issparse(self.M) else self.M**2
        column_norms = np.asarray(squares.sum(axis=0)).ravel()
        self.rho = REGULARISATION * max(float(column_norms.mean()) if column_norms.size else 0.0, 1e-12)
        A = np.vstack([c.A for c in self.constraint_sets if c.A.shape[0]]) if any(
            c.A.shape[0] for c in self.constraint_sets
        ) else np.zeros((0, self.n_params))
        lower = np.concatenate([c.lower for c in self.constraint_sets]) if self.constraint_sets else np.zeros(0)
        upper = np.concatenate([c.upper for c in self.constraint_sets]) if self.constraint_sets else np.zeros(0)
        labels = [label for c in self.constraint_sets for label in c.labels]
        self.blocks = self._split(A, lower, upper, labels, decouple)
        self._solvers: list[object | None] = [None] * len(self.blocks)
        self.solves = 0
        self.last_solve_time = 0.0
        self.proxqp_solves = 0
        self.active_set_hits = 0

    @classmethod
    def from_weighted_qp(cls, qp: object, decouple: bool = True) -> FastQP:
        """The fast path of an existing :class:`~psmkit.convex.WeightedQP` (same terms and rows)."""
        terms = list(zip(qp._L, qp._r))  # noqa: SLF001 - same package, same problem data
        return cls(terms, qp.constraint_sets, qp.n_params, qp.context, decouple)

    # -- structure ----------------------------------------------------------------
    def _split(self, A, lower, upper, labels, decouple: bool) -> list[QPBlock]:
        P = self.n_params
        pattern = sp.csr_matrix(self.M != 0) if not sp.issparse(self.M) else (self.M != 0).tocsr()
        if decouple:
            # Variables are linked when a basis row or a constraint row holds both.
            incidence = sp.vstack([pattern, sp.csr_matrix(A != 0)]).astype(float)
            _, label = connected_components((incidence.T @ incidence) != 0, directed=False)
            components = [np.flatnonzero(label == c) for c in np.unique(label)]
        else:
            components = [np.arange(P)]
        pattern = pattern.tocsc()
        dense = np.asarray(self.M.toarray() if sp.issparse(self.M) else self.M)
        equal = lower == upper
        blocks = []
        for columns in components:
            touched = np.unique(pattern[:, columns].indices)
            sub = dense[np.ix_(touched, columns)]
            inside = np.abs(A[:, columns]).sum(axis=1) > 0 if A.shape[0] else np.zeros(0, dtype=bool)
            eq_rows = np.flatnonzero(inside & equal)
            in_rows = np.flatnonzero(inside & ~equal)
            blocks.append(
                QPBlock(
                    columns=columns,
                    rows=touched,
                    M=sub,
                    A_eq=A[np.ix_(eq_rows, columns)] if eq_rows.size else np.zeros((0, columns.size)),
                    b_eq=lower[eq_rows],
                    C=A[np.ix_(in_rows, columns)] if in_rows.size else np.zeros((0, columns.size)),
                    lower=np.clip(lower[in_rows], -_INFINITE, _INFINITE),
                    upper=np.clip(upper[in_rows], -_INFINITE, _INFINITE),
                    labels=[labels[i] for i in in_rows],
                )
            )
        return blocks

    def _block_system(self, block: QPBlock, row_weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """ProxQP's ``H`` and ``g`` (``1/2 p^T H p + g^T p``) of one block."""
        weights = row_weights[block.rows]
        weighted = block.M * weights[:, None]
        H = 2.0 * (block.M.T @ weighted)
        H[block.diagonal] += 2.0 * self.rho
        g = -2.0 * (weighted.T @ self.r[block.rows])
        return H, g

    # -- solving ------------------------------------------------------------------
    def basis_values(self, p: np.ndarray) -> np.ndarray:
        """``||L_k p - r_k||^2`` for every basis, shape (K,)."""
        residual = self.M @ p - self.r
        return np.bincount(self.row_basis, residual**2, minlength=self.n_bases)

    def _check(self, weights: np.ndarray) -> np.ndarray:
        weights = np.asarray(weights, dtype=float)
        if weights.shape != (self.n_bases,) or not np.all(np.isfinite(weights)) or np.any(weights < 0):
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
            If ProxQP does not converge, or a KKT system is singular.
        """
        weights = self._check(weights)
        began = time.perf_counter()
        row_weights = weights[self.row_basis]
        p = np.zeros(self.n_params)
        for index, block in enumerate(self.blocks):
            H, g = self._block_system(block, row_weights)
            if block.has_inequalities:
                p[block.columns] = self._solve_inequality_block(index, block, H, g)
            else:
                p[block.columns] = self._solve_kkt(block, H, g)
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
        n, m = H.shape[0], rows.shape[0]
        if m == 0:
            return np.linalg.solve(H, -g)
        kkt = np.zeros((n + m, n + m))
        kkt[:n, :n] = H
        kkt[:n, n:] = rows.T
        kkt[n:, :n] = rows
        return np.linalg.solve(kkt, np.concatenate([-g, rhs_rows]))

    def _solve_kkt(self, block: QPBlock, H: np.ndarray, g: np.ndarray) -> np.ndarray:
        n = H.shape[0]
        try:
            solution = self._kkt_solve(H, block.A_eq, g, block.b_eq)
        except np.linalg.LinAlgError as error:
            raise SolverError(
                f"the KKT system of an equality-only block is singular ({self.context}): "
                "redundant or conflicting equality constraints"
            ) from error
        if block.A_eq.shape[0]:
            residual = float(np.abs(block.A_eq @ solution[:n] - block.b_eq).max())
            if not residual <= 1e-7 * max(1.0, float(np.abs(block.b_eq).max(initial=0.0))):
                raise InfeasibleError(
                    f"the equality constraints cannot all hold ({self.context}); residual {residual:.3g}"
                )
        return solution[:n]

    def _active_set_search(
        self, block: QPBlock, H: np.ndarray, g: np.ndarray, active: np.ndarray, side: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """A few primal-dual active-set steps from a guess; the exact optimum or None.

        Each step solves the KKT system of the equalities and the active rows;
        a multiplier of the wrong sign drops its row, else the most violated
        inequality joins. Returned only once every KKT condition holds.
        """
        active, side = list(active), list(side)
        n, n_eq = H.shape[0], block.A_eq.shape[0]
        for _step in range(self.active_set_steps if block.active is not None else max(self.active_set_steps, 2 * n + 4)):
            rows_active = np.asarray(active, dtype=int)
            signs = np.asarray(side, dtype=float)
            bound = np.where(signs > 0, block.upper[rows_active], block.lower[rows_active])
            rows = np.vstack([block.A_eq, block.C[rows_active]]) if active else block.A_eq
            try:
                solution = self._kkt_solve(H, rows, g, np.concatenate([block.b_eq, bound]))
            except np.linalg.LinAlgError:
                return None
            if not np.all(np.isfinite(solution)):
                return None
            x = solution[:n]
            if active:
                multipliers = solution[n + n_eq :] * signs
                worst = int(np.argmin(multipliers))
                if multipliers[worst] < -1e-9 * max(1.0, float(np.abs(multipliers).max())):
                    del active[worst], side[worst]
                    continue
            values = block.C @ x
            over = values - block.upper - block.slack
            under = block.lower - block.slack - values
            violation = np.maximum(over, under)
            row = int(np.argmax(violation))
            if violation[row] <= 0:
                return x, rows_active, signs
            if row in active:
                return None
            active.append(row)
            side.append(1.0 if over[row] > under[row] else -1.0)
        return None

    def _solve_inequality_block(self, index: int, block: QPBlock, H: np.ndarray, g: np.ndarray) -> np.ndarray:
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

    def _solve_proxqp(self, index: int, block: QPBlock, H: np.ndarray, g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        from proxsuite import proxqp

        solver = self._solvers[index]
        if solver is None:
            n, n_eq, n_in = H.shape[0], block.A_eq.shape[0], block.C.shape[0]
            solver = proxqp.dense.QP(n, n_eq, n_in)
            solver.settings.eps_abs = self.eps_abs
            solver.settings.eps_rel = 0.0
            solver.settings.max_iter = 100000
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
            raise InfeasibleError(f"the constraints cannot all hold ({self.context}); ProxQP: primal infeasible")
        if status != proxqp.QPSolverOutput.PROXQP_SOLVED:
            raise SolverError(f"ProxQP did not solve the QP ({self.context}): status {status}")
        return np.asarray(solver.results.x, dtype=float).copy(), np.asarray(solver.results.z, dtype=float).copy()

    # -- sensitivity --------------------------------------------------------------
    def weight_gradient(self, weights: np.ndarray, p: np.ndarray, loss_gradient: np.ndarray) -> np.ndarray:
        """``dL/dw`` (shape (K,)) of a loss ``L(p*(w))`` given ``dL/dp`` at the optimum ``p``.

        Differentiates the KKT system of the equalities and the inequalities
        active at the last solve (held as equalities): with ``z`` the adjoint,
        ``K z = [dL/dp; 0]``, ``dL/dw_k = -2 (L_k z)^T (L_k p - r_k)``.
        ``p`` must be the last solution for these ``weights``.
        """
        weights = self._check(weights)
        loss_gradient = np.asarray(loss_gradient, dtype=float)
        row_weights = weights[self.row_basis]
        adjoint = np.zeros(self.n_params)
        for block in self.blocks:
            H, _ = self._block_system(block, row_weights)
            rows = block.A_eq
            if block.has_inequalities and block.active is not None and block.active.size:
                rows = np.vstack([rows, block.C[block.active]])
            n, m = H.shape[0], rows.shape[0]
            kkt = np.zeros((n + m, n + m))
            kkt[:n, :n] = H
            kkt[:n, n:] = rows.T
            kkt[n:, :n] = rows
            rhs = np.concatenate([loss_gradient[block.columns], np.zeros(m)])
            adjoint[block.columns] = np.linalg.lstsq(kkt, rhs, rcond=None)[0][:n]
        residual = self.M @ p - self.r
        return -2.0 * np.bincount(self.row_basis, (self.M @ adjoint) * residual, minlength=self.n_bases)
