"""Fuzz: the ``uiprmd`` dataset on damaged Vicon Positions files.

A valid episode (a synthetic lateral raise) is damaged as text (cells,
rows cut at a row boundary or mid-row, markers zeroed for a stretch,
one-frame spikes, columns dropped) and then gzipped, or damaged as gzip
bytes. It is loaded, non-strict, beside a valid episode of the same
subject: the valid one is kept and the damaged one kept or dropped with a
reason.
"""

from __future__ import annotations

import gzip
import shutil
import tempfile
from pathlib import Path

import numpy as np
from conftest import run_case
from hypothesis import given
from hypothesis import strategies as st
from mutations import mutated_bytes, odd_text
from test_dataset_uiprmd import episode_path, lateral_raise, recording, write_positions

from psmkit_plugins.dataset_uiprmd import MARKERS, UiprmdDataset

_BASE = Path(tempfile.mkdtemp(prefix="fuzz_uiprmd_base_"))
write_positions(_BASE / "valid.txt.gz", recording(lateral_raise()))
GZ = (_BASE / "valid.txt.gz").read_bytes()
ROWS = gzip.decompress(GZ).decode().splitlines()
shutil.rmtree(_BASE, ignore_errors=True)


@st.composite
def damaged_text(draw: st.DrawFn) -> bytes:
    rows = [row.split(",") for row in ROWS]
    for _ in range(draw(st.integers(1, 3))):
        edit = draw(st.sampled_from(["cut_rows", "cut_mid_row", "cell", "zero_marker", "spike", "drop_column"]))
        if not rows:
            break
        frame = draw(st.integers(0, len(rows) - 1))
        if edit == "cut_rows":
            rows = rows[:frame] if draw(st.booleans()) else rows[frame:]
        elif edit == "cut_mid_row":
            rows = rows[: frame + 1]
            rows[-1] = rows[-1][: draw(st.integers(0, len(rows[-1])))]
        elif edit == "cell" and rows[frame]:
            rows[frame][draw(st.integers(0, len(rows[frame]) - 1))] = draw(odd_text).replace("\n", " ").replace(",", ";")
        elif edit == "cell":
            pass  # an emptied row has no cell to damage
        elif edit in ("zero_marker", "spike"):
            marker = draw(st.integers(0, len(MARKERS) - 1))
            length = draw(st.integers(1, 60)) if edit == "zero_marker" else 1
            for row in rows[frame : frame + length]:
                for axis in range(3):
                    column = 3 * marker + axis
                    if column < len(row):
                        row[column] = "0" if edit == "zero_marker" else f"{float(row[column] or 0) + draw(st.floats(-2000, 2000)):.3f}"
        else:
            column = draw(st.integers(0, 116))
            for row in rows:
                if column < len(row):
                    del row[column]
    text = "\n".join(",".join(row) for row in rows) + "\n"
    return gzip.compress(text.encode("utf-8", "surrogatepass"), compresslevel=1)


files = st.one_of(damaged_text(), damaged_text(), mutated_bytes(GZ, hot=64))


@given(payload=files, strict=st.booleans())
def test_damaged_episodes_are_kept_or_dropped_with_a_reason(payload, strict):
    root = Path(tempfile.mkdtemp(prefix="fuzz_uiprmd_"))
    try:
        valid = episode_path(root, "m07", 1, 1)
        valid.parent.mkdir(parents=True)
        valid.write_bytes(GZ)
        episode_path(root, "m07", 1, 2).write_bytes(payload)

        def load():
            dataset = UiprmdDataset(root=str(root), include="correct", strict=strict)
            demos = dataset.load()
            kept = {d.name for d in demos}
            assert "m07_s01_e01" in kept
            assert kept | {d.name for d in dataset.dropped} == {"m07_s01_e01", "m07_s01_e02"}
            for demo in demos:
                assert np.all(np.isfinite(demo.q)) and demo.n_samples >= 20

        run_case("uiprmd", load)
    finally:
        shutil.rmtree(root, ignore_errors=True)
