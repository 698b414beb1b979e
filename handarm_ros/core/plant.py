"""The simulated hardware: a fixed-step, real-time plant of the 13 actuators
driving the robot (ROS-free; the hardware_sim node steps it).

Two fidelities:

* ``coupled`` (default): the 13 actuators' drive law (``core.drive``, the one
  the models of ``core.actuators`` run) gives the efforts for the current
  commands at the current state and supply voltages, and the direct dynamics
  of chapter 7 gives the accelerations, A(q) qdd + D(q, qd) = Q with A from
  the body Jacobians, D by one inverse dynamics at qdd = 0 (7.22) and qdd by
  (7.17)-(7.20) (``core.eom_kernel``, the assembly ``simulate`` uses). A servo
  too weak for its load sags and lags (servo 2 cannot hold the extended arm).
* ``kinematic``: each actuator model's ``step(position, command, load, dt,
  voltage)``, the load being the inverse dynamics (compiled kernels) at the current
  state with the command's acceleration: the motion each actuator can deliver,
  without the robot's dynamics.

Integration (coupled): explicit midpoint (RK2) at the fixed step DT = 1 ms,
chosen by measurement against the reference of ``handarm simulate --coupled``
(core.direct.simulate with coupled_efforts, LSODA) on the thesis scenario:
``bench/bench_plant.py`` prints each method's error at each step and its cost,
docs/actuators.md ("The plant of the simulated hardware") discusses them. The
reasons: a 1 kHz set-point held over its step lags the command by dt / 2 on
average, whatever the method, and RK2's own error at 1 ms is well below that
lag at two evaluations of A and D per step (RK4 takes four for no visible
gain); the semi-implicit Euler and an RK4 step holding A over the step are
first order. Stability: ``stable_substeps`` adds substeps when the fastest
modes of the linearised drive (the motors' damping T_s / w_0 and position
loops over A) would put dt |lambda| above STABILITY (a model without rotor
inertia needs many).

A step is one compiled call (``core.plant_kernel.coupled_step``: the
equations of motion of ``core.eom_kernel``, the drive, Cholesky), the only
step; a step it refuses raises the PlantError that names why. The same step
in Python is the tests' oracle (test/_plant_oracle.py). ``efforts_fn`` (the
inverse dynamics of the load) serves the kinematic mode.

The states of a step are refused (PlantError, state kept) if anything in them
is not finite or the linkages cannot assemble there.

Commands (per actuator, any subset):

* position: clamped to the admissible range (servo range, finger usable
  stroke), the clamp reported; the controller of the actuator model follows it
  (one compiled pass a command, ``core.plant_commands``: a set-point each ms).
  A rod commanded to a stroke end is driven by polarity onto its limit switch
  (rather than stopping within its deadband, 0.1 mm short).
* velocity: the servos take position pulses and the rods' controller a
  position, so a velocity command moves the position target at that speed
  (target += v dt each step), never more than the drive's saturation error
  (no-load speed / loop gain: 0.22 rad, 0.3 mm) plus one step's travel ahead
  of the measured position, so that a command the actuator cannot follow
  does not wind up; in steady state the actuator runs at v with the loop's
  lag v / gain.
* effort (coupled only): the torque or force asked of the motor, clipped to
  its DC-motor envelope at the current speed and voltage.

Faults and supply: power cut (servo: shorted-motor braking -T_s w / w_0, the
gears back-drive; rod: the same braking behind 100 kg of reflected rotor
inertia, the model's stand-in for a self-locking lead screw; in the
kinematic mode the unpowered rod holds, ``drive(polarity 0)``, and the servo
is back-driven at the speed where the braking balances its load); a stalled
actuator (jammed: it does not move, its parameter is locked in the dynamics);
a frozen sensor (its measurement is held); per-bus voltages (servos,
linear actuators; each model's ``voltage_range``). The rods' limit switches cut
the power at the stroke ends (``LinearActuatorModel.drive``); every parameter
stops inelastically at its admissible range.
"""
from __future__ import annotations

from collections import deque
from collections.abc import Callable, Sequence
from typing import NoReturn

import numpy as np
import numpy.typing as npt

