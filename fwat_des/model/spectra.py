"""λ2 and λmax of a graph Laplacian by a method that cannot hang.

λ2 (the algebraic connectivity) sets the paper's η bound 1/λ̄2²; λmax the stability window
before tf. Each is computed once per distinct graph (cached by edge set), by the first method
that applies:

1. **dense** ``eigvalsh`` up to :data:`DENSE_MAX_N` agents (cubic, but exact to rounding);
2. **closed form** for the graphs that have one, recognised from the edge set whatever produced
   it (a generator or an explicit list): the cycle ``C_n`` (eigenvalues 2 − 2cos(2πk/n)), the
   path ``P_n`` (2 − 2cos(πk/n)), the complete graph (0 and n) and the star (0, 1 and n);
3. **shift-invert** on a sparse LU factorisation, when its size estimate fits (the envelope
   after reverse Cuthill–McKee, which bounds the fill and work of a factorisation in that
   order, is small and thin: :meth:`LaplacianGraph.factor_fits`): λ2 is 1/θ for the largest
   eigenvalue θ of ``P G P``, G the inverse of the Laplacian grounded at agent 0 (padded with
   a zero row and column) and P the projection off the constant vector — ``P G P`` is the
   pseudo-inverse of L, so small spectral gaps (paths, grids, geometric graphs) converge in a
   few dozen solves; λmax is σ − 1/θ for ``(σI − L)⁻¹``, σ just above the bound max over
   edges of dᵢ + dⱼ;
4. **Lanczos** on the Laplacian itself, the constant vector moved to the top of the
   spectrum: fast where the spectrum has a large gap (random regular, Erdős–Rényi, hypercubes),
   whose LU factors fill in.

The sparse methods stop when the residual is within :data:`RTOL` of the eigenvalue (so the
result is within ``RTOL`` of an eigenvalue, relatively), and every one is bounded: at most
:data:`MAX_OPERATOR_CALLS` operator applications and :data:`TIME_LIMIT_S` seconds each. If
none converges in that effort, the result is not converged (``Eigenvalue.converged`` is
false) and holds rigorous bounds instead: for λ2, Mohar's lower bound 4/(n·D) (with D ≤ twice
the eccentricity of agent 0) and the Rayleigh quotient of the distances from agent 0 as the
upper bound; for λmax, Δ + 1 and max over edges of dᵢ + dⱼ. Its ``value`` is then the
conservative end for its use: the lower bound of λ2 (the η bound 1/λ2² is then an upper
bound) and the upper bound of λmax.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Collection, Set
from dataclasses import dataclass
from functools import cached_property, lru_cache

import numpy as np

from .edges import EdgeSet, csr_matrices, directed_keys, pair_arrays

Edge = tuple[int, int]

#: up to this many agents spectra are dense ``eigvalsh`` (values unchanged since the start)
DENSE_MAX_N = 1000
#: the sparse methods' relative tolerance (on the residual of the Ritz pair)
RTOL = 1e-8
#: operator applications (products or solves) one sparse eigenvalue may take at most
MAX_OPERATOR_CALLS = 4000
#: seconds one sparse eigenvalue may take at most (checked at every operator application)
TIME_LIMIT_S = 60.0
#: the LU factorisation is tried when the envelope after reverse Cuthill–McKee has at most
#: this many entries (10⁸: ≤ 2.4 GB of factors in that order, values and indices of L and
#: U), at most FACTOR_MAX_WORK multiply-adds (10¹¹: ~1 min at 2 GFlop/s) and at most
#: FACTOR_MAX_DENSITY of the lower triangle. SuperLU's minimum-degree order fills less than
#: the envelope on such graphs (measured: a 316 × 316 grid, 5.6e6 entries for an envelope of
#: 2.1e7, 1 s; a geometric graph of 10⁵ agents with radius 0.008, 1.8e7 for 6.2e7, 6 s)
FACTOR_MAX_ENTRIES = 10**8
FACTOR_MAX_WORK = 1e11
FACTOR_MAX_DENSITY = 0.1
#: σ for λmax's shift-invert: (1 + this) × max over edges of dᵢ + dⱼ (≥ λmax)
SHIFT_MARGIN = 1e-6


@dataclass(frozen=True)
class Eigenvalue:
    """One eigenvalue (λ2 or λmax) and how it was found.

    ``value`` is the eigenvalue when ``converged``; otherwise the conservative end of
    ``[low, high]`` (see the module docstring). ``method`` is one of ``"dense"``,
    ``"closed form (cycle)"`` (and path, complete, star), ``"shift-invert"``, ``"lanczos"``,
    ``"bounds"`` (not converged) or ``"trivial"`` (no edges, disconnected, one agent).
    """

    value: float
    low: float
    high: float
    method: str
    converged: bool = True

    @classmethod
    def exact(cls, value: float, method: str) -> Eigenvalue:
        return cls(value, value, value, method)


@dataclass(frozen=True)
class Spectrum:
    """λ2, λmax and connectedness of one graph (the values of :class:`Eigenvalue`)."""

    lambda2: float
    lambda_max: float
    connected: bool


#: how often (in Lanczos steps) the tridiagonal matrix's extreme eigenpair is checked
CHECK_EVERY = 10


def _dot(a: np.ndarray, b: np.ndarray, out: np.ndarray | None = None) -> float:
    """a · b summed by numpy, not BLAS: a threaded BLAS dot of 10⁵ entries costs ~10 times
    more on a busy 2-core machine than it saves."""
    return float(np.add.reduce(np.multiply(a, b, out=out)))


def _extreme_eigenvalue(
    apply: Callable[[np.ndarray], np.ndarray], n: int, *, largest: bool
) -> float | None:
    """The largest (or smallest) eigenvalue of a symmetric operator by the Lanczos recurrence,
    or None if it does not converge within :data:`MAX_OPERATOR_CALLS` and
    :data:`TIME_LIMIT_S`.

    No basis is kept and none is reorthogonalised: the recurrence's loss of orthogonality
    only repeats eigenvalues already found (Paige), and the extreme Ritz value θ of the
    tridiagonal T_k with eigenvector s is accepted when the residual β_k·|s_k| of its Ritz
    pair is ≤ RTOL·|θ| — so θ is within RTOL·|θ| of an eigenvalue. Each step is one operator
    application and a few vector operations (ARPACK's restarts and full reorthogonalisation
    cost several times more on a 10⁵-agent graph). The start vector is fixed: results are
    repeatable.
    """
    from scipy.linalg import eigh_tridiagonal

    deadline = time.monotonic() + TIME_LIMIT_S
    q = np.random.default_rng(0).standard_normal(n)
    q /= math.sqrt(_dot(q, q))
    q_prev, tmp = np.zeros(n), np.empty(n)
    beta_prev = scale = 0.0
    alphas: list[float] = []
    betas: list[float] = []
    for k in range(1, MAX_OPERATOR_CALLS + 1):
        if time.monotonic() > deadline:
            return None
        w = apply(q)
        alpha = _dot(q, w, tmp)
        w -= np.multiply(q, alpha, out=tmp)
        w -= np.multiply(q_prev, beta_prev, out=tmp)
        beta = math.sqrt(_dot(w, w, tmp))
        alphas.append(alpha)
        betas.append(beta)
        scale = max(scale, abs(alpha))
        breakdown = beta <= 1e-14 * scale  # an invariant subspace: T_k's values are exact
        if k % CHECK_EVERY and not breakdown and k < MAX_OPERATOR_CALLS:
            q_prev, q, beta_prev = q, w / beta, beta
            continue
        pick = k - 1 if largest else 0
        vals, vecs = eigh_tridiagonal(
            np.array(alphas), np.array(betas[:-1]), select="i", select_range=(pick, pick)
        )
        theta = float(vals[0])
        if breakdown or beta * abs(vecs[-1, 0]) <= RTOL * abs(theta):
            return theta
        q_prev, q, beta_prev = q, w / beta, beta
    return None


class LaplacianGraph:
    """A graph on agents ``0..n-1`` as sparse matrices, with what the methods need."""

    def __init__(self, edges: Collection[Edge], n: int):
        self.n = n
        self.m = len(edges)
        self._edges = _key(edges)
        self.adjacency, self.laplacian, self.degree = csr_matrices(self._edges, n)

    @cached_property
    def connected(self) -> bool:
        from scipy.sparse.csgraph import connected_components

        if self.n <= 1:
            return True
        return connected_components(self.adjacency, directed=False)[0] == 1

    @cached_property
    def edge_degree_bound(self) -> float:
        """max over edges of dᵢ + dⱼ: an upper bound of λmax (Anderson and Morley); over
        both directions of every edge, the same maximum."""
        if not self.m:
            return 0.0
        i, j = pair_arrays(directed_keys(self._edges, self.n), self.n)
        return float(np.max(self.degree[i] + self.degree[j]))

    @cached_property
    def envelope(self) -> tuple[int, float]:
        """(entries, work) of the envelope after reverse Cuthill–McKee: with wᵢ the distance
        from row i's first entry to its diagonal, Σwᵢ entries and Σwᵢ² multiply-adds bound a
        factorisation of L in that order (fill stays inside the envelope)."""
        import scipy.sparse as sp
        from scipy.sparse.csgraph import reverse_cuthill_mckee

        pattern = (self.adjacency + sp.identity(self.n, format="csr")).tocsr()
        perm = reverse_cuthill_mckee(pattern, symmetric_mode=True)
        p = pattern[perm][:, perm].tocsr()
        first = np.minimum.reduceat(p.indices, p.indptr[:-1])
        rows = np.arange(self.n)
        width = (rows - np.minimum(first, rows)).astype(float)
        return int(width.sum()), float(width @ width)

    def factor_fits(self) -> bool:
        """Whether to factorise: the envelope is small (:data:`FACTOR_MAX_ENTRIES`,
        :data:`FACTOR_MAX_WORK`) and thin (:data:`FACTOR_MAX_DENSITY`). A thick envelope is
        an expander's (random regular: 57 % of the lower triangle at n = 10⁴, hypercubes
        31 %; grids and geometric graphs ≤ 2 %): its factors fill in whatever the order, and
        its spectral gap is large, so Lanczos is the method there."""
        entries, work = self.envelope
        return (
            entries <= FACTOR_MAX_ENTRIES
            and work <= FACTOR_MAX_WORK
            and entries <= FACTOR_MAX_DENSITY * self.n * (self.n - 1) / 2
        )

    # closed forms -------------------------------------------------------------------------
    @cached_property
    def family(self) -> str | None:
        """ "cycle", "path", "complete" or "star" when the edge set is that graph, else None."""
        n, m, deg = self.n, self.m, self.degree
        if n < 3 or not self.connected:
            return None
        if m == n * (n - 1) // 2:
            return "complete"
        if m == n and bool(np.all(deg == 2)):
            return "cycle"  # a connected 2-regular graph
        if m == n - 1:  # a tree
            if deg.max() <= 2:
                return "path"
            if deg.max() == n - 1:
                return "star"
        return None


def closed_form(family: str, n: int) -> tuple[float, float]:
    """(λ2, λmax) of the Laplacian of the cycle, path, complete graph or star on n ≥ 3 agents.

    The cycle's eigenvalues are 2 − 2cos(2πk/n) = 4 sin²(πk/n), k = 0..n−1: λ2 at k = 1,
    λmax at k = ⌊n/2⌋. The path's are 4 sin²(πk/(2n)), k = 0..n−1. The complete graph's are
    0 and n (n − 1 times); the star's 0, 1 (n − 2 times) and n. Written with sin² they have no
    cancellation: relative error a few ulp.
    """
    if family == "cycle":
        return 4 * math.sin(math.pi / n) ** 2, 4 * math.sin(math.pi * (n // 2) / n) ** 2
    if family == "path":
        return 4 * math.sin(math.pi / (2 * n)) ** 2, 4 * math.cos(math.pi / (2 * n)) ** 2
    if family == "complete":
        return float(n), float(n)
    if family == "star":
        return 1.0, float(n)
    raise ValueError(family)


# methods --------------------------------------------------------------------------------------
def _splu(matrix):
    """LU of a symmetric positive definite sparse matrix in SuperLU's minimum-degree order
    (diagonal pivots: no pivoting spoils the symmetry)."""
    from scipy.sparse.linalg import splu

    return splu(
        matrix.tocsc(),
        permc_spec="MMD_AT_PLUS_A",
        diag_pivot_thresh=0.0,
        options={"SymmetricMode": True},
    )


def _lambda2_shift_invert(g: LaplacianGraph) -> float | None:
    lu = _splu(g.laplacian[1:, 1:])  # grounded at agent 0: positive definite (connected)

    def apply(v: np.ndarray) -> np.ndarray:
        w = v - v.mean()
        x = np.zeros_like(w)
        x[1:] = lu.solve(w[1:])
        return x - x.mean()

    top = _extreme_eigenvalue(apply, g.n, largest=True)
    return None if top is None or top <= 0 else 1.0 / top


def _lambda2_lanczos(g: LaplacianGraph) -> float | None:
    L, shift = g.laplacian, g.edge_degree_bound  # the constant vector's eigenvalue → shift

    def apply(v: np.ndarray) -> np.ndarray:
        return L @ v + shift * v.mean()

    low = _extreme_eigenvalue(apply, g.n, largest=False)
    return None if low is None else max(low, 0.0)


def _lambda_max_shift_invert(g: LaplacianGraph) -> float | None:
    import scipy.sparse as sp

    sigma = g.edge_degree_bound * (1 + SHIFT_MARGIN)
    lu = _splu(sp.identity(g.n, format="csr") * sigma - g.laplacian)
    top = _extreme_eigenvalue(lu.solve, g.n, largest=True)
    return None if top is None or top <= 0 else sigma - 1.0 / top


def _lambda_max_lanczos(g: LaplacianGraph) -> float | None:
    L = g.laplacian
    return _extreme_eigenvalue(lambda v: L @ v, g.n, largest=True)


def _lambda2_bounds(g: LaplacianGraph) -> tuple[float, float]:
    """Rigorous bounds of λ2 of a connected graph: Mohar's 4/(n·D) ≤ λ2, D ≤ 2·ecc(0); and λ2
    ≤ the Rayleigh quotient of the distances from agent 0 (centred: orthogonal to 1), and
    ≤ n/(n − 1)·(smallest degree) (Fiedler)."""
    from scipy.sparse.csgraph import shortest_path

    dist = shortest_path(g.adjacency, indices=0, unweighted=True)
    low = 4.0 / (g.n * 2.0 * float(dist.max()))
    x = dist - dist.mean()
    quotient = float(x @ (g.laplacian @ x)) / float(x @ x)
    return low, min(quotient, g.n / (g.n - 1) * float(g.degree.min()))


# the entry points -----------------------------------------------------------------------------
def _key(edges: Collection[Edge]) -> Set[Edge]:
    """A hashable edge set for the caches: a frozenset or an :class:`~.edges.EdgeSet` as it
    is, anything else as a frozenset."""
    return edges if isinstance(edges, frozenset | EdgeSet) else frozenset(edges)


@lru_cache(maxsize=4)
def _graph(edges: Set[Edge], n: int) -> LaplacianGraph:
    return LaplacianGraph(edges, n)


def laplacian(edges: Collection[Edge], n: int) -> np.ndarray:
    """Dense graph Laplacian, shape (n, n) (for the dense spectra of small graphs and tests;
    :func:`sparse_laplacian` for products)."""
    L = np.zeros((n, n))
    for i, j in edges:
        L[i, j] -= 1.0
        L[j, i] -= 1.0
        L[i, i] += 1.0
        L[j, j] += 1.0
    return L


@lru_cache(maxsize=16)
def _dense(edges: Set[Edge], n: int) -> tuple[float, float]:
    ev = np.linalg.eigvalsh(laplacian(edges, n))
    return float(max(ev[1], 0.0)), float(ev[-1])


def sparse_laplacian(edges: Collection[Edge], n: int):
    """The graph Laplacian as a scipy CSR matrix, shape (n, n) (cached per edge set)."""
    return _graph(_key(edges), n).laplacian


def is_connected(edges: Collection[Edge], n: int) -> bool:
    """Whether the graph on agents ``0..n-1`` is connected."""
    return _graph(_key(edges), n).connected


def lambda2(edges: Collection[Edge], n: int, *, method: str | None = None) -> Eigenvalue:
    """λ2 of the graph's Laplacian (0 for a disconnected graph), cached per edge set.

    ``method`` forces one of ``"dense"``, ``"closed form"``, ``"shift-invert"``,
    ``"lanczos"`` (for tests; None: the first that applies, see the module docstring).
    """
    if method is None:
        return _lambda2_cached(_key(edges), n)
    return _lambda2(_key(edges), n, method)


def lambda_max(edges: Collection[Edge], n: int, *, method: str | None = None) -> Eigenvalue:
    """λmax of the graph's Laplacian, cached per edge set (``method`` as for :func:`lambda2`)."""
    if method is None:
        return _lambda_max_cached(_key(edges), n)
    return _lambda_max(_key(edges), n, method)


