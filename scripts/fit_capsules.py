"""Bounding capsules for a DH robot file from a URDF's collision geometry: prints the
``collision: capsules:`` block of the robot file (issue 18).

The URDF's link frames must be the robot file's link frames (a joint's link frame has
that joint's axis as z): the script checks it first, comparing ``robot.fk(q,
all_frames=True)`` with pinocchio's frame placements on random states, and refuses when
they differ. Every collision geometry is then expressed in the frame of the chain link
that carries it (links fixed to it, and finger joints off the chain at their lower and
upper limits, go with it; geometry fixed to the root goes with the base frame), and one
capsule is fitted per link: the axis is the first principal axis of the vertices (mesh
vertices; a box's corners, a sphere's, cylinder's or capsule's extreme points), the
segment is as short as the radius allows, the radius the largest distance of a vertex to
the segment, over a few radii the one of least volume. A capsule is convex, so holding
every vertex it holds the convex hull, and the mesh. Rounding to 0.1 mm is covered by
enlarging the radius.

Run: ``python scripts/fit_capsules.py [--urdf PATH] [--config config/panda.yaml]
[--margin 0.0]``; the default URDF is example-robot-data's panda.
"""
import argparse
import math
import os
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

DIGITS = 4


def frame_mismatch(robot, model, count=200, seed=0):
    """Largest difference between the robot's link frames and the URDF's joint frames
    (pinocchio), relative to the base frame, on random states."""
    import pinocchio as pin
    data = model.createData()
    rng = np.random.default_rng(seed)
    ids = [model.getJointId(name) for name in robot.joint_names]
    worst = 0.0
    for _ in range(count):
        q = robot.random_q(rng)
        qp = pin.neutral(model)
        for v, j in zip(q, ids, strict=True):
            qp[model.joints[j].idx_q] = v
        pin.forwardKinematics(model, data, qp)
        pin.updateFramePlacements(model, data)
        base = data.oMf[model.getFrameId(robot.base_frame)].inverse()
        frames = robot.fk(q, all_frames=True)
        for i, j in enumerate(ids):
            worst = max(worst, float(np.abs((base * data.oMi[j]).homogeneous
                                            - frames[i]).max()))
    return worst


def shape_points(geometry):
    """Points whose convex hull holds the shape, in its own frame."""
    import coal
    if isinstance(geometry, coal.BVHModelBase):
        return np.asarray(geometry.vertices(), dtype=float).reshape(-1, 3)
    if isinstance(geometry, coal.ConvexBase):
        return np.asarray(geometry.points(), dtype=float).reshape(-1, 3)
    if isinstance(geometry, coal.Box):
        h = np.asarray(geometry.halfSide, dtype=float)
        return np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1)
                         for sz in (-1, 1)]) * h
    if isinstance(geometry, coal.Sphere):
        r = geometry.radius
        return np.vstack([np.eye(3) * r, -np.eye(3) * r, _sphere_shell(r)])
    if isinstance(geometry, (coal.Cylinder, coal.Capsule)):
        r, h = geometry.radius, geometry.halfLength
        ring = np.array([[r * math.cos(a) / math.cos(math.pi / 32),
                          r * math.sin(a) / math.cos(math.pi / 32), 0.0]
                         for a in np.linspace(0, 2 * math.pi, 32, endpoint=False)])
        ends = [ring + [0, 0, h], ring + [0, 0, -h]]
        if isinstance(geometry, coal.Capsule):   # the caps: the shell of a sphere
            shell = _sphere_shell(r)
            ends += [shell + [0, 0, h], shell + [0, 0, -h]]
        return np.vstack(ends)
    raise TypeError(f"no points for {type(geometry).__name__}")


def _sphere_shell(r, k=12):
    """Points of a polyhedron that holds a sphere of radius r (its vertices pushed out
    by the inverse cosine of the largest angle to a face centre, bounded loosely)."""
    pts = []
    for a in np.linspace(0, math.pi, k):
        for b in np.linspace(0, 2 * math.pi, 2 * k, endpoint=False):
            pts.append([math.sin(a) * math.cos(b), math.sin(a) * math.sin(b), math.cos(a)])
    return np.array(pts) * r / math.cos(math.pi / k)


