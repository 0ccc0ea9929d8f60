"""The built-in demonstration set ``synthetic``: a therapist and simulated people, with labelled errors.

A stand-in for the reference study (a therapist's shoulder press, lateral
raise, forward raise and scaption) that needs no download, and that has
several people in it, so that grading can be tested across people: each
demonstration is generated from short tables of poses, durations, profiles
and variations (:data:`EXERCISE_SPECS`, :data:`PROFILE_SPECS`,
:data:`REPETITION_VARIATION`, :data:`ERROR_SPECS`), deterministically from a
seed, in about 0.1 s per exercise::

    demos = psmkit.load_dataset("synthetic", exercise="scaption", seed=0)
    training = psmkit.training_set(demos)            # the therapist's 3 training demonstrations
    person = [d for d in demos if d.metadata["subject"] == "person_03"]

Contents
--------
The therapist and ``people`` other people (option ``people``: default 6, 0
to 99; 0 gives the therapist alone), each with 7 ``correct`` executions and
6 ``erroneous`` ones (one per error type below); the therapist also has the
3 ``therapist`` demonstrations that train. Per exercise (and seed) that is
``3 + 13 (people + 1)`` demonstrations, 94 by default.

Names are ``<exercise>/therapist_<NN>`` for the training demonstrations and
``<exercise>/<subject>/<group>_<NN>`` for the others, ``group`` being
``correct`` or ``erroneous_<error>`` (``lateral_raise/therapist_01``,
``lateral_raise/therapist/correct_02``,
``lateral_raise/person_03/erroneous_trunk_lean_01``), ``NN`` counting from
01 within its group. They are listed by exercise, person (the therapist
first), group (training, correct, then the errors in :data:`ERROR_TYPES`
order) and ``NN``. ``Demonstration.label`` is the role (``therapist``,
``correct``, ``erroneous``), so the therapist's own correct and erroneous
executions are graded like anyone's.

``metadata`` holds ``exercise``, ``role``, ``error`` (None or the error
type), ``error_magnitude`` (0.0 without an error; unit in ``error_unit``:
``"rad"`` for angles, ``"fraction"`` for ratios), ``error_joints`` (the
joints it was injected into; none for ``jerky``), ``jerky_kind`` (``jerky``
only), ``index`` (the ``NN``), ``seed``, ``subject`` (``therapist``,
``person_01``, ...), ``duration_s``, ``trunk_tilt_baseline`` (this
repetition's resting tilt [rad]) and the person's profile:
``person_plane_deg``, ``person_tempo``, ``person_range``,
``person_offsets_deg`` (joint name -> deg) and ``person_trunk_baseline_rad``
(``sagittal``, ``frontal``). :func:`profiles` gives the profiles without
generating anything.

Each demonstration is the concentric phase of one repetition, from onset
to the peak of the main motion, cropped like a real recording where the
speed first and last exceeds 1-4 % of its peak (so it starts and ends near,
not exactly at, rest). Joints, in this order and in radians, follow the
arm joint convention (docs/data.md): ``shoulder_abduction``,
``shoulder_flexion``, ``shoulder_int_rotation`` (internal +),
``elbow_flexion`` (0 = straight). Samples are uniform at ``sample_rate``
(300 Hz by default), from t = 0. Signals: :data:`SIGNALS` (see Trunk).

People (see :data:`PROFILE_SPECS`)
----------------------------------
A person is one body, the same in every exercise: a profile relative to the
therapist's, whose poses the exercise table lists (the therapist's profile
is the identity). Draws are normal, clipped at two standard deviations (the
bounds below), each person's from its own random stream ``(seed, person)``,
so that changing ``people`` changes no one else:

=======================  ==========================  ===========================================
profile                  distribution                what it does
=======================  ==========================  ===========================================
``person_plane_deg``     0 +- 7 deg (+-14 deg)       rotates the arm's whole path about the
                                                     thorax's vertical axis, + towards forward
                                                     (towards the midline in the forward raise)
``person_tempo``         1 +- 0.15 (0.7-1.3)         factor on every duration (> 1: slower)
``person_range``         1 +- 0.05 (0.9-1.1)         factor on the shoulder's range of motion
``person_offsets_deg``   abduction 0 +- 5 (+-10),    constant offsets of the measured angles,
                         humeral rotation 0 +- 5     as skin markers give (a straight elbow reads
                         (+-10), elbow +4 +- 5       8-36 deg, a hanging arm 4-36 deg abduction
                         (-6 to +14), flexion none   on real recordings); the plane stands in
                                                     for a flexion offset
``person_trunk_          magnitude 0.02-0.06 rad,    the trunk's resting lean (see Trunk)
baseline_rad``           direction uniform
=======================  ==========================  ===========================================

The plane's rotation goes through :func:`psmkit.kinematics.arm_vectors` and
:func:`~psmkit.kinematics.angles_from_vectors`, so the angles stay those of
a rotated arm: the elbow angle is unchanged, a hanging arm's humeral
rotation changes by about the plane's angle, and near the top of the
forward raise, where abduction is sensitive (about 1/cos(flexion)) to the
plane, a plane of +-14 deg moves the top's abduction by 32-37 deg (from the
therapist's 8 deg to -29 or +40 deg) and the person's repetitions vary
there by up to 5 deg in abduction. The range factor leaves the elbow's
extension in the press alone (an elbow cannot extend past straight).
Shoulder flexion is softly capped above 1.33 rad towards 1.39 rad (a C2
bend; only forward raises of people with a range above about 1.03 reach
it), so that every pose stays in the convention's regular region:
|flexion| < pi/2 - 0.15, elbow in (0, pi) (above 0.03 rad over seeds 0-59).

At seed 0 the six people happen to lie close to the therapist in plane
(-2.6 to +4.7 deg), less so in tempo (0.70-1.24), range (0.96-1.05) and
offsets (abduction -4.6 to +4.5, rotation -8.2 to +3.2, elbow -1.5 to +7.2
deg).

Exercises (nominal poses [rad] of the therapist; abduction, flexion, rotation, elbow)
-------------------------------------------------------------------------------------
The durations are those of the therapist's whole movement (times the
person's tempo); cropping near rest leaves about 90 % of it (therapist's
training demonstrations, seed 0: press 1.30-1.40 s, lateral and forward
raise 0.97-1.02 s, scaption 1.09-1.12 s).

``shoulder_press``  1.5 s. Start with the upper arm abducted to about
    horizontal (1.40), slightly forward (0.30), externally rotated so the
    forearm points up (-1.30) and the elbow bent (1.75); extend the elbow
    (to 0.30) while raising the arm overhead (abduction 2.65, about 150 deg
    of elevation). Main motion: abduction and elbow extension together.
``lateral_raise``  1.1 s. Arm raised sideways in the frontal plane,
    abduction 0.20 -> 1.55, flexion about 0.1, elbow nearly straight
    (0.22 -> 0.18), rotation 0.10 -> 0.02.
``forward_raise``  1.1 s. Arm raised forward in the sagittal plane,
    flexion 0.08 -> 1.26 (below the convention's singularity at
    flexion = pi/2), abduction about 0.1, elbow nearly straight, rotation
    0.10 -> 0.20.
``scaption``  1.2 s. Arm raised in the scapular plane, about 35 deg forward
    of the frontal plane, to about 85 deg of elevation: abduction
    0.18 -> 1.45 and flexion 0.10 -> 0.62 both grow (flexion early, as
    ``asin(sin(elevation) sin(35 deg))`` does), elbow nearly straight.

Each joint moves from start to peak along a smooth path ``start + w(s)
(peak - start) + bump sin(pi s)`` of the movement progress ``s`` (0 to 1),
with a per-joint bend ``w(s) = s + b s (1 - s)`` and a small mid-movement
excursion (humeral rotation and elbow change a little in every exercise).
Progress follows a minimum-jerk profile in time (a smooth bell-shaped
speed), slightly skewed towards an early peak. The therapist's peak phase
speed (along the training demonstrations' first principal axis) is
2.1-2.6 rad/s in every exercise, above the reference study's velocity limit
of sqrt(2) rad/s, which therefore binds when the robot reproduces any of
them; a slower person's is lower.

Order of generation: the therapist's path with the person's range and
tempo and the repetition's variation; the person's plane of elevation; the
person's offsets; the injected joint error (in the measured angles, so its
size does not depend on the person); the flexion cap; sensor noise.

Variation within a person (see :data:`REPETITION_VARIATION`)
------------------------------------------------------------
Every person repeats an exercise with the therapist's kind of variation:
amplitude (1.5 %), duration (3 %), start and end posture (0.6 deg per
joint), the timing of the speed peak, a smooth low-frequency path deviation
(two sine modes across the movement direction, 1 and 0.5 deg) and a small
natural trunk lean (half-normal, 0.5 deg); standard deviations, clipped at
two. Gaussian sensor noise of 0.003 rad per sample is added to every joint.
The differences between people come from their profiles. Every
demonstration has its own random stream, derived from ``(seed, exercise,
person, group, index)``, so that selecting roles, errors or people does not
change the others; the therapist's training demonstrations keep the streams
of the earlier one-person set and are identical to its.

Trunk
-----
``signals["trunk_lean_sagittal"]`` [rad, + forward] and
``signals["trunk_lean_frontal"]`` [rad, + away from the moving arm] are the
thorax's lean from vertical, as the projected angles of its up axis ``u``
on the sagittal and frontal planes (``u`` along ``(tan sagittal, -tan
frontal, 1)`` on forward, towards the moving arm, up);
``signals["trunk_tilt"]`` [rad] is its magnitude, the tilt of ``u`` from
vertical, ``atan(hypot(tan sagittal, tan frontal))``. Each component is the
person's resting lean (the profile's baseline, 2 mrad per repetition), the
natural lean growing with the movement in the exercise's lean direction
(see ``trunk_lean`` below), postural sway (two slow sines, 0.2-1 Hz,
2-4 mrad each) and 1.5 mrad of sensor noise. As the baseline may point
anywhere, a lean changes the tilt's magnitude by less than itself, down to
the lean less twice the baseline.

Errors (erroneous demonstrations; see :data:`ERROR_SPECS`)
-----------------------------------------------------------
One per person and error type, on top of that person's normal movement.
Magnitudes are spread over the people: person ``k`` (the therapist is 0)
sits at ``frac(u + 0.618 k)`` of the range, a golden-ratio sequence from a
start ``u`` drawn per seed and error type (for ``jerky`` per kind), so any
number of people covers the range evenly, adding people changes no one's
magnitude, and a person is as severe in every exercise. Measured against
the mean of the same person's correct executions (seeds 0-9), they show as:

=============  ===============================================  ==========================
error          visible as                                       characteristic
=============  ===============================================  ==========================
reduced_range  range of elevation 17-32 % short                 range of motion, position
trunk_lean     lean change of 12-22 deg in its direction;       trunk tilt
               the tilt's magnitude changes 6-21 deg
path_drift     drift of 10-20 deg in a still joint              direction, position
bent_elbow     elbow 25-37 deg more bent at the end             elbow position
jerky          two or more speed peaks, same path               effort, kinetic energy
wrong_start    start 13-17 deg off in some joint                start posture
=============  ===============================================  ==========================

``reduced_range``  The whole movement, from its start, scaled to
    ``1 - r`` of the person's range, r in [0.20, 0.30] (fraction; this
    replaces the amplitude variation): the person stops 20-30 % short.
    Revealed by range of motion and the final position. (In the press the
    elbow, part of the main motion, then stays bent too.)
``trunk_lean``  The trunk leans by 12-22 deg (rad in metadata), growing
    with the movement: a side bend away from the arm
    (``trunk_lean_frontal`` +) in the lateral raise and scaption, a
    backward lean (``trunk_lean_sagittal`` -) in the forward raise and the
    shoulder press. As the lean does part of the lift, the arm's main joint
    stops short by 30 % of the lean angle. Revealed by the trunk signals
    (as a change from the start); thorax-relative arm angles barely show
    it.
``path_drift``  Compensation through a joint that should stay: the arm
    drifts by 14-16 deg (rad), growing as ``s**2`` (mostly in the second
    half): forward (flexion +) in the lateral raise and the shoulder press,
    sideways (abduction +) in the forward raise, back towards the frontal
    plane (flexion -) in scaption. Revealed by direction (and position) of
    the lateral coordinates. Near the top of the forward raise an abduction
    angle moves the arm sideways only about cos(flexion) as much, and a
    person's own repetitions vary there by up to 5 deg (see People).
``bent_elbow``  The elbow held 27-33 deg (rad) more bent: throughout the
    raises, and as a lockout that falls short (growing with the movement)
    in the shoulder press. Revealed by the elbow's position.
``jerky``  A hesitant or jerky speed profile along the normal path: the
    therapist and the even-numbered people hesitate mid-movement (the speed
    drops by 65-85 % of the smooth profile for about 0.2 s around 42-55 % of
    the movement time, which takes longer); the odd-numbered people have a
    superimposed 4-6 Hz speed oscillation of 35-50 %. ``error_magnitude`` is
    that fraction (0.35-0.85). Revealed by effort and kinetic energy
    (speed); position stays normal.
``wrong_start``  A different start posture, 14-16 deg (rad) off in one
    joint (person ``k`` with ``k mod 3`` = 0 or 1: the exercise's first or
    second candidate) or two (``k mod 3`` = 2: the first and third),
    converging smoothly to the normal path by mid-movement. Revealed by the
    start posture (position over the first segments).
"""

