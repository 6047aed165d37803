"""The ``serial`` backend: the I/O board over a serial port with pyserial (ROS-free).

A reader thread owns the link: it opens the port (retrying every ``reconnect_period`` while the
device is absent), reads and decodes sensor frames (:mod:`tentacle_driver.protocol`), and hands
each sample to the callback. Any error on the port -- the device unplugged, EIO, a vanished pty
-- closes it, reports the link down (the driver then drops every held command, i.e. zero torque),
and goes back to reconnecting. A link that stays silent for ``silence_timeout`` is reported down
too. Nothing here raises into the driver.

Sample stamps: the device timestamp [us] mapped onto the host clock ``now_ns()`` by an offset that
follows the fastest-arriving frames (it drops at once to a smaller host-minus-device difference
and rises by at most 1 ms per second of device time, to follow clock drift); it restarts at every
reconnect or when device time runs backwards (a device reset).
"""
from __future__ import annotations

import threading
import time
from collections import OrderedDict
from collections.abc import Callable
from typing import Any

import numpy as np

from tentacle_driver.backends.base import (
    Backend,
    BackendHealth,
    LinkCallback,
    RawCommand,
    RawSample,
    SampleCallback,
)
from tentacle_driver.protocol import (
    TYPE_SENSOR,
    CommandFrame,
    SensorFrame,
    StreamDecoder,
    encode_command,
)


class ClockMapper:
    """Device microseconds -> host nanoseconds (see the module docstring).

    ``offset = host - device`` follows the smallest observed difference (the least-delayed
    frame): it drops at once to a smaller one, and rises by at most ``slew`` seconds per second of
    device time (default 1e-3: far above crystal drift, so it follows drift, yet a late burst
    of frames moves a stamp step by at most 0.1 %).
    """

    def __init__(self, slew: float = 1e-3) -> None:
        self.slew = slew
        self._offset: float | None = None
        self._last_us = -1

    def reset(self) -> None:
        self._offset = None
        self._last_us = -1

    def map(self, device_us: int, host_ns: int) -> int:
        if device_us < self._last_us:
            self._offset = None  # device time ran backwards: a reset device
        meas = float(host_ns - device_us * 1000)
        if self._offset is None or meas < self._offset:
            self._offset = meas
        else:
            rise = self.slew * (device_us - self._last_us) * 1000.0
            self._offset += min(meas - self._offset, rise)
        self._last_us = device_us
        return int(device_us * 1000 + self._offset)


