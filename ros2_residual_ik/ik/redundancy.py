"""Step 2, Case 2 for n > 6 (eqs. 18-26), compiled: the partitioned Jacobian and the
(n-6)-dimensional minimisation of the objective Z (eq. 21) over the feasible domain of the
free joint corrections delta^A (eqs. 23-26).

With m residual rows taking part (6, or fewer for position-only IK and zero weights) the
partition is m x m (J^R) and m x (n-m) (J^A), and dA has k = n - m components.

The minimisation (see docs/solver.md, "Case 2: the minimiser of eq. 21", for the measurement
behind the choice):

* k = 1 (every 7-joint arm): the interval [L, U] of eqs. 25-26. Z of M2/M3 and their sums
  is a quadratic in dA, minimised exactly in closed form; with M1 (a max of motion times,
  not smooth) or manipulability, Brent's bounded minimiser on [L, U], then the ends.
* k > 1: the polytope {dA : C dA <= d} of eqs. 23-24. A quadratic Z is minimised exactly
  by Hildreth's dual coordinate ascent (a small active-set method for strictly convex
  QPs). Otherwise, for k = 2, a golden-section search over dA_0 of the exact minimum over
  dA_1 (Brent) on the polygon: exact for M1, which is quasi-convex; for k > 2, Powell's
  direction-set method (Brent on each line's feasible interval) from Hildreth's answer
  for Z's quadratic part, or from the point of the polytope nearest dA = 0. That last
  case is approximate where Z has kinks (M1).

When the polytope is empty (no dA keeps every joint within its limits for the whole Newton
step) the caller falls back to Case 1's correction, whose step the limits then shorten.
``scipy`` is the test oracle of this module (test/test_case2.py), not a dependency of it.
"""
import numpy as np
from numba import njit

from .linalg import cholesky_into, cholesky_solve_in_place
from .objectives import T_M1, T_M2, T_M3, T_MANIP, objective_value

BRENT_XTOL = 1e-9       # absolute tolerance on dA [rad or m] of the bounded minimiser
BRENT_MAXITER = 100
HILDRETH_SWEEPS = 400
FEASIBILITY_TOL = 1e-10
TIE_BREAK = 1e-6        # weight of |delta|^2 added to a non-quadratic Z (see line_value)


@njit(cache=True)
def select_columns(Jm):
    """The m columns of the m x n matrix Jm for J^R and the other n - m for J^A: column
    pivoting (modified Gram-Schmidt, the pivot of QR with column pivoting) takes at each
    step the column with the most norm left outside the span of those already taken, which
    keeps J^R as well conditioned as the Jacobian allows. Returns (ridx, aidx, ratio):
    ratio is the last pivot over the first, ~0 at a singular configuration."""
    m, n = Jm.shape
    A = Jm.copy()
    taken = np.zeros(n, dtype=np.bool_)
    ridx = np.empty(m, dtype=np.int64)
    first = 0.0
    last = 0.0
    for s in range(m):
        best = -1
        best_norm = -1.0
        for j in range(n):
            if taken[j]:
                continue
            nn = 0.0
            for i in range(m):
                nn += A[i, j] * A[i, j]
            if nn > best_norm:
                best_norm = nn
                best = j
        taken[best] = True
        ridx[s] = best
        norm = np.sqrt(best_norm)
        if s == 0:
            first = norm
        last = norm
        if norm > 0.0:
            for i in range(m):
                A[i, best] /= norm
            for j in range(n):
                if taken[j]:
                    continue
                dot = 0.0
                for i in range(m):
                    dot += A[i, best] * A[i, j]
                for i in range(m):
                    A[i, j] -= dot * A[i, best]
    ridx.sort()
    aidx = np.empty(n - m, dtype=np.int64)
    c = 0
    for j in range(n):
        if not taken[j]:
            aidx[c] = j
            c += 1
    return ridx, aidx, (last / first if first > 0.0 else 0.0)


