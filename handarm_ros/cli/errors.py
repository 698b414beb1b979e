"""The errors of the `handarm` commands, all in this one module. A command raises :class:`CliError` for
what the user can fix; :func:`handarm_ros.cli.main` prints it as one line and exits 2."""
from __future__ import annotations


class CliError(Exception):
    """A one-line error for the user."""
