"""The agents' sample instants: ``t_k = t0 + o_i + k·h``, jittered where ``sampling.jitter`` is
set, on the integer clock (nanoseconds), for every engine.

Agent i's offset ``o_i`` is zero, drawn once from its ``offset`` stream (uniform integer in
[0, h)), or given; its jitter draws come from its own ``jitter`` stream. :class:`Clocks` works
the instants out for all agents together, once per run: the offsets drawn from streams seeded
together, the jittered instants a block of :data:`JITTER_BLOCK` samples at a time for every agent
(one array, agents × samples), which each agent's process and the windows of
:mod:`fwat_des.engine.cohorts.vector_async` read, and which is let go once all have read it.
The values are each agent's own stream's, whoever asks first.
"""

from __future__ import annotations

from collections.abc import Iterator
from itertools import chain
from typing import TYPE_CHECKING

import numpy as np

from ..model.clock import to_ns
from ..model.streams import streams

if TYPE_CHECKING:
    from ..scenario.schema import Scenario
    from .simulation import Simulation

#: jitter draws taken from each agent's stream at a time (the values do not depend on it)
JITTER_BLOCK = 256
#: instants an agent's process holds as Python ints at a time
_AT_ONCE = 16
#: offset streams made at a time
_SEEDED_AT_ONCE = 4096


def sample_times(sim: Simulation, i: int) -> Iterator[int]:
    """Agent i's sample instants ``t0 + o_i + k·h (+ jitter)`` up to the run's end (integer ns),
    read once, by its process."""
    return sim.clocks.times(i)


def first_instants(sc: Scenario, h: int, t0: int) -> np.ndarray:
    """Each agent's first nominal instant ``t0 + o_i`` (int64)."""
    n, offsets = sc.agents.n, sc.sampling.offsets
    if offsets == "zero":
        return np.full(n, t0, dtype=np.int64)
    if offsets == "random":  # (the streams made a few thousand at a time: 776 bytes each)
        drawn = [
            int(g.integers(0, h))
            for c0 in range(0, n, _SEEDED_AT_ONCE)
            for g in streams(sc.seed, "offset", np.arange(c0, min(n, c0 + _SEEDED_AT_ONCE)))
        ]
        return t0 + np.minimum(np.array(drawn, dtype=np.int64), h - 1)
    return t0 + np.array([to_ns(o) for o in offsets], dtype=np.int64)


def jittered(bases, h: int, jitter_ns: int, draws: np.ndarray, k0: int, carry, t0: int):
    """Samples ``k0 …`` of agents with first nominal instants ``bases`` (one row each) and jitter
    draws ``draws`` (uniform in [−1, 1), a column a sample):
    ``t_k = max(base + k·h + round(d_k · jitter), t0, t_{k−1} + 1)``, and each row's carry for
    the next block. With ``z_k = t_k − k``, ``z_k = max(b_k − k, z_{k−1})`` where ``b_k =
    max(base + k·h + round(d_k · jitter), t0)`` and ``z_{−1} = t0`` (the instant before t0 is
    t0 − 1), so a block is a running maximum along each row. (``np.rint`` rounds half to even,
    as ``round`` does.)"""
    k = np.arange(k0, k0 + draws.shape[1], dtype=np.int64)
    b = np.maximum(
        np.asarray(bases)[:, None] + k * h + np.rint(draws * jitter_ns).astype(np.int64), t0
    )
    z = np.maximum.accumulate(np.maximum(b - k, np.asarray(carry)[:, None]), axis=1)
    return z + k, z[:, -1].copy()


class Clocks:
    """Every agent's sample instants up to the end of the run (``sim``'s t0, h and end)."""

    def __init__(self, sc: Scenario, h: int, t0: int, end: int):
        self.h, self.t0, self.end = h, t0, end
        self.n = sc.agents.n
        self.bases = first_instants(sc, h, t0)
        self.jitter_ns = to_ns(sc.sampling.jitter)
        self.jittered = self.jitter_ns != 0
        self.by_windows = False  # the readers: the agents' processes, or the windows (:meth:`read`)
        self.low = 0  # the first sample the windows may still ask for
        if self.jittered:
            self._rngs = streams(sc.seed, "jitter", np.arange(self.n))
            self._blocks: dict[int, np.ndarray] = {}
            self._taken: dict[int, int] = {}
            self._made = 0
            self._carry = np.full(self.n, t0, dtype=np.int64)

    def times(self, i: int) -> Iterator[int]:
        """Agent i's instants, in order (read once, by its process)."""
        if not self.jittered:
            return iter(range(int(self.bases[i]), self.end + 1, self.h))
        return chain.from_iterable(self._rows(i))  # (no Python call a sample)

    def _rows(self, i: int) -> Iterator[list[int]]:
        """Agent i's instants up to the end, a few at a time (as Python ints: a list of a
        block's 256 held by each of 10⁵ agents' processes would be 0.9 GB)."""
        j = 0
        while True:
            row = self._take(j)[i]
            last = row[-1] > self.end  # (increasing)
            if last:
                row = row[: int(np.searchsorted(row, self.end, side="right"))]
            for c0 in range(0, len(row), _AT_ONCE):
                yield row[c0 : c0 + _AT_ONCE].tolist()
            if last:
                return
            j += 1

    # the jittered blocks ------------------------------------------------------------------
    def _block(self, j: int) -> np.ndarray:
        """Block j (samples ``j·B …``, agents × B), worked out with those before it."""
        while self._made <= j:
            draws = np.stack([g.uniform(-1, 1, JITTER_BLOCK) for g in self._rngs])
            k0 = self._made * JITTER_BLOCK
            block, self._carry = jittered(
                self.bases, self.h, self.jitter_ns, draws, k0, self._carry, self.t0
            )
            self._blocks[self._made], self._taken[self._made] = block, 0
            self._made += 1
        return self._blocks[j]

    def _take(self, j: int) -> np.ndarray:
        """An agent's process reads block j (once): the block is let go once every process has."""
        block = self._block(j)
        self._taken[j] += 1
        self._forget()
        return block

    def _forget(self) -> None:
        if self.by_windows:
            gone = [j for j in self._blocks if (j + 1) * JITTER_BLOCK <= self.low]
        else:
            gone = [j for j, got in self._taken.items() if got >= self.n]
        for j in gone:
            del self._blocks[j], self._taken[j]

    def read(self) -> None:
        """The windows read the instants (:meth:`columns`), and the agents' processes do not: a
        block is let go once the windows are past it."""
        self.by_windows = True

    def columns(self, k0: int, k1: int) -> np.ndarray:
        """Samples ``k0 … k1 − 1`` of every agent (agents × samples); the windows ask for nothing
        before ``k0`` again."""
        self.low = k0
        if k1 <= k0:
            return np.zeros((self.n, 0), dtype=np.int64)
        j0, j1 = k0 // JITTER_BLOCK, (k1 - 1) // JITTER_BLOCK
        parts = [self._block(j) for j in range(j0, j1 + 1)]
        self._forget()
        cols = parts[0] if len(parts) == 1 else np.concatenate(parts, axis=1)
        return cols[:, k0 - j0 * JITTER_BLOCK : k1 - j0 * JITTER_BLOCK]
