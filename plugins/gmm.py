"""Gaussian mixture model over time and joint positions, with GMR: a baseline model and evaluator.

Each training demonstration is time-normalised to ``s in [0, 1]`` and resampled
to ``n_samples_per_demo`` evenly spaced points of its smoothed positions; a GMM
with full covariances is fitted to the stacked ``[s, q]`` by EM
(``sklearn.mixture.GaussianMixture``, fixed ``random_state``). Gaussian mixture
regression (GMR) conditions it on ``s``, giving the mean trajectory and its
covariance (:class:`TimeGMR`, plain numpy).

Notation
--------
K : mixture components; n : joints; D = 1 + n : dimension of ``[s, q]``
s : normalised time in [0, 1]; m : samples of a grid
priors : (K,); means : (K, D); covariances : (K, D, D)

GMR, for one ``s``: responsibilities ``h_k(s) ∝ pi_k N(s; mu_s,k, S_ss,k)``; component
conditionals ``mu_k(s) = mu_q,k + S_qs,k / S_ss,k (s - mu_s,k)`` and
``S_k = S_qq,k - S_qs,k S_sq,k / S_ss,k``; moment-matched mean ``mu(s) = sum_k h_k mu_k(s)``
and covariance ``S(s) = sum_k h_k (S_k + mu_k mu_k^T) - mu mu^T``.

Plugins
-------
``gmm`` (:class:`GMMModel`), a trajectory model: the GMR mean over a time grid of
the mean training duration, adapted to a new start and goal by smoothly
blended offsets; under ``phase_velocity_limit`` a QP stays closest to it in the
covariance-weighted norm over a time grid stretched as needed.

``gmm_likelihood`` (:class:`GMMLikelihoodEvaluator`): the covariance-weighted
(Mahalanobis) distance of a demonstration from the GMR mean, averaged over
normalised time, per joint and in total; or its negative log-likelihood under
the conditional mixture.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Any, ClassVar

import cvxpy as cp
import numpy as np
import scipy.sparse as sparse
from scipy.special import logsumexp
from sklearn.exceptions import ConvergenceWarning
from sklearn.mixture import GaussianMixture
from threadpoolctl import threadpool_limits

import psmkit
from psmkit.demonstration import Demonstration, Trajectory, check_demonstration_set
from psmkit.errors import ConfigError, InfeasibleError, ModelFormatError, SolverError
from psmkit.phase import principal_axes
from psmkit.smoothing import derivatives

__all__ = [
    "TimeGMR",
    "GMMModel",
    "GMMLikelihoodEvaluator",
    "fit_time_gmm",
    "time_normalised_samples",
    "register",
]

#: Version of the arrays/metadata layout written by ``to_data``.
DATA_VERSION = 1
METRICS = ("distance", "nll")
QP_SOLVERS = ("CLARABEL", "PROXQP", "OSQP")
_PARTS = ("beginning", "middle", "end")
#: The QP bounds the phase speed of finite differences this much below v_max, so the
#: smoothing differentiator's velocities stay within the limit.
_QP_SPEED_MARGIN = 5e-3
_BISECTION_STEPS = 6
#: Fraction of the movement over which a start or goal velocity correction acts.
_VELOCITY_BLEND_WIDTH = 0.2
_MAX_TIGHTENING = 4


# --------------------------------------------------------------------------- numerics


def _minimum_jerk(s: np.ndarray) -> np.ndarray:
    """The blend ``10 s^3 - 15 s^4 + 6 s^5``: 0 -> 1 with zero velocity and acceleration at both ends."""
    return 10 * s**3 - 15 * s**4 + 6 * s**5


def _velocity_blend(s: np.ndarray, width: float) -> np.ndarray:
    """``width h(s / width)`` with ``h(u) = u - 6 u^3 + 8 u^4 - 3 u^5`` on [0, 1], 0 after.

    Value 0 and slope 1 at s = 0, curvature 0 there; value, slope and curvature 0 from
    ``s = width`` on, so a velocity correction stays near its end of the movement.
    """
    u = np.clip(s / width, 0.0, 1.0)
    return width * (u - 6 * u**3 + 8 * u**4 - 3 * u**5)


class TimeGMR:
    """Gaussian mixture regression of joint positions on normalised time.

    Parameters
    ----------
    priors : array, shape (K,)
    means : array, shape (K, 1 + n); column 0 is time
    covariances : array, shape (K, 1 + n, 1 + n)
    """

    def __init__(self, priors: np.ndarray, means: np.ndarray, covariances: np.ndarray) -> None:
        self.priors = np.asarray(priors, dtype=float)
        self.means = np.asarray(means, dtype=float)
        self.covariances = np.asarray(covariances, dtype=float)
        k, d = self.means.shape
        if self.priors.shape != (k,) or self.covariances.shape != (k, d, d) or d < 2:
            raise ModelFormatError(
                f"GMR: priors {self.priors.shape}, means {self.means.shape} and covariances "
                f"{self.covariances.shape} do not describe one mixture over [s, q]"
            )
        self._var_s = self.covariances[:, 0, 0]
        self._gain = self.covariances[:, 1:, 0] / self._var_s[:, None]  # (K, n)
        self.component_covariances = (
            self.covariances[:, 1:, 1:]
            - np.einsum("ki,kj->kij", self.covariances[:, 1:, 0], self.covariances[:, 0, 1:])
            / self._var_s[:, None, None]
        )

    @property
    def n_components(self) -> int:
        """K."""
        return int(self.priors.shape[0])

    @property
    def n_joints(self) -> int:
        """n."""
        return int(self.means.shape[1] - 1)

    def responsibilities(self, s: np.ndarray) -> np.ndarray:
        """``h_k(s)``, shape (m, K), for normalised times ``s`` of shape (m,)."""
        s = np.atleast_1d(np.asarray(s, dtype=float))
        log_h = self._log_time_terms(s)
        return np.exp(log_h - logsumexp(log_h, axis=1, keepdims=True))

    def _log_time_terms(self, s: np.ndarray) -> np.ndarray:
        diff = s[:, None] - self.means[None, :, 0]
        return (
            np.log(self.priors)[None, :]
            - 0.5 * np.log(2 * np.pi * self._var_s)[None, :]
            - 0.5 * diff**2 / self._var_s[None, :]
        )

    def component_means(self, s: np.ndarray) -> np.ndarray:
        """``mu_k(s)``, shape (m, K, n)."""
        s = np.atleast_1d(np.asarray(s, dtype=float))
        return (
            self.means[None, :, 1:]
            + self._gain[None] * (s[:, None] - self.means[None, :, 0])[:, :, None]
        )

    def condition(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Moment-matched conditional mean (m, n) [rad] and covariance (m, n, n) [rad^2] at ``s`` (m,)."""
        h = self.responsibilities(s)
        mu_k = self.component_means(s)
        mean = np.einsum("mk,mki->mi", h, mu_k)
        second = np.einsum("mk,kij->mij", h, self.component_covariances) + np.einsum(
            "mk,mki,mkj->mij", h, mu_k, mu_k
        )
        return mean, second - np.einsum("mi,mj->mij", mean, mean)

    def log_density(self, s: np.ndarray, q: np.ndarray, joint: int | None = None) -> np.ndarray:
        """``log p(q | s)`` under the conditional mixture, shape (m,); one joint's marginal with ``joint``."""
        s = np.atleast_1d(np.asarray(s, dtype=float))
        q = np.asarray(q, dtype=float).reshape(len(s), -1)
        log_h = self._log_time_terms(s)
        log_h = log_h - logsumexp(log_h, axis=1, keepdims=True)
        mu_k = self.component_means(s)
        if joint is not None:
            var = self.component_covariances[:, joint, joint]
            diff = q[:, joint][:, None] - mu_k[:, :, joint]
            log_n = -0.5 * (np.log(2 * np.pi * var)[None, :] + diff**2 / var[None, :])
            return logsumexp(log_h + log_n, axis=1)
        n = self.n_joints
        log_n = np.empty_like(log_h)
        for k in range(self.n_components):
            chol = np.linalg.cholesky(self.component_covariances[k])
            diff = q - mu_k[:, k, :]
            solved = np.linalg.solve(chol, diff.T)
            log_det = 2 * np.sum(np.log(np.diag(chol)))
            log_n[:, k] = -0.5 * (n * np.log(2 * np.pi) + log_det + np.sum(solved**2, axis=0))
        return logsumexp(log_h + log_n, axis=1)


