"""The built-in demonstration set ``synthetic``: four shoulder exercises with labelled errors.

A stand-in for the reference study (a therapist's shoulder press, lateral
raise, forward raise and scaption) that needs no download: each
demonstration is generated from a short table of poses, durations and
variations (:data:`EXERCISE_SPECS`, :data:`ROLE_VARIATION`,
:data:`ERROR_SPECS`), deterministically from a seed, in a few milliseconds::

    demos = psmkit.load_dataset("synthetic", exercise="scaption", seed=0)
    training = psmkit.training_set(demos)            # the 3 therapist demonstrations

Contents
--------
Per exercise (and per seed) there are 31 demonstrations:

- 3 ``therapist`` demonstrations (the training set),
- 10 ``correct`` patient demonstrations,
- 3 ``erroneous`` patient demonstrations for each of the 6 error types below.

Names are ``<exercise>/<role>_<NN>`` and ``<exercise>/erroneous_<error>_<NN>``
(``lateral_raise/therapist_01``, ``lateral_raise/erroneous_trunk_lean_02``),
``NN`` counting from 01 within its group. ``Demonstration.label`` is the
role. ``metadata`` holds ``exercise``, ``role``, ``error`` (None or the error
type), ``error_magnitude`` (0.0 without an error; unit in ``error_unit``:
``"rad"`` for angles, ``"fraction"`` for ratios), ``index`` (the ``NN``),
``seed``, ``subject`` (``therapist`` or ``patient``), ``duration_s`` and,
per error, ``error_joints`` (the joints it was injected into) and
``jerky_kind``.

Each demonstration is the concentric phase of one repetition, from onset
to the peak of the main motion, cropped like a real recording where the
speed first and last exceeds 1-4 % of its peak (so it starts and ends near,
not exactly at, rest). Joints, in this order and in radians, follow the arm
arm joint convention (docs/data.md): ``shoulder_abduction``,
``shoulder_flexion``, ``shoulder_int_rotation`` (internal +),
``elbow_flexion`` (0 = straight). Samples are uniform at ``sample_rate``
(300 Hz by default), from t = 0.

Exercises (nominal poses [rad] of the therapist; abduction, flexion, rotation, elbow)
-------------------------------------------------------------------------------------
The durations are those of the whole movement; cropping near rest leaves
about 90 % of it (therapist, seed 0: press 1.30-1.40 s, lateral and forward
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
    flexion 0.08 -> 1.26 (well below the convention's singularity at
    flexion = pi/2; every demonstration stays below pi/2 - 0.15), abduction
    about 0.1, elbow nearly straight, rotation 0.10 -> 0.20.
``scaption``  1.2 s. Arm raised in the scapular plane, about 35 deg forward
    of the frontal plane, to about 85 deg of elevation: abduction
    0.18 -> 1.45 and flexion 0.10 -> 0.62 both grow (flexion early, as
    ``asin(sin(elevation) sin(35 deg))`` does), elbow nearly straight.

Each joint moves from start to peak along a smooth path ``start + w(s)
(peak - start) + bump sin(pi s)`` of the movement progress ``s`` (0 to 1),
with a per-joint bend ``w(s) = s + b s (1 - s)`` and a small mid-movement
excursion (humeral rotation and elbow change a little in every exercise).
Progress follows a minimum-jerk profile in time (a smooth bell-shaped
speed), slightly skewed towards an early peak. The peak phase speed (along
the therapist demonstrations' first principal axis) is 2.1-2.6 rad/s in
every exercise, above the reference study's velocity limit of sqrt(2) rad/s,
which therefore binds when the robot reproduces any of them.

Natural variation (per repetition; see :data:`ROLE_VARIATION`)
-------------------------------------------------------------
Amplitude (a few %), duration (3-5 %, at most 10 %), start and end posture
(about 1 deg), the timing of the speed peak, a smooth low-frequency path
deviation (two sine modes across the movement direction, 1-2.5 deg) and a
small natural trunk lean (half-normal, 0.5-1.5 deg). Correct patients vary about twice as much
as the therapist. Random draws are normal, clipped at two standard
deviations so the set's extremes stay bounded. Gaussian sensor noise of
0.003 rad per sample is added to every joint. Every demonstration has its
own random stream, derived from ``(seed, exercise, role, error, index)``,
so that selecting roles or errors does not change the others.

Trunk tilt
----------
``signals["trunk_tilt"]`` [rad] is the thorax's tilt from vertical: a
person-specific baseline (0.02-0.06 rad; one for the therapist, one per
patient demonstration), the natural lean growing with the movement, postural
sway (two slow sines, 0.2-1 Hz, 2-4 mrad each) and 1.5 mrad of sensor noise.
The lean and the baseline are taken to share a direction, so their
magnitudes add.

Errors (erroneous demonstrations; see :data:`ERROR_SPECS`)
-----------------------------------------------------------
Magnitudes are drawn stratified over the range (one third of the range per
repetition), on top of a correct patient's natural variation. Measured
against the mean of the therapist demonstrations, as the tests do, they
show as:

=============  =====================================  ==========================
error          visible as                             characteristic
=============  =====================================  ==========================
reduced_range  phase range 15-35 % short              range of motion, position
trunk_lean     trunk-tilt change of 10-25 deg         trunk tilt
path_drift     drift of 10-20 deg in a still joint    direction, position
bent_elbow     elbow 20-40 deg more bent at the end   elbow position
jerky          two or more speed peaks, same path     effort, kinetic energy
wrong_start    start 10-20 deg off in some joint      start posture
=============  =====================================  ==========================

``reduced_range``  The whole movement, from its start, scaled to
    ``1 - r`` of the prescribed range, r in [0.20, 0.30] (fraction; this
    replaces the natural amplitude variation): the patient stops 20-30 %
    short. Revealed by range of motion and the final position. (In the
    press the elbow, part of the main motion, then stays bent too.)
``trunk_lean``  The trunk leans by 12-22 deg (rad in metadata), growing
    with the movement: a side bend away from the arm in the lateral raise
    and scaption, a backward lean in the forward raise and the shoulder
    press. As the lean does part of the lift, the arm's main joint stops
    short by 30 % of the lean angle. Revealed by the trunk tilt (as a change
    from the start); thorax-relative arm angles barely show it.
``path_drift``  Compensation through a joint that should stay: the arm
    drifts by 14-16 deg (rad), growing as ``s**2`` (mostly in the second
    half): forward (flexion +) in the lateral raise and the shoulder press,
    sideways (abduction +) in the forward raise, back towards the frontal
    plane (flexion -) in scaption. Revealed by direction (and position) of
    the lateral coordinates. Near the top of the forward raise an abduction
    angle moves the arm sideways only about cos(flexion) as much.
``bent_elbow``  The elbow held 27-33 deg (rad) more bent: throughout the
    raises, and as a lockout that falls short (growing with the movement)
    in the shoulder press. Revealed by the elbow's position.
``jerky``  A hesitant or jerky speed profile along the normal path:
    repetitions 01 and 03 hesitate mid-movement (the speed drops by
    65-85 % of the smooth profile for about 0.2 s around 42-55 % of the
    movement time, which takes longer); repetition 02 has a superimposed
    4-6 Hz speed oscillation of 35-50 %. ``error_magnitude`` is that
    fraction (0.35-0.85).
    Revealed by effort and kinetic energy (speed); position stays normal.
``wrong_start``  A different start posture, 14-16 deg (rad) off in one
    joint (repetitions 01 and 02) or two (03), converging smoothly to the
    normal path by mid-movement. Revealed by the start posture (position
    over the first segments).
"""

