"""The solver core: every step rule, Jacobian and residual; Case 1 and Case 2; limits; bad
input. Each answer is checked by independent FK against its target and against the limits."""
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ros2_residual_ik import (
    ConfigError,
    EmptyChainError,
    InvalidOptionError,
    InvalidSeedError,
    InvalidTargetError,
    Joint,
    Robot,
    Status,
    load_robot,
    solve,
)
from ros2_residual_ik.ik.objectives import make_objective
from ros2_residual_ik.model.config import robot_from_parameters
from support.robots import eight_dof

from conftest import SHIPPED, assert_solution, assert_within_limits, config_path


def targets(robot, count, seed=0):
    rng = np.random.default_rng(seed)
    return [robot.fk(robot.random_q(rng)) for _ in range(count)]


def near_targets(robot, count, seed=0, spread=0.3):
    """Targets reachable by a short move from the middle of the limits."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        q = robot.mid + rng.uniform(-spread, spread, robot.n)
        q = np.clip(q, robot.lower, robot.upper)
        out.append(robot.fk(q))
    return out


@pytest.mark.parametrize("name", SHIPPED)
def test_default_solve_reaches_random_targets(robots, name):
    robot = robots[name]
    for T in targets(robot, 40, seed=1):
        res = solve(robot, T, timeout=0.5, random_seed=0)
        assert res.success, res.message
        assert res.status is Status.CONVERGED
        assert_solution(robot, res.q, T)
        assert res.position_error <= 1e-5 and res.orientation_error <= 1e-5


@pytest.mark.parametrize("step_rule", ["trust_region", "line_search", "levenberg_marquardt"])
@pytest.mark.parametrize("jacobian", ["analytic", "numeric", "broyden"])
@pytest.mark.parametrize("name", ["seed_7dof", "puma560", "ur5"])
def test_each_step_rule_and_jacobian_converges(robots, name, step_rule, jacobian):
    robot = robots[name]
    for T in targets(robot, 12, seed=2):
        res = solve(robot, T, step_rule=step_rule, jacobian=jacobian, residual="rotvec",
                    timeout=2.0, random_seed=0)
        assert res.success, (step_rule, jacobian, res.message)
        assert_solution(robot, res.q, T)


@pytest.mark.parametrize("residual", ["xyz", "rotvec", "ypr", "euler"])
def test_each_residual_converges_from_nearby(robots, residual):
    robot = robots["seed_7dof"]
    jac = "numeric" if residual in ("euler", "ypr") else "analytic"
    for T in near_targets(robot, 10, seed=3):
        res = solve(robot, T, residual=residual, jacobian=jac, timeout=2.0, random_seed=0)
        assert res.success, (residual, res.message)
        assert_solution(robot, res.q, T)


def test_rotvec_converges_where_eq7_saturates(robots):
    """From a seed whose orientation is ~180 deg away, eq. 7's residual vanishes (sin pi = 0)
    but the rotation vector still points the way; no restarts allowed."""
    robot = robots["seed_7dof"]
    q_goal = np.array([0.1, 0.2, 0.3, 0.2, 0.5, 0.4, 0.3])
    T = robot.fk(q_goal)
    seed = q_goal.copy()
    seed[6] -= np.pi - 0.05
    res = solve(robot, T, seed=seed, residual="rotvec", restarts=False)
    assert res.success, res.message
    assert_solution(robot, res.q, T)
    xyz = solve(robot, T, seed=seed, residual="xyz", restarts=False)
    assert xyz.iterations >= res.iterations or not xyz.success


@pytest.mark.parametrize("strategy", ["shrink", "clamp"])
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_no_solution_ever_violates_a_limit(robots, strategy, data):
    """Also when the target is unreachable and the answer is only the best effort."""
    name = data.draw(st.sampled_from(SHIPPED))
    robot = robots[name]
    u = np.array(data.draw(st.lists(st.floats(0, 1), min_size=robot.n, max_size=robot.n)))
    q = robot.lower + u * (robot.upper - robot.lower)
    T = robot.fk(q)
    if data.draw(st.booleans()):
        T = T.copy()
        T[:3, 3] *= data.draw(st.floats(1.0, 5.0))   # often out of reach
    res = solve(robot, T, limit_strategy=strategy, timeout=0.01, random_seed=1)
    assert_within_limits(robot, res.q)
    if res.success:
        assert_solution(robot, res.q, T)


def planar_3r():
    """A 3-joint planar arm (n < 6): it reaches any (x, y) with any heading in its plane."""
    params = {"joint_names": ["j1", "j2", "j3"], "dh_a": [1.0, 0.8, 0.5],
              "dh_alpha": [0.0, 0.0, 0.0], "dh_d": [0.0, 0.0, 0.0],
              "lower_limits": [-3.0] * 3, "upper_limits": [3.0] * 3,
              "max_velocity": [1.0] * 3, "max_acceleration": [1.0] * 3}
    return robot_from_parameters(params)


def test_fewer_than_six_joints_give_the_least_squares_solution():
    """n = 3 < 6 and a target out of the plane: eq. 15's least-squares correction drives
    the solver to a stationary point of G, the same minimum scipy's least squares finds."""
    from scipy.optimize import least_squares

    from ros2_residual_ik.ik.residuals import ROTVEC, residual
    robot = planar_3r()
    T = robot.fk([0.3, 0.5, -0.4])
    T[2, 3] = 0.2                          # 0.2 above the plane: unreachable exactly
    # a large xi makes the local-minimum test (eq. 34) wait for a small gradient
    res = solve(robot, T, residual="rotvec", restarts=False, xi=1e4)
    assert not res.success and res.status is Status.LOCAL_MINIMUM

    def r_of(q):
        Ta = robot.fk(q)
        r = np.empty(6)
        residual(np.ascontiguousarray(Ta[:3, :3]), np.ascontiguousarray(Ta[:3, 3]),
                 np.ascontiguousarray(T[:3, :3]), np.ascontiguousarray(T[:3, 3]), ROTVEC, r)
        return r
    ref = least_squares(r_of, robot.mid, xtol=1e-14, ftol=1e-14, gtol=1e-14)
    G_ours = float(np.sum(r_of(res.q) ** 2))
    assert G_ours == pytest.approx(float(np.sum(ref.fun ** 2)), abs=1e-7)
    assert G_ours == pytest.approx(0.04, abs=1e-6)   # only the out-of-plane 0.2 remains
    assert_within_limits(robot, res.q)


