"""Bad demonstration inputs of issue 16: each gives a specific psmkit error, none is kept silently.

The ``files`` dataset's NPZ reading (members read lazily with their headers
checked), the values a ``Demonstration`` refuses (complex or boolean arrays,
no joints, a string of joint names, time in milliseconds) and the unit check
of arm-convention joints.
"""

from __future__ import annotations

import io
import tracemalloc
import zipfile
from pathlib import Path

import numpy as np
import pytest

import psmkit
from psmkit.errors import (
    DimensionMismatchError,
    LooksLikeDegreesError,
    LooksLikeMillisecondsError,
    NonNumericCellError,
    NonNumericValuesError,
    UnreadableFileError,
)
from psmkit_plugins.dataset_files import FilesDataset, read_demonstration_file

JOINTS = ("shoulder_abduction", "shoulder_flexion", "shoulder_int_rotation", "elbow_flexion")


def motion(n: int = 60) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(n) / 50.0
    q = np.column_stack([0.2 + 1.2 * t / t[-1], 0.1 + 0 * t, 0.3 + 0 * t, 0.4 + 0.2 * t])
    return t, q


def npy_bytes(array: np.ndarray | None = None, header: dict | None = None, data: bytes = b"") -> bytes:
    """A .npy member; with ``header`` its declared shape and dtype may lie about ``data``."""
    buffer = io.BytesIO()
    if header is None:
        np.lib.format.write_array(buffer, array, allow_pickle=False)
    else:
        np.lib.format.write_array_header_1_0(buffer, header)
        buffer.write(data)
    return buffer.getvalue()


def write_members(path: Path, members: dict[str, bytes], compression=zipfile.ZIP_DEFLATED) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(path, "w", compression=compression) as archive:
        for name, payload in members.items():
            archive.writestr(name + ".npy", payload)
    return path


def good_members() -> dict[str, bytes]:
    t, q = motion()
    return {"t": npy_bytes(t), "q": npy_bytes(q), "joint_names": npy_bytes(np.array(JOINTS, dtype=str))}


def test_members_that_are_not_needed_are_never_decompressed(tmp_path):
    # 64 MB of zeros deflate to ~64 KB: numpy.load would inflate it when asked for every member
    members = {**good_members(), "extra": npy_bytes(np.zeros(8 * 2**20))}
    path = write_members(tmp_path / "bomb.npz", members)
    assert path.stat().st_size < 200_000
    tracemalloc.start()
    demo = read_demonstration_file(path)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert demo.q.shape == (60, 4)
    assert peak < 5 * 2**20


def test_a_header_claiming_256_gib_is_dropped_not_a_memory_error(tmp_path):
    claim = {"descr": "<f8", "fortran_order": False, "shape": (2**35,)}
    members = {**good_members(), "q": npy_bytes(header=claim, data=b"\0" * 4096)}
    write_members(tmp_path / "correct" / "huge.npz", members)
    write_members(tmp_path / "correct" / "fine.npz", good_members())
    assert (tmp_path / "correct" / "huge.npz").stat().st_size < 8_000
    dataset = FilesDataset(path=str(tmp_path))
    demos = dataset.load()
    assert [d.name for d in demos] == ["correct/fine"]
    (item,) = dataset.dropped
    assert item.name == "correct/huge"
    assert "member 'q.npy'" in item.reason and "bytes uncompressed" not in item.reason
    assert "declares shape (34359738368,)" in item.reason and "holds 4096 bytes" in item.reason
    with pytest.raises(UnreadableFileError, match=r"huge\.npz: member 'q\.npy'"):
        FilesDataset(path=str(tmp_path), strict=True).load()


def test_a_member_declaring_more_than_the_limit_is_refused(tmp_path):
    members = {**good_members(), "q": npy_bytes(np.zeros((2**20, 40)))}  # 320 MiB, above 256 MiB
    path = write_members(tmp_path / "big.npz", members)
    with pytest.raises(UnreadableFileError, match=r"big\.npz: member 'q\.npy' declares \d+ bytes uncompressed"):
        read_demonstration_file(path)


def test_a_corrupt_deflate_stream_is_an_unreadable_file(tmp_path):
    path = write_members(tmp_path / "zlib.npz", good_members())
    raw = bytearray(path.read_bytes())
    info = zipfile.ZipFile(path).getinfo("q.npy")
    start = info.header_offset + 30 + len(info.filename) + 20
    raw[start : start + 40] = b"\xff" * 40  # inside q's compressed data
    path.write_bytes(bytes(raw))
    with pytest.raises(UnreadableFileError, match=r"zlib\.npz: member 'q\.npy' is not a readable array"):
        read_demonstration_file(path)


def test_a_truncated_member_is_not_reported_as_python_objects(tmp_path):
    _, q = motion()
    header = {"descr": "<f8", "fortran_order": False, "shape": q.shape}
    members = {**good_members(), "q": npy_bytes(header=header, data=q.tobytes()[:700])}
    path = write_members(tmp_path / "short.npz", members)
    with pytest.raises(UnreadableFileError) as caught:
        read_demonstration_file(path)
    message = str(caught.value)
    assert "Python objects" not in message
    assert "declares shape (60, 4) of float64 (1920 bytes) but the member holds 700 bytes" in message
    cut = tmp_path / "cut.npz"
    cut.write_bytes((tmp_path / "short.npz").read_bytes()[:-200])
    with pytest.raises(UnreadableFileError, match=r"cut\.npz: not a readable NPZ archive"):
        read_demonstration_file(cut)


