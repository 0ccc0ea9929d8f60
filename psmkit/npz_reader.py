"""Reading arrays from NPZ archives that may be corrupt or hostile.

``numpy.load`` on an NPZ decompresses whichever member is indexed, trusts the
shape in each member's header (a 6 KB file can claim 256 GiB) and reports a
truncated member as a pickle problem. :func:`read_npz` reads only the members
asked for, checks each member's header against its stored size before
allocating anything, never unpickles, and turns every zip, zlib and header
error into the caller's psmkit error naming the file and the member.
"""

from __future__ import annotations

import math
import zipfile
import zlib
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from psmkit.errors import PsmkitError

__all__ = ["MAX_MEMBER_BYTES", "npz_names", "read_npz"]

#: Largest array [bytes] read from one member: a 600 s demonstration of 50
#: joints at 1 kHz takes 240 MB, so anything larger is a corrupt or hostile header.
MAX_MEMBER_BYTES = 256 * 2**20

# What can go wrong inside zipfile/zlib/numpy.lib.format on a damaged archive.
_ARCHIVE_ERRORS = (
    zipfile.BadZipFile,
    zlib.error,
    EOFError,
    OSError,
    ValueError,
    NotImplementedError,  # unsupported compression method
    RuntimeError,  # encrypted member
    OverflowError,
    KeyError,
)


def _open(path: Path, error: type[PsmkitError], label: str) -> zipfile.ZipFile:
    try:
        return zipfile.ZipFile(path)
    except _ARCHIVE_ERRORS as problem:
        raise error(f"{label}: not a readable NPZ archive ({problem})") from None


def npz_names(path: str | Path, error: type[PsmkitError], label: str | None = None) -> list[str]:
    """Array names in an NPZ archive (member names without ``.npy``), without reading any.

    Raises
    ------
    error
        If the file is not a readable zip archive.
    """
    path = Path(path)
    with _open(path, error, label or path.name) as archive:
        return [_array_name(info.filename) for info in archive.infolist() if not info.is_dir()]


def _array_name(member: str) -> str:
    return member[: -len(".npy")] if member.endswith(".npy") else member


def _read_member(
    archive: zipfile.ZipFile,
    info: zipfile.ZipInfo,
    max_bytes: int,
    error: type[PsmkitError],
    label: str,
) -> np.ndarray:
    where = f"{label}: member {info.filename!r}"
    if info.file_size > max_bytes:
        raise error(
            f"{where} declares {info.file_size} bytes uncompressed, more than the "
            f"{max_bytes} bytes an array may take"
        )
    with archive.open(info) as stream:
        version = np.lib.format.read_magic(stream)
        if version == (1, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_1_0(stream)
        elif version in ((2, 0), (3, 0)):
            shape, fortran, dtype = np.lib.format.read_array_header_2_0(stream)
        else:  # pragma: no cover - read_magic accepts only these majors
            raise ValueError(f"unsupported .npy version {version}")
        if dtype.hasobject:
            raise error(
                f"{where} holds Python objects (dtype {dtype}), which are never loaded; store "
                "strings as a string array, e.g. numpy.array(names, dtype=str)"
            )
        needed = math.prod(shape) * dtype.itemsize
        stored = info.file_size - stream.tell()
        if needed != stored:
            raise error(
                f"{where}: its header declares shape {shape} of {dtype} ({needed} bytes) but "
                f"the member holds {stored} bytes; the file is truncated or corrupt"
            )
        data = stream.read(needed)
        if len(data) != needed:
            raise EOFError(f"read {len(data)} of {needed} bytes")
        stream.read()  # to the end, where zipfile checks the CRC
    array = np.frombuffer(data, dtype=dtype).reshape(shape, order="F" if fortran else "C")
    return array.copy()


def read_npz(
    path: str | Path,
    error: type[PsmkitError],
    names: Iterable[str] | None = None,
    max_bytes: int = MAX_MEMBER_BYTES,
    label: str | None = None,
) -> dict[str, np.ndarray]:
    """Arrays of an NPZ archive, read safely.

    Parameters
    ----------
    path : path
        The ``.npz`` file.
    error : PsmkitError subclass
        The error to raise (e.g. :class:`~psmkit.UnreadableFileError` for a
        dataset, :class:`~psmkit.ModelFormatError` for a saved model).
    names : iterable of str, optional
        Arrays to read (default: all). Names not in the archive are left out
        of the result, so the caller can say which are missing.
    max_bytes : int
        Largest array [bytes] accepted from one member.
    label : str, optional
        How messages name the file (default: its name).

    Returns
    -------
    dict of name to array
        Writable copies, in any dtype but object.

    Raises
    ------
    error
        Not a zip archive, a member that is not a valid ``.npy`` (truncated,
        corrupt, failing its CRC), an object array, or a header that declares
        more data than the member holds or than ``max_bytes``.
    """
    path = Path(path)
    label = label or path.name
    wanted = None if names is None else set(names)
    arrays: dict[str, np.ndarray] = {}
    with _open(path, error, label) as archive:
        for info in archive.infolist():
            name = _array_name(info.filename)
            if info.is_dir() or (wanted is not None and name not in wanted):
                continue
            try:
                arrays[name] = _read_member(archive, info, max_bytes, error, label)
            except PsmkitError:
                raise
            except MemoryError:
                raise error(f"{label}: member {info.filename!r} does not fit in memory") from None
            except _ARCHIVE_ERRORS as problem:
                raise error(
                    f"{label}: member {info.filename!r} is not a readable array; the file is "
                    f"truncated or corrupt ({type(problem).__name__}: {problem})"
                ) from None
    return arrays
