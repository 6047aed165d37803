"""Test node: records sim/sensors_raw (and optionally /diagnostics) to JSON lines.

argv: OUT_JSONL [DIAG_JSONL [EXTRA_JSONL]]. Each raw line: {"stamp": ns, "wall": monotonic s,
"position": [...], "effort": [...]}; each diagnostics line: the rod_sim status's key/values; extra
lines: {"topic": "backbone", "stamp", "n_points", "tip": [x, y, z]} and {"topic": "clock", "stamp"}.
"""
import json
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from visualization_msgs.msg import Marker

from tentacle_msgs_py import DEFAULT_NAMESPACE
from tentacle_msgs_py.convert import time_to_ns
from tentacle_msgs_py.names import CLOCK, DIAGNOSTICS, SIM_BACKBONE, SIM_SENSORS_RAW
from tentacle_msgs_py.qos import CLOCK_QOS, DIAGNOSTICS_QOS, SAMPLE_QOS, VISUALIZATION_QOS
from tentacle_msgs_py.runtime import run_node


class Listener(Node):
    def __init__(self) -> None:
        super().__init__("sim_listener", namespace=DEFAULT_NAMESPACE)
        self.out = open(sys.argv[1], "w", buffering=1)  # noqa: SIM115
        self.diag = open(sys.argv[2], "w", buffering=1) if len(sys.argv) > 2 else None  # noqa: SIM115
        self.create_subscription(JointState, SIM_SENSORS_RAW, self.on_raw, SAMPLE_QOS)
        self.create_subscription(DiagnosticArray, DIAGNOSTICS, self.on_diag, DIAGNOSTICS_QOS)
        if len(sys.argv) > 3:
            self.extra = open(sys.argv[3], "w", buffering=1)  # noqa: SIM115
            self.create_subscription(Marker, SIM_BACKBONE, self.on_marker, VISUALIZATION_QOS)
            self.create_subscription(Clock, CLOCK, self.on_clock, CLOCK_QOS)

    def on_marker(self, msg: Marker) -> None:
        p = msg.points[-1]
        self.extra.write(json.dumps({
            "topic": "backbone", "stamp": time_to_ns(msg.header.stamp), "type": msg.type,
            "n_points": len(msg.points), "tip": [p.x, p.y, p.z],
        }) + "\n")

    def on_clock(self, msg: Clock) -> None:
        self.extra.write(json.dumps({"topic": "clock", "stamp": time_to_ns(msg.clock)}) + "\n")

    def on_raw(self, msg: JointState) -> None:
        self.out.write(json.dumps({
            "stamp": time_to_ns(msg.header.stamp), "wall": time.monotonic(),
            "name": list(msg.name), "position": list(msg.position), "effort": list(msg.effort),
        }) + "\n")

    def on_diag(self, msg: DiagnosticArray) -> None:
        if self.diag is None:
            return
        for st in msg.status:
            if st.name == "rod_sim":
                d = {kv.key: kv.value for kv in st.values}
                d["level"] = int.from_bytes(st.level, "little") if isinstance(st.level, bytes) \
                    else int(st.level)
                d["message"] = st.message
                self.diag.write(json.dumps(d) + "\n")


if __name__ == "__main__":
    sys.exit(run_node(Listener))
