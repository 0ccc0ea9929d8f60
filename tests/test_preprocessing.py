"""Shared marker preprocessing: gap filling, smoothing, resampling, cropping, the pipeline."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from psmkit.errors import ConfigError, DatasetError
from psmkit.interfaces import DroppedItem
from psmkit.kinematics import markers_from_angles
from psmkit.preprocessing import (
    ColumnCountError,
    CropError,
    MarkerPreprocessing,
    MissingMarkerError,
    NonNumericCellError,
    UnfillableGapError,
    UnreadableFileError,
    concentric_phase,
    fill_by_interpolation,
    fill_rigid_body,
    gap_runs,
    labelled_files,
    main_motion,
    occluded,
    parse_numeric_table,
    process_arm_episode,
    resample,
    rigid_template,
    smooth,
)

RATE = 100.0


def raise_and_lower(rest_start=0.5, rise=1.0, hold=0.2, lower=1.0, rest_end=0.5, low=0.2, high=2.0):
    """A smooth raise-and-lower with rest at both ends; returns t, signal, onset index, peak index."""
    pieces = [
        np.full(int(rest_start * RATE), low),
        low + (high - low) * 0.5 * (1 - np.cos(np.linspace(0, np.pi, int(rise * RATE)))),
        np.full(int(hold * RATE), high),
        high - (high - low) * 0.5 * (1 - np.cos(np.linspace(0, np.pi, int(lower * RATE)))),
        np.full(int(rest_end * RATE), low),
    ]
    signal = np.concatenate(pieces)
    onset = int(rest_start * RATE)
    peak = onset + int(rise * RATE) - 1
    return np.arange(signal.size) / RATE, signal, onset, peak


# ------------------------------------------------------------------------------- reading


def test_parse_numeric_table_reads_rows():
    table = parse_numeric_table("1,2,3\n4,5,6\n\n", "a.txt", expected_columns=3)
    np.testing.assert_array_equal(table, [[1, 2, 3], [4, 5, 6]])


def test_parse_numeric_table_names_the_bad_line_and_cell():
    with pytest.raises(ColumnCountError, match=r"a\.txt: line 3 has 2 columns, expected 3"):
        parse_numeric_table("1,2,3\n4,5,6\n7,8\n", "a.txt")
    with pytest.raises(ColumnCountError, match="line 1 has 3 columns, expected 117"):
        parse_numeric_table("1,2,3\n", "b.txt", expected_columns=117)
    with pytest.raises(
        NonNumericCellError, match=r"c\.txt: line 12, column 2 holds 'abc', not a number"
    ):
        parse_numeric_table("1,2\n3,abc\n", "c.txt", first_line=11)
    with pytest.raises(UnreadableFileError, match="holds no numeric rows"):
        parse_numeric_table("\n\n", "d.txt")


def test_labelled_files_from_folders_and_manifest(tmp_path):
    for name in ("therapist/a.csv", "correct/b.npz", "loose.csv", "erroneous/notes.txt"):
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text("x")
    files, dropped = labelled_files(tmp_path, (".csv", ".npz"))
    assert [(f.name, f.label) for f in files] == [
        ("correct/b", "correct"),
        ("loose", "unlabelled"),
        ("therapist/a", "therapist"),
    ]
    # another file type is not read, and says so (issue 16: nothing is ignored silently)
    assert dropped == [
        DroppedItem("erroneous/notes.txt", "file type '.txt' is not read; this dataset reads .csv, .npz files")
    ]
    (tmp_path / "manifest.csv").write_text(
        "file,label\ntherapist/a.csv,erroneous\nmissing.csv,correct\n"
    )
    files, dropped = labelled_files(tmp_path, (".csv", ".npz"))
    assert [(f.name, f.label) for f in files] == [("therapist/a", "erroneous")]
    assert {d.name: d.reason for d in dropped} == {
        "correct/b": "not listed in manifest.csv",
        "loose": "not listed in manifest.csv",
        "missing.csv": "listed in manifest.csv but not found (or not a .csv/.npz file)",
        "erroneous/notes.txt": "file type '.txt' is not read; this dataset reads .csv, .npz files",
    }


def test_labelled_files_errors(tmp_path):
    with pytest.raises(DatasetError, match="does not exist or is not a directory"):
        labelled_files(tmp_path / "nowhere", (".csv",))
    (tmp_path / "manifest.csv").write_text("name,kind\n")
    with pytest.raises(DatasetError, match="must name the columns 'file' and 'label'"):
        labelled_files(tmp_path, (".csv",))


# ------------------------------------------------------------------------------- settings


def test_settings_are_validated_and_plain():
    settings = MarkerPreprocessing(smoothing_window_s=0.05, resample_hz=50.0)
    assert settings.as_dict()["smoothing_window_s"] == 0.05
    assert settings.as_dict()["resample_hz"] == 50.0
    with pytest.raises(ConfigError, match="smoothing must be one of"):
        MarkerPreprocessing(smoothing="butterworth")
    with pytest.raises(ConfigError, match="max_gap_s must be positive"):
        MarkerPreprocessing(max_gap_s=0.0)
    with pytest.raises(ConfigError, match="onset_fraction must lie strictly between 0 and 1"):
        MarkerPreprocessing(onset_fraction=1.5)
    with pytest.raises(ConfigError, match="resample_hz must be positive"):
        MarkerPreprocessing(resample_hz=-1.0)


# ------------------------------------------------------------------------------- gaps


def test_occlusion_mask_and_gap_runs():
    points = np.ones((6, 3))
    points[1] = 0.0
    points[3:5] = np.nan
    np.testing.assert_array_equal(occluded(points), [False, True, False, True, True, False])
    assert gap_runs(occluded(points)) == [(1, 2), (3, 5)]
    assert gap_runs(np.zeros(4, bool)) == []


def test_interpolation_fills_a_short_gap_accurately():
    t = np.linspace(0.0, 1.0, 101)
    truth = np.column_stack([np.sin(2 * t), np.cos(3 * t), t**2])
    missing = np.zeros(101, bool)
    missing[40:48] = True
    missing[:3] = True  # an edge gap holds the first visible value
    points = np.where(missing[:, None], 0.0, truth)
    filled, count = fill_by_interpolation(points, missing, max_gap=10, name="RELB")
    assert count == 11
    np.testing.assert_allclose(filled[40:48], truth[40:48], atol=1e-4)
    np.testing.assert_allclose(filled[:3], np.repeat(truth[3:4], 3, axis=0))


def test_interpolation_refuses_long_and_total_gaps():
    missing = np.zeros(50, bool)
    missing[10:30] = True
    with pytest.raises(
        UnfillableGapError,
        match=r"RWRA is occluded for 20 frames \(10-29\), more than the 5 frames",
    ):
        fill_by_interpolation(np.ones((50, 3)), missing, max_gap=5, name="RWRA")
    with pytest.raises(UnfillableGapError, match="occluded in all 50 frames"):
        fill_by_interpolation(np.zeros((50, 3)), np.ones(50, bool), max_gap=5, name="RWRA")


def moving_cluster(n_frames=120, seed=0):
    rng = np.random.default_rng(seed)
    shape = rng.normal(scale=0.1, size=(4, 3))
    angles = np.column_stack(
        [np.linspace(0, 40, n_frames), 10 * np.sin(np.linspace(0, 3, n_frames)), np.zeros(n_frames)]
    )
    rotation = Rotation.from_euler("zyx", angles, degrees=True).as_matrix()
    offset = np.column_stack([np.linspace(0, 0.3, n_frames), np.zeros(n_frames), np.ones(n_frames)])
    return shape, np.einsum("tij,kj->tki", rotation, shape) + offset[:, None]


def test_rigid_template_recovers_the_shape():
    shape, positions = moving_cluster()
    template = rigid_template(positions, np.zeros(positions.shape[:2], bool))
    distances = lambda s: np.linalg.norm(s[:, None] - s[None], axis=-1)  # noqa: E731
    np.testing.assert_allclose(distances(template), distances(shape), atol=1e-12)
    assert rigid_template(positions, np.ones(positions.shape[:2], bool)) is None


def test_rigid_body_fills_a_marker_hidden_for_long():
    _, truth = moving_cluster()
    missing = np.zeros(truth.shape[:2], bool)
    missing[20:100, 3] = True  # STRN hidden for 80 frames
    missing[50:53, 1] = True  # and briefly T10 too: two visible only, interpolated
    positions = np.where(missing[..., None], 0.0, truth)
    filled, info = fill_rigid_body(positions, missing, ["C7", "T10", "CLAV", "STRN"], max_gap=5)
    assert info["template"] == "own"
    assert info["rigid_frames"] == 77
    assert info["interpolated"] == {"T10": 3, "STRN": 3}
    np.testing.assert_allclose(filled[missing[:, 1] == 0], truth[missing[:, 1] == 0], atol=1e-10)
    np.testing.assert_allclose(filled, truth, atol=1e-3)


def test_rigid_body_uses_a_given_template_when_a_marker_is_never_seen():
    shape, truth = moving_cluster()
    missing = np.zeros(truth.shape[:2], bool)
    missing[:, 3] = True
    positions = np.where(missing[..., None], 0.0, truth)
    names = ["C7", "T10", "CLAV", "STRN"]
    with pytest.raises(
        UnfillableGapError, match="STRN is occluded in all 120 frames; no frame shows every marker"
    ):
        fill_rigid_body(positions, missing, names, max_gap=5)
    filled, info = fill_rigid_body(positions, missing, names, max_gap=5, template=shape)
    assert info["template"] == "given"
    np.testing.assert_allclose(filled, truth, atol=1e-10)


def test_rigid_body_refuses_a_long_gap_with_two_markers_visible():
    _, truth = moving_cluster()
    missing = np.zeros(truth.shape[:2], bool)
    missing[30:60, 2:] = True
    with pytest.raises(
        UnfillableGapError, match="fewer than 3 markers of the rigid body are visible"
    ):
        fill_rigid_body(
            np.where(missing[..., None], 0.0, truth),
            missing,
            ["C7", "T10", "CLAV", "STRN"],
            max_gap=10,
        )


# ------------------------------------------------------------------------------- filters


def test_smoothing_reduces_noise_and_keeps_the_signal():
    rng = np.random.default_rng(3)
    t = np.arange(300) / RATE
    truth = np.sin(2 * np.pi * 0.5 * t)
    noisy = truth + rng.normal(scale=0.01, size=t.size)
    smoothed = smooth(noisy, RATE, window_s=0.1, polyorder=3)
    assert np.std(smoothed - truth) < 0.5 * np.std(noisy - truth)
    np.testing.assert_allclose(smooth(truth, RATE, 0.1, 3), truth, atol=1e-4)


def test_resampling_to_a_new_rate():
    t = np.arange(201) / RATE
    values = np.column_stack([np.sin(t), t**2])
    t_new, resampled = resample(t, values, 50.0)
    assert t_new.size == 101
    np.testing.assert_allclose(np.diff(t_new), 0.02)
    np.testing.assert_allclose(resampled, np.column_stack([np.sin(t_new), t_new**2]), atol=1e-8)


# ------------------------------------------------------------------------------- cropping


def test_crop_of_a_raise_and_lower_with_rest_at_both_ends():
    _, signal, onset, peak = raise_and_lower()
    crop = concentric_phase(signal)
    assert abs(crop.start - onset) <= 3
    assert abs((crop.stop - 1) - peak) <= 3
    assert crop.repetitions == 1
    assert not crop.cut_off_start
    assert crop.amplitude == pytest.approx(1.8, abs=0.01)
    assert crop.onset_above_rest == pytest.approx(0.0, abs=1e-3)


def test_crop_takes_the_first_of_two_repetitions():
    _, first, onset, peak = raise_and_lower(high=1.6)
    _, second, _, _ = raise_and_lower(high=2.0)
    crop = concentric_phase(np.concatenate([first, second]))
    assert crop.repetitions == 2
    assert abs(crop.start - onset) <= 3
    assert abs((crop.stop - 1) - peak) <= 3


def test_crop_of_a_recording_cut_off_at_start_and_end():
    _, signal, _, peak = raise_and_lower()
    late = concentric_phase(signal[80:])
    assert late.cut_off_start and not late.cut_off_end
    assert late.start == 0 and abs(late.stop - 1 - (peak - 80)) <= 3
    assert late.onset_above_rest == pytest.approx(signal[80] - signal.min())
    truncated = concentric_phase(signal[80 : peak + 1])
    assert truncated.cut_off_start and truncated.cut_off_end
    assert truncated.onset_above_rest == 0.0


def test_crop_refuses_small_or_short_motions():
    _, signal, _, _ = raise_and_lower(low=0.2, high=0.25)
    with pytest.raises(CropError, match=r"rises 2\.9 deg .* less than min_range_deg = 5\.0"):
        concentric_phase(signal)
    _, fast, _, _ = raise_and_lower(rise=0.1, lower=0.1)
    with pytest.raises(CropError, match="has 1[0-9] samples, fewer than min_crop_samples = 20"):
        concentric_phase(fast)
    with pytest.raises(CropError, match="1 frame"):
        concentric_phase(np.zeros(1))
    _, lowering, _, _ = raise_and_lower()
    with pytest.raises(CropError, match="mostly holds a lowering"):
        concentric_phase(lowering[250:])


def test_rotation_direction_comes_from_the_data():
    _, signal, _, _ = raise_and_lower()
    q = np.zeros((signal.size, 4))
    q[:, 2] = 1.0 - signal  # external rotation first: q3 falls
    rotation, direction = main_motion(q, np.zeros(signal.size), "rotation")
    assert direction == -1
    np.testing.assert_allclose(rotation, signal - signal[0], atol=1e-12)
    with pytest.raises(ConfigError, match="motion must be one of"):
        main_motion(q, np.zeros(signal.size), "flexion")


# ------------------------------------------------------------------------------- pipeline


def lateral_raise(side="right", lean_deg=0.0):
    t, elevation, onset, peak = raise_and_lower()
    n = t.size
    q = np.column_stack([elevation, np.full(n, 0.05), np.full(n, 0.3), np.full(n, 0.4)])
    progress = (elevation - elevation.min()) / np.ptp(elevation)
    lean = Rotation.from_euler("x", (lean_deg * progress)[:, None], degrees=True).as_matrix()
    markers = markers_from_angles(q, side=side, body_rotation=lean, scale=1000.0)
    return t, q, markers, onset, peak, np.deg2rad(lean_deg * progress)


def test_pipeline_recovers_angles_tilt_and_crop():
    t, q, markers, onset, peak, tilt = lateral_raise(lean_deg=12.0)
    markers["STRN"][:] = 0.0  # trunk marker occluded throughout
    markers["RELB"][100:105] = 0.0  # short arm gap
    template = np.array(
        [[-70.0, 0.0, 450.0], [-90.0, 0.0, 150.0], [70.0, 0.0, 400.0], [90.0, 0.0, 180.0]]
    )
    episode = process_arm_episode(
        t, markers, MarkerPreprocessing(), trunk_template=template, name="raise"
    )
    start, stop = episode.metadata["crop_start"], episode.metadata["crop_stop"]
    assert abs(start - onset) <= 3 and abs(stop - 1 - peak) <= 3
    np.testing.assert_allclose(episode.q, q[start:stop], atol=2e-3)
    np.testing.assert_allclose(episode.trunk_tilt, tilt[start:stop], atol=2e-3)
    assert episode.t[0] == 0.0 and episode.side == "right"
    steps = {step["step"]: step for step in episode.metadata["preprocessing"]}
    assert list(steps) == ["detect_side", "fill_gaps", "smooth", "inverse_kinematics", "crop"]
    assert steps["fill_gaps"]["trunk_template"] == "given"
    assert steps["fill_gaps"]["arm_interpolated"] == {"RELB": 5}
    assert steps["smooth"]["window_s"] == 0.1


def test_pipeline_resamples_and_can_keep_the_whole_recording():
    t, q, markers, _, _, _ = lateral_raise(side="left")
    settings = MarkerPreprocessing(resample_hz=50.0, crop=False, smoothing="none")
    episode = process_arm_episode(t, markers, settings)
    assert episode.side == "left"
    assert episode.q.shape == ((t.size - 1) // 2 + 1, 4)
    np.testing.assert_allclose(episode.q, q[::2], atol=1e-6)


def test_pipeline_refusals():
    t, _, markers, _, _, _ = lateral_raise()
    markers["RWRA"][50:90] = 0.0
    with pytest.raises(
        UnfillableGapError, match=r"raise: marker RWRA is occluded for 40 frames \(50-89\)"
    ):
        process_arm_episode(t, markers, MarkerPreprocessing(), name="raise")
    del markers["RSHO"]
    with pytest.raises(MissingMarkerError, match=r"markers \['RSHO'\] are missing"):
        process_arm_episode(t, markers, MarkerPreprocessing(), side="right", name="raise")
    one = {role: values[:1] for role, values in markers.items()}
    with pytest.raises(CropError, match="1 frame"):
        process_arm_episode(t[:1], one, MarkerPreprocessing())
