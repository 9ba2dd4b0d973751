"""Case 2 benchmark (issue 12): the paper's redundancy resolution against the generalized
inverse, our objective and distance modes against TRAC-IK's Manip1 and Distance, and the
deadline in every mode. Targets and checks are ik_bench.py's (TRAC-IK's protocol):
N joint vectors uniform within the limits, the target is FK(q), every solve starts from
the middle of the limits, and a sample succeeds when ``ros2_residual_ik.oracle`` puts the
answer within 1e-5 m and 1e-5 rad of the target, within the limits, and the wall time
measured here around the call is within the budget.

Parts (all in one run, solvers interleaved target by target, the order rotating):

* ``case2``: Case 2 (eqs. 18-26) in speed mode with M1, M2, M3 and "paper" (eqs. 45-48)
  beside Case 1 (the generalized inverse, the solver's default). Z of each answer against
  Case 1's on the same target. "Paired": both solvers restart from the same random
  sequence (random_seed=0), so a restart lands both at the same start; "unpaired": Case 1
  with random_seed=None, as a user gets by default.
* ``peers``: objective mode with ``manipulability`` (Z = -sqrt(det(J J^T)), TRAC-IK's
  Manip1 measure) and with M3, and distance mode, against TRAC-IK's Manip1 and Distance
  solve types (pytracik), same targets, same budget. Reported: success, times, the
  achieved manipulability or the joint distance |q - q_seed| on the targets both solved.
* ``deadline``: elapsed against the budget in every mode, Case 1 and Case 2, on the
  reachable targets plus unreachable ones (the position scaled 3x), where every mode
  restarts until the deadline.
* ``minimiser``: the 1-D minimisation of eq. 21 on the interval of eqs. 25-26 (one free
  joint), on Case 2 steps at random states: the closed form (quadratic Z), Brent's method
  and golden sections (compiled, the same tolerance), and scipy's bounded minimiser, each
  against a dense grid refined by scipy; evaluations of Z and time per minimisation.

    .venv-bench/bin/python bench/case2_bench.py -n 1000 --out bench/results/case2
    .venv/bin/python bench/case2_bench.py --quick --parts case2,deadline   # no TRAC-IK
"""
import argparse
import datetime
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = str(Path(__file__).resolve().parent.parent)
if ROOT not in sys.path:  # run as a script: bench.* from the checkout (ik_bench finds the
    sys.path.append(ROOT)  # package)
from bench.common import percentiles  # noqa: E402
from bench.ik_bench import _git_state, _loadavg, _version, fk_agreement, sample_problems  # noqa: E402
from ros2_residual_ik import Solver, load_robot  # noqa: E402
from ros2_residual_ik.ik import redundancy  # noqa: E402
from ros2_residual_ik.ik.objectives import make_objective  # noqa: E402
from ros2_residual_ik.model import kinematics  # noqa: E402
from ros2_residual_ik.model.config import find_robot_config  # noqa: E402
from ros2_residual_ik.model.transforms import matrix_to_quaternion  # noqa: E402
from ros2_residual_ik.model.urdf import robot_to_urdf  # noqa: E402
from ros2_residual_ik.oracle import check_solution  # noqa: E402

ROBOTS = ("panda", "iiwa14", "seed_7dof")
OBJECTIVES = ("M1", "M2", "M3", "paper")
PARTS = ("minimiser", "case2", "peers", "deadline")
DEFAULT_N = 1000
QUICK_N = 100
BUDGET = 0.005
TOLERANCE = 1e-5
DEADLINE_SLACK = 0.0003     # the target: elapsed <= timeout + 0.3 ms at p99
UNREACHABLE_SCALE = 3.0
DESCHEDULED = 0.0001        # a solve whose wall time exceeds its CPU time by this was preempted


def manipulability(robot, q):
    """sqrt(det(J J^T)) of the manipulator Jacobian (Yoshikawa; TRAC-IK's Manip1)."""
    J = robot.jacobian(q)
    return float(np.sqrt(max(0.0, np.linalg.det(J @ J.T))))


def joint_distance(robot, q, seed):
    d = robot.joint_distance(seed, q)
    return float(np.sqrt(d @ d))


