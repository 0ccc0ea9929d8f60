"""The fast learning paths of issue 14 give what the slow ones gave, and memory stays linear in T.

- the IOC learners reach the weights they reached before the fast paths (recorded with
  the code before them, ``tests/data/learned_weights_before_fast_paths.json``, on three
  therapist demonstrations of the built-in lateral raise stored beside it, so a change of
  the synthetic generator cannot take the comparison away);
- the null-space solve of equality-only blocks handles redundant and conflicting equalities;
- the cut LP built once in HiGHS has the optimum of the same LP rebuilt in CVXPY;
- the FFT Savitzky-Golay path agrees with ``scipy.signal.savgol_filter``;
- training on 3 x 20k samples keeps the traced peak allocation under a bound that
  any step quadratic in the samples would break (a 60k x 60k float matrix is 27 GiB).

The fast inner QP against the CVXPY reference on every built-in exercise is in test_fastqp.py.
"""

from __future__ import annotations

import json
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from scipy.signal import savgol_filter

import psmkit
from psmkit.errors import InfeasibleError
from psmkit.interfaces import LinearConstraints
from psmkit.smoothing import DIRECT_WINDOW, _savgol, derivatives
from psmkit_plugins.learners_ioc import _CutLP
from psmkit_plugins.psm import FastQP

DATA = Path(__file__).parent / "data"
RECORDED = json.loads((DATA / "learned_weights_before_fast_paths.json").read_text())


@pytest.fixture(scope="module")
def lateral_raise():
    registry = psmkit.load_registry()
    demos = psmkit.training_set(
        psmkit.load_dataset("files", path=str(DATA / "lateral_raise_therapist"), signals=["trunk_tilt"], registry=registry)
    )
    # the timing targets of the recording (mean xdot^2 at equal phase): the comparison is of the
    # learning paths, not of the targets
    model = {"name": "psm", "timing_targets": "phase", "timing_blend": 0.0}
    trained = psmkit.train(demos, model, learner=None, evaluator=None, registry=registry)
    objectives = [registry.create("objective", o["name"], desired=o["desired"]) for o in psmkit.DEFAULTS["objectives"]]

    def fresh():
        problem = trained.model.use_objectives(objectives, demos)
        # a deliberate change of the default objectives or their quadrature changes these
        # values; then record the weights again with the code before the fast paths (commit
        # 1154cd4) with that change applied to it (the JSON's "about" says which), so that the
        # fast paths are still compared with the code before them, on the same expert values
        np.testing.assert_allclose(
            problem.expert_values, RECORDED["expert_values"], rtol=1e-9, atol=0,
            err_msg="the default objectives changed since the weights were recorded; record them again",
        )
        return problem

    return registry, fresh


@pytest.mark.parametrize(("name", "tolerance"), [("reference", 1e-4), ("cutting_plane", 1e-6)])
def test_converging_learners_reach_the_recorded_weights(lateral_raise, name, tolerance):
    """reference and cutting_plane: the same weights as before the fast paths.

    cutting_plane: 1e-12 of the largest weight apart (measured). reference: its L-BFGS-B
    ends in a failed line search ('ABNORMAL'), where it stops moves with the data: the
    fast inner solves alone left it 3.5e-8 apart, round-off changes (1e-13) of the
    smoothed demonstrations 3.2e-5, the objective 6e-6 relative.
    """
    registry, fresh = lateral_raise
    learned = registry.create("learner", name).learn(fresh())
    recorded = np.array(RECORDED["learners"][name]["weights"])
    np.testing.assert_allclose(learned.weights, recorded, rtol=0, atol=tolerance * np.abs(recorded).max())
    assert learned.record[-1]["objective"] == pytest.approx(RECORDED["learners"][name]["final"]["objective"], rel=tolerance)


def test_trajectory_matching_reaches_the_recorded_loss_and_weights(lateral_raise):
    """trajectory_matching stops at its iteration limit (30), not converged: its 30th L-BFGS-B
    iterate moves with 1e-14 changes of the gradient (measured: weights 6 % of the largest
    one apart, loss 2e-4 relative, the new one lower; run on to convergence the two end 19 %
    apart in weights at losses 2e-4 apart, the loss is that flat). Its tolerance is that of the
    stopped run."""
    registry, fresh = lateral_raise
    # the recorded configuration: a weight per basis on the expert-mean scale, expert contexts
    options = {"contexts": "expert", "tie": "basis", "scale": "expert_mean"}
    learned = registry.create("learner", "trajectory_matching", **options).learn(fresh())
    recorded = np.array(RECORDED["learners"]["trajectory_matching"]["weights"])
    loss = RECORDED["learners"]["trajectory_matching"]["final"]["loss"]
    assert learned.record[-1]["loss"] <= loss * (1 + 1e-3)
    assert np.abs(learned.weights - recorded).max() <= 0.1 * np.abs(recorded).max()


def test_null_space_blocks_take_redundant_equalities_and_refuse_conflicting_ones():
    # min ||p - (1, 2, 3)||^2 subject to p0 + p1 == 1 given twice (redundant) and p2 == 0
    terms = [(np.eye(3), np.array([1.0, 2.0, 3.0]))]
    rows = LinearConstraints(
        np.array([[1.0, 1.0, 0.0], [2.0, 2.0, 0.0], [0.0, 0.0, 1.0]]), np.array([1.0, 2.0, 0.0]),
        np.array([1.0, 2.0, 0.0]), ["sum", "twice the sum", "last"],
    )
    fast = FastQP(terms, [rows], 3)
    np.testing.assert_allclose(fast.solve(np.ones(1)).p, [0.0, 1.0, 0.0], atol=1e-8)
    conflicting = LinearConstraints(
        np.array([[1.0, 1.0, 0.0], [1.0, 1.0, 0.0]]), np.array([1.0, 2.0]), np.array([1.0, 2.0]), ["one", "two"]
    )
    with pytest.raises(InfeasibleError, match="cannot all hold"):
        FastQP(terms, [conflicting], 3, context="test").solve(np.ones(1))


