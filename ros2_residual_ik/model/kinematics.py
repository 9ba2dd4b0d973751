"""Forward kinematics and the manipulator Jacobian of a serial chain (numba kernels).

A chain is stored as arrays, so that the kernels stay compiled:
``origins[i]`` is the fixed 4x4 transform from joint i-1's moving frame to joint i's
frame, ``axes[i]`` the unit joint axis in that frame, ``types[i]`` 0 for a rotation and 1
for a translation, and ``tip`` the fixed transform from the last moving frame to the tip.
Standard DH (eq. 1), modified DH and URDF chains all reduce to this form.
"""
import numpy as np
from numba import njit

REVOLUTE = 0
PRISMATIC = 1


@njit(cache=True)
def _joint_motion(axis, jtype, q, Rj, pj):
    """Rotation ``Rj`` and translation ``pj`` produced by one joint at value q."""
    if jtype == PRISMATIC:
        for a in range(3):
            pj[a] = axis[a] * q
            for b in range(3):
                Rj[a, b] = 1.0 if a == b else 0.0
        return
    c = np.cos(q)
    s = np.sin(q)
    v = 1.0 - c
    x, y, z = axis[0], axis[1], axis[2]
    # Rodrigues' formula
    Rj[0, 0] = c + x * x * v
    Rj[0, 1] = x * y * v - z * s
    Rj[0, 2] = x * z * v + y * s
    Rj[1, 0] = y * x * v + z * s
    Rj[1, 1] = c + y * y * v
    Rj[1, 2] = y * z * v - x * s
    Rj[2, 0] = z * x * v - y * s
    Rj[2, 1] = z * y * v + x * s
    Rj[2, 2] = c + z * z * v
    pj[0] = 0.0
    pj[1] = 0.0
    pj[2] = 0.0


@njit(cache=True)
def _compose(R, p, Ra, pa, Rout, pout):
    """(Rout, pout) = (R, p) * (Ra, pa); Rout and pout may not alias R or p."""
    for a in range(3):
        pout[a] = p[a] + R[a, 0] * pa[0] + R[a, 1] * pa[1] + R[a, 2] * pa[2]
        for b in range(3):
            Rout[a, b] = R[a, 0] * Ra[0, b] + R[a, 1] * Ra[1, b] + R[a, 2] * Ra[2, b]


