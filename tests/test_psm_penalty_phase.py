"""psm_penalty along the PSM's phase (progress: phase) on the built-in set: AUROC, what it points to, curves, files."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import psmkit
from psmkit.errors import ConfigError

EXERCISES = ("shoulder_press", "lateral_raise", "forward_raise", "scaption")
PHASE = {"name": "psm_penalty", "progress": "phase"}
#: Injected error -> the groups that reveal it (synthetic docs: path drift shows in direction *and* position).
REVEALED_BY = {
    "reduced_range": ("range", "position"),
    "trunk_lean": ("trunk_tilt",),
    "path_drift": ("direction", "position"),
    "wrong_start": ("start",),
}


def auroc(labels: np.ndarray, scores: np.ndarray) -> float:
    """Probability that an erroneous demonstration scores above a correct one (ties count half)."""
    positive, negative = scores[labels], scores[~labels]
    greater = (positive[:, None] > negative[None, :]).mean()
    ties = (positive[:, None] == negative[None, :]).mean()
    return float(greater + 0.5 * ties)


@pytest.fixture(scope="module")
def graded():
    """Per exercise: the trained model (defaults) and the evaluations of every correct and erroneous demo."""
    registry = psmkit.load_registry()
    out = {}
    for exercise in EXERCISES:
        demos = psmkit.load_dataset("synthetic", exercise=exercise, people=0)  # within the therapist
        trained = psmkit.train(demos, evaluator=PHASE, registry=registry)
        test = [d for d in demos if d.label in ("correct", "erroneous")]
        out[exercise] = (trained, test, psmkit.evaluate(trained, test))
    return out


@pytest.mark.parametrize("exercise", EXERCISES)
def test_defaults_separate_correct_from_erroneous(graded, exercise):
    """Measured with the defaults: 0.989 / 1.000 / 1.000 / 0.961."""
    _, test, evaluations = graded[exercise]
    labels = np.array([d.label == "erroneous" for d in test])
    scores = np.array([e.penalty for e in evaluations])
    assert auroc(labels, scores) >= 0.95


def test_per_characteristic_penalty_points_to_the_injected_error(graded):
    """The flagged group of highest severity names the injected error.

    Counted over the therapist's own 16 erroneous demonstrations with these four
    errors (4 exercises x 4 errors): 12 of 16 with path drift revealed by
    direction or position; 9 of 16 with path drift by direction alone (its
    position deviation, which grows to 15 degrees at the end, dominates).
    Misses: the 4 reduced ranges point to the acceleration profile (a movement
    scaled to 70% of the range has 1/0.7 the normalised acceleration per unit
    phase): along the PSM's phase the range is weak; the anatomical progress
    names it (tests/test_anatomical_grading.py).
    """
    hits = strict = total = 0
    for trained, test, evaluations in graded.values():
        evaluator = trained.evaluator
        for demo, evaluation in zip(test, evaluations):
            error = demo.metadata["error"]
            if error not in REVEALED_BY:
                continue
            groups = [g for g in evaluation.breakdown if g in evaluator.options["feedback_groups"]]
            top = max(groups, key=lambda g: evaluation.breakdown[g] / evaluator.thresholds[g])
            total += 1
            hits += top in REVEALED_BY[error]
            strict += top == {"path_drift": "direction"}.get(error, top) and top in REVEALED_BY[error]
    assert total == 16
    assert hits >= 0.75 * total, f"{hits} of {total}"  # 12 of 16 measured
    assert strict >= 9  # 9 measured


def test_breakdown_curves_and_time(graded):
    trained, test, evaluations = graded["lateral_raise"]
    evaluation = evaluations[0]
    expected = {"effort", "kinetic_energy", "position", "direction", "curvature", "trunk_tilt",
                "acceleration_profile", "range", "start"}
    assert set(evaluation.breakdown) == expected
    total = sum(evaluation.breakdown[g] for g in trained.evaluator.options["groups"])
    assert evaluation.penalty == pytest.approx(total)
    for group in ("position", "direction", "trunk_tilt", "acceleration_profile"):
        curve = evaluation.curves[group]
        assert curve.phase.shape == curve.time.shape == curve.values.shape == (101,)
        assert np.all(np.diff(curve.time) >= 0) and np.all(curve.values >= 0)
    assert "range" not in evaluation.curves  # a scalar basis has no curve
    # The instantaneous penalty is the x-derivative of the group's cumulative weighted basis
    # integral (the mean z): ln(1 + its integral) is the group penalty (on a fine grid: the
    # acceleration profile and effort have sharp features that 101 points resolve to ~20%).
    training = [d for d in psmkit.load_dataset("synthetic", exercise="lateral_raise", people=0) if d.label == "therapist"]
    fine = psmkit.load_registry().create("evaluator", "psm_penalty", progress="phase", curve_points=2001).fit(training, trained.model)
    evaluation = fine.score(test[0])
    for group, curve in evaluation.curves.items():
        integral = float(np.sum(0.5 * (curve.values[1:] + curve.values[:-1]) * np.diff(curve.phase)))
        assert np.log1p(integral) == pytest.approx(evaluation.breakdown[group], rel=0.03), group


def test_save_load_round_trip(graded, tmp_path):
    trained, test, evaluations = graded["scaption"]
    path = trained.save(tmp_path / "model")
    loaded = psmkit.load_model(path)
    again = psmkit.evaluate(loaded, test[:6] + test[-6:])
    for before, after in zip(evaluations[:6] + evaluations[-6:], again):
        assert after.penalty == pytest.approx(before.penalty, rel=1e-12)
        assert after.breakdown == pytest.approx(before.breakdown, rel=1e-12)
        assert after.feedback == before.feedback
    assert loaded.evaluator.thresholds == trained.evaluator.thresholds


def test_missing_signal_leaves_the_bases_out_with_a_warning(graded):
    trained, test, _ = graded["forward_raise"]
    demo = test[0].with_(signals={})
    with pytest.warns(UserWarning, match="lacks the signal.*trunk_tilt"):
        evaluation = trained.evaluator.score(demo)
    assert "trunk_tilt" not in evaluation.breakdown and "position" in evaluation.breakdown


def test_a_demonstration_that_never_advances_is_graded_not_refused(graded):
    trained, test, evaluations = graded["lateral_raise"]
    backwards = test[0].with_(q=test[0].q[::-1].copy(), signals={"trunk_tilt": test[0].signals["trunk_tilt"][::-1].copy()})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        evaluation = trained.evaluator.score(backwards)
    assert evaluation.feedback[0].startswith("did not move along the prescribed movement")
    assert evaluation.breakdown["range"] > 4.0  # no range of motion at all: z = (1 / 0.05)^2 / 4 = 100
    assert evaluation.penalty > max(e.penalty for d, e in zip(test, evaluations) if d.label == "correct")


@pytest.mark.parametrize(
    "options",
    [
        {"mode": "ratio", "domain": "own", "aggregation": "sum"},
        {"mode": "deviation", "domain": "own", "aggregation": "sum"},
        {"mode": "deviation", "domain": "union", "aggregation": "log_groups", "weights": "model"},
    ],
)
def test_other_modes_grade(graded, options):
    trained, test, _ = graded["shoulder_press"]
    training = [d for d in psmkit.load_dataset("synthetic", exercise="shoulder_press") if d.label == "therapist"]
    evaluator = psmkit.load_registry().create("evaluator", "psm_penalty", progress="phase", **options).fit(training, trained.model)
    scores = np.array([evaluator.score(d).penalty for d in test[:10] + test[-10:]])
    assert np.all(np.isfinite(scores)) and np.all(scores > 0)


def test_options_are_validated():
    registry = psmkit.load_registry()
    with pytest.raises(ConfigError, match="mode"):
        registry.create("evaluator", "psm_penalty", progress="phase", mode="other")
    with pytest.raises(ConfigError, match="domain: own"):
        registry.create("evaluator", "psm_penalty", progress="phase", mode="ratio")
    with pytest.raises(ConfigError, match="before fit"):
        registry.create("evaluator", "psm_penalty", progress="phase").score(psmkit.load_dataset("synthetic", exercise="scaption")[0])
