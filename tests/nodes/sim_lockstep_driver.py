"""Test node: answers every rod_sim sample with a deterministic current command (lockstep).

argv: OUT_JSONL N_SAMPLES. The command depends on the sample it answers (a feedback law on the
raw counts plus a sinusoid in the sample index), so two runs agree only if the sample streams do.
Each line: {"stamp": ns, "position": [...], "effort": [...], "cmd": [...]}. Exits after N samples.
"""
import json
import math
import sys

from rclpy.node import Node
from sensor_msgs.msg import JointState

from tentacle_msgs_py import DEFAULT_NAMESPACE, JOINTS
from tentacle_msgs_py.convert import time_to_ns
from tentacle_msgs_py.names import SIM_CURRENT_CMD, SIM_SENSORS_RAW
from tentacle_msgs_py.qos import SAMPLE_QOS
from tentacle_msgs_py.runtime import run_node

OFFSETS = (120, -80, 45, -30)


class Driver(Node):
    def __init__(self) -> None:
        super().__init__("sim_lockstep_driver", namespace=DEFAULT_NAMESPACE)
        self.out = open(sys.argv[1], "w", buffering=1)  # noqa: SIM115
        self.n = int(sys.argv[2])
        self.seen = 0
        self.pub = self.create_publisher(JointState, SIM_CURRENT_CMD, SAMPLE_QOS)
        self.create_subscription(JointState, SIM_SENSORS_RAW, self.on_raw, SAMPLE_QOS)

    def on_raw(self, msg: JointState) -> None:
        if self.seen >= self.n:
            return
        k = self.seen
        enc = dict(zip(msg.name, msg.position, strict=True))
        lc = dict(zip(msg.name, msg.effort, strict=True))
        # a stiff-ish P law on the tip_y motor (feedback), open-loop wiggle on tip_z and mid_y
        i_tip_y = max(-5.0, min(5.0, 0.3 - 2e-4 * enc["tip_y"] - 1e-4 * (lc["tip_y"] - OFFSETS[2])))
        cmd = {"tip_y": i_tip_y, "tip_z": 0.2 * math.sin(2 * math.pi * k / 200),
               "mid_y": 0.01 * math.cos(2 * math.pi * k / 50)}
        out = JointState()
        out.header.stamp = msg.header.stamp
        out.name = list(cmd)
        out.effort = [float(v) for v in cmd.values()]
        self.pub.publish(out)
        self.out.write(json.dumps({
            "stamp": time_to_ns(msg.header.stamp), "position": list(msg.position),
            "effort": list(msg.effort), "cmd": [cmd.get(j, 0.0) for j in JOINTS],
        }) + "\n")
        self.seen += 1

    def finished(self) -> bool:
        return self.seen >= self.n


if __name__ == "__main__":
    sys.exit(run_node(Driver))
