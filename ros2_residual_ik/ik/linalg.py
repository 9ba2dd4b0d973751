"""The small dense factorisation the kernels share: Cholesky of a symmetric positive
definite matrix and the two triangular solves after it, in loops (the matrices are at most
7 x 7, where a LAPACK call costs more than the arithmetic)."""
import numpy as np
from numba import njit


@njit(cache=True)
def cholesky_into(A, L, floor, clamp):
    """L L^T = A, the lower triangle of L filled row by row (``L`` may be ``A`` itself: the
    factor then overwrites A's lower triangle). A pivot at or below ``floor`` fails
    (returns False), unless ``clamp`` > 0, which takes its place."""
    m = A.shape[0]
    for i in range(m):
        for j in range(i + 1):
            s = A[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            if i == j:
                if s <= floor:
                    if clamp <= 0.0:
                        return False
                    s = clamp
                L[i, i] = np.sqrt(s)
            else:
                L[i, j] = s / L[j, j]
    return True


@njit(cache=True)
def cholesky_solve_in_place(L, y):
    """y <- (L L^T)^-1 y: the forward, then the backward substitution."""
    m = L.shape[0]
    for i in range(m):
        s = y[i]
        for k in range(i):
            s -= L[i, k] * y[k]
        y[i] = s / L[i, i]
    for i in range(m - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, m):
            s -= L[k, i] * y[k]
        y[i] = s / L[i, i]
