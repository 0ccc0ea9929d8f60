"""The ``uiprmd`` dataset on fixture files written in the UI-PRMD Vicon Positions format.

The fixtures come from a synthetic arm with known angles
(:func:`psmkit.kinematics.markers_from_angles`): gzip text, 117 columns,
millimetres, the Plug-in Gait marker order, occluded markers as (0, 0, 0).
"""

from __future__ import annotations

import gzip
import json
from importlib.resources import files
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

import psmkit
from psmkit.errors import ConfigError, DatasetError
from psmkit.kinematics import ARM_JOINTS, markers_from_angles, mirror_markers
from psmkit.preprocessing import (
    ColumnCountError,
    NonNumericCellError,
    UnfillableGapError,
    UnreadableFileError,
)
from psmkit_plugins.dataset_uiprmd import (
    UiprmdDataset,
    episode_path,
    read_positions,
    write_positions,
)

RATE = 100.0
ONSET, RISE = 50, 100  # rest 0.5 s, raise 1 s, hold, lower, rest


def raise_profile(low: float, high: float, repetitions: int = 1) -> np.ndarray:
    """Rest, raise, hold, lower, rest (repeated); the raise ends at sample ONSET + RISE - 1."""
    ramp = 0.5 * (1 - np.cos(np.linspace(0, np.pi, RISE)))
    one = np.concatenate([np.zeros(ONSET), ramp, np.ones(20), ramp[::-1], np.zeros(40)])
    return low + (high - low) * np.tile(one, repetitions)


def lateral_raise(high: float = 2.2, repetitions: int = 1) -> np.ndarray:
    elevation = raise_profile(0.2, high, repetitions)
    n = elevation.size
    return np.column_stack([elevation, np.full(n, 0.05), np.full(n, 0.3), np.full(n, 0.4)])


def humeral_rotation(start: float, end: float) -> np.ndarray:
    rotation = raise_profile(start, end)
    n = rotation.size
    return np.column_stack([np.full(n, 1.5), np.full(n, -0.05), rotation, np.full(n, 1.5)])


def recording(
    q: np.ndarray, side: str = "right", lean_deg: float = 0.0, seed: int = 0
) -> dict[str, np.ndarray]:
    progress = (q[:, 0] - q[:, 0].min()) / max(np.ptp(q[:, 0]), 1e-9)
    lean = Rotation.from_euler("x", (lean_deg * progress)[:, None], degrees=True).as_matrix()
    markers = markers_from_angles(
        q, side=side, body_rotation=lean, body_position=(300.0e-3, 50e-3, 0.9), scale=1000.0
    )
    rng = np.random.default_rng(seed)
    return {
        role: values + rng.normal(scale=0.3, size=values.shape) for role, values in markers.items()
    }


TRUTH: dict[str, np.ndarray] = {}


