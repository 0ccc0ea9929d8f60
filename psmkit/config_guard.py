"""What a config may not say: anything that makes psmkit or Hydra run a callable.

A composed config (a preset found on ``hydra.searchpath`` included) is data.
Hydra, however, calls what some keys name: ``_target_`` under
``hydra.callbacks`` (and anywhere ``hydra.utils.instantiate`` reaches), the
``()`` and ``class`` factories of the logging configs, ``ext://`` imports,
launcher setup commands, and environment variables such as ``LD_PRELOAD``
that every child process obeys. :func:`unsafe_entries` lists such entries
of a plain config (``OmegaConf.to_container(cfg, resolve=False)``);
:mod:`psmkit.hydra_guard` refuses a config that has any, before Hydra
instantiates anything.

Allowed are only what Hydra's own configs use: ``_target_`` directly under
``hydra.launcher`` and ``hydra.sweeper`` naming a Hydra plugin class (Hydra
itself then checks the class is a registered plugin), logging handler and
formatter classes from :mod:`logging`, the streams ``ext://sys.stdout`` and
``ext://sys.stderr``, and thread-count variables in ``hydra.job.env_set``.
"""

from __future__ import annotations

import re
from collections.abc import Iterator, Mapping, Sequence
from typing import Any

__all__ = ["unsafe_entries", "ALLOWED_ENV"]

_PLUGIN_PREFIXES = ("hydra_plugins.", "hydra._internal.core_plugins.")
_TARGET_PLACES = {("hydra", "launcher"), ("hydra", "sweeper")}
_LOGGING = {"job_logging", "hydra_logging"}
_STREAMS = {"ext://sys.stdout", "ext://sys.stderr"}
#: Environment variables a config may set (``hydra.job.env_set``): thread counts and psmkit's own.
ALLOWED_ENV = re.compile(r"^([A-Z0-9_]+_NUM_THREADS|PSMKIT_[A-Z0-9_]+|CUDA_VISIBLE_DEVICES)$")
# resolvers that build config nodes (and so keys) from strings, out of a key-by-key check's sight
_NODE_BUILDERS = re.compile(r"\$\{\s*oc\.(create|decode)\s*:")


def _dotted(path: Sequence[Any]) -> str:
    return ".".join(str(p) for p in path)


def _walk(node: Any, path: tuple[Any, ...]) -> Iterator[tuple[tuple[Any, ...], Any]]:
    yield path, node
    if isinstance(node, Mapping):
        for key, value in node.items():
            yield from _walk(value, (*path, str(key)))
    elif isinstance(node, list | tuple):
        for index, value in enumerate(node):
            yield from _walk(value, (*path, index))


def unsafe_entries(config: Mapping[str, Any]) -> list[str]:
    """Entries of ``config`` that would make psmkit or Hydra run code, as messages.

    Parameters
    ----------
    config : mapping
        A config as plain containers, interpolations unresolved.

    Returns
    -------
    list of str
        One message per entry, naming the key path, its value and what is allowed;
        empty for a safe config.
    """
    problems: list[str] = []
    for path, value in _walk(config, ()):
        where = _dotted(path)
        key = path[-1] if path else None
        parent = path[:-1]
        if key == "_target_":
            if parent not in _TARGET_PLACES:
                problems.append(
                    f"{where} = {value!r}: a config may not name a Python callable (_target_); "
                    "psmkit configs name a registered plugin with 'name:' (see `psmkit plugins`)"
                )
            elif not str(value).startswith(_PLUGIN_PREFIXES):
                problems.append(
                    f"{where} = {value!r}: expected a Hydra launcher or sweeper plugin class "
                    f"(a name starting with {' or '.join(_PLUGIN_PREFIXES)})"
                )
        if path[:2] == ("hydra", "callbacks") and len(path) == 3:
            problems.append(
                f"{where}: Hydra callbacks run code; psmkit configs may not declare any"
            )
        if len(path) >= 2 and path[0] == "hydra" and path[1] in _LOGGING:
            if key == "()":
                problems.append(f"{where} = {value!r}: logging factories ('()') run code; not allowed")
            elif key == "class" and not str(value).startswith("logging."):
                problems.append(
                    f"{where} = {value!r}: expected a class of the logging module "
                    "(logging.StreamHandler, logging.FileHandler, logging.Formatter, ...)"
                )
            if isinstance(value, str) and value.startswith("ext://") and value not in _STREAMS:
                problems.append(
                    f"{where} = {value!r}: ext:// imports a module; only {sorted(_STREAMS)} are allowed"
                )
        if path[:3] == ("hydra", "job", "env_set") and len(path) == 4 and not ALLOWED_ENV.match(str(key)):
            problems.append(
                f"{where}: a config may not set the environment variable {key!r} (child processes "
                f"obey variables such as LD_PRELOAD); allowed: {ALLOWED_ENV.pattern}"
            )
        if (
            path[:2] == ("hydra", "launcher")
            and len(path) == 3
            and (key == "setup" or str(key).endswith("_commands"))
            and value
        ):
            problems.append(f"{where}: launcher setup commands run in a shell; not allowed in a config")
        if path[:1] == ("hydra",) and isinstance(value, str) and _NODE_BUILDERS.search(value):
            problems.append(
                f"{where} = {value!r}: oc.create and oc.decode build config nodes that this check "
                "cannot see; not allowed under hydra"
            )
    return problems
