"""Verification of the motion laws of section 4.2 and the scenario of 4.5.

Every expected value here is written from the thesis (or from a formula
written out again in this file), never read back from the code under test.
"""
import math

import numpy as np
import pytest

from handarm_ros.core import (
    CONTROL_NAMES,
    ConfigError,
    Motion,
    MotionError,
    ParameterLaw,
    build_motion,
    load_model,
    load_motion,
)
from handarm_ros.core.motion import check_motion_in_range, linear_law, smooth_law

PI = math.pi

# Table 4.1 (arm) and Table 4.2 (psi_7-8 of finger 1), as the thesis writes them.
TABLE_4_1 = {
    "arm_joint_1": (0.0, PI / 4),
    "arm_joint_2": (PI / 2, 3 * PI / 4),
    "arm_joint_3": (0.0, PI / 4),
    "arm_joint_4": (0.0, -PI / 4),
    "arm_joint_5": (0.0, -5 * PI / 12),
    "arm_joint_6": (0.0, PI / 6),
    "arm_joint_7": (0.0, -PI / 6),
    "thumb_rotation_joint": (PI / 10, -PI / 5),
}
V_ML1 = -12.75e-3  # m/s, section 4.5
V_ML25 = 15e-3  # m/s, section 4.5
T_END = 0.8  # s, section 4.5


def law_4_1(t, t1, t2, f1, f2):
    """(4.1) written out again, independent of core.motion."""
    x = (t - t1) / (t2 - t1)
    return f1 + (f2 - f1) * (x - np.sin(2 * PI * x) / (2 * PI))


def central(f, t, h):
    return (f(t + h) - f(t - h)) / (2 * h)


def hold_motion(**laws):
    """A Motion whose parameters all hold 0 except the ParameterLaws given."""
    out = []
    for name in CONTROL_NAMES:
        out.append(laws.get(name, ParameterLaw(name, "smooth", np.array([0.0]), np.array([0.0]))))
    return Motion(tuple(out))


def scenario_dict(**override):
    """A scenario mapping (as build_motion reads YAML) with every parameter at rest."""
    params = {n: {"law": "smooth", "waypoints": [[0.0, 0.0], [1.0, 0.0]]} for n in CONTROL_NAMES}
    params.update(override)
    return {"name": "test", "parameters": params}


# --------------------------------------------------------------------------- (4.1)

T1, T2, F1, F2 = 0.2, 1.1, -0.3, 1.7  # an arbitrary segment, not the thesis'


