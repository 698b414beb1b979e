"""The hand-arm model: constant geometry, inertia and actuator data.

A :class:`Model` is built once (from YAML by :mod:`.loader`) and never changes:
its arrays are read-only and its derived tables are computed when it is built.
Every algorithm (kinematics, dynamics, URDF) is a function over it that
returns per-evaluation data (:mod:`.data`), in the spirit of Pinocchio's
model/data split. This module imports no algorithm. Bodies, joints and points are listed in tables
whose order is the order of every array the algorithms return.

Bodies (45; the abstract's "55" counts no such system, its 270 equations of
section 6.1.12 are 6 per body for 45): arm_link_1..7 (7 is the hand plate, to
which the frames 10 of fingers 2-5 are fixed), thumb_rotation_link_8 (crank),
thumb_rotation_link_9 (coupler), finger_1_link_10 (thumb plate), and for each
finger d = 1..5 finger_d_link_11 (actuator rod) .. finger_d_link_17.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any
from collections.abc import Mapping

import numpy as np

from .elements import NONE, Compensation
from .rotations import tz

N_FINGERS = 5
FINGER_LINKS = tuple(range(11, 18))
ARM_JOINTS = tuple(f"arm_joint_{i}" for i in range(1, 8))
CONTROL_NAMES = ARM_JOINTS + ("thumb_rotation_joint",) + tuple(
    f"finger_{d}_actuator" for d in range(1, N_FINGERS + 1)
)
N_CONTROL = len(CONTROL_NAMES)

# Thesis joint types (section 4.1), which fix the reaction unknowns of chapter 6.
CONTROLLED_CYLINDRICAL = "controlled_cylindrical"
CONTROLLED_PRISMATIC = "controlled_prismatic"
FREE_CYLINDRICAL = "free_cylindrical"
UNIVERSAL = "universal"
SPHERICAL = "spherical"


@dataclass(frozen=True)
class Linkage:
    """One finger type's single-mobility linkage, in its frame-10 plane.

    Planar points are u + i w with (u, w) = (x, -z) of their body frame, so
    that a rotation about +y is a positive planar angle.
    """

    name: str
    O11: complex
    alpha: float
    rod: float
    O13: complex
    O15: complex
    proximal: float
    A: complex
    O17: complex
    middle: float
    B: complex
    D: complex
    E: complex
    s_ref: float
    usable_stroke: np.ndarray
    # derived from the reference pose
    c12: float = 0.0
    l15: float = 0.0
    l17: float = 0.0
    branch_A: float = 1.0
    branch_B: float = 1.0
    branch_D: float = 1.0
    beta12: float = 0.0
    beta15: float = 0.0
    beta17: float = 0.0
    cut_A: float = 0.0
    cut_B: float = 0.0
    cut_D: float = 0.0


@dataclass(frozen=True)
class ThumbFourBar:
    plane_z: float
    O8: complex  # x7 + i y7
    crank: float
    O10: complex
    F: complex  # x10 + i y10
    psi78_ref: float
    psi710_ref: float
    coupler: float = 0.0
    branch: float = 1.0
    beta9: float = 0.0
    cut_F: float = 0.0


@dataclass(frozen=True)
class Joint:
    """A joint of the model. ``origin`` and ``frame`` place the child's frame at
    zero joint value in the parent's frame; ``axis`` is in that frame."""

    name: str
    thesis_type: str
    parent: int  # body index, -1 for the global frame 0
    child: int
    point: str
    axis: np.ndarray
    prismatic: bool
    cut: bool  # closes a loop: not part of the kinematic tree
    origin: np.ndarray = field(default_factory=lambda: np.zeros(3))
    frame: np.ndarray = field(default_factory=lambda: np.eye(3))


@dataclass(frozen=True)
class ActuatorSpec:
    name: str
    kind: str  # "servo" or "linear"
    model: str
    range: np.ndarray  # rad or m
    params: Mapping[str, Any]  # read-only once in a Model


