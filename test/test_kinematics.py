"""Verification of the kinematics of chapter 5 over the thesis scenario.

The checks are those of section 5.3.3 and 5.4 (Poisson's formulas (5.11),
finite differences of positions, velocities and angular velocities), plus
checks that do not use the code under test: closed-form motions of single
arm joints and a forward kinematics walk of the joint tree written here,
with rotation matrices written here.

"""
import math

import numpy as np
import pytest

from handarm_ros.core import AssemblyError, kinematics, load_motion, loop_residuals

PI = math.pi
DT = 1e-3  # s, the scenario sampling
# Central-difference step. Truncation h^2 |f'''| / 6 with |f'''| ~ |omega|^3
# ~ 1e2 gives ~2e-9; rounding ~1e-16 / h = 1e-11 (the long fingers' small
# bars amplify position rounding to ~3e-14 rad, i.e. ~3e-9 per unit rate).
H = 1e-5
# FD tolerance, relative to the largest magnitude of the analytic quantity:
# the measured errors are 5e-10 .. 2e-9 of it, so 1e-8 leaves a 5x margin
# and would still catch any missing term (those are O(1) relative).
FD_REL = 1e-8


# --------------------------------------------------------------------------- own rotations


def rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def ry(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def skew(w):
    """(..., 3) -> (..., 3, 3) with skew(w) @ x = w x x."""
    z = np.zeros(w.shape[:-1])
    return np.stack([
        np.stack([z, -w[..., 2], w[..., 1]], -1),
        np.stack([w[..., 2], z, -w[..., 0]], -1),
        np.stack([-w[..., 1], w[..., 0], z], -1),
    ], -2)


def rodrigues(axis, angle):
    """Rotation by ``angle`` (N,) about the unit ``axis`` (3,): (N, 3, 3)."""
    k = skew(np.asarray(axis, float) / np.linalg.norm(axis))
    s = np.sin(angle)[:, None, None]
    c = np.cos(angle)[:, None, None]
    return np.eye(3) + s * k + (1 - c) * (k @ k)


def apply(r, x):
    return np.einsum("...ij,...j->...i", r, x)


# --------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def scen(model):
    mo = load_motion()
    t = mo.sample_times(DT)
    assert t.shape == (801,)
    q, qd, qdd = mo.evaluate(t)
    return t, (q, qd, qdd), kinematics(model, q, qd, qdd)


@pytest.fixture(scope="module")
def fd(model):
    """Kinematics at the interior samples t and at t +- H: every t +- H lies
    strictly inside (0, 0.8) s, where all laws are smooth."""
    mo = load_motion()
    t = mo.sample_times(DT)[1:-1]
    assert t[0] - H > 0 and t[-1] + H < 0.8
    k0, kp, km = (kinematics(model, *mo.evaluate(x)) for x in (t, t + H, t - H))
    return k0, kp, km


def central(kp, km, name):
    return (getattr(kp, name) - getattr(km, name)) / (2 * H)


def q_reference(raw):
    """Arm at zero, thumb servo at 0 (its reference), fingers extended (s_ref)."""
    q = np.zeros(13)
    q[8] = raw["linkages"]["thumb"]["s_ref"]
    q[9:] = raw["linkages"]["long"]["s_ref"]
    return q


# --------------------------------------------------------------------------- 1-2: chapter 5 verifications


def test_poisson_every_body(fd):
    """(5.11): di/dt = omega x i, dj/dt = omega x j, dk/dt = omega x k, every body."""
    k0, kp, km = fd
    dR = central(kp, km, "R")  # columns are d/dt of i, j, k
    expect = skew(k0.omega) @ k0.R  # columns omega x i, omega x j, omega x k
    err = np.max(np.abs(dR - expect))
    scale = np.max(np.abs(k0.omega))
    assert err <= FD_REL * scale


def test_angular_acceleration_is_derivative_of_angular_velocity(fd):
    k0, kp, km = fd
    err = np.max(np.abs(central(kp, km, "omega") - k0.eps))
    scale = np.max(np.abs(k0.eps))
    assert err <= FD_REL * scale


@pytest.mark.parametrize("pos,vel", [("p", "v"), ("v", "a"), ("origin", "v_origin"), ("v_origin", "a_origin")])
def test_point_rates_against_finite_differences(fd, pos, vel):
    k0, kp, km = fd
    err = np.max(np.abs(central(kp, km, pos) - getattr(k0, vel)))
    scale = np.max(np.abs(getattr(k0, vel)))
    assert err <= FD_REL * scale


def test_joint_rates_against_finite_differences(model, fd):
    k0, kp, km = fd
    d = kp.jq - km.jq
    revolute = np.array([not j.prismatic for j in model.joints])
    d[:, revolute] = (d[:, revolute] + PI) % (2 * PI) - PI  # unwrap across +-pi
    err_d = np.max(np.abs(d / (2 * H) - k0.jqd))
    err_dd = np.max(np.abs(central(kp, km, "jqd") - k0.jqdd))
    assert err_d <= FD_REL * np.max(np.abs(k0.jqd))
    assert err_dd <= FD_REL * np.max(np.abs(k0.jqdd))


# --------------------------------------------------------------------------- 3-4: closure and frames


def test_loops_close(model, scen):
    _, _, k = scen
    res = loop_residuals(model, k)
    assert sorted(res) == sorted(j.name for j in model.joints if j.cut)
    for name, r in res.items():
        assert r.shape == (801,)
        assert np.max(r) <= 1e-12, name  # closure is exact up to rounding (~1e-16 m)


def test_frames_orthonormal(scen):
    _, _, k = scen
    rtr = np.swapaxes(k.R, -1, -2) @ k.R
    err_o = np.max(np.abs(rtr - np.eye(3)))
    err_d = np.max(np.abs(np.linalg.det(k.R) - 1.0))
    assert err_o <= 1e-12 and err_d <= 1e-12  # products of rotations: rounding only


# --------------------------------------------------------------------------- 5: closed forms


def test_arm_joint_1_alone(model, raw):
    """Only phi_0-1 moves: rigid rotation of everything about x1 = z0 through O1."""
    L1 = raw["arm"]["joints"][0]["length"]
    L2 = raw["arm"]["joints"][1]["length"]
    base = np.array(raw["arm"]["base_position"], float)
    w, al = 0.7, -1.3  # rad/s, rad/s^2
    phis = np.linspace(-1.2, 1.2, 7)
    axis = ry(-PI / 2) @ np.array([1.0, 0, 0])  # x1 in frame 0
    np.testing.assert_allclose(axis, [0, 0, 1], atol=1e-16)
    for q2 in (0.0, PI / 2):
        q = np.tile(q_reference(raw), (phis.size, 1))
        q[:, 0], q[:, 1] = phis, q2
        qd = np.zeros_like(q)
        qdd = np.zeros_like(q)
        qd[:, 0], qdd[:, 0] = w, al
        k = kinematics(model, q, qd, qdd)
        i2, i3 = model.point_index("O2"), model.point_index("O3")
        for n, phi in enumerate(phis):
            T01 = ry(-PI / 2) @ rx(phi)
            # 1e-12: a few products of numbers <= 1, rounding ~1e-16
            np.testing.assert_allclose(k.R[n, 0], T01, rtol=0, atol=1e-12)
            o2 = base + T01 @ np.array([L1, 0, 0])
            o3 = base + T01 @ (np.array([L1, 0, 0]) + ry(q2) @ np.array([L2, 0, 0]))
            np.testing.assert_allclose(k.p[n, i2], o2, rtol=0, atol=1e-12)
            np.testing.assert_allclose(k.p[n, i3], o3, rtol=0, atol=1e-12)
            # circular motion about the axis through the base
            r = o3 - base
            v3 = w * np.cross(axis, r)
            a3 = al * np.cross(axis, r) + w * w * np.cross(axis, np.cross(axis, r))
            np.testing.assert_allclose(k.v[n, i3], v3, rtol=0, atol=1e-12)
            np.testing.assert_allclose(k.a[n, i3], a3, rtol=0, atol=1e-12)
            if q2 == PI / 2:  # O3 on a circle of radius L2 about z0
                assert np.hypot(*r[:2]) == pytest.approx(L2, abs=1e-12)
                assert np.linalg.norm(v3) == pytest.approx(w * L2, abs=1e-12)
        # O2 lies on the axis of joint 1: it does not move
        np.testing.assert_allclose(k.v[:, i2], 0.0, atol=1e-12)
        np.testing.assert_allclose(k.a[:, i2], 0.0, atol=1e-12)
        # every body: omega = w z0, eps = al z0 (frame 0 does not turn)
        np.testing.assert_allclose(k.omega, np.broadcast_to(w * axis, k.omega.shape), rtol=0, atol=1e-12)
        np.testing.assert_allclose(k.eps, np.broadcast_to(al * axis, k.eps.shape), rtol=0, atol=1e-12)
        # every point: p(phi) = Rot(z0, phi) p(0), v = w z0 x r, a = al z0 x r + w^2 z0 x (z0 x r)
        k0 = kinematics(model, np.r_[0.0, q[0, 1:]])
        r0 = k0.p[0] - base
        for n, phi in enumerate(phis):
            rn = apply(rodrigues(axis, np.array([phi]))[0], r0)
            np.testing.assert_allclose(k.p[n] - base, rn, rtol=0, atol=1e-12)
            zxr = np.cross(axis, rn)
            np.testing.assert_allclose(k.v[n], w * zxr, rtol=0, atol=1e-12)
            np.testing.assert_allclose(k.a[n], al * zxr + w * w * np.cross(axis, zxr), rtol=0, atol=1e-12)


def test_arm_joint_2_alone(model, raw):
    """Only theta_1-2 moves: the chain beyond O2 turns rigidly about y2 through O2."""
    L1 = raw["arm"]["joints"][0]["length"]
    base = np.array(raw["arm"]["base_position"], float)
    w, al = 0.9, 2.1
    q1 = 0.3  # fixed shoulder rotation, so that y2 is not a global axis
    q2s = np.linspace(PI / 2, 3 * PI / 4, 6)
    q = np.tile(q_reference(raw), (q2s.size, 1))
    q[:, 0], q[:, 1] = q1, q2s
    qd = np.zeros_like(q)
    qdd = np.zeros_like(q)
    qd[:, 1], qdd[:, 1] = w, al
    k = kinematics(model, q, qd, qdd)
    T01 = ry(-PI / 2) @ rx(q1)
    o2 = base + T01 @ np.array([L1, 0, 0])
    y2 = T01 @ np.array([0, 1.0, 0])  # Ty(q2) leaves y unchanged
    down = model.point_body >= 1  # points on bodies 2..45
    i2 = model.point_index("O2")
    np.testing.assert_allclose(k.p[:, i2], np.broadcast_to(o2, (q2s.size, 3)), rtol=0, atol=1e-12)
    r = k.p[:, down] - o2
    dist = np.linalg.norm(r, axis=-1)
    spread = np.max(np.ptp(dist, axis=0))
    assert spread <= 1e-12
    # body 1 at rest; every downstream body: omega = w y2, eps = al y2
    np.testing.assert_allclose(k.omega[:, 0], 0.0, atol=1e-15)
    np.testing.assert_allclose(k.omega[:, 1:], np.broadcast_to(w * y2, k.omega[:, 1:].shape), rtol=0, atol=1e-12)
    np.testing.assert_allclose(k.eps[:, 1:], np.broadcast_to(al * y2, k.eps[:, 1:].shape), rtol=0, atol=1e-12)
    # points: circular motion about the axis y2 through O2
    yxr = np.cross(y2, r)
    np.testing.assert_allclose(k.v[:, down], w * yxr, rtol=0, atol=1e-12)
    np.testing.assert_allclose(k.a[:, down], al * yxr + w * w * np.cross(y2, yxr), rtol=0, atol=1e-12)
    assert np.all(k.v[:, ~down] == 0.0)


# --------------------------------------------------------------------------- 6: tree walk


def joint_axis_global(Rp, j):
    return apply(Rp @ j.frame, j.axis)


def tree_walk(model, k):
    """Forward kinematics from the joint values k.jq, k.jqd, k.jqdd alone, by the
    joint definitions: child frame = parent frame * translate(origin) * frame *
    Rot(axis, q) (prismatic: translate origin + frame @ (q axis)).

    Returns R, origin, omega, v, eps, a per body index (global frame 0 is -1).
    """
    n = k.jq.shape[0]
    z = np.zeros((n, 3))
    st = {-1: (np.broadcast_to(np.eye(3), (n, 3, 3)), z, z, z, z, z)}
    todo = [(c, j) for c, j in enumerate(model.joints) if not j.cut]
    while todo:
        rest = []
        for c, j in todo:
            if j.parent not in st:
                rest.append((c, j))
                continue
            Rp, op, wp, vp, ep, ap = st[j.parent]
            q, qd, qdd = k.jq[:, c], k.jqd[:, c], k.jqdd[:, c]
            u = joint_axis_global(Rp, j)
            if j.prismatic:
                R = Rp @ j.frame
                r = apply(Rp, j.origin + j.frame @ j.axis * q[:, None])
                rel_v, rel_a = u * qd[:, None], u * qdd[:, None]
                w, e = wp, ep
            else:
                R = Rp @ j.frame @ rodrigues(j.axis, q)
                r = apply(Rp, np.broadcast_to(j.origin, (n, 3)))
                rel_v = rel_a = z
                w = wp + u * qd[:, None]
                e = ep + u * qdd[:, None] + np.cross(wp, u * qd[:, None])
            o = op + r
            v = vp + np.cross(wp, r) + rel_v
            a = ap + np.cross(ep, r) + np.cross(wp, np.cross(wp, r)) + 2 * np.cross(wp, rel_v) + rel_a
            st[j.child] = (R, o, w, v, e, a)
        assert len(rest) < len(todo), "joint tree does not reach every body"
        todo = rest
    return st


@pytest.fixture(scope="module")
def walked(model, scen):
    _, _, k = scen
    return tree_walk(model, k)


def test_arm_joint_1_hangs_from_global_frame(model, raw):
    j = model.joints[0]
    assert j.name == "arm_joint_1" and j.parent == -1 and j.child == 0 and not j.cut
    np.testing.assert_allclose(j.frame, ry(-PI / 2), rtol=0, atol=1e-16)  # theta_0-1 = -90 deg
    np.testing.assert_array_equal(j.origin, raw["arm"]["base_position"])
    np.testing.assert_array_equal(j.axis, [1, 0, 0])  # x1
    # and the other arm joints chain bodies 0..6 along x_i, axes x1 y2 x3 y4 x5 z6 y7
    for i, ax in enumerate("xyxyxzy"):
        ji = model.joints[i]
        assert (ji.parent, ji.child) == (i - 1, i)
        np.testing.assert_array_equal(ji.axis, np.eye(3)["xyz".index(ax)])
        if i > 0:
            np.testing.assert_array_equal(ji.origin, [raw["arm"]["joints"][i - 1]["length"], 0, 0])


def test_tree_walk_poses(model, scen, walked):
    _, _, k = scen
    eR = max(np.max(np.abs(walked[b][0] - k.R[:, b])) for b in range(45))
    eo = max(np.max(np.abs(walked[b][1] - k.origin[:, b])) for b in range(45))
    assert eR <= 1e-12 and eo <= 1e-12  # two exact routes, rounding only


def test_tree_walk_rates(model, scen, walked):
    """The recursion over the joint rates jqd, jqdd reproduces omega, eps and
    the origins' velocities and accelerations: joint rates and body rates agree."""
    _, _, k = scen
    errs = {}
    for idx, name in ((2, "omega"), (3, "v_origin"), (4, "eps"), (5, "a_origin")):
        errs[name] = max(np.max(np.abs(walked[b][idx] - getattr(k, name)[:, b])) for b in range(45))
    # 1e-11: magnitudes up to ~13 (rad/s^2, m/s^2), a few dozen operations
    assert all(e <= 1e-11 for e in errs.values()), errs


def test_tree_walk_points(model, scen, walked):
    _, _, k = scen
    err = 0.0
    for i, b in enumerate(model.point_body):
        R, o = walked[b][0], walked[b][1]
        err = max(err, np.max(np.abs(o + apply(R, model.point_local[i]) - k.p[:, i])))
    assert err <= 1e-12
    # the point named by a tree joint is the child's origin
    for j in model.joints:
        if not j.cut:
            np.testing.assert_allclose(k.p[:, model.point_index(j.point)], k.origin[:, j.child], rtol=0, atol=1e-15)


def test_tree_walk_cut_joints(model, scen, walked):
    """Each loop closes in the independent walk, and each cut joint's value is
    the child's rotation relative to its parent about the joint axis."""
    _, _, k = scen
    e_pt = e_R = e_w = e_e = 0.0
    for c, j in enumerate(model.joints):
        if not j.cut:
            continue
        Rp, op, wp, _, ep, _ = walked[j.parent]
        Rc, oc, wc, _, ec, _ = walked[j.child]
        pi = model.point_index(j.point)
        assert model.point_body[pi] == j.child
        closing = op + apply(Rp, j.origin)
        point = oc + apply(Rc, model.point_local[pi])
        e_pt = max(e_pt, np.max(np.abs(closing - point)))
        e_R = max(e_R, np.max(np.abs(Rp @ j.frame @ rodrigues(j.axis, k.jq[:, c]) - Rc)))
        u = joint_axis_global(Rp, j)
        e_w = max(e_w, np.max(np.abs(wp + u * k.jqd[:, c, None] - wc)))
        e_e = max(e_e, np.max(np.abs(ep + u * k.jqdd[:, c, None] + np.cross(wp, u * k.jqd[:, c, None]) - ec)))
    assert e_pt <= 1e-12 and e_R <= 1e-12
    assert e_w <= 1e-11 and e_e <= 1e-11


# --------------------------------------------------------------------------- 7: the thesis' fingers


def test_finger_poses(model, scen):
    _, _, k = scen
    for d in range(1, 6):
        j = model.joint_index(f"finger_{d}_joint_O13")
        start, end = np.degrees(k.jq[0, j]), np.degrees(k.jq[-1, j])
        assert abs(start) <= 1e-10  # the reference pose: extended finger
        lo, hi = (62.0, 67.0) if d == 1 else (30.0, 35.0)
        assert lo <= end <= hi, (d, end)
        # flexion grows monotonically over the grasp
        assert np.all(np.diff(k.jq[:, j]) > 0), d


def test_bodies_10_and_11_turn_together(model, scen):
    """Section 5.3.1-5.3.2: rod 11 translates in body 10, so their angular
    velocities and accelerations coincide (for fingers 2-5, body 10 is the plate)."""
    _, _, k = scen
    for d in range(1, 6):
        b10 = model.body_index("finger_1_link_10" if d == 1 else "arm_link_7")
        b11 = model.body_index(f"finger_{d}_link_11")
        np.testing.assert_allclose(k.omega[:, b11], k.omega[:, b10], rtol=0, atol=1e-14)
        np.testing.assert_allclose(k.eps[:, b11], k.eps[:, b10], rtol=0, atol=1e-14)


def test_arm_starts_and_ends_at_rest(model, scen):
    """Section 5.3.1: the arm's angular velocities and accelerations start from
    and return to 0 (the (4.1) law); the fingers' rods keep moving (4.2)."""
    _, _, k = scen
    for n in (0, -1):
        assert np.max(np.abs(k.omega[n, :7])) <= 1e-12
        assert np.max(np.abs(k.eps[n, :7])) <= 1e-11


def test_reference_pose_joint_values(model, raw):
    """handarm.yaml: at stroke s_ref every finger joint angle is zero; with the
    servo at psi_7-8 = 0 the thumb plate is at its reference psi_7-10 = pi/4."""
    k = kinematics(model, q_reference(raw))
    ref = {"thumb_rotation_joint_O10": PI / 4, "finger_1_actuator": raw["linkages"]["thumb"]["s_ref"]}
    ref.update({f"finger_{d}_actuator": raw["linkages"]["long"]["s_ref"] for d in range(2, 6)})
    expect = np.array([ref.get(n, 0.0) for n in model.joint_names])
    err = np.max(np.abs(k.jq[0] - expect))
    assert err <= 1e-12  # angles from atan2 of closed loops, rounding only


# --------------------------------------------------------------------------- 8: batch == single


def test_batched_equals_single(model, scen):
    _, (q, qd, qdd), k = scen
    worst = 0.0
    for n in (0, 123, 400, 777, 800):
        s = kinematics(model, q[n], qd[n], qdd[n])
        assert s.R.shape == (1, 45, 3, 3)
        for name in ("R", "origin", "v_origin", "a_origin", "omega", "eps", "jq", "jqd", "jqdd", "p", "v", "a"):
            a, b = getattr(s, name)[0], getattr(k, name)[n]
            worst = max(worst, float(np.max(np.abs(a - b))))
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-13, err_msg=f"{name} at sample {n}")


