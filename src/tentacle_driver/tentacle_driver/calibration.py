"""Calibration from the shared robot description (ROS-free).

Per joint j, with the joint's :class:`~tentacle_msgs_py.robot.Actuator` (a, b, r, kt) and the
robot's encoder and load cell:

* encoder counts -> motor angle:  ``th_m = 2 pi counts / counts_per_rev``          [rad]
* motor angle -> backbone angle:  ``y'(s) = b th_m / (r a) = th_m / transmission``  [rad] (19)
  (an uncabled joint's motor is not tied to the rod; its "angle" is the motor angle scaled the
  same way, which is what it would be if the cables were attached.)
* velocity: the backward difference of the angle over the actual sample interval, filtered by a
  first-order low-pass with cutoff ``fc`` [Hz] (exact discretisation of ``1/(1 + s/(2 pi fc))``:
  ``v_k = v_{k-1} + alpha (dy/dt - v_{k-1})``, ``alpha = 1 - exp(-2 pi fc dt)``). Default 100 Hz:
  2.5 degrees of phase lag at the 4.4 Hz first closed-loop mode, and one encoder count
  (2 pi/2000/40 = 7.9e-5 rad of backbone) per 1 ms sample reads as 0.079 rad/s before filtering.
* load-cell counts -> tension:    ``F = (counts - tare_offset) / counts_per_newton`` [N]
* motor torque -> current:        ``i = tau_m / kt``                                 [A]

Arrays are ordered like the driver's ``joints`` (a subset of JOINTS, in JOINTS order).
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tentacle_msgs_py.errors import ContractError
from tentacle_msgs_py.names import JOINTS
from tentacle_msgs_py.robot import RobotDescription
from tentacle_msgs_py.validate import check_joint_names, check_positive

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]

#: Default velocity filter cutoff [Hz].
DEFAULT_VELOCITY_CUTOFF = 100.0
_INT32_SPAN = 1 << 32


@dataclass(frozen=True)
class Calibration:
    """Counts <-> SI for a set of joints. Build with :meth:`from_robot`."""

    joints: tuple[str, ...]
    counts_per_rev: int  #: encoder counts per motor revolution
    transmission: F64  #: r a / b per joint [rad motor / rad backbone]
    counts_per_newton: float  #: load-cell ADC gain [counts/N]
    torque_constant: F64  #: kt per joint [N m/A]
    current_limit: F64  #: amplifier limit per joint [A]
    load_cell_range: float  #: |F| the load cell can measure [N]

    @classmethod
    def from_robot(cls, robot: RobotDescription, joints: Sequence[str] = JOINTS) -> Calibration:
        js = tuple(check_joint_names(joints, JOINTS, what="calibration joints"))
        if not js:
            raise ContractError("calibration joints: empty")
        acts = [robot.actuator(j) for j in js]
        return cls(
            joints=js,
            counts_per_rev=int(robot.encoder.counts_per_rev),
            transmission=np.array([a.transmission for a in acts]),
            counts_per_newton=float(robot.load_cell.counts_per_newton),
            torque_constant=np.array([a.torque_constant for a in acts]),
            current_limit=np.array([a.current_limit for a in acts]),
            load_cell_range=float(robot.load_cell.range),
        )

    @property
    def rad_per_count(self) -> F64:
        """Backbone angle of one encoder count, per joint [rad]."""
        return (2.0 * math.pi / self.counts_per_rev) / self.transmission

    # --- encoder ------------------------------------------------------------------------------
    def motor_angle(self, counts: ArrayLike) -> F64:
        """Encoder counts -> motor shaft angle [rad]."""
        return np.asarray(counts, dtype=np.float64) * (2.0 * math.pi / self.counts_per_rev)

    def backbone_angle(self, counts: ArrayLike) -> F64:
        """Encoder counts -> backbone angle y'(s) = b th_m / (r a) [rad]."""
        return self.motor_angle(counts) / self.transmission

    def counts_from_angle(self, angle: ArrayLike) -> I64:
        """Backbone angle [rad] -> the nearest encoder count (inverse, for tests and emulators)."""
        th_m = np.asarray(angle, dtype=np.float64) * self.transmission
        return np.rint(th_m * self.counts_per_rev / (2.0 * math.pi)).astype(np.int64)

    # --- load cell ----------------------------------------------------------------------------
    def tension(self, counts: ArrayLike, offset: ArrayLike) -> F64:
        """Load-cell counts -> differential tension F [N], after removing the tare offset."""
        c = np.asarray(counts, dtype=np.float64)
        return (c - np.asarray(offset, dtype=np.float64)) / self.counts_per_newton

    def counts_from_tension(self, tension: ArrayLike, offset: ArrayLike) -> I64:
        """Tension [N] -> the nearest ADC count with the given offset (inverse)."""
        c = np.asarray(tension, dtype=np.float64) * self.counts_per_newton
        return np.rint(c + np.asarray(offset, dtype=np.float64)).astype(np.int64)

    # --- amplifier ----------------------------------------------------------------------------
    def current(self, torque: ArrayLike) -> F64:
        """Motor torque tau_m [N m] -> amplifier current i = tau_m / kt [A]."""
        return np.asarray(torque, dtype=np.float64) / self.torque_constant

    def torque(self, current: ArrayLike) -> F64:
        """Amplifier current [A] -> motor torque [N m] (inverse)."""
        return np.asarray(current, dtype=np.float64) * self.torque_constant

    @property
    def amplifier_torque_limit(self) -> F64:
        """kt * current_limit per joint [N m]."""
        return self.torque_constant * self.current_limit