@dataclass(frozen=True, eq=False)
class Model:
    """The constant model. Its arrays are read-only and everything derived from
    it (indices, the finger tables) is computed once here, in
    :meth:`__post_init__`, and held as read-only fields (the kernels' layout,
    :func:`.packed.of`, is derived outside, once per model): a changed model is a new
    model (``dataclasses.replace``, :func:`~.dynamics.with_payload`), whose
    derived tables are computed afresh, so nothing computed on a model can
    drift from it. Build one with :func:`~.loader.load_model` or
    :func:`~.loader.build_model`."""

    source: str
    gravity: np.ndarray
    base_position: np.ndarray
    base_rotation: np.ndarray
    arm_axes: tuple[int, ...]
    arm_lengths: np.ndarray  # O_i O_{i+1}, i = 1..6
    thumb: ThumbFourBar
    linkages: tuple[Linkage, ...]  # per finger, fingers 1..5
    mount_O10: np.ndarray  # (5, 3) frame-10 origins in frame 7 (finger 1: thumb O10)
    mount_psi: np.ndarray  # (5,) psi_7-10 of fingers 2-5 (finger 1: reference value)
    body_names: tuple[str, ...]
    mass: np.ndarray  # (45,)
    com: np.ndarray  # (45, 3) body frame
    inertia: np.ndarray  # (45, 3, 3) about the centre of mass, body frame
    joints: tuple[Joint, ...]
    point_names: tuple[str, ...]
    point_body: np.ndarray  # (P,) body index of each point
    point_local: np.ndarray  # (P, 3) point in its body's frame
    actuators: tuple[ActuatorSpec, ...]
    # counterweights (already folded into mass, com, inertia) and springs: core.compensation
    compensation: Compensation = NONE
    # ---- derived in __post_init__ (not arguments: replace() derives them again)
    point_at_origin: np.ndarray = field(init=False, repr=False)  # (P,) bool: the point is its body's origin
    joint_names: tuple[str, ...] = field(init=False, repr=False)
    finger_arrays: Mapping[str, np.ndarray] = field(init=False, repr=False)  # per-finger linkage tables (5, ...)
    armature: np.ndarray = field(init=False, repr=False)  # (13,) kg m^2 (servos), kg (linear)
    admissible_ranges: np.ndarray = field(init=False, repr=False)  # (13, 2)
    control_joint_indices: np.ndarray = field(init=False, repr=False)  # (13,) in joint_names
    _indices: Mapping[str, Mapping[str, int]] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        def put(name: str, value: object) -> None:
            object.__setattr__(self, name, value)

        for name in ("gravity", "base_position", "base_rotation", "arm_lengths", "mount_O10", "mount_psi", "mass",
                     "com", "inertia", "point_body", "point_local"):
            put(name, _frozen(getattr(self, name)))
        for j in self.joints:
            for x in (j.axis, j.origin, j.frame):
                x.setflags(write=False)
        for lk in self.linkages:
            lk.usable_stroke.setflags(write=False)
        for a in self.actuators:
            a.range.setflags(write=False)
            if not isinstance(a.params, MappingProxyType):  # a replace()d model shares its parent's, frozen
                for x in a.params.values():
                    if isinstance(x, np.ndarray):
                        x.setflags(write=False)
                object.__setattr__(a, "params", MappingProxyType(dict(a.params)))
        put("point_at_origin", _frozen(~np.any(self.point_local != 0.0, axis=1)))
        put("joint_names", tuple(j.name for j in self.joints))
        put("_indices", MappingProxyType({
            kind: MappingProxyType({nm: i for i, nm in enumerate(names)})
            for kind, names in (("body", self.body_names), ("point", self.point_names), ("joint", self.joint_names))}))
        put("finger_arrays", _finger_arrays(self.linkages, self.mount_psi))
        put("armature", _frozen([a.params["armature"] for a in self.actuators]))
        ranges = np.array([a.range for a in self.actuators], dtype=float)
        for d, lk in enumerate(self.linkages):
            ranges[8 + d] = lk.usable_stroke  # where each finger's linkage assembles
        put("admissible_ranges", _frozen(ranges))
        put("control_joint_indices", _frozen([self.joint_index(nm) for nm in CONTROL_NAMES]))

    @property
    def tree_joints(self) -> tuple[Joint, ...]:
        return tuple(j for j in self.joints if not j.cut)

    def _index(self, kind: str, name: str) -> int:
        try:
            return self._indices[kind][name]
        except KeyError:
            raise ValueError(f"no {kind} named {name!r} in the model") from None

    def body_index(self, name: str) -> int:
        return self._index("body", name)

    def point_index(self, name: str) -> int:
        return self._index("point", name)

    def joint_index(self, name: str) -> int:
        return self._index("joint", name)


