"""Unpacking sample messages into arrays ordered like the controller's joints (ROS-free).

:func:`tentacle_msgs_py.convert.joint_state_to_arrays` is the general tool; this is its 1 kHz
form for a fixed joint list: the name -> index plan of each distinct name list is computed (and
validated) once and cached, so a sample costs one array conversion and one finiteness check per
field.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from tentacle_msgs_py.errors import ContractError
from tentacle_msgs_py.names import JOINTS
from tentacle_msgs_py.validate import check_finite_array, check_joint_names


class SampleUnpacker:
    """Selects ``joints`` out of messages that name any subset of JOINTS, in any order."""

    MAX_PLANS = 16

    def __init__(self, joints: Sequence[str]) -> None:
        self.joints = check_joint_names(joints, JOINTS, what="joints")
        self._plans: dict[tuple[str, ...], tuple[NDArray[np.intp], NDArray[np.bool_]]] = {}

    def _plan(self, names: tuple[str, ...], what: str
              ) -> tuple[NDArray[np.intp], NDArray[np.bool_]]:
        plan = self._plans.get(names)
        if plan is None:
            check_joint_names(names, JOINTS, what=f"{what} names")  # unknown or repeated: refuse
            idx = np.array([names.index(j) if j in names else -1 for j in self.joints],
                           dtype=np.intp)
            plan = (idx, idx >= 0)
            if len(self._plans) >= self.MAX_PLANS:
                self._plans.clear()
            self._plans[names] = plan
        return plan

    def unpack(
        self, names: Sequence[str], fields: Sequence[Sequence[float]], *, what: str = "sample",
        field_names: Sequence[str] = (),
    ) -> tuple[list[NDArray[np.float64]], NDArray[np.bool_]]:
        """Arrays (one per field, ordered like ``joints``, NaN where absent) and the present mask.

        Raises :class:`ContractError` for an unknown or repeated name, a field whose length is
        not one value per name, or a NaN/inf anywhere in a field.
        """
        key = tuple(names)
        idx, present = self._plan(key, what)
        out = []
        for k, values in enumerate(fields):
            label = f"{what}.{field_names[k]}" if k < len(field_names) else f"{what}[{k}]"
            if len(values) != len(key):
                raise ContractError(
                    f"{label}: length {len(values)}, expected {len(key)} (one per name "
                    f"{list(key)})")
            arr = np.asarray(values, dtype=np.float64)
            if not np.isfinite(arr).all():
                check_finite_array(arr, what=label)  # raises, naming the values
            sel = arr[np.where(present, idx, 0)] if arr.size else np.zeros(len(idx))
            sel[~present] = np.nan
            out.append(sel)
        return out, present
