"""Pairing two sample streams by stamp (ROS-free).

The driver publishes each sample twice: the angles on ``joint_states`` and the tensions on
``cable_tension``, with the same header.stamp. They arrive on two subscriptions in either order;
:class:`StampPairer` hands back the pair as soon as both halves of a stamp are in. Stamps only
move forward: once a stamp is paired, older unpaired halves can never be used (the law must not
act on a sample older than one it already answered) and are dropped, and so are halves that
arrive after a newer stamp was paired.
"""
from __future__ import annotations

from typing import Generic, TypeVar

A = TypeVar("A")
B = TypeVar("B")


class StampPairer(Generic[A, B]):
    """Match halves ``a`` and ``b`` with equal integer stamps [ns].

    ``capacity`` bounds the halves waiting for their partner (oldest dropped first), so a stream
    that stops (or a driver that only publishes one topic) cannot grow memory.
    """

    def __init__(self, capacity: int = 64) -> None:
        if capacity < 1:
            raise ValueError(f"capacity: {capacity} must be >= 1")
        self.capacity = capacity
        self._a: dict[int, A] = {}
        self._b: dict[int, B] = {}
        self.last_paired: int | None = None
        self.paired = 0  #: pairs handed out
        self.dropped_late = 0  #: halves at or before the last paired stamp
        self.dropped_unpaired = 0  #: halves whose partner never came

    def add_a(self, stamp: int, value: A) -> tuple[int, A, B] | None:
        """Add an ``a`` half; returns ``(stamp, a, b)`` when this completes a pair."""
        if self._late(stamp):
            return None
        other = self._b.pop(stamp, None)
        if other is None:
            self._a[stamp] = value
            self._trim(self._a)
            return None
        return self._complete(stamp, value, other)

    def add_b(self, stamp: int, value: B) -> tuple[int, A, B] | None:
        """Add a ``b`` half; returns ``(stamp, a, b)`` when this completes a pair."""
        if self._late(stamp):
            return None
        other = self._a.pop(stamp, None)
        if other is None:
            self._b[stamp] = value
            self._trim(self._b)
            return None
        return self._complete(stamp, other, value)

    @property
    def pending(self) -> int:
        """Halves waiting for their partner."""
        return len(self._a) + len(self._b)

    def clear(self) -> None:
        """Forget the waiting halves (counted as unpaired); the last paired stamp stays."""
        self.dropped_unpaired += self.pending
        self._a.clear()
        self._b.clear()

    def _late(self, stamp: int) -> bool:
        if self.last_paired is not None and stamp <= self.last_paired:
            self.dropped_late += 1
            return True
        return False

    def _trim(self, d: dict[int, A] | dict[int, B]) -> None:
        while len(d) > self.capacity:
            del d[min(d)]
            self.dropped_unpaired += 1

    def _complete(self, stamp: int, a: A, b: B) -> tuple[int, A, B]:
        for d in (self._a, self._b):
            old = [s for s in d if s < stamp]
            for s in old:
                del d[s]
            self.dropped_unpaired += len(old)
        self.last_paired = stamp
        self.paired += 1
        return stamp, a, b
