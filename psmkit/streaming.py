"""Streaming feedback: grade a movement while it is under way.

An evaluator that supports it (:meth:`psmkit.Evaluator.stream`; the default
``psm_penalty`` does) gives a :class:`StreamingGrader`. Feed it one sample at a
time, as a sensor delivers them; each :meth:`~StreamingGrader.update` returns a
:class:`StreamState` (the progress so far, the running penalty, the penalty per
group, the instantaneous penalty at this progress, the messages that fired at
this sample), and :meth:`~StreamingGrader.finish` returns the
:class:`~psmkit.Evaluation` the offline grader gives the whole recording::

    grader = psmkit.stream(trained)
    for t, q, signals in psmkit.streaming.samples(demo):   # or a live sensor
        state = grader.update(t, q, signals)
        for m in state.messages:
            print(f"{m.t:.2f} s: {m.text}")
    evaluation = grader.finish()          # == psmkit.evaluate(trained, [demo])[0]

Causality
---------
``update`` uses the samples received so far and nothing else: a state never
changes when later samples change (the tests check it). Smoothing and
differentiation are causal (:class:`CausalSmoother`: the end point of a
least-squares polynomial over the last window), and the progress is an online
estimate (``psm_penalty``: the running maximum of the main angle). What this
costs against the offline grade, and how late each part can be known, is in
docs/evaluation.md ("Streaming"). ``finish`` may look at the whole buffered
recording: it is the offline grade.
"""

from __future__ import annotations

import functools
import math
from abc import ABC, abstractmethod
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from psmkit.demonstration import DEFAULT_SMOOTHING_WINDOW_S, Demonstration
from psmkit.errors import (
    ConfigError,
    DimensionMismatchError,
    NonFiniteValuesError,
    NonIncreasingTimeError,
)

if TYPE_CHECKING:
    from psmkit.api import TrainedModel
    from psmkit.interfaces import Evaluation, Evaluator

__all__ = [
    "StreamMessage",
    "StreamState",
    "StreamingGrader",
    "CausalSmoother",
    "endpoint_coefficients",
    "savgol_rows",
    "stream",
    "samples",
]


@dataclass(frozen=True)
class StreamMessage:
    """A feedback message fired while the movement was under way.

    group : the characteristic group that crossed its threshold.
    text : the sentence, worded as the offline feedback words it.
    t : time [s] of the sample at which it fired.
    progress : the progress estimate at that sample (0 start, 1 the end of the reference's range).
    """

    group: str
    text: str
    t: float
    progress: float


@dataclass
class StreamState:
    """What a streaming grader knows after one sample.

    Attributes
    ----------
    t : float
        Time [s] of the sample.
    index : int
        The sample's index (0 for the first).
    progress : float
        The online progress estimate (0 at the start, 1 at the end of the reference's range).
    penalty : float
        The running total penalty: the groups the offline total sums, over the part of
        the movement seen so far (see the grader for what is counted before the end).
    breakdown : dict of str to float
        The running penalty per group, comparable with :attr:`StreamingGrader.thresholds`;
        a group that is not known yet (one judged only once the movement comes to rest,
        such as ``psm_penalty``'s smoothness) is absent, and left out of ``penalty``.
    instantaneous : dict of str to float
        The instantaneous penalty per group at this progress (the value the offline
        :class:`~psmkit.PenaltyCurve` of the group has there); groups without a curve are absent.
    messages : list of StreamMessage
        The messages that fired at this sample (each message fires once per movement).
    settled : bool
        Whether the movement has come to rest here (the grader may then judge what only the
        end shows, such as the range of motion).
    """

    t: float
    index: int
    progress: float
    penalty: float
    breakdown: dict[str, float] = field(default_factory=dict)
    instantaneous: dict[str, float] = field(default_factory=dict)
    messages: list[StreamMessage] = field(default_factory=list)
    settled: bool = False


