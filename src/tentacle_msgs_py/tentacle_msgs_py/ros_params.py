"""Declaring the shared parameters on a node (needs rclpy).

Precedence, lowest first: the dataclass defaults, the robot file (``robot_file`` parameter, default
tentacle_bringup's ``config/robot.yaml``), then the node's own overrides (``--params-file``,
``-p robot.rod.length:=0.6``). The robot parameters are read-only: a different robot needs a
restart of every node, so that they never disagree.
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
)

from tentacle_msgs_py.errors import ContractError
from tentacle_msgs_py.names import JOINTS
from tentacle_msgs_py.robot import (
    PARAMETER_SPECS,
    RobotDescription,
    load_robot,
)
from tentacle_msgs_py.validate import check_joint_names


def float_descriptor(
    description: str, lo: float, hi: float, *, read_only: bool = False
) -> ParameterDescriptor:
    """A double parameter's descriptor with a closed range [lo, hi]."""
    return ParameterDescriptor(
        description=description,
        type=ParameterType.PARAMETER_DOUBLE,
        read_only=read_only,
        floating_point_range=[
            FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)
        ],
    )


def int_descriptor(
    description: str, lo: int, hi: int, *, read_only: bool = False
) -> ParameterDescriptor:
    """An integer parameter's descriptor with a closed range [lo, hi]."""
    return ParameterDescriptor(
        description=description,
        type=ParameterType.PARAMETER_INTEGER,
        read_only=read_only,
        integer_range=[IntegerRange(from_value=int(lo), to_value=int(hi), step=1)],
    )


def declare_robot_description(node: Any) -> RobotDescription:
    """Declare ``robot_file`` and every ``robot.*`` parameter on ``node``; return the robot.

    Raises :class:`ContractError` if the file or the overrides describe an invalid robot.
    """
    robot_file = node.declare_parameter(
        "robot_file",
        "",
        ParameterDescriptor(
            description="ROS parameter YAML with the robot description ('' = "
            "tentacle_bringup/config/robot.yaml)",
            read_only=True,
        ),
    ).value
    base = load_robot(robot_file or None)
    values: dict[str, Any] = {}
    for name, default in base.to_parameters().items():
        spec = PARAMETER_SPECS[name]
        desc = f"{spec.description} [{spec.unit}]" if spec.unit else spec.description
        if spec.kind is float:
            d = float_descriptor(desc, spec.lo, spec.hi, read_only=True)
        elif spec.kind is int:
            d = int_descriptor(desc, int(spec.lo), int(spec.hi), read_only=True)
        else:
            d = ParameterDescriptor(
                description=desc, type=ParameterType.PARAMETER_STRING_ARRAY, read_only=True
            )
        values[name] = node.declare_parameter(name, default, d).value
    return RobotDescription.from_parameters(values)


def declare_joints(node: Any, default: Sequence[str] = JOINTS) -> tuple[str, ...]:
    """Declare the contract's ``joints`` parameter (read-only) and return it, validated."""
    joints = node.declare_parameter(
        "joints",
        list(default),
        ParameterDescriptor(
            description=f"joints this node acts on (subset of {', '.join(JOINTS)})",
            type=ParameterType.PARAMETER_STRING_ARRAY,
            read_only=True,
        ),
    ).value
    joints = check_joint_names(joints, JOINTS, what="parameter 'joints'")
    if not joints:
        raise ContractError("parameter 'joints': empty; name at least one joint")
    # keep the canonical order so arrays line up across nodes
    return tuple(j for j in JOINTS if j in joints)
