"""Weight-learner plugins: ``uniform`` and ``consistency``.

``uniform``
    Equal weights on bases normalised to the expert's mean value:
    ``w_b = 1 / mean_d J^e_b(d)``, scaled to sum to K.
``consistency``
    Weights from how consistently the therapist executes each basis
    (docs/evaluation.md): the leave-one-out spread of each basis over the
    training demonstrations (each scored against the mean of the others),
    shrunk halfway to its group's mean spread because a few demonstrations
    give noisy spreads; ``w_b = 1 / spread_b``, scaled to sum to K.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from psmkit.errors import ConfigError, DemonstrationError
from psmkit.interfaces import (
    LearnedWeights,
    WeightLearner,
    WeightLearningProblem,
    check_learner_support,
)
from psmkit.objectives import shrunk_spread

__all__ = ["UniformLearner", "ConsistencyLearner", "register"]


def _normalised(values: np.ndarray) -> np.ndarray:
    floor = 1e-9 * max(float(np.max(values)), 1e-300)
    weights = 1.0 / np.maximum(values, floor)
    return weights * (len(weights) / weights.sum())


class UniformLearner(WeightLearner):
    """Equal weights on expert-normalised bases (no optimisation)."""

    name = "uniform"

    def learn(self, problem: WeightLearningProblem) -> LearnedWeights:
        mean = np.asarray(problem.expert_values).mean(axis=0)
        return LearnedWeights(
            _normalised(mean), tuple(problem.basis_names), self.name,
            record=[{"iteration": 0, "mean_expert_value": float(mean.mean())}],
        )


class ConsistencyLearner(WeightLearner):
    """Weights from the therapist's leave-one-out consistency on each basis.

    Parameters
    ----------
    shrinkage : float in [0, 1]
        How far each basis' spread is pulled towards its group's mean spread (0.5 default).
    """

    name = "consistency"
    requires = frozenset({"leave_one_out"})
    min_demonstrations = 2

    def __init__(self, shrinkage: float = 0.5) -> None:
        if not 0.0 <= shrinkage <= 1.0:
            raise ConfigError(f"consistency: shrinkage must lie in [0, 1], got {shrinkage}")
        self.shrinkage = float(shrinkage)

    def learn(self, problem: WeightLearningProblem) -> LearnedWeights:
        check_learner_support(self, problem)
        spread = self.spread(np.asarray(problem.leave_one_out_values()), problem.groups)
        if not np.all(np.isfinite(spread)) or not np.max(spread, initial=0.0) > 0.0:
            # copies of one recording: no spread between repetitions to weigh the bases by
            raise DemonstrationError(
                "consistency: the training demonstrations do not differ from each other in any basis "
                "(the same recording several times?); it weighs each basis by how much repetitions "
                "differ, so train on different repetitions, or use learner=uniform"
            )
        return LearnedWeights(
            _normalised(spread), tuple(problem.basis_names), self.name,
            record=[{"iteration": 0, "median_spread": float(np.median(spread)), "shrinkage": self.shrinkage}],
        )

    def spread(self, values: np.ndarray, groups: tuple[str, ...]) -> np.ndarray:
        """Per-basis spread, shape (K,), from leave-one-out values of shape (N, K)."""
        return shrunk_spread(values, groups, self.shrinkage)


def register(registry: Any) -> None:
    """Register the learners."""
    registry.add_learner(UniformLearner)
    registry.add_learner(ConsistencyLearner)
