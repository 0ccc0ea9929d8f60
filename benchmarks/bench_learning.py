"""Weight learning, training memory and grading latency (issue 14). A script, not a test.

    python benchmarks/bench_learning.py [--exercise lateral_raise] [--repeats 5]
                                        [--json PATH] [--markdown] [--only learners,inner,growth,training,grading]

Sections (each figure is written under a stable key by ``--json``; ``--markdown``
prints the tables of docs/psm.md and docs/evaluation.md):

``learners``
    Per learner on the built-in exercise (3 demonstrations, n = 4, s = 6): median
    wall and CPU time of ``learner.learn(problem)`` on a fresh problem (its inner
    QPs are built inside, on first use; the problem's expert values are part of
    its set-up, timed apart), iterations and inner solves. The learner is then run
    once more recording every weight vector it solved for, and the same sequence
    is replayed on a bare ``proxsuite.proxqp.dense`` solver of each
    demonstration's whole QP (H and g precomputed, warm-started from the previous
    solve of the same demonstration, the first one cold): ``bare_solver_ms`` is the
    summed solve time, ``ratio_to_bare`` the learner's wall time over it.
``inner``
    ``problem.solve_inner`` (assembly of the reduced systems, block solves, basis
    values) on 200 random weight vectors against the bare warm ProxQP re-solve of
    the same QP in the same run, and the fast path with ProxQP on every timing solve.
``growth``
    The IOC learners for n in {4, 7, 14, 30} joints and s in {6, 12, 20} cut
    points on the minimum-jerk demonstrations of ``bench_psm.py``: problem
    set-up (fit, objectives, expert values), the inner QP builds, and each
    learner's ``learn`` (builds included), each learner in its own process with a
    time budget.
``training``
    ``psmkit.train`` (the model's default learner and evaluator) on the 3
    therapist demonstrations resampled to 10k and 100k samples each, for psm,
    dmp and gmm, each in its own process: wall time, the peak RSS of that process
    (``resource.getrusage``, interpreter and data included) and, in a second
    process, the peak allocation traced during ``train`` (``tracemalloc``).
``grading``
    Scoring one new demonstration (a fresh object: smoothing, phase profile and
    expert curves from scratch) with the default evaluator, and again with its
    curves cached; the published ratio (a QP per demonstration) for comparison.

Ratios are measured in one run; absolute times depend on the machine and its load
(``machine`` records the load average at the start).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np

import psmkit

LEARNERS = ("consistency", "uniform", "reference", "cutting_plane", "trajectory_matching")
IOC_LEARNERS = ("reference", "cutting_plane", "trajectory_matching")
GROWTH_N = (4, 7, 14, 30)
GROWTH_S = (6, 12, 20)
#: Wall-clock budget [s] of one learner on one growth case (a process each).
GROWTH_BUDGET_S = 120.0
TRAINING_SAMPLES = (10_000, 100_000)
TRAINING_MODELS = ("psm", "dmp", "gmm")
TRAINING_BUDGET_S = 300.0
SECTIONS = ("learners", "inner", "growth", "training", "grading")
#: ProxQP's iteration cap in the bare replay. The reference learner queries weights with
#: many exact zeros, where ProxQP can run to 100,000 iterations per solve (a replay took 3 minutes,
#: most of it in a few solves); solves that reach the cap are counted (``bare_unsolved``), and the sum is
#: then a lower bound of the bare time.
BARE_MAX_ITER = 1_000


def _objectives(registry):
    return [registry.create("objective", o["name"], desired=o["desired"]) for o in psmkit.DEFAULTS["objectives"]]


def _problem(exercise: str, registry):
    demos = psmkit.load_dataset("synthetic", exercise=exercise, registry=registry)
    training = psmkit.training_set(demos)
    trained = psmkit.train(training, learner=None, evaluator=None, registry=registry)
    began = time.perf_counter()
    problem = trained.model.use_objectives(_objectives(registry), training)
    setup = time.perf_counter() - began
    return problem, setup


def _record_solves(problem) -> list[tuple[object, np.ndarray, int]]:
    """Make ``problem`` record every (problem, weights, demonstration) it solves for, its
    ``for_reproduction`` problems too (trajectory_matching solves in reproduction contexts)."""
    calls: list[tuple[object, np.ndarray, int]] = []

    def watch(target):
        original, derive = target.solve_params, target.for_reproduction

        def recording(weights, demo_index):
            calls.append((target, np.array(weights, dtype=float), int(demo_index)))
            return original(weights, demo_index)

        def deriving(*args, **kwargs):
            other = derive(*args, **kwargs)
            if other is not target and "solve_params" not in vars(other):
                watch(other)
            return other

        target.solve_params, target.for_reproduction = recording, deriving

    watch(problem)
    return calls


def _bare_solver(problem, demo_index: int):
    """The whole QP of one demonstration as one proxqp.dense problem; ``(solver, system)``
    with ``system(weights)`` giving its H and g (computed outside any timing)."""
    from proxsuite import proxqp

    from psmkit_plugins.psm import FastQP

    fast, index = problem.qp(demo_index)
    terms = [(fast.M[fast.row_basis == k], fast.r[fast.row_basis == k]) for k in range(fast.n_bases)]
    whole = FastQP(terms, fast.constraint_sets, fast.n_params, decouple=False)
    block = whole.blocks[0]

    def system(weights):
        return whole._block_system(block, np.asarray(weights)[index][whole.row_basis])

    solver = proxqp.dense.QP(fast.n_params, block.A_eq.shape[0], block.C.shape[0])
    solver.settings.eps_abs, solver.settings.eps_rel = 1e-9, 0.0
    solver.settings.max_iter = BARE_MAX_ITER
    solver.settings.eps_primal_inf = solver.settings.eps_dual_inf = 1e-10
    solver.settings.verbose = False
    return solver, block, system


def bare_replay(calls: list[tuple[object, np.ndarray, int]]) -> dict:
    """Summed bare ProxQP solve time [s] of the recorded sequence (see the module docstring)."""
    from proxsuite import proxqp

    solvers: dict[tuple[int, int], tuple] = {}
    total, unsolved = 0.0, 0
    systems = []
    for problem, weights, demo_index in calls:
        d = (id(problem), demo_index)
        if d not in solvers:
            solvers[d] = _bare_solver(problem, demo_index) + (False,)
        systems.append((d, *solvers[d][2](weights)))
    for d, H, g in systems:
        solver, block, _, started = solvers[d]
        if not started:
            solver.init(H, g, block.A_eq, block.b_eq, block.C, block.lower, block.upper)
            began = time.perf_counter()
            solver.solve()
            total += time.perf_counter() - began
            solver.settings.initial_guess = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            solvers[d] = (solver, block, solvers[d][2], True)
        else:
            solver.update(H=H, g=g)
            began = time.perf_counter()
            solver.solve()
            total += time.perf_counter() - began
        unsolved += solver.results.info.status != proxqp.QPSolverOutput.PROXQP_SOLVED
    return {"bare_solver_s": total, "bare_unsolved": int(unsolved)}


def bench_learners(exercise: str, repeats: int, registry) -> dict:
    out = {}
    for name in LEARNERS:
        walls, cpus, setups = [], [], []
        for _ in range(repeats):
            problem, setup = _problem(exercise, registry)
            learner = registry.create("learner", name)
            began, cpu = time.perf_counter(), time.process_time()
            learned = learner.learn(problem)
            walls.append(time.perf_counter() - began)
            cpus.append(time.process_time() - cpu)
            setups.append(setup)
        entry = {
            "wall_ms": 1e3 * statistics.median(walls),
            "cpu_ms": 1e3 * statistics.median(cpus),
            "setup_ms": 1e3 * statistics.median(setups),
            "iterations": len(learned.record),
            "solves": problem.solves,
            "converged": bool(learned.converged),
        }
        if problem.solves:
            problem, _ = _problem(exercise, registry)
            calls = _record_solves(problem)
            registry.create("learner", name).learn(problem)
            bare = bare_replay(calls)
            entry.update(
                bare_solver_ms=1e3 * bare["bare_solver_s"],
                bare_unsolved=bare["bare_unsolved"],
                ratio_to_bare=entry["wall_ms"] / (1e3 * bare["bare_solver_s"]),
                per_solve_ms=entry["wall_ms"] / entry["solves"],
            )
        out[name] = entry
        print(f"  learner {name}: {entry['wall_ms']:.1f} ms", file=sys.stderr, flush=True)
    return out


def bench_inner(exercise: str, registry, count: int = 200) -> dict:
    from proxsuite import proxqp

    from psmkit_plugins.psm import FastQP

    problem, setup = _problem(exercise, registry)
    rng = np.random.default_rng(0)
    base = problem.normalising_weights()
    sequence = [base * rng.uniform(0.5, 1.5, base.size) for _ in range(count)]
    began = time.perf_counter()
    fast, index = problem.qp(0)
    build = time.perf_counter() - began
    problem.solve_inner(base, 0)
    before = fast.proxqp_solves
    began = time.perf_counter()
    for weights in sequence:
        problem.solve_inner(weights, 0)
    ours = (time.perf_counter() - began) / count
    proxqp_calls = fast.proxqp_solves - before
    solver, block, system = _bare_solver(problem, 0)
    systems = [system(w) for w in sequence]
    H0, g0 = system(base)
    solver.init(H0, g0, block.A_eq, block.b_eq, block.C, block.lower, block.upper)
    solver.solve()
    solver.settings.initial_guess = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
    began = time.perf_counter()
    for H, g in systems:
        solver.update(H=H, g=g)
        solver.solve()
    bare = (time.perf_counter() - began) / count
    plain = FastQP(
        [(fast.M[fast.row_basis == k], fast.r[fast.row_basis == k]) for k in range(fast.n_bases)],
        fast.constraint_sets, fast.n_params, active_set_steps=0,
    )
    plain.solve(base[index])
    began = time.perf_counter()
    for weights in sequence:
        plain.solve(weights[index])
    proxqp_only = (time.perf_counter() - began) / count
    return {
        "weight_vectors": count,
        "problem_setup_ms": 1e3 * setup,
        "qp_build_ms": 1e3 * build,
        "solve_inner_ms": 1e3 * ours,
        "timing_solves_by_proxqp": int(proxqp_calls),
        "proxqp_every_time_ms": 1e3 * proxqp_only,
        "bare_proxqp_ms": 1e3 * bare,
        "ratio": ours / bare,
        "ratio_proxqp_every_time": proxqp_only / bare,
    }


# -- growth ------------------------------------------------------------------------------
def growth_case(n: int, s: int, learner: str) -> dict:
    """One learner on one (n, s) case, in this process."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from bench_psm import make_demonstrations

    registry = psmkit.load_registry()
    demos = make_demonstrations(n)
    began = time.perf_counter()
    trained = psmkit.train(demos, model="psm", learner=None, evaluator=None, n_cut_points=s, registry=registry)
    problem = trained.model.use_objectives(_objectives(registry), demos)
    setup = time.perf_counter() - began
    began = time.perf_counter()
    for d in range(problem.n_demonstrations):
        problem.qp(d)
    builds = time.perf_counter() - began
    # learn on a fresh problem, its QPs built inside (as in the learners section)
    trained = psmkit.train(demos, model="psm", learner=None, evaluator=None, n_cut_points=s, registry=registry)
    problem = trained.model.use_objectives(_objectives(registry), demos)
    began = time.perf_counter()
    learned = registry.create("learner", learner).learn(problem)
    learn = time.perf_counter() - began
    return {
        "n": n, "s": s, "learner": learner, "P": trained.model.space.n_params, "K": len(problem.basis_names),
        "setup_s": setup, "qp_builds_s": builds, "learn_s": learn, "solves": problem.solves,
        "iterations": len(learned.record), "converged": bool(learned.converged),
        # builds included: the builds above were timed on another problem, with first-use costs
        # (expert values, imports), and subtracting them could make this negative
        "per_solve_ms": 1e3 * learn / max(problem.solves, 1),
    }


