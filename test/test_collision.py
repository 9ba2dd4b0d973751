"""The collision model (model/collision.py) and collision-free IK (avoid_collisions): the
SRDF filter, adjacent links, obstacles, a target whose nearest solution collides,
IN_COLLISION naming the pair, DH capsules and the robot file's keys. Every solution is
checked by FK against its target, the joint limits, and the mesh check of the original
URDF (pinocchio on the raw meshes, not the hulls the solver checks)."""
import functools
import textwrap

import numpy as np
import pytest

from bench.real_urdfs import ARMS_BY_NAME, installed, load_with_srdf, srdf_path, urdf_path
from ros2_residual_ik import ConfigError, InvalidOptionError, Solver, Status, load_robot
from ros2_residual_ik.model import collision
from ros2_residual_ik.model.config import robot_from_parameters

from conftest import assert_solution

pytestmark = pytest.mark.skipif(not installed("example-robot-data"),
                                reason="example-robot-data not installed")


@pytest.fixture(scope="module")
def panda():
    return load_with_srdf("panda")


@pytest.fixture(scope="module")
def ur5():
    return load_with_srdf("ur5")


@functools.cache
def _mesh_model(arm_name):
    """pinocchio's model and collision geometry of an arm's URDF, built once per arm
    (reading and building the meshes is what a check cost, hundreds of times a test)."""
    import pinocchio as pin
    arm = ARMS_BY_NAME[arm_name]
    xml = open(urdf_path(arm)).read()
    model = pin.buildModelFromXML(xml)
    geom = pin.buildGeomFromUrdfString(model, xml, pin.GeometryType.COLLISION,
                                       package_dirs=collision.package_dirs())
    geom.addAllCollisionPairs()
    pin.removeCollisionPairsFromXML(model, geom, open(srdf_path(arm.name)).read(), False)
    return model, geom


def mesh_contact(robot, q):
    """An independent check: pinocchio on the URDF's original meshes (no hulls), all
    pairs but those the SRDF disables and adjacent links."""
    import pinocchio as pin
    model, geom = _mesh_model({"ur5_robot": "ur5"}.get(robot.name, robot.name))
    qp = robot.collision.configuration(q)
    data, gdata = model.createData(), pin.GeometryData(geom)   # fresh state every check
    return pin.computeCollisions(model, data, geom, gdata, qp, False)


def free_targets(robot, count, seed):
    """Tip poses of random collision-free configurations."""
    checker = robot.collision.checker()
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < count:
        q = robot.random_q(rng)
        if checker.contact(q) is None:
            out.append((q, robot.fk(q)))
    return out


# -- the model ---------------------------------------------------------------------------
def test_srdf_pairs_and_adjacent_links_are_not_checked(panda):
    arm = ARMS_BY_NAME["panda"]
    plain = load_robot(urdf_path(arm), arm.base_link, arm.tip_link)
    disabled = collision.disabled_pairs(srdf_path("panda"))
    with_srdf = {frozenset(p) for p in panda.collision.pairs}
    without = {frozenset(p) for p in plain.collision.pairs}
    assert len(with_srdf) < len(without)
    assert not with_srdf & disabled
    assert (without - with_srdf) <= disabled
    # adjacent links are never paired, with or without an SRDF
    for a, b in (("panda_link1", "panda_link2"), ("panda_link4", "panda_link5"),
                 ("panda_link0", "panda_link1")):
        assert frozenset((a, b)) not in without


def test_a_folded_arm_collides_and_the_pair_is_named(ur5):
    checker = ur5.collision.checker()
    q = np.zeros(6)
    assert checker.contact(q) is None
    q_folded = np.array([0.0, -1.0, 2.9, 0.0, 0.0, 0.0])  # the forearm into the upper arm
    contact = checker.contact(q_folded)
    assert contact is not None and mesh_contact(ur5, q_folded)
    assert {contact.first, contact.second} <= {link for p in ur5.collision.pairs for link in p}


