import math

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from sensor_msgs.msg import JointState

from tentacle_msgs_py import JOINTS, ContractError
from tentacle_msgs_py.convert import (
    arrays_to_joint_state,
    joint_state_to_arrays,
    ns_to_time,
    time_to_ns,
)


def test_time_round_trip():
    for ns in (0, 1, 999_999_999, 1_000_000_000, 1_700_000_000_123_456_789):
        assert time_to_ns(ns_to_time(ns)) == ns
    t = ns_to_time(2_500_000_001)
    assert (t.sec, t.nanosec) == (2, 500_000_001)
    assert time_to_ns(Time(sec=3, nanosec=7)) == 3_000_000_007


def test_negative_time_rejected():
    with pytest.raises(ContractError, match="-5 ns"):
        ns_to_time(-5)


def test_round_trip_all_joints():
    msg = arrays_to_joint_state(JOINTS, 123, position=[1, 2, 3, 4], effort=[5, 6, 7, 8])
    assert time_to_ns(msg.header.stamp) == 123
    assert list(msg.velocity) == []
    arrays, present = joint_state_to_arrays(msg, JOINTS, ("position", "effort"))
    np.testing.assert_array_equal(arrays["position"], [1, 2, 3, 4])
    np.testing.assert_array_equal(arrays["effort"], [5, 6, 7, 8])
    assert present.all()


def test_subset_in_any_order_lands_by_name():
    msg = JointState(name=["tip_z", "mid_y"], position=[0.4, 0.1])
    arrays, present = joint_state_to_arrays(msg, JOINTS, ("position",))
    assert present.tolist() == [True, False, False, True]
    assert arrays["position"][0] == 0.1 and arrays["position"][3] == 0.4
    assert math.isnan(arrays["position"][1])


def test_require_all():
    msg = JointState(name=["tip_y"], position=[0.1])
    with pytest.raises(ContractError, match="missing joint"):
        joint_state_to_arrays(msg, JOINTS, ("position",), require_all=True)


def test_node_joint_list_restricts_names():
    msg = JointState(name=["mid_y"], position=[0.1])
    with pytest.raises(ContractError, match="unknown joint 'mid_y'"):
        joint_state_to_arrays(msg, ("tip_y",), ("position",))


def test_bad_messages():
    with pytest.raises(ContractError, match="'wrist'"):
        joint_state_to_arrays(JointState(name=["wrist"], effort=[0.0]), JOINTS, ("effort",))
    with pytest.raises(ContractError, match="appears twice"):
        joint_state_to_arrays(
            JointState(name=["tip_y", "tip_y"], effort=[0.0, 1.0]), JOINTS, ("effort",)
        )
    with pytest.raises(ContractError, match="length 1, expected 2"):
        joint_state_to_arrays(
            JointState(name=["tip_y", "tip_z"], effort=[0.0]), JOINTS, ("effort",)
        )
    with pytest.raises(ContractError, match="nan"):
        joint_state_to_arrays(JointState(name=["tip_y"], effort=[math.nan]), JOINTS, ("effort",))
    with pytest.raises(ContractError, match="inf"):
        joint_state_to_arrays(JointState(name=["tip_y"], effort=[math.inf]), JOINTS, ("effort",))


def test_build_wrong_length():
    with pytest.raises(ContractError, match="length 3, expected 4"):
        arrays_to_joint_state(JOINTS, 0, position=[1, 2, 3])


def test_refill_existing_message():
    msg = arrays_to_joint_state(["tip_y"], 5, effort=[1.0])
    again = arrays_to_joint_state(["tip_y"], 6, effort=[2.0], msg=msg)
    assert again is msg and list(msg.effort) == [2.0] and msg.header.stamp.nanosec == 6
