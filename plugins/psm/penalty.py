"""Evaluator plugin ``psm_penalty``: grade a demonstration by weighted basis objectives.

Every basis is one characteristic on one segment of a movement's progress, or
one number per demonstration. For demonstration d the basis value is
``J_b(d) = integral over the segment of dev(g_d(x), v(x))^2 dx`` with ``g_d`` its
characteristic, ``v`` the training demonstrations' mean (every person counted
the same) and ``dev`` the family's deviation (a difference unless the family
says otherwise); scalar bases ``dev(g_d, v)^2``.

Two progress variables (``progress``):

``anatomical`` (default)
    The exercise's main anatomical angle (elevation, or axial rotation for a
    rotation exercise) as a fraction of the reference range
    (:class:`psmkit.anatomy.AnatomicalSpace`), with the anatomical families of
    :mod:`psmkit_plugins.anatomy` (range of motion, trunk lean, plane of
    elevation, elbow, held elevation, axial rotation, tempo). They mean the same
    for every person, so the grade transfers to people the library has never
    seen; no model is needed (any model's training demonstrations work). Spreads
    ``sigma_b^2 = spread_factor * D_b + tau_b^2``: ``D_b`` the training set's
    leave-one-out spread (per repetition for one therapist, per *person* when
    the training set holds at least 3 people, ``metadata["subject"]``: then it
    is the between-person spread), ``tau_b`` the family's tolerance, how much
    correct executions of different people differ. ``J_b`` is the mean over the
    segment (the integral over its nominal width).
``phase``
    The PSM's own phase with its bases (effort, kinetic energy, position,
    direction, curvature) and the families of
    :mod:`psmkit_plugins.grading_families`: the published method's side, which
    is perfect within a person and weak across people (docs/evaluation.md).

Options (``conf/evaluator/psm_penalty.yaml``; defaults chosen by measurement, docs/evaluation.md)
---------------------------------------------------------------------------------------------
progress : "anatomical" (default) or "phase"
motion : "auto" (default), "elevation" or "rotation"
    The exercise's main motion (anatomical progress): ``metadata["main_motion"]``
    of the training demonstrations, else the humerothoracic angle that moves most.
n_segments : int, default 5
    Segments of the anatomical progress.
cohort : "auto" (default), true or false
    Leave one *person* out for the spreads when the training set holds at least 3 people.
mode : "deviation" (default) or "ratio"
    ``deviation``: the weighted deviation from the expert, ``w^T J^e``.
    ``ratio``: the published ``w^T J^e / w^T J^m`` (eq. 20), ``J^m`` the optimal
    PSM from the demonstration's own start over its own phase range (one QP
    on the fast path), model-side bases and the model's weights only, own
    domain, weighted sum.
domain : "union" (default) or "own"
    Integrate over the demonstration's own phase range, or over the union of
    the training and the demonstration's ranges (outside its own range a
    demonstration rests at its end point: position and tilt held, direction
    and curvature zero) so that a short movement cannot look good.
aggregation : "log_mean" (default), "log_groups" or "sum"
    ``log_mean``: ``P = sum over groups g of ln(1 + mean_{b in g} z_b)``;
    ``log_groups``: ``sum_g mean_{b in g} ln(1 + z_b)``;
    ``sum``: ``sum_b z_b``. The logs count each characteristic group equally
    and keep one extreme group from dominating.
weights : "consistency" (default) or "model"
    ``z_b = J_b / (spread_factor * spread_b)`` with ``spread_b`` the
    therapist's leave-one-out spread over this evaluator's domain (each
    training demonstration scored against the mean of the others, shrunk by
    ``shrinkage`` towards its group's mean spread, floored by the
    tolerances); or the model's learned weights (any learner),
    ``z_b = w_b J_b / (spread_factor * c)`` with ``c`` the median of
    ``w_b spread_b`` (evaluation-only bases keep ``1 / spread_b``).
groups : list of str
    The groups the total penalty sums (the breakdown reports every group).
    Default (anatomical): range, trunk, lean_peak, plane, elbow, hold, start,
    elbow_flexion and rhythm; axial rotation and tempo are reported, not summed. Default (phase): position,
    direction, curvature, trunk_tilt, range and acceleration_profile; effort,
    kinetic energy (tempo) and the absolute start posture are personal style
    that does not transfer across people, and are reported, not summed.
families : list of str or {name: ..., options}
    Evaluation-only objective families (default (anatomical): anatomical_range,
    trunk_lean, lean_peak, plane_of_elevation, elbow_change, elevation_hold,
    axial_change, tempo, start_angles, elbow_flexion, rhythm; (phase): trunk_tilt, acceleration_profile,
    range_of_motion, start_posture).
reference : "expert" (default) or "model"
    Desired values of the model's bases in ``deviation`` mode: the training
    mean, or the model's own (e.g. the ``paper`` preset's q^N).
shrinkage : float, default 0.5
spread_factor : float, default 1 (anatomical) or 4 (phase)
    Factor on the training set's own spread. (phase: other people vary more
    than the therapist's own repetitions, about twice the amplitude, four times
    the squared deviation.)
tolerance_scale : float, default 1
    Factor on every family's tolerance (anatomical).
range_tolerance : float, default 0.05
    (phase) Floor of the range-of-motion spread: 5% of the therapist's range.
tolerances : mapping of group to value
    (anatomical) Overrides of the families' tolerances ``tau``: degrees for
    angles, a fraction for the range, a log ratio for tempo.
    (phase, default {trunk_tilt: 1}) Floors of the spread of angle
    characteristics [deg] (``tol^2`` times the segment width).
threshold_factor, flag_z, thresholds, feedback_groups : feedback
    A group in ``feedback_groups`` (default: ``groups`` and ``start``) is
    flagged when its penalty exceeds ``threshold_factor`` times the largest of
    the training demonstrations' own (leave-one-out) penalties and
    ``ln(1 + flag_z)``, or the threshold set in ``thresholds``.
curve_points, max_messages : int

A demonstration that never advances in phase (it moves against the
training demonstrations' direction) is graded as resting at its start pose,
with a warning and the message "did not move along the prescribed movement".

Outputs: :class:`psmkit.Evaluation` with the total ``penalty``, the
``breakdown`` per group, ``curves`` (the instantaneous penalty per group as a
:class:`psmkit.PenaltyCurve`: the x-derivative of the group's cumulative
weighted basis integral) and ``feedback``.
"""

