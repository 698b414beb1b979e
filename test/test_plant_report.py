"""What hardware_sim reports of its plant, without rclpy: severities and texts per actuator, the plant's
line, the real-time margin."""
from __future__ import annotations

import math

import numpy as np
import pytest

from handarm_ros.core import load_model
from handarm_ros.core.drive import STATUS_NAMES
from handarm_ros.core.plant import FAULTED, Plant
from handarm_ros.core.plant_report import ERROR, OK, WARN, actuator_reports, plant_summary, real_time_margin


def test_every_status_word_has_a_severity():
    got = actuator_reports(list(STATUS_NAMES), [""] * len(STATUS_NAMES), active=True)
    assert got == [(OK, "ok"), (WARN, "speed-limited"), (WARN, "torque-limited"), (WARN, "at stroke end"),
                   (ERROR, "stalled")]


def test_a_fault_names_its_reason_and_unpowered_warns_only_while_inactive():
    words, reasons = [FAULTED, FAULTED, "ok"], ["unpowered", "sensor frozen", ""]
    assert actuator_reports(words, reasons, active=False) == [
        (WARN, "faulted: unpowered"), (ERROR, "faulted: sensor frozen"), (OK, "ok")]
    assert actuator_reports(words, reasons, active=True)[0] == (ERROR, "faulted: unpowered")
    with pytest.raises(ValueError, match="3 status words but 2 fault reasons"):
        actuator_reports(words, reasons[:2], active=True)


def test_a_real_plant_unpowered_then_stalled():
    plant = Plant(load_model(), dynamics="kinematic", powered=False)
    n = plant.q.size
    assert actuator_reports(plant.statuses(), plant.fault_reasons(), active=False) == [
        (WARN, "faulted: unpowered")] * n
    plant.set_power(True)
    stalled = np.zeros(n, dtype=bool)
    stalled[2] = True
    plant.set_stalled(stalled)
    got = actuator_reports(plant.statuses(), plant.fault_reasons(), active=True)
    assert got[2][0] == ERROR and got[2][1].startswith("faulted: ")
    assert [g for k, g in enumerate(got) if k != 2] == [(OK, "ok")] * (n - 1)


def test_plant_summary_takes_the_worst_and_says_each_cause():
    assert plant_summary("active", "coupled", 0.4, 0) == (OK, "active, coupled")
    assert plant_summary("active", "coupled", math.nan, 0) == (OK, "active, coupled")  # not measured yet
    assert plant_summary("inactive", "coupled", 0.4, 0) == (WARN, "inactive: actuators unpowered")
    assert plant_summary("active", "kinematic", -0.25, 0) == (
        WARN, "active, kinematic; behind real time (margin -0.25)")
    assert plant_summary("active", "coupled", -0.25, 2, "not finite") == (
        ERROR, "active, coupled; behind real time (margin -0.25); 2 step(s) refused: not finite")


def test_real_time_margin():
    dt = 1e-3
    # a step costing its whole wall budget dt / rate_factor leaves nothing; half of it leaves half
    assert real_time_margin(dt / 2.0, 2.0, dt) == pytest.approx(0.0, abs=1e-15)
    assert real_time_margin(dt / 4.0, 2.0, dt) == pytest.approx(0.5, abs=1e-15)
    assert real_time_margin(3e-3, 1.0, dt) == pytest.approx(-2.0, abs=1e-12)
    assert real_time_margin(0.0, 10.0, dt) == 1.0
    with pytest.raises(ValueError, match="dt must be > 0 s"):
        real_time_margin(1e-4, 1.0, 0.0)
