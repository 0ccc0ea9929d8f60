"""Reproduce a person's correct repetitions from 3 of them: the PSM beside the baselines.

    python benchmarks/real_sample_reproduction.py SAMPLE_ROOT [--movements m07 m08]
        [--subjects 1 2] [--methods GLOB ...] [--jobs 2] [--json out.json] [--write-docs]
    python benchmarks/real_sample_reproduction.py SAMPLE_ROOT --across [--write-docs]
    python benchmarks/real_sample_reproduction.py --builtin

A script, not a test. Protocol (UI-PRMD segmented recordings, every person as
therapist, every movement): for each person, train on their first 3 kept
correct repetitions by episode number and reproduce each of their other kept
correct repetitions from the recording's first smoothed pose to its last
(``q_smooth[0]`` to ``q_smooth[-1]``, at rest at both ends). Per reproduction:

- ``rmse``: :func:`psmkit.metrics.rmse_normalised` against ``q_smooth`` (both
  without their settling tail, 100 points in normalised time) [rad];
- ``dtw``: :func:`psmkit.metrics.dtw_distance` (paths, no timing) [rad];
- ``dur``: duration ratio, reproduction / recording, each up to
  :func:`psmkit.metrics.settled_end`;
- ``final``: the largest joint error at the end against the goal [rad];
- a failure: an exception (a refused training set, an infeasible plan), a plan
  over ``MAX_PLAN_FACTOR`` times the training recordings' mean duration, or a
  rollout that did not settle at the goal.

Methods: ``psm:<learner>`` for the five learners with Table I's expert desired
values (the default learner marked), ``psm:<learner>:paper`` with the published zero / neutral-pose desired
values, ``psm:<default> (unanchored path)`` the default without ``anchor_path``
(every plan along the training mean path), ``psm:consistency (phase timing)``
psmkit 0.1's timing targets and path (mean ``xdot^2(x)`` at equal phase, no end
blend, no anchors); psmkit's ``dmp`` and
``gmm``; two references outside psmkit's models: ``mp_dmp``
(movement_primitives' ``DMP`` with its defaults, imitated on each training
repetition, weights averaged, run over the mean training duration) and
``mean`` (the 3 training repetitions without their settling tails averaged in
normalised time, moved onto the new start and goal by the linear blend
``m(s) + (1 - s)(q_I - m(0)) + s (q_F - m(1))``, played over the mean duration).

``--across``: across people instead. Each person in turn is the therapist (their first 3
kept correct repetitions), and the model reproduces every kept correct repetition of
every *other* person, from its own start to its own goal; methods: the default PSM, the
same without ``anchor_path``, ``dmp``, ``gmm`` and the two references.

``--write-docs`` writes the per-movement and per-person tables into
``docs/psm.md`` (with ``--across``, its ``across-movements`` and ``across-people`` blocks). ``--builtin`` runs the same protocol on the built-in set
(train on the therapist, reproduce every correct execution of every person).
"""

from __future__ import annotations

import argparse
import fnmatch
import json
import logging
import sys
import time
import warnings
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path

import numpy as np

import psmkit
from psmkit.api import DEFAULTS
from psmkit.metrics import dtw_distance, resample_normalised, rmse_normalised, settled_end

LEARNERS = ("trajectory_matching", "consistency", "uniform", "reference", "cutting_plane")
#: The desired values of the five Table I families: the expert's, or the published ones.
OBJECTIVES = {
    "table1": [
        {"name": n, "desired": "expert"} for n in ("effort", "kinetic_energy", "discomfort", "direction", "curvature")
    ],
    "paper": [
        {"name": "effort", "desired": "zero"},
        {"name": "kinetic_energy", "desired": "zero"},
        {"name": "discomfort", "desired": [0.0, 0.0, 0.0, float(np.pi / 2)]},
        {"name": "direction", "desired": "zero"},
        {"name": "curvature", "desired": "zero"},
    ],
}
MOVEMENTS = ("m07", "m08", "m09", "m10")
EXERCISES = ("shoulder_press", "lateral_raise", "forward_raise", "scaption")
#: The reference columns of the ratios.
REFERENCES = ("mp_dmp", "mean")
#: A plan longer than this multiple of the recording's duration is a failure (not rolled out:
#: the published desired values plan motions of several minutes).
MAX_PLAN_FACTOR = 5.0

