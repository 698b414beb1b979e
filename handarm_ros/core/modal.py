"""Natural frequencies and mode shapes of the fingers, the hand or the whole robot (section 8.1),
with the joints' flexibility the thesis' FEM left out (section 8.3).

Linear model about one configuration of the model file:

* every body rigid, with its mass and inertia from the model; its small motion
  is the translation u of its centre of mass and a small rotation phi, both in
  the global frame (6 coordinates per body);
* every joint an elastic connection at its point: a stiffness in each direction
  that its thesis type locks (the reaction unknowns of section 6.1,
  ``packed.MOMENT_UNKNOWNS``: controlled and free joints lock three
  translations, a controlled joint three rotations, a free cylindrical the two
  normal to its axis, a universal the one about the x axis of the body it
  carries, a spherical none), and in the driven direction of an actuated joint
  the drive's stiffness (a servo's torsional, a linear actuator's axial);
* mass matrix M from the bodies (plus the servos' reflected rotor inertia on
  their joints' relative rotation), stiffness K = sum B_j^T k_j B_j over the
  joints, B_j the relative displacement of the joint's two bodies at its point
  in its directions, plus gravity's geometric stiffness from the static joint
  reactions (inverse dynamics at rest);
* K v = omega^2 M v solved by scipy.linalg.eigh.

The default stiffnesses and their provenance are in docs/vibrations.md. The generic assembly of
bodies and springs and the eigen solve are :mod:`~handarm_ros.core.modal_assembly`; the phalanges as
elastic beams :mod:`~handarm_ros.core.modal_beams`; this module builds the hand-arm model's bodies and
springs at a pose, describes the modes, and sweeps and fits them (tables 8.1-8.2).
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy import optimize

from .data import Loads
from .dynamics import inverse_dynamics
from .errors import ModalError
from .kinematics import kinematics
from .modal_assembly import Spring, assemble, modes, spring_map
from .modal_beams import ElasticPhalanges, is_phalanx, phalanx_beam
from .model import (
    CONTROL_NAMES,
    CONTROLLED_CYLINDRICAL,
    CONTROLLED_PRISMATIC,
    FREE_CYLINDRICAL,
    PLATE,
    SPHERICAL,
    UNIVERSAL,
    Model,
    finger_body,
)
from .packed import MOMENT_UNKNOWNS
from .rotations import skew


# Translational and rotational stiffness of each locked direction, per thesis joint type. A pin of
# d = 3 mm in a printed bore (PLA/PETG, E ~ 3 GPa) of bearing length L = 4 mm: radial stiffness ~ E L =
# 1.2e7 N/m, halved for the clearance of a printed fit; the moment of the two bearing ends, k_t L^2 / 4 =
# 48 N m/rad, rounded down to 40. docs/vibrations.md argues them; the fit (modal-fit) scales them all.
JOINT_TRANSLATIONAL = 6.0e6  # N/m
JOINT_ROTATIONAL = 40.0  # N m/rad


@dataclass(frozen=True)
class Stiffness:
    """Joint stiffnesses. ``per_type`` maps a thesis joint type to (translational N/m, rotational N m/rad)
    of its locked directions; ``servo`` (N m/rad) and ``rod`` (N/m) are the drives' stiffness along their
    driven direction, None for the position loop's (stall effort over the proportional band, from the
    actuator model); ``scale`` multiplies every one of them, ``drive_scale`` the drives' again."""

    per_type: dict = field(default_factory=lambda: {
        t: (JOINT_TRANSLATIONAL, JOINT_ROTATIONAL)
        for t in (CONTROLLED_CYLINDRICAL, CONTROLLED_PRISMATIC, FREE_CYLINDRICAL, UNIVERSAL, SPHERICAL)})
    servo: float | None = None
    rod: float | None = None
    scale: float = 1.0
    drive_scale: float = 1.0

    def scaled(self, s: float) -> Stiffness:
        return replace(self, scale=self.scale * s)


