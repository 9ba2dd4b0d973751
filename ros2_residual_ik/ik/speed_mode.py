"""A speed-mode solve in one compiled call (beyond the paper; docs/solver.md, "Speed from any
seed").

Speed mode returns the first solution, and most solves need one or two attempts. Done
from Python, the checks of the target and the seed, the choice of each start and the
restart loop cost more than an iteration of Section IV-D each time (12 us of a 15 us
near-seed solve). ``solve`` runs all of them compiled: the target check, the seed clip,
the start (the seed; without one, mid-limits or the seed table's nearest sample), the
attempts (``steps.solve_attempt``, Case 1) and the restarts (the table's samples nearest
the target, its two parts in turn, then uniform joint vectors) until one converges, the
restarts run out or the deadline passes, without holding the GIL. ``solver.Solver`` takes
this path in speed mode without Case 2, per-axis tolerances or history; every other solve
runs its Python loop, which draws its uniform starts from the same generator
(``seed_uniform``, ``draw_uniform``).
"""
import numpy as np
from numba import njit

from ..model.kinematics import workspace, wrap_continuous
from . import steps
from .clock import monotonic
from .seeds import NEAREST, nearest_goes_first, restart_index

# what ``solve`` reports besides a finished solve: the Python checks then raise the
# named error with its message
OK, BAD_TARGET, BAD_SEED = 0, 1, 2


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
def clip_seed(q, lower, upper, limited, tol):
    """Clip q into the limits in place; the index of a joint more than tol outside (or not
    finite), or -1."""
    for i in range(q.shape[0]):
        if not np.isfinite(q[i]):
            return i
        if limited[i]:
            if q[i] < lower[i] - tol or q[i] > upper[i] + tol:
                return i
            q[i] = min(max(q[i], lower[i]), upper[i])
    return -1


@njit(cache=True)
def seed_uniform(random_seed):
    """Seed the generator of the uniform starts (numba's, one per thread)."""
    np.random.seed(random_seed)


@njit(cache=True)
def draw_uniform(low, span):
    """A joint vector uniform in the box [low, low + span]."""
    q = np.empty(low.shape[0])
    for i in range(low.shape[0]):
        q[i] = low[i] + span[i] * np.random.random()
    return q


def pack(seed_tol, w, rows, kind, lower, upper, jacobian, step_rule, limit_rule, max_iter,
         refresh, params, zw, mid, vmax, amax, table_weight, swap_factor, mid_p, mid_R,
         draw_low, draw_span, max_restarts, random_seed, split, limited, origins, tip, axes,
         types, table_q, table_p, table_R):
    """The fixed numbers of ``solve`` in one float array, one integer array and the seed
    table's in a third: a compiled call pays ~60-75 ns per argument, and these were 36 of
    them (``unpack`` and ``unpack_table`` read them back)."""
    f = np.concatenate([[seed_tol, table_weight, swap_factor], mid_p, np.ravel(mid_R), w,
                        params, zw, mid, vmax, amax, lower, upper, draw_low, draw_span,
                        np.ravel(origins), np.ravel(tip), np.ravel(axes)])
    i = np.concatenate([[kind, jacobian, step_rule, limit_rule, max_iter, refresh,
                         max_restarts, random_seed, params.shape[0], zw.shape[0],
                         rows.shape[0], split, table_q.shape[0]], rows, types,
                        np.asarray(limited, dtype=np.int64)]).astype(np.int64)
    table = np.concatenate([np.ravel(table_q), np.ravel(table_p), np.ravel(table_R)])
    return (np.ascontiguousarray(f, dtype=np.float64), np.ascontiguousarray(i),
            np.ascontiguousarray(table, dtype=np.float64))


@njit(cache=True)
def unpack(f, i, n):
    """``pack``'s arrays as views, in its order (``limited`` a new boolean array)."""
    n_params, n_zw, m = i[8], i[9], i[10]
    k = 15
    w = f[k:k + 6]
    k += 6
    params = f[k:k + n_params]
    k += n_params
    zw = f[k:k + n_zw]
    k += n_zw
    mid, vmax, amax = f[k:k + n], f[k + n:k + 2 * n], f[k + 2 * n:k + 3 * n]
    k += 3 * n
    lower, upper = f[k:k + n], f[k + n:k + 2 * n]
    k += 2 * n
    draw_low, draw_span = f[k:k + n], f[k + n:k + 2 * n]
    k += 2 * n
    origins = f[k:k + 16 * n].reshape((n, 4, 4))
    k += 16 * n
    tip = f[k:k + 16].reshape((4, 4))
    k += 16
    axes = f[k:k + 3 * n].reshape((n, 3))
    rows = i[13:13 + m]
    types = i[13 + m:13 + m + n]
    limited = np.empty(n, dtype=np.bool_)
    for a in range(n):
        limited[a] = i[13 + m + n + a] != 0
    return (f[0], f[1], f[2], f[3:6], f[6:15].reshape((3, 3)), w, params, zw, mid, vmax,
            amax, lower, upper, draw_low, draw_span, rows, origins, tip, axes, types,
            limited)


@njit(cache=True)
def unpack_table(table, rows, n):
    """The seed table's samples, tip positions and rotations from ``pack``'s third array
    (``rows`` samples)."""
    a, b = rows * n, rows * (n + 3)
    return (table[:a].reshape((rows, n)), table[a:b].reshape((rows, 3)),
            table[b:b + 9 * rows].reshape((rows, 9)))


