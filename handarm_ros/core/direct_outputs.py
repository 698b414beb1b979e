"""The outputs of a direct-dynamics run (:class:`.direct_run.DirectRun`): samples gathered into
:class:`Chunk` objects, with the efforts and the accelerations there in batches."""
from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from . import direct_kernel, dynamics, packed
from .eom import mass_matrix_and_bias_batch
from .errors import HandarmError
from .model import N_CONTROL

if TYPE_CHECKING:
    from .direct_run import DirectRun

Array = npt.NDArray[np.float64]
Bools = npt.NDArray[np.bool_]

# What a failed evaluation of the equations of motion raises (a loop that cannot close, a mass matrix not
# positive definite, a non-finite value): the run ends there and keeps its outputs so far.
SOLVE_ERRORS = (HandarmError, ValueError, ArithmeticError, np.linalg.LinAlgError)


@dataclass
class Chunk:
    """Consecutive output samples of a run: t (K,), q, qd, qdd, efforts (K, 13)
    and held (K, 13), True where the parameter is held at an end stop."""

    t: Array
    q: Array
    qd: Array
    qdd: Array
    efforts: Array
    held: Bools


class OutputFailed(Exception):
    """The outputs of a chunk could not all be evaluated: those before ``t`` were yielded."""

    def __init__(self, t: float, message: str):
        super().__init__(message)
        self.t, self.message = t, message


@dataclass
class _Block:
    """Outputs whose efforts are known; qdd too when the stepping computed it there."""

    t: Array
    x: Array
    held: Bools
    eff: Array
    qdd: Array | None


