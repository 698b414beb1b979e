"""PNG figures of the vibration study: signal and spectrum (fig. 8.39), the first two frequencies
against the flexion (fig. 8.2), mode shapes (figs. 8.3-8.6). Agg canvas, as handarm_ros.plots."""
from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from .core.model import finger_body
from .plots import DPI, new_figure, style_axes

if TYPE_CHECKING:
    from .core.modal import ModalResult
    from .core.model import Model
    from .core.vibration import Modal

MAX_PLOT_POINTS = 20_000  # a longer signal is drawn decimated (min/max per pixel column would be nicer)


def signal_and_spectrum(path: str | Path, t: npt.NDArray[np.float64], x: npt.NDArray[np.float64],
                        result: Modal, title: str = "") -> Path:
    """Fig. 8.39: the record (taps marked) above its spectrum (peaks marked)."""
    fig = new_figure((8.5, 6.0))
    a, b = fig.subplots(2, 1)
    step = max(1, t.size // MAX_PLOT_POINTS)
    a.plot(t[::step] - t[0], x[::step], linewidth=0.6)
    for tap in result.taps:
        a.axvline(tap.start, color="tab:red", linewidth=0.6, alpha=0.6)
    style_axes(a, "signal")
    a.set_title(title or "signal (red: taps found)")
    f, m = result.freqs, result.spectrum
    keep = f <= max(3 * result.frequency, min(f[-1], 100.0))
    b.semilogy(f[keep], np.maximum(m[keep], 1e-300), linewidth=0.7)
    for p in result.peaks:
        if p.frequency <= f[keep][-1]:
            b.annotate(f"{p.frequency:.2f} Hz" + (" (steady)" if p.steady else ""),
                       (p.frequency, float(np.interp(p.frequency, f, m))),
                       textcoords="offset points", xytext=(4, 4), fontsize=8)
    b.axvline(result.frequency, color="tab:red", linewidth=0.6)
    style_axes(b, "|X(f)|", "f [Hz]")
    b.set_title(f"spectrum: first natural frequency {result.frequency:.2f} Hz")
    fig.savefig(path, dpi=DPI)
    return Path(path)


def sweep_plot(path: str | Path, finger: int, thetas_deg: npt.ArrayLike, freqs: npt.NDArray[np.float64]) -> Path:
    """Fig. 8.2: the first two natural frequencies against theta_13."""
    fig = new_figure((7.0, 4.5))
    ax = fig.subplots()
    for i, mark in ((0, "o-"), (1, "s-")):
        ax.plot(thetas_deg, freqs[:, i], mark, label=f"f{i + 1}")
    style_axes(ax, "f [Hz]", r"$\theta_{13}$ [deg]")
    ax.legend()
    ax.set_title(f"finger {finger}: first two natural frequencies against the flexion")
    fig.savefig(path, dpi=DPI)
    return Path(path)


SEGMENTS = (("O13", "O14"), ("O14", "O16"), ("O16", "E"), ("O11", "O12"), ("O12", "A"), ("O15", "B"), ("O17", "D"))


def mode_shape(path: str | Path, model: Model, result: ModalResult, mode_index: int,
               amplitude: float = 0.3) -> Path:
    """Figs. 8.3-8.6: the finger at rest (grey) and displaced along one mode (colour), side view (its
    flexion plane, x10-z10) and top view (x10-y10), the mode scaled to ``amplitude`` of the finger's length."""
    from .core.kinematics import kinematics

    d = result.finger
    if d is None:
        raise ValueError(f"a mode shape is drawn from the analysis of one finger, not of the {result.scope}")
    kin = kinematics(model, result.q[None])
    names = sorted({p for s in SEGMENTS for p in s})
    P = {n: kin.p[0, model.point_index(f"finger_{d}_{n}")] for n in names}
    U = {n: result.displacement(mode_index, int(model.point_body[model.point_index(f"finger_{d}_{n}")]), P[n])
         for n in names}
    length = np.linalg.norm(P["E"] - P["O13"])
    umax = max(np.linalg.norm(u) for u in U.values()) or 1.0
    s = amplitude * length / umax
    R10 = kin.R[0, finger_body(d, 13)]  # proximal phalanx: its y is the finger's lateral axis
    base = kin.p[0, model.point_index(f"finger_{d}_O13")]
    Rb = kin.R[0, 9] if d == 1 else kin.R[0, 6]  # the finger's base: thumb plate or hand plate
    ex, ey, ez = Rb[:, 0], R10[:, 1], np.cross(Rb[:, 0], R10[:, 1])
    fig = new_figure((9.0, 4.2))
    axes = fig.subplots(1, 2)
    for ax, (e2, lab) in zip(axes, ((ez, "normal to the plate"), (ey, "lateral (in the plate's plane)")), strict=True):
        for a_, b_ in SEGMENTS:
            for disp, col, lw in ((0.0, "0.7", 2.5), (s, "tab:red", 1.8)):
                pa, pb = P[a_] + disp * U[a_] - base, P[b_] + disp * U[b_] - base
                ax.plot([pa @ ex * 1e3, pb @ ex * 1e3], [pa @ e2 * 1e3, pb @ e2 * 1e3], color=col, linewidth=lw)
        ax.set_aspect("equal", adjustable="datalim")
        style_axes(ax, f"{lab} [mm]", "along the finger [mm]")
    m = result.modes[mode_index]
    fig.suptitle(f"finger {d}, mode {mode_index + 1}: {m.frequency:.1f} Hz\n{m.description}", fontsize=8)
    fig.savefig(path, dpi=DPI)
    return Path(path)
