"""Contract tests for psmkit plugins: what every plugin kind must do, checked on small inputs.

One line in a plugin's own test suite checks every contract of the plugin's
classes (the pytest plugin ``psmkit_pytest``, registered when psmkit is
installed, parametrises it: one test per check)::

    from psmkit.testing import contract_tests
    import my_package.psmkit_plugin as my_plugin

    test_psmkit_contracts = contract_tests(plugins=[my_plugin])

``psmkit plugins --check`` runs the same checks over every registered plugin
and prints a table. The checks of each kind are listed in :data:`CONTRACTS`;
each runs on the reference demonstrations (:class:`Reference`: the default
config's dataset, the built-in synthetic lateral raise) and, where a check
needs a partner, with the other registered plugins: an objective on the
reference model (the default config's ``psm`` with the default objectives),
an evaluator with every registered model it supports, a constraint set on
every model that can honour it, a learner on the reference model's weight
problem. Trained models, reproductions and fitted evaluators are made once
per :class:`ContractSuite` and shared by its checks.

A check that does not apply (an evaluator that does not support a model, a
learner whose needs the reference problem does not meet, a constraint set
with nothing to verify on a rollout) is reported as ``n/a``, with the reason.

The tolerances, module constants, and why each is what it is:

- ``GOAL_TOLERANCE`` = 0.01 rad (0.57 degrees): how close a reproduction
  must end to the goal it was given; below what marker-based joint angles
  resolve (a few degrees) and 20 times the psm's settle tolerance (the
  built-in models end within 3e-4 rad of it).
- ``START_TOLERANCE`` = 1e-6 rad: the start pose is the rollout's initial
  condition, exact up to rounding.
- ``ROUND_TRIP_TOLERANCE`` = 1e-9: a reloaded model reproduces, and a
  reloaded evaluator scores, as the saved one did; saving is plain arrays
  and JSON numbers, which round-trip exactly, so only a change of the
  computation exceeds it.
- ``EXPERT_RTOL`` = 1e-3: ``expert_value`` against an independent integral
  of ``deviation(values, v)^2`` (:func:`adaptive_integral`, converged to 1e-9), the
  relative error of the family's own rule.
- ``LIMIT_TOLERANCE`` = 0.01: a verified peak may exceed its limit by 1 %;
  the plan keeps within the limit, and the tracking controller's deviation
  from the plan is below 0.1 % on the built-ins.
"""

from __future__ import annotations

import contextlib
import json
import math
import shutil
import tempfile
import time
import traceback
import warnings
import weakref
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, NoReturn

import numpy as np

from psmkit.api import DEFAULTS, TrainedModel, load_dataset, load_model, train, training_set
from psmkit.demonstration import Demonstration, Trajectory, check_demonstration_set
from psmkit.errors import ConfigError, PsmkitError, UnsupportedError
from psmkit.interfaces import (
    CONSTRAINT_WAYS,
    LEARNING_CAPABILITIES,
    Basis,
    BasisObjective,
    DroppedItem,
    Evaluation,
    Evaluator,
    LearnedWeights,
    LimitReport,
    PenaltyCurve,
    WeightLearningProblem,
    check_learner_support,
)
from psmkit.model_io import ARRAYS_FILE, component_arrays, read_model_files, write_model_files
from psmkit.registry import Registration, Registry, load_registry

__all__ = [
    "CONTRACTS",
    "PARTNERS",
    "GOAL_TOLERANCE",
    "START_TOLERANCE",
    "ROUND_TRIP_TOLERANCE",
    "EXPERT_RTOL",
    "LIMIT_TOLERANCE",
    "adaptive_integral",
    "ContractFailure",
    "NotApplicable",
    "Reference",
    "Case",
    "Outcome",
    "ContractSuite",
    "BoundCase",
    "FakeWeightProblem",
    "cases_of",
    "format_traceback",
    "contract_tests",
    "parametrize_contracts",
    "run_contracts",
    "raise_motion",
]

#: How close [rad] a reproduction must end to its goal.
GOAL_TOLERANCE = 1e-2
#: How close [rad] a reproduction must start to its start.
START_TOLERANCE = 1e-6
#: Largest change (relative, at least absolute) of a reproduction or a penalty after save and load.
ROUND_TRIP_TOLERANCE = 1e-9
#: Largest relative difference of ``expert_value`` from an independent integral.
EXPERT_RTOL = 1e-3
#: How far over 1 a verified limit fraction, and over ``max_phase_speed()`` a phase speed, may go (relative).
LIMIT_TOLERANCE = 1e-2

#: The checks of each plugin kind, by name, with what each checks. The checks
#: in :data:`PARTNERS` run once per partner plugin (case ``kind:name:check@partner``).
CONTRACTS: Mapping[str, Mapping[str, str]] = MappingProxyType({
    "model": MappingProxyType({
        "fits": "psmkit.train fits it on the reference demonstrations; its joint_names are theirs",
        "reproduces": "from a held-out demonstration's start to its goal: finite, the model's joints, "
        "time increasing, starts at the start and ends within GOAL_TOLERANCE of the goal; "
        "with no goal it still starts at the start",
        "controller": "controller(start, goal) returns finite accelerations of shape (n,) at the start, "
        "midway and at the goal",
        "round_trip": "TrainedModel.save and psmkit.load_model: arrays of numbers or strings (read without "
        "pickle), the same reproduction to ROUND_TRIP_TOLERANCE",
        "constraint": "with every registered constraint set: honoured (a valid reproduction as above) when "
        "constraint_support meets the set's honoured_by, else refused by reproduce with UnsupportedError",
    }),
    "objective": MappingProxyType({
        "fits": "fit on the reference model's characteristic space returns Basis objects with a group, "
        "segments and dimensions of that space, and evaluation-only bases for an evaluation-only family",
        "unique_names": "its bases are uniquely named, also next to the reference objectives",
        "options": "options are JSON and rebuild the family: registry.create(name, **options) fits the same "
        "bases with the same expert values",
        "expert_side": "expert_value is finite, >= 0 and equals an independent fine integral of "
        "deviation(values, expert_desired)^2 over the segment (own range, and a given domain) to EXPERT_RTOL; "
        "deviation(value, v)^2 for a scalar family",
        "changes_qp": "model-side: on the reference model trained with the reference objectives plus this "
        "family, raising its weights changes the optimal plan and does not increase its own cost "
        "sum ||L p - r||^2 (its model_quadratic) at the optimum",
        "evaluation_only": "evaluation-only: model_quadratic is None, raising its weights leaves the plan "
        "unchanged, values/value are finite on and beyond the demonstrations' own ranges",
        "round_trip": "a model trained with it, saved and loaded (the family rebuilt from its options), "
        "reproduces as before",
    }),
    "constraint": MappingProxyType({
        "declares": "honoured_by names ways of CONSTRAINT_WAYS, needs_path is a bool, max_phase_speed() is "
        "None or a positive speed, terminal_limits() None or positive (n,) bounds",
        "holds": "on each model that can honour it, the reproduction holds the set: every fraction of "
        "its verify() report <= 1 + LIMIT_TOLERANCE; with max_phase_speed() the rollout's phase speed (qd "
        "along the training demonstrations' first principal axis) stays under it (same tolerance)",
    }),
    "evaluator": MappingProxyType({
        "fits": "for each registered model it supports (supports_model) and without a model: fit on "
        "the training demonstrations returns an Evaluator",
        "scores": "correct and erroneous demonstrations score to Evaluations with their name and label, "
        "a finite penalty, breakdown {str: finite float}, curves {str: PenaltyCurve}, feedback [str]; "
        "score and score_many agree",
        "round_trip": "saved and loaded (with its model, or alone), it gives the same penalties and "
        "breakdowns to ROUND_TRIP_TOLERANCE",
    }),
    "learner": MappingProxyType({
        "declares": "requires names capabilities of LEARNING_CAPABILITIES; min_demonstrations is an int >= 1",
        "learns": "on the reference model's weight problem (when it offers what the learner requires): "
        "LearnedWeights with one finite, nonnegative weight per basis name, in order, some model-side "
        "weight positive, its own name as learner, a record of dicts and a bool converged",
        "refuses": "on a fake problem that offers nothing beyond solve_inner: a learner that requires "
        "something is refused by check_learner_support and its learn() raises UnsupportedError; one "
        "that requires nothing learns it",
    }),
    "dataset": MappingProxyType({
        "loads": "created with the options example(directory) returns, load() yields Demonstrations with "
        "string names (unique) and labels and the same joint names",
        "dropped": "dropped lists DroppedItem objects with a name and a reason",
        "settings": "settings() is a JSON-serialisable dict",
    }),
})


#: The checks that run once per partner, and the kind of the partner (``none``: an evaluator without a model).
PARTNERS: Mapping[tuple[str, str], str] = MappingProxyType({
    ("model", "constraint"): "constraint",
    ("constraint", "holds"): "model",
    ("evaluator", "fits"): "model",
    ("evaluator", "scores"): "model",
    ("evaluator", "round_trip"): "model",
})


