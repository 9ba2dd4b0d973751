"""The collision model: the robot's link geometry and the world's obstacles, checked with
pinocchio and coal.

A URDF's collision geometry is read by pinocchio (``package://`` meshes resolved through
``package_dirs``), meshes become convex hulls at load (conservative, and 2-100x faster to
check than the triangles), primitives stay as they are. An SRDF's ``disable_collisions``
pairs are dropped, and so are adjacent links and links on one rigid body. A DH robot file
may give capsules per link instead. The model is shared; each thread checks with its own
``CollisionChecker``.
"""
from __future__ import annotations

import math
import os
import threading
import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

import numpy as np

from ..errors import ConfigError


class CollisionWarning(UserWarning):
    """Collision geometry that could not be used (a missing mesh, no geometry at all)."""


def _pin():
    import pinocchio
    return pinocchio


# -- shapes and obstacles ---------------------------------------------------------------
@dataclass(frozen=True)
class Box:
    size: tuple            # full extents along x, y, z [m]


@dataclass(frozen=True)
class Sphere:
    radius: float


@dataclass(frozen=True)
class Cylinder:
    radius: float
    length: float          # along z, centred on the origin


@dataclass(frozen=True)
class Capsule:
    radius: float
    length: float          # of the segment along z, centred on the origin


@dataclass(frozen=True)
class Cone:
    radius: float          # of the base
    length: float          # along z, centred on the origin


@dataclass(frozen=True, eq=False)
class Mesh:
    vertices: np.ndarray   # (k, 3)
    triangles: np.ndarray  # (m, 3) vertex indices


SHAPES = {"box": 3, "sphere": 1, "cylinder": 2, "capsule": 2, "cone": 2}


def shape_from_values(kind: str, size, where: str = "shape"):
    """A primitive from its name and dimensions: box [x, y, z], sphere [r], cylinder and
    capsule [r, length]; refuses missing, non-positive or non-finite dimensions."""
    if kind not in SHAPES:
        raise ConfigError(f"unknown shape {kind!r}; expected one of {', '.join(SHAPES)}",
                          where)
    try:
        v = [float(x) for x in (size if isinstance(size, (list, tuple, np.ndarray))
                                else [size])]
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{kind} dimensions must be numbers, got {size!r}", where) from exc
    if len(v) != SHAPES[kind] or not all(math.isfinite(x) and x > 0 for x in v):
        raise ConfigError(f"a {kind} needs {SHAPES[kind]} positive dimensions "
                          f"({_DIMS[kind]}), got {size!r}", where)
    if kind == "box":
        return Box(tuple(v))
    if kind == "sphere":
        return Sphere(v[0])
    return {"cylinder": Cylinder, "capsule": Capsule, "cone": Cone}[kind](v[0], v[1])


_DIMS = {"box": "x, y, z", "sphere": "radius", "cylinder": "radius, length",
         "capsule": "radius, length", "cone": "radius, length"}


def _coal_geometry(shape):
    import coal
    if isinstance(shape, Box):
        return coal.Box(*shape.size)
    if isinstance(shape, Sphere):
        return coal.Sphere(shape.radius)
    if isinstance(shape, Cylinder):
        return coal.Cylinder(shape.radius, shape.length)
    if isinstance(shape, Capsule):
        return coal.Capsule(shape.radius, shape.length)
    if isinstance(shape, Cone):
        return coal.Cone(shape.radius, shape.length)
    if isinstance(shape, Mesh):
        v = np.asarray(shape.vertices, dtype=float).reshape(-1, 3)
        t = np.asarray(shape.triangles, dtype=np.int64).reshape(-1, 3)
        if len(v) < 4 or not np.all(np.isfinite(v)) or len(t) == 0 \
                or t.min() < 0 or t.max() >= len(v):
            raise ConfigError("a mesh needs at least 4 finite vertices and triangles "
                              "indexing them", "mesh")
        bvh = coal.BVHModelOBBRSS()
        bvh.beginModel(len(t), len(v))
        bvh.addVertices(v)
        bvh.addTriangles(t)
        bvh.endModel()
        return _hull(bvh)
    raise TypeError(f"not a shape: {shape!r}")


def _hull(bvh):
    bvh.buildConvexHull(True, "Qt")
    return bvh.convex


