"""PNG plots of a sampled scenario, laid out like the thesis figures.

Figures 4.7, 4.8, 4.10, 4.12 (chapter 4) and 5.2, 5.9, 5.28 (chapter 5), plus
the flexion angles of all five fingers; from the inverse dynamics, figures
6.13-6.18 (chapter 6) and the actuator load ratios. Everything is drawn with the Agg
canvas on :class:`matplotlib.figure.Figure` objects, never through pyplot:
no GUI backend is touched, no global state changes, and nothing leaks when
many figures are written in one process. matplotlib is imported only here,
so the rest of the package (and ``handarm --help``) never pays for it.

Each kinematics ``fig_*`` function takes (t, model, kin) and returns a Figure;
:func:`save_scenario_plots` writes them all and returns the paths. The
dynamics figures take (t, model, dyn, efforts_vp, rates), with dyn the
:class:`~handarm_ros.core.dynamics.InverseDynamics` and efforts_vp the
virtual-power efforts; :func:`save_dynamics_plots` writes them. From a
direct-dynamics run (chapter 7), :func:`save_simulation_plots` writes figs.
7.1-7.13 (imposed and simulated q, qd, qdd of each actuator) and the
deviation |q_sim - q_imposed| of all of them on a log scale.

A run of more than :data:`PLOT_SAMPLES` samples is plotted from that many,
evenly spaced (:func:`plot_indices`; the CLI gathers them chunk by chunk with
:func:`take_rows` and :func:`concat_rows`), so plotting stays bounded in
memory and time; the CSV tables keep every sample.
"""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, Protocol, TypeVar

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from .core.data import Kinematics
    from .core.model import Model

Array = npt.NDArray[np.float64]


class DataclassLike(Protocol):
    """What every dataclass is (the typeshed's DataclassInstance, which lives in a private module)."""

    __dataclass_fields__: ClassVar[dict[str, Any]]


Result = TypeVar("Result", bound=DataclassLike)  # a dataclass of per-sample arrays


class Dynamics(Protocol):
    """What the dynamics figures read: (N, joints, 3) forces ``R`` and moments ``M``, (N, 13) ``efforts``
    (an :class:`~handarm_ros.core.data.InverseDynamics`, or what a bag recorded)."""

    @property
    def R(self) -> Array: ...
    @property
    def M(self) -> Array: ...
    @property
    def efforts(self) -> Array: ...


DPI = 110
# A long run is plotted from at most this many samples, evenly spaced (first and
# last included): a figure is ~900 px wide, so that is still ~4 samples a pixel,
# and the memory and drawing time of a plot stay bounded whatever the length.
PLOT_SAMPLES = 4000


def plot_indices(n: int, most: int | None = None) -> np.ndarray:
    """Indices of the samples to plot out of n: all of them up to ``most``
    (default PLOT_SAMPLES), else ``most`` evenly spaced ones, the first and
    the last included."""
    most = PLOT_SAMPLES if most is None else int(most)
    if n <= most:
        return np.arange(n)
    return np.unique(np.round(np.linspace(0, n - 1, most)).astype(int))


def take_rows(result: Result, idx: npt.ArrayLike) -> Result:
    """The same dataclass of per-sample arrays (Kinematics, InverseDynamics)
    with only the samples idx (copies: the chunk it came from can be freed)."""
    from dataclasses import fields

    return type(result)(**{f.name: np.array(getattr(result, f.name)[idx]) for f in fields(result)})


def concat_rows(parts: Sequence[Result]) -> Result:
    """Concatenate along the samples a list of such dataclasses of arrays."""
    from dataclasses import fields

    first = parts[0]
    return type(first)(**{f.name: np.concatenate([getattr(p, f.name) for p in parts]) for f in fields(first)})

# Thesis symbols of the 8 driving angles (section 4.2) and the 5 strokes.
DRIVING_SYMBOLS = (r"$\varphi_{0-1}$", r"$\theta_{1-2}$", r"$\varphi_{2-3}$", r"$\theta_{3-4}$",
                   r"$\varphi_{4-5}$", r"$\psi_{5-6}$", r"$\theta_{6-7}$", r"$\psi_{7-8}$ (finger 1)")
