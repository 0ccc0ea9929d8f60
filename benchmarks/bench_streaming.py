"""Streaming feedback on the built-in set: per-sample latency, and how early errors are named.

    python benchmarks/bench_streaming.py [--rates 100 300] [--exercise all]

For each input rate the built-in set is generated at that rate; each exercise
(``metadata["exercise"]``) is trained on its training set (``psmkit.training_set``)
and every demonstration is streamed sample by sample through ``psmkit.stream``.

1. Latency of ``update``: wall time (``perf_counter``) and the thread's CPU time
   (``thread_time``, which leaves out the time the OS gave to other processes),
   median and 99th percentile over every sample, and over the samples at which the movement
   has settled (``state.settled``: where the smoothness's spectrum of the recording so far is
   computed, so they cost more than the samples of a moving arm).
2. For each erroneous execution (``d.label == "erroneous"``, ``d.metadata["error"]``),
   the time from the start of the error to the first message, against the offline
   result (known at the end of the recording). The start of the error is
   ``metadata["error_onset_s"]`` where a dataset gives it; the built-in errors are
   injected over the whole movement, so it is the start of the recording. Reported
   per error type: executions, how many the stream and the offline grade flag, how
   many of those the stream flags first with the offline's first group, the median
   time to the first message and how long before the end it came.
"""

from __future__ import annotations

import argparse
import statistics
import time
import warnings
from collections import defaultdict

import numpy as np

import psmkit
from psmkit.streaming import samples


def _groups_of(evaluation, grader) -> list[str]:
    """The groups behind the offline feedback, in order (the messages come from flagged groups)."""
    flagged = [g for g, v in evaluation.breakdown.items()
               if g in grader.thresholds and v > grader.thresholds[g] and g in grader.evaluator.options["feedback_groups"]]
    return sorted(flagged, key=lambda g: -evaluation.breakdown[g] / grader.thresholds[g])


def run(rate: float, exercise: str) -> dict:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        demos = psmkit.load_dataset("synthetic", exercise=exercise, sample_rate=rate)
        by_exercise = defaultdict(list)
        for demo in demos:
            by_exercise[demo.metadata.get("exercise")].append(demo)
        wall, cpu, errors, settled = [], [], [], []
        for group in by_exercise.values():
            trained = psmkit.train(psmkit.training_set(group))
            for demo in group:
                grader = psmkit.stream(trained, name=demo.name, label=demo.label, metadata=demo.metadata,
                                       smoothing_window_s=demo.smoothing_window_s)
                for t, q, signals in samples(demo):
                    w0, c0 = time.perf_counter_ns(), time.thread_time_ns()
                    state = grader.update(t, q, signals)
                    c1, w1 = time.thread_time_ns(), time.perf_counter_ns()
                    wall.append(w1 - w0)
                    cpu.append(c1 - c0)
                    settled.append(state.settled)
                if demo.label != "erroneous":
                    continue
                offline = grader.finish()
                onset = float(demo.metadata.get("error_onset_s", demo.t[0]))
                first = grader.messages[0] if grader.messages else None
                offline_groups = _groups_of(offline, grader)
                errors.append({
                    "error": demo.metadata.get("error"),
                    "stream": first is not None,
                    "offline": bool(offline.feedback),
                    "agrees": first is not None and bool(offline_groups) and first.group == offline_groups[0],
                    "to_first_s": None if first is None else first.t - onset,
                    "before_end_s": None if first is None else float(demo.t[-1]) - first.t,
                    "fraction": None if first is None else (first.t - float(demo.t[0])) / demo.duration,
                })
    return {"wall": np.array(wall) / 1e3, "cpu": np.array(cpu) / 1e3, "errors": errors, "samples": len(wall),
            "settled": np.array(settled, dtype=bool)}


def _median(values):
    values = [v for v in values if v is not None]
    return statistics.median(values) if values else float("nan")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rates", type=float, nargs="+", default=[100.0, 300.0])
    parser.add_argument("--exercise", default="all")
    options = parser.parse_args()
    for rate in options.rates:
        result = run(rate, options.exercise)
        wall, cpu, settled = result["wall"], result["cpu"], result["settled"]
        print(f"\n## {rate:g} Hz input, {result['samples']} samples ({settled.sum()} settled)")
        print("| update [us] | median | p99 | max |")
        print("|---|---|---|---|")
        print(f"| wall | {np.median(wall):.0f} | {np.percentile(wall, 99):.0f} | {wall.max():.0f} |")
        print(f"| thread CPU | {np.median(cpu):.0f} | {np.percentile(cpu, 99):.0f} | {cpu.max():.0f} |")
        for name, chosen in (("moving", ~settled), ("settled", settled)):
            if chosen.any():
                print(f"| thread CPU, {name} | {np.median(cpu[chosen]):.0f} | {np.percentile(cpu[chosen], 99):.0f} | "
                      f"{cpu[chosen].max():.0f} |")
        print("\n| error | executions | stream flags | offline flags | same first group | median to first message [s] | median before the end [s] | median at [% of the recording] |")
        print("|---|---|---|---|---|---|---|---|")
        by_error = defaultdict(list)
        for row in result["errors"]:
            by_error[row["error"]].append(row)
        for error, rows in [*sorted(by_error.items()), ("all", result["errors"])]:
            flagged = [r for r in rows if r["stream"]]
            print(f"| {error} | {len(rows)} | {len(flagged)} | {sum(r['offline'] for r in rows)} | "
                  f"{sum(r['agrees'] for r in rows)} | {_median(r['to_first_s'] for r in flagged):.2f} | "
                  f"{_median(r['before_end_s'] for r in flagged):.2f} | {100 * _median(r['fraction'] for r in flagged):.0f} |")


if __name__ == "__main__":
    main()
