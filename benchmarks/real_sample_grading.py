"""Grade correct against erroneous executions, within a person, across people and against a cohort.

Real recordings (UI-PRMD folder layout)::

    python benchmarks/real_sample_grading.py PATH/TO/UI-PRMD [--movements m07 m08 m09 m10] [--markdown]

Built-in set (its several simulated people)::

    python benchmarks/real_sample_grading.py --builtin

Protocols (:mod:`psmkit.protocols`; each person's first 3 correct
repetitions by episode number are their reference):

``within``  train on a person's reference, grade their other repetitions;
``cross``   each person in turn as the therapist: grade every other person's
            repetitions (leave one subject out); the mean over therapists, and
            the worst therapist;
``cohort``  train on the references of every other person, grade the held-out one.

Rows: the default evaluator (``psm_penalty``, anatomical progress) and its
ablations, the previous default (``progress: phase``, the PSM's phase, which
needs a trained psm), the anatomical two-number heuristic (the gap in the
main anatomical range — the humerothoracic elevation, or the axial rotation in
a rotation exercise — plus the peak trunk-tilt change, each z-scored on the
training repetitions), and the baselines ``dtw`` and ``gmm_likelihood``. Then
the AUROC of each group of the default alone, across people, and the count of
training sets a component refused. Everything in one run; the numbers of
docs/evaluation.md come from ``--markdown``.
"""

from __future__ import annotations

import argparse
import logging
import sys
import time
import warnings
from collections import defaultdict
from collections.abc import Callable, Sequence

import numpy as np

import psmkit
from psmkit.anatomy import infer_main_motion, main_angle
from psmkit.protocols import PROTOCOLS, GradingSet, grading_sets, protocol_auroc
from psmkit_plugins.psm.penalty import ANATOMICAL_GROUPS

#: Rows graded with psm_penalty: (label, options).
PENALTY_ROWS: dict[str, dict] = {
    "psm_penalty (default)": {},
    "  without the trunk (trunk, lean_peak)": {"groups": [g for g in ANATOMICAL_GROUPS if g not in ("trunk", "lean_peak")]},
    "  without the range": {"groups": [g for g in ANATOMICAL_GROUPS if g != "range"]},
    "  range, trunk and lean_peak only": {"groups": ["range", "trunk", "lean_peak"]},
    "  with tempo and axial rotation": {"groups": [*ANATOMICAL_GROUPS, "axial", "tempo"]},
    "  tolerances x 0.5": {"tolerance_scale": 0.5},
    "  tolerances x 2": {"tolerance_scale": 2.0},
    "  no cohort spread (per repetition)": {"cohort": False},
    "  without start, elbow flexion and rhythm": {"groups": ["range", "trunk", "lean_peak", "plane", "elbow", "hold"]},
}
PHASE_ROW = "psm_penalty progress: phase (0.1 default)"
HEURISTIC_ROW = "heuristic: anatomical range gap + tilt"
BASELINES = ("dtw", "gmm_likelihood")


def _nan_scores(graded: Sequence[psmkit.Demonstration]) -> np.ndarray:
    return np.full(len(graded), np.nan)


def _scores(evaluator: psmkit.Evaluator, graded: Sequence[psmkit.Demonstration]) -> np.ndarray:
    out = []
    for demo in graded:
        try:
            out.append(evaluator.score(demo).penalty)
        except psmkit.PsmkitError:
            out.append(np.nan)
    return np.array(out, dtype=float)


def _heuristic(training: Sequence[psmkit.Demonstration], graded: Sequence[psmkit.Demonstration]) -> np.ndarray:
    """Range gap of the main anatomical angle plus peak trunk-tilt change, z-scored on the training set."""
    motion = infer_main_motion(training)

    def features(demo: psmkit.Demonstration) -> tuple[float, float]:
        tilt = demo.signals["trunk_tilt"]
        return float(np.max(main_angle(demo.q_smooth, motion))), float(np.max(np.abs(tilt - tilt[:3].mean())))

    F = np.array([features(d) for d in training])
    mean, spread = F.mean(axis=0), np.maximum(F.std(axis=0, ddof=1), 1e-9)
    X = np.array([features(d) for d in graded])
    return np.abs(X[:, 0] - mean[0]) / spread[0] + (X[:, 1] - mean[1]) / spread[1]


