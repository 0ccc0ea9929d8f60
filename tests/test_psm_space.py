"""The PSM's characteristic space: linear maps, parameter layout, conditioning.

Every characteristic ``f(x) = A(x) p + b(x)`` of :class:`PSMSpace` is checked
against the independently written evaluation of a plan (:class:`PSMPlan`) and
against finite differences of that evaluation; the layout is checked to be
segment-local monomials, which keep the QP's Hessian conditioned the same
whatever the phase scale.
"""

from __future__ import annotations

from math import comb

import numpy as np
import pytest

import psmkit
from psmkit.errors import ConfigError
from psmkit.phase import PhaseTransform
from psmkit_plugins.psm import PhaseSpaceModel, PSMPlan, PSMSpace
from psmkit_plugins.table1 import Curvature, Direction, Discomfort, Effort, KineticEnergy


def table1_expert():
    """The five Table I families with expert desired values (the default preset)."""
    return [Effort("expert"), KineticEnergy("expert"), Discomfort("expert"), Direction("expert"), Curvature("expert")]


@pytest.fixture(scope="module")
def therapist():
    return psmkit.training_set(psmkit.load_dataset("synthetic", exercise="lateral_raise"))


@pytest.fixture(scope="module")
def random_plan(therapist):
    """A plan with random parameters (no constraints hold) on a fitted space, bound to a moving start."""
    model = PhaseSpaceModel().fit(therapist)
    space = model.space
    cuts = space.cut_points
    bound = space.bound(cuts[0] + 0.1 * (cuts[1] - cuts[0]), cuts[-1], energy_start=0.3)
    p = np.random.default_rng(7).normal(size=space.n_params)
    return bound, PSMPlan(bound, p, {})


def interior_phases(cuts: np.ndarray) -> np.ndarray:
    """Phases well inside every segment, plus two beyond each end (extrapolated end segments)."""
    inner = [c0 + t * (c1 - c0) for c0, c1 in zip(cuts[:-1], cuts[1:]) for t in (0.15, 0.5, 0.85)]
    width = cuts[1] - cuts[0]
    return np.array([cuts[0] - 0.3 * width, *inner, cuts[-1] + 0.3 * width])


def evaluate(space: PSMSpace, p: np.ndarray, characteristic: str, dim: int | None, x: np.ndarray) -> np.ndarray:
    A, b = space.model_map(characteristic, dim, np.atleast_1d(x))
    return A @ p + b


# ------------------------------------------------------------------ maps vs evaluated model


