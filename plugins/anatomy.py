"""Evaluation-only families in anatomical terms: what a clinician judges, the same for everyone.

Each family computes its characteristic from the demonstration's four arm
joint angles through :mod:`psmkit.anatomy` (the ISB humerothoracic angles) and
its signals, and compares it along the phase of the characteristic space it
is fitted on: the anatomical progress (:class:`psmkit.anatomy.AnatomicalSpace`,
``psm_penalty`` with ``progress: anatomical``) or any space with a per-sample
phase. They use only the public :class:`psmkit.BasisObjective` contract, as a
third-party plugin would.

Characteristics are changes from the person's own start where posture and
marker placement differ between people (a straight elbow reads 8-36 deg on
skin markers), and absolute where the exercise prescribes them (the plane of
elevation, the held elevation of a rotation).

=======================  ==========  ==============================================  ===========
family                   group       characteristic (radians unless noted)            tolerance
=======================  ==========  ==============================================  ===========
``anatomical_range``     range       peak minus start of the main angle; judged as    10 %
                                     the shortfall ``min(0, R / R_ref - 1)``
``trunk_lean``           trunk       the trunk's lean change from the start: forward  3 deg
                                     (+) and sideways away from the moving arm (+)
                                     from ``trunk_lean_sagittal/frontal``, else the
                                     tilt change from ``trunk_tilt``
``lean_peak``            lean_peak   largest lean change; judged as the excess over   3 deg
                                     the reference's
``plane_of_elevation``   plane       plane of elevation, weighted by how high the     10 deg
                                     arm is (``plane_weight``)
``elbow_change``         elbow       elbow flexion change from the start              10 deg
``elevation_hold``       hold        elevation, absolute (rotation exercises only)    10 deg
``axial_change``         axial       axial rotation change (raises only)              15 deg
``tempo``                tempo       ``ln(duration)``: the geometric mean's ratio     0.25
``start_angles``         start       elevation and elbow flexion at the start,        20 deg
                                     absolute (one basis each)
``elbow_flexion``        elbow_      elbow flexion, absolute (a held bend)            20 deg
                         flexion
``rhythm``               rhythm      the fraction of the duration spent before each   0.10
                                     point of the progress (a hesitation, a jerk)
=======================  ==========  ==============================================  ===========

An absolute angle carries each person's marker placement as well as their
posture, so its tolerance is twice a change's.

The tolerance is how much correct executions of *different* people differ in
that quantity, measured on the correct repetitions of five people of a public
dataset (docs/evaluation.md): every arm angle 10 deg, the trunk 3 deg (a
compensation worth mentioning is 5-10 deg), the range 10 %. A grader adds its
square to the spread it learns from its training demonstrations.
"""

from __future__ import annotations

import logging
import math
import warnings
import weakref
from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np

import psmkit
from psmkit.anatomy import (
    MAIN_MOTIONS,
    START_SAMPLES,
    AnatomicalSpace,
    demonstration_angles,
    infer_main_motion,
    main_angle,
    plane_weight,
)
from psmkit.errors import ConfigError

__all__ = [
    "AnatomicalFamily",
    "AnatomicalRange",
    "TrunkLean",
    "LeanPeak",
    "PlaneOfElevation",
    "ElbowChange",
    "ElevationHold",
    "AxialChange",
    "Tempo",
    "StartAngles",
    "ElbowFlexion",
    "Rhythm",
    "Smoothness",
    "PlaneDrift",
    "spectral_arc_length",
    "register",
]

log = logging.getLogger("psmkit.objectives")

_DEG = math.pi / 180.0
#: The lean signals with a direction, and the tilt magnitude used without them.
LEAN_SIGNALS = ("trunk_lean_sagittal", "trunk_lean_frontal")
TILT_SIGNAL = "trunk_tilt"


def _change(series: np.ndarray) -> np.ndarray:
    return series - np.mean(series[:START_SAMPLES], axis=0)


def _degrees(value: float) -> float:
    return abs(math.degrees(value))


