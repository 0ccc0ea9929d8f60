"""Hook specifications: the contract between psmkit and its plugins.

A plugin is a module (or object) with functions marked ``@psmkit.hookimpl``,
made known through an entry point of group ``psmkit`` in its distribution::

    [project.entry-points.psmkit]
    my_plugin = "my_package.psmkit_plugin"

and in ``my_package/psmkit_plugin.py``::

    import psmkit

    @psmkit.hookimpl
    def psmkit_register(registry):
        registry.add_objective(MyObjective)   # MyObjective.name is the config name
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import pluggy

if TYPE_CHECKING:
    from psmkit.registry import Registry

PROJECT = "psmkit"

hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)


@hookspec(historic=True)
def psmkit_register(registry: Registry) -> None:
    """Register implementations with ``registry.add_model``, ``add_objective``,
    ``add_constraint``, ``add_evaluator``, ``add_learner`` and ``add_dataset``.

    Each class names itself through its ``name`` class attribute; the registry
    checks its base class, that it is not abstract, and that the name is new.
    Only a function marked ``@psmkit.hookimpl`` is a hook; pluggy calls it once,
    when the plugin registers (the hook is historic).
    """
