"""Compiled iteration of Section IV-D: the Newton-Raphson correction and the step rules.

Step rules: the trust-region procedure of Steps 3-6 (eqs. 33-40), the lambda line search
(eqs. 27-30), and Levenberg-Marquardt with column scaling (eqs. 31-32, Appendix II).
Jacobians: analytic (Appendix I), numeric (central differences of r), or Broyden's update
(eqs. 12-14). Sign convention: J is the manipulator Jacobian, so r(q + d) ~ r(q) - J d and
the Newton correction is d = J^+ r (eq. 10 with J = -dr/dq).
"""
import numpy as np
from numba import njit

from ..model.kinematics import fk_into
from .clock import monotonic
from .linalg import cholesky_into, cholesky_solve_in_place
from .objectives import objective_value
from .redundancy import partitioned_correction
from .residuals import EULER, ROTVEC, residual_into, rotation_vector

# step rules
TRUST_REGION = 0
LINE_SEARCH = 1
LEVENBERG_MARQUARDT = 2
STEP_RULES = {"trust_region": TRUST_REGION, "line_search": LINE_SEARCH,
              "levenberg_marquardt": LEVENBERG_MARQUARDT}
# jacobians
ANALYTIC = 0
NUMERIC = 1
BROYDEN = 2
JACOBIANS = {"analytic": ANALYTIC, "numeric": NUMERIC, "broyden": BROYDEN}
# joint-limit strategies (Section IV-B)
SHRINK = 0   # 2) reduce the step (Step 6, eq. 40)
CLAMP = 1    # 1) correct out-of-range values to their nearest limit
LIMIT_STRATEGIES = {"shrink": SHRINK, "clamp": CLAMP}
# attempt outcomes
CONVERGED = 0
LOCAL_MINIMUM = 1
MAX_ITERATIONS = 2
DEADLINE = 3      # the attempt ran into the solve's deadline
# Step 2 of an attempt (solve_attempt's ``case2``)
NO_CASE2 = 0
CASE2 = 1
CASE1_THEN_POLISH = 2
# step types recorded in the history
STEP_NEWTON = 0
STEP_GRADIENT = 1
STEP_DOGLEG = 2
STEP_LM = 3
STEP_LAMBDA = 4
STEP_SELF_MOTION = 5     # Case 2 polishing: a self-motion step from a converged point
STEP_NAMES = ("newton", "gradient", "dogleg", "levenberg_marquardt", "line_search",
              "self_motion")

# float parameters, in this order, of ``params``; P_AXES is 1 when the six per-axis
# bounds P_AXIS_TOL..P_AXIS_TOL+5 on |r_i| replace the norm tolerances
(P_EPS, P_TOL_POS, P_TOL_ROT, P_DSTEP, P_DMAX, P_BETA, P_XI, P_NU0, P_NU_FACTOR, P_H,
 P_AXES, P_AXIS_TOL) = range(12)
P_STALL = P_AXIS_TOL + 6     # the stall test's window of iterations (``stalled``)
N_PARAMS = P_STALL + 1


@njit(cache=True)
def evaluate(chain, q, Rt, pt, w, kind, r, J, want_jacobian):
    """Weighted residual r (eq. 3) at q, its G (eq. 29), the rotation error and the
    position error; fills J with the weighted analytic Jacobian when asked.
    ``chain`` is (origins, tip, axes, types, workspace).

    The errors cover the axes that count: an axis of weight zero (end-effector frame) is
    left out, as position-only IK leaves the orientation out. With every rotation axis
    counted (or none) the rotation error is the angle of R_a^T R_t; with some, it is the
    norm of the counted components of its rotation vector. (With no axis of a kind
    counted, the whole error of that kind is reported and the tolerance is infinite.)

    For eq. 5's Euler angles the angular rows of J are mapped to the angle rates, so that
    J matches that residual: J_euler = E^-1 J_omega with E the Z-Y-Z rate matrix."""
    origins, tip, axes, types, ws = chain
    n = q.shape[0]
    fk_into(origins, tip, axes, types, q, J, want_jacobian, False, ws)
    R = ws[0, :3]
    p = ws[0, 3]
    Re = ws[2, :3]
    angle = residual_into(R, p, Rt, pt, kind, r, Re)
    perr2 = 0.0
    n_pos = 0
    for i in range(3):
        if w[i] > 0.0:
            perr2 += r[i] * r[i]
            n_pos += 1
    if n_pos == 0:      # nothing counts: report the whole error (the test ignores it)
        perr2 = r[0] * r[0] + r[1] * r[1] + r[2] * r[2]
    n_rot = 0
    for i in range(3, 6):
        if w[i] > 0.0:
            n_rot += 1
    if n_rot == 1 or n_rot == 2:
        rv = ws[1, 0]
        if kind == ROTVEC:
            rv[0], rv[1], rv[2] = r[3], r[4], r[5]
        else:
            rotation_vector(Re, rv, 0)
        a2 = 0.0
        for i in range(3):
            if w[3 + i] > 0.0:
                a2 += rv[i] * rv[i]
        angle = np.sqrt(a2)
    if want_jacobian and kind == EULER:
        euler_rate_rows(r[3], r[4], J, n)
    G = 0.0
    for i in range(6):
        r[i] *= w[i]
        G += r[i] * r[i]
        if want_jacobian:
            for j in range(n):
                J[i, j] *= w[i]
    return G, angle, np.sqrt(perr2)


