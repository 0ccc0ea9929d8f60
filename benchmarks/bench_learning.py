"""Weight learning and evaluation latency on the built-in set (n = 4, s = 6, 3 demonstrations).

    python benchmarks/bench_learning.py [--exercise lateral_raise] [--repeats 5]

Per learner: median wall time of ``learner.learn(problem)`` (the problem built
once: expert values, leave-one-out values are part of the learner), its
iterations and inner QP solves. The inner re-solve (``problem.solve_inner``:
psmkit's assembly of H and g, the block solves and the basis values) is timed
against a bare ``proxsuite.proxqp.dense`` warm re-solve of the same QP (one
66-variable problem, H and g precomputed) on the same weight sequence in the
same run. Evaluation latency: scoring one new demonstration (a fresh object,
so its smoothing and expert curves are computed too) with the default
evaluator, and with the published ratio, whose QP is built and solved per
demonstration. Ratios are measured in one run; absolute times depend on the
machine.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
import warnings

import numpy as np

import psmkit

LEARNERS = ("consistency", "uniform", "reference", "cutting_plane", "trajectory_matching")


def _problem(exercise: str, registry):
    demos = psmkit.load_dataset("synthetic", exercise=exercise, registry=registry)
    training = psmkit.training_set(demos)
    trained = psmkit.train(training, learner=None, evaluator=None, registry=registry)
    objectives = [registry.create("objective", o["name"], desired=o["desired"]) for o in psmkit.DEFAULTS["objectives"]]
    began = time.perf_counter()
    problem = trained.model.use_objectives(objectives, training)
    setup = time.perf_counter() - began
    return demos, training, trained.model, objectives, problem, setup


def bench_learners(exercise: str, repeats: int, registry) -> None:
    print(f"Weight learning, {exercise}, 3 demonstrations (median of {repeats})")
    print(f"{'learner':22s} {'wall [ms]':>10s} {'iterations':>11s} {'QP solves':>10s} {'per solve [ms]':>15s}")
    for name in LEARNERS:
        times, iterations, solves = [], 0, 0
        for _ in range(repeats):
            _, _, _, _, problem, _ = _problem(exercise, registry)
            learner = registry.create("learner", name)
            began = time.perf_counter()
            learned = learner.learn(problem)
            times.append(time.perf_counter() - began)
            iterations, solves = len(learned.record), problem.solves
        wall = statistics.median(times)
        per = f"{1e3 * wall / solves:15.3f}" if solves else f"{'-':>15s}"
        print(f"{name:22s} {1e3 * wall:10.1f} {iterations:11d} {solves:10d} {per}")


def bench_inner(exercise: str, registry, count: int = 200) -> None:
    from proxsuite import proxqp

    from psmkit_plugins.psm import FastQP

    _, _, _, _, problem, setup = _problem(exercise, registry)
    rng = np.random.default_rng(0)
    base = problem.normalising_weights()
    sequence = [base * rng.uniform(0.5, 1.5, base.size) for _ in range(count)]
    fast, index = problem.qp(0)
    problem.solve_inner(base, 0)
    before = fast.proxqp_solves
    began = time.perf_counter()
    for weights in sequence:
        problem.solve_inner(weights, 0)
    ours = (time.perf_counter() - began) / count
    proxqp_calls = fast.proxqp_solves - before
    # The same QP as one ProxQP problem, H and g precomputed, warm-started.
    whole = FastQP.from_weighted_qp(fast, decouple=False) if hasattr(fast, "_L") else None
    if whole is None:
        terms = [(fast.M[fast.row_basis == k], fast.r[fast.row_basis == k]) for k in range(fast.n_bases)]
        whole = FastQP(terms, fast.constraint_sets, fast.n_params, decouple=False)
    block = whole.blocks[0]
    systems = [whole._block_system(block, w[index][whole.row_basis]) for w in sequence]
    H0, g0 = whole._block_system(block, base[index][whole.row_basis])
    solver = proxqp.dense.QP(H0.shape[0], block.A_eq.shape[0], block.C.shape[0])
    solver.settings.eps_abs, solver.settings.eps_rel = 1e-9, 0.0
    solver.settings.eps_primal_inf = solver.settings.eps_dual_inf = 1e-10
    solver.init(H0, g0, block.A_eq, block.b_eq, block.C, block.lower, block.upper)
    solver.solve()
    solver.settings.initial_guess = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
    began = time.perf_counter()
    for H, g in systems:
        solver.update(H=H, g=g)
        solver.solve()
    bare = (time.perf_counter() - began) / count
    # The same weights on the fast path without the active-set warm start (ProxQP every time).
    plain = FastQP(
        [(fast.M[fast.row_basis == k], fast.r[fast.row_basis == k]) for k in range(fast.n_bases)],
        fast.constraint_sets, fast.n_params, active_set_steps=0,
    )
    plain.solve(base[index])
    began = time.perf_counter()
    for weights in sequence:
        plain.solve(weights[index])
    proxqp_only = (time.perf_counter() - began) / count
    print(f"\nInner re-solve, {exercise} demonstration 1 ({count} weight vectors; problem setup {1e3 * setup:.0f} ms)")
    print(f"  psmkit solve_inner (fast path, assembly included):  {1e3 * ours:7.3f} ms "
          f"({proxqp_calls} of {count} timing solves by ProxQP, the rest certified from the previous active set)")
    print(f"  psmkit fast path, ProxQP on every timing solve:     {1e3 * proxqp_only:7.3f} ms")
    print(f"  bare proxqp.dense warm re-solve of the whole QP:    {1e3 * bare:7.3f} ms")
    print(f"  ratio psmkit / bare: {ours / bare:.2f} (ProxQP every time: {proxqp_only / bare:.2f})")


def bench_evaluation(exercise: str, registry, count: int = 20) -> None:
    demos = psmkit.load_dataset("synthetic", exercise=exercise, registry=registry)
    training = psmkit.training_set(demos)
    trained = psmkit.train(training, registry=registry)
    test = [d for d in demos if d.label in ("correct", "erroneous")][:count]
    ratio = registry.create("evaluator", "psm_penalty", progress="phase", mode="ratio", domain="own", aggregation="sum").fit(
        training, trained.model
    )
    print(f"\nEvaluating one new demonstration, {exercise} (median of {len(test)})")
    for label, evaluator in (("default (deviation, union, log_mean)", trained.evaluator), ("ratio eq. 20 (QP per demo)", ratio)):
        fresh, cached = [], []
        for demo in test:
            new = demo.with_()  # a new object: smoothing, phase profile and expert curves from scratch
            began = time.perf_counter()
            evaluator.score(new)
            fresh.append(time.perf_counter() - began)
            began = time.perf_counter()
            evaluator.score(new)
            cached.append(time.perf_counter() - began)
        print(f"  {label:38s} new demonstration {1e3 * statistics.median(fresh):6.2f} ms, "
              f"scored again (curves cached) {1e3 * statistics.median(cached):6.2f} ms")
    began = time.perf_counter()
    for demo in test:
        trained.model.space.curves(demo.with_())
    print(f"  of which smoothing + expert-curve fit of a new demonstration: "
          f"{1e3 * (time.perf_counter() - began) / len(test):6.2f} ms")


def bench_reproduction(registry, held_out: int = 5) -> None:
    """Optimal-PSM reproductions of held-out correct demonstrations (their own start and goal)
    against the training mean, both resampled to 100 points in normalised time."""
    from psmkit.metrics import resample_normalised, rmse_normalised

    print(f"\nReproducing held-out correct demonstrations (first {held_out} per exercise): joint RMSE [rad]")
    exercises = ("shoulder_press", "lateral_raise", "forward_raise", "scaption")
    print(f"{'learner':22s} " + " ".join(f"{e[:14]:>14s}" for e in exercises))
    rows: dict[str, list[str]] = {"training mean": []}
    for exercise in exercises:
        demos = psmkit.load_dataset("synthetic", exercise=exercise, registry=registry)
        training = psmkit.training_set(demos)
        held = [d for d in demos if d.label == "correct"][:held_out]
        mean = np.mean([resample_normalised(d.t, d.q_smooth) for d in training], axis=0)
        grid = np.linspace(0.0, 1.0, len(mean))
        rows["training mean"].append(f"{np.mean([rmse_normalised(grid, mean, d.t, d.q_smooth) for d in held]):14.3f}")
        for name in LEARNERS:
            trained = psmkit.train(training, learner=name, evaluator=None, registry=registry)
            errors = []
            for demo in held:
                reproduction = trained.model.reproduce(demo.q_smooth[0], demo.q_smooth[-1])
                errors.append(rmse_normalised(reproduction.t, reproduction.q, demo.t, demo.q_smooth))
            rows.setdefault(name, []).append(f"{np.mean(errors):14.3f}")
    for name, cells in rows.items():
        print(f"{name:22s} " + " ".join(cells))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--exercise", default="lateral_raise")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--reproduction", action="store_true", help="also reproduce held-out demonstrations")
    args = parser.parse_args(argv)
    warnings.simplefilter("ignore")
    registry = psmkit.load_registry()
    bench_learners(args.exercise, args.repeats, registry)
    bench_inner(args.exercise, registry)
    bench_evaluation(args.exercise, registry)
    if args.reproduction:
        bench_reproduction(registry)
    return 0


if __name__ == "__main__":
    sys.exit(main())
