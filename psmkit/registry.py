"""The plugin registry and the plugin manager behind it.

pluggy stays behind this module: the rest of psmkit asks a :class:`Registry`
for implementations by kind and name. One registry per session (see
:func:`load_registry`); tests build their own and register fake plugins
without leaking state.

Built-in plugins (``psmkit_plugins``) load first, also when autoloading is
switched off; third-party plugins come from entry points of group
``psmkit``. Set ``PSMKIT_DISABLE_PLUGIN_AUTOLOAD=1`` to skip entry points, or
``PSMKIT_BLOCK_PLUGINS=name1,name2`` to skip some by entry-point name.
"""

from __future__ import annotations

import importlib
import importlib.metadata as metadata
import inspect
import os
import re
import warnings
from collections.abc import Iterable
from dataclasses import dataclass
from types import ModuleType
from typing import Any

import pluggy

from psmkit import hookspecs
from psmkit.errors import PluginLoadWarning, PluginNotFoundError, PluginValidationError
from psmkit.interfaces import (
    BasisObjective,
    ConstraintSet,
    DatasetSource,
    Evaluator,
    TrajectoryModel,
    WeightLearner,
)

__all__ = ["KINDS", "Registry", "Registration", "LoadFailure", "load_registry", "BUILTIN_PLUGINS"]

#: Registry kinds and the base class each implementation must derive from.
KINDS: dict[str, type] = {
    "model": TrajectoryModel,
    "objective": BasisObjective,
    "constraint": ConstraintSet,
    "evaluator": Evaluator,
    "learner": WeightLearner,
    "dataset": DatasetSource,
}

#: The built-in plugin modules, loaded before any entry point.
BUILTIN_PLUGINS: tuple[str, ...] = ("psmkit_plugins",)

AUTOLOAD_ENV = "PSMKIT_DISABLE_PLUGIN_AUTOLOAD"
BLOCK_ENV = "PSMKIT_BLOCK_PLUGINS"

_NAME_PATTERN = re.compile(r"^[a-z][a-z0-9_]*$")


@dataclass(frozen=True)
class Registration:
    """One registered implementation and where it came from."""

    kind: str
    name: str
    cls: type
    plugin: str
    distribution: str
    version: str
    builtin: bool


@dataclass(frozen=True)
class LoadFailure:
    """A plugin that failed to import or register."""

    plugin: str
    distribution: str
    version: str
    error: str