@njit(cache=True)
def fk_into(origins, tip, axes, types, q, J, want_jacobian, base_frame, ws):
    """Allocation-free FK and Jacobian; ``ws`` is a workspace from ``workspace(n)``.
    Leaves the tip rotation in ws[0, :3] and its position in ws[0, 3]. The pose is kept in
    scalars (registers) rather than arrays: this loop is the solver's hot path."""
    n = q.shape[0]
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0
    p0, p1, p2 = 0.0, 0.0, 0.0
    for i in range(n):
        o = origins[i]
        # (R, p) <- (R, p) * origin_i
        t0 = p0 + r00 * o[0, 3] + r01 * o[1, 3] + r02 * o[2, 3]
        t1 = p1 + r10 * o[0, 3] + r11 * o[1, 3] + r12 * o[2, 3]
        t2 = p2 + r20 * o[0, 3] + r21 * o[1, 3] + r22 * o[2, 3]
        p0, p1, p2 = t0, t1, t2
        a00 = r00 * o[0, 0] + r01 * o[1, 0] + r02 * o[2, 0]
        a01 = r00 * o[0, 1] + r01 * o[1, 1] + r02 * o[2, 1]
        a02 = r00 * o[0, 2] + r01 * o[1, 2] + r02 * o[2, 2]
        a10 = r10 * o[0, 0] + r11 * o[1, 0] + r12 * o[2, 0]
        a11 = r10 * o[0, 1] + r11 * o[1, 1] + r12 * o[2, 1]
        a12 = r10 * o[0, 2] + r11 * o[1, 2] + r12 * o[2, 2]
        a20 = r20 * o[0, 0] + r21 * o[1, 0] + r22 * o[2, 0]
        a21 = r20 * o[0, 1] + r21 * o[1, 1] + r22 * o[2, 1]
        a22 = r20 * o[0, 2] + r21 * o[1, 2] + r22 * o[2, 2]
        x, y, z = axes[i, 0], axes[i, 1], axes[i, 2]
        # joint axis and origin in the base frame, for the Jacobian
        ws[3 + i, 0, 0] = a00 * x + a01 * y + a02 * z
        ws[3 + i, 0, 1] = a10 * x + a11 * y + a12 * z
        ws[3 + i, 0, 2] = a20 * x + a21 * y + a22 * z
        ws[3 + i, 1, 0] = p0
        ws[3 + i, 1, 1] = p1
        ws[3 + i, 1, 2] = p2
        if types[i] == PRISMATIC:
            p0 += ws[3 + i, 0, 0] * q[i]
            p1 += ws[3 + i, 0, 1] * q[i]
            p2 += ws[3 + i, 0, 2] * q[i]
            r00, r01, r02, r10, r11, r12, r20, r21, r22 = a00, a01, a02, a10, a11, a12, \
                a20, a21, a22
        else:
            c = np.cos(q[i])
            s = np.sin(q[i])
            if x == 0.0 and y == 0.0:
                # rotation about z (every DH joint): only two columns change
                if z < 0.0:
                    s = -s
                r00, r01, r02 = a00 * c + a01 * s, a01 * c - a00 * s, a02
                r10, r11, r12 = a10 * c + a11 * s, a11 * c - a10 * s, a12
                r20, r21, r22 = a20 * c + a21 * s, a21 * c - a20 * s, a22
            else:
                v = 1.0 - c
                # Rodrigues' formula
                b00, b01, b02 = c + x * x * v, x * y * v - z * s, x * z * v + y * s
                b10, b11, b12 = y * x * v + z * s, c + y * y * v, y * z * v - x * s
                b20, b21, b22 = z * x * v - y * s, z * y * v + x * s, c + z * z * v
                r00 = a00 * b00 + a01 * b10 + a02 * b20
                r01 = a00 * b01 + a01 * b11 + a02 * b21
                r02 = a00 * b02 + a01 * b12 + a02 * b22
                r10 = a10 * b00 + a11 * b10 + a12 * b20
                r11 = a10 * b01 + a11 * b11 + a12 * b21
                r12 = a10 * b02 + a11 * b12 + a12 * b22
                r20 = a20 * b00 + a21 * b10 + a22 * b20
                r21 = a20 * b01 + a21 * b11 + a22 * b21
                r22 = a20 * b02 + a21 * b12 + a22 * b22
    o = tip
    Rt = ws[0, :3]
    pt = ws[0, 3]
    pt[0] = p0 + r00 * o[0, 3] + r01 * o[1, 3] + r02 * o[2, 3]
    pt[1] = p1 + r10 * o[0, 3] + r11 * o[1, 3] + r12 * o[2, 3]
    pt[2] = p2 + r20 * o[0, 3] + r21 * o[1, 3] + r22 * o[2, 3]
    for b in range(3):
        Rt[0, b] = r00 * o[0, b] + r01 * o[1, b] + r02 * o[2, b]
        Rt[1, b] = r10 * o[0, b] + r11 * o[1, b] + r12 * o[2, b]
        Rt[2, b] = r20 * o[0, b] + r21 * o[1, b] + r22 * o[2, b]
    if want_jacobian:
        for i in range(n):
            zx, zy, zz = ws[3 + i, 0, 0], ws[3 + i, 0, 1], ws[3 + i, 0, 2]
            if types[i] == PRISMATIC:
                v0, v1, v2 = zx, zy, zz
                w0, w1, w2 = 0.0, 0.0, 0.0
            else:
                dx = pt[0] - ws[3 + i, 1, 0]
                dy = pt[1] - ws[3 + i, 1, 1]
                dz = pt[2] - ws[3 + i, 1, 2]
                v0 = zy * dz - zz * dy
                v1 = zz * dx - zx * dz
                v2 = zx * dy - zy * dx
                w0, w1, w2 = zx, zy, zz
            if base_frame:
                J[0, i], J[1, i], J[2, i] = v0, v1, v2
                J[3, i], J[4, i], J[5, i] = w0, w1, w2
            else:
                for a in range(3):
                    J[a, i] = Rt[0, a] * v0 + Rt[1, a] * v1 + Rt[2, a] * v2
                    J[3 + a, i] = Rt[0, a] * w0 + Rt[1, a] * w1 + Rt[2, a] * w2


@njit(cache=True)
def workspace(n):
    """Scratch for ``fk_into``: three 4x3 blocks, then joint axes and origins."""
    return np.empty((3 + n, 4, 3))


@njit(cache=True)
def fk_jacobian(origins, tip, axes, types, q, J, want_jacobian, base_frame):
    """Tip pose (R, p) of eq. 2 and, when asked, the manipulator Jacobian into ``J``.

    The Jacobian is Appendix I's (eqs. A1-A5): columns d_i (linear) over delta_i (angular),
    in the end-effector frame, or in the base frame when ``base_frame`` is true.
    """
    ws = workspace(q.shape[0])
    fk_into(origins, tip, axes, types, q, J, want_jacobian, base_frame, ws)
    return ws[0, :3].copy(), ws[0, 3].copy()


@njit(cache=True)
def all_frames(origins, tip, axes, types, q):
    """Base-frame poses of every joint's moving frame, then of the tip: (n+1, 4, 4)."""
    n = q.shape[0]
    out = np.zeros((n + 1, 4, 4))
    R = np.eye(3)
    p = np.zeros(3)
    Rt = np.empty((3, 3))
    pt = np.empty(3)
    Rj = np.empty((3, 3))
    pj = np.empty(3)
    for i in range(n):
        _compose(R, p, origins[i, :3, :3], origins[i, :3, 3], Rt, pt)
        _joint_motion(axes[i], types[i], q[i], Rj, pj)
        _compose(Rt, pt, Rj, pj, R, p)
        out[i, :3, :3] = R
        out[i, :3, 3] = p
        out[i, 3, 3] = 1.0
    _compose(R, p, tip[:3, :3], tip[:3, 3], Rt, pt)
    out[n, :3, :3] = Rt
    out[n, :3, 3] = pt
    out[n, 3, 3] = 1.0
    return out


@njit(cache=True)
def wrap_continuous(q, limited):
    """In place: the joints that are not ``limited`` wrapped to (-pi, pi]."""
    for i in range(q.shape[0]):
        if not limited[i]:
            q[i] = np.pi - np.mod(np.pi - q[i], 2.0 * np.pi)
