"""IK benchmark on TRAC-IK's protocol, extended to what users meet, with the peers in the
same run.

Robots: real URDFs as users bring them, from the PyPI packages example-robot-data and
rtb-data (``real_urdfs.ARMS``), loaded through ``load_robot(urdf, base_link, tip_link)``
with the solver's defaults; a shipped robot file (``config/<name>.yaml``) or any path works
too. For each robot, N joint vectors are drawn uniform within the joint limits from a fixed
RNG seed; the target is FK(q). Every target is solved from three kinds of seed:

* ``mid``: the middle of the limits (``robot.mid``), TRAC-IK's protocol;
* ``random``: uniform within the limits, a fresh one per target;
* ``near``: the solution perturbed by up to 0.1 (rad or m) per joint, clipped to the
  limits, as in tracking.

A sample succeeds when

* the solve's wall time, measured here with ``time.perf_counter`` around the call, is
  within the budget (5 ms by default): a slower answer is a failure, and
* an independent FK check of the returned joints (``ros2_residual_ik.oracle``, never the
  solver's own numbers) gives position error <= 1e-5 m and orientation error <= 1e-5 rad,
  and
* the joints lie within the limits of every limited joint (violations are also counted).

Peers, when installed (they are optional bench extras): TRAC-IK through the ``pytracik``
wheel, and the Robotics Toolbox's C++ ``ik_LM``. Both get the same kinematics through the
URDF of ``ros2_residual_ik.model.urdf.robot_to_urdf``, checked against our FK before use, and the
same tolerance: RTB's tol bounds E = 1/2 e^T e, so tol = 1/2 (1e-5)^2; TRAC-IK bounds each
twist component by eps, so eps = 1e-5/sqrt(3) makes its test imply the 1e-5 norm. The
solvers take turns in blocks of ``--block`` targets (50; the order rotates), so that the
machine's drift falls on all of them alike while each solver's solves run back to back,
as in use: sample by sample, TRAC-IK's threads were still running when the next solver
started.

The first calls of our solver compile numba kernels; ``warmup`` targets (not timed, drawn
from another RNG stream) are solved by every solver first.

Only numpy and the package itself are imported at module level; pytracik,
roboticstoolbox and matplotlib are imported inside the functions that use them.
"""
import argparse
import datetime
import json
import os
import platform
import sys
import tempfile
import time
import zlib
from pathlib import Path

import numpy as np

ROOT = str(Path(__file__).resolve().parent.parent)
try:
    import ros2_residual_ik  # noqa: F401
except ImportError:  # run from a checkout without the package installed
    sys.path.insert(0, ROOT)
if ROOT not in sys.path:  # run as a script: bench.* from the checkout
    sys.path.append(ROOT)
from ros2_residual_ik import Solver, load_robot  # noqa: E402
from ros2_residual_ik.model.config import find_robot_config  # noqa: E402
from ros2_residual_ik.model.transforms import matrix_to_quaternion  # noqa: E402
from ros2_residual_ik.model.urdf import robot_to_urdf  # noqa: E402
from ros2_residual_ik.oracle import check_solution, pose_errors  # noqa: E402

#: Real URDFs (names from real_urdfs.ARMS): the four the issue measured, two with
#: continuous joints, a 7-joint arm on a mobile base, an industrial 6R and a 5-joint arm.
DEFAULT_ROBOTS = ("panda", "ur5", "iiwa14", "puma560", "kinova", "pr2_left", "xarm7",
                  "tiago", "kr16", "so101")
SEED_KINDS = ("mid", "random", "near")
NEAR = 0.1               # "near" seeds: the solution perturbed by up to this per joint
DEFAULT_N = 2000
QUICK_N = 200
DEFAULT_SEED = 42
DEFAULT_BUDGET = 0.005
POSITION_TOLERANCE = 1e-5
ORIENTATION_TOLERANCE = 1e-5
DEFAULT_WARMUP = 20
#: Targets a solver runs back to back before the next solver's turn. Sample by sample
#: (block 1), TRAC-IK's two threads were still running when the next solver started:
#: ours took 2.5x its median from near seeds beside TRAC-IK, 1.1x beside RTB.
DEFAULT_BLOCK = 50
PEERS = ("trac_ik", "rtb_ik_lm")
OURS = "residual_ik"
FK_AGREEMENT = 1e-9  # a peer's FK must match ours to this (m and rad) before it is used
#: The peers' tolerances that match ours: RTB's E = 1/2 e^T e <= tol, TRAC-IK's per-twist-
#: component bound eps (sqrt(3) eps bounds the norm).
RTB_TOL = 0.5 * POSITION_TOLERANCE ** 2
TRACIK_EPS = POSITION_TOLERANCE / np.sqrt(3.0)


def resolve_robot(name):
    """A robot by name: an arm URDF of real_urdfs.ARMS through load_robot (the URDF
    warnings are returned, not printed), else a robot file (config/<name>.yaml or a path).
    Returns (robot, where it came from, warnings)."""
    import warnings

    from bench.real_urdfs import ARMS_BY_NAME, urdf_path
    arm = ARMS_BY_NAME.get(name)
    if arm is None or name.startswith("config:"):
        path = find_robot_config(name.split(":", 1)[-1])
        return load_robot(path), str(path), []
    path = urdf_path(arm)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        robot = load_robot(path, base_link=arm.base_link, tip_link=arm.tip_link)
    robot.name = arm.name
    return robot, f"{arm.package}: {arm.file} ({arm.base_link} -> {arm.tip_link})", \
        [str(w.message) for w in caught]


