"""Synthetic bags with known answers for the analysis tests (ROS-free: rosbags serialises).

:func:`write_run_bag` writes what a demo run would record, but from closed forms: at 1 kHz, the
tip angle follows a second-order step response (natural frequency ``wn``, damping ``zeta``) from
the previous final value to the steady state that (31) predicts for the configured gains; the
tension rings as ``F_ss + A exp(-sigma t) sin(2 pi f t)`` after each step; commands answer each
sample ``latency`` later (every 50th ``latency_slow`` later); some samples and some commands are
left out on purpose. :class:`Truth` holds every number the analysis should find.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from rosbags.typesys import Stores, get_typestore

from tentacle_bag import rosbag2
from tentacle_bag.config import RECORD_NAME, make_record
from tentacle_bag.msgdefs import message_definition
from tentacle_bag.writer import BagWriter
from tentacle_msgs_py.robot import RobotDescription

NS = 1_000_000_000
WALL0 = 1_800_000_000 * NS  #: log times start here (an arbitrary epoch instant)
TS = get_typestore(Stores.ROS2_JAZZY)
JS = TS.types["sensor_msgs/msg/JointState"]
HEADER = TS.types["std_msgs/msg/Header"]
TIME = TS.types["builtin_interfaces/msg/Time"]


def joint_state(stamp_ns: int, names: list[str], position: list[float] | None = None,
                velocity: list[float] | None = None, effort: list[float] | None = None) -> bytes:
    sec, nsec = divmod(stamp_ns, NS)
    msg = JS(header=HEADER(stamp=TIME(sec=sec, nanosec=nsec), frame_id=""), name=names,
             position=np.array(position or [], dtype=np.float64),
             velocity=np.array(velocity or [], dtype=np.float64),
             effort=np.array(effort or [], dtype=np.float64))
    return bytes(TS.serialize_cdr(msg, "sensor_msgs/msg/JointState"))


def second_order_step(t: np.ndarray, zeta: float, wn: float) -> np.ndarray:
    """Unit step response of wn^2 / (s^2 + 2 zeta wn s + wn^2), zero for t < 0."""
    wd = wn * math.sqrt(1 - zeta ** 2)
    y = 1 - np.exp(-zeta * wn * t) / math.sqrt(1 - zeta ** 2) * np.sin(wd * t + math.acos(zeta))
    return np.where(t < 0, 0.0, y)


def step_metrics_exact(zeta: float, wn: float, band: float = 0.02) -> dict[str, float]:
    """Rise time (10-90 %), overshoot [%], peak time and ``band`` settling time of
    :func:`second_order_step`, from the closed form (overshoot, peak time) and root finding on it
    (the 10/90 % crossings, the last exit from the band)."""
    from scipy.optimize import brentq

    def f(t: float) -> float:
        return float(second_order_step(np.array([t]), zeta, wn)[0])

    wd = wn * math.sqrt(1 - zeta ** 2)
    tp = math.pi / wd
    t10 = brentq(lambda t: f(t) - 0.1, 1e-9, tp)
    t90 = brentq(lambda t: f(t) - 0.9, 1e-9, tp)
    # |y - 1| is bounded by the envelope; search back from where the envelope is in the band
    t_env = -math.log(band * math.sqrt(1 - zeta ** 2)) / (zeta * wn)
    grid = np.linspace(0.0, t_env, 200001)
    err = np.abs(second_order_step(grid, zeta, wn) - 1) - band
    i = int(np.flatnonzero(err > 0)[-1])
    ts = brentq(lambda t: abs(f(t) - 1) - band, grid[i], grid[i + 1])
    return {"rise": t90 - t10,
            "overshoot": 100 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta ** 2)),
            "peak": tp, "settling": ts}


@dataclass
class Truth:
    """What the analysis of the synthetic bag must find."""

    steps_deg: list[float]
    step_times: list[float]  #: [s] on the sample clock
    finals: list[float]  #: (31) steady angles [rad]
    zeta: float
    wn: float
    tension_f: float
    tension_sigma: float
    missed_samples: int
    samples_without_command: int
    latency_ms: float
    latency_slow_ms: float
    kp: float
    kd: float
    kc: float
    extra: dict[str, float] = field(default_factory=dict)


def write_run_bag(
    path: str | Path,
    *,
    kc: float = 3e-3,
    kp: float = 0.38,
    kd: float = 0.04,
    steps_deg: tuple[float, ...] = (10.0, 20.0, 0.0),
    dwell: float = 4.0,
    start: float = 0.5,
    zeta: float = 0.3,
    wn: float = 2 * math.pi * 2.0,
    tension_f: float = 4.42,
    tension_sigma: float = 0.95,
    tension_amp: float = 3.0,
    noise: float = 0.0,
    latency_ms: float = 0.5,
    latency_slow_ms: float = 2.0,
    drop_samples: tuple[tuple[int, int], ...] = ((1500, 1), (3000, 1), (6000, 1), (9000, 5)),
    drop_commands: tuple[int, ...] = (2000, 2001, 2002, 5000, 7000, 8000, 10000),
    seed: int = 0,
) -> Truth:
    robot = RobotDescription()
    joint = "tip_y"
    act = robot.actuator(joint)
    Kp = act.cable_offset * kp / (kc + act.tension_lever)
    ratio = Kp * robot.rod.length / robot.rod.bending_stiffness
    rate = robot.sample_rate
    n = int(round((start + dwell * len(steps_deg)) * rate))
    t = np.arange(n) / rate
    targets = [math.radians(d) for d in steps_deg]
    finals = [yd - yd / (1 + ratio) for yd in targets]
    step_times = [start + i * dwell for i in range(len(steps_deg))]
    y = np.zeros(n)
    force = np.zeros(n)
    prev = 0.0
    for ts, fin in zip(step_times, finals, strict=True):
        tau = t - ts
        y += (fin - prev) * second_order_step(tau, zeta, wn)
        ring = np.where(tau >= 0, tension_amp * np.exp(-tension_sigma * np.maximum(tau, 0))
                        * np.sin(2 * math.pi * tension_f * np.maximum(tau, 0)), 0.0)
        # the ring of one step stops at the next (each segment is analysed on its own)
        ring[tau >= dwell] = 0.0
        force += ring
        prev = fin
    rng = np.random.default_rng(seed)
    if noise:
        force = force + noise * rng.standard_normal(n)
    keep = np.ones(n, dtype=bool)
    missed = 0
    for i0, length in drop_samples:
        keep[i0:i0 + length] = False
        missed += length
    cmd_keep = keep.copy()
    cmd_keep[list(drop_commands)] = False

    bag = BagWriter(path)
    qos = [rosbag2.qos_dict()]
    latched = [rosbag2.qos_dict(depth=1, durability=rosbag2.DURABILITY["transient_local"])]
    jsd = message_definition("sensor_msgs/msg/JointState")
    ch = {name: bag.add_topic(f"/tentacle/{name}", jsd, latched if name == "setpoint" else qos)
          .channel_id for name in ("joint_states", "cable_tension", "motor_torque_cmd",
                                   "setpoint")}
    nodes = {
        "/tentacle/pdc_controller": {
            **robot.to_parameters(),
            f"gains.{joint}.kp": kp, f"gains.{joint}.kd": kd, f"gains.{joint}.kc": kc,
            "joints": [joint],
        },
        "/tentacle/setpoint_sequencer": {"joint": joint, "steps_deg": list(steps_deg)},
    }
    bag.add_metadata(RECORD_NAME, make_record(nodes, stamp_ns=WALL0,
                                              robot_source="/tentacle/pdc_controller"))
    names = ["mid_y", "mid_z", "tip_y", "tip_z"]
    items: list[tuple[int, int, bytes]] = []
    sp_k = 0
    for k in range(n):
        stamp = k * NS // int(rate)
        log = WALL0 + stamp + 200_000
        while sp_k < len(step_times) and t[k] >= step_times[sp_k] - 1e-12:
            items.append((ch["setpoint"], log - 100_000,
                          joint_state(stamp, [joint], [targets[sp_k]])))
            sp_k += 1
        if not keep[k]:
            continue
        items.append((ch["joint_states"], log,
                      joint_state(stamp, names, [0.0, 0.0, float(y[k]), 0.0], [0.0] * 4)))
        items.append((ch["cable_tension"], log + 10_000,
                      joint_state(stamp, names, effort=[0.0, 0.0, float(force[k]), 0.0])))
        if cmd_keep[k]:
            lat = latency_slow_ms if k % 50 == 0 else latency_ms
            items.append((ch["motor_torque_cmd"], log + int(lat * 1e6),
                          joint_state(stamp, [joint], effort=[0.01])))
    items.sort(key=lambda it: it[1])
    bag.write_many(items)
    bag.close()
    return Truth(list(steps_deg), step_times, finals, zeta, wn, tension_f, tension_sigma, missed,
                 len(drop_commands), latency_ms, latency_slow_ms, kp, kd, kc,
                 {"Kp": Kp, "ratio": ratio})