def test_weight_gradient_through_the_null_space_matches_the_full_kkt_system():
    rng = np.random.default_rng(4)
    P = 8
    terms = [(rng.normal(size=(5, P)), rng.normal(size=5)) for _ in range(3)]
    A = rng.normal(size=(3, P))
    rows = LinearConstraints(A, A @ rng.normal(size=P), A @ rng.normal(size=P), ["a", "b", "c"])
    rows.upper = rows.lower.copy()
    fast = FastQP(terms, [rows], P)
    weights = np.array([0.5, 2.0, 1.0])
    p = fast.solve_params(weights)
    H = 2 * sum(w * L.T @ L for w, (L, _) in zip(weights, terms)) + 2 * fast.rho * np.eye(P)
    kkt = np.block([[H, A.T], [A, np.zeros((3, 3))]])
    g = -2 * sum(w * L.T @ r for w, (L, r) in zip(weights, terms))
    np.testing.assert_allclose(p, np.linalg.solve(kkt, np.concatenate([-g, rows.lower]))[:P], atol=1e-10)
    loss_gradient = rng.normal(size=P)
    adjoint = np.linalg.solve(kkt, np.concatenate([loss_gradient, np.zeros(3)]))[:P]
    expected = [-2 * (L @ adjoint) @ (L @ p - r) for L, r in terms]
    np.testing.assert_allclose(fast.weight_gradient(weights, p, loss_gradient), expected, rtol=1e-8)


def test_cut_lp_built_once_has_the_optimum_of_the_lp_rebuilt_in_cvxpy():
    import cvxpy as cp

    rng = np.random.default_rng(7)
    K, N = 12, 3
    lp = _CutLP(K, N)
    cuts = []
    for iteration in range(1, 9):
        slopes = rng.normal(size=(N, K)) - 0.1 * iteration
        cuts.append(slopes)
        lp.add_cuts(slopes)
        value, point = lp.solve(iteration)
        w, t = cp.Variable(K, nonneg=True), cp.Variable(N)
        stacked = np.array(cuts)  # (iterations, N, K)
        constraints = [cp.sum(w) == 1] + [t[d] <= stacked[:, d, :] @ w for d in range(N)]
        problem = cp.Problem(cp.Maximize(cp.sum(t) / N), constraints)
        problem.solve(solver="HIGHS")
        assert value == pytest.approx(problem.value, rel=1e-9, abs=1e-12)
        assert point.sum() == pytest.approx(1.0) and np.all(point >= -1e-12)
        assert np.mean(np.min(stacked @ point, axis=0)) == pytest.approx(value, rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("deriv", [0, 1, 2])
def test_long_savitzky_golay_windows_by_fft_agree_with_savgol_filter(deriv):
    rng = np.random.default_rng(deriv)
    t = np.linspace(0.0, 2.0, 6000)
    y = np.column_stack([np.sin(3 * t), t**2 - t]) + 1e-3 * rng.normal(size=(t.size, 2))
    window = 4 * DIRECT_WINDOW + 1
    expected = savgol_filter(y, window, 3, deriv=deriv, delta=t[1] - t[0], axis=0, mode="interp")
    got = _savgol(y, window, 3, deriv, t[1] - t[0])
    assert np.abs(got - expected).max() <= 1e-11 * np.abs(expected).max()
    assert _savgol(y[:, 0], window, 3, deriv, t[1] - t[0]).shape == (t.size,)


def test_derivatives_at_a_high_rate_match_the_direct_filter():
    t = np.linspace(0.0, 1.0, 20_001)  # 0.1 s windows are 2001 samples: the FFT path
    y = np.sin(2 * np.pi * t)
    smooth, first, second = derivatives(t, y)
    dt = t[1] - t[0]
    for k, got in enumerate((smooth, first, second)):
        expected = savgol_filter(y, 2001, 3, deriv=k, delta=dt, mode="interp")
        assert np.abs(got - expected).max() <= 1e-11 * np.abs(expected).max()


def _long(samples: int) -> list[psmkit.Demonstration]:
    demos = psmkit.training_set(psmkit.load_dataset("synthetic", exercise="lateral_raise"))
    out = []
    for demo in demos:
        t = np.linspace(demo.t[0], demo.t[-1], samples)
        q = np.column_stack([np.interp(t, demo.t, demo.q[:, j]) for j in range(demo.n_joints)])
        out.append(demo.with_(t=t, q=q, signals={k: np.interp(t, demo.t, v) for k, v in demo.signals.items()}))
    return out


@pytest.mark.parametrize("model", ["psm", "dmp", "gmm"])
def test_training_memory_is_linear_in_the_samples(model):
    """3 x 20k samples: measured traced peaks 25 MiB (psm, dmp) and 19 MiB (gmm), about
    1.3 kB per sample; 150 MiB leaves room for 6x that, and any T x T float array needs 27 GiB."""
    demos = _long(20_000)
    tracemalloc.start()
    try:
        psmkit.train(demos, model=model)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 150 * 2**20