@njit(cache=True)
def euler_rate_rows(phi, theta, J, n):
    """Angular rows of J (end-effector frame) -> Z-Y-Z Euler angle rows of eq. 5.
    R_e = R_a^T R_t turns by -omega, and Rz(phi) Ry(theta) Rz(psi) turns by
    E (phi', theta', psi')^T with E = [e_z, Rz(phi) e_y, Rz(phi) Ry(theta) e_z]; in the
    manipulator sign convention J_euler = E^-1 J_omega. E is singular at theta = 0 (the
    residual itself is), where 1/sin(theta) is bounded at 1e8."""
    c, s = np.cos(phi), np.sin(phi)
    ct, st = np.cos(theta), np.sin(theta)
    if abs(st) < 1e-8:
        st = 1e-8 if st >= 0.0 else -1e-8
    for j in range(n):
        wx, wy, wz = J[3, j], J[4, j], J[5, j]
        rate_psi = (c * wx + s * wy) / st
        J[3, j] = wz - ct * rate_psi
        J[4, j] = -s * wx + c * wy
        J[5, j] = rate_psi


@njit(cache=True)
def numeric_jacobian(chain, q, Rt, pt, w, kind, h, J):
    """J = -dr/dq by central differences (the manipulator-Jacobian sign convention)."""
    n = q.shape[0]
    rp = np.empty(6)
    rm = np.empty(6)
    dummy = np.empty((6, n))
    qq = q.copy()
    for j in range(n):
        qq[j] = q[j] + h
        evaluate(chain, qq, Rt, pt, w, kind, rp, dummy, False)
        qq[j] = q[j] - h
        evaluate(chain, qq, Rt, pt, w, kind, rm, dummy, False)
        qq[j] = q[j]
        for i in range(6):
            J[i, j] = -(rp[i] - rm[i]) / (2.0 * h)


@njit(cache=True)
def jt_r(J, r):
    """J^T r without BLAS (the matrices are tiny; a BLAS call costs more than the sum)."""
    n = J.shape[1]
    g = np.zeros(n)
    for j in range(n):
        for i in range(J.shape[0]):
            g[j] += J[i, j] * r[i]
    return g


@njit(cache=True)
def j_d(J, d):
    """J d without BLAS."""
    out = np.zeros(J.shape[0])
    for i in range(J.shape[0]):
        for j in range(J.shape[1]):
            out[i] += J[i, j] * d[j]
    return out


@njit(cache=True)
def jt_r_into(J, r, g):
    """g <- J^T r, into the caller's array (the iteration allocates nothing per step)."""
    for j in range(J.shape[1]):
        acc = 0.0
        for i in range(J.shape[0]):
            acc += J[i, j] * r[i]
        g[j] = acc


@njit(cache=True)
def jg_norm2(J, g):
    """|J g|^2 without a temporary."""
    acc = 0.0
    for i in range(J.shape[0]):
        e = 0.0
        for j in range(J.shape[1]):
            e += J[i, j] * g[j]
        acc += e * e
    return acc


@njit(cache=True)
def norm2(a):
    """a . a"""
    acc = 0.0
    for i in range(a.shape[0]):
        acc += a[i] * a[i]
    return acc


@njit(cache=True)
def cholesky_solve(A, b):
    """Solve A x = b for symmetric positive definite A; ok is False when A is not."""
    m = A.shape[0]
    L = np.zeros((m, m))
    scale = 0.0
    for i in range(m):
        scale = max(scale, abs(A[i, i]))
    # a pivot at or below 1e-13 of the largest diagonal entry (or <= 0) fails
    if not cholesky_into(A, L, 1e-13 * scale, 0.0):
        return False, b
    x = b.copy()
    cholesky_solve_in_place(L, x)
    return True, x


@njit(cache=True)
def _damped(A):
    """A + lambda I with lambda a 1e-9 fraction of A's scale: at a singular configuration
    this is the generalized inverse with a soft cut-off of the vanishing singular values,
    at a fraction of an SVD's cost."""
    B = A.copy()
    scale = 0.0
    for i in range(A.shape[0]):
        scale = max(scale, A[i, i])
    for i in range(A.shape[0]):
        B[i, i] += 1e-9 * scale + 1e-300
    return B


