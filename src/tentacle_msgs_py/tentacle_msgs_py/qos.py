"""QoS profiles of the contract (needs rclpy)."""
from __future__ import annotations

from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

#: joint_states, cable_tension, motor_torque_cmd and the sim/ raw topics:
#: reliable, volatile, keep-last 10.
SAMPLE_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

#: Publishers of the recorded sample topics (joint_states, cable_tension, motor_torque_cmd,
#: controller_state, sim/ground_truth): the same, but the writer keeps 1000 samples (1 s at
#: 1 kHz) for reliable retransmission. Measured (tentacle_bag README): with depth 10 a recorder
#: stalled 5 x 300 ms lost about 700 samples per topic inside DDS; with 100 or 1000, none.
#: History depth does not enter QoS compatibility, so subscribers keep SAMPLE_QOS.
SAMPLE_PUBLISHER_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

#: setpoint: latched, so a late controller still gets the current target.
SETPOINT_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)

#: controller_state, sim/ground_truth (publishers): like the sample publishers.
STATE_QOS = SAMPLE_PUBLISHER_QOS

#: sim/backbone (~30 Hz): reliable, keep-last 1; RViz and Foxglove subscribe reliable by default.
VISUALIZATION_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

#: /diagnostics: as diagnostic_updater publishes it.
DIAGNOSTICS_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

#: /clock: as rosbag2 and gazebo publish it.
CLOCK_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
