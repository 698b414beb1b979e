"""The one implementation of kinematics and inverse dynamics (the compiled kernels of
handarm_ros.core.fast behind kinematics(), inverse_dynamics() and efforts()): how batches run, that
the model's derived tables cannot drift from it, and the errors. The physics of the kernels is proven
elsewhere against other algorithms (test_kinematics: finite differences, Poisson, loop residuals, the
URDF; test_dynamics: the dense 270 x 270 solve and the virtual powers).
"""
import copy
import dataclasses

import numpy as np
import pytest
import yaml

from handarm_ros.core import AssemblyError, build_model, fast, kinematics, load_motion, packed, springs
from handarm_ros.core.dynamics import Loads, efforts, inverse_dynamics, inverse_dynamics_dense, with_payload
from handarm_ros.core.dynamics_kernel import dynamics_one
from handarm_ros.core.kinematics_kernel import kinematics_one, loop_two_bar
from handarm_ros.core.model import default_model_path
from handarm_ros.core.workspace import KERNEL_SOURCES, for_fm, kernel_salt
from _states import random_states

REL = 1e-12
SEED = 20240617
KIN_FIELDS = ("R", "origin", "v_origin", "a_origin", "omega", "eps", "jq", "jqd", "jqdd", "p", "v", "a")
ID_FIELDS = ("R", "M", "efforts")


def rel_diff(a, b):
    assert a.shape == b.shape, (a.shape, b.shape)
    scale = np.abs(b).max()
    return float(np.abs(a - b).max() / scale) if scale > 0 else float(np.abs(a).max())


@pytest.fixture(scope="module")
def random_case(model):
    rng = np.random.default_rng(SEED)
    q, qd, qdd = random_states(model, rng, 300)
    loads = Loads(gravity=np.array([1.5, -2.0, -9.0]), tip_force=rng.normal(size=(300, 5, 3)),
                  tip_moment=0.01 * rng.normal(size=(300, 5, 3)))
    return q, qd, qdd, loads


# --------------------------------------------------------------------------- the model cannot drift


def test_model_arrays_and_derived_tables_are_read_only(model):
    for name in ("gravity", "mass", "com", "inertia", "point_local", "point_body", "arm_lengths", "armature",
                 "admissible_ranges", "control_joint_indices", "point_at_origin"):
        arr = getattr(model, name)
        assert not arr.flags.writeable, name
        with pytest.raises(ValueError):
            arr[(0,) * arr.ndim] = 1
    for key, arr in model.finger_arrays.items():
        assert not arr.flags.writeable, key
    with pytest.raises(TypeError):
        model.finger_arrays["rod"] = np.zeros(5)  # a read-only mapping
    with pytest.raises(TypeError):
        model.actuators[0].params["armature"] = 1.0  # the packed armature could not follow
    assert not model.actuators[8].params["voltage_range"].flags.writeable
    pk = packed.of(model)
    for x in (*pk.fm, *pk.blobs, pk.gravity, pk.zero_tips):
        assert x.flags.c_contiguous and x.dtype in (np.float64, np.int64, np.complex128)
        assert not x.flags.writeable
    for j in model.joints:
        assert not (j.axis.flags.writeable or j.origin.flags.writeable or j.frame.flags.writeable), j.name
    with pytest.raises(dataclasses.FrozenInstanceError):
        model.mass = np.zeros(45)
    assert not hasattr(model, "_cache")


def test_a_callers_array_cannot_change_the_model(model):
    mine = np.array(model.mass)
    other = dataclasses.replace(model, mass=mine)
    mine[:] = 1.0
    assert np.array_equal(other.mass, model.mass) and np.array_equal(packed.of(other).fm.mass, model.mass)


def test_a_changed_model_gets_its_own_derived_tables(model, random_case):
    """replace() derives every table afresh: at rest the efforts are the gravity loads, linear in the masses,
    so halving every mass halves them (a stale packed table would give the old ones)."""
    q = random_case[0][:20]
    lighter = dataclasses.replace(model, mass=0.5 * model.mass, inertia=0.5 * model.inertia)
    assert packed.of(model) is packed.of(model)  # laid out once per model
    assert packed.of(lighter) is not packed.of(model)
    assert np.array_equal(packed.of(lighter).fm.mass, 0.5 * model.mass)
    base = efforts(model, q)
    d = rel_diff(efforts(lighter, q), 0.5 * base)
    assert d <= 1e-13
    assert np.array_equal(efforts(model, q), base)  # the original model is untouched
    heavy = with_payload(model, 0.5, [0.05, 0.0, 0.02])
    assert packed.of(heavy).fm.mass[6] == pytest.approx(model.mass[6] + 0.5, rel=1e-15)
    assert heavy.point_local[heavy.point_index("arm_link_7_com")][0] != model.com[6][0]


