"""Many PCG64 streams stepped together: the standard uniform doubles NumPy's
``Generator(PCG64(...)).random()`` gives, for many streams at once, in numpy arrays.

A link's delay and loss streams are each a PCG64 generator seeded from its keyed
``SeedSequence`` (:mod:`fwat_des.model.streams`). At 10⁵ agents a 6-regular network has 1.2
million of them; as NumPy objects they cost about 776 bytes and 5 µs each to create, and a
Python-level call per refill. Here a stream is four 64-bit words (its 128-bit state and
increment) in columns, and a draw is the same arithmetic on every column at once.

PCG64 (O'Neill's PCG XSL RR 128/64, as NumPy implements it) keeps a 128-bit state ``s`` and
an odd increment ``c``. Seeded with the four words ``w`` of ``SeedSequence.generate_state(4,
uint64)``: ``c = (w₂·2⁶⁴ + w₃)·2 + 1``, ``s = 0``, one step, ``s += w₀·2⁶⁴ + w₁``, one step. A
step is ``s ← s·M + c (mod 2¹²⁸)`` with NumPy's multiplier M; each output steps first, then
returns ``rotr64(hi(s) ⊕ lo(s), hi(s) >> 58)``, and a double is ``(output >> 11)·2⁻⁵³``.
``tests/test_randomness.py`` holds it to NumPy bit for bit.

128-bit products are formed from 64-bit words: ``lo(a·b)`` is numpy's wrapping product,
``hi(a·b)`` is assembled from four 32-bit partial products.
"""

from __future__ import annotations

import numpy as np

__all__ = ["PCG64Rows"]

_U = np.uint64
_M32, _S32 = _U(0xFFFFFFFF), _U(32)
_MULT_HI, _MULT_LO = _U(2549297995355413924), _U(4865540595714422341)
_ML0, _ML1 = _MULT_LO & _M32, _MULT_LO >> _S32
_TO_DOUBLE = 1.0 / 9007199254740992.0  # 2⁻⁵³
#: rows stepped at a time (memory only: the values do not depend on it)
CHUNK = 2**16


def _mulhi(a: np.ndarray, b: np.uint64) -> np.ndarray:
    """The high 64 bits of each 128-bit product ``a·b`` (uint64 array × uint64)."""
    a0, a1 = a & _M32, a >> _S32
    b0, b1 = b & _M32, b >> _S32
    p00, p01, p10 = a0 * b0, a0 * b1, a1 * b0
    mid = (p00 >> _S32) + (p01 & _M32) + (p10 & _M32)
    return a1 * b1 + (p01 >> _S32) + (p10 >> _S32) + (mid >> _S32)


def _step(hi, lo, inc_hi, inc_lo):
    """``s·M + c (mod 2¹²⁸)`` for states (hi, lo) and increments (inc_hi, inc_lo)."""
    new_lo = lo * _MULT_LO + inc_lo
    carry = (new_lo < inc_lo).astype(_U)
    new_hi = _mulhi(lo, _MULT_LO) + hi * _MULT_LO + lo * _MULT_HI + inc_hi + carry
    return new_hi, new_lo


class PCG64Rows:
    """The PCG64 streams seeded from the rows of ``words`` (shape (rows, 4), uint64: what
    :func:`fwat_des.model.streams.seed_words` gives), each advanced on demand."""

    __slots__ = ("hi", "lo", "inc_hi", "inc_lo")

    def __init__(self, words: np.ndarray):
        w = np.asarray(words, dtype=_U).reshape(-1, 4)
        self.inc_hi = (w[:, 2] << _U(1)) | (w[:, 3] >> _U(63))
        self.inc_lo = (w[:, 3] << _U(1)) | _U(1)
        zero = np.zeros(len(w), dtype=_U)
        hi, lo = _step(zero, zero, self.inc_hi, self.inc_lo)
        added = lo + w[:, 1]
        hi = hi + w[:, 0] + (added < lo).astype(_U)
        self.hi, self.lo = _step(hi, added, self.inc_hi, self.inc_lo)

    def __len__(self) -> int:
        return len(self.hi)

    def doubles(self, rows: np.ndarray, k: int, out: np.ndarray | None = None) -> np.ndarray:
        """The next ``k`` standard uniform doubles of each stream in ``rows`` (distinct),
        shape (k, len(rows)): ``Generator.random(k)`` of each, as columns (written into
        ``out`` if given, of that shape).

        Stepped :data:`CHUNK` rows at a time: a step's two dozen temporaries, one value a
        row each, would otherwise be 1 KB an agent at 10⁵ agents (6·10⁵ links a bank)."""
        if out is None:
            out = np.empty((k, len(rows)))
        for a in range(0, len(rows), CHUNK):
            part = rows[a : a + CHUNK]
            hi, lo = self.hi[part], self.lo[part]
            inc_hi, inc_lo = self.inc_hi[part], self.inc_lo[part]
            for j in range(k):
                hi, lo = _step(hi, lo, inc_hi, inc_lo)
                x = hi ^ lo
                r = hi >> _U(58)
                word = (x >> r) | (x << ((_U(64) - r) & _U(63)))
                np.multiply(word >> _U(11), _TO_DOUBLE, out=out[j, a : a + CHUNK], casting="unsafe")
            self.hi[part], self.lo[part] = hi, lo
        return out
