"""Playing motions against a clock: what the trajectory generator publishes.

ROS-free. Three pieces, each a thin layer over :mod:`.motion` (the laws (4.1)
and (4.2) are its own; :func:`_sample_interval` restates them for one scalar time,
compiled, and the tests hold it to ``Motion.evaluate`` within 1e-12):

* :class:`MotionSampler`: one sample of a :class:`~.motion.Motion` at a
  time, equal to ``Motion.evaluate`` (the same laws on the same numbers)
  but cheaper, because the segment of every parameter for each interval
  between waypoints is looked up once, in advance, and the 13 parameters are
  evaluated in one compiled loop instead of thirteen numpy calls.
* :func:`reversed_motion` (time reversal, for forth-and-back play) and
  :func:`goal_motion` (waypoints of any subset of the 13 parameters, from the
  current position, as a Motion of the same laws).
* :class:`Playback`: which motion plays and where, as a function of the
  clock (integer nanoseconds, whatever clock the caller has: wall, steady or
  simulated). The motion time advances with the clock, never with the number
  of samples taken, so a late sample does not slow the motion.
"""
from __future__ import annotations

import bisect
import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt
from numba import njit

from .actuators import ServoModel, actuator_models
from .errors import MotionError
from .model import CONTROL_NAMES, N_CONTROL, Model
from .motion import LINEAR, SMOOTH, Motion, ParameterLaw

NONE, FORTH_BACK, REPEAT = "none", "forth_back", "repeat"
LOOPS = (NONE, FORTH_BACK, REPEAT)
PLAYING, GOAL, HOLDING = "playing", "goal", "holding"
SCENARIO_SOURCE, GOAL_SOURCE = "scenario", "goal"

# Range check tolerance, the one of motion.check_motion_in_range.
RANGE_TOL = 1e-12


# --------------------------------------------------------------------------- sampling