def test_position_only_with_few_joints():
    robot = planar_3r()
    T = robot.fk([0.3, 0.5, -0.4])
    T[:3, :3] = np.eye(3)                 # a heading the arm cannot match here
    res = solve(robot, T, position_only=True, timeout=0.5)
    assert res.success
    assert_solution(robot, res.q, T, position_only=True)


@pytest.mark.parametrize("objective", ["M1", "M2", "M3", "paper"])
def test_case2_objective_ends_lower_than_pseudoinverse(robots, objective):
    """n = 7 > 6: Case 2 (eqs. 18-26) optimises Z over the feasible domain at each step.
    Its solutions' Z is lower than the plain pseudoinverse solutions' on most targets and
    in total; on none is it more than 0.1 % higher (each step's optimum is local)."""
    robot = robots["seed_7dof"]
    Z = make_objective(objective, robot)
    seed = robot.mid + 0.2
    better = 0
    total2 = totalp = 0.0
    for T in near_targets(robot, 8, seed=5, spread=0.8):
        # the same step rule for both (Case 2's default, the trust region): the test is
        # about the inverse
        # a long timeout: on a loaded machine the 5 ms default cut Case 2's polishing short
        plain = solve(robot, T, seed=seed, restarts=False, inverse="generalized",
                      step_rule="trust_region", timeout=0.5)
        case2 = solve(robot, T, seed=seed, restarts=False, objective=objective, timeout=0.5)
        if not (plain.success and case2.success):
            continue
        assert_solution(robot, case2.q, T)
        z2, zp = Z(case2.q, seed), Z(plain.q, seed)
        assert z2 <= zp * 1.001 + 1e-9, (objective, z2, zp)
        better += z2 < zp - 1e-6
        total2 += z2
        totalp += zp
    assert better >= 4
    assert total2 < totalp