def sample_seeds(robot, qs, kind, seed):
    """One seed per target: ``mid``, ``random`` (uniform in the limits) or ``near`` (the
    target's joints moved by up to NEAR per joint, clipped to the limits)."""
    n = len(qs)
    if kind == "mid":
        return np.tile(robot.mid, (n, 1))
    rng = np.random.default_rng([int(seed), zlib.crc32(robot.name.encode()),
                                 SEED_KINDS.index(kind)])
    if kind == "random":
        return np.array([robot.random_q(rng) for _ in range(n)]).reshape(n, robot.n)
    if kind == "near":
        near = qs + rng.uniform(-NEAR, NEAR, size=qs.shape)
        lo = np.where(robot.limited, robot.lower, -np.inf)
        hi = np.where(robot.limited, robot.upper, np.inf)
        return np.array([robot.wrap(x) for x in np.clip(near, lo, hi)]).reshape(qs.shape)
    raise ValueError(f"unknown seed kind {kind!r}; expected one of {SEED_KINDS}")


def sample_problems(robot, n, seed):
    """n joint vectors uniform within the limits and their FK targets. The stream depends
    on (seed, robot name) only, so it does not change with the list of robots."""
    rng = np.random.default_rng([int(seed), zlib.crc32(robot.name.encode())])
    qs = np.array([robot.random_q(rng) for _ in range(n)]).reshape(n, robot.n)
    targets = np.array([robot.fk(q) for q in qs]).reshape(n, 4, 4)
    return qs, targets


# --------------------------------------------------------------------------------------
# Solver adapters: prepare(target) is untimed input conversion; solve(prepared, seed) is
# the timed call and returns (q or None, claimed success, iterations, restarts, status).
# --------------------------------------------------------------------------------------
class OursAdapter:
    name = OURS

    def __init__(self, robot, budget, tolerance=POSITION_TOLERANCE, options=None,
                 name=None):
        if name:
            self.name = name
        self.robot = robot
        self.budget = budget
        self.tolerance = tolerance
        self.options = dict(options or {})
        self._solver = Solver(robot, tolerance=tolerance, timeout=budget, **self.options)
        self.description = "ros2_residual_ik.Solver"

    def prepare(self, target):
        return target

    def solve(self, target, seed):
        r = self._solver.solve(target, seed=seed)
        status = getattr(r.status, "value", r.status)  # a str enum -> "timeout"
        return r.q, bool(r.success), r.iterations, r.restarts, str(status)


class TracIKAdapter:
    """TRAC-IK (pytracik's binding of trac_ik_lib), Speed mode, its 5 ms default timeout
    and eps = 1e-5. TRAC-IK accepts a pose when each component of KDL's twist difference
    is within eps, so its accepted answers can be up to sqrt(3) eps off in norm; the
    independent check here applies the benchmark's norms to them like to any other."""
    name = "trac_ik"

    def __init__(self, robot, urdf, budget, eps=TRACIK_EPS):
        import pytracik  # noqa: F401  (optional bench extra)
        self._pt = pytracik
        self.robot = robot
        self._ik = pytracik.TRAC_IK(robot.base_frame, robot.tip_frame, urdf, float(budget),
                                    float(eps), pytracik.SolveType.Speed)
        dof = pytracik.get_num_joints(self._ik)
        if dof != robot.n:
            raise RuntimeError(f"TRAC-IK found {dof} joints between {robot.base_frame} and "
                               f"{robot.tip_frame}, expected {robot.n}")
        self.description = (f"pytracik {_version('pytracik')} (TRAC-IK, Speed, "
                            f"timeout {budget * 1e3:g} ms, eps {eps:g})")

    def fk(self, q):
        return np.asarray(self._pt.fk(self._ik, np.asarray(q, dtype=float)))

    def prepare(self, target):
        x, y, z, w = matrix_to_quaternion(target[:3, :3])
        p = target[:3, 3]
        return (float(p[0]), float(p[1]), float(p[2]), float(x), float(y), float(z), float(w))

    def solve(self, prepared, seed):
        r = self._pt.ik(self._ik, seed, *prepared)
        ok = r[0] >= 0
        return (np.asarray(r[1:], dtype=float) if ok else None), bool(ok), None, None, \
            ("found" if ok else "no_solution")


