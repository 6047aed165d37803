"""Benchmark of tentacle_driver in real-time mode: sample rate and sample -> command latency.

    .venv/bin/python bench/bench_driver.py [--seconds 10]

Two configurations, each in separate processes on a leased ROS domain (LOCALHOST discovery):

* ``driver``: rod_sim (realtime, 1 kHz) -> tentacle_driver (sim backend, enabled) -> a trivial
  responder that answers every joint_states sample with a motor_torque_cmd carrying its stamp ->
  tentacle_driver -> rod_sim.
* ``baseline``: rod_sim -> the same responder answering sim/sensors_raw directly with
  sim/current_cmd (no driver): the cost of the ROS hops alone.

An observer in this process timestamps, on one monotonic clock, each sim/sensors_raw sample and
the sim/current_cmd that answers it (matched by stamp): that is the sample -> command latency
through the whole loop. Printed: samples/s on the answered topic, commands/s, latency median,
p99 and max, the driver's own /diagnostics figures (latency from the sample reaching the driver
to the command reaching it), and the ratio driver / baseline of the median and p99 latency.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import threading
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
TAU = 0.0005  # N m on tip_y: a small static bend (3.7 degrees)


# --- the responder (a process of its own) ----------------------------------------------------
def responder_main(mode: str, ros_args: list[str]) -> int:
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from tentacle_msgs_py.names import (
        DEFAULT_NAMESPACE,
        JOINT_STATES,
        JOINTS,
        MOTOR_TORQUE_CMD,
        SIM_CURRENT_CMD,
        SIM_SENSORS_RAW,
    )
    from tentacle_msgs_py.qos import SAMPLE_QOS
    from tentacle_msgs_py.runtime import run_node

    class Responder(Node):
        def __init__(self) -> None:
            super().__init__(f"bench_responder_{mode}", namespace=DEFAULT_NAMESPACE)
            self.out = JointState()
            if mode == "driver":
                self.out.name = ["tip_y"]
                self.out.effort = [TAU]
                self.pub = self.create_publisher(JointState, MOTOR_TORQUE_CMD, SAMPLE_QOS)
                self.create_subscription(JointState, JOINT_STATES, self.answer, SAMPLE_QOS)
            else:
                self.out.name = list(JOINTS)
                self.out.effort = [0.0, 0.0, TAU / 0.06, 0.0]
                self.pub = self.create_publisher(JointState, SIM_CURRENT_CMD, SAMPLE_QOS)
                self.create_subscription(JointState, SIM_SENSORS_RAW, self.answer, SAMPLE_QOS)

        def answer(self, msg: JointState) -> None:
            self.out.header.stamp = msg.header.stamp
            self.pub.publish(self.out)

    return run_node(Responder, ros_args)


# --- the observer (this process) ---------------------------------------------------------------
class Observer:
    def __init__(self, context: object) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.experimental import EventsExecutor
        from rclpy.node import Node
        from sensor_msgs.msg import JointState

        from tentacle_msgs_py.convert import time_to_ns
        from tentacle_msgs_py.names import (
            DEFAULT_NAMESPACE,
            DIAGNOSTICS,
            SIM_CURRENT_CMD,
            SIM_SENSORS_RAW,
        )
        from tentacle_msgs_py.qos import DIAGNOSTICS_QOS, SAMPLE_QOS

        self.node = Node("bench_observer", namespace=DEFAULT_NAMESPACE, context=context)
        self.lock = threading.Lock()
        self.recording = False
        self.sample_t: dict[int, int] = {}
        self.cmd_t: dict[int, int] = {}
        self.cmds = 0
        self.diag: list[dict[str, str]] = []

        def on_raw(msg: JointState) -> None:
            t = time.monotonic_ns()
            if self.recording:
                self.sample_t.setdefault(time_to_ns(msg.header.stamp), t)

        def on_cmd(msg: JointState) -> None:
            t = time.monotonic_ns()
            if self.recording:
                self.cmds += 1
                self.cmd_t.setdefault(time_to_ns(msg.header.stamp), t)

        def on_diag(msg: DiagnosticArray) -> None:
            for st in msg.status:
                if st.name.endswith("tentacle_driver") and self.recording:
                    self.diag.append({kv.key: kv.value for kv in st.values})

        n = self.node
        n.create_subscription(JointState, SIM_SENSORS_RAW, on_raw, SAMPLE_QOS)
        n.create_subscription(JointState, SIM_CURRENT_CMD, on_cmd, SAMPLE_QOS)
        n.create_subscription(DiagnosticArray, DIAGNOSTICS, on_diag, DIAGNOSTICS_QOS)
        self.ex = EventsExecutor(context=context)
        self.ex.add_node(n)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set():
            self.ex.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        self.ex.shutdown(timeout_sec=1.0)
        self.node.destroy_node()


def cpu_seconds(pid: int) -> float:
    """utime + stime of a process [s] (Linux /proc)."""
    import os

    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def run_config(mode: str, seconds: float, env: dict[str, str], logdir: Path,
               context: object) -> dict[str, float]:
    from tentacle_msgs_py.testing import NodeProcess

    procs: list[NodeProcess] = []
    obs = Observer(context)
    try:
        procs.append(NodeProcess(["rod_sim", "--ros-args", "-p", "clock_mode:=realtime"], env,
                                 logdir, name=f"rod_sim_{mode}"))
        if mode == "driver":
            procs.append(NodeProcess(["tentacle_driver", "--ros-args", "-p",
                                      "enable_on_start:=true"], env, logdir, name="driver"))
        procs.append(NodeProcess([sys.executable, __file__, "--responder", mode], env, logdir,
                                 name=f"responder_{mode}"))
        # warm up: discovery, the driver's start-up tare (200 samples), steady state
        deadline = time.monotonic() + 60
        obs.recording = True
        while time.monotonic() < deadline and len(obs.cmd_t) < 2000:
            time.sleep(0.1)
        if len(obs.cmd_t) < 2000:
            raise RuntimeError(f"{mode}: the loop did not start; see logs in {logdir}")
        with obs.lock:
            obs.sample_t.clear()
            obs.cmd_t.clear()
            obs.cmds = 0
            obs.diag.clear()
        t0 = time.monotonic()
        cpu0 = {p.name: cpu_seconds(p.pid) for p in procs}
        time.sleep(seconds)
        obs.recording = False
        dt = time.monotonic() - t0
        cpu = {name: (cpu_seconds(p.pid) - cpu0[p.name]) / dt for p in procs
               for name in [p.name]}
        alive = all(p.alive() for p in procs)
    finally:
        obs.close()
        for p in reversed(procs):
            p.stop()
    lat = np.array([obs.cmd_t[s] - t for s, t in obs.sample_t.items() if s in obs.cmd_t]) * 1e-6
    lat = lat[lat >= 0]
    answered = lat.size / max(len(obs.sample_t), 1)
    out = {
        "sample_rate": len(obs.sample_t) / dt,
        "command_rate": obs.cmds / dt,
        "answered": answered,
        "median": float(np.median(lat)) if lat.size else float("nan"),
        "p99": float(np.percentile(lat, 99)) if lat.size else float("nan"),
        "max": float(lat.max()) if lat.size else float("nan"),
        "alive": float(alive),
    }
    for name, share in cpu.items():
        out["cpu_" + name.split("_")[0]] = share
    if obs.diag:
        d = obs.diag[1:] or obs.diag
        out["driver_rate"] = statistics.median(float(x["sample_rate_hz"]) for x in d)
        out["driver_median"] = statistics.median(float(x["latency_median_ms"]) for x in d)
        out["driver_p99"] = statistics.median(float(x["latency_p99_ms"]) for x in d)
        out["driver_trips"] = float(d[-1]["watchdog_trips"])
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--responder", choices=("driver", "raw"), help=argparse.SUPPRESS)
    a, rest = ap.parse_known_args()
    if a.responder:
        return responder_main(a.responder, rest)

    import os
    import tempfile

    import rclpy

    from tentacle_msgs_py.testing import DomainLease, ros_env

    with DomainLease() as lease, tempfile.TemporaryDirectory(prefix="bench_driver_") as tmp:
        env = ros_env(lease.domain_id)
        os.environ.update(ROS_DOMAIN_ID=str(lease.domain_id),
                          ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
        ctx = rclpy.Context()
        rclpy.init(context=ctx, domain_id=lease.domain_id)
        try:
            base = run_config("raw", a.seconds, env, Path(tmp), ctx)
            drv = run_config("driver", a.seconds, env, Path(tmp), ctx)
        finally:
            rclpy.try_shutdown(context=ctx)
    load = os.getloadavg()[0]
    print(f"tentacle_driver real-time benchmark, {a.seconds:g} s per configuration, "
          f"ROS domain {lease.domain_id} (LOCALHOST), {os.cpu_count()} cores, "
          f"load average {load:.1f} at the end")
    print(f"{'':34s}{'baseline (no driver)':>22s}{'through the driver':>22s}")
    rows = [
        ("rod_sim samples [1/s]", "sample_rate", "{:.1f}"),
        ("sim/current_cmd [1/s]", "command_rate", "{:.1f}"),
        ("samples answered [%]", "answered", "{:.1%}"),
        ("latency median [ms]", "median", "{:.3f}"),
        ("latency p99 [ms]", "p99", "{:.3f}"),
        ("latency max [ms]", "max", "{:.3f}"),
        ("CPU rod_sim [share of a core]", "cpu_rod", "{:.0%}"),
        ("CPU tentacle_driver", "cpu_driver", "{:.0%}"),
        ("CPU responder", "cpu_responder", "{:.0%}"),
    ]
    for label, key, fmt in rows:
        b = fmt.format(base[key]) if key in base else "-"
        d = fmt.format(drv[key]) if key in drv else "-"
        print(f"{label:34s}{b:>22s}{d:>22s}")
    if "driver_rate" in drv:
        print(f"driver /diagnostics: joint_states {drv['driver_rate']:.1f} Hz, sample->command "
              f"latency inside the driver median {drv['driver_median']:.3f} ms, "
              f"p99 {drv['driver_p99']:.3f} ms, watchdog trips {drv['driver_trips']:.0f}")
    print(f"ratio driver / baseline: median {drv['median'] / base['median']:.2f}x, "
          f"p99 {drv['p99'] / base['p99']:.2f}x")
    ok = drv["alive"] and base["alive"]
    if not ok:
        print("a process died during the run", file=sys.stderr)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
