"""Actuator models (handarm_ros.core.actuators) against hand-computed values.

Every expected number below is worked out by hand from the datasheet figures
of config/handarm.yaml (written next to it as the arithmetic), never
recomputed through the model's own formulas:

* LFD-06 servo: stall torque 0.59 N m and no-load speed 6.54 rad/s at 6 V,
  rated 4.8 ... 7.4 V, deadband 0.0035 rad, position-loop gain 30 1/s;
* LA-12V-21mm linear actuator: 21 mm stroke, 15 mm/s no-load and 96 N stall
  at 12 V, rated 6 ... 12 V, deadband 0.1 mm, loop gain 50 1/s.
"""
import math

import numpy as np
import pytest

from handarm_ros.core import CONTROL_NAMES, load_model
from handarm_ros.core.actuators import LinearActuatorModel, ServoModel, Status, actuator_models

ABS = 1e-12  # the hand values are exact decimal arithmetic; only rounding separates them


@pytest.fixture(scope="module")
def servo(model):
    """arm_joint_1: LFD-06, range [-pi/2, pi/2]."""
    return ServoModel.from_spec(model.actuators[0])


@pytest.fixture(scope="module")
def linear(model):
    """finger_2_actuator: LA-12V-21mm, stroke [0, 0.021] m."""
    return LinearActuatorModel.from_spec(model.actuators[9])


# --------------------------------------------------------------------------- servo


def test_servo_limits_scale_with_voltage(servo):
    assert servo.limits() == pytest.approx((0.59, 6.54), abs=ABS)
    assert servo.limits(6.0) == pytest.approx((0.59, 6.54), abs=ABS)
    # 4.8 / 6 = 0.8: 0.8 x 0.59 = 0.472 N m, 0.8 x 6.54 = 5.232 rad/s
    assert servo.limits(4.8) == pytest.approx((0.472, 5.232), abs=ABS)
    # 7.4 / 6: 0.59 x 7.4 / 6 = 0.727666..., 6.54 x 7.4 / 6 = 8.066
    assert servo.limits(7.4) == pytest.approx((0.7276666666666667, 8.066), abs=ABS)


def test_servo_envelope(servo):
    # w = 3.27 rad/s is half the no-load speed: upper 0.59 x (1 - 0.5) = 0.295,
    # lower -0.59 x (1 + 0.5) = -0.885
    assert servo.envelope(3.27) == pytest.approx((-0.885, 0.295), abs=ABS)
    assert servo.envelope(0.0) == pytest.approx((-0.59, 0.59), abs=ABS)
    # at the no-load speed it can only brake: (-1.18, 0)
    assert servo.envelope(6.54) == pytest.approx((-1.18, 0.0), abs=ABS)
    # at 4.8 V and w = 2.616 (half of 5.232): (-0.708, 0.236)
    assert servo.envelope(2.616, 4.8) == pytest.approx((-0.708, 0.236), abs=ABS)


def test_servo_effort(servo):
    # saturated (error 1 rad: 30 x 1 / 6.54 = 4.6 > 1): full voltage,
    # ts (1 - w / w0) = 0.59 x (1 - 2 / 6.54) = 0.40957186544342505 at w = 2
    assert servo.effort(1.0, 0.0, 2.0) == pytest.approx(0.40957186544342505, abs=ABS)
    # saturated the other way, moving at w = -1: -0.59 x (1 - 1 / 6.54) ... with
    # u = -1: 0.59 x (-1 + 1 / 6.54) = -0.49978593272171254
    assert servo.effort(-1.0, 0.0, -1.0) == pytest.approx(-0.49978593272171254, abs=ABS)
    # proportional band (error 0.1 rad: u = 30 x 0.1 / 6.54 = 0.45872),
    # at rest: 0.59 x 0.45872 = 0.2706422018348624; at w = 0.5:
    # 0.59 x (3 - 0.5) / 6.54 = 0.22553516819571864
    assert servo.effort(0.1, 0.0, 0.0) == pytest.approx(0.2706422018348624, abs=ABS)
    assert servo.effort(0.1, 0.0, 0.5) == pytest.approx(0.22553516819571864, abs=ABS)
    # inside the deadband (error 0.002 < 0.0035): drive off, the motor brakes,
    # -ts w / w0 = -0.59 x 1 / 6.54 = -0.09021406727828746 at w = 1
    assert servo.effort(0.302, 0.3, 1.0) == pytest.approx(-0.09021406727828746, abs=ABS)
    assert servo.effort(0.3, 0.3, 0.0) == 0.0
    # command beyond the range is clamped to pi/2: from pi/2 - 0.001 the
    # error is inside the deadband, braking only
    assert servo.effort(3.0, math.pi / 2 - 0.001, 1.0) == pytest.approx(-0.09021406727828746, abs=ABS)


