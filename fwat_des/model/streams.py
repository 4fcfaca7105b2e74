"""Random streams keyed by what they are for.

Every random thing draws from its own generator, ``SeedSequence(seed, spawn_key=(kind, *ids))``,
so that adding an agent or a link leaves every other stream unchanged, and no result depends on
process count or event order. There is no global random state anywhere in fwat_des.

The ``kind`` codes are part of the reproducibility contract; never renumber them.
"""

from __future__ import annotations

import zlib
from array import array
from typing import Any

import numpy as np
from numpy.random.bit_generator import ISeedSequence

from .pcg import SPAN, PCG64Rows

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


# ---------------------------------------------------------------------------------------------
# many streams at once: the same generators as :func:`stream`, seeded without one Python-level
# SeedSequence per stream (≈ 14 µs a stream, SeedSequence and PCG64, against ≈ 2 µs: 0.17 s
# against 0.03 s for the 12 000 link streams of a 1000-agent 6-regular network)

_MASK32 = 0xFFFFFFFF
_INIT_A, _MULT_A = 0x43B0D7E5, 0x931E8875
_INIT_B, _MULT_B = 0x8B51F9DD, 0x58F38DED
_MIX_L, _MIX_R = 0xCA01F9DD, 0x4973F715


def _words(n: int) -> list[int]:
    """An integer as little-endian uint32 words, as ``SeedSequence`` reads it (0 → [0])."""
    if n < 0:
        raise ValueError("seeds and stream ids must be non-negative")
    out = [n & _MASK32]
    n >>= 32
    while n:
        out.append(n & _MASK32)
        n >>= 32
    return out


#: a word of the mixing: every row's (an int) or one per row (a uint32 column)
_Word = Any  # (int | a uint32 array: numpy's stubs lose the dtype in this mixed arithmetic)


def seed_words(seed: int, kind: str, ids) -> np.ndarray:
    """``SeedSequence(seed, spawn_key=(kind, *row)).generate_state(4, np.uint64)`` for every
    row of ``ids`` — the words PCG64 is seeded from — shape (rows, 4).

    NumPy's ``SeedSequence`` mixing (a fixed sequence of 32-bit hashes) is run on columns, one
    numpy operation for all streams at once. The entropy's first words, the seed's and the
    kind's, are the same for every row: their part of the mixing is done once, on Python
    ints (two thirds of the hashes, and at a few dozen streams most of the time: numpy's cost
    is per call there). ``tests/test_randomness.py`` checks the result against NumPy bit for
    bit.
    """
    ids = np.asarray(ids, dtype=np.int64).reshape(len(ids), -1)
    if ids.size and (ids.min() < 0 or ids.max() > _MASK32):
        raise ValueError("stream ids must fit in 32 bits")
    run = _words(seed)
    run += [0] * (4 - len(run))  # a spawn key pads the run entropy to the pool size
    # the entropy: the run's words and the kind (ints, every row's), then one column per id
    entropy: list[_Word] = [*run, KINDS[kind]]
    entropy += [np.ascontiguousarray(ids[:, c], dtype=np.uint32) for c in range(ids.shape[1])]
    const = _INIT_A

    def hashmix(value: _Word) -> _Word:
        nonlocal const
        if isinstance(value, int):
            value ^= const
            const = (const * _MULT_A) & _MASK32
            value = (value * const) & _MASK32
            return value ^ (value >> 16)
        value = value ^ np.uint32(const)
        const = (const * _MULT_A) & _MASK32
        value = value * np.uint32(const)
        return value ^ (value >> np.uint32(16))

    def mix(x: _Word, y: _Word) -> _Word:  # (y an int only where x is one: rows' words last)
        if isinstance(y, int):
            r = (_MIX_L * x - _MIX_R * y) & _MASK32
            return r ^ (r >> 16)
        lx = np.uint32((_MIX_L * x) & _MASK32) if isinstance(x, int) else np.uint32(_MIX_L) * x
        r = lx - np.uint32(_MIX_R) * y
        return r ^ (r >> np.uint32(16))

    pool = [hashmix(entropy[i]) for i in range(4)]
    for src in range(4):
        for dst in range(4):
            if src != dst:
                pool[dst] = mix(pool[dst], hashmix(pool[src]))
    for word in entropy[4:]:
        for dst in range(4):
            pool[dst] = mix(pool[dst], hashmix(word))
    # generate_state(4, uint64): eight uint32 words cycling over the pool, paired little-endian
    m = len(ids)
    columns = [np.full(m, p, dtype=np.uint32) if isinstance(p, int) else p for p in pool]
    const = _INIT_B
    out = np.empty((m, 8), dtype=np.uint32)
    for k in range(8):
        value = columns[k % 4] ^ np.uint32(const)
        const = (const * _MULT_B) & _MASK32
        value = value * np.uint32(const)
        out[:, k] = value ^ (value >> np.uint32(16))
    return out.astype("<u4").view("<u8").astype(np.uint64)


