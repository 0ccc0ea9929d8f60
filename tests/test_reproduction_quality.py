"""With the defaults, the optimal PSM reproduces held-out correct demonstrations closer than the
mean of the training demonstrations (both resampled to 100 points in normalised time)."""

from __future__ import annotations

import numpy as np
import pytest

import psmkit
from psmkit.metrics import resample_normalised, rmse_normalised, settled_end

EXERCISES = ("shoulder_press", "lateral_raise", "forward_raise", "scaption")


@pytest.mark.parametrize("exercise", EXERCISES)
def test_psm_reproduces_held_out_demonstrations_closer_than_the_training_mean(exercise):
    demos = psmkit.load_dataset("synthetic", exercise=exercise)
    training = [d for d in demos if d.label == "therapist"]
    trained = psmkit.train(training, evaluator=None)
    mean = np.mean([resample_normalised(d.t[: settled_end(d.q_smooth)], d.q_smooth[: settled_end(d.q_smooth)]) for d in training], axis=0)
    psm, baseline = [], []
    for held in (d for d in demos if d.label == "correct"):
        trajectory = psmkit.reproduce(trained, start=held.q_smooth[0], goal=held.q_smooth[-1])
        psm.append(rmse_normalised(trajectory.t, trajectory.q, held.t, held.q_smooth))
        baseline.append(rmse_normalised(np.linspace(0.0, 1.0, len(mean)), mean, held.t, held.q_smooth))
    # measured (rad): psm 0.029 / 0.027 / 0.029 / 0.025 against 0.047 / 0.041 / 0.036 / 0.039
    assert np.mean(psm) < 0.9 * np.mean(baseline)
    assert np.mean(psm) < 0.035
