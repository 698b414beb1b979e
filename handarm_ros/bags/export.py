"""The CSV tables of ``handarm scenario`` from a bag of the suite (``handarm export``).

The tables are those of :mod:`handarm_ros.export`, laid out by its table
functions, streamed 200 rows at a time (memory does not grow with the bag):

* ``joints.csv``: the kinematics (chapters 4-5) of the recorded set-points
  (``/handarm/setpoint``): every joint, actuated and passive, q, qd, qdd;
* ``points.csv``: the recorded ``/handarm/point_states`` clouds;
* ``efforts.csv``: the recorded ``/handarm/actuator_efforts`` (Newton-Euler) and
  ``/handarm/actuator_efforts_vp`` (virtual powers: only a bag of ``handarm
  scenario`` has it; otherwise that column is NaN and a note says so);
* ``reactions.csv``: the recorded ``/handarm/joint_reactions`` clouds;
* ``actuator_states.csv``: the measured ``/handarm/actuator_states`` where
  recorded: ``<actuator>.q .qd .effort``.

Rows are at the header stamps of each topic's messages. A bag written by
``handarm scenario --bag`` keeps its time grid, so ``t`` comes back as the very
same float64 and the tables equal the scenario's own, byte for byte.
"""
from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from types import SimpleNamespace
import numpy as np
import numpy.typing as npt

from .. import export
from .. import layouts as L
from ..core.model import CONTROL_NAMES, Model
from ..errors import BadMessage
from .errors import BagError
from .reader import open_bag
from .scenario import EFFORTS_VP, stamp_times
from .types import deserialize

Rows = npt.NDArray[np.float64]  # (K, columns) rows of one table

CHUNK = 200
SETPOINT, POINTS, EFFORTS, REACTIONS, STATES = ("/handarm/setpoint", "/handarm/point_states",
                                                "/handarm/actuator_efforts", "/handarm/joint_reactions",
                                                "/handarm/actuator_states")
STATE_SUFFIXES = ("q", "qd", "effort")


def actuator_state_columns() -> list[str]:
    return [f"{a}.{s}" for a in CONTROL_NAMES for s in STATE_SUFFIXES]


class _Table:
    """Rows gathered per table and appended CHUNK at a time."""

    def __init__(self, tables: export.Tables, name: str, convert: Callable[[Rows], Rows]) -> None:
        self.tables, self.name, self.convert = tables, name, convert
        self.t: list[float] = []
        self.rows: list[np.ndarray] = []
        self.n = 0

    def add(self, t: float, row: np.ndarray) -> None:
        self.n += 1
        self.t.append(t)
        self.rows.append(row)
        if len(self.t) >= CHUNK:
            self.flush()

    def flush(self) -> None:
        if self.t:
            self.tables.append(self.name, np.array(self.t), self.convert(np.array(self.rows)))
            self.t, self.rows = [], []


