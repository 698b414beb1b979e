"""Planar two-bar loops: the conventions every loop closure shares.

The hand's loops (thumb four-bar O8 O9 F O10, slider-crank O11 O12 A O13,
four-bars O13 O14 B O15 and O14 O16 D O17) each close at a point P reached by
two bars, Oi P and Oj P, moving parallel to one plane (fig. 4.6). A point of
that plane is the complex number u + i w, with (u, w) right-handed about the
loops' joint axes, so that a positive angle is a positive rotation about
them. Then turning by phi is a product by exp(i phi), and k x r is i r: the
relations (4.11), (5.5) and (5.10) become a few complex operations.

The closure itself is computed once, in the compiled kernels (``kinematics_kernel.loop_two_bar``).
Here are what it and the loader agree on: the branch of a loop (which side of
Oi Oj the point P lies on, fixed at the reference pose), the angle wrap and
the dead-centre threshold.
"""
from __future__ import annotations

import numpy as np

# A loop closer to a dead centre than this (|sin| of the angle between the two
# bars) has rates that are numerically meaningless; refuse it.
DEAD_CENTRE_SIN = 1e-6


def cross2(a: complex | np.ndarray, b: complex | np.ndarray) -> float | np.ndarray:
    """z-component of the cross product of two plane points (complex)."""
    return a.real * b.imag - a.imag * b.real


def branch_of(pi: complex, pj: complex, p: complex) -> float:
    """The branch (+1/-1) on which P lies: +1 when P is to the left of Oi -> Oj."""
    return 1.0 if cross2(pj - pi, p - pi) >= 0.0 else -1.0


def wrap(a: float | np.ndarray) -> float | np.ndarray:
    """Angle to (-pi, pi]."""
    return np.pi - np.mod(np.pi - a, 2.0 * np.pi)
