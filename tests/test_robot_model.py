"""Robot descriptions: the shipped arm, URDFs by path, example-robot-data robots, joint maps."""

from __future__ import annotations

import importlib.resources
from pathlib import Path

import numpy as np
import pytest
import yaml

import psmkit
from psmkit.errors import ConfigError
from psmkit.kinematics import ARM_JOINTS, arm_vectors
from psmkit_plugins.robot_model import (
    EXAMPLE_ROBOTS,
    ROBOTS,
    JointRangeError,
    RobotModelError,
    example_robot_data_dir,
    load_robot,
    shipped_urdf,
)

pin = pytest.importorskip("pinocchio")


@pytest.fixture(scope="module")
def arm4():
    return load_robot("arm4")


def test_arm4_follows_the_arm_joint_convention(arm4):
    """The URDF's chain is R_f(q1) R_L(q2) R_d(q3), elbow q4: FK matches psmkit.kinematics."""
    model = pin.buildModelFromUrdf(str(arm4.urdf_path))
    data = model.createData()
    hand = model.getFrameId("hand")
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = np.array([rng.uniform(-1.5, 2.8), rng.uniform(-0.7, 1.4), rng.uniform(-2.0, 1.3), rng.uniform(0.05, 2.5)])
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        elbow = data.oMi[model.getJointId("elbow_flexion")].translation
        wrist = data.oMf[hand].translation
        d, w = arm_vectors(q)
        np.testing.assert_allclose(elbow / np.linalg.norm(elbow), d, atol=1e-12)
        np.testing.assert_allclose((wrist - elbow) / np.linalg.norm(wrist - elbow), w, atol=1e-12)
    pin.forwardKinematics(model, data, np.zeros(4))
    pin.updateFramePlacements(model, data)
    assert np.linalg.norm(data.oMf[hand].translation) == pytest.approx(0.56)


#: The 7-axis arm's published ranges [deg] by axis; its chain from the shoulder runs through
#: axes 1, 2, 7, 3 (then 4, the wrist).
PUBLIC_RANGES_DEG = {1: (-168.5, 168.5), 2: (-143.5, 43.5), 7: (-168.5, 168.5), 3: (-123.5, 80.0), 4: (-290.0, 290.0)}
#: arm4's joints: (axis, sign) with q_arm4 = sign * q_axis (mirrored so flexion is positive).
ARM4_AXES = {"shoulder_abduction": (1, 1), "shoulder_flexion": (2, -1), "shoulder_int_rotation": (7, 1), "elbow_flexion": (3, -1)}


def test_arm4_limits_are_the_public_figures(arm4):
    assert arm4.joint_names == ARM_JOINTS
    for k, joint in enumerate(ARM_JOINTS):
        axis, sign = ARM4_AXES[joint]
        low, high = sorted(sign * np.array(PUBLIC_RANGES_DEG[axis]))
        assert np.degrees([arm4.lower[k], arm4.upper[k]]) == pytest.approx([low, high], abs=1e-4), joint
    assert np.degrees(arm4.upper[3]) == pytest.approx(123.5, abs=1e-4)  # the elbow bends 123.5 deg, not 290
    np.testing.assert_allclose(np.degrees(arm4.velocity_limit), 180.0, atol=1e-4)
    np.testing.assert_allclose(arm4.acceleration_limit, 10.0)
    assert np.all((arm4.torque_limit > 1) & (arm4.torque_limit < 50))
    text = arm4.urdf_path.read_text()
    assert "APPROXIMATE" in text and "NOT published" in text


def test_the_built_in_exercises_fit_the_shipped_arm(arm4):
    for exercise in ("shoulder_press", "lateral_raise", "forward_raise", "scaption"):
        arm4.check_demonstrations(psmkit.load_dataset("synthetic", exercise=exercise))


def test_presets_match_the_robot_config_group():
    folder = importlib.resources.files("psmkit_conf") / "robot"
    names = sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".yaml"))
    assert names == sorted(ROBOTS)
    for name in names:
        assert yaml.safe_load((folder / f"{name}.yaml").read_text()) == ROBOTS[name]


