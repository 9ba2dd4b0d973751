"""``solve``: the complete generalized inverse kinematics of Section IV-D, with what users
need beyond the paper (timeout, random restarts, solve modes, position-only IK, weights)."""
import enum
import time
from dataclasses import dataclass, fields
from typing import Any, Optional

import numpy as np
from numba import njit

from . import kinematics, steps
from .errors import InvalidOptionError, InvalidSeedError, InvalidTargetError
from .objectives import make_objective
from .redundancy import solve_attempt_partitioned
from .residuals import RESIDUALS, ROTVEC, residual
from .fastpath import OK, start, target_defect
from .seeds import NEAREST
from .robot import Robot

MODES = ("speed", "distance", "objective")
RESTART_SEEDS = ("table", "random")
INVERSES = ("auto", "generalized", "partitioned")


class Status(str, enum.Enum):
    CONVERGED = "converged"
    LOCAL_MINIMUM = "local_minimum"
    MAX_ITERATIONS = "max_iterations"
    TIMEOUT = "timeout"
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
    objective: Optional[float] = None
    message: str = ""
    history: Optional[list] = None  # per iteration: (G, step type) of the returned attempt


@dataclass(frozen=True)
class Settings:
    """Solver settings. The defaults are the paper's where it gives them (epsilon = 1e-10 on
    G at the default tolerance, DSTEP, DMAX); beta and xi are not printed in the paper. The
    residual is the one the benchmark measures best, the rotation vector; the paper's eq. 7
    is ``residual="xyz"`` (``paper.PAPER_SETTINGS`` pins it)."""

    tolerance: float = 1e-5           # position [m] and orientation [rad] error bound
    timeout: float = 0.005            # wall-clock budget [s], restarts included
    epsilon: Optional[float] = None   # eq. 41 threshold on G; None: tolerance^2
    residual: str = "rotvec"          # rotvec (best measured) | xyz (eq. 7) | euler (eq. 5)
    #                                   | ypr (eq. 6)
    jacobian: str = "analytic"        # Appendix I | numeric | broyden (eqs. 12-14)
    jacobian_refresh: int = 10        # Broyden: recompute the true Jacobian every m iterations
    step_rule: str = "auto"           # auto | line_search (eqs. 27-30) | trust_region
    #                                   (Steps 3-6) | levenberg_marquardt (Appendix II)
    inverse: str = "auto"             # Step 2 Case 1 "generalized" | Case 2 "partitioned"
    objective: Any = None             # M1 | M2 | M3 | paper | {name: weight} | callable
    limit_strategy: str = "shrink"    # Step 6 step reduction | clamp to the nearest limit
    mode: str = "speed"               # speed | distance | objective
    position_only: bool = False
    weights: Optional[tuple] = None   # per-axis weights of r (x, y, z, rx, ry, rz)
    tolerances: Optional[tuple] = None  # per-axis bounds on |r_i| instead of the norms
    dstep: float = 1e-5               # smallest trust radius (eq. 40)
    dmax: float = 20.0                # largest trust radius
    beta: float = 0.5                 # radius / lambda reduction factor (eq. 40)
    xi: float = 20.0                  # local-minimum test (eq. 34)
    nu0: float = 1e-2                 # Levenberg-Marquardt nu(0) (Appendix II)
    nu_factor: float = 10.0           # Appendix II's xi > 1
    max_iterations: int = 100         # per attempt
    restarts: bool = True             # restarts within the timeout
    restart_seeds: str = "table"      # table: the sampled poses nearest the target first
    #                                   (seeds.py), then random | random: random only
    max_restarts: int = -1            # -1: as many as the timeout allows
    random_seed: Optional[int] = None
    seed_limit_tolerance: float = 1e-3  # seeds this close outside the limits are clipped
    history: bool = False


SETTING_NAMES = {f.name for f in fields(Settings)}


def make_settings(robot: Robot, overrides: dict) -> "Settings":
    """Settings from the robot file's ``solver:`` map, then ``overrides``; validated."""
    values = {k: v for k, v in robot.solver_settings.items() if k in SETTING_NAMES}
    unknown = set(overrides) - SETTING_NAMES
    if unknown:
        raise InvalidOptionError(f"unknown solver option(s) {sorted(unknown)}; known: "
                                 f"{sorted(SETTING_NAMES)}")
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
    _choice("step_rule", s.step_rule, ("auto",) + tuple(steps.STEP_RULES))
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
    if s.inverse == "partitioned" and robot.n <= 6:
        raise InvalidOptionError("the partitioned Jacobian (Case 2) needs n > 6 joints")
    if s.inverse == "partitioned" and s.objective is None:
        raise InvalidOptionError("the partitioned Jacobian (Case 2) minimises an objective "
                                 "(eq. 21); give objective=M1|M2|M3|paper|...")
    if s.mode == "objective" and s.objective is None:
        raise InvalidOptionError("mode 'objective' needs an objective")
    if s.step_rule == "levenberg_marquardt" and use_partitioned(s, robot):
        raise InvalidOptionError("Levenberg-Marquardt is a least-squares step; the paper "
                                 "pairs Case 2 with the trust region or the line search")