def test_servo_step_speed_limited(servo):
    # no load, error 1 rad: the loop asks 30 x 1 = 30 rad/s, the motor gives 6.54
    s = servo.step(0.0, 1.0, 0.0, 0.01)
    assert s.status is Status.SPEED_LIMITED
    assert s.velocity == pytest.approx(6.54, abs=ABS)
    assert s.position == pytest.approx(0.0654, abs=ABS)
    # a load helping the motion does not raise the speed beyond the no-load speed
    s = servo.step(0.0, 1.0, -0.3, 0.01)
    assert s.velocity == pytest.approx(6.54, abs=ABS)


def test_servo_step_torque_limited(servo):
    # 0.3 N m against the motion: 6.54 x (1 - 0.3 / 0.59) = 3.214576271186441 rad/s
    s = servo.step(0.0, 1.0, 0.3, 0.01)
    assert s.status is Status.TORQUE_LIMITED
    assert s.velocity == pytest.approx(3.214576271186441, abs=ABS)
    assert s.position == pytest.approx(0.03214576271186441, abs=ABS)
    # moving down (command below): the load must push in -: -0.3 N m
    s = servo.step(0.5, -0.5, -0.3, 0.01)
    assert s.status is Status.TORQUE_LIMITED
    assert s.velocity == pytest.approx(-3.214576271186441, abs=ABS)


def test_servo_step_stalled(servo):
    for load in (0.59, 0.8):
        s = servo.step(0.2, 1.0, load, 0.01)
        assert s.status is Status.STALLED
        assert s.position == 0.2 and s.velocity == 0.0
        assert s.effort == pytest.approx(0.59, abs=ABS)
    # at 4.8 V the stall torque is 0.472: 0.5 N m stalls it
    assert servo.step(0.2, 1.0, 0.5, 0.01, voltage=4.8).status is Status.STALLED
    assert servo.step(0.2, 1.0, 0.5, 0.01).status is Status.TORQUE_LIMITED


def test_servo_step_small_error_not_overshooting(servo):
    # error 0.01 rad: 30 x 0.01 = 0.3 rad/s asked, in the envelope: ok
    s = servo.step(0.0, 0.01, 0.0, 0.01)
    assert s.status is Status.OK
    assert s.velocity == pytest.approx(0.3, abs=ABS)
    # a long step: the speed is capped at error / dt, landing on the command
    s = servo.step(0.0, 0.01, 0.0, 1.0)
    assert s.position == pytest.approx(0.01, abs=ABS)
    # inside the deadband: no motion
    s = servo.step(0.3, 0.302, 0.1, 0.01)
    assert (s.position, s.velocity, s.status) == (0.3, 0.0, Status.OK)


def test_servo_command_beyond_range_is_clamped(servo):
    assert servo.target(2.0) == pytest.approx(math.pi / 2, abs=ABS)
    assert servo.target(-2.0) == pytest.approx(-math.pi / 2, abs=ABS)
    # from 1.5 towards pi/2 (error 0.0707963): 30 x 0.0707963 = 2.12389 rad/s
    s = servo.step(1.5, 2.0, 0.0, 0.01)
    assert s.status is Status.AT_STROKE_END
    assert s.position == pytest.approx(1.521238898038469, abs=1e-12)
    # at the end, within the deadband: stays, at stroke end
    s = servo.step(math.pi / 2 - 0.001, 2.0, 0.0, 0.01)
    assert s.status is Status.AT_STROKE_END and s.position == math.pi / 2 - 0.001
    assert servo.status_at(2.0, math.pi / 2 - 0.001, 0.0) is Status.AT_STROKE_END
    # arm_joint_2's range is [0, pi]
    s2 = ServoModel.from_spec(load_model().actuators[1])
    assert s2.target(-0.5) == 0.0 and s2.target(4.0) == pytest.approx(math.pi, abs=ABS)


