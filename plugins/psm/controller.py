"""The closed-loop PSM control law, its NumPy reference and its rollout on a double integrator.

Before the hand-over the law is time-invariant: the phase-indexed feedback
around the plan. Ending at rest, it then hands over to a short *stopping
profile* along the planned path, planned from the plan's own state at the
hand-over phase, so the command is continuous in acceleration there: the
profile starts with the plan's phase speed and phase acceleration and ends at
the goal at rest with zero acceleration (see :func:`stopping_profile`). Once
the profile has ended, a critically damped PD holds the goal.

:class:`PSMController` evaluates the law from per-segment closed forms in
plain floats (a few microseconds per call); :class:`ReferencePSMController`
evaluates the same law with NumPy through :meth:`PSMPlan.reference` and is the
reference the tests compare it with.
"""

from __future__ import annotations

import bisect
import itertools
import math
import operator
from collections.abc import Sequence

import numpy as np

from psmkit.errors import ConfigError
from psmkit_plugins.psm.plan import PSMPlan

__all__ = ["PSMController", "ReferencePSMController", "StoppingProfile", "rollout", "stopping_profile"]

#: From this many joints on, the cubic law is one matrix-vector product per call (NumPy, on
#: arrays) rather than a sum per joint in plain floats: the per-joint Python cost grows with n,
#: NumPy's per-call overhead does not (see ``benchmarks/bench_psm.py``, controller table).
VECTOR_JOINTS = 8

#: The stopping profile's deceleration may exceed the plan's final one by this fraction: from a
#: state on the plan's constant-deceleration approach, stopping with the acceleration ending at
#: zero needs somewhat more than that deceleration (the plan's rows keep a 2 % margin).
PROFILE_PEAK_RATIO = 1.02


class StoppingProfile:
    """A phase trajectory ``x(s)``, piecewise polynomial in ``s`` [s] from the hand-over.

    ``pieces`` holds ``(start time, coefficients)`` of each piece, ``x = sum c_k h^k``
    with ``h = s - start``; past ``duration`` the profile rests at ``end``.
    """

    def __init__(self, pieces: Sequence[tuple[float, Sequence[float]]], duration: float, end: float) -> None:
        self.pieces = [(float(t0), tuple(float(c) for c in coefficients)) for t0, coefficients in pieces]
        self.starts = [piece[0] for piece in self.pieces]
        self.duration = float(duration)
        self.end = float(end)

    def __call__(self, s: float) -> tuple[float, float, float]:
        """Phase [rad], phase speed [rad/s] and phase acceleration [rad/s^2] at time ``s`` [s]."""
        if s >= self.duration:
            return self.end, 0.0, 0.0
        k = bisect.bisect_right(self.starts, s) - 1
        t0, c = self.pieces[max(k, 0)]
        h = s - t0
        x = v = a = 0.0
        for power in range(len(c) - 1, -1, -1):  # Horner's rule for x and its two derivatives
            a = a * h + 2.0 * v
            v = v * h + x
            x = x * h + c[power]
        return x, v, a


def _integrate(x: float, v: float, a: float, pieces: Sequence[tuple[float, float]]) -> tuple[list[tuple[float, tuple]], float, tuple[float, float, float]]:
    """Consecutive ``(duration, jerk)`` pieces from ``(x, v, a)``: the profile's pieces, its duration and end state."""
    out, t = [], 0.0
    for duration, jerk in pieces:
        out.append((t, (x, v, 0.5 * a, jerk / 6.0)))
        x += duration * (v + duration * (0.5 * a + duration * jerk / 6.0))
        v += duration * (a + 0.5 * jerk * duration)
        a += jerk * duration
        t += duration
    return out, t, (x, v, a)


def _ramp_hold_ramp(v: float, a: float, peak: float, ramp: float) -> list[tuple[float, float]]:
    """Pieces ``a -> -peak`` (same jerk as the last ramp), hold ``-peak``, ``-peak -> 0`` over ``ramp`` [s].

    The hold is as long as removing the speed ``v`` needs (negative if the ramps alone remove more).
    """
    jerk = peak / ramp
    first = abs(a + peak) / jerk
    removed = 0.5 * first * (peak - a) + 0.5 * peak * ramp
    hold = (v - removed) / peak
    return [(first, -math.copysign(jerk, a + peak)), (hold, 0.0), (ramp, jerk)]


