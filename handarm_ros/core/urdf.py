"""URDF of the whole hand-arm, generated from the model.

``urdf_xml(model)`` writes one link per body of the model (its mass, centre of
mass and inertia, and a simple visual) and one URDF joint per joint of the
kinematic tree, so that robot_state_publisher and RViz show the robot from the
JointState the nodes publish. Loops are cut where the model cuts them (the
spherical joints F, A, B and D): a URDF is a tree, and the published values of
the passive joints, which come from the loop closures, put the bodies where
the loops close.

Frames are the model's own: each link frame is the body frame of the core
(origin at the body's origin O_k), the root link ``world`` is the global frame 0,
and a tree joint places its child exactly as the core does,

    child(q) = parent * translate(origin) * rotate(frame) * Rot(axis, q)

(a prismatic joint translates by q * axis instead), which is URDF's own
<origin> + <axis> rule. So every joint frame sits at its point of the thesis
(arm_joint_k at O_k, finger_d_joint_O13 at O13 of finger d, ...); the one kind
of exception is the prismatic finger_d_actuator, whose URDF joint frame is
where the rod end O11 is at zero stroke (the rod, child link, carries O11 by s).

Nothing here imports ROS; the output is a plain string.
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Iterable

import numpy as np
import numpy.typing as npt

from .compensation import bare_mass_properties
from .model import PLATE, THUMB10, Model
from .rotations import rpy_from_matrix

# --------------------------------------------------------------------------- numbers


def _num(x: float) -> str:
    """Shortest text that reads back as the same double (repr), without '-0'."""
    x = float(x)
    if not np.isfinite(x):
        raise ValueError(f"non-finite number {x!r} in the URDF")
    return "0" if x == 0.0 else repr(x)


def _vec(v: Iterable[float]) -> str:
    return " ".join(_num(x) for x in v)




def rpy(r: npt.ArrayLike) -> tuple[float, float, float]:
    """URDF rpy of a rotation matrix."""
    return rpy_from_matrix(np.asarray(r, dtype=float))


# --------------------------------------------------------------------------- geometry


def _rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking unit vector a to unit vector b (Rodrigues)."""
    v = np.cross(a, b)
    c = float(a @ b)
    s = float(np.linalg.norm(v))
    if s < 1e-12:
        if c > 0.0:
            return np.eye(3)
        # opposite: half a turn about any axis perpendicular to a
        p = np.eye(3)[int(np.argmin(np.abs(a)))]
        k = np.cross(a, p)
        k /= np.linalg.norm(k)
        return 2.0 * np.outer(k, k) - np.eye(3)
    k = v / s
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + s * kx + (1.0 - c) * (kx @ kx)


def _features(model: Model, b: int) -> np.ndarray:
    """Points of body b, in its frame, that outline it: the origins of the
    joints it carries (cut joints too: their origin is the loop's closing point
    on this body) and the model's points on it, centres of mass excluded."""
    pts = [j.origin for j in model.joints if j.parent == b]
    pts += [model.point_local[i] for i, (pb, pn) in enumerate(zip(model.point_body, model.point_names, strict=True))
            if pb == b and not pn.endswith("_com")]
    return np.array(pts).reshape(-1, 3)


# Visual sizes (m): approximate, for display only.
ARM_RADIUS = 0.005  # the 10 mm duralumin rods
PLATE_THICKNESS = 0.010
PLATE_MARGIN = 0.004
FINGER_SECTION = {11: (0.003, 0.003), 12: (0.002, 0.002), 13: (0.010, 0.008), 14: (0.010, 0.007),
                  15: (0.002, 0.002), 16: (0.009, 0.006), 17: (0.002, 0.002)}  # (y, z) of the box
THUMB_SECTION = (0.004, 0.002)  # crank 8 and coupler 9
MIN_LENGTH = 0.002


