"""Case 2 (eqs. 18-26) and the option combinations of issue 12: the compiled minimiser of
eq. 21 inside the polytope of eqs. 23-26 against scipy, singular seeds, the euler residual
with each Jacobian, zero weights, refused combinations. Every solution is checked by
independent FK (conftest.assert_solution) and against the limits."""
import numpy as np
import pytest
from scipy.optimize import LinearConstraint, minimize, minimize_scalar
from scipy.spatial.transform import Rotation

from ros2_residual_ik import InvalidOptionError, solve
from ros2_residual_ik.ik.objectives import make_objective
from support.case2 import case2_correction
from support.robots import eight_dof

from conftest import assert_solution, assert_within_limits

SEVEN_DOF = ["panda", "iiwa14", "seed_7dof"]
NAMED = ["M1", "M2", "M3", "paper"]


def near_targets(robot, count, seed=0, spread=0.4, around=None):
    rng = np.random.default_rng(seed)
    centre = robot.mid if around is None else around
    out = []
    for _ in range(count):
        q = np.clip(centre + rng.uniform(-spread, spread, robot.n), robot.lower, robot.upper)
        out.append(robot.fk(q))
    return out


def random_targets(robot, count, seed=0):
    rng = np.random.default_rng(seed)
    return [robot.fk(robot.random_q(rng)) for _ in range(count)]


def home_poses(robot):
    """The solver's default seed (the middle of the limits) and the all-zero pose clipped
    into the limits: both are singular (stretched) on iiwa14 and seed_7dof, and panda's
    clipped zero pose has its elbow almost straight."""
    return [robot.mid.copy(), np.clip(np.zeros(robot.n), robot.lower, robot.upper)]


# -- the compiled minimiser of eq. 21 against scipy ------------------------------------

def _random_step_problem(robot, rng, k_rows=6):
    """A Case 2 step at a random configuration: J, r, q and the seed."""
    q = robot.random_q(rng)
    J = robot.jacobian(q)
    r = rng.normal(0.0, 0.05, 6)
    q_start = robot.random_q(rng)
    return q, J, r, q_start


def _scipy_step(robot, objective, q, J, r, q_start, ridx, aidx, box):
    """The same eq. 19-26 step, solved by scipy: dR = a + b dA (a = J_R^-1 r,
    b = -J_R^-1 J_A), bounds of eq. 23 on dA and of eq. 24 on dR, Z(q + delta)."""
    JR, JA = J[:, ridx], J[:, aidx]
    a = np.linalg.solve(JR, r)
    b = -np.linalg.solve(JR, JA)
    lo = np.where(robot.limited, robot.lower - q, -np.inf)
    hi = np.where(robot.limited, robot.upper - q, np.inf)
    Z = make_objective(objective, robot)

    def step(dA):
        d = np.empty(robot.n)
        d[aidx] = dA
        d[ridx] = a + b @ dA
        return d

    def f(dA):
        return Z(q + step(np.atleast_1d(dA)), q_start)
    bounds = [(max(lo[i], -box), min(hi[i], box)) for i in aidx]
    if aidx.size == 1:
        # eq. 26: the interval of dA that keeps every dR within its limits
        L, U = bounds[0]
        for j, i in enumerate(ridx):
            c, v_hi, v_lo = b[j, 0], hi[i] - a[j], lo[i] - a[j]
            if c > 0:
                U, L = min(U, v_hi / c), max(L, v_lo / c)
            elif c < 0:
                U, L = min(U, v_lo / c), max(L, v_hi / c)
        if L > U:
            return None, f, step
        res = minimize_scalar(f, bounds=(L, U), method="bounded", options={"xatol": 1e-12})
        # the same Z(q + step(t)) on a dense grid, the grid's steps made at once (step(t)
        # one by one cost five times the objective itself)
        grid = np.linspace(L, U, 4001)
        steps = np.empty((grid.size, robot.n))
        steps[:, aidx[0]] = grid
        steps[:, ridx] = a + grid[:, None] * b[:, 0]
        vals = [Z(x, q_start) for x in q + steps]
        best = min(res.fun, min(vals))
        return best, f, step
    cons = LinearConstraint(b, lo[ridx] - a, hi[ridx] - a)
    best = np.inf
    for x0 in [np.zeros(aidx.size)] + [np.array([0.5 * (lb + ub) for lb, ub in bounds])]:
        res = minimize(f, x0, method="SLSQP", bounds=bounds, constraints=[cons],
                       options={"ftol": 1e-14, "maxiter": 500})
        viol = max(0.0, np.max(b @ res.x - (hi[ridx] - a)), np.max((lo[ridx] - a) - b @ res.x))
        if res.success and viol < 1e-9:
            best = min(best, res.fun)
    return (best if np.isfinite(best) else None), f, step


