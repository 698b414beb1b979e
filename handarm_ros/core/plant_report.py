"""What a running plant says to its operator, computed from its state alone (no rclpy): a severity and a
text per actuator from its status word, one line for the whole plant, and the real-time margin of its
steps. hardware_sim publishes them as /diagnostics statuses.

Severities are the integers of diagnostic_msgs' DiagnosticStatus levels (OK 0, WARN 1, ERROR 2), so that
a face hands them on unchanged.
"""
from __future__ import annotations

from collections.abc import Sequence

from .plant import FAULTED

OK, WARN, ERROR = 0, 1, 2

# An actuator held back by its own limits warns; one that cannot move (stalled, faulted) is an error.
WORD_SEVERITY = {"ok": OK, "speed-limited": WARN, "torque-limited": WARN, "at stroke end": WARN,
                 "stalled": ERROR, FAULTED: ERROR}


def actuator_reports(words: Sequence[str], reasons: Sequence[str], active: bool) -> list[tuple[int, str]]:
    """Per actuator (``words`` of Plant.statuses, ``reasons`` of Plant.fault_reasons): its severity and
    text. A faulted actuator's text names why; unpowered only because the plant is not active is that
    state, not a fault: a warning."""
    if len(words) != len(reasons):
        raise ValueError(f"{len(words)} status words but {len(reasons)} fault reasons")
    out = []
    for word, why in zip(words, reasons, strict=True):
        if word == FAULTED:
            out.append((WARN if why == "unpowered" and not active else ERROR, f"{word}: {why}"))
        else:
            out.append((WORD_SEVERITY[word], word))
    return out


def plant_summary(state: str, dynamics: str, margin: float, refused_steps: int,
                  last_step_error: str = "") -> tuple[int, str]:
    """The plant's severity and line: its lifecycle ``state`` and dynamics; a warning when not active
    (the actuators are unpowered) or behind real time (``margin`` < 0; NaN: not measured yet); an error
    once a step was refused."""
    severity, line = OK, f"{state}, {dynamics}"
    if state != "active":
        severity, line = WARN, f"{state}: actuators unpowered"
    if margin < 0.0:  # False for NaN
        severity, line = WARN, f"{line}; behind real time (margin {margin:.2f})"
    if refused_steps:
        severity, line = ERROR, f"{line}; {refused_steps} step(s) refused: {last_step_error}"
    return severity, line


def real_time_margin(step_cost_s: float, rate_factor: float, dt: float) -> float:
    """The fraction of each simulated step's wall budget left: 1 - cost / (dt / rate_factor). Negative:
    the plant cannot keep up with the wall clock at this rate factor."""
    if not dt > 0.0:
        raise ValueError(f"dt must be > 0 s, got {dt}")
    return 1.0 - step_cost_s * rate_factor / dt
