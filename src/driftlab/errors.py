"""The one exception type a user of driftlab can cause.

Every mistake a user can make (a bad parameter, an unreadable file, an unknown name) raises
:class:`DriftlabError` with a one-line message naming the value and what was expected.  The
CLI prints that line and exits with status 2; library callers can catch it like any
``ValueError``.
"""

from __future__ import annotations


class DriftlabError(ValueError):
    """A user-caused error with a one-line, self-explanatory message."""
