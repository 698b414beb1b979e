"""The model's derived tables: what the algorithms need of a model, laid out
once per model (:func:`of`, cached: a model never changes) and never changed.

* :func:`subsystems`: the decoupled subsystems of section 6.1.12, in solving
  order, and :data:`MOMENT_UNKNOWNS`, the moment unknowns of each joint type;
* :func:`of` (:func:`pack`, cached per model): the model as contiguous arrays
  for the compiled kernels of :mod:`.fast` (:class:`FastModel`), handed to them
  as three flat read-only blobs (float, int, complex) with the default loads
  (:class:`Packed`).

The model module does not import this one: the layout is derived from a model,
the model does not carry it.

Nothing here computes mechanics: it only lays data out.
"""
from __future__ import annotations

import weakref
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from .elements import WORLD
from .model import (
    BODY_NAMES,
    CONTROL_NAMES,
    CONTROLLED_CYLINDRICAL,
    CONTROLLED_PRISMATIC,
    FREE_CYLINDRICAL,
    N_FINGERS,
    SPHERICAL,
    UNIVERSAL,
    finger_body,
)

if TYPE_CHECKING:
    from .model import Model

# Moment unknowns of each joint type (section 6.1): a controlled joint
# transmits a full moment, of which the drive component is the motor effort;
# a free cylindrical joint the two components normal to its axis; a universal
# joint only the component along the axis of the body it carries (x9, x12,
# x15, x17), which its two rotations leave locked; a spherical joint none.
MOMENT_UNKNOWNS = {CONTROLLED_CYLINDRICAL: 3, CONTROLLED_PRISMATIC: 3, FREE_CYLINDRICAL: 2, UNIVERSAL: 1, SPHERICAL: 0}


@dataclass(frozen=True)
class Subsystem:
    name: str
    bodies: np.ndarray  # (F, nb) body indices
    joints: np.ndarray  # (F, nj) joint indices


def subsystems(model: Model) -> tuple[Subsystem, ...]:
    """The decoupled subsystems of section 6.1.12, in solving order (outermost
    first); subsystems of the five fingers are stacked (F = 5) and solved as one."""
    J = model.joint_index
    fingers = range(1, N_FINGERS + 1)

    def fj(d: int, names: tuple[str, ...]) -> list[int]:
        return [J(f"finger_{d}_{nm}") for nm in names]

    out: list[Subsystem] = [
        Subsystem("O16 D O17 (bodies 16, 17)", np.array([[finger_body(d, 16), finger_body(d, 17)] for d in fingers]),
                   np.array([fj(d, ("joint_O16", "joint_D", "joint_O17")) for d in fingers])),
        Subsystem("O14 B O15 (bodies 14, 15)", np.array([[finger_body(d, 14), finger_body(d, 15)] for d in fingers]),
                   np.array([fj(d, ("joint_O14", "joint_B", "joint_O15")) for d in fingers])),
        Subsystem("O12 A O13 (bodies 12, 13)", np.array([[finger_body(d, 12), finger_body(d, 13)] for d in fingers]),
                   np.array([fj(d, ("joint_O12", "joint_A", "joint_O13")) for d in fingers])),
        Subsystem("O11 (body 11)", np.array([[finger_body(d, 11)] for d in fingers]),
                   np.array([fj(d, ("actuator",)) for d in fingers])),
        Subsystem("O9 F O10 (bodies 9, 10 of finger 1)",
                   np.array([[model.body_index("thumb_rotation_link_9"), model.body_index("finger_1_link_10")]]),
                   np.array([[J("thumb_rotation_joint_O9"), J("thumb_rotation_joint_F"),
                              J("thumb_rotation_joint_O10")]])),
        Subsystem("O8 (body 8)", np.array([[model.body_index("thumb_rotation_link_8")]]),
                   np.array([[J("thumb_rotation_joint")]])),
    ]
    for i in range(7, 0, -1):
        out.append(Subsystem(f"O{i} (body {i})", np.array([[i - 1]]), np.array([[J(f"arm_joint_{i}")]])))
    n_eq = sum(s.bodies.size * 6 for s in out)
    n_unknown = sum(s.joints.shape[0] * sum(3 + MOMENT_UNKNOWNS[model.joints[int(j)].thesis_type]
                                            for j in s.joints[0]) for s in out)
    if n_eq != 270 or n_unknown != 270 or sum(s.bodies.size for s in out) != len(model.body_names):
        raise AssertionError(f"subsystems cover {n_eq} equations and {n_unknown} unknowns, not 270")
    return tuple(out)