@njit(cache=True)
def solve_reduced(JR, B):
    """X = (J^R)^-1 B (eq. 20) by LU with partial pivoting. When J^R is singular or nearly
    so (a singular configuration: no choice of six columns is invertible), the regularised
    inverse (J^R^T J^R + lambda I)^-1 J^R^T with lambda a 1e-9 fraction of J^R's scale, as
    Case 1's generalized inverse does. Returns (X, regularised)."""
    m = JR.shape[0]
    ncol = B.shape[1]
    LU = JR.copy()
    X = B.copy()
    scale = 0.0
    for i in range(m):
        for j in range(m):
            scale = max(scale, abs(JR[i, j]))
    ok = scale > 0.0
    for c in range(m):
        if not ok:
            break
        p = c
        for i in range(c + 1, m):
            if abs(LU[i, c]) > abs(LU[p, c]):
                p = i
        if not abs(LU[p, c]) > 1e-10 * scale:
            ok = False
            break
        if p != c:
            for j in range(m):
                LU[c, j], LU[p, j] = LU[p, j], LU[c, j]
            for j in range(ncol):
                X[c, j], X[p, j] = X[p, j], X[c, j]
        for i in range(c + 1, m):
            f = LU[i, c] / LU[c, c]
            for j in range(c, m):
                LU[i, j] -= f * LU[c, j]
            for j in range(ncol):
                X[i, j] -= f * X[c, j]
    if ok:
        for c in range(m - 1, -1, -1):
            for j in range(ncol):
                s = X[c, j]
                for k in range(c + 1, m):
                    s -= LU[c, k] * X[k, j]
                X[c, j] = s / LU[c, c]
        ok = np.all(np.isfinite(X))
    if ok:
        return X, False
    # regularised: (J^R^T J^R + lambda I) X = J^R^T B
    A = JR.T @ JR
    top = 0.0
    for i in range(m):
        top = max(top, A[i, i])
    lam = 1e-9 * top + 1e-300
    for i in range(m):
        A[i, i] += lam
    L = np.zeros((m, m))
    cholesky_into(A, L, lam, lam)          # a pivot below lam (rounding) is taken as lam
    Y = JR.T @ B
    for j in range(ncol):
        y = Y[:, j].copy()
        cholesky_solve_in_place(L, y)
        Y[:, j] = y
    return Y, True


@njit(cache=True)
def line_value(t, p0, u, q, zw, q_start, mid, vmax, amax, chain, Jw, buf):
    """Z(p0 + t u) + TIE_BREAK |p0 + t u - q|^2: the objective along a line of joint
    space. M1 is flat along a line on which its slowest joint does not move; the small
    term picks the shortest correction among equally good ones, so that the step does not
    jump about the flat stretch from one iteration to the next."""
    step2 = 0.0
    for i in range(p0.shape[0]):
        buf[i] = p0[i] + t * u[i]
        step2 += (buf[i] - q[i]) ** 2
    return objective_value(zw, buf, q_start, mid, vmax, amax, chain, Jw) + TIE_BREAK * step2


@njit(cache=True)
def brent_bounded(lo, hi, p0, u, q, zw, q_start, mid, vmax, amax, chain, Jw, buf):
    """Minimise Z(p0 + t u) over t in [lo, hi]: Brent's method (golden sections with
    parabolic interpolation), then the two ends, which are often the optimum when a limit
    is active. Returns (t, Z, evaluations)."""
    golden = 0.5 * (3.0 - np.sqrt(5.0))
    a, b = lo, hi
    x = a + golden * (b - a)
    w = x
    v = x
    fx = line_value(x, p0, u, q, zw, q_start, mid, vmax, amax, chain, Jw, buf)
    fw = fx
    fv = fx
    d = 0.0
    e = 0.0
    evals = 1
    for _ in range(BRENT_MAXITER):
        mid_ab = 0.5 * (a + b)
        tol1 = 1.5e-8 * abs(x) + BRENT_XTOL / 3.0
        tol2 = 2.0 * tol1
        if abs(x - mid_ab) <= tol2 - 0.5 * (b - a):
            break
        use_golden = True
        if abs(e) > tol1:
            r = (x - w) * (fx - fv)
            qq = (x - v) * (fx - fw)
            p = (x - v) * qq - (x - w) * r
            qq = 2.0 * (qq - r)
            if qq > 0.0:
                p = -p
            qq = abs(qq)
            e_old = e
            e = d
            if abs(p) < abs(0.5 * qq * e_old) and p > qq * (a - x) and p < qq * (b - x):
                d = p / qq
                t = x + d
                if t - a < tol2 or b - t < tol2:
                    d = tol1 if x < mid_ab else -tol1
                use_golden = False
        if use_golden:
            e = (b - x) if x < mid_ab else (a - x)
            d = golden * e
        if abs(d) >= tol1:
            t = x + d
        else:
            t = x + (tol1 if d > 0.0 else -tol1)
        ft = line_value(t, p0, u, q, zw, q_start, mid, vmax, amax, chain, Jw, buf)
        evals += 1
        if ft <= fx:
            if t < x:
                b = x
            else:
                a = x
            v, fv = w, fw
            w, fw = x, fx
            x, fx = t, ft
        else:
            if t < x:
                a = t
            else:
                b = t
            if ft <= fw or w == x:
                v, fv = w, fw
                w, fw = t, ft
            elif ft <= fv or v == x or v == w:
                v, fv = t, ft
    for end in (lo, hi):
        fe = line_value(end, p0, u, q, zw, q_start, mid, vmax, amax, chain, Jw, buf)
        evals += 1
        if fe < fx:
            x, fx = end, fe
    return x, fx, evals


