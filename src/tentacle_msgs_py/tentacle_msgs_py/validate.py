"""Validation of contract inputs. Every failure raises :class:`ContractError` naming the bad value.

These are the same checks the nodes run on incoming messages and parameters, so a library user
and a node reject the same things for the same reasons.
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tentacle_msgs_py.errors import ContractError
from tentacle_msgs_py.names import JOINTS


def check_joint_names(
    names: Iterable[str], allowed: Sequence[str] = JOINTS, *, what: str = "joint names"
) -> tuple[str, ...]:
    """Return ``names`` as a tuple after checking each is in ``allowed`` and none repeats."""
    out = tuple(names)
    seen: set[str] = set()
    for n in out:
        if not isinstance(n, str):
            raise ContractError(f"{what}: {n!r} is not a string")
        if n not in allowed:
            raise ContractError(f"{what}: unknown joint {n!r} (known: {', '.join(allowed)})")
        if n in seen:
            raise ContractError(f"{what}: joint {n!r} appears twice in {list(out)}")
        seen.add(n)
    return out


def check_length(values: Sequence[object], expected: int, *, what: str = "array") -> None:
    """Raise unless ``len(values) == expected``."""
    if len(values) != expected:
        raise ContractError(f"{what}: length {len(values)}, expected {expected}")


def check_finite_array(values: ArrayLike, *, what: str = "values") -> NDArray[np.float64]:
    """Return ``values`` as a float64 array after checking every element is finite."""
    try:
        arr = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ContractError(f"{what}: {values!r} is not numeric") from exc
    if not np.all(np.isfinite(arr)):
        bad = [float(v) for v in arr.ravel() if not math.isfinite(v)]
        raise ContractError(f"{what}: non-finite value(s) {bad} in {arr.tolist()}")
    return arr


def check_finite(value: float, *, what: str = "value") -> float:
    """Return ``value`` as a float after checking it is finite (not NaN or inf)."""
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise ContractError(f"{what}: {value!r} is not a number") from exc
    if not math.isfinite(v):
        raise ContractError(f"{what}: {v} is not finite")
    return v


def check_positive(value: float, *, what: str = "value") -> float:
    """Finite and > 0."""
    v = check_finite(value, what=what)
    if v <= 0.0:
        raise ContractError(f"{what}: {v} must be > 0")
    return v


def check_non_negative(value: float, *, what: str = "value") -> float:
    """Finite and >= 0."""
    v = check_finite(value, what=what)
    if v < 0.0:
        raise ContractError(f"{what}: {v} must be >= 0")
    return v


def check_range(value: float, lo: float, hi: float, *, what: str = "value") -> float:
    """Finite and within ``[lo, hi]``."""
    v = check_finite(value, what=what)
    if not lo <= v <= hi:
        raise ContractError(f"{what}: {v} is outside [{lo}, {hi}]")
    return v