Reproducer = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]


class ReproductionFailure(Exception):
    """A reproduction that did not reach its goal (the reason in the message)."""


# -- the methods ------------------------------------------------------------------------
def psm_method(learner: str, objectives: str, **model_options) -> Callable:
    """A psm row: the learner's weights, the objectives preset, psm options."""

    def fit(training, registry) -> Reproducer:
        model = {"name": "psm", **model_options} if model_options else "psm"
        trained = psmkit.train(
            training, model=model, objectives=OBJECTIVES[objectives], learner=learner, evaluator=None, registry=registry
        )
        recorded = float(np.mean([_duration(d.t, d.q_smooth) for d in training]))

        def reproduce(start, goal):
            planned = trained.model.plan(start, goal).duration
            if planned > MAX_PLAN_FACTOR * recorded:
                raise ReproductionFailure(f"planned {planned:.3g} s for recordings of {recorded:.3g} s")
            trajectory = trained.model.reproduce(start, goal)
            if not trajectory.info.get("settled", True):
                raise ReproductionFailure(f"not settled at the goal after {trajectory.t[-1]:.2f} s")
            return trajectory.t, trajectory.q

        return reproduce

    return fit


def library_method(name: str) -> Callable:
    def fit(training, registry) -> Reproducer:
        trained = psmkit.train(training, model=name, evaluator=None, registry=registry)

        def reproduce(start, goal):
            trajectory = trained.model.reproduce(start, goal)
            return trajectory.t, trajectory.q

        return reproduce

    return fit


def mp_dmp_fit(training, registry) -> Reproducer:
    from movement_primitives.dmp import DMP

    n = training[0].q.shape[1]
    weights = []
    for demo in training:
        dmp = DMP(n, execution_time=float(demo.t[-1] - demo.t[0]), dt=0.01)
        dmp.imitate(demo.t - demo.t[0], demo.q_smooth)
        weights.append(dmp.get_weights())
    dmp = DMP(n, execution_time=float(np.mean([d.t[-1] - d.t[0] for d in training])), dt=0.01)
    dmp.set_weights(np.mean(weights, axis=0))

    def reproduce(start, goal):
        dmp.configure(start_y=start, goal_y=goal)
        return dmp.open_loop()

    return reproduce


def mean_fit(training, registry) -> Reproducer:
    cut = [settled_end(d.q_smooth) for d in training]
    mean = np.mean([resample_normalised(d.t[:e], d.q_smooth[:e]) for d, e in zip(training, cut)], axis=0)
    duration = float(np.mean([d.t[e - 1] - d.t[0] for d, e in zip(training, cut)]))
    s = np.linspace(0.0, 1.0, len(mean))[:, None]

    def reproduce(start, goal):
        return s[:, 0] * duration, mean + (1 - s) * (start - mean[0]) + s * (goal - mean[-1])

    return reproduce


def default_row() -> str:
    """The row of psmkit's default PSM (its default learner, Table I with expert desired values)."""
    return f"psm:{DEFAULTS['learner']['name']} (default)"