def test_servo_statuses(servo):
    # saturated, at rest, delivering ts: stalled; moving slower than w0: torque-limited
    assert servo.status_at(1.0, 0.0, 0.0) is Status.STALLED
    assert servo.status_at(1.0, 0.0, 3.0) is Status.TORQUE_LIMITED
    assert servo.status_at(1.0, 0.0, 6.54) is Status.SPEED_LIMITED
    # proportional band (error 0.1 < 6.54 / 30 = 0.218 rad): ok
    assert servo.status_at(0.1, 0.0, 0.0) is Status.OK


def test_servo_voltage_validation(servo):
    with pytest.raises(ValueError, match=r"8.0 V is outside its rated range 4.8...7.4 V"):
        servo.limits(8.0)
    with pytest.raises(ValueError, match="outside its rated range"):
        servo.step(0.0, 1.0, 0.0, 0.01, voltage=7.5)
    with pytest.raises(ValueError, match="outside its rated range"):
        servo.effort(1.0, 0.0, 0.0, 12.0)
    with pytest.raises(ValueError, match="outside its rated range"):
        servo.limits(-1.0)
    with pytest.raises(ValueError, match=r"3.0 V is outside its rated range"):  # below the rated supply
        servo.limits(3.0)
    with pytest.raises(ValueError, match="supply voltage must be a number"):
        servo.limits(float("nan"))


def test_servo_input_validation(servo, model):
    with pytest.raises(ValueError, match="dt must be positive"):
        servo.step(0.0, 1.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="command must be finite"):
        servo.step(0.0, float("inf"), 0.0, 0.01)
    with pytest.raises(ValueError, match="finite"):
        servo.step(float("nan"), 1.0, 0.0, 0.01)
    with pytest.raises(ValueError, match="not a servo"):
        ServoModel.from_spec(model.actuators[8])


# --------------------------------------------------------------------------- linear actuator


def test_linear_limits_and_speed_at_load(linear):
    assert linear.limits() == pytest.approx((96.0, 0.015), abs=ABS)
    assert linear.limits(12.0) == pytest.approx((96.0, 0.015), abs=ABS)
    assert linear.limits(6.0) == pytest.approx((48.0, 0.0075), abs=ABS)
    # 48 N is half the stall force: 0.015 x (1 - 48 / 96) = 0.0075 m/s
    assert linear.speed_at_load(48.0, +1) == pytest.approx(0.0075, abs=ABS)
    # retracting against -48 N (the rod must pull): -0.0075
    assert linear.speed_at_load(-48.0, -1) == pytest.approx(-0.0075, abs=ABS)
    # a load along the motion: no-load speed
    assert linear.speed_at_load(48.0, -1) == pytest.approx(-0.015, abs=ABS)
    assert linear.speed_at_load(-10.0, +1) == pytest.approx(0.015, abs=ABS)
    # at and beyond stall: 0
    assert linear.speed_at_load(96.0, +1) == 0.0
    assert linear.speed_at_load(120.0, +1) == 0.0
    # 30 N at 12 V: 0.015 x (1 - 30 / 96) = 0.0103125
    assert linear.speed_at_load(30.0, +1) == pytest.approx(0.0103125, abs=ABS)


def test_linear_voltage_scaling_of_speed(linear):
    # at 6 V: 0.0075 m/s no-load, stall 48 N; 24 N: 0.0075 x (1 - 24 / 48) = 0.00375
    assert linear.speed_at_load(0.0, +1, 6.0) == pytest.approx(0.0075, abs=ABS)
    assert linear.speed_at_load(24.0, +1, 6.0) == pytest.approx(0.00375, abs=ABS)
    assert linear.speed_at_load(48.0, +1, 6.0) == 0.0
    # drive 0.1 s at 6 V, no load: 0.01 + 0.00075 = 0.01075 m
    s = linear.drive(0.01, +1, 0.0, 0.1, voltage=6.0)
    assert s.position == pytest.approx(0.01075, abs=ABS) and s.velocity == pytest.approx(0.0075, abs=ABS)
    # at 9 V: 0.01125 m/s
    assert linear.drive(0.01, +1, 0.0, 0.1, voltage=9.0).velocity == pytest.approx(0.01125, abs=ABS)
    with pytest.raises(ValueError, match=r"13.0 V is outside its rated range 6.0...12.0 V"):
        linear.limits(13.0)
    with pytest.raises(ValueError, match="outside its rated range"):
        linear.drive(0.01, +1, 0.0, 0.1, voltage=24.0)


