"""Robot descriptions for the ``robot`` config group: URDF models read with Pinocchio.

This is the only psmkit module that imports Pinocchio (``pin``). Everything
else sees a :class:`RobotModel`: joint limits as arrays and inverse dynamics
as a callable ``inverse_dynamics(q, v, a)``, all in the *demonstration's*
joint coordinates and order.

A robot is described by a name, a mapping or a path::

    load_robot("arm4")                     # the shipped 4-DoF arm (robots/arm4.urdf)
    load_robot("panda")                    # a preset over example-robot-data
    load_robot("path/to/my_arm.urdf")      # any URDF; joint_map defaults to identity
    load_robot({"source": "example_robot_data", "model": "ur5",
                "joint_map": {"shoulder_abduction": "shoulder_pan_joint", ...},
                "acceleration_limit": 10.0})

Description keys (the same as ``conf/robot/*.yaml``)
-----------------------------------------------------
name : str
    A label (and, alone or with overrides, a key of :data:`ROBOTS`).
source : {"psmkit", "example_robot_data", "urdf"}
    Where the URDF comes from: a file shipped in ``psmkit_plugins/robots``
    (key ``urdf``), a robot of the ``example-robot-data`` package (key
    ``model``: a name of :data:`EXAMPLE_ROBOTS` or a path relative to its
    ``robots/`` folder), or any file (key ``urdf``: a path).
joint_map : mapping
    Demonstration joint -> robot joint, either a name or
    ``{joint: name, sign: +1 or -1, offset: rad}`` for
    ``q_robot = offset + sign * q_demo``. Default: the identity on the
    robot's own joint names.
acceleration_limit : float or mapping
    [rad/s^2] per joint (a number for all, or by demonstration or robot
    joint name); URDF carries none. Default :data:`DEFAULT_ACCELERATION_LIMIT`.
locked : mapping, optional
    Robot joint -> value [rad or m] for joints the demonstration does not
    drive; the others are held at Pinocchio's neutral value, or at the
    middle of their range when neutral lies outside it.
position_limits : mapping, optional
    Robot joint -> [lower, upper] that narrows the URDF range (e.g. a
    range of motion a therapist allows); it can never widen it.

Conventions
-----------
Torques are the generalised forces of the mapped robot joints, ``tau =
M(q) qdd + C(q, qd) qd + g(q)``, expressed per demonstration joint
(``tau_demo = sign * tau_robot``), in N m (N for a prismatic joint). The
locked joints' torques are not limited here.
"""

from __future__ import annotations

import importlib.metadata
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from psmkit.errors import ConfigError

__all__ = [
    "ROBOTS",
    "EXAMPLE_ROBOTS",
    "DEFAULT_ACCELERATION_LIMIT",
    "RobotModelError",
    "JointRangeError",
    "JointMapping",
    "RobotModel",
    "load_robot",
    "example_robot_data_dir",
    "shipped_urdf",
]

#: [rad/s^2] when a description gives no acceleration limit.
DEFAULT_ACCELERATION_LIMIT = 10.0

#: Folder of the URDF files shipped with psmkit.
ROBOT_DIR = Path(__file__).resolve().parent / "robots"

#: Robot names of the ``example-robot-data`` package, as paths under its ``robots/`` folder.
EXAMPLE_ROBOTS: dict[str, str] = {
    "ur3": "ur_description/urdf/ur3_robot.urdf",
    "ur5": "ur_description/urdf/ur5_robot.urdf",
    "ur10": "ur_description/urdf/ur10_robot.urdf",
    "panda": "panda_description/urdf/panda.urdf",
}

_ARM = ("shoulder_abduction", "shoulder_flexion", "shoulder_int_rotation", "elbow_flexion")

