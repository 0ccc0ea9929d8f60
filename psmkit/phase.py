"""The phase transform: principal axes, the phase variable and cut points.

Notation
--------
V : (n, n) orthonormal eigenvector matrix of the demonstrations' positions,
    columns ordered by variance; ``q' = q @ V`` (i.e. ``V^T q`` per sample).
x : the phase, ``q'_1``, which must increase along the movement.
c : cut points, shape (s,), spanning the phase range of all demonstrations.

Real data violate ``xdot > 0`` at rest and through noise. :meth:`PhaseTransform.profile`
measures the violation per demonstration, repairs small ones (rest trimmed at
the ends, a monotone envelope inside) and refuses large ones with
:class:`~psmkit.errors.PhaseMonotonicityError`, naming the demonstration and
the fraction of samples that go backwards.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from psmkit.demonstration import Demonstration, check_demonstration_set
from psmkit.errors import ConfigError, PhaseMonotonicityError, TooFewSamplesError

__all__ = ["PhaseTransform", "PhaseProfile", "principal_axes"]

#: Default largest fraction of samples allowed to go backwards in phase.
DEFAULT_MAX_BACKWARD_FRACTION = 0.1
#: Phase speed below this fraction of its peak counts as rest at the ends.
DEFAULT_REST_FRACTION = 0.02
#: Fewest samples a profile may keep after trimming rest.
MIN_PROFILE_SAMPLES = 8


def principal_axes(demos: Sequence[Demonstration]) -> np.ndarray:
    """Principal axes of the demonstrations' smoothed positions, shape (n, n).

    Columns are ordered by decreasing variance; the first is signed so the phase
    ``q @ V[:, 0]`` increases from start to end on average, the others so their
    largest-magnitude entry is positive.
    """
    check_demonstration_set(demos)
    stacked = np.vstack([d.q_smooth for d in demos])
    centred = stacked - stacked.mean(axis=0)
    _, _, vt = np.linalg.svd(centred, full_matrices=True)
    axes = vt.T.copy()
    progress = np.mean([d.q_smooth[-1] - d.q_smooth[0] for d in demos], axis=0)
    if float(progress @ axes[:, 0]) < 0:
        axes[:, 0] *= -1
    for j in range(1, axes.shape[1]):
        if axes[np.argmax(np.abs(axes[:, j])), j] < 0:
            axes[:, j] *= -1
    return axes


@dataclass(frozen=True)
class PhaseProfile:
    """One demonstration seen in phase coordinates, after repair.

    Attributes
    ----------
    start, stop : int
        Sample range kept (``demo.t[start:stop]``), rest trimmed at the ends.
    t : (m,) time [s]; x : (m,) monotone non-decreasing phase; xdot : (m,) phase speed [rad/s];
    q_phase : (m, n) positions in phase coordinates; qd_phase : (m, n) their velocities.
    backward_fraction : float
        Fraction of the kept samples on which the raw phase went backwards.
    """

    name: str
    start: int
    stop: int
    t: np.ndarray
    x: np.ndarray
    xdot: np.ndarray
    q_phase: np.ndarray
    qd_phase: np.ndarray
    backward_fraction: float

    @property
    def x_range(self) -> tuple[float, float]:
        """(first, last) phase."""
        return float(self.x[0]), float(self.x[-1])


@dataclass(frozen=True)
class PhaseTransform:
    """Eigenvector coordinates and cut points of a set of demonstrations.

    Parameters
    ----------
    V : array, shape (n, n)
        Orthonormal, columns by variance (see :func:`principal_axes`).
    cut_points : array, shape (s,)
        Increasing phases; ``s - 1`` segments.
    max_backward_fraction : float
        Largest fraction of samples allowed to go backwards before a
        demonstration is refused.
    rest_fraction : float
        Phase speed under this fraction of the peak counts as rest at the ends.
    """

    V: np.ndarray
    cut_points: np.ndarray
    max_backward_fraction: float = DEFAULT_MAX_BACKWARD_FRACTION
    rest_fraction: float = DEFAULT_REST_FRACTION

    @classmethod
    def fit(
        cls,
        demos: Sequence[Demonstration],
        n_cut_points: int = 6,
        max_backward_fraction: float = DEFAULT_MAX_BACKWARD_FRACTION,
        rest_fraction: float = DEFAULT_REST_FRACTION,
    ) -> PhaseTransform:
        """Fit ``V`` and cut points spanning the phase range of all ``demos``.

        Raises
        ------
        PhaseMonotonicityError
            If a demonstration goes backwards in phase on more than
            ``max_backward_fraction`` of its samples.
        """
        if n_cut_points < 2:
            raise ConfigError(f"n_cut_points must be at least 2 (one segment), got {n_cut_points}")
        if not 0 <= max_backward_fraction < 1:
            raise ConfigError(f"max_backward_fraction must lie in [0, 1), got {max_backward_fraction}")
        axes = principal_axes(demos)
        provisional = cls(axes, np.array([0.0, 1.0]), max_backward_fraction, rest_fraction)
        profiles = [provisional.profile(d) for d in demos]
        low = min(p.x[0] for p in profiles)
        high = max(p.x[-1] for p in profiles)
        return cls(axes, np.linspace(low, high, n_cut_points), max_backward_fraction, rest_fraction)

    @property
    def n_joints(self) -> int:
        """n."""
        return int(self.V.shape[0])

    @property
    def n_segments(self) -> int:
        """S = s - 1."""
        return int(len(self.cut_points) - 1)

    def to_phase(self, q: np.ndarray) -> np.ndarray:
        """Joint positions (or velocities), shape (..., n), to phase coordinates ``q @ V``."""
        return np.asarray(q) @ self.V

    def from_phase(self, q_phase: np.ndarray) -> np.ndarray:
        """Phase coordinates, shape (..., n), back to joint space ``q' @ V^T``."""
        return np.asarray(q_phase) @ self.V.T

    def phase(self, q: np.ndarray) -> np.ndarray:
        """The phase ``x`` of joint positions, shape (...,)."""
        return np.asarray(q) @ self.V[:, 0]

    def backward_fraction(self, demo: Demonstration) -> float:
        """Fraction of samples (rest at the ends trimmed) on which the phase goes backwards."""
        start, stop = self._active_range(demo)
        xdot = demo.qd[start:stop] @ self.V[:, 0]
        return float(np.mean(xdot < 0))

    def _active_range(self, demo: Demonstration) -> tuple[int, int]:
        xdot = demo.qd @ self.V[:, 0]
        peak = float(np.max(xdot))
        if peak <= 0:
            raise PhaseMonotonicityError(
                f"demonstration {demo.name!r}: the phase never increases (peak phase speed "
                f"{peak:.3g} rad/s); it moves against the training demonstrations' direction"
            )
        moving = np.flatnonzero(xdot > self.rest_fraction * peak)
        return int(moving[0]), int(moving[-1]) + 1

    def profile(self, demo: Demonstration, strict: bool = True) -> PhaseProfile:
        """The demonstration in phase coordinates, rest trimmed and small reversals repaired.

        Parameters
        ----------
        strict : bool
            Refuse a demonstration whose phase goes backwards on more than
            ``max_backward_fraction`` of the samples (training). With False the
            envelope is used whatever the fraction (grading an erroneous execution).
        """
        start, stop = self._active_range(demo)
        if stop - start < MIN_PROFILE_SAMPLES:
            raise TooFewSamplesError(
                f"demonstration {demo.name!r}: only {stop - start} samples move in phase; "
                f"at least {MIN_PROFILE_SAMPLES} are needed"
            )
        q_phase = self.to_phase(demo.q_smooth[start:stop])
        qd_phase = self.to_phase(demo.qd[start:stop])
        xdot = qd_phase[:, 0]
        fraction = float(np.mean(xdot < 0))
        if strict and fraction > self.max_backward_fraction:
            raise PhaseMonotonicityError(
                f"demonstration {demo.name!r}: the phase goes backwards on {fraction:.1%} of its "
                f"samples (allowed: {self.max_backward_fraction:.1%}); check that it is the same "
                "movement as the others, crop it to one repetition, or raise max_backward_fraction"
            )
        x = np.maximum.accumulate(q_phase[:, 0])
        q_phase = q_phase.copy()
        q_phase[:, 0] = x
        return PhaseProfile(
            name=demo.name,
            start=start,
            stop=stop,
            t=demo.t[start:stop],
            x=x,
            xdot=np.maximum(xdot, 0.0),
            q_phase=q_phase,
            qd_phase=qd_phase,
            backward_fraction=fraction,
        )

    def to_data(self) -> dict[str, np.ndarray]:
        """Arrays for saving."""
        return {
            "V": self.V,
            "cut_points": self.cut_points,
            "thresholds": np.array([self.max_backward_fraction, self.rest_fraction]),
        }

    @classmethod
    def from_data(cls, arrays: dict[str, np.ndarray]) -> PhaseTransform:
        """Inverse of :meth:`to_data`."""
        thresholds = arrays["thresholds"]
        return cls(arrays["V"], arrays["cut_points"], float(thresholds[0]), float(thresholds[1]))
