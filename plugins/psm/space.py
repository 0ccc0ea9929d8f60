"""The PSM's parameter layout and characteristics as linear maps (part of plugin ``psm``).

Notation
--------
n : joints; S : segments; c_0 < ... < c_S : cut points; h_j = c_{j+1} - c_j.
tau = (x - c_j) / h_j : the segment-local phase (outside [0, 1] only when the
    first or last segment is extrapolated past the cut points).
p : parameters, shape (P,) with P = (S + 1) + (n - 1) S order:
    ``p[:S+1]`` the phase acceleration ``u`` at the cut points (u is
    piecewise linear and continuous by construction), then for lateral
    dimension i and segment j the ``order`` coefficients of
    ``q'_{i+2}(x) = sum_d a_{i,j,d} tau^d`` (segment-local monomials, whose
    conditioning does not depend on the phase scale).
E(x) = xdot^2 = E_I + 2 integral_{x_I}^{x} u(y) dy, quadratic on each segment.
"""

from __future__ import annotations

import weakref
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from psmkit.demonstration import Demonstration
from psmkit.errors import ConfigError
from psmkit.interfaces import Basis, CharacteristicSpace
from psmkit.phase import PhaseProfile, PhaseTransform
from psmkit_plugins.psm.expert import CHARACTERISTICS, EXPERT_BANDWIDTH, ExpertCurves

__all__ = ["PSMSpace", "Context"]


@dataclass(frozen=True)
class Context:
    """Start and goal of one optimisation, in phase terms."""

    x_start: float
    x_goal: float
    energy_start: float
    timing_scale: float = 1.0
    #: (r0, r1): the phase range the timing targets were learned on; the targets are
    #: mapped onto [x_start, x_goal] as the same motion over a longer or shorter range.
    reference_range: tuple[float, float] | None = None
    #: (c_start, c_goal, width): how far the (mapped, scaled) xdot^2 target lies above the plan's
    #: own start and goal value, and the phase width over which the timing targets are blended
    #: onto those values (see :meth:`PSMSpace.with_timing_ends`).
    timing_ends: tuple[float, float, float] | None = None
    #: (a, b), each shape (n - 1,): how far the reproduction's start (goal) lies from the expert
    #: path in each lateral coordinate [rad]; the expert path targets are moved by
    #: ``a + (b - a) s``, ``s`` the fraction of the phase range (see :meth:`PSMSpace.with_path_anchors`).
    path_anchors: tuple[tuple[float, ...], tuple[float, ...]] | None = None