from . import drive, packed, plant_commands as pc, plant_params, plant_kernel as pk
from .fast import as_f64, load_arrays
from .actuators import LinearActuatorModel, ServoModel, Status, actuator_models
from .eom import mass_matrix_and_bias
from .dynamics import Loads
from .dynamics import efforts as id_efforts  # not `dynamics`: the plant takes a parameter of that name
from .errors import AssemblyError, DynamicsError, HandarmError, PlantError
from .model import CONTROL_NAMES, N_CONTROL, Model

DT = 1e-3  # s, the fixed step (chosen by measurement: module docstring)
METHOD = "rk2"
METHODS = ("euler", "rk2", "rk4")
DYNAMICS = ("coupled", "kinematic")
POSITION, VELOCITY, EFFORT = 0, 1, 2
assert pk.EFFORT == EFFORT and (pc.POSITION, pc.VELOCITY) == (POSITION, VELOCITY)
SHAPE = (N_CONTROL,)
MODES = ("position", "velocity", "effort")
FAULTED = "faulted"
BUSES = ("servo", "linear")

# Stability margin of the fixed step on the linearised drive: substeps are
# added so that dt |lambda| stays below this (RK4's real-axis limit is 2.79,
# the semi-implicit Euler's 2; half of it leaves room for A(q) changing).
STABILITY = 1.0

# the inverse dynamics of the load in the kinematic mode: (model, q, qd, qdd (N, 13), loads) -> (N, 13)
EffortsFn = Callable[[Model, np.ndarray, np.ndarray, np.ndarray, Loads | None], np.ndarray]


