"""A demonstration's characteristics as smooth functions of its phase (the expert side).

Smoothing splines of the lateral coordinates ``q'_i(x)`` and of ``xdot^2(x)``,
differentiated in x, so that no characteristic divides by a phase speed near rest.
"""

from __future__ import annotations

import functools

import numpy as np
from scipy.interpolate import BSpline, make_smoothing_spline

from psmkit.errors import ConfigError, TooFewSamplesError
from psmkit.phase import PhaseProfile

__all__ = ["CHARACTERISTICS", "ExpertCurves", "EXPERT_BANDWIDTH", "EXPERT_GRID"]

#: Built-in characteristics and whether each is per lateral dimension.
CHARACTERISTICS = {
    "effort": False,
    "kinetic_energy": False,
    "position": True,
    "direction": True,
    "curvature": True,
}


#: Samples of the uniform phase grid an expert curve is fitted on.
EXPERT_GRID = 200
#: Equivalent-kernel bandwidth of the expert smoothing splines, as a fraction of the
#: demonstration's own phase range (penalty ``lam = (G - 1) b^4 R^3`` on G grid points over range R).
EXPERT_BANDWIDTH = 1.0 / 15.0


class ExpertCurves:
    """A demonstration's characteristics as smooth functions of its phase.

    Smoothing splines of ``q'_i(x)`` and ``xdot^2(x)`` on a uniform phase grid,
    differentiated in x: no division by a near-zero phase speed at rest.
    Outside its own phase range the demonstration rests at its end points.

    The penalty follows from a bandwidth of ``bandwidth`` (default
    :data:`EXPERT_BANDWIDTH`) times the phase range, so the curves scale with the phase (choosing it by GCV, scipy's
    default, searched the penalty on a linear scale: on the synthetic set with
    3 mrad sensor noise it left the curvature mostly noise, 3-10x its own RMS
    off the noise-free curve, and effort 45-75 % off, and a 10x smaller phase
    range flattened the curves instead; with the bandwidth: 17-35 % and 4-5 %).
    """

    def __init__(self, profile: PhaseProfile, bandwidth: float = EXPERT_BANDWIDTH) -> None:
        x, keep = np.unique(profile.x, return_index=True)
        if x.size < 6:
            raise TooFewSamplesError(
                f"demonstration {profile.name!r}: only {x.size} distinct phase values; "
                "it barely moves along the phase"
            )
        self.x_range = (float(x[0]), float(x[-1]))
        grid = np.linspace(x[0], x[-1], EXPERT_GRID)
        lateral = profile.q_phase[keep, 1:]
        energy = profile.xdot[keep] ** 2
        columns = [np.interp(grid, x, lateral[:, i]) for i in range(lateral.shape[1])]
        columns.append(np.interp(grid, x, energy))
        # penalty (G - 1) bw^4 R^3 over the range R is (G - 1) bw^4 over the unit interval
        spline = _smoothing_spline(x[0], x[-1] - x[0], np.column_stack(columns), (EXPERT_GRID - 1) * bandwidth**4)
        self._lateral = [_Column(spline, i) for i in range(lateral.shape[1])]
        self._energy = _Column(spline, lateral.shape[1])
        self._held = lateral[[0, -1]]
        self._breakpoints: np.ndarray | None = None

    @property
    def breakpoints(self) -> np.ndarray:
        """Where a characteristic may be non-smooth: the splines' knots (the grid, the ends of the
        own range included: there the curves come to rest) and where the ``xdot^2`` spline changes
        sign (the kinetic energy and the speed are clipped at 0 there)."""
        if self._breakpoints is None:
            knots = np.unique(self._energy.spline.t)
            energy = self._energy(knots)
            change = np.flatnonzero(energy[:-1] * energy[1:] < 0)
            roots = [np.zeros(0)]
            if change.size:
                # one cubic between consecutive knots: through 4 of its values, then its roots there
                a, width = knots[change], np.diff(knots)[change]
                tau = np.linspace(0.0, 1.0, 4)
                values = self._energy((a[:, None] + width[:, None] * tau).ravel()).reshape(change.size, 4)
                coefficients = np.linalg.solve(np.vander(tau, 4), values.T).T
                for start, span, c in zip(a, width, coefficients):
                    r = np.roots(c)
                    r = r[np.abs(r.imag) < 1e-12].real
                    roots.append(start + span * r[(r > 0) & (r < 1)])
            self._breakpoints = np.union1d(knots, np.concatenate(roots))
        return self._breakpoints

    def __call__(self, characteristic: str, dim: int | None, x: np.ndarray) -> np.ndarray:
        """Values at phases x (shape (m,)); rest outside the own range."""
        x = np.asarray(x, dtype=float)
        low, high = self.x_range
        inside = (x >= low) & (x <= high)
        xc = np.clip(x, low, high)
        if characteristic == "kinetic_energy":
            return np.where(inside, np.maximum(self._energy(xc), 0.0), 0.0)
        if characteristic == "effort":
            return np.where(inside, 0.5 * self._energy(xc, nu=1), 0.0)
        if dim is None:
            raise ConfigError(f"characteristic {characteristic!r} needs a lateral dimension")
        spline = self._lateral[dim]
        if characteristic == "position":
            return np.where(x < low, self._held[0, dim], np.where(x > high, self._held[1, dim], spline(xc)))
        order = {"direction": 1, "curvature": 2}.get(characteristic)
        if order is None:
            raise ConfigError(f"unknown characteristic {characteristic!r}; known: {sorted(CHARACTERISTICS)}")
        return np.where(inside, spline(xc, nu=order), 0.0)


@functools.lru_cache(maxsize=8)
def _unit_smoother(points: int, penalty: float) -> tuple[np.ndarray, np.ndarray, int]:
    """Knots, the linear map from samples to coefficients, and the degree of the penalised
    smoothing spline on ``points`` evenly spaced samples of [0, 1] with this penalty."""
    unit = make_smoothing_spline(np.linspace(0.0, 1.0, points), np.eye(points), lam=penalty, axis=0)
    return unit.t, unit.c, unit.k


def _smoothing_spline(start: float, width: float, samples: np.ndarray, penalty: float) -> BSpline:
    """``make_smoothing_spline`` of samples (shape (points, m)) on an even grid of [start, start + width].

    The smoother is linear in the samples and, with the penalty scaled by ``width^3``, the same
    for every width once the grid is mapped to [0, 1]: it is built once and applied as a matrix.
    """
    knots, operator, degree = _unit_smoother(samples.shape[0], float(penalty))
    return BSpline(start + width * knots, operator @ samples, degree)


class _Column:
    """One column of a vector-valued spline, as a scalar spline on the same knots.

    Evaluating the vector-valued spline and keeping one column evaluated all n
    columns per call (at n = 30, 2.4 of the 4 s spent computing expert values).
    """

    def __init__(self, spline: BSpline, column: int) -> None:
        self.spline = BSpline.construct_fast(spline.t, np.ascontiguousarray(spline.c[:, column]), spline.k)
        self.column = column

    def __call__(self, x: np.ndarray, nu: int = 0) -> np.ndarray:
        return self.spline(x, nu=nu)