from __future__ import annotations

import math
import operator
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

import psmkit
from psmkit.demonstration import LABELS
from psmkit.errors import ConfigError
from psmkit.kinematics import angles_from_vectors, arm_vectors

__all__ = [
    "JOINT_NAMES",
    "EXERCISES",
    "ERROR_TYPES",
    "ROLES",
    "SIGNALS",
    "THERAPIST",
    "PEOPLE",
    "MAX_PEOPLE",
    "EXERCISE_SPECS",
    "REPETITION_VARIATION",
    "PROFILE_SPECS",
    "ERROR_SPECS",
    "COUNTS",
    "COMMON",
    "Person",
    "SyntheticDataset",
    "generate",
    "profiles",
    "subject_name",
    "register",
]

_DEG = math.pi / 180.0

#: Joint names and order of the arm joint convention (docs/data.md).
JOINT_NAMES: tuple[str, ...] = (
    "shoulder_abduction",
    "shoulder_flexion",
    "shoulder_int_rotation",
    "elbow_flexion",
)

#: The four exercises of the reference study.
EXERCISES: tuple[str, ...] = ("shoulder_press", "lateral_raise", "forward_raise", "scaption")

#: The injected error types, in the order their demonstrations are listed.
ERROR_TYPES: tuple[str, ...] = (
    "reduced_range",
    "trunk_lean",
    "path_drift",
    "bent_elbow",
    "jerky",
    "wrong_start",
)

