"""The composed config's default components as plain data, read without Hydra.

``psmkit.DEFAULTS`` (the Python API's defaults) comes from here, so the API
and the command line default to the same plugins with the same options, and
the core never names a plugin itself.
"""

from __future__ import annotations

from importlib import resources
from typing import Any

import yaml

__all__ = ["COMPONENT_GROUPS", "component_defaults"]

#: The config groups that name the components of a training run, and its data.
COMPONENT_GROUPS: tuple[str, ...] = ("model", "objectives", "learner", "evaluator", "constraints", "dataset")


def component_defaults() -> dict[str, Any]:
    """``{group: the default option file of that group}`` for :data:`COMPONENT_GROUPS`.

    The default of each group is the one ``config.yaml`` lists in its defaults
    list; its file is read with ``yaml.safe_load`` (plain data, nothing runs).
    """
    root = resources.files(__package__)
    primary = yaml.safe_load(root.joinpath("config.yaml").read_text())
    chosen: dict[str, str] = {}
    for entry in primary.get("defaults", []):
        if isinstance(entry, dict):
            chosen.update({str(k): str(v) for k, v in entry.items()})
    return {
        group: yaml.safe_load(root.joinpath(group, f"{chosen[group]}.yaml").read_text())
        for group in COMPONENT_GROUPS
    }