def unwrap_int32_delta(new: ArrayLike, old: ArrayLike) -> I64:
    """``new - old`` for counters that wrap at 32 bits (serial encoders), as signed int64."""
    d = np.asarray(new, dtype=np.int64) - np.asarray(old, dtype=np.int64)
    return (d + (_INT32_SPAN >> 1)) % _INT32_SPAN - (_INT32_SPAN >> 1)


class VelocityFilter:
    """Backward difference of the angle, first-order low-pass with cutoff ``cutoff_hz``.

    ``update(angle, t_ns)`` returns the rate estimate [rad/s]. The difference uses the actual
    interval between sample stamps, so a lost sample does not spike the estimate; a stamp that
    does not advance (duplicate, clock reset) restarts the filter at zero rate.
    """

    def __init__(self, n: int, cutoff_hz: float = DEFAULT_VELOCITY_CUTOFF) -> None:
        self.cutoff_hz = check_positive(cutoff_hz, what="velocity cutoff [Hz]")
        self._n = n
        self._angle: F64 | None = None
        self._t_ns = 0
        self.rate: F64 = np.zeros(n)

    def reset(self) -> None:
        self._angle = None
        self.rate = np.zeros(self._n)

    def alpha(self, dt: float) -> float:
        """Filter gain for a step of ``dt`` seconds."""
        return 1.0 - math.exp(-2.0 * math.pi * self.cutoff_hz * dt)

    def update(self, angle: F64, t_ns: int) -> F64:
        if self._angle is None or t_ns <= self._t_ns:
            self.rate = np.zeros(self._n)
        else:
            dt = (t_ns - self._t_ns) * 1e-9
            raw = (angle - self._angle) / dt
            self.rate = self.rate + self.alpha(dt) * (raw - self.rate)
        self._angle = np.array(angle, dtype=np.float64)
        self._t_ns = t_ns
        return self.rate


class TareError(ContractError):
    """A tare could not be taken; the message says why (offsets unchanged)."""


class TareBuffer:
    """The last ``n_samples`` raw load-cell readings, and whether each was taken at rest.

    "At rest" means no current was commanded to any motor for that sample (the driver knows what
    it sent). :meth:`offsets` averages the window when it is full and entirely at rest; the driver
    keeps it filled all the time, so a tare needs no waiting.
    """

    def __init__(self, n_joints: int, n_samples: int) -> None:
        if int(n_samples) != n_samples or n_samples < 1:
            raise ContractError(f"tare_samples: {n_samples!r} must be a positive integer")
        self.n_samples = int(n_samples)
        self._data = np.zeros((self.n_samples, n_joints), dtype=np.float64)
        self._rest = np.zeros(self.n_samples, dtype=bool)
        self._i = 0
        self._count = 0

    def add(self, load_cell_counts: ArrayLike, at_rest: bool) -> None:
        self._data[self._i] = np.asarray(load_cell_counts, dtype=np.float64)
        self._rest[self._i] = at_rest
        self._i = (self._i + 1) % self.n_samples
        self._count = min(self._count + 1, self.n_samples)

    def clear(self) -> None:
        self._count = 0
        self._i = 0

    @property
    def ready(self) -> bool:
        """A tare would succeed now."""
        return self._count == self.n_samples and bool(self._rest.all())

    def offsets(self) -> tuple[F64, F64]:
        """(mean counts, standard deviation of the counts) per joint; raises :class:`TareError`."""
        if self._count < self.n_samples:
            raise TareError(
                f"tare: only {self._count} of {self.n_samples} samples since start or reconnect"
            )
        busy = int(self.n_samples - np.count_nonzero(self._rest))
        if busy:
            raise TareError(
                f"tare: {busy} of the last {self.n_samples} samples had current commanded; "
                "disable the driver (or command zero torque) and keep the rod still"
            )
        return self._data.mean(axis=0), self._data.std(axis=0)
