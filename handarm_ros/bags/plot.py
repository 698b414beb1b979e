"""``handarm plot``: the figure set of :mod:`handarm_ros.plots` from a bag of the suite or a CSV folder.

The kinematics figures (4.7-5.28, finger flexion) come from the kinematics of
the commanded motion (the set-points of a bag; the 13 control parameters'
``.q .qd .qdd`` columns of a joints.csv); the dynamics figures (6.13-6.18,
loads) from the recorded efforts and joint reactions (efforts.csv and
reactions.csv of a folder), with the virtual-power curves where they are
there; where the measured actuator states are there too (hardware_sim's
``/handarm/actuator_states``, or actuator_states.csv), figs. 7.1-7.13 and the
deviation figure draw the commanded motion (interpolated to the measured
stamps) against the measured one (its accelerations: the difference of the
measured velocities). Times are counted from the first sample. At most plots.PLOT_SAMPLES evenly spaced samples of any
table are drawn (two passes over the data; memory does not grow with it).
"""
from __future__ import annotations

import csv
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace
from typing import TypeVar

import numpy as np
import numpy.typing as npt

from .. import layouts as L
from ..core.model import CONTROL_NAMES, Model
from .errors import BagError
from .export import EFFORTS, REACTIONS, SETPOINT, STATES
from .scenario import EFFORTS_VP, stamp_times
from .types import deserialize

Array = npt.NDArray[np.float64]
T = TypeVar("T")


@dataclass
class _Series:
    """What a bag or a CSV folder holds to draw, decimated. ``setpoint``: (t, q, qd, qdd) of the
    commanded motion, ``stamps`` its stamps (ns); ``efforts``, ``vp`` (13,) and ``reactions``
    (joints, 9) by those stamps; ``states``: (t, q, qd) measured."""

    setpoint: tuple[Array, Array, Array, Array] | None = None
    stamps: list[int] = field(default_factory=list)
    efforts: dict[int, Array] = field(default_factory=dict)
    vp: dict[int, Array] = field(default_factory=dict)
    reactions: dict[int, Array] = field(default_factory=dict)
    states: tuple[Array, Array, Array] | None = None


def _decimated(stream: Iterable[T], n: int) -> list[T]:
    from ..plots import plot_indices

    keep = set(plot_indices(n).tolist())
    return [x for i, x in enumerate(stream) if i in keep]


def _bag_series(path: Path, notes: list[str] | None = None) -> _Series:
    """The series of a bag; what the bag lost goes into ``notes``."""
    from .reader import open_bag

    bag = open_bag(path)
    stats = bag.scan()
    t_of = stamp_times(bag.meta)
    if SETPOINT not in stats and STATES not in stats:
        raise BagError(f"{path} has neither {SETPOINT} nor {STATES}: nothing to plot")
    stats = {k: s for k, s in stats.items() if s.count}
    if SETPOINT not in stats and STATES not in stats:
        lost = "; ".join(bag.problems) or "the topics hold no message"
        raise BagError(f"{path} has no readable message of {SETPOINT} or {STATES} ({lost}): nothing drawn")
    if notes is not None:
        notes += bag.problems
    out = _Series()
    if SETPOINT in stats:
        stamps: list[int] = []
        q: list[Array] = []
        qd: list[Array] = []
        qdd: list[Array] = []
        for rec in _decimated(bag.messages(topics=[SETPOINT]), stats[SETPOINT].count):
            ns, qi, qdi, qddi = L.read_setpoint(deserialize(rec.data, rec.type))
            stamps.append(ns)
            q.append(qi)
            qd.append(qdi)
            qdd.append(qddi)
        out.setpoint = (np.array([t_of(x) for x in stamps]), np.array(q), np.array(qd), np.array(qdd))
        out.stamps = stamps
        wanted = set(stamps)
        for topic, got in ((EFFORTS, out.efforts), (EFFORTS_VP, out.vp), (REACTIONS, out.reactions)):
            if topic in stats:
                for rec in bag.messages(topics=[topic]):
                    msg = deserialize(rec.data, rec.type)
                    s = L.stamp_to_ns(msg.header.stamp)
                    if s in wanted:
                        got[s] = (L.read_cloud(msg)[1] if topic == REACTIONS
                                  else L.read_joint_state(msg, fields=("effort",))[2]["effort"])
    if STATES in stats:
        t: list[float] = []
        qm: list[Array] = []
        qdm: list[Array] = []
        for rec in _decimated(bag.messages(topics=[STATES]), stats[STATES].count):
            ns, _, f = L.read_joint_state(deserialize(rec.data, rec.type), fields=("position", "velocity"))
            t.append(t_of(ns))
            qm.append(f["position"])
            qdm.append(f["velocity"])
        out.states = (np.array(t), np.array(qm), np.array(qdm))
    return out