def drive_stiffness(model: Model, stiffness: Stiffness) -> np.ndarray:
    """(13,) stiffness of each drive along its joint: N m/rad (servos), N/m (linear actuators).

    The position loop's static stiffness: full effort (stall torque or force) is commanded beyond an
    error of no-load speed / loop gain (the actuator model, docs/actuators.md), so the loop holds like a
    spring of stall * loop_gain / no_load_speed: 2.7 N m/rad (LFD-06), 3.2e5 N/m (linear actuator).
    """
    out = np.empty(len(model.actuators))
    for i, a in enumerate(model.actuators):
        p = a.params
        if a.kind == "servo":
            out[i] = stiffness.servo if stiffness.servo is not None else \
                p["stall_torque"] * p["loop_gain"] / p["no_load_speed"]
        else:
            out[i] = stiffness.rod if stiffness.rod is not None else \
                p["stall_force"] * p["loop_gain"] / p["nominal_speed"]
    return out * stiffness.scale * stiffness.drive_scale



# --------------------------------------------------------------------------- the hand-arm model

LINK_WORDS = {11: "actuator rod", 12: "connecting rod O12A", 13: "proximal phalanx", 14: "middle phalanx",
              15: "link O15B", 16: "distal phalanx", 17: "link O17D"}
SCOPES = ("finger", "hand", "arm")


def scope_bodies(model: Model, scope: str, finger: int | None = None) -> np.ndarray:
    """Indices of the free bodies: one finger on its fixed base (bodies 11-17; finger 1's thumb plate,
    which carries its actuator, is the support of the thesis' test), the hand (plate, thumb four-bar and
    fingers) on the wrist joint O7 of a fixed forearm, or the whole robot on the ground."""
    if scope == "finger":
        if finger not in (1, 2, 3, 4, 5):
            raise ModalError(f"finger must be 1 ... 5, got {finger}")
        return np.array([finger_body(finger, k) for k in range(11, 18)])
    if scope == "hand":
        return np.arange(PLATE, len(model.body_names))
    if scope == "arm":
        return np.arange(len(model.body_names))
    raise ModalError(f"scope must be one of {', '.join(SCOPES)}, got {scope!r}")


def finger_stroke(model: Model, finger: int, theta: float) -> float:
    """Stroke of finger's actuator that sets theta_13 (rad, the flexion of fig. 8.1) inside its usable
    stroke; theta = 0 is the extended reference pose."""
    lo, hi = model.linkages[finger - 1].usable_stroke
    j = model.joint_index(f"finger_{finger}_joint_O13")
    col = CONTROL_NAMES.index(f"finger_{finger}_actuator")
    grid = np.linspace(lo, hi, 201)
    base = pose(model)
    q = np.tile(base, (grid.size, 1))
    q[:, col] = grid
    th = kinematics(model, q).jq[:, j]
    if not (th.min() - 1e-12 <= theta <= th.max() + 1e-12):
        raise ModalError(f"finger {finger}: theta_13 = {np.degrees(theta):.2f} deg is outside what its usable "
                         f"stroke reaches, {np.degrees(th.min()):.2f} ... {np.degrees(th.max()):.2f} deg")
    k = int(np.argmin(np.abs(th - theta)))
    if abs(th[k] - theta) < 1e-12:
        return float(grid[k])

    def err(s: float) -> float:
        qq = base.copy()[None]
        qq[0, col] = s
        return kinematics(model, qq).jq[0, j] - theta

    sign = np.sign(th - theta)
    i = int(np.flatnonzero(sign[:-1] * sign[1:] <= 0)[0])
    return float(optimize.brentq(err, grid[i], grid[i + 1], xtol=1e-13))