def methods() -> dict[str, Callable]:
    out: dict[str, Callable] = {}
    default = DEFAULTS["learner"]["name"]
    for learner in (default, *(name for name in LEARNERS if name != default)):
        out[f"psm:{learner}" + (" (default)" if learner == default else "")] = psm_method(learner, "table1")
    for learner in LEARNERS:
        out[f"psm:{learner}:paper"] = psm_method(learner, "paper")
    out["psm:consistency (phase timing)"] = psm_method(
        "consistency", "table1", timing_targets="phase", timing_blend=0.0, anchor_path=False
    )
    out[f"psm:{default} (unanchored path)"] = psm_method(default, "table1", anchor_path=False)
    out["dmp"] = library_method("dmp")
    out["gmm"] = library_method("gmm")
    out["mp_dmp"] = mp_dmp_fit
    out["mean"] = mean_fit
    return out


# -- measuring ----------------------------------------------------------------------------
def _duration(t: np.ndarray, q: np.ndarray) -> float:
    end = min(settled_end(q), len(t))
    return float(t[end - 1] - t[0])


def measure(t: np.ndarray, q: np.ndarray, recording) -> dict[str, float]:
    target = recording.q_smooth
    return {
        "rmse": rmse_normalised(t, q, recording.t, target),
        "dtw": dtw_distance(q, target),
        "dur": _duration(t, q) / _duration(recording.t, target),
        "final": float(np.max(np.abs(q[-1] - target[-1]))),
    }


def run_group(label: str, training, test, chosen: dict[str, Callable], registry) -> list[dict]:
    """Every method on one therapist's training set; one record per (method, test repetition)."""
    records = []
    for name, fit in chosen.items():
        began = time.perf_counter()
        try:
            reproduce = fit(training, registry)
        except Exception as error:  # noqa: BLE001 - a refused training set is a result
            records += [{"group": label, "method": name, "demo": d.name, "failure": f"fit: {error}"[:300]} for d in test]
            continue
        fit_s = time.perf_counter() - began
        for demo in test:
            record = {"group": label, "method": name, "demo": demo.name, "fit_s": fit_s}
            try:
                t, q = reproduce(demo.q_smooth[0], demo.q_smooth[-1])
                record.update(measure(np.asarray(t), np.asarray(q), demo))
            except Exception as error:  # noqa: BLE001 - a failed reproduction is a result
                record["failure"] = f"{type(error).__name__}: {error}"[:300]
            records.append(record)
    return records


def real_tasks(root: str, movements, subjects, registry):
    for movement in movements:
        demos = psmkit.load_dataset("uiprmd", root=root, movement=movement, therapist_count=0, registry=registry)
        for subject in subjects or sorted({d.metadata["subject"] for d in demos}):
            own = sorted(
                (d for d in demos if d.metadata["subject"] == subject and d.label == "correct"),
                key=lambda d: d.metadata["episode"],
            )
            if len(own) < 4:
                print(f"  {movement} s{subject:02d}: fewer than 4 kept correct repetitions, skipped", file=sys.stderr)
                continue
            yield f"{movement}/s{subject:02d}", [d.with_(label="therapist") for d in own[:3]], own[3:]


def across_tasks(root: str, movements, registry):
    """Per movement and therapist: their first 3 kept correct repetitions, every other person's kept correct ones."""
    for movement in movements:
        demos = psmkit.load_dataset("uiprmd", root=root, movement=movement, therapist_count=0, registry=registry)
        correct = [d for d in demos if d.label == "correct"]
        for subject in sorted({d.metadata["subject"] for d in correct}):
            own = sorted((d for d in correct if d.metadata["subject"] == subject), key=lambda d: d.metadata["episode"])
            if len(own) < 3:
                print(f"  {movement} s{subject:02d}: fewer than 3 kept correct repetitions, not a therapist", file=sys.stderr)
                continue
            others = [d for d in correct if d.metadata["subject"] != subject]
            yield f"{movement}/s{subject:02d}", [d.with_(label="therapist") for d in own[:3]], others


def across_methods() -> list[str]:
    """The rows of ``--across``: the default PSM with and without the anchored path, the baselines, the references."""
    default = DEFAULTS["learner"]["name"]
    return [default_row(), f"psm:{default} (unanchored path)", "dmp", "gmm", *REFERENCES]


