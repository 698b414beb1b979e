"""CSV export of sampled results: one row per sample, a time column first.

Every table is plain CSV: one header line (column names, no '#'), then one
row per sample, ',' separated, floats written with '%.17g' so that reading
them back gives the very same float64 values. :class:`TableWriter` streams a
table chunk by chunk (memory independent of its length); :func:`write_table`
writes one from arrays; :func:`write_joints_csv` and :func:`write_points_csv` lay out
the kinematics of :func:`handarm_ros.core.kinematics.kinematics`,
:func:`write_efforts_csv` and :func:`write_reactions_csv` the inverse
dynamics of :mod:`handarm_ros.core.dynamics`. :func:`write_labels_table`
writes text cells (the actuator statuses of a coupled simulation) and
:func:`read_efforts_csv` reads an effort table to drive a simulation.

Units are SI: s, m, rad, m/s, rad/s, m/s^2, rad/s^2, N, N m; points and
vectors are in the global frame 0.
"""
from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import IO, TYPE_CHECKING, Protocol

import numpy as np
import numpy.typing as npt

from .errors import OutputError
from .core.model import CONTROL_NAMES
from .outputs import remove_temporary, renamed, replacing, temporary_beside

if TYPE_CHECKING:
    from .core.data import Kinematics
    from .core.model import Model

Array = npt.NDArray[np.float64]
PathLike = str | Path

FLOAT_FORMAT = "%.17g"  # 17 significant digits: float64 round-trips exactly
DELIMITER = ","
JOINT_SUFFIXES = ("q", "qd", "qdd")
POINT_SUFFIXES = ("x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az")
EFFORT_SUFFIXES = ("effort_ne", "effort_vp")
REACTION_SUFFIXES = ("fx", "fy", "fz", "mx", "my", "mz")


class PointMotion(Protocol):
    """What :func:`points_table` reads: (N, points, 3) positions, velocities, accelerations
    (a :class:`~handarm_ros.core.data.Kinematics`, or the clouds of a bag)."""

    @property
    def p(self) -> Array: ...
    @property
    def v(self) -> Array: ...
    @property
    def a(self) -> Array: ...


class JointReactions(Protocol):
    """What :func:`reactions_table` reads: (N, joints, 3) forces and moments
    (an :class:`~handarm_ros.core.data.InverseDynamics`, or the clouds of a bag)."""

    @property
    def R(self) -> Array: ...
    @property
    def M(self) -> Array: ...


class Event(Protocol):
    """One row of events.csv (a direct run's end-stop event)."""

    @property
    def t(self) -> float: ...
    @property
    def name(self) -> str: ...
    @property
    def kind(self) -> str: ...
    @property
    def end(self) -> str: ...
    @property
    def position(self) -> float: ...
    @property
    def speed(self) -> float: ...


def write_table(path: PathLike, t: npt.ArrayLike, columns: Sequence[str], data: npt.ArrayLike,
                time_column: str = "t") -> Path:
    """Write ``t`` (N,) and ``data`` (N, C) under the header ``t, *columns``.

    The file is written next to its destination and then renamed over it, so
    a failed write never leaves a truncated table behind. Returns the path.
    """
    with TableWriter(path, columns, time_column) as table:
        table.append(t, data)
    return table.path


def write_labels_table(path: PathLike, t: npt.ArrayLike, columns: Sequence[str], labels: npt.ArrayLike,
                       time_column: str = "t") -> Path:
    """Like :func:`write_table`, but the cells are text (e.g. ``"torque-limited"``):
    ``labels`` is (N, C) of strings without ',', quotes or newlines. The time
    column is still written with '%.17g'. Read it back with the csv module."""
    with TableWriter(path, columns, time_column) as table:
        table.append_labels(t, labels)
    return table.path


