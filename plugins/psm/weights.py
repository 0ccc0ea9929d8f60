"""The PSM's inverse-optimal-control problem over training demonstrations (part of plugin ``psm``).

:class:`PSMWeightProblem` implements :class:`psmkit.WeightLearningProblem`:
the expert values ``J^e`` of every basis on every training demonstration, and
the inner problem (the optimal PSM from a demonstration's own start over its
own phase range, final state free), built once per demonstration and re-solved
as the weights change.

The inner QP is solved on the fast path by default (:class:`psmkit_plugins.psm.fastqp.FastQP`:
the lateral blocks by one KKT solve each, the timing block by ProxQP warm
re-solves); ``fast=False`` uses the CVXPY model (:class:`psmkit.convex.WeightedQP`)
with the model's configured solver. Beyond the protocol it offers what the
bilevel learners need: :meth:`PSMWeightProblem.solve_params`,
:meth:`PSMWeightProblem.weight_gradient` and :meth:`PSMWeightProblem.matching_terms`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from psmkit.convex import WeightedQP
from psmkit.demonstration import Demonstration
from psmkit.errors import ConfigError
from psmkit.interfaces import Basis, BasisObjective, CharacteristicSpace
from psmkit.objectives import segment_quadrature
from psmkit_plugins.psm.fastqp import FastQP

if TYPE_CHECKING:
    from psmkit_plugins.psm.model import PhaseSpaceModel

__all__ = ["PSMWeightProblem", "basis_expert_value"]


def basis_expert_value(
    space: CharacteristicSpace, basis: Basis, demo: Demonstration, domain: tuple[float, float] | None = None
) -> float:
    """``J^e_b(d)`` of a model-side basis against the space's desired values (no family needed)."""
    low, high = space.segment_domain(basis.segment, demo=demo, domain=domain)
    nodes, weights = segment_quadrature(low, high)
    if not weights.any():
        return 0.0
    residual = space.expert_values(demo, basis.characteristic, basis.dim, nodes) - space.desired(basis, nodes)
    return float(weights @ residual**2)


class PSMWeightProblem:
    """The inverse-optimal-control problem over the training demonstrations.

    For demonstration d the inner problem is the optimal PSM from d's own start
    state over d's own phase range, final state free; its QP is built once and
    re-solved as the weights change.

    Parameters
    ----------
    model : PhaseSpaceModel
        A fitted psm whose objectives are set.
    pairs : sequence of (family, basis)
        The basis objectives; ``family`` may be None for a model-side basis
        (its expert value is then taken against the space's desired values).
    demos : sequence of Demonstration
        Training demonstrations (or the demonstrations to score).
    fast : bool
        Solve the inner QPs on the fast path (default) or through CVXPY.
    """

    def __init__(
        self,
        model: PhaseSpaceModel,
        pairs: Sequence[tuple[BasisObjective | None, Basis]],
        demos: Sequence[Demonstration],
        fast: bool = True,
    ) -> None:
        self.model = model
        self.pairs = list(pairs)
        self.demos = list(demos)
        self.fast = bool(fast)
        self.basis_names = tuple(b.name for _, b in pairs)
        self.groups = tuple(b.group for _, b in pairs)
        self.model_side = np.array([b.model_side for _, b in pairs], dtype=bool)
        self._expert_values: np.ndarray | None = None
        self._qps: dict[int, tuple[FastQP | WeightedQP, np.ndarray]] = {}
        self.solves = 0

    @property
    def expert_values(self) -> np.ndarray:
        """``J^e_b(d)``, shape (N, K), computed on first use."""
        if self._expert_values is None:
            space = self.model.space
            self._expert_values = np.array(
                [
                    [
                        family.expert_value(basis, space, demo)
                        if family is not None else basis_expert_value(space, basis, demo)
                        for family, basis in self.pairs
                    ]
                    for demo in self.demos
                ]
            ).reshape(len(self.demos), len(self.pairs))
        return self._expert_values

    @classmethod
    def from_model(cls, model: PhaseSpaceModel, demos: Sequence[Demonstration], fast: bool = True) -> PSMWeightProblem:
        """The problem over ``demos`` with the model's own bases (e.g. a loaded model, no families)."""
        if not model.bases:
            raise ConfigError("the psm has no objectives: train it first")
        return cls(model, [(None, b) for b in model.bases], demos, fast)

    @property
    def n_demonstrations(self) -> int:
        return len(self.demos)

    def leave_one_out_values(self) -> np.ndarray:
        """``J_b(d)`` with the desired value the mean of the *other* demonstrations, shape (N, K).

        Only "expert" desired values change; constant ones are as in :attr:`expert_values`.
        """
        space = self.model.space
        values = np.zeros((len(self.demos), len(self.pairs)))
        for d, demo in enumerate(self.demos):
            others = [o for i, o in enumerate(self.demos) if i != d]
            for k, (family, basis) in enumerate(self.pairs):
                low, high = space.segment_domain(basis.segment, demo=demo)
                nodes, weights = segment_quadrature(low, high)
                if not weights.any():
                    continue
                own = space.expert_values(demo, basis.characteristic, basis.dim, nodes)
                if getattr(family, "desired", None) == "expert" and others:
                    target = np.mean([space.expert_values(o, basis.characteristic, basis.dim, nodes) for o in others], axis=0)
                else:
                    target = space.desired(basis, nodes)
                values[d, k] = float(weights @ (own - target) ** 2)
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
        profile = space.transform.profile(demo, strict=False)
        x_start = np.array([curves.x_range[0]])
        speed = float(np.sqrt(max(curves("kinetic_energy", None, x_start)[0], 0.0)))
        slopes = [float(curves("direction", dim, x_start)[0]) for dim in range(space.n_lateral)]
        velocity = space.transform.from_phase(speed * np.concatenate([[1.0], slopes]))
        return demo.q_smooth[profile.start], velocity, curves.x_range[1]

    def _bound(self, demo_index: int):
        start, velocity, x_goal = self.context(demo_index)
        return self.model.bind(start, velocity, x_goal), start, velocity

    def qp(self, demo_index: int) -> tuple[FastQP | WeightedQP, np.ndarray]:
        """The cached QP of demonstration d and the indices of its model-side bases."""
        if demo_index not in self._qps:
            model = self.model
            bound, start, velocity = self._bound(demo_index)
            terms, index = model.terms(bound)
            grid = model.phase_grid(bound, model.options["positivity_points"])
            structural = model.structural_constraints(bound, start, velocity, None, None, grid)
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
        self.solves += 1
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
            raise ConfigError("weight gradients need the fast QP path (PSMWeightProblem(fast=True))")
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
            rows, targets = [], []
            for dim in dims:
                for segment in range(space.n_segments):
                    low, high = bound.segment_domain(segment)
                    nodes, weights = segment_quadrature(low, high)
                    if not weights.any():
                        continue
                    A, b = bound.model_map(characteristic, dim, nodes)
                    root = np.sqrt(weights)
                    rows.append(root[:, None] * A)
                    targets.append(root * (space.expert_values(demo, characteristic, dim, nodes) - b))
            out.append((characteristic, np.vstack(rows), np.concatenate(targets)))
        return out