@njit(cache=True)
def newton_correction(J, r, rows):
    """Step 2, Case 1: delta_NR = J^+ r with the generalized inverse of eqs. 15-17.

    Only the residual rows in ``rows`` take part (position-only IK drops the rest).
    m rows, n joints: n > m minimum norm J^T (J J^T)^-1 r; n = m the ordinary inverse;
    n < m least squares (J^T J)^-1 J^T r; the SVD pseudoinverse when J is rank deficient.
    """
    m = rows.shape[0]
    n = J.shape[1]
    if n >= m:
        A = np.empty((m, m))
        for a in range(m):
            for b in range(a + 1):
                acc = 0.0
                for j in range(n):
                    acc += J[rows[a], j] * J[rows[b], j]
                A[a, b] = acc
                A[b, a] = acc
        rc = np.empty(m)
        for a in range(m):
            rc[a] = r[rows[a]]
        ok, y = cholesky_solve(A, rc)
        if not ok:
            ok, y = cholesky_solve(_damped(A), rc)
        if ok:
            d = np.zeros(n)
            for a in range(m):
                for j in range(n):
                    d[j] += J[rows[a], j] * y[a]
            return d
    else:
        A = np.empty((n, n))
        for a in range(n):
            for b in range(a + 1):
                acc = 0.0
                for i in range(m):
                    acc += J[rows[i], a] * J[rows[i], b]
                A[a, b] = acc
                A[b, a] = acc
        jr = np.zeros(n)
        for a in range(n):
            for i in range(m):
                jr[a] += J[rows[i], a] * r[rows[i]]
        ok, x = cholesky_solve(A, jr)
        if not ok:
            ok, x = cholesky_solve(_damped(A), jr)
        if ok:
            return x
    Jc = np.empty((m, n))
    rc = np.empty(m)
    for a in range(m):
        rc[a] = r[rows[a]]
        for j in range(n):
            Jc[a, j] = J[rows[a], j]
    return np.linalg.pinv(Jc) @ rc


@njit(cache=True)
def _factor_gram(A, L):
    """Cholesky of the Gram matrix A into L (the pivot floor of ``cholesky_solve``); when
    A is singular, of A + lambda I as ``_damped`` (A's diagonal is changed in place)."""
    m = A.shape[0]
    scale = 0.0
    for i in range(m):
        scale = max(scale, abs(A[i, i]))
    if cholesky_into(A, L, 1e-13 * scale, 0.0):
        return True
    damp = 0.0
    for i in range(m):
        damp = max(damp, A[i, i])
    scale = 0.0
    for i in range(m):
        A[i, i] += 1e-9 * damp + 1e-300
        scale = max(scale, abs(A[i, i]))
    return cholesky_into(A, L, 1e-13 * scale, 0.0)


@njit(cache=True)
def newton_correction_into(J, r, rows, A, L, y, d):
    """``newton_correction`` (eqs. 15-17) into ``d``, with the caller's scratch: A and L
    k x k and y of k, k = min(m, n). Only the SVD fallback of a rank-deficient J
    allocates."""
    m = rows.shape[0]
    n = J.shape[1]
    if n >= m:
        for a in range(m):
            for b in range(a + 1):
                acc = 0.0
                for j in range(n):
                    acc += J[rows[a], j] * J[rows[b], j]
                A[a, b] = acc
                A[b, a] = acc
        if _factor_gram(A, L):
            for a in range(m):
                y[a] = r[rows[a]]
            cholesky_solve_in_place(L, y)
            for j in range(n):
                acc = 0.0
                for a in range(m):
                    acc += J[rows[a], j] * y[a]
                d[j] = acc
            return
    else:
        for a in range(n):
            for b in range(a + 1):
                acc = 0.0
                for i in range(m):
                    acc += J[rows[i], a] * J[rows[i], b]
                A[a, b] = acc
                A[b, a] = acc
        if _factor_gram(A, L):
            for a in range(n):
                acc = 0.0
                for i in range(m):
                    acc += J[rows[i], a] * r[rows[i]]
                d[a] = acc
            cholesky_solve_in_place(L, d)
            return
    d[:] = newton_correction(J, r, rows)


@njit(cache=True)
def bounded_correction_into(J, r, rows, q, lower, upper, limited, held, Jh, A, L, y, d):
    """``bounded_correction`` into ``d`` with the caller's scratch (``held``: n booleans,
    ``Jh``: a 6 x n Jacobian). Returns whether a joint was held, i.e. whether the
    correction used ``Jh`` (J with the held columns zeroed) rather than J."""
    newton_correction_into(J, r, rows, A, L, y, d)
    n = q.shape[0]
    used = False
    for i in range(n):
        held[i] = False
    for _ in range(n):
        changed = False
        for i in range(n):
            if limited[i] and not held[i] and (
                    (d[i] > 0.0 and q[i] >= upper[i] - 1e-12)
                    or (d[i] < 0.0 and q[i] <= lower[i] + 1e-12)):
                held[i] = True
                changed = True
        if not changed:
            break
        if not used:
            Jh[:, :] = J
            used = True
        for i in range(n):
            if held[i]:
                for a in range(J.shape[0]):
                    Jh[a, i] = 0.0
        newton_correction_into(Jh, r, rows, A, L, y, d)
    return used


