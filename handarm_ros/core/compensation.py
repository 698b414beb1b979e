"""Gravity compensation elements on a model: reading the ``compensation:`` section of the model file, putting
the elements on a model, and their energy and virtual powers (numpy, the checks of the compiled path).

How each element enters (docs/dynamics.md):

* a counterweight is folded into the mass properties of the body it is fixed to when the model is built
  (mass, centre of mass, inertia by the parallel-axis theorem, as :func:`.dynamics.with_payload` does for a
  payload), so the kinematics' centres of mass, both inverse-dynamics methods, the direct dynamics and the
  plant see it with no change; the body table keeps its 45 bodies; the URDF shows it as a fixed link;
* a spring is an applied load: in Newton-Euler its force and moment are on the right-hand side of
  (6.1)-(6.2) of the two bodies it joins (:func:`.springs.apply`, inside the compiled pass), in the virtual
  powers its power on each virtual motion is subtracted (:func:`spring_virtual_power`, minus the gradient of
  its potential :func:`spring_energy`); the direct dynamics take it through their bias, the inverse dynamics
  at qdd = 0 (7.21)-(7.24), and the mass matrix is unchanged.
"""
from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from . import config_schema as cs
from .elements import (
    ARRANGEMENTS, DIRECT, NONE, WORLD, Compensation, Counterweight, LinearSpring, TorsionSpring,
)
from .errors import ConfigError
from .model import CONTROL_NAMES, CONTROLLED_CYLINDRICAL

if TYPE_CHECKING:
    from .data import Kinematics
    from .model import Joint, Model

__all__ = ["Compensation", "Counterweight", "TorsionSpring", "LinearSpring", "parse", "with_compensation",
           "bare_mass_properties", "spring_energy", "spring_forces", "spring_virtual_power", "to_yaml",
           "WORLD"]

WORLD_NAME = "world"
SECTION_KEYS = ("counterweights", "torsion_springs", "linear_springs")
# a spring end closer than this to its own body's joint axis exerts no moment about that joint
ON_AXIS = 1e-9


# --------------------------------------------------------------------------- reading


def _inertia6(value: Any, key: str) -> np.ndarray:
    ixx, iyy, izz, ixy, ixz, iyz = cs.vector(value, key, 6)
    j = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    ev = np.linalg.eigvalsh(j)
    if ev[0] < 0.0 or ev[0] + ev[1] < ev[2] - 1e-9 * max(ev[2], 0.0):
        raise ConfigError(key, f"must be positive semi-definite with I1 + I2 >= I3; principal moments {ev.tolist()}")
    return j


def _body(model: Model, value: Any, key: str, world: bool) -> int:
    if world and value == WORLD_NAME:
        return WORLD
    if not isinstance(value, str) or value not in model.body_names:
        where = f"'{WORLD_NAME}' or " if world else ""
        raise ConfigError(key, f"unknown body {cs.shown(value)} (expected {where}one of the model's 45 bodies, "
                               f"e.g. arm_link_2)")
    return model.body_index(value)


def _end(model: Model, value: Any, key: str) -> tuple[int, np.ndarray]:
    """A spring end: {point: NAME} (a point of the model) or {body: NAME, position: [x, y, z]} (body frame;
    body 'world': global frame)."""
    d = cs.mapping(value, key, (), ("point", "body", "position"))
    if "point" in d:
        if set(d) != {"point"}:
            raise ConfigError(key, "give either point, or body and position")
        name = d["point"]
        if not isinstance(name, str) or name not in model.point_names or name.endswith("_com"):
            raise ConfigError(f"{key}.point", f"unknown point {cs.shown(name)} (a point of the model such as O3 "
                                              f"or finger_1_E; centres of mass move with counterweights)")
        i = model.point_index(name)
        return int(model.point_body[i]), np.array(model.point_local[i])
    for k in ("body", "position"):
        if k not in d:
            raise ConfigError(f"{key}.{k}", "missing key (or give point)")
    return _body(model, d["body"], f"{key}.body", True), cs.vector(d["position"], f"{key}.position", 3)


def _tree_joint_of(model: Model, body: int) -> Joint | None:
    for j in model.joints:
        if j.child == body and not j.cut:
            return j
    return None  # pragma: no cover - every body has one