@njit(cache=True)
def quadratic_terms(zw, x0, D, q_start, mid):
    """Z(x0 + D dA) = dA^T H dA / 2 + c^T dA + const for the M2 and M3 terms (eqs. 47-48):
    H = 2 (w2 + w3) D^T D, c = 2 D^T (w2 (x0 - q_start) + w3 (x0 - mid))."""
    n, k = D.shape
    wq = zw[T_M2] + zw[T_M3]
    g = np.empty(n)
    for i in range(n):
        g[i] = zw[T_M2] * (x0[i] - q_start[i]) + zw[T_M3] * (x0[i] - mid[i])
    H = np.zeros((k, k))
    c = np.zeros(k)
    for a in range(k):
        for i in range(n):
            c[a] += 2.0 * D[i, a] * g[i]
        for b in range(a + 1):
            acc = 0.0
            for i in range(n):
                acc += D[i, a] * D[i, b]
            H[a, b] = 2.0 * wq * acc
            H[b, a] = H[a, b]
    return H, c


@njit(cache=True)
def hildreth(H, c, C, d):
    """min dA^T H dA / 2 + c^T dA subject to C dA <= d, H positive definite: Hildreth's
    coordinate ascent on the dual (one multiplier per constraint, each maximised exactly in
    turn), which converges to the QP's solution. Returns (feasible, dA)."""
    k = H.shape[0]
    m = C.shape[0]
    # H^-1 by Cholesky
    L = np.zeros((k, k))
    if not cholesky_into(H, L, 0.0, 0.0):
        return False, np.zeros(k)
    Hinv = np.zeros((k, k))
    for col in range(k):
        y = np.zeros(k)
        y[col] = 1.0
        cholesky_solve_in_place(L, y)
        Hinv[:, col] = y
    x_free = -(Hinv @ c)
    viol = C @ x_free - d
    if m == 0 or np.max(viol) <= FEASIBILITY_TOL:
        return True, x_free
    HC = Hinv @ C.T                      # k x m
    P = C @ HC                           # m x m
    e = d - C @ x_free                   # dual: min lam^T P lam / 2 + e^T lam, lam >= 0
    lam = np.zeros(m)
    scale = 1.0 + np.max(np.abs(e))
    for _ in range(HILDRETH_SWEEPS):
        change = 0.0
        for i in range(m):
            if P[i, i] <= 0.0:
                continue
            s = e[i]
            for j in range(m):
                if j != i:
                    s += P[i, j] * lam[j]
            new = max(0.0, -s / P[i, i])
            change = max(change, abs(new - lam[i]) * P[i, i])
            lam[i] = new
        if change <= 1e-14 * scale:
            break
    x = x_free - HC @ lam
    worst = np.max(C @ x - d)
    return worst <= 1e-9 * scale, x


@njit(cache=True)
def interval(C, d, lo, hi):
    """The interval [L, U] of eqs. 25-26 for one free joint: c t <= d for every row; where
    c < 0 the roles of the bounds swap. Empty when L > U."""
    L, U = lo, hi
    for i in range(C.shape[0]):
        c = C[i, 0]
        if c > 1e-15:
            U = min(U, d[i] / c)
        elif c < -1e-15:
            L = max(L, d[i] / c)
        elif d[i] < -FEASIBILITY_TOL:
            return 1.0, 0.0
    return L, U


