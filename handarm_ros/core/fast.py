"""The compiled kinematics and inverse dynamics (numba) in batches, and their Python entry points:
the engine behind :func:`handarm_ros.core.kinematics.kinematics`,
:func:`handarm_ros.core.dynamics.inverse_dynamics` and :func:`handarm_ros.core.dynamics.efforts` (call
those).

The kernels of one sample are :func:`.kinematics_kernel.kinematics_one` (chapters 4 and 5) and
:func:`.dynamics_kernel.dynamics_one` (chapter 6); they take the packed model (a FastModel), a workspace
(:class:`.workspace.Workspace`, the scratch and per-sample outputs) and the sample. A batch runs them per
row, serially or (opt-in) on numba's threads: the results are the same bits either way.

The compiled entry points take the packed model as three flat read-only arrays
(``packed.of(model).blobs``) and rebuild the FastModel inside with ``unpack(fb, ib, cb)``, so other
compiled code (the direct dynamics' right-hand side, the nodes' per-sample step) calls the kernels without
going through Python. :func:`velocity_kinematics` is the kinematics without accelerations, for a caller
that needs only positions and velocities. The entry points are compiled with ``cache=True`` and salted
with :func:`.workspace.kernel_salt`: the first call in a fresh environment, or after any kernel source
changed, compiles (``python -m handarm_ros.core.warmup``); later processes load the cache.
"""
from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple, NoReturn

import numpy as np
import numpy.typing as npt

try:
    import numba
    from numba import njit, prange
    from numba.core.dispatcher import Dispatcher
except ImportError as exc:  # pragma: no cover - numba is a required dependency
    raise ImportError("handarm_ros needs numba (pip install numba==0.68.1)") from exc

from . import packed
from .data import InverseDynamics, Kinematics, Loads, check_inputs, check_loads
from .dynamics_kernel import dynamics_one
from .errors import AssemblyError
from .kinematics_kernel import finite, kinematics_one
from .model import N_CONTROL, N_FINGERS, Model
from .packed import LOOP_NAMES, N_BODIES, N_HEADER, N_JOINTS, NONFINITE, FastModel
from .workspace import C128, F64, I64, c_view, for_fm, kernel_salt, with_kinematics, with_reactions, with_status

# --------------------------------------------------------------------------- batches (not cached on their own:
# compiled into the salted entry points below)


@njit
def _status(st: I64) -> int:
    """1: a loop failed in some sample; 2: some sample has a non-finite input."""
    out = 0
    for i in range(st.shape[0]):
        for k in range(st.shape[1]):
            if st[i, k] == NONFINITE:
                out |= 2
            elif st[i, k] != 0:
                out |= 1
    return out


@njit
def _inputs_finite(q: F64, qd: F64, qdd: F64, i: int) -> bool:
    return finite(q[i]) and finite(qd[i]) and finite(qdd[i])


@njit
def _kin_range(fm: FastModel, q: F64, qd: F64, qdd: F64, R: F64, o: F64, vo: F64, ao: F64, om: F64, ep: F64, jq: F64,
               jqd: F64, jqdd: F64, p: F64, v: F64, a: F64, st: I64, sd: F64, lo: int, hi: int) -> None:
    ws = for_fm(fm)
    for i in range(lo, hi):
        if not _inputs_finite(q, qd, qdd, i):
            st[i, :] = 0
            st[i, 0] = NONFINITE
            continue
        wsi = with_kinematics(ws, R[i], o[i], vo[i], ao[i], om[i], ep[i], jq[i], jqd[i], jqdd[i], p[i], v[i], a[i],
                              st[i], sd[i])
        kinematics_one(fm, wsi, q[i], qd[i], qdd[i], True, True)