from __future__ import annotations

import math
import operator
from collections.abc import Sequence
from typing import Any

import numpy as np

import psmkit
from psmkit.demonstration import LABELS
from psmkit.errors import ConfigError

__all__ = [
    "JOINT_NAMES",
    "EXERCISES",
    "ERROR_TYPES",
    "ROLES",
    "EXERCISE_SPECS",
    "ROLE_VARIATION",
    "ERROR_SPECS",
    "COUNTS",
    "COMMON",
    "SyntheticDataset",
    "generate",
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

#: Demonstrations per role (``erroneous``: per error type).
COUNTS: dict[str, int] = {"therapist": 3, "correct": 10, "erroneous": 3}

# ------------------------------------------------------------------ generation parameters
#: Per exercise: nominal duration [s] of the full (uncropped) movement, start and
#: peak pose [rad] (order of :data:`JOINT_NAMES`), per-joint path bend ``b`` of
#: ``w(s) = s + b s (1 - s)``, mid-movement excursion [rad] times ``sin(pi s)``,
#: the main joint, the off-axis joint and sign of ``path_drift``, the candidate
#: joints and signs of ``wrong_start``, the direction of ``trunk_lean`` and how
#: ``bent_elbow`` shows (``held`` throughout, or ``growing`` with the movement).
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

#: Natural variation per role, standard deviations of normal draws clipped at 2 sigma:
#: ``amplitude`` (fraction of the range), ``duration`` (fraction), ``start_deg`` and
#: ``end_deg`` (posture offsets per joint), ``path_deg`` (first sine mode of the path
#: deviation; the second has half of it), ``skew`` (spread of the speed-peak skew,
#: around ``skew_mean``), ``lean_deg`` (natural trunk lean, half-normal).
ROLE_VARIATION: dict[str, dict[str, float]] = {
    "therapist": {"amplitude": 0.015, "duration": 0.03, "start_deg": 0.6, "end_deg": 0.6,
                  "path_deg": 1.0, "skew": 0.05, "lean_deg": 0.5},
    "correct": {"amplitude": 0.03, "duration": 0.05, "start_deg": 1.2, "end_deg": 1.2,
                "path_deg": 2.5, "skew": 0.10, "lean_deg": 1.5},
    "erroneous": {"amplitude": 0.03, "duration": 0.05, "start_deg": 1.2, "end_deg": 1.2,
                  "path_deg": 2.5, "skew": 0.10, "lean_deg": 1.5},
}

#: Shared by every role: mean skew of the speed peak (positive = early peak), crop
#: threshold range (fraction of peak speed), sensor noise [rad], trunk-tilt baseline
#: range [rad], sway amplitude range [rad] and frequency range [Hz], trunk-tilt noise [rad].
COMMON: dict[str, Any] = {
    "skew_mean": 0.08,
    "crop_fraction": (0.01, 0.04),
    "noise_rad": 0.003,
    "tilt_baseline_rad": (0.02, 0.06),
    "sway_rad": (0.002, 0.004),
    "sway_hz": (0.2, 1.0),
    "tilt_noise_rad": 0.0015,
}

#: Per error type: magnitude range (unit ``unit``) drawn stratified over the
#: repetitions, and the characteristic that should reveal it.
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


# --------------------------------------------------------------------------- generation
def _normal(rng: np.random.Generator, sigma: float, size: int | None = None) -> Any:
    """Normal draws with standard deviation ``sigma``, clipped at two sigma."""
    return np.clip(rng.normal(0.0, sigma, size), -2.0 * sigma, 2.0 * sigma)


def _progress_in_time(
    rng: np.random.Generator,
    duration_s: float,
    variation: dict[str, float],
    jerky: tuple[str, float] | None,
    sample_rate: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Sample times [s] and movement progress ``s`` (0..1) of one repetition, both shape (T,).

    Minimum-jerk progress in a skewed normalised time, optionally with a
    hesitation or a speed oscillation, cropped where the speed first and
    last exceeds a small fraction of its peak.
    """
    jerky_spec = ERROR_SPECS["jerky"]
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


def _demonstration(
    exercise: str,
    role: str,
    error: str | None,
    index: int,
    seed: int,
    sample_rate: float,
    therapist_baseline: float,
) -> psmkit.Demonstration:
    """One demonstration, from its own random stream."""
    spec = EXERCISE_SPECS[exercise]
    variation = ROLE_VARIATION[role]
    stream = [seed, EXERCISES.index(exercise), ROLES.index(role),
              0 if error is None else 1 + ERROR_TYPES.index(error), index]
    rng = np.random.default_rng(stream)
    n_joints = len(JOINT_NAMES)
    joint = {name: k for k, name in enumerate(JOINT_NAMES)}

    # the error's magnitude, stratified over the repetitions
    magnitude = 0.0
    stratum = (index - 1 + rng.uniform()) / COUNTS["erroneous"]
    jerky: tuple[str, float] | None = None
    jerky_kind = None
    if error == "jerky":
        jerky_kind = "hesitation" if index % 2 == 1 else "oscillation"
        low, high = ERROR_SPECS["jerky"]["magnitude"][jerky_kind]
        magnitude = low + (high - low) * stratum
        jerky = (jerky_kind, magnitude)
    elif error is not None:
        low, high = ERROR_SPECS[error]["magnitude"]
        magnitude = low + (high - low) * stratum

    t, s = _progress_in_time(rng, spec["duration_s"], variation, jerky, sample_rate)

    # the natural path
    start = np.asarray(spec["start"]) + _normal(rng, variation["start_deg"] * _DEG, n_joints)
    amplitude = 1.0 + _normal(rng, variation["amplitude"])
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
        amplitude = 1.0 - magnitude
        error_joints = list(JOINT_NAMES)
    elif error == "trunk_lean":
        amplitude *= 1.0 - ERROR_SPECS["trunk_lean"]["arm_fraction"] * magnitude / abs(displacement[main])
        error_joints = [spec["main_joint"]]
    bend = np.asarray(spec["bend"])
    w = s[:, None] + bend * s[:, None] * (1.0 - s[:, None])
    q = (start + w * (amplitude * displacement) + s[:, None] * end_offset
         + np.sin(np.pi * s)[:, None] * np.asarray(spec["bump"])
         + np.sin(np.pi * s)[:, None] * modes[0] + np.sin(2.0 * np.pi * s)[:, None] * modes[1])

    # the injected error in the joints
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
        chosen = [candidates[0], candidates[2]] if index % 3 == 0 else [candidates[(index - 1) % 3]]
        x = np.clip(s / ERROR_SPECS["wrong_start"]["converged_at"], 0.0, 1.0)
        remaining = 1.0 - x**2 * (3.0 - 2.0 * x)
        for name, sign in chosen:
            q[:, joint[name]] += sign * magnitude * remaining
        error_joints = [name for name, _ in chosen]
    q += rng.normal(0.0, COMMON["noise_rad"], q.shape)

    # the trunk tilt
    if role == "therapist":
        baseline = therapist_baseline + _normal(rng, 0.002)
    else:
        baseline = rng.uniform(*COMMON["tilt_baseline_rad"])
    lean = abs(_normal(rng, variation["lean_deg"] * _DEG))
    if error == "trunk_lean":
        lean = magnitude
    sway = np.zeros_like(t)
    for _ in range(2):
        sway += rng.uniform(*COMMON["sway_rad"]) * np.sin(
            2.0 * np.pi * rng.uniform(*COMMON["sway_hz"]) * t + rng.uniform(0.0, 2.0 * np.pi))
    # a magnitude: the tilt from vertical in any direction
    tilt = np.abs(baseline + lean * s + sway + rng.normal(0.0, COMMON["tilt_noise_rad"], t.shape))

    group = role if error is None else f"erroneous_{error}"
    metadata: dict[str, Any] = {
        "exercise": exercise,
        "role": role,
        "error": error,
        "error_magnitude": float(magnitude),
        "error_unit": None if error is None else ERROR_SPECS[error]["unit"],
        "error_joints": error_joints,
        "index": index,
        "seed": seed,
        "subject": "therapist" if role == "therapist" else "patient",
        "duration_s": float(t[-1]),
        "trunk_tilt_baseline": float(baseline),
        "source": "psmkit synthetic",
    }
    if jerky_kind is not None:
        metadata["jerky_kind"] = jerky_kind
    return psmkit.Demonstration(
        t=t,
        q=q,
        joint_names=JOINT_NAMES,
        label=role,
        signals={"trunk_tilt": tilt},
        metadata=metadata,
        name=f"{exercise}/{group}_{index:02d}",
    )


def _generate(
    exercises: Sequence[str],
    seed: int,
    sample_rate: float,
    roles: Sequence[str],
    errors: Sequence[str],
) -> list[psmkit.Demonstration]:
    therapist_baseline = float(np.random.default_rng([seed, len(EXERCISES)]).uniform(
        *COMMON["tilt_baseline_rad"]))
    demos = []
    for exercise in exercises:
        for role in ROLES:
            if role not in roles:
                continue
            groups: Sequence[str | None] = [e for e in ERROR_TYPES if e in errors] if role == "erroneous" else [None]
            for error in groups:
                for index in range(1, COUNTS[role] + 1):
                    demos.append(_demonstration(exercise, role, error, index, seed, sample_rate,
                                                therapist_baseline))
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


def _check_seed(seed: Any) -> int:
    try:
        value = operator.index(seed)
    except TypeError:
        raise ConfigError(f"synthetic dataset: seed must be a non-negative integer, got {seed!r}") from None
    if isinstance(seed, bool) or value < 0:
        raise ConfigError(f"synthetic dataset: seed must be a non-negative integer, got {seed!r}")
    return int(value)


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
def generate(exercise: str, seed: int = 0, sample_rate: float = 300.0) -> list[psmkit.Demonstration]:
    """Every demonstration of one exercise (or ``"all"``): therapist, correct, erroneous.

    Parameters
    ----------
    exercise : str
        One of :data:`EXERCISES`, or ``"all"`` for the four in that order.
    seed : int
        Non-negative seed; the same seed gives identical arrays.
    sample_rate : float
        Sampling rate [Hz], 50 to 10000.

    Returns
    -------
    list of Demonstration
        31 per exercise, each with ``q`` of shape (T, 4) [rad] and the signal
        ``trunk_tilt`` of shape (T,) [rad].

    Raises
    ------
    ConfigError
        For an unknown exercise, a negative or non-integer seed or a sample
        rate out of range.
    """
    return _generate(_check_exercise(exercise), _check_seed(seed), _check_sample_rate(sample_rate),
                     ROLES, ERROR_TYPES)


class SyntheticDataset(psmkit.DatasetSource):
    """The built-in demonstration set (see the module documentation).

    Parameters
    ----------
    exercise : str
        One of :data:`EXERCISES`, or ``"all"``.
    seed : int
        Non-negative seed of the generator.
    roles : sequence of str (or one str)
        Roles to include, from :data:`ROLES`.
    errors : sequence of str (or one str)
        Error types of the ``erroneous`` demonstrations, from :data:`ERROR_TYPES`.
    sample_rate : float
        Sampling rate [Hz], 50 to 10000.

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
    ) -> None:
        self._exercises = _check_exercise(exercise)
        self._seed = _check_seed(seed)
        self._roles = _check_subset(roles, ROLES, "role(s)")
        self._errors = _check_subset(errors, ERROR_TYPES, "error type(s)")
        self._sample_rate = _check_sample_rate(sample_rate)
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
        )

    def load(self) -> list[psmkit.Demonstration]:
        """The selected demonstrations, in the order exercise, role, error type, index."""
        return _generate(self._exercises, self._seed, self._sample_rate, self._roles, self._errors)


def register(registry: psmkit.Registry) -> None:
    """Register the ``synthetic`` dataset."""
    registry.add_dataset(SyntheticDataset)
