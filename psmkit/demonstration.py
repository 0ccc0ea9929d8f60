"""Demonstrations and reproduced trajectories: the data model.

Notation
--------
T : number of samples
n : number of joints
t : time stamps [s], shape (T,)
q : joint positions [rad], shape (T, n)
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Any

import numpy as np

from psmkit.errors import (
    DimensionMismatchError,
    LooksLikeDegreesError,
    LooksLikeMillisecondsError,
    NonFiniteValuesError,
    NonIncreasingTimeError,
    NonNumericValuesError,
    TooFewSamplesError,
)
from psmkit.smoothing import derivatives

__all__ = ["Demonstration", "Trajectory", "check_demonstration_set", "LABELS"]

#: Labels the built-in datasets use; any string is allowed.
LABELS = ("therapist", "correct", "erroneous")

#: Fewest samples a demonstration may have (a smoothing window needs several).
MIN_SAMPLES = 10

#: Largest |q| [rad] accepted before the values are taken for degrees.
MAX_PLAUSIBLE_RADIANS = 2.0 * np.pi

#: Longest plausible demonstration [s] and largest plausible median sampling
#: step [s]: one movement lasts seconds and is sampled at tens of Hz or more, so
#: time stamps beyond these are milliseconds or frame numbers.
MAX_PLAUSIBLE_DURATION_S = 600.0
MAX_PLAUSIBLE_STEP_S = 1.0

#: Smoothing window [s] for velocities and accelerations.
DEFAULT_SMOOTHING_WINDOW_S = 0.1


def _as_series(values: Any, what: str, name: str) -> np.ndarray:
    try:
        raw = np.asarray(values)
    except (TypeError, ValueError) as error:  # ragged nested sequences
        raise DimensionMismatchError(
            f"demonstration {name!r}: {what} is not a rectangular array of numbers ({error})"
        ) from None
    # complex values would lose their imaginary part and booleans are flags, not positions
    if raw.dtype.kind not in "iuf":
        raise NonNumericValuesError(
            f"demonstration {name!r}: {what} has dtype {raw.dtype}; expected real numbers "
            "(integers or floats)"
        )
    array = np.array(raw, dtype=float)
    if not np.all(np.isfinite(array)):
        bad = int(np.count_nonzero(~np.isfinite(array)))
        raise NonFiniteValuesError(
            f"demonstration {name!r}: {what} holds {bad} NaN or infinite values; "
            "fill gaps (interpolate or drop the samples) before building a Demonstration"
        )
    return array


@dataclass(frozen=True, eq=False)
class Demonstration:
    """One recorded movement: joint positions over time plus auxiliary signals.

    Parameters
    ----------
    t : array, shape (T,)
        Strictly increasing time stamps [s].
    q : array, shape (T, n)
        Joint positions [rad].
    joint_names : sequence of str, length n
        Names of the columns of ``q``, e.g. the arm convention
        ``shoulder_abduction, shoulder_flexion, shoulder_int_rotation, elbow_flexion``.
    label : str
        ``therapist`` (training), ``correct``, ``erroneous`` or any other string.
    signals : mapping of str to array of shape (T,)
        Auxiliary series aligned with ``t`` that evaluators may use and the
        robot does not reproduce, first of all ``trunk_tilt`` [rad], the
        thorax's tilt from vertical.
    metadata : mapping
        Free, JSON-friendly information (subject, episode, side, injected error...).
    name : str
        Identifier used in messages and reports.
    smoothing_window_s : float
        Window [s] of the smoothing differentiator for ``qd`` and ``qdd``.

    Raises
    ------
    NonFiniteValuesError, NonNumericValuesError
    NonIncreasingTimeError, TooFewSamplesError
    DimensionMismatchError
        Also for no joint columns, or ``joint_names`` given as one string.
    LooksLikeDegreesError
        |q| above 2*pi.
    LooksLikeMillisecondsError
        ``t`` spanning more than :data:`MAX_PLAUSIBLE_DURATION_S` or stepping more than
        :data:`MAX_PLAUSIBLE_STEP_S` (median).
    """

    t: np.ndarray
    q: np.ndarray
    joint_names: tuple[str, ...]
    label: str = "unlabelled"
    signals: Mapping[str, np.ndarray] = field(default_factory=dict)
    metadata: Mapping[str, Any] = field(default_factory=dict)
    name: str = "demonstration"
    smoothing_window_s: float = DEFAULT_SMOOTHING_WINDOW_S

    def __post_init__(self) -> None:
        name = self.name
        t = _as_series(self.t, "t", name)
        q = _as_series(self.q, "q", name)
        if t.ndim != 1:
            raise DimensionMismatchError(f"demonstration {name!r}: t must have shape (T,), got {t.shape}")
        if q.ndim == 1:
            q = q[:, None]
        if q.ndim != 2 or q.shape[0] != t.shape[0]:
            raise DimensionMismatchError(
                f"demonstration {name!r}: q must have shape (T, n) with T = len(t) = {t.shape[0]}, "
                f"got {q.shape}"
            )
        if q.shape[1] == 0:
            raise DimensionMismatchError(
                f"demonstration {name!r}: q has no joint columns (shape {q.shape}); expected at "
                "least one"
            )
        if t.shape[0] < MIN_SAMPLES:
            raise TooFewSamplesError(
                f"demonstration {name!r} has {t.shape[0]} samples; at least {MIN_SAMPLES} are needed "
                "to smooth and differentiate it"
            )
        steps = np.diff(t)
        if np.any(steps <= 0):
            first = int(np.argmax(steps <= 0))
            raise NonIncreasingTimeError(
                f"demonstration {name!r}: time does not strictly increase at sample {first + 1} "
                f"(t = {t[first]:.6g} s, then {t[first + 1]:.6g} s); sort the samples and drop duplicates"
            )
        if isinstance(self.joint_names, str | bytes) or not isinstance(
            self.joint_names, Sequence | np.ndarray
        ):
            # a bare string would be read as one joint per character
            raise DimensionMismatchError(
                f"demonstration {name!r}: joint_names must be a sequence of names, one per column "
                f"of q, got {self.joint_names!r}"
            )
        joint_names = tuple(str(j) for j in self.joint_names)
        if len(joint_names) != q.shape[1]:
            raise DimensionMismatchError(
                f"demonstration {name!r}: {len(joint_names)} joint names for {q.shape[1]} columns of q"
            )
        if len(set(joint_names)) != len(joint_names):
            raise DimensionMismatchError(f"demonstration {name!r}: duplicate joint names {joint_names}")
        peak = float(np.max(np.abs(q)))
        if peak > MAX_PLAUSIBLE_RADIANS:
            raise LooksLikeDegreesError(
                f"demonstration {name!r}: |q| reaches {peak:.4g}, more than 2*pi rad; the values look "
                "like degrees. Convert with numpy.deg2rad (loaders take units='deg')"
            )
        duration = float(t[-1] - t[0])
        step = float(np.median(steps))
        if duration > MAX_PLAUSIBLE_DURATION_S or step > MAX_PLAUSIBLE_STEP_S:
            raise LooksLikeMillisecondsError(
                f"demonstration {name!r}: t spans {duration:.6g} s in steps of {step:.4g} s "
                f"(expected at most {MAX_PLAUSIBLE_DURATION_S:g} s in steps of at most "
                f"{MAX_PLAUSIBLE_STEP_S:g} s); the time stamps look like milliseconds or frame "
                "numbers. Convert them to seconds"
            )
        signals: dict[str, np.ndarray] = {}
        for key, values in dict(self.signals).items():
            series = _as_series(values, f"signal {key!r}", name)
            if series.shape != t.shape:
                raise DimensionMismatchError(
                    f"demonstration {name!r}: signal {key!r} has shape {series.shape}, expected {t.shape}"
                )
            signals[key] = series
        t.setflags(write=False)
        q.setflags(write=False)
        for series in signals.values():
            series.setflags(write=False)
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "q", q)
        object.__setattr__(self, "joint_names", joint_names)
        object.__setattr__(self, "signals", signals)
        object.__setattr__(self, "metadata", dict(self.metadata))

    @property
    def n_samples(self) -> int:
        """T, the number of samples."""
        return int(self.t.shape[0])

    @property
    def n_joints(self) -> int:
        """n, the number of joints."""
        return int(self.q.shape[1])

    @property
    def duration(self) -> float:
        """Duration [s] from first to last sample."""
        return float(self.t[-1] - self.t[0])

    @cached_property
    def _smoothed(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return derivatives(self.t, self.q, window_s=self.smoothing_window_s)

    @property
    def q_smooth(self) -> np.ndarray:
        """Smoothed joint positions [rad], shape (T, n)."""
        return self._smoothed[0]

    @property
    def qd(self) -> np.ndarray:
        """Smoothed joint velocities [rad/s], shape (T, n)."""
        return self._smoothed[1]

    @property
    def qdd(self) -> np.ndarray:
        """Smoothed joint accelerations [rad/s^2], shape (T, n)."""
        return self._smoothed[2]

    def with_(self, **changes: Any) -> Demonstration:
        """A copy with some fields replaced (validated again)."""
        return replace(self, **changes)

    def slice(self, start: int, stop: int) -> Demonstration:
        """The samples ``start:stop`` with their signals, as a new demonstration."""
        return self.with_(
            t=self.t[start:stop],
            q=self.q[start:stop],
            signals={k: v[start:stop] for k, v in self.signals.items()},
        )

    def __repr__(self) -> str:
        return (
            f"Demonstration(name={self.name!r}, label={self.label!r}, T={self.n_samples}, "
            f"n={self.n_joints}, duration={self.duration:.3g} s, signals={sorted(self.signals)})"
        )


def check_demonstration_set(demos: Sequence[Demonstration]) -> tuple[str, ...]:
    """Check that demonstrations can be learned from together; return their joint names.

    Raises
    ------
    DimensionMismatchError
        If the set is empty or the demonstrations disagree on joint names.
    """
    if len(demos) == 0:
        raise DimensionMismatchError("no demonstrations were given")
    names = demos[0].joint_names
    for demo in demos[1:]:
        if demo.joint_names != names:
            raise DimensionMismatchError(
                f"demonstration {demo.name!r} has joints {demo.joint_names}, but "
                f"{demos[0].name!r} has {names}; every demonstration of a set needs the same joints"
            )
    return names


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A reproduced motion in joint space, the output of every trajectory model.

    Parameters
    ----------
    t : array, shape (T,)
        Time stamps [s].
    q, qd, qdd : arrays, shape (T, n)
        Joint positions [rad], velocities [rad/s], accelerations [rad/s^2].
    joint_names : tuple of str, length n
    info : dict
        Model-specific information: the phase ``x`` (shape (T,)) where the
        model has one, the constraint sets used, a note where a limit was met
        by slowing down, peak-to-limit fractions, solver statistics.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    joint_names: tuple[str, ...]
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def duration(self) -> float:
        """Duration [s]."""
        return float(self.t[-1] - self.t[0])

    def as_demonstration(self, label: str = "reproduction", name: str = "reproduction") -> Demonstration:
        """This trajectory as a :class:`Demonstration` (e.g. to score it)."""
        return Demonstration(t=self.t, q=self.q, joint_names=self.joint_names, label=label, name=name)

    def __repr__(self) -> str:
        return (
            f"Trajectory(T={self.t.shape[0]}, n={self.q.shape[1]}, duration={self.duration:.3g} s, "
            f"info={sorted(self.info)})"
        )
