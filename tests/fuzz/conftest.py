"""Fuzzing with hypothesis: every case ends in success or a psmkit error, within a time limit.

Profiles:

``ci`` (the default)
    1,000 cases per target, derandomised (the same cases on every run), a
    few minutes on 2 cores for the whole suite.
``deep``
    5,000 cases per target, a fresh random seed each run:
    ``python -m pytest tests/fuzz --hypothesis-profile=deep``.

Each target records how its cases ended (``ok`` or the psmkit error's type)
through :func:`run_case`; the counts are printed at the end of the run and,
with ``PSMKIT_FUZZ_REPORT=path.json``, written as JSON (docs/reliability.md
quotes them). A generic exception fails the test with the case that caused
it; a case running past :data:`CASE_TIMEOUT_S` fails as a hang; a crash of
the interpreter fails the run.
"""

from __future__ import annotations

import collections
import json
import os
import signal
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, settings

TESTS = Path(__file__).resolve().parent.parent
if str(TESTS) not in sys.path:  # the shared builders: fixtures/, test_dataset_*.py
    sys.path.insert(0, str(TESTS))

import psmkit  # noqa: E402

_COMMON = dict(
    deadline=None,  # the per-case alarm below is the time limit
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much],
    print_blob=True,
)
settings.register_profile("ci", max_examples=1000, derandomize=True, **_COMMON)
settings.register_profile("deep", max_examples=5000, derandomize=False, **_COMMON)

#: Longest a single case may take [s] before it counts as a hang.
CASE_TIMEOUT_S = 60.0

#: How the cases of each target ended: target -> outcome -> count.
OUTCOMES: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
#: What the cases met on the way that is not an outcome (e.g. ezc3d children that hung).
NOTES: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
_STARTED = time.monotonic()
_TIMES: dict[str, float] = collections.defaultdict(float)


def pytest_configure(config: pytest.Config) -> None:
    profile = config.getoption("hypothesis_profile", default=None)
    settings.load_profile(profile or os.environ.get("PSMKIT_FUZZ_PROFILE", "ci"))


class CaseTimeout(AssertionError):
    """A fuzz case ran past the time limit: a hang."""


def _alarm(signum: int, frame: Any) -> None:
    raise CaseTimeout(f"the case ran longer than {CASE_TIMEOUT_S:g} s")


def run_case(target: str, case: Callable[[], Any], accepted: tuple[type[BaseException], ...] = ()) -> Any:
    """Run one fuzz case; record ``ok`` or its psmkit error; let anything else fail the test.

    ``accepted`` are other exception types that count as a clear error for
    this target (Hydra's own override errors); they are recorded by name.
    """
    previous = signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, CASE_TIMEOUT_S)
    started = time.monotonic()
    try:
        result = case()
    except psmkit.PsmkitError as error:
        OUTCOMES[target][type(error).__name__] += 1
        return error
    except accepted as error:
        OUTCOMES[target][f"{error.__module__.split('.')[0]} {type(error).__name__}"] += 1
        return error
    except CaseTimeout:
        OUTCOMES[target]["hang"] += 1
        raise
    except Exception:
        OUTCOMES[target]["generic error"] += 1
        raise
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
        elapsed = time.monotonic() - started
        _TIMES[target] += elapsed
        if os.environ.get("PSMKIT_FUZZ_DEBUG") and elapsed > 1.0:
            print(f"slow case: {target} {elapsed:.2f} s", file=sys.stderr)
    OUTCOMES[target]["ok"] += 1
    return result


def pytest_terminal_summary(terminalreporter: Any) -> None:
    if not OUTCOMES:
        return
    profile = settings().max_examples
    report = {
        "max_examples": profile,
        "seconds": round(time.monotonic() - _STARTED, 1),
        "targets": {
            target: {"cases": sum(counts.values()), "seconds": round(_TIMES[target], 1), **dict(counts)}
            for target, counts in sorted(OUTCOMES.items())
        },
        "notes": {target: dict(counts) for target, counts in sorted(NOTES.items())},
    }
    terminalreporter.section(f"psmkit fuzz outcomes (max_examples={profile})")
    for target, entry in report["targets"].items():
        outcomes = ", ".join(f"{k} {v}" for k, v in sorted(entry.items()) if k not in ("cases", "seconds"))
        terminalreporter.write_line(f"{target}: {entry['cases']} cases in {entry['seconds']} s: {outcomes}")
    for target, notes in report["notes"].items():
        terminalreporter.write_line(f"{target}, contained: " + ", ".join(f"{k} {v}" for k, v in sorted(notes.items())))
    path = os.environ.get("PSMKIT_FUZZ_REPORT")
    if path:
        Path(path).write_text(json.dumps(report, indent=2, sort_keys=True) + "\n")
        terminalreporter.write_line(f"fuzz report written to {path}")
