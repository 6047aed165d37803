"""The ``sim`` backend: rod_sim's raw topics (needs rclpy).

* subscribes ``sim/sensors_raw`` (sensor_msgs/JointState from rod_sim: position = encoder counts,
  effort = load-cell ADC counts, header.stamp = the sample time);
* publishes ``sim/current_cmd`` (sensor_msgs/JointState: effort = amplifier current [A] for all
  four motors, header.stamp = the stamp of the sample it answers, which is what rod_sim's
  lockstep mode waits for).

A malformed raw sample (unknown or missing joint, NaN, non-integer counts) is dropped and counted.
"""
from __future__ import annotations

import threading
from typing import Any

import numpy as np
from rclpy.qos import QoSProfile
from sensor_msgs.msg import JointState

from tentacle_driver.backends.base import (
    Backend,
    BackendHealth,
    LinkCallback,
    RawCommand,
    RawSample,
    SampleCallback,
)
from tentacle_msgs_py.convert import joint_state_to_arrays, time_to_ns
from tentacle_msgs_py.errors import ContractError
from tentacle_msgs_py.names import JOINTS, SIM_CURRENT_CMD, SIM_SENSORS_RAW
from tentacle_msgs_py.qos import SAMPLE_QOS

#: The raw sample subscription keeps only the newest sample: a driver that falls behind (a loaded
#: machine) answers the current sample instead of working through a queue of stale ones (which
#: cost 5-10 ms of latency in bench/bench_driver.py); the samples it misses are lost either way.
RAW_SAMPLE_QOS = QoSProfile(
    history=SAMPLE_QOS.history, depth=1, reliability=SAMPLE_QOS.reliability,
    durability=SAMPLE_QOS.durability,
)


class SimBackend(Backend):
    """rod_sim over ROS topics, on ``node``."""

    name = "sim"

    def __init__(self, node: Any) -> None:
        self._node = node
        self._sub: Any = None
        self._pub: Any = None
        self._on_sample: SampleCallback | None = None
        self._lock = threading.Lock()
        self.samples = 0
        self.bad_samples = 0
        self.commands = 0
        self.last_error = ""
        self._names = list(JOINTS)
        self._msg = JointState(name=list(JOINTS))

    def open(self, on_sample: SampleCallback, on_link: LinkCallback | None = None) -> None:
        self._on_sample = on_sample
        self._pub = self._node.create_publisher(JointState, SIM_CURRENT_CMD, SAMPLE_QOS)
        self._sub = self._node.create_subscription(
            JointState, SIM_SENSORS_RAW, self._on_raw, RAW_SAMPLE_QOS
        )

    def _on_raw(self, msg: JointState) -> None:
        try:
            if list(msg.name) == self._names and len(msg.position) == len(msg.effort) == 4:
                # fast path: rod_sim's own layout; NaN/inf/fractions fail the rint test
                enc = np.array(msg.position, dtype=np.float64)
                lc = np.array(msg.effort, dtype=np.float64)
            else:
                arrays, _ = joint_state_to_arrays(
                    msg, JOINTS, ("position", "effort"), require_all=True,
                    what="sim/sensors_raw")
                enc, lc = arrays["position"], arrays["effort"]
            enc_r, lc_r = np.rint(enc), np.rint(lc)
            if not (float(np.abs(enc - enc_r).max()) <= 1e-6
                    and float(np.abs(lc - lc_r).max()) <= 1e-6):
                raise ContractError(
                    f"sim/sensors_raw: counts must be finite whole numbers, got position "
                    f"{enc.tolist()} effort {lc.tolist()}"
                )
        except ContractError as exc:
            self.bad_samples += 1
            self.last_error = str(exc)
            return
        self.samples += 1
        if self._on_sample is not None:
            self._on_sample(RawSample(time_to_ns(msg.header.stamp), enc_r.astype(np.int64),
                                      lc_r.astype(np.int64)))

    def write(self, cmd: RawCommand) -> None:
        if self._pub is None:
            return
        with self._lock:
            msg = self._msg
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(cmd.stamp_ns),
                                                                    1_000_000_000)
            msg.effort = cmd.currents.tolist() if cmd.enable else [0.0, 0.0, 0.0, 0.0]
            self._pub.publish(msg)
            self.commands += 1

    def close(self) -> None:
        if self._pub is not None:
            # leave rod_sim holding zero current
            from tentacle_driver.backends.base import zero_command

            last = self._node.get_clock().now().nanoseconds
            self.write(zero_command(max(int(last), 0)))
        if self._sub is not None:
            self._node.destroy_subscription(self._sub)
            self._sub = None

    def health(self) -> BackendHealth:
        return BackendHealth(
            link_up=True,
            hardware_id=f"rod_sim ({self._node.resolve_topic_name(SIM_SENSORS_RAW)})",
            message=self.last_error,
            counters={
                "raw_samples": self.samples,
                "bad_raw_samples": self.bad_samples,
                "raw_commands_sent": self.commands,
                "last_bad_raw_sample": self.last_error,
            },
        )