class AnatomicalFamily(psmkit.BasisObjective):
    """Base of the anatomical families: a per-sample characteristic read along the space's phase.

    Parameters
    ----------
    desired : "expert"
        The desired value is the training demonstrations' mean (every person counted the same
        by the grader).
    motion : "auto", "elevation" or "rotation"
        The exercise's main motion; "auto": the anatomical progress's, else inferred from the
        training demonstrations (:func:`psmkit.anatomy.infer_main_motion`). After fitting,
        :attr:`options` holds the resolved value, so a saved grader rebuilds the same family.
    """

    model_side: ClassVar[bool] = False

    def __init__(self, desired: str = "expert", motion: str = "auto") -> None:
        if desired != "expert":
            raise ConfigError(f"objective {self.name!r}: desired must be 'expert' (the reference's mean), got {desired!r}")
        if motion not in ("auto", *MAIN_MOTIONS):
            raise ConfigError(f"objective {self.name!r}: motion must be 'auto' or one of {list(MAIN_MOTIONS)}, got {motion!r}")
        self.desired = desired
        self._curves: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
        self._motion: str | None = None if motion == "auto" else motion

    @property
    def options(self) -> dict[str, Any]:
        return {"desired": self.desired, "motion": self._motion or "auto"}

    @property
    def desires_expert_mean(self) -> bool:
        return True

    # -- what a subclass gives ------------------------------------------------------------
    def applies_to(self, motion: str) -> bool:
        """Whether the family judges exercises with this main motion."""
        return True

    def dimensions(self, demos: Sequence[psmkit.Demonstration]) -> list[str]:
        """The characteristic of each dimension (one basis per segment and dimension)."""
        return [self.name]

    def series(self, demo: psmkit.Demonstration, characteristic: str) -> np.ndarray:
        """The characteristic at every sample of the demonstration, shape (T,)."""
        raise NotImplementedError

    # -- the contract ---------------------------------------------------------------------
    def _main_motion(self, space: psmkit.CharacteristicSpace, demos: Sequence[psmkit.Demonstration] = ()) -> str:
        """The exercise's main motion: the anatomical progress's, or inferred from the training demonstrations."""
        if isinstance(space, AnatomicalSpace):
            self._motion = space.motion
        elif demos and self._motion is None:
            self._motion = infer_main_motion(demos)
        if self._motion is None:
            raise ConfigError(f"objective {self.name!r} needs the exercise's main motion: fit it on training demonstrations")
        return self._motion

    def fit(self, space: psmkit.CharacteristicSpace, demos: Sequence[psmkit.Demonstration]) -> list[psmkit.Basis]:
        motion = self._main_motion(space, demos)
        if not self.applies_to(motion):
            return []
        lacking = sorted({s for d in demos for s in self.missing_signals(d)})
        if lacking:
            text = (f"objective {self.name!r} needs the signal(s) {lacking}, which training demonstrations lack; "
                    "its bases are left out")
            warnings.warn(text, stacklevel=2)
            log.warning(text)
            return []
        if not self.distributed:
            return [psmkit.Basis(self.name, self.group, self.name, 0, None, model_side=False)]
        bases = []
        dimensions = self.dimensions(demos)
        for dim, characteristic in enumerate(dimensions):
            suffix = f"[{characteristic}]" if len(dimensions) > 1 or characteristic != self.name else ""
            bases += [
                psmkit.Basis(f"{self.name}{suffix}[{segment}]", self.group, characteristic, segment, dim, model_side=False)
                for segment in range(space.n_segments)
            ]
        return bases

    def _curve(self, space: psmkit.CharacteristicSpace, demo: psmkit.Demonstration, characteristic: str) -> tuple[np.ndarray, np.ndarray]:
        """``(x, values)`` of the characteristic along the phase; samples of equal phase averaged."""
        profile = space.profile(demo)
        cached = self._curves.get(demo)
        if cached is not None and cached[0] is profile and characteristic in cached[1]:
            return cached[1][characteristic]
        values = self.series(demo, characteristic)[profile.start : profile.stop]
        x, inverse = np.unique(profile.x, return_inverse=True)
        averaged = np.bincount(inverse, values, minlength=x.size) / np.bincount(inverse, minlength=x.size)
        if cached is None or cached[0] is not profile:
            cached = (profile, {})
            self._curves[demo] = cached
        cached[1][characteristic] = (x, averaged)
        return x, averaged

    def values(self, basis: psmkit.Basis, space: psmkit.CharacteristicSpace, demo: psmkit.Demonstration, x: np.ndarray) -> np.ndarray:
        """The characteristic at phases ``x``; before and after its own range, its first and last value."""
        phase, values = self._curve(space, demo, basis.characteristic)
        return np.interp(np.asarray(x, dtype=float), phase, values)

    def breakpoints(self, basis: psmkit.Basis, space: psmkit.CharacteristicSpace, demo: psmkit.Demonstration) -> np.ndarray:
        """The samples' phases: the characteristic is interpolated between them."""
        return self._curve(space, demo, basis.characteristic)[0]


