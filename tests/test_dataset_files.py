"""The ``files`` dataset: CSV and NPZ demonstrations in a directory."""

from __future__ import annotations

import json
from importlib.resources import files
from pathlib import Path

import numpy as np
import pytest
import yaml

import psmkit
from psmkit.errors import ConfigError, DatasetError, LooksLikeDegreesError, NonIncreasingTimeError
from psmkit.preprocessing import (
    ColumnCountError,
    MissingColumnError,
    NonNumericCellError,
    RecordingFormatError,
    UnreadableFileError,
)
from psmkit_plugins.dataset_files import FilesDataset, read_demonstration_file, write_csv, write_npz

JOINTS = ("shoulder_abduction", "shoulder_flexion", "shoulder_int_rotation", "elbow_flexion")


def trajectory(
    n: int = 50, scale: float = 1.0, seed: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 50.0
    q = scale * np.column_stack([np.sin(t + k) + 0.01 * rng.normal(size=n) for k in range(4)])
    tilt = 0.05 * t
    return t, q, tilt


@pytest.fixture
def folder(tmp_path: Path) -> Path:
    t, q, tilt = trajectory()
    write_csv(
        tmp_path / "therapist" / "rep01.csv", {"t": t, **dict(zip(JOINTS, q.T)), "trunk_tilt": tilt}
    )
    t, q, tilt = trajectory(seed=1)
    write_npz(tmp_path / "correct" / "rep02.npz", t, q, trunk_tilt=tilt)
    t, q, tilt = trajectory(seed=2)
    write_csv(
        tmp_path / "erroneous" / "rep03.csv", {**dict(zip(JOINTS, q.T)), "t": t, "trunk_tilt": tilt}
    )
    return tmp_path


def test_happy_path_labels_from_folders(folder):
    dataset = FilesDataset(path=str(folder), signals=["trunk_tilt"])
    demos = dataset.load()
    assert [(d.name, d.label) for d in demos] == [
        ("correct/rep02", "correct"),
        ("erroneous/rep03", "erroneous"),
        ("therapist/rep01", "therapist"),
    ]
    assert dataset.dropped == []
    t, q, tilt = trajectory()
    therapist = demos[2]
    assert therapist.joint_names == JOINTS
    np.testing.assert_allclose(therapist.t, t)
    np.testing.assert_allclose(therapist.q, q, rtol=1e-9)
    np.testing.assert_allclose(therapist.signals["trunk_tilt"], tilt, atol=1e-12)
    assert therapist.metadata["source_file"] == "therapist/rep01.csv"
    assert demos[1].joint_names == JOINTS  # column order of the joints, wherever t stands
    assert dataset.settings() == {
        "name": "files",
        "path": str(folder),
        "units": "rad",
        "sample_rate": None,
        "signals": ["trunk_tilt"],
        "strict": False,
    }
    json.dumps(dataset.settings())


def test_manifest_labels_and_unlisted_files(folder):
    (folder / "manifest.csv").write_text(
        "file,label\ntherapist/rep01.csv,therapist\ncorrect/rep02.npz,erroneous\ngone.csv,correct\n"
    )
    dataset = FilesDataset(path=str(folder), signals=["trunk_tilt"])
    demos = dataset.load()
    assert [(d.name, d.label) for d in demos] == [
        ("correct/rep02", "erroneous"),
        ("therapist/rep01", "therapist"),
    ]
    assert {d.name: d.reason for d in dataset.dropped} == {
        "erroneous/rep03": "not listed in manifest.csv",
        "gone.csv": "listed in manifest.csv but not found (or not a .csv/.npz file)",
    }


def test_manifest_subjects_reach_the_metadata(folder):
    (folder / "manifest.csv").write_text(
        "file,label,subject\ntherapist/rep01.csv,therapist,ann\ncorrect/rep02.npz,correct,ben\n"
        "erroneous/rep03.csv,erroneous,\n"
    )
    demos = FilesDataset(path=str(folder), signals=["trunk_tilt"]).load()
    subjects = {d.name: d.metadata.get("subject") for d in demos}
    # an empty cell: who performed it is unknown, and the key is left out
    assert subjects == {"therapist/rep01": "ann", "correct/rep02": "ben", "erroneous/rep03": None}
    assert "subject" not in demos[1].metadata


def test_degrees_and_declared_sample_rate(tmp_path):
    _, q, tilt = trajectory()
    write_csv(
        tmp_path / "a.csv", {**dict(zip(JOINTS, np.rad2deg(q).T)), "trunk_tilt": np.rad2deg(tilt)}
    )
    write_npz(tmp_path / "b.npz", None, np.rad2deg(q), trunk_tilt=np.rad2deg(tilt))
    demos = FilesDataset(
        path=str(tmp_path), units="deg", sample_rate=200.0, signals=["trunk_tilt"]
    ).load()
    for demo in demos:
        assert demo.label == "unlabelled"
        np.testing.assert_allclose(demo.q, q, rtol=1e-8)
        np.testing.assert_allclose(demo.signals["trunk_tilt"], tilt, atol=1e-10)
        assert demo.t[1] == pytest.approx(1 / 200.0)


def test_wrong_column_count(tmp_path):
    path = tmp_path / "bad.csv"
    path.write_text("t,a,b\n0,1,2\n0.1,1\n")
    with pytest.raises(ColumnCountError, match=r"bad\.csv: line 3 has 2 columns, expected 3"):
        read_demonstration_file(path)
    write_npz(tmp_path / "shape.npz", np.arange(20.0), np.zeros((20, 3)))
    with pytest.raises(
        ColumnCountError, match=r"shape\.npz: q has shape \(20, 3\) but there are 4 joint names"
    ):
        read_demonstration_file(tmp_path / "shape.npz")


def test_non_numeric_cells(tmp_path):
    path = tmp_path / "text.csv"
    path.write_text("t,a\n0,1\n0.1,oops\n")
    with pytest.raises(
        NonNumericCellError, match=r"text\.csv: line 3, column 2 holds 'oops', not a number"
    ):
        read_demonstration_file(path)
    headerless = tmp_path / "numbers.csv"
    headerless.write_text("0,1\n0.1,2\n")
    with pytest.raises(
        RecordingFormatError, match=r"numbers\.csv: the first row .* needs a header row"
    ):
        read_demonstration_file(headerless)


def test_unreadable_files(tmp_path):
    garbage = tmp_path / "broken.npz"
    garbage.write_bytes(b"\x00\x01 not a zip archive")
    with pytest.raises(UnreadableFileError, match=r"broken\.npz: not a readable NPZ archive"):
        read_demonstration_file(garbage)
    pickled = tmp_path / "objects.npz"
    np.savez(pickled, q=np.zeros((20, 1)), joint_names=np.array([{"a": 1}], dtype=object))
    with pytest.raises(UnreadableFileError, match=r"objects\.npz: member .joint_names\.npy. holds Python objects"):
        read_demonstration_file(pickled)
    binary = tmp_path / "binary.csv"
    binary.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(UnreadableFileError, match=r"binary\.csv: cannot be read as UTF-8 text"):
        read_demonstration_file(binary)
    with pytest.raises(UnreadableFileError, match=r"missing\.csv: cannot be read"):
        read_demonstration_file(tmp_path / "missing.csv")
    with pytest.raises(UnreadableFileError, match=r"unknown file type '\.txt'"):
        read_demonstration_file(tmp_path / "x.txt")


def test_missing_columns(tmp_path):
    _, q, _ = trajectory()
    write_csv(tmp_path / "no_time.csv", dict(zip(JOINTS, q.T)))
    with pytest.raises(
        MissingColumnError,
        match=r"no_time\.csv: no time column 't'; add one or declare the option sample_rate",
    ):
        read_demonstration_file(tmp_path / "no_time.csv")
    with pytest.raises(
        MissingColumnError, match=r"declared signal column\(s\) \['trunk_tilt'\] not in the header"
    ):
        read_demonstration_file(tmp_path / "no_time.csv", sample_rate=50.0, signals=["trunk_tilt"])
    write_npz(tmp_path / "no_names.npz", None, q, names=JOINTS)
    with pytest.raises(MissingColumnError, match=r"arrays \['trunk_tilt'\] are missing"):
        read_demonstration_file(tmp_path / "no_names.npz", sample_rate=50.0, signals=["trunk_tilt"])


def test_contents_a_demonstration_refuses(tmp_path):
    t, q, _ = trajectory()
    write_csv(tmp_path / "degrees.csv", {"t": t, **dict(zip(JOINTS, np.rad2deg(q).T))})
    with pytest.raises(LooksLikeDegreesError, match=r"degrees\.csv: .*look like degrees"):
        read_demonstration_file(tmp_path / "degrees.csv")
    write_csv(tmp_path / "time.csv", {"t": t[::-1], **dict(zip(JOINTS, q.T))})
    with pytest.raises(NonIncreasingTimeError, match=r"time\.csv: .*does not strictly increase"):
        read_demonstration_file(tmp_path / "time.csv")


def test_partial_dataset_keeps_the_valid_files(folder):
    (folder / "correct" / "broken.csv").write_text("t,a\n0,1\n0.1\n")
    t, q, tilt = trajectory()
    write_csv(
        folder / "correct" / "three.csv",
        {"t": t, **dict(zip(JOINTS[:3], q[:, :3].T)), "trunk_tilt": tilt},
    )
    dataset = FilesDataset(path=str(folder), signals=["trunk_tilt"])
    demos = dataset.load()
    assert len(demos) == 3
    reasons = {d.name: d.reason for d in dataset.dropped}
    assert set(reasons) == {"correct/broken", "correct/three"}
    assert "broken.csv: line 3 has 1 columns, expected 2" in reasons["correct/broken"]
    assert reasons["correct/three"].startswith(
        "joints ('shoulder_abduction', 'shoulder_flexion', 'shoulder_int_rotation') differ"
    )
    with pytest.raises(ColumnCountError, match="broken.csv"):
        FilesDataset(path=str(folder), signals=["trunk_tilt"], strict=True).load()


def test_empty_results_raise(tmp_path):
    with pytest.raises(
        DatasetError, match=r"yielded no demonstrations \(no \.csv or \.npz files found\)"
    ):
        FilesDataset(path=str(tmp_path)).load()
    (tmp_path / "bad.csv").write_text("t,a\n0,x\n")
    with pytest.raises(
        DatasetError, match=r"yielded no demonstrations \(1 dropped: bad: bad\.csv: line 2"
    ):
        FilesDataset(path=str(tmp_path)).load()
    with pytest.raises(DatasetError, match="does not exist or is not a directory"):
        FilesDataset(path=str(tmp_path / "nowhere")).load()


def test_refused_options(tmp_path):
    with pytest.raises(ConfigError, match="units must be one of"):
        FilesDataset(path=str(tmp_path), units="grad")
    with pytest.raises(ConfigError, match="sample_rate must be positive"):
        FilesDataset(path=str(tmp_path), sample_rate=0.0)
    with pytest.raises(ConfigError, match="'t' is the time column"):
        FilesDataset(path=str(tmp_path), signals=["t"])


def test_config_file_and_api(folder):
    config = yaml.safe_load(files("psmkit_conf").joinpath("dataset", "files.yaml").read_text())
    assert config.pop("name") == "files" and config["path"] == "???"
    config.update(path=str(folder), signals=["trunk_tilt"])
    registry = psmkit.load_registry(autoload=False)
    demos = psmkit.load_dataset("files", registry=registry, **config)
    assert len(demos) == 3
