"""Paths a command reads or writes, checked before any work (no ROS, no numpy).

A command never replaces what the user did not ask it to write: an output
path must be a regular file (or not exist yet) or a directory the user can
write; a device, a FIFO, a socket or the empty string is refused before the
work starts, and a temporary file is only ever created in the target's own
directory, removed on every exit path (an error, Ctrl-C, SIGTERM, a full
disk). An input that is not a regular file (a FIFO would block the reader
for ever, a device never ends) is refused, naming the file and its role.
"""
from __future__ import annotations

import os
import stat
from contextlib import contextmanager, suppress
from pathlib import Path
from collections.abc import Iterator

from .errors import PathError

# A path as the user gives it (an argparse string, a Path); None where the option was left out.
PathArg = str | os.PathLike[str]


def _kind(mode: int) -> str:
    for test, name in ((stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
                       (stat.S_ISFIFO, "a FIFO (named pipe)"), (stat.S_ISSOCK, "a socket"),
                       (stat.S_ISDIR, "a directory")):
        if test(mode):
            return name
    return "not a regular file"


def _given(path: PathArg | None, what: str) -> Path:
    if path is None or not str(path).strip():
        raise PathError(f"{what}: an empty path names no file")
    return Path(path)


def input_file(path: PathArg | None, role: str) -> Path:
    """``path`` as a readable regular file of the given role ("model file",
    "scenario file", "efforts table", "signal"), or a PathError naming it."""
    p = _given(path, role)
    try:
        mode = os.stat(p).st_mode  # stat never blocks, even on a FIFO
    except FileNotFoundError:
        raise PathError(f"{role} {p}: no such file") from None
    except OSError as exc:
        raise PathError(f"cannot read {role} {p}: {exc.strerror or exc}") from None
    if not stat.S_ISREG(mode):
        raise PathError(f"cannot read {role} {p}: {_kind(mode)}, not a regular file")
    if not os.access(p, os.R_OK):
        raise PathError(f"cannot read {role} {p}: permission denied")
    return p


def input_file_or_dir(path: PathArg | None, role: str) -> Path:
    """Like :func:`input_file`, but a directory is accepted too (a rosbag2 bag)."""
    p = _given(path, role)
    try:
        mode = os.stat(p).st_mode
    except FileNotFoundError:
        raise PathError(f"{role} {p}: no such file or directory") from None
    except OSError as exc:
        raise PathError(f"cannot read {role} {p}: {exc.strerror or exc}") from None
    if not (stat.S_ISREG(mode) or stat.S_ISDIR(mode)):
        raise PathError(f"cannot read {role} {p}: {_kind(mode)}, not a regular file or a directory")
    return p


def output_file(path: PathArg | None, option: str) -> Path:
    """``path`` as a file to be written (replaced if it is a regular file), or
    a PathError: empty, a directory, a device, a FIFO, a socket, or in a
    directory that does not exist or the user cannot write."""
    p = _given(path, option)
    try:
        mode = os.stat(p).st_mode
    except FileNotFoundError:
        mode = None
    except OSError as exc:
        raise PathError(f"{option} {p}: {exc.strerror or exc}") from None
    if mode is not None and not stat.S_ISREG(mode):
        raise PathError(f"{option} {p} is {_kind(mode)}: only a regular file is written (or replaced)")
    parent = p.parent
    if not parent.is_dir():
        raise PathError(f"{option} {p}: its directory {parent} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise PathError(f"{option} {p}: the directory {parent} is not writable")
    return p


def output_dir(path: PathArg | None, option: str) -> Path:
    """``path`` as an output directory (checked, not created: the command
    creates it once its inputs are accepted), or a PathError: empty, an
    existing non-directory (a file, a device, a FIFO), or not writable (nor
    creatable in its nearest existing parent)."""
    p = _given(path, option)
    try:
        mode = os.stat(p).st_mode
    except FileNotFoundError:
        mode = None
    except OSError as exc:
        raise PathError(f"{option} {p}: {exc.strerror or exc}") from None
    if mode is not None and not stat.S_ISDIR(mode):
        what = "a file" if stat.S_ISREG(mode) else _kind(mode)
        raise PathError(f"{option} {p} is {what}: an output directory is needed")
    where = p if mode is not None else _existing_parent(p)
    if where is None or not where.is_dir():
        raise PathError(f"{option} {p}: cannot create the directory ({where} is not a directory)")
    if not os.access(where, os.W_OK | os.X_OK):
        raise PathError(f"{option} {p}: " + ("the directory is not writable" if where == p
                                              else f"cannot create it: {where} is not writable"))
    return p


def _existing_parent(p: Path) -> Path | None:
    for q in p.absolute().parents:
        if q.exists():
            return q
    return None


# Every temporary file this process may have created and not yet renamed or
# removed. A path is added before its file is opened, so a signal landing
# between the open and the code that would remember it still finds it here.
_LIVE: set[Path] = set()


def temporary_beside(path: Path) -> Path:
    """The temporary file of ``path``: hidden, in its own directory (a rename
    there is atomic), unique to this process, and registered until
    :func:`renamed` or :func:`remove_temporary` so that
    :func:`remove_temporaries` can sweep it on the way out."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    _LIVE.add(tmp)
    return tmp


def renamed(tmp: Path, path: Path) -> None:
    """``tmp`` replaces ``path`` and is no longer a temporary file."""
    os.replace(tmp, path)
    _LIVE.discard(tmp)


def remove_temporary(tmp: Path) -> None:
    """``tmp`` removed if it exists."""
    with suppress(OSError):
        tmp.unlink()
    _LIVE.discard(tmp)


def remove_temporaries() -> None:
    """Remove every temporary file still registered: the last step of a
    command on any exit path, whatever was interrupted where."""
    for tmp in list(_LIVE):
        remove_temporary(tmp)


@contextmanager
def replacing(path: Path) -> Iterator[Path]:
    """Write to the yielded temporary path; on success it replaces ``path``,
    on any exception (a full disk, Ctrl-C, SIGTERM raised as an exception) it
    is removed and ``path`` is left as it was. An OSError without a file name
    (ENOSPC from a write) is given ``path``'s."""
    tmp = temporary_beside(path)
    try:
        yield tmp
        renamed(tmp, path)
    except OSError as exc:
        remove_temporary(tmp)
        if not exc.filename:
            raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from None
        raise
    except BaseException:
        remove_temporary(tmp)
        raise


def write_text(path: Path, text: str) -> Path:
    """``text`` written to ``path`` through :func:`replacing`."""
    with replacing(path) as tmp, open(tmp, "w", encoding="utf-8", newline="\n") as fh:
        fh.write(text)
    return path