class _ScalarFamily(AnatomicalFamily):
    distributed: ClassVar[bool] = False

    def values(self, basis, space, demo, x):  # a scalar family has no values along the phase
        raise psmkit.UnsupportedError(f"objective {self.name!r} is a number per demonstration: use value()")


class AnatomicalRange(_ScalarFamily):
    """The main angle's range (peak minus start), judged as the shortfall against the reference's.

    A larger range than the reference is not an error (correct strangers often go
    further than the therapist); ``one_sided: false`` counts it too.
    """

    name = "anatomical_range"
    group = "range"
    tolerance = 0.10
    unit = "fraction"

    def __init__(self, desired: str = "expert", motion: str = "auto", one_sided: bool = True) -> None:
        super().__init__(desired, motion)
        self.one_sided = bool(one_sided)

    @property
    def options(self) -> dict[str, Any]:
        return {**super().options, "one_sided": self.one_sided}

    def value(self, basis, space, demo):
        return float(np.max(main_angle(demo, self._main_motion(space))))

    def deviation(self, basis, space, demo, x, values, desired):
        fraction = values / desired - 1.0 if desired > 0 else 0.0
        return min(fraction, 0.0) if self.one_sided else fraction

    def feedback_text(self, basis, own, desired, demo=None):
        verb = "rotated" if self._motion == "rotation" else "raised"
        share = own / desired if desired > 0 else 0.0
        more_less = "less" if own < desired else "more"
        return f"{verb} the arm {_degrees(own - desired):.0f} degrees {more_less} than the therapist ({share:.0%} of the therapist's range)"


class TrunkLean(AnatomicalFamily):
    """The trunk's lean change from the start: forward and sideways (away from the moving arm), or its tilt.

    ``signals``: "direction" (``trunk_lean_sagittal`` and ``trunk_lean_frontal``), "tilt"
    (``trunk_tilt``, the size only) or "auto" (direction where every training
    demonstration has it, else tilt; resolved at fit).
    """

    name = "trunk_lean"
    group = "trunk"
    tolerance = 3.0 * _DEG

    def __init__(self, desired: str = "expert", motion: str = "auto", signals: str = "auto") -> None:
        super().__init__(desired, motion)
        if signals not in ("auto", "direction", "tilt"):
            raise ConfigError(f"trunk_lean: signals must be 'auto', 'direction' or 'tilt', got {signals!r}")
        self.signals = signals

    @property
    def options(self) -> dict[str, Any]:
        return {**super().options, "signals": self.signals}

    def dimensions(self, demos):
        if self.signals == "auto":
            self.signals = "direction" if all(all(s in d.signals for s in LEAN_SIGNALS) for d in demos) else "tilt"
        return list(LEAN_SIGNALS) if self.signals == "direction" else [TILT_SIGNAL]

    def missing_signals(self, demo):
        if self.signals == "direction":
            return [s for s in LEAN_SIGNALS if s not in demo.signals]
        if self.signals == "tilt":
            return [] if TILT_SIGNAL in demo.signals else [TILT_SIGNAL]
        return [] if all(s in demo.signals for s in LEAN_SIGNALS) or TILT_SIGNAL in demo.signals else [TILT_SIGNAL]

    def series(self, demo, characteristic):
        return _change(np.asarray(demo.signals[characteristic], dtype=float))

    def feedback_text(self, basis, own, desired, demo=None):
        amount = own - desired
        if basis.characteristic == "trunk_lean_sagittal":
            return f"leaned the trunk {_degrees(amount):.0f} degrees {'forward' if amount > 0 else 'backward'} {{part}}"
        if basis.characteristic == "trunk_lean_frontal":
            side = "away from" if amount > 0 else "towards"
            return f"leaned the trunk {_degrees(amount):.0f} degrees sideways, {side} the moving arm {{part}}"
        return f"tilted the trunk {_degrees(amount):.0f} degrees {'more' if amount > 0 else 'less'} than the therapist {{part}}"


