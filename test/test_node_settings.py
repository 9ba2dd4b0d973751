"""The node's typed settings, built from the parameter table alone, and the program's
answer when the interface package is missing."""
import dataclasses
import subprocess
import sys

import pytest

from conftest import ROOT, ros_import

ros_import("rcl_interfaces.msg")

from ros2_residual_ik.ros import parameters  # noqa: E402
from ros2_residual_ik.ros.settings import NodeSettings, node_settings  # noqa: E402


def test_every_table_parameter_is_a_settings_field_with_its_default():
    defaults = NodeSettings()
    for spec in parameters.NODE_PARAMETERS + parameters.INTERFACE_PARAMETERS \
            + parameters.TRAJECTORY_PARAMETERS:
        obj = defaults
        for part in spec.name.split("."):
            obj = getattr(obj, part)
        assert obj == spec.default, spec.name


def test_values_override_their_fields_and_the_rest_keep_the_defaults():
    s = node_settings({"service.queue_size": 3, "trajectory.replan_lead": 0.1,
                       "joint_state_timeout": 0.0, "fixed_frames.names": ["table"],
                       "fixed_frames.poses": [0.5, 0, 0, 0, 0, 0, 1]})
    assert s.service.queue_size == 3 and s.service.workers == 1
    assert s.trajectory.replan_lead == 0.1
    assert s.trajectory.velocity_scaling == NodeSettings().trajectory.velocity_scaling
    assert s.joint_state_timeout == 0.0 and s.target_max_age == 0.5
    assert s.fixed_frame_names == ["table"] and len(s.fixed_frame_poses) == 7
    with pytest.raises(dataclasses.FrozenInstanceError):   # one object per change
        s.service.queue_size = 4


def test_a_missing_interface_package_is_named_with_the_colcon_command():
    """residual_ik_node without ros2_residual_ik_interfaces: one message naming the
    package and the command that builds it, exit code 2, no traceback."""
    code = ("import sys\n"
            "class Hide:\n"
            "    def find_spec(self, name, path=None, target=None):\n"
            "        if name.split('.')[0] == 'ros2_residual_ik_interfaces':\n"
            "            raise ModuleNotFoundError(f'No module named {name!r}', name=name)\n"
            "sys.meta_path.insert(0, Hide())\n"
            "from ros2_residual_ik.ros import main\n"
            "sys.exit(main([]))\n")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 2, (out.stdout, out.stderr)
    assert "Traceback" not in out.stderr, out.stderr
    assert "ros2_residual_ik_interfaces" in out.stderr
    assert "colcon build --packages-select ros2_residual_ik_interfaces" in out.stderr


def test_the_node_warns_once_for_each_parameter_it_does_not_know(context, capfd):
    """A misspelled parameter in the file keeps its default silently no more: the node
    names it and the nearest known one; the known ones pass without a word."""
    from rclpy.parameter import Parameter

    from ros2_residual_ik.model.config import read_parameter_file
    from ros2_residual_ik.ros.node import ResidualIKNode
    from support.node import CONFIG
    values = dict(read_parameter_file(CONFIG), **{"service.queue_sise": 3,
                                                 "trajectory.replan_leed": 0.05,
                                                 "max_velocty": [1.0] * 7})
    node = ResidualIKNode(context=context, namespace="/unknown_parameters",
                          parameter_overrides=[Parameter(k, value=v)
                                               for k, v in values.items()])
    try:
        err = capfd.readouterr().err
        for name, match in (("service.queue_sise", "service.queue_size"),
                            ("trajectory.replan_leed", "trajectory.replan_lead"),
                            ("max_velocty", "max_velocity")):
            lines = [x for x in err.splitlines() if f"unknown parameter '{name}'" in x]
            assert len(lines) == 1, err
            assert f"did you mean '{match}'?" in lines[0]
        assert err.count("unknown parameter") == 3, err
        assert node.settings.service.queue_size == 8     # the misspelling changed nothing
    finally:
        node.destroy_node()
