"""Test node: records sim/sensors_raw (and optionally /diagnostics) to JSON lines.

argv: OUT_JSONL [DIAG_JSONL]. Each raw line: {"stamp": ns, "wall": monotonic s, "position": [...],
"effort": [...]}; each diagnostics line: the rod_sim status's key/values.
"""
import json
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from sensor_msgs.msg import JointState

from tentacle_msgs_py import DEFAULT_NAMESPACE
from tentacle_msgs_py.convert import time_to_ns
from tentacle_msgs_py.names import DIAGNOSTICS, SIM_SENSORS_RAW
from tentacle_msgs_py.qos import DIAGNOSTICS_QOS, SAMPLE_QOS
from tentacle_msgs_py.runtime import run_node


class Listener(Node):
    def __init__(self) -> None:
        super().__init__("sim_listener", namespace=DEFAULT_NAMESPACE)
        self.out = open(sys.argv[1], "w", buffering=1)  # noqa: SIM115
        self.diag = open(sys.argv[2], "w", buffering=1) if len(sys.argv) > 2 else None  # noqa: SIM115
        self.create_subscription(JointState, SIM_SENSORS_RAW, self.on_raw, SAMPLE_QOS)
        self.create_subscription(DiagnosticArray, DIAGNOSTICS, self.on_diag, DIAGNOSTICS_QOS)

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
