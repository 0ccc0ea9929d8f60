"""Weight-learner plugins that solve an inverse-optimal-control problem.

Notation: K bases, N training demonstrations, ``J^e`` (N, K) their expert
values, ``J^m(p*_d(w), d)`` (K,) the basis values of the optimal PSM under
weights w from demonstration d's own start over its own phase range, and
``f(w) = (1/N) sum_d min_p { w^T J^m(p, d) - w^T J^e(d) }`` the reference
statement's objective (concave in w; its gradient ``(1/N) sum_d (J^m(p*_d) -
J^e(d))`` is exact by Danskin's theorem).

``reference``
    The published statement, faithfully: ``max f(w)`` over the box
    ``0 <= w <= 1`` with L-BFGS-B. ``f`` is positively homogeneous
    (``f(a w) = a f(w)``), so its maximum is at ``w = 0`` when every direction
    has ``f < 0`` (the Table I desired values), or on the box boundary. It is
    shipped for comparison; see docs/evaluation.md for what it returns.
``cutting_plane``
    The well-posed version: weights on the simplex (over bases scaled to the
    expert's mean value, ``normalise``). Each inner solution ``p*_d`` is a
    linear cut ``f_d(w) <= w^T (J^m(p*_d, d) - J^e(d))``; a small LP (HiGHS
    through CVXPY) maximises the cut model; iterate until the gap between the
    LP bound and the best ``f`` found is below ``tolerance``.
``trajectory_matching``
    Bilevel: weights ``w = s * exp(theta) / mean(exp(theta))`` (s the
    expert-mean normalisation, so ``theta = 0`` is ``uniform``) chosen so that
    the optimal PSM under w reproduces the training demonstrations:
    minimise ``(1/N) sum_d sum_c ||f_c(p*_d(w)) - g_{c,d}||^2 / scale_c`` over
    the characteristics ``c`` (lateral position and kinetic energy), with the
    exact gradient through the KKT system of the inner QP (the lateral blocks
    are equality-constrained, so their KKT is one linear system; active
    timing inequalities are held as equalities).

Every learner shows a progress bar on a terminal, logs one record per
iteration (logger ``psmkit.learners``) and returns them in
:attr:`psmkit.LearnedWeights.record`.
"""

from __future__ import annotations

import logging
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
import scipy.optimize

from psmkit.errors import ConfigError, DemonstrationError, SolverError
from psmkit.interfaces import (
    LearnedWeights,
    WeightLearner,
    WeightLearningProblem,
    check_learner_support,
)
from psmkit.objectives import shrunk_spread
from psmkit.solver_output import quiet_highs
from psmkit.threads import one_blas_thread

__all__ = ["ReferenceLearner", "CuttingPlaneLearner", "TrajectoryMatchingLearner", "register"]

log = logging.getLogger("psmkit.learners")


@contextmanager
def progress(description: str, total: int | None) -> Iterator[Any]:
    """A rich progress bar on a terminal (nothing otherwise); yields ``advance(**fields)``."""
    if not sys.stderr.isatty():
        yield lambda **fields: None
        return
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(
        TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
        TextColumn("{task.fields[status]}"), TimeElapsedColumn(), transient=True,
    ) as bar:
        task = bar.add_task(description, total=total, status="")

        def advance(**fields: Any) -> None:
            status = " ".join(f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}" for k, v in fields.items())
            bar.update(task, advance=1, status=status)

        yield advance


def _inner(problem: WeightLearningProblem, weights: np.ndarray) -> np.ndarray:
    """``J^m(p*_d(w), d)`` for every demonstration, shape (N, K)."""
    return np.array([problem.solve_inner(weights, d) for d in range(problem.n_demonstrations)])


def _scale(problem: WeightLearningProblem) -> np.ndarray:
    """Per-basis scale ``s_b = 1 / mean_d J^e_b(d)`` (shape (K,)): every scaled basis has
    expert mean 1, so for weights on the simplex ``sum_b w_b s_b J^e_b`` averages 1."""
    mean = np.asarray(problem.expert_values, dtype=float).mean(axis=0)
    floor = 1e-6 * max(float(np.max(mean)), 1e-12)
    return 1.0 / np.maximum(mean, floor)