class SerialBackend(Backend):
    """The device on ``port`` at ``baud`` (see the module docstring)."""

    name = "serial"

    def __init__(
        self,
        port: str,
        baud: int = 921600,
        *,
        now_ns: Callable[[], int] | None = None,
        reconnect_period: float = 0.5,
        silence_timeout: float = 0.2,
        log: Callable[[str], None] | None = None,
    ) -> None:
        self.port = port
        self.baud = int(baud)
        self._now_ns = now_ns or time.monotonic_ns
        self.reconnect_period = reconnect_period
        self.silence_timeout = silence_timeout
        self._log = log or (lambda _msg: None)
        self.decoder = StreamDecoder(accept=(TYPE_SENSOR,))
        self.clock = ClockMapper()
        self._ser: Any = None  # serial.Serial while open
        self._write_lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._on_sample: SampleCallback | None = None
        self._on_link: LinkCallback | None = None
        self._stamp_seq: OrderedDict[int, int] = OrderedDict()
        self._cmd_seq = 0
        self.link_up = False
        self.link_reason = "not opened yet"
        self.connects = 0
        self.disconnects = 0
        self.open_failures = 0
        self.write_errors = 0
        self.commands_sent = 0
        self.commands_dropped = 0
        self.device_status = 0
        self.last_error = ""
        self._last_frame_wall = 0.0

    # --- lifecycle ---------------------------------------------------------------------------
    def open(self, on_sample: SampleCallback, on_link: LinkCallback | None = None) -> None:
        self._on_sample = on_sample
        self._on_link = on_link
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="serial-reader", daemon=True)
        self._thread.start()

    def close(self) -> None:
        if self.link_up:
            self._send(CommandFrame(self._cmd_seq, 0, (0.0, 0.0, 0.0, 0.0), False))
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        self._close_port()

    # --- reader thread -----------------------------------------------------------------------
    def _set_link(self, up: bool, reason: str) -> None:
        if up == self.link_up:
            return
        self.link_up = up
        self.link_reason = reason
        self._log(f"serial link {'up' if up else 'down'}: {reason}")
        if self._on_link is not None:
            self._on_link(up, reason)

    def _open_port(self) -> bool:
        import serial

        try:
            ser = serial.Serial(
                self.port, self.baud, timeout=0.02, write_timeout=0.05, exclusive=True
            )
        except (serial.SerialException, OSError, ValueError) as exc:
            self.open_failures += 1
            self.last_error = f"open {self.port}: {exc}"
            return False
        try:
            ser.reset_input_buffer()
        except (serial.SerialException, OSError):
            pass
        self._ser = ser
        self.decoder.reset()
        self.clock.reset()
        self._stamp_seq.clear()
        self.connects += 1
        self._last_frame_wall = time.monotonic()
        return True

    def _close_port(self) -> None:
        ser, self._ser = self._ser, None
        if ser is not None:
            try:
                ser.close()
            except Exception:  # noqa: BLE001 - closing a dead port may fail any way
                pass

    def _run(self) -> None:
        import serial

        while not self._stop.is_set():
            if self._ser is None:
                if not self._open_port():
                    self._stop.wait(self.reconnect_period)
                    continue
                self._log(f"opened {self.port} at {self.baud} baud")
            ser = self._ser
            try:
                n = ser.in_waiting
                data = ser.read(n if n > 0 else 1)
            except (serial.SerialException, OSError, TypeError, AttributeError) as exc:
                self._lost(f"{self.port}: {exc}")
                continue
            if data:
                self._handle(data)
            elif self.link_up and time.monotonic() - self._last_frame_wall > self.silence_timeout:
                self._set_link(False, f"no frame for {self.silence_timeout:.3f} s")

    def _lost(self, reason: str) -> None:
        self.last_error = reason
        self.disconnects += 1
        self._close_port()
        self.decoder.reset()
        self._set_link(False, reason)
        self._stop.wait(min(self.reconnect_period, 0.05))

    def _handle(self, data: bytes) -> None:
        for frame in self.decoder.feed(data):
            if not isinstance(frame, SensorFrame):
                continue
            self._last_frame_wall = time.monotonic()
            if not self.link_up:
                self._set_link(True, f"frames from {self.port}")
            self.device_status = frame.status
            stamp = self.clock.map(frame.t_us, self._now_ns())
            self._stamp_seq[stamp] = frame.seq
            while len(self._stamp_seq) > 256:
                self._stamp_seq.popitem(last=False)
            if self._on_sample is not None:
                self._on_sample(
                    RawSample(
                        stamp,
                        np.array(frame.encoder_counts, dtype=np.int64),
                        np.array(frame.load_cell_counts, dtype=np.int64),
                        frame.status,
                        frame.seq,
                    )
                )

    # --- commands ----------------------------------------------------------------------------
    def write(self, cmd: RawCommand) -> None:
        ack = self._stamp_seq.get(cmd.stamp_ns, 0)
        currents = tuple(float(c) for c in cmd.currents) if cmd.enable else (0.0,) * 4
        self._send(CommandFrame(self._cmd_seq, ack, currents, bool(cmd.enable)))

    def _send(self, frame: CommandFrame) -> None:
        ser = self._ser
        if ser is None or not self.link_up:
            self.commands_dropped += 1
            return
        try:
            data = encode_command(frame)
        except ValueError as exc:  # non-finite current: never sent
            self.last_error = str(exc)
            self.commands_dropped += 1
            return
        with self._write_lock:
            try:
                ser.write(data)
            except Exception as exc:  # noqa: BLE001 - any port error: the reader reconnects
                self.write_errors += 1
                self.last_error = f"write {self.port}: {exc}"
                return
        self._cmd_seq = (self._cmd_seq + 1) & 0xFFFFFFFF
        self.commands_sent += 1

    def health(self) -> BackendHealth:
        counters: dict[str, int | float | str] = dict(self.decoder.stats.as_dict())
        counters.update(
            connects=self.connects,
            reconnects=max(self.connects - 1, 0),
            disconnects=self.disconnects,
            open_failures=self.open_failures,
            write_errors=self.write_errors,
            commands_sent=self.commands_sent,
            commands_dropped=self.commands_dropped,
            device_status=f"0x{self.device_status:04x}",
            last_link_error=self.last_error,
        )
        return BackendHealth(
            link_up=self.link_up,
            hardware_id=f"serial {self.port} @ {self.baud}",
            message="" if self.link_up else self.link_reason,
            counters=counters,
        )
