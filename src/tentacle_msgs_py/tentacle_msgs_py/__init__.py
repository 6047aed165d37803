"""The tentacle stack's interface contract in code.

One place each for the joint names, topic names, QoS profiles and default namespace
(:mod:`.names`, :mod:`.qos`), the conversions between messages and numpy (:mod:`.convert`),
input validation with one error type (:mod:`.validate`, :class:`ContractError`), and the robot
description every node shares (:mod:`.robot`, :mod:`.ros_params`).

Modules that need rclpy (``qos``, ``ros_params``, ``runtime``) import it themselves; ``names``,
``validate``, ``robot`` and the numeric half of ``convert`` work without ROS.
"""
from tentacle_msgs_py.errors import ContractError
from tentacle_msgs_py.names import DEFAULT_NAMESPACE, JOINTS

__all__ = ["ContractError", "DEFAULT_NAMESPACE", "JOINTS"]