class TableWriter:
    """A table written chunk by chunk, so that a run of any length keeps only
    one chunk of rows in memory: the header when opened, then the rows of each
    :meth:`append`, into a temporary file next to ``path`` that :meth:`close`
    renames over it (a failed or interrupted run, :meth:`abort`, leaves no
    truncated table behind). As a context manager it closes on success and
    aborts on an exception. ``rows`` and ``bytes`` count what is written."""

    def __init__(self, path: PathLike, columns: Sequence[str], time_column: str = "t") -> None:
        self.path = Path(path)
        names = [str(c) for c in columns]
        self.header = _checked_header(time_column, names)
        self.n_columns = len(names)
        self._row = DELIMITER.join([FLOAT_FORMAT] * (1 + self.n_columns)) + "\n"
        self._tmp = temporary_beside(self.path)
        # open until close() or abort(), which set it to None; the table outlives any with-block here
        self._fh: IO[str] | None = open(self._tmp, "w", encoding="ascii", newline="\n")  # noqa: SIM115
        self.rows = 0
        self.bytes = 0
        self._write(DELIMITER.join(self.header) + "\n")

    def _write(self, text: str) -> None:
        if self._fh is None:
            raise ValueError(f"the table {self.path} is closed")
        try:
            self._fh.write(text)
        except OSError as exc:  # a full disk says "No space left on device": say where
            raise _named(exc, self.path) from None
        self.bytes += len(text)  # ASCII: one byte a character

    def append(self, t: npt.ArrayLike, data: npt.ArrayLike) -> None:
        """Rows t (K,) and data (K, C), floats written with '%.17g'."""
        times = np.asarray(t, dtype=float).reshape(-1)
        values = np.asarray(data, dtype=float)
        if values.ndim == 1:
            values = values[:, None]
        if values.ndim != 2 or values.shape[0] != times.shape[0] or values.shape[1] != self.n_columns:
            raise ValueError(f"data of shape {values.shape} does not fit {times.shape[0]} samples "
                             f"x {self.n_columns} columns")
        row = self._row
        # Python floats: formatting them is faster than numpy scalars, same text
        self._write("".join([row % tuple(r) for r in np.column_stack([times, values]).tolist()]))
        self.rows += times.shape[0]

    def append_labels(self, t: npt.ArrayLike, labels: npt.ArrayLike) -> None:
        """Rows of text cells (K, C), the time still written with '%.17g'."""
        times = np.asarray(t, dtype=float).reshape(-1)
        cells = np.asarray(labels, dtype=object)
        if cells.ndim != 2 or cells.shape[0] != times.shape[0] or cells.shape[1] != self.n_columns:
            raise ValueError(f"labels of shape {cells.shape} do not fit {times.shape[0]} samples "
                             f"x {self.n_columns} columns")
        rows = [[str(c) for c in row] for row in cells]
        bad = sorted({c for row in rows for c in row if _bad_cell(c)})
        if bad:
            raise ValueError(f"cells must be non-empty, without ',', quotes or newlines: {bad[:5]}")
        self._write("".join(DELIMITER.join([FLOAT_FORMAT % tk, *row]) + "\n"
                            for tk, row in zip(times.tolist(), rows, strict=True)))
        self.rows += times.shape[0]

    def close(self) -> Path:
        """Finish the table: rename it over ``path``. Returns the path."""
        if self._fh is not None:
            try:
                self._fh.close()
                renamed(self._tmp, self.path)
            except OSError as exc:
                self._fh = None
                self._remove()
                raise _named(exc, self.path) from None
            except BaseException:
                self._fh = None
                self._remove()
                raise
            self._fh = None
        return self.path

    def abort(self) -> None:
        """Drop the table: the temporary file is removed, ``path`` untouched."""
        if self._fh is not None:
            with contextlib.suppress(OSError):
                self._fh.close()
            self._fh = None
            self._remove()

    def _remove(self) -> None:
        remove_temporary(self._tmp)

    def __enter__(self) -> TableWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


def _named(exc: OSError, path: Path) -> OSError:
    """The OSError with the table's path as its file name when it has none
    (or the temporary file's, which the user never asked for)."""
    if exc.filename and ".tmp" not in str(exc.filename):
        return exc
    return OSError(exc.errno, exc.strerror or str(exc), str(path))


def write_rows(path: PathLike, header: Sequence[str], rows: Iterable[Sequence[object]]) -> Path:
    """A small table of text cells (each row a sequence of str), written
    atomically like the others: e.g. the end-stop events of a simulation."""
    path = Path(path)
    head = [str(c) for c in header]
    cells = [[str(c) for c in row] for row in rows]
    bad = sorted({c for row in [head, *cells] for c in row if _bad_cell(c)})
    if bad or any(len(r) != len(head) for r in cells):
        raise ValueError(f"rows must have {len(head)} non-empty cells without ',', quotes or newlines")
    try:
        with replacing(path) as tmp, open(tmp, "w", encoding="ascii", newline="\n") as fh:
            fh.writelines(DELIMITER.join(r) + "\n" for r in [head, *cells])
    except OSError as exc:
        raise _named(exc, path) from None
    return path


def _bad_cell(c: str) -> bool:
    return not c or DELIMITER in c or "\n" in c or "\r" in c or '"' in c


