"""Elementary rotations of chapter 4 and the angular-velocity map of chapter 5.

All functions broadcast over leading dimensions, so one call serves a single
sample or a whole batch.
"""
from __future__ import annotations

import numpy as np
import numpy.typing as npt

AXES = {"x": 0, "y": 1, "z": 2}


def skew(v: npt.ArrayLike) -> np.ndarray:
    """The cross-product matrix [v]x of v (..., 3): skew(a) @ b = a x b."""
    v = np.asarray(v, float)
    out = np.zeros(v.shape + (3,))
    out[..., 0, 1] = -v[..., 2]
    out[..., 0, 2] = v[..., 1]
    out[..., 1, 0] = v[..., 2]
    out[..., 1, 2] = -v[..., 0]
    out[..., 2, 0] = -v[..., 1]
    out[..., 2, 1] = v[..., 0]
    return out


def tx(phi: npt.ArrayLike) -> np.ndarray:
    """Rotation by ``phi`` about Ox. (4.4)"""
    phi = np.asarray(phi, dtype=float)
    c, s = np.cos(phi), np.sin(phi)
    out = np.zeros(phi.shape + (3, 3))
    out[..., 0, 0] = 1.0
    out[..., 1, 1] = c
    out[..., 1, 2] = -s
    out[..., 2, 1] = s
    out[..., 2, 2] = c
    return out


def ty(theta: npt.ArrayLike) -> np.ndarray:
    """Rotation by ``theta`` about Oy. (4.5)"""
    theta = np.asarray(theta, dtype=float)
    c, s = np.cos(theta), np.sin(theta)
    out = np.zeros(theta.shape + (3, 3))
    out[..., 0, 0] = c
    out[..., 0, 2] = s
    out[..., 1, 1] = 1.0
    out[..., 2, 0] = -s
    out[..., 2, 2] = c
    return out


def tz(psi: npt.ArrayLike) -> np.ndarray:
    """Rotation by ``psi`` about Oz. (4.6)"""
    psi = np.asarray(psi, dtype=float)
    c, s = np.cos(psi), np.sin(psi)
    out = np.zeros(psi.shape + (3, 3))
    out[..., 0, 0] = c
    out[..., 0, 1] = -s
    out[..., 1, 0] = s
    out[..., 1, 1] = c
    out[..., 2, 2] = 1.0
    return out




def txyz(phi: npt.ArrayLike, theta: npt.ArrayLike, psi: npt.ArrayLike) -> np.ndarray:
    """[T]_jk = Tx(phi) Ty(theta) Tz(psi): frame j from frame k by phi about x,
    then theta about the new y, then psi about the new z. (4.9)"""
    return tx(phi) @ ty(theta) @ tz(psi)


def omega_from_rates(theta: npt.ArrayLike, psi: npt.ArrayLike, phi_dot: np.ndarray | float,
                     theta_dot: np.ndarray | float, psi_dot: np.ndarray | float) -> np.ndarray:
    """Angular velocity components of the rotated frame, in that frame, from the
    rates of the x-y-z sequence. (5.1)"""
    theta = np.asarray(theta, dtype=float)
    psi = np.asarray(psi, dtype=float)
    ct, st = np.cos(theta), np.sin(theta)
    cp, sp = np.cos(psi), np.sin(psi)
    return np.stack(
        [
            ct * cp * phi_dot + sp * theta_dot,
            -ct * sp * phi_dot + cp * theta_dot,
            st * phi_dot + psi_dot,
        ],
        axis=-1,
    )


def rpy_from_matrix(r: np.ndarray) -> tuple[float, float, float]:
    """URDF roll-pitch-yaw (R = Rz(yaw) Ry(pitch) Rx(roll)) of one rotation matrix.

    Yaw from the first column, then Rz(-yaw) R = Ry(pitch) Rx(roll), whose
    middle row is (0, cos roll, -sin roll) whatever the pitch: nothing divides
    by cos(pitch), so the result keeps full precision at and near gimbal lock.
    """
    r = np.asarray(r, dtype=float)
    yaw = float(np.arctan2(r[1, 0], r[0, 0]))
    m = tz(-yaw) @ r
    pitch = float(np.arctan2(-m[2, 0], m[0, 0]))
    roll = float(np.arctan2(-m[1, 2], m[1, 1]))
    return roll, pitch, yaw
