"""Basis objectives written against characteristics, with exact quadrature.

:class:`CharacteristicObjective` is the base of every basis objective that
integrates one trajectory characteristic of a :class:`~psmkit.CharacteristicSpace`
(effort, kinetic energy, position, direction, curvature, or one a plugin's
model adds): one basis per segment and, for per-dimension characteristics,
per dimension. A subclass sets ``name``, ``group`` and ``characteristic``.

Desired values ``v(x)``
-----------------------
``desired`` is ``"zero"``, a number, a list of numbers (one per joint, a
pose in joint space such as the neutral pose ``q^N`` for discomfort; it is
transformed into the model's coordinates), or ``"expert"``: the mean of the
training demonstrations' own characteristic as a function of the phase.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np

from psmkit.demonstration import Demonstration
from psmkit.errors import ConfigError
from psmkit.interfaces import Basis, BasisObjective, CharacteristicSpace

__all__ = ["CharacteristicObjective", "segment_quadrature"]

#: Gauss-Legendre nodes per segment: exact for polynomials up to degree 15.
QUADRATURE_NODES = 8
_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(QUADRATURE_NODES)


def segment_quadrature(low: float, high: float) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre nodes and weights on ``[low, high]`` (empty weights if high <= low)."""
    if high <= low:
        return np.full(QUADRATURE_NODES, low), np.zeros(QUADRATURE_NODES)
    half = 0.5 * (high - low)
    return low + half * (_GL_NODES + 1.0), half * _GL_WEIGHTS


class CharacteristicObjective(BasisObjective):
    """``J_b = integral over segment j of (f(x) - v(x))^2 dx`` for one characteristic f.

    Parameters
    ----------
    desired : "zero", "expert", float or sequence of float
        The desired value v (see the module docstring).
    """

    #: The characteristic this family integrates (a key of ``space.characteristics()``).
    characteristic: ClassVar[str] = ""
    #: Whether the robot reproduces this characteristic (False: evaluation-only).
    model_side: ClassVar[bool] = True

    def __init__(self, desired: Any = "zero") -> None:
        if isinstance(desired, str) and desired not in ("zero", "expert"):
            raise ConfigError(
                f"objective {self.name!r}: desired must be 'zero', 'expert', a number or a "
                f"list of numbers, got {desired!r}"
            )
        self.desired = desired
        self._space: CharacteristicSpace | None = None
        self._training: list[Demonstration] = []
        self._constant: np.ndarray | None = None

    def options(self) -> dict[str, Any]:
        """The options that rebuild this family."""
        desired = self.desired
        if isinstance(desired, np.ndarray):
            desired = desired.tolist()
        return {"desired": desired}

    def fit(self, space: CharacteristicSpace, demos: Sequence[Demonstration]) -> list[Basis]:
        known = space.characteristics()
        if self.characteristic not in known:
            raise ConfigError(
                f"objective {self.name!r} needs the characteristic {self.characteristic!r}, which "
                f"this model does not have; it has {sorted(known)}"
            )
        self._space = space
        self._training = list(demos)
        per_dim = known[self.characteristic]
        self._constant = self._constant_value(space, per_dim)
        dims: list[int | None] = list(range(len(space.dimension_names))) if per_dim else [None]
        bases = []
        for dim in dims:
            for segment in range(space.n_segments):
                suffix = f"[{space.dimension_names[dim]}]" if dim is not None else ""
                bases.append(
                    Basis(
                        name=f"{self.name}{suffix}[{segment}]",
                        group=self.group or self.name,
                        characteristic=self.characteristic,
                        segment=segment,
                        dim=dim,
                        model_side=self.model_side,
                    )
                )
        return bases

    def _constant_value(self, space: CharacteristicSpace, per_dim: bool) -> np.ndarray | None:
        if isinstance(self.desired, str):
            return np.zeros(len(space.dimension_names) if per_dim else 1) if self.desired == "zero" else None
        values = np.atleast_1d(np.asarray(self.desired, dtype=float))
        if values.size == 1:
            return np.full(len(space.dimension_names) if per_dim else 1, float(values[0]))
        convert = getattr(space, "pose_to_characteristic", None)
        if convert is None:
            raise ConfigError(f"objective {self.name!r}: this model cannot take a pose as desired value")
        return np.asarray(convert(self.characteristic, values), dtype=float)

    def desired_values(self, basis: Basis, x: np.ndarray) -> np.ndarray:
        """``v(x)`` for one basis at phases ``x``, shape (len(x),)."""
        if self._space is None:
            raise ConfigError(f"objective {self.name!r} is used before fit()")
        if self._constant is not None:
            return np.full(np.shape(x), self._constant[basis.dim or 0])
        curves = [self._space.expert_values(d, self.characteristic, basis.dim, x) for d in self._training]
        return np.mean(curves, axis=0)

    def expert_value(
        self,
        basis: Basis,
        space: CharacteristicSpace,
        demo: Demonstration,
        domain: tuple[float, float] | None = None,
    ) -> float:
        low, high = space.segment_domain(basis.segment, demo=demo, domain=domain)
        nodes, weights = segment_quadrature(low, high)
        if not weights.any():
            return 0.0
        residual = space.expert_values(demo, self.characteristic, basis.dim, nodes) - space.desired(basis, nodes)
        return float(weights @ residual**2)

    def model_quadratic(self, basis: Basis, space: CharacteristicSpace) -> tuple[np.ndarray, np.ndarray] | None:
        if not self.model_side:
            return None
        low, high = space.segment_domain(basis.segment)
        nodes, weights = segment_quadrature(low, high)
        A, b = space.model_map(self.characteristic, basis.dim, nodes)
        root = np.sqrt(weights)
        return root[:, None] * A, root * (space.desired(basis, nodes) - b)