class Plant:
    """The 13 actuators and the robot they drive, stepped at a fixed dt.

    State: ``t`` (s), ``q``, ``qd`` (13,) in CONTROL_NAMES order (rad, m).
    ``effort`` is what each actuator exerts at that state (N m, N).
    ``compiled`` (default True): a coupled step is one compiled call (core.plant_kernel); False steps by
    the reference path in Python (the same numbers to rounding, at a higher cost).
    """

    def __init__(self, model: Model, *, dynamics: str = "coupled", q0: npt.ArrayLike | None = None,
                 qd0: npt.ArrayLike | None = None, dt: float = DT, method: str = METHOD,
                 servo_voltage: float | None = None, linear_voltage: float | None = None,
                 loads: Loads | None = None, efforts_fn: EffortsFn | None = None, powered: bool = True) -> None:
        if dynamics not in DYNAMICS:
            raise ValueError(f"dynamics must be one of {', '.join(DYNAMICS)}, got {dynamics!r}")
        if method not in METHODS:
            raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
        if not (np.isfinite(dt) and 0.0 < dt <= 0.1):
            raise ValueError(f"dt must be a number of seconds in (0, 0.1], got {dt!r}")
        self.model = model
        self.dynamics = dynamics
        self.method = method
        self.dt = float(dt)
        self.loads = loads
        self.efforts_fn = efforts_fn or id_efforts
        self.actuators = actuator_models(model)
        self.is_servo = np.array([a.kind == "servo" for a in model.actuators])
        self.range = np.array(model.admissible_ranges, dtype=float)  # hard stops, command clamp (13, 2), C order
        acts = self.actuators
        # the actuators' parameters as one block for the compiled step (plant_kernel's rows); the named
        # attributes are views of its rows
        self._par = np.zeros((pk.N_PAR, N_CONTROL))
        (self._ts, self._w0, self._clo, self._chi, self._gain, self._deadband, self._lo,
         self._hi) = (self._par[r] for r in (pk.TS, pk.W0, pk.CLO, pk.CHI, pk.GAIN, pk.DEADBAND, pk.LO, pk.HI))
        self._lo[:], self._hi[:] = self.range[:, 0], self.range[:, 1]
        # the controllers' own clip (servo range, the rod's whole stroke), as in actuators.py
        self._clo[:] = [a.lower if isinstance(a, ServoModel) else 0.0 for a in acts]
        self._chi[:] = [a.upper if isinstance(a, ServoModel) else a.stroke for a in acts]
        self._gain[:] = [a.gain for a in acts]
        self._deadband[:] = [a.deadband for a in acts]
        self._linear = ~self.is_servo
        self._par[pk.LINEAR] = self._linear
        self.voltage = np.array([a.nominal_voltage for a in acts], dtype=float)
        pkd = packed.of(model)
        self._blobs = pkd.blobs
        # the loads as the compiled step takes them (fast.load_arrays: C-contiguous, read-only float64)
        self._gravity = pkd.gravity
        self._no_tip = pkd.zero_tips[0]
        self.set_voltage("servo", self.voltage[self.is_servo][0] if servo_voltage is None else servo_voltage)
        self.set_voltage("linear", self.voltage[self._linear][0] if linear_voltage is None else linear_voltage)

        q = np.array(self.range.mean(axis=1) if q0 is None else q0, dtype=float)
        qd = np.zeros(N_CONTROL) if qd0 is None else np.array(qd0, dtype=float)
        if q.shape != (N_CONTROL,) or qd.shape != (N_CONTROL,) or not (np.all(np.isfinite(q))
                                                                       and np.all(np.isfinite(qd))):
            raise ValueError("q0 and qd0 must be 13 finite numbers")
        lo, hi = self.range[:, 0], self.range[:, 1]
        if np.any(q < lo - 1e-12) or np.any(q > hi + 1e-12):
            k = int(np.argmax((q < lo - 1e-12) | (q > hi + 1e-12)))
            raise ValueError(f"q0 of {CONTROL_NAMES[k]} = {q[k]:.6g} is outside its admissible range "
                             f"[{lo[k]:.6g}, {hi[k]:.6g}]")
        self.t = 0.0
        self.q = np.clip(q, lo, hi)
        self.qd = qd
        self.powered = bool(powered)
        self.stalled = np.zeros(N_CONTROL, bool)
        self.frozen = np.zeros(N_CONTROL, bool)
        self._any_frozen = False  # some sensor is frozen (set_frozen, frozen's only writer, keeps it)
        self.mode = np.full(N_CONTROL, POSITION, dtype=np.int64)
        self._any_velocity = False  # some mode is VELOCITY
        self._all = np.ones(N_CONTROL, bool)  # the mask of "all" (never written)
        self._no_qdd = np.zeros(N_CONTROL)  # a position command's acceleration when none is given (never written)
        # the position commands as one block for the compiled command (plant_commands' rows), the named
        # attributes views of its rows, written in place only
        self._cmd = np.zeros((pc.N_CMD, N_CONTROL))
        self.command, self.target, self.qdd_command = (self._cmd[r] for r in (pc.COMMAND, pc.TARGET, pc.QDD))
        self.command[:] = self.q  # as given (position mode), for the status
        self.target[:] = self.q  # position the controller drives to (clamped)
        # (qdd_command: kinematic mode, the command's acceleration, for the load)
        self.clamped = np.zeros(N_CONTROL, bool)
        self.velocity_command = np.zeros(N_CONTROL)
        self.effort_command = np.zeros(N_CONTROL)
        self.command_position(self.q)  # compiled (or loaded from numba's cache) now, not at the first command
        self.out_of_range(self.q)
        self.steps = 0
        self._step_status = [Status.OK] * N_CONTROL  # kinematic mode
        # coupled mode: the rods whose limit switch has cut the power (the drive in kinematic mode)
        self.latch = self._switch_latch(self.q) if dynamics == "coupled" else np.zeros(N_CONTROL, int)
        self._latch_step = self.latch
        self._held = np.zeros((3, N_CONTROL))
        self.substeps = 1
        if dynamics == "coupled":
            self.effort = self._drive(self.t, self.q, self.qd)
        else:  # the load it holds; also loads the compiled single-sample path now, not at the first step
            self.effort = self.efforts_fn(model, self.q[None], self.qd[None], np.zeros((1, N_CONTROL)), loads)[0]
        self._load_effort = self.effort
        if dynamics == "coupled":
            self.substeps = self.stable_substeps()
            self._compiled_step(self.dt / self.substeps)  # loads it now, not at the first step
        self._held[:] = self.q, self.qd, self.effort

    # ------------------------------------------------------------------ supply and faults

    def bus(self, name: str) -> np.ndarray:
        if name not in BUSES:
            raise ValueError(f"bus must be one of {', '.join(BUSES)}, got {name!r}")
        return self.is_servo if name == "servo" else self._linear

    def check_voltage(self, bus: str, volts: float) -> None:
        """Raise ValueError (with the rated range) unless every actuator on ``bus`` takes ``volts``."""
        for k in np.flatnonzero(self.bus(bus)):
            self.actuators[k].limits(volts)

    def set_voltage(self, bus: str, volts: float) -> None:
        """Supply voltage of a bus (servos 4.8-7.4 V, rods 6-12 V with the default model)."""
        self.check_voltage(bus, volts)
        for k in np.flatnonzero(self.bus(bus)):
            self.voltage[k] = float(volts)
            self._ts[k], self._w0[k] = self.actuators[k].limits(volts)

    def set_power(self, on: bool) -> None:
        """Power every actuator (on) or cut it (off). Powering holds the current position."""
        on = bool(on)
        if on and not self.powered:
            self.hold()
        self.powered = on

    def names_mask(self, names: Sequence[str]) -> np.ndarray:
        """13 booleans for actuator names; unknown or repeated names are refused (plant_params.names_mask)."""
        return plant_params.names_mask(list(names))

    def set_stalled(self, mask: npt.ArrayLike) -> None:
        """Jam the actuators of ``mask`` (13 bools): they stop at once and hold; releasing one holds its
        current position."""
        mask = self._mask(mask)
        new = mask & ~self.stalled
        self.qd[new] = 0.0
        released = self.stalled & ~mask
        self.stalled = mask
        self._hold(released)

    def set_frozen(self, mask: npt.ArrayLike) -> None:
        """Freeze the sensors of ``mask``: their measurement stays what it is now."""
        mask = self._mask(mask)
        new = mask & ~self.frozen
        meas = np.vstack([self.q, self.qd, self.effort])
        self._held[:, new] = meas[:, new]
        self.frozen = mask
        self._any_frozen = bool(mask.any())

    def _mask(self, mask: npt.ArrayLike) -> np.ndarray:
        m = np.asarray(mask, dtype=bool)
        if m.shape != (N_CONTROL,):
            raise ValueError(f"a mask has 13 booleans, got shape {m.shape}")
        return m.copy()

    # ------------------------------------------------------------------ commands

    def hold(self) -> None:
        """Position commands at the current positions, for all."""
        self._hold(np.ones(N_CONTROL, bool))

    def _hold(self, mask: np.ndarray) -> None:
        self.mode[mask] = POSITION
        self._any_velocity = bool((self.mode == VELOCITY).any())
        self.command[mask] = self.q[mask]
        self.target[mask] = self.q[mask]
        self.clamped[mask] = False
        self.qdd_command[mask] = 0.0

    def _select(self, values: npt.ArrayLike, mask: npt.ArrayLike | None, what: str) -> tuple[np.ndarray, np.ndarray]:
        v = np.asarray(values, dtype=float)
        if v.shape != (N_CONTROL,):
            raise ValueError(f"{what} must be 13 numbers, got shape {v.shape}")
        if mask is None and np.isfinite(v).all():  # the common case, without a mask to index by
            return v, self._all
        m = np.ones(N_CONTROL, bool) if mask is None else self._mask(mask)
        if not np.all(np.isfinite(v[m])):
            k = int(np.flatnonzero(m & ~np.isfinite(v))[0])
            raise ValueError(f"{what} of {CONTROL_NAMES[k]} is {v[k]!r}, not a finite number")
        return v, m

    def command_position(self, q: npt.ArrayLike, mask: npt.ArrayLike | None = None,
                         qdd: npt.ArrayLike | None = None) -> np.ndarray:
        """Position commands (rad, m) for the actuators of ``mask`` (default all); ``qdd`` the
        command's acceleration (the kinematic mode's load). Returns the mask of the commands clamped to
        the admissible range."""
        # one compiled call (plant_commands.command_position) on arrays of the one type it is compiled for
        v = as_f64(q)
        m = self._all if mask is None else np.ascontiguousarray(mask, dtype=np.bool_)
        a = self._no_qdd if qdd is None else as_f64(qdd)
        if v.shape != SHAPE or m.shape != SHAPE or a.shape != SHAPE:
            self._select(q, mask, "position command")  # they raise, naming what is wrong, in this order
            if qdd is not None:
                self._select(qdd, mask, "acceleration command")
        clamped = np.empty(N_CONTROL, bool)
        bad, self._any_velocity = pc.command_position(self.range, self._cmd, self.mode, self.clamped, v, m, a,
                                                      qdd is not None, clamped)
        if bad >= 0:
            what, x = ("position command", v) if bad < N_CONTROL else ("acceleration command", a)
            k = bad % N_CONTROL
            raise ValueError(f"{what} of {CONTROL_NAMES[k]} is {x[k]!r}, not a finite number")
        return clamped

    def out_of_range(self, q: npt.ArrayLike, mask: npt.ArrayLike | None = None) -> tuple[int, int]:
        """(how many, the first) of the position commands ``q`` of the actuators of ``mask`` (default all)
        that :meth:`command_position` would clamp to the admissible range; the first is -1 if none is."""
        v = as_f64(q)
        m = self._all if mask is None else np.ascontiguousarray(mask, dtype=np.bool_)
        if v.shape != SHAPE or m.shape != SHAPE:
            raise ValueError(f"13 positions and a mask of 13, got shapes {v.shape} and {m.shape}")
        n, first = pc.out_of_range(self.range, v, m)
        return int(n), int(first)

    def command_velocity(self, v: npt.ArrayLike, mask: npt.ArrayLike | None = None) -> None:
        """Velocity commands (rad/s, m/s): the position target moves at v (module docstring)."""
        v, m = self._select(v, mask, "velocity command")
        start = m & (self.mode != VELOCITY)
        self.target[start] = self.q[start]
        self.mode[m] = VELOCITY
        self._any_velocity = True
        self.velocity_command[m] = v[m]
        self.clamped[m] = False
        self.qdd_command[m] = 0.0

    def command_effort(self, e: npt.ArrayLike, mask: npt.ArrayLike | None = None) -> None:
        """Effort commands (N m, N), clipped to each motor's envelope as it applies them (coupled only)."""
        if self.dynamics != "coupled":
            raise ValueError("effort commands need the coupled dynamics (parameter dynamics: coupled); the "
                             "kinematic mode has no dynamics to turn an effort into motion")
        e, m = self._select(e, mask, "effort command")
        self.mode[m] = EFFORT
        self._any_velocity = bool((self.mode == VELOCITY).any())
        self.effort_command[m] = e[m]
        self.clamped[m] = False

    # ------------------------------------------------------------------ stepping

    def step(self, n: int = 1) -> None:
        """Advance n fixed steps of dt. A step that would leave a non-finite state or a pose where a
        linkage cannot assemble raises PlantError and leaves the state as it was before that step."""
        for _ in range(int(n)):
            self._advance_targets()
            h = self.dt / self.substeps
            q, qd = self.q, self.qd
            try:
                if self.dynamics == "coupled":
                    # the kernel refuses a non-finite state or effort at the step's end (its status)
                    q, qd, effort, latch = self._compiled_step(h)
                else:
                    for _i in range(self.substeps):
                        q, qd, status = self._kinematic_step(q, qd, h)
                    effort = self._load_effort
                    if not (np.isfinite(q).all() and np.isfinite(qd).all()):
                        raise PlantError(f"the step from t = {self.t:.6g} s gives a non-finite state")
            except PlantError:
                raise
            except (HandarmError, ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
                raise PlantError(f"the step from t = {self.t:.6g} s is refused: {exc}") from None
            if self.dynamics != "coupled" and not np.isfinite(effort).all():
                raise PlantError(f"the step from t = {self.t:.6g} s gives non-finite efforts")
            self.steps += 1
            self.t = self.steps * self.dt  # no rounding drift over hours of steps
            self.q, self.qd, self.effort = q, qd, effort
            if self.dynamics == "coupled":
                self.latch = latch
                self._latch_step = self.latch
            else:
                self._step_status = status

    def _advance_targets(self) -> None:
        if not self._any_velocity:  # kept by the command methods, the only writers of mode
            return
        vel = self.mode == VELOCITY
        # the error at which the drive saturates, plus one step's travel: a target the actuator cannot
        # follow keeps it saturated over the whole step, and does not wind up beyond
        lead = self._w0 / self._gain + self._w0 * self.dt
        tgt = self.target + self.velocity_command * self.dt
        tgt = np.clip(tgt, self.q - lead, self.q + lead)
        tgt = np.clip(tgt, self.range[:, 0], self.range[:, 1])
        self.target[:] = np.where(vel, tgt, self.target)  # in place: a row of the command block

    def _drive(self, t: float, q: np.ndarray, qd: np.ndarray, switches: bool = True) -> np.ndarray:
        """The 13 efforts the actuators exert at (q, qd) under the current commands: exactly the
        expressions of ServoModel.effort and LinearActuatorModel.effort (the tests hold them equal), for
        the 13 at once in compiled code (plant_kernel.drive, which the compiled step runs, rather than 13
        calls of the models, which would cost more than the rest of a step); with ``switches``, the rods'
        limit switches cut
        the power."""
        target = self.target
        out = np.empty(N_CONTROL)
        pk.drive(self._par, self.powered, as_f64(target), self.mode, as_f64(self.effort_command),
                 self._latch_step, as_f64(q), as_f64(qd), bool(switches), out)
        return out

    def _compiled_step(self, h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """One step (its substeps of h) of the coupled mode in one compiled call (plant_kernel.coupled_step):
        (q, qd, effort, limit-switch latches) at its end. A step the kernel refuses raises the error that
        names why (a non-finite state, a linkage that cannot assemble, equations of motion that cannot be
        solved)."""
        g, tf, tm = self._gravity, self._no_tip, self._no_tip
        if self.loads is not None:
            g, tf, tm = load_arrays(self.model, self.loads, 1)
            tf, tm = tf[0], tm[0]
        out = np.empty((3, N_CONTROL))
        latch = np.empty(N_CONTROL, dtype=np.int64)
        # the command arrays are the plant's own, written in place (float64, contiguous); q and qd may be set
        status = pk.coupled_step(*self._blobs, g, tf, tm, self._par, self.powered, self.target,
                                 self.mode, self.effort_command, self.stalled, self.latch,
                                 as_f64(self.q), as_f64(self.qd), float(h), int(self.substeps),
                                 pk.METHOD_CODES[self.method], out, latch)
        if status:
            self._refuse(status)
        return out[0], out[1], out[2], latch

    def _refuse(self, status: int) -> NoReturn:
        """Raise the error of a step the compiled kernel refused (its status): the inverse dynamics at the state
        names a non-finite input or the loop that cannot close; else the equations failed within the step."""
        if status == pk.NOT_FINITE:
            raise PlantError(f"the step from t = {self.t:.6g} s gives a non-finite state")
        if status == pk.NOT_FINITE_EFFORT:
            raise PlantError(f"the step from t = {self.t:.6g} s gives non-finite efforts")
        mass_matrix_and_bias(self.model, self.q, self.qd, self.loads)  # raises, naming the cause, if it is here
        if status == 1:
            raise AssemblyError("linkage", "within the step", reason="a loop cannot close within the step")
        raise DynamicsError("the equations of motion within the step are not finite, or the mass matrix is not "
                            "positive definite on the free parameters")

    def _switch_latch(self, q: np.ndarray) -> np.ndarray:
        """+1 for a rod on its outer limit switch, -1 on its inner one, 0 otherwise."""
        return np.where(self._linear & (q >= self._chi), 1, np.where(self._linear & (q <= self._clo), -1, 0))

    def _onto_switch(self, target: np.ndarray) -> np.ndarray:
        """Rods commanded to a stroke end (position or velocity mode): their controller drives by
        polarity onto the limit switch, as LinearActuatorModel.drive does, instead of stopping within its
        deadband short of it. (Finger 1's usable stroke ends inside the stroke: no switch there.)"""
        return self._linear & (self.mode != EFFORT) & ((target >= self._chi) | (target <= self._clo))

    def _kinematic_step(self, q: np.ndarray, qd: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray, list[Status]]:
        lo, hi = self.range[:, 0], self.range[:, 1]
        qdd = np.where(self.powered & (self.mode == POSITION) & ~self.stalled, self.qdd_command, 0.0)
        load = self.efforts_fn(self.model, q[None], qd[None], qdd[None], self.loads)[0]
        q1, qd1, eff = q.copy(), np.zeros(N_CONTROL), load.copy()
        onto = self._onto_switch(self.target)
        status = []
        for k, a in enumerate(self.actuators):
            st = Status.OK
            if self.stalled[k]:
                pass
            elif not self.powered:
                if isinstance(a, LinearActuatorModel):
                    s = a.drive(q[k], 0, load[k], h, self.voltage[k])  # the lead screw holds
                    q1[k], qd1[k], eff[k] = s.position, s.velocity, s.effort
                else:
                    # shorted motor in equilibrium with the load: -T_s w / w_0 = -load
                    w = -self._w0[k] * load[k] / self._ts[k]
                    q1[k] = min(max(q[k] + w * h, lo[k]), hi[k])
                    qd1[k] = (q1[k] - q[k]) / h
            else:
                if onto[k] and isinstance(a, LinearActuatorModel):  # only a rod runs onto a switch
                    s = a.drive(q[k], 1 if self.target[k] >= self._chi[k] else -1, load[k], h, self.voltage[k])
                else:
                    # a servo gets the command as given: its step reports a command beyond its range
                    cmd = self.command[k] if self.is_servo[k] and self.mode[k] == POSITION else self.target[k]
                    s = a.step(q[k], cmd, load[k], h, self.voltage[k])
                q1[k], qd1[k], eff[k], st = s.position, s.velocity, s.effort, s.status
            status.append(st)
        self._load_effort = eff
        return q1, qd1, status

    # ------------------------------------------------------------------ what the hardware reports

    def measure(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity, effort as the sensors report them: frozen sensors hold their value."""
        meas = np.array((self.q, self.qd, self.effort))  # the caller's: rows of one new block
        if self._any_frozen:
            meas[:, self.frozen] = self._held[:, self.frozen]
        return meas[0], meas[1], meas[2]

    def statuses(self) -> list[str]:
        """Per actuator: ok, speed-limited, torque-limited, at stroke end, stalled (the status rule of
        core.drive for the 13 at once: core.drive.status for position and velocity commands, effort_status for
        effort commands), or 'faulted' (stalled by a fault, sensor frozen, unpowered)."""
        if self.dynamics == "kinematic":
            codes = [s.value for s in self._step_status]
        else:
            servo_pos = self.is_servo & (self.mode == POSITION)
            cmd = np.where(servo_pos, self.command, self.target)  # a servo reports a command beyond its range
            code = drive.status_v(self._linear, self._ts, self._w0, self._gain, self._deadband, self._clo,
                                  self._chi, cmd, self.q, self.qd)
            # finger 1 at the end of its usable stroke (inside the rod's, so no switch there)
            code = np.where((self.mode == POSITION) & self.clamped & (code == drive.OK) & self._linear
                            & (np.abs(self.target - self.q) <= self._deadband), drive.AT_STROKE_END, code)
            code = np.where(self.latch != 0, drive.AT_STROKE_END, code)  # on its limit switch, power cut
            eff = drive.effort_status_v(self._linear, self._ts, self._w0, self._clo, self._chi,
                                        self.effort_command, self.q, self.qd)
            code = np.where(self.mode == EFFORT, eff, code)
            codes = [drive.STATUS_NAMES[c] for c in code]
        faulted = self.stalled | self.frozen | (not self.powered)
        return [FAULTED if f else c for f, c in zip(faulted, codes, strict=True)]

    def fault_reasons(self) -> list[str]:
        """Why each 'faulted' actuator is (comma-separated), '' for the others."""
        if self.powered and not (self.stalled.any() or self.frozen.any()):
            return [""] * N_CONTROL  # (a look, 20 times a second inside the 1 kHz tick)
        out = []
        for k in range(N_CONTROL):
            r = [w for w, on in (("stalled (fault)", self.stalled[k]), ("sensor frozen", self.frozen[k]),
                                 ("unpowered", not self.powered)) if on]
            out.append(", ".join(r))
        return out

    # ------------------------------------------------------------------ stability of the fixed step

    def stable_substeps(self) -> int:
        """Substeps per dt that keep dt |lambda| <= STABILITY for the eigenvalues of the drive linearised at
        the current state (the position loops' stiffness T_s gain / w_0 and the motors' damping T_s / w_0
        over A(q)): 1 for the default model; more for a model without rotor inertia (armature 0), whose
        roll joints are then stiff."""
        A, _ = mass_matrix_and_bias(self.model, self.q, self.qd, self.loads)
        c = self._ts / self._w0
        k = c * self._gain
        ainv = np.linalg.inv(A)
        jac = np.block([[np.zeros((N_CONTROL, N_CONTROL)), np.eye(N_CONTROL)],
                        [-ainv * k[None, :], -ainv * c[None, :]]])
        lam = float(np.abs(np.linalg.eigvals(jac)).max())
        return max(1, int(np.ceil(lam * self.dt / STABILITY)))


# --------------------------------------------------------------------------- sensors


class Sensors:
    """What the node publishes of the plant's measurement: optional Gaussian noise on position and
    velocity (seeded, not on frozen sensors: a stuck sensor reads a constant) and a delay line of
    ``latency`` seconds (the measurement taken at t is available from t + latency)."""

    def __init__(self, position_std: float = 0.0, velocity_std: float = 0.0, latency: float = 0.0,
                 seed: int = 0):
        self.configure(position_std, velocity_std, latency)
        self._rng = np.random.default_rng(seed)
        self._line: deque = deque()

    def configure(self, position_std: float | None = None, velocity_std: float | None = None,
                  latency: float | None = None) -> None:
        for name, v in (("position_std", position_std), ("velocity_std", velocity_std), ("latency", latency)):
            if v is not None and not (np.isfinite(v) and v >= 0.0):
                raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
        if position_std is not None:
            self.position_std = float(position_std)
        if velocity_std is not None:
            self.velocity_std = float(velocity_std)
        if latency is not None:
            self.latency = float(latency)

    def reseed(self, seed: int) -> None:
        self._rng = np.random.default_rng(seed)

    def record(self, t: float, q: npt.ArrayLike, qd: npt.ArrayLike, effort: npt.ArrayLike,
               frozen: npt.ArrayLike | None = None, copy: bool = True) -> None:
        """A measurement taken at t (s). ``copy`` False: q, qd, effort are float arrays the caller gives
        up (as Plant.measure returns them): the delay line keeps them, the noise is added to them."""
        take = np.array if copy else np.asarray  # (asarray: the caller's float arrays themselves)
        qa, qda, ea = take(q, dtype=float), take(qd, dtype=float), take(effort, dtype=float)
        if self.position_std > 0.0 or self.velocity_std > 0.0:
            live = np.ones(qa.shape, bool) if frozen is None else ~np.asarray(frozen, bool)
            if self.position_std > 0.0:
                qa += np.where(live, self._rng.normal(0.0, self.position_std, qa.shape), 0.0)
            if self.velocity_std > 0.0:
                qda += np.where(live, self._rng.normal(0.0, self.velocity_std, qda.shape), 0.0)
        self._line.append((float(t), qa, qda, ea))

    def read(self, t: float) -> tuple[float, np.ndarray, np.ndarray, np.ndarray] | None:
        """(t_measured, q, qd, effort) of the newest measurement taken at or before t - latency, or
        None if there is none yet; older ones are dropped."""
        due = t - self.latency + 1e-12
        out = None
        while self._line and self._line[0][0] <= due:
            out = self._line.popleft()
        if out is not None:
            self._line.appendleft(out)  # still the newest due one until a newer one is
        return out

    def clear(self) -> None:
        self._line.clear()