from __future__ import annotations

import logging
import math
import warnings
import weakref
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

import psmkit
from psmkit.anatomy import AnatomicalSpace
from psmkit.errors import ConfigError, PhaseMonotonicityError, PoseError, TooFewSamplesError
from psmkit.feedback import Finding, feedback, flagged_interval, learn_thresholds
from psmkit.kinematics import ARM_JOINTS
from psmkit.objectives import basis_integrals, shrunk_spread

__all__ = ["PSMPenalty", "DEFAULT_GROUPS", "DEFAULT_FAMILIES", "ANATOMICAL_FAMILIES", "ANATOMICAL_GROUPS"]

log = logging.getLogger("psmkit.evaluators")

#: Groups the default total sums: the shape of the path, the trunk tilt, the range of motion
#: and the tempo-free acceleration profile; chosen by measurement
#: (docs/evaluation.md). Tempo and the absolute start posture are reported, not summed.
DEFAULT_GROUPS: tuple[str, ...] = (
    "position", "direction", "curvature", "trunk_tilt", "range", "acceleration_profile",
)
#: Groups of the published ratio (every Table I family).
RATIO_GROUPS: tuple[str, ...] = ("effort", "kinetic_energy", "position", "direction", "curvature")
#: Evaluation-only families added by default.
DEFAULT_FAMILIES: tuple[str, ...] = ("trunk_tilt", "acceleration_profile", "range_of_motion", "start_posture")
#: The anatomical progress's families and the groups its total sums (docs/evaluation.md).
ANATOMICAL_FAMILIES: tuple[str, ...] = (
    "anatomical_range", "trunk_lean", "lean_peak", "plane_of_elevation", "plane_drift", "elbow_change",
    "elbow_flexion", "elevation_hold", "start_angles", "rhythm", "smoothness", "axial_change", "tempo",
)
ANATOMICAL_GROUPS: tuple[str, ...] = (
    "range", "trunk", "lean_peak", "plane", "plane_drift", "elbow", "elbow_flexion", "hold", "start", "rhythm",
    "smoothness",
)
#: Smallest deviations [deg] that count, per group: floors of the therapist's spread (three
#: demonstrations can be nearly identical by chance).
DEFAULT_TOLERANCES: dict[str, float] = {"trunk_tilt": 1.0}

_PROGRESS = ("anatomical", "phase")
_MOTIONS = ("auto", "elevation", "rotation")
_MODES = ("deviation", "ratio")
_DOMAINS = ("union", "own")
_AGGREGATIONS = ("log_mean", "log_groups", "sum")
_WEIGHTS = ("consistency", "model")
_REFERENCES = ("expert", "model")
#: Points of the desired-value tables, spanning the cut points and half the range beyond each end.
_TABLE_POINTS = 401
_LATERAL_GROUPS = ("position", "direction", "curvature")


@dataclass(frozen=True)
class _Entry:
    """One basis as the evaluator sees it."""

    name: str
    group: str
    source: int  # -1: the model's; else the index of the family
    key: int  # index of the distributed characteristic, -1 for a scalar basis
    segment: int
    dim: int | None
    model_index: int  # index in model.bases, -1 for a family basis


def _family_spec(spec: Any) -> tuple[str, dict[str, Any]]:
    if isinstance(spec, str):
        return spec, {}
    if isinstance(spec, Mapping) and "name" in spec:
        options = dict(spec)
        return str(options.pop("name")), options
    raise ConfigError(f"psm_penalty: a family is a registered objective name or {{name: ..., options}}, got {spec!r}")