def _copies(xs: tuple[np.ndarray, np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """New arrays of q, qd, qdd: the caller may keep (and change) them."""
    q, qd, qdd = xs
    return q.copy(), qd.copy(), qdd.copy()


class MotionSampler:
    """``sample(t)`` = ``motion.evaluate(t)`` for one scalar t, (13,) arrays.

    The waypoint times of all parameters, merged, cut the time axis into
    intervals; on each interval every parameter is inside one segment of its
    own law or holds (before its first or after its last waypoint). The
    table of those segments is built once. A parameter that holds is a (4.1)
    or (4.2) segment between equal values, which the law functions evaluate
    to exactly that value at zero rate. At a waypoint time itself, where
    ``evaluate`` closes a parameter's last segment (the linear law's speed is
    still v there), the sample is ``evaluate``'s own, precomputed.
    """

    def __init__(self, motion: Motion) -> None:
        self.motion = motion
        laws = motion.laws
        b = np.unique(np.concatenate([np.asarray(law.times, float) for law in laws]))
        self._b = b.tolist()  # bisect on a list is the cheapest scalar lookup
        self._at = motion.evaluate(b)  # samples at the breakpoints, (nb, 13) each
        q_before, _, _ = motion.evaluate(b[0] - 1.0)
        q_after, _, _ = motion.evaluate(b[-1] + 1.0)
        zero = np.zeros(N_CONTROL)
        self._before = (q_before, zero, zero)
        self._after = (q_after, zero, zero)
        nb = b.size
        t1 = np.repeat(b[:-1, None], N_CONTROL, 1)
        t2 = np.repeat(b[1:, None], N_CONTROL, 1)
        f1 = np.zeros((max(nb - 1, 0), N_CONTROL))
        f2 = np.zeros_like(f1)
        mid = 0.5 * (b[:-1] + b[1:])
        for i, law in enumerate(laws):
            tk, fk = np.asarray(law.times, float), np.asarray(law.values, float)
            hold, _, _ = law.evaluate(mid)  # the value where the parameter holds
            for j in range(nb - 1):
                if tk.size >= 2 and tk[0] <= b[j] and b[j + 1] <= tk[-1]:
                    k = min(int(np.searchsorted(tk, b[j], side="right")) - 1, tk.size - 2)
                    t1[j, i], t2[j, i], f1[j, i], f2[j, i] = tk[k], tk[k + 1], fk[k], fk[k + 1]
                else:
                    f1[j, i] = f2[j, i] = hold[j]
        # per interval and parameter: t1, t2, f1, f2 and (4.2)'s speed, computed as Motion.evaluate does,
        # (f2 - f1) / (t2 - t1) (used for the linear ones only)
        with np.errstate(divide="ignore", invalid="ignore"):
            speed = (f2 - f1) / (t2 - t1)
        self._tab = np.ascontiguousarray(np.stack([t1, t2, f1, f2, speed], axis=1))  # (intervals, 5, 13)
        self._is_linear = np.array([law.law == LINEAR for law in laws])
        if nb >= 2:  # the compiled sampler loads (or compiles) at construction, not at the first sample
            _sample_interval(float(b[0]), self._tab[0], self._is_linear, np.empty((3, N_CONTROL)))

    @property
    def t_start(self) -> float:
        return self._b[0]

    @property
    def t_end(self) -> float:
        return self._b[-1]

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q, qd, qdd (13,) at motion time t (new arrays, the caller may keep them)."""
        b = self._b
        if t < b[0]:
            return _copies(self._before)
        if t > b[-1]:
            return _copies(self._after)
        j = bisect.bisect_right(b, t) - 1
        if b[j] == t:
            return tuple(x[j].copy() for x in self._at)
        out = np.empty((3, N_CONTROL))
        _sample_interval(float(t), self._tab[j], self._is_linear, out)
        return out[0], out[1], out[2]


@njit(cache=True)
def _sample_interval(t: float, tab: np.ndarray, linear: np.ndarray, out: np.ndarray) -> None:
    """q, qd, qdd (out (3, 13)) at t inside one interval of the table (tab (5, 13): t1, t2, f1, f2, speed):
    motion.smooth_law (4.1) and motion.linear_law (4.2) for one scalar t, one parameter at a time (13
    numpy calls on 13 numbers cost more than this loop)."""
    two_pi = 2.0 * math.pi
    for i in range(out.shape[1]):
        t1, t2, f1, f2 = tab[0, i], tab[1, i], tab[2, i], tab[3, i]
        if linear[i]:
            v = tab[4, i]
            out[0, i] = v * (t - t1) + f1
            out[1, i] = v
            out[2, i] = 0.0
        else:
            T = t2 - t1
            tau = (t - t1) / T
            df = f2 - f1
            out[0, i] = f1 + df * (tau - math.sin(two_pi * tau) / two_pi)
            out[1, i] = df / T * (1.0 - math.cos(two_pi * tau))
            out[2, i] = df / (T * T) * two_pi * math.sin(two_pi * tau)


# --------------------------------------------------------------------------- motions


def reversed_motion(motion: Motion) -> Motion:
    """The motion played backwards over [t_start, t_end]: its q(t_start + t_end - t).

    Mirrored waypoints under the same laws: (4.1) from f1 to f2 run backwards
    is (4.1) from f2 to f1 (tau -> 1 - tau maps tau - sin(2 pi tau) / 2 pi to
    1 - that), and (4.2) is (4.2) at -v. So the reversal is exact, its
    velocity is -qd(t_start + t_end - t) and its acceleration +qdd(...).
    """
    c = motion.t_start + motion.t_end
    laws = tuple(ParameterLaw(law.name, law.law, c - np.asarray(law.times, float)[::-1],
                              np.asarray(law.values, float)[::-1].copy()) for law in motion.laws)
    return Motion(laws, name=f"{motion.name} (reversed)")


def goal_motion(q0: npt.ArrayLike, joints: Sequence[int] | npt.NDArray[np.intp], times: npt.ArrayLike,
                values: npt.ArrayLike, law: str, name: str = "goal") -> Motion:
    """A goal as a Motion starting at time 0 from ``q0`` (13,).

    ``joints``: indices (into CONTROL_NAMES) of the k parameters the goal
    moves; ``times`` (n,) its waypoint times after the start, > 0 and
    strictly increasing; ``values`` (n, k) the waypoints. Each moved
    parameter goes from q0 through its waypoints by ``law`` ('smooth': (4.1)
    between consecutive waypoints, at rest at each; 'linear': (4.2), constant
    speed on each segment); every other parameter holds its q0.
    """
    if law not in (SMOOTH, LINEAR):
        raise MotionError(f"goal law must be '{SMOOTH}' or '{LINEAR}', got {law!r}")
    q0 = np.asarray(q0, dtype=float)
    if q0.shape != (N_CONTROL,) or not np.all(np.isfinite(q0)):
        raise MotionError(f"the start of a goal needs {N_CONTROL} finite values")
    joints = [int(i) for i in joints]
    times = np.asarray(times, dtype=float)
    values = np.asarray(values, dtype=float)
    if not joints:
        raise MotionError("the goal names no joint")
    if times.ndim != 1 or times.size == 0:
        raise MotionError("the goal has no waypoint")
    if values.shape != (times.size, len(joints)):
        raise MotionError(f"the goal needs {times.size} x {len(joints)} waypoint values, got shape {values.shape}")
    if any(i < 0 or i >= N_CONTROL for i in joints) or len(set(joints)) != len(joints):
        raise MotionError(f"goal joints must be distinct indices 0..{N_CONTROL - 1}, got {joints}")
    if not np.all(np.isfinite(times)):
        raise MotionError("goal waypoint times must be finite")
    bad = ~np.isfinite(values)
    if bad.any():
        n, k = np.argwhere(bad)[0]
        raise MotionError(f"waypoint {n} of {CONTROL_NAMES[joints[k]]} is {values[n, k]!r}, not a finite number")
    if times[0] <= 0.0:
        raise MotionError(f"waypoint 0 is at time_from_start {times[0]:.9g} s; it must be after the start (> 0)")
    steps = np.diff(times)
    if np.any(steps <= 0.0):
        n = int(np.argmax(steps <= 0.0)) + 1
        raise MotionError(f"waypoint times must increase strictly: waypoint {n} at {times[n]:.9g} s "
                          f"follows {times[n - 1]:.9g} s")
    column = {j: c for c, j in enumerate(joints)}
    tk = np.concatenate([[0.0], times])
    laws = []
    for i, nm in enumerate(CONTROL_NAMES):
        if i in column:
            laws.append(ParameterLaw(nm, law, tk, np.concatenate([[q0[i]], values[:, column[i]]])))
        else:
            laws.append(ParameterLaw(nm, SMOOTH, np.array([0.0]), np.array([q0[i]])))
    return Motion(tuple(laws), name=name)


def check_in_range(motion: Motion, model: Model) -> None:
    """Refuse (MotionError / ConfigError) a motion that leaves ``model.admissible_ranges``.

    Exact: (4.1) and (4.2) are monotone on each segment, so every parameter's
    extremes are at its waypoints (the argument of motion.check_motion_in_range):
    nothing is sampled, however long the goal.
    """
    ranges = model.admissible_ranges
    for i, law in enumerate(motion.laws):
        lo, hi = ranges[i]
        vals = np.asarray(law.values, float)
        bad = (vals < lo - RANGE_TOL) | (vals > hi + RANGE_TOL)
        if bad.any():
            k = int(np.argmax(bad))
            raise MotionError(f"{law.name} would reach {vals[k]:.6g} at t = {float(law.times[k]):.6g} s, "
                              f"outside its range [{lo:.6g}, {hi:.6g}]")


def no_load_speeds(model: Model, servo_voltage: float | None = None, linear_voltage: float | None = None) -> np.ndarray:
    """Each actuator's no-load speed (13,) at its bus voltage (rad/s; m/s), the nominal voltage for None:
    the fastest it moves unloaded (actuators.py: both ~ V). A voltage outside an actuator's
    voltage_range raises ValueError."""
    out = np.empty(N_CONTROL)
    for i, a in enumerate(actuator_models(model)):
        out[i] = a.limits(servo_voltage if isinstance(a, ServoModel) else linear_voltage)[1]
    return out


# peak speed of one segment over |dq| / T: (4.1)'s derivative dq/T (1 - cos 2 pi tau) peaks at 2 dq/T
# (tau = 1/2); (4.2) runs at dq/T throughout
PEAK_OVER_MEAN = {SMOOTH: 2.0, LINEAR: 1.0}
SPEED_TOL = 1e-9  # relative: a goal at exactly the no-load speed (as the thesis drives its rods) is taken


def check_speed(motion: Motion, speeds: np.ndarray | Sequence[float], model_kinds: Sequence[str] | None = None) -> None:
    """Refuse (MotionError) a motion whose segment asks more than an actuator's no-load speed
    ``speeds`` (13,): the actuator could not follow it, however light its load. Exact: the peak
    speed of each segment in closed form (PEAK_OVER_MEAN). ``model_kinds``: each actuator's kind
    ("servo", "linear"), for the unit in the reason (default: the 8 servos then the 5 rods)."""
    kinds = model_kinds or ["servo"] * (N_CONTROL - 5) + ["linear"] * 5
    for i, law in enumerate(motion.laws):
        t = np.asarray(law.times, float)
        if t.size < 2:
            continue
        dq = np.abs(np.diff(np.asarray(law.values, float)))
        peak = PEAK_OVER_MEAN[law.law] * dq / np.diff(t)
        k = int(np.argmax(peak))
        if peak[k] > speeds[i] * (1.0 + SPEED_TOL):
            unit = "m/s" if kinds[i] == "linear" else "rad/s"
            raise MotionError(
                f"{law.name} would move {dq[k]:.6g} in {t[k + 1] - t[k]:.6g} s (segment {k}, peak speed "
                f"{peak[k]:.6g} {unit} by the {law.law} law), over its no-load speed {speeds[i]:.6g} {unit} at "
                f"its bus voltage: give that waypoint a later time_from_start (at least "
                f"{PEAK_OVER_MEAN[law.law] * dq[k] / speeds[i]:.6g} s for this segment)")


# --------------------------------------------------------------------------- playback


class Playback:
    """What plays, and where it is, at clock time ``now_ns`` (int nanoseconds).

    The *source* is the configured motion (the scenario, played by ``loop``)
    or the last accepted goal. It is running or held: while held the output
    is the source's position at the held time, at rest (qd = qdd = 0).

    * ``start``: run the source from the time it was held at (resume). The
      position is continuous; the velocity steps from 0 to the source's.
    * ``stop``: hold the current position at rest (velocity steps to 0).
    * ``reset``: the scenario from its beginning: a jump to its first point,
      played at once if running, else held there until ``start``.
    * ``goal``: a goal from the current position (no jump), played at once.

    Loops of the scenario, with D = t_end - t_start:

    * 'none': played once, then its last point is held at rest.
    * 'forth_back': forth over D, then back over D (q(t_start + t_end - t),
      -qd, qdd), and again. A parameter at rest at both ends ((4.1)) is
      continuous in q, qd and qdd at each turnaround; one moving at constant
      speed ((4.2), the thesis' fingers) reverses its speed at once there: a
      step of -2 v (finger 1: -12.75 -> +12.75 mm/s; fingers 2-5: +15 ->
      -15 mm/s), position still continuous.
    * 'repeat': forth over D, again and again: a jump back to the first point
      at each restart, unless the scenario ends where it starts.

    A clock that goes backwards (a simulated clock reset) does not run the
    motion backwards: the motion time resumes from where it was.
    """

    def __init__(self, motion: Motion, loop: str = NONE) -> None:
        if loop not in LOOPS:
            raise MotionError(f"loop must be one of {', '.join(LOOPS)}, got {loop!r}")
        self.scenario = motion
        self.loop = loop
        self._forth = MotionSampler(motion)
        self._back = MotionSampler(reversed_motion(motion)) if loop == FORTH_BACK else None
        self._goal: MotionSampler | None = None
        self.source = SCENARIO_SOURCE
        self.running = False
        self.origin_ns = 0  # clock time of elapsed 0 of the source, while running
        self._held(0)  # sets _held_ns (elapsed of the source while held) and _hold
        self._last_now: int | None = None

    # -------------------------------------------------------------- time maps

    @property
    def duration(self) -> float:
        """Length of one pass of the source (s)."""
        s = self._goal if self.source == GOAL_SOURCE else self._forth
        assert s is not None  # the goal source is chosen only with a goal
        return s.t_end - s.t_start

    def elapsed_ns(self, now_ns: int) -> int:
        """Clock time the source has run (ns)."""
        return int(now_ns) - self.origin_ns if self.running else self._held_ns

    def motion_time(self, now_ns: int) -> float:
        """Time in the source's motion at ``now_ns`` (s), after the loop's mapping
        (while playing back, the time of the forward motion being retraced)."""
        _, t, back = self._map(self.elapsed_ns(now_ns))
        return self._forth.t_start + self._forth.t_end - t if back else t

    def backwards(self, now_ns: int) -> bool:
        """Whether the scenario is being played back (loop 'forth_back')."""
        return self._map(self.elapsed_ns(now_ns))[2]

    def ended(self, now_ns: int) -> bool:
        """Nothing left to play: a goal, or a scenario with loop 'none', past its end."""
        looping = self.source == SCENARIO_SOURCE and self.loop != NONE and self.duration > 0.0
        return not looping and self.elapsed_ns(now_ns) * 1e-9 >= self.duration

    def state(self, now_ns: int) -> str:
        if not self.running or self.ended(now_ns):
            return HOLDING
        return GOAL if self.source == GOAL_SOURCE else PLAYING

    def _map(self, elapsed_ns: int) -> tuple[MotionSampler, float, bool]:
        """(sampler, its motion time, played back?) for ``elapsed_ns`` of the source."""
        e = elapsed_ns * 1e-9
        if self.source == GOAL_SOURCE:
            assert self._goal is not None  # the goal source is chosen only with a goal
            return self._goal, self._goal.t_start + e, False
        f = self._forth
        d = f.t_end - f.t_start
        if self.loop == NONE or d <= 0.0:
            return f, f.t_start + e, False
        if self.loop == REPEAT:
            return f, f.t_start + math.fmod(e, d), False
        p = math.fmod(e, 2.0 * d)
        if p < d:
            return f, f.t_start + p, False
        assert self._back is not None  # made for loop forth_back, the only loop left here
        return self._back, f.t_start + (p - d), True

    def _sample_source(self, elapsed_ns: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        sampler, t, _ = self._map(elapsed_ns)
        return sampler.sample(t)

    # -------------------------------------------------------------- sampling

    def sample(self, now_ns: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q, qd, qdd (13,) of the set-point at clock time ``now_ns``."""
        now_ns = int(now_ns)
        if self._last_now is not None and now_ns < self._last_now and self.running:
            self.origin_ns += now_ns - self._last_now  # the clock went back: resume, do not rewind
        self._last_now = now_ns
        if not self.running:
            return _copies(self._hold)
        return self._sample_source(now_ns - self.origin_ns)

    def position(self, now_ns: int) -> np.ndarray:
        return self.sample(now_ns)[0]

    # -------------------------------------------------------------- commands

    def _held(self, elapsed_ns: int) -> None:
        q, _, _ = self._sample_source(elapsed_ns)
        self._held_ns = elapsed_ns
        self._hold = (q, np.zeros(N_CONTROL), np.zeros(N_CONTROL))

    def _what(self) -> str:
        return "the goal" if self.source == GOAL_SOURCE else f"the scenario (loop {self.loop})"

    def start(self, now_ns: int) -> tuple[bool, str]:
        now_ns = int(now_ns)
        if self.ended(now_ns):
            return False, (f"{self._what()} has ended; holding its last point (~/reset plays the scenario "
                           f"again, a goal moves from here)")
        if self.running:
            return True, f"already playing {self._what()}"
        self.origin_ns = now_ns - self._held_ns
        self.running = True
        self._last_now = now_ns
        return True, f"playing {self._what()} from t = {self.motion_time(now_ns):.6g} s"

    def stop(self, now_ns: int) -> tuple[bool, str]:
        now_ns = int(now_ns)
        if not self.running:
            return True, f"already holding, {self._what()} at t = {self.motion_time(now_ns):.6g} s"
        self.sample(now_ns)  # applies a clock jump, if any
        self._held(now_ns - self.origin_ns)
        self.running = False
        return True, f"holding at rest, {self._what()} at t = {self.motion_time(now_ns):.6g} s"

    def reset(self, now_ns: int) -> tuple[bool, str]:
        now_ns = int(now_ns)
        self.source = SCENARIO_SOURCE
        self._goal = None
        self._held(0)
        self.origin_ns = now_ns
        self._last_now = now_ns
        if self.running:
            return True, "back to the start of the scenario (a jump to its first point), playing"
        return True, "back to the start of the scenario (a jump to its first point), held there until ~/start"

    def goal(self, now_ns: int, joints: Sequence[int] | npt.NDArray[np.intp], times: npt.ArrayLike,
             values: npt.ArrayLike, law: str, model: Model,
             speeds: np.ndarray | Sequence[float] | None = None) -> Motion:
        """Accept a goal (see :func:`goal_motion`) from the current position and play it at once.

        Raises MotionError / ConfigError with the reason, the playback
        unchanged, for a goal that is ill-formed or leaves
        ``model.admissible_ranges`` or asks more than the no-load ``speeds`` (13,; default those of
        :func:`no_load_speeds` at the nominal voltages). The position is continuous; the velocity
        steps to the goal's start value (0 for 'smooth', the first segment's
        speed for 'linear'), the parameters not in the goal stop where they are.
        """
        now_ns = int(now_ns)
        q0 = self.position(now_ns)
        motion = goal_motion(q0, joints, times, values, law)
        check_in_range(motion, model)
        check_speed(motion, no_load_speeds(model) if speeds is None else speeds,
                    [a.kind for a in model.actuators])
        self._goal = MotionSampler(motion)
        self.source = GOAL_SOURCE
        self.running = True
        self.origin_ns = now_ns
        self._held_ns = 0
        self._last_now = now_ns
        return motion