def _compare_steps_with_scipy(robot, objective, seed, limit_tol, z_rel):
    """On 60 random step problems: every compiled Case 2 step satisfies eq. 18 (J delta =
    r), stays within the limits and its Z is no higher than scipy's (relative ``z_rel``);
    the number of problems both answered."""
    Zf = make_objective(objective, robot)
    rng = np.random.default_rng(seed)
    compared = 0
    for _ in range(60):
        q, J, r, q_start = _random_step_problem(robot, rng)
        ok, delta, ridx, aidx = case2_correction(
            robot, J, r, q, q_start, Zf, box=20.0)
        if not ok:
            continue
        ref, _, _ = _scipy_step(robot, objective, q, J, r, q_start, ridx, aidx, 20.0)
        if ref is None:
            continue
        compared += 1
        np.testing.assert_allclose(J @ delta, r, atol=1e-8 * (1 + np.abs(r).max()))
        assert robot.within_limits(q + delta, tol=limit_tol)
        z = Zf(q + delta, q_start)
        assert z <= ref + z_rel * (1.0 + abs(ref)), (objective, z, ref)
    return compared


@pytest.mark.parametrize("objective", NAMED)
@pytest.mark.parametrize("name", SEVEN_DOF)
def test_compiled_case2_step_matches_scipy(robots, name, objective):
    """Step 2 Case 2 (a)-(e) compiled, against scipy's bounded scalar minimiser plus a
    dense grid (n - 6 = 1) on random states: the compiled step satisfies eq. 18
    (J delta = r), stays inside the polytope of eqs. 23-26, and its Z is no higher."""
    assert _compare_steps_with_scipy(robots[name], objective, 7, 1e-9, 1e-7) >= 20


@pytest.mark.parametrize("objective", ["M2", "M3", {"M2": 0.4, "M3": 1.0}, "M1", "paper"])
def test_compiled_case2_step_matches_scipy_with_two_free_joints(objective):
    """n - 6 = 2: the feasible set of dA is a polygon. Against SLSQP from two starts: the
    compiled answer satisfies eq. 18, is feasible, and its Z is no higher than scipy's by
    more than 1e-6 (relative)."""
    assert _compare_steps_with_scipy(eight_dof(), objective, 8, 1e-8, 1e-6) >= 15


# -- Case 2 solves ----------------------------------------------------------------------

@pytest.mark.parametrize("objective", NAMED)
@pytest.mark.parametrize("name", SEVEN_DOF)
def test_case2_solves_random_targets(robots, name, objective):
    robot = robots[name]
    for T in random_targets(robot, 25, seed=3):
        res = solve(robot, T, objective=objective, inverse="partitioned", timeout=0.5,
                    random_seed=0)
        assert res.success, (name, objective, res.message)
        assert_solution(robot, res.q, T)


@pytest.mark.parametrize("name", SEVEN_DOF)
def test_case2_from_singular_home_poses(robots, name):
    """Issue 12: on iiwa14 every Case 2 solve from the stretched zero pose raised a bare
    ValueError (linprog after a singular J^R). From each home pose, every objective, with
    and without restarts: only IKErrors may escape, and reachable targets are solved."""
    robot = robots[name]
    for seed in home_poses(robot):
        for objective in NAMED:
            for T in near_targets(robot, 4, seed=11, spread=0.6, around=seed) \
                    + random_targets(robot, 3, seed=12):
                for restarts in (False, True):
                    # any exception other than an IKError fails the test here
                    res = solve(robot, T, seed=seed, objective=objective,
                                inverse="partitioned", restarts=restarts, timeout=0.5,
                                random_seed=0)
                    assert_within_limits(robot, res.q)
                    if restarts:
                        assert res.success, (name, objective, res.message)
                    if res.success:
                        assert_solution(robot, res.q, T)