def test_random_states_agree_with_the_mesh_check_where_the_hulls_are_free(panda):
    """Hulls are conservative: a state free of collision for the hulls is free for the
    meshes too."""
    checker = panda.collision.checker()
    rng = np.random.default_rng(3)
    free = 0
    for _ in range(300):
        q = panda.random_q(rng)
        if checker.contact(q) is None:
            free += 1
            assert not mesh_contact(panda, q), q
    assert free > 200


# -- collision-free IK -------------------------------------------------------------------
def test_answers_with_avoid_collisions_never_collide(ur5):
    """ur5 answers a few % of targets from collision-free states with a colliding
    solution; with avoid_collisions none collides and all are solved."""
    plain = Solver(ur5, timeout=0.05)
    avoid = Solver(ur5, timeout=0.2, avoid_collisions=True)
    colliding_plain = 0
    for _q, T in free_targets(ur5, 150, seed=5):
        r = plain.solve(T)
        colliding_plain += r.success and mesh_contact(ur5, r.q)
        a = avoid.solve(T)
        assert a.success, a.message
        assert_solution(ur5, a.q, T)
        assert not mesh_contact(ur5, a.q), a.q
    assert colliding_plain > 0     # the test would catch a checker that finds nothing


def test_a_target_whose_nearest_solution_collides_gets_a_free_one(ur5):
    plain = Solver(ur5)
    checker = ur5.collision.checker()
    for _q, T in free_targets(ur5, 400, seed=7):
        r = plain.solve(T)
        if r.success and checker.contact(r.q) is not None:
            break
    else:
        pytest.fail("no target whose first solution collides")
    a = Solver(ur5, timeout=0.2).solve(T, avoid_collisions=True)
    assert a.success and a.status is Status.CONVERGED
    assert_solution(ur5, a.q, T)
    assert checker.contact(a.q) is None and not mesh_contact(ur5, a.q)


def test_in_collision_names_the_pair_when_every_candidate_collides(ur5):
    checker = ur5.collision.checker()
    for _q, T in free_targets(ur5, 400, seed=11):
        r = Solver(ur5, max_restarts=0).solve(T)
        if r.success and checker.contact(r.q) is not None:
            break
    else:
        pytest.fail("no target whose first solution collides")
    a = Solver(ur5, max_restarts=0, avoid_collisions=True).solve(T)
    assert not a.success and a.status is Status.IN_COLLISION
    assert a.contact == checker.contact(a.q)
    assert str(a.contact) in a.message
    assert ur5.within_limits(a.q)


def test_distance_mode_ranks_only_free_solutions(ur5):
    solver = Solver(ur5, mode="distance", timeout=0.1, avoid_collisions=True)
    checker = ur5.collision.checker()
    for _q, T in free_targets(ur5, 30, seed=13):
        a = solver.solve(T, seed=ur5.mid)
        assert a.success
        assert_solution(ur5, a.q, T)
        assert checker.contact(a.q) is None


def test_an_obstacle_added_at_run_time_changes_the_answer(panda):
    robot = load_with_srdf("panda")      # its own world
    checker = robot.collision.checker()
    q, T = free_targets(robot, 1, seed=17)[0]
    solver = Solver(robot, avoid_collisions=True, timeout=0.2)
    first = solver.solve(T, seed=q)
    assert first.success and np.allclose(first.q, q, atol=1e-3)
    # a sphere around the elbow (link 4's origin) of that solution
    elbow = robot.fk(q, all_frames=True)[3][:3, 3]
    robot.collision.world.add(collision.obstacle("ball", collision.Sphere(0.06),
                                                 _translation(elbow)))
    c = checker.contact(q)
    assert c is not None and "obstacle:ball" in (c.first, c.second)
    second = solver.solve(T, seed=q)
    if second.success:
        assert_solution(robot, second.q, T)
        assert checker.contact(second.q) is None
        assert not np.allclose(second.q, q, atol=1e-3)
    else:
        assert second.status is Status.IN_COLLISION
    robot.collision.world.remove("ball")
    assert checker.contact(q) is None


