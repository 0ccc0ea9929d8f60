"""The fast re-solve path (psmkit_plugins.psm.fastqp) against the plain CVXPY path, and its sensitivities."""

from __future__ import annotations

import numpy as np
import pytest

import psmkit
from psmkit.convex import WeightedQP
from psmkit.errors import ConfigError, InfeasibleError
from psmkit.interfaces import LinearConstraints
from psmkit_plugins.psm import FastQP

EXERCISES = ("shoulder_press", "lateral_raise", "forward_raise", "scaption")


@pytest.fixture(scope="module")
def problems():
    """The weight-learning problem of every built-in exercise (3 therapist demonstrations each)."""
    registry = psmkit.load_registry()
    out = {}
    for exercise in EXERCISES:
        demos = psmkit.training_set(psmkit.load_dataset("synthetic", exercise=exercise))
        trained = psmkit.train(demos, learner=None, evaluator=None, registry=registry)
        objectives = [registry.create("objective", o["name"], desired=o["desired"]) for o in psmkit.DEFAULTS["objectives"]]
        out[exercise] = trained.model.use_objectives(objectives, demos)
    return out


def _cvxpy_twin(qp: FastQP) -> WeightedQP:
    terms = []
    for k in range(qp.n_bases):
        rows = qp.row_basis == k
        terms.append((qp.M[rows], qp.r[rows]))
    # Clarabel (interior point) as the reference: CVXPY's ProxQP stops at its tolerance, 3e-4 of
    # the objective above the optimum on the progress timing targets' inner problems
    return WeightedQP(terms, qp.constraint_sets, qp.n_params, "clarabel")


@pytest.mark.parametrize("exercise", EXERCISES)
def test_fast_path_agrees_with_cvxpy_on_every_builtin_exercise(problems, exercise):
    """Objective to 1e-6 relative, parameters to 1e-5, for the weights the learners produce.

    Weights: expert-normalised (``uniform``), the consistency learner's (``consistency``),
    all ones, and a seeded random perturbation. The fast path's optimum is
    certified by its KKT conditions; the CVXPY path stops at ProxQP's tolerance
    (measured agreement: 5e-7 objective, 6e-6 rad/s^2 parameters at worst).
    """
    problem = problems[exercise]
    consistency = psmkit.load_registry().create("learner", "consistency").learn(problem).weights
    for d in range(problem.n_demonstrations):
        fast, index = problem.qp(d)
        assert isinstance(fast, FastQP)
        reference = _cvxpy_twin(fast)
        perturbed = problem.normalising_weights()[index] * np.random.default_rng(d).uniform(0.3, 3.0, index.size)
        for weights in (problem.normalising_weights()[index], consistency[index], np.ones(index.size), perturbed):
            expected = reference.solve(weights)
            got = fast.solve(weights)
            assert abs(got.objective - expected.objective) <= 1e-6 * abs(expected.objective)
            assert np.abs(got.p - expected.p).max() <= 1e-5
            np.testing.assert_allclose(got.basis_values, reference.basis_values(got.p), rtol=1e-12, atol=1e-15)


def test_psm_qp_splits_into_lateral_kkt_blocks_and_one_timing_qp(problems):
    fast, _ = problems["lateral_raise"].qp(0)
    sizes = sorted(b.columns.size for b in fast.blocks)
    assert sizes == [6, 20, 20, 20]  # u at 6 cut points; 3 lateral x 5 segments x 4 coefficients
    assert [b.has_inequalities for b in fast.blocks].count(True) == 1
    timing = next(b for b in fast.blocks if b.has_inequalities)
    assert timing.C.shape[0] == 200  # xdot^2 >= eps on 40 points per segment


def test_warm_re_solves_reuse_the_active_set_and_stay_exact(problems):
    fast, index = problems["scaption"].qp(1)
    weights = problems["scaption"].normalising_weights()[index]
    fast.solve(weights)
    before = fast.proxqp_solves
    for scale in np.linspace(0.9, 1.1, 5):
        solution = fast.solve(weights * scale)
    assert fast.proxqp_solves == before  # every re-solve was certified from the previous active set
    timing = next(b for b in fast.blocks if b.has_inequalities)
    H, g = fast._block_system(timing, (weights * 1.1)[fast.row_basis])
    x = solution.p[timing.columns]
    assert np.all(timing.C @ x >= timing.lower - 1e-9)


def test_weight_gradient_matches_finite_differences(problems):
    problem = problems["lateral_raise"]
    fast, index = problem.qp(0)
    weights = problem.normalising_weights()[index]
    target = np.random.default_rng(3).normal(size=fast.n_params)

    def loss(w):
        p = fast.solve_params(w)
        return float(np.sum((p - target) ** 2)), p

    value, p = loss(weights)
    gradient = fast.weight_gradient(weights, p, 2.0 * (p - target))
    for k in (0, 7, 20, 41):
        step = 1e-6 * weights[k]
        shifted = weights.copy()
        shifted[k] += step
        numeric = (loss(shifted)[0] - value) / step
        assert gradient[k] == pytest.approx(numeric, rel=2e-3, abs=1e-6 * abs(value) / weights[k])


