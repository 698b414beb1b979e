"""Building a :class:`~.model.Model`: reading and validating the YAML model
file (keyed one-line errors, :class:`~.errors.ConfigError`), closing the
linkages at their reference pose, assembling the body, joint and point tables,
and checking that every loop assembles over the ranges in use (with the
kinematics itself). Values that are valid but implausible are warned about.
"""
from __future__ import annotations

import math
import os
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from . import compensation
from . import config_schema as cs
from .errors import AssemblyError, ConfigError
from .model import (
    ARM_JOINTS, BODY_NAMES, CONTROL_NAMES, CONTROLLED_CYLINDRICAL, CONTROLLED_PRISMATIC, FINGER_LINKS, FINGER_POINTS,
    FREE_CYLINDRICAL, LINK8, LINK9, N_FINGERS, PLATE, SPHERICAL, THUMB10, UNIVERSAL, ActuatorSpec, Joint, Linkage,
    Model, ThumbFourBar, default_model_path, finger_body,
)
from .planar import branch_of, wrap
from .rotations import AXES, ty, tz



def _uw(xz: np.ndarray) -> complex:
    """(x, z) of a body frame to the plane's u + i w (w = -z: rotations about +y are positive)."""
    return complex(xz[0], -xz[1])


def _inertial(value: Any, key: str) -> tuple[float, np.ndarray, np.ndarray]:
    d = cs.mapping(value, key, ("mass", "com", "inertia"))
    m = cs.positive(d["mass"], f"{key}.mass")
    com = cs.vector(d["com"], f"{key}.com", 3)
    ixx, iyy, izz, ixy, ixz, iyz = cs.vector(d["inertia"], f"{key}.inertia", 6)
    j = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    ev = np.linalg.eigvalsh(j)
    if ev[0] <= 0.0:
        raise ConfigError(f"{key}.inertia", f"not positive definite (principal moments {ev.tolist()})")
    # A rigid body's principal moments satisfy I1 + I2 >= I3 for every permutation.
    tol = 1e-9 * ev[-1]
    if ev[0] + ev[1] < ev[2] - tol:
        raise ConfigError(
            f"{key}.inertia",
            f"breaks the triangle inequality: principal moments {ev.tolist()} have I1 + I2 < I3",
        )
    return m, com, j


def _linkage(value: Any, key: str, name: str) -> tuple[Linkage, dict]:
    d = cs.mapping(
        value,
        key,
        ("O11", "actuator_angle", "rod", "O13", "O15", "proximal", "A", "O17", "middle", "B", "D", "E",
         "s_ref", "usable_stroke", "bodies"),
    )
    pts = {k: _uw(cs.vector(d[k], f"{key}.{k}", 2)) for k in ("O11", "O13", "O15", "A", "O17", "B", "D", "E")}
    lk = Linkage(
        name=name,
        alpha=cs.number(d["actuator_angle"], f"{key}.actuator_angle"),
        rod=cs.positive(d["rod"], f"{key}.rod"),
        proximal=cs.positive(d["proximal"], f"{key}.proximal"),
        middle=cs.positive(d["middle"], f"{key}.middle"),
        s_ref=cs.number(d["s_ref"], f"{key}.s_ref"),
        usable_stroke=cs.interval(d["usable_stroke"], f"{key}.usable_stroke"),
        O11=pts["O11"], O13=pts["O13"], O15=pts["O15"], A=pts["A"], O17=pts["O17"], B=pts["B"], D=pts["D"],
        E=pts["E"],
    )
    bodies = cs.mapping(d["bodies"], f"{key}.bodies", tuple(f"link_{k}" for k in FINGER_LINKS))
    inertial = {k: _inertial(bodies[f"link_{k}"], f"{key}.bodies.link_{k}") for k in FINGER_LINKS}
    return _close_linkage(lk, key), inertial


