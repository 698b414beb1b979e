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


def first_line(exc: BaseException) -> str:
    """The first line of an exception's text (its type's name if it has none), at most 200 characters:
    what a one-line error quotes of a library's exception."""
    text = str(exc).strip().splitlines()
    return (text[0] if text else type(exc).__name__)[:200]
