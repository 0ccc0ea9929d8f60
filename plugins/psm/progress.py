"""The training demonstrations' mean progress in normalised time: the PSM's timing targets.

Real repetitions differ in where along the phase they start and end (rest,
hesitation, a slightly different range). Averaging ``xdot^2(x)`` and ``u(x)``
at equal *phase* then mixes demonstrations that are moving with ones that have
not started yet or have already stopped, and the mean timing target sags
towards rest at both ends: a plan that follows it crawls in and out, and lasts
1.1-1.5x as long as the recording it reproduces. Averaging at equal fractions
of each demonstration's *duration*, as a time-normalised mean of the
trajectories does, keeps every demonstration's own acceleration and braking.

Notation: demonstration d lasts T_d [s]; its phase ``x_d(t)`` is the running
maximum of ``q_smooth @ v_1`` (the phase cannot go back), from ``x_d(0)`` to
``x_d(T_d)``, range ``R_d``; ``tau = t / T_d`` in [0, 1].
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from psmkit.demonstration import Demonstration
from psmkit.errors import TooFewSamplesError

if TYPE_CHECKING:
    from psmkit_plugins.psm.space import PSMSpace

__all__ = ["MeanProgress", "mean_progress", "PROGRESS_GRID"]

#: Samples of the normalised-time grid of :func:`mean_progress`.
PROGRESS_GRID = 200


@dataclass(frozen=True)
class MeanProgress:
    """The demonstrations' mean progress along the phase, in normalised time.

    Attributes
    ----------
    tau : array, shape (G,)
        Normalised time, 0 to 1.
    sigma : array, shape (G,)
        Mean fraction of its own phase range a demonstration has covered at ``tau``.
    rate, accel : array, shape (G,)
        Mean first and second tau-derivatives of each demonstration's sigma.
    duration : float
        Mean duration [s].
    """

    tau: np.ndarray
    sigma: np.ndarray
    rate: np.ndarray
    accel: np.ndarray
    duration: float

    def timing_tables(self, grid: np.ndarray, low: float, high: float) -> tuple[np.ndarray, np.ndarray]:
        """``xdot^2`` [rad^2/s^2] and ``u`` [rad/s^2] at the phases ``grid`` (shape (G',) each) for
        this progress laid over the phase range [low, high] in the mean duration T.

        ``x = low + R sigma``, ``xdot = R rate / T``, ``u = R accel / T^2`` with
        ``R = high - low`` (so ``d(xdot^2)/dx = 2 u`` holds up to the averaging);
        held at their end values outside [low, high].
        """
        extent, duration = high - low, self.duration
        # strictly increasing (a rest plateau of sigma would make x repeat); the ramp is far below
        # any phase resolution
        x = low + extent * (np.maximum.accumulate(self.sigma) + 1e-9 * self.tau)
        energy = (extent * np.maximum(self.rate, 0.0) / duration) ** 2
        effort = extent * self.accel / duration**2
        return np.interp(grid, x, energy), np.interp(grid, x, effort)


def mean_progress(space: PSMSpace, demos: Sequence[Demonstration]) -> MeanProgress:
    """:class:`MeanProgress` of ``demos``, each over its whole recording (first to last sample, the
    range a reproduction from its first to its last pose spans).

    ``sigma_d(tau) = (x_d(tau T_d) - x_d(0)) / R_d``; its derivatives come from d's expert curves
    (the same smoothing in the phase as every expert characteristic, so a start at rest keeps its
    acceleration): ``sigma_d' = T_d sqrt(E_d(x_d)) / R_d``, ``sigma_d'' = T_d^2 u_d(x_d) / R_d``.
    Each is averaged over the demonstrations at equal tau; for one demonstration the tables are
    its own curves.

    Raises
    ------
    TooFewSamplesError
        A demonstration that does not advance along the phase.
    """
    tau = np.linspace(0.0, 1.0, PROGRESS_GRID)
    sigma, rate, accel = [], [], []
    for demo in demos:
        x = np.maximum.accumulate(space.transform.phase(demo.q_smooth))
        extent, duration = float(x[-1] - x[0]), float(demo.t[-1] - demo.t[0])
        if not extent > 0:
            raise TooFewSamplesError(f"demonstration {demo.name!r} does not advance along the phase")
        phase = np.interp(tau, (demo.t - demo.t[0]) / duration, x)
        curves = space.curves(demo)
        # the curves cover the demonstration without its rest at the ends: hold their end values there
        inside = np.clip(phase, *curves.x_range)
        sigma.append((phase - x[0]) / extent)
        rate.append(duration * np.sqrt(np.maximum(curves("kinetic_energy", None, inside), 0.0)) / extent)
        accel.append(duration**2 * curves("effort", None, inside) / extent)
    return MeanProgress(
        tau, np.mean(sigma, axis=0), np.mean(rate, axis=0), np.mean(accel, axis=0),
        float(np.mean([d.t[-1] - d.t[0] for d in demos])),
    )
