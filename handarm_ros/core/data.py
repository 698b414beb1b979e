"""Per-evaluation data: the inputs and results of the algorithms, apart from
the constant :class:`~handarm_ros.core.model.Model` they run on (Pinocchio's
model/data split).

* :func:`as_batch` checks the control parameters q, qd, qdd: shape (13,) or
  (N, 13), finite;
* :class:`Loads` and :func:`check_loads`: gravity and the fingertip loads;
* :class:`Kinematics`: what :func:`handarm_ros.core.kinematics.kinematics`
  returns for N samples;
* :class:`InverseDynamics`: what :func:`handarm_ros.core.dynamics.inverse_dynamics`
  returns.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from .model import N_CONTROL, N_FINGERS


def as_batch(x: npt.ArrayLike, name: str) -> np.ndarray:
    """``x`` as an (N, 13) float array: (13,) becomes (1, 13); anything else,
    or a non-finite value, is refused with a ValueError naming ``name``."""
    a = np.asarray(x, dtype=float)
    if a.shape != (N_CONTROL,) and (a.ndim != 2 or a.shape[1] != N_CONTROL):
        raise ValueError(f"{name} must have shape (13,) or (N, 13), got {a.shape}")
    if a.ndim == 1:
        a = a[None, :]
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains non-finite values")
    return a


def check_inputs(q: npt.ArrayLike, qd: npt.ArrayLike | None = None,
                 qdd: npt.ArrayLike | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """q, qd, qdd as (N, 13) arrays (qd, qdd default to zero), each checked by
    :func:`as_batch`, then their shapes against each other."""
    q_ = as_batch(q, "q")
    qd_ = np.zeros_like(q_) if qd is None else as_batch(qd, "qd")
    qdd_ = np.zeros_like(q_) if qdd is None else as_batch(qdd, "qdd")
    if qd_.shape != q_.shape or qdd_.shape != q_.shape:
        raise ValueError(f"q, qd, qdd must have the same shape, got {q_.shape}, {qd_.shape}, {qdd_.shape}")
    return q_, qd_, qdd_


@dataclass(frozen=True)
class Loads:
    """External loads. Arrays broadcast to (N, 5, 3): constant or per sample.

    gravity: (3,) m/s^2, default the model's; tip_force, tip_moment: the
    force (N) and moment (N m) applied at each fingertip E, global frame.
    """

    gravity: np.ndarray | None = None
    tip_force: np.ndarray | None = None
    tip_moment: np.ndarray | None = None


def check_loads(default_gravity: npt.ArrayLike, loads: Loads | None,
                n: int) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Gravity (3,) and the tip force and moment as given (arrays, or None),
    refused with a message naming the culprit unless finite and broadcastable
    to (N, 5, 3)."""
    loads = loads or Loads()
    g = np.asarray(default_gravity if loads.gravity is None else loads.gravity, dtype=float)
    if g.shape != (3,) or not np.all(np.isfinite(g)):
        raise ValueError(f"gravity must be 3 finite numbers, got {loads.gravity!r}")
    out: list[np.ndarray | None] = []
    for name, given in (("tip_force", loads.tip_force), ("tip_moment", loads.tip_moment)):
        x = None if given is None else np.asarray(given, dtype=float)
        if x is not None:
            try:
                np.broadcast_to(x, (n, N_FINGERS, 3))
            except ValueError:
                raise ValueError(f"{name} must broadcast to (N, 5, 3) = ({n}, 5, 3), got shape {x.shape}") from None
            if not np.all(np.isfinite(x)):
                raise ValueError(f"{name} contains non-finite values")
        out.append(x)
    return g, out[0], out[1]


@dataclass
class Kinematics:
    """Kinematic state of every body, joint and point, for N samples.

    Arrays are indexed [sample, item, ...] with items in the order of the
    model's ``body_names``, ``joint_names`` and ``point_names``; everything in
    the global frame 0, SI units.
    """

    R: np.ndarray  # (N, 45, 3, 3) body frame to global
    origin: np.ndarray  # (N, 45, 3) body frame origin
    v_origin: np.ndarray  # (N, 45, 3)
    a_origin: np.ndarray  # (N, 45, 3)
    omega: np.ndarray  # (N, 45, 3) absolute angular velocity
    eps: np.ndarray  # (N, 45, 3) absolute angular acceleration
    jq: np.ndarray  # (N, 61) joint values (rad or m)
    jqd: np.ndarray  # (N, 61)
    jqdd: np.ndarray  # (N, 61)
    p: np.ndarray  # (N, 115, 3) point positions; the last 45 are the centres of mass
    v: np.ndarray  # (N, 115, 3)
    a: np.ndarray  # (N, 115, 3)

    @property
    def n(self) -> int:
        return int(self.R.shape[0])


@dataclass
class InverseDynamics:
    """Reactions of every joint and the 13 motor efforts, for N samples.

    R, M: (N, 61, 3), the force and moment of each joint (model.joint_names)
    acting on its child body, global frame; M is zero at spherical joints.
    efforts: (N, 13), N m for the servos, N for the linear actuators, in the
    order of CONTROL_NAMES: M1x, M2y, M3x, M4y, M5x, M6z, M7y, M8z, F11dx,
    each plus the actuator's armature times its acceleration.
    """

    R: np.ndarray
    M: np.ndarray
    efforts: np.ndarray
