"""The dmp baseline: goal convergence, adaptation, the weight QP, velocity limits, I/O, parity."""

from __future__ import annotations

import json

import numpy as np
import pytest

import psmkit
from psmkit import ConfigError, InfeasibleError, ModelFormatError
from psmkit_plugins.dmp import DMPController, DMPModel
from psmkit_plugins.robot_limits import RobotLimits


class SpeedCap(psmkit.ConstraintSet):
    """A constraint set honoured only the phase_speed way, with any max_phase_speed (even a bad one)."""

    name = "speed_cap"
    honoured_by = frozenset({"phase_speed"})

    def __init__(self, v_max):
        self.v_max = v_max

    def build(self, space, context):
        raise AssertionError("a model without a characteristic space never builds rows")

    def max_phase_speed(self):
        return self.v_max


JOINTS = ("shoulder_abduction", "shoulder_flexion", "shoulder_int_rotation", "elbow_flexion")
START = np.array([0.10, 0.05, 0.00, 0.20])
GOAL = np.array([1.50, 0.25, 0.15, 0.30])


def minimum_jerk_demo(
    seed: int = 0,
    duration: float = 1.5,
    start=START,
    goal=GOAL,
    bump: float = 0.15,
    rate: float = 100.0,
) -> psmkit.Demonstration:
    """Minimum-jerk joint motion from start to goal plus a flexion bump and an elbow wiggle."""
    t = np.arange(0.0, duration + 1e-9, 1.0 / rate)
    s = t / duration
    blend = 10 * s**3 - 15 * s**4 + 6 * s**5
    q = np.asarray(start) + (np.asarray(goal) - np.asarray(start)) * blend[:, None]
    q[:, 1] += bump * np.sin(np.pi * s) ** 2
    q[:, 3] += 0.5 * bump * np.sin(2 * np.pi * s) * np.sin(np.pi * s)
    return psmkit.Demonstration(t, q, JOINTS, label="therapist", name=f"minjerk_{seed}")


@pytest.fixture(scope="module")
def demos() -> list[psmkit.Demonstration]:
    rng = np.random.default_rng(5)
    out = []
    for i in range(3):
        start = START + rng.normal(0, 0.02, 4)
        goal = GOAL + rng.normal(0, 0.03, 4)
        out.append(
            minimum_jerk_demo(
                i, duration=1.4 + 0.1 * i, start=start, goal=goal, bump=0.15 + 0.02 * i
            )
        )
    return out


@pytest.fixture(scope="module")
def model(demos) -> DMPModel:
    return DMPModel().fit(demos)


def test_registered_under_its_name():
    registry = psmkit.load_registry()
    assert registry.get("model", "dmp") is DMPModel


def test_reaches_the_mean_goal_from_a_training_start(model, demos):
    trajectory = model.reproduce(demos[0].q_smooth[0])
    mean_goal = np.mean([d.q_smooth[-1] for d in demos], axis=0)
    assert np.max(np.abs(trajectory.q[-1] - mean_goal)) < 1e-2
    assert np.allclose(trajectory.q[0], demos[0].q_smooth[0])
    assert trajectory.info["tau"] == pytest.approx(np.mean([d.duration for d in demos]))
    assert trajectory.joint_names == JOINTS
    assert (
        trajectory.q.shape == trajectory.qd.shape == trajectory.qdd.shape == (len(trajectory.t), 4)
    )
    # It follows the demonstrations' shape: the flexion bump peaks mid-movement.
    i_peak = int(
        np.argmax(
            trajectory.q[:, 1]
            - np.interp(trajectory.t, [0, trajectory.t[-1]], trajectory.q[[0, -1], 1])
        )
    )
    assert 0.3 < trajectory.t[i_peak] / trajectory.info["tau"] < 0.7


def test_adapts_to_a_new_start_and_goal(model):
    start = np.array([0.30, -0.05, 0.10, 0.10])
    goal = np.array([1.20, 0.40, -0.05, 0.50])
    trajectory = model.reproduce(start, goal)
    assert np.array_equal(trajectory.q[0], start)
    assert np.max(np.abs(trajectory.q[-1] - goal)) < 1e-2
    assert trajectory.info["final_error"] < 1e-2
    assert np.max(np.abs(trajectory.qd[-1])) < 2e-2


def test_reproduces_its_single_demonstration_closely(demos):
    demo = demos[0]
    trajectory = DMPModel().fit([demo]).reproduce(demo.q_smooth[0], demo.q_smooth[-1])
    n = demo.n_samples
    assert np.allclose(trajectory.t[:n], demo.t - demo.t[0])
    assert np.sqrt(np.mean((trajectory.q[:n] - demo.q) ** 2)) < 2e-3