ARM_POINTS = tuple(f"O{i}" for i in range(2, 8))
FINGER1_POINTS = ("O8", "O9", "F", "O10", "O11", "O12", "A", "O13", "O14", "B", "O15", "O16", "D",
                  "O17", "E")
COMPONENTS = ("x", "y", "z")
COMPONENT_COLOURS = ("tab:blue", "tab:orange", "tab:green")


def new_figure(figsize: tuple[float, float]) -> Figure:
    """A Figure of ``figsize`` inches on its own Agg canvas (no pyplot, no GUI), constrained layout."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def style_axes(ax: Axes, ylabel: str, xlabel: str | None = "t [s]") -> None:
    """The grid, labels and margins every figure of the package uses."""
    ax.grid(True, linewidth=0.5, alpha=0.6)
    ax.set_ylabel(ylabel)
    if xlabel:
        ax.set_xlabel(xlabel)
    ax.margins(x=0)


def _joint(model: Model, kin: Kinematics, name: str, level: int = 0) -> Array:
    return (kin.jq, kin.jqd, kin.jqdd)[level][:, model.joint_index(name)]


def _finger_point(name: str) -> str:
    # O1..O7 are named plainly; finger 1's points carry the finger prefix.
    return name if name in ARM_POINTS or name == "O1" else f"finger_1_{name}"


def _merge_identical(series: npt.ArrayLike, labels: Sequence[str], rtol: float = 1e-12) -> list[tuple[int, str]]:
    """Group curves that coincide (e.g. s2..s5, or two angles with the same
    law) so each is drawn once under a joint label instead of hiding another.

    series: (N, items). Returns [(column index, label), ...].
    """
    values = np.asarray(series, dtype=float)
    scale = max(float(np.max(np.abs(values))) if values.size else 0.0, 1e-300)
    groups: list[list[int]] = []
    for i in range(values.shape[1]):
        for g in groups:
            if np.allclose(values[:, i], values[:, g[0]], rtol=0.0, atol=rtol * scale):
                g.append(i)
                break
        else:
            groups.append([i])
    return [(g[0], " = ".join(labels[i] for i in g)) for g in groups]


def _component_rows(t: Array, series: Array, labels: Sequence[str], title: str, ylabel_fmt: str, scale: float = 1.0,
                    figsize: tuple[float, float] = (8.5, 9.0)) -> Figure:
    """Three stacked axes (x, y, z components), one line per item.

    series: (N, items, 3) array.
    """
    fig = new_figure(figsize)
    axes = fig.subplots(3, 1, sharex=True)
    for c, ax in enumerate(axes):
        for i, lab in enumerate(labels):
            ax.plot(t, scale * series[:, i, c], label=lab, linewidth=1.3)
        style_axes(ax, ylabel_fmt.format(c=COMPONENTS[c]), xlabel="t [s]" if c == 2 else None)
    axes[0].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small", title=None)
    fig.suptitle(title)
    return fig


# --------------------------------------------------------------------------- chapter 4


def fig_4_7(t: Array, model: Model, kin: Kinematics) -> Figure:
    """Fig. 4.7: rotation angles of the 8 driving joints (relative frames 1-8)."""
    fig = new_figure((8.5, 5.0))
    ax = fig.subplots()
    names = model.joint_names[:7] + ("thumb_rotation_joint",)
    angles = np.degrees(np.stack([_joint(model, kin, n) for n in names], -1))
    for i, label in _merge_identical(angles, DRIVING_SYMBOLS):
        ax.plot(t, angles[:, i], label=label, linewidth=1.4)
    style_axes(ax, "angle [deg]")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")
    ax.set_title("Fig. 4.7 - Rotation angles in the driving joints")
    return fig


def fig_4_8(t: Array, model: Model, kin: Kinematics) -> Figure:
    """Fig. 4.8: displacements s1..s5 of the prismatic couplings O10 O11."""
    fig = new_figure((8.5, 4.5))
    ax = fig.subplots()
    strokes = 1e3 * np.stack([_joint(model, kin, f"finger_{d}_actuator") for d in range(1, 6)], -1)
    for i, label in _merge_identical(strokes, [f"$s_{d}$" for d in range(1, 6)]):
        ax.plot(t, strokes[:, i], linewidth=1.6, label=label)
    style_axes(ax, "stroke s [mm]")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")
    ax.set_title("Fig. 4.8 - Displacements of the prismatic couplings $O_{10}O_{11}$")
    return fig


def fig_4_10(t: Array, model: Model, kin: Kinematics) -> Figure:
    """Fig. 4.10: coordinates of the arm joints O2..O7 in the global frame."""
    idx = [model.point_index(p) for p in ARM_POINTS]
    labels = [f"$O_{{{p[1:]}}}$" for p in ARM_POINTS]
    return _component_rows(t, kin.p[:, idx], labels,
                           "Fig. 4.10 - Coordinates of the arm joints $O_2 \\ldots O_7$ (global frame 0)",
                           "{c}$_0$ [mm]", scale=1e3)


def fig_4_12(t: Array, model: Model, kin: Kinematics) -> Figure:
    """Fig. 4.12: coordinates of finger 1's joints O8..O17, A, B, D, E, F; one
    panel per point, the three coordinates in each."""
    names = FINGER1_POINTS
    ncols = 3
    nrows = int(np.ceil(len(names) / ncols))
    fig = new_figure((13.0, 2.3 * nrows + 0.8))
    axes = fig.subplots(nrows, ncols, sharex=True, squeeze=False)
    for k, name in enumerate(names):
        ax = axes.flat[k]
        pi = model.point_index(_finger_point(name))
        for c in range(3):
            ax.plot(t, 1e3 * kin.p[:, pi, c], color=COMPONENT_COLOURS[c], linewidth=1.3,
                    label=f"{COMPONENTS[c]}$_0$")
        sub = name[1:] if name.startswith("O") else ""
        ax.set_title(f"$O_{{{sub}}}$" if sub else f"${name}$", fontsize="medium")
        style_axes(ax, "[mm]", xlabel="t [s]" if k >= len(names) - ncols else None)
    for ax in axes.flat[len(names):]:
        ax.set_visible(False)
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside upper right", ncols=3)
    fig.suptitle("Fig. 4.12 - Coordinates of the joints of finger 1 (global frame 0)")
    return fig


# --------------------------------------------------------------------------- chapter 5


def fig_5_2(t: Array, model: Model, kin: Kinematics) -> Figure:
    """Fig. 5.2: angular velocity components of arm bodies 1-7, global frame."""
    labels = [fr"$\omega_{{{i}}}$" for i in range(1, 8)]
    return _component_rows(t, kin.omega[:, :7], labels,
                           "Fig. 5.2 - Angular velocities of the arm bodies 1-7 (global frame 0)",
                           r"$\omega_{{{c}}}$ [rad/s]")


def fig_5_9(t: Array, model: Model, kin: Kinematics) -> Figure:
    """Fig. 5.9: velocity components of O2..O7, global frame."""
    idx = [model.point_index(p) for p in ARM_POINTS]
    labels = [f"$O_{{{p[1:]}}}$" for p in ARM_POINTS]
    return _component_rows(t, kin.v[:, idx], labels,
                           "Fig. 5.9 - Velocities of the arm joints $O_2 \\ldots O_7$ (global frame 0)",
                           "$v_{{{c}}}$ [m/s]")


def fig_5_28(t: Array, model: Model, kin: Kinematics) -> Figure:
    """Fig. 5.28: acceleration components of O2..O7, global frame."""
    idx = [model.point_index(p) for p in ARM_POINTS]
    labels = [f"$O_{{{p[1:]}}}$" for p in ARM_POINTS]
    return _component_rows(t, kin.a[:, idx], labels,
                           "Fig. 5.28 - Accelerations of the arm joints $O_2 \\ldots O_7$ (global frame 0)",
                           "$a_{{{c}}}$ [m/s$^2$]")


def fig_finger_flexion(t: Array, model: Model, kin: Kinematics) -> Figure:
    """Flexion angles theta13 (proximal, rel. frame 10), theta14 (middle, rel.
    proximal) and theta16 (distal, rel. middle) of all five fingers."""
    fig = new_figure((8.5, 8.0))
    axes = fig.subplots(3, 1, sharex=True)
    rows = (("O13", r"$\theta_{13}$ proximal [deg]"), ("O14", r"$\theta_{14}$ middle [deg]"),
            ("O16", r"$\theta_{16}$ distal [deg]"))
    for r, (ax, (joint, ylabel)) in enumerate(zip(axes, rows, strict=True)):
        ang = np.degrees(np.stack([_joint(model, kin, f"finger_{d}_joint_{joint}") for d in range(1, 6)], -1))
        for i, label in _merge_identical(ang, [str(d) for d in range(1, 6)]):
            ax.plot(t, ang[:, i], label=f"finger {label}", linewidth=1.5)
        style_axes(ax, ylabel, xlabel="t [s]" if r == 2 else None)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")
    fig.suptitle("Finger flexion angles (joints $O_{13}$, $O_{14}$, $O_{16}$; positive flexes)")
    return fig


FIGURES = (
    ("fig_4_07_driving_angles.png", fig_4_7),
    ("fig_4_08_actuator_strokes.png", fig_4_8),
    ("fig_4_10_arm_joint_coordinates.png", fig_4_10),
    ("fig_4_12_finger1_coordinates.png", fig_4_12),
    ("fig_5_02_arm_angular_velocities.png", fig_5_2),
    ("fig_5_09_arm_joint_velocities.png", fig_5_9),
    ("fig_5_28_arm_joint_accelerations.png", fig_5_28),
    ("fig_finger_flexion.png", fig_finger_flexion),
)


def save_scenario_plots(out_dir: str | Path, t: npt.ArrayLike, model: Model, kin: Kinematics,
                        dpi: int = DPI) -> list[Path]:
    """Write every figure of :data:`FIGURES` into out_dir; return the paths."""
    out_dir = Path(out_dir)
    times = np.asarray(t, dtype=float)
    written = []
    for filename, make in FIGURES:
        fig = make(times, model, kin)
        path = out_dir / filename
        fig.savefig(path, dpi=dpi)
        written.append(path)
    return written


# --------------------------------------------------------------------------- chapter 6

# Thesis symbols of finger 1's joints (section 6.1) and their joint names.
FINGER1_FORCE_JOINTS = (
    ("8", "thumb_rotation_joint"), ("9", "thumb_rotation_joint_O9"), ("10", "thumb_rotation_joint_O10"),
    ("11", "finger_1_actuator"), ("12", "finger_1_joint_O12"), ("13", "finger_1_joint_O13"),
    ("14", "finger_1_joint_O14"), ("15", "finger_1_joint_O15"), ("16", "finger_1_joint_O16"),
    ("17", "finger_1_joint_O17"), ("A", "finger_1_joint_A"), ("B", "finger_1_joint_B"),
    ("D", "finger_1_joint_D"), ("F", "thumb_rotation_joint_F"),
)
# M_A, M_B, M_D, M_F are zero (spherical joints), so fig. 6.16 stops at O17.
FINGER1_MOMENT_JOINTS = FINGER1_FORCE_JOINTS[:10]
NE_STYLE: dict[str, Any] = dict(color="tab:blue", linewidth=2.4, label="Newton-Euler (6.1)")
VP_STYLE: dict[str, Any] = dict(color="tab:orange", linewidth=1.3, linestyle="--", label="virtual powers (6.2)")


def _arm_joints(model: Model) -> list[int]:
    return [model.joint_index(f"arm_joint_{i}") for i in range(1, 8)]


def _panel_grid(n: int, ncols: int, panel_height: float = 2.3, width: float = 13.0) -> tuple[Figure, Any]:
    """A figure of n panels in ``ncols`` columns, and its (rows, ncols) array of Axes (Any: numpy
    types no element of an object array)."""
    nrows = int(np.ceil(n / ncols))
    fig = new_figure((width, panel_height * nrows + 0.9))
    axes = fig.subplots(nrows, ncols, sharex=True, squeeze=False)
    for k, ax in enumerate(axes.flat):
        if k >= n:
            ax.set_visible(False)
        elif k + ncols >= n:  # bottom of its column: show the time ticks sharex hid
            ax.xaxis.set_tick_params(labelbottom=True)
    return fig, axes


def _components_per_panel(t: Array, model: Model, vec: Array, joints: Sequence[tuple[str, str]], letter: str,
                          ylabel: str, title: str, scale: float = 1.0) -> Figure:
    """One panel per joint, its three global components in each."""
    fig, axes = _panel_grid(len(joints), 3)
    ncols = axes.shape[1]
    for k, (sym, name) in enumerate(joints):
        ax = axes.flat[k]
        v = scale * vec[:, model.joint_index(name)]
        for c in range(3):
            ax.plot(t, v[:, c], color=COMPONENT_COLOURS[c], linewidth=1.3, label=f"{COMPONENTS[c]}$_0$")
        ax.set_title(f"${letter}_{{{sym}}}$   {name}", fontsize="medium")
        style_axes(ax, ylabel, xlabel="t [s]" if k >= len(joints) - ncols else None)
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=3)
    fig.suptitle(title)
    return fig


def fig_6_13(t: Array, model: Model, dyn: Dynamics, efforts_vp: npt.ArrayLike | None = None,
             rates: npt.ArrayLike | None = None) -> Figure:
    """Fig. 6.13: forces R1..R7 in the arm joints, global frame."""
    labels = [f"$R_{{{i}}}$" for i in range(1, 8)]
    return _component_rows(t, dyn.R[:, _arm_joints(model)], labels,
                           "Fig. 6.13 - Forces in the arm joints $R_1 \\ldots R_7$ (global frame 0)",
                           "$R_{{{c}}}$ [N]")


def fig_6_14(t: Array, model: Model, dyn: Dynamics, efforts_vp: npt.ArrayLike | None = None,
             rates: npt.ArrayLike | None = None) -> Figure:
    """Fig. 6.14: moments M1..M7 in the arm joints, global frame."""
    labels = [f"$M_{{{i}}}$" for i in range(1, 8)]
    return _component_rows(t, dyn.M[:, _arm_joints(model)], labels,
                           "Fig. 6.14 - Moments in the arm joints $M_1 \\ldots M_7$ (global frame 0)",
                           "$M_{{{c}}}$ [N m]")


def fig_6_15(t: Array, model: Model, dyn: Dynamics, efforts_vp: npt.ArrayLike | None = None,
             rates: npt.ArrayLike | None = None) -> Figure:
    """Fig. 6.15: forces R8..R17, RA, RB, RD, RF in finger 1's joints, global frame."""
    return _components_per_panel(
        t, model, dyn.R, FINGER1_FORCE_JOINTS, "R", "[N]",
        "Fig. 6.15 - Forces in the joints of finger 1 $R_8 \\ldots R_{17}, R_A, R_B, R_D, R_F$ (global frame 0)")


