"""Small vibrations of rigid bodies joined by elastic joints: the mass and stiffness matrices of the
linear model about an equilibrium, with the geometric stiffness of the static reactions, and its modes
(the generic half of section 8.1's analysis; :mod:`handarm_ros.core.modal` builds the hand-arm model's
bodies and springs and calls these).

Each body has 6 coordinates, the translation of a reference point and a small rotation, both in the
global frame; a spring penalises the relative displacement of its two bodies at its point along its
directions. K v = omega^2 M v is solved by scipy.linalg.eigh on the reciprocal pencil (see :func:`modes`).
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
from scipy import linalg

from .errors import ModalError
from .rotations import skew


@dataclass(frozen=True)
class Spring:
    """An elastic joint between two bodies (indices into the free bodies; -1 for the fixed ground)."""

    parent: int
    child: int
    point: np.ndarray  # (3,) global
    frame: np.ndarray  # (3, 3) global, columns: the directions of k
    k: np.ndarray  # (6,) translational along the columns, then rotational about them
    force: np.ndarray = field(default_factory=lambda: np.zeros(3))  # static force on the child, global
    moment: np.ndarray = field(default_factory=lambda: np.zeros(3))  # static moment on the child, global
    armature: float = 0.0  # rotor inertia on the relative rotation about frame[:, axis]
    axis: int = 0


def spring_map(s: Spring, n: int, ref: np.ndarray) -> np.ndarray:
    """(6, 6n) B of a spring: the child's displacement relative to the parent's at the spring's point,
    translations then rotations, along the spring's directions."""
    B = np.zeros((6, 6 * n))
    for b, sign in ((s.child, 1.0), (s.parent, -1.0)):
        if b >= 0:
            B[:3, 6 * b:6 * b + 3] += sign * s.frame.T
            B[:3, 6 * b + 3:6 * b + 6] += -sign * s.frame.T @ skew(s.point - ref[b])
            B[3:, 6 * b + 3:6 * b + 6] += sign * s.frame.T
    return B


def assemble(mass: npt.ArrayLike, com: npt.ArrayLike, inertia: npt.ArrayLike, springs: Sequence[Spring],
             reference: np.ndarray | None = None,
             weight: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Mass and stiffness matrices (6n x 6n) of n rigid bodies joined by springs.

    mass (n,), com (n, 3) global centres of mass, inertia (n, 3, 3) global, about the centre of mass.
    Coordinates of body b: translation of its point ``reference[b]`` (default the centre of mass) and
    small rotation, global frame. A displacement at x is u_b + phi_b x (x - r_b). weight (n, 3): each
    body's weight m g, a dead load at its centre of mass (no stiffness when the reference is the centre of
    mass; the springs' static forces must balance it for the pose to be an equilibrium).
    """
    mass = np.asarray(mass, float)
    com = np.asarray(com, float)
    inertia = np.asarray(inertia, float)
    n = mass.size
    ref = com if reference is None else np.asarray(reference, float)
    M = np.zeros((6 * n, 6 * n))
    for b in range(n):
        d = com[b] - ref[b]  # the centre of mass seen from the reference point
        S = skew(d)
        sl = slice(6 * b, 6 * b + 6)
        M[sl, sl] = np.block([[mass[b] * np.eye(3), -mass[b] * S],
                              [mass[b] * S, inertia[b] - mass[b] * S @ S]])  # parallel axes
    K = np.zeros_like(M)
    for s in springs:
        B = spring_map(s, n, ref)
        K += B.T @ (s.k[:, None] * B)
        if s.armature:
            a = B[3 + s.axis]
            M += s.armature * np.outer(a, a)
        # Geometric stiffness of the static reactions: the force F on the child at x (and -F on the
        # parent) as a dead load moves to second order with phi x (phi x r), which adds
        # 1/2 phi^T [(F.r) I - (F r^T + r F^T)/2] phi to the potential energy; the moment's spring
        # composes rotations, R_p^T R_c = exp(phi_c - phi_p - phi_p x phi_c / 2 + ...) (BCH), which adds
        # -1/2 phi_p^T [M]x phi_c.
        for b, f in ((s.child, s.force), (s.parent, -s.force)):
            if b < 0 or not np.any(f):
                continue
            r = s.point - ref[b]
            G = np.dot(f, r) * np.eye(3) - 0.5 * (np.outer(f, r) + np.outer(r, f))
            K[6 * b + 3:6 * b + 6, 6 * b + 3:6 * b + 6] += G
        if s.parent >= 0 and s.child >= 0 and np.any(s.moment):
            C = -0.5 * skew(s.moment)
            p, c = 6 * s.parent + 3, 6 * s.child + 3
            K[p:p + 3, c:c + 3] += C
            K[c:c + 3, p:p + 3] += C.T
    if weight is not None:
        for b in range(n):
            f, r = np.asarray(weight[b], float), com[b] - ref[b]
            K[6 * b + 3:6 * b + 6, 6 * b + 3:6 * b + 6] += np.dot(f, r) * np.eye(3) - 0.5 * (
                np.outer(f, r) + np.outer(r, f))
    return M, K


def modes(M: np.ndarray, K: np.ndarray, count: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Frequencies (Hz; negative where omega^2 < 0: unstable) and M-normalised mode shapes (columns),
    lowest first.

    Stiffening joints without bound makes the pencil stiff (locked directions of 1e12 against the modes
    of interest), and K v = omega^2 M v then loses the low modes' digits to the high ones' (the two-mass
    chain of the tests, locked at 1e12: 4e-5 wrong). So the reciprocal pencil M v = mu (K + sigma M) v
    is solved instead, mu = 1 / (omega^2 + sigma): the low modes are its largest mu, accurate relative
    to themselves (1e-8 there); sigma = 0 when K is positive definite, else the least power of 100
    (1/s^2) that makes K + sigma M so (gravity's negative stiffness, mechanism modes). Both matrices are
    scaled by diag(M)^-1/2 first (Jacobi). On a finger at the default stiffness (omega^2 from 1e5 to
    1.6e11) both ways agree to 5e-12.
    """
    d = 1.0 / np.sqrt(np.diag(M))
    Ms = M * np.outer(d, d)
    Ks = K * np.outer(d, d)
    Ms = 0.5 * (Ms + Ms.T)
    Ks = 0.5 * (Ks + Ks.T)
    n = M.shape[0]
    sub = None if count is None else [n - min(count, n), n - 1]
    sigma = 0.0
    for sigma in [0.0] + [100.0**i for i in range(1, 12)]:
        try:
            mu, V = linalg.eigh(Ms, Ks + sigma * Ms, subset_by_index=sub)
            break
        except linalg.LinAlgError:
            continue
    else:
        raise ModalError("the stiffness matrix is not bounded below by any shift up to 1e22 1/s^2")
    mu, V = mu[::-1], V[:, ::-1]
    w2 = 1.0 / mu - sigma
    V = V * d[:, None]
    V = V / np.sqrt(np.einsum("ij,ik,kj->j", V, M, V))  # M-normalised
    return np.sign(w2) * np.sqrt(np.abs(w2)) / (2 * np.pi), V

