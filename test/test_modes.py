"""Each solve mode tested where it differs from the others, and per-axis tolerances checked
per axis. Every answer is checked by independent FK (conftest.assert_solution, scipy's
Rotation); objectives and per-axis errors are computed here, not by the solver's code.

- distance: seeds from which speed mode converges to a farther branch;
- objective / Case 2: the answer against a brute-force walk along the self-motion manifold
  of a 7-joint arm, traced here with a numeric Jacobian of FK;
- tolerances: each axis's error, in the end-effector frame, within its own bound.
"""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ros2_residual_ik import solve

from conftest import assert_solution, assert_within_limits

# -- distance ------------------------------------------------------------------------------

def joint_distance(robot, q, seed):
    d = np.asarray(q, float) - seed
    # continuous joints: the shorter way round (no shipped robot has one; kept for reuse)
    d[~robot.limited] = (d[~robot.limited] + np.pi) % (2 * np.pi) - np.pi
    return float(np.linalg.norm(d))


def branch_cases(robot, count, rng):
    """(target, seed, known solution) with the seed 0.4-0.8 rad per joint from the known
    solution q_goal, kept only when speed mode from that seed converges to another
    solution farther from the seed than q_goal by more than 0.1 rad."""
    cases = []
    while len(cases) < count:
        q_goal = robot.random_q(rng)
        step = rng.uniform(0.4, 0.8, robot.n) * rng.choice([-1.0, 1.0], robot.n)
        seed = np.clip(q_goal + step, robot.lower, robot.upper)
        T = robot.fk(q_goal)
        fast = solve(robot, T, seed=seed, timeout=2.0, max_restarts=200, random_seed=3)
        if fast.success and joint_distance(robot, fast.q, seed) > \
                joint_distance(robot, q_goal, seed) + 0.1:
            cases.append((T, seed, q_goal, fast))
    return cases


def test_distance_mode_beats_speed_where_speed_takes_a_farther_branch(robots):
    """PUMA 560, 6 joints: up to 8 isolated solutions per pose. From these seeds speed mode's first
    solution lies on a farther branch; distance mode, given the same restarts, returns
    one at most as far from the seed as the known solution q_goal, and always at most as
    far as speed's. Restarts are bounded by count (max_restarts), not by the clock, so
    the test does not depend on the machine's load."""
    robot = robots["puma560"]
    rng = np.random.default_rng(41)
    for T, seed, q_goal, fast in branch_cases(robot, 6, rng):
        near = solve(robot, T, seed=seed, mode="distance", timeout=2.0, max_restarts=200,
                     random_seed=3)
        assert near.success, near.message
        assert_solution(robot, near.q, T)
        assert_solution(robot, fast.q, T)
        d_near = joint_distance(robot, near.q, seed)
        d_fast = joint_distance(robot, fast.q, seed)
        d_goal = joint_distance(robot, q_goal, seed)
        assert d_near <= d_goal + 1e-6, (d_near, d_goal)
        assert d_near < d_fast - 0.1, (d_near, d_fast)


@pytest.mark.parametrize("name", ["puma560", "ur5", "panda"])
def test_distance_mode_never_farther_than_speed(robots, name):
    """Also on random seeds, where the two often agree: distance mode's candidates include
    speed mode's answer (the same attempts, in the same order)."""
    robot = robots[name]
    rng = np.random.default_rng(5)
    for _ in range(10):
        T = robot.fk(robot.random_q(rng))
        seed = robot.random_q(rng)
        fast = solve(robot, T, seed=seed, timeout=2.0, max_restarts=60, random_seed=4)
        near = solve(robot, T, seed=seed, mode="distance", timeout=2.0, max_restarts=60,
                     random_seed=4)
        assert fast.success and near.success
        assert_solution(robot, near.q, T)
        assert joint_distance(robot, near.q, seed) <= joint_distance(robot, fast.q, seed) + 1e-9


# -- objective: the self-motion manifold, brute force --------------------------------------

def motion_time(delta, v, a):
    """eq. 46's tau_i, written out here: rest to rest at +-a, cruising at v if reached."""
    d = np.abs(delta)
    return np.where(d >= v * v / a, d / v + v / a, 2.0 * np.sqrt(d / a))


def objective(name, robot, q, q_start):
    """Z of eqs. 45-48, computed here, not with objectives.make_objective."""
    M1 = float(np.max(motion_time(q - q_start, robot.max_velocity, robot.max_acceleration)))
    M2 = float(np.sum((q - q_start) ** 2))
    M3 = float(np.sum((q - 0.5 * (robot.lower + robot.upper)) ** 2))
    return {"M1": M1, "M2": M2, "M3": M3, "paper": 0.5 * M1 + 0.3 * M2 + 0.2 * M3}[name]


def pose_error_vector(robot, q, T):
    """Position difference and rotation vector of FK(q) against T (scipy's Rotation)."""
    A = robot.fk(q)
    dr = Rotation.from_matrix(A[:3, :3] @ T[:3, :3].T).as_rotvec()
    return np.r_[A[:3, 3] - T[:3, 3], dr]


def numeric_jacobian(robot, q, T, h=1e-6):
    J = np.empty((6, robot.n))
    for j in range(robot.n):
        dq = np.zeros(robot.n)
        dq[j] = h
        J[:, j] = (pose_error_vector(robot, q + dq, T)
                   - pose_error_vector(robot, q - dq, T)) / (2 * h)
    return J


def back_to_target(robot, q, T):
    """Gauss-Newton on the test's own pose error until FK(q) = T to 1e-12."""
    for _ in range(30):
        e = pose_error_vector(robot, q, T)
        if np.linalg.norm(e) < 1e-12:
            break
        q = q - np.linalg.lstsq(numeric_jacobian(robot, q, T), e, rcond=None)[0]
    return q


