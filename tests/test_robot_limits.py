"""Constraint set ``robot_limits``: limits bind, the rollout stays within them, shape is kept."""

from __future__ import annotations

import numpy as np
import pytest

import psmkit
from psmkit.errors import InfeasibleError, ReproductionError
from psmkit_plugins.psm import PSMController
from psmkit_plugins.robot_limits import KINDS, RobotLimits, limit_report
from psmkit_plugins.robot_model import ROBOTS, JointRangeError, load_robot

ROBOT_NAMES = ("arm4", "panda")
TIMING_KINDS = ("velocity", "acceleration", "torque")


@pytest.fixture(scope="module")
def setup():
    demos = psmkit.load_dataset("synthetic", exercise="lateral_raise")
    trained = psmkit.train(psmkit.training_set(demos), evaluator=None, learner="uniform")
    demo = demos[3]
    free = psmkit.reproduce(trained, start=demo.q[0], goal=demo.q[-1])
    return trained, demo, free


def _reproduce(setup, **options):
    trained, demo, _ = setup
    return psmkit.reproduce(trained, start=demo.q[0], goal=demo.q[-1], constraints=[{"name": "robot_limits", **options}])


def _path_by_phase(trajectory, phases):
    x = trajectory.info["phase"]
    keep = np.concatenate([[True], np.diff(np.maximum.accumulate(x)) > 0])  # x increases along the motion
    return np.column_stack([np.interp(phases, x[keep], trajectory.q[keep, j]) for j in range(trajectory.q.shape[1])])


def _tight(setup, robot, kind):
    """Options that make one kind bind: about 50 % of the unconstrained peak (torque: the joint
    where motion, not gravity, sets the peak, limited between its gravity and its peak torque)."""
    _, _, free = setup
    model = load_robot(robot, free.joint_names)
    off = {k: False for k in ("position", *TIMING_KINDS) if k != kind}
    if kind != "torque":
        peak = max(limit_report(free, model, kinds=(kind,)).fractions[j][kind] for j in model.joint_names)
        return {"robot": robot, f"{kind}_scale": 0.5 * peak, **off}
    total = np.abs(model.inverse_dynamics(free.q, free.qd, free.qdd)).max(0) / model.torque_limit
    gravity = np.abs(model.gravity(free.q)).max(0) / model.torque_limit
    j = int(np.argmax(total - gravity / 0.98))
    assert total[j] > 1.05 * gravity[j] / 0.98, "no joint whose torque peak is set by the motion"
    scale = 0.5 * (total[j] + gravity[j] / 0.98 * 1.02)
    return {"robot": robot, "torque_scale": {model.joint_names[j]: float(scale)}, **off}


@pytest.mark.parametrize("robot", ROBOT_NAMES)
@pytest.mark.parametrize("kind", TIMING_KINDS)
def test_binding_timing_limit_is_met_with_the_shape_kept(setup, robot, kind):
    _, _, free = setup
    options = _tight(setup, robot, kind)
    limited = _reproduce(setup, **options)
    fractions = limited.info["limit_fractions"]
    peak = max(fractions[j][kind] for j in fractions)
    assert 0.95 <= peak <= 1.01, fractions
    assert limited.info["settled"] and limited.info["stages"] == ["shape", "timing"]
    assert limited.duration > free.duration * 1.05
    # Only the timing changed: the planned path is the same function of the phase ...
    x = np.linspace(*free.info["phase_range"], 50)
    np.testing.assert_allclose(limited.info["plan"].path(x), free.info["plan"].path(x), atol=1e-9)
    # ... and so is the rolled-out one, at matched phase.
    x = np.linspace(free.info["phase_range"][0] + 0.02, free.info["phase_range"][1] - 0.02, 100)
    assert np.max(np.abs(_path_by_phase(limited, x) - _path_by_phase(free, x))) < 1e-2


def test_duration_grows_as_the_velocity_limit_tightens(setup):
    _, _, free = setup
    durations, peaks = [free.duration], []
    for scale in (0.6, 0.4):
        limited = _reproduce(setup, robot="arm4", velocity_scale=scale)
        durations.append(limited.duration)
        f = limited.info["limit_fractions"]
        peaks.append(max(f[j][kind] for j in f for kind in f[j]))
    assert np.all(np.diff(durations) > 0.05), durations
    assert max(peaks) <= 1.01


