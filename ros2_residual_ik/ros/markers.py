"""RViz markers of an IK answer (visualization_msgs/MarkerArray on ~/markers): the target
pose, the reached tip pose, the error between them and a text, coloured by the answer's
error code. Every marker is in the robot's base frame, in namespace ``residual_ik``, and
is replaced by the next answer's."""
from __future__ import annotations

import numpy as np
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from ..model.transforms import matrix_to_pose
from .codes import NO_IK_SOLUTION, SUCCESS

NAMESPACE = "residual_ik"
TARGET, REACHED, ERROR_LINE, TEXT = range(4)

COLOURS = {"success": (0.1, 0.8, 0.2), "no_solution": (1.0, 0.55, 0.0),
           "refused": (0.9, 0.1, 0.1)}


def colour_of(code: int, alpha: float = 1.0) -> ColorRGBA:
    """Green for SUCCESS, orange for NO_IK_SOLUTION, red for every other code."""
    key = "success" if code == SUCCESS else "no_solution" if code == NO_IK_SOLUTION \
        else "refused"
    r, g, b = COLOURS[key]
    return ColorRGBA(r=r, g=g, b=b, a=alpha)


def _set_pose(marker: Marker, T: np.ndarray) -> None:
    position, quat = matrix_to_pose(T)
    p, o = marker.pose.position, marker.pose.orientation
    p.x, p.y, p.z = (float(v) for v in position)
    o.x, o.y, o.z, o.w = (float(v) for v in quat)


def answer_markers(frame: str, stamp, code: int, label: str, target: np.ndarray | None,
                   reached: np.ndarray | None, scale: float = 0.1) -> MarkerArray:
    """Markers of one answer. ``target`` and ``reached`` are 4x4 poses in ``frame`` (None
    when unknown: that marker is deleted). The arrows point along each pose's x axis."""
    out = MarkerArray()

    def marker(mid: int, kind: int) -> Marker:
        m = Marker()
        m.header.frame_id = frame
        m.header.stamp = stamp
        m.ns, m.id, m.type, m.action = NAMESPACE, mid, kind, Marker.ADD
        m.pose.orientation.w = 1.0
        out.markers.append(m)
        return m

    for mid, T, alpha in ((TARGET, target, 1.0), (REACHED, reached, 0.5)):
        m = marker(mid, Marker.ARROW)
        if T is None:
            m.action = Marker.DELETE
            continue
        _set_pose(m, T)
        m.scale.x, m.scale.y, m.scale.z = scale, 0.12 * scale, 0.12 * scale
        m.color = colour_of(code, alpha)
    line = marker(ERROR_LINE, Marker.LINE_LIST)
    if target is None or reached is None:
        line.action = Marker.DELETE
    else:
        line.points = [Point(x=float(a), y=float(b), z=float(c))
                       for a, b, c in (reached[:3, 3], target[:3, 3])]
        line.scale.x = 0.02 * scale
        line.color = colour_of(code)
    text = marker(TEXT, Marker.TEXT_VIEW_FACING)
    anchor = target if target is not None else reached
    if anchor is not None:
        text.pose.position.x, text.pose.position.y, text.pose.position.z = (
            float(anchor[0, 3]), float(anchor[1, 3]), float(anchor[2, 3] + 0.6 * scale))
    text.scale.z = 0.3 * scale
    text.color = colour_of(code)
    text.text = label
    return out


COLLISION_NAMESPACE = "residual_ik_collision"
OBSTACLE_NAMESPACE = "residual_ik_obstacles"
_RED = (0.9, 0.1, 0.1)
_GREY = (0.6, 0.6, 0.65)


def _shape_marker(m: Marker, shape) -> bool:
    """Marker type and scale of a collision shape; False for a mesh (drawn as its
    bounding box)."""
    from ..model import collision as c
    if isinstance(shape, c.Box):
        m.type = Marker.CUBE
        m.scale.x, m.scale.y, m.scale.z = (float(v) for v in shape.size)
    elif isinstance(shape, c.Sphere):
        m.type = Marker.SPHERE
        m.scale.x = m.scale.y = m.scale.z = 2.0 * shape.radius
    elif isinstance(shape, (c.Cylinder, c.Capsule, c.Cone)):
        m.type = Marker.CYLINDER
        m.scale.x = m.scale.y = 2.0 * shape.radius
        m.scale.z = shape.length + (2.0 * shape.radius if isinstance(shape, c.Capsule)
                                    else 0.0)
    else:
        v = np.asarray(shape.vertices, dtype=float)
        lo, hi = v.min(axis=0), v.max(axis=0)
        m.type = Marker.CUBE
        m.scale.x, m.scale.y, m.scale.z = (float(x) for x in np.maximum(hi - lo, 1e-3))
        return False
    return True


def world_markers(frame: str, stamp, obstacles, contact=None) -> MarkerArray:
    """The world's obstacles (grey; red when in ``contact``), replacing the last set."""
    from ..model.collision import Mesh
    out = MarkerArray()
    clear = Marker()
    clear.header.frame_id, clear.header.stamp = frame, stamp
    clear.ns, clear.action = OBSTACLE_NAMESPACE, Marker.DELETEALL
    out.markers.append(clear)
    hit = {contact.first, contact.second} if contact is not None else set()
    k = 0
    for item in obstacles:
        for shape, pose in item.parts:
            m = Marker()
            m.header.frame_id, m.header.stamp = frame, stamp
            m.ns, m.id, m.action = OBSTACLE_NAMESPACE, k, Marker.ADD
            k += 1
            T = item.pose @ pose
            if isinstance(shape, Mesh):
                v = np.asarray(shape.vertices, dtype=float)
                T = T.copy()
                T[:3, 3] = T[:3, :3] @ (0.5 * (v.min(axis=0) + v.max(axis=0))) + T[:3, 3]
            _shape_marker(m, shape)
            _set_pose(m, T)
            r, g, b = _RED if f"obstacle:{item.id}" in hit else _GREY
            m.color = ColorRGBA(r=r, g=g, b=b, a=0.6)
            m.text = item.id
            out.markers.append(m)
    return out


def contact_markers(frame: str, stamp, model, q, contact) -> MarkerArray:
    """The two links (or link and obstacle) of ``contact`` at ``q``: a red sphere around
    each link's collision geometry (its bounding sphere); none when ``contact`` is None."""
    out = MarkerArray()
    clear = Marker()
    clear.header.frame_id, clear.header.stamp = frame, stamp
    clear.ns, clear.action = COLLISION_NAMESPACE, Marker.DELETEALL
    out.markers.append(clear)
    if contact is None:
        return out
    for k, (centre, radius) in enumerate(model.link_spheres(q, (contact.first,
                                                                   contact.second))):
        m = Marker()
        m.header.frame_id, m.header.stamp = frame, stamp
        m.ns, m.id, m.type, m.action = COLLISION_NAMESPACE, k, Marker.SPHERE, Marker.ADD
        m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(v) for v in centre)
        m.pose.orientation.w = 1.0
        m.scale.x = m.scale.y = m.scale.z = 2.0 * radius
        m.color = ColorRGBA(r=_RED[0], g=_RED[1], b=_RED[2], a=0.5)
        out.markers.append(m)
    return out
