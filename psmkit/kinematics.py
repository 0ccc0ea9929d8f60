"""Vector inverse kinematics of the arm from skin markers (the arm joint convention, docs/data.md).

Marker trajectories in, the 4-D arm joint space out: three shoulder angles
and the elbow, plus the thorax's tilt from vertical. The functions work on
plain arrays and need no dataset plugin, so any marker source can use them::

    from psmkit.kinematics import arm_kinematics
    arm = arm_kinematics(markers)          # dict of Plug-in Gait names -> (T, 3)
    arm.q, arm.trunk_tilt, arm.side

Notation
--------
T : number of frames
f, L, u : the thorax frame's forward, lateral and up axes (unit vectors in
    lab coordinates). ``L`` points away from the body on the moving side.
d : upper-arm unit vector, shoulder -> elbow, shape (T, 3)
w : forearm unit vector, elbow -> wrist, shape (T, 3)
q : arm angles [rad], shape (T, 4), columns :data:`ARM_JOINTS`

Frame and handedness
--------------------
``thorax_frame`` returns, per frame, the 3x3 matrix whose columns are
``f, L, u`` in lab coordinates. ``up = mid(C7, CLAV) - mid(T10, STRN)``;
the lateral axis is the cross product of the thorax diagonals,
``(STRN - C7) x (CLAV - T10)``, which points to the subject's right, made
normal to ``up``; ``f = up x right`` points forward. For a right arm
``L = right``, so the columns ``(f, L, u)`` are a *left*-handed set in the
lab (a right-handed ``(f, L, u)`` would put ``f`` backwards); for a left arm
``L = left`` and they are right-handed. That is the mirroring: a left arm
and its mirror image, a right arm, have the same components on ``(f, L, u)``
and therefore the same angles. Every angle below is computed from those
components, never from lab-frame cross products.

Angles (components on ``f, L, u``)
----------------------------------
Neutral pose: upper arm hanging (``d = -u``), forearm forward (``w = f``
with the elbow at 90 deg). ``d = R_f(q1) R_L(q2) (-u)`` and

- ``q1 = atan2(d.L, -d.u)``: abduction, + away from the body;
- ``q2 = asin(d.f)``: flexion, + forward, - backward (extension);
- ``q3``: humeral rotation, the angle of ``w`` projected on the plane normal
  to ``d``, measured from the rotated forward axis ``e = R_f(q1) R_L(q2) f``
  towards ``n = d x e`` (components), so that internal rotation (the
  forearm of a hanging arm swinging towards the belly) is +;
- ``q4 = acos(d.w)``: elbow flexion, 0 with the elbow straight.

Over time ``q1`` and ``q3`` are unwrapped (no 2*pi jumps). The convention is
singular with the upper arm straight forward or back (``|q2| = 90 deg``); ``q3``
is ill-conditioned with a straight elbow.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from psmkit.errors import ConfigError, DimensionMismatchError

__all__ = [
    "ARM_JOINTS",
    "SIDES",
    "MARKER_ROLES",
    "PLUG_IN_GAIT_NAMES",
    "ArmKinematics",
    "thorax_frame",
    "to_thorax",
    "angles_from_vectors",
    "arm_angles",
    "arm_vectors",
    "arm_elevation",
    "trunk_tilt",
    "trunk_lean",
    "wrist_travel",
    "detect_side",
    "mirror_markers",
    "arm_kinematics",
    "markers_from_angles",
]

#: Joint names and order of the arm convention.
ARM_JOINTS: tuple[str, ...] = (
    "shoulder_abduction",
    "shoulder_flexion",
    "shoulder_int_rotation",
    "elbow_flexion",
)

#: Arm sides; ``L`` of the thorax frame points to this side.
SIDES: tuple[str, ...] = ("right", "left")

#: Marker roles the IK needs: the four thorax markers, then per side
#: shoulder, elbow and the two wrist markers (``R``/``L`` prefix).
MARKER_ROLES: tuple[str, ...] = (
    "C7", "T10", "CLAV", "STRN",
    "RSHO", "RELB", "RWRA", "RWRB",
    "LSHO", "LELB", "LWRA", "LWRB",
)  # fmt: skip

#: Default marker names for the roles: Vicon Plug-in Gait, where role and name agree.
PLUG_IN_GAIT_NAMES: dict[str, str] = {role: role for role in MARKER_ROLES}

_TINY = 1e-12


def _as_points(values: np.ndarray, what: str) -> np.ndarray:
    points = np.asarray(values, dtype=float)
    if points.ndim == 1:
        points = points[None, :]
    if points.ndim != 2 or points.shape[1] != 3:
        raise DimensionMismatchError(f"{what} must have shape (T, 3), got {np.shape(values)}")
    return points


def _unit(vectors: np.ndarray, what: str) -> np.ndarray:
    norms = np.linalg.norm(vectors, axis=-1, keepdims=True)
    if np.any(norms < _TINY):
        frame = int(np.argmax(norms.ravel() < _TINY))
        raise DimensionMismatchError(
            f"{what} has zero length at frame {frame}; two markers coincide (an occlusion "
            "stored as zeros?). Fill marker gaps before the inverse kinematics"
        )
    return vectors / norms


def _check_side(side: str) -> str:
    if side not in SIDES:
        raise ConfigError(f"side must be one of {SIDES}, got {side!r}")
    return side


def thorax_frame(
    c7: np.ndarray,
    t10: np.ndarray,
    clav: np.ndarray,
    strn: np.ndarray,
    side: str = "right",
) -> np.ndarray:
    """The thorax frame per frame, from the four trunk markers.

    Parameters
    ----------
    c7, t10, clav, strn : arrays, shape (T, 3)
        Marker positions in lab coordinates (any length unit).
    side : {"right", "left"}
        The moving arm; the lateral axis ``L`` points to it.

    Returns
    -------
    frame : array, shape (T, 3, 3)
        ``frame[t][:, 0] = f`` (forward), ``frame[t][:, 1] = L`` (lateral, to
        ``side``), ``frame[t][:, 2] = u`` (up), unit vectors in lab
        coordinates. Orthonormal; its determinant is -1 for a right arm and
        +1 for a left arm (see the module docstring).
    """
    side = _check_side(side)
    c7, t10, clav, strn = (
        _as_points(p, name)
        for p, name in ((c7, "C7"), (t10, "T10"), (clav, "CLAV"), (strn, "STRN"))
    )
    if not (c7.shape == t10.shape == clav.shape == strn.shape):
        raise DimensionMismatchError(
            f"thorax markers disagree in shape: C7 {c7.shape}, T10 {t10.shape}, "
            f"CLAV {clav.shape}, STRN {strn.shape}"
        )
    up = _unit(
        0.5 * (c7 + clav) - 0.5 * (t10 + strn), "thorax up axis mid(C7, CLAV) - mid(T10, STRN)"
    )
    right = np.cross(strn - c7, clav - t10)
    right = right - np.sum(right * up, axis=1, keepdims=True) * up
    right = _unit(right, "thorax lateral axis (STRN - C7) x (CLAV - T10)")
    forward = np.cross(up, right)
    lateral = right if side == "right" else -right
    return np.stack([forward, lateral, up], axis=2)


def to_thorax(frame: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """Components of lab vectors on the thorax axes ``(f, L, u)``.

    Parameters
    ----------
    frame : array, shape (T, 3, 3)
        From :func:`thorax_frame`.
    vectors : array, shape (T, 3)
        Lab-frame vectors.

    Returns
    -------
    array, shape (T, 3)
        ``(v.f, v.L, v.u)`` per frame.
    """
    vectors = _as_points(vectors, "vectors")
    if frame.shape != (vectors.shape[0], 3, 3):
        raise DimensionMismatchError(
            f"frame must have shape ({vectors.shape[0]}, 3, 3) to match the vectors, got {frame.shape}"
        )
    return np.einsum("tij,ti->tj", frame, vectors)


def _rotated_axes(q1: np.ndarray, q2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``d = R_f(q1) R_L(q2) (-u)`` and ``e = R_f(q1) R_L(q2) f`` in (f, L, u) components."""
    c1, s1, c2, s2 = np.cos(q1), np.sin(q1), np.cos(q2), np.sin(q2)
    d = np.stack([s2, s1 * c2, -c1 * c2], axis=-1)
    e = np.stack([c2, -s1 * s2, c1 * s2], axis=-1)
    return d, e


