"""The ``c3d`` dataset: C3D marker recordings through ezc3d.

A directory of ``.c3d`` files, one demonstration per file, labelled like the
``files`` dataset (``manifest.csv`` with ``file,label`` and an optional ``subject``, else the first
folder: ``therapist/``, ``correct/``, ``erroneous/``). Markers are found by
name: ``marker_names`` maps the IK's roles (:data:`psmkit.kinematics.MARKER_ROLES`:
C7, T10, CLAV, STRN, R/L SHO, ELB, WRA, WRB) to the labels in the files,
Plug-in Gait names by default; a subject prefix such as ``Jane:RSHO`` is
ignored. Occluded samples (NaN in ezc3d, or exactly (0, 0, 0)) are filled,
then the positions are smoothed, optionally resampled, turned into arm
angles and cropped to the concentric phase, as for ``uiprmd``
(:mod:`psmkit.preprocessing`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

import psmkit
from psmkit.errors import ConfigError, DatasetError, DemonstrationError
from psmkit.kinematics import ARM_JOINTS, MARKER_ROLES, PLUG_IN_GAIT_NAMES, SIDES
from psmkit.preprocessing import (
    MOTIONS,
    MarkerPreprocessing,
    MissingMarkerError,
    UnreadableFileError,
    empty_dataset_error,
    labelled_files,
    process_arm_episode,
)
from psmkit.sandbox import ChildFailure, run_in_child
from psmkit_plugins.c3d_format import read_c3d_header

__all__ = ["read_c3d_markers", "C3dDataset"]

_AXES = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}


#: Limits of the child process that runs ezc3d on one file: a base plus an
#: allowance per byte of the file (a valid file takes milliseconds and a few
#: times its size in memory; a malformed one may loop or allocate gigabytes).
READ_TIMEOUT_S = 20.0
READ_TIMEOUT_S_PER_MB = 2.0
READ_MEMORY_BYTES = 2**30
READ_MEMORY_PER_FILE_BYTE = 64


def _ezc3d_points(path: str) -> tuple[dict[str, Any], bytes]:
    """In the child process: ezc3d's points, labels, units and rate of one file."""
    import ezc3d

    recording = ezc3d.c3d(path)
    point = recording["parameters"]["POINT"]
    points = np.ascontiguousarray(recording["data"]["points"], dtype="<f8")
    document = {
        "labels": [str(label) for label in point["LABELS"]["value"]],
        "units": [str(unit) for unit in point.get("UNITS", {}).get("value", [])],
        "rate_hz": float(recording["header"]["points"]["frame_rate"]),
        "shape": list(points.shape),
    }
    return document, points.tobytes()


def read_c3d_markers(
    path: str | Path, marker_names: Mapping[str, str] | None = None
) -> tuple[np.ndarray, dict[str, np.ndarray], dict[str, Any]]:
    """Marker trajectories of the IK's roles from one C3D file.

    The header is checked against the file's size first
    (:func:`~psmkit_plugins.c3d_format.read_c3d_header`), then ezc3d reads
    the file in a child process limited in time and memory
    (:func:`psmkit.sandbox.run_in_child`), so a malformed file cannot hang,
    exhaust the memory of or crash the process that loads it.

    Parameters
    ----------
    path : path
        A ``.c3d`` file.
    marker_names : mapping of role to label, optional
        Labels of the roles in the file (default :data:`~psmkit.kinematics.PLUG_IN_GAIT_NAMES`).

    Returns
    -------
    t : array, shape (T,)
        Frame times [s] from the point rate.
    markers : dict of role to array, shape (T, 3)
        Positions in the file's unit; NaN where occluded. Roles whose label
        is not in the file are left out.
    info : dict
        ``rate_hz``, ``units``, ``labels`` (all labels in the file).

    Raises
    ------
    UnreadableFileError
        If the header is malformed or the file shorter than it declares
        (truncated), if ezc3d fails, runs out of time or memory or crashes
        on it, returns fewer frames than declared, or finds no points.
    """
    path = Path(path)
    names = dict(PLUG_IN_GAIT_NAMES if marker_names is None else marker_names)
    header = read_c3d_header(path)
    size_mb = path.stat().st_size / 2**20
    try:
        document, payload = run_in_child(
            _ezc3d_points,
            (str(path),),
            timeout_s=READ_TIMEOUT_S + READ_TIMEOUT_S_PER_MB * size_mb,
            memory_bytes=READ_MEMORY_BYTES + READ_MEMORY_PER_FILE_BYTE * path.stat().st_size,
        )
    except ChildFailure as failure:
        raise UnreadableFileError(
            f"{path.name}: not a readable C3D file: ezc3d {failure}; the file is malformed"
        ) from None
    shape = tuple(int(n) for n in document["shape"])
    if len(shape) != 3 or 8 * math.prod(shape) != len(payload):
        raise UnreadableFileError(f"{path.name}: the C3D reader returned points of shape {shape}")
    points = np.frombuffer(payload, dtype="<f8").reshape(shape)
    labels = [label.strip() for label in document["labels"]]
    if shape[1] == 0 or shape[2] == 0 or shape[0] < 3:
        raise UnreadableFileError(f"{path.name}: the C3D file holds no marker points")
    if shape[2] < header.frames:
        # ezc3d returns the frames it found without an error: a cut file would pass as shorter
        raise UnreadableFileError(
            f"{path.name}: not a readable C3D file: truncated: ezc3d read {shape[2]} of the {header.frames} frames the header declares"
        )
    rate = float(document["rate_hz"])
    if not rate > 0:
        raise UnreadableFileError(
            f"{path.name}: the C3D point rate is {rate}, not a positive number"
        )
    if len(labels) < shape[1]:
        raise UnreadableFileError(
            f"{path.name}: {shape[1]} points but only {len(labels)} labels in POINT:LABELS"
        )
    units = document["units"]
    bare = [label.split(":")[-1] for label in labels]
    markers: dict[str, np.ndarray] = {}
    for role, label in names.items():
        key = label.split(":")[-1]
        if key in bare:
            markers[role] = points[:3, bare.index(key), :].T.copy()
    t = np.arange(shape[2]) / rate
    info = {"rate_hz": rate, "units": str(units[0]) if len(units) else "", "labels": labels}
    return t, markers, info