def test_example_robot_data_files_are_found_under_the_installed_prefix():
    root = example_robot_data_dir()
    assert root.parts[-3:] == ("share", "example-robot-data", "robots")
    for relative in EXAMPLE_ROBOTS.values():
        assert (root / relative).is_file()


@pytest.mark.parametrize("name, locked", [("ur5", 2), ("panda", 5)])
def test_example_robot_data_robots_reduce_to_the_mapped_joints(name, locked):
    robot = load_robot(name)
    assert robot.model.nq == 4 and robot.joint_names == ARM_JOINTS
    assert len(robot.locked) == locked
    assert np.all(robot.velocity_limit > 1) and np.all(np.isfinite(robot.torque_limit))


def test_panda_elbow_is_mapped_with_a_sign():
    panda = load_robot("panda")
    # panda_joint4 lies in [-3.0718, -0.0698]; the demonstration's elbow flexion is positive.
    np.testing.assert_allclose([panda.lower[3], panda.upper[3]], [0.0698, 3.0718])
    q = np.array([0.1, 0.2, 0.3, 1.0])
    assert panda.to_robot(q)[0, 3] == pytest.approx(-1.0)
    panda.check_range(q)


def test_inverse_dynamics_is_m_a_plus_bias(arm4):
    rng = np.random.default_rng(1)
    q, v, a = rng.normal(size=(3, 4)) * 0.5
    tau = arm4.inverse_dynamics(q, v, a)
    bias = arm4.inverse_dynamics(q, v, np.zeros(4))
    np.testing.assert_allclose(tau, arm4.mass_matrix(q) @ a + bias, atol=1e-10)
    M = arm4.mass_matrix(q)
    np.testing.assert_allclose(M, M.T)
    assert np.all(np.linalg.eigvalsh(M) > 0)
    # Panda's sign-mapped elbow: still tau = M a + bias in demonstration coordinates.
    panda = load_robot("panda")
    q[3] = 1.0
    np.testing.assert_allclose(
        panda.inverse_dynamics(q, v, a), panda.mass_matrix(q) @ a + panda.inverse_dynamics(q, v, 0 * a), atol=1e-9
    )


def _custom_urdf(tmp_path: Path, **replacements: str) -> Path:
    text = shipped_urdf("arm4.urdf").read_text()
    for old, new in replacements.items():
        assert old in text
        text = text.replace(old, new)
    path = tmp_path / "my_arm.urdf"
    path.write_text(text)
    return path


def test_any_urdf_by_path(tmp_path):
    path = _custom_urdf(tmp_path, **{'effort="8.0"': 'effort="4.0"'})
    robot = load_robot(str(path))
    assert robot.name == "my_arm" and robot.joint_names == ARM_JOINTS
    np.testing.assert_allclose(robot.torque_limit, [20, 20, 4, 4])
    described = load_robot({"source": "urdf", "urdf": str(path), "acceleration_limit": {"elbow_flexion": 5.0, "shoulder_abduction": 2, "shoulder_flexion": 2, "shoulder_int_rotation": 2}})
    np.testing.assert_allclose(described.acceleration_limit, [2, 2, 2, 5])


def test_joint_order_follows_the_demonstration():
    robot = load_robot("arm4", ["elbow_flexion", "shoulder_flexion", "shoulder_abduction", "shoulder_int_rotation"])
    assert robot.upper[0] == pytest.approx(np.radians(123.5))  # the elbow first
    q = np.array([0.5, 0.2, 1.0, 0.1])
    reference = load_robot("arm4")
    np.testing.assert_allclose(robot.inverse_dynamics(q, q, q), reference.inverse_dynamics(q[[2, 1, 3, 0]], q[[2, 1, 3, 0]], q[[2, 1, 3, 0]])[[3, 1, 0, 2]])


