"""The compiled kernels' scratch memory and their cache key: one place for each.

* :class:`Workspace`: every array a kernel of one sample writes besides its outputs (the bodies' frames
  and rates, the points, the joint values, the loops' bars, the reactions, the loop status, the equations
  of motion's A, D, Cholesky factor and Jacobian columns, the plant step's stage vectors), in the spirit of
  Pinocchio's Data next to its Model. It is a NamedTuple of arrays, which numba takes as one heterogeneous tuple:
  its fields are read in compiled code at no cost and it is built without a copy from views. Passed to a
  compiled function that is not inlined it costs a reference count per array, so the kernels of one
  sample that take it (kinematics_one, dynamics_one) are inlined into their callers. (A numba
  jitclass cannot be cached on disk, and a structref's boxing costs more per call than the fields it
  would spare.) Its arrays are views into three blobs (float, int, bool), so a workspace costs three
  allocations, made by :func:`alloc` only: :func:`make_workspace` for a Python caller, and the compiled
  entry points, which call :func:`alloc` themselves (an argument of 30 arrays would cost numba's
  dispatcher more than the three allocations).
* :func:`c_view`: the views into those blobs (and into the packed model's, fast.unpack) are built by this
  intrinsic, not by slicing and ``reshape``: numba's reshape calls a C helper per view (not inlined), and the
  workspace and the packed model take some 30 such views per compiled call, a cost comparable to the
  kernels' own for one sample.
* :func:`kernel_salt`: numba keys its on-disk cache of a function by the function's own module and
  bytecode only, so a kernel that inlines mechanics from other modules would not be recompiled when
  they change. The salted kernels are closures over this hash of the kernel sources (a closure's
  contents are part of numba's cache key); each is a closure over the salt only, since another
  dispatcher among its contents would enter the key by its pickle, which differs between processes.
  A cached function that is not salted reads only its own module (the functions here but :func:`for_fm`,
  eom_kernel.solve, drive's law); whatever reads another module's code or constants is plain ``njit``,
  compiled into its salted callers (a cached caller keeps the code of what it calls, so a callee cached on
  its own would be linked in stale).
"""
from __future__ import annotations

import functools
import hashlib
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
import numpy.typing as npt
from numba import njit, types
from numba.core import cgutils
from numba.core.imputils import impl_ret_borrowed
from numba.extending import intrinsic
from numba.np.arrayobj import make_array, populate_array

from .packed import N_BODIES, N_JOINTS, FastModel

if TYPE_CHECKING:
    from .model import Model

N = 13  # control parameters
MAX_COLS = 9  # non-zero Jacobian columns of one body (7 arm joints, psi, its finger's rod)
N_LG = 18  # floats of one row of Workspace.lg: nine planar vectors (re, im)
N_STAGE = 14  # the plant step's stage vectors (states and accelerations of RK4)

# the sources whose code the salted kernels inline (or whose constants they read)
KERNEL_SOURCES = ("fast.py", "kinematics_kernel.py", "dynamics_kernel.py", "packed.py", "planar.py", "springs.py",
                  "drive.py", "eom_kernel.py", "workspace.py")

F64 = npt.NDArray[np.float64]
I64 = npt.NDArray[np.int64]
C128 = npt.NDArray[np.complex128]
BOOL = npt.NDArray[np.bool_]


@functools.cache
def kernel_salt() -> str:
    """sha256 of the kernel sources (:data:`KERNEL_SOURCES`): the salt of every salted kernel's cache key."""
    here = Path(__file__).resolve().parent
    return hashlib.sha256(b"".join((here / name).read_bytes() for name in KERNEL_SOURCES)).hexdigest()


