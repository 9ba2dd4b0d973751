"""Objectives Z = f(q) of eq. 21 for the redundant case: M1, M2, M3 (eqs. 46-48) and their
weighted sums (eq. 45), compiled, so that Case 2's minimisation runs inside the compiled
iteration. Beyond the paper: ``manipulability``, Z = -sqrt(det(J J^T)) (Yoshikawa's
measure, TRAC-IK's Manip1), for comparison with TRAC-IK.

A named objective is a weight vector over the four terms (``TERMS``); ``Objective`` holds
it with the robot's arrays and is called as ``Z(q, q_start)``. A Python callable is
accepted too, but only where it runs in Python: to rank Case 1 solutions in objective
mode (the solver refuses it for Case 2)."""
from collections.abc import Callable
from typing import Any

import numpy as np
from numba import njit

from ..errors import InvalidOptionError
from ..model import kinematics
from . import kernel_cache
from .linalg import cholesky_into

# eq. 45 of the paper's example: Z = 0.5 M1 + 0.3 M2 + 0.2 M3
PAPER_WEIGHTS = {"M1": 0.5, "M2": 0.3, "M3": 0.2}
TERMS = ("M1", "M2", "M3", "MANIPULABILITY")
T_M1, T_M2, T_M3, T_MANIP = range(4)


@njit(cache=True)
def motion_time(d, vmax, amax):
    """Time tau of eq. 46 to move |d| from rest to rest: trapezoidal velocity profile when
    the move reaches vmax, triangular otherwise."""
    d = abs(d)
    if d >= vmax * vmax / amax:
        return d / vmax + vmax / amax
    return 2.0 * np.sqrt(d / amax)


@njit(cache=True)
def manipulability(chain, q, J):
    """sqrt(det(J J^T)) of the 6 x n manipulator Jacobian at q (0 when singular), by a
    Cholesky factorisation of J J^T: the product of its diagonal."""
    origins, tip, axes, types, ws = chain
    n = q.shape[0]
    kinematics.fk_into(origins, tip, axes, types, q, J, True, False, ws)
    m = J.shape[0]
    A = np.empty((m, m))
    for a in range(m):
        for b in range(a + 1):
            acc = 0.0
            for j in range(n):
                acc += J[a, j] * J[b, j]
            A[a, b] = acc
            A[b, a] = acc
    if not cholesky_into(A, A, 0.0, 0.0):      # in place
        return 0.0
    w = 1.0
    for i in range(m):
        w *= A[i, i]
    return w


@njit(cache=True)
def objective_value(zw, q, q_start, mid, vmax, amax, chain, J):
    """Z(q) = zw . (M1, M2, M3, -manipulability): eq. 45 with the terms of eqs. 46-48.
    ``J`` is 6 x n scratch for the manipulability term."""
    z = 0.0
    if zw[T_M1] != 0.0:
        m1 = 0.0
        for i in range(q.shape[0]):
            m1 = max(m1, motion_time(q[i] - q_start[i], vmax[i], amax[i]))   # eq. 46
        z += zw[T_M1] * m1
    if zw[T_M2] != 0.0 or zw[T_M3] != 0.0:
        m2 = 0.0
        m3 = 0.0
        for i in range(q.shape[0]):
            m2 += (q[i] - q_start[i]) ** 2      # eq. 47
            m3 += (q[i] - mid[i]) ** 2          # eq. 48
        z += zw[T_M2] * m2 + zw[T_M3] * m3
    if zw[T_MANIP] != 0.0:
        z -= zw[T_MANIP] * manipulability(chain, q, J)
    return z


class Objective:
    """A named objective bound to a robot: ``Z(q, q_start)`` through the compiled kernel.
    ``weights`` are over ``TERMS``; ``quadratic`` is True when Z is M2/M3 only."""

    def __init__(self, name: str, weights: np.ndarray, robot) -> None:
        kernel_cache.ensure_checked()   # its kernels call kinematics' and linalg's
        self.name = name
        self.weights = np.asarray(weights, dtype=float)
        self.quadratic = self.weights[T_M1] == 0.0 and self.weights[T_MANIP] == 0.0
        self._robot = robot
        self._J = np.empty((6, robot.n))
        self._chain = (robot.origins, robot.tip, robot.axes, robot.types,
                       kinematics.workspace(robot.n))

    def __call__(self, q, q_start) -> float:
        r = self._robot
        return float(objective_value(self.weights, np.ascontiguousarray(q, dtype=float),
                                     np.ascontiguousarray(q_start, dtype=float), r.mid,
                                     r.max_velocity, r.max_acceleration, self._chain,
                                     self._J))

    def __repr__(self) -> str:
        return f"Objective({self.name!r})"


def _weights_of(spec: dict) -> np.ndarray:
    if not spec:
        raise InvalidOptionError("objective dict is empty; give {name: weight} with names "
                                 "from M1, M2, M3, manipulability")
    w = np.zeros(len(TERMS))
    for name, weight in spec.items():
        key = str(name).upper()
        if key not in TERMS:
            raise InvalidOptionError(f"objective term {name!r} is not M1, M2, M3 or "
                                     "manipulability")
        try:
            weight = float(weight)
        except (TypeError, ValueError):
            raise InvalidOptionError(f"objective weight of {name} must be a number, got "
                                     f"{weight!r}") from None
        if not np.isfinite(weight) or weight < 0:
            raise InvalidOptionError(f"objective weight of {name} must be >= 0, got "
                                     f"{weight!r}")
        w[TERMS.index(key)] += weight
    if not np.any(w > 0):
        raise InvalidOptionError("objective weights are all zero")
    return w


def make_objective(spec: Any, robot) -> Callable | None:
    """Z(q, q_start) from a name ('M1', 'M2', 'M3', 'paper', 'manipulability'), a
    {name: weight} dict (eq. 45), or a user callable ``f(q, q_start) -> float`` (returned
    as is). None gives None."""
    if spec is None:
        return None
    if callable(spec):
        return spec
    if isinstance(spec, str):
        key = spec.upper()
        if key == "PAPER":
            return Objective("paper", _weights_of(PAPER_WEIGHTS), robot)
        if key in TERMS:
            return Objective(spec, _weights_of({key: 1.0}), robot)
        raise InvalidOptionError(f"objective {spec!r} is not one of M1, M2, M3, paper, "
                                 "manipulability, a {name: weight} dict or a callable")
    if isinstance(spec, dict):
        return Objective(str(spec), _weights_of(spec), robot)
    raise InvalidOptionError(f"objective {spec!r} is not a name, a dict or a callable")