#: Roles (``Demonstration.label``), in the order they are listed.
ROLES: tuple[str, ...] = tuple(LABELS)

#: The auxiliary signals of every demonstration [rad].
SIGNALS: tuple[str, ...] = ("trunk_tilt", "trunk_lean_sagittal", "trunk_lean_frontal")

#: ``metadata["subject"]`` of the therapist; the other people are ``person_01``, ``person_02``, ...
THERAPIST = "therapist"

#: Default number of people besides the therapist (option ``people``), and the most allowed.
PEOPLE = 6
MAX_PEOPLE = 99

#: Demonstrations per person and group: the therapist's training demonstrations
#: (the therapist only), correct executions, erroneous ones per error type.
COUNTS: dict[str, int] = {"therapist": 3, "correct": 7, "erroneous": 1}

# ------------------------------------------------------------------ generation parameters
#: Per exercise: nominal duration [s] of the full (uncropped) movement, start and
#: peak pose [rad] (order of :data:`JOINT_NAMES`), per-joint path bend ``b`` of
#: ``w(s) = s + b s (1 - s)``, mid-movement excursion [rad] times ``sin(pi s)``,
#: the main joint, the off-axis joint and sign of ``path_drift``, the candidate
#: joints and signs of ``wrong_start``, the direction of ``trunk_lean`` and how
#: ``bent_elbow`` shows (``held`` throughout, or ``growing`` with the movement).
#: The poses are the therapist's; the other people's follow from their profiles.
EXERCISE_SPECS: dict[str, dict[str, Any]] = {
    "shoulder_press": {
        "duration_s": 1.5,
        "start": (1.40, 0.30, -1.30, 1.75),
        "peak": (2.65, 0.25, -1.15, 0.30),
        "bend": (0.15, 0.0, 0.0, -0.15),
        "bump": (0.0, 0.04, 0.05, 0.0),
        "main_joint": "shoulder_abduction",
        "drift": ("shoulder_flexion", +1),
        "wrong_start": (("shoulder_abduction", -1), ("shoulder_flexion", +1), ("shoulder_int_rotation", +1)),
        "lean": "backward",
        "bent_elbow": "growing",
    },
    "lateral_raise": {
        "duration_s": 1.1,
        "start": (0.20, 0.08, 0.10, 0.22),
        "peak": (1.55, 0.12, 0.02, 0.18),
        "bend": (0.0, 0.0, 0.0, 0.0),
        "bump": (0.0, 0.03, -0.06, 0.05),
        "main_joint": "shoulder_abduction",
        "drift": ("shoulder_flexion", +1),
        "wrong_start": (("shoulder_flexion", +1), ("elbow_flexion", +1), ("shoulder_abduction", +1)),
        "lean": "side bend away from the arm",
        "bent_elbow": "held",
    },
    "forward_raise": {
        "duration_s": 1.1,
        "start": (0.10, 0.08, 0.10, 0.22),
        "peak": (0.15, 1.26, 0.20, 0.18),
        "bend": (0.0, 0.0, 0.0, 0.0),
        "bump": (0.04, 0.0, 0.05, 0.05),
        "main_joint": "shoulder_flexion",
        "drift": ("shoulder_abduction", +1),
        "wrong_start": (("shoulder_abduction", +1), ("shoulder_flexion", -1), ("elbow_flexion", +1)),
        "lean": "backward",
        "bent_elbow": "held",
    },
    "scaption": {
        "duration_s": 1.2,
        "start": (0.18, 0.10, 0.10, 0.22),
        "peak": (1.45, 0.62, 0.05, 0.18),
        "bend": (-0.2, 0.6, 0.0, 0.0),
        "bump": (0.0, 0.0, -0.05, 0.05),
        "main_joint": "shoulder_abduction",
        "drift": ("shoulder_flexion", -1),
        "wrong_start": (("shoulder_flexion", +1), ("elbow_flexion", +1), ("shoulder_abduction", +1)),
        "lean": "side bend away from the arm",
        "bent_elbow": "held",
    },
}