def _close_linkage(lk: Linkage, key: str) -> Linkage:
    """Derive coupler lengths, branches and zero offsets from the reference pose
    (stroke s_ref, every joint angle zero)."""
    u = np.exp(1j * lk.alpha)
    O12 = lk.O11 + (lk.s_ref + lk.rod) * u
    A = lk.O13 + lk.A
    O14 = lk.O13 + lk.proximal
    B = O14 + lk.B
    O16 = O14 + lk.middle
    O17 = lk.O13 + lk.O17
    D = O16 + lk.D
    lengths = {}
    for nm, p, q in (("O12 A", O12, A), ("O15 B", lk.O15, B), ("O17 D", O17, D)):
        lengths[nm] = float(abs(q - p))
        if lengths[nm] <= 1e-6:
            raise ConfigError(key, f"coupler {nm} has zero length at the reference pose")
    for nm, r in (("A", lk.A), ("B", lk.B), ("D", lk.D)):
        if abs(r) <= 1e-6:
            raise ConfigError(f"{key}.{nm}", "coincides with its body's pivot")
    phi12 = float(np.angle(A - O12))
    phi15 = float(np.angle(B - lk.O15))
    phi17 = float(np.angle(D - O17))
    return Linkage(
        **{k: getattr(lk, k) for k in Linkage.__dataclass_fields__ if k not in _DERIVED},
        c12=lengths["O12 A"],
        l15=lengths["O15 B"],
        l17=lengths["O17 D"],
        branch_A=branch_of(O12, lk.O13, A),
        branch_B=branch_of(O14, lk.O15, B),
        branch_D=branch_of(O16, O17, D),
        beta12=float(phi12 - lk.alpha),
        beta15=float(phi15),
        beta17=float(phi17),
        cut_A=float(wrap(0.0 - phi12)),
        cut_B=float(wrap(0.0 - phi15)),
        cut_D=float(wrap(0.0 - phi17)),
    )


_DERIVED = ("c12", "l15", "l17", "branch_A", "branch_B", "branch_D", "beta12", "beta15", "beta17",
            "cut_A", "cut_B", "cut_D")


def _thumb(value: Any, key: str) -> ThumbFourBar:
    d = cs.mapping(value, key, ("plane_z", "O8", "crank", "O10", "F", "reference"))
    ref = cs.mapping(d["reference"], f"{key}.reference", ("psi78", "psi710"))
    tb = ThumbFourBar(
        plane_z=cs.number(d["plane_z"], f"{key}.plane_z"),
        O8=complex(*cs.vector(d["O8"], f"{key}.O8", 2)),
        crank=cs.positive(d["crank"], f"{key}.crank"),
        O10=complex(*cs.vector(d["O10"], f"{key}.O10", 2)),
        F=complex(*cs.vector(d["F"], f"{key}.F", 2)),
        psi78_ref=cs.number(ref["psi78"], f"{key}.reference.psi78"),
        psi710_ref=cs.number(ref["psi710"], f"{key}.reference.psi710"),
    )
    if abs(tb.F) <= 1e-6:
        raise ConfigError(f"{key}.F", "coincides with the pivot O10")
    O9 = tb.O8 + tb.crank * np.exp(1j * tb.psi78_ref)
    F = tb.O10 + np.exp(1j * tb.psi710_ref) * tb.F
    coupler = float(abs(F - O9))
    if coupler <= 1e-6:
        raise ConfigError(f"{key}.reference", "puts O9 on F: the coupler O9 F has no length")
    phi9 = float(np.angle(F - O9))
    return ThumbFourBar(
        **{k: getattr(tb, k) for k in ("plane_z", "O8", "crank", "O10", "F", "psi78_ref", "psi710_ref")},
        coupler=coupler,
        branch=branch_of(O9, tb.O10, F),
        beta9=float(phi9 - tb.psi78_ref),
        cut_F=float(wrap(tb.psi710_ref - phi9)),
    )