class Ours:
    """Our Solver, prepared once; ``random_seed`` fixes the restart sequence."""

    def __init__(self, robot, label, **options):
        self.label = label
        self.options = options
        self.solver = Solver(robot, timeout=BUDGET, tolerance=TOLERANCE, **options)
        self.solver.warmup()

    def prepare(self, target):
        return target

    def solve(self, target, seed):
        r = self.solver.solve(target, seed=seed)
        return r.q, r.success, r.restarts


class TracIK:
    """TRAC-IK through pytracik with a given solve type; timeout = the budget, eps 1e-5
    (TRAC-IK bounds each twist component by eps, so up to sqrt(3) eps passes its test).
    Its Distance and Manip1 types run for the whole timeout and return the best."""

    def __init__(self, robot, urdf, solve_type, eps=TOLERANCE):
        import pytracik
        self._pt = pytracik
        self.label = f"trac_ik {solve_type}"
        self._ik = pytracik.TRAC_IK(robot.base_frame, robot.tip_frame, urdf, BUDGET,
                                    float(eps), getattr(pytracik.SolveType, solve_type))
        if pytracik.get_num_joints(self._ik) != robot.n:
            raise RuntimeError("TRAC-IK found a different number of joints")

    def fk(self, q):
        return np.asarray(self._pt.fk(self._ik, np.asarray(q, dtype=float)))

    def prepare(self, target):
        x, y, z, w = matrix_to_quaternion(target[:3, :3])
        p = target[:3, 3]
        return (float(p[0]), float(p[1]), float(p[2]), float(x), float(y), float(z),
                float(w))

    def solve(self, prepared, seed):
        r = self._pt.ik(self._ik, seed, *prepared)
        ok = r[0] >= 0
        return (np.asarray(r[1:], dtype=float) if ok else None), bool(ok), None


def timed(solver, robot, target, seed):
    prepared = solver.prepare(target)
    c0 = time.thread_time()
    t0 = time.perf_counter()
    try:
        q, claimed, restarts = solver.solve(prepared, seed)
    except Exception as exc:  # a solver raising is a failed sample, recorded as such
        elapsed = time.perf_counter() - t0
        return {"time": elapsed, "cpu": time.thread_time() - c0, "ok": False, "q": None,
                "claimed": False, "restarts": None, "error": f"{type(exc).__name__}: {exc}"}
    elapsed = time.perf_counter() - t0
    cpu = time.thread_time() - c0
    check = check_solution(robot, target, q, TOLERANCE, TOLERANCE)
    # cpu: this thread's CPU time; elapsed - cpu is the time it was descheduled (the
    # machine is shared), which no deadline inside the solver can give back
    return {"time": elapsed, "cpu": cpu, "ok": bool(check.ok), "in_time": elapsed <= BUDGET,
            "q": None if q is None else np.asarray(q, dtype=float), "claimed": claimed,
            "restarts": restarts}


