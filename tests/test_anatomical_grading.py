"""The default grader on the built-in set of several people: people it was not trained on, and its feedback.

Measured (seed 0, within / cross / cohort AUROC of psm_penalty; cross is the mean over the 7
people each taken as the therapist): shoulder press 0.994 / 0.974 / 0.986, lateral raise
1.000 / 0.981 / 1.000, forward raise 0.994 / 0.966 / 0.976, scaption 0.988 / 0.978 / 0.993;
dtw and gmm_likelihood across people 0.66-0.80.
"""

from __future__ import annotations

import warnings

import pytest

import psmkit
from psmkit.protocols import grading_sets, protocol_auroc

EXERCISES = ("shoulder_press", "lateral_raise", "forward_raise", "scaption")


@pytest.fixture(scope="module")
def graded():
    """Per exercise: the protocols' grading sets and the default grader's evaluations of each."""
    registry = psmkit.load_registry()
    out = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for exercise in EXERCISES:
            sets = grading_sets(psmkit.load_dataset("synthetic", exercise=exercise, registry=registry))
            evaluations = {}
            for grading_set in sets:
                evaluator = registry.create("evaluator", "psm_penalty").fit(grading_set.training)
                evaluations[id(grading_set)] = evaluator.score_many(grading_set.graded)
            out[exercise] = (sets, evaluations)
    return out


@pytest.mark.parametrize("exercise", EXERCISES)
def test_the_default_grades_people_it_was_not_trained_on(graded, exercise):
    sets, evaluations = graded[exercise]
    result = protocol_auroc(sets, lambda s: [e.penalty for e in evaluations[id(s)]])
    assert result["within"]["mean"] >= 0.98, result["within"]
    assert result["cross"]["mean"] >= 0.90, result["cross"]
    assert result["cohort"]["mean"] >= 0.95, result["cohort"]


@pytest.mark.parametrize("exercise", EXERCISES)
def test_the_default_grades_strangers_better_than_dtw_and_gmm(graded, exercise):
    registry = psmkit.load_registry()
    sets, evaluations = graded[exercise]
    cross = [s for s in sets if s.protocol == "cross"]
    ours = protocol_auroc(cross, lambda s: [e.penalty for e in evaluations[id(s)]])["cross"]["mean"]
    for name in ("dtw", "gmm_likelihood"):
        def penalties(grading_set, name=name):
            evaluator = registry.create("evaluator", name).fit(grading_set.training)
            return [evaluator.score(d).penalty for d in grading_set.graded]

        theirs = protocol_auroc(cross, penalties)["cross"]["mean"]
        assert theirs < ours - 0.1, (name, theirs, ours)


def test_feedback_names_the_range_and_the_trunk_lean(graded):
    """Across people (each person as the therapist, graded on the others' executions), the
    messages of reduced-range executions name the range and those of trunk leans the trunk.

    Measured: the range is named for 150 of 168 reduced ranges (89%), the trunk for 168 of 168 leans.
    """
    named = {"reduced_range": [0, 0], "trunk_lean": [0, 0]}
    words = {"reduced_range": ("raised the arm", "less than the therapist"), "trunk_lean": ("the trunk",)}
    for sets, evaluations in graded.values():
        for grading_set in (s for s in sets if s.protocol == "cross"):
            for demo, evaluation in zip(grading_set.graded, evaluations[id(grading_set)]):
                error = demo.metadata["error"]
                if error in named:
                    named[error][1] += 1
                    named[error][0] += any(all(w in m for w in words[error]) for m in evaluation.feedback)
    for error, (hits, total) in named.items():
        assert total == 4 * 7 * 6, error  # 4 exercises x 7 therapists x the 6 other people's one execution
        print(f"{error}: named in {hits} of {total}")
        assert hits >= 0.7 * total, f"{error}: {hits} of {total}"


def test_correct_executions_of_strangers_are_rarely_flagged(graded):
    """Measured: 0 of 1176 correct executions of other people get a message, one therapist as the reference."""
    flagged = total = 0
    for sets, evaluations in graded.values():
        for grading_set in (s for s in sets if s.protocol == "cross"):
            for demo, evaluation in zip(grading_set.graded, evaluations[id(grading_set)]):
                if demo.label == "correct":
                    total += 1
                    flagged += bool(evaluation.feedback)
    print(f"correct strangers flagged: {flagged} of {total}")
    assert flagged <= 0.1 * total, f"{flagged} of {total}"