def _checked_header(time_column: str, columns: Sequence[str]) -> list[str]:
    header = [time_column, *columns]
    bad = [c for c in header if _bad_cell(c)]
    if bad:
        raise ValueError(f"column names must be non-empty, without ',', quotes or newlines: {bad}")
    if len(set(header)) != len(header):
        dup = sorted({c for c in header if header.count(c) > 1})
        raise ValueError(f"duplicate column names: {dup}")
    return header


MAX_HEADER_CHARS = 2**20  # a header of 1 MiB is ~40,000 columns: anything longer is not a table
MAX_EFFORT_ROWS = 1_000_000  # an effort table of ~17 min at 1 kHz; its spline takes ~0.5 GB


def read_csv(path: PathLike, max_rows: int | None = None) -> tuple[list[str], Array]:
    """Read a table written by :func:`write_table`: (column names, (N, C) array).
    With ``max_rows``, a table of more data rows is refused (ValueError)."""
    path = Path(path)
    with open(path, encoding="ascii") as fh:
        header = fh.readline(MAX_HEADER_CHARS)
        if len(header) >= MAX_HEADER_CHARS and not header.endswith("\n"):
            raise ValueError(f"{path}: the first line is longer than {MAX_HEADER_CHARS // 2**20} MiB: not a CSV table")
        header = header.rstrip("\r\n")
        if not header:
            raise ValueError(f"{path}: empty file, expected a header line")
        if "\0" in header:
            raise ValueError(f"{path}: a binary file, not a CSV table")
        columns = header.split(DELIMITER)
        data = np.loadtxt(fh, delimiter=DELIMITER, dtype=float, ndmin=2,
                          max_rows=None if max_rows is None else max_rows + 1)
    if max_rows is not None and data.shape[0] > max_rows:
        raise ValueError(f"{path}: more than {max_rows:,} data rows: resample it (a cubic spline through "
                         f"samples every 10 ms reproduces smooth efforts to ~1e-8)")
    if data.size == 0:
        data = np.empty((0, len(columns)))
    if data.shape[1] != len(columns):
        raise ValueError(f"{path}: {len(columns)} header columns but rows of {data.shape[1]} values")
    return columns, data


# Where read_efforts_csv looks for an actuator's effort, in this order: the
# Newton-Euler column of `handarm scenario`'s efforts.csv, the column of
# `handarm simulate`'s efforts_applied.csv, the bare actuator name.
EFFORT_INPUT_SUFFIXES = (".effort_ne", ".effort", "")


# No actuator of this robot comes near these efforts (the servos stall at ~1 N m, the
# rods at ~100 N): beyond, a table is in the wrong unit or broken, and its spline
# would overflow.
MAX_TABLE_EFFORT = 1e6  # N m or N
MAX_TABLE_TIME = 1e9  # s


def read_efforts_csv(path: PathLike, notes: list[str] | None = None) -> tuple[Array, Array, list[str]]:
    """An effort table to drive a simulation: (t (K,), efforts (K, 13) in
    CONTROL_NAMES order, the column used for each actuator).

    Accepts the efforts.csv of ``handarm scenario`` (``<actuator>.effort_ne``
    is used, ``.effort_vp`` ignored) or any table written like
    :func:`write_table` with a column ``t`` and, per actuator,
    ``<actuator>.effort`` or ``<actuator>``. Another column is ignored (a
    line for it is appended to ``notes``), unless it names an effort of an
    actuator the robot does not have (a misspelt name would otherwise be
    dropped silently). A malformed table raises ValueError
    (:class:`~handarm_ros.errors.TableError`) with one line naming the file,
    the data row (1-based) and the column.
    """
    from .errors import TableError
    from .inputs import read_table

    role = "efforts table"
    chosen: list[str] = []

    def pick(columns: Sequence[str]) -> list[str]:
        if "t" not in columns:
            raise TableError(f"{role} {path}: missing column 't' (time in s); the header is "
                             f"{','.join(columns)[:120]!r}")
        for name in CONTROL_NAMES:
            for suffix in EFFORT_INPUT_SUFFIXES:
                if name + suffix in columns:
                    chosen.append(name + suffix)
                    break
            else:
                raise TableError(f"{role} {path}: missing column {name}.effort_ne, {name}.effort or {name} "
                                 f"(effort of {name})")
        for c in columns:
            stem, dot, suffix = c.rpartition(".")
            if dot and suffix in ("effort", "effort_ne", "effort_vp") and stem not in CONTROL_NAMES:
                raise TableError(f"{role} {path}: unknown column {c!r}: no actuator {stem!r} (the actuators: "
                                 f"{', '.join(CONTROL_NAMES[:2])}, ..., {CONTROL_NAMES[-1]})")
        return ["t", *chosen]

    limits = {"t": MAX_TABLE_TIME, **{c: MAX_TABLE_EFFORT for c in CONTROL_NAMES + tuple(
        n + s for n in CONTROL_NAMES for s in EFFORT_INPUT_SUFFIXES)}}
    columns, used, data = read_table(path, role, pick, max_rows=MAX_EFFORT_ROWS, limits=limits)
    used = used[1:]
    ignored = [c for c in columns if c != "t" and c not in used and not c.endswith(".effort_vp")]
    if ignored and notes is not None:
        notes.append(f"{role} {path}: column{'s' if len(ignored) > 1 else ''} "
                     f"{', '.join(ignored[:5])}{', ...' if len(ignored) > 5 else ''} ignored (not an effort)")
    if data.shape[0] < 2:
        raise TableError(f"{role} {path}: an effort table needs at least 2 data rows, got {data.shape[0]}")
    t, values = data[:, 0], data[:, 1:]
    steps = np.diff(t)
    if np.any(steps <= 0.0):
        k = int(np.argmax(steps <= 0.0))
        raise TableError(f"{role} {path}: column t must increase strictly, but data row {k + 2} has "
                         f"t = {float(t[k + 1])!r} after {float(t[k])!r}")
    return t, values, used