def angles_from_vectors(d: np.ndarray, w: np.ndarray, unwrap: bool = True) -> np.ndarray:
    """Arm angles from upper-arm and forearm directions in thorax components.

    Parameters
    ----------
    d, w : arrays, shape (T, 3)
        Upper-arm (shoulder -> elbow) and forearm (elbow -> wrist) vectors as
        components on ``(f, L, u)``; any length, they are normalised.
    unwrap : bool
        Remove 2*pi jumps of ``q1`` and ``q3`` along the time axis.

    Returns
    -------
    q : array, shape (T, 4)
        ``shoulder_abduction, shoulder_flexion, shoulder_int_rotation,
        elbow_flexion`` [rad].
    """
    d = _unit(_as_points(d, "upper-arm vector d"), "upper-arm vector d")
    w = _unit(_as_points(w, "forearm vector w"), "forearm vector w")
    if d.shape != w.shape:
        raise DimensionMismatchError(f"d {d.shape} and w {w.shape} must have the same shape")
    q1 = np.arctan2(d[:, 1], -d[:, 2])
    q2 = np.arcsin(np.clip(d[:, 0], -1.0, 1.0))
    _, e = _rotated_axes(q1, q2)
    n = np.cross(d, e)
    w_normal = w - np.sum(w * d, axis=1, keepdims=True) * d
    q3 = np.arctan2(np.sum(w_normal * n, axis=1), np.sum(w_normal * e, axis=1))
    q4 = np.arccos(np.clip(np.sum(d * w, axis=1), -1.0, 1.0))
    if unwrap:
        q1 = np.unwrap(q1)
        q3 = np.unwrap(q3)
    return np.stack([q1, q2, q3, q4], axis=1)


