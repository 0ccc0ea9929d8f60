"""Preprocessing of marker recordings, shared by the marker dataset loaders.

A marker episode goes through recorded, configurable steps (each kept
demonstration lists them in ``metadata["preprocessing"]``):

1. **fill gaps**: occluded markers (stored as exactly (0, 0, 0), or NaN) are
   filled. The trunk markers as a rigid body: a template shape is fitted to
   the visible trunk markers frame by frame (Kabsch) and the hidden ones
   are read off it. Arm markers by shape-preserving interpolation over gaps
   of at most ``max_gap_s`` (cubic spline). A longer gap is refused with the marker, the
   frames and the limit (:class:`UnfillableGapError`).
2. **smooth** marker positions (Savitzky-Golay, ``smoothing_window_s``,
   ``smoothing_polyorder``), or not (``smoothing="none"``).
3. **resample** to ``resample_hz`` (cubic interpolation), if set.
4. **inverse kinematics** (:mod:`psmkit.kinematics`): arm angles and the
   trunk tilt.
5. **crop** the concentric phase: from movement onset to the first peak of
   the main motion (:func:`concentric_phase`).

Errors for unreadable or malformed recordings are defined here too, so that
every loader reports them with the same types.

Notation
--------
T : frames; k : markers; rate : sampling rate [Hz].
"""

from __future__ import annotations

import csv
import io
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.interpolate import CubicSpline, make_interp_spline
from scipy.signal import find_peaks, savgol_filter

from psmkit.errors import (  # noqa: F401 - re-exported for loaders and tests
    ColumnCountError,
    ConfigError,
    CropError,
    DatasetError,
    MissingColumnError,
    MissingMarkerError,
    NonNumericCellError,
    RecordingFormatError,
    UnfillableGapError,
    UnreadableFileError,
    UnusableEpisodeError,
)
from psmkit.interfaces import DroppedItem
from psmkit.kinematics import arm_kinematics, detect_side, trunk_lean

__all__ = [
    "empty_dataset_error",
    "RecordingFormatError",
    "UnreadableFileError",
    "ColumnCountError",
    "NonNumericCellError",
    "MissingColumnError",
    "MissingMarkerError",
    "UnusableEpisodeError",
    "UnfillableGapError",
    "CropError",
    "MOTIONS",
    "TRUNK_MARKERS",
    "MarkerPreprocessing",
    "Crop",
    "ArmEpisode",
    "parse_numeric_table",
    "MANIFEST_NAME",
    "LabelledFile",
    "labelled_files",
    "occluded",
    "spikes",
    "gap_runs",
    "fill_by_interpolation",
    "rigid_template",
    "fill_rigid_body",
    "smooth",
    "resample",
    "main_motion",
    "concentric_phase",
    "process_arm_episode",
]


# ------------------------------------------------------------------------------- errors


# The file-format error types live in psmkit.errors (exported at the top level);
# they are imported here so `from psmkit.preprocessing import ...Error` keeps working.


# ------------------------------------------------------------------------------- reading


def empty_dataset_error(what: str, dropped: Sequence[DroppedItem], nothing_found: str = "") -> DatasetError:
    """The error a loader raises when it kept nothing: what it read, and the first dropped reasons.

    ``nothing_found`` is appended when nothing was dropped either (e.g. "no .c3d files found").
    """
    if dropped:
        reasons = "; ".join(f"{d.name}: {d.reason}" for d in dropped[:5])
        detail = f" ({len(dropped)} dropped: {reasons})"
    else:
        detail = f" ({nothing_found})" if nothing_found else ""
    return DatasetError(f"{what} yielded no demonstrations{detail}")


def parse_numeric_table(
    text: str,
    source: str,
    delimiter: str = ",",
    expected_columns: int | None = None,
    first_line: int = 1,
) -> np.ndarray:
    """Parse delimited numeric text into an array, with errors that name the place.

    Parameters
    ----------
    text : str
        The rows, one per line (blank lines are skipped).
    source : str
        File name used in messages.
    delimiter : str
        Cell separator.
    expected_columns : int, optional
        Required number of columns (default: that of the first row).
    first_line : int
        Line number of the first line of ``text`` in the file (for messages).

    Returns
    -------
    array, shape (rows, columns)

    Raises
    ------
    ColumnCountError, NonNumericCellError, UnreadableFileError
    """
    if not text.strip():
        raise UnreadableFileError(f"{source}: holds no numeric rows")
    try:
        table = np.loadtxt(io.StringIO(text), delimiter=delimiter, ndmin=2)
    except ValueError:
        table = None
    if (
        table is not None
        and table.size
        and (expected_columns is None or table.shape[1] == expected_columns)
    ):
        return table
    # Slow path: find the first offending line and say what is wrong with it.
    width = expected_columns
    for offset, line in enumerate(text.splitlines()):
        if not line.strip():
            continue
        cells = line.rstrip("\r\n").split(delimiter)
        number = first_line + offset
        if width is None:
            width = len(cells)
        if len(cells) != width:
            raise ColumnCountError(
                f"{source}: line {number} has {len(cells)} columns, expected {width}"
            )
        for column, cell in enumerate(cells):
            try:
                float(cell)
            except ValueError:
                raise NonNumericCellError(
                    f"{source}: line {number}, column {column + 1} holds {cell.strip()!r}, not a number"
                ) from None
    if table is None or not table.size:
        raise UnreadableFileError(f"{source}: holds no numeric rows")
    return table  # pragma: no cover - loadtxt and the line check agree


