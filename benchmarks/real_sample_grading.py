"""Grade correct against incorrect executions: every learner and mode beside the baselines.

Real sample (UI-PRMD, two protocols: within a person and across people)::

    python benchmarks/real_sample_grading.py PATH/TO/UI-PRMD [--movements m07 m08 m09 m10]

Within a person: for each subject, train on its first 3 kept correct
repetitions by episode number and score its other correct repetitions
against its incorrect ones; AUROC per subject, averaged. Across people: for
each training subject, the same 3 repetitions; score every kept repetition of
the other subjects; AUROC per training subject, averaged. The table gives
``within / across`` per movement and their means over the movements.

Built-in set (``--builtin``): train on the 3 therapist demonstrations of each
exercise, AUROC of its correct against its erroneous demonstrations.

Rows: for each weight learner (``uniform``, ``consistency``, ``reference``,
``cutting_plane``, ``trajectory_matching``; Table I objectives with expert
desired values) the published ratio (eq. 20), its numerator (the learned
weighted deviation over the own range, Table I bases only) and the default
metric with that learner's weights (``weights: model``); then the default
metric (``psm_penalty`` defaults: the therapist's consistency as scale) and
ablations; the baselines ``dtw`` and ``gmm_likelihood`` with their defaults;
and the two-number heuristic (range-of-motion gap plus peak trunk-tilt change,
each z-scored on the 3 training repetitions).
"""

from __future__ import annotations

import argparse
import logging
import sys
import time
import warnings
from collections import defaultdict

import numpy as np

import psmkit

LEARNERS = ("uniform", "consistency", "reference", "cutting_plane", "trajectory_matching")
TABLE1_GROUPS = ["effort", "kinetic_energy", "position", "direction", "curvature"]
#: Learner-dependent modes: (row label, psm_penalty options).
LEARNER_MODES = {
    "ratio eq. 20": {"mode": "ratio", "domain": "own", "aggregation": "sum"},
    "numerator w^T J^e": {
        "mode": "deviation", "domain": "own", "aggregation": "sum", "weights": "model",
        "reference": "model", "groups": TABLE1_GROUPS, "families": [],
    },
    "default, learned weights": {"weights": "model"},
}
#: Learner-independent evaluators (weights from the therapist's consistency).
METRICS = {
    "psm_penalty defaults": {},
    "  without trunk tilt": {"groups": ["position", "direction", "curvature", "range", "acceleration_profile"]},
    "  without acceleration profile": {"groups": ["position", "direction", "curvature", "trunk_tilt", "range"]},
    "  with tempo (effort, kinetic energy)": {
        "groups": ["position", "direction", "curvature", "trunk_tilt", "range", "acceleration_profile",
                   "effort", "kinetic_energy"],
    },
    "  own domain": {"domain": "own"},
    "log_groups, no floors": {
        "aggregation": "log_groups", "groups": ["position", "direction", "curvature", "trunk_tilt", "range"],
        "families": ["trunk_tilt", "range_of_motion"], "spread_factor": 1.0, "range_tolerance": 0.0,
        "tolerances": {},
    },
}
BASELINES = ("dtw", "gmm_likelihood")


def auroc(labels: np.ndarray, scores: np.ndarray) -> float:
    """P(erroneous scores above correct), ties half; NaN if a class is missing. NaN scores rank worst."""
    scores = np.where(np.isnan(scores), np.inf, scores)
    positive, negative = scores[labels], scores[~labels]
    if positive.size == 0 or negative.size == 0:
        return float("nan")
    greater = (positive[:, None] > negative[None, :]).mean()
    ties = (positive[:, None] == negative[None, :]).mean()
    return float(greater + 0.5 * ties)


def _safe(score, demo) -> float:
    try:
        value = score(demo)
    except psmkit.PsmkitError as error:
        logging.getLogger("benchmark").info("%s: %s", getattr(demo, "name", "?"), error)
        return float("inf")
    return float(value) if value is not None else float("nan")


def _penalties(evaluator, test) -> np.ndarray:
    return np.array([_safe(lambda d: evaluator.score(d).penalty, d) for d in test])


def _heuristic(training, model):
    """Range-of-motion gap plus peak trunk-tilt change, each z-scored on the training repetitions."""
    transform = model.space.transform

    def features(demo):
        try:
            profile = transform.profile(demo, strict=False)
        except psmkit.PsmkitError:
            return 0.0, 0.0  # never advances: no range, no tilt change
        tilt = demo.signals["trunk_tilt"][profile.start : profile.stop]
        return float(profile.x[-1] - profile.x[0]), float(np.max(np.abs(tilt - tilt[0])))

    train = np.array([features(d) for d in training])
    mean, spread = train.mean(axis=0), np.maximum(train.std(axis=0, ddof=1), 1e-9)

    def score(demo):
        ranges, tilt = features(demo)
        return abs(ranges - mean[0]) / spread[0] + (tilt - mean[1]) / spread[1]

    return score


