"""The PSM controller: a hand-over without a spike, the stopping profile, the fast law equals its NumPy reference.

Numbers in comments were measured on the synthetic set (seed 0), default options.
"""

from __future__ import annotations

import numpy as np
import pytest

import psmkit
from psmkit_plugins.psm import PSMController, ReferencePSMController, rollout
from psmkit_plugins.psm import controller as controller_module
from psmkit_plugins.psm.controller import PROFILE_PEAK_RATIO, stopping_profile
from psmkit_plugins.synthetic import EXERCISES


@pytest.fixture(scope="module")
def trained():
    """Per exercise: the psm trained on the therapist's demonstrations and two correct demonstrations."""
    out = {}
    for exercise in EXERCISES:
        demos = psmkit.load_dataset("synthetic", exercise=exercise)
        model = psmkit.train(psmkit.training_set(demos), learner=None, evaluator=None)
        correct = [d for d in demos if d.metadata.get("error") is None and d.label == "correct"][:2]
        out[exercise] = (model, correct)
    return out


@pytest.mark.parametrize("exercise", EXERCISES)
def test_rollout_peak_acceleration_is_the_plans(trained, exercise):
    """No spike at the hand-over: the rollout's peak |qdd| is within 5 % of the plan's
    (measured 1.000-1.020; with the former PD hand-over 1.29-1.83)."""
    model, correct = trained[exercise]
    assert correct
    for demo in correct:
        result = psmkit.reproduce(model, start=demo.q[0], goal=demo.q[-1])
        plan_peak = result.info["plan"].peak_acceleration()
        applied = result.qdd[:-1]  # the last command is never applied
        ratio = np.abs(applied).max() / plan_peak
        assert 0.95 <= ratio <= 1.05, (demo.name, ratio)
        # continuous in acceleration: no one-step jump beyond 5 % of the peak (measured 2-3 %,
        # on the stopping profile's last ramp; the former hand-over jumped by 40-60 %)
        assert np.abs(np.diff(applied, axis=0)).max() <= 0.05 * plan_peak, demo.name
        assert result.info["settled"]


def test_stopping_profile_continues_the_plan_and_ends_at_rest():
    distance, deceleration = 0.0125, 5.0
    speed = np.sqrt(2 * deceleration * distance)  # on the plan's constant-deceleration approach
    profile = stopping_profile(distance, speed, -deceleration, start=1.0)
    np.testing.assert_allclose(profile(0.0), (1.0, speed, -deceleration), atol=1e-15)
    s = np.linspace(0.0, profile.duration, 2001)
    x, v, a = np.array([profile(float(t)) for t in s]).T
    np.testing.assert_allclose(profile(profile.duration * (1 - 1e-12)), (1.0 + distance, 0.0, 0.0), atol=1e-9)
    assert np.all(np.diff(x) >= -1e-15) and x.max() <= 1.0 + distance + 1e-12  # never past the goal
    assert np.abs(a).max() <= PROFILE_PEAK_RATIO * deceleration * (1 + 1e-12)
    assert np.abs(np.diff(a)).max() < 0.01 * deceleration  # continuous (2001 samples over 86 ms)
    # more room than the plan's deceleration needs, or none of its speed: still continuous at both
    # ends, at the goal at rest just before the profile ends, never past it
    for room, start_speed in ((1.5, speed), (4.0, speed), (1.0, 0.0)):
        other = stopping_profile(room * distance, start_speed, -deceleration)
        np.testing.assert_allclose(other(0.0), (0.0, start_speed, -deceleration), atol=1e-12)
        np.testing.assert_allclose(other(other.duration * (1 - 1e-12)), (room * distance, 0.0, 0.0), atol=1e-9)
        t = np.linspace(0.0, other.duration, 501)
        assert max(other(float(v))[0] for v in t) <= room * distance + 1e-12


def test_handover_distance_moves_the_handover_earlier(trained):
    model, correct = trained["lateral_raise"]
    psm = model.model
    plan = psm.plan(correct[0].q[0], correct[0].q[-1])
    D = psm.options["damping"]
    natural = -plan.effort(plan.x_goal) / D**2
    assert natural > 0
    for distance in (0.0, 0.5 * natural, 3.0 * natural):
        controller = PSMController(plan, psm.options["stiffness"], D, handover_distance=distance)
        assert controller.handover_phase == pytest.approx(plan.x_goal - max(natural, distance), abs=1e-15)
    # the model passes handover_fraction of the phase range
    controller = psm.controller(correct[0].q[0], correct[0].q[-1])
    span = plan.x_goal - plan.x_start
    expected = plan.x_goal - max(natural, psm.options["handover_fraction"] * span)
    assert controller.handover_phase == pytest.approx(expected, rel=1e-9)


@pytest.mark.parametrize("path", ["floats", "vectorised"])
@pytest.mark.parametrize("exercise", ["lateral_raise", "scaption"])
def test_fast_controller_equals_the_numpy_reference(trained, exercise, path, monkeypatch):
    """Along a pushed rollout (phase law, a start before x_start, stopping profile, hold): 1e-12,
    on both fast paths (plain floats, and the matrix-vector form used from VECTOR_JOINTS joints on)."""
    monkeypatch.setattr(controller_module, "VECTOR_JOINTS", 1 if path == "vectorised" else 10**6)
    model, correct = trained[exercise]
    psm = model.model
    demo = correct[0]
    plan = psm.plan(demo.q[0], demo.q[-1])
    options = dict(goal=demo.q[-1], handover_distance=0.005 * (plan.x_goal - plan.x_start))
    gains = (psm.options["stiffness"], psm.options["damping"])
    behind = demo.q[0] - 0.02 * plan.V[:, 0]  # a phase before the plan's start: the clamped reference
    fast, reference = PSMController(plan, *gains, **options), ReferencePSMController(plan, *gains, **options)
    run = dict(max_time=plan.duration + 0.5, settle_tolerance=0.0, push=(0.3, np.full(4, 0.2)))  # on into the hold
    assert fast.vectorised == (path == "vectorised") and not reference.vectorised
    t, q, qd, qdd, _ = rollout(fast, behind, np.zeros(4), 1000.0, **run)
    assert fast.profile is not None and fast._calls_since_handover > 1000 * fast.profile.duration + 100
    fast, reference = PSMController(plan, *gains, **options), ReferencePSMController(plan, *gains, **options)
    for k in range(len(t)):
        np.testing.assert_allclose(fast(q[k], qd[k]), reference(q[k], qd[k]), rtol=0, atol=1e-12)
    assert reference.terminal and reference.profile.duration == pytest.approx(fast.profile.duration, rel=1e-12)
    # the array rollout of the reference gives the same trajectory as the float rollout of the fast law
    again = rollout(ReferencePSMController(plan, *gains, **options), behind, np.zeros(4), 1000.0, **run)
    assert again[1].shape == q.shape
    np.testing.assert_allclose(again[1], q, rtol=0, atol=1e-11)