#: Built-in robot descriptions; ``conf/robot/<name>.yaml`` holds the same (a test checks it).
ROBOTS: dict[str, dict[str, Any]] = {
    "arm4": {
        "name": "arm4",
        "source": "psmkit",
        "urdf": "arm4.urdf",
        "joint_map": {joint: joint for joint in _ARM},
        "acceleration_limit": 10.0,
        "payload_kg": 0.5,  # the published payload, at the hand
        "payload_frame": None,
    },
    "ur5": {
        "name": "ur5",
        "source": "example_robot_data",
        "model": "ur5",
        "joint_map": {
            "shoulder_abduction": "shoulder_pan_joint",
            "shoulder_flexion": "shoulder_lift_joint",
            "shoulder_int_rotation": "elbow_joint",
            "elbow_flexion": "wrist_1_joint",
        },
        "acceleration_limit": 10.0,
        "payload_kg": 0.0,
        "payload_frame": None,
    },
    "panda": {
        "name": "panda",
        "source": "example_robot_data",
        "model": "panda",
        "joint_map": {
            "shoulder_abduction": "panda_joint1",
            "shoulder_flexion": "panda_joint2",
            "shoulder_int_rotation": "panda_joint3",
            # The Panda's elbow bends the other way: its range is [-3.07, -0.07] rad.
            "elbow_flexion": {"joint": "panda_joint4", "sign": -1},
        },
        "acceleration_limit": 10.0,
        "payload_kg": 0.0,
        "payload_frame": None,
    },
}

_SOURCES = ("psmkit", "example_robot_data", "urdf")
_KEYS = {
    "name", "source", "urdf", "model", "joint_map", "acceleration_limit", "locked", "position_limits",
    "payload_kg", "payload_frame",
}


class RobotModelError(ConfigError):
    """A robot description is invalid: unknown robot, missing file, or a joint that does not exist."""


class JointRangeError(RobotModelError):
    """A pose the robot should reach lies outside its joint range."""


@dataclass(frozen=True)
class JointMapping:
    """One demonstration joint driving one robot joint: ``q_robot = offset + sign * q_demo``."""

    demo_joint: str
    robot_joint: str
    sign: float = 1.0
    offset: float = 0.0


def example_robot_data_dir() -> Path:
    """The installed ``share/example-robot-data/robots`` folder (under the cmeel prefix).

    Raises :class:`RobotModelError` when the ``example-robot-data`` package is not installed.
    """
    try:
        distribution = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError as error:
        raise RobotModelError(
            "the example-robot-data package is not installed; `pip install example-robot-data` "
            "to use its robots by name"
        ) from error
    marker = "share/example-robot-data/robots/"
    for file in distribution.files or ():
        text = str(file).replace("\\", "/")
        if marker in text:
            root = text[: text.index(marker) + len(marker)]
            return Path(str(distribution.locate_file(root)))
    raise RobotModelError(
        f"example-robot-data {distribution.version} is installed but holds no {marker} folder"
    )


def shipped_urdf(file_name: str) -> Path:
    """A URDF shipped with psmkit (``psmkit_plugins/robots/<file_name>``)."""
    path = ROBOT_DIR / file_name
    if not path.is_file():
        available = sorted(p.name for p in ROBOT_DIR.glob("*.urdf"))
        raise RobotModelError(f"psmkit ships no robot file {file_name!r}; available: {available}")
    return path


def _resolve_description(spec: Any) -> dict[str, Any]:
    if isinstance(spec, str | Path):
        text = str(spec)
        if text in ROBOTS:
            return {**ROBOTS[text], "joint_map": dict(ROBOTS[text]["joint_map"])}
        if text in EXAMPLE_ROBOTS:
            return {"name": text, "source": "example_robot_data", "model": text}
        if text.endswith(".urdf") or Path(text).is_file():
            return {"name": Path(text).stem, "source": "urdf", "urdf": text}
        raise RobotModelError(
            f"unknown robot {text!r}: give a built-in name {sorted(ROBOTS)}, an example-robot-data "
            f"name {sorted(EXAMPLE_ROBOTS)}, a path to a .urdf file, or a description mapping"
        )
    if isinstance(spec, Mapping):
        options = {str(k): v for k, v in dict(spec).items()}
        unknown = set(options) - _KEYS
        if unknown:
            raise RobotModelError(f"robot description: unknown keys {sorted(unknown)}; known: {sorted(_KEYS)}")
        name = options.get("name")
        has_file = any(key in options for key in ("source", "urdf", "model"))
        if name in ROBOTS and not has_file:
            return {**ROBOTS[name], **options}
        if "source" not in options:
            options["source"] = "example_robot_data" if "model" in options else "urdf"
        options.setdefault("name", Path(str(options.get("urdf") or options.get("model") or "robot")).stem)
        return options
    raise RobotModelError(f"a robot is a name, a URDF path or a description mapping, not {spec!r}")