class Grader:
    """Scores of every row for one grading set, cached; counts the training sets refused."""

    def __init__(self, registry: psmkit.Registry) -> None:
        self.registry = registry
        self.refused: dict[str, list[str]] = defaultdict(list)
        self.times: dict[str, list[float]] = defaultdict(list)
        self._cache: dict[int, dict[str, np.ndarray]] = {}
        self._groups: dict[int, dict[str, np.ndarray]] = {}

    def rows(self, grading_set: GradingSet) -> dict[str, np.ndarray]:
        key = id(grading_set)
        if key not in self._cache:
            self._cache[key] = self._grade(grading_set)
        return self._cache[key]

    def groups(self, grading_set: GradingSet) -> dict[str, np.ndarray]:
        self.rows(grading_set)
        return self._groups[id(grading_set)]

    def _fit(self, row: str, fit: Callable[[], psmkit.Evaluator], where: str) -> psmkit.Evaluator | None:
        began = time.perf_counter()
        try:
            evaluator = fit()
        except psmkit.PsmkitError as error:
            self.refused[row].append(f"{where}: {error}")
            return None
        self.times[f"{row} fit"].append(time.perf_counter() - began)
        return evaluator

    def _grade(self, grading_set: GradingSet) -> dict[str, np.ndarray]:
        training, graded = grading_set.training, grading_set.graded
        where = f"{grading_set.protocol} {grading_set.person}"
        out: dict[str, np.ndarray] = {}
        for row, options in PENALTY_ROWS.items():
            evaluator = self._fit(row, lambda o=options: self.registry.create("evaluator", "psm_penalty", **o).fit(training), where)
            began = time.perf_counter()
            out[row] = _scores(evaluator, graded) if evaluator is not None else _nan_scores(graded)
            if evaluator is not None:
                self.times[f"{row} score"].append((time.perf_counter() - began) / max(len(graded), 1))
            if row == "psm_penalty (default)":
                self._groups[id(grading_set)] = self._group_scores(evaluator, graded)
        trained = None
        try:
            trained = psmkit.train([d.with_(label="therapist") for d in training], evaluator=None, registry=self.registry)
        except psmkit.PsmkitError as error:
            self.refused["psm (training the model)"].append(f"{where}: {error}")
        if trained is not None:
            evaluator = self._fit(
                PHASE_ROW, lambda: self.registry.create("evaluator", "psm_penalty", progress="phase").fit(training, trained.model), where
            )
            out[PHASE_ROW] = _scores(evaluator, graded) if evaluator is not None else _nan_scores(graded)
        else:
            out[PHASE_ROW] = _nan_scores(graded)
        out[HEURISTIC_ROW] = _heuristic(training, graded)
        for name in BASELINES:
            evaluator = self._fit(name, lambda n=name: self.registry.create("evaluator", n).fit(training), where)
            out[name] = _scores(evaluator, graded) if evaluator is not None else _nan_scores(graded)
        return out

    @staticmethod
    def _group_scores(evaluator: psmkit.Evaluator | None, graded: Sequence[psmkit.Demonstration]) -> dict[str, np.ndarray]:
        if evaluator is None:
            return {}
        breakdowns = [evaluator.score(d).breakdown for d in graded]
        groups = dict.fromkeys(g for b in breakdowns for g in b)
        return {g: np.array([b.get(g, np.nan) for b in breakdowns]) for g in groups}


def measure(sets_by_exercise: dict[str, list[GradingSet]], registry: psmkit.Registry) -> dict:
    """AUROC per row, exercise and protocol; per-group AUROC across people; refusals and times."""
    grader = Grader(registry)
    table: dict = defaultdict(dict)
    groups: dict = defaultdict(dict)
    for exercise, sets in sets_by_exercise.items():
        began = time.perf_counter()
        rows = list(grader.rows(sets[0]))
        for row in rows:
            table[row][exercise] = protocol_auroc(sets, lambda s, row=row: grader.rows(s)[row])
        cross = [s for s in sets if s.protocol == "cross"]
        names = dict.fromkeys(g for s in cross for g in grader.groups(s))
        for group in names:
            result = protocol_auroc(cross, lambda s, g=group: grader.groups(s).get(g, _nan_scores(s.graded)))
            groups[group][exercise] = result.get("cross", {}).get("mean", np.nan)
        print(f"  {exercise}: {len(sets)} grading sets, {time.perf_counter() - began:.0f} s", file=sys.stderr)
    times = {k: float(np.median(v)) for k, v in grader.times.items()}
    return {"table": table, "groups": groups, "refused": dict(grader.refused), "times": times}


def real_sets(root: str, movements: Sequence[str], registry: psmkit.Registry) -> dict[str, list[GradingSet]]:
    out = {}
    for movement in movements:
        demos = psmkit.load_dataset("uiprmd", root=root, movement=movement, therapist_count=0, registry=registry)
        out[movement] = grading_sets(demos)
    return out


def builtin_sets(registry: psmkit.Registry) -> dict[str, list[GradingSet]]:
    out = {}
    for exercise in ("shoulder_press", "lateral_raise", "forward_raise", "scaption"):
        demos = psmkit.load_dataset("synthetic", exercise=exercise, registry=registry)
        out[exercise] = grading_sets(demos)
    return out


