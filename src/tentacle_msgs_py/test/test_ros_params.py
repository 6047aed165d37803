"""Declaring the shared parameters on a real rclpy node (in-process, no other processes)."""
import pytest
from rclpy.exceptions import InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter

from tentacle_msgs_py import ContractError
from tentacle_msgs_py.robot import RobotDescription, default_robot_file
from tentacle_msgs_py.ros_params import declare_joints, declare_robot_description


def make_node(ctx, overrides=()):
    return Node("probe", context=ctx, parameter_overrides=list(overrides))


def test_defaults_from_robot_yaml(rclpy_context):
    node = make_node(rclpy_context)
    try:
        r = declare_robot_description(node)
        assert r == RobotDescription()
        d = node.describe_parameter("robot.rod.bending_stiffness")
        assert d.read_only and "N m^2" in d.description
        assert d.floating_point_range[0].from_value > 0
        assert declare_joints(node) == ("mid_y", "mid_z", "tip_y", "tip_z")
    finally:
        node.destroy_node()


def test_overrides_apply_and_joints_are_ordered(rclpy_context):
    node = make_node(
        rclpy_context,
        [
            Parameter("robot.rod.bending_stiffness", value=0.2),
            Parameter("joints", value=["tip_z", "tip_y"]),
            Parameter("robot_file", value=str(default_robot_file().with_name(
                "robot_two_section.yaml"))),
        ],
    )
    try:
        r = declare_robot_description(node)
        assert r.rod.bending_stiffness == 0.2 and r.cabled_stations == ("mid", "tip")
        assert declare_joints(node) == ("tip_y", "tip_z")
    finally:
        node.destroy_node()


def test_out_of_range_override_is_refused(rclpy_context):
    node = make_node(rclpy_context, [Parameter("robot.rod.length", value=-0.5)])
    try:
        with pytest.raises(InvalidParameterValueException):
            declare_robot_description(node)
    finally:
        node.destroy_node()


def test_unknown_joint_parameter(rclpy_context):
    node = make_node(rclpy_context, [Parameter("joints", value=["tip_y", "knee"])])
    try:
        with pytest.raises(ContractError, match="'knee'"):
            declare_joints(node)
    finally:
        node.destroy_node()
