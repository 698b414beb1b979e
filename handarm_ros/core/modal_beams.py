"""The phalanges as elastic beams for the modal analysis (section 8.3's flexibility of the bodies,
which the thesis' FEM gives and its rigid model leaves out): a box section found from each body's own
mass and inertia, PyNite's 3D frame elements, the sections' rotary inertia lumped on the nodes so that a
rigid beam has exactly the body's mass and inertia. :mod:`handarm_ros.core.modal` joins the beams' nodes
to the rest of the model's springs.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import ModalError
from .model import Model
from .rotations import skew


PLA_MODULUS = 3.5e9  # Pa, printed PLA along its layers (datasheets give 2.3 ... 3.6 GPa)
PLA_DENSITY = 1240.0  # kg/m^3


@dataclass(frozen=True)
class ElasticPhalanges:
    """The phalanges (bodies 13, 14, 16 of each finger) as beams along their x axis, from PyNite's 3D
    frame elements (pynitefea): a box section w (lateral, y) x h (z) and length L = 2 x_com found from
    the body's own mass and inertia (the box of uniform density that has them), the modulus of solid PLA
    scaled by the part's density over PLA's (a printed part's infill: the rule of mixtures), nu 0.35.
    The cross-sections' rotary inertia, which the Euler-Bernoulli mass leaves out, is lumped on the
    nodes, so a rigid phalanx has exactly the model's mass and inertia. Gravity's geometric stiffness is
    left out in this mode (at most 6e-4 of a finger's frequencies, measured on the rigid model)."""

    modulus: float = PLA_MODULUS
    density: float = PLA_DENSITY
    poisson: float = 0.35
    elements: int = 4
    links: tuple[int, ...] = (13, 14, 16)


@dataclass(frozen=True)
class Beam:
    nodes: np.ndarray  # (n + 1, 3) global
    K: np.ndarray  # 6(n + 1) square, global directions
    M: np.ndarray
    section: dict  # L, w, h, A, Iy, Iz, J, E, rho


def is_phalanx(model: Model, b: int, elastic: ElasticPhalanges) -> bool:
    nm = model.body_names[b]
    return nm.startswith("finger_") and int(nm.rsplit("_", 1)[1]) in elastic.links


def box_section(mass: float, com_x: float, inertia: np.ndarray) -> dict:
    """The box of uniform density along x from 0 to L = 2 com_x with the body's principal inertia:
    Iyy = m (L^2 + h^2) / 12, Izz = m (L^2 + w^2) / 12; its area, second moments and Roark's torsion
    constant of a rectangle."""
    L = 2.0 * com_x
    h2 = 12.0 * inertia[1, 1] / mass - L * L
    w2 = 12.0 * inertia[2, 2] / mass - L * L
    if not (L > 0 and h2 > 0 and w2 > 0):
        raise ModalError(f"no box of length {L:g} m has this inertia: not a phalanx-like body")
    w, h = float(np.sqrt(w2)), float(np.sqrt(h2))
    a, c = max(w, h), min(w, h)
    return {"L": L, "w": w, "h": h, "A": w * h, "Iy": w * h**3 / 12, "Iz": h * w**3 / 12,
            "J": a * c**3 * (1 / 3 - 0.21 * c / a * (1 - c**4 / (12 * a**4))), "rho": mass / (w * h * L)}


def beam_matrices(L: float, n: int, E: float, G: float, A: float, Iy: float, Iz: float, J: float,
                  rho: float) -> tuple[np.ndarray, np.ndarray]:
    """Stiffness and consistent mass (6(n+1) square) of a straight beam along x from 0 to L in n frame
    elements, local y and z along y and z, nodes' DOFs (dx dy dz rx ry rz): PyNite's Member3D matrices."""
    try:
        from Pynite import FEModel3D
    except ImportError:
        raise ModalError("elastic phalanges need PyNite: pip install pynitefea==3.2.0") from None
    fe = FEModel3D()
    for i in range(n + 1):
        fe.add_node(f"N{i}", L * i / n, 0.0, 0.0)
    fe.add_material("m", E=E, G=G, nu=E / (2 * G) - 1, rho=rho)
    fe.add_section("s", A=A, Iy=Iy, Iz=Iz, J=J)
    for i in range(n):
        fe.add_member(f"M{i}", f"N{i}", f"N{i + 1}", "m", "s")
    fe.add_member_self_weight("FY", 1.0, "Case 1")  # PyNite's mass comes from self-weight over g = 1
    fe.add_load_combo("Combo 1", {"Case 1": 1.0})
    K = np.zeros((6 * (n + 1), 6 * (n + 1)))
    M = np.zeros_like(K)
    for i in range(n):
        member = fe.members[f"M{i}"]
        member.descritize()
        (el,) = member.sub_members.values()
        sl = slice(6 * i, 6 * i + 12)
        K[sl, sl] += el.Ke()
        M[sl, sl] += el.M("Combo 1", "Y", 1.0)
    return K, M


# A phalanx as a beam: its nodes (n + 1, 3) along x, stiffness and mass (body frame), its box section
BodyBeam = tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, float]]
# body-frame matrices by (mass, com, inertia, ElasticPhalanges): the same in every pose
_BEAMS: dict[tuple[float, float, bytes, ElasticPhalanges], BodyBeam] = {}


