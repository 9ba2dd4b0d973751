"""Paths of the solver core that other tests do not reach: every named error for bad
options, targets and seeds; the residuals of eqs. 4-7 and the rotation vector against
values computed by hand; the sign convention of the Jacobian and of Case 2; held joints,
the stall and local-minimum tests; max_restarts and random_seed; motion_time."""
import math

import numpy as np
import pytest

from ros2_residual_ik import InvalidOptionError, InvalidSeedError, InvalidTargetError, Status, solve
from ros2_residual_ik.model.config import robot_from_parameters
from ros2_residual_ik.oracle import pose_errors
from support.geometry import rot_x as Rx
from support.geometry import rot_y as Ry
from support.geometry import rot_z as Rz

from conftest import assert_solution, assert_within_limits

PI = math.pi


def axis_angle(u, t):
    """Rodrigues' formula, written out: the rotation by t about the unit axis u."""
    u = np.asarray(u, float) / np.linalg.norm(u)
    K = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
    return np.eye(3) + math.sin(t) * K + (1 - math.cos(t)) * K @ K


def residual_of(kind, Rt, Ra=None, pa=None, pt=None):
    Ra = np.eye(3) if Ra is None else Ra
    pa = np.zeros(3) if pa is None else pa
    pt = np.zeros(3) if pt is None else pt
    from ros2_residual_ik.ik.residuals import RESIDUALS, residual
    r = np.empty(6)
    angle = residual(np.ascontiguousarray(Ra, float), np.asarray(pa, float),
                     np.ascontiguousarray(Rt, float), np.asarray(pt, float),
                     RESIDUALS[kind], r)
    return r, angle


# -- bad input: a named error, never a crash ----------------------------------------------

def seven_joint(robots):
    return robots["panda"]


BAD_OPTIONS = [
    (dict(inverse="partitioned"), "objective"),             # Case 2 without an objective
    (dict(residual="quaternion"), "residual"),
    (dict(jacobian="symbolic"), "jacobian"),
    (dict(limit_strategy="ignore"), "limit_strategy"),
    (dict(mode="fastest"), "mode"),
    (dict(inverse="pseudo"), "inverse"),
    (dict(tolerance=-1e-5), "tolerance"),
    (dict(tolerance=float("nan")), "tolerance"),
    (dict(timeout=float("inf")), "timeout"),
    (dict(timeout="fast"), "timeout"),
    (dict(dstep=0.0), "dstep"),
    (dict(dstep=30.0), "dstep"),                             # above dmax
    (dict(xi=-1.0), "xi"),
    (dict(beta=1.0), "beta"),
    (dict(nu_factor=1.0), "nu_factor"),
    (dict(jacobian_refresh=0), "jacobian_refresh"),
    (dict(max_iterations=0), "max_iterations"),
    (dict(epsilon=0.0), "epsilon"),
    (dict(weights=[1, 1, 1]), "weights"),
    (dict(weights=[1, 1, 1, 1, 1, -1]), "weights"),
    (dict(weights=[1, 1, 1, 1, 1, float("nan")]), "weights"),
    (dict(weights=[0, 0, 0, 0, 0, 0]), "weights are zero"),
    (dict(tolerances=[1e-3] * 5), "tolerances"),
    (dict(tolerances=[1e-3] * 5 + [float("nan")]), "tolerances"),
    (dict(objective="M4"), "M4"),
    (dict(objective={"M1": 1.0, "M9": 1.0}), "M9"),
    (dict(objective={"M1": -1.0}), "M1"),
    (dict(objective=3.0), "objective"),
    (dict(objective="M3", step_rule="levenberg_marquardt"), "Levenberg"),
    (dict(mode="objective"), "objective"),
]


@pytest.mark.parametrize("options, text", BAD_OPTIONS,
                         ids=[f"{'-'.join(map(str, o))}" for o, _ in BAD_OPTIONS])
def test_bad_option_is_an_invalid_option_error(robots, options, text):
    robot = seven_joint(robots)
    T = robot.fk(robot.mid + 0.3)           # not the seed's pose: the solver must iterate
    with pytest.raises(InvalidOptionError, match=text):
        solve(robot, T, **options)