@njit(cache=True)
def line_interval(C, d, x, u, lo, hi):
    """[tmin, tmax] within [lo, hi] of the t with C (x + t u) <= d."""
    tmin, tmax = lo, hi
    for i in range(C.shape[0]):
        cu = 0.0
        cx = 0.0
        for j in range(x.shape[0]):
            cu += C[i, j] * u[j]
            cx += C[i, j] * x[j]
        slack = max(d[i] - cx, 0.0)
        if cu > 1e-15:
            tmax = min(tmax, slack / cu)
        elif cu < -1e-15:
            tmin = max(tmin, slack / cu)
    return tmin, tmax


@njit(cache=True)
def line_minimum(C, dvec, x, e, D, x0, q, reach, zw, q_start, mid, vmax, amax, chain, Jw,
                 buf):
    """Minimise Z along x + t e (dA space) inside the polytope C dA <= dvec, |t| <= reach:
    Brent on the line's feasible interval. Returns (t, Z)."""
    n, k = D.shape
    lo_t, hi_t = line_interval(C, dvec, x, e, -reach, reach)
    p = x0.copy()
    u = np.zeros(n)
    for i in range(n):
        for b in range(k):
            p[i] += D[i, b] * x[b]
            u[i] += D[i, b] * e[b]
    if hi_t - lo_t <= 1e-12:
        return 0.0, line_value(0.0, p, u, q, zw, q_start, mid, vmax, amax, chain, Jw, buf)
    t, ft, _ = brent_bounded(lo_t, hi_t, p, u, q, zw, q_start, mid, vmax, amax, chain, Jw,
                             buf)
    return t, ft


@njit(cache=True)
def polygon_extent(C, dvec):
    """[min, max] of dA_0 over the polygon C dA <= dvec (two free joints), from its
    vertices: the feasible intersections of two constraint lines. Empty when min > max."""
    m = C.shape[0]
    lo, hi = np.inf, -np.inf
    for a in range(m):
        for b in range(a + 1, m):
            det = C[a, 0] * C[b, 1] - C[a, 1] * C[b, 0]
            if abs(det) < 1e-14:
                continue
            x0 = (dvec[a] * C[b, 1] - C[a, 1] * dvec[b]) / det
            x1 = (C[a, 0] * dvec[b] - dvec[a] * C[b, 0]) / det
            ok = True
            for c in range(m):
                if C[c, 0] * x0 + C[c, 1] * x1 > dvec[c] + 1e-9 * (1.0 + abs(dvec[c])):
                    ok = False
                    break
            if ok:
                lo = min(lo, x0)
                hi = max(hi, x0)
    return lo, hi


@njit(cache=True)
def inner_minimum(t, C, dvec, D, x0, q, zw, q_start, mid, vmax, amax, chain, Jw, buf):
    """min over dA_1 of Z at dA = (t, dA_1), on the feasible interval of dA_1 (exact: eq.
    26's interval with dA_0 fixed). Returns (Z, dA_1)."""
    n = x0.shape[0]
    m = C.shape[0]
    Cc = np.empty((m, 1))
    dd = np.empty(m)
    for a in range(m):
        Cc[a, 0] = C[a, 1]
        dd[a] = dvec[a] - C[a, 0] * t
    L, U = interval(Cc, dd, -np.inf, np.inf)
    if L > U:
        return np.inf, 0.0
    p = np.empty(n)
    u = np.empty(n)
    for i in range(n):
        p[i] = x0[i] + D[i, 0] * t
        u[i] = D[i, 1]
    s, fs, _ = brent_bounded(L, U, p, u, q, zw, q_start, mid, vmax, amax, chain, Jw, buf)
    return fs, s