class ContractFailure(AssertionError):
    """A plugin broke a contract; the message says how."""


class NotApplicable(Exception):
    """A check does not apply to this plugin or combination; the message says why."""


# ---------------------------------------------------------------------------- cases


@dataclass(frozen=True)
class Reference:
    """What the contracts run on (defaults: the default config's, ``psmkit.DEFAULTS``).

    Parameters
    ----------
    dataset : mapping
        ``{"name": ..., **options}`` of the reference demonstrations (the built-in
        synthetic lateral raise); those labelled ``therapist`` train, the others are held out.
    model : mapping
        The model objectives and learners are checked on, and its options (the ``psm``).
    objectives : sequence of mappings
        Its objectives (the Table I families with expert desired values).
    learner : mapping or None
        The learner trained models use (None: the model's own weights).
    per_label : int
        Demonstrations of each label that evaluators score.
    """

    dataset: Mapping[str, Any] = field(default_factory=lambda: dict(DEFAULTS["dataset"]))
    model: Mapping[str, Any] = field(default_factory=lambda: dict(DEFAULTS["model"]))
    objectives: Sequence[Mapping[str, Any]] = field(
        default_factory=lambda: tuple(dict(o) for o in DEFAULTS["objectives"])
    )
    learner: Mapping[str, Any] | None = field(default_factory=lambda: dict(DEFAULTS["learner"]))
    per_label: int = 2

    @property
    def model_name(self) -> str:
        """The reference model's registered name."""
        return str(self.model["name"])


@dataclass(frozen=True)
class Case:
    """One check of one plugin, with its partner (a model, a constraint set) if the check has one."""

    kind: str
    name: str
    check: str
    partner: str | None = None

    @property
    def id(self) -> str:
        """``kind:name:check`` or ``kind:name:check@partner`` (the pytest id)."""
        base = f"{self.kind}:{self.name}:{self.check}"
        return base if self.partner is None else f"{base}@{self.partner}"


@dataclass
class Outcome:
    """How one case went: ``status`` is ``passed``, ``failed`` or ``n/a``."""

    case: Case
    status: str
    message: str = ""
    seconds: float = 0.0
    origin: str = ""
    error: BaseException | None = field(default=None, repr=False)

    def describe(self) -> str:
        """One line naming the plugin, the contract and the reason."""
        where = f" ({self.origin})" if self.origin else ""
        contract = self.case.check if self.case.partner is None else f"{self.case.check}@{self.case.partner}"
        verb = {"failed": "broke the contract", "n/a": "contract does not apply:"}.get(self.status, "passed")
        return f"{self.case.kind} {self.case.name!r}{where} {verb} {contract}: {self.message}".rstrip(": ")


NO_MODEL = "none"


def _origin(registration: Registration) -> str:
    if registration.builtin:
        return f"built-in, psmkit {registration.version}"
    dist = f", {registration.distribution} {registration.version}" if registration.distribution else ""
    return f"plugin {registration.plugin!r}{dist}"


def _honours(model_cls: type, constraint_cls: type) -> bool:
    return bool(constraint_cls.honoured_by & model_cls.constraint_support)


def cases_of(registration: Registration, registry: Registry) -> list[Case]:
    """Every case of one registered plugin, with the registry's plugins as partners."""
    kind, name, cls = registration.kind, registration.name, registration.cls
    out: list[Case] = []
    for check in CONTRACTS[kind]:
        if kind == "objective" and check == ("evaluation_only" if cls.model_side else "changes_qp"):
            continue
        partner = PARTNERS.get((kind, check))
        if partner is None:
            out.append(Case(kind, name, check))
        elif kind == "model":
            out += [Case(kind, name, check, c) for c in registry.names("constraint")]
        elif kind == "constraint":
            out += [Case(kind, name, check, m) for m in registry.names("model") if _honours(registry.get("model", m), cls)]
        else:
            out += [Case(kind, name, check, m) for m in [*registry.names("model"), NO_MODEL]]
    return out


# ---------------------------------------------------------------------------- helpers


def _fail(message: str) -> NoReturn:
    raise ContractFailure(message)


def _finite(array: Any) -> bool:
    return bool(np.all(np.isfinite(np.asarray(array, dtype=float))))


# Gauss-Kronrod 15/7 on [-1, 1] (the QUADPACK qk15 rule): nodes, Kronrod and Gauss weights.
_XGK = np.array([
    0.991455371120812639206854697526329, 0.949107912342758524526189684047851,
    0.864864423359769072789712788640926, 0.741531185599394439863864773280788,
    0.586087235467691130294144845693013, 0.405845151377397166906606412076961,
    0.207784955007898467600689403773245, 0.0,
])  # fmt: skip
_WGK = np.array([
    0.022935322010529224963732008058970, 0.063092092629978553290700663189204,
    0.104790010322250183839876322541518, 0.140653259715525918745189590510238,
    0.169004726639267902826583426598550, 0.190350578064785409913256402421014,
    0.204432940075298892414161999234649, 0.209482141084727828012999174891714,
])  # fmt: skip
_WG = np.array([
    0.129484966168869693270611432679082, 0.279705391489276667901467771423780,
    0.381830050505118944950369775488975, 0.417959183673469387755102040816327,
])  # fmt: skip
_GK_NODES = np.concatenate([-_XGK[:-1], _XGK[::-1]])
_GK_KRONROD = np.concatenate([_WGK[:-1], _WGK[::-1]])
_GK_GAUSS = np.zeros(15)
_GK_GAUSS[[1, 3, 5, 7, 9, 11, 13]] = np.concatenate([_WG[:-1], _WG[::-1]])


def adaptive_integral(
    f: Callable[[np.ndarray], np.ndarray], low: float, high: float, rtol: float = 1e-9, max_rounds: int = 60
) -> float:
    """``integral of f over [low, high]`` by adaptive Gauss-Kronrod 15/7 bisection.

    Every round evaluates ``f`` once, on the nodes of all unfinished pieces
    (``f`` maps phases, shape (m,), to values, shape (m,)); a piece is
    finished when its Kronrod and Gauss estimates agree to its share of
    ``rtol`` times the total, else it is halved. Kinks and jumps (where other
    demonstrations' ranges end, sampled signals) are isolated by the
    bisection, so the result is accurate where a fixed rule is not.
    """
    if not high > low:
        return 0.0
    pieces = np.linspace(low, high, 17)
    active = np.column_stack([pieces[:-1], pieces[1:]])
    done = 0.0
    estimate = None
    for _ in range(max_rounds):
        centre = 0.5 * (active[:, 0] + active[:, 1])
        half = 0.5 * (active[:, 1] - active[:, 0])
        x = (centre[:, None] + half[:, None] * _GK_NODES[None, :]).ravel()
        y = np.asarray(f(x), dtype=float).reshape(len(active), 15)
        kronrod = half * (y @ _GK_KRONROD)
        gauss = half * (y @ _GK_GAUSS)
        if estimate is None:
            estimate = abs(float(kronrod.sum()))
        total = max(abs(done + float(kronrod.sum())), estimate, 1e-300)
        share = rtol * total * (2 * half) / (high - low)
        finished = np.abs(kronrod - gauss) <= share
        done += float(kronrod[finished].sum())
        rest = active[~finished]
        if rest.size == 0:
            return done
        middle = 0.5 * (rest[:, 0] + rest[:, 1])
        active = np.vstack([np.column_stack([rest[:, 0], middle]), np.column_stack([middle, rest[:, 1]])])
    return done + float(kronrod[~finished].sum())


def _spread(items: Sequence[Any], count: int) -> list[Any]:
    """Up to ``count`` items spread evenly over ``items`` (first and last included)."""
    if len(items) <= count:
        return list(items)
    return [items[int(round(i))] for i in np.linspace(0, len(items) - 1, count)]


def _check_trajectory(
    trajectory: Any, start: np.ndarray, goal: np.ndarray | None, joint_names: Sequence[str], what: str
) -> None:
    if not isinstance(trajectory, Trajectory):
        _fail(f"{what} returned {type(trajectory).__name__}, not a psmkit.Trajectory")
    n = len(joint_names)
    if tuple(trajectory.joint_names) != tuple(joint_names):
        _fail(f"{what} has joints {tuple(trajectory.joint_names)}, the model {tuple(joint_names)}")
    T = len(trajectory.t)
    for label in ("q", "qd", "qdd"):
        value = np.asarray(getattr(trajectory, label))
        if value.shape != (T, n):
            _fail(f"{what}: {label} has shape {value.shape}, expected ({T}, {n}) for {T} time stamps")
        if not _finite(value):
            _fail(f"{what}: {label} holds {int(np.count_nonzero(~np.isfinite(value)))} NaN or infinite values")
    t = np.asarray(trajectory.t, dtype=float)
    if T < 2 or not _finite(t) or np.any(np.diff(t) <= 0):
        _fail(f"{what}: time is not strictly increasing ({T} samples)")
    error = float(np.max(np.abs(trajectory.q[0] - start)))
    if error > START_TOLERANCE:
        _fail(f"{what} starts {error:.3g} rad from the start it was given (tolerance {START_TOLERANCE:g} rad)")
    if goal is not None:
        error = float(np.max(np.abs(trajectory.q[-1] - goal)))
        if error > GOAL_TOLERANCE:
            joint = joint_names[int(np.argmax(np.abs(trajectory.q[-1] - goal)))]
            _fail(
                f"{what} ends {error:.3g} rad from the goal ({joint}; tolerance {GOAL_TOLERANCE:g} rad) "
                f"after {t[-1] - t[0]:.3g} s"
            )


