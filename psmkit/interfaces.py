"""The abstract interfaces every plugin implements.

The core knows these interfaces and nothing of the plugins behind them. Each
kind has a registry key (see :data:`psmkit.registry.KINDS`): a plugin class
sets the class attribute ``name``, the name configs and API calls use for it.
Every capability a plugin may offer beyond the required methods is declared
here with a default, so the core and other plugins never probe for attributes.

Kinds
-----
model       :class:`TrajectoryModel`  fit to demonstrations, reproduce, controller
objective   :class:`BasisObjective`   a family of basis objectives of one characteristic
constraint  :class:`ConstraintSet`    linear constraints on a model's parameters
evaluator   :class:`Evaluator`        fit on training demonstrations, score new ones
learner     :class:`WeightLearner`    learn basis weights from demonstrations
dataset     :class:`DatasetSource`    yield labelled demonstrations

Notation
--------
n : joints; P : model parameters; K : bases; N : demonstrations; m : rows.
"""

from __future__ import annotations

import copy
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from psmkit.demonstration import Demonstration, Trajectory
from psmkit.errors import ConfigError, UnsupportedError

if TYPE_CHECKING:
    from psmkit.phase import PhaseProfile
    from psmkit.registry import Registry
    from psmkit.streaming import StreamingGrader

__all__ = [
    "Controller",
    "CONSTRAINT_WAYS",
    "LEARNING_CAPABILITIES",
    "TrajectoryModel",
    "CharacteristicSpace",
    "Basis",
    "BasisObjective",
    "LinearConstraints",
    "ConstraintSet",
    "LimitReport",
    "PenaltyCurve",
    "Evaluation",
    "Evaluator",
    "LearnedWeights",
    "WeightLearningProblem",
    "WeightLearner",
    "DroppedItem",
    "DatasetSource",
    "check_constraint_support",
    "check_learner_support",
]

#: ``q, qd -> qdd`` in joint space: positions [rad] and velocities [rad/s], shape (n,),
#: to accelerations [rad/s^2], shape (n,).
Controller = Callable[[np.ndarray, np.ndarray], np.ndarray]

#: The ways a model can honour a constraint set (:attr:`ConstraintSet.honoured_by`,
#: :attr:`TrajectoryModel.constraint_support`), and what each means.
CONSTRAINT_WAYS: dict[str, str] = {
    "rows": "linear rows on the parameters of the model's characteristic space",
    "path_rows": "rows along the model's path, built in a timing stage once its shape is fixed",
    "phase_speed": "a uniform time stretch that keeps the phase speed under max_phase_speed()",
}

#: What a :class:`WeightLearningProblem` may offer beyond ``solve_inner`` (its
#: ``capabilities``), and what each means; learners declare what they need (``requires``).
LEARNING_CAPABILITIES: dict[str, str] = {
    "leave_one_out": "leave_one_out_values(): each demonstration scored against the mean of the others",
    "parameters": "solve_params(): the optimal model parameters for given weights",
    "weight_gradient": "weight_gradient(): the exact derivative of a loss of the optimum with respect to the weights",
    "matching": "matching_terms(): how far the model's parameters are from each demonstration, as quadratics",
    "reproduction": "for_reproduction(): the same problem with each demonstration reproduced from its first pose to its last",
}


class _Named:
    """Mixin: every registered class carries its registry name and a readable repr.

    ``registry`` is the :class:`~psmkit.Registry` that created the instance
    (set by :meth:`Registry.create` and by :func:`psmkit.load_model`); a plugin
    that needs other plugins resolves them through it, never through a
    registry of its own.
    """

    name: ClassVar[str] = ""
    registry: Registry | None = None

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.name!r}>"

    def require_registry(self) -> Registry:
        """The creating registry, or a :class:`~psmkit.ConfigError` saying how to get one."""
        if self.registry is None:
            raise ConfigError(
                f"{self.name}: this instance resolves other plugins through the registry that created it; "
                f"create it with registry.create(kind, {self.name!r}, ...) or through psmkit.train"
            )
        return self.registry


# ---------------------------------------------------------------------------- models


