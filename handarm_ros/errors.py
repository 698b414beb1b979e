"""Errors raised by the package root's helpers (outputs, tables), in this one module. Each names what is
wrong and where; the core's are in :mod:`handarm_ros.core.errors`, the bag tools' in
:mod:`handarm_ros.bags.errors`, all derived from :class:`~handarm_ros.core.errors.HandarmError`."""
from __future__ import annotations

from .core.errors import HandarmError


class OutputError(HandarmError):
    """An output that cannot be written (not enough room on the disk)."""
