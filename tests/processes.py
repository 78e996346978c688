"""Helpers the tests share about processes (imported as ``from processes import ...``)."""

from __future__ import annotations

import os


def pid_gone(pid: int) -> bool:
    """Whether no process has the id ``pid`` (reaped, or never there)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False