def _child(arguments: list[str], budget: float) -> dict:
    command = [sys.executable, __file__, "--child", *arguments]
    try:
        done = subprocess.run(command, capture_output=True, text=True, timeout=budget)
    except subprocess.TimeoutExpired:
        return {"skipped": f"stopped after {budget:.0f} s (the budget)"}
    if done.returncode != 0:
        last = (done.stderr.strip().splitlines() or ["no output"])[-1]
        return {"skipped": f"failed: {last}"}
    return json.loads(done.stdout.strip().splitlines()[-1])


def bench_growth(cases_n, cases_s) -> list[dict]:
    rows = []
    for n in cases_n:
        for s in cases_s:
            for learner in IOC_LEARNERS:
                result = _child(["growth", str(n), str(s), learner], GROWTH_BUDGET_S)
                result.update(n=n, s=s, learner=learner)
                status = result.get("skipped") or f"learn {result['learn_s']:.2f} s"
                print(f"  growth n={n} s={s} {learner}: {status}", file=sys.stderr, flush=True)
                rows.append(result)
    return rows


# -- training memory -----------------------------------------------------------------------
def long_demonstrations(samples: int, registry) -> list[psmkit.Demonstration]:
    """The 3 therapist demonstrations of the lateral raise, resampled to ``samples`` samples each
    (the same motion sampled densely: linear interpolation of positions and signals)."""
    demos = psmkit.training_set(psmkit.load_dataset("synthetic", exercise="lateral_raise", registry=registry))
    out = []
    for demo in demos:
        t = np.linspace(demo.t[0], demo.t[-1], samples)
        q = np.column_stack([np.interp(t, demo.t, demo.q[:, j]) for j in range(demo.n_joints)])
        signals = {k: np.interp(t, demo.t, v) for k, v in demo.signals.items()}
        out.append(demo.with_(t=t, q=q, signals=signals))
    return out


