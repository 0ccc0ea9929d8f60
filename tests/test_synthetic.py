"""The built-in demonstration set ``synthetic``: people, their profiles, realism and the injected errors.

Every error is checked in the characteristic that should reveal it, against
the correct executions of the same person, and the correct executions are
checked not to show it. Every person's profile is checked to show as the
metadata says: plane of elevation, tempo, range and angle offsets.
"""

from __future__ import annotations

import math
import time
from importlib.resources import files

import numpy as np
import pytest
import yaml
from scipy.signal import find_peaks

import psmkit
from psmkit.kinematics import angles_from_vectors, arm_elevation, arm_vectors
from psmkit_plugins.synthetic import (
    COUNTS,
    ERROR_SPECS,
    ERROR_TYPES,
    EXERCISE_SPECS,
    EXERCISES,
    JOINT_NAMES,
    PEOPLE,
    PROFILE_SPECS,
    SIGNALS,
    SyntheticDataset,
    generate,
    profiles,
    subject_name,
)

DEG = math.pi / 180.0
EDGE = 10  # samples averaged for the start and end posture
PROMINENCE = 0.2  # of the peak speed: a speed peak that counts (noise makes smaller ones)
FRACTIONS = np.linspace(0.05, 0.95, 40)  # where paths are compared, as fractions of a range
SUBJECTS = [subject_name(k) for k in range(PEOPLE + 1)]
PER_PERSON = COUNTS["correct"] + len(ERROR_TYPES) * COUNTS["erroneous"]  # 13
PER_EXERCISE = COUNTS["therapist"] + (PEOPLE + 1) * PER_PERSON  # 94


@pytest.fixture(scope="module")
def sets() -> dict[str, list[psmkit.Demonstration]]:
    return {exercise: generate(exercise, seed=0) for exercise in EXERCISES}


def _select(demos, label=None, error="any", subject=None):
    return [
        d for d in demos
        if (label is None or d.label == label) and (error == "any" or d.metadata["error"] == error)
        and (subject is None or d.metadata["subject"] == subject)
    ]


def _first_axis(group) -> np.ndarray:
    """First principal axis of a group of demonstrations, oriented along the motion."""
    stacked = np.vstack([d.q for d in group])
    _, _, vt = np.linalg.svd(stacked - stacked.mean(axis=0), full_matrices=False)
    axis = vt[0]
    return axis if (group[0].q[-1] - group[0].q[0]) @ axis > 0 else -axis


def _start(d) -> np.ndarray:
    return d.q[:EDGE].mean(axis=0)


def _end(d) -> np.ndarray:
    return d.q[-EDGE:].mean(axis=0)


def _mean(group, of):
    return np.mean([of(d) for d in group], axis=0)


def _change(d, signal) -> float:
    values = d.signals[signal]
    return float(values[-EDGE:].mean() - values[:EDGE].mean())


def _path(d, axis) -> np.ndarray:
    """Joint positions at :data:`FRACTIONS` of the range of ``q @ axis``, shape (40, 4)."""
    x = d.q_smooth @ axis
    fraction = (x - x[0]) / (x[-1] - x[0])
    order = np.argsort(fraction)
    return np.stack([np.interp(FRACTIONS, fraction[order], d.q_smooth[order, j]) for j in range(4)], axis=1)


def _offsets(d) -> np.ndarray:
    return np.array([d.metadata["person_offsets_deg"][j] for j in JOINT_NAMES]) * DEG


def _without_body(d) -> np.ndarray:
    """``q_smooth`` with the metadata's person profile undone: offsets removed, plane rotated back."""
    vectors = arm_vectors(d.q_smooth - _offsets(d))
    c, s = math.cos(d.metadata["person_plane_deg"] * DEG), math.sin(d.metadata["person_plane_deg"] * DEG)
    back = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    return angles_from_vectors(*(v @ back for v in vectors))