def interleaved(solvers, robot, targets, seed, log, what):
    """Every solver on every target, the order rotating from target to target."""
    records = {s.label: [] for s in solvers}
    step = max(1, len(targets) // 5)
    for i, T in enumerate(targets):
        k = i % len(solvers)
        for s in solvers[k:] + solvers[:k]:
            records[s.label].append(timed(s, robot, T, seed.copy()))
        if (i + 1) % step == 0:
            log(f"[{robot.name}] {what} {i + 1}/{len(targets)}")
    return records


def times_summary(recs):
    """success: accurate, within the limits and within the budget (ik_bench's test);
    accurate: the first two only; in_time: within the budget + 0.3 ms (the issue's
    deadline target; the anytime modes run up to the deadline by design)."""
    t = np.array([r["time"] for r in recs])
    good = np.array([r["ok"] for r in recs])
    return {"n": len(recs), "success": float(np.mean(good & (t <= BUDGET))),
            "accurate": float(good.mean()),
            "in_time": float(np.mean(t <= BUDGET + DEADLINE_SLACK)),
            **percentiles(t * 1e3, "ms"),
            "over_deadline_slack": int(np.sum(t > BUDGET + DEADLINE_SLACK))}


def compare(a_recs, b_recs, value, lower_is_better=True, limit=BUDGET):
    """Per target, on the targets both answered accurately within ``limit``: mean values
    and the fractions of targets where a is better, equal (within 1e-9 relative) or worse
    than b."""
    va, vb = [], []
    for ra, rb in zip(a_recs, b_recs, strict=False):
        if ra["ok"] and rb["ok"] and ra["time"] <= limit and rb["time"] <= limit:
            va.append(value(ra["q"]))
            vb.append(value(rb["q"]))
    va, vb = np.array(va), np.array(vb)
    if not len(va):
        return {"n_both": 0}
    tol = 1e-9 * (1.0 + np.abs(vb))
    diff = (va - vb) if lower_is_better else (vb - va)
    return {"n_both": int(len(va)), "mean": float(va.mean()), "mean_other": float(vb.mean()),
            "better": float(np.mean(diff < -tol)), "equal": float(np.mean(np.abs(diff) <= tol)),
            "worse": float(np.mean(diff > tol))}


def part_case2(robot, targets, log):
    seed = robot.mid
    gi = Ours(robot, "case1 paired", inverse="generalized", random_seed=0)
    gi_u = Ours(robot, "case1 unpaired", inverse="generalized")
    c2 = {o: Ours(robot, f"case2 {o}", objective=o, inverse="partitioned", random_seed=0)
          for o in OBJECTIVES}
    recs = interleaved([gi, gi_u, *c2.values()], robot, targets, seed, log, "case2")
    out = {"case1": times_summary(recs[gi.label]), "objectives": {}}
    for o, s in c2.items():
        Z = make_objective(o, robot)
        z = lambda q, Z=Z: Z(q, seed)  # noqa: E731
        out["objectives"][o] = {**times_summary(recs[s.label]),
                                "paired": compare(recs[s.label], recs[gi.label], z),
                                "unpaired": compare(recs[s.label], recs[gi_u.label], z)}
    return out


def part_peers(robot, targets, log, tracik_eps):
    seed = robot.mid
    urdf = robot_to_urdf(robot)
    manip = TracIK(robot, urdf, "Manip1", tracik_eps)
    dist = TracIK(robot, urdf, "Distance", tracik_eps)
    pos, ori = fk_agreement(robot, manip)
    if pos > 1e-9 or ori > 1e-9:
        raise RuntimeError(f"TRAC-IK's FK differs from ours by {pos:g} m / {ori:g} rad")
    om = Ours(robot, "objective manipulability", objective="manipulability",
              mode="objective")
    o3 = Ours(robot, "objective M3", objective="M3", mode="objective")
    od = Ours(robot, "distance", mode="distance")
    recs = interleaved([om, o3, manip, od, dist], robot, targets, seed, log, "peers")
    w = lambda q: manipulability(robot, q)  # noqa: E731
    d = lambda q: joint_distance(robot, q, seed)  # noqa: E731
    # both sides run to their deadline: compared on the accurate answers, whatever the time
    out = {"solvers": {k: times_summary(v) for k, v in recs.items()},
           "manipulability": {
               "ours_manipulability_vs_trac_ik_manip1":
                   compare(recs[om.label], recs[manip.label], w, False, np.inf),
               "ours_M3_vs_trac_ik_manip1":
                   compare(recs[o3.label], recs[manip.label], w, False, np.inf)},
           "distance": {"ours_distance_vs_trac_ik_distance":
                        compare(recs[od.label], recs[dist.label], d, True, np.inf)},
           "trac_ik": f"pytracik {_version('pytracik')}, eps {tracik_eps:g}"}
    return out


def part_deadline(robot, targets, log):
    seed = robot.mid
    far = []
    for T in targets[: max(1, len(targets) // 10)]:
        T = T.copy()
        T[:3, 3] *= UNREACHABLE_SCALE
        far.append(T)
    configs = [("case1 speed", {"inverse": "generalized"}),
               ("case1 distance", {"inverse": "generalized", "mode": "distance"}),
               ("case1 objective M3", {"inverse": "generalized", "mode": "objective",
                                       "objective": "M3"}),
               ("case2 speed M3", {"objective": "M3"}),
               ("case2 speed paper", {"objective": "paper"}),
               ("case2 distance", {"mode": "distance"}),
               ("case2 objective M3", {"objective": "M3", "mode": "objective"}),
               ("case2 objective M1", {"objective": "M1", "mode": "objective"}),
               ("case2 objective manipulability", {"objective": "manipulability",
                                                   "mode": "objective"})]
    solvers = [Ours(robot, label, **opts) for label, opts in configs]
    recs = interleaved(solvers, robot, list(targets) + far, seed, log, "deadline")
    out = {}
    for s in solvers:
        t = np.array([r["time"] for r in recs[s.label]])
        cpu = np.array([r["cpu"] for r in recs[s.label]])
        kept = t[t - cpu < DESCHEDULED]
        out[s.label] = {**percentiles(t * 1e3, "ms"), "unreachable": len(far),
                        "p99_over_budget_ms": float((np.percentile(t, 99) - BUDGET) * 1e3),
                        "over_budget_plus_slack": int(np.sum(t > BUDGET + DEADLINE_SLACK)),
                        "descheduled": int(np.sum(t - cpu >= DESCHEDULED)),
                        "p99_ms_not_descheduled": float(np.percentile(kept, 99) * 1e3)
                        if len(kept) else float("nan"),
                        "max_ms_not_descheduled": float(kept.max() * 1e3)
                        if len(kept) else float("nan")}
    return out


from numba import njit  # noqa: E402


@njit
def _golden_batch(L, U, X0, Us, Q, QS, zw, mid, vmax, amax, chain):
    """Golden-section search of Z(x0 + t u) on [L, U] for every problem, with the ends
    checked as Brent's does; returns (t, Z, evaluations) arrays."""
    P, n = X0.shape
    g = 0.5 * (np.sqrt(5.0) - 1.0)
    Jw = np.empty((6, n))
    buf = np.empty(n)
    ts, zs, ev = np.empty(P), np.empty(P), np.zeros(P)
    for p in range(P):
        a, b = L[p], U[p]
        c = b - g * (b - a)
        d = a + g * (b - a)
        fc = redundancy.line_value(c, X0[p], Us[p], Q[p], zw, QS[p], mid, vmax, amax,
                                   chain, Jw, buf)
        fd = redundancy.line_value(d, X0[p], Us[p], Q[p], zw, QS[p], mid, vmax, amax,
                                   chain, Jw, buf)
        e = 2
        while b - a > redundancy.BRENT_XTOL:
            if fc <= fd:
                b, d, fd = d, c, fc
                c = b - g * (b - a)
                fc = redundancy.line_value(c, X0[p], Us[p], Q[p], zw, QS[p], mid, vmax,
                                           amax, chain, Jw, buf)
            else:
                a, c, fc = c, d, fd
                d = a + g * (b - a)
                fd = redundancy.line_value(d, X0[p], Us[p], Q[p], zw, QS[p], mid, vmax,
                                           amax, chain, Jw, buf)
            e += 1
        t, f = (c, fc) if fc <= fd else (d, fd)
        for end in (L[p], U[p]):
            fe = redundancy.line_value(end, X0[p], Us[p], Q[p], zw, QS[p], mid, vmax, amax,
                                       chain, Jw, buf)
            e += 1
            if fe < f:
                t, f = end, fe
        ts[p], zs[p], ev[p] = t, f, e
    return ts, zs, ev


@njit
def _brent_batch(L, U, X0, Us, Q, QS, zw, mid, vmax, amax, chain):
    P, n = X0.shape
    Jw = np.empty((6, n))
    buf = np.empty(n)
    ts, zs, ev = np.empty(P), np.empty(P), np.zeros(P)
    for p in range(P):
        t, f, e = redundancy.brent_bounded(L[p], U[p], X0[p], Us[p], Q[p], zw, QS[p], mid,
                                           vmax, amax, chain, Jw, buf)
        ts[p], zs[p], ev[p] = t, f, e
    return ts, zs, ev


@njit
def _closed_batch(L, U, X0, Us, Q, QS, zw, mid, vmax, amax, chain):
    P, n = X0.shape
    Jw = np.empty((6, n))
    buf = np.empty(n)
    ts, zs = np.empty(P), np.empty(P)
    D = np.empty((n, 1))
    for p in range(P):
        D[:, 0] = Us[p]
        H, c = redundancy.quadratic_terms(zw, X0[p], D, QS[p], mid)
        t = min(max(-c[0] / H[0, 0], L[p]), U[p])
        ts[p] = t
        zs[p] = redundancy.line_value(t, X0[p], Us[p], Q[p], zw, QS[p], mid, vmax, amax,
                                      chain, Jw, buf)
    return ts, zs


def part_minimiser(robot, count, log):
    """The choice of the 1-D method (see the module docstring)."""
    from scipy.optimize import minimize_scalar
    rng = np.random.default_rng(5)
    chain = (robot.origins, robot.tip, robot.axes, robot.types,
             kinematics.workspace(robot.n))
    rows = np.arange(6, dtype=np.int64)
    X0, Us, Q, QS, L, U = [], [], [], [], [], []
    while len(L) < count:
        q = robot.random_q(rng)
        J = robot.jacobian(q)
        r = rng.normal(0.0, 0.05, 6)
        x0, D, C, dvec, blo, bhi, _, _ = redundancy.step_problem(
            J, r, rows, q, robot.lower, robot.upper, robot.limited, 0.5)
        lo, hi = redundancy.interval(C, dvec, blo[0], bhi[0])
        if lo < hi:
            X0.append(x0)
            Us.append(D[:, 0].copy())
            Q.append(q)
            QS.append(robot.mid.copy())
            L.append(lo)
            U.append(hi)
    X0, Us, Q, QS = (np.array(a) for a in (X0, Us, Q, QS))
    L, U = np.array(L), np.array(U)
    args = (robot.mid, robot.max_velocity, robot.max_acceleration, chain)
    out = {}
    for name in OBJECTIVES + ("manipulability",):
        zw = make_objective(name, robot).weights
        Jw, buf = np.empty((6, robot.n)), np.empty(robot.n)

        def f(t, p, zw=zw, Jw=Jw, buf=buf):
            return redundancy.line_value(t, X0[p], Us[p], Q[p], zw, QS[p], *args[:3],
                                         chain, Jw, buf)
        methods = {"brent": _brent_batch, "golden": _golden_batch}
        if make_objective(name, robot).quadratic:
            methods["closed form"] = _closed_batch
        res = {}
        for m, fn in methods.items():
            fn(L[:2], U[:2], X0[:2], Us[:2], Q[:2], QS[:2], zw, *args)   # compile
            best = np.inf
            for _ in range(7):       # the fastest of 7 runs: the machine is shared
                t0 = time.perf_counter()
                got = fn(L, U, X0, Us, Q, QS, zw, *args)
                best = min(best, time.perf_counter() - t0)
            res[m] = {"us": best / count * 1e6, "z": got[1],
                      "evals": float(np.mean(got[2])) if len(got) > 2 else 1.0}
        t0 = time.perf_counter()
        sz, se = np.empty(count), np.empty(count)
        for p in range(count):
            rr = minimize_scalar(f, bounds=(L[p], U[p]), args=(p,), method="bounded",
                                 options={"xatol": redundancy.BRENT_XTOL})
            sz[p], se[p] = min(rr.fun, f(L[p], p), f(U[p], p)), rr.nfev + 2
        res["scipy bounded"] = {"us": (time.perf_counter() - t0) / count * 1e6, "z": sz,
                                "evals": float(np.mean(se))}
        # reference: a 2001-point grid, each best point refined by scipy on its cell
        ref = np.empty(count)
        for p in range(count):
            grid = np.linspace(L[p], U[p], 2001)
            vals = np.array([f(t, p) for t in grid])
            i = int(np.argmin(vals))
            a, b = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
            rr = minimize_scalar(f, bounds=(a, b), args=(p,), method="bounded",
                                 options={"xatol": 1e-13})
            ref[p] = min(vals[i], rr.fun, *(v["z"][p] for v in res.values()))
        out[name] = {m: {"us_per_minimisation": v["us"], "mean_evaluations": v["evals"],
                         "max_excess": float(np.max((v["z"] - ref) / (1.0 + np.abs(ref)))),
                         "within_1e-9": float(np.mean(v["z"] - ref
                                                      <= 1e-9 * (1.0 + np.abs(ref))))}
                     for m, v in res.items()}
        log(f"[{robot.name}] minimiser {name} done")
    return out


def pct(x):
    return f"{100 * x:.1f}"


def markdown(results):
    lines = [f"Budget {BUDGET * 1e3:g} ms, tolerance {TOLERANCE:g} m / rad, N = "
             f"{results['meta']['n']} per robot, load average {results['meta']['load_start']}"
             f" -> {results['meta']['load_end']}.", ""]
    robots = results["robots"]
    if any("minimiser" in r for r in robots.values()):
        lines += ["### The 1-D minimiser of eq. 21 (one free joint)", "",
                  "| robot | objective | method | us / minimisation | evaluations of Z | "
                  "within 1e-9 of the best % | worst excess (relative) |",
                  "|---|---|---|---:|---:|---:|---:|"]
        for name, r in robots.items():
            for o, methods in r.get("minimiser", {}).items():
                for m, e in methods.items():
                    lines.append(f"| {name} | {o} | {m} | {e['us_per_minimisation']:.2f} | "
                                 f"{e['mean_evaluations']:.1f} | {pct(e['within_1e-9'])} | "
                                 f"{e['max_excess']:.1e} |")
        lines.append("")
    if any("case2" in r for r in robots.values()):
        lines += ["### Case 2 (speed mode) against Case 1, from the middle of the limits", "",
                  "| robot | objective | success % | median ms | p99 ms | mean Z | mean Z "
                  "Case 1 | better / equal / worse % (paired) | better % (unpaired) |",
                  "|---|---|---:|---:|---:|---:|---:|---|---:|"]
        for name, r in robots.items():
            if "case2" not in r:
                continue
            c1 = r["case2"]["case1"]
            lines.append(f"| {name} | Case 1 | {pct(c1['success'])} | {c1['median_ms']:.3f} "
                         f"| {c1['p99_ms']:.3f} | | | | |")
            for o, e in r["case2"]["objectives"].items():
                p, u = e["paired"], e["unpaired"]
                if not p["n_both"] or not u["n_both"]:
                    lines.append(f"| {name} | {o} | {pct(e['success'])} | | | | | | |")
                    continue
                lines.append(
                    f"| {name} | {o} | {pct(e['success'])} | {e['median_ms']:.3f} | "
                    f"{e['p99_ms']:.3f} | {p['mean']:.4f} | {p['mean_other']:.4f} | "
                    f"{pct(p['better'])} / {pct(p['equal'])} / {pct(p['worse'])} | "
                    f"{pct(u['better'])} |")
        lines.append("")
    if any("peers" in r for r in robots.values()):
        lines += ["### Objective and distance modes against TRAC-IK (same targets, same "
                  "budget)", "",
                  "| robot | solver | accurate % | in time % | median ms | p99 ms | measure "
                  "(mean, targets both answered) | ours | TRAC-IK | ours better / equal / "
                  "worse % |",
                  "|---|---|---:|---:|---:|---:|---|---:|---:|---|"]
        for name, r in robots.items():
            if "peers" not in r:
                continue
            pr = r["peers"]
            rows = [("objective manipulability", "trac_ik Manip1", "manipulability",
                     pr["manipulability"]["ours_manipulability_vs_trac_ik_manip1"]),
                    ("objective M3", "trac_ik Manip1", "manipulability",
                     pr["manipulability"]["ours_M3_vs_trac_ik_manip1"]),
                    ("distance", "trac_ik Distance", "joint distance [rad]",
                     pr["distance"]["ours_distance_vs_trac_ik_distance"])]
            for ours, theirs, measure, c in rows:
                for label in (ours, theirs):
                    e = pr["solvers"][label]
                    if label != ours:
                        val = "| |"
                    elif not c["n_both"]:
                        val = "– | – | no target solved by both"
                    else:
                        val = (f"{c['mean']:.4f} | {c['mean_other']:.4f} | "
                               f"{pct(c['better'])} / {pct(c['equal'])} / "
                               f"{pct(c['worse'])}")
                    lines.append(f"| {name} | {label} | {pct(e['accurate'])} | "
                                 f"{pct(e['in_time'])} | "
                                 f"{e['median_ms']:.3f} | {e['p99_ms']:.3f} | "
                                 f"{measure if label == ours else ''} | {val} |")
        lines.append("")
    if any("deadline" in r for r in robots.values()):
        lines += ["### The deadline in every mode (reachable targets plus 10 % unreachable)",
                  "", "Descheduled: wall time above the thread's CPU time by >= 0.1 ms (the "
                  "process was preempted).", "",
                  "| robot | configuration | median ms | p99 ms | max ms | p99 - budget "
                  "ms | over budget + 0.3 ms | descheduled | p99 / max ms, not descheduled |",
                  "|---|---|---:|---:|---:|---:|---:|---:|---|"]
        for name, r in robots.items():
            for label, e in r.get("deadline", {}).items():
                lines.append(f"| {name} | {label} | {e['median_ms']:.3f} | {e['p99_ms']:.3f} "
                             f"| {e['max_ms']:.3f} | {e['p99_over_budget_ms']:+.3f} | "
                             f"{e['over_budget_plus_slack']} / {e['n']} | "
                             f"{e['descheduled']} | {e['p99_ms_not_descheduled']:.3f} / "
                             f"{e['max_ms_not_descheduled']:.3f} |")
        lines.append("")
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(prog="bench/case2_bench.py", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--robots", default=",".join(ROBOTS))
    parser.add_argument("-n", "--samples", type=int, default=None)
    parser.add_argument("--quick", action="store_true", help=f"N = {QUICK_N}")
    parser.add_argument("--seed", type=int, default=42, help="RNG seed of the targets")
    parser.add_argument("--parts", default=",".join(PARTS))
    parser.add_argument("--peers-n", type=int, default=None,
                        help="targets for the TRAC-IK part (default: N / 2; each solve "
                             "there takes the whole budget)")
    parser.add_argument("--deadline-n", type=int, default=None,
                        help="reachable targets for the deadline part (default: N / 2)")
    parser.add_argument("--minimiser-n", type=int, default=300,
                        help="random Case 2 steps per robot for the minimiser part")
    parser.add_argument("--tracik-eps", type=float, default=TOLERANCE)
    parser.add_argument("--out", default=None)
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parser.parse_args(argv)
    n = args.samples or (QUICK_N if args.quick else DEFAULT_N)
    parts = [p.strip() for p in args.parts.split(",") if p.strip()]
    unknown = set(parts) - set(PARTS)
    if unknown:
        raise SystemExit(f"unknown part(s) {sorted(unknown)}; choose among {PARTS}")

    def log(msg):
        print(msg, file=sys.stderr, flush=True)
    results = {"meta": {"command": " ".join(["bench/case2_bench.py", *argv]), "n": n,
                        "seed": args.seed, "budget": BUDGET, "tolerance": TOLERANCE,
                        "git": _git_state(), "load_start": _loadavg(),
                        "date": datetime.datetime.now().isoformat(timespec="seconds")},
               "robots": {}}
    for name in [r.strip() for r in args.robots.split(",") if r.strip()]:
        robot = load_robot(find_robot_config(name))
        _, targets = sample_problems(robot, n, args.seed)
        out = {}
        if "minimiser" in parts:
            out["minimiser"] = part_minimiser(robot, args.minimiser_n, log)
        if "case2" in parts:
            out["case2"] = part_case2(robot, targets, log)
        if "peers" in parts:
            out["peers"] = part_peers(robot, targets[: args.peers_n or max(1, n // 2)], log,
                                      args.tracik_eps)
        if "deadline" in parts:
            out["deadline"] = part_deadline(robot, targets[: args.deadline_n
                                                           or max(1, n // 2)], log)
        results["robots"][robot.name] = out
    results["meta"]["load_end"] = _loadavg()
    md = markdown(results)
    print(md)
    if args.out:
        out_dir = Path(args.out)
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "case2.json").write_text(json.dumps(results, indent=1), encoding="utf-8")
        (out_dir / "case2.md").write_text(md, encoding="utf-8")
        log(f"wrote {out_dir / 'case2.json'}, {out_dir / 'case2.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