#: Name of the optional label manifest of a directory dataset (columns ``file,label``, optional ``subject``).
MANIFEST_NAME = "manifest.csv"


@dataclass(frozen=True)
class LabelledFile:
    """A recording file of a directory dataset and its label.

    Attributes
    ----------
    path : Path
        The file.
    label : str
        From the manifest, else the first folder under the root, else ``unlabelled``.
    name : str
        Path relative to the root, without its suffix (``correct/rep01``).
    subject : str or None
        Who performed it, from the manifest's optional ``subject`` column (None without one,
        or where its cell is empty); grading protocols across people need it.
    """

    path: Path
    label: str
    name: str
    subject: str | None = None


def labelled_files(
    root: str | Path, suffixes: Sequence[str], manifest: str = MANIFEST_NAME
) -> tuple[list[LabelledFile], list[DroppedItem]]:
    """Recording files under ``root`` with their labels.

    Labels come from ``root/manifest.csv`` (header ``file,label``, paths
    relative to ``root``, and optionally a ``subject`` column naming who
    performed each recording) when it exists; otherwise from the first folder
    below ``root`` (``therapist/``, ``correct/``, ``erroneous/`` or any other
    name); files directly in ``root`` are ``unlabelled``.

    Parameters
    ----------
    root : path
        Dataset directory.
    suffixes : sequence of str
        File suffixes to collect, lower case with the dot (``.csv``).
    manifest : str
        Manifest file name.

    Returns
    -------
    files : list of LabelledFile, sorted by name
    dropped : list of DroppedItem
        Files of other types (named with their suffix), files the manifest
        does not list, and manifest rows whose file is missing.

    Raises
    ------
    DatasetError
        If ``root`` is not a directory; :class:`RecordingFormatError` for a
        malformed manifest.
    """
    root = Path(root)
    if not root.is_dir():
        raise DatasetError(f"dataset folder {str(root)!r} does not exist or is not a directory")
    suffixes = tuple(s.lower() for s in suffixes)
    candidates = sorted(
        p
        for p in root.rglob("*")
        if p.is_file()
        and p.relative_to(root).as_posix() != manifest
        and not any(part.startswith(".") for part in p.relative_to(root).parts)
    )
    found = [p for p in candidates if p.suffix.lower() in suffixes]
    dropped: list[DroppedItem] = []

    def name_of(path: Path) -> str:
        return path.relative_to(root).with_suffix("").as_posix()

    # nothing is ignored silently: an archive or a file of another type may hold recordings
    for path in candidates:
        if path.suffix.lower() not in suffixes:
            dropped.append(
                DroppedItem(
                    path.relative_to(root).as_posix(),
                    f"file type {path.suffix or '(none)'!r} is not read; this dataset reads "
                    f"{', '.join(suffixes)} files",
                )
            )

    manifest_path = root / manifest
    if not manifest_path.is_file():
        files = []
        for path in found:
            parts = path.relative_to(root).parts
            files.append(
                LabelledFile(path, parts[0] if len(parts) > 1 else "unlabelled", name_of(path))
            )
        return files, dropped
    try:
        with manifest_path.open(newline="", encoding="utf-8") as handle:
            rows = list(csv.reader(handle))
    except (OSError, UnicodeDecodeError) as error:
        raise UnreadableFileError(f"{manifest_path}: cannot be read ({error})") from None
    header = [cell.strip().lower() for cell in rows[0]] if rows else []
    if "file" not in header or "label" not in header:
        raise RecordingFormatError(
            f"{manifest_path}: the first row must name the columns 'file' and 'label', got {rows[:1]}"
        )
    file_column, label_column = header.index("file"), header.index("label")
    subject_column = header.index("subject") if "subject" in header else None
    labels: dict[Path, str] = {}
    subjects: dict[Path, str | None] = {}
    for number, row in enumerate(rows[1:], start=2):
        if not any(cell.strip() for cell in row):
            continue
        if len(row) != len(header):
            raise ColumnCountError(
                f"{manifest_path}: line {number} has {len(row)} columns, expected {len(header)}"
            )
        path = (root / row[file_column].strip()).resolve()
        labels[path] = row[label_column].strip()
        subjects[path] = (row[subject_column].strip() or None) if subject_column is not None else None
    files = []
    for path in found:
        label = labels.pop(path.resolve(), None)
        if label is None:
            dropped.append(DroppedItem(name_of(path), f"not listed in {manifest}"))
        else:
            files.append(LabelledFile(path, label, name_of(path), subjects[path.resolve()]))
    for path in labels:
        listed = (
            path.relative_to(root.resolve()).as_posix()
            if path.is_relative_to(root.resolve())
            else str(path)
        )
        dropped.append(
            DroppedItem(
                listed, f"listed in {manifest} but not found (or not a {'/'.join(suffixes)} file)"
            )
        )
    return files, dropped


# ------------------------------------------------------------------------------- settings

#: Main-motion signals for cropping: upper-arm elevation from hanging, or
#: humeral rotation relative to the start (direction from the data).
MOTIONS: tuple[str, ...] = ("elevation", "rotation")

#: The thorax markers, filled together as a rigid body.
TRUNK_MARKERS: tuple[str, ...] = ("C7", "T10", "CLAV", "STRN")

_SMOOTHING_FILTERS = ("savgol", "none")