def fig_6_16(t: Array, model: Model, dyn: Dynamics, efforts_vp: npt.ArrayLike | None = None,
             rates: npt.ArrayLike | None = None) -> Figure:
    """Fig. 6.16: moments M8..M17 in finger 1's joints, global frame, in N mm."""
    return _components_per_panel(
        t, model, dyn.M, FINGER1_MOMENT_JOINTS, "M", "[N mm]",
        "Fig. 6.16 - Moments in the joints of finger 1 $M_8 \\ldots M_{17}$ (global frame 0; "
        "$M_A = M_B = M_D = M_F = 0$)", scale=1e3)


def _ne_vp_panels(t: Array, model: Model, dyn: Dynamics, efforts_vp: npt.ArrayLike | None, names: Sequence[str],
                  symbols: Sequence[str], ylabel: str, title: str, ncols: int = 2, scale: float = 1.0) -> Figure:
    from .core.model import CONTROL_NAMES

    fig, axes = _panel_grid(len(names), ncols, panel_height=2.2, width=11.0)
    for k, (name, sym) in enumerate(zip(names, symbols, strict=True)):
        ax = axes.flat[k]
        i = CONTROL_NAMES.index(name)
        ax.plot(t, scale * dyn.efforts[:, i], **NE_STYLE)
        if efforts_vp is not None:
            ax.plot(t, scale * np.asarray(efforts_vp)[:, i], **VP_STYLE)
        ax.set_title(f"{sym}   {name}", fontsize="medium")
        style_axes(ax, ylabel, xlabel="t [s]" if k >= len(names) - ncols else None)
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=2)
    fig.suptitle(title)
    return fig


