"""The graph operators of the matrix forms: the Laplacian ``L = BᵀB`` and the oriented
incidence matrix ``B`` of each graph (row ``e = (i, j)``, ``i < j``: +1 at ``i``, −1 at
``j``), dense for small graphs and scipy CSR above :data:`SPARSE_ABOVE` agents, built once
per distinct graph of a topology (:class:`OperatorCache`).
"""

from __future__ import annotations

from collections.abc import Callable, Collection
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.sparse.csgraph import connected_components

from ..model.graphs import Topology

#: Graphs on more than this many agents use scipy.sparse CSR matrices, smaller ones dense.
SPARSE_ABOVE = 100

Matrix = NDArray[np.float64] | sp.csr_matrix

_csr_matvec: Callable[..., None] | None
try:  # the kernel behind ``L @ x`` for CSR: ~2 µs less per product than the operator's checks
    from scipy.sparse._sparsetools import csr_matvec as _csr_matvec
except ImportError:  # pragma: no cover - a SciPy that moved it: ``L @ x``, the same numbers
    _csr_matvec = None


@dataclass(frozen=True)
class Operators:
    """Incidence ``B`` (m, n), Laplacian ``L = BᵀB`` (n, n) and components of one edge set."""

    B: Matrix
    L: Matrix
    empty: bool
    labels: NDArray[np.integer[Any]]  # connected component of each agent
    max_degree: int
    minus_L: Matrix  # −L: (−L) @ x is −(L @ x) exactly (every product and sum negated)
    #: ``L e^{−Lx}`` of one state vector x through SciPy's CSR kernel, called directly (sparse
    #: graphs; the sampled reference's inner loop): ``L @ x``'s numbers without its checks
    fwat_drift: Callable[[NDArray[np.float64]], NDArray[np.float64]] | None = None


def _fwat_kernel(
    L: sp.csr_matrix, matvec: Callable[..., None]
) -> Callable[[NDArray[np.float64]], NDArray[np.float64]]:
    """:attr:`Operators.fwat_drift` of the CSR Laplacian ``L``, by SciPy's ``csr_matvec``."""
    n, indptr, indices, data, minus_data = L.shape[0], L.indptr, L.indices, L.data, -L.data
    zeros, exp = np.zeros, np.exp

    def fwat_drift(x: NDArray[np.float64]) -> NDArray[np.float64]:
        y = zeros(n)
        matvec(n, n, indptr, indices, minus_data, x, y)  # −Lx
        exp(y, out=y)
        out = zeros(n)
        matvec(n, n, indptr, indices, data, y, out)  # L e^{−Lx}
        return out

    return fwat_drift


def operators_of(edges: Collection[tuple[int, int]], n: int) -> Operators:
    """B (row e = (i, j), i < j: +1 at i, −1 at j) and L = BᵀB; CSR above SPARSE_ABOVE."""
    pairs = np.array(sorted(edges), dtype=np.intp).reshape(-1, 2)
    m = len(pairs)
    rows = np.repeat(np.arange(m), 2)
    vals = np.tile([1.0, -1.0], m)
    B = sp.csr_matrix((vals, (rows, pairs.ravel())), shape=(m, n))
    L = (B.T @ B).tocsr()
    _, labels = connected_components(L, directed=False)
    degree = int(np.rint(L.diagonal().max())) if n else 0
    if n <= SPARSE_ABOVE:
        L = L.toarray()
        return Operators(B.toarray(), L, m == 0, labels, degree, -L)
    fwat_drift = _fwat_kernel(L, _csr_matvec) if _csr_matvec is not None else None
    return Operators(B, L, m == 0, labels, degree, -L, fwat_drift)


class OperatorCache:
    """The operators of each topology segment, built once per distinct graph."""

    def __init__(self, topo: Topology, n: int):
        self.topo, self.n = topo, n
        self._by_graph: dict[str | None, Operators] = {}

    def of_segment(self, k: int) -> Operators:
        seg = self.topo.segments[k]
        key = None if seg.empty or seg.graph is None else seg.graph
        if key not in self._by_graph:
            self._by_graph[key] = operators_of(self.topo.edges_of_segment(k), self.n)
        return self._by_graph[key]