#: Direction of a trunk lean as (sagittal, frontal) components of the
#: ``trunk_lean_sagittal`` (+ forward) and ``trunk_lean_frontal`` (+ away from the arm) signals.
_LEAN_DIRECTION: dict[str, tuple[float, float]] = {
    "backward": (-1.0, 0.0),
    "side bend away from the arm": (0.0, 1.0),
}

#: Repetition-to-repetition variation of every person (one body repeating an
#: exercise), standard deviations of normal draws clipped at 2 sigma:
#: ``amplitude`` (fraction of the range), ``duration`` (fraction), ``start_deg``
#: and ``end_deg`` (posture offsets per joint), ``path_deg`` (first sine mode of
#: the path deviation; the second has half of it), ``skew`` (spread of the
#: speed-peak skew, around ``skew_mean``), ``lean_deg`` (natural trunk lean,
#: half-normal), ``tilt_baseline_rad`` (of the trunk's baseline, per component).
REPETITION_VARIATION: dict[str, float] = {
    "amplitude": 0.015, "duration": 0.03, "start_deg": 0.6, "end_deg": 0.6,
    "path_deg": 1.0, "skew": 0.05, "lean_deg": 0.5, "tilt_baseline_rad": 0.002,
}

#: Between-person variation: each person's profile, relative to the therapist
#: (whose profile is the identity), as ``(mean, sd)`` of normal draws clipped at
#: 2 sigma around the mean: ``plane_deg`` (rotation of the arm's path about the
#: thorax's vertical axis, + towards forward), ``tempo`` (factor on every
#: duration; > 1 slower), ``range`` (factor on the range of motion),
#: ``offsets_deg`` (constant per joint, order of :data:`JOINT_NAMES`; flexion
#: has none, the plane of elevation stands for it), and ``trunk_baseline_rad``
#: (uniform range of the magnitude of the trunk's resting tilt, its direction
#: uniform).
PROFILE_SPECS: dict[str, Any] = {
    "plane_deg": (0.0, 7.0),
    "tempo": (1.0, 0.15),
    "range": (1.0, 0.05),
    "offsets_deg": ((0.0, 5.0), (0.0, 0.0), (0.0, 5.0), (4.0, 5.0)),
    "trunk_baseline_rad": (0.02, 0.06),
}

#: Shared by everyone: mean skew of the speed peak (positive = early peak), crop
#: threshold range (fraction of peak speed), sensor noise [rad], postural sway
#: amplitude range [rad] and frequency range [Hz] (per trunk-lean component),
#: trunk-lean noise [rad], and the soft cap on shoulder flexion [rad] (knee,
#: limit) that keeps every pose away from the convention's singularity.
COMMON: dict[str, Any] = {
    "skew_mean": 0.08,
    "crop_fraction": (0.01, 0.04),
    "noise_rad": 0.003,
    "sway_rad": (0.002, 0.004),
    "sway_hz": (0.2, 1.0),
    "tilt_noise_rad": 0.0015,
    "flexion_cap_rad": (1.33, 1.39),
}

#: Per error type: magnitude range (unit ``unit``), spread over the people, and
#: the characteristic that should reveal it.
ERROR_SPECS: dict[str, dict[str, Any]] = {
    "reduced_range": {"magnitude": (0.20, 0.30), "unit": "fraction", "reveals": "range of motion, position"},
    "trunk_lean": {"magnitude": (12 * _DEG, 22 * _DEG), "unit": "rad", "reveals": "trunk tilt",
                   "arm_fraction": 0.3},
    "path_drift": {"magnitude": (14 * _DEG, 16 * _DEG), "unit": "rad", "reveals": "direction, position"},
    "bent_elbow": {"magnitude": (27 * _DEG, 33 * _DEG), "unit": "rad", "reveals": "elbow position"},
    "jerky": {"magnitude": {"hesitation": (0.65, 0.85), "oscillation": (0.35, 0.5)}, "unit": "fraction",
              "reveals": "effort, kinetic energy", "oscillation_hz": (4.0, 6.0), "hesitation_at": (0.42, 0.55),
              "hesitation_width": 0.06},
    "wrong_start": {"magnitude": (14 * _DEG, 16 * _DEG), "unit": "rad", "reveals": "start posture",
                    "converged_at": 0.5},
}

#: Points of the normalised-time grid the speed profile is integrated on.
_GRID = 2001
_SAMPLE_RATE_RANGE = (50.0, 10_000.0)
#: Golden-ratio step of the sequence that spreads error magnitudes over the people.
_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0
#: Tags of the random streams (the therapist's training demonstrations keep the
#: 5-word streams ``(seed, exercise, 0, 0, index)`` of the earlier one-person set).
_DEMO_STREAM, _PROFILE_STREAM, _STRATUM_STREAM = 1, 2, 3
_TRAINING_GROUP = -1