@pytest.mark.parametrize("target, text", [
    ([["a"] * 4] * 4, "not numeric"),
    (np.eye(4)[:3], "4x4"),
    (np.r_[np.eye(4)[:3], [[0.0, 0.0, 1.0, 1.0]]], "last row"),
    (np.diag([1.0, 1.0, 1.0, 2.0]), "last row"),
    (np.full((4, 4), np.inf), "NaN or inf"),
])
def test_bad_target_is_an_invalid_target_error(robots, target, text):
    with pytest.raises(InvalidTargetError, match=text):
        solve(robots["ur5"], target)


@pytest.mark.parametrize("seed, text", [
    (["a"] * 6, "not a list of numbers"),
    ([[0.0] * 6, [0.0] * 6], "12 values"),
    ([0.0] * 5 + [np.inf], "NaN or inf"),
])
def test_bad_seed_is_an_invalid_seed_error(robots, seed, text):
    robot = robots["ur5"]
    with pytest.raises(InvalidSeedError, match=text):
        solve(robot, robot.fk(np.zeros(6)), seed=seed)


# -- residuals against hand-computed values -------------------------------------------------

def test_eq4_position_residual_is_in_the_actual_end_effector_frame():
    """r_xyz = R_a^T (p_t - p_a): the tool turned 90 deg about z, the target 2 along base
    y, so 2 along the tool's x."""
    r, _ = residual_of("xyz", np.eye(3), Ra=Rz(PI / 2), pa=[1.0, 0.0, 0.0], pt=[1.0, 2.0, 0.0])
    np.testing.assert_allclose(r[:3], [2.0, 0.0, 0.0], atol=1e-15)


@pytest.mark.parametrize("angle", [0.0, 0.3, 1.2, PI / 2, 2.5, PI])
def test_eq7_is_sin_of_the_angle_times_the_axis(angle):
    """Eq. 7: the skew part of R_e, sin(angle) u; it vanishes at 180 deg, while the true
    angle returned beside it does not."""
    u = np.array([1.0, -2.0, 0.5]) / np.linalg.norm([1.0, -2.0, 0.5])
    Ra = Rx(0.4) @ Rz(-0.7)
    r, true_angle = residual_of("xyz", Ra @ axis_angle(u, angle), Ra=Ra)
    np.testing.assert_allclose(r[3:], math.sin(angle) * u, atol=1e-15)
    assert true_angle == pytest.approx(angle, abs=1e-12)


def test_eq5_euler_angles_and_the_second_branch():
    """Eq. 5, Z-Y-Z Euler angles of R_e = Rz(phi) Ry(theta) Rz(psi). With |phi| > 90 deg
    the code takes the other atan2 branch, (phi - 180, -theta, psi + 180), the same
    rotation."""
    r, _ = residual_of("euler", Rz(0.3) @ Ry(0.5) @ Rz(-0.2))
    np.testing.assert_allclose(r[3:], [0.3, 0.5, -0.2], atol=1e-14)
    r, _ = residual_of("euler", Rz(2.0) @ Ry(0.5) @ Rz(-0.2))
    np.testing.assert_allclose(r[3:], [2.0 - PI, -0.5, -0.2 + PI], atol=1e-14)
    np.testing.assert_allclose(Rz(r[3]) @ Ry(r[4]) @ Rz(r[5]), Rz(2.0) @ Ry(0.5) @ Rz(-0.2),
                               atol=1e-14)


def test_eq6_yaw_pitch_roll_rows_about_x_y_z():
    """Eq. 6, R_e = Rz(phi) Ry(theta) Rx(psi): the rows hold (psi, theta, phi), the
    rotations about x, y and z."""
    r, _ = residual_of("ypr", Rz(0.4) @ Ry(-0.3) @ Rx(0.2))
    np.testing.assert_allclose(r[3:], [0.2, -0.3, 0.4], atol=1e-14)


@pytest.mark.parametrize("angle", [1e-9, 1e-7, 0.5, 3.0, PI - 1e-3, PI - 1.1e-4, PI - 9e-5,
                                   PI - 5e-5, PI - 1e-7, PI - 1e-10])