def _urdf_path(description: dict[str, Any]) -> Path:
    source = description["source"]
    if source not in _SOURCES:
        raise RobotModelError(f"robot {description['name']!r}: source must be one of {_SOURCES}, got {source!r}")
    if source == "psmkit":
        return shipped_urdf(str(description.get("urdf", f"{description['name']}.urdf")))
    if source == "example_robot_data":
        model = description.get("model")
        if not model:
            raise RobotModelError(f"robot {description['name']!r}: source example_robot_data needs a 'model'")
        relative = EXAMPLE_ROBOTS.get(str(model), str(model))
        if not relative.endswith(".urdf"):
            raise RobotModelError(
                f"robot {description['name']!r}: example-robot-data model {model!r} is neither a known "
                f"name {sorted(EXAMPLE_ROBOTS)} nor a path to a .urdf under its robots/ folder"
            )
        path = example_robot_data_dir() / relative
    else:
        if not description.get("urdf"):
            raise RobotModelError(f"robot {description['name']!r}: source urdf needs a 'urdf' path")
        path = Path(str(description["urdf"])).expanduser()
    if not path.is_file():
        raise RobotModelError(f"robot {description['name']!r}: URDF file {str(path)!r} does not exist")
    return path


def _parse_mapping(demo_joint: str, value: Any) -> JointMapping:
    if isinstance(value, str):
        return JointMapping(demo_joint, value)
    if isinstance(value, Mapping) and "joint" in value:
        extra = set(value) - {"joint", "sign", "offset"}
        if extra:
            raise RobotModelError(f"joint_map[{demo_joint!r}]: unknown keys {sorted(extra)} (use joint, sign, offset)")
        sign = float(value.get("sign", 1.0))
        if sign not in (1.0, -1.0):
            raise RobotModelError(f"joint_map[{demo_joint!r}]: sign must be +1 or -1, got {sign}")
        return JointMapping(demo_joint, str(value["joint"]), sign, float(value.get("offset", 0.0)))
    raise RobotModelError(
        f"joint_map[{demo_joint!r}] must be a robot joint name or {{joint, sign, offset}}, got {value!r}"
    )


def _per_joint(value: Any, mappings: Sequence[JointMapping], what: str, robot: str) -> np.ndarray:
    """A scalar or a mapping by demonstration or robot joint name -> array in demonstration order."""
    if value is None:
        value = DEFAULT_ACCELERATION_LIMIT
    if isinstance(value, Mapping):
        out = []
        for m in mappings:
            if m.demo_joint in value:
                out.append(float(value[m.demo_joint]))
            elif m.robot_joint in value:
                out.append(float(value[m.robot_joint]))
            else:
                raise RobotModelError(f"robot {robot!r}: {what} has no value for joint {m.demo_joint!r}")
        known = {m.demo_joint for m in mappings} | {m.robot_joint for m in mappings}
        unknown = set(map(str, value)) - known
        if unknown:
            raise RobotModelError(f"robot {robot!r}: {what} names joints it does not drive: {sorted(unknown)}")
        array = np.array(out)
    else:
        array = np.full(len(mappings), float(value))
    if np.any(~(array > 0)):
        raise RobotModelError(f"robot {robot!r}: {what} must be positive, got {array.tolist()}")
    return array


