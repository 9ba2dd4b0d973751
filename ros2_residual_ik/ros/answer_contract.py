"""The answer contract: the rules every SolveIK answer is held to, from the request alone
(docs/node.md, Error codes), whatever path in the node produced it.

``allowed_codes`` gives the codes a request may be answered with (one per defect, or
SUCCESS / NO_IK_SOLUTION for a sound one); ``answer_problems`` checks one answer: a
documented and allowed code, a SUCCESS that reaches the request's own pose by the oracle's
FK (``oracle.pose_matrix`` of the raw message), every joint within its limits, and a
published trajectory that a controller takes (``trajectory_problems``). The fuzz and
robustness tests and bench/robustness.py hold the node to these same rules.
"""
from __future__ import annotations

import math

import numpy as np

from ..ik.solver import MODES, Settings
from ..oracle import check_solution, limit_excess, pose_matrix
from .codes import (
    COLLISION_CHECKING_UNAVAILABLE,
    DOCUMENTED_CODES,
    FRAME_TRANSFORM_FAILURE,
    GOAL_IN_COLLISION,
    INVALID_GOAL_CONSTRAINTS,
    INVALID_MOTION_PLAN,
    INVALID_ROBOT_STATE,
    NO_IK_SOLUTION,
    PLANNING_FAILED,
    SUCCESS,
    TIMED_OUT,
)
from .diagnostics import collision_model
from .guard import LIMIT_SLACK, RATE_SLACK, ROUNDING
from .parameters import SPECS

# The node's defaults, which the rules assume (a run that changes them needs its own).
DEFAULTS = Settings()
MAX_REQUEST_TIMEOUT = SPECS["max_request_timeout"].default
MAX_FRAME_ID_LENGTH = SPECS["limits.max_frame_id_length"].default
MAX_JOINT_STATE_LENGTH = SPECS["limits.max_joint_state_length"].default
SEED_LIMIT_TOLERANCE = DEFAULTS.seed_limit_tolerance
MAX_MESSAGE_LENGTH = 2000       # an answer's message is bounded


class Context:
    """What the rules need to know of the node: its robot, the frames a target may be in
    (name -> 4x4 in the base frame, built by the oracle), the solver tolerance, whether a
    fresh joint state is being published, whether an objective is configured, and whether
    Cartesian trajectories are on."""

    def __init__(self, robot, frames, tolerance=DEFAULTS.tolerance, state_fresh=False,
                 has_objective=False, cartesian=False, state_may_be_bad=False,
                 avoid_collisions=True):
        self.robot = robot
        # collision checking: the robot's geometry (a checker of its own for the answers)
        # and the node's default (solver.avoid_collisions)
        model = collision_model(robot)
        self.checker = model.checker() if model is not None else None
        self.avoid_collisions = avoid_collisions
        # garbage on joint_states may leave a state outside the limits: a request without
        # a seed may then be answered INVALID_ROBOT_STATE too
        self.state_may_be_bad = state_may_be_bad
        self.frames = dict(frames)
        self.frames.setdefault("", np.eye(4))
        self.frames.setdefault(robot.base_frame, np.eye(4))
        self.tolerance = tolerance
        self.state_fresh = state_fresh
        self.has_objective = has_objective
        self.cartesian = cartesian


def frames_for(robot, names, poses):
    """The frame table of ``Context`` from fixed_frames.names / .poses values."""
    values = np.asarray(poses, dtype=float).reshape(-1)
    return {name: pose_matrix(values[7 * k:7 * k + 3], values[7 * k + 3:7 * k + 7])
            for k, name in enumerate(names)}


def _finite(values):
    return all(math.isfinite(v) for v in values)


def _seed_defective(ctx, seed) -> bool:
    """Whether a non-empty seed breaks the README's seed rules."""
    robot = ctx.robot
    if max(len(seed.name), len(seed.position), len(seed.velocity),
           len(seed.effort)) > MAX_JOINT_STATE_LENGTH:
        return True
    positions = list(seed.position)
    if not seed.name:
        if len(positions) != robot.n:
            return True
        q = positions
    else:
        names = list(seed.name)
        if len(names) != len(positions) or len(set(names)) != len(names):
            return True
        if set(names) != set(robot.joint_names):
            return True
        by_name = dict(zip(names, positions, strict=False))
        q = [by_name[n] for n in robot.joint_names]
    if not _finite(q):
        return True
    q = np.array(q)
    lim = robot.limited
    outside = np.maximum(robot.lower[lim] - q[lim], q[lim] - robot.upper[lim])
    return bool(np.any(outside > SEED_LIMIT_TOLERANCE))


