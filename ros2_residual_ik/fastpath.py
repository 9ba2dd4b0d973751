"""The fixed path of a solve in one compiled call: check the target, clip the seed into the
limits, choose where to start (``seeds.plan``) and run the first attempt.

Done from Python, these were six calls into compiled code and a dozen small array
operations, about as long as three iterations: the time of a whole solve from a near seed.
A defect is only reported here (a code); ``solver.check_target`` and ``solver.check_seed``
then raise the named error with its message.
"""
import numpy as np
from numba import njit

from . import steps
from .seeds import plan

OK = 0
#: target defects 1-4 as ``solver._target_defect``; a seed outside the limits:
BAD_SEED = 5


@njit(cache=True)
def target_defect(T):
    """0 for a rigid transform; else 1 NaN/inf, 2 bad last row, 3 non-orthonormal rotation
    (with the largest |R^T R - I| entry), 4 a reflection."""
    for i in range(4):
        for j in range(4):
            if not np.isfinite(T[i, j]):
                return 1, 0.0
    if abs(T[3, 0]) > 1e-9 or abs(T[3, 1]) > 1e-9 or abs(T[3, 2]) > 1e-9 \
            or abs(T[3, 3] - 1.0) > 1e-9:
        return 2, 0.0
    err = 0.0
    for i in range(3):
        for j in range(3):
            dot = T[0, i] * T[0, j] + T[1, i] * T[1, j] + T[2, i] * T[2, j]
            err = max(err, abs(dot - (1.0 if i == j else 0.0)))
    if err > 1e-6:
        return 3, err
    det = (T[0, 0] * (T[1, 1] * T[2, 2] - T[1, 2] * T[2, 1])
           - T[0, 1] * (T[1, 0] * T[2, 2] - T[1, 2] * T[2, 0])
           + T[0, 2] * (T[1, 0] * T[2, 1] - T[1, 1] * T[2, 0]))
    if det < 0:
        return 4, det
    return 0, 0.0


@njit(cache=True)
def start(T, q, lower, upper, limited, clip_tol, origins, tip, axes, types, ws, w, rows,
          kind, jacobian, step_rule, far_step_rule, limit_rule, max_iter, refresh, params,
          table_q, positions, rotations, weight, gate, swap_factor, use_plan, search,
          nearest, attempt, Rt, pt, hist_G, hist_step):
    """Checks, the start and (when ``attempt``) the first attempt.

    ``q`` is the seed, clipped and wrapped in place. Fills ``Rt``/``pt`` from ``T`` and, when
    ``use_plan``, ``nearest`` (see ``seeds.plan``, which searches the table only with
    ``search``; a swapped start is ``table_q[nearest[0]]``). The first attempt uses
    ``far_step_rule`` from a far seed it did not swap, ``step_rule`` otherwise. Returns
    (code, value, swapped, q_out, outcome, iterations, G, angle, perr): code OK, a target
    defect 1-4 with its value, or
    BAD_SEED with the joint index as value; q_out is the attempt's result (the start when
    no attempt ran, with outcome -1).
    """
    code, value = target_defect(T)
    if code != OK:
        return code, value, False, q, -1, 0, np.inf, np.inf, np.inf
    for i in range(q.shape[0]):
        if not np.isfinite(q[i]):
            return BAD_SEED, float(i), False, q, -1, 0, np.inf, np.inf, np.inf
        if limited[i]:
            if q[i] < lower[i] - clip_tol or q[i] > upper[i] + clip_tol:
                return BAD_SEED, float(i), False, q, -1, 0, np.inf, np.inf, np.inf
            q[i] = min(max(q[i], lower[i]), upper[i])
        else:  # continuous: wrapped to (-pi, pi]
            q[i] = np.pi - np.mod(np.pi - q[i], 2.0 * np.pi)
    for a in range(3):
        pt[a] = T[a, 3]
        for b in range(3):
            Rt[a, b] = T[a, b]
    swapped = False
    far = False
    q_start = q
    if use_plan:
        far, swapped = plan(origins, tip, axes, types, ws, q, pt, Rt, positions, rotations,
                            weight, gate, swap_factor, search, nearest)
        if swapped:
            q_start = table_q[nearest[0]].copy()
    rule = far_step_rule if (far and not swapped) else step_rule
    if not attempt:
        return OK, 0.0, swapped, q_start, -1, 0, np.inf, np.inf, np.inf
    q_out, outcome, it, G, angle, perr = steps.solve_attempt(
        (origins, tip, axes, types, ws), Rt, pt, w, rows, kind, q_start, lower, upper,
        limited, jacobian, rule, limit_rule, max_iter, refresh, params, hist_G,
        hist_step)
    return OK, 0.0, swapped, q_out, outcome, it, G, angle, perr
