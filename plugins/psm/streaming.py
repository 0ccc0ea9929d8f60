"""``psm_penalty`` while the patient moves: the anatomical grade, sample by sample.

:class:`PSMStreamingGrader` is what ``PSMPenalty.stream()`` (and so
:func:`psmkit.stream`) returns for the default ``progress: anatomical``. Each
``update`` of a moving arm costs the same whatever the length of the recording:
the reference tables were tabulated at fit, each distributed basis keeps its
running integral, and only the segment the progress is in is updated. Once the
movement comes to rest, the smoothness (a spectrum of the recording so far) and
any family without a causal form (graded on the buffer) grow with its length.

Per sample, causally
--------------------
1. **Smoothing, committed half a window late.** The characteristics are read from
   the offline smoothing itself: the centred Savitzky-Golay filter of
   :func:`psmkit.smoothing.derivatives` (``smoothing_window_s``, 0.1 s; order 3)
   gives sample ``c``'s value once sample ``c + h`` is in (``h`` half the
   window: 15 samples at 300 Hz, 5 at 100 Hz, 50 ms either way;
   :func:`psmkit.streaming.savgol_rows`). A committed sample has exactly the
   offline's smoothed pose, so what is integrated is what the offline grade
   integrates; the lag is 50 ms.
2. **The present, without lag.** The end point of a least-squares quadratic over
   the last window (:class:`psmkit.streaming.CausalSmoother`) gives the current
   main angle and its speed: the progress shown (:attr:`psmkit.streaming.StreamState.progress`) and
   the detection of the movement's end.
3. **Angles.** The ISB humerothoracic angles of each pose (scalar formulas of
   :func:`psmkit.anatomy.humerothoracic`, :func:`pose_angles`, unwrapped against
   the previous sample).
4. **Progress.** The running maximum of the main angle's change from the start
   (the mean of the first 3 committed samples, :data:`psmkit.anatomy.START_SAMPLES`)
   over the reference range, never below 0. Offline the progress is the isotonic
   fit of the whole series; the running maximum is its causal counterpart (equal
   for a monotone movement; over a fall-back it holds the peak where the
   isotonic fit pools). For a rotation the sign is that of the larger excursion
   *so far*; when it flips (early, on small excursions) the integrals are
   rebuilt from the buffer.
5. **Distributed families** (trunk lean, plane of elevation, plane drift, elbow
   change and flexion, elevation hold, axial change, rhythm): the characteristic
   of the newly committed sample against the reference table at its progress; the
   integral of the squared deviation over ``[previous progress, progress]`` (exact
   for a deviation linear between samples) is added to the basis of that segment,
   split at a cut point. The plane drift's anchor is known causally: the first
   committed sample whose elevation reaches 45 deg (``PlaneDrift.ANCHOR_ELEVATION``);
   before it the drift is 0, from it on the plane's change from the anchor, its
   deviation weighted by ``plane_weight(elevation)`` as the plane of elevation's.
   The rhythm (the fraction of the duration spent before each
   progress) needs the whole duration, unknown while moving: it is judged with
   the duration at which the reference would be where the movement is
   (``T = elapsed / r_ref(progress)``), keeping three running integrals per segment
   so that the past is rescaled in O(1).
6. **Scalars.** The start angles once the first 3 samples are committed; the lean
   peak from the raw signals (no lag; its running maximum, a lower bound of the
   final one); the tempo as a lower bound (counted once longer than the reference's);
   the range of motion and the smoothness only at the end (below).

The movement's end
------------------
A shortfall of range, and the smoothness of the whole movement, can only be
known once the movement stops. Past
``settle_progress`` (0.1) of the progress, a movement whose present speed (the
main angle's, from the end-point fit) is under twice ``settle_fraction`` (0.1)
of its running peak is **coming to rest**: the running penalty is then the grade
it would get if it ended at this sample, as the offline grade ends it (the range
of motion judged, its largest change including the uncommitted samples as the
offline smoothing's end fit has them; the smoothness judged: ``spectral_arc_length``
of the main angle's speed, ``numpy.gradient`` over the time, of the committed
samples and those uncommitted ones, the function and smoothing of
``Smoothness.value``; every distributed characteristic resting at
its last value up to the end of the reference's range; the rhythm with the
elapsed time as the duration, the uncommitted samples at their end-fit progress;
the tempo with the elapsed time), so that it converges to the offline grade as the
movement stops. Before that the smoothness is unknown: NaN, left out of the
running total (its group is absent from the breakdown). Under ``settle_fraction`` itself it is **settled**
(:attr:`psmkit.streaming.StreamState.settled`; it moves again above twice that),
and only then may a group that depends on the end (the range) fire a message.
For a minimum-jerk movement 10 % of the peak speed comes at 91 % of its time,
with 99.4 % of its range done. A pause that comes to rest cannot be told from
the end while it lasts: it is graded as one (the range message fires there),
and as moving again when the movement resumes.

Running penalties, thresholds and messages
------------------------------------------
The running penalty of a group is the offline formula over what is known: the
integrals over the part of the path committed so far (each is a lower bound of
the final one while moving), the scalars known so far, each undecided basis
counted as 0. A group in ``feedback_groups`` fires a message when its running
penalty exceeds the offline threshold, once per movement and at most
``max_messages`` in all, worded by the family as offline (the worst basis so
far, the part of the movement from the instantaneous penalty so far).

Lag: a distributed group's penalty and the instantaneous penalties
(:attr:`psmkit.streaming.StreamState.instantaneous`, at the last committed sample's progress) lag
by half the smoothing window (50 ms) plus their own build-up (a message fires
when the deviation so far is large enough); the lean peak has none; the range
waits for the movement to slow to ``settle_fraction`` of its peak speed.

Families without a causal form
------------------------------
The families above (:data:`DISTRIBUTED_FAMILIES`, :data:`SCALAR_FAMILIES`) have
an explicit causal form. Any other family fitted into the evaluator (a new
built-in or a third-party objective) does not make the stream unsupported: its
bases are unknown while the movement is under way (NaN, left out of the running
total and the instantaneous penalties) and are graded only when the movement
comes to rest, by the family's own offline methods (``values`` / ``value`` and
``deviation``, through the evaluator's basis integrals) on the recording so far,
as ``score`` would grade it if it ended at this sample; its message fires once
settled, worded as offline. At the last sample this is the offline value exactly;
the price is a grade of the whole buffer (O(length)) at each sample at rest.

Supported: ``progress: anatomical``. The PSM's phase (``progress: phase``) needs
the PSM's expert-curve fit of the whole recording and is refused.
"""