def test_weight_qp_matches_the_normal_equations(model, demos):
    """ProxQP's solution of the joint least-squares QP equals a direct solve (relative 1e-6)."""
    blocks = [model._forcing_targets(d) for d in demos]
    m = sum(b[0].shape[0] for b in blocks)
    for j in range(4):
        gram = sum((a[j] * f).T @ (a[j] * f) for f, _, a in blocks) / m
        linear = sum((a[j] * f).T @ y[:, j] for f, y, a in blocks) / m
        hessian = gram + model.regularization * np.mean(np.diag(gram)) * np.eye(model.n_basis)
        exact = np.linalg.solve(hessian, linear)
        assert np.max(np.abs(model.weights_[j] - exact)) <= 1e-6 * np.max(np.abs(exact))


def test_weight_gaussian_is_the_spread_of_per_demonstration_fits(model, demos):
    n_flat = 4 * model.n_basis
    assert model.demo_weights_.shape == (3, 4, model.n_basis)
    assert model.weights_covariance_.shape == (n_flat, n_flat)
    assert np.allclose(
        model.weights_covariance_, np.cov(model.demo_weights_.reshape(3, -1), rowvar=False)
    )
    assert np.min(np.linalg.eigvalsh(model.weights_covariance_)) > -1e-9 * np.max(
        model.weights_covariance_
    )
    # Three copies of one demonstration: no spread, and each fit is the joint fit.
    same = DMPModel().fit([demos[0]] * 3)
    assert np.allclose(
        same.demo_weights_, same.weights_[None], rtol=1e-6, atol=1e-6 * np.abs(same.weights_).max()
    )
    assert np.max(np.abs(same.weights_covariance_)) < 1e-9 * np.abs(same.weights_).max() ** 2


def test_phase_velocity_limit_slows_the_canonical_system(model, demos):
    start = demos[0].q_smooth[0]
    free = model.reproduce(start)
    v1 = psmkit.phase.principal_axes(demos)[:, 0]
    assert np.allclose(model.phase_axis_, v1)
    peak = float(np.max(np.abs(free.qd @ v1)))
    v_max = 0.6 * peak
    limit = psmkit.load_registry().create("constraint", "phase_velocity_limit", v_max=v_max)
    limited = model.reproduce(start, constraints=[limit])
    assert np.max(np.abs(limited.qd @ v1)) <= v_max + 1e-3
    assert limited.duration > free.duration
    assert limited.info["time_scaling"] == pytest.approx(1 / 0.6, rel=0.02)
    assert limited.info["tau"] == pytest.approx(free.info["tau"] * limited.info["time_scaling"])
    assert (
        "slowed uniformly" in limited.info["note"]
        and "phase_velocity_limit" in limited.info["note"]
    )
    # A uniform slow-down keeps the joint-space path: positions at stretched times agree.
    k = limited.info["time_scaling"]
    for j in range(4):
        stretched = np.interp(free.t * k, limited.t, limited.q[:, j])
        assert (
            np.max(
                np.abs(stretched[: int(0.9 * len(free.t))] - free.q[: int(0.9 * len(free.t)), j])
            )
            < 1e-3
        )


def test_phase_velocity_limit_already_met_changes_nothing(model, demos):
    start = demos[0].q_smooth[0]
    free = model.reproduce(start)
    loose = model.reproduce(
        start, constraints=[SpeedCap(100.0)]
    )
    assert np.array_equal(free.q, loose.q)
    assert loose.info["time_scaling"] == 1.0
    assert "no slowing" in loose.info["note"]


def test_limits_that_need_too_much_slowing_are_infeasible(demos):
    model = DMPModel(max_time_scaling=2.0).fit(demos)
    with pytest.raises(InfeasibleError, match="max_time_scaling = 2"):
        model.reproduce(
            demos[0].q_smooth[0],
            constraints=[SpeedCap(0.1)],
        )


def test_a_start_velocity_above_the_limit_is_infeasible(model, demos):
    fast = model.phase_axis_ * 2.0
    with pytest.raises(InfeasibleError, match="start velocity already has phase speed"):
        model.reproduce(
            demos[0].q_smooth[0],
            start_velocity=fast,
            constraints=[SpeedCap(1.0)],
        )


def test_other_constraint_sets_are_refused_by_name(model, demos):
    with pytest.raises(
        ConfigError,
        match="model 'dmp' cannot honour constraint set 'robot_limits': the set is met through path_rows .* 'dmp' supports phase_speed",
    ):
        model.reproduce(demos[0].q_smooth[0], constraints=[RobotLimits()])


def test_bad_phase_velocity_limit_value(model, demos):
    with pytest.raises(ConfigError, match="needs a positive max_phase_speed"):
        model.reproduce(
            demos[0].q_smooth[0],
            constraints=[SpeedCap(-1)],
        )


