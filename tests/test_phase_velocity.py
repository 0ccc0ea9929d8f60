"""Constraint set ``phase_velocity_limit``: ``xdot <= v_max`` stretches the motion in time only.

The synthetic shoulder press peaks at about 2.45 rad/s of phase speed, above
the reference study's limit of sqrt(2) rad/s.
"""

from __future__ import annotations

import numpy as np
import pytest

import psmkit
from psmkit.convex import SOLVERS
from psmkit.errors import ConfigError, InfeasibleError
from psmkit_plugins.phase_velocity import PhaseVelocityLimit
from psmkit_plugins.psm import PhaseSpaceModel

V_MAX = float(np.sqrt(2.0))


@pytest.fixture(scope="module")
def shoulder_press():
    demos = psmkit.load_dataset("synthetic", exercise="shoulder_press")
    therapist = psmkit.training_set(demos)
    trained = psmkit.train(therapist, learner=None, evaluator=None)
    demo = therapist[0]
    return (trained.model.to_data(), trained.model.families), demo.q_smooth[0], demo.q_smooth[-1]


def model_with(data, **options) -> PhaseSpaceModel:
    (arrays, meta), families = data
    model = PhaseSpaceModel.from_data(arrays, {**meta, "options": {**meta["options"], **options}})
    model.restore_objectives(families)
    return model


def phase_speed(model: PhaseSpaceModel, trajectory) -> np.ndarray:
    return trajectory.qd @ model.space.transform.V[:, 0]


def path_at_phases(model: PhaseSpaceModel, trajectory, phases: np.ndarray) -> np.ndarray:
    """Rolled-out joint positions at the given phases (the phase increases until the goal)."""
    x = trajectory.q @ model.space.transform.V[:, 0]
    stop = int(np.argmax(x >= phases[-1])) + 1
    x = np.maximum.accumulate(x[:stop])
    return np.column_stack([np.interp(phases, x, trajectory.q[:stop, j]) for j in range(trajectory.q.shape[1])])


@pytest.fixture(scope="module")
def unconstrained(shoulder_press):
    data, start, goal = shoulder_press
    model = model_with(data)
    return model, model.reproduce(start, goal)


@pytest.mark.parametrize("solver", sorted(SOLVERS))
def test_limit_bounds_speed_keeps_the_path_and_stretches_time(shoulder_press, unconstrained, solver):
    data, start, goal = shoulder_press
    free_model, free = unconstrained
    assert phase_speed(free_model, free).max() > V_MAX + 0.5  # measured 2.45 rad/s
    model = model_with(data, solver=solver)
    limited = model.reproduce(start, goal, constraints=[PhaseVelocityLimit(V_MAX)])
    speed = phase_speed(model, limited)
    assert speed.max() <= V_MAX + 1e-3  # measured 1.4115
    assert np.abs(limited.q[-1] - goal).max() < 1e-3
    plan, free_plan = limited.info["plan"], free.info["plan"]
    phases = np.linspace(plan.x_start, plan.x_goal - 1e-3 * (plan.x_goal - plan.x_start), 300)
    # The shape QP does not see the limit: the planned paths agree to solver precision,
    assert np.abs(plan.path(phases) - free_plan.path(phases)).max() < 1e-8
    # and the rolled-out paths at matched phase within 1e-2 rad (measured 2.5e-5 rad).
    assert np.abs(path_at_phases(model, limited, phases) - path_at_phases(free_model, free, phases)).max() < 1e-2
    assert limited.duration > 1.5 * free.duration  # measured 2.30 s against 1.36 s


def test_expert_timing_targets_are_scaled_into_a_uniform_stretch(shoulder_press, unconstrained):
    data, start, goal = shoulder_press
    free_model, free = unconstrained
    free_plan = free.info["plan"]
    plan = model_with(data).plan(start, goal, constraints=[PhaseVelocityLimit(V_MAX)])
    scale = plan.info["timing_scale"]
    phases = np.linspace(free_plan.x_start, free_plan.x_goal, 400)
    # the timing targets of this start/goal context (mapped onto its phase range)
    peak_target = max(
        float(np.max(free_plan.space.desired(b, phases))) for b in free_model.bases if b.characteristic == "kinetic_energy"
    )
    assert scale == pytest.approx(V_MAX**2 / peak_target, rel=1e-12)
    assert 0.2 < scale < 0.5  # measured 0.33
    # xdot^2 -> lambda xdot^2 is a uniform time stretch by 1 / sqrt(lambda):
    energy = np.array([plan.energy(float(x)) for x in phases])
    free_energy = np.array([free_plan.energy(float(x)) for x in phases])
    assert np.abs(energy - scale * free_energy).max() < 2e-2 * V_MAX**2
    assert plan.duration == pytest.approx(free_plan.duration / np.sqrt(scale), rel=2e-2)


def test_a_limit_above_the_peak_changes_nothing(shoulder_press, unconstrained):
    data, start, goal = shoulder_press
    _, free = unconstrained
    plan = model_with(data).plan(start, goal, constraints=[PhaseVelocityLimit(10.0)])
    assert plan.info["timing_scale"] == 1.0
    assert plan.duration == pytest.approx(free.info["plan"].duration, rel=1e-6)


def test_build_gives_one_labelled_row_per_grid_phase(shoulder_press):
    data, start, goal = shoulder_press
    model = model_with(data)
    plan = model.plan(start, goal)
    grid = np.linspace(plan.x_start + 0.01, plan.x_goal, 7)
    rows = PhaseVelocityLimit(1.2).build(plan.space, {"grid": grid, "model": model})
    assert rows.A.shape == (7, plan.space.n_params) and rows.source == "phase_velocity_limit"
    assert np.all(np.isneginf(rows.lower))
    energy = rows.A @ plan.p + (1.44 - rows.upper)  # A p + b, since upper = v_max^2 - b
    np.testing.assert_allclose(energy, [plan.energy(float(x)) for x in grid], rtol=1e-10, atol=1e-12)
    assert rows.labels[0] == f"phase speed <= 1.2 rad/s at x={grid[0]:.6g}"


@pytest.mark.parametrize("solver", sorted(SOLVERS))
def test_a_limit_below_the_positivity_floor_is_infeasible(shoulder_press, solver):
    data, start, goal = shoulder_press
    model = model_with(data, solver=solver, min_energy=1e-2)  # xdot >= 0.1 rad/s on the grid
    with pytest.raises(InfeasibleError, match=r"constraint sets: phase_velocity_limit, structural; start phase"):
        model.plan(start, goal, constraints=[PhaseVelocityLimit(1e-3)])


@pytest.mark.parametrize("v_max", [0.0, -1.0, float("nan"), float("inf")])
def test_v_max_must_be_a_positive_speed(v_max):
    with pytest.raises(ConfigError, match="v_max must be a positive speed in rad/s"):
        PhaseVelocityLimit(v_max)


def test_registered_with_the_reference_default():
    limit = psmkit.load_registry().create("constraint", "phase_velocity_limit")
    assert limit.max_phase_speed() == pytest.approx(V_MAX)
    assert repr(limit) == "PhaseVelocityLimit(v_max=1.414 rad/s)"
