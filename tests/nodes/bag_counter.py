"""Bench baseline node: raw subscriptions that only count (the floor of any recorder's cost).

    bag_counter.py OUT.json TOPIC[,TOPIC...]

Same subscription as tentacle_record (raw, reliable, volatile, keep-last 1000); the callback
adds one to a counter. Writes ``{"counts": {topic: n}}`` to OUT.json at exit.
"""
from __future__ import annotations

import json
import sys

from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from tentacle_msgs_py.runtime import run_node


class Counter(Node):
    def __init__(self, out: str, topics: list[str]) -> None:
        super().__init__("bag_counter")
        self.out = out
        self.counts = {t: 0 for t in topics}
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        for t in topics:
            self.create_subscription(JointState, t, self._cb(t), qos, raw=True)
        self.get_logger().info("ready")

    def _cb(self, topic: str):  # type: ignore[no-untyped-def]
        counts = self.counts

        def on(_data: bytes) -> None:
            counts[topic] += 1
        return on

    def close(self) -> None:
        with open(self.out, "w") as f:
            json.dump({"counts": self.counts}, f)


if __name__ == "__main__":
    out, topics = sys.argv[1], [t for t in sys.argv[2].split(",") if t]
    sys.exit(run_node(lambda: Counter(out, topics), sys.argv[3:]))