def _carried_by(model: Model, body: int, ancestor: int) -> bool:
    """Whether ``body`` is ``ancestor`` or hangs from it in the kinematic tree."""
    while body != WORLD:
        if body == ancestor:
            return True
        j = _tree_joint_of(model, body)
        body = WORLD if j is None else j.parent
    return False


def _check_not_through_joint(model: Model, body: int, x: np.ndarray, other: int, key: str) -> None:
    """Refuse an end on the axis of its body's own joint when the spring spans that joint (its other end is
    not on a body the joint carries): the spring's line then passes through the joint, no moment about it."""
    if body == WORLD or _carried_by(model, other, body):
        return
    j = _tree_joint_of(model, body)
    if j is None or j.prismatic:
        return
    # the joint's axis passes through the child's origin along j.axis (child frame)
    off = x - (x @ j.axis) * j.axis
    if float(np.linalg.norm(off)) < ON_AXIS:
        raise ConfigError(key, f"lies on the axis of {model.body_names[body]}'s own joint {j.name}: the spring "
                               "would pass through that joint and exert no moment about it")


def _name(d: dict, key: str, default: str) -> str:
    name = d.get("name", default)
    if not isinstance(name, str) or not name.strip():
        raise ConfigError(f"{key}.name", f"expected a non-empty string, got {cs.shown(name)}")
    return name


def _list(value: Any, key: str) -> list:
    if value is None:
        return []
    if not isinstance(value, list):
        raise ConfigError(key, f"expected a list, got {type(value).__name__}")
    return value


def parse(value: Any, model: Model, key: str = "compensation") -> Compensation:
    """The elements of a ``compensation:`` mapping, checked against ``model`` (a model without compensation):
    keyed one-line ConfigErrors for a bad value, an unknown body, joint or point, a negative mass or stiffness,
    and a spring end on the axis of its own body's joint."""
    if value is None:
        return NONE
    top = cs.mapping(value, key, (), SECTION_KEYS)
    cws = []
    for i, item in enumerate(_list(top.get("counterweights"), f"{key}.counterweights")):
        k = f"{key}.counterweights[{i}]"
        d = cs.mapping(item, k, ("body", "mass", "position"), ("name", "inertia"))
        inertia = _inertia6(d["inertia"], f"{k}.inertia") if "inertia" in d else np.zeros((3, 3))
        cws.append(Counterweight(_name(d, k, f"counterweight_{i + 1}"), _body(model, d["body"], f"{k}.body", False),
                                 cs.positive(d["mass"], f"{k}.mass"), cs.vector(d["position"], f"{k}.position", 3),
                                 inertia))
    servos = {n: model.joint_index(n) for n in CONTROL_NAMES[:8]}
    ts = []
    for i, item in enumerate(_list(top.get("torsion_springs"), f"{key}.torsion_springs")):
        k = f"{key}.torsion_springs[{i}]"
        d = cs.mapping(item, k, ("joint", "stiffness", "neutral"), ("name",))
        if d["joint"] not in servos:
            raise ConfigError(f"{k}.joint", f"unknown servo joint {cs.shown(d['joint'])} (one of "
                                            f"{', '.join(servos)})")
        ji = servos[d["joint"]]
        if model.joints[ji].thesis_type != CONTROLLED_CYLINDRICAL:  # pragma: no cover - the 8 servos are
            raise ConfigError(f"{k}.joint", "a torsion spring needs a revolute joint")
        ts.append(TorsionSpring(_name(d, k, f"torsion_{d['joint']}"), ji, cs.positive(d["stiffness"], f"{k}.stiffness"),
                                cs.number(d["neutral"], f"{k}.neutral")))
    ls = []
    for i, item in enumerate(_list(top.get("linear_springs"), f"{key}.linear_springs")):
        k = f"{key}.linear_springs[{i}]"
        d = cs.mapping(item, k, ("a", "b", "stiffness"), ("name", "free_length", "preload", "arrangement"))
        ba, xa = _end(model, d["a"], f"{k}.a")
        bb, xb = _end(model, d["b"], f"{k}.b")
        if ba == bb:
            where = WORLD_NAME if ba == WORLD else model.body_names[ba]
            raise ConfigError(k, f"both ends are on {where}: the spring would act within one body")
        _check_not_through_joint(model, ba, xa, bb, f"{k}.a")
        _check_not_through_joint(model, bb, xb, ba, f"{k}.b")
        arrangement = cs.choice(d.get("arrangement", DIRECT), f"{k}.arrangement", ARRANGEMENTS)
        free = cs.nonneg(d.get("free_length", 0.0), f"{k}.free_length")
        preload = cs.nonneg(d.get("preload", 0.0), f"{k}.preload")
        if arrangement != DIRECT and (free != 0.0 or preload != 0.0):
            raise ConfigError(k, f"a {arrangement} spring has zero free length and no preload "
                                 f"(got free_length {free:g} m, preload {preload:g} N)")
        ls.append(LinearSpring(_name(d, k, f"spring_{i + 1}"), ba, xa, bb, xb,
                               cs.positive(d["stiffness"], f"{k}.stiffness"), free, preload, arrangement))
    names = [e.name for e in cws] + [e.name for e in ts] + [e.name for e in ls]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ConfigError(key, f"element names must be unique, repeated: {', '.join(dup)}")
    return Compensation(tuple(cws), tuple(ts), tuple(ls))


