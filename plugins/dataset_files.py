"""The ``files`` dataset: your own joint trajectories, one file per demonstration.

Layout (see docs/data.md)::

    my_exercise/
        manifest.csv            optional: columns file,label[,subject]
        therapist/rep01.csv     otherwise the first folder is the label
        correct/rep02.npz
        erroneous/rep03.csv

CSV: a header row of column names, then one row per sample. ``t`` is the
time [s] (or declare ``sample_rate``); the columns named in ``signals``
(e.g. ``trunk_tilt``) are auxiliary signals; every other column is a joint.
NPZ: arrays ``q`` (T, n), ``joint_names`` (n,) of strings, ``t`` (T,) unless
``sample_rate`` is declared, and one (T,) array per declared signal; read with
``allow_pickle=False``. ``units`` ("rad" or "deg") applies to the joints and
the declared signals.

A file that cannot be used is dropped with its reason (:attr:`dropped`);
with ``strict=True`` its error is raised instead.
"""

from __future__ import annotations

import collections
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

import psmkit
from psmkit.errors import ConfigError, DatasetError, DemonstrationError, LooksLikeDegreesError
from psmkit.kinematics import ARM_JOINTS
from psmkit.npz_reader import npz_names, read_npz
from psmkit.preprocessing import (
    ColumnCountError,
    MissingColumnError,
    NonNumericCellError,
    RecordingFormatError,
    UnreadableFileError,
    empty_dataset_error,
    labelled_files,
    parse_numeric_table,
)

__all__ = ["TIME_COLUMN", "UNITS", "read_demonstration_file", "FilesDataset"]

#: Name of the time column [s] of CSV files and the time array of NPZ files.
TIME_COLUMN = "t"

#: Accepted angle units.
UNITS = ("rad", "deg")

_SUFFIXES = (".csv", ".npz")

#: Largest |q| [rad] of joints of the arm convention (psmkit.kinematics): flexion
#: is an asin and the elbow an acos, so they are bounded by construction, and a
#: human arm keeps abduction within half a turn. A file with ``units: rad`` whose
#: joints of these names go beyond the bound (plus ARM_BOUND_MARGIN for other
#: IKs and noise) holds degrees: this catches small motions recorded in degrees
#: that stay below the 2*pi a Demonstration allows. Magnitudes, not ranges, so
#: other conventions' signs (a hyperextended, negative elbow) pass.
ARM_JOINT_BOUNDS: dict[str, float] = {
    "shoulder_abduction": np.pi,
    "shoulder_flexion": np.pi / 2,
    "elbow_flexion": np.pi,
}
ARM_BOUND_MARGIN = 0.25


def _check_arm_bounds(q: np.ndarray, joints: Sequence[str], source: str) -> None:
    for column, joint in enumerate(joints):
        bound = ARM_JOINT_BOUNDS.get(joint)
        if bound is None or not q.size:
            continue
        magnitudes = np.abs(q[:, column])
        magnitudes = magnitudes[np.isfinite(magnitudes)]  # gaps are reported by Demonstration
        if not magnitudes.size:
            continue
        largest = float(magnitudes.max())
        if largest > bound + ARM_BOUND_MARGIN:
            raise LooksLikeDegreesError(
                f"{source}: |{joint}| reaches {largest:.4g}, more than {bound:.4g} rad, its bound in "
                "the arm convention; the values look like degrees. Declare units: deg, or convert "
                "with numpy.deg2rad"
            )


def _time(
    t: np.ndarray | None, n_samples: int, sample_rate: float | None, source: str
) -> np.ndarray:
    if t is not None:
        return np.asarray(t, dtype=float)
    if sample_rate is None:
        raise MissingColumnError(
            f"{source}: no time column {TIME_COLUMN!r}; add one or declare the option sample_rate"
        )
    return np.arange(n_samples) / float(sample_rate)


