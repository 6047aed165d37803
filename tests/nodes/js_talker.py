"""Test node: publishes JointState on the contract's joint_states topic at 100 Hz.

position[i] = sequence number + i/10, so the listener can check order and values.
"""
import sys

from rclpy.node import Node

from tentacle_msgs_py import DEFAULT_NAMESPACE, JOINTS
from tentacle_msgs_py.convert import arrays_to_joint_state
from tentacle_msgs_py.names import JOINT_STATES
from tentacle_msgs_py.qos import SAMPLE_QOS
from tentacle_msgs_py.runtime import run_node


class Talker(Node):
    def __init__(self) -> None:
        super().__init__("js_talker", namespace=DEFAULT_NAMESPACE)
        self.pub = self.create_publisher(type(arrays_to_joint_state(JOINTS)), JOINT_STATES,
                                         SAMPLE_QOS)
        self.seq = 0
        self.create_timer(0.01, self.tick)

    def tick(self) -> None:
        self.seq += 1
        pos = [self.seq + i / 10 for i in range(len(JOINTS))]
        self.pub.publish(arrays_to_joint_state(JOINTS, self.seq * 1_000_000, position=pos))


if __name__ == "__main__":
    sys.exit(run_node(Talker))