def _bounding_radius(geometry) -> float:
    """Radius of a sphere about the geometry's own origin that holds it."""
    geometry.computeLocalAABB()
    box = geometry.aabb_local
    return float(np.linalg.norm(np.maximum(np.abs(box.min_), np.abs(box.max_))))


@dataclass(frozen=True, eq=False)
class Obstacle:
    """An object of the world: ``parts`` are (shape, 4x4 pose in the obstacle's frame),
    ``pose`` the obstacle's frame in the robot's base frame."""

    id: str
    parts: tuple
    pose: np.ndarray = field(default_factory=lambda: np.eye(4))

    def __post_init__(self):
        if not isinstance(self.id, str) or not self.id:
            raise ConfigError("an obstacle needs a non-empty id", "id")
        if not self.parts:
            raise ConfigError(f"obstacle {self.id!r} has no shape", self.id)
        for _shape, pose in self.parts:
            _check_pose(pose, f"obstacle {self.id!r}")
        _check_pose(self.pose, f"obstacle {self.id!r}")


def _check_pose(T, what):
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)) \
            or np.abs(T[:3, :3].T @ T[:3, :3] - np.eye(3)).max() > 1e-6:
        raise ConfigError(f"{what}: a pose must be a finite 4x4 rigid transform", what)


def obstacle(id: str, shape, pose=None) -> Obstacle:
    """An obstacle of one shape at ``pose`` (4x4, base frame; default identity)."""
    return Obstacle(id, ((shape, np.eye(4)),), np.eye(4) if pose is None
                    else np.asarray(pose, dtype=float))


class World:
    """The obstacles around the robot, safe to change from any thread. Every change
    bumps ``version``; checkers rebuild their copy when it moved."""

    def __init__(self):
        self._lock = threading.Lock()
        self._obstacles: dict[str, tuple] = {}   # id -> (Obstacle, coal geometries)
        self.version = 0

    def add(self, item: Obstacle) -> None:
        """Add ``item``, replacing an obstacle of the same id."""
        geometries = tuple(_coal_geometry(shape) for shape, _ in item.parts)
        with self._lock:
            self._obstacles[item.id] = (item, geometries)
            self.version += 1

    def append(self, item: Obstacle) -> None:
        """Add ``item``'s parts to the obstacle of its id (MoveIt's APPEND), or add it."""
        with self._lock:
            old = self._obstacles.get(item.id)
        if old is None:
            self.add(item)
            return
        base = old[0]
        inv = np.linalg.inv(base.pose)
        parts = base.parts + tuple((s, inv @ item.pose @ p) for s, p in item.parts)
        self.add(Obstacle(item.id, parts, base.pose))

    def move(self, id: str, pose) -> None:
        _check_pose(pose, f"obstacle {id!r}")
        with self._lock:
            if id not in self._obstacles:
                raise KeyError(f"no obstacle {id!r} (known: {', '.join(self._obstacles)})")
            item, geometries = self._obstacles[id]
            moved = Obstacle(item.id, item.parts, np.asarray(pose, dtype=float))
            self._obstacles[id] = (moved, geometries)
            self.version += 1

    def remove(self, id: str) -> bool:
        with self._lock:
            found = self._obstacles.pop(id, None) is not None
            self.version += found
            return found

    def clear(self) -> None:
        with self._lock:
            if self._obstacles:
                self._obstacles.clear()
                self.version += 1

    def snapshot(self) -> tuple:
        """(version, ((Obstacle, coal geometries), ...)) at one instant."""
        with self._lock:
            return self.version, tuple(self._obstacles.values())

    def obstacles(self) -> list[Obstacle]:
        return [item for item, _ in self.snapshot()[1]]

    def __len__(self):
        with self._lock:
            return len(self._obstacles)


# -- the robot's model -------------------------------------------------------------------
@dataclass(frozen=True)
class Contact:
    """Two things in collision: link names, or ``obstacle:<id>``."""

    first: str
    second: str

    def __str__(self):
        return f"{self.first} against {self.second}"


