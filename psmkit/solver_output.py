"""Keep solvers' banners out of the terminal unless asked for.

HiGHS (the LP solver of the cutting-plane learner, directly or through CVXPY)
prints a copyright banner on stdout the first time a ``Highs`` object is
built in a process, before any option can turn its output off. A user reading
psmkit's progress has no use for it, so :func:`quiet_highs` builds that first
object with the process's stdout pointed at the null device. Set
``PSMKIT_SOLVER_OUTPUT=1`` to see solvers' own output (their banners
included) when debugging them.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator

__all__ = ["SOLVER_OUTPUT_ENV", "quiet_highs", "solver_output_wanted"]

#: Set to 1 to let solvers print their banners and logs.
SOLVER_OUTPUT_ENV = "PSMKIT_SOLVER_OUTPUT"

_highs_quieted = False


def solver_output_wanted() -> bool:
    """True if the user asked for solvers' own output (``PSMKIT_SOLVER_OUTPUT=1``)."""
    return os.environ.get(SOLVER_OUTPUT_ENV, "").strip().lower() in ("1", "true", "yes")


@contextlib.contextmanager
def _stdout_to_null() -> Iterator[None]:
    """Point file descriptor 1 at the null device: C libraries write there, not to sys.stdout."""
    if sys.stdout is not None:  # None under pythonw or a harness that closed it
        with contextlib.suppress(OSError, ValueError):
            sys.stdout.flush()
    try:
        saved = os.dup(1)
    except OSError:  # no stdout descriptor at all (some embedded interpreters): nothing to protect
        yield
        return
    null = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(null, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(null)


def quiet_highs() -> None:
    """Spend HiGHS's once-per-process banner on the null device (no-op after the first call)."""
    global _highs_quieted
    if _highs_quieted or solver_output_wanted():
        return
    _highs_quieted = True
    try:
        import highspy
    except ImportError:  # CVXPY without HiGHS: no banner to hide
        return
    with _stdout_to_null():
        highspy.Highs()
