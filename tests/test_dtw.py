"""The dtw baseline evaluator: distances, reductions, normalisation, curves, grading, I/O."""

from __future__ import annotations

import json

import numpy as np
import pytest
from dtaidistance import dtw, dtw_ndim
from fixtures import JOINTS, minimum_jerk_demo
from sklearn.metrics import roc_auc_score

import psmkit
from psmkit import ConfigError, ModelFormatError
from psmkit_plugins.dtw import DTWEvaluator


@pytest.fixture(scope="module")
def demos() -> list[psmkit.Demonstration]:
    return [minimum_jerk_demo(i, duration=1.4 + 0.1 * i) for i in range(3)]


def test_registered_under_its_name():
    assert psmkit.load_registry().get("evaluator", "dtw") is DTWEvaluator


def test_penalty_is_the_dtw_distance_to_the_nearest_or_mean(demos):
    probe = minimum_jerk_demo(11, duration=1.3, label="correct")
    distances = [dtw_ndim.distance(probe.q, d.q) for d in demos]
    nearest = DTWEvaluator().fit(demos).score(probe)
    mean = DTWEvaluator(reduce="mean").fit(demos).score(probe)
    assert nearest.penalty == pytest.approx(min(distances), rel=1e-12)
    assert mean.penalty == pytest.approx(np.mean(distances), rel=1e-12)
    closest = demos[int(np.argmin(distances))]
    for j, name in enumerate(JOINTS):
        per_joint = [dtw.distance(probe.q[:, j].copy(), d.q[:, j].copy()) for d in demos]
        # nearest: each joint against the demonstration the feedback names, the nearest overall
        assert nearest.breakdown[name] == pytest.approx(dtw.distance(probe.q[:, j].copy(), closest.q[:, j].copy()), rel=1e-12)
        assert mean.breakdown[name] == pytest.approx(np.mean(per_joint), rel=1e-12)


def test_a_training_demonstration_scores_zero(demos):
    evaluation = DTWEvaluator().fit(demos).score(demos[1])
    assert evaluation.penalty == 0.0
    assert all(value == 0.0 for value in evaluation.breakdown.values())


def test_time_warping_forgives_tempo(demos):
    """The same path, 30 % slower, stays far closer than a shortened range."""
    evaluator = DTWEvaluator().fit(demos[:1])
    slower = minimum_jerk_demo(0, duration=1.4 * 1.3, label="correct")
    shorter = minimum_jerk_demo(0, duration=1.4, goal_scale=0.8, label="erroneous")
    assert evaluator.score(slower).penalty < 0.25 * evaluator.score(shorter).penalty


def test_curves_add_up_to_the_squared_distance(demos):
    probe = minimum_jerk_demo(12, goal_scale=0.8, label="erroneous")
    evaluation = DTWEvaluator().fit(demos).score(probe)
    total = evaluation.curves["total"]
    assert total.phase.shape == total.time.shape == total.values.shape == (probe.n_samples,)
    assert total.phase[0] == 0.0 and total.phase[-1] == 1.0
    assert np.sum(total.values) == pytest.approx(evaluation.penalty**2, rel=1e-9)
    assert set(evaluation.curves) == {"total", *JOINTS}
    # The shortened range shows in abduction, at the end of the movement.
    assert "shoulder_abduction differs most" in evaluation.feedback[0]
    assert "end of the movement" in evaluation.feedback[0]
    assert "in rad" in evaluation.feedback[0]


def test_normalisation_uses_the_training_spread_per_joint(demos):
    probe = minimum_jerk_demo(13, goal_scale=0.9, label="correct")
    scale = np.array([1.0, 10.0, 0.1, 3.0])

    def scaled(demo):
        return demo.with_(q=demo.q * scale)

    plain = DTWEvaluator(normalize=True).fit(demos)
    rescaled = DTWEvaluator(normalize=True).fit([scaled(d) for d in demos])
    assert rescaled.score(scaled(probe)).penalty == pytest.approx(
        plain.score(probe).penalty, rel=1e-9
    )
    stacked = np.vstack([d.q for d in demos])
    assert np.allclose(plain.scale_, stacked.std(axis=0)) and np.allclose(
        plain.offset_, stacked.mean(axis=0)
    )
    raw = DTWEvaluator(normalize=False).fit(demos)
    assert raw.score(scaled(probe)).penalty != pytest.approx(raw.score(probe).penalty)
    assert "training standard deviations" in plain.score(probe).feedback[0]