def _plane_deg(q) -> float:
    """Plane of elevation [deg] (0 frontal, 90 forward) where the upper arm is most nearly horizontal."""
    d, _ = arm_vectors(q)
    horizontal = np.hypot(d[:, 0], d[:, 1])
    chosen = horizontal > 0.97 * horizontal.max()
    return float(np.degrees(np.arctan2(d[chosen, 0], d[chosen, 1])).mean())


def _people(demos):
    """Per subject: (correct executions, erroneous executions by error type)."""
    return {
        subject: (_select(demos, "correct", subject=subject),
                  {e: _select(demos, "erroneous", e, subject)[0] for e in ERROR_TYPES})
        for subject in SUBJECTS
    }


# ------------------------------------------------------------------------- structure
@pytest.mark.parametrize("exercise", EXERCISES)
def test_counts_names_and_metadata(sets, exercise):
    demos = sets[exercise]
    assert PER_EXERCISE == 94 and len(demos) == 94
    assert [len(_select(demos, label)) for label in ("therapist", "correct", "erroneous")] == [3, 49, 42]
    assert [d.name for d in demos[:3]] == [f"{exercise}/therapist_{i:02d}" for i in (1, 2, 3)]
    assert {d.metadata["subject"] for d in _select(demos, "therapist")} == {"therapist"}
    for subject in SUBJECTS:
        own = [d for d in demos if d.metadata["subject"] == subject and d.label != "therapist"]
        assert [d.name for d in own] == [f"{exercise}/{subject}/correct_{i:02d}" for i in range(1, 8)] + [
            f"{exercise}/{subject}/erroneous_{e}_01" for e in ERROR_TYPES]
    assert SUBJECTS == ["therapist"] + [f"person_{k:02d}" for k in range(1, 7)]
    assert len({d.name for d in demos}) == 94
    for d in demos:
        meta = d.metadata
        assert {"exercise", "role", "error", "error_magnitude", "error_unit", "error_joints", "index", "seed",
                "subject", "person_plane_deg", "person_tempo", "person_range", "person_offsets_deg"} <= set(meta)
        assert meta["exercise"] == exercise and meta["role"] == d.label and meta["seed"] == 0
        assert d.name.endswith(f"_{meta['index']:02d}")
        if d.label == "erroneous":
            spec = ERROR_SPECS[meta["error"]]
            low, high = (spec["magnitude"][meta["jerky_kind"]] if meta["error"] == "jerky"
                         else spec["magnitude"])
            assert low <= meta["error_magnitude"] <= high
            assert meta["error_unit"] == spec["unit"]
            assert bool(meta["error_joints"]) == (meta["error"] != "jerky")  # a tempo error: no joint
        else:
            assert meta["error"] is None and meta["error_magnitude"] == 0.0 and meta["error_unit"] is None


def test_the_therapist_is_the_reference_body_and_a_person_is_the_same_body_in_every_exercise(sets):
    therapist = profiles(0)[0]
    assert (therapist.plane_deg, therapist.tempo, therapist.range) == (0.0, 1.0, 1.0)
    assert therapist.offsets_deg == (0.0, 0.0, 0.0, 0.0)
    keys = ("person_plane_deg", "person_tempo", "person_range", "person_offsets_deg", "person_trunk_baseline_rad")
    for person in profiles(0):
        described = person.metadata()
        for exercise in EXERCISES:
            for d in _select(sets[exercise], subject=person.subject):
                assert {k: d.metadata[k] for k in keys} == described, d.name


