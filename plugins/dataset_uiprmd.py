"""The ``uiprmd`` dataset: UI-PRMD Vicon marker positions of the shoulder exercises.

UI-PRMD (Vakanski et al., Data 2018) is distributed by its publisher; point
``root`` at the unpacked folder, which holds::

    Segmented Movements/Vicon/Positions/mMM_sSS_eEE_positions.txt.gz
    Incorrect Segmented Movements/Vicon/Positions/mMM_sSS_eEE_positions_inc.txt.gz

Each file is gzip text, one frame per row at 100 Hz, 117 comma-separated
columns: the 39 Plug-in Gait markers (:data:`MARKERS`) x (x, y, z) in mm,
lab coordinates with z up. Occluded markers are stored as (0, 0, 0).

Per episode: gap filling (trunk as a rigid body, short arm gaps
interpolated), smoothing, optional resampling, the vector IK of
:mod:`psmkit.kinematics` and the concentric-phase crop
(:mod:`psmkit.preprocessing`). Labels: ``correct`` and ``erroneous``
(incorrect files); the first ``therapist_count`` kept correct episodes of
``therapist_subject`` (by episode number) are ``therapist``.
"""

from __future__ import annotations

import gzip
import re
import zlib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

import psmkit
from psmkit.errors import ConfigError, DatasetError, DemonstrationError
from psmkit.kinematics import ARM_JOINTS, SIDES
from psmkit.preprocessing import (
    TRUNK_MARKERS,
    ColumnCountError,
    MarkerPreprocessing,
    UnreadableFileError,
    empty_dataset_error,
    occluded,
    parse_numeric_table,
    process_arm_episode,
    rigid_template,
)

__all__ = [
    "MARKERS",
    "MOVEMENTS",
    "CORRECT_FOLDER",
    "INCORRECT_FOLDER",
    "read_positions",
    "UiprmdDataset",
]

#: The 39 markers of the Positions files, in column order (Plug-in Gait full body).
MARKERS: tuple[str, ...] = (
    "LFHD", "RFHD", "LBHD", "RBHD", "C7", "T10", "CLAV", "STRN", "RBAK",
    "LSHO", "LUPA", "LELB", "LFRM", "LWRA", "LWRB", "LFIN",
    "RSHO", "RUPA", "RELB", "RFRM", "RWRA", "RWRB", "RFIN",
    "LASI", "RASI", "LPSI", "RPSI",
    "LTHI", "LKNE", "LTIB", "LANK", "LHEE", "LTOE",
    "RTHI", "RKNE", "RTIB", "RANK", "RHEE", "RTOE",
)  # fmt: skip

#: Supported movements: description and the main motion the crop follows.
MOVEMENTS: dict[str, tuple[str, str]] = {
    "m07": ("standing shoulder abduction (lateral raise)", "elevation"),
    "m08": ("standing shoulder extension", "elevation"),
    "m09": ("standing shoulder internal-external rotation", "rotation"),
    "m10": ("standing shoulder scaption", "elevation"),
}

CORRECT_FOLDER = Path("Segmented Movements", "Vicon", "Positions")
INCORRECT_FOLDER = Path("Incorrect Segmented Movements", "Vicon", "Positions")
_FILE_NAME = re.compile(r"^(m\d\d)_s(\d\d)_e(\d\d)_positions(_inc)?\.txt\.gz$")
_INCLUDE = ("correct", "incorrect")
_COLUMNS = 3 * len(MARKERS)


