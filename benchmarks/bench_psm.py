"""Benchmark of the PSM's QP, controller and rollout (issue 3). A script, not a test.

Run from the repository root::

    python benchmarks/bench_psm.py               # n in {4, 7, 14, 30}, s in {6, 12, 20}
    python benchmarks/bench_psm.py --n 4 --s 6   # one case
    python benchmarks/bench_psm.py --n 4 --s 6 --json psm.json   # and the figures as JSON

For every case (n joints, s cut points, cubic lateral polynomials, the five
Table I families with expert desired values and normalised weights) it
reports, all measured in the same run on the same matrices:

- QP size: variables P, equality rows and inequality rows (structural set:
  C2 continuity, start and goal state, ``xdot^2 >= eps`` on 40 points per segment);
- build: characteristic maps, structural rows and the CVXPY problem (median);
- first solve: the first ``WeightedQP.solve`` (CVXPY compiles the problem);
- plan: ``PhaseSpaceModel.plan`` end to end (build, solve, verification on a finer grid);
- re-solve: a solve after changing the weight Parameter (median; stages stop
  repeating after 4 s, so large cases have medians of fewer calls);
- bare ProxQP: ``proxsuite.proxqp.sparse`` and ``dense`` set up and solved
  from the same H, g, A, b, C, l, u (median), and the ratio of psmkit's
  re-solve to the faster of the two; the objectives are checked to agree;
- controller: time per call of ``PSMController(q, qd)`` along a rollout, and of
  its NumPy reference ``ReferencePSMController`` on the same states;
- rollout: a 3 s motion at 1 kHz (3001 steps) with :func:`psmkit_plugins.psm.rollout`.

``--json PATH`` writes every figure of every case to PATH under stable keys:
``{"cases": [{"n", "s", "plan_ms", "resolve_ms", "bare_sparse_ms", "bare_dense_ms",
"resolve_over_bare", "controller_call_us", "reference_controller_call_us",
"rollout_3s_ms", ...}]}`` (times in the unit their key names; a skipped case
holds ``skipped`` and its reason).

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
import subprocess
import sys
import time
import warnings
from collections.abc import Callable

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


def bare_matrices(terms, constraints, n_params: int, weights: np.ndarray, rho: float):
    """The psmkit QP as ``min 1/2 p^T H p + g^T p, A p = b, l <= C p <= u`` (proxsuite's form)."""
    import scipy.sparse as sp

    H = rho * sp.identity(n_params, format="csc")
    g = np.zeros(n_params)
    for w, (L, r) in zip(weights, terms):
        L = sp.csr_matrix(L)
        H = H + w * (L.T @ L)
        g -= 2.0 * w * (L.T @ r)
    A_rows, b, C_rows, lower, upper = [], [], [], [], []
    for block in constraints:
        equal = block.lower == block.upper
        A_rows.append(block.A[equal])
        b.append(block.lower[equal])
        C_rows.append(block.A[~equal])
        lower.append(block.lower[~equal])
        upper.append(block.upper[~equal])
    return (
        sp.csc_matrix(2.0 * H),
        g,
        sp.csc_matrix(np.vstack(A_rows)),
        np.concatenate(b),
        sp.csc_matrix(np.vstack(C_rows)),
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


def run_case(n: int, s: int, repeats: int) -> dict:
    """Measure one case in this process (see the module docstring)."""
    import psmkit
    from psmkit.convex import WeightedQP
    from psmkit_plugins.psm import PSMController, ReferencePSMController, rollout

    warnings.filterwarnings("ignore", message="Objective contains too many subexpressions")
    began = time.perf_counter()
    demos = make_demonstrations(n)
    trained = psmkit.train(demos, model="psm", learner=None, evaluator=None, n_cut_points=s)
    model = trained.model
    out: dict = {"n": n, "s": s, "bases": len(model.bases), "train_s": time.perf_counter() - began}
    demo = demos[0]
    start, goal, rest = demo.q_smooth[0], demo.q_smooth[-1], np.zeros(n)

    def build():
        bound = model.bind(start, rest, float(model.space.transform.phase(goal)))
        terms, index = model.terms(bound)
        grid = model.phase_grid(bound, model.options["positivity_points"])
        structural = model.structural_constraints(bound, start, rest, goal, rest, grid)
        return terms, index, structural, WeightedQP(terms, [structural], model.space.n_params, "proxqp")

    out["build_s"], (terms, index, structural, qp) = median_time(build, repeats)
    equal = structural.lower == structural.upper
    out.update(variables=model.space.n_params, equalities=int(equal.sum()), inequalities=int((~equal).sum()))
    weights = model.weights[index]
    first = []
    for _ in range(max(1, repeats // 2)):
        fresh = build()[3]
        solve_began = time.perf_counter()
        fresh.solve(weights)
        first.append(time.perf_counter() - solve_began)
        if out["build_s"] + sum(first) > STAGE_BUDGET_S:
            break
    out["first_solve_s"] = float(np.median(first))
    qp.solve(weights)
    rng = np.random.default_rng(1)
    variants = iter([weights * rng.uniform(0.5, 2.0, weights.size) for _ in range(repeats)])
    resolve_weights = []

    def resolve():
        w = next(variants)
        resolve_weights.append(w)
        return qp.solve(w)

    out["resolve_s"], solution = median_time(resolve, repeats)
    matrices = bare_matrices(terms, [structural], model.space.n_params, resolve_weights[-1], qp.rho)
    out["bare_sparse_s"], x_sparse = median_time(lambda: bare_proxqp(matrices, "sparse"), repeats)
    dense_bytes = 8 * (model.space.n_params + structural.A.shape[0]) ** 2
    if dense_bytes <= DENSE_MEMORY_LIMIT:
        out["bare_dense_s"], x_dense = median_time(lambda: bare_proxqp(matrices, "dense"), repeats)
    else:
        out["bare_dense_s"], x_dense = None, None
        out["dense_skipped"] = f"dense KKT would need {dense_bytes / 2**30:.1f} GiB"
    objective = float(resolve_weights[-1] @ qp.basis_values(x_sparse))
    out["objective_gap"] = abs(objective - solution.objective) / abs(solution.objective)
    best_bare = min(t for t in (out["bare_sparse_s"], out["bare_dense_s"]) if t is not None)
    out["ratio"] = out["resolve_s"] / best_bare
    del x_dense

    out["plan_s"], plan = median_time(lambda: model.plan(start, goal), max(1, repeats // 2))
    out["planned_duration_s"] = plan.duration
    stiffness, damping = model.options["stiffness"], model.options["damping"]
    controller = PSMController(plan, stiffness, damping, goal)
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
    out["rollout_3s_s"], _ = median_time(
        lambda: rollout(PSMController(plan, stiffness, damping, goal), start, rest, 1000.0, max_time=3.0, settle_tolerance=0.0),
        max(1, repeats // 2),
    )
    out["case_s"] = time.perf_counter() - began
    return out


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


def fmt_ms(seconds: float | None) -> str:
    return "-" if seconds is None else f"{1e3 * seconds:.2f}"


def print_table(results: list[dict]) -> None:
    header = (
        "| n | s | P | eq | ineq | bases | build ms | first solve ms | re-solve ms | bare sparse ms "
        "| bare dense ms | re-solve / bare | objective gap | plan ms | controller us/call "
        "| rollout 3 s @ 1 kHz ms |"
    )
    print(header)
    print("|" + "---|" * (header.count("|") - 1))
    for r in results:
        if "skipped" in r:
            print(f"| {r['n']} | {r['s']} | skipped: {r['skipped']} |")
            continue
        print(
            f"| {r['n']} | {r['s']} | {r['variables']} | {r['equalities']} | {r['inequalities']} | {r['bases']} "
            f"| {fmt_ms(r['build_s'])} | {fmt_ms(r['first_solve_s'])} | {fmt_ms(r['resolve_s'])} "
            f"| {fmt_ms(r['bare_sparse_s'])} | {fmt_ms(r['bare_dense_s'])} | {r['ratio']:.1f} "
            f"| {r['objective_gap']:.1e} | {fmt_ms(r['plan_s'])} | {r['controller_call_us']:.1f} "
            f"| {fmt_ms(r['rollout_3s_s'])} |"
        )
    for r in results:
        if "dense_skipped" in r:
            print(f"n={r['n']}, s={r['s']}: bare dense solve skipped ({r['dense_skipped']})")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, nargs="*", default=list(CASES_N), help="joint counts")
    parser.add_argument("--s", type=int, nargs="*", default=list(CASES_S), help="cut-point counts")
    parser.add_argument("--repeats", type=int, default=0, help="timed repeats per stage (default: by size)")
    parser.add_argument("--json", metavar="PATH", help="write every figure of every case to PATH (stable keys)")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(run_case(args.n[0], args.s[0], args.repeats)))
        return
    results = []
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
        with open(args.json, "w") as handle:
            json.dump({"cases": [stable_figures(r) for r in results]}, handle, indent=1)


#: Seconds in a case's result -> the key (in ms) it is written under by --json.
_MILLISECONDS = {
    "build_s": "build_ms", "first_solve_s": "first_solve_ms", "resolve_s": "resolve_ms",
    "bare_sparse_s": "bare_sparse_ms", "bare_dense_s": "bare_dense_ms", "plan_s": "plan_ms",
    "rollout_3s_s": "rollout_3s_ms", "train_s": "train_ms", "case_s": "case_ms",
}


def stable_figures(result: dict) -> dict:
    """One case's figures under the keys ``--json`` promises (times in ms or us, as named)."""
    out = {}
    for key, value in result.items():
        if key in _MILLISECONDS:
            out[_MILLISECONDS[key]] = None if value is None else 1e3 * value
        elif key == "ratio":
            out["resolve_over_bare"] = value
        elif key == "planned_duration_s":
            out["planned_duration_s"] = value
        else:
            out[key] = value
    return out


if __name__ == "__main__":
    main()