def test_without_armature_against_the_dense_solve(random_case):
    """The thesis' model (armature 0): the compiled efforts are the bare drive components, as the dense
    270 x 270 solve of the same equations gives them."""
    data = yaml.safe_load(default_model_path().read_text())
    for group in ("servo_models", "linear_models"):
        for spec in data["actuators"][group].values():
            spec["armature"] = 0.0
    bare = build_model(data)
    assert not bare.armature.any()
    q, qd, qdd, loads = random_case
    k = kinematics(bare, q[:30], qd[:30], qdd[:30])
    lo = Loads(loads.gravity, loads.tip_force[:30], loads.tip_moment[:30])
    got, ref = inverse_dynamics(bare, q[:30], qd[:30], qdd[:30], lo), inverse_dynamics_dense(bare, k, lo)
    for f in ID_FIELDS:
        assert rel_diff(getattr(got, f), getattr(ref, f)) <= REL, f


# --------------------------------------------------------------------------- one sample, batches, threads


def test_single_sample_batch_threads_and_fused_efforts_are_the_same_bits(model, random_case):
    """One sample at a time, a serial batch and a threaded batch give identical bits, for kinematics(),
    inverse_dynamics() and efforts() (the same kernels on the same numbers)."""
    q, qd, qdd, loads = random_case
    n = 2 * fast.PARALLEL_MIN  # threaded from PARALLEL_MIN samples on
    lo = Loads(loads.gravity, loads.tip_force[:n], loads.tip_moment[:n])
    kin = {par: kinematics(model, q[:n], qd[:n], qdd[:n], parallel=par) for par in (False, True)}
    eff = {par: efforts(model, q[:n], qd[:n], qdd[:n], lo, parallel=par) for par in (False, True)}
    dyn = {par: inverse_dynamics(model, q[:n], qd[:n], qdd[:n], lo, parallel=par) for par in (False, True)}
    assert all(len(e.signatures) for e in (fast._kin_parallel, fast._dyn_parallel))  # the threads did run
    for f in KIN_FIELDS:
        assert np.array_equal(getattr(kin[False], f), getattr(kin[True], f)), f
    assert np.array_equal(eff[False], eff[True])
    for f in ID_FIELDS:
        assert np.array_equal(getattr(dyn[False], f), getattr(dyn[True], f)), f
    assert np.array_equal(eff[False], dyn[False].efforts)
    for i in range(0, n, 7):
        k1 = kinematics(model, q[i], qd[i], qdd[i])
        for f in KIN_FIELDS:
            one = getattr(k1, f)
            assert one.shape[0] == 1 and np.array_equal(one[0], getattr(kin[False], f)[i]), (i, f)
        l1 = Loads(loads.gravity, loads.tip_force[i], loads.tip_moment[i])
        d1 = inverse_dynamics(model, q[i], qd[i], qdd[i], l1)
        for f in ID_FIELDS:
            assert np.array_equal(getattr(d1, f)[0], getattr(dyn[False], f)[i]), (i, f)
        assert np.array_equal(efforts(model, q[i], qd[i], qdd[i], l1)[0], eff[False][i])


@pytest.mark.parametrize("shape", [(3,), (5, 3), (1, 5, 3), (1, 1, 3), ("n", 1, 3)])
def test_tip_load_broadcasting(model, random_case, shape):
    """Constant loads of any broadcastable shape give the bits of the same loads given per sample."""
    q, qd, qdd, _ = random_case
    q, qd, qdd = q[:40], qd[:40], qdd[:40]
    rng = np.random.default_rng(SEED + 1)
    shape = tuple(40 if s == "n" else s for s in shape)
    tf, tm = rng.normal(size=shape), 0.01 * rng.normal(size=shape)
    full = Loads(tip_force=np.array(np.broadcast_to(tf, (40, 5, 3))),
                 tip_moment=np.array(np.broadcast_to(tm, (40, 5, 3))))
    for f in ID_FIELDS:
        assert np.array_equal(getattr(inverse_dynamics(model, q, qd, qdd, Loads(tip_force=tf, tip_moment=tm)), f),
                              getattr(inverse_dynamics(model, q, qd, qdd, full), f)), f


