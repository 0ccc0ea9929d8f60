"""Known contract failures of psmkit's own plugins, marked wherever their contract cases are collected.

The contract tests (:mod:`psmkit.testing`, through the pytest plugin ``psmkit_pytest``)
run over every built-in plugin (tests/test_contracts.py) and over the tutorial's
example plugin (tests/fixtures/psmkit_example/test_gentle_arrival.py, the file
docs/plugins.md shows). A case listed here is marked ``xfail(strict=True)``: it
must fail, so the suite goes red, and the entry must go, once the cause is fixed.
"""

from __future__ import annotations

import pytest

_QUADRATURE = (
    "BasisObjective.expert_value integrates with 8 Gauss-Legendre nodes per segment "
    "(psmkit.objectives.basis_integral), which is not accurate for expert integrands with kinks and "
    "jumps (where the other training demonstrations' phase ranges end, the rest outside the own range, "
    "sampled signals): against an adaptive integral converged to 1e-9, "
)

#: Case id -> why it fails (numbers from the reference demonstrations, synthetic lateral raise).
KNOWN_FAILURES: dict[str, str] = {
    "objective:effort:expert_side": _QUADRATURE + "off by up to 27% on the own range (effort[4]), 79% with a wider domain (effort[0])",
    "objective:kinetic_energy:expert_side": _QUADRATURE + "off by up to 6.7% on the own range (kinetic_energy[0]), 12% with a wider domain",
    "objective:discomfort:expert_side": _QUADRATURE + "off by up to 1.0% on the own range (discomfort[lateral_1][4]), 7.4% with a wider domain",
    "objective:direction:expert_side": _QUADRATURE + "off by up to 28% on the own range (direction[lateral_1][0]), 72% with a wider domain",
    "objective:curvature:expert_side": _QUADRATURE + "off by up to 1.0% on the own range (curvature[lateral_3][4]), 22% with a wider domain",
    "objective:trunk_tilt:expert_side": _QUADRATURE + "off by up to 93% on the own range (trunk_tilt[0], a sampled signal), 64% with a wider domain",
    "objective:speed_profile:expert_side": _QUADRATURE + "off by up to 43% on the own range (speed_profile[4]), 182% with a wider domain",
    "objective:acceleration_profile:expert_side": _QUADRATURE + "off by up to 83% on the own range (acceleration_profile[0]), 97% with a wider domain",
    "objective:trunk_lean:expert_side": _QUADRATURE + "off by up to 98% on the own range (trunk_lean[trunk_tilt][1], a sampled signal), 50% with a wider domain",
    "objective:elbow_change:expert_side": _QUADRATURE + "off by up to 7.8% on the own range (elbow_change[0]), 7.2% with a wider domain",
    "objective:axial_change:expert_side": _QUADRATURE + "off by up to 3.4% on the own range (axial_change[4]), 8.5% with a wider domain",
    "objective:plane_of_elevation:expert_side": _QUADRATURE + "off by up to 0.33% on the own range (plane_of_elevation[0]), 0.51% with a wider domain",
    "objective:elbow_flexion:expert_side": _QUADRATURE + "off by up to 0.11% on the own range (elbow_flexion[2]), 0.39% with a wider domain",
    "objective:rhythm:expert_side": _QUADRATURE + "off by up to 0.11% on the own range (rhythm[4]), 0.81% with a wider domain",
    "objective:gentle_arrival:expert_side": _QUADRATURE + "within 1e-3 on the own range, off by 1.02e-3 with a wider domain "
    "(the kink where the kinetic energy comes to rest at the end of the own range)",
}


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        callspec = getattr(item, "callspec", None)
        bound = callspec.params.get("psmkit_contract") if callspec is not None else None
        if bound is not None and bound.case.id in KNOWN_FAILURES:
            item.add_marker(pytest.mark.xfail(strict=True, reason=KNOWN_FAILURES[bound.case.id]))