def _frozen(x: object) -> np.ndarray:
    """A read-only copy (a caller's array, later changed, cannot change the model)."""
    out = np.array(x)
    out.setflags(write=False)
    return out


def _finger_arrays(linkages: tuple[Linkage, ...], mount_psi: np.ndarray) -> Mapping[str, np.ndarray]:
    """The five linkages' constants as (5, ...) arrays, read-only."""
    finger_arrays: dict[str, np.ndarray] = {
        "O11": np.array([lk.O11 for lk in linkages]),
        "u": np.exp(1j * np.array([lk.alpha for lk in linkages])),
        "alpha": np.array([lk.alpha for lk in linkages]),
        "usable": np.array([lk.usable_stroke for lk in linkages]),
    }
    for k in ("rod", "proximal", "middle", "c12", "l15", "l17", "branch_A", "branch_B", "branch_D",
              "beta12", "beta15", "beta17", "cut_A", "cut_B", "cut_D", "s_ref"):
        finger_arrays[k] = np.array([getattr(lk, k) for lk in linkages])
    for k in ("O13", "O15", "A", "O17", "B", "D", "E"):
        finger_arrays[k] = np.array([getattr(lk, k) for lk in linkages])
    for k in ("A", "B", "D"):
        finger_arrays["r" + k] = np.abs(finger_arrays[k])  # bar lengths O13 A, O14 B, O16 D
        finger_arrays["g" + k] = np.angle(finger_arrays[k])  # their angles in the body frame
    finger_arrays["mount_R"] = tz(mount_psi)  # (5, 3, 3) finger 1's entry unused
    for x in finger_arrays.values():
        x.setflags(write=False)
    return MappingProxyType(finger_arrays)


# --------------------------------------------------------------------------- names


def finger_body(d: int, k: int) -> int:
    """Index of finger d's body k (11..17) in the body table."""
    return 10 + 7 * (d - 1) + (k - 11)


def _body_names() -> tuple[str, ...]:
    names = [f"arm_link_{i}" for i in range(1, 8)]
    names += ["thumb_rotation_link_8", "thumb_rotation_link_9", "finger_1_link_10"]
    names += [f"finger_{d}_link_{k}" for d in range(1, N_FINGERS + 1) for k in FINGER_LINKS]
    return tuple(names)


BODY_NAMES = _body_names()
PLATE = 6
LINK8, LINK9, THUMB10 = 7, 8, 9
FINGER_POINTS = ("O10", "O11", "O12", "A", "O13", "O14", "B", "O15", "O16", "D", "O17", "E")


def default_config_dir() -> Path:
    """Where the default YAML files are: $HANDARM_CONFIG_DIR, the source tree, else the share directory of
    the prefix this package is installed under (``<prefix>/share/handarm_ros/config``, where setup.py's
    data_files put them: a colcon install tree's ``install/handarm_ros``, a venv, ``sys.prefix``)."""
    env = os.environ.get("HANDARM_CONFIG_DIR")
    if env:
        return Path(env)
    here = Path(__file__).resolve()
    source = here.parents[2] / "config"
    if (source / "handarm.yaml").is_file():
        return source
    # <prefix>/lib/pythonX.Y/site-packages/handarm_ros/core/model.py
    for parent in here.parents:
        if parent.name in ("lib", "lib64"):
            share = parent.parent / "share" / "handarm_ros" / "config"
            if (share / "handarm.yaml").is_file():
                return share
            break
    import sys

    return Path(sys.prefix) / "share" / "handarm_ros" / "config"


def default_model_path() -> Path:
    return default_config_dir() / "handarm.yaml"