def _consistency_scale(problem: WeightLearningProblem, shrinkage: float = 0.5) -> np.ndarray:
    """Per-basis scale (shape (K,), sum K): the inverse of each basis' leave-one-out spread over
    the training demonstrations, shrunk towards its group's (the ``consistency`` learner's
    weights), so a free weight per group keeps the within-group balance that learner finds."""
    spread = shrunk_spread(np.asarray(problem.leave_one_out_values(), dtype=float), problem.groups, shrinkage)
    if not np.all(np.isfinite(spread)) or not np.max(spread, initial=0.0) > 0.0:
        raise DemonstrationError(
            "trajectory_matching: the training demonstrations do not differ from each other in any basis "
            "(the same recording several times?); use scale: expert_mean or learner=uniform"
        )
    weights = 1.0 / np.maximum(spread, 1e-9 * float(np.max(spread)))
    return weights * (len(weights) / weights.sum())


class ReferenceLearner(WeightLearner):
    """The published IOC statement: ``max_w f(w)`` on ``0 <= w <= 1`` by L-BFGS-B.

    Parameters
    ----------
    initial : float
        Starting weight of every basis (default 1, the box corner).
    max_iterations : int
        L-BFGS-B iteration limit.
    tolerance : float
        L-BFGS-B's ``pgtol`` and ``ftol``.
    """

    name = "reference"

    def __init__(self, initial: float = 1.0, max_iterations: int = 200, tolerance: float = 1e-9) -> None:
        if not 0.0 <= initial <= 1.0:
            raise ConfigError(f"reference: initial must lie in [0, 1], got {initial}")
        self.initial = float(initial)
        self.max_iterations = int(max_iterations)
        self.tolerance = float(tolerance)

    def learn(self, problem: WeightLearningProblem) -> LearnedWeights:
        with one_blas_thread():
            return self._learn(problem)

    def _learn(self, problem: WeightLearningProblem) -> LearnedWeights:
        expert = np.asarray(problem.expert_values, dtype=float).mean(axis=0)
        K = expert.size
        record: list[dict[str, Any]] = []
        evaluations = {"count": 0}
        last: dict[str, Any] = {}

        def negative(weights: np.ndarray) -> tuple[float, np.ndarray]:
            inner = _inner(problem, np.maximum(weights, 0.0)).mean(axis=0)
            evaluations["count"] += 1
            value = float(weights @ (inner - expert))
            last.update(value=value, gradient=inner - expert)
            return -value, -(inner - expert)

        began = time.perf_counter()
        with progress("reference IOC (L-BFGS-B)", self.max_iterations) as advance:

            def callback(weights: np.ndarray) -> None:
                entry = {
                    "iteration": len(record) + 1,
                    "objective": float(last.get("value", np.nan)),
                    "weight_sum": float(weights.sum()),
                    "zero_weights": int(np.sum(weights <= 1e-12)),
                    "inner_solves": evaluations["count"] * problem.n_demonstrations,
                    "seconds": time.perf_counter() - began,
                }
                record.append(entry)
                log.info("reference iteration %d: f(w) %.6g, %d of %d weights at 0",
                         entry["iteration"], entry["objective"], entry["zero_weights"], K)
                advance(f=entry["objective"], zeros=entry["zero_weights"])

            result = scipy.optimize.minimize(
                negative, np.full(K, self.initial), jac=True, method="L-BFGS-B",
                bounds=[(0.0, 1.0)] * K, callback=callback,
                options={"maxiter": self.max_iterations, "gtol": self.tolerance, "ftol": self.tolerance},
            )
        weights = np.clip(result.x, 0.0, 1.0)
        record.append({
            "iteration": len(record) + 1, "final": True, "objective": float(-result.fun),
            "zero_weights": int(np.sum(weights <= 1e-12)), "message": str(result.message),
            "inner_solves": evaluations["count"] * problem.n_demonstrations,
            "seconds": time.perf_counter() - began,
        })
        return LearnedWeights(weights, tuple(problem.basis_names), self.name, record, bool(result.success))