def test_maps_match_the_evaluated_plan(random_plan):
    space, plan = random_plan
    x = interior_phases(space.cut_points)
    for dim in range(space.n_lateral):
        lateral = np.array([plan.lateral(float(xi)) for xi in x])  # (m, 3, n-1): value, slope, bend
        for k, characteristic in enumerate(("position", "direction", "curvature")):
            np.testing.assert_allclose(
                evaluate(space, plan.p, characteristic, dim, x), lateral[:, k, dim], rtol=1e-12, atol=1e-12
            )
    np.testing.assert_allclose(evaluate(space, plan.p, "effort", None, x), [plan.effort(float(v)) for v in x], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(
        evaluate(space, plan.p, "kinetic_energy", None, x), [plan.energy(float(v)) for v in x], rtol=1e-12, atol=1e-12
    )


def central_difference(function, x: np.ndarray, step: float) -> np.ndarray:
    return (function(x + step) - function(x - step)) / (2.0 * step)


@pytest.mark.parametrize(("value", "derivative"), [("position", "direction"), ("direction", "curvature")])
def test_lateral_derivative_maps_match_finite_differences(random_plan, value, derivative):
    space, plan = random_plan
    x = interior_phases(space.cut_points)
    step = 1e-6 * float(np.ptp(space.cut_points))
    which = ("position", "direction").index(value)
    for dim in range(space.n_lateral):
        # Differentiate both the evaluated plan and the map of the lower characteristic.
        finite_plan = central_difference(
            lambda v, dim=dim: np.array([plan.lateral(float(xi))[which][dim] for xi in v]), x, step
        )
        finite_map = central_difference(lambda v, dim=dim: evaluate(space, plan.p, value, dim, v), x, step)
        mapped = evaluate(space, plan.p, derivative, dim, x)
        scale = max(1.0, float(np.max(np.abs(mapped))))
        assert np.max(np.abs(finite_plan - mapped)) < 1e-7 * scale
        assert np.max(np.abs(finite_map - mapped)) < 1e-7 * scale


def test_effort_map_is_half_the_phase_derivative_of_kinetic_energy(random_plan):
    space, plan = random_plan
    x = interior_phases(space.cut_points)
    step = 1e-6 * float(np.ptp(space.cut_points))
    finite = central_difference(lambda v: np.array([plan.energy(float(xi)) for xi in v]), x, step)
    mapped = evaluate(space, plan.p, "effort", None, x)
    assert np.max(np.abs(finite / 2.0 - mapped)) < 1e-7 * max(1.0, float(np.max(np.abs(mapped))))


def test_kinetic_energy_starts_at_the_bound_energy_and_integrates_effort(random_plan):
    space, plan = random_plan
    context = space.context
    assert evaluate(space, plan.p, "kinetic_energy", None, context.x_start)[0] == pytest.approx(0.3, abs=1e-13)
    nodes, weights = np.polynomial.legendre.leggauss(8)  # u is linear per segment: exact per piece
    cuts = space.cut_points
    pieces = [context.x_start, *cuts[(cuts > context.x_start) & (cuts < context.x_goal)], context.x_goal]
    integral = 0.0
    for low, high in zip(pieces[:-1], pieces[1:]):
        half = 0.5 * (high - low)
        integral += half * weights @ evaluate(space, plan.p, "effort", None, low + half * (nodes + 1))
    energy_goal = evaluate(space, plan.p, "kinetic_energy", None, context.x_goal)[0]
    assert energy_goal == pytest.approx(0.3 + 2.0 * integral, rel=1e-12)


def test_effort_is_continuous_by_construction(random_plan):
    space, plan = random_plan
    for cut in space.cut_points[1:-1]:
        before, after = evaluate(space, plan.p, "effort", None, np.array([cut - 1e-12, cut + 1e-12]))
        assert abs(before - after) < 1e-9


# -------------------------------------------------------------------------------- layout


def test_parameter_layout_is_segment_local_monomials(random_plan):
    space, _ = random_plan
    n_lateral, S, order = space.n_lateral, space.n_segments, space.order
    assert space.n_params == (S + 1) + n_lateral * S * order
    cuts = space.cut_points
    for dim in range(n_lateral):
        for segment in range(S):
            tau = np.array([0.0, 0.25, 0.5, 0.99])
            x = cuts[segment] + tau * (cuts[segment + 1] - cuts[segment])
            A, b = space.model_map("position", dim, x)
            columns = space.lateral_index(dim, segment)
            np.testing.assert_allclose(A[:, columns], tau[:, None] ** np.arange(order), atol=1e-12)
            outside = np.ones(space.n_params, dtype=bool)
            outside[columns] = False
            assert not np.any(A[:, outside]) and not np.any(b)
    # The timing block is u at the cut points: u(c_j) = p[j].
    A, _ = space.model_map("effort", None, cuts[:-1])
    np.testing.assert_array_equal(A[:, : S + 1], np.eye(S + 1)[:S])


def to_raw_monomials(space: PSMSpace) -> np.ndarray:
    """M with p_local = M p_raw, where p_raw holds coefficients of x^k on each segment."""
    M = np.eye(space.n_params)
    widths = np.diff(space.cut_points)
    for dim in range(space.n_lateral):
        for segment in range(space.n_segments):
            c, h = space.cut_points[segment], widths[segment]
            block = np.zeros((space.order, space.order))
            for k in range(space.order):  # x^k = (c + h tau)^k = sum_d C(k, d) c^(k-d) h^d tau^d
                for d in range(k + 1):
                    block[d, k] = comb(k, d) * c ** (k - d) * h**d
            columns = space.lateral_index(dim, segment)
            M[columns, columns] = block
    return M


@pytest.fixture(scope="module")
def hessians_at_two_phase_scales(therapist):
    """Expert-normalised Hessians of the same motion with phase ranges 100x apart.

    The demonstrations are shrunk (joint values x 0.01) rather than grown, which
    would look like degrees to the Demonstration check.
    """
    out = {}
    for scale in (1.0, 0.01):
        demos = [d.with_(q=d.q * scale) for d in therapist]
        model = PhaseSpaceModel().fit(demos)
        problem = model.use_objectives(table1_expert(), demos)
        weights = 1.0 / problem.expert_values.mean(axis=0)  # each basis normalised by the expert's mean
        space = model.space
        bound = space.bound(space.cut_points[0], space.cut_points[-1], 0.0)
        terms, index = model.terms(bound)
        H = sum(w * (L.T @ L) for w, (L, _) in zip(weights[index], terms))
        out[scale] = (space, H, problem.expert_values, [b.characteristic for b in model.bases])
    return out


def test_expert_values_scale_with_the_phase(hessians_at_two_phase_scales):
    """J^e of a characteristic with units rad^a per phase^b, integrated over dx, scales as 0.01^(2(a - b) + 1)."""
    _, _, large, characteristics = hessians_at_two_phase_scales[1.0]
    _, _, small, _ = hessians_at_two_phase_scales[0.01]
    exponent = {"effort": 3, "kinetic_energy": 5, "position": 3, "direction": 1, "curvature": -1}
    expected = large * np.array([0.01 ** exponent[c] for c in characteristics])
    np.testing.assert_allclose(small, expected, rtol=1e-4)


def test_hessian_condition_does_not_depend_on_the_phase_scale(hessians_at_two_phase_scales):
    space, H_large, _, _ = hessians_at_two_phase_scales[1.0]
    small_space, H_small, _, _ = hessians_at_two_phase_scales[0.01]
    assert np.ptp(small_space.cut_points) == pytest.approx(0.01 * np.ptp(space.cut_points), rel=1e-9)
    T = space.n_timing
    for block in (slice(None), slice(0, T), slice(T, None)):
        cond_large = np.linalg.cond(H_large[block, block])
        cond_small = np.linalg.cond(H_small[block, block])
        assert cond_small == pytest.approx(cond_large, rel=1e-3)
    # Measured 155 (timing, u at 6 cut points) and 980 (lateral block, 60 coefficients).
    assert np.linalg.cond(H_large[:T, :T]) < 1e3
    assert np.linalg.cond(H_large[T:, T:]) < 1e4


def test_raw_monomials_would_be_ill_conditioned_and_scale_dependent(hessians_at_two_phase_scales):
    conds = {}
    for scale, (space, H, _, _) in hessians_at_two_phase_scales.items():
        M = to_raw_monomials(space)
        T = space.n_timing
        conds[scale] = (np.linalg.cond(H[T:, T:]), np.linalg.cond((M.T @ H @ M)[T:, T:]))
    local, raw = conds[1.0]
    assert raw > 100 * local  # measured 7.1e5 against 980
    assert conds[0.01][1] > 1e6 * raw  # measured 2e15: raw x^k at a 100x smaller phase scale


# -------------------------------------------------------------------------------- errors


def test_model_map_errors(random_plan, therapist):
    space, _ = random_plan
    x = np.array([space.cut_points[1]])
    with pytest.raises(ConfigError, match="no characteristic 'jerk'"):
        space.model_map("jerk", 0, x)
    with pytest.raises(ConfigError, match="needs a lateral dimension in 0..2"):
        space.model_map("direction", None, x)
    with pytest.raises(ConfigError, match="needs a lateral dimension in 0..2"):
        space.model_map("position", 3, x)
    unbound = PhaseSpaceModel().fit(therapist).space
    with pytest.raises(ConfigError, match="not bound to a start and goal"):
        unbound.model_map("kinetic_energy", None, x)


def test_space_options_are_validated(random_plan):
    space, _ = random_plan
    transform = PhaseTransform(space.transform.V, space.cut_points)
    with pytest.raises(ConfigError, match="order .* must be at least 2, got 1"):
        PSMSpace(transform, 1)
    with pytest.raises(ConfigError, match="expert_bandwidth is a fraction of the phase range"):
        PSMSpace(transform, 4, expert_bandwidth=0.0)
    with pytest.raises(ConfigError, match="can only be the desired value of position"):
        space.pose_to_characteristic("direction", np.zeros(4))
    with pytest.raises(ConfigError, match="needs 4 joint values"):
        space.pose_to_characteristic("position", np.zeros(3))