def test_window_and_resampling(demos):
    probe = minimum_jerk_demo(14, duration=1.2, label="correct")
    banded = DTWEvaluator(window=5).fit(demos).score(probe)
    free = DTWEvaluator().fit(demos).score(probe)
    assert banded.penalty >= free.penalty
    resampled = DTWEvaluator(n_samples=50).fit(demos)
    assert all(ref.shape == (50, 4) for ref in resampled.references_)
    assert resampled.score(probe).curves["total"].values.shape == (50,)


def test_ranks_erroneous_worse(demos):
    """AUROC (sklearn roc_auc_score, erroneous positive) on generated demonstrations: 1.0."""
    correct = [minimum_jerk_demo(20 + i, duration=1.45, label="correct") for i in range(4)]
    erroneous = [minimum_jerk_demo(30 + i, goal_scale=0.75, label="erroneous") for i in range(2)]
    erroneous += [minimum_jerk_demo(40 + i, bump=0.0, label="erroneous") for i in range(2)]
    evaluator = DTWEvaluator().fit(demos)
    penalties = [e.penalty for e in evaluator.score_many(correct + erroneous)]
    assert roc_auc_score([0] * 4 + [1] * 4, penalties) == 1.0


def test_auroc_on_the_synthetic_lateral_raise():
    """Train on the 3 therapist demonstrations, score the therapist's own correct against erroneous
    (people=0: within a person; across people these baselines fall, docs/evaluation.md).

    Measured AUROC (roc_auc_score, erroneous positive): 0.88 nearest, raw radians (the
    default); 0.71 z-normalised. The thresholds sit below.
    """
    demos = psmkit.load_dataset("synthetic", exercise="lateral_raise", people=0)
    training = [d for d in demos if d.label == "therapist"]
    tests = [d for d in demos if d.label in ("correct", "erroneous")]
    labels = [d.label == "erroneous" for d in tests]
    for options, threshold in (({}, 0.83), ({"normalize": True}, 0.69)):
        evaluator = DTWEvaluator(**options).fit(training)
        auroc = roc_auc_score(labels, [evaluator.score(d).penalty for d in tests])
        assert auroc >= threshold, (options, auroc)


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"reduce": "median"}, "reduce must be one of nearest, mean"),
        ({"normalize": "yes"}, "normalize must be true or false"),
        ({"window": 0}, "window must be null or an integer >= 1"),
        ({"n_samples": 5}, "n_samples must be null or an integer >= 10"),
        ({"n_samples": 20.0}, "n_samples must be null or an integer >= 10"),
    ],
)
def test_invalid_options(options, message):
    with pytest.raises(ConfigError, match=message):
        DTWEvaluator(**options)


def test_usage_errors(demos):
    with pytest.raises(ConfigError, match="not fitted yet"):
        DTWEvaluator().score(demos[0])
    with pytest.raises(ConfigError, match="not fitted yet"):
        DTWEvaluator().to_data()
    evaluator = DTWEvaluator().fit(demos)
    with pytest.raises(ConfigError, match="has joints"):
        evaluator.score(demos[0].with_(joint_names=("a", "b", "c", "d")))


def test_round_trip(demos):
    evaluator = DTWEvaluator(reduce="mean", normalize=True, window=20).fit(demos)
    arrays, meta = evaluator.to_data()
    restored = DTWEvaluator.from_data(arrays, json.loads(json.dumps(meta)), model=None)
    probe = minimum_jerk_demo(15, goal_scale=0.9, label="correct")
    a, b = evaluator.score(probe), restored.score(probe)
    assert a.penalty == b.penalty and a.breakdown == b.breakdown
    assert restored.options == evaluator.options
    with pytest.raises(ModelFormatError, match="data version 2 is not supported"):
        DTWEvaluator.from_data(arrays, {**meta, "data_version": 2})
    with pytest.raises(ModelFormatError, match=r"lacks arrays \['reference_2'\]"):
        DTWEvaluator.from_data({k: v for k, v in arrays.items() if k != "reference_2"}, meta)