def body_beam(m: float, com_x: float, J: np.ndarray, elastic: ElasticPhalanges, name: str) -> BodyBeam:
    key = (m, com_x, J.tobytes(), elastic)
    if key in _BEAMS:
        return _BEAMS[key]
    sec = box_section(m, com_x, J)
    E = elastic.modulus * sec["rho"] / elastic.density
    G = E / (2 * (1 + elastic.poisson))
    sec["E"] = E
    n = elastic.elements
    Kb, Mb = beam_matrices(sec["L"], n, E, G, sec["A"], sec["Iy"], sec["Iz"], sec["J"], sec["rho"])
    x = np.zeros((n + 1, 3))
    x[:, 0] = np.linspace(0.0, sec["L"], n + 1)
    c = np.array([sec["L"] / 2, 0.0, 0.0])
    rig = np.zeros((6 * (n + 1), 6))  # rigid motions of the nodes: translation u and rotation phi at c
    for i in range(n + 1):
        rig[6 * i:6 * i + 3, :3] = np.eye(3)
        rig[6 * i:6 * i + 3, 3:] = -skew(x[i] - c)
        rig[6 * i + 3:6 * i + 6, 3:] = np.eye(3)
    missing = J - (rig.T @ Mb @ rig)[3:, 3:]  # the sections' rotary inertia (and torsion's shortfall)
    if np.linalg.eigvalsh(missing).min() < -1e-9 * np.trace(J):
        raise ModalError(f"{name}: the beam has more inertia than the body")
    for i in range(n + 1):
        Mb[6 * i + 3:6 * i + 6, 6 * i + 3:6 * i + 6] += missing / (n + 1)
    _BEAMS[key] = (x, Kb, Mb, sec)
    return _BEAMS[key]


def phalanx_beam(model: Model, b: int, R: np.ndarray, com: np.ndarray, elastic: ElasticPhalanges) -> Beam:
    """Body b as a beam in the pose (R, com): nodes and matrices in global directions."""
    x, Kb, Mb, sec = body_beam(float(model.mass[b]), float(model.com[b][0]), model.inertia[b], elastic,
                                model.body_names[b])
    T = np.kron(np.eye(2 * x.shape[0]), R)  # body frame to global, for every 3-vector
    origin = com - R @ np.asarray(model.com[b])  # the body frame's origin
    return Beam(origin + x @ R.T, T @ Kb @ T.T, T @ Mb @ T.T, dict(sec))