# ------------------------------------------------------------------------------ people
@dataclass(frozen=True)
class Person:
    """One simulated body: its profile relative to the therapist (see :data:`PROFILE_SPECS`).

    Attributes
    ----------
    subject : str
        ``therapist`` or ``person_NN``; ``metadata["subject"]``.
    number : int
        0 for the therapist, ``NN`` for ``person_NN``.
    plane_deg : float
        Rotation of the arm's path about the thorax's vertical axis [deg], + towards forward.
    tempo : float
        Factor on every duration (> 1: slower).
    range : float
        Factor on the range of motion.
    offsets_deg : tuple of float
        Constant joint-angle offsets [deg], order of :data:`JOINT_NAMES`.
    trunk_baseline_rad : tuple of float
        The trunk's resting lean (sagittal + forward, frontal + away from the arm) [rad].
    """

    subject: str
    number: int
    plane_deg: float
    tempo: float
    range: float
    offsets_deg: tuple[float, ...]
    trunk_baseline_rad: tuple[float, float]

    def metadata(self) -> dict[str, Any]:
        """The profile as ``metadata`` entries (``person_*``)."""
        return {
            "person_plane_deg": self.plane_deg,
            "person_tempo": self.tempo,
            "person_range": self.range,
            "person_offsets_deg": dict(zip(JOINT_NAMES, self.offsets_deg, strict=True)),
            "person_trunk_baseline_rad": {"sagittal": self.trunk_baseline_rad[0],
                                          "frontal": self.trunk_baseline_rad[1]},
        }


def subject_name(number: int) -> str:
    """``metadata["subject"]`` of person ``number``: ``therapist`` for 0, else ``person_NN``."""
    return THERAPIST if number == 0 else f"person_{number:02d}"


def _person(seed: int, number: int) -> Person:
    """Person ``number``'s profile, from its own random stream (the same in every exercise)."""
    rng = np.random.default_rng([seed, _PROFILE_STREAM, number])
    plane, tempo, range_, offsets = 0.0, 1.0, 1.0, [0.0] * len(JOINT_NAMES)
    if number > 0:
        mean, sd = PROFILE_SPECS["plane_deg"]
        plane = mean + _normal(rng, sd)
        mean, sd = PROFILE_SPECS["tempo"]
        tempo = mean + _normal(rng, sd)
        mean, sd = PROFILE_SPECS["range"]
        range_ = mean + _normal(rng, sd)
        offsets = [mean + _normal(rng, sd) for mean, sd in PROFILE_SPECS["offsets_deg"]]
    magnitude = rng.uniform(*PROFILE_SPECS["trunk_baseline_rad"])
    direction = rng.uniform(0.0, 2.0 * np.pi)
    return Person(
        subject=subject_name(number),
        number=number,
        plane_deg=float(plane),
        tempo=float(tempo),
        range=float(range_),
        offsets_deg=tuple(float(v) for v in offsets),
        trunk_baseline_rad=(float(magnitude * math.cos(direction)), float(magnitude * math.sin(direction))),
    )


# --------------------------------------------------------------------------- generation
def _normal(rng: np.random.Generator, sigma: float, size: int | None = None) -> Any:
    """Normal draws with standard deviation ``sigma``, clipped at two sigma."""
    return np.clip(rng.normal(0.0, sigma, size), -2.0 * sigma, 2.0 * sigma)


def _progress_in_time(
    rng: np.random.Generator,
    duration_s: float,
    jerky: tuple[str, float] | None,
    sample_rate: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Sample times [s] and movement progress ``s`` (0..1) of one repetition, both shape (T,).

    Minimum-jerk progress in a skewed normalised time, optionally with a
    hesitation or a speed oscillation, cropped where the speed first and
    last exceeds a small fraction of its peak.
    """
    jerky_spec = ERROR_SPECS["jerky"]
    variation = REPETITION_VARIATION
    duration = duration_s * (1.0 + _normal(rng, variation["duration"]))
    skew = COMMON["skew_mean"] + _normal(rng, variation["skew"])
    crop = rng.uniform(*COMMON["crop_fraction"])
    tau = np.linspace(0.0, 1.0, _GRID)
    warped = tau + skew * tau * (1.0 - tau)
    speed = 30.0 * warped**2 * (1.0 - warped) ** 2 * (1.0 + skew * (1.0 - 2.0 * tau))
    smooth_mean = speed.mean()
    if jerky is not None:
        kind, magnitude = jerky
        if kind == "hesitation":
            centre = rng.uniform(*jerky_spec["hesitation_at"])
            width = jerky_spec["hesitation_width"]
            speed = speed * (1.0 - magnitude * np.exp(-0.5 * ((tau - centre) / width) ** 2))
        else:
            frequency = rng.uniform(*jerky_spec["oscillation_hz"])
            phase = rng.uniform(0.0, 2.0 * np.pi)
            speed = speed * (1.0 + magnitude * np.sin(2.0 * np.pi * frequency * duration * tau + phase))
        # the smooth parts keep their speed, so a hesitation makes the movement longer
        duration *= smooth_mean / speed.mean()
    progress = np.concatenate(([0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(tau))))
    progress /= progress[-1]
    above = np.flatnonzero(speed >= crop * speed.max())
    tau_start, tau_end = tau[above[0]], tau[above[-1]]
    n_samples = int(math.floor((tau_end - tau_start) * duration * sample_rate)) + 1
    t = np.arange(n_samples) / sample_rate
    s = np.interp(tau_start + t / duration, tau, progress)
    return t, s


def _stratum(seed: int, error: str, person: Person) -> float:
    """Where in its error's magnitude range ``person``'s erroneous execution lies (0..1).

    A golden-ratio sequence over the people from a per-(seed, error) start: any
    number of people covers the range evenly, and adding people changes no
    one's magnitude. Per error type it is the same in every exercise.
    """
    start = np.random.default_rng([seed, _STRATUM_STREAM, ERROR_TYPES.index(error)]).uniform()
    k = person.number // 2 if error == "jerky" else person.number  # two kinds, alternating
    return float((start + k * _GOLDEN) % 1.0)


def _rotate_plane(q: np.ndarray, plane: float) -> np.ndarray:
    """``q`` with the arm rotated by ``plane`` [rad] about the thorax's vertical axis (L towards f)."""
    d, w = arm_vectors(q)
    c, s = math.cos(plane), math.sin(plane)
    rotation = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])  # on (f, L, u) components
    rotated = angles_from_vectors(d @ rotation, w @ rotation, unwrap=False)
    # the branch of q1 and q3 nearest q's (a rotation by a few degrees moves them by less than pi)
    rotated[:, [0, 2]] += 2.0 * np.pi * np.round((q[:, [0, 2]] - rotated[:, [0, 2]]) / (2.0 * np.pi))
    return rotated


