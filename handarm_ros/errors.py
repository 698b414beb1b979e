"""Errors raised by the package root's helpers (paths, tables, messages), in this one module. Each names what is
wrong and where; the core's are in :mod:`handarm_ros.core.errors`, the bag tools' in
:mod:`handarm_ros.bags.errors`, all derived from :class:`~handarm_ros.core.errors.HandarmError`."""
from __future__ import annotations

from .core.errors import HandarmError


class OutputError(HandarmError):
    """An output that cannot be written (not enough room on the disk)."""


class PathError(HandarmError):
    """A path a command cannot use, in one line naming it and why."""


class TableError(HandarmError, ValueError):
    """A table refused, in one line naming the file, its role and the place."""


class BadMessage(ValueError):
    """An incoming message the node refuses; str() is a one-line reason."""