@njit
def _dyn_range(fm: FastModel, q: F64, qd: F64, qdd: F64, g: F64, tf: F64, tm: F64, Rout: F64, Mout: F64, eff: F64,
               st: I64, sd: F64, store: bool, lo: int, hi: int) -> None:
    ws = for_fm(fm)
    per_sample = tf.shape[0] > 1
    per_sample_m = tm.shape[0] > 1
    for i in range(lo, hi):
        if not _inputs_finite(q, qd, qdd, i):
            st[i, :] = 0
            st[i, 0] = NONFINITE
            continue
        wsi = with_status(ws, st[i], sd[i])
        if store:
            wsi = with_reactions(wsi, Rout[i], Mout[i])
        if kinematics_one(fm, wsi, q[i], qd[i], qdd[i], False, True):
            continue
        dynamics_one(fm, wsi, qdd[i], g, tf[i if per_sample else 0], tm[i if per_sample_m else 0], eff[i])


@njit
def _view1(blob: np.ndarray, h: I64, k: int) -> np.ndarray:
    return c_view(blob, h[k, 1], (h[k, 2],))


@njit
def _view2(blob: np.ndarray, h: I64, k: int) -> np.ndarray:
    return c_view(blob, h[k, 1], (h[k, 2], h[k, 3]))


@njit
def _view3(blob: np.ndarray, h: I64, k: int) -> np.ndarray:
    return c_view(blob, h[k, 1], (h[k, 2], h[k, 3], h[k, 4]))


