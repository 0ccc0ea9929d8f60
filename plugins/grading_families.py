"""Evaluation-only basis families: ``trunk_tilt``, ``speed_profile``, ``range_of_motion``, ``start_posture``.

Real executions go wrong in ways that the characteristics the robot
reproduces hide: a trunk lean (thorax-relative arm angles barely show it), a
shorter range of motion (an integral over the demonstration's own phase
range does not see what it left out), a wrong start posture. These families
give them bases. They have an expert side and no model side (the robot does
not reproduce a trunk tilt), so they take part in grading and feedback and
never in the QP. They are written against the public psmkit API only, the
way a third-party plugin would be, and registered as objectives.

``trunk_tilt``
    The thorax's tilt from vertical, ``demo.signals["trunk_tilt"]`` [rad], as
    a change from the start of the movement, as a function of the phase;
    outside the demonstration's own phase range it rests at its end value.
    One basis per segment: ``J_b = integral over segment of (tilt_d(x) - v(x))^2 dx``.
``speed_profile``
    The phase speed over its mean on the demonstration's own range,
    ``xdot(x) / mean xdot`` (zero outside the range): the speed's shape without
    the tempo, which a hesitant or jerky execution changes. One basis per segment.
``range_of_motion``
    One basis ``J = (dx - v)^2`` with ``dx`` the demonstration's phase range
    [rad] (how far it moved along the main axis) and v the training mean.
``start_posture``
    One basis per joint, ``J_j = (q_j(start) - v_j)^2``, the joint angle at
    the start of the movement against the training mean.

Desired values are ``"expert"`` (the training mean, the default) or
``"zero"``. Where a demonstration lacks a signal a family needs, its bases
are left out with a warning (``missing_signals`` names them), never
silently.

These families use only the declared :class:`psmkit.BasisObjective` contract:
``distributed`` families give ``values(basis, space, demo, x)`` along the
phase, scalar ones ``value(basis, space, demo)``; ``requires`` names the
signals they need. They read each sample's phase from
``space.profile(demo)`` (:meth:`psmkit.CharacteristicSpace.profile`).
"""

from __future__ import annotations

import logging
import warnings
import weakref
from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np

import psmkit
from psmkit.errors import ConfigError

__all__ = ["EvaluationObjective", "TrunkTilt", "SpeedProfile", "AccelerationProfile", "RangeOfMotion", "StartPosture", "register"]

log = logging.getLogger("psmkit.objectives")

class EvaluationObjective(psmkit.BasisObjective):
    """Base of the evaluation-only families: characteristics computed from the demonstration.

    Parameters
    ----------
    desired : "expert" or "zero"
        The training mean (default) or zero.
    """

    model_side: ClassVar[bool] = False

    def __init__(self, desired: str = "expert") -> None:
        if desired not in ("expert", "zero"):
            raise ConfigError(f"objective {self.name!r}: desired must be 'expert' or 'zero', got {desired!r}")
        self.desired = desired
        self._space: psmkit.CharacteristicSpace | None = None
        self._training: list[psmkit.Demonstration] = []

    @property
    def desires_expert_mean(self) -> bool:
        return isinstance(self.desired, str) and self.desired == "expert"

    @property
    def options(self) -> dict[str, Any]:
        """The options that rebuild this family."""
        return {"desired": self.desired}

    def _bases(self, space: psmkit.CharacteristicSpace) -> list[psmkit.Basis]:
        return [
            psmkit.Basis(f"{self.name}[{segment}]", self.group, self.name, segment, None, model_side=False)
            for segment in range(space.n_segments)
        ]

    def fit(self, space: psmkit.CharacteristicSpace, demos: Sequence[psmkit.Demonstration]) -> list[psmkit.Basis]:
        lacking = sorted({s for d in demos for s in self.missing_signals(d)})
        if lacking:
            text = (
                f"objective {self.name!r} needs the signal(s) {lacking}, which some training demonstrations "
                f"lack ({', '.join(d.name for d in demos if self.missing_signals(d))}); its bases are left out"
            )
            warnings.warn(text, stacklevel=2)
            log.warning(text)
            return []
        self._space = space
        self._training = list(demos)
        return self._bases(space)

    def desired_values(self, basis: psmkit.Basis, x: np.ndarray) -> np.ndarray:
        x = np.atleast_1d(np.asarray(x, dtype=float))
        if self.desired == "zero" or not self._training:
            return np.zeros(x.shape)
        space = self._require_space()
        if self.distributed:
            return np.mean([self.values(basis, space, d, x) for d in self._training], axis=0)
        return np.full(x.shape, np.mean([self.value(basis, space, d) for d in self._training]))

    def desired_breakpoints(self, basis: psmkit.Basis, space: psmkit.CharacteristicSpace) -> np.ndarray:
        """Where the training mean may be non-smooth: wherever any training demonstration's values may be."""
        if self.desired == "zero" or not self._training or not self.distributed:
            return np.zeros(0)
        fitted = self._require_space()
        return np.unique(np.concatenate([self.breakpoints(basis, fitted, d) for d in self._training]))

    def _require_space(self) -> psmkit.CharacteristicSpace:
        if self._space is None:
            raise ConfigError(f"objective {self.name!r} is used before fit()")
        return self._space