def spectrum(edges: Collection[Edge], n: int) -> Spectrum:
    """λ2, λmax (their values) and connectedness of a graph on ``n`` agents."""
    edges = _key(edges)
    connected = n <= 1 or is_connected(edges, n)
    return Spectrum(lambda2(edges, n).value, lambda_max(edges, n).value, connected)


@lru_cache(maxsize=16)
def _lambda2_cached(edges: Set[Edge], n: int) -> Eigenvalue:
    return _lambda2(edges, n, None)


@lru_cache(maxsize=16)
def _lambda_max_cached(edges: Set[Edge], n: int) -> Eigenvalue:
    return _lambda_max(edges, n, None)


def _auto(g: LaplacianGraph, method: str | None) -> list[str]:
    if method is not None:
        return [method]
    if g.family is not None:
        return ["closed form"]
    return ["shift-invert"] if g.factor_fits() else ["lanczos"]


def _lambda2(edges: Set[Edge], n: int, method: str | None) -> Eigenvalue:
    if n <= 1 or not edges:
        return Eigenvalue.exact(0.0, "trivial")
    if method == "dense" or (method is None and n <= DENSE_MAX_N):
        return Eigenvalue.exact(_dense(edges, n)[0], "dense")
    g = _graph(edges, n)
    if not g.connected:
        return Eigenvalue.exact(0.0, "trivial")
    for name in _auto(g, method):
        if name == "closed form":
            if g.family is None:
                raise ValueError("no closed form for this graph")
            return Eigenvalue.exact(closed_form(g.family, n)[0], f"closed form ({g.family})")
        value = (_lambda2_shift_invert if name == "shift-invert" else _lambda2_lanczos)(g)
        if value is not None:
            return Eigenvalue(value, value * (1 - RTOL), value * (1 + RTOL), name)
    low, high = _lambda2_bounds(g)
    return Eigenvalue(low, low, high, "bounds", converged=False)


def _lambda_max(edges: Set[Edge], n: int, method: str | None) -> Eigenvalue:
    if n <= 1 or not edges:
        return Eigenvalue.exact(0.0, "trivial")
    if method == "dense" or (method is None and n <= DENSE_MAX_N):
        return Eigenvalue.exact(_dense(edges, n)[1], "dense")
    g = _graph(edges, n)
    for name in _auto(g, method):
        if name == "closed form":
            if g.family is None:
                raise ValueError("no closed form for this graph")
            return Eigenvalue.exact(closed_form(g.family, n)[1], f"closed form ({g.family})")
        run = _lambda_max_shift_invert if name == "shift-invert" else _lambda_max_lanczos
        value = run(g)
        if value is not None:
            return Eigenvalue(value, value * (1 - RTOL), value * (1 + RTOL), name)
    low, high = float(g.degree.max()) + 1.0, g.edge_degree_bound
    return Eigenvalue(high, low, high, "bounds", converged=False)
