"""Errors of the bag tools: each ``str()`` is one line naming the bag and the problem,
ready for ``handarm: error: ...`` or a node's log."""
from __future__ import annotations

from ..core.errors import HandarmError


class BagError(HandarmError, ValueError):
    """A bag that cannot be read or written as asked."""


class NotABag(BagError):
    """A path that is not a rosbag2 bag (no metadata.yaml and no storage file)."""


class CorruptBag(BagError):
    """A bag whose files cannot be read, not even in part."""


class BagExists(BagError):
    """A recording would overwrite an existing path."""