def step_rules(s, robot):
    """(step rule of every attempt, of a first attempt from a far seed). ``auto``, Case 1:
    the trust region (Steps 3-6) from a given seed far from the target, which it converges
    from more often; the line search (eqs. 27-30) from near seeds, the seed table's samples
    and random restarts, where it converges as often at a lower cost per iteration (README,
    "Speed from any seed"). Case 2: the trust region, which lowers its objective further."""
    if s.step_rule == "auto":
        if use_partitioned(s, robot):
            return "trust_region", "trust_region"
        return "line_search", "trust_region"
    return s.step_rule, s.step_rule


def use_partitioned(s, robot):
    if s.inverse == "auto":
        return s.objective is not None and robot.n > 6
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
    code, value = target_defect(np.ascontiguousarray(T))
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


@njit(cache=True)
def _clip_seed(q, lower, upper, limited, tol):
    """Clip q into the limits in place; the index of a joint more than tol outside, or -1."""
    for i in range(q.shape[0]):
        if not np.isfinite(q[i]):
            return i
        if limited[i]:
            if q[i] < lower[i] - tol or q[i] > upper[i] + tol:
                return i
            q[i] = min(max(q[i], lower[i]), upper[i])
    return -1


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
    bad = _clip_seed(q, robot.lower, robot.upper, robot.limited, tol)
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
        rule, far_rule = step_rules(s, robot)
        self.step_rule = steps.STEP_RULES[rule]
        self.far_step_rule = steps.STEP_RULES[far_rule]
        self.limit_rule = steps.LIMIT_STRATEGIES[s.limit_strategy]
        p = np.empty(steps.N_PARAMS)
        tol = s.tolerance
        if s.epsilon is not None:
            p[steps.P_EPS] = s.epsilon
        else:
            p[steps.P_EPS] = np.inf if s.tolerances is not None else tol * tol
        p[steps.P_TOL_POS] = np.inf if s.tolerances is not None else tol
        p[steps.P_TOL_ROT] = np.inf if (s.position_only or s.tolerances is not None) else tol
        p[steps.P_DSTEP] = s.dstep
        p[steps.P_DMAX] = s.dmax
        p[steps.P_BETA] = s.beta
        p[steps.P_XI] = s.xi
        p[steps.P_NU0] = s.nu0
        p[steps.P_NU_FACTOR] = s.nu_factor
        p[steps.P_H] = 1e-7
        p[steps.P_AXES] = 0.0 if s.tolerances is None else 1.0
        if s.tolerances is not None:
            p[steps.P_AXIS_TOL:steps.P_AXIS_TOL + 6] = np.asarray(s.tolerances, float) * w
        self.params = p
        self.tolerances = None if s.tolerances is None else np.asarray(s.tolerances, float)
        self.partitioned = use_partitioned(s, robot)
        self.objective = make_objective(s.objective, robot)


def _within_axis_tolerances(robot, q, T, tolerances):
    """Per-axis check: |position residual| and |rotation vector| in the end-effector frame."""
    Ta = robot.fk(q)
    r = np.empty(6)
    residual(np.ascontiguousarray(Ta[:3, :3]), np.ascontiguousarray(Ta[:3, 3]),
             np.ascontiguousarray(T[:3, :3]), np.ascontiguousarray(T[:3, 3]), ROTVEC, r)
    return bool(np.all(np.abs(r) <= tolerances))


_HIST_EMPTY = np.empty(0)
_HIST_EMPTY_I = np.empty(0, dtype=np.int64)
_NO_TABLE_Q = np.empty((0, 1))
_NO_TABLE_P = np.empty((0, 3))
_NO_TABLE_R = np.empty((0, 9))