class CuttingPlaneLearner(WeightLearner):
    """Sum-to-one weights maximising ``f``, solved exactly by a cutting-plane LP.

    Parameters
    ----------
    tolerance : float
        Stop when the gap between the LP's upper bound and the best ``f``
        found is below ``tolerance``, in units of the expert's own cost
        (with ``normalise``, ``sum_b w_b s_b J^e_b`` averages 1 on the simplex).
    max_iterations : int
        Iteration limit (each iteration is one inner solve per demonstration and one LP).
    normalise : bool
        Scale bases to the expert's mean value before putting the weights on
        the simplex (default; the raw bases differ by orders of magnitude).
    smoothing : float in [0, 1)
        In-out stabilisation: the next query is ``smoothing * best + (1 -
        smoothing) * LP point`` (0: plain Kelley). Fewer iterations; the bound
        stays exact.
    """

    name = "cutting_plane"

    def __init__(
        self, tolerance: float = 1e-3, max_iterations: int = 300, normalise: bool = True, smoothing: float = 0.5
    ) -> None:
        if tolerance <= 0:
            raise ConfigError(f"cutting_plane: tolerance must be positive, got {tolerance}")
        if not 0.0 <= smoothing < 1.0:
            raise ConfigError(f"cutting_plane: smoothing must lie in [0, 1), got {smoothing}")
        self.tolerance = float(tolerance)
        self.max_iterations = int(max_iterations)
        self.normalise = bool(normalise)
        self.smoothing = float(smoothing)

    def learn(self, problem: WeightLearningProblem) -> LearnedWeights:
        quiet_highs()  # its banner would land in the middle of the progress bar
        with one_blas_thread():
            return self._learn(problem)

    def _learn(self, problem: WeightLearningProblem) -> LearnedWeights:
        expert = np.asarray(problem.expert_values, dtype=float)
        N, K = expert.shape
        scale = _scale(problem) if self.normalise else np.ones(K)
        lp = _CutLP(K, N)
        query = np.full(K, 1.0 / K)
        best_value, best = -np.inf, query
        lp_point: np.ndarray | None = None
        upper = np.inf
        record: list[dict[str, Any]] = []
        began = time.perf_counter()
        converged = False
        with progress("cutting-plane IOC", self.max_iterations) as advance:
            for iteration in range(1, self.max_iterations + 1):
                inner = _inner(problem, scale * query)
                slopes = scale * (inner - expert)  # (N, K): f_d(w) <= slopes[d] @ simplex, exact at the query
                value = float(np.mean(slopes @ query))
                improved = value > best_value
                if improved:
                    best_value, best = value, query
                # Did the new cuts move the LP's bound at its last point? If not, the
                # smoothed query mis-priced: query the LP point itself next.
                cut_lp = lp_point is None or float(np.mean(slopes @ lp_point)) < upper - 1e-12
                lp.add_cuts(slopes)
                upper, point = lp.solve(iteration)
                gap = max(upper - best_value, 0.0)
                entry = {
                    "iteration": iteration, "objective": value, "lower": best_value, "upper": upper, "gap": gap,
                    "inner_solves": iteration * N, "active_bases": int(np.sum(best > 1e-9)),
                    "seconds": time.perf_counter() - began,
                }
                record.append(entry)
                log.info("cutting_plane iteration %d: f %.6g, best %.6g, bound %.6g, gap %.3g",
                         iteration, value, best_value, upper, gap)
                advance(gap=gap)
                if gap <= self.tolerance:
                    converged = True
                    break
                lp_point = np.maximum(point, 0.0)
                lp_point = lp_point / lp_point.sum()
                alpha = self.smoothing if cut_lp else 0.0
                query = alpha * best + (1.0 - alpha) * lp_point
        weights = scale * best
        weights = weights * (K / weights.sum())
        return LearnedWeights(weights, tuple(problem.basis_names), self.name, record, converged)


