"""Weight learners: what each returns on the built-in lateral raise, with numbers."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest
import yaml

import psmkit
from psmkit.errors import ConfigError
from psmkit_plugins.learners import ConsistencyLearner
from psmkit_plugins.psm.plan import PSMPlan

CONF = Path(psmkit.__file__).resolve().parent.parent / "conf"


def _problem(preset: str):
    registry = psmkit.load_registry()
    demos = psmkit.training_set(psmkit.load_dataset("synthetic", exercise="lateral_raise"))
    trained = psmkit.train(demos, learner=None, evaluator=None, registry=registry)
    specs = yaml.safe_load((CONF / "objectives" / f"{preset}.yaml").read_text())
    objectives = [registry.create("objective", s["name"], **{k: v for k, v in s.items() if k != "name"}) for s in specs]
    return trained.model, trained.model.use_objectives(objectives, demos)


@pytest.fixture(scope="module")
def table1():
    return _problem("table1")


@pytest.fixture(scope="module")
def paper():
    return _problem("paper")


def _objective(problem, weights):
    """The reference statement's f(w) = (1/N) sum_d min_p w^T J^m - w^T J^e."""
    inner = np.mean([problem.solve_inner(weights, d) for d in range(problem.n_demonstrations)], axis=0)
    return float(weights @ (inner - problem.expert_values.mean(axis=0)))


def test_reference_learner_is_pinned_degenerate_and_its_ratio_undefined_at_the_limit(paper):
    """The published statement with the published (paper) desired values.

    f is positively homogeneous (f(a w) = a f(w)) and from w = 1 (f = -48)
    L-BFGS-B climbs to f = 1e-4, i.e. to weights under which the optimal PSM
    from each demonstration's start costs as much as the demonstration itself:
    f is 0 up to about 1e-5 of f(1), as it is at w = 0. It ends near the box boundary
    (largest weight 0.99-1) with 25-33 of 55 weights exactly 0 and a weight sum of 5.5-6;
    where exactly moves with 1e-16 changes of the expert values (degenerate).
    The sign of f there is not robust: the supremum is 0 (at w = 0) or, where
    some direction has f > 0 as here, on the box's boundary by homogeneity.
    The ratio w^T J^e / w^T J^m is defined for the returned weights, but is
    0/0 at the limit w = 0, which psm_penalty refuses.
    """
    model, problem = paper
    learned = psmkit.load_registry().create("learner", "reference").learn(problem)
    f = _objective(problem, learned.weights)
    start = _objective(problem, np.ones(len(problem.basis_names)))
    assert start == pytest.approx(-48.2, abs=0.1)
    # f = 0 up to a few 1e-5 of f(1). Where L-BFGS-B stops moves with 1e-16 changes of the
    # expert values: scaling them by 1 +- 1e-16 or 1e-15 gave f from +3e-5 to -8.5e-4 and
    # weight sums 5.2-8.5 with the earlier full-KKT inner solves, -8e-5 to -1.1e-3 and 5.9-8.4 with
    # the null-space ones (both exact to 1e-13): the bounds cover that spread.
    assert abs(f) < 2.5e-3 and abs(f) < 5e-5 * abs(start)
    assert learned.record[-1]["objective"] == pytest.approx(f, abs=1e-9)
    # where on the (nearly) boundary moves with 1e-16 changes in the expert values: degenerate
    assert 0.95 <= learned.weights.max() <= 1.0 and 3.0 <= learned.weights.sum() <= 10.0
    # many weights exactly 0; which and how many is not unique at a degenerate optimum
    # (25 and 33 measured, moving with 1e-10 changes in the expert curves)
    assert 15 <= int(np.sum(learned.weights <= 1e-12)) <= 45
    assert np.all((learned.weights >= 0) & (learned.weights <= 1))
    for scale in (0.5, 2.0):  # homogeneity: f(a w) = a f(w)
        assert _objective(problem, scale * learned.weights) == pytest.approx(scale * f, rel=1e-4, abs=1e-9)
    model.set_weights(learned)
    demos = problem.demos
    ratio = psmkit.load_registry().create("evaluator", "psm_penalty", progress="phase", mode="ratio", domain="own", aggregation="sum")
    penalty = ratio.fit(demos, model).score(demos[0]).penalty
    assert np.isfinite(penalty) and penalty > 0
    model.set_weights(psmkit.LearnedWeights(np.zeros(len(problem.basis_names)), problem.basis_names, "zero"))
    with pytest.raises(ConfigError, match="0/0"):
        psmkit.load_registry().create("evaluator", "psm_penalty", progress="phase", mode="ratio", domain="own", aggregation="sum").fit(demos, model)


def test_cutting_plane_gap_decreases_to_tolerance(table1):
    _, problem = table1
    learned = psmkit.load_registry().create("learner", "cutting_plane", tolerance=1e-3).learn(problem)
    gaps = np.array([r["gap"] for r in learned.record])
    assert learned.converged and gaps[-1] <= 1e-3
    assert gaps[0] > 1.0  # from uniform weights the bound is loose
    assert np.all(np.diff([r["upper"] for r in learned.record]) <= 1e-9)  # the LP bound only falls
    assert np.all(np.diff([r["lower"] for r in learned.record]) >= 0)  # the best f only rises
    assert len(learned.record) <= 30
    assert learned.weights.sum() == pytest.approx(len(problem.basis_names))
    # Its optimum: the best normalised f, below 0 (no weights make the demonstrations optimal).
    assert -0.05 < learned.record[-1]["lower"] < 0