def to_yaml(model: Model, comp: Compensation) -> dict[str, Any]:
    """The ``compensation:`` mapping that :func:`parse` reads back as ``comp``."""
    def body(b: int) -> str:
        return WORLD_NAME if b == WORLD else model.body_names[b]

    def nums(x: npt.ArrayLike) -> list[float]:
        return [float(v) for v in np.ravel(x)]

    out: dict[str, Any] = {}
    if comp.counterweights:
        out["counterweights"] = []
        for c in comp.counterweights:
            item = {"name": c.name, "body": body(c.body), "mass": float(c.mass), "position": nums(c.position)}
            if np.any(c.inertia):
                j = c.inertia
                item["inertia"] = nums([j[0, 0], j[1, 1], j[2, 2], j[0, 1], j[0, 2], j[1, 2]])
            out["counterweights"].append(item)
    if comp.torsion_springs:
        out["torsion_springs"] = [{"name": s.name, "joint": model.joints[s.joint].name,
                                   "stiffness": float(s.stiffness), "neutral": float(s.neutral)}
                                  for s in comp.torsion_springs]
    if comp.linear_springs:
        out["linear_springs"] = []
        for s in comp.linear_springs:
            item = {"name": s.name, "a": {"body": body(s.body_a), "position": nums(s.a)},
                    "b": {"body": body(s.body_b), "position": nums(s.b)}, "stiffness": float(s.stiffness),
                    "arrangement": s.arrangement}
            if s.arrangement == DIRECT:
                item.update(free_length=float(s.free_length), preload=float(s.preload))
            out["linear_springs"].append(item)
    return out


# --------------------------------------------------------------------------- the model


def _shift(m: float, c: np.ndarray, j: np.ndarray, about: np.ndarray) -> np.ndarray:
    d = c - about
    return j + m * (d @ d * np.eye(3) - np.outer(d, d))


def with_compensation(model: Model, comp: Compensation) -> Model:
    """``model`` (which must carry no compensation yet) with the elements of ``comp``: each counterweight folded
    into its body's mass, centre of mass and inertia (parallel-axis theorem), the springs held for the kernels."""
    if model.compensation:
        raise ValueError("the model already carries compensation elements")
    if not comp:
        return model
    mass, com, inertia = model.mass.copy(), model.com.copy(), model.inertia.copy()
    for cw in comp.counterweights:
        b = cw.body
        m = mass[b] + cw.mass
        c = (mass[b] * com[b] + cw.mass * cw.position) / m
        inertia[b] = _shift(mass[b], com[b], inertia[b], c) + _shift(cw.mass, cw.position, cw.inertia, c)
        mass[b], com[b] = m, c
    local = model.point_local.copy()
    nb = len(model.body_names)
    local[-nb:] = com
    return replace(model, mass=mass, com=com, inertia=inertia, point_local=local, compensation=comp)