class Solver:
    """The solver for one robot with one set of options: ``Solver(robot, **options)``
    validates the options (the fields of ``Settings``, over the robot file's ``solver:``
    map) and prepares the compiled kernels' arrays once; ``solve`` then costs only the
    iterations. Raises InvalidOptionError on a bad option."""

    def __init__(self, robot: Robot, **options: Any) -> None:
        self.robot = robot
        self.options = dict(options)
        self.settings = make_settings(robot, self.options)
        self._problem = _Problem(robot, self.settings)
        self._derived: dict = {}   # per-call overrides -> Solver, bounded
        # Restarts start from the sampled configurations nearest the target (seeds.py).
        self._table = robot.seed_table if (self.settings.restarts and
                                           self.settings.restart_seeds == "table") else None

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

    def warmup(self) -> None:
        """Compile (or load from numba's cache) the kernels, so that the first timed solve
        does not pay for it."""
        self.solve(self.robot.fk(self.robot.mid), seed=self.robot.mid)

    def solve(self, target, seed=None, **overrides: Any) -> IKResult:
        """Inverse kinematics for the 4x4 ``target`` pose in the base frame, from ``seed``
        (default: the middle of the limits). ``overrides`` change options for this call.
        Raises InvalidTargetError, InvalidSeedError or InvalidOptionError on bad input."""
        t0 = time.perf_counter()
        if overrides:
            return self.with_options(**overrides)._solve(target, seed, t0)
        return self._solve(target, seed, t0)

    def _seed(self, seed):
        """The seed as a fresh float array of the robot's length (mid-limits when None);
        the compiled start checks its values."""
        robot = self.robot
        if seed is None:
            return robot.mid.copy()
        try:
            q = np.array(seed, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            check_seed(robot, seed, self.settings.seed_limit_tolerance)  # raises
        if q.shape[0] != robot.n:
            check_seed(robot, seed, self.settings.seed_limit_tolerance)  # raises
        return q

    def _solve(self, target, seed, t0):
        robot, s, problem = self.robot, self.settings, self._problem
        try:
            T = np.ascontiguousarray(target, dtype=float)
        except (TypeError, ValueError):
            T = None
        if T is None or T.shape != (4, 4):
            check_target(target)  # raises the named error
        q_seed = self._seed(seed)
        deadline = t0 + s.timeout
        rng = None
        hist_n = s.max_iterations + 1 if s.history else 0
        hG = np.full(hist_n, np.nan) if hist_n else _HIST_EMPTY
        hS = np.full(hist_n, -1, dtype=np.int64) if hist_n else _HIST_EMPTY_I
        table = self._table
        # seeds.plan tells a far seed from a near one, for the first attempt's step rule.
        # Without a seed, in speed mode, the start may be the seed table's sample nearest
        # the target instead of mid-limits. A given seed is always tried first: from it, a
        # redundant arm stays on the branch and self-motion near the seed, as tracking
        # needs. The first attempt runs in the same compiled call as the checks.
        use_plan = table is not None
        search = seed is None and s.mode == "speed" and s.max_restarts != 0
        nearest = np.empty(NEAREST, dtype=np.int64)
        Rt = np.empty((3, 3))
        pt = np.empty(3)
        tq, tpos, trot = (table.q, table.positions, table.rotations) if table is not None \
            else (_NO_TABLE_Q, _NO_TABLE_P, _NO_TABLE_R)
        origins, tip, axes, types, ws = problem.chain
        code, value, swapped, q, outcome, it, G, angle, perr = start(
            T, q_seed, robot.lower, robot.upper, robot.limited, s.seed_limit_tolerance,
            origins, tip, axes, types, ws, problem.w, problem.rows, problem.kind,
            problem.jacobian, problem.step_rule, problem.far_step_rule, problem.limit_rule,
            s.max_iterations,
            s.jacobian_refresh, problem.params, tq, tpos, trot,
            table.weight if table is not None else 0.0,
            table.gate if table is not None else 0.0,
            table.swap_factor if table is not None else 0.0, use_plan, search, nearest,
            not problem.partitioned, Rt, pt, hG, hS)
        if code != OK:
            check_target(T)
            check_seed(robot, seed, s.seed_limit_tolerance)
            raise AssertionError(f"start() reported {code} but the checks passed")
        if not search or nearest[0] == -2:
            nearest = None  # searched on the first restart, if there is one
        attempted = not problem.partitioned  # the first attempt ran in start()
        q_start = q
        best = None        # (score, record) of the best converged solution
        fallback = None    # lowest-G attempt, returned when nothing converges
        iterations = 0
        restarts = 0
        last_outcome = None
        max_iter = s.max_iterations
        per_iteration = 0.0      # measured cost of one iteration [s], to respect the deadline
        t_attempt = t0
        while True:
            if attempted:
                attempted = False
            else:
                t_attempt = time.perf_counter()
                if restarts:
                    hG = np.full(hist_n, np.nan) if hist_n else _HIST_EMPTY
                    hS = np.full(hist_n, -1, dtype=np.int64) if hist_n else _HIST_EMPTY_I
                if problem.partitioned:
                    q, outcome, it, G, angle, perr = solve_attempt_partitioned(
                        robot, problem, s, Rt, pt, q_start, q_seed, hG, hS, max_iter)
                else:
                    q, outcome, it, G, angle, perr = steps.solve_attempt(
                        problem.chain, Rt, pt, problem.w, problem.rows, problem.kind,
                        q_start, robot.lower, robot.upper, robot.limited, problem.jacobian,
                        problem.step_rule, problem.limit_rule, max_iter,
                        s.jacobian_refresh, problem.params, hG, hS)
            iterations += it
            if it > 0:
                cost = (time.perf_counter() - t_attempt) / it
                per_iteration = cost if per_iteration == 0.0 else 0.5 * (per_iteration + cost)
            last_outcome = outcome
            if outcome == steps.CONVERGED and problem.tolerances is not None:
                if not _within_axis_tolerances(robot, q, T, problem.tolerances):
                    outcome = last_outcome = steps.LOCAL_MINIMUM
            record = (q, outcome, G, angle, perr, (hG, hS, it) if hist_n else None)
            if outcome == steps.CONVERGED:
                if robot.has_continuous:
                    q = robot.wrap(q)
                    record = (q,) + record[1:]
                if s.mode == "speed":
                    best = (0.0, record)
                    break
                if s.mode == "distance":
                    d = robot.joint_distance(q_seed, q)
                    score = float(d @ d)
                else:
                    score = problem.objective(q, q_seed)
                if best is None or score < best[0]:
                    best = (score, record)
            elif fallback is None or G < fallback[2]:
                fallback = record
            if not s.restarts or (0 <= s.max_restarts <= restarts):
                break
            # the next attempt gets only the iterations that fit in the time left
            left = deadline - time.perf_counter()
            max_iter = s.max_iterations if per_iteration == 0.0 else \
                min(s.max_iterations, int(left / per_iteration))
            if left <= 0.0 or max_iter < 1:
                break
            # restarts: the seed (when a table sample went first), the table's samples
            # nearest the target, then random joint vectors
            restarts += 1
            if nearest is None and table is not None:
                nearest = table.nearest(Rt, pt)
            if swapped and restarts == 1:
                q_start = q_seed
            elif nearest is not None and restarts <= nearest.shape[0]:
                q_start = table.q[nearest[restarts - 1]].copy()
            else:
                if rng is None:
                    rng = np.random.default_rng(s.random_seed)
                q_start = robot.random_q(rng)
        elapsed = time.perf_counter() - t0
        if best is not None:
            q, outcome, G, angle, perr, hist = best[1]
            status = Status.CONVERGED
            message = f"converged in {iterations} iterations, {restarts} restarts"
        else:
            q, outcome, G, angle, perr, hist = fallback
            q = robot.wrap(q)
            if s.restarts and (s.max_restarts < 0 or restarts < s.max_restarts):
                status = Status.TIMEOUT
                message = (f"no solution within the {s.timeout * 1e3:g} ms timeout "
                           f"({restarts} restarts); best G = {G:.3g}")
            else:
                status = _OUTCOME[last_outcome]
                message = f"{status.value} after {iterations} iterations; G = {G:.3g}"
        history = None
        if hist is not None:
            hG, hS, it = hist
            history = [{"G": float(hG[k]),
                        "step": steps.STEP_NAMES[hS[k]] if hS[k] >= 0 else None}
                       for k in range(min(it + 1, len(hG))) if not np.isnan(hG[k])]
        objective = (problem.objective(q, q_seed) if problem.objective is not None else None)
        return IKResult(q=q, success=status is Status.CONVERGED, status=status,
                        iterations=iterations, restarts=restarts, position_error=float(perr),
                        orientation_error=float(angle), elapsed=elapsed, objective=objective,
                        message=message, history=history)


def solve(robot: Robot, target, seed=None, tolerance: Optional[float] = None,
          timeout: Optional[float] = None, **options: Any) -> IKResult:
    """Inverse kinematics of ``robot`` for the 4x4 ``target`` pose in the base frame, in
    one call: ``Solver(robot, tolerance=..., timeout=..., **options).solve(target, seed)``.

    ``seed`` defaults to the middle of the limits. ``tolerance`` bounds the position [m]
    and orientation [rad] errors; ``timeout`` is the wall-clock budget [s]. Other options
    are the fields of ``Settings``. For many solves with the same options, hold a
    ``Solver``: it validates and prepares once.
    """
    if tolerance is not None:
        options["tolerance"] = tolerance
    if timeout is not None:
        options["timeout"] = timeout
    return Solver(robot, **options).solve(target, seed)


def warmup(robot: Robot, **options: Any) -> None:
    """Compile (or load from numba's cache) the kernels for ``robot`` with ``options``."""
    Solver(robot, **options).warmup()