@njit(cache=True)
def bounded_correction(J, r, rows, q, lower, upper, limited):
    """Beyond the paper: joints that sit on a limit and whose Newton correction points
    further out are held (their Jacobian column set to zero) and the correction is
    recomputed for the others, so that the free joints do the work instead of the step
    collapsing against the limit. ``bounded_correction_into`` with scratch of its own.
    Returns the correction and the Jacobian it used."""
    n = q.shape[0]
    k = min(rows.shape[0], n)
    d = np.empty(n)
    Jh = np.empty((J.shape[0], n))
    held = np.empty(n, dtype=np.bool_)
    if bounded_correction_into(J, r, rows, q, lower, upper, limited, held, Jh,
                               np.empty((k, k)), np.empty((k, k)), np.empty(k), d):
        return d, Jh
    return d, J.copy()


@njit(cache=True)
def limit_fraction(q, d, lower, upper, limited):
    """Largest t in [0, 1] with q + t d inside the limits (eq. 23)."""
    t = 1.0
    for i in range(q.shape[0]):
        if not limited[i]:
            continue
        if d[i] > 0.0 and q[i] + d[i] > upper[i]:
            t = min(t, max(0.0, (upper[i] - q[i]) / d[i]))
        elif d[i] < 0.0 and q[i] + d[i] < lower[i]:
            t = min(t, max(0.0, (lower[i] - q[i]) / d[i]))
    return t


@njit(cache=True)
def apply_step(q, d, lower, upper, limited, limit_rule, qn):
    """qn = q + d (eq. 9); with CLAMP, values out of range go to the nearest limit.
    Returns False when the step leaves the limits under SHRINK (eq. 23 fails)."""
    ok = True
    for i in range(q.shape[0]):
        v = q[i] + d[i]
        if limited[i]:
            if v > upper[i]:
                if limit_rule == CLAMP:
                    v = upper[i]
                else:
                    ok = False
            elif v < lower[i]:
                if limit_rule == CLAMP:
                    v = lower[i]
                else:
                    ok = False
        qn[i] = v
    return ok


@njit(cache=True)
def dogleg(d_nr, g, Jg_norm2, delta):
    """Step 5: the Newton step inside the trust radius (eq. 35), else a step of length
    delta along the descent direction g (eq. 37), else the dogleg blend (eqs. 38-39)."""
    nr_norm = np.sqrt(np.sum(d_nr * d_nr))
    if nr_norm <= delta:
        return d_nr.copy(), STEP_NEWTON
    g2 = np.sum(g * g)
    # Cauchy point: minimiser of |r - J t g|^2 along g; its length is mu |g|.
    mu = g2 / Jg_norm2 if Jg_norm2 > 0.0 else 0.0
    cauchy_len = mu * np.sqrt(g2)
    if cauchy_len >= delta or mu == 0.0:
        return g * (delta / np.sqrt(g2)), STEP_GRADIENT
    c = mu * g
    # |c + gamma (d_nr - c)| = delta, gamma in (0, 1)
    e = d_nr - c
    a2 = np.sum(e * e)
    b2 = 2.0 * np.sum(c * e)
    c2 = np.sum(c * c) - delta * delta
    gamma = (-b2 + np.sqrt(max(0.0, b2 * b2 - 4 * a2 * c2))) / (2 * a2)
    return c + gamma * e, STEP_DOGLEG


@njit(cache=True)
def dogleg_into(d_nr, g, Jg_norm2, delta, d):
    """``dogleg`` (Step 5, eqs. 35-39) into ``d``, without temporaries; returns the step
    type."""
    n = d.shape[0]
    if np.sqrt(norm2(d_nr)) <= delta:
        d[:] = d_nr
        return STEP_NEWTON
    g2 = norm2(g)
    mu = g2 / Jg_norm2 if Jg_norm2 > 0.0 else 0.0
    if mu * np.sqrt(g2) >= delta or mu == 0.0:
        f = delta / np.sqrt(g2)
        for i in range(n):
            d[i] = g[i] * f
        return STEP_GRADIENT
    # c = mu g (the Cauchy point), e = d_nr - c; |c + gamma e| = delta, gamma in (0, 1)
    a2 = 0.0
    ce = 0.0
    for i in range(n):
        c = mu * g[i]
        e = d_nr[i] - c
        a2 += e * e
        ce += c * e
    b2 = 2.0 * ce
    c2 = mu * mu * g2 - delta * delta
    gamma = (-b2 + np.sqrt(max(0.0, b2 * b2 - 4 * a2 * c2))) / (2 * a2)
    for i in range(n):
        c = mu * g[i]
        d[i] = c + gamma * (d_nr[i] - c)
    return STEP_DOGLEG


@njit(cache=True)
def initial_radius(J, g, params):
    """Delta(0) = max(DSTEP, min(DMAX, mu |g|)) with mu = |g| / |J g|^2 (Step 5)."""
    g2 = norm2(g)
    Jg2 = jg_norm2(J, g)
    mu_g = g2 / Jg2 if Jg2 > 0 else params[P_DMAX]
    return max(params[P_DSTEP], min(params[P_DMAX], mu_g))


@njit(cache=True)
def model_residual2(J, r, qn, q):
    """|r - J (qn - q)|^2, the linear model's G at the trial point, without temporaries."""
    acc = 0.0
    for i in range(J.shape[0]):
        e = r[i]
        for j in range(J.shape[1]):
            e -= J[i, j] * (qn[j] - q[j])
        acc += e * e
    return acc