from __future__ import annotations

import bisect
import math
import types
import warnings
from typing import Any

import numpy as np

from psmkit.anatomy import START_SAMPLES
from psmkit.demonstration import MIN_SAMPLES
from psmkit.errors import ConfigError, UnsupportedError
from psmkit.feedback import Finding, flagged_interval, message
from psmkit.streaming import (
    CausalSmoother,
    StreamingGrader,
    StreamMessage,
    StreamState,
    savgol_rows,
)
from psmkit_plugins.anatomy import spectral_arc_length

__all__ = ["PSMStreamingGrader", "pose_angles", "DISTRIBUTED_FAMILIES", "SCALAR_FAMILIES"]

#: Distributed families with a causal per-sample form, and what they read (any other family is
#: graded at the end from the recording so far, with its own offline methods).
DISTRIBUTED_FAMILIES: dict[str, str] = {
    "trunk_lean": "the signal's change from the start",
    "plane_of_elevation": "the plane of elevation, weighted by plane_weight(elevation)",
    "plane_drift": "the plane's change from the first committed sample at 45 deg elevation (0 before it), "
                   "weighted by plane_weight(elevation)",
    "elbow_change": "the elbow angle's change from the start",
    "elevation_hold": "the elevation",
    "axial_change": "the axial rotation's change from the start",
    "elbow_flexion": "the elbow angle",
    "rhythm": "the elapsed fraction of the duration",
}
#: Scalar families with a causal form, and when they are known.
SCALAR_FAMILIES: dict[str, str] = {
    "anatomical_range": "once the movement has settled",
    "lean_peak": "always (the running maximum, a lower bound)",
    "tempo": "a lower bound while moving, both ways once settled",
    "start_angles": "after the first START_SAMPLES samples",
    "smoothness": "once the movement has settled (SPARC of the committed samples), unknown before",
}

_ELEVATION, _PLANE, _AXIAL, _ELBOW = range(4)
_ANGLE_OF = {"elevation_hold": (_ELEVATION, False), "plane_of_elevation": (_PLANE, False),
             "elbow_change": (_ELBOW, True), "axial_change": (_AXIAL, True), "elbow_flexion": (_ELBOW, False)}
_SIN_FULL = math.sin(math.pi / 4)  # psmkit.anatomy.plane_weight's full_at
_TWO_PI = 2.0 * math.pi
_LEAN = ("trunk_lean_sagittal", "trunk_lean_frontal")
#: The families whose deviation is weighted by plane_weight(elevation).
_PLANE_WEIGHTED = ("plane_of_elevation", "plane_drift")
#: PlaneDrift.ANCHOR_ELEVATION, for a family instance without the attribute.
_DRIFT_ANCHOR = math.radians(45.0)
#: Smallest reference rhythm at which the duration is estimated (earlier the rhythm counts 0).
_RHYTHM_FLOOR = 0.1


def pose_angles(q1: float, q2: float, q3: float, q4: float) -> tuple[float, float, float, float]:
    """The humerothoracic angles of one pose: ``(elevation, plane, axial, elbow)`` [rad].

    The formulas of :func:`psmkit.anatomy.humerothoracic` for one sample in plain floats
    (a few microseconds instead of numpy's per-call overhead); ``plane`` and ``axial`` are
    wrapped to ``(-pi, pi]`` (unwrap them along the stream).
    """
    c1, s1, c2, s2 = math.cos(q1), math.sin(q1), math.cos(q2), math.sin(q2)
    d0, d1, d2 = s2, s1 * c2, -c1 * c2
    e0, e1, e2 = c2, -s1 * s2, c1 * s2
    n0, n1, n2 = d1 * e2 - d2 * e1, d2 * e0 - d0 * e2, d0 * e1 - d1 * e0
    c3, s3, c4, s4 = math.cos(q3), math.sin(q3), math.cos(q4), math.sin(q4)
    r0, r1, r2 = c3 * e0 + s3 * n0, c3 * e1 + s3 * n1, c3 * e2 + s3 * n2
    w0, w1, w2 = c4 * d0 + s4 * r0, c4 * d1 + s4 * r1, c4 * d2 + s4 * r2
    elevation = math.acos(min(1.0, max(-1.0, -d2)))
    plane = math.atan2(d0, d1)
    # the neutral forward axis carried by the minimal swing from hanging (0, 0, -1) to d
    k = d0 / max(1.0 - d2, 1e-9)
    f0, f1, f2 = 1.0 - k * d0, -k * d1, -k * (d2 - 1.0)
    m0, m1, m2 = d1 * f2 - d2 * f1, d2 * f0 - d0 * f2, d0 * f1 - d1 * f0
    along = w0 * d0 + w1 * d1 + w2 * d2
    a0, a1, a2 = w0 - along * d0, w1 - along * d1, w2 - along * d2
    axial = math.atan2(a0 * m0 + a1 * m1 + a2 * m2, a0 * f0 + a1 * f1 + a2 * f2)
    elbow = math.acos(min(1.0, max(-1.0, along)))
    return elevation, plane, axial, elbow