class CollisionModel:
    """The robot's geometry (``pinocchio.GeometryModel``) with the pairs to check, the
    map from the chain's joint values to pinocchio's configuration, and the ``world``.

    ``padding`` [m] is added to every check: two bodies closer than it collide.
    ``motion_step`` [m] bounds how far any point of the arm moves between two states a
    motion check takes (planning.first_collision; ``motion_samples`` for a straight
    joint path)."""

    def __init__(self, robot, model, geometry, links, q_index, offsets, base_placement,
                 padding=0.0, motion_step=None, source=""):
        if not (isinstance(padding, (int, float)) and math.isfinite(padding)
                and padding >= 0):
            raise ConfigError(f"must be a finite number >= 0 [m], got {padding!r}",
                              "collision.padding")
        self.robot_name = robot.name
        self.n = robot.n
        self.model = model
        self.geometry = geometry
        self.links = links                 # geometry index -> link name
        self.q_index = q_index             # chain joint -> (idx_q, nq)
        self.offsets = np.asarray(offsets, dtype=float)
        self.base_placement = base_placement   # pin.SE3 of the base frame in pin's world
        self.padding = float(padding)
        # a contact between two checked states needs a relative motion of more than
        # 2 x padding between them; without padding, 2 mm
        self.motion_step = float(motion_step) if motion_step is not None \
            else max(2.0 * self.padding, 0.002)
        self.source = source
        self.world = World()
        self.fixed = np.array([g.parentJoint == 0 for g in geometry.geometryObjects])
        self.reach = self._reach(robot)
        # per geometry, the chain joints that move it (its joint and the joint's
        # ancestors): two bodies move relative to each other only by the joints that
        # move one and not the other
        ids = [model.getJointId(name) if model.existJointName(name) else i + 1
               for i, name in enumerate(robot.joint_names)]
        self.moved_by = np.array([self._ancestors(g.parentJoint, ids)
                                  for g in geometry.geometryObjects], dtype=bool)
        from . import kinematics
        self._factor = np.where(robot.types == kinematics.PRISMATIC, 1.0, self.reach)

    # -- description ----------------------------------------------------------------------
    @property
    def pairs(self) -> list[tuple[str, str]]:
        return [(self.links[p.first], self.links[p.second])
                for p in self.geometry.collisionPairs]

    def __repr__(self):
        return (f"CollisionModel({self.robot_name!r}, {self.geometry.ngeoms} geometries, "
                f"{len(self.geometry.collisionPairs)} pairs, padding={self.padding:g}, "
                f"{len(self.world)} obstacles)")

    def configuration(self, q, out: np.ndarray | None = None) -> np.ndarray:
        """pinocchio's configuration for the chain's joint values ``q``; the joints off
        the chain (fingers) at their neutral values. ``out``: a vector this call fills
        (a checker's own, so no new array per check)."""
        maps = self.__dict__.get("_q_maps")
        if maps is None:      # once: index arrays instead of a loop per call
            one = np.array([nq == 1 for _, nq in self.q_index], dtype=bool)
            idx = np.array([i for i, _ in self.q_index], dtype=np.int64).reshape(-1)
            # the common chain: revolute/prismatic joints at consecutive indices
            block = slice(int(idx[0]), int(idx[0]) + len(idx)) if one.all() and len(idx) \
                and np.array_equal(idx, np.arange(idx[0], idx[0] + len(idx))) else None
            maps = self._q_maps = (_pin().neutral(self.model), block, bool(
                np.any(self.offsets)), one, idx[one], ~one, idx[~one])
        neutral, block, offset, one, at_one, two, at_two = maps
        if out is not None and block is not None:
            if offset:
                np.add(q, self.offsets, out=out[block])
            else:
                out[block] = q
            return out                  # the joints off the chain stay neutral in it
        qp = neutral.copy()
        if block is not None:
            qp[block] = q
            if offset:
                qp[block] += self.offsets
            return qp
        v = np.asarray(q, dtype=float).reshape(-1) + self.offsets
        qp[at_one] = v[one]
        qp[at_two] = np.cos(v[two])     # continuous joints: (cos, sin)
        qp[at_two + 1] = np.sin(v[two])
        return qp

    def _ancestors(self, joint: int, ids) -> list[bool]:
        chain = set()
        while joint != 0:
            chain.add(joint)
            joint = self.model.parents[joint]
        return [j in chain for j in ids]

    def _reach(self, robot):
        """Per chain joint, how far a point moved by it can be from its axis (revolute),
        bounded by the lengths beyond it plus the largest geometry's radius."""
        lengths = np.linalg.norm(robot.origins[:, :3, 3], axis=1)
        tip = float(np.linalg.norm(robot.tip[:3, 3]))
        radius = max((_bounding_radius(g.geometry) + float(np.linalg.norm(
            g.placement.translation)) for g in self.geometry.geometryObjects), default=0.0)
        beyond = np.array([lengths[i + 1:].sum() + tip for i in range(robot.n)])
        return beyond + radius

    def motion_samples(self, q_from, q_to) -> int:
        """How many equal steps from ``q_from`` to ``q_to`` keep every point of the arm
        within ``motion_step`` of its place at the previous step."""
        d = np.abs(np.asarray(q_to, float) - np.asarray(q_from, float))
        bound = float(np.sum(d * self._factor))   # revolute: |dq| x reach; prismatic: |dq|
        return max(1, int(math.ceil(bound / self.motion_step)))


    def checker(self) -> CollisionChecker:
        return CollisionChecker(self)

    def disable_pairs(self, pairs) -> None:
        """Leave the link pairs ``pairs`` [(a, b), ...] out of the checks (a robot file's
        collision.disabled_pairs, as an SRDF's disable_collisions). Call before making
        checkers. An unknown link name is a ConfigError."""
        if not pairs:
            return
        known = set(self.links)
        for a, b in pairs:
            for name in (a, b):
                if name not in known:
                    raise ConfigError(f"no link {name!r} with collision geometry (known: "
                                      f"{', '.join(sorted(known))})",
                                      "collision.disabled_pairs")
        _drop_link_pairs(self.geometry, self.links, {frozenset(p) for p in pairs})

    def link_spheres(self, q, links) -> list[tuple[np.ndarray, float]]:
        """(centre in the base frame, radius) of a sphere around each named link's
        geometry at ``q`` (for display)."""
        pin = _pin()
        data = self.model.createData()
        gdata = pin.GeometryData(self.geometry)
        pin.updateGeometryPlacements(self.model, data, self.geometry, gdata,
                                     self.configuration(np.asarray(q, dtype=float)))
        base_inv = self.base_placement.inverse()
        out = []
        for k, g in enumerate(self.geometry.geometryObjects):
            if self.links[k] in links:
                g.geometry.computeLocalAABB()
                box = g.geometry.aabb_local
                centre_local = 0.5 * (np.asarray(box.min_) + np.asarray(box.max_))
                radius = 0.5 * float(np.linalg.norm(np.asarray(box.max_)
                                                    - np.asarray(box.min_)))
                placement = base_inv * gdata.oMg[k]
                out.append((placement.rotation @ centre_local + placement.translation,
                            radius))
        return out

    # -- builders ------------------------------------------------------------------------
    @classmethod
    def from_urdf(cls, robot, urdf_xml: str, srdf: str | None = None,
                  package_dirs=(), padding: float = 0.0, offsets=None,
                  source: str = "") -> CollisionModel | None:
        """From a URDF's collision geometry (None, with a CollisionWarning, when it has
        none). ``srdf`` is an SRDF's text or path."""
        pin = _pin()
        dirs = [str(d) for d in package_dirs if d]
        try:
            model = pin.buildModelFromXML(urdf_xml)
        except (RuntimeError, ValueError) as exc:
            raise ConfigError(f"pinocchio cannot read the URDF: {exc}",
                              "robot_description") from exc
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                geometry = pin.buildGeomFromUrdfString(
                    model, urdf_xml, pin.GeometryType.COLLISION, package_dirs=dirs)
        except (RuntimeError, ValueError, OSError) as exc:
            warnings.warn(CollisionWarning(
                f"{robot.name}: collision geometry not loaded ({exc}); give the meshes' "
                "package directories (collision.package_dirs, ROS_PACKAGE_PATH or an "
                "installed package); solving without collision checks"), stacklevel=3)
            return None
        if geometry.ngeoms == 0:
            warnings.warn(CollisionWarning(
                f"{robot.name}: the URDF has no <collision> geometry; solving without "
                "collision checks"), stacklevel=3)
            return None
        for g in geometry.geometryObjects:
            if _is_bvh(g.geometry):
                g.geometry = _hull(g.geometry)
        links = [model.frames[g.parentFrame].name for g in geometry.geometryObjects]
        geometry.addAllCollisionPairs()
        adjacent = _urdf_adjacent_links(urdf_xml)
        _drop_pairs(geometry, links, adjacent)
        if srdf:
            _drop_link_pairs(geometry, links, disabled_pairs(srdf))
        q_index = []
        for name in robot.joint_names:
            if not model.existJointName(name):
                raise ConfigError(f"joint {name!r} is not in pinocchio's model of the URDF",
                                  "robot_description")
            j = model.joints[model.getJointId(name)]
            q_index.append((j.idx_q, j.nq))
        if not model.existFrame(robot.base_frame):
            raise ConfigError(f"no frame {robot.base_frame!r} in the URDF", "base_frame")
        data = model.createData()
        pin.framesForwardKinematics(model, data, pin.neutral(model))
        base = data.oMf[model.getFrameId(robot.base_frame)].copy()
        self = cls(robot, model, geometry, links, q_index,
                   np.zeros(robot.n) if offsets is None else offsets, base, padding,
                   source=source)
        return self

    @classmethod
    def from_capsules(cls, robot, capsules: dict, padding: float = 0.0,
                      source: str = "") -> CollisionModel | None:
        """From capsules per link: ``{name: [x0, y0, z0, x1, y1, z1, radius, ...]}``, a
        segment and a radius (7 numbers per capsule) in a link frame: the base frame's
        name or a joint's name (the link that joint moves). ``<frame>.<link>`` names a
        body of its own on that frame (a hand on the last link), for disabled pairs and
        for what a contact reports."""
        pin = _pin()
        import coal
        if not capsules:
            return None
        model = pin.Model()
        parent = 0
        for i, joint in enumerate(robot.joints):
            axis = robot.axes[i]
            kind = pin.JointModelPrismaticUnaligned(axis) if joint.type == "prismatic" \
                else pin.JointModelRevoluteUnaligned(axis)
            parent = model.addJoint(parent, kind, pin.SE3(robot.origins[i]), joint.name)
        frames = {robot.base_frame: 0}
        frames.update({name: i + 1 for i, name in enumerate(robot.joint_names)})
        geometry = pin.GeometryModel()
        links = []
        for name, values in capsules.items():
            key = f"collision.capsules.{name}"
            frame, _, label = name.partition(".")
            link = label or frame
            if frame not in frames:
                raise ConfigError(f"no link frame {frame!r}; capsules attach to the base "
                                  f"frame {robot.base_frame!r} or a joint's link "
                                  f"{robot.joint_names} (as <frame> or <frame>.<link>)", key)
            try:
                v = np.asarray(values, dtype=float).reshape(-1)
            except (TypeError, ValueError) as exc:
                raise ConfigError(f"must hold numbers, got {values!r}", key) from exc
            if v.size == 0 or v.size % 7 or not np.all(np.isfinite(v)):
                raise ConfigError("must hold 7 finite numbers per capsule: x0, y0, z0, "
                                  "x1, y1, z1, radius", key)
            for k, c in enumerate(v.reshape(-1, 7)):
                a, b, r = c[:3], c[3:6], c[6]
                if r <= 0:
                    raise ConfigError(f"capsule {k}: the radius must be > 0", key)
                placement, length = _segment_placement(a, b)
                g = pin.GeometryObject(f"{link}_{k}", frames[frame], pin.SE3(placement),
                                       coal.Capsule(r, length))
                geometry.addGeometryObject(g)
                links.append(link)
        geometry.addAllCollisionPairs()
        # bodies on consecutive link frames are adjacent (a joint between them)
        order = {name: i for i, name in enumerate([robot.base_frame] + robot.joint_names)}
        frame_of = {}
        for name in capsules:
            frame, _, label = name.partition(".")
            frame_of[label or frame] = order[frame]
        adjacent = {frozenset((a, b)) for a in frame_of for b in frame_of
                    if a != b and abs(frame_of[a] - frame_of[b]) == 1}
        _drop_pairs(geometry, links, adjacent)
        self = cls(robot, model, geometry, links, [(i, 1) for i in range(robot.n)],
                   np.zeros(robot.n), pin.SE3.Identity(), padding, source=source)
        return self


