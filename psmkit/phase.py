"""The phase transform: principal axes, the phase variable and cut points.

Notation
--------
V : (n, n) orthonormal eigenvector matrix of the demonstrations' positions,
    columns ordered by variance; ``q' = q @ V`` (i.e. ``V^T q`` per sample).
x : the phase, ``q'_1``, which must increase along the movement.
c : cut points, shape (s,), spanning the phase range of all demonstrations.

Real data violate ``xdot > 0`` at rest and through noise. :meth:`PhaseTransform.profile`
trims rest at the ends and replaces the phase by its monotone (isotonic,
least-squares) fit, so noise, a hesitation or a slightly different plane never
refuse a repetition. What is refused, with
:class:`~psmkit.errors.PhaseMonotonicityError` naming the demonstration and the
number, is a different movement: one whose displacement does not run along the
main axis (:meth:`PhaseTransform.alignment` below ``min_alignment``: another
exercise, or the movement reversed) or that falls back by a large part of its
range (:meth:`PhaseTransform.reversal` above ``max_reversal``: a raise and its
lowering, two repetitions). How many samples go backwards is reported
(``backward_fraction``), not judged: real correct repetitions reach 10 % and more
through noise alone.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from psmkit.demonstration import Demonstration, check_demonstration_set
from psmkit.errors import ConfigError, PhaseMonotonicityError, TooFewSamplesError

__all__ = ["PhaseTransform", "PhaseProfile", "principal_axes", "monotone_fit", "reversal_of"]

#: Default largest fall of the phase below its running maximum, as a fraction of the range.
DEFAULT_MAX_REVERSAL = 0.25
#: Default smallest cosine between a demonstration's displacement and the main axis.
DEFAULT_MIN_ALIGNMENT = 0.5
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
    # The n x n scatter matrix's eigenvectors: memory and time linear in the samples.
    scatter = centred.T @ centred
    _, _, vt = np.linalg.svd(scatter)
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
    reversal : float
        Largest fall of the raw phase below its running maximum, a fraction of its range.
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
    reversal: float = 0.0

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
    max_reversal : float
        Largest fall of the phase below its running maximum, as a fraction of the
        demonstration's phase range, before a demonstration is refused.
    rest_fraction : float
        Phase speed under this fraction of the peak counts as rest at the ends.
    min_alignment : float
        Smallest cosine between a demonstration's displacement (last minus first
        kept pose) and the main axis ``V[:, 0]`` before it is refused.
    """

    V: np.ndarray
    cut_points: np.ndarray
    max_reversal: float = DEFAULT_MAX_REVERSAL
    rest_fraction: float = DEFAULT_REST_FRACTION
    min_alignment: float = DEFAULT_MIN_ALIGNMENT

    @classmethod
    def fit(
        cls,
        demos: Sequence[Demonstration],
        n_cut_points: int = 6,
        max_reversal: float = DEFAULT_MAX_REVERSAL,
        rest_fraction: float = DEFAULT_REST_FRACTION,
        min_alignment: float = DEFAULT_MIN_ALIGNMENT,
    ) -> PhaseTransform:
        """Fit ``V`` and cut points spanning the phase range of all ``demos``.

        Raises
        ------
        PhaseMonotonicityError
            If a demonstration is not the same movement as the others (see the
            module docstring): misaligned, reversed, or falling back by more than
            ``max_reversal`` of its range.
        """
        if n_cut_points < 2:
            raise ConfigError(f"n_cut_points must be at least 2 (one segment), got {n_cut_points}")
        if not 0 < max_reversal <= 1:
            raise ConfigError(f"max_reversal is a fraction of the phase range in (0, 1], got {max_reversal}")
        if not -1 <= min_alignment < 1:
            raise ConfigError(f"min_alignment is a cosine in [-1, 1), got {min_alignment}")
        axes = principal_axes(demos)
        provisional = cls(axes, np.array([0.0, 1.0]), max_reversal, rest_fraction, min_alignment)
        profiles = [provisional.profile(d) for d in demos]
        low = min(p.x[0] for p in profiles)
        high = max(p.x[-1] for p in profiles)
        return cls(axes, np.linspace(low, high, n_cut_points), max_reversal, rest_fraction, min_alignment)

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

    def reversal(self, demo: Demonstration) -> float:
        """Largest fall of the phase below its running maximum, a fraction of its range (0: monotone)."""
        start, stop = self._active_range(demo)
        return reversal_of(self.phase(demo.q_smooth[start:stop]))

    def alignment(self, demo: Demonstration) -> float:
        """Cosine between the displacement (last minus first kept pose) and the main axis ``V[:, 0]``.

        1: the demonstration moves along the main axis; near 0: along another
        direction (another exercise); negative: against it (reversed).
        """
        start, stop = self._active_range(demo)
        displacement = demo.q_smooth[stop - 1] - demo.q_smooth[start]
        norm = float(np.linalg.norm(displacement))
        return float(displacement @ self.V[:, 0] / norm) if norm > 0 else 0.0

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
            Refuse a demonstration that is not the same movement (training): see
            the module docstring. With False every demonstration that advances at
            all is profiled (grading an erroneous execution).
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
        reversal = reversal_of(q_phase[:, 0])
        if strict:
            alignment = self.alignment(demo)
            if alignment < self.min_alignment:
                angle = float(np.degrees(np.arccos(np.clip(alignment, -1.0, 1.0))))
                what = (
                    "it runs against the training demonstrations' main axis (reversed?)"
                    if alignment <= -self.min_alignment else "is it the same exercise as the others?"
                )
                raise PhaseMonotonicityError(
                    f"demonstration {demo.name!r}: its displacement makes {angle:.0f} deg with the main "
                    f"axis of the training demonstrations (cosine {alignment:.2f}, allowed down to "
                    f"{self.min_alignment:.2f}); {what}"
                )
            if reversal > self.max_reversal:
                raise PhaseMonotonicityError(
                    f"demonstration {demo.name!r}: the phase falls back by {reversal:.0%} of its range after "
                    f"rising (allowed: {self.max_reversal:.0%}); crop it to one repetition of the movement, "
                    "or raise max_reversal"
                )
        # The least-squares monotone fit: noise and hesitations neither refuse nor bias the phase.
        x = monotone_fit(q_phase[:, 0])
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
            reversal=reversal,
        )

    def to_data(self) -> dict[str, np.ndarray]:
        """Arrays for saving."""
        return {
            "V": self.V,
            "cut_points": self.cut_points,
            "thresholds": np.array([self.max_reversal, self.rest_fraction, self.min_alignment]),
        }

    @classmethod
    def from_data(cls, arrays: dict[str, np.ndarray]) -> PhaseTransform:
        """Inverse of :meth:`to_data` (a 0.1 model's two thresholds get the default reversal and alignment)."""
        thresholds = np.asarray(arrays["thresholds"], dtype=float)
        if thresholds.size == 2:
            return cls(arrays["V"], arrays["cut_points"], rest_fraction=float(thresholds[1]))
        return cls(arrays["V"], arrays["cut_points"], float(thresholds[0]), float(thresholds[1]), float(thresholds[2]))


def reversal_of(x: np.ndarray) -> float:
    """Largest fall of ``x`` below its running maximum over the range of ``x``."""
    span = float(np.max(x) - np.min(x))
    return float(np.max(np.maximum.accumulate(x) - x) / span) if span > 0 else 0.0


def monotone_fit(x: np.ndarray) -> np.ndarray:
    """The non-decreasing sequence closest to ``x`` in least squares (isotonic regression)."""
    if np.all(np.diff(x) >= 0):
        return x
    from scipy.optimize import isotonic_regression

    # scipy's pool-adjacent-violators: the same fit as scikit-learn's IsotonicRegression
    # (equal to the last bit on recordings) at about 1/70 of its per-call cost
    return isotonic_regression(np.asarray(x, dtype=float)).x