@njit(cache=True)
def trust_region_step(chain, q, d_nr, r, J, G, delta, Rt, pt, w, kind, lower, upper,
                      limited, limit_rule, params, qn, rn, Jn, want_jn, g, d):
    """Steps 3-6 for one iteration. Returns (accepted, G_new, angle, perr, delta, step type).

    A step that would leave the limits (eq. 23) is shortened to end on them (SHRINK) or
    clamped to them (CLAMP); the radius shrinks by beta down to DSTEP (eq. 40) while the
    step fails to lower G (eq. 28). On success it doubles, up to DMAX, when the step
    was held by the radius and the linear model predicted the decrease well (the update of
    Dennis & Schnabel, the paper's ref. [22]).

    ``g`` is J^T r (eq. 33 without the factor 2: the descent direction, -grad G / 2) and
    ``d`` the caller's scratch for the step: an iteration allocates nothing.
    """
    dstep = params[P_DSTEP]
    dmax = params[P_DMAX]
    beta = params[P_BETA]
    Jg2 = jg_norm2(J, g)
    while True:
        kind_of_step = dogleg_into(d_nr, g, Jg2, delta, d)
        if limit_rule == SHRINK:
            # eq. 23: shorten the step so that every joint stays within its limits
            t = limit_fraction(q, d, lower, upper, limited)
            if t < 1.0:
                for i in range(d.shape[0]):
                    d[i] *= t
        apply_step(q, d, lower, upper, limited, CLAMP, qn)
        Gn, angle, perr = evaluate(chain, qn, Rt, pt, w, kind, rn, Jn, want_jn)
        if Gn < G:
            dlen = np.sqrt(norm2(d))
            pred = G - model_residual2(J, r, qn, q)
            if kind_of_step != STEP_NEWTON and pred > 0 and G - Gn >= 0.75 * pred \
                    and dlen >= 0.99 * delta:
                delta = min(2.0 * delta, dmax)
            return True, Gn, angle, perr, delta, kind_of_step
        if delta <= dstep:
            return False, G, 0.0, 0.0, delta, kind_of_step
        delta = max(beta * delta, dstep)


@njit(cache=True)
def line_search_step(chain, q, d_nr, G, Rt, pt, w, kind, lower, upper, limited,
                     limit_rule, params, qn, rn, Jn, want_jn):
    """Eqs. 27-30: q + lambda delta_NR with lambda halved from 1 (or from the largest value
    the limits allow) until G decreases (eq. 28)."""
    lam = 1.0
    if limit_rule == SHRINK:
        lam = limit_fraction(q, d_nr, lower, upper, limited)
    norm = np.sqrt(np.sum(d_nr * d_nr))
    while True:
        apply_step(q, lam * d_nr, lower, upper, limited, CLAMP, qn)
        Gn, angle, perr = evaluate(chain, qn, Rt, pt, w, kind, rn, Jn, want_jn)
        if Gn < G:
            return True, Gn, angle, perr, STEP_NEWTON if lam == 1.0 else STEP_LAMBDA
        lam *= params[P_BETA]
        if lam * norm < params[P_DSTEP]:
            return False, G, 0.0, 0.0, STEP_LAMBDA


@njit(cache=True)
def lm_direction(J, r, nu):
    """Appendix II: column-scale J (A6-A7), solve (J^T J + nu I) eta = J^T r (eq. 32, A8)
    in the scaled variables, and unscale (A9)."""
    n = J.shape[1]
    scale = np.empty(n)
    for j in range(n):
        s = np.sqrt(np.sum(J[:, j] * J[:, j]))
        scale[j] = s if s > 1e-12 else 1.0
    Js = J / scale
    A = Js.T @ Js
    for j in range(n):
        A[j, j] += nu
    ok, x = cholesky_solve(A, Js.T @ r)
    if not ok:
        x = np.linalg.pinv(A) @ (Js.T @ r)
    return x / scale


@njit(cache=True)
def lm_step(chain, q, r, J, G, nu, Rt, pt, w, kind, lower, upper, limited, limit_rule,
            params, qn, rn, Jn, want_jn):
    """One Levenberg-Marquardt iteration with Appendix II's choice of nu: try nu/xi, then
    nu, then raise nu by xi until G decreases (eq. 28)."""
    factor = params[P_NU_FACTOR]
    trial = nu / factor
    while trial < 1e12:
        d = lm_direction(J, r, trial)
        if limit_rule == SHRINK:
            d = d * limit_fraction(q, d, lower, upper, limited)
        apply_step(q, d, lower, upper, limited, CLAMP, qn)
        Gn, angle, perr = evaluate(chain, qn, Rt, pt, w, kind, rn, Jn, want_jn)
        if Gn < G:
            return True, Gn, angle, perr, trial
        trial = nu if trial < nu else trial * factor
    return False, G, 0.0, 0.0, nu


