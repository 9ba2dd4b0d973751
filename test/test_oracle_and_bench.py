"""The benchmark's own metrics: the independent FK check and limit-violation counting,
and a tiny run that writes the JSON. No timing is asserted."""
import json

import numpy as np
import pytest

from bench import ik_bench as benchmark
from ros2_residual_ik import load_robot
from ros2_residual_ik.model.config import find_robot_config
from ros2_residual_ik.model.robot import joint_transform
from ros2_residual_ik.model.transforms import matrix_to_quaternion as rotation_to_quaternion
from ros2_residual_ik.oracle import check_solution, limit_violation, pose_errors


@pytest.fixture(scope="module")
def robot():
    return load_robot(find_robot_config("seed_7dof"))


def axis_rotation(axis, angle):
    return joint_transform(np.asarray(axis, float), "revolute", angle)[:3, :3]


@pytest.mark.parametrize("angle", [0.0, 1e-9, 3e-6, 0.3, 2.0, np.pi - 1e-7, np.pi])
def test_rotation_angle_is_accurate_from_zero_to_pi(angle):
    R = axis_rotation([1.0, -2.0, 0.5], angle)
    T = np.eye(4)
    T[:3, :3] = R
    assert pose_errors(np.eye(4), T)[1] == pytest.approx(angle, abs=1e-12, rel=1e-7)


def test_pose_errors_measure_position_norm_and_relative_angle():
    rng = np.random.default_rng(0)
    T = np.eye(4)
    T[:3, :3] = axis_rotation(rng.normal(size=3), 1.1)
    T[:3, 3] = rng.normal(size=3)
    A = T.copy()
    A[:3, 3] += [3e-6, 0.0, 4e-6]                      # 5e-6 m off
    A[:3, :3] = A[:3, :3] @ axis_rotation([0, 1, 1], 7e-6)  # 7e-6 rad off
    pos, ori = pose_errors(T, A)
    assert pos == pytest.approx(5e-6, rel=1e-6)
    assert ori == pytest.approx(7e-6, rel=1e-5)


def test_independent_check_accepts_the_true_joints(robot):
    q = robot.random_q(np.random.default_rng(1))
    c = check_solution(robot, robot.fk(q), q)
    assert c.accurate and not c.limit_violation
    assert c.position_error < 1e-12 and c.orientation_error < 1e-12


def test_independent_check_catches_a_wrong_solution(robot):
    rng = np.random.default_rng(2)
    q = robot.random_q(rng)
    T = robot.fk(q)
    wrong = q.copy()
    wrong[3] += 1e-4                  # a small joint error moves the tip by ~1e-4
    assert not check_solution(robot, T, wrong).accurate
    # an orientation-only error: rotate the last joint, whose axis passes through the tip
    c = check_solution(robot, T, q + np.r_[np.zeros(robot.n - 1), 2e-5])
    assert not c.accurate and c.orientation_error == pytest.approx(2e-5, rel=1e-3)
    assert not check_solution(robot, T, None).accurate
    assert not check_solution(robot, T, np.full(robot.n, np.nan)).accurate
    assert not check_solution(robot, T, q[:-1]).accurate


def test_limit_violations_are_counted_on_limited_joints_only(robot):
    q = robot.mid.copy()
    assert not limit_violation(robot, q)
    q[2] = robot.upper[2] + 1e-9
    assert limit_violation(robot, q)
    assert check_solution(robot, robot.fk(q), q).limit_violation
    q[2] = robot.lower[2]
    assert not limit_violation(robot, q)        # on the limit is within
    records = [{"time": 0.0, "success": False, "claimed": True, "accurate": True,
                "limit_violation": v, "limit_excess": 1e-9 if v else 0.0,
                "position_error": 0.0, "orientation_error": 0.0, "iterations": 1,
                "restarts": 0, "status": "x", "outcome": "limit_violation" if v else "x"}
               for v in (True, False, True)]
    s = benchmark.summarize(records, 0.005)
    assert s["limit_violations"] == 2 and s["max_limit_excess"] == pytest.approx(1e-9)


def test_quaternion_conversion_round_trips():
    rng = np.random.default_rng(3)
    for angle in (0.0, 0.5, np.pi - 1e-3, np.pi):
        R = axis_rotation(rng.normal(size=3), angle)
        x, y, z, w = rotation_to_quaternion(R)
        K = np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]])
        R2 = np.eye(3) + 2 * w * K + 2 * K @ K
        assert np.allclose(R, R2, atol=1e-12)


def test_tiny_run_writes_json_with_expected_keys(tmp_path):
    benchmark.run_benchmark(robots=["seed_7dof", "puma560"], n=5, seed=3, peers=[],
                                      warmup=1, out_dir=tmp_path, plot=False,
                                      log=lambda msg: None)
    data = json.loads((tmp_path / "results.json").read_text())
    assert (tmp_path / "results.md").read_text().startswith("IK benchmark")
    assert data["meta"]["n"] == 5 and data["meta"]["rng_seed"] == 3
    assert data["meta"]["seed_kinds"] == ["mid", "random", "near"]
    # puma560 is the rtb-data URDF through load_robot (velocity 0: it warned), seed_7dof the
    # robot file
    assert "rtb-data" in data["robots"]["puma560"]["source"]
    assert any("velocity" in w for w in data["robots"]["puma560"]["load_warnings"])
    for name in ("seed_7dof", "puma560"):
        for kind in ("mid", "random", "near"):
            entry = data["robots"][name]["seeds"][kind]
            assert set(entry["solvers"]) == {benchmark.OURS}
            s = entry["solvers"][benchmark.OURS]
            for key in ("success_rate", "median_time", "mean_time", "p99_time",
                        "mean_iterations", "mean_restarts", "limit_violations",
                        "failure_statuses", "samples"):
                assert key in s
            assert len(s["samples"]["time"]) == 5
            assert 0.0 <= s["success_rate"] <= 1.0


def test_seed_kinds(robot):
    qs, _ = benchmark.sample_problems(robot, 50, 1)
    mid = benchmark.sample_seeds(robot, qs, "mid", 1)
    assert np.all(mid == robot.mid)
    rand = benchmark.sample_seeds(robot, qs, "random", 1)
    assert all(robot.within_limits(q) for q in rand) and np.ptp(rand, axis=0).min() > 0.5
    near = benchmark.sample_seeds(robot, qs, "near", 1)
    assert all(robot.within_limits(q) for q in near)
    assert np.max(np.abs(near - qs)) <= benchmark.NEAR and np.max(np.abs(near - qs)) > 0.05
    with pytest.raises(ValueError):
        benchmark.sample_seeds(robot, qs, "far", 1)


def test_peer_tolerances_match_ours():
    assert benchmark.RTB_TOL == pytest.approx(0.5 * 1e-5 ** 2)
    # TRAC-IK bounds each twist component by eps: sqrt(3) eps is the norm it implies
    assert np.sqrt(3) * benchmark.TRACIK_EPS == pytest.approx(1e-5)
