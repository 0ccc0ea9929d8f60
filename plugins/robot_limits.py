"""Constraint-set plugin ``robot_limits``: a robot's joint limits on the PSM.

The limits come from the robot's URDF through :mod:`psmkit_plugins.robot_model`
(positions, velocities, torques) and from its config (accelerations; URDF
carries none). This module does not import Pinocchio: it sees the robot's
limits as arrays and its dynamics as the callable
``robot.inverse_dynamics(q, v, a)``.

Along the PSM path ``q(x)`` (joint space, shape (n,) per phase x), with
``q' = dq/dx``, ``q'' = d2q/dx2``, ``E = xdot^2`` and ``u = xddot``:

- position ``lower_j <= q_j(x) <= upper_j``: linear in the shape (lateral)
  parameters; stage ``shape``, in the same QP as the structural rows;
- velocity ``qdot_j = xdot q'_j``: bilinear, so once the shape is fixed
  ``E <= vmax_j^2 / q'_j^2``, linear in the timing;
- acceleration ``qdd_j = q''_j E + q'_j u``: linear in ``(u, E)``;
- torque ``tau(x) = a(x) u + b(x) E + g(x)`` with ``a = M(q) q'``,
  ``b = M(q) q'' + C(q, q') q'`` and ``g`` the gravity torque, each from one
  ``rnea`` call per phase: ``g = rnea(q, 0, 0)``, ``a = rnea(q, 0, q') - g``,
  ``b = rnea(q, q', q'') - g``; linear in the timing.

The PSM solves in two stages (``needs_path``): shape with the position
rows, then, with the lateral block fixed, the timing with the other rows.
Before the timing QP the expert timing targets are scaled by the largest
``lambda <= 1`` that brings the unconstrained timing within every limit
(``E -> lambda E``, ``u -> lambda u``: a uniform time stretch by
``1/sqrt(lambda)``, see :meth:`RobotLimits.timing_scale`), so a binding
limit slows the whole motion evenly rather than making it crawl where the
limit binds. (Left unscaled, expert timing targets under a binding limit
make the arm crawl near the goal: durations of hours were measured.)

The end of the motion needs nothing more: the PSM controller hands over to
a stopping profile that follows the plan's own braking (2 % above it at most,
inside the default margin), and a goal the arm cannot hold under gravity is
refused before any QP (``InfeasibleError`` naming the joint, what holding
needs and what the limit less the margin allows).

Every reproduction is verified on the rolled-out trajectory
(:meth:`RobotLimits.verify`): peak position (distance from the middle of
the range over half its width), speed, acceleration and ``rnea`` torque of
each joint as a fraction of its limit, a :class:`psmkit.LimitReport` (its
``table()`` prints it).

Options (``conf/constraints/robot_limits.yaml``)
-------------------------------------------------
robot : name, URDF path or description mapping (the ``robot`` config group)
position, velocity, acceleration, torque : bool, default True
acceleration_limit : float or mapping, optional; overrides the robot's [rad/s^2]
velocity_scale, acceleration_scale, torque_scale : float or mapping, default 1
    Fraction of the robot's limit to enforce (e.g. 0.5 for a gentler
    motion), for every joint or by joint name (demonstration or robot
    joint; unnamed joints keep 1); the verified fractions refer to the
    scaled limits.
margin : float, default 0.02
    The plan keeps this fraction below each enforced limit, and this
    fraction of the half-range inside each end of the joint range, so the
    tracking controller's small deviations stay within the limit.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from psmkit.demonstration import Trajectory
from psmkit.errors import ConfigError, InfeasibleError
from psmkit.interfaces import CharacteristicSpace, ConstraintSet, LimitReport, LinearConstraints

if TYPE_CHECKING:
    from psmkit_plugins.robot_model import RobotModel

__all__ = ["KINDS", "UNITS", "RobotLimits", "RobotLimitRows", "limit_report", "register"]

#: Limit kinds, in table order.
KINDS: tuple[str, ...] = ("position", "velocity", "acceleration", "torque")

#: Units of each kind's peak value.
UNITS = {"position": "rad", "velocity": "rad/s", "acceleration": "rad/s^2", "torque": "N m"}

def _per_joint(value: float | Mapping[str, float], robot: RobotModel, what: str) -> np.ndarray:
    """A number, or a mapping by demonstration or robot joint name (default 1), as shape (n,)."""
    if not isinstance(value, Mapping):
        return np.full(robot.n_joints, float(value))
    known = {m.demo_joint for m in robot.mappings} | {m.robot_joint for m in robot.mappings}
    unknown = sorted(set(map(str, value)) - known)
    if unknown:
        raise ConfigError(f"robot_limits: {what} names joints robot {robot.name!r} does not drive: {unknown}")
    return np.array([float(value.get(m.demo_joint, value.get(m.robot_joint, 1.0))) for m in robot.mappings])


def load_robot(spec: Any, joint_names: Sequence[str] | None = None) -> RobotModel:
    """:func:`psmkit_plugins.robot_model.load_robot`, imported on first use (Pinocchio loads then)."""
    from psmkit_plugins.robot_model import load_robot as load

    return load(spec, joint_names)


#: Below this |dq/dx| a joint's speed cannot bind the phase speed.
_FLAT = 1e-9


@dataclass
class RobotLimitRows(LinearConstraints):
    """Rows of :class:`RobotLimits` with what each row limits, for error messages.

    kinds, joints : one entry per row. limits : (m,) the enforced limit of each row.
    x_range : the movement's phase range.
    """

    kinds: list[str] = field(default_factory=list)
    joints: list[str] = field(default_factory=list)
    limits: np.ndarray = field(default_factory=lambda: np.zeros(0))
    x_range: tuple[float, float] = (0.0, 1.0)

    ROW_FIELDS = (*LinearConstraints.ROW_FIELDS, "kinds", "joints", "limits")

    def describe(self, rows: np.ndarray, excess: np.ndarray) -> str:
        """Which joint, limit and part of the movement the violated ``rows`` (with ``excess``) are."""
        rows = np.asarray(rows, dtype=int)
        groups: dict[tuple[str, str], list[int]] = {}
        for r in rows:
            groups.setdefault((self.kinds[r], self.joints[r]), []).append(int(r))
        low, high = self.x_range
        span = max(high - low, 1e-12)
        parts = []
        order = sorted(groups, key=lambda key: -max(excess[rows == r].max() / max(self.limits[r], 1e-12) for r in groups[key]))
        for kind, joint in order:
            members = groups[(kind, joint)]
            x = self.phases[members]
            worst = max(members, key=lambda r: float(excess[rows == r].max()))
            needed = float(excess[rows == worst].max())
            limit = float(self.limits[worst])
            where = (
                f"at x={x.min():.4g} ({100 * (x.min() - low) / span:.0f}% of the movement)"
                if np.ptp(x) < 1e-9
                else f"between x={x.min():.4g} and x={x.max():.4g} ({100 * (x.min() - low) / span:.0f}-"
                f"{100 * (x.max() - low) / span:.0f}% of the movement)"
            )
            if kind == "position":
                what = f"the {kind} range of {joint}"
                need = f"it would leave the range by {needed:.3g} rad"
            else:
                what = f"the {kind} limit of {joint} ({limit:.4g} {UNITS[kind]} with the margin)"
                need = f"it would need {limit + needed:.4g} {UNITS[kind]} ({100 * (limit + needed) / max(limit, 1e-12):.0f}% of the limit)"
            parts.append(f"{what} cannot be met {where}; {need}")
        return "robot_limits: " + "; ".join(parts)


class RobotLimits(ConstraintSet):
    """Joint position, velocity, acceleration and torque limits of a robot (see the module docstring)."""

    name = "robot_limits"
    honoured_by = frozenset({"path_rows"})
    #: Built twice: for the shape (position rows) and, with the path fixed, for the timing.
    needs_path = True

    def __init__(
        self,
        robot: Any = "arm4",
        position: bool = True,
        velocity: bool = True,
        acceleration: bool = True,
        torque: bool = True,
        acceleration_limit: float | Mapping[str, float] | None = None,
        velocity_scale: float | Mapping[str, float] = 1.0,
        acceleration_scale: float | Mapping[str, float] = 1.0,
        torque_scale: float | Mapping[str, float] = 1.0,
        margin: float = 0.02,
    ) -> None:
        if robot is None:
            raise ConfigError("robot_limits: no robot given; set robot=arm4 (or a URDF path or description)")
        for label, value in (("velocity_scale", velocity_scale), ("acceleration_scale", acceleration_scale), ("torque_scale", torque_scale)):
            values = list(value.values()) if isinstance(value, Mapping) else [value]
            if not all(np.isfinite(float(v)) and float(v) > 0 for v in values):
                raise ConfigError(f"robot_limits: {label} must be a positive fraction of the robot's limit, got {value}")
        if not 0 <= margin < 0.5:
            raise ConfigError(f"robot_limits: margin must be a fraction in [0, 0.5), got {margin}")
        self.robot_spec = robot
        self.enabled = {"position": bool(position), "velocity": bool(velocity), "acceleration": bool(acceleration), "torque": bool(torque)}
        self.acceleration_override = acceleration_limit
        self.scales = {
            kind: dict(value) if isinstance(value, Mapping) else float(value)
            for kind, value in (("velocity", velocity_scale), ("acceleration", acceleration_scale), ("torque", torque_scale))
        }
        self.margin = float(margin)
        self._robot: RobotModel | None = None
        if hasattr(robot, "inverse_dynamics"):
            self._robot = robot

    # -- the robot ---------------------------------------------------------------------
    def robot_for(self, joint_names: Sequence[str]) -> RobotModel:
        """The robot model ordered for these demonstration joints (cached)."""
        joint_names = tuple(joint_names)
        if self._robot is None or self._robot.joint_names != joint_names:
            spec = self.robot_spec if self._robot is None else self._robot
            self._robot = load_robot(spec, joint_names)
        return self._robot

    def enforced_limits(self, robot: RobotModel) -> dict[str, np.ndarray]:
        """The limits this set enforces (scaled, before the margin), arrays of shape (n,)."""
        limits = robot.limits()
        if self.acceleration_override is not None:
            override = self.acceleration_override
            if isinstance(override, Mapping):
                values = []
                for m, default in zip(robot.mappings, limits["acceleration"]):
                    values.append(float(override.get(m.demo_joint, override.get(m.robot_joint, default))))
                limits["acceleration"] = np.array(values)
            else:
                limits["acceleration"] = np.full(robot.n_joints, float(override))
            if np.any(~(limits["acceleration"] > 0)):
                raise ConfigError(f"robot_limits: acceleration_limit must be positive, got {override}")
        for kind, scale in self.scales.items():
            limits[kind] = limits[kind] * _per_joint(scale, robot, f"{kind}_scale")
        return limits

    def _planning_limits(self, robot: RobotModel, start: np.ndarray | None, goal: np.ndarray | None) -> dict[str, np.ndarray]:
        limits = self.enforced_limits(robot)
        keep = 1.0 - self.margin
        for kind in ("velocity", "acceleration", "torque"):
            limits[kind] = limits[kind] * keep
        half = 0.5 * (limits["upper"] - limits["lower"])
        lower, upper = limits["lower"] + self.margin * half, limits["upper"] - self.margin * half
        for pose in (start, goal):
            if pose is not None:
                lower, upper = np.minimum(lower, pose), np.maximum(upper, pose)
        limits["lower"], limits["upper"] = lower, upper
        return limits

    # -- rows ----------------------------------------------------------------------------
    def build(self, space: CharacteristicSpace, context: dict[str, Any]) -> LinearConstraints:
        """Position rows (no ``path`` in the context) or timing rows along ``context["path"]``.

        Context keys (see :class:`psmkit.ConstraintSet`): ``grid``, ``model``,
        ``phase_axes``, ``x_range``, ``start``, ``goal``, ``start_energy``, and for
        the timing stage ``path``.
        """
        model = context["model"]
        robot = self.robot_for(model.joint_names)
        start, goal = context.get("start"), context.get("goal")
        if self.enabled["position"]:
            for pose, what in ((start, "the start pose"), (goal, "the goal pose")):
                if pose is not None:
                    robot.check_range(pose, what)
        limits = self._planning_limits(robot, start, goal)
        x_range = tuple(context["x_range"])
        grid = np.asarray(context["grid"], dtype=float)
        if "path" not in context:
            return self._position_rows(space, robot, limits, grid, context, x_range)
        grid = np.unique(np.concatenate([[x_range[0]], grid]))
        return self._timing_rows(space, robot, limits, grid, context, x_range)

    def _empty(self, n_params: int, x_range: tuple[float, float]) -> RobotLimitRows:
        return RobotLimitRows(np.zeros((0, n_params)), np.zeros(0), np.zeros(0), [], self.name, x_range=x_range)

    def _position_rows(self, space, robot, limits, grid, context, x_range) -> RobotLimitRows:
        if not self.enabled["position"] or grid.size == 0:
            return self._empty(space.n_params, x_range)
        V = np.asarray(context["phase_axes"], dtype=float)
        if V.shape != (robot.n_joints, robot.n_joints):
            raise ConfigError(f"robot_limits: the phase axes have shape {V.shape}, expected {(robot.n_joints,) * 2}")
        lateral = [space.model_map("position", dim, grid)[0] for dim in range(robot.n_joints - 1)]
        blocks, lower, upper, labels, joints, phases, bounds = [], [], [], [], [], [], []
        for j, joint in enumerate(robot.joint_names):
            A = sum(V[j, i + 1] * lateral[i] for i in range(robot.n_joints - 1))
            offset = V[j, 0] * grid
            blocks.append(A)
            lower.append(limits["lower"][j] - offset)
            upper.append(limits["upper"][j] - offset)
            labels += [f"position {joint} in [{limits['lower'][j]:.4g}, {limits['upper'][j]:.4g}] rad at x={x:.6g}" for x in grid]
            joints += [joint] * grid.size
            phases.append(grid)
            bounds.append(np.full(grid.size, 0.5 * (limits["upper"][j] - limits["lower"][j])))
        return RobotLimitRows(
            np.vstack(blocks), np.concatenate(lower), np.concatenate(upper), labels, self.name,
            kinds=["position"] * len(labels), joints=joints, phases=np.concatenate(phases),
            limits=np.concatenate(bounds), x_range=x_range,
        )

    def path_coefficients(self, robot: RobotModel, q: np.ndarray, dq: np.ndarray, d2q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``tau = a u + b xdot^2 + g`` along a path: a, b, g of shape (m, n) from ``rnea``.

        Parameters
        ----------
        q, dq, d2q : arrays, shape (m, n)
            Joint positions [rad] and their first and second phase derivatives.
        """
        zero = np.zeros_like(q)
        g = robot.inverse_dynamics(q, zero, zero)
        a = robot.inverse_dynamics(q, zero, dq) - g
        b = robot.inverse_dynamics(q, dq, d2q) - g
        return a, b, g

    def _timing_rows(self, space, robot, limits, grid, context, x_range) -> RobotLimitRows:
        path = context["path"]
        A_u, _ = space.model_map("effort", None, grid)
        A_E, b_E = space.model_map("kinetic_energy", None, grid)
        if grid.size == 0 or not any(self.enabled[k] for k in ("velocity", "acceleration", "torque")):
            return self._empty(A_u.shape[1], x_range)
        q, dq, d2q = path(grid)
        blocks, lower, upper, labels, kinds, joints, phases, bounds = [], [], [], [], [], [], [], []

        def add(kind, j, A, low, high, keep, limit):
            joint = robot.joint_names[j]
            blocks.append(A[keep])
            lower.append(low[keep])
            upper.append(high[keep])
            labels.extend(f"{kind} {joint} <= {limit:.4g} {UNITS[kind]} at x={x:.6g}" for x in grid[keep])
            kinds.extend([kind] * int(keep.sum()))
            joints.extend([joint] * int(keep.sum()))
            phases.append(grid[keep])
            bounds.append(np.full(int(keep.sum()), limit))

        every = np.ones(grid.size, dtype=bool)
        if self.enabled["velocity"]:
            for j in range(robot.n_joints):
                vmax = limits["velocity"][j]
                keep = (np.abs(dq[:, j]) > _FLAT) & np.isfinite(vmax)
                if keep.any():
                    cap = vmax**2 / np.maximum(dq[:, j] ** 2, _FLAT**2)
                    add("velocity", j, A_E, np.full(grid.size, -np.inf), cap - b_E, keep, vmax)
        if self.enabled["acceleration"]:
            for j in range(robot.n_joints):
                amax = limits["acceleration"][j]
                if np.isfinite(amax):
                    A = d2q[:, j, None] * A_E + dq[:, j, None] * A_u
                    offset = d2q[:, j] * b_E
                    add("acceleration", j, A, -amax - offset, amax - offset, every, amax)
        if self.enabled["torque"]:
            self._check_holds(robot, limits, path, x_range, context.get("start_energy", 0.0))
            a, b, g = self.path_coefficients(robot, q, dq, d2q)
            for j in range(robot.n_joints):
                tmax = limits["torque"][j]
                if np.isfinite(tmax):
                    A = a[:, j, None] * A_u + b[:, j, None] * A_E
                    offset = b[:, j] * b_E + g[:, j]
                    add("torque", j, A, -tmax - offset, tmax - offset, every, tmax)
        if not blocks:
            return self._empty(A_u.shape[1], x_range)
        return RobotLimitRows(
            np.vstack(blocks), np.concatenate(lower), np.concatenate(upper), labels, self.name,
            kinds=kinds, joints=joints, phases=np.concatenate(phases), limits=np.concatenate(bounds), x_range=x_range,
        )

    def _check_holds(self, robot, limits, path, x_range, start_energy: float) -> None:
        """Raise :class:`InfeasibleError` if gravity alone at the goal (or a start at rest) exceeds a torque limit.

        No timing can help there: the arm rests at the goal under the terminal law.
        """
        at_rest = start_energy <= 0
        poses = [(x_range[1], "holding the goal pose", 100)] + ([(x_range[0], "holding the start pose", 0)] if at_rest else [])
        for x, what, percent in poses:
            q = path(np.array([x]))[0]
            g = robot.gravity(q)[0]
            over = np.flatnonzero(np.abs(g) > limits["torque"])
            if over.size:
                j = int(over[np.argmax(np.abs(g[over]) / limits["torque"][over])])
                allowed = float(limits["torque"][j])
                raise InfeasibleError(
                    f"robot_limits: {what} needs {abs(g[j]):.4g} N m of gravity torque at {robot.joint_names[j]}, "
                    f"more than the {allowed:.4g} N m allowed (its torque limit {allowed / (1 - self.margin):.4g} N m "
                    f"less the {100 * self.margin:g}% margin; short by {abs(g[j]) - allowed:.3g} N m) at x={x:.4g} "
                    f"({percent}% of the movement); no timing can meet it: raise torque_scale, lower margin, "
                    "or choose a pose the robot can hold"
                )

    # -- what the PSM asks besides rows --------------------------------------------------------
    def timing_scale(self, context: dict[str, Any]) -> float:
        """The largest ``lambda <= 1`` with the plan's timing scaled by it within every timing limit.

        ``E -> lambda E`` and ``u -> lambda u`` scale joint speeds by
        ``sqrt(lambda)`` and the dynamic part of accelerations and torques by
        ``lambda``; gravity does not scale (a gravity torque beyond the limit is
        left to the timing QP, which then reports it).
        """
        robot = self.robot_for(context["model"].joint_names)
        limits = self._planning_limits(robot, context.get("start"), context.get("goal"))
        grid = np.asarray(context["grid"], dtype=float)
        energy, effort = np.asarray(context["energy"], dtype=float), np.asarray(context["effort"], dtype=float)
        q, dq, d2q = context["path"](grid)
        ratios = [1.0]
        with np.errstate(divide="ignore", invalid="ignore"):
            if self.enabled["velocity"]:
                speed2 = energy[:, None] * dq**2
                ratios.append(float(np.nanmin(np.where(speed2 > 0, limits["velocity"] ** 2 / speed2, np.inf))))
            if self.enabled["acceleration"]:
                accel = np.abs(d2q * energy[:, None] + dq * effort[:, None])
                ratios.append(float(np.nanmin(np.where(accel > 0, limits["acceleration"] / accel, np.inf))))
            if self.enabled["torque"]:
                a, b, g = self.path_coefficients(robot, q, dq, d2q)
                dynamic = a * effort[:, None] + b * energy[:, None]
                room = np.where(dynamic > 0, limits["torque"] - g, limits["torque"] + g)
                ratio = np.where((np.abs(dynamic) > 0) & (room > 0), room / np.abs(dynamic), np.inf)
                ratios.append(float(np.nanmin(ratio)))
        return float(min(ratios))

    def terminal_limits(self, goal: np.ndarray, joint_names: Sequence[str]) -> dict[str, np.ndarray]:
        """Speed and acceleration bounds (shape (n,) each) for the PD that holds ``goal``.

        The acceleration bound also keeps ``|M(goal) qdd + g(goal)|`` within
        the torque limits (the PD works near rest at the goal). The stopping
        profile before it follows the plan's own braking, which the timing rows
        bound, so these bounds never cut it short.
        """
        robot = self.robot_for(joint_names)
        limits = self._planning_limits(robot, None, None)
        n = robot.n_joints
        velocity = limits["velocity"] if self.enabled["velocity"] else np.full(n, np.inf)
        acceleration = limits["acceleration"] if self.enabled["acceleration"] else np.full(n, np.inf)
        if self.enabled["torque"]:
            goal = np.asarray(goal, dtype=float)
            room = limits["torque"] - np.abs(robot.gravity(goal))
            M = np.abs(robot.mass_matrix(goal))
            base = np.where(np.isfinite(acceleration), acceleration, robot.acceleration_limit)
            demand = M @ base
            factor = np.min(np.where(demand > 0, np.maximum(room, 0.0) / demand, np.inf))
            acceleration = np.minimum(acceleration, min(factor, 1.0) * base)
        return {"velocity": np.asarray(velocity, dtype=float), "acceleration": np.asarray(acceleration, dtype=float)}

    # -- verification --------------------------------------------------------------------
    def verify(self, trajectory: Trajectory) -> LimitReport:
        """Peak-to-limit fractions of a rolled-out trajectory for the enforced limits (see :func:`limit_report`)."""
        robot = self.robot_for(trajectory.joint_names)
        kinds = tuple(k for k in KINDS if self.enabled[k])
        return limit_report(trajectory, robot, kinds=kinds, limits=self.enforced_limits(robot), source=self.name)

    def __repr__(self) -> str:
        on = ", ".join(k for k in KINDS if self.enabled[k]) or "none"
        spec = self.robot_spec
        robot = self._robot.name if self._robot is not None else spec.get("name", "robot") if isinstance(spec, Mapping) else str(spec)
        return f"RobotLimits(robot={robot!r}, limits=[{on}], scales={self.scales}, margin={self.margin})"


