"""The plant's compiled position command (core.plant_commands) against the numpy expressions it replaced in
Plant.command_position, bit for bit: the command rows, mode, clamp flags, the returned mask, the velocity
flag, the refusals and their messages; the clamp report (Plant.out_of_range); the measurement taken without
copies (Plant.measure, Sensors.record with copy=False) equal to the one with them."""
from __future__ import annotations

import numpy as np
import pytest

from handarm_ros.core import load_model
from handarm_ros.core.model import CONTROL_NAMES, N_CONTROL
from handarm_ros.core.plant import POSITION, VELOCITY, Plant, Sensors

MODEL = load_model()


def _numpy_command_position(p: Plant, q, mask=None, qdd=None):
    """Plant.command_position as it was written in numpy (the reference): (clamped, mode, command, target,
    clamped flags, qdd_command, any_velocity) after the command, on copies of the plant's state."""
    mode, command, target = p.mode.copy(), p.command.copy(), p.target.copy()
    clamped_flags, qdd_command = p.clamped.copy(), p.qdd_command.copy()
    q = np.asarray(q, dtype=float)
    m = np.ones(N_CONTROL, bool) if mask is None else np.asarray(mask, dtype=bool).copy()
    a = np.zeros(N_CONTROL) if qdd is None else np.asarray(qdd, dtype=float)
    lo, hi = p.range[:, 0], p.range[:, 1]
    if mask is None:
        clamped = (q < lo) | (q > hi)
        mode[:] = POSITION
        command[:] = q
        np.minimum(np.maximum(q, lo), hi, out=target)
        clamped_flags[:] = clamped
        qdd_command[:] = a
        return clamped, mode, command, target, clamped_flags, qdd_command, False
    clamped = m & ((q < lo) | (q > hi))
    mode[m] = POSITION
    command[m] = q[m]
    target[m] = np.clip(q[m], lo[m], hi[m])
    clamped_flags[m] = clamped[m]
    qdd_command[m] = a[m]
    return clamped, mode, command, target, clamped_flags, qdd_command, bool((mode == VELOCITY).any())


def _same(a, b) -> bool:
    """Equal bit for bit (signed zeros included)."""
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def _commands(rng, p: Plant, n: int):
    """Commands within, at and beyond the range, signed zeros, with and without masks and accelerations."""
    lo, hi = p.range[:, 0], p.range[:, 1]
    span = hi - lo
    for i in range(n):
        q = lo + span * rng.uniform(-0.3, 1.3, N_CONTROL)
        pick = rng.integers(0, 4, N_CONTROL)
        q = np.where(pick == 1, lo, np.where(pick == 2, hi, q))
        q = np.where((pick == 3) & (lo <= 0.0) & (hi >= 0.0), -0.0, q)
        mask = None if i % 3 == 0 else rng.random(N_CONTROL) < 0.6
        qdd = None if i % 2 else rng.normal(0.0, 5.0, N_CONTROL)
        yield q, mask, qdd


@pytest.mark.parametrize("dynamics", ["coupled", "kinematic"])
def test_compiled_position_command_equals_the_numpy_expressions(dynamics):
    p = Plant(MODEL, dynamics=dynamics)
    rng = np.random.default_rng(17)
    for i, (q, mask, qdd) in enumerate(_commands(rng, p, 300)):
        if i % 7 == 3:  # some actuators in velocity mode before the command
            p.command_velocity(rng.normal(0.0, 0.1, N_CONTROL), mask=rng.random(N_CONTROL) < 0.3)
        want = _numpy_command_position(p, q, mask, qdd)
        got = p.command_position(q, mask, qdd)
        assert _same(got, want[0])
        for have, ref in zip((p.mode, p.command, p.target, p.clamped, p.qdd_command), want[1:6], strict=True):
            assert _same(have, ref)
        assert p._any_velocity == want[6]
        assert p.mode.dtype == np.int64


