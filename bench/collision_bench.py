"""Collision-aware IK (issue 18) on real arms with meshes and SRDFs: panda, ur5 and z1 of
example-robot-data, each loaded with its SRDF (``real_urdfs.load_with_srdf``), the solver's
defaults (speed mode, 5 ms timeout) with ``avoid_collisions`` off and on.

Targets: ``-n`` joint vectors drawn uniform within the limits and kept when the solver's
own model (convex hulls, SRDF pairs, the world) finds them collision-free; the target is
their FK. Every target is solved from the seeds of bench/ik_bench.py: ``mid`` (the middle
of the limits), ``random`` (uniform in the limits) and ``near`` (the generating joints
moved by up to 0.1 per joint). Both solvers solve each target from the same seed, one
after the other (the order alternates), so that their times come from the same run.

Every SUCCESS answer is checked independently of the solver:

* FK against its target (``oracle.pose_errors``, 1e-5 m and 1e-5 rad) and the joint
  limits (``oracle.limit_excess``);
* collision on the URDF's original meshes (``MeshCheck``): pinocchio's
  ``buildGeomFromUrdfString`` without hulls, all pairs, the SRDF's disabled pairs removed
  by pinocchio's own ``removeCollisionPairsFromXML``, adjacent links (a URDF joint's
  parent and child) not counted, the world's boxes added as coal boxes. Its joint map is
  checked against the robot's FK before use.

A success within 5 ms is a SUCCESS answer, measured here at most 5 ms from the call to
the return, that passes all three checks.

Scenarios: ``self`` (the arm alone) and, with ``--obstacles K`` (10 by default, 0 for
none), ``world``: K boxes of 4-12 cm placed around the workspace (0.35-0.95 of the reach
from the base axis, at heights 0-0.9 of the reach), each at least 5 cm from the geometry
fixed to the base, and targets from configurations free of both.

The cost of one check (``CollisionChecker.contact``, forward kinematics included) is
timed on uniform random states (free or not, as the issue measured) and on the targets'
free states (a free state checks every pair).

``--busy``: the avoid_collisions solves are repeated while a process started here spins
one core (``python -c 'while True: pass'``), killed at the end.

Run: ``python bench/collision_bench.py [--arms panda,ur5,z1] [-n 2000]
[--seeds mid,random,near] [--obstacles 10] [--busy] [--out DIR]``. Results:
``bench/results/collision-<time>.json`` and ``.md``.
"""
import argparse
import math
import os
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
import zlib

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

from bench.common import RESULTS, load_average, percentiles, progress, report_header, write_report  # noqa: E402
from bench.ik_bench import SEED_KINDS, sample_seeds  # noqa: E402
from bench.real_urdfs import ARMS_BY_NAME, load_with_srdf, srdf_path, urdf_path  # noqa: E402
from ros2_residual_ik import Solver  # noqa: E402
from ros2_residual_ik.model import collision  # noqa: E402
from ros2_residual_ik.oracle import limit_excess, pose_errors  # noqa: E402

DEFAULT_ARMS = ("panda", "ur5", "z1")
DEFAULT_N = 2000
DEFAULT_SEED = 42
DEFAULT_OBSTACLES = 10
BUDGET = 0.005                     # the solver's default timeout, and the success budget
POSITION_TOLERANCE = 1e-5
ORIENTATION_TOLERANCE = 1e-5
OBSTACLE_CLEARANCE = 0.05          # from the geometry fixed to the base [m]
WARMUP = 20
COST_STATES = 2000


def log(text):
    progress("collision", text)