@njit(cache=True, nogil=True)
def solve(T, q_in, seed_given, deadline, fixed_f, fixed_i, table, q_out):
    """A speed-mode solve of target ``T`` from ``q_in`` (the seed when ``seed_given``,
    clipped into the limits in a copy; else mid-limits), until ``deadline``.
    ``fixed_f``/``fixed_i``/``table``: the solver's fixed numbers (``pack``): among them
    the chain (origins, tip, axes, types) and ``limited`` as in Robot, and the seed
    table's samples and their tip poses (0 rows: only uniform restarts; the rows from
    ``split`` on are the whole range's part, ``seeds.SeedTable``). In ``fixed_i``,
    max_restarts -1 restarts until the deadline and random_seed -1 leaves the generator
    as it is.

    Returns (code, detail, outcome, iterations, restarts, G, angle, perr): ``code`` OK,
    or BAD_TARGET / BAD_SEED with nothing solved (``detail``: the bad joint's index). On
    OK, ``q_out`` holds the converged solution, or the attempt of lowest G, with
    continuous joints wrapped (written into the caller's array: a returned one would cost
    ~0.6 us to box); ``outcome`` is the last attempt's (steps.CONVERGED on success).
    """
    q = q_in.copy()
    code, _ = target_defect(T)
    if code != 0:
        return BAD_TARGET, code, steps.LOCAL_MINIMUM, 0, 0, np.inf, np.inf, np.inf
    n = q.shape[0]
    (seed_tol, table_weight, swap_factor, mid_p, mid_R, w, params, zw, mid, vmax, amax,
     lower, upper, draw_low, draw_span, rows, origins, tip, axes, types,
     limited) = unpack(fixed_f, fixed_i, n)
    table_q, table_p, table_R = unpack_table(table, fixed_i[12], n)
    kind, jacobian, step_rule, limit_rule = fixed_i[0], fixed_i[1], fixed_i[2], fixed_i[3]
    max_iter, refresh, max_restarts, random_seed = fixed_i[4], fixed_i[5], fixed_i[6], \
        fixed_i[7]
    split = fixed_i[11]
    # the solve runs without the GIL (a node's other threads go on meanwhile, and its
    # workers solve in parallel), so it has its own FK scratch
    chain = (origins, tip, axes, types, workspace(n))
    if seed_given:
        bad = clip_seed(q, lower, upper, limited, seed_tol)
        if bad >= 0:
            return BAD_SEED, bad, steps.LOCAL_MINIMUM, 0, 0, np.inf, np.inf, np.inf
        wrap_continuous(q, limited)
    Rt = np.ascontiguousarray(T[:3, :3])
    pt = np.ascontiguousarray(T[:3, 3])
    no_hist_G = np.empty(0)
    no_hist_S = np.empty(0, dtype=np.int64)
    q_seed = q.copy()
    # the table's samples nearest the target, each part searched when a restart first
    # needs it (seeds.restart_index); next_near counts the table restarts
    near = np.full(NEAREST, -1, dtype=np.int64)
    near_wide = np.full(NEAREST, -1, dtype=np.int64)
    searched = np.zeros(2, dtype=np.bool_)
    next_near = 0
    mid_after = False     # mid-limits goes first among the restarts
    q_start = q
    if not seed_given and max_restarts != 0 and table_q.shape[0] > 0:
        searched[0] = True
        if nearest_goes_first(table_p[:split], table_R[:split], pt, Rt, table_weight,
                              swap_factor, mid_p, mid_R, near):
            q_start = table_q[near[0]].copy()
            next_near = 1
            mid_after = True
    seeded = False
    iterations = 0
    restarts = 0
    q_best = q.copy()
    # the defaults' attempt, in less code (steps.trust_region_attempt), with one set of
    # arrays for all the attempts
    plain = step_rule == steps.TRUST_REGION and jacobian == steps.ANALYTIC
    scratch = steps.attempt_scratch(n, rows.shape[0])
    G_best, angle_best, perr_best = np.inf, np.inf, np.inf
    outcome = steps.LOCAL_MINIMUM
    while True:
        if plain:
            qa, outcome, it, G, angle, perr = steps.trust_region_attempt(
                chain, Rt, pt, w, rows, kind, q_start, lower, upper, limited, limit_rule,
                max_iter, params, deadline, scratch)
        else:       # another step rule or Jacobian: the general attempt, arrays its own
            qa, outcome, it, G, angle, perr, _ = steps.solve_attempt(
                chain, Rt, pt, w, rows, kind, q_start, lower, upper, limited, jacobian,
                step_rule, limit_rule, max_iter, refresh, params, no_hist_G, no_hist_S,
                steps.NO_CASE2, zw, q_seed, mid, vmax, amax, 0, deadline)
        iterations += it
        if outcome == steps.CONVERGED:
            wrap_continuous(qa, limited)
            q_out[:] = qa
            return OK, 0, outcome, iterations, restarts, G, angle, perr
        if G < G_best:
            q_best[:] = qa
            G_best, angle_best, perr_best = G, angle, perr
        if 0 <= max_restarts <= restarts or monotonic() >= deadline:
            break
        restarts += 1
        if mid_after:
            mid_after = False
            q_start = mid.copy()
            continue
        row = -1
        while row < 0 and next_near < 2 * NEAREST and table_q.shape[0] > 0:
            row = restart_index(next_near, split, table_p, table_R, pt, Rt, table_weight,
                                near, near_wide, searched)
            next_near += 1
        if row >= 0:
            q_start = table_q[row].copy()
            continue
        if not seeded and random_seed >= 0:
            seed_uniform(random_seed)
        seeded = True
        q_start = draw_uniform(draw_low, draw_span)
    wrap_continuous(q_best, limited)
    q_out[:] = q_best
    return OK, 0, outcome, iterations, restarts, G_best, angle_best, perr_best