def _unwrapped(value: float, previous: float) -> float:
    """``value`` shifted by a multiple of 2 pi to lie within pi of ``previous`` (as numpy.unwrap)."""
    step = value - previous
    if -math.pi <= step <= math.pi:
        return value
    return value - _TWO_PI * math.floor((step + math.pi) / _TWO_PI)


class _Table:
    """A reference table ``d(x)`` on a uniform grid, with its running integrals of ``d`` and ``d^2``."""

    def __init__(self, grid: np.ndarray, values: np.ndarray) -> None:
        self.x0 = float(grid[0])
        self.h = float(grid[1] - grid[0])
        self.inv = 1.0 / self.h
        self.last = grid.size - 2
        self.v = [float(v) for v in values]
        d0, d1 = values[:-1], values[1:]
        self.c1 = [0.0, *np.cumsum(self.h * (d0 + d1) / 2.0).tolist()]
        self.c2 = [0.0, *np.cumsum(self.h * (d0 * d0 + d0 * d1 + d1 * d1) / 3.0).tolist()]

    def at(self, x: float) -> float:
        """``numpy.interp(x, grid, values)``."""
        u = (x - self.x0) * self.inv
        i = int(u) if u > 0.0 else 0
        if i > self.last:
            return self.v[-1]
        f = u - i if u > 0.0 else 0.0
        if f > 1.0:
            f = 1.0
        return self.v[i] + f * (self.v[i + 1] - self.v[i])

    def moments(self, x: float) -> tuple[float, float]:
        """``(integral of d, integral of d^2)`` from the grid's start to ``x``."""
        u = (x - self.x0) * self.inv
        i = min(max(int(u), 0), self.last)
        a = self.v[i]
        b = self.at(x)
        span = x - (self.x0 + i * self.h)
        return self.c1[i] + span * (a + b) / 2.0, self.c2[i] + span * (a * a + a * b + b * b) / 3.0


