"""Threshold rules and messages (psmkit.feedback), and the messages psm_penalty gives on known errors."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

import psmkit
from psmkit.errors import ConfigError
from psmkit.feedback import Finding, feedback, flagged_interval, learn_thresholds, message


def test_thresholds_are_a_factor_over_the_worst_training_penalty_with_floor_and_overrides():
    thresholds = learn_thresholds({"direction": [0.2, 0.5, 0.3], "range": [0.01]}, factor=2.0, floor=0.1)
    assert thresholds == {"direction": 1.0, "range": 0.1}
    assert learn_thresholds({"range": [0.3]}, overrides={"range": 5.0}) == {"range": 5.0}
    with pytest.raises(ConfigError, match="factor"):
        learn_thresholds({"range": [1.0]}, factor=0.0)
    with pytest.raises(ConfigError, match="range"):
        learn_thresholds({}, overrides={"range": -1.0})


def test_flagged_interval_is_the_run_around_the_peak_in_fractions_of_the_therapist_range():
    phase = np.linspace(0.0, 2.0, 21)
    values = np.exp(-((phase - 1.1) ** 2) / 0.02)
    low, high = flagged_interval(phase, values, 0.0, 2.0)
    assert low == pytest.approx(0.5) and high == pytest.approx(0.6)
    assert flagged_interval(phase, np.zeros(21), 0.0, 2.0) is None


def test_messages():
    assert message(Finding("direction", 2.0, (0.41, 0.68), "shoulder_flexion")) == (
        "direction of shoulder_flexion off in 40-70% of the movement"
    )
    assert message(Finding("range", 3.0, None, "shoulder_abduction", math.radians(-25.0))) == (
        "range of motion: shoulder_abduction moved 25 degrees less than the therapist"
    )
    assert message(Finding("trunk_tilt", 3.0, (0.6, 1.3), None, math.radians(12.0))) == (
        "trunk tilted 12 degrees more than the therapist from 60% of the movement to past the therapist's end"
    )
    assert message(Finding("kinetic_energy", 2.0, (0.0, 1.0), None, -0.3, "fraction")) == (
        "speed 30% slower than the therapist throughout the movement"
    )
    assert message(Finding("elbow_height", 2.0, (0.2, 0.3))) == "elbow height differs from the therapist in 20-30% of the movement"


def test_feedback_keeps_flagged_findings_worst_first():
    findings = [Finding("direction", 1.5, (0.1, 0.2), "elbow_flexion"), Finding("range", 0.9),
                Finding("start", 4.0, None, "shoulder_flexion", 0.2)]
    assert feedback(findings) == [
        "start posture: shoulder_flexion 11 degrees more than the therapist's",
        "direction of elbow_flexion off in 10-20% of the movement",
    ]
    assert feedback(findings, max_messages=1) == feedback(findings)[:1]


@pytest.fixture(scope="module")
def lateral_raise():
    demos = psmkit.load_dataset("synthetic", exercise="lateral_raise")
    return psmkit.train(demos, evaluator={"name": "psm_penalty", "progress": "phase"}), {d.name: d for d in demos}


def _degrees(text: str) -> float:
    return float(re.search(r"(\d+) degrees", text).group(1))


def test_messages_on_known_errors(lateral_raise):
    """Measured on the built-in lateral raise: the joint, the size and the part of the movement."""
    trained, demos = lateral_raise
    evaluator = trained.evaluator
    lean = demos["lateral_raise/therapist/erroneous_trunk_lean_01"]
    first = evaluator.score(lean).feedback[0]
    assert first.startswith("trunk tilted") and "more than the therapist" in first
    assert _degrees(first) == pytest.approx(math.degrees(lean.metadata["error_magnitude"]), abs=2.0)
    drift = demos["lateral_raise/therapist/erroneous_path_drift_01"]
    first = evaluator.score(drift).feedback[0]
    assert "shoulder_flexion" in first and "from 60% of the movement" in first
    start = demos["lateral_raise/person_01/erroneous_wrong_start_01"]
    first = evaluator.score(start).feedback[0]
    assert first.startswith("start posture: elbow_flexion")
    assert _degrees(first) == pytest.approx(math.degrees(start.metadata["error_magnitude"]), abs=2.0)
    elbow = demos["lateral_raise/therapist/erroneous_bent_elbow_01"]
    assert "position of elbow_flexion off by" in " ".join(evaluator.score(elbow).feedback)


def test_correct_executions_are_rarely_flagged(lateral_raise):
    trained, demos = lateral_raise
    flagged = [n for n, d in demos.items() if d.label in ("therapist", "correct") and trained.evaluator.score(d).feedback]
    assert len(flagged) <= 1  # measured: 1 of the 13 (correct_07, shoulder_flexion 5 degrees off)