class RTBAdapter:
    """Robotics Toolbox for Python: the C++ Levenberg-Marquardt ``ETS.ik_LM`` on the ETS
    read from the same URDF. Its tolerance is on E = 0.5 e^T e (e: position error and
    angle-axis error); tol = 5e-11 makes E <= tol imply both errors <= 1e-5. It has no
    timeout: ilimit iterations per search, slimit searches (random restarts)."""
    name = "rtb_ik_lm"

    def __init__(self, robot, urdf, budget, tol=RTB_TOL, ilimit=30, slimit=100):
        import roboticstoolbox as rtb  # optional bench extra
        from roboticstoolbox.models.URDF.URDFRobot import URDF_file
        self.robot = robot
        with tempfile.NamedTemporaryFile("w", suffix=".urdf", delete=False) as f:
            f.write(urdf)
            path = f.name
        try:
            elinks, name = URDF_file(path)[:2]
        finally:
            os.unlink(path)
        self._robot = rtb.Robot(elinks, name=name)
        self.ets = self._robot.ets(start=robot.base_frame, end=robot.tip_frame)
        if self.ets.n != robot.n:
            raise RuntimeError(f"the toolbox's ETS has {self.ets.n} joints, expected {robot.n}")
        self.tol, self.ilimit, self.slimit = tol, ilimit, slimit
        self.description = (f"roboticstoolbox-python {_version('roboticstoolbox-python')} "
                            f"ETS.ik_LM (C++, chan), tol {tol:g}, ilimit {ilimit}, "
                            f"slimit {slimit}, joint_limits=True")

    def fk(self, q):
        return np.asarray(self.ets.eval(np.asarray(q, dtype=float)))

    def prepare(self, target):
        return np.ascontiguousarray(target, dtype=float)

    def solve(self, target, seed):
        s = self.ets.ik_LM(target, q0=seed, ilimit=self.ilimit, slimit=self.slimit,
                           tol=self.tol, joint_limits=True)
        ok = bool(s.success)
        return np.asarray(s.q, dtype=float), ok, int(s.iterations), \
            max(int(s.searches) - 1, 0), ("found" if ok else "no_solution")


def _version(dist):
    try:
        from importlib.metadata import version
        return version(dist)
    except Exception:  # pragma: no cover - metadata missing
        return "unknown"


def fk_agreement(robot, peer, n=50, seed=7):
    """Largest (position, orientation) difference between a peer's FK and ours over n
    random joint vectors."""
    rng = np.random.default_rng(seed)
    worst = [0.0, 0.0]
    for _ in range(n):
        q = robot.random_q(rng)
        pos, ori = pose_errors(robot.fk(q), peer.fk(q))
        worst = [max(worst[0], pos), max(worst[1], ori)]
    return tuple(worst)


def make_peers(robot, names, budget, log, tracik_eps=TRACIK_EPS):
    """The peers that can run on this robot, each checked for FK agreement, and a dict of
    the reasons the others were skipped."""
    peers, skipped = [], {}
    if not names:
        return peers, skipped
    try:
        urdf = robot_to_urdf(robot)
    except Exception as exc:  # ImportError until urdf.py exists, or an export error
        for name in names:
            skipped[name] = f"no URDF export: {type(exc).__name__}: {exc}"
        log(f"[{robot.name}] peers skipped: no URDF ({exc})")
        return peers, skipped
    factories = {"trac_ik": lambda: TracIKAdapter(robot, urdf, budget, eps=tracik_eps),
                 "rtb_ik_lm": lambda: RTBAdapter(robot, urdf, budget)}
    for name in names:
        try:
            peer = factories[name]()
        except ImportError as exc:
            pkg = "pytracik" if name == "trac_ik" else "roboticstoolbox-python"
            skipped[name] = f"not installed ({exc}); pip install {pkg}"
            log(f"[{robot.name}] {name} skipped: {pkg} is not installed (docs/benchmarks.md)")
            continue
        except Exception as exc:
            skipped[name] = f"{type(exc).__name__}: {exc}"
            log(f"[{robot.name}] {name} skipped: {exc}")
            continue
        pos, ori = fk_agreement(robot, peer)
        if pos > FK_AGREEMENT or ori > FK_AGREEMENT:
            skipped[name] = f"FK differs from ours by {pos:.3g} m / {ori:.3g} rad"
            log(f"[{robot.name}] {name} skipped: {skipped[name]}")
            continue
        peer.fk_agreement = (pos, ori)
        peers.append(peer)
    return peers, skipped


# --------------------------------------------------------------------------------------
# Running
# --------------------------------------------------------------------------------------
def _timed_solve(solver, target, seed):
    """The timed call alone: (q, claimed, iterations, restarts, status, elapsed)."""
    prepared = solver.prepare(target)
    t0 = time.perf_counter()
    try:
        q, claimed, iterations, restarts, status = solver.solve(prepared, seed)
    except Exception as exc:  # a solver raising is a failed sample, recorded as such
        elapsed = time.perf_counter() - t0
        q, claimed, iterations, restarts, status = None, False, None, None, \
            f"raised {type(exc).__name__}"
    else:
        elapsed = time.perf_counter() - t0
    q = None if q is None else np.array(q, dtype=float)
    return q, claimed, iterations, restarts, status, elapsed


def _record(solver, robot, target, seed, budget):
    return _verified(robot, target, budget, *_timed_solve(solver, target, seed))


def _verified(robot, target, budget, q, claimed, iterations, restarts, status, elapsed):
    """A sample's record: the independent check of a timed solve's answer."""
    check = check_solution(robot, target, q, POSITION_TOLERANCE, ORIENTATION_TOLERANCE)
    in_time = elapsed <= budget
    success = check.accurate and not check.limit_violation and in_time
    if success:
        outcome = "success"
    elif not claimed:
        outcome = status if status not in ("found", "success", "converged") else "not_found"
    elif not check.accurate:
        outcome = "inaccurate"
    elif check.limit_violation:
        outcome = "limit_violation"
    else:
        outcome = "over_budget"
    return {"time": elapsed, "success": success, "claimed": claimed,
            "accurate": check.accurate, "limit_violation": check.limit_violation,
            "position_error": check.position_error,
            "orientation_error": check.orientation_error,
            "limit_excess": check.limit_excess,
            "iterations": iterations, "restarts": restarts, "status": status,
            "outcome": outcome}