def export_csv(bag_path: str | Path, out: str | Path, model: Model,
               progress: Callable[[int], None] | None = None) -> tuple[list[Path], list[str], bool]:
    """Write the tables the bag has data for into ``out``; returns (paths, notes,
    whether messages were lost to damage). Each table is a temporary file until
    all are complete: a bag with no readable message raises BagError and leaves
    ``out`` as it was; a table with no row is not written (an existing one is
    kept) and a note says so."""
    bag = open_bag(bag_path)
    types = bag.topic_types
    notes: list[str] = []
    if SETPOINT not in types and POINTS not in types and EFFORTS not in types and STATES not in types:
        raise BagError(f"{bag_path} has none of {SETPOINT}, {POINTS}, {EFFORTS}, {STATES}: nothing to export")
    vp_present = EFFORTS_VP in types
    if EFFORTS in types and not vp_present:
        notes.append("efforts.csv: the bag has no virtual-power efforts (a live recording computes one "
                     "method): effort_vp is NaN")
    columns: dict[str, list[str]] = {}
    if SETPOINT in types:
        columns["joints"] = export.joint_columns(model)
    if POINTS in types:
        columns["points"] = export.point_columns(model)
    if EFFORTS in types:
        columns["efforts"] = export.effort_columns()
    if REACTIONS in types:
        columns["reactions"] = export.reaction_columns(model)
    if STATES in types:
        columns["actuator_states"] = actuator_state_columns()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t_of = stamp_times(bag.meta)
    n_points, n_joints = len(model.point_names), len(model.joint_names)

    def joints(rows: Rows) -> Rows:  # rows of q | qd | qdd (13 each)
        from ..core import kinematics

        kin = kinematics(model, rows[:, 0:13], rows[:, 13:26], rows[:, 26:39])
        return export.joints_table(model, kin)[1]

    def points(rows: Rows) -> Rows:
        c = rows.reshape(len(rows), n_points, 9)
        return export.points_table(model, SimpleNamespace(p=c[..., 0:3], v=c[..., 3:6], a=c[..., 6:9]))[1]

    def reactions(rows: Rows) -> Rows:
        c = rows.reshape(len(rows), n_joints, 9)
        return export.reactions_table(model, SimpleNamespace(R=c[..., 3:6], M=c[..., 6:9]))[1]

    def efforts(rows: Rows) -> Rows:
        return export.efforts_table(rows[:, 0:13], rows[:, 13:26])[1]

    tables = export.Tables(out, columns)
    try:
        sinks = {"joints": _Table(tables, "joints", joints), "points": _Table(tables, "points", points),
                 "reactions": _Table(tables, "reactions", reactions), "efforts": _Table(tables, "efforts", efforts),
                 "actuator_states": _Table(tables, "actuator_states", lambda r: r)}
        vp_by_stamp: dict[int, np.ndarray] = {}
        ne_waiting: dict[int, np.ndarray] = {}
        wanted = [SETPOINT, POINTS, EFFORTS, REACTIONS, STATES] + ([EFFORTS_VP] if vp_present else [])
        for i, rec in enumerate(bag.messages(topics=[w for w in wanted if w in types])):
            msg = deserialize(rec.data, rec.type)
            try:
                if rec.topic == SETPOINT:
                    ns, q, qd, qdd = L.read_setpoint(msg)
                    sinks["joints"].add(t_of(ns), np.concatenate([q, qd, qdd]))
                elif rec.topic in (POINTS, REACTIONS):
                    _, data = L.read_cloud(msg)
                    n = n_points if rec.topic == POINTS else n_joints
                    if data.shape != (n, 9):
                        raise BadMessage(f"a cloud of {data.shape[0]} x {data.shape[1]}, expected {n} x 9")
                    sinks["points" if rec.topic == POINTS else "reactions"].add(
                        t_of(L.stamp_to_ns(msg.header.stamp)), data.reshape(-1))
                elif rec.topic == STATES:
                    ns, _, f = L.read_joint_state(msg, fields=("position", "velocity", "effort"))
                    sinks["actuator_states"].add(t_of(ns), np.stack([f["position"], f["velocity"], f["effort"]],
                                                                    -1).reshape(-1))
                else:  # efforts and their virtual-power twin pair up by stamp
                    ns, _, f = L.read_joint_state(msg, fields=("effort",))
                    if rec.topic == EFFORTS_VP:
                        vp_by_stamp[ns] = f["effort"]
                    else:
                        ne_waiting[ns] = f["effort"]
                    for s in sorted(ne_waiting):
                        if vp_present and s not in vp_by_stamp:
                            break
                        vp = vp_by_stamp.pop(s) if vp_present else np.full(13, np.nan)
                        sinks["efforts"].add(t_of(s), np.concatenate([ne_waiting.pop(s), vp]))
            except BadMessage as exc:
                raise BagError(f"{rec.topic} at {rec.t_ns * 1e-9:.9f} s: {exc}") from None
            if progress is not None and i % 5000 == 0:
                progress(rec.t_ns)
        if ne_waiting:
            notes.append(f"efforts.csv: {len(ne_waiting)} efforts without their virtual-power twin left out")
        for sink in sinks.values():
            sink.flush()
        empty = [name for name in columns if sinks[name].n == 0]
        if len(empty) == len(columns):
            lost = "; ".join(bag.problems) or "its topics hold no message"
            raise BagError(f"{bag_path} has no readable message to export ({lost}): nothing written")
        for name in empty:
            tables.drop(name)
            notes.append(f"{name}.csv not written: no readable message of its topic")
        written = tables.close()
    except BaseException:
        tables.abort()
        raise
    notes[:0] = [f"{p}" for p in bag.problems] + [f"warning: {w}" for w in bag.warnings]
    return written, notes, bool(bag.problems)
