"""Fit, reproduce and score times of the baselines (dmp, gmm; dtw, gmm_likelihood) and the PSM.

A script, not a test: every number comes from one run on this machine, as the
median over ``--repeats`` repetitions, with ratios to the PSM (or to dmp when no
``psm`` model is registered) taken within the same run.

    python benchmarks/bench_baselines.py --exercise lateral_raise --repeats 5

Measured:
- model fit: ``psmkit.train`` on the 3 therapist demonstrations (for the PSM this
  includes its default weight learning; dmp and gmm have no weights to learn);
- reproduce: ``model.reproduce(start, goal)`` from each correct demonstration's
  first to last pose, per call;
- evaluator fit and score: ``evaluator.fit(training, model)`` and ``score`` per
  demonstration over every correct and erroneous one; with the AUROC of the
  penalty (erroneous positive) for reference.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from sklearn.metrics import roc_auc_score

import psmkit


def median_seconds(function: Callable[[], Any], repeats: int) -> tuple[float, Any]:
    """Median wall time [s] of ``function()`` over ``repeats`` calls, and its last result."""
    times = []
    result = None
    for _ in range(repeats):
        start = time.perf_counter()
        result = function()
        times.append(time.perf_counter() - start)
    return statistics.median(times), result


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--exercise", default="lateral_raise")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)

    registry = psmkit.load_registry()
    demos = psmkit.load_dataset(
        "synthetic", registry=registry, exercise=args.exercise, seed=args.seed
    )
    training = [d for d in demos if d.label == "therapist"]
    correct = [d for d in demos if d.label == "correct"]
    graded = [d for d in demos if d.label in ("correct", "erroneous")]
    labels = [d.label == "erroneous" for d in graded]
    models = [name for name in ("psm", "dmp", "gmm") if name in registry.names("model")]
    # (row label, evaluator, model it is fitted with): gmm_likelihood reuses a fitted gmm
    # model's mixture, so it is timed with its own EM fit too.
    evaluators = [
        ("psm_penalty", "psm_penalty", "psm"),
        ("gmm_likelihood (gmm's)", "gmm_likelihood", "gmm"),
        ("gmm_likelihood (own)", "gmm_likelihood", None),
        ("dtw", "dtw", None),
    ]
    evaluators = [e for e in evaluators if e[1] in registry.names("evaluator")]

    rows: list[dict[str, Any]] = []
    trained: dict[str, psmkit.TrainedModel] = {}
    for name in models:
        fit_s, result = median_seconds(
            lambda name=name: psmkit.train(training, model=name, evaluator=None, registry=registry),
            args.repeats,
        )
        trained[name] = result
        model = result.model

        def reproduce_all(model=model) -> list[psmkit.Trajectory]:
            return [model.reproduce(d.q_smooth[0], d.q_smooth[-1]) for d in correct]

        reproduce_s, _ = median_seconds(reproduce_all, args.repeats)
        rows.append(
            {
                "component": f"model {name}",
                "fit": fit_s,
                "run": reproduce_s / len(correct),
                "auroc": None,
            }
        )
    for label, name, model_name in evaluators:
        model = trained[model_name].model if model_name in trained else None
        evaluator = registry.create("evaluator", name)
        fit_s, _ = median_seconds(
            lambda evaluator=evaluator, model=model: evaluator.fit(training, model), args.repeats
        )
        score_s, evaluations = median_seconds(
            lambda evaluator=evaluator: evaluator.score_many(graded), args.repeats
        )
        auroc = roc_auc_score(labels, [e.penalty for e in evaluations])
        rows.append(
            {
                "component": f"evaluator {label}",
                "fit": fit_s,
                "run": score_s / len(graded),
                "auroc": auroc,
            }
        )

    reference_model = "model psm" if "psm" in trained else f"model {models[0]}"
    if any(e[1] == "psm_penalty" for e in evaluators):
        reference_evaluator = "evaluator psm_penalty"
    else:
        reference_evaluator = f"evaluator {evaluators[-1][0]}"
    base = {r["component"]: r for r in rows}
    print(
        f"exercise {args.exercise}, seed {args.seed}: {len(training)} training, {len(correct)} correct, "
        f"{len(graded) - len(correct)} erroneous demonstrations; medians of {args.repeats} repeats"
    )
    print(f"ratios to {reference_model} (models) and {reference_evaluator} (evaluators)\n")
    header = (
        f"{'component':<34}{'fit [ms]':>11}{'x ref':>10}{'run [ms]':>11}{'x ref':>10}{'AUROC':>8}"
    )
    print(header)
    print("-" * len(header))
    for row in rows:
        ref = base[reference_model if row["component"].startswith("model") else reference_evaluator]
        run_label = row["run"] * 1e3
        print(
            f"{row['component']:<34}{row['fit'] * 1e3:>11.2f}{row['fit'] / ref['fit']:>10.3g}"
            f"{run_label:>11.3f}{row['run'] / ref['run']:>10.3g}"
            f"{'' if row['auroc'] is None else format(row['auroc'], '.3f'):>8}"
        )
    print("\nrun = reproduce per call (models) or score per demonstration (evaluators)")
    peak = {
        name: float(np.max(np.abs(trained[name].model.reproduce(correct[0].q_smooth[0]).qd)))
        for name in trained
    }
    print(
        "peak joint speed of one reproduction [rad/s]: "
        + ", ".join(f"{k} {v:.3g}" for k, v in peak.items())
    )


if __name__ == "__main__":
    main()
