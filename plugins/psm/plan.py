"""The optimal PSM of one context (start, goal, constraint sets), evaluated at any phase."""

from __future__ import annotations

import bisect
from typing import Any

import numpy as np

from psmkit_plugins.psm.space import PSMSpace

__all__ = ["PSMPlan"]


class PSMPlan:
    """The optimal PSM for one context, evaluated at any phase.

    Attributes
    ----------
    p : (P,) parameters. x_start, x_goal : phase range. knots : (S + 1,) u at the cut points.
    coefficients : (n - 1, S, order) lateral polynomial coefficients.
    """

    def __init__(self, space: PSMSpace, p: np.ndarray, info: dict[str, Any]) -> None:
        context = space.context
        assert context is not None
        self.space = space
        self.p = p
        self.info = info
        self.x_start = context.x_start
        self.x_goal = context.x_goal
        self.energy_start = context.energy_start
        self.cut_points = space.cut_points
        self.widths = np.diff(self.cut_points)
        self.knots = p[: space.n_timing]
        self.coefficients = p[space.n_timing :].reshape(space.n_lateral, space.n_segments, space.order)
        self._cuts = list(self.cut_points[1:-1])
        segment_integrals = 0.5 * self.widths * (self.knots[:-1] + self.knots[1:])
        self._U_cut = np.concatenate([[0.0], np.cumsum(segment_integrals)])
        self._U_start = self._integral(self.x_start)
        self.V = space.transform.V

    def _segment(self, x: float) -> tuple[int, float]:
        j = bisect.bisect_right(self._cuts, x)
        return j, (x - self.cut_points[j]) / self.widths[j]

    def _integral(self, x: float) -> float:
        j, tau = self._segment(x)
        u0, u1 = self.knots[j], self.knots[j + 1]
        return float(self._U_cut[j] + self.widths[j] * (u0 * tau + 0.5 * (u1 - u0) * tau * tau))

    def effort(self, x: float) -> float:
        """Planned phase acceleration u(x) [rad/s^2]."""
        j, tau = self._segment(x)
        return float((1 - tau) * self.knots[j] + tau * self.knots[j + 1])

    def energy(self, x: float) -> float:
        """Planned ``xdot^2`` at phase x [rad^2/s^2]."""
        return self.energy_start + 2.0 * (self._integral(x) - self._U_start)

    def lateral(self, x: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Lateral positions, directions and curvatures at x, each shape (n - 1,)."""
        j, tau = self._segment(x)
        coeffs = self.coefficients[:, j, :]
        order = coeffs.shape[1]
        powers = tau ** np.arange(order)
        d = np.arange(order)
        value = coeffs @ powers
        slope = coeffs[:, 1:] @ (d[1:] * powers[:-1]) / self.widths[j]
        bend = coeffs[:, 2:] @ (d[2:] * (d[2:] - 1) * powers[:-2]) / self.widths[j] ** 2 if order > 2 else np.zeros(len(value))
        return value, slope, bend

    def reference(self, x: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Planned position, velocity and acceleration in phase coordinates at phase x, each (n,)."""
        energy = max(self.energy(x), 0.0)
        speed = np.sqrt(energy)
        u = self.effort(x)
        value, slope, bend = self.lateral(x)
        position = np.concatenate([[x], value])
        velocity = np.concatenate([[speed], slope * speed])
        acceleration = np.concatenate([[u], bend * energy + slope * u])
        return position, velocity, acceleration

    def path(self, x: np.ndarray) -> np.ndarray:
        """Joint positions along the planned path at phases x, shape (len(x), n)."""
        phase = np.array([np.concatenate([[xi], self.lateral(float(xi))[0]]) for xi in x])
        return self.space.transform.from_phase(phase)

    def joint_path(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Joint positions and their first and second phase derivatives at phases x.

        Returns ``q``, ``dq/dx`` and ``d2q/dx2``, each shape (len(x), n); along the
        plan ``qd = dq/dx xdot`` and ``qdd = d2q/dx2 xdot^2 + dq/dx u``.
        """
        x = np.atleast_1d(np.asarray(x, dtype=float))
        n = self.V.shape[0]
        phase, slope, bend = np.zeros((x.size, n)), np.zeros((x.size, n)), np.zeros((x.size, n))
        phase[:, 0], slope[:, 0] = x, 1.0
        for k, xi in enumerate(x):
            phase[k, 1:], slope[k, 1:], bend[k, 1:] = self.lateral(float(xi))
        return phase @ self.V.T, slope @ self.V.T, bend @ self.V.T

    def peak_acceleration(self, points: int = 4000) -> float:
        """Largest joint acceleration ``|qdd_j|`` [rad/s^2] along the plan,
        ``qdd = d2q/dx2 xdot^2 + dq/dx u``, on ``points`` phases from start to goal."""
        x = np.linspace(self.x_start, self.x_goal, points)
        _, dq, d2q = self.joint_path(x)
        energy = np.maximum([self.energy(float(v)) for v in x], 0.0)
        effort = np.array([self.effort(float(v)) for v in x])
        return float(np.abs(d2q * energy[:, None] + dq * effort[:, None]).max())

    def timing(self, points: int = 2000) -> tuple[np.ndarray, np.ndarray]:
        """Planned time as a function of phase: ``(x, t)``, each shape (points,).

        ``t = integral dx / xdot`` with ``2 dx / (sqrt(E_k) + sqrt(E_{k+1}))``,
        exact for piecewise-linear E and finite at rest.
        """
        x = np.linspace(self.x_start, self.x_goal, points)
        speed = np.sqrt(np.maximum([self.energy(float(xi)) for xi in x], 0.0))
        steps = 2.0 * np.diff(x) / np.maximum(speed[:-1] + speed[1:], 1e-12)
        return x, np.concatenate([[0.0], np.cumsum(steps)])

    @property
    def duration(self) -> float:
        """Planned duration [s] from start to goal phase."""
        return float(self.timing()[1][-1])

    @property
    def goal_pose(self) -> np.ndarray:
        """The planned pose at the goal phase, shape (n,)."""
        return self.path(np.array([self.x_goal]))[0]

