"""Malformed C3D files of issue 16 cannot hang, exhaust memory or crash the loading process.

The header is checked against the file's size before ezc3d sees the file,
and ezc3d runs in a child process with a time and a memory limit
(:mod:`psmkit.sandbox`), so even what the header check misses ends as an
``UnreadableFileError`` in ``dropped``.
"""

from __future__ import annotations

import ctypes
import time
from pathlib import Path

import numpy as np
import pytest
from test_dataset_c3d import lateral_raise, write_c3d

import psmkit_plugins.dataset_c3d as dataset_c3d
from psmkit.kinematics import markers_from_angles
from psmkit.preprocessing import UnreadableFileError
from psmkit.sandbox import ChildFailure, run_in_child
from psmkit_plugins.c3d_format import read_c3d_header
from psmkit_plugins.dataset_c3d import C3dDataset, read_c3d_markers


@pytest.fixture(scope="module")
def valid(tmp_path_factory) -> bytes:
    path = tmp_path_factory.mktemp("c3d") / "full.c3d"
    write_c3d(path, markers_from_angles(lateral_raise(), scale=1000.0))
    return path.read_bytes()


def cut(tmp_path: Path, data: bytes, size: int, name: str = "cut.c3d") -> Path:
    path = tmp_path / name
    path.write_bytes(data[:size])
    return path


def test_the_valid_file_declares_what_it_holds(valid, tmp_path):
    header = read_c3d_header(cut(tmp_path, valid, len(valid)))
    assert (header.processor, header.points, header.frames, header.float_data) == ("intel", 12, 280, True)
    assert header.rate_hz == 100.0 and header.data_offset + header.data_bytes <= len(valid)


def test_a_file_cut_to_733_bytes_returns_at_once(valid, tmp_path):
    # ezc3d never returned on this one
    started = time.monotonic()
    with pytest.raises(UnreadableFileError, match=r"cut\.c3d: not a readable C3D file: the header puts the parameter section at block 2, but the file has 733 bytes"):
        read_c3d_markers(cut(tmp_path, valid, 733))
    assert time.monotonic() - started < 1.0


def test_a_file_cut_to_1100_bytes_does_not_allocate(valid, tmp_path):
    # ezc3d reached 8.5 GB in 20 s on this one
    with pytest.raises(UnreadableFileError, match=r"truncated: the header declares 280 frames of 12 points .* the file has 1100 bytes"):
        read_c3d_markers(cut(tmp_path, valid, 1100))


def test_a_file_cut_to_30_percent_is_dropped_not_kept_shorter(valid, tmp_path):
    # ezc3d returned 79 of 280 frames without an error, and the file was kept
    (tmp_path / "correct").mkdir()
    cut(tmp_path / "correct", valid, int(0.3 * len(valid)), "short.c3d")
    cut(tmp_path / "correct", valid, len(valid), "whole.c3d")
    dataset = C3dDataset(path=str(tmp_path))
    assert [d.name for d in dataset.load()] == ["correct/whole"]
    (item,) = dataset.dropped
    assert item.name == "correct/short"
    assert "truncated: the header declares 280 frames" in item.reason and "room for 79 frames" in item.reason


def test_fewer_frames_than_declared_are_refused_after_reading(valid, tmp_path, monkeypatch):
    path = cut(tmp_path, valid, len(valid))
    header = read_c3d_header(path)
    monkeypatch.setattr(dataset_c3d, "read_c3d_header", lambda p: type(header)(**{**header.__dict__, "frames": 300}))
    with pytest.raises(UnreadableFileError, match=r"truncated: ezc3d read 280 of the 300 frames the header declares"):
        read_c3d_markers(path)


@pytest.mark.parametrize(
    "offset, value, match",
    [
        (1, 0x51, r"byte 2 is 0x51, a C3D header has 0x50"),
        (0, 200, r"parameter section at block 200, but the file has 55808 bytes \(109 blocks\)"),
        (2, 0, r"the header declares no 3D points"),
        (20, 0xFF, r"point rate is nan, not a positive number"),
        (16, 1, r"the header puts the data at block 1, not after the parameter section at block 2"),
    ],
)
def test_malformed_headers(valid, tmp_path, offset, value, match):
    data = bytearray(valid)
    data[offset] = value
    if offset == 2:
        data[3] = 0
    if offset == 20:
        data[20:24] = b"\xff\xff\xff\xff"
    if offset == 16:
        data[17] = 0
    path = tmp_path / "bad.c3d"
    path.write_bytes(bytes(data))
    with pytest.raises(UnreadableFileError, match=match):
        read_c3d_markers(path)


# ---------------------------------------------------------------- the child process


def hang() -> tuple[dict, bytes]:
    while True:
        time.sleep(0.01)


def allocate() -> tuple[dict, bytes]:
    blocks = []
    while True:
        blocks.append(np.ones(2**24))  # 128 MiB at a time


def segfault(*_: object) -> tuple[dict, bytes]:
    ctypes.string_at(0)
    return {}, b""


def fail() -> tuple[dict, bytes]:
    raise RuntimeError("the reader gave up")


def answer(size: int) -> tuple[dict, bytes]:
    return {"size": size}, b"x" * size


def test_a_hang_is_killed_after_the_time_limit():
    started = time.monotonic()
    with pytest.raises(ChildFailure, match=r"did not finish within 0\.5 s") as caught:
        run_in_child(hang, (), timeout_s=0.5, memory_bytes=2**28)
    assert caught.value.kind == "timeout" and time.monotonic() - started < 3.0


def test_a_runaway_allocation_fails_in_the_child():
    with pytest.raises(ChildFailure, match=r"needed more than 256 MiB of memory") as caught:
        run_in_child(allocate, (), timeout_s=30, memory_bytes=2**28)
    assert caught.value.kind == "memory"


def test_a_segfault_ends_only_the_child():
    with pytest.raises(ChildFailure, match=r"crashed \(SIGSEGV\)") as caught:
        run_in_child(segfault, (), timeout_s=30, memory_bytes=2**28)
    assert caught.value.kind == "crash"


def test_errors_and_answers_come_back_as_plain_data():
    with pytest.raises(ChildFailure, match="RuntimeError: the reader gave up"):
        run_in_child(fail, (), timeout_s=30, memory_bytes=2**28)
    assert run_in_child(answer, (3,), timeout_s=30, memory_bytes=2**28) == ({"size": 3}, b"xxx")


def test_a_crashing_reader_is_a_dropped_file(valid, tmp_path, monkeypatch):
    monkeypatch.setattr(dataset_c3d, "_ezc3d_points", segfault)
    cut(tmp_path, valid, len(valid), "crash.c3d")
    with pytest.raises(UnreadableFileError, match=r"crash\.c3d: not a readable C3D file: ezc3d crashed \(SIGSEGV\)"):
        C3dDataset(path=str(tmp_path), strict=True).load()
