"""``solve``: the complete generalized inverse kinematics of Section IV-D, with what users
need beyond the paper (timeout, random restarts, solve modes, position-only IK, weights)."""
import copy
import enum
import threading
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import IKError, InvalidOptionError, InvalidSeedError, InvalidTargetError, closest
from ..model import kinematics
from ..model.robot import Robot
from ..model.settings import SETTING_NAMES, Settings
from . import kernel_cache, speed_mode, steps
from .objectives import Objective, make_objective
from .residuals import RESIDUALS, ROTVEC, residual
from .seeds import seed_table

MODES = ("speed", "distance", "objective")
RESTART_SEEDS = ("table", "random")
INVERSES = ("auto", "generalized", "partitioned")


class Status(str, enum.Enum):
    CONVERGED = "converged"
    LOCAL_MINIMUM = "local_minimum"
    MAX_ITERATIONS = "max_iterations"
    TIMEOUT = "timeout"
    IN_COLLISION = "in_collision"    # every solution found collides (IKResult.contact)
    INVALID_INPUT = "invalid_input"


_OUTCOME = {steps.CONVERGED: Status.CONVERGED, steps.LOCAL_MINIMUM: Status.LOCAL_MINIMUM,
            steps.MAX_ITERATIONS: Status.MAX_ITERATIONS}


@dataclass
class IKResult:
    """What ``solve`` returns. ``q`` is always within the joint limits (continuous joints
    wrapped to (-pi, pi]); when ``success`` is False it is the best effort found."""

    q: np.ndarray
    success: bool
    status: Status
    iterations: int
    restarts: int
    position_error: float
    orientation_error: float
    elapsed: float
    objective: float | None = None
    message: str = ""
    history: list | None = None  # per iteration: (G, step type) of the returned attempt
    contact: Any = None    # IN_COLLISION: the collision.Contact of the returned solution


def make_settings(robot: Robot, overrides: dict) -> "Settings":
    """Settings from the robot file's ``solver:`` map, then ``overrides``; validated."""
    values = {k: v for k, v in robot.solver_settings.items() if k in SETTING_NAMES}
    unknown = sorted(set(overrides) - SETTING_NAMES)
    if unknown:
        also = f" (also unknown: {', '.join(map(repr, unknown[1:]))})" if unknown[1:] else ""
        raise InvalidOptionError(f"unknown solver option {unknown[0]!r}; "
                                 f"{closest(unknown[0], SETTING_NAMES)}{also}")
    values.update({k: v for k, v in overrides.items() if v is not None or k in (
        "objective", "weights", "tolerances", "epsilon", "random_seed")})
    s = Settings(**values)
    validate(s, robot)
    return s


def _choice(name, value, allowed):
    if value not in allowed:
        raise InvalidOptionError(f"{name}={value!r}; expected one of {', '.join(allowed)}")