def allowed_codes(ctx, request) -> set:
    """The codes the README allows for ``request``: one per defect it has; a request with
    none may be solved or not (and may be refused by a Cartesian plan). TIMED_OUT (busy) is
    allowed for any request sent over DDS and is added by the caller."""
    codes = set()
    state_may_be_refused = False
    t = request.timeout
    if not math.isfinite(t) or t < 0 or t > MAX_REQUEST_TIMEOUT:
        codes.add(INVALID_GOAL_CONSTRAINTS)
    if request.mode and (request.mode not in MODES
                         or (request.mode == "objective" and not ctx.has_objective)):
        codes.add(INVALID_GOAL_CONSTRAINTS)
    frame = request.target.header.frame_id
    if len(frame) > MAX_FRAME_ID_LENGTH or frame.lstrip("/") not in ctx.frames:
        codes.add(FRAME_TRANSFORM_FAILURE)
    p, o = request.target.pose.position, request.target.pose.orientation
    quaternion = (o.x, o.y, o.z, o.w)
    if not _finite((p.x, p.y, p.z)) or not _finite(quaternion) \
            or all(v == 0.0 for v in quaternion):
        codes.add(INVALID_GOAL_CONSTRAINTS)
    collisions = getattr(request, "collisions", 0)
    if collisions not in (0, 1, 2):
        codes.add(INVALID_GOAL_CONSTRAINTS)
    elif collisions == 1 and ctx.checker is None:
        codes.add(COLLISION_CHECKING_UNAVAILABLE)
    seed = request.seed
    if max(len(seed.name), len(seed.position), len(seed.velocity),
           len(seed.effort)) > MAX_JOINT_STATE_LENGTH:
        codes.add(INVALID_ROBOT_STATE)
    elif not seed.name and not seed.position:
        if not ctx.state_fresh:
            codes.add(INVALID_ROBOT_STATE)
        elif ctx.state_may_be_bad:       # the joint state is an input too
            state_may_be_refused = True
    elif _seed_defective(ctx, seed):
        codes.add(INVALID_ROBOT_STATE)
    if state_may_be_refused:
        codes.add(INVALID_ROBOT_STATE)
        if len(codes) > 1:
            return codes
    elif codes:
        return codes
    codes |= {SUCCESS, NO_IK_SOLUTION}
    if request.publish_trajectory and ctx.cartesian:
        codes.add(PLANNING_FAILED)
    if checks_collisions(ctx, request):
        codes.add(GOAL_IN_COLLISION)
        if request.publish_trajectory:
            codes.add(INVALID_MOTION_PLAN)
    return codes


def checks_collisions(ctx, request) -> bool:
    """Whether the node checks ``request``'s answer for collisions."""
    collisions = getattr(request, "collisions", 0)
    return ctx.checker is not None and (
        collisions == 1 or (collisions == 0 and ctx.avoid_collisions))


def request_pose(ctx, request):
    """The request's own pose in the base frame, from the raw message (None if none)."""
    frame = request.target.header.frame_id.lstrip("/")
    p, o = request.target.pose.position, request.target.pose.orientation
    try:
        return ctx.frames[frame] @ pose_matrix((p.x, p.y, p.z), (o.x, o.y, o.z, o.w))
    except (KeyError, ValueError):
        return None


