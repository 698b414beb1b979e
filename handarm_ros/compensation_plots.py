"""The figure of ``handarm compensate``: each compensated servo's operating points over the scenario, before
and after, in the torque-speed plane against its line stall M (1 - |w| / no-load w). Agg canvas, as
handarm_ros.plots."""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from .outputs import replacing
from .plots import DPI, new_figure

if TYPE_CHECKING:
    from .core.model import Model


def torque_speed(path: str | Path, model: Model, names: Sequence[str], qd: npt.NDArray[np.float64],
                 before: npt.NDArray[np.float64], after: npt.NDArray[np.float64]) -> Path:
    """One panel per servo in ``names``: |w| against |M| of the efforts before and after (N, 13), the line."""
    from .core.model import CONTROL_NAMES

    n = len(names)
    fig = new_figure((4.2 * n, 3.8))
    axes = np.atleast_1d(fig.subplots(1, n))
    for ax, name in zip(axes, names, strict=True):
        i = CONTROL_NAMES.index(name)
        p = model.actuators[i].params
        stall, w0 = float(p["stall_torque"]), float(p["no_load_speed"])
        w = np.abs(qd[:, i])
        ax.plot(w, np.abs(before[:, i]), ".", markersize=2, color="tab:red", label="before")
        ax.plot(w, np.abs(after[:, i]), ".", markersize=2, color="tab:green", label="after")
        ax.plot([0.0, w0], [stall, 0.0], color="black", linewidth=1.0, label="torque-speed line")
        ax.set_xlim(0.0, w0 * 1.02)
        ax.set_ylim(0.0, max(stall, float(np.abs(before[:, i]).max()), float(np.abs(after[:, i]).max())) * 1.05)
        ax.grid(True, linewidth=0.5, alpha=0.6)
        ax.set_xlabel("|w| [rad/s]")
        ax.set_ylabel("|M| [N m]")
        ax.set_title(name)
        ax.legend(fontsize=8, loc="upper right")
    path = Path(path)
    with replacing(path) as tmp:
        fig.savefig(tmp, dpi=DPI, format="png")
    return path