def test_linear_drive_at_the_ends(linear):
    # at full extension, powered to extend: power cut, the rod stays ...
    s = linear.drive(0.021, +1, 0.0, 0.01)
    assert (s.position, s.velocity, s.status) == (0.021, 0.0, Status.AT_STROKE_END)
    # ... and stays on the next step with the same polarity
    s = linear.drive(s.position, +1, 0.0, 0.01)
    assert (s.position, s.velocity, s.status) == (0.021, 0.0, Status.AT_STROKE_END)
    # reversed: it moves, 0.021 - 0.015 x 0.01 = 0.02085
    s = linear.drive(s.position, -1, 0.0, 0.01)
    assert s.status is Status.OK
    assert s.position == pytest.approx(0.02085, abs=ABS) and s.velocity == pytest.approx(-0.015, abs=ABS)
    # the same at the retracted end
    s = linear.drive(0.0, -1, 0.0, 0.01)
    assert (s.position, s.velocity, s.status) == (0.0, 0.0, Status.AT_STROKE_END)
    s = linear.drive(0.0, +1, 0.0, 0.01)
    assert s.position == pytest.approx(0.00015, abs=ABS) and s.status is Status.OK
    # running into the end within a step: stops at 0.021, mean speed
    # (0.021 - 0.0209) / 0.01 = 0.01 m/s
    s = linear.drive(0.0209, +1, 0.0, 0.01)
    assert s.position == 0.021 and s.status is Status.AT_STROKE_END
    assert s.velocity == pytest.approx(0.01, abs=1e-12)
    # unpowered, the lead screw holds whatever the load
    s = linear.drive(0.01, 0, 500.0, 0.01)
    assert (s.position, s.velocity, s.status) == (0.01, 0.0, Status.OK)


def test_linear_step_never_overshoots(linear):
    # one long step: 0.015 x 0.1 = 1.5 mm would pass the command 0.5 mm away
    s = linear.step(0.010, 0.0105, 0.0, 0.1)
    assert s.position == 0.0105 and s.velocity == pytest.approx(0.005, abs=ABS)
    s = linear.step(0.010, 0.0095, 0.0, 0.1)
    assert s.position == 0.0095
    # a sequence of steps approaches the command monotonically and stays
    for start, cmd, load in ((0.002, 0.0123, 20.0), (0.018, 0.0041, -20.0), (0.005, 0.021, 50.0)):
        p = start
        d = np.sign(cmd - start)
        for _ in range(400):  # 4 s: enough for 16 mm at 15 x (1 - 50 / 96) = 7.2 mm/s
            s = linear.step(p, cmd, load, 0.01)
            assert (s.position - cmd) * d <= 1e-15
            assert (s.position - p) * d >= 0.0
            p = s.position
        assert abs(p - cmd) <= 1e-4  # within the deadband
    # command beyond the stroke: clamped, ends at the stroke end
    s = linear.step(0.0205, 0.03, 0.0, 0.1)
    assert s.position == 0.021 and s.status is Status.AT_STROKE_END


def test_linear_stalled(linear):
    for load in (96.0, 150.0):
        s = linear.step(0.01, 0.02, load, 0.01)
        assert s.status is Status.STALLED
        assert s.position == 0.01 and s.velocity == 0.0 and s.effort == pytest.approx(96.0, abs=ABS)
    # retracting against a pull of 96 N: stalled too, effort -96
    s = linear.step(0.01, 0.0, -96.0, 0.01)
    assert s.status is Status.STALLED and s.effort == pytest.approx(-96.0, abs=ABS)
    # 95 N: torque-limited creep, 0.015 x (1 - 95 / 96) = 0.00015625 m/s
    s = linear.step(0.01, 0.02, 95.0, 0.01)
    assert s.status is Status.TORQUE_LIMITED
    assert s.velocity == pytest.approx(0.00015625, abs=ABS)


def test_linear_effort(linear):
    # saturated (error 10 mm >> 0.3 mm), at rest: stall force 96 N; at half speed 48 N
    assert linear.effort(0.02, 0.01, 0.0) == pytest.approx(96.0, abs=1e-9)
    assert linear.effort(0.02, 0.01, 0.0075) == pytest.approx(48.0, abs=1e-9)
    assert linear.effort(0.0, 0.01, 0.0) == pytest.approx(-96.0, abs=1e-9)
    # proportional (error 0.2 mm: duty 50 x 0.0002 / 0.015 = 2/3): 64 N at rest
    assert linear.effort(0.0102, 0.01, 0.0) == pytest.approx(64.0, abs=1e-9)
    # inside the deadband (0.05 mm): drive off, the motor brakes,
    # -96 x 0.005 / 0.015 = -32 N
    assert linear.effort(0.01005, 0.01, 0.005) == pytest.approx(-32.0, abs=1e-9)
    # at 6 V, saturated, at rest: 48 N
    assert linear.effort(0.02, 0.01, 0.0, 6.0) == pytest.approx(48.0, abs=1e-9)