def training_case(model: str, samples: int, traced: bool) -> dict:
    import resource
    import tracemalloc

    registry = psmkit.load_registry()
    demos = long_demonstrations(samples, registry)
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    if traced:
        tracemalloc.start()
    began = time.perf_counter()
    psmkit.train(demos, model=model, registry=registry)
    wall = time.perf_counter() - began
    out = {"model": model, "samples": samples, "demonstrations": len(demos)}
    if traced:
        out["peak_traced_mib"] = tracemalloc.get_traced_memory()[1] / 2**20
        tracemalloc.stop()
    else:
        out.update(
            wall_s=wall,
            peak_rss_mib=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
            rss_before_train_mib=before,
        )
    return out


def bench_training() -> dict:
    out: dict[str, dict] = {}
    for model in TRAINING_MODELS:
        for samples in TRAINING_SAMPLES:
            timed = _child(["training", model, str(samples), "0"], TRAINING_BUDGET_S)
            traced = _child(["training", model, str(samples), "1"], TRAINING_BUDGET_S)
            entry = {**timed, **{k: v for k, v in traced.items() if k == "peak_traced_mib"}}
            if "skipped" in traced and "skipped" not in timed:
                entry["traced_skipped"] = traced["skipped"]
            out.setdefault(model, {})[str(samples)] = entry
            print(f"  training {model} 3 x {samples}: {entry.get('wall_s', entry.get('skipped'))}", file=sys.stderr, flush=True)
    return out