@intrinsic
def c_view(typingctx: Any, blob: Any, off: Any, shape: Any) -> Any:
    """``blob[off:off + prod(shape)].reshape(shape)`` of a C-contiguous 1-d array, in compiled code: a C-contiguous
    view of the same dtype and mutability sharing blob's memory (it holds a reference, as a slice does), its
    strides computed inline. Unchecked: the caller guarantees off >= 0 and off + prod(shape) <= blob.size
    (the layouts of :func:`alloc` and of packed's header)."""
    if not (isinstance(blob, types.Array) and blob.ndim == 1 and blob.layout == "C" and isinstance(off, types.Integer)
            and isinstance(shape, types.UniTuple) and isinstance(shape.dtype, types.Integer)):
        return None
    nd = shape.count
    view = blob.copy(ndim=nd, layout="C")

    def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
        ary = make_array(sig.args[0])(context, builder, args[0])
        start = context.cast(builder, args[1], sig.args[1], types.intp)
        dims = [context.cast(builder, d, shape.dtype, types.intp) for d in cgutils.unpack_tuple(builder, args[2], nd)]
        strides = [ary.itemsize] * nd
        for k in range(nd - 2, -1, -1):
            strides[k] = builder.mul(strides[k + 1], dims[k + 1])
        out = make_array(view)(context, builder)
        populate_array(out, data=builder.gep(ary.data, [start], inbounds=True), shape=dims, strides=strides,
                       itemsize=ary.itemsize, meminfo=ary.meminfo, parent=ary.parent)
        return impl_ret_borrowed(context, builder, view, out._getvalue())

    return view(blob, off, shape), codegen


class Workspace(NamedTuple):
    """Scratch of the kernels of one sample (shapes for the default model: 45 bodies, P points, 61 joints)."""

    R: F64  # (45, 3, 3) body rotations
    o: F64  # (45, 3) body origins
    vo: F64  # (45, 3) their velocities
    ao: F64  # (45, 3) their accelerations
    om: F64  # (45, 3) angular velocities
    ep: F64  # (45, 3) angular accelerations
    rf: F64  # (45, 3) Newton-Euler right-hand sides, force
    rt: F64  # (45, 3) and moment about the centre of mass
    p: F64  # (P, 3) points (centres of mass last)
    v: F64  # (P, 3) their velocities
    a: F64  # (P, 3) their accelerations
    jq: F64  # (61,) joint values
    jqd: F64  # (61,) rates
    jqdd: F64  # (61,) accelerations
    Rj: F64  # (61, 3) joint forces on the child
    Mj: F64  # (61, 3) joint moments on the child
    sd: F64  # (6, 3) a failing loop's pivot distance and bars
    A: F64  # (13, 13) mass matrix
    L: F64  # (13, 13) its Cholesky factor
    D: F64  # (13,) bias
    Q: F64  # (13,) generalised efforts
    qdd: F64  # (13,) accelerations
    es: F64  # (13,) efforts of one inverse dynamics
    rhs: F64  # (13,) the solve's right-hand side
    jv: F64  # (3, MAX_COLS) one body's Jacobian of its centre of mass
    jw: F64  # (3, MAX_COLS) of its angular velocity
    iw: F64  # (3, MAX_COLS) the inertia times jw
    hand: F64  # (10,) the hand's composite mass, first moments, inertia (upper triangle) about frame 0's origin
    mom: F64  # (2, 13, 3) per column, momentum and angular momentum about the origin at unit rate
    lg: F64  # (6, N_LG) the bars of each loop as the kinematics closed them (kinematics_kernel's LG_*)
    stage: F64  # (N_STAGE, 13) the plant step's stage states and accelerations
    st: I64  # (6,) loop status of the thumb and of each finger
    cols: I64  # (MAX_COLS,) the columns of jv, jw in A
    latch: I64  # (13,) the plant step's limit-switch latches
    free: BOOL  # (13,) the parameters the solve moves