def test_errors_name_the_joint_and_the_robot():
    with pytest.raises(RobotModelError, match=r"'elbow_flexion' to 'panda_elbow', which panda.urdf does not have"):
        load_robot({"name": "panda", "source": "example_robot_data", "model": "panda",
                    "joint_map": {**ROBOTS["panda"]["joint_map"], "elbow_flexion": "panda_elbow"}})
    with pytest.raises(RobotModelError, match=r"no robot joint is mapped for demonstration joint\(s\) \['wrist'\]"):
        load_robot("arm4", [*ARM_JOINTS, "wrist"])
    with pytest.raises(RobotModelError, match="unknown robot 'kuka'"):
        load_robot("kuka")
    with pytest.raises(RobotModelError, match="does not exist"):
        load_robot({"source": "urdf", "urdf": "no/such/arm.urdf"})
    with pytest.raises(JointRangeError, match="locked value 5 of 'panda_joint6' lies outside its range"):
        load_robot({"name": "panda", "locked": {"panda_joint6": 5.0}})
    with pytest.raises(RobotModelError, match="'panda_joint1' is both driven and locked"):
        load_robot({"name": "panda", "locked": {"panda_joint1": 0.0}})
    assert issubclass(RobotModelError, ConfigError)


def test_locked_joints_take_configured_values():
    robot = load_robot({"name": "panda", "locked": {"panda_joint6": 1.5}})
    assert robot.locked["panda_joint6"] == 1.5
    assert robot.to_robot(np.zeros(4)).shape == (1, 4)
    bent = load_robot("panda").gravity(np.array([0, 0.5, 0, 1.0]))
    assert not np.allclose(robot.gravity(np.array([0, 0.5, 0, 1.0])), bent)


def test_a_demonstration_outside_the_range_is_refused():
    demos = psmkit.load_dataset("synthetic", exercise="forward_raise")[:3]
    narrow = load_robot({"name": "arm4", "position_limits": {"shoulder_flexion": [-0.5, 0.6]}})
    np.testing.assert_allclose([narrow.lower[1], narrow.upper[1]], [-0.5, 0.6])
    with pytest.raises(JointRangeError, match=r"demonstration 'forward_raise/therapist_01': shoulder_flexion reaches 1\.\d+ rad"):
        narrow.check_demonstrations(demos)
    wide = load_robot({"name": "arm4", "position_limits": {"shoulder_flexion": [-3, 3]}})
    assert wide.upper[1] == pytest.approx(np.radians(143.5))  # narrows only


def test_a_payload_is_a_point_mass_at_the_hand():
    bare = load_robot({"name": "arm4", "payload_kg": 0.0})
    loaded = load_robot("arm4")  # the published 0.5 kg
    heavier = load_robot({"name": "arm4", "payload_kg": 2.0})
    assert (bare.payload_kg, loaded.payload_kg, loaded.payload_frame) == (0.0, 0.5, "hand")
    # arm straight out sideways (abduction 90 deg): the payload hangs 0.56 m from the shoulder
    q = np.array([np.pi / 2, 0.0, 0.0, 0.0])
    g = 9.81
    extra = heavier.gravity(q)[0] - bare.gravity(q)[0]
    assert abs(extra) == pytest.approx(2.0 * g * 0.56, rel=1e-9)
    assert abs(loaded.gravity(q)[0] - bare.gravity(q)[0]) == pytest.approx(0.5 * g * 0.56, rel=1e-9)
    assert np.all(np.linalg.eigvalsh(heavier.mass_matrix(q)) >= np.linalg.eigvalsh(bare.mass_matrix(q)) - 1e-12)
    with pytest.raises(RobotModelError, match="payload_kg must be finite and >= 0"):
        load_robot({"name": "arm4", "payload_kg": -1})
    with pytest.raises(RobotModelError, match="payload_frame 'nope' is not a link"):
        load_robot({"name": "arm4", "payload_kg": 1.0, "payload_frame": "nope"})
