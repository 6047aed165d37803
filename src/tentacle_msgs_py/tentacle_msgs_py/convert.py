"""Conversions between messages and numpy.

JointState <-> arrays ordered by a joint list (by name, subsets allowed), and
builtin_interfaces/Time <-> int nanoseconds. The message-building functions import the
message classes lazily, so the pure functions here work without ROS.
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tentacle_msgs_py.errors import ContractError
from tentacle_msgs_py.names import JOINTS
from tentacle_msgs_py.validate import check_finite_array, check_joint_names

NS_PER_S = 1_000_000_000
_FIELDS = ("position", "velocity", "effort")


def time_to_ns(stamp: Any) -> int:
    """builtin_interfaces/Time (or anything with ``sec`` and ``nanosec``) -> int nanoseconds."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def ns_to_time(ns: int) -> Any:
    """int nanoseconds (>= 0) -> builtin_interfaces/Time."""
    from builtin_interfaces.msg import Time

    ns = int(ns)
    if ns < 0:
        raise ContractError(f"stamp: {ns} ns is negative; builtin_interfaces/Time cannot hold it")
    sec, nanosec = divmod(ns, NS_PER_S)
    return Time(sec=sec, nanosec=nanosec)


def joint_indices(
    names: Sequence[str], joints: Sequence[str], *, what: str = "JointState"
) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Match message joint names against a node's joint list.

    Returns ``(msg_idx, joint_idx)``: message entry ``msg_idx[k]`` is joint
    ``joints[joint_idx[k]]``.
    Raises :class:`ContractError` for a name not in ``joints`` or a duplicate.
    """
    names = check_joint_names(names, joints, what=f"{what} names")
    lookup = {j: i for i, j in enumerate(joints)}
    msg_idx = np.arange(len(names), dtype=np.intp)
    joint_idx = np.fromiter((lookup[n] for n in names), dtype=np.intp, count=len(names))
    return msg_idx, joint_idx


def joint_state_to_arrays(
    msg: Any,
    joints: Sequence[str] = JOINTS,
    fields: Sequence[str] = _FIELDS,
    *,
    require_all: bool = False,
    what: str = "JointState",
) -> tuple[dict[str, NDArray[np.float64]], NDArray[np.bool_]]:
    """Unpack a JointState into arrays ordered like ``joints``.

    ``fields``: which of position/velocity/effort to read; each must have one finite value per
    name. Joints absent from the message are NaN in the arrays and False in the returned mask.
    ``require_all``: every joint of ``joints`` must be present.

    Raises :class:`ContractError` for unknown or duplicate names, wrong lengths, or NaN/inf.
    """
    names = list(msg.name)
    msg_idx, joint_idx = joint_indices(names, joints, what=what)
    present = np.zeros(len(joints), dtype=bool)
    present[joint_idx] = True
    if require_all and not present.all():
        missing = [j for j, p in zip(joints, present, strict=True) if not p]
        raise ContractError(f"{what}: missing joint(s) {missing}")
    out: dict[str, NDArray[np.float64]] = {}
    for f in fields:
        if f not in _FIELDS:
            raise ContractError(f"{what}: unknown field {f!r}")
        values = getattr(msg, f)
        if len(values) != len(names):
            raise ContractError(
                f"{what}.{f}: length {len(values)}, expected {len(names)} (one per name {names})"
            )
        vals = check_finite_array(values, what=f"{what}.{f}")
        arr = np.full(len(joints), np.nan)
        arr[joint_idx] = vals[msg_idx]
        out[f] = arr
    return out, present


def arrays_to_joint_state(
    joints: Sequence[str],
    stamp_ns: int | None = None,
    *,
    position: ArrayLike | None = None,
    velocity: ArrayLike | None = None,
    effort: ArrayLike | None = None,
    frame_id: str = "",
    msg: Any = None,
) -> Any:
    """Build (or refill ``msg``, to avoid allocation in a hot loop) a sensor_msgs/JointState.

    Each given array must have one value per joint; fields left ``None`` stay empty.
    Values are not checked for finiteness here: publishers own their data.
    """
    if msg is None:
        from sensor_msgs.msg import JointState

        msg = JointState()
    n = len(joints)
    msg.name = list(joints)
    for field, values in (("position", position), ("velocity", velocity), ("effort", effort)):
        if values is None:
            setattr(msg, field, [])
            continue
        arr = np.asarray(values, dtype=np.float64).ravel()
        if arr.shape[0] != n:
            raise ContractError(f"JointState.{field}: length {arr.shape[0]}, expected {n}")
        setattr(msg, field, arr.tolist())
    if stamp_ns is not None:
        t = ns_to_time(stamp_ns)
        msg.header.stamp.sec = t.sec
        msg.header.stamp.nanosec = t.nanosec
    msg.header.frame_id = frame_id
    return msg