def validate(s, robot):
    _choice("residual", s.residual, tuple(RESIDUALS))
    _choice("jacobian", s.jacobian, tuple(steps.JACOBIANS))
    _choice("step_rule", s.step_rule, tuple(steps.STEP_RULES))
    _choice("limit_strategy", s.limit_strategy, tuple(steps.LIMIT_STRATEGIES))
    _choice("mode", s.mode, MODES)
    _choice("restart_seeds", s.restart_seeds, RESTART_SEEDS)
    _choice("inverse", s.inverse, INVERSES)
    for name in ("tolerance", "dstep", "dmax", "nu0", "xi"):
        v = getattr(s, name)
        if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
            raise InvalidOptionError(f"{name} must be a positive number, got {v!r}")
    if not (isinstance(s.timeout, (int, float)) and s.timeout > 0 and np.isfinite(s.timeout)):
        raise InvalidOptionError(f"timeout must be a positive number of seconds, got "
                                 f"{s.timeout!r}")
    if not 0.0 < s.beta < 1.0:
        raise InvalidOptionError(f"beta must lie in (0, 1), got {s.beta!r}")
    if not s.nu_factor > 1.0:
        raise InvalidOptionError(f"nu_factor must be > 1, got {s.nu_factor!r}")
    if s.dstep > s.dmax:
        raise InvalidOptionError("dstep must not exceed dmax")
    if not (isinstance(s.jacobian_refresh, int) and s.jacobian_refresh >= 1):
        raise InvalidOptionError("jacobian_refresh (Broyden: recompute the true Jacobian "
                                 "every m iterations) must be an integer >= 1")
    if not (isinstance(s.max_iterations, int) and s.max_iterations > 0):
        raise InvalidOptionError("max_iterations must be a positive integer")
    if isinstance(s.stall_window, bool) or not isinstance(s.stall_window, int) \
            or s.stall_window < 1:
        raise InvalidOptionError(f"stall_window (iterations an attempt may go without "
                                 f"halving G) must be an integer >= 1, got "
                                 f"{s.stall_window!r}")
    if s.epsilon is not None and not s.epsilon > 0:
        raise InvalidOptionError("epsilon must be > 0")
    for name in ("weights", "tolerances"):
        v = getattr(s, name)
        if v is not None:
            a = np.asarray(v, dtype=float)
            if a.shape != (6,) or not np.all(np.isfinite(a) | (name == "tolerances")) \
                    or np.any(a < 0) or np.any(np.isnan(a)):
                raise InvalidOptionError(f"{name} must be 6 non-negative numbers "
                                         "(x, y, z, rx, ry, rz)")
    if isinstance(s.max_restarts, bool) or not isinstance(s.max_restarts, (int, np.integer)) \
            or s.max_restarts < -1:
        raise InvalidOptionError(f"max_restarts must be an integer >= 0, or -1 for as many "
                                 f"as the timeout allows, got {s.max_restarts!r}")
    v = s.seed_limit_tolerance
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or v < 0:
        raise InvalidOptionError(f"seed_limit_tolerance (how far outside a limit a seed is "
                                 f"clipped rather than refused) must be a finite number "
                                 f">= 0, got {v!r}")
    if s.inverse == "partitioned" and robot.n <= 6:
        raise InvalidOptionError("the partitioned Jacobian (Case 2) needs n > 6 joints")
    if s.inverse == "partitioned" and s.objective is None:
        raise InvalidOptionError("inverse 'partitioned' (Case 2) minimises an objective at "
                                 "each step (eq. 21): give objective= M1, M2, M3, paper, "
                                 "manipulability or a {name: weight} dict")
    v = s.random_seed
    if v is not None and (isinstance(v, bool) or not isinstance(v, (int, np.integer))
                          or not 0 <= v < 2 ** 32):
        raise InvalidOptionError(f"random_seed must be an integer in [0, 2**32), or None, "
                                 f"got {v!r}")
    if s.mode == "objective" and s.objective is None:
        raise InvalidOptionError("mode 'objective' needs an objective")
    objective = make_objective(s.objective, robot)     # refuses unknown names
    if objective is not None and not isinstance(objective, Objective) \
            and use_partitioned(s, robot):
        raise InvalidOptionError(
            "a Python callable objective cannot run inside the compiled Case 2 step; use a "
            "named objective (M1, M2, M3, paper, manipulability, {name: weight}), or "
            "inverse='generalized' to rank Case 1 solutions with the callable in "
            "objective mode")
    if s.residual == "euler" and s.jacobian == "broyden":
        raise InvalidOptionError(
            "residual 'euler' (eq. 5) with jacobian 'broyden': the Euler angles jump "
            "between atan2 branches and are singular at zero tilt, where Broyden's secant "
            "updates (eqs. 12-14) go wrong; use jacobian 'analytic' (mapped to eq. 5's "
            "angle rates) or 'numeric'")
    if not isinstance(s.avoid_collisions, bool):
        raise InvalidOptionError(f"avoid_collisions must be true or false, got "
                                 f"{s.avoid_collisions!r}")
    if s.avoid_collisions and robot.collision is None:
        raise InvalidOptionError(
            f"avoid_collisions: {robot.name} has no collision geometry (a URDF's "
            "<collision> elements, or collision.capsules.<link> in a robot file)")
    if s.step_rule == "levenberg_marquardt" and use_partitioned(s, robot):
        raise InvalidOptionError("Levenberg-Marquardt is a least-squares step; the paper "
                                 "pairs Case 2 with the trust region or the line search")


def use_partitioned(s, robot):
    """Case 2 or Case 1. ``auto`` takes Case 2 on n > 6 joints when there is an objective,
    and in distance mode, where Case 2 minimises M2 (the squared joint distance to the
    seed, eq. 47) at each step."""
    if s.inverse == "auto":
        return robot.n > 6 and (s.objective is not None or s.mode == "distance")
    return s.inverse == "partitioned"


