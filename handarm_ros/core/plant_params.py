"""hardware_sim's parameters that name actuators or give them values, checked without ROS: the fault
lists (actuator names) and the initial positions. Each refusal is a ValueError of one line."""
from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from .model import CONTROL_NAMES, N_CONTROL


def names_of(value: Any) -> list[str]:
    """The names of a fault parameter: a string array, an empty array or unset, or one string of
    comma-separated names. Unknown or repeated names raise ValueError."""
    if value is None or (isinstance(value, (list, tuple)) and len(value) == 0):
        return []
    if isinstance(value, str):
        names = [n.strip() for n in value.split(",") if n.strip()]
    elif isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value):
        names = list(value)
    else:
        raise ValueError(f"must be a list of actuator names, got {value!r}")
    seen = set()
    for n in names:
        if n not in CONTROL_NAMES:
            raise ValueError(f"unknown actuator {n!r} (one of {', '.join(CONTROL_NAMES)})")
        if n in seen:
            raise ValueError(f"actuator {n!r} named twice")
        seen.add(n)
    return names


def names_mask(value: Any) -> npt.NDArray[np.bool_]:
    """The 13 booleans, in CONTROL_NAMES order, of the actuators a fault parameter names (:func:`names_of`)."""
    m = np.zeros(N_CONTROL, bool)
    for n in names_of(value):
        m[CONTROL_NAMES.index(n)] = True
    return m


def initial_positions_error(value: Any) -> str | None:
    """Why ``value`` cannot be the 13 initial positions (None if it can)."""
    v = np.asarray(value if value is not None else [], dtype=float)
    if v.shape != (N_CONTROL,) or not np.all(np.isfinite(v)):
        return f"initial_positions must be 13 finite numbers ({', '.join(CONTROL_NAMES)})"
    return None