def test_rates_default_to_zero(model, scen):
    _, (q, _, _), _ = scen
    k = kinematics(model, q[:3])
    assert np.all(k.omega == 0) and np.all(k.v == 0) and np.all(k.a == 0) and np.all(k.jqd == 0)


# --------------------------------------------------------------------------- 9: bad input


def test_refuses_wrong_shapes(model, raw):
    q = q_reference(raw)
    for bad in (np.zeros(12), np.zeros((2, 3, 13)), np.zeros((4, 14))):
        with pytest.raises(ValueError, match=r"\bq\b"):
            kinematics(model, bad)
    with pytest.raises(ValueError, match=r"\bqd\b"):
        kinematics(model, q, np.zeros(12))
    with pytest.raises(ValueError):
        kinematics(model, np.tile(q, (3, 1)), np.zeros((2, 13)))


def test_shape_error_reports_the_shape_given(model):
    # A (12,) input should be reported as (12,), not as the internal (1, 12).
    with pytest.raises(ValueError, match=r"\(12,\)"):
        kinematics(model, np.zeros(12))


def test_refuses_non_finite(model, raw):
    q = q_reference(raw)
    for x in (np.nan, np.inf):
        bad = q.copy()
        bad[3] = x
        with pytest.raises(ValueError, match=r"\bq\b"):
            kinematics(model, bad)
        with pytest.raises(ValueError, match=r"\bqdd\b"):
            kinematics(model, q, np.zeros(13), np.where(np.arange(13) == 5, x, 0.0))


def test_refuses_stroke_that_cannot_assemble(model, raw):
    q = q_reference(raw)
    q[8] = 0.0  # finger 1: far below its usable stroke [6, 19] mm
    with pytest.raises(AssemblyError, match="loop finger") as exc:
        kinematics(model, q)
    assert "finger" in exc.value.loop and "cannot assemble" in str(exc.value)
    q = q_reference(raw)
    q[8] = 0.021  # the other end of the actuator: the slider-crank breaks
    with pytest.raises(AssemblyError, match="slider-crank"):
        kinematics(model, q)