def test_case2_home_pose_target_itself(robots):
    """The target is the singular home pose itself: converged at once or after a step."""
    for name in SEVEN_DOF:
        robot = robots[name]
        for seed in home_poses(robot):
            T = robot.fk(seed)
            res = solve(robot, T, seed=seed, objective="M3", inverse="partitioned",
                        timeout=0.5)
            assert res.success, (name, res.message)
            assert_solution(robot, res.q, T)


@pytest.mark.parametrize("jacobian", ["analytic", "numeric", "broyden"])
def test_case2_with_each_jacobian(robots, jacobian):
    robot = robots["panda"]
    for T in random_targets(robot, 12, seed=4):
        res = solve(robot, T, objective="M2", inverse="partitioned", jacobian=jacobian,
                    timeout=1.0, random_seed=0)
        assert res.success, (jacobian, res.message)
        assert_solution(robot, res.q, T)


def test_case2_position_only(robots):
    """Position-only on a 7-joint arm leaves 4 free joints per step (m = 3 rows)."""
    robot = robots["iiwa14"]
    for T in random_targets(robot, 10, seed=5):
        res = solve(robot, T, objective="M3", inverse="partitioned", position_only=True,
                    timeout=1.0, random_seed=0)
        assert res.success, res.message
        assert_solution(robot, res.q, T, position_only=True)


def test_case2_objective_is_lower_than_generalized_inverse_per_target(robots):
    """From the middle of the limits, M3 (eq. 48) of Case 2's answer is below the
    generalized inverse's answer on most targets and on average."""
    robot = robots["panda"]
    Z = make_objective("M3", robot)
    better = compared = 0
    z2 = zg = 0.0
    for T in random_targets(robot, 40, seed=6):
        gi = solve(robot, T, inverse="generalized", timeout=0.5, random_seed=0)
        c2 = solve(robot, T, objective="M3", timeout=0.5, random_seed=0)
        assert c2.success and gi.success
        assert_solution(robot, c2.q, T)
        compared += 1
        a, b = Z(c2.q, robot.mid), Z(gi.q, robot.mid)
        better += a < b
        z2 += a
        zg += b
    assert z2 < zg
    assert better >= 0.8 * compared, (better, compared)


def test_objective_mode_keeps_the_best_it_finds(robots):
    """Objective mode is anytime: with the same random seed its first attempt is speed
    mode's, so its answer's Z can only be lower or equal."""
    robot = robots["iiwa14"]
    Z = make_objective("M3", robot)
    for T in random_targets(robot, 8, seed=9):
        fast = solve(robot, T, objective="M3", timeout=0.02, random_seed=3)
        best = solve(robot, T, objective="M3", mode="objective", timeout=0.02,
                     random_seed=3)
        assert fast.success and best.success
        assert_solution(robot, best.q, T)
        assert best.objective == pytest.approx(Z(best.q, robot.mid))
        assert best.objective <= fast.objective + 1e-12


def test_distance_mode_on_a_redundant_arm_is_no_farther_than_speed(robots):
    robot = robots["panda"]
    rng = np.random.default_rng(10)
    for _ in range(8):
        q_goal = robot.random_q(rng)
        T = robot.fk(q_goal)
        seed = np.clip(q_goal + rng.uniform(-0.3, 0.3, robot.n), robot.lower, robot.upper)
        fast = solve(robot, T, seed=seed, timeout=0.02, random_seed=1)
        near = solve(robot, T, seed=seed, mode="distance", timeout=0.02, random_seed=1)
        assert near.success
        assert_solution(robot, near.q, T)
        if fast.success:
            assert np.linalg.norm(near.q - seed) <= np.linalg.norm(fast.q - seed) + 1e-9


