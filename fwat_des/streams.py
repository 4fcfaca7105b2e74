"""Random streams keyed by what they are for (SPEC §2, Randomness).

Every random thing draws from its own generator, ``SeedSequence(seed, spawn_key=(kind, *ids))``,
so that adding an agent or a link leaves every other stream unchanged, and no result depends on
process count or event order. There is no global random state anywhere in fwat_des.

The ``kind`` codes are part of the reproducibility contract; never renumber them.
"""

from __future__ import annotations

import zlib
from array import array

import numpy as np

#: kind → integer code used as the first element of the spawn key
KINDS: dict[str, int] = {
    "x0": 1,  # initial state of agent i
    "v0": 2,  # initial velocity of agent i
    "position0": 3,  # initial body position of robot i
    "graph": 4,  # a random graph without its own seed (id: crc32 of its name)
    "delay": 5,  # delays on directed link i → j
    "loss": 6,  # losses on directed link i → j
    "offset": 7,  # clock offset of agent i
    "jitter": 8,  # sampling jitter of agent i
    "noise": 9,  # sensing noise of agent i
}


def stream(seed: int, kind: str, *ids: int) -> np.random.Generator:
    """The generator for ``kind`` and entity ``ids`` under scenario ``seed``."""
    key = (KINDS[kind], *(int(i) for i in ids))
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=key)))


def name_id(name: str) -> int:
    """A stable integer id for a named entity (used for named graphs)."""
    return zlib.crc32(name.encode("utf-8"))


class BufferedDraws:
    """Draws from one stream in blocks, handed out one at a time.

    The values handed out depend only on the stream (the block size is fixed), never on when
    they are asked for, so buffering changes speed only. A block is kept as a C array of
    doubles (8 bytes a value, not a list of float objects): a run holds two blocks per link.
    """

    __slots__ = ("_rng", "_draw", "_block", "_buf", "_pos")

    def __init__(self, rng: np.random.Generator, draw, block: int = 256):
        self._rng = rng
        self._draw = draw
        self._block = block
        self._buf: array | list[float] = []
        self._pos = 0

    def next(self) -> float:
        if self._pos >= len(self._buf):
            block = self._draw(self._rng, self._block)
            self._buf = array("d", np.ascontiguousarray(block, dtype=np.float64).tobytes())
            self._pos = 0
        value = self._buf[self._pos]
        self._pos += 1
        return value