@pytest.mark.parametrize("axis", [[1.0, -2.0, 0.5], [0.1, 0.2, -3.0], [4.0, 0.3, 0.2]])
def test_rotation_vector_is_angle_times_axis_up_to_pi(angle, axis):
    """Angle times the unit axis on both sides of the near-pi branch (1e-4 from pi), for
    axes whose largest component is each of x, y and z."""
    u = np.asarray(axis) / np.linalg.norm(axis)
    r, true_angle = residual_of("rotvec", axis_angle(u, angle))
    np.testing.assert_allclose(r[3:], angle * u, atol=2e-12)
    assert true_angle == pytest.approx(angle, abs=1e-12)


def test_rotation_vector_at_exactly_pi_has_either_sign():
    u = np.array([0.1, 0.2, -3.0]) / np.linalg.norm([0.1, 0.2, -3.0])
    r, angle = residual_of("rotvec", axis_angle(u, PI))
    assert angle == pytest.approx(PI, abs=1e-12)
    assert min(np.abs(r[3:] - PI * u).max(), np.abs(r[3:] + PI * u).max()) < 1e-12


# -- sign convention (docs/paper-notes.md) -----------------------------------------------

@pytest.mark.parametrize("kind", ["xyz", "rotvec"])
def test_residual_moves_by_minus_the_manipulator_jacobian(robots, kind):
    """At the target, r(q + d) = r(q) - J d to first order, J being the end-effector-frame
    manipulator Jacobian: so the Newton step is d = J^+ r."""
    robot = robots["seed_7dof"]
    q = np.array([0.2, -0.4, 0.6, 0.3, -0.5, 0.1, 0.7])
    T = robot.fk(q)
    J = robot.jacobian(q)
    d = np.array([1.0, -0.5, 0.3, 0.2, -0.1, 0.4, -0.6]) * 1e-6
    A = robot.fk(q + d)
    r, _ = residual_of(kind, T[:3, :3], Ra=A[:3, :3], pa=A[:3, 3], pt=T[:3, 3])
    np.testing.assert_allclose(r, -J @ d, atol=1e-11)


def test_case2_correction_solves_the_linearised_residual(robots):
    """Eqs. 18-20 in this convention: dR = a + b dA with a = (J^R)^-1 r and
    b = -(J^R)^-1 J^A; the assembled correction satisfies J d = r for any dA, and the
    one Case 2 picks also does."""
    from ros2_residual_ik.ik.objectives import make_objective
    from ros2_residual_ik.ik.redundancy import solve_reduced
    from support.case2 import case2_correction
    robot = robots["panda"]
    rng = np.random.default_rng(3)
    q = robot.mid + rng.uniform(-0.3, 0.3, robot.n)
    J = robot.jacobian(q)
    r = rng.normal(size=6) * 1e-2
    ridx, aidx = np.arange(6), np.array([6])
    X, _ = solve_reduced(np.ascontiguousarray(J[:, ridx]),
                         np.ascontiguousarray(np.column_stack([r, J[:, aidx]])))
    a, b = X[:, 0], -X[:, 1:]          # delta_R = (J^R)^-1 r - (J^R)^-1 J^A delta_A
    for dA in (np.array([0.0]), np.array([0.3]), np.array([-1.2])):
        delta = np.empty(7)
        delta[aidx] = dA
        delta[ridx] = a + b @ dA
        np.testing.assert_allclose(J @ delta, r, atol=1e-12)
    ok, delta, _, _ = case2_correction(robot, J, r, q, q, make_objective("M3", robot))
    assert ok
    np.testing.assert_allclose(J @ delta, r, atol=1e-10)


# -- beyond the paper: held joints, stall, local minimum ------------------------------------

