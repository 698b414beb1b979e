"""The equations of motion of chapter 7 from Python: A(q) qdd + D(q, qd) = Q, (7.11)-(7.12).

Following (7.21)-(7.24), the inverse dynamics gives them directly: D = Q(q, qd, qdd = 0) and column l of
A is Q(q, qd, qdd = e_l) - D. By default A comes from the body Jacobians and D from one inverse dynamics,
both compiled in :mod:`.eom_kernel` (the assembly and solve the plant's step runs too); the thesis' 13
further inverse dynamics stay as a check (``method=THESIS``, or another ``efforts_fn``). A is checked
symmetric and positive definite and factorised by Cholesky, qdd = A^-1 (Q - D), (7.17)-(7.20).

This module and :mod:`.direct_kernel` are the direct dynamics' only callers of the compiled kernels
(:mod:`.eom_kernel`, :mod:`.fast`).
"""
from __future__ import annotations

from collections.abc import Callable

import numpy as np
import numpy.typing as npt

from . import dynamics, eom_kernel, packed
from .fast import as_f64
from .fast import load_arrays
from .dynamics import Loads
from .errors import DynamicsError
from .model import N_CONTROL, Model

Array = npt.NDArray[np.float64]
# The efforts of the inverse dynamics, (N, 13) for (N, 13) q, qd, qdd: dynamics.efforts unless a caller
# passes another (a test, the virtual powers of (6.28) as an independent check).
EffortFn = Callable[[Model, Array, Array, Array, "Loads | None"], Array]

_QDD14 = np.vstack([np.zeros(N_CONTROL), np.eye(N_CONTROL)])
THESIS = "thesis"  # mass_matrix_and_bias's method: (7.23)-(7.24), 13 more inverse dynamics for A
JACOBIANS = "jacobians"  # A from the body Jacobians (core.eom_kernel), the default


def _compiled_eom(model: Model, q: npt.ArrayLike, qd: npt.ArrayLike, loads: Loads | None,
                  thesis: bool) -> tuple[Array, Array]:
    """A (K, 13, 13), D (K, 13) at K states by the compiled assembly (core.eom_kernel), or raise what
    dynamics.efforts raises for the first state it cannot take (a non-finite input, a loop that cannot
    close)."""
    qa = as_f64(np.atleast_2d(q))
    qda = as_f64(np.atleast_2d(qd))
    k = qa.shape[0]
    if qa.shape != (k, N_CONTROL) or qda.shape != qa.shape:
        raise ValueError(f"q and qd must be (K, 13), got {qa.shape} and {qda.shape}")
    g, tf, tm = load_arrays(model, loads, k)
    A = np.empty((k, N_CONTROL, N_CONTROL))
    D = np.empty((k, N_CONTROL))
    st = np.zeros((k, 6), dtype=np.int64)
    sd = np.empty((k, 6, 3))
    kernel = eom_kernel.eom_batch_thesis if thesis else eom_kernel.eom_batch
    done = kernel(*packed.of(model).blobs, qa, qda, g, tf, tm, A, D, st, sd)
    if done < k:
        dynamics.efforts(model, qa[done:done + 1], qda[done:done + 1], None, loads)  # raises, naming it
        raise AssertionError("the compiled equations of motion refused a state the inverse dynamics took")
    return A, D


class StateEom:
    """mass_matrix_and_bias(model, q, qd, loads) at one state, the loads checked once: what an integrator
    asks for at every right-hand side (checking the loads and building the arrays per call would cost more
    than the kernel)."""

    def __init__(self, model: Model, loads: Loads | None):
        self.model, self.loads = model, loads
        self._kernel = eom_kernel.eom_batch
        self._blobs = packed.of(model).blobs
        self._g, self._tf, self._tm = load_arrays(model, loads, 1)
        self._st = np.zeros((1, 6), dtype=np.int64)
        self._sd = np.empty((1, 6, 3))

    def __call__(self, q: npt.ArrayLike, qd: npt.ArrayLike) -> tuple[Array, Array]:
        # writeable C arrays, the kernel's one specialisation (a read-only view of the integrator's state
        # would load another from the cache, inside the integration)
        q1 = np.array(q, dtype=np.float64).reshape(1, N_CONTROL)
        qd1 = np.array(qd, dtype=np.float64).reshape(1, N_CONTROL)
        A = np.empty((1, N_CONTROL, N_CONTROL))
        D = np.empty((1, N_CONTROL))
        if self._kernel(*self._blobs, q1, qd1, self._g, self._tf, self._tm, A, D, self._st, self._sd) < 1:
            return _compiled_eom(self.model, q1, qd1, self.loads, False)  # raises, naming the cause
        return A[0], D[0]


