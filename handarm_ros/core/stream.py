"""Per-sample evaluation of a stream of states: what a node computes for each incoming sample.

* :class:`SampleDynamics`: the inverse dynamics of chapter 6 of one sample in one compiled call into
  arrays allocated once: the 13 motor efforts, the force and moment of each of the 61 joints on its
  child body together with the joint's point (from the same kinematics evaluation), and the five
  fingertips E. It runs the compiled per-sample kernels (:func:`.kinematics_kernel.kinematics_one`,
  :func:`.dynamics_kernel.dynamics_one`), so its numbers are those of :func:`.dynamics.inverse_dynamics` and
  :func:`.kinematics.kinematics` for the same input; what it saves is their per-call work (allocating
  the outputs, checking the loads, a second kinematics for the positions): the loads are checked by
  :func:`.dynamics.check_loads` once, when they change, not per sample.
* :class:`SampleKinematics`: the kinematics of chapters 4 and 5 of one sample in one compiled call
  into arrays allocated once: the values and rates of the URDF tree's joints and the position,
  velocity and acceleration of every point (what the kinematics node publishes).
* :class:`ActuatorLoad`: each actuator's effort against its rating at the current speed, per sample,
  by the rule of :mod:`.rating` (the rule the sizing report applies to a whole scenario).

ROS-free, like the rest of the core.
"""
from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import numpy.typing as npt
from numba import njit

from . import fast, packed
from .drive import envelope_ratio
from .data import Loads, check_loads
from .dynamics import efforts
from .dynamics_kernel import dynamics_one
from .fast import unpack
from .kinematics_kernel import kinematics_one
from .packed import NONFINITE
from .rating import LIMIT, rating_arrays, ratings
from .model import CONTROL_NAMES, N_CONTROL, N_FINGERS, Model
from .workspace import BOOL, C128, F64, I64, for_fm, kernel_salt

# Columns of SampleDynamics.cloud: the joint's point, then R, then M (global frame).
CLOUD_COLUMNS = ("x", "y", "z", "fx", "fy", "fz", "mx", "my", "mz")

# The kernels below inline fast.py's mechanics: each is a closure over workspace.kernel_salt() (part of
# numba's cache key).
NOT_FINITE = 2  # kernel status: the inputs were finite, a result is not (values too large)


def _make_kernel(salt: str) -> Callable[..., int]:
    @njit(cache=True)
    def one(fb: F64, ib: I64, cb: C128, q: F64, qd: F64, qdd: F64, lb: F64, jt: I64, eff: F64, cloud: F64,
            tips: F64) -> int:
        # Few arguments: numba's dispatcher checks each one's type on every call. lb (33,): gravity, the tip
        # forces (5, 3) and moments (5, 3); jt: the joints' points, then the fingertips' (indices of points).
        if len(salt) == 0:  # never true: it only makes the salt part of the compiled closure
            return -1
        for x in (q, qd, qdd):
            for i in range(x.shape[0]):
                if not math.isfinite(x[i]):
                    return NONFINITE
        fm = unpack(fb, ib, cb)
        nj = cloud.shape[0]
        g, tf, tm = lb[0:3], lb[3:18].reshape((5, 3)), lb[18:33].reshape((5, 3))
        jpoint, tpoint = jt[:nj], jt[nj:]
        ws = for_fm(fm)
        es, p, Rj, Mj = ws.es, ws.p, ws.Rj, ws.Mj
        # full=False: the dynamics does not need vo, v, the joint values or the other points' a
        if kinematics_one(fm, ws, q, qd, qdd, False, True):
            return 1
        dynamics_one(fm, ws, qdd, g, tf, tm, es)
        # into the outputs only if every number is finite: a refused sample leaves them as they were
        for i in range(es.shape[0]):
            if not math.isfinite(es[i]):
                return NOT_FINITE
        for k in range(jpoint.shape[0]):
            for c in range(3):
                if not (math.isfinite(Rj[k, c]) and math.isfinite(Mj[k, c]) and math.isfinite(p[jpoint[k], c])):
                    return NOT_FINITE
        for i in range(es.shape[0]):
            eff[i] = es[i]
        for k in range(jpoint.shape[0]):
            pk = jpoint[k]
            for c in range(3):
                cloud[k, c] = p[pk, c]
                cloud[k, 3 + c] = Rj[k, c]
                cloud[k, 6 + c] = Mj[k, c]
        for d in range(tpoint.shape[0]):
            for c in range(3):
                tips[d, c] = p[tpoint[d], c]
        return 0

    return one