def fig_6_17(t: Array, model: Model, dyn: Dynamics, efforts_vp: npt.ArrayLike | None = None,
             rates: npt.ArrayLike | None = None) -> Figure:
    """Fig. 6.17: motor forces F11dx of the five linear actuators, NE and VP."""
    names = [f"finger_{d}_actuator" for d in range(1, 6)]
    symbols = [f"$F_{{11,{d}x}}$" for d in range(1, 6)]
    return _ne_vp_panels(t, model, dyn, efforts_vp, names, symbols, "[N]",
                         "Fig. 6.17 - Motor forces in the prismatic couplings 11 (along $x_{11}$)")


def fig_6_18(t: Array, model: Model, dyn: Dynamics, efforts_vp: npt.ArrayLike | None = None,
             rates: npt.ArrayLike | None = None) -> Figure:
    """Fig. 6.18: motor moments of servos 1..8, NE and VP."""
    names = [f"arm_joint_{i}" for i in range(1, 8)] + ["thumb_rotation_joint"]
    symbols = ["$M_{1x}$", "$M_{2y}$", "$M_{3x}$", "$M_{4y}$", "$M_{5x}$", "$M_{6z}$", "$M_{7y}$", "$M_{8z}$"]
    return _ne_vp_panels(t, model, dyn, efforts_vp, names, symbols, "[N m]",
                         "Fig. 6.18 - Motor moments in the joints 1 ... 8")