def test_compiled_position_command_refuses_as_before_and_changes_nothing():
    p = Plant(MODEL)
    q = p.q.copy()
    before = [x.copy() for x in (p.mode, p.command, p.target, p.clamped, p.qdd_command)]
    nan_of_4 = f"position command of {CONTROL_NAMES[4]} is np.float64\\(nan\\), not a finite"
    with pytest.raises(ValueError, match=nan_of_4):
        p.command_position(np.r_[q[:4], np.nan, q[5:]])
    mask = np.zeros(N_CONTROL, bool)
    mask[2] = True
    p.command_position(np.r_[q[:4], np.inf, q[5:]], mask=mask)  # not a command of actuator 4: accepted
    with pytest.raises(ValueError, match=f"acceleration command of {CONTROL_NAMES[2]} is np.float64\\(-inf\\)"):
        p.command_position(q, mask=mask, qdd=np.r_[0.0, 0.0, -np.inf, np.zeros(10)])
    with pytest.raises(ValueError, match="position command must be 13 numbers, got shape \\(12,\\)"):
        p.command_position(q[:12])
    with pytest.raises(ValueError, match="position command must be 13 numbers, got shape \\(\\)"):
        p.command_position(1.0)
    with pytest.raises(ValueError, match="acceleration command must be 13 numbers, got shape \\(3,\\)"):
        p.command_position(q, qdd=[0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="a mask has 13 booleans"):
        p.command_position(q, mask=[True] * 3)
    # the refused commands changed nothing; the accepted one only actuator 2 (at its own position)
    for have, ref in zip((p.mode, p.command, p.target, p.clamped, p.qdd_command), before, strict=True):
        assert _same(have, ref)
    # any float or bool array-like is taken (lists, other dtypes, strided and read-only arrays)
    rows = np.array([q, q])
    ro = q.copy()
    ro.flags.writeable = False
    for given in (list(q), q.astype(np.float32), rows.T[:, 0], ro):
        want = _numpy_command_position(p, given, [1] * N_CONTROL)
        assert _same(p.command_position(given, [1] * N_CONTROL), want[0]) and _same(p.target, want[3])


def test_out_of_range_is_the_clamp_of_the_command():
    p = Plant(MODEL)
    rng = np.random.default_rng(5)
    lo, hi = p.range[:, 0], p.range[:, 1]
    for q, mask, _ in _commands(rng, p, 200):
        m = np.ones(N_CONTROL, bool) if mask is None else mask
        out = m & ((q < lo) | (q > hi))
        n, first = p.out_of_range(q, mask)
        assert n == int(out.sum()) and first == (int(np.flatnonzero(out)[0]) if out.any() else -1)
        assert _same(p.command_position(q, mask), out)
    with pytest.raises(ValueError, match="13 positions"):
        p.out_of_range(lo[:5])


def test_measure_and_record_without_copies_equal_those_with_them():
    p = Plant(MODEL)
    p.command_position(p.q + 0.05)
    p.step(3)
    frozen = np.zeros(N_CONTROL, bool)
    frozen[[1, 9]] = True
    p.set_frozen(frozen)
    p.step(2)
    q, qd, eff = p.measure()
    want = np.vstack([p.q, p.qd, p.effort])
    want[:, frozen] = p._held[:, frozen]
    assert _same(np.array((q, qd, eff)), want) and q.base is qd.base is eff.base
    assert not np.shares_memory(q, p.q)  # the caller's to keep
    p.set_frozen(np.zeros(N_CONTROL, bool))
    assert _same(np.array(p.measure()), np.vstack([p.q, p.qd, p.effort]))
    for std in ((0.0, 0.0), (1e-3, 0.0), (0.0, 1e-2), (1e-3, 1e-2)):
        a, b = Sensors(*std, latency=0.002, seed=3), Sensors(*std, latency=0.002, seed=3)
        for i in range(6):
            x = [v + i for v in (q, qd, eff)]
            kept = [v.copy() for v in x]
            a.record(i * 1e-3, *x, frozen)
            assert all(_same(u, v) for u, v in zip(x, kept, strict=True))  # copy=True left the caller's alone
            b.record(i * 1e-3, *kept, frozen, copy=False)
            ra, rb = a.read(i * 1e-3), b.read(i * 1e-3)
            assert (ra is None) == (rb is None)
            if ra is not None:
                assert ra[0] == rb[0] and all(_same(u, v) for u, v in zip(ra[1:], rb[1:], strict=True))