class C3dDataset(psmkit.DatasetSource):
    """Arm demonstrations from a directory of C3D marker files.

    Parameters
    ----------
    path : str
        Directory of ``.c3d`` files (labels from ``manifest.csv`` or folders).
    motion : {"elevation", "rotation"}
        Main motion for cropping: upper-arm elevation (raises: lateral,
        forward, backward, scaption) or humeral rotation from the start.
    marker_names : mapping of role to label, optional
        Labels in the files for :data:`~psmkit.kinematics.MARKER_ROLES`;
        roles not given keep their Plug-in Gait name.
    side : {"auto", "right", "left"}
        Moving arm; ``auto`` takes the wrist that travels further.
    vertical_axis : {"x", "y", "z"}
        The lab's up axis, for the trunk tilt.
    strict : bool
        Raise the first file's error instead of dropping the file.
    max_gap_s, smoothing, smoothing_window_s, smoothing_polyorder, resample_hz,
    crop, onset_fraction, rest_fraction, repetition_prominence, min_range_deg,
    max_cut_off_deg, min_crop_samples
        Preprocessing settings (:class:`psmkit.preprocessing.MarkerPreprocessing`).
    """

    name = "c3d"

    def __init__(
        self,
        *,
        path: str,
        motion: str = "elevation",
        marker_names: Mapping[str, str] | None = None,
        side: str = "auto",
        vertical_axis: str = "z",
        strict: bool = False,
        max_gap_s: float = 0.1,
        smoothing: str = "savgol",
        smoothing_window_s: float = 0.1,
        smoothing_polyorder: int = 3,
        resample_hz: float | None = None,
        crop: bool = True,
        onset_fraction: float = 0.05,
        rest_fraction: float = 0.25,
        repetition_prominence: float = 0.5,
        min_range_deg: float = 5.0,
        max_cut_off_deg: float | None = 25.0,
        min_crop_samples: int = 20,
    ) -> None:
        if motion not in MOTIONS:
            raise ConfigError(f"c3d motion must be one of {MOTIONS}, got {motion!r}")
        if side != "auto" and side not in SIDES:
            raise ConfigError(f"side must be 'auto', 'right' or 'left', got {side!r}")
        if vertical_axis not in _AXES:
            raise ConfigError(
                f"vertical_axis must be one of {sorted(_AXES)}, got {vertical_axis!r}"
            )
        names = dict(PLUG_IN_GAIT_NAMES)
        unknown = sorted(set(marker_names or {}) - set(MARKER_ROLES))
        if unknown:
            raise ConfigError(
                f"marker_names has unknown roles {unknown}; the roles are {list(MARKER_ROLES)}"
            )
        names.update({str(k): str(v) for k, v in (marker_names or {}).items()})
        self.preprocessing = MarkerPreprocessing(
            max_gap_s=max_gap_s,
            smoothing=smoothing,
            smoothing_window_s=smoothing_window_s,
            smoothing_polyorder=smoothing_polyorder,
            resample_hz=resample_hz,
            crop=crop,
            onset_fraction=onset_fraction,
            rest_fraction=rest_fraction,
            repetition_prominence=repetition_prominence,
            min_range_deg=min_range_deg,
            max_cut_off_deg=max_cut_off_deg,
            min_crop_samples=min_crop_samples,
        )
        super().__init__(
            path=str(path),
            motion=motion,
            marker_names=names,
            side=side,
            vertical_axis=vertical_axis,
            strict=bool(strict),
            **self.preprocessing.as_dict(),
        )

    def _drop(self, name: str, error: Exception) -> None:
        if self.options["strict"]:
            raise error
        self.dropped.append(psmkit.DroppedItem(name, str(error)))

    def load(self) -> list[psmkit.Demonstration]:
        """Read, preprocess and label every C3D file.

        Raises
        ------
        DatasetError
            If the folder is missing or nothing could be kept (the message lists why).
        """
        self.dropped = []
        root = Path(self.options["path"])
        files, dropped = labelled_files(root, (".c3d",))
        self.dropped.extend(dropped)
        names = self.options["marker_names"]
        demos: list[psmkit.Demonstration] = []
        for item in files:
            try:
                t, markers, info = read_c3d_markers(item.path, names)
                side = self.options["side"]
                arms = {p: [f"{p}{m}" for m in ("SHO", "ELB", "WRA", "WRB")] for p in ("R", "L")}
                absent = [role for role in ("C7", "T10", "CLAV", "STRN") if role not in markers]
                if side == "auto":
                    # An arm with none of its markers is unmarked; one with some is incomplete.
                    marked = [p for p in ("R", "L") if any(r in markers for r in arms[p])]
                    for p in marked or ["R", "L"]:
                        absent += [role for role in arms[p] if role not in markers]
                    if len(marked) == 1:
                        side = "right" if marked == ["R"] else "left"
                else:
                    absent += [role for role in arms[side[0].upper()] if role not in markers]
                if absent:
                    labels = ", ".join(names[role] for role in absent)
                    raise MissingMarkerError(
                        f"{item.path.name}: markers {labels} (roles {absent}) are not in the file; "
                        f"it has {info['labels']}. Map the roles with the option marker_names"
                    )
                processed = process_arm_episode(
                    t,
                    markers,
                    self.preprocessing,
                    motion=self.options["motion"],
                    side=side,
                    vertical=_AXES[self.options["vertical_axis"]],
                    name=item.path.name,
                )
                demos.append(
                    psmkit.Demonstration(
                        t=processed.t,
                        q=processed.q,
                        joint_names=ARM_JOINTS,
                        label=item.label,
                        signals=processed.signals(),
                        metadata={
                            "dataset": "c3d",
                            "source_file": item.path.relative_to(root).as_posix(),
                            "rate_hz": info["rate_hz"],
                            "units": info["units"],
                            "frames": int(t.size),
                            **processed.metadata,
                            **({} if item.subject is None else {"subject": item.subject}),
                        },
                        name=item.name,
                    )
                )
            except (DatasetError, DemonstrationError) as error:
                self._drop(item.name, error)
        if not demos:
            raise empty_dataset_error(f"c3d folder {str(root)!r}", self.dropped, "no .c3d files found")
        return demos

    @classmethod
    def example(cls, directory: Path) -> dict[str, Any]:
        """Write a small folder of C3D files under ``directory``; return the options that load it.

        Lateral raises of a synthetic arm (:func:`psmkit.kinematics.markers_from_angles`,
        Plug-in Gait labels, millimetres, 100 Hz), labelled by folder:
        ``therapist/`` three, ``correct/`` two (one with the left arm and a
        subject prefix on the labels), ``erroneous/`` two whose raise stops at 60 % of the range.
        """
        from psmkit.kinematics import markers_from_angles
        from psmkit.testing import raise_motion

        directory = Path(directory)
        for label, index, reach, side in (
            ("therapist", 1, 1.0, "right"), ("therapist", 2, 1.02, "right"), ("therapist", 3, 0.98, "right"),
            ("correct", 1, 1.0, "right"), ("correct", 2, 0.97, "left"),
            ("erroneous", 1, 0.6, "right"), ("erroneous", 2, 0.62, "right"),
        ):  # fmt: skip
            q = raise_motion(0.2 + 1.8 * reach, rest=40, rise=100, hold=10, lower=True, tail=30)
            markers = markers_from_angles(q, side=side, scale=1000.0)
            labels = {role: f"Subject:{role}" for role in markers} if side == "left" else None
            write_c3d(directory / label / f"rep{index:02d}.c3d", markers, labels=labels)
        return {"path": str(directory)}