def test_active_inequality_small_qp():
    # min (p0 - 2)^2 + (p1 - 1)^2 subject to p0 + p1 <= 1 and p0 - p1 == 0 -> p = (0.5, 0.5)
    terms = [(np.array([[1.0, 0.0]]), np.array([2.0])), (np.array([[0.0, 1.0]]), np.array([1.0]))]
    rows = LinearConstraints(np.array([[1.0, 1.0], [1.0, -1.0]]), np.array([-np.inf, 0.0]), np.array([1.0, 0.0]), ["sum", "equal"])
    fast = FastQP(terms, [rows], 2)
    np.testing.assert_allclose(fast.solve(np.ones(2)).p, [0.5, 0.5], atol=1e-8)
    np.testing.assert_allclose(fast.solve(np.array([1.0, 3.0])).p, [0.5, 0.5], atol=1e-8)


def test_infeasible_and_bad_weights_raise():
    terms = [(np.eye(2), np.zeros(2))]
    rows = LinearConstraints(np.array([[1.0, 0.0], [1.0, 0.0]]), np.array([1.0, -np.inf]), np.array([np.inf, 0.0]), ["a", "b"])
    with pytest.raises(InfeasibleError, match="cannot all hold"):
        FastQP(terms, [rows], 2, context="test").solve(np.ones(1))
    with pytest.raises(ConfigError, match="nonnegative"):
        FastQP(terms, [], 2).solve(np.array([-1.0]))


def test_a_block_proxqp_gives_up_on_goes_to_clarabel_and_stays_exact(problems, monkeypatch):
    """Past ProxQP's iteration limits a block is solved by Clarabel, then polished, and its later
    solves go straight there (the badly scaled timing block of a very slow plan took ProxQP
    2.2 million iterations, 50 s; Clarabel 2 ms)."""
    from psmkit_plugins.psm import fastqp

    monkeypatch.setattr(fastqp, "PROXQP_MAX_ITER", 1)  # every ProxQP solve stops at its limit
    problem = problems["lateral_raise"]
    fast, index = problem.qp(0)
    forced = FastQP([(fast.M[fast.row_basis == k], fast.r[fast.row_basis == k]) for k in range(fast.n_bases)],
                    fast.constraint_sets, fast.n_params, active_set_steps=0)
    reference = _cvxpy_twin(fast)
    weights = problem.normalising_weights()[index]
    for scale in (1.0, 1.5):
        expected = reference.solve(weights * scale)
        got = forced.solve(weights * scale)
        assert abs(got.objective - expected.objective) <= 1e-6 * abs(expected.objective)
        assert np.abs(got.p - expected.p).max() <= 1e-5
    assert forced.proxqp_solves == 1 and forced.clarabel_solves == 2


@pytest.mark.parametrize("n_eq", [0, 1])
def test_clarabel_gives_proxqps_solution_and_multipliers(n_eq):
    """On rows bounded above, below, on both sides and with equal bounds (np.inf for none): the same
    x and the same signed multipliers (z > 0 where the upper bound holds, z < 0 the lower), which
    the polish reads the active set from."""
    from types import SimpleNamespace

    rng = np.random.default_rng(3 + n_eq)
    n = 5
    fast = FastQP([(np.eye(n), np.ones(n))], [], n)
    A = rng.normal(size=(n_eq, n))
    C = rng.normal(size=(6, n))
    lower = np.array([-np.inf, -0.1, -0.2, 0.0, -np.inf, -0.3])
    upper = np.array([0.1, np.inf, 0.2, 0.0, np.inf, 0.3])
    block = SimpleNamespace(A_eq=A, b_eq=np.zeros(n_eq), C=C,
                            lower=np.clip(lower, -1e20, 1e20), upper=np.clip(upper, -1e20, 1e20))
    Q = rng.normal(size=(n, n))
    H, g = Q @ Q.T + np.eye(n), 5.0 * rng.normal(size=n)
    fast._solvers.append(None)
    x_prox, z_prox = fast._solve_proxqp(len(fast._solvers) - 1, block, H, g)
    x_clar, z_clar = fast._solve_clarabel(block, H, g)
    np.testing.assert_allclose(x_clar, x_prox, atol=1e-7)
    np.testing.assert_allclose(z_clar, z_prox, atol=1e-6 * max(1.0, np.abs(z_prox).max()))
    assert (np.abs(z_prox) > 1e-6).sum() >= 2 and (z_prox > 1e-6).any() and (z_prox < -1e-6).any()