def _read_csv(path: Path, signals: Sequence[str], sample_rate: float | None):
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as error:
        raise UnreadableFileError(f"{path.name}: cannot be read as UTF-8 text ({error})") from None
    lines = text.splitlines()
    header_index = next((i for i, line in enumerate(lines) if line.strip()), None)
    if header_index is None:
        raise UnreadableFileError(f"{path.name}: the file is empty")
    header = [cell.strip() for cell in lines[header_index].split(",")]
    if any(not name for name in header) or len(set(header)) != len(header):
        raise RecordingFormatError(
            f"{path.name}: the header row must name every column once, got {header}"
        )
    try:
        [float(name) for name in header]
    except ValueError:
        pass
    else:
        raise RecordingFormatError(
            f"{path.name}: the first row {header} is all numbers; the file needs a header row of column names"
        )
    body = "\n".join(lines[header_index + 1 :])
    if not body.strip():
        raise UnreadableFileError(f"{path.name}: the header has no rows below it")
    table = parse_numeric_table(
        body, path.name, delimiter=",", expected_columns=len(header), first_line=header_index + 2
    )
    columns = {name: table[:, i] for i, name in enumerate(header)}
    missing = [name for name in signals if name not in columns]
    if missing:
        raise MissingColumnError(
            f"{path.name}: declared signal column(s) {missing} not in the header {header}"
        )
    joints = [name for name in header if name != TIME_COLUMN and name not in signals]
    if not joints:
        raise ColumnCountError(
            f"{path.name}: no joint columns besides {TIME_COLUMN!r} and the signals"
        )
    t = _time(columns.get(TIME_COLUMN), table.shape[0], sample_rate, path.name)
    q = np.stack([columns[name] for name in joints], axis=1)
    return t, q, tuple(joints), {name: columns[name] for name in signals}


def _real_numbers(array: np.ndarray, what: str, source: str) -> np.ndarray:
    # complex values would lose their imaginary part, booleans and text are not angles
    if array.dtype.kind not in "iuf":
        raise NonNumericCellError(
            f"{source}: {what} has dtype {array.dtype}; expected real numbers (integers or floats)"
        )
    return np.asarray(array, dtype=float)


def _read_npz(path: Path, signals: Sequence[str], sample_rate: float | None):
    if not path.is_file():
        raise UnreadableFileError(f"{path.name}: cannot be read (no such file)")
    names = npz_names(path, UnreadableFileError)
    missing = [key for key in ("q", "joint_names", *signals) if key not in names]
    if missing:
        raise MissingColumnError(f"{path.name}: arrays {missing} are missing; it has {sorted(names)}")
    # only the arrays a demonstration needs are decompressed
    arrays = read_npz(path, UnreadableFileError, names=("q", "joint_names", TIME_COLUMN, *signals))
    q = _real_numbers(arrays["q"], "q", path.name)
    if q.ndim == 1:
        q = q[:, None]
    raw_names = arrays["joint_names"]
    if raw_names.dtype.kind not in "US" or raw_names.ndim != 1:
        raise ColumnCountError(
            f"{path.name}: joint_names must be a 1-D string array, one name per column of q "
            f"(numpy.array(names, dtype=str)); got dtype {raw_names.dtype} and shape {raw_names.shape}"
        )
    joint_names = tuple(str(name) for name in raw_names)
    if q.ndim != 2 or q.shape[1] != len(joint_names):
        raise ColumnCountError(
            f"{path.name}: q has shape {q.shape} but there are {len(joint_names)} joint names {joint_names}"
        )
    t = arrays.get(TIME_COLUMN)
    if t is not None:
        t = _real_numbers(t, TIME_COLUMN, path.name)
    t = _time(t, q.shape[0], sample_rate, path.name)
    values = {name: _real_numbers(arrays[name], f"signal {name!r}", path.name) for name in signals}
    return t, q, joint_names, values