def test_profiles_lie_in_their_documented_ranges():
    people = [p for seed in range(20) for p in profiles(seed, people=10)[1:]]
    plane = np.array([p.plane_deg for p in people])
    tempo = np.array([p.tempo for p in people])
    range_ = np.array([p.range for p in people])
    offsets = np.array([p.offsets_deg for p in people])
    baseline = np.hypot(*np.array([p.trunk_baseline_rad for p in people]).T)
    for values, (mean, sd) in ((plane, PROFILE_SPECS["plane_deg"]), (tempo, PROFILE_SPECS["tempo"]),
                               (range_, PROFILE_SPECS["range"])):
        assert np.all(np.abs(values - mean) <= 2.0 * sd + 1e-12)
        assert 0.6 * sd < np.std(values) < 1.2 * sd  # a spread of people, not one body
    assert 6.0 <= PROFILE_SPECS["plane_deg"][1] and np.ptp(plane) > 20.0  # +-10-15 deg
    assert np.ptp(tempo) > 0.45 and np.ptp(range_) > 0.15  # +-30 % duration, +-10 % range
    for j, (mean, sd) in enumerate(PROFILE_SPECS["offsets_deg"]):
        assert np.all(np.abs(offsets[:, j] - mean) <= 2.0 * sd + 1e-12)
    assert np.all(offsets[:, 1] == 0.0) and np.all(np.ptp(offsets[:, [0, 2, 3]], axis=0) > 15.0)
    assert np.all((baseline >= 0.02) & (baseline <= 0.06))


@pytest.mark.parametrize("exercise", EXERCISES)
def test_shapes_joints_and_sampling(sets, exercise):
    nominal = EXERCISE_SPECS[exercise]["duration_s"]
    for d in sets[exercise]:
        assert d.joint_names == JOINT_NAMES
        assert d.q.shape == (d.n_samples, 4)
        assert set(d.signals) == set(SIGNALS)
        assert all(d.signals[name].shape == (d.n_samples,) for name in SIGNALS)
        assert d.t[0] == 0.0
        np.testing.assert_allclose(np.diff(d.t), 1.0 / 300.0, rtol=1e-9)
        # cropped near rest: 70-100 % of the person's duration, up to 1.8x with a hesitation
        longest = 1.8 if d.metadata.get("jerky_kind") == "hesitation" else 1.15
        own = nominal * d.metadata["person_tempo"]
        assert 0.7 * own < d.duration < longest * own, d.name


@pytest.mark.parametrize("exercise", EXERCISES)
def test_every_pose_stays_in_the_regular_region_of_the_convention(exercise):
    for seed in range(3):
        for d in generate(exercise, seed):
            assert np.all(np.isfinite(d.q)) and np.all(np.abs(d.q) < np.pi)
            assert np.max(np.abs(d.q[:, 1])) < np.pi / 2 - 0.15, d.name
            assert np.all((d.q[:, 3] > 0.0) & (d.q[:, 3] < np.pi)), d.name
            assert np.all((d.signals["trunk_tilt"] >= 0.0) & (d.signals["trunk_tilt"] < 0.6)), d.name


@pytest.mark.parametrize("exercise", EXERCISES)
def test_trunk_tilt_is_the_magnitude_of_the_two_lean_components(sets, exercise):
    for d in sets[exercise][::7]:
        sagittal, frontal = d.signals["trunk_lean_sagittal"], d.signals["trunk_lean_frontal"]
        up = np.stack([np.tan(sagittal), -np.tan(frontal), np.ones_like(sagittal)], axis=1)
        up /= np.linalg.norm(up, axis=1, keepdims=True)
        np.testing.assert_allclose(d.signals["trunk_tilt"], np.arccos(up[:, 2]), atol=1e-12)
        assert np.all(np.abs(sagittal) < 0.5) and np.all(np.abs(frontal) < 0.5)


@pytest.mark.parametrize("exercise", EXERCISES)
def test_trunk_baseline_is_small_and_personal(sets, exercise):
    demos = sets[exercise]
    starts = np.array([d.signals["trunk_tilt"][:EDGE].mean() for d in demos])
    assert np.all((starts > 0.005) & (starts < 0.075))  # baseline 0.02-0.06 plus sway
    for subject in SUBJECTS:
        own = [d.metadata["trunk_tilt_baseline"] for d in _select(demos, subject=subject)]
        assert np.ptp(own) < 0.012, subject  # one body
    people = [d.metadata["trunk_tilt_baseline"] for d in _select(demos, "correct") if d.metadata["index"] == 1]
    assert np.ptp(people) > 0.01  # many people


