"""tentacle_driver's serial backend against the pty device emulator, in separate processes.

The emulator (``tentacle_serial_emulator``, tentacle_sim's hardware behind a real pty) is driven
through its control socket: garbage, bad CRCs, truncated frames, a device fault, an unplug and a
replug; the driver's counters on /diagnostics must move by exactly what was injected, the link
must come back, current must be zero while it is down, and the node must stay alive.
"""
import importlib.util
import time
from pathlib import Path

import pytest

from tentacle_driver.emulator import ControlClient
from tentacle_msgs_py.testing import wait_for

_spec = importlib.util.spec_from_file_location(
    "driver_harness", Path(__file__).parent / "nodes" / "driver_harness.py")
harness = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(harness)

pytestmark = pytest.mark.ros

KT = 0.06
TIP_Y = 2
COUNTERS = ("crc_errors", "truncated_frames", "resyncs", "seq_gaps", "frames_lost")


@pytest.fixture
def probe(rclpy_context):
    node = harness.Probe(rclpy_context)
    spin = harness.Spinner(node, rclpy_context)
    yield node
    spin.stop()


def counters(d):
    return {k: int(d[k]) for k in COUNTERS}


def test_serial_link_through_the_pty_emulator(launch, probe, tmp_path):
    link, sock = tmp_path / "tty", tmp_path / "emu.sock"
    emu = launch(["tentacle_serial_emulator", "--link", str(link), "--control", str(sock),
                  "--seed", "2"], name="emulator")
    assert wait_for(lambda: link.exists() and sock.exists(), timeout=30), emu.tail()
    ctl = ControlClient(sock)
    tau = 0.0005
    probe.command = (["tip_y"], [tau])
    driver = launch(["tentacle_driver", "--ros-args", "-p", "backend:=serial",
                     "-p", f"port:={link}", "-p", "enable_on_start:=true",
                     "-p", "tare_samples:=100", "-p", "reconnect_period:=0.2",
                     "-p", "diagnostics_period:=0.25"], name="tentacle_driver")

    # --- samples flow, the loop closes through the device -----------------------------------
    d = probe.wait_diag(lambda d: d["link_up"] == "True" and int(d["commands_accepted"]) > 500,
                        timeout=60)
    assert d["backend"] == "serial" and d["tare_count"] == "1"
    with probe.lock:
        stamps = [m[0] for m in probe.js[-200:]]
    steps = [b - a for a, b in zip(stamps, stamps[1:], strict=False)]
    assert all(s > 0 for s in steps)  # stamps follow the device clock, in order
    assert sorted(steps)[len(steps) // 2] == pytest.approx(1_000_000, abs=50_000)
    assert wait_for(lambda: ctl("stats")["applied_current"][TIP_Y] == pytest.approx(tau / KT,
                                                                                     rel=1e-6),
                    timeout=20)
    s = ctl("stats")
    assert s["enable"] and s["last_command"]["currents"][TIP_Y] == pytest.approx(tau / KT)
    assert s["command_decoder"]["crc_errors"] == 0

    # --- injected link faults, counted exactly ----------------------------------------------
    base = counters(probe.wait_diag(lambda d: True, timeout=10))

    def expect(delta, timeout=20):
        want = {k: base[k] + delta.get(k, 0) for k in COUNTERS}
        d = probe.wait_diag(lambda d: counters(d) == want, timeout=timeout)
        base.update(want)
        return d

    ctl("garbage 100")
    expect({"resyncs": 1})
    ctl("badcrc 3")  # three frames in a row: one gap of three
    expect({"crc_errors": 3, "seq_gaps": 1, "frames_lost": 3})
    ctl("truncate 1 20")
    expect({"truncated_frames": 1, "seq_gaps": 1, "frames_lost": 1})
    ctl("truncate 1 45")
    ctl("garbage 7")
    expect({"truncated_frames": 1, "resyncs": 1, "seq_gaps": 1, "frames_lost": 1})
    assert driver.alive()

    # --- a device fault latches until ~/enable -----------------------------------------------
    ctl("status 0x20 5")  # AMPLIFIER_FAULT for five frames
    d = probe.wait_diag(lambda d: d["latched"] == "True", timeout=20)
    assert "device fault" in d["latched_reason"] and "AMPLIFIER_FAULT" in d["latched_reason"]
    assert wait_for(lambda: not ctl("stats")["enable"], timeout=10)
    assert ctl("stats")["applied_current"] == [0.0, 0.0, 0.0, 0.0]
    resp = probe.enable(True)
    assert resp.success and "cleared latched fault" in resp.message
    assert wait_for(lambda: ctl("stats")["enable"], timeout=10)

    # --- unplug: link down, zero current, reconnect on replug --------------------------------
    before = probe.wait_diag(lambda d: True, timeout=10)
    ctl("unplug 1.5")
    d = probe.wait_diag(lambda d: d["link_up"] == "False", timeout=20)
    assert d["_level"] == 2 and "link down" in d["_message"]
    assert d["output_zero_reason"].startswith("link down")
    time.sleep(0.3)
    s = ctl("stats")
    assert not s["plugged"]
    assert s["applied_current"] == [0.0, 0.0, 0.0, 0.0]  # the device's own watchdog
    d = probe.wait_diag(lambda d: d["link_up"] == "True" and int(d["connects"]) == 2, timeout=30)
    assert int(d["disconnects"]) == int(before["disconnects"]) + 1
    assert d["reconnects"] == "1"
    assert int(d["open_failures"]) >= 1  # it tried while the device was gone
    n = ctl("stats")["commands_received"]
    assert wait_for(lambda: ctl("stats")["commands_received"] > n + 200, timeout=20)
    assert wait_for(lambda: ctl("stats")["applied_current"][TIP_Y] > 0, timeout=20)
    js_before = len(probe.js)
    assert wait_for(lambda: len(probe.js) > js_before + 200, timeout=20)

    # --- clean exit, zero current on the way out --------------------------------------------
    assert driver.alive() and emu.alive()
    ctl.close()
    assert driver.stop() == 0
    assert "Traceback" not in driver.log()