class Registry:
    """Implementations by kind and name, with validation.

    Parameters
    ----------
    plugin_manager : pluggy.PluginManager, optional
        The manager whose plugins registered here (kept for introspection).
    """

    def __init__(self, plugin_manager: pluggy.PluginManager | None = None) -> None:
        self._entries: dict[str, dict[str, Registration]] = {kind: {} for kind in KINDS}
        self.failures: list[LoadFailure] = []
        self.plugin_manager = plugin_manager
        self._current = ("<direct>", "", "", False)

    # -- registration -------------------------------------------------------------
    def add(self, kind: str, cls: type) -> type:
        """Register ``cls`` under ``kind`` and its ``name``; return it (usable as a decorator)."""
        if kind not in KINDS:
            raise PluginValidationError(f"unknown plugin kind {kind!r}; kinds are {sorted(KINDS)}")
        plugin, distribution, version, builtin = self._current
        origin = f"plugin {plugin!r}" + (f" ({distribution} {version})" if distribution else "")
        base = KINDS[kind]
        if not (inspect.isclass(cls) and issubclass(cls, base)):
            raise PluginValidationError(
                f"{origin}: {cls!r} registered as a {kind} must subclass psmkit.{base.__name__}"
            )
        if inspect.isabstract(cls):
            missing = sorted(getattr(cls, "__abstractmethods__", ()))
            raise PluginValidationError(
                f"{origin}: {kind} {cls.__name__} leaves abstract methods unimplemented: {missing}"
            )
        name = getattr(cls, "name", "")
        if not isinstance(name, str) or not _NAME_PATTERN.match(name):
            raise PluginValidationError(
                f"{origin}: {kind} {cls.__name__} needs a class attribute name in snake_case, "
                f"got {name!r}"
            )
        existing = self._entries[kind].get(name)
        if existing is not None and existing.cls is not cls:
            raise PluginValidationError(
                f"{origin}: {kind} name {name!r} is already registered by plugin "
                f"{existing.plugin!r} ({existing.distribution} {existing.version}); "
                "choose another name (built-in names cannot be shadowed)"
            )
        self._entries[kind][name] = Registration(kind, name, cls, plugin, distribution, version, builtin)
        return cls

    def add_model(self, cls: type) -> type:
        """Register a :class:`~psmkit.TrajectoryModel`."""
        return self.add("model", cls)

    def add_objective(self, cls: type) -> type:
        """Register a :class:`~psmkit.BasisObjective`."""
        return self.add("objective", cls)

    def add_constraint(self, cls: type) -> type:
        """Register a :class:`~psmkit.ConstraintSet`."""
        return self.add("constraint", cls)

    def add_evaluator(self, cls: type) -> type:
        """Register an :class:`~psmkit.Evaluator`."""
        return self.add("evaluator", cls)

    def add_learner(self, cls: type) -> type:
        """Register a :class:`~psmkit.WeightLearner`."""
        return self.add("learner", cls)

    def add_dataset(self, cls: type) -> type:
        """Register a :class:`~psmkit.DatasetSource`."""
        return self.add("dataset", cls)

    # -- lookup -------------------------------------------------------------------
    def names(self, kind: str) -> list[str]:
        """Registered names of one kind, sorted."""
        return sorted(self._entries[kind])

    def registrations(self, kind: str | None = None) -> list[Registration]:
        """Every registration (of one kind), sorted by kind and name."""
        kinds = [kind] if kind else list(KINDS)
        return [self._entries[k][n] for k in kinds for n in sorted(self._entries[k])]

    def get(self, kind: str, name: str) -> type:
        """The class registered as ``name`` of ``kind``.

        Raises
        ------
        PluginNotFoundError
            Listing the known names, and any plugin that failed to load.
        """
        if kind not in KINDS:
            raise PluginNotFoundError(f"unknown plugin kind {kind!r}; kinds are {sorted(KINDS)}")
        entry = self._entries[kind].get(name)
        if entry is None:
            message = f"no {kind} named {name!r}; known: {', '.join(self.names(kind)) or 'none'}"
            if self.failures:
                failed = ", ".join(f"{f.plugin} ({f.error})" for f in self.failures)
                message += f". Plugins that failed to load: {failed}"
            raise PluginNotFoundError(message)
        return entry.cls

    def registration(self, kind: str, name: str) -> Registration:
        """The :class:`Registration` of ``name`` (raises like :meth:`get`)."""
        self.get(kind, name)
        return self._entries[kind][name]

    def create(self, kind: str, name: str, **options: Any) -> Any:
        """An instance of ``name`` built with ``options``; it resolves other plugins through this registry.

        Unknown options raise TypeError naming the plugin.
        """
        cls = self.get(kind, name)
        try:
            instance = cls(**options)
        except TypeError as error:
            raise TypeError(f"{kind} {name!r}: {error}") from error
        instance.registry = self
        return instance

    def record_failure(self, plugin: str, error: BaseException) -> LoadFailure:
        """Record (and warn about) a plugin that failed to import or register."""
        _, distribution, version, _ = self._current
        failure = LoadFailure(plugin, distribution, version, f"{type(error).__name__}: {error}")
        self.failures.append(failure)
        warnings.warn(
            f"psmkit plugin {plugin!r} from {distribution or 'unknown distribution'} {version} "
            f"failed to load and was skipped: {failure.error}",
            PluginLoadWarning,
            stacklevel=3,
        )
        return failure

    # -- plugin loading -------------------------------------------------------------
    def _register_plugin(self, plugin: Any, plugin_name: str, distribution: str, version: str, builtin: bool) -> None:
        """Register ``plugin`` with the plugin manager; pluggy calls its ``psmkit_register`` hook.

        The hook is historic (:func:`load_registry` calls it once with this registry),
        so pluggy calls each plugin's marked implementation as the plugin registers,
        and what it adds is attributed to it. A function named ``psmkit_register``
        without ``@psmkit.hookimpl`` is not a hook: it is not called, and a warning says so.
        """
        manager = self.plugin_manager
        if manager is None:
            raise PluginValidationError("this registry has no plugin manager; build it with psmkit.load_registry()")
        self._current = (plugin_name, distribution, version, builtin)
        try:
            manager.register(plugin, name=plugin_name)
            unmarked = getattr(plugin, "psmkit_register", None)
            if callable(unmarked) and not manager.get_hookcallers(plugin):
                warnings.warn(
                    f"psmkit plugin {plugin_name!r} defines psmkit_register without @psmkit.hookimpl; it is "
                    "not a hook and registers nothing (mark it with @psmkit.hookimpl)",
                    PluginLoadWarning,
                    stacklevel=3,
                )
        finally:
            self._current = ("<direct>", "", "", False)