def summarize(records, budget):
    """Summary of one solver's records on one robot."""
    n = len(records)
    t = np.array([r["time"] for r in records])
    it = [r["iterations"] for r in records if r["iterations"] is not None]
    rs = [r["restarts"] for r in records if r["restarts"] is not None]
    outcomes, statuses = {}, {}
    for r in records:
        outcomes[r["outcome"]] = outcomes.get(r["outcome"], 0) + 1
        if not r["success"]:
            statuses[r["status"]] = statuses.get(r["status"], 0) + 1
    successes = int(sum(r["success"] for r in records))
    ok_t = t[[r["success"] for r in records]] if n else t
    return {
        "n": n,
        "successes": successes,
        "success_rate": successes / n if n else float("nan"),
        "claimed_success_rate": sum(r["claimed"] for r in records) / n if n else float("nan"),
        "accurate_rate": sum(r["accurate"] for r in records) / n if n else float("nan"),
        "median_time": float(np.median(t)) if n else float("nan"),
        "mean_time": float(np.mean(t)) if n else float("nan"),
        "p99_time": float(np.percentile(t, 99)) if n else float("nan"),
        "median_time_successes": float(np.median(ok_t)) if len(ok_t) else float("nan"),
        "mean_iterations": float(np.mean(it)) if it else None,
        "mean_restarts": float(np.mean(rs)) if rs else None,
        "limit_violations": int(sum(r["limit_violation"] for r in records)),
        "max_limit_excess": float(max([r["limit_excess"] for r in records], default=0.0)),
        "first_attempt_successes": int(sum(r["success"] and r["restarts"] == 0
                                           for r in records)),
        "mean_restarts_successes": float(np.mean([r["restarts"] for r in records
                                                  if r["success"] and r["restarts"] is not None]))
        if any(r["success"] and r["restarts"] is not None for r in records) else None,
        "inaccurate_claims": {"count": int(sum(r["claimed"] and not r["accurate"]
                                               for r in records)),
                              "max_position_error": _max_err(records, "position_error"),
                              "max_orientation_error": _max_err(records, "orientation_error")},
        "over_budget": int(sum(r["time"] > budget for r in records)),
        "outcomes": outcomes,
        "failure_statuses": statuses,
    }


def _max_err(records, key):
    v = [r[key] for r in records if r["claimed"] and not r["accurate"]
         and np.isfinite(r[key])]
    return float(max(v)) if v else None


def success_vs_budget(times, successes_ignoring_time, budgets):
    """Success rate at each budget b: accurate, within limits, and time <= b."""
    t = np.asarray(times)
    ok = np.asarray(successes_ignoring_time, dtype=bool)
    return [float(np.mean(ok & (t <= b))) if len(t) else float("nan") for b in budgets]


def _solver_entry(s, rec, budget):
    entry = {"description": s.description, **summarize(rec, budget),
             "samples": {
                 "time": [r["time"] for r in rec],
                 "success": [r["success"] for r in rec],
                 "success_ignoring_time": [r["accurate"] and not r["limit_violation"]
                                           for r in rec],
                 "position_error": [r["position_error"] for r in rec],
                 "orientation_error": [r["orientation_error"] for r in rec],
                 "iterations": [r["iterations"] for r in rec],
                 "restarts": [r["restarts"] for r in rec],
                 "outcome": [r["outcome"] for r in rec]}}
    if hasattr(s, "fk_agreement"):
        entry["fk_agreement"] = {"position": s.fk_agreement[0],
                                 "orientation": s.fk_agreement[1]}
    return entry


def _comparison(o, e):
    def ratio(a, b):
        return a / b if b > 0 else float("nan")
    return {"median_time_ratio": ratio(o["median_time"], e["median_time"]),
            "p99_time_ratio": ratio(o["p99_time"], e["p99_time"]),
            "mean_time_ratio": ratio(o["mean_time"], e["mean_time"]),
            "success_rate_difference": o["success_rate"] - e["success_rate"]}


def variant_name(options):
    return OURS + "[" + ",".join(f"{k}={v}" for k, v in options.items()) + "]"


