import math

import numpy as np
import pytest

from tentacle_msgs_py import JOINTS, ContractError
from tentacle_msgs_py.validate import (
    check_finite,
    check_finite_array,
    check_joint_names,
    check_length,
    check_non_negative,
    check_positive,
    check_range,
)


def test_joint_names_ok_and_subset():
    assert check_joint_names(["tip_y"]) == ("tip_y",)
    assert check_joint_names(JOINTS) == JOINTS


def test_unknown_joint_named_in_error():
    with pytest.raises(ContractError, match="'elbow'"):
        check_joint_names(["tip_y", "elbow"])


def test_duplicate_joint_named_in_error():
    with pytest.raises(ContractError, match="'tip_y' appears twice"):
        check_joint_names(["tip_y", "tip_y"])


def test_non_string_joint():
    with pytest.raises(ContractError, match="not a string"):
        check_joint_names([3])


def test_length():
    check_length([1, 2], 2)
    with pytest.raises(ContractError, match="length 3, expected 2"):
        check_length([1, 2, 3], 2)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_scalar(bad):
    with pytest.raises(ContractError, match="not finite"):
        check_finite(bad, what="kp")


def test_non_finite_array_names_value():
    with pytest.raises(ContractError, match=r"\[nan\]"):
        check_finite_array([1.0, math.nan])
    np.testing.assert_array_equal(check_finite_array([1, 2]), [1.0, 2.0])


def test_not_a_number():
    with pytest.raises(ContractError, match="not a number"):
        check_finite("abc")
    with pytest.raises(ContractError, match="not numeric"):
        check_finite_array(["x"])


def test_ranges():
    assert check_positive(1.0) == 1.0
    with pytest.raises(ContractError, match="must be > 0"):
        check_positive(0.0)
    assert check_non_negative(0.0) == 0.0
    with pytest.raises(ContractError, match=r"-0.5 must be >= 0"):
        check_non_negative(-0.5, what="kd")
    with pytest.raises(ContractError, match=r"outside \[0, 1\]"):
        check_range(2.0, 0, 1)


def test_contract_error_is_value_error():
    assert issubclass(ContractError, ValueError)
