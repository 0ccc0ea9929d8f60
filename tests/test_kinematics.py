"""Vector IK of the arm convention (docs/data.md) against hand-computed poses."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from psmkit.errors import ConfigError, DimensionMismatchError
from psmkit.kinematics import (
    ARM_JOINTS,
    angles_from_vectors,
    arm_angles,
    arm_elevation,
    arm_kinematics,
    arm_vectors,
    detect_side,
    markers_from_angles,
    mirror_markers,
    thorax_frame,
    to_thorax,
    trunk_tilt,
)

# An upright subject facing lab +x (x forward, y left, z up), metres.
C7 = np.array([[-0.07, 0.0, 1.45]])
CLAV = np.array([[0.07, 0.0, 1.40]])
T10 = np.array([[-0.09, 0.0, 1.15]])
STRN = np.array([[0.09, 0.0, 1.18]])
RSHO = np.array([[0.0, -0.18, 1.42]])
FORWARD, LEFT, UP = np.eye(3)
RIGHT = -LEFT


def right_arm(upper: np.ndarray, fore: np.ndarray) -> np.ndarray:
    """Angles of the right arm with lab-frame segment directions ``upper`` and ``fore``."""
    frame = thorax_frame(C7, T10, CLAV, STRN, side="right")
    elbow = RSHO + 0.3 * upper / np.linalg.norm(upper)
    wrist = elbow + 0.25 * fore / np.linalg.norm(fore)
    return arm_angles(frame, RSHO, elbow, wrist)[0]


def test_joint_names_follow_the_design():
    assert ARM_JOINTS == (
        "shoulder_abduction",
        "shoulder_flexion",
        "shoulder_int_rotation",
        "elbow_flexion",
    )


def test_thorax_frame_axes_for_a_right_arm_point_forward_right_up():
    frame = thorax_frame(C7, T10, CLAV, STRN, side="right")[0]
    np.testing.assert_allclose(frame[:, 0], FORWARD, atol=1e-12)
    np.testing.assert_allclose(frame[:, 1], RIGHT, atol=1e-12)
    np.testing.assert_allclose(frame[:, 2], UP, atol=1e-12)
    # (f, L, u) with L to the right is the mirror image of a right-handed frame.
    assert np.linalg.det(frame) == pytest.approx(-1.0)


def test_thorax_frame_for_a_left_arm_is_right_handed_with_lateral_left():
    frame = thorax_frame(C7, T10, CLAV, STRN, side="left")[0]
    np.testing.assert_allclose(frame[:, 0], FORWARD, atol=1e-12)
    np.testing.assert_allclose(frame[:, 1], LEFT, atol=1e-12)
    assert np.linalg.det(frame) == pytest.approx(1.0)


def test_hanging_arm_with_forearm_forward_is_the_neutral_pose():
    np.testing.assert_allclose(right_arm(-UP, FORWARD), [0.0, 0.0, 0.0, np.pi / 2], atol=1e-12)


def test_abduction_of_90_degrees():
    q = right_arm(RIGHT, FORWARD)
    np.testing.assert_allclose(q[[0, 1, 3]], [np.pi / 2, 0.0, np.pi / 2], atol=1e-12)


def test_elbow_bent_90_degrees_and_straight():
    assert right_arm(-UP, FORWARD)[3] == pytest.approx(np.pi / 2)
    assert right_arm(-UP, -UP + 1e-9 * FORWARD)[3] == pytest.approx(0.0, abs=1e-6)


def test_flexion_45_degrees_forward_and_extension_backward():
    flexed = right_arm(FORWARD - UP, FORWARD + UP)
    np.testing.assert_allclose(flexed[:2], [0.0, np.pi / 4], atol=1e-12)
    extended = right_arm(-FORWARD - UP, FORWARD)
    assert extended[1] == pytest.approx(-np.pi / 4)


def test_internal_rotation_is_positive():
    # Hanging right arm, forearm swung towards the belly (to the left): internal rotation.
    assert right_arm(-UP, LEFT)[2] == pytest.approx(np.pi / 2)
    assert right_arm(-UP, RIGHT)[2] == pytest.approx(-np.pi / 2)
    # Abducted 90 deg, forearm down is internal, forearm up is external rotation.
    assert right_arm(RIGHT, -UP)[2] == pytest.approx(np.pi / 2)
    assert right_arm(RIGHT, UP)[2] == pytest.approx(-np.pi / 2)


def test_forward_kinematics_of_the_neutral_pose():
    d, w = arm_vectors(np.array([0.0, 0.0, 0.0, np.pi / 2]))
    np.testing.assert_allclose(d, [0.0, 0.0, -1.0], atol=1e-12)
    np.testing.assert_allclose(w, [1.0, 0.0, 0.0], atol=1e-12)


def test_round_trip_through_arm_vectors():
    rng = np.random.default_rng(0)
    q = np.column_stack(
        [
            rng.uniform(-3.0, 3.0, 500),
            rng.uniform(-1.4, 1.4, 500),
            rng.uniform(-3.0, 3.0, 500),
            rng.uniform(0.1, 3.0, 500),
        ]
    )
    d, w = arm_vectors(q)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0)
    np.testing.assert_allclose(np.linalg.norm(w, axis=1), 1.0)
    np.testing.assert_allclose(angles_from_vectors(d, w, unwrap=False), q, atol=1e-9)


def test_round_trip_through_markers_on_a_turned_and_leaning_body():
    rng = np.random.default_rng(1)
    time = np.linspace(0.0, 2.0, 201)
    q = np.column_stack(
        [0.2 + 1.8 * np.sin(time) ** 2, 0.1 * time, 0.3 - 0.5 * time, 0.4 + 0.2 * time]
    )
    # Facing 60 deg to the left, leaning 15 deg sideways and growing to 25 deg forward.
    lean = Rotation.from_euler(
        "zxy",
        np.column_stack([np.full(201, 60.0), np.full(201, 15.0), 25.0 * time / 2]),
        degrees=True,
    )
    markers = markers_from_angles(
        q, body_rotation=lean.as_matrix(), body_position=rng.normal(size=3), scale=1000.0
    )
    arm = arm_kinematics(markers)
    assert arm.side == "right"
    np.testing.assert_allclose(arm.q, q, atol=1e-9)
    expected_tilt = np.arccos(lean.as_matrix()[:, 2, 2])
    np.testing.assert_allclose(arm.trunk_tilt, expected_tilt, atol=1e-9)
    assert arm.trunk_tilt[-1] > arm.trunk_tilt[0] + np.deg2rad(5)


def test_trunk_tilt_of_an_upright_and_a_leaning_thorax():
    frame = thorax_frame(C7, T10, CLAV, STRN)
    assert trunk_tilt(frame)[0] == pytest.approx(0.0, abs=1e-12)
    lean = Rotation.from_euler("y", 30.0, degrees=True).as_matrix()
    tilted = thorax_frame(*(p @ lean.T for p in (C7, T10, CLAV, STRN)))
    assert trunk_tilt(tilted)[0] == pytest.approx(np.pi / 6)
    # The arm angles are thorax-relative: a lean does not change them.
    arm = np.array([[0.4, 0.2, -0.3, 1.1]])
    upright = arm_kinematics(markers_from_angles(arm), side="right").q
    leaning = arm_kinematics(markers_from_angles(arm, body_rotation=lean), side="right").q
    np.testing.assert_allclose(leaning, upright, atol=1e-12)


def test_elevation_from_hanging():
    q = np.array([[0.0, 0.0, 0.0, 1.0], [np.pi / 2, 0.0, 0.0, 1.0], [0.0, -np.pi / 4, 0.0, 1.0]])
    np.testing.assert_allclose(arm_elevation(q), [0.0, np.pi / 2, np.pi / 4], atol=1e-12)


def test_humeral_rotation_is_unwrapped_over_time():
    q3 = np.linspace(2.5, 4.0, 50)  # crosses pi
    q = np.column_stack([np.full(50, 0.3), np.zeros(50), q3, np.full(50, 1.2)])
    d, w = arm_vectors(q)
    recovered = angles_from_vectors(d, w)
    np.testing.assert_allclose(recovered[:, 2], q3, atol=1e-9)
    assert np.max(np.abs(np.diff(recovered[:, 2]))) < 0.1


def test_side_detection_and_mirroring_keep_the_angles():
    time = np.linspace(0.0, 1.0, 101)
    q = np.column_stack([0.2 + 1.5 * time, 0.1 * time, 0.4 * time, np.full(101, 0.5)])
    right = markers_from_angles(q, side="right")
    assert detect_side(right) == "right"
    mirrored = mirror_markers(right)
    assert detect_side(mirrored) == "left"
    np.testing.assert_allclose(mirrored["LSHO"][:, 1], -right["RSHO"][:, 1])
    arm = arm_kinematics(mirrored)
    assert arm.side == "left"
    np.testing.assert_allclose(arm.q, arm_kinematics(right).q, atol=1e-12)
    np.testing.assert_allclose(arm.q, q, atol=1e-9)
    # A left arm generated directly gives the same angles too.
    np.testing.assert_allclose(arm_kinematics(markers_from_angles(q, side="left")).q, q, atol=1e-9)


def test_to_thorax_components():
    frame = thorax_frame(C7, T10, CLAV, STRN)
    np.testing.assert_allclose(to_thorax(frame, np.array([[1.0, 2.0, 3.0]])), [[1.0, -2.0, 3.0]])


def test_coinciding_markers_are_refused():
    with pytest.raises(DimensionMismatchError, match="zero length at frame 0"):
        thorax_frame(C7, C7, C7, C7)
    frame = thorax_frame(C7, T10, CLAV, STRN)
    with pytest.raises(DimensionMismatchError, match="upper-arm vector d has zero length"):
        arm_angles(frame, RSHO, RSHO, RSHO + 1.0)


def test_bad_shapes_and_sides_are_refused():
    with pytest.raises(DimensionMismatchError, match=r"C7 must have shape \(T, 3\)"):
        thorax_frame(np.zeros((5, 2)), T10, CLAV, STRN)
    with pytest.raises(DimensionMismatchError, match="thorax markers disagree in shape"):
        thorax_frame(np.repeat(C7, 3, axis=0), T10, CLAV, STRN)
    with pytest.raises(DimensionMismatchError, match=r"angles must have shape \(T, 4\)"):
        arm_vectors(np.zeros((3, 3)))
    with pytest.raises(ConfigError, match="side must be one of"):
        thorax_frame(C7, T10, CLAV, STRN, side="both")
    markers = markers_from_angles(np.array([[0.1, 0.0, 0.0, 1.0]]))
    del markers["RELB"]
    with pytest.raises(DimensionMismatchError, match=r"needs markers \['RELB'\]"):
        arm_kinematics(markers, side="right")


def test_side_detection_needs_a_moving_wrist():
    still = {role: np.ones((10, 3)) for role in ("RWRA", "RWRB", "LWRA", "LWRB")}
    with pytest.raises(DimensionMismatchError, match="cannot detect the moving side"):
        detect_side(still)