class _Words(ISeedSequence):
    """A seed sequence whose state is already known (from :func:`seed_words`)."""

    __slots__ = ("words",)

    def __init__(self, words: np.ndarray):
        self.words = words

    def generate_state(self, n_words, dtype=np.uint32):
        return self.words


def _generator(words: np.ndarray) -> np.random.Generator:
    """The generator :func:`stream` gives, from its :func:`seed_words` row."""
    # (a BitGenerator takes any ISeedSequence; NumPy's stubs name only SeedSequence)
    return np.random.Generator(np.random.PCG64(_Words(words)))  # type: ignore[arg-type]


def streams(seed: int, kind: str, ids) -> list[np.random.Generator]:
    """``[stream(seed, kind, *row) for row in ids]``, seeded together (≈ 7× faster)."""
    return [_generator(w) for w in seed_words(seed, kind, ids)]


class LinkStreams:
    """``stream(seed, kind, i, j)`` for each directed link of ``keys`` (the sorted keys
    ``i·n + j`` of a run's links), handed out one link at a time — for links made on first
    use (the agents engine's, :class:`fwat_des.engine.network.Network`) — and seeded together
    when the first is asked for: ≈ 4 µs a generator against ≈ 50 for :func:`stream`'s own
    SeedSequence and PCG64 (0.6 s of the 12 000 streams of a 1000-agent 6-regular network).
    A link outside ``keys`` gets :func:`stream`'s generator: the same numbers either way."""

    __slots__ = ("seed", "kind", "keys", "n", "_words")

    def __init__(self, seed: int, kind: str, keys: np.ndarray, n: int):
        self.seed, self.kind, self.n = seed, kind, max(int(n), 1)
        self.keys = keys
        self._words: np.ndarray | None = None

    def get(self, i: int, j: int) -> np.random.Generator:
        keys, key = self.keys, i * self.n + j
        row = int(np.searchsorted(keys, key))
        if row == len(keys) or keys[row] != key:
            return stream(self.seed, self.kind, i, j)
        if self._words is None:
            pairs = np.column_stack([keys // self.n, keys % self.n])
            self._words = seed_words(self.seed, self.kind, pairs)
        return _generator(self._words[row])


#: from this many rows on, a bank of uniform draws steps the streams itself (PCG64Rows, about
#: 35 numpy operations a step over many rows and steps at once) rather than through a
#: Generator per row (5 µs and 776 bytes each to create, a Python call a row at every
#: refill). Measured here, a bank's 300 values a row, U[0, 2 ms] delays (benchmarks/bench_pcg.py):
#: stepped 1.30× the generators' time at 250 rows, 0.86× at 500, 0.60× at 4 000 and 6 000,
#: 0.30× at 12 000 (the generators' draws then no longer fit the cache). An earlier host
#: measured 1.44× at 6 000 rows for a stepping one step at a time (this one takes 0.70× its
#: time): the threshold leaves a margin. The values are the same either way
#: (tests/test_randomness.py).
PCG_ROWS_FROM = 2**12

#: rows drawn into one tile before it is copied across to the bank's values × rows layout
_TILE = 128


class StreamBank:
    """The buffered draws of many streams of one kind (``stream(seed, kind, *ids[r])`` for
    row r), handed out to many rows at once: ``raw(rng, out)`` draws, ``scale`` (optional)
    maps raw draws to values element-wise.

    Row r's values are exactly those :class:`BufferedDraws` would hand out from its stream: a
    row holds a block of draws and a position; a row that runs short is topped up by drawing
    the missing values from its own generator, and draws of a NumPy distribution concatenate,
    so block sizes change speed only.
    """

    def __init__(self, seed: int, kind: str, ids, raw, block: int = 256, scale=None, uniform=False):
        ids = np.asarray(ids, dtype=np.int64).reshape(len(ids), -1)
        words = seed_words(seed, kind, ids)
        self._raw = raw  # raw(rng, out): fill ``out`` with the stream's next draws
        # uniform: raw is Generator.random, so that many rows can be drawn at once with no
        # Generator objects (:data:`PCG_ROWS_FROM`); the rows' seed words are then their
        # streams' first states, and neither words nor generators are kept (64 bytes a row)
        stepped = uniform and len(ids) >= PCG_ROWS_FROM
        self._pcg = PCG64Rows(words) if stepped else None
        self._words = None if stepped else words
        self._rngs: list[np.random.Generator | None] = [] if stepped else [None] * len(ids)
        self._scale = scale  # element-wise map of raw draws to values, or None
        self.block = block
        # values × rows: rows drawn from together (links sending at one instant) sit side by
        # side at the same position, so a gather reads a few cache lines, not one per row
        self.rows = len(ids)
        self.buf = np.empty((block, len(ids)))
        self.pos = np.full(len(ids), block, dtype=np.int64)  # empty: filled on first use

    def _refill(self, rows: np.ndarray) -> None:
        block, buf, pos, rngs = self.block, self.buf, self.pos, self._rngs
        p_rows = pos[rows]
        for p in np.unique(p_rows).tolist():  # rows at one position: one 2-D copy (usually all)
            same = rows[p_rows == p]
            # every row (a large network's links all sending at each instant): the buffer's own
            # columns, taken in the bank's order (each row's values are its own stream's,
            # whatever the order rows are drawn in), and a stepped bank's draws made in place
            whole = len(same) == self.rows
            if whole:
                same = np.arange(self.rows)
            cols = slice(None) if whole else same
            keep = block - p
            if keep:
                buf[:keep, cols] = buf[p:, cols]
            pcg = self._pcg
            into = buf[keep:] if pcg is not None and whole else None
            if pcg is not None:  # every row at once: (p, rows), as the buffer is laid out
                drawn = pcg.doubles(same, p, out=into)
            else:  # each row's draws into a small tile, the tiles copied across (a transposing
                # copy of every row at once walks memory a value a cache line: 5× slower)
                drawn = np.empty((p, len(same)))
                tile = np.empty((min(_TILE, len(same)), p))
                rows_all = same.tolist()
                for r0 in range(0, len(rows_all), _TILE):
                    part = rows_all[r0 : r0 + _TILE]
                    for k, r in enumerate(part):
                        rng = rngs[r]
                        if rng is None:  # the row's generator: stream(seed, kind, *ids[r])
                            assert self._words is not None, "a row's generator: not stepped"
                            rng = rngs[r] = _generator(self._words[r])
                        self._raw(rng, tile[k])
                    drawn[:, r0 : r0 + len(part)] = tile[: len(part)].T
            if self._scale is not None and drawn is into:  # in place, as many values at a time
                # as a step of the stepping (pcg.SPAN: they stay in the cache; the map is
                # element-wise, so speed only)
                step = max(1, SPAN // max(drawn.shape[1], 1))
                for v0 in range(0, len(drawn), step):
                    drawn[v0 : v0 + step] = self._scale(drawn[v0 : v0 + step])
            elif self._scale is not None:  # (element-wise)
                drawn = self._scale(drawn)
            if drawn is not into:  # (drawn, and scaled if so, in place: there already)
                buf[keep:, cols] = drawn
            pos[same] = 0

    def take(self, rows: np.ndarray, k: int | np.ndarray = 1) -> np.ndarray:
        """The next ``k`` draws of each row in ``rows`` (distinct rows), shape (len(rows), K)
        with K = max(k); entries past a row's own k are not its draws. ``k`` ≤ ``block``."""
        pos = self.pos
        kmax = (int(np.max(k)) if len(rows) else 0) if np.ndim(k) else int(k)
        if not len(rows):
            return np.empty((0, kmax))
        p = np.take(pos, rows)
        if int(p.max()) + kmax > self.block and (p + k > self.block).any():
            self._refill(rows[p + k > self.block])
            p = np.take(pos, rows)
        if kmax == 1:  # (a row asked for no draw may sit past its block: read anything)
            at = p if np.ndim(k) == 0 else np.minimum(p, self.block - 1)
            out = np.take(self.buf.reshape(-1), at * self.rows + rows)[:, None]
        else:
            idx = np.minimum(p[:, None] + np.arange(kmax), self.block - 1)
            out = self.buf[idx, rows[:, None]]
        np.put(pos, rows, p + k)
        return out

    def take_block(self, rows: np.ndarray, k: int) -> np.ndarray:
        """:meth:`take` of ``k`` draws for each of ``rows``, transposed: shape (k, len(rows))."""
        if not len(rows):
            return np.empty((k, 0))
        p = np.take(self.pos, rows)
        p0 = int(p[0])
        if p0 + k > self.block or not (p == p0).all():
            return self.take(rows, k).T
        # every row at one position (rows sent together): a slice of values, then the rows
        out = np.take(self.buf[p0 : p0 + k], rows, axis=1)
        np.put(self.pos, rows, p0 + k)
        return out