def self_motion_neighbours(robot, q0, T, step=0.005, count=20):
    """Joint vectors on the self-motion manifold through q0 (FK = T), ``count`` steps of
    ``step`` rad each way along the null space of the Jacobian, each pulled back onto the
    target. Stops a direction at a joint limit."""
    out = []
    for sign in (1.0, -1.0):
        q, previous = q0.copy(), None
        for _ in range(count):
            direction = np.linalg.svd(numeric_jacobian(robot, q, T))[2][-1]
            if previous is None:
                direction *= sign
            elif direction @ previous < 0:
                direction = -direction
            previous = direction
            q = back_to_target(robot, q + step * direction, T)
            if not robot.within_limits(q):
                break
            assert_solution(robot, q, T, tol=1e-9)
            out.append(q.copy())
    return out


@pytest.mark.parametrize("name, criterion, mode", [
    ("panda", "M3", "speed"),
    ("panda", "M3", "objective"),
    ("seed_7dof", "paper", "speed"),
    ("iiwa14", "M2", "objective"),
])
def test_case2_answer_is_a_minimum_along_the_self_motion_manifold(robots, name, criterion,
                                                                 mode):
    """7 joints: the poses reachable with the same tip pose form a curve. Case 2
    (eqs. 18-26) minimises Z along it, so no FK-valid neighbour on that curve within
    +-0.1 rad of the answer has a clearly lower Z. The plain pseudoinverse answer, by
    contrast, is not such a minimum on most of these targets."""
    robot = robots[name]
    rng = np.random.default_rng(17)
    not_minimal_plain = 0
    for _ in range(3):
        q_goal = np.clip(robot.mid + rng.uniform(-0.8, 0.8, robot.n), robot.lower, robot.upper)
        T = robot.fk(q_goal)
        seed = np.clip(q_goal + rng.uniform(-0.3, 0.3, robot.n), robot.lower, robot.upper)
        res = solve(robot, T, seed=seed, objective=criterion, mode=mode, timeout=2.0,
                    max_restarts=5, random_seed=1, restarts=(mode == "objective"))
        assert res.success, res.message
        assert_solution(robot, res.q, T)
        z = objective(criterion, robot, res.q, seed)
        assert res.objective == pytest.approx(z, rel=1e-9)
        neighbours = self_motion_neighbours(robot, res.q, T)
        assert len(neighbours) >= 20, "the walk along the manifold was cut short"
        z_best = min(objective(criterion, robot, q, seed) for q in neighbours)
        assert z <= z_best + 1e-6, (z, z_best)

        plain = solve(robot, T, seed=seed, inverse="generalized", restarts=False)
        assert plain.success
        z_plain = objective(criterion, robot, plain.q, seed)
        neighbours = self_motion_neighbours(robot, plain.q, T)
        not_minimal_plain += min(objective(criterion, robot, q, seed)
                                 for q in neighbours) < z_plain - 1e-6
    if criterion != "M2":  # the minimum-norm step is nearly M2-optimal by itself
        assert not_minimal_plain >= 2


def test_objective_mode_keeps_the_lowest_objective_over_restarts(robots):
    """Case 1 with restarts: mode 'objective' returns the lowest Z of the solutions it
    found, which is at most speed mode's (the first of them)."""
    robot = robots["panda"]
    rng = np.random.default_rng(12)
    for _ in range(4):
        T = robot.fk(robot.random_q(rng))
        kwargs = dict(objective="M3", inverse="generalized", timeout=2.0, max_restarts=30,
                      random_seed=2)
        fast = solve(robot, T, **kwargs)
        best = solve(robot, T, mode="objective", **kwargs)
        assert best.success and fast.success
        assert_solution(robot, best.q, T)
        z_best = objective("M3", robot, best.q, robot.mid)
        assert z_best == pytest.approx(best.objective, rel=1e-9)
        assert z_best <= objective("M3", robot, fast.q, robot.mid) + 1e-12


# -- per-axis tolerances -------------------------------------------------------------------

def axis_errors(robot, q, T):
    """|error| per axis in the end-effector frame of FK(q): position, then rotation
    vector, computed here with scipy's Rotation."""
    A = robot.fk(q)
    R = A[:3, :3]
    position = R.T @ (T[:3, 3] - A[:3, 3])
    rotation = Rotation.from_matrix(R.T @ T[:3, :3]).as_rotvec()
    return np.abs(np.r_[position, rotation])


@pytest.mark.parametrize("tolerances", [
    [1e-6, 1e-2, 1e-2, np.inf, np.inf, np.inf],
    [5e-3, 5e-3, 1e-6, 1e-1, 1e-1, 1e-5],
    [1e-4, 1e-4, 1e-4, 1e-6, 3e-2, 3e-2],
])
@pytest.mark.parametrize("name", ["iiwa14", "ur5"])
def test_per_axis_tolerances_hold_per_axis_by_fk(robots, name, tolerances):
    """Each axis's FK error, in the end-effector frame, is within its own bound, the tight
    axes included; an infinite bound leaves that axis free."""
    robot = robots[name]
    tol = np.array(tolerances)
    rng = np.random.default_rng(13)
    for _ in range(6):
        T = robot.fk(robot.random_q(rng))
        seed = robot.random_q(rng)
        assert np.any(axis_errors(robot, seed, T) > tol)   # the seed is not already there
        res = solve(robot, T, seed=seed, tolerances=tolerances, timeout=2.0,
                    random_seed=0)
        assert res.success, res.message
        assert_within_limits(robot, res.q)
        err = axis_errors(robot, res.q, T)
        assert np.all(err <= tol * (1 + 1e-9)), (err, tol)