def test_manipulability_objective_raises_manipulability(robots):
    """Beyond the paper: Z = -sqrt(det(J J^T)) (TRAC-IK's Manip1 measure) in Case 2."""
    robot = robots["panda"]
    up = total = 0
    for T in random_targets(robot, 15, seed=13):
        gi = solve(robot, T, timeout=0.5, random_seed=0)
        mm = solve(robot, T, objective="manipulability", timeout=0.5, random_seed=0)
        assert mm.success and gi.success
        assert_solution(robot, mm.q, T)

        def w(q):
            J = robot.jacobian(q)
            return np.sqrt(max(0.0, np.linalg.det(J @ J.T)))
        assert mm.objective == pytest.approx(-w(mm.q), rel=1e-9, abs=1e-12)
        up += w(mm.q) > w(gi.q)
        total += 1
    assert up >= 0.8 * total


# -- option combinations (issue 12) ------------------------------------------------------

@pytest.mark.parametrize("jacobian", ["analytic", "numeric"])
@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_euler_residual_converges_with_its_jacobian(robots, name, jacobian):
    """Issue 12: residual='euler' (eq. 5) never converged with the analytic Jacobian
    (0/50); the analytic Jacobian's angular rows are now mapped to eq. 5's angle rates."""
    robot = robots[name]
    solved = 0
    Ts = random_targets(robot, 30, seed=14)
    for T in Ts:
        res = solve(robot, T, residual="euler", jacobian=jacobian, timeout=0.2,
                    random_seed=0)
        if res.success:
            assert_solution(robot, res.q, T)
            solved += 1
    assert solved >= 0.9 * len(Ts), (name, jacobian, solved)


def test_euler_residual_with_broyden_is_refused(robots):
    """Broyden's secant updates across eq. 5's branch jumps solved 1 of 50 at 5 ms."""
    T = robots["ur5"].fk(np.zeros(6))
    with pytest.raises(InvalidOptionError, match="euler"):
        solve(robots["ur5"], T, residual="euler", jacobian="broyden")


def test_euler_jacobian_matches_the_residual(robots):
    """The analytic Jacobian for eq. 5 equals -dr/dq by central differences wherever the
    tilt is not near zero (the residual is singular there)."""
    from ros2_residual_ik.ik import steps
    from ros2_residual_ik.ik.residuals import EULER
    from ros2_residual_ik.model import kinematics
    robot = robots["panda"]
    rng = np.random.default_rng(20)
    chain = (robot.origins, robot.tip, robot.axes, robot.types,
             kinematics.workspace(robot.n))
    w = np.ones(6)
    checked = 0
    for _ in range(30):
        q = robot.random_q(rng)
        T = robot.fk(np.clip(q + rng.uniform(-0.4, 0.4, robot.n), robot.lower, robot.upper))
        Rt, pt = np.ascontiguousarray(T[:3, :3]), np.ascontiguousarray(T[:3, 3])
        r = np.empty(6)
        J = np.empty((6, robot.n))
        steps.evaluate(chain, q, Rt, pt, w, EULER, r, J, True)
        if abs(np.sin(r[4])) < 0.05 or abs(r[3]) > 1.4:
            continue      # near the singular tilt or an atan2 branch switch
        Jn = np.empty((6, robot.n))
        steps.numeric_jacobian(chain, q, Rt, pt, w, EULER, 1e-7, Jn)
        # position rows: the analytic Jacobian omits the -omega x r_pos term of eq. 4
        np.testing.assert_allclose(J[3:], Jn[3:], atol=1e-5)
        checked += 1
    assert checked >= 10


def test_ypr_residual_converges_with_each_jacobian(robots):
    robot = robots["ur5"]
    for jacobian in ("analytic", "broyden"):
        solved = 0
        Ts = random_targets(robot, 20, seed=15)
        for T in Ts:
            res = solve(robot, T, residual="ypr", jacobian=jacobian, timeout=0.2,
                        random_seed=0)
            if res.success:
                assert_solution(robot, res.q, T)
                solved += 1
        assert solved >= 0.9 * len(Ts), (jacobian, solved)