def test_no_recompilation(model, random_case):
    """Any input the wrappers accept reaches the kernels as one array type: no second specialisation."""
    q, qd, qdd, _ = random_case
    kinematics(model, q[0], qd[0], qdd[0])
    inverse_dynamics(model, q[0], qd[0], qdd[0])
    efforts(model, q[:2], qd[:2], qdd[:2], loads=Loads(tip_force=np.ones(3)))
    efforts(model, q[:100], qd[:100], qdd[:100], parallel=True)
    kinematics(model, q[:100], qd[:100], qdd[:100], parallel=True)
    entries = (fast._kin_serial, fast._kin_parallel, fast._dyn_serial, fast._dyn_parallel)
    before = [len(e.signatures) for e in entries]
    assert before == [1, 1, 1, 1]
    ro = q[:3].copy()
    ro.setflags(write=False)
    kinematics(model, ro.tolist(), np.asfortranarray(qd[:3]), qdd[:6:2])
    kinematics(model, np.vstack([ro] * 30), parallel=True)
    efforts(model, ro[0], qd[0].astype(np.float32), None,
            Loads(gravity=np.broadcast_to(1.0, (3,)), tip_force=np.broadcast_to(1.0, (5, 3))))
    inverse_dynamics(model, np.vstack([ro] * 30),
                     loads=Loads(gravity=[0, 0, -1], tip_moment=np.zeros((90, 5, 3), np.float32)), parallel=True)
    assert [len(e.signatures) for e in entries] == before


def test_entry_points_salted():
    """numba keys a cached function by its own file only, and a cached caller keeps the code of what it calls:
    fast's compiled entry points, which hold the kernels of other modules, are cached closures over
    kernel_salt() (the hash of every kernel source, part of numba's cache key), and what they call from other
    modules is not cached on its own (else a stale copy of it would be linked into a fresh compile)."""
    salt = kernel_salt()
    entries = (fast._kin_serial, fast._kin_parallel, fast._dyn_serial, fast._dyn_parallel, fast._dyn_one,
               fast._vel_serial)
    for e in entries:
        assert e.stats.cache_path, e
        assert salt in [c.cell_contents for c in e.py_func.__closure__], e
    for f in (kinematics_one, dynamics_one, loop_two_bar, springs.apply, for_fm, fast.unpack):
        assert f.stats.cache_path is None, f
    assert {"fast.py", "kinematics_kernel.py", "dynamics_kernel.py", "springs.py", "planar.py",
            "packed.py"} <= set(KERNEL_SOURCES)


# --------------------------------------------------------------------------- errors


def errors_of(*calls):
    out = []
    for call in calls:
        try:
            call()
        except Exception as exc:  # noqa: BLE001 - the exception itself is compared
            out.append((type(exc), str(exc)))
        else:
            out.append(None)
    return out


def rest_pose():
    return np.r_[np.zeros(8), 0.012, 0.01 * np.ones(4)]


@pytest.mark.parametrize("finger, stroke, loop", [
    (1, 0.0, "finger four-bar O13 O14 B O15"),
    (1, 0.03, "finger slider-crank O11 O12 A O13"),
    (2, 0.05, "finger four-bar O13 O14 B O15"),
    (3, -0.05, "finger slider-crank O11 O12 A O13"),
    (5, 0.1, "finger slider-crank O11 O12 A O13"),
])
def test_assembly_error_out_of_range_stroke(model, finger, stroke, loop):
    q = rest_pose()
    q[7 + finger] = stroke
    with pytest.raises(AssemblyError) as info:
        kinematics(model, q)
    assert info.value.loop == loop
    assert f"loop {loop} cannot assemble" in str(info.value) and f"sample 0, finger {finger}" in str(info.value)
    assert "cannot meet" in str(info.value)
    assert errors_of(lambda: efforts(model, q)) == [(AssemblyError, str(info.value))]