_kernel = _make_kernel(kernel_salt())


def _vector(x: npt.ArrayLike, name: str) -> np.ndarray:
    a = np.ascontiguousarray(x, dtype=np.float64)
    if a.shape != (N_CONTROL,):
        raise ValueError(f"{name} must have shape ({N_CONTROL},), got {a.shape}")
    return a if a.flags.writeable else a.copy()  # one array type: one compiled specialisation


class SampleDynamics:
    """Inverse dynamics of one sample at a time, into arrays allocated once.

    ``sd(q, qd, qdd)`` (each (13,), CONTROL_NAMES order) fills and returns :attr:`efforts` (13,)
    (N m, N) and fills :attr:`cloud` (61, 9): per joint of ``model.joint_names`` its point (x y z, m),
    then the force R (N) and moment M (N m) it exerts on its child body, global frame, the
    convention of docs/dynamics.md; and :attr:`tips` (5, 3): the fingertips E of fingers 1-5 (m).
    The arrays are overwritten by the next call; a refused sample (ValueError: non-finite input or
    result, wrong shape; AssemblyError: a loop cannot close) leaves them as they were, so they never
    hold a non-finite number.
    Loads from :meth:`set_loads` apply to every sample until changed.
    """

    def __init__(self, model: Model, loads: Loads | None = None):
        self.model = model
        self._blobs = packed.of(model).blobs
        # the joints' points, then the fingertips E of fingers 1-5
        self._jt = np.array([model.point_index(j.point) for j in model.joints]
                            + [model.point_index(f"finger_{d}_E") for d in range(1, N_FINGERS + 1)], dtype=np.int64)
        nj = len(model.joints)
        self.efforts = np.zeros(N_CONTROL)
        self.cloud = np.zeros((nj, len(CLOUD_COLUMNS)))
        self.tips = np.zeros((N_FINGERS, 3))
        self._lb = np.zeros(3 + 6 * N_FINGERS)  # the loads packed for the kernel: gravity, tip forces, moments
        self.gravity = self._lb[0:3]
        self.tip_force = self._lb[3:18].reshape(N_FINGERS, 3)
        self.tip_moment = self._lb[18:33].reshape(N_FINGERS, 3)
        self.gravity[:] = model.gravity
        self.loads = Loads()
        self.set_loads(loads)

    def set_loads(self, loads: Loads | None) -> None:
        """Gravity (default the model's) and the tip force and moment at each E (N, N m, global frame;
        broadcastable to (5, 3)). Refused by dynamics.check_loads with its message (ValueError), the
        previous loads kept."""
        g, tf, tm = check_loads(self.model.gravity, loads, 1)
        tf = np.zeros((N_FINGERS, 3)) if tf is None else np.broadcast_to(tf, (1, N_FINGERS, 3))[0]
        tm = np.zeros((N_FINGERS, 3)) if tm is None else np.broadcast_to(tm, (1, N_FINGERS, 3))[0]
        self.gravity[:] = g
        self.tip_force[:] = tf
        self.tip_moment[:] = tm
        self.loads = Loads(self.gravity.copy(), self.tip_force.copy(), self.tip_moment.copy())

    def __call__(self, q: npt.ArrayLike, qd: npt.ArrayLike, qdd: npt.ArrayLike) -> np.ndarray:
        return self.of_arrays(_vector(q, "q"), _vector(qd, "qd"), _vector(qdd, "qdd"))

    def of_arrays(self, q: npt.NDArray[np.float64], qd: npt.NDArray[np.float64],
                  qdd: npt.NDArray[np.float64]) -> np.ndarray:
        """As calling it, for arrays already float64, contiguous and writeable (a node's input arrays): no
        conversion, the arrays go to the compiled call as they are. A wrong length is a ValueError."""
        if not len(q) == len(qd) == len(qdd) == N_CONTROL:
            raise ValueError(f"q, qd, qdd must have {N_CONTROL} values, got {len(q)}, {len(qd)}, {len(qdd)}")
        status = _kernel(*self._blobs, q, qd, qdd, self._lb, self._jt, self.efforts, self.cloud, self.tips)
        if status == NOT_FINITE:
            raise ValueError("the inverse dynamics of this sample is not finite (values too large)")
        if status:
            # Rare: let the batch path raise its own error for this input (AssemblyError naming the loop,
            # or the non-finite input).
            efforts(self.model, q, qd, qdd, self.loads)
            raise AssertionError("a sample refused by the kernel was accepted by dynamics.efforts")
        return self.efforts