def _is_bvh(geometry) -> bool:
    import coal
    return isinstance(geometry, coal.BVHModelBase)


def _segment_placement(a, b):
    """The pose of a z-aligned, origin-centred segment of length |b - a| from a to b."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    d = b - a
    length = float(np.linalg.norm(d))
    T = np.eye(4)
    T[:3, 3] = 0.5 * (a + b)
    if length > 1e-12:
        z = d / length
        x = np.cross([0.0, 1.0, 0.0], z) if abs(z[1]) < 0.9 else np.cross([1.0, 0, 0], z)
        x /= np.linalg.norm(x)
        T[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    return T, length


def _urdf_adjacent_links(urdf_xml: str) -> set:
    root = ET.fromstring(urdf_xml)
    out = set()
    for j in root.iter("joint"):
        p, c = j.find("parent"), j.find("child")
        if p is not None and c is not None:
            out.add(frozenset((p.get("link"), c.get("link"))))
    return out


def _drop_pairs(geometry, links, adjacent):
    """Remove pairs on one rigid body (same pinocchio joint) or of adjacent links."""
    objects = geometry.geometryObjects
    keep = [p for p in geometry.collisionPairs
            if objects[p.first].parentJoint != objects[p.second].parentJoint
            and frozenset((links[p.first], links[p.second])) not in adjacent
            and links[p.first] != links[p.second]]
    _set_pairs(geometry, keep)


def _set_pairs(geometry, pairs):
    pin = _pin()
    geometry.removeAllCollisionPairs()
    for p in pairs:
        geometry.addCollisionPair(pin.CollisionPair(p.first, p.second))


def read_srdf(srdf: str) -> str:
    """An SRDF's text, from its text or a path."""
    if srdf.lstrip().startswith("<"):
        return srdf
    try:
        with open(os.fspath(srdf), encoding="utf-8") as f:
            return f.read()
    except OSError as exc:
        raise ConfigError(f"cannot read {srdf}: {exc.strerror}", "srdf_path") from exc