def link_points(robot, model, geometry):
    """{(link key, URDF link): (k, 3) points in the key's frame}: the key is the base
    frame's name for the geometry fixed to the root, a chain joint's name for the link it
    moves; the URDF link is the one the geometry belongs to."""
    import pinocchio as pin
    chain = {model.getJointId(name): name for name in robot.joint_names}
    data = model.createData()
    off_chain = [j for j in range(1, model.njoints) if j not in chain]
    settings = []          # joints off the chain at their lower and upper limits
    for corner in (0, 1):
        qp = pin.neutral(model)
        for j in off_chain:
            jm = model.joints[j]
            for k in range(jm.nq):
                lo, hi = model.lowerPositionLimit[jm.idx_q + k], \
                    model.upperPositionLimit[jm.idx_q + k]
                if np.isfinite(lo) and np.isfinite(hi):
                    qp[jm.idx_q + k] = hi if corner else lo
        settings.append(qp)
    out = {}
    gdata = pin.GeometryData(geometry)
    for qp in settings:
        pin.forwardKinematics(model, data, qp)
        pin.updateGeometryPlacements(model, data, geometry, gdata)
        for k, g in enumerate(geometry.geometryObjects):
            j = g.parentJoint
            while j != 0 and j not in chain:
                j = model.parents[j]
            key = (chain.get(j, robot.base_frame), model.frames[g.parentFrame].name)
            local = shape_points(g.geometry) * np.asarray(g.meshScale)
            link = data.oMi[j] if j else pin.SE3.Identity()
            T = (link.inverse() * gdata.oMg[k]).homogeneous
            out.setdefault(key, []).append((local @ T[:3, :3].T + T[:3, 3],
                                            triangles(g.geometry)))
    return out


def triangles(geometry):
    """A mesh's (m, 3) vertex indices, None for a primitive."""
    import coal
    if not isinstance(geometry, coal.BVHModelBase):
        return None
    tris = [geometry.tri_indices(i) for i in range(geometry.num_tris)]
    return np.array([[t[0], t[1], t[2]] for t in tris], dtype=np.int64)


def pieces(blocks, count):
    """The link's points cut into ``count`` slabs along their first principal axis. A
    mesh triangle that crosses a cut gives its edges' crossing points to both slabs, so
    that the slabs' hulls together hold every triangle (primitives are not cut: their
    points go to every slab they reach)."""
    points = np.vstack([p for p, _ in blocks])
    if count == 1:
        return [points]
    c = points.mean(axis=0)
    u = np.linalg.svd(points - c, full_matrices=False)[2][0]
    t_all = (points - c) @ u
    cuts = np.linspace(t_all.min(), t_all.max(), count + 1)[1:-1]
    slabs = [[] for _ in range(count)]
    bounds = np.concatenate([[-np.inf], cuts, [np.inf]])
    for p, tris in blocks:
        t = (p - c) @ u
        if tris is None:        # a primitive: whole, into each slab it reaches
            for i in range(count):
                if t.max() >= bounds[i] and t.min() <= bounds[i + 1]:
                    slabs[i].append(p)
            continue
        for i in range(count):
            slabs[i].append(p[(t >= bounds[i]) & (t <= bounds[i + 1])])
        for cut_k, cut in enumerate(cuts):
            for a, b in ((0, 1), (1, 2), (2, 0)):
                ta, tb = t[tris[:, a]], t[tris[:, b]]
                cross = (ta - cut) * (tb - cut) < 0
                if np.any(cross):
                    pa, pb = p[tris[cross, a]], p[tris[cross, b]]
                    w = ((cut - ta[cross]) / (tb[cross] - ta[cross]))[:, None]
                    x = pa + w * (pb - pa)
                    slabs[cut_k].append(x)
                    slabs[cut_k + 1].append(x)
    return [np.vstack(s) for s in slabs if s and len(np.vstack(s))]


def capsule_volume(values):
    a, b, r = np.asarray(values[:3]), np.asarray(values[3:6]), values[6]
    return math.pi * r * r * float(np.linalg.norm(b - a)) + 4.0 / 3.0 * math.pi * r ** 3


def fit_capsule(points, tries=40):
    """(a, b, radius): a capsule holding every point, its axis along one of the points'
    principal axes (the first, by PCA, unless another gives less volume), the segment as
    short as the radius allows, of least volume over ``tries`` radii."""
    c = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - c, full_matrices=False)
    best = None
    for u in vt:
        t = (points - c) @ u
        d = np.linalg.norm(points - c - np.outer(t, u), axis=1)
        r0 = float(d.max())
        for r in r0 * (1.0 + np.linspace(0.0, 1.0, tries)) + 1e-9:
            slack = np.sqrt(np.maximum(r * r - d * d, 0.0))
            lo, hi = float(np.min(t + slack)), float(np.max(t - slack))
            if lo > hi:
                lo = hi = 0.5 * (lo + hi)
            a, b = c + lo * u, c + hi * u
            radius = float(segment_distance(points, a, b).max())
            volume = math.pi * radius ** 2 * (hi - lo) + 4.0 / 3.0 * math.pi * radius ** 3
            if best is None or volume < best[0]:
                best = (volume, a, b, radius)
    return best[1], best[2], best[3]


def segment_distance(points, a, b):
    d = b - a
    L2 = float(d @ d)
    s = np.zeros(len(points)) if L2 < 1e-18 else np.clip((points - a) @ d / L2, 0, 1)
    return np.linalg.norm(points - a - np.outer(s, d), axis=1)