def _make_kin_kernel(salt: str) -> Callable[..., int]:
    @njit(cache=True)
    def one(fb: F64, ib: I64, cb: C128, q: F64, qd: F64, qdd: F64, tree: I64, js: F64, cloud: F64) -> int:
        if len(salt) == 0:  # never true: it only makes the salt part of the compiled closure
            return -1
        for x in (q, qd, qdd):
            for i in range(x.shape[0]):
                if not math.isfinite(x[i]):
                    return NONFINITE
        fm = unpack(fb, ib, cb)
        ws = for_fm(fm)
        jq, jqd, p, v, a = ws.jq, ws.jqd, ws.p, ws.v, ws.a
        if kinematics_one(fm, ws, q, qd, qdd, True, True):
            return 1
        for k in range(tree.shape[0]):
            if not (math.isfinite(jq[tree[k]]) and math.isfinite(jqd[tree[k]])):
                return NOT_FINITE
        for k in range(p.shape[0]):
            for c in range(3):
                if not (math.isfinite(p[k, c]) and math.isfinite(v[k, c]) and math.isfinite(a[k, c])):
                    return NOT_FINITE
        for k in range(tree.shape[0]):
            js[0, k] = jq[tree[k]]
            js[1, k] = jqd[tree[k]]
        for k in range(p.shape[0]):
            for c in range(3):
                cloud[k, c] = p[k, c]
                cloud[k, 3 + c] = v[k, c]
                cloud[k, 6 + c] = a[k, c]
        return 0

    return one


_kin_kernel = _make_kin_kernel(kernel_salt())


class SampleKinematics:
    """The kinematics of one sample at a time (chapters 4 and 5), in one compiled call into arrays
    allocated once: what the kinematics node publishes.

    ``sk(q, qd, qdd)`` (each (13,), CONTROL_NAMES order) fills :attr:`joints` (2, len(tree)): the value
    and rate of each joint of ``tree`` (indices into ``model.joint_names``), and :attr:`cloud` (points, 9):
    per point of ``model.point_names`` its position, velocity and acceleration (global frame), the rows of
    :func:`handarm_ros.layouts.point_state_rows`. The numbers are :func:`.kinematics.kinematics`'s (the
    same compiled kernel). A refused sample (ValueError: non-finite input or result, wrong shape;
    AssemblyError: a loop cannot close) leaves the arrays as they were, so they never hold a non-finite
    number.
    """

    def __init__(self, model: Model, tree: npt.ArrayLike) -> None:
        self.model = model
        self._blobs = packed.of(model).blobs
        self._tree = np.ascontiguousarray(tree, dtype=np.int64)
        if self._tree.ndim != 1 or not np.all((self._tree >= 0) & (self._tree < len(model.joints))):
            raise ValueError(f"tree must be indices into the model's {len(model.joints)} joints")
        npt = len(model.point_names)
        self.joints = np.zeros((2, len(self._tree)))
        self.cloud = np.zeros((npt, 9))

    def __call__(self, q: npt.ArrayLike, qd: npt.ArrayLike, qdd: npt.ArrayLike) -> np.ndarray:
        return self.of_arrays(_vector(q, "q"), _vector(qd, "qd"), _vector(qdd, "qdd"))

    def of_arrays(self, q: npt.NDArray[np.float64], qd: npt.NDArray[np.float64],
                  qdd: npt.NDArray[np.float64]) -> np.ndarray:
        """As calling it, for arrays already float64, contiguous and writeable (a node's input arrays): no
        conversion, the arrays go to the compiled call as they are. A wrong length is a ValueError."""
        if not len(q) == len(qd) == len(qdd) == N_CONTROL:
            raise ValueError(f"q, qd, qdd must have {N_CONTROL} values, got {len(q)}, {len(qd)}, {len(qdd)}")
        status = _kin_kernel(*self._blobs, q, qd, qdd, self._tree, self.joints, self.cloud)
        if status == NOT_FINITE:
            raise ValueError("the kinematics of this state is not finite (values too large)")
        if status:
            # Rare: the batch path raises its own error for this input (AssemblyError naming the loop, or
            # the non-finite input).
            fast.kinematics_batch(self.model, q, qd, qdd)
            raise AssertionError("a sample refused by the kernel was accepted by kinematics")
        return self.cloud


