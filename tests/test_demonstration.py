"""The data model: every validation error of Demonstration and of a demonstration set."""

from __future__ import annotations

import numpy as np
import pytest

import psmkit
from psmkit.demonstration import MIN_SAMPLES

JOINTS = ("shoulder_abduction", "elbow_flexion")


def make(n_samples: int = 50, **changes):
    t = np.linspace(0.0, 1.0, n_samples)
    q = np.column_stack([0.5 * t, 1.0 - 0.25 * t])
    fields = {"t": t, "q": q, "joint_names": JOINTS, "name": "demo_a"}
    fields.update(changes)
    return psmkit.Demonstration(**fields)


def test_valid_demonstration_holds_read_only_arrays_and_derivatives():
    demo = make(signals={"trunk_tilt": np.zeros(50)}, label="therapist", metadata={"subject": 3})
    assert (demo.n_samples, demo.n_joints) == (50, 2)
    assert demo.duration == pytest.approx(1.0)
    assert demo.joint_names == JOINTS
    assert demo.metadata == {"subject": 3}
    with pytest.raises(ValueError, match="read-only"):
        demo.q[0, 0] = 1.0
    # a ramp is a polynomial: the smoothing differentiator is exact on it
    np.testing.assert_allclose(demo.qd, np.tile([0.5, -0.25], (50, 1)), atol=1e-9)
    np.testing.assert_allclose(demo.qdd, 0.0, atol=1e-7)
    assert "T=50" in repr(demo) and "signals=['trunk_tilt']" in repr(demo)


def test_one_dimensional_q_becomes_one_column():
    t = np.linspace(0, 1, 20)
    demo = psmkit.Demonstration(t=t, q=0.1 * t, joint_names=("elbow_flexion",))
    assert demo.q.shape == (20, 1)


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"q": np.array([[np.nan, 0.0]] + [[0.0, 0.0]] * 49)}, r"'demo_a': q holds 1 NaN or infinite"),
        ({"t": np.r_[np.linspace(0, 1, 49), np.inf]}, r"'demo_a': t holds 1 NaN or infinite"),
        ({"signals": {"trunk_tilt": np.r_[np.zeros(48), np.nan, np.nan]}}, r"signal 'trunk_tilt' holds 2 NaN"),
    ],
)
def test_non_finite_values_are_refused(changes, match):
    with pytest.raises(psmkit.NonFiniteValuesError, match=match):
        make(**changes)


def test_non_increasing_time_names_the_sample():
    t = np.linspace(0.0, 1.0, 50)
    t[5] = t[4]
    with pytest.raises(psmkit.NonIncreasingTimeError, match=r"'demo_a': time does not strictly increase at sample 5"):
        make(t=t)
    with pytest.raises(psmkit.NonIncreasingTimeError, match="sample 1 "):
        make(t=np.linspace(1.0, 0.0, 50))


def test_too_few_samples():
    with pytest.raises(psmkit.TooFewSamplesError, match=rf"has {MIN_SAMPLES - 1} samples; at least {MIN_SAMPLES}"):
        make(n_samples=MIN_SAMPLES - 1)
    assert make(n_samples=MIN_SAMPLES).n_samples == MIN_SAMPLES


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"t": np.zeros((50, 2))}, r"t must have shape \(T,\), got \(50, 2\)"),
        ({"q": np.zeros((49, 2))}, r"q must have shape \(T, n\) with T = len\(t\) = 50, got \(49, 2\)"),
        ({"q": np.zeros((50, 2, 1))}, r"got \(50, 2, 1\)"),
        ({"joint_names": ("shoulder_abduction",)}, "1 joint names for 2 columns of q"),
        ({"joint_names": ("elbow_flexion", "elbow_flexion")}, "duplicate joint names"),
        ({"signals": {"trunk_tilt": np.zeros(49)}}, r"signal 'trunk_tilt' has shape \(49,\), expected \(50,\)"),
    ],
)
def test_dimension_mismatches(changes, match):
    with pytest.raises(psmkit.DimensionMismatchError, match=match):
        make(**changes)


def test_degrees_are_refused_with_the_conversion_to_use():
    q = np.column_stack([np.linspace(0, 90, 50), np.zeros(50)])
    with pytest.raises(psmkit.LooksLikeDegreesError, match=r"\|q\| reaches 90, more than 2\*pi rad.*numpy.deg2rad"):
        make(q=q)
    assert make(q=np.deg2rad(q)).q.max() == pytest.approx(np.pi / 2)


def test_errors_share_base_classes():
    assert issubclass(psmkit.LooksLikeDegreesError, psmkit.DemonstrationError)
    assert issubclass(psmkit.DemonstrationError, psmkit.PsmkitError)
    assert issubclass(psmkit.DemonstrationError, ValueError)


def test_slice_and_with_revalidate():
    demo = make(signals={"trunk_tilt": np.linspace(0, 0.1, 50)})
    part = demo.slice(10, 30)
    assert part.n_samples == 20
    np.testing.assert_array_equal(part.signals["trunk_tilt"], demo.signals["trunk_tilt"][10:30])
    with pytest.raises(psmkit.TooFewSamplesError, match="has 5 samples"):
        demo.slice(0, 5)
    with pytest.raises(psmkit.NonIncreasingTimeError):
        demo.with_(t=demo.t[::-1].copy())


def test_check_demonstration_set():
    a, b = make(), make(name="demo_b")
    assert psmkit.check_demonstration_set([a, b]) == JOINTS
    with pytest.raises(psmkit.DimensionMismatchError, match="no demonstrations were given"):
        psmkit.check_demonstration_set([])
    other = make(name="demo_c", joint_names=("shoulder_flexion", "elbow_flexion"))
    with pytest.raises(
        psmkit.DimensionMismatchError,
        match=r"demonstration 'demo_c' has joints \('shoulder_flexion', 'elbow_flexion'\), but 'demo_a' has",
    ):
        psmkit.check_demonstration_set([a, other])


def test_trajectory_as_demonstration():
    t = np.linspace(0, 2, 30)
    q = np.column_stack([np.sin(t), np.cos(t)])
    trajectory = psmkit.Trajectory(t, q, np.zeros_like(q), np.zeros_like(q), JOINTS, {"x": t})
    assert trajectory.duration == pytest.approx(2.0)
    demo = trajectory.as_demonstration()
    assert (demo.label, demo.name, demo.joint_names) == ("reproduction", "reproduction", JOINTS)
    np.testing.assert_array_equal(demo.q, q)