def pose(model: Model, thetas: dict[int, float] | None = None, q: npt.ArrayLike | None = None) -> np.ndarray:
    """(13,) configuration: q (default the arm at 0, the thumb at its reference) with each finger d of
    ``thetas`` flexed to theta_13 = thetas[d] rad; the other fingers extended (theta_13 = 0)."""
    out = np.zeros(len(CONTROL_NAMES)) if q is None else np.array(q, float)
    if q is None:
        out[7] = model.thumb.psi78_ref
        for d in range(1, 6):
            out[8 + d - 1] = model.linkages[d - 1].s_ref
    for d, th in (thetas or {}).items():
        out[8 + d - 1] = finger_stroke(model, d, th)
    return out


@dataclass(frozen=True)
class Mode:
    frequency: float  # Hz (negative: unstable, omega^2 < 0)
    shape: np.ndarray = field(repr=False)  # (6n,) M-normalised
    energy: dict = field(repr=False)  # body name -> share of the kinetic energy
    lateral_share: float = 0.0  # share of the translational kinetic energy along the finger's y (hand, arm: z7)
    rotation_share: float = 0.0  # share of the kinetic energy in rotations about the centres of mass
    description: str = ""
    strain: dict = field(repr=False, default_factory=dict)  # joint name -> share of the elastic energy


@dataclass(frozen=True)
class ModalResult:
    scope: str
    finger: int | None
    q: np.ndarray
    bodies: np.ndarray  # free bodies (model indices)
    modes: tuple[Mode, ...]
    M: np.ndarray = field(repr=False)
    K: np.ndarray = field(repr=False)
    com: np.ndarray = field(repr=False)  # (n, 3) global centres of mass of the free bodies
    R: np.ndarray = field(repr=False)  # (n, 3, 3)
    plate_normal: np.ndarray = field(repr=False)
    elastic: bool = False  # phalanges as beams: the coordinates are not 6 per body
    group_body: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0, int))  # (G,) body of each group
    group_ref: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 3)))  # (G, 3) its point

    def displacement(self, mode: int, body: int, x: npt.ArrayLike) -> np.ndarray:
        """Displacement along a mode of the material point at x (global) of model body ``body``."""
        x = np.asarray(x, float)
        gs = np.flatnonzero(self.group_body == body)
        if gs.size == 0:
            return np.zeros(3)
        g = int(gs[np.argmin(np.linalg.norm(self.group_ref[gs] - x, axis=1))])
        v = self.modes[mode].shape[6 * g:6 * g + 6]
        return v[:3] + np.cross(v[3:], x - self.group_ref[g])

    @property
    def frequencies(self) -> np.ndarray:
        return np.array([m.frequency for m in self.modes])


def body_words(model: Model, b: int) -> str:
    nm = model.body_names[b]
    if nm.startswith("finger_") and "_link_" in nm:
        d, k = nm.split("_")[1], int(nm.rsplit("_", 1)[1])
        return f"finger {d} {LINK_WORDS.get(k, 'thumb plate')}"
    if nm == "arm_link_7":
        return "hand plate"
    return nm.replace("_", " ")