def run_robot(robot, n, seed, budget, peer_names, warmup, log, options=None,
              tracik_eps=TRACIK_EPS, seed_kinds=SEED_KINDS, verify="each", variants=(),
              block=DEFAULT_BLOCK):
    """All solvers on one robot, taking turns every ``block`` targets (1: sample by
    sample). ``verify`` "each" checks every answer right after its solve (the protocol
    the issue measured: the check's scipy work runs between solves), "after" checks them
    once the robot's run is over (between solves only the solvers run)."""
    skipped = {}
    solvers = [OursAdapter(robot, budget, options=options)]
    # other configurations of ours, in the same run (compared in the table, not ratioed)
    solvers += [OursAdapter(robot, budget, options={**(options or {}), **v},
                            name=variant_name(v)) for v in variants]
    peers, skipped_peers = make_peers(robot, peer_names, budget, log, tracik_eps)
    skipped.update(skipped_peers)
    solvers += peers
    # Warm-up (numba compiles on the first calls): untimed targets from another stream.
    if warmup:
        wq, wt = sample_problems(robot, warmup, seed + 1_000_003)
        for s in solvers:
            for T in wt:
                try:
                    s.solve(s.prepare(T), robot.mid.copy())
                except Exception:
                    pass
    qs, targets = sample_problems(robot, n, seed)
    seeds = {kind: sample_seeds(robot, qs, kind, seed) for kind in seed_kinds}
    records = {kind: {s.name: [] for s in solvers} for kind in seed_kinds}
    step = max(1, n // 10)
    t_start = time.perf_counter()
    turn = 0
    block = max(1, int(block))
    for b0 in range(0, n, block):
        # each solver runs the block's targets back to back, the order rotating from block
        # to block: the machine's drift falls on all of them alike, and one solver's
        # leftover work (TRAC-IK's threads) lands on the next solver once per block, not
        # on every sample
        for kind in seed_kinds:
            k = turn % len(solvers)
            turn += 1
            for s in solvers[k:] + solvers[:k]:
                for i in range(b0, min(n, b0 + block)):
                    if verify == "each":
                        records[kind][s.name].append(
                            _record(s, robot, targets[i], seeds[kind][i].copy(), budget))
                    else:
                        records[kind][s.name].append(
                            (i, _timed_solve(s, targets[i], seeds[kind][i].copy())))
        i = min(n, b0 + block) - 1
        if verify == "each" and ((i + 1) % step < block or i + 1 == n):
            parts = []
            for kind in seed_kinds:
                rec = records[kind][OURS]
                rate = 100.0 * sum(r["success"] for r in rec) / len(rec)
                med = 1e3 * float(np.median([r["time"] for r in rec]))
                parts.append(f"{kind} {rate:.1f}% med {med:.3f} ms")
            log(f"[{robot.name}] {i + 1}/{n} ({100 * (i + 1) // n}%) "
                f"{time.perf_counter() - t_start:.1f} s, ours: " + "; ".join(parts))
    if verify != "each":
        for kind in seed_kinds:
            for name, rec in records[kind].items():
                records[kind][name] = [_verified(robot, targets[i], budget, *timed)
                                       for i, timed in rec]
        log(f"[{robot.name}] {n} targets in {time.perf_counter() - t_start:.1f} s, "
            "checked after the run")
    out = {"n_joints": robot.n, "joint_names": robot.joint_names,
           "joint_types": robot.joint_types,
           "base_frame": robot.base_frame, "tip_frame": robot.tip_frame,
           "config": str(robot.source), "skipped_peers": skipped, "seeds": {}}
    for kind in seed_kinds:
        entry = {"solvers": {s.name: _solver_entry(s, records[kind][s.name], budget)
                             for s in solvers}, "comparison": {}}
        o = entry["solvers"][OURS]
        for p in peers:
            entry["comparison"][p.name] = _comparison(o, entry["solvers"][p.name])
        out["seeds"][kind] = entry
    return out


def run_benchmark(robots=DEFAULT_ROBOTS, n=DEFAULT_N, seed=DEFAULT_SEED,
                  budget=DEFAULT_BUDGET, peers=PEERS, warmup=DEFAULT_WARMUP,
                  out_dir=None, plot=True, log=None, options=None, command=None,
                  tracik_eps=TRACIK_EPS, seed_kinds=SEED_KINDS, verify="each",
                  variants=(), block=DEFAULT_BLOCK):
    """Run the benchmark; returns the results dict and, with out_dir, writes
    results.json, results.md and (matplotlib permitting) success_vs_budget.png there."""
    log = log or (lambda msg: print(msg, file=sys.stderr, flush=True))
    results = {"meta": _meta(n, seed, budget, warmup, peers, options, command),
               "robots": {}}
    results["meta"]["tracik_eps"] = tracik_eps
    results["meta"]["rtb_tol"] = RTB_TOL
    results["meta"]["seed_kinds"] = list(seed_kinds)
    results["meta"]["near"] = NEAR
    results["meta"]["verify"] = verify
    results["meta"]["block"] = block
    results["meta"]["variants"] = [dict(v) for v in variants]
    results["meta"]["load_average_start"] = _loadavg()
    for name in robots:
        robot, where, load_warnings = resolve_robot(name)
        log(f"[{robot.name}] {robot.n} joints from {where}; N={n}, seed={seed}, "
            f"budget {budget * 1e3:g} ms, warm-up {warmup}, seeds {','.join(seed_kinds)}")
        for w in load_warnings:
            log(f"[{robot.name}] load_robot warned: {w}")
        entry = run_robot(robot, n, seed, budget, list(peers), warmup, log, options,
                          tracik_eps, seed_kinds, verify, variants, block)
        entry["source"] = where
        entry["load_warnings"] = load_warnings
        results["robots"][robot.name] = entry
    results["meta"]["load_average_end"] = _loadavg()
    if out_dir is not None:
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        with open(out_dir / "results.json", "w", encoding="utf-8") as f:
            json.dump(results, f, indent=1, allow_nan=True)
        md = markdown_table(results)
        (out_dir / "results.md").write_text(md, encoding="utf-8")
        written = [out_dir / "results.json", out_dir / "results.md"]
        if plot:
            png = plot_success_vs_budget(results, out_dir / "success_vs_budget.png", log)
            if png:
                written.append(png)
        log("wrote " + ", ".join(str(w) for w in written))
    return results


def _loadavg():
    """1, 5 and 15 minute load averages (the machine is shared: other work slows every
    solver, TRAC-IK's two threads most)."""
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except (AttributeError, OSError):
        return None


def _git_state():
    """Commit of the checkout the package runs from, and its modified files (the solver
    may be measured with uncommitted changes)."""
    import subprocess
    root = Path(__file__).resolve().parent.parent
    try:
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], check=True,
                              capture_output=True, text=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain",
                                "--untracked-files=no"], check=True, capture_output=True,
                               text=True, timeout=10).stdout.split("\n")
        return {"commit": head, "modified": [d[3:] for d in dirty if d.strip()]}
    except Exception:
        return None