def check_target(T):
    """The target must be a finite 4x4 rigid transform with an orthonormal rotation."""
    try:
        T = np.asarray(T, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidTargetError(f"target is not numeric: {exc}") from exc
    if T.shape != (4, 4):
        raise InvalidTargetError(f"target must be a 4x4 homogeneous transform, got shape "
                                 f"{T.shape}")
    code, value = speed_mode.target_defect(T)
    if code == 1:
        raise InvalidTargetError("target contains NaN or inf")
    if code == 2:
        raise InvalidTargetError(f"target's last row must be [0 0 0 1], got {T[3].tolist()}")
    if code == 3:
        raise InvalidTargetError(f"target rotation is not orthonormal (max |R^T R - I| = "
                                 f"{value:.2e})")
    if code == 4:
        raise InvalidTargetError("target rotation is a reflection (det < 0)")
    return T


def check_seed(robot, seed, tol):
    if seed is None:
        return robot.mid.copy()
    try:
        q = np.array(seed, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise InvalidSeedError(f"seed is not a list of numbers: {exc}") from exc
    if q.shape[0] != robot.n:
        raise InvalidSeedError(f"seed has {q.shape[0]} values; {robot.name} has {robot.n} "
                               f"joints {robot.joint_names}")
    bad = speed_mode.clip_seed(q, robot.lower, robot.upper, robot.limited, tol)
    if bad >= 0:
        if not np.isfinite(q[bad]):
            raise InvalidSeedError(f"seed contains NaN or inf: {q.tolist()}")
        raise InvalidSeedError(
            f"seed outside the joint limits: {robot.joint_names[bad]}={q[bad]:.6g} not in "
            f"[{robot.lower[bad]:.6g}, {robot.upper[bad]:.6g}] (seeds up to {tol:g} outside "
            "are clipped; further out they are refused)")
    return robot.wrap(q) if robot.has_continuous else q


class _Problem:
    """Arrays the compiled kernels need, prepared once per (robot, settings)."""

    def __init__(self, robot, s):
        self.chain = (robot.origins, robot.tip, robot.axes, robot.types,
                      kinematics.workspace(robot.n))
        w = np.ones(6) if s.weights is None else np.asarray(s.weights, dtype=float)
        if s.position_only:
            w = w.copy()
            w[3:] = 0.0
        self.w = w
        self.rows = np.flatnonzero(w > 0).astype(np.int64)
        if self.rows.size == 0:
            raise InvalidOptionError("all residual weights are zero")
        self.kind = RESIDUALS[s.residual]
        self.jacobian = steps.JACOBIANS[s.jacobian]
        self.step_rule = steps.STEP_RULES[s.step_rule]
        self.limit_rule = steps.LIMIT_STRATEGIES[s.limit_strategy]
        p = np.empty(steps.N_PARAMS)
        tol = s.tolerance
        if s.epsilon is not None:
            p[steps.P_EPS] = s.epsilon
        else:
            p[steps.P_EPS] = np.inf if s.tolerances is not None else tol * tol
        # an axis of weight zero does not count in the success test (end-effector frame)
        no_position = not np.any(w[:3] > 0)
        no_rotation = not np.any(w[3:] > 0)
        p[steps.P_TOL_POS] = np.inf if (no_position or s.tolerances is not None) else tol
        p[steps.P_TOL_ROT] = np.inf if (no_rotation or s.tolerances is not None) else tol
        p[steps.P_DSTEP] = s.dstep
        p[steps.P_DMAX] = s.dmax
        p[steps.P_BETA] = s.beta
        p[steps.P_XI] = s.xi
        p[steps.P_NU0] = s.nu0
        p[steps.P_NU_FACTOR] = s.nu_factor
        p[steps.P_H] = 1e-7
        p[steps.P_STALL] = s.stall_window
        p[steps.P_AXES] = 0.0 if s.tolerances is None else 1.0
        if s.tolerances is not None:
            p[steps.P_AXIS_TOL:steps.P_AXIS_TOL + 6] = np.asarray(s.tolerances, float) * w
        self.params = p
        self.tolerances = None if s.tolerances is None else np.asarray(s.tolerances, float)
        self.partitioned = use_partitioned(s, robot)
        self.objective = make_objective(s.objective, robot)
        # Case 2's objective as compiled weights over objectives.TERMS; in distance mode
        # without an objective, M2 (eq. 47): the squared joint distance to the seed
        if isinstance(self.objective, Objective):
            self.zw = self.objective.weights
        elif self.partitioned:
            self.zw = make_objective("M2", robot).weights
        else:
            self.zw = np.zeros(4)
        self.counted = w > 0


def _within_axis_tolerances(robot, q, T, tolerances, counted):
    """Per-axis check: |position residual| and |rotation vector| in the end-effector
    frame, on the axes that count (weight > 0)."""
    Ta = robot.fk(q)
    r = np.empty(6)
    residual(np.ascontiguousarray(Ta[:3, :3]), np.ascontiguousarray(Ta[:3, 3]),
             np.ascontiguousarray(T[:3, :3]), np.ascontiguousarray(T[:3, 3]), ROTVEC, r)
    return bool(np.all((np.abs(r) <= tolerances) | ~counted))


# Case 2: self-motion steps after convergence, each followed by re-convergence, while Z
# keeps falling (steps.solve_attempt)
POLISH_ROUNDS = 8
# objective and distance modes: restarts cycle through starts near the best solution so far
# (moved along its self-motion manifold, the null space of J, by N(0, SELF_MOTION_SPREAD^2)
# per null-space coordinate), near the seed (distance mode only: N(seed, sigma^2) with
# sigma = min(SEED_SPREAD, a quarter of the joint's range)), and uniform within the limits
# (other branches). In bench runs of 200 targets the seed's neighbourhood lowered the mean
# joint distance by 1-4 % on panda, iiwa14 and seed_7dof.
SELF_MOTION_SPREAD = 0.5
SEED_SPREAD = 1.0


class _Starts:
    """Speed mode's restart starts, in order (README, "Speed from any seed"): ``first``
    (mid-limits, when a table sample went before it), the seed table's samples whose tips
    are nearest the target (``SeedTable.restart_order``: the middle part's and the whole
    range's in turn), then joint vectors uniform within the limits. Distance and
    objective modes draw their "uniform" starts from here too, so they try every start
    speed mode would, in the same order."""

    def __init__(self, robot, table, Rt, pt, random_seed, first=None, nearest=None):
        self.robot, self.table, self.Rt, self.pt = robot, table, Rt, pt
        self.random_seed = random_seed
        self.queue = [] if first is None else [first]
        self.nearest = nearest     # table indices still to try; None: not searched yet
        self._seeded = False
        self._local = None

    @property
    def local(self) -> np.random.Generator:
        """The modes' neighbourhood stream, apart from the uniform starts' stream."""
        if self._local is None:
            self._local = np.random.default_rng(
                np.random.SeedSequence(self.random_seed).spawn(1)[0])
        return self._local

    def next(self) -> np.ndarray:
        if self.queue:
            return self.queue.pop(0)
        if self.table is not None:
            if self.nearest is None:
                self.nearest = self.table.restart_order(self.Rt, self.pt)
            if self.nearest:
                return self.table.all_q[self.nearest.pop(0)].copy()
        if not self._seeded and self.random_seed is not None:
            speed_mode.seed_uniform(self.random_seed)
        self._seeded = True     # the compiled speed-mode solve draws the same sequence
        return speed_mode.draw_uniform(self.robot._draw_low, self.robot._draw_span)


def _restart_seed(robot, problem, best, restarts, starts, mode, q_seed):
    """The start of the next attempt (see SELF_MOTION_SPREAD): ``starts.next()`` in speed
    mode or before anything converged; otherwise the cycle uniform, the best's
    neighbourhood, (the seed's neighbourhood). The neighbourhoods draw from their own
    stream, so distance and objective modes never return a worse answer than speed mode
    given the restarts."""
    cycle = 3 if mode == "distance" else 2
    k = restarts % cycle
    if mode == "speed" or k == 0:
        return starts.next()
    lo = np.where(robot.limited, robot.lower, -np.inf)
    hi = np.where(robot.limited, robot.upper, np.inf)
    if k == 1 and best is not None and robot.n > problem.rows.size:
        q_best = best[1][0]
        J = robot.jacobian(q_best)[problem.rows]
        _, _, Vt = np.linalg.svd(J)
        N = Vt[problem.rows.size:].T
        return np.clip(q_best + N @ starts.local.normal(0.0, SELF_MOTION_SPREAD, N.shape[1]),
                       lo, hi)
    if k == 2:
        sigma = np.where(robot.limited, np.minimum(SEED_SPREAD, 0.25 * (hi - lo)),
                         SEED_SPREAD)
        return np.clip(q_seed + starts.local.normal(0.0, 1.0, robot.n) * sigma, lo, hi)
    return starts.next()


def _status(s, converged, last_outcome, iterations, restarts, G):
    """(Status, message) of a finished solve: TIMEOUT when the deadline, not the restart
    limit, ended a solve without a solution; else the last attempt's outcome."""
    if converged:
        return Status.CONVERGED, f"converged in {iterations} iterations, {restarts} restarts"
    if last_outcome == steps.DEADLINE or (
            s.restarts and (s.max_restarts < 0 or restarts < s.max_restarts)):
        return Status.TIMEOUT, (f"no solution within the {s.timeout * 1e3:g} ms timeout "
                                f"({restarts} restarts); best G = {G:.3g}")
    status = _OUTCOME[last_outcome]
    return status, f"{status.value} after {iterations} iterations; G = {G:.3g}"


_HIST_EMPTY = np.empty(0)
_HIST_EMPTY_I = np.empty(0, dtype=np.int64)


class Solver:
    """The solver for one robot with one set of options: ``Solver(robot, **options)``
    validates the options (the fields of ``Settings``, over the robot file's ``solver:``
    map) and prepares the compiled kernels' arrays once; ``solve`` then costs only the
    iterations. Raises InvalidOptionError on a bad option."""

    def __init__(self, robot: Robot, **options: Any) -> None:
        kernel_cache.ensure_checked()   # before the first kernel loads from numba's cache
        self.robot = robot
        self.options = dict(options)
        self.settings = make_settings(robot, self.options)
        self._problem = _Problem(robot, self.settings)
        self._table = seed_table(robot) if self.settings.restart_seeds == "table" else None
        self._speed_args = self._speed_mode_arguments()
        self._derived: dict = {}   # per-call overrides -> Solver, bounded
        # this Solver's own collision checker (not shared between threads)
        self._checker = robot.collision.checker() if self.settings.avoid_collisions \
            else None

    def with_options(self, **overrides: Any) -> "Solver":
        """A Solver with ``overrides`` applied to these options (validated, kept for reuse)."""
        overrides = {k: v for k, v in overrides.items() if v is not None}
        if not overrides:
            return self
        try:
            key = tuple(sorted(overrides.items()))
            hash(key)
        except TypeError:
            return Solver(self.robot, **{**self.options, **overrides})
        solver = self._derived.get(key)
        if solver is None:
            solver = Solver(self.robot, **{**self.options, **overrides})
            if len(self._derived) >= 32:
                self._derived.clear()
            self._derived[key] = solver
        return solver

    def _speed_mode_arguments(self):
        """The compiled speed-mode solve's fixed arguments, or None when this Solver needs
        the Python loop: distance and objective modes, Case 2, per-axis tolerances,
        history, a callable objective."""
        robot, s, p = self.robot, self.settings, self._problem
        if s.mode != "speed" or p.partitioned or p.tolerances is not None or s.history:
            return None
        t = self._table
        split = 0
        if t is not None:
            table = (t.all_q, t.all_positions, t.all_rotations)
            split = t.split
            weight, swap, mid_p, mid_R = t.weight, t.swap_factor, t.mid_position, \
                t.mid_rotation
        else:
            table = (np.empty((0, robot.n)), np.empty((0, 3)), np.empty((0, 9)))
            weight, swap, mid_p, mid_R = 0.0, 0.0, np.zeros(3), np.eye(3)
        origins, tip, axes, types, _ = p.chain
        return speed_mode.pack(
            s.seed_limit_tolerance, p.w, p.rows, p.kind, robot.lower, robot.upper,
            p.jacobian, p.step_rule, p.limit_rule, s.max_iterations, s.jacobian_refresh,
            p.params, p.zw, robot.mid, robot.max_velocity, robot.max_acceleration, weight,
            swap, mid_p, mid_R, robot._draw_low, robot._draw_span,
            s.max_restarts if s.restarts else 0,
            -1 if s.random_seed is None else int(s.random_seed), split, robot.limited,
            origins, tip, axes, types, *table)

    def _solve_speed_mode(self, target, seed, t0):
        """Speed mode in one compiled call (speed_mode.solve); the Python checks run only
        to name a defect the compiled checks found."""
        robot, s = self.robot, self.settings
        # a C-contiguous float 4x4, so that no other layout compiles a second kernel
        T = np.ascontiguousarray(target) if type(target) is np.ndarray \
            and target.dtype == np.float64 and target.shape == (4, 4) \
            else np.ascontiguousarray(check_target(target))
        if seed is None:
            q_seed = robot.mid
        elif type(seed) is np.ndarray and seed.shape == robot.mid.shape \
                and seed.dtype == np.float64 and seed.flags.c_contiguous:
            q_seed = seed      # the compiled solve clips (and wraps) a copy
        else:
            try:
                q_seed = np.array(seed, dtype=float).reshape(-1)
            except (TypeError, ValueError):
                q_seed = None
            if q_seed is None or q_seed.shape[0] != robot.n:
                check_seed(robot, seed, s.seed_limit_tolerance)     # raises
        q = np.empty(robot.n)
        code, _, outcome, iterations, restarts, G, angle, perr = speed_mode.solve(
            T, q_seed, seed is not None, t0 + s.timeout, *self._speed_args, q)
        if code != speed_mode.OK:
            check_target(T)
            check_seed(robot, seed, s.seed_limit_tolerance)
            raise AssertionError(f"speed_mode.solve reported {code}; the checks passed")
        if outcome == steps.CONVERGED:      # _status's message, without its call
            status, message = Status.CONVERGED, \
                f"converged in {iterations} iterations, {restarts} restarts"
        else:
            status, message = _status(s, False, outcome, iterations, restarts, G)
        objective = None
        if self._problem.objective is not None:
            objective = self._problem.objective(
                q, check_seed(robot, seed, s.seed_limit_tolerance))
        # positional: the fields' order (a keyword call costs ~0.2 us more); the errors
        # come back from the compiled call as Python floats
        return IKResult(q, status is Status.CONVERGED, status, iterations, restarts, perr,
                        angle, time.perf_counter() - t0, objective, message)

    def warmup(self) -> None:
        """Compile (or load from numba's cache) the kernels, so that the first timed solve
        does not pay for it."""
        self.solve(self.robot.fk(self.robot.mid), seed=self.robot.mid)

    def solve(self, target, seed=None, **overrides: Any) -> IKResult:
        """Inverse kinematics for the 4x4 ``target`` pose in the base frame, from ``seed``
        (default: the middle of the limits). ``overrides`` change options for this call.
        Raises InvalidTargetError, InvalidSeedError or InvalidOptionError on bad input.

        The first solve in a process loads the compiled kernels (numba's cache, about
        0.5 s; the first compile on a new machine about a minute) before its clock starts."""
        if not _kernels_loaded:
            _load_kernels(self.robot)
        t0 = time.perf_counter()
        if overrides:
            return self.with_options(**overrides)._solve(target, seed, t0)
        if self._speed_args is not None and self._checker is None:
            return self._solve_speed_mode(target, seed, t0)
        return self._solve(target, seed, t0)

    def _solve(self, target, seed, t0):
        if self._speed_args is None:
            return self._solve_loop(target, seed, t0)
        result = self._solve_speed_mode(target, seed, t0)
        if self._checker is None or not result.success:
            return result
        contact = self._checker.contact(result.q)
        if contact is None:
            return result
        # a candidate in collision: the restarts go on in the Python loop, which checks
        # every converged candidate (only this rare case pays for it)
        s = self.settings
        if not s.restarts or s.max_restarts == 0:
            return self._in_collision(result, contact, t0)
        return self._restart_after_collision(target, t0, result, contact)

    def _restart_after_collision(self, T, t0, first, contact):
        """Speed mode after its answer collided: single compiled attempts from starts
        uniform within the limits (other branches, as TRAC-IK restarts from a random seed
        when its solution callback rejects one), each converged one checked, until a
        collision-free one or the deadline."""
        robot, s = self.robot, self.settings
        args = self._speed_args
        fixed_i = args[1].copy()
        fixed_i[6] = 0            # max_restarts: one attempt per call
        fixed_i[7] = -1           # random_seed: the generator goes on as it is
        single = (args[0], fixed_i, args[2])
        T = np.ascontiguousarray(T, dtype=float)
        deadline = t0 + s.timeout
        iterations, restarts = first.iterations, first.restarts
        while (s.max_restarts < 0 or restarts < s.max_restarts) \
                and time.perf_counter() < deadline:
            q0 = speed_mode.draw_uniform(robot._draw_low, robot._draw_span)
            restarts += 1
            q = np.empty(robot.n)
            _, _, outcome, it, _, G, angle, perr = speed_mode.solve(
                T, q0, True, deadline, *single, q)
            iterations += it
            if outcome == steps.CONVERGED and self._checker.contact(q) is None:
                return IKResult(q, True, Status.CONVERGED, iterations, restarts,
                                float(perr), float(angle), time.perf_counter() - t0,
                                self._problem.objective(q, q) if self._problem.objective
                                is not None else None,
                                f"converged in {iterations} iterations, {restarts} "
                                "restarts (candidates in collision rejected)")
        first.iterations, first.restarts = iterations, restarts
        return self._in_collision(first, contact, t0)

    def _in_collision(self, result, contact, t0):
        result.success = False
        result.status = Status.IN_COLLISION
        result.contact = contact
        result.message = (f"every solution found within the {self.settings.timeout * 1e3:g}"
                          f" ms timeout collides ({result.restarts} restarts): {contact}")
        result.elapsed = time.perf_counter() - t0
        return result

    def _solve_loop(self, target, seed, t0):
        robot, s, problem = self.robot, self.settings, self._problem
        T = check_target(target)
        q_seed = check_seed(robot, seed, s.seed_limit_tolerance)
        Rt = np.ascontiguousarray(T[:3, :3])
        pt = np.ascontiguousarray(T[:3, 3])
        deadline = t0 + s.timeout      # kept by the kernels too (clock.monotonic)
        starts = _Starts(robot, self._table, Rt, pt, s.random_seed)
        hist_n = s.max_iterations + 1 if s.history else 0
        best = None        # (score, record) of the best converged solution
        fallback = None    # lowest-G attempt, returned when nothing converges
        iterations = 0
        restarts = 0
        q_start = q_seed
        if seed is None and s.mode == "speed" and s.restarts and s.max_restarts != 0 \
                and self._table is not None:
            q_start = self._table.start_without_seed(Rt, pt, starts)
        checker = self._checker
        collided = None     # (record, Contact) of the first converged candidate that collides
        last_outcome = None
        anytime = s.mode != "speed"
        polish = POLISH_ROUNDS if problem.partitioned else 0
        case2 = steps.CASE2 if problem.partitioned else steps.NO_CASE2
        while True:
            if problem.partitioned and restarts > 0:
                # restarts (beyond the paper) run Case 1 steps, 5-10x cheaper than Case 2's
                # per iteration, and polish a solution with Case 2 self-motion steps
                case2 = steps.CASE1_THEN_POLISH
            hG = np.full(hist_n, np.nan) if hist_n else _HIST_EMPTY
            hS = np.full(hist_n, -1, dtype=np.int64) if hist_n else _HIST_EMPTY_I
            q, outcome, it, G, angle, perr, _ = steps.solve_attempt(
                problem.chain, Rt, pt, problem.w, problem.rows, problem.kind, q_start,
                robot.lower, robot.upper, robot.limited, problem.jacobian, problem.step_rule,
                problem.limit_rule, s.max_iterations, s.jacobian_refresh, problem.params,
                hG, hS, case2, problem.zw, q_seed, robot.mid, robot.max_velocity,
                robot.max_acceleration, polish, deadline)
            iterations += it
            if case2 == steps.CASE2 and outcome in (steps.LOCAL_MINIMUM,
                                                    steps.MAX_ITERATIONS):
                # a failed Case 2 attempt is retried from the same start with Case 1
                # steps, whose solution the Case 2 self-motion steps then polish
                hG2 = np.full(hist_n, np.nan) if hist_n else _HIST_EMPTY
                hS2 = np.full(hist_n, -1, dtype=np.int64) if hist_n else _HIST_EMPTY_I
                retry = steps.solve_attempt(
                    problem.chain, Rt, pt, problem.w, problem.rows, problem.kind, q_start,
                    robot.lower, robot.upper, robot.limited, problem.jacobian,
                    problem.step_rule, problem.limit_rule, s.max_iterations,
                    s.jacobian_refresh, problem.params, hG2, hS2, steps.CASE1_THEN_POLISH,
                    problem.zw, q_seed, robot.mid, robot.max_velocity,
                    robot.max_acceleration, polish, deadline)
                iterations += retry[2]
                if retry[1] == steps.CONVERGED or retry[3] < G:
                    q, outcome, it, G, angle, perr, _ = retry
                    hG, hS = hG2, hS2
            if outcome == steps.CONVERGED and problem.tolerances is not None \
                    and not _within_axis_tolerances(robot, q, T, problem.tolerances,
                                                    problem.counted):
                outcome = steps.LOCAL_MINIMUM
            last_outcome = outcome
            record = (q, outcome, G, angle, perr, (hG, hS, it) if hist_n else None)
            contact = None
            if outcome == steps.CONVERGED and checker is not None:
                contact = checker.contact(robot.wrap(q) if robot.has_continuous else q)
                if contact is not None and collided is None:
                    collided = ((robot.wrap(q),) + record[1:], contact)
            if outcome == steps.CONVERGED and contact is None:
                if robot.has_continuous:
                    q = robot.wrap(q)
                    record = (q,) + record[1:]
                if not anytime:
                    best = (0.0, record)
                    break
                if s.mode == "distance":
                    d = robot.joint_distance(q_seed, q)
                    score = float(d @ d)
                else:
                    score = problem.objective(q, q_seed)
                if best is None or score < best[0]:
                    best = (score, record)
            elif contact is None and (fallback is None or G < fallback[2]):
                fallback = record
            if not s.restarts or (0 <= s.max_restarts <= restarts):
                break
            if time.perf_counter() >= deadline:
                break
            q_start = _restart_seed(robot, problem, best, restarts, starts, s.mode, q_seed)
            restarts += 1
        if best is not None:
            q, outcome, G, angle, perr, hist = best[1]
        elif collided is not None:
            q, outcome, G, angle, perr, hist = collided[0]
        else:
            q, outcome, G, angle, perr, hist = fallback
            q = robot.wrap(q)
        status, message = _status(s, best is not None, last_outcome, iterations, restarts, G)
        history = None
        if hist is not None:
            hG, hS, it = hist
            history = [{"G": float(hG[k]),
                        "step": steps.STEP_NAMES[hS[k]] if hS[k] >= 0 else None}
                       for k in range(min(it + 1, len(hG))) if not np.isnan(hG[k])]
        objective = (problem.objective(q, q_seed) if problem.objective is not None else None)
        elapsed = time.perf_counter() - t0
        result = IKResult(q=q, success=status is Status.CONVERGED, status=status,
                          iterations=iterations, restarts=restarts,
                          position_error=float(perr), orientation_error=float(angle),
                          elapsed=elapsed, objective=objective, message=message,
                          history=history)
        if best is None and collided is not None:
            return self._in_collision(result, collided[1], t0)
        return result


def solve(robot: Robot, target, seed=None, tolerance: float | None = None,
          timeout: float | None = None, **options: Any) -> IKResult:
    """Inverse kinematics of ``robot`` for the 4x4 ``target`` pose in the base frame, in
    one call: ``Solver(robot, tolerance=..., timeout=..., **options).solve(target, seed)``.

    ``seed`` defaults to the middle of the limits. ``tolerance`` bounds the position [m]
    and orientation [rad] errors; ``timeout`` is the wall-clock budget [s]. Other options
    are the fields of ``Settings``. The prepared Solver is kept (``_one_call_solver``), so
    a repeated call costs what ``Solver.solve`` costs.
    """
    if not options and _kernels_loaded:
        # the Solver of this thread's last call, when the call repeats it with the same
        # tolerance and timeout objects; its own solve inlined: this path is what a
        # repeated call costs
        last = _LAST.__dict__.get("call")
        try:
            solver = last[5] if last is not None and last[0] is robot \
                and last[3] is tolerance and last[4] is timeout \
                and last[1] == robot.version and last[2] == robot.solver_settings else None
        except (TypeError, ValueError):   # a solver: map whose values do not compare
            solver = None
        if solver is not None:
            t0 = time.perf_counter()
            if solver._speed_args is not None:
                return solver._solve_speed_mode(target, seed, t0)
            return solver._solve(target, seed, t0)
    key = (type(tolerance), tolerance, type(timeout), timeout)
    if tolerance is not None:
        options["tolerance"] = tolerance
    if timeout is not None:
        options["timeout"] = timeout
    solver = _one_call_solver(robot, options, key)
    entry = _ONE_CALL.__dict__.get(id(robot))
    if entry is not None and (not options or len(options) <= 2 and set(options) <= {
            "tolerance", "timeout"}):
        _LAST.call = (robot, entry[1], entry[2], tolerance, timeout, solver)
    return solver.solve(target, seed)


def warmup(robot: Robot, **options: Any) -> None:
    """Compile (or load from numba's cache) the kernels for ``robot`` with ``options``."""
    _one_call_solver(robot, options).warmup()


# solve()'s prepared Solvers, per thread (a Solver's Python loop has scratch arrays, so a
# thread does not share it), per robot (kept while the robot is unchanged: its version and
# its solver: map), per frozen option set. Per thread: at most _ONE_CALL_ROBOTS robots,
# _ONE_CALL_OPTIONS option sets each; the oldest goes first. _LAST: the thread's last call
# with tolerance and timeout alone, (robot, version, solver: map, tolerance, timeout, Solver)
_ONE_CALL = threading.local()
_LAST = threading.local()
_ONE_CALL_ROBOTS = 8
_ONE_CALL_OPTIONS = 16
_PLAIN = (int, float, str, bool, np.number, np.bool_, type(None))


def _frozen(value):
    """A hashable key of an option value that tells apart what validation tells apart (the
    type goes in: True == 1 but max_restarts=True is refused); TypeError for a value that
    is not kept (arrays, sets, unhashable callables)."""
    if isinstance(value, _PLAIN):
        return type(value), value
    if type(value) in (tuple, list):
        return type(value), tuple(_frozen(v) for v in value)
    if type(value) is dict:
        return dict, tuple(sorted((_frozen(k), _frozen(v)) for k, v in value.items()))
    if callable(value):
        return type(value), value, hash(value)
    raise TypeError(f"not kept: {type(value).__name__}")


def _current(entry, robot) -> bool:
    """Whether a kept entry (robot, version, solver: map, Solvers) is for ``robot`` as it is
    now. The entry holds the robot, so no other object can have its id meanwhile."""
    try:
        return entry[0] is robot and entry[1] == robot.version \
            and bool(entry[2] == robot.solver_settings)
    except (TypeError, ValueError):   # values that do not compare (arrays): rebuild
        return False


def _one_call_solver(robot: Robot, options: dict, fast_key=None) -> "Solver":
    """The kept Solver(robot, **options) of this thread, built (and validated, raising as
    Solver does) when there is none for the robot as it is now; ``fast_key`` is solve()'s
    key for tolerance and timeout alone, when no other option is given."""
    cache = _ONE_CALL.__dict__
    entry = cache.get(id(robot))
    if entry is not None and not _current(entry, robot):
        entry = None
    key = fast_key if fast_key is not None and len(options) <= 2 and \
        set(options) <= {"tolerance", "timeout"} else None
    if key is None:
        try:
            key = ("options", _frozen(options))
        except TypeError:
            return Solver(robot, **options)
    solver = None if entry is None else entry[3].get(key)
    if solver is not None:
        return solver
    solver = Solver(robot, **options)       # raises on a bad option, as before
    if entry is None:
        entry = (robot, robot.version, copy.deepcopy(robot.solver_settings), {})
        cache.pop(id(robot), None)
        while len(cache) >= _ONE_CALL_ROBOTS:
            del cache[next(iter(cache))]
        cache[id(robot)] = entry
    solvers = entry[3]
    while len(solvers) >= _ONE_CALL_OPTIONS:
        del solvers[next(iter(solvers))]
    solvers[key] = solver
    return solver


_kernels_loaded = False


def _load_kernels(robot: Robot) -> None:
    """Load (or compile) every kernel a solve calls, once per process, outside any
    solve's clock: the iteration keeps its deadline itself, so a first solve that spent
    its budget loading code would otherwise time out."""
    global _kernels_loaded
    _kernels_loaded = True
    T = robot.fk(robot.mid)
    options = {"timeout": 60.0, "restarts": False, "step_rule": "trust_region"}
    for extra in ({}, {"objective": "M2"} if robot.n > 6 else None):
        if extra is not None:
            try:
                Solver(robot, **options, **extra).solve(T)
            except IKError:      # the robot file's own settings may not allow it
                pass
