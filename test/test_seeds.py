"""Restart seeds from a coarse sampling of the workspace (ros2_residual_ik.ik.seeds): the
nearest samples are found exactly, the table is reproducible, and the solver uses it
without giving up the user's seed when that seed is near."""
import numpy as np
import pytest

from ros2_residual_ik import Solver
from ros2_residual_ik.ik.seeds import NEAREST, SPREAD, SeedTable, nearest, seed_table

from conftest import assert_solution


@pytest.fixture(scope="module")
def panda(robots):
    return robots["panda"]


def brute_force(table, T, count, wide=False):
    """The ``count`` nearest samples of the table's middle part (rows of ``table.q``) or,
    with ``wide``, of its whole-range part (rows of ``table.all_q``)."""
    part = slice(table.split, None) if wide else slice(0, table.split)
    d = np.sum((table.all_positions[part] - T[:3, 3]) ** 2, axis=1) \
        + table.weight * np.sum((table.all_rotations[part] - T[:3, :3].reshape(-1)) ** 2,
                                axis=1)
    offset = table.split if wide else 0
    return offset + np.argsort(d, kind="stable")[:count], np.sort(d)[0]


def restart_rows(table, T):
    """The restarts' rows of ``table.all_q``: the middle part's and the whole range's
    nearest samples in turn."""
    middle, wide = brute_force(table, T, NEAREST)[0], brute_force(table, T, NEAREST, True)[0]
    return [int(k) for pair in zip(middle, wide, strict=True) for k in pair]


def test_nearest_samples_match_a_brute_force_search(panda):
    table = seed_table(panda)
    rng = np.random.default_rng(0)
    for _ in range(20):
        T = panda.fk(panda.random_q(rng))
        out = np.empty(6, dtype=np.int64)
        d0 = nearest(table.positions, table.rotations, np.ascontiguousarray(T[:3, 3]),
                     np.ascontiguousarray(T[:3, :3]), table.weight, out)
        expected, d_expected = brute_force(table, T, 6)
        np.testing.assert_array_equal(out, expected)
        assert d0 == pytest.approx(d_expected)


def test_the_table_is_reproducible_within_the_limits_and_its_poses_are_fk(robots):
    robot = robots["ur5"]
    a, b = SeedTable(robot, size=300), SeedTable(robot, size=300)
    np.testing.assert_array_equal(a.all_q, b.all_q)
    assert a.split == 300 and a.all_q.shape == (600, robot.n)
    assert all(robot.within_limits(q) for q in a.all_q)
    for k in (0, 17, 299, 300, 599):
        T = robot.fk(a.all_q[k])
        np.testing.assert_allclose(a.all_positions[k], T[:3, 3], atol=1e-12)
        np.testing.assert_allclose(a.all_rotations[k], T[:3, :3].reshape(-1), atol=1e-12)
    np.testing.assert_array_equal(a.q, a.all_q[:300])
    # the middle part keeps to the middle SPREAD of each range; the whole range goes beyond
    lo = np.where(robot.limited, robot.lower, -np.pi)
    hi = np.where(robot.limited, robot.upper, np.pi)
    edge = np.minimum(a.all_q - lo, hi - a.all_q) / (hi - lo)
    assert np.all(edge[:300] >= 0.5 * (1 - SPREAD) - 1e-12)
    assert np.any(edge[300:] < 0.5 * (1 - SPREAD))
    assert seed_table(robot) is seed_table(robot)  # built once per robot


