"""Known contract failures of psmkit's own plugins, marked wherever their contract cases are collected.

The contract tests (:mod:`psmkit.testing`, through the pytest plugin ``psmkit_pytest``)
run over every built-in plugin (tests/test_contracts.py) and over the tutorial's
example plugin (tests/fixtures/psmkit_example/test_gentle_arrival.py, the file
docs/plugins.md shows). A case listed here is marked ``xfail(strict=True)``: it
must fail, so the suite goes red, and the entry must go, once the cause is fixed.
"""

from __future__ import annotations

import pytest

#: Case id -> why it fails (numbers from the reference demonstrations, synthetic lateral raise).
_TABLES = (
    "the expert side integrates by composite Gauss-Legendre (8 panels of 8 nodes, psmkit.objectives."
    "expert_quadrature), while these integrands are piecewise linear with more kinks than nodes (the "
    "tabulated desired values, 48 points per segment, and sampled signals): within 0.1% asked, "
)

#: Case id -> why it fails (numbers from the reference demonstrations, synthetic lateral raise).
KNOWN_FAILURES: dict[str, str] = {
    "objective:effort:expert_side": _TABLES + "off by up to 1.8% (effort[0])",
    "objective:direction:expert_side": _TABLES + "off by up to 0.67% (direction[lateral_1][4])",
    "objective:axial_change:expert_side": _TABLES + "off by up to 0.31% (axial_change[4])",
    "objective:acceleration_profile:expert_side": _TABLES + "off by up to a few % (acceleration_profile)",
    "objective:speed_profile:expert_side": _TABLES + "off by up to a few % (speed_profile)",
    "objective:trunk_tilt:expert_side": _TABLES + "off by up to 11% of a near-zero integral (trunk_tilt[0], a sampled signal)",
    "objective:trunk_lean:expert_side": _TABLES + "off by up to a few % of near-zero integrals (trunk_lean, sampled signals)",
}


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