# -- the independent check ---------------------------------------------------------------
class MeshCheck:
    """Collision on the URDF's original meshes, built here from pinocchio alone (nothing
    of model/collision.py but ``package_dirs`` for the mesh paths)."""

    def __init__(self, robot, arm):
        import pinocchio as pin
        self.pin = pin
        xml = open(urdf_path(arm)).read()
        self.model = model = pin.buildModelFromXML(xml)
        self.geom = geom = pin.buildGeomFromUrdfString(
            model, xml, pin.GeometryType.COLLISION,
            package_dirs=collision.package_dirs())
        geom.addAllCollisionPairs()
        pin.removeCollisionPairsFromXML(model, geom, open(srdf_path(arm.name)).read(), False)
        adjacent = {frozenset((j.find("parent").get("link"), j.find("child").get("link")))
                    for j in ET.fromstring(xml).iter("joint")
                    if j.find("parent") is not None and j.find("child") is not None}
        self.names = [model.frames[g.parentFrame].name for g in geom.geometryObjects]
        for p in list(geom.collisionPairs):
            if frozenset((self.names[p.first], self.names[p.second])) in adjacent:
                geom.removeCollisionPair(p)
        self.robot_geoms = geom.ngeoms
        self.self_pairs = len(geom.collisionPairs)
        self.index = []
        for name in robot.joint_names:
            j = model.joints[model.getJointId(name)]
            self.index.append((j.idx_q, j.nq))
        self.data = model.createData()
        pin.framesForwardKinematics(model, self.data, pin.neutral(model))
        self.base = self.data.oMf[model.getFrameId(robot.base_frame)].copy()
        self.tip_frame = model.getFrameId(robot.tip_frame)
        self.obstacles = []
        self.gdata = pin.GeometryData(geom)
        self._check_joint_map(robot)

    def configuration(self, q):
        qp = self.pin.neutral(self.model)
        for v, (idx, nq) in zip(q, self.index, strict=True):
            if nq == 1:
                qp[idx] = v
            else:
                qp[idx], qp[idx + 1] = math.cos(v), math.sin(v)
        return qp

    def _check_joint_map(self, robot, count=20):
        rng = np.random.default_rng(0)
        for _ in range(count):
            q = robot.random_q(rng)
            self.pin.framesForwardKinematics(self.model, self.data, self.configuration(q))
            T = (self.base.inverse() * self.data.oMf[self.tip_frame]).homogeneous
            err = np.abs(T - robot.fk(q)).max()
            if err > 1e-9:
                raise RuntimeError(f"{robot.name}: the mesh check's joint map disagrees "
                                   f"with the robot's FK by {err:.2g}")

    def fixed_clearance(self, shape, pose) -> bool:
        """True when a box at ``pose`` (base frame) keeps OBSTACLE_CLEARANCE from every
        geometry fixed to the base."""
        import coal
        placement = self.base * self.pin.SE3(pose)
        request = coal.CollisionRequest()
        request.security_margin = OBSTACLE_CLEARANCE
        box = coal.Box(*shape.size)
        for g in self.geom.geometryObjects[:self.robot_geoms]:
            if g.parentJoint != 0:
                continue
            result = coal.CollisionResult()
            if coal.collide(box, coal.Transform3s(placement.rotation, placement.translation),
                            g.geometry, coal.Transform3s(g.placement.rotation,
                                                         g.placement.translation),
                            request, result):
                return False
        return True

    def add_box(self, oid, shape, pose):
        import coal
        pin = self.pin
        gid = self.geom.addGeometryObject(pin.GeometryObject(
            f"obstacle:{oid}", 0, 0, self.base * pin.SE3(pose), coal.Box(*shape.size)))
        self.names.append(f"obstacle:{oid}")
        for i in range(self.robot_geoms):
            self.geom.addCollisionPair(pin.CollisionPair(i, gid))
        self.obstacles.append(oid)
        self.gdata = pin.GeometryData(self.geom)

    def contact(self, q):
        """(name, name) of the first pair in collision, or None."""
        pin = self.pin
        if not pin.computeCollisions(self.model, self.data, self.geom, self.gdata,
                                     self.configuration(q), True):
            return None
        for k, result in enumerate(self.gdata.collisionResults):
            if result.isCollision():
                p = self.geom.collisionPairs[k]
                return self.names[p.first], self.names[p.second]
        return "?", "?"


# -- problems ----------------------------------------------------------------------------
def _rng(seed, name, stream):
    return np.random.default_rng([int(seed), zlib.crc32(name.encode()), stream])


def place_obstacles(robot, mesh, count, seed):
    """``count`` boxes around the workspace, clear of the base: [(id, Box, 4x4)]."""
    rng = _rng(seed, robot.name, 101)
    reach = max(float(np.linalg.norm(robot.fk(robot.random_q(rng))[:3, 3]))
                for _ in range(300))
    out = []
    while len(out) < count:
        shape = collision.Box(tuple(float(x) for x in rng.uniform(0.04, 0.12, 3)))
        r, az = rng.uniform(0.35, 0.95) * reach, rng.uniform(-np.pi, np.pi)
        yaw = rng.uniform(-np.pi, np.pi)
        pose = np.eye(4)
        pose[:3, :3] = [[math.cos(yaw), -math.sin(yaw), 0], [math.sin(yaw), math.cos(yaw), 0],
                        [0, 0, 1]]
        pose[:3, 3] = [r * math.cos(az), r * math.sin(az), rng.uniform(0.0, 0.9) * reach]
        if mesh.fixed_clearance(shape, pose):
            out.append((f"box{len(out)}", shape, pose))
    return out, reach


