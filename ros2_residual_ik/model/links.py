"""Named links of a robot and MoveIt-style goal constraints on them, without ROS.

A link is rigidly attached to one frame of the chain: the base (index -1), the moving
frame of joint k (index k, what ``Robot.fk(q, all_frames=True)[k]`` gives) or, for the tip
frame, the last joint's moving frame with the tip transform. ``LinkTable`` maps names to
(frame index, fixed offset from that frame). A robot read from a URDF knows every link on
its chain and every link hanging from one of them by fixed joints only (a camera mount, a
flange, a tool centre point); one from DH parameters knows its base and tip frames.

Also here: joint limits narrowed by MoveIt's JointConstraints (``narrowed``), and the
checks of PositionConstraint regions and OrientationConstraint tolerances on a pose.
"""
from __future__ import annotations

import copy
import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError
from .robot import Robot

BASE = -1


@dataclass(frozen=True)
class Link:
    name: str
    frame: int                # BASE, or the index of a joint's moving frame
    offset: np.ndarray        # 4x4 from that frame to the link


def rigid_links(xml_text: str, base_link: str, joint_names: Sequence[str],
                base_transform: np.ndarray | None = None) -> dict[str, Link]:
    """The links of a URDF rigidly attached to the chain whose moving joints are
    ``joint_names`` (in order, from ``base_link``): the child link of each moving joint,
    the base link, and every link below one of them through fixed joints only.
    ``base_transform`` is the robot file's base_xyz/base_rpy (the chain's first origin is
    premultiplied by it)."""
    from .urdf import FIXED, _children, _fixed_origin, _tree_joint
    try:
        root = ET.fromstring(xml_text)
    except ET.ParseError as exc:
        raise ConfigError(f"the URDF is not valid XML: {exc}", "robot_description") from exc
    below: dict[str, list] = {}
    child_of: dict[str, object] = {}
    for element in _children(root, "joint"):
        j = _tree_joint(element)
        if j is not None:
            below.setdefault(j.parent, []).append(j)
            child_of[j.name] = j
    base = np.eye(4) if base_transform is None else np.asarray(base_transform, float)
    anchors = {base_link: Link(base_link, BASE, base)}
    for k, name in enumerate(joint_names):
        j = child_of.get(name)
        if j is not None:
            anchors[j.child] = Link(j.child, k, np.eye(4))
    table: dict[str, Link] = {}
    for link in anchors.values():
        stack = [link]
        while stack:
            current = stack.pop()
            if current.name in table:
                continue
            table[current.name] = current
            for j in below.get(current.name, []):
                if j.type == FIXED and j.child not in anchors:
                    stack.append(Link(j.child, current.frame,
                                      current.offset @ _fixed_origin(j)))
    return table


class LinkTable:
    """The links of ``robot`` by name: its ``links`` (a URDF robot's rigid links), then
    the base and tip frames, which every robot has (the tip frame is where the solver's
    tip transform puts it, also when a tool transform moves it off the URDF link)."""

    def __init__(self, robot: Robot):
        self.robot = robot
        links = dict(getattr(robot, "links", None) or {})
        links[robot.base_frame] = Link(robot.base_frame, BASE, np.eye(4))
        links[robot.tip_frame] = Link(robot.tip_frame, robot.n - 1, robot.tip)
        self.links = links
        self.joint_names = robot.joint_names
        self.joint_index = {name: i for i, name in enumerate(self.joint_names)}
        self._tip_offsets = {name: np.linalg.solve(robot.tip, link.offset)
                             for name, link in links.items() if link.frame == robot.n - 1}

    def __contains__(self, name: str) -> bool:
        return name in self.links

    def names(self) -> list[str]:
        return sorted(self.links)

    def pose(self, name: str, frames: np.ndarray) -> np.ndarray:
        """The link's pose in the base frame, from ``frames`` = robot.fk(q, all_frames=True)."""
        link = self.links[name]
        return link.offset if link.frame == BASE else frames[link.frame] @ link.offset

    def tip_offset(self, name: str) -> np.ndarray | None:
        """The 4x4 from the tip frame to the link when it moves rigidly with the tip (the
        tip itself: identity), else None."""
        return self._tip_offsets.get(name)