def stopping_profile(distance: float, speed: float, acceleration: float, start: float = 0.0) -> StoppingProfile:
    """The profile that stops the phase ``distance`` [rad] ahead from ``speed`` [rad/s], ``acceleration`` [rad/s^2].

    Its acceleration is piecewise linear: a ramp from ``acceleration`` to
    ``-A``, a hold, and a ramp from ``-A`` to 0, with
    ``A = PROFILE_PEAK_RATIO * max(-acceleration, speed^2 / (2 distance))``
    (at least the plan's final deceleration, and what stopping in ``distance``
    needs); the last ramp's duration is found by bisection so that the
    profile ends ``distance`` ahead, at rest. Where a ramp-hold-ramp cannot
    (too little speed for the deceleration) a quintic in time does it instead.
    """
    if distance <= 0.0:
        return StoppingProfile([], 0.0, start)
    need = max(-acceleration, speed * speed / (2.0 * distance), 0.0)
    peak = PROFILE_PEAK_RATIO * need
    if peak > 0.0 and speed > 0.0:
        profile = _ramp_profile(distance, speed, acceleration, peak, start)
        if profile is not None:
            return profile
    return _quintic_profile(distance, speed, acceleration, start)


def _ramp_profile(distance: float, speed: float, acceleration: float, peak: float, start: float) -> StoppingProfile | None:
    def travelled(ramp: float) -> float:
        return _integrate(start, speed, acceleration, _ramp_hold_ramp(speed, acceleration, peak, ramp))[2][0] - start

    def hold(ramp: float) -> float:
        return _ramp_hold_ramp(speed, acceleration, peak, ramp)[1][0]

    # The longest last ramp with a non-negative hold (the hold falls linearly as the ramp grows).
    high = 1.0
    while hold(high) > 0.0:
        high *= 2.0
        if high > 1e6:
            return None
    longest = _bisect(lambda ramp: hold(ramp) >= 0.0, 0.0, high)
    if longest <= 0.0 or travelled(longest) < distance:
        return None  # even the gentlest ramp stops short: too little speed for this deceleration
    # Short ramps stop early (near a constant -A, v^2 / (2 A) < distance); longer ones travel further.
    ramp = _bisect(lambda r: travelled(r) < distance, 0.0, longest, upper=True)
    pieces, duration, _ = _integrate(start, speed, acceleration, _ramp_hold_ramp(speed, acceleration, peak, ramp))
    return StoppingProfile(pieces, duration, start + distance)


def _bisect(below, low: float, high: float, upper: bool = False, rounds: int = 200) -> float:
    """The boundary in ``[low, high]`` where ``below(t)`` turns false (its low side, or with ``upper`` its high side)."""
    for _ in range(rounds):
        middle = 0.5 * (low + high)
        if below(middle):
            low = middle
        else:
            high = middle
    return high if upper else low


def _quintic_profile(distance: float, speed: float, acceleration: float, start: float) -> StoppingProfile:
    """A quintic in time from the state to rest ``distance`` ahead, over the duration with the smallest peak
    among those that do not pass the goal."""
    scale = distance / speed if speed > 0 else math.sqrt(distance / max(abs(acceleration), 1e-9))
    best = None
    for factor in np.geomspace(0.5, 8.0, 60):
        duration = float(factor * scale)
        c = _quintic(-distance, speed, acceleration, duration)
        t = np.linspace(0.0, duration, 201)
        if np.polyval(c[::-1], t).max() > 1e-12 * max(distance, 1.0):
            continue  # it would pass the goal
        peak = float(np.abs(np.polyval((c[2:] * np.array([2.0, 6.0, 12.0, 20.0]))[::-1], t)).max())
        if best is None or peak < best[0]:
            best = (peak, duration, c)
    if best is None:
        duration = 2.0 * scale
        best = (0.0, duration, _quintic(-distance, speed, acceleration, duration))
    _, duration, c = best
    coefficients = (start + distance + c[0], *c[1:])  # the quintic runs in (x - goal)
    return StoppingProfile([(0.0, coefficients)], duration, start + distance)