class _CutLP:
    """The cutting-plane LP, built once and re-solved warm by HiGHS as cuts arrive.

    Variables: the simplex weights ``w`` (K, nonnegative) and one bound ``t_d`` per
    demonstration (N, free); maximise ``(1/N) sum_d t_d`` subject to ``sum w = 1``
    and every cut ``t_d <= s^T w``. Each iteration only appends N rows, and HiGHS
    re-solves from its previous optimal basis (dual simplex), where rebuilding the
    LP through CVXPY cost most of the learner's time.
    """

    def __init__(self, n_bases: int, n_demonstrations: int) -> None:
        import highspy

        self.K, self.N = n_bases, n_demonstrations
        self.highs = highspy.Highs()
        self.highs.setOptionValue("output_flag", False)
        self.infinity = highspy.kHighsInf
        self.optimal = highspy.HighsModelStatus.kOptimal
        K, N = self.K, self.N
        self.highs.addVars(K + N, np.concatenate([np.zeros(K), np.full(N, -self.infinity)]), np.full(K + N, self.infinity))
        self.highs.changeColsCost(N, np.arange(K, K + N, dtype=np.int32), np.full(N, -1.0 / N))
        self.highs.addRow(1.0, 1.0, K, np.arange(K, dtype=np.int32), np.ones(K))
        self._pattern = np.concatenate([np.arange(K + 1) for _ in range(N)]).astype(np.int32)
        for d in range(N):
            self._pattern[d * (K + 1) + K] = K + d

    def add_cuts(self, slopes: np.ndarray) -> None:
        """One cut ``t_d - slopes[d] @ w <= 0`` per demonstration, slopes shape (N, K)."""
        values = np.concatenate([-slopes, np.ones((self.N, 1))], axis=1).ravel()
        starts = np.arange(self.N, dtype=np.int32) * (self.K + 1)
        self.highs.addRows(
            self.N, np.full(self.N, -self.infinity), np.zeros(self.N), values.size, starts, self._pattern, values
        )

    def solve(self, iteration: int) -> tuple[float, np.ndarray]:
        """The LP's bound (its optimal value) and its simplex point, shape (K,)."""
        status = self.highs.run()
        model_status = self.highs.getModelStatus()
        if model_status != self.optimal:
            # The warm dual simplex can stall on large, badly scaled cut sets (seen at K = 1691
            # after 189 iterations, cut coefficients from 5e-7 to 1e7: status 'Unknown', also
            # from scratch); the interior-point solver with crossover solved that LP.
            self.highs.clearSolver()
            self.highs.setOptionValue("solver", "ipm")
            status = self.highs.run()
            self.highs.setOptionValue("solver", "choose")
            model_status = self.highs.getModelStatus()
        if model_status != self.optimal:
            raise SolverError(
                f"cutting_plane: the cut LP returned status {self.highs.modelStatusToString(model_status)!r} "
                f"at iteration {iteration} (HiGHS run status {status})"
            )
        value = -float(self.highs.getInfo().objective_function_value)
        return value, np.asarray(self.highs.getSolution().col_value, dtype=float)[: self.K]