def test_smooth_law_boundary_values():
    f, fd, fdd = smooth_law(np.array([T1, T2]), T1, T2, F1, F2)
    # 1e-12: the exact values are F1, F2 and 0; only sin(2 pi) ~ 2e-16 rounding remains.
    np.testing.assert_allclose(f, [F1, F2], rtol=0, atol=1e-12)
    np.testing.assert_allclose(fd, 0.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(fdd, 0.0, rtol=0, atol=1e-12)


def test_smooth_law_equals_4_1():
    t = np.linspace(T1, T2, 1001)
    f, _, _ = smooth_law(t, T1, T2, F1, F2)
    # 1e-14: the same formula evaluated twice, only rounding differs.
    np.testing.assert_allclose(f, law_4_1(t, T1, T2, F1, F2), rtol=0, atol=1e-14)
    # the law is monotonic from F1 to F2 (its velocity 1 - cos >= 0)
    assert np.all(np.diff(f) > 0)


def test_smooth_law_derivatives_against_finite_differences():
    t = np.linspace(T1, T2, 401)[1:-1]
    h = 1e-6
    _, fd, fdd = smooth_law(t, T1, T2, F1, F2)
    fd_num = central(lambda x: law_4_1(x, T1, T2, F1, F2), t, h)
    fdd_num = central(lambda x: smooth_law(x, T1, T2, F1, F2)[1], t, h)
    # h = 1e-6: truncation h^2 |f'''| / 6 ~ 1e-11, rounding ~ 1e-16 |f| / h ~ 1e-10,
    # so 1e-7 of the largest derivative is a safe bound (measured ~2e-10).
    assert np.max(np.abs(fd - fd_num)) <= 1e-7 * np.max(np.abs(fd))
    assert np.max(np.abs(fdd - fdd_num)) <= 1e-7 * np.max(np.abs(fdd))


def test_smooth_law_peak_velocity_and_acceleration():
    # From (4.1): f' = df/T (1 - cos 2 pi x), max 2 df / T at mid-segment;
    # f'' = 2 pi df / T^2 sin 2 pi x, max 2 pi df / T^2 at x = 1/4.
    T, df = T2 - T1, F2 - F1
    _, fd, _ = smooth_law(np.array(T1 + T / 2), T1, T2, F1, F2)
    _, _, fdd = smooth_law(np.array(T1 + T / 4), T1, T2, F1, F2)
    assert fd == pytest.approx(2 * df / T, rel=1e-14)  # rounding only
    assert fdd == pytest.approx(2 * PI * df / T**2, rel=1e-14)


# --------------------------------------------------------------------------- (4.2)


def test_linear_law_constant_speed():
    t = np.linspace(0.0, 0.8, 81)
    s, sd, sdd = linear_law(t, 0.0, 0.018, V_ML1)
    # 1e-15 m: a product and a sum of numbers of order 1e-2.
    np.testing.assert_allclose(s, 0.018 + V_ML1 * t, rtol=0, atol=1e-15)
    assert np.all(sd == V_ML1)
    assert np.all(sdd == 0.0)


def test_linear_parameter_law_between_waypoints():
    law = ParameterLaw("finger_2_actuator", "linear", np.array([0.0, 0.8]), np.array([0.002, 0.014]))
    t = np.linspace(0.0, 0.8, 17)
    s, sd, sdd = law.evaluate(t)
    np.testing.assert_allclose(s, 0.002 + V_ML25 * t, rtol=0, atol=1e-15)  # rounding only
    np.testing.assert_allclose(sd, V_ML25, rtol=1e-12)  # (0.014-0.002)/0.8 in floating point
    assert np.all(sdd == 0.0)


# --------------------------------------------------------------------------- thesis scenario


@pytest.fixture(scope="module")
def scenario():
    return load_motion()


def test_scenario_duration_and_sampling(scenario):
    assert scenario.t_start == 0.0
    assert scenario.t_end == pytest.approx(T_END, abs=1e-15)
    t = scenario.sample_times(1e-3)
    assert t.shape == (801,)
    assert t[0] == 0.0 and t[-1] == pytest.approx(T_END, abs=1e-12)
    np.testing.assert_allclose(np.diff(t), 1e-3, rtol=0, atol=1e-15)


def test_scenario_table_4_1_values(scenario):
    q0, qd0, qdd0 = scenario.evaluate(np.array(0.0))
    q1, qd1, qdd1 = scenario.evaluate(np.array(T_END))
    for name, (f1, f2) in TABLE_4_1.items():
        i = CONTROL_NAMES.index(name)
        # 1e-15 rad: "3*pi/4" in YAML is read with the same float operations.
        assert q0[i] == pytest.approx(f1, abs=1e-15), name
        assert q1[i] == pytest.approx(f2, abs=1e-15), name
        # (4.1) starts and ends at rest (1e-12: sin(2 pi) rounding times f2-f1 / T^2)
        for x in (qd0[i], qdd0[i], qd1[i], qdd1[i]):
            assert abs(x) <= 1e-12, name


def test_scenario_angular_laws_follow_4_1(scenario):
    t = np.linspace(0.0, T_END, 161)
    q, _, _ = scenario.evaluate(t)
    for name, (f1, f2) in TABLE_4_1.items():
        i = CONTROL_NAMES.index(name)
        np.testing.assert_allclose(q[:, i], law_4_1(t, 0.0, T_END, f1, f2), rtol=0, atol=1e-14, err_msg=name)


def test_scenario_linear_actuator_speeds(scenario):
    t = np.linspace(0.0, T_END, 161)
    q, qd, qdd = scenario.evaluate(t)
    # 1e-12 m/s: the speed is (s2 - s1) / 0.8 of YAML stroke values.
    np.testing.assert_allclose(qd[:, 8], V_ML1, rtol=0, atol=1e-12)
    np.testing.assert_allclose(qd[:, 9:], V_ML25, rtol=0, atol=1e-12)
    assert np.all(qdd[:, 8:] == 0.0)
    # constant speed: s(t) = s(0) + v t (4.2), s(0) the extended finger (s_ref)
    np.testing.assert_allclose(q[:, 8], 0.018 + V_ML1 * t, rtol=0, atol=1e-15)
    np.testing.assert_allclose(q[:, 9:], np.broadcast_to((0.002 + V_ML25 * t)[:, None], (t.size, 4)),
                               rtol=0, atol=1e-15)


def test_scenario_starts_at_model_reference_strokes(scenario):
    m = load_model()
    q0, _, _ = scenario.evaluate(np.array(0.0))
    for d in range(5):
        assert q0[8 + d] == m.linkages[d].s_ref


def test_scenario_within_model_ranges(scenario):
    check_motion_in_range(scenario, load_model())  # must not raise


def test_scenario_holds_outside(scenario):
    q, qd, qdd = scenario.evaluate(np.array([-0.5, 1.5]))
    q0, _, _ = scenario.evaluate(np.array(0.0))
    q1, _, _ = scenario.evaluate(np.array(T_END))
    np.testing.assert_array_equal(q[0], q0)
    np.testing.assert_array_equal(q[1], q1)
    assert np.all(qd == 0.0) and np.all(qdd == 0.0)


def test_evaluate_shapes(scenario):
    q, qd, qdd = scenario.evaluate(np.array(0.3))
    assert q.shape == qd.shape == qdd.shape == (13,)
    q, qd, qdd = scenario.evaluate(np.zeros((4, 2)))
    assert q.shape == (4, 2, 13)


# --------------------------------------------------------------------------- many segments

WAY_T = np.array([0.0, 0.3, 0.5, 1.0])
WAY_F = np.array([0.0, 1.0, -0.5, 0.2])


def _segmented():
    return hold_motion(
        arm_joint_3=ParameterLaw("arm_joint_3", "smooth", WAY_T, WAY_F),
        finger_3_actuator=ParameterLaw("finger_3_actuator", "linear", WAY_T, WAY_F * 1e-2 + 0.01),
    )


def test_multisegment_matches_4_1_per_segment():
    mo = _segmented()
    i = CONTROL_NAMES.index("arm_joint_3")
    for k in range(len(WAY_T) - 1):
        t = np.linspace(WAY_T[k], WAY_T[k + 1], 21)
        q, _, _ = mo.evaluate(t)
        np.testing.assert_allclose(q[:, i], law_4_1(t, WAY_T[k], WAY_T[k + 1], WAY_F[k], WAY_F[k + 1]),
                                   rtol=0, atol=1e-14)


def test_multisegment_continuous_at_waypoints():
    mo = _segmented()
    i = CONTROL_NAMES.index("arm_joint_3")
    j = CONTROL_NAMES.index("finger_3_actuator")
    for tk, fk in zip(WAY_T[1:-1], WAY_F[1:-1], strict=True):
        left = mo.evaluate(np.nextafter(tk, -np.inf))
        right = mo.evaluate(np.nextafter(tk, np.inf))
        at = mo.evaluate(np.array(tk))
        # 1e-9: one ulp of time away from the waypoint, only rounding separates the limits.
        for lv, rv, av in zip(left, right, at, strict=True):
            assert abs(lv[i] - rv[i]) <= 1e-9 and abs(av[i] - lv[i]) <= 1e-9
        assert at[0][i] == pytest.approx(fk, abs=1e-15)
        assert abs(at[1][i]) <= 1e-12 and abs(at[2][i]) <= 1e-12  # rest at every waypoint
        # the linear law is continuous in position (its speed changes by design)
        assert abs(left[0][j] - right[0][j]) <= 1e-9
        assert at[0][j] == pytest.approx(fk * 1e-2 + 0.01, abs=1e-15)


def test_multisegment_linear_speeds():
    mo = _segmented()
    j = CONTROL_NAMES.index("finger_3_actuator")
    for k in range(len(WAY_T) - 1):
        tm = 0.5 * (WAY_T[k] + WAY_T[k + 1])
        _, qd, qdd = mo.evaluate(np.array(tm))
        v = (WAY_F[k + 1] - WAY_F[k]) * 1e-2 / (WAY_T[k + 1] - WAY_T[k])
        assert qd[j] == pytest.approx(v, rel=1e-12) and qdd[j] == 0.0


def test_multisegment_holds_before_and_after():
    mo = _segmented()
    i = CONTROL_NAMES.index("arm_joint_3")
    q, qd, qdd = mo.evaluate(np.array([-1.0, -1e-9, 1.0 + 1e-9, 5.0]))
    # 1e-15: the held value is (4.1) at x = 1, which rounds sin(2 pi) ~ 2e-16.
    np.testing.assert_allclose(q[:, i], [WAY_F[0], WAY_F[0], WAY_F[-1], WAY_F[-1]], rtol=0, atol=1e-15)
    assert np.all(qd == 0.0) and np.all(qdd == 0.0)
    assert mo.t_start == 0.0 and mo.t_end == 1.0


def test_build_motion_multisegment_equals_direct():
    wps = [[float(a), float(b)] for a, b in zip(WAY_T, WAY_F, strict=True)]
    mo = build_motion(scenario_dict(arm_joint_3={"law": "smooth", "waypoints": wps}))
    i = CONTROL_NAMES.index("arm_joint_3")
    t = np.linspace(-0.1, 1.1, 241)
    a = mo.evaluate(t)
    b = _segmented().evaluate(t)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x[:, i], y[:, i])


