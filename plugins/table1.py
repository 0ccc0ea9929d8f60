"""Basis-objective plugin ``table1``: the basis objectives of Table I and their companions.

Each family gives one basis per segment (and, for lateral characteristics,
per lateral dimension): ``J_b = integral over segment j of (f(x) - v(x))^2 dx``.

========================  ==================  ==============================
objective                 characteristic f    Table I desired value
========================  ==================  ==============================
``effort``                u, phase accel.     0
``kinetic_energy``        xdot^2              0
``discomfort``            position q'_i       the neutral pose q^N
``direction``             dq'_i/dx            (completes the reference set)
``curvature``             d2q'_i/dx2          (completes the reference set)
========================  ==================  ==============================

Every family takes ``desired``: ``"zero"``, a number, a joint-space pose (for
discomfort), or ``"expert"`` (the mean of the training demonstrations). The
configs ``objectives/paper.yaml`` (the published choice) and
``objectives/table1.yaml`` (expert desired values, the default: with zero
targets the timing collapses, see docs/concepts.md) compose them.
"""

from __future__ import annotations

from typing import Any

from psmkit.objectives import CharacteristicObjective

__all__ = ["Effort", "KineticEnergy", "Discomfort", "Direction", "Curvature", "register"]


class Effort(CharacteristicObjective):
    """Control effort: the phase acceleration u(x)."""

    name = "effort"
    group = "effort"
    characteristic = "effort"


class KineticEnergy(CharacteristicObjective):
    """Kinetic energy of a unit point mass along the phase: xdot^2(x)."""

    name = "kinetic_energy"
    group = "kinetic_energy"
    characteristic = "kinetic_energy"


class Discomfort(CharacteristicObjective):
    """Distance of the lateral position from a desired pose (the neutral pose ``q^N`` in Table I)."""

    name = "discomfort"
    group = "position"
    characteristic = "position"

    def __init__(self, desired: Any = "expert") -> None:
        super().__init__(desired)


class Direction(CharacteristicObjective):
    """Movement direction dq'_i/dx of each lateral coordinate."""

    name = "direction"
    group = "direction"
    characteristic = "direction"


class Curvature(CharacteristicObjective):
    """Path curvature d2q'_i/dx2 of each lateral coordinate."""

    name = "curvature"
    group = "curvature"
    characteristic = "curvature"


def register(registry: Any) -> None:
    """Register the Table I objective families."""
    for family in (Effort, KineticEnergy, Discomfort, Direction, Curvature):
        registry.add_objective(family)