@pytest.fixture(scope="module")
def root(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("uiprmd")
    # Subject 1, right arm.
    TRUTH["m07_s01_e01"] = q = lateral_raise()
    write_positions(episode_path(root, "m07", 1, 1), recording(q))
    TRUTH["m07_s01_e02"] = q = lateral_raise(2.1)
    markers = recording(q, seed=2)
    markers["RELB"][90:96] = 0.0  # short arm gap, mid-rise
    write_positions(episode_path(root, "m07", 1, 2), markers)
    TRUTH["m07_s01_e03"] = q = lateral_raise(2.0)
    markers = recording(q, seed=3)
    markers["STRN"][:] = 0.0  # trunk marker occluded for the whole episode
    write_positions(episode_path(root, "m07", 1, 3), markers)
    TRUTH["m07_s01_e04"] = q = lateral_raise(2.15)
    markers = recording(q, seed=4)
    markers["CLAV"][60:160] = 0.0  # trunk marker occluded for 1 s
    write_positions(episode_path(root, "m07", 1, 4), markers)
    TRUTH["m07_s01_e01_inc"] = q = lateral_raise(1.2)
    write_positions(episode_path(root, "m07", 1, 1, False), recording(q, lean_deg=15.0, seed=5))
    markers = recording(lateral_raise(), seed=6)
    markers["RWRA"][80:120] = 0.0  # 0.4 s: unfillable
    write_positions(episode_path(root, "m07", 1, 2, False), markers)
    # Subject 2 moves the left arm: a mirror image of subject 1's first episode.
    TRUTH["m07_s02_e01"] = TRUTH["m07_s01_e01"]
    write_positions(
        episode_path(root, "m07", 2, 1), mirror_markers(recording(TRUTH["m07_s01_e01"]))
    )
    TRUTH["m07_s02_e02"] = q = lateral_raise(2.0, repetitions=2)
    write_positions(episode_path(root, "m07", 2, 2), recording(q, side="left", seed=7))
    single = {role: values[:1] for role, values in recording(lateral_raise()).items()}
    write_positions(episode_path(root, "m07", 2, 1, False), single)
    # m09: humeral rotation started from either end.
    TRUTH["m09_s01_e01"] = q = humeral_rotation(-1.3, 0.3)
    write_positions(episode_path(root, "m09", 1, 1), recording(q, seed=8))
    TRUTH["m09_s01_e02"] = q = humeral_rotation(0.3, -1.3)
    write_positions(episode_path(root, "m09", 1, 2), recording(q, seed=9))
    # An m01 file that m07 must ignore.
    write_positions(episode_path(root, "m01", 1, 1), recording(lateral_raise()))
    return root


@pytest.fixture(scope="module")
def m07(root):
    dataset = UiprmdDataset(root=str(root), movement="m07", therapist_subject=1, therapist_count=2)
    return dataset, {d.name: d for d in dataset.load()}


def test_kept_episodes_and_labels(m07):
    dataset, demos = m07
    assert list(demos) == [
        "m07_s01_e01",
        "m07_s01_e02",
        "m07_s01_e03",
        "m07_s01_e04",
        "m07_s01_e01_inc",
        "m07_s02_e01",
        "m07_s02_e02",
    ]
    labels = {name: d.label for name, d in demos.items()}
    assert labels["m07_s01_e01"] == labels["m07_s01_e02"] == "therapist"
    assert labels["m07_s01_e03"] == labels["m07_s02_e01"] == "correct"
    assert labels["m07_s01_e01_inc"] == "erroneous"
    for demo in demos.values():
        assert demo.joint_names == ARM_JOINTS
        assert set(demo.signals) == {"trunk_tilt", "trunk_lean_sagittal", "trunk_lean_frontal"}


def test_nothing_is_dropped_silently(m07):
    dataset, _ = m07
    reasons = {d.name: d.reason for d in dataset.dropped}
    assert set(reasons) == {"m07_s01_e02_inc", "m07_s02_e01_inc"}
    assert "marker RWRA is occluded for 40 frames (80-119)" in reasons["m07_s01_e02_inc"]
    assert reasons["m07_s02_e01_inc"].startswith("1 frame(s), fewer than the 20")


def test_angles_and_crop_match_the_synthetic_arm(m07):
    _, demos = m07
    for name in ("m07_s01_e01", "m07_s01_e02", "m07_s01_e04", "m07_s01_e01_inc"):
        demo = demos[name]
        start, stop = demo.metadata["crop_start"], demo.metadata["crop_stop"]
        assert abs(start - ONSET) <= 4, name
        assert abs(stop - 1 - (ONSET + RISE - 1)) <= 4, name
        truth = TRUTH[name][start:stop]
        if name == "m07_s01_e02":  # the elbow was interpolated over frames 90-95 at full speed
            gap = slice(90 - start, 96 - start)
            np.testing.assert_allclose(demo.q[gap], truth[gap], atol=0.05)
            demo_q, truth = np.delete(demo.q, gap, axis=0), np.delete(truth, gap, axis=0)
        else:
            demo_q = demo.q
        np.testing.assert_allclose(demo_q, truth, atol=0.02, err_msg=name)
        assert demo.t[0] == 0.0 and demo.t[1] == pytest.approx(0.01)
    hanging = demos["m07_s01_e01"].q[0]
    assert hanging[0] == pytest.approx(0.2, abs=0.02)


def test_metadata(m07):
    _, demos = m07
    meta = demos["m07_s01_e02"].metadata
    assert meta["subject"] == 1 and meta["episode"] == 2 and meta["correct"] is True
    assert meta["side"] == "right"
    assert meta["source_file"] == "Segmented Movements/Vicon/Positions/m07_s01_e02_positions.txt.gz"
    assert meta["therapist"] is True
    assert meta["repetitions"] == 1 and "note" not in meta
    steps = {step["step"]: step for step in meta["preprocessing"]}
    assert steps["fill_gaps"]["arm_interpolated"] == {"RELB": 6}
    json.dumps(meta)


def test_trunk_markers_are_filled_as_a_rigid_body(m07):
    _, demos = m07
    whole = demos["m07_s01_e03"]
    fill = whole.metadata["preprocessing"][1]
    assert fill["trunk_occluded_frames"]["STRN"] == whole.metadata["frames"]
    assert fill["trunk_template"] == "given"  # from the subject's other episodes
    start, stop = whole.metadata["crop_start"], whole.metadata["crop_stop"]
    np.testing.assert_allclose(whole.q, TRUTH["m07_s01_e03"][start:stop], atol=0.02)
    np.testing.assert_allclose(whole.signals["trunk_tilt"], 0.0, atol=0.01)
    part = demos["m07_s01_e04"].metadata["preprocessing"][1]
    assert part["trunk_template"] == "own" and part["trunk_rigid_frames"] == 100


def test_trunk_lean_shows_in_the_tilt_signal(m07):
    _, demos = m07
    tilt = demos["m07_s01_e01_inc"].signals["trunk_tilt"]
    assert tilt[0] == pytest.approx(0.0, abs=0.01)
    assert tilt[-1] == pytest.approx(np.deg2rad(15.0), abs=0.01)


def test_left_arm_is_detected_and_mirrored(m07):
    _, demos = m07
    left, right = demos["m07_s02_e01"], demos["m07_s01_e01"]
    assert left.metadata["side"] == "left"
    assert left.metadata["crop_start"] == right.metadata["crop_start"]
    np.testing.assert_allclose(left.q, right.q, atol=0.01)


def test_first_of_several_repetitions(m07):
    _, demos = m07
    demo = demos["m07_s02_e02"]
    assert demo.metadata["repetitions"] == 2
    assert demo.metadata["note"] == "2 repetitions found; the first was taken"
    assert abs(demo.metadata["crop_stop"] - 1 - (ONSET + RISE - 1)) <= 4


def test_settings_record_the_resolved_options(m07):
    dataset, _ = m07
    settings = dataset.settings()
    assert settings["name"] == "uiprmd"
    assert settings["subjects"] == [1, 2]
    assert settings["episodes"] == [1, 2, 3, 4]
    assert settings["include"] == ["correct", "incorrect"]
    assert settings["smoothing"] == "savgol" and settings["smoothing_window_s"] == 0.1
    assert settings["min_range_deg"] == 5.0 and settings["max_gap_s"] == 0.1
    json.dumps(settings)


def test_selection_options(root):
    dataset = UiprmdDataset(
        root=str(root), movement="m07", subjects=[2, 5], episodes=[1], include="correct"
    )
    demos = dataset.load()
    assert [d.name for d in demos] == ["m07_s02_e01"]
    assert demos[0].label == "therapist"  # therapist_subject defaults to the lowest subject loaded
    assert {d.name: d.reason for d in dataset.dropped} == {
        "m07_s05": "no files of this subject were found"
    }
    assert dataset.settings()["therapist_subject"] == 2


def test_rotation_direction_comes_from_the_data(root):
    demos = {d.name: d for d in UiprmdDataset(root=str(root), movement="m09").load()}
    forward = demos["m09_s01_e01"]
    backward = demos["m09_s01_e02"]
    assert forward.metadata["motion_direction"] == 1
    assert backward.metadata["motion_direction"] == -1
    for demo in (forward, backward):
        start, stop = demo.metadata["crop_start"], demo.metadata["crop_stop"]
        assert abs(start - ONSET) <= 4 and abs(stop - 1 - (ONSET + RISE - 1)) <= 4
        np.testing.assert_allclose(demo.q, TRUTH[demo.name][start:stop], atol=0.02)


def test_refused_options(root):
    with pytest.raises(ConfigError, match=r"movement 'm01' is not supported.*m07"):
        UiprmdDataset(root=str(root), movement="m01")
    with pytest.raises(ConfigError, match="include must be 'correct', 'incorrect' or both"):
        UiprmdDataset(root=str(root), include="wrong")
    with pytest.raises(ConfigError, match="side must be 'auto', 'right' or 'left'"):
        UiprmdDataset(root=str(root), side="up")
    with pytest.raises(ConfigError, match="smoothing must be one of"):
        UiprmdDataset(root=str(root), smoothing="median")


def test_missing_root_and_empty_results(root, tmp_path):
    with pytest.raises(DatasetError, match="does not exist or is not a directory"):
        UiprmdDataset(root=str(tmp_path / "nowhere")).load()
    with pytest.raises(DatasetError, match="holds none of the folders"):
        UiprmdDataset(root=str(tmp_path)).load()
    with pytest.raises(DatasetError, match=r"yielded no demonstrations \(2 dropped"):
        UiprmdDataset(root=str(root), movement="m10", subjects=[1, 2]).load()


def test_strict_raises_the_episode_error(root):
    with pytest.raises(UnfillableGapError, match="m07_s01_e02_inc: marker RWRA is occluded"):
        UiprmdDataset(root=str(root), subjects=[1], include="incorrect", strict=True).load()


def test_malformed_files(tmp_path):
    good = recording(lateral_raise())
    write_positions(episode_path(tmp_path, "m07", 3, 1), good)
    short_row = episode_path(tmp_path, "m07", 3, 2)
    write_positions(short_row, good)
    lines = gzip.open(short_row, "rt").read().splitlines()
    lines[4] = ",".join(lines[4].split(",")[:-3])
    with gzip.open(short_row, "wt") as handle:
        handle.write("\n".join(lines))
    text_cell = episode_path(tmp_path, "m07", 3, 3)
    with gzip.open(text_cell, "wt") as handle:
        handle.write(",".join(["1.0"] * 116 + ["NaNx"]) + "\n")
    not_gzip = episode_path(tmp_path, "m07", 3, 4)
    not_gzip.write_text("1,2,3\n")

    with pytest.raises(
        ColumnCountError, match="m07_s03_e02_positions.txt.gz: line 5 has 114 columns, expected 117"
    ):
        read_positions(short_row)
    with pytest.raises(NonNumericCellError, match=r"line 1, column 117 holds 'NaNx'"):
        read_positions(text_cell)
    with pytest.raises(
        UnreadableFileError, match="m07_s03_e04_positions.txt.gz: cannot be read as gzip text"
    ):
        read_positions(not_gzip)
    assert read_positions(episode_path(tmp_path, "m07", 3, 1)).shape == (good["C7"].shape[0], 39, 3)

    dataset = UiprmdDataset(root=str(tmp_path), include="correct")
    demos = dataset.load()  # a partial dataset: the valid episode is kept
    assert [d.name for d in demos] == ["m07_s03_e01"]
    reasons = {d.name: d.reason for d in dataset.dropped}
    assert set(reasons) == {"m07_s03_e02", "m07_s03_e03", "m07_s03_e04"}
    assert "expected 117" in reasons["m07_s03_e02"]
    with pytest.raises(ColumnCountError, match="line 5 has 114 columns"):
        UiprmdDataset(root=str(tmp_path), include="correct", strict=True).load()


def test_config_file_matches_the_options():
    config = yaml.safe_load(files("psmkit_conf").joinpath("dataset", "uiprmd.yaml").read_text())
    assert config.pop("name") == "uiprmd"
    assert config["root"] == "???"
    config["root"] = "somewhere"
    dataset = UiprmdDataset(**config)
    assert dataset.settings()["movement"] == config["movement"]


def test_registered_and_loaded_through_the_api(root):
    registry = psmkit.load_registry(autoload=False)
    assert "uiprmd" in registry.names("dataset")
    with pytest.warns(UserWarning, match="dropped 2 item"):
        demos = psmkit.load_dataset("uiprmd", registry=registry, root=str(root), subjects=[1, 2])
    assert len(demos) == 7
