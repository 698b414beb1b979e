"""Exact kinematics of all 45 bodies (chapters 4 and 5).

``kinematics(model, q, qd, qdd)`` takes the 13 control parameters (one sample
of shape (13,) or a batch of shape (N, 13)) and returns, for every sample,
the pose, angular velocity and angular acceleration of every body, the value,
rate and acceleration of every joint (passive ones from the loop closures),
and the position, velocity and acceleration of every significant point, all
in the global frame 0 (:class:`~handarm_ros.core.data.Kinematics`).
Everything is analytic: relations (4.9)-(4.11) for positions, (5.1)-(5.10) for
rates; no finite differences. The computation is the compiled kernel of
:mod:`.fast`, one sample at a time.

:func:`loop_residuals` measures how well the loops close on a result, from
its own outputs: an independent check, as are the finite-difference, Poisson
and URDF checks of the test suite.
"""
from __future__ import annotations

import numpy as np
import numpy.typing as npt

from . import fast
from .data import Kinematics, as_batch
from .model import Model

__all__ = ["Kinematics", "kinematics", "loop_residuals", "cross", "mv", "as_batch"]

_I1 = np.array([1, 2, 0])
_I2 = np.array([2, 0, 1])
# Below this many elements numpy's per-call overhead dominates and a gather is
# cheapest; above it, strided component arithmetic wins.
_SMALL = 512


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    if a.size <= _SMALL and b.size <= _SMALL:
        return a.take(_I1, -1) * b.take(_I2, -1) - a.take(_I2, -1) * b.take(_I1, -1)
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    np.subtract(a1 * b2, a2 * b1, out=out[..., 0])
    np.subtract(a2 * b0, a0 * b2, out=out[..., 1])
    np.subtract(a0 * b1, a1 * b0, out=out[..., 2])
    return out


def mv(r: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Matrix times vector over leading dimensions."""
    if r.size <= _SMALL:
        return (r @ v[..., None])[..., 0]
    return np.einsum("...ij,...j->...i", r, v)



def kinematics(model: Model, q: npt.ArrayLike, qd: npt.ArrayLike | None = None, qdd: npt.ArrayLike | None = None,
               parallel: bool = False) -> Kinematics:
    """Positions, velocities and accelerations of every body, joint and point.

    q, qd, qdd: (13,) or (N, 13) control parameters in CONTROL_NAMES order (rad, m and their rates; qd, qdd
    default to zero). Returns Kinematics with a leading sample axis of N (1 for a single sample). A bad shape
    or a non-finite value is a ValueError naming the argument; a pose where a loop cannot close, an
    AssemblyError naming the loop, the sample and the finger.

    parallel: spread a batch of fast.PARALLEL_MIN samples or more over numba's threads (worth it on idle cores
    only); the results are the same bits either way.
    """
    return fast.kinematics_batch(model, q, qd, qdd, parallel)


def loop_residuals(model: Model, kin: Kinematics) -> dict[str, np.ndarray]:
    """Distance (m) between each loop's closing point as reached from its two
    sides, per sample: F from coupler 9 and thumb plate 10; A from link 12 and
    body 13; B from 15 and 14; D from 17 and 16."""
    out = {}
    for j in model.joints:
        if not j.cut:
            continue
        from_parent = kin.origin[:, j.parent] + mv(kin.R[:, j.parent], j.origin)
        pt = kin.p[:, model.point_index(j.point)]
        out[j.name] = np.linalg.norm(from_parent - pt, axis=-1)
    return out