def test_a_tip_inside_an_obstacle_is_in_collision_with_it(panda):
    robot = load_with_srdf("panda")
    q, T = free_targets(robot, 1, seed=19)[0]
    robot.collision.world.add(collision.obstacle("block", collision.Box((0.3, 0.3, 0.3)),
                                                 _translation(T[:3, 3])))
    a = Solver(robot, avoid_collisions=True, timeout=0.01).solve(T, seed=q)
    assert a.status is Status.IN_COLLISION and not a.success
    assert "obstacle:block" in (a.contact.first, a.contact.second)


def test_avoid_collisions_without_geometry_is_refused():
    robot = robot_from_parameters(_dh_params())
    with pytest.warns(collision.CollisionWarning, match="no collision geometry"):
        assert robot.collision is None
    with pytest.raises(InvalidOptionError, match="no collision geometry"):
        Solver(robot, avoid_collisions=True)


# -- DH capsules and the robot file ------------------------------------------------------
def _dh_params(**extra):
    params = {"joint_names": ["j1", "j2", "j3"], "dh_a": [0.0, 0.5, 0.5],
              "dh_alpha": [np.pi / 2, 0.0, 0.0], "dh_d": [0.3, 0.0, 0.0],
              "lower_limits": [-3.0] * 3, "upper_limits": [3.0] * 3,
              "max_velocity": [1.0] * 3, "max_acceleration": [2.0] * 3}
    params.update(extra)
    return params


def test_dh_capsules_collide_when_the_arm_folds_onto_its_base():
    # a joint's link frame has the joint's axis as z; DH's a_i runs along its x
    robot = robot_from_parameters(_dh_params(**{
        "collision.capsules.base_link": [0, 0, 0, 0, 0, 0.15, 0.06],
        "collision.capsules.j2": [0, 0, 0, 0.5, 0, 0, 0.04],
        "collision.capsules.j3": [0, 0, 0, 0.5, 0, 0, 0.04]}))
    model = robot.collision
    # base_link-j1 and j2-j3 are adjacent; j1's link has no capsule
    assert model is not None and model.pairs == [("base_link", "j2"), ("base_link", "j3")]
    checker = model.checker()
    assert checker.contact(np.array([0.0, 0.5, 0.0])) is None
    folded = np.array([0.0, 0.5, -2.9])      # the forearm back down onto the base
    assert checker.contact(folded) == collision.Contact("base_link", "j3")


def test_robot_file_obstacles_padding_and_typos(tmp_path):
    text = textwrap.dedent("""\
        residual_ik:
          ros__parameters:
            kinematics: urdf
            urdf_path: {urdf}
            srdf_path: {srdf}
            base_frame: panda_link0
            tip_frame: panda_link8
            collision:
              padding: 0.01
              obstacles:
                table: {{shape: box, size: [1.0, 1.0, 0.02], xyz: [0.5, 0.0, -0.05]}}
        """).format(urdf=urdf_path(ARMS_BY_NAME["panda"]), srdf=srdf_path("panda"))
    path = tmp_path / "panda.yaml"
    path.write_text(text)
    robot = load_robot(path)
    assert robot.collision.padding == 0.01
    assert [o.id for o in robot.collision.world.obstacles()] == ["table"]
    bad = tmp_path / "bad.yaml"
    bad.write_text(text.replace("padding", "paddin"))
    with pytest.raises(ConfigError, match="collision.padding"):
        load_robot(bad)
    bad.write_text(text.replace("shape: box", "shape: cube"))
    with pytest.raises(ConfigError, match="unknown shape 'cube'"):
        load_robot(bad)
    bad.write_text(text.replace("0.01", "-1"))
    with pytest.raises(ConfigError, match="collision.padding"):
        load_robot(bad)


def test_padding_makes_near_states_collide(ur5):
    near = np.array([0.0, -1.0, 2.5, 0.0, 0.0, 0.0])
    checker = ur5.collision.checker()
    padded = load_with_srdf("ur5", **{"collision.padding": 0.05}).collision.checker()
    assert checker.contact(near) is None
    assert padded.contact(near) is not None


