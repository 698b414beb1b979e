"""core.stream: the per-sample inverse dynamics equals the fast path's and the reference's, and the
per-sample actuator check is the sizing rule."""
from __future__ import annotations

import math

import numpy as np
import pytest

from handarm_ros.core import kinematics, load_motion
from handarm_ros.core.actuators import ServoModel, actuator_models
from handarm_ros.core.dynamics import Loads, efforts_virtual_power, inverse_dynamics, with_payload
from handarm_ros.core.errors import AssemblyError
from handarm_ros.core.model import N_CONTROL
from handarm_ros.core.stream import CLOUD_COLUMNS, ActuatorLoad, SampleDynamics, SampleKinematics
from handarm_ros.sizing import EXCEEDS, size_actuators

# The numpy reference against the compiled kernels: rounding only (the fast path's own tests: 1e-13 of
# each array's largest magnitude).
REF_TOL = 1e-12


@pytest.fixture(scope="module")
def scenario():
    motion = load_motion()
    t = motion.sample_times(0.02)
    return (t, *motion.evaluate(t))


def loads_random(seed=0):
    rng = np.random.default_rng(seed)
    return Loads(gravity=np.array([0.5, -1.0, -9.7]), tip_force=rng.normal(size=(5, 3)),
                 tip_moment=0.05 * rng.normal(size=(5, 3)))


def close(got, ref, tol=REF_TOL):
    np.testing.assert_allclose(got, ref, rtol=0, atol=tol * max(1.0, float(np.abs(ref).max())))


@pytest.mark.parametrize("with_loads", [False, True])
def test_same_bits_as_the_fast_path(model, scenario, with_loads):
    """The same kernels in the same order: bit for bit inverse_dynamics' efforts and reactions,
    kinematics' joint points and fingertips."""
    _, q, qd, qdd = scenario
    loads = loads_random() if with_loads else None
    sd = SampleDynamics(model, loads)
    jp = [model.point_index(j.point) for j in model.joints]
    tips = [model.point_index(f"finger_{d}_E") for d in range(1, 6)]
    for i in range(len(q)):
        eff = sd(q[i], qd[i], qdd[i])
        ref = inverse_dynamics(model, q[i], qd[i], qdd[i], loads)
        k = kinematics(model, q[i], qd[i], qdd[i])
        np.testing.assert_array_equal(eff, ref.efforts[0])
        np.testing.assert_array_equal(sd.cloud[:, 3:6], ref.R[0])
        np.testing.assert_array_equal(sd.cloud[:, 6:9], ref.M[0])
        np.testing.assert_array_equal(sd.cloud[:, 0:3], k.p[0, jp])
        np.testing.assert_array_equal(sd.tips, k.p[0, tips])
    assert CLOUD_COLUMNS == ("x", "y", "z", "fx", "fy", "fz", "mx", "my", "mz")


def test_equals_the_reference_and_virtual_powers_with_payload(model, scenario):
    _, q, qd, qdd = scenario
    loaded = with_payload(model, 0.2, [0.05, 0.0, -0.03])
    loads = loads_random(1)
    sd = SampleDynamics(loaded, loads)
    for i in range(0, len(q), 5):
        eff = sd(q[i], qd[i], qdd[i]).copy()
        ref = inverse_dynamics(loaded, q[i], qd[i], qdd[i], loads)
        close(eff, ref.efforts[0])
        close(eff, efforts_virtual_power(loaded, q[i], qd[i], qdd[i], loads)[0])
        close(sd.cloud[:, 3:6], ref.R[0])
        close(sd.cloud[:, 6:9], ref.M[0])


def test_loads_are_checked_once_by_the_core_and_kept_on_refusal(model, scenario):
    _, q, qd, qdd = scenario
    sd = SampleDynamics(model)
    before = sd(q[3], qd[3], qdd[3]).copy()
    with pytest.raises(ValueError, match="gravity must be 3 finite numbers"):
        sd.set_loads(Loads(gravity=[0.0, math.nan, -9.81]))
    with pytest.raises(ValueError, match="tip_force contains non-finite values"):
        sd.set_loads(Loads(tip_force=np.full((5, 3), math.inf)))
    with pytest.raises(ValueError, match="tip_moment must broadcast"):
        sd.set_loads(Loads(tip_moment=np.zeros((2, 5, 3))))
    np.testing.assert_array_equal(sd(q[3], qd[3], qdd[3]), before)
    tf = np.zeros((5, 3))
    tf[1] = [0.0, 0.0, 5.0]
    sd.set_loads(Loads(tip_force=tf))
    np.testing.assert_array_equal(sd(q[3], qd[3], qdd[3]),
                                  inverse_dynamics(model, q[3], qd[3], qdd[3],
                                                   Loads(tip_force=tf)).efforts[0])


