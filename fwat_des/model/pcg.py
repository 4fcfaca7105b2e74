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
``hi(a·b)`` is assembled from four 32-bit partial products. A step is affine, so ``j`` steps
are one: ``s_{q+j} = A·s_q + B·c`` with ``A = M^j``, ``B = M^{j−1} + … + 1``; a stream's
values are drawn ``j`` at a time, its next ``j`` states from its last ``j``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["PCG64Rows"]

_U = np.uint64
_M32, _S32 = _U(0xFFFFFFFF), _U(32)
_MULT = 0x2360ED051FC65DA44385DF649FCCF645  # NumPy's PCG64 multiplier M
_MASK128 = (1 << 128) - 1
_TO_DOUBLE = 1.0 / 9007199254740992.0  # 2⁻⁵³
#: rows stepped at a time (memory only: the values do not depend on it)
CHUNK = 2**16
#: values stepped at once, about (rows × interleaved steps, :meth:`PCG64Rows.doubles`): enough
#: that numpy's cost per call is small, few enough that a step's temporaries stay in the cache
#: (speed only). Measured against one step at a time: 6 000 rows × 300 values 29.7 → 20.8 ms,
#: 600 × 300 12.9 → 5.6 ms, 60 × 300 9.0 → 1.4 ms; 60 000 rows × 30 (one step at a time, in
#: place) 17.1 → 14.3 ms (benchmarks/bench_pcg.py times the banks)
SPAN = 2**15
#: interleaved steps at most
MAX_JUMP = 32


def _words(value: int) -> tuple[np.uint64, np.uint64]:
    return _U(value >> 64), _U(value & 0xFFFFFFFFFFFFFFFF)


def _jump(j: int) -> tuple[int, int]:
    """(A, B) with ``s_{k+j} = A·s_k + B·c (mod 2¹²⁸)`` for the step ``s ← s·M + c``."""
    a, b = 1, 0
    for _ in range(j):
        a, b = (a * _MULT) & _MASK128, (b * _MULT + 1) & _MASK128
    return a, b


def _times(hi, lo, k: int, out_hi, out_lo, t) -> None:
    """``(hi, lo)·k (mod 2¹²⁸)`` into ``out_hi``, ``out_lo`` (uint64 arrays, none of them
    ``hi`` or ``lo``; ``t``: four temporaries of their shape). ``hi(lo·k_lo)`` is assembled
    from four 32-bit partial products."""
    k_hi, k_lo = _words(k)
    b0, b1 = k_lo & _M32, k_lo >> _S32
    a0, a1, p01, p10 = t
    np.bitwise_and(lo, _M32, out=a0)
    np.right_shift(lo, _S32, out=a1)
    np.multiply(a0, b1, out=p01)
    np.multiply(a1, b0, out=p10)
    np.multiply(a0, b0, out=a0)  # p00
    np.multiply(a1, b1, out=a1)  # p11
    np.right_shift(a0, _S32, out=a0)  # mid = (p00 >> 32) + (p01 & M32) + (p10 & M32)
    np.add(a1, p01 >> _S32, out=a1)  # p11 + (p01 >> 32) + (p10 >> 32) + (mid >> 32)
    np.add(a1, p10 >> _S32, out=a1)
    np.add(a0, np.bitwise_and(p01, _M32, out=p01), out=a0)
    np.add(a0, np.bitwise_and(p10, _M32, out=p10), out=a0)
    np.add(a1, np.right_shift(a0, _S32, out=a0), out=a1)  # hi(lo·k_lo)
    np.multiply(hi, k_lo, out=out_hi)
    np.add(out_hi, a1, out=out_hi)
    np.add(out_hi, np.multiply(lo, k_hi, out=a0), out=out_hi)
    np.multiply(lo, k_lo, out=out_lo)


def _plus(hi, lo, c_hi, c_lo) -> None:
    """``(hi, lo) += (c_hi, c_lo) (mod 2¹²⁸)``, in place."""
    np.add(lo, c_lo, out=lo)
    np.add(hi, c_hi, out=hi)
    np.add(hi, lo < c_lo, out=hi, casting="unsafe")  # the carry


def _step(hi, lo, inc_hi, inc_lo):
    """``s·M + c (mod 2¹²⁸)`` for states (hi, lo) and increments (inc_hi, inc_lo)."""
    new_hi, new_lo = np.empty_like(hi), np.empty_like(lo)
    _times(hi, lo, _MULT, new_hi, new_lo, [np.empty_like(lo) for _ in range(4)])
    _plus(new_hi, new_lo, inc_hi, inc_lo)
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

        Stepped :data:`CHUNK` rows at a time (a step's temporaries, one value a row each,
        would otherwise be 1 KB an agent at 10⁵ agents), and ``j`` steps of each at a time
        (:data:`SPAN`): its first ``j`` states stepped one by one, then every state ``j``
        ahead at once (``s_{q+j} = A·s_q + B·c``), the outputs in blocks of ``j`` rows."""
        if out is None:
            out = np.empty((k, len(rows)))
        if k <= 0:
            return out
        for a in range(0, len(rows), CHUNK):
            part = rows[a : a + CHUNK]
            m = len(part)
            j = max(1, min(k, MAX_JUMP, SPAN // max(m, 1)))
            hi, lo, new_hi, new_lo, x, r, word, *tmp = (np.empty((j, m), _U) for _ in range(11))
            inc_hi, inc_lo = self.inc_hi[part], self.inc_lo[part]
            h, low = self.hi[part], self.lo[part]
            for q in range(j):  # the first j states, one step at a time
                _times(h, low, _MULT, hi[q], lo[q], [y[0] for y in tmp])
                _plus(hi[q], lo[q], inc_hi, inc_lo)
                h, low = hi[q], lo[q]
            a_j, b_j = _jump(j)
            c_hi, c_lo = inc_hi, inc_lo
            if j > 1:  # each stream's increment j steps ahead, B·c
                c_hi, c_lo = np.empty(m, _U), np.empty(m, _U)
                _times(inc_hi, inc_lo, b_j, c_hi, c_lo, [y[0] for y in tmp])
            for q in range(0, k, j):
                if q:  # every state j steps ahead
                    _times(hi, lo, a_j, new_hi, new_lo, tmp)
                    _plus(new_hi, new_lo, c_hi, c_lo)
                    hi, new_hi, lo, new_lo = new_hi, hi, new_lo, lo
                # the outputs: rotr64(hi ⊕ lo, hi >> 58), then a double of its top 53 bits
                np.bitwise_xor(hi, lo, out=x)
                np.right_shift(hi, _U(58), out=r)
                np.right_shift(x, r, out=word)
                np.bitwise_and(np.subtract(_U(64), r, out=r), _U(63), out=r)
                np.bitwise_or(word, np.left_shift(x, r, out=x), out=word)
                np.right_shift(word, _U(11), out=word)
                n_out = min(j, k - q)
                into = out[q : q + n_out, a : a + m]
                np.multiply(word[:n_out], _TO_DOUBLE, out=into, casting="unsafe")
            last = (k - 1) % j  # (the state of the k-th value)
            self.hi[part], self.lo[part] = hi[last], lo[last]
        return out
