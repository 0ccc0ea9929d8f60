"""Building a plugin from config options, with config errors instead of tracebacks.

A config names a plugin and its options (``{name: phase_velocity_limit,
v_max: 1.4}``). An option the plugin does not take, or a value of the wrong
type (``v_max: fast``), used to surface as a ``TypeError`` traceback from
the constructor or from numpy inside it. :func:`create_component` checks
the option names against the constructor's signature and the values
against its simple annotations (``float``, ``int``, ``bool``, ``str`` and
their optional forms), and reports whatever the constructor still refuses
with ``TypeError`` or ``ValueError`` as a :class:`~psmkit.ConfigError`
naming the plugin and the option.
"""

from __future__ import annotations

import inspect
import types
import typing
from collections.abc import Mapping
from typing import Any

from psmkit.errors import ConfigError, PsmkitError

__all__ = ["create_component", "check_options"]

_SIMPLE: dict[type, str] = {float: "a number", int: "an integer", bool: "true or false", str: "a string"}


def _simple_types(hint: Any) -> tuple[set[type], bool] | None:
    """The simple types a hint allows and whether None is allowed; None if not simple."""
    if hint in _SIMPLE:
        return {hint}, False
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        members = set(typing.get_args(hint))
        optional = type(None) in members
        members.discard(type(None))
        if members and members <= set(_SIMPLE):
            return members, optional
    return None


def _accepts(value: Any, allowed: set[type]) -> bool:
    if isinstance(value, bool):  # bool is an int: only a bool option takes it
        return bool in allowed
    if isinstance(value, int):
        return bool(allowed & {int, float})
    if isinstance(value, float):
        return float in allowed
    return any(isinstance(value, kind) for kind in allowed)


def check_options(cls: type, kind: str, name: str, options: Mapping[str, Any]) -> None:
    """Refuse option names ``cls`` does not take and values its annotations exclude.

    Raises
    ------
    ConfigError
        Naming the plugin, the option, what it expects and what it got.
    """
    try:
        signature = inspect.signature(cls)
    except (TypeError, ValueError):  # pragma: no cover - builtins without a signature
        return
    parameters = signature.parameters
    takes_any = any(p.kind is inspect.Parameter.VAR_KEYWORD for p in parameters.values())
    named = [p for p, spec in parameters.items() if spec.kind in (spec.KEYWORD_ONLY, spec.POSITIONAL_OR_KEYWORD)]
    unknown = sorted(set(options) - set(named))
    if unknown and not takes_any:
        raise ConfigError(
            f"{kind} {name!r} has no option(s) {unknown}; its options are {named or 'none'}"
        )
    try:
        hints = typing.get_type_hints(cls.__init__)
    except Exception:  # noqa: BLE001 - unresolvable annotations: nothing to check against
        return
    for option, value in options.items():
        simple = _simple_types(hints.get(option))
        if simple is None:
            continue
        allowed, optional = simple
        if value is None and optional:
            continue
        if not _accepts(value, allowed):
            expected = " or ".join(sorted(_SIMPLE[t] for t in allowed)) + (" or null" if optional else "")
            raise ConfigError(f"{kind} {name!r}: option {option!r} must be {expected}, got {value!r}")


def create_component(registry: Any, kind: str, name: str, options: Mapping[str, Any]) -> Any:
    """An instance of the registered ``kind`` plugin ``name`` built with ``options``.

    Raises
    ------
    PluginNotFoundError
        If no such plugin is registered.
    ConfigError
        For unknown options, values of the wrong type, or a ``TypeError`` or
        ``ValueError`` the constructor raises on its options.
    """
    cls = registry.get(kind, name)
    check_options(cls, kind, name, options)
    try:
        return registry.create(kind, name, **options)  # the instance resolves plugins through this registry
    except PsmkitError:
        raise
    except (TypeError, ValueError) as error:
        raise ConfigError(f"{kind} {name!r}: invalid options {dict(options)}: {error}") from error