# -- grading -------------------------------------------------------------------------------------
def bench_grading(exercise: str, registry, count: int = 20) -> dict:
    demos = psmkit.load_dataset("synthetic", exercise=exercise, registry=registry)
    training = psmkit.training_set(demos)
    trained = psmkit.train(training, registry=registry)
    test = [d for d in demos if d.label in ("correct", "erroneous")][:count]
    ratio = registry.create("evaluator", "psm_penalty", progress="phase", mode="ratio", domain="own", aggregation="sum").fit(
        training, trained.model
    )
    out = {"evaluator": trained.evaluator.name, "options": {k: str(v) for k, v in getattr(trained.evaluator, "options", {}).items()},
           "demonstrations": len(test)}
    for key, evaluator in (("default", trained.evaluator), ("ratio", ratio)):
        fresh, cached = [], []
        for demo in test:
            new = demo.with_()
            began = time.perf_counter()
            evaluator.score(new)
            fresh.append(time.perf_counter() - began)
            began = time.perf_counter()
            evaluator.score(new)
            cached.append(time.perf_counter() - began)
        out[f"{key}_new_ms"] = 1e3 * statistics.median(fresh)
        out[f"{key}_cached_ms"] = 1e3 * statistics.median(cached)
    curves = []
    for demo in test:
        new = demo.with_()
        began = time.perf_counter()
        trained.model.space.curves(new)
        curves.append(time.perf_counter() - began)
    out["curves_new_ms"] = 1e3 * statistics.median(curves)
    return out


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