def time_normalised_samples(demo: Demonstration, n_samples: int) -> tuple[np.ndarray, np.ndarray]:
    """``s`` (m,) evenly spaced in [0, 1] and the smoothed positions (m, n) there, by linear interpolation."""
    s = np.linspace(0.0, 1.0, n_samples)
    s_demo = (demo.t - demo.t[0]) / demo.duration
    q = np.column_stack([np.interp(s, s_demo, demo.q_smooth[:, j]) for j in range(demo.n_joints)])
    return s, q


def _check_gmm_options(
    owner: str,
    n_components: int | str,
    max_components: int,
    reg_covar: float,
    max_iter: int,
    n_init: int,
    random_state: int,
    n_samples_per_demo: int,
) -> None:
    def is_int(value: Any) -> bool:
        return isinstance(value, int | np.integer) and not isinstance(value, bool)

    if not (n_components == "bic" or (is_int(n_components) and n_components >= 1)):
        raise ConfigError(
            f"{owner} option n_components must be an integer >= 1 or 'bic', got {n_components!r}"
        )
    if not is_int(max_components) or max_components < 1:
        raise ConfigError(
            f"{owner} option max_components must be an integer >= 1, got {max_components!r}"
        )
    if not np.isfinite(float(reg_covar)) or float(reg_covar) <= 0:
        raise ConfigError(
            f"{owner} option reg_covar must be a positive number [rad^2], got {reg_covar!r}"
        )
    if not is_int(max_iter) or max_iter < 1:
        raise ConfigError(f"{owner} option max_iter must be an integer >= 1, got {max_iter!r}")
    if not is_int(n_init) or n_init < 1:
        raise ConfigError(f"{owner} option n_init must be an integer >= 1, got {n_init!r}")
    if not is_int(random_state) or random_state < 0:
        raise ConfigError(
            f"{owner} option random_state must be an integer >= 0, got {random_state!r}"
        )
    if not is_int(n_samples_per_demo) or n_samples_per_demo < 10:
        raise ConfigError(
            f"{owner} option n_samples_per_demo must be an integer >= 10, got {n_samples_per_demo!r}"
        )


