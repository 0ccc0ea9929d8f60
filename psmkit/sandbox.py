"""Run a parser of untrusted files in a child process with a time and a memory limit.

Native readers (ezc3d for C3D files) run in-process code that a malformed
file can send into an endless loop, an allocation of gigabytes or a
segmentation fault, none of which Python can catch. :func:`run_in_child`
runs such a reader in a child process: a hang is killed after
``timeout_s``, the address space is capped at ``memory_bytes`` above what
the child starts with (a runaway allocation fails inside the child), and a
crash ends only the child. Each outcome is a :class:`ChildFailure` the
caller turns into its own error naming the file.

The child answers with a JSON document and one block of bytes, never a
pickle, so a reader subverted by its input cannot send objects back.

On Linux the child is a ``fork`` of the caller: it needs no interpreter
start, no imports and no re-run of the caller's main script, so a file
costs milliseconds, and a script that loads data at its top level works.
Elsewhere (macOS, Windows) ``spawn`` is used, which imports the caller's
main module in the child: guard scripts with ``if __name__ == "__main__":``
there. The memory limit needs ``resource`` (POSIX); the time limit holds
everywhere.
"""

from __future__ import annotations

import faulthandler
import json
import multiprocessing
import os
import signal
import sys
import time
from collections.abc import Callable
from typing import Any

__all__ = ["ChildFailure", "run_in_child"]

_CONTEXT: Any = None


class ChildFailure(Exception):
    """The child did not return a result.

    Attributes
    ----------
    kind : {"timeout", "memory", "crash", "error"}
        Killed after the time limit, out of its memory limit, ended by a
        signal or without answering, or raised an exception.
    """

    def __init__(self, kind: str, message: str) -> None:
        super().__init__(message)
        self.kind = kind


def _context() -> Any:
    global _CONTEXT
    if _CONTEXT is None:
        # fork where it is safe (Linux); macOS frameworks and Windows need spawn
        method = "fork" if sys.platform.startswith("linux") else "spawn"
        _CONTEXT = multiprocessing.get_context(method)
    return _CONTEXT


def _address_space() -> int:
    try:
        with open("/proc/self/statm") as handle:
            return int(handle.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):  # pragma: no cover - not Linux
        return 0


def _limit_memory(memory_bytes: int) -> None:
    try:
        import resource
    except ImportError:  # pragma: no cover - Windows
        return
    limit = _address_space() + memory_bytes
    try:
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    except (ValueError, OSError):  # pragma: no cover - macOS refuses RLIMIT_AS
        pass


def _child_main(connection: Any, target: Callable, args: tuple, memory_bytes: int) -> None:
    """Entry point of the child: limit memory, run ``target(*args)``, answer."""
    # the parent reports a crash; a traceback dump from the child would only be noise
    faulthandler.disable()
    _limit_memory(memory_bytes)
    try:
        document, payload = target(*args)
        answer = json.dumps({"ok": True, "result": document}).encode()
    except MemoryError:
        answer, payload = (
            json.dumps({"ok": False, "kind": "memory", "message": "MemoryError"}).encode(),
            b"",
        )
    except Exception as error:  # noqa: BLE001 - reported to the parent, which decides
        text = f"{type(error).__name__}: {error}"
        kind = "memory" if "bad_alloc" in text else "error"
        answer, payload = json.dumps({"ok": False, "kind": kind, "message": text}).encode(), b""
    connection.send_bytes(answer)
    connection.send_bytes(payload)
    connection.close()


def run_in_child(
    target: Callable[..., tuple[dict[str, Any], bytes]],
    args: tuple,
    *,
    timeout_s: float,
    memory_bytes: int,
) -> tuple[dict[str, Any], bytes]:
    """``target(*args)`` in a child process; return its ``(document, payload)``.

    Parameters
    ----------
    target : function
        A module-level function returning a JSON-able dict and a bytes block.
    args : tuple
        Its arguments (plain values: paths, names).
    timeout_s : float
        Wall-clock limit [s]; the child is killed after it.
    memory_bytes : int
        Address space [bytes] the child may add to what it starts with.

    Raises
    ------
    ChildFailure
        On a timeout, running out of memory, a crash or an exception in ``target``.
    """
    context = _context()
    receiver, sender = context.Pipe(duplex=False)
    process = context.Process(
        target=_child_main, args=(sender, target, args, memory_bytes), daemon=True
    )
    process.start()
    sender.close()
    deadline = time.monotonic() + timeout_s
    try:
        parts = []
        for _ in range(2):
            remaining = deadline - time.monotonic()
            if remaining <= 0 or not receiver.poll(remaining):
                raise ChildFailure("timeout", f"did not finish within {timeout_s:g} s")
            try:
                parts.append(receiver.recv_bytes())
            except (EOFError, OSError):
                process.join(1.0)
                raise ChildFailure("crash", _ended(process.exitcode)) from None
    finally:
        if process.is_alive():
            process.kill()
        process.join(5.0)
        receiver.close()
    try:
        answer = json.loads(parts[0])
    except ValueError:  # pragma: no cover - the child writes JSON
        raise ChildFailure("crash", "answered with something that is not JSON") from None
    if not answer.get("ok"):
        kind = answer.get("kind", "error")
        message = str(answer.get("message", ""))
        if kind == "memory":
            message = f"needed more than {memory_bytes / 2**20:.0f} MiB of memory ({message})"
        raise ChildFailure(kind, message)
    return answer["result"], parts[1]


def _ended(exitcode: int | None) -> str:
    if exitcode is not None and exitcode < 0:
        try:
            name = signal.Signals(-exitcode).name
        except ValueError:
            name = f"signal {-exitcode}"
        return f"crashed ({name})"
    return f"ended without an answer (exit code {exitcode})"