def _voltages(s: dict, k: str) -> dict:
    """nominal_voltage and voltage_range of an actuator model: a supply range
    of positive volts (the envelope scales with V: a negative one would run
    the motor backwards) that contains the nominal voltage."""
    nominal = cs.positive(s["nominal_voltage"], f"{k}.nominal_voltage")
    lo, hi = cs.interval(s["voltage_range"], f"{k}.voltage_range")
    if lo <= 0.0:
        raise ConfigError(f"{k}.voltage_range", f"must be positive volts, got [{lo:g}, {hi:g}]")
    if not lo <= nominal <= hi:
        raise ConfigError(f"{k}.nominal_voltage", f"{nominal:g} V is outside voltage_range [{lo:g}, {hi:g}] V")
    return {"nominal_voltage": nominal, "voltage_range": np.array([lo, hi])}


def _actuators(value: Any, key: str) -> tuple[ActuatorSpec, ...]:
    d = cs.mapping(value, key, ("servo_models", "linear_models", "servos", "linear"))
    servo_models = {}
    if not isinstance(d["servo_models"], dict) or not d["servo_models"]:
        raise ConfigError(f"{key}.servo_models", "expected a non-empty mapping of servo models")
    for name, spec in d["servo_models"].items():
        k = f"{key}.servo_models.{name}"
        s = cs.mapping(spec, k, ("stall_torque", "no_load_speed", "nominal_voltage", "voltage_range", "deadband",
                                 "loop_gain", "armature"))
        servo_models[name] = {
            "stall_torque": cs.positive(s["stall_torque"], f"{k}.stall_torque"),
            "no_load_speed": cs.positive(s["no_load_speed"], f"{k}.no_load_speed"),
            **_voltages(s, k),
            "deadband": cs.nonneg(s["deadband"], f"{k}.deadband"),
            "loop_gain": cs.positive(s["loop_gain"], f"{k}.loop_gain"),
            "armature": cs.nonneg(s["armature"], f"{k}.armature"),
        }
    linear_models = {}
    if not isinstance(d["linear_models"], dict) or not d["linear_models"]:
        raise ConfigError(f"{key}.linear_models", "expected a non-empty mapping of linear actuator models")
    for name, spec in d["linear_models"].items():
        k = f"{key}.linear_models.{name}"
        s = cs.mapping(spec, k, ("stroke", "nominal_speed", "nominal_force", "stall_force", "nominal_voltage",
                                 "voltage_range", "loop_gain", "deadband", "armature"))
        lm = {
            "stroke": cs.positive(s["stroke"], f"{k}.stroke"),
            "nominal_speed": cs.positive(s["nominal_speed"], f"{k}.nominal_speed"),
            "nominal_force": cs.positive(s["nominal_force"], f"{k}.nominal_force"),
            "stall_force": cs.positive(s["stall_force"], f"{k}.stall_force"),
            **_voltages(s, k),
            "loop_gain": cs.positive(s["loop_gain"], f"{k}.loop_gain"),
            "deadband": cs.nonneg(s["deadband"], f"{k}.deadband"),
            "armature": cs.nonneg(s["armature"], f"{k}.armature"),
        }
        if lm["stall_force"] < lm["nominal_force"]:
            raise ConfigError(f"{k}.stall_force", "must not be below nominal_force")
        linear_models[name] = lm
    servos = cs.mapping(d["servos"], f"{key}.servos", CONTROL_NAMES[:8])
    linear = cs.mapping(d["linear"], f"{key}.linear", CONTROL_NAMES[8:])
    out = []
    for name in CONTROL_NAMES[:8]:
        k = f"{key}.servos.{name}"
        s = cs.mapping(servos[name], k, ("model", "range"))
        cs.choice(s["model"], f"{k}.model", servo_models)
        out.append(ActuatorSpec(name, "servo", s["model"], cs.interval(s["range"], f"{k}.range"),
                                dict(servo_models[s["model"]])))
    for name in CONTROL_NAMES[8:]:
        k = f"{key}.linear.{name}"
        s = cs.mapping(linear[name], k, ("model",))
        cs.choice(s["model"], f"{k}.model", linear_models)
        lm = linear_models[s["model"]]
        out.append(ActuatorSpec(name, "linear", s["model"], np.array([0.0, lm["stroke"]]), dict(lm)))
    return tuple(out)