@pytest.mark.parametrize("parallel", [False, True])
def test_assembly_error_in_a_batch_names_the_first_loop_then_sample(model, parallel):
    """The error names the first loop in the order of the kinematics (slider-crank before four-bars), then
    the first sample, then the first finger, whatever the batch's threading."""
    q = np.tile(rest_pose(), (300, 1))
    q[250, 9] = 0.05  # finger 2: four-bar O13 O14 B O15
    q[280, 12] = 0.1  # finger 5: slider-crank, checked before the four-bar
    q[290, 10] = 0.1  # finger 3: slider-crank too, later sample
    kin, eff = errors_of(lambda: kinematics(model, q, parallel=parallel), lambda: efforts(model, q, parallel=parallel))
    assert kin[0] is AssemblyError and "slider-crank" in kin[1] and "sample 280, finger 5" in kin[1]
    assert eff == kin


def test_assembly_error_thumb_four_bar():
    """A longer crank that turns the thumb four-bar outside servo 8's range (the loader checks it inside)."""
    data = yaml.safe_load(default_model_path().read_text())
    data["thumb_rotation"]["crank"] = 0.012
    m = build_model(copy.deepcopy(data))
    q = np.tile(rest_pose(), (3, 1))
    q[1, 7] = 1.7
    q[2, 9] = 0.1  # a finger failure in a later sample: the thumb is checked first
    kin, eff = errors_of(lambda: kinematics(m, q), lambda: efforts(m, q))
    assert kin[0] is AssemblyError and "loop thumb four-bar O8 O9 F O10" in kin[1] and "sample 1" in kin[1]
    assert eff == kin


def test_assembly_error_dead_centre(model):
    """Bisect finger 2's stroke onto the edge where the slider-crank stops assembling: there the bars are
    aligned, and the kinematics refuses the dead centre rather than return a singular pose."""
    q = rest_pose()

    def error_at(s):
        q[9] = s
        return errors_of(lambda: kinematics(model, q))[0]

    lo, hi = 0.02, 0.03
    assert error_at(lo) is None and "cannot meet" in error_at(hi)[1]
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        err = error_at(mid)
        if err is not None and "dead centre" in err[1]:
            break
        lo, hi = (mid, hi) if err is None else (lo, mid)
    else:
        pytest.fail("no dead centre found by bisection")
    assert err[0] is AssemblyError and "sample 0, finger 2" in err[1]
    assert errors_of(lambda: efforts(model, q)) == [err]


@pytest.mark.parametrize("case, message", [
    ("shape", "q must have shape (13,) or (N, 13), got (12,)"),
    ("shape_qd", "qd must have shape (13,) or (N, 13), got (2, 12)"),
    ("mismatch", "q, qd, qdd must have the same shape, got (1, 13), (1, 13), (2, 13)"),
    ("nan_q", "q contains non-finite values"),
    ("inf_qd", "qd contains non-finite values"),
    ("nan_qdd_batch", "qdd contains non-finite values"),
    ("nan_q_and_bad_qd_shape", "q contains non-finite values"),
])
def test_input_errors_name_the_argument(model, case, message):
    q = rest_pose()
    qd = np.zeros(13)
    qdd = np.zeros(13)
    if case == "shape":
        q = q[:12]
    elif case == "shape_qd":
        qd = np.zeros((2, 12))
    elif case == "mismatch":
        qdd = np.zeros((2, 13))
    elif case == "nan_q":
        q[3] = np.nan
    elif case == "inf_qd":
        qd[10] = np.inf
    elif case == "nan_qdd_batch":
        q, qd, qdd = np.tile(q, (100, 1)), np.zeros((100, 13)), np.zeros((100, 13))
        qdd[77, 4] = np.nan
    elif case == "nan_q_and_bad_qd_shape":
        q[0] = np.nan
        qd = np.zeros(5)
    assert errors_of(lambda: kinematics(model, q, qd, qdd), lambda: efforts(model, q, qd, qdd)) == \
        [(ValueError, message)] * 2


@pytest.mark.parametrize("loads, message", [
    (Loads(gravity=[0.0, 1.0]), "gravity must be 3 finite numbers"),
    (Loads(gravity=[0.0, np.nan, 1.0]), "gravity must be 3 finite numbers"),
    (Loads(tip_force=np.ones((4, 3))), "tip_force must broadcast to (N, 5, 3) = (3, 5, 3), got shape (4, 3)"),
    (Loads(tip_moment=[np.inf, 0.0, 0.0]), "tip_moment contains non-finite values"),
    (Loads(tip_force=np.ones((2, 5, 3))), "tip_force must broadcast to (N, 5, 3) = (3, 5, 3), got shape (2, 5, 3)"),
])
def test_load_errors_name_the_load(model, loads, message):
    q = np.tile(rest_pose(), (3, 1))
    dyn, eff = errors_of(lambda: inverse_dynamics(model, q, loads=loads),
                         lambda: efforts(model, q, loads=loads))
    assert dyn is not None and dyn[0] is ValueError and dyn[1].startswith(message), dyn
    assert eff == dyn