@njit(cache=True)
def broyden_update(J, s, y, history, count):
    """Eqs. 12-14: J += D with D = (residual mismatch) z^T / (z^T s), z being s made
    orthogonal (Gram-Schmidt) to the previous steps kept in ``history`` (at most n-1), so
    that D leaves those directions alone (eq. 14). In the manipulator-Jacobian sign
    convention the mismatch is -(y + J s), y = r_new - r_old. Returns the new count."""
    n = s.shape[0]
    z = s.copy()
    for k in range(count):
        h = history[k]
        z -= np.sum(z * h) * h
    zs = np.sum(z * s)
    if np.sqrt(np.sum(z * z)) < 1e-8 * np.sqrt(np.sum(s * s)) or abs(zs) < 1e-300:
        # s lies in the span of the kept steps: start a new cycle of directions
        count = 0
        z = s.copy()
        zs = np.sum(s * s)
    if zs == 0.0:
        return count
    mismatch = -(y + j_d(J, s))
    for i in range(J.shape[0]):
        for j in range(n):
            J[i, j] += mismatch[i] * z[j] / zs
    if count >= n - 1:
        count = 0
    zn = np.sqrt(np.sum(z * z))
    if zn > 0.0 and count < history.shape[0]:
        history[count] = z / zn
        count += 1
    return count


@njit(cache=True)
def converged(G, angle, perr, r, params):
    """Eq. 41 (G < epsilon) and the pose errors within tolerance, or every weighted
    residual component within its own bound."""
    if params[P_AXES] > 0.0:
        for i in range(6):
            if abs(r[i]) > params[P_AXIS_TOL + i]:
                return False
        return angle < 0.5 * np.pi
    return G < params[P_EPS] and perr <= params[P_TOL_POS] and angle <= params[P_TOL_ROT]


# Case 2 polishing: a round that lowers Z by less than POLISH_GAIN (relative), or does not
# converge again, halves the next self-motion step; after POLISH_HALVINGS of those it stops
POLISH_GAIN = 1e-6
POLISH_HALVINGS = 2


@njit(cache=True)
def stalled(k, G, G_window, window):
    """Beyond the paper: a run that has not halved G over the last ``window`` iterations
    is treated like a local minimum, so that a restart gets the time instead."""
    return k > 0 and k % window == 0 and G > 0.5 * G_window


@njit(cache=True)
def local_minimum(G, g_norm, xi):
    """Eq. 34: G >= xi |g| signals convergence to a local minimum."""
    return G >= xi * g_norm


@njit(cache=True)
def fresh_jacobian(chain, q, Rt, pt, w, kind, r, J, jacobian, params):
    """Residual, G and errors at q, with the true Jacobian of the chosen kind (Step 1)."""
    G, angle, perr = evaluate(chain, q, Rt, pt, w, kind, r, J, jacobian != NUMERIC)
    if jacobian == NUMERIC:
        numeric_jacobian(chain, q, Rt, pt, w, kind, params[P_H], J)
    return G, angle, perr


@njit(cache=True)
def attempt_scratch(n, m):
    """The arrays of one attempt (``solve_attempt``, ``trust_region_attempt``) for n joints
    and m residual rows: speed mode allocates them once, for every attempt of a solve
    (17 allocations an attempt fewer)."""
    k = min(m, n)
    return (np.empty(n), np.empty(n), np.empty(6), np.empty(6), np.empty((6, n)),
            np.empty((6, n)), np.empty((6, n)), np.zeros((max(n - 1, 1), n)), np.empty(n),
            np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty((k, k)),
            np.empty((k, k)), np.empty(k), np.empty(n, dtype=np.bool_), np.empty((6, n)))


