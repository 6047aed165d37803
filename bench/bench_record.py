"""Benchmark of tentacle_bag: writer choice, write/read rates, and live recording without drops.

    .venv/bin/python bench/bench_record.py                  # offline + 600 s live (the issue's)
    .venv/bin/python bench/bench_record.py --duration 60    # shorter live run
    .venv/bin/python bench/bench_record.py --offline-only

Offline (same run, same machine, best of 3): N serialized sensor_msgs/JointState (4 joints,
152 bytes) written as a rosbag2 MCAP bag by

* tentacle_bag's BagWriter (the mcap library; zstd chunks; the recorder's writer), also with
  ``compression none``,
* rosbags' rosbag2 Writer with its MCAP storage (the alternative; no chunk compression),

then read back by BagReader (mcap reader) and rosbags' AnyReader, and decoded by
tentacle_bag.cdr.decode_joint_state and by rosbags' deserialize_cdr. Printed: messages/s, MB/s,
file size, and the ratio to the rosbags figures.

Live: under the network rule (a leased ROS domain, LOCALHOST), one publisher process sends
joint_states, cable_tension and motor_torque_cmd at 1 kHz each (tests/nodes/bag_publisher.py,
absolute deadlines) for ``--duration`` s to tentacle_record and, at the same time, to a baseline
subscriber with the same raw subscriptions that only counts (tests/nodes/bag_counter.py). The
publisher starts once both are matched, so every message must arrive. Printed: sent, recorded,
drops (sent - recorded, and gaps in the recorded sequence), the recorder's CPU share (of one
core, from /proc over the publishing window) against the baseline's, the bag size and the
sustained write rate.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
NODES = REPO / "tests" / "nodes"
TOPICS = ("joint_states", "cable_tension", "motor_torque_cmd")


def sample_message() -> bytes:
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    t = ts.types
    msg = t["sensor_msgs/msg/JointState"](
        header=t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](
            sec=1000, nanosec=5_000_000), frame_id=""),
        name=["mid_y", "mid_z", "tip_y", "tip_z"],
        position=np.array([0.1, 0.2, 0.3, 0.4]), velocity=np.array([1.0, 2.0, 3.0, 4.0]),
        effort=np.array([]))
    return bytes(ts.serialize_cdr(msg, "sensor_msgs/msg/JointState"))


def best_of(n: int, fn: Callable[[], object]) -> float:
    best = float("inf")
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def offline(n: int, work: Path) -> None:
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import StoragePlugin
    from rosbags.rosbag2 import Writer as RosbagsWriter
    from rosbags.typesys import Stores, get_typestore

    from tentacle_bag import rosbag2
    from tentacle_bag.cdr import decode_joint_state
    from tentacle_bag.msgdefs import message_definition
    from tentacle_bag.reader import BagReader
    from tentacle_bag.writer import BagWriter

    data = sample_message()
    defn = message_definition("sensor_msgs/msg/JointState")
    ts = get_typestore(Stores.ROS2_JAZZY)
    t0 = 1_800_000_000_000_000_000
    counter = iter(range(10**9))

    def fresh() -> Path:
        p = work / f"b{next(counter)}"
        shutil.rmtree(p, ignore_errors=True)
        return p

    paths: dict[str, Path] = {}

    def ours(compression: str) -> Callable[[], None]:
        def run() -> None:
            p = fresh()
            w = BagWriter(p, compression=compression, fsync=False)
            cid = w.add_topic("/tentacle/joint_states", defn, [rosbag2.qos_dict()]).channel_id
            w.write_many((cid, t0 + k * 1_000_000, data) for k in range(n))
            w.close()
            paths[compression] = p
        return run

    def theirs() -> None:
        p = fresh()
        w = RosbagsWriter(p, version=8, storage_plugin=StoragePlugin.MCAP)
        w.open()
        c = w.add_connection("/tentacle/joint_states", "sensor_msgs/msg/JointState",
                             typestore=ts)
        for k in range(n):
            w.write(c, t0 + k * 1_000_000, data)
        w.close()
        paths["rosbags"] = p

    size = len(data)
    rows = []
    timings = {}
    for label, fn in (("tentacle_bag BagWriter (mcap, zstd chunks)", ours("zstd")),
                      ("tentacle_bag BagWriter (mcap, no compression)", ours("none")),
                      ("rosbags Writer (mcap storage)", theirs)):
        dt = best_of(3, fn)
        key = {"tentacle_bag BagWriter (mcap, zstd chunks)": "zstd",
               "tentacle_bag BagWriter (mcap, no compression)": "none"}.get(label, "rosbags")
        fsize = sum(f.stat().st_size for f in paths[key].glob("*.mcap"))
        timings[key] = dt
        rows.append((label, n / dt, n * size / dt / 1e6, fsize / 1e6))
    print(f"\n== write: {n} JointState messages of {size} bytes (best of 3)")
    print(f"{'writer':48} {'msg/s':>10} {'MB/s':>8} {'file MB':>8} {'vs rosbags':>10}")
    for label, rate, mbs, fmb in rows:
        print(f"{label:48} {rate:10.0f} {mbs:8.1f} {fmb:8.2f} "
              f"{rate / (n / timings['rosbags']):9.2f}x")

    def read_ours() -> None:
        with BagReader(paths["zstd"]) as r:
            for _ in r.messages(log_time_order=False):
                pass

    def read_ours_sorted() -> None:
        with BagReader(paths["zstd"]) as r:
            for _ in r.messages():
                pass

    def read_rosbags() -> None:
        with AnyReader([paths["rosbags"]], default_typestore=ts) as ar:
            for _ in ar.messages():
                pass

    dec_n = min(n, 50_000)

    def dec_ours() -> None:
        for _ in range(dec_n):
            decode_joint_state(data)

    def dec_rosbags() -> None:
        for _ in range(dec_n):
            ts.deserialize_cdr(data, "sensor_msgs/msg/JointState")

    r_rb = n / best_of(3, read_rosbags)
    d_rb = dec_n / best_of(3, dec_rosbags)
    print("\n== read and decode (best of 3)")
    print(f"{'reader':48} {'msg/s':>10} {'vs rosbags':>10}")
    for label, rate, ref in (
            ("BagReader (mcap reader), file order", n / best_of(3, read_ours), r_rb),
            ("BagReader (mcap reader), log-time order", n / best_of(3, read_ours_sorted), r_rb),
            ("rosbags AnyReader", r_rb, r_rb),
            ("decode: tentacle_bag.cdr.decode_joint_state", dec_n / best_of(3, dec_ours), d_rb),
            ("decode: rosbags deserialize_cdr", d_rb, d_rb)):
        print(f"{label:48} {rate:10.0f} {rate / ref:9.2f}x")


def cpu_ticks(pid: int) -> int:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return int(fields[11]) + int(fields[12])  # utime + stime


def live(duration: float, work: Path, depth: int) -> int:
    from tentacle_bag.cdr import decode_joint_state
    from tentacle_bag.reader import BagReader
    from tentacle_msgs_py.process import DomainLease, NodeProcess, ros_env, wait_for

    hz = os.sysconf("SC_CLK_TCK")
    bag = work / "live"
    shutil.rmtree(bag, ignore_errors=True)
    with DomainLease() as lease:
        env = ros_env(lease.domain_id)
        full = [f"/tentacle/{t}" for t in TOPICS]
        procs: list[NodeProcess] = []
        try:
            rec = NodeProcess(["tentacle_record", "--ros-args", "-p", f"output:={bag}",
                               "-p", f"topics:=[{','.join(TOPICS)}]"], env, work, name="rec")
            procs.append(rec)
            cnt = NodeProcess([sys.executable, str(NODES / "bag_counter.py"),
                               str(work / "counter.json"), ",".join(full)], env, work,
                              name="counter")
            procs.append(cnt)
            assert wait_for(lambda: "ready" in cnt.log(), 60), cnt.tail()
            summary = work / "pub.json"
            pub = NodeProcess([sys.executable, str(NODES / "bag_publisher.py"), "--rate", "1000",
                               "--duration", str(duration), "--topics", ",".join(TOPICS),
                               "--summary", str(summary), "--wait-subscribers", "2"]
                              + (["--depth", str(depth)] if depth else []),
                              env, work, name="pub")
            procs.append(pub)
            if not wait_for(lambda: all(f"recording {t} " in rec.log() for t in full), 60):
                print(rec.tail())
                return 1
            if not wait_for(lambda: "publishing" in pub.log(), 60):
                print(pub.tail())
                return 1
            c0 = {p.name: cpu_ticks(p.pid) for p in (rec, cnt, pub)}
            w0 = time.monotonic()
            print(f"\n== live: 3 topics x 1 kHz for {duration:g} s (domain {lease.domain_id})",
                  flush=True)
            while pub.alive():
                time.sleep(min(10.0, max(0.5, duration / 20)))
                elapsed = time.monotonic() - w0
                if elapsed > duration + 120:
                    print("publisher overran by 2 minutes; stopping")
                    break
                size = sum(f.stat().st_size for f in bag.glob("*.mcap"))
                print(f"  t={elapsed:6.0f} s  bag {size / 2**20:7.1f} MiB", flush=True)
                if pub.alive():
                    c1 = {p.name: cpu_ticks(p.pid) for p in (rec, cnt, pub)}
                    w1 = time.monotonic()
            pub.wait(30)
            time.sleep(1.0)
            assert rec.stop(timeout=30) == 0, rec.tail()
            assert cnt.stop(timeout=30) == 0, cnt.tail()
        finally:
            for p in reversed(procs):
                p.stop()
    wall = w1 - w0
    share = {k: (c1[k] - c0[k]) / hz / wall for k in c0}
    sent = json.loads(summary.read_text())["counts"]
    counted = json.loads((work / "counter.json").read_text())["counts"]
    gaps = {}
    with BagReader(bag) as r:
        recorded = {t: r.topics[f"/tentacle/{t}"].count if f"/tentacle/{t}" in r.topics else 0
                    for t in TOPICS}
        last: dict[str, int] = {}
        for m in r.messages(log_time_order=False):
            t = m.topic.rsplit("/", 1)[1]
            k = round(decode_joint_state(m.data).position[0])
            if t in last and k != last[t] + 1:
                gaps[t] = gaps.get(t, 0) + 1
            last[t] = k
        size = sum(f.stat().st_size for f in r.files)
        span = r.duration_s
        lost = r.lost_upstream()
    total_sent = sum(sent[t] for t in TOPICS)
    total_rec = sum(recorded.values())
    print(f"{'topic':20} {'sent':>9} {'recorded':>9} {'drops':>6} {'gaps':>5} {'baseline':>9}")
    for t in TOPICS:
        print(f"{t:20} {sent[t]:9d} {recorded[t]:9d} {sent[t] - recorded[t]:6d} "
              f"{gaps.get(t, 0):5d} {counted[f'/tentacle/{t}']:9d}")
    print(f"achieved publish rate: {sent[TOPICS[0]] / duration:.1f} Hz per topic")
    print(f"CPU share of one core over {wall:.0f} s: tentacle_record {share['rec']:.1%}, "
          f"baseline raw subscriber {share['counter']:.1%}, publisher {share['pub']:.1%}")
    print(f"recorder / baseline CPU: {share['rec'] / max(share['counter'], 1e-9):.2f}x")
    print(f"bag: {size / 2**20:.1f} MiB for {total_rec} messages over {span:.1f} s: "
          f"{total_rec / span:.0f} msg/s, {size / span / 1e3:.1f} kB/s on disk "
          f"({total_rec * len(sample_message()) / span / 1e3:.1f} kB/s of messages)")
    drops = total_sent - total_rec
    print(f"publisher keep-last depth: {depth or 'the contract SAMPLE_QOS (10)'}")
    print(f"DROPS: {drops} of {total_sent}" + ("" if not gaps else f", gaps {gaps}")
          + (f"; DDS reported lost before reaching the recorder: {lost}" if lost else ""))
    return 0 if drops == 0 and not gaps else 1


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=600.0, help="live run [s] (default 600)")
    ap.add_argument("--messages", type=int, default=200_000, help="offline message count")
    ap.add_argument("--offline-only", action="store_true")
    ap.add_argument("--live-only", action="store_true")
    ap.add_argument("--keep", action="store_true", help="keep the work directory")
    ap.add_argument("--publisher-depth", type=int, default=0,
                    help="publisher keep-last depth (default: the contract's SAMPLE_QOS, 10)")
    a = ap.parse_args()
    work = Path(tempfile.mkdtemp(prefix="bench_record."))
    try:
        rc = 0
        if not a.live_only:
            offline(a.messages, work)
        if not a.offline_only:
            rc = live(a.duration, work, a.publisher_depth)
        return rc
    finally:
        if a.keep:
            print(f"work directory: {work}")
        else:
            shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