def fig_sizing(t: Array, model: Model, dyn: Dynamics, efforts_vp: npt.ArrayLike | None = None,
             rates: npt.ArrayLike | None = None) -> Figure:
    """|effort| / rating of every actuator over time (log scale, 100 % marked);
    for the servos, with rates, also |M| / the torque available at that speed."""
    from .core.model import CONTROL_NAMES

    fig = new_figure((10.0, 7.5))
    axes = fig.subplots(2, 1, sharex=True)
    specs = {a.name: a for a in model.actuators}
    eff = np.abs(dyn.efforts)
    for ax, kind, what in ((axes[0], "servo", "servos: |M| / stall torque"),
                           (axes[1], "linear", "linear actuators: |F| / nominal force")):
        peaks = []
        for i, name in enumerate(CONTROL_NAMES):
            spec = specs[name]
            if spec.kind != kind:
                continue
            rating = spec.params["stall_torque" if kind == "servo" else "nominal_force"]
            ratio = 100.0 * eff[:, i] / rating
            (line,) = ax.plot(t, ratio, linewidth=1.4, label=name)
            peaks.append(float(ratio.max()))
            if kind == "servo" and rates is not None:
                avail = rating * (1.0 - np.abs(np.asarray(rates)[:, i]) / spec.params["no_load_speed"])
                with np.errstate(divide="ignore", invalid="ignore"):
                    env = np.where(avail > 0.0, 100.0 * eff[:, i] / avail, np.nan)
                ax.plot(t, env, linewidth=1.0, linestyle=":", color=line.get_color())
        ax.axhline(100.0, color="black", linestyle="--", linewidth=1.2, label="rating (100 %)")
        ax.set_yscale("log")
        positive = [p for p in peaks if p > 0.0]
        if positive:
            ax.set_ylim(bottom=min(positive) / 10.0, top=max(*positive, 100.0) * 2.0)
        style_axes(ax, "load [%]", xlabel="t [s]" if kind == "linear" else None)
        ax.set_title(what + (" (dotted: / torque available at the speed)" if kind == "servo" and rates is not None
                             else ""), fontsize="medium")
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")
    fig.suptitle("Actuator sizing - load ratio against the model's ratings")
    return fig


