"""Discrete dynamic movement primitives (DMP), a baseline trajectory model.

One DMP per joint, all driven by one canonical system, learned from several
demonstrations at once (Ijspeert et al. 2013; Pastor et al. 2009).

Notation
--------
n : joints; B : basis functions per joint; N : demonstrations
tau : temporal scale [s] (the movement's duration); z : canonical phase, 1 -> 0
y, yd, ydd : joint position [rad], velocity [rad/s], acceleration [rad/s^2]
y0, g : start and goal positions [rad], shape (n,)
alpha, beta : spring-damper constants of the transformation system
alpha_z : canonical-system constant (default ``alpha / 3``, Ijspeert et al. 2013)

Equations
---------
Canonical system: ``tau zd = -alpha_z z`` with ``z(0) = 1``, so ``z(t) = exp(-alpha_z t / tau)``;
with the default ``alpha_z = alpha / 3 = 8.33``, ``z(tau) = 2.4e-4``. (movement_primitives uses
``alpha_z = -ln(0.01)``: on demonstrations that end still moving, as cropped recordings do,
its forcing term outlives ``tau`` and overshot the goal by 0.10 rad on the synthetic shoulder
press, against 4.8e-3 rad with ``alpha / 3``.)

Forcing term (per joint): ``f(z) = z * sum_i psi_i(z) w_i / sum_i psi_i(z)`` with Gaussian
bases ``psi_i(z) = exp(-h_i (z - c_i)^2)``, centres ``c_i = exp(-alpha_z i / (B - 1))``
(evenly spaced in time) and widths ``h_i = -ln(basis_overlap) / (c_{i+1} - c_i)^2``
(neighbours overlap at ``basis_overlap``; the last width repeats the one before).

Transformation system, one of (``forcing_scaling``):

- ``"pastor"`` (default; Pastor et al. 2009, no jump when the goal moves, no blow-up for
  joints that barely move): ``tau^2 ydd = alpha (beta (g - y) - tau yd - beta (g - y0) z) + f(z)``
- ``"difference"`` (Ijspeert et al. 2013):
  ``tau^2 ydd = alpha (beta (g - y) - tau yd) + (g - y0) f(z)``
- ``"none"``: ``tau^2 ydd = alpha (beta (g - y) - tau yd) + f(z)``

(``"pastor"`` and ``"none"`` are movement_primitives' ``DMP`` with ``smooth_scaling`` True and
False. On the synthetic set, trained on the therapist and adapted to the start and goal of each
correct patient demonstration, the time-normalised joint RMSE to that demonstration was
0.029/0.025/0.028/0.027 rad for ``"pastor"``, 0.028/0.025/0.030/0.026 for ``"difference"`` and
0.032/0.027/0.030/0.029 for ``"none"`` (lateral raise, shoulder press, forward raise, scaption).
``"pastor"`` is the default because it is as close and, unlike ``"difference"``, does not
mirror or magnify the shape of a joint whose ``g - y0`` is small or changes sign, as the
elbow and the humeral rotation of the shoulder exercises do.)

Learning: each demonstration d (smoothed positions, velocities and accelerations, its
own duration ``tau_d`` and phase ``z_d(t)``) gives forcing targets by solving the
transformation system for ``f``. The weights ``W`` (n, B) minimise, jointly over all
demonstrations, ``(1/M) sum_{d,k} (f_target - a_d f_W(z_dk))^2 + regularization ||W||^2``
(``a_d = g_d - y0_d`` for ``"difference"``, else 1; M samples in all): a regularised
least-squares QP, built in CVXPY and solved by ProxQP. The same QP on each demonstration
alone gives per-demonstration weights; their spread is kept as a Gaussian:
:attr:`DMPModel.weights_` (the joint fit, its mean, used for reproduction) and
:attr:`DMPModel.weights_covariance_` (sample covariance of the per-demonstration
weights, shape (n B, n B), row-major over ``(joint, basis)``).

Reproduction integrates the closed loop with a fixed-step RK4 integrator at
``rate_hz`` from ``t = 0`` to ``tau`` (the canonical phase is exact), then lets the
transformation system settle on the goal (at most ``settle_factor * tau`` longer).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, ClassVar

import cvxpy as cp
import numpy as np

import psmkit
from psmkit.demonstration import Demonstration, Trajectory, check_demonstration_set
from psmkit.errors import ConfigError, InfeasibleError, ModelFormatError, SolverError
from psmkit.phase import principal_axes

__all__ = ["DMPModel", "DMPController", "register"]

FORCING_SCALINGS = ("pastor", "difference", "none")

#: Version of the arrays/metadata layout written by :meth:`DMPModel.to_data`.
DATA_VERSION = 1

#: Most basis functions per joint: far more than any movement needs, and a bound
#: on what a config or a saved model can make the constructor allocate.
MAX_BASIS = 1000

#: Safety margin by which the canonical system is slowed past the measured need.
_STRETCH_MARGIN = 1e-4
#: Most re-integrations when stretching time for a constraint set.
_MAX_STRETCH_ITERATIONS = 12
_PROXQP_RHO = 1e-10


def _check_positive(name: str, value: Any, what: str = "a positive number") -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"dmp option {name} must be {what}, got {value!r}") from None
    if not np.isfinite(number) or number <= 0:
        raise ConfigError(f"dmp option {name} must be {what}, got {value!r}")
    return number


class DMPController:
    """The DMP as a control law ``(q, qd) -> qdd``, carrying its canonical state.

    A DMP is time-indexed: its forcing term depends on the canonical phase ``z(t)``,
    not on the measured state. This callable keeps the canonical time ``t``
    internally and advances it by ``dt`` (``1 / rate_hz`` of the model) on every
    call, so call it once per control tick at that rate; the transformation system
    closes the loop on the measured ``q, qd``. :meth:`at` evaluates the law at an
    explicit canonical time without touching the state, :meth:`reset` rewinds it.
    A pushed or paused arm does not pause the canonical system (no phase stopping).

    Parameters
    ----------
    acceleration : callable ``(t, q, qd) -> qdd``
        The closed-loop DMP at canonical time ``t`` [s].
    dt : float
        Control period [s].
    tau : float
        Temporal scale [s] of this rollout.
    """

    def __init__(
        self,
        acceleration: Callable[[float, np.ndarray, np.ndarray], np.ndarray],
        dt: float,
        tau: float,
    ) -> None:
        self._acceleration = acceleration
        self.dt = float(dt)
        self.tau = float(tau)
        self.t = 0.0

    def __call__(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        qdd = self._acceleration(self.t, np.asarray(q, dtype=float), np.asarray(qd, dtype=float))
        self.t += self.dt
        return qdd

    def at(self, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """``qdd`` [rad/s^2], shape (n,), at canonical time ``t`` [s]; the internal state is unchanged."""
        return self._acceleration(float(t), np.asarray(q, dtype=float), np.asarray(qd, dtype=float))

    def reset(self) -> None:
        """Rewind the canonical system to ``t = 0`` (``z = 1``)."""
        self.t = 0.0

    def __repr__(self) -> str:
        return f"DMPController(t={self.t:.4g} s, dt={self.dt:.4g} s, tau={self.tau:.4g} s)"


class DMPModel(psmkit.TrajectoryModel):
    """Discrete DMPs, one per joint, fitted jointly to several demonstrations.

    Parameters
    ----------
    n_basis : int
        Gaussian basis functions per joint, B >= 2.
    alpha, beta : float
        Spring-damper constants (> 0); ``beta = alpha / 4`` is critically damped.
    alpha_z : float or None
        Canonical-system constant (> 0); None for ``alpha / 3``. ``z(tau) = exp(-alpha_z)``.
    basis_overlap : float
        Value in (0, 1) at which neighbouring basis functions overlap.
    forcing_scaling : {"pastor", "difference", "none"}
        How the forcing term adapts to a new start and goal (see the module docstring).
    regularization : float
        Ridge weight (>= 0) on the forcing weights in the least-squares QP, relative to the
        mean diagonal of each joint's Gram matrix (so it is free of units and amplitude).
        The late bases (small z) are weakly determined: too little ridge lets their weights
        grow and push past the goal after tau, too much spoils the fit near the end. Measured
        with the other defaults (single-demonstration fits): ridge 1e-8 / 1e-6 / 1e-4 gave
        RMSE 1.2e-4 / 7.3e-4 / 5.8e-3 rad on a minimum-jerk demonstration and an overshoot
        after tau of 2.8e-2 / 5.1e-3 / 2.3e-2 rad on the synthetic shoulder press.
    tau : float or None
        Temporal scale [s] for reproduction; None takes the mean demonstration duration.
    rate_hz : float
        Integration (and controller) rate [Hz], > 0.
    settle_factor : float
        After ``tau``, keep integrating at most ``settle_factor * tau`` [s] (>= 0) until
        within ``goal_tolerance`` of the goal and at rest.
    goal_tolerance : float
        Settling tolerance [rad] and [rad/s], > 0.
    max_time_scaling : float
        Largest factor (>= 1) by which a constraint set may slow the canonical system
        before :class:`~psmkit.errors.InfeasibleError` is raised.
    solver_eps : float
        Absolute tolerance of ProxQP on the weight QP, > 0.

    Attributes (after :meth:`fit`)
    ------------------------------
    weights_ : (n, B) forcing weights used for reproduction (joint fit, the Gaussian's mean)
    weights_covariance_ : (n B, n B) sample covariance of the per-demonstration weights
    demo_weights_ : (N, n, B) per-demonstration weights
    starts_, goals_ : (N, n) smoothed first and last positions [rad]
    durations_ : (N,) demonstration durations [s]
    phase_axis_ : (n,) first principal axis ``v1`` of the training positions
    """

    name: ClassVar[str] = "dmp"

    #: A DMP honours a constraint set by slowing its canonical system uniformly until
    #: the rollout's phase speed stays under the set's ``max_phase_speed()``.
    constraint_support: ClassVar[frozenset[str]] = frozenset({"phase_speed"})
    default_evaluator: ClassVar[str | None] = "dtw"

    def __init__(
        self,
        n_basis: int = 20,
        alpha: float = 25.0,
        beta: float = 6.25,
        alpha_z: float | None = None,
        basis_overlap: float = 0.8,
        forcing_scaling: str = "pastor",
        regularization: float = 1e-6,
        tau: float | None = None,
        rate_hz: float = 100.0,
        settle_factor: float = 0.5,
        goal_tolerance: float = 1e-3,
        max_time_scaling: float = 10.0,
        solver_eps: float = 1e-9,
    ) -> None:
        if (
            isinstance(n_basis, bool)
            or not isinstance(n_basis, int | np.integer)
            or not 2 <= n_basis <= MAX_BASIS
        ):
            raise ConfigError(
                f"dmp option n_basis must be an integer from 2 to {MAX_BASIS}, got {n_basis!r}"
            )
        self.n_basis = int(n_basis)
        self.alpha = _check_positive("alpha", alpha)
        self.beta = _check_positive("beta", beta)
        self.alpha_z_option = (
            None
            if alpha_z is None
            else _check_positive("alpha_z", alpha_z, "a positive number or null")
        )
        self.basis_overlap = _check_positive("basis_overlap", basis_overlap, "a number in (0, 1)")
        if self.basis_overlap >= 1:
            raise ConfigError(
                f"dmp option basis_overlap must be a number in (0, 1), got {basis_overlap!r}"
            )
        if forcing_scaling not in FORCING_SCALINGS:
            raise ConfigError(
                f"dmp option forcing_scaling must be one of {', '.join(FORCING_SCALINGS)}, got {forcing_scaling!r}"
            )
        self.forcing_scaling = str(forcing_scaling)
        if (
            regularization is None
            or not np.isfinite(float(regularization))
            or float(regularization) < 0
        ):
            raise ConfigError(
                f"dmp option regularization must be a number >= 0, got {regularization!r}"
            )
        self.regularization = float(regularization)
        self.tau = (
            None if tau is None else _check_positive("tau", tau, "a positive duration [s] or null")
        )
        self.rate_hz = _check_positive("rate_hz", rate_hz, "a positive rate [Hz]")
        if (
            settle_factor is None
            or not np.isfinite(float(settle_factor))
            or float(settle_factor) < 0
        ):
            raise ConfigError(
                f"dmp option settle_factor must be a number >= 0, got {settle_factor!r}"
            )
        self.settle_factor = float(settle_factor)
        self.goal_tolerance = _check_positive(
            "goal_tolerance", goal_tolerance, "a positive tolerance [rad]"
        )
        self.max_time_scaling = _check_positive(
            "max_time_scaling", max_time_scaling, "a number >= 1"
        )
        if self.max_time_scaling < 1:
            raise ConfigError(
                f"dmp option max_time_scaling must be a number >= 1, got {max_time_scaling!r}"
            )
        self.solver_eps = _check_positive("solver_eps", solver_eps)
        self.alpha_z = self.alpha / 3.0 if self.alpha_z_option is None else self.alpha_z_option
        self.centers, self.widths = self._basis(self.n_basis, self.alpha_z, self.basis_overlap)
        self._fitted = False

    # ------------------------------------------------------------------ options and basis
    @property
    def options(self) -> dict[str, Any]:
        """The constructor options, as in the config file."""
        return {
            "n_basis": self.n_basis,
            "alpha": self.alpha,
            "beta": self.beta,
            "alpha_z": self.alpha_z_option,
            "basis_overlap": self.basis_overlap,
            "forcing_scaling": self.forcing_scaling,
            "regularization": self.regularization,
            "tau": self.tau,
            "rate_hz": self.rate_hz,
            "settle_factor": self.settle_factor,
            "goal_tolerance": self.goal_tolerance,
            "max_time_scaling": self.max_time_scaling,
            "solver_eps": self.solver_eps,
        }

    @staticmethod
    def _basis(n_basis: int, alpha_z: float, overlap: float) -> tuple[np.ndarray, np.ndarray]:
        centers = np.exp(-alpha_z * np.arange(n_basis) / (n_basis - 1))
        widths = np.empty(n_basis)
        widths[:-1] = -np.log(overlap) / np.diff(centers) ** 2
        widths[-1] = widths[-2]
        return centers, widths

    def canonical_phase(self, t: np.ndarray, tau: float) -> np.ndarray:
        """``z(t) = exp(-alpha_z t / tau)``, t [s] of any shape."""
        return np.exp(-self.alpha_z * np.asarray(t, dtype=float) / tau)

    def features(self, z: np.ndarray) -> np.ndarray:
        """Forcing-term features ``z psi_i(z) / sum psi(z)``, shape (len(z), B)."""
        z = np.atleast_1d(np.asarray(z, dtype=float))
        activations = np.exp(-self.widths[None, :] * (z[:, None] - self.centers[None, :]) ** 2)
        return z[:, None] * activations / activations.sum(axis=1, keepdims=True)

    def _require_fitted(self) -> None:
        if not self._fitted:
            raise ConfigError("the dmp model is not fitted yet; call fit(demos) first")

    @property
    def n_joints(self) -> int:
        """n."""
        return len(self.joint_names)

    @property
    def reproduction_tau(self) -> float:
        """Temporal scale [s] of reproductions: the ``tau`` option or the mean demonstration duration."""
        self._require_fitted()
        return float(self.tau if self.tau is not None else np.mean(self.durations_))

    # ---------------------------------------------------------------------------- fitting
    def _forcing_targets(self, demo: Demonstration) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Features (T, B), targets (T, n) and the per-joint forcing amplitude (n,) of one demonstration."""
        t = demo.t - demo.t[0]
        tau = demo.duration
        y, yd, ydd = demo.q_smooth, demo.qd, demo.qdd
        y0, goal = y[0], y[-1]
        z = self.canonical_phase(t, tau)
        spring = self.alpha * (self.beta * (goal - y) - tau * yd)
        if self.forcing_scaling == "pastor":
            spring = spring - self.alpha * self.beta * (goal - y0)[None, :] * z[:, None]
        targets = tau**2 * ydd - spring
        amplitude = (goal - y0) if self.forcing_scaling == "difference" else np.ones(demo.n_joints)
        return self.features(z), targets, amplitude

    def _solve_weights(
        self, blocks: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray]]
    ) -> np.ndarray:
        """The regularised least-squares QP over ``blocks`` of (features, targets, amplitude); W (n, B)."""
        n = blocks[0][1].shape[1]
        n_samples = sum(block[0].shape[0] for block in blocks)
        weights = cp.Variable((n, self.n_basis))
        scaled = np.ones((n, self.n_basis))
        objective = 0
        # Per block, F^T F and F^T targets once (T x B products), not per joint: joint j's rows
        # are amplitude[j] * F, so its Gram matrix is amplitude[j]^2 F^T F.
        products = [(features.T @ features, features.T @ targets, amplitude) for features, targets, amplitude in blocks]
        for j in range(n):
            gram = np.zeros((self.n_basis, self.n_basis))
            linear = np.zeros(self.n_basis)
            for shared, cross, amplitude in products:
                gram = gram + amplitude[j] ** 2 * shared / n_samples
                linear = linear + amplitude[j] * cross[:, j] / n_samples
            ridge = self.regularization * float(np.mean(np.diag(gram)))
            hessian = gram + ridge * np.eye(self.n_basis)
            # Jacobi scaling w = u / sqrt(diag H) of each joint's (separable) block, to a unit
            # diagonal: the minimiser is unchanged, and without it ProxQP reports 'unbounded'
            # on the small eigenvalues of the late, weakly excited bases (measured: status
            # 'unbounded' at cond(H) = 2.5e4; after scaling cond(H) drops by orders of magnitude).
            jacobi = 1.0 / np.sqrt(np.diag(hessian))
            hessian = 0.5 * (hessian + hessian.T) * np.outer(jacobi, jacobi)
            scaled[j] = jacobi
            objective = (
                objective
                + cp.quad_form(weights[j], cp.psd_wrap(hessian))
                - 2 * (linear * jacobi) @ weights[j]
            )
        problem = cp.Problem(cp.Minimize(objective))
        # rho is ProxQP's proximal step: with cvxpy's default 1e-6 ProxQP reported 'unbounded'
        # on this well-posed but ill-conditioned QP (30 bases, cond 1.4e5 after scaling); 1e-10
        # solved every case tried (20-40 bases, ridge 0-1e-6) to a relative 1e-11.
        try:
            problem.solve(
                solver=cp.PROXQP,
                eps_abs=self.solver_eps,
                eps_rel=0.0,
                max_iter=100_000,
                rho=_PROXQP_RHO,
            )
        except cp.error.SolverError as error:
            raise SolverError(f"dmp: ProxQP failed on the forcing-weight QP: {error}") from error
        if problem.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or weights.value is None:
            raise SolverError(
                f"dmp: ProxQP returned status {problem.status!r} on the forcing-weight QP; "
                "raise regularization or check the demonstrations"
            )
        return np.asarray(weights.value, dtype=float) * scaled

    def fit(self, demos: Sequence[Demonstration]) -> DMPModel:
        """Fit the forcing weights jointly to all ``demos`` (and each alone, for their spread)."""
        self.joint_names = check_demonstration_set(demos)
        blocks = [self._forcing_targets(demo) for demo in demos]
        if self.forcing_scaling == "difference":
            amplitudes = np.array([block[2] for block in blocks])
            flat = np.all(np.abs(amplitudes) < 1e-9, axis=0)
            if np.any(flat):
                names = [self.joint_names[j] for j in np.flatnonzero(flat)]
                raise ConfigError(
                    f"dmp: joints {names} end where they start in every demonstration, so the "
                    "'difference' forcing scaling (g - y0) is zero; use forcing_scaling 'pastor' or 'none'"
                )
        self.weights_ = self._solve_weights(blocks)
        self.demo_weights_ = np.array([self._solve_weights([block]) for block in blocks])
        flat_weights = self.demo_weights_.reshape(len(demos), -1)
        if len(demos) > 1:
            self.weights_covariance_ = np.atleast_2d(np.cov(flat_weights, rowvar=False))
        else:
            self.weights_covariance_ = np.zeros((flat_weights.shape[1], flat_weights.shape[1]))
        self.starts_ = np.array([d.q_smooth[0] for d in demos])
        self.goals_ = np.array([d.q_smooth[-1] for d in demos])
        self.durations_ = np.array([d.duration for d in demos])
        self.phase_axis_ = principal_axes(demos)[:, 0].copy()
        self._fitted = True
        return self

    # ----------------------------------------------------------------------- dynamics
    def _acceleration_law(
        self, start: np.ndarray, goal: np.ndarray, tau: float
    ) -> Callable[[float, np.ndarray, np.ndarray], np.ndarray]:
        weights = self.weights_
        amplitude = (goal - start) if self.forcing_scaling == "difference" else np.ones_like(goal)
        alpha, beta = self.alpha, self.beta
        pastor = self.forcing_scaling == "pastor"

        def acceleration(t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
            z = float(np.exp(-self.alpha_z * t / tau))
            forcing = amplitude * (weights @ self.features(np.array([z]))[0])
            spring = beta * (goal - q) - tau * qd
            if pastor:
                spring = spring - beta * (goal - start) * z
            return (alpha * spring + forcing) / tau**2

        return acceleration

    def _check_state(
        self, name: str, value: np.ndarray | None, default: np.ndarray | None = None
    ) -> np.ndarray:
        if value is None:
            if default is None:
                raise ConfigError(f"dmp: {name} is required")
            return np.array(default, dtype=float)
        array = np.asarray(value, dtype=float).reshape(-1)
        if array.shape != (self.n_joints,):
            raise ConfigError(
                f"dmp: {name} must have shape ({self.n_joints},) for joints {self.joint_names}, got {np.shape(value)}"
            )
        if not np.all(np.isfinite(array)):
            raise ConfigError(f"dmp: {name} holds NaN or infinite values: {array}")
        return array

    def _rollout(
        self, start: np.ndarray, goal: np.ndarray, start_velocity: np.ndarray, tau: float
    ) -> Trajectory:
        """Fixed-step RK4 from t = 0 to tau, then settling on the goal."""
        acceleration = self._acceleration_law(start, goal, tau)
        dt = 1.0 / self.rate_hz
        n_main = max(int(np.ceil(tau * self.rate_hz - 1e-9)), 1)
        n_max = n_main + int(np.ceil(self.settle_factor * tau * self.rate_hz))
        times = [0.0]
        positions = [start.copy()]
        velocities = [start_velocity.copy()]
        accelerations = [acceleration(0.0, start, start_velocity)]
        q, qd = start.copy(), start_velocity.copy()
        for step in range(1, n_max + 1):
            t = (step - 1) * dt
            k1v = acceleration(t, q, qd)
            k1q = qd
            k2v = acceleration(t + dt / 2, q + dt / 2 * k1q, qd + dt / 2 * k1v)
            k2q = qd + dt / 2 * k1v
            k3v = acceleration(t + dt / 2, q + dt / 2 * k2q, qd + dt / 2 * k2v)
            k3q = qd + dt / 2 * k2v
            k4v = acceleration(t + dt, q + dt * k3q, qd + dt * k3v)
            k4q = qd + dt * k3v
            q = q + dt / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
            qd = qd + dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
            times.append(step * dt)
            positions.append(q)
            velocities.append(qd)
            accelerations.append(acceleration(step * dt, q, qd))
            if (
                step >= n_main
                and np.max(np.abs(goal - q)) <= self.goal_tolerance
                and np.max(np.abs(qd)) <= self.goal_tolerance
            ):
                break
        t = np.array(times)
        z = self.canonical_phase(t, tau)
        info = {
            "model": self.name,
            "tau": float(tau),
            "canonical_phase": z,
            "settle_time": float(max(t[-1] - n_main * dt, 0.0)),
            "final_error": float(np.max(np.abs(goal - positions[-1]))),
            # the stopping test above; a rollout may end unsettled (at tau + settle_factor tau), and is
            # still returned: the baseline is compared as it runs (the psm raises ReproductionError)
            "settled": bool(np.max(np.abs(goal - positions[-1])) <= self.goal_tolerance
                            and np.max(np.abs(velocities[-1])) <= self.goal_tolerance),
            "forcing_scaling": self.forcing_scaling,
            "integrator": f"rk4 at {self.rate_hz:g} Hz",
        }
        return Trajectory(
            t,
            np.array(positions),
            np.array(velocities),
            np.array(accelerations),
            self.joint_names,
            info,
        )

    # -------------------------------------------------------------------- reproduction
    def reproduce(
        self,
        start: np.ndarray,
        goal: np.ndarray | None = None,
        *,
        start_velocity: np.ndarray | None = None,
        goal_velocity: np.ndarray | None = None,
        constraints: Sequence[Any] = (),
    ) -> Trajectory:
        """Roll out the DMP from ``start`` to ``goal`` (default: the training demonstrations' mean goal).

        Parameters
        ----------
        start, goal : arrays, shape (n,) [rad]
        start_velocity : array, shape (n,) [rad/s], optional (default at rest)
        goal_velocity : must be None or zero: a discrete DMP ends at rest.
        constraints : constraint sets honoured the ``phase_speed`` way (e.g.
            ``phase_velocity_limit``): the canonical system is slowed uniformly (``tau``
            multiplied by ``info["time_scaling"]``) until ``|qd @ v1| <= max_phase_speed()``
            along the whole rollout; any other set is refused.

        Returns
        -------
        Trajectory
            ``info`` holds ``tau``, ``time_scaling``, ``canonical_phase`` (z, shape (T,)),
            ``phase_speed_peak`` [rad/s], ``settle_time``, ``final_error``, ``constraints``
            and a ``note`` when a limit was met by slowing down.
        """
        self._require_fitted()
        start = self._check_state("start", start)
        goal = self._check_state("goal", goal, self.goals_.mean(axis=0))
        velocity = self._check_state("start_velocity", start_velocity, np.zeros(self.n_joints))
        if goal_velocity is not None and np.any(np.asarray(goal_velocity, dtype=float) != 0):
            raise ConfigError(
                "dmp: a discrete DMP ends at rest, so goal_velocity must be None or zero; "
                "use a model with final-velocity support (e.g. psm) for a moving goal"
            )
        psmkit.check_constraint_support(self, constraints)
        handlers = [(c, self._stretch_for_phase_velocity) for c in constraints]
        base_tau = self.reproduction_tau
        scaling = 1.0
        trajectory = self._rollout(start, goal, velocity, base_tau)
        for _ in range(_MAX_STRETCH_ITERATIONS):
            needed = max(
                (handler(constraint, trajectory) for constraint, handler in handlers), default=1.0
            )
            if needed <= 1.0:
                break
            scaling *= needed * (1.0 + _STRETCH_MARGIN)
            if scaling > self.max_time_scaling:
                raise InfeasibleError(
                    f"dmp: meeting constraint sets {[c.name for c, _ in handlers]} needs the canonical "
                    f"system slowed by more than max_time_scaling = {self.max_time_scaling:g} "
                    f"(reached {scaling:.3g}); raise max_time_scaling or relax the limits"
                )
            trajectory = self._rollout(start, goal, velocity, base_tau * scaling)
        else:
            raise InfeasibleError(
                f"dmp: constraint sets {[c.name for c, _ in handlers]} still violated after "
                f"{_MAX_STRETCH_ITERATIONS} time stretches (scaling {scaling:.3g})"
            )
        xdot = trajectory.qd @ self.phase_axis_
        info = trajectory.info
        info["time_scaling"] = float(scaling)
        info["phase_speed_peak"] = float(np.max(np.abs(xdot)))
        info["constraints"] = [c.name for c in constraints]
        if scaling > 1.0:
            info["note"] = (
                f"canonical system slowed uniformly by {scaling:.4g} (tau {base_tau:.4g} s -> "
                f"{base_tau * scaling:.4g} s) to respect {', '.join(info['constraints'])}"
            )
        elif handlers:
            info["note"] = "constraint sets already respected at the nominal tau; no slowing needed"
        return trajectory

    def _stretch_for_phase_velocity(self, constraint: Any, trajectory: Trajectory) -> float:
        """Slowing factor so that ``|qd @ v1| <= max_phase_speed()``; velocities scale by 1 / factor."""
        v_max = constraint.max_phase_speed()
        if v_max is None or not np.isfinite(float(v_max)) or float(v_max) <= 0:
            raise ConfigError(
                f"dmp: constraint set {constraint.name!r} needs a positive max_phase_speed() [rad/s], got {v_max!r}"
            )
        v_max = float(v_max)
        xdot = np.abs(trajectory.qd @ self.phase_axis_)
        if xdot[0] > v_max:
            raise InfeasibleError(
                f"dmp: the start velocity already has phase speed {xdot[0]:.4g} rad/s > v_max = "
                f"{v_max:.4g} rad/s ({constraint.name}); slowing the canonical system cannot fix it"
            )
        return float(np.max(xdot) / v_max)

    def controller(self, start: np.ndarray, goal: np.ndarray | None = None) -> DMPController:
        """The closed-loop DMP as a :class:`DMPController` ``(q, qd) -> qdd``.

        It carries the canonical time internally and advances it by ``1 / rate_hz``
        per call (see :class:`DMPController`).
        """
        self._require_fitted()
        start = self._check_state("start", start)
        goal = self._check_state("goal", goal, self.goals_.mean(axis=0))
        tau = self.reproduction_tau
        return DMPController(self._acceleration_law(start, goal, tau), 1.0 / self.rate_hz, tau)

    # ----------------------------------------------------------------------------- I/O
    def to_data(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Arrays ``weights, weights_covariance, demo_weights, starts, goals, durations,
        phase_axis`` and metadata ``{options, joint_names, data_version}``."""
        self._require_fitted()
        arrays = {
            "weights": self.weights_,
            "weights_covariance": self.weights_covariance_,
            "demo_weights": self.demo_weights_,
            "starts": self.starts_,
            "goals": self.goals_,
            "durations": self.durations_,
            "phase_axis": self.phase_axis_,
        }
        meta = {
            "data_version": DATA_VERSION,
            "options": self.options,
            "joint_names": list(self.joint_names),
        }
        return {k: np.array(v, dtype=float) for k, v in arrays.items()}, meta

    @classmethod
    def from_data(cls, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> DMPModel:
        """Rebuild a fitted model from :meth:`to_data` output."""
        version = meta.get("data_version")
        if version != DATA_VERSION:
            raise ModelFormatError(
                f"dmp: data version {version!r} is not supported (this psmkit reads {DATA_VERSION})"
            )
        missing = {
            "weights",
            "weights_covariance",
            "demo_weights",
            "starts",
            "goals",
            "durations",
            "phase_axis",
        } - set(arrays)
        if missing:
            raise ModelFormatError(f"dmp: saved data lacks arrays {sorted(missing)}")
        weights = np.asarray(arrays["weights"])
        n_basis = meta["options"].get("n_basis", 20)
        if weights.ndim != 2 or weights.shape != (len(meta["joint_names"]), n_basis):
            # checked before the constructor, which builds n_basis basis functions
            raise ModelFormatError(
                f"dmp: weights have shape {weights.shape}, expected "
                f"({len(meta['joint_names'])}, {n_basis!r}) from joint_names and n_basis"
            )
        model = cls(**meta["options"])
        model.joint_names = tuple(meta["joint_names"])
        model.weights_ = np.asarray(arrays["weights"], dtype=float)
        model.weights_covariance_ = np.asarray(arrays["weights_covariance"], dtype=float)
        model.demo_weights_ = np.asarray(arrays["demo_weights"], dtype=float)
        model.starts_ = np.asarray(arrays["starts"], dtype=float)
        model.goals_ = np.asarray(arrays["goals"], dtype=float)
        model.durations_ = np.asarray(arrays["durations"], dtype=float)
        model.phase_axis_ = np.asarray(arrays["phase_axis"], dtype=float)
        if model.weights_.shape != (len(model.joint_names), model.n_basis):
            raise ModelFormatError(
                f"dmp: weights have shape {model.weights_.shape}, expected "
                f"({len(model.joint_names)}, {model.n_basis})"
            )
        model._fitted = True
        return model

    def __repr__(self) -> str:
        state = f"fitted on {len(self.durations_)} demos" if self._fitted else "not fitted"
        return f"<DMPModel 'dmp' B={self.n_basis} scaling={self.forcing_scaling!r} {state}>"


def register(registry: psmkit.Registry) -> None:
    """Register the dmp model."""
    registry.add_model(DMPModel)