def trajectory_problems(robot, msg) -> list:
    """Why a JointTrajectory breaks the controller's rules or the robot's limits: every
    point finite, within the position limits, its velocity and acceleration within the
    robot's; time_from_start from 0 and strictly increasing; the last point at rest."""
    problems = []
    if list(msg.joint_names) != robot.joint_names:
        return [f"joint_names {list(msg.joint_names)[:8]}"]
    if not msg.points:
        return ["no points"]
    last_t = -1.0
    # the node's own last guard's allowance
    vmax = robot.max_velocity * (1 + RATE_SLACK)
    amax = robot.max_acceleration * (1 + RATE_SLACK)
    for k, point in enumerate(msg.points):
        t = point.time_from_start.sec + point.time_from_start.nanosec * 1e-9
        q, v, a = (np.array(x, dtype=float) for x in (point.positions, point.velocities,
                                                      point.accelerations))
        if not (q.shape == v.shape == a.shape == (robot.n,)):
            problems.append(f"point {k}: sizes {q.shape} {v.shape} {a.shape}")
            continue
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v)) and np.all(np.isfinite(a))):
            problems.append(f"point {k}: not finite")
        elif limit_excess(robot, q) > LIMIT_SLACK:
            problems.append(f"point {k}: {limit_excess(robot, q):.3g} outside a limit")
        elif np.any(np.abs(v) > vmax) or np.any(np.abs(a) > amax):
            problems.append(f"point {k}: velocity {np.max(np.abs(v) / robot.max_velocity):.9g}"
                            f" or acceleration {np.max(np.abs(a) / robot.max_acceleration):.9g}"
                            " times the limit")
        if (k == 0 and t < 0.0) or (k > 0 and not t > last_t):
            problems.append(f"point {k}: time_from_start {t} not increasing")
        last_t = t
    if np.any(np.array(msg.points[-1].velocities) != 0.0):
        problems.append("the last point is not at rest")
    return problems


def answer_problems(ctx, request, response, over_dds=True) -> tuple[list, dict]:
    """(problems, facts) of one answer: problems break a rule (a false success, an
    undocumented or disallowed code, a solution or trajectory point outside the limits);
    facts are for counting (the code, whether the best effort of a failure happens to be
    within the tolerance)."""
    robot = ctx.robot
    code = response.error_code
    problems, facts = [], {"code": code}
    allowed = allowed_codes(ctx, request) | ({TIMED_OUT} if over_dds else set())
    if code not in DOCUMENTED_CODES:
        problems.append(f"undocumented code {code}")
    elif code not in allowed:
        problems.append(f"code {code} not allowed here (allowed {sorted(allowed)}): "
                        f"{response.message[:200]}")
    if response.success != (code == SUCCESS):
        problems.append(f"success={response.success} with code {code}")
    if len(response.message) > MAX_MESSAGE_LENGTH:
        problems.append(f"message of {len(response.message)} characters")
    q = np.array(response.solution.position, dtype=float)
    if q.size:
        if q.shape != (robot.n,) or not np.all(np.isfinite(q)):
            problems.append(f"solution of shape {q.shape} or not finite")
        elif limit_excess(robot, q) > 0.0:
            problems.append(f"solution {limit_excess(robot, q):.3g} outside a limit")
    T = request_pose(ctx, request)
    orientation_tol = None if request.position_only else ctx.tolerance + ROUNDING
    verdict = None
    if T is not None and q.shape == (robot.n,):
        verdict = check_solution(robot, T, q, ctx.tolerance + ROUNDING, orientation_tol)
    if code == SUCCESS:
        if list(response.solution.name) != robot.joint_names:
            problems.append("solution names differ from the robot's joints")
        if checks_collisions(ctx, request) and q.shape == (robot.n,):
            contact = ctx.checker.contact(q)
            if contact is not None:
                problems.append(f"SUCCESS IN COLLISION: {contact}")
        if verdict is None or not verdict.ok:
            problems.append("FALSE SUCCESS: " + (
                "no pose or no solution" if verdict is None else
                f"position error {verdict.position_error:.3g}, orientation error "
                f"{verdict.orientation_error:.3g}, limit excess {verdict.limit_excess:.3g}"))
        if request.publish_trajectory:
            bad = trajectory_problems(robot, response.trajectory)
            problems += [f"trajectory: {b}" for b in bad]
            end = robot.wrap(response.trajectory.points[-1].positions)
            if not bad and np.max(np.abs(end - robot.wrap(q))) > 1e-6:
                problems.append("trajectory does not end on the solution")
        elif response.trajectory.points:
            problems.append("a trajectory that was not asked for")
    else:
        if response.trajectory.points:
            problems.append(f"a trajectory with code {code}")
        facts["best_effort_within_tolerance"] = bool(verdict is not None and verdict.ok)
    return problems, facts
