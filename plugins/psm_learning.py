"""The PSM's inverse-optimal-control problem over training demonstrations (part of plugin ``psm``).

:class:`PSMWeightProblem` implements :class:`psmkit.WeightLearningProblem`:
the expert values ``J^e`` of every basis on every training demonstration, and
the inner problem (the optimal PSM from a demonstration's own start over its
own phase range, final state free), built once per demonstration and re-solved
as the weights change.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from psmkit.convex import WeightedQP
from psmkit.demonstration import Demonstration
from psmkit.interfaces import Basis, BasisObjective
from psmkit.objectives import segment_quadrature

if TYPE_CHECKING:
    from psmkit_plugins.psm import PhaseSpaceModel

__all__ = ["PSMWeightProblem"]


class PSMWeightProblem:
    """The inverse-optimal-control problem over the training demonstrations.

    For demonstration d the inner problem is the optimal PSM from d's own start
    state over d's own phase range, final state free; its QP is built once and
    re-solved as the weights change.
    """

    def __init__(self, model: PhaseSpaceModel, pairs: Sequence[tuple[BasisObjective, Basis]], demos: Sequence[Demonstration]) -> None:
        self.model = model
        self.pairs = list(pairs)
        self.demos = list(demos)
        space = model.space
        self.basis_names = tuple(b.name for _, b in pairs)
        self.groups = tuple(b.group for _, b in pairs)
        self.model_side = np.array([b.model_side for _, b in pairs])
        self.expert_values = np.array(
            [[family.expert_value(basis, space, demo) for family, basis in pairs] for demo in demos]
        )
        self._qps: dict[int, tuple[WeightedQP, list[int]]] = {}
        self.solves = 0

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
        """Start pose, start velocity and goal phase of demonstration d."""
        demo = self.demos[demo_index]
        curves = self.model.space.curves(demo)
        profile = self.model.space.transform.profile(demo, strict=False)
        return demo.q_smooth[profile.start], demo.qd[profile.start], curves.x_range[1]

    def qp(self, demo_index: int) -> tuple[WeightedQP, list[int]]:
        """The cached QP of demonstration d and the indices of its model-side bases."""
        if demo_index not in self._qps:
            model = self.model
            start, velocity, x_goal = self.context(demo_index)
            bound = model.bind(start, velocity, x_goal)
            terms, index = model.terms(bound)
            grid = model.phase_grid(bound, model.options["positivity_points"])
            structural = model.structural_constraints(bound, start, velocity, None, None, grid)
            self._qps[demo_index] = (
                WeightedQP(terms, [structural], model.space.n_params, model.options["solver"], f"training demonstration {self.demos[demo_index].name!r}"),
                index,
            )
        return self._qps[demo_index]

    def solve_inner(self, weights: np.ndarray, demo_index: int) -> np.ndarray:
        """``J^m(p*_d)`` for every basis (0 for evaluation-only ones), shape (K,)."""
        qp, index = self.qp(demo_index)
        solution = qp.solve(np.asarray(weights, dtype=float)[index])
        self.solves += 1
        values = np.zeros(len(self.basis_names))
        values[index] = solution.basis_values
        return values