class PSMPenalty(psmkit.Evaluator):
    """Weighted basis deviations of a demonstration from the therapist, per group and along
    the movement, with feedback (see the module docstring for the options)."""

    name = "psm_penalty"

    def __init__(
        self,
        progress: str = "anatomical",
        motion: str = "auto",
        n_segments: int = 5,
        cohort: str | bool = "auto",
        tolerance_scale: float = 1.0,
        mode: str = "deviation",
        domain: str = "union",
        aggregation: str = "log_mean",
        weights: str = "consistency",
        groups: Sequence[str] | None = None,
        families: Sequence[Any] | None = None,
        reference: str = "expert",
        shrinkage: float = 0.5,
        spread_factor: float | None = None,
        range_tolerance: float = 0.05,
        tolerances: Mapping[str, float] | None = None,
        threshold_factor: float = 2.0,
        flag_z: float = 4.0,
        feedback_groups: Sequence[str] | None = None,
        thresholds: Mapping[str, float] | None = None,
        curve_points: int = 101,
        max_messages: int = 3,
    ) -> None:
        for option, value, allowed in (
            ("progress", progress, _PROGRESS), ("motion", motion, _MOTIONS),
            ("mode", mode, _MODES), ("domain", domain, _DOMAINS), ("aggregation", aggregation, _AGGREGATIONS),
            ("weights", weights, _WEIGHTS), ("reference", reference, _REFERENCES),
        ):
            if value not in allowed:
                raise ConfigError(f"psm_penalty: {option} must be one of {list(allowed)}, got {value!r}")
        anatomical = progress == "anatomical"
        if anatomical and (mode != "deviation" or weights != "consistency" or reference != "expert"):
            raise ConfigError(
                "psm_penalty: the anatomical progress grades deviations from the reference with spreads "
                "(mode: deviation, weights: consistency, reference: expert); the published ratio and the "
                "learned weights need the PSM's phase: set progress: phase"
            )
        if cohort not in ("auto", True, False):
            raise ConfigError(f"psm_penalty: cohort must be 'auto', true or false, got {cohort!r}")
        if not int(n_segments) >= 1:
            raise ConfigError(f"psm_penalty: n_segments must be at least 1, got {n_segments}")
        if not tolerance_scale >= 0:
            raise ConfigError(f"psm_penalty: tolerance_scale must not be negative, got {tolerance_scale}")
        if spread_factor is None:
            spread_factor = 1.0 if anatomical else 4.0
        if mode == "ratio" and (domain != "own" or aggregation != "sum"):
            raise ConfigError(
                "psm_penalty: mode 'ratio' is the published w^T J^e / w^T J^m over the demonstration's own "
                "phase range with a weighted sum: use domain: own and aggregation: sum"
            )
        if not 0.0 <= shrinkage <= 1.0:
            raise ConfigError(f"psm_penalty: shrinkage must lie in [0, 1], got {shrinkage}")
        if not spread_factor > 0:
            raise ConfigError(f"psm_penalty: spread_factor must be positive, got {spread_factor}")
        if range_tolerance < 0:
            raise ConfigError(f"psm_penalty: range_tolerance must not be negative, got {range_tolerance}")
        tolerances = dict((DEFAULT_TOLERANCES if not anatomical else {}) if tolerances is None else tolerances)
        for group, value in tolerances.items():
            if not value >= 0:
                raise ConfigError(f"psm_penalty: the tolerance of {group!r} must not be negative, got {value}")
        if curve_points < 3:
            raise ConfigError(f"psm_penalty: curve_points must be at least 3, got {curve_points}")
        default_groups = ANATOMICAL_GROUPS if anatomical else RATIO_GROUPS if mode == "ratio" else DEFAULT_GROUPS
        default_families = ANATOMICAL_FAMILIES if anatomical else DEFAULT_FAMILIES
        self.options: dict[str, Any] = {
            "progress": progress, "motion": motion, "n_segments": int(n_segments), "cohort": cohort,
            "tolerance_scale": float(tolerance_scale),
            "mode": mode, "domain": domain, "aggregation": aggregation, "weights": weights,
            "groups": list(groups if groups is not None else default_groups),
            "families": [
                {"name": n, **o} for n, o in map(_family_spec, default_families if families is None else families)
            ],
            "reference": reference, "shrinkage": float(shrinkage), "spread_factor": float(spread_factor),
            "range_tolerance": float(range_tolerance), "tolerances": {str(k): float(v) for k, v in tolerances.items()},
            "threshold_factor": float(threshold_factor), "flag_z": float(flag_z),
            "feedback_groups": list(
                feedback_groups if feedback_groups is not None
                else dict.fromkeys([*(groups if groups is not None else default_groups), *(() if anatomical else ("start",))])
            ),
            "thresholds": dict(thresholds or {}), "curve_points": int(curve_points), "max_messages": int(max_messages),
        }
        self.model: Any = None
        self._families: list[psmkit.BasisObjective] | None = None
        self._fitted = False
        self._static: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()

    # -- fitting ------------------------------------------------------------------------
    @property
    def anatomical(self) -> bool:
        """Whether this evaluator grades along the anatomical progress."""
        return self.options["progress"] == "anatomical"

    def grading_weights(self) -> str | None:
        if self.anatomical or self.options["weights"] == "consistency":
            # each group's tolerated spread, learned here: independent of the model's weights,
            # which are chosen for reproduction
            return "consistency: each basis by its spread over the training demonstrations, learned by psm_penalty"
        return "the model's learned weights"

    def supports_model(self, model: Any) -> str | None:
        if self.anatomical:
            # it grades the demonstrations themselves: any model (or none) of the arm's joints
            names = getattr(model, "joint_names", None) if model is not None else None
            if names and set(names) != set(ARM_JOINTS):
                return (
                    f"psm_penalty's anatomical progress reads the arm joints {list(ARM_JOINTS)}; model "
                    f"{model.name!r} moves {list(names)} (grade it with progress: phase, or dtw)"
                )
            return None
        if model is None or model.characteristic_space() is None or not getattr(model, "bases", None):
            return (
                "psm_penalty grades with a trained model's characteristic space and bases (the psm): "
                "pass the model trained with objectives, e.g. psmkit.train(demos) with model psm"
            )
        return None

    def _require_model(self, model: Any) -> Any:
        reason = self.supports_model(model)
        if reason is not None:
            raise ConfigError(reason)
        return None if self.anatomical else model.characteristic_space()

    def _anatomical_space(self, demos: Sequence[psmkit.Demonstration], people: Sequence[Any]) -> AnatomicalSpace:
        names = tuple(demos[0].joint_names)
        if set(names) != set(ARM_JOINTS):
            raise ConfigError(
                f"psm_penalty: the anatomical progress reads the arm joints {list(ARM_JOINTS)}, these "
                f"demonstrations have {list(names)}; grade them with progress: phase"
            )
        order = [names.index(j) for j in ARM_JOINTS]
        if order != list(range(len(ARM_JOINTS))):
            raise ConfigError(
                f"psm_penalty: the anatomical progress reads the arm joints in the order {list(ARM_JOINTS)}, "
                f"these demonstrations have {list(names)}"
            )
        return AnatomicalSpace.fit(demos, self.options["motion"], self.options["n_segments"], people)

    def _people(self, demos: Sequence[psmkit.Demonstration]) -> list[Any]:
        """The person of each demonstration (``metadata["subject"]``; one person if none is named)."""
        return [d.metadata.get("subject", "therapist") for d in demos]

    def _cohort(self, people: Sequence[Any]) -> bool:
        cohort = self.options["cohort"]
        return len(set(people)) >= 3 if cohort == "auto" else bool(cohort)

    @staticmethod
    def _person_mean(values: Sequence[np.ndarray], people: Sequence[Any]) -> np.ndarray:
        """The mean over people of each person's mean (every person counts the same)."""
        persons = list(dict.fromkeys(people))
        return np.mean([np.mean([v for v, p in zip(values, people) if p == person], axis=0) for person in persons], axis=0)

    @property
    def families(self) -> list[psmkit.BasisObjective]:
        """The evaluation-only families, resolved by name through the registry that created this evaluator."""
        if self._families is None:
            registry = self.require_registry()
            self._families = [
                registry.create("objective", name, **options) for name, options in map(_family_spec, self.options["families"])
            ]
        return self._families

    def fit(self, demos: Sequence[psmkit.Demonstration], model: Any = None) -> PSMPenalty:
        space = self._require_model(model)
        demos = list(demos)
        if len(demos) < 2:
            raise ConfigError("psm_penalty needs at least 2 training demonstrations (for the therapist's spread)")
        people = self._people(demos)
        if self.anatomical:
            psmkit.check_demonstration_set(demos)
            space = self._anatomical_space(demos, people)
        self.model = model
        self.space = space
        self._families = None
        self.joint_names = tuple(demos[0].joint_names if model is None else model.joint_names)
        # Distributed characteristics (keys) and the bases on them.
        self.keys: list[tuple[int, str, int | None]] = []  # (source, characteristic, dim)
        entries: list[_Entry] = []
        known = space.characteristics()

        def key_of(source: int, characteristic: str, dim: int | None) -> int:
            item = (source, characteristic, dim)
            if item not in self.keys:
                self.keys.append(item)
            return self.keys.index(item)

        for index, basis in enumerate([] if self.anatomical else model.bases):
            if basis.characteristic not in known:
                continue
            entries.append(_Entry(basis.name, basis.group, -1, key_of(-1, basis.characteristic, basis.dim),
                                  basis.segment, basis.dim, index))
        for source, family in enumerate(self.families):
            for basis in family.fit(space, demos):
                key = key_of(source, basis.characteristic, basis.dim) if family.distributed else -1
                entries.append(_Entry(basis.name, basis.group, source, key, basis.segment, basis.dim, -1))
        # What each family resolved at fit (e.g. the main motion) rebuilds it when the grader is loaded.
        self.options["families"] = [{"name": f.name, **f.options} for f in self.families]
        self.entries = entries
        self._index()
        ranges = np.array([self._own_range(d) for d in demos])
        self.training_range = (float(ranges[:, 0].min()), float(ranges[:, 1].max()))
        self.therapist_range = (0.0, 1.0) if self.anatomical else (float(ranges[:, 0].mean()), float(ranges[:, 1].mean()))
        low, high = float(space.cut_points[0]), float(space.cut_points[-1])
        margin = 0.5 * (high - low)
        self.grid = np.linspace(low - margin, high + margin, _TABLE_POINTS)
        curves = [np.array([self._values(k, d, self.grid) for k in range(len(self.keys))]) for d in demos]
        self.tables = self._person_mean(curves, people).reshape(len(self.keys), self.grid.size)
        # reference: model -- the model's own desired values for its characteristics (constant in LOO).
        fixed = set()
        if self.options["reference"] == "model":
            for entry in entries:
                if entry.source < 0 and entry.key not in fixed:
                    self.tables[entry.key] = space.desired(model.bases[entry.model_index], self.grid)
                    fixed.add(entry.key)
        scalars = np.array([[self._scalar(e, d) for e in self._scalar_entries] for d in demos]).reshape(len(demos), -1)
        self.scalar_means = self._person_mean(list(scalars), people).reshape(-1)
        # The training set's leave-one-out spread over this evaluator's domain: each repetition
        # against the mean of the others, or (a cohort) each person against the other people.
        units = people if self._cohort(people) else list(range(len(demos)))
        loo = np.zeros((len(demos), len(entries)))
        for unit in dict.fromkeys(units):
            rest = [i for i, u in enumerate(units) if u != unit]
            rest_people = [people[i] for i in rest]
            others = [demos[i] for i in rest]
            desired_scalars = self._person_mean([scalars[i] for i in rest], rest_people).reshape(-1)
            for d in (i for i, u in enumerate(units) if u == unit):
                loo[d] = self._basis_values(
                    demos[d], self._domain(self._own_range(demos[d])),
                    desired=lambda key, x, others=others, rest_people=rest_people: (
                        self._table(key, x) if key in fixed
                        else self._person_mean([self._values(key, o, x) for o in others], rest_people)
                    ),
                    scalar_desired=desired_scalars,
                    # the others' mean jumps where their ranges end (their characteristics come to
                    # rest); its kinks at every other's samples or knots are 1/M each and resolved
                    # by the pieces between the table's points and the demonstration's own breaks
                    # (spreads 2e-6 from cutting at all of them, which made a cohort's fit 4x slower)
                    desired_breaks=lambda key, others=others: (
                        self.grid if key in fixed else np.concatenate([self.grid, *(self._own_range(o) for o in others)])
                    ),
                )
        spread = shrunk_spread(loo, [e.group for e in entries], self.options["shrinkage"])
        self.spread = self._tolerated(spread) if self.anatomical else self._floored(spread, demos)
        self.scale = self._weight_scale(model)
        if self.options["mode"] == "ratio":
            self._check_ratio_weights(model)
        # Thresholds from the training demonstrations' own (leave-one-out) group penalties.
        training_groups: dict[str, list[float]] = {g: [] for g in self.group_names}
        for d in range(len(demos)):
            if self.options["mode"] == "ratio":
                breakdown = self._ratio(demos[d])[1]
            else:
                breakdown = self._aggregate(self.scale * loo[d])[1]
            for group, value in breakdown.items():
                training_groups[group].append(value)
        floor = None
        if self.options["mode"] == "deviation" and self.options["aggregation"] != "sum":
            floor = math.log1p(self.options["flag_z"])
        self.thresholds = learn_thresholds(
            training_groups, self.options["threshold_factor"], self.options["thresholds"], floor
        )
        self._fitted = True
        return self

    def _tolerated(self, spread: np.ndarray) -> np.ndarray:
        """``spread_factor * D_b + tau_b^2`` (anatomical): the training set's spread plus how much
        correct executions of different people differ (each family's tolerance, or the override)."""
        overrides = self.options["tolerances"]
        scale = self.options["tolerance_scale"]
        tau = np.zeros(len(self.entries))
        for i, entry in enumerate(self.entries):
            family = self.families[entry.source] if entry.source >= 0 else None
            value = family.tolerance if family is not None else None
            if entry.group in overrides:
                value = overrides[entry.group]
                value = math.radians(value) if family is not None and family.unit == "rad" else value
            tau[i] = scale * (value or 0.0)
        tolerated = self.options["spread_factor"] * spread + tau**2
        tiny = 1e-12 * max(float(tolerated.max(initial=0.0)), 1e-300)
        return np.maximum(tolerated, tiny)

    def _floored(self, spread: np.ndarray, demos: Sequence[psmkit.Demonstration]) -> np.ndarray:
        """Spreads no smaller than the tolerances: ``tol^2 * width`` per distributed basis (width of
        its segment over the training range), ``tol^2`` per scalar basis, the range of motion's
        ``(range_tolerance * mean range)^2``."""
        floors = np.zeros(len(self.entries))
        tolerances = {g: math.radians(v) for g, v in self.options["tolerances"].items()}
        mean_range = float(np.mean([np.subtract(*self._own_range(d)[::-1]) for d in demos]))
        for i, entry in enumerate(self.entries):
            if entry.group == "range":
                floors[i] = (self.options["range_tolerance"] * mean_range) ** 2
            tolerance = tolerances.get(entry.group)
            if tolerance is None:
                continue
            if entry.key >= 0:
                low, high = self.space.segment_domain(entry.segment, domain=self.training_range)
                floors[i] = max(floors[i], tolerance**2 * max(high - low, 0.0))
            else:
                floors[i] = max(floors[i], tolerance**2)
        tiny = 1e-12 * max(float(spread.max(initial=0.0)), 1e-300)
        return np.maximum(np.maximum(spread, floors), tiny)

    def _index(self) -> None:
        """Lookup arrays of the entries."""
        entries = self.entries
        self.group_names = list(dict.fromkeys(e.group for e in entries))
        self._group_of = np.array([self.group_names.index(e.group) for e in entries], dtype=int)
        self._distributed = np.array([e.key >= 0 for e in entries], dtype=bool)
        self._scalar_entries = [e for e in entries if e.key < 0]
        self._scalar_positions = np.flatnonzero(~self._distributed)
        self._by_key = {
            k: [(i, e) for i, e in enumerate(entries) if e.key == k] for k in range(len(self.keys))
        }

    def _weight_scale(self, model: Any) -> np.ndarray:
        """Per-basis factor turning ``J_b`` into ``z_b``, shape (K,)."""
        factor = self.options["spread_factor"]
        if self.anatomical:
            return 1.0 / self.spread  # the factor is inside the tolerated spread
        if self.options["weights"] == "consistency":
            return 1.0 / (factor * self.spread)
        learned = np.zeros(len(self.entries))
        model_weights = np.asarray(model.weights, dtype=float)
        on_model = np.array([e.model_index >= 0 for e in self.entries])
        for i, entry in enumerate(self.entries):
            if entry.model_index >= 0:
                learned[i] = model_weights[entry.model_index]
        positive = on_model & (learned > 0)
        if not positive.any():
            raise ConfigError(
                f"psm_penalty: the model's learned weights ({model.weights_learner or 'unknown learner'}) are all "
                "zero, so every weighted penalty is 0 and the ratio w^T J^e / w^T J^m is 0/0 (the reference "
                "learner's degenerate optimum, docs/evaluation.md); learn the weights with another learner "
                "or use weights: consistency"
            )
        c = float(np.median(learned[positive] * self.spread[positive]))
        scale = learned / c
        scale[~on_model] = 1.0 / self.spread[~on_model]
        return scale / factor

    def _check_ratio_weights(self, model: Any) -> None:
        weights = np.asarray(model.weights, dtype=float)
        if not np.any(weights > 0):
            raise ConfigError(
                "psm_penalty: mode 'ratio' with all learned weights zero is 0/0 (the reference learner's "
                "degenerate optimum, docs/evaluation.md): the published penalty is undefined"
            )

    # -- characteristics ------------------------------------------------------------------
    def _own_range(self, demo: psmkit.Demonstration) -> tuple[float, float]:
        static = self._static.get(demo)
        if static is not None:
            return static["x"], static["x"]
        space = self.space
        return space.segment_domain(0, demo=demo)[0], space.segment_domain(space.n_segments - 1, demo=demo)[1]

    def _check_moves(self, demo: psmkit.Demonstration) -> str | None:
        """None if the demonstration advances in phase; else why not (it is then graded as
        resting at its start pose: no range, position held, derivatives, speed and tilt change zero)."""
        if demo in self._static:
            return self._static[demo]["reason"]
        try:
            self.space.segment_domain(0, demo=demo)
            return None
        except (PhaseMonotonicityError, TooFewSamplesError) as error:
            start = self.space.transform.to_phase(demo.q_smooth[0])
            self._static[demo] = {"x": float(start[0]), "lateral": start[1:], "q": demo.q_smooth[0], "reason": str(error)}
            text = f"psm_penalty: {error}; graded as not moving along the movement (resting at its start pose)"
            warnings.warn(text, stacklevel=3)
            log.warning(text)
            return str(error)

    def _domain(self, own: tuple[float, float]) -> tuple[float, float]:
        if self.options["domain"] == "own":
            return own
        if self.anatomical:  # the prescribed path: the reference's range, and the own beyond it
            return 0.0, max(1.0, own[1])
        return min(own[0], self.training_range[0]), max(own[1], self.training_range[1])

    def _values(self, key: int, demo: psmkit.Demonstration, x: np.ndarray) -> np.ndarray:
        source, characteristic, dim = self.keys[key]
        static = self._static.get(demo)
        if static is not None:
            held = static["lateral"][dim] if (source < 0 and characteristic == "position" and dim is not None) else 0.0
            return np.full(np.shape(x), float(held))
        if source < 0:
            return self.space.expert_values(demo, characteristic, dim, x)
        family = self.families[source]
        return family.values(self._family_basis(key), self.space, demo, x)

    def _family_basis(self, key: int) -> psmkit.Basis:
        source, characteristic, dim = self.keys[key]
        return psmkit.Basis(characteristic, "", characteristic, 0, dim, model_side=False)

    def _scalar(self, entry: _Entry, demo: psmkit.Demonstration) -> float:
        family = self.families[entry.source]
        static = self._static.get(demo)
        if static is not None:
            # Resting: no range of motion; a start posture is the first pose.
            return float(static["q"][entry.dim]) if entry.dim is not None and family.name == "start_posture" else 0.0
        return family.value(psmkit.Basis(entry.name, entry.group, family.name, entry.segment, entry.dim, False), self.space, demo)

    def _table(self, key: int, x: np.ndarray) -> np.ndarray:
        return np.interp(x, self.grid, self.tables[key])

    def _missing(self, demo: psmkit.Demonstration) -> set[int]:
        """Families whose signals the demonstration lacks (warned about)."""
        missing = set()
        used = {e.source for e in self.entries if e.source >= 0}
        for source, family in enumerate(self.families):
            if source not in used:
                continue
            lacking = family.missing_signals(demo)
            if lacking:
                missing.add(source)
                text = (
                    f"psm_penalty: demonstration {demo.name!r} lacks the signal(s) {lacking}; the "
                    f"{family.name!r} bases are left out of its penalty"
                )
                warnings.warn(text, stacklevel=3)
                log.warning(text)
        return missing

    def _intervals(self, segment: int, domain: tuple[float, float], breaks: Sequence[float]) -> list[tuple[float, float]]:
        low, high = self.space.segment_domain(segment, domain=domain)
        if high <= low:
            return []
        points = sorted({low, high, *(b for b in breaks if low < b < high)})
        return list(zip(points[:-1], points[1:]))

    def _value_breaks(self, key: int, demo: psmkit.Demonstration) -> np.ndarray:
        """Where a key's characteristic of the demonstration may be non-smooth (the quadrature cuts there)."""
        if demo in self._static:
            return np.zeros(0)
        source = self.keys[key][0]
        if source < 0:
            return np.asarray(self.space.breakpoints(demo), dtype=float)
        return np.asarray(self.families[source].breakpoints(self._family_basis(key), self.space, demo), dtype=float)

    def _basis_values(
        self,
        demo: psmkit.Demonstration,
        domain: tuple[float, float],
        desired: Any = None,
        scalar_desired: np.ndarray | None = None,
        skip: set[int] = frozenset(),
        desired_breaks: Any = None,
    ) -> np.ndarray:
        """``J_b(d)`` of every entry over ``domain``, shape (K,); NaN for skipped families.

        ``desired(key, x)`` is the desired value (default: the tables) and ``desired_breaks(key)``
        where it may be non-smooth (default: the tables' grid).
        """
        desired = desired or self._table
        desired_breaks = desired_breaks or (lambda key: self.grid)
        own = self._own_range(demo)
        breaks = (*own, *self.training_range)
        values = np.zeros(len(self.entries))
        unions: dict[tuple[bytes, bytes], np.ndarray] = {}  # characteristics of one demonstration share them
        for key, members in self._by_key.items():
            if self.keys[key][0] in skip:
                values[[i for i, _ in members]] = np.nan
                continue
            pieces = [self._intervals(e.segment, domain, breaks) for _, e in members]
            own_breaks, desired_at = self._value_breaks(key, demo), np.asarray(desired_breaks(key), dtype=float)
            tag = (own_breaks.tobytes(), desired_at.tobytes())
            if tag not in unions:
                unions[tag] = np.union1d(own_breaks, desired_at)
            integrals = basis_integrals(
                lambda x, key=key: self._deviation(key, demo, x, self._values(key, demo, x), desired(key, x)), pieces,
                unions[tag],
            )
            if self.anatomical:  # the mean over the segment: comparable with a tolerance in the deviation's unit
                integrals = integrals / np.array([self._segment_width(e.segment) for _, e in members])
            values[[i for i, _ in members]] = integrals
        scalar_desired = self.scalar_means if scalar_desired is None else scalar_desired
        for position, (index, entry) in enumerate(zip(self._scalar_positions, self._scalar_entries)):
            if entry.source in skip:
                values[index] = np.nan
            else:
                family = self.families[entry.source]
                own = self._scalar(entry, demo)
                values[index] = family.deviation(self._entry_basis(entry), self.space, demo, None, own, scalar_desired[position]) ** 2
        return values

    def _segment_width(self, segment: int) -> float:
        return float(self.space.cut_points[segment + 1] - self.space.cut_points[segment])

    def _deviation(self, key: int, demo: psmkit.Demonstration, x: np.ndarray, values: np.ndarray, desired: np.ndarray) -> np.ndarray:
        """The deviation a key's bases square: the family's own, or a difference for the model's characteristics."""
        source = self.keys[key][0]
        if source < 0 or demo in self._static:
            return values - desired
        return self.families[source].deviation(self._family_basis(key), self.space, demo, x, values, desired)

    def _entry_basis(self, entry: _Entry) -> psmkit.Basis:
        family = self.families[entry.source]
        characteristic = self.keys[entry.key][1] if entry.key >= 0 else family.name
        return psmkit.Basis(entry.name, entry.group, characteristic, entry.segment, entry.dim, False)

    # -- aggregation --------------------------------------------------------------------
    def _aggregate(self, z: np.ndarray) -> tuple[float, dict[str, float]]:
        """Total and per-group penalty from ``z`` (shape (K,), NaN for left-out bases)."""
        breakdown = {}
        aggregation = self.options["aggregation"]
        for g, group in enumerate(self.group_names):
            members = z[self._group_of == g]
            members = members[np.isfinite(members)]
            if members.size == 0:
                continue
            if aggregation == "log_mean":
                breakdown[group] = float(np.log1p(np.mean(members)))
            elif aggregation == "log_groups":
                breakdown[group] = float(np.mean(np.log1p(members)))
            else:
                breakdown[group] = float(np.sum(members))
        total = float(sum(v for g, v in breakdown.items() if g in self.options["groups"]))
        return total, breakdown

    def _ratio(self, demo: psmkit.Demonstration) -> tuple[float, dict[str, float], np.ndarray, np.ndarray]:
        """Published eq. 20 over the model-side bases: total, per group, J^e and J^m (model order)."""
        from psmkit_plugins.psm.weights import PSMWeightProblem

        model = self.model
        problem = PSMWeightProblem.from_model(model, [demo])
        weights = np.asarray(model.weights, dtype=float)
        model_values = problem.solve_inner(weights, 0)
        expert = np.where([b.model_side for b in model.bases], problem.expert_values[0], 0.0)
        groups = np.array([b.group for b in model.bases])
        breakdown = {}
        for group in dict.fromkeys(groups):
            members = (groups == group) & np.array([b.model_side for b in model.bases])
            denominator = float(weights[members] @ model_values[members])
            if members.any():
                breakdown[group] = float(weights[members] @ expert[members]) / denominator if denominator > 0 else math.nan
        chosen = np.isin(groups, self.options["groups"]) & np.array([b.model_side for b in model.bases])
        denominator = float(weights[chosen] @ model_values[chosen])
        total = float(weights[chosen] @ expert[chosen]) / denominator if denominator > 0 else math.nan
        return total, breakdown, expert, model_values

    # -- scoring ------------------------------------------------------------------------
    def score(self, demo: psmkit.Demonstration) -> psmkit.Evaluation:
        if not self._fitted:
            raise ConfigError("psm_penalty is used before fit(): train a model with it or call fit(demos, model)")
        if tuple(demo.joint_names) != tuple(self.joint_names):
            # the same angles under other names, or in another order, would be graded as the wrong joints
            raise PoseError(
                f"psm_penalty: demonstration {demo.name!r} has joints {list(demo.joint_names)}; it was fitted "
                f"on {list(self.joint_names)}, in that order"
            )
        skip = self._missing(demo)
        not_moving = self._check_moves(demo)
        own = self._own_range(demo)
        domain = self._domain(own)
        z = None
        if self.options["mode"] == "ratio" and not_moving is not None:
            total, breakdown = math.inf, {}  # no PSM optimum over an empty phase range
        elif self.options["mode"] == "ratio":
            total, breakdown, _, _ = self._ratio(demo)
        else:
            z = self.scale * self._basis_values(demo, domain, skip=skip)
            total, breakdown = self._aggregate(z)
        curves = self._curves(demo, domain, skip)
        findings = self._findings(demo, breakdown, curves, skip, z, domain)
        messages = feedback(findings, self.options["max_messages"])
        if not_moving is not None:
            messages.insert(0, "did not move along the prescribed movement (the phase never advanced)")
        return psmkit.Evaluation(demo.name, demo.label, total, breakdown, curves, messages)

    def stream(
        self,
        *,
        name: str = "stream",
        label: str = "unlabelled",
        metadata: Mapping[str, Any] | None = None,
        smoothing_window_s: float = 0.1,
        settle_fraction: float = 0.1,
        settle_progress: float = 0.1,
    ) -> psmkit.streaming.StreamingGrader:
        """Grade one new execution sample by sample (``progress: anatomical`` only).

        A :class:`psmkit_plugins.psm.streaming.PSMStreamingGrader`: causal running
        penalties and messages per sample, and ``finish()`` equal to :meth:`score` of the
        whole recording. ``settle_fraction`` and ``settle_progress`` say when the movement
        counts as ended (its speed under that fraction of its peak, past that progress).
        """
        if not self._fitted:
            raise ConfigError("psm_penalty is used before fit(): train a model with it or call fit(demos, model)")
        from psmkit_plugins.psm.streaming import PSMStreamingGrader

        return PSMStreamingGrader(
            self, name=name, label=label, metadata=metadata, smoothing_window_s=smoothing_window_s,
            settle_fraction=settle_fraction, settle_progress=settle_progress,
        )

    def _curves(self, demo: psmkit.Demonstration, domain: tuple[float, float], skip: set[int]) -> dict[str, psmkit.PenaltyCurve]:
        """Instantaneous penalty per group on a phase grid across ``domain``.

        The x-derivative of the group's cumulative weighted basis integral:
        ``sum_b z_b'(x)`` (aggregation ``sum``, which integrates to the group
        penalty) or ``mean_b z_b'(x)`` (``log_mean`` and ``log_groups``; it
        integrates to ``mean_b z_b``, and ``ln(1 + integral)`` is the
        ``log_mean`` group penalty). Scalar bases (range, start) have no curve.
        """
        x = np.linspace(domain[0], domain[1], self.options["curve_points"])
        aggregation = self.options["aggregation"]
        ratio = self.options["mode"] == "ratio"
        G = len(self.group_names)
        rate = np.zeros((len(self.entries), x.size))  # z_b'(x)
        for key, members in self._by_key.items():
            if self.keys[key][0] in skip:
                continue
            residual = self._deviation(key, demo, x, self._values(key, demo, x), self._table(key, x)) ** 2
            for index, entry in members:
                low, high = self.space.segment_domain(entry.segment, domain=domain)
                # half-open, the last segment closed: a phase on a cut point belongs to one segment
                last = entry.segment == self.space.n_segments - 1
                inside = (x >= low) & ((x <= high) if last else (x < high))
                factor = self.scale[index] / (self._segment_width(entry.segment) if self.anatomical else 1.0)
                if ratio:
                    factor = float(self.model.weights[entry.model_index]) if entry.model_index >= 0 else 0.0
                rate[index] = factor * np.where(inside, residual, 0.0)
        density = np.zeros((G, x.size))
        for g in range(G):
            members = np.flatnonzero((self._group_of == g) & self._distributed)
            if members.size:
                density[g] = rate[members].sum(axis=0) if aggregation == "sum" else rate[members].mean(axis=0)
        if demo in self._static:
            time = np.full(x.shape, float(demo.t[0]))
        else:
            profile = self.space.profile(demo)
            phase, keep = np.unique(profile.x, return_index=True)
            time = np.interp(x, phase, profile.t[keep])
        return {
            group: psmkit.PenaltyCurve(phase=x, time=time, values=density[g])
            for g, group in enumerate(self.group_names)
            if np.any(density[g])
        }

    def _findings(self, demo, breakdown, curves, skip, z=None, domain=None) -> list[Finding]:
        findings = []
        low, high = self.therapist_range
        for group, value in breakdown.items():
            threshold = self.thresholds.get(group)
            if threshold is None or not np.isfinite(value) or group not in self.options["feedback_groups"]:
                continue
            severity = value / threshold
            if severity <= 1.0:
                findings.append(Finding(group, severity))
                continue
            curve = curves.get(group)
            interval = flagged_interval(curve.phase, curve.values, low, high) if curve is not None else None
            text = self._family_text(demo, group, skip, z, domain) if z is not None else None
            if text is not None:
                findings.append(Finding(group, severity, interval, text=text))
                continue
            joint, amount, unit = self._detail(demo, group, curve, skip)
            findings.append(Finding(group, severity, interval, joint, amount, unit))
        return findings

    def _family_text(self, demo, group, skip, z, domain) -> str | None:
        """The family's own sentence for a flagged group, at its worst basis; None if it has none."""
        members = [(i, e) for i, e in enumerate(self.entries)
                   if e.group == group and e.source >= 0 and e.source not in skip and np.isfinite(z[i])]
        if not members:
            return None
        index, entry = max(members, key=lambda item: z[item[0]])
        family = self.families[entry.source]
        basis = self._entry_basis(entry)
        if entry.key < 0:
            own = self._scalar(entry, demo)
            desired = float(self.scalar_means[self._scalar_entries.index(entry)])
            return family.feedback_text(basis, own, desired, demo)
        low, high = self.space.segment_domain(entry.segment, domain=domain)
        x = np.linspace(low, high, 33)
        own_values, desired_values = self._values(entry.key, demo, x), self._table(entry.key, x)
        k = int(np.argmax(np.abs(self._deviation(entry.key, demo, x, own_values, desired_values))))
        return family.feedback_text(basis, float(own_values[k]), float(desired_values[k]), demo)

    def _detail(self, demo, group, curve, skip) -> tuple[str | None, float | None, str]:
        """The dominant joint and the signed deviation behind a flagged group."""
        V = self.space.transform.V
        if curve is not None:
            x_peak = np.array([curve.phase[int(np.argmax(curve.values))]])
        members = [e for e in self.entries if e.group == group]
        if not members:
            return None, None, "rad"
        if group in _LATERAL_GROUPS and curve is not None and all(e.source < 0 for e in members):
            deviation = np.zeros(V.shape[0])
            for key in {e.key for e in members}:
                _, _, dim = self.keys[key]
                if dim is not None:
                    deviation[dim + 1] = float(self._values(key, demo, x_peak)[0] - self._table(key, x_peak)[0])
            joints = V @ deviation
            j = int(np.argmax(np.abs(joints)))
            return self.joint_names[j], float(joints[j]), "rad"
        if group == "kinetic_energy" and curve is not None:
            # Mean speed over the flagged part against the therapist's there.
            key = members[0].key
            hot = curve.values >= 0.5 * curve.values.max()
            own = float(np.mean(np.sqrt(np.maximum(self._values(key, demo, curve.phase[hot]), 0.0))))
            mean = float(np.mean(np.sqrt(np.maximum(self._table(key, curve.phase[hot]), 0.0))))
            return None, (own / mean - 1.0) if mean > 1e-9 else None, "fraction"
        scalar = [e for e in members if e.key < 0 and e.source not in skip]
        if group == "range" and scalar:
            entry = scalar[0]
            position = self._scalar_entries.index(entry)
            difference = self._scalar(entry, demo) - self.scalar_means[position]
            j = int(np.argmax(np.abs(V[:, 0])))
            return self.joint_names[j], float(difference * abs(V[j, 0])), "rad"
        if scalar:
            differences = [
                (self._scalar(e, demo) - self.scalar_means[self._scalar_entries.index(e)], e) for e in scalar
            ]
            difference, entry = max(differences, key=lambda item: abs(item[0]))
            joint = self.joint_names[entry.dim] if entry.dim is not None and entry.dim < len(self.joint_names) else None
            return joint, float(difference), "rad"
        if curve is not None:
            key = members[0].key
            if key >= 0 and self.keys[key][0] not in skip:
                return None, float(self._values(key, demo, x_peak)[0] - self._table(key, x_peak)[0]), "rad"
        return None, None, "rad"

    # -- model files --------------------------------------------------------------------
    def to_data(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        if not self._fitted:
            raise ConfigError("psm_penalty: only a fitted evaluator can be saved")
        arrays = {
            "grid": self.grid,
            "tables": self.tables,
            "scalar_means": np.asarray(self.scalar_means, dtype=float),
            "spread": self.spread,
            "scale": self.scale,
            "ranges": np.array([*self.training_range, *self.therapist_range]),
        }
        meta = {
            "options": self.options,
            "joint_names": list(self.joint_names),
            "keys": [list(k) for k in self.keys],
            "entries": [
                {"name": e.name, "group": e.group, "source": e.source, "key": e.key, "segment": e.segment,
                 "dim": e.dim, "model_index": e.model_index}
                for e in self.entries
            ],
            "thresholds": self.thresholds,
        }
        if self.anatomical:
            meta["space"] = self.space.to_data()
        return arrays, meta

    @classmethod
    def from_data(cls, arrays: dict[str, np.ndarray], meta: dict[str, Any], model: Any = None) -> PSMPenalty:
        # an evaluator saved before the anatomical progress graded along the PSM's phase
        evaluator = cls(**{"progress": "phase", **meta["options"]})
        space = AnatomicalSpace.from_data(meta["space"]) if evaluator.anatomical else evaluator._require_model(model)
        evaluator.model = model
        evaluator.space = space
        evaluator.joint_names = tuple(meta["joint_names"])
        evaluator.keys = [(int(s), str(c), None if d is None else int(d)) for s, c, d in meta["keys"]]
        evaluator.entries = [_Entry(**e) for e in meta["entries"]]
        evaluator._index()
        evaluator.grid = np.asarray(arrays["grid"], dtype=float)
        evaluator.tables = np.asarray(arrays["tables"], dtype=float).reshape(len(evaluator.keys), -1)
        evaluator.scalar_means = np.asarray(arrays["scalar_means"], dtype=float)
        evaluator.spread = np.asarray(arrays["spread"], dtype=float)
        evaluator.scale = np.asarray(arrays["scale"], dtype=float)
        ranges = np.asarray(arrays["ranges"], dtype=float)
        evaluator.training_range = (float(ranges[0]), float(ranges[1]))
        evaluator.therapist_range = (float(ranges[2]), float(ranges[3]))
        evaluator.thresholds = {str(k): float(v) for k, v in meta["thresholds"].items()}
        evaluator._fitted = True
        return evaluator
