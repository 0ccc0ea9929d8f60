"""Anatomical angles, the anatomical progress and the anatomical families of psm_penalty."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import psmkit
from psmkit.anatomy import (
    AnatomicalSpace,
    humerothoracic,
    infer_main_motion,
    main_angle,
    plane_weight,
)
from psmkit.kinematics import ARM_JOINTS, angles_from_vectors


def _rotation(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def test_elevation_plane_and_axial_rotation_reproduce_a_swing_twist_construction():
    forward, lateral, up = np.eye(3)
    rng = np.random.default_rng(0)
    for _ in range(300):
        plane, elevation, twist = rng.uniform(-1.5, 1.5), rng.uniform(0.2, 2.6), rng.uniform(-1.5, 1.5)
        towards = np.cos(plane) * lateral + np.sin(plane) * forward
        swing = _rotation(np.cross(-up, towards), elevation)  # the hanging arm swung towards `towards`
        rotation = swing @ _rotation(up, -twist)  # + internal
        d, w = rotation @ -up, rotation @ forward  # the elbow at 90 degrees
        angles = humerothoracic(angles_from_vectors(d[None], w[None]))
        assert angles["elevation"][0] == pytest.approx(elevation, abs=1e-9)
        assert np.angle(np.exp(1j * (angles["plane"][0] - plane))) == pytest.approx(0.0, abs=1e-9)
        assert np.angle(np.exp(1j * (angles["axial"][0] - twist))) == pytest.approx(0.0, abs=1e-9)
        assert angles["elbow"][0] == pytest.approx(np.pi / 2, abs=1e-9)


@pytest.mark.parametrize(
    "q_deg, expected",
    [
        ((0, 0, 0, 90), {"elevation": 0, "axial": 0}),
        ((60, 0, 0, 10), {"elevation": 60, "plane": 0}),  # a lateral raise: the frontal plane
        ((0, 60, 0, 10), {"elevation": 60, "plane": 90}),  # forward flexion
        ((0, -40, 0, 10), {"elevation": 40, "plane": -90}),  # extension
        ((90, 0, 40, 90), {"elevation": 90, "plane": 0, "axial": 40}),  # internal rotation at 90 degrees abduction
    ],
)
def test_named_poses(q_deg, expected):
    angles = humerothoracic(np.radians(np.array([q_deg], float)))
    for key, value in expected.items():
        assert np.degrees(angles[key][0]) == pytest.approx(value, abs=1e-9)


def test_plane_weight_and_bad_input():
    np.testing.assert_allclose(plane_weight(np.radians([0.0, 45.0, 90.0])), [0.0, 1.0, 1.0])
    assert plane_weight(np.radians(30.0)) == pytest.approx(np.sin(np.radians(30)) / np.sin(np.radians(45)))
    with pytest.raises(psmkit.ConfigError, match="need the 4 arm joint angles"):
        humerothoracic(np.zeros((5, 3)))
    with pytest.raises(psmkit.ConfigError, match="main motion must be one of"):
        main_angle(np.zeros((5, 4)), "flexion")


def _raise(top_deg, lean_deg=0.0, plane_deg=0.0, elbow_bend_deg=0.0, n=120, name="demo", subject="therapist", label="correct"):
    """A raise from 15 degrees of abduction to ``top_deg`` in a plane ``plane_deg`` forward of the frontal."""
    s = (1 - np.cos(np.pi * np.linspace(0, 1, n))) / 2
    elevation = np.radians(15 + (top_deg - 15) * s)
    plane = np.radians(plane_deg)
    d = np.column_stack([np.sin(elevation) * np.sin(plane), np.sin(elevation) * np.cos(plane), -np.cos(elevation)])
    elbow = np.radians(15 + elbow_bend_deg * s)
    # the forearm bends forward from the upper arm
    forward = np.cross(d, np.cross(np.array([1.0, 0.0, 0.0]), d))
    forward /= np.linalg.norm(forward, axis=1, keepdims=True)
    w = np.cos(elbow)[:, None] * d + np.sin(elbow)[:, None] * forward
    q = angles_from_vectors(d, w)
    tilt = np.radians(3 + lean_deg * s)
    return psmkit.Demonstration(
        t=np.arange(n) / 100.0, q=q, joint_names=ARM_JOINTS, name=name, label=label,
        signals={"trunk_tilt": tilt}, metadata={"subject": subject},
    )


@pytest.fixture(scope="module")
def grader():
    registry = psmkit.load_registry()
    therapist = [_raise(130 + k, name=f"t{k}", label="therapist") for k in range(3)]
    return registry.create("evaluator", "psm_penalty").fit(therapist)


def test_the_progress_is_the_main_angle_over_the_reference_range(grader):
    space = grader.space
    assert isinstance(space, AnatomicalSpace) and space.motion == "elevation"
    assert np.degrees(space.reference_range) == pytest.approx(116.0, abs=0.5)  # 131 - 15, the mean of 115..117
    profile = space.profile(_raise(73))
    assert profile.x[0] == pytest.approx(0.0, abs=1e-9)
    assert profile.x[-1] == pytest.approx((73 - 15) / 116.0, abs=0.01)
    assert np.all(np.diff(profile.x) >= 0)


def test_a_short_raise_a_lean_and_a_plane_are_graded_and_worded(grader):
    good, short = grader.score(_raise(129)), grader.score(_raise(90))
    lean, plane = grader.score(_raise(130, lean_deg=15)), grader.score(_raise(130, plane_deg=40))
    assert good.penalty < min(short.penalty, lean.penalty, plane.penalty)
    assert good.feedback == []
    assert short.feedback[0].startswith("raised the arm 41 degrees less than the therapist (65% of the therapist's range)")
    assert any(m.startswith("tilted the trunk 15 degrees more than the therapist") for m in lean.feedback)
    assert any(m.startswith("moved the arm in a plane") and "further forward" in m for m in plane.feedback)
    assert short.breakdown["range"] > 1.0 and good.breakdown["range"] < 0.05  # 2 degrees short: z = 0.03


def test_a_larger_range_than_the_reference_is_not_an_error(grader):
    assert grader.score(_raise(150)).breakdown["range"] == pytest.approx(0.0, abs=1e-12)


def test_the_lean_direction_is_named_when_the_signals_hold_it():
    registry = psmkit.load_registry()

    def with_lean(demo, frontal_deg):
        s = np.linspace(0, 1, demo.t.size)
        signals = {**demo.signals, "trunk_lean_sagittal": np.zeros(demo.t.size),
                   "trunk_lean_frontal": np.radians(frontal_deg * s)}
        return demo.with_(signals=signals)

    therapist = [with_lean(_raise(130 + k, name=f"t{k}"), 0.0) for k in range(3)]
    evaluator = registry.create("evaluator", "psm_penalty").fit(therapist)
    messages = evaluator.score(with_lean(_raise(130, lean_deg=12), 12.0)).feedback
    assert any(m.startswith("leaned the trunk 12 degrees sideways, away from the moving arm") for m in messages)


def test_a_cohort_spread_is_the_between_person_spread():
    """With 3 or more people, each person is left out in turn: a person-specific plane is normal variation."""
    registry = psmkit.load_registry()
    people = [[_raise(130 + k, plane_deg=offset, name=f"p{offset}_{k}", subject=f"p{offset}") for k in range(3)]
              for offset in (-12, 0, 12)]
    training = [d for person in people for d in person]
    cohort = registry.create("evaluator", "psm_penalty").fit(training)
    single = registry.create("evaluator", "psm_penalty", cohort=False).fit(training)
    stranger = _raise(130, plane_deg=10)
    assert cohort.score(stranger).breakdown["plane"] < single.score(stranger).breakdown["plane"]


def test_the_main_motion_is_inferred_and_a_rotation_is_signed_by_its_own_direction():
    n = 100
    s = (1 - np.cos(np.pi * np.linspace(0, 1, n))) / 2
    q = np.zeros((n, 4))
    q[:, 0], q[:, 3] = np.pi / 2, np.pi / 2
    outwards = q.copy()
    outwards[:, 2] = -1.2 * s
    inwards = q.copy()
    inwards[:, 2] = 1.2 * s
    demos = [psmkit.Demonstration(t=np.arange(n) / 100.0, q=x, joint_names=ARM_JOINTS, name=f"r{k}")
             for k, x in enumerate((outwards, inwards))]
    assert infer_main_motion(demos) == "rotation"
    for demo in demos:
        assert np.degrees(main_angle(demo.q_smooth, "rotation")[-1]) == pytest.approx(np.degrees(1.2), abs=1.0)
    assert infer_main_motion([_raise(120)]) == "elevation"
    assert infer_main_motion([demos[0].with_(metadata={"main_motion": "elevation"})]) == "elevation"


def test_the_anatomical_grader_round_trips_and_refuses_other_joints(grader, tmp_path):
    registry = psmkit.load_registry()
    therapist = [_raise(130 + k, name=f"t{k}", label="therapist") for k in range(3)]
    trained = psmkit.train(therapist, model="dmp", evaluator="psm_penalty", registry=registry)
    demos = [_raise(90), _raise(130, lean_deg=15)]
    before = [e.penalty for e in psmkit.evaluate(trained, demos)]
    loaded = psmkit.load_model(trained.save(tmp_path / "model"), registry=registry)
    np.testing.assert_allclose([e.penalty for e in psmkit.evaluate(loaded, demos)], before, rtol=1e-12)
    two_joints = psmkit.Demonstration(t=np.arange(50) / 50.0, q=np.outer(np.linspace(0, 1, 50), [1.0, 0.5]),
                                      joint_names=("a", "b"), name="x", label="therapist")
    with pytest.raises(psmkit.ConfigError, match="the anatomical progress reads the arm joints"):
        registry.create("evaluator", "psm_penalty").fit([two_joints, two_joints.with_(name="y")])


def test_a_signal_the_reference_had_and_the_graded_lacks_is_left_out_with_a_warning(grader):
    demo = _raise(129)
    bare = psmkit.Demonstration(t=demo.t, q=demo.q, joint_names=demo.joint_names, name="bare")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        evaluation = grader.score(bare)
    assert "trunk" not in evaluation.breakdown and "range" in evaluation.breakdown
    assert any("lacks the signal(s) ['trunk_tilt']" in str(w.message) for w in caught)