# thumb_c (complex): planar points of the four-bar in the plate plane
TC_O8, TC_O10, TC_CGF = 0, 1, 2  # CGF: exp(-i angle(F in frame 10))
# thumb_r (float)
TR_CRANK, TR_COUPLER, TR_LF, TR_BRANCH, TR_ANGF, TR_PLANEZ, TR_OFF = 0, 1, 2, 3, 4, 5, 6  # TR_OFF: 4 joint offsets
N_TR = TR_OFF + 4
# finger_c (complex, per finger)
FC_O11, FC_U, FC_O13, FC_O15, FC_O17 = 0, 1, 2, 3, 4
# exp(-i angle) of A in body 13, B in 14, D in 16: rotors of the bodies from their bars'
FC_CGA, FC_CGB, FC_CGD = 5, 6, 7
N_FC = 8
# finger_r (float, per finger)
(FR_ROD, FR_C12, FR_RA, FR_BRA, FR_GA, FR_PROX, FR_RB, FR_L15, FR_BRB, FR_GB, FR_MID, FR_RD, FR_L17, FR_BRD,
 FR_GD, FR_ALPHA, FR_OFF) = range(17)  # FR_OFF: 9 joint offsets (joints O12 .. D)
N_FR = FR_OFF + 9
# steps (int): one row per subsystem of one finger, in solving order
ST_KIND = 0  # 0: one body on one controlled joint; 1: bodies U, P (see dynamics_one); both closed form
# closed form: body, joint, joint point, parent body (-1: frame 0)
ST_BODY, ST_JOINT, ST_POINT, ST_PARENT = 1, 2, 3, 4
# pair: U, P, universal joint (child U), spherical cut (parent U, child P), free cylindrical (child P), their
# points, the parents of the universal and free joints, U's axis of the universal moment, P's two axes spanning
# the free joint's moment
(SP_U, SP_P, SP_JU, SP_JC, SP_JF, SP_PU, SP_PC, SP_PF, SP_PARU, SP_PARF, SP_AXU, SP_E1, SP_E2, SP_AXP) = range(1, 15)
N_ST = 15
# control (int): joint, child body, axis (child frame), 1 if prismatic
CT_JOINT, CT_CHILD, CT_AXIS, CT_PRISM = 0, 1, 2, 3

# spring_i columns: kind, then (linear) body a, body b, zero free length; (torsion) child, parent, axis
SI_KIND, SI_A, SI_B, SI_FLAG = 0, 1, 2, 3
N_SI = 4
LINEAR, TORSION = 0, 1
# spring_r columns: linear: a, b (3 each: from the body's centre of mass in its frame, or global for the
# frame 0), stiffness, free length, preload; torsion: stiffness, neutral, centre of the unwrapping, the
# joint frame (9, row-major: the child's frame at q = 0 in the parent's)
SR_A, SR_B, SR_K, SR_L0, SR_F0 = 0, 3, 6, 7, 8
SR_TK, SR_T0, SR_TC, SR_FRAME = 0, 1, 2, 3
N_SR = 12
N_BODIES = len(BODY_NAMES)
# loop failure codes, in the order the reference checks them: 2 * stage + 1 (bars cannot meet), + 2 (dead centre)
LOOP_NAMES = ("thumb four-bar O8 O9 F O10", "finger slider-crank O11 O12 A O13", "finger four-bar O13 O14 B O15",
              "finger four-bar O14 O16 D O17")
NONFINITE = 1 << 20  # status of a sample with a non-finite input


