"""One Step 2 Case 2 correction (eqs. 18-26) called from Python, for the tests that
inspect the compiled step: redundancy.partitioned_correction and the column choice of
redundancy.step_problem on one Jacobian and residual."""
import numpy as np

from ros2_residual_ik.ik.redundancy import partitioned_correction, step_problem
from ros2_residual_ik.model import kinematics


def case2_correction(robot, J, r, q, q_start, objective, box: float = 20.0):
    """(ok, delta, ridx, aidx) for the Jacobian ``J`` (6 x n), residual ``r`` and a named
    ``objective`` (an ``objectives.Objective``)."""
    rows = np.arange(6, dtype=np.int64)
    J = np.ascontiguousarray(J, dtype=float)
    r = np.ascontiguousarray(r, dtype=float)
    q = np.ascontiguousarray(q, dtype=float)
    chain = (robot.origins, robot.tip, robot.axes, robot.types,
             kinematics.workspace(robot.n))
    ok, delta = partitioned_correction(J, r, rows, q, np.ascontiguousarray(q_start, float),
                                       robot.lower, robot.upper, robot.limited, float(box),
                                       objective.weights, robot.mid, robot.max_velocity,
                                       robot.max_acceleration, chain)
    ridx, aidx = step_problem(J, r, rows, q, robot.lower, robot.upper, robot.limited,
                              float(box))[6:]
    return bool(ok), delta, ridx, aidx