def _check_plain_arrays(directory: Path) -> None:
    with np.load(directory / ARRAYS_FILE, allow_pickle=False) as archive:
        for key in archive.files:
            kind = archive[key].dtype.kind
            if kind not in "biufcUS":
                _fail(f"saved array {key!r} has dtype {archive[key].dtype}, not numbers or strings")


def _close(a: float, b: float) -> bool:
    return abs(a - b) <= ROUND_TRIP_TOLERANCE * max(1.0, abs(a), abs(b))


# ------------------------------------------------------------------------- the fake problem


class FakeWeightProblem(WeightLearningProblem):
    """A tiny inverse-optimal-control problem that offers nothing beyond ``solve_inner``.

    K = 4 bases (the last evaluation-only), parameters p in R^2; the inner
    problem of demonstration d is ``min_p sum_k w_k ||A_k p - r_kd||^2``; the
    expert values are the bases' costs at each demonstration's own parameters.
    """

    def __init__(self, n_demonstrations: int = 3, capabilities: Iterable[str] = (), seed: int = 0) -> None:
        rng = np.random.default_rng(seed)
        self.capabilities = frozenset(capabilities)  # type: ignore[misc]
        self.basis_names = ("fake_a[0]", "fake_a[1]", "fake_b[0]", "fake_c[0]")
        self.groups = ("fake_a", "fake_a", "fake_b", "fake_c")
        self.model_side = np.array([True, True, True, False])
        self._A = rng.normal(size=(3, 3, 2))
        own = rng.normal(size=(n_demonstrations, 2))
        self._r = np.einsum("kij,dj->dki", self._A, own) + 0.1 * rng.normal(size=(n_demonstrations, 3, 3))
        values = np.array([self._costs(p, d) for d, p in enumerate(own)])
        self._expert = np.column_stack([values, rng.uniform(0.5, 1.5, n_demonstrations)])

    def _costs(self, p: np.ndarray, d: int) -> np.ndarray:
        return np.array([float(np.sum((self._A[k] @ p - self._r[d, k]) ** 2)) for k in range(3)])

    @property
    def expert_values(self) -> np.ndarray:
        return self._expert

    @property
    def n_demonstrations(self) -> int:
        return self._expert.shape[0]

    def solve_inner(self, weights: np.ndarray, demo_index: int) -> np.ndarray:
        w = np.asarray(weights, dtype=float)[:3]
        H = sum(wk * A.T @ A for wk, A in zip(w, self._A)) + 1e-12 * np.eye(2)
        g = sum(wk * A.T @ r for wk, A, r in zip(w, self._A, self._r[demo_index]))
        p = np.linalg.solve(H, g)
        return np.concatenate([self._costs(p, demo_index), [0.0]])


# ---------------------------------------------------------------------------- the suite


class ContractSuite:
    """The contract cases of some registered plugins, and the shared work they need.

    Parameters
    ----------
    registry : Registry
        Where the plugins and their partners come from.
    targets : iterable of Registration, optional
        The plugins to check (default: every registration of ``registry``).
    reference : Reference, optional
    workdir : path, optional
        Where models are saved (default: a temporary directory removed with the suite).
    """

    def __init__(
        self,
        registry: Registry,
        targets: Iterable[Registration] | None = None,
        reference: Reference | None = None,
        workdir: str | Path | None = None,
    ) -> None:
        self.registry = registry
        self.targets = list(registry.registrations() if targets is None else targets)
        self.reference = reference or Reference()
        if workdir is None:
            workdir = tempfile.mkdtemp(prefix="psmkit-contracts-")
            weakref.finalize(self, shutil.rmtree, workdir, True)
        self.workdir = Path(workdir)
        self._cache: dict[Any, Any] = {}

    # -- cases ------------------------------------------------------------------------
    def cases(self) -> list[Case]:
        """Every case of the targets, in registry order."""
        return [case for r in self.targets for case in cases_of(r, self.registry)]

    def run(self, case: Case) -> Outcome:
        """Run one case; never raises for what a plugin does."""
        registration = self.registry.registration(case.kind, case.name)
        began = time.perf_counter()
        try:
            CHECKS[(case.kind, case.check)](self, case)
        except NotApplicable as error:
            outcome = Outcome(case, "n/a", str(error))
        except ContractFailure as error:
            outcome = Outcome(case, "failed", str(error), error=error)
        except Exception as error:  # noqa: BLE001 - a plugin's exception is a failed contract
            outcome = Outcome(case, "failed", f"raised {type(error).__name__}: {error}", error=error)
        else:
            outcome = Outcome(case, "passed")
        outcome.seconds = time.perf_counter() - began
        outcome.origin = _origin(registration)
        return outcome

    def run_all(self, progress: Callable[[Outcome], None] | None = None) -> list[Outcome]:
        """Run every case; ``progress`` is called with each outcome."""
        outcomes = []
        for case in self.cases():
            outcome = self.run(case)
            outcomes.append(outcome)
            if progress is not None:
                progress(outcome)
        return outcomes

    # -- shared work, made once ----------------------------------------------------------
    def _once(self, key: Any, what: str, make: Callable[[], Any]) -> Any:
        """``make()`` once; a failure is kept and raised again to every check that needs it."""
        if key not in self._cache:
            try:
                self._cache[key] = (True, make())
            except Exception as error:  # noqa: BLE001 - reported to each dependent check
                self._cache[key] = (False, error)
        ok, value = self._cache[key]
        if ok:
            return value
        if isinstance(value, ContractFailure | NotApplicable):
            raise type(value)(str(value)) from value.__cause__
        raise ContractFailure(f"needs {what}, which failed: {type(value).__name__}: {value}") from value

    def create(self, kind: str, name: str, **options: Any) -> Any:
        """A fresh instance through the suite's registry (its defaults, or ``options``)."""
        return self.registry.create(kind, name, **options)

    @property
    def demos(self) -> list[Demonstration]:
        """The reference demonstrations."""

        def make() -> list[Demonstration]:
            spec = dict(self.reference.dataset)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                return load_dataset(spec.pop("name"), registry=self.registry, **spec)

        return self._once("demos", "the reference demonstrations", make)

    @property
    def training(self) -> list[Demonstration]:
        """The reference demonstrations models are trained on."""
        return training_set(self.demos)

    @property
    def held_out(self) -> list[Demonstration]:
        """The demonstrations that are not trained on (all of them if none is labelled therapist)."""
        training = {id(d) for d in self.training}
        return [d for d in self.demos if id(d) not in training] or list(self.demos)

    @property
    def probe(self) -> Demonstration:
        """The demonstration reproductions go from and to: the first held-out one labelled correct."""
        correct = [d for d in self.held_out if d.label == "correct"]
        return (correct or self.held_out)[0]

    @property
    def scored(self) -> list[Demonstration]:
        """What evaluators score: ``per_label`` demonstrations of each label, spread over the set."""
        labels = list(dict.fromkeys(d.label for d in self.demos))
        return [d for label in labels for d in _spread([x for x in self.demos if x.label == label], self.reference.per_label)]

    def model_spec(self, name: str) -> dict[str, Any]:
        """The reference model's config for it, else just the name."""
        return dict(self.reference.model) if name == self.reference.model_name else {"name": name}

    def trained(self, name: str) -> TrainedModel:
        """Model ``name`` trained with psmkit.train on the reference demonstrations (no evaluator)."""

        def make() -> TrainedModel:
            try:
                return train(
                    self.demos, self.model_spec(name), objectives=list(self.reference.objectives),
                    learner=self.reference.learner, evaluator=None, registry=self.registry,
                )
            except UnsupportedError:  # the model's weight problem does not suit the reference learner
                return train(
                    self.demos, self.model_spec(name), objectives=list(self.reference.objectives),
                    learner=None, evaluator=None, registry=self.registry,
                )

        return self._once(("trained", name), f"model {name!r} trained on the reference demonstrations", make)

    def reproduction(self, name: str, constraint: str | None = None) -> Trajectory:
        """The trained model's reproduction from the probe's start to its goal (under one constraint set)."""
        trained = self.trained(name)

        def make() -> Trajectory:
            sets = [] if constraint is None else [self.create("constraint", constraint)]
            return trained.model.reproduce(self.probe.q[0], self.probe.q[-1], constraints=sets)

        what = f"the reproduction of model {name!r}" + (f" under {constraint!r}" if constraint else "")
        return self._once(("reproduction", name, constraint), what, make)

    def saved(self, key: str, trained: TrainedModel) -> tuple[Path, TrainedModel]:
        """``trained`` saved under the work directory and loaded again."""

        def make() -> tuple[Path, TrainedModel]:
            path = trained.save(self.workdir / key.replace(":", "_").replace("@", "_"))
            return path, load_model(path, registry=self.registry)

        return self._once(("saved", key), f"{key} saved and loaded", make)

    # objectives
    def objective_setup(self, family: str) -> dict[str, Any]:
        """The reference model fitted with the reference objectives (plus ``family``): its weight
        problem, its space and each family's bases, by family name."""
        in_reference = family in [o["name"] for o in self.reference.objectives]
        key = ("objective_setup", None if in_reference else family)

        def make() -> dict[str, Any]:
            model = self.create("model", self.reference.model_name, **{k: v for k, v in self.reference.model.items() if k != "name"})
            model.fit(self.training)
            specs = [dict(o) for o in self.reference.objectives] + ([] if in_reference else [{"name": family}])
            families = [self.create("objective", s.pop("name"), **s) for s in specs]
            problem = model.use_objectives(families, self.training)
            space = model.characteristic_space()
            # Each family's bases, from fitting it once more on the space the model gave it.
            bases = {f.name: f.fit(space, self.training) for f in families} if space is not None else {}
            return {"model": model, "families": families, "problem": problem, "space": space, "bases": bases}

        setup = self._once(key, f"the reference model {self.reference.model_name!r} fitted with the objective {family!r}", make)
        if setup["space"] is None or setup["problem"] is None:
            raise NotApplicable(
                f"the reference model {self.reference.model_name!r} has no characteristic space to check objectives on"
            )
        return setup

    def family_bases(self, family: str) -> tuple[BasisObjective, list[Basis], dict[str, Any]]:
        """The family fitted inside the reference model, its bases (from fitting it once more) and the setup."""
        setup = self.objective_setup(family)
        instance = next(f for f in setup["families"] if f.name == family)
        bases = setup["bases"][family]
        if isinstance(bases, list) and not bases:
            lacking = sorted({signal for d in self.training for signal in instance.missing_signals(d)})
            raise NotApplicable(
                "fit gives no bases on the reference demonstrations"
                + (f", which lack the signals {lacking} it requires" if lacking else " (it does not apply to their exercise)")
                + ": check it with a psmkit.testing.Reference it applies to"
            )
        return instance, bases, setup

    def trained_with(self, family: str) -> TrainedModel:
        """The reference model trained with the reference objectives plus ``family`` (no learner, no evaluator)."""
        if family in [o["name"] for o in self.reference.objectives]:
            return self.trained(self.reference.model_name)
        return self._once(
            ("trained_with", family), f"the reference model trained with the objective {family!r}",
            lambda: train(
                self.demos, dict(self.reference.model), objectives=[*self.reference.objectives, {"name": family}],
                learner=None, evaluator=None, registry=self.registry,
            ),
        )

    def weight_problem(self) -> WeightLearningProblem:
        """The reference model's weight problem over the training demonstrations."""
        setup = self.objective_setup(self.reference.objectives[0]["name"]) if self.reference.objectives else None
        if setup is None:
            raise NotApplicable("the reference has no objectives, so no weight problem")
        return setup["problem"]

    # evaluators
    def fitted_evaluator(self, name: str, partner: str) -> tuple[Evaluator, TrainedModel | None]:
        """Evaluator ``name`` fitted with the trained model ``partner`` (or none)."""
        trained = None if partner == NO_MODEL else self.trained(partner)
        model = None if trained is None else trained.model

        def make() -> Evaluator:
            evaluator = self.create("evaluator", name)
            reason = evaluator.supports_model(model)
            if reason is not None:
                return NotApplicable(f"supports_model: {reason}")
            fitted = evaluator.fit(self.training, model)
            if not isinstance(fitted, Evaluator):
                _fail(f"fit returned {type(fitted).__name__}, not the fitted Evaluator")
            return fitted

        what = f"evaluator {name!r} fitted " + ("without a model" if trained is None else f"with model {partner!r}")
        fitted = self._once(("evaluator", name, partner), what, make)
        if isinstance(fitted, NotApplicable):
            raise fitted
        return fitted, trained

    def evaluations(self, name: str, partner: str) -> list[Evaluation]:
        evaluator, _ = self.fitted_evaluator(name, partner)
        return self._once(
            ("evaluations", name, partner), f"evaluator {name!r} scoring the reference demonstrations",
            lambda: evaluator.score_many(self.scored),
        )

    # datasets
    def dataset(self, name: str) -> tuple[Any, list[Demonstration]]:
        """Dataset ``name`` created with the options its ``example`` returns, and what it loaded."""

        def make() -> tuple[Any, list[Demonstration]]:
            directory = self.workdir / f"dataset_{name}"
            directory.mkdir(parents=True, exist_ok=True)
            cls = self.registry.get("dataset", name)
            options = cls.example(directory)
            if not isinstance(options, Mapping):
                _fail(f"example() returned {type(options).__name__}, not a dict of options")
            try:
                source = self.create("dataset", name, **options)
            except TypeError as error:
                _fail(
                    f"cannot be created with the options example() returns ({error}); a dataset that needs "
                    "input implements DatasetSource.example(directory) to write a small one"
                )
            return source, source.load()

        return self._once(("dataset", name), f"dataset {name!r} loaded from its example", make)


