"""Fuzz: the ``files`` dataset on mutated CSV and NPZ files.

A valid CSV and a valid NPZ demonstration are damaged byte by byte (NPZ
headers and zip structures first), or cell by cell for CSV. Each damaged
file is read alone (success or a psmkit error) and in a non-strict load
beside a valid file, which must keep the valid one and account for the
damaged one: kept, or in ``dropped`` with its reason.
"""

from __future__ import annotations

import io
import shutil
import tempfile
from pathlib import Path

import numpy as np
from conftest import run_case
from hypothesis import given
from hypothesis import strategies as st
from mutations import mutated_bytes, odd_text

from psmkit_plugins.dataset_files import FilesDataset, read_demonstration_file

JOINTS = ("shoulder_abduction", "shoulder_flexion", "shoulder_int_rotation", "elbow_flexion")
T = np.arange(40) / 50.0
Q = np.column_stack([0.2 + 1.2 * T, 0.1 + 0 * T, 0.3 + 0.1 * T, 0.4 + 0.2 * T])
TILT = 0.05 * T

CSV = "t," + ",".join(JOINTS) + ",trunk_tilt\n" + "\n".join(
    ",".join(f"{v:.6g}" for v in row) for row in np.column_stack([T, Q, TILT])
) + "\n"


def _npz(compressed: bool) -> bytes:
    buffer = io.BytesIO()
    save = np.savez_compressed if compressed else np.savez
    save(buffer, t=T, q=Q, joint_names=np.array(JOINTS), trunk_tilt=TILT)
    return buffer.getvalue()


NPZ = {False: _npz(False), True: _npz(True)}


@st.composite
def mutated_csv(draw: st.DrawFn) -> bytes:
    if draw(st.booleans()):
        return draw(mutated_bytes(CSV.encode(), hot=200))
    rows = [line.split(",") for line in CSV.splitlines()]
    for _ in range(draw(st.integers(1, 4))):
        row = draw(st.integers(0, len(rows) - 1))
        edit = draw(st.sampled_from(["cell", "drop_cell", "add_cell", "drop_row", "dup_row"]))
        if edit == "cell" and rows[row]:
            rows[row][draw(st.integers(0, len(rows[row]) - 1))] = draw(odd_text).replace("\n", " ")
        elif edit == "cell":
            pass  # an emptied row has no cell to damage
        elif edit == "drop_cell" and rows[row]:
            rows[row].pop(draw(st.integers(0, len(rows[row]) - 1)))
        elif edit == "add_cell":
            rows[row].append(draw(odd_text).replace("\n", " "))
        elif edit == "drop_row":
            rows.pop(row)
        else:
            rows.insert(row, list(rows[row]))
        if not rows:
            break
    return ("\n".join(",".join(r) for r in rows) + "\n").encode("utf-8", "surrogatepass")


files = st.one_of(
    st.tuples(st.just(".csv"), mutated_csv()),
    st.tuples(st.just(".npz"), st.booleans().flatmap(lambda c: mutated_bytes(NPZ[c], hot=400))),
)


@given(item=files, units=st.sampled_from(["rad", "deg"]), strict=st.booleans())
def test_damaged_files_are_kept_or_dropped_with_a_reason(item, units, strict):
    suffix, payload = item
    folder = Path(tempfile.mkdtemp(prefix="fuzz_files_"))
    try:
        (folder / "correct").mkdir()
        (folder / "correct" / f"damaged{suffix}").write_bytes(payload)
        (folder / "therapist").mkdir()
        (folder / "therapist" / "valid.csv").write_text(CSV)

        def read_alone():
            read_demonstration_file(folder / "correct" / f"damaged{suffix}", units=units, signals=["trunk_tilt"])

        run_case("files (one file)", read_alone)

        def load_folder():
            dataset = FilesDataset(path=str(folder), units=units, signals=["trunk_tilt"], strict=strict)
            demos = dataset.load()
            names = {d.name for d in demos} | {d.name for d in dataset.dropped}
            assert names == {"correct/damaged", "therapist/valid"}, names  # nothing lost
            reasons = {d.name: d.reason for d in dataset.dropped}
            if units == "rad" and "therapist/valid" in reasons:
                # only a tie of joint sets (the damaged header renames a joint) may drop it
                assert reasons["therapist/valid"].startswith("joints "), reasons

        run_case("files (folder)", load_folder)
    finally:
        shutil.rmtree(folder, ignore_errors=True)