def test_refused_samples_raise_the_core_error_and_leave_the_outputs(model, scenario):
    _, q, qd, qdd = scenario
    sd = SampleDynamics(model)
    eff = sd(q[0], qd[0], qdd[0]).copy()
    cloud = sd.cloud.copy()
    bad = q[0].copy()
    bad[9] = 1.0  # finger 2's rod a metre out: its slider-crank cannot close
    with pytest.raises(AssemblyError, match="finger slider-crank"):
        sd(bad, qd[0], qdd[0])
    nan = qd[0].copy()
    nan[2] = math.nan
    with pytest.raises(ValueError, match="non-finite"):
        sd(q[0], nan, qdd[0])
    with pytest.raises(ValueError, match="not finite"):  # finite input, overflowing dynamics
        sd(q[0], np.full(13, 1e200), qdd[0])
    with pytest.raises(ValueError, match=r"shape \(13,\)"):
        sd(q[0][:12], qd[0][:12], qdd[0][:12])
    np.testing.assert_array_equal(sd.efforts, eff)
    np.testing.assert_array_equal(sd.cloud, cloud)


def test_sample_kinematics_is_the_kinematics_bit_for_bit(model, scenario):
    """The kinematics node's one call: the same kernel as kinematics(), so the same bits, gathered to the
    URDF tree's joints and the point rows (x y z vx vy vz ax ay az)."""
    _, q, qd, qdd = scenario
    tree = np.array([model.joint_index(j.name) for j in model.tree_joints])
    sk = SampleKinematics(model, tree)
    for i in range(0, len(q), 3):
        cloud = sk(q[i], qd[i], qdd[i])
        k = kinematics(model, q[i], qd[i], qdd[i])
        np.testing.assert_array_equal(sk.joints, np.stack([k.jq[0, tree], k.jqd[0, tree]]))
        np.testing.assert_array_equal(cloud, np.concatenate([k.p[0], k.v[0], k.a[0]], axis=1))


def test_sample_kinematics_refusals_leave_the_outputs(model, scenario):
    _, q, qd, qdd = scenario
    sk = SampleKinematics(model, np.arange(len(model.joints)))
    sk(q[0], qd[0], qdd[0])
    joints, cloud = sk.joints.copy(), sk.cloud.copy()
    bad = q[0].copy()
    bad[9] = 1.0  # finger 2's rod a metre out: its slider-crank cannot close
    with pytest.raises(AssemblyError, match="finger slider-crank"):
        sk(bad, qd[0], qdd[0])
    nan = qdd[0].copy()
    nan[4] = math.nan
    with pytest.raises(ValueError, match="non-finite"):
        sk(q[0], qd[0], nan)
    with pytest.raises(ValueError, match="not finite"):  # finite input, overflowing accelerations
        sk(q[0], np.full(13, 1e200), qdd[0])
    with pytest.raises(ValueError, match=r"shape \(13,\)"):
        sk(q[0][:12], qd[0][:12], qdd[0][:12])
    np.testing.assert_array_equal(sk.joints, joints)
    np.testing.assert_array_equal(sk.cloud, cloud)


def test_actuator_load_is_the_sizing_rule_per_sample(model, scenario):
    """Over the thesis scenario (and with speeds pushed past the no-load speed), each sample's
    exceedance and ratios equal size_actuators on that sample alone."""
    t, q, qd, qdd = scenario
    eff = inverse_dynamics(model, q, qd, qdd).efforts
    al = ActuatorLoad(model)
    rates = np.concatenate([qd, 4.0 * qd])  # 4 x: beyond w0 for some servos
    effs = np.concatenate([eff, eff])
    seen = set()
    for i in range(len(rates)):
        exceeds = al.update(effs[i], rates[i]).copy()
        reports = size_actuators(model, [0.0], effs[i:i + 1], rates[i:i + 1])
        for k, r in enumerate(reports):
            assert exceeds[k] == (r.status == EXCEEDS), (i, r.name)
            assert al.load[k] == r.ratio and al.speed[k] == r.speed_ratio
            if r.envelope_ratio is not None:
                assert al.envelope[k] == r.envelope_ratio
                seen.add(math.isinf(r.envelope_ratio))
            else:
                assert math.isnan(al.envelope[k])
            if exceeds[k]:
                assert al.limited_by(k) == r.limited_by
    assert seen == {False, True}  # both sides of the no-load speed were visited


def test_actuator_load_ratings_and_envelope_come_from_the_actuator_models(model):
    al = ActuatorLoad(model)
    assert al.rating[1] == model.actuators[1].params["stall_torque"] == 0.59
    assert al.rating[8] == model.actuators[8].params["nominal_force"]
    servo = actuator_models(model)[1]  # the servo model's own envelope, the other side of the check
    assert isinstance(servo, ServoModel)
    w = 0.5 * servo.no_load_speed
    e = np.zeros(N_CONTROL)
    r = np.zeros(N_CONTROL)
    e[1], r[1] = -0.6 * servo.stall_torque, -w  # below stall, but beyond the line at half speed
    assert al.update(e, r)[1]
    assert al.limited_by(1) == "torque-speed"
    assert al.load[1] == pytest.approx(0.6, rel=1e-15)
    assert al.envelope[1] == pytest.approx(0.6 / 0.5, rel=1e-15)
    e[1] = 0.3 * servo.stall_torque
    assert not al.update(e, r)[1]