def test_start_velocity_is_the_initial_condition(model, demos):
    velocity = np.array([0.3, 0.0, -0.1, 0.05])
    trajectory = model.reproduce(demos[0].q_smooth[0], start_velocity=velocity)
    assert np.array_equal(trajectory.qd[0], velocity)
    assert trajectory.info["final_error"] < 1e-2


def test_state_errors(model, demos):
    with pytest.raises(ConfigError, match=r"start must have shape \(4,\)"):
        model.reproduce(np.zeros(3))
    with pytest.raises(ConfigError, match="goal holds NaN"):
        model.reproduce(START, np.array([np.nan, 0, 0, 0]))
    with pytest.raises(ConfigError, match="goal_velocity must be None or zero"):
        model.reproduce(START, goal_velocity=np.ones(4))
    with pytest.raises(ConfigError, match="not fitted yet"):
        DMPModel().reproduce(START)
    with pytest.raises(ConfigError, match="not fitted yet"):
        DMPModel().to_data()


def test_difference_scaling_refuses_joints_that_never_move(demos):
    still = [d.with_(q=np.column_stack([d.q[:, :3], np.full(d.n_samples, 0.2)])) for d in demos]
    with pytest.raises(ConfigError, match=r"joints \['elbow_flexion'\] end where they start"):
        DMPModel(forcing_scaling="difference").fit(still)


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"n_basis": 1}, "n_basis must be an integer from 2 to 1000"),
        ({"n_basis": 2.5}, "n_basis must be an integer from 2 to 1000"),
        ({"n_basis": 10**8}, "n_basis must be an integer from 2 to 1000, got 100000000"),
        ({"alpha": 0}, "alpha must be a positive number"),
        ({"beta": "x"}, "beta must be a positive number"),
        ({"alpha_z": -1}, "alpha_z must be a positive number or null"),
        ({"basis_overlap": 1.0}, r"basis_overlap must be a number in \(0, 1\)"),
        ({"forcing_scaling": "goal"}, "forcing_scaling must be one of pastor, difference, none"),
        ({"regularization": -1}, "regularization must be a number >= 0"),
        ({"tau": 0}, "tau must be a positive duration"),
        ({"rate_hz": -5}, "rate_hz must be a positive rate"),
        ({"settle_factor": -0.1}, "settle_factor must be a number >= 0"),
        ({"goal_tolerance": 0}, "goal_tolerance must be a positive tolerance"),
        ({"max_time_scaling": 0.5}, "max_time_scaling must be a number >= 1"),
        ({"solver_eps": 0}, "solver_eps must be a positive number"),
    ],
)
def test_invalid_options(options, message):
    with pytest.raises(ConfigError, match=message):
        DMPModel(**options)


def test_controller_carries_the_canonical_state(model, demos):
    start = demos[0].q_smooth[0]
    reference = model.reproduce(start)
    control = model.controller(start)
    assert isinstance(control, DMPController)
    assert control.dt == pytest.approx(1 / model.rate_hz)
    assert np.allclose(control.at(0.0, start, np.zeros(4)), reference.qdd[0])
    # Semi-implicit Euler at 1 kHz (its own rate set by calling it 10 times per 10 ms tick).
    fine = DMPModel(rate_hz=1000.0).fit(demos).controller(start)
    q, qd = start.copy(), np.zeros(4)
    for _ in range(int(1.5 * reference.info["tau"] * 1000)):
        qd = qd + fine(q, qd) * fine.dt
        q = q + qd * fine.dt
    assert np.max(np.abs(q - reference.q[-1])) < 1e-2
    assert fine.t == pytest.approx(int(1.5 * reference.info["tau"] * 1000) * 1e-3)
    fine.reset()
    assert fine.t == 0.0


def test_data_round_trip_is_exact(model, demos, tmp_path):
    arrays, meta = model.to_data()
    json.dumps(meta)
    assert all(isinstance(v, np.ndarray) and v.dtype == float for v in arrays.values())
    restored = DMPModel.from_data(arrays, json.loads(json.dumps(meta)))
    start, goal = np.array([0.2, 0.1, 0.0, 0.25]), np.array([1.4, 0.3, 0.1, 0.3])
    a, b = model.reproduce(start, goal), restored.reproduce(start, goal)
    assert np.array_equal(a.q, b.q) and np.array_equal(a.qdd, b.qdd)
    assert np.array_equal(restored.weights_covariance_, model.weights_covariance_)
    # And through the model files of the API.
    trained = psmkit.train(demos, model="dmp", evaluator=None, learner=None)
    loaded = psmkit.load_model(trained.save(tmp_path / "dmp.psm"))
    assert np.array_equal(
        loaded.model.reproduce(start, goal).q, trained.model.reproduce(start, goal).q
    )