class LeanPeak(_ScalarFamily):
    """The largest lean change of the trunk over the movement, judged as its excess over the reference's."""

    name = "lean_peak"
    group = "lean_peak"
    tolerance = 3.0 * _DEG

    def missing_signals(self, demo):
        return [] if all(s in demo.signals for s in LEAN_SIGNALS) or TILT_SIGNAL in demo.signals else [TILT_SIGNAL]

    def value(self, basis, space, demo):
        if all(s in demo.signals for s in LEAN_SIGNALS):
            lean = np.column_stack([_change(np.asarray(demo.signals[s], dtype=float)) for s in LEAN_SIGNALS])
            return float(np.max(np.linalg.norm(lean, axis=1)))
        return float(np.max(np.abs(_change(np.asarray(demo.signals[TILT_SIGNAL], dtype=float)))))

    def deviation(self, basis, space, demo, x, values, desired):
        return max(values - desired, 0.0)

    def feedback_text(self, basis, own, desired, demo=None):
        amount = _degrees(own - desired)
        if demo is not None and all(s in demo.signals for s in LEAN_SIGNALS):
            lean = np.column_stack([_change(np.asarray(demo.signals[s], dtype=float)) for s in LEAN_SIGNALS])
            sagittal, frontal = lean[int(np.argmax(np.linalg.norm(lean, axis=1)))]
            if abs(frontal) >= abs(sagittal):
                side = "away from" if frontal > 0 else "towards"
                return f"leaned the trunk {amount:.0f} degrees sideways, {side} the moving arm"
            return f"leaned the trunk {amount:.0f} degrees {'forward' if sagittal > 0 else 'backward'}"
        return f"leaned the trunk {amount:.0f} degrees more than the therapist"


class PlaneOfElevation(AnatomicalFamily):
    """The plane of elevation, absolute (it defines the exercise), weighted by how high the arm is."""

    name = "plane_of_elevation"
    group = "plane"
    tolerance = 10.0 * _DEG

    def series(self, demo, characteristic):
        if characteristic == "elevation":
            return demonstration_angles(demo)["elevation"]
        return demonstration_angles(demo)["plane"]

    def deviation(self, basis, space, demo, x, values, desired):
        elevation = self.values(psmkit.Basis("", "", "elevation", 0), space, demo, x)
        return (values - desired) * plane_weight(elevation)

    def feedback_text(self, basis, own, desired, demo=None):
        amount = own - desired
        return (f"moved the arm in a plane {_degrees(amount):.0f} degrees further "
                f"{'forward' if amount > 0 else 'back'} than the therapist {{part}}")


class ElbowChange(AnatomicalFamily):
    """The elbow's flexion change from the start."""

    name = "elbow_change"
    group = "elbow"
    tolerance = 10.0 * _DEG

    def series(self, demo, characteristic):
        return _change(demonstration_angles(demo)["elbow"])

    def feedback_text(self, basis, own, desired, demo=None):
        amount = own - desired
        return f"{'bent' if amount > 0 else 'straightened'} the elbow {_degrees(amount):.0f} degrees more than the therapist {{part}}"


