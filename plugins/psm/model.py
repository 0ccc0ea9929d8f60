"""The Phase Space Model: fitting, objectives, the two-stage QP plan and reproduction (see the package docstring for the options)."""

from __future__ import annotations

import copy
import time
from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np
import scipy.sparse as sp

from psmkit.convex import SOLVERS, WeightedQP
from psmkit.demonstration import Demonstration, Trajectory, check_demonstration_set
from psmkit.errors import ConfigError, InfeasibleError, ReproductionError
from psmkit.interfaces import (
    Basis,
    BasisObjective,
    ConstraintSet,
    LearnedWeights,
    LinearConstraints,
    TrajectoryModel,
    check_constraint_support,
)
from psmkit.phase import PhaseTransform
from psmkit_plugins.psm.controller import PSMController, rollout
from psmkit_plugins.psm.fastqp import FastQP
from psmkit_plugins.psm.plan import PSMPlan
from psmkit_plugins.psm.planqp import assemble_rows, energy_floor, stacked_terms
from psmkit_plugins.psm.progress import mean_progress
from psmkit_plugins.psm.rows import explain_infeasible, restrict_rows, worst_phases
from psmkit_plugins.psm.space import PSMSpace
from psmkit_plugins.psm.weights import PSMWeightProblem

__all__ = ["PhaseSpaceModel", "REST_SPEED", "LIMIT_TOLERANCE"]

#: Below this phase speed [rad/s] a start counts as at rest (no direction constraint).
REST_SPEED = 0.05
#: Where the expert timing targets come from (option ``timing_targets``).
TIMING_TARGETS = ("progress", "phase")

#: A verified rollout may reach this fraction of an enforced limit (the plan keeps a margin
#: below 1; tracking adds a little); beyond it the reproduction is an error, not a result.
LIMIT_TOLERANCE = 1.0


def _broken_limit(source: str, report: Any) -> str:
    """What the rollout broke in a verification report (``LimitReport``), or "" if nothing."""
    worst = None
    for joint, per in report.peaks.items():
        for kind, entry in per.items():
            if entry["fraction"] > LIMIT_TOLERANCE and (worst is None or entry["fraction"] > worst[2]["fraction"]):
                worst = (joint, kind, entry)
    if worst is None:
        return ""
    joint, kind, entry = worst
    if kind == "position":
        return (
            f"{source}: the rollout left the joint range of {joint}: it reached {entry['peak']:.4g} rad at "
            f"t={entry['time']:.3g} s, outside [{entry['lower']:.4g}, {entry['upper']:.4g}] rad"
        )
    return (
        f"{source}: the rollout broke the {kind} limit of {joint}: {abs(entry['peak']):.4g} {entry['unit']} at "
        f"t={entry['time']:.3g} s, {100 * entry['fraction']:.1f}% of the limit {entry['limit']:.4g} {entry['unit']}"
    )


