"""The convex frontend: weighted quadratic programs in CVXPY.

A :class:`WeightedQP` is built once for one context (one start and goal):

    minimise   sum_k w_k ||L_k p - r_k||^2 + rho ||p||^2
    subject to lower <= A p <= upper     (rows from the constraint sets)

with the weights ``w`` one nonnegative ``cvxpy.Parameter``, each basis a
constant PSD quadratic form ``w[k] * quad_form(p, L_k^T L_k)`` (DPP, so a
re-solve with new weights does not rebuild the problem). ``rho`` is a tiny
Tikhonov term: zero weights, or segments the context never visits, would
otherwise leave the Hessian singular.

Solvers: ``proxqp`` (default), ``osqp`` and ``clarabel``, with tight
tolerances so that they agree (``proxqp_cvxpy`` is ``proxqp`` here; the two names
differ for the PSM's planner, which solves ``proxqp`` QPs without CVXPY). ``proxqp`` goes through :class:`ProxQPSolver`,
which applies every proxsuite setting it is given (cvxpy's own PROXQP
interface passes only a few and ignores the rest silently, which left the
primal-infeasibility threshold at proxsuite's 1e-4: PSM timing rows of that
size were then reported infeasible). Failure or infeasibility raises a
:class:`~psmkit.errors.SolverError` / :class:`~psmkit.errors.InfeasibleError`
naming the constraint sets and the context; a wrong solution is never returned.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from importlib.metadata import PackageNotFoundError, version

import cvxpy as cp
import numpy as np
import scipy.sparse as sp
from cvxpy.reductions.solvers.qp_solvers.proxqp_qpif import PROXQP

from psmkit.errors import ConfigError, InfeasibleError, SolverError
from psmkit.interfaces import LinearConstraints

__all__ = ["SOLVERS", "WeightedQP", "QPSolution", "ProxQPSolver"]


class ProxQPSolver(PROXQP):
    """cvxpy's PROXQP interface with every option applied to proxsuite's settings.

    Options are ``backend`` (``"sparse"``, the default, or ``"dense"``) and any
    attribute of ``proxsuite.proxqp.Settings`` (``eps_abs``, ``eps_primal_inf``,
    ...); an unknown one raises :class:`~psmkit.errors.ConfigError` instead of being ignored.
    Each solve starts cold. Variable bounds are passed as inequality rows.
    """

    BOUNDED_VARIABLES = False

    def name(self) -> str:
        return "PSMKIT_PROXQP"

    def solve_via_data(self, data, warm_start, verbose, solver_opts, solver_cache=None):  # noqa: D102
        import proxsuite

        options = dict(solver_opts)
        backend = options.pop("backend", "sparse")
        H, A, C = data[cp.settings.P], data[cp.settings.A], data[cp.settings.F]
        upper = data[cp.settings.G]
        if backend == "dense":
            solver = proxsuite.proxqp.dense.QP(data["n_var"], data["n_eq"], data["n_ineq"])
            H, A, C = H.toarray(), A.toarray(), C.toarray()
        elif backend == "sparse":
            solver = proxsuite.proxqp.sparse.QP(data["n_var"], data["n_eq"], data["n_ineq"])
            H, A, C = (sp.csc_matrix(M) for M in (H, A, C))
        else:
            raise ConfigError(f"proxqp backend must be 'sparse' or 'dense', got {backend!r}")
        lower = np.full(upper.shape, -np.inf)
        solver.init(H, data[cp.settings.Q], A, data[cp.settings.B], C, lower, upper)
        for key, value in options.items():
            if key.startswith("_") or not hasattr(solver.settings, key):
                raise ConfigError(f"unknown proxqp setting {key!r}; see proxsuite.proxqp Settings")
            setattr(solver.settings, key, value)
        solver.settings.verbose = verbose
        solver.solve()
        return solver.results


def _osqp_polish_key() -> str:
    """OSQP 1.x renamed ``polish`` to ``polishing`` (the old name warns)."""
    try:
        return "polishing" if int(version("osqp").split(".")[0]) >= 1 else "polish"
    except (PackageNotFoundError, ValueError):
        return "polishing"


#: Solver names accepted in configs, with the CVXPY solver and the options that make them agree.
#: ProxQP's and OSQP's infeasibility thresholds default to 1e-4, the size of the PSM's
#: ``xdot^2 >= eps`` rows: with them, feasible PSM QPs came back "infeasible" or "unbounded".
#: ``proxqp_cvxpy`` is the same ProxQP through CVXPY: a model planning with ``solver="proxqp"``
#: solves its QPs with proxsuite directly (``psmkit_plugins.psm.fastqp``), ``proxqp_cvxpy``
#: keeps the CVXPY model, the reference the fast path is tested against. ``eps_abs`` 1e-11: with
#: 1e-9, plans whose objective is near 1e-4 (path targets anchored on the start and goal) stopped
#: 6e-5 of the objective above the optimum the other solvers agree on to 1e-9.
_PROXQP_OPTIONS = {"eps_abs": 1e-11, "eps_rel": 0.0, "max_iter": 100000, "eps_primal_inf": 1e-10, "eps_dual_inf": 1e-10}
SOLVERS: dict[str, tuple[str | PROXQP, dict]] = {
    "proxqp": (ProxQPSolver(), dict(_PROXQP_OPTIONS)),
    "proxqp_cvxpy": (ProxQPSolver(), dict(_PROXQP_OPTIONS)),
    "osqp": (
        "OSQP",
        {
            "eps_abs": 1e-10,
            "eps_rel": 1e-10,
            "max_iter": 400000,
            "eps_prim_inf": 1e-10,
            "eps_dual_inf": 1e-10,
            _osqp_polish_key(): True,
        },
    ),
    "clarabel": ("CLARABEL", {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10}),
}

#: Relative Tikhonov regularisation (times the mean Hessian diagonal).
REGULARISATION = 1e-9


@dataclass
class QPSolution:
    """An optimal parameter vector with its per-basis values.

    p : shape (P,). basis_values : shape (K,), ``||L_k p - r_k||^2`` per basis.
    objective : ``w^T basis_values``. solve_time : seconds spent in the solver call.
    """

    p: np.ndarray
    basis_values: np.ndarray
    objective: float
    solve_time: float
    status: str


class WeightedQP:
    """A weighted least-squares QP built once and re-solved for new weights.

    Parameters
    ----------
    terms : sequence of (L, r)
        Per basis: L shape (m_k, P) (dense or sparse), r shape (m_k,).
    constraints : sequence of LinearConstraints
        Rows on p; each set's ``source`` names it in error messages.
    n_params : int
        P.
    solver : str
        A key of :data:`SOLVERS`.
    context : str
        Describes the start/goal for error messages.
    """

    def __init__(
        self,
        terms: Sequence[tuple[np.ndarray, np.ndarray]],
        constraints: Sequence[LinearConstraints],
        n_params: int,
        solver: str = "proxqp",
        context: str = "",
    ) -> None:
        if solver not in SOLVERS:
            raise ConfigError(f"unknown QP solver {solver!r}; choose one of {sorted(SOLVERS)}")
        self.solver = solver
        self.context = context
        self.n_params = n_params
        self.constraint_sets = list(constraints)
        self._L = [sp.csr_matrix(L) for L, _ in terms]
        self._r = [np.asarray(r, dtype=float) for _, r in terms]
        K = len(self._L)
        self.p = cp.Variable(n_params, name="p")
        self.weights = cp.Parameter(K, nonneg=True, name="weights")
        self.weights.value = np.ones(K)
        self.hessians = [(L.T @ L).tocsc() for L in self._L]
        diag = sum((H.diagonal() for H in self.hessians), np.zeros(n_params))
        self.rho = REGULARISATION * max(float(np.mean(diag)), 1e-12)
        linear = np.array([-2.0 * (L.T @ r) for L, r in zip(self._L, self._r)]).reshape(K, n_params)
        objective = sum(
            self.weights[k] * cp.quad_form(self.p, cp.psd_wrap(H)) for k, H in enumerate(self.hessians) if H.nnz
        )
        objective = objective + self.weights @ (linear @ self.p) + self.rho * cp.sum_squares(self.p)
        rows = []
        for block in self.constraint_sets:
            if block.A.shape[0] == 0:
                continue
            A = block.A
            eq = np.isclose(block.lower, block.upper, rtol=0, atol=0)
            if eq.any():
                rows.append(A[eq] @ self.p == block.lower[eq])
            upper = ~eq & np.isfinite(block.upper)
            if upper.any():
                rows.append(A[upper] @ self.p <= block.upper[upper])
            lower = ~eq & np.isfinite(block.lower)
            if lower.any():
                rows.append(A[lower] @ self.p >= block.lower[lower])
        self.problem = cp.Problem(cp.Minimize(objective), rows)

    @property
    def n_bases(self) -> int:
        """K."""
        return len(self._L)

    def basis_values(self, p: np.ndarray) -> np.ndarray:
        """``||L_k p - r_k||^2`` for every basis, shape (K,)."""
        return np.array([float(np.sum((L @ p - r) ** 2)) for L, r in zip(self._L, self._r)])

    def solve(self, weights: np.ndarray | None = None) -> QPSolution:
        """Solve for ``weights`` (shape (K,), nonnegative; default: the last ones).

        Raises
        ------
        InfeasibleError
            If the constraints cannot all hold.
        SolverError
            If the solver fails or returns no solution.
        """
        if weights is not None:
            weights = np.asarray(weights, dtype=float)
            if weights.shape != (self.n_bases,) or np.any(weights < 0) or not np.all(np.isfinite(weights)):
                raise ConfigError(
                    f"weights must be {self.n_bases} finite nonnegative numbers, got shape "
                    f"{weights.shape} with min {np.min(weights) if weights.size else 'n/a'}"
                )
            self.weights.value = weights
        name, options = SOLVERS[self.solver]
        began = time.perf_counter()
        try:
            self.problem.solve(solver=name, **options)
        except cp.error.SolverError as error:
            raise SolverError(
                f"{self.solver} failed on the PSM QP ({self._where()}): {error}"
            ) from error
        elapsed = time.perf_counter() - began
        status = self.problem.status
        if status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
            raise InfeasibleError(f"the constraints cannot all hold ({self._where()}); solver status {status}")
        if status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or self.p.value is None:
            raise SolverError(f"{self.solver} returned status {status!r} ({self._where()})")
        p = np.asarray(self.p.value, dtype=float).copy()
        values = self.basis_values(p)
        return QPSolution(p, values, float(self.weights.value @ values), elapsed, status)

    def _where(self) -> str:
        sets = ", ".join(sorted({c.source for c in self.constraint_sets if c.source})) or "structural only"
        return f"constraint sets: {sets}; {self.context}" if self.context else f"constraint sets: {sets}"