@dataclass(frozen=True)
class MarkerPreprocessing:
    """Settings of the marker preprocessing steps (recorded with every model).

    Parameters
    ----------
    max_gap_s : float
        Longest arm-marker gap [s] filled by interpolation (also trunk gaps
        with fewer than three visible trunk markers).
    smoothing : {"savgol", "none"}
        Filter applied to marker positions before the IK.
    smoothing_window_s : float
        Savitzky-Golay window [s].
    smoothing_polyorder : int
        Savitzky-Golay polynomial order.
    resample_hz : float or None
        Resample to this rate [Hz] before the IK; None keeps the recording's rate.
    crop : bool
        Crop the concentric phase; False keeps the whole recording.
    onset_fraction : float
        Movement onset: the last still sample before the fastest rise, where
        the main motion's speed is below this fraction of its peak speed.
    rest_fraction : float
        An onset must also lie in the lowest ``rest_fraction`` of the rise, so
        that a pause half-way up does not count as the start.
    repetition_prominence : float
        A peak counts as the top of a repetition when its prominence and its
        rise are at least this fraction of the main motion's largest rise;
        the first one ends the crop.
    min_range_deg : float
        Smallest main-motion change [deg] from onset to peak; smaller crops are refused.
    max_cut_off_deg : float or None
        A recording that starts already moving is refused when its first
        sample lies more than this [deg] above the rest posture it returns to
        after the peak (a demonstration cut off well into the rise); None keeps them all.
    min_crop_samples : int
        Fewest samples of a crop; shorter ones are refused.
    """

    max_gap_s: float = 0.1
    smoothing: str = "savgol"
    smoothing_window_s: float = 0.1
    smoothing_polyorder: int = 3
    resample_hz: float | None = None
    crop: bool = True
    onset_fraction: float = 0.05
    rest_fraction: float = 0.25
    repetition_prominence: float = 0.5
    min_range_deg: float = 5.0
    max_cut_off_deg: float | None = 25.0
    min_crop_samples: int = 20

    def __post_init__(self) -> None:
        if self.smoothing not in _SMOOTHING_FILTERS:
            raise ConfigError(
                f"smoothing must be one of {_SMOOTHING_FILTERS}, got {self.smoothing!r}"
            )
        positive = {
            "max_gap_s": self.max_gap_s,
            "smoothing_window_s": self.smoothing_window_s,
            "min_crop_samples": self.min_crop_samples,
        }
        if self.resample_hz is not None:
            positive["resample_hz"] = self.resample_hz
        for key, value in positive.items():
            if not value > 0:
                raise ConfigError(f"{key} must be positive, got {value}")
        if self.smoothing_polyorder < 1:
            raise ConfigError(
                f"smoothing_polyorder must be at least 1, got {self.smoothing_polyorder}"
            )
        for key in ("onset_fraction", "rest_fraction", "repetition_prominence"):
            value = getattr(self, key)
            if not 0.0 < value < 1.0:
                raise ConfigError(f"{key} must lie strictly between 0 and 1, got {value}")
        if self.min_range_deg < 0:
            raise ConfigError(f"min_range_deg must not be negative, got {self.min_range_deg}")
        if self.max_cut_off_deg is not None and self.max_cut_off_deg < 0:
            raise ConfigError(f"max_cut_off_deg must not be negative, got {self.max_cut_off_deg}")

    def as_dict(self) -> dict[str, Any]:
        """The settings as plain, JSON-friendly values."""
        return asdict(self)


# ------------------------------------------------------------------------------- gaps


def occluded(points: np.ndarray) -> np.ndarray:
    """Occlusion mask: frames where a marker is exactly (0, 0, 0) or not finite.

    Parameters
    ----------
    points : array, shape (T, 3) or (T, k, 3)

    Returns
    -------
    array of bool, shape (T,) or (T, k)
    """
    points = np.asarray(points, dtype=float)
    return np.all(points == 0.0, axis=-1) | ~np.all(np.isfinite(points), axis=-1)


def gap_runs(missing: np.ndarray) -> list[tuple[int, int]]:
    """Runs of True in a boolean series, as ``(start, stop)`` index pairs (stop exclusive)."""
    missing = np.asarray(missing, dtype=bool)
    padded = np.concatenate([[False], missing, [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2])]


def fill_by_interpolation(
    points: np.ndarray, missing: np.ndarray, max_gap: int, name: str = "marker"
) -> tuple[np.ndarray, int]:
    """Fill short gaps of one marker by cubic-spline interpolation over its visible frames.

    Gaps touching the first or last frame hold the nearest visible position.

    Parameters
    ----------
    points : array, shape (T, 3)
    missing : array of bool, shape (T,)
    max_gap : int
        Longest gap [frames] that may be filled.
    name : str
        Marker name for messages.

    Returns
    -------
    filled : array, shape (T, 3)
    n_filled : int
        Number of frames filled.

    Raises
    ------
    UnfillableGapError
        If the marker is never visible or a gap is longer than ``max_gap``.
    """
    points = np.array(points, dtype=float, copy=True)
    missing = np.asarray(missing, dtype=bool)
    n_frames = points.shape[0]
    if not missing.any():
        return points, 0
    if missing.all():
        raise UnfillableGapError(f"marker {name} is occluded in all {n_frames} frames")
    runs = gap_runs(missing)
    for start, stop in runs:
        if stop - start > max_gap:
            raise UnfillableGapError(
                f"marker {name} is occluded for {stop - start} frames ({start}-{stop - 1}), "
                f"more than the {max_gap} frames gap filling allows (raise max_gap_s to fill it)"
            )
    visible = np.flatnonzero(~missing)
    frames = np.arange(n_frames)
    if visible.size >= 2:
        interpolant = CubicSpline(visible, points[visible], axis=0, extrapolate=False)
        inside = missing & (frames > visible[0]) & (frames < visible[-1])
        points[inside] = interpolant(frames[inside])
    points[: visible[0]] = points[visible[0]]
    points[visible[-1] + 1 :] = points[visible[-1]]
    return points, int(missing.sum())