DYNAMICS_FIGURES = (
    ("fig_6_13_arm_joint_forces.png", fig_6_13),
    ("fig_6_14_arm_joint_moments.png", fig_6_14),
    ("fig_6_15_finger1_joint_forces.png", fig_6_15),
    ("fig_6_16_finger1_joint_moments.png", fig_6_16),
    ("fig_6_17_linear_motor_forces.png", fig_6_17),
    ("fig_6_18_servo_motor_moments.png", fig_6_18),
    ("fig_sizing_load.png", fig_sizing),
)


def save_dynamics_plots(out_dir: str | Path, t: npt.ArrayLike, model: Model, dyn: Dynamics,
                        efforts_vp: npt.ArrayLike | None = None, rates: npt.ArrayLike | None = None,
                        dpi: int = DPI) -> list[Path]:
    """Write every figure of :data:`DYNAMICS_FIGURES` into out_dir; return the paths."""
    out_dir = Path(out_dir)
    times = np.asarray(t, dtype=float)
    written = []
    for filename, make in DYNAMICS_FIGURES:
        fig = make(times, model, dyn, efforts_vp, rates)
        path = out_dir / filename
        fig.savefig(path, dpi=dpi)
        written.append(path)
    return written


# --------------------------------------------------------------------------- chapter 7