@pytest.mark.parametrize("robot", ROBOT_NAMES)
def test_slack_limits_give_the_unconstrained_psm(setup, robot):
    _, _, free = setup
    slack = _reproduce(setup, robot=robot, velocity_scale=10.0, acceleration_scale=10.0, torque_scale=10.0)
    assert slack.info["stages"] == ["shape"]
    assert slack.q.shape == free.q.shape
    np.testing.assert_allclose(slack.q, free.q, atol=1e-9)
    np.testing.assert_allclose(slack.qdd, free.qdd, atol=1e-6)
    assert set(slack.info["limit_fractions"]["elbow_flexion"]) == set(KINDS)


def test_position_limit_bends_the_path_inside_the_range(setup):
    _, _, free = setup
    start_goal = max(free.q[0, 1], free.q[-1, 1])
    peak = free.q[:, 1].max()
    upper = float(start_goal + 0.5 * (peak - start_goal))
    robot = {"name": "arm4", "position_limits": {"shoulder_flexion": [-0.75, upper]}}
    limited = _reproduce(setup, robot=robot, velocity=False, acceleration=False, torque=False)
    assert limited.q[:, 1].max() <= upper + 0.01 * (upper + 0.75) / 2
    assert limited.info["limit_fractions"]["shoulder_flexion"]["position"] <= 1.01
    assert limited.info["limit_fractions"]["shoulder_flexion"]["position"] > 0.95
    assert np.max(np.abs(limited.q[:, 1].max() - peak)) > 1e-3  # the path changed
    assert limited.info["settled"]


def test_all_limits_together_on_the_shipped_arm(setup):
    limited = _reproduce(setup, robot=ROBOTS["arm4"], velocity_scale=0.6, acceleration_scale=0.6)
    assert limited.info["settled"]
    assert max(v for per in limited.info["limit_fractions"].values() for v in per.values()) <= 1.01
    table = limited.info["verification"]["robot_limits"].table()
    assert "shoulder_abduction" in table and "torque [N m]" in table and "robot 'arm4'" in table
    assert "margin" in table


def test_torque_rows_are_rnea_along_the_path(setup):
    """Row @ p + offset reproduces rnea(q, dq/dx xdot, d2q/dx2 xdot^2 + dq/dx u) on the grid."""
    trained, demo, free = setup
    plan = free.info["plan"]
    limits = RobotLimits("panda", position=False, velocity=False, acceleration=False)
    robot = limits.robot_for(trained.joint_names)
    grid = np.linspace(plan.x_start, plan.x_goal, 7)[1:]
    context = {
        "model": trained.model, "grid": grid, "path": plan.joint_path, "phase_axes": plan.V,
        "x_range": (plan.x_start, plan.x_goal),
    }
    rows = limits.build(plan.space, context)
    assert rows.A.shape == (4 * 7, plan.p.size)  # four joints at x_start and the six grid phases
    torque = rows.A @ plan.p - rows.upper + robot.torque_limit.repeat(7) * 0.98
    phases = np.concatenate([[plan.x_start], grid])
    q, dq, d2q = plan.joint_path(phases)
    energy = np.maximum([plan.energy(x) for x in phases], 0.0)
    effort = np.array([plan.effort(x) for x in phases])
    expected = robot.inverse_dynamics(q, dq * np.sqrt(energy)[:, None], d2q * energy[:, None] + dq * effort[:, None])
    np.testing.assert_allclose(torque.reshape(4, 7).T, expected, atol=1e-9)


def test_terminal_law_keeps_to_the_limits(setup):
    plan = setup[2].info["plan"]
    goal = plan.goal_pose
    limits = {"velocity": np.full(4, 0.5), "acceleration": np.full(4, 2.0)}
    free_law = PSMController(plan, 100.0, 20.0, goal)
    bounded = PSMController(plan, 100.0, 20.0, goal, terminal_limits=limits)
    free_law.terminal = bounded.terminal = True
    q, qd = goal - 0.05, np.zeros(4)
    assert np.max(np.abs(free_law(q, qd))) == pytest.approx(400 * 0.05)
    assert np.max(np.abs(bounded(q, qd))) == pytest.approx(2.0)
    # Where neither bound is reached it is the same critically damped PD.
    np.testing.assert_allclose(bounded(goal - 1e-4, np.zeros(4)), free_law(goal - 1e-4, np.zeros(4)))