@njit(cache=True)
def alloc(nb: int, npt: int, nj: int) -> Workspace:
    """A Workspace for nb bodies, npt points, nj joints: the one place the kernels' scratch is allocated."""
    n = N
    sizes = (nb * 9, 7 * nb * 3, 3 * npt * 3, 3 * nj, 2 * nj * 3, 18, 2 * n * n, 6 * n, 3 * 3 * MAX_COLS, 10,
             2 * n * 3, 6 * N_LG, N_STAGE * n)
    total = 0
    for s in sizes:
        total += s
    f = np.empty(total)
    i = np.empty(6 + MAX_COLS + n, np.int64)
    b = np.empty(n, np.bool_)
    k = 0
    R = c_view(f, k, (nb, 3, 3))
    k += nb * 9
    body = c_view(f, k, (7, nb, 3))
    k += 7 * nb * 3
    pts = c_view(f, k, (3, npt, 3))
    k += 3 * npt * 3
    js = c_view(f, k, (3, nj))
    k += 3 * nj
    rm = c_view(f, k, (2, nj, 3))
    k += 2 * nj * 3
    sd = c_view(f, k, (6, 3))
    k += 18
    mats = c_view(f, k, (2, n, n))
    k += 2 * n * n
    vecs = c_view(f, k, (6, n))
    k += 6 * n
    jac = c_view(f, k, (3, 3, MAX_COLS))
    k += 3 * 3 * MAX_COLS
    hand = c_view(f, k, (10,))
    k += 10
    mom = c_view(f, k, (2, n, 3))
    k += 2 * n * 3
    lg = c_view(f, k, (6, N_LG))
    k += 6 * N_LG
    stage = c_view(f, k, (N_STAGE, n))
    return Workspace(R, body[0], body[1], body[2], body[3], body[4], body[5], body[6], pts[0], pts[1], pts[2],
                     js[0], js[1], js[2], rm[0], rm[1], sd, mats[0], mats[1], vecs[0], vecs[1], vecs[2], vecs[3],
                     vecs[4], jac[0], jac[1], jac[2], hand, mom, lg, stage, c_view(i, 0, (6,)),
                     c_view(i, 6, (MAX_COLS,)), c_view(i, 6 + MAX_COLS, (n,)), b)


@njit  # not cached: it reads packed.N_JOINTS (compiled into its salted callers)
def for_fm(fm: FastModel) -> Workspace:
    """alloc for the packed model fm (its bodies and points)."""
    return alloc(fm.mass.shape[0], fm.point_body.shape[0], N_JOINTS)


@njit(cache=True)
def with_kinematics(ws: Workspace, R: F64, o: F64, vo: F64, ao: F64, om: F64, ep: F64, jq: F64, jqd: F64,
                    jqdd: F64, p: F64, v: F64, a: F64, st: I64, sd: F64) -> Workspace:
    """ws whose kinematics fields are the given arrays (a batch's rows of one sample)."""
    return Workspace(R, o, vo, ao, om, ep, ws.rf, ws.rt, p, v, a, jq, jqd, jqdd, ws.Rj, ws.Mj, sd, ws.A, ws.L, ws.D,
                     ws.Q, ws.qdd, ws.es, ws.rhs, ws.jv, ws.jw, ws.iw, ws.hand, ws.mom, ws.lg, ws.stage, st,
                     ws.cols, ws.latch, ws.free)


@njit(cache=True)
def with_status(ws: Workspace, st: I64, sd: F64) -> Workspace:
    """ws whose loop status fields are the given arrays (a batch's rows of one sample)."""
    return Workspace(ws.R, ws.o, ws.vo, ws.ao, ws.om, ws.ep, ws.rf, ws.rt, ws.p, ws.v, ws.a, ws.jq, ws.jqd,
                     ws.jqdd, ws.Rj, ws.Mj, sd, ws.A, ws.L, ws.D, ws.Q, ws.qdd, ws.es, ws.rhs, ws.jv, ws.jw, ws.iw,
                     ws.hand, ws.mom, ws.lg, ws.stage, st, ws.cols, ws.latch, ws.free)


@njit(cache=True)
def with_reactions(ws: Workspace, Rj: F64, Mj: F64) -> Workspace:
    """ws whose joint reactions are the given arrays (a batch's rows of one sample)."""
    return Workspace(ws.R, ws.o, ws.vo, ws.ao, ws.om, ws.ep, ws.rf, ws.rt, ws.p, ws.v, ws.a, ws.jq, ws.jqd,
                     ws.jqdd, Rj, Mj, ws.sd, ws.A, ws.L, ws.D, ws.Q, ws.qdd, ws.es, ws.rhs, ws.jv, ws.jw, ws.iw,
                     ws.hand, ws.mom, ws.lg, ws.stage, ws.st, ws.cols, ws.latch, ws.free)


def make_workspace(model: Model) -> Workspace:
    """A Workspace for the model (its arrays uninitialised): what the kernels of one sample use as scratch."""
    return alloc(N_BODIES, len(model.point_names), N_JOINTS)