# -- output ----------------------------------------------------------------------------------------
def _f(value, digits: int = 1) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def markdown(results: dict) -> str:
    lines = []
    learners = results.get("learners")
    if learners:
        lines += [
            f"Weight learning, {results['exercise']}, 3 demonstrations, n = 4, s = 6 (median of {results['repeats']}):",
            "",
            "| learner | wall [ms] | CPU [ms] | iterations | inner solves | bare ProxQP sum [ms] (at the iteration cap) | wall / bare |",
            "|---|---|---|---|---|---|---|",
        ]
        for name, e in learners.items():
            capped = f" ({e['bare_unsolved']})" if e.get("bare_unsolved") else ""
            lines.append(
                f"| {name} | {_f(e['wall_ms'])} | {_f(e['cpu_ms'])} | {e['iterations']} | {e['solves']} "
                f"| {_f(e.get('bare_solver_ms'))}{capped} | {_f(e.get('ratio_to_bare'), 2)} |"
            )
        lines.append("")
    inner = results.get("inner")
    if inner:
        lines += [
            "| inner re-solve (demonstration 1, 200 weight vectors) | ms |",
            "|---|---|",
            f"| `solve_inner`, assembly included ({inner['timing_solves_by_proxqp']} timing solves by ProxQP) | {inner['solve_inner_ms']:.3f} |",
            f"| fast path, ProxQP on every timing solve | {inner['proxqp_every_time_ms']:.3f} |",
            f"| bare `proxqp.dense` warm re-solve of the whole QP | {inner['bare_proxqp_ms']:.3f} |",
            f"| ratio `solve_inner` / bare | {inner['ratio']:.2f} |",
            f"| building one demonstration's QP | {inner['qp_build_ms']:.1f} |",
            "",
        ]
    growth = results.get("growth")
    if growth:
        lines += [
            "Weight learning as the problem grows (3 minimum-jerk demonstrations, one process per learner):",
            "",
            "| n | s | P | K | set-up [s] | QP builds [s] | reference [s] (solves) | cutting_plane [s] (iterations) | trajectory_matching [s] (solves) |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        cases: dict[tuple[int, int], dict[str, dict]] = {}
        for row in growth:
            cases.setdefault((row["n"], row["s"]), {})[row["learner"]] = row
        for (n, s), per in cases.items():
            first = next((r for r in per.values() if "skipped" not in r), None)
            cells = []
            for learner, count in (("reference", "solves"), ("cutting_plane", "iterations"), ("trajectory_matching", "solves")):
                r = per.get(learner, {"skipped": "not run"})
                if "skipped" in r:
                    cells.append(f"skipped ({r['skipped']})")
                else:
                    mark = "" if r["converged"] else ", not converged"
                    cells.append(f"{r['learn_s']:.2f} ({r[count]}{mark})")
            if first is None:
                lines.append(f"| {n} | {s} | - | - | - | - | " + " | ".join(cells) + " |")
            else:
                lines.append(
                    f"| {n} | {s} | {first['P']} | {first['K']} | {first['setup_s']:.2f} | {first['qp_builds_s']:.2f} | "
                    + " | ".join(cells) + " |"
                )
        lines.append("")
    training = results.get("training")
    if training:
        lines += [
            "Training on 3 demonstrations of T samples each (`psmkit.train`, default learner and evaluator):",
            "",
            "| model | T | wall [s] | peak RSS [MiB] | peak traced in `train` [MiB] |",
            "|---|---|---|---|---|",
        ]
        for model, per in training.items():
            for samples, e in per.items():
                if "skipped" in e:
                    lines.append(f"| {model} | {samples} | skipped ({e['skipped']}) | | |")
                else:
                    lines.append(
                        f"| {model} | {int(samples):,} | {e['wall_s']:.2f} | {e['peak_rss_mib']:.0f} | {_f(e.get('peak_traced_mib'))} |"
                    )
        lines.append("")
    grading = results.get("grading")
    if grading:
        lines += [
            f"Grading one new demonstration ({grading['evaluator']}, median of {grading['demonstrations']}):",
            "",
            "| evaluator | new demonstration [ms] | curves cached [ms] |",
            "|---|---|---|",
            f"| default | {grading['default_new_ms']:.2f} | {grading['default_cached_ms']:.2f} |",
            f"| published ratio (QP per demonstration) | {grading['ratio_new_ms']:.2f} | {grading['ratio_cached_ms']:.2f} |",
            f"| of which smoothing + expert curves of a new demonstration | {grading['curves_new_ms']:.2f} | |",
            "",
        ]
    return "\n".join(lines)


def _quiet_highs_banner() -> None:
    """HiGHS prints its banner on stdout when the first instance is made: make it with
    stdout sent to stderr, so the tables alone go to stdout."""
    import highspy

    sys.stdout.flush()
    saved = os.dup(1)
    try:
        os.dup2(2, 1)
        highspy.Highs()
    finally:
        os.dup2(saved, 1)
        os.close(saved)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--exercise", default="lateral_raise")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--only", default=",".join(SECTIONS), help="comma-separated sections: " + ", ".join(SECTIONS))
    parser.add_argument("--n", type=int, nargs="*", default=list(GROWTH_N), help="growth: joint counts")
    parser.add_argument("--s", type=int, nargs="*", default=list(GROWTH_S), help="growth: cut-point counts")
    parser.add_argument("--json", type=Path, help="write every figure to this JSON file")
    parser.add_argument("--markdown", action="store_true", help="print the docs tables")
    parser.add_argument("--write-docs", action="store_true", help="write the tables measured into their blocks in docs/")
    parser.add_argument("--reproduction", action="store_true", help="also reproduce held-out demonstrations (printed)")
    parser.add_argument("--child", nargs="+", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    warnings.simplefilter("ignore")
    if args.child:
        kind, *rest = args.child
        if kind == "growth":
            result = growth_case(int(rest[0]), int(rest[1]), rest[2])
        else:
            result = training_case(rest[0], int(rest[1]), rest[2] == "1")
        print(json.dumps(result))
        return 0
    sections = [s.strip() for s in args.only.split(",") if s.strip()]
    unknown = sorted(set(sections) - set(SECTIONS))
    if unknown:
        parser.error(f"unknown sections {unknown}; choose from {SECTIONS}")
    _quiet_highs_banner()
    registry = psmkit.load_registry()
    results: dict = {
        "exercise": args.exercise,
        "repeats": args.repeats,
        "growth_budget_s": GROWTH_BUDGET_S,
        "bare_max_iter": BARE_MAX_ITER,
        "machine": {"cpus": os.cpu_count(), "load_average_at_start": list(os.getloadavg())},
    }
    if "learners" in sections:
        results["learners"] = bench_learners(args.exercise, args.repeats, registry)
    if "inner" in sections:
        results["inner"] = bench_inner(args.exercise, registry)
    if "growth" in sections:
        results["growth"] = bench_growth(args.n, args.s)
    if "training" in sections:
        results["training"] = bench_training()
    if "grading" in sections:
        results["grading"] = bench_grading(args.exercise, registry)
    results["machine"]["load_average_at_end"] = list(os.getloadavg())
    if args.reproduction:
        bench_reproduction(registry)
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))
    print(markdown(results) if args.markdown else json.dumps(results, indent=1))
    if args.write_docs:
        write_docs(results)
    return 0


#: The page of each section's generated block (benchmarks/docs_blocks.py).
DOCS_PAGES = {
    "learners": "docs/evaluation.md",
    "inner": "docs/evaluation.md",
    "grading": "docs/evaluation.md",
    "growth": "docs/psm.md",
    "training": "docs/psm.md",
}


def write_docs(results: dict) -> None:
    """Write each measured section's table into its generated block of the docs."""
    from docs_blocks import write_block

    for section in SECTIONS:
        if results.get(section):
            single = {key: value for key, value in results.items() if key not in SECTIONS or key == section}
            lines = markdown(single).splitlines()
            table = "\n".join(lines[next(i for i, line in enumerate(lines) if line.startswith("|")) :])  # the page has the prose
            changed = write_block(DOCS_PAGES[section], "benchmarks/bench_learning.py", section, table)
            print(f"{DOCS_PAGES[section]}: {section} {'updated' if changed else 'unchanged'}", file=sys.stderr)


if __name__ == "__main__":
    sys.exit(main())