def _meta(n, seed, budget, warmup, peers, options, command):
    import numba
    import scipy
    return {
        "git": _git_state(),
        "protocol": "uniform random q within limits, target FK(q); seeds mid (TRAC-IK's), "
                    "random, near (solution + U(-0.1, 0.1) per joint); success = "
                    "independent FK check pos <= 1e-5 m and orientation <= 1e-5 rad, "
                    "within limits, wall time <= budget",
        "n": n, "rng_seed": seed, "budget": budget, "warmup": warmup,
        "position_tolerance": POSITION_TOLERANCE,
        "orientation_tolerance": ORIENTATION_TOLERANCE,
        "peers_requested": list(peers), "solver_options": dict(options or {}),
        "command": command,
        "date": datetime.datetime.now().isoformat(timespec="seconds"),
        "host": {"python": platform.python_version(), "machine": platform.machine(),
                 "cpus": os.cpu_count(), "platform": platform.platform()},
        "versions": {"ros2_residual_ik": _version("ros2_residual_ik"),
                     "numpy": np.__version__, "scipy": scipy.__version__,
                     "numba": numba.__version__,
                     "pytracik": _version("pytracik"),
                     "roboticstoolbox-python": _version("roboticstoolbox-python")},
    }


# --------------------------------------------------------------------------------------
# Output
# --------------------------------------------------------------------------------------
def _fmt(x, scale=1.0, digits=3):
    if x is None or (isinstance(x, float) and not np.isfinite(x)):
        return "–"
    return f"{x * scale:.{digits}f}"


def _git_note(meta):
    g = meta.get("git")
    if not g:
        return ""
    mods = [m for m in g["modified"] if m.startswith("ros2_residual_ik/")
            and not m.endswith("benchmark.py")]
    return f", commit {g['commit'][:7]}" + (f" + uncommitted {', '.join(mods)}" if mods else "")


def _load_note(meta):
    a, b = meta.get("load_average_start"), meta.get("load_average_end")
    return f", load average {a[0]:g} at start, {b[0]:g} at end" if a and b else ""


def _sci(x):
    return "–" if x is None else f"{x:.3g}"


#: The issue's targets, checked in the ratio table: median ours/peer, p99 ours/RTB
#: (issue 20's; issue 8's were 0.6x RTB and 0.3x TRAC-IK).
TARGETS = {"success": 0.999, "median_vs_rtb": 0.5, "median_vs_trac_ik": 0.15,
           "p99_vs_rtb": 1.0}


