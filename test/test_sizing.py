"""Actuator sizing (handarm_ros.sizing) on synthetic signals with hand-computed answers.

The default model's ratings (config/handarm.yaml): servos LFD-06, stall
torque 0.59 N m, no-load speed 6.54 rad/s; linear actuators LA-12V-21mm,
nominal force 64 N, stall force 96 N, nominal speed 0.015 m/s. The tests read
them from the model and check that they are these, so the hand-computed
numbers below stay meaningful.
"""
import math

import numpy as np
import pytest

from handarm_ros.core.loader import load_model
from handarm_ros.core.model import CONTROL_NAMES
from handarm_ros.sizing import EXCEEDS, OK, format_report, intervals, size_actuators

STALL, W0 = 0.59, 6.54
NOMINAL, STALL_F, V0 = 64.0, 96.0, 0.015
T = np.round(np.linspace(0.0, 1.0, 11), 12)  # 0.0, 0.1, ..., 1.0 s
K = {name: i for i, name in enumerate(CONTROL_NAMES)}


@pytest.fixture(scope="module")
def model():
    m = load_model()
    by = {a.name: a.params for a in m.actuators}
    assert by["arm_joint_2"]["stall_torque"] == STALL and by["arm_joint_2"]["no_load_speed"] == W0
    assert by["finger_3_actuator"]["nominal_force"] == NOMINAL
    assert by["finger_3_actuator"]["stall_force"] == STALL_F and by["finger_3_actuator"]["nominal_speed"] == V0
    return m


def synthetic():
    """Efforts and rates with known peaks and exceedances (see each test)."""
    eff = np.zeros((T.size, 13))
    rates = np.zeros((T.size, 13))
    # arm_joint_2: a triangle to -1.0 N m at t = 0.5; above 0.59 N m at t = 0.3 ... 0.7
    eff[:, K["arm_joint_2"]] = [0.0, 0.2, 0.4, 0.6, 0.8, -1.0, 0.8, 0.6, 0.4, 0.2, 0.0]
    # arm_joint_1: half the stall torque at half the no-load speed sits exactly
    # on the torque-speed line (ratio 1: not above it)
    eff[:, K["arm_joint_1"]] = STALL / 2
    rates[:, K["arm_joint_1"]] = W0 / 2
    # arm_joint_3: 0.2 N m throughout, 4.905 rad/s (75 % of no-load) at t = 0.6:
    # the line leaves 0.59 * 0.25 = 0.1475 N m there, 0.2 / 0.1475 = 1.3559...
    eff[:, K["arm_joint_3"]] = 0.2
    rates[6, K["arm_joint_3"]] = 0.75 * W0
    # arm_joint_5: 7 rad/s, beyond the no-load speed, at t = 0.9, no torque
    rates[9, K["arm_joint_5"]] = 7.0
    # finger_3_actuator: 70 N at t = 0, 0.1 and 65 N at t = 0.4 (above 64 N);
    # exactly 64 N at t = 1.0 is at the rating, not above
    eff[:, K["finger_3_actuator"]] = [70.0, -70.0, 0.0, 0.0, 65.0, 0.0, 0.0, 0.0, 0.0, 0.0, 64.0]
    # finger_2_actuator: at the nominal speed throughout (the thesis' 15 mm/s)
    rates[:, K["finger_2_actuator"]] = V0
    eff[:, K["finger_2_actuator"]] = 0.3
    # finger_4_actuator: 20 mm/s at t = 0.2 ... 0.3
    rates[2:4, K["finger_4_actuator"]] = 0.020
    return eff, rates


def by_name(reports):
    return {r.name: r for r in reports}


# --------------------------------------------------------------------------- intervals


@pytest.mark.parametrize("mask, expected", [
    ([0, 0, 0, 0], ()),
    ([1, 1, 1, 1], ((0.0, 3.0),)),
    ([1, 0, 0, 0], ((0.0, 0.0),)),
    ([0, 0, 0, 1], ((3.0, 3.0),)),
    ([1, 1, 0, 1], ((0.0, 1.0), (3.0, 3.0))),
    ([0, 1, 1, 0], ((1.0, 2.0),)),
])
def test_intervals_merge_consecutive_samples(mask, expected):
    assert intervals([0.0, 1.0, 2.0, 3.0], np.array(mask, bool)) == expected


# --------------------------------------------------------------------------- efforts


def test_peak_ratio_and_exceedance_interval(model):
    eff, _ = synthetic()
    r = by_name(size_actuators(model, T, eff))["arm_joint_2"]
    assert (r.kind, r.model, r.unit) == ("servo", "LFD-06", "N m")
    assert r.peak == 1.0 and r.effort_at_peak == -1.0 and r.t_peak == 0.5
    assert r.rating == STALL
    assert r.ratio == pytest.approx(1.0 / 0.59, rel=1e-15)
    assert r.intervals == ((0.3, 0.7),)
    assert r.status == EXCEEDS and r.exceeds and r.limited_by == "effort"
    # no rates: no speed or envelope checks
    assert r.peak_speed is None and r.speed_ratio is None and r.envelope_ratio is None
    assert r.speed_intervals == () and r.envelope_intervals == ()


def test_linear_actuator_against_nominal_and_stall(model):
    eff, _ = synthetic()
    r = by_name(size_actuators(model, T, eff))["finger_3_actuator"]
    assert (r.kind, r.unit) == ("linear", "N")
    assert r.peak == 70.0 and r.t_peak == 0.0 and r.effort_at_peak == 70.0  # first of the two peaks
    assert r.rating == NOMINAL and r.stall_force == STALL_F
    assert r.ratio == pytest.approx(70.0 / 64.0) and r.stall_ratio == pytest.approx(70.0 / 96.0)
    # two runs; 64 N at t = 1.0 equals the rating and is not an exceedance
    assert r.intervals == ((0.0, 0.1), (0.4, 0.4))
    assert r.status == EXCEEDS


