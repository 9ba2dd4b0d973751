"""The one-call ``solve()`` keeps prepared Solvers (ik/solver.py, ``_one_call_solver``): it
must return what ``Solver(robot, ...).solve`` returns, refuse every bad option as a new
Solver does, and rebuild when the robot has changed."""
import threading
from fractions import Fraction

import numpy as np
import pytest

from ros2_residual_ik import Solver, solve, warmup
from ros2_residual_ik.errors import InvalidOptionError
from ros2_residual_ik.ik import solver as solver_module
from ros2_residual_ik.model.config import find_robot_config, load_robot
from ros2_residual_ik.model.robot import xyz_rpy_transform
from ros2_residual_ik.oracle import check_solution


@pytest.fixture(scope="module")
def panda():
    return load_robot(find_robot_config("panda"))


def _problems(robot, n=12, seed=3):
    rng = np.random.default_rng(seed)
    qs = [robot.random_q(rng) for _ in range(n)]
    seeds = [robot.mid, robot.random_q(rng)] + \
        [np.clip(q + rng.uniform(-0.1, 0.1, robot.n), robot.lower, robot.upper) for q in qs]
    return [(robot.fk(q), seeds[k % len(seeds)]) for k, q in enumerate(qs)]


@pytest.mark.parametrize("options", [
    {"tolerance": 1e-5, "timeout": 0.05, "random_seed": 7},
    {"tolerance": 1e-6, "timeout": 0.05, "random_seed": 7, "restart_seeds": "random"},
    {"timeout": 1.0, "random_seed": 11, "mode": "distance", "max_restarts": 3},
    {"timeout": 0.05, "random_seed": 5, "weights": [1, 1, 1, 0.5, 0.5, 0.5]},
])
def test_kept_solver_returns_what_a_new_solver_returns(panda, options):
    kw = dict(options)
    tolerance, timeout = kw.pop("tolerance", None), kw.pop("timeout", None)
    for _ in range(2):      # the first call builds the kept Solver, the second reuses it
        for T, seed in _problems(panda):
            got = solve(panda, T, seed=seed, tolerance=tolerance, timeout=timeout, **kw)
            want = Solver(panda, **options).solve(T, seed)
            assert got.status == want.status and got.iterations == want.iterations
            assert got.restarts == want.restarts
            np.testing.assert_array_equal(got.q, want.q)
            assert got.position_error == want.position_error


def test_repeated_calls_reuse_one_solver_per_thread_and_options(panda):
    a = solver_module._one_call_solver(panda, {"tolerance": 1e-5, "timeout": 0.005})
    b = solver_module._one_call_solver(panda, {"timeout": 0.005, "tolerance": 1e-5})
    c = solver_module._one_call_solver(panda, {"tolerance": 1e-4, "timeout": 0.005})
    assert a is b and a is not c
    other = []
    thread = threading.Thread(target=lambda: other.append(solver_module._one_call_solver(
        panda, {"tolerance": 1e-5, "timeout": 0.005})))
    thread.start()
    thread.join()
    # a Solver's Python loop has scratch arrays: another thread gets its own
    assert other[0] is not a and other[0].settings == a.settings


def test_the_kept_solvers_are_bounded(panda):
    for k in range(3 * solver_module._ONE_CALL_OPTIONS):
        solver_module._one_call_solver(panda, {"tolerance": 1e-5 * (1 + k)})
    cache = solver_module._ONE_CALL.__dict__
    assert len(cache[id(panda)][3]) <= solver_module._ONE_CALL_OPTIONS
    robots = [load_robot(find_robot_config("ur5")) for _ in range(
        solver_module._ONE_CALL_ROBOTS + 2)]
    for robot in robots:
        solver_module._one_call_solver(robot, {})
    assert len(cache) <= solver_module._ONE_CALL_ROBOTS


BAD = [
    {"tolerance": -1.0},
    {"timeout": 0.0},
    {"tolerance": Fraction(1, 2)},          # == 0.5, which is valid: the type counts
    {"max_restarts": True},                 # == 1, which is valid
    {"max_restarts": 1.0},
    {"stall_window": True},
    {"tolerance": float("nan")},
    {"mode": "objective"},
    {"step_rule": "newton"},
    {"tolerence": 1e-5},
    {"weights": [1, 1, 1, 0, 0]},
    {"random_seed": -1},
]


@pytest.mark.parametrize("bad", BAD, ids=[repr(b) for b in BAD])
def test_bad_options_are_refused_as_by_a_new_solver(panda, bad):
    # the valid values these compare equal to are kept first
    for good in ({"tolerance": 0.5}, {"max_restarts": 1}, {"stall_window": 1},
                 {"tolerance": 1e-5}, {"weights": [1, 1, 1, 0, 0, 0]}):
        solve(panda, panda.fk(panda.mid), **good)
    with pytest.raises(InvalidOptionError) as want:
        Solver(panda, **bad)
    kw = dict(bad)
    for _ in range(2):
        with pytest.raises(InvalidOptionError) as got:
            solve(panda, panda.fk(panda.mid), seed=panda.mid, **kw)
        assert str(got.value) == str(want.value)
        with pytest.raises(InvalidOptionError) as got:
            warmup(panda, **kw)
        assert str(got.value) == str(want.value)


def test_a_changed_solver_map_is_validated_again():
    robot = load_robot(find_robot_config("ur5"))
    T = robot.fk(robot.mid + 0.2)
    assert solve(robot, T, tolerance=1e-5, timeout=0.05).success
    robot.solver_settings["step_rule"] = "newton"       # changed in place
    with pytest.raises(InvalidOptionError, match="step_rule"):
        solve(robot, T, tolerance=1e-5, timeout=0.05)
    robot.solver_settings = {"max_iterations": 0}       # reassigned
    with pytest.raises(InvalidOptionError, match="max_iterations"):
        solve(robot, T, tolerance=1e-5, timeout=0.05)


def test_a_reassigned_tip_is_solved_for():
    robot = load_robot(find_robot_config("ur5"))
    q = robot.mid + 0.3
    assert solve(robot, robot.fk(q), seed=robot.mid, tolerance=1e-6, timeout=0.05).success
    version = robot.version
    robot.tip = robot.tip @ xyz_rpy_transform((0.0, 0.0, 0.15))     # a longer tool
    assert robot.version > version
    T = robot.fk(q)
    result = solve(robot, T, seed=robot.mid, tolerance=1e-6, timeout=0.05)
    assert result.success
    assert check_solution(robot, T, result.q).ok


def test_a_private_attribute_kept_on_the_robot_does_not_count_as_a_change():
    robot = load_robot(find_robot_config("ur5"))
    version = robot.version
    robot._a_cache_of_someone = object()
    assert robot.version == version
    robot.name = "renamed"
    assert robot.version == version + 1
