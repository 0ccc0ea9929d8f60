"""Basis objectives written against characteristics, with exact quadrature.

The computations every basis shares live here, once:

- :func:`basis_integral` / :func:`basis_integrals`: the expert side
  ``J_b = integral over an interval of (g(x) - v(x))^2 dx`` by composite
  Gauss-Legendre quadrature cut at the integrand's breakpoints, exact for a
  piecewise polynomial (one basis, or many evaluated with one call of the residual);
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

import functools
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
    "PIECE_NODES",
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


#: Panels of the composite rule of the expert side: at least this many equal panels per
#: interval, each cut further at the integrand's breakpoints (:func:`expert_quadrature`).
EXPERT_PANELS = 8
#: Gauss-Legendre nodes per piece of an interval cut at breakpoints: exact for polynomials up to
#: degree 7 between them (a cubic spline against a piecewise linear table, squared, has degree 6).
#: An interval without breakpoints keeps :data:`QUADRATURE_NODES` per panel.
PIECE_NODES = 4
_PIECE_NODES, _PIECE_WEIGHTS = np.polynomial.legendre.leggauss(PIECE_NODES)


def _sorted_breaks(breaks: Sequence[float] | np.ndarray | None) -> np.ndarray:
    if breaks is None:
        return np.zeros(0)
    breaks = np.asarray(breaks, dtype=float).ravel()
    return np.unique(breaks[np.isfinite(breaks)])


def _expert_rule(
    intervals: Sequence[Sequence[tuple[float, float]]], breaks: np.ndarray, panels: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(nodes, weights, owner)`` of the composite rule over every basis' intervals.

    Each interval is cut into ``panels`` equal panels and, further, at every break strictly
    inside it. An interval with no break inside gets :data:`QUADRATURE_NODES` nodes per panel
    (the rule for a smooth integrand), one with breaks :data:`PIECE_NODES` per piece (exact for
    an integrand polynomial of degree up to 7 between them). Empty intervals give no nodes.
    The arrays are read-only: a grader asks for the same rule for several characteristics of a
    demonstration (the same segments and breaks), so the last few are kept.
    """
    flat = tuple((float(a), float(b), k) for k, pieces in enumerate(intervals) for a, b in pieces if b > a)
    return _cached_rule(flat, breaks.tobytes(), int(panels))