# Thesis symbols of the 13 control parameters (section 4.2) and what drives them.
CONTROL_SYMBOLS = (r"$\varphi_{0-1}$", r"$\theta_{1-2}$", r"$\varphi_{2-3}$", r"$\theta_{3-4}$",
                   r"$\varphi_{4-5}$", r"$\psi_{5-6}$", r"$\theta_{6-7}$", r"$\psi_{7-8}$",
                   "$s_1$", "$s_2$", "$s_3$", "$s_4$", "$s_5$")
IMPOSED_STYLE: dict[str, Any] = dict(color="tab:blue", linewidth=2.4)
SIMULATED_STYLE: dict[str, Any] = dict(color="tab:orange", linewidth=1.4, linestyle="--")
DEVIATION_FIGURE = "fig_7_deviation.png"


def simulation_figure_names(model: Model) -> list[str]:
    """fig_7_01_arm_joint_1.png ... fig_7_13_finger_5_actuator.png, then the deviation figure."""
    from .core.model import CONTROL_NAMES

    return [f"fig_7_{k + 1:02d}_{name}.png" for k, name in enumerate(CONTROL_NAMES)] + [DEVIATION_FIGURE]


def _actuator_units(kind: str) -> tuple[float, tuple[str, str, str]]:
    """(scale from SI, unit of q, qd, qdd) for plotting a servo or a linear actuator."""
    if kind == "servo":
        return 180.0 / np.pi, ("deg", "deg/s", "deg/s$^2$")
    return 1e3, ("mm", "mm/s", "mm/s$^2$")


def _min_span(ax: Axes, values: Array, rel: float = 1e-3, floor: float = 1e-3) -> None:
    """Keep the y range at least rel * the magnitude of the values (and at
    least ``floor`` display units): a constant curve (a linear actuator's speed,
    its zero acceleration) with round-off on top is drawn flat instead of
    blowing the round-off up to the full panel height. The deviations
    themselves are in the log-scale deviation figure."""
    finite = values[np.isfinite(values)]
    if not finite.size:
        return
    lo, hi = float(finite.min()), float(finite.max())
    need = max(rel * max(abs(lo), abs(hi)), floor)
    if hi - lo < need:
        mid = 0.5 * (lo + hi)
        ax.set_ylim(mid - 0.55 * need, mid + 0.55 * need)