@njit(cache=True)
def nested_minimum(C, dvec, D, x0, q, zw, q_start, mid, vmax, amax, chain, Jw, buf):
    """Two free joints, Z not quadratic: golden-section search over dA_0 on the polygon's
    extent of min over dA_1 (inner_minimum). M1 is quasi-convex (a max of motion times of
    affine functions of dA), and so is its partial minimum over dA_1: the search is exact
    to its tolerance, where the line methods stall at M1's kinks. Returns (ok, dA)."""
    lo, hi = polygon_extent(C, dvec)
    if lo > hi:
        return False, np.zeros(2)
    golden = 0.5 * (np.sqrt(5.0) - 1.0)
    a, b = lo, hi
    c = b - golden * (b - a)
    d = a + golden * (b - a)
    fc, _ = inner_minimum(c, C, dvec, D, x0, q, zw, q_start, mid, vmax, amax, chain, Jw,
                          buf)
    fd, _ = inner_minimum(d, C, dvec, D, x0, q, zw, q_start, mid, vmax, amax, chain, Jw,
                          buf)
    while b - a > BRENT_XTOL:
        if fc <= fd:
            b, d, fd = d, c, fc
            c = b - golden * (b - a)
            fc, _ = inner_minimum(c, C, dvec, D, x0, q, zw, q_start, mid, vmax, amax, chain,
                                  Jw, buf)
        else:
            a, c, fc = c, d, fd
            d = a + golden * (b - a)
            fd, _ = inner_minimum(d, C, dvec, D, x0, q, zw, q_start, mid, vmax, amax, chain,
                                  Jw, buf)
    t_best = 0.5 * (a + b)
    f_best, s_best = inner_minimum(t_best, C, dvec, D, x0, q, zw, q_start, mid, vmax, amax,
                                   chain, Jw, buf)
    for t in (lo, hi):
        f, s2 = inner_minimum(t, C, dvec, D, x0, q, zw, q_start, mid, vmax, amax, chain,
                              Jw, buf)
        if f < f_best:
            t_best, f_best, s_best = t, f, s2
    out = np.empty(2)
    out[0] = t_best
    out[1] = s_best
    return np.isfinite(f_best), out


@njit(cache=True)
def powell(C, dvec, x, D, x0, q, box, zw, q_start, mid, vmax, amax, chain, Jw, buf):
    """Powell's direction-set method inside the polytope, for a Z that is not quadratic
    (n - 6 > 1): line minimisations along k directions, then along the net move of the
    sweep, which replaces the direction of largest decrease. The net move follows the
    kinks of M1 (a max of motion times), where minimising along the axes alone stalls."""
    k = D.shape[1]
    dirs = np.eye(k)
    x = x.copy()
    reach = 4.0 * box + 1.0
    zero = np.zeros(k)
    _, fz = line_minimum(C, dvec, x, zero, D, x0, q, reach, zw, q_start, mid, vmax, amax,
                         chain, Jw, buf)
    for _ in range(6 * k):
        x_start = x.copy()
        f_start = fz
        biggest = 0.0
        i_big = 0
        for b in range(k):
            t, ft = line_minimum(C, dvec, x, dirs[b], D, x0, q, reach, zw, q_start, mid,
                                 vmax, amax, chain, Jw, buf)
            if ft < fz:
                if fz - ft > biggest:
                    biggest = fz - ft
                    i_big = b
                x += t * dirs[b]
                fz = ft
        move = x - x_start
        norm = np.sqrt(np.sum(move * move))
        if norm > 1e-12:
            move /= norm
            t, ft = line_minimum(C, dvec, x, move, D, x0, q, reach, zw, q_start, mid, vmax,
                                 amax, chain, Jw, buf)
            if ft < fz:
                x += t * move
                fz = ft
            dirs[i_big] = move
        if f_start - fz <= 1e-12 * (1.0 + abs(fz)):
            break
    return x