def grade(training, test, registry) -> dict[str, np.ndarray]:
    """Penalties of ``test`` under every row, trained on ``training``."""
    out: dict[str, np.ndarray] = {}
    base = None
    for learner in LEARNERS:
        try:
            trained = psmkit.train(training, learner=learner, evaluator=None, registry=registry)
        except psmkit.PsmkitError as error:
            print(f"    {learner}: training failed: {error}", file=sys.stderr)
            continue
        if learner == "consistency":
            base = trained
        for label, options in LEARNER_MODES.items():
            row = f"{learner}: {label}"
            try:
                evaluator = registry.create("evaluator", "psm_penalty", **options).fit(training, trained.model)
            except psmkit.PsmkitError as error:
                print(f"    {row}: {error}", file=sys.stderr)
                out[row] = np.full(len(test), np.nan)
                continue
            out[row] = _penalties(evaluator, test)
    if base is None:
        return out
    for label, options in METRICS.items():
        evaluator = registry.create("evaluator", "psm_penalty", **options).fit(training, base.model)
        out[label] = _penalties(evaluator, test)
    for name in BASELINES:
        evaluator = registry.create("evaluator", name).fit(training, base.model)
        out[name] = _penalties(evaluator, test)
    heuristic = _heuristic(training, base.model)
    out["heuristic: range gap + tilt"] = np.array([_safe(heuristic, d) for d in test])
    return out


def real_sample(root: str, movements: list[str], subjects: list[int] | None) -> dict:
    registry = psmkit.load_registry()
    results: dict = defaultdict(dict)  # row -> movement -> (within, across)
    for movement in movements:
        began = time.perf_counter()
        demos = psmkit.load_dataset("uiprmd", root=root, movement=movement, therapist_count=0, registry=registry)
        present = sorted({d.metadata["subject"] for d in demos})
        within, across = defaultdict(list), defaultdict(list)
        for subject in subjects or present:
            own = sorted(
                (d for d in demos if d.metadata["subject"] == subject and d.label == "correct"),
                key=lambda d: d.metadata["episode"],
            )[:3]
            if len(own) < 3:
                print(f"  {movement} s{subject:02d}: fewer than 3 kept correct repetitions, skipped", file=sys.stderr)
                continue
            chosen = {id(d) for d in own}
            training = [d.with_(label="therapist") for d in own]
            test = [d for d in demos if id(d) not in chosen]
            labels = np.array([d.label == "erroneous" for d in test])
            same = np.array([d.metadata["subject"] == subject for d in test])
            for row, scores in grade(training, test, registry).items():
                within[row].append(auroc(labels[same], scores[same]))
                across[row].append(auroc(labels[~same], scores[~same]))
        for row in within:
            results[row][movement] = (float(np.nanmean(within[row])), float(np.nanmean(across[row])))
        print(f"  {movement}: {len(demos)} demonstrations, {time.perf_counter() - began:.0f} s", file=sys.stderr)
    return results


def builtin() -> dict:
    registry = psmkit.load_registry()
    results: dict = defaultdict(dict)
    for exercise in ("shoulder_press", "lateral_raise", "forward_raise", "scaption"):
        demos = psmkit.load_dataset("synthetic", exercise=exercise, registry=registry)
        training = psmkit.training_set(demos)
        test = [d for d in demos if d.label in ("correct", "erroneous")]
        labels = np.array([d.label == "erroneous" for d in test])
        for row, scores in grade(training, test, registry).items():
            results[row][exercise] = auroc(labels, scores)
    return results


def print_real(results: dict, movements: list[str]) -> None:
    header = f"{'metric':46s} " + " ".join(f"{m:>11s}" for m in movements) + f" {'mean':>13s}"
    print(header)
    print("-" * len(header))
    for row, per in results.items():
        cells = [per.get(m, (np.nan, np.nan)) for m in movements]
        within = np.nanmean([c[0] for c in cells])
        across = np.nanmean([c[1] for c in cells])
        print(f"{row:46s} " + " ".join(f"{w:5.2f}/{a:5.2f}" for w, a in cells) + f"   {within:5.3f}/{across:5.3f}")


def print_builtin(results: dict) -> None:
    exercises = ("shoulder_press", "lateral_raise", "forward_raise", "scaption")
    header = f"{'metric':46s} " + " ".join(f"{e[:14]:>14s}" for e in exercises) + f" {'min':>6s} {'mean':>6s}"
    print(header)
    print("-" * len(header))
    for row, per in results.items():
        values = [per.get(e, np.nan) for e in exercises]
        print(f"{row:46s} " + " ".join(f"{v:14.3f}" for v in values) + f" {np.nanmin(values):6.3f} {np.nanmean(values):6.3f}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("root", nargs="?", help="UI-PRMD folder (holding 'Segmented Movements/')")
    parser.add_argument("--movements", nargs="+", default=["m07", "m08", "m09", "m10"])
    parser.add_argument("--subjects", nargs="+", type=int, default=None)
    parser.add_argument("--builtin", action="store_true", help="also grade the built-in synthetic set")
    args = parser.parse_args(argv)
    if args.root is None and not args.builtin:
        parser.error("give the UI-PRMD folder, or --builtin")
    warnings.simplefilter("ignore")
    logging.getLogger("psmkit").setLevel(logging.ERROR)
    if args.builtin:
        print("Built-in set: AUROC correct vs erroneous, trained on the 3 therapist demonstrations")
        print_builtin(builtin())
        print()
    if args.root is not None:
        print("UI-PRMD sample: AUROC within / across people (within and across people)")
        print_real(real_sample(args.root, args.movements, args.subjects), args.movements)
    return 0


if __name__ == "__main__":
    sys.exit(main())
