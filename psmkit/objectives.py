"""Basis objectives written against characteristics, with exact quadrature.

The computations every basis shares live here, once:

- :func:`basis_integral` / :func:`basis_integrals`: the expert side
  ``J_b = integral over an interval of (g(x) - v(x))^2 dx`` by composite
  Gauss-Legendre quadrature (one basis, or many evaluated with one call of the residual);
- :func:`characteristic_quadratic`: the model side, ``(L, r)`` with
  ``integral (f(x) - v(x))^2 dx = ||L p - r||^2`` for ``f(x) = A(x) p + b(x)``;
- :func:`shrunk_spread`: the leave-one-out spread of each basis over training
  demonstrations, shrunk towards its group's mean.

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

from collections.abc import Callable, Sequence
from typing import Any, ClassVar

import numpy as np

from psmkit.demonstration import Demonstration
from psmkit.errors import ConfigError
from psmkit.interfaces import Basis, BasisObjective, CharacteristicSpace

__all__ = [
    "CharacteristicObjective",
    "segment_quadrature",
    "basis_integral",
    "basis_integrals",
    "characteristic_quadratic",
    "shrunk_spread",
    "expert_quadrature",
    "QUADRATURE_NODES",
    "EXPERT_PANELS",
]

#: Gauss-Legendre nodes per interval: exact for polynomials up to degree 15.
QUADRATURE_NODES = 8
_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(QUADRATURE_NODES)

#: ``x -> residual``: phases, shape (m,), to residuals ``g(x) - v(x)``, shape (m,).
Residual = Callable[[np.ndarray], np.ndarray]


def segment_quadrature(low: float, high: float) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre nodes and weights on ``[low, high]`` (empty weights if high <= low)."""
    if high <= low:
        return np.full(QUADRATURE_NODES, low), np.zeros(QUADRATURE_NODES)
    half = 0.5 * (high - low)
    return low + half * (_GL_NODES + 1.0), half * _GL_WEIGHTS


#: Panels of the composite rule of the expert side: a demonstration's characteristic comes from
#: sampled signals (kinks between samples, where its own range ends), on which one 8-node rule
#: per segment errs by up to a quarter; 8 panels of 8 nodes hold the error under 1e-3.
EXPERT_PANELS = 8


def expert_quadrature(low: float, high: float, panels: int = EXPERT_PANELS) -> tuple[np.ndarray, np.ndarray]:
    """Composite Gauss-Legendre nodes and weights on ``[low, high]``: ``panels`` equal panels of
    :data:`QUADRATURE_NODES` nodes (empty weights if high <= low)."""
    if high <= low:
        return np.full(QUADRATURE_NODES * panels, low), np.zeros(QUADRATURE_NODES * panels)
    edges = np.linspace(low, high, panels + 1)
    half = 0.5 * np.diff(edges)
    nodes = (edges[:-1, None] + half[:, None] * (_GL_NODES[None, :] + 1.0)).ravel()
    return nodes, (half[:, None] * _GL_WEIGHTS[None, :]).ravel()


def basis_integrals(residual: Residual, intervals: Sequence[Sequence[tuple[float, float]]]) -> np.ndarray:
    """``integral (g - v)^2 dx`` for several bases, with one call of ``residual``.

    Parameters
    ----------
    residual : callable
        ``x -> g(x) - v(x)``, phases shape (m,) to shape (m,).
    intervals : sequence of K sequences of ``(low, high)``
        The pieces each basis integrates over (empty pieces and empty lists give 0).

    Returns
    -------
    array, shape (K,)
    """
    nodes, weights, owner = [], [], []
    for index, pieces in enumerate(intervals):
        for low, high in pieces:
            if high <= low:
                continue
            x, w = expert_quadrature(low, high)
            nodes.append(x)
            weights.append(w)
            owner.append(np.full(x.size, index))
    if not nodes:
        return np.zeros(len(intervals))
    values = np.asarray(residual(np.concatenate(nodes)), dtype=float)
    owner = np.concatenate(owner)
    weights = np.concatenate(weights)
    # one dot product per basis (not a scatter-add): the same sum, in the same order, for one interval
    return np.array([weights[owner == k] @ values[owner == k] ** 2 for k in range(len(intervals))])


def basis_integral(residual: Residual, low: float, high: float) -> float:
    """``integral over [low, high] of (g - v)^2 dx`` (0 for an empty interval)."""
    return float(basis_integrals(residual, [[(low, high)]])[0])


def characteristic_quadratic(
    space: CharacteristicSpace,
    characteristic: str,
    dim: int | None,
    low: float,
    high: float,
    target: Residual,
) -> tuple[np.ndarray, np.ndarray]:
    """``(L, r)`` with ``integral over [low, high] of (f(x) - target(x))^2 dx = ||L p - r||^2``.

    ``f(x) = A(x) p + b(x)`` is the model's characteristic (``space.model_map``);
    L has shape (QUADRATURE_NODES, P), r shape (QUADRATURE_NODES,) (zero rows on an empty interval).
    """
    nodes, weights = segment_quadrature(low, high)
    A, b = space.model_map(characteristic, dim, nodes)
    root = np.sqrt(weights)
    return root[:, None] * A, root * (target(nodes) - b)


def shrunk_spread(values: np.ndarray, groups: Sequence[str], shrinkage: float) -> np.ndarray:
    """Per-basis spread from leave-one-out values, shrunk towards each group's mean spread.

    Parameters
    ----------
    values : array, shape (N, K)
        ``J_b(d)`` of each training demonstration against the mean of the others.
    groups : sequence of K group names
    shrinkage : float in [0, 1]
        0 keeps each basis' own mean; 1 gives every basis its group's mean (a few
        demonstrations give noisy spreads).

    Returns
    -------
    array, shape (K,)
    """
    raw = np.asarray(values, dtype=float).mean(axis=0)
    names = np.asarray(groups)
    shrunk = raw.copy()
    for group in set(groups):
        members = names == group
        shrunk[members] = (1 - shrinkage) * raw[members] + shrinkage * raw[members].mean()
    return shrunk


class CharacteristicObjective(BasisObjective):
    """``J_b = integral over segment j of (f(x) - v(x))^2 dx`` for one characteristic f.

    Parameters
    ----------
    desired : "zero", "expert", float or sequence of float
        The desired value v (see the module docstring).
    """

    #: The characteristic this family integrates (a key of ``space.characteristics()``).
    characteristic: ClassVar[str] = ""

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

    @property
    def desires_expert_mean(self) -> bool:
        return isinstance(self.desired, str) and self.desired == "expert"

    @property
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
        return np.asarray(space.pose_to_characteristic(self.characteristic, values), dtype=float)

    def desired_values(self, basis: Basis, x: np.ndarray) -> np.ndarray:
        """``v(x)`` for one basis at phases ``x``, shape (len(x),)."""
        if self._space is None:
            raise ConfigError(f"objective {self.name!r} is used before fit()")
        if self._constant is not None:
            return np.full(np.shape(x), self._constant[basis.dim or 0])
        curves = [self._space.expert_values(d, self.characteristic, basis.dim, x) for d in self._training]
        return np.mean(curves, axis=0)

    def expert_desired(self, basis: Basis, space: CharacteristicSpace, x: np.ndarray) -> np.ndarray:
        """The space's tabulated desired value, the one the model side (the QP) uses."""
        return space.desired(basis, x)
