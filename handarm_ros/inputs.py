"""Numeric CSV tables a user hands in (an efforts table, a signal), read strictly (no ROS).

The layout is the project's own (:mod:`handarm_ros.export`): one header line of
column names, then one line per sample, ``,`` separated. Only the columns
asked for are read as numbers; any other column (a text label, a note) is
left alone. Every refusal is one line naming the file, its role, and where
it applies the data row and the column. Data rows count from 1, the line
after the header (data row 1 is the file's line 2), as the README says; no
message quotes the numerics library.

Reading is numpy's loader on the columns asked for; only when it refuses, or
when the field counts do not add up, is the file scanned line by line to say
where, so a good table of a million rows costs what numpy takes.
"""
from __future__ import annotations

import math
import warnings
from pathlib import Path
from collections.abc import Callable, Iterable, Mapping, Sequence

import numpy as np

from .errors import PathError, TableError
from .outputs import PathArg, input_file

DELIMITER = ","
MAX_HEADER_BYTES = 2**20  # a header of 1 MiB is ~40,000 columns: anything longer is not a table


def _text(raw: bytes, where: str, role: str, path: PathArg) -> str:
    if b"\0" in raw:
        raise TableError(f"{role} {path} is a binary file, not a CSV table")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise TableError(f"{role} {path} is not a text CSV table: byte 0x{raw[exc.start]:02x} in {where} "
                         f"(a binary file?)") from None


def read_table(path: PathArg, role: str, pick: Callable[[list[str]], Sequence[str]], *, max_rows: int,
               limits: Mapping[str, float] | None = None) -> tuple[list[str], list[str], np.ndarray]:
    """(every column name, the names picked, data (N, len(picked)) as float64).

    ``pick(names)`` chooses the columns to read (raising TableError for what is
    missing); ``limits`` bounds |value| per picked column (default: finite).
    Refused: not a regular file, binary or not text, an empty file or header,
    a column without a name or written twice, a data row with another count
    of values than the header, a cell of a picked column that is not a
    number, not finite or beyond its limit, more than ``max_rows`` data rows."""
    try:
        p = input_file(path, role)
    except PathError as exc:
        raise TableError(str(exc)) from None
    with open(p, "rb") as fh:
        if b"\0" in fh.read(65536):
            raise TableError(f"{role} {p} is a binary file, not a CSV table")
        fh.seek(0)
        raw = fh.readline(MAX_HEADER_BYTES)
        if len(raw) >= MAX_HEADER_BYTES and not raw.endswith(b"\n"):
            raise TableError(f"{role} {p}: the first line is longer than {MAX_HEADER_BYTES // 2**20} MiB: "
                             f"not a CSV table")
        header = _text(raw, "the header", role, p).strip("\r\n").lstrip("\ufeff")
        if not header.strip():
            raise TableError(f"{role} {p}: " + ("empty file, expected a header line" if not raw
                                                 else "the first line is blank, expected the header"))
        names = [c.strip() for c in header.split(DELIMITER)]
        for i, n in enumerate(names):
            if not n:
                raise TableError(f"{role} {p}: column {i + 1} of the header has no name")
            if n in names[:i]:
                raise TableError(f"{role} {p}: column {n!r} is written twice (columns {names.index(n) + 1} "
                                 f"and {i + 1} of the header): keep one")
        picked = list(pick(names))
        idx = [names.index(c) for c in picked]
        start = fh.tell()
        data = None
        try:
            with warnings.catch_warnings():  # a header without rows is said below, in words
                warnings.simplefilter("ignore", UserWarning)
                data = np.loadtxt(fh, delimiter=DELIMITER, usecols=idx, dtype=float, ndmin=2,
                                  max_rows=max_rows + 1, encoding="utf-8")
        except (ValueError, UnicodeDecodeError, IndexError):
            pass
        if data is not None and not _counts_add_up(p, start, len(names), data.shape[0]):
            data = None
        if data is None:  # say where: the line-by-line scan finds the first bad row
            fh.seek(start)
            _scan(fh, p, role, names, idx, max_rows)
            raise TableError(f"{role} {p}: cannot be read as a table of numbers")
    if data.size == 0:
        data = np.empty((0, len(idx)))
    if data.shape[0] > max_rows:
        raise TableError(f"{role} {p}: more than {max_rows:,} data rows")
    for j, name in enumerate(picked):
        limit = math.inf if limits is None else limits.get(name, math.inf)
        col = data[:, j]
        bad = ~np.isfinite(col) | (np.abs(col) > limit)
        if bad.any():
            r = int(np.argmax(bad))
            x = float(col[r])
            why = (f"{x!r} is not a finite number" if not math.isfinite(x)
                   else f"{x:g} is beyond +-{limit:g}, not a value of this robot")
            raise TableError(f"{role} {p}: data row {r + 1}, column {name}: {why}")
    return names, picked, data


def _counts_add_up(path: Path, start: int, n_columns: int, rows: int) -> bool:
    """Whether the data hold n_columns - 1 delimiters a row, counted in C over 1 MiB blocks
    (a file with comments, which the fast reader strips, is counted line by line)."""
    delimiters, comments = 0, False
    with open(path, "rb") as fh:
        fh.seek(start)
        while block := fh.read(2**20):
            delimiters += block.count(b",")
            comments = comments or b"#" in block
        if comments:
            fh.seek(start)
            delimiters = sum(raw.split(b"#", 1)[0].count(b",") for raw in fh)
    return delimiters == rows * (n_columns - 1)


def _scan(fh: Iterable[bytes], path: PathArg, role: str, names: list[str], idx: list[int], max_rows: int) -> None:
    """Raise the TableError of the first data row that is not as the header says."""
    r = 0
    for r, raw in enumerate(fh, 1):
        if r > max_rows + 1:
            raise TableError(f"{role} {path}: more than {max_rows:,} data rows")
        line = _text(raw, f"data row {r}", role, path).split("#", 1)[0].strip()
        if not line:
            continue
        cells = line.split(DELIMITER)
        if len(cells) != len(names):
            raise TableError(f"{role} {path}: data row {r} has {len(cells)} values, the header "
                             f"{len(names)} columns")
        for i in idx:
            try:
                float(cells[i])
            except ValueError:
                cell = cells[i].strip()
                shown = cell if len(cell) <= 30 else cell[:27] + "..."
                raise TableError(f"{role} {path}: data row {r}, column {names[i]}: cannot read {shown!r} "
                                 f"as a number") from None