class RobotModel:
    """A robot reduced to the joints a demonstration drives, with its limits and dynamics.

    Arrays are in the demonstration's joint order (:attr:`joint_names`) and
    coordinates (``q_demo``; see :class:`JointMapping`).

    Attributes
    ----------
    name : str
    urdf_path : Path
    joint_names : tuple of str, length n
        Demonstration joints, in order.
    mappings : tuple of JointMapping, length n
    lower, upper : arrays, shape (n,)
        Joint range [rad] in demonstration coordinates.
    velocity_limit : array, shape (n,)
        [rad/s]; ``inf`` where the URDF gives none.
    acceleration_limit : array, shape (n,)
        [rad/s^2], from the description (URDF carries none).
    torque_limit : array, shape (n,)
        [N m]; ``inf`` where the URDF gives none.
    locked : dict
        Robot joints held still, with their values.
    """

    def __init__(self, description: Any, joint_names: Sequence[str] | None = None) -> None:
        description = _resolve_description(description)
        self.name = str(description["name"])
        self.description = description
        self.urdf_path = _urdf_path(description)
        try:
            full = pin.buildModelFromUrdf(str(self.urdf_path))
        except (RuntimeError, ValueError) as error:
            raise RobotModelError(f"robot {self.name!r}: Pinocchio cannot read {self.urdf_path.name}: {error}") from error
        robot_joints = [str(n) for n in list(full.names)[1:]]
        raw_map = description.get("joint_map") or {j: j for j in robot_joints}
        mappings = [_parse_mapping(str(k), v) for k, v in dict(raw_map).items()]
        if joint_names is not None:
            joint_names = tuple(str(j) for j in joint_names)
            missing = [j for j in joint_names if j not in {m.demo_joint for m in mappings}]
            if missing:
                raise RobotModelError(
                    f"robot {self.name!r}: no robot joint is mapped for demonstration joint(s) {missing}; "
                    f"add them to joint_map (it maps {sorted(m.demo_joint for m in mappings)})"
                )
            extra = [m.demo_joint for m in mappings if m.demo_joint not in joint_names]
            if extra:
                raise RobotModelError(
                    f"robot {self.name!r}: joint_map maps {extra}, which the demonstrations do not have "
                    f"(their joints: {list(joint_names)})"
                )
            by_name = {m.demo_joint: m for m in mappings}
            mappings = [by_name[j] for j in joint_names]
        targets = [m.robot_joint for m in mappings]
        for m in mappings:
            if not full.existJointName(m.robot_joint):
                raise RobotModelError(
                    f"robot {self.name!r}: joint_map sends {m.demo_joint!r} to {m.robot_joint!r}, which "
                    f"{self.urdf_path.name} does not have; its joints are {robot_joints}"
                )
            joint = full.joints[full.getJointId(m.robot_joint)]
            if joint.nq != 1 or joint.nv != 1:
                raise RobotModelError(
                    f"robot {self.name!r}: joint {m.robot_joint!r} has {joint.nq} position coordinates; "
                    "only 1-DoF (revolute or prismatic) joints can be driven by a demonstration joint"
                )
        if len(set(targets)) != len(targets):
            raise RobotModelError(f"robot {self.name!r}: joint_map sends two demonstration joints to one robot joint")
        self.joint_names = tuple(m.demo_joint for m in mappings)
        self.mappings = tuple(mappings)
        self.locked = self._locked_values(full, set(targets), description.get("locked") or {})
        reference = pin.neutral(full)
        for joint, value in self.locked.items():
            reference[full.joints[full.getJointId(joint)].idx_q] = value
        lock_ids = [full.getJointId(j) for j in robot_joints if j not in targets]
        self.model = pin.buildReducedModel(full, lock_ids, reference) if lock_ids else full
        self.payload_kg, self.payload_frame = self._add_payload(description)
        self.data = self.model.createData()
        reduced_ids = [self.model.getJointId(t) for t in targets]
        self._index = np.array([self.model.joints[i].idx_q for i in reduced_ids])
        self._sign = np.array([m.sign for m in mappings])
        self._offset = np.array([m.offset for m in mappings])
        lower_r = np.asarray(self.model.lowerPositionLimit, dtype=float)[self._index]
        upper_r = np.asarray(self.model.upperPositionLimit, dtype=float)[self._index]
        narrowed = description.get("position_limits") or {}
        for joint, bounds in dict(narrowed).items():
            if joint not in targets:
                raise RobotModelError(f"robot {self.name!r}: position_limits names {joint!r}, not a driven robot joint")
            k = targets.index(joint)
            low, high = (float(b) for b in bounds)
            if not low < high:
                raise RobotModelError(f"robot {self.name!r}: position_limits[{joint!r}] = {bounds} is not an interval")
            lower_r[k], upper_r[k] = max(lower_r[k], low), min(upper_r[k], high)
        a = (lower_r - self._offset) * self._sign
        b = (upper_r - self._offset) * self._sign
        self.lower, self.upper = np.minimum(a, b), np.maximum(a, b)
        velocity = np.asarray(self.model.velocityLimit, dtype=float)[self._index]
        torque = np.asarray(self.model.effortLimit, dtype=float)[self._index]
        self.velocity_limit = np.where(velocity > 0, velocity, np.inf)
        self.torque_limit = np.where(torque > 0, torque, np.inf)
        self.acceleration_limit = _per_joint(description.get("acceleration_limit"), mappings, "acceleration_limit", self.name)
        self._reference = pin.neutral(self.model)

    # -- construction helpers ---------------------------------------------------------

    def _add_payload(self, description: Mapping[str, Any]) -> tuple[float, str | None]:
        """Add ``payload_kg`` as a point mass at ``payload_frame`` (default: the last link); return both."""
        value = description.get("payload_kg") or 0.0
        try:
            mass = float(value)
        except (TypeError, ValueError):
            raise RobotModelError(f"robot {self.name!r}: payload_kg must be a number of kg, got {value!r}") from None
        if not np.isfinite(mass) or mass < 0:
            raise RobotModelError(f"robot {self.name!r}: payload_kg must be finite and >= 0, got {value!r}")
        bodies = [f.name for f in self.model.frames if f.type == pin.FrameType.BODY]
        name = description.get("payload_frame") or bodies[-1]  # the URDF's last link: the hand or flange
        if mass == 0.0:
            return 0.0, None
        if not self.model.existFrame(str(name)):
            raise RobotModelError(f"robot {self.name!r}: payload_frame {name!r} is not a link of {self.urdf_path.name}; its links are {bodies}")
        frame = self.model.frames[self.model.getFrameId(str(name))]
        # a point mass at the frame's origin, in the frame of the joint that carries it
        point = pin.Inertia(mass, np.asarray(frame.placement.translation, dtype=float), np.zeros((3, 3)))
        self.model.inertias[frame.parentJoint] = self.model.inertias[frame.parentJoint] + point
        return mass, str(name)
    def _locked_values(self, full: Any, driven: set[str], configured: Mapping[str, Any]) -> dict[str, float]:
        names = [str(n) for n in list(full.names)[1:]]
        for joint in configured:
            if joint not in names:
                raise RobotModelError(f"robot {self.name!r}: locked joint {joint!r} does not exist; joints: {names}")
            if joint in driven:
                raise RobotModelError(f"robot {self.name!r}: joint {joint!r} is both driven and locked")
        neutral = pin.neutral(full)
        values: dict[str, float] = {}
        for joint in names:
            if joint in driven:
                continue
            model_joint = full.joints[full.getJointId(joint)]
            if model_joint.nq != 1:
                continue  # continuous or multi-DoF joints stay at Pinocchio's neutral
            i = model_joint.idx_q
            low, high = float(full.lowerPositionLimit[i]), float(full.upperPositionLimit[i])
            if joint in configured:
                value = float(configured[joint])
                if not low <= value <= high:
                    raise JointRangeError(
                        f"robot {self.name!r}: locked value {value:.4g} of {joint!r} lies outside its range "
                        f"[{low:.4g}, {high:.4g}]"
                    )
            else:
                value = float(neutral[i])
                if not low <= value <= high:
                    value = 0.5 * (low + high)
            values[joint] = value
        return values

    # -- coordinates ------------------------------------------------------------------
    @property
    def n_joints(self) -> int:
        """n."""
        return len(self.joint_names)

    def to_robot(self, q: np.ndarray) -> np.ndarray:
        """Reduced-model configurations for demonstration poses: shape (m, n) -> (m, nq)."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        out = np.tile(self._reference, (q.shape[0], 1))
        out[:, self._index] = self._offset + self._sign * q
        return out

    def _tangent(self, v: np.ndarray) -> np.ndarray:
        v = np.atleast_2d(np.asarray(v, dtype=float))
        out = np.zeros((v.shape[0], self.model.nv))
        out[:, self._index] = self._sign * v
        return out

    # -- dynamics ---------------------------------------------------------------------
    def inverse_dynamics(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """Joint torques ``M(q) a + C(q, v) v + g(q)`` by Pinocchio's ``rnea``.

        Parameters
        ----------
        q, v, a : arrays, shape (m, n) or (n,)
            Positions [rad], velocities [rad/s], accelerations [rad/s^2] of the demonstration joints.

        Returns
        -------
        tau : array, shape (m, n) (or (n,))
            Generalised forces of the driven joints [N m], in demonstration coordinates.
        """
        single = np.ndim(q) == 1
        qs, vs, as_ = self.to_robot(q), self._tangent(v), self._tangent(a)
        tau = np.empty((qs.shape[0], self.n_joints))
        for k in range(qs.shape[0]):
            tau[k] = pin.rnea(self.model, self.data, qs[k], vs[k], as_[k])[self._index]
        tau *= self._sign
        return tau[0] if single else tau

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """``g(q)`` [N m], shape like ``q``."""
        return self.inverse_dynamics(q, np.zeros_like(np.asarray(q, dtype=float)), np.zeros_like(np.asarray(q, dtype=float)))

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """``M(q)`` of the driven joints at one pose (shape (n,)), shape (n, n), demonstration coordinates."""
        full = pin.crba(self.model, self.data, self.to_robot(q)[0])
        full = np.triu(full) + np.triu(full, 1).T
        block = full[np.ix_(self._index, self._index)]
        return block * np.outer(self._sign, self._sign)

    # -- checks -----------------------------------------------------------------------
    def check_range(self, q: np.ndarray, what: str = "pose") -> None:
        """Raise :class:`JointRangeError` if any pose (shape (n,) or (m, n)) leaves the joint range."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        below = q < self.lower - 1e-9
        above = q > self.upper + 1e-9
        bad = np.flatnonzero(np.any(below | above, axis=0))
        if bad.size:
            j = int(bad[0])
            column = q[:, j]
            value = float(column.min() if below[:, j].any() else column.max())
            raise JointRangeError(
                f"{what}: {self.joint_names[j]} reaches {value:.4g} rad ({np.degrees(value):.1f} deg), outside "
                f"robot {self.name!r}'s range [{self.lower[j]:.4g}, {self.upper[j]:.4g}] rad "
                f"(joint {self.mappings[j].robot_joint!r}); choose another robot or joint_map "
                "(sign, offset), or a start and goal inside the range"
            )

    def check_demonstrations(self, demos: Sequence[Any]) -> None:
        """Raise :class:`JointRangeError` if a demonstration's range lies outside the joint range."""
        for demo in demos:
            if tuple(demo.joint_names) != self.joint_names:
                raise RobotModelError(
                    f"demonstration {demo.name!r} has joints {demo.joint_names}; robot {self.name!r} maps {self.joint_names}"
                )
            self.check_range(demo.q, f"demonstration {demo.name!r}")

    def limits(self) -> dict[str, np.ndarray]:
        """``{"lower", "upper", "velocity", "acceleration", "torque"}`` arrays, shape (n,) each."""
        return {
            "lower": self.lower.copy(),
            "upper": self.upper.copy(),
            "velocity": self.velocity_limit.copy(),
            "acceleration": self.acceleration_limit.copy(),
            "torque": self.torque_limit.copy(),
        }

    def __repr__(self) -> str:
        joints = ", ".join(f"{m.demo_joint}->{m.robot_joint}" for m in self.mappings)
        return f"RobotModel({self.name!r}, {self.urdf_path.name}, {joints}, locked={len(self.locked)})"


def load_robot(spec: Any, joint_names: Sequence[str] | None = None) -> RobotModel:
    """A :class:`RobotModel` from a name, URDF path, description mapping or an instance.

    With ``joint_names`` the model is ordered (and checked) for those demonstration joints.
    """
    if isinstance(spec, RobotModel):
        if joint_names is None or tuple(joint_names) == spec.joint_names:
            return spec
        return RobotModel(spec.description, joint_names)
    return RobotModel(spec, joint_names)