# ------------------------------------------------------------------------------ checks


def _model_fits(s: ContractSuite, case: Case) -> None:
    trained = s.trained(case.name)
    expected = s.training[0].joint_names
    if tuple(trained.model.joint_names) != tuple(expected):
        _fail(f"after fit its joint_names are {tuple(trained.model.joint_names)}, the demonstrations' {expected}")


def _model_reproduces(s: ContractSuite, case: Case) -> None:
    trained = s.trained(case.name)
    joints = trained.model.joint_names
    probe = s.probe
    what = f"the reproduction from the start to the goal of {probe.name!r}"
    _check_trajectory(s.reproduction(case.name), probe.q[0], probe.q[-1], joints, what)
    own = trained.model.reproduce(probe.q[0])
    _check_trajectory(own, probe.q[0], None, joints, f"the reproduction from the start of {probe.name!r} to the model's own goal")


def _model_controller(s: ContractSuite, case: Case) -> None:
    model = s.trained(case.name).model
    probe = s.probe
    control = model.controller(probe.q[0], probe.q[-1])
    if not callable(control):
        _fail(f"controller returned {type(control).__name__}, which is not callable")
    n = len(model.joint_names)
    middle = len(probe.t) // 2
    for label, q, qd in (
        ("the start", probe.q[0], np.zeros(n)),
        ("midway", probe.q[middle], probe.qd[middle]),
        ("the goal", probe.q[-1], np.zeros(n)),
    ):
        qdd = np.asarray(control(np.array(q, dtype=float), np.array(qd, dtype=float)), dtype=float)
        if qdd.shape != (n,):
            _fail(f"the controller at {label} returned shape {qdd.shape}, expected ({n},)")
        if not _finite(qdd):
            _fail(f"the controller at {label} returned non-finite accelerations {qdd.tolist()}")


def _model_round_trip(s: ContractSuite, case: Case) -> None:
    trained = s.trained(case.name)
    before = s.reproduction(case.name)
    path, loaded = s.saved(case.id, trained)
    _check_plain_arrays(path)
    if loaded.model.name != case.name or tuple(loaded.model.joint_names) != tuple(trained.model.joint_names):
        _fail(f"the loaded model is {loaded.model.name!r} with joints {loaded.model.joint_names}")
    probe = s.probe
    after = loaded.model.reproduce(probe.q[0], probe.q[-1])
    if after.q.shape != before.q.shape:
        _fail(f"after save and load the reproduction has {after.q.shape[0]} samples, before {before.q.shape[0]}")
    change = float(np.max(np.abs(after.q - before.q)))
    if change > ROUND_TRIP_TOLERANCE or float(np.max(np.abs(after.t - before.t))) > ROUND_TRIP_TOLERANCE:
        _fail(f"after save and load the reproduction differs by up to {change:.3g} rad")


def _model_constraint(s: ContractSuite, case: Case) -> None:
    model_cls = s.registry.get("model", case.name)
    constraint_cls = s.registry.get("constraint", case.partner)
    probe = s.probe
    if _honours(model_cls, constraint_cls):
        trajectory = s.reproduction(case.name, case.partner)
        what = f"the reproduction under {case.partner!r} (honoured the {sorted(constraint_cls.honoured_by & model_cls.constraint_support)} way)"
        _check_trajectory(trajectory, probe.q[0], probe.q[-1], s.trained(case.name).model.joint_names, what)
        return
    model = s.trained(case.name).model
    try:
        model.reproduce(probe.q[0], probe.q[-1], constraints=[s.create("constraint", case.partner)])
    except UnsupportedError:
        return
    except Exception as error:  # noqa: BLE001
        _fail(
            f"reproduce with {case.partner!r}, which it cannot honour (it supports "
            f"{sorted(model_cls.constraint_support) or 'none'}; the set needs {sorted(constraint_cls.honoured_by)}), "
            f"raised {type(error).__name__} instead of UnsupportedError: {error}"
        )
    _fail(
        f"reproduce accepted {case.partner!r}, which it does not claim to honour (constraint_support "
        f"{sorted(model_cls.constraint_support)}, the set needs one of {sorted(constraint_cls.honoured_by)}); "
        "call psmkit.check_constraint_support(self, constraints) in reproduce"
    )


