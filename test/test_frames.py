"""frames.FrameBuffer without ROS: the tree, time interpolation and the errors, checked
against scipy's Rotation/Slerp as an independent reference."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from ros2_residual_ik.model.frames import (
    DisconnectedFramesError,
    ExtrapolationError,
    FrameBuffer,
    FrameTransformError,
    UnknownFrameError,
)
from ros2_residual_ik.oracle import pose_matrix as reference  # scipy's Rotation

RNG = np.random.default_rng(3)
WORLD_BASE = ([0.3, -0.2, 0.1], Rotation.from_euler("z", 0.7).as_quat())
TOOL_0 = ([1.0, 0.5, 0.8], Rotation.from_euler("xyz", [0.1, 0.2, 0.3]).as_quat())
TOOL_1 = ([1.2, 0.3, 0.9], Rotation.from_euler("xyz", [0.6, -0.4, 1.1]).as_quat())


@pytest.fixture
def tree():
    """world -> base_link (static), world -> tool (moving, samples at t = 10 and 11)."""
    buf = FrameBuffer(cache_time=10.0)
    buf.set_transform("world", "base_link", *WORLD_BASE, stamp=0.0, static=True)
    buf.set_transform("world", "tool", *TOOL_0, stamp=10.0)
    buf.set_transform("world", "tool", *TOOL_1, stamp=11.0)
    return buf


def test_static_link_and_its_inverse(tree):
    T_wb = reference(*WORLD_BASE)
    assert np.allclose(tree.lookup("world", "base_link"), T_wb)
    assert np.allclose(tree.lookup("base_link", "world"), np.linalg.inv(T_wb))
    assert np.allclose(tree.lookup("/world", "base_link", time=123.0), T_wb)  # static: any t
    assert np.allclose(tree.lookup("tool", "tool"), np.eye(4))


@pytest.mark.parametrize("u", [0.0, 0.25, 0.5, 0.9, 1.0])
def test_time_interpolation_lerp_and_slerp_through_the_common_ancestor(tree, u):
    slerp = Slerp([0.0, 1.0], Rotation.from_quat([TOOL_0[1], TOOL_1[1]]))
    xyz = (1 - u) * np.array(TOOL_0[0]) + u * np.array(TOOL_1[0])
    T_wt = reference(xyz, slerp([u]).as_quat()[0])
    expected = np.linalg.inv(reference(*WORLD_BASE)) @ T_wt
    assert np.allclose(tree.lookup("base_link", "tool", time=10.0 + u), expected, atol=1e-12)


def test_latest_common_time_is_the_oldest_newest_sample_on_the_path(tree):
    tree.set_transform("tool", "camera", [0, 0, 0.1], [0, 0, 0, 1], stamp=10.5)
    tree.set_transform("tool", "camera", [0, 0, 0.2], [0, 0, 0, 1], stamp=10.6)
    latest = tree.lookup("base_link", "camera")           # time None: min(11.0, 10.6)
    assert np.allclose(latest, tree.lookup("base_link", "camera", time=10.6))
    # latest on a path that ends in the moving tool alone is its newest sample
    assert np.allclose(tree.lookup("world", "tool"), reference(*TOOL_1))


def test_unknown_frame_is_named_with_the_known_ones(tree):
    with pytest.raises(UnknownFrameError) as exc:
        tree.lookup("base_link", "map")
    assert "'map'" in str(exc.value) and "base_link" in str(exc.value)
    assert "unknown frame" in str(exc.value)
    assert isinstance(exc.value, FrameTransformError)
    assert (exc.value.source, exc.value.target) == ("map", "base_link")


def test_disconnected_trees(tree):
    tree.set_transform("map", "odom", [1, 0, 0], [0, 0, 0, 1], stamp=0.0, static=True)
    with pytest.raises(DisconnectedFramesError) as exc:
        tree.lookup("base_link", "odom")
    message = str(exc.value)
    assert "'odom'" in message and "'map'" in message and "'world'" in message


def test_extrapolation_into_the_future_and_the_past_and_the_tolerance(tree):
    with pytest.raises(ExtrapolationError) as exc:
        tree.lookup("base_link", "tool", time=11.2)
    assert "future" in str(exc.value) and "'world' -> 'tool'" in str(exc.value)
    with pytest.raises(ExtrapolationError) as exc:
        tree.lookup("base_link", "tool", time=9.0)
    assert "before its oldest" in str(exc.value)
    lenient = FrameBuffer(tolerance=0.25)
    lenient.set_transform("world", "tool", *TOOL_0, stamp=10.0)
    lenient.set_transform("world", "tool", *TOOL_1, stamp=11.0)
    assert np.allclose(lenient.lookup("world", "tool", time=11.2), reference(*TOOL_1))
    assert np.allclose(lenient.lookup("world", "tool", time=9.8), reference(*TOOL_0))
    with pytest.raises(ExtrapolationError):
        lenient.lookup("world", "tool", time=11.3)


def test_cache_time_expires_old_samples_and_out_of_order_samples_are_sorted():
    buf = FrameBuffer(cache_time=2.0)
    for t in (5.0, 1.0, 3.0, 4.0, 2.0):           # out of order
        buf.set_transform("a", "b", [t, 0, 0], [0, 0, 0, 1], stamp=t)
    assert buf.lookup("a", "b", time=3.5)[0, 3] == pytest.approx(3.5)
    buf.set_transform("a", "b", [6.0, 0, 0], [0, 0, 0, 1], stamp=6.0)
    with pytest.raises(ExtrapolationError, match="kept 2 s"):
        buf.lookup("a", "b", time=3.5)              # older than 6 - 2
    assert buf.lookup("a", "b", time=4.5)[0, 3] == pytest.approx(4.5)


def test_a_new_parent_replaces_the_old_link(tree):
    tree.set_transform("base_link", "tool", [0, 0, 1], [0, 0, 0, 1], stamp=12.0)
    assert np.allclose(tree.lookup("base_link", "tool", time=12.0)[:3, 3], [0, 0, 1])
    assert "tool" in tree.frames() and "world" in tree.frames()


def test_bad_transforms_are_refused_with_a_reason():
    buf = FrameBuffer()
    with pytest.raises(ValueError, match="itself"):
        buf.set_transform("a", "a", [0, 0, 0], [0, 0, 0, 1], stamp=0.0)
    with pytest.raises(ValueError, match="empty"):
        buf.set_transform("", "a", [0, 0, 0], [0, 0, 0, 1], stamp=0.0)
    with pytest.raises(ValueError, match="not finite"):
        buf.set_transform("a", "b", [np.nan, 0, 0], [0, 0, 0, 1], stamp=0.0)
    with pytest.raises(ValueError, match="zero quaternion"):
        buf.set_transform("a", "b", [0, 0, 0], [0, 0, 0, 0], stamp=0.0)
    with pytest.raises(ValueError):
        FrameBuffer(cache_time=0.0)


def test_a_loop_in_the_data_is_an_error_not_a_hang():
    buf = FrameBuffer()
    buf.set_transform("a", "b", [0, 0, 0], [0, 0, 0, 1], stamp=0.0, static=True)
    buf.set_transform("b", "a", [0, 0, 0], [0, 0, 0, 1], stamp=0.0, static=True)
    buf.set_transform("a", "c", [0, 0, 0], [0, 0, 0, 1], stamp=0.0, static=True)
    with pytest.raises(DisconnectedFramesError, match="loop"):
        buf.lookup("c", "b")


def test_long_random_chain_composes_like_matrix_products():
    buf = FrameBuffer()
    T = np.eye(4)
    for k in range(30):
        xyz = RNG.normal(size=3)
        quat = Rotation.random(random_state=k).as_quat()
        buf.set_transform(f"f{k}", f"f{k + 1}", xyz, quat, stamp=0.0, static=True)
        T = T @ reference(xyz, quat)
    assert np.allclose(buf.lookup("f0", "f30"), T, atol=1e-9)
    assert np.allclose(buf.lookup("f30", "f0"), np.linalg.inv(T), atol=1e-9)
    assert np.allclose(buf.lookup("f10", "f20"),
                       np.linalg.inv(buf.lookup("f0", "f10")) @ buf.lookup("f0", "f20"),
                       atol=1e-9)
