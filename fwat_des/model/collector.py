"""Python's cyclic garbage collector, paused while a run or a large graph is built."""

from __future__ import annotations

import gc
from collections.abc import Iterator
from contextlib import contextmanager


@contextmanager
def paused_collector() -> Iterator[None]:
    """Pause the cyclic collector for the block; resume it as it was (nested: a no-op).

    The collector walks every live container at each of its full passes. Building and
    running a scenario of 10⁵ agents — the graph's edge set and adjacency, the agents'
    processes and events, the tables — allocates millions of objects and so triggers such
    passes over an ever larger heap (measured: 2.1 s of a 13.8 s set-up), while making no
    cyclic garbage (tests/test_invariants.py); whatever the block leaves is collected after.
    """
    collecting = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if collecting:
            gc.enable()