def _objective_fits(s: ContractSuite, case: Case) -> None:
    family, bases, setup = s.family_bases(case.name)
    space = setup["space"]
    if not isinstance(bases, list):
        _fail(f"fit returned {type(bases).__name__}, not a list of Basis")
    known = space.characteristics()
    for basis in bases:
        if not isinstance(basis, Basis):
            _fail(f"fit returned {type(basis).__name__} {basis!r}, not a psmkit.Basis")
        if not isinstance(basis.name, str) or not basis.name or not isinstance(basis.group, str) or not basis.group:
            _fail(f"basis {basis!r} needs a non-empty name and group")
        if not 0 <= basis.segment < space.n_segments:
            _fail(f"basis {basis.name!r} is on segment {basis.segment}; the space has {space.n_segments}")
        if basis.model_side and not family.model_side:
            _fail(f"basis {basis.name!r} is model-side, but the family is evaluation-only (model_side False)")
        if basis.characteristic in known:
            per_dim = known[basis.characteristic]
            if per_dim and not (basis.dim is not None and 0 <= basis.dim < len(space.dimension_names)):
                _fail(f"basis {basis.name!r} of the per-dimension {basis.characteristic!r} has dim {basis.dim!r}")
            if not per_dim and basis.dim is not None:
                _fail(f"basis {basis.name!r} of the scalar {basis.characteristic!r} has dim {basis.dim!r}, not None")
    if not isinstance(family.requires, tuple) or not all(isinstance(r, str) for r in family.requires):
        _fail(f"requires is {family.requires!r}, not a tuple of signal names")


def _objective_unique_names(s: ContractSuite, case: Case) -> None:
    family, bases, setup = s.family_bases(case.name)
    names = [b.name for b in bases]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        _fail(f"fit gives several bases the same name: {repeated}")
    others = {b.name for other, its in setup["bases"].items() if other != family.name for b in its}
    clash = sorted(set(names) & others)
    if clash:
        _fail(f"bases {clash} have the names of the reference objectives' bases")
    missing = sorted(set(names) - set(setup["problem"].basis_names))
    if missing:
        _fail(f"fitting it again gives bases {missing} the model's weight problem does not have: fit is not repeatable")


def _objective_options(s: ContractSuite, case: Case) -> None:
    family, bases, setup = s.family_bases(case.name)
    options = family.options
    if not isinstance(options, Mapping):
        _fail(f"options is {type(options).__name__}, not a dict")
    try:
        json.dumps(dict(options))
    except (TypeError, ValueError) as error:
        _fail(f"options {options!r} are not JSON-serialisable ({error}); a saved model records them")
    try:
        rebuilt = s.create("objective", case.name, **options)
    except TypeError as error:
        _fail(f"registry.create({case.name!r}, **options) fails with options {dict(options)}: {error}")
    if dict(rebuilt.options) != dict(options):
        _fail(f"rebuilt from options {dict(options)} it reports options {dict(rebuilt.options)}")
    # The rebuilt family, fitted on the same space, must be the same family.
    space = setup["space"]
    again = rebuilt.fit(space, s.training)
    if [b.name for b in again] != [b.name for b in bases]:
        _fail(f"rebuilt from its options it fits bases {[b.name for b in again]}, not {[b.name for b in bases]}")
    demo = s.training[0]
    low, high = space.own_range(demo)
    x = np.linspace(low, high, 33)
    for basis, twin in zip(bases, again):
        first = np.asarray(family.desired_values(basis, x), dtype=float)
        second = np.asarray(rebuilt.desired_values(twin, x), dtype=float)
        if first.shape != second.shape or not np.allclose(first, second, rtol=1e-9, atol=1e-12):
            _fail(f"rebuilt from its options {dict(options)}, basis {basis.name!r} has other desired values")
        a = family.expert_value(basis, space, demo)
        b = rebuilt.expert_value(twin, space, demo)
        if not abs(a - b) <= 1e-9 * max(abs(a), abs(b), 1e-300):
            _fail(f"rebuilt from its options, basis {basis.name!r} has expert value {b:.6g}, not {a:.6g}")


def _expert_demos(s: ContractSuite) -> list[Demonstration]:
    return list(s.training) + _spread([d for d in s.held_out if d.label != "therapist"], 2)


def _objective_expert_side(s: ContractSuite, case: Case) -> None:
    family, bases, setup = s.family_bases(case.name)
    space = setup["space"]
    worst: dict[str, tuple[float, str]] = {}
    checked = bad = 0
    pairs: list[tuple[float, float, bool, str, str]] = []
    for demo in _expert_demos(s):
        own = space.own_range(demo)
        width = own[1] - own[0]
        wider = (own[0] - 0.1 * width, own[1] + 0.1 * width)
        for basis in bases:
            for domain in (None, wider):
                value = family.expert_value(basis, space, demo, domain=domain)
                where = f"basis {basis.name!r} on {demo.name!r}" + (
                    "" if domain is None else f" with domain ({domain[0]:.4g}, {domain[1]:.4g})"
                )
                if isinstance(value, bool) or not isinstance(value, int | float | np.floating) or not math.isfinite(float(value)) or value < 0:
                    _fail(f"expert_value of {where} is {value!r}, not a finite number >= 0")
                if family.distributed:
                    low, high = space.segment_domain(basis.segment, demo=demo, domain=domain)
                    x = np.linspace(low, high, 9)
                    values = np.asarray(family.values(basis, space, demo, x), dtype=float)
                    desired = np.asarray(family.expert_desired(basis, space, x), dtype=float)
                    if values.shape != x.shape or desired.shape != x.shape:
                        _fail(f"values/expert_desired of {where} have shapes {values.shape}/{desired.shape} for {x.shape} phases")

                    def residual(x: np.ndarray, basis: Basis = basis, demo: Demonstration = demo) -> np.ndarray:
                        values = np.asarray(family.values(basis, space, demo, x), dtype=float)
                        desired = np.asarray(family.expert_desired(basis, space, x), dtype=float)
                        return np.asarray(family.deviation(basis, space, demo, x, values, desired), dtype=float) ** 2

                    reference = adaptive_integral(residual, low, high)
                    what = f"the integral of deviation(values, expert_desired)^2 over [{low:.4g}, {high:.4g}]"
                else:
                    scalar = float(family.value(basis, space, demo))
                    target = float(np.asarray(family.expert_desired(basis, space, np.zeros(1)))[0])
                    reference = float(family.deviation(basis, space, demo, None, scalar, target)) ** 2
                    what = f"deviation(value, v)^2 with value {scalar:.6g} and v {target:.6g}"
                checked += 1
                pairs.append((float(value), reference, domain is None, where, what))
    # relative to each value, but a near-zero integral is judged against 1 % of the family's largest
    largest = max((reference for _, reference, *_ in pairs), default=0.0)
    for value, reference, own_range, where, what in pairs:
        scale = max(reference, 0.01 * largest, 1e-300)
        error = abs(value - reference) / scale
        if error > EXPERT_RTOL:
            bad += 1
            key = "on the own range" if own_range else "with a wider domain"
            if key not in worst or error > worst[key][0]:
                worst[key] = (error, f"expert_value of {where} is {value:.6g}, but {what} is {reference:.6g}")
    if worst:
        cases = "; ".join(f"{key} by {error:.3g}: {text}" for key, (error, text) in worst.items())
        _fail(
            f"{bad} of {checked} expert values differ from an independent integral by more than {EXPERT_RTOL:g} "
            f"(relative, or of 1% of the family's largest for a near-zero one); the worst {cases}"
        )


def _family_indices(s: ContractSuite, case: Case) -> tuple[BasisObjective, WeightLearningProblem, np.ndarray]:
    family, bases, setup = s.family_bases(case.name)
    problem = setup["problem"]
    names = list(problem.basis_names)
    index = np.array([names.index(b.name) for b in bases if b.name in names], dtype=int)
    if index.size == 0:
        _fail(f"none of its bases {[b.name for b in bases]} is in the reference model's weight problem")
    return family, problem, index


def _base_weights(problem: WeightLearningProblem) -> np.ndarray:
    """1 / (mean expert value) per basis: every basis counts about the same."""
    mean = np.asarray(problem.expert_values, dtype=float).mean(axis=0)
    return 1.0 / np.maximum(mean, 1e-6 * max(float(np.max(mean)), 1e-12))


