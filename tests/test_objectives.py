"""Basis objectives: quadrature, model and expert sides, desired values (plugin ``table1``).

``J_b = integral over segment j of (f(x) - v(x))^2 dx``. The model side is a
quadratic ``||L p - r||^2`` from Gauss-Legendre quadrature, which must be
exact for the PSM's polynomial characteristics; the expert side integrates a
demonstration's own characteristic over its own phase range.
"""

from __future__ import annotations

from importlib import resources

import numpy as np
import pytest
import yaml
from scipy.integrate import quad

import psmkit
from psmkit.errors import ConfigError
from psmkit.objectives import (
    EXPERT_PANELS,
    QUADRATURE_NODES,
    CharacteristicObjective,
    basis_integral,
    basis_integrals,
    expert_quadrature,
    segment_quadrature,
)
from psmkit.testing import adaptive_integral
from psmkit_plugins.psm import PhaseSpaceModel
from psmkit_plugins.table1 import Curvature, Direction, Discomfort, Effort, KineticEnergy

FAMILIES = (Effort, KineticEnergy, Discomfort, Direction, Curvature)
PRESETS = ("table1", "paper", "shape_only")
NEUTRAL_POSE = np.array([0.0, 0.0, 0.0, np.pi / 2])


def objective_preset(name: str) -> list[dict]:
    return yaml.safe_load(resources.files("psmkit_conf").joinpath("objectives", f"{name}.yaml").read_text())


@pytest.fixture(scope="module")
def therapist():
    return psmkit.training_set(psmkit.load_dataset("synthetic", exercise="forward_raise"))


@pytest.fixture(scope="module")
def fitted(therapist):
    """A psm fitted on the therapist demonstrations, and a bound copy of its space."""
    model = PhaseSpaceModel().fit(therapist)
    space = model.space
    cuts = space.cut_points
    bound = space.bound(cuts[0] + 0.3 * (cuts[1] - cuts[0]), cuts[-1] - 0.2 * (cuts[-1] - cuts[-2]), 0.5)
    return model, bound


# ------------------------------------------------------------------------- quadrature


@pytest.mark.parametrize("degree", [0, 3, 7, 2 * QUADRATURE_NODES - 1])
def test_segment_quadrature_is_exact_up_to_degree_15(degree):
    coefficients = np.random.default_rng(degree).normal(size=degree + 1)
    nodes, weights = segment_quadrature(-0.4, 1.3)
    antiderivative = np.polynomial.polynomial.polyint(coefficients)
    exact = np.polynomial.polynomial.polyval(1.3, antiderivative) - np.polynomial.polynomial.polyval(-0.4, antiderivative)
    assert weights @ np.polynomial.polynomial.polyval(nodes, coefficients) == pytest.approx(exact, rel=1e-13, abs=1e-13)


def _piecewise_cubic(seed: int, low: float, high: float, pieces: int):
    """A random discontinuous piecewise cubic on [low, high] and its breaks."""
    rng = np.random.default_rng(seed)
    breaks = np.sort(rng.uniform(low, high, pieces - 1))
    coefficients = rng.normal(size=(pieces, 4))

    def f(x):
        piece = np.searchsorted(breaks, x, side="right")
        return np.sum(coefficients[piece] * np.asarray(x)[:, None] ** np.arange(4), axis=1)

    def exact(a, b):  # integral of f^2 over [a, b], piece by piece
        edges = np.concatenate([[a], breaks[(breaks > a) & (breaks < b)], [b]])
        total = 0.0
        for left, right in zip(edges[:-1], edges[1:]):
            c = coefficients[np.searchsorted(breaks, 0.5 * (left + right), side="right")]
            square = np.polynomial.polynomial.polyint(np.polynomial.polynomial.polymul(c, c))
            total += np.polynomial.polynomial.polyval(right, square) - np.polynomial.polynomial.polyval(left, square)
        return total

    return f, breaks, exact


def test_expert_quadrature_is_exact_between_breakpoints():
    """A piecewise cubic squared (degree 6) with jumps: exact once the breaks are given, not without."""
    f, breaks, exact = _piecewise_cubic(1, -0.3, 1.2, 37)
    intervals = [[(-0.3, 0.1), (0.1, 0.5)], [], [(0.7, 0.7)], [(0.45, 1.2)], [(0.2, 0.9)]]  # overlapping too
    expected = [sum(exact(a, b) for a, b in pieces if b > a) for pieces in intervals]
    np.testing.assert_allclose(basis_integrals(f, intervals, breaks), expected, rtol=1e-12, atol=1e-14)
    for pieces, value in zip(intervals, expected):
        assert sum(basis_integral(f, a, b, breaks) for a, b in pieces) == pytest.approx(value, rel=1e-12, abs=1e-14)
    assert not np.allclose(basis_integrals(f, intervals), expected, rtol=1e-6)
    nodes, weights = expert_quadrature(-0.3, 1.2, breaks=breaks)
    assert weights @ f(nodes) ** 2 == pytest.approx(exact(-0.3, 1.2), rel=1e-12)