def write_c3d(
    path: str | Path,
    markers: Mapping[str, np.ndarray],
    labels: Mapping[str, str] | None = None,
    rate: float = 100.0,
    units: str = "mm",
) -> Path:
    """Write markers to a C3D file with ezc3d.

    ``markers`` maps names to positions, shape (T, 3), in ``units``; NaN marks
    occluded samples. ``labels`` renames markers in the file (e.g. a subject
    prefix, ``Jane:RSHO``). ``rate`` is the point rate [Hz]. The parent folders
    are created. Returns the path.
    """
    import ezc3d

    path = Path(path)
    names = list(markers)
    labels = labels or {}
    recording = ezc3d.c3d()
    recording["parameters"]["POINT"]["RATE"]["value"] = [rate]
    recording["parameters"]["POINT"]["LABELS"]["value"] = tuple(labels.get(n, n) for n in names)
    recording["parameters"]["POINT"]["UNITS"]["value"] = [units]
    n_frames = markers[names[0]].shape[0]
    points = np.ones((4, len(names), n_frames))
    for index, name in enumerate(names):
        points[:3, index, :] = np.asarray(markers[name]).T
    recording["data"]["points"] = points
    path.parent.mkdir(parents=True, exist_ok=True)
    recording.write(str(path))
    return path


def register(registry: psmkit.Registry) -> None:
    """Register the ``c3d`` dataset."""
    registry.add_dataset(C3dDataset)