# ---------------------------------------------------------------- human-like variation
@pytest.mark.parametrize("exercise", EXERCISES)
def test_speed_is_one_smooth_bell_and_the_phase_goes_forward(sets, exercise):
    demos = sets[exercise]
    for subject, (correct, erroneous) in _people(demos).items():
        axis = _first_axis(correct)
        for d in correct + _select(demos, "therapist", subject=subject):
            speed = d.qd @ axis
            peaks, _ = find_peaks(speed, prominence=PROMINENCE * speed.max())
            assert len(peaks) == 1, d.name
            assert 0.3 < d.t[peaks[0]] / d.duration < 0.7  # bell-shaped, peak near the middle
            # near rest at both ends: the first and last 5 % of the time cover under 3 % of the range
            x, few = d.q @ axis, d.n_samples // 20
            assert abs(x[few] - x[0]) < 0.03 * np.ptp(x) and abs(x[-1] - x[-1 - few]) < 0.03 * np.ptp(x)
        for d in correct + list(erroneous.values()):
            assert np.mean(d.qd @ axis <= 0.0) < 0.07, d.name  # only near rest at the ends


@pytest.mark.parametrize("exercise", EXERCISES)
def test_peak_phase_speed_exceeds_the_reference_velocity_limit(sets, exercise):
    therapist = _select(sets[exercise], "therapist")
    axis = _first_axis(therapist)
    peaks = [float(np.max(d.qd @ axis)) for d in therapist]
    assert min(peaks) > math.sqrt(2.0), peaks
    assert max(peaks) < 3.5, peaks


@pytest.mark.parametrize("exercise", EXERCISES)
def test_people_differ_more_than_one_person_repeats(sets, exercise):
    demos = sets[exercise]
    axis = _first_axis(_select(demos, "therapist"))

    def rms_deg(path, reference):
        return float(np.sqrt(np.mean((path - reference) ** 2)) / DEG)

    within, between, reference = [], [], None
    for subject, (correct, _) in _people(demos).items():
        paths = [_path(d, axis) for d in correct]
        # leave-one-out, so that no execution is compared with itself
        within += [rms_deg(paths[i], np.mean(paths[:i] + paths[i + 1:], axis=0)) for i in range(len(paths))]
        if reference is None:
            reference = np.mean(paths, axis=0)  # the therapist's
        else:
            between.append(rms_deg(np.mean(paths, axis=0), reference))
        durations = [d.duration for d in correct]
        assert 0.005 < np.std(durations) / np.mean(durations) < 0.06, subject  # the therapist's kind
    assert 0.2 < np.mean(within) < 2.0
    assert np.mean(between) > 2.0 * np.mean(within)


# ------------------------------------------------------------------------- profiles
#: Tolerance [deg] of the measured plane of elevation; the forward raise's is measured with the
#: offsets removed (an abduction offset tilts a forward-raised arm's plane by a few degrees).
PLANE_TOLERANCE = {"shoulder_press": 1.5, "lateral_raise": 1.5, "forward_raise": 2.0, "scaption": 4.0}


@pytest.mark.parametrize("exercise", EXERCISES)
@pytest.mark.parametrize("seed", [0, 1])
def test_plane_of_elevation_differs_from_the_therapists_by_the_drawn_offset(exercise, seed):
    demos = SyntheticDataset(exercise=exercise, seed=seed, roles="correct").load()
    removed = exercise == "forward_raise"

    def plane(group):
        return np.mean([_plane_deg(d.q_smooth - (_offsets(d) if removed else 0.0)) for d in group])

    therapist = plane(_select(demos, subject="therapist"))
    for subject in SUBJECTS[1:]:
        group = _select(demos, subject=subject)
        drawn = group[0].metadata["person_plane_deg"]
        assert abs(plane(group) - therapist - drawn) < PLANE_TOLERANCE[exercise], (subject, drawn)