def builtin_tasks(registry):
    for exercise in EXERCISES:
        demos = psmkit.load_dataset("synthetic", exercise=exercise, registry=registry)
        yield f"builtin/{exercise}", [d for d in demos if d.label == "therapist"], [d for d in demos if d.label == "correct"]


def _worker(label, training, test, names):
    warnings.simplefilter("ignore")
    logging.getLogger("psmkit").setLevel(logging.ERROR)
    registry = psmkit.load_registry()
    chosen = {k: v for k, v in methods().items() if k in names}
    return run_group(label, training, test, chosen, registry)


def run(tasks, names, jobs: int) -> list[dict]:
    from joblib import Parallel, delayed

    tasks = list(tasks)
    parts = Parallel(n_jobs=jobs, verbose=5)(delayed(_worker)(label, tr, te, names) for label, tr, te in tasks)
    return [r for part in parts for r in part]


# -- tables -------------------------------------------------------------------------------
def summary(records: list[dict], key: Callable[[dict], str]) -> dict:
    """(method, key) -> n, failures, mean RMSE and DTW, duration ratios, worst final error."""
    cells: dict = defaultdict(list)
    for r in records:
        cells[(r["method"], key(r))].append(r)
    out = {}
    for cell, rs in cells.items():
        ok = [r for r in rs if "failure" not in r]

        def value(k: str, ok: list[dict] = ok) -> np.ndarray:
            return np.array([r[k] for r in ok]) if ok else np.array([np.nan])

        out[cell] = {
            "n": len(rs), "failures": len(rs) - len(ok),
            "rmse": float(np.mean(value("rmse"))), "dtw": float(np.mean(value("dtw"))),
            "dur_median": float(np.median(value("dur"))), "dur_max": float(np.max(value("dur"))),
            "final_max": float(np.max(value("final"))),
        }
    return out


def _cell(s: dict | None, references: dict) -> str:
    if s is None:
        return ""
    if s["failures"] == s["n"]:
        return f"failed ({s['n']})"
    text = f"{s['rmse']:.3f}"
    ratios = [f"{s['rmse'] / references[r]['rmse']:.2f}" for r in REFERENCES if references.get(r)]
    if ratios:
        text += f" ({' / '.join(ratios)})"
    text += f", {s['dur_median']:.2f} ({s['dur_max']:.2f})"
    if s["failures"]:
        text += f", **{s['failures']} failed**"
    return text


def movement_table(records: list[dict], names: list[str], columns: list[str], column_of) -> list[str]:
    """Markdown: per method and column, mean RMSE (ratio to mp_dmp / mean), median (max) duration ratio."""
    table = summary(records, column_of)
    lines = ["| method | " + " | ".join(columns) + " |", "|---|" + "---|" * len(columns)]
    for name in names:
        cells = [_cell(table.get((name, c)), {r: table.get((r, c)) for r in REFERENCES if name not in REFERENCES}) for c in columns]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return lines


