"""The built-in psmkit plugins.

Each module in :data:`MODULES` defines its classes and a ``register(registry)``
function; this package's single hook imports and registers them all. The
package is an ordinary plugin: it is listed in ``psmkit.registry.BUILTIN_PLUGINS``
and in the ``psmkit`` entry-point group of psmkit's own distribution, exactly
as a third-party plugin would be (see docs/plugins.md).
"""

from __future__ import annotations

import importlib

import psmkit

#: Built-in plugin modules, registered in this order.
MODULES: tuple[str, ...] = (
    "psm",
    "table1",
    "phase_velocity",
    "robot_limits",
    "learners",
    "learners_ioc",
    "grading_families",
    "anatomy",
    "synthetic",
    "dataset_files",
    "dataset_uiprmd",
    "dataset_c3d",
    "dmp",
    "gmm",
    "dtw",
)


@psmkit.hookimpl
def psmkit_register(registry: psmkit.Registry) -> None:
    """Register every built-in plugin module.

    A module that fails to import or register is recorded in
    ``registry.failures`` (with a warning) like a broken third-party plugin, so
    one defect does not take every other built-in down with it.
    """
    for module_name in MODULES:
        try:
            module = importlib.import_module(f"{__name__}.{module_name}")
            module.register(registry)
        except Exception as error:  # noqa: BLE001 - reported, not swallowed
            registry.record_failure(f"{__name__}.{module_name}", error)