@pytest.mark.parametrize("exercise", EXERCISES)
def test_tempo_and_range_show_in_duration_and_range(exercise):
    for seed in (0, 1):
        demos = SyntheticDataset(exercise=exercise, seed=seed, roles="correct").load()

        def elevation_range(d):
            elevation = arm_elevation(d.q_smooth - _offsets(d))
            return elevation[-EDGE:].mean() - elevation[:EDGE].mean()

        therapist = _select(demos, subject="therapist")
        duration, range_ = _mean(therapist, lambda d: d.duration), _mean(therapist, elevation_range)
        for subject in SUBJECTS[1:]:
            group = _select(demos, subject=subject)
            meta = group[0].metadata
            assert _mean(group, lambda d: d.duration) / duration == pytest.approx(meta["person_tempo"], rel=0.05)
            assert _mean(group, elevation_range) / range_ == pytest.approx(meta["person_range"], rel=0.03)


@pytest.mark.parametrize("exercise", EXERCISES)
def test_without_its_profile_a_persons_path_is_the_therapists(exercise):
    """Undoing the metadata's offsets and plane of elevation leaves the therapist's start, and its
    elbow offset shows throughout (a rotation about the vertical leaves the elbow angle alone)."""
    demos = SyntheticDataset(exercise=exercise, seed=2, roles="correct").load()
    therapist = _select(demos, subject="therapist")
    start = _mean(therapist, lambda d: _without_body(d)[:EDGE].mean(axis=0))
    elbow = _mean(therapist, lambda d: d.q_smooth[:, 3].mean())
    for subject in SUBJECTS[1:]:
        group = _select(demos, subject=subject)
        own = _mean(group, lambda d: _without_body(d)[:EDGE].mean(axis=0))
        assert np.all(np.abs(own - start) / DEG < 1.5), (subject, (own - start) / DEG)
        offset = group[0].metadata["person_offsets_deg"]["elbow_flexion"]
        assert (_mean(group, lambda d: d.q_smooth[:, 3].mean()) - elbow) / DEG == pytest.approx(offset, abs=1.0)


# ------------------------------------------------------------------------------ errors
def test_error_magnitudes_are_spread_over_the_people():
    demos = generate("lateral_raise", 0, people=9)
    for error in ERROR_TYPES:
        group = _select(demos, "erroneous", error)
        kinds = [d.metadata.get("jerky_kind") for d in group]
        for kind in dict.fromkeys(kinds):
            spec = ERROR_SPECS[error]["magnitude"]
            low, high = spec[kind] if kind else spec
            strata = np.sort([(d.metadata["error_magnitude"] - low) / (high - low)
                              for d, k in zip(group, kinds, strict=True) if k == kind])
            gaps = np.diff(np.concatenate((strata, [strata[0] + 1.0])))
            assert gaps.max() < 0.4, (error, kind, strata)  # 10 people (5 per jerky kind) cover the range
    # the same person is as severe in every exercise
    for error in ERROR_TYPES:
        magnitudes = [[d.metadata["error_magnitude"] for d in _select(generate(ex, 0), "erroneous", error)]
                      for ex in ("lateral_raise", "scaption")]
        assert magnitudes[0] == magnitudes[1]


@pytest.mark.parametrize("exercise", EXERCISES)
def test_reduced_range_shows_in_the_range_of_elevation(sets, exercise):
    def elevation_range(d):
        return np.ptp(arm_elevation(d.q))

    for subject, (correct, erroneous) in _people(sets[exercise]).items():
        reference = _mean(correct, elevation_range)
        shortfall = 1.0 - elevation_range(erroneous["reduced_range"]) / reference
        assert 0.15 <= shortfall <= 0.35, (subject, shortfall)
        for d in correct:
            assert abs(1.0 - elevation_range(d) / reference) < 0.08, d.name


