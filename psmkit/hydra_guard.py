"""Hydra composes configs for psmkit only through a loader that refuses unsafe entries.

Hydra instantiates ``hydra.callbacks``, configures logging from
``hydra.job_logging`` and sets ``hydra.job.env_set`` right after composing
a config, before psmkit's task sees it; a check in the task is too late.
:class:`GuardedConfigLoader` is Hydra's own config loader with
:func:`psmkit.config_guard.unsafe_entries` applied to every config file as
it is loaded (so the message names the file) and to every composed config
(the command line's overrides included, and each job of a sweep, which
Hydra composes through the same loader).

:func:`guarded` installs it for the duration of one Hydra app call. It
replaces the loader class that ``hydra._internal.hydra`` builds its
``Hydra`` with; if a Hydra version no longer has that name, the guard
refuses to run rather than run unguarded.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from typing import Any

import hydra._internal.hydra as hydra_internal
from hydra._internal.config_loader_impl import ConfigLoaderImpl
from hydra.errors import CompactHydraException, HydraException
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from psmkit.config_guard import unsafe_entries
from psmkit.errors import ConfigError, UnsafeConfigError

__all__ = ["CompositionError", "RefusedConfigError", "GuardedConfigLoader", "check_config", "guarded", "resolved"]


class RefusedConfigError(UnsafeConfigError, CompactHydraException):
    """An unsafe config; Hydra prints a compact exception's message without a traceback."""


class CompositionError(ConfigError, CompactHydraException):
    """Overrides Hydra cannot compose (``evaluator=null``), reported in one line."""


def _composition_error(error: Exception, overrides: list[str]) -> CompositionError:
    message = str(error).replace("\n", " ")
    if "Got NoneType" in message:
        nulls = [o for o in overrides if o.split("=", 1)[-1].strip().lower() in ("null", "none", "~")]
        groups = [o.split("=", 1)[0].lstrip("+") for o in nulls] or ["<group>"]
        hint = ", ".join(f"'~{group}'" for group in groups)
        return CompositionError(
            f"{', '.join(nulls) or 'an override'}: a config group takes the name of one of its options, not null; "
            f"to go without it, remove the group with {hint} (psmkit plugins lists the options)"
        )
    return CompositionError(f"the overrides {overrides} do not compose: {message}")


def check_config(config: Any, source: str) -> None:
    """Raise :class:`RefusedConfigError` if ``config`` (a DictConfig or plain dict) is unsafe."""
    if isinstance(config, DictConfig):
        config = OmegaConf.to_container(config, resolve=False)
    if not isinstance(config, dict):
        return
    problems = unsafe_entries(config)
    if problems:
        details = "; ".join(problems)
        raise RefusedConfigError(f"psmkit refused the config {source}: {details}")


def resolved(config: DictConfig) -> dict[str, Any]:
    """The job config as plain containers, interpolations resolved.

    Raises
    ------
    ConfigError
        For an interpolation that does not resolve (``${oc.env:NOPE}``, a
        missing key), which would otherwise end the command with a traceback.
    """
    try:
        plain = OmegaConf.to_container(config, resolve=True)
    except OmegaConfBaseException as error:
        raise ConfigError(f"the config does not resolve: {error}".replace("\n", " ")) from None
    if not isinstance(plain, dict):  # pragma: no cover - a primary config is a mapping
        raise ConfigError(f"the config is a {type(plain).__name__}, not a mapping")
    return plain


class GuardedConfigLoader(ConfigLoaderImpl):
    """Hydra's config loader, refusing files and compositions that would run code."""

    def _load_single_config(self, default: Any, repo: Any) -> Any:
        result = super()._load_single_config(default=default, repo=repo)
        check_config(result.config, f"file {default.config_path}.yaml in {result.path}")
        return result

    def load_configuration(self, *args: Any, **kwargs: Any) -> DictConfig:
        overrides = kwargs.get("overrides", args[1] if len(args) > 1 else [])
        try:
            config = super().load_configuration(*args, **kwargs)
        except HydraException:
            raise
        except (ValueError, TypeError) as error:  # Hydra would print these with a full traceback
            raise _composition_error(error, list(overrides)) from None
        check_config(config, f"composed with the overrides {list(overrides)}")
        return config


@contextlib.contextmanager
def guarded() -> Iterator[None]:
    """Within the block, every ``Hydra`` built by ``hydra.main`` composes through the guard.

    Raises
    ------
    ConfigError
        If this Hydra version builds its loader differently (the guard would not hold).
    """
    original = getattr(hydra_internal, "ConfigLoaderImpl", None)
    if original is not ConfigLoaderImpl:
        raise ConfigError(
            "psmkit's config guard does not recognise this Hydra version "
            "(hydra._internal.hydra.ConfigLoaderImpl is missing or replaced); refusing to compose "
            "configs unguarded. Install hydra-core 1.3"
        )
    hydra_internal.ConfigLoaderImpl = GuardedConfigLoader
    try:
        yield
    finally:
        hydra_internal.ConfigLoaderImpl = original