def read_positions(path: str | Path) -> np.ndarray:
    """Read one Vicon Positions file.

    Parameters
    ----------
    path : path
        A ``*_positions*.txt.gz`` file.

    Returns
    -------
    array, shape (T, 39, 3)
        Marker positions [mm] in :data:`MARKERS` order; occluded markers are (0, 0, 0).

    Raises
    ------
    UnreadableFileError, ColumnCountError, NonNumericCellError
    """
    path = Path(path)
    try:
        with gzip.open(path, "rt", encoding="ascii") as handle:
            text = handle.read()
    except (OSError, EOFError, UnicodeDecodeError, zlib.error) as error:
        raise UnreadableFileError(f"{path.name}: cannot be read as gzip text ({error})") from None
    table = parse_numeric_table(text, path.name, delimiter=",", expected_columns=_COLUMNS)
    if table.shape[1] != _COLUMNS:  # pragma: no cover - parse_numeric_table checks
        raise ColumnCountError(f"{path.name}: {table.shape[1]} columns, expected {_COLUMNS}")
    return table.reshape(table.shape[0], len(MARKERS), 3)


@dataclass(frozen=True)
class _Episode:
    path: Path
    subject: int
    episode: int
    correct: bool

    @property
    def name(self) -> str:
        return self.path.name.split("_positions")[0] + ("" if self.correct else "_inc")


def _as_ints(values: Sequence[int] | int | None, what: str) -> list[int] | None:
    if values is None:
        return None
    if isinstance(values, int | np.integer):
        values = [values]
    try:
        result = sorted({int(v) for v in values})
    except (TypeError, ValueError):
        raise ConfigError(f"{what} must be a list of integers, got {values!r}") from None
    if any(v < 1 for v in result):
        raise ConfigError(f"{what} are numbered from 1, got {result}")
    return result