def _visual(model: Model, b: int) -> tuple[str, dict, np.ndarray, np.ndarray, str]:
    """(shape, attributes, xyz, rotation, material) of body b's visual."""
    name = model.body_names[b]
    pts = _features(model, b)
    if b in (PLATE, THUMB10):  # plates: a box around all their points and the origin
        pts = np.vstack([np.zeros(3), pts])
        lo, hi = pts.min(0) - PLATE_MARGIN, pts.max(0) + PLATE_MARGIN
        size = np.maximum(hi - lo, PLATE_THICKNESS)
        return "box", {"size": _vec(size)}, (lo + hi) / 2.0, np.eye(3), "hand"
    # bars: from the origin to the farthest of their points
    d = pts[np.argmax(np.linalg.norm(pts, axis=1))] if len(pts) else np.array([MIN_LENGTH, 0.0, 0.0])
    length = float(np.linalg.norm(d))
    if length < MIN_LENGTH:
        d, length = np.array([MIN_LENGTH, 0.0, 0.0]), MIN_LENGTH
    u = d / length
    if name.startswith("arm_link_"):  # a cylinder (URDF: along its z) of the arm's rod radius
        rot = _rotation_between(np.array([0.0, 0.0, 1.0]), u)
        return "cylinder", {"radius": _num(ARM_RADIUS), "length": _num(length)}, d / 2.0, rot, "arm"
    if name.startswith("finger_"):
        sy, sz = FINGER_SECTION[int(name.rsplit("_", 1)[1])]
        mat = "hand" if sy > 0.005 else "rod"
    else:
        (sy, sz), mat = THUMB_SECTION, "rod"
    rot = _rotation_between(np.array([1.0, 0.0, 0.0]), u)  # box x along the bar
    return "box", {"size": _vec([length, sy, sz])}, d / 2.0, rot, mat


# --------------------------------------------------------------------------- URDF

MATERIALS = {"arm": "0.6 0.6 0.65 1", "hand": "0.9 0.9 0.88 1", "rod": "0.3 0.3 0.32 1"}

# Passive joints (free cylindrical and universal in the thesis; the model's
# universal joints turn about one axis only, the other being held by the
# linkage plane) are written `continuous`: the thesis gives them no stop and
# no drive, so a `revolute` would need invented limits and a zero effort that
# some consumers (ros2_control, MoveIt, simulators) read as a locked joint.
# robot_state_publisher and RViz treat both alike. A continuous joint also
# takes any value, and the core does not wrap all of them (O13, O14, O16 and
# thumb_rotation_joint_O10 are plain differences of planar angles), so a
# -pi..pi revolute could be violated by a correct JointState.
PASSIVE_TYPE = "continuous"
STEEL_DENSITY = 7850.0  # kg/m^3: only the size of a counterweight's sphere in the view


def _origin(parent: ET.Element, xyz: Iterable[float], r: np.ndarray | None = None) -> None:
    ET.SubElement(parent, "origin", xyz=_vec(xyz), rpy=_vec(rpy(r) if r is not None else (0.0, 0.0, 0.0)))


def _comment_text(text: str) -> str:
    """XML comments must not hold '--' nor end with '-'."""
    while "--" in text:
        text = text.replace("--", "- -")
    return text if not text.endswith("-") else text + " "


def _wrap(words: list[str], indent: str, width: int = 88) -> list[str]:
    lines, line = [], indent
    for i, word in enumerate(words):
        w = word + ("," if i < len(words) - 1 else ".")
        if len(line) + len(w) + 1 > width and line.strip():
            lines.append(line.rstrip())
            line = indent
        line += w + " "
    return lines + [line.rstrip()] if line.strip() else lines


def _header(model: Model, name: str) -> str:
    cut = [j.name for j in model.joints if j.cut]
    g = _vec(model.gravity)
    gn = float(np.linalg.norm(model.gravity))
    along = " (along -z0)" if gn > 0.0 and np.allclose(model.gravity / gn, [0.0, 0.0, -1.0], atol=1e-12) else ""
    lines = [
        f"URDF of the hand-arm '{name}', generated by handarm_ros (handarm_ros.core.urdf)",
        f"from the model file {model.source}. Do not edit: regenerate with `handarm urdf`.",
        "",
        "Links: one per body of the model, named as in the model (arm_link_1..7, 7 being the",
        "hand plate; thumb_rotation_link_8, _9; finger_1_link_10, the thumb plate;",
        "finger_d_link_11..17 for fingers d = 1..5). Each link frame is the body frame of the",
        "thesis, origin at the body's joint O_k. Inertials: mass, centre of mass and the",
        "inertia tensor about it, in the link frame (ixy etc. are the tensor's entries).",
        "The root link `world` is the global frame 0 of the thesis; gravity is",
        f"[{g}] m/s^2 in it{along}.",
        "",
        "Joints: named exactly as the model's joints, as in joints.csv and in the JointState the",
        "nodes publish: arm_joint_1..7 at O1..O7, thumb_rotation_joint (servo 8, at O8),",
        "thumb_rotation_joint_O9, thumb_rotation_joint_O10, finger_d_actuator (prismatic, at O11;",
        "its joint frame is where the rod end O11 is at zero stroke) and finger_d_joint_<P> at",
        "point P of finger d. Each joint frame sits at its point of the thesis.",
        "The loops are cut at the spherical joints, which are therefore not URDF joints:",
        *_wrap(cut, "  "),
        "Passive joints carry no <mimic>: their values come with the published JointState.",
    ]
    return "\n".join("  " + _comment_text(s) if s else "" for s in lines)