@pytest.mark.parametrize("exercise", EXERCISES)
def test_trunk_lean_shows_in_its_direction_and_in_the_trunk_tilt(sets, exercise):
    backward = EXERCISE_SPECS[exercise]["lean"] == "backward"
    leaning, other = ("trunk_lean_sagittal", "trunk_lean_frontal")[:: 1 if backward else -1]
    sign = -1.0 if backward else 1.0
    for subject, (correct, erroneous) in _people(sets[exercise]).items():
        d = erroneous["trunk_lean"]
        lean = d.metadata["error_magnitude"] / DEG
        assert 10.0 <= sign * _change(d, leaning) / DEG <= 25.0, d.name
        assert sign * _change(d, leaning) / DEG == pytest.approx(lean, abs=2.0)
        assert abs(_change(d, other)) / DEG < 2.0, d.name
        # the magnitude shows it less where the resting lean points elsewhere (by at most twice the baseline)
        baseline = d.metadata["trunk_tilt_baseline"] / DEG
        assert lean - 2.0 * baseline - 2.0 <= _change(d, "trunk_tilt") / DEG <= lean + 2.0, d.name
        for d in correct + _select(sets[exercise], "therapist", subject=subject):
            for signal in SIGNALS:
                assert abs(_change(d, signal)) / DEG < 3.0, (d.name, signal)


@pytest.mark.parametrize("exercise", EXERCISES)
def test_path_drift_moves_the_joint_that_should_stay(sets, exercise):
    name, sign = EXERCISE_SPECS[exercise]["drift"]
    j = JOINT_NAMES.index(name)
    # progress measured along the main joint, which the drift leaves alone
    axis = np.eye(4)[JOINT_NAMES.index(EXERCISE_SPECS[exercise]["main_joint"])]
    for correct, erroneous in _people(sets[exercise]).values():
        reference = _mean(correct, lambda d: _end(d)[j] - _start(d)[j])
        path = _mean(correct, lambda d: _path(d, axis))
        d = erroneous["path_drift"]
        drift = sign * (_end(d)[j] - _start(d)[j] - reference) / DEG
        assert 10.0 <= drift <= 20.0, (d.name, drift)
        assert d.metadata["error_joints"] == [name]
        # growing along the movement: most of it comes after the first third
        deviation = sign * ((_path(d, axis) - _path(d, axis)[0]) - (path - path[0]))[:, j] / DEG
        third = len(deviation) // 3
        assert deviation[:third].mean() < min(0.4 * drift, deviation[-third:].mean()), d.name
        # near the top of the forward raise abduction is sensitive (about 1/cos(flexion)) to a plane
        # that differs from the sagittal: a person's repetitions vary there by up to 5 deg
        spread = 6.0 if exercise == "forward_raise" else 3.0
        for d in correct:
            assert abs(_end(d)[j] - _start(d)[j] - reference) / DEG < spread, d.name


@pytest.mark.parametrize("exercise", EXERCISES)
def test_bent_elbow_shows_in_the_elbow(sets, exercise):
    for subject, (correct, erroneous) in _people(sets[exercise]).items():
        reference = _mean(correct, _end)[3]
        assert 20.0 <= (_end(erroneous["bent_elbow"])[3] - reference) / DEG <= 40.0, subject
        for d in correct:
            assert abs(_end(d)[3] - reference) / DEG < 5.0, d.name  # the press's elbow moves 80 deg


@pytest.mark.parametrize("exercise", EXERCISES)
def test_wrong_start_shows_in_the_start_posture_and_converges(sets, exercise):
    joints = []
    for correct, erroneous in _people(sets[exercise]).values():
        start, end = _mean(correct, _start), _mean(correct, _end)
        d = erroneous["wrong_start"]
        offset = np.abs(_start(d) - start) / DEG
        assert 10.0 <= offset.max() <= 20.0, (d.name, offset)
        assert JOINT_NAMES[int(np.argmax(offset))] in d.metadata["error_joints"]
        injected = [JOINT_NAMES.index(name) for name in d.metadata["error_joints"]]
        assert np.all(np.abs(_end(d) - end)[injected] / DEG < 5.0), d.name  # converged
        joints.append(len(d.metadata["error_joints"]))
        for d in correct:
            assert np.all(np.abs(_start(d) - start) / DEG < 3.0), d.name
    assert joints == [1, 1, 2, 1, 1, 2, 1]


