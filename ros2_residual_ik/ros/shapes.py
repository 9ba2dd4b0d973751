"""shape_msgs and the obstacle messages as the core's collision shapes and obstacles
(model/collision.py). Used by the ~/obstacles world and by MoveIt's CollisionObject."""
from __future__ import annotations

import numpy as np
from shape_msgs.msg import SolidPrimitive

from ..errors import ConfigError
from ..model import collision
from .codes import INVALID_GOAL_CONSTRAINTS, RequestError
from .conversions import matrix_from_pose

# SolidPrimitive dimensions: the index constants of shape_msgs
_KINDS = {SolidPrimitive.BOX: "box", SolidPrimitive.SPHERE: "sphere",
          SolidPrimitive.CYLINDER: "cylinder", SolidPrimitive.CONE: "cone"}
MAX_MESH_VERTICES = 100_000


def shape_of_primitive(p: SolidPrimitive):
    """The collision shape of a SolidPrimitive (BOX, SPHERE, CYLINDER, CONE). Raises
    RequestError INVALID_GOAL_CONSTRAINTS for another type or bad dimensions."""
    kind = _KINDS.get(p.type)
    if kind is None:
        raise RequestError(INVALID_GOAL_CONSTRAINTS,
                           f"SolidPrimitive type {p.type} is not supported (BOX=1, "
                           "SPHERE=2, CYLINDER=3, CONE=4)")
    d = list(p.dimensions)
    if kind == "box":
        dims = d[:3] if len(d) >= 3 else d
    elif kind == "sphere":
        dims = d[:1]
    else:   # CYLINDER_HEIGHT = 0, CYLINDER_RADIUS = 1 (CONE the same)
        dims = [d[1], d[0]] if len(d) >= 2 else d
    try:
        return collision.shape_from_values(kind, dims, "primitive")
    except ConfigError as exc:
        raise RequestError(INVALID_GOAL_CONSTRAINTS, str(exc)) from None


def shape_of_mesh(m) -> collision.Mesh:
    """A shape_msgs/Mesh (checked as its convex hull)."""
    if len(m.vertices) > MAX_MESH_VERTICES:
        raise RequestError(INVALID_GOAL_CONSTRAINTS, f"mesh of {len(m.vertices)} vertices; "
                           f"at most {MAX_MESH_VERTICES}")
    v = np.array([[p.x, p.y, p.z] for p in m.vertices], dtype=float).reshape(-1, 3)
    t = np.array([list(tri.vertex_indices) for tri in m.triangles],
                 dtype=np.int64).reshape(-1, 3)
    shape = collision.Mesh(v, t)
    try:
        collision._coal_geometry(shape)       # refuses a degenerate mesh here
    except ConfigError as exc:
        raise RequestError(INVALID_GOAL_CONSTRAINTS, str(exc)) from None
    return shape


def _pose(pose, what: str) -> np.ndarray:
    try:
        T, _ = matrix_from_pose(pose)
    except Exception as exc:      # InvalidTargetError: NaN, zero quaternion
        raise RequestError(INVALID_GOAL_CONSTRAINTS, f"{what}: {exc}") from None
    return T


def obstacle_of_parts(oid: str, frame_pose: np.ndarray, primitives, primitive_poses,
                      meshes, mesh_poses) -> collision.Obstacle:
    """An Obstacle at ``frame_pose`` (its frame in the base frame) with the shapes and
    their poses in that frame; one pose per shape (a missing pose list means identity)."""
    parts = []
    for kind, shapes, poses, convert in (("primitive", primitives, primitive_poses,
                                          shape_of_primitive),
                                         ("mesh", meshes, mesh_poses, shape_of_mesh)):
        if poses and len(poses) != len(shapes):
            raise RequestError(INVALID_GOAL_CONSTRAINTS,
                               f"obstacle {oid!r}: {len(shapes)} {kind}s but {len(poses)} "
                               "poses")
        for k, shape in enumerate(shapes):
            T = _pose(poses[k], f"obstacle {oid!r} {kind} {k}") if poses else np.eye(4)
            parts.append((convert(shape), T))
    if not parts:
        raise RequestError(INVALID_GOAL_CONSTRAINTS, f"obstacle {oid!r} has no shape")
    return collision.Obstacle(oid, tuple(parts), frame_pose)
