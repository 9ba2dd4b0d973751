"""The numerical example of Section V, end to end: the seven-joint robot moved from
theta(0) (eq. 42) to the target T7(1) with the objective of eq. 45."""
import numpy as np

from .objectives import make_objective
from .solver import solve

# eq. 42 and eq. 49
THETA_0 = np.array([0.2172, 0.3914, 0.1651, 0.4032, 1.0723, -0.4137, 0.0601])
THETA_1 = np.array([0.3533, 0.2841, 0.9001, 0.0966, -0.8976, -0.2368, 0.9067])
# eq. 43, as printed (3 decimals)
T7_0 = np.array([[0.522, -0.467, 0.714, 1.688],
                 [-0.821, -0.047, 0.569, 0.373],
                 [-0.232, -0.883, -0.408, 2.347],
                 [0.0, 0.0, 0.0, 1.0]])
PAPER_ITERATIONS = 13
# The paper's settings: epsilon on G, DSTEP, DMAX; eq. 4 + eq. 7 residual, analytic J.
PAPER_SETTINGS = dict(epsilon=1e-10, dstep=1e-5, dmax=20.0, residual="xyz",
                      jacobian="analytic", step_rule="trust_region", objective="paper",
                      inverse="partitioned", restarts=False, history=True, timeout=10.0)


def run(robot) -> dict:
    """Solve the example. The printed T7(1) has two position typos (docs/paper-notes.md),
    so the target is FK(theta(1)). Returns a dict of what the paper reports, beside ours."""
    target = robot.fk(THETA_1)
    result = solve(robot, target, seed=THETA_0, **PAPER_SETTINGS)
    plain = solve(robot, target, seed=THETA_0, **dict(PAPER_SETTINGS, inverse="generalized",
                                                        objective=None))
    Z = make_objective("paper", robot)
    return {
        "fk_theta0_max_error_vs_printed_T7_0": float(np.max(np.abs(robot.fk(THETA_0)
                                                                  - T7_0))),
        "target": target,
        "result": result,
        "G_final": result.history[-1]["G"] if result.history else None,
        "iterations": result.iterations,
        "paper_iterations": PAPER_ITERATIONS,
        "objective": Z(result.q, THETA_0),
        "objective_pseudoinverse": Z(plain.q, THETA_0),
        "objective_paper_theta1": Z(THETA_1, THETA_0),
        "within_limits": robot.within_limits(result.q),
    }
