"""The convex frontend: WeightedQP over ProxQP, OSQP and Clarabel.

A small QP with a known solution checks each solver and the re-solve path;
the PSM's own QP (``PhaseSpaceModel(solver=...)``) checks that the three
solvers agree on the optimal objective for every objective preset.
"""

from __future__ import annotations

from importlib import resources

import cvxpy as cp
import numpy as np
import pytest
import yaml

import psmkit
from psmkit.convex import SOLVERS, ProxQPSolver, WeightedQP
from psmkit.errors import ConfigError, InfeasibleError
from psmkit.interfaces import LinearConstraints
from psmkit_plugins.phase_velocity import PhaseVelocityLimit
from psmkit_plugins.psm import PhaseSpaceModel

SOLVER_NAMES = sorted(SOLVERS)
PRESETS = ("table1", "paper", "shape_only")


def objective_preset(name: str) -> list[dict]:
    """The objective list of ``conf/objectives/<name>.yaml``."""
    return yaml.safe_load(resources.files("psmkit_conf").joinpath("objectives", f"{name}.yaml").read_text())


# ---------------------------------------------------------------- a QP with a known solution


@pytest.fixture(scope="module")
def small_problem():
    """Two bases on P = 6, two equalities and one active inequality."""
    rng = np.random.default_rng(1)
    P = 6
    terms = [(rng.normal(size=(8, P)), rng.normal(size=8)), (rng.normal(size=(5, P)), rng.normal(size=5))]
    equality = LinearConstraints(rng.normal(size=(2, P)), np.array([0.3, -0.2]), np.array([0.3, -0.2]), ["e0", "e1"], "equalities")
    return P, terms, equality


def kkt_solution(terms, weights, A_eq, b_eq, rho):
    """argmin sum_k w_k ||L_k p - r_k||^2 + rho ||p||^2 subject to A_eq p = b_eq, by one KKT solve."""
    H = sum(w * L.T @ L for w, (L, _) in zip(weights, terms)) + rho * np.eye(A_eq.shape[1])
    g = sum(w * L.T @ r for w, (L, r) in zip(weights, terms))
    m = A_eq.shape[0]
    K = np.block([[H, A_eq.T], [A_eq, np.zeros((m, m))]])
    return np.linalg.solve(K, np.concatenate([g, b_eq]))[: A_eq.shape[1]]


@pytest.mark.parametrize("solver", SOLVER_NAMES)
def test_equality_qp_matches_the_kkt_solution(small_problem, solver):
    P, terms, equality = small_problem
    qp = WeightedQP(terms, [equality], P, solver=solver, context="test")
    weights = np.array([1.0, 3.0])
    solution = qp.solve(weights)
    expected = kkt_solution(terms, weights, equality.A, equality.lower, qp.rho)
    np.testing.assert_allclose(solution.p, expected, atol=1e-6)
    np.testing.assert_allclose(solution.basis_values, qp.basis_values(expected), rtol=1e-6)
    assert solution.objective == pytest.approx(weights @ qp.basis_values(expected), rel=1e-8)
    assert solution.solve_time > 0


@pytest.mark.parametrize("solver", SOLVER_NAMES)
def test_active_inequality_holds_and_is_tight(small_problem, solver):
    P, terms, equality = small_problem
    free = kkt_solution(terms, [1.0, 1.0], equality.A, equality.lower, 0.0)
    row = np.zeros((1, P))
    row[0, 0] = 1.0
    bound = free[0] - 0.5  # cuts off the unconstrained optimum
    upper = LinearConstraints(row, np.array([-np.inf]), np.array([bound]), ["p0 <= bound"], "cap")
    solution = WeightedQP(terms, [equality, upper], P, solver=solver).solve(np.ones(2))
    assert solution.p[0] == pytest.approx(bound, abs=1e-7)
    np.testing.assert_allclose(equality.A @ solution.p, equality.lower, atol=1e-8)


@pytest.mark.parametrize("solver", SOLVER_NAMES)
def test_resolve_with_new_weights_reuses_the_problem_and_matches_a_fresh_build(small_problem, solver):
    P, terms, equality = small_problem
    qp = WeightedQP(terms, [equality], P, solver=solver)
    assert qp.problem.is_dpp()
    problem = qp.problem
    qp.solve(np.array([1.0, 1.0]))
    again = qp.solve(np.array([0.2, 5.0]))
    assert qp.problem is problem
    fresh = WeightedQP(terms, [equality], P, solver=solver).solve(np.array([0.2, 5.0]))
    assert again.objective == pytest.approx(fresh.objective, rel=1e-7)
    np.testing.assert_allclose(again.p, fresh.p, atol=1e-6)