def test_case2_on_a_robot_with_two_redundant_joints():
    """n - 6 = 2: the feasible domain of dA is a polygon; the compiled minimiser (Hildreth's
    QP for M3) keeps Z below the generalized inverse's."""
    robot = eight_dof()
    Z = make_objective("M3", robot)
    q_goal = np.array([0.3, -0.4, 0.5, 0.2, -0.3, 0.4, 0.2, -0.1])
    T = robot.fk(q_goal)
    seed = q_goal + 0.2
    case2 = solve(robot, T, seed=seed, restarts=False, objective="M3", timeout=0.5)
    plain = solve(robot, T, seed=seed, restarts=False, timeout=0.5)
    assert case2.success and plain.success
    assert_solution(robot, case2.q, T)
    assert Z(case2.q, seed) < Z(plain.q, seed)


def test_paper_example(robots):
    """Section V: theta(0) to FK(theta(1)) with objective 45 converges to G < 1e-10 within
    the limits. The paper reports 13 iterations; we report ours beside it."""
    from ros2_residual_ik.ik import paper
    robot = robots["seed_7dof"]
    out = paper.run(robot)
    res = out["result"]
    assert res.success
    assert out["G_final"] < 1e-10
    assert_solution(robot, res.q, out["target"])
    assert out["within_limits"]
    assert out["objective"] <= out["objective_pseudoinverse"]
    print(f"paper example: {out['iterations']} iterations (paper: 13)")
    assert out["iterations"] <= 30
    # the optimum lies near the paper's printed solution (eq. 49)
    assert np.max(np.abs(res.q - paper.THETA_1)) < 0.05


def test_continuous_joints_are_wrapped():
    joints = [Joint("c1", "continuous", axis=[0, 0, 1]),
              Joint("r2", "revolute", origin=np.array([[1, 0, 0, 0.5], [0, 1, 0, 0],
                                                       [0, 0, 1, 0], [0, 0, 0, 1.0]]),
                    axis=[0, 0, 1], lower=-2, upper=2)]
    robot = Robot(joints, tip=np.array([[1, 0, 0, 0.4], [0, 1, 0, 0], [0, 0, 1, 0],
                                        [0, 0, 0, 1.0]]))
    assert np.isinf(robot.lower[0]) and np.isinf(robot.upper[0])
    T = robot.fk([3.0, 1.0])
    res = solve(robot, T, seed=[9.0, 0.5], position_only=True, timeout=1.0)
    assert res.success
    assert -np.pi < res.q[0] <= np.pi
    assert_solution(robot, res.q, T, position_only=True)


def test_distance_mode_returns_the_solution_closest_to_the_seed(robots):
    robot = robots["puma560"]          # 6 joints: up to 8 discrete solutions
    rng = np.random.default_rng(11)
    for _ in range(5):
        q_goal = robot.random_q(rng)
        T = robot.fk(q_goal)
        seed = np.clip(q_goal + 0.05, robot.lower, robot.upper)
        far = robot.random_q(rng)
        fast = solve(robot, T, seed=far, timeout=0.02, random_seed=1)
        near = solve(robot, T, seed=seed, mode="distance", timeout=0.02, random_seed=1)
        assert near.success
        assert_solution(robot, near.q, T)
        assert np.linalg.norm(near.q - seed) <= np.linalg.norm(q_goal - seed) + 1e-4
        assert fast.restarts <= near.restarts or fast.success


def test_objective_mode_returns_the_best_objective(robots):
    robot = robots["panda"]
    Z = make_objective("M3", robot)
    T = targets(robot, 1, seed=12)[0]
    fast = solve(robot, T, timeout=0.05, random_seed=2)
    best = solve(robot, T, mode="objective", objective="M3", inverse="generalized",
                 timeout=0.05, random_seed=2)
    assert best.success
    assert_solution(robot, best.q, T)
    assert best.objective == pytest.approx(Z(best.q, robot.mid))
    assert best.objective <= Z(fast.q, robot.mid) + 1e-9