# --------------------------------------------------------------------------- kinematics tables


def joint_columns(model: Model) -> list[str]:
    return [f"{j}.{s}" for j in model.joint_names for s in JOINT_SUFFIXES]


def point_columns(model: Model) -> list[str]:
    return [f"{p}.{s}" for p in model.point_names for s in POINT_SUFFIXES]


def joints_table(model: Model, kin: Kinematics) -> tuple[list[str], Array]:
    """Columns ``<joint>.q .qd .qdd`` for every joint (actuated and passive)."""
    n, nj = kin.jq.shape
    if nj != len(model.joint_names):
        raise ValueError(f"kinematics has {nj} joints, the model {len(model.joint_names)}")
    data = np.stack([kin.jq, kin.jqd, kin.jqdd], -1).reshape(n, nj * 3)
    return joint_columns(model), data


def points_table(model: Model, kin: PointMotion) -> tuple[list[str], Array]:
    """Columns ``<point>.x .y .z .vx .vy .vz .ax .ay .az`` for every point."""
    n, npnt, _ = kin.p.shape
    if npnt != len(model.point_names):
        raise ValueError(f"kinematics has {npnt} points, the model {len(model.point_names)}")
    data = np.concatenate([kin.p, kin.v, kin.a], -1).reshape(n, npnt * 9)
    return point_columns(model), data


def _check_samples(t: npt.ArrayLike, kin: Kinematics) -> Array:
    times = np.asarray(t, dtype=float).reshape(-1)
    if times.shape[0] != kin.n:
        raise ValueError(f"{times.shape[0]} times for {kin.n} kinematic samples")
    return times


def write_joints_csv(path: PathLike, t: npt.ArrayLike, model: Model, kin: Kinematics) -> Path:
    """``t``, then ``<joint>.q``, ``.qd``, ``.qdd`` of all model.joint_names (rad or m)."""
    return write_table(path, _check_samples(t, kin), *joints_table(model, kin))


def write_points_csv(path: PathLike, t: npt.ArrayLike, model: Model, kin: Kinematics) -> Path:
    """``t``, then position, velocity, acceleration of all model.point_names (global frame)."""
    return write_table(path, _check_samples(t, kin), *points_table(model, kin))


# --------------------------------------------------------------------------- dynamics tables


def effort_columns() -> list[str]:
    return [f"{a}.{s}" for a in CONTROL_NAMES for s in EFFORT_SUFFIXES]


def reaction_columns(model: Model) -> list[str]:
    return [f"{j}.{s}" for j in model.joint_names for s in REACTION_SUFFIXES]


def efforts_table(efforts_ne: npt.ArrayLike, efforts_vp: npt.ArrayLike) -> tuple[list[str], Array]:
    """Columns ``<actuator>.effort_ne .effort_vp`` for the 13 actuators in
    CONTROL_NAMES order: Newton-Euler (section 6.1) and virtual powers (6.2)."""
    ne = np.asarray(efforts_ne, dtype=float)
    vp = np.asarray(efforts_vp, dtype=float)
    columns = effort_columns()
    if ne.shape != vp.shape or ne.ndim != 2 or 2 * ne.shape[1] != len(columns):
        raise ValueError(f"efforts of shapes {ne.shape} and {vp.shape}, expected two (N, {len(columns) // 2})")
    return columns, np.stack([ne, vp], -1).reshape(ne.shape[0], -1)