@pytest.mark.parametrize("dtype", [complex, bool])
def test_complex_or_boolean_q_is_refused(tmp_path, dtype):
    t, q = motion()
    path = tmp_path / "odd.npz"
    np.savez(path, t=t, q=q.astype(dtype) + (0.5j if dtype is complex else False), joint_names=np.array(JOINTS))
    with pytest.raises(NonNumericCellError, match=rf"odd\.npz: q has dtype {np.dtype(dtype)}; expected real numbers"):
        read_demonstration_file(path)


def test_joint_names_must_be_a_string_array(tmp_path):
    t, q = motion()
    path = tmp_path / "names.npz"
    np.savez(path, t=t, q=q[:, :1], joint_names=np.array([1.5]))
    with pytest.raises(Exception, match=r"names\.npz: joint_names must be a 1-D string array") as caught:
        read_demonstration_file(path)
    assert isinstance(caught.value, psmkit.DatasetError)


def test_a_zip_beside_the_csvs_is_listed_in_dropped(tmp_path):
    write_members(tmp_path / "correct" / "rep01.npz", good_members())
    (tmp_path / "correct" / "more.zip").write_bytes(b"PK\x05\x06" + b"\0" * 18)
    (tmp_path / "notes").write_text("no suffix")
    dataset = FilesDataset(path=str(tmp_path))
    assert len(dataset.load()) == 1
    reasons = {d.name: d.reason for d in dataset.dropped}
    assert reasons == {
        "correct/more.zip": "file type '.zip' is not read; this dataset reads .csv, .npz files",
        "notes": "file type '(none)' is not read; this dataset reads .csv, .npz files",
    }


def test_time_in_milliseconds_is_refused(tmp_path):
    t, q = motion()
    with pytest.raises(LooksLikeMillisecondsError, match=r"t spans 1180 s in steps of 20 s .* look like milliseconds"):
        psmkit.Demonstration(t=1000 * t, q=q, joint_names=JOINTS)
    np.savez(tmp_path / "ms.npz", t=1000 * t, q=q, joint_names=np.array(JOINTS))
    with pytest.raises(LooksLikeMillisecondsError, match=r"ms\.npz: "):
        read_demonstration_file(tmp_path / "ms.npz")
    # a slow but plausible recording passes
    assert psmkit.Demonstration(t=10 * t, q=q, joint_names=JOINTS).duration == pytest.approx(11.8)


def test_small_motions_in_degrees_below_two_pi_are_refused(tmp_path):
    t, q = motion()
    degrees = np.column_stack([np.full_like(t, 5.5), np.full_like(t, 2.0), q[:, 2], 4.0 + t])
    assert np.abs(degrees).max() < 2 * np.pi  # the Demonstration's own bound lets it pass
    np.savez(tmp_path / "deg.npz", t=t, q=degrees, joint_names=np.array(JOINTS))
    with pytest.raises(
        LooksLikeDegreesError,
        match=r"deg\.npz: \|shoulder_abduction\| reaches 5\.5, more than 3\.142 rad, its bound in the arm convention",
    ):
        read_demonstration_file(tmp_path / "deg.npz")
    assert read_demonstration_file(tmp_path / "deg.npz", units="deg").q.max() == pytest.approx(np.deg2rad(5.5))
    other = tmp_path / "robot.npz"  # other joint names keep only the 2*pi bound
    np.savez(other, t=t, q=degrees, joint_names=np.array(["j1", "j2", "j3", "j4"]))
    assert read_demonstration_file(other).n_joints == 4


def test_no_joint_columns_and_a_string_of_joint_names_are_refused():
    t, q = motion()
    with pytest.raises(DimensionMismatchError, match=r"q has no joint columns \(shape \(60, 0\)\)"):
        psmkit.Demonstration(t=t, q=np.zeros((60, 0)), joint_names=())
    with pytest.raises(DimensionMismatchError, match=r"joint_names must be a sequence of names.*'abcd'"):
        psmkit.Demonstration(t=t, q=q, joint_names="abcd")


@pytest.mark.parametrize(
    "values, dtype", [(np.ones((60, 4)) * (1 + 1j), "complex128"), (np.ones((60, 4), bool), "bool"), ([["a"] * 4] * 60, "<U1")]
)
def test_values_that_are_not_real_numbers_are_refused(values, dtype):
    t, _ = motion()
    with pytest.raises(NonNumericValuesError, match=rf"q has dtype {dtype}; expected real numbers"):
        psmkit.Demonstration(t=t, q=values, joint_names=JOINTS)
    with pytest.raises(DimensionMismatchError, match="not a rectangular array"):
        psmkit.Demonstration(t=t, q=[[1.0, 2.0], [1.0]], joint_names=JOINTS)