class FastModel(NamedTuple):
    """Everything the kernels need, as contiguous arrays (see the column constants above)."""

    arm_axes: np.ndarray  # (7,) int64
    arm_len: np.ndarray  # (6,)
    base: np.ndarray  # (4, 3): base position, then base rotation
    thumb_c: np.ndarray  # (3,) complex128
    thumb_r: np.ndarray  # (N_TR,)
    finger_c: np.ndarray  # (5, N_FC) complex128
    finger_r: np.ndarray  # (5, N_FR)
    mount: np.ndarray  # (5, 4, 3): frame-10 origin in frame 7, then its rotation (fingers 2-5)
    point_body: np.ndarray  # (P,) int64
    point_local: np.ndarray  # (P, 3)
    mass: np.ndarray  # (45,)
    inertia: np.ndarray  # (45, 3, 3) about the centre of mass, body frame
    steps: np.ndarray  # (S, N_ST) int64
    control: np.ndarray  # (13, 4) int64
    tips: np.ndarray  # (5, 2) int64: distal phalanx 16, point E
    armature: np.ndarray  # (13,) reflected rotor inertia of each actuator (model.armature)
    gravity: np.ndarray  # (3,) the model's (the wrappers pass gravity explicitly)
    spring_i: np.ndarray  # (S, springs.N_SI) int64: the springs of model.compensation (core.springs)
    spring_r: np.ndarray  # (S, springs.N_SR)


def _expected_joint_names() -> tuple[str, ...]:
    names = [f"arm_joint_{i}" for i in range(1, 8)]
    names += ["thumb_rotation_joint", "thumb_rotation_joint_O9", "thumb_rotation_joint_O10", "thumb_rotation_joint_F"]
    for d in range(1, N_FINGERS + 1):
        names += [f"finger_{d}_{n}" for n in ("actuator", "joint_O12", "joint_O13", "joint_O14", "joint_O15",
                                              "joint_O16", "joint_O17", "joint_A", "joint_B", "joint_D")]
    return tuple(names)


N_JOINTS = len(_expected_joint_names())


class Packed(NamedTuple):
    """The packed model: the FastModel, the three blobs its fields are views of, and the default loads
    (the model's gravity (3,), zero tip loads (1, 5, 3), and both as the one-sample kernel fast._dyn_one
    takes them, loads (33,): gravity, then zero tip forces and moments)."""

    fm: FastModel
    blobs: tuple[np.ndarray, np.ndarray, np.ndarray]
    gravity: np.ndarray
    zero_tips: np.ndarray
    loads: np.ndarray


_PACKED: weakref.WeakKeyDictionary[Model, Packed] = weakref.WeakKeyDictionary()
# the model asked last and its packing: a caller of one sample at a time asks for the same model on every
# call, and a weak reference's comparison costs less than the dictionary's look-up
_LAST: list[tuple[weakref.ref[Model], Packed]] = []


def of(model: Model) -> Packed:
    """The packed model of ``model``, laid out on first use and kept while the model lives (a model never
    changes: a changed one is a new model, packed afresh)."""
    for ref, last in _LAST:
        if ref() is model:
            return last
    pk = _PACKED.get(model)
    if pk is None:
        pk = _PACKED[model] = pack(model)
    _LAST[:] = [(weakref.ref(model), pk)]
    return pk