def test_expert_quadrature_without_breakpoints_is_8_panels_of_8_nodes():
    nodes, weights = expert_quadrature(0.2, 1.8)
    assert nodes.size == EXPERT_PANELS * QUADRATURE_NODES
    for panel in range(EXPERT_PANELS):
        low = 0.2 + 1.6 * panel / EXPERT_PANELS
        x, w = segment_quadrature(low, low + 1.6 / EXPERT_PANELS)
        np.testing.assert_allclose(nodes[panel * QUADRATURE_NODES : (panel + 1) * QUADRATURE_NODES], x, rtol=0, atol=1e-14)
        np.testing.assert_allclose(weights[panel * QUADRATURE_NODES : (panel + 1) * QUADRATURE_NODES], w, rtol=1e-13)
    # breaks outside the interval change nothing
    outside, _ = expert_quadrature(0.2, 1.8, breaks=[-1.0, 0.2, 1.8, 3.0])
    np.testing.assert_array_equal(outside, nodes)


def test_segment_quadrature_of_an_empty_interval_is_zero():
    _, weights = segment_quadrature(1.0, 1.0)
    assert not weights.any()
    _, weights = segment_quadrature(1.0, 0.5)
    assert not weights.any()


# ------------------------------------------------------------------------ model side


def families_with_constant_targets():
    """Table I families whose desired value is a constant, so each integrand is a polynomial."""
    return [Effort("zero"), KineticEnergy(0.4), Discomfort(NEUTRAL_POSE.tolist()), Direction(0.1), Curvature("zero")]


def set_desired(model, families, demos):
    model.use_objectives(families, demos)
    return [(family, basis) for family in families for basis in family.fit(model.space, demos)]


def test_model_side_is_the_exact_integral_for_polynomial_integrands(fitted, therapist):
    model, bound = fitted
    pairs = set_desired(model, families_with_constant_targets(), therapist)
    bound = model.space.bound(bound.context.x_start, bound.context.x_goal, bound.context.energy_start)
    p = np.random.default_rng(3).normal(size=bound.n_params)
    for family, basis in pairs:
        L, r = family.model_quadratic(basis, bound)
        low, high = bound.segment_domain(basis.segment)

        def integrand(x, basis=basis):
            A, b = bound.model_map(basis.characteristic, basis.dim, np.array([x]))
            return float((A @ p + b - bound.desired(basis, np.array([x])))[0] ** 2)

        reference, _ = quad(integrand, low, high, epsabs=0, epsrel=1e-12, limit=200)
        assert float(np.sum((L @ p - r) ** 2)) == pytest.approx(reference, rel=1e-9), basis.name


def test_first_and_last_segments_extend_to_the_context(fitted):
    _, bound = fitted
    cuts, context = bound.cut_points, bound.context
    assert bound.segment_domain(0) == (context.x_start, cuts[1])
    assert bound.segment_domain(bound.n_segments - 1) == (cuts[-2], context.x_goal)
    assert bound.segment_domain(1, domain=(cuts[0] - 1.0, cuts[-1] + 1.0)) == (cuts[1], cuts[2])
    wide = bound.segment_domain(0, domain=(cuts[0] - 1.0, cuts[-1] + 1.0))
    assert wide == (cuts[0] - 1.0, cuts[1])


# ----------------------------------------------------------------------- expert side


@pytest.mark.filterwarnings("ignore::scipy.integrate.IntegrationWarning")
def test_expert_side_integrates_the_demonstrations_own_characteristic(fitted, therapist):
    model, _ = fitted
    space = model.space
    pairs = set_desired(model, families_with_constant_targets(), therapist)
    demo = therapist[1]
    for family, basis in pairs:
        if basis.dim not in (None, 2):
            continue
        low, high = space.segment_domain(basis.segment, demo=demo)
        reference = adaptive_integral(
            lambda x, basis=basis: (space.expert_values(demo, basis.characteristic, basis.dim, x) - space.desired(basis, x)) ** 2,
            low, high,
        )
        # The expert curves are cubic splines with 200 knots, the desired values tables: the
        # quadrature cuts at both (and where xdot^2 changes sign), so it is exact up to round-off
        # and the reference's own tolerance (8 panels of 8 nodes were 0.4 % off, on curvature).
        assert family.expert_value(basis, space, demo) == pytest.approx(reference, rel=1e-7, abs=1e-14), basis.name


