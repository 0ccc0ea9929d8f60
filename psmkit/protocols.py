"""Grading protocols over labelled demonstrations of several people.

What a clinic needs is a grade that holds for people the reference has never
seen. With ``metadata["subject"]`` naming each demonstration's person, three
protocols measure it (each a list of :class:`GradingSet`: what to train on,
what to grade):

``within``  for each person: train on their first ``count`` correct (or
            ``therapist``-labelled) repetitions, grade their other repetitions.
``cross``   for each person as the therapist: the same training set, grade every
            repetition of every other person.
``cohort``  for each person held out: train on the first ``count`` correct
            repetitions of every other person, grade the held-out person.

"First" is by ``metadata["episode"]`` or ``metadata["index"]`` where present,
else by order. The AUROC of a set is the probability that an erroneous
execution scores a higher penalty than a correct one (:func:`psmkit.metrics.auroc`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from psmkit.demonstration import Demonstration
from psmkit.errors import ConfigError
from psmkit.metrics import auroc

__all__ = [
    "PROTOCOLS",
    "GradingSet",
    "person_of",
    "people_of",
    "reference_repetitions",
    "grading_sets",
    "protocol_auroc",
]

#: The protocols, in the order they are reported.
PROTOCOLS: tuple[str, ...] = ("within", "cross", "cohort")
#: Labels that count as correct (the negative class) and as a reference repetition.
REFERENCE_LABELS = ("therapist", "correct")


@dataclass
class GradingSet:
    """One training set and the demonstrations graded against it.

    protocol : "within", "cross" or "cohort". person : the trained-on person
    (within, cross) or the held-out one (cohort). training, graded : demonstrations.
    """

    protocol: str
    person: Any
    training: list[Demonstration]
    graded: list[Demonstration] = field(default_factory=list)


def person_of(demo: Demonstration) -> Any:
    """The demonstration's person, ``metadata["subject"]`` (None if it names none)."""
    return demo.metadata.get("subject")


def people_of(demos: Sequence[Demonstration]) -> list[Any]:
    """The people present, in order of first appearance."""
    return list(dict.fromkeys(person_of(d) for d in demos if person_of(d) is not None))


def _order(demo: Demonstration) -> tuple[int, Any]:
    for key in ("episode", "index"):
        value = demo.metadata.get(key)
        if isinstance(value, int | np.integer):
            return 0, int(value)
    return 1, 0


def reference_repetitions(demos: Sequence[Demonstration], person: Any, count: int = 3) -> list[Demonstration]:
    """A person's first ``count`` reference repetitions: their ``therapist``-labelled ones if they
    have any, else their correct ones."""
    own = [d for d in demos if person_of(d) == person]
    for label in REFERENCE_LABELS:
        chosen = sorted((d for d in own if d.label == label), key=_order)  # sorted is stable
        if chosen:
            return chosen[:count]
    return []


def grading_sets(
    demos: Sequence[Demonstration], protocols: Sequence[str] = PROTOCOLS, count: int = 3
) -> list[GradingSet]:
    """The training and graded sets of each protocol (see the module docstring).

    A person with fewer than 2 reference repetitions cannot be a reference and is
    skipped as one; ``cohort`` needs at least 3 people.

    Raises
    ------
    ConfigError
        For an unknown protocol, or demonstrations that name no person.
    """
    unknown = [p for p in protocols if p not in PROTOCOLS]
    if unknown:
        raise ConfigError(f"unknown grading protocol(s) {unknown}; choose from {list(PROTOCOLS)}")
    people = people_of(demos)
    if not people:
        raise ConfigError("the grading protocols need each demonstration's person in metadata['subject']")
    references = {p: reference_repetitions(demos, p, count) for p in people}
    sets: list[GradingSet] = []
    for person in people:
        training = references[person]
        if len(training) < 2:
            continue
        chosen = {id(d) for d in training}
        rest = [d for d in demos if id(d) not in chosen]
        if "within" in protocols:
            sets.append(GradingSet("within", person, training, [d for d in rest if person_of(d) == person]))
        if "cross" in protocols:
            sets.append(GradingSet("cross", person, training, [d for d in rest if person_of(d) != person]))
    if "cohort" in protocols and len(people) >= 3:
        for person in people:
            training = [d for other in people if other != person for d in references[other]]
            sets.append(GradingSet("cohort", person, training, [d for d in demos if person_of(d) == person]))
    return sets


def protocol_auroc(
    sets: Sequence[GradingSet],
    penalties: Callable[[GradingSet], Sequence[float]],
    negative: str = "correct",
    positive: str = "erroneous",
) -> dict[str, dict[str, Any]]:
    """AUROC per protocol: the mean over its sets, and each set's (by person).

    ``penalties(grading_set)`` gives one penalty per graded demonstration (NaN where
    it could not be graded: it then counts as the worst, so a failure cannot help).
    Sets without both labels are left out.
    """
    out: dict[str, dict[str, Any]] = {}
    for grading_set in sets:
        scores = np.asarray(penalties(grading_set), dtype=float)
        scores = np.where(np.isnan(scores), np.inf, scores)
        labels = [d.label for d in grading_set.graded]
        value = auroc(
            [s for s, label in zip(scores, labels) if label == negative],
            [s for s, label in zip(scores, labels) if label == positive],
        )
        if value is None:
            continue
        entry = out.setdefault(grading_set.protocol, {"by_person": {}})
        entry["by_person"][str(grading_set.person)] = float(value)
    for entry in out.values():
        values = list(entry["by_person"].values())
        entry["mean"] = float(np.mean(values))
        entry["min"] = float(np.min(values))
    return out
