"""Anatomical angles of the arm and the anatomical progress of a movement.

Everything is computed from the four arm joint angles of psmkit's convention
(see docs/data.md), so recordings from any source, and the robot's own joints,
give the same numbers. A clinician describes the shoulder in the ISB
humerothoracic angles (Wu et al., J Biomech 2005): unlike a principal axis of
one person's joint trajectories, they mean the same for everyone.

Angles (radians), from the upper-arm and forearm unit vectors ``d``, ``w`` in
the thorax frame (f forward, L lateral on the moving side, u up)
-------------------------------------------------------------------------------
elevation  ``acos(-d.u)``: 0 hanging, pi/2 horizontal, in whatever plane.
plane      ``atan2(d.f, d.L)``: the plane of elevation; 0 frontal (abduction),
           +pi/2 forward (flexion), -pi/2 backward (extension), about +0.6 the
           scapular plane. Undefined with the arm hanging: :func:`plane_weight`
           says how much it means at an elevation.
axial      rotation of the humerus about its long axis, internal +: the twist of
           the swing-twist decomposition from the neutral pose (arm hanging,
           forearm forward). It equals ISB's plane + axial rotation and stays
           continuous with the arm hanging, where ISB's axial angle jumps.
           Ill-conditioned with a straight elbow.
elbow      ``acos(d.w)``: 0 straight.

The anatomical progress of a movement
-------------------------------------
Each exercise has a main motion (:data:`MAIN_MOTIONS`): the elevation for
raises in any plane, the axial rotation for humeral rotations (signed by the
person's own larger excursion: either end of the rotation is a valid start).
The main angle's change from the start, made monotone by its least-squares
(isotonic) fit and divided by the reference range, is the progress ``s``
(0 at the start, 1 at the end of the reference's range). Characteristics are
compared at equal progress: a movement that stops short is judged over the
whole prescribed path, resting at its end beyond it.
:class:`AnatomicalSpace` offers this progress as the phase of a
:class:`~psmkit.CharacteristicSpace` for evaluation-only families.
"""

from __future__ import annotations

import weakref
from collections.abc import Sequence
from typing import Any

import numpy as np

from psmkit.demonstration import Demonstration
from psmkit.errors import ConfigError, UnsupportedError
from psmkit.interfaces import Basis, CharacteristicSpace
from psmkit.kinematics import ARM_JOINTS, arm_vectors
from psmkit.phase import PhaseProfile, monotone_fit, reversal_of

__all__ = [
    "MAIN_MOTIONS",
    "START_SAMPLES",
    "humerothoracic",
    "demonstration_angles",
    "plane_weight",
    "infer_main_motion",
    "main_angle",
    "AnatomicalSpace",
]

#: The main motions an exercise can have.
MAIN_MOTIONS: tuple[str, ...] = ("elevation", "rotation")
#: Samples averaged for "the start" of a movement.
START_SAMPLES = 3

_FORWARD = np.array([1.0, 0.0, 0.0])
_HANGING = np.array([0.0, 0.0, -1.0])


