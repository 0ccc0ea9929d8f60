"""Benchmark of the PSM's QP, controller and rollout (issue 3). A script, not a test.

Run from the repository root::

    python benchmarks/bench_psm.py               # n in {4, 7, 14, 30}, s in {6, 12, 20}
    python benchmarks/bench_psm.py --n 4 --s 6   # one case
    python benchmarks/bench_psm.py --json out.json --write-docs

For every case (n joints, s cut points, cubic lateral polynomials, the five
Table I families with expert desired values and normalised weights) it
reports, all measured in the same run on the same matrices:

- QP size: variables P, equality rows and inequality rows (structural set:
  C2 continuity, start and goal state, ``xdot^2 >= eps`` on 40 points per segment);
- build: the plan QP's inputs for one start and goal, the stacked cost terms
  (:func:`psmkit_plugins.psm.planqp.stacked_terms`) and the structural rows (median);
- plan: ``PhaseSpaceModel.plan`` end to end (build, solve, verification on a
  finer grid), on the fast path (``solver="proxqp"``) and on the CVXPY
  reference (``solver="proxqp_cvxpy"``);
- re-solve: the plan's QP, built once as a
  :class:`~psmkit_plugins.psm.fastqp.FastQP`, solved again after new weights
  (median; the figure the CVXPY re-solve was compared on);
- QP solve: the plan's QP built from those inputs and solved, what ``plan``
  does per refinement round (block split, factorisations, solve; median);
- bare ProxQP: ``proxsuite.proxqp.sparse`` and ``dense`` set up and solved
  from the same H, g, A, b, C, l, u (median), and the ratios of the re-solve
  and of the QP solve to the faster of the two; the objectives are checked to agree;
- CVXPY: the build of the :class:`~psmkit.convex.WeightedQP`, its first solve
  (CVXPY compiles the problem) and a re-solve with new weights, with its ratio to bare;
- controller: time per call of ``PSMController(q, qd)`` along a rollout, and of
  its NumPy reference ``ReferencePSMController`` on the same states;
- rollout: a 3 s motion at 1 kHz (3001 steps) with :func:`psmkit_plugins.psm.rollout`.

Times are in ms in the output (``--json PATH`` writes every figure of every
case under the keys of :data:`KEYS`); ``--write-docs`` writes the plan-timing
and controller tables into the ``plan`` and ``controller`` blocks of
``docs/psm.md`` (see ``docs_blocks.py``).

Each case runs in its own process. A case that takes more than 60 s is
stopped and reported as skipped, with that reason; a case whose dense QP would
not fit in memory skips the dense solve and says so.

The demonstrations are made here: three 3 s minimum-jerk motions of n
joints along a random direction (1.5 rad in joint space) with a half-sine
sideways excursion (0.15 rad), small repetition-to-repetition changes and
2 mrad of noise, sampled at 300 Hz.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np

CASES_N = (4, 7, 14, 30)
CASES_S = (6, 12, 20)
#: Wall-clock budget of one case [s] before it is stopped and skipped.
CASE_BUDGET_S = 60.0
#: Largest dense KKT matrix [bytes] the dense bare ProxQP solve may allocate.
DENSE_MEMORY_LIMIT = 4 * 2**30


def make_demonstrations(n: int, seed: int = 0, duration: float = 3.0, rate: float = 300.0):
    """Three minimum-jerk demonstrations of n joints (see the module docstring)."""
    import psmkit

    rng = np.random.default_rng(seed)
    names = tuple(f"joint_{i + 1}" for i in range(n))
    start = rng.uniform(-0.5, 0.5, n)
    direction = rng.normal(size=n)
    direction *= 1.5 / np.linalg.norm(direction)
    side = rng.normal(size=n)
    side -= (side @ direction) / (direction @ direction) * direction
    side *= 0.15 / np.linalg.norm(side)
    demos = []
    for k in range(3):
        t = np.arange(0.0, duration * (1.0 + 0.03 * k), 1.0 / rate)
        tau = t / t[-1]
        progress = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
        q = (
            start
            + 0.01 * k
            + np.outer(progress, direction * (1.0 + 0.02 * k))
            + np.outer(np.sin(np.pi * progress), side)
            + rng.normal(0.0, 0.002, (t.size, n))
        )
        demos.append(psmkit.Demonstration(t=t, q=q, joint_names=names, label="therapist", name=f"minjerk_{k + 1}"))
    return demos


#: Time [s] after which a stage stops repeating (the median is then over fewer calls).
STAGE_BUDGET_S = 4.0


def median_time(function: Callable[[], object], repeats: int) -> tuple[float, object]:
    """Median wall time [s] of ``function()`` over up to ``repeats`` calls, and the last result.

    Calls stop early once they have taken :data:`STAGE_BUDGET_S` together (at least one runs).
    """
    times, result = [], None
    for _ in range(repeats):
        began = time.perf_counter()
        result = function()
        times.append(time.perf_counter() - began)
        if sum(times) > STAGE_BUDGET_S:
            break
    return float(np.median(times)), result


def bare_matrices(stacked, constraints, n_params: int, weights: np.ndarray, rho: float):
    """The psmkit QP as ``min 1/2 p^T H p + g^T p, A p = b, l <= C p <= u`` (proxsuite's form)."""
    import scipy.sparse as sp

    M = sp.csr_matrix(stacked.M)
    w = weights[stacked.row_basis]
    H = rho * sp.identity(n_params, format="csc") + M.T @ sp.diags(w) @ M
    g = -2.0 * (M.T @ (w * stacked.r))
    A_rows, b, C_rows, lower, upper = [], [], [], [], []
    for block in constraints:
        A = sp.csr_matrix(block.A)
        equal = block.lower == block.upper
        A_rows.append(A[np.flatnonzero(equal)])
        b.append(block.lower[equal])
        C_rows.append(A[np.flatnonzero(~equal)])
        lower.append(block.lower[~equal])
        upper.append(block.upper[~equal])
    return (
        sp.csc_matrix(2.0 * H),
        g,
        sp.csc_matrix(sp.vstack(A_rows)),
        np.concatenate(b),
        sp.csc_matrix(sp.vstack(C_rows)),
        np.concatenate(lower),
        np.concatenate(upper),
    )


def bare_proxqp(matrices, backend: str):
    """Set up and solve with proxsuite directly; returns the solution vector."""
    import proxsuite

    H, g, A, b, C, lower, upper = matrices
    if backend == "dense":
        H, A, C = H.toarray(), A.toarray(), C.toarray()
    module = proxsuite.proxqp.dense if backend == "dense" else proxsuite.proxqp.sparse
    solver = module.QP(H.shape[0], A.shape[0], C.shape[0])
    solver.init(H, g, A, b, C, lower, upper)
    solver.settings.eps_abs = 1e-9
    solver.settings.eps_rel = 0.0
    solver.settings.max_iter = 100000
    solver.settings.eps_primal_inf = 1e-10
    solver.settings.eps_dual_inf = 1e-10
    solver.solve()
    if solver.results.info.status.name != "PROXQP_SOLVED":
        raise RuntimeError(f"bare proxqp ({backend}) ended with {solver.results.info.status.name}")
    return np.array(solver.results.x)


#: The figures of a case, each a key of its JSON record (times in ms).
KEYS = {
    "n": "joints", "s": "cut points", "variables": "P", "equalities": "equality rows",
    "inequalities": "inequality rows", "bases": "model-side bases K", "train_ms": "psmkit.train",
    "build_ms": "stacked terms + structural rows for one context",
    "resolve_ms": "FastQP re-solve with new weights (built once)",
    "qp_solve_ms": "FastQP built from the build's terms and rows and solved (per plan round)",
    "bare_sparse_ms": "proxsuite sparse set-up + solve", "bare_dense_ms": "proxsuite dense set-up + solve",
    "resolve_over_bare": "resolve_ms / the faster bare solve",
    "qp_solve_over_bare": "qp_solve_ms / the faster bare solve", "objective_gap": "FastQP against bare sparse, relative",
    "plan_ms": "PhaseSpaceModel.plan, fast path", "plan_reference_ms": "PhaseSpaceModel.plan, solver=proxqp_cvxpy",
    "plan_objective_gap": "plan objective, fast against reference, relative",
    "plan_parameter_gap": "plan parameters, fast against reference, max abs",
    "cvxpy_build_ms": "WeightedQP build", "cvxpy_first_solve_ms": "WeightedQP first solve (compile)",
    "cvxpy_resolve_ms": "WeightedQP re-solve, new weights", "cvxpy_resolve_over_bare": "cvxpy_resolve_ms / the faster bare solve",
    "controller_path": "PSMController's evaluation: plain floats, or vectorised (NumPy) from VECTOR_JOINTS joints",
    "controller_call_us": "PSMController call",
    "reference_controller_call_us": "ReferencePSMController call (the NumPy reference)", "rollout_3s_ms": "3 s rollout at 1 kHz", "case_ms": "the whole case",
}


def run_case(n: int, s: int, repeats: int) -> dict:
    """Measure one case in this process (see the module docstring)."""
    import scipy.sparse as sp

    import psmkit
    from psmkit.convex import WeightedQP
    from psmkit_plugins.psm import PSMController, ReferencePSMController, rollout
    from psmkit_plugins.psm.fastqp import FastQP
    from psmkit_plugins.psm.planqp import stacked_terms

    warnings.filterwarnings("ignore", message="Objective contains too many subexpressions")
    ms = 1e3
    began = time.perf_counter()
    demos = make_demonstrations(n)
    trained = psmkit.train(demos, model="psm", learner=None, evaluator=None, n_cut_points=s)
    model = trained.model
    out: dict = {"n": n, "s": s, "bases": len(model.bases), "train_ms": ms * (time.perf_counter() - began)}
    demo = demos[0]
    start, goal, rest = demo.q_smooth[0], demo.q_smooth[-1], np.zeros(n)
    P = model.space.n_params
    bound = model.bind(start, rest, float(model.space.transform.phase(goal)))
    if model.options["map_timing_targets"]:
        bound = bound.with_reference_range(*model.reference_phase_range)

    def build():
        # what plan() builds per context (sparse rows beyond FastQP's DENSE_LIMIT, as plan does)
        stacked = stacked_terms(model, bound)
        grid = model.phase_grid(bound, model.options["positivity_points"])
        structural = model.structural_constraints(bound, start, rest, goal, rest, grid, sparse=sp.issparse(stacked.M))
        return stacked, structural

    build_s, (stacked, structural) = median_time(build, repeats)
    out["build_ms"] = ms * build_s
    equal = structural.lower == structural.upper
    out.update(variables=P, equalities=int(equal.sum()), inequalities=int((~equal).sum()))
    weights = model.weights[stacked.index]
    rho = stacked.regularisation()

    def fast_solve(w):
        one = stacked.weighted(w)  # plan() folds its weights in once
        qp = FastQP([], [structural], P, stacked=(one.M, one.r, one.row_basis, 1), rho=rho)
        return qp.solve(np.ones(1))

    rng = np.random.default_rng(1)
    variants = [weights * rng.uniform(0.5, 2.0, weights.size) for _ in range(repeats)]
    last = variants[-1]
    qp_solve_s, solution = median_time(lambda: fast_solve(last), repeats)
    out["qp_solve_ms"] = ms * qp_solve_s
    unweighted = FastQP([], [structural], P, stacked=(stacked.M, stacked.r, stacked.row_basis, stacked.n_bases))
    unweighted.solve(weights)
    cycle = iter(variants * 2)
    out["resolve_ms"] = ms * median_time(lambda: unweighted.solve(next(cycle)), repeats)[0]
    matrices = bare_matrices(stacked, [structural], P, last, rho)
    bare_sparse, x_sparse = median_time(lambda: bare_proxqp(matrices, "sparse"), repeats)
    out["bare_sparse_ms"] = ms * bare_sparse
    dense_bytes = 8 * (P + structural.A.shape[0]) ** 2
    if dense_bytes <= DENSE_MEMORY_LIMIT:
        out["bare_dense_ms"] = ms * median_time(lambda: bare_proxqp(matrices, "dense"), repeats)[0]
    else:
        out["bare_dense_ms"] = None
        out["dense_skipped"] = f"dense KKT would need {dense_bytes / 2**30:.1f} GiB"
    residual = stacked.M @ x_sparse - stacked.r
    bare_objective = float(np.bincount(stacked.row_basis, residual**2, minlength=stacked.n_bases) @ last)
    out["objective_gap"] = abs(bare_objective - solution.objective) / abs(solution.objective)
    best_bare = min(t for t in (out["bare_sparse_ms"], out["bare_dense_ms"]) if t is not None)
    out["resolve_over_bare"] = out["resolve_ms"] / best_bare
    out["qp_solve_over_bare"] = out["qp_solve_ms"] / best_bare

    # the CVXPY reference of the same QP
    terms = stacked.split()
    dense_structural = _dense(structural) if sp.issparse(structural.A) else structural
    cvxpy_build_s, qp = median_time(lambda: WeightedQP(terms, [dense_structural], P, "proxqp"), max(1, repeats // 2))
    out["cvxpy_build_ms"] = ms * cvxpy_build_s
    solve_began = time.perf_counter()
    qp.solve(weights)
    out["cvxpy_first_solve_ms"] = ms * (time.perf_counter() - solve_began)
    cycle = iter(variants * 2)
    out["cvxpy_resolve_ms"] = ms * median_time(lambda: qp.solve(next(cycle)), repeats)[0]
    out["cvxpy_resolve_over_bare"] = out["cvxpy_resolve_ms"] / best_bare

    plan_s, plan = median_time(lambda: model.plan(start, goal), repeats)
    out["plan_ms"] = ms * plan_s
    model.options["solver"] = "proxqp_cvxpy"
    reference_s, reference = median_time(lambda: model.plan(start, goal), max(1, repeats // 2))
    model.options["solver"] = "proxqp"
    out["plan_reference_ms"] = ms * reference_s
    out["plan_objective_gap"] = abs(plan.info["objective"] - reference.info["objective"]) / abs(reference.info["objective"])
    out["plan_parameter_gap"] = float(np.abs(plan.p - reference.p).max())
    out["planned_duration_s"] = plan.duration

    stiffness, damping = model.options["stiffness"], model.options["damping"]
    controller = PSMController(plan, stiffness, damping, goal)
    out["controller_path"] = "vectorised" if controller.vectorised else "floats"
    _, qs, qds, _, _ = rollout(controller, start, rest, 1000.0, max_time=3.0, settle_tolerance=0.0)
    states = list(zip(qs[::3], qds[::3]))

    def evaluate_all():
        evaluating = PSMController(plan, stiffness, damping, goal)
        for q, qd in states:
            evaluating(q, qd)

    per_pass, _ = median_time(evaluate_all, repeats)
    out["controller_call_us"] = 1e6 * per_pass / len(states)

    def evaluate_reference():
        evaluating = ReferencePSMController(plan, stiffness, damping, goal)
        for q, qd in states:
            evaluating(q, qd)

    per_pass, _ = median_time(evaluate_reference, max(1, repeats // 2))
    out["reference_controller_call_us"] = 1e6 * per_pass / len(states)
    out["rollout_3s_ms"] = ms * median_time(
        lambda: rollout(PSMController(plan, stiffness, damping, goal), start, rest, 1000.0, max_time=3.0, settle_tolerance=0.0),
        max(1, repeats // 2),
    )[0]
    out["case_ms"] = ms * (time.perf_counter() - began)
    return out


def _dense(block):
    from dataclasses import replace

    return replace(block, A=block.A.toarray())


def run_in_child(n: int, s: int, repeats: int) -> dict:
    command = [sys.executable, __file__, "--child", "--n", str(n), "--s", str(s), "--repeats", str(repeats)]
    try:
        done = subprocess.run(command, capture_output=True, text=True, timeout=CASE_BUDGET_S)
    except subprocess.TimeoutExpired:
        return {"n": n, "s": s, "skipped": f"stopped after {CASE_BUDGET_S:.0f} s (the per-case budget)"}
    if done.returncode != 0:
        last = (done.stderr.strip().splitlines() or ["no output"])[-1]
        return {"n": n, "s": s, "skipped": f"failed: {last}"}
    return json.loads(done.stdout.strip().splitlines()[-1])


def fmt_ms(value: float | None) -> str:
    return "-" if value is None else f"{value:.2f}"


#: Columns of the plan-timing table: (header, key, format); the controller has its own table.
PLAN_COLUMNS = (
    ("n", "n", "{}"), ("s", "s", "{}"), ("P", "variables", "{}"), ("eq", "equalities", "{}"),
    ("ineq", "inequalities", "{}"), ("bases", "bases", "{}"), ("build ms", "build_ms", None),
    ("re-solve ms", "resolve_ms", None), ("QP solve ms", "qp_solve_ms", None), ("bare sparse ms", "bare_sparse_ms", None),
    ("bare dense ms", "bare_dense_ms", None), ("re-solve / bare", "resolve_over_bare", "{:.2f}"),
    ("QP solve / bare", "qp_solve_over_bare", "{:.2f}"),
    ("objective gap", "objective_gap", "{:.1e}"), ("plan ms", "plan_ms", None),
    ("plan, CVXPY ms", "plan_reference_ms", None), ("CVXPY re-solve ms", "cvxpy_resolve_ms", None),
    ("CVXPY re-solve / bare", "cvxpy_resolve_over_bare", "{:.1f}"), ("plan gap", "plan_objective_gap", "{:.1e}"),
)


def plan_table(results: list[dict]) -> str:
    """The plan-timing table (markdown) of the measured cases."""
    header = "| " + " | ".join(h for h, _, _ in PLAN_COLUMNS) + " |"
    lines = [header, "|" + "---|" * len(PLAN_COLUMNS)]
    for r in results:
        if "skipped" in r:
            lines.append(f"| {r['n']} | {r['s']} | skipped: {r['skipped']} |")
            continue
        cells = [fmt_ms(r[key]) if form is None else form.format(r[key]) for _, key, form in PLAN_COLUMNS]
        lines.append("| " + " | ".join(cells) + " |")
    for r in results:
        if "dense_skipped" in r:
            lines.append("")
            lines.append(f"n={r['n']}, s={r['s']}: bare dense solve skipped ({r['dense_skipped']})")
    return "\n".join(lines)


def controller_table(results: list[dict]) -> str:
    """The controller-timing table (markdown): wall time per call and per 3 s rollout."""
    lines = [
        "| n | s | path | controller us/call | NumPy reference us/call | 3 s rollout at 1 kHz ms |",
        "|---|---|---|---|---|---|",
    ]
    for r in results:
        if "skipped" not in r:
            lines.append(
                f"| {r['n']} | {r['s']} | {r['controller_path']} | {r['controller_call_us']:.1f} "
                f"| {r['reference_controller_call_us']:.1f} | {r['rollout_3s_ms']:.1f} |"
            )
    return "\n".join(lines)


def print_table(results: list[dict]) -> None:
    print(plan_table(results))
    print()
    print(controller_table(results))


#: The docs page and its blocks the tables are written into (benchmarks/docs_blocks.py).
DOCS_PAGE, DOCS_BLOCKS = "docs/psm.md", {"plan": plan_table, "controller": controller_table}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, nargs="*", default=list(CASES_N), help="joint counts")
    parser.add_argument("--s", type=int, nargs="*", default=list(CASES_S), help="cut-point counts")
    parser.add_argument("--repeats", type=int, default=0, help="timed repeats per stage (default: by size)")
    parser.add_argument("--json", type=Path, help="write every figure of every case to this JSON file")
    parser.add_argument("--write-docs", action="store_true", help="write the plan-timing table into docs/psm.md")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(run_case(args.n[0], args.s[0], args.repeats)))
        return
    results = []
    load = list(os.getloadavg())
    for n in args.n:
        for s in args.s:
            size = (s - 1) * (1 + 4 * (n - 1))
            repeats = args.repeats or (7 if size < 600 else 3)
            began = time.perf_counter()
            result = run_in_child(n, s, repeats)
            status = result.get("skipped", f"{time.perf_counter() - began:.1f} s")
            print(f"n={n:2d} s={s:2d}: {status}", file=sys.stderr, flush=True)
            results.append(result)
    print_table(results)
    if args.json:
        record = {
            "keys": KEYS,
            "machine": {"cpus": os.cpu_count(), "load_average_at_start": load, "load_average_at_end": list(os.getloadavg())},
            "cases": results,
        }
        args.json.write_text(json.dumps(record, indent=1))
    if args.write_docs:
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        from docs_blocks import write_block

        for block, table in DOCS_BLOCKS.items():
            changed = write_block(DOCS_PAGE, "benchmarks/bench_psm.py", block, table(results))
            print(f"{DOCS_PAGE}: {block} {'updated' if changed else 'unchanged'}", file=sys.stderr)


if __name__ == "__main__":
    main()
