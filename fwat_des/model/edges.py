"""An edge set's arrays: both directions of every edge as sorted keys ``i·n + j``, and the
adjacency and Laplacian built from them (the spectra's matrices, the neighbour lists and the
cohort engines' numbering of the links all start from the same keys); a topology's graphs
held as arrays (:class:`EdgeSet`)."""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Iterator, Set
from functools import lru_cache

import numpy as np

Edge = tuple[int, int]


class EdgeSet(Set[Edge]):
    """An undirected edge set ``{(i, j): i < j}`` among ``n`` agents, held as its sorted keys
    ``i·n + j``: 8 bytes an edge, where a frozenset of tuples takes about 112 (336 bytes an
    agent at 10⁵ agents of degree 6, for as long as the topology lives).

    A read-only set of tuples (``len``, ``in``, iteration in sorted order, comparisons and set
    operations, which give frozensets); the difference of two edge sets among the same
    agents is an edge set, worked out on the keys. Equal edge sets hash alike whatever their
    ``n``; an edge set and a frozenset of the same tuples are equal but hash differently (a
    cache keyed by both holds them apart, never confuses them)."""

    __slots__ = ("keys", "n", "_hashed")

    def __init__(self, keys: np.ndarray, n: int):
        """``keys``: the edges' sorted distinct keys ``i·n + j`` with i < j (int64)."""
        self.keys = keys
        self.keys.flags.writeable = False
        self.n = max(int(n), 1)
        self._hashed: int | None = None

    @classmethod
    def of(cls, edges: Iterable[Edge], n: int) -> EdgeSet:
        """The edge set of pairs ``(i, j)``, i < j, each once (a frozenset's, an edge list's)."""
        if isinstance(edges, EdgeSet) and edges.n == max(n, 1):
            return edges
        edges = edges if isinstance(edges, Set) else frozenset(edges)
        flat = np.fromiter(
            itertools.chain.from_iterable(edges), dtype=np.int64, count=2 * len(edges)
        )
        keys = flat[0::2] * max(n, 1) + flat[1::2]
        keys.sort()
        return cls(keys, n)

    @classmethod
    def _from_iterable(cls, it: Iterable[Edge]) -> frozenset[Edge]:  # type: ignore[override]
        return frozenset(it)  # (the set operations' results)

    def pairs(self) -> tuple[np.ndarray, np.ndarray]:
        """The edges' i and j, as arrays, in sorted order."""
        return pair_arrays(self.keys, self.n)

    def __len__(self) -> int:
        return len(self.keys)

    def __iter__(self) -> Iterator[Edge]:
        i, j = self.pairs()
        return zip(i.tolist(), j.tolist(), strict=True)

    def __contains__(self, pair: object) -> bool:
        if not (isinstance(pair, tuple) and len(pair) == 2):
            return False
        i, j = pair
        if not (isinstance(i, int | np.integer) and isinstance(j, int | np.integer)):
            return False
        if not 0 <= i < j < self.n:
            return False
        key = int(i) * self.n + int(j)
        at = int(np.searchsorted(self.keys, key))
        return at < len(self.keys) and int(self.keys[at]) == key

    def __eq__(self, other: object) -> bool:
        if isinstance(other, EdgeSet) and other.n == self.n:
            return bool(np.array_equal(self.keys, other.keys))
        return super().__eq__(other)

    def __hash__(self) -> int:
        if self._hashed is None:  # (of the pairs, not the keys: the same whatever n)
            i, j = self.pairs()
            self._hashed = hash(np.concatenate([i, j]).tobytes())
        return self._hashed

    def __sub__(self, other: object):
        if isinstance(other, EdgeSet) and other.n == self.n:
            return EdgeSet(np.setdiff1d(self.keys, other.keys, assume_unique=True), self.n)
        return super().__sub__(other)  # type: ignore[operator]

    def __reduce__(self):
        return EdgeSet, (np.array(self.keys), self.n)

    def __repr__(self) -> str:
        return f"EdgeSet({len(self)} edges among {self.n} agents)"


@lru_cache(maxsize=4)
def directed_keys(edges: Set[Edge], n: int) -> np.ndarray:
    """Both directions of every edge as the keys ``i·n + j``, sorted (int64): the adjacency's
    CSR order, the neighbour lists' order and the engines' numbering of the links all come
    from it (cached per edge set; one pass over the set's tuples, which at 10⁵ agents costs
    more than everything done with the keys, and an :class:`EdgeSet` has none)."""
    i, j = EdgeSet.of(edges, n).pairs()
    keys = np.concatenate([i * n + j, j * n + i])
    keys.sort()
    keys.flags.writeable = False  # (shared by every caller)
    return keys


def pair_arrays(keys: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The keys' pairs ``(i, j)`` as the arrays of their i and their j."""
    return keys // max(n, 1), keys % max(n, 1)


def csr_matrices(edges: Set[Edge], n: int):
    """The adjacency and the Laplacian ``D − A`` as scipy CSR matrices, and the degrees.

    Canonical CSR (rows by i, columns sorted), built from the sorted keys: what scipy's
    COO → CSR of both directions and its ``D − A`` make (an isolated agent's zero diagonal not
    stored), without them — the same terms in the same order for every product
    (tests/test_spectra.py)."""
    import scipy.sparse as sp

    keys = directed_keys(edges, n)
    src, dst = pair_arrays(keys, n)
    row_end = np.searchsorted(keys, np.arange(1, n + 1, dtype=np.int64) * n)
    ptr = np.concatenate([[0], row_end])
    index = np.int32 if len(keys) + n < 2**31 else np.int64
    degree = np.diff(ptr).astype(np.float64)
    adjacency = sp.csr_matrix(
        (np.ones(len(keys)), dst.astype(index), ptr.astype(index)), shape=(n, n)
    )
    # L = D − A: the diagonal entry of row i before its first neighbour j > i (none for
    # an isolated agent, as scipy's D − A drops its zero)
    rows = np.flatnonzero(degree)
    before = (ptr[:-1] + np.bincount(src[dst < src], minlength=n)[:n])[rows]
    laplacian = sp.csr_matrix(
        (
            np.insert(np.full(len(keys), -1.0), before, degree[rows]),
            np.insert(dst, before, rows).astype(index),
            (ptr + np.concatenate([[0], np.cumsum(degree > 0)])).astype(index),
        ),
        shape=(n, n),
    )
    return adjacency, laplacian, degree