def _make_load_kernel(salt: str) -> Callable[..., int]:
    @njit(cache=True)
    def update(effort_in: F64, rate_in: F64, effort: F64, rate: F64, servo: BOOL, rating: F64, speed_rating: F64,
               limit: float, load: F64, speed: F64, envelope: F64, worst: F64, exceeds: BOOL) -> int:
        if len(salt) == 0:  # never true: it only makes the salt part of the compiled closure
            return -1
        mask = 0
        for i in range(effort.shape[0]):
            effort[i] = effort_in[i]
            rate[i] = rate_in[i]
            w = abs(rate[i])
            load[i] = abs(effort[i]) / rating[i]
            speed[i] = w / speed_rating[i]
            m = max(load[i], speed[i])
            if servo[i]:  # the servos' torque-speed ratio by the rule sizing applies (core.drive)
                envelope[i] = envelope_ratio(rating[i], speed_rating[i], effort[i], w)
                m = max(m, envelope[i])
            worst[i] = m
            exceeds[i] = m > limit
            if exceeds[i]:
                mask |= 1 << i
        return mask

    return update


# drive.py's envelope_ratio is inlined: its source is part of the cache key (kernel_salt)
_load_kernel = _make_load_kernel(kernel_salt())


class ActuatorLoad:
    """Each actuator's effort and speed against its ratings, one sample at a time.

    The rule of :mod:`.rating` (the one :func:`handarm_ros.sizing.size_actuators` reports a scenario by),
    applied to the current sample: ``load`` = |effort| / rating (servos: stall torque, linear actuators:
    nominal force), ``speed`` = |rate| / rated speed (no-load speed, nominal speed), and for servos
    ``envelope`` = |torque| / the torque the servo's DC motor can give at |rate|, the upper line of
    :meth:`.actuators.ServoModel.envelope`, stall x (1 - |w| / w0) (inf where nothing is left; NaN for
    linear actuators, which are not rated by their force-speed line). An actuator exceeds when any ratio is
    above :data:`.rating.LIMIT`. Ratings at the nominal supply voltage.
    """

    def __init__(self, model: Model) -> None:
        self.ratings = ratings(model)
        arrays = rating_arrays(self.ratings)
        self.names = CONTROL_NAMES
        self.servo = arrays.servo
        self.rating = arrays.effort
        self.speed_rating = arrays.speed
        self.units = tuple(r.units for r in self.ratings)
        self.effort = np.zeros(N_CONTROL)
        self.rate = np.zeros(N_CONTROL)
        self.load = np.zeros(N_CONTROL)
        self.speed = np.zeros(N_CONTROL)
        self.envelope = np.where(self.servo, 0.0, np.nan)
        self.worst = np.zeros(N_CONTROL)
        self.exceeds = np.zeros(N_CONTROL, dtype=bool)
        self.exceeds_mask = 0  # bit i set: actuator i exceeds (a change of the set is one int comparison)

    def update(self, efforts: npt.ArrayLike, rates: npt.ArrayLike) -> npt.NDArray[np.bool_]:
        """The ratios of this sample (efforts (13,) N m / N, rates (13,) rad/s / m/s); returns
        :attr:`exceeds` (13,) bool."""
        e = np.ascontiguousarray(efforts, dtype=np.float64)
        w = np.ascontiguousarray(rates, dtype=np.float64)
        if not e.shape == w.shape == (N_CONTROL,):
            raise ValueError(f"efforts and rates must have shape ({N_CONTROL},), got {e.shape}, {w.shape}")
        self.of_arrays(e, w)
        return self.exceeds

    def of_arrays(self, efforts: npt.NDArray[np.float64], rates: npt.NDArray[np.float64]) -> int:
        """As :meth:`update`, for float64 arrays of 13 (a node's own, passed as they are to the compiled
        call); returns :attr:`exceeds_mask`."""
        if not len(efforts) == len(rates) == N_CONTROL:
            raise ValueError(f"efforts and rates must have {N_CONTROL} values, got {len(efforts)}, {len(rates)}")
        self.exceeds_mask = _load_kernel(efforts, rates, self.effort, self.rate, self.servo, self.rating,
                                         self.speed_rating, LIMIT, self.load, self.speed, self.envelope, self.worst,
                                         self.exceeds)
        return self.exceeds_mask

    def limited_by(self, i: int) -> str:
        """The check with the worst ratio of actuator i: 'effort', 'speed' or 'torque-speed' (sizing's names)."""
        ratios = {"effort": self.load[i], "speed": self.speed[i]}
        if self.servo[i]:
            ratios["torque-speed"] = self.envelope[i]
        return max(ratios, key=lambda k: ratios[k])