def _counted_errors(robot, q, T, weights):
    """Independent check: EE-frame position error and rotation-vector components (scipy),
    over the axes whose weight is not zero."""
    Ta = robot.fk(q)
    w = np.asarray(weights, float) > 0
    dp = Ta[:3, :3].T @ (T[:3, 3] - Ta[:3, 3])
    rv = Rotation.from_matrix(Ta[:3, :3].T @ T[:3, :3]).as_rotvec()
    return np.linalg.norm(dp[w[:3]]), np.linalg.norm(rv[w[3:]])


@pytest.mark.parametrize("weights", [(1, 1, 1, 1, 1, 0), (1, 1, 1, 0, 0, 0),
                                     (1, 0, 1, 1, 1, 1), (2, 2, 2, 0.5, 0, 0.5)])
@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_zero_weight_axis_does_not_count(robots, name, weights):
    """Issue 12: weights=(1,1,1,1,1,0) failed with G = 2.7e-33. An axis of weight zero
    (end-effector frame) is left out of the success test, as position-only leaves the
    orientation out."""
    robot = robots[name]
    for T in random_targets(robot, 12, seed=16):
        res = solve(robot, T, weights=weights, timeout=0.2, random_seed=0)
        assert res.success, (weights, res.message)
        pe, re = _counted_errors(robot, res.q, T, weights)
        assert pe <= 1e-5 and re <= 1e-5, (pe, re)
        assert_within_limits(robot, res.q)


def test_zero_weight_with_per_axis_tolerances(robots):
    robot = robots["panda"]
    T = random_targets(robot, 1, seed=17)[0]
    res = solve(robot, T, weights=(1, 1, 1, 1, 1, 0),
                tolerances=(1e-4, 1e-4, 1e-4, 1e-4, 1e-4, 1e-4), timeout=0.2)
    assert res.success, res.message
    Ta = robot.fk(res.q)
    rv = Rotation.from_matrix(Ta[:3, :3].T @ T[:3, :3]).as_rotvec()
    assert np.all(np.abs(rv[:2]) <= 1e-4)


def test_partitioned_without_objective_is_refused(robots):
    T = robots["panda"].fk(robots["panda"].mid)
    with pytest.raises(InvalidOptionError, match="objective"):
        solve(robots["panda"], T, inverse="partitioned")


@pytest.mark.parametrize("value", [-2, -5, 1.5, "3"])
def test_bad_max_restarts_is_refused(robots, value):
    T = robots["ur5"].fk(np.zeros(6))
    with pytest.raises(InvalidOptionError, match="max_restarts"):
        solve(robots["ur5"], T, max_restarts=value)


@pytest.mark.parametrize("value", [-1, -1e-9, float("nan"), float("inf"), "x"])
def test_bad_seed_limit_tolerance_is_refused(robots, value):
    T = robots["ur5"].fk(np.zeros(6))
    with pytest.raises(InvalidOptionError, match="seed_limit_tolerance"):
        solve(robots["ur5"], T, seed_limit_tolerance=value)


def test_max_restarts_is_kept(robots):
    robot = robots["ur5"]
    T = np.eye(4)
    T[:3, 3] = (3.0, 0.0, 0.0)      # out of reach: every attempt fails
    for m in (0, 1, 4):
        res = solve(robot, T, max_restarts=m, timeout=1.0)
        assert not res.success and res.restarts == m