def mass_matrix_and_bias(model: Model, q: npt.ArrayLike, qd: npt.ArrayLike, loads: Loads | None = None,
                         efforts_fn: EffortFn | None = None, method: str = JACOBIANS) -> tuple[Array, Array]:
    """A (13 x 13) and D (13,) of (7.12) at one state: D by one inverse dynamics at qdd = 0 (7.22), A from
    the body Jacobians (core.eom_kernel) or, with ``method`` THESIS or another ``efforts_fn``, by the
    thesis' (7.23)-(7.24): column l = Q(q, qd, e_l) - D, 13 more inverse dynamics (the check)."""
    if efforts_fn is None or efforts_fn is dynamics.efforts:
        A, D = _compiled_eom(model, q, qd, loads, method == THESIS)
        return A[0], D[0]
    q14 = np.broadcast_to(np.asarray(q, dtype=float), (N_CONTROL + 1, N_CONTROL))
    qd14 = np.broadcast_to(np.asarray(qd, dtype=float), (N_CONTROL + 1, N_CONTROL))
    Q = efforts_fn(model, q14, qd14, _QDD14, loads)
    D = Q[0]  # (7.22)
    A = (Q[1:] - D).T  # (7.24): column l from qdd = e_l
    return A, D


def mass_matrix_and_bias_batch(model: Model, q: npt.ArrayLike, qd: npt.ArrayLike, loads: Loads | None = None,
                               efforts_fn: EffortFn | None = None) -> tuple[Array, Array]:
    """A (K, 13, 13) and D (K, 13) at K states (one compiled call; with another ``efforts_fn``, one call
    of 14 K samples by (7.23)-(7.24))."""
    qa = np.asarray(q, dtype=float)
    qda = np.asarray(qd, dtype=float)
    if efforts_fn is None or efforts_fn is dynamics.efforts:
        return _compiled_eom(model, qa, qda, loads, False)
    k = qa.shape[0]
    m = N_CONTROL + 1
    Q = efforts_fn(model, np.repeat(qa, m, axis=0), np.repeat(qda, m, axis=0), np.tile(_QDD14, (k, 1)), loads)
    Q = Q.reshape(k, m, N_CONTROL)
    D = Q[:, 0]
    return np.swapaxes(Q[:, 1:] - D[:, None], 1, 2), D


def solve_accelerations(A: npt.ArrayLike, D: npt.ArrayLike, Q: npt.ArrayLike,
                        free: npt.ArrayLike | None = None) -> Array:
    """qdd = A^-1 (Q - D), (7.17)-(7.20), by Cholesky (core.eom_kernel.solve, the one the plant's step
    runs); with ``free`` given, only those parameters move (the others have qdd = 0)."""
    Aa, Da, Qa = as_f64(A), as_f64(D), as_f64(Q)
    fr = np.ones(N_CONTROL, bool) if free is None else np.ascontiguousarray(free, dtype=bool)
    x = np.empty(N_CONTROL)
    status = eom_kernel.solve(Aa, Da, Qa, fr, np.empty((N_CONTROL, N_CONTROL)), np.empty(N_CONTROL), x)
    if status:
        raise DynamicsError(eom_error(status, Aa))
    return x


def eom_error(status: int, A: npt.ArrayLike) -> str:
    """The message of a status of core.eom_kernel.solve."""
    if status == eom_kernel.NOT_FINITE:
        return "the equations of motion contain non-finite values (A, D or the efforts)"
    if status == eom_kernel.NOT_SYMMETRIC:
        Aa = np.asarray(A)
        return (f"mass matrix is not symmetric (asymmetry {np.abs(Aa - Aa.T).max():.3g} of "
                f"{np.abs(Aa).max():.3g})")
    return (f"mass matrix is not positive definite: the {(status - eom_kernel.NOT_POSITIVE) // 16}-th leading "
            "minor is not positive")