class ElevationHold(AnatomicalFamily):
    """The upper arm's elevation, absolute, for rotation exercises (the arm is held where prescribed)."""

    name = "elevation_hold"
    group = "hold"
    tolerance = 10.0 * _DEG

    def applies_to(self, motion):
        return motion == "rotation"

    def series(self, demo, characteristic):
        return demonstration_angles(demo)["elevation"]

    def feedback_text(self, basis, own, desired, demo=None):
        amount = own - desired
        return f"held the upper arm {_degrees(amount):.0f} degrees {'higher' if amount > 0 else 'lower'} than the therapist {{part}}"


class AxialChange(AnatomicalFamily):
    """The humerus's axial rotation change from the start, for raises."""

    name = "axial_change"
    group = "axial"
    tolerance = 15.0 * _DEG

    def applies_to(self, motion):
        return motion == "elevation"

    def series(self, demo, characteristic):
        return _change(demonstration_angles(demo)["axial"])

    def feedback_text(self, basis, own, desired, demo=None):
        amount = own - desired
        return f"turned the upper arm {_degrees(amount):.0f} degrees more {'inwards' if amount > 0 else 'outwards'} than the therapist {{part}}"


class Tempo(_ScalarFamily):
    """The duration, as ``ln(duration)``: personal style, reported rather than summed by default."""

    name = "tempo"
    group = "tempo"
    tolerance = 0.25
    unit = "ln"

    def value(self, basis, space, demo):
        return float(math.log(max(float(demo.t[-1] - demo.t[0]), 1e-6)))

    def feedback_text(self, basis, own, desired, demo=None):
        ratio = math.exp(own - desired)
        return f"took {abs(ratio - 1):.0%} {'longer' if ratio > 1 else 'less time'} than the therapist"


class StartAngles(_ScalarFamily):
    """The arm's posture at the start: elevation and elbow flexion, absolute, one basis each.

    Judged against the reference's mean start: a start outside the normal range of correct
    people's starts. Absolute angles carry each person's marker placement (a straight elbow
    reads 8-36 deg on skin markers), so the tolerance is twice a change's.
    """

    name = "start_angles"
    group = "start"
    tolerance = 20.0 * _DEG
    ANGLES: ClassVar[tuple[str, ...]] = ("elevation", "elbow")

    def fit(self, space, demos):
        self._main_motion(space, demos)
        return [psmkit.Basis(f"{self.name}[{angle}]", self.group, angle, 0, k, model_side=False) for k, angle in enumerate(self.ANGLES)]

    def value(self, basis, space, demo):
        return float(np.mean(demonstration_angles(demo)[self.ANGLES[basis.dim]][:START_SAMPLES]))

    def feedback_text(self, basis, own, desired, demo=None):
        amount = own - desired
        if self.ANGLES[basis.dim] == "elbow":
            return f"started with the elbow {_degrees(amount):.0f} degrees more {'bent' if amount > 0 else 'straight'} than the therapist"
        return f"started with the arm {_degrees(amount):.0f} degrees {'higher' if amount > 0 else 'lower'} than the therapist"


class ElbowFlexion(AnatomicalFamily):
    """The elbow's flexion, absolute (a held bend), along the movement."""

    name = "elbow_flexion"
    group = "elbow_flexion"
    tolerance = 20.0 * _DEG

    def series(self, demo, characteristic):
        return demonstration_angles(demo)["elbow"]

    def feedback_text(self, basis, own, desired, demo=None):
        amount = own - desired
        return f"kept the elbow {_degrees(amount):.0f} degrees more {'bent' if amount > 0 else 'straight'} than the therapist {{part}}"


class Rhythm(AnatomicalFamily):
    """How the movement's time is spread along its progress: the fraction of the duration spent
    before each point (0 to 1), free of tempo; a hesitation or a jerk changes it."""

    name = "rhythm"
    group = "rhythm"
    tolerance = 0.10
    unit = "fraction"

    def series(self, demo, characteristic):
        t = np.asarray(demo.t, dtype=float)
        return (t - t[0]) / max(float(t[-1] - t[0]), 1e-9)

    def feedback_text(self, basis, own, desired, demo=None):
        return f"moved {'more slowly' if own > desired else 'faster'} than the therapist's rhythm {{part}} (a hesitation or a jerk)"