def free_problems(robot, checker, n, seed, stream):
    """n uniform joint vectors the hull model (world included) finds free, their
    targets, and the share of draws that were free."""
    rng = _rng(seed, robot.name, stream)
    qs, draws = [], 0
    while len(qs) < n:
        q = robot.random_q(rng)
        draws += 1
        if checker.contact(q) is None:
            qs.append(q)
    qs = np.array(qs)
    return qs, np.array([robot.fk(q) for q in qs]), n / draws


def check_cost(robot, checker, free_qs, seed):
    rng = _rng(seed, robot.name, 202)
    states = [robot.random_q(rng) for _ in range(COST_STATES)]
    out = {}
    for label, qs in (("random", states), ("free", list(free_qs[:COST_STATES]))):
        for q in qs[:50]:
            checker.contact(q)
        times = []
        collided = 0
        for q in qs:
            t = time.perf_counter()
            c = checker.contact(q)
            times.append(time.perf_counter() - t)
            collided += c is not None
        out[label] = dict(percentiles(np.array(times) * 1e6, "us"),
                          in_collision=collided / len(qs))
    return out


# -- solving and verifying ---------------------------------------------------------------
def solve_timed(solver, T, seed):
    t = time.perf_counter()
    r = solver.solve(T, seed=seed)
    return r, time.perf_counter() - t


def verify(robot, mesh, hull, T, r, elapsed):
    """One answer's record: the solver's claim and the independent verdicts."""
    rec = {"success": bool(r.success), "status": r.status.value, "time": elapsed}
    if r.success:
        p, o = pose_errors(T, robot.fk(r.q))
        rec["fk_ok"] = p <= POSITION_TOLERANCE and o <= ORIENTATION_TOLERANCE
        rec["limits_ok"] = limit_excess(robot, r.q) == 0.0
        contact = mesh.contact(r.q)
        rec["mesh_contact"] = None if contact is None else " against ".join(contact)
        rec["hull_contact"] = hull.contact(r.q) is not None
        rec["ok"] = rec["fk_ok"] and rec["limits_ok"] and contact is None \
            and elapsed <= BUDGET
    else:
        rec["ok"] = False
    return rec


def summarize(records):
    n = len(records)
    succ = [r for r in records if r["success"]]
    mesh_hits = [r["mesh_contact"] for r in succ if r["mesh_contact"]]
    pairs = {}
    for p in mesh_hits:
        pairs[p] = pairs.get(p, 0) + 1
    statuses = {}
    for r in records:
        statuses[r["status"]] = statuses.get(r["status"], 0) + 1
    return {
        "n": n,
        "success": len(succ),
        "ok": sum(r["ok"] for r in records),
        "ok_share": sum(r["ok"] for r in records) / n if n else math.nan,
        "over_budget": sum(r["success"] and r["time"] > BUDGET for r in records),
        "fk_failures": sum(not r["fk_ok"] for r in succ),
        "limit_failures": sum(not r["limits_ok"] for r in succ),
        "mesh_collisions": len(mesh_hits),
        "mesh_collision_share": len(mesh_hits) / len(succ) if succ else math.nan,
        "hull_collisions": sum(r["hull_contact"] for r in succ),
        "pairs": dict(sorted(pairs.items(), key=lambda kv: -kv[1])[:5]),
        "statuses": statuses,
        "time": percentiles(np.array([r["time"] for r in records]) * 1e3, "ms"),
    }


def solve_all(robot, mesh, hull, solvers, targets, qs, kinds, seed, label):
    """{kind: {solver name: summary}} with every answer verified."""
    out = {}
    names = list(solvers)
    for kind in kinds:
        seeds = sample_seeds(robot, qs, kind, seed)
        records = {name: [] for name in names}
        for i, (T, s) in enumerate(zip(targets, seeds, strict=True)):
            order = names if i % 2 == 0 else names[::-1]
            for name in order:
                r, elapsed = solve_timed(solvers[name], T, s)
                records[name].append(verify(robot, mesh, hull, T, r, elapsed))
            if (i + 1) % 500 == 0 or i + 1 == len(targets):
                done = {name: sum(x["ok"] for x in records[name]) for name in names}
                log(f"{robot.name} {label} {kind}: {i + 1}/{len(targets)} "
                    + ", ".join(f"{k} ok {v}" for k, v in done.items()))
        out[kind] = {name: summarize(records[name]) for name in names}
    return out


