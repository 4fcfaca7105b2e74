"""What this machine lets a process use."""

from __future__ import annotations

import os


def cores() -> int:
    """The cores this process may run on (its affinity mask on Linux), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # (not Linux)
        return max(1, os.cpu_count() or 1)