@pytest.mark.parametrize("exercise", EXERCISES)
def test_jerky_changes_the_speed_profile_not_the_path(sets, exercise):
    kinds = []
    for correct, erroneous in _people(sets[exercise]).values():
        axis = _first_axis(correct)
        reference = np.mean([_path(d, axis) for d in correct], axis=0)
        d = erroneous["jerky"]
        speed = d.qd @ axis
        peaks, _ = find_peaks(speed, prominence=PROMINENCE * speed.max())
        assert len(peaks) >= 2, d.name
        assert np.sqrt(np.mean((_path(d, axis) - reference) ** 2)) / DEG < 3.0, d.name
        kinds.append(d.metadata["jerky_kind"])
    assert kinds == ["hesitation", "oscillation"] * 3 + ["hesitation"]


# ------------------------------------------------------------------- determinism, speed
def test_same_seed_same_arrays_other_seed_other_arrays():
    first, again, other = generate("lateral_raise", 0), generate("lateral_raise", 0), generate("lateral_raise", 1)
    for a, b, c in zip(first, again, other, strict=True):
        assert a.name == b.name == c.name and a.metadata == b.metadata
        np.testing.assert_array_equal(a.q, b.q)
        for signal in SIGNALS:
            np.testing.assert_array_equal(a.signals[signal], b.signals[signal])
        assert a.q.shape != c.q.shape or not np.array_equal(a.q, c.q)
    assert profiles(0) == profiles(0) and profiles(0)[1:] != profiles(1)[1:]


def test_changing_the_number_of_people_keeps_the_others():
    full = {d.name: d for d in generate("scaption", 3)}
    fewer = generate("scaption", 3, people=2)
    assert len(fewer) == 16 + 2 * 13 and {d.metadata["subject"] for d in fewer} == {
        "therapist", "person_01", "person_02"}
    more = {d.name: d for d in generate("scaption", 3, people=8)}
    assert len(more) == 16 + 8 * 13 and set(full) < set(more)
    for d in fewer:
        np.testing.assert_array_equal(d.q, full[d.name].q)
        assert d.metadata == full[d.name].metadata
    for name, d in full.items():
        np.testing.assert_array_equal(d.q, more[name].q)
    assert profiles(3, people=2) == profiles(3)[:3]


def test_no_people_is_the_therapist_alone():
    demos = SyntheticDataset(exercise="forward_raise", people=0).load()
    assert len(demos) == 3 + 7 + 6
    assert {d.metadata["subject"] for d in demos} == {"therapist"}
    assert [d.name for d in demos[3:5]] == ["forward_raise/therapist/correct_01", "forward_raise/therapist/correct_02"]
    assert demos[-1].name == "forward_raise/therapist/erroneous_wrong_start_01"
    assert len(psmkit.training_set(demos)) == 3


def test_the_therapists_training_demonstrations_do_not_depend_on_the_people():
    alone = generate("shoulder_press", 4, people=0)[:3]
    for a, b in zip(alone, generate("shoulder_press", 4)[:3], strict=True):
        np.testing.assert_array_equal(a.q, b.q)


def test_selecting_roles_and_errors_keeps_the_other_demonstrations():
    full = {d.name: d for d in generate("scaption", 3)}
    chosen = SyntheticDataset(exercise="scaption", seed=3, roles=("therapist", "erroneous"),
                              errors=["jerky"]).load()
    assert [d.name for d in chosen] == [f"scaption/therapist_{i:02d}" for i in (1, 2, 3)] + [
        f"scaption/{subject}/erroneous_jerky_01" for subject in SUBJECTS]
    for d in chosen:
        np.testing.assert_array_equal(d.q, full[d.name].q)