def test_scenario_statics_match_virtual_powers(model):
    """qd, qdd default to zero: the statics of the scenario's poses by the kernels equal the virtual powers'."""
    from handarm_ros.core.dynamics import efforts_virtual_power

    motion = load_motion()
    q = motion.evaluate(motion.sample_times(0.05))[0]
    d = rel_diff(efforts(model, q), efforts_virtual_power(model, q, np.zeros_like(q), np.zeros_like(q)))
    assert d <= REL


def test_one_sample_call_is_the_batch_one(model):
    """efforts() of one sample takes a compiled call of few arguments (fast._dyn_one): the same bits as the
    same sample in a batch, with qd, qdd omitted too; a pose that cannot assemble and a non-finite input are
    refused with the batch path's errors."""
    from handarm_ros.core.dynamics import efforts
    from handarm_ros.core.errors import AssemblyError

    rng = np.random.default_rng(7)
    q, qd, qdd = random_states(model, rng, 20)
    for i in range(20):
        assert np.array_equal(efforts(model, q[i], qd[i], qdd[i]), efforts(model, q[i:i + 1], qd[i:i + 1],
                                                                             qdd[i:i + 1]))
    assert np.array_equal(efforts(model, q[0]), efforts(model, q[:1], np.zeros((1, 13)), np.zeros((1, 13))))
    bad = q[0].copy()
    bad[9] = 0.2  # finger 2's rod far beyond its stroke
    with pytest.raises(AssemblyError, match="finger 2"):
        efforts(model, bad)
    bad = qd[0].copy()
    bad[3] = np.nan
    with pytest.raises(ValueError, match="qd"):
        efforts(model, q[0], bad)


def test_one_sample_takes_any_array_type_without_a_second_specialisation(model):
    """The one-sample call (fast._dyn_one) has one compiled signature: read-only, strided, float32, int and
    list inputs, through efforts() and efforts_one(), give the bits of the batch path and compile nothing
    more; the result is a fresh (1, 13) array; efforts_one's loads and its errors are the batch path's."""
    from handarm_ros.core.dynamics import efforts

    rng = np.random.default_rng(11)
    q, qd, qdd = random_states(model, rng, 6)
    ref = efforts(model, q, qd, qdd)
    a = efforts(model, q[0], qd[0], qdd[0])
    b = efforts(model, q[0], qd[0], qdd[0])
    assert a.shape == (1, 13) and a.flags.c_contiguous and a.flags.writeable and a is not b
    ro = q[1].copy()
    ro.setflags(write=False)
    wide = np.zeros((13, 2))
    wide[:, 0] = qd[2]
    variants = [(ro, qd[1], qdd[1], 1), (q[2], wide[:, 0], qdd[2], 2), (q[3].astype(np.float32), qd[3], qdd[3], 3),
                (q[4], qd[4], np.asfortranarray(qdd[4]), 4)]
    for x, xd, xdd, i in variants:
        batch = efforts(model, x[None], xd[None], xdd[None])  # (1, 13): the batch path
        assert np.array_equal(efforts(model, x, xd, xdd), batch), i
        if x.dtype == np.float64:
            assert np.array_equal(batch, ref[i:i + 1]), i
    assert np.array_equal(efforts(model, q[5], np.zeros(13, dtype=int)), efforts(model, q[5:6]))
    assert fast._dyn_one.signatures and len(fast._dyn_one.signatures) == 1

    one = fast.efforts_one(model)
    for i in range(6):
        assert np.array_equal(one(q[i], qd[i], qdd[i]), ref[i])
    assert np.array_equal(one(q[0].tolist(), ro * 0 + qd[0], qdd[0].astype(np.float32)),
                          efforts(model, q[0], qd[0], qdd[0].astype(np.float32))[0])
    assert np.array_equal(one(q[0][None], qd[0], qdd[0]), ref[0])  # (1, 13) broadcasts, as before
    loads = Loads(gravity=np.array([0.5, 1.0, -9.0]), tip_force=rng.normal(size=(5, 3)),
                  tip_moment=0.01 * rng.normal(size=(5, 3)))
    with_loads = fast.efforts_one(model, loads)
    assert np.array_equal(with_loads(q[1], qd[1], qdd[1]), efforts(model, q[1:2], qd[1:2], qdd[1:2], loads)[0])
    assert len(fast._dyn_one.signatures) == 1
    bad = q[0].copy()
    bad[9] = 0.2  # finger 2's rod far beyond its stroke
    with pytest.raises(AssemblyError, match="finger 2"):
        one(bad, qd[0], qdd[0])
    with pytest.raises(ValueError, match="qdd"):
        one(q[0], qd[0], np.full(13, np.inf))
    with pytest.raises(ValueError):
        one(q[0][:5], qd[0], qdd[0])