def fit_time_gmm(
    demos: Sequence[Demonstration],
    n_components: int | str = "bic",
    max_components: int = 8,
    reg_covar: float = 1e-6,
    max_iter: int = 500,
    n_init: int = 1,
    random_state: int = 0,
    n_samples_per_demo: int = 100,
) -> tuple[GaussianMixture, dict[str, Any]]:
    """Fit a full-covariance GMM to time-normalised ``[s, q]`` of ``demos`` by EM.

    With ``n_components="bic"`` every K in ``1..max_components`` is fitted and the
    lowest BIC wins. Returns the mixture and ``{"n_components", "bic": {K: value}, "converged"}``.
    """
    check_demonstration_set(demos)
    data = np.vstack(
        [np.column_stack(time_normalised_samples(d, n_samples_per_demo)) for d in demos]
    )
    candidates = range(1, max_components + 1) if n_components == "bic" else [int(n_components)]
    if max(candidates) > data.shape[0]:
        raise ConfigError(
            f"{max(candidates)} mixture components cannot be fitted to {data.shape[0]} samples; "
            "lower n_components/max_components or raise n_samples_per_demo"
        )
    best: GaussianMixture | None = None
    bic: dict[int, float] = {}
    for k in candidates:
        mixture = GaussianMixture(
            n_components=k,
            covariance_type="full",
            reg_covar=reg_covar,
            max_iter=max_iter,
            n_init=n_init,
            random_state=random_state,
        )
        # One BLAS/OpenMP thread: on these few hundred samples threads only contend
        # (measured 10x slower with 2 threads on a loaded 2-core machine).
        with warnings.catch_warnings(), threadpool_limits(limits=1):
            warnings.simplefilter("ignore", ConvergenceWarning)
            mixture.fit(data)
        bic[k] = float(mixture.bic(data))
        if best is None or bic[k] < bic[best.n_components]:
            best = mixture
    assert best is not None
    return best, {
        "n_components": int(best.n_components),
        "bic": bic,
        "converged": bool(best.converged_),
    }


def _gmr_arrays(gmr: TimeGMR) -> dict[str, np.ndarray]:
    return {"priors": gmr.priors, "means": gmr.means, "covariances": gmr.covariances}


def _gmr_from_arrays(arrays: dict[str, np.ndarray], owner: str) -> TimeGMR:
    missing = {"priors", "means", "covariances"} - set(arrays)
    if missing:
        raise ModelFormatError(f"{owner}: saved data lacks arrays {sorted(missing)}")
    return TimeGMR(arrays["priors"], arrays["means"], arrays["covariances"])


# ------------------------------------------------------------------------------ model