@njit(cache=True)
def solve_attempt(chain, Rt, pt, w, rows, kind, q0, lower, upper, limited, jacobian,
                  step_rule, limit_rule, max_iter, refresh, params, hist_G, hist_step,
                  case2, zw, q_ref, mid, vmax, amax, polish, deadline):
    """One run of the Section IV-D algorithm from q0: Step 1 (the Jacobian), Step 2 Case 1
    (generalized inverse, eqs. 15-17) or, with ``case2``, Case 2 (the partitioned
    Jacobian and the minimisation of Z = zw . (M1, M2, M3, -manipulability) over the
    feasible domain, eqs. 18-26), then the step rule (Steps 3-6) and the test of Step 7.

    ``case2`` is NO_CASE2 (Case 1 only), CASE2 (Case 2 steps) or CASE1_THEN_POLISH (Case 1
    steps to the first convergence, Case 2 after it: the retry of a failed Case 2 attempt).

    Case 2 beyond the paper: when an iterate has converged, up to ``polish`` self-motion
    steps follow. Each takes the Case 2 correction at the converged point whole (with
    r ~ 0 it moves along the self-motion manifold to the step's optimum of Z), and the
    iteration converges again; the converged point of lowest Z is returned. With an
    empty feasible domain (eqs. 23-26) the step is Case 1's.

    The attempt stops at the wall-clock ``deadline`` (seconds of ``time.perf_counter``).
    Returns (q, outcome, iterations, G, angle, perr, Z); Z is NaN without ``case2``.
    ``hist_G``/``hist_step`` record each iteration when they have room.
    """
    # the iterate and the trial point, their residuals and Jacobians (the buffers swap on
    # each accepted step), Broyden's kept steps, the best converged point (Case 2), and
    # the Case 1 iteration's scratch, so that a step allocates nothing: J^T r (of J, and
    # of J with held joints' columns zeroed), the correction, the trial step, the Gram
    # matrix of eqs. 15-17 and its factor
    (q, qn, r, rn, J, Jn, Jz, steps, q_best, g, g_held, d_nr, d_step, A_gram, L_gram,
     y_gram, held, J_held) = attempt_scratch(q0.shape[0], rows.shape[0])
    q[:] = q0
    n_steps = 0
    # with the analytic Jacobian, every trial point gets its Jacobian along with its FK
    trial_jacobian = jacobian == ANALYTIC
    G, angle, perr = fresh_jacobian(chain, q, Rt, pt, w, kind, r, J, jacobian, params)
    delta = -1.0
    nu = params[P_NU0]
    xi = params[P_XI]
    window = max(1, int(params[P_STALL]))
    G_window = G
    fresh = True
    box = params[P_DMAX]
    # the best converged point of a Case 2 attempt (self-motion polishing)
    have_best = False
    q_best[:] = q0
    G_best, angle_best, perr_best, Z_best = 0.0, 0.0, 0.0, np.inf
    rounds = 0
    halvings = 0
    outcome = MAX_ITERATIONS
    k = 0
    while k < max_iter:
        if k < hist_G.shape[0]:
            hist_G[k] = G
        polish_now = False
        if converged(G, angle, perr, r, params):
            if case2 == NO_CASE2:
                return q, CONVERGED, k, G, angle, perr, np.nan
            Z = objective_value(zw, q, q_ref, mid, vmax, amax, chain, Jz)
            improved = not have_best or Z < Z_best - POLISH_GAIN * (1.0 + abs(Z_best))
            if not have_best or Z < Z_best:
                have_best = True
                q_best[:] = q
                G_best, angle_best, perr_best, Z_best = G, angle, perr, Z
            if not improved:
                halvings += 1
            polish_now = True
        else:
            if monotonic() > deadline:
                outcome = DEADLINE
                break
            failed = False
            if stalled(k, G, G_window, window):
                failed = True
            else:
                if k % window == 0:
                    G_window = G
                jt_r_into(J, r, g)
                g_norm = 2.0 * np.sqrt(norm2(g))  # |g| of eq. 33
                failed = local_minimum(G, g_norm, xi)
            if not failed:
                if step_rule == LEVENBERG_MARQUARDT:
                    ok, Gn, angn, pn, nu = lm_step(chain, q, r, J, G, nu, Rt, pt, w, kind,
                                                   lower, upper, limited, limit_rule, params,
                                                   qn, rn, Jn, trial_jacobian)
                    step_type = STEP_LM
                else:
                    if step_rule == TRUST_REGION and delta < 0.0:
                        delta = initial_radius(J, g, params)
                    ok = False
                    Ja = J
                    ga = g
                    if case2 == CASE2 or (case2 == CASE1_THEN_POLISH and have_best):
                        # the self-motion within the trust radius (partitioned_correction)
                        radius = delta if step_rule == TRUST_REGION else box
                        ok, d_p = partitioned_correction(J, r, rows, q, q_ref, lower, upper,
                                                         limited, radius, zw, mid, vmax,
                                                         amax, chain)
                        if ok:
                            d_nr[:] = d_p
                    if not ok:
                        if bounded_correction_into(J, r, rows, q, lower, upper, limited,
                                                   held, J_held, A_gram, L_gram, y_gram,
                                                   d_nr):
                            Ja = J_held
                            jt_r_into(Ja, r, g_held)
                            ga = g_held
                    if step_rule == TRUST_REGION:
                        ok, Gn, angn, pn, delta, step_type = trust_region_step(
                            chain, q, d_nr, r, Ja, G, delta, Rt, pt, w, kind, lower, upper,
                            limited, limit_rule, params, qn, rn, Jn, trial_jacobian, ga,
                            d_step)
                    else:
                        ok, Gn, angn, pn, step_type = line_search_step(
                            chain, q, d_nr, G, Rt, pt, w, kind, lower, upper, limited,
                            limit_rule, params, qn, rn, Jn, trial_jacobian)
                if k < hist_step.shape[0]:
                    hist_step[k] = step_type
                if not ok:
                    if jacobian == BROYDEN and not fresh:
                        # the approximation may be what failed: retry with the true one
                        G, angle, perr = evaluate(chain, q, Rt, pt, w, kind, r, J, True)
                        fresh = True
                        n_steps = 0
                        k += 1
                        continue
                    k += 1
                    failed = True
            if failed:
                if not have_best:
                    outcome = LOCAL_MINIMUM
                    break
                # a polishing round that did not converge again: back to the best point,
                # with a shorter self-motion step
                halvings += 1
                polish_now = True
            else:
                # accept q^(k+1) (eq. 9) and update the Jacobian for the next iteration
                if jacobian == BROYDEN and (refresh <= 0 or (k + 1) % refresh != 0):
                    s = qn - q
                    y = rn - r
                    n_steps = broyden_update(J, s, y, steps, n_steps)
                    G, angle, perr = Gn, angn, pn
                    fresh = False
                elif trial_jacobian:
                    # the accepted trial point's analytic Jacobian was computed with it
                    G, angle, perr = Gn, angn, pn
                    J, Jn = Jn, J
                else:
                    G, angle, perr = fresh_jacobian(chain, qn, Rt, pt, w, kind, rn, J,
                                                    jacobian, params)
                    fresh = True
                    n_steps = 0
                # q^(k+1) and its residual: the trial point's buffers swap in
                q, qn = qn, q
                r, rn = rn, r
                k += 1
        if polish_now:
            # a self-motion step from the best converged point: the Case 2 correction
            # there (r ~ 0), taken whole, or halved after each round that did not help
            if rounds >= polish or halvings > POLISH_HALVINGS or monotonic() > deadline:
                break
            if not np.array_equal(q, q_best):
                q[:] = q_best
                G, angle, perr = fresh_jacobian(chain, q, Rt, pt, w, kind, r, J, jacobian,
                                                params)
            rounds += 1
            ok, d = partitioned_correction(J, r, rows, q, q_ref, lower, upper, limited, box,
                                           zw, mid, vmax, amax, chain)
            if not ok:
                break
            d = d * (0.5 ** halvings) * limit_fraction(q, d, lower, upper, limited)
            if np.sqrt(np.sum(d * d)) <= 1e-9:
                break
            apply_step(q, d, lower, upper, limited, CLAMP, qn)
            q[:] = qn
            G, angle, perr = fresh_jacobian(chain, q, Rt, pt, w, kind, r, J, jacobian,
                                            params)
            fresh = True
            n_steps = 0
            delta = -1.0
            G_window = G
            if k < hist_step.shape[0]:
                hist_step[k] = STEP_SELF_MOTION
            k += 1
    if have_best:
        return q_best, CONVERGED, k, G_best, angle_best, perr_best, Z_best
    if outcome == MAX_ITERATIONS and converged(G, angle, perr, r, params):
        Z = np.nan if case2 == NO_CASE2 else \
            objective_value(zw, q, q_ref, mid, vmax, amax, chain, Jz)
        return q, CONVERGED, k, G, angle, perr, Z
    return q, outcome, k, G, angle, perr, np.nan


