"""The robot model: a serial chain of revolute, continuous and prismatic joints."""
import threading
from dataclasses import dataclass, field

import numpy as np

from ..errors import ConfigError, EmptyChainError, InvalidSeedError
from . import kinematics

JOINT_TYPES = ("revolute", "continuous", "prismatic")
# A joint without a published jerk limit gets max_jerk = this x max_acceleration [1/s]:
# its acceleration ramps to the limit in 50 ms.
JERK_PER_ACCELERATION = 20.0
_COLLISION_LOCK = threading.Lock()
_UNSET = object()


def wrap_angle(x):
    """Angles wrapped to (-pi, pi]: the shortest turn of a rotation by ``x``."""
    return np.pi - np.mod(np.pi - x, 2 * np.pi)


def rot_x(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def rot_z(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def translation(x=0.0, y=0.0, z=0.0):
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def rpy_matrix(roll, pitch, yaw):
    """Rotation of URDF's fixed-axis roll-pitch-yaw: Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def xyz_rpy_transform(xyz=(0.0, 0.0, 0.0), rpy=(0.0, 0.0, 0.0)):
    T = np.eye(4)
    T[:3, :3] = rpy_matrix(*rpy)
    T[:3, 3] = xyz
    return T


def joint_transform(axis, joint_type, value):
    """The 4x4 motion of one joint at ``value``: a rotation about, or a slide along, axis."""
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    T = np.eye(4)
    if joint_type == "prismatic":
        T[:3, 3] = axis * value
    else:
        K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        T[:3, :3] = np.eye(3) + np.sin(value) * K + (1 - np.cos(value)) * K @ K
    return T


@dataclass
class Joint:
    """One movable joint.

    ``origin`` is the fixed transform from the previous joint's moving frame (or the base)
    to this joint's frame; the joint then rotates about, or slides along, ``axis``.
    A continuous joint has infinite limits.
    """

    name: str
    type: str
    origin: np.ndarray = field(default_factory=lambda: np.eye(4))
    axis: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    lower: float = -np.pi
    upper: float = np.pi
    max_velocity: float = 1.0
    max_acceleration: float = 1.0
    max_jerk: float | None = None   # None: JERK_PER_ACCELERATION * max_acceleration


class Robot:
    """A serial chain with joint limits, velocity, acceleration and jerk limits.

    ``tip`` is the fixed transform from the last joint's moving frame to the tip frame.
    ``version`` counts the assignments to its public attributes (see ``__setattr__``).
    """

    def __init__(self, joints: list[Joint], tip: np.ndarray | None = None,
                 name: str = "robot", base_frame: str = "base_link", tip_frame: str = "tool0",
                 solver_settings: dict | None = None, source: str | None = None):
        if len(joints) == 0:
            raise EmptyChainError("the kinematic chain has no movable joint", "joint_names")
        names = [j.name for j in joints]
        if len(set(names)) != len(names):
            raise ConfigError(f"joint names are not unique: {names}", "joint_names")
        self.name = name
        self.base_frame = base_frame
        self.tip_frame = tip_frame
        self.source = source
        # Defaults for the solver from the parameter file's ``solver:`` map.
        self.solver_settings = dict(solver_settings or {})
        self.joints = list(joints)
        n = len(joints)
        self.origins = np.empty((n, 4, 4))
        self.axes = np.empty((n, 3))
        self.types = np.empty(n, dtype=np.int64)
        self.lower = np.empty(n)
        self.upper = np.empty(n)
        self.max_velocity = np.empty(n)
        self.max_acceleration = np.empty(n)
        self.max_jerk = np.empty(n)
        for i, j in enumerate(joints):
            if j.type not in JOINT_TYPES:
                raise ConfigError(f"joint {j.name!r} has type {j.type!r}; expected one of "
                                  f"{', '.join(JOINT_TYPES)}", "joint_types")
            origin = np.asarray(j.origin, dtype=float)
            axis = np.asarray(j.axis, dtype=float).reshape(-1)
            if origin.shape != (4, 4) or not np.all(np.isfinite(origin)):
                raise ConfigError(f"joint {j.name!r} has a bad origin transform", j.name)
            norm = np.linalg.norm(axis) if axis.shape == (3,) else 0.0
            if not np.isfinite(norm) or norm < 1e-9:
                raise ConfigError(f"joint {j.name!r} has a zero or bad axis {j.axis}", j.name)
            self.origins[i] = origin
            self.axes[i] = axis / norm
            self.types[i] = kinematics.PRISMATIC if j.type == "prismatic" else kinematics.REVOLUTE
            lo, hi = (-np.inf, np.inf) if j.type == "continuous" else (j.lower, j.upper)
            if not (np.isfinite(lo) and np.isfinite(hi)) and j.type != "continuous":
                raise ConfigError(f"joint {j.name!r} needs finite limits", "lower_limits")
            if lo > hi:
                raise ConfigError(f"joint {j.name!r}: lower limit {lo} > upper limit {hi}",
                                  "lower_limits")
            for key, value in (("max_velocity", j.max_velocity),
                               ("max_acceleration", j.max_acceleration)):
                if not (np.isfinite(value) and value > 0):
                    raise ConfigError(f"joint {j.name!r}: {key} must be a finite positive "
                                      f"number, got {value!r}", key)
            self.lower[i], self.upper[i] = lo, hi
            self.max_velocity[i] = j.max_velocity
            self.max_acceleration[i] = j.max_acceleration
            jerk = JERK_PER_ACCELERATION * j.max_acceleration if j.max_jerk is None \
                else j.max_jerk
            if not (np.isfinite(jerk) and jerk > 0):
                raise ConfigError(f"joint {j.name!r}: max jerk must be positive", "max_jerk")
            self.max_jerk[i] = jerk
        self.tip = np.eye(4) if tip is None else np.asarray(tip, dtype=float)
        if self.tip.shape != (4, 4) or not np.all(np.isfinite(self.tip)):
            raise ConfigError("the tip transform must be a finite 4x4 matrix", "tip")
        self.limited = np.isfinite(self.lower)
        self.has_continuous = not bool(np.all(self.limited))
        # Middle of the limits, theta^M of eq. 48 (0 for continuous joints).
        self.mid = np.where(self.limited, 0.5 * (np.where(self.limited, self.lower, 0)
                                                 + np.where(self.limited, self.upper, 0)), 0.0)
        self._J = np.empty((6, n))
        # the box random_q draws from: the limits, (-pi, pi] for continuous joints
        self._draw_low = np.where(self.limited, self.lower, -np.pi)
        self._draw_span = np.where(self.limited, self.upper, np.pi) - self._draw_low
        # () -> CollisionModel | None, set by the robot file's loader (model/config.py)
        self.collision_loader = None
        self._collision = _UNSET

    @property
    def collision(self):
        """The collision model (model/collision.py), built on first use from what the
        robot was loaded with; None when there is no collision geometry."""
        if self._collision is _UNSET:
            with _COLLISION_LOCK:
                if self._collision is _UNSET:
                    loader = self.collision_loader
                    self._collision = loader() if loader is not None else None
        return self._collision

    @collision.setter
    def collision(self, model):
        self._collision = model

    def __setattr__(self, name, value):
        # every assignment to a public attribute, at construction or later, moves
        # ``version`` on: what is prepared from a Robot (solve()'s Solvers, the seed table)
        # is rebuilt when it has changed. Arrays changed in place are not seen; assign new
        # ones. Private attributes (scratch, caches kept on the robot) do not count.
        object.__setattr__(self, name, value)
        if not name.startswith("_"):
            object.__setattr__(self, "version", self.__dict__.get("version", 0) + 1)

    # -- description ---------------------------------------------------------------------
    @property
    def n(self) -> int:
        return len(self.joints)

    @property
    def joint_names(self) -> list[str]:
        return [j.name for j in self.joints]

    @property
    def joint_types(self) -> list[str]:
        return [j.type for j in self.joints]

    def __repr__(self):
        return (f"Robot({self.name!r}, n={self.n}, base_frame={self.base_frame!r}, "
                f"tip_frame={self.tip_frame!r})")

    # -- kinematics ----------------------------------------------------------------------
    def check_q(self, q, what: str = "q") -> np.ndarray:
        q = np.asarray(q, dtype=float).reshape(-1)
        if q.shape[0] != self.n:
            raise InvalidSeedError(f"{what} has {q.shape[0]} values; {self.name} has "
                                   f"{self.n} joints {self.joint_names}")
        if not np.all(np.isfinite(q)):
            raise InvalidSeedError(f"{what} contains NaN or inf: {q.tolist()}")
        return np.ascontiguousarray(q)

    def fk(self, q, all_frames: bool = False) -> np.ndarray:
        """Tip pose T_n(q) of eq. 2 as a 4x4 array; with ``all_frames`` an (n+1, 4, 4)
        array of every joint's moving frame followed by the tip, all in the base frame."""
        q = self.check_q(q)
        if all_frames:
            return kinematics.all_frames(self.origins, self.tip, self.axes, self.types, q)
        R, p = kinematics.fk_jacobian(self.origins, self.tip, self.axes, self.types, q,
                                      self._J, False, False)
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = p
        return T

    def jacobian(self, q, frame: str = "end_effector") -> np.ndarray:
        """Manipulator Jacobian of Appendix I (6 x n, linear rows over angular rows), in the
        end-effector frame (the paper's) or, with ``frame="base"``, in the base frame."""
        if frame not in ("end_effector", "base"):
            raise ValueError("frame must be 'end_effector' or 'base'")
        q = self.check_q(q)
        J = np.empty((6, self.n))
        kinematics.fk_jacobian(self.origins, self.tip, self.axes, self.types, q, J, True,
                               frame == "base")
        return J

    def within_limits(self, q, tol: float = 0.0) -> bool:
        q = np.asarray(q, dtype=float)
        lim = self.limited
        return bool(np.all(q[lim] >= self.lower[lim] - tol)
                    and np.all(q[lim] <= self.upper[lim] + tol))

    def wrap(self, q) -> np.ndarray:
        """Continuous joints wrapped to (-pi, pi]; other joints unchanged (a new array)."""
        q = np.array(q, dtype=float)
        if self.has_continuous:
            if q.ndim == 1 and q.shape[0] == self.n:
                kinematics.wrap_continuous(q, self.limited)
            else:
                c = ~self.limited
                q[..., c] = wrap_angle(q[..., c])
        return q

    def joint_distance(self, q_from, q_to) -> np.ndarray:
        """q_to - q_from per joint, continuous joints by the shortest turn."""
        d = np.asarray(q_to, dtype=float) - np.asarray(q_from, dtype=float)
        c = ~self.limited
        if np.any(c):
            d[c] = wrap_angle(d[c])
        return d

    def unwrap(self, q_from, q_to) -> np.ndarray:
        """q_to with each continuous joint moved to the turn nearest q_from (for motion)."""
        return np.asarray(q_from, dtype=float) + self.joint_distance(q_from, q_to)

    def random_q(self, rng: np.random.Generator) -> np.ndarray:
        """Joint values uniform within the limits ((-pi, pi] for continuous joints)."""
        return self._draw_low + self._draw_span * rng.random(self.n)


def dh_chain(a, alpha, d, theta, joint_types, names, modified=False):
    """Origins and tip of a DH chain.

    Standard DH (eq. 1): A_i = Rz(theta_i + q) Tz(d_i) Tx(a_i) Rx(alpha_i) for a revolute
    joint, Rz(theta_i) Tz(d_i + q) Tx(a_i) Rx(alpha_i) for a prismatic one. Modified (Craig)
    DH: A_i = Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(theta_i) Tz(d_i), with the joint's motion last.
    ``theta`` (revolute) and ``d`` (prismatic) carry the joint zero offsets.
    Returns (origins list, tip transform) with every joint axis along z.
    """
    n = len(names)
    for key, arr in (("dh_a", a), ("dh_alpha", alpha), ("dh_d", d), ("dh_theta", theta),
                     ("joint_types", joint_types)):
        if len(arr) != n:
            raise ConfigError(f"has {len(arr)} entries but there are {n} joints", key)
    origins = []
    if modified:
        for i in range(n):
            origins.append(rot_x(alpha[i]) @ translation(x=a[i]) @ rot_z(theta[i])
                           @ translation(z=d[i]))
        tip = np.eye(4)
    else:
        fixed = [rot_z(theta[i]) @ translation(z=d[i]) @ translation(x=a[i]) @ rot_x(alpha[i])
                 for i in range(n)]
        origins = [np.eye(4)] + fixed[:-1]
        tip = fixed[-1]
    return origins, tip
