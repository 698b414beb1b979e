"""core.rating: the ratings come from the model file, the ratios are their closed forms, and the sizing
report, the inverse-dynamics node's per-sample check (stream.ActuatorLoad) and bringup's peak load use
the same ratings and give the figures of the README's sizing table over the thesis scenario."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from handarm_ros.core import load_motion
from handarm_ros.core.dynamics import inverse_dynamics
from handarm_ros.core.model import CONTROL_NAMES
from handarm_ros.core.rating import (
    LIMIT,
    RATIO_TOL,
    above,
    envelope_ratio,
    load_ratio,
    rating_arrays,
    ratings,
    reachable_speed,
)
from handarm_ros.core.stream import ActuatorLoad
from handarm_ros.sizing import size_actuators

# Rounding of a handful of operations on numbers of order 1.
EXACT = 1e-14


@pytest.fixture(scope="module")
def scenario(model):
    """The thesis scenario as `handarm scenario` samples it (dt = 1 ms): t, efforts (N, 13), rates."""
    motion = load_motion()
    t = np.linspace(motion.t_start, motion.t_end, round((motion.t_end - motion.t_start) / 1e-3) + 1)
    q, qd, qdd = motion.evaluate(t)
    return t, inverse_dynamics(model, q, qd, qdd).efforts, qd


def test_ratings_are_the_model_files(model):
    rs = ratings(model)
    assert tuple(r.name for r in rs) == CONTROL_NAMES
    for r, spec in zip(rs, model.actuators, strict=True):
        p = spec.params
        if spec.kind == "servo":
            assert (r.effort, r.speed, r.stall, r.units) == (p["stall_torque"], p["no_load_speed"],
                                                             p["stall_torque"], ("N m", "rad/s"))
        else:
            assert (r.effort, r.speed, r.stall, r.units) == (p["nominal_force"], p["nominal_speed"],
                                                             p["stall_force"], ("N", "m/s"))
    # the LFD-06 datasheet and the linear actuators' (docs/actuators.md)
    assert (rs[1].effort, rs[1].speed) == (0.59, pytest.approx(6.54, abs=5e-3))
    assert (rs[9].effort, rs[9].stall, rs[9].speed) == (64.0, 96.0, 0.015)
    arrays = rating_arrays(rs)
    assert arrays.servo.tolist() == [True] * 8 + [False] * 5
    np.testing.assert_array_equal(arrays.effort, [r.effort for r in rs])


def test_a_model_without_an_actuator_or_of_unknown_kind_is_refused(model):
    with pytest.raises(ValueError, match=r"no actuator data for \['finger_5_actuator'\]"):
        renamed = dataclasses.replace(model.actuators[-1], name="finger_6_actuator")
        ratings(dataclasses.replace(model, actuators=(*model.actuators[:-1], renamed)))
    odd = dataclasses.replace(model.actuators[0], kind="hydraulic")
    with pytest.raises(ValueError, match="arm_joint_1: unknown actuator kind 'hydraulic'"):
        ratings(dataclasses.replace(model, actuators=(odd, *model.actuators[1:])))


def test_ratios_are_their_closed_forms():
    ts, w0 = 0.59, 6.54
    assert load_ratio(-0.295, ts) == pytest.approx(0.5, rel=EXACT)
    # half the no-load speed leaves half the stall torque: 0.3 ts needs 60 % of it, in either direction
    for e, w in ((0.3 * ts, 0.5 * w0), (-0.3 * ts, 0.5 * w0), (0.3 * ts, -0.5 * w0)):
        assert envelope_ratio(e, w, ts, w0) == pytest.approx(0.6, rel=EXACT)
    assert envelope_ratio(0.0, 0.0, ts, w0) == 0.0
    assert envelope_ratio(1e-6, w0, ts, w0) == math.inf  # nothing left at the no-load speed
    assert envelope_ratio(0.0, w0, ts, w0) == 1.0  # the envelope's corner: at the rating, not beyond
    assert envelope_ratio(0.0, 1.01 * w0, ts, w0) == math.inf
    assert reachable_speed(-0.25 * ts, ts, w0) == pytest.approx(0.75 * w0, rel=EXACT)
    np.testing.assert_array_equal(envelope_ratio([0.1, 0.2], [0.0, 0.0], ts, w0), [0.1 / ts, 0.2 / ts])


def test_the_tolerance_is_relative_and_tight():
    assert LIMIT == 1.0 + RATIO_TOL and RATIO_TOL == 1e-9
    assert not above(1.0) and not above(1.0 + 0.5e-9)
    assert above(1.0 + 2e-9) and above(math.inf)
    # a motion at exactly the rated 15 mm/s, however it was rounded, is at the rating
    assert not above(load_ratio(0.015 * (1 + 1e-12), 0.015))


def test_sizing_gives_the_readmes_table_from_these_ratios(model, scenario):
    """The figures `handarm scenario` prints (README, 'Sizing actuators') for arm_joint_1/2 and finger 1,
    recomputed here by hand from the ratings (numpy, without the compiled envelope rule)."""
    t, eff, qd = scenario
    reports = {r.name: r for r in size_actuators(model, t, eff, qd)}
    rs = ratings(model)
    for i, r in enumerate(rs):
        rep = reports[r.name]
        ratio = np.abs(eff[:, i]) / r.effort
        assert rep.ratio == pytest.approx(ratio.max(), rel=EXACT)
        assert rep.speed_ratio == pytest.approx(np.abs(qd[:, i]).max() / r.speed, rel=EXACT)
        with np.errstate(divide="ignore"):
            line = np.abs(eff[:, i]) / (r.stall * (1.0 - np.abs(qd[:, i]) / r.speed))
        line[np.abs(qd[:, i]) >= r.speed] = np.inf
        got = rep.envelope_ratio if r.servo else rep.force_speed_ratio
        assert got == pytest.approx(line.max(), rel=EXACT)
    # the README's table, to its printed digits
    a1, a2, f1 = reports["arm_joint_1"], reports["arm_joint_2"], reports["finger_1_actuator"]
    assert (round(a2.peak, 3), round(a2.t_peak, 3)) == (4.338, 0.598)
    assert (round(100 * a1.ratio), round(100 * a1.envelope_ratio)) == (292, 331)
    assert (round(100 * a2.ratio), round(100 * a2.envelope_ratio), round(100 * a2.speed_ratio)) == (735, 907, 30)
    assert (round(100 * f1.ratio, 1), round(100 * f1.force_speed_ratio, 1), round(100 * f1.speed_ratio)) \
        == (1.5, 6.7, 85)
    assert reports["finger_2_actuator"].force_speed_ratio == math.inf
    assert [r.name for r in reports.values() if r.exceeds] == ["arm_joint_1", "arm_joint_2", "arm_joint_4"]


def test_the_node_check_and_bringup_use_the_same_ratings(model, scenario):
    """stream.ActuatorLoad (inverse_dynamics' diagnostics) and bringup's peak load divide by the same
    ratings, and per sample reach the scenario's worst ratios that sizing reports."""
    t, eff, qd = scenario
    al = ActuatorLoad(model)
    arrays = rating_arrays(ratings(model))
    np.testing.assert_array_equal(al.rating, arrays.effort)
    np.testing.assert_array_equal(al.speed_rating, arrays.speed)
    np.testing.assert_array_equal(al.servo, arrays.servo)
    worst_load = np.zeros(len(CONTROL_NAMES))
    worst_env = np.zeros(len(CONTROL_NAMES))
    for i in range(len(t)):
        al.update(eff[i], qd[i])
        np.testing.assert_array_equal(al.load, load_ratio(eff[i], arrays.effort))
        worst_load = np.maximum(worst_load, al.load)
        worst_env = np.fmax(worst_env, al.envelope)
    reports = size_actuators(model, t, eff, qd)
    np.testing.assert_array_equal(worst_load, [r.ratio for r in reports])
    np.testing.assert_array_equal(worst_env[:8], [r.envelope_ratio for r in reports[:8]])
