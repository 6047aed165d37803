"""Step sequences of setpoints (ROS-free): the logic of the setpoint_sequencer node.

A sequence is a list of targets [rad] held ``dwell`` seconds each, starting ``start_delay``
seconds after the sequencer starts, run ``repeat`` times (0 = forever). Time is whatever clock the
caller passes (the node passes its ROS clock, so sim time works). Step k (counting over all
passes) starts at ``start_delay + k dwell``; with ``at_end="exit"`` the sequence is finished when
the last step's dwell has passed.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

from tentacle_msgs_py.errors import ContractError
from tentacle_msgs_py.validate import check_finite, check_finite_array, check_non_negative

AT_END = ("hold", "exit")


@dataclass(frozen=True)
class StepSequence:
    """steps [rad]; dwell [s] per step (> 0); start_delay [s] (>= 0); repeat: passes (0 =
    forever); at_end: ``hold`` (keep the last target, never finish) or ``exit``."""

    steps: tuple[float, ...]
    dwell: float
    start_delay: float = 0.0
    repeat: int = 1
    at_end: str = "hold"

    def __post_init__(self) -> None:
        steps = tuple(float(v) for v in check_finite_array(list(self.steps), what="steps"))
        if not steps:
            raise ContractError("steps: empty; give at least one step")
        object.__setattr__(self, "steps", steps)
        dwell = check_finite(self.dwell, what="dwell [s]")
        if dwell <= 0.0:
            raise ContractError(f"dwell [s]: {dwell} must be > 0")
        object.__setattr__(self, "dwell", dwell)
        object.__setattr__(
            self, "start_delay", check_non_negative(self.start_delay, what="start_delay [s]")
        )
        if isinstance(self.repeat, bool) or not isinstance(self.repeat, int) or self.repeat < 0:
            raise ContractError(f"repeat: {self.repeat!r} must be an integer >= 0 (0 = forever)")
        if self.at_end not in AT_END:
            raise ContractError(f"at_end: {self.at_end!r} must be one of {', '.join(AT_END)}")

    @classmethod
    def from_degrees(
        cls, steps_deg: Sequence[float], dwell: float, start_delay: float = 0.0,
        repeat: int = 1, at_end: str = "hold",
    ) -> StepSequence:
        """The same with the steps given in degrees."""
        deg = check_finite_array(list(steps_deg), what="steps_deg")
        return cls(tuple(math.radians(float(v)) for v in deg), dwell, start_delay, repeat, at_end)

    @property
    def total_steps(self) -> int | None:
        """Steps over all passes (None = forever)."""
        return None if self.repeat == 0 else self.repeat * len(self.steps)

    @property
    def end_time(self) -> float:
        """When the last step's dwell ends [s after start]; inf when repeating forever."""
        total = self.total_steps
        return math.inf if total is None else self.start_delay + total * self.dwell

    def step_index(self, t: float) -> int | None:
        """The step k (over all passes) in force at time t [s after start]; None before the
        first. After the end the last step stays in force."""
        if t < self.start_delay:
            return None
        k = int(math.floor((t - self.start_delay) / self.dwell + 1e-9))
        total = self.total_steps
        return k if total is None else min(k, total - 1)

    def target(self, k: int) -> float:
        """The target [rad] of step k."""
        return self.steps[k % len(self.steps)]

    def finished(self, t: float) -> bool:
        """True once an ``exit`` sequence's last dwell has passed."""
        return self.at_end == "exit" and t >= self.end_time


class Step(NamedTuple):
    """A step to publish: k over all passes, the pass, its slot in ``steps``, target [rad]."""

    k: int
    pass_: int
    slot: int
    target: float
    skipped: int  #: steps jumped over since the previous one (a clock jump)


class Sequencer:
    """Walks a :class:`StepSequence` on a clock the caller supplies.

    ``start(t0)`` fixes the origin; each ``poll(t)`` returns the new :class:`Step` when one
    begins (only the latest if the clock jumped over several), else None. A clock that runs
    backwards (a restarted simulation) yields nothing until it passes the last step again.
    """

    def __init__(self, sequence: StepSequence) -> None:
        self.sequence = sequence
        self.t0: float | None = None
        self.current: int | None = None

    def start(self, t0: float) -> None:
        self.t0 = float(t0)

    @property
    def started(self) -> bool:
        return self.t0 is not None

    def elapsed(self, t: float) -> float:
        if self.t0 is None:
            raise ContractError("sequencer: poll before start")
        return float(t) - self.t0

    def poll(self, t: float) -> Step | None:
        k = self.sequence.step_index(self.elapsed(t))
        if k is None or (self.current is not None and k <= self.current):
            return None
        skipped = k - (0 if self.current is None else self.current + 1)
        self.current = k
        n = len(self.sequence.steps)
        return Step(k, k // n, k % n, self.sequence.target(k), skipped)

    def finished(self, t: float) -> bool:
        return self.t0 is not None and self.sequence.finished(self.elapsed(t))