class TrunkTilt(EvaluationObjective):
    """Trunk tilt from vertical, as a change from the start of the movement, along the phase."""

    name = "trunk_tilt"
    group = "trunk_tilt"
    requires = ("trunk_tilt",)

    def __init__(self, desired: str = "expert", start_samples: int = 3) -> None:
        super().__init__(desired)
        if start_samples < 1:
            raise ConfigError(f"trunk_tilt: start_samples must be at least 1, got {start_samples}")
        self.start_samples = int(start_samples)
        self._cache: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()

    @property
    def options(self) -> dict[str, Any]:
        return {"desired": self.desired, "start_samples": self.start_samples}

    def curve(self, space: psmkit.CharacteristicSpace, demo: psmkit.Demonstration) -> tuple[np.ndarray, np.ndarray]:
        """``(x, tilt change)`` of the demonstration's kept samples, x increasing."""
        profile = space.profile(demo)
        cached = self._cache.get(demo)
        if cached is not None and cached[0] is profile:
            return cached[1], cached[2]
        tilt = np.asarray(demo.signals["trunk_tilt"], dtype=float)[profile.start : profile.stop]
        change = tilt - tilt[: self.start_samples].mean()
        # where the monotone phase pools samples (rest, a hesitation), the pool's mean
        x, inverse = np.unique(profile.x, return_inverse=True)
        pooled = np.bincount(inverse, change, minlength=x.size) / np.bincount(inverse, minlength=x.size)
        self._cache[demo] = (profile, x, pooled)
        return x, pooled

    def values(self, basis, space, demo, x):
        phase, change = self.curve(space, demo)
        return np.interp(np.asarray(x, dtype=float), phase, change)

    def breakpoints(self, basis, space, demo):
        return self.curve(space, demo)[0]  # interpolated between the samples