def markdown_table(results):
    m = results["meta"]
    kinds = m.get("seed_kinds", SEED_KINDS)
    lines = [f"IK benchmark: N = {m['n']} targets per robot and seed kind ({', '.join(kinds)}),"
             f" RNG seed {m['rng_seed']}, budget {m['budget'] * 1e3:g} ms, tolerance "
             f"{m['position_tolerance']:g} m / {m['orientation_tolerance']:g} rad "
             f"(independent FK); RTB tol {m.get('rtb_tol', RTB_TOL):.3g}, TRAC-IK eps "
             f"{m.get('tracik_eps', TRACIK_EPS):.3g}; warm-up {m['warmup']} solves per solver "
             f"excluded; answers checked {m.get('verify', 'each')}"
             f"{' (right after each solve)' if m.get('verify', 'each') == 'each' else ''}; "
             f"solvers take turns every {m.get('block', 1)} target(s)."
             f" {m['date']}, {m['host']['cpus']} CPUs" + _git_note(m)
             + _load_note(m) + ".", "",
             "| robot | seed | solver | success % | median ms | p99 ms | mean ms | "
             "mean iter | mean restarts | limit viol. | failures |",
             "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---|"]
    for rname, r in results["robots"].items():
        for kind, e in r["seeds"].items():
            for sname, s in e["solvers"].items():
                fails = ", ".join(f"{k} {v}" for k, v in sorted(s["outcomes"].items(),
                                                                 key=lambda kv: -kv[1])
                                  if k != "success") or "–"
                bold = "**" if sname == OURS else ""
                lines.append(
                    f"| {rname} ({r['n_joints']}) | {kind} | {bold}{sname}{bold} | "
                    f"{100 * s['success_rate']:.2f} | {_fmt(s['median_time'], 1e3)} | "
                    f"{_fmt(s['p99_time'], 1e3)} | {_fmt(s['mean_time'], 1e3)} | "
                    f"{_fmt(s['mean_iterations'], 1, 1)} | {_fmt(s['mean_restarts'], 1, 2)} | "
                    f"{s['limit_violations']} | {fails} |")
    rows = [(rname, kind, e) for rname, r in results["robots"].items()
            for kind, e in r["seeds"].items() if e["comparison"]]
    if rows:
        t = TARGETS
        lines += ["", "Same-run ratios ours/peer (targets: median <= "
                  f"{t['median_vs_rtb']}x RTB and <= {t['median_vs_trac_ik']}x TRAC-IK, p99 <= "
                  f"{t['p99_vs_rtb']}x RTB, success >= {100 * t['success']:g} %; * = met):", "",
                  "| robot | seed | median / RTB | median / TRAC-IK | p99 / RTB | "
                  "success ours % |", "|---|---|---:|---:|---:|---:|"]
        for rname, kind, e in rows:
            c = e["comparison"]
            ok = e["solvers"][OURS]["success_rate"]

            def cell(peer, key, limit, c=c):
                if peer not in c:
                    return "–"
                v = c[peer][key]
                return f"{v:.2f}" + ("*" if v <= limit else "")
            lines.append(f"| {rname} | {kind} | "
                         f"{cell('rtb_ik_lm', 'median_time_ratio', t['median_vs_rtb'])} | "
                         f"{cell('trac_ik', 'median_time_ratio', t['median_vs_trac_ik'])} | "
                         f"{cell('rtb_ik_lm', 'p99_time_ratio', t['p99_vs_rtb'])} | "
                         f"{100 * ok:.2f}{'*' if ok >= t['success'] else ''} |")
    notes = []
    for rname, r in results["robots"].items():
        for kind, e in r["seeds"].items():
            for sname, s in e["solvers"].items():
                if s["limit_violations"]:
                    notes.append(f"- {rname} {kind} {sname}: {s['limit_violations']} limit "
                                 f"violations, at most {s['max_limit_excess']:.3g} outside")
                bad = s["inaccurate_claims"]
                if bad["count"]:
                    notes.append(f"- {rname} {kind} {sname}: {bad['count']} answers reported "
                                 "as solutions failed the independent check (worst "
                                 f"{_sci(bad['max_position_error'])} m, "
                                 f"{_sci(bad['max_orientation_error'])} rad)")
    if notes:
        lines += [""] + notes
    skipped = [(rname, p, why) for rname, r in results["robots"].items()
               for p, why in r["skipped_peers"].items()]
    if skipped:
        lines += [""] + [f"- {rname}: {p} skipped: {why}" for rname, p, why in skipped]
    lines += ["", "Robots: " + "; ".join(f"{rname}: {r.get('source', r['config'])}"
                                         for rname, r in results["robots"].items())]
    lines += ["", "success %: independent FK check, within limits and within the budget. "
              "Times are wall time of every sample, failures included."]
    lines += ["", "Solvers: " + "; ".join(sorted({f"{k}: {s['description']}"
                                                  for r in results["robots"].values()
                                                  for e in r["seeds"].values()
                                                  for k, s in e["solvers"].items()}))]
    return "\n".join(lines) + "\n"