def _read_decimated_csv(path: Path, columns: Sequence[str]) -> tuple[Array, Array]:
    """(t, (N, len(columns))) of at most PLOT_SAMPLES evenly spaced rows of a table."""
    with open(path, encoding="ascii") as fh:
        n = sum(1 for _ in fh) - 1
    with open(path, encoding="ascii") as fh:
        reader = csv.reader(fh)
        header = next(reader, None) or []
        index = {c: i for i, c in enumerate(header)}
        missing = [c for c in ["t", *columns] if c not in index]
        if missing:
            raise BagError(f"{path} has no column {missing[0]!r}")
        cols = [index[c] for c in ["t", *columns]]
        try:
            rows = np.array([[float(r[i]) for i in cols] for r in _decimated(reader, n)])
        except (ValueError, IndexError):
            raise BagError(f"{path}: a row that is not numbers") from None
    if rows.size == 0:
        raise BagError(f"{path} has no data rows")
    return rows[:, 0], rows[:, 1:]


def _dir_series(folder: Path, model: Model) -> _Series:
    out = _Series()
    if (folder / "joints.csv").is_file():
        cols = [f"{n}.{s}" for s in ("q", "qd", "qdd") for n in CONTROL_NAMES]
        t, d = _read_decimated_csv(folder / "joints.csv", cols)
        out.setpoint = (t, d[:, 0:13], d[:, 13:26], d[:, 26:39])
        ns = [round(x * 1e9) for x in t]
        out.stamps = ns
        if (folder / "efforts.csv").is_file() and (folder / "reactions.csv").is_file():
            from .. import export

            te, e = _read_decimated_csv(folder / "efforts.csv", export.effort_columns())
            tr, r = _read_decimated_csv(folder / "reactions.csv", export.reaction_columns(model))
            if np.array_equal(te, t) and np.array_equal(tr, t):
                out.efforts = dict(zip(ns, e[:, 0::2], strict=True))
                out.vp = dict(zip(ns, e[:, 1::2], strict=True))
                c = r.reshape(len(t), -1, 6)
                out.reactions = {s: np.concatenate([np.zeros((c.shape[1], 3)), c[k]], -1) for k, s in enumerate(ns)}
    if (folder / "actuator_states.csv").is_file():
        cols = [f"{n}.{s}" for s in ("q", "qd") for n in CONTROL_NAMES]
        t, d = _read_decimated_csv(folder / "actuator_states.csv", cols)
        out.states = (t, d[:, 0:13], d[:, 13:26])
    if out.setpoint is None and out.states is None:
        raise BagError(f"{folder} has neither a bag nor joints.csv / actuator_states.csv: nothing to plot")
    return out


def plot(source: str | Path, out: str | Path, model: Model, notes: list[str] | None = None) -> list[Path]:
    """Draw the figures of a bag (folder or .mcap) or of a CSV folder into ``out``; returns the paths.
    Nothing is drawn from a bag with no readable message (BagError); what a
    damaged bag lost is appended to ``notes``."""
    from ..core import kinematics
    from ..plots import save_dynamics_plots, save_scenario_plots, save_simulation_plots

    source, out = Path(source), Path(out)
    if not source.exists():
        raise BagError(f"{source} does not exist")
    is_csv_dir = source.is_dir() and not (source / "metadata.yaml").exists() and not any(source.glob("*.mcap"))
    series = _dir_series(source, model) if is_csv_dir else _bag_series(source, notes)
    out.mkdir(parents=True, exist_ok=True)
    # Times from the first sample on: a live recording's stamps are wall-clock seconds since 1970
    # (a scenario's start at 0, so its figures are unchanged).
    t0 = min(x[0][0] for x in (series.setpoint, series.states) if x is not None)
    if series.setpoint is not None:
        t, q, qd, qdd = series.setpoint
        series.setpoint = (t - t0, q, qd, qdd)
    if series.states is not None:
        ts, qm, qdm = series.states
        series.states = (ts - t0, qm, qdm)
    written: list[Path] = []
    if series.setpoint is not None:
        t, q, qd, qdd = series.setpoint
        written += save_scenario_plots(out, t, model, kinematics(model, q, qd, qdd))
        ns = series.stamps
        both = [k for k, s in enumerate(ns) if s in series.efforts and s in series.reactions]
        if both:
            ne = np.array([series.efforts[ns[k]] for k in both])
            cloud = np.array([series.reactions[ns[k]] for k in both])
            vp = np.array([series.vp[ns[k]] for k in both]) if all(ns[k] in series.vp for k in both) else None
            dyn = SimpleNamespace(R=cloud[..., 3:6], M=cloud[..., 6:9], efforts=ne)
            written += save_dynamics_plots(out, t[both], model, dyn, vp, qd[both])
    if series.states is not None and series.setpoint is not None:
        ts, qm, qdm = series.states
        t, q, qd, qdd = series.setpoint
        inside = (ts >= t[0]) & (ts <= t[-1])
        if inside.sum() >= 2:
            ts, qm, qdm = ts[inside], qm[inside], qdm[inside]
            commanded = [np.column_stack([np.interp(ts, t, x[:, j]) for j in range(13)]) for x in (q, qd, qdd)]
            measured = [qm, qdm, np.gradient(qdm, ts, axis=0)]
            written += save_simulation_plots(out, ts, model, commanded, measured, imposed_label="commanded")
    return written
