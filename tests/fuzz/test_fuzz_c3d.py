"""Fuzz: the ``c3d`` dataset on mutated C3D files.

A valid C3D file of a synthetic lateral raise is damaged, most edits in its
header and parameter blocks, some anywhere, some cutting it short. Each is
loaded non-strict beside a valid file. ezc3d runs in a limited child
process; here its limits are lowered (3 s, 512 MiB) so that the hangs and
runaway allocations the mutations provoke cost little.
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest
from conftest import NOTES, run_case
from hypothesis import given
from hypothesis import strategies as st
from mutations import mutated_bytes
from test_dataset_c3d import lateral_raise, write_c3d

import psmkit_plugins.dataset_c3d as dataset_c3d
from psmkit.kinematics import markers_from_angles
from psmkit_plugins.dataset_c3d import C3dDataset

_BASE = Path(tempfile.mkdtemp(prefix="fuzz_c3d_base_"))
write_c3d(_BASE / "valid.c3d", markers_from_angles(lateral_raise(), scale=1000.0))
VALID = (_BASE / "valid.c3d").read_bytes()
shutil.rmtree(_BASE, ignore_errors=True)
HEADER_AND_PARAMETERS = 3 * 512


@pytest.fixture(autouse=True, scope="module")
def quick_limits():
    saved = (dataset_c3d.READ_TIMEOUT_S, dataset_c3d.READ_TIMEOUT_S_PER_MB, dataset_c3d.READ_MEMORY_BYTES)
    dataset_c3d.READ_TIMEOUT_S, dataset_c3d.READ_TIMEOUT_S_PER_MB, dataset_c3d.READ_MEMORY_BYTES = 3.0, 0.0, 2**29
    yield
    dataset_c3d.READ_TIMEOUT_S, dataset_c3d.READ_TIMEOUT_S_PER_MB, dataset_c3d.READ_MEMORY_BYTES = saved


@given(payload=mutated_bytes(VALID, hot=HEADER_AND_PARAMETERS, max_edits=8), strict=st.booleans())
def test_damaged_c3d_files_are_kept_or_dropped_with_a_reason(payload, strict):
    root = Path(tempfile.mkdtemp(prefix="fuzz_c3d_"))
    try:
        (root / "therapist").mkdir()
        (root / "therapist" / "valid.c3d").write_bytes(VALID)
        (root / "correct").mkdir()
        (root / "correct" / "damaged.c3d").write_bytes(payload)

        def load():
            dataset = C3dDataset(path=str(root), strict=strict)
            demos = dataset.load()
            kept = {d.name for d in demos}
            assert "therapist/valid" in kept
            assert kept | {d.name for d in dataset.dropped} == {"therapist/valid", "correct/damaged"}
            for demo in demos:
                assert np.all(np.isfinite(demo.q))
            for item in dataset.dropped:  # what the child process contained
                for sign, note in (("did not finish", "ezc3d hang"), ("of memory", "ezc3d memory"), ("crashed", "ezc3d crash")):
                    if sign in item.reason:
                        NOTES["c3d"][note] += 1

        run_case("c3d", load)
    finally:
        shutil.rmtree(root, ignore_errors=True)
