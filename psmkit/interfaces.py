"""The abstract interfaces every plugin implements.

The core knows these interfaces and nothing of the plugins behind them. Each
kind has a registry key (see :data:`KINDS`): a plugin class sets the class
attribute ``name``, the name configs and API calls use for it.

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
from dataclasses import dataclass, field
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np

from psmkit.demonstration import Demonstration, Trajectory

__all__ = [
    "Controller",
    "TrajectoryModel",
    "CharacteristicSpace",
    "Basis",
    "BasisObjective",
    "LinearConstraints",
    "ConstraintSet",
    "PenaltyCurve",
    "Evaluation",
    "Evaluator",
    "LearnedWeights",
    "WeightLearningProblem",
    "WeightLearner",
    "DroppedItem",
    "DatasetSource",
]

#: ``q, qd -> qdd`` in joint space: positions [rad] and velocities [rad/s], shape (n,),
#: to accelerations [rad/s^2], shape (n,).
Controller = Callable[[np.ndarray, np.ndarray], np.ndarray]


class _Named:
    """Mixin: every registered class carries its registry name and a readable repr."""

    name: ClassVar[str] = ""

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.name!r}>"


# ---------------------------------------------------------------------------- models


class TrajectoryModel(_Named, ABC):
    """A motion model learned from demonstrations (PSM, DMP, GMM...).

    Models that can be optimised against weighted basis objectives return a
    :class:`CharacteristicSpace` from :meth:`characteristic_space`; the others
    return None and are reproduced as they were fitted.
    """

    #: Names of the joints, set by :meth:`fit`.
    joint_names: tuple[str, ...] = ()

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
    """

    #: Characteristic group used in per-characteristic penalties.
    group: ClassVar[str] = ""

    @abstractmethod
    def fit(self, space: CharacteristicSpace, demos: Sequence[Demonstration]) -> list[Basis]:
        """Fix desired values from training demonstrations; return this family's bases."""

    @abstractmethod
    def expert_value(
        self,
        basis: Basis,
        space: CharacteristicSpace,
        demo: Demonstration,
        domain: tuple[float, float] | None = None,
    ) -> float:
        """``J^e_b(d)``: the basis integral over the demonstration's own characteristic.

        ``domain`` overrides the integration range (default: the demonstration's own).
        """

    def desired_values(self, basis: Basis, x: np.ndarray) -> np.ndarray:
        """``v(x)`` for one of this family's bases at phases ``x``, shape (len(x),)."""
        return np.zeros(np.shape(x))

    def model_quadratic(
        self, basis: Basis, space: CharacteristicSpace
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """``(L, r)`` with ``J^m_b(p) = ||L @ p - r||^2``: L shape (m, P); None if evaluation-only."""
        return None


# ----------------------------------------------------------------------- constraints


@dataclass
class LinearConstraints:
    """Rows ``lower <= A @ p <= upper`` (equalities have lower == upper).

    ``labels[i]`` names row i for error messages, e.g. ``"joint velocity elbow_flexion at x=0.8"``.
    """

    A: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    labels: list[str]
    source: str = ""

    def __post_init__(self) -> None:
        m = self.A.shape[0]
        if self.lower.shape != (m,) or self.upper.shape != (m,) or len(self.labels) != m:
            raise ValueError(
                f"constraint set {self.source!r}: A has {m} rows but lower {self.lower.shape}, "
                f"upper {self.upper.shape} and {len(self.labels)} labels"
            )


class ConstraintSet(_Named, ABC):
    """Linear constraints on a model's parameters, built for one start/goal context.

    ``stage`` says which block the rows act on, for models that solve shape and
    timing apart (the PSM): ``"shape"`` (lateral path), ``"timing"`` (effort and
    kinetic energy, built once the path is fixed).
    """

    stage: ClassVar[str] = "timing"

    @abstractmethod
    def build(self, space: CharacteristicSpace, context: dict[str, Any]) -> LinearConstraints:
        """Rows for this context (start, goal, phase range, and for timing the fixed path)."""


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

    @abstractmethod
    def fit(self, demos: Sequence[Demonstration], model: TrajectoryModel | None = None) -> Evaluator:
        """Fit on training demonstrations (and the trained model, for model-based metrics)."""

    @abstractmethod
    def score(self, demo: Demonstration) -> Evaluation:
        """Score one demonstration."""

    def score_many(self, demos: Sequence[Demonstration]) -> list[Evaluation]:
        """Score several demonstrations."""
        return [self.score(demo) for demo in demos]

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


@runtime_checkable
class WeightLearningProblem(Protocol):
    """What a weight learner sees: bases, expert values and the inner optimisation.

    basis_names : tuple of K names. groups : tuple of K group names.
    expert_values : array (N, K), ``J^e_b(d)``.
    model_side : bool array (K,), whether basis b enters the QP.
    """

    basis_names: tuple[str, ...]
    groups: tuple[str, ...]
    expert_values: np.ndarray
    model_side: np.ndarray

    @property
    def n_demonstrations(self) -> int: ...

    def solve_inner(self, weights: np.ndarray, demo_index: int) -> np.ndarray:
        """``J^m(p*_d)``, shape (K,), at the optimum of ``w^T J^m`` for demonstration d."""
        ...


class WeightLearner(_Named, ABC):
    """Learns basis weights from demonstrations (inverse optimal control)."""

    @abstractmethod
    def learn(self, problem: WeightLearningProblem) -> LearnedWeights:
        """Learn weights for the problem's bases."""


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

    def __init__(self, **options: Any) -> None:
        self.options = options
        self.dropped: list[DroppedItem] = []

    @abstractmethod
    def load(self) -> list[Demonstration]:
        """Every kept demonstration, labelled."""

    def settings(self) -> dict[str, Any]:
        """The resolved preprocessing settings, stored with trained models."""
        return {"name": self.name, **copy.deepcopy(self.options)}
