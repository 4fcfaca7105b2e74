"""The order of a window's samples (:mod:`fwat_des.engine.cohorts.vector_async`): their event
order (:func:`event_order`), then their dependency levels (:func:`levels`).

Sample (i, t) depends on the last samples before t of agent i and of each of its neighbours
(their states at t are closed forms from them, their messages were sent by them), and, for a
zero-delay message sent at t, on the phase 1 of a neighbour sampling at t too: so the samples of
an instant share a level, and every other dependency lies in a lower one. A level is then one
cohort, lived in one numpy pass, so the fewer the levels the fewer the passes.

The levels here are the fewest there are: each instant's samples are one node of the window's
dependency graph, and a node's level is the length of the longest chain of dependencies below
it, found by peeling the graph (Kahn's algorithm, one numpy step a level): level 0 is the nodes
with no dependency inside the window, level L + 1 those whose last dependency was in level L.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp


def event_order(t_ba, first, up, rank, samples_before) -> tuple[np.ndarray, np.ndarray]:
    """The window's samples (by agent, then time: instants ``t_ba``) in event order: by
    instant, then by the event order of the agent's previous sample — sample ``up``'s position
    in the window (after the ``samples_before`` of earlier windows), or, for an agent's first
    sample in the window (``first``), its agent's ``rank``. Returns the order and each
    sample's position in it.

    Only samples that share an instant have their order decided by that key (the keys of an
    instant's samples are distinct: earlier windows' positions are all below
    ``samples_before``), and it can change only the order of such samples: so their
    positions alone are sorted again, until the order holds still (a tied sample's previous
    sample may be tied too)."""
    S = len(t_ba)
    ev = np.argsort(t_ba, kind="stable")
    pos = np.empty(S, dtype=np.int64)
    pos[ev] = np.arange(S)
    T = t_ba[ev]
    same = T[1:] == T[:-1]
    if not same.any():
        return ev, pos
    tied = np.flatnonzero(np.append(same, False) | np.insert(same, 0, False))
    T_tied = T[tied]  # (sorted: an instant's tied positions stay together)
    while True:
        m = ev[tied]
        key = np.where(first[m], rank[m], samples_before + pos[up[m]])
        new = m[np.lexsort((key, T_tied))]
        if np.array_equal(new, m):
            return ev, pos
        ev[tied] = new
        pos[new] = tied


def levels(T: np.ndarray, prev: np.ndarray, dep: np.ndarray, guess: np.ndarray | None = None):
    """The window's samples (event order: instants ``T``; ``prev`` each one's agent's previous
    sample, ``dep`` each neighbour's last before it, −1 where before the window) in level order
    (event order within a level), where each level begins (and the end), and each sample's
    level. ``guess``: levels to try first (the previous window's: with fixed offsets, windows
    of the same length have the same levels), kept if they are the longest chains here — a
    check of one pass, since those are the only levels with every node one above its highest
    dependency."""
    S = len(T)
    if not S:
        return np.zeros(0, dtype=np.int64), [0], np.zeros(0, dtype=np.int64)
    # nodes: the instants' samples (event order: T increasing, so an instant's are together)
    new = np.empty(S, dtype=bool)
    new[0] = True
    np.not_equal(T[1:], T[:-1], out=new[1:])
    alone = bool(new.all())
    node = np.arange(S) if alone else np.cumsum(new) - 1
    G = int(node[-1]) + 1
    D = np.concatenate([prev[:, None], dep], axis=1)
    if guess is not None and len(guess) == S and _longest(guess, D, None if alone else new):
        per = guess
    else:
        per = _peeled(D, node, G, alone)
    keys = per.astype(np.uint16) if S <= 2**16 else per  # (a radix sort, stable)
    order = np.argsort(keys, kind="stable")
    bounds = np.flatnonzero(np.diff(per[order])) + 1
    return order, [0, *bounds.tolist(), S], per


def _longest(per: np.ndarray, D: np.ndarray, new: np.ndarray | None) -> bool:
    """Whether ``per`` gives every instant's samples one level above their highest dependency
    (0 without one): the longest chains (they solve that in topological order, one way)."""
    need = np.append(per, -1)[np.where(D >= 0, D, len(per))].max(axis=1) + 1
    if new is not None:  # (an instant's samples: the highest of theirs)
        starts = np.flatnonzero(new)
        need = np.repeat(np.maximum.reduceat(need, starts), np.diff(np.append(starts, len(per))))
    return bool(np.array_equal(need, per))


def _peeled(D: np.ndarray, node: np.ndarray, G: int, alone: bool) -> np.ndarray:
    """Each sample's level, by peeling the instants' dependency graph (Kahn's algorithm)."""
    has = D >= 0
    parents = node[D[has]]  # by dependent sample (rows of D in order), then column
    per_sample = has.sum(axis=1)
    indeg = per_sample if alone else np.bincount(node, weights=per_sample, minlength=G)
    indeg = np.append(indeg.astype(np.int64), 2**62)  # (node G: the pad, never released)
    # each node's dependents, padded with G: the node-by-parent incidence transposed (scipy's
    # counting sort; an instant that depends twice on one node counts it twice, both ways)
    ptr = np.zeros(G + 1, dtype=np.int64)
    np.cumsum(indeg[:G], out=ptr[1:])
    by_parent = sp.csr_matrix(
        (np.ones(len(parents), dtype=np.int8), parents, ptr), shape=(G, G)
    ).tocsc()
    count = np.diff(by_parent.indptr)
    slot = np.arange(len(by_parent.indices)) - np.repeat(by_parent.indptr[:-1], count)
    kids = np.full((G + 1, max(1, int(count.max()))), G, dtype=np.int64)
    kids[np.repeat(np.arange(G), count), slot] = by_parent.indices
    # peel: each step releases the nodes whose every dependency is now below
    level = np.empty(G, dtype=np.int64)
    front = np.flatnonzero(indeg == 0)
    stamp = np.empty(G + 1, dtype=np.int64)
    L, released = 0, len(front)
    while len(front):
        level[front] = L
        L += 1
        below = kids[front].ravel()
        np.subtract.at(indeg, below, 1)
        ready = below[indeg[below] == 0]
        if len(ready) > 1:  # (a node released by several of the front: once)
            at = np.arange(len(ready))
            stamp[ready] = at
            ready = ready[stamp[ready] == at]
        front = ready
        released += len(ready)
    assert released == G, "levels: the dependencies of a window's samples form no cycle"
    return level if alone else level[node]