def test_expert_desired_value_is_the_mean_training_characteristic(fitted, therapist):
    model, _ = fitted
    space = model.space
    families = [family(desired="expert") for family in FAMILIES]
    pairs = set_desired(model, families, therapist)
    x = np.linspace(space.cut_points[0], space.cut_points[-1], 57)
    for family, basis in pairs:
        mean = np.mean([space.expert_values(d, basis.characteristic, basis.dim, x) for d in therapist], axis=0)
        np.testing.assert_allclose(family.desired_values(basis, x), mean, rtol=1e-12, atol=1e-12)


def test_a_demonstration_matches_its_own_expert_target(therapist):
    """With one training demonstration and expert targets, its expert values are (nearly) zero."""
    demo = therapist[0]
    model = PhaseSpaceModel().fit([demo])
    problem = model.use_objectives([family(desired="expert") for family in FAMILIES], [demo])
    own = problem.expert_values[0]
    problem_zero = model.use_objectives([Effort(), KineticEnergy(), Discomfort(0.0), Direction(), Curvature()], [demo])
    scale = problem_zero.expert_values[0]
    # The only gap is the linear interpolation of the tabulated desired values.
    assert np.all(own <= 1e-4 * scale + 1e-14)


def test_a_pose_target_becomes_the_lateral_coordinates_of_that_pose(fitted, therapist):
    model, _ = fitted
    space = model.space
    family = Discomfort(NEUTRAL_POSE.tolist())
    bases = family.fit(space, therapist)
    lateral = space.transform.to_phase(NEUTRAL_POSE)[1:]
    x = np.linspace(space.cut_points[0], space.cut_points[-1], 5)
    for basis in bases:
        np.testing.assert_allclose(family.desired_values(basis, x), lateral[basis.dim], rtol=1e-14)


# ------------------------------------------------------------------- bases and presets


@pytest.mark.parametrize("preset", PRESETS)
def test_presets_build_one_basis_per_segment_and_dimension(fitted, therapist, preset):
    model, _ = fitted
    registry = psmkit.load_registry()
    specs = objective_preset(preset)
    families = [registry.create("objective", spec["name"], **{k: v for k, v in spec.items() if k != "name"}) for spec in specs]
    problem = model.use_objectives(families, therapist)
    S, lateral = model.space.n_segments, model.space.n_lateral
    expected = sum(S if family.characteristic in ("effort", "kinetic_energy") else S * lateral for family in families)
    assert len(problem.basis_names) == expected == len(set(problem.basis_names))
    assert problem.expert_values.shape == (len(therapist), expected)
    assert np.all(problem.expert_values >= 0)
    assert np.all(problem.expert_values.mean(axis=0) > 0)
    names = set(problem.basis_names)
    if any(s["name"] == "direction" for s in specs):
        assert f"direction[lateral_1][{S - 1}]" in names
    if any(s["name"] == "effort" for s in specs):
        assert "effort[0]" in names and "effort[4]" in names
    groups = dict(zip(problem.basis_names, problem.groups))
    if "discomfort[lateral_2][0]" in groups:
        assert groups["discomfort[lateral_2][0]"] == "position"
    for family, spec in zip(families, specs):
        assert family.options == {"desired": spec["desired"]}


def test_evaluation_only_family_has_no_model_side(fitted, therapist):
    model, bound = fitted

    class TiltLike(Direction):
        name = "direction_watch"
        model_side = False

    family = TiltLike("expert")
    basis = family.fit(model.space, therapist)[0]
    assert not basis.model_side
    assert family.model_quadratic(basis, bound) is None


# ---------------------------------------------------------------------------- errors


def test_objective_errors(fitted, therapist):
    model, _ = fitted
    with pytest.raises(ConfigError, match="desired must be 'zero', 'expert', a number or a list of numbers, got 'neutral'"):
        Discomfort("neutral")
    family = Direction("expert")
    with pytest.raises(ConfigError, match="'direction' is used before fit"):
        family.desired_values(None, np.zeros(2))

    class Jerk(CharacteristicObjective):
        name = "jerk"
        characteristic = "jerk"

    with pytest.raises(ConfigError, match="needs the characteristic 'jerk', which this model does not have"):
        Jerk().fit(model.space, therapist)
    with pytest.raises(ConfigError, match="can only be the desired value of position"):
        Direction(NEUTRAL_POSE.tolist()).fit(model.space, therapist)
    with pytest.raises(ConfigError, match="needs 4 joint values"):
        Discomfort([0.0, 0.0, 1.0]).fit(model.space, therapist)
    with pytest.raises(ConfigError, match="same name; list each objective once"):
        model.use_objectives([Effort(), Effort("expert")], therapist)
    with pytest.raises(ConfigError, match="needs at least one basis objective"):
        model.use_objectives([], therapist)
