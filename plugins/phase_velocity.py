"""Constraint-set plugin ``phase_velocity_limit``: ``xdot <= v_max``.

Linear in the timing parameters as ``xdot^2 <= v_max^2``, imposed on the
model's phase grid (and verified on a finer one after each solve). A model
with expert timing targets scales them by ``lambda = v_max^2 / max xdot^2``
(an exact uniform time stretch by ``1/sqrt(lambda)``) instead of letting the
arm crawl near the goal; it reads the limit from :meth:`max_phase_speed`.
The joint-space path is untouched: the limit binds only the timing block.
Models without a characteristic space (dmp, gmm) honour it the
``phase_speed`` way: a uniform time stretch to ``max_phase_speed()``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from psmkit.errors import ConfigError
from psmkit.interfaces import CharacteristicSpace, ConstraintSet, LinearConstraints

__all__ = ["PhaseVelocityLimit", "register"]


class PhaseVelocityLimit(ConstraintSet):
    """``xdot <= v_max`` [rad/s] over the movement.

    Parameters
    ----------
    v_max : float
        Largest phase speed [rad/s]; the reference experiment uses sqrt(2).
    """

    name = "phase_velocity_limit"
    honoured_by = frozenset({"rows", "phase_speed"})

    def __init__(self, v_max: float = float(np.sqrt(2.0))) -> None:
        if not np.isfinite(v_max) or v_max <= 0:
            raise ConfigError(f"phase_velocity_limit: v_max must be a positive speed in rad/s, got {v_max}")
        self.v_max = float(v_max)

    def max_phase_speed(self) -> float:
        """The limit [rad/s], for models that scale their timing or stretch time uniformly."""
        return self.v_max

    def build(self, space: CharacteristicSpace, context: dict[str, Any]) -> LinearConstraints:
        grid = np.asarray(context["grid"], dtype=float)
        A, b = space.model_map("kinetic_energy", None, grid)
        labels = [f"phase speed <= {self.v_max:.4g} rad/s at x={x:.6g}" for x in grid]
        return LinearConstraints(A, np.full(grid.size, -np.inf), self.v_max**2 - b, labels, self.name, phases=grid)

    def __repr__(self) -> str:
        return f"PhaseVelocityLimit(v_max={self.v_max:.4g} rad/s)"


def register(registry: Any) -> None:
    """Register the constraint set."""
    registry.add_constraint(PhaseVelocityLimit)