def fig_7_actuator(t: Array, model: Model, k: int, imposed: Sequence[npt.ArrayLike],
                   simulated: Sequence[npt.ArrayLike], imposed_label: str = "imposed") -> Figure:
    """Figs. 7.1-7.13: q, qd, qdd of control parameter k, imposed (solid) and
    simulated (dashed). imposed and simulated are (q, qd, qdd), each (N, 13)."""
    from .core.model import CONTROL_NAMES

    name = CONTROL_NAMES[k]
    kind = model.actuators[k].kind
    scale, units = _actuator_units(kind)
    sym = CONTROL_SYMBOLS[k]
    fig = new_figure((8.5, 7.5))
    axes = fig.subplots(3, 1, sharex=True)
    dots = ("", r"\dot", r"\ddot")
    for level, ax in enumerate(axes):
        base = sym.strip("$")
        # \dot{\varphi}_{0-1}: the derivative mark goes on the letter, not the subscript
        letter, _, sub = base.partition("_")
        label = f"${dots[level]}{{{letter}}}_{sub}$" if level else sym
        a = scale * np.asarray(imposed[level])[:, k]
        b = scale * np.asarray(simulated[level])[:, k]
        ax.plot(t, a, label=imposed_label, **IMPOSED_STYLE)
        ax.plot(t, b, label="simulated", **SIMULATED_STYLE)
        style_axes(ax, f"{label} [{units[level]}]", xlabel="t [s]" if level == 2 else None)
        _min_span(ax, np.concatenate([a, b]))
        ax.ticklabel_format(axis="y", useOffset=False)
    axes[0].legend(loc="best", fontsize="small")
    if kind == "servo":
        what = "servomotor 8 (thumb rotation)" if k == 7 else f"servomotor {k + 1}"
    else:
        what = f"linear actuator {k - 7}"
    fig.suptitle(f"Fig. 7.{k + 1} - {what}: {sym} and its derivatives ({name})")
    return fig


def fig_7_deviation(t: Array, model: Model, q_imposed: npt.ArrayLike, q_simulated: npt.ArrayLike,
                    imposed_label: str = "imposed") -> Figure:
    """|q_sim - q_imposed| of every control parameter over time, log scale;
    servos (rad) and linear actuators (m) in separate panels."""
    from .core.model import CONTROL_NAMES

    dev = np.abs(np.asarray(q_simulated) - np.asarray(q_imposed))
    fig = new_figure((10.0, 7.5))
    axes = fig.subplots(2, 1, sharex=True)
    for ax, kind, unit, what in ((axes[0], "servo", "rad", "servos"),
                                 (axes[1], "linear", "m", "linear actuators")):
        idx = [i for i, a in enumerate(model.actuators) if a.kind == kind]
        positive = dev[:, idx][dev[:, idx] > 0.0]
        for i in idx:
            # exact zeros (e.g. at t0) cannot be drawn on a log axis
            ax.plot(t, np.where(dev[:, i] > 0.0, dev[:, i], np.nan), linewidth=1.3, label=CONTROL_NAMES[i])
        ax.set_yscale("log")
        if positive.size:
            lo, hi = float(positive.min()), float(positive.max())
            ax.set_ylim(max(lo, hi * 1e-12) / 3.0, hi * 3.0)
        style_axes(ax, f"|deviation| [{unit}]", xlabel="t [s]" if kind == "linear" else None)
        if t.size > 1:
            ax.set_xlim(t[0], t[-1])  # the exact zero at t0 is not drawn, but the time axis starts there
        ax.set_title(f"{what}", fontsize="medium")
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")
    fig.suptitle(f"Deviation of the simulated from the {imposed_label} motion, $|q_{{sim}} - q|$")
    return fig


def save_simulation_plots(out_dir: str | Path, t: npt.ArrayLike, model: Model, imposed: Sequence[npt.ArrayLike],
                          simulated: Sequence[npt.ArrayLike], imposed_label: str = "imposed",
                          dpi: int = DPI) -> list[Path]:
    """Write figs. 7.1-7.13 and the deviation figure into out_dir; return the paths.
    imposed and simulated are (q, qd, qdd) at the times t, each (N, 13)."""
    out_dir = Path(out_dir)
    times = np.asarray(t, dtype=float)
    names = simulation_figure_names(model)
    written = []
    for k, filename in enumerate(names[:-1]):
        fig = fig_7_actuator(times, model, k, imposed, simulated, imposed_label)
        fig.savefig(out_dir / filename, dpi=dpi)
        written.append(out_dir / filename)
    fig = fig_7_deviation(times, model, imposed[0], simulated[0], imposed_label)
    fig.savefig(out_dir / names[-1], dpi=dpi)
    written.append(out_dir / names[-1])
    return written
