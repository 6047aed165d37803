"""Names fixed by the contract (CONTRACT.md): joints, topics, namespace.

Topic names are relative, so every node's namespace (default :data:`DEFAULT_NAMESPACE`)
and ``-r`` remaps apply; the absolute ones (``/diagnostics``, ``/clock``) are global by ROS
convention.
"""
from __future__ import annotations

from typing import Final

#: The four bending joints: backbone angle at the mid station (L/2) and at the tip (L), in the
#: y and z bending planes. Order here is the canonical array order everywhere.
JOINTS: Final[tuple[str, ...]] = ("mid_y", "mid_z", "tip_y", "tip_z")

#: Which station (cable termination point) each joint belongs to.
JOINT_STATION: Final[dict[str, str]] = {
    "mid_y": "mid",
    "mid_z": "mid",
    "tip_y": "tip",
    "tip_z": "tip",
}
#: Which bending plane each joint acts in.
JOINT_PLANE: Final[dict[str, str]] = {"mid_y": "y", "mid_z": "z", "tip_y": "y", "tip_z": "z"}
STATIONS: Final[tuple[str, ...]] = ("mid", "tip")
PLANES: Final[tuple[str, ...]] = ("y", "z")

DEFAULT_NAMESPACE: Final[str] = "/tentacle"

# Sample topics: sensor_msgs/JointState, stamped with the sample time.
JOINT_STATES: Final[str] = "joint_states"  #: position [rad], velocity [rad/s]
CABLE_TENSION: Final[str] = "cable_tension"  #: effort = differential cable tension F [N]
MOTOR_TORQUE_CMD: Final[str] = "motor_torque_cmd"  #: effort = motor torque tau_m [N m]
SETPOINT: Final[str] = "setpoint"  #: position = desired backbone angle [rad], latched
CONTROLLER_STATE: Final[str] = "controller_state"  #: see tentacle_controller's README
DIAGNOSTICS: Final[str] = "/diagnostics"
CLOCK: Final[str] = "/clock"

# rod_sim <-> the driver's sim backend: raw hardware signals (sensor_msgs/JointState, name = joint).
#: rod_sim -> driver. position = encoder counts of each joint's motor (whole numbers, float64),
#: effort = load-cell ADC counts (whole numbers, offset and gain not removed); header.stamp = the
#: sample time.
SIM_SENSORS_RAW: Final[str] = "sim/sensors_raw"
#: driver -> rod_sim. effort = amplifier current command [A] per named joint; header.stamp = the
#: stamp of the sample it answers (what lockstep mode waits for).
SIM_CURRENT_CMD: Final[str] = "sim/current_cmd"
#: rod_sim -> tests and analysis: ground-truth SI signals (see tentacle_sim's README).
SIM_GROUND_TRUTH: Final[str] = "sim/ground_truth"
#: rod_sim -> RViz/Foxglove: visualization_msgs/Marker LINE_STRIP of the backbone.
SIM_BACKBONE: Final[str] = "sim/backbone"

#: The topics tentacle_record records by default (relative ones resolve in its namespace).
RECORDED_TOPICS: Final[tuple[str, ...]] = (
    JOINT_STATES,
    CABLE_TENSION,
    MOTOR_TORQUE_CMD,
    SETPOINT,
    CONTROLLER_STATE,
    DIAGNOSTICS,
    SIM_GROUND_TRUTH,
)

#: controller_state is a sensor_msgs/JointState (a standard type every tool can plot) whose
#: entries are named ``<joint>.<field>`` with the value in ``position``, stamped with the sample
#: it belongs to; the fields, per controlled joint, in this order:
#: error y'(s) - y'_d [rad], Kp [N m/rad], Kd [N m s/rad], Jeff [kg m^2] of (23),
#: steady_state_error of (31) [rad], V of (25) [J] (its measurable part, see tentacle_controller).
CONTROLLER_STATE_FIELDS: Final[tuple[str, ...]] = (
    "error",
    "Kp",
    "Kd",
    "Jeff",
    "steady_state_error",
    "V",
)
