"""The C3D file header, checked against the file's size before any reader sees the file.

A C3D file starts with a 512-byte header block: the block where the
parameter section starts, the number of 3D points, analog samples per
frame, the first and last frame, the scale factor (negative: float data),
the block where the data start and the point rate. The first bytes of the
parameter section name the processor type, which sets the byte order
(84 Intel, 85 DEC, 86 MIPS). From these the size the data must take follows;
a file shorter than that is truncated, and ezc3d would read what is there
(or hang, or allocate gigabytes) instead of saying so.

The header's last-frame word has 16 bits; longer recordings count their
frames in the parameters, so the header's count is a lower bound here.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from pathlib import Path

from psmkit.preprocessing import UnreadableFileError

__all__ = ["BLOCK", "C3dHeader", "read_c3d_header"]

#: Size [bytes] of a C3D block.
BLOCK = 512
_KEY = 0x50
_PROCESSORS = {84: "intel", 85: "dec", 86: "mips"}


@dataclass(frozen=True)
class C3dHeader:
    """What the header declares.

    Attributes
    ----------
    processor : {"intel", "dec", "mips"}
    points : int
        3D points per frame.
    analog_per_frame : int
        Analog samples per 3D frame (all channels).
    frames : int
        ``last - first + 1`` from the header (a lower bound for long files).
    float_data : bool
        Data stored as 4-byte floats (else 2-byte integers).
    data_offset : int
        Byte offset of the first frame.
    rate_hz : float
        Point rate [Hz].
    """

    processor: str
    points: int
    analog_per_frame: int
    frames: int
    float_data: bool
    data_offset: int
    rate_hz: float

    @property
    def frame_bytes(self) -> int:
        """Bytes one frame takes: 4 values per point and the analog samples."""
        return (4 * self.points + self.analog_per_frame) * (4 if self.float_data else 2)

    @property
    def data_bytes(self) -> int:
        """Bytes the declared frames take."""
        return self.frames * self.frame_bytes


def _float(raw: bytes, processor: str) -> float:
    if processor == "mips":
        return struct.unpack(">f", raw)[0]
    if processor == "dec":  # DEC F-float: swapped 16-bit words, exponent bias off by 2
        return struct.unpack("<f", raw[2:4] + raw[0:2])[0] / 4.0
    return struct.unpack("<f", raw)[0]


def _refused(path: Path, detail: str) -> UnreadableFileError:
    return UnreadableFileError(f"{path.name}: not a readable C3D file: {detail}")


def read_c3d_header(path: str | Path) -> C3dHeader:
    """Read and check the header of a C3D file against the file's size.

    Parameters
    ----------
    path : path
        A ``.c3d`` file.

    Returns
    -------
    C3dHeader

    Raises
    ------
    UnreadableFileError
        If the file cannot be opened, is not a C3D file (no 0x50 key, no
        parameter section, unknown processor type), declares no frames or
        no points, a rate that is not a positive number, or is shorter than
        its parameter section and declared data need (truncated).
    """
    path = Path(path)
    try:
        size = path.stat().st_size
        with path.open("rb") as handle:
            head = handle.read(BLOCK)
            parameter_block = head[0] if head else 0
            handle.seek(max(parameter_block - 1, 0) * BLOCK)
            parameter_head = handle.read(4)
    except OSError as error:
        raise _refused(path, f"cannot be read ({error})") from None
    if size < BLOCK:
        raise _refused(path, f"{size} bytes, shorter than the {BLOCK}-byte header of a C3D file")
    if head[1] != _KEY:
        raise _refused(path, f"byte 2 is {head[1]:#04x}, a C3D header has {_KEY:#04x}")
    parameter_start = (parameter_block - 1) * BLOCK
    if parameter_block < 2 or parameter_start + BLOCK > size or len(parameter_head) < 4:
        raise _refused(
            path,
            f"the header puts the parameter section at block {parameter_block}, but the "
            f"file has {size} bytes ({math.ceil(size / BLOCK)} blocks); the file is truncated or corrupt",
        )
    processor = _PROCESSORS.get(parameter_head[3])
    if processor is None:
        raise _refused(
            path,
            f"unknown processor type {parameter_head[3]} in the parameter section "
            f"(expected {sorted(_PROCESSORS)}); the file is corrupt",
        )
    order = ">" if processor == "mips" else "<"
    points, analog, first, last = struct.unpack(order + "4H", head[2:10])
    scale = _float(head[12:16], processor)
    (data_block,) = struct.unpack(order + "H", head[16:18])
    rate = _float(head[20:24], processor)
    if not (math.isfinite(rate) and rate > 0):
        raise _refused(path, f"the header's point rate is {rate:g}, not a positive number")
    if points == 0:
        raise _refused(path, "the header declares no 3D points")
    if last < first:
        raise _refused(path, f"the header declares frames {first} to {last}, which is no frame")
    if data_block <= parameter_block:
        raise _refused(
            path,
            f"the header puts the data at block {data_block}, not after the parameter "
            f"section at block {parameter_block}; the file is corrupt",
        )
    header = C3dHeader(
        processor=processor,
        points=points,
        analog_per_frame=analog,
        frames=last - first + 1,
        float_data=math.isfinite(scale) and scale < 0,
        data_offset=(data_block - 1) * BLOCK,
        rate_hz=rate,
    )
    needed = header.data_offset + header.data_bytes
    if size < needed:
        held = max(size - header.data_offset, 0) // max(header.frame_bytes, 1)
        raise _refused(
            path,
            f"truncated: the header declares {header.frames} frames of {points} points "
            f"({needed} bytes with the header and parameters), but the file has {size} bytes, "
            f"room for {held} frames",
        )
    return header