@njit(cache=True)
def step_problem(J, r, rows, q, lower, upper, limited, box):
    """Step 2, Case 2 (a)-(c): partition J (eq. 18), the constants a and b (eq. 20), and
    the feasible domain of dA (eqs. 23-26). Returns (x0, D, C, dvec, blo, bhi, ridx,
    aidx): q + delta = x0 + D dA, the polytope C dA <= dvec, and the box of dA.

    Beyond the paper, each free correction's self-motion D[:, b] dA_b is bounded by
    ``box``: the trust radius, so that Z is minimised over steps Step 5 can take. Over a
    longer step the linear model of the self-motion is poor, and on panda with M1 the
    optimum of consecutive steps alternated between two far points and stalled."""
    n = q.shape[0]
    m = rows.shape[0]
    k = n - m
    Jm = np.empty((m, n))
    rm = np.empty(m)
    for a in range(m):
        rm[a] = r[rows[a]]
        for j in range(n):
            Jm[a, j] = J[rows[a], j]
    ridx, aidx, _ = select_columns(Jm)                  # (a) partition
    JR = np.empty((m, m))
    rhs = np.empty((m, k + 1))
    for a in range(m):
        for b in range(m):
            JR[a, b] = Jm[a, ridx[b]]
        rhs[a, 0] = rm[a]
        for b in range(k):
            rhs[a, 1 + b] = Jm[a, aidx[b]]
    X, _ = solve_reduced(JR, rhs)                       # (b) a = J_R^-1 r, b = -J_R^-1 J_A
    # q + delta = x0 + D dA, with delta_R = a + b dA (eq. 19) and delta_A = dA
    x0 = q.copy()
    D = np.zeros((n, k))
    for a in range(m):
        x0[ridx[a]] += X[a, 0]
        for b in range(k):
            D[ridx[a], b] = -X[a, 1 + b]
    for b in range(k):
        D[aidx[b], b] = 1.0
    # (c) the polytope C dA <= dvec: eq. 23 on dA (with |dA| <= box), eq. 24 on dR
    n_lim = 0
    for a in range(m):
        if limited[ridx[a]]:
            n_lim += 1
    C = np.zeros((2 * n_lim + 2 * k, k))
    dvec = np.empty(2 * n_lim + 2 * k)
    row = 0
    for a in range(m):
        i = ridx[a]
        if limited[i]:
            for b in range(k):
                C[row, b] = D[i, b]
                C[row + 1, b] = -D[i, b]
            dvec[row] = upper[i] - x0[i]
            dvec[row + 1] = x0[i] - lower[i]
            row += 2
    blo = np.empty(k)
    bhi = np.empty(k)
    for b in range(k):
        i = aidx[b]
        # beyond the paper: the self-motion D[:, b] dA_b is at most ``box`` long
        col = 0.0
        for j in range(n):
            col += D[j, b] * D[j, b]
        bb = box / np.sqrt(col)
        blo[b] = max(lower[i] - q[i], -bb) if limited[i] else -bb
        bhi[b] = min(upper[i] - q[i], bb) if limited[i] else bb
        C[row, b] = 1.0
        dvec[row] = bhi[b]
        C[row + 1, b] = -1.0
        dvec[row + 1] = -blo[b]
        row += 2
    return x0, D, C, dvec, blo, bhi, ridx, aidx


@njit(cache=True)
def partitioned_correction(J, r, rows, q, q_start, lower, upper, limited, box, zw, mid,
                           vmax, amax, chain):
    """delta_NR of Step 2, Case 2 (a)-(e): ``step_problem``'s partition, constants and
    feasible domain, then the optimal dA* for Z (eq. 21) and the assembled correction
    (eq. 19). Returns (ok, delta); ok is False when no dA keeps the whole step within the
    limits (the caller then uses Case 1)."""
    n = q.shape[0]
    x0, D, C, dvec, blo, bhi, _, _ = step_problem(J, r, rows, q, lower, upper, limited, box)
    k = D.shape[1]
    quadratic = zw[T_M1] == 0.0 and zw[T_MANIP] == 0.0
    has_quadratic = zw[T_M2] + zw[T_M3] > 0.0
    Jw = np.empty((6, n))
    buf = np.empty(n)
    dA = np.zeros(k)
    # (d) the optimal dA*
    if k == 1:
        u = D[:, 0].copy()
        L, U = interval(C, dvec, blo[0], bhi[0])
        if L > U:
            return False, np.zeros(n)
        if quadratic:
            H, c = quadratic_terms(zw, x0, D, q_start, mid)
            t = -c[0] / H[0, 0] if H[0, 0] > 0.0 else 0.0
            dA[0] = min(max(t, L), U)
        else:
            t, _, _ = brent_bounded(L, U, x0, u, q, zw, q_start, mid, vmax, amax, chain, Jw,
                                    buf)
            dA[0] = t
    else:
        if has_quadratic:
            H, c = quadratic_terms(zw, x0, D, q_start, mid)
        else:
            H = np.eye(k)
            c = np.zeros(k)
        feasible, dA = hildreth(H, c, C, dvec)
        if not feasible:
            return False, np.zeros(n)
        if not quadratic and k == 2:
            ok2, dA2 = nested_minimum(C, dvec, D, x0, q, zw, q_start, mid, vmax, amax, chain,
                                      Jw, buf)
            if ok2:
                dA = dA2
        elif not quadratic:
            dA = powell(C, dvec, dA, D, x0, q, box, zw, q_start, mid, vmax, amax, chain, Jw,
                        buf)
    # (e) the correction delta = (x0 + D dA) - q
    delta = x0 - q
    for i in range(n):
        for b in range(k):
            delta[i] += D[i, b] * dA[b]
    for i in range(n):
        if not np.isfinite(delta[i]):
            return False, np.zeros(n)
    return True, delta

