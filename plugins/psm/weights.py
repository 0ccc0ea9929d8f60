"""The PSM's inverse-optimal-control problem over training demonstrations (part of plugin ``psm``).

:class:`PSMWeightProblem` implements :class:`psmkit.WeightLearningProblem`:
the expert values ``J^e`` of every basis on every training demonstration, and
the inner problem (the optimal PSM from a demonstration's own start over its
own phase range, final state free), built once per demonstration and re-solved
as the weights change.

The inner QP is solved on the fast path by default (:class:`psmkit_plugins.psm.fastqp.FastQP`:
the lateral blocks in their equalities' null space, factorised once per
demonstration, the timing block from its previous active set, ProxQP when that
fails); ``fast=False`` uses the CVXPY model (:class:`psmkit.convex.WeightedQP`)
with the model's configured solver. It offers every capability of
:data:`psmkit.LEARNING_CAPABILITIES`: leave-one-out values, the optimal
parameters, weight gradients through the KKT system (fast path only) and
matching terms.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from psmkit.convex import WeightedQP
from psmkit.demonstration import Demonstration
from psmkit.errors import ConfigError, UnsupportedError
from psmkit.interfaces import Basis, BasisObjective, WeightLearningProblem
from psmkit.objectives import basis_integrals, segment_quadrature
from psmkit_plugins.psm.fastqp import FastQP

if TYPE_CHECKING:
    from psmkit_plugins.psm.model import PhaseSpaceModel

__all__ = ["PSMWeightProblem"]


class PSMWeightProblem(WeightLearningProblem):
    """The inverse-optimal-control problem over the training demonstrations.

    For demonstration d the inner problem is the optimal PSM from d's own start
    state over d's own phase range, final state free; its QP is built once and
    re-solved as the weights change.

    Parameters
    ----------
    model : PhaseSpaceModel
        A fitted psm whose objectives are set.
    pairs : sequence of (family, basis)
        The basis objectives, each with the family that made it.
    demos : sequence of Demonstration
        Training demonstrations (or the demonstrations to score).
    fast : bool
        Solve the inner QPs on the fast path (default) or through CVXPY.
    contexts : "expert" or "reproduction"
        Demonstration d's inner problem. "expert" (default, the reference statement): from d's own
        start state (the expert curves' start speed and directions) over d's own phase range,
        final state free. "reproduction": as :meth:`PhaseSpaceModel.plan` reproduces d, from its
        first pose at rest to its last pose at rest, in the model's reproduction context
        (:meth:`PhaseSpaceModel.reproduction_space`).
    leave_one_out : bool
        With reproduction contexts, pose d's inner problem with the desired values of the other
        demonstrations (:meth:`PhaseSpaceModel.with_demonstrations`), as a new repetition is reproduced.
    """

    capabilities = frozenset({"leave_one_out", "parameters", "weight_gradient", "matching", "reproduction"})

    def __init__(
        self,
        model: PhaseSpaceModel,
        pairs: Sequence[tuple[BasisObjective, Basis]],
        demos: Sequence[Demonstration],
        fast: bool = True,
        contexts: str = "expert",
        leave_one_out: bool = False,
    ) -> None:
        if contexts not in ("expert", "reproduction"):
            raise ConfigError(f"contexts must be 'expert' or 'reproduction', got {contexts!r}")
        self.contexts = contexts
        self.leave_one_out = bool(leave_one_out)
        self._views: dict[int, PhaseSpaceModel] = {}
        self.model = model
        self.pairs = list(pairs)
        self.demos = list(demos)
        self.fast = bool(fast)
        self.basis_names = tuple(b.name for _, b in pairs)
        self.groups = tuple(b.group for _, b in pairs)
        self.model_side = np.array([b.model_side for _, b in pairs], dtype=bool)
        self._expert_values: np.ndarray | None = None
        self._leave_one_out: np.ndarray | None = None
        self._qps: dict[int, tuple[FastQP | WeightedQP, np.ndarray]] = {}
        self._solves = 0
        self._derived: list[PSMWeightProblem] = []  # for_reproduction views, their solves counted here

    @property
    def expert_values(self) -> np.ndarray:
        """``J^e_b(d)``, shape (N, K), computed on first use."""
        if self._expert_values is None:
            space = self.model.space
            self._expert_values = np.array(
                [[family.expert_value(basis, space, demo) for family, basis in self.pairs] for demo in self.demos]
            ).reshape(len(self.demos), len(self.pairs))
        return self._expert_values

    @classmethod
    def from_model(cls, model: PhaseSpaceModel, demos: Sequence[Demonstration], fast: bool = True) -> PSMWeightProblem:
        """The problem over ``demos`` with the model's own bases and families (e.g. a loaded model)."""
        if not model.bases:
            raise ConfigError("the psm has no objectives: train it first")
        return cls(model, [(model._family_of(k), b) for k, b in enumerate(model.bases)], demos, fast)

    def for_reproduction(self, leave_one_out: bool = False) -> PSMWeightProblem:
        """The same bases and demonstrations with reproduction contexts (expert values shared).

        One view per ``leave_one_out`` value, made on first use and returned again, so learning
        twice on a problem reuses its inner QPs; its inner solves count in :attr:`solves`.
        """
        leave_one_out = bool(leave_one_out)
        if self.contexts == "reproduction" and self.leave_one_out == leave_one_out:
            return self
        for other in self._derived:
            if other.leave_one_out == leave_one_out:
                return other
        other = PSMWeightProblem(self.model, self.pairs, self.demos, self.fast, "reproduction", leave_one_out)
        other._expert_values, other._leave_one_out = self._expert_values, self._leave_one_out
        self._derived.append(other)
        return other

    @property
    def solves(self) -> int:
        """Inner solves so far, those of its :meth:`for_reproduction` problems included."""
        return self._solves + sum(other.solves for other in self._derived)

    def inner_model(self, demo_index: int) -> PhaseSpaceModel:
        """The model demonstration d's inner problem is posed with (the others' view when leaving one out)."""
        if not (self.contexts == "reproduction" and self.leave_one_out and len(self.demos) > 1):
            return self.model
        if demo_index not in self._views:
            others = [demo for i, demo in enumerate(self.demos) if i != demo_index]
            self._views[demo_index] = self.model.with_demonstrations(others)
        return self._views[demo_index]

    @property
    def n_demonstrations(self) -> int:
        return len(self.demos)

    def leave_one_out_values(self) -> np.ndarray:
        """``J_b(d)`` with the desired value the mean of the *other* demonstrations, shape (N, K),
        computed on first use.

        Only "expert" desired values change; constant ones are as in :attr:`expert_values`.
        A distributed family's bases of one characteristic and dimension share their values
        (:meth:`~psmkit.BasisObjective.values`), so each demonstration evaluates them once, on
        the nodes of all their segments together.
        """
        if self._leave_one_out is not None:
            return self._leave_one_out
        space = self.model.space
        values = np.zeros((len(self.demos), len(self.pairs)))
        shared: dict[tuple[int, str, int | None], list[int]] = {}
        for k, (family, basis) in enumerate(self.pairs):
            if family.desires_expert_mean and len(self.demos) > 1 and family.distributed:
                shared.setdefault((id(family), basis.characteristic, basis.dim), []).append(k)
        for d, demo in enumerate(self.demos):
            others = [o for i, o in enumerate(self.demos) if i != d]
            for k, (family, basis) in enumerate(self.pairs):
                if not (family.desires_expert_mean and others):
                    values[d, k] = self.expert_values[d, k]
                elif not family.distributed:
                    target = np.mean([family.value(basis, space, o) for o in others])
                    values[d, k] = (family.value(basis, space, demo) - target) ** 2
            for members in shared.values():
                family, basis = self.pairs[members[0]]
                # its own breaks, and where the others' mean jumps (their ranges end; their
                # other kinks are 1/N each, resolved by the pieces between its own breaks)
                breaks = np.concatenate([family.breakpoints(basis, space, demo), *(space.own_range(o) for o in others)])
                values[d, members] = basis_integrals(
                    lambda x, family=family, basis=basis, demo=demo, others=others: (
                        family.values(basis, space, demo, x)
                        - np.mean([family.values(basis, space, o, x) for o in others], axis=0)
                    ),
                    [[space.segment_domain(self.pairs[k][1].segment, demo=demo)] for k in members],
                    breaks,
                )
        values.setflags(write=False)  # cached: shared by every caller
        self._leave_one_out = values
        return values

    def normalising_weights(self) -> np.ndarray:
        """Uniform weights on bases normalised to the expert's mean value (sum K)."""
        mean = self.expert_values.mean(axis=0)
        floor = 1e-6 * max(float(np.max(mean)), 1e-12)
        weights = 1.0 / np.maximum(mean, floor)
        return weights * (len(weights) / weights.sum())

    def context(self, demo_index: int) -> tuple[np.ndarray, np.ndarray, float]:
        """Start pose, start velocity and goal phase of demonstration d.

        The start velocity is taken from the demonstration's expert curves
        (phase speed ``sqrt(xdot^2(x_I))`` and directions ``dq'_i/dx`` at the
        start), not from the ratio ``qd'_i / xdot`` of the first kept sample:
        near rest that ratio is noise (slopes of 4 where the curve has 0.06
        were measured on the built-in set) and would force the optimal PSM
        into a start direction the demonstration never had.
        """
        demo = self.demos[demo_index]
        space = self.model.space
        curves = space.curves(demo)
        profile = space.profile(demo)  # cached; the same repair, never refused
        x_start = np.array([curves.x_range[0]])
        speed = float(np.sqrt(max(curves("kinetic_energy", None, x_start)[0], 0.0)))
        slopes = [float(curves("direction", dim, x_start)[0]) for dim in range(space.n_lateral)]
        velocity = space.transform.from_phase(speed * np.concatenate([[1.0], slopes]))
        return demo.q_smooth[profile.start], velocity, curves.x_range[1]

    def _states(self, demo_index: int) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
        """Start, start velocity, goal and goal velocity of demonstration d's inner problem."""
        if self.contexts == "reproduction":
            demo = self.demos[demo_index]
            rest = np.zeros(demo.q_smooth.shape[1])
            return demo.q_smooth[0], rest, demo.q_smooth[-1], rest
        start, velocity, _ = self.context(demo_index)
        return start, velocity, None, None

    def _bound(self, demo_index: int):
        start, velocity, goal, goal_velocity = self._states(demo_index)
        if self.contexts == "reproduction":
            space = self.inner_model(demo_index).reproduction_space(start, velocity, goal, goal_velocity)
            return space, start, velocity
        return self.model.bind(start, velocity, self.context(demo_index)[2]), start, velocity

    def qp(self, demo_index: int) -> tuple[FastQP | WeightedQP, np.ndarray]:
        """The cached QP of demonstration d and the indices of its model-side bases."""
        if demo_index not in self._qps:
            model = self.inner_model(demo_index)
            bound, start, velocity = self._bound(demo_index)
            _, _, goal, goal_velocity = self._states(demo_index)
            terms, index = model.terms(bound)
            grid = model.phase_grid(bound, model.options["positivity_points"])
            structural = model.structural_constraints(bound, start, velocity, goal, goal_velocity, grid)
            where = f"training demonstration {self.demos[demo_index].name!r}"
            if self.fast:
                qp: FastQP | WeightedQP = FastQP(terms, [structural], model.space.n_params, where)
            else:
                qp = WeightedQP(terms, [structural], model.space.n_params, model.options["solver"], where)
            self._qps[demo_index] = (qp, np.asarray(index, dtype=int))
        return self._qps[demo_index]

    def _model_weights(self, weights: np.ndarray, index: np.ndarray) -> np.ndarray:
        weights = np.asarray(weights, dtype=float)
        if weights.shape != (len(self.basis_names),):
            raise ConfigError(f"expected {len(self.basis_names)} weights, got shape {weights.shape}")
        return weights[index]

    def solve_params(self, weights: np.ndarray, demo_index: int) -> np.ndarray:
        """The optimal PSM parameters ``p*_d`` for ``weights`` (shape (K,)), shape (P,)."""
        qp, index = self.qp(demo_index)
        self._solves += 1
        if isinstance(qp, FastQP):
            return qp.solve_params(self._model_weights(weights, index))
        return qp.solve(self._model_weights(weights, index)).p

    def solve_inner(self, weights: np.ndarray, demo_index: int) -> np.ndarray:
        """``J^m(p*_d)`` for every basis (0 for evaluation-only ones), shape (K,)."""
        qp, index = self.qp(demo_index)
        p = self.solve_params(weights, demo_index)
        values = np.zeros(len(self.basis_names))
        values[index] = qp.basis_values(p)
        return values

    def weight_gradient(self, weights: np.ndarray, demo_index: int, p: np.ndarray, loss_gradient: np.ndarray) -> np.ndarray:
        """``dL/dw`` (shape (K,)) of a loss of ``p*_d`` given ``dL/dp`` at the last solution ``p``.

        Exact, through the KKT system of the inner QP (the fast path is needed).
        """
        qp, index = self.qp(demo_index)
        if not isinstance(qp, FastQP):
            raise UnsupportedError("weight gradients need the fast QP path (PSMWeightProblem(fast=True))")
        gradient = np.zeros(len(self.basis_names))
        gradient[index] = qp.weight_gradient(self._model_weights(weights, index), p, loss_gradient)
        return gradient

    def matching_terms(
        self, demo_index: int, characteristics: Sequence[str] = ("position", "kinetic_energy")
    ) -> list[tuple[str, np.ndarray, np.ndarray]]:
        """How far the PSM ``p`` is from demonstration d: ``(characteristic, L, r)`` with the
        squared distance ``||L p - r||^2`` (the integral over d's own range of
        ``(f(x) - g_d(x))^2``, summed over the lateral dimensions), one entry per characteristic.
        """
        space = self.model.space
        known = space.characteristics()
        bound, _, _ = self._bound(demo_index)
        demo = self.demos[demo_index]
        out = []
        for characteristic in characteristics:
            if characteristic not in known:
                raise ConfigError(f"the psm has no characteristic {characteristic!r}; known: {sorted(known)}")
            dims: list[int | None] = list(range(space.n_lateral)) if known[characteristic] else [None]
            # characteristic_quadratic on every non-empty segment, with one model_map and one
            # expert-curve call per dimension (the rows are the same, computed pointwise)
            quadrature = [segment_quadrature(*bound.segment_domain(j)) for j in range(space.n_segments)]
            quadrature = [(x, w) for x, w in quadrature if w.any()]
            nodes = np.concatenate([x for x, _ in quadrature])
            root = np.sqrt(np.concatenate([w for _, w in quadrature]))
            rows, targets = [], []
            for dim in dims:
                A, b = bound.model_map(characteristic, dim, nodes)
                rows.append(root[:, None] * A)
                targets.append(root * (space.expert_values(demo, characteristic, dim, nodes) - b))
            out.append((characteristic, np.vstack(rows), np.concatenate(targets)))
        return out