def load_model(path: str | os.PathLike | None = None) -> Model:
    """Read, validate and build a model; the default is config/handarm.yaml.
    Values that are valid but implausible for this robot (a 100 m link, a
    1 t body) are kept, each with a :class:`~.config_schema.PlausibilityWarning`."""
    path = Path(path) if path is not None else default_model_path()
    return cs.load_file(path, "model file", build_model)


def build_model(data: Any, source: str = "<dict>") -> Model:
    top = cs.mapping(data, "", ("gravity", "arm", "thumb_rotation", "linkages", "fingers", "bodies", "actuators"),
                     ("compensation",))
    gravity = cs.vector(top["gravity"], "gravity", 3)
    arm = cs.mapping(top["arm"], "arm", ("base_position", "base_pitch", "joints"))
    base_position = cs.vector(arm["base_position"], "arm.base_position", 3)
    base_rotation = ty(cs.number(arm["base_pitch"], "arm.base_pitch"))
    js = arm["joints"]
    if not isinstance(js, list) or len(js) != 7:
        raise ConfigError("arm.joints", "expected a list of 7 joints (O1..O7)")
    axes, lengths = [], []
    for i, j in enumerate(js):
        k = f"arm.joints[{i}]"
        jd = cs.mapping(j, k, ("axis",), ("length",) if i < 6 else ())
        axes.append(AXES[cs.choice(jd["axis"], f"{k}.axis", AXES)])
        if i < 6:
            if "length" not in jd:
                raise ConfigError(f"{k}.length", "missing key")
            lengths.append(cs.positive(jd["length"], f"{k}.length"))
    thumb = _thumb(top["thumb_rotation"], "thumb_rotation")

    if not isinstance(top["linkages"], dict) or not top["linkages"]:
        raise ConfigError("linkages", "expected a non-empty mapping of linkage types")
    linkage_types = {}
    for name, v in top["linkages"].items():
        linkage_types[name] = _linkage(v, f"linkages.{name}", str(name))

    fingers = cs.mapping(top["fingers"], "fingers", tuple(f"finger_{d}" for d in range(1, N_FINGERS + 1)))
    linkages, mount_O10, mount_psi, finger_inertial = [], [], [], []
    for d in range(1, N_FINGERS + 1):
        k = f"fingers.finger_{d}"
        if d == 1:
            fd = cs.mapping(fingers["finger_1"], k, ("linkage", "mount"))
            cs.choice(fd["mount"], f"{k}.mount", ("thumb_rotation",))
            mount_O10.append(np.array([thumb.O10.real, thumb.O10.imag, thumb.plane_z]))
            mount_psi.append(thumb.psi710_ref)
        else:
            fd = cs.mapping(fingers[f"finger_{d}"], k, ("linkage", "O10", "psi78"))
            mount_O10.append(cs.vector(fd["O10"], f"{k}.O10", 3))
            mount_psi.append(cs.number(fd["psi78"], f"{k}.psi78"))
        cs.choice(fd["linkage"], f"{k}.linkage", linkage_types)
        lk, inert = linkage_types[fd["linkage"]]
        linkages.append(lk)
        finger_inertial.append(inert)

    bodies = cs.mapping(top["bodies"], "bodies", BODY_NAMES[:10])
    mass = np.zeros(len(BODY_NAMES))
    com = np.zeros((len(BODY_NAMES), 3))
    inertia = np.zeros((len(BODY_NAMES), 3, 3))
    for i, name in enumerate(BODY_NAMES[:10]):
        mass[i], com[i], inertia[i] = _inertial(bodies[name], f"bodies.{name}")
    for d in range(1, N_FINGERS + 1):
        for kk in FINGER_LINKS:
            b = finger_body(d, kk)
            mass[b], com[b], inertia[b] = finger_inertial[d - 1][kk]

    actuators = _actuators(top["actuators"], "actuators")
    for lk, act in zip(linkages, actuators[8:], strict=True):
        lo, hi = lk.usable_stroke
        if lo < act.range[0] or hi > act.range[1]:
            raise ConfigError(f"linkages.{lk.name}.usable_stroke",
                              f"[{lo:g}, {hi:g}] exceeds actuator {act.name}'s stroke "
                              f"[{act.range[0]:g}, {act.range[1]:g}]")

    model = _assemble(source, gravity, base_position, base_rotation, tuple(axes), np.array(lengths), thumb,
                      tuple(linkages), np.array(mount_O10), np.array(mount_psi), mass, com, inertia, actuators)
    check_assembly(model)
    model = compensation.with_compensation(model, compensation.parse(top.get("compensation"), model))
    for message in implausible(model):
        warnings.warn(f"{source}: {message}", cs.PlausibilityWarning, stacklevel=2)
    return model