class TrajectoryMatchingLearner(WeightLearner):
    """Weights under which the optimal PSM reproduces the training demonstrations.

    Parameters
    ----------
    characteristics : list of str
        What "reproduces" compares (default lateral position and kinetic energy).
    max_iterations : int
        L-BFGS-B iteration limit on ``theta``.
    bound : float
        ``|theta_b| <= bound``: weights stay within ``exp(+-bound)`` of uniform
        (zero weights would make the inner Hessian singular).
    tolerance : float
        L-BFGS-B's ``ftol`` and ``gtol``.
    contexts : "reproduction" (default) or "expert"
        Which inner problems are matched: each training demonstration reproduced as the robot
        reproduces it (first pose at rest to last pose at rest, the model's reproduction
        context), or from its own start state with a free end (the reference statement's inner
        problem).
    leave_one_out : bool, default True
        With reproduction contexts, reproduce each training demonstration with the desired values
        of the others, so the weights are chosen for repetitions the targets have not seen.
    tie : "group" (default) or "basis"
        One free weight per characteristic group (effort, kinetic energy, position, ...) on top of
        the per-basis scale, or one per basis (55 free weights fitted to 3 demonstrations overfit).
    scale : "consistency" (default) or "expert_mean"
        The per-basis scale the free weights multiply: the consistency learner's weights, or
        ``1 / mean_d J^e_b(d)``.
    """

    name = "trajectory_matching"
    requires = frozenset({"parameters", "weight_gradient", "matching", "reproduction", "leave_one_out"})

    def __init__(
        self,
        characteristics: tuple[str, ...] | list[str] = ("position", "kinetic_energy"),
        max_iterations: int = 30,
        bound: float = 4.0,
        tolerance: float = 1e-6,
        contexts: str = "reproduction",
        leave_one_out: bool = True,
        tie: str = "group",
        scale: str = "consistency",
    ) -> None:
        if bound <= 0:
            raise ConfigError(f"trajectory_matching: bound must be positive, got {bound}")
        for option, value, allowed in (
            ("contexts", contexts, ("reproduction", "expert")), ("tie", tie, ("group", "basis")),
            ("scale", scale, ("consistency", "expert_mean")),
        ):
            if value not in allowed:
                raise ConfigError(f"trajectory_matching: {option} must be one of {allowed}, got {value!r}")
        self.contexts, self.leave_one_out, self.tie, self.scale = contexts, bool(leave_one_out), tie, scale
        # what the problem must offer depends on the options
        needs = {"parameters", "weight_gradient", "matching"}
        needs |= {"reproduction"} if contexts == "reproduction" else set()
        needs |= {"leave_one_out"} if scale == "consistency" else set()
        self.requires = frozenset(needs)
        self.characteristics = tuple(characteristics)
        self.max_iterations = int(max_iterations)
        self.bound = float(bound)
        self.tolerance = float(tolerance)

    def learn(self, problem: WeightLearningProblem) -> LearnedWeights:
        check_learner_support(self, problem)
        with one_blas_thread():
            return self._learn(problem)

    def _learn(self, problem: WeightLearningProblem) -> LearnedWeights:
        if self.contexts == "reproduction":
            problem = problem.for_reproduction(self.leave_one_out)
        N = problem.n_demonstrations
        K = len(problem.basis_names)
        if self.scale == "consistency":
            scale = _consistency_scale(problem)
        else:
            scale = _scale(problem)
        # theta -> one log-weight per basis: tie[b, g] = 1 if basis b belongs to free weight g
        if self.tie == "group":
            names = sorted(set(problem.groups))
            tie = np.zeros((K, len(names)))
            tie[np.arange(K), [names.index(g) for g in problem.groups]] = 1.0
        else:
            tie = np.eye(K)
        n_free = tie.shape[1]
        terms = [problem.matching_terms(d, self.characteristics) for d in range(N)]
        # Each characteristic is scaled by how far the training demonstrations lie from their mean.
        norms = {}
        for index, characteristic in enumerate(self.characteristics):
            spread = []
            for d in range(N):
                others = [terms[o][index][2] for o in range(N) if o != d and terms[o][index][2].shape == terms[d][index][2].shape]
                target = terms[d][index][2]
                spread.append(float(np.sum((target - np.mean(others, axis=0)) ** 2)) if others else float(np.sum(target**2)))
            norms[characteristic] = max(float(np.mean(spread)), 1e-12)

        def weights_of(theta: np.ndarray) -> np.ndarray:
            exp = tie @ np.exp(theta - theta.max())
            return scale * exp / exp.mean()

        def loss(theta: np.ndarray) -> tuple[float, np.ndarray]:
            weights = weights_of(theta)
            total, gradient = 0.0, np.zeros(K)
            for d in range(N):
                p = problem.solve_params(weights, d)
                dp = np.zeros_like(p)
                for characteristic, L, r in terms[d]:
                    residual = L @ p - r
                    total += float(residual @ residual) / norms[characteristic] / N
                    dp += 2.0 * (L.T @ residual) / norms[characteristic] / N
                gradient += problem.weight_gradient(weights, d, p, dp)
            # Chain rule through w_b = s_b e_b / mean(e), e_b = exp(theta_g(b)):
            # dL/dtheta_g = sum over b in g of (w_b G_b - e_b / sum(e) (w . G)).
            exp = tie @ np.exp(theta - theta.max())
            g_theta = tie.T @ (weights * gradient - (exp / exp.sum()) * float(weights @ gradient))
            return total, g_theta

        record: list[dict[str, Any]] = []
        began = time.perf_counter()
        state: dict[str, float] = {}
        first, _ = loss(np.zeros(n_free))
        record.append({"iteration": 0, "loss": first, "inner_solves": N, "seconds": time.perf_counter() - began})
        log.info("trajectory_matching start: loss %.6g (uniform weights)", first)
        with progress("trajectory-matching IOC", self.max_iterations) as advance:

            def tracked(theta: np.ndarray) -> tuple[float, np.ndarray]:
                value, gradient = loss(theta)
                state["evaluations"] = state.get("evaluations", 0) + 1
                state["loss"] = value
                return value, gradient

            def callback(theta: np.ndarray) -> None:
                entry = {
                    "iteration": len(record), "loss": state["loss"],
                    "inner_solves": (state["evaluations"] + 1) * N, "seconds": time.perf_counter() - began,
                }
                record.append(entry)
                log.info("trajectory_matching iteration %d: loss %.6g", entry["iteration"], entry["loss"])
                advance(loss=entry["loss"])

            result = scipy.optimize.minimize(
                tracked, np.zeros(n_free), jac=True, method="L-BFGS-B",
                bounds=[(-self.bound, self.bound)] * n_free, callback=callback,
                options={"maxiter": self.max_iterations, "ftol": self.tolerance, "gtol": self.tolerance},
            )
        weights = weights_of(result.x)
        weights = weights * (K / weights.sum())
        final, _ = loss(result.x)
        record.append({"iteration": len(record), "final": True, "loss": final, "message": str(result.message),
                       "seconds": time.perf_counter() - began})
        return LearnedWeights(weights, tuple(problem.basis_names), self.name, record, bool(result.success))


def register(registry: Any) -> None:
    """Register the IOC learners."""
    for learner in (ReferenceLearner, CuttingPlaneLearner, TrajectoryMatchingLearner):
        registry.add_learner(learner)