def plot_success_vs_budget(results, path, log=print):
    """Success rate against time budget per robot (one panel each; a line per solver and
    seed kind), from the recorded per-sample times. Returns the path, or None when
    matplotlib is missing."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        log("plot skipped: matplotlib is not installed (pip install matplotlib)")
        return None
    budget = results["meta"]["budget"]
    budgets = np.geomspace(2e-5, budget, 120)
    names = list(results["robots"])
    cols = min(3, len(names)) or 1
    rows = (len(names) + cols - 1) // cols or 1
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.4 * rows), squeeze=False)
    styles = {"mid": "-", "random": "--", "near": ":"}
    for ax, rname in zip(axes.flat, names, strict=False):
        for kind, e in results["robots"][rname]["seeds"].items():
            for k, (sname, s) in enumerate(e["solvers"].items()):
                rate = success_vs_budget(s["samples"]["time"],
                                         s["samples"]["success_ignoring_time"], budgets)
                ax.plot(budgets * 1e3, np.array(rate) * 100, styles.get(kind, "-"),
                        color=f"C{k}", label=f"{sname} {kind}")
        ax.set_xscale("log")
        ax.set_title(rname)
        ax.set_xlabel("time budget [ms]")
        ax.set_ylabel("success [%]")
        ax.set_ylim(0, 101)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=6, loc="lower right")
    for ax in list(axes.flat)[len(names):]:
        ax.axis("off")
    fig.suptitle(f"IK success vs time budget (N={results['meta']['n']}, each solver's own "
                 f"timeout {budget * 1e3:g} ms)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


# --------------------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------------------
def add_arguments(parser):
    parser.add_argument("--robots", default=",".join(DEFAULT_ROBOTS),
                        help="comma-separated arm names of bench/real_urdfs.py (real URDFs), "
                             "'all-arms' for every one that loads, or robot files "
                             "(config:<name> for config/<name>.yaml, or a path) (default: "
                             f"{','.join(DEFAULT_ROBOTS)})")
    parser.add_argument("-n", "--samples", type=int, default=None,
                        help=f"random targets per robot (default {DEFAULT_N})")
    parser.add_argument("--quick", action="store_true",
                        help=f"smoke run with N={QUICK_N} (unless -n is given)")
    parser.add_argument("--seed", type=int, default=DEFAULT_SEED,
                        help=f"RNG seed of the targets (default {DEFAULT_SEED})")
    parser.add_argument("--budget", type=float, default=DEFAULT_BUDGET * 1e3,
                        help="time budget per solve in ms, also every solver's timeout "
                             f"(default {DEFAULT_BUDGET * 1e3:g})")
    parser.add_argument("--warmup", type=int, default=DEFAULT_WARMUP,
                        help="untimed solves per solver and robot before timing, so that "
                             f"numba's JIT compile is excluded (default {DEFAULT_WARMUP}; "
                             "0 includes it)")
    parser.add_argument("--peers", default="auto",
                        help="comma-separated peers among " + ", ".join(PEERS)
                             + "; 'auto' (default) = all, skipping those not installed; "
                               "'none' = ours only")
    parser.add_argument("--tracik-eps", type=float, default=TRACIK_EPS,
                        help="TRAC-IK's eps (bound on each twist component; default "
                             f"{TRACIK_EPS:.4g} = 1e-5/sqrt(3), so that it implies our norm)")
    parser.add_argument("--variant", action="append", default=[],
                        metavar="KEY=VALUE[,KEY=VALUE]",
                        help="another configuration of our solver run beside the default "
                             "in the same run, e.g. residual=xyz (repeatable)")
    parser.add_argument("--verify", choices=("each", "after"), default="each",
                        help="check each answer right after its solve (default, the "
                             "issue's protocol) or all after the robot's run, so that only "
                             "the solvers run between timed solves")
    parser.add_argument("--block", type=int, default=DEFAULT_BLOCK,
                        help="targets each solver runs back to back before the next "
                             f"solver's turn (default {DEFAULT_BLOCK}; 1: sample by sample)")
    parser.add_argument("--seeds", default=",".join(SEED_KINDS),
                        help="comma-separated seed kinds among " + ", ".join(SEED_KINDS)
                             + " (default: all)")
    parser.add_argument("--out", default=None,
                        help="output folder (default bench/results/<date-time>)")
    parser.add_argument("--no-plot", action="store_true", help="skip the matplotlib plot")
    parser.add_argument("--option", action="append", default=[], metavar="KEY=VALUE",
                        help="extra option passed to our solve() (repeatable)")
    return parser


def _parse_value(text):
    try:
        return json.loads(text)
    except ValueError:
        return text


def run_from_args(args, command=None):
    n = args.samples if args.samples is not None else (QUICK_N if args.quick else DEFAULT_N)
    peers = [] if args.peers == "none" else (
        list(PEERS) if args.peers == "auto" else [p.strip() for p in args.peers.split(",")
                                                 if p.strip()])
    unknown = [p for p in peers if p not in PEERS]
    if unknown:
        raise SystemExit(f"unknown peer(s) {unknown}; choose among {', '.join(PEERS)}")
    options = {}
    for kv in args.option:
        key, _, value = kv.partition("=")
        options[key] = _parse_value(value)
    out = args.out
    if out is None:
        root = Path(__file__).resolve().parent.parent
        base = root / "bench" / "results" if (root / "bench").is_dir() \
            else Path.cwd() / "bench_results"
        out = base / datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    robots = [r.strip() for r in args.robots.split(",") if r.strip()]
    if robots == ["all-arms"]:
        from bench.real_urdfs import ARMS
        robots = [a.name for a in ARMS if not a.refused]
    kinds = [k.strip() for k in args.seeds.split(",") if k.strip()]
    bad = [k for k in kinds if k not in SEED_KINDS]
    if bad or not kinds:
        raise SystemExit(f"unknown seed kind(s) {bad}; choose among {', '.join(SEED_KINDS)}")
    variants = []
    for text in args.variant:
        v = {}
        for kv in text.split(","):
            key, _, value = kv.partition("=")
            v[key.strip()] = _parse_value(value.strip())
        variants.append(v)
    results = run_benchmark(robots=robots, seed_kinds=kinds, verify=args.verify,
                            variants=variants, block=args.block,
                            n=n, seed=args.seed, budget=args.budget / 1e3, peers=peers,
                            warmup=args.warmup, out_dir=out, plot=not args.no_plot,
                            options=options, command=command, tracik_eps=args.tracik_eps)
    print(markdown_table(results))
    return 0


def main(argv=None):
    parser = add_arguments(argparse.ArgumentParser(
        prog="bench/ik_bench.py",
        description="IK benchmark on TRAC-IK's protocol, with TRAC-IK and the Robotics "
                    "Toolbox side by side when installed (see docs/benchmarks.md)."))
    argv = sys.argv[1:] if argv is None else list(argv)
    return run_from_args(parser.parse_args(argv),
                         command=" ".join(["bench/ik_bench.py"] + argv))


if __name__ == "__main__":
    sys.exit(main())