def test_infeasible_limits_name_joint_limit_and_part_of_the_movement(setup):
    with pytest.raises(InfeasibleError, match=r"holding the goal pose needs [\d.]+ N m of gravity torque at shoulder_abduction.*100% of the movement"):
        _reproduce(setup, robot="arm4", torque_scale=0.3)
    with pytest.raises(InfeasibleError, match=r"robot_limits: the torque limit of shoulder_flexion \([\d.]+ N m with the margin\) cannot be met (at|between) x=.*% of the movement"):
        _reproduce(setup, robot="panda", torque_scale=0.17, position=False, velocity=False, acceleration=False)


def test_start_outside_the_range_is_refused(setup):
    trained, demo, _ = setup
    robot = {"name": "arm4", "position_limits": {"shoulder_abduction": [0.5, 2.0]}}
    with pytest.raises(JointRangeError, match=r"the start pose: shoulder_abduction reaches 0\.\d+ rad .* outside robot 'arm4'"):
        _reproduce(setup, robot=robot)


def test_limit_report_of_any_trajectory(setup):
    free = setup[2]
    report = limit_report(free, "ur5")
    assert report.robot == "ur5" and set(report.fractions) == set(free.joint_names)
    entry = report.peaks["shoulder_abduction"]["velocity"]
    assert entry["fraction"] == pytest.approx(abs(entry["peak"]) / entry["limit"])
    assert entry["peak"] == pytest.approx(free.qd[np.argmax(np.abs(free.qd[:, 0])), 0])


def test_config_group_composes_to_a_robot_limits_set():
    hydra = pytest.importorskip("hydra")
    from omegaconf import OmegaConf

    with hydra.initialize_config_module(config_module="psmkit_conf", version_base="1.3"):
        cfg = hydra.compose("config", overrides=["constraints=robot_limits", "robot=panda"])
    spec = OmegaConf.to_container(cfg, resolve=True)["constraints"][0]
    constraint = psmkit.load_registry().create("constraint", spec.pop("name"), **spec)
    assert isinstance(constraint, RobotLimits)
    assert constraint.robot_for(("shoulder_abduction", "shoulder_flexion", "shoulder_int_rotation", "elbow_flexion")).name == "panda"


# ------------------------------------------------------------------ the torque edge, checked independently

def _independent_violation(trajectory, torque_scale: float = 1.0, payload_kg: float = 0.5, tolerance: float = 0.01) -> str:
    """What of arm4's limits the rollout breaks by more than ``tolerance``, or "": Pinocchio's own
    ``rnea`` on the shipped URDF (the payload added here as a point mass at the hand) on central
    finite differences of q(t), not psmkit's commands or its robot model."""
    import pinocchio as pin

    from psmkit_plugins.robot_model import shipped_urdf

    model = pin.buildModelFromUrdf(str(shipped_urdf("arm4.urdf")))
    assert tuple(model.names)[1:] == trajectory.joint_names  # arm4 drives its own joints one to one
    hand = [f for f in model.frames if f.type == pin.FrameType.BODY][-1]
    model.inertias[hand.parentJoint] += pin.Inertia(payload_kg, np.asarray(hand.placement.translation), np.zeros((3, 3)))
    data = model.createData()
    dt = float(trajectory.t[1] - trajectory.t[0])
    q = trajectory.q
    qd = (q[2:] - q[:-2]) / (2 * dt)
    qdd = (q[2:] - 2 * q[1:-1] + q[:-2]) / dt**2
    tau = np.array([pin.rnea(model, data, qk, vk, ak) for qk, vk, ak in zip(q[1:-1], qd, qdd)])
    half = 0.5 * (model.upperPositionLimit - model.lowerPositionLimit)
    checks = {
        "position below": (model.lowerPositionLimit - q).max(0) / half,
        "position above": (q - model.upperPositionLimit).max(0) / half,
        "velocity": np.abs(qd).max(0) / model.velocityLimit - 1,
        "acceleration": np.abs(qdd).max(0) / ROBOTS["arm4"]["acceleration_limit"] - 1,
        "torque": np.abs(tau).max(0) / (torque_scale * model.effortLimit) - 1,
    }
    return "; ".join(
        f"{kind} {trajectory.joint_names[j]} by {100 * excess[j]:.2f}%"
        for kind, excess in checks.items() for j in np.flatnonzero(excess > tolerance)
    )