def test_trajectory_matching_reduces_its_loss(table1):
    """The reference configuration: a weight per basis, inner problems from each demonstration's
    own start state with a free end, in-sample."""
    _, problem = table1
    learned = psmkit.load_registry().create(
        "learner", "trajectory_matching", max_iterations=15, contexts="expert", tie="basis", scale="expert_mean"
    ).learn(problem)
    first, last = learned.record[0]["loss"], learned.record[-1]["loss"]
    assert last < 0.85 * first  # measured: 0.82 -> 0.62 in 15 iterations
    assert np.all(learned.weights > 0)
    assert learned.weights.sum() == pytest.approx(len(problem.basis_names))


def test_trajectory_matching_default_ties_weights_per_group_in_reproduction_contexts(table1):
    """Default: one free weight per group on the consistency scale, each training demonstration
    reproduced from rest to rest with the others' desired values; the loss does not grow."""
    _, problem = table1
    registry = psmkit.load_registry()
    learned = registry.create("learner", "trajectory_matching", max_iterations=15).learn(problem)
    assert learned.record[-1]["loss"] <= learned.record[0]["loss"]
    consistency = registry.create("learner", "consistency").learn(problem).weights
    ratio = learned.weights / consistency
    groups = np.array(problem.groups)
    for group in set(problem.groups):  # tied: one multiplier per group
        members = ratio[groups == group]
        assert np.ptp(members) < 1e-9 * members.max()
    assert learned.weights.sum() == pytest.approx(len(problem.basis_names))


def test_reproduction_contexts_pose_each_demonstration_from_its_first_to_its_last_pose(table1):
    _, problem = table1
    reproduction = problem.for_reproduction(leave_one_out=True)
    assert reproduction.for_reproduction(leave_one_out=True) is reproduction
    p = reproduction.solve_params(np.ones(len(problem.basis_names)), 0)
    demo = problem.demos[0]
    bound, _, _ = reproduction._bound(0)
    transform = problem.model.space.transform
    assert bound.context.x_start == pytest.approx(float(transform.phase(demo.q_smooth[0])))
    assert bound.context.x_goal == pytest.approx(float(transform.phase(demo.q_smooth[-1])))
    plan = PSMPlan(bound, p, {})
    assert plan.energy(bound.context.x_goal) == pytest.approx(0.0, abs=1e-6)  # ends at rest
    # leave one out: demonstration 0's targets are the others' mean, not the training mean
    view = reproduction.inner_model(0)
    assert view is not problem.model and view.space._desired is not problem.model.space._desired


def test_trajectory_matching_refuses_unknown_options():
    registry = psmkit.load_registry()
    for option, value in (("contexts", "future"), ("tie", "joint"), ("scale", "loud")):
        with pytest.raises(ConfigError, match=option):
            registry.create("learner", "trajectory_matching", **{option: value})


def test_uniform_is_the_inverse_expert_mean(table1):
    _, problem = table1
    learned = psmkit.load_registry().create("learner", "uniform").learn(problem)
    expected = 1.0 / problem.expert_values.mean(axis=0)
    np.testing.assert_allclose(learned.weights, expected * len(expected) / expected.sum())


def test_consistency_is_the_shrunk_leave_one_out_spread():
    """The consistency learner: spread = mean leave-one-out value, shrunk halfway to its group's mean."""

    class Fake(psmkit.WeightLearningProblem):
        basis_names = ("a[0]", "a[1]", "b[0]")
        groups = ("a", "a", "b")
        expert_values = np.ones((3, 3))
        model_side = np.ones(3, dtype=bool)
        n_demonstrations = 3
        capabilities = frozenset({"leave_one_out"})

        def solve_inner(self, weights, demo_index):
            raise AssertionError("consistency solves nothing")

        def leave_one_out_values(self):
            return np.array([[1.0, 3.0, 2.0], [1.0, 3.0, 2.0], [1.0, 3.0, 2.0]])

    learned = ConsistencyLearner().learn(Fake())
    spread = np.array([0.5 * 1 + 0.5 * 2, 0.5 * 3 + 0.5 * 2, 2.0])
    expected = (1 / spread) * 3 / np.sum(1 / spread)
    np.testing.assert_allclose(learned.weights, expected)


def test_learners_log_one_record_per_iteration(table1, caplog):
    _, problem = table1
    with caplog.at_level(logging.INFO, logger="psmkit.learners"):
        learned = psmkit.load_registry().create("learner", "cutting_plane", tolerance=1e-2).learn(problem)
    lines = [r for r in caplog.records if "cutting_plane iteration" in r.getMessage()]
    assert len(lines) == len(learned.record) >= 2
    assert all("gap" in r for r in learned.record)


def test_learner_options_are_validated():
    registry = psmkit.load_registry()
    with pytest.raises(ConfigError, match="initial"):
        registry.create("learner", "reference", initial=2.0)
    with pytest.raises(ConfigError, match="tolerance"):
        registry.create("learner", "cutting_plane", tolerance=0.0)
    with pytest.raises(ConfigError, match="bound"):
        registry.create("learner", "trajectory_matching", bound=0.0)


def test_a_reproduction_view_is_made_once_and_its_solves_count_on_the_problem():
    _, problem = _problem("table1")
    view = problem.for_reproduction(leave_one_out=True)
    assert problem.for_reproduction(leave_one_out=True) is view  # its inner QPs are reused
    assert problem.for_reproduction(leave_one_out=False) is not view
    assert view.for_reproduction(leave_one_out=True) is view
    before = problem.solves
    psmkit.load_registry().create("learner", "trajectory_matching").learn(problem)
    assert view.solves > 0 and problem.solves == before + view.solves
    with pytest.raises(ValueError, match="read-only"):
        problem.leave_one_out_values()[0, 0] = 1.0  # the cached values are shared
