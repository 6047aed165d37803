"""Checking incoming setpoints (ROS-free): what pdc_controller accepts on its ``setpoint`` topic.

A setpoint message names some joints and gives each a desired backbone angle y'_d [rad]. It is
applied whole or not at all: one bad entry refuses the message and the previous targets stay.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

from tentacle_msgs_py.errors import ContractError
from tentacle_msgs_py.names import JOINTS
from tentacle_msgs_py.validate import check_joint_names

#: Default limit on |y'_d| [deg]: the small-deflection model's range of validity (PHYSICS.md).
DEFAULT_MAX_SETPOINT_DEG = 20.0


class CheckedSetpoint(NamedTuple):
    """The targets to apply [rad], the entries that were clamped, and names ignored."""

    targets: dict[str, float]  #: joint -> y'_d [rad], only joints this node controls
    clamped: dict[str, float]  #: joint -> the value asked for [rad], where it was clamped
    ignored: tuple[str, ...]  #: known joints that this node does not control


def check_setpoint(
    names: Sequence[str],
    positions: Sequence[float],
    joints: Sequence[str],
    max_setpoint: float,
    *,
    clamp: bool = False,
) -> CheckedSetpoint:
    """Validate one setpoint message.

    names/positions: the message's joint names and y'_d [rad]; joints: those this node controls;
    max_setpoint: the largest |y'_d| accepted [rad]. Refused (ContractError, naming the value):
    an unknown or repeated joint name, a length mismatch, NaN or inf, and |y'_d| > max_setpoint
    unless ``clamp`` (then it is clamped to the limit and reported in ``clamped``). Known joints
    outside ``joints`` are ignored, not refused: another controller may own them (so ``targets``
    may be empty).
    """
    names = check_joint_names(names, JOINTS, what="setpoint names")
    if len(positions) != len(names):
        raise ContractError(
            f"setpoint: {len(positions)} position(s) for {len(names)} name(s) {list(names)}"
        )
    targets: dict[str, float] = {}
    clamped: dict[str, float] = {}
    ignored: list[str] = []
    for name, value in zip(names, positions, strict=True):
        v = float(value)
        if not math.isfinite(v):
            raise ContractError(f"setpoint {name}: {v} is not finite")
        if name not in joints:
            ignored.append(name)
            continue
        if abs(v) > max_setpoint:
            if not clamp:
                raise ContractError(
                    f"setpoint {name}: {v:.6g} rad ({math.degrees(v):.4g} deg) is beyond "
                    f"max_setpoint {max_setpoint:.6g} rad ({math.degrees(max_setpoint):.4g} deg)"
                )
            clamped[name] = v
            v = math.copysign(max_setpoint, v)
        targets[name] = v
    return CheckedSetpoint(targets, clamped, tuple(ignored))