class PSMStreamingGrader(StreamingGrader):
    """Streaming grade of a fitted anatomical ``psm_penalty`` (see the module docstring).

    Parameters
    ----------
    evaluator : PSMPenalty
        Fitted, with ``progress: anatomical``.
    settle_fraction : float
        The movement counts as settled below this fraction of its peak speed (0.1).
    settle_progress : float
        ... once its progress has passed this (0.1): the rest before it starts is not an end.
    **fields
        ``name``, ``label``, ``metadata``, ``smoothing_window_s``: the recording's fields
        (see :class:`psmkit.streaming.StreamingGrader`); the window is also the smoothing's.
    """

    def __init__(
        self,
        evaluator: Any,
        *,
        settle_fraction: float = 0.1,
        settle_progress: float = 0.1,
        **fields: Any,
    ) -> None:
        if not evaluator.anatomical:
            raise UnsupportedError(
                "psm_penalty with progress: phase cannot grade while the movement is under way: the PSM's "
                "phase and characteristics come from a fit of the whole recording; stream with progress: anatomical"
            )
        if not 0.0 < settle_fraction < 0.5:
            raise ConfigError(f"psm_penalty stream: settle_fraction must lie in (0, 0.5), got {settle_fraction}")
        super().__init__(evaluator, evaluator.joint_names, **fields)
        self.settle_fraction = float(settle_fraction)
        self.settle_progress = float(settle_progress)
        options = evaluator.options
        space = evaluator.space
        families = evaluator.families
        self._motion = space.motion
        self._main_angle = _ELEVATION if self._motion == "elevation" else _AXIAL
        self._reference_range = float(space.reference_range)
        self._cuts = [float(c) for c in space.cut_points]
        self._n_segments = len(self._cuts) - 1
        self._widths = [b - a for a, b in zip(self._cuts[:-1], self._cuts[1:])]
        self._aggregation = options["aggregation"]
        self.groups = tuple(options["groups"])
        self.thresholds = dict(evaluator.thresholds)
        self._feedback_groups = set(options["feedback_groups"])
        self._max_messages = int(options["max_messages"])
        # distributed characteristics (keys)
        self._key_kind: list[tuple[str, Any, bool]] = []  # (kind, what, change)
        self._tables: list[_Table] = []
        #: families without a causal form: graded at the end, from the recording so far (_late_z)
        self._late_sources: set[int] = set()
        self._anchor_elevation = _DRIFT_ANCHOR
        for key, (source, characteristic, _dim) in enumerate(evaluator.keys):
            if source < 0:
                raise UnsupportedError(
                    f"psm_penalty stream: the model's characteristic {characteristic!r} has no causal "
                    "per-sample form (it is read along the PSM's phase)"
                )
            family = families[source]
            if family.name not in DISTRIBUTED_FAMILIES:
                self._late_sources.add(source)
                self._key_kind.append(("late", None, False))
            elif family.name == "trunk_lean":
                self._key_kind.append(("signal", characteristic, True))
            elif family.name == "rhythm":
                self._key_kind.append(("rhythm", None, False))
            elif family.name == "plane_drift":
                self._anchor_elevation = float(getattr(family, "ANCHOR_ELEVATION", _DRIFT_ANCHOR))
                self._key_kind.append(("drift", None, False))
            else:
                angle, change = _ANGLE_OF[family.name]
                self._key_kind.append(("angle", angle, change))
            self._tables.append(_Table(evaluator.grid, evaluator.tables[key]))
        self._key_source = [source for source, _, _ in evaluator.keys]
        self._weighted = [families[s].name in _PLANE_WEIGHTED for s in self._key_source]
        self._any_weighted = any(self._weighted)
        self._rhythm_key = next((j for j, (kind, _, _) in enumerate(self._key_kind) if kind == "rhythm"), None)
        # bases
        entries = evaluator.entries
        self._entries = entries
        self._scale = [float(s) for s in evaluator.scale]
        self._group_names = list(evaluator.group_names)
        self._members = [[i for i, e in enumerate(entries) if e.group == g] for g in self._group_names]
        self._base_index: dict[tuple[int, int], int] = {}
        self._scalars: list[tuple[int, str, Any, float]] = []  # (entry, kind, family, desired)
        scalar_entries = [e for e in entries if e.key < 0]
        for i, entry in enumerate(entries):
            if entry.key >= 0:
                self._base_index[(entry.key, entry.segment)] = i
                continue
            family = families[entry.source]
            if family.name not in SCALAR_FAMILIES:
                self._late_sources.add(entry.source)
                continue
            desired = float(evaluator.scalar_means[scalar_entries.index(entry)])
            self._scalars.append((i, family.name, family, desired))
        self._scalar_basis = {i: evaluator._entry_basis(entries[i]) for i, *_ in self._scalars}
        self._late_entries = [i for i, e in enumerate(entries) if e.source in self._late_sources]
        #: entries unknown while moving (NaN, left out of the running total): the late families, the smoothness
        self._unknown_moving = set(self._late_entries) | {i for i, kind, _, _ in self._scalars if kind == "smoothness"}
        self._distributed_count = [sum(1 for i in m if entries[i].key >= 0) for m in self._members]
        self._causal_count = [sum(1 for i in m if entries[i].key >= 0 and entries[i].source not in self._late_sources)
                              for m in self._members]
        self._group_keys = [sorted({entries[i].key for i in m if entries[i].key >= 0}) for m in self._members]
        self._smoother = CausalSmoother(self.smoothing_window_s, order=2)
        self._capacity = 0
        self._skip: set[int] = set()
        self._key_skip = [False] * len(self._key_kind)
        self._key_off = [kind == "late" for kind, _, _ in self._key_kind]  # skipped, or graded only at the end
        self._direction = False
        self._committed = 0  # samples whose offline smoothing is final
        self._window = 0  # the offline smoothing window [samples], known from the second sample
        self._start: list[float] | None = None
        self._signal_start: dict[str, float] | None = None
        self._sign = 1.0
        self._anchor: int | None = None  # plane_drift: the first committed sample at its anchor elevation
        self._excursion = [0.0, 0.0]
        self._sparc: tuple[int, float] | None = None  # (sample, smoothness) last computed
        self._tail_at: tuple[int, list[float]] | None = None  # (sample, main angle of the uncommitted samples)
        self._recording: tuple[int, Any, tuple[float, float]] | None = None  # (k, demonstration, domain)
        self._lean_max = 0.0
        self._peak_speed = 0.0
        self._settled = False
        self._x_now = 0.0
        self._reset()

    # -- state ----------------------------------------------------------------------------
    def _reset(self) -> None:
        """Forget what was integrated along the progress (kept: the buffered samples and angles)."""
        K, S = len(self._key_kind), self._n_segments
        self._x = 0.0
        self._max_change = 0.0
        self._acc = [[0.0] * S for _ in range(K)]
        self._rhythm_acc = [[0.0, 0.0, 0.0] for _ in range(S)]
        self._worst = [[(-1.0, 0.0, 0.0)] * S for _ in range(K)]
        self._prev: list[tuple[float, float, float]] | None = None  # per key (deviation, value, desired)
        self._prev_tau = 0.0
        self._prev_r = 0.0
        self._dirty: set[int] = set(range(S))
        self._z = [math.nan if e.source in self._skip or i in self._unknown_moving else 0.0
                   for i, e in enumerate(self._entries)]

    def _ensure(self, n: int) -> None:
        if n <= self._capacity:
            return
        capacity = max(256, 2 * self._capacity, n)
        angles = np.zeros((capacity, 4))
        main_now, speed, x = np.zeros(capacity), np.zeros(capacity), np.zeros(capacity)
        density = np.zeros((capacity, len(self._group_names)))
        if self._capacity:
            angles[: self._capacity] = self._angles
            main_now[: self._capacity] = self._main_now
            speed[: self._capacity] = self._speed
            x[: self._capacity] = self._x_history
            density[: self._capacity] = self._density
        self._angles, self._main_now, self._speed, self._x_history, self._density = angles, main_now, speed, x, density
        self._capacity = capacity

    def _first(self) -> None:
        """Which families the stream's signals allow (fixed by the first sample)."""
        demo = types.SimpleNamespace(signals=dict.fromkeys(self._signals or {}))
        families = self.evaluator.families
        self._skip = set()
        for source in sorted({e.source for e in self._entries}):
            lacking = families[source].missing_signals(demo)
            if lacking:
                self._skip.add(source)
                warnings.warn(
                    f"psm_penalty stream {self.name!r}: the stream lacks the signal(s) {lacking}; the "
                    f"{families[source].name!r} bases are left out of its penalty",
                    stacklevel=4,
                )
        self._key_skip = [s in self._skip for s in self._key_source]
        self._key_off = [s in self._skip or s in self._late_sources for s in self._key_source]
        self._direction = all(s in (self._signals or {}) for s in _LEAN)
        self._reset()

    # -- one sample -----------------------------------------------------------------------
    def _step(self, k: int) -> StreamState:
        if k == 0:
            self._first()
        elif k == 1:
            dt = float(self._t[1] - self._t[0])
            self._smoother.start(dt)
            # the offline window (psmkit.smoothing.derivatives, polyorder 3)
            self._window = max(int(round(self.smoothing_window_s / dt)) | 1, 5)
        self._ensure(k + 1)
        t = float(self._t[k])
        tau = t - float(self._t[0])
        # the present, without lag: the end point of a quadratic over the last window
        value, slope = self._smoother.weights(k + 1)
        q_now = (value @ self._q[k + 1 - value.size : k + 1]).tolist()
        self._main_now[k] = self._main_of(q_now, k)
        dt = self._smoother.dt
        full = dt is not None and value.size == self._smoother.n_window  # fewer samples: too noisy a slope
        self._speed[k] = float(slope @ self._main_now[k + 1 - value.size : k + 1]) / dt if full else 0.0
        if k >= START_SAMPLES - 1 and self._signal_start is None:
            self._signal_start = {s: float(np.mean(v[:START_SAMPLES])) for s, v in (self._signals or {}).items()}
        # the offline smoothing of the samples whose window is complete
        n = self._window
        if n and k == n - 1:
            start, centre, _ = savgol_rows(n, 3)
            poses = np.vstack([start @ self._q[:n], centre @ self._q[:n]])
            for c, pose in enumerate(poses.tolist()):
                self._commit(c, pose)
        elif n and k >= n:
            _, centre, _ = savgol_rows(n, 3)
            self._commit(k - n // 2, (centre @ self._q[k + 1 - n : k + 1]).tolist())
        # has the movement come to rest here?
        if self._start is not None:
            change = self._sign * (float(self._main_now[k]) - self._start[self._main_angle])
            self._x_now = max(self._x_now, self._x, change / self._reference_range)
        speed = self._sign * float(self._speed[k])
        self._peak_speed = max(self._peak_speed, speed)
        slow = speed < 2.0 * self.settle_fraction * self._peak_speed
        past = self._committed > 0 and self._x_now >= self.settle_progress
        if self._settled:
            self._settled = slow
        else:
            self._settled = past and speed < self.settle_fraction * self._peak_speed
        ending = self._settled or (past and slow)  # coming to rest: graded as ending here
        self._lean(k)
        if not self._committed or self._start is None:
            penalty, breakdown = self._aggregate(self._z)
            return StreamState(t, k, self._x_now, penalty, breakdown, {}, [], self._settled)
        self._bases(k, tau)
        penalty, breakdown = self._aggregate(self._z)
        z = self._z
        if ending:
            z = self._ended(k, tau)
            penalty, ended = self._aggregate(z)
            messages = self._fire(k, t, ended if self._settled else breakdown, z if self._settled else self._z)
            breakdown = ended
        else:
            messages = self._fire(k, t, breakdown, z)
        c = self._committed - 1
        shown = {g: float(self._density[c, i]) for i, g in enumerate(self._group_names) if self._causal_count[i]}
        return StreamState(t, k, self._x_now, penalty, breakdown, shown, messages, self._settled)

    def _main_of(self, pose: list[float], k: int) -> float:
        """The main angle of a pose (unwrapped against the present estimate of sample k - 1)."""
        if self._main_angle == _ELEVATION:
            return math.acos(min(1.0, max(-1.0, math.cos(pose[0]) * math.cos(pose[1]))))
        axial = pose_angles(*pose)[_AXIAL]
        return _unwrapped(axial, float(self._main_now[k - 1])) if k else axial

    def _commit(self, c: int, pose: list[float]) -> None:
        """Sample c's offline-smoothed pose is known: its angles, progress and integrals."""
        elevation, plane, axial, elbow = pose_angles(*pose)
        if c:
            plane = _unwrapped(plane, float(self._angles[c - 1, _PLANE]))
            axial = _unwrapped(axial, float(self._angles[c - 1, _AXIAL]))
        self._angles[c] = (elevation, plane, axial, elbow)
        self._committed = c + 1
        if self._anchor is None and elevation >= self._anchor_elevation:
            self._anchor = c
        if c < START_SAMPLES - 1:
            return
        if c == START_SAMPLES - 1:
            self._start = self._angles[:START_SAMPLES].mean(axis=0).tolist()
        if self._motion == "rotation":
            change = float(self._angles[c, _AXIAL]) - self._start[_AXIAL]
            up, down = max(self._excursion[0], change), max(self._excursion[1], -change)
            self._excursion = [up, down]
            sign = 1.0 if up >= down else -1.0
            if sign != self._sign:  # the larger excursion so far changed side: integrate again
                self._sign = sign
                self._reset()
                for j in range(START_SAMPLES - 1, c):
                    self._advance(j)
        self._advance(c)

    def _values(self, c: int, angles: list[float]) -> list[float]:
        values = []
        for j, (kind, what, change) in enumerate(self._key_kind):
            if self._key_off[j] or kind == "rhythm":
                values.append(0.0)  # (the rhythm is handled on its own)
            elif kind == "angle":
                values.append(angles[what] - (self._start[what] if change else 0.0))
            elif kind == "drift":
                anchor = self._anchor
                values.append(0.0 if anchor is None or c < anchor else angles[_PLANE] - float(self._angles[anchor, _PLANE]))
            else:
                values.append(float(self._signals[what][c]) - self._signal_start[what])
        return values

    def _segment(self, x: float) -> int:
        return min(max(bisect.bisect_right(self._cuts, x) - 1, 0), self._n_segments - 1)

    def _advance(self, c: int) -> None:
        """Integrate committed sample c along the progress."""
        angles = self._angles[c].tolist()
        change = self._sign * (angles[self._main_angle] - self._start[self._main_angle])
        if change > self._max_change:
            self._max_change = change
        x0 = self._x
        x1 = max(x0, change / self._reference_range, 0.0)
        self._x = x1
        values = self._values(c, angles)
        self._weight = 1.0
        if self._any_weighted:
            self._weight = min(1.0, math.sin(min(max(angles[_ELEVATION], 0.0), math.pi)) / _SIN_FULL)
        current = []
        segment = self._segment(x1)
        dirty = self._dirty
        dirty.add(segment)
        for j, table in enumerate(self._tables):
            if j == self._rhythm_key or self._key_off[j]:
                current.append((0.0, 0.0, 0.0))
                continue
            desired = table.at(x1)
            own = values[j]
            deviation = (own - desired) * self._weight if self._weighted[j] else own - desired
            current.append((deviation, own, desired))
            if self._prev is not None and x1 > x0:
                self._integrate(j, x0, x1, self._prev[j][0], deviation, dirty)
            worst = self._worst[j][segment]
            if abs(deviation) > worst[0]:
                self._worst[j][segment] = (abs(deviation), own, desired)
        rhythm = self._rhythm_step(x0, x1, float(self._t[c] - self._t[0]), dirty)
        self._prev = current
        self._x_history[c] = x1
        for g, value in enumerate(self._instantaneous(segment, current, rhythm)):
            self._density[c, g] = value

    def _integrate(self, j: int, x0: float, x1: float, d0: float, d1: float, dirty: set[int]) -> None:
        """Add ``integral of dev^2`` over ``[x0, x1]`` (dev linear from d0 to d1) to key j's segments."""
        s0, s1 = self._segment(x0), self._segment(x1)
        acc = self._acc[j]
        if s0 == s1:
            acc[s0] += (x1 - x0) * (d0 * d0 + d0 * d1 + d1 * d1) / 3.0
            return
        a, da = x0, d0
        for s in range(s0, s1 + 1):
            if s < s1:
                b = self._cuts[s + 1]
                db = d0 + (d1 - d0) * (b - x0) / (x1 - x0)
            else:
                b, db = x1, d1
            acc[s] += (b - a) * (da * da + da * db + db * db) / 3.0
            dirty.add(s)
            a, da = b, db

    def _rhythm_step(self, x0: float, x1: float, tau: float, dirty: set[int]) -> float | None:
        """Add the rhythm's three integrals over ``[x0, x1]``; its deviation at x1 (None without one)."""
        j = self._rhythm_key
        if j is None or self._key_skip[j]:
            return None
        r1 = self._tables[j].at(x1)
        if self._prev is not None and x1 > x0:
            self._rhythm_piece(self._rhythm_acc, x0, x1, self._prev_tau, tau, self._prev_r, r1, dirty)
        self._prev_tau, self._prev_r = tau, r1
        duration = self._duration(x1, tau)
        if not duration:
            return 0.0
        own = tau / duration
        worst = self._worst[j][self._segment(x1)]
        if abs(own - r1) > worst[0]:
            self._worst[j][self._segment(x1)] = (abs(own - r1), own, r1)
        return own - r1

    def _rhythm_piece(self, accs: list[list[float]], x0: float, x1: float, t0: float, t1: float, r0: float, r1: float,
                      dirty: set[int]) -> None:
        """Add the integrals of ``tau^2``, ``tau r`` and ``r^2`` over ``[x0, x1]`` (tau, r linear from
        (t0, r0) to (t1, r1)) to ``accs``, per segment."""
        s0, s1 = self._segment(x0), self._segment(x1)
        a, ta, ra = x0, t0, r0
        for s in range(s0, s1 + 1):
            if s < s1:
                b = self._cuts[s + 1]
                f = (b - x0) / (x1 - x0)
                tb, rb = t0 + (t1 - t0) * f, r0 + (r1 - r0) * f
            else:
                b, tb, rb = x1, t1, r1
            h = b - a
            acc = accs[s]
            acc[0] += h * (ta * ta + ta * tb + tb * tb) / 3.0
            acc[1] += h * (2.0 * ta * ra + ta * rb + tb * ra + 2.0 * tb * rb) / 6.0
            acc[2] += h * (ra * ra + ra * rb + rb * rb) / 3.0
            dirty.add(s)
            a, ta, ra = b, tb, rb

    def _duration(self, x: float, tau_committed: float) -> float | None:
        """The duration the rhythm is judged with while moving: the duration at which the reference
        would be where the movement is; None while that is unknown."""
        r = self._tables[self._rhythm_key].at(x)
        if r >= _RHYTHM_FLOOR and x >= self.settle_progress and tau_committed > 0:
            return tau_committed / r
        return None

    # -- the running penalty --------------------------------------------------------------
    def _bases(self, k: int, tau: float) -> None:
        """Every basis's ``z`` while moving: the integrals so far, the scalars known so far."""
        for j in range(len(self._tables)):
            if self._key_off[j] or j == self._rhythm_key:
                continue
            for s in self._dirty:
                index = self._base_index[(j, s)]
                self._z[index] = self._scale[index] * self._acc[j][s] / self._widths[s]
        self._dirty = set()
        j = self._rhythm_key
        if j is not None and not self._key_skip[j]:
            c = self._committed - 1
            self._rhythm_z(self._z, self._duration(self._x, float(self._t[c] - self._t[0])), None)
        for index, kind, family, desired in self._scalars:
            if index in self._unknown_moving or math.isnan(self._z[index]):
                continue  # unknown until the end, or left out (missing signals)
            own = self._scalar_value(k, kind, self._entries[index], tau, False)
            if own is None:
                self._z[index] = 0.0
                continue
            deviation = family.deviation(self._scalar_basis[index], self.evaluator.space, None, None, own, desired)
            if kind == "tempo" and deviation < 0:
                deviation = 0.0  # shorter so far is not yet shorter
            self._z[index] = self._scale[index] * deviation * deviation

    def _rhythm_z(self, z: list[float], duration: float | None, ended: int | None) -> None:
        """The rhythm's ``z`` judged with ``duration``; ``ended``: the sample the recording would end at
        (the uncommitted samples then go in at their end-fit progress, the rest held at its last value)."""
        j = self._rhythm_key
        accs, x = self._rhythm_acc, self._x
        if ended is not None and duration and self._prev is not None:
            accs = [list(acc) for acc in accs]
            start, c, t0 = self._start[self._main_angle], self._committed, float(self._t[0])
            tau0, r0 = self._prev_tau, self._prev_r
            for i, main in enumerate(self._tail(ended)):
                x1 = max(x, self._sign * (main - start) / self._reference_range)
                tau1 = float(self._t[c + i]) - t0
                r1 = self._tables[j].at(x1)
                if x1 > x:
                    self._rhythm_piece(accs, x, x1, tau0, tau1, r0, r1, set())
                x, tau0, r0 = x1, tau1, r1
        segment = self._segment(x)
        for s in range(self._n_segments):
            index = self._base_index[(j, s)]
            if not duration:
                z[index] = 0.0
                continue
            A, B, C = accs[s]
            integral = max(A / (duration * duration) - 2.0 * B / duration + C, 0.0)
            if ended is not None and s >= segment:
                integral += self._extension(j, s, x, 1.0, 1.0)
            z[index] = self._scale[index] * integral / self._widths[s]

    def _ended(self, k: int, tau: float) -> list[float]:
        """``z`` if the movement ended at this sample, as the offline grade ends it: the range and the
        smoothness judged, every characteristic resting at its last value to the end of the reference's
        range, the rhythm and tempo with the elapsed time, the families without a causal form graded
        offline on the recording so far."""
        z = list(self._z)
        x = self._x
        segment = self._segment(x)
        if self._prev is not None:
            for j in range(len(self._tables)):
                if self._key_off[j] or j == self._rhythm_key:
                    continue
                held = self._prev[j][1]
                for s in range(segment, self._n_segments):
                    index = self._base_index[(j, s)]
                    extra = self._extension(j, s, x, held, self._weight)
                    z[index] = self._scale[index] * (self._acc[j][s] + extra) / self._widths[s]
        if self._rhythm_key is not None and not self._key_skip[self._rhythm_key]:
            self._rhythm_z(z, tau, k)
        for index, kind, family, desired in self._scalars:
            if self._entries[index].source in self._skip or kind not in ("anatomical_range", "tempo", "smoothness"):
                continue
            own = self._scalar_value(k, kind, self._entries[index], tau, True)
            deviation = family.deviation(self._scalar_basis[index], self.evaluator.space, None, None, own, desired)
            z[index] = self._scale[index] * deviation * deviation
        self._late_z(k, z)
        return z

    def _smoothness(self, k: int) -> float:
        """The smoothness family's value if the recording ended at sample k, as ``Smoothness.value``
        offline: ``spectral_arc_length`` of the main angle's speed (``numpy.gradient`` over the time)
        of the committed samples and the uncommitted ones as the offline smoothing's end fit has them."""
        if self._sparc is None or self._sparc[0] != k:
            tail = self._tail(k)
            c = self._committed
            if c + len(tail) < 4:
                value = 0.0
            else:
                t = self._t[: c + len(tail)]
                angle = np.concatenate([self._angles[:c, self._main_angle], tail])
                value = spectral_arc_length(np.abs(np.gradient(angle, t)), 1.0 / float(np.median(np.diff(t))))
            self._sparc = (k, value)
        return self._sparc[1]

    def _recorded(self, k: int) -> tuple[Any, tuple[float, float]] | None:
        """The recording so far as a demonstration and its grading domain, as ``score`` would see it
        if the recording ended at sample k (once per sample); None while it is too short."""
        if self.n_samples < MIN_SAMPLES:
            return None
        if self._recording is None or self._recording[0] != k:
            evaluator = self.evaluator
            demo = self.demonstration()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                evaluator._check_moves(demo)
            self._recording = (k, demo, evaluator._domain(evaluator._own_range(demo)))
        return self._recording[1], self._recording[2]

    def _late_z(self, k: int, z: list[float]) -> None:
        """The bases of the families without a causal form: their own offline methods (values, value,
        deviation, through the evaluator's basis integrals) on the recording so far."""
        if not self._late_entries:
            return
        recorded = self._recorded(k)
        if recorded is None:
            return
        demo, domain = recorded
        others = set(range(len(self.evaluator.families))) - self._late_sources
        values = self.evaluator._basis_values(demo, domain, skip=others | self._skip)
        for index in self._late_entries:
            if self._entries[index].source not in self._skip:
                z[index] = self._scale[index] * float(values[index])

    def _extension(self, j: int, s: int, x: float, own: float, weight: float) -> float:
        """``integral of dev^2`` over segment s beyond progress x, the characteristic held at ``own``."""
        low = max(x, self._cuts[s])
        high = self._cuts[s + 1] if s < self._n_segments - 1 else max(1.0, x)
        if high <= low:
            return 0.0
        table = self._tables[j]
        a1, a2 = table.moments(low)
        b1, b2 = table.moments(high)
        w = weight if self._weighted[j] else 1.0
        return w * w * (own * own * (high - low) - 2.0 * own * (b1 - a1) + (b2 - a2))

    def _tail(self, k: int) -> list[float]:
        """The main angle of the samples the offline smoothing has not committed (after the last
        committed one): the end of the window's fit, as the offline smoothing has them if the
        recording ends at sample k (computed once per sample)."""
        if self._tail_at is not None and self._tail_at[0] == k:
            return self._tail_at[1]
        n = self._window
        tail: list[float] = []
        if n and k + 1 >= n:
            _, _, end = savgol_rows(n, 3)
            previous = float(self._angles[self._committed - 1, self._main_angle])
            for pose in (end @ self._q[k + 1 - n : k + 1]).tolist():
                if self._main_angle == _ELEVATION:
                    main = math.acos(min(1.0, max(-1.0, math.cos(pose[0]) * math.cos(pose[1]))))
                else:
                    main = previous = _unwrapped(pose_angles(*pose)[_AXIAL], previous)
                tail.append(main)
        self._tail_at = (k, tail)
        return tail

    def _tail_change(self, k: int) -> float:
        """The largest main-angle change, the uncommitted samples included (:meth:`_tail`)."""
        start = self._start[self._main_angle]
        return max([self._max_change, *(self._sign * (main - start) for main in self._tail(k))])

    def _lean(self, k: int) -> None:
        """The running maximum of the lean's size (raw signals, as offline)."""
        if self._signal_start is None:
            return
        signals = self._signals or {}
        if self._direction:
            a, b = (float(signals[s][k]) - self._signal_start[s] for s in _LEAN)
            lean = math.hypot(a, b)
        elif "trunk_tilt" in signals:
            lean = abs(float(signals["trunk_tilt"][k]) - self._signal_start["trunk_tilt"])
        else:
            return
        if lean > self._lean_max:
            self._lean_max = lean

    def _scalar_value(self, k: int, kind: str, entry: Any, tau: float, ended: bool) -> float | None:
        """A scalar family's value so far (``ended``: if the movement ended here), or None while unknown."""
        if kind == "anatomical_range":
            return self._tail_change(k) if ended else None
        if kind == "smoothness":
            return self._smoothness(k) if ended else None
        if kind == "tempo":
            return math.log(max(tau, 1e-6))
        if kind == "start_angles":
            return self._start[_ELEVATION if entry.dim == 0 else _ELBOW]
        return self._lean_max

    def _aggregate(self, z: list[float]) -> tuple[float, dict[str, float]]:
        breakdown = {}
        for group, members in zip(self._group_names, self._members):
            values = [z[i] for i in members if z[i] == z[i]]  # not NaN
            if not values:
                continue
            if self._aggregation == "log_mean":
                breakdown[group] = math.log1p(sum(values) / len(values))
            elif self._aggregation == "log_groups":
                breakdown[group] = sum(math.log1p(v) for v in values) / len(values)
            else:
                breakdown[group] = sum(values)
        total = sum(v for g, v in breakdown.items() if g in self.groups)
        return total, breakdown

    def _instantaneous(self, segment: int, current: list[tuple[float, float, float]], rhythm: float | None) -> list[float]:
        """The offline curves' value at this progress, per group (0 for groups without a curve)."""
        out = []
        for keys, count in zip(self._group_keys, self._distributed_count):
            total = 0.0
            for j in keys:
                if self._key_off[j]:
                    continue
                deviation = (rhythm or 0.0) if j == self._rhythm_key else current[j][0]
                index = self._base_index[(j, segment)]
                total += self._scale[index] / self._widths[segment] * deviation * deviation
            out.append(total if self._aggregation == "sum" or not count else total / count)
        return out

    # -- messages -------------------------------------------------------------------------
    def _fire(self, k: int, t: float, breakdown: dict[str, float], z: list[float]) -> list[StreamMessage]:
        fired: list[StreamMessage] = []
        done = None
        for group, value in breakdown.items():
            threshold = self.thresholds.get(group)
            if threshold is None or not value > threshold or group not in self._feedback_groups:
                continue
            if done is None:
                done = {m.group for m in self._messages}
            if group in done:
                continue
            if len(self._messages) + len(fired) >= self._max_messages:
                break
            fired.append(StreamMessage(group, self._text(k, group, value / threshold, z), t, self._x_now))
        return fired

    def _text(self, k: int, group: str, severity: float, z: list[float]) -> str:
        """The offline wording of a flagged group: the family's sentence at its worst basis so far."""
        g = self._group_names.index(group)
        c = self._committed
        interval = None
        late = self._causal_count[g] == 0 and any(self._entries[i].source in self._late_sources for i in self._members[g])
        if late:  # a group of families without a causal form: the offline wording on the recording so far
            return self._late_text(k, group, severity, z)
        if self._distributed_count[g]:
            interval = flagged_interval(self._x_history[:c], self._density[:c, g], 0.0, 1.0)
        members = [i for i in self._members[g] if not math.isnan(z[i])]
        text = None
        if members:
            index = max(members, key=lambda i: z[i])
            entry = self._entries[index]
            family = self.evaluator.families[entry.source]
            basis = self.evaluator._entry_basis(entry)
            demo = self.demonstration() if self.n_samples >= MIN_SAMPLES else None
            if entry.source in self._late_sources:
                return self._late_text(k, group, severity, z)
            if entry.key >= 0:
                _, own, desired = self._worst[entry.key][entry.segment]
            else:
                kind = next(kind for i, kind, _, _ in self._scalars if i == index)
                own = self._scalar_value(k, kind, entry, float(self._t[k] - self._t[0]), z is not self._z)
                desired = next(d for i, _, _, d in self._scalars if i == index)
            if own is not None:
                text = family.feedback_text(basis, float(own), float(desired), demo)
        return message(Finding(group, severity, interval, text=text))

    def _late_text(self, k: int, group: str, severity: float, z: list[float]) -> str:
        """A flagged group's message from the evaluator's offline wording on the recording so far
        (the families without a causal form: their curve, their worst basis)."""
        evaluator = self.evaluator
        recorded = self._recorded(k)
        if recorded is None:
            return message(Finding(group, severity))
        demo, domain = recorded
        g = self._group_names.index(group)
        sources = {self._entries[i].source for i in self._members[g]}
        skip = (set(range(len(evaluator.families))) - sources) | self._skip
        curve = evaluator._curves(demo, domain, skip).get(group)
        low, high = evaluator.therapist_range
        interval = flagged_interval(curve.phase, curve.values, low, high) if curve is not None else None
        text = evaluator._family_text(demo, group, skip, np.asarray(z, dtype=float), domain)
        return message(Finding(group, severity, interval, text=text))