class OutputBuffer:
    """Output samples of a DirectRun gathered until a chunk is full; the
    efforts there in batches (before the drive of sampled controllers
    changes: :meth:`settle`), the accelerations of the chunk in one batched
    call, except where the stepping gave them (:meth:`add_block`)."""

    def __init__(self, run: DirectRun):
        self.run = run
        # added without their efforts, not yet evaluated: runs of outputs, t (K,), x (K, 26), held (K, 13)
        self.t: list[Array] = []
        self.x: list[Array] = []
        self.held: list[Bools] = []
        self.blocks: list[_Block] = []
        self.size = 0
        self._kernel_args: tuple[Array, ...] | None = None  # blobs and loads of output_accelerations

    def add(self, t: float, x: Array, held: Bools) -> None:
        self.add_many(np.array([float(t)]), np.array(x, dtype=float)[None], held)

    def add_many(self, t: Array, x: Array, held: Bools) -> None:
        """Outputs at times t (K,), states x (K, 26) (kept, not copied), all with the same ``held``."""
        if t.size:
            self.t.append(t)
            self.x.append(x)
            self.held.append(np.broadcast_to(held, (t.size, N_CONTROL)).copy())
            self.size += t.size

    def _pending(self) -> tuple[Array, Array, Bools]:
        return np.concatenate(self.t), np.concatenate(self.x), np.concatenate(self.held)

    def add_block(self, t: Array, x: Array, held: Bools, eff: Array, qdd: Array | None) -> None:
        """Outputs (K,) with their efforts and, where given, accelerations, after those added before."""
        if t.size:
            self.settle()
            self.blocks.append(_Block(t, x, np.broadcast_to(held, (t.size, N_CONTROL)).copy(), eff, qdd))
            self.size += t.size

    def settle(self) -> None:
        """The efforts of the samples added one at a time since the last call."""
        if self.t:
            t, x, held = self._pending()
            eff = self.run.efforts.at(t, x[:, :N_CONTROL], x[:, N_CONTROL:])
            self.t, self.x, self.held = [], [], []
            self.blocks.append(_Block(t, x, held, eff, None))

    def full(self) -> Iterator[Chunk]:
        if self.size >= self.run.chunk:
            yield from self.flush()

    def flush(self) -> Iterator[Chunk]:
        """Yield the gathered outputs as one Chunk. When some cannot be evaluated (a state that left the
        assembly range, or is no longer finite), yield those before the first such output and raise
        OutputFailed naming it."""
        if not self.size:
            return
        try:
            self.settle()
        except SOLVE_ERRORS:
            pending = self._pending()
            blocks = self._take()
            yield from self._salvage(blocks, pending)
            return
        blocks = self._take()
        try:
            chunk = self._chunk(blocks)
        except SOLVE_ERRORS:
            yield from self._salvage(blocks, None)
            return
        yield chunk

    def _compiled(self, x: Array, eff: Array, held: Bools, need: npt.NDArray[np.intp], qdd: Array) -> bool:
        """qdd at the rows ``need`` in one compiled call (direct_kernel.output_accelerations: the assembly and
        Cholesky solve of every right-hand side) when the run's equations are the compiled ones; False when
        they are not, or when a row fails (the batched numpy path then computes the chunk and names the
        cause)."""
        run = self.run
        if run.efforts_fn is not dynamics.efforts:
            return False
        if self._kernel_args is None:
            self._kernel_args = (*packed.of(run.model).blobs, direct_kernel.load_block(run.model, run.loads))
        xs = np.ascontiguousarray(x[need])
        es = np.ascontiguousarray(eff[need], dtype=np.float64)
        free = np.ascontiguousarray(run.free[None, :] & ~held[need])
        out = np.empty((need.size, N_CONTROL))
        if direct_kernel.output_accelerations(*self._kernel_args, xs, es, free, out) < need.size:
            return False
        qdd[need] = out
        return True

    def _take(self) -> list[_Block]:
        blocks = self.blocks
        self.t, self.x, self.held, self.blocks = [], [], [], []
        self.size = 0
        return blocks

    def _salvage(self, blocks: list[_Block], pending: tuple[Array, Array, Bools] | None) -> Iterator[Chunk]:
        """One output at a time up to the first that fails (rare: a run that is failing anyway)."""
        run = self.run
        rows: list[tuple[Array, Array, Bools, Array | None, Array | None]] = [
            (b.t[i:i + 1], b.x[i:i + 1], b.held[i:i + 1], b.eff[i:i + 1], None if b.qdd is None else b.qdd[i:i + 1])
            for b in blocks for i in range(b.t.size)]
        if pending is not None:
            t, x, held = pending
            rows += [(t[i:i + 1], x[i:i + 1], held[i:i + 1], None, None) for i in range(t.size)]
        good: list[_Block] = []
        for t1, x1, held1, given, qdd1 in rows:
            try:
                eff1 = run.efforts.at(t1, x1[:, :N_CONTROL], x1[:, N_CONTROL:]) if given is None else given
                row = _Block(t1, x1, held1, eff1, qdd1)
                self._chunk([row])
            except SOLVE_ERRORS as exc:
                if good:
                    yield self._chunk(good)
                raise OutputFailed(float(t1[0]), run.failure(float(t1[0]), x1[0], exc)) from None
            good.append(row)
        yield self._chunk(good)  # pragma: no cover - all passed alone

    def _chunk(self, blocks: list[_Block]) -> Chunk:
        run = self.run
        t = np.concatenate([b.t for b in blocks])
        x = np.concatenate([b.x for b in blocks])
        held = np.concatenate([b.held for b in blocks])
        eff = np.concatenate([b.eff for b in blocks])
        q, qd = x[:, :N_CONTROL], x[:, N_CONTROL:]
        qdd = np.zeros_like(q)
        known = np.concatenate([np.full(b.t.size, b.qdd is not None) for b in blocks])
        at = 0
        for b in blocks:
            if b.qdd is not None:
                qdd[at:at + b.t.size] = b.qdd
            at += b.t.size
        need = np.flatnonzero(~known)
        if need.size and not self._compiled(x, eff, held, need, qdd):
            A, D = mass_matrix_and_bias_batch(run.model, q[need], qd[need], run.loads, run.efforts_fn)
            free = run.free[None, :] & ~held[need]
            masks = free[:1] if (free == free[0]).all() else np.unique(free, axis=0)
            for mask in masks:
                rows = np.flatnonzero(np.all(free == mask, axis=1))
                idx = np.flatnonzero(mask)
                if idx.size:
                    qdd[np.ix_(need[rows], idx)] = np.linalg.solve(A[rows][:, idx][:, :, idx],
                                                                   (eff[need[rows]] - D[rows])[:, idx, None])[..., 0]
        return Chunk(t, q, qd, qdd, eff, held)
