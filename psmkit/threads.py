"""BLAS on one thread for the small dense problems of weight learning and planning."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

__all__ = ["one_blas_thread"]

_CONTROLLER: list[Any] = []


@contextmanager
def one_blas_thread() -> Iterator[None]:
    """BLAS on one thread inside the block.

    The matrices of the PSM's QPs and of the learners are small (tens to hundreds of
    rows): a threaded BLAS only contends. On a loaded 2-core machine it made building
    one demonstration's QP 15x slower (24 ms against 1.5 ms) and L-BFGS-B with its
    inner solves 3-6x slower. The controller is made once per process (it inspects the
    loaded libraries, 1-13 ms); entering the limit then costs about 15 us.
    """
    if not _CONTROLLER:
        from threadpoolctl import ThreadpoolController

        _CONTROLLER.append(ThreadpoolController())
    with _CONTROLLER[0].limit(limits=1, user_api="blas"):
        yield
