"""Exception types of psmkit.

Every error says what was wrong, with which input, and what to do. They all
derive from :class:`PsmkitError`, so a caller can catch the library's errors
apart from programming errors.
"""

from __future__ import annotations

__all__ = [
    "PsmkitError",
    "DemonstrationError",
    "NonFiniteValuesError",
    "NonNumericValuesError",
    "NonIncreasingTimeError",
    "TooFewSamplesError",
    "DimensionMismatchError",
    "LooksLikeDegreesError",
    "LooksLikeMillisecondsError",
    "PhaseMonotonicityError",
    "DatasetError",
    "PluginError",
    "PluginNotFoundError",
    "PluginLoadError",
    "PluginValidationError",
    "ModelFormatError",
    "SolverError",
    "InfeasibleError",
    "ReproductionError",
    "ConfigError",
    "UnsupportedError",
    "UnsafeConfigError",
    "PoseError",
    "PluginLoadWarning",
    "RecordingFormatError",
    "UnreadableFileError",
    "ColumnCountError",
    "NonNumericCellError",
    "MissingColumnError",
    "MissingMarkerError",
    "UnusableEpisodeError",
    "UnfillableGapError",
    "CropError",
]


class PsmkitError(Exception):
    """Base class of every error raised by psmkit."""


class DemonstrationError(PsmkitError, ValueError):
    """A demonstration (or a set of them) is not valid input."""


class NonFiniteValuesError(DemonstrationError):
    """A demonstration holds NaN or infinite values."""


class NonNumericValuesError(DemonstrationError):
    """A demonstration's array holds values that are not real numbers (complex, boolean, text)."""


class NonIncreasingTimeError(DemonstrationError):
    """A demonstration's time stamps do not strictly increase."""


class TooFewSamplesError(DemonstrationError):
    """A demonstration has too few samples to smooth and differentiate."""


class DimensionMismatchError(DemonstrationError):
    """Arrays, joint names or signals of demonstrations do not agree in shape."""


class LooksLikeDegreesError(DemonstrationError):
    """Joint positions exceed what radians can plausibly hold."""


class LooksLikeMillisecondsError(DemonstrationError):
    """Time stamps span or step more than seconds can plausibly hold (milliseconds, frame numbers)."""


class PhaseMonotonicityError(DemonstrationError):
    """The phase variable goes backwards on too many samples of a demonstration."""


class DatasetError(PsmkitError):
    """A dataset could not be read, or held nothing usable."""


class PluginError(PsmkitError):
    """Base class of plugin-system errors."""


class PluginNotFoundError(PluginError, KeyError):
    """A name used in a config or a call is not a registered plugin (a usage error)."""

    def __str__(self) -> str:  # KeyError would otherwise quote the message
        return str(self.args[0]) if self.args else ""


class PluginLoadError(PluginError):
    """A plugin distribution failed to import or register (a defect in the plugin)."""


class PluginValidationError(PluginError, TypeError):
    """A registered implementation breaks its kind's contract."""


class ModelFormatError(PsmkitError):
    """A saved model file is malformed, too new, or needs a plugin that is not installed."""


class SolverError(PsmkitError, RuntimeError):
    """A convex solver failed or returned an unusable solution."""


class InfeasibleError(SolverError):
    """The constraints cannot all hold; the message names the constraint sets involved."""


class ReproductionError(PsmkitError, RuntimeError):
    """A reproduction's rollout did not settle at its goal, or left a limit it was planned within.

    A model raises it instead of returning such a trajectory; the message names
    the joint, the value reached and the limit (or how far from the goal it ended).
    """


class ConfigError(PsmkitError, ValueError):
    """An option or config value is invalid."""


class UnsupportedError(ConfigError):
    """A plugin was asked for a capability it does not offer (a model for a constraint set it
    cannot honour, a learner for a problem method the model does not provide, ...)."""
class UnsafeConfigError(ConfigError):
    """A config would make psmkit or Hydra run a callable (``_target_``, logging factories, ...)."""


class PoseError(PsmkitError, ValueError):
    """A start or goal pose is not a finite joint vector of the model's size within the joint bound."""


class PluginLoadWarning(UserWarning):
    """Issued when a third-party plugin fails to load and is skipped."""


class RecordingFormatError(DatasetError):
    """A recording file cannot be read or does not have the expected layout."""


class UnreadableFileError(RecordingFormatError):
    """A file cannot be opened or decoded (missing, corrupt, not text, wrong archive)."""


class ColumnCountError(RecordingFormatError):
    """A row of a table has a different number of columns than expected."""


class NonNumericCellError(RecordingFormatError):
    """A table cell that should hold a number does not."""


class MissingColumnError(RecordingFormatError):
    """A column or array the loader needs (time, a declared signal) is not in the file."""


class MissingMarkerError(MissingColumnError):
    """A marker the inverse kinematics needs is not in the recording."""


class UnusableEpisodeError(DatasetError):
    """A recording was read but cannot become a demonstration."""


class UnfillableGapError(UnusableEpisodeError):
    """A marker is occluded for longer than gap filling allows."""


class CropError(UnusableEpisodeError):
    """No usable concentric phase: too short, too small a motion, or a single frame."""
