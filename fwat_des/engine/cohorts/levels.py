"""The dependency levels of a window's samples (:mod:`fwat_des.engine.cohorts.vector_async`).

Sample (i, t) depends on the last samples before t of agent i and of each of its neighbours
(their states at t are closed forms from them, their messages were sent by them), and, for a
zero-delay message sent at t, on the phase 1 of a neighbour sampling at t too: so the samples of
an instant share a level, and every other dependency lies in a lower one. A level is then one
cohort, lived in one numpy pass. The levels here are the fewest a period at a time: each period's
samples get ``1 + max`` of their dependencies' levels within the period, above the period's base
(the levels before it), worked out by passes of that rule from a hint (each agent's level in
the previous period: with fixed offsets the same, so one pass checks it), or, where the hint is
off, afresh a few dozen samples at a time.
"""

from __future__ import annotations

import numpy as np


def levels(T, prev, dep, start: int, h: int, a, hint) -> tuple[np.ndarray, list[int]]:
    """The window's samples (event order: instants ``T``, agents ``a``; ``prev`` each one's
    agent's previous sample, ``dep`` each neighbour's last before it, −1 where before the
    window) in level order, and where each level begins (and the end). ``hint``: each agent's
    level in its last period, updated."""
    S = len(T)
    # (dependencies × samples: numpy reduces across rows fast, along short rows not)
    D = np.concatenate([prev[None, :], dep.T])
    level = np.empty(S, dtype=np.int64)
    cuts = np.searchsorted(T, start + h * np.arange(1, (T[-1] - start) // h + 1))
    base = 0
    for c0, c1 in zip([0, *cuts.tolist()], [*cuts.tolist(), S], strict=True):
        if c1 <= c0:
            continue
        m = c1 - c0
        local = np.where(D[:, c0:c1] >= c0, D[:, c0:c1] - c0, m)  # earlier: the sentinel
        tied = np.diff(T[c0:c1]) == 0
        starts = np.flatnonzero(np.concatenate([[True], ~tied])) if tied.any() else None
        lv = np.zeros(m + 1, dtype=np.int64)
        lv[:m] = hint[a[c0:c1]]
        # the hint checked, or mended where it is a pass or two off; else worked out afresh
        # a few dozen samples at a time (each sample's level is final once those it depends
        # on are: a chunk needs as many passes as its own depth, not the period's)
        if not _relax(lv, local, starts, 0, m, passes=2):
            lv[:m] = 0
            step = max(64, m // 8)
            cuts = np.arange(step, m, step)
            if starts is not None:  # (a chunk never splits an instant's samples)
                at = np.searchsorted(starts, cuts)
                cuts = np.unique(np.append(starts, m)[at])
            for q0, q1 in zip([0, *cuts.tolist()], [*cuts.tolist(), m], strict=True):
                if q1 > q0:
                    _relax(lv, local, starts, q0, q1)
        hint[a[c0:c1]] = lv[:m]
        level[c0:c1] = base + lv[:m]
        base += int(lv[:m].max())
    order = np.argsort(level, kind="stable")
    bounds = np.flatnonzero(np.diff(level[order])) + 1
    return order, [0, *bounds.tolist(), S]


def _relax(lv, local, starts, lo: int, hi: int, passes: int | None = None) -> bool:
    """Passes of ``lv[lo:hi] = 1 + max(lv[deps])`` (``local``: dependencies × samples; the
    samples from each of ``starts`` on to the next share the highest) until nothing changes
    (True), or ``passes`` of them (False if something still changed)."""
    blk = local[:, lo:hi]
    groups = None
    if starts is not None:
        inside = starts[np.searchsorted(starts, lo) : np.searchsorted(starts, hi)] - lo
        if len(inside) < hi - lo:  # (some instant here has several samples)
            groups = (inside, np.diff(np.append(inside, hi - lo)))
    done = 0
    while True:
        new = lv[blk].max(axis=0) + 1
        if groups is not None:
            new = np.repeat(np.maximum.reduceat(new, groups[0]), groups[1])
        if np.array_equal(new, lv[lo:hi]):
            return True
        lv[lo:hi] = new
        done += 1
        if passes is not None and done >= passes:
            return False