class StreamingGrader(ABC):
    """Grades one execution sample by sample (the protocol evaluators' ``stream()`` return).

    This base class buffers the samples and checks them; :meth:`finish` grades the whole
    buffered recording with the evaluator's offline :meth:`~psmkit.Evaluator.score`, so it
    is the offline grade exactly. A subclass implements :meth:`_step`, which sees sample
    ``k`` and the samples before it.

    Parameters
    ----------
    evaluator : Evaluator
        The fitted evaluator that :meth:`finish` grades with.
    joint_names : sequence of str
        The names of the columns of ``q`` (length n).
    name, label, metadata, smoothing_window_s
        The fields of the :class:`~psmkit.Demonstration` that :meth:`finish` builds.
    """

    #: Per-group thresholds a running group penalty is compared with (messages fire above them).
    thresholds: dict[str, float]
    #: The groups the total penalty sums.
    groups: tuple[str, ...]

    def __init__(
        self,
        evaluator: Evaluator,
        joint_names: Sequence[str],
        *,
        name: str = "stream",
        label: str = "unlabelled",
        metadata: Mapping[str, Any] | None = None,
        smoothing_window_s: float = DEFAULT_SMOOTHING_WINDOW_S,
    ) -> None:
        self.evaluator = evaluator
        self.joint_names = tuple(joint_names)
        self.name = name
        self.label = label
        self.metadata = dict(metadata or {})
        self.smoothing_window_s = float(smoothing_window_s)
        self.thresholds = {}
        self.groups = ()
        self._n = 0
        self._t = np.empty(256)
        self._q = np.empty((256, len(self.joint_names)))
        self._signals: dict[str, np.ndarray] | None = None
        self._messages: list[StreamMessage] = []
        self._finished: Evaluation | None = None

    # -- the buffer ---------------------------------------------------------------------
    @property
    def n_samples(self) -> int:
        """Samples received so far."""
        return self._n

    @property
    def messages(self) -> list[StreamMessage]:
        """Every message fired so far, in order."""
        return list(self._messages)

    def _grow(self) -> None:
        capacity = 2 * self._t.size
        self._t = np.resize(self._t, capacity)
        q = np.empty((capacity, self._q.shape[1]))
        q[: self._n] = self._q[: self._n]
        self._q = q
        if self._signals:
            self._signals = {k: np.resize(v, capacity) for k, v in self._signals.items()}

    def update(self, t: float, q: Any, signals: Mapping[str, float] | None = None) -> StreamState:
        """Take one sample and return what is known after it.

        Parameters
        ----------
        t : float
            Time [s]; strictly increasing from sample to sample.
        q : array, shape (n,)
            Joint positions [rad] in the order of :attr:`joint_names`.
        signals : mapping of str to float, optional
            Auxiliary values of this sample (``trunk_tilt``, ``trunk_lean_sagittal``,
            ``trunk_lean_frontal`` [rad], ...); the first sample fixes which are given.

        Raises
        ------
        NonFiniteValuesError, NonIncreasingTimeError, DimensionMismatchError
            For a sample that cannot belong to the recording (it is not kept).
        """
        if self._finished is not None:
            raise ConfigError(f"stream {self.name!r}: update() after finish(); start a new stream for a new movement")
        k = self._n
        t = float(t)
        row = np.asarray(q, dtype=float).reshape(-1)
        if row.shape != (len(self.joint_names),):
            raise DimensionMismatchError(
                f"stream {self.name!r}: sample {k} has q of shape {np.shape(q)}, expected ({len(self.joint_names)},) "
                f"for the joints {list(self.joint_names)}"
            )
        if not (math.isfinite(t) and np.all(np.isfinite(row))):
            raise NonFiniteValuesError(f"stream {self.name!r}: sample {k} holds NaN or infinite values (t = {t!r})")
        if k and not t > self._t[k - 1]:
            raise NonIncreasingTimeError(
                f"stream {self.name!r}: time does not strictly increase at sample {k} "
                f"(t = {t:.6g} s after {self._t[k - 1]:.6g} s)"
            )
        given = dict(signals or {})
        if self._signals is None:
            self._signals = {str(key): np.empty(self._t.size) for key in given}
        elif set(given) != set(self._signals):
            raise DimensionMismatchError(
                f"stream {self.name!r}: sample {k} gives the signals {sorted(given)}, the first sample gave "
                f"{sorted(self._signals)}; every sample needs the same ones"
            )
        for key, value in given.items():
            value = float(value)
            if not math.isfinite(value):
                raise NonFiniteValuesError(f"stream {self.name!r}: signal {key!r} of sample {k} is {value!r}")
            given[key] = value
        if k == self._t.size:
            self._grow()
        self._t[k] = t
        self._q[k] = row
        for key, value in given.items():
            self._signals[key][k] = value
        self._n = k + 1
        state = self._step(k)
        self._messages.extend(state.messages)
        return state

    @abstractmethod
    def _step(self, k: int) -> StreamState:
        """The state after sample ``k`` (already in the buffer: ``self._t[: k + 1]``, ...)."""

    def demonstration(self) -> Demonstration:
        """The samples received so far as a :class:`~psmkit.Demonstration` (validated)."""
        n = self._n
        return Demonstration(
            t=self._t[:n].copy(),
            q=self._q[:n].copy(),
            joint_names=self.joint_names,
            label=self.label,
            signals={k: v[:n].copy() for k, v in (self._signals or {}).items()},
            metadata=self.metadata,
            name=self.name,
            smoothing_window_s=self.smoothing_window_s,
        )

    def finish(self) -> Evaluation:
        """The offline grade of the whole recording: ``evaluator.score`` of :meth:`demonstration`.

        Identical to ``psmkit.evaluate(trained, [the same demonstration])[0]``. Calling it
        again returns the same evaluation; :meth:`update` is refused after it.
        """
        if self._finished is None:
            self._finished = self.evaluator.score(self.demonstration())
        return self._finished


