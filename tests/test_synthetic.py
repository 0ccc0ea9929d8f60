"""The built-in demonstration set ``synthetic``: structure, realism and the injected errors.

Every error is checked in the characteristic that should reveal it, against
the therapist demonstrations of the same seed, and the correct patient
demonstrations are checked not to show it.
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
from psmkit_plugins.synthetic import (
    COUNTS,
    ERROR_SPECS,
    ERROR_TYPES,
    EXERCISE_SPECS,
    EXERCISES,
    JOINT_NAMES,
    SyntheticDataset,
    generate,
)

DEG = math.pi / 180.0
EDGE = 10  # samples averaged for the start and end posture
PROMINENCE = 0.2  # of the peak speed: a speed peak that counts (noise makes smaller ones)
FRACTIONS = np.linspace(0.05, 0.95, 40)  # where paths are compared, as fractions of a range


@pytest.fixture(scope="module")
def sets() -> dict[str, list[psmkit.Demonstration]]:
    return {exercise: generate(exercise, seed=0) for exercise in EXERCISES}


def _select(demos, label=None, error="any"):
    return [
        d for d in demos
        if (label is None or d.label == label) and (error == "any" or d.metadata["error"] == error)
    ]


def _first_axis(demos) -> np.ndarray:
    """First principal axis of the therapist demonstrations, oriented along the motion."""
    therapist = _select(demos, "therapist")
    stacked = np.vstack([d.q for d in therapist])
    _, _, vt = np.linalg.svd(stacked - stacked.mean(axis=0), full_matrices=False)
    axis = vt[0]
    return axis if (therapist[0].q[-1] - therapist[0].q[0]) @ axis > 0 else -axis


def _start(d) -> np.ndarray:
    return d.q[:EDGE].mean(axis=0)


def _end(d) -> np.ndarray:
    return d.q[-EDGE:].mean(axis=0)


def _therapist_mean(demos, of):
    return np.mean([of(d) for d in _select(demos, "therapist")], axis=0)


def _tilt_change(d) -> float:
    tilt = d.signals["trunk_tilt"]
    return float(tilt[-EDGE:].mean() - tilt[:EDGE].mean())


def _path(d, axis) -> np.ndarray:
    """Joint positions at :data:`FRACTIONS` of the range of ``q @ axis``, shape (40, 4)."""
    x = d.q_smooth @ axis
    fraction = (x - x[0]) / (x[-1] - x[0])
    order = np.argsort(fraction)
    return np.stack([np.interp(FRACTIONS, fraction[order], d.q_smooth[order, j]) for j in range(4)], axis=1)


# ------------------------------------------------------------------------- structure
@pytest.mark.parametrize("exercise", EXERCISES)
def test_counts_names_and_metadata(sets, exercise):
    demos = sets[exercise]
    assert len(demos) == 3 + 10 + 3 * len(ERROR_TYPES) == 31
    assert [len(_select(demos, label)) for label in ("therapist", "correct", "erroneous")] == [3, 10, 18]
    for error in ERROR_TYPES:
        group = _select(demos, "erroneous", error)
        assert len(group) == COUNTS["erroneous"] == 3
        assert [d.name for d in group] == [f"{exercise}/erroneous_{error}_{i:02d}" for i in (1, 2, 3)]
    assert [d.name for d in _select(demos, "therapist")] == [f"{exercise}/therapist_{i:02d}" for i in (1, 2, 3)]
    assert len({d.name for d in demos}) == 31
    for d in demos:
        meta = d.metadata
        assert {"exercise", "role", "error", "error_magnitude", "index", "seed"} <= set(meta)
        assert meta["exercise"] == exercise and meta["role"] == d.label and meta["seed"] == 0
        assert d.name.endswith(f"_{meta['index']:02d}")
        if d.label == "erroneous":
            spec = ERROR_SPECS[meta["error"]]
            low, high = (spec["magnitude"][meta["jerky_kind"]] if meta["error"] == "jerky"
                         else spec["magnitude"])
            assert low <= meta["error_magnitude"] <= high
            assert meta["error_unit"] == spec["unit"]
        else:
            assert meta["error"] is None and meta["error_magnitude"] == 0.0


@pytest.mark.parametrize("exercise", EXERCISES)
def test_shapes_joints_and_sampling(sets, exercise):
    nominal = EXERCISE_SPECS[exercise]["duration_s"]
    for d in sets[exercise]:
        assert d.joint_names == JOINT_NAMES
        assert d.q.shape == (d.n_samples, 4)
        assert d.signals["trunk_tilt"].shape == (d.n_samples,)
        assert d.t[0] == 0.0
        np.testing.assert_allclose(np.diff(d.t), 1.0 / 300.0, rtol=1e-9)
        # cropped near rest: 70-100 % of the nominal duration, up to 1.8x with a hesitation
        longest = 1.8 if d.metadata.get("jerky_kind") == "hesitation" else 1.15
        assert 0.7 * nominal < d.duration < longest * nominal, d.name


@pytest.mark.parametrize("exercise", EXERCISES)
def test_angles_are_plausible_radians_away_from_the_singularity(sets, exercise):
    for d in sets[exercise]:
        assert np.all(np.isfinite(d.q)) and np.all(np.abs(d.q) < np.pi)
        assert np.max(np.abs(d.q[:, 1])) < np.pi / 2 - 0.15, d.name
        assert np.all((d.signals["trunk_tilt"] > 0.0) & (d.signals["trunk_tilt"] < 0.6)), d.name


@pytest.mark.parametrize("exercise", EXERCISES)
def test_trunk_tilt_baseline_is_small_and_personal(sets, exercise):
    demos = sets[exercise]
    starts = np.array([d.signals["trunk_tilt"][:EDGE].mean() for d in demos])
    assert np.all((starts > 0.005) & (starts < 0.075))  # baseline 0.02-0.06 plus sway
    therapist = [d.metadata["trunk_tilt_baseline"] for d in _select(demos, "therapist")]
    assert np.ptp(therapist) < 0.01  # one person
    patients = [d.metadata["trunk_tilt_baseline"] for d in _select(demos, "correct")]
    assert np.ptp(patients) > 0.01  # many people


# ---------------------------------------------------------------- human-like variation
@pytest.mark.parametrize("exercise", EXERCISES)
def test_speed_is_one_smooth_bell_and_the_phase_goes_forward(sets, exercise):
    demos = sets[exercise]
    axis = _first_axis(demos)
    for d in _select(demos, "therapist") + _select(demos, "correct"):
        speed = d.qd @ axis
        peaks, _ = find_peaks(speed, prominence=PROMINENCE * speed.max())
        assert len(peaks) == 1, d.name
        assert 0.3 < d.t[peaks[0]] / d.duration < 0.65  # bell-shaped, peak near the middle
        # near rest at both ends: the first and last 5 % of the time cover under 3 % of the range
        x, few = d.q @ axis, d.n_samples // 20
        assert abs(x[few] - x[0]) < 0.03 * np.ptp(x) and abs(x[-1] - x[-1 - few]) < 0.03 * np.ptp(x)
    for d in demos:
        assert np.mean(d.qd @ axis <= 0.0) < 0.07, d.name  # only near rest at the ends


@pytest.mark.parametrize("exercise", EXERCISES)
def test_peak_phase_speed_exceeds_the_reference_velocity_limit(sets, exercise):
    demos = sets[exercise]
    axis = _first_axis(demos)
    peaks = [float(np.max(d.qd @ axis)) for d in _select(demos, "therapist")]
    assert min(peaks) > math.sqrt(2.0), peaks
    assert max(peaks) < 3.5, peaks


@pytest.mark.parametrize("exercise", EXERCISES)
def test_correct_patients_vary_more_than_the_therapist(sets, exercise):
    demos = sets[exercise]
    axis = _first_axis(demos)
    therapist = _select(demos, "therapist")
    paths = [_path(d, axis) for d in therapist]

    def rms_deg(path, reference):
        return float(np.sqrt(np.mean((path - reference) ** 2)) / DEG)

    # leave-one-out for the therapist, so that no demonstration is compared with itself
    spread_therapist = np.mean([
        rms_deg(paths[i], np.mean([p for j, p in enumerate(paths) if j != i], axis=0)) for i in range(3)
    ])
    reference = np.mean(paths, axis=0)
    spread_correct = np.mean([rms_deg(_path(d, axis), reference) for d in _select(demos, "correct")])
    assert 0.2 < spread_therapist < spread_correct < 5.0
    durations = [d.duration for d in _select(demos, "correct")]
    assert 0.02 < np.std(durations) / np.mean(durations) < 0.1


# ------------------------------------------------------------------------------ errors
@pytest.mark.parametrize("exercise", EXERCISES)
def test_reduced_range_shows_in_the_range_of_the_main_motion(sets, exercise):
    demos = sets[exercise]
    axis = _first_axis(demos)
    reference = _therapist_mean(demos, lambda d: np.ptp(d.q @ axis))
    for d in _select(demos, "erroneous", "reduced_range"):
        shortfall = 1.0 - np.ptp(d.q @ axis) / reference
        assert 0.15 <= shortfall <= 0.35, (d.name, shortfall)
    for d in _select(demos, "correct"):
        assert 1.0 - np.ptp(d.q @ axis) / reference < 0.12, d.name


@pytest.mark.parametrize("exercise", EXERCISES)
def test_trunk_lean_shows_in_the_trunk_tilt(sets, exercise):
    demos = sets[exercise]
    for d in _select(demos, "erroneous", "trunk_lean"):
        assert 10.0 <= _tilt_change(d) / DEG <= 25.0, d.name
    for d in _select(demos, "therapist") + _select(demos, "correct"):
        assert abs(_tilt_change(d)) / DEG < 5.0, d.name


@pytest.mark.parametrize("exercise", EXERCISES)
def test_path_drift_moves_the_joint_that_should_stay(sets, exercise):
    demos = sets[exercise]
    name, sign = EXERCISE_SPECS[exercise]["drift"]
    j = JOINT_NAMES.index(name)
    reference = _therapist_mean(demos, lambda d: _end(d)[j] - _start(d)[j])
    # progress measured along the main joint, which the drift leaves alone
    axis = np.eye(4)[JOINT_NAMES.index(EXERCISE_SPECS[exercise]["main_joint"])]
    path = _therapist_mean(demos, lambda d: _path(d, axis))
    for d in _select(demos, "erroneous", "path_drift"):
        drift = sign * (_end(d)[j] - _start(d)[j] - reference) / DEG
        assert 10.0 <= drift <= 20.0, (d.name, drift)
        assert d.metadata["error_joints"] == [name]
        # growing along the movement: most of it comes after the first third
        deviation = sign * ((_path(d, axis) - _path(d, axis)[0]) - (path - path[0]))[:, j] / DEG
        third = len(deviation) // 3
        assert deviation[:third].mean() < min(0.4 * drift, deviation[-third:].mean()), d.name
    for d in _select(demos, "correct"):
        assert abs(_end(d)[j] - _start(d)[j] - reference) / DEG < 6.0, d.name


@pytest.mark.parametrize("exercise", EXERCISES)
def test_bent_elbow_shows_in_the_elbow(sets, exercise):
    demos = sets[exercise]
    reference = _therapist_mean(demos, _end)[3]
    for d in _select(demos, "erroneous", "bent_elbow"):
        assert 20.0 <= (_end(d)[3] - reference) / DEG <= 40.0, d.name
    for d in _select(demos, "correct"):
        assert abs(_end(d)[3] - reference) / DEG < 12.0, d.name


@pytest.mark.parametrize("exercise", EXERCISES)
def test_wrong_start_shows_in_the_start_posture_and_converges(sets, exercise):
    demos = sets[exercise]
    start, end = _therapist_mean(demos, _start), _therapist_mean(demos, _end)
    for d in _select(demos, "erroneous", "wrong_start"):
        offset = np.abs(_start(d) - start) / DEG
        assert 10.0 <= offset.max() <= 20.0, (d.name, offset)
        assert JOINT_NAMES[int(np.argmax(offset))] in d.metadata["error_joints"]
        injected = [JOINT_NAMES.index(name) for name in d.metadata["error_joints"]]
        assert np.all(np.abs(_end(d) - end)[injected] / DEG < 10.0), d.name  # converged
    assert [len(d.metadata["error_joints"]) for d in _select(demos, "erroneous", "wrong_start")] == [1, 1, 2]
    for d in _select(demos, "correct"):
        assert np.all(np.abs(_start(d) - start) / DEG < 5.0), d.name


@pytest.mark.parametrize("exercise", EXERCISES)
def test_jerky_changes_the_speed_profile_not_the_path(sets, exercise):
    demos = sets[exercise]
    axis = _first_axis(demos)
    reference = np.mean([_path(d, axis) for d in _select(demos, "therapist")], axis=0)
    for d in _select(demos, "erroneous", "jerky"):
        speed = d.qd @ axis
        peaks, _ = find_peaks(speed, prominence=PROMINENCE * speed.max())
        assert len(peaks) >= 2, d.name
        assert np.sqrt(np.mean((_path(d, axis) - reference) ** 2)) / DEG < 5.0, d.name
    kinds = [d.metadata["jerky_kind"] for d in _select(demos, "erroneous", "jerky")]
    assert kinds == ["hesitation", "oscillation", "hesitation"]


# ------------------------------------------------------------------- determinism, speed
def test_same_seed_same_arrays_other_seed_other_arrays():
    first, again, other = generate("lateral_raise", 0), generate("lateral_raise", 0), generate("lateral_raise", 1)
    for a, b, c in zip(first, again, other, strict=True):
        assert a.name == b.name == c.name
        np.testing.assert_array_equal(a.q, b.q)
        np.testing.assert_array_equal(a.signals["trunk_tilt"], b.signals["trunk_tilt"])
        assert a.q.shape != c.q.shape or not np.array_equal(a.q, c.q)


def test_selecting_roles_and_errors_keeps_the_other_demonstrations():
    full = {d.name: d for d in generate("scaption", 3)}
    chosen = SyntheticDataset(exercise="scaption", seed=3, roles=("therapist", "erroneous"),
                              errors=["jerky"]).load()
    assert [d.name for d in chosen] == [f"scaption/therapist_{i:02d}" for i in (1, 2, 3)] + [
        f"scaption/erroneous_jerky_{i:02d}" for i in (1, 2, 3)]
    for d in chosen:
        np.testing.assert_array_equal(d.q, full[d.name].q)


def test_all_exercises_and_another_sample_rate():
    every = SyntheticDataset(exercise="all").load()
    assert [d.metadata["exercise"] for d in every[::31]] == list(EXERCISES) and len(every) == 124
    slow = generate("forward_raise", 0, sample_rate=100.0)
    np.testing.assert_allclose(np.diff(slow[0].t), 0.01)
    assert abs(slow[0].duration - generate("forward_raise", 0)[0].duration) < 0.02


def test_generating_all_four_exercises_takes_under_a_second():
    elapsed = []
    for _ in range(2):
        begin = time.perf_counter()
        generate("all", seed=5)
        elapsed.append(time.perf_counter() - begin)
    assert min(elapsed) < 1.0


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
    ],
)
def test_invalid_options_raise_config_error(options, match):
    with pytest.raises(psmkit.ConfigError, match=match):
        SyntheticDataset(**options)


def test_generate_validates_too():
    with pytest.raises(psmkit.ConfigError, match="valid: shoulder_press"):
        generate("squat")


def test_settings_record_the_options():
    source = SyntheticDataset(exercise="forward_raise", seed=4, roles="therapist")
    assert source.settings() == {
        "name": "synthetic", "exercise": "forward_raise", "seed": 4, "roles": ["therapist"],
        "errors": list(ERROR_TYPES), "sample_rate": 300.0,
    }


def test_found_through_the_registry_and_load_dataset():
    registry = psmkit.load_registry(autoload=False)
    assert registry.get("dataset", "synthetic") is SyntheticDataset
    assert registry.registration("dataset", "synthetic").builtin
    demos = psmkit.load_dataset("synthetic", registry=registry, exercise="shoulder_press")
    assert len(demos) == 31 and demos[0].name == "shoulder_press/therapist_01"
    assert len(psmkit.training_set(demos)) == 3


def test_config_file_names_the_plugin_with_its_defaults():
    config = yaml.safe_load(files("psmkit_conf").joinpath("dataset/synthetic.yaml").read_text())
    assert config == {"name": "synthetic", "exercise": "lateral_raise", "seed": 0}
    options = {k: v for k, v in config.items() if k != "name"}
    assert SyntheticDataset(**options).settings() == SyntheticDataset().settings()
