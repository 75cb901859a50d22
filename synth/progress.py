"""Progress bars on a terminal only.

tqdm redraws its bar with carriage returns; written to a log file or a CI log (stderr not a
terminal), every redraw stays as a line fragment and the log fills with them. ``disable=None`` is
tqdm's own switch for that: the bar is drawn only when its stream is a terminal.
"""

from __future__ import annotations


def disabled(quiet: bool) -> bool | None:
    """tqdm's ``disable``: True when asked to be quiet, else None (drawn only on a terminal)."""
    return True if quiet else None
