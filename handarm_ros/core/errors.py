"""Errors raised by the ROS-free core, all in this one module. Each names what is wrong and where."""


class HandarmError(Exception):
    """Base class of every error the core raises on purpose."""


class ConfigError(HandarmError, ValueError):
    """A model or scenario file is refused; ``key`` is the dotted path of the culprit."""

    def __init__(self, key: str, reason: str):
        self.key = key
        self.reason = reason
        super().__init__(f"{key}: {reason}" if key else reason)


class AssemblyError(HandarmError, ValueError):
    """A closed loop cannot assemble (or is at a dead centre) for the given pose.

    ``loop`` names the loop; where known, ``sample`` is the index of the failing sample in the batch,
    ``finger`` the finger (1 = thumb ... 5; None for the thumb rotation's four-bar) and ``reason`` the
    geometric cause without the place."""

    def __init__(self, loop: str, detail: str, sample: int | None = None, finger: int | None = None,
                 reason: str | None = None):
        self.loop = loop
        self.sample = sample
        self.finger = finger
        self.reason = reason or detail
        super().__init__(f"loop {loop} cannot assemble: {detail}")


class MotionError(HandarmError, ValueError):
    """A motion law or a sequence of segments is ill-formed."""


class ModalError(HandarmError, ValueError):
    """A modal analysis cannot be set up (unknown scope, pose out of range, ...)."""


class SignalError(HandarmError, ValueError):
    """A signal cannot be analysed (too short, not finite, not uniformly sampled...)."""


class DynamicsError(HandarmError, ArithmeticError):
    """The equations of motion cannot be solved (A not positive definite, ...)."""


class PlantError(HandarmError, ArithmeticError):
    """A step was refused (non-finite state, linkage cannot assemble, ...); the state is kept."""
