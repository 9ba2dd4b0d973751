"""Residual vector r(q) of eqs. 3-7 and the rotation angle used for the convergence check.

r = (r_x, r_y, r_z, r_phi, r_theta, r_psi): the position residual in the actual end-effector
frame (eq. 4) over an orientation residual of R_e = R_a^T R_t, chosen by ``kind``.
"""
import numpy as np
from numba import njit

XYZ = 0       # eq. 7, x-y-z rotation axes: the skew part of R_e (sin of the angle)
EULER = 1     # eq. 5, Euler angles
YPR = 2       # eq. 6, yaw-pitch-roll angles
ROTVEC = 3    # rotation vector (log map): angle times axis; does not saturate past 90 deg

RESIDUALS = {"xyz": XYZ, "euler": EULER, "ypr": YPR, "rotvec": ROTVEC}


@njit(cache=True)
def relative_rotation(Ra, Rt, Re):
    """R_e = R_a^T R_t; entry (i, j) is the dot product of actual axis i with target axis j."""
    for i in range(3):
        for j in range(3):
            Re[i, j] = Ra[0, i] * Rt[0, j] + Ra[1, i] * Rt[1, j] + Ra[2, i] * Rt[2, j]


@njit(cache=True)
def rotation_angle(Re):
    """Angle of a rotation matrix in [0, pi], accurate near 0 and near pi."""
    s = 0.5 * np.sqrt((Re[2, 1] - Re[1, 2]) ** 2 + (Re[0, 2] - Re[2, 0]) ** 2
                      + (Re[1, 0] - Re[0, 1]) ** 2)
    c = 0.5 * (Re[0, 0] + Re[1, 1] + Re[2, 2] - 1.0)
    return np.arctan2(s, c)


@njit(cache=True)
def rotation_vector(Re, out, offset):
    """Log map of R_e written into out[offset:offset+3]."""
    angle = rotation_angle(Re)
    vx = 0.5 * (Re[2, 1] - Re[1, 2])
    vy = 0.5 * (Re[0, 2] - Re[2, 0])
    vz = 0.5 * (Re[1, 0] - Re[0, 1])
    s = np.sin(angle)
    if angle < 1e-6:
        scale = 1.0 + angle * angle / 6.0
        out[offset], out[offset + 1], out[offset + 2] = vx * scale, vy * scale, vz * scale
    elif angle < np.pi - 1e-4:
        scale = angle / s
        out[offset], out[offset + 1], out[offset + 2] = vx * scale, vy * scale, vz * scale
    else:
        # Near pi the skew part vanishes; take the unit axis u from the symmetric part,
        # R + R^T = 2 cos(angle) I + 2 (1 - cos(angle)) u u^T, from its largest diagonal.
        k = 2.0 * (1.0 - np.cos(angle))      # 4 at pi
        d0, d1, d2 = Re[0, 0], Re[1, 1], Re[2, 2]
        if d0 >= d1 and d0 >= d2:
            x = np.sqrt(max(0.0, (d0 - d1 - d2 + 1.0) / k))
            y = (Re[0, 1] + Re[1, 0]) / (k * x)
            z = (Re[0, 2] + Re[2, 0]) / (k * x)
        elif d1 >= d2:
            y = np.sqrt(max(0.0, (d1 - d0 - d2 + 1.0) / k))
            x = (Re[0, 1] + Re[1, 0]) / (k * y)
            z = (Re[1, 2] + Re[2, 1]) / (k * y)
        else:
            z = np.sqrt(max(0.0, (d2 - d0 - d1 + 1.0) / k))
            x = (Re[0, 2] + Re[2, 0]) / (k * z)
            y = (Re[1, 2] + Re[2, 1]) / (k * z)
        if x * vx + y * vy + z * vz < 0.0:
            x, y, z = -x, -y, -z
        out[offset], out[offset + 1], out[offset + 2] = x * angle, y * angle, z * angle


@njit(cache=True)
def residual(Ra, pa, Rt, pt, kind, r):
    """Fill r (6,) with eq. 3's residual and return the rotation angle of R_e."""
    return residual_into(Ra, pa, Rt, pt, kind, r, np.empty((3, 3)))


@njit(cache=True)
def residual_into(Ra, pa, Rt, pt, kind, r, Re):
    """``residual`` with the caller's 3x3 scratch ``Re``."""
    dx, dy, dz = pt[0] - pa[0], pt[1] - pa[1], pt[2] - pa[2]
    # eq. 4: (n^a, o^a, a^a) . (p^t - p^a)
    for i in range(3):
        r[i] = Ra[0, i] * dx + Ra[1, i] * dy + Ra[2, i] * dz
    relative_rotation(Ra, Rt, Re)
    if kind == XYZ:
        # eq. 7
        r[3] = 0.5 * (Re[2, 1] - Re[1, 2])
        r[4] = 0.5 * (Re[0, 2] - Re[2, 0])
        r[5] = 0.5 * (Re[1, 0] - Re[0, 1])
    elif kind == ROTVEC:
        rotation_vector(Re, r, 3)
    elif kind == EULER:
        # eq. 5 (Z-Y-Z Euler angles of R_e); of the two atan2 branches (phi, phi + 180 deg)
        # take the one with |phi| <= 90 deg, so that the residual is small near the target.
        ax, ay, az = Re[0, 2], Re[1, 2], Re[2, 2]
        if ax * ax + ay * ay < 1e-24:
            phi = 0.0
        else:
            phi = np.arctan2(ay, ax)
            if phi > 0.5 * np.pi:
                phi -= np.pi
            elif phi < -0.5 * np.pi:
                phi += np.pi
        c, s = np.cos(phi), np.sin(phi)
        theta = np.arctan2(c * ax + s * ay, az)
        psi = np.arctan2(-s * Re[0, 0] + c * Re[1, 0], -s * Re[0, 1] + c * Re[1, 1])
        r[3], r[4], r[5] = phi, theta, psi
    else:
        # eq. 6 (yaw-pitch-roll of R_e), stored as rotations about x, y, z so that the rows
        # line up with the Jacobian's angular rows near the solution.
        phi = np.arctan2(Re[1, 0], Re[0, 0])
        c, s = np.cos(phi), np.sin(phi)
        theta = np.arctan2(-Re[2, 0], c * Re[0, 0] + s * Re[1, 0])
        psi = np.arctan2(s * Re[0, 2] - c * Re[1, 2], -s * Re[0, 1] + c * Re[1, 1])
        r[3], r[4], r[5] = psi, theta, phi
    return rotation_angle(Re)
