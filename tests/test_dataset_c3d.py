"""The ``c3d`` dataset on small C3D files written with ezc3d from a synthetic arm."""

from __future__ import annotations

import json
from importlib.resources import files
from pathlib import Path

import numpy as np
import pytest
import yaml

from psmkit.errors import ConfigError, DatasetError
from psmkit.kinematics import MARKER_ROLES, markers_from_angles
from psmkit.preprocessing import MissingMarkerError, UnreadableFileError
from psmkit_plugins.dataset_c3d import C3dDataset, read_c3d_markers, write_c3d

RATE = 100.0
ONSET, RISE = 40, 100


def lateral_raise(high: float = 2.0) -> np.ndarray:
    ramp = 0.5 * (1 - np.cos(np.linspace(0, np.pi, RISE)))
    elevation = 0.2 + (high - 0.2) * np.concatenate(
        [np.zeros(ONSET), ramp, np.ones(10), ramp[::-1], np.zeros(30)]
    )
    n = elevation.size
    return np.column_stack([elevation, np.full(n, 0.1), np.full(n, 0.2), np.full(n, 0.5)])


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("c3d")
    right = markers_from_angles(lateral_raise(), scale=1000.0)
    write_c3d(root / "therapist" / "rep01.c3d", right)
    gappy = markers_from_angles(lateral_raise(1.8), scale=1000.0)
    gappy["RELB"][60:65] = np.nan
    gappy["T10"][30:80] = np.nan
    prefixed = {role: f"Jane:{role}" for role in MARKER_ROLES}
    write_c3d(root / "correct" / "rep02.c3d", gappy, labels=prefixed)
    left = markers_from_angles(lateral_raise(1.2), side="left", scale=1000.0)
    write_c3d(root / "erroneous" / "rep03.c3d", left)
    return root


@pytest.fixture(scope="module")
def loaded(folder):
    dataset = C3dDataset(path=str(folder))
    return dataset, {d.name: d for d in dataset.load()}


def test_happy_path(loaded):
    dataset, demos = loaded
    assert [(name, d.label) for name, d in demos.items()] == [
        ("correct/rep02", "correct"),
        ("erroneous/rep03", "erroneous"),
        ("therapist/rep01", "therapist"),
    ]
    assert dataset.dropped == []
    for name, high in (("therapist/rep01", 2.0), ("correct/rep02", 1.8), ("erroneous/rep03", 1.2)):
        demo = demos[name]
        start, stop = demo.metadata["crop_start"], demo.metadata["crop_stop"]
        assert abs(start - ONSET) <= 4 and abs(stop - 1 - (ONSET + RISE - 1)) <= 4
        np.testing.assert_allclose(demo.q, lateral_raise(high)[start:stop], atol=0.01, err_msg=name)
        np.testing.assert_allclose(demo.signals["trunk_tilt"], 0.0, atol=1e-3)
        assert demo.metadata["rate_hz"] == RATE and demo.metadata["units"] == "mm"
    assert demos["erroneous/rep03"].metadata["side"] == "left"
    fill = demos["correct/rep02"].metadata["preprocessing"][1]
    assert fill["arm_interpolated"] == {"RELB": 5}
    assert fill["trunk_rigid_frames"] == 50


def test_settings_are_recorded(loaded):
    dataset, _ = loaded
    settings = dataset.settings()
    assert settings["name"] == "c3d" and settings["motion"] == "elevation"
    assert settings["marker_names"]["RSHO"] == "RSHO"
    assert settings["smoothing_window_s"] == 0.1 and settings["resample_hz"] is None
    json.dumps(settings)


def test_reader_and_marker_name_mapping(tmp_path):
    markers = markers_from_angles(lateral_raise(), scale=1000.0)
    labels = {"RSHO": "R_Shoulder", "RELB": "R_Elbow"}
    path = tmp_path / "lab.c3d"
    write_c3d(path, markers, labels=labels, rate=200.0)
    t, found, info = read_c3d_markers(path, {**{r: r for r in MARKER_ROLES}, **labels})
    assert info["rate_hz"] == 200.0 and t[1] == pytest.approx(0.005)
    np.testing.assert_allclose(found["RSHO"], markers["RSHO"], rtol=1e-6)
    with pytest.raises(
        MissingMarkerError,
        match=r"lab\.c3d: markers RSHO, RELB .* Map the roles with the option marker_names",
    ):
        C3dDataset(path=str(tmp_path), strict=True).load()
    demos = C3dDataset(path=str(tmp_path), marker_names=labels).load()
    assert len(demos) == 1


def test_one_marked_arm_is_enough(tmp_path):
    markers = markers_from_angles(lateral_raise(), side="left", scale=1000.0)
    for role in ("RSHO", "RELB", "RWRA", "RWRB"):
        del markers[role]
    write_c3d(tmp_path / "left_only.c3d", markers)
    (demo,) = C3dDataset(path=str(tmp_path)).load()
    assert demo.metadata["side"] == "left"
    del markers["LWRB"]
    write_c3d(tmp_path / "left_only.c3d", markers)
    with pytest.raises(MissingMarkerError, match=r"markers LWRB \(roles \['LWRB'\]\)"):
        C3dDataset(path=str(tmp_path), strict=True).load()


def test_missing_marker_and_unreadable_file_are_dropped(folder, tmp_path):
    markers = markers_from_angles(lateral_raise(), scale=1000.0)
    write_c3d(tmp_path / "good.c3d", markers)
    del markers["CLAV"]
    write_c3d(tmp_path / "no_clav.c3d", markers)
    (tmp_path / "broken.c3d").write_bytes(b"not a c3d file" * 20)
    dataset = C3dDataset(path=str(tmp_path))
    assert [d.name for d in dataset.load()] == ["good"]
    reasons = {d.name: d.reason for d in dataset.dropped}
    assert set(reasons) == {"no_clav", "broken"}
    assert "no_clav.c3d: markers CLAV (roles ['CLAV']) are not in the file" in reasons["no_clav"]
    assert reasons["broken"].startswith("broken.c3d: not a readable C3D file")
    with pytest.raises(UnreadableFileError, match=r"broken\.c3d: not a readable C3D file"):
        read_c3d_markers(tmp_path / "broken.c3d")


def test_unfillable_gap_and_empty_folder(tmp_path):
    markers = markers_from_angles(lateral_raise(), scale=1000.0)
    markers["RWRB"][50:120] = np.nan
    write_c3d(tmp_path / "gap.c3d", markers)
    with pytest.raises(
        DatasetError, match=r"1 dropped: gap: gap\.c3d: marker RWRB is occluded for 70 frames"
    ):
        C3dDataset(path=str(tmp_path)).load()
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(DatasetError, match=r"no \.c3d files found"):
        C3dDataset(path=str(empty)).load()


def test_refused_options(tmp_path):
    with pytest.raises(ConfigError, match="c3d motion must be one of"):
        C3dDataset(path=str(tmp_path), motion="flexion")
    with pytest.raises(ConfigError, match=r"marker_names has unknown roles \['HEAD'\]"):
        C3dDataset(path=str(tmp_path), marker_names={"HEAD": "LFHD"})
    with pytest.raises(ConfigError, match="vertical_axis must be one of"):
        C3dDataset(path=str(tmp_path), vertical_axis="up")


def test_config_file_matches_the_options(folder):
    config = yaml.safe_load(files("psmkit_conf").joinpath("dataset", "c3d.yaml").read_text())
    assert config.pop("name") == "c3d" and config["path"] == "???"
    config["path"] = str(folder)
    assert len(C3dDataset(**config).load()) == 3
