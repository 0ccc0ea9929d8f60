"""Dynamic time warping to the training demonstrations: a baseline evaluator.

The penalty of a demonstration is its multivariate DTW distance
(``dtaidistance.dtw_ndim``: the square root of the summed squared Euclidean
joint-space distances along the optimal warping path) to the training
demonstrations, reduced over them by ``reduce``: ``"nearest"`` (the smallest)
or ``"mean"``. The breakdown holds the 1-D DTW distance of each joint alone,
reduced the same way. With ``normalize`` the positions are z-normalised per
joint by the training demonstrations' mean and standard deviation first, so
joints that move little weigh as much as the main one and the distances are
unitless; otherwise they are in radians.

Notation
--------
T, T_d : samples of the scored and of a training demonstration; n : joints
path : warping path, pairs ``(i, k)`` of sample indices (scored, training)
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np
from dtaidistance import dtw, dtw_ndim

import psmkit
from psmkit.demonstration import Demonstration, check_demonstration_set
from psmkit.errors import ConfigError, ModelFormatError

__all__ = ["DTWEvaluator", "register"]

DATA_VERSION = 1
REDUCTIONS = ("nearest", "mean")
_PARTS = ("beginning", "middle", "end")
#: Standard deviation [rad] under which a joint counts as not moving; normalisation then uses 1.
_MIN_SPREAD = 1e-9


def _path_contributions(
    a: np.ndarray, b: np.ndarray, path: Sequence[tuple[int, int]]
) -> np.ndarray:
    """Squared distances along ``path`` summed per sample of ``a``, shape (len(a),); they add up to DTW^2."""
    pairs = np.asarray(path, dtype=int).reshape(-1, 2)
    squared = np.sum((a[pairs[:, 0]] - b[pairs[:, 1]]) ** 2, axis=1)
    return np.bincount(pairs[:, 0], weights=squared, minlength=len(a)).astype(float)


class DTWEvaluator(psmkit.Evaluator):
    """DTW distance of a demonstration to the training demonstrations.

    Parameters
    ----------
    reduce : {"nearest", "mean"}
        Reduce the distances to the N training demonstrations by their minimum or mean.
    normalize : bool
        z-normalise each joint by the training demonstrations' mean and standard deviation.
        Off by default: it magnifies joints that barely move (and their noise); on the
        synthetic set, AUROC correct vs erroneous fell from 0.88/0.78/0.90/0.90 (raw radians)
        to 0.82/0.68/0.78/0.58 (lateral raise, shoulder press, forward raise, scaption).
    window : int or None
        Sakoe-Chiba band [samples] (>= 1) limiting how far the warping path strays from the
        diagonal; None for no band.
    n_samples : int or None
        Resample every series evenly in time to this many samples (>= 10) before warping,
        making distances independent of the sampling rate; None keeps the recorded samples.

    Scoring ``(penalty, breakdown, curves, feedback)``: ``penalty`` the reduced DTW distance;
    ``breakdown`` per joint (its own 1-D DTW distance to the nearest training demonstration,
    or the mean over all of them with ``reduce="mean"``); ``curves["total"]`` the squared distance each sample
    contributes along the warping path to the nearest training demonstration (summing to
    that distance squared), over the demonstration's normalised time; ``curves[joint]``
    the same for each joint's own 1-D path.
    """

    name: ClassVar[str] = "dtw"

    def __init__(
        self,
        reduce: str = "nearest",
        normalize: bool = False,
        window: int | None = None,
        n_samples: int | None = None,
    ) -> None:
        if reduce not in REDUCTIONS:
            raise ConfigError(
                f"dtw option reduce must be one of {', '.join(REDUCTIONS)}, got {reduce!r}"
            )
        if not isinstance(normalize, bool | np.bool_):
            raise ConfigError(f"dtw option normalize must be true or false, got {normalize!r}")
        for option, value, low in (("window", window, 1), ("n_samples", n_samples, 10)):
            if value is not None and (
                isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low
            ):
                raise ConfigError(
                    f"dtw option {option} must be null or an integer >= {low}, got {value!r}"
                )
        self.reduce = reduce
        self.normalize = bool(normalize)
        self.window = None if window is None else int(window)
        self.n_samples = None if n_samples is None else int(n_samples)
        self.joint_names: tuple[str, ...] = ()
        self.offset_: np.ndarray | None = None
        self.scale_: np.ndarray | None = None
        self.references_: list[np.ndarray] = []

    @property
    def options(self) -> dict[str, Any]:
        """The constructor options, as in the config file."""
        return {
            "reduce": self.reduce,
            "normalize": self.normalize,
            "window": self.window,
            "n_samples": self.n_samples,
        }

    def _series(self, demo: Demonstration) -> np.ndarray:
        q = demo.q
        if self.n_samples is not None:
            t = np.linspace(demo.t[0], demo.t[-1], self.n_samples)
            q = np.column_stack([np.interp(t, demo.t, q[:, j]) for j in range(demo.n_joints)])
        assert self.offset_ is not None and self.scale_ is not None
        return np.ascontiguousarray((q - self.offset_) / self.scale_, dtype=float)

    def _dtw_options(self) -> dict[str, Any]:
        return {} if self.window is None else {"window": self.window}

    def fit(
        self, demos: Sequence[Demonstration], model: psmkit.TrajectoryModel | None = None
    ) -> DTWEvaluator:
        """Keep the (normalised) training demonstrations; ``model`` is not used."""
        self.joint_names = check_demonstration_set(demos)
        stacked = np.vstack([d.q for d in demos])
        n = stacked.shape[1]
        if self.normalize:
            spread = stacked.std(axis=0)
            self.offset_ = stacked.mean(axis=0)
            self.scale_ = np.where(spread > _MIN_SPREAD, spread, 1.0)
        else:
            self.offset_, self.scale_ = np.zeros(n), np.ones(n)
        self.references_ = [self._series(d) for d in demos]
        return self

    def _reduce(self, values: np.ndarray) -> float:
        return float(np.min(values) if self.reduce == "nearest" else np.mean(values))

    def score(self, demo: Demonstration) -> psmkit.Evaluation:
        """Score one demonstration (larger is worse)."""
        if not self.references_:
            raise ConfigError("the dtw evaluator is not fitted yet; call fit(demos) first")
        if demo.joint_names != self.joint_names:
            raise ConfigError(
                f"dtw: demonstration {demo.name!r} has joints {demo.joint_names}, the evaluator "
                f"was fitted on {self.joint_names}"
            )
        series = self._series(demo)
        options = self._dtw_options()
        distances = np.array(
            [dtw_ndim.distance(series, ref, use_c=True, **options) for ref in self.references_]
        )
        nearest = int(np.argmin(distances))
        # per joint: against the nearest demonstration, the one the feedback names (with
        # reduce: mean, against every one); a pass over all N per joint costs N times more
        compared = [self.references_[nearest]] if self.reduce == "nearest" else self.references_
        joint_distances = np.array(
            [
                [dtw.distance(series[:, j].copy(), ref[:, j].copy(), use_c=True, **options) for ref in compared]
                for j in range(series.shape[1])
            ]
        )
        breakdown = {
            name: self._reduce(joint_distances[j]) for j, name in enumerate(self.joint_names)
        }
        phase = np.linspace(0.0, 1.0, len(series))
        time = demo.t[0] + phase * demo.duration
        reference = self.references_[nearest]
        if series.shape[1] == 1:  # dtaidistance's n-dim path hands one column to its 1-D code as 2-D
            path = dtw.warping_path(series[:, 0].copy(), reference[:, 0].copy(), use_c=True, **options)
        else:
            path = dtw_ndim.warping_path(series, reference, use_c=True, **options)
        curves = {
            "total": psmkit.PenaltyCurve(phase, time, _path_contributions(series, reference, path))
        }
        for j, name in enumerate(self.joint_names):
            a, b = series[:, j : j + 1], reference[:, j : j + 1]
            joint_path = dtw.warping_path(a[:, 0].copy(), b[:, 0].copy(), use_c=True, **options)
            curves[name] = psmkit.PenaltyCurve(phase, time, _path_contributions(a, b, joint_path))
        worst = max(self.joint_names, key=lambda name: breakdown[name])
        parts = np.array_split(np.arange(len(series)), len(_PARTS))
        part = int(np.argmax([curves[worst].values[idx].sum() for idx in parts]))
        unit = "training standard deviations" if self.normalize else "rad"
        feedback = [
            f"{worst} differs most from the nearest training demonstration "
            f"(DTW {breakdown[worst]:.3g} in {unit}), mostly in the {_PARTS[part]} of the movement"
        ]
        return psmkit.Evaluation(
            demo.name, demo.label, self._reduce(distances), breakdown, curves, feedback
        )

    def to_data(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Arrays ``offset, scale, reference_<i>``; metadata with options and joint names."""
        if not self.references_:
            raise ConfigError("the dtw evaluator is not fitted yet; nothing to save")
        assert self.offset_ is not None and self.scale_ is not None
        arrays = {"offset": self.offset_, "scale": self.scale_}
        arrays.update({f"reference_{i}": ref for i, ref in enumerate(self.references_)})
        meta = {
            "data_version": DATA_VERSION,
            "options": self.options,
            "joint_names": list(self.joint_names),
            "n_references": len(self.references_),
        }
        return {k: np.array(v, dtype=float) for k, v in arrays.items()}, meta

    @classmethod
    def from_data(
        cls,
        arrays: dict[str, np.ndarray],
        meta: dict[str, Any],
        model: psmkit.TrajectoryModel | None = None,
    ) -> DTWEvaluator:
        """Rebuild a fitted evaluator."""
        if meta.get("data_version") != DATA_VERSION:
            raise ModelFormatError(
                f"dtw: data version {meta.get('data_version')!r} is not supported (reads {DATA_VERSION})"
            )
        count = int(meta.get("n_references", 0))
        needed = {"offset", "scale", *(f"reference_{i}" for i in range(count))}
        if count < 1 or needed - set(arrays):
            raise ModelFormatError(
                f"dtw: saved data lacks arrays {sorted(needed - set(arrays)) or ['reference_0']}"
            )
        evaluator = cls(**meta["options"])
        evaluator.joint_names = tuple(meta["joint_names"])
        evaluator.offset_ = np.asarray(arrays["offset"], dtype=float)
        evaluator.scale_ = np.asarray(arrays["scale"], dtype=float)
        evaluator.references_ = [
            np.ascontiguousarray(arrays[f"reference_{i}"], dtype=float) for i in range(count)
        ]
        return evaluator


def register(registry: psmkit.Registry) -> None:
    """Register the dtw evaluator."""
    registry.add_evaluator(DTWEvaluator)