def read_demonstration_file(
    path: str | Path,
    label: str = "unlabelled",
    units: str = "rad",
    sample_rate: float | None = None,
    signals: Sequence[str] = (),
    name: str | None = None,
) -> psmkit.Demonstration:
    """One demonstration from a CSV or NPZ file.

    Parameters
    ----------
    path : path
        ``.csv`` or ``.npz`` file (layout in the module docstring).
    label : str
        Label of the demonstration.
    units : {"rad", "deg"}
        Unit of the joint columns and the declared signals.
    sample_rate : float, optional
        Sampling rate [Hz] for files without a time column.
    signals : sequence of str
        Auxiliary signal columns (e.g. ``trunk_tilt``).
    name : str, optional
        Demonstration name (default: the file name without suffix).

    Raises
    ------
    UnreadableFileError, ColumnCountError, NonNumericCellError, MissingColumnError,
    RecordingFormatError
        For files that cannot be read or have the wrong layout (messages name the file).
    DemonstrationError
        For contents a :class:`~psmkit.Demonstration` refuses (NaN, time not
        increasing, too few samples, values that look like degrees).
    """
    path = Path(path)
    if units not in UNITS:
        raise ConfigError(f"units must be one of {UNITS}, got {units!r}")
    suffix = path.suffix.lower()
    if suffix == ".csv":
        t, q, joints, values = _read_csv(path, signals, sample_rate)
    elif suffix == ".npz":
        t, q, joints, values = _read_npz(path, signals, sample_rate)
    else:
        raise UnreadableFileError(f"{path.name}: unknown file type {suffix!r}; use .csv or .npz")
    if units == "rad":
        _check_arm_bounds(q, joints, path.name)
    else:
        q = np.deg2rad(q)
        values = {key: np.deg2rad(v) for key, v in values.items()}
    try:
        return psmkit.Demonstration(
            t=t,
            q=q,
            joint_names=joints,
            label=label,
            signals=values,
            metadata={"dataset": "files", "source_file": path.name, "units": units},
            name=name or path.stem,
        )
    except DemonstrationError as error:
        raise type(error)(f"{path.name}: {error}") from None