def arm_angles(
    frame: np.ndarray,
    shoulder: np.ndarray,
    elbow: np.ndarray,
    wrist: np.ndarray,
    unwrap: bool = True,
) -> np.ndarray:
    """Arm angles of the convention from marker positions.

    Parameters
    ----------
    frame : array, shape (T, 3, 3)
        Thorax frame from :func:`thorax_frame` for the same side.
    shoulder, elbow, wrist : arrays, shape (T, 3)
        Lab positions of the shoulder (SHO), elbow (ELB) and wrist (the
        midpoint of WRA and WRB) markers.
    unwrap : bool
        Remove 2*pi jumps of ``q1`` and ``q3`` over time.

    Returns
    -------
    q : array, shape (T, 4)
        Angles [rad] in the order of :data:`ARM_JOINTS`.
    """
    shoulder, elbow, wrist = (
        _as_points(p, name)
        for p, name in ((shoulder, "shoulder"), (elbow, "elbow"), (wrist, "wrist"))
    )
    d = to_thorax(frame, elbow - shoulder)
    w = to_thorax(frame, wrist - elbow)
    return angles_from_vectors(d, w, unwrap=unwrap)


def arm_vectors(angles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Forward kinematics of the convention: unit arm vectors from angles.

    Parameters
    ----------
    angles : array, shape (T, 4) or (4,)
        ``q1..q4`` [rad] in the order of :data:`ARM_JOINTS`.

    Returns
    -------
    d, w : arrays, shape (T, 3) (or (3,) for one pose)
        Upper-arm and forearm unit vectors as components on ``(f, L, u)``.
        ``angles_from_vectors(d, w)`` returns ``angles`` wherever the
        convention is regular (``|q2| < pi/2``, ``0 < q4 < pi``).
    """
    angles = np.asarray(angles, dtype=float)
    single = angles.ndim == 1
    angles = np.atleast_2d(angles)
    if angles.shape[1] != 4:
        raise DimensionMismatchError(f"angles must have shape (T, 4), got {angles.shape}")
    q1, q2, q3, q4 = angles.T
    d, e = _rotated_axes(q1, q2)
    n = np.cross(d, e)
    radial = np.cos(q3)[:, None] * e + np.sin(q3)[:, None] * n
    w = np.cos(q4)[:, None] * d + np.sin(q4)[:, None] * radial
    return (d[0], w[0]) if single else (d, w)


def arm_elevation(angles: np.ndarray) -> np.ndarray:
    """Elevation of the upper arm from hanging, ``acos(-d.u) = acos(cos q1 cos q2)`` [rad].

    Parameters
    ----------
    angles : array, shape (T, 4)

    Returns
    -------
    array, shape (T,)
        0 with the arm hanging, pi/2 with it horizontal (in any direction).
    """
    angles = np.atleast_2d(np.asarray(angles, dtype=float))
    return np.arccos(np.clip(np.cos(angles[:, 0]) * np.cos(angles[:, 1]), -1.0, 1.0))


def trunk_tilt(
    frame: np.ndarray, vertical: np.ndarray | tuple[float, float, float] = (0.0, 0.0, 1.0)
) -> np.ndarray:
    """Angle of the thorax up axis from the lab vertical [rad].

    Parameters
    ----------
    frame : array, shape (T, 3, 3)
        From :func:`thorax_frame`.
    vertical : array, shape (3,)
        The lab's up direction (z up in Vicon labs).

    Returns
    -------
    array, shape (T,)
        0 upright; it grows with a lean in any direction.
    """
    vertical = np.asarray(vertical, dtype=float)
    vertical = vertical / np.linalg.norm(vertical)
    return np.arccos(np.clip(frame[:, :, 2] @ vertical, -1.0, 1.0))


def trunk_lean(frame: np.ndarray, vertical: np.ndarray | tuple[float, float, float] = (0.0, 0.0, 1.0)) -> np.ndarray:
    """The thorax's lean from vertical, split into forward and sideways [rad].

    The thorax up axis ``u`` against the lab vertical ``z``, measured along the
    horizontal forward and lateral axes of the thorax at the first sample (so it
    does not depend on where the person faces in the lab): forward
    ``atan2(u.f0, u.z)`` (+ forward) and sideways ``atan2(-u.L0, u.z)`` (+ away
    from the moving arm; L points to the moving side).

    Parameters
    ----------
    frame : array, shape (T, 3, 3)
        From :func:`thorax_frame` (columns f, L, u).

    Returns
    -------
    array, shape (T, 2)
        Sagittal and frontal lean [rad].
    """
    vertical = np.asarray(vertical, dtype=float)
    vertical = vertical / np.linalg.norm(vertical)
    forward, lateral, up = frame[0, :, 0], frame[0, :, 1], frame[:, :, 2]
    forward = forward - (forward @ vertical) * vertical
    lateral = lateral - (lateral @ vertical) * vertical
    forward = forward / np.linalg.norm(forward)
    lateral = lateral / np.linalg.norm(lateral)
    height = up @ vertical
    return np.column_stack([np.arctan2(up @ forward, height), np.arctan2(-(up @ lateral), height)])


def _path_length(points: np.ndarray, visible: np.ndarray) -> float:
    steps = np.linalg.norm(np.diff(points, axis=0), axis=1)
    both = visible[1:] & visible[:-1]
    return float(np.sum(steps[both]))


def wrist_travel(markers: Mapping[str, np.ndarray], side: str) -> float:
    """Path length of one side's wrist (the longer of the WRA and WRB paths), same unit as the markers.

    Frames where a marker is occluded (NaN or exactly (0, 0, 0)) are left out.
    """
    prefix = "R" if _check_side(side) == "right" else "L"
    lengths = [0.0]
    for role in (f"{prefix}WRA", f"{prefix}WRB"):
        if role in markers:
            points = _as_points(markers[role], role)
            visible = np.all(np.isfinite(points), axis=1) & np.any(points != 0.0, axis=1)
            lengths.append(_path_length(np.nan_to_num(points), visible))
    return max(lengths)


def detect_side(markers: Mapping[str, np.ndarray]) -> str:
    """The moving arm: the side whose wrist travels further.

    Parameters
    ----------
    markers : mapping of role to array, shape (T, 3)
        At least one wrist marker of each side (``RWRA``/``RWRB``, ``LWRA``/``LWRB``).

    Returns
    -------
    "right" or "left"
    """
    right, left = wrist_travel(markers, "right"), wrist_travel(markers, "left")
    if right == 0.0 and left == 0.0:
        raise DimensionMismatchError(
            "cannot detect the moving side: no visible wrist marker moves on either side"
        )
    return "right" if right >= left else "left"


def mirror_markers(markers: Mapping[str, np.ndarray], axis: int = 1) -> dict[str, np.ndarray]:
    """Mirror image of a recording: the lab ``axis`` negated and left/right markers swapped.

    A right-arm recording mirrored this way is a left-arm recording with the
    same anatomical angles. Names starting with ``R``/``L`` followed by an
    upper-case letter swap sides (``RSHO`` <-> ``LSHO``); others keep their name.
    """
    mirrored: dict[str, np.ndarray] = {}
    for name, values in markers.items():
        points = np.array(values, dtype=float, copy=True)
        points[..., axis] *= -1.0
        if len(name) > 1 and name[0] in "RL" and name[1].isupper():
            name = ("L" if name[0] == "R" else "R") + name[1:]
        mirrored[name] = points
    return mirrored


@dataclass(frozen=True)
class ArmKinematics:
    """The arm joint space of one recording.

    Attributes
    ----------
    q : array, shape (T, 4)
        Arm angles [rad], columns :data:`ARM_JOINTS`.
    trunk_tilt : array, shape (T,)
        Thorax up axis from the lab vertical [rad].
    elevation : array, shape (T,)
        Upper-arm elevation from hanging [rad].
    side : str
        The arm the angles describe (``right`` or ``left``).
    frame : array, shape (T, 3, 3)
        The thorax frame (columns f, L, u).
    """

    q: np.ndarray
    trunk_tilt: np.ndarray
    elevation: np.ndarray
    side: str
    frame: np.ndarray


def arm_kinematics(
    markers: Mapping[str, np.ndarray],
    side: str = "auto",
    vertical: np.ndarray | tuple[float, float, float] = (0.0, 0.0, 1.0),
) -> ArmKinematics:
    """Marker trajectories to the arm joint space (the loaders' IK step).

    Parameters
    ----------
    markers : mapping of role to array, shape (T, 3)
        Gap-free positions keyed by :data:`MARKER_ROLES` names (C7, T10, CLAV,
        STRN and the moving side's SHO, ELB, WRA, WRB; both wrists for
        ``side="auto"``).
    side : {"auto", "right", "left"}
        The moving arm, or ``auto`` to pick the wrist that travels further.
    vertical : array, shape (3,)
        The lab's up direction, for the trunk tilt.

    Returns
    -------
    ArmKinematics
    """
    if side == "auto":
        side = detect_side(markers)
    side = _check_side(side)
    prefix = "R" if side == "right" else "L"
    needed = (
        "C7",
        "T10",
        "CLAV",
        "STRN",
        f"{prefix}SHO",
        f"{prefix}ELB",
        f"{prefix}WRA",
        f"{prefix}WRB",
    )
    missing = [role for role in needed if role not in markers]
    if missing:
        raise DimensionMismatchError(
            f"the {side} arm's IK needs markers {missing}, which are not given"
        )
    frame = thorax_frame(markers["C7"], markers["T10"], markers["CLAV"], markers["STRN"], side=side)
    wrist = 0.5 * (
        _as_points(markers[f"{prefix}WRA"], "WRA") + _as_points(markers[f"{prefix}WRB"], "WRB")
    )
    q = arm_angles(frame, markers[f"{prefix}SHO"], markers[f"{prefix}ELB"], wrist)
    return ArmKinematics(
        q=q,
        trunk_tilt=trunk_tilt(frame, vertical),
        elevation=arm_elevation(q),
        side=side,
        frame=frame,
    )


#: Trunk and shoulder marker positions [m] of :func:`markers_from_angles` in its
#: body frame (x forward, y left, z up, origin between the hips).
_BODY_MARKERS: dict[str, tuple[float, float, float]] = {
    "C7": (-0.07, 0.0, 0.45),
    "CLAV": (0.07, 0.0, 0.40),
    "T10": (-0.09, 0.0, 0.15),
    "STRN": (0.09, 0.0, 0.18),
    "RSHO": (0.0, -0.18, 0.42),
    "LSHO": (0.0, 0.18, 0.42),
}


def markers_from_angles(
    angles: np.ndarray,
    side: str = "right",
    body_rotation: np.ndarray | None = None,
    body_position: np.ndarray | tuple[float, float, float] = (0.0, 0.0, 1.0),
    upper_arm: float = 0.30,
    forearm: float = 0.25,
    wrist_width: float = 0.06,
    scale: float = 1.0,
) -> dict[str, np.ndarray]:
    """Synthetic marker trajectories of a person whose arm moves through ``angles``.

    The inverse of :func:`arm_kinematics` (up to skin-marker effects, which
    it does not model): a rigid thorax carrying C7, T10, CLAV, STRN and both
    shoulders, the moving arm posed by the convention, the other arm hanging.
    For tests, examples and fixture files with known angles.

    Parameters
    ----------
    angles : array, shape (T, 4)
        Moving arm's angles [rad] (:data:`ARM_JOINTS`).
    side : {"right", "left"}
        The moving arm.
    body_rotation : array, shape (3, 3) or (T, 3, 3), optional
        Orientation of the body in the lab (columns: body forward, left, up),
        e.g. a trunk lean; default upright, facing lab +x.
    body_position : array, shape (3,) or (T, 3)
        Lab position [m] of the body origin.
    upper_arm, forearm, wrist_width : float
        Segment lengths and wrist marker spacing [m].
    scale : float
        Output unit per metre (1000 for millimetres).

    Returns
    -------
    dict of role to array, shape (T, 3)
        :data:`MARKER_ROLES` positions in lab coordinates.
    """
    side = _check_side(side)
    angles = np.atleast_2d(np.asarray(angles, dtype=float))
    n_frames = angles.shape[0]
    d, w = arm_vectors(angles)
    lateral_sign = -1.0 if side == "right" else 1.0  # L in body coordinates is -y for a right arm
    to_body = np.array([1.0, lateral_sign, 1.0])
    d_body, w_body = d * to_body, w * to_body
    prefix, other = ("R", "L") if side == "right" else ("L", "R")
    body: dict[str, np.ndarray] = {
        name: np.broadcast_to(np.asarray(offset), (n_frames, 3)).copy()
        for name, offset in _BODY_MARKERS.items()
    }
    elbow = body[f"{prefix}SHO"] + upper_arm * d_body
    wrist = elbow + forearm * w_body
    across = np.cross(w_body, np.array([0.0, 0.0, 1.0]))
    weak = np.linalg.norm(across, axis=1) < 0.3
    across[weak] = np.cross(w_body[weak], np.array([1.0, 0.0, 0.0]))
    across /= np.linalg.norm(across, axis=1, keepdims=True)
    body[f"{prefix}ELB"] = elbow
    body[f"{prefix}WRA"] = wrist + 0.5 * wrist_width * across
    body[f"{prefix}WRB"] = wrist - 0.5 * wrist_width * across
    hanging_elbow = body[f"{other}SHO"] + upper_arm * np.array([0.0, 0.0, -1.0])
    hanging_wrist = hanging_elbow + forearm * np.array([0.2, 0.0, -0.98])
    body[f"{other}ELB"] = hanging_elbow
    body[f"{other}WRA"] = hanging_wrist + np.array([0.0, 0.5 * wrist_width, 0.0])
    body[f"{other}WRB"] = hanging_wrist - np.array([0.0, 0.5 * wrist_width, 0.0])
    rotation = np.eye(3) if body_rotation is None else np.asarray(body_rotation, dtype=float)
    rotation = np.broadcast_to(rotation, (n_frames, 3, 3))
    position = np.broadcast_to(np.asarray(body_position, dtype=float), (n_frames, 3))
    return {
        role: scale * (np.einsum("tij,tj->ti", rotation, body[role]) + position)
        for role in MARKER_ROLES
    }
