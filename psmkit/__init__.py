"""psmkit: learn robot motions from demonstrations and grade new executions.

The Phase Space Model (PSM) with inverse optimal control: the expert's
objective is learned as a weighted sum of quadratic basis objectives, the
controller is optimised against it by quadratic programs, and the same
learned objective scores new demonstrations.

``import psmkit`` needs neither Hydra nor any plugin; plugins load when a
registry is first built (:func:`load_registry`).
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

from psmkit.api import (
    DEFAULTS,
    DemonstrationSet,
    TrainedModel,
    evaluate,
    load_dataset,
    load_model,
    reproduce,
    split_training,
    train,
    training_set,
)
from psmkit.demonstration import Demonstration, Trajectory, check_demonstration_set
from psmkit.errors import *  # noqa: F403
from psmkit.errors import __all__ as _error_names
from psmkit.hookspecs import hookimpl
from psmkit.interfaces import (
    CONSTRAINT_WAYS,
    LEARNING_CAPABILITIES,
    Basis,
    BasisObjective,
    CharacteristicSpace,
    ConstraintSet,
    Controller,
    DatasetSource,
    DroppedItem,
    Evaluation,
    Evaluator,
    LearnedWeights,
    LimitReport,
    LinearConstraints,
    PenaltyCurve,
    TrajectoryModel,
    WeightLearner,
    WeightLearningProblem,
    check_constraint_support,
    check_learner_support,
)
from psmkit.job import run_experiment
from psmkit.registry import Registry, load_registry
from psmkit.streaming import StreamingGrader, StreamMessage, StreamState, stream

try:
    __version__ = version("psmkit")
except PackageNotFoundError:  # running from a source tree without installing
    __version__ = "0+unknown"

__all__ = [
    "__version__",
    "DEFAULTS",
    "DemonstrationSet",
    "TrainedModel",
    "evaluate",
    "load_dataset",
    "load_model",
    "reproduce",
    "train",
    "run_experiment",
    "training_set",
    "split_training",
    "stream",
    "StreamingGrader",
    "StreamState",
    "StreamMessage",
    "Demonstration",
    "Trajectory",
    "check_demonstration_set",
    "hookimpl",
    "Basis",
    "BasisObjective",
    "CharacteristicSpace",
    "ConstraintSet",
    "Controller",
    "DatasetSource",
    "DroppedItem",
    "Evaluation",
    "Evaluator",
    "LearnedWeights",
    "LinearConstraints",
    "PenaltyCurve",
    "TrajectoryModel",
    "WeightLearner",
    "WeightLearningProblem",
    "LimitReport",
    "CONSTRAINT_WAYS",
    "LEARNING_CAPABILITIES",
    "check_constraint_support",
    "check_learner_support",
    "Registry",
    "load_registry",
    *_error_names,
]