def test_all_exercises_and_another_sample_rate():
    every = SyntheticDataset(exercise="all").load()
    assert [d.metadata["exercise"] for d in every[::94]] == list(EXERCISES) and len(every) == 4 * 94
    slow = generate("forward_raise", 0, sample_rate=100.0)
    np.testing.assert_allclose(np.diff(slow[0].t), 0.01)
    assert abs(slow[0].duration - generate("forward_raise", 0)[0].duration) < 0.02


def test_generating_all_four_exercises_takes_under_two_seconds():
    """About 0.1 s per exercise (94 demonstrations) when measured."""
    elapsed = []
    for _ in range(2):
        begin = time.perf_counter()
        generate("all", seed=5)
        elapsed.append(time.perf_counter() - begin)
    assert min(elapsed) < 2.0


# ------------------------------------------------------------------ options, registry
@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"exercise": "bench_press"}, r"unknown exercise 'bench_press'.*shoulder_press, lateral_raise"),
        ({"roles": ("therapist", "coach")}, r"unknown role\(s\) 'coach'; valid: therapist, correct, erroneous"),
        ({"errors": ["wobble"]}, r"unknown error type\(s\) 'wobble'; valid: reduced_range, trunk_lean"),
        ({"seed": -1}, r"seed must be a non-negative integer, got -1"),
        ({"seed": 1.5}, r"seed must be a non-negative integer"),
        ({"sample_rate": 0.0}, r"sample_rate must be a number of Hz in \[50, 10000\]"),
        ({"roles": []}, r"select no demonstrations"),
        ({"roles": "erroneous", "errors": ()}, r"select no demonstrations"),
        ({"people": -1}, r"people \(how many besides the therapist\) must be an integer from 0 to 99, got -1"),
        ({"people": 100}, r"people .* must be an integer from 0 to 99, got 100"),
        ({"people": 2.5}, r"people .* must be an integer from 0 to 99, got 2.5"),
        ({"people": "six"}, r"people .* must be an integer from 0 to 99, got 'six'"),
        ({"people": True}, r"people .* must be an integer from 0 to 99, got True"),
    ],
)
def test_invalid_options_raise_config_error(options, match):
    with pytest.raises(psmkit.ConfigError, match=match):
        SyntheticDataset(**options)


def test_generate_and_profiles_validate_too():
    with pytest.raises(psmkit.ConfigError, match="valid: shoulder_press"):
        generate("squat")
    with pytest.raises(psmkit.ConfigError, match="people"):
        generate("scaption", people=-2)
    with pytest.raises(psmkit.ConfigError, match="seed"):
        profiles(seed="zero")


def test_settings_record_the_options():
    source = SyntheticDataset(exercise="forward_raise", seed=4, roles="therapist", people=3)
    assert source.settings() == {
        "name": "synthetic", "exercise": "forward_raise", "seed": 4, "roles": ["therapist"],
        "errors": list(ERROR_TYPES), "sample_rate": 300.0, "people": 3,
    }


def test_found_through_the_registry_and_load_dataset():
    registry = psmkit.load_registry(autoload=False)
    assert registry.get("dataset", "synthetic") is SyntheticDataset
    assert registry.registration("dataset", "synthetic").builtin
    demos = psmkit.load_dataset("synthetic", registry=registry, exercise="shoulder_press")
    assert len(demos) == 94 and demos[0].name == "shoulder_press/therapist_01"
    assert len(psmkit.training_set(demos)) == 3
    assert len(psmkit.load_dataset("synthetic", registry=registry, exercise="shoulder_press", people=1)) == 29


def test_config_file_names_the_plugin_with_its_defaults():
    config = yaml.safe_load(files("psmkit_conf").joinpath("dataset/synthetic.yaml").read_text())
    assert config == {"name": "synthetic", "exercise": "lateral_raise", "seed": 0}
    options = {k: v for k, v in config.items() if k != "name"}
    assert SyntheticDataset(**options).settings() == SyntheticDataset().settings()
