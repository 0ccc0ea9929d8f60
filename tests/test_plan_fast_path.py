"""The planner's fast path (``solver="proxqp"``: FastQP on stacked terms) against the CVXPY reference.

``proxqp_cvxpy`` plans through :class:`psmkit.convex.WeightedQP` with the same
ProxQP settings. The fast path's optimum is certified by its KKT conditions, the
reference stops at ProxQP's tolerance, so they agree to that tolerance
(measured: 1.1e-7 relative objective, 1.6e-7 parameters at worst).
"""

from __future__ import annotations

import numpy as np
import pytest

import psmkit
from psmkit_plugins.phase_velocity import PhaseVelocityLimit
from psmkit_plugins.psm import PhaseSpaceModel
from psmkit_plugins.psm.planqp import stacked_terms

EXERCISES = ("shoulder_press", "lateral_raise", "forward_raise", "scaption")


@pytest.fixture(scope="module")
def trained():
    out = {}
    for exercise in EXERCISES:
        therapist = [d for d in psmkit.load_dataset("synthetic", exercise=exercise) if d.label == "therapist"]
        out[exercise] = (psmkit.train(therapist, evaluator=None).model, therapist)
    return out


def _plan_both(model: PhaseSpaceModel, start, goal, reference_solver: str = "proxqp_cvxpy", **options):
    solver = model.options["solver"]
    try:
        model.options["solver"] = reference_solver
        reference = model.plan(start, goal, **options)
        model.options["solver"] = "proxqp"
        fast = model.plan(start, goal, **options)
    finally:
        model.options["solver"] = solver
    return fast, reference


def _assert_agree(fast, reference):
    objective = reference.info["objective"]
    # 1e-6 relative; the floor is ProxQP's absolute tolerance on objectives near zero (a model
    # whose anchored path targets the demonstration reproduces almost exactly: 3.6e-7)
    assert abs(fast.info["objective"] - objective) <= 1e-6 * abs(objective) + 1e-10
    assert np.abs(fast.p - reference.p).max() <= 1e-5
    assert fast.info["stages"] == reference.info["stages"]


@pytest.mark.parametrize("exercise", EXERCISES)
def test_fast_plan_agrees_with_the_cvxpy_reference_on_every_builtin_exercise(trained, exercise):
    model, demos = trained[exercise]
    for demo in demos:
        _assert_agree(*_plan_both(model, demo.q_smooth[0], demo.q_smooth[-1]))
    # a free final speed and the mean goal (no goal rows)
    _assert_agree(*_plan_both(model, demos[0].q_smooth[0], None, end_at_rest=False))


@pytest.mark.parametrize("exercise", ("shoulder_press", "scaption"))
def test_fast_plan_agrees_under_a_phase_speed_limit(trained, exercise):
    model, demos = trained[exercise]
    # Clarabel as the reference: CVXPY's ProxQP stops 2e-5 of the objective above the optimum here
    fast, reference = _plan_both(
        model, demos[0].q_smooth[0], demos[0].q_smooth[-1], reference_solver="clarabel", constraints=[PhaseVelocityLimit(1.0)]
    )
    _assert_agree(fast, reference)
    assert fast.info["timing_scale"] == reference.info["timing_scale"] < 1.0


def test_stacked_terms_are_the_families_model_quadratics(trained):
    """The batched rows equal each family's own ``model_quadratic``, dense and sparse."""
    model, demos = trained["lateral_raise"]
    start, goal = demos[1].q_smooth[0], demos[1].q_smooth[-1]
    bound = model.bind(start, np.zeros(start.size), float(model.space.transform.phase(goal)))
    bound = bound.with_reference_range(*model.reference_phase_range)
    dense = stacked_terms(model, bound, sparse=False)
    sparse = stacked_terms(model, bound, sparse=True)
    np.testing.assert_array_equal(sparse.M.toarray(), dense.M)
    for (L, r), k in zip(dense.split(), dense.index):
        L_ref, r_ref = model._family_of(k).model_quadratic(model.bases[k], bound)
        np.testing.assert_array_equal(L, L_ref)
        np.testing.assert_array_equal(r, r_ref)


def test_sparse_structural_rows_equal_the_dense_ones(trained):
    model, demos = trained["forward_raise"]
    start, goal = demos[0].q_smooth[0], demos[0].q_smooth[-1]
    rest = np.zeros(start.size)
    bound = model.bind(start, rest, float(model.space.transform.phase(goal)))
    grid = model.phase_grid(bound, model.options["positivity_points"])
    dense = model.structural_constraints(bound, start, rest, goal, rest, grid)
    sparse = model.structural_constraints(bound, start, rest, goal, rest, grid, sparse=True)
    np.testing.assert_array_equal(sparse.A.toarray(), dense.A)
    assert sparse.labels == dense.labels
    np.testing.assert_array_equal(sparse.lower, dense.lower)
    np.testing.assert_array_equal(sparse.phases, dense.phases)


def _minimum_jerk(n: int, seed: int = 0) -> list[psmkit.Demonstration]:
    """Three 3 s minimum-jerk demonstrations of n joints with a sideways excursion (as in bench_psm.py)."""
    rng = np.random.default_rng(seed)
    names = tuple(f"joint_{i + 1}" for i in range(n))
    start, direction, side = rng.uniform(-0.5, 0.5, n), rng.normal(size=n), rng.normal(size=n)
    direction *= 1.5 / np.linalg.norm(direction)
    side -= (side @ direction) / (direction @ direction) * direction
    side *= 0.15 / np.linalg.norm(side)
    demos = []
    for k in range(3):
        t = np.arange(0.0, 3.0 * (1.0 + 0.03 * k), 1.0 / 300.0)
        progress = 10 * (t / t[-1]) ** 3 - 15 * (t / t[-1]) ** 4 + 6 * (t / t[-1]) ** 5
        q = start + 0.01 * k + np.outer(progress, direction * (1.0 + 0.02 * k)) + np.outer(np.sin(np.pi * progress), side)
        q = q + rng.normal(0.0, 0.002, q.shape)
        demos.append(psmkit.Demonstration(t=t, q=q, joint_names=names, label="therapist", name=f"minjerk_{k + 1}"))
    return demos


def test_fast_plan_agrees_on_a_large_sparse_model():
    """n = 14, s = 12: P = 584 > DENSE_LIMIT, so the terms and structural rows are assembled sparse."""
    demos = _minimum_jerk(14)
    model = psmkit.train(demos, model="psm", learner=None, evaluator=None, n_cut_points=12).model
    assert model.space.n_params > 500
    # Clarabel as the reference here: CVXPY's ProxQP stops 1e-6 of the objective above the
    # optimum on this model (the fast path's objective is the lower one)
    _assert_agree(*_plan_both(model, demos[0].q_smooth[0], demos[0].q_smooth[-1], reference_solver="clarabel"))