@njit
def unpack(fb: F64, ib: I64, cb: C128) -> FastModel:
    """The FastModel whose fields are views into the three blobs of packed.of(model).blobs (field order of
    FastModel): what a compiled entry point does first with the packed model it is given. The views are
    workspace.c_view's (numba's reshape would call a C helper per field)."""
    h = c_view(ib, 0, (N_HEADER // 5, 5))
    return FastModel(_view1(ib, h, 0), _view1(fb, h, 1), _view2(fb, h, 2), _view1(cb, h, 3), _view1(fb, h, 4),
                     _view2(cb, h, 5), _view2(fb, h, 6), _view3(fb, h, 7), _view1(ib, h, 8), _view2(fb, h, 9),
                     _view1(fb, h, 10), _view3(fb, h, 11), _view2(ib, h, 12), _view2(ib, h, 13), _view2(ib, h, 14),
                     _view1(fb, h, 15), _view1(fb, h, 16), _view2(ib, h, 17), _view2(fb, h, 18))


# The entry points below inline the kernels of one sample and the helpers above, none cached on its own:
# each entry point is a closure over workspace.kernel_salt() (the hash of every kernel source, part of
# numba's cache key), so a change to any of those sources recompiles it.


def _make_kin(salt: str, parallel: bool) -> Callable[..., int]:
    if parallel:
        @njit(cache=True, parallel=True)
        def kin_parallel(fb: F64, ib: I64, cb: C128, q: F64, qd: F64, qdd: F64, R: F64, o: F64, vo: F64, ao: F64,
                         om: F64, ep: F64, jq: F64, jqd: F64, jqdd: F64, p: F64, v: F64, a: F64, st: I64, sd: F64,
                         chunks: int) -> int:
            if len(salt) == 0:  # never true: it only makes the salt part of the compiled closure
                return -1
            n = q.shape[0]
            for c in prange(chunks):  # (a FastModel cannot cross into a parfor body: unpacked per chunk)
                _kin_range(unpack(fb, ib, cb), q, qd, qdd, R, o, vo, ao, om, ep, jq, jqd, jqdd, p, v, a, st, sd,
                           c * n // chunks, (c + 1) * n // chunks)
            return _status(st)

        return kin_parallel

    @njit(cache=True)
    def kin_serial(fb: F64, ib: I64, cb: C128, q: F64, qd: F64, qdd: F64, R: F64, o: F64, vo: F64, ao: F64, om: F64,
                   ep: F64, jq: F64, jqd: F64, jqdd: F64, p: F64, v: F64, a: F64, st: I64, sd: F64) -> int:
        if len(salt) == 0:  # never true: it only makes the salt part of the compiled closure
            return -1
        _kin_range(unpack(fb, ib, cb), q, qd, qdd, R, o, vo, ao, om, ep, jq, jqd, jqdd, p, v, a, st, sd, 0,
                   q.shape[0])
        return _status(st)

    return kin_serial


_kin_serial = _make_kin(kernel_salt(), False)
_kin_parallel = _make_kin(kernel_salt(), True)


def _make_dyn(salt: str, parallel: bool) -> Callable[..., int]:
    if parallel:
        @njit(cache=True, parallel=True)
        def dyn_parallel(fb: F64, ib: I64, cb: C128, q: F64, qd: F64, qdd: F64, g: F64, tf: F64, tm: F64, Rout: F64,
                         Mout: F64, eff: F64, st: I64, sd: F64, store: bool, chunks: int) -> int:
            if len(salt) == 0:  # never true: it only makes the salt part of the compiled closure
                return -1
            n = q.shape[0]
            for c in prange(chunks):
                _dyn_range(unpack(fb, ib, cb), q, qd, qdd, g, tf, tm, Rout, Mout, eff, st, sd, store,
                           c * n // chunks, (c + 1) * n // chunks)
            return _status(st)

        return dyn_parallel

    @njit(cache=True)
    def dyn_serial(fb: F64, ib: I64, cb: C128, q: F64, qd: F64, qdd: F64, g: F64, tf: F64, tm: F64, Rout: F64,
                   Mout: F64, eff: F64, st: I64, sd: F64, store: bool) -> int:
        if len(salt) == 0:  # never true: it only makes the salt part of the compiled closure
            return -1
        _dyn_range(unpack(fb, ib, cb), q, qd, qdd, g, tf, tm, Rout, Mout, eff, st, sd, store, 0, q.shape[0])
        return _status(st)

    return dyn_serial


_dyn_serial = _make_dyn(kernel_salt(), False)
_dyn_parallel = _make_dyn(kernel_salt(), True)


def _make_dyn_one(salt: str) -> Dispatcher:
    @njit(cache=True)
    def dyn_one(fb: F64, ib: I64, cb: C128, q: F64, qd: F64, qdd: F64, lb: F64, out: F64) -> int:
        """The efforts of one sample in a call of few arguments (numba's dispatcher checks each argument's type
        on every call, a cost comparable to the kernels' for one sample): q, qd, qdd (13,); lb (33,) gravity,
        the tip forces (5, 3) and moments (5, 3); out (1, 13) the efforts. Returns 0; 3 for arguments of
        the wrong shapes; or non-zero (a non-finite input, a loop that cannot close) for the batch path to
        raise the error. Compiled for one signature only (see _dyn_one_first)."""
        if len(salt) == 0:  # never true: it only makes the salt part of the compiled closure
            return -1
        n = out.shape[1]
        if not (q.shape[0] == n and qd.shape[0] == n and qdd.shape[0] == n and out.shape[0] == 1
                and lb.shape[0] == 33):
            return 3
        if not (finite(q) and finite(qd) and finite(qdd)):
            return 2
        fm = unpack(fb, ib, cb)
        ws = for_fm(fm)
        if kinematics_one(fm, ws, q, qd, qdd, False, True):
            return 1
        dynamics_one(fm, ws, qdd, c_view(lb, 0, (3,)), c_view(lb, 3, (5, 3)), c_view(lb, 18, (5, 3)), out[0])
        return 0

    return dyn_one


# _dyn_one takes one signature: q, qd, qdd and the loads as read-only float64 C arrays (a writeable one converts
# to it), out writeable. Compiled for that one and then forbidden to compile another, the dispatcher refuses
# any other argument type with a TypeError (then _dyn_one_slow converts) instead of compiling a
# specialisation per caller's array type; this also spares the wrappers a Python check of each array's dtype
# and layout. The wrappers call _ONE[0]: _dyn_one_first until the first call, then _dyn_one.
_dyn_one = _make_dyn_one(kernel_salt())


def _dyn_one_first(*args: np.ndarray) -> int:
    """The first call of _dyn_one in this process: compile (or load from numba's cache) its one signature,
    forbid any other, then call it (its TypeError for other argument types goes to the caller)."""
    ro = np.zeros(N_CONTROL)
    ro.setflags(write=False)
    _dyn_one.compile(tuple(numba.typeof(a) for a in (*args[:3], ro, ro, ro, ro, np.empty((1, N_CONTROL)))))
    _dyn_one.disable_compile()
    _ONE[0] = _dyn_one
    return int(_dyn_one(*args))


_ONE: list[Callable[..., int]] = [_dyn_one_first]


def _dyn_one_slow(blobs: tuple[np.ndarray, np.ndarray, np.ndarray], q: object, qd: object, qdd: object, lb: F64,
                  out: F64) -> int:
    """_dyn_one for arguments it refused: q, qd, qdd as float64 C arrays (copies if needed); 3 (the wrong
    shapes, for the caller's batch path) for arrays that are not 1-d."""
    x = [as_f64(v) for v in (q, qd, qdd)]
    if any(v.ndim != 1 for v in x):
        return 3
    return _ONE[0](*blobs, x[0], x[1], x[2], lb, out)


def _make_vel(salt: str) -> Callable[..., int]:
    @njit(cache=True)
    def vel_serial(fb: F64, ib: I64, cb: C128, q: F64, qd: F64, R: F64, o: F64, vo: F64, om: F64, jq: F64,
                   jqd: F64, p: F64, v: F64, st: I64, sd: F64) -> int:
        """Positions and velocities of a batch, no accelerations (kinematics_one with accel=False)."""
        if len(salt) == 0:  # never true: it only makes the salt part of the compiled closure
            return -1
        fm = unpack(fb, ib, cb)
        ws = for_fm(fm)
        for i in range(q.shape[0]):
            if not _inputs_finite(q, qd, qd, i):
                st[i, :] = 0
                st[i, 0] = NONFINITE
                continue
            wsi = with_kinematics(ws, R[i], o[i], vo[i], ws.ao, om[i], ws.ep, jq[i], jqd[i], ws.jqdd, p[i], v[i],
                                  ws.a, st[i], sd[i])
            kinematics_one(fm, wsi, q[i], qd[i], qd[i], True, False)
        return _status(st)

    return vel_serial


_vel_serial = _make_vel(kernel_salt())


# --------------------------------------------------------------------------- Python drivers

# With parallel=True, below this many samples the serial loop is used anyway: starting the threads costs more
# than it saves. Threads are opt-in: on a machine whose cores are busy (a ROS node, other processes) numba's
# OpenMP threads wait on each other at the end of every call, and a threaded batch can be far slower than
# the serial loop (bench/bench_core.py prints both).
PARALLEL_MIN = 64


def as_f64(x: object) -> np.ndarray:
    """x as a C-contiguous, writeable float64 array: the one array type the compiled entry points are
    specialised for (a read-only or strided argument would compile a second specialisation)."""
    a = np.ascontiguousarray(x, dtype=np.float64)
    return a if a.flags.writeable else a.copy()


def _inputs(q: npt.ArrayLike, qd: npt.ArrayLike | None, qdd: npt.ArrayLike | None) -> tuple[F64, F64, F64]:
    """(N, 13) q, qd, qdd for the kernels. The shapes are checked here; the values (non-finite) by the
    kernels, which flag such samples, and then data.check_inputs names the culprit."""
    qa = as_f64(q)
    sh = qa.shape
    qda = np.zeros(sh) if qd is None else as_f64(qd)
    qdda = np.zeros(sh) if qdd is None else as_f64(qdd)
    if not (sh == (N_CONTROL,) or (len(sh) == 2 and sh[1] == N_CONTROL)) or qda.shape != sh or qdda.shape != sh:
        check_inputs(q, qd, qdd)
        raise AssertionError("check_inputs accepted inputs of the wrong shape")  # pragma: no cover
    if len(sh) == 1:
        return qa[None], qda[None], qdda[None]
    return qa, qda, qdda


def _ro(x: npt.ArrayLike) -> F64:
    """x as a C-contiguous, read-only float64 array: the one type the kernels take for the loads, which they
    only read (so the model's own read-only defaults go in without a copy)."""
    a = np.ascontiguousarray(x, dtype=np.float64)
    if a.flags.writeable:
        a = a.view()
        a.setflags(write=False)
    return a


def _tip(zero: F64, x: np.ndarray | None, n: int) -> F64:
    if x is None:
        return zero
    rows = n if (x.ndim == 3 and x.shape[0] != 1) else 1  # per sample, or one for all
    return _ro(np.broadcast_to(x, (rows, N_FINGERS, 3)))


def load_arrays(model: Model, loads: Loads | None, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Gravity (3,) and tip force and moment (1 or N, 5, 3) for n samples as the kernels take them:
    C-contiguous, read-only float64, checked by data.check_loads (its ValueError)."""
    pk = packed.of(model)
    if loads is None:
        return pk.gravity, pk.zero_tips, pk.zero_tips
    g, tf, tm = check_loads(pk.gravity, loads, n)
    return _ro(g), _tip(pk.zero_tips, tf, n), _tip(pk.zero_tips, tm, n)


def _raise_assembly(st: I64, sd: F64) -> NoReturn:
    """AssemblyError for the first loop in the order of the kinematics, then the first sample and finger."""
    codes = np.where(st == NONFINITE, 0, st)
    worst = codes[codes > 0].min()
    i, chain = (int(x) for x in np.argwhere(codes == worst)[0])
    stage, dead = divmod(int(worst) - 1, 2)
    where = f"sample {i}" if chain == 0 else f"sample {i}, finger {chain}"
    if dead:
        reason = "the bars are at a dead centre"
        detail = f"bars at a dead centre at {where}"
    else:
        dd, li, lj = sd[i, chain]
        reason = f"the pivots are {dd:.6g} m apart and bars of {li:.6g} m and {lj:.6g} m cannot meet"
        detail = f"at {where} {reason}"
    raise AssemblyError(LOOP_NAMES[stage], detail, sample=i, finger=chain or None, reason=reason)


def _check(status: int, st: I64, sd: F64, q: npt.ArrayLike, qd: npt.ArrayLike | None,
           qdd: npt.ArrayLike | None) -> None:
    if status & 2:
        check_inputs(q, qd, qdd)
        raise AssertionError("a sample was flagged non-finite but check_inputs accepted it")  # pragma: no cover
    if status & 1:
        _raise_assembly(st, sd)


def _chunks(n: int, parallel: bool) -> int:
    """Number of chunks for the threaded loop, 0 for the serial one."""
    return min(n, 8 * numba.get_num_threads()) if parallel and n >= PARALLEL_MIN else 0


def kinematics_batch(model: Model, q: npt.ArrayLike, qd: npt.ArrayLike | None = None, qdd: npt.ArrayLike | None = None,
                     parallel: bool = False) -> Kinematics:
    """The engine of core.kinematics.kinematics (see there)."""
    blobs = packed.of(model).blobs
    qa, qda, qdda = _inputs(q, qd, qdd)
    n = qa.shape[0]
    nb, nj, npt = N_BODIES, N_JOINTS, len(model.point_names)
    R = np.empty((n, nb, 3, 3))
    o = np.empty((n, nb, 3))
    vo = np.empty((n, nb, 3))
    ao = np.empty((n, nb, 3))
    om = np.empty((n, nb, 3))
    ep = np.empty((n, nb, 3))
    jq = np.empty((n, nj))
    jqd = np.empty((n, nj))
    jqdd = np.empty((n, nj))
    p = np.empty((n, npt, 3))
    v = np.empty((n, npt, 3))
    a = np.empty((n, npt, 3))
    st = np.empty((n, 6), dtype=np.int64)  # every sample writes its row
    sd = np.empty((n, 6, 3))  # read only where st reports a failure
    chunks = _chunks(n, parallel)
    if chunks:
        status = _kin_parallel(*blobs, qa, qda, qdda, R, o, vo, ao, om, ep, jq, jqd, jqdd, p, v, a, st, sd,
                               chunks)
    else:
        status = _kin_serial(*blobs, qa, qda, qdda, R, o, vo, ao, om, ep, jq, jqd, jqdd, p, v, a, st, sd)
    if status:
        _check(status, st, sd, q, qd, qdd)
    return Kinematics(R, o, vo, ao, om, ep, jq, jqd, jqdd, p, v, a)


class Velocities(NamedTuple):
    """Positions and velocities of N samples (the fields of data.Kinematics less the accelerations)."""

    R: np.ndarray  # (N, 45, 3, 3)
    o: np.ndarray  # (N, 45, 3) body origins
    vo: np.ndarray  # (N, 45, 3) their velocities
    om: np.ndarray  # (N, 45, 3) angular velocities
    jq: np.ndarray  # (N, 61) joint values
    jqd: np.ndarray  # (N, 61) rates
    p: np.ndarray  # (N, P, 3) points
    v: np.ndarray  # (N, P, 3) their velocities


def velocity_kinematics(model: Model, q: npt.ArrayLike, qd: npt.ArrayLike | None = None) -> Velocities:
    """The kinematics of chapters 4 and 5 without accelerations: positions and velocities of the bodies,
    joints and points at (q, qd) (each (13,) or (N, 13)), the same numbers as :func:`kinematics_batch`'s;
    the errors are its errors."""
    qa, qda, _ = _inputs(q, qd, None)
    n = qa.shape[0]
    nb, nj, npt = N_BODIES, N_JOINTS, len(model.point_names)
    R = np.empty((n, nb, 3, 3))
    body = np.empty((3, n, nb, 3))
    js = np.empty((2, n, nj))
    pts = np.empty((2, n, npt, 3))
    st = np.empty((n, 6), dtype=np.int64)
    sd = np.empty((n, 6, 3))
    status = _vel_serial(*packed.of(model).blobs, qa, qda, R, body[0], body[1], body[2], js[0], js[1], pts[0],
                         pts[1], st, sd)
    if status:
        _check(status, st, sd, q, qd, None)
    return Velocities(R, body[0], body[1], body[2], js[0], js[1], pts[0], pts[1])


_EMPTY_RM = np.empty((0, N_JOINTS, 3))  # efforts only: no reactions stored


def inverse_dynamics_batch(model: Model, q: npt.ArrayLike, qd: npt.ArrayLike | None = None,
                           qdd: npt.ArrayLike | None = None, loads: Loads | None = None,
                           parallel: bool = False) -> InverseDynamics:
    """The engine of core.dynamics.inverse_dynamics (see there)."""
    R, M, eff = _dynamics(model, q, qd, qdd, loads, True, parallel)
    return InverseDynamics(R, M, eff)


def efforts_batch(model: Model, q: npt.ArrayLike, qd: npt.ArrayLike | None = None, qdd: npt.ArrayLike | None = None,
                  loads: Loads | None = None, parallel: bool = False) -> np.ndarray:
    """The engine of core.dynamics.efforts (see there): the 13 efforts only."""
    if loads is None and type(q) is np.ndarray and q.ndim == 1:
        # one sample, the model's loads: one compiled call of few arguments (_dyn_one, which checks the shapes:
        # other shapes, other types that do not convert, go to the batch path and its errors)
        pk = packed.of(model)
        out = np.empty((1, N_CONTROL))
        qd1 = _ZERO1 if qd is None else qd
        qdd1 = _ZERO1 if qdd is None else qdd
        try:
            status = _ONE[0](*pk.blobs, q, qd1, qdd1, pk.loads, out)
        except TypeError:  # not float64 C arrays
            status = _dyn_one_slow(pk.blobs, q, qd1, qdd1, pk.loads, out)
        if status == 0:
            return out
    return _dynamics(model, q, qd, qdd, loads, False, parallel)[2]


_ZERO1 = np.zeros(N_CONTROL)  # an omitted qd or qdd of one sample (read-only: the kernels never write it)
_ZERO1.setflags(write=False)


def efforts_one(model: Model, loads: Loads | None = None) -> Callable[[npt.ArrayLike, npt.ArrayLike, npt.ArrayLike],
                                                                   np.ndarray]:
    """A function (q, qd, qdd) -> the 13 efforts (13,) of one sample at these loads, checked once (a
    ValueError here): one compiled call of few arguments (_dyn_one) per sample, for a caller asking one
    sample at a time (the round trip's integrator). A sample the kernel refuses raises efforts_batch's
    error."""
    if loads is None:
        lb = packed.of(model).loads
    else:
        g, tf, tm = load_arrays(model, loads, 1)
        lb = np.concatenate([np.ravel(g), np.ravel(tf), np.ravel(tm)])
        lb.setflags(write=False)
    blobs = packed.of(model).blobs

    def one(q: npt.ArrayLike, qd: npt.ArrayLike, qdd: npt.ArrayLike) -> np.ndarray:
        out = np.empty((1, N_CONTROL))
        try:
            status = _ONE[0](*blobs, q, qd, qdd, lb, out)
        except TypeError:  # not float64 C arrays (a list, another dtype)
            status = _dyn_one_slow(blobs, q, qd, qdd, lb, out)
        if status == 0:
            return out[0]
        x = np.empty((3, N_CONTROL))
        x[0], x[1], x[2] = q, qd, qdd  # numpy's error for what is not one sample of 13
        return efforts_batch(model, x[0:1], x[1:2], x[2:3], loads)[0]  # raises, naming the cause

    return one


def _dynamics(model: Model, q: npt.ArrayLike, qd: npt.ArrayLike | None, qdd: npt.ArrayLike | None,
              loads: Loads | None, store: bool, parallel: bool) -> tuple[F64, F64, F64]:
    """Kinematics and Newton-Euler fused per sample: (R, M) of the joints (when ``store``) and the efforts."""
    blobs = packed.of(model).blobs
    qa, qda, qdda = _inputs(q, qd, qdd)
    n = qa.shape[0]
    try:
        g, tf, tm = load_arrays(model, loads, n)
    except ValueError:
        if not all(np.all(np.isfinite(x)) for x in (qa, qda, qdda)):
            check_inputs(q, qd, qdd)  # q, qd, qdd are named before the loads
        raise
    if store:
        Rout = np.empty((n, N_JOINTS, 3))
        Mout = np.empty((n, N_JOINTS, 3))
    else:
        Rout = Mout = _EMPTY_RM
    eff = np.empty((n, N_CONTROL))
    st = np.empty((n, 6), dtype=np.int64)  # every sample writes its row
    sd = np.empty((n, 6, 3))  # read only where st reports a failure
    chunks = _chunks(n, parallel)
    if chunks:
        status = _dyn_parallel(*blobs, qa, qda, qdda, g, tf, tm, Rout, Mout, eff, st, sd, store, chunks)
    else:
        status = _dyn_serial(*blobs, qa, qda, qdda, g, tf, tm, Rout, Mout, eff, st, sd, store)
    if status:
        _check(status, st, sd, q, qd, qdd)
    return Rout, Mout, eff