def rounded(points, a, b, margin):
    """The capsule's 7 numbers rounded to DIGITS, the radius enlarged so that the rounded
    capsule still holds every point."""
    a, b = np.round(a, DIGITS), np.round(b, DIGITS)
    r = float(segment_distance(points, a, b).max()) + margin
    r = math.ceil(r * 10 ** DIGITS + 1e-9) / 10 ** DIGITS
    return [float(x) for x in a] + [float(x) for x in b] + [r]


def capsules(robot, urdf_xml, package_dirs, margin=0.0, max_pieces=1):
    """{link key: [(URDF link, [x0, y0, z0, x1, y1, z1, r]), ...]} and the frames'
    largest mismatch."""
    import pinocchio as pin
    model = pin.buildModelFromXML(urdf_xml)
    geometry = pin.buildGeomFromUrdfString(model, urdf_xml, pin.GeometryType.COLLISION,
                                           package_dirs=package_dirs)
    mismatch = frame_mismatch(robot, model)
    if mismatch > 1e-9:
        raise SystemExit(f"the URDF's link frames differ from the robot file's by "
                         f"{mismatch:.3g}: capsules in one would be wrong in the other")
    order = [robot.base_frame] + list(robot.joint_names)
    pts = link_points(robot, model, geometry)
    out = {}
    for key in order:     # per URDF link, in the file's order, the least volume
        for (k, link), blocks in pts.items():
            if k != key:
                continue
            best = None
            for count in range(1, max_pieces + 1):
                fitted = [rounded(p, *fit_capsule(p)[:2], margin)
                          for p in pieces(blocks, count)]
                volume = sum(capsule_volume(v) for v in fitted)
                if best is None or volume < best[0]:
                    best = (volume, fitted)
            out.setdefault(key, []).extend((link, v) for v in best[1])
    return out, mismatch


def main(argv=None):
    from bench.real_urdfs import ARMS_BY_NAME, srdf_path, urdf_path
    from ros2_residual_ik import load_robot
    from ros2_residual_ik.model import collision
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--urdf", default=None,
                        help="the URDF (default: example-robot-data's panda.urdf)")
    parser.add_argument("--config", default=os.path.join(ROOT, "config", "panda.yaml"),
                        help="the DH robot file whose link frames the URDF's must match")
    parser.add_argument("--margin", type=float, default=0.0,
                        help="added to every radius [m]")
    parser.add_argument("--srdf", default=None,
                        help="the SRDF whose disabled pairs are listed (default: "
                             "example-robot-data's panda.srdf)")
    parser.add_argument("--pieces", type=int, default=1,
                        help="up to this many capsules per URDF link (the least volume)")
    args = parser.parse_args(argv)
    path = args.urdf or urdf_path(ARMS_BY_NAME["panda"])
    robot = load_robot(args.config)
    fitted, mismatch = capsules(robot, open(path).read(), collision.package_dirs(),
                                args.margin, args.pieces)
    name = os.path.relpath(path, os.path.dirname(os.path.dirname(os.path.dirname(path))))
    srdf = args.srdf or srdf_path("panda")
    print(f"    collision:\n"
          f"      # Bounding capsules [x0, y0, z0, x1, y1, z1, radius] in each link's frame, from\n"
          f"      # scripts/fit_capsules.py --pieces {args.pieces} on the collision meshes of\n"
          f"      # {name} (example-robot-data; its link frames are these, within\n"
          f"      # {mismatch:.0e}): up to {args.pieces} per URDF link (slabs along its PCA axis "
          f"when that\n"
          f"      # holds it in less volume), each on a principal axis and holding every mesh\n"
          f"      # vertex; fingers open and closed. Keys: <link frame>.<URDF link>.\n"
          f"      capsules:")
    links = []
    for key, items in fitted.items():
        by_link = {}
        for link, values in items:
            by_link.setdefault(link, []).append(values)
        for link, rows in by_link.items():
            links.append(link)
            name = key if link == key else f"{key}.{link}"
            text = [", ".join(f"{v + 0.0:.{DIGITS}f}" for v in values) for values in rows]
            indent = " " * (len(name) + 11)
            print(f"        {name}: [" + f",\n{indent}".join(text) + "]")
    pairs = sorted(tuple(sorted(p)) for p in collision.disabled_pairs(srdf)
                   if len(p) == 2 and set(p) <= set(links))
    print(f"      # the disable_collisions pairs of {os.path.basename(srdf)} (example-robot-data)\n"
          f"      # between these links, two by two")
    flat = [f'"{x}"' for p in pairs for x in p]
    rows = [", ".join(flat[i:i + 4]) for i in range(0, len(flat), 4)]
    print("      disabled_pairs: [" + ",\n                       ".join(rows) + "]")


if __name__ == "__main__":
    main()