def test_single_waypoint_holds():
    law = ParameterLaw("arm_joint_1", "smooth", np.array([0.4]), np.array([0.25]))
    f, fd, fdd = law.evaluate(np.array([0.0, 0.4, 9.0]))
    assert np.all(f == 0.25) and np.all(fd == 0.0) and np.all(fdd == 0.0)


# --------------------------------------------------------------------------- refusals


@pytest.mark.parametrize("times", [[0.0, 0.0], [0.5, 0.2], [0.0, 0.5, 0.5]])
def test_parameter_law_refuses_non_increasing_times(times):
    with pytest.raises(MotionError, match="arm_joint_2"):
        ParameterLaw("arm_joint_2", "smooth", np.array(times), np.zeros(len(times)))


def test_parameter_law_refuses_unknown_law():
    with pytest.raises(MotionError, match="arm_joint_2.*cubic"):
        ParameterLaw("arm_joint_2", "cubic", np.array([0.0, 1.0]), np.zeros(2))


def test_parameter_law_refuses_mismatched_or_nonfinite():
    with pytest.raises(MotionError, match="finger_4_actuator"):
        ParameterLaw("finger_4_actuator", "linear", np.array([0.0, 1.0]), np.zeros(3))
    with pytest.raises(MotionError, match="finger_4_actuator"):
        ParameterLaw("finger_4_actuator", "linear", np.array([0.0, np.nan]), np.zeros(2))