#: A marker frame is a spike when it lies farther from the 5-frame running median
#: of its visible neighbours than SPIKE_FACTOR times the marker's median such
#: distance and more than SPIKE_FLOOR times the body's size (the spread of the
#: markers): a monotone motion equals its running median, so only glitches stand out.
SPIKE_FACTOR = 20.0
SPIKE_FLOOR = 0.01


def spikes(points: np.ndarray, missing: np.ndarray, floor: float) -> np.ndarray:
    """Frames where a marker jumps away from its neighbours for one or two frames.

    Parameters
    ----------
    points : array, shape (T, 3)
    missing : array of bool, shape (T,)
        Occluded frames; they are skipped, so a gap's edges are not taken for spikes.
    floor : float
        Smallest deviation [position units] that counts (see :data:`SPIKE_FLOOR`).

    Returns
    -------
    array of bool, shape (T,)
    """
    from scipy.ndimage import maximum_filter1d, median_filter

    points = np.asarray(points, dtype=float)
    found = np.zeros(points.shape[0], dtype=bool)
    hidden = np.asarray(missing, dtype=bool).copy()
    threshold = None
    # A spike also shifts its neighbours' running median, so only the largest deviation
    # of a neighbourhood is taken per pass; a two-frame glitch takes two passes.
    for _ in range(3):
        # each visible run on its own: a marker moves during a gap, so a gap's ends differ
        runs = [(a, b) for a, b in gap_runs(~hidden) if b - a >= 5]
        if not runs:
            break
        deviation = np.zeros(points.shape[0])
        for a, b in runs:
            window = points[a:b]
            deviation[a:b] = np.linalg.norm(window - median_filter(window, size=(5, 1), mode="nearest"), axis=1)
        if threshold is None:
            visible = np.concatenate([deviation[a:b] for a, b in runs])
            threshold = max(SPIKE_FACTOR * float(np.median(visible)), floor)
            if not threshold > 0:  # noise-free data and no body size: nothing to tell a spike by
                break
        peaks = (deviation > threshold) & (deviation == maximum_filter1d(deviation, size=5, mode="nearest"))
        if not peaks.any():
            break
        found |= peaks
        hidden |= peaks
    return found


