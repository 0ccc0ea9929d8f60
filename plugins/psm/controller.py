"""The closed-loop, time-invariant PSM control law and its rollout on a double integrator."""

from __future__ import annotations

import numpy as np

from psmkit_plugins.psm.plan import PSMPlan

__all__ = ["PSMController", "rollout"]


class PSMController:
    """The closed-loop, time-invariant PSM control law ``(q, qd) -> qdd``.

    Parameters
    ----------
    plan : PSMPlan
    stiffness, damping : float
        P and D of the phase-indexed feedback, per axis [1/s^2], [1/s].
    goal : array, shape (n,), optional
        Pose the terminal law holds once the phase reaches the goal (default: the plan's end pose).
    terminal_stiffness : float, optional
        Stiffness of the critically damped terminal PD (default 4x ``stiffness``).
    terminal_limits : dict, optional
        ``{"velocity": (n,), "acceleration": (n,)}`` joint bounds [rad/s, rad/s^2]
        the terminal law keeps to (default: ``plan.info["terminal_limits"]``,
        set by constraint sets such as ``robot_limits``). With them the PD
        becomes a cascade ``qdd = clip(D (clip(P/D e, +-v) - qd), +-a)``, the
        same law wherever neither bound is reached.
    """

    def __init__(
        self,
        plan: PSMPlan,
        stiffness: float,
        damping: float,
        goal: np.ndarray | None = None,
        terminal_stiffness: float | None = None,
        terminal_limits: dict[str, np.ndarray] | None = None,
    ) -> None:
        self.plan = plan
        self.stiffness = float(stiffness)
        self.damping = float(damping)
        self.goal = plan.goal_pose if goal is None else np.asarray(goal, dtype=float)
        self.terminal_stiffness = 4.0 * self.stiffness if terminal_stiffness is None else float(terminal_stiffness)
        self.terminal_damping = 2.0 * np.sqrt(self.terminal_stiffness)  # critically damped: no overshoot
        self.V = plan.V
        self.terminal = False
        # Ending at rest, the phase feedback stalls where D sqrt(xdot^2(x)) balances the braking
        # feedforward u_F: |u_F| / (2 D^2) short of the goal. Hand over to the terminal law
        # before that point (twice the distance), so the goal is always reached.
        u_goal = plan.effort(plan.x_goal)
        at_rest = plan.energy(plan.x_goal) < 1e-9
        self.handover_phase = plan.x_goal - (max(-u_goal, 0.0) / self.damping**2 if at_rest else 0.0)
        limits = plan.info.get("terminal_limits") if terminal_limits is None else terminal_limits
        self.terminal_velocity = None if limits is None else np.asarray(limits["velocity"], dtype=float)
        self.terminal_acceleration = None if limits is None else np.asarray(limits["acceleration"], dtype=float)

    def __call__(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        q_phase = q @ self.V
        qd_phase = qd @ self.V
        x = float(q_phase[0])
        if self.terminal or x >= self.handover_phase:
            self.terminal = True
            if self.terminal_velocity is None:
                return self.terminal_stiffness * (self.goal - q) - self.terminal_damping * qd
            gain = self.terminal_stiffness / self.terminal_damping
            target = np.clip(gain * (self.goal - q), -self.terminal_velocity, self.terminal_velocity)
            command = self.terminal_damping * (target - qd)
            return np.clip(command, -self.terminal_acceleration, self.terminal_acceleration)
        position, velocity, acceleration = self.plan.reference(max(x, self.plan.x_start))
        position[0] = x
        command = acceleration + self.stiffness * (position - q_phase) + self.damping * (velocity - qd_phase)
        return self.V @ command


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
    """Run the controller on a double integrator with zero-order hold at ``control_rate``.

    The plant update ``q += qd dt + qdd dt^2 / 2, qd += qdd dt`` is exact for a
    held acceleration. Stops once the terminal law holds the goal within
    ``settle_tolerance`` rad with every joint slower than ``rest_speed`` rad/s, or at ``max_time``.
    ``push = (time, velocity change)`` applies an impulse, for disturbance tests.

    Returns t (T,), q, qd, qdd (T, n) and whether the arm settled at the goal.
    """
    dt = 1.0 / control_rate
    steps = int(np.ceil(max_time * control_rate))
    q = np.array(q0, dtype=float)
    qd = np.array(qd0, dtype=float)
    ts, qs, qds, qdds = [], [], [], []
    push_step = None if push is None else int(round(push[0] * control_rate))
    settled = False
    for k in range(steps + 1):
        if k == push_step:
            qd = qd + push[1]
        qdd = controller(q, qd)
        ts.append(k * dt)
        qs.append(q.copy())
        qds.append(qd.copy())
        qdds.append(qdd)
        if controller.terminal and np.max(np.abs(controller.goal - q)) < settle_tolerance and np.max(np.abs(qd)) < rest_speed:
            settled = True
            break
        q = q + qd * dt + 0.5 * qdd * dt * dt
        qd = qd + qdd * dt
    return np.array(ts), np.array(qs), np.array(qds), np.array(qdds), settled