class GMMModel(psmkit.TrajectoryModel):
    """GMM/GMR over normalised time and joint positions, as a trajectory model.

    Parameters
    ----------
    n_components : int or "bic"
        Mixture components K, or ``"bic"`` to choose K in ``1..max_components`` by BIC.
    max_components : int
        Largest K tried with ``"bic"`` (>= 1).
    reg_covar : float
        Added to the covariance diagonals [rad^2] (> 0).
    max_iter, n_init, random_state : int
        EM iterations (>= 1), initialisations (>= 1) and the fixed seed (>= 0).
    n_samples_per_demo : int
        Evenly spaced normalised-time samples per demonstration (>= 10), so every
        demonstration weighs the same whatever its sampling rate.
    rate_hz : float
        Sampling rate [Hz] of reproductions (> 0).
    smoothing_window_s : float
        Window [s] of the smoothing differentiator for ``qd`` and ``qdd`` (> 0).
    max_deviation : float
        Under a phase-velocity limit: the mean Mahalanobis distance (in standard deviations,
        > 0) from the GMR mean the QP solution may keep; the time grid is stretched until it holds.
    max_time_scaling : float
        Largest stretch of the time grid (>= 1) before InfeasibleError.
    qp_solver : {"CLARABEL", "PROXQP", "OSQP"}
        CVXPY solver of the velocity-limit QP (about 700 variables at 100 Hz). CLARABEL by
        default: cvxpy hands ProxQP a dense copy (its sparse path fails with proxsuite 0.8),
        measured 5.1 s against 0.09 s for CLARABEL on one such QP; OSQP ended inaccurate.
    """

    name: ClassVar[str] = "gmm"

    #: The GMM honours a constraint set by a QP that stays closest to its GMR mean while
    #: keeping the phase speed under the set's ``max_phase_speed()``.
    constraint_support: ClassVar[frozenset[str]] = frozenset({"phase_speed"})
    default_evaluator: ClassVar[str | None] = "gmm_likelihood"

    def __init__(
        self,
        n_components: int | str = "bic",
        max_components: int = 8,
        reg_covar: float = 1e-6,
        max_iter: int = 500,
        n_init: int = 1,
        random_state: int = 0,
        n_samples_per_demo: int = 100,
        rate_hz: float = 100.0,
        smoothing_window_s: float = 0.1,
        max_deviation: float = 1.0,
        max_time_scaling: float = 10.0,
        qp_solver: str = "CLARABEL",
    ) -> None:
        _check_gmm_options(
            "gmm",
            n_components,
            max_components,
            reg_covar,
            max_iter,
            n_init,
            random_state,
            n_samples_per_demo,
        )
        for option, value in (
            ("rate_hz", rate_hz),
            ("smoothing_window_s", smoothing_window_s),
            ("max_deviation", max_deviation),
        ):
            if value is None or not np.isfinite(float(value)) or float(value) <= 0:
                raise ConfigError(f"gmm option {option} must be a positive number, got {value!r}")
        if max_time_scaling is None or not float(max_time_scaling) >= 1:
            raise ConfigError(
                f"gmm option max_time_scaling must be a number >= 1, got {max_time_scaling!r}"
            )
        if qp_solver not in QP_SOLVERS:
            raise ConfigError(
                f"gmm option qp_solver must be one of {', '.join(QP_SOLVERS)}, got {qp_solver!r}"
            )
        self.n_components = n_components if n_components == "bic" else int(n_components)
        self.max_components = int(max_components)
        self.reg_covar = float(reg_covar)
        self.max_iter = int(max_iter)
        self.n_init = int(n_init)
        self.random_state = int(random_state)
        self.n_samples_per_demo = int(n_samples_per_demo)
        self.rate_hz = float(rate_hz)
        self.smoothing_window_s = float(smoothing_window_s)
        self.max_deviation = float(max_deviation)
        self.max_time_scaling = float(max_time_scaling)
        self.qp_solver = str(qp_solver)
        self.gmr: TimeGMR | None = None

    @property
    def options(self) -> dict[str, Any]:
        """The constructor options, as in the config file."""
        return {
            "n_components": self.n_components,
            "max_components": self.max_components,
            "reg_covar": self.reg_covar,
            "max_iter": self.max_iter,
            "n_init": self.n_init,
            "random_state": self.random_state,
            "n_samples_per_demo": self.n_samples_per_demo,
            "rate_hz": self.rate_hz,
            "smoothing_window_s": self.smoothing_window_s,
            "max_deviation": self.max_deviation,
            "max_time_scaling": self.max_time_scaling,
            "qp_solver": self.qp_solver,
        }

    def _gmm_options(self) -> dict[str, Any]:
        return {
            k: getattr(self, k)
            for k in (
                "n_components",
                "max_components",
                "reg_covar",
                "max_iter",
                "n_init",
                "random_state",
                "n_samples_per_demo",
            )
        }

    def _require_fitted(self) -> TimeGMR:
        if self.gmr is None:
            raise ConfigError("the gmm model is not fitted yet; call fit(demos) first")
        return self.gmr

    @property
    def n_joints(self) -> int:
        """n."""
        return len(self.joint_names)

    def fit(self, demos: Sequence[Demonstration]) -> GMMModel:
        """Fit the GMM by EM on the time-normalised training demonstrations."""
        self.joint_names = check_demonstration_set(demos)
        mixture, self.selection_ = fit_time_gmm(demos, **self._gmm_options())
        self.gmr = TimeGMR(mixture.weights_, mixture.means_, mixture.covariances_)
        self.lower_bound_ = float(mixture.lower_bound_)
        self.durations_ = np.array([d.duration for d in demos])
        self.goals_ = np.array([d.q_smooth[-1] for d in demos])
        self.phase_axis_ = principal_axes(demos)[:, 0].copy()
        return self

    # -------------------------------------------------------------------- reproduction
    def _check_state(
        self, name: str, value: np.ndarray | None, default: np.ndarray | None = None
    ) -> np.ndarray | None:
        if value is None:
            return None if default is None else np.array(default, dtype=float)
        array = np.asarray(value, dtype=float).reshape(-1)
        if array.shape != (self.n_joints,) or not np.all(np.isfinite(array)):
            raise ConfigError(
                f"gmm: {name} must be a finite array of shape ({self.n_joints},) for joints "
                f"{self.joint_names}, got {np.asarray(value)!r}"
            )
        return array

    def _adapted_mean(
        self,
        s: np.ndarray,
        duration: float,
        start: np.ndarray,
        goal: np.ndarray,
        start_velocity: np.ndarray,
        goal_velocity: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """GMR mean on ``s`` moved to the start and goal states by smooth blends; and its covariance.

        Positions: offsets blended by a minimum-jerk ramp over the whole movement. Velocities:
        GMR of linear-Gaussian components ends with the slope of its last component (not at
        rest); the difference to the wanted velocity is corrected by a quintic blend acting
        on the first (last) 20 % of the movement.
        """
        gmr = self._require_fitted()
        mean, covariance = gmr.condition(s)
        blend = _minimum_jerk(s)[:, None]
        q = mean + (start - mean[0]) * (1 - blend) + (goal - mean[-1]) * blend
        step = 1e-4
        ends = gmr.condition(np.array([0.0, step, 1.0 - step, 1.0]))[0]
        start_slope = (ends[1] - ends[0]) / step / duration
        goal_slope = (ends[3] - ends[2]) / step / duration
        width = _VELOCITY_BLEND_WIDTH
        q = q + (start_velocity - start_slope) * duration * _velocity_blend(s, width)[:, None]
        q = q - (goal_velocity - goal_slope) * duration * _velocity_blend(1 - s, width)[:, None]
        return q, covariance

    def _grid(self, duration: float) -> tuple[np.ndarray, np.ndarray]:
        n_samples = max(int(round(duration * self.rate_hz)) + 1, 10)
        t = np.linspace(0.0, duration, n_samples)
        return t, t / duration

    def reproduce(
        self,
        start: np.ndarray,
        goal: np.ndarray | None = None,
        *,
        start_velocity: np.ndarray | None = None,
        goal_velocity: np.ndarray | None = None,
        constraints: Sequence[Any] = (),
    ) -> Trajectory:
        """The GMR mean over the mean training duration, moved to ``start`` and ``goal``.

        Parameters
        ----------
        start, goal : arrays, shape (n,) [rad]; goal defaults to the training demonstrations' mean goal.
        start_velocity, goal_velocity : arrays, shape (n,) [rad/s], optional
            Imposed through quintic blends over the first and last 20 % of the movement
            (default: at rest, as the demonstrations start and end).
        constraints : only ``phase_velocity_limit`` (``v_max`` [rad/s]) is supported.

        Returns
        -------
        Trajectory
            ``info``: ``phase`` (normalised time, shape (T,)), ``gmr_std`` (T, n) [rad],
            ``time_scaling``, ``mean_deviation`` (mean Mahalanobis distance from the
            GMR mean), ``phase_speed_peak``, ``constraints`` and a ``note`` when a limit
            was met by slowing down.
        """
        gmr = self._require_fitted()
        start = self._check_state("start", start)
        if start is None:
            raise ConfigError("gmm: start is required")
        goal = self._check_state("goal", goal, self.goals_.mean(axis=0))
        start_velocity = self._check_state(
            "start_velocity", start_velocity, np.zeros(self.n_joints)
        )
        goal_velocity = self._check_state("goal_velocity", goal_velocity, np.zeros(self.n_joints))
        psmkit.check_constraint_support(self, constraints)
        limits = list(constraints)
        duration = float(np.mean(self.durations_))
        t, s = self._grid(duration)
        q, covariance = self._adapted_mean(s, duration, start, goal, start_velocity, goal_velocity)
        info: dict[str, Any] = {
            "model": self.name,
            "n_components": gmr.n_components,
            "time_scaling": 1.0,
            "mean_deviation": 0.0,
            "constraints": [c.name for c in constraints],
        }
        trajectory = self._trajectory(t, s, q, covariance, info)
        if limits:
            v_max = min(self._v_max(c) for c in limits)
            peak = float(np.max(np.abs(trajectory.qd @ self.phase_axis_)))
            if peak <= v_max:
                trajectory.info["note"] = (
                    "phase_velocity_limit already respected by the GMR mean; no change"
                )
            else:
                trajectory = self._reproduce_phase_velocity_limited(
                    v_max, peak, duration, start, goal, start_velocity, goal_velocity, info
                )
        trajectory.info["phase_speed_peak"] = float(
            np.max(np.abs(trajectory.qd @ self.phase_axis_))
        )
        return trajectory

    def _trajectory(
        self,
        t: np.ndarray,
        s: np.ndarray,
        q: np.ndarray,
        covariance: np.ndarray,
        info: dict[str, Any],
    ) -> Trajectory:
        _, qd, qdd = derivatives(t, q, window_s=self.smoothing_window_s)
        info = dict(info)
        info["phase"] = s
        info["gmr_std"] = np.sqrt(np.einsum("mii->mi", covariance))
        return Trajectory(t, q, qd, qdd, self.joint_names, info)

    @staticmethod
    def _v_max(constraint: Any) -> float:
        v_max = constraint.max_phase_speed()
        try:
            value = float(v_max)
        except (TypeError, ValueError):
            value = float("nan")
        if not np.isfinite(value) or value <= 0:
            raise ConfigError(
                f"gmm: constraint set {constraint.name!r} needs a positive max_phase_speed() [rad/s], got {v_max!r}"
            )
        return value

    def _limited_qp(
        self,
        scaling: float,
        duration: float,
        v_max: float,
        start: np.ndarray,
        goal: np.ndarray,
        start_velocity: np.ndarray,
        goal_velocity: np.ndarray,
    ) -> tuple[float, np.ndarray | None, np.ndarray, np.ndarray, np.ndarray]:
        """Closest trajectory to the (stretched) adapted mean under the phase-speed bound.

        The QP bounds the phase speed of finite differences; the smoothing differentiator
        overshoots them where the bound starts or stops acting (measured 5%), so the bound
        is tightened and the QP solved again until the smoothed velocities respect v_max.

        Returns the mean Mahalanobis deviation (inf if infeasible), the positions (m, n) or
        None, the time grid, the normalised time and the GMR covariance.
        """
        stretched = duration * scaling
        t, s = self._grid(stretched)
        reference, covariance = self._adapted_mean(
            s, stretched, start, goal, start_velocity, goal_velocity
        )
        m, n = reference.shape
        dt = float(t[1] - t[0])
        precision = np.linalg.inv(covariance)
        precision = 0.5 * (precision + np.transpose(precision, (0, 2, 1)))
        hessian = sparse.block_diag(list(precision), format="csc")
        ref = reference.reshape(-1)
        x = cp.Variable(m * n)
        v1 = self.phase_axis_
        rows = np.repeat(np.arange(m - 1), 2 * n)
        cols = np.concatenate(
            [
                np.concatenate([(i + 1) * n + np.arange(n), i * n + np.arange(n)])
                for i in range(m - 1)
            ]
        )
        vals = np.tile(np.concatenate([v1, -v1]), m - 1)
        speed = sparse.csr_matrix((vals, (rows, cols)), shape=(m - 1, m * n))
        bound = cp.Parameter(nonneg=True)
        constraints = [x[:n] == start, x[-n:] == goal, speed @ x <= bound, speed @ x >= -bound]
        constraints.append(x[n : 2 * n] - x[:n] == start_velocity * dt)
        constraints.append(x[-n:] - x[-2 * n : -n] == goal_velocity * dt)
        problem = cp.Problem(cp.Minimize(cp.quad_form(x - ref, cp.psd_wrap(hessian))), constraints)
        # cvxpy 1.9 passes a has_box argument that proxsuite 0.8 sparse QP rejects: dense backend.
        options = {"backend": "dense", "eps_abs": 1e-7} if self.qp_solver == "PROXQP" else {}
        limit = v_max * (1 - _QP_SPEED_MARGIN)
        for _ in range(_MAX_TIGHTENING):
            bound.value = limit * dt
            try:
                problem.solve(solver=self.qp_solver, **options)
            except cp.error.SolverError as error:
                raise SolverError(
                    f"gmm: {self.qp_solver} failed on the velocity-limit QP: {error}"
                ) from error
            if problem.status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE) or x.value is None:
                return float("inf"), None, t, s, covariance
            q = x.value.reshape(m, n)
            _, qd, _ = derivatives(t, q, window_s=self.smoothing_window_s)
            peak = float(np.max(np.abs(qd @ v1)))
            if peak <= v_max:
                break
            limit *= v_max / peak * (1 - _QP_SPEED_MARGIN)
        else:
            return float("inf"), None, t, s, covariance
        diff = q - reference
        distance = np.sqrt(np.maximum(np.einsum("mi,mij,mj->m", diff, precision, diff), 0.0))
        return float(np.mean(distance)), q, t, s, covariance

    def _reproduce_phase_velocity_limited(
        self,
        v_max: float,
        peak: float,
        duration: float,
        start: np.ndarray,
        goal: np.ndarray,
        start_velocity: np.ndarray,
        goal_velocity: np.ndarray,
        info: dict[str, Any],
    ) -> Trajectory:
        """Smallest grid stretch whose closest velocity-limited trajectory stays within max_deviation."""
        args = (duration, v_max, start, goal, start_velocity, goal_velocity)
        low, high = 1.0, peak / v_max * (1 + 4 * _QP_SPEED_MARGIN)
        if high > self.max_time_scaling:
            high = self.max_time_scaling
        best = self._limited_qp(high, *args)
        if best[1] is None or best[0] > self.max_deviation:
            raise InfeasibleError(
                f"gmm: phase_velocity_limit v_max = {v_max:.4g} rad/s cannot be met within "
                f"max_deviation = {self.max_deviation:g} std of the GMR mean even with the time grid "
                f"stretched {high:.3g}x (max_time_scaling = {self.max_time_scaling:g}); raise one of them"
            )
        best_scaling = high
        first = self._limited_qp(low, *args)
        if first[1] is not None and first[0] <= self.max_deviation:
            best, best_scaling = first, low
        else:
            for _ in range(_BISECTION_STEPS):
                middle = 0.5 * (low + high)
                result = self._limited_qp(middle, *args)
                if result[1] is not None and result[0] <= self.max_deviation:
                    best, best_scaling, high = result, middle, middle
                else:
                    low = middle
        deviation, q, t, s, covariance = best
        assert q is not None
        info = dict(info)
        info["time_scaling"] = float(best_scaling)
        info["mean_deviation"] = float(deviation)
        info["note"] = (
            f"phase_velocity_limit: QP closest to the GMR mean (covariance-weighted) with "
            f"|qd @ v1| <= {v_max:.4g} rad/s, time grid stretched {best_scaling:.4g}x "
            f"({duration:.4g} s -> {duration * best_scaling:.4g} s), mean deviation {deviation:.3g} std"
        )
        return self._trajectory(t, s, q, covariance, info)

    def controller(self, start: np.ndarray, goal: np.ndarray | None = None) -> psmkit.Controller:
        """A time-indexed tracking law ``(q, qd) -> qdd`` along the reproduction.

        The GMR has no phase: the callable keeps its own time, advanced by ``1 / rate_hz``
        per call, and returns ``qdd_ref + 100 (q_ref - q) + 20 (qd_ref - qd)`` at that time
        (the reference held at rest at its last pose after the end).
        """
        reference = self.reproduce(start, goal)
        state = {"index": 0}
        rest = np.zeros(self.n_joints)

        def control(q: np.ndarray, qd: np.ndarray) -> np.ndarray:
            i = state["index"]
            state["index"] += 1
            if i < len(reference.t):
                q_ref, qd_ref, qdd_ref = reference.q[i], reference.qd[i], reference.qdd[i]
            else:
                q_ref, qd_ref, qdd_ref = reference.q[-1], rest, rest
            return qdd_ref + 100.0 * (q_ref - np.asarray(q)) + 20.0 * (qd_ref - np.asarray(qd))

        return control

    # ----------------------------------------------------------------------------- I/O
    def to_data(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Arrays ``priors, means, covariances, durations, goals, phase_axis``; metadata with options."""
        gmr = self._require_fitted()
        arrays = {
            **_gmr_arrays(gmr),
            "durations": self.durations_,
            "goals": self.goals_,
            "phase_axis": self.phase_axis_,
        }
        meta = {
            "data_version": DATA_VERSION,
            "options": self.options,
            "joint_names": list(self.joint_names),
            "selection": {
                "n_components": self.selection_["n_components"],
                "bic": {str(k): v for k, v in self.selection_["bic"].items()},
                "converged": self.selection_["converged"],
            },
            "lower_bound": self.lower_bound_,
        }
        return {k: np.array(v, dtype=float) for k, v in arrays.items()}, meta

    @classmethod
    def from_data(cls, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> GMMModel:
        """Rebuild a fitted model from :meth:`to_data` output."""
        if meta.get("data_version") != DATA_VERSION:
            raise ModelFormatError(
                f"gmm: data version {meta.get('data_version')!r} is not supported (reads {DATA_VERSION})"
            )
        model = cls(**meta["options"])
        model.joint_names = tuple(meta["joint_names"])
        model.gmr = _gmr_from_arrays(arrays, "gmm")
        for key in ("durations", "goals", "phase_axis"):
            if key not in arrays:
                raise ModelFormatError(f"gmm: saved data lacks array {key!r}")
        model.durations_ = np.asarray(arrays["durations"], dtype=float)
        model.goals_ = np.asarray(arrays["goals"], dtype=float)
        model.phase_axis_ = np.asarray(arrays["phase_axis"], dtype=float)
        selection = meta.get("selection", {})
        model.selection_ = {
            "n_components": selection.get("n_components", model.gmr.n_components),
            "bic": {int(k): float(v) for k, v in selection.get("bic", {}).items()},
            "converged": selection.get("converged", True),
        }
        model.lower_bound_ = float(meta.get("lower_bound", float("nan")))
        return model


# -------------------------------------------------------------------------- evaluator


class GMMLikelihoodEvaluator(psmkit.Evaluator):
    """How far a demonstration lies from the GMR mean, in the GMM's own covariance.

    Scoring time-normalises the demonstration to ``s in [0, 1]`` (``n_samples_per_demo``
    evenly spaced samples of its smoothed positions). With ``metric="distance"``
    the curve is the Mahalanobis distance ``sqrt((q - mu(s))^T S(s)^-1 (q - mu(s)))``
    and a joint's breakdown is ``|q_j - mu_j(s)| / sqrt(S_jj(s))``; with ``"nll"`` they
    are ``-log p(q | s)`` under the conditional mixture and its one-joint marginal.
    Penalty and breakdown are means over ``s``.

    Parameters
    ----------
    metric : {"distance", "nll"}
    n_components, max_components, reg_covar, max_iter, n_init, random_state, n_samples_per_demo
        As for the ``gmm`` model. Ignored when :meth:`fit` is given a fitted ``gmm``
        model, whose mixture is then used.
    """

    name: ClassVar[str] = "gmm_likelihood"

    def __init__(
        self,
        metric: str = "distance",
        n_components: int | str = "bic",
        max_components: int = 8,
        reg_covar: float = 1e-6,
        max_iter: int = 500,
        n_init: int = 1,
        random_state: int = 0,
        n_samples_per_demo: int = 100,
    ) -> None:
        if metric not in METRICS:
            raise ConfigError(
                f"gmm_likelihood option metric must be one of {', '.join(METRICS)}, got {metric!r}"
            )
        _check_gmm_options(
            "gmm_likelihood",
            n_components,
            max_components,
            reg_covar,
            max_iter,
            n_init,
            random_state,
            n_samples_per_demo,
        )
        self.metric = metric
        self.n_components = n_components if n_components == "bic" else int(n_components)
        self.max_components = int(max_components)
        self.reg_covar = float(reg_covar)
        self.max_iter = int(max_iter)
        self.n_init = int(n_init)
        self.random_state = int(random_state)
        self.n_samples_per_demo = int(n_samples_per_demo)
        self.gmr: TimeGMR | None = None
        self.joint_names: tuple[str, ...] = ()
        self.source = ""

    @property
    def options(self) -> dict[str, Any]:
        """The constructor options, as in the config file."""
        return {
            "metric": self.metric,
            "n_components": self.n_components,
            "max_components": self.max_components,
            "reg_covar": self.reg_covar,
            "max_iter": self.max_iter,
            "n_init": self.n_init,
            "random_state": self.random_state,
            "n_samples_per_demo": self.n_samples_per_demo,
        }

    def fit(
        self, demos: Sequence[Demonstration], model: psmkit.TrajectoryModel | None = None
    ) -> GMMLikelihoodEvaluator:
        """Fit an own GMM on ``demos``, or take the mixture of a fitted ``gmm`` model."""
        self.joint_names = check_demonstration_set(demos)
        if (
            isinstance(model, GMMModel)
            and model.gmr is not None
            and model.joint_names == self.joint_names
        ):
            self.gmr = model.gmr
            self.source = "gmm model"
            return self
        options = {k: v for k, v in self.options.items() if k != "metric"}
        mixture, _ = fit_time_gmm(demos, **options)
        self.gmr = TimeGMR(mixture.weights_, mixture.means_, mixture.covariances_)
        self.source = "own fit"
        return self

    def score(self, demo: Demonstration) -> psmkit.Evaluation:
        """Score one demonstration (larger is worse); see the class docstring."""
        if self.gmr is None:
            raise ConfigError(
                "the gmm_likelihood evaluator is not fitted yet; call fit(demos) first"
            )
        if demo.joint_names != self.joint_names:
            raise ConfigError(
                f"gmm_likelihood: demonstration {demo.name!r} has joints {demo.joint_names}, "
                f"the evaluator was fitted on {self.joint_names}"
            )
        s, q = time_normalised_samples(demo, self.n_samples_per_demo)
        mean, covariance = self.gmr.condition(s)
        diff = q - mean
        std = np.sqrt(np.einsum("mii->mi", covariance))
        if self.metric == "distance":
            total = np.sqrt(
                np.maximum(np.einsum("mi,mij,mj->m", diff, np.linalg.inv(covariance), diff), 0.0)
            )
            per_joint = np.abs(diff) / std
        else:
            total = -self.gmr.log_density(s, q)
            per_joint = np.column_stack(
                [-self.gmr.log_density(s, q, joint=j) for j in range(q.shape[1])]
            )
        breakdown = {
            name: float(np.mean(per_joint[:, j])) for j, name in enumerate(self.joint_names)
        }
        time = demo.t[0] + s * demo.duration
        curves = {"total": psmkit.PenaltyCurve(phase=s, time=time, values=total)}
        for j, name in enumerate(self.joint_names):
            curves[name] = psmkit.PenaltyCurve(phase=s, time=time, values=per_joint[:, j])
        worst = int(np.argmax([breakdown[name] for name in self.joint_names]))
        parts = np.array_split(np.arange(len(s)), len(_PARTS))
        part = int(np.argmax([np.mean(per_joint[idx, worst]) for idx in parts]))
        offset = float(np.mean(diff[parts[part], worst]))
        sigmas = float(np.mean(np.abs(diff[parts[part], worst]) / std[parts[part], worst]))
        feedback = [
            f"{self.joint_names[worst]} deviates most, in the {_PARTS[part]} of the movement: "
            f"{abs(offset):.3g} rad {'above' if offset > 0 else 'below'} the demonstrated mean "
            f"({sigmas:.2g} standard deviations)"
        ]
        return psmkit.Evaluation(
            demo.name, demo.label, float(np.mean(total)), breakdown, curves, feedback
        )

    def to_data(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Arrays ``priors, means, covariances``; metadata with options and joint names."""
        if self.gmr is None:
            raise ConfigError("the gmm_likelihood evaluator is not fitted yet; nothing to save")
        meta = {
            "data_version": DATA_VERSION,
            "options": self.options,
            "joint_names": list(self.joint_names),
            "source": self.source,
        }
        return {k: np.array(v, dtype=float) for k, v in _gmr_arrays(self.gmr).items()}, meta

    @classmethod
    def from_data(
        cls,
        arrays: dict[str, np.ndarray],
        meta: dict[str, Any],
        model: psmkit.TrajectoryModel | None = None,
    ) -> GMMLikelihoodEvaluator:
        """Rebuild a fitted evaluator (``model`` is not needed: the mixture is stored)."""
        if meta.get("data_version") != DATA_VERSION:
            raise ModelFormatError(
                f"gmm_likelihood: data version {meta.get('data_version')!r} is not supported (reads {DATA_VERSION})"
            )
        evaluator = cls(**meta["options"])
        evaluator.gmr = _gmr_from_arrays(arrays, "gmm_likelihood")
        evaluator.joint_names = tuple(meta["joint_names"])
        evaluator.source = str(meta.get("source", ""))
        return evaluator


def register(registry: psmkit.Registry) -> None:
    """Register the gmm model and the gmm_likelihood evaluator."""
    registry.add_model(GMMModel)
    registry.add_evaluator(GMMLikelihoodEvaluator)