class Spinner:
    """A process that spins one core while it lives."""

    def __enter__(self):
        self.proc = subprocess.Popen([sys.executable, "-c", "while True: pass"])
        time.sleep(0.5)
        return self

    def __exit__(self, *exc):
        self.proc.kill()
        self.proc.wait()


def check_motions(robot, mesh, hull, solver, qs, count, seed):
    """The node's motion check (planning.first_collision) on ``count`` joint motions
    between free states (Ruckig-timed, from rest to rest, as the node plans them): how
    many it refuses, its cost, and, for the ones it passes, the states at every 1 ms that
    the independent mesh check finds in collision (the target: 0)."""
    from ros2_residual_ik.motion.planning import PlanningSettings, first_collision, plan_motion
    rng = _rng(seed, robot.name, 404)
    settings = PlanningSettings()
    passed = refused = hits = states = 0
    costs = []
    for _ in range(count):
        i, j = rng.choice(len(qs), 2, replace=False)
        plan = plan_motion(solver, qs[i], robot.fk(qs[j]), settings, goal=qs[j])
        t0 = time.perf_counter()
        found = first_collision(plan.trajectory, hull)
        costs.append(time.perf_counter() - t0)
        if found is not None:
            refused += 1
            continue
        passed += 1
        for t in np.arange(0.0, plan.trajectory.duration + 1e-12, 0.001):
            states += 1
            hits += mesh.contact(plan.trajectory.at(float(t)).position) is not None
    return {"motions": count, "passed": passed, "refused": refused,
            "states_checked_at_1ms": states, "passed_but_colliding_states": hits,
            "check_ms": {"median": 1e3 * float(np.median(costs)),
                         "p99": 1e3 * float(np.percentile(costs, 99))}}


def run_arm(name, n, kinds, seed, obstacles, busy, motions=0):
    arm = ARMS_BY_NAME[name]
    robot = load_with_srdf(name)
    robot.name = name
    model = robot.collision
    mesh = MeshCheck(robot, arm)
    log(f"{name}: {model!r}; mesh check {mesh.self_pairs} pairs")
    result = {"robot": f"{arm.package}: {arm.file} ({arm.base_link} -> {arm.tip_link}), "
                       f"SRDF {os.path.basename(srdf_path(name))}",
              "hull_pairs": len(model.pairs), "mesh_pairs": mesh.self_pairs,
              "scenarios": {}}
    scenarios = [("self", 0)] + ([("world", obstacles)] if obstacles else [])
    for label, count in scenarios:
        entry = {}
        if count:
            boxes, reach = place_obstacles(robot, mesh, count, seed)
            for oid, shape, pose in boxes:
                model.world.add(collision.obstacle(oid, shape, pose))
                mesh.add_box(oid, shape, pose)
            entry["obstacles"] = [{"id": oid, "size": list(shape.size),
                                   "xyz": pose[:3, 3].round(4).tolist()}
                                  for oid, shape, pose in boxes]
            entry["reach"] = reach
        hull = model.checker()
        qs, targets, free_share = free_problems(robot, hull, n, seed, 1 + len(entry))
        entry["free_share"] = free_share
        entry["check_cost"] = check_cost(robot, hull, qs, seed)
        log(f"{name} {label}: {n} targets ({free_share:.1%} of draws free); check "
            f"{entry['check_cost']['random']['median_us']:.1f} us median on random states")
        solvers = {"off": Solver(robot), "on": Solver(robot, avoid_collisions=True)}
        for s in solvers.values():
            wrng = _rng(seed, name, 303)
            for _ in range(WARMUP):
                s.solve(robot.fk(robot.random_q(wrng)), seed=robot.mid)
        entry["solves"] = solve_all(robot, mesh, hull, solvers, targets, qs, kinds, seed,
                                    label)
        if motions:
            entry["motions"] = check_motions(robot, mesh, hull, solvers["on"], qs, motions,
                                             seed)
            m = entry["motions"]
            log(f"{name} {label}: {m['motions']} motions, {m['refused']} refused, "
                f"{m['passed_but_colliding_states']} colliding states at 1 ms in the "
                f"{m['passed']} passed")
        if busy:
            with Spinner():
                log(f"{name} {label}: busy (one core spun), load {load_average()}")
                entry["busy"] = solve_all(robot, mesh, hull, {"on": solvers["on"]},
                                          targets, qs, kinds, seed, label + " busy")
        result["scenarios"][label] = entry
    return result