def _soft_cap(x: np.ndarray, knee: float, limit: float) -> np.ndarray:
    """``x`` unchanged up to ``|x| = knee``, then bending smoothly (C2) towards ``limit``."""
    over = np.abs(x) > knee
    if not over.any():
        return x
    out = x.copy()
    width = limit - knee
    out[over] = np.sign(x[over]) * (knee + width * np.tanh((np.abs(x[over]) - knee) / width))
    return out


@dataclass
class _Draft:
    """A demonstration before the person's body and the joint errors: its path in the therapist's frame."""

    exercise: str
    person: Person
    role: str
    error: str | None
    index: int
    seed: int
    rng: np.random.Generator
    t: np.ndarray
    s: np.ndarray
    w: np.ndarray
    q: np.ndarray
    magnitude: float
    error_joints: list[str]
    jerky_kind: str | None


def _draft(
    exercise: str,
    person: Person,
    role: str,
    error: str | None,
    index: int,
    seed: int,
    sample_rate: float,
) -> _Draft:
    """One demonstration's timing and natural path, from its own random stream."""
    spec = EXERCISE_SPECS[exercise]
    variation = REPETITION_VARIATION
    ex = EXERCISES.index(exercise)
    if role == "therapist":
        stream = [seed, ex, 0, 0, index]
    else:
        group = 0 if error is None else 1 + ERROR_TYPES.index(error)
        stream = [seed, _DEMO_STREAM, ex, person.number, group, index]
    rng = np.random.default_rng(stream)
    rng.uniform()  # keeps the draws of the therapist's training demonstrations those of the earlier set
    n_joints = len(JOINT_NAMES)
    joint = {name: k for k, name in enumerate(JOINT_NAMES)}

    # the error's magnitude, spread over the people
    magnitude = 0.0
    jerky: tuple[str, float] | None = None
    jerky_kind = None
    if error is not None:
        stratum = _stratum(seed, error, person)
        if error == "jerky":
            jerky_kind = "hesitation" if person.number % 2 == 0 else "oscillation"
            low, high = ERROR_SPECS["jerky"]["magnitude"][jerky_kind]
            magnitude = low + (high - low) * stratum
            jerky = (jerky_kind, magnitude)
        else:
            low, high = ERROR_SPECS[error]["magnitude"]
            magnitude = low + (high - low) * stratum

    t, s = _progress_in_time(rng, spec["duration_s"] * person.tempo, jerky, sample_rate)

    # the natural path of this body
    start = np.asarray(spec["start"]) + _normal(rng, variation["start_deg"] * _DEG, n_joints)
    # the person's range scales the shoulder's motion; the elbow cannot extend past straight
    body_range = np.where(np.arange(n_joints) == joint["elbow_flexion"], 1.0, person.range)
    amplitude = body_range * (1.0 + _normal(rng, variation["amplitude"]))
    end_offset = _normal(rng, variation["end_deg"] * _DEG, n_joints)
    modes = np.stack([_normal(rng, variation["path_deg"] * _DEG, n_joints),
                      _normal(rng, 0.5 * variation["path_deg"] * _DEG, n_joints)])
    displacement = np.asarray(spec["peak"]) - np.asarray(spec["start"])
    # deviations across the movement, not along it (that would change its timing)
    along = displacement / np.linalg.norm(displacement)
    modes -= (modes @ along)[:, None] * along
    main = joint[spec["main_joint"]]
    error_joints: list[str] = []
    if error == "reduced_range":
        amplitude = body_range * (1.0 - magnitude)
        error_joints = list(JOINT_NAMES)
    elif error == "trunk_lean":
        amplitude = amplitude * (
            1.0 - ERROR_SPECS["trunk_lean"]["arm_fraction"] * magnitude / abs(displacement[main]))
        error_joints = [spec["main_joint"]]
    bend = np.asarray(spec["bend"])
    w = s[:, None] + bend * s[:, None] * (1.0 - s[:, None])
    q = (start + w * (amplitude * displacement) + s[:, None] * end_offset
         + np.sin(np.pi * s)[:, None] * np.asarray(spec["bump"])
         + np.sin(np.pi * s)[:, None] * modes[0] + np.sin(2.0 * np.pi * s)[:, None] * modes[1])

    return _Draft(exercise, person, role, error, index, seed, rng, t, s, w, q, float(magnitude), error_joints,
                  jerky_kind)