def test_unreachable_target_times_out_with_best_effort_in_limits(robots):
    robot = robots["ur5"]
    T = np.eye(4)
    T[:3, 3] = (3.0, 0.0, 0.0)      # 3 m: far outside the UR5's 0.85 m reach
    res = solve(robot, T, timeout=0.01)
    assert not res.success
    assert res.status is Status.TIMEOUT
    assert res.position_error > 1.0
    assert_within_limits(robot, res.q)
    res = solve(robot, T, restarts=False)
    assert res.status in (Status.LOCAL_MINIMUM, Status.MAX_ITERATIONS)


def test_weights_and_per_axis_tolerances(robots):
    robot = robots["iiwa14"]
    T = targets(robot, 1, seed=13)[0]
    res = solve(robot, T, tolerances=[1e-3, 1e-3, 1e-3, np.inf, np.inf, np.inf],
                timeout=0.5)
    assert res.success
    # by FK, not the solver's own report (test_modes checks each axis)
    assert_solution(robot, res.q, T, tol=np.sqrt(3) * 1e-3, position_only=True)
    res = solve(robot, T, weights=[1, 1, 1, 0.5, 0.5, 0.5], timeout=0.5)
    assert res.success
    assert_solution(robot, res.q, T)


def test_history_records_G_and_step_types(robots):
    robot = robots["seed_7dof"]
    T = near_targets(robot, 1, seed=14)[0]
    res = solve(robot, T, history=True, restarts=False)
    assert res.success and res.history
    Gs = [h["G"] for h in res.history]
    assert all(b < a for a, b in zip(Gs, Gs[1:], strict=False))       # eq. 28 holds at every step
    assert Gs[-1] < 1e-10
    assert {h["step"] for h in res.history[:-1]} <= {"newton", "gradient", "dogleg"}


def test_broyden_recomputes_the_true_jacobian_every_m_iterations(robots):
    robot = robots["seed_7dof"]
    for T in near_targets(robot, 5, seed=15):
        for m in (1, 3, 10):
            res = solve(robot, T, jacobian="broyden", jacobian_refresh=m, timeout=0.5)
            assert res.success
            assert_solution(robot, res.q, T)


# -- bad input ------------------------------------------------------------------------

def test_target_with_nan_is_refused(robots):
    T = np.eye(4)
    T[0, 3] = np.nan
    with pytest.raises(InvalidTargetError, match="NaN"):
        solve(robots["ur5"], T)


def test_non_orthonormal_rotation_is_refused(robots):
    T = np.eye(4)
    T[:3, :3] *= 1.01
    with pytest.raises(InvalidTargetError, match="orthonormal"):
        solve(robots["ur5"], T)
    T = np.diag([1.0, 1.0, -1.0, 1.0])
    with pytest.raises(InvalidTargetError, match="reflection"):
        solve(robots["ur5"], T)
    with pytest.raises(InvalidTargetError, match="4x4"):
        solve(robots["ur5"], np.eye(3))


def test_seed_of_wrong_length_or_nan_is_refused(robots):
    T = robots["ur5"].fk(np.zeros(6))
    with pytest.raises(InvalidSeedError, match="6 joints"):
        solve(robots["ur5"], T, seed=[0.0] * 5)
    with pytest.raises(InvalidSeedError, match="NaN"):
        solve(robots["ur5"], T, seed=[0.0] * 5 + [np.nan])


def test_seed_outside_limits_is_refused_and_slightly_outside_is_clipped(robots):
    robot = robots["panda"]
    T = robot.fk(robot.mid)
    seed = robot.mid.copy()
    seed[3] = robot.upper[3] + 0.1
    with pytest.raises(InvalidSeedError, match="panda_joint4"):
        solve(robot, T, seed=seed)
    seed[3] = robot.upper[3] + 1e-4            # encoder noise: clipped, then solved
    res = solve(robot, T, seed=seed, timeout=1.0)
    assert res.success
    assert_solution(robot, res.q, T)