def bare_mass_properties(model: Model) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mass, centre of mass and inertia of each body without its counterweights (the inverse of the folding
    of :func:`with_compensation`): what the URDF gives the body's own link."""
    mass, com, inertia = model.mass.copy(), model.com.copy(), model.inertia.copy()
    for cw in reversed(model.compensation.counterweights):
        b = cw.body
        m0 = mass[b] - cw.mass
        c0 = (mass[b] * com[b] - cw.mass * cw.position) / m0
        j0 = inertia[b] - _shift(cw.mass, cw.position, cw.inertia, com[b])
        d = c0 - com[b]
        inertia[b] = j0 - m0 * (d @ d * np.eye(3) - np.outer(d, d))
        mass[b], com[b] = m0, c0
    return mass, com, inertia


# --------------------------------------------------------------------------- energy and virtual powers (numpy)


def _ends(model: Model, kin: Kinematics, b: int, x: np.ndarray) -> np.ndarray:
    """(N, 3) global position of point x of body b (x global if b is the world)."""
    n = kin.R.shape[0]
    if b == WORLD:
        return np.broadcast_to(x, (n, 3))
    return kin.origin[:, b] + kin.R[:, b] @ x


def _torsion_angle(model: Model, kin: Kinematics, s: TorsionSpring) -> np.ndarray:
    return kin.jq[:, s.joint]  # the kinematics' joint value (the kernel rebuilds it from the rotations)


def spring_energy(model: Model, kin: Kinematics) -> np.ndarray:
    """Elastic energy of the springs per sample (N,), J: 1/2 k (q - q0)^2 for a torsion spring;
    T0 (L - L0) + 1/2 k (L - L0)^2 for a linear one (1/2 k L^2 at zero free length)."""
    n = kin.R.shape[0]
    out = np.zeros(n)
    comp = model.compensation
    for t in comp.torsion_springs:
        out += 0.5 * t.stiffness * (_torsion_angle(model, kin, t) - t.neutral) ** 2
    for s in comp.linear_springs:
        d = _ends(model, kin, s.body_b, s.b) - _ends(model, kin, s.body_a, s.a)
        length = np.linalg.norm(d, axis=-1)
        if s.zero_free_length:
            out += 0.5 * s.stiffness * length ** 2
        else:
            ext = length - s.free_length
            out += s.preload * ext + 0.5 * s.stiffness * ext ** 2
    return out


def spring_forces(model: Model, kin: Kinematics) -> list[tuple[int, np.ndarray, np.ndarray]]:
    """Per linear spring end: (body, global point (N, 3), force on that body (N, 3)); then per torsion spring
    (child, None, moment on the child (N, 3)) and (parent, None, -moment)."""
    out: list = []
    comp = model.compensation
    for s in comp.linear_springs:
        xa, xb = _ends(model, kin, s.body_a, s.a), _ends(model, kin, s.body_b, s.b)
        d = xb - xa
        length = np.linalg.norm(d, axis=-1, keepdims=True)
        tension = s.stiffness * length if s.zero_free_length else s.preload + s.stiffness * (length - s.free_length)
        f = tension * d / np.where(length > 0, length, 1.0)
        out += [(s.body_b, xb, -f), (s.body_a, xa, f)]
    for t in comp.torsion_springs:
        j = model.joints[t.joint]
        axis = kin.R[:, j.child] @ j.axis
        m = (-t.stiffness * (_torsion_angle(model, kin, t) - t.neutral))[:, None] * axis
        out += [(j.child, None, m), (j.parent, None, -m)]
    return out


def spring_virtual_power(model: Model, kin: Kinematics, v: np.ndarray, w: np.ndarray) -> np.ndarray:
    """(N, 13): the springs' power on each virtual motion of :func:`.dynamics.jacobians` (v: (N, 13, P, 3)
    point velocities, w: (N, 13, 45, 3) angular velocities): sum F . v'_X + M . omega', with v'_X of a spring
    end from its body's centre of mass, v'_C + omega' x (X - C). It equals -dV/dq (a test checks)."""
    n = kin.R.shape[0]
    nb = len(model.body_names)
    out = np.zeros((n, v.shape[1]))
    c = kin.p[:, -nb:]
    for b, x, f in spring_forces(model, kin):
        if b == WORLD:
            continue
        if x is None:
            out += np.einsum("nki,ni->nk", w[:, :, b], f)
        else:
            vx = v[:, :, -nb + b] + np.cross(w[:, :, b], (x - c[:, b])[:, None])
            out += np.einsum("nki,ni->nk", vx, f)
    return out