def pack(model: Model) -> Packed:
    """The model as the kernels' arrays, all read-only (:func:`of` keeps it per model)."""

    # The kernels hard-code the topology the reference kinematics hard-codes; refuse anything else.
    if model.body_names != BODY_NAMES or model.joint_names != _expected_joint_names():
        raise AssertionError("fast kernels need the standard body and joint tables of model.py")
    nb, npt = len(model.body_names), len(model.point_names)
    com = np.arange(npt - nb, npt)
    if not (np.array_equal(model.point_body[com], np.arange(nb)) and np.array_equal(model.point_local[com], model.com)):
        raise AssertionError("centres of mass must be the last points, one per body in order")
    fa = model.finger_arrays
    tb = model.thumb
    f64 = np.float64

    thumb_c = np.array([tb.O8, tb.O10, np.exp(-1j * np.angle(tb.F))], dtype=np.complex128)
    thumb_r = np.zeros(N_TR)
    thumb_r[[TR_CRANK, TR_COUPLER, TR_LF, TR_BRANCH, TR_ANGF, TR_PLANEZ]] = (
        tb.crank, tb.coupler, abs(tb.F), tb.branch, np.angle(tb.F), tb.plane_z)
    thumb_r[TR_OFF:TR_OFF + 4] = (0.0, tb.beta9, 0.0, tb.cut_F)

    finger_c = np.empty((N_FINGERS, N_FC), dtype=np.complex128)
    finger_c[:, FC_O11], finger_c[:, FC_U] = fa["O11"], fa["u"]
    finger_c[:, FC_O13], finger_c[:, FC_O15], finger_c[:, FC_O17] = fa["O13"], fa["O15"], fa["O17"]
    finger_c[:, FC_CGA], finger_c[:, FC_CGB], finger_c[:, FC_CGD] = (np.exp(-1j * fa[k]) for k in ("gA", "gB", "gD"))
    finger_r = np.empty((N_FINGERS, N_FR))
    for col, key in ((FR_ROD, "rod"), (FR_C12, "c12"), (FR_RA, "rA"), (FR_BRA, "branch_A"), (FR_GA, "gA"),
                     (FR_PROX, "proximal"), (FR_RB, "rB"), (FR_L15, "l15"), (FR_BRB, "branch_B"), (FR_GB, "gB"),
                     (FR_MID, "middle"), (FR_RD, "rD"), (FR_L17, "l17"), (FR_BRD, "branch_D"), (FR_GD, "gD"),
                     (FR_ALPHA, "alpha")):
        finger_r[:, col] = fa[key]
    zeros = np.zeros(N_FINGERS)
    finger_r[:, FR_OFF:] = np.stack([fa["beta12"], zeros, zeros, fa["beta15"], zeros, fa["beta17"],
                                     fa["cut_A"], fa["cut_B"], fa["cut_D"]], -1)
    mount = np.zeros((N_FINGERS, 4, 3))
    mount[:, 0] = model.mount_O10
    mount[:, 1:] = fa["mount_R"]

    # Subsystems of section 6.1.12, expanded per finger, in the reference's solving order.
    J = model.joints
    pidx = {n: i for i, n in enumerate(model.point_names)}
    steps = []
    for sub in subsystems(model):
        for fi in range(sub.bodies.shape[0]):
            bodies = [int(b) for b in sub.bodies[fi]]
            joints = [int(j) for j in sub.joints[fi]]
            types = [J[j].thesis_type for j in joints]
            row = np.zeros(N_ST, dtype=np.int64)
            if len(bodies) == 1 and len(joints) == 1 and MOMENT_UNKNOWNS[types[0]] == 3:
                j = J[joints[0]]
                if j.child != bodies[0]:
                    raise AssertionError(f"subsystem {sub.name}: joint {j.name} does not carry its body")
                row[[ST_KIND, ST_BODY, ST_JOINT, ST_POINT, ST_PARENT]] = (0, bodies[0], joints[0], pidx[j.point],
                                                                         j.parent)
            elif len(bodies) == 2 and sorted(types) == sorted((UNIVERSAL, SPHERICAL, FREE_CYLINDRICAL)):
                ju, jc, jf = (joints[types.index(t)] for t in (UNIVERSAL, SPHERICAL, FREE_CYLINDRICAL))
                u, p = J[ju].child, J[jf].child
                if not (sorted((u, p)) == sorted(bodies) and J[jc].parent == u and J[jc].child == p
                        and J[ju].parent not in bodies and J[jf].parent not in bodies):
                    raise AssertionError(f"subsystem {sub.name} is not universal U - spherical - free cylindrical P")
                ax = int(np.argmax(np.abs(J[jf].axis)))
                e1, e2 = (a for a in range(3) if a != ax)
                row[[ST_KIND, SP_U, SP_P, SP_JU, SP_JC, SP_JF, SP_PU, SP_PC, SP_PF, SP_PARU, SP_PARF, SP_AXU, SP_E1,
                     SP_E2, SP_AXP]] = (1, u, p, ju, jc, jf, pidx[J[ju].point], pidx[J[jc].point], pidx[J[jf].point],
                                        J[ju].parent, J[jf].parent, 0, e1, e2, ax)
            else:
                raise AssertionError(f"subsystem {sub.name}: no fast kernel for joints {types}")
            steps.append(row)
    control = np.array([[model.joint_index(n), J[model.joint_index(n)].child,
                         int(np.argmax(np.abs(J[model.joint_index(n)].axis))), int(J[model.joint_index(n)].prismatic)]
                        for n in CONTROL_NAMES], dtype=np.int64)
    tips = np.array([[finger_body(d, 16), pidx[f"finger_{d}_E"]] for d in range(1, N_FINGERS + 1)], dtype=np.int64)

    spring_i, spring_r = spring_tables(model)
    fm = FastModel(
        arm_axes=np.array(model.arm_axes, dtype=np.int64),
        arm_len=np.ascontiguousarray(model.arm_lengths, dtype=f64),
        base=np.ascontiguousarray(np.vstack([model.base_position, model.base_rotation]), dtype=f64),
        thumb_c=thumb_c, thumb_r=thumb_r, finger_c=finger_c, finger_r=finger_r, mount=mount,
        point_body=np.ascontiguousarray(model.point_body, dtype=np.int64),
        point_local=np.ascontiguousarray(model.point_local, dtype=f64),
        mass=np.ascontiguousarray(model.mass, dtype=f64),
        inertia=np.ascontiguousarray(model.inertia, dtype=f64),
        steps=np.array(steps, dtype=np.int64), control=control, tips=tips,
        armature=np.ascontiguousarray(model.armature, dtype=f64),
        gravity=np.ascontiguousarray(model.gravity, dtype=f64),
        spring_i=spring_i, spring_r=spring_r,
    )
    fm, blobs = _to_blobs(fm)
    gravity = np.array(model.gravity, dtype=f64)
    zero = np.zeros((1, N_FINGERS, 3))
    loads = np.concatenate([gravity, zero.ravel(), zero.ravel()])
    for x in (gravity, zero, loads):
        x.setflags(write=False)
    return Packed(fm, blobs, gravity, zero, loads)


