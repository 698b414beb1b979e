"""hardware_sim's actuator-naming parameters and initial positions, checked without rclpy."""
from __future__ import annotations

import math

import numpy as np
import pytest

from handarm_ros.core.model import CONTROL_NAMES
from handarm_ros.core.plant_params import initial_positions_error, names_mask, names_of


@pytest.mark.parametrize("value", [None, [], ()])
def test_unset_or_empty_names_none(value):
    assert names_of(value) == []
    assert not names_mask(value).any() and names_mask(value).shape == (13,)


def test_a_list_or_a_comma_separated_string_of_names():
    assert names_of(["arm_joint_3", "finger_2_actuator"]) == ["arm_joint_3", "finger_2_actuator"]
    assert names_of(" arm_joint_3 ,finger_2_actuator,") == ["arm_joint_3", "finger_2_actuator"]
    m = names_mask("finger_2_actuator, arm_joint_3")
    assert np.flatnonzero(m).tolist() == sorted([CONTROL_NAMES.index("arm_joint_3"),
                                                 CONTROL_NAMES.index("finger_2_actuator")])


@pytest.mark.parametrize("value, message", [
    (["arm_joint_9"], "unknown actuator 'arm_joint_9' \\(one of arm_joint_1, "),
    ("arm_joint_1,arm_joint_1", "actuator 'arm_joint_1' named twice"),
    ([1, 2], "must be a list of actuator names, got \\[1, 2\\]"),
    (3.0, "must be a list of actuator names, got 3.0"),
])
def test_bad_names_are_refused_in_one_line(value, message):
    with pytest.raises(ValueError, match=message) as err:
        names_of(value)
    assert "\n" not in str(err.value)
    with pytest.raises(ValueError, match=message):
        names_mask(value)


def test_initial_positions_thirteen_finite_numbers():
    assert initial_positions_error([0.0] * 13) is None
    for bad in (None, [0.0] * 12, [0.0] * 14, [0.0] * 12 + [math.nan], [0.0] * 12 + [math.inf]):
        why = initial_positions_error(bad)
        assert why is not None and why.startswith("initial_positions must be 13 finite numbers (arm_joint_1, ")
