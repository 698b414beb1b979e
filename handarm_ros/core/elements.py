"""The gravity-compensation elements a model may carry (the ``compensation:``
section of the model file, :mod:`.compensation`): counterweights, torsion
springs at a servo joint, linear springs between two points. Plain constant
data, as the rest of :class:`~.model.Model`; how each enters the algorithms is
in docs/dynamics.md.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

WORLD = -1  # body index of the global frame 0 (the base), where a spring may be anchored

DIRECT = "direct"  # a coil spring along the line of its ends: tension = preload + k (L - free length)
ZERO_FREE_LENGTH = "zero_free_length"  # tension = k L (e.g. a spring led over a pulley, or a balancer)
ARRANGEMENTS = (DIRECT, ZERO_FREE_LENGTH, "pulley")


@dataclass(frozen=True)
class Counterweight:
    """A rigid mass fixed to a body: mass (kg), its centre in the body's frame (m), its inertia about that
    centre in the body's frame (kg m^2; zeros: a point mass)."""

    name: str
    body: int
    mass: float
    position: np.ndarray
    inertia: np.ndarray


@dataclass(frozen=True)
class TorsionSpring:
    """A torsion spring across a servo joint: moment -stiffness (q - neutral) on the child body about the
    joint axis, the opposite on the parent."""

    name: str
    joint: int  # index in model.joints
    stiffness: float  # N m / rad
    neutral: float  # rad


@dataclass(frozen=True)
class LinearSpring:
    """A spring between point ``a`` of body ``body_a`` and point ``b`` of body ``body_b`` (each in its body's
    frame; body WORLD: the global frame). Tension T = preload + stiffness (L - free_length) along b - a
    (``direct``), or T = stiffness L (``zero_free_length``; ``pulley`` is the same law, declared as built)."""

    name: str
    body_a: int
    a: np.ndarray
    body_b: int
    b: np.ndarray
    stiffness: float  # N / m
    free_length: float  # m
    preload: float  # N
    arrangement: str

    @property
    def zero_free_length(self) -> bool:
        return self.arrangement != DIRECT


@dataclass(frozen=True)
class Compensation:
    counterweights: tuple[Counterweight, ...] = ()
    torsion_springs: tuple[TorsionSpring, ...] = ()
    linear_springs: tuple[LinearSpring, ...] = ()

    def __bool__(self) -> bool:
        return bool(self.counterweights or self.torsion_springs or self.linear_springs)

    @property
    def springs(self) -> bool:
        return bool(self.torsion_springs or self.linear_springs)


NONE = Compensation()