def test_motion_refuses_wrong_parameter_order():
    laws = [ParameterLaw(n, "smooth", np.array([0.0]), np.array([0.0])) for n in reversed(CONTROL_NAMES)]
    with pytest.raises(MotionError):
        Motion(tuple(laws))


def test_sample_times_refuses_bad_dt(scenario):
    for dt in (0.0, -1e-3, float("nan")):
        with pytest.raises(MotionError, match="dt"):
            scenario.sample_times(dt)


def test_build_motion_refuses_non_increasing_times():
    d = scenario_dict(arm_joint_4={"law": "smooth", "waypoints": [[0.0, 0.0], [0.5, 1.0], [0.4, 0.0]]})
    with pytest.raises(ConfigError, match=r"parameters\.arm_joint_4\.waypoints") as exc:
        build_motion(d)
    assert exc.value.key == "parameters.arm_joint_4.waypoints"


def test_build_motion_refuses_unknown_law():
    d = scenario_dict(arm_joint_6={"law": "cubic", "waypoints": [[0.0, 0.0], [1.0, 1.0]]})
    with pytest.raises(ConfigError, match=r"parameters\.arm_joint_6\.law") as exc:
        build_motion(d)
    assert exc.value.key == "parameters.arm_joint_6.law"


def test_build_motion_refuses_missing_parameter():
    d = scenario_dict()
    del d["parameters"]["finger_2_actuator"]
    with pytest.raises(ConfigError, match=r"parameters\.finger_2_actuator") as exc:
        build_motion(d)
    assert exc.value.key == "parameters.finger_2_actuator"


def test_build_motion_refuses_unknown_parameter_and_bad_waypoint():
    d = scenario_dict(arm_joint_8={"law": "smooth", "waypoints": [[0.0, 0.0]]})
    with pytest.raises(ConfigError, match=r"parameters\.arm_joint_8"):
        build_motion(d)
    d = scenario_dict(arm_joint_1={"law": "smooth", "waypoints": [[0.0, "abc"]]})
    with pytest.raises(ConfigError, match=r"parameters\.arm_joint_1\.waypoints\[0\]"):
        build_motion(d)
    d = scenario_dict(arm_joint_1={"law": "smooth", "waypoints": []})
    with pytest.raises(ConfigError, match=r"parameters\.arm_joint_1\.waypoints"):
        build_motion(d)
    d = scenario_dict(arm_joint_1={"law": "smooth"})
    with pytest.raises(ConfigError, match=r"parameters\.arm_joint_1\.waypoints"):
        build_motion(d)


def test_build_motion_accepts_pi_expressions():
    d = scenario_dict(arm_joint_2={"law": "smooth", "waypoints": [[0.0, "pi/2"], [0.8, "3*pi/4"]]})
    mo = build_motion(d)
    q, _, _ = mo.evaluate(np.array([0.0, 0.8]))
    assert q[0, 1] == pytest.approx(PI / 2, abs=1e-15)
    assert q[1, 1] == pytest.approx(3 * PI / 4, abs=1e-15)


def test_load_motion_missing_file(tmp_path):
    path = tmp_path / "nope.yaml"
    with pytest.raises(ConfigError, match="nope.yaml"):
        load_motion(path)


def test_load_motion_invalid_yaml(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("parameters: [unclosed\n")
    with pytest.raises(ConfigError, match="bad.yaml"):
        load_motion(path)
