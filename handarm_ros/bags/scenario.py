"""A bag of an offline scenario run: a sink of :func:`handarm_ros.runs.run_scenario`.

Each sample becomes the messages the node suite publishes for it, on the
suite's topics with the suite's layouts (:mod:`handarm_ros.layouts`), stamped
(header and bag time) on the scenario's clock, t = 0 at the scenario's start:

* ``/handarm/setpoint`` (trajectory_msgs/JointTrajectory): q, qd, qdd of the 13;
* ``/joint_states``: the 45 URDF joints, position and velocity (as kinematics);
* ``/handarm/point_states``: the 115 points' positions, velocities, accelerations;
* with the dynamics, ``/handarm/actuator_efforts`` (Newton-Euler (6.1), with q and qd as
  inverse_dynamics publishes them), ``/handarm/joint_reactions``, and
  ``/handarm/actuator_efforts_vp``: the virtual-power efforts (6.28), which only
  an offline run computes, so that ``handarm export`` gives back efforts.csv;
* latched once at t = 0: ``/robot_description`` and the cloud name lists.

The time grid is kept in the metadata's custom_data (``handarm.time_grid``) so
that an export gives back the very same float times.
"""
from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .. import layouts as L
from ..core.model import CONTROL_NAMES
from .layouts import ROSBAGS as C
from .metadata import BagMeta
from .writer import BagWriter

if TYPE_CHECKING:
    from ..core.timegrid import TimeGrid
    from ..runs import ScenarioChunk, ScenarioSetup

STREAM_QOS = {"history": "keep_last", "depth": 10, "reliability": "reliable", "durability": "volatile"}
LATCHED_QOS = {"history": "keep_last", "depth": 1, "reliability": "reliable", "durability": "transient_local"}
EFFORTS_VP = "/handarm/actuator_efforts_vp"
TIME_GRID_KEY = "handarm.time_grid"  # the custom_data entry of the grid record


def _qos(base: dict[str, Any]) -> list[dict[str, Any]]:
    from .types import qos_record

    return [qos_record(deadline_ns=0, lifespan_ns=0, liveliness="automatic", lease_ns=0, **base)]


def grid_record(grid: TimeGrid) -> str:
    return json.dumps({"t0": grid.t0, "dt": grid.dt, "n_regular": grid.n_regular, "t_last": grid.t_last})


def stamp_times(meta: BagMeta) -> Callable[[int], float]:
    """ns -> t: the scenario's grid times where the bag records its grid, else ns * 1e-9."""
    try:
        g = json.loads((meta.custom_data or {}).get(TIME_GRID_KEY, ""))
        from ..core.timegrid import TimeGrid

        grid: TimeGrid | None = TimeGrid(float(g["t0"]), float(g["dt"]), int(g["n_regular"]),
                                         None if g["t_last"] is None else float(g["t_last"]))
    except (ValueError, TypeError, KeyError):
        grid = None

    def t_of(ns: int) -> float:
        if grid is not None:
            k = round((ns * 1e-9 - grid.t0) / grid.dt)
            for kk in (k, grid.size - 1):
                if 0 <= kk < grid.size:
                    t = float(grid.times(kk, kk + 1)[0])
                    if round(t * 1e9) == ns:
                        return t
        return ns / 1e9

    return t_of


class ScenarioBag:
    """The sink: ``ScenarioBag(path, storage='mcap')`` in ``run_scenario(..., sinks=[...])``."""

    def __init__(self, path: str | Path, storage: str = "mcap", compression: str = "none",
                 frame_id: str = "world") -> None:
        self.path, self.storage, self.compression, self.frame_id = Path(path), storage, compression, frame_id
        self.writer: BagWriter | None = None

    def open(self, setup: ScenarioSetup) -> None:
        from ..core.urdf import urdf_xml

        m = setup.model
        self.writer = w = BagWriter(self.path, storage=self.storage, compression=self.compression,
                                    custom_data={TIME_GRID_KEY: grid_record(setup.grid),
                                                 "handarm.source": "handarm scenario"})
        self.dynamics = setup.dynamics
        self.tree = [m.joint_index(j.name) for j in m.tree_joints]
        self.tree_names = [j.name for j in m.tree_joints]
        self.joint_points = [m.point_index(j.point) for j in m.joints]
        self.point_fields = L.cloud_fields(C, L.POINT_FIELDS)
        self.reaction_fields = L.cloud_fields(C, L.REACTION_FIELDS)
        stream, latched = _qos(STREAM_QOS), _qos(LATCHED_QOS)
        js, tr, pc, st = ("sensor_msgs/msg/JointState", "trajectory_msgs/msg/JointTrajectory",
                          "sensor_msgs/msg/PointCloud2", "std_msgs/msg/String")
        self.ids = {name: w.add_topic(name, typ, qos) for name, typ, qos in (
            ("/robot_description", st, latched), ("/handarm/point_states/names", st, latched),
            ("/handarm/setpoint", tr, stream), ("/joint_states", js, stream), ("/handarm/point_states", pc, stream))}
        if self.dynamics:
            self.ids.update({name: w.add_topic(name, typ, stream) for name, typ in (
                ("/handarm/joint_reactions/names", st), ("/handarm/actuator_efforts", js),
                ("/handarm/joint_reactions", pc), (EFFORTS_VP, js))})
        t0 = round(setup.grid.t0 * 1e9)
        w.write_message(self.ids["/robot_description"], t0, C.String(data=urdf_xml(m)))
        w.write_message(self.ids["/handarm/point_states/names"], t0, L.names_msg(C, m.point_names))
        if self.dynamics:
            w.write_message(self.ids["/handarm/joint_reactions/names"], t0, L.names_msg(C, m.joint_names))

    def chunk(self, c: ScenarioChunk) -> None:
        w, ids, k = self.writer, self.ids, c.kin
        assert w is not None, "run_scenario opens a sink before its first chunk"
        for i, t in enumerate(c.t.tolist()):
            ns = round(t * 1e9)
            st = L.ns_to_stamp(C, ns)
            w.write_message(ids["/handarm/setpoint"], ns, L.setpoint_msg(C, st, c.q[i], c.qd[i], c.qdd[i]))
            w.write_message(ids["/joint_states"], ns, L.joint_state_msg(C, st, self.tree_names, k.jq[i, self.tree],
                                                                         k.jqd[i, self.tree]))
            w.write_message(ids["/handarm/point_states"], ns, L.cloud_msg(
                C, st, self.frame_id, self.point_fields, L.point_state_rows(k.p[i], k.v[i], k.a[i])))
            if self.dynamics:
                assert c.dyn is not None and c.vp is not None  # a run with dynamics has both
                w.write_message(ids["/handarm/actuator_efforts"], ns, L.joint_state_msg(
                    C, st, CONTROL_NAMES, c.q[i], c.qd[i], c.dyn.efforts[i]))
                w.write_message(ids["/handarm/joint_reactions"], ns, L.cloud_msg(
                    C, st, self.frame_id, self.reaction_fields,
                    L.reaction_rows(k.p[i, self.joint_points], c.dyn.R[i], c.dyn.M[i])))
                w.write_message(ids[EFFORTS_VP], ns, L.joint_state_msg(C, st, CONTROL_NAMES, effort=c.vp[i]))

    def close(self) -> list[Path]:
        if self.writer is None:
            return []
        path = self.writer.close()
        return [path / f.path for f in self.writer.meta.files]

    def abort(self) -> None:
        if self.writer is not None:
            self.writer.abort()