def spring_tables(model: Model) -> tuple[np.ndarray, np.ndarray]:
    """The springs of model.compensation as the tables of :mod:`.springs`: int (S, N_SI), float (S, N_SR)."""
    comp = model.compensation
    rows = len(comp.linear_springs) + len(comp.torsion_springs)
    si = np.zeros((rows, N_SI), dtype=np.int64)
    sr = np.zeros((rows, N_SR))

    def rel(b: int, x: np.ndarray) -> np.ndarray:  # from the centre of mass (the kernel's moment point), body frame
        return x if b == WORLD else x - model.com[b]

    r = 0
    for s in comp.linear_springs:
        si[r] = (LINEAR, s.body_a, s.body_b, int(s.zero_free_length))
        sr[r, SR_A:SR_A + 3] = rel(s.body_a, s.a)
        sr[r, SR_B:SR_B + 3] = rel(s.body_b, s.b)
        sr[r, [SR_K, SR_L0, SR_F0]] = (s.stiffness, s.free_length, s.preload)
        r += 1
    for t in comp.torsion_springs:
        j = model.joints[t.joint]
        si[r] = (TORSION, j.child, j.parent, int(np.argmax(np.abs(j.axis))))
        lo, hi = model.actuators[CONTROL_NAMES.index(j.name)].range
        sr[r, [SR_TK, SR_T0, SR_TC]] = (t.stiffness, t.neutral, 0.5 * (lo + hi))
        sr[r, SR_FRAME:SR_FRAME + 9] = np.asarray(j.frame, dtype=float).ravel()
        r += 1
    return si, sr


# The kernels' entry points take the packed model as three flat arrays (float, int, complex), not as 17
# arrays: numba's dispatcher checks every argument's type on each call, at a cost per array. The FastModel's
# fields are views into them; an int header (17 x 5: blob, offset, shape) locates each.
_KIND = {np.dtype(np.float64): 0, np.dtype(np.int64): 1, np.dtype(np.complex128): 2}
N_HEADER = len(FastModel._fields) * 5


def _to_blobs(fm: FastModel) -> tuple[FastModel, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    parts: tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray]] = ([], [], [])
    sizes = [0, N_HEADER, 0]
    header = np.zeros((len(fm), 5), dtype=np.int64)
    for k, x in enumerate(fm):
        kind = _KIND[x.dtype]
        header[k, 0], header[k, 1] = kind, sizes[kind]
        header[k, 2:2 + x.ndim] = x.shape
        parts[kind].append(x.ravel())
        sizes[kind] += x.size
    fb = np.concatenate(parts[0])
    ib = np.concatenate([header.ravel()] + parts[1])
    cb = np.concatenate(parts[2])
    blobs: tuple[np.ndarray, np.ndarray, np.ndarray] = (fb, ib, cb)
    for b in blobs:
        b.setflags(write=False)
    views = []
    for k, x in enumerate(fm):
        kind, off = int(header[k, 0]), int(header[k, 1])
        views.append(blobs[kind][off:off + x.size].reshape(x.shape))
    return FastModel(*views), blobs