def disabled_pairs(srdf: str) -> set:
    """The ``disable_collisions`` link pairs of an SRDF (its text or path)."""
    try:
        root = ET.fromstring(read_srdf(srdf))
    except ET.ParseError as exc:
        raise ConfigError(f"the SRDF is not valid XML: {exc}",
                          "robot_description_semantic") from exc
    return {frozenset((e.get("link1"), e.get("link2")))
            for e in root.iter("disable_collisions")}


def _drop_link_pairs(geometry, links, drop: set) -> None:
    """Remove the pairs whose two link names make a set of ``drop``."""
    _set_pairs(geometry, [p for p in geometry.collisionPairs
                          if frozenset((links[p.first], links[p.second])) not in drop])


def package_dirs(extra=()) -> list[str]:
    """Where ``package://`` meshes are looked for: ``extra``, ROS_PACKAGE_PATH, the
    ament index's share directories (AMENT_PREFIX_PATH), and the share directory of this
    Python's prefix (where PyPI packages such as example-robot-data put theirs)."""
    import sys
    dirs = [str(d) for d in extra if d]
    dirs += [d for d in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if d]
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix:
            dirs.append(os.path.join(prefix, "share"))
    for prefix in (sys.prefix, os.path.join(sys.prefix, "lib",
                                            f"python{sys.version_info[0]}."
                                            f"{sys.version_info[1]}",
                                            "site-packages", "cmeel.prefix")):
        dirs.append(os.path.join(prefix, "share"))
    return [d for d in dict.fromkeys(dirs) if os.path.isdir(d)]