def test_from_data_refuses_malformed_data(model):
    arrays, meta = model.to_data()
    with pytest.raises(ModelFormatError, match="data version 99 is not supported"):
        DMPModel.from_data(arrays, {**meta, "data_version": 99})
    with pytest.raises(ModelFormatError, match=r"lacks arrays \['weights'\]"):
        DMPModel.from_data({k: v for k, v in arrays.items() if k != "weights"}, meta)
    with pytest.raises(ModelFormatError, match="weights have shape"):
        DMPModel.from_data({**arrays, "weights": arrays["weights"][:, :5]}, meta)


# ---------------------------------------------------------------- parity: movement_primitives


@pytest.mark.parametrize(("forcing_scaling", "smooth_scaling"), [("none", False), ("pastor", True)])
def test_parity_with_movement_primitives(demos, forcing_scaling, smooth_scaling):
    """Reproductions agree with ``movement_primitives.dmp.DMP`` configured alike.

    Configured alike: one demonstration; 20 basis functions per joint with mp's centres
    (evenly spaced in time) and widths (neighbours overlap at 0.8); alpha = 25, beta = 6.25;
    alpha_z = -ln(0.01), mp's canonical constant; execution time = tau = the demonstration's
    duration; output every dt = 0.01 s (our rate_hz = 100); our "none"/"pastor" forcing scaling
    = mp's smooth_scaling False/True; a ridge of 1e-8 relative to the Gram diagonal on both
    sides (mp's coefficient is absolute, so it is converted); no settling past tau.

    Differences in details, and the tolerances they justify:
    - mp's RK4 step evaluates the phase at the end of the step instead of its start (a one-step
      phase lead: 1.7e-2 rad apart at dt = 0.01), so mp runs its Euler integrator with
      int_dt = 2e-5, which converges to the exact solution; its error is first order in
      int_dt (2e-4 / 2e-5 rad at int_dt = 1e-4 / 1e-5 against ours with the same weights, whose
      RK4 at 100 Hz is far more accurate): hence 1e-4 rad with the same weights.
    - mp learns from np.gradient finite differences, we from Savitzky-Golay derivatives;
      with each side's own learned weights the reproductions were 2.7e-4 to 2.9e-4 rad apart.
    """
    movement_dmp = pytest.importorskip(
        "movement_primitives.dmp", reason="movement_primitives.dmp needs pytransform3d (test extra)"
    )
    demo = demos[0]
    ours = DMPModel(
        n_basis=20,
        alpha=25.0,
        beta=6.25,
        alpha_z=float(-np.log(0.01)),
        basis_overlap=0.8,
        forcing_scaling=forcing_scaling,
        regularization=1e-8,
        rate_hz=100.0,
        settle_factor=0.0,
    ).fit([demo])
    features, _, _ = ours._forcing_targets(demo)
    theirs = movement_dmp.DMP(
        n_dims=4,
        execution_time=demo.duration,
        dt=0.01,
        n_weights_per_dim=20,
        smooth_scaling=smooth_scaling,
        alpha_y=25.0,
        beta_y=6.25,
        int_dt=2e-5,
    )
    theirs.imitate(
        demo.t,
        demo.q,
        regularization_coefficient=1e-8 * float(np.mean(np.diag(features.T @ features))),
    )
    copy = DMPModel.from_data(*ours.to_data())
    copy.weights_ = theirs.forcing_term.weights_.copy()
    for start, goal in [
        (demo.q[0], demo.q[-1]),
        (np.array([0.3, -0.05, 0.1, 0.1]), np.array([1.2, 0.4, -0.05, 0.5])),
    ]:
        theirs.configure(start_y=start, goal_y=goal)
        t_mp, q_mp = theirs.open_loop(step_function="euler-cython")
        learned = ours.reproduce(start, goal)
        same_weights = copy.reproduce(start, goal)
        n = len(t_mp)
        assert len(learned.t) == n and np.allclose(learned.t, t_mp)
        assert np.max(np.abs(same_weights.q - q_mp)) < 1e-4
        assert np.max(np.abs(learned.q - q_mp)) < 1e-3


def test_the_rollout_says_whether_it_settled(model, demos):
    start, goal = demos[0].q_smooth[0], demos[0].q_smooth[-1]
    assert model.reproduce(start, goal).info["settled"] is True
    saved = model.settle_factor
    model.settle_factor = 0.0  # stop at tau, before the transformation system has settled on a moved goal
    try:
        result = model.reproduce(start, goal + 0.3)
    finally:
        model.settle_factor = saved
    assert result.info["settled"] is False and result.info["final_error"] > model.goal_tolerance