def test_world_changes_are_seen_by_every_checker(panda):
    robot = load_with_srdf("panda")
    a, b = robot.collision.checker(), robot.collision.checker()
    q = robot.mid
    tip = robot.fk(q)[:3, 3]
    robot.collision.world.add(collision.obstacle("s", collision.Sphere(0.05),
                                                 _translation(tip)))
    assert a.contact(q) is not None and b.contact(q) is not None
    robot.collision.world.move("s", _translation(tip + [0.0, 0.0, 2.0]))
    assert a.contact(q) is None and b.contact(q) is None
    with pytest.raises(KeyError, match="no obstacle 'x'"):
        robot.collision.world.move("x", np.eye(4))


def test_motion_checks_find_a_collision_between_two_free_states(ur5):
    checker = ur5.collision.checker()
    q_a = np.array([0.0, -1.0, 2.0, 0.0, 0.0, 0.0])
    q_b = np.array([0.0, -1.0, 2.0, 0.0, 0.0, 0.0])
    q_b[2] = -2.0           # the elbow swings through the folded state
    q_c = np.array([0.0, -1.0, 3.1, 0.0, 0.0, 0.0])
    assert checker.contact(q_a) is None
    hit = checker.first_contact_between(q_a, q_c)
    assert hit is not None and 0 < hit[0] <= 1
    assert ur5.collision.motion_samples(q_a, q_b) >= 4.0 * ur5.collision.reach[2] / \
        ur5.collision.motion_step * 0.99


def _translation(p):
    T = np.eye(4)
    T[:3, 3] = p
    return T


@pytest.mark.parametrize("padding", [0.0, 0.02])
def test_the_broadphase_misses_no_pair(padding):
    """CollisionChecker.contact culls pairs by bounding boxes first; on random states,
    with padding and a world of boxes, it finds a collision whenever checking every pair
    one by one does, and the pair it names is closer than the padding (coal's distance)."""
    import pinocchio as pin
    robot = load_with_srdf("panda", **{"collision.padding": padding})
    world = robot.collision.world
    for k, xyz in enumerate(([0.5, 0.0, 0.3], [0.0, 0.5, 0.5], [-0.4, -0.3, 0.2])):
        world.add(collision.obstacle(f"b{k}", collision.Box((0.1, 0.2, 0.1)),
                                     _translation(xyz)))
    checker = robot.collision.checker()
    checker.contact(robot.mid)
    geometry = checker._geometry
    gdata = pin.GeometryData(geometry)
    for request in gdata.collisionRequests:
        request.security_margin = padding
    data = robot.collision.model.createData()
    index = {}
    for k, p in enumerate(geometry.collisionPairs):
        index.setdefault((checker._names[p.first], checker._names[p.second]), []).append(k)
    rng = np.random.default_rng(23)
    hits = 0
    for _ in range(400):
        q = robot.random_q(rng)
        c = checker.contact(q)
        plain = pin.computeCollisions(robot.collision.model, data, geometry, gdata,
                                      robot.collision.configuration(q), True)
        assert c is not None or not plain, q
        if c is not None:
            hits += 1
            closest = min(pin.computeDistance(geometry, gdata, k).min_distance
                          for k in index[(c.first, c.second)])
            assert closest <= padding + 1e-6, (q, c, closest)
    assert 20 < hits < 400


def test_the_shipped_panda_capsules_hold_the_urdf_meshes(panda):
    """config/panda.yaml's capsules (scripts/fit_capsules.py) hold example-robot-data's
    panda meshes: a state the mesh check finds in collision, the capsules find in
    collision too; and the mid-limit and home states are free."""
    import os

    from bench.common import home
    robot = load_robot(os.path.join(os.path.dirname(os.path.dirname(
        os.path.abspath(__file__))), "config", "panda.yaml"))
    checker = robot.collision.checker()
    assert checker.contact(robot.mid) is None and checker.contact(home(robot)) is None
    ready = np.array([0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4])
    assert checker.contact(ready) is None
    rng = np.random.default_rng(29)
    mesh_hits = 0
    for _ in range(300):
        q = robot.random_q(rng)
        if mesh_contact(panda, q):
            mesh_hits += 1
            assert checker.contact(q) is not None, q
    assert mesh_hits >= 5