class PSMSpace(CharacteristicSpace):
    """Characteristic maps of a PSM with fixed phase transform and polynomial order.

    Parameters
    ----------
    transform : PhaseTransform
        Principal axes and cut points.
    order : int
        Coefficients per segment of each lateral polynomial (4: cubic).
    expert_bandwidth : float
        Smoothing bandwidth of the expert curves, a fraction of each
        demonstration's own phase range (see :class:`ExpertCurves`).
    """

    def __init__(self, transform: PhaseTransform, order: int, expert_bandwidth: float = EXPERT_BANDWIDTH) -> None:
        if order < 2:
            raise ConfigError(f"polynomial order (number of coefficients) must be at least 2, got {order}")
        if not 0 < expert_bandwidth < 1:
            raise ConfigError(
                f"expert_bandwidth is a fraction of the phase range in (0, 1), got {expert_bandwidth}"
            )
        self.expert_bandwidth = float(expert_bandwidth)
        self.transform = transform
        self.order = int(order)
        self.cut_points = np.asarray(transform.cut_points, dtype=float)
        self.dimension_names = tuple(f"lateral_{i + 1}" for i in range(transform.n_joints - 1))
        # Fixed by the cut points: segment widths, and the rows of U at each cut point (the
        # integral of u over every whole segment before it), so the maps need no Python loops.
        self._widths = np.diff(self.cut_points)
        # searchsorted on the interior cut points gives the segment already clipped to 0..S-1
        self._interior = self.cut_points[1:-1].copy()
        self._powers = np.arange(self.order)
        self._start_rows: tuple[float, np.ndarray] | None = None
        # per derivative (position, direction, curvature): the monomials' factors and exponents
        powers = np.arange(self.order)
        self._monomials = []
        for derivative in range(3):
            factor = np.ones(self.order)
            for k in range(derivative):
                factor = factor * np.maximum(powers - k, 0)
            self._monomials.append((factor, np.maximum(powers - derivative, 0)))
        self._cut_integrals = np.zeros((self.cut_points.size, self.cut_points.size))
        for j in range(1, self.cut_points.size):
            self._cut_integrals[j] = self._cut_integrals[j - 1]
            self._cut_integrals[j, j - 1] += 0.5 * self._widths[j - 1]
            self._cut_integrals[j, j] += 0.5 * self._widths[j - 1]
        self.context: Context | None = None
        self._curves: weakref.WeakKeyDictionary[Demonstration, ExpertCurves] = weakref.WeakKeyDictionary()
        self._profiles: weakref.WeakKeyDictionary[Demonstration, PhaseProfile] = weakref.WeakKeyDictionary()
        self._desired_grid = np.zeros(0)
        self._desired: dict[str, np.ndarray] = {}
        self._timing_scaled: set[str] = set()
        self._path_anchored: set[str] = set()

    # -- layout ---------------------------------------------------------------------
    @property
    def n_lateral(self) -> int:
        """n - 1."""
        return len(self.dimension_names)

    @property
    def n_timing(self) -> int:
        """S + 1 knot values of u."""
        return self.n_segments + 1

    @property
    def n_params(self) -> int:
        """P."""
        return self.n_timing + self.n_lateral * self.n_segments * self.order

    def lateral_index(self, dim: int, segment: int) -> slice:
        """Columns of the coefficients of one lateral dimension on one segment."""
        start = self.n_timing + (dim * self.n_segments + segment) * self.order
        return slice(start, start + self.order)

    def characteristics(self) -> dict[str, bool]:
        return dict(CHARACTERISTICS)

    def bound(self, x_start: float, x_goal: float, energy_start: float, timing_scale: float = 1.0) -> PSMSpace:
        """A copy bound to one start/goal context (shares curves and desired tables)."""
        return self._with_context(Context(float(x_start), float(x_goal), float(max(energy_start, 0.0)), float(timing_scale)))

    def with_timing_scale(self, scale: float) -> PSMSpace:
        """The same context with timing targets scaled by ``scale`` (a uniform time stretch)."""
        return self._with_context(replace(self._require_context(), timing_scale=float(scale)))

    def with_reference_range(self, low: float, high: float) -> PSMSpace:
        """The same context with timing targets mapped from the phase range [low, high].

        A motion of the same duration over a range shorter or longer by ``1/k``
        has ``xdot^2`` smaller by ``k^2`` and ``u`` by ``k`` at the matching phase
        ``low + k (x - x_start)``, ``k = (high - low) / (x_goal - x_start)``.
        """
        return self._with_context(replace(self._require_context(), reference_range=(float(low), float(high))))

    def with_timing_ends(self, start_excess: float, goal_excess: float, width: float) -> PSMSpace:
        """The same context with the timing targets blended onto the plan's own start and goal speed.

        Expert targets come from recordings that start and end moving; a plan from rest (to rest)
        that follows them would trade its start deficit against the effort target over the whole
        motion. With ``c`` the excess [rad^2/s^2] of the ``xdot^2`` target over the plan's value at
        the start (goal) and ``s = |x - x_end| / width < 1``: ``xdot^2 -= c (1 - s)^2``, and
        ``u += c (1 - s) / width`` at the start, ``u -= c (1 - s) / width`` at the goal (half the
        x-derivative, so the pair stays consistent). ``goal_excess = 0`` for a free end.
        """
        ends = (float(start_excess), float(goal_excess), float(width))
        return self._with_context(replace(self._require_context(), timing_ends=ends))

    def with_path_anchors(self, start_offsets: Sequence[float], goal_offsets: Sequence[float]) -> PSMSpace:
        """The same context with the expert path targets anchored on the reproduction's own start
        and goal.

        A new person's start and goal lie off the therapist's path (another build, posture or
        plane). With ``a_i`` (``b_i``) the start's (goal's) lateral coordinate minus the expert
        path's at the start (goal) phase [rad], the position targets of lateral coordinate i are
        moved by ``a_i + (b_i - a_i) s`` and the direction targets by ``(b_i - a_i) / R``,
        ``s = (x - x_start) / R``, ``R = x_goal - x_start``: the therapist's shape, carried from the
        new start to the new goal (as a time-warped mean of the demonstrations would be).
        """
        anchors = (tuple(float(v) for v in start_offsets), tuple(float(v) for v in goal_offsets))
        return self._with_context(replace(self._require_context(), path_anchors=anchors))

    def _with_context(self, context: Context) -> PSMSpace:
        """A shallow copy with another context: caches and desired tables stay shared."""
        other = object.__new__(PSMSpace)
        other.__dict__.update(self.__dict__)
        other.context = context
        return other

    def _require_context(self) -> Context:
        if self.context is None:
            raise ConfigError("this characteristic space is not bound to a start and goal")
        return self.context

    def locate(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Segment index (clipped to the first/last) and local phase tau of each x."""
        x = np.asarray(x, dtype=float)
        segment = np.searchsorted(self._interior, x, side="right")
        return segment, (x - self.cut_points[segment]) / self._widths[segment]

    # -- linear maps ------------------------------------------------------------------
    def _effort_rows(self, x: np.ndarray) -> np.ndarray:
        """Rows of u(x) on the timing columns only, shape (m, S + 1)."""
        segment, tau = self.locate(x)
        rows = np.zeros((x.size, self.n_timing))
        rows[np.arange(x.size), segment] = 1.0 - tau
        rows[np.arange(x.size), segment + 1] += tau
        return rows

    def _integral_rows(self, x: np.ndarray) -> np.ndarray:
        """Rows of U(x) = integral from c_0 to x of u (extrapolated linearly), on the timing
        columns only, shape (m, S + 1)."""
        segment, tau = self.locate(x)
        rows = self._cut_integrals[segment]  # fancy indexing: a copy
        width = self._widths[segment]
        every = np.arange(x.size)
        rows[every, segment] += width * (tau - 0.5 * tau * tau)
        rows[every, segment + 1] += width * 0.5 * tau * tau
        return rows

    def compact_map(
        self, characteristic: str, dim: int | None, x: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`model_map` as its nonzero columns: ``(columns, values, b)``.

        Row ``i`` of the map is ``values[i]`` at ``columns[i]`` (shapes (m, w), w = S + 1
        for effort and kinetic energy, ``order`` for the lateral characteristics) and zero
        elsewhere; ``b`` has shape (m,). A row touches the timing block or one segment of
        one lateral dimension only, so large models assemble sparse QPs from this without
        ever holding an (m, P) array (``model_map`` scatters it into one).
        """
        x = np.asarray(x, dtype=float)
        if x.ndim != 1:
            x = x.reshape(-1)
        if characteristic in ("effort", "kinetic_energy"):
            columns = np.broadcast_to(np.arange(self.n_timing), (x.size, self.n_timing))
            if characteristic == "effort":
                return columns, self._effort_rows(x), np.zeros(x.size)
            context = self._require_context()
            # U(x_start) once per context (a bound copy starts from its parent's cache: keyed)
            cached = self._start_rows
            if cached is None or cached[0] != context.x_start:
                cached = (context.x_start, self._integral_rows(np.array([context.x_start]))[0])
                self._start_rows = cached
            return columns, 2.0 * (self._integral_rows(x) - cached[1]), np.full(x.size, context.energy_start)
        derivative = {"position": 0, "direction": 1, "curvature": 2}.get(characteristic)
        if derivative is None:
            raise ConfigError(f"the psm has no characteristic {characteristic!r}; known: {sorted(CHARACTERISTICS)}")
        if dim is None or not 0 <= dim < self.n_lateral:
            raise ConfigError(f"characteristic {characteristic!r} needs a lateral dimension in 0..{self.n_lateral - 1}")
        segment, tau = self.locate(x)
        factor, exponents = self._monomials[derivative]
        columns = self.n_timing + (dim * self._widths.size + segment)[:, None] * self.order + self._powers
        values = factor * tau[:, None] ** exponents
        if derivative:
            values /= (self._widths[segment] ** derivative)[:, None]
        return columns, values, np.zeros(x.size)

    def model_map(self, characteristic: str, dim: int | None, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        columns, values, b = self.compact_map(characteristic, dim, x)
        rows = np.zeros((b.size, self.n_params))
        if columns.shape[1] == self.n_timing and characteristic in ("effort", "kinetic_energy"):
            rows[:, : self.n_timing] = values
        else:
            rows[np.arange(b.size)[:, None], columns] = values
        return rows, b

    # -- expert side ------------------------------------------------------------------
    def profile(self, demo: Demonstration) -> PhaseProfile:
        """The (cached) phase profile of a demonstration, reversals repaired, never refused."""
        profile = self._profiles.get(demo)
        if profile is None:
            profile = self.transform.profile(demo, strict=False)
            self._profiles[demo] = profile
        return profile

    def curves(self, demo: Demonstration) -> ExpertCurves:
        """The (cached) expert curves of a demonstration."""
        curves = self._curves.get(demo)
        if curves is None:
            curves = ExpertCurves(self.profile(demo), self.expert_bandwidth)
            self._curves[demo] = curves
        return curves

    def expert_values(self, demo: Demonstration, characteristic: str, dim: int | None, x: np.ndarray) -> np.ndarray:
        return self.curves(demo)(characteristic, dim, np.atleast_1d(x))

    def breakpoints(self, demo: Demonstration) -> np.ndarray:
        """The knots of the demonstration's expert splines (the ends of its own range included) and
        where its ``xdot^2`` spline changes sign (:attr:`ExpertCurves.breakpoints`)."""
        return self.curves(demo).breakpoints

    def segment_domain(
        self,
        segment: int,
        demo: Demonstration | None = None,
        domain: tuple[float, float] | None = None,
    ) -> tuple[float, float]:
        if domain is None:
            if demo is not None:
                domain = self.curves(demo).x_range
            else:
                context = self._require_context()
                domain = (context.x_start, context.x_goal)
        low = domain[0] if segment == 0 else max(domain[0], self.cut_points[segment])
        high = domain[1] if segment == self.n_segments - 1 else min(domain[1], self.cut_points[segment + 1])
        return float(low), float(max(high, low))

    # -- desired values -----------------------------------------------------------------
    def set_desired(
        self, grid: np.ndarray, tables: dict[str, np.ndarray], timing: Sequence[str], path: Sequence[str] = ()
    ) -> None:
        """Tabulated desired values per basis name on a phase grid (shape (G,) and (G,) each);
        ``timing``: the bases whose targets are timing targets (mapped, scaled, blended),
        ``path``: the lateral position and direction bases whose targets are the expert path
        (anchored on a reproduction's start and goal, :meth:`with_path_anchors`)."""
        self._desired_grid = np.asarray(grid, dtype=float)
        self._desired = {k: np.asarray(v, dtype=float) for k, v in tables.items()}
        self._timing_scaled = set(timing)
        self._path_anchored = set(path)

    def desired(self, basis: Basis, x: np.ndarray) -> np.ndarray:
        table = self._desired.get(basis.name)
        if table is None:
            raise ConfigError(f"no desired values for basis {basis.name!r}; fit the objectives first")
        context = self.context
        timing = basis.name in self._timing_scaled and context is not None
        if timing and context.reference_range is not None and context.x_goal > context.x_start:
            low, high = context.reference_range
            k = (high - low) / (context.x_goal - context.x_start)
            values = np.interp(low + k * (np.asarray(x) - context.x_start), self._desired_grid, table)
            values = values / (k * k if basis.characteristic == "kinetic_energy" else k)
        else:
            values = np.interp(x, self._desired_grid, table)
        if timing:
            values = values * context.timing_scale
            if context.timing_ends is not None and context.timing_ends[2] > 0:
                values = self._blend_ends(basis, np.asarray(x, dtype=float), values, context)
        if (
            context is not None and context.path_anchors is not None and basis.dim is not None
            and basis.name in self._path_anchored and context.x_goal > context.x_start
        ):
            start, goal = context.path_anchors[0][basis.dim], context.path_anchors[1][basis.dim]
            extent = context.x_goal - context.x_start
            if basis.characteristic == "position":
                values = values + start + (goal - start) * (np.asarray(x, dtype=float) - context.x_start) / extent
            else:
                values = values + (goal - start) / extent
        return values

    def desired_breakpoints(self, basis: Basis) -> np.ndarray:
        """The desired table's grid points (mapped as :meth:`desired` maps them) and, for blended
        timing targets, where the blends begin and end."""
        grid = self._desired_grid
        context = self.context
        timing = basis.name in self._timing_scaled and context is not None
        if timing and context.reference_range is not None and context.x_goal > context.x_start:
            low, high = context.reference_range
            if high > low:
                grid = context.x_start + (grid - low) * (context.x_goal - context.x_start) / (high - low)
        if timing and context.timing_ends is not None and context.timing_ends[2] > 0:
            width = context.timing_ends[2]
            ends = [context.x_start, context.x_start + width, context.x_goal - width, context.x_goal]
            grid = np.concatenate([grid, ends])
        return np.asarray(grid, dtype=float)

    @staticmethod
    def _blend_ends(basis: Basis, x: np.ndarray, values: np.ndarray, context: Context) -> np.ndarray:
        """The timing targets blended onto the plan's start and goal speed (:meth:`with_timing_ends`)."""
        start_excess, goal_excess, width = context.timing_ends
        for edge, excess, sign in ((context.x_start, start_excess, 1.0), (context.x_goal, goal_excess, -1.0)):
            s = sign * (x - edge) / width
            near = np.where((s >= 0) & (s < 1), 1.0 - s, 0.0)
            if basis.characteristic == "kinetic_energy":
                values = values - excess * near**2
            else:
                values = values + sign * excess * near / width
        return values

    def desired_grid(self) -> np.ndarray:
        """A phase grid covering the cut points and half the range beyond each end."""
        low, high = self.cut_points[0], self.cut_points[-1]
        margin = 0.5 * (high - low)
        inner = np.concatenate(
            [np.linspace(a, b, 48, endpoint=False) for a, b in zip(self.cut_points[:-1], self.cut_points[1:])]
            + [np.array([high])]
        )
        return np.concatenate([np.linspace(low - margin, low, 16, endpoint=False), inner, np.linspace(high, high + margin, 17)[1:]])

    def pose_to_characteristic(self, characteristic: str, pose: np.ndarray) -> np.ndarray:
        """A joint-space pose (shape (n,)) as desired lateral positions, shape (n - 1,)."""
        pose = np.asarray(pose, dtype=float)
        if characteristic != "position":
            raise ConfigError(f"a pose can only be the desired value of position, not of {characteristic!r}")
        if pose.shape != (self.transform.n_joints,):
            raise ConfigError(f"a desired pose needs {self.transform.n_joints} joint values, got {pose.shape}")
        return self.transform.to_phase(pose)[1:]

