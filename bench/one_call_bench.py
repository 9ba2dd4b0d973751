"""The one-call API against the prepared Solver it wraps, on the same targets in one run.

For each robot (real URDFs, as bench/ik_bench.py loads them) and seed kind (mid, random,
near), every target is solved three ways, in turn, target by target:

* ``Solver.solve``: ``Solver(robot, tolerance=..., timeout=...)`` built once, then
  ``solver.solve(T, seed)``;
* ``solve()``: ``solve(robot, T, seed=seed, tolerance=..., timeout=...)``, the one-call
  API, which keeps its prepared Solver (ik/solver.py, ``_one_call_solver``);
* ``fresh Solver``: ``Solver(robot, tolerance=..., timeout=...).solve(T, seed)`` on every
  call, what ``solve()`` did before it kept its Solvers (``--no-fresh`` leaves it out).

They take turns in blocks of ``--block`` targets, the order rotating from block to
block, so that the drift of a shared
machine's load falls on all of them alike. Reported per robot and seed kind: success
(the solver's own flag: all three run the same iteration), median and p99 of the call's
wall time, and the ratios solve() / Solver.solve and fresh / Solver.solve, of medians and
of p99s.

    python bench/one_call_bench.py [-n 1000] [--robots panda,ur5,iiwa14,puma560]
        [--seeds mid,random,near] [--no-fresh] [--block 50] [--out DIR]

Results: bench/results/one_call_bench-<time>.json and .md (gitignored); progress on stderr.
"""
import argparse
import os
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

from bench.common import RESULTS, load_average, percentiles, report_header, write_report  # noqa: E402,I001
from bench.common import progress as _progress  # noqa: E402
from bench.ik_bench import SEED_KINDS, resolve_robot, sample_problems, sample_seeds  # noqa: E402
from ros2_residual_ik import Solver, solve  # noqa: E402

ROBOTS = ("panda", "ur5", "iiwa14", "puma560")
TOLERANCE, TIMEOUT = 1e-5, 0.005
WARMUP = 50
#: Targets each way solves back to back before the next way's turn: interleaved sample by
#: sample, the fresh Solver's allocations slowed the other two ways' solves too.
BLOCK = 50


def progress(text):
    _progress("one_call_bench", text)


def run_robot(name, n, seed_kinds, fresh, block=BLOCK, seed=42):
    robot, where, _ = resolve_robot(name)
    qs, targets = sample_problems(robot, n, seed)
    prepared = Solver(robot, tolerance=TOLERANCE, timeout=TIMEOUT)
    prepared.warmup()

    ways = {
        "Solver.solve": lambda T, q0: prepared.solve(T, q0),
        "solve()": lambda T, q0: solve(robot, T, seed=q0, tolerance=TOLERANCE,
                                       timeout=TIMEOUT),
    }
    if fresh:
        ways["fresh Solver"] = lambda T, q0: Solver(robot, tolerance=TOLERANCE,
                                                    timeout=TIMEOUT).solve(T, q0)
    names = list(ways)
    out = {"robot": name, "source": where, "n": n, "seed_kinds": {}}
    for kind in seed_kinds:
        seeds = sample_seeds(robot, qs, kind, seed)
        for k in range(min(WARMUP, n)):           # untimed, every way
            for f in ways.values():
                f(targets[k], seeds[k])
        times = {w: np.empty(n) for w in names}
        success = {w: 0 for w in names}
        for b, start in enumerate(range(0, n, block)):
            shift = b % len(names)
            for w in names[shift:] + names[:shift]:
                f = ways[w]
                for k in range(start, min(start + block, n)):
                    t0 = time.perf_counter()
                    result = f(targets[k], seeds[k])
                    times[w][k] = time.perf_counter() - t0
                    success[w] += bool(result.success)
        row = {w: {**percentiles(times[w] * 1e3, "ms"),
                   "success": success[w] / n} for w in names}
        base = row["Solver.solve"]
        for w in names[1:]:
            row[w]["median_ratio"] = row[w]["median_ms"] / base["median_ms"]
            row[w]["p99_ratio"] = row[w]["p99_ms"] / base["p99_ms"]
        out["seed_kinds"][kind] = row
        progress(f"{name} {kind}: " + ", ".join(
            f"{w} {row[w]['median_ms'] * 1e3:.1f}/{row[w]['p99_ms'] * 1e3:.1f} us"
            for w in names) + f"; solve()/Solver.solve median "
            f"{row['solve()']['median_ratio']:.3f}x, p99 {row['solve()']['p99_ratio']:.3f}x")
    return out


def markdown(report):
    lines = [f"# one_call_bench, {report['date']}", "",
             f"`{report['command']}`; {report['machine']}; load average "
             f"{report['load_start']} at the start, {report['load_end']} at the end.", "",
             "| robot | seeds | Solver.solve median / p99 µs | solve() median / p99 µs | "
             "solve() / Solver.solve median, p99 | fresh Solver median / p99 µs | "
             "fresh / Solver.solve median | success % |",
             "|---|---|---|---|---|---|---|---|"]
    for r in report["robots"]:
        for kind, row in r["seed_kinds"].items():
            a, b = row["Solver.solve"], row["solve()"]
            c = row.get("fresh Solver")
            fresh = (f"{c['median_ms'] * 1e3:.1f} / {c['p99_ms'] * 1e3:.1f} | "
                     f"{c['median_ratio']:.2f}×") if c else "– | –"
            succ = " / ".join(f"{row[w]['success'] * 100:.1f}" for w in row)
            lines.append(
                f"| {r['robot']} | {kind} | {a['median_ms'] * 1e3:.1f} / "
                f"{a['p99_ms'] * 1e3:.1f} | {b['median_ms'] * 1e3:.1f} / "
                f"{b['p99_ms'] * 1e3:.1f} | {b['median_ratio']:.3f}×, {b['p99_ratio']:.3f}× "
                f"| {fresh} | {succ} |")
    return "\n".join(lines) + "\n"


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("-n", type=int, default=1000, help="targets per robot and seed kind")
    parser.add_argument("--robots", default=",".join(ROBOTS))
    parser.add_argument("--seeds", default=",".join(SEED_KINDS))
    parser.add_argument("--no-fresh", action="store_true",
                        help="leave out the fresh Solver per call")
    parser.add_argument("--block", type=int, default=BLOCK,
                        help="targets each way solves back to back before the next's turn")
    parser.add_argument("--out", default=RESULTS)
    args = parser.parse_args(argv)
    kinds = [k for k in args.seeds.split(",") if k]
    for k in kinds:
        if k not in SEED_KINDS:
            parser.error(f"unknown seed kind {k!r}; expected {', '.join(SEED_KINDS)}")
    report = report_header("one_call_bench.py", argv,
                           {"n": args.n, "tolerance": TOLERANCE, "timeout": TIMEOUT,
                            "seeds": kinds, "block": args.block})
    report["robots"] = [run_robot(name, args.n, kinds, not args.no_fresh, args.block)
                        for name in args.robots.split(",") if name]
    report["load_end"] = load_average()
    os.makedirs(args.out, exist_ok=True)
    text = markdown(report)
    base = write_report(args.out, "one_call_bench", report, text, indent=1)
    print(text)
    progress(f"written {base}.json and .md")


if __name__ == "__main__":
    main()