def limit_report(
    trajectory: Trajectory,
    robot: Any,
    kinds: Sequence[str] = KINDS,
    limits: Mapping[str, np.ndarray] | None = None,
    source: str = "robot_limits",
) -> LimitReport:
    """Peak value of each joint and limit kind over a trajectory, as a fraction of the limit.

    Works for any trajectory (e.g. one reproduced without ``robot_limits``).
    Torques are ``rnea(q, qd, qdd)`` at every sample but the last, like the
    accelerations (the last command is never applied). The position fraction is
    ``|q - middle| / half-width`` of the joint range (1 at either end).

    Parameters
    ----------
    trajectory : Trajectory
        ``t`` (T,), ``q``, ``qd``, ``qdd`` (T, n).
    robot : RobotModel, name, path or description
    kinds : limit kinds to report
    limits : the limits to compare with (default: the robot's own)

    Returns
    -------
    LimitReport
        ``peaks[joint][kind]``: ``peak`` (the signed value with the largest
        magnitude; for position the joint angle itself), ``limit`` (for position
        the range end it approaches), ``fraction``, ``time``, ``unit``; for
        position also ``lower``, ``upper`` and ``margin`` (the smallest distance
        [rad] to either end of the range over the motion).
    """
    robot = load_robot(robot, trajectory.joint_names)
    limits = dict(robot.limits() if limits is None else limits)
    unknown = set(kinds) - set(KINDS)
    if unknown:
        raise ConfigError(f"unknown limit kinds {sorted(unknown)}; known: {list(KINDS)}")
    q, qd, qdd = trajectory.q, trajectory.qd, trajectory.qdd
    # an acceleration (and its torque) is applied over the step after its sample: the last
    # sample's is never applied, so it does not count (a rollout's holds its settled command)
    applied = slice(0, max(len(trajectory.t) - 1, 1))
    values: dict[str, np.ndarray] = {"velocity": qd, "acceleration": qdd[applied]}
    if "torque" in kinds:
        values["torque"] = robot.inverse_dynamics(q[applied], qd[applied], qdd[applied])
    peaks: dict[str, dict[str, dict[str, Any]]] = {}
    for j, joint in enumerate(robot.joint_names):
        peaks[joint] = {}
        for kind in kinds:
            if kind == "position":
                middle = 0.5 * (limits["upper"][j] + limits["lower"][j])
                half = 0.5 * (limits["upper"][j] - limits["lower"][j])
                ratio = np.abs(q[:, j] - middle) / half
                k = int(np.argmax(ratio))
                limit = float(limits["upper"][j] if q[k, j] >= middle else limits["lower"][j])
                peak = float(q[k, j])
            else:
                limit = float(limits[kind][j])
                ratio = np.abs(values[kind][:, j]) / limit
                k = int(np.argmax(ratio))
                peak = float(values[kind][k, j])
            fraction = float(ratio[k])
            peaks[joint][kind] = {"peak": peak, "limit": limit, "fraction": fraction, "time": float(trajectory.t[k]), "unit": UNITS[kind]}
            if kind == "position":
                margin = float(np.min(np.minimum(q[:, j] - limits["lower"][j], limits["upper"][j] - q[:, j])))
                peaks[joint][kind].update(lower=float(limits["lower"][j]), upper=float(limits["upper"][j]), margin=margin)
    return LimitReport(source, robot.name, peaks, trajectory.duration)


def register(registry: Any) -> None:
    """Register the constraint set."""
    registry.add_constraint(RobotLimits)