# -- report ------------------------------------------------------------------------------
def _pct(x):
    return "—" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{100 * x:.2f} %"


def markdown(report):
    lines = [f"# Collision-aware IK, {report['date']}", "",
             f"`{report['command']}`", "",
             f"{report['machine']}; load average {report['load_start']} at the start, "
             f"{report['load_end']} at the end.", "",
             "| arm | scenario | seeds | check µs median / p99 (random; free states) | "
             "off: SUCCESS in mesh collision | on: SUCCESS in mesh collision | "
             "on: success ≤ 5 ms | on: not solved | FK / limit failures (off, on) | "
             "median ms off / on (×) | p99 ms off / on (×) |"
             + (" busy: on success ≤ 5 ms, median / p99 ms |" if report["busy"] else ""),
             "|---" * (11 + bool(report["busy"])) + "|"]
    for arm, res in report["arms"].items():
        for label, entry in res["scenarios"].items():
            cost = entry["check_cost"]
            cell = (f"{cost['random']['median_us']:.1f} / {cost['random']['p99_us']:.0f}; "
                    f"{cost['free']['median_us']:.1f} / {cost['free']['p99_us']:.0f}")
            for kind, by in entry["solves"].items():
                off, on = by["off"], by["on"]
                fails = {k: v for k, v in on["statuses"].items() if k != "converged"}
                mo, mn = off["time"]["median_ms"], on["time"]["median_ms"]
                po, pn = off["time"]["p99_ms"], on["time"]["p99_ms"]
                row = [arm, label + (f" ({len(entry['obstacles'])} boxes)"
                                     if "obstacles" in entry else ""), kind, cell,
                       f"{off['mesh_collisions']} ({_pct(off['mesh_collision_share'])})",
                       f"{on['mesh_collisions']}",
                       f"{on['ok']}/{on['n']} ({_pct(on['ok_share'])})",
                       ", ".join(f"{k} {v}" for k, v in fails.items()) or "0",
                       f"{off['fk_failures']}/{off['limit_failures']}, "
                       f"{on['fk_failures']}/{on['limit_failures']}",
                       f"{mo:.3f} / {mn:.3f} ({mn / mo:.2f}×)",
                       f"{po:.3f} / {pn:.3f} ({pn / po:.2f}×)"]
                if report["busy"]:
                    b = entry["busy"][kind]["on"]
                    row.append(f"{_pct(b['ok_share'])}, {b['time']['median_ms']:.3f} / "
                               f"{b['time']['p99_ms']:.3f}")
                lines.append("| " + " | ".join(row) + " |")
                cell = "″"
    lines += ["", "Most frequent colliding pairs with avoid_collisions off (mesh check):", ""]
    for arm, res in report["arms"].items():
        for label, entry in res["scenarios"].items():
            pairs = {}
            for by in entry["solves"].values():
                for p, c in by["off"]["pairs"].items():
                    pairs[p] = pairs.get(p, 0) + c
            top = sorted(pairs.items(), key=lambda kv: -kv[1])[:4]
            lines.append(f"- {arm} {label}: " + ("; ".join(f"{p} ({c})" for p, c in top)
                                                  or "none"))
    motion_rows = [(arm, label, e["motions"]) for arm, res in report["arms"].items()
                   for label, e in res["scenarios"].items() if "motions" in e]
    if motion_rows:
        lines += ["", "Published motions (the node's motion check, then the meshes at "
                  "1 ms):", "",
                  "| arm | scenario | motions | refused | passed | states checked at 1 ms "
                  "| passed but colliding | check ms median / p99 |", "|---" * 8 + "|"]
        for arm, label, m in motion_rows:
            lines.append(f"| {arm} | {label} | {m['motions']} | {m['refused']} | "
                         f"{m['passed']} | {m['states_checked_at_1ms']} | "
                         f"{m['passed_but_colliding_states']} | "
                         f"{m['check_ms']['median']:.2f} / {m['check_ms']['p99']:.2f} |")
    lines += ["", "Targets (issue 18):", ""] + [f"- {t}" for t in targets(report)]
    return "\n".join(lines) + "\n"