@functools.lru_cache(maxsize=32)
def _cached_rule(flat: tuple[tuple[float, float, int], ...], breaks: bytes, panels: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rule = _build_rule(flat, np.frombuffer(breaks, dtype=float), panels)
    for array in rule:
        array.setflags(write=False)
    return rule


def _build_rule(
    flat: tuple[tuple[float, float, int], ...], breaks: np.ndarray, panels: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    if not flat:
        return np.zeros(0), np.zeros(0), np.zeros(0, dtype=int)
    low, high, index = (np.array(column) for column in zip(*flat))
    index = index.astype(int)
    # the breaks strictly inside each interval
    first, last = np.searchsorted(breaks, low, "right"), np.searchsorted(breaks, high, "left")
    count = np.maximum(last - first, 0)
    # the panels' edges as numpy.linspace computes them (an interval without breaks is cut as before)
    edges = np.arange(panels + 1)[None, :] * ((high - low) / panels)[:, None] + low[:, None]
    edges[:, -1] = high
    if count.any():
        left, right, interval = _cut(low, high, edges, breaks, first, count)
    else:
        left, right = edges[:, :-1].ravel(), edges[:, 1:].ravel()
        interval = np.repeat(np.arange(low.size), panels)
    cut = count[interval] > 0
    nodes, weights, owner = [], [], []
    for chosen, unit_nodes, unit_weights in ((~cut, _GL_NODES, _GL_WEIGHTS), (cut, _PIECE_NODES, _PIECE_WEIGHTS)):
        if chosen.any():
            a, half = left[chosen], 0.5 * (right[chosen] - left[chosen])
            nodes.append((a[:, None] + half[:, None] * (unit_nodes[None, :] + 1.0)).ravel())
            weights.append((half[:, None] * unit_weights[None, :]).ravel())
            owner.append(np.repeat(index[interval[chosen]], unit_nodes.size))
    return np.concatenate(nodes), np.concatenate(weights), np.concatenate(owner)


def _cut(
    low: np.ndarray, high: np.ndarray, edges: np.ndarray, breaks: np.ndarray, first: np.ndarray, count: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(left, right, interval)`` of the pieces: the panels' edges and the breaks inside, sorted."""
    order = np.argsort(low, kind="stable")
    if np.all(low[order][1:] >= high[order][:-1]):
        # disjoint intervals (the usual case): one sort, the pieces in the gaps between them dropped
        inside = np.arange(count.sum()) + np.repeat(first - (np.cumsum(count) - count), count)
        points = np.sort(np.concatenate([edges.ravel(), breaks[inside]]))
        left, right = points[:-1], points[1:]
        keep = right > left
        left, right = left[keep], right[keep]
        middle = 0.5 * (left + right)
        sorted_high = high[order]
        position = np.minimum(np.searchsorted(sorted_high, middle), low.size - 1)
        interval = order[position]
        keep = (low[interval] <= middle) & (middle <= high[interval])
        return left[keep], right[keep], interval[keep]
    lefts, rights, intervals = [], [], []
    for i in range(low.size):
        points = np.sort(np.concatenate([edges[i], breaks[first[i] : first[i] + count[i]]]))
        keep = points[1:] > points[:-1]
        lefts.append(points[:-1][keep])
        rights.append(points[1:][keep])
        intervals.append(np.full(int(keep.sum()), i))
    return np.concatenate(lefts), np.concatenate(rights), np.concatenate(intervals)


def expert_quadrature(
    low: float, high: float, panels: int = EXPERT_PANELS, breaks: Sequence[float] | np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Composite Gauss-Legendre nodes and weights on ``[low, high]`` (empty weights if high <= low).

    ``panels`` equal panels of :data:`QUADRATURE_NODES` nodes; with ``breaks`` (phases where
    the integrand may be non-smooth: spline knots, sample phases, the points of a tabulated
    desired value, where a demonstration's range ends) inside the interval, the panels are cut
    further at each and every piece gets :data:`PIECE_NODES` nodes: exact for an integrand
    that is a polynomial of degree up to 7 between consecutive breaks.
    """
    if high <= low:
        return np.full(QUADRATURE_NODES * panels, low), np.zeros(QUADRATURE_NODES * panels)
    nodes, weights, _ = _expert_rule([[(low, high)]], _sorted_breaks(breaks), panels)
    return nodes.copy(), weights.copy()


def basis_integrals(
    residual: Residual,
    intervals: Sequence[Sequence[tuple[float, float]]],
    breaks: Sequence[float] | np.ndarray | None = None,
) -> np.ndarray:
    """``integral (g - v)^2 dx`` for several bases, with one call of ``residual``.

    Parameters
    ----------
    residual : callable
        ``x -> g(x) - v(x)``, phases shape (m,) to shape (m,).
    intervals : sequence of K sequences of ``(low, high)``
        The pieces each basis integrates over (empty pieces and empty lists give 0).
    breaks : array of phases, optional
        Where ``g - v`` may be non-smooth (kinks, jumps, spline knots; see
        :func:`expert_quadrature`): the composite rule cuts its panels there, so that
        a piecewise polynomial integrand is integrated exactly.

    Returns
    -------
    array, shape (K,)
    """
    nodes, weights, owner = _expert_rule(intervals, _sorted_breaks(breaks), EXPERT_PANELS)
    if not nodes.size:
        return np.zeros(len(intervals))
    values = np.asarray(residual(nodes), dtype=float)
    # each basis' sum in the order of its own nodes: the same for one interval alone or among others
    return np.bincount(owner, weights * values**2, minlength=len(intervals))


def basis_integral(
    residual: Residual, low: float, high: float, breaks: Sequence[float] | np.ndarray | None = None
) -> float:
    """``integral over [low, high] of (g - v)^2 dx`` (0 for an empty interval; ``breaks`` as
    in :func:`basis_integrals`)."""
    return float(basis_integrals(residual, [[(low, high)]], breaks)[0])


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

    def desired_breakpoints(self, basis: Basis, space: CharacteristicSpace) -> np.ndarray:
        """Where the space's tabulated desired value may be non-smooth (its table's points)."""
        return np.asarray(space.desired_breakpoints(basis), dtype=float)