def _kabsch(
    source: np.ndarray, target: np.ndarray, weights: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Rotations and translations mapping ``source`` onto ``target`` per frame.

    source, target: (F, k, 3); weights: (F, k) with 0 for markers to ignore.
    Returns R (F, 3, 3) and offset (F, 3) with ``target ~ source @ R^T + offset``.
    """
    w = weights[..., None]
    total = np.sum(w, axis=1)
    source_mean = np.sum(w * source, axis=1) / total
    target_mean = np.sum(w * target, axis=1) / total
    a = (source - source_mean[:, None]) * w
    b = target - target_mean[:, None]
    covariance = np.einsum("fki,fkj->fij", a, b)
    u, _, vt = np.linalg.svd(covariance)
    sign = np.sign(np.linalg.det(np.einsum("fij,fjk->fik", u, vt)))
    correction = np.ones((len(sign), 3))
    correction[:, 2] = sign
    rotation = np.einsum("fji,fj,fkj->fik", vt, correction, u)
    offset = target_mean - np.einsum("fij,fj->fi", rotation, source_mean)
    return rotation, offset


def rigid_template(
    positions: np.ndarray, missing: np.ndarray, max_frames: int = 200
) -> np.ndarray | None:
    """Mean shape of a marker cluster over the frames where all its markers are visible.

    Parameters
    ----------
    positions : array, shape (T, k, 3)
    missing : array of bool, shape (T, k)
    max_frames : int
        At most this many evenly spread complete frames are averaged.

    Returns
    -------
    array, shape (k, 3), or None if no frame shows every marker.
    """
    complete = np.flatnonzero(~np.any(missing, axis=1))
    if complete.size == 0:
        return None
    if complete.size > max_frames:
        complete = complete[np.linspace(0, complete.size - 1, max_frames).astype(int)]
    shapes = positions[complete]
    reference = np.broadcast_to(shapes[0], shapes.shape)
    rotation, offset = _kabsch(shapes, reference, np.ones(shapes.shape[:2]))
    aligned = np.einsum("fij,fkj->fki", rotation, shapes) + offset[:, None]
    return aligned.mean(axis=0)


def fill_rigid_body(
    positions: np.ndarray,
    missing: np.ndarray,
    names: Sequence[str],
    max_gap: int,
    template: np.ndarray | None = None,
) -> tuple[np.ndarray, dict[str, Any]]:
    """Fill occluded markers of a rigid cluster (the trunk) from the visible ones.

    Frame by frame, the template shape is fitted to the visible markers (at
    least three) and the hidden ones are read off it; frames with fewer than
    three visible markers are then interpolated over gaps up to ``max_gap``.

    Parameters
    ----------
    positions : array, shape (T, k, 3)
    missing : array of bool, shape (T, k)
    names : sequence of str, length k
        Marker names, for messages.
    max_gap : int
        Longest gap [frames] that interpolation may fill.
    template : array, shape (k, 3), optional
        Shape to fit; default :func:`rigid_template` of this recording (pass a
        template from other recordings of the same person when no frame of
        this one shows every marker).

    Returns
    -------
    filled : array, shape (T, k, 3)
    info : dict
        ``rigid_frames`` (frames filled by the rigid fit), ``interpolated``
        (frames per marker filled by interpolation), ``template`` ("own",
        "given" or "none").

    Raises
    ------
    UnfillableGapError
    """
    positions = np.array(positions, dtype=float, copy=True)
    missing = np.array(missing, dtype=bool, copy=True)
    info: dict[str, Any] = {"rigid_frames": 0, "interpolated": {}, "template": "none"}
    if not missing.any():
        return positions, info
    own = rigid_template(positions, missing)
    if own is not None:
        template, info["template"] = own, "own"
    elif template is not None:
        template, info["template"] = np.asarray(template, dtype=float), "given"
    n_visible = np.sum(~missing, axis=1)
    fit_frames = np.flatnonzero(np.any(missing, axis=1) & (n_visible >= 3))
    if template is not None and fit_frames.size:
        source = np.broadcast_to(template, (fit_frames.size, *template.shape))
        target = np.where(missing[fit_frames, :, None], 0.0, positions[fit_frames])
        weights = (~missing[fit_frames]).astype(float)
        rotation, offset = _kabsch(source, target, weights)
        fitted = np.einsum("fij,fkj->fki", rotation, source) + offset[:, None]
        hidden = missing[fit_frames]
        block = positions[fit_frames]
        block[hidden] = fitted[hidden]
        positions[fit_frames] = block
        missing[fit_frames] = False
        info["rigid_frames"] = int(fit_frames.size)
    for index, name in enumerate(names):
        if missing[:, index].any():
            try:
                positions[:, index], count = fill_by_interpolation(
                    positions[:, index], missing[:, index], max_gap, name
                )
            except UnfillableGapError as error:
                why = (
                    "no frame shows every marker of the rigid body, so there is no template to fit"
                    if template is None
                    else "fewer than 3 markers of the rigid body are visible there for a rigid fit"
                )
                raise UnfillableGapError(f"{error}; {why}") from None
            info["interpolated"][name] = count
    return positions, info


# ------------------------------------------------------------------------------- filters


def smooth(values: np.ndarray, rate_hz: float, window_s: float, polyorder: int) -> np.ndarray:
    """Savitzky-Golay smoothing along the first axis.

    Parameters
    ----------
    values : array, shape (T, ...)
    rate_hz : float
        Sampling rate [Hz].
    window_s : float
        Window [s], rounded to an odd number of samples (shrunk to fit short series).
    polyorder : int

    Returns
    -------
    array, shape of ``values``
    """
    n_frames = values.shape[0]
    window = int(round(window_s * rate_hz)) | 1
    window = max(window, (polyorder + 2) | 1)
    if window > n_frames:
        window = n_frames if n_frames % 2 else n_frames - 1
    if window <= polyorder:
        return np.array(values, dtype=float, copy=True)
    return savgol_filter(values, window, polyorder, axis=0, mode="interp")


def resample(t: np.ndarray, values: np.ndarray, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Values on a uniform grid of ``rate_hz`` from ``t[0]`` to ``t[-1]`` (cubic interpolation).

    Parameters
    ----------
    t : array, shape (T,)
        Strictly increasing time stamps [s].
    values : array, shape (T, ...)
    rate_hz : float

    Returns
    -------
    t_new : array, shape (T',)
    values_new : array, shape (T', ...)
    """
    t = np.asarray(t, dtype=float)
    t_new = t[0] + np.arange(int(np.floor((t[-1] - t[0]) * rate_hz + 1e-9)) + 1) / rate_hz
    degree = min(3, t.size - 1)
    spline = make_interp_spline(t, values, k=degree, axis=0)
    return t_new, spline(t_new)


# ------------------------------------------------------------------------------- cropping


def main_motion(q: np.ndarray, elevation: np.ndarray, motion: str) -> tuple[np.ndarray, int]:
    """The signal whose rise is the concentric phase, oriented to increase.

    Parameters
    ----------
    q : array, shape (T, 4)
        Arm angles [rad].
    elevation : array, shape (T,)
        Upper-arm elevation from hanging [rad].
    motion : {"elevation", "rotation"}
        ``elevation`` for raises (lateral, forward, backward, scaption);
        ``rotation`` for humeral rotation relative to the first sample, its
        sign taken from the larger excursion (people start from either end).

    Returns
    -------
    signal : array, shape (T,) [rad]
    direction : int
        +1, or -1 where the rotation was negated (external rotation first).
    """
    if motion == "elevation":
        return np.asarray(elevation, dtype=float), 1
    if motion == "rotation":
        relative = q[:, 2] - q[0, 2]
        direction = 1 if relative[int(np.argmax(np.abs(relative)))] >= 0 else -1
        return direction * relative, direction
    raise ConfigError(f"motion must be one of {MOTIONS}, got {motion!r}")


@dataclass(frozen=True)
class Crop:
    """The concentric phase of a recording, as sample indices.

    Attributes
    ----------
    start, stop : int
        The crop is ``start:stop`` (``stop - 1`` is the arrival at the peak).
    repetitions : int
        Number of repetitions (prominent peaks) found; the crop is the first.
    amplitude : float
        Main-motion change from onset to peak [rad].
    cut_off_start : bool
        The recording starts while already moving (no rest before onset).
    cut_off_end : bool
        The peak is the last sample (the recording may stop before the top).
    onset_above_rest : float
        Main-motion value at onset above the lowest value after the peak
        (the rest posture the lowering returns to) [rad], 0 if it does not
        come down; large for a recording cut off well into the rise.
    """

    start: int
    stop: int
    repetitions: int
    amplitude: float
    cut_off_start: bool
    cut_off_end: bool = False
    onset_above_rest: float = 0.0


def _largest_rise(signal: np.ndarray) -> float:
    """``max over i <= j of signal[j] - signal[i]``: the biggest upward excursion."""
    return float(np.max(signal - np.minimum.accumulate(signal)))


def concentric_phase(
    signal: np.ndarray,
    onset_fraction: float = 0.05,
    rest_fraction: float = 0.25,
    repetition_prominence: float = 0.5,
    min_range: float = np.deg2rad(5.0),
    min_samples: int = 20,
    name: str = "recording",
) -> Crop:
    """Onset to first peak of a rise-and-fall signal.

    A repetition's top is a peak whose prominence, and whose rise from the
    lowest sample before it, both reach ``repetition_prominence`` of the
    signal's largest rise (a peak on the last sample counts: a recording
    may end at the top). The crop ends at the first such peak. Before it,
    from the lowest point on, the onset is the last sample that is both still
    (speed below ``onset_fraction`` of the rise's peak speed) and low (in the
    lowest ``rest_fraction`` of the rise); the lowest point itself if there
    is none (a recording that starts cut off, already moving). The crop ends
    on arrival at the top: the first sample after the fastest rise that is
    still and within ``rest_fraction`` of the peak (so a hold at the top is
    left out), else the peak.

    Parameters
    ----------
    signal : array, shape (T,)
        Main-motion signal [rad], increasing during the concentric phase
        (:func:`main_motion`), already smooth.
    onset_fraction, rest_fraction, repetition_prominence : float
        See :class:`MarkerPreprocessing`.
    min_range : float
        Smallest accepted onset-to-peak change [rad].
    min_samples : int
        Fewest accepted samples in the crop.
    name : str
        Recording name for messages.

    Returns
    -------
    Crop

    Raises
    ------
    CropError
    """
    signal = np.asarray(signal, dtype=float)
    n_frames = signal.size
    if n_frames < min_samples:
        raise CropError(f"{name}: {n_frames} frame(s), fewer than the {min_samples} a crop needs")
    largest = _largest_rise(signal)
    threshold = max(repetition_prominence * largest, 1e-12)
    padded = np.concatenate([signal, [signal.min() - 1.0]])  # a peak on the last frame counts
    peaks, _ = find_peaks(padded, prominence=threshold)
    rises = signal[peaks] - np.minimum.accumulate(signal)[peaks] if peaks.size else np.zeros(0)
    tops = peaks[rises >= threshold]
    if tops.size:
        peak = int(tops[0])
    else:  # monotone rise, or nothing that looks like a repetition
        peak = int(np.argmax(signal - np.minimum.accumulate(signal)))
    repetitions = max(int(tops.size), 1)
    low = int(np.argmin(signal[: peak + 1]))
    rise = signal[low : peak + 1]
    amplitude = float(signal[peak] - signal[low])
    speed = np.gradient(rise) if rise.size > 1 else np.zeros(1)
    fastest = int(np.argmax(speed))
    still = speed[: fastest + 1] < onset_fraction * max(float(speed[fastest]), 1e-12)
    lowish = rise[: fastest + 1] - rise[0] <= rest_fraction * amplitude
    candidates = np.flatnonzero(still & lowish)
    onset = low + (int(candidates[-1]) if candidates.size else 0)
    cut_off_start = onset == 0 and not candidates.size
    # Arrival: the first still sample near the top after the fastest rise (a hold at
    # the top belongs to neither phase); the peak itself if the rise never settles.
    settled = (speed[fastest:] < onset_fraction * max(float(speed[fastest]), 1e-12)) & (
        rise[-1] - rise[fastest:] <= rest_fraction * amplitude
    )
    arrivals = np.flatnonzero(settled)
    top = low + fastest + int(arrivals[0]) if arrivals.size else peak
    stop = top + 1
    amplitude = float(signal[peak] - signal[onset])
    if amplitude < min_range:
        fall = float(signal[0] - signal.min())
        hint = ""
        if fall > 2.0 * max(amplitude, np.deg2rad(1.0)):
            hint = f" (the recording mostly holds a lowering: it falls {np.rad2deg(fall):.1f} deg from its start)"
        elif cut_off_start:
            hint = " (the recording starts cut off, already moving)"
        raise CropError(
            f"{name}: the main motion rises {np.rad2deg(amplitude):.1f} deg from onset (sample {onset}) "
            f"to peak (sample {peak}), less than min_range_deg = {np.rad2deg(min_range):.1f}{hint}"
        )
    if stop - onset < min_samples:
        raise CropError(
            f"{name}: the concentric phase from onset (sample {onset}) to peak (sample {top}) has "
            f"{stop - onset} samples, fewer than min_crop_samples = {min_samples}"
        )
    if peak == n_frames - 1 and not arrivals.size:
        # the top is the last sample and the rise never settled: the file stops mid-rise
        share = float(speed[-1]) / max(float(speed[fastest]), 1e-12)
        raise CropError(
            f"{name}: the recording ends while still rising: the main motion is highest on its last "
            f"sample ({np.rad2deg(signal[-1]):.1f} deg, {np.rad2deg(amplitude):.1f} deg above onset) "
            f"and still moving at {100 * share:.0f}% of its peak speed, more than onset_fraction = "
            f"{onset_fraction:g}; the recording was cut off before the top"
        )
    return Crop(
        start=onset,
        stop=stop,
        repetitions=repetitions,
        amplitude=amplitude,
        cut_off_start=cut_off_start,
        cut_off_end=peak == n_frames - 1,
        onset_above_rest=max(0.0, float(signal[onset] - np.min(signal[peak:]))),
    )


# ------------------------------------------------------------------------------- pipeline


@dataclass(frozen=True)
class ArmEpisode:
    """One marker episode in the arm joint space, cropped.

    Attributes
    ----------
    t : array, shape (T,)
        Time [s] from the crop's first sample.
    q : array, shape (T, 4)
        Arm angles [rad] (:data:`psmkit.kinematics.ARM_JOINTS`).
    trunk_tilt : array, shape (T,)
        Thorax tilt from vertical [rad].
    trunk_lean : array, shape (T, 2)
        The thorax's lean forward and sideways (away from the moving arm) [rad]
        (:func:`psmkit.kinematics.trunk_lean`, in the heading of the crop's first sample).
    side : str
        Moving arm.
    metadata : dict
        ``side``, ``crop_start``/``crop_stop`` (sample indices at the
        processing rate), ``crop_start_s``, ``repetitions`` and a note when
        only the first was taken, ``cut_off_start``, and ``preprocessing``
        (the recorded steps).
    """

    t: np.ndarray
    q: np.ndarray
    trunk_tilt: np.ndarray
    side: str
    metadata: dict[str, Any] = field(default_factory=dict)
    trunk_lean: np.ndarray | None = None

    def signals(self) -> dict[str, np.ndarray]:
        """The episode's signals for a :class:`~psmkit.Demonstration`: the tilt and, when known, the lean."""
        signals = {"trunk_tilt": self.trunk_tilt}
        if self.trunk_lean is not None:
            signals["trunk_lean_sagittal"] = self.trunk_lean[:, 0]
            signals["trunk_lean_frontal"] = self.trunk_lean[:, 1]
        return signals


def process_arm_episode(
    t: np.ndarray,
    markers: Mapping[str, np.ndarray],
    settings: MarkerPreprocessing,
    motion: str = "elevation",
    side: str = "auto",
    trunk_template: np.ndarray | None = None,
    vertical: Iterable[float] = (0.0, 0.0, 1.0),
    name: str = "recording",
) -> ArmEpisode:
    """Gap filling, smoothing, resampling, IK and cropping of one marker episode.

    Parameters
    ----------
    t : array, shape (T,)
        Frame times [s], uniformly spaced.
    markers : mapping of role to array, shape (T, 3)
        Raw positions keyed by :data:`psmkit.kinematics.MARKER_ROLES` names;
        occluded frames are (0, 0, 0) or NaN.
    settings : MarkerPreprocessing
    motion : {"elevation", "rotation"}
        Main motion for cropping (:func:`main_motion`).
    side : {"auto", "right", "left"}
        Moving arm; ``auto`` takes the wrist that travels further.
    trunk_template : array, shape (4, 3), optional
        Trunk marker shape (C7, T10, CLAV, STRN) from other recordings of
        the same person, used when no frame of this one shows all four.
    vertical : sequence of 3 floats
        Lab up direction.
    name : str
        Recording name for messages.

    Raises
    ------
    UnfillableGapError, CropError, MissingMarkerError
    """
    if motion not in MOTIONS:
        raise ConfigError(f"motion must be one of {MOTIONS}, got {motion!r}")
    t = np.asarray(t, dtype=float)
    n_frames = t.size
    minimum = max(settings.min_crop_samples, settings.smoothing_polyorder + 2)
    if n_frames < minimum:
        raise CropError(
            f"{name}: {n_frames} frame(s), fewer than the {minimum} a demonstration needs"
        )
    rate = float((n_frames - 1) / (t[-1] - t[0]))
    steps: list[dict[str, Any]] = []

    if side == "auto":
        side = detect_side(markers)
        steps.append(
            {"step": "detect_side", "side": side, "rule": "the wrist that travels further"}
        )
    prefix = "R" if side == "right" else "L"
    arm_roles = (f"{prefix}SHO", f"{prefix}ELB", f"{prefix}WRA", f"{prefix}WRB")
    missing_roles = [role for role in (*TRUNK_MARKERS, *arm_roles) if role not in markers]
    if missing_roles:
        raise MissingMarkerError(f"{name}: markers {missing_roles} are missing")

    max_gap = max(1, int(round(settings.max_gap_s * rate)))
    trunk = np.stack([np.asarray(markers[role], dtype=float) for role in TRUNK_MARKERS], axis=1)
    arm_points = {role: np.asarray(markers[role], dtype=float) for role in arm_roles}
    # One-frame marker glitches would pass for a peak of the motion and end the crop
    # early; they are treated as occlusions and filled like them.
    centres = [
        np.median(points[~occluded(points)], axis=0)
        for points in (*np.moveaxis(trunk, 1, 0), *arm_points.values())
        if (~occluded(points)).any()
    ]
    size = float(np.ptp(np.array(centres), axis=0).max()) if len(centres) > 1 else 0.0
    floor = SPIKE_FLOOR * size
    spiked: dict[str, list[int]] = {}
    trunk_missing = occluded(trunk)
    for index, role in enumerate(TRUNK_MARKERS):
        glitches = spikes(trunk[:, index], trunk_missing[:, index], floor)
        trunk_missing[:, index] |= glitches
        if glitches.any():
            spiked[role] = np.flatnonzero(glitches).tolist()
    arm_missing = {}
    for role, points in arm_points.items():
        hidden = occluded(points)
        glitches = spikes(points, hidden, floor)
        arm_missing[role] = hidden | glitches
        if glitches.any():
            spiked[role] = np.flatnonzero(glitches).tolist()
    if spiked:
        steps.append({"step": "despike", "frames": spiked, "factor": SPIKE_FACTOR, "floor": floor})
    try:
        trunk, trunk_info = fill_rigid_body(
            trunk, trunk_missing, TRUNK_MARKERS, max_gap, trunk_template
        )
    except UnfillableGapError as error:
        raise UnfillableGapError(f"{name}: trunk {error}") from None
    filled: dict[str, np.ndarray] = {role: trunk[:, i] for i, role in enumerate(TRUNK_MARKERS)}
    arm_filled: dict[str, int] = {}
    for role in arm_roles:
        try:
            filled[role], count = fill_by_interpolation(
                arm_points[role], arm_missing[role], max_gap, role
            )
        except UnfillableGapError as error:
            raise UnfillableGapError(f"{name}: {error}") from None
        if count:
            arm_filled[role] = count
    steps.append(
        {
            "step": "fill_gaps",
            "trunk_occluded_frames": {
                r: int(c) for r, c in zip(TRUNK_MARKERS, trunk_missing.sum(0)) if c
            },
            "trunk_rigid_frames": trunk_info["rigid_frames"],
            "trunk_template": trunk_info["template"],
            "trunk_interpolated": trunk_info["interpolated"],
            "arm_interpolated": arm_filled,
            "max_gap_frames": max_gap,
        }
    )

    roles = list(filled)
    stacked = np.stack([filled[role] for role in roles], axis=1)
    if settings.smoothing == "savgol":
        stacked = smooth(stacked, rate, settings.smoothing_window_s, settings.smoothing_polyorder)
        steps.append(
            {
                "step": "smooth",
                "filter": "savgol",
                "window_s": settings.smoothing_window_s,
                "polyorder": settings.smoothing_polyorder,
            }
        )
    if settings.resample_hz is not None:
        t, stacked = resample(t, stacked, settings.resample_hz)
        steps.append({"step": "resample", "from_hz": rate, "to_hz": settings.resample_hz})
    positions = {role: stacked[:, i] for i, role in enumerate(roles)}

    arm = arm_kinematics(positions, side=side, vertical=tuple(vertical))
    steps.append({"step": "inverse_kinematics", "convention": "arm joint convention (docs/data.md)", "side": side})

    metadata: dict[str, Any] = {"side": side}
    start, stop = 0, t.size
    if settings.crop:
        signal, direction = main_motion(arm.q, arm.elevation, motion)
        crop = concentric_phase(
            signal,
            onset_fraction=settings.onset_fraction,
            rest_fraction=settings.rest_fraction,
            repetition_prominence=settings.repetition_prominence,
            min_range=float(np.deg2rad(settings.min_range_deg)),
            min_samples=settings.min_crop_samples,
            name=name,
        )
        start, stop = crop.start, crop.stop
        above = float(np.rad2deg(crop.onset_above_rest))
        if (
            crop.cut_off_start
            and settings.max_cut_off_deg is not None
            and above > settings.max_cut_off_deg
        ):
            raise CropError(
                f"{name}: the recording starts cut off, already moving, {above:.1f} deg above the rest "
                f"posture it returns to, more than max_cut_off_deg = {settings.max_cut_off_deg}"
            )
        steps.append(
            {
                "step": "crop",
                "motion": motion,
                "direction": direction,
                "start": start,
                "stop": stop,
                "range_deg": float(np.rad2deg(crop.amplitude)),
            }
        )
        metadata.update(
            repetitions=crop.repetitions,
            cut_off_start=crop.cut_off_start,
            cut_off_end=crop.cut_off_end,
            onset_above_rest_deg=above,
            motion_direction=direction,
        )
        if crop.repetitions > 1:
            metadata["note"] = f"{crop.repetitions} repetitions found; the first was taken"
    metadata.update(
        crop_start=int(start),
        crop_stop=int(stop),
        crop_start_s=float(t[start] - t[0]),
        main_motion=motion,
        preprocessing=steps,
    )
    return ArmEpisode(
        t=t[start:stop] - t[start],
        q=arm.q[start:stop],
        trunk_tilt=arm.trunk_tilt[start:stop],
        side=side,
        metadata=metadata,
        trunk_lean=trunk_lean(arm.frame[start:stop], tuple(vertical)),
    )