def _minimal_swing(a: np.ndarray, b: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The smallest rotation taking unit ``a`` (3,) to unit ``b`` (T, 3), applied to ``v`` (3,): (T, 3)."""
    s = a[None, :] + b
    denominator = np.maximum(1.0 + b @ a, 1e-9)  # singular only at b = -a (the arm straight up)
    return v[None, :] + 2.0 * (a @ v) * b - ((s @ v) / denominator)[:, None] * s


def humerothoracic(q: np.ndarray) -> dict[str, np.ndarray]:
    """ISB humerothoracic angles and elbow flexion of arm joint angles.

    Parameters
    ----------
    q : array, shape (T, 4) or (4,)
        Joint angles [rad] in the order of :data:`psmkit.kinematics.ARM_JOINTS`.

    Returns
    -------
    dict of arrays, shape (T,)
        ``elevation``, ``plane``, ``axial``, ``elbow`` [rad] (see the module
        docstring); ``plane`` and ``axial`` are unwrapped along the samples.
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    if q.shape[1] != len(ARM_JOINTS):
        raise ConfigError(f"humerothoracic angles need the {len(ARM_JOINTS)} arm joint angles, got shape {q.shape}")
    d, w = arm_vectors(q)
    elevation = np.arccos(np.clip(-d[:, 2], -1.0, 1.0))
    plane = np.unwrap(np.arctan2(d[:, 0], d[:, 1]))
    reference = _minimal_swing(_HANGING, d, _FORWARD)  # the neutral forward axis carried by the swing
    normal = np.cross(d, reference)  # as for q3: + towards d x e, internal rotation
    across = w - np.sum(w * d, axis=1, keepdims=True) * d
    axial = np.unwrap(np.arctan2(np.sum(across * normal, axis=1), np.sum(across * reference, axis=1)))
    elbow = np.arccos(np.clip(np.sum(d * w, axis=1), -1.0, 1.0))
    return {"elevation": elevation, "plane": plane, "axial": axial, "elbow": elbow}


_ANGLES: weakref.WeakKeyDictionary[Demonstration, dict[str, np.ndarray]] = weakref.WeakKeyDictionary()


def demonstration_angles(demo: Demonstration) -> dict[str, np.ndarray]:
    """:func:`humerothoracic` of ``demo.q_smooth``, computed once per demonstration (grading
    reads them for the progress, the range and several families). Treat the arrays as read-only."""
    angles = _ANGLES.get(demo)
    if angles is None:
        angles = humerothoracic(demo.q_smooth)
        for series in angles.values():
            series.setflags(write=False)  # cached: shared by every caller
        _ANGLES[demo] = angles
    return angles


def plane_weight(elevation: np.ndarray, full_at: float = np.pi / 4) -> np.ndarray:
    """How much the plane of elevation means at an elevation: ``min(1, sin(theta) / sin(full_at))``.

    A plane deviation ``dphi`` moves the elbow by ``sin(theta) dphi``; near the
    hanging arm the plane is undefined and counts proportionally less.
    """
    return np.minimum(1.0, np.sin(np.clip(np.asarray(elevation, dtype=float), 0.0, np.pi)) / np.sin(full_at))


def _start(series: np.ndarray) -> np.ndarray:
    return np.mean(series[:START_SAMPLES], axis=0)


def main_angle(q: np.ndarray | Demonstration, motion: str) -> np.ndarray:
    """The main angle's change from the start [rad], shape (T,), positive along the movement.

    ``q``: arm joint angles (T, 4) [rad], or a demonstration (its smoothed angles, with
    :func:`demonstration_angles`). ``motion`` is ``"elevation"`` (raises in any plane) or
    ``"rotation"`` (humeral rotation, signed by the larger excursion from the start).
    """
    if motion not in MAIN_MOTIONS:
        raise ConfigError(f"main motion must be one of {list(MAIN_MOTIONS)}, got {motion!r}")
    angles = demonstration_angles(q) if isinstance(q, Demonstration) else humerothoracic(q)
    angle = angles["elevation"] if motion == "elevation" else angles["axial"]
    change = angle - _start(angle)
    if motion == "rotation" and change[int(np.argmax(np.abs(change)))] < 0:
        change = -change
    return change


def infer_main_motion(demos: Sequence[Demonstration]) -> str:
    """The main motion of demonstrations of one exercise: ``metadata["main_motion"]`` where all
    agree, else the humerothoracic angle that moves most (elevation or axial rotation)."""
    given = {d.metadata.get("main_motion") for d in demos}
    if len(given) == 1 and None not in given:
        motion = str(given.pop())
        if motion not in MAIN_MOTIONS:
            raise ConfigError(f"metadata main_motion must be one of {list(MAIN_MOTIONS)}, got {motion!r}")
        return motion
    ranges = {"elevation": [], "rotation": []}
    for demo in demos:
        angles = demonstration_angles(demo)
        ranges["elevation"].append(float(np.ptp(angles["elevation"])))
        ranges["rotation"].append(float(np.ptp(angles["axial"])))
    return "rotation" if np.mean(ranges["rotation"]) > np.mean(ranges["elevation"]) else "elevation"


class AnatomicalSpace(CharacteristicSpace):
    """The anatomical progress of an exercise as the phase of a characteristic space.

    It has no model side (no parameters, no model characteristics): evaluation-only
    families read each sample's progress from :meth:`profile` and compute their
    characteristics from the demonstration itself.

    Parameters
    ----------
    motion : "elevation" or "rotation"
        The exercise's main motion.
    reference_range : float
        The main angle's range [rad] that progress 1 stands for.
    n_segments : int
        Equal segments of the progress from 0 to 1.
    """

    dimension_names = ()

    def __init__(self, motion: str, reference_range: float, n_segments: int = 5) -> None:
        if motion not in MAIN_MOTIONS:
            raise ConfigError(f"main motion must be one of {list(MAIN_MOTIONS)}, got {motion!r}")
        if not (np.isfinite(reference_range) and reference_range > 0):
            raise ConfigError(
                f"the reference movement has no {motion} range ({reference_range:.3g} rad): the training "
                "demonstrations do not move in their main motion"
            )
        if n_segments < 1:
            raise ConfigError(f"n_segments must be at least 1, got {n_segments}")
        self.motion = motion
        self.reference_range = float(reference_range)
        self.cut_points = np.linspace(0.0, 1.0, int(n_segments) + 1)
        self._profiles: weakref.WeakKeyDictionary[Demonstration, PhaseProfile] = weakref.WeakKeyDictionary()

    @classmethod
    def fit(
        cls,
        demos: Sequence[Demonstration],
        motion: str = "auto",
        n_segments: int = 5,
        people: Sequence[Any] | None = None,
    ) -> AnatomicalSpace:
        """The space of training demonstrations: reference range = mean over people of each
        person's mean range (every person counts the same), ``people`` one per demonstration."""
        if not demos:
            raise ConfigError("the anatomical progress needs at least one training demonstration")
        motion = infer_main_motion(demos) if motion == "auto" else motion
        people = list(people) if people is not None else [0] * len(demos)
        ranges = [float(np.max(main_angle(d, motion))) for d in demos]
        per_person = [np.mean([r for r, p in zip(ranges, people) if p == person]) for person in dict.fromkeys(people)]
        return cls(motion, float(np.mean(per_person)), n_segments)

    # -- the phase ----------------------------------------------------------------------
    def profile(self, demo: Demonstration) -> PhaseProfile:
        """Every sample with its progress ``x = iso(max(0, main angle change)) / reference_range``."""
        cached = self._profiles.get(demo)
        if cached is not None:
            return cached
        change = main_angle(demo, self.motion)
        x = np.maximum(monotone_fit(change), 0.0) / self.reference_range
        xdot = np.gradient(x, demo.t) if demo.t.size > 1 else np.zeros(1)
        profile = PhaseProfile(
            name=demo.name, start=0, stop=demo.t.size, t=demo.t, x=x, xdot=np.maximum(xdot, 0.0),
            q_phase=demo.q_smooth, qd_phase=demo.qd, backward_fraction=float(np.mean(np.diff(change) < 0)),
            reversal=reversal_of(change),
        )
        self._profiles[demo] = profile
        return profile

    def segment_domain(
        self,
        segment: int,
        demo: Demonstration | None = None,
        domain: tuple[float, float] | None = None,
    ) -> tuple[float, float]:
        if domain is None:
            domain = (0.0, float(self.profile(demo).x[-1])) if demo is not None else (0.0, 1.0)
        low = domain[0] if segment == 0 else max(domain[0], self.cut_points[segment])
        high = domain[1] if segment == self.n_segments - 1 else min(domain[1], self.cut_points[segment + 1])
        return float(low), float(max(high, low))

    # -- no model side --------------------------------------------------------------------
    @property
    def n_params(self) -> int:
        return 0

    def characteristics(self) -> dict[str, bool]:
        return {}

    def model_map(self, characteristic: str, dim: int | None, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        raise UnsupportedError("the anatomical progress has no model side (it grades, it does not plan)")

    def expert_values(self, demo: Demonstration, characteristic: str, dim: int | None, x: np.ndarray) -> np.ndarray:
        raise UnsupportedError(
            f"the anatomical progress has no model characteristic {characteristic!r}: evaluation-only "
            "families compute their own from the demonstration"
        )

    def desired(self, basis: Basis, x: np.ndarray) -> np.ndarray:
        raise UnsupportedError("the anatomical progress has no model side and no desired values of its own")

    # -- files ------------------------------------------------------------------------
    def to_data(self) -> dict[str, Any]:
        """Plain data that :meth:`from_data` restores."""
        return {"motion": self.motion, "reference_range": self.reference_range, "n_segments": self.n_segments}

    @classmethod
    def from_data(cls, data: dict[str, Any]) -> AnatomicalSpace:
        return cls(str(data["motion"]), float(data["reference_range"]), int(data["n_segments"]))

    def __repr__(self) -> str:
        return f"AnatomicalSpace(motion={self.motion!r}, reference_range={np.degrees(self.reference_range):.1f} deg)"
