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
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from .. import layouts as L
from ..core.model import CONTROL_NAMES
from .errors import BagError
from .export import EFFORTS, REACTIONS, SETPOINT, STATES, _times
from .scenario import EFFORTS_VP
from .types import deserialize


def _decimated(stream, n):
    from ..plots import plot_indices

    keep = set(plot_indices(n).tolist())
    return [x for i, x in enumerate(stream) if i in keep]


def _bag_series(path, notes=None):
    """{'setpoint': (t, q, qd, qdd), 'efforts': {ns: ne}, 'vp': {...}, 'reactions': {ns: (61, 9)},
    'states': (t, q, qd)} from a bag, decimated; what the bag lost goes into ``notes``."""
    from .reader import open_bag

    bag = open_bag(path)
    stats = bag.scan()
    t_of = _times(bag.meta)
    if SETPOINT not in stats and STATES not in stats:
        raise BagError(f"{path} has neither {SETPOINT} nor {STATES}: nothing to plot")
    stats = {k: s for k, s in stats.items() if s.count}
    if SETPOINT not in stats and STATES not in stats:
        lost = "; ".join(bag.problems) or "the topics hold no message"
        raise BagError(f"{path} has no readable message of {SETPOINT} or {STATES} ({lost}): nothing drawn")
    if notes is not None:
        notes += bag.problems
    out = {}
    if SETPOINT in stats:
        rows = []
        for rec in _decimated(bag.messages(topics=[SETPOINT]), stats[SETPOINT].count):
            ns, q, qd, qdd = L.read_setpoint(deserialize(rec.data, rec.type))
            rows.append((ns, q, qd, qdd))
        ns = [r[0] for r in rows]
        out["setpoint"] = (np.array([t_of(x) for x in ns]), *(np.array([r[i] for r in rows]) for i in (1, 2, 3)))
        wanted = set(ns)
        for topic, key in ((EFFORTS, "efforts"), (EFFORTS_VP, "vp"), (REACTIONS, "reactions")):
            got = {}
            if topic in stats:
                for rec in bag.messages(topics=[topic]):
                    msg = deserialize(rec.data, rec.type)
                    s = L.stamp_to_ns(msg.header.stamp)
                    if s in wanted:
                        got[s] = (L.read_cloud(msg)[1] if key == "reactions"
                                  else L.read_joint_state(msg, fields=("effort",))[2]["effort"])
            out[key] = got
        out["stamps"] = ns
    if STATES in stats:
        rows = []
        for rec in _decimated(bag.messages(topics=[STATES]), stats[STATES].count):
            ns, _, f = L.read_joint_state(deserialize(rec.data, rec.type), fields=("position", "velocity"))
            rows.append((t_of(ns), f["position"], f["velocity"]))
        out["states"] = tuple(np.array([r[i] for r in rows]) for i in range(3))
    return out


def _read_decimated_csv(path: Path, columns):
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


def _dir_series(folder: Path, model):
    out = {}
    if (folder / "joints.csv").is_file():
        cols = [f"{n}.{s}" for s in ("q", "qd", "qdd") for n in CONTROL_NAMES]
        t, d = _read_decimated_csv(folder / "joints.csv", cols)
        out["setpoint"] = (t, d[:, 0:13], d[:, 13:26], d[:, 26:39])
        ns = [round(x * 1e9) for x in t]
        out["stamps"] = ns
        if (folder / "efforts.csv").is_file() and (folder / "reactions.csv").is_file():
            from .. import export

            te, e = _read_decimated_csv(folder / "efforts.csv", export.effort_columns())
            tr, r = _read_decimated_csv(folder / "reactions.csv", export.reaction_columns(model))
            if np.array_equal(te, t) and np.array_equal(tr, t):
                out["efforts"] = dict(zip(ns, e[:, 0::2]))
                out["vp"] = dict(zip(ns, e[:, 1::2]))
                c = r.reshape(len(t), -1, 6)
                out["reactions"] = {s: np.concatenate([np.zeros((c.shape[1], 3)), c[k]], -1) for k, s in enumerate(ns)}
    if (folder / "actuator_states.csv").is_file():
        cols = [f"{n}.{s}" for s in ("q", "qd") for n in CONTROL_NAMES]
        t, d = _read_decimated_csv(folder / "actuator_states.csv", cols)
        out["states"] = (t, d[:, 0:13], d[:, 13:26])
    if not out:
        raise BagError(f"{folder} has neither a bag nor joints.csv / actuator_states.csv: nothing to plot")
    return out


def plot(source, out, model, notes: list | None = None) -> list[Path]:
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
    t0 = min(series[k][0][0] for k in ("setpoint", "states") if k in series)
    for k in ("setpoint", "states"):
        if k in series:
            series[k] = (series[k][0] - t0, *series[k][1:])
    written = []
    if "setpoint" in series:
        t, q, qd, qdd = series["setpoint"]
        written += save_scenario_plots(out, t, model, kinematics(model, q, qd, qdd))
        ns = series["stamps"]
        both = [k for k, s in enumerate(ns) if s in series.get("efforts", {}) and s in series.get("reactions", {})]
        if both:
            ne = np.array([series["efforts"][ns[k]] for k in both])
            cloud = np.array([series["reactions"][ns[k]] for k in both])
            vp = series.get("vp", {})
            vp = np.array([vp[ns[k]] for k in both]) if all(ns[k] in vp for k in both) else None
            dyn = SimpleNamespace(R=cloud[..., 3:6], M=cloud[..., 6:9], efforts=ne)
            written += save_dynamics_plots(out, t[both], model, dyn, vp, qd[both])
    if "states" in series and "setpoint" in series:
        ts, qm, qdm = series["states"]
        t, q, qd, qdd = series["setpoint"]
        inside = (ts >= t[0]) & (ts <= t[-1])
        if inside.sum() >= 2:
            ts, qm, qdm = ts[inside], qm[inside], qdm[inside]
            commanded = [np.column_stack([np.interp(ts, t, x[:, j]) for j in range(13)]) for x in (q, qd, qdd)]
            measured = [qm, qdm, np.gradient(qdm, ts, axis=0)]
            written += save_simulation_plots(out, ts, model, commanded, measured, imposed_label="commanded")
    return written