def spectral_arc_length(speed: np.ndarray, rate: float, padding: int = 4, cutoff: float = 10.0, threshold: float = 0.05) -> float:
    """SPARC, the spectral arc length of a speed profile (Balasubramanian et al., J NeuroEng Rehabil 2015).

    The (negative) length of the normalised magnitude spectrum of ``speed`` (shape
    (T,), any unit) sampled at ``rate`` [Hz], up to ``cutoff`` [Hz] and where the
    spectrum is above ``threshold``: about -1.4 for one smooth bell-shaped stroke,
    more negative for hesitations, jerks and several strokes; independent of the
    movement's amplitude and duration.
    """
    speed = np.asarray(speed, dtype=float)
    if speed.size < 4 or not np.any(speed > 0):
        return 0.0
    n = int(2 ** (math.ceil(math.log2(speed.size)) + padding))
    frequency = np.arange(n) * rate / n
    magnitude = np.abs(np.fft.fft(speed, n))
    magnitude = magnitude / magnitude.max()
    keep = frequency <= cutoff
    frequency, magnitude = frequency[keep], magnitude[keep]
    above = np.flatnonzero(magnitude >= threshold)
    frequency, magnitude = frequency[above[0] : above[-1] + 1], magnitude[above[0] : above[-1] + 1]
    if frequency.size < 2:
        return 0.0
    span = frequency[-1] - frequency[0]
    return -float(np.sum(np.sqrt((np.diff(frequency) / span) ** 2 + np.diff(magnitude) ** 2)))


class Smoothness(_ScalarFamily):
    """How smooth the movement is: the spectral arc length of the main angle's speed, judged one-sided
    (less smooth than the reference: a hesitation, a jerk, several strokes). Free of amplitude and tempo."""

    name = "smoothness"
    group = "smoothness"
    tolerance = 0.10
    unit = "sparc"

    def value(self, basis, space, demo):
        angle = main_angle(demo, self._main_motion(space))
        if demo.t.size < 4:
            return 0.0
        rate = 1.0 / float(np.median(np.diff(demo.t)))
        return spectral_arc_length(np.abs(np.gradient(angle, demo.t)), rate)

    def deviation(self, basis, space, demo, x, values, desired):
        return max(desired - values, 0.0)

    def feedback_text(self, basis, own, desired, demo=None):
        return "moved less smoothly than the therapist (a hesitation or a jerk)"


class PlaneDrift(AnatomicalFamily):
    """How the plane of elevation drifts during the movement: the plane's change from where the arm
    first reaches 45 degrees of elevation, weighted by how high the arm is. A person's own plane is
    constant and cancels; a compensation that grows during the movement does not."""

    name = "plane_drift"
    group = "plane_drift"
    tolerance = 10.0 * _DEG
    #: The elevation [rad] from which the plane is defined well enough to anchor the drift.
    ANCHOR_ELEVATION: ClassVar[float] = 45.0 * _DEG

    def applies_to(self, motion):
        return motion == "elevation"

    def series(self, demo, characteristic):
        angles = demonstration_angles(demo)
        if characteristic == "elevation":
            return angles["elevation"]
        high = np.flatnonzero(angles["elevation"] >= self.ANCHOR_ELEVATION)
        if high.size == 0:
            return np.zeros(angles["plane"].shape)
        return np.where(np.arange(angles["plane"].size) >= high[0], angles["plane"] - angles["plane"][high[0]], 0.0)

    def deviation(self, basis, space, demo, x, values, desired):
        elevation = self.values(psmkit.Basis("", "", "elevation", 0), space, demo, x)
        return (values - desired) * plane_weight(elevation)

    def feedback_text(self, basis, own, desired, demo=None):
        amount = own - desired
        return (f"drifted {_degrees(amount):.0f} degrees {'forward' if amount > 0 else 'back'} "
                f"during the movement {{part}}")


def register(registry: Any) -> None:
    """Register the anatomical families."""
    for family in (AnatomicalRange, TrunkLean, LeanPeak, PlaneOfElevation, ElbowChange, ElevationHold, AxialChange,
                   Tempo, StartAngles, ElbowFlexion, Rhythm, Smoothness, PlaneDrift):
        registry.add_objective(family)