def _raised(problem: WeightLearningProblem, index: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    if "parameters" not in problem.capabilities:
        raise NotApplicable("the reference model's weight problem offers no optimal parameters (solve_params)")
    w0 = _base_weights(problem)
    w1 = w0.copy()
    w1[index] += 9.0 * float(np.max(w0[index]))
    return w0, w1


def _objective_changes_qp(s: ContractSuite, case: Case) -> None:
    family, problem, index = _family_indices(s, case)
    side = np.asarray(problem.model_side, dtype=bool)[index]
    if not side.all():
        _fail(f"{int((~side).sum())} of its {index.size} bases are not model-side in a model-side family")
    w0, w1 = _raised(problem, index)
    largest = 0.0
    for d in range(problem.n_demonstrations):
        p0, p1 = problem.solve_params(w0, d), problem.solve_params(w1, d)
        J0 = np.asarray(problem.solve_inner(w0, d), dtype=float)[index]
        J1 = np.asarray(problem.solve_inner(w1, d), dtype=float)[index]
        if not (_finite(J0) and _finite(J1)):
            _fail(f"its model-side costs at the optimum are not finite: {J0.tolist()}, {J1.tolist()}")
        change = float(np.linalg.norm(p1 - p0) / max(float(np.linalg.norm(p0)), 1e-300))
        largest = max(largest, change)
        if J1.sum() > J0.sum() * (1 + 1e-6) + 1e-10:
            _fail(
                f"raising its weights (by {w1[index][0] - w0[index][0]:.3g} each) increased its own cost "
                f"sum ||L p - r||^2 at the optimum from {J0.sum():.6g} to {J1.sum():.6g} on training demonstration {d}: "
                "the QP does not minimise what model_quadratic says"
            )
    if largest <= 1e-6:
        _fail(
            f"raising its weights tenfold left the optimal plan unchanged (relative change {largest:.3g}): "
            "the model's QP does not use this family's model_quadratic"
        )


def _objective_evaluation_only(s: ContractSuite, case: Case) -> None:
    family, bases, setup = s.family_bases(case.name)
    space = setup["space"]
    for basis in bases:
        if basis.model_side:
            _fail(f"basis {basis.name!r} is model-side in an evaluation-only family")
        quadratic = family.model_quadratic(basis, space)
        if quadratic is not None:
            _fail(f"model_quadratic of basis {basis.name!r} is {type(quadratic).__name__}, not None")
    for demo in _expert_demos(s):
        low, high = space.own_range(demo)
        x = np.linspace(low - 0.5 * (high - low), high + 0.5 * (high - low), 201)
        for basis in bases:
            if family.distributed:
                values = np.asarray(family.values(basis, space, demo, x), dtype=float)
                if values.shape != x.shape or not _finite(values):
                    _fail(f"values of basis {basis.name!r} on {demo.name!r} are not {x.size} finite numbers on and beyond its own range")
            else:
                value = family.value(basis, space, demo)
                if not math.isfinite(float(value)):
                    _fail(f"value of basis {basis.name!r} on {demo.name!r} is {value!r}")
    _, problem, index = _family_indices(s, case)
    if np.asarray(problem.model_side, dtype=bool)[index].any():
        _fail("the weight problem counts some of its bases as model-side")
    w0, w1 = _raised(problem, index)
    for d in range(problem.n_demonstrations):
        p0, p1 = problem.solve_params(w0, d), problem.solve_params(w1, d)
        change = float(np.linalg.norm(p1 - p0) / max(float(np.linalg.norm(p0)), 1e-300))
        if change > 1e-9:
            _fail(f"raising its weights changed the optimal plan (relative change {change:.3g}) though it is evaluation-only")


def _objective_round_trip(s: ContractSuite, case: Case) -> None:
    trained = s.trained_with(case.name)
    probe = s.probe
    before = trained.model.reproduce(probe.q[0], probe.q[-1])
    path, loaded = s.saved(f"objective:{case.name}", trained)
    after = loaded.model.reproduce(probe.q[0], probe.q[-1])
    if after.q.shape != before.q.shape or float(np.max(np.abs(after.q - before.q))) > ROUND_TRIP_TOLERANCE:
        _fail("a model trained with it reproduces differently after save and load (its families rebuilt from their options)")


def _constraint_declares(s: ContractSuite, case: Case) -> None:
    constraint = s.create("constraint", case.name)
    ways = constraint.honoured_by
    if not isinstance(ways, frozenset) or not ways or not ways <= set(CONSTRAINT_WAYS):
        _fail(f"honoured_by is {ways!r}; it must be a non-empty frozenset of {sorted(CONSTRAINT_WAYS)}")
    if not isinstance(constraint.needs_path, bool):
        _fail(f"needs_path is {constraint.needs_path!r}, not a bool")
    speed = constraint.max_phase_speed()
    if speed is not None and not (isinstance(speed, int | float) and math.isfinite(speed) and speed > 0):
        _fail(f"max_phase_speed() is {speed!r}, not None or a positive speed [rad/s]")
    if "phase_speed" in ways and speed is None:
        _fail("it can be honoured the phase_speed way but max_phase_speed() is None")
    joints = s.training[0].joint_names
    limits = constraint.terminal_limits(s.probe.q[-1], joints)
    if limits is not None:
        if not isinstance(limits, Mapping) or set(limits) != {"velocity", "acceleration"}:
            _fail(f"terminal_limits returned {limits!r}, not None or {{'velocity': ..., 'acceleration': ...}}")
        for key, value in limits.items():
            value = np.asarray(value, dtype=float)
            if value.shape != (len(joints),) or np.any(np.isnan(value)) or np.any(value <= 0):
                _fail(f"terminal_limits()[{key!r}] is {value.tolist()}, not {len(joints)} positive bounds")


def _constraint_holds(s: ContractSuite, case: Case) -> None:
    constraint = s.create("constraint", case.name)
    trajectory = s.reproduction(case.partner, case.name)
    checked = []
    report = constraint.verify(trajectory)
    if report is not None:
        if not isinstance(report, LimitReport):
            _fail(f"verify returned {type(report).__name__}, not a psmkit.LimitReport or None")
        worst = [
            (float(entry["fraction"]), joint, kind)
            for joint, per in report.peaks.items()
            for kind, entry in per.items()
        ]
        if not worst or not all(math.isfinite(w[0]) for w in worst):
            _fail(f"its report on the reproduction by {case.partner!r} has no finite fractions")
        fraction, joint, kind = max(worst)
        if fraction > 1 + LIMIT_TOLERANCE:
            _fail(
                f"the reproduction by model {case.partner!r} reaches {fraction:.4g} of the {kind} limit of {joint} "
                f"(tolerance {1 + LIMIT_TOLERANCE:g}); peaks:\n{report.table()}"
            )
        checked.append("verify")
    speed = constraint.max_phase_speed()
    if speed is not None:
        from psmkit.phase import principal_axes

        axis = principal_axes(s.training)[:, 0]
        peak = float(np.max(np.abs(np.asarray(trajectory.qd) @ axis)))
        if peak > speed * (1 + LIMIT_TOLERANCE):
            _fail(
                f"the reproduction by model {case.partner!r} reaches phase speed {peak:.4g} rad/s "
                f"(qd along the first principal axis), over max_phase_speed() = {speed:.4g} rad/s"
            )
        checked.append("max_phase_speed")
    if not checked:
        raise NotApplicable(
            "it declares neither verify() nor max_phase_speed(), so nothing can be checked on the rollout; "
            f"that {case.partner!r} honours it is checked by model:{case.partner}:constraint@{case.name}"
        )


def _evaluator_fits(s: ContractSuite, case: Case) -> None:
    s.fitted_evaluator(case.name, case.partner)


def _check_evaluation(evaluation: Any, demo: Demonstration) -> None:
    if not isinstance(evaluation, Evaluation):
        _fail(f"scoring {demo.name!r} returned {type(evaluation).__name__}, not a psmkit.Evaluation")
    if evaluation.name != demo.name or evaluation.label != demo.label:
        _fail(f"the evaluation of {demo.name!r} ({demo.label}) is named {evaluation.name!r} ({evaluation.label!r})")
    penalty = evaluation.penalty
    if isinstance(penalty, bool) or not isinstance(penalty, int | float | np.number) or not math.isfinite(float(penalty)):
        _fail(f"the penalty of {demo.name!r} is {penalty!r}, not a finite number")
    if not isinstance(evaluation.breakdown, Mapping):
        _fail(f"the breakdown of {demo.name!r} is {type(evaluation.breakdown).__name__}, not a dict")
    for key, value in evaluation.breakdown.items():
        if not isinstance(key, str) or isinstance(value, bool) or not isinstance(value, int | float | np.number) or not math.isfinite(float(value)):
            _fail(f"breakdown entry {key!r}: {value!r} of {demo.name!r} is not a name with a finite number")
    if not isinstance(evaluation.curves, Mapping):
        _fail(f"the curves of {demo.name!r} are {type(evaluation.curves).__name__}, not a dict")
    for key, curve in evaluation.curves.items():
        if not isinstance(key, str) or not isinstance(curve, PenaltyCurve):
            _fail(f"curve {key!r} of {demo.name!r} is {type(curve).__name__}, not a psmkit.PenaltyCurve")
        shapes = {np.shape(curve.phase), np.shape(curve.time), np.shape(curve.values)}
        if len(shapes) != 1 or len(next(iter(shapes))) != 1:
            _fail(f"curve {key!r} of {demo.name!r} has phase, time and values of shapes {sorted(shapes)}")
        if not _finite(curve.values):
            _fail(f"curve {key!r} of {demo.name!r} has non-finite values")
    if not isinstance(evaluation.feedback, list) or not all(isinstance(m, str) for m in evaluation.feedback):
        _fail(f"the feedback of {demo.name!r} is {evaluation.feedback!r}, not a list of str")


def _evaluator_scores(s: ContractSuite, case: Case) -> None:
    evaluator, _ = s.fitted_evaluator(case.name, case.partner)
    evaluations = s.evaluations(case.name, case.partner)
    scored = s.scored
    if not isinstance(evaluations, list) or len(evaluations) != len(scored):
        _fail(f"score_many of {len(scored)} demonstrations returned {type(evaluations).__name__} of {len(evaluations)}")
    for evaluation, demo in zip(evaluations, scored):
        _check_evaluation(evaluation, demo)
    labels = sorted({d.label for d in scored})
    if not {"correct", "erroneous"} <= set(labels):
        warnings.warn(f"the reference demonstrations have labels {labels}, not correct and erroneous", stacklevel=2)
    single = evaluator.score(scored[-1])
    _check_evaluation(single, scored[-1])
    if not _close(float(single.penalty), float(evaluations[-1].penalty)):
        _fail(f"score gives {scored[-1].name!r} penalty {single.penalty:.10g}, score_many {evaluations[-1].penalty:.10g}")


def _evaluator_round_trip(s: ContractSuite, case: Case) -> None:
    evaluator, trained = s.fitted_evaluator(case.name, case.partner)
    before = s.evaluations(case.name, case.partner)
    directory = s.workdir / case.id.replace(":", "_").replace("@", "_")
    if trained is not None:
        combined = TrainedModel(trained.model, trained.weights, evaluator, dict(trained.config), s.registry)
        path = combined.save(directory)
        _check_plain_arrays(path)
        loaded = load_model(path, registry=s.registry).evaluator
        if loaded is None:
            _fail("the loaded model has no evaluator")
    else:
        arrays, meta = evaluator.to_data()
        path = write_model_files(
            directory, {"components": {"evaluator": {"plugin": case.name, "meta": meta}}},
            {f"evaluator/{k}": v for k, v in arrays.items()},
        )
        _check_plain_arrays(path)
        metadata, stored = read_model_files(path)
        cls = s.registry.get("evaluator", case.name)
        loaded = cls.from_data(component_arrays(stored, "evaluator"), metadata["components"]["evaluator"]["meta"], model=None)
        loaded.registry = s.registry
    if not isinstance(loaded, Evaluator) or loaded.name != case.name:
        _fail(f"from_data returned {loaded!r}, not a {case.name!r} evaluator")
    after = loaded.score_many(s.scored)
    for old, new in zip(before, after):
        if not _close(float(old.penalty), float(new.penalty)):
            _fail(f"after save and load {old.name!r} scores {float(new.penalty):.12g}, before {float(old.penalty):.12g}")
        if set(old.breakdown) != set(new.breakdown) or not all(_close(old.breakdown[k], new.breakdown[k]) for k in old.breakdown):
            _fail(f"after save and load the breakdown of {old.name!r} changed: {old.breakdown} -> {new.breakdown}")


def _learner_declares(s: ContractSuite, case: Case) -> None:
    learner = s.create("learner", case.name)
    unknown = sorted(set(learner.requires) - set(LEARNING_CAPABILITIES))
    if not isinstance(learner.requires, frozenset) or unknown:
        _fail(f"requires is {learner.requires!r}; unknown capabilities {unknown} (known: {sorted(LEARNING_CAPABILITIES)})")
    if isinstance(learner.min_demonstrations, bool) or not isinstance(learner.min_demonstrations, int) or learner.min_demonstrations < 1:
        _fail(f"min_demonstrations is {learner.min_demonstrations!r}, not an int >= 1")


def _check_weights(weights: Any, problem: WeightLearningProblem, name: str, what: str, positive: bool = True) -> None:
    if not isinstance(weights, LearnedWeights):
        _fail(f"learn on {what} returned {type(weights).__name__}, not psmkit.LearnedWeights")
    values = np.asarray(weights.weights, dtype=float)
    K = len(problem.basis_names)
    if values.shape != (K,):
        _fail(f"learn on {what} gave weights of shape {values.shape} for {K} bases")
    if not _finite(values) or np.any(values < 0):
        _fail(f"learn on {what} gave weights that are not finite and nonnegative: min {np.min(values):.3g}")
    if tuple(weights.basis_names) != tuple(problem.basis_names):
        _fail(f"learn on {what} names the weights {tuple(weights.basis_names)[:4]}..., not the problem's bases in order")
    if positive and not np.any(values[np.asarray(problem.model_side, dtype=bool)] > 0):
        _fail(f"learn on {what} gave every model-side basis weight 0: the model would plan with no objective")
    if weights.learner != name:
        _fail(f"learn on {what} reports learner {weights.learner!r}, not {name!r}")
    if not isinstance(weights.record, list) or not all(isinstance(r, dict) for r in weights.record):
        _fail(f"learn on {what} gave a record that is not a list of dicts")
    if not isinstance(weights.converged, bool | np.bool_):
        _fail(f"learn on {what} gave converged = {weights.converged!r}, not a bool")


def _learner_learns(s: ContractSuite, case: Case) -> None:
    learner = s.create("learner", case.name)
    problem = s.weight_problem()
    missing = sorted(learner.requires - problem.capabilities)
    if missing:
        raise NotApplicable(f"the reference model's weight problem does not offer {missing}")
    if problem.n_demonstrations < learner.min_demonstrations:
        raise NotApplicable(f"it needs {learner.min_demonstrations} training demonstrations, the reference has {problem.n_demonstrations}")
    check_learner_support(learner, problem, s.reference.model_name)
    with contextlib.redirect_stdout(None):
        weights = learner.learn(problem)
    _check_weights(weights, problem, case.name, f"the {s.reference.model_name} weight problem")


def _learner_refuses(s: ContractSuite, case: Case) -> None:
    learner = s.create("learner", case.name)
    bare = FakeWeightProblem(max(3, learner.min_demonstrations))
    if not learner.requires:
        with contextlib.redirect_stdout(None):
            try:
                weights = learner.learn(bare)
            except UnsupportedError as error:
                _fail(f"it requires nothing, but learn on a problem offering only solve_inner raised UnsupportedError: {error}; declare what it uses in requires")
        _check_weights(weights, bare, case.name, "a fake problem offering only solve_inner", positive=False)
        return
    for missing in sorted(learner.requires):
        problem = FakeWeightProblem(max(3, learner.min_demonstrations), learner.requires - {missing})
        try:
            check_learner_support(learner, problem)
        except UnsupportedError:
            pass
        else:  # pragma: no cover - check_learner_support reads requires
            _fail(f"check_learner_support accepted a problem without {missing!r}")
    try:
        learner.learn(bare)
    except UnsupportedError:
        return
    except Exception as error:  # noqa: BLE001
        _fail(
            f"learn on a problem without {sorted(learner.requires)} raised {type(error).__name__} "
            f"instead of UnsupportedError: {error}"
        )


def _dataset_loads(s: ContractSuite, case: Case) -> None:
    _, demos = s.dataset(case.name)
    if not isinstance(demos, list) or not demos:
        _fail(f"load() returned {type(demos).__name__} of {len(demos) if hasattr(demos, '__len__') else '?'} items, not a non-empty list")
    for demo in demos:
        if not isinstance(demo, Demonstration):
            _fail(f"load() yielded {type(demo).__name__}, not a psmkit.Demonstration")
        if not isinstance(demo.name, str) or not demo.name or not isinstance(demo.label, str) or not demo.label:
            _fail(f"demonstration {demo.name!r} has label {demo.label!r}; names and labels must be non-empty str")
    names = [d.name for d in demos]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        _fail(f"several demonstrations are named {repeated}")
    try:
        check_demonstration_set(demos)
    except PsmkitError as error:
        _fail(f"the demonstrations do not share their joints: {error}")


def _dataset_dropped(s: ContractSuite, case: Case) -> None:
    source, _ = s.dataset(case.name)
    if not isinstance(source.dropped, list):
        _fail(f"dropped is {type(source.dropped).__name__}, not a list")
    for item in source.dropped:
        if not isinstance(item, DroppedItem) or not isinstance(item.name, str) or not isinstance(item.reason, str) or not item.reason:
            _fail(f"dropped holds {item!r}, not a DroppedItem with a name and a reason")


def _dataset_settings(s: ContractSuite, case: Case) -> None:
    source, _ = s.dataset(case.name)
    settings = source.settings()
    if not isinstance(settings, dict):
        _fail(f"settings() returned {type(settings).__name__}, not a dict")
    try:
        json.dumps(settings)
    except (TypeError, ValueError) as error:
        _fail(f"settings() {settings!r} is not JSON-serialisable ({error}); trained models store it")


CHECKS: dict[tuple[str, str], Callable[[ContractSuite, Case], None]] = {
    ("model", "fits"): _model_fits,
    ("model", "reproduces"): _model_reproduces,
    ("model", "controller"): _model_controller,
    ("model", "round_trip"): _model_round_trip,
    ("model", "constraint"): _model_constraint,
    ("objective", "fits"): _objective_fits,
    ("objective", "unique_names"): _objective_unique_names,
    ("objective", "options"): _objective_options,
    ("objective", "expert_side"): _objective_expert_side,
    ("objective", "changes_qp"): _objective_changes_qp,
    ("objective", "evaluation_only"): _objective_evaluation_only,
    ("objective", "round_trip"): _objective_round_trip,
    ("constraint", "declares"): _constraint_declares,
    ("constraint", "holds"): _constraint_holds,
    ("evaluator", "fits"): _evaluator_fits,
    ("evaluator", "scores"): _evaluator_scores,
    ("evaluator", "round_trip"): _evaluator_round_trip,
    ("learner", "declares"): _learner_declares,
    ("learner", "learns"): _learner_learns,
    ("learner", "refuses"): _learner_refuses,
    ("dataset", "loads"): _dataset_loads,
    ("dataset", "dropped"): _dataset_dropped,
    ("dataset", "settings"): _dataset_settings,
}


# ----------------------------------------------------------------------- entry points


def _plugin_names(plugins: Sequence[Any]) -> list[str]:
    """The names :func:`psmkit.load_registry` registers ``plugins`` under."""
    return [getattr(plugin, "__name__", f"plugin{index}") for index, plugin in enumerate(plugins)]


def _select(registry: Registry, plugins: Sequence[str] | None, only: Iterable[str] | None) -> list[Registration]:
    chosen = registry.registrations()
    if plugins is not None:
        chosen = [r for r in chosen if r.plugin in plugins]
    if only is not None:
        wanted = set(only)
        chosen = [r for r in chosen if r.name in wanted or f"{r.kind}:{r.name}" in wanted or r.plugin in wanted]
    return chosen


def run_contracts(
    registry: Registry | None = None,
    only: Iterable[str] | None = None,
    reference: Reference | None = None,
    progress: Callable[[Outcome], None] | None = None,
) -> list[Outcome]:
    """Check every registered plugin (or those named in ``only``: names, ``kind:name`` or plugin names).

    What ``psmkit plugins --check`` runs. Returns one :class:`Outcome` per case.
    """
    registry = registry or load_registry()
    suite = ContractSuite(registry, _select(registry, None, only), reference)
    return suite.run_all(progress)


_SUITES: dict[Any, ContractSuite] = {}


@dataclass(frozen=True)
class BoundCase:
    """A case with the suite that runs it: the value of the ``psmkit_contract`` test argument."""

    suite: ContractSuite
    case: Case

    def check(self) -> Outcome:
        """Run the case: pass, skip (n/a) or fail the current test."""
        import pytest

        outcome = self.suite.run(self.case)
        if outcome.status == "n/a":
            pytest.skip(outcome.describe())
        if outcome.status == "failed":
            error = outcome.error
            if error is not None and not isinstance(error, ContractFailure):
                raise ContractFailure(outcome.describe()) from error
            if error is not None and error.__cause__ is not None:
                raise ContractFailure(outcome.describe()) from error.__cause__
            pytest.fail(outcome.describe(), pytrace=False)
        return outcome

    def __repr__(self) -> str:
        return self.case.id


def _suite(
    plugins: Sequence[Any], only: Iterable[str] | None, autoload: bool | None, reference: Reference | None
) -> ContractSuite:
    key = (tuple(id(p) for p in plugins), None if only is None else tuple(sorted(only)), autoload, id(reference))
    if key not in _SUITES:
        if autoload is None:
            autoload = not plugins
        registry = load_registry(autoload=autoload, plugins=plugins)
        targets = _select(registry, _plugin_names(plugins) if plugins else None, only)
        if not targets:
            raise ConfigError(
                "psmkit contract tests: nothing to check"
                + (f" in the plugins {_plugin_names(plugins)}: do they register anything?" if plugins else "")
                + (f" named {sorted(only)}" if only is not None else "")
            )
        _SUITES[key] = ContractSuite(registry, targets, reference)
    return _SUITES[key]


def parametrize_contracts(
    metafunc: Any,
    plugins: Sequence[Any] = (),
    only: Iterable[str] | None = None,
    autoload: bool | None = None,
    reference: Reference | None = None,
    xfail: Mapping[str, str] | None = None,
) -> None:
    """Parametrise a test's ``psmkit_contract`` argument over the contract cases (the pytest plugin calls it)."""
    import pytest

    suite = _suite(tuple(plugins), only, autoload, reference)
    cases = suite.cases()
    known = {c.id for c in cases}
    unknown = sorted(set(xfail or {}) - known)
    if unknown:
        raise ConfigError(f"psmkit contract tests: xfail names cases that do not exist: {unknown}")
    params = [
        pytest.param(
            BoundCase(suite, case), id=case.id,
            marks=[pytest.mark.xfail(strict=True, reason=xfail[case.id])] if xfail and case.id in xfail else [],
        )
        for case in cases
    ]
    metafunc.parametrize("psmkit_contract", params)


def contract_tests(
    plugins: Sequence[Any] = (),
    *,
    only: Iterable[str] | None = None,
    autoload: bool | None = None,
    reference: Reference | None = None,
    xfail: Mapping[str, str] | None = None,
) -> Callable[..., Any]:
    """A pytest test function that checks every contract of the plugins' classes, one test per case.

    Assign it to a ``test_*`` name in a test module::

        test_psmkit_contracts = contract_tests(plugins=[my_plugin])

    Parameters
    ----------
    plugins : sequence of modules (or objects) with a ``psmkit_register`` hook
        Checked against the built-ins; they are registered into a fresh
        registry (entry points are not loaded, so an installed copy is not
        registered twice). Empty: every registered plugin (entry points
        loaded, unless ``autoload=False``).
    only : iterable of str, optional
        Restrict to these plugins: registered names, ``kind:name`` or plugin (entry-point) names.
    autoload : bool, optional
        Load entry-point plugins (default: only when ``plugins`` is empty).
    reference : Reference, optional
        Other reference demonstrations or reference model.
    xfail : mapping of case id to reason, optional
        Known failures, marked ``xfail(strict=True)`` so the test fails once they are fixed.
    """
    import pytest

    options = {"plugins": tuple(plugins), "only": only, "autoload": autoload, "reference": reference, "xfail": xfail}

    @pytest.mark.psmkit_contracts(**options)
    def test_psmkit_contracts(psmkit_contract: BoundCase) -> None:
        psmkit_contract.check()

    return test_psmkit_contracts


def format_traceback(outcome: Outcome) -> str:
    """The traceback of the plugin's exception behind a failed outcome ("" for a failed check alone)."""
    error = outcome.error
    if isinstance(error, ContractFailure):
        error = error.__cause__
    return "" if error is None else "".join(traceback.format_exception(error))


# --------------------------------------------------------------------- example inputs


def raise_motion(
    high: float = 2.0,
    *,
    low: float = 0.2,
    others: Sequence[float] = (0.1, 0.2, 0.5),
    rest: int = 40,
    rise: int = 100,
    hold: int = 30,
    lower: bool = False,
    tail: int = 30,
    noise: float = 0.0,
    seed: int = 0,
) -> np.ndarray:
    """Joint angles [rad] of an arm raise in the arm convention (:data:`psmkit.kinematics.ARM_JOINTS`).

    ``shoulder_abduction`` rests at ``low`` for ``rest`` samples, rises to
    ``high`` along a cosine ramp of ``rise`` samples and holds for ``hold``;
    with ``lower`` it comes down the same ramp and rests ``tail`` more
    samples (a whole repetition, as a motion-capture file holds it). The
    other three joints stay at ``others``. ``noise`` [rad] adds Gaussian
    sensor noise (seeded). The example inputs of the built-in datasets
    (:meth:`psmkit.DatasetSource.example`) are made from it.

    Returns
    -------
    array, shape (T, 4)
    """
    ramp = 0.5 * (1 - np.cos(np.linspace(0.0, np.pi, rise)))
    pieces = [np.zeros(rest), ramp, np.ones(hold)]
    if lower:
        pieces += [ramp[::-1], np.zeros(tail)]
    elevation = low + (high - low) * np.concatenate(pieces)
    q = np.column_stack([elevation, *(np.full(elevation.size, float(v)) for v in others)])
    if noise:
        q = q + np.random.default_rng(seed).normal(scale=noise, size=q.shape)
    return q
