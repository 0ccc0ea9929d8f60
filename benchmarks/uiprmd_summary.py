"""What the ``uiprmd`` loader keeps of a UI-PRMD folder, movement by movement.

Prints, for each movement, how many episodes were kept (by label and by
subject), each dropped episode with its reason, and a sanity line of the
angles (start abduction, peak elevation, trunk tilt change) in degrees.

Usage::

    python benchmarks/uiprmd_summary.py ROOT [--movements m07 m08] [--subjects 1 2 3]

ROOT is the unpacked dataset folder holding ``Segmented Movements/`` and
``Incorrect Segmented Movements/``.
"""

from __future__ import annotations

import argparse
import collections
import time

import numpy as np

import psmkit
from psmkit.kinematics import arm_elevation


def summarise(root: str, movement: str, subjects: list[int] | None) -> None:
    registry = psmkit.load_registry(autoload=False)
    source = registry.create("dataset", "uiprmd", root=root, movement=movement, subjects=subjects)
    started = time.perf_counter()
    try:
        demos = source.load()
    except psmkit.DatasetError as error:
        print(f"{movement}: nothing kept ({error})")
        return
    seconds = time.perf_counter() - started
    labels = collections.Counter(d.label for d in demos)
    by_subject = collections.Counter(d.metadata["subject"] for d in demos)
    total = len(demos) + len(source.dropped)
    print(
        f"{movement}: kept {len(demos)} of {total} episodes in {seconds:.1f} s  "
        + "  ".join(f"{label} {count}" for label, count in sorted(labels.items()))
    )
    print(
        "  kept per subject: " + ", ".join(f"s{s:02d} {n}" for s, n in sorted(by_subject.items()))
    )
    sides = collections.Counter(d.metadata["side"] for d in demos)
    notes = sum("note" in d.metadata for d in demos)
    cut = sum(bool(d.metadata.get("cut_off_start")) for d in demos)
    print(
        f"  sides: {dict(sides)}; several repetitions (first taken): {notes}; start cut off (kept): {cut}"
    )
    start_abduction = np.rad2deg([d.q[0, 0] for d in demos])
    peak_elevation = np.rad2deg([arm_elevation(d.q).max() for d in demos])
    tilt_change = np.rad2deg(
        [d.signals["trunk_tilt"][-1] - d.signals["trunk_tilt"][0] for d in demos]
    )
    rotation = np.rad2deg([np.ptp(d.q[:, 2]) for d in demos])

    def spread(values: np.ndarray) -> str:
        low, mid, high = np.percentile(values, [5, 50, 95])
        return f"{mid:.0f} [{low:.0f}, {high:.0f}]"

    print(
        "  degrees, median [5%, 95%]: start abduction "
        + spread(start_abduction)
        + ", peak elevation "
        + spread(peak_elevation)
        + ", humeral rotation range "
        + spread(rotation)
        + ", trunk tilt change "
        + spread(tilt_change)
    )
    for item in source.dropped:
        print(f"  dropped {item.name}: {item.reason}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("root", help="the UI-PRMD folder")
    parser.add_argument("--movements", nargs="+", default=["m07", "m08", "m09", "m10"])
    parser.add_argument("--subjects", nargs="+", type=int, default=None)
    arguments = parser.parse_args()
    for movement in arguments.movements:
        summarise(arguments.root, movement, arguments.subjects)


if __name__ == "__main__":
    main()