def _describe(model: Model, groups: Sequence[tuple[int, slice]], M: np.ndarray, v: np.ndarray, lateral: np.ndarray,
              finger: bool) -> tuple[dict[str, float], float, float, str]:
    """Which bodies move (share of the kinetic energy >= 10 %) and in which plane: the share of the
    translational kinetic energy along ``lateral`` (a finger's y axis, normal to its flexion plane; for
    the hand and the arm the plate's normal z7). Along a finger's y: bending in a plane parallel to the
    plate (the thesis' first mode); across it: in the flexion plane, perpendicular to the plate.

    groups: (model body, slice of its coordinates) for each node (a rigid body is one node: its centre
    of mass; an elastic phalanx several). v is in centre-of-mass terms for rigid bodies."""
    Mv = M @ v
    total = float(v @ Mv)
    e: dict[int, float] = {}
    t_all = t_lat = 0.0
    for b, sl in groups:
        e[b] = e.get(b, 0.0) + float(v[sl] @ Mv[sl]) / total
        u = v[sl][:3]
        m = float(np.mean(np.diag(M)[sl][:3]))  # the node's translational mass (exact for a rigid body)
        t_all += m * float(u @ u)
        t_lat += m * float(u @ lateral) ** 2
    along = t_lat / t_all if t_all > 0 else 0.0
    rot = max(0.0, 1.0 - t_all / total)
    energy = {model.body_names[b]: x for b, x in e.items()}
    ranked = sorted(e.items(), key=lambda kv: -kv[1])
    words = [body_words(model, b) for b, x in ranked if x >= 0.1][:4]
    if finger:  # one finger: "finger 3 " on every name says nothing
        words = [w.split(" ", 2)[2] for w in words]
    share = float(sum(x for _, x in ranked if x >= 0.1))
    parallel = along >= 0.5 if finger else along < 0.5
    plane = "in a plane parallel to the plate" if parallel else "in a plane perpendicular to the plate"
    verb = "moves" if len(words) == 1 else "move"
    if rot >= 0.5:
        verb, plane = ("twists", "about its own axis") if len(words) == 1 else ("twist", "about their own axes")
    desc = f"{', '.join(words)} {verb} {plane} ({share:.0%} of the kinetic energy)"
    return energy, along, rot, desc