def person_table(records: list[dict], names: list[str], header: str = "movement / person") -> list[str]:
    """Markdown: rows movement/person, columns the chosen methods' mean RMSE, median duration ratio."""
    table = summary(records, lambda r: r["group"])
    groups = sorted({r["group"] for r in records})
    lines = [f"| {header} | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    for group in groups:
        cells = []
        for name in names:
            s = table.get((name, group))
            if s is None or s["failures"] == s["n"]:
                cells.append("" if s is None else f"failed ({s['n']})")
                continue
            cells.append(f"{s['rmse']:.3f}, {s['dur_median']:.2f}" + (f", {s['failures']} failed" if s["failures"] else ""))
        lines.append(f"| {group} | " + " | ".join(cells) + " |")
    return lines


def write_docs(movements: list[str], people: list[str], across: bool = False) -> None:
    """The two tables into docs/psm.md: its blocks "movements" and "people", or "across-movements"
    and "across-people"."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from docs_blocks import write_block

    names = ("across-movements", "across-people") if across else ("movements", "people")
    for block, lines in zip(names, (movements, people)):
        changed = write_block("docs/psm.md", "benchmarks/real_sample_reproduction.py", block, "\n".join(lines))
        print(f"docs/psm.md {block}: {'updated' if changed else 'unchanged'}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("root", nargs="?", help="UI-PRMD folder holding 'Segmented Movements/'")
    parser.add_argument("--movements", nargs="+", default=list(MOVEMENTS))
    parser.add_argument("--subjects", nargs="+", type=int, default=None)
    parser.add_argument("--methods", nargs="+", default=["*"], help="glob patterns of method names")
    parser.add_argument("--builtin", action="store_true", help="the built-in set instead of recordings")
    parser.add_argument("--across", action="store_true", help="each person's model reproducing the other people")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--json", help="write every record here")
    parser.add_argument("--write-docs", action="store_true", help="write the tables into docs/psm.md")
    args = parser.parse_args(argv)
    if args.root is None and not args.builtin:
        parser.error("give the UI-PRMD folder, or --builtin")
    warnings.simplefilter("ignore")
    logging.getLogger("psmkit").setLevel(logging.ERROR)
    registry = psmkit.load_registry()
    if args.across and (args.builtin or args.subjects):
        parser.error("--across takes every person of the recordings in turn (no --builtin, no --subjects)")
    chosen = across_methods() if args.across and args.methods == ["*"] else [n for n in methods() if any(fnmatch.fnmatch(n, p) for p in args.methods)]
    names = [n for n in methods() if n in chosen]
    began = time.perf_counter()
    if args.builtin:
        tasks = builtin_tasks(registry)
    elif args.across:
        tasks = across_tasks(args.root, args.movements, registry)
    else:
        tasks = real_tasks(args.root, args.movements, args.subjects, registry)
    records = run(tasks, names, args.jobs)
    elapsed = time.perf_counter() - began
    if args.builtin:
        columns, column_of = list(EXERCISES), lambda r: r["group"].split("/")[1]
    else:
        columns = [m for m in args.movements if any(r["group"].startswith(m) for r in records)]
        column_of = lambda r: r["group"].split("/")[0]  # noqa: E731
    movements = movement_table(records, names, columns, column_of)
    unanchored = f"psm:{DEFAULTS['learner']['name']} (unanchored path)"
    shown = (default_row(), unanchored, "dmp", "gmm", *REFERENCES) if args.across else (default_row(), unanchored, "dmp", *REFERENCES)
    people = person_table(records, [n for n in shown if n in names], "movement / therapist" if args.across else "movement / person")
    print("\nMean RMSE [rad] (ratio to mp_dmp / to mean), median (max) duration ratio, failures\n")
    print("\n".join(movements))
    print("\nPer " + ("therapist (their model reproducing the other people)" if args.across else "person")
          + ": mean RMSE [rad], median duration ratio\n")
    print("\n".join(people))
    failures = [r for r in records if "failure" in r and not r["method"].endswith(":paper")]
    if failures:
        print(f"\nFailures ({len(failures)}, the paper rows not listed):")
        for r in failures[:40]:
            print(f"  {r['method']:34s} {r['demo']:22s} {r['failure'][:150]}")
    print(f"\n{len(records)} reproductions in {elapsed:.0f} s (jobs={args.jobs})")
    if args.json:
        Path(args.json).write_text(json.dumps({"elapsed_s": elapsed, "records": records}, indent=0))
    if args.write_docs:
        if args.builtin or args.subjects or len(columns) != len(MOVEMENTS) or args.methods != ["*"]:
            parser.error("--write-docs writes the full protocol: every movement, person and method of the recordings")
        write_docs(movements, people, args.across)
    return 0


if __name__ == "__main__":
    sys.exit(main())