class TrajectoryModel(_Named, ABC):
    """A motion model learned from demonstrations (PSM, DMP, GMM...).

    Models that can be optimised against weighted basis objectives return a
    :class:`CharacteristicSpace` from :meth:`characteristic_space`; the others
    return None and are reproduced as they were fitted.
    """

    #: Names of the joints, set by :meth:`fit`.
    joint_names: tuple[str, ...] = ()
    #: The ways this model honours constraint sets (keys of :data:`CONSTRAINT_WAYS`);
    #: a set it cannot honour is refused by :func:`check_constraint_support`.
    constraint_support: ClassVar[frozenset[str]] = frozenset()
    #: The evaluator (registered name) this model is graded with when none is named.
    default_evaluator: ClassVar[str | None] = None

    @abstractmethod
    def fit(self, demos: Sequence[Demonstration]) -> TrajectoryModel:
        """Fit to training demonstrations (all with the same joints); return self."""

    @abstractmethod
    def reproduce(
        self,
        start: np.ndarray,
        goal: np.ndarray | None = None,
        *,
        start_velocity: np.ndarray | None = None,
        goal_velocity: np.ndarray | None = None,
        constraints: Sequence[ConstraintSet] = (),
    ) -> Trajectory:
        """Reproduce the motion from ``start`` (shape (n,), rad) to ``goal`` (or the model's own).

        Constraint sets that verify a rollout (:meth:`ConstraintSet.verify`) leave their
        :class:`LimitReport` in ``trajectory.info["verification"][set name]``.
        Raises :class:`~psmkit.errors.InfeasibleError` when the constraint sets cannot all hold.
        """

    @abstractmethod
    def controller(self, start: np.ndarray, goal: np.ndarray | None = None) -> Controller:
        """The time-invariant (or time-indexed, for models without a phase) control law."""

    def characteristic_space(self) -> CharacteristicSpace | None:
        """The model's trajectory characteristics as linear maps, or None if it has none."""
        return None

    def use_objectives(
        self, objectives: Sequence[BasisObjective], demos: Sequence[Demonstration]
    ) -> WeightLearningProblem | None:
        """Optimise against these basis-objective families from now on.

        Returns the weight-learning problem over the training demonstrations,
        or None for models without a characteristic space.
        """
        return None

    def restore_objectives(self, objectives: Sequence[BasisObjective]) -> None:
        """Re-attach the objective families of a loaded model, without refitting them.

        ``objectives`` are built from the names and options recorded at training,
        in the same order; a model that plans with its families' ``model_quadratic``
        needs them back after :meth:`from_data`. Models without objectives ignore them.
        """

    def set_weights(self, weights: LearnedWeights) -> None:
        """Use learned basis weights from now on (models without objectives ignore them)."""

    @abstractmethod
    def to_data(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Plain arrays and JSON-serialisable metadata that :meth:`from_data` restores."""

    @classmethod
    @abstractmethod
    def from_data(cls, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> TrajectoryModel:
        """Rebuild a fitted model from :meth:`to_data` output; executes no stored code."""


class CharacteristicSpace(ABC):
    """What basis objectives and constraint sets see of a model.

    A trajectory characteristic (TCF) is a quantity linear in the parameters
    ``p`` (shape (P,)) as a function of the phase ``x``: ``f(x) = A(x) p + b(x)``.
    """

    #: Cut points of the phase, shape (s,), increasing.
    cut_points: np.ndarray
    #: Names of the dimensions a per-dimension characteristic has (lateral coordinates).
    dimension_names: tuple[str, ...]

    @property
    def n_segments(self) -> int:
        """S = s - 1."""
        return int(len(self.cut_points) - 1)

    @property
    @abstractmethod
    def n_params(self) -> int:
        """P, the number of model parameters."""

    @abstractmethod
    def characteristics(self) -> dict[str, bool]:
        """Known characteristic names, each mapped to whether it is per dimension."""

    @abstractmethod
    def model_map(
        self, characteristic: str, dim: int | None, x: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(A, b)`` with ``f(x) = A @ p + b``: A shape (len(x), P), b shape (len(x),)."""

    @abstractmethod
    def expert_values(
        self, demo: Demonstration, characteristic: str, dim: int | None, x: np.ndarray
    ) -> np.ndarray:
        """A demonstration's own characteristic at phases ``x``, shape (len(x),).

        Outside the demonstration's own phase range it is treated as resting at
        its end point (position held, derivatives and speed zero).
        """

    @abstractmethod
    def segment_domain(
        self,
        segment: int,
        demo: Demonstration | None = None,
        domain: tuple[float, float] | None = None,
    ) -> tuple[float, float]:
        """Integration interval of a segment's bases.

        With ``domain`` the segment is clipped to it; else with ``demo`` to that
        demonstration's own phase range; else to the bound start/goal context.
        The first and last segment extend past the cut points to the interval's ends.
        """

    @abstractmethod
    def desired(self, basis: Basis, x: np.ndarray) -> np.ndarray:
        """The desired value ``v(x)`` of a basis at phases ``x``, shape (len(x),)."""

    def profile(self, demo: Demonstration) -> PhaseProfile:
        """The demonstration's kept samples with their phase (``t``, ``x`` non-decreasing, ...).

        Families computed from a demonstration's raw signals (trunk tilt, anatomical
        angles) read each sample's phase here.
        """
        raise UnsupportedError(f"{type(self).__name__} gives no phase per sample (profile)")

    def breakpoints(self, demo: Demonstration) -> np.ndarray:
        """Phases where the demonstration's characteristics (:meth:`expert_values`) may be non-smooth.

        Spline knots, sample phases, the ends of its own range (where it comes to rest): the
        expert side's quadrature cuts its panels there (:func:`psmkit.objectives.basis_integrals`),
        so that a piecewise polynomial is integrated exactly. Default: none known (empty).
        """
        return np.zeros(0)

    def desired_breakpoints(self, basis: Basis) -> np.ndarray:
        """Phases where :meth:`desired` of a basis may be non-smooth (e.g. the points of a
        tabulated desired value); default: none known (empty)."""
        return np.zeros(0)

    def own_range(self, demo: Demonstration) -> tuple[float, float]:
        """The demonstration's own phase range ``(first, last)``."""
        return self.segment_domain(0, demo=demo)[0], self.segment_domain(self.n_segments - 1, demo=demo)[1]

    def pose_to_characteristic(self, characteristic: str, pose: np.ndarray) -> np.ndarray:
        """A joint-space pose (shape (n,)) as the desired value of a per-dimension characteristic."""
        raise UnsupportedError(f"{type(self).__name__} cannot take a joint-space pose as a desired value")


@dataclass(frozen=True)
class Basis:
    """One basis objective: one characteristic on one segment (and dimension).

    ``J_b = integral over segment of (f(x) - v(x))^2 dx``.
    """

    name: str
    group: str
    characteristic: str
    segment: int
    dim: int | None = None
    #: False for evaluation-only bases (no model side, not in the QP).
    model_side: bool = True


class BasisObjective(_Named, ABC):
    """A family of basis objectives for one characteristic (one per segment and dimension).

    ``desired`` chooses the desired value v: ``"zero"``, a constant (a number,
    or one per dimension), or ``"expert"`` (the mean of the training
    demonstrations' characteristic as a function of the phase).

    A family is **distributed** (a characteristic along the phase, one basis per
    segment: :meth:`values`) or **scalar** (one number per basis: :meth:`value`).
    Its expert side ``J^e_b(d)`` (:meth:`expert_value`) is computed once, here,
    from those; its model side (:meth:`model_quadratic`) is what the model's QP
    minimises for the basis, so a family that overrides it changes the QP.
    """

    #: Characteristic group used in per-characteristic penalties.
    group: ClassVar[str] = ""
    #: Whether the robot reproduces this characteristic (False: evaluation-only, not in the QP).
    model_side: ClassVar[bool] = True
    #: True: a characteristic along the phase (:meth:`values`); False: one number per basis (:meth:`value`).
    distributed: ClassVar[bool] = True
    #: Names of the ``demo.signals`` the family needs (e.g. ``("trunk_tilt",)``).
    requires: ClassVar[tuple[str, ...]] = ()
    #: How much correct executions of *different people* differ in this family's deviation,
    #: in the deviation's unit (radians for angles); graders add its square to the spread.
    #: None: no such tolerance (the spread is the training demonstrations' own).
    tolerance: ClassVar[float | None] = None
    #: The unit of the family's deviation: "rad" for angles, else e.g. "fraction".
    unit: ClassVar[str] = "rad"

    @property
    def options(self) -> dict[str, Any]:
        """The keyword arguments that rebuild this family (saved with trained models)."""
        return {}

    @property
    def desires_expert_mean(self) -> bool:
        """True when the desired value is the training demonstrations' mean (``desired: expert``),
        so that a leave-one-out value compares a demonstration with the mean of the others."""
        return False

    @abstractmethod
    def fit(self, space: CharacteristicSpace, demos: Sequence[Demonstration]) -> list[Basis]:
        """Fix desired values from training demonstrations; return this family's bases."""

    def missing_signals(self, demo: Demonstration) -> list[str]:
        """Signals this family needs that ``demo`` lacks (its bases are then left out, with a warning)."""
        return [s for s in self.requires if s not in demo.signals]

    def values(self, basis: Basis, space: CharacteristicSpace, demo: Demonstration, x: np.ndarray) -> np.ndarray:
        """The demonstration's characteristic at phases ``x``, shape (len(x),) (distributed families).

        It depends on the basis' ``characteristic`` and ``dim`` only, not on its segment: the
        expert side evaluates a family's bases of one characteristic and dimension together.
        Default: the model's own characteristic, ``space.expert_values``.
        """
        return space.expert_values(demo, basis.characteristic, basis.dim, np.atleast_1d(x))

    def value(self, basis: Basis, space: CharacteristicSpace, demo: Demonstration) -> float:
        """The demonstration's characteristic for one basis (scalar families)."""
        raise UnsupportedError(f"objective {self.name!r} is distributed: it has values(), not value()")

    def desired_values(self, basis: Basis, x: np.ndarray) -> np.ndarray:
        """``v(x)`` for one of this family's bases at phases ``x``, shape (len(x),)."""
        return np.zeros(np.shape(x))

    def deviation(
        self,
        basis: Basis,
        space: CharacteristicSpace,
        demo: Demonstration,
        x: np.ndarray | None,
        values: np.ndarray | float,
        desired: np.ndarray | float,
    ) -> np.ndarray | float:
        """The signed deviation a basis squares: the demonstration's ``values`` against ``desired``.

        Distributed families get the phases ``x`` (shape (m,)) and arrays of that
        shape; scalar families ``x=None`` and floats. Default ``values - desired``;
        a family overrides it where a plain difference is not what is judged (a
        one-sided shortfall, a weight that depends on the pose).
        """
        return values - desired

    def feedback_text(self, basis: Basis, own: float, desired: float, demo: Demonstration | None = None) -> str | None:
        """A sentence for a flagged deviation of one of this family's bases, or None (a generic one).

        ``own`` and ``desired`` are the demonstration's characteristic and the desired
        value where it deviates most (scalar families: the two values); ``demo`` the
        graded demonstration. The text may hold ``{part}``, replaced by where in the
        movement (e.g. "in 40-60% of the movement").
        """
        return None

    def expert_desired(self, basis: Basis, space: CharacteristicSpace, x: np.ndarray) -> np.ndarray:
        """The desired value the expert side is measured against, shape (len(x),).

        Default :meth:`desired_values`; a model-side family measures against the
        space's tabulated ``space.desired`` (what its QP uses), so both sides agree.
        """
        return self.desired_values(basis, x)

    def breakpoints(self, basis: Basis, space: CharacteristicSpace, demo: Demonstration) -> np.ndarray:
        """Phases where :meth:`values` (and :meth:`deviation`) of the demonstration may be non-smooth.

        The expert side's quadrature cuts its panels there, so that it integrates a piecewise
        polynomial exactly: a family whose values are interpolated between samples gives the
        samples' phases. Default: the space's (:meth:`CharacteristicSpace.breakpoints`), right
        for values read from ``space.expert_values``.
        """
        return np.asarray(space.breakpoints(demo), dtype=float)

    def desired_breakpoints(self, basis: Basis, space: CharacteristicSpace) -> np.ndarray:
        """Phases where :meth:`expert_desired` may be non-smooth; default none (a constant)."""
        return np.zeros(0)

    def expert_value(
        self,
        basis: Basis,
        space: CharacteristicSpace,
        demo: Demonstration,
        domain: tuple[float, float] | None = None,
    ) -> float:
        """``J^e_b(d)``: the basis integral over the demonstration's own characteristic.

        ``domain`` overrides the integration range (default: the demonstration's own).
        The quadrature cuts at :meth:`breakpoints` and :meth:`desired_breakpoints`, so that it
        is exact where the integrand is a polynomial between them. Scalar families give
        ``(value - v)^2``.
        """
        missing = self.missing_signals(demo)
        if missing:
            raise ConfigError(f"demonstration {demo.name!r} lacks the signal(s) {missing} that {self.name!r} needs")
        if not self.distributed:
            desired = float(self.expert_desired(basis, space, np.zeros(1))[0])
            return float(self.deviation(basis, space, demo, None, self.value(basis, space, demo), desired) ** 2)
        from psmkit.objectives import basis_integrals

        low, high = space.segment_domain(basis.segment, demo=demo, domain=domain)
        # split where the demonstration's own range ends: its characteristic jumps to rest there
        cuts = sorted({low, high, *(c for c in (space.own_range(demo) if domain is not None else ()) if low < c < high)})
        # and the composite rule's panels wherever the values or the desired value may be non-smooth
        breaks = np.concatenate([self.breakpoints(basis, space, demo), self.desired_breakpoints(basis, space)])
        return float(basis_integrals(
            lambda x: self.deviation(
                basis, space, demo, x, self.values(basis, space, demo, x), self.expert_desired(basis, space, x)
            ),
            [list(zip(cuts[:-1], cuts[1:]))],
            breaks,
        )[0])

    def model_quadratic(
        self, basis: Basis, space: CharacteristicSpace
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """``(L, r)`` with ``J^m_b(p) = ||L @ p - r||^2``: L shape (m, P); None if evaluation-only.

        Default: the basis integral of the model's characteristic against
        ``space.desired`` over the segment of the bound context. The model's QP
        is built from what this returns. It must depend only on the basis and the
        space (desired values live in the space), so that a loaded model plans as
        the trained one did.
        """
        if not (self.model_side and basis.model_side):
            return None
        from psmkit.objectives import characteristic_quadratic

        low, high = space.segment_domain(basis.segment)
        return characteristic_quadratic(
            space, basis.characteristic, basis.dim, low, high, lambda x: space.desired(basis, x)
        )


# ----------------------------------------------------------------------- constraints


@dataclass
class LinearConstraints:
    """Rows ``lower <= A @ p <= upper`` (equalities have lower == upper).

    ``labels[i]`` names row i for error messages, e.g. ``"joint velocity elbow_flexion at x=0.8"``;
    ``phases[i]`` is the phase the row is imposed at (NaN for a row not tied to one phase).
    Subclasses that add per-row fields list them in :attr:`ROW_FIELDS`, so :meth:`select` keeps them.
    """

    A: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    labels: list[str]
    source: str = ""
    phases: np.ndarray | None = None

    #: Fields with one entry per row.
    ROW_FIELDS: ClassVar[tuple[str, ...]] = ("A", "lower", "upper", "labels", "phases")

    def __post_init__(self) -> None:
        m = self.A.shape[0]
        if self.phases is None:
            self.phases = np.full(m, np.nan)
        self.phases = np.asarray(self.phases, dtype=float)
        if self.lower.shape != (m,) or self.upper.shape != (m,) or len(self.labels) != m or self.phases.shape != (m,):
            raise ValueError(
                f"constraint set {self.source!r}: A has {m} rows but lower {self.lower.shape}, "
                f"upper {self.upper.shape}, {len(self.labels)} labels and phases {self.phases.shape}"
            )

    def select(self, keep: np.ndarray) -> LinearConstraints:
        """The rows where ``keep`` (bool, shape (m,)) is true, with every per-row field."""
        keep = np.asarray(keep, dtype=bool)
        pick = np.flatnonzero(keep)
        changes = {}
        for item in fields(self):
            if item.name not in self.ROW_FIELDS:
                continue
            value = getattr(self, item.name)
            changes[item.name] = value[keep] if isinstance(value, np.ndarray) else [value[i] for i in pick]
        return replace(self, **changes)

    def describe(self, rows: np.ndarray, excess: np.ndarray) -> str:
        """What the violated ``rows`` (indices) with their ``excess`` (same shape) are, for a person."""
        rows = np.asarray(rows, dtype=int)
        worst = rows[np.argsort(-np.asarray(excess))][:3]
        return f"{self.source}: " + "; ".join(self.labels[r] for r in worst)


@dataclass
class LimitReport:
    """Peak-to-limit fractions of a rolled-out trajectory, per joint and limit kind.

    ``peaks[joint][kind]`` holds ``peak`` (the signed value with the largest
    magnitude), ``limit``, ``fraction`` (1 is at the limit), ``time`` [s] and
    ``unit``; for ``position`` also ``lower`` and ``upper`` (the joint range [rad]).
    """

    source: str
    robot: str
    peaks: dict[str, dict[str, dict[str, Any]]]
    duration: float

    @property
    def fractions(self) -> dict[str, dict[str, float]]:
        """``{joint: {kind: fraction}}``."""
        return {joint: {kind: float(e["fraction"]) for kind, e in per.items()} for joint, per in self.peaks.items()}

    def worst(self) -> float:
        """The largest fraction over joints and kinds."""
        return max((e["fraction"] for per in self.peaks.values() for e in per.values()), default=float("nan"))

    def table(self, title: str | None = None) -> str:
        """A plain-text table, one row per joint, one column per limit kind.

        A cell reads ``fraction (|peak|/limit)``; for positions ``fraction (angle in
        [lower, upper], margin m)`` with ``m`` the smaller distance [rad] to either end
        of the range over the motion. A fraction above 1 exceeds the limit.
        """
        kinds = list(dict.fromkeys(kind for per in self.peaks.values() for kind in per))
        units = {kind: next(per[kind]["unit"] for per in self.peaks.values() if kind in per) for kind in kinds}
        header = ["joint"] + [f"{kind} [{units[kind]}]" for kind in kinds]
        rows = []
        for joint, per in self.peaks.items():
            cells = [joint]
            for kind in kinds:
                entry = per.get(kind)
                if entry is None:
                    cells.append("-")
                elif "lower" in entry:
                    margin = entry.get("margin")
                    shown = "" if margin is None else f", margin {margin:.3g}"
                    cells.append(
                        f"{entry['fraction']:.3f} ({entry['peak']:.3g} in [{entry['lower']:.3g}, {entry['upper']:.3g}]{shown})"
                    )
                else:
                    cells.append(f"{entry['fraction']:.3f} ({abs(entry['peak']):.3g}/{abs(entry['limit']):.3g})")
            rows.append(cells)
        widths = [max(len(r[c]) for r in [header] + rows) for c in range(len(header))]
        lines = [title or f"robot {self.robot!r}: peak as a fraction of the limit (peak/limit), verified on the rolled-out motion"]
        lines.append("  ".join(h.ljust(w) for h, w in zip(header, widths)))
        lines += ["  ".join(c.ljust(w) for c, w in zip(r, widths)) for r in rows]
        lines.append(f"largest fraction {self.worst():.3f}; duration {self.duration:.3f} s")
        return "\n".join(lines)

    def to_json(self) -> dict[str, Any]:
        """JSON-friendly form."""
        return {"source": self.source, "robot": self.robot, "peaks": copy.deepcopy(self.peaks),
                "fractions": self.fractions, "duration": float(self.duration)}


class ConstraintSet(_Named, ABC):
    """Linear constraints on a model's parameters, built for one start/goal context.

    A model honours a set in one of the ways in :attr:`honoured_by` (keys of
    :data:`CONSTRAINT_WAYS`) that its :attr:`TrajectoryModel.constraint_support`
    includes; :func:`check_constraint_support` refuses any other combination.

    The build context (a dict) holds ``grid`` (phases, shape (m,)), ``model``
    (with ``joint_names``), ``phase_axes`` (V, shape (n, n), ``q = V q'``),
    ``x_range`` (start and goal phase), ``start`` and ``goal`` (poses, shape
    (n,), or None), and, for sets that :attr:`needs_path` in the timing
    stage, ``path``: a callable ``x -> (q, dq/dx, d2q/dx2)``, each shape (len(x), n).
    """

    #: The ways this set can be honoured (any one suffices).
    honoured_by: ClassVar[frozenset[str]] = frozenset({"rows"})
    #: True: some rows need the model's fixed path (``context["path"]``); a model
    #: that solves shape, then timing, builds the set once per stage.
    needs_path: ClassVar[bool] = False

    @abstractmethod
    def build(self, space: CharacteristicSpace, context: dict[str, Any]) -> LinearConstraints:
        """Rows for this context (start, goal, phase range, and for timing the fixed path)."""

    def max_phase_speed(self) -> float | None:
        """The largest phase speed [rad/s] this set allows, or None (the ``phase_speed`` way)."""
        return None

    def timing_scale(self, context: dict[str, Any]) -> float:
        """The largest ``lambda <= 1`` such that the planned timing scaled by it meets this set.

        ``E -> lambda E`` and ``u -> lambda u`` (a uniform time stretch by
        ``1/sqrt(lambda)``). Context: the build context with ``path`` and
        ``energy``, ``effort`` (planned ``xdot^2`` [rad^2/s^2] and ``u``
        [rad/s^2] at ``grid``, shape (m,)). Default 1 (no stretch needed).
        """
        return 1.0

    def terminal_limits(self, goal: np.ndarray, joint_names: Sequence[str]) -> dict[str, np.ndarray] | None:
        """``{"velocity": (n,), "acceleration": (n,)}`` bounds [rad/s, rad/s^2] for the law that
        brings the arm to rest at ``goal``, or None (no bounds)."""
        return None

    def verify(self, trajectory: Trajectory) -> LimitReport | None:
        """Check a rolled-out trajectory against this set; None if the set has nothing to check."""
        return None


def check_constraint_support(model: TrajectoryModel, constraints: Sequence[ConstraintSet]) -> None:
    """Refuse constraint sets the model cannot honour, with the reason.

    Raises
    ------
    UnsupportedError
        Naming the model, the set, the ways the set can be met and the ways the model supports.
    """
    for constraint in constraints:
        if not isinstance(constraint, ConstraintSet):
            raise ConfigError(f"{constraint!r} is not a psmkit.ConstraintSet")
        if constraint.honoured_by & model.constraint_support:
            continue
        needed = "; or ".join(f"{way} ({CONSTRAINT_WAYS.get(way, way)})" for way in sorted(constraint.honoured_by))
        offered = ", ".join(sorted(model.constraint_support)) or "none"
        raise UnsupportedError(
            f"model {model.name!r} cannot honour constraint set {constraint.name!r}: the set is met through "
            f"{needed}, and {model.name!r} supports {offered}"
        )


# ------------------------------------------------------------------------ evaluators


@dataclass
class PenaltyCurve:
    """An instantaneous penalty along the movement.

    phase, time, values : arrays of shape (m,): phase x, time [s], penalty density.
    """

    phase: np.ndarray
    time: np.ndarray
    values: np.ndarray


@dataclass
class Evaluation:
    """How one demonstration scored.

    penalty : total penalty (larger is worse).
    breakdown : per-characteristic penalties (effort, position, direction, ... trunk_tilt).
    curves : instantaneous penalties by characteristic.
    feedback : human-readable messages, worst first.
    """

    name: str
    label: str
    penalty: float
    breakdown: dict[str, float] = field(default_factory=dict)
    curves: dict[str, PenaltyCurve] = field(default_factory=dict)
    feedback: list[str] = field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        """JSON-friendly summary (curves left out)."""
        return {
            "name": self.name,
            "label": self.label,
            "penalty": float(self.penalty),
            "breakdown": {k: float(v) for k, v in self.breakdown.items()},
            "feedback": list(self.feedback),
        }


class Evaluator(_Named, ABC):
    """Grades new executions of a motion against training demonstrations."""

    def supports_model(self, model: TrajectoryModel | None) -> str | None:
        """None if this evaluator can grade with ``model`` (None: no model); else why not."""
        return None

    @abstractmethod
    def fit(self, demos: Sequence[Demonstration], model: TrajectoryModel | None = None) -> Evaluator:
        """Fit on training demonstrations (and the trained model, for model-based metrics)."""

    @abstractmethod
    def score(self, demo: Demonstration) -> Evaluation:
        """Score one demonstration."""

    def score_many(self, demos: Sequence[Demonstration]) -> list[Evaluation]:
        """Score several demonstrations."""
        return [self.score(demo) for demo in demos]

    def grading_weights(self) -> str | None:
        """Where the weights this evaluator grades with come from, in a few words (shown by
        ``psmkit train`` beside the model's own weights); None: it weighs no bases."""
        return None

    def stream(
        self,
        *,
        name: str = "stream",
        label: str = "unlabelled",
        metadata: dict[str, Any] | None = None,
        smoothing_window_s: float = 0.1,
    ) -> StreamingGrader:
        """A grader that scores one new execution sample by sample, while it is under way.

        Returns a :class:`psmkit.streaming.StreamingGrader`, whose ``finish()`` equals
        :meth:`score` of the whole recording; the keywords are that recording's
        :class:`~psmkit.Demonstration` fields. Default: refused, for evaluators that can
        only grade a whole recording.

        Raises
        ------
        UnsupportedError
            Naming the evaluator.
        """
        raise UnsupportedError(
            f"evaluator {self.name!r} cannot grade while the movement is under way (it has no stream()); "
            "grade the whole recording with score() or psmkit.evaluate"
        )

    @abstractmethod
    def to_data(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Plain arrays and JSON metadata for saving."""

    @classmethod
    @abstractmethod
    def from_data(
        cls, arrays: dict[str, np.ndarray], meta: dict[str, Any], model: TrajectoryModel | None = None
    ) -> Evaluator:
        """Rebuild a fitted evaluator; executes no stored code."""


# -------------------------------------------------------------------------- learners


@dataclass
class LearnedWeights:
    """Basis weights with their names and how they were found.

    weights : shape (K,), nonnegative. record : one dict per iteration.
    """

    weights: np.ndarray
    basis_names: tuple[str, ...]
    learner: str
    record: list[dict[str, Any]] = field(default_factory=list)
    converged: bool = True

    def as_dict(self) -> dict[str, float]:
        """Weights by basis name."""
        return dict(zip(self.basis_names, map(float, self.weights)))


class WeightLearningProblem(ABC):
    """What a weight learner sees: bases, expert values and the inner optimisation.

    basis_names : tuple of K names. groups : tuple of K group names.
    expert_values : array (N, K), ``J^e_b(d)``.
    model_side : bool array (K,), whether basis b enters the QP.
    capabilities : what the problem offers beyond :meth:`solve_inner` (keys of
    :data:`LEARNING_CAPABILITIES`); the other methods raise :class:`~psmkit.UnsupportedError`.
    """

    basis_names: tuple[str, ...]
    groups: tuple[str, ...]
    model_side: np.ndarray
    capabilities: ClassVar[frozenset[str]] = frozenset()

    @property
    @abstractmethod
    def expert_values(self) -> np.ndarray:
        """``J^e_b(d)``, shape (N, K)."""

    @property
    @abstractmethod
    def n_demonstrations(self) -> int:
        """N."""

    @abstractmethod
    def solve_inner(self, weights: np.ndarray, demo_index: int) -> np.ndarray:
        """``J^m(p*_d)``, shape (K,), at the optimum of ``w^T J^m`` for demonstration d."""

    def leave_one_out_values(self) -> np.ndarray:
        """``J_b(d)`` with the desired value the mean of the *other* demonstrations, shape (N, K)."""
        raise UnsupportedError(f"{type(self).__name__} offers no leave_one_out_values")

    def solve_params(self, weights: np.ndarray, demo_index: int) -> np.ndarray:
        """The optimal model parameters ``p*_d`` for ``weights`` (shape (K,)), shape (P,)."""
        raise UnsupportedError(f"{type(self).__name__} offers no solve_params")

    def weight_gradient(
        self, weights: np.ndarray, demo_index: int, p: np.ndarray, loss_gradient: np.ndarray
    ) -> np.ndarray:
        """``dL/dw`` (shape (K,)) of a loss of ``p*_d`` given ``dL/dp`` (shape (P,)) at the last solution ``p``."""
        raise UnsupportedError(f"{type(self).__name__} offers no weight_gradient")

    def matching_terms(
        self, demo_index: int, characteristics: Sequence[str]
    ) -> list[tuple[str, np.ndarray, np.ndarray]]:
        """``(characteristic, L, r)`` with ``||L p - r||^2`` how far parameters ``p`` are from demonstration d."""
        raise UnsupportedError(f"{type(self).__name__} offers no matching_terms")

    def for_reproduction(self, leave_one_out: bool = False) -> WeightLearningProblem:
        """The same problem with each demonstration's inner problem posed as the model reproduces it
        (from its first pose to its last, at rest), with ``leave_one_out`` the desired values of
        the other demonstrations."""
        raise UnsupportedError(f"{type(self).__name__} offers no for_reproduction")


class WeightLearner(_Named, ABC):
    """Learns basis weights from demonstrations (inverse optimal control)."""

    #: What the learner needs of the problem (keys of :data:`LEARNING_CAPABILITIES`).
    requires: ClassVar[frozenset[str]] = frozenset()
    #: The smallest number of training demonstrations the learner works with.
    min_demonstrations: ClassVar[int] = 1

    @abstractmethod
    def learn(self, problem: WeightLearningProblem) -> LearnedWeights:
        """Learn weights for the problem's bases."""


def check_learner_support(learner: WeightLearner, problem: WeightLearningProblem, model: str = "the model") -> None:
    """Refuse a learner whose needs the problem does not meet, with the reason.

    Raises
    ------
    UnsupportedError
        Naming the learner, what it needs that the problem lacks, and what the problem offers.
    """
    missing = sorted(learner.requires - problem.capabilities)
    if missing:
        needs = "; ".join(f"{m}: {LEARNING_CAPABILITIES.get(m, m)}" for m in missing)
        offered = ", ".join(sorted(problem.capabilities)) or "nothing beyond solve_inner"
        raise UnsupportedError(
            f"learner {learner.name!r} needs what {model}'s weight problem does not offer ({needs}); it offers {offered}"
        )
    if problem.n_demonstrations < learner.min_demonstrations:
        raise ConfigError(
            f"learner {learner.name!r} needs at least {learner.min_demonstrations} training demonstrations, "
            f"got {problem.n_demonstrations}"
        )


# -------------------------------------------------------------------------- datasets


@dataclass(frozen=True)
class DroppedItem:
    """An episode or file a dataset did not keep, and why."""

    name: str
    reason: str


class DatasetSource(_Named, ABC):
    """Yields labelled demonstrations; owns its preprocessing.

    Options come as keyword arguments (the same names as the config group's
    keys). After :meth:`load`, :attr:`dropped` lists everything not kept.
    """

    #: The option that selects one exercise (e.g. ``exercise``, ``movement``); None: the source
    #: yields every exercise at once, each demonstration naming its own in ``metadata["exercise"]``.
    exercise_option: ClassVar[str | None] = None

    def exercises(self) -> list[str]:
        """The exercises this source can yield with :attr:`exercise_option` (empty: unknown or none)."""
        return []

    def __init__(self, **options: Any) -> None:
        self.options = options
        self.dropped: list[DroppedItem] = []

    @abstractmethod
    def load(self) -> list[Demonstration]:
        """Every kept demonstration, labelled."""

    def settings(self) -> dict[str, Any]:
        """The resolved preprocessing settings, stored with trained models."""
        return {"name": self.name, **copy.deepcopy(self.options)}

    @classmethod
    def example(cls, directory: Path) -> dict[str, Any]:
        """Write a small example of this source's input under ``directory``; return the options that load it.

        ``directory`` exists and is empty. The example is a few labelled
        demonstrations in the source's own input format (files, a folder layout),
        small enough to load in a second; the contract tests
        (:mod:`psmkit.testing`, ``psmkit plugins --check``) load every dataset
        through it. Default ``{}``: the source needs no input (it generates its
        demonstrations, or its defaults find them).
        """
        return {}