class UiprmdDataset(psmkit.DatasetSource):
    """UI-PRMD shoulder exercises from the Vicon Positions files.

    Parameters
    ----------
    root : str
        The dataset folder holding ``Segmented Movements/`` and
        ``Incorrect Segmented Movements/``.
    movement : {"m07", "m08", "m09", "m10"}
        Lateral raise, shoulder extension, humeral rotation, scaption.
    subjects : list of int, optional
        Subject numbers (default: all found).
    episodes : list of int, optional
        Episode numbers (default: all found).
    include : str or list of str
        ``correct``, ``incorrect`` or both (default).
    therapist_subject : int, optional
        Whose correct episodes train (default: the lowest subject number loaded).
    therapist_count : int
        How many of them, the first kept ones by episode number (0: none).
    side : {"auto", "right", "left"}
        Moving arm; ``auto`` takes the wrist that travels further, per episode.
    sample_rate : float
        Frame rate of the files [Hz].
    strict : bool
        Raise the first episode's error instead of dropping the episode.
    max_gap_s, smoothing, smoothing_window_s, smoothing_polyorder, resample_hz,
    crop, onset_fraction, rest_fraction, repetition_prominence, min_range_deg,
    max_cut_off_deg, min_crop_samples
        Preprocessing settings (:class:`psmkit.preprocessing.MarkerPreprocessing`).
    """

    name = "uiprmd"
    exercise_option = "movement"

    def __init__(
        self,
        *,
        root: str,
        movement: str = "m07",
        subjects: Sequence[int] | None = None,
        episodes: Sequence[int] | None = None,
        include: str | Sequence[str] = ("correct", "incorrect"),
        therapist_subject: int | None = None,
        therapist_count: int = 3,
        side: str = "auto",
        sample_rate: float = 100.0,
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
        if movement not in MOVEMENTS:
            raise ConfigError(
                f"uiprmd movement {movement!r} is not supported; the arm IK covers the shoulder "
                f"exercises {sorted(MOVEMENTS)} ("
                + ", ".join(f"{k}: {v[0]}" for k, v in MOVEMENTS.items())
                + ")"
            )
        include_list = [include] if isinstance(include, str) else list(include)
        if include_list == ["both"]:
            include_list = list(_INCLUDE)
        unknown = [item for item in include_list if item not in _INCLUDE]
        if unknown or not include_list:
            raise ConfigError(f"include must be 'correct', 'incorrect' or both, got {include!r}")
        if side != "auto" and side not in SIDES:
            raise ConfigError(f"side must be 'auto', 'right' or 'left', got {side!r}")
        if therapist_count < 0:
            raise ConfigError(f"therapist_count must not be negative, got {therapist_count}")
        if sample_rate <= 0:
            raise ConfigError(f"sample_rate must be positive, got {sample_rate}")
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
            root=str(root),
            movement=movement,
            subjects=_as_ints(subjects, "subjects"),
            episodes=_as_ints(episodes, "episodes"),
            include=[item for item in _INCLUDE if item in include_list],
            therapist_subject=None if therapist_subject is None else int(therapist_subject),
            therapist_count=int(therapist_count),
            side=side,
            sample_rate=float(sample_rate),
            strict=bool(strict),
            **self.preprocessing.as_dict(),
        )

    # -- discovery ----------------------------------------------------------------
    def _find(self) -> list[_Episode]:
        root = Path(self.options["root"])
        if not root.is_dir():
            raise DatasetError(
                f"uiprmd root {str(root)!r} does not exist or is not a directory; point root at the "
                f"unpacked UI-PRMD folder holding {str(CORRECT_FOLDER)!r} and {str(INCORRECT_FOLDER)!r}"
            )
        folders = {"correct": root / CORRECT_FOLDER, "incorrect": root / INCORRECT_FOLDER}
        wanted = self.options["include"]
        if not any(folders[kind].is_dir() for kind in wanted):
            raise DatasetError(
                f"uiprmd root {str(root)!r} holds none of the folders "
                + ", ".join(repr(str(folders[kind].relative_to(root))) for kind in wanted)
            )
        found = []
        for kind in wanted:
            folder = folders[kind]
            if not folder.is_dir():
                self.dropped.append(
                    psmkit.DroppedItem(str(folder.relative_to(root)), "folder not found")
                )
                continue
            for path in sorted(folder.iterdir()):
                match = _FILE_NAME.match(path.name)
                if match is None or match.group(1) != self.options["movement"]:
                    continue
                correct = match.group(4) is None
                if correct != (kind == "correct"):
                    continue
                found.append(_Episode(path, int(match.group(2)), int(match.group(3)), correct))
        return found

    def _select(self, found: list[_Episode]) -> list[_Episode]:
        subjects = self.options["subjects"]
        episodes = self.options["episodes"]
        present_subjects = sorted({e.subject for e in found})
        if subjects is None:
            subjects = present_subjects
        movement = self.options["movement"]
        for subject in subjects:
            if subject not in present_subjects:
                self.dropped.append(
                    psmkit.DroppedItem(
                        f"{movement}_s{subject:02d}", "no files of this subject were found"
                    )
                )
        chosen = [e for e in found if e.subject in subjects]
        if episodes is None:  # all found: nothing can be missing
            episodes = sorted({e.episode for e in chosen})
        else:  # requested episodes: say which files are not there
            for kind in self.options["include"]:
                correct = kind == "correct"
                suffix = "" if correct else "_inc"
                for subject in (s for s in subjects if s in present_subjects):
                    have = {
                        e.episode for e in chosen if e.subject == subject and e.correct == correct
                    }
                    for episode in episodes:
                        if episode not in have:
                            self.dropped.append(
                                psmkit.DroppedItem(
                                    f"{movement}_s{subject:02d}_e{episode:02d}{suffix}",
                                    "file not found",
                                )
                            )
        self.options["subjects"] = list(subjects)
        self.options["episodes"] = list(episodes)
        return sorted(
            (e for e in chosen if e.episode in episodes),
            key=lambda e: (e.subject, not e.correct, e.episode),
        )

    # -- loading ------------------------------------------------------------------
    def _drop(self, name: str, error: Exception) -> None:
        if self.options["strict"]:
            raise error
        reason = str(error)
        if reason.startswith(f"{name}: "):
            reason = reason[len(name) + 2 :]
        self.dropped.append(psmkit.DroppedItem(name, reason))

    def exercises(self) -> list[str]:
        """The shoulder movements with files under the root (by file name)."""
        root = Path(self.options["root"])
        found = set()
        for folder in (CORRECT_FOLDER, INCORRECT_FOLDER):
            if (root / folder).is_dir():
                for path in (root / folder).iterdir():
                    match = _FILE_NAME.match(path.name)
                    if match is not None and match.group(1) in MOVEMENTS:
                        found.add(match.group(1))
        return sorted(found)

    def load(self) -> list[psmkit.Demonstration]:
        """Read, preprocess and label the selected episodes.

        Raises
        ------
        DatasetError
            If the root is missing or nothing could be kept (the message lists why).
        """
        self.dropped = []
        episodes = self._select(self._find())
        if self.options["therapist_subject"] is None and self.options["subjects"]:
            self.options["therapist_subject"] = min(self.options["subjects"])
        motion = MOVEMENTS[self.options["movement"]][1]
        rate = self.options["sample_rate"]
        trunk_index = [MARKERS.index(m) for m in TRUNK_MARKERS]
        root = Path(self.options["root"])
        demos: list[psmkit.Demonstration] = []
        for subject in sorted({e.subject for e in episodes}):
            raw: dict[_Episode, np.ndarray] = {}
            for episode in (e for e in episodes if e.subject == subject):
                try:
                    raw[episode] = read_positions(episode.path)
                except DatasetError as error:
                    self._drop(episode.name, error)
            # A session's trunk marker shape, for episodes where no frame shows all four.
            trunks = [m[:, trunk_index] for m in raw.values() if m.shape[0] > 1]
            template = None
            if trunks:
                stacked = np.concatenate(trunks)
                template = rigid_template(stacked, occluded(stacked))
            for episode, markers in raw.items():
                t = np.arange(markers.shape[0]) / rate
                try:
                    processed = process_arm_episode(
                        t,
                        {name: markers[:, i] for i, name in enumerate(MARKERS)},
                        self.preprocessing,
                        motion=motion,
                        side=self.options["side"],
                        trunk_template=template,
                        name=episode.name,
                    )
                    metadata: dict[str, Any] = {
                        "dataset": "uiprmd",
                        "movement": self.options["movement"],
                        "exercise": self.options["movement"],
                        "subject": episode.subject,
                        "episode": episode.episode,
                        "correct": episode.correct,
                        "source_file": episode.path.relative_to(root).as_posix(),
                        "frames": int(markers.shape[0]),
                        **processed.metadata,
                    }
                    demos.append(
                        psmkit.Demonstration(
                            t=processed.t,
                            q=processed.q,
                            joint_names=ARM_JOINTS,
                            label="correct" if episode.correct else "erroneous",
                            signals=processed.signals(),
                            metadata=metadata,
                            name=episode.name,
                        )
                    )
                except (DatasetError, DemonstrationError) as error:
                    self._drop(episode.name, error)
        demos = self._label_therapist(demos)
        if not demos:
            raise empty_dataset_error(f"uiprmd {self.options['movement']} under {str(root)!r}", self.dropped)
        return demos

    def _label_therapist(self, demos: list[psmkit.Demonstration]) -> list[psmkit.Demonstration]:
        subject = self.options["therapist_subject"]
        count = self.options["therapist_count"]
        own = sorted(
            (d for d in demos if d.metadata["subject"] == subject and d.metadata["correct"]),
            key=lambda d: d.metadata["episode"],
        )
        chosen = {id(d) for d in own[:count]}
        return [
            d.with_(label="therapist", metadata={**d.metadata, "therapist": True})
            if id(d) in chosen
            else d
            for d in demos
        ]


def register(registry: psmkit.Registry) -> None:
    """Register the ``uiprmd`` dataset."""
    registry.add_dataset(UiprmdDataset)
