"""Where the time of a solve goes, from each kind of start (docs/solver.md, "Speed from any seed").

For real URDFs (bench/real_urdfs.py) and N random targets FK(q), this measures with the
solver's defaults:

* the fixed cost of a call: ``Solver.solve`` whose seed is already the solution (best of
  15 batches, so that other load on the machine counts least);
* single attempts (no restarts) from a random seed, from mid-limits and from the seed
  table's nearest sample: how often they converge, and the iterations that converged and
  failed attempts take; the cost of one iteration is these attempts' time less the fixed
  cost, over their iterations;
* with restarts, the mean number of attempts a solve from a random seed needs, with
  ``restart_seeds`` table and random.

    .venv/bin/python bench/seed_profile.py [--robots ur5,panda,...] [-n 500]
    .venv/bin/python bench/seed_profile.py --tables 2048:0.8:0.05,1024:0.8:0.05,...

Only iteration counts and the fixed cost are printed: they do not depend on the machine's
load the way wall times of whole solves do (bench/ik_bench.py measures those).
"""
import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = str(Path(__file__).resolve().parent.parent)
if ROOT not in sys.path:  # run as a script: bench.* from the checkout
    sys.path.append(ROOT)
from bench.ik_bench import resolve_robot, sample_problems  # noqa: E402
from ros2_residual_ik import Solver  # noqa: E402
from ros2_residual_ik.ik.seeds import ROTATION_WEIGHT, SeedTable, seed_table  # noqa: E402

DEFAULT_ROBOTS = ("ur5", "panda", "iiwa14", "puma560", "kinova", "tiago", "kr16", "so101")


def _best_of(fn, batches=15, per_batch=400):
    fn()
    best = np.inf
    for _ in range(batches):
        t0 = time.perf_counter()
        for _ in range(per_batch):
            fn()
        best = min(best, (time.perf_counter() - t0) / per_batch)
    return best


def profile(name, n, seed=11):
    robot, _, _ = resolve_robot(name)
    solver = Solver(robot)
    solver.warmup()
    # one attempt each, with the defaults
    single = solver.with_options(max_restarts=0)
    table = seed_table(robot)
    qs, targets = sample_problems(robot, n, seed)
    rng = np.random.default_rng(seed)
    q0, T0 = qs[0], targets[0]
    out = {"robot": name, "n_joints": robot.n,
           "fixed_cost_us": 1e6 * _best_of(lambda: solver.solve(T0, seed=q0))}
    starts = {"random": lambda i, T: robot.random_q(rng), "mid": lambda i, T: robot.mid,
              "table": lambda i, T: table.q[table.nearest(np.ascontiguousarray(T[:3, :3]),
                                                          np.ascontiguousarray(T[:3, 3]),
                                                          1)[0]]}
    iterations, seconds = 0, 0.0
    for kind, start in starts.items():
        conv, it_ok, it_fail = 0, [], []
        one = single
        for i, T in enumerate(targets):
            t0 = time.perf_counter()
            r = one.solve(T, seed=start(i, T))
            seconds += time.perf_counter() - t0
            iterations += r.iterations
            if r.success:
                conv += 1
                it_ok.append(r.iterations)
            else:
                it_fail.append(r.iterations)
        out[kind] = {"converged": conv / n,
                     "iterations_converged": float(np.mean(it_ok)) if it_ok else None,
                     "iterations_failed": float(np.mean(it_fail)) if it_fail else None}
    calls = 3 * n
    out["us_per_iteration"] = 1e6 * (seconds - calls * out["fixed_cost_us"] * 1e-6) \
        / max(iterations, 1)
    for seeds in ("table", "random"):
        s = Solver(robot, restart_seeds=seeds, timeout=0.05)
        attempts, its = [], []
        for T in targets:
            r = s.solve(T, seed=robot.random_q(rng))
            attempts.append(r.restarts + 1)
            its.append(r.iterations)
        out[f"attempts_from_random_seed_{seeds}"] = float(np.mean(attempts))
        out[f"iterations_from_random_seed_{seeds}"] = float(np.mean(its))
    return out


def table_variants(name, n, variants, seed=11):
    """First-attempt convergence from the nearest sample of seed tables built with other
    (size, spread, rotation weight): {variant: fraction converged}."""
    robot, _, _ = resolve_robot(name)
    single = Solver(robot, max_restarts=0)
    single.warmup()
    _, targets = sample_problems(robot, n, seed)
    out = {}
    for size, spread, weight in variants:
        table = SeedTable(robot, size=size, spread=spread)
        table.weight *= weight / ROTATION_WEIGHT
        conv = 0
        for T in targets:
            k = table.nearest(np.ascontiguousarray(T[:3, :3]), np.ascontiguousarray(T[:3, 3]),
                              1)[0]
            conv += single.solve(T, seed=table.q[k]).success
        out[(size, spread, weight)] = conv / n
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(prog="bench/seed_profile.py", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--robots", default=",".join(DEFAULT_ROBOTS))
    parser.add_argument("-n", type=int, default=500)
    parser.add_argument("--tables", default=None, metavar="SIZE:SPREAD:WEIGHT,...",
                        help="instead: first-attempt convergence from the nearest sample of "
                             "seed tables of these sizes, spreads and rotation weights, e.g. "
                             "2048:0.8:0.05,1024:0.8:0.05,2048:1:0.05,2048:0.8:0")
    args = parser.parse_args(argv)
    warnings.simplefilter("ignore")  # the URDFs' warnings (bench/ik_bench.py records them)
    if args.tables:
        variants = [tuple(t(v) for t, v in zip((int, float, float), x.split(":"), strict=False))
                    for x in args.tables.split(",")]
        print("| robot | " + " | ".join(f"{a} samples, spread {b:g}, weight {c:g}"
                                         for a, b, c in variants) + " |")
        print("|---|" + "---:|" * len(variants))
        for name in [r for r in args.robots.split(",") if r]:
            conv = table_variants(name, args.n, variants)
            print(f"| {name} | " + " | ".join(f"{100 * conv[v]:.0f} %" for v in variants)
                  + " |", flush=True)
        return 0
    print("| robot | fixed cost µs | µs/iteration | first attempt converged: random / mid / "
          "table | iterations converged / failed (random start) | attempts per solve from "
          "a random seed: table / random restarts | iterations per solve: table / random |")
    print("|---|---:|---:|---|---|---|---|")
    for name in [r for r in args.robots.split(",") if r]:
        p = profile(name, args.n)
        rnd = p["random"]
        print(f"| {name} ({p['n_joints']}) | {p['fixed_cost_us']:.1f} | "
              f"{p['us_per_iteration']:.2f} | "
              f"{100 * rnd['converged']:.0f} / {100 * p['mid']['converged']:.0f} / "
              f"{100 * p['table']['converged']:.0f} % | "
              f"{rnd['iterations_converged']:.1f} / {rnd['iterations_failed']:.1f} | "
              f"{p['attempts_from_random_seed_table']:.2f} / "
              f"{p['attempts_from_random_seed_random']:.2f} | "
              f"{p['iterations_from_random_seed_table']:.1f} / "
              f"{p['iterations_from_random_seed_random']:.1f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