# Far outside anything a hand-arm robot has: a value beyond is most likely a
# unit slip (mm written for m, g for kg). Warned about, never refused.
PLAUSIBLE_LENGTH = (1e-4, 2.0)  # m: a bar of 0.1 mm ... 2 m
PLAUSIBLE_MASS = (1e-6, 20.0)  # kg: 1 mg ... 20 kg per body
PLAUSIBLE_GYRATION = 2.0  # m: radius of gyration sqrt(I / m) of one body
PLAUSIBLE_GRAVITY = 100.0  # m/s^2: ten times the Earth's


def implausible(model: Model) -> list[str]:
    """One message per value of ``model`` that is valid but implausible for a
    hand-arm robot (see PLAUSIBLE_*); empty for the default model."""
    out = []
    lo, hi = PLAUSIBLE_LENGTH
    lengths = [(f"arm.joints[{i}].length", x) for i, x in enumerate(model.arm_lengths)]
    lengths += [("thumb_rotation.crank", model.thumb.crank), ("thumb_rotation coupler O9 F", model.thumb.coupler)]
    for lk in model.linkages:
        lengths += [(f"linkages.{lk.name}.{k}", getattr(lk, k)) for k in ("rod", "proximal", "middle")]
        lengths += [(f"linkages.{lk.name} coupler {nm}", getattr(lk, k))
                    for nm, k in (("O12 A", "c12"), ("O15 B", "l15"), ("O17 D", "l17"))]
    for key, x in lengths:
        if not lo <= x <= hi:
            out.append(f"{key} = {x:.4g} m is outside {lo:g} ... {hi:g} m: a unit slip (mm for m)?")
    far = float(np.max(np.abs(model.com))) if model.com.size else 0.0
    if far > hi:
        b = int(np.argmax(np.max(np.abs(model.com), axis=1)))
        out.append(f"the centre of mass of {model.body_names[b]} is {far:.4g} m from its frame origin")
    mlo, mhi = PLAUSIBLE_MASS
    for name, m, j in zip(model.body_names, model.mass, model.inertia, strict=True):
        if not mlo <= m <= mhi:
            out.append(f"{name}: mass {m:.4g} kg is outside {mlo:g} ... {mhi:g} kg: a unit slip (g for kg)?")
        gyration = math.sqrt(float(np.linalg.eigvalsh(j)[-1]) / m)
        if gyration > PLAUSIBLE_GYRATION:
            out.append(f"{name}: radius of gyration {gyration:.4g} m (sqrt(I / m)) is over "
                       f"{PLAUSIBLE_GYRATION:g} m: inertia in kg mm^2 or g m^2?")
    g = float(np.linalg.norm(model.gravity))
    if g > PLAUSIBLE_GRAVITY:
        out.append(f"gravity of {g:.4g} m/s^2 is over {PLAUSIBLE_GRAVITY:g} m/s^2")
    return out