class SpeedProfile(EvaluationObjective):
    """The shape of the timing along the phase, free of tempo.

    ``quantity`` chooses what is compared, each divided by the demonstration's own
    tempo so that a uniformly slower or faster execution has the same profile
    and a hesitant or jerky one does not:

    ``speed``
        ``xdot(x) / mean xdot`` (the mean over the own phase range), zero outside the range.
    ``acceleration``
        ``u(x) / (mean xdot)^2``, the phase acceleration, zero outside the range.
    ``time``
        ``(t(x) - t_start) / duration``, the fraction of the movement's time
        spent before phase x: 0 before the own range, 1 after it.

    Tempo itself (effort, kinetic energy) is personal style that does not
    transfer across people (docs/evaluation.md); these shapes need not be.
    """

    name = "speed_profile"
    group = "speed_profile"
    QUANTITIES = ("speed", "acceleration", "time")

    #: Points of the own phase range on which the mean speed is taken.
    MEAN_POINTS = 64

    def __init__(self, desired: str = "expert", quantity: str = "speed", group: str | None = None) -> None:
        super().__init__(desired)
        if quantity not in self.QUANTITIES:
            raise ConfigError(f"speed_profile: quantity must be one of {list(self.QUANTITIES)}, got {quantity!r}")
        self.quantity = quantity
        if group is not None:
            self.group = str(group)
        self._cache: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()

    @property
    def options(self) -> dict[str, Any]:
        return {"desired": self.desired, "quantity": self.quantity, "group": self.group}

    def _bases(self, space):
        prefix = self.name if self.quantity == "speed" else f"{self.name}_{self.quantity}"
        return [
            psmkit.Basis(f"{prefix}[{segment}]", self.group, self.name, segment, None, model_side=False)
            for segment in range(space.n_segments)
        ]

    def _summary(self, space, demo) -> tuple[float, np.ndarray, np.ndarray]:
        """Mean phase speed over the own range, and ``(x, time fraction)`` of the kept samples."""
        cached = self._cache.get(demo)
        if cached is not None and cached[0] is space.cut_points:
            return cached[1]
        low = space.segment_domain(0, demo=demo)[0]
        high = space.segment_domain(space.n_segments - 1, demo=demo)[1]
        x = np.linspace(low, high, self.MEAN_POINTS)
        speed = np.sqrt(np.maximum(space.expert_values(demo, "kinetic_energy", None, x), 0.0))
        mean = max(float(np.mean(speed)), 1e-9)
        phase, fraction = np.zeros(0), np.zeros(0)
        if self.quantity == "time":
            profile = space.profile(demo)
            phase, keep = np.unique(profile.x, return_index=True)
            t = profile.t[keep]
            fraction = (t - t[0]) / max(float(t[-1] - t[0]), 1e-12)
        summary = (mean, phase, fraction)
        self._cache[demo] = (space.cut_points, summary)
        return summary

    def values(self, basis, space, demo, x):
        x = np.asarray(x, dtype=float)
        mean, phase, fraction = self._summary(space, demo)
        if self.quantity == "speed":
            return np.sqrt(np.maximum(space.expert_values(demo, "kinetic_energy", None, x), 0.0)) / mean
        if self.quantity == "acceleration":
            return space.expert_values(demo, "effort", None, x) / mean**2
        return np.interp(x, phase, fraction)

    def breakpoints(self, basis, space, demo):
        if self.quantity == "time":  # interpolated between the samples
            return self._summary(space, demo)[1]
        return super().breakpoints(basis, space, demo)  # the expert curves'


class AccelerationProfile(SpeedProfile):
    """``speed_profile`` with ``quantity: acceleration`` in its own group: ``u(x) / (mean xdot)^2``."""

    name = "acceleration_profile"
    group = "acceleration_profile"

    def __init__(self, desired: str = "expert", quantity: str = "acceleration", group: str | None = None) -> None:
        super().__init__(desired, quantity, group)

    def _bases(self, space):
        return [
            psmkit.Basis(f"{self.name}[{segment}]", self.group, self.name, segment, None, model_side=False)
            for segment in range(space.n_segments)
        ]


class RangeOfMotion(EvaluationObjective):
    """How far the movement went along the phase: ``(dx - v)^2``."""

    name = "range_of_motion"
    group = "range"
    distributed = False

    def _bases(self, space):
        return [psmkit.Basis(self.name, self.group, self.name, 0, None, model_side=False)]

    def value(self, basis, space, demo):
        low, high = space.own_range(demo)
        return float(high - low)


class StartPosture(EvaluationObjective):
    """Each joint's angle at the start of the movement: ``(q_j(start) - v_j)^2``."""

    name = "start_posture"
    group = "start"
    distributed = False

    def _bases(self, space):
        joints = self._joint_names(space)
        return [
            psmkit.Basis(f"{self.name}[{joint}]", self.group, self.name, 0, j, model_side=False)
            for j, joint in enumerate(joints)
        ]

    def _joint_names(self, space) -> tuple[str, ...]:
        if not self._training:
            raise ConfigError("start_posture names its bases by the training demonstrations' joints: fit it first")
        return self._training[0].joint_names

    def fit(self, space, demos):
        self._training = list(demos)
        return super().fit(space, demos)

    def value(self, basis, space, demo):
        profile = space.profile(demo)
        return float(demo.q_smooth[profile.start, basis.dim])


def register(registry: Any) -> None:
    """Register the evaluation-only families."""
    for family in (TrunkTilt, SpeedProfile, AccelerationProfile, RangeOfMotion, StartPosture):
        registry.add_objective(family)
