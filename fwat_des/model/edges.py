"""An edge set's arrays: both directions of every edge as sorted keys ``i·n + j``, and the
adjacency and Laplacian built from them (the spectra's matrices, the neighbour lists and the
cohort engines' numbering of the links all start from the same keys)."""

from __future__ import annotations

import itertools
from functools import lru_cache

import numpy as np

Edge = tuple[int, int]


@lru_cache(maxsize=4)
def directed_keys(edges: frozenset[Edge], n: int) -> np.ndarray:
    """Both directions of every edge as the keys ``i·n + j``, sorted (int64): the adjacency's
    CSR order, the neighbour lists' order and the engines' numbering of the links all come
    from it (cached per edge set; one pass over the set's tuples, which at 10⁵ agents costs
    more than everything done with the keys)."""
    flat = np.fromiter(itertools.chain.from_iterable(edges), dtype=np.int64, count=2 * len(edges))
    i, j = flat[0::2], flat[1::2]
    keys = np.concatenate([i * n + j, j * n + i])
    keys.sort()
    keys.flags.writeable = False  # (shared by every caller)
    return keys


def pair_arrays(keys: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The keys' pairs ``(i, j)`` as the arrays of their i and their j."""
    return keys // max(n, 1), keys % max(n, 1)


def csr_matrices(edges: frozenset[Edge], n: int):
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
