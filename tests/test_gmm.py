"""The gmm baseline model and the gmm_likelihood evaluator: EM, GMR parity, reproduction, grading."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
from fixtures import GOAL, JOINTS, START, minimum_jerk_demo
from sklearn.exceptions import ConvergenceWarning
from sklearn.metrics import roc_auc_score
from sklearn.mixture import GaussianMixture

import psmkit
from psmkit import ConfigError, InfeasibleError, ModelFormatError
from psmkit_plugins.gmm import (
    GMMLikelihoodEvaluator,
    GMMModel,
    TimeGMR,
    fit_time_gmm,
    time_normalised_samples,
)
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


@pytest.fixture(scope="module")
def demos() -> list[psmkit.Demonstration]:
    return [minimum_jerk_demo(i, duration=1.4 + 0.1 * i) for i in range(3)]


@pytest.fixture(scope="module")
def model(demos) -> GMMModel:
    return GMMModel(n_components=5).fit(demos)


def test_registered_under_their_names():
    registry = psmkit.load_registry()
    assert registry.get("model", "gmm") is GMMModel
    assert registry.get("evaluator", "gmm_likelihood") is GMMLikelihoodEvaluator


def test_em_log_likelihood_improves_over_iterations(demos):
    """One EM step at a time (warm_start): the training log-likelihood never falls, ends finite."""
    data = np.vstack([np.column_stack(time_normalised_samples(d, 100)) for d in demos])
    assert data.shape == (300, 5) and np.allclose(data[:100, 0], np.linspace(0, 1, 100))
    # reg_covar makes the M-step a regularised, not an exact, maximisation: with sklearn's
    # default 1e-6 the log-likelihood fell by up to 5e-5 per step near convergence; EM's
    # monotonicity holds for the exact M-step, so the check uses a negligible 1e-10.
    mixture = GaussianMixture(
        5, covariance_type="full", random_state=0, warm_start=True, max_iter=1, reg_covar=1e-10
    )
    history = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        for _ in range(30):
            mixture.fit(data)
            history.append(mixture.score(data))
    history = np.array(history)
    assert np.all(np.isfinite(history))
    assert np.all(np.diff(history) >= -1e-9)
    assert history[-1] > history[0] + 0.01  # mean log-likelihood per sample, measured +0.04
    fitted, selection = fit_time_gmm(demos, n_components=5, reg_covar=1e-10)
    assert np.isfinite(fitted.lower_bound_) and selection["converged"]
    assert fitted.score(data) >= history[0]


def test_bic_chooses_the_lowest_bic(demos):
    _, selection = fit_time_gmm(demos, n_components="bic", max_components=4)
    assert sorted(selection["bic"]) == [1, 2, 3, 4]
    assert selection["n_components"] == min(selection["bic"], key=selection["bic"].get)
    _, fixed = fit_time_gmm(demos, n_components=3)
    assert fixed["n_components"] == 3 and list(fixed["bic"]) == [3]


def test_fit_is_deterministic(demos, model):
    again = GMMModel(n_components=5).fit(demos)
    assert np.array_equal(again.gmr.means, model.gmr.means)


def test_gmr_parity_with_the_gmr_package(model):
    """Our numpy GMR against gmr.GMM loaded with the same priors, means and covariances."""
    gmr = pytest.importorskip("gmr")
    reference = gmr.GMM(
        n_components=model.gmr.n_components,
        priors=model.gmr.priors,
        means=model.gmr.means,
        covariances=model.gmr.covariances,
    )
    s = np.linspace(-0.05, 1.05, 23)
    mean, covariance = model.gmr.condition(s)
    for i, value in enumerate(s):
        conditional = reference.condition([0], np.array([value]))
        mvn = conditional.to_mvn()
        assert np.max(np.abs(mean[i] - mvn.mean)) < 1e-8
        assert np.max(np.abs(covariance[i] - mvn.covariance)) < 1e-8
        assert np.allclose(
            model.gmr.responsibilities(np.array([value]))[0], conditional.priors, atol=1e-10
        )
    predicted = reference.predict(np.array([0]), s[:, None])
    assert np.max(np.abs(mean - predicted)) < 1e-8


def test_log_density_is_the_conditional_mixture_density(model):
    gmr = pytest.importorskip("gmr")
    reference = gmr.GMM(
        model.gmr.n_components, model.gmr.priors, model.gmr.means, model.gmr.covariances
    )
    q = np.array([[0.8, 0.3, 0.05, 0.25]])
    ours = model.gmr.log_density(np.array([0.5]), q)[0]
    theirs = np.log(reference.condition([0], np.array([0.5])).to_probability_density(q)[0])
    assert ours == pytest.approx(theirs, abs=1e-8)


def test_gmr_refuses_inconsistent_arrays():
    with pytest.raises(ModelFormatError, match="do not describe one mixture"):
        TimeGMR(np.ones(2) / 2, np.zeros((2, 3)), np.zeros((3, 3, 3)))


def test_reproduction_starts_and_ends_where_asked(model, demos):
    start = np.array([0.2, 0.0, 0.05, 0.15])
    goal = np.array([1.3, 0.3, 0.1, 0.3])
    trajectory = model.reproduce(start, goal)
    assert np.allclose(trajectory.q[0], start) and np.allclose(trajectory.q[-1], goal)
    assert trajectory.duration == pytest.approx(np.mean([d.duration for d in demos]))
    assert trajectory.info["phase"][0] == 0.0 and trajectory.info["phase"][-1] == 1.0
    assert trajectory.info["gmr_std"].shape == trajectory.q.shape
    default_goal = model.reproduce(start)
    assert np.allclose(default_goal.q[-1], np.mean([d.q_smooth[-1] for d in demos], axis=0))
    # It ends at rest (default), and from the GMR mean's own end states it is the GMR mean.
    assert np.max(np.abs(trajectory.qd[[0, -1]])) < 0.05
    mean, _ = model.gmr.condition(trajectory.info["phase"])
    dt = trajectory.t[1] - trajectory.t[0]
    step = 1e-4 * trajectory.duration
    ends = model.gmr.condition(np.array([0.0, 1e-4, 1 - 1e-4, 1.0]))[0]
    own = model.reproduce(
        mean[0],
        mean[-1],
        start_velocity=(ends[1] - ends[0]) / step,
        goal_velocity=(ends[3] - ends[2]) / step,
    )
    assert np.max(np.abs(own.q - mean)) < 1e-12
    # The GMR mean follows the demonstrations (time-normalised mean, noise 3 mrad).
    normalised = np.mean([time_normalised_samples(d, len(mean))[1] for d in demos], axis=0)
    assert np.sqrt(np.mean((mean - normalised) ** 2)) < 1e-2  # measured 5.7e-3
    assert dt == pytest.approx(0.01, rel=0.01)


def test_reproduction_imposes_start_and_goal_velocities(model):
    velocity = np.array([0.4, 0.0, -0.2, 0.1])
    trajectory = model.reproduce(START, GOAL, start_velocity=velocity, goal_velocity=-velocity)
    dt = trajectory.t[1] - trajectory.t[0]
    assert np.allclose((trajectory.q[1] - trajectory.q[0]) / dt, velocity, atol=0.02)
    assert np.allclose((trajectory.q[-1] - trajectory.q[-2]) / dt, -velocity, atol=0.02)


def test_phase_velocity_limit_qp(model, demos):
    free = model.reproduce(demos[0].q_smooth[0])
    v1 = psmkit.phase.principal_axes(demos)[:, 0]
    peak = float(np.max(np.abs(free.qd @ v1)))
    v_max = 0.6 * peak
    limit = psmkit.load_registry().create("constraint", "phase_velocity_limit", v_max=v_max)
    limited = model.reproduce(demos[0].q_smooth[0], constraints=[limit])
    assert np.max(np.abs(limited.qd @ v1)) <= v_max + 1e-3
    assert limited.duration > free.duration
    assert limited.info["time_scaling"] > 1.0
    assert limited.info["mean_deviation"] <= model.max_deviation
    assert "QP closest to the GMR mean" in limited.info["note"]
    assert np.allclose(limited.q[0], free.q[0]) and np.allclose(limited.q[-1], free.q[-1])
    loose = model.reproduce(
        demos[0].q_smooth[0], constraints=[SpeedCap(50.0)]
    )
    assert np.array_equal(loose.q, free.q) and "already respected" in loose.info["note"]


def test_phase_velocity_limit_that_needs_too_much_stretch_is_infeasible(demos):
    model = GMMModel(n_components=3, max_time_scaling=1.2).fit(demos)
    with pytest.raises(InfeasibleError, match="max_time_scaling = 1.2"):
        model.reproduce(
            demos[0].q_smooth[0],
            constraints=[SpeedCap(0.3)],
        )


def test_other_constraint_sets_are_refused(model):
    with pytest.raises(
        ConfigError,
        match="model 'gmm' cannot honour constraint set 'robot_limits': the set is met through path_rows .* 'gmm' supports phase_speed",
    ):
        model.reproduce(START, constraints=[RobotLimits()])
    with pytest.raises(ConfigError, match="needs a positive max_phase_speed"):
        model.reproduce(
            START, constraints=[SpeedCap(None)]
        )


def test_state_errors(model):
    with pytest.raises(ConfigError, match=r"start must be a finite array of shape \(4,\)"):
        model.reproduce(np.zeros(2))
    with pytest.raises(ConfigError, match="start is required"):
        model.reproduce(None)
    with pytest.raises(ConfigError, match="not fitted yet"):
        GMMModel().reproduce(START)


def test_controller_tracks_the_reproduction(model):
    reference = model.reproduce(START, GOAL)
    control = model.controller(START, GOAL)
    q, qd = START.copy(), np.zeros(4)
    dt = 1 / model.rate_hz
    for _ in range(len(reference.t) + 50):
        qd = qd + control(q, qd) * dt
        q = q + qd * dt
    assert np.max(np.abs(q - GOAL)) < 1e-2


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"n_components": 0}, "n_components must be an integer >= 1 or 'bic'"),
        ({"n_components": "aic"}, "n_components must be an integer >= 1 or 'bic'"),
        ({"max_components": 0}, "max_components must be an integer >= 1"),
        ({"reg_covar": 0}, "reg_covar must be a positive number"),
        ({"max_iter": 0}, "max_iter must be an integer >= 1"),
        ({"n_init": 1.5}, "n_init must be an integer >= 1"),
        ({"random_state": -1}, "random_state must be an integer >= 0"),
        ({"n_samples_per_demo": 5}, "n_samples_per_demo must be an integer >= 10"),
        ({"rate_hz": 0}, "rate_hz must be a positive number"),
        ({"smoothing_window_s": -1}, "smoothing_window_s must be a positive number"),
        ({"max_deviation": 0}, "max_deviation must be a positive number"),
        ({"max_time_scaling": 0.9}, "max_time_scaling must be a number >= 1"),
        ({"qp_solver": "ECOS"}, "qp_solver must be one of CLARABEL, PROXQP, OSQP"),
    ],
)
def test_invalid_model_options(options, message):
    with pytest.raises(ConfigError, match=message):
        GMMModel(**options)


def test_too_many_components_for_the_samples(demos):
    with pytest.raises(ConfigError, match="40 mixture components cannot be fitted to 30 samples"):
        fit_time_gmm(demos, n_components=40, n_samples_per_demo=10)


def test_model_round_trip_is_exact(model, demos, tmp_path):
    arrays, meta = model.to_data()
    restored = GMMModel.from_data(arrays, json.loads(json.dumps(meta)))
    a, b = model.reproduce(START, GOAL), restored.reproduce(START, GOAL)
    assert np.array_equal(a.q, b.q) and np.array_equal(a.qd, b.qd)
    assert restored.selection_["n_components"] == 5
    with pytest.raises(ModelFormatError, match="data version 7 is not supported"):
        GMMModel.from_data(arrays, {**meta, "data_version": 7})
    with pytest.raises(ModelFormatError, match=r"lacks arrays \['means'\]"):
        GMMModel.from_data({k: v for k, v in arrays.items() if k != "means"}, meta)
    trained = psmkit.train(
        demos, model={"name": "gmm", "n_components": 4}, evaluator="gmm_likelihood", learner=None
    )
    loaded = psmkit.load_model(trained.save(tmp_path / "gmm.psm"))
    assert np.array_equal(loaded.model.reproduce(START).q, trained.model.reproduce(START).q)
    assert loaded.evaluator.score(demos[0]).penalty == trained.evaluator.score(demos[0]).penalty


# ------------------------------------------------------------------------------ evaluator


@pytest.fixture(scope="module")
def graded(demos):
    correct = [minimum_jerk_demo(10 + i, duration=1.45, label="correct") for i in range(4)]
    short = [minimum_jerk_demo(20 + i, goal_scale=0.75, label="erroneous") for i in range(2)]
    flat = [minimum_jerk_demo(30 + i, bump=0.0, label="erroneous") for i in range(2)]
    return correct, short + flat


@pytest.mark.parametrize("metric", ["distance", "nll"])
def test_evaluator_ranks_erroneous_worse(demos, graded, metric):
    """AUROC (sklearn roc_auc_score, erroneous = positive) on generated demonstrations: 1.0."""
    evaluator = GMMLikelihoodEvaluator(metric=metric, n_components=5).fit(demos)
    correct, erroneous = graded
    penalties = [e.penalty for e in evaluator.score_many(correct + erroneous)]
    labels = [0] * len(correct) + [1] * len(erroneous)
    assert roc_auc_score(labels, penalties) == 1.0
    assert all(np.isfinite(penalties))


def test_evaluation_content(demos, graded):
    evaluator = GMMLikelihoodEvaluator(n_components=5).fit(demos)
    short = graded[1][0]
    evaluation = evaluator.score(short)
    assert (evaluation.name, evaluation.label) == (short.name, "erroneous")
    assert list(evaluation.breakdown) == list(JOINTS)
    assert max(evaluation.breakdown, key=evaluation.breakdown.get) == "shoulder_abduction"
    curve = evaluation.curves["total"]
    assert curve.phase.shape == curve.time.shape == curve.values.shape == (100,)
    assert (
        curve.phase[0] == 0.0
        and curve.phase[-1] == 1.0
        and curve.time[-1] == pytest.approx(short.t[-1])
    )
    assert evaluation.penalty == pytest.approx(np.mean(curve.values))
    # A shortened range shows at the end of the movement, below the mean.
    assert evaluation.feedback == [evaluation.feedback[0]]
    assert "shoulder_abduction deviates most, in the end of the movement" in evaluation.feedback[0]
    assert "below the demonstrated mean" in evaluation.feedback[0]
    # The distance of a training demonstration is of the order of a standard deviation or two.
    assert 0.3 < evaluator.score(demos[0]).penalty < 3.0


def test_evaluator_uses_a_fitted_gmm_model(demos, model):
    evaluator = GMMLikelihoodEvaluator(n_components=2).fit(demos, model)
    assert evaluator.source == "gmm model" and evaluator.gmr is model.gmr
    own = GMMLikelihoodEvaluator(n_components=5).fit(demos, model=object())
    assert own.source == "own fit"
    assert own.score(demos[1]).penalty == pytest.approx(evaluator.score(demos[1]).penalty, rel=1e-9)
    unfitted = GMMLikelihoodEvaluator(n_components=5).fit(demos, GMMModel())
    assert unfitted.source == "own fit"


def test_evaluator_errors_and_round_trip(demos):
    with pytest.raises(ConfigError, match="metric must be one of distance, nll"):
        GMMLikelihoodEvaluator(metric="aic")
    with pytest.raises(ConfigError, match="not fitted yet"):
        GMMLikelihoodEvaluator().score(demos[0])
    evaluator = GMMLikelihoodEvaluator(metric="nll", n_components=4).fit(demos)
    other = demos[0].with_(joint_names=("a", "b", "c", "d"))
    with pytest.raises(ConfigError, match="has joints"):
        evaluator.score(other)
    arrays, meta = evaluator.to_data()
    restored = GMMLikelihoodEvaluator.from_data(arrays, json.loads(json.dumps(meta)))
    assert restored.metric == "nll"
    assert restored.score(demos[2]).penalty == evaluator.score(demos[2]).penalty
    with pytest.raises(ModelFormatError, match="data version None is not supported"):
        GMMLikelihoodEvaluator.from_data(arrays, {})


def test_auroc_on_the_synthetic_lateral_raise():
    """Train on the 3 therapist demonstrations, score the therapist's own correct against erroneous
    (people=0: within a person; across people these baselines fall, docs/evaluation.md).

    Measured AUROC (roc_auc_score, erroneous positive): 0.83 (distance), 0.87 (nll); the
    thresholds sit below.
    """
    demos = psmkit.load_dataset("synthetic", exercise="lateral_raise", people=0)
    training = [d for d in demos if d.label == "therapist"]
    tests = [d for d in demos if d.label in ("correct", "erroneous")]
    labels = [d.label == "erroneous" for d in tests]
    for metric, threshold in (("distance", 0.78), ("nll", 0.8)):
        evaluator = GMMLikelihoodEvaluator(metric=metric).fit(training)
        auroc = roc_auc_score(labels, [evaluator.score(d).penalty for d in tests])
        assert auroc >= threshold, (metric, auroc)