class PhaseSpaceModel(TrajectoryModel):
    """The Phase Space Model (see the module docstring for the options)."""

    name = "psm"
    constraint_support = frozenset({"rows", "path_rows", "phase_speed"})
    default_evaluator = "psm_penalty"

    def __init__(
        self,
        n_cut_points: int = 6,
        order: int = 4,
        stiffness: float = 100.0,
        damping: float = 20.0,
        control_rate: float = 1000.0,
        positivity_points: int = 40,
        solver: str = "proxqp",
        min_energy: float = 1e-4,
        max_reversal: float = 0.25,
        min_alignment: float = 0.5,
        settle_tolerance: float = 5e-4,
        terminal_stiffness: float | None = None,
        verify_points: int = 200,
        map_timing_targets: bool = True,
        anchor_path: bool = True,
        timing_targets: str = "progress",
        timing_blend: float = 0.05,
        handover_fraction: float = 0.005,
    ) -> None:
        if solver not in SOLVERS:
            raise ConfigError(f"psm: unknown solver {solver!r}; choose one of {sorted(SOLVERS)}")
        for label, value in (("stiffness", stiffness), ("damping", damping), ("control_rate", control_rate), ("min_energy", min_energy)):
            if not value > 0:
                raise ConfigError(f"psm: {label} must be positive, got {value}")
        if timing_targets not in TIMING_TARGETS:
            raise ConfigError(f"psm: timing_targets must be one of {TIMING_TARGETS}, got {timing_targets!r}")
        if not 0 <= timing_blend < 0.5:
            raise ConfigError(f"psm: timing_blend is a fraction of the phase range in [0, 0.5), got {timing_blend}")
        if not 0 <= handover_fraction < 1:
            raise ConfigError(f"psm: handover_fraction must be a fraction in [0, 1), got {handover_fraction}")
        if positivity_points < 2 or verify_points < positivity_points:
            raise ConfigError("psm: positivity_points must be >= 2 and verify_points >= positivity_points")
        self.options = dict(
            n_cut_points=int(n_cut_points), order=int(order), stiffness=float(stiffness), damping=float(damping),
            control_rate=float(control_rate), positivity_points=int(positivity_points), solver=solver,
            min_energy=float(min_energy), max_reversal=float(max_reversal), min_alignment=float(min_alignment),
            settle_tolerance=float(settle_tolerance), verify_points=int(verify_points),
            map_timing_targets=bool(map_timing_targets), anchor_path=bool(anchor_path),
            timing_targets=str(timing_targets), timing_blend=float(timing_blend),
            handover_fraction=float(handover_fraction),
            terminal_stiffness=None if terminal_stiffness is None else float(terminal_stiffness),
        )
        self.space: PSMSpace | None = None
        self.bases: list[Basis] = []
        #: The objective families, and for each basis the index of its family.
        self.families: list[BasisObjective] = []
        self.basis_families: list[int] = []
        self._recorded_families: list[str] = []
        self.weights: np.ndarray | None = None
        self.weights_learner = ""
        self.mean_goal: np.ndarray | None = None
        self.mean_goal_phase = 0.0
        self.reference_phase_range = (0.0, 0.0)
        #: (family, basis) pairs fitted on the training demonstrations (empty for a loaded model).
        self._pairs: list[tuple[BasisObjective, Basis]] = []

    # -- fitting ------------------------------------------------------------------------
    def fit(self, demos: Sequence[Demonstration]) -> PhaseSpaceModel:
        self.joint_names = check_demonstration_set(demos)
        if len(self.joint_names) < 2:
            raise ConfigError("the psm needs at least 2 joints (one phase and one lateral coordinate)")
        transform = PhaseTransform.fit(
            demos, n_cut_points=self.options["n_cut_points"], max_reversal=self.options["max_reversal"],
            min_alignment=self.options["min_alignment"],
        )
        self.space = PSMSpace(transform, self.options["order"])
        profiles = [transform.profile(d) for d in demos]
        self.mean_goal = np.mean([d.q_smooth[p.stop - 1] for d, p in zip(demos, profiles)], axis=0)
        self.mean_goal_phase = float(np.mean([p.x[-1] for p in profiles]))

        self.bases, self.weights = [], None
        return self

    def _require_space(self) -> PSMSpace:
        if self.space is None:
            raise ConfigError("the psm is not fitted: call fit(demos) (or psmkit.train) first")
        return self.space

    def characteristic_space(self) -> PSMSpace | None:
        return self.space

    def use_objectives(self, objectives: Sequence[BasisObjective], demos: Sequence[Demonstration]) -> PSMWeightProblem:
        space = self._require_space()
        if not objectives:
            raise ConfigError("the psm needs at least one basis objective")
        pairs = [(family, basis) for family in objectives for basis in family.fit(space, demos)]
        self.families = list(objectives)
        self.basis_families = [next(i for i, f in enumerate(objectives) if f is family) for family, _ in pairs]
        names = [b.name for _, b in pairs]
        if len(set(names)) != len(names):
            raise ConfigError("two objective families produce bases with the same name; list each objective once")
        grid = space.desired_grid()
        tables, self.reference_phase_range = self.desired_tables(pairs, demos, grid)
        timing = [b.name for _, b in pairs if b.characteristic in ("effort", "kinetic_energy")]
        path = [
            b.name for f, b in pairs
            if f.desires_expert_mean and b.dim is not None and b.characteristic in ("position", "direction")
        ]
        space.set_desired(grid, tables, timing, path)
        self.bases = [b for _, b in pairs]
        self._pairs = pairs
        problem = PSMWeightProblem(self, pairs, list(demos))
        self.weights = problem.normalising_weights()
        self.weights_learner = "normalised"
        return problem

    def desired_tables(
        self, pairs: Sequence[tuple[BasisObjective, Basis]], demos: Sequence[Demonstration], grid: np.ndarray
    ) -> tuple[dict[str, np.ndarray], tuple[float, float]]:
        """Desired values of every basis at the phases ``grid`` (shape (G,) each) from ``demos``, and
        the reference phase range the timing targets are laid over: the mean phase of the
        demonstrations' first and last samples (the range a reproduction from a demonstration's
        first to its last pose spans, rest included).

        A family whose desired value is the expert mean gets the mean of its values on ``demos``
        (so a subset of the training demonstrations gives its own targets, see
        :meth:`with_demonstrations`); the others give their own values. With
        ``timing_targets="progress"`` the expert timing targets (effort and kinetic energy) come
        from :func:`~psmkit_plugins.psm.progress.mean_progress`.
        """
        space = self._require_space()
        reference = (
            float(np.mean([space.transform.phase(d.q_smooth[0]) for d in demos])),
            float(np.mean([space.transform.phase(d.q_smooth[-1]) for d in demos])),
        )
        tables = {}
        # a family's bases of one characteristic and dimension share their values (one per segment)
        means: dict[tuple[int, str, int | None], np.ndarray] = {}
        for family, basis in pairs:
            if family.desires_expert_mean and family.distributed:
                key = (id(family), basis.characteristic, basis.dim)
                if key not in means:
                    means[key] = np.mean([family.values(basis, space, d, grid) for d in demos], axis=0)
                tables[basis.name] = means[key]
            else:
                tables[basis.name] = family.desired_values(basis, grid)
        timing = [
            b for f, b in pairs if f.desires_expert_mean and b.characteristic in ("effort", "kinetic_energy")
        ]
        if timing and self.options["timing_targets"] == "progress":
            energy, effort = mean_progress(space, demos).timing_tables(grid, *reference)
            for basis in timing:
                tables[basis.name] = energy if basis.characteristic == "kinetic_energy" else effort
        return tables, reference

    def with_demonstrations(self, demos: Sequence[Demonstration]) -> PhaseSpaceModel:
        """A view of this model (transform, bases, weights and options shared) whose desired values
        and reference range come from ``demos`` only: the model a subset of the training
        demonstrations gives (leave-one-out learning reproduces each demonstration with the
        others' view, as a new repetition is reproduced)."""
        space = self._require_space()
        if not self._pairs:
            raise ConfigError("the psm has no objectives fitted on demonstrations: call use_objectives first")
        view = copy.copy(self)
        view.space = space._with_context(space.context)
        view.space._desired, view.reference_phase_range = self.desired_tables(self._pairs, demos, space._desired_grid)
        return view

    def restore_objectives(self, objectives: Sequence[BasisObjective]) -> None:
        names = [f.name for f in objectives]
        recorded = [f.name for f in self.families] if self.families else self._recorded_families
        if not recorded:
            # A model saved before families were recorded: each basis is named after its family.
            self.basis_families = [self._family_by_prefix(b.name, names) for b in self.bases]
            recorded = names
        if names != recorded:
            raise ConfigError(
                f"the psm was trained with the objective families {recorded}; restoring {names} would "
                "change the QP it plans with"
            )
        self.families = list(objectives)

    @staticmethod
    def _family_by_prefix(basis_name: str, names: Sequence[str]) -> int:
        prefix = basis_name.split("[", 1)[0]
        if prefix not in names:
            raise ConfigError(f"basis {basis_name!r} belongs to none of the objective families {list(names)}")
        return list(names).index(prefix)

    def _family_of(self, index: int) -> BasisObjective:
        if not self.families:
            raise ConfigError(
                "the psm plans with its objective families' model_quadratic: restore them with "
                "restore_objectives (psmkit.load_model does) or train it with psmkit.train"
            )
        return self.families[self.basis_families[index]]

    def set_weights(self, weights: LearnedWeights) -> None:
        index = {b.name: k for k, b in enumerate(self.bases)}
        values = np.zeros(len(self.bases))
        for name, value in zip(weights.basis_names, weights.weights):
            if name not in index:
                raise ConfigError(f"learned weight for unknown basis {name!r}")
            values[index[name]] = value
        self.weights = values
        self.weights_learner = weights.learner

    # -- optimisation -------------------------------------------------------------------
    def bind(self, start: np.ndarray, start_velocity: np.ndarray, x_goal: float) -> PSMSpace:
        """The space bound to a start state and goal phase."""
        space = self._require_space()
        x_start = float(space.transform.phase(start))
        if x_goal <= x_start:
            raise InfeasibleError(
                f"the goal lies at phase {x_goal:.4g}, not after the start at {x_start:.4g}; "
                "the PSM moves forward in phase only"
            )
        xdot = float(space.transform.phase(start_velocity))
        return space.bound(x_start, x_goal, max(xdot, 0.0) ** 2)

    def structural_constraints(
        self,
        space: PSMSpace,
        start: np.ndarray,
        start_velocity: np.ndarray,
        goal: np.ndarray | None,
        goal_velocity: np.ndarray | None,
        positivity: np.ndarray,
        *,
        sparse: bool = False,
    ) -> LinearConstraints:
        """C2 continuity, start (and goal) state and ``xdot^2 >= min_energy`` at the phases ``positivity``.

        Rows, in order: continuity (per lateral dimension, cut and derivative), start
        position and direction per dimension, goal position, goal phase speed, the
        energy floor at ``positivity`` (shape (m,)), ``u > 0`` at a start at rest. ``A`` is
        dense, or CSR with ``sparse=True`` (the planner's large models: the rows are mostly zeros).
        """
        context = space.context
        P, S, order = space.n_params, space.n_segments, space.order
        names = space.dimension_names
        # Each row as its nonzero columns (see PSMSpace.compact_map), assembled once at the end.
        pieces, lower, upper, labels, phases = [], [], [], [], []
        count = 0

        def add(columns: np.ndarray, values: np.ndarray, low: np.ndarray, high: np.ndarray, label: list[str], phase=None) -> None:
            nonlocal count
            m = values.shape[0]
            pieces.append((np.arange(count, count + m)[:, None], columns, values))
            lower.append(np.broadcast_to(low, (m,)))
            upper.append(np.broadcast_to(high, (m,)))
            labels.extend(label)
            phases.append(np.full(m, np.nan) if phase is None else phase)
            count += m

        derivatives = min(order - 1, 2)
        widths = np.diff(space.cut_points)
        if S > 1:
            # value, slope and curvature of segment j at tau = 1 equal those of j + 1 at tau = 0
            d = np.arange(order)
            factors = []
            for derivative in range(derivatives + 1):
                factor = np.ones(order)
                for k in range(derivative):
                    factor = factor * np.maximum(d - k, 0)
                factors.append(factor)
            factors = np.array(factors)  # (D, order)
            at_zero = np.where(d[None, :] == np.arange(derivatives + 1)[:, None], factors, 0.0)
            power = np.arange(derivatives + 1)[None, :, None]
            left = factors[None] / widths[: S - 1, None, None] ** power  # (S - 1, D, order)
            right = -at_zero[None] / widths[1:, None, None] ** power
            D = derivatives + 1
            for dim in range(space.n_lateral):
                first = space.lateral_index(dim, 0).start + order * np.arange(S - 1)  # (S - 1,)
                columns = first[:, None, None] + np.concatenate([d, d + order])[None, None, :]
                columns = np.broadcast_to(columns, (S - 1, D, 2 * order)).reshape(-1, 2 * order)
                values = np.concatenate([left, right], axis=2).reshape(-1, 2 * order)
                label = [
                    f"continuity d{derivative} {names[dim]} at cut {j + 1}" for j in range(S - 1) for derivative in range(D)
                ]
                add(columns, values, np.zeros(1), np.zeros(1), label)
        start_phase = space.transform.to_phase(start)
        velocity_phase = space.transform.to_phase(start_velocity)
        x0 = np.array([context.x_start])
        for dim in range(space.n_lateral):
            columns, values, _ = space.compact_map("position", dim, x0)
            add(columns, values, start_phase[dim + 1 : dim + 2], start_phase[dim + 1 : dim + 2], [f"start position {names[dim]}"])
            if velocity_phase[0] > REST_SPEED:
                columns, values, _ = space.compact_map("direction", dim, x0)
                slope = np.array([velocity_phase[dim + 1] / velocity_phase[0]])
                add(columns, values, slope, slope, [f"start velocity {names[dim]}"])
        xF = np.array([context.x_goal])
        if goal is not None:
            goal_phase = space.transform.to_phase(goal)
            for dim in range(space.n_lateral):
                columns, values, _ = space.compact_map("position", dim, xF)
                add(columns, values, goal_phase[dim + 1 : dim + 2], goal_phase[dim + 1 : dim + 2], [f"goal position {names[dim]}"])
        goal_energy = None
        if goal_velocity is not None:
            goal_energy = max(space.transform.to_phase(goal_velocity)[0], 0.0) ** 2
            columns, values, b = space.compact_map("kinetic_energy", None, xF)
            add(columns, values, goal_energy - b, goal_energy - b, ["goal phase speed"])
        positivity, floor = energy_floor(
            context.x_start, context.x_goal, context.energy_start, self.options["min_energy"],
            np.asarray(positivity, dtype=float), goal_energy,
        )
        columns, values, b = space.compact_map("kinetic_energy", None, positivity)
        add(
            columns, values, floor - b, np.full(positivity.size, np.inf),
            [f"xdot^2 >= {low:.3g} at x={xk:.6g}" for xk, low in zip(positivity, floor)], positivity,
        )
        if context.energy_start < self.options["min_energy"]:
            columns, values, _ = space.compact_map("effort", None, x0)
            add(columns, values, np.array([self.options["min_energy"]]), np.array([np.inf]), ["u > 0 at a start at rest"])
        return LinearConstraints(
            assemble_rows(pieces, count, P, sparse), np.concatenate(lower).astype(float),
            np.concatenate(upper).astype(float), labels, "structural", np.concatenate(phases),
        )

    def phase_grid(self, space: PSMSpace, per_segment: int) -> np.ndarray:
        """Phases strictly after the start where grid inequalities are imposed, shape (m,)."""
        context = space.context
        points = []
        for j in range(space.n_segments):
            low, high = space.segment_domain(j)
            if high > low:
                points.append(np.linspace(low, high, per_segment + 1)[1:])
        grid = np.unique(np.concatenate(points)) if points else np.zeros(0)
        return grid[grid > context.x_start]

    def terms(self, space: PSMSpace) -> tuple[list[tuple[np.ndarray, np.ndarray]], list[int]]:
        """(L, r) of every model-side basis in this context, from its family's ``model_quadratic``,
        and their indices. L has shape (m_k, P) (dense), r shape (m_k,).

        The bases of families with the default ``model_quadratic`` come from one map per
        characteristic and dimension (:func:`~psmkit_plugins.psm.planqp.stacked_terms`,
        the same rows); the L are views of one stacked array.
        """
        stacked = stacked_terms(self, space, sparse=False)
        return stacked.split(), stacked.index.tolist()

    def plan(
        self,
        start: np.ndarray,
        goal: np.ndarray | None = None,
        *,
        start_velocity: np.ndarray | None = None,
        goal_velocity: np.ndarray | None = None,
        constraints: Sequence[ConstraintSet] = (),
        weights: np.ndarray | None = None,
        end_at_rest: bool = True,
    ) -> PSMPlan:
        """Solve for the optimal PSM from ``start`` to ``goal`` under the constraint sets.

        Without ``goal_velocity`` the motion ends at rest (``end_at_rest``, the
        default) or with a free final speed (``end_at_rest=False``, as in weight learning).

        Raises :class:`~psmkit.errors.InfeasibleError` naming the constraint sets and the context.
        """
        space = self._require_space()
        if not self.bases:
            raise ConfigError("the psm has no objectives: train it with psmkit.train or call use_objectives first")
        n = len(self.joint_names)
        start = self._vector(start, n, "start")
        start_velocity = np.zeros(n) if start_velocity is None else self._vector(start_velocity, n, "start_velocity")
        goal = None if goal is None else self._vector(goal, n, "goal")
        if goal_velocity is not None:
            goal_velocity = self._vector(goal_velocity, n, "goal_velocity")
        elif end_at_rest:
            goal_velocity = np.zeros(n)
        bound = self.reproduction_space(start, start_velocity, goal, goal_velocity)
        check_constraint_support(self, constraints)
        speed_limits = [v for v in (c.max_phase_speed() for c in constraints) if v is not None]
        scale = 1.0
        if speed_limits:
            grid = np.linspace(bound.context.x_start, bound.context.x_goal, 400)
            peak = max(
                (float(np.max(bound.desired(b, grid))) for b in self.bases if b.characteristic == "kinetic_energy"),
                default=0.0,
            )
            if peak > 0:
                scale = min(1.0, min(speed_limits) ** 2 / peak)
            bound = bound.with_timing_scale(scale)
        context_text = (
            f"start phase {bound.context.x_start:.4g}, goal phase {bound.context.x_goal:.4g}, "
            f"start {np.round(start, 4).tolist()}, goal {None if goal is None else np.round(goal, 4).tolist()}"
        )
        weight_values = self.weights if weights is None else np.asarray(weights, dtype=float)
        info: dict[str, Any] = {"constraints": [c.name for c in constraints], "timing_scale": scale}
        states = (start, start_velocity, goal, goal_velocity)
        base = {
            "model": self, "start": start, "goal": goal, "phase_axes": space.transform.V,
            "x_range": (bound.context.x_start, bound.context.x_goal), "start_energy": bound.context.energy_start,
        }
        began = time.perf_counter()
        # Stage 1, shape: structural rows, every path-free row (sets that need the path give
        # their shape rows only). Shape and timing decouple, so this fixes the lateral block.
        p, solution, sets = self._solve_refined(bound, weight_values, constraints, base, states, context_text)
        info["stages"] = ["shape"]
        path_sets = [c for c in constraints if c.needs_path]
        if path_sets:
            # Stage 2, timing: with the path fixed, rows that need it (joint speed, acceleration,
            # torque) are linear in the timing block. Scale the timing targets first so a binding
            # limit stretches the motion evenly; skip the stage if the shape-stage timing already fits.
            shape_plan = PSMPlan(bound, p, {})
            timing_context = {**base, "plan": shape_plan, "path": shape_plan.joint_path}
            fine = self.phase_grid(bound, self.options["verify_points"])
            grid = np.unique(np.concatenate([[shape_plan.x_start], fine]))
            planned = {
                "grid": grid,
                "energy": np.maximum([shape_plan.energy(float(x)) for x in grid], 0.0),
                "effort": np.array([shape_plan.effort(float(x)) for x in grid]),
            }
            stretch = min((float(c.timing_scale({**timing_context, **planned})) for c in path_sets), default=1.0)
            stretch = min(max(stretch, 0.0), 1.0)
            info["limit_timing_scale"] = stretch
            violated = self._violations(bound, p, fine, *states, constraints, timing_context)
            if stretch < 1.0 or violated.size:
                if stretch < 1.0:
                    bound = bound.with_timing_scale(scale * stretch)
                    info["timing_scale"] = scale * stretch
                lateral = np.arange(space.n_timing, space.n_params)
                p, solution, sets = self._solve_refined(
                    bound, weight_values, constraints, timing_context, states, context_text,
                    fixed=(lateral, p[lateral]),
                )
                info["stages"].append("timing")
        plan = PSMPlan(bound, p, info)
        end_pose = plan.goal_pose if goal is None else goal
        bounds = [b for b in (c.terminal_limits(end_pose, self.joint_names) for c in constraints) if b is not None]
        if bounds:
            info["terminal_limits"] = {k: np.min([b[k] for b in bounds], axis=0) for k in ("velocity", "acceleration")}
        info.update(solve_time=time.perf_counter() - began, objective=solution.objective, qp_rows=int(sum(s.A.shape[0] for s in sets)))
        return plan

    def reproduction_space(
        self, start: np.ndarray, start_velocity: np.ndarray, goal: np.ndarray | None, goal_velocity: np.ndarray | None
    ) -> PSMSpace:
        """The space bound to one reproduction: the start state (shape (n,) each, [rad], [rad/s])
        and the goal's phase (the mean goal phase without a goal), the timing targets mapped onto
        its phase range (``map_timing_targets``) and blended onto its start and goal speed
        (``timing_blend``; a free end when ``goal_velocity`` is None). :meth:`plan` optimises in
        it, and so do learners that learn in reproduction contexts
        (:meth:`PSMWeightProblem.for_reproduction`)."""
        space = self._require_space()
        x_goal = self.mean_goal_phase if goal is None else float(space.transform.phase(goal))
        bound = self.bind(start, start_velocity, x_goal)
        if self.options["map_timing_targets"]:
            bound = bound.with_reference_range(*self.reference_phase_range)
        energy = next((b for b in self.bases if b.characteristic == "kinetic_energy" and b.name in space._timing_scaled), None)
        if self.options["timing_blend"] > 0 and energy is not None:
            context = bound.context
            target = bound.desired(energy, np.array([context.x_start, context.x_goal]))
            goal_excess = 0.0
            if goal_velocity is not None:
                goal_excess = float(target[1]) - max(float(space.transform.to_phase(goal_velocity)[0]), 0.0) ** 2
            width = self.options["timing_blend"] * (context.x_goal - context.x_start)
            bound = bound.with_timing_ends(float(target[0]) - context.energy_start, goal_excess, width)
        if self.options["anchor_path"]:
            anchors = self._path_anchors(bound, start, goal)
            if anchors is not None:
                bound = bound.with_path_anchors(*anchors)
        return bound

    def _path_anchors(
        self, bound: PSMSpace, start: np.ndarray, goal: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """How far ``start`` and ``goal`` (shape (n,) [rad]; None: the mean goal) lie from the expert
        path in each lateral coordinate, shape (n - 1,) each; None without expert path targets."""
        space = self._require_space()
        path = {b.dim: b for b in self.bases if b.name in space._path_anchored and b.characteristic == "position"}
        if not path:
            return None
        context = bound.context
        lateral_start = space.transform.to_phase(start)[1:]
        lateral_goal = space.transform.to_phase(self.mean_goal if goal is None else goal)[1:]
        a, b = np.zeros(space.n_lateral), np.zeros(space.n_lateral)
        for dim, basis in path.items():
            table = space._desired[basis.name]
            a[dim] = lateral_start[dim] - float(np.interp(context.x_start, space._desired_grid, table))
            b[dim] = lateral_goal[dim] - float(np.interp(context.x_goal, space._desired_grid, table))
        return a, b

    def _solve_refined(
        self,
        bound: PSMSpace,
        weight_values: np.ndarray,
        constraints: Sequence[ConstraintSet],
        context: dict[str, Any],
        states: tuple,
        context_text: str,
        fixed: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> tuple[np.ndarray, Any, list[LinearConstraints]]:
        """Solve on the phase grid, verify on the fine grid, add the phases where rows fail; repeat.

        ``fixed = (columns, values)`` holds those parameters at the values and solves
        over the others only (the timing stage: 6 variables for 5 segments).
        Sets that need the path (many rows per phase: joints x limits) get rows only
        at phases where the fine-grid check found them violated (a few per failing
        run, see :func:`worst_phases`): a cutting-plane scheme, exact for these
        convex rows, that keeps the QP small when few limits bind.

        With ``solver="proxqp"`` (the default) each QP is solved by
        :class:`~psmkit_plugins.psm.fastqp.FastQP` from the terms stacked once per call
        (one KKT solve per lateral block, active-set steps or ProxQP directly on the
        timing block); any other solver goes through the CVXPY model
        (:class:`~psmkit.convex.WeightedQP`, the reference; ``proxqp_cvxpy`` is ProxQP there).
        Returns the full parameter vector, the QP solution and the rows used.
        """
        space = bound
        P = space.n_params
        fast = self.options["solver"] == "proxqp"
        stacked = stacked_terms(self, bound)
        free = np.arange(P)
        weights = weight_values[stacked.index]
        if fixed is not None:
            # The small QP over the free block: one stacked term with the weights folded in
            # (no re-solve with new weights happens here, and CVXPY compiles one term fast).
            columns, values = fixed
            free = np.setdiff1d(free, columns)
            stacked = stacked.folded(weights, free, columns, values)
            weights = np.ones(1)
        terms = None if fast else stacked.split()
        # FastQP solves once with these weights: folded in (one Gram matrix per block, not per
        # basis), with the unweighted problem's regularisation so the objective stays the reference's
        rho = stacked.regularisation()
        solved = stacked.weighted(weights) if fast else stacked
        solve_weights = np.ones(1) if fast else weights
        # sparse structural rows only where nothing densifies them again (restrict_rows does)
        sparse = fast and fixed is None and sp.issparse(stacked.M)
        per_segment = self.options["positivity_points"]
        fine = self.phase_grid(bound, self.options["verify_points"])
        plain = [c for c in constraints if not c.needs_path]
        extra = np.zeros(0)
        lazy = np.zeros(0)
        for _round in range(8):
            grid = np.unique(np.concatenate([self.phase_grid(bound, per_segment), extra]))
            structural = self.structural_constraints(bound, *states, grid, sparse=sparse)
            sets = [structural] + [
                c.build(bound, {**context, "grid": lazy if c.needs_path else grid})
                for c in constraints
            ]
            blocks = sets if fixed is None else [restrict_rows(b, free, *fixed) for b in sets]
            try:
                if fast:
                    qp = FastQP(
                        [], blocks, free.size, context_text,
                        stacked=(solved.M, solved.r, solved.row_basis, solved.n_bases), rho=rho,
                    )
                else:
                    qp = WeightedQP(terms, blocks, free.size, self.options["solver"], context_text)
                solution = qp.solve(solve_weights)
            except InfeasibleError as error:
                dense = [replace(b, A=b.A.toarray()) if sp.issparse(b.A) else b for b in blocks]
                raise explain_infeasible(dense[:1], dense[1:], free.size, error) from error
            p = solution.p if fixed is None else np.zeros(P)
            if fixed is not None:
                p[free] = solution.p
                p[fixed[0]] = fixed[1]
            violated = self._violations(bound, p, fine, *states, plain, context)
            cuts = worst_phases(
                [c.build(bound, {**context, "grid": fine}) for c in constraints if c.needs_path], p, fine
            )
            if violated.size == 0 and cuts.size == 0:
                return p, solution, sets
            extra = np.concatenate([extra, violated])
            lazy = np.unique(np.concatenate([lazy, cuts]))
        raise InfeasibleError(f"grid constraints still fail between grid points after refinement ({context_text})")

    def _violations(self, space, p, fine, start, start_velocity, goal, goal_velocity, constraints, context=None) -> np.ndarray:
        """Fine-grid phases (shape (k,), sorted) where ``p`` breaks a phase-tied row: the
        structural ``xdot^2`` floor or a row of ``constraints`` built on ``fine``."""
        context = {"model": self} if context is None else context
        bad = []
        # Of the structural rows only the energy floor is tied to phases (the others are
        # equalities the solve holds): evaluated on the timing columns, no (m, P) rows built.
        goal_energy = None if goal_velocity is None else max(space.transform.to_phase(goal_velocity)[0], 0.0) ** 2
        state = space.context
        phases, floor = energy_floor(
            state.x_start, state.x_goal, state.energy_start, self.options["min_energy"], np.asarray(fine, dtype=float), goal_energy
        )
        columns, values, b = space.compact_map("kinetic_energy", None, phases)
        energy = values @ p[columns[0]] if phases.size else np.zeros(0)
        lower = floor - b
        below = energy < lower - 1e-6 * np.maximum(1.0, np.abs(lower))
        bad.extend(phases[below].tolist())  # these phases are fine-grid points
        for block in [c.build(space, {**context, "grid": fine}) for c in constraints]:
            if not block.A.shape[0]:
                continue
            value = block.A @ p
            scale = 1e-6 * np.maximum(1.0, np.abs(np.where(np.isfinite(block.upper), block.upper, block.lower)))
            over = (value > block.upper + scale) | (value < block.lower - scale)
            for phase in block.phases[over]:
                if np.isfinite(phase):
                    bad.append(float(fine[np.argmin(np.abs(fine - phase))]))
        return np.unique(np.array(bad))

    @staticmethod
    def _vector(value: Any, n: int, what: str) -> np.ndarray:
        array = np.asarray(value, dtype=float)
        if array.shape != (n,) or not np.all(np.isfinite(array)):
            raise ConfigError(f"{what} must be {n} finite joint values, got shape {array.shape}")
        return array

    # -- reproduction -------------------------------------------------------------------
    def controller(self, start: np.ndarray, goal: np.ndarray | None = None, **plan_options: Any) -> PSMController:
        """The control law ``(q, qd) -> qdd`` of the plan from ``start`` to ``goal`` (joint positions [rad], (n,))."""
        return self._controller(self.plan(start, goal, **plan_options), goal)

    def _controller(self, plan: PSMPlan, goal: np.ndarray | None) -> PSMController:
        return PSMController(
            plan, self.options["stiffness"], self.options["damping"], goal, self.options["terminal_stiffness"],
            handover_distance=self.options["handover_fraction"] * (plan.x_goal - plan.x_start),
            control_rate=self.options["control_rate"],
        )

    def reproduce(
        self,
        start: np.ndarray,
        goal: np.ndarray | None = None,
        *,
        start_velocity: np.ndarray | None = None,
        goal_velocity: np.ndarray | None = None,
        constraints: Sequence[ConstraintSet] = (),
        push: tuple[float, np.ndarray] | None = None,
    ) -> Trajectory:
        """Plan from ``start`` to ``goal`` (joint positions [rad], shape (n,)) and roll the controller out.

        ``push = (time [s], velocity change (n,) [rad/s])`` applies an impulse (disturbance tests).

        Raises
        ------
        InfeasibleError
            If no plan meets the constraint sets (the message names the joint, the limit and
            the part of the movement).
        ReproductionError
            If the rollout does not settle at the goal within ``3 x planned + 3`` s, or a
            constraint set's verification finds a limit broken (a joint range left, a peak
            beyond an enforced limit): such a trajectory is never returned.
        """
        plan = self.plan(start, goal, start_velocity=start_velocity, goal_velocity=goal_velocity, constraints=constraints)
        control = self._controller(plan, goal)
        planned = plan.duration
        n = len(self.joint_names)
        qd0 = np.zeros(n) if start_velocity is None else np.asarray(start_velocity, dtype=float)
        max_time = 3.0 * planned + 3.0
        t, q, qd, qdd, settled = rollout(
            control, np.asarray(start, dtype=float), qd0, self.options["control_rate"],
            max_time=max_time, settle_tolerance=self.options["settle_tolerance"], push=push,
        )
        x = q @ plan.V[:, 0]
        info = dict(plan.info)
        info.update(
            phase=x, planned_duration=planned, settled=settled, goal=control.goal,
            phase_range=(plan.x_start, plan.x_goal), plan=plan,
        )
        trajectory = Trajectory(t, q, qd, qdd, self.joint_names, info)
        # Constraint sets that can check a rollout (robot_limits: Pinocchio on q, qd, qdd, rnea
        # torques) verify the whole motion, terminal law included.
        reports = {}
        for constraint in constraints:
            report = constraint.verify(trajectory)
            if report is not None:
                reports[constraint.name] = report
                info.setdefault("verification", {})[constraint.name] = report
                fractions = info.setdefault("limit_fractions", {})
                for joint, per in report.fractions.items():
                    for kind, value in per.items():
                        fractions.setdefault(joint, {})[kind] = max(value, fractions.get(joint, {}).get(kind, 0.0))
        if not settled:
            raise ReproductionError(self._unsettled(trajectory, control.goal, max_time, planned))
        for name, report in reports.items():
            broken = _broken_limit(name, report)
            if broken:
                raise ReproductionError(broken)
        return trajectory

    def _unsettled(self, trajectory: Trajectory, goal: np.ndarray, max_time: float, planned: float) -> str:
        error = np.abs(goal - trajectory.q[-1])
        j = int(np.argmax(error))
        return (
            f"psm: the rollout did not settle at the goal within {max_time:.3g} s (planned {planned:.3g} s): "
            f"it ended {error[j]:.3g} rad from the goal at {self.joint_names[j]}, moving at up to "
            f"{np.abs(trajectory.qd[-1]).max():.3g} rad/s (settle_tolerance {self.options['settle_tolerance']:g} rad)"
        )

    # -- model files --------------------------------------------------------------------
    def to_data(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        space = self._require_space()
        arrays = {f"transform/{k}": v for k, v in space.transform.to_data().items()}
        arrays["mean_goal"] = self.mean_goal
        arrays["desired_grid"] = space._desired_grid
        if self.bases:
            arrays["desired"] = np.array([space._desired[b.name] for b in self.bases])
            arrays["weights"] = self.weights
        meta = {
            "options": self.options,
            "joint_names": list(self.joint_names),
            "mean_goal_phase": self.mean_goal_phase,
            "reference_phase_range": list(self.reference_phase_range),
            "weights_learner": self.weights_learner,
            "timing_bases": sorted(space._timing_scaled),
            "path_bases": sorted(space._path_anchored),
            "families": [f.name for f in self.families] or list(self._recorded_families),
            "bases": [
                {"name": b.name, "group": b.group, "characteristic": b.characteristic, "segment": b.segment,
                 "dim": b.dim, "model_side": b.model_side, "family": family}
                for b, family in zip(self.bases, self.basis_families)
            ],
        }
        return arrays, meta

    @classmethod
    def from_data(cls, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> PhaseSpaceModel:
        # 0.1 models judged reversals by the fraction of backward samples (max_backward_fraction)
        options = {k: v for k, v in meta["options"].items() if k != "max_backward_fraction"}
        # models saved before the progress timing targets keep the timing they were planned with
        options.setdefault("timing_targets", "phase")
        options.setdefault("timing_blend", 0.0)
        options.setdefault("anchor_path", False)
        model = cls(**options)
        transform = PhaseTransform.from_data({k.split("/", 1)[1]: v for k, v in arrays.items() if k.startswith("transform/")})
        model.space = PSMSpace(transform, model.options["order"])
        model.joint_names = tuple(meta["joint_names"])
        model.mean_goal = arrays["mean_goal"]
        model.mean_goal_phase = float(meta["mean_goal_phase"])
        model.reference_phase_range = tuple(meta.get("reference_phase_range", (transform.cut_points[0], model.mean_goal_phase)))
        model.bases = [Basis(**{k: v for k, v in b.items() if k != "family"}) for b in meta["bases"]]
        model._recorded_families = list(meta.get("families", []))
        model.basis_families = [int(b.get("family", 0)) for b in meta["bases"]]
        model.weights_learner = meta.get("weights_learner", "")
        if model.bases:
            model.weights = arrays["weights"]
            tables = {b.name: row for b, row in zip(model.bases, arrays["desired"])}
            model.space.set_desired(arrays["desired_grid"], tables, meta.get("timing_bases", []), meta.get("path_bases", []))
        return model