def _inject(q: np.ndarray, draft: _Draft) -> list[str]:
    """Add the draft's joint error (drift, bent elbow, wrong start) to ``q`` in place; the joints it names.

    On top of the person's body, in the measured angles, so that its size does
    not depend on the person's plane of elevation.
    """
    spec = EXERCISE_SPECS[draft.exercise]
    joint = {name: k for k, name in enumerate(JOINT_NAMES)}
    error, magnitude, s, w = draft.error, draft.magnitude, draft.s, draft.w
    error_joints = draft.error_joints
    if error == "path_drift":
        name, sign = spec["drift"]
        q[:, joint[name]] += sign * magnitude * s**2
        error_joints = [name]
    elif error == "bent_elbow":
        elbow = joint["elbow_flexion"]
        q[:, elbow] += magnitude * (w[:, elbow] if spec["bent_elbow"] == "growing" else 1.0)
        error_joints = ["elbow_flexion"]
    elif error == "wrong_start":
        candidates = spec["wrong_start"]
        k = draft.person.number % 3
        chosen = [candidates[0], candidates[2]] if k == 2 else [candidates[k]]
        x = np.clip(s / ERROR_SPECS["wrong_start"]["converged_at"], 0.0, 1.0)
        remaining = 1.0 - x**2 * (3.0 - 2.0 * x)
        for name, sign in chosen:
            q[:, joint[name]] += sign * magnitude * remaining
        error_joints = [name for name, _ in chosen]
    return error_joints


def _finish(draft: _Draft, q: np.ndarray) -> psmkit.Demonstration:
    """The demonstration from its draft and its path ``q`` rotated into the person's plane of elevation.

    Adds the person's angle offsets, the soft flexion cap, sensor noise and the trunk signals.
    """
    exercise, person, role, error, index = draft.exercise, draft.person, draft.role, draft.error, draft.index
    rng, t, s, magnitude = draft.rng, draft.t, draft.s, draft.magnitude
    spec = EXERCISE_SPECS[exercise]
    variation = REPETITION_VARIATION
    q = q + np.asarray(person.offsets_deg) * _DEG
    error_joints = _inject(q, draft)
    q[:, 1] = _soft_cap(q[:, 1], *COMMON["flexion_cap_rad"])
    q += rng.normal(0.0, COMMON["noise_rad"], q.shape)

    # the trunk: resting lean, natural (or erroneous) lean growing with the movement, sway, noise
    baseline = np.asarray(person.trunk_baseline_rad) + _normal(rng, variation["tilt_baseline_rad"], 2)
    lean = abs(_normal(rng, variation["lean_deg"] * _DEG))
    if error == "trunk_lean":
        lean = magnitude
    direction = _LEAN_DIRECTION[spec["lean"]]
    components = []
    for c in range(2):
        sway = np.zeros_like(t)
        for _ in range(2):
            sway += rng.uniform(*COMMON["sway_rad"]) * np.sin(
                2.0 * np.pi * rng.uniform(*COMMON["sway_hz"]) * t + rng.uniform(0.0, 2.0 * np.pi))
        components.append(baseline[c] + direction[c] * lean * s + sway
                          + rng.normal(0.0, COMMON["tilt_noise_rad"], t.shape))
    sagittal, frontal = components
    # projected angles of the thorax's up axis u ~ (tan sagittal, -tan frontal, 1); the tilt is its angle from vertical
    tilt = np.arctan(np.hypot(np.tan(sagittal), np.tan(frontal)))

    group_name = role if error is None else f"erroneous_{error}"
    name = (f"{exercise}/therapist_{index:02d}" if role == "therapist"
            else f"{exercise}/{person.subject}/{group_name}_{index:02d}")
    metadata: dict[str, Any] = {
        "exercise": exercise,
        "role": role,
        "error": error,
        "error_magnitude": float(magnitude),
        "error_unit": None if error is None else ERROR_SPECS[error]["unit"],
        "error_joints": error_joints,
        "index": index,
        "seed": draft.seed,
        "subject": person.subject,
        "duration_s": float(t[-1]),
        "trunk_tilt_baseline": float(np.hypot(*baseline)),
        **person.metadata(),
        "source": "psmkit synthetic",
    }
    if draft.jerky_kind is not None:
        metadata["jerky_kind"] = draft.jerky_kind
    return psmkit.Demonstration(
        t=t,
        q=q,
        joint_names=JOINT_NAMES,
        label=role,
        signals={"trunk_tilt": tilt, "trunk_lean_sagittal": sagittal, "trunk_lean_frontal": frontal},
        metadata=metadata,
        name=name,
    )


def _generate(
    exercises: Sequence[str],
    seed: int,
    sample_rate: float,
    roles: Sequence[str],
    errors: Sequence[str],
    people: int,
) -> list[psmkit.Demonstration]:
    bodies = [_person(seed, number) for number in range(people + 1)]
    demos = []
    for exercise in exercises:
        for person in bodies:
            groups: list[tuple[str, str | None]] = []
            if person.number == 0 and "therapist" in roles:
                groups.append(("therapist", None))
            if "correct" in roles:
                groups.append(("correct", None))
            if "erroneous" in roles:
                groups += [("erroneous", e) for e in ERROR_TYPES if e in errors]
            drafts = [_draft(exercise, person, role, error, index, seed, sample_rate)
                      for role, error in groups for index in range(1, COUNTS[role] + 1)]
            paths = [d.q for d in drafts]
            if person.plane_deg != 0.0 and drafts:
                # one rotation for all of the person's repetitions (the kinematics' per-call cost dominates)
                ends = np.cumsum([len(p) for p in paths])[:-1]
                paths = np.split(_rotate_plane(np.vstack(paths), person.plane_deg * _DEG), ends)
            demos += [_finish(d, q) for d, q in zip(drafts, paths, strict=True)]
    return demos


# --------------------------------------------------------------------------- validation
def _check_exercise(exercise: Any) -> tuple[str, ...]:
    if exercise == "all":
        return EXERCISES
    if exercise not in EXERCISES:
        raise ConfigError(
            f"synthetic dataset: unknown exercise {exercise!r}; valid: {', '.join(EXERCISES)} or 'all'"
        )
    return (str(exercise),)


