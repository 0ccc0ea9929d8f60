"""Reproductions of real repetitions (UI-PRMD fixture, two people, two movements) reach their
goal and last about as long as the recordings they reproduce.

As ``benchmarks/real_sample_reproduction.py`` does: train the default PSM on a person's first
correct repetitions, reproduce their last from its first smoothed pose to its last.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import psmkit
from psmkit.metrics import rmse_normalised, settled_end

FIXTURE = Path(__file__).parent / "fixtures" / "uiprmd_real"


def _duration(t: np.ndarray, q: np.ndarray) -> float:
    return float(t[min(settled_end(q), len(t)) - 1] - t[0])


@pytest.fixture(scope="module")
def recordings():
    return {m: psmkit.load_dataset("uiprmd", root=FIXTURE, movement=m, therapist_count=0) for m in ("m07", "m10")}


@pytest.mark.parametrize("movement", ["m07", "m10"])
@pytest.mark.parametrize("subject", [1, 2])
def test_the_default_psm_reproduces_a_held_out_real_repetition(recordings, movement, subject):
    own = sorted(
        (d for d in recordings[movement] if d.metadata["subject"] == subject and d.label == "correct"),
        key=lambda d: d.metadata["episode"],
    )
    assert len(own) >= 3  # the fixture holds 4 per person; the loader drops one of m07 s01's
    trained = psmkit.train([d.with_(label="therapist") for d in own[:-1]], evaluator=None)
    assert trained.weights.learner == "trajectory_matching"  # inverse optimal control drives the robot
    held = own[-1]
    trajectory = psmkit.reproduce(trained, start=held.q_smooth[0], goal=held.q_smooth[-1])
    assert trajectory.info["settled"]
    assert np.max(np.abs(trajectory.q[-1] - held.q_smooth[-1])) < 2e-3  # [rad]
    ratio = _duration(trajectory.t, trajectory.q) / _duration(held.t, held.q_smooth)
    assert 0.8 <= ratio <= 1.3, ratio
    # measured (rad): 0.03-0.09; a reproduction that lost the shape would be 0.2 and more
    assert rmse_normalised(trajectory.t, trajectory.q, held.t, held.q_smooth) < 0.15