def test_a_joint_on_its_limit_pushed_outward_is_held():
    """bounded_correction: joint 2 sits on its upper limit and the Newton correction
    pushes it further out, so its column is dropped and the other six joints make the
    whole correction."""
    from ros2_residual_ik.ik.steps import bounded_correction, newton_correction
    rng = np.random.default_rng(8)
    J = rng.normal(size=(6, 7))
    r = rng.normal(size=6)
    rows = np.arange(6)
    lower, upper = -np.ones(7), np.ones(7)
    limited = np.ones(7, dtype=bool)
    q = np.zeros(7)
    q[2] = upper[2]
    if newton_correction(J, r, rows)[2] < 0:
        r = -r                                  # make the free correction push joint 2 out
    assert newton_correction(J, r, rows)[2] > 0
    d, J_used = bounded_correction(J, r, rows, q, lower, upper, limited)
    assert d[2] == 0.0 and np.all(J_used[:, 2] == 0.0)
    np.testing.assert_allclose(J @ d, r, atol=1e-10)
    # pulled inward, the same joint is not held
    d_in, _ = bounded_correction(J, -r, rows, q, lower, upper, limited)
    assert d_in[2] < 0


def test_stall_and_local_minimum_tests_with_hand_values():
    """Stall: at every window-th iteration, G not halved since the last check. Eq. 34:
    G >= xi |g| means a local minimum."""
    from ros2_residual_ik.ik.steps import local_minimum, stalled
    assert stalled(8, 0.6, 1.0, 8) and not stalled(8, 0.4, 1.0, 8)
    assert not stalled(7, 0.9, 1.0, 8) and not stalled(0, 1.0, 1.0, 8)
    assert stalled(6, 0.9, 1.0, 6) and not stalled(8, 0.9, 1.0, 6)
    assert local_minimum(1.0, 0.05, 20.0) and not local_minimum(1.0, 0.06, 20.0)


def test_a_stalled_run_ends_as_a_local_minimum(robots):
    """Out of reach, without restarts, the run stops on the stall or eq. 34 test well
    before max_iterations, and reports LOCAL_MINIMUM with its best effort in the limits."""
    robot = robots["ur5"]
    T = np.eye(4)
    T[:3, 3] = (2.0, 0.0, 0.3)
    res = solve(robot, T, restarts=False, max_iterations=100, history=True)
    assert res.status is Status.LOCAL_MINIMUM and not res.success
    assert res.iterations < 100
    assert_within_limits(robot, res.q)


# -- restarts --------------------------------------------------------------------------------

@pytest.mark.parametrize("max_restarts", [0, 1, 5])
def test_max_restarts_bounds_the_restarts(robots, max_restarts):
    robot = robots["ur5"]
    T = np.eye(4)
    T[:3, 3] = (3.0, 0.0, 0.0)                  # out of reach: every attempt fails
    res = solve(robot, T, timeout=10.0, max_restarts=max_restarts, random_seed=0)
    assert res.restarts == max_restarts
    assert not res.success and res.status is not Status.TIMEOUT
    assert_within_limits(robot, res.q)


def test_random_seed_makes_restarts_reproducible(robots):
    """The same random_seed gives the same restarts and the same answer; distance mode
    with a bounded number of restarts does not depend on the clock."""
    robot = robots["puma560"]
    rng = np.random.default_rng(9)
    differ = 0
    for _ in range(5):
        T = robot.fk(robot.random_q(rng))
        seed = robot.random_q(rng)
        kwargs = dict(seed=seed, mode="distance", timeout=5.0, max_restarts=60)
        a = solve(robot, T, random_seed=7, **kwargs)
        b = solve(robot, T, random_seed=7, **kwargs)
        c = solve(robot, T, random_seed=8, **kwargs)
        assert a.success and b.success and c.success
        assert_solution(robot, a.q, T)
        np.testing.assert_array_equal(a.q, b.q)
        assert a.iterations == b.iterations and a.restarts == b.restarts == 60
        differ += a.iterations != c.iterations
    assert differ >= 1                          # another seed draws other restarts


# -- eq. 7's false zero at 180 deg ------------------------------------------------------------

def scara(**overrides):
    return robot_from_parameters({**{
        "joint_names": ["shoulder", "elbow", "quill", "wrist"],
        "joint_types": ["revolute", "revolute", "prismatic", "revolute"],
        "dh_a": [0.4, 0.3, 0.0, 0.0], "dh_alpha": [0.0, PI, 0.0, 0.0],
        "dh_d": [0.5, 0.0, 0.1, 0.05], "dh_theta": [0.0, 0.0, 0.0, 0.0],
        "lower_limits": [-2.5, -2.5, 0.0, -3.0], "upper_limits": [2.5, 2.5, 0.3, 3.0],
        "max_velocity": [2.0, 2.0, 0.5, 4.0], "max_acceleration": [5.0, 5.0, 2.0, 8.0]},
        **overrides})