def test_python_callable_objective(robots):
    """A Python callable cannot run inside the compiled Case 2 step: refused there with a
    named error; with the generalized inverse it ranks solutions in objective mode."""
    robot = robots["panda"]
    T = random_targets(robot, 1, seed=18)[0]

    def f(q, q_start):
        return float(np.sum((q - q_start) ** 2))
    with pytest.raises(InvalidOptionError, match="callable"):
        solve(robot, T, objective=f, inverse="partitioned")
    with pytest.raises(InvalidOptionError, match="callable"):
        solve(robot, T, objective=f)      # auto would pick Case 2 on 7 joints
    res = solve(robot, T, objective=f, inverse="generalized", mode="objective",
                timeout=0.02, random_seed=0)
    assert res.success
    assert_solution(robot, res.q, T)
    assert res.objective == pytest.approx(f(res.q, robot.mid))
    ur5 = robots["ur5"]
    T6 = random_targets(ur5, 1, seed=19)[0]
    res = solve(ur5, T6, objective=f, mode="objective", timeout=0.02, random_seed=0)
    assert res.success


def test_unknown_objective_names_are_refused(robots):
    T = robots["panda"].fk(robots["panda"].mid)
    for bad in ("M4", {"M1": -1.0}, {"speed": 1.0}, {}, 3):
        with pytest.raises(InvalidOptionError, match="objective"):
            solve(robots["panda"], T, objective=bad)


# -- the deadline inside the kernels ------------------------------------------------------

def test_compiled_clock_is_perf_counter():
    """The kernels compare deadlines from time.perf_counter() with clock.monotonic()."""
    import time

    from ros2_residual_ik.ik.clock import monotonic
    for _ in range(100):
        a = time.perf_counter()
        b = monotonic()
        c = time.perf_counter()
        assert a <= b <= c


@pytest.mark.parametrize("case2", [0, 1])
def test_attempt_stops_at_a_past_deadline(robots, case2):
    """An attempt whose deadline has passed stops before its first step (outcome
    DEADLINE), and the solve reports a timeout with the best effort within the limits."""
    from ros2_residual_ik import Solver
    from ros2_residual_ik.ik import steps
    robot = robots["panda"]
    solver = Solver(robot, objective="M3" if case2 else None)
    p = solver._problem
    T = random_targets(robot, 1, seed=21)[0]
    Rt, pt = np.ascontiguousarray(T[:3, :3]), np.ascontiguousarray(T[:3, 3])
    out = steps.solve_attempt(p.chain, Rt, pt, p.w, p.rows, p.kind, robot.mid.copy(),
                              robot.lower, robot.upper, robot.limited, p.jacobian,
                              p.step_rule, p.limit_rule, 100, 10, p.params, np.empty(0),
                              np.empty(0, dtype=np.int64), case2, p.zw, robot.mid,
                              robot.mid, robot.max_velocity, robot.max_acceleration, 8, 0.0)
    assert out[1] == steps.DEADLINE and out[2] == 0
    far = T.copy()
    far[:3, 3] *= 3.0
    res = solver.solve(far)
    assert not res.success and res.status.value == "timeout"
    assert_within_limits(robot, res.q)


# -- bench/case2_bench.py's bookkeeping -----------------------------------------------------

def test_case2_bench_compares_only_targets_both_solved(robots):
    """The per-target comparison of the benchmark counts a target only when both answers
    passed the oracle, and splits lower / equal / higher correctly."""
    from bench import case2_bench

    def rec(value, ok=True, t=0.001):
        return {"q": np.array([value]), "ok": ok, "time": t}
    a = [rec(1.0), rec(2.0), rec(3.0), rec(0.0, ok=False), rec(1.0, t=0.006)]
    b = [rec(2.0), rec(2.0), rec(1.0), rec(5.0), rec(9.0)]
    c = case2_bench.compare(a, b, lambda q: float(q[0]))
    assert c["n_both"] == 3
    assert c["better"] == pytest.approx(1 / 3) and c["equal"] == pytest.approx(1 / 3)
    assert c["worse"] == pytest.approx(1 / 3)
    up = case2_bench.compare(a, b, lambda q: float(q[0]), lower_is_better=False,
                             limit=np.inf)
    assert up["n_both"] == 4 and up["worse"] == pytest.approx(2 / 4)
    robot = robots["panda"]
    q = robot.mid
    J = robot.jacobian(q)
    assert case2_bench.manipulability(robot, q) == pytest.approx(
        np.sqrt(np.linalg.det(J @ J.T)))