# ------------------------------------------------------------------ causal smoothing


@functools.lru_cache(maxsize=256)
def endpoint_coefficients(n: int, order: int) -> tuple[np.ndarray, np.ndarray]:
    """Weights of a least-squares polynomial over ``n`` uniform samples, evaluated at the newest.

    Returns ``(value, slope)``, each shape (n,), oldest sample first, read-only (they are
    cached): ``value @ y`` is the fit's value at the newest sample, ``slope @ y / dt`` its
    derivative [unit/s]. The order is reduced to ``n - 1`` when there are too few samples.
    """
    if n < 1:
        raise ConfigError(f"a causal fit needs at least one sample, got {n}")
    order = max(0, min(int(order), n - 1))
    offsets = np.arange(-(n - 1), 1, dtype=float)
    pinv = np.linalg.pinv(np.vander(offsets, order + 1, increasing=True))
    value, slope = pinv[0].copy(), (pinv[1].copy() if order >= 1 else np.zeros(n))
    value.setflags(write=False)
    slope.setflags(write=False)
    return value, slope


@functools.lru_cache(maxsize=64)
def savgol_rows(n: int, order: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The offline Savitzky-Golay filter (``scipy.signal.savgol_filter``, ``mode="interp"``) as rows.

    For an odd window of ``n`` samples and ``h = n // 2``: ``centre @ y[c - h : c + h + 1]``
    is the smoothed value of sample c; at the start, ``start @ y[:n]`` are those of the
    first h samples, and at the end ``end @ y[-n:]`` those of the last h (the polynomial
    fitted to the first or last window, evaluated there). Read-only, shapes (h, n),
    (n,), (h, n). A stream knows sample c's value once sample ``c + h`` is in (a lag of
    h samples) and the last h samples' through ``end`` at any moment.
    """
    if n < 1 or n % 2 == 0:
        raise ConfigError(f"the Savitzky-Golay window must be a positive odd number of samples, got {n}")
    order = min(int(order), n - 1)
    h = n // 2
    positions = np.arange(n, dtype=float) - h  # centred: better conditioned
    basis = np.vander(positions, order + 1, increasing=True)
    rows = basis @ np.linalg.pinv(basis)  # the fit's value at each position of the window
    start, centre, end = rows[:h].copy(), rows[h].copy(), rows[n - h :].copy()
    for array in (start, centre, end):
        array.setflags(write=False)
    return start, centre, end


class CausalSmoother:
    """Causal Savitzky-Golay smoothing and differentiation of a uniformly sampled stream.

    The value and the derivative at the newest sample are those of the least-squares
    polynomial of ``order`` over the last ``window_s`` seconds (the window of the
    offline smoothing, :func:`psmkit.smoothing.derivatives`, which is centred). It
    uses no future sample and has no lag for signals that are polynomials of
    ``order`` over the window; its noise gain at the end point is about
    ``(order + 1) / sqrt(n)`` of the raw noise, against ``1 / sqrt(n)`` for the
    centred filter (n samples in the window). The sampling interval is the first
    interval of the stream; the first samples use the ones there are.

    Parameters
    ----------
    window_s : float
        The window [s].
    order : int
        Polynomial order (2 by default: unbiased for a locally quadratic signal).
    """

    def __init__(self, window_s: float = DEFAULT_SMOOTHING_WINDOW_S, order: int = 2) -> None:
        if not window_s > 0:
            raise ConfigError(f"smoothing window must be positive, got {window_s} s")
        self.window_s = float(window_s)
        self.order = int(order)
        self.dt: float | None = None
        self.n_window = 1

    def start(self, dt: float) -> None:
        """Fix the sampling interval [s] (the stream's first interval) and the window's length."""
        self.dt = float(dt)
        self.n_window = max(int(round(self.window_s / self.dt)) | 1, (self.order + 2) | 1)

    def weights(self, available: int) -> tuple[np.ndarray, np.ndarray]:
        """``(value, slope)`` weights over the last ``min(available, n_window)`` samples."""
        return endpoint_coefficients(min(available, self.n_window), self.order)

    def apply(self, history: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Smoothed value and derivative at sample ``k`` of ``history`` (shape (T, ...)), from samples ``<= k``."""
        value, slope = self.weights(k + 1)
        window = history[k + 1 - value.size : k + 1]
        rate = 0.0 if self.dt is None else 1.0 / self.dt
        return value @ window, (slope @ window) * rate


# ------------------------------------------------------------------ the entry points


def stream(
    trained: TrainedModel,
    evaluator: Any = None,
    *,
    training: Sequence[Demonstration] | None = None,
    name: str = "stream",
    label: str = "unlabelled",
    metadata: Mapping[str, Any] | None = None,
    smoothing_window_s: float = DEFAULT_SMOOTHING_WINDOW_S,
) -> StreamingGrader:
    """A streaming grader for one new execution, with the model's evaluator or ``evaluator``.

    Parameters
    ----------
    trained : TrainedModel
        From :func:`psmkit.train` or :func:`psmkit.load_model`.
    evaluator : None, Evaluator, name or mapping
        None: the model's own evaluator (as :func:`psmkit.evaluate`). A fitted
        :class:`~psmkit.Evaluator` instance is used as it is; a name or mapping is built
        and fitted on ``training`` (their ``therapist`` demonstrations, or all).
    training : sequence of Demonstration, optional
        Training demonstrations for an evaluator given by name.
    name, label, metadata, smoothing_window_s
        The fields of the demonstration :meth:`StreamingGrader.finish` grades (give a
        recording's own to get exactly its offline evaluation).

    Raises
    ------
    UnsupportedError
        When the evaluator cannot grade while the movement is under way.
    """
    from psmkit.api import _build, training_set
    from psmkit.interfaces import Evaluator
    from psmkit.registry import load_registry

    options = {"name": name, "label": label, "metadata": metadata, "smoothing_window_s": smoothing_window_s}
    if evaluator is None:
        if trained.evaluator is None:
            raise ConfigError("this model was trained without an evaluator; pass evaluator=...")
        return trained.evaluator.stream(**options)
    if isinstance(evaluator, Evaluator):
        return evaluator.stream(**options)
    if not training:
        raise ConfigError(
            "an evaluator given by name must be fitted first: pass training=<the training demonstrations>, "
            "or a fitted Evaluator instance"
        )
    registry = trained.registry or load_registry()
    built, _ = _build(registry, "evaluator", evaluator)
    reason = built.supports_model(trained.model)
    if reason is not None:
        raise ConfigError(f"evaluator {built.name!r} cannot grade model {trained.model.name!r}: {reason}")
    built.fit(training_set(training), trained.model)
    return built.stream(**options)


def samples(demo: Demonstration) -> Iterator[tuple[float, np.ndarray, dict[str, float]]]:
    """A recording's samples one by one, as :meth:`StreamingGrader.update` takes them:
    ``(t, q, signals)`` with ``q`` shape (n,) and the sample's signal values."""
    names = list(demo.signals)
    for k in range(demo.n_samples):
        yield float(demo.t[k]), demo.q[k], {key: float(demo.signals[key][k]) for key in names}