class FilesDataset(psmkit.DatasetSource):
    """Joint trajectories from a directory of CSV and NPZ files.

    Parameters
    ----------
    path : str
        The dataset directory.
    units : {"rad", "deg"}
        Unit of the joint columns and the declared signals.
    sample_rate : float, optional
        Sampling rate [Hz] for files without a time column ``t``.
    signals : list of str
        Auxiliary signal columns, such as ``trunk_tilt``; required in every file.
    strict : bool
        Raise the first bad file's error instead of dropping the file.
    """

    name = "files"

    def __init__(
        self,
        *,
        path: str,
        units: str = "rad",
        sample_rate: float | None = None,
        signals: Sequence[str] = (),
        strict: bool = False,
    ) -> None:
        if units not in UNITS:
            raise ConfigError(f"units must be one of {UNITS}, got {units!r}")
        if sample_rate is not None and not sample_rate > 0:
            raise ConfigError(f"sample_rate must be positive, got {sample_rate}")
        signal_list = [signals] if isinstance(signals, str) else [str(s) for s in signals]
        if TIME_COLUMN in signal_list:
            raise ConfigError(f"{TIME_COLUMN!r} is the time column and cannot be a signal")
        super().__init__(
            path=str(path),
            units=units,
            sample_rate=None if sample_rate is None else float(sample_rate),
            signals=signal_list,
            strict=bool(strict),
        )

    def load(self) -> list[psmkit.Demonstration]:
        """Read every demonstration file; drop (with reasons) the ones that cannot be used.

        Files whose joints differ from the most common joint set are dropped too.

        Raises
        ------
        DatasetError
            If the directory is missing or no file could be kept.
        """
        self.dropped = []
        root = Path(self.options["path"])
        files, dropped = labelled_files(root, _SUFFIXES)
        self.dropped.extend(dropped)
        demos: list[psmkit.Demonstration] = []
        for item in files:
            try:
                demo = read_demonstration_file(
                    item.path,
                    label=item.label,
                    units=self.options["units"],
                    sample_rate=self.options["sample_rate"],
                    signals=self.options["signals"],
                    name=item.name,
                )
            except (DatasetError, DemonstrationError) as error:
                if self.options["strict"]:
                    raise
                self.dropped.append(psmkit.DroppedItem(item.name, str(error)))
                continue
            demos.append(
                demo.with_(
                    metadata={
                        **demo.metadata,
                        "source_file": item.path.relative_to(root).as_posix(),
                        **({} if item.subject is None else {"subject": item.subject}),
                    }
                )
            )
        if demos:
            common, _ = collections.Counter(d.joint_names for d in demos).most_common(1)[0]
            for demo in demos:
                if demo.joint_names != common:
                    self.dropped.append(
                        psmkit.DroppedItem(
                            demo.name,
                            f"joints {demo.joint_names} differ from the other files' {common}",
                        )
                    )
            demos = [d for d in demos if d.joint_names == common]
        if not demos:
            raise empty_dataset_error(f"files dataset {str(root)!r}", self.dropped, "no .csv or .npz files found")
        return demos

    @classmethod
    def example(cls, directory: Path) -> dict[str, Any]:
        """Write a small example folder under ``directory``; return the options that load it.

        Seven lateral raises at 100 Hz with a ``trunk_tilt`` column, labelled by
        folder: ``therapist/`` three CSV files, ``correct/`` two NPZ files,
        ``erroneous/`` two CSV files whose raise stops at 60 % of the range.
        """
        from psmkit.testing import raise_motion

        directory = Path(directory)
        for label, reach, count, suffix in (
            ("therapist", 1.0, 3, ".csv"),
            ("correct", 1.0, 2, ".npz"),
            ("erroneous", 0.6, 2, ".csv"),
        ):
            for index in range(count):
                seed = 10 * len(label) + index
                q = raise_motion(0.2 + 1.8 * reach * (1 + 0.02 * index), rest=20, hold=20, noise=0.0005, seed=seed)
                t = np.arange(q.shape[0]) / 100.0
                tilt = 0.02 * (q[:, 0] - q[0, 0])
                path = directory / label / f"rep{index + 1:02d}{suffix}"
                if suffix == ".csv":
                    write_csv(path, {TIME_COLUMN: t, **dict(zip(ARM_JOINTS, q.T)), "trunk_tilt": tilt})
                else:
                    write_npz(path, t, q, ARM_JOINTS, trunk_tilt=tilt)
        return {"path": str(directory), "signals": ["trunk_tilt"]}


def write_csv(path: str | Path, columns: dict[str, np.ndarray]) -> Path:
    """Write a CSV demonstration file: a header of the column names, then one row per sample.

    ``columns`` maps names to arrays of shape (T,), in file order (``t`` for the
    time, joints, signals). The parent folders are created. Returns the path.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    rows = np.column_stack(list(columns.values()))
    path.write_text(
        ",".join(columns) + "\n" + "\n".join(",".join(f"{v:.10g}" for v in row) for row in rows) + "\n"
    )
    return path


def write_npz(
    path: str | Path,
    t: np.ndarray | None,
    q: np.ndarray,
    names: Sequence[str] = ARM_JOINTS,
    **signals: np.ndarray,
) -> Path:
    """Write an NPZ demonstration file: ``q`` (T, n), ``joint_names`` (n,) as strings, ``t`` (T,)
    unless None (then the loader needs ``sample_rate``), and one (T,) array per signal."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = {"q": q, "joint_names": np.array(names, dtype=str), **signals}
    if t is not None:
        arrays[TIME_COLUMN] = t
    np.savez(path, **arrays)
    return path


def register(registry: psmkit.Registry) -> None:
    """Register the ``files`` dataset."""
    registry.add_dataset(FilesDataset)