# -- checking ----------------------------------------------------------------------------
class CollisionChecker:
    """Checks states of one CollisionModel, its world included; one per thread."""

    def __init__(self, model: CollisionModel):
        pin = _pin()
        self.model = model
        self._data = model.model.createData()
        self._version = None
        self._geometry = None
        self._gdata = None
        self._names = None
        self._pin = pin
        self._q = pin.neutral(model.model)     # this checker's configuration vector
        self._sync()

    def _sync(self):
        if self.model.world.version == self._version:   # an int read: no lock needed
            return
        version, items = self.model.world.snapshot()
        if version == self._version and self._geometry is not None:
            return
        pin, m = self._pin, self.model
        if not items:
            geometry = m.geometry
            names = list(m.links)
        else:
            geometry = m.geometry.copy()
            names = list(m.links)
            moving = [i for i in range(len(m.links)) if not m.fixed[i]]
            for item, geometries in items:
                for k, ((_, part_pose), g) in enumerate(zip(item.parts, geometries,
                                                            strict=True)):
                    placement = m.base_placement * pin.SE3(item.pose @ part_pose)
                    gid = geometry.addGeometryObject(pin.GeometryObject(
                        f"obstacle:{item.id}/{k}", 0, 0, placement, g))
                    names.append(f"obstacle:{item.id}")
                    for i in moving:
                        geometry.addCollisionPair(pin.CollisionPair(i, gid))
        gdata = pin.GeometryData(geometry)
        if m.padding > 0:
            for request in gdata.collisionRequests:
                request.security_margin = m.padding
        # per pair, how far its two bodies may approach per unit of |dq_i| (motion checks)
        moved = np.vstack([m.moved_by, np.zeros((geometry.ngeoms - len(m.links), m.n),
                                                 dtype=bool)])
        firsts = np.array([p.first for p in geometry.collisionPairs], dtype=np.int64)
        seconds = np.array([p.second for p in geometry.collisionPairs], dtype=np.int64)
        self._pair_rates = (moved[firsts] ^ moved[seconds]) * m._factor \
            if len(firsts) else np.zeros((0, m.n))
        # a broadphase (bounding boxes, padding included) culls the pairs far apart
        self._manager = pin.BroadPhaseManager_NaiveCollisionManager(m.model, geometry,
                                                                    gdata)
        self._geometry, self._gdata, self._names = geometry, gdata, names
        self._version = version

    def contact(self, q) -> Contact | None:
        """The first pair in collision at the chain's joint values ``q``, or None."""
        self._sync()
        pin, m = self._pin, self.model
        qp = m.configuration(q, self._q)
        if not pin.computeCollisions(m.model, self._data, self._manager, qp, True):
            return None
        # in collision (rare for a candidate): the pairs in order name the first one, at
        # the placements the broadphase computed
        pin.computeCollisions(self._geometry, self._gdata, True)
        for k, result in enumerate(self._gdata.collisionResults):
            if result.isCollision():
                p = self._geometry.collisionPairs[k]
                return Contact(self._names[p.first], self._names[p.second])
        return Contact("?", "?")    # not reached: computeCollisions found one

    @property
    def pair_rates(self) -> np.ndarray:
        """(pairs, joints): per checked pair (the world's included), how fast its two
        bodies may approach per unit of |dq_i| (the joints that move one and not the
        other, times their reach)."""
        self._sync()
        return self._pair_rates

    def clearances(self, q) -> tuple[np.ndarray, Contact]:
        """(per checked pair, its distance [m] at ``q`` minus the padding; the pair of the
        smallest): <= 0 is a collision. On convex hulls, so lower bounds of the meshes'
        distances. ``pair_rates`` (pairs x joints) bound how fast each pair approaches."""
        self._sync()
        pin, m = self._pin, self.model
        k = pin.computeDistances(m.model, self._data, self._geometry, self._gdata,
                                 m.configuration(q))
        d = np.fromiter((r.min_distance for r in self._gdata.distanceResults), float,
                        len(self._geometry.collisionPairs)) - m.padding
        p = self._geometry.collisionPairs[k]
        return d, Contact(self._names[p.first], self._names[p.second])

    def first_contact_between(self, q_from, q_to) -> tuple[float, Contact] | None:
        """(fraction of the way, Contact) of the first collision on the straight joint
        path from ``q_from`` to ``q_to``, sampled at ``model.motion_step``, or None."""
        q_from, q_to = np.asarray(q_from, float), np.asarray(q_to, float)
        steps = self.model.motion_samples(q_from, q_to)
        for k in range(steps + 1):
            s = k / steps
            c = self.contact(q_from + s * (q_to - q_from))
            if c is not None:
                return s, c
        return None