def test_a_robot_s_table_is_built_once_on_first_use_also_from_threads():
    """seeds.seed_table keeps one table per robot (the ik layer owns it, not the Robot):
    solver threads asking at once share one build, every Solver of the robot uses it,
    and another robot, even with the same chain, gets its own."""
    import threading

    from ros2_residual_ik import load_robot

    from conftest import config_path
    robot = load_robot(config_path("ur5"))
    got = []
    threads = [threading.Thread(target=lambda: got.append(seed_table(robot)))
               for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(got) == 4 and all(t is got[0] for t in got)
    assert Solver(robot)._table is got[0] and Solver(robot, timeout=0.5)._table is got[0]
    twin = load_robot(config_path("ur5"))
    assert seed_table(twin) is not got[0]
    np.testing.assert_array_equal(seed_table(twin).q, got[0].q)


def test_restarts_start_from_the_nearest_samples_then_random(panda):
    from ros2_residual_ik.ik.solver import _Starts
    table = seed_table(panda)
    rng = np.random.default_rng(2)
    for _ in range(10):
        T = panda.fk(panda.random_q(rng))
        Rt, pt = np.ascontiguousarray(T[:3, :3]), np.ascontiguousarray(T[:3, 3])
        starts = _Starts(panda, table, Rt, pt, random_seed=3)
        order = restart_rows(table, T)
        assert order[0::2] == list(brute_force(table, T, NEAREST)[0])
        assert all(k >= table.split for k in order[1::2])
        for k in order:
            np.testing.assert_array_equal(starts.next(), table.all_q[k])
        after = starts.next()   # uniform from the random stream
        assert panda.within_limits(after) and not any(
            np.array_equal(after, q) for q in table.all_q[order])
    # without a table: uniform starts only, the same sequence for the same random_seed
    a, b = _Starts(panda, None, Rt, pt, random_seed=3), _Starts(panda, None, Rt, pt, 3)
    first = [a.next(), a.next()]
    np.testing.assert_array_equal(first, [b.next(), b.next()])
    assert all(panda.within_limits(q) for q in first)
    assert not np.array_equal(first[0], first[1])


def test_without_a_seed_a_far_mid_limits_goes_after_the_nearest_sample(panda):
    from ros2_residual_ik.ik.solver import _Starts
    table = seed_table(panda)
    rng = np.random.default_rng(4)
    swaps = 0
    for _ in range(50):
        T = panda.fk(panda.random_q(rng))
        Rt, pt = np.ascontiguousarray(T[:3, :3]), np.ascontiguousarray(T[:3, 3])
        starts = _Starts(panda, table, Rt, pt, random_seed=0)
        first = table.start_without_seed(Rt, pt, starts)
        order = restart_rows(table, T)
        if np.array_equal(first, panda.mid):
            np.testing.assert_array_equal(starts.next(), table.all_q[order[0]])
        else:
            swaps += 1
            np.testing.assert_array_equal(first, table.all_q[order[0]])
            np.testing.assert_array_equal(starts.next(), panda.mid)
            np.testing.assert_array_equal(starts.next(), table.all_q[order[1]])
    # random targets are rarely near mid-limits' tip
    assert swaps >= 40
    q = panda.mid + 0.01
    T = panda.fk(q)
    starts = _Starts(panda, table, np.ascontiguousarray(T[:3, :3]),
                     np.ascontiguousarray(T[:3, 3]), random_seed=0)
    np.testing.assert_array_equal(
        table.start_without_seed(starts.Rt, starts.pt, starts), panda.mid)


@pytest.mark.parametrize("name", ["panda", "ur5", "puma560"])
def test_near_seeds_keep_their_branch(robots, name):
    """Seeds within 0.1 rad per joint of a solution come back to (close to) that solution:
    the table never takes their place."""
    robot = robots[name]
    solver = Solver(robot, timeout=0.5)
    rng = np.random.default_rng(3)
    for _ in range(30):
        q = robot.random_q(rng)
        T = robot.fk(q)
        seed = np.clip(q + rng.uniform(-0.1, 0.1, robot.n), robot.lower, robot.upper)
        result = solver.solve(T, seed=seed)
        assert result.success and result.restarts == 0
        assert_solution(robot, result.q, T)
        assert np.max(np.abs(robot.joint_distance(q, result.q))) < 0.2


@pytest.mark.parametrize("mode", ["speed", "distance"])
def test_solves_from_far_seeds_converge_in_every_mode(robots, mode):
    robot = robots["puma560"]
    solver = Solver(robot, timeout=0.5 if mode == "speed" else 0.02, mode=mode)
    rng = np.random.default_rng(4)
    for _ in range(20):
        T = robot.fk(robot.random_q(rng))
        result = solver.solve(T, seed=robot.random_q(rng))
        assert result.success, result.message
        assert_solution(robot, result.q, T)


def test_restart_seeds_random_turns_the_table_off_and_is_validated(robots):
    from ros2_residual_ik import InvalidOptionError
    robot = robots["ur5"]
    assert Solver(robot)._table is seed_table(robot)
    plain = Solver(robot, restart_seeds="random", timeout=0.5)
    assert plain._table is None
    rng = np.random.default_rng(5)
    for _ in range(5):
        T = robot.fk(robot.random_q(rng))
        result = plain.solve(T, seed=robot.random_q(rng))
        assert result.success
        assert_solution(robot, result.q, T)
    with pytest.raises(InvalidOptionError, match="restart_seeds"):
        Solver(robot, restart_seeds="nearest")


def test_a_given_seed_is_tried_first_so_a_redundant_arm_stays_near_it(robots):
    """seed_7dof from its home pose to a target ~1 rad away in joint space: the answer is
    the solution on the self-motion near the seed (every joint within 0.5 rad of it), as
    the node's teleop needs, not the one near the table's nearest sample."""
    robot = robots["seed_7dof"]
    home = np.array([0.1, 0.3, -0.4, 0.5, 0.2, -0.3, 0.1])
    target = robot.fk(np.array([0.4, -0.2, 0.6, -0.3, 0.5, 0.15, -0.35]))
    result = Solver(robot).solve(target, seed=home)
    assert result.success and result.restarts == 0
    assert_solution(robot, result.q, target)
    assert np.max(np.abs(robot.joint_distance(home, result.q))) < 0.48


def test_without_a_seed_the_nearest_sample_may_start(robots):
    robot = robots["puma560"]
    solver = Solver(robot, timeout=0.5)
    rng = np.random.default_rng(7)
    first = 0
    for _ in range(40):
        target = robot.fk(robot.random_q(rng))
        result = solver.solve(target)
        assert result.success
        assert_solution(robot, result.q, target)
        first += result.restarts == 0
    # mid-limits alone converged on ~50 % of first attempts on puma560 (docs/solver.md)
    assert first >= 28


def test_solves_in_parallel_threads_share_a_solver(robots):
    """The compiled speed-mode solve runs without the GIL, so two threads can be inside it
    at once with one Solver (a node's service workers): each must use its own scratch.
    With random_seed fixed a solve is deterministic, so the threads' answers must be the
    ones solved one at a time, bit for bit."""
    import threading
    robot = robots["panda"]
    solver = Solver(robot, timeout=0.5, random_seed=7)
    problems = []
    rng = np.random.default_rng(9)
    for _ in range(600):
        q = robot.random_q(rng)
        problems.append((robot.fk(q), robot.random_q(rng)))
    alone = [solver.solve(T, seed=seed) for T, seed in problems]
    answers = [None] * len(problems)

    def work(part):
        for k in range(part, len(problems), 2):
            answers[k] = solver.solve(problems[k][0], seed=problems[k][1])

    threads = [threading.Thread(target=work, args=(p,)) for p in (0, 1)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for (T, _), one, result in zip(problems, alone, answers, strict=False):
        assert result.success, result.message
        assert_solution(robot, result.q, T)
        np.testing.assert_array_equal(result.q, one.q)


@pytest.mark.parametrize("bad", [-1, 2 ** 32, 1.5, "7", True])
def test_a_bad_random_seed_is_refused_by_name(robots, bad):
    """The restarts' generator takes an integer in [0, 2**32); anything else is a clear
    InvalidOptionError at once, not a ValueError from numpy or numba inside a solve."""
    from ros2_residual_ik import InvalidOptionError
    with pytest.raises(InvalidOptionError, match="random_seed"):
        Solver(robots["ur5"], random_seed=bad)
    solver = Solver(robots["ur5"], random_seed=2 ** 32 - 1, timeout=0.5)
    T = robots["ur5"].fk(robots["ur5"].mid + 0.3)
    result = solver.solve(T, seed=robots["ur5"].random_q(np.random.default_rng(0)))
    assert result.success
    assert_solution(robots["ur5"], result.q, T)