def _distribution_of(entry_point: metadata.EntryPoint) -> tuple[str, str]:
    dist = getattr(entry_point, "dist", None)
    if dist is None:
        return "", ""
    return str(dist.metadata["Name"]), str(dist.version)


def load_registry(
    autoload: bool | None = None,
    plugins: Iterable[ModuleType | Any] = (),
    block: Iterable[str] = (),
) -> Registry:
    """Build a fresh registry: built-ins, then entry-point plugins, then ``plugins``.

    Parameters
    ----------
    autoload : bool, optional
        Load third-party entry points (default: yes, unless the environment
        variable ``PSMKIT_DISABLE_PLUGIN_AUTOLOAD`` is set).
    plugins : iterable of modules or objects
        Extra plugins to register, e.g. in tests.
    block : iterable of str
        Entry-point names to skip (also from ``PSMKIT_BLOCK_PLUGINS``, comma-separated).

    A third-party plugin that fails to import or register is recorded in
    ``registry.failures`` with a warning; it does not stop the others.
    """
    if autoload is None:
        autoload = not os.environ.get(AUTOLOAD_ENV)
    blocked = set(block) | {b.strip() for b in os.environ.get(BLOCK_ENV, "").split(",") if b.strip()}
    manager = pluggy.PluginManager(hookspecs.PROJECT)
    manager.add_hookspecs(hookspecs)
    registry = Registry(manager)
    # Historic: every plugin registered from now on has its hook called with this registry.
    manager.hook.psmkit_register.call_historic(kwargs={"registry": registry})
    builtin_modules = set()
    for module_name in BUILTIN_PLUGINS:
        module = importlib.import_module(module_name)
        builtin_modules.add(module_name)
        registry._register_plugin(module, module_name, "psmkit", _own_version(), builtin=True)
    if autoload:
        for entry_point in metadata.entry_points(group=hookspecs.PROJECT):
            if entry_point.value in builtin_modules or entry_point.name in blocked:
                continue
            distribution, version = _distribution_of(entry_point)
            try:
                plugin = entry_point.load()
                registry._register_plugin(plugin, entry_point.name, distribution, version, builtin=False)
            except KeyboardInterrupt:
                raise
            except BaseException as error:  # a broken plugin (even one that exits) must not break unrelated runs
                _forget(manager, entry_point.name)
                registry._current = (entry_point.name, distribution, version, False)
                registry.record_failure(entry_point.name, error)
                registry._current = ("<direct>", "", "", False)
    for index, plugin in enumerate(plugins):
        plugin_name = getattr(plugin, "__name__", f"plugin{index}")
        registry._register_plugin(plugin, plugin_name, "", "", builtin=False)
    manager.check_pending()
    return registry


def _forget(manager: pluggy.PluginManager, plugin_name: str) -> None:
    """Unregister a plugin whose hook failed, so the manager does not list it as loaded."""
    plugin = manager.get_plugin(plugin_name)
    if plugin is not None:
        manager.unregister(plugin)


def _own_version() -> str:
    try:
        return metadata.version("psmkit")
    except metadata.PackageNotFoundError:
        return "0+unknown"