def narrowed(robot: Robot, lower: np.ndarray, upper: np.ndarray) -> Robot:
    """A copy of ``robot`` with the joint limits ``lower``/``upper`` (within the robot's
    own; a continuous joint given finite bounds becomes limited for this copy). The
    copy shares the chain; only the limit arrays differ."""
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    r = copy.copy(robot)
    r.lower, r.upper = lower.copy(), upper.copy()
    r.limited = np.isfinite(r.lower) & np.isfinite(r.upper)
    r.has_continuous = not bool(np.all(r.limited))
    r.mid = np.where(r.limited, 0.5 * (np.where(r.limited, r.lower, 0)
                                       + np.where(r.limited, r.upper, 0)), 0.0)
    r._J = np.empty_like(robot._J)
    r._draw_low = np.where(r.limited, r.lower, -np.pi)
    r._draw_span = np.where(r.limited, r.upper, np.pi) - r._draw_low
    # the same collision model (the geometry does not depend on the limits), built once
    r.collision_loader = lambda: robot.collision
    return r


# -- goal constraints -----------------------------------------------------------------
BOX, SPHERE, CYLINDER, CONE = 1, 2, 3, 4        # shape_msgs/SolidPrimitive's types
XYZ_EULER_ANGLES, ROTATION_VECTOR = 0, 1         # OrientationConstraint.parameterization


def primitive_error(kind: int, dimensions: Sequence[float]) -> str | None:
    """Why a SolidPrimitive cannot be a constraint region (None: it can)."""
    need = {BOX: 3, SPHERE: 1, CYLINDER: 2}
    if kind not in need:
        return (f"a region of SolidPrimitive type {kind}; only BOX (1), SPHERE (2) and "
                "CYLINDER (3) are supported")
    dims = list(dimensions)
    if len(dims) < need[kind]:
        return f"a SolidPrimitive of type {kind} needs {need[kind]} dimensions, got {len(dims)}"
    if not all(math.isfinite(d) and d >= 0 for d in dims[:need[kind]]):
        return f"SolidPrimitive dimensions must be finite and >= 0, got {dims}"
    return None


def inside_primitive(kind: int, dimensions: Sequence[float], pose: np.ndarray,
                     point: np.ndarray) -> bool:
    """Whether ``point`` (base frame) lies in the primitive placed at ``pose`` (base
    frame): a BOX of sizes x y z, a SPHERE of radius r, a CYLINDER of height h and radius
    r along its z axis, each centred on its pose."""
    local = np.linalg.solve(pose, np.append(point, 1.0))[:3]
    d = dimensions
    if kind == BOX:
        return bool(np.all(np.abs(local) <= 0.5 * np.asarray(d[:3], float)))
    if kind == SPHERE:
        return bool(np.linalg.norm(local) <= d[0])
    if kind == CYLINDER:
        return bool(abs(local[2]) <= 0.5 * d[0] and math.hypot(local[0], local[1]) <= d[1])
    raise ValueError(f"unsupported primitive {kind}")


def orientation_errors(R_target: np.ndarray, R_link: np.ndarray,
                       parameterization: int) -> np.ndarray:
    """The three angles MoveIt compares with an OrientationConstraint's absolute axis
    tolerances: of R_targetᵀ R_link as intrinsic x-y-z Euler angles (the middle one in
    [-pi/2, pi/2]), or as a rotation vector."""
    R = R_target.T @ R_link
    if parameterization == ROTATION_VECTOR:
        cos = max(-1.0, min(1.0, 0.5 * (np.trace(R) - 1.0)))
        angle = math.acos(cos)
        axis = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
        s = np.linalg.norm(axis)
        if angle < 1e-9:
            return 0.5 * axis
        if s < 1e-9:                           # angle ~ pi: the axis from R + I
            B = 0.5 * (R + np.eye(3))
            k = int(np.argmax(np.diag(B)))
            axis = B[:, k] / math.sqrt(max(B[k, k], 1e-300))
            return angle * axis / np.linalg.norm(axis)
        return angle * axis / s
    # R = Rx(a) Ry(b) Rz(c)
    b = math.asin(max(-1.0, min(1.0, R[0, 2])))
    a = math.atan2(-R[1, 2], R[2, 2])
    c = math.atan2(-R[0, 1], R[0, 0])
    return np.array([a, b, c])