def test_unknown_or_bad_options_are_refused(robots):
    T = robots["ur5"].fk(np.zeros(6))
    with pytest.raises(InvalidOptionError, match="unknown"):
        solve(robots["ur5"], T, step_size=1)
    with pytest.raises(InvalidOptionError, match="step_rule"):
        solve(robots["ur5"], T, step_rule="newton")
    with pytest.raises(InvalidOptionError, match="timeout"):
        solve(robots["ur5"], T, timeout=0)
    with pytest.raises(InvalidOptionError, match="n > 6"):
        solve(robots["ur5"], T, inverse="partitioned")
    with pytest.raises(InvalidOptionError, match="objective"):
        solve(robots["ur5"], T, mode="objective")


def test_empty_chain_and_inconsistent_config_are_refused():
    with pytest.raises(EmptyChainError):
        Robot([])
    base = {"joint_names": ["a", "b"], "dh_a": [0.0, 1.0], "dh_alpha": [0.0, 0.0],
            "dh_d": [0.0, 0.0], "lower_limits": [-1.0, -1.0], "upper_limits": [1.0, 1.0],
            "max_velocity": [1.0, 1.0], "max_acceleration": [1.0, 1.0]}
    robot_from_parameters(base)
    with pytest.raises(ConfigError, match="dh_a"):
        robot_from_parameters(dict(base, dh_a=[0.0]))
    with pytest.raises(ConfigError, match="upper_limits"):
        robot_from_parameters(dict(base, upper_limits=[1.0, "x"]))
    with pytest.raises(ConfigError, match="lower"):
        robot_from_parameters(dict(base, lower_limits=[2.0, -1.0]))
    with pytest.raises(EmptyChainError, match="joint_names"):
        robot_from_parameters(dict(base, joint_names=[]))


def test_unknown_solver_setting_in_a_robot_file_is_named():
    base = {"joint_names": ["a"], "dh_a": [1.0], "dh_alpha": [0.0], "dh_d": [0.0],
            "lower_limits": [-1.0], "upper_limits": [1.0], "max_velocity": [1.0],
            "max_acceleration": [1.0]}
    with pytest.raises(ConfigError, match="solver.residul"):
        robot_from_parameters(dict(base, **{"solver.residul": "rotvec"}))


def test_shipped_robot_files_load_with_their_solver_settings():
    for name in SHIPPED:
        robot = load_robot(config_path(name))
        assert robot.solver_settings.get("tolerance") == 1e-5
        assert robot.n >= 6


def test_solves_on_a_robot_loaded_from_urdf():
    robot = load_robot(config_path("ur5_urdf"))
    for T in targets(robot, 15, seed=21):
        res = solve(robot, T, timeout=0.5, random_seed=0)
        assert res.success, res.message
        assert_solution(robot, res.q, T)


def test_prismatic_joint_scara():
    """A SCARA (R R P R, n = 4 < 6) reaches FK targets exactly, with the prismatic joint
    within its stroke."""
    params = {"joint_names": ["shoulder", "elbow", "quill", "wrist"],
              "joint_types": ["revolute", "revolute", "prismatic", "revolute"],
              "dh_a": [0.4, 0.3, 0.0, 0.0], "dh_alpha": [0.0, np.pi, 0.0, 0.0],
              "dh_d": [0.5, 0.0, 0.1, 0.05], "dh_theta": [0.0, 0.0, 0.0, 0.0],
              "lower_limits": [-2.5, -2.5, 0.0, -3.0], "upper_limits": [2.5, 2.5, 0.3, 3.0],
              "max_velocity": [2.0, 2.0, 0.5, 4.0], "max_acceleration": [5.0, 5.0, 2.0, 8.0]}
    robot = robot_from_parameters(params)
    for T in targets(robot, 15, seed=22):
        res = solve(robot, T, timeout=0.5, random_seed=0)
        assert res.success, res.message
        assert_solution(robot, res.q, T)
        assert 0.0 <= res.q[2] <= 0.3
