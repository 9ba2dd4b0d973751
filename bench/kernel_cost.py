"""Cost of one solver iteration: the compiled kernels against a plain numpy iteration.

One iteration = FK + Jacobian + residual + the Newton correction (eq. 15-17) + one trial
FK. The numpy version is what a straightforward implementation does: 4x4 products per
joint, np.linalg.lstsq. Run: python bench/kernel_cost.py [robot ...]; prints medians of
repeated runs and their ratio.
"""
import os
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from ros2_residual_ik import load_robot  # noqa: E402
from ros2_residual_ik.ik import steps  # noqa: E402
from ros2_residual_ik.ik.solver import Solver  # noqa: E402


def numpy_iteration(robot, q, T_target):
    """FK and base-frame Jacobian with 4x4 matrices, residual, lstsq step, trial FK."""
    def fk_frames(q):
        T = np.eye(4)
        axes, origins = [], []
        for i in range(robot.n):
            T = T @ robot.origins[i]
            axes.append(T[:3, :3] @ robot.axes[i])
            origins.append(T[:3, 3].copy())
            K = np.array([[0, -robot.axes[i][2], robot.axes[i][1]],
                          [robot.axes[i][2], 0, -robot.axes[i][0]],
                          [-robot.axes[i][1], robot.axes[i][0], 0]])
            M = np.eye(4)
            M[:3, :3] = np.eye(3) + np.sin(q[i]) * K + (1 - np.cos(q[i])) * K @ K
            T = T @ M
        return T @ robot.tip, axes, origins
    T, axes, origins = fk_frames(q)
    p = T[:3, 3]
    J = np.vstack([np.column_stack([np.cross(z, p - o)
                                    for z, o in zip(axes, origins, strict=False)]),
                   np.column_stack(axes)])
    R = T[:3, :3]
    Re = R.T @ T_target[:3, :3]
    r = np.concatenate([R.T @ (T_target[:3, 3] - p),
                        0.5 * np.array([Re[2, 1] - Re[1, 2], Re[0, 2] - Re[2, 0],
                                        Re[1, 0] - Re[0, 1]])])
    Jb = np.vstack([R.T @ J[:3], R.T @ J[3:]])
    d = np.linalg.lstsq(Jb, r, rcond=None)[0]
    fk_frames(q + d)
    return d


def timed(fn, repeats=7, number=2000):
    runs = []
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(number):
            fn()
        runs.append((time.perf_counter() - t) / number)
    return float(np.median(runs))


def main(names):
    print(f"{'robot':>10s} {'numpy us':>10s} {'compiled us':>12s} {'ratio':>7s}")
    for name in names:
        robot = load_robot(os.path.join(ROOT, "config", f"{name}.yaml"))
        rng = np.random.default_rng(0)
        q = robot.random_q(rng)
        T = robot.fk(robot.random_q(rng))
        solver = Solver(robot)
        p = solver._problem
        Rt, pt = np.ascontiguousarray(T[:3, :3]), np.ascontiguousarray(T[:3, 3])
        hG, hS = np.empty(0), np.empty(0, dtype=np.int64)
        # max_iterations=1: one full iteration of the compiled solver per call
        compiled = lambda p=p, Rt=Rt, pt=pt, q=q, robot=robot, hG=hG, hS=hS: (  # noqa: E731
            steps.solve_attempt(
            p.chain, Rt, pt, p.w, p.rows, p.kind, q, robot.lower, robot.upper,
            robot.limited, p.jacobian, p.step_rule, p.limit_rule, 1, 10, p.params, hG, hS,
            steps.NO_CASE2, p.zw, q, robot.mid, robot.max_velocity, robot.max_acceleration,
            0, np.inf))
        compiled()
        t_np = timed(lambda robot=robot, q=q, T=T: numpy_iteration(robot, q, T), number=500)
        t_c = timed(compiled)
        print(f"{name:>10s} {t_np * 1e6:10.1f} {t_c * 1e6:12.2f} {t_np / t_c:7.1f}")


if __name__ == "__main__":
    main(sys.argv[1:] or ["seed_7dof", "panda", "iiwa14", "ur5", "puma560"])