def check_assembly(model: Model, samples: int = 201) -> None:
    """Refuse a model whose loops do not assemble over the ranges in use: the
    thumb four-bar over servo 8's range, each finger over its usable stroke,
    sampled at ``samples`` poses by the kinematics itself (the loop closures
    (4.11), (5.5), (5.10))."""
    from .kinematics import kinematics

    lo, hi = model.actuators[7].range
    q = np.zeros((samples, len(CONTROL_NAMES)))
    q[:, 7] = np.linspace(lo, hi, samples)
    fa = model.finger_arrays
    q[:, 8:] = np.linspace(fa["usable"][:, 0], fa["usable"][:, 1], samples)  # (samples, 5)
    try:
        kinematics(model, q)
    except AssemblyError as exc:
        if exc.loop.startswith("thumb"):
            raise ConfigError("thumb_rotation", f"{exc} within servo range [{lo:.6g}, {hi:.6g}] rad") from None
        raise ConfigError("linkages", f"{exc} within the usable stroke") from None


# --------------------------------------------------------------------------- tables


def _assemble(source: str, gravity: np.ndarray, base_position: np.ndarray, base_rotation: np.ndarray,
              axes: tuple[int, ...], lengths: np.ndarray, thumb: ThumbFourBar, linkages: tuple[Linkage, ...],
              mount_O10: np.ndarray, mount_psi: np.ndarray, mass: np.ndarray, com: np.ndarray, inertia: np.ndarray,
              actuators: tuple[ActuatorSpec, ...]) -> Model:
    e = np.eye(3)
    joints: list[Joint] = []
    for i in range(7):
        joints.append(Joint(
            ARM_JOINTS[i], CONTROLLED_CYLINDRICAL, i - 1, i, f"O{i + 1}", e[axes[i]], False, False,
            origin=base_position if i == 0 else np.array([lengths[i - 1], 0.0, 0.0]),
            frame=base_rotation if i == 0 else np.eye(3),
        ))
    pz = thumb.plane_z
    O8 = np.array([thumb.O8.real, thumb.O8.imag, pz])
    O10 = np.array([thumb.O10.real, thumb.O10.imag, pz])
    joints += [
        Joint("thumb_rotation_joint", CONTROLLED_CYLINDRICAL, PLATE, LINK8, "finger_1_O8", e[2], False, False,
              origin=O8),
        Joint("thumb_rotation_joint_O9", UNIVERSAL, LINK8, LINK9, "finger_1_O9", e[2], False, False,
              origin=np.array([thumb.crank, 0.0, 0.0]), frame=tz(thumb.beta9)),
        Joint("thumb_rotation_joint_O10", FREE_CYLINDRICAL, PLATE, THUMB10, "finger_1_O10", e[2], False, False,
              origin=O10),
        Joint("thumb_rotation_joint_F", SPHERICAL, LINK9, THUMB10, "finger_1_F", e[2], False, True,
              origin=np.array([thumb.coupler, 0.0, 0.0]), frame=tz(thumb.cut_F)),
    ]
    point_names = [f"O{i}" for i in range(1, 8)]
    point_body = list(range(7))
    point_local = [np.zeros(3)] * 7
    point_names += ["finger_1_O8", "finger_1_O9", "finger_1_F"]
    point_body += [LINK8, LINK9, THUMB10]
    point_local += [np.zeros(3), np.zeros(3), np.array([thumb.F.real, thumb.F.imag, 0.0])]

    def xz(uw: complex) -> np.ndarray:  # plane u + i w back to a 3-D point of a body frame (y = 0: the linkage plane)
        return np.array([uw.real, 0.0, -uw.imag])

    for d in range(1, N_FINGERS + 1):
        lk = linkages[d - 1]
        if d == 1:
            parent10, m_origin, m_frame = THUMB10, np.zeros(3), np.eye(3)
        else:
            parent10, m_origin, m_frame = PLATE, mount_O10[d - 1], tz(mount_psi[d - 1])
        b = {k: finger_body(d, k) for k in FINGER_LINKS}
        f = f"finger_{d}"

        def in10(p3: np.ndarray, origin: np.ndarray = m_origin, frame: np.ndarray = m_frame) -> np.ndarray:
            return origin + frame @ p3

        joints += [
            Joint(f"{f}_actuator", CONTROLLED_PRISMATIC, parent10, b[11], f"{f}_O11", e[0], True, False,
                  origin=in10(xz(lk.O11)), frame=m_frame @ ty(lk.alpha)),
            Joint(f"{f}_joint_O12", UNIVERSAL, b[11], b[12], f"{f}_O12", e[1], False, False,
                  origin=np.array([lk.rod, 0.0, 0.0]), frame=ty(lk.beta12)),
            Joint(f"{f}_joint_O13", FREE_CYLINDRICAL, parent10, b[13], f"{f}_O13", e[1], False, False,
                  origin=in10(xz(lk.O13)), frame=m_frame),
            Joint(f"{f}_joint_O14", FREE_CYLINDRICAL, b[13], b[14], f"{f}_O14", e[1], False, False,
                  origin=np.array([lk.proximal, 0.0, 0.0])),
            Joint(f"{f}_joint_O15", UNIVERSAL, parent10, b[15], f"{f}_O15", e[1], False, False,
                  origin=in10(xz(lk.O15)), frame=m_frame @ ty(lk.beta15)),
            Joint(f"{f}_joint_O16", FREE_CYLINDRICAL, b[14], b[16], f"{f}_O16", e[1], False, False,
                  origin=np.array([lk.middle, 0.0, 0.0])),
            Joint(f"{f}_joint_O17", UNIVERSAL, b[13], b[17], f"{f}_O17", e[1], False, False,
                  origin=xz(lk.O17), frame=ty(lk.beta17)),
            Joint(f"{f}_joint_A", SPHERICAL, b[12], b[13], f"{f}_A", e[1], False, True,
                  origin=np.array([lk.c12, 0.0, 0.0]), frame=ty(lk.cut_A)),
            Joint(f"{f}_joint_B", SPHERICAL, b[15], b[14], f"{f}_B", e[1], False, True,
                  origin=np.array([lk.l15, 0.0, 0.0]), frame=ty(lk.cut_B)),
            Joint(f"{f}_joint_D", SPHERICAL, b[17], b[16], f"{f}_D", e[1], False, True,
                  origin=np.array([lk.l17, 0.0, 0.0]), frame=ty(lk.cut_D)),
        ]
        # Points of the finger, each on the body that carries it.
        pts = {
            "O10": (THUMB10, np.zeros(3)) if d == 1 else (PLATE, mount_O10[d - 1]),
            "O11": (b[11], np.zeros(3)), "O12": (b[12], np.zeros(3)),
            "A": (b[13], xz(lk.A)), "O13": (b[13], np.zeros(3)), "O14": (b[14], np.zeros(3)),
            "B": (b[14], xz(lk.B)), "O15": (b[15], np.zeros(3)), "O16": (b[16], np.zeros(3)),
            "D": (b[16], xz(lk.D)), "O17": (b[17], np.zeros(3)), "E": (b[16], xz(lk.E)),
        }
        for pn in FINGER_POINTS:
            bi, loc = pts[pn]
            point_names.append(f"{f}_{pn}")
            point_body.append(bi)
            point_local.append(loc)
    # centres of mass
    for i, bn in enumerate(BODY_NAMES):
        point_names.append(f"{bn}_com")
        point_body.append(i)
        point_local.append(com[i])

    return Model(
        source=source, gravity=gravity, base_position=base_position, base_rotation=base_rotation,
        arm_axes=axes, arm_lengths=lengths, thumb=thumb, linkages=linkages, mount_O10=mount_O10,
        mount_psi=mount_psi, body_names=BODY_NAMES, mass=mass, com=com, inertia=inertia,
        joints=tuple(joints), point_names=tuple(point_names), point_body=np.array(point_body),
        point_local=np.array(point_local), actuators=actuators,
    )