def _cell(result: dict, protocol: str, worst: bool = False) -> float:
    entry = result.get(protocol)
    if entry is None:
        return float("nan")
    return entry["min"] if worst else entry["mean"]


def report(results: dict, exercises: Sequence[str], markdown: bool) -> str:
    """The tables as text (Markdown with ``markdown``)."""
    out: list[str] = []
    print = out.append  # noqa: A001 - the report was written as prints
    table, groups = results["table"], results["groups"]
    protocols = [p for p in PROTOCOLS if any(p in table[r].get(e, {}) for r in table for e in exercises)]
    if markdown:
        print("| metric | " + " | ".join(exercises) + " | mean |")
        print("|---|" + "---|" * (len(exercises) + 1))
    else:
        print(f"AUROC {' / '.join(protocols)} (cross: mean over therapists; worst therapist in brackets)")
    for row, per in table.items():
        cells, means = [], defaultdict(list)
        for exercise in exercises:
            result = per.get(exercise, {})
            values = [_cell(result, p) for p in protocols]
            for p, v in zip(protocols, values):
                means[p].append(v)
            worst = _cell(result, "cross", worst=True)
            cells.append(" / ".join(f"{v:.2f}" for v in values) + (f" ({worst:.2f})" if "cross" in protocols else ""))
        mean = " / ".join(f"{np.nanmean(means[p]):.3f}" for p in protocols)
        if markdown:
            print(f"| {row.strip()} | " + " | ".join(cells) + f" | {mean} |")
        else:
            print(f"{row:44s} " + "  ".join(f"{c:>24s}" for c in cells) + f"   {mean}")
    print("")
    print("Each group of the default alone, AUROC across people (mean over therapists):")
    if markdown:
        print("| group | " + " | ".join(exercises) + " | mean |")
        print("|---|" + "---|" * (len(exercises) + 1))
    for group, per in groups.items():
        values = [per.get(e, np.nan) for e in exercises]
        if markdown:
            print(f"| {group} | " + " | ".join(f"{v:.2f}" for v in values) + f" | {np.nanmean(values):.2f} |")
        else:
            print(f"  {group:22s} " + " ".join(f"{v:6.2f}" for v in values) + f"   {np.nanmean(values):.2f}")
    print("")
    refused = results["refused"]
    print("Training sets refused: " + (", ".join(f"{row}: {len(v)}" for row, v in refused.items()) or "none"))
    for row, reasons in refused.items():
        for reason in reasons[:3]:
            print(f"  {row}: {reason}")
    print("Median times [s]: " + ", ".join(f"{k} {v:.4f}" for k, v in sorted(results["times"].items()) if "(default)" in k or k.startswith(BASELINES)))
    return "\n".join(out)


def _write_docs(block: str, markdown: str) -> None:
    """The first table of the report into block ``block`` of docs/evaluation.md."""
    from docs_blocks import write_block

    lines = markdown.splitlines()
    first = next(i for i, line in enumerate(lines) if line.startswith("|"))
    table = lines[first : next((i for i in range(first, len(lines)) if not lines[i].startswith("|")), len(lines))]
    changed = write_block("docs/evaluation.md", "benchmarks/real_sample_grading.py", block, "\n".join(table))
    print(f"docs/evaluation.md: {block} {'updated' if changed else 'unchanged'}", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("root", nargs="?", help="UI-PRMD folder (holding 'Segmented Movements/')")
    parser.add_argument("--movements", nargs="+", default=["m07", "m08", "m09", "m10"])
    parser.add_argument("--builtin", action="store_true", help="grade the built-in set's several people")
    parser.add_argument("--markdown", action="store_true", help="print Markdown tables (docs/evaluation.md)")
    parser.add_argument("--write-docs", action="store_true", help="write the main table into its block of docs/evaluation.md")
    args = parser.parse_args(argv)
    if args.root is None and not args.builtin:
        parser.error("give the UI-PRMD folder, or --builtin")
    warnings.simplefilter("ignore")
    logging.getLogger("psmkit").setLevel(logging.ERROR)
    registry = psmkit.load_registry()
    began = time.perf_counter()
    if args.builtin:
        sets = builtin_sets(registry)
        print("Built-in set:")
        measured = measure(sets, registry)
        print(report(measured, list(sets), args.markdown))
        print()
        if args.write_docs:
            _write_docs("builtin", report(measured, list(sets), True))
    if args.root is not None:
        sets = real_sets(args.root, args.movements, registry)
        print("UI-PRMD recordings:")
        measured = measure(sets, registry)
        print(report(measured, list(sets), args.markdown))
        if args.write_docs:
            _write_docs("uiprmd", report(measured, list(sets), True))
    print(f"total {time.perf_counter() - began:.0f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