def test_unpack_rebuilds_the_packed_model(model):
    """The compiled entry points' FastModel (fast.unpack, views by workspace.c_view) is the packed model:
    every field with its shape, dtype and values, C-contiguous and read-only; the default loads of the
    one-sample call are gravity and zero tip loads."""
    pk = packed.of(model)
    got = fast.unpack(*pk.blobs)
    for name, x, y in zip(packed.FastModel._fields, got, pk.fm, strict=True):
        assert x.shape == y.shape and x.dtype == y.dtype and np.array_equal(x, y), name
        assert x.flags.c_contiguous and not x.flags.writeable, name
    assert np.array_equal(pk.loads, np.r_[model.gravity, np.zeros(30)]) and not pk.loads.flags.writeable
    assert packed.of(model) is pk


# --------------------------------------------------------------------------- positions and velocities only


def test_velocity_kinematics_is_the_full_kernel_without_accelerations(model, random_case):
    """fast.velocity_kinematics (kinematics_one with accel=False) gives the positions and velocities of the
    full kernel to 1e-12 (the same arithmetic: the same bits are expected), and its velocities are the
    central differences of its own positions along qd (an independent check of the rates)."""
    q, qd, _, _ = random_case
    q, qd = q[:50], qd[:50]
    vel = fast.velocity_kinematics(model, q, qd)
    full = kinematics(model, q, qd, np.zeros_like(q))
    pairs = (("R", "R"), ("o", "origin"), ("vo", "v_origin"), ("om", "omega"), ("jq", "jq"), ("jqd", "jqd"),
             ("p", "p"), ("v", "v"))
    worst = max(rel_diff(getattr(vel, a), getattr(full, b)) for a, b in pairs)
    assert worst <= 1e-12
    h = 1e-6
    plus = fast.velocity_kinematics(model, q + h * qd, qd)
    minus = fast.velocity_kinematics(model, q - h * qd, qd)
    fd_p = (plus.p - minus.p) / (2 * h)
    fd_o = (plus.o - minus.o) / (2 * h)
    d = max(rel_diff(fd_p, vel.v), rel_diff(fd_o, vel.vo))
    assert d <= 1e-6  # central differences at h = 1e-6: truncation ~h^2, rounding ~1e-16 / h
    one = fast.velocity_kinematics(model, q[0], qd[0])
    assert np.array_equal(one.p[0], vel.p[0])
    bad = q[0].copy()
    bad[9] = 0.2  # finger 2's rod far beyond its stroke
    with pytest.raises(AssemblyError, match="finger 2"):
        fast.velocity_kinematics(model, bad, qd[0])


def test_workspace_has_the_model_shapes(model):
    """make_workspace: the scratch of one sample, its arrays sized by the model."""
    from handarm_ros.core.workspace import MAX_COLS, Workspace, make_workspace

    ws = make_workspace(model)
    assert isinstance(ws, Workspace)
    nb, npt, nj = len(model.body_names), len(model.point_names), len(model.joints)
    assert ws.R.shape == (nb, 3, 3) and ws.p.shape == (npt, 3) and ws.Rj.shape == (nj, 3)
    assert ws.A.shape == (13, 13) and ws.jv.shape == (3, MAX_COLS) and ws.st.dtype == np.int64
    assert ws.hand.shape == (10,) and ws.mom.shape == (2, 13, 3)
    assert all(x.flags.c_contiguous and x.flags.writeable for x in ws)
    # the views tile the three blobs without overlap (workspace.c_view is unchecked: alloc's layout is)
    for dtype in (np.float64, np.int64, np.bool_):
        views = sorted((x.__array_interface__["data"][0], x.nbytes) for x in ws if x.dtype == dtype)
        assert all(a + n <= b for (a, n), (b, _) in zip(views, views[1:], strict=False)), dtype
