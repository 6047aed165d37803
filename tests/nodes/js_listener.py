"""Test node: records the JointStates it hears on joint_states to a JSON-lines file (argv[1])."""
import json
import sys

from rclpy.node import Node
from sensor_msgs.msg import JointState

from tentacle_msgs_py import DEFAULT_NAMESPACE, JOINTS
from tentacle_msgs_py.convert import joint_state_to_arrays, time_to_ns
from tentacle_msgs_py.names import JOINT_STATES
from tentacle_msgs_py.qos import SAMPLE_QOS
from tentacle_msgs_py.runtime import run_node


class Listener(Node):
    def __init__(self, path: str) -> None:
        super().__init__("js_listener", namespace=DEFAULT_NAMESPACE)
        self.out = open(path, "w", buffering=1)  # noqa: SIM115
        self.create_subscription(JointState, JOINT_STATES, self.on_msg, SAMPLE_QOS)

    def on_msg(self, msg: JointState) -> None:
        arrays, _ = joint_state_to_arrays(msg, JOINTS, ("position",))
        self.out.write(json.dumps({"stamp": time_to_ns(msg.header.stamp),
                                   "position": arrays["position"].tolist()}) + "\n")


if __name__ == "__main__":
    path = sys.argv[1]
    sys.exit(run_node(lambda: Listener(path), sys.argv[2:]))