@pytest.mark.parametrize("solver", SOLVER_NAMES)
def test_infeasible_constraints_raise_naming_the_sets_and_context(small_problem, solver):
    P, terms, _ = small_problem
    row = np.zeros((1, P))
    row[0, 0] = 1.0
    at_least = LinearConstraints(row, np.array([1.0]), np.array([np.inf]), ["p0 >= 1"], "floor_set")
    at_most = LinearConstraints(row, np.array([-np.inf]), np.array([0.0]), ["p0 <= 0"], "ceiling_set")
    qp = WeightedQP(terms, [at_least, at_most], P, solver=solver, context="start A, goal B")
    with pytest.raises(InfeasibleError, match=r"constraint sets: ceiling_set, floor_set; start A, goal B"):
        qp.solve()


def test_bad_solver_weights_and_options_are_refused(small_problem):
    P, terms, equality = small_problem
    with pytest.raises(ConfigError, match=r"unknown QP solver 'gurobi'; choose one of \['clarabel', 'osqp', 'proxqp', 'proxqp_cvxpy'\]"):
        WeightedQP(terms, [equality], P, solver="gurobi")
    qp = WeightedQP(terms, [equality], P)
    with pytest.raises(ConfigError, match="weights must be 2 finite nonnegative numbers"):
        qp.solve(np.array([1.0, -1.0]))
    with pytest.raises(ConfigError, match="weights must be 2 finite nonnegative numbers, got shape \\(3,\\)"):
        qp.solve(np.ones(3))
    with pytest.raises(ConfigError, match="weights must be 2 finite nonnegative numbers"):
        qp.solve(np.array([1.0, np.nan]))


def test_proxqp_options_are_applied_not_ignored():
    x = cp.Variable(2)
    problem = cp.Problem(cp.Minimize(cp.sum_squares(x - 1)), [x >= 0, cp.sum(x) == 1])
    problem.solve(solver=ProxQPSolver(), eps_abs=1e-10, backend="dense")
    np.testing.assert_allclose(x.value, [0.5, 0.5], atol=1e-9)
    with pytest.raises(ConfigError, match="unknown proxqp setting 'eps_absolute'"):
        problem.solve(solver=ProxQPSolver(), eps_absolute=1e-10)
    with pytest.raises(ConfigError, match="proxqp backend must be 'sparse' or 'dense'"):
        problem.solve(solver=ProxQPSolver(), backend="gpu")
    # The same run through cvxpy's own interface silently drops the unknown option.
    problem.solve(solver="PROXQP", eps_absolute=1e-10)


# ------------------------------------------------------------------- the PSM's own QP


@pytest.fixture(scope="module")
def scaption():
    demos = psmkit.load_dataset("synthetic", exercise="scaption")
    therapist = psmkit.training_set(demos)
    return therapist, therapist[0].q_smooth[0], therapist[0].q_smooth[-1]


@pytest.fixture(scope="module")
def preset_models(scaption):
    """Per preset, the trained model's plain data (to rebuild it with any solver)."""
    therapist, _, _ = scaption
    out = {}
    for preset in PRESETS:
        trained = psmkit.train(therapist, learner=None, evaluator=None, objectives=objective_preset(preset))
        out[preset] = (trained.model.to_data(), trained.model.families)
    return out


def with_solver(data, solver: str, **options) -> PhaseSpaceModel:
    (arrays, meta), families = data
    model = PhaseSpaceModel.from_data(arrays, {**meta, "options": {**meta["options"], "solver": solver, **options}})
    model.restore_objectives(families)
    return model


@pytest.mark.parametrize("limited", [False, True], ids=["unconstrained", "phase_velocity_limit"])
@pytest.mark.parametrize("preset", PRESETS)
def test_solvers_agree_on_the_psm_objective(preset_models, scaption, preset, limited):
    _, start, goal = scaption
    constraints = [PhaseVelocityLimit()] if limited else []
    objectives = {}
    for solver in SOLVER_NAMES:
        model = with_solver(preset_models[preset], solver)
        assert model.options["solver"] == solver
        objectives[solver] = model.plan(start, goal, constraints=constraints).info["objective"]
    values = np.array(list(objectives.values()))
    assert np.all(values > 0)
    # Measured 1e-9 relative spread or less for every preset.
    assert (values.max() - values.min()) / values.max() < 1e-5, objectives