def urdf_xml(model: Model, name: str = "handarm") -> str:
    """The URDF of the whole hand-arm as a string (deterministic)."""
    robot = ET.Element("robot", name=name)
    for mat, rgba in MATERIALS.items():
        ET.SubElement(ET.SubElement(robot, "material", name=mat), "color", rgba=rgba)

    robot.append(ET.Comment(" the global frame 0 of the thesis (gravity along -z0) "))
    ET.SubElement(robot, "link", name="world")
    # each body's own inertials; its counterweights (folded into the model's) are links of their own below
    mass, com, inertia = bare_mass_properties(model)
    for b, bname in enumerate(model.body_names):
        link = ET.SubElement(robot, "link", name=bname)
        inertial = ET.SubElement(link, "inertial")
        _origin(inertial, com[b])
        ET.SubElement(inertial, "mass", value=_num(mass[b]))
        i = inertia[b]
        ET.SubElement(inertial, "inertia", ixx=_num(i[0, 0]), ixy=_num(i[0, 1]), ixz=_num(i[0, 2]),
                      iyy=_num(i[1, 1]), iyz=_num(i[1, 2]), izz=_num(i[2, 2]))
        shape, attrs, xyz, rot, mat = _visual(model, b)
        visual = ET.SubElement(link, "visual")
        _origin(visual, xyz, rot)
        ET.SubElement(ET.SubElement(visual, "geometry"), shape, **attrs)
        ET.SubElement(visual, "material", name=mat)

    actuators = {a.name: a for a in model.actuators}
    for j in model.joints:
        if j.cut:
            continue
        act = actuators.get(j.name)
        if j.prismatic:
            if act is None or act.kind != "linear":
                raise ValueError(f"prismatic joint {j.name} has no linear actuator: URDF needs its limits")
            jtype = "prismatic"
        else:
            jtype = "revolute" if act is not None else PASSIVE_TYPE
        robot.append(ET.Comment(f" {_comment_text(j.thesis_type)} joint at {_comment_text(j.point)} "))
        joint = ET.SubElement(robot, "joint", name=j.name, type=jtype)
        _origin(joint, j.origin, j.frame)
        ET.SubElement(joint, "parent", link="world" if j.parent < 0 else model.body_names[j.parent])
        ET.SubElement(joint, "child", link=model.body_names[j.child])
        ET.SubElement(joint, "axis", xyz=_vec(j.axis))
        if act is not None:
            lo, hi = act.range
            if act.kind == "servo":
                effort, velocity = act.params["stall_torque"], act.params["no_load_speed"]
            else:
                effort, velocity = act.params["stall_force"], act.params["nominal_speed"]
            ET.SubElement(joint, "limit", lower=_num(lo), upper=_num(hi), effort=_num(effort),
                          velocity=_num(velocity))

    for cw in model.compensation.counterweights:
        robot.append(ET.Comment(f" counterweight {_comment_text(cw.name)} fixed to {model.body_names[cw.body]} "))
        link = ET.SubElement(robot, "link", name=cw.name)
        inertial = ET.SubElement(link, "inertial")
        _origin(inertial, np.zeros(3))
        ET.SubElement(inertial, "mass", value=_num(cw.mass))
        i = cw.inertia
        ET.SubElement(inertial, "inertia", ixx=_num(i[0, 0]), ixy=_num(i[0, 1]), ixz=_num(i[0, 2]),
                      iyy=_num(i[1, 1]), iyz=_num(i[1, 2]), izz=_num(i[2, 2]))
        visual = ET.SubElement(link, "visual")
        _origin(visual, np.zeros(3))
        radius = (3.0 * cw.mass / (4.0 * np.pi * STEEL_DENSITY)) ** (1.0 / 3.0)
        ET.SubElement(ET.SubElement(visual, "geometry"), "sphere", radius=_num(radius))
        ET.SubElement(visual, "material", name=next(iter(MATERIALS)))
        joint = ET.SubElement(robot, "joint", name=f"{cw.name}_mount", type="fixed")
        _origin(joint, cw.position)
        ET.SubElement(joint, "parent", link=model.body_names[cw.body])
        ET.SubElement(joint, "child", link=cw.name)
    # springs have no URDF element: they act in the model's dynamics only (docs/dynamics.md)

    ET.indent(robot, space="  ")
    body = ET.tostring(robot, encoding="unicode")
    return f'<?xml version="1.0"?>\n<!--\n{_header(model, name)}\n-->\n{body}\n'