def analyse_pose(model: Model, q: npt.ArrayLike, scope: str = "finger", finger: int | None = None,
                 stiffness: Stiffness | None = None, *, gravity: bool = True, armature: bool = True,
                 reference: str = "com", count: int | None = 10,
                 elastic: ElasticPhalanges | None = None) -> ModalResult:
    """The first ``count`` modes of ``scope`` at configuration q (13,). ``elastic``: the phalanges as
    beams (then without gravity's geometric stiffness, see ElasticPhalanges)."""
    stiffness = stiffness or Stiffness()
    if elastic is not None:
        gravity = False
    if reference not in ("com", "origin"):
        raise ModalError(f"reference must be com or origin, got {reference!r}")
    q = np.asarray(q, float).reshape(1, -1)
    bodies = scope_bodies(model, scope, finger)
    kin = kinematics(model, q)
    nb = len(model.body_names)
    where = -np.ones(nb, dtype=int)
    where[bodies] = np.arange(bodies.size)
    R = kin.R[0, bodies]
    com = kin.p[0, -nb:][bodies]
    inertia = np.einsum("bij,bjk,blk->bil", R, model.inertia[bodies], R)
    if gravity and np.any(model.gravity):
        dyn = inverse_dynamics(model, q, loads=Loads())
        F, Mo = dyn.R[0], dyn.M[0]
    else:
        F = Mo = np.zeros((len(model.joints), 3))
    drives = drive_stiffness(model, stiffness)
    arm = model.armature
    springs, names = [], []
    for ji, j in enumerate(model.joints):
        p = where[j.parent] if j.parent >= 0 else -1
        c = where[j.child]
        if p < 0 and c < 0:
            continue
        kt, kr = stiffness.per_type[j.thesis_type]
        kt, kr = kt * stiffness.scale, kr * stiffness.scale
        ax = int(np.argmax(np.abs(j.axis)))
        k = np.full(6, kt)
        nrot = MOMENT_UNKNOWNS[j.thesis_type]
        if nrot == 3:
            k[3:] = kr
        elif nrot == 2:
            k[3:] = kr
            k[3 + ax] = 0.0
        elif nrot == 1:  # universal: the rotation about x of the body it carries (packed.MOMENT_UNKNOWNS)
            k[3:] = 0.0
            k[3] = kr
        else:
            k[3:] = 0.0
        a = 0.0
        if j.thesis_type in (CONTROLLED_CYLINDRICAL, CONTROLLED_PRISMATIC):
            ci = CONTROL_NAMES.index(j.name)
            k[(0 if j.prismatic else 3) + ax] = drives[ci]
            # servos back-drive their rotor through the gears: its reflected inertia moves with the joint;
            # a linear actuator's lead screw does not back-drive, its rotor stays still
            a = float(arm[ci]) if (armature and not j.prismatic) else 0.0
        names.append(j.name)
        springs.append(Spring(p, c, kin.p[0, model.point_index(j.point)], kin.R[0, j.child], k,
                              force=F[ji], moment=Mo[ji], armature=a, axis=ax))
    ref = com.copy() if reference == "com" else kin.origin[0, bodies].copy()
    # coordinate groups: one per rigid body, (elements + 1) nodes per elastic phalanx
    beams = {} if elastic is None else {i: phalanx_beam(model, int(b), R[i], com[i], elastic)
                                        for i, b in enumerate(bodies) if is_phalanx(model, int(b), elastic)}
    node_of: list[int] = []
    g_body: list[int] = []
    g_mass: list[float] = []
    g_com: list[np.ndarray] = []
    g_inertia: list[np.ndarray] = []
    g_ref: list[np.ndarray] = []
    for i, b in enumerate(bodies):
        node_of.append(len(g_body))
        # a beam's nodes carry its mass through its own matrices; a rigid body, at its centre of mass
        parts = [(x, 0.0, x, np.zeros((3, 3))) for x in beams[i].nodes] if i in beams else \
            [(com[i], float(model.mass[b]), ref[i], inertia[i])]
        for c_, m_, r_, j_ in parts:
            g_body.append(int(b))
            g_mass.append(m_)
            g_com.append(c_)
            g_inertia.append(j_)
            g_ref.append(r_)

    def group(i: int, x: np.ndarray) -> int:  # the coordinate group of body i that carries the point x
        if i < 0:
            return -1
        if i not in beams:
            return node_of[i]
        return node_of[i] + int(np.argmin(np.linalg.norm(beams[i].nodes - x, axis=1)))

    springs = [replace(sp, parent=group(sp.parent, sp.point), child=group(sp.child, sp.point)) for sp in springs]
    weight = np.array(g_mass)[:, None] * model.gravity[None] if gravity else None
    Mm, K = assemble(g_mass, g_com, g_inertia, springs, reference=np.array(g_ref), weight=weight)
    for i, bm in beams.items():
        sl = slice(6 * node_of[i], 6 * node_of[i] + bm.K.shape[0])
        Mm[sl, sl] += bm.M
        K[sl, sl] += bm.K
    freqs, V = modes(Mm, K, count)
    # mode descriptions in centre-of-mass terms, whatever the coordinates
    ng = len(g_body)
    T = np.eye(6 * ng)
    for g in range(ng):
        if g_mass[g] > 0:
            T[6 * g:6 * g + 3, 6 * g + 3:6 * g + 6] = -skew(g_com[g] - g_ref[g])  # u_com = u_ref + phi x (c - r)
    Vc = T @ V
    Mc = np.linalg.solve(T.T, np.linalg.solve(T.T, Mm.T).T)  # the same kinetic energy in those terms
    groups = [(g_body[g], slice(6 * g, 6 * g + 6)) for g in range(ng)]
    n_plate = kin.R[0, PLATE][:, 2]
    lateral = kin.R[0, bodies[2]][:, 1] if scope == "finger" else n_plate  # y13: normal to the flexion plane
    Bs = [spring_map(sp, ng, np.array(g_ref)) for sp in springs]
    out = []
    for i in range(freqs.size):
        energy, normal, rot, desc = _describe(model, groups, Mc, Vc[:, i], lateral, scope == "finger")
        se = np.array([float(np.sum(sp.k * (B @ V[:, i]) ** 2)) for sp, B in zip(springs, Bs, strict=True)])
        if beams:
            se = np.append(se, sum(float(V[6 * node_of[j]:6 * node_of[j] + bm.K.shape[0], i]
                                         @ bm.K @ V[6 * node_of[j]:6 * node_of[j] + bm.K.shape[0], i])
                                   for j, bm in beams.items()))
        se = se / se.sum() if se.sum() > 0 else se
        labels = names + (["the phalanges' bending"] if beams else [])
        strain = {nm: float(x) for nm, x in sorted(zip(labels, se, strict=True), key=lambda t: -t[1]) if x >= 0.01}
        if strain:
            top = next(iter(strain))
            desc += (f"; {top} takes" if top.startswith("the ") else f"; the joint {top} takes") + \
                f" {strain[top]:.0%} of the elastic energy"
        out.append(Mode(float(freqs[i]), V[:, i], energy, normal, rot, desc, strain))
    return ModalResult(scope, finger, q[0], bodies, tuple(out), Mm, K, com, R, n_plate, elastic=bool(beams),
                       group_body=np.array(g_body), group_ref=np.array(g_ref))


