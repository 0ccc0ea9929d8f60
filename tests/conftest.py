"""Known contract failures of psmkit's own plugins, marked wherever their contract cases are collected.

The contract tests (:mod:`psmkit.testing`, through the pytest plugin ``psmkit_pytest``)
run over every built-in plugin (tests/test_contracts.py) and over the tutorial's
example plugin (tests/fixtures/psmkit_example/test_gentle_arrival.py, the file
docs/plugins.md shows). A case listed here is marked ``xfail(strict=True)``: it
must fail, so the suite goes red, and the entry must go, once the cause is fixed.
"""

from __future__ import annotations

import pytest

#: Case id -> why it fails (none now: the expert side's quadrature cuts its panels at the
#: integrands' breakpoints, so the expert_side cases of effort, direction, axial_change,
#: acceleration_profile, speed_profile, trunk_tilt and trunk_lean that were listed here pass).
KNOWN_FAILURES: dict[str, str] = {}


#: Plugins whose contracts do not apply to the built-in raises, by the test that checks
#: them on demonstrations they apply to instead (their cases there would only say "n/a").
CHECKED_ELSEWHERE: dict[str, str] = {"objective:elevation_hold": "test_rotation_contracts"}


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    kept, deselected = [], []
    for item in items:
        callspec = getattr(item, "callspec", None)
        bound = callspec.params.get("psmkit_contract") if callspec is not None else None
        if bound is not None and bound.case.id in KNOWN_FAILURES:
            item.add_marker(pytest.mark.xfail(strict=True, reason=KNOWN_FAILURES[bound.case.id]))
        plugin = f"{bound.case.kind}:{bound.case.name}" if bound is not None else None
        elsewhere = CHECKED_ELSEWHERE.get(plugin) if plugin else None
        if elsewhere is not None and getattr(item, "originalname", None) == "test_builtin_contracts":
            deselected.append(item)
        else:
            kept.append(item)
    if deselected:
        config.hook.pytest_deselected(items=deselected)
        items[:] = kept