def _settled_within_limits_or_infeasible(setup, torque_scale: float, payload_kg: float) -> str:
    """Reproduce on arm4; "infeasible" if psmkit refuses, else "ok" after checking the rollout."""
    robot = {"name": "arm4", "payload_kg": payload_kg}
    try:
        result = _reproduce(setup, robot=robot, torque_scale=torque_scale)
    except InfeasibleError as error:
        assert "shoulder_abduction" in str(error) and "N m" in str(error), error
        return "infeasible"
    _, demo, _ = setup
    assert result.info["settled"]
    assert np.abs(result.q[-1] - demo.q[-1]).max() < 1e-3
    broken = _independent_violation(result, torque_scale, payload_kg)
    assert not broken, f"torque_scale={torque_scale}, payload_kg={payload_kg}: {broken}"
    return "ok"


def test_torque_scale_sweep_settles_within_limits_or_refuses(setup):
    """From the full arm down past the edge (holding the goal needs 8.54 N m; 0.4357 x 20 N m x 0.98
    allows it): each case settles within every limit or raises InfeasibleError. The former terminal
    law ran off to 3.13 rad, beyond the range, at 0.44."""
    outcomes = [_settled_within_limits_or_infeasible(setup, s, 0.5) for s in (1.0, 0.44, 0.436, 0.43)]
    assert outcomes == ["ok", "ok", "ok", "infeasible"]
    # the independent check does catch a broken limit: the unconstrained rollout against 30 % torque
    assert "torque shoulder_abduction" in _independent_violation(setup[2], torque_scale=0.3)


def test_payload_sweep_settles_within_limits_or_refuses(setup):
    outcomes = [_settled_within_limits_or_infeasible(setup, 1.0, kg) for kg in (0.0, 2.5, 2.6)]
    assert outcomes == ["ok", "ok", "infeasible"]


@pytest.mark.slow
def test_wide_torque_and_payload_sweep(setup):
    scales = [*np.round(np.linspace(1.0, 0.40, 13), 3), 0.445, 0.437, 0.4358]
    outcomes = {("scale", s): _settled_within_limits_or_infeasible(setup, float(s), 0.5) for s in scales}
    for kg in (1.0, 1.5, 2.0, 2.2, 2.4, 2.55, 3.0):
        outcomes[("payload", kg)] = _settled_within_limits_or_infeasible(setup, 1.0, kg)
    for kg in (0.8, 1.0, 1.2):
        outcomes[("payload at 0.6", kg)] = _settled_within_limits_or_infeasible(setup, 0.6, kg)
    assert set(outcomes.values()) == {"ok", "infeasible"}, outcomes  # the sweep spans the edge


def test_a_rollout_that_does_not_settle_is_an_error(setup):
    trained, demo, _ = setup
    psm = trained.model
    saved = psm.options["settle_tolerance"]
    psm.options["settle_tolerance"] = 0.0  # no rollout can hold the goal within 0 rad
    try:
        with pytest.raises(ReproductionError, match=r"did not settle at the goal within [\d.]+ s \(planned [\d.]+ s\)"):
            psm.reproduce(demo.q[0], demo.q[-1])
    finally:
        psm.options["settle_tolerance"] = saved


def test_a_rollout_beyond_a_limit_is_an_error(setup):
    """The verification finds a limit broken (here: a range narrowed after planning) -> error, no trajectory."""
    trained, demo, _ = setup
    limits = RobotLimits("arm4")
    plan = trained.model.plan(demo.q[0], demo.q[-1], constraints=[limits])
    peak = float(plan.path(np.linspace(plan.x_start, plan.x_goal, 200))[:, 1].max())

    class NarrowedAfterPlanning(RobotLimits):
        def verify(self, trajectory):
            narrowed = RobotLimits({"name": "arm4", "position_limits": {"shoulder_flexion": [-0.75, peak - 0.01]}})
            return narrowed.verify(trajectory)

    with pytest.raises(ReproductionError, match=r"left the joint range of shoulder_flexion: it reached [\d.]+ rad"):
        trained.model.reproduce(demo.q[0], demo.q[-1], constraints=[NarrowedAfterPlanning("arm4")])


def test_the_main_job_lists_an_unsettled_reproduction_among_its_failures(setup):
    from psmkit.experiments import _reproduce_all

    trained, demo, _ = setup
    saved = trained.model.options["settle_tolerance"]
    trained.model.options["settle_tolerance"] = 0.0
    try:
        result, trajectories = _reproduce_all(trained, [demo], [], trained.model.space.transform.V[:, 0], None)
    finally:
        trained.model.options["settle_tolerance"] = saved
    assert trajectories == [None] and result["n_failed"] == 1
    assert result["failures"][0].startswith(f"{demo.name}: psm: the rollout did not settle")