def test_quiet_actuators_are_ok(model):
    eff, rates = synthetic()
    reports = by_name(size_actuators(model, T, eff, rates))
    r = reports["finger_5_actuator"]
    assert r.peak == 0.0 and r.ratio == 0.0 and r.intervals == () and r.status == OK
    assert reports["thumb_rotation_joint"].envelope_ratio == 0.0
    assert [x.name for x in size_actuators(model, T, eff)] == list(CONTROL_NAMES)


# --------------------------------------------------------------------------- speed and torque-speed line


def test_exactly_on_the_torque_speed_line_is_ok(model):
    eff, rates = synthetic()
    r = by_name(size_actuators(model, T, eff, rates))["arm_joint_1"]
    assert r.ratio == pytest.approx(0.5) and r.speed_ratio == pytest.approx(0.5)
    assert r.envelope_ratio == pytest.approx(1.0, rel=1e-12)
    assert r.envelope_intervals == () and r.status == OK


def test_torque_speed_line_exceeded_at_speed(model):
    eff, rates = synthetic()
    r = by_name(size_actuators(model, T, eff, rates))["arm_joint_3"]
    assert r.ratio == pytest.approx(0.2 / 0.59) and r.intervals == ()  # torque alone is fine
    assert r.peak_speed == pytest.approx(4.905) and r.t_peak_speed == 0.6
    assert r.speed_ratio == pytest.approx(0.75) and r.speed_intervals == ()
    assert r.envelope_ratio == pytest.approx(0.2 / (0.59 * 0.25), rel=1e-12)  # 1.3559...
    assert r.t_envelope == 0.6 and r.envelope_intervals == ((0.6, 0.6),)
    assert r.status == EXCEEDS and r.limited_by == "torque-speed"
    assert r.worst_ratio == r.envelope_ratio


def test_beyond_no_load_speed(model):
    eff, rates = synthetic()
    r = by_name(size_actuators(model, T, eff, rates))["arm_joint_5"]
    assert r.speed_ratio == pytest.approx(7.0 / 6.54) and r.speed_intervals == ((0.9, 0.9),)
    assert math.isinf(r.envelope_ratio) and r.envelope_intervals == ((0.9, 0.9),)
    assert r.status == EXCEEDS


def test_linear_speed(model):
    eff, rates = synthetic()
    reports = by_name(size_actuators(model, T, eff, rates))
    at_rating = reports["finger_2_actuator"]  # 15 mm/s of 15 mm/s: at, not above
    assert at_rating.speed_ratio == pytest.approx(1.0) and at_rating.speed_intervals == ()
    assert at_rating.status == OK and at_rating.envelope_ratio is None
    fast = reports["finger_4_actuator"]
    assert fast.speed_unit == "m/s" and fast.peak_speed == 0.020 and fast.t_peak_speed == 0.2
    assert fast.speed_ratio == pytest.approx(0.02 / 0.015)
    assert fast.speed_intervals == ((0.2, 0.3),) and fast.status == EXCEEDS and fast.limited_by == "speed"


def test_refusals(model):
    eff, rates = synthetic()
    with pytest.raises(ValueError, match="shape"):
        size_actuators(model, T, eff[:, :12])
    with pytest.raises(ValueError, match="shape"):
        size_actuators(model, T[:-1], eff)
    with pytest.raises(ValueError, match="rates"):
        size_actuators(model, T, eff, rates[:3])
    bad = eff.copy()
    bad[3, 0] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        size_actuators(model, T, bad)


# --------------------------------------------------------------------------- the table


def test_format_report(model):
    eff, rates = synthetic()
    text = format_report(size_actuators(model, T, eff, rates))
    lines = text.splitlines()
    for name in CONTROL_NAMES:
        assert sum(ln.startswith(name + " ") for ln in lines) == 1, name
    row = next(ln for ln in lines if ln.startswith("arm_joint_2 "))
    assert "169%" in row and "exceeds rating" in row  # 1 / 0.59
    assert next(ln for ln in lines if ln.startswith("finger_5_actuator ")).endswith("  ok")
    # fixed width: the status column starts at the same place in every row of a table
    servo_rows = [ln for ln in lines if ln.startswith(("arm_joint_", "thumb_rotation_joint "))]
    assert len(servo_rows) == 8
    assert len({ln.rfind("exceeds rating") if "exceeds" in ln else ln.rfind("ok") for ln in servo_rows}) == 1
    assert len({len(ln) for ln in servo_rows if "exceeds" in ln}) == 1
    assert "5 of 13 actuators exceed their rating:" in text
    assert "  arm_joint_2: |effort| > 0.59 N m at 0.300-0.700 s" in text
    assert "  finger_3_actuator: |effort| > 64 N at 0.000-0.100, 0.400 s" in text
    assert "  arm_joint_3: beyond the torque-speed line at 0.600 s" in text
    assert "  finger_4_actuator: |speed| > 0.015 m/s at 0.200-0.300 s" in text
    assert "136%" in next(ln for ln in lines if ln.startswith("arm_joint_3 "))  # 1.3559
    assert "inf" in next(ln for ln in lines if ln.startswith("arm_joint_5 "))
    assert "arm_joint_1:" not in text  # on the line, not beyond


def test_format_report_without_rates_and_all_ok(model):
    text = format_report(size_actuators(model, T, np.full((T.size, 13), 0.1)))
    assert "0 of 13 actuators exceed their rating." in text
    assert "exceeds rating" not in text
    assert "17%" in next(ln for ln in text.splitlines() if ln.startswith("arm_joint_1 "))  # 0.1 / 0.59