def test_a_target_flipped_180_degrees_is_never_reported_solved():
    """A SCARA's tool axis always points the same way. A target with that axis flipped
    (180 deg about the tool's x) has a reachable position, and eq. 7's residual is zero
    at the flip, but the solve must fail: the true angle is pi."""
    robot = scara()
    rng = np.random.default_rng(4)
    for _ in range(10):
        T = robot.fk(robot.random_q(rng))
        T[:3, :3] = T[:3, :3] @ Rx(PI)
        res = solve(robot, T, residual="xyz", timeout=0.02, random_seed=0)
        assert not res.success, res.message
        position, angle = pose_errors(T, robot.fk(res.q))
        assert angle > PI - 1e-3
        assert res.orientation_error == pytest.approx(angle, abs=1e-6)


# -- motion time (eq. 46, objective M1) -----------------------------------------------------

def test_motion_time_against_hand_values():
    """eq. 46's tau_i, as objective M1 computes it (objectives.motion_time), against
    values worked out by hand. v = 2, a = 10: the ramps take 0.2 s and cover 0.4 rad.
    1 rad: 0.2 + 0.3 cruising + 0.2 = 0.7 s. 0.1 rad: a triangle, 2 sqrt(0.1 / 10) = 0.2 s.
    0.4 rad: both, 0.4 s."""
    from ros2_residual_ik.ik.objectives import make_objective, motion_time
    for d, tau in ((1.0, 0.7), (-1.0, 0.7), (0.1, 0.2), (0.4, 0.4), (0.0, 0.0)):
        assert motion_time(d, 2.0, 10.0) == pytest.approx(tau, abs=1e-15)
    # Table I's wrist joint: v = 10, a = 25, ramps 0.4 s over 4 rad; 1 rad is a triangle
    assert motion_time(1.0, 10.0, 25.0) == pytest.approx(0.4)
    assert motion_time(5.0, 10.0, 25.0) == pytest.approx(0.5 + 0.4)
    # M1 is the slowest joint's tau (eq. 46): 0.7 s of the 1 rad move above
    robot = scara(max_velocity=[2.0] * 4, max_acceleration=[10.0] * 4)
    M1 = make_objective("M1", robot)
    q_start = robot.mid.copy()
    assert M1(q_start + np.array([0.1, -1.0, 0.0, 0.4]), q_start) == pytest.approx(0.7)
    assert M1(q_start + np.array([0.1, 0.0, 0.0, 0.4]), q_start) == pytest.approx(0.4)


@pytest.mark.parametrize("name, options", [
    ("panda", {}), ("ur5", {}), ("puma560", {}), ("panda", {"residual": "euler"}),
    ("ur5", {"limit_strategy": "clamp"}), ("ur5", {"position_only": True})])
def test_the_compiled_default_attempt_is_the_general_one_step_for_step(robots, name,
                                                                       options):
    """Speed mode's solve runs steps.trust_region_attempt (Case 1, the analytic Jacobian,
    the trust region, in less code); the Python loop, taken with history=True, runs the
    general steps.solve_attempt. With the restarts' generator seeded, the two must give the
    same answers bit for bit: the same iterates, iterations, restarts and outcome."""
    from ros2_residual_ik import Solver
    robot = robots[name]
    fast = Solver(robot, timeout=1.0, random_seed=7, max_restarts=12, **options)
    loop = Solver(robot, timeout=1.0, random_seed=7, max_restarts=12, history=True,
                  **options)
    assert fast._speed_args is not None and loop._speed_args is None
    rng = np.random.default_rng(11)
    for _ in range(25):
        T = robot.fk(robot.random_q(rng))
        seed = robot.random_q(rng)
        a, b = fast.solve(T, seed=seed), loop.solve(T, seed=seed)
        assert (a.success, a.status, a.iterations, a.restarts) == \
            (b.success, b.status, b.iterations, b.restarts)
        np.testing.assert_array_equal(a.q, b.q)
        assert a.position_error == b.position_error
        assert a.orientation_error == b.orientation_error