def test_a_robot_file_disables_pairs_and_names_bodies_on_one_link_frame():
    from ros2_residual_ik.model.config import find_robot_config
    robot = load_robot(find_robot_config("panda"))
    pairs = {frozenset(p) for p in robot.collision.pairs}
    # the SRDF's pairs, in the file's collision.disabled_pairs, are not checked ...
    assert frozenset(("panda_link5", "panda_link7")) not in pairs
    assert frozenset(("panda_hand", "panda_link5")) not in pairs
    # ... the others are, with the hand and fingers as bodies of their own on link 7
    assert frozenset(("panda_leftfinger", "panda_link5")) in pairs
    assert robot.collision.checker().contact(robot.mid) is None
    params = {"collision.capsules.j2": [0, 0, 0, 0.5, 0, 0, 0.04],
              "collision.capsules.j3.tool": [0, 0, 0, 0.5, 0, 0, 0.04],
              "collision.capsules.base_link": [0, 0, 0, 0, 0, 0.15, 0.06]}
    model = robot_from_parameters(_dh_params(**params)).collision
    assert {frozenset(p) for p in model.pairs} == {frozenset(("base_link", "j2")),
                                                    frozenset(("base_link", "tool"))}
    model = robot_from_parameters(_dh_params(**params, **{
        "collision.disabled_pairs": ["tool", "base_link"]})).collision
    assert {frozenset(p) for p in model.pairs} == {frozenset(("base_link", "j2"))}
    for bad, match in ((["tool"], "two by two"), (["tool", "elbow"], "no link 'elbow'"),
                       ([1, 2], "two by two")):
        with pytest.raises(ConfigError, match=match):
            assert robot_from_parameters(_dh_params(**params, **{
                "collision.disabled_pairs": bad})).collision is None
    with pytest.raises(ConfigError, match="no link frame 'j9'"):
        assert robot_from_parameters(_dh_params(**{
            "collision.capsules.j9.x": [0] * 6 + [1]})).collision is None


def test_the_motion_check_finds_what_dense_sampling_finds():
    """planning.first_collision (conservative advancement) against states every 1 ms:
    every motion that collides somewhere is refused, at an instant in collision, no later
    than 2 ms after the first colliding sample."""
    from ros2_residual_ik.motion.planning import PlanningSettings, first_collision, plan_motion
    robot = load_with_srdf("ur5")
    T = np.eye(4)
    T[:3, 3] = [0.4, 0.2, 0.3]
    robot.collision.world.add(collision.obstacle("b", collision.Box((0.2, 0.2, 0.2)), T))
    checker = robot.collision.checker()
    solver = Solver(robot)
    qs = [q for q, _ in free_targets(robot, 40, seed=23)]
    refused = 0
    for a, b in zip(qs[::2], qs[1::2], strict=True):
        traj = plan_motion(solver, a, robot.fk(b), PlanningSettings(), goal=b).trajectory
        hit = first_collision(traj, checker)
        # the first sample in collision, if any (the later ones are not needed)
        dense = next((t for t in np.arange(0.0, traj.duration, 0.001)
                      if checker.contact(traj.at(float(t)).position) is not None), None)
        if dense is not None:
            assert hit is not None, "a colliding motion passed"
            assert hit[0] <= dense + 0.002
        if hit is not None:
            refused += 1
            assert checker.clearances(traj.at(hit[0]).position)[0].min() <= 0.0
    assert 0 < refused < 20


def test_positions_at_is_at_for_many_times():
    from ros2_residual_ik.motion.trajectory import MotionLimits, MotionState, joint_motion
    traj = joint_motion(MotionState.at_rest(np.zeros(3)), np.array([1.0, -0.5, 2.0]),
                        MotionLimits.of(3, np.ones(3), 2 * np.ones(3), 20 * np.ones(3)))
    times = np.linspace(-0.1, traj.duration + 0.1, 1001)
    expected = np.array([traj.at(float(t)).position for t in times])
    assert np.abs(traj.positions_at(times) - expected).max() < 1e-12