def _check_subset(values: Any, valid: Sequence[str], what: str) -> list[str]:
    if isinstance(values, str):
        values = [values]
    try:
        chosen = list(dict.fromkeys(str(v) for v in values))
    except TypeError:
        raise ConfigError(
            f"synthetic dataset: {what} must be a sequence of names from {', '.join(valid)}; got {values!r}"
        ) from None
    unknown = [v for v in chosen if v not in valid]
    if unknown:
        raise ConfigError(
            f"synthetic dataset: unknown {what} {', '.join(map(repr, unknown))}; valid: {', '.join(valid)}"
        )
    return chosen


def _check_count(value: Any, what: str, high: int) -> int:
    message = f"synthetic dataset: {what} must be an integer from 0 to {high}, got {value!r}"
    try:
        number = operator.index(value)
    except TypeError:
        raise ConfigError(message) from None
    if isinstance(value, bool) or not 0 <= number <= high:
        raise ConfigError(message)
    return int(number)


def _check_seed(seed: Any) -> int:
    try:
        value = operator.index(seed)
    except TypeError:
        raise ConfigError(f"synthetic dataset: seed must be a non-negative integer, got {seed!r}") from None
    if isinstance(seed, bool) or value < 0:
        raise ConfigError(f"synthetic dataset: seed must be a non-negative integer, got {seed!r}")
    return int(value)


def _check_people(people: Any) -> int:
    return _check_count(people, "people (how many besides the therapist)", MAX_PEOPLE)


def _check_sample_rate(sample_rate: Any) -> float:
    low, high = _SAMPLE_RATE_RANGE
    try:
        value = float(sample_rate)
    except (TypeError, ValueError):
        value = math.nan
    if not low <= value <= high:
        raise ConfigError(
            f"synthetic dataset: sample_rate must be a number of Hz in [{low:g}, {high:g}] "
            f"(the smoothing window needs several samples), got {sample_rate!r}"
        )
    return value


# ------------------------------------------------------------------------------ public API
def profiles(seed: int = 0, people: int = PEOPLE) -> list[Person]:
    """The profiles of the therapist and ``people`` others, as :func:`generate` uses them.

    Parameters
    ----------
    seed : int
        Non-negative seed.
    people : int
        How many people besides the therapist, 0 to :data:`MAX_PEOPLE`.

    Returns
    -------
    list of Person
        ``people + 1`` profiles, the therapist's (the identity) first.

    Raises
    ------
    ConfigError
        For a negative or non-integer seed or count.
    """
    seed, people = _check_seed(seed), _check_people(people)
    return [_person(seed, number) for number in range(people + 1)]


def generate(
    exercise: str, seed: int = 0, sample_rate: float = 300.0, people: int = PEOPLE
) -> list[psmkit.Demonstration]:
    """Every demonstration of one exercise (or ``"all"``): therapist, correct, erroneous.

    Parameters
    ----------
    exercise : str
        One of :data:`EXERCISES`, or ``"all"`` for the four in that order.
    seed : int
        Non-negative seed; the same seed gives identical arrays.
    sample_rate : float
        Sampling rate [Hz], 50 to 10000.
    people : int
        How many people besides the therapist, 0 to :data:`MAX_PEOPLE`.

    Returns
    -------
    list of Demonstration
        ``16 + 13 * people`` per exercise (94 by default), each with ``q`` of
        shape (T, 4) [rad] and the signals :data:`SIGNALS` of shape (T,) [rad].

    Raises
    ------
    ConfigError
        For an unknown exercise, a negative or non-integer seed or number of
        people, or a sample rate out of range.
    """
    return _generate(_check_exercise(exercise), _check_seed(seed), _check_sample_rate(sample_rate),
                     ROLES, ERROR_TYPES, _check_people(people))


class SyntheticDataset(psmkit.DatasetSource):
    """The built-in demonstration set (see the module documentation).

    Parameters
    ----------
    exercise : str
        One of :data:`EXERCISES`, or ``"all"``.
    seed : int
        Non-negative seed of the generator.
    roles : sequence of str (or one str)
        Roles to include, from :data:`ROLES` (``correct`` and ``erroneous``
        include the therapist's own executions).
    errors : sequence of str (or one str)
        Error types of the ``erroneous`` demonstrations, from :data:`ERROR_TYPES`.
    sample_rate : float
        Sampling rate [Hz], 50 to 10000.
    people : int
        How many people besides the therapist, 0 to :data:`MAX_PEOPLE`
        (0: the therapist alone).

    Raises
    ------
    ConfigError
        For any invalid option, listing the valid values.
    """

    name = "synthetic"
    exercise_option = "exercise"

    def exercises(self) -> list[str]:
        """The four exercises."""
        return list(EXERCISES)

    def __init__(
        self,
        exercise: str = "lateral_raise",
        seed: int = 0,
        roles: Sequence[str] = ROLES,
        errors: Sequence[str] = ERROR_TYPES,
        sample_rate: float = 300.0,
        people: int = PEOPLE,
    ) -> None:
        self._exercises = _check_exercise(exercise)
        self._seed = _check_seed(seed)
        self._roles = _check_subset(roles, ROLES, "role(s)")
        self._errors = _check_subset(errors, ERROR_TYPES, "error type(s)")
        self._sample_rate = _check_sample_rate(sample_rate)
        self._people = _check_people(people)
        if not self._roles or (self._roles == ["erroneous"] and not self._errors):
            raise ConfigError(
                f"synthetic dataset: roles {self._roles} with errors {self._errors} select no "
                f"demonstrations; choose roles from {', '.join(ROLES)} and errors from {', '.join(ERROR_TYPES)}"
            )
        super().__init__(
            exercise=str(exercise),
            seed=self._seed,
            roles=self._roles,
            errors=self._errors,
            sample_rate=self._sample_rate,
            people=self._people,
        )

    def load(self) -> list[psmkit.Demonstration]:
        """The selected demonstrations, in the order exercise, person, role, error type, index."""
        return _generate(self._exercises, self._seed, self._sample_rate, self._roles, self._errors,
                         self._people)


def register(registry: psmkit.Registry) -> None:
    """Register the ``synthetic`` dataset."""
    registry.add_dataset(SyntheticDataset)