def reactions_table(model: Model, dyn: JointReactions) -> tuple[list[str], Array]:
    """Columns ``<joint>.fx .fy .fz .mx .my .mz`` for every joint: the force
    and moment the joint applies to its child body, global frame."""
    n, nj, _ = dyn.R.shape
    if nj != len(model.joint_names) or dyn.M.shape != dyn.R.shape:
        raise ValueError(f"reactions of {nj} joints, the model has {len(model.joint_names)}")
    return reaction_columns(model), np.concatenate([dyn.R, dyn.M], -1).reshape(n, nj * 6)


def write_efforts_csv(path: PathLike, t: npt.ArrayLike, efforts_ne: npt.ArrayLike, efforts_vp: npt.ArrayLike) -> Path:
    """``t``, then ``<actuator>.effort_ne``, ``.effort_vp`` (N m for servos, N
    for linear actuators)."""
    return write_table(path, t, *efforts_table(efforts_ne, efforts_vp))


def write_reactions_csv(path: PathLike, t: npt.ArrayLike, model: Model, dyn: JointReactions) -> Path:
    """``t``, then ``<joint>.fx .fy .fz`` (N) and ``.mx .my .mz`` (N m) of all
    model.joint_names, global frame, acting on the joint's child body."""
    return write_table(path, t, *reactions_table(model, dyn))


def write_events(path: PathLike, events: Iterable[Event]) -> Path:
    """events.csv of a simulation: one row per end-stop event (t, parameter, event, end, position, speed)."""
    return write_rows(path, ("t", "parameter", "event", "end", "position", "speed"),
                      [(FLOAT_FORMAT % ev.t, ev.name, ev.kind, ev.end, FLOAT_FORMAT % ev.position,
                        FLOAT_FORMAT % ev.speed) for ev in events])


def size_text(n: float) -> str:
    """A byte count the way the summaries print it: MB, or GB from 1e9."""
    return f"{n / 1e9:.2f} GB" if n >= 1e9 else f"{n / 1e6:.2f} MB"


class Tables:
    """The CSV tables of a run, streamed chunk by chunk (:class:`TableWriter`),
    with the output size estimated from the first chunk: announced before a
    large write (above ``ANNOUNCE_BYTES``), refused (:class:`OutputError`) when
    it cannot fit on the disk. On an exception every table is dropped (no
    truncated file is left)."""

    ANNOUNCE_BYTES = 200e6

    def __init__(self, out: PathLike, columns: Mapping[str, Sequence[str]]) -> None:
        self.out = Path(out)
        self.writers: dict[str, TableWriter] = {}
        try:
            for name, cols in columns.items():
                self.writers[name] = TableWriter(self.out / f"{name}.csv", cols)
        except BaseException:
            self.abort()
            raise

    def append(self, name: str, t: npt.ArrayLike, data: npt.ArrayLike) -> None:
        self.writers[name].append(t, data)

    def append_labels(self, name: str, t: npt.ArrayLike, labels: npt.ArrayLike) -> None:
        self.writers[name].append_labels(t, labels)

    def drop(self, name: str) -> None:
        """Abandon one table (its temporary file is removed), keep the others."""
        self.writers.pop(name).abort()

    def estimate(self, total_rows: int) -> float:
        """Estimated final size in bytes, from the rows written so far."""
        out = 0.0
        for w in self.writers.values():
            if w.rows:
                header = len(",".join(w.header)) + 1
                out += header + (w.bytes - header) / w.rows * total_rows
        return out

    def check_size(self, total_rows: int, announce: Callable[[str], None] | None = None) -> None:
        """Refuse a run whose tables cannot fit on the disk; ``announce(text)``
        a large one."""
        import shutil

        need = self.estimate(total_rows) - sum(w.bytes for w in self.writers.values())
        try:
            free = shutil.disk_usage(self.out).free
        except OSError:
            free = None
        names = ", ".join(f"{n}.csv" for n in self.writers)
        if free is not None and need > 0.95 * free:
            raise OutputError(f"the tables ({names}) need about {size_text(need)} more and only "
                              f"{size_text(free)} are free in {self.out}: choose a larger --dt, fewer "
                              f"--tables, or another --out")
        if need > self.ANNOUNCE_BYTES and announce is not None:
            announce(f"writing about {size_text(self.estimate(total_rows))} of CSV ({names}) into {self.out}")

    def close(self) -> list[Path]:
        paths = []
        try:
            for w in self.writers.values():
                paths.append(w.close())
        except BaseException:
            self.abort()
            raise
        return paths

    def abort(self) -> None:
        for w in self.writers.values():
            w.abort()

    def __enter__(self) -> Tables:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if exc_type is not None:
            self.abort()