def test_linear_effort_at_the_ends_brakes_only(linear):
    # at full extension commanded further: no drive, braking only,
    # -96 x 0.005 / 0.015 = -32 N moving out at 5 mm/s, 0 at rest
    assert linear.effort(0.03, 0.021, 0.005) == pytest.approx(-32.0, abs=1e-9)
    assert linear.effort(0.03, 0.021, 0.0) == 0.0
    assert linear.status_at(0.03, 0.021, 0.0) is Status.AT_STROKE_END
    # fully retracted commanded below 0: +96 x 0.003 / 0.015 = 19.2 N moving in at 3 mm/s
    assert linear.effort(-0.01, 0.0, -0.003) == pytest.approx(19.2, abs=1e-9)
    assert linear.effort(-0.01, 0.0, 0.0) == 0.0
    assert linear.status_at(-0.01, 0.0, 0.0) is Status.AT_STROKE_END


def test_linear_input_validation(linear, model):
    with pytest.raises(ValueError, match="polarity must be -1, 0 or \\+1"):
        linear.drive(0.01, 2, 0.0, 0.01)
    with pytest.raises(ValueError, match="dt must be positive"):
        linear.drive(0.01, 1, 0.0, -0.01)
    with pytest.raises(ValueError, match="finite"):
        linear.drive(0.01, 1, float("nan"), 0.01)
    with pytest.raises(ValueError, match="command must be finite"):
        linear.step(0.01, float("nan"), 0.0, 0.01)
    with pytest.raises(ValueError, match="not a linear actuator"):
        LinearActuatorModel.from_spec(model.actuators[0])


# --------------------------------------------------------------------------- the set


def test_actuator_models_from_config(model):
    acts = actuator_models(model)
    assert len(acts) == 13
    assert all(type(a) is ServoModel for a in acts[:8])
    assert all(type(a) is LinearActuatorModel for a in acts[8:])
    assert tuple(a.name for a in acts) == CONTROL_NAMES
    ranges = {"arm_joint_2": (0.0, math.pi), "thumb_rotation_joint": (-math.pi / 4, 5 * math.pi / 36)}
    for a in acts[:8]:
        lo, hi = ranges.get(a.name, (-math.pi / 2, math.pi / 2))
        assert (a.lower, a.upper) == pytest.approx((lo, hi), abs=1e-15)
        assert a.stall_torque == 0.59 and a.no_load_speed == 6.54
        assert a.nominal_voltage == 6.0 and a.voltage_range == (4.8, 7.4)
        assert a.deadband == 0.0035 and a.gain == 30.0
    for a in acts[8:]:
        assert a.stroke == 0.021 and a.nominal_speed == 0.015
        assert a.nominal_force == 64.0 and a.stall_force == 96.0
        assert a.nominal_voltage == 12.0 and a.voltage_range == (6.0, 12.0)
        assert a.deadband == 1e-4 and a.gain == 50.0


def test_controller_settings_come_from_the_model_file():
    import copy

    import yaml

    from handarm_ros.core.loader import build_model
    from handarm_ros.core.model import default_model_path

    raw = yaml.safe_load(default_model_path().read_text())
    acts = actuator_models(build_model(raw))
    # the values written in config/handarm.yaml
    assert [a.gain for a in acts] == [30.0] * 8 + [50.0] * 5
    assert [a.deadband for a in acts] == [0.0035] * 8 + [1.0e-4] * 5
    cfg = copy.deepcopy(raw)
    cfg["actuators"]["servo_models"]["LFD-06"]["loop_gain"] = 12.5
    cfg["actuators"]["linear_models"]["LA-12V-21mm"]["deadband"] = 2e-4
    acts = actuator_models(build_model(cfg))
    assert acts[0].gain == 12.5 and acts[9].deadband == 2e-4
    # a servo at 0.1 rad of error now asks 12.5 * 0.1 rad/s, inside its 6.54 rad/s limit
    step = acts[0].step(0.0, 0.1, 0.0, 0.001)
    assert step.velocity == pytest.approx(1.25, rel=1e-12) and step.status is Status.OK
