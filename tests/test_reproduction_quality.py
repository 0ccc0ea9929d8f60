"""With the defaults, the optimal PSM reproduces held-out correct demonstrations of the built-in
people closer than the mean of the training demonstrations (both resampled to 100 points in
normalised time), under 0.025 rad on average in every exercise, and in the therapist's tempo: never more
than 1.3x as long as the therapist would take (a simulated person's own tempo is up to 30 % off
the therapist's, ``metadata["person_tempo"]``, the factor on the duration)."""

from __future__ import annotations

import functools

import numpy as np
import pytest

import psmkit
from psmkit.metrics import resample_normalised, rmse_normalised, settled_end

EXERCISES = ("shoulder_press", "lateral_raise", "forward_raise", "scaption")


def _duration(t: np.ndarray, q: np.ndarray) -> float:
    return float(t[min(settled_end(q), len(t)) - 1] - t[0])


@functools.cache
def reproductions(exercise: str) -> dict[str, np.ndarray]:
    """RMSE [rad] of the PSM and of the training mean, and the PSM's duration ratio, per held-out demo."""
    demos = psmkit.load_dataset("synthetic", exercise=exercise)
    training = [d for d in demos if d.label == "therapist"]
    trained = psmkit.train(training, evaluator=None)
    ends = [settled_end(d.q_smooth) for d in training]
    mean = np.mean([resample_normalised(d.t[:e], d.q_smooth[:e]) for d, e in zip(training, ends)], axis=0)
    psm, baseline, ratio, tempo = [], [], [], []
    for held in (d for d in demos if d.label == "correct"):
        trajectory = psmkit.reproduce(trained, start=held.q_smooth[0], goal=held.q_smooth[-1])
        assert trajectory.info["settled"], held.name
        psm.append(rmse_normalised(trajectory.t, trajectory.q, held.t, held.q_smooth))
        baseline.append(rmse_normalised(np.linspace(0.0, 1.0, len(mean)), mean, held.t, held.q_smooth))
        ratio.append(_duration(trajectory.t, trajectory.q) / _duration(held.t, held.q_smooth))
        tempo.append(held.metadata["person_tempo"])
    return {"psm": np.array(psm), "mean": np.array(baseline), "ratio": np.array(ratio), "tempo": np.array(tempo)}


@pytest.mark.parametrize("exercise", EXERCISES)
def test_psm_reproduces_held_out_demonstrations_closer_than_the_training_mean(exercise):
    result = reproductions(exercise)
    # measured (rad): psm 0.014-0.022 against the mean's 0.070-0.080 (0.017-0.029 without the
    # path anchored on the new start and goal, anchor_path: false)
    assert np.mean(result["psm"]) < 0.9 * np.mean(result["mean"])
    assert np.mean(result["psm"]) < 0.025


@pytest.mark.parametrize("exercise", EXERCISES)
def test_reproductions_keep_the_therapists_tempo(exercise):
    result = reproductions(exercise)
    own = result["tempo"] == 1.0  # the therapist's own held-out executions
    assert own.sum() >= 5
    assert 0.8 <= result["ratio"][own].min() and result["ratio"][own].max() <= 1.3  # measured 0.88-0.99
    # another person's execution in the therapist's tempo: the ratio times the person's tempo
    in_therapist_tempo = result["ratio"] * result["tempo"]
    assert 0.8 <= in_therapist_tempo.min() and in_therapist_tempo.max() <= 1.3  # measured 0.86-1.02


def test_the_mean_reproduction_error_over_the_exercises_is_at_most_0_028_rad():
    assert np.mean([np.mean(reproductions(e)["psm"]) for e in EXERCISES]) <= 0.028