@njit(cache=True)
def trust_region_attempt(chain, Rt, pt, w, rows, kind, q0, lower, upper, limited,
                         limit_rule, max_iter, params, deadline, scratch):
    """``solve_attempt`` for what speed mode runs by default: Case 1 (eqs. 15-17), the
    analytic Jacobian (Appendix I) and the trust region (Steps 3-6, eqs. 33-40), with no
    history. The same iteration, step for step, without the branches and the code of the
    other step rules, Jacobians and Case 2, so that a solve runs less code: it is what a
    solve pays for after other work has taken the caches (the benchmark's check between
    two solves). ``scratch``: ``attempt_scratch``'s arrays, one of which is the returned
    q. Returns (q, outcome, iterations, G, angle, perr)."""
    (q, qn, r, rn, J, Jn, _, _, _, g, g_held, d_nr, d_step, A_gram, L_gram, y_gram, held,
     J_held) = scratch
    q[:] = q0
    G, angle, perr = evaluate(chain, q, Rt, pt, w, kind, r, J, True)
    delta = -1.0
    xi = params[P_XI]
    window = max(1, int(params[P_STALL]))
    G_window = G
    k = 0
    while k < max_iter:
        if converged(G, angle, perr, r, params):          # Step 7, eq. 41
            return q, CONVERGED, k, G, angle, perr
        if monotonic() > deadline:
            return q, DEADLINE, k, G, angle, perr
        if stalled(k, G, G_window, window):
            return q, LOCAL_MINIMUM, k, G, angle, perr
        if k % window == 0:
            G_window = G
        jt_r_into(J, r, g)
        if local_minimum(G, 2.0 * np.sqrt(norm2(g)), xi):  # eq. 34
            return q, LOCAL_MINIMUM, k, G, angle, perr
        if delta < 0.0:
            delta = initial_radius(J, g, params)
        Ja = J
        ga = g
        if bounded_correction_into(J, r, rows, q, lower, upper, limited, held, J_held,
                                   A_gram, L_gram, y_gram, d_nr):
            Ja = J_held
            jt_r_into(Ja, r, g_held)
            ga = g_held
        ok, Gn, angn, pn, delta, _ = trust_region_step(
            chain, q, d_nr, r, Ja, G, delta, Rt, pt, w, kind, lower, upper, limited,
            limit_rule, params, qn, rn, Jn, True, ga, d_step)
        k += 1
        if not ok:
            return q, LOCAL_MINIMUM, k, G, angle, perr
        # accept q^(k+1) (eq. 9): the trial point's buffers, its Jacobian with them
        G, angle, perr = Gn, angn, pn
        J, Jn = Jn, J
        q, qn = qn, q
        r, rn = rn, r
    if converged(G, angle, perr, r, params):
        return q, CONVERGED, k, G, angle, perr
    return q, MAX_ITERATIONS, k, G, angle, perr