def _quintic(p0: float, v0: float, a0: float, duration: float) -> np.ndarray:
    """Coefficients (ascending powers of time) of the quintic from ``(p0, v0, a0)`` to rest at 0 after ``duration``."""
    T = duration
    A = np.array([[T**3, T**4, T**5], [3 * T**2, 4 * T**3, 5 * T**4], [6 * T, 12 * T**2, 20 * T**3]])
    b = -np.array([p0 + v0 * T + 0.5 * a0 * T**2, v0 + a0 * T, a0])
    return np.concatenate([[p0, v0, 0.5 * a0], np.linalg.solve(A, b)])


class PSMController:
    """The PSM control law ``(q, qd) -> qdd``, evaluated from per-segment closed forms.

    Parameters
    ----------
    plan : PSMPlan
    stiffness, damping : float
        P and D of the phase-indexed feedback, per axis [1/s^2], [1/s]; fixed at
        construction (the per-segment tables fold them in: make a new controller to change them).
    goal : array, shape (n,), optional
        Pose the terminal law holds once the stopping profile has ended (default: the plan's end pose).
    terminal_stiffness : float, optional
        Stiffness of the critically damped PD that holds the goal (default 4x ``stiffness``).
    terminal_limits : dict, optional
        ``{"velocity": (n,), "acceleration": (n,)}`` joint bounds [rad/s, rad/s^2]
        the holding PD keeps to (default: ``plan.info["terminal_limits"]``,
        set by constraint sets such as ``robot_limits``). With them the PD
        becomes a cascade ``qdd = clip(D (clip(P/D e, +-v) - qd), +-a)``, the
        same law wherever neither bound is reached.
    handover_distance : float
        Ending at rest, hand over to the stopping profile no later than this
        phase distance [rad] before the goal:
        ``handover_phase = x_goal - max(-u_goal / D^2, handover_distance)``.
    control_rate : float
        Calls per second [Hz]; the stopping profile advances ``1 / control_rate`` per call.

    The law: before ``handover_phase``, with ``x = q . V[:, 0]`` and the plan's
    path ``q_p(x)``, phase speed ``sqrt(E(x))`` and effort ``u(x)``,
    ``qdd = q_p'' E + q_p' u + P (q_p(x) - q) + D (q_p' sqrt(E) - qd)``;
    after it, the same feedback around the stopping profile ``x_r(s)``
    (the path at ``x_r``, speed ``q_p' xdot_r``, acceleration
    ``q_p'' xdot_r^2 + q_p' xddot_r``), which starts from the plan's
    ``(x, sqrt(E(x)), u(x))`` at the hand-over, so the command does not jump.
    """

    def __init__(
        self,
        plan: PSMPlan,
        stiffness: float,
        damping: float,
        goal: np.ndarray | None = None,
        terminal_stiffness: float | None = None,
        terminal_limits: dict[str, np.ndarray] | None = None,
        handover_distance: float = 0.0,
        control_rate: float = 1000.0,
    ) -> None:
        self.plan = plan
        self.stiffness = float(stiffness)
        self.damping = float(damping)
        self.goal = plan.goal_pose if goal is None else np.asarray(goal, dtype=float)
        self.terminal_stiffness = 4.0 * self.stiffness if terminal_stiffness is None else float(terminal_stiffness)
        self.terminal_damping = 2.0 * np.sqrt(self.terminal_stiffness)  # critically damped: no overshoot
        self.control_rate = float(control_rate)
        if not self.control_rate > 0:
            raise ConfigError(f"PSMController: control_rate must be positive, got {control_rate}")
        self.V = plan.V
        self.terminal = False
        self.profile: StoppingProfile | None = None
        self._calls_since_handover = 0
        self._hold_goal: list[float] | None = None
        # Ending at rest, the phase feedback stalls where D sqrt(xdot^2(x)) balances the braking
        # feedforward u_F: |u_F| / (2 D^2) short of the goal. Hand over before that point (twice
        # the distance, or handover_distance if larger), so the goal is always reached.
        u_goal = plan.effort(plan.x_goal)
        self.at_rest = plan.energy(plan.x_goal) < 1e-9
        lead = max(-u_goal / self.damping**2, float(handover_distance)) if self.at_rest else 0.0
        self.handover_phase = plan.x_goal - max(lead, 0.0)
        limits = plan.info.get("terminal_limits") if terminal_limits is None else terminal_limits
        self.terminal_velocity = None if limits is None else np.asarray(limits["velocity"], dtype=float)
        self.terminal_acceleration = None if limits is None else np.asarray(limits["acceleration"], dtype=float)
        self._tables()

    # -- precomputed closed forms -------------------------------------------------------
    def _tables(self) -> None:
        """Per segment: its phase origin and width, the energy integral's and the joint path's coefficients.

        With ``tau = (x - c_j) / w_j`` the joint path is ``q_p(x) = V[:, 0] x + L(tau)``,
        ``L = V[:, 1:] lateral(tau)``, a polynomial per joint whose derivatives in x
        are folded into the coefficients here, once (highest power first, for Horner's rule).
        """
        plan = self.plan
        V = np.asarray(self.V, dtype=float)
        self._axis = V[:, 0].tolist()
        self._n = V.shape[0]
        self._cuts = list(plan._cuts)
        self._segments = []
        order = plan.coefficients.shape[2]
        d = np.arange(order)
        for j in range(plan.widths.size):
            w = float(plan.widths[j])
            joint = V[:, 1:] @ plan.coefficients[:, j, :]  # (n, order) in powers of tau
            polynomials = tuple(
                (tuple(row[::-1].tolist()), tuple((row[1:] * d[1:] / w)[::-1].tolist()),
                 tuple((row[2:] * d[2:] * (d[2:] - 1) / w**2)[::-1].tolist()), self._axis[i])
                for i, row in enumerate(joint)
            )
            if order == 4:  # cubic lateral polynomials (the default): the coefficients flat, for explicit sums
                # (path a0..a3, slope with the phase axis folded in b0 + axis, b1, b2, bend c0, c1, axis)
                polynomials = tuple(
                    (*value[::-1], slope[-1] + axis, *slope[-2::-1], *bend[::-1], axis)
                    for value, slope, bend, axis in polynomials
                )
            self._segments.append((
                float(plan.cut_points[j]), w, float(plan._U_cut[j]), float(plan.knots[j]), float(plan.knots[j + 1]),
                polynomials,
            ))
        self._cubic = order == 4
        #: True when calls go through :meth:`step_array` (see ``VECTOR_JOINTS``).
        self.vectorised = self._cubic and self._n >= VECTOR_JOINTS
        if self.vectorised:
            # per segment [M | -P I | -D I] against [P, P tau, P tau^2, P tau^3, alpha, alpha tau,
            # alpha tau^2, E, E tau, P x, q, qd]: the cubic sum of _track as one product
            n, P, D = self._n, self.stiffness, self.damping
            feedback = np.hstack([-P * np.eye(n), -D * np.eye(n)])
            self._matrices = [
                np.hstack([np.array(polynomials), feedback])
                for *_, polynomials in self._segments
            ]
            self._buffer = np.zeros(10 + 2 * n)
            self._axis_array = V[:, 0].copy()
        self._energy_start, self._U_start = float(plan.energy_start), float(plan._U_start)
        self._x_start, self._x_goal = float(plan.x_start), float(plan.x_goal)

    def _target(self, x: float | None) -> tuple[float, float | None, float, float] | None:
        """What the law tracks this call, ``(x_ref, speed, accel, offset)`` for :meth:`_track`, or
        None once it holds the goal. ``x``: the phase of ``q`` (needed only before the hand-over,
        None after it). Past the hand-over each call advances the stopping profile's clock."""
        if not self.terminal:
            if x < self.handover_phase:
                at = x if x > self._x_start else self._x_start
                return at, None, 0.0, x - at
            self.terminal = True
            self._start_profile(x)
        s = self._calls_since_handover / self.control_rate
        self._calls_since_handover += 1
        if self.profile is not None and s < self.profile.duration:
            return (*self.profile(s), 0.0)
        return None

    def _reference(self, x_ref: float, speed: float | None, accel: float, x: float) -> tuple:
        """The segment of ``x_ref`` and, for the cubic law, the scalars every joint shares; else its
        ``tau`` and the reference's ``xdot^2``, speed and phase acceleration. ``speed=None`` takes
        the plan's own timing at ``x_ref`` (the phase law); ``x`` is the reference's phase on the
        axis (``x_ref`` plus an offset before the start).

        The cubic scalars are P, P tau, P tau^2, P tau^3, alpha, alpha tau, alpha tau^2, E, E tau,
        P x (``alpha = u + D xdot``), in the order of the per-segment coefficients:
        ``qdd_i = q''_i E + q'_i alpha + P (q_p,i - q_i) - D qd_i``.
        """
        j = bisect.bisect_right(self._cuts, x_ref)
        c, w, U, u0, u1, _ = self._segments[j]
        tau = (x_ref - c) / w
        if speed is None:
            # as PSMPlan.energy and PSMPlan.effort, in the same order of operations
            integral = U + w * (u0 * tau + 0.5 * (u1 - u0) * tau * tau)
            energy = self._energy_start + 2.0 * (integral - self._U_start)
            energy = energy if energy > 0.0 else 0.0
            speed = math.sqrt(energy)
            accel = (1 - tau) * u0 + tau * u1
        else:
            energy = speed * speed
        if not self._cubic:
            return j, (tau, energy, speed, accel)
        P = self.stiffness
        alpha = accel + self.damping * speed
        t2 = tau * tau
        return j, (P, P * tau, P * t2, P * t2 * tau, alpha, alpha * tau, alpha * t2, energy, energy * tau, P * x)

    def _track(self, q: Sequence[float], qd: Sequence[float], x_ref: float, speed: float | None, accel: float, offset: float) -> list[float]:
        """Feedback around the path at ``x_ref`` moving at ``speed`` with ``accel`` (phase units), in
        plain floats; ``offset`` moves the reference along the phase axis (a phase before the start)."""
        x = x_ref + offset
        j, scalars = self._reference(x_ref, speed, accel, x)
        polynomials = self._segments[j][5]
        P, D = self.stiffness, self.damping
        if self._cubic:
            _, p1, p2, p3, alpha, l1, l2, energy, e1, px = scalars
            return [
                c0 * energy + c1 * e1 + b0 * alpha + b1 * l1 + b2 * l2
                + a0 * P + a1 * p1 + a2 * p2 + a3 * p3 + axis * px - P * qi - D * qdi
                for (a0, a1, a2, a3, b0, b1, b2, c0, c1, axis), qi, qdi in zip(polynomials, q, qd)
            ]
        tau, energy, speed, accel = scalars
        out = []
        for (value, slope, bend, axis), qi, qdi in zip(polynomials, q, qd):
            p = 0.0
            for coefficient in value:
                p = p * tau + coefficient
            dp = 0.0
            for coefficient in slope:
                dp = dp * tau + coefficient
            d2p = 0.0
            for coefficient in bend:
                d2p = d2p * tau + coefficient
            dp += axis
            out.append(d2p * energy + dp * accel + P * (axis * x + p - qi) + D * (dp * speed - qdi))
        return out

    def _track_array(self, q: np.ndarray, qd: np.ndarray, x_ref: float, speed: float | None, accel: float, offset: float) -> np.ndarray:
        """:meth:`_track` of the cubic law on arrays: the shared scalars, then one matrix-vector product."""
        j, scalars = self._reference(x_ref, speed, accel, x_ref + offset)
        buffer, n = self._buffer, self._n
        buffer[:10] = scalars
        buffer[10 : 10 + n] = q
        buffer[10 + n :] = qd
        return self._matrices[j] @ buffer

    def step(self, q: Sequence[float], qd: Sequence[float]) -> list[float]:
        """The command for joint positions ``q`` [rad] and speeds ``qd`` [rad/s], n floats each, as n floats [rad/s^2]."""
        target = self._target(None if self.terminal else sum(map(operator.mul, q, self._axis)))
        return self._hold_floats(q, qd) if target is None else self._track(q, qd, *target)

    def step_array(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """:meth:`step` on arrays of shape (n,) [rad, rad/s], returning (n,) [rad/s^2]: the path of
        :func:`rollout` and :meth:`__call__` for a ``vectorised`` controller."""
        target = self._target(None if self.terminal else float(q @ self._axis_array))
        return self._hold(q, qd) if target is None else self._track_array(q, qd, *target)

    def _start_profile(self, x: float) -> None:
        """Plan the stopping profile from the plan's state at the hand-over phase ``x``."""
        energy, u = self.plan.energy(x), self.plan.effort(x)
        speed = math.sqrt(energy) if energy > 0.0 else 0.0
        self.profile = stopping_profile(self._x_goal - x, speed, u, start=x) if self.at_rest else None
        self._calls_since_handover = 0

    def _hold(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        if self.terminal_velocity is None:
            return self.terminal_stiffness * (self.goal - q) - self.terminal_damping * qd
        gain = self.terminal_stiffness / self.terminal_damping
        target = np.clip(gain * (self.goal - q), -self.terminal_velocity, self.terminal_velocity)
        command = self.terminal_damping * (target - qd)
        return np.clip(command, -self.terminal_acceleration, self.terminal_acceleration)

    def _hold_floats(self, q: Sequence[float], qd: Sequence[float]) -> list[float]:
        """:meth:`_hold` in plain floats (the rollout spends most of its steps holding)."""
        if self._hold_goal is None:
            self._hold_goal = self.goal.tolist()
            limits = (self.terminal_velocity, self.terminal_acceleration)
            self._hold_limits = None if limits[0] is None else [v.tolist() for v in limits]
        K, D = self.terminal_stiffness, self.terminal_damping
        if self._hold_limits is None:
            return [K * (g - x) - D * v for g, x, v in zip(self._hold_goal, q, qd)]
        gain = K / D
        out = []
        for g, x, v, vmax, amax in zip(self._hold_goal, q, qd, *self._hold_limits):
            target = min(max(gain * (g - x), -vmax), vmax)  # np.clip's order: max first, then min
            out.append(min(max(D * (target - v), -amax), amax))
        return out

    def __call__(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """The command [rad/s^2], shape (n,), for ``q`` [rad] and ``qd`` [rad/s], shape (n,) each."""
        if self.vectorised:
            return self.step_array(np.asarray(q, dtype=float), np.asarray(qd, dtype=float))
        return np.array(self.step(np.asarray(q, dtype=float).tolist(), np.asarray(qd, dtype=float).tolist()))


class ReferencePSMController(PSMController):
    """The same law as :class:`PSMController`, evaluated with NumPy through :meth:`PSMPlan.reference`.

    Slower (about 3x); the tests check that the fast closed forms equal it.
    """

    def _tables(self) -> None:
        super()._tables()
        self.vectorised = False  # its own NumPy law, through __call__

    def step(self, q: Sequence[float], qd: Sequence[float]) -> list[float]:
        return self(np.asarray(q, dtype=float), np.asarray(qd, dtype=float)).tolist()

    def __call__(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        q, qd = np.asarray(q, dtype=float), np.asarray(qd, dtype=float)
        q_phase, qd_phase = q @ self.V, qd @ self.V
        x = float(q_phase[0])
        if not self.terminal:
            if x < self.handover_phase:
                position, velocity, acceleration = self.plan.reference(max(x, self.plan.x_start))
                position[0] = x
                return self.V @ (acceleration + self.stiffness * (position - q_phase) + self.damping * (velocity - qd_phase))
            self.terminal = True
            self._start_profile(x)
        s = self._calls_since_handover / self.control_rate
        self._calls_since_handover += 1
        if self.profile is None or s >= self.profile.duration:
            return self._hold(q, qd)
        x_ref, speed, accel = self.profile(s)
        value, slope, bend = self.plan.lateral(x_ref)
        position = np.concatenate([[x_ref], value])
        velocity = np.concatenate([[speed], slope * speed])
        acceleration = np.concatenate([[accel], bend * speed**2 + slope * accel])
        return self.V @ (acceleration + self.stiffness * (position - q_phase) + self.damping * (velocity - qd_phase))


def rollout(
    controller: PSMController,
    q0: np.ndarray,
    qd0: np.ndarray,
    control_rate: float,
    max_time: float,
    settle_tolerance: float = 1e-4,
    rest_speed: float = 1e-2,
    push: tuple[float, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool]:
    """Run the controller on a double integrator with zero-order hold at ``control_rate`` [Hz].

    The plant update ``q += qd dt + qdd dt^2 / 2, qd += qdd dt`` is exact for a
    held acceleration. Stops once the terminal law holds the goal within
    ``settle_tolerance`` rad with every joint slower than ``rest_speed`` rad/s, or at ``max_time`` [s].
    ``push = (time, velocity change)`` applies an impulse, for disturbance tests.
    A ``vectorised`` controller (``step_array``) is run on arrays updated in place; one
    with a ``step(q, qd)`` on lists of floats in plain floats (no array per step); any
    other callable ``(q, qd) -> qdd`` on arrays.

    Returns t (T,), q, qd, qdd (T, n) and whether the arm settled at the goal.
    """
    rate = getattr(controller, "control_rate", control_rate)
    if rate != control_rate:
        raise ConfigError(f"rollout at {control_rate} Hz of a controller made for {rate} Hz")
    dt = 1.0 / control_rate
    steps = int(np.ceil(max_time * control_rate))
    push_step = None if push is None else int(round(push[0] * control_rate))
    impulse = None if push is None else np.asarray(push[1], dtype=float).tolist()
    if getattr(controller, "vectorised", False):
        return _rollout_vectorised(controller, q0, qd0, dt, steps, settle_tolerance, rest_speed, push_step, impulse)
    step = getattr(controller, "step", None)
    if step is None:
        return _rollout_arrays(controller, q0, qd0, dt, steps, settle_tolerance, rest_speed, push_step, impulse)
    q = np.asarray(q0, dtype=float).tolist()
    qd = np.asarray(qd0, dtype=float).tolist()
    goal = np.asarray(controller.goal, dtype=float).tolist()
    qs, qds, qdds = [], [], []
    settled = False
    half_dt2 = 0.5 * dt * dt
    for k in range(steps + 1):
        if k == push_step:
            qd = [v + dv for v, dv in zip(qd, impulse)]
        qdd = step(q, qd)
        qs.append(q)
        qds.append(qd)
        qdds.append(qdd)
        if controller.terminal and _at_rest(goal, q, qd, settle_tolerance, rest_speed):
            settled = True
            break
        q = [x + v * dt + a * half_dt2 for x, v, a in zip(q, qd, qdd)]
        qd = [v + a * dt for v, a in zip(qd, qdd)]
    t = np.arange(len(qs)) * dt
    return t, _stack(qs), _stack(qds), _stack(qdds), settled


def _stack(rows: list[list[float]]) -> np.ndarray:
    """Rows of n floats as an array (T, n): from one flat iterator, half the time of ``np.array(rows)``."""
    n = len(rows[0])
    return np.fromiter(itertools.chain.from_iterable(rows), dtype=float, count=len(rows) * n).reshape(-1, n)


def _at_rest(goal: list[float], q: list[float], qd: list[float], tolerance: float, rest_speed: float) -> bool:
    for g, x in zip(goal, q):
        if not abs(g - x) < tolerance:
            return False
    for v in qd:
        if not abs(v) < rest_speed:
            return False
    return True


def _rollout_arrays(controller, q0, qd0, dt, steps, settle_tolerance, rest_speed, push_step, impulse):
    q = np.array(q0, dtype=float)
    qd = np.array(qd0, dtype=float)
    qs, qds, qdds = [], [], []
    settled = False
    for k in range(steps + 1):
        if k == push_step:
            qd = qd + np.asarray(impulse)
        qdd = controller(q, qd)
        qs.append(q.copy())
        qds.append(qd.copy())
        qdds.append(qdd)
        if getattr(controller, "terminal", False) and np.max(np.abs(controller.goal - q)) < settle_tolerance and np.max(np.abs(qd)) < rest_speed:
            settled = True
            break
        q = q + qd * dt + 0.5 * qdd * dt * dt
        qd = qd + qdd * dt
    return np.arange(len(qs)) * dt, np.array(qs), np.array(qds), np.array(qdds), settled


def _rollout_vectorised(controller, q0, qd0, dt, steps, settle_tolerance, rest_speed, push_step, impulse):
    """The float rollout's loop for a ``vectorised`` controller: arrays updated in place, rows stored as they come."""
    n = len(q0)
    qs, qds, qdds = (np.empty((steps + 1, n)) for _ in range(3))
    q, qd = np.array(q0, dtype=float), np.array(qd0, dtype=float)
    goal = np.asarray(controller.goal, dtype=float)
    step, half_dt2 = controller.step_array, 0.5 * dt * dt
    settled, k = False, -1
    for k in range(steps + 1):
        if k == push_step:
            qd += impulse
        qdd = step(q, qd)
        qs[k], qds[k], qdds[k] = q, qd, qdd
        if controller.terminal and np.abs(goal - q).max() < settle_tolerance and np.abs(qd).max() < rest_speed:
            settled = True
            break
        q += qd * dt + qdd * half_dt2
        qd += qdd * dt
    count = k + 1
    if count < steps + 1:  # settled early: keep only the rows used, not the buffers for max_time
        qs, qds, qdds = qs[:count].copy(), qds[:count].copy(), qdds[:count].copy()
    return np.arange(count) * dt, qs, qds, qdds, settled