def analyse_finger(model: Model, finger: int, theta: float = 0.0, stiffness: Stiffness | None = None,
                   **kw: Any) -> ModalResult:
    """One finger on its fixed base, flexed to theta_13 = theta (rad)."""
    return analyse_pose(model, pose(model, {finger: theta}), "finger", finger, stiffness, **kw)


# Section 8.1's poses: extended, and flexed to theta_13-1 = 64 deg, theta_13-2-5 = 32 deg, in 8 and 4 deg steps
FLEXED = {1: np.radians(64.0), 2: np.radians(32.0), 3: np.radians(32.0), 4: np.radians(32.0), 5: np.radians(32.0)}


def sweep_angles(finger: int) -> np.ndarray:
    """Tables 8.1-8.2: theta from 0 to the flexed pose in 8 steps (8 deg for finger 1, 4 deg for 2-5)."""
    return np.linspace(0.0, FLEXED[finger], 9)


def sweep(model: Model, finger: int, stiffness: Stiffness | None = None, thetas: npt.ArrayLike | None = None,
          count: int = 4, **kw: Any) -> tuple[np.ndarray, list[ModalResult]]:
    thetas = sweep_angles(finger) if thetas is None else np.asarray(thetas, float)
    return thetas, [analyse_finger(model, finger, float(t), stiffness, count=count, **kw) for t in thetas]


def hand_pose(model: Model, flexed: bool) -> np.ndarray:
    return pose(model, FLEXED if flexed else {d: 0.0 for d in range(1, 6)})


def fit_scale(model: Model, target_hz: float, stiffness: Stiffness | None = None, finger: int = 1,
              theta: float = 0.0, bounds: tuple[float, float] = (1e-8, 1e8), **kw: Any) -> float:
    """Factor on every joint stiffness that makes ``finger``'s first frequency (the thesis' test set-up:
    the finger and its actuator on a fixed support, extended) equal to target_hz. Gravity's part does not
    scale, so this is a root search (brentq on log scale), not a square law."""
    stiffness = stiffness or Stiffness()
    if not (np.isfinite(target_hz) and target_hz > 0):
        raise ModalError(f"target frequency must be positive, got {target_hz}")
    q = pose(model, {finger: theta})

    def f1(log_s: float) -> float:
        r = analyse_pose(model, q, "finger", finger, stiffness.scaled(float(np.exp(log_s))), count=1, **kw)
        return r.frequencies[0] - target_hz

    lo, hi = np.log(bounds[0]), np.log(bounds[1])
    flo, fhi = f1(lo), f1(hi)
    if flo > 0 or fhi < 0:
        raise ModalError(f"no stiffness scale in {bounds[0]:g} ... {bounds[1]:g} gives {target_hz:g} Hz "
                         f"(from {flo + target_hz:.4g} to {fhi + target_hz:.4g} Hz)")
    return float(np.exp(optimize.brentq(f1, lo, hi, xtol=1e-12, rtol=1e-12)))