def targets(report):
    """Each issue-18 target beside the figure this run measured."""
    out = []
    on_hits = off_hits = on_n = on_ok = 0
    worst_share, worst = 1.0, ""
    worst_ratio, worst_ratio_at = 0.0, ""
    for arm, res in report["arms"].items():
        for label, entry in res["scenarios"].items():
            for kind, by in entry["solves"].items():
                on, off = by["on"], by["off"]
                on_hits += on["mesh_collisions"]
                off_hits += off["mesh_collisions"]
                on_n += on["n"]
                on_ok += on["ok"]
                if on["ok_share"] < worst_share:
                    worst_share, worst = on["ok_share"], f"{arm} {label} {kind}"
                ratio = on["time"]["median_ms"] / off["time"]["median_ms"]
                if ratio > worst_ratio:
                    worst_ratio, worst_ratio_at = ratio, f"{arm} {label} {kind}"
    out.append(f"SUCCESS answers in collision (mesh check), avoid_collisions on: {on_hits} "
               f"of {on_n} solves (off: {off_hits}) — target 0: "
               f"{'met' if on_hits == 0 else 'not met'}")
    out.append(f"success ≤ 5 ms with avoid_collisions: {on_ok}/{on_n} "
               f"({_pct(on_ok / on_n if on_n else math.nan)}), worst {_pct(worst_share)} "
               f"({worst}) — target ≥ 99.9 % per arm and seed: "
               f"{'met' if worst_share >= 0.999 else 'not met'}")
    out.append(f"speed-mode median on/off: worst {worst_ratio:.2f}× ({worst_ratio_at}) — "
               f"target ≤ 1.3×: {'met' if worst_ratio <= 1.3 else 'not met'}")
    panda = report["arms"].get("panda")
    if panda:
        c = panda["scenarios"]["self"]["check_cost"]
        worst = max(c["random"]["median_us"], c["free"]["median_us"])
        out.append(f"one self-collision check, panda hulls: median "
                   f"{c['random']['median_us']:.1f} µs on random states, "
                   f"{c['free']['median_us']:.1f} µs on free states — target ≤ 30 µs: "
                   f"{'met' if worst <= 30 else 'not met'}")
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--arms", default=",".join(DEFAULT_ARMS),
                        help="comma-separated arms of real_urdfs.SRDFS")
    parser.add_argument("-n", type=int, default=DEFAULT_N, help="targets per arm")
    parser.add_argument("--seeds", default=",".join(SEED_KINDS),
                        help=f"comma-separated seed kinds of {SEED_KINDS}")
    parser.add_argument("--obstacles", type=int, default=DEFAULT_OBSTACLES,
                        help="boxes of the world scenario (0: self-collision only)")
    parser.add_argument("--busy", action="store_true",
                        help="repeat the avoid_collisions solves with one core spun")
    parser.add_argument("--seed", type=int, default=DEFAULT_SEED, help="RNG seed")
    parser.add_argument("--motions", type=int, default=200,
                        help="joint motions between free states through the node's "
                             "motion check, each passed one checked on the meshes at 1 ms")
    parser.add_argument("--out", default=RESULTS, help="directory of the results")
    args = parser.parse_args(argv)
    arms = [a for a in args.arms.split(",") if a]
    kinds = [k for k in args.seeds.split(",") if k]
    for k in kinds:
        if k not in SEED_KINDS:
            parser.error(f"unknown seed kind {k!r}; expected {SEED_KINDS}")
    for a in arms:
        if a not in ARMS_BY_NAME:
            parser.error(f"unknown arm {a!r}")
    report = report_header("collision_bench.py", argv, {
        "arms": arms, "n": args.n, "seeds": kinds, "obstacles": args.obstacles,
        "busy": args.busy, "seed": args.seed, "budget_ms": BUDGET * 1e3})
    report["busy"] = args.busy
    report["arms"] = {}
    for a in arms:
        report["arms"][a] = run_arm(a, args.n, kinds, args.seed, args.obstacles, args.busy,
                                    args.motions)
    report["load_end"] = load_average()
    text = markdown(report)
    os.makedirs(args.out, exist_ok=True)
    base = write_report(args.out, "collision", report, text, indent=1)
    print(text)
    log(f"wrote {base}.json and .md")


if __name__ == "__main__":
    main()
