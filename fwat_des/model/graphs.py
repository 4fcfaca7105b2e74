"""Named graphs and the topology schedule (graph at t, switches, empty intervals); their
spectra come from :mod:`fwat_des.model.spectra`."""

from __future__ import annotations

import bisect
import itertools
import random
import time
from collections.abc import Sequence, Set
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

from .clock import to_ns, to_s
from .collector import paused_collector
from .edges import EdgeSet, directed_keys, pair_arrays
from .errors import ScenarioError, path_key
from .spectra import Eigenvalue, Spectrum, is_connected, lambda2, lambda_max, spectrum
from .streams import name_id, stream

if TYPE_CHECKING:
    from ..scenario.schema import Scenario

Edge = tuple[int, int]


def build_graph(name: str, spec, n: int, seed: int) -> EdgeSet:
    """The undirected edge set ``{(i, j): i < j}`` of a named graph, as arrays
    (:class:`~fwat_des.model.edges.EdgeSet`).

    A random generator without its own ``seed`` draws from the scenario's stream keyed
    ``("graph", crc32(name))``.
    """
    if getattr(spec, "edges", None) is not None:  # an explicit edge list, else a generator
        return EdgeSet.of(((min(i, j), max(i, j)) for i, j in spec.edges), n)
    key = (name, spec.model_dump_json(), n, seed)
    edges = _GENERATED.get(key)
    if edges is None:
        if len(_GENERATED) >= 64:
            _GENERATED.clear()
        with paused_collector():  # (millions of pairs and tuples, no cyclic garbage)
            edges = _GENERATED[key] = EdgeSet.of(_generate(name, spec, n, seed), n)
    return edges


#: generated graphs, remembered: a scenario's graphs are built by its checks and again by each
#: run (a 10 000-agent random regular graph takes networkx ~0.3 s)
_GENERATED: dict[tuple[str, str, int, int], EdgeSet] = {}


def _generate(name: str, spec, n: int, seed: int) -> frozenset[Edge]:
    gen = spec.generator
    if gen == "cycle":
        return frozenset(_path_edges(n)) | ({(0, n - 1)} if n > 2 else set())
    if gen == "path":
        return frozenset(_path_edges(n))
    if gen == "complete":
        return frozenset(itertools.combinations(range(n), 2))
    if gen == "star":
        return frozenset((0, j) for j in range(1, n))
    own = spec.seed
    if own is None:
        own = int(stream(seed, "graph", name_id(name)).integers(0, 2**31 - 1))
    if gen == "erdos_renyi":
        return gnp_edges(n, spec.p, own)
    if gen == "random_regular":
        return regular_edges(spec.d, n, _Deadline(own, name, spec.d, n))
    import networkx as nx  # here only: a run on explicit or closed-form graphs never loads it

    if gen == "random_geometric":
        g = nx.random_geometric_graph(n, spec.radius, seed=own)
    else:  # pragma: no cover - the schema admits no other
        raise ValueError(gen)
    return frozenset((min(i, j), max(i, j)) for i, j in g.edges() if i != j)


#: seconds a random regular graph may take to draw, beyond 10 µs an edge (networkx's own
#: rate): its generator restarts until a pairing works, which for d near n takes hours
REGULAR_TIME_LIMIT_S = 60.0


class _Deadline(random.Random):
    """``random.Random(seed)`` (networkx draws from it exactly as from the int seed) that
    raises :class:`ScenarioError` once the draw has taken too long: :func:`regular_edges`
    calls ``shuffle`` once per pairing pass and per restart."""

    def __init__(self, seed: int, name: str, d: int, n: int):
        super().__init__(seed)
        self.where = (name, d, n)
        self.deadline = time.monotonic() + REGULAR_TIME_LIMIT_S + 1e-5 * n * d / 2

    def shuffle(self, x) -> None:
        if time.monotonic() > self.deadline:
            name, d, n = self.where
            message = (
                f"no {d}-regular graph on n = {n} agents drawn in {REGULAR_TIME_LIMIT_S:g} s "
                "(networkx's generator restarts ever more often as d nears n); use a smaller d"
            )
            raise ScenarioError([(f"topology.graphs.{path_key(name)}.d", message)])
        super().shuffle(x)


def regular_edges(d: int, n: int, rng: random.Random) -> frozenset[Edge]:
    """The edges of ``networkx.random_regular_graph(d, n, seed=rng)``: networkx's pairing
    algorithm (Steger and Wormald's, as networkx writes it) with the same draws — one
    ``rng.shuffle`` of the stubs per pass, the passes and restarts in the same order — so the
    same edge set, without the Graph networkx builds from it (at n = 10⁵, d = 6: three
    quarters of networkx's time and a few hundred MB; tests/test_spectra.py compares them).
    ``n·d`` even and ``0 ≤ d < n`` (the scenario's checks)."""

    def suitable(edges: set[Edge], potential: dict[int, int]) -> bool:
        """Whether a pair of the stubs left could still be joined (else: restart), searched
        as networkx searches: its swap of ``s1, s2`` changes ``s1`` for the rest of the
        inner loop, which decides when the search stops."""
        if not potential:
            return True
        for s1 in potential:
            for s2 in potential:
                if s1 == s2:
                    break
                if s1 > s2:
                    s1, s2 = s2, s1  # noqa: PLW2901 (networkx's own, kept: see above)
                if (s1, s2) not in edges:
                    return True
        return False

    def attempt() -> set[Edge] | None:
        edges: set[Edge] = set()
        stubs = list(range(n)) * d
        while stubs:
            potential: dict[int, int] = {}  # stub → pairings it failed, first failure first
            rng.shuffle(stubs)
            pairs = iter(stubs)
            for a, b in zip(pairs, pairs, strict=False):
                edge = (a, b) if a < b else (b, a)
                if a != b and edge not in edges:
                    edges.add(edge)
                else:  # (the smaller first, as networkx counts them)
                    potential[edge[0]] = potential.get(edge[0], 0) + 1
                    potential[edge[1]] = potential.get(edge[1], 0) + 1
            if not suitable(edges, potential):
                return None
            stubs = [node for node, count in potential.items() for _ in range(count)]
        return edges

    if d == 0:
        return frozenset()
    edges = attempt()
    while edges is None:
        edges = attempt()
    return frozenset(edges)


def _path_edges(n: int):
    return zip(range(n - 1), range(1, n), strict=True)


def gnp_edges(n: int, p: float, seed: int) -> frozenset[Edge]:
    """The edges of ``networkx.gnp_random_graph(n, p, seed=seed)``, drawn in numpy.

    networkx draws ``random.Random(seed).random()`` for every pair ``(i, j)``, i < j, in
    lexicographic order, and keeps the pair when the draw is < p: n(n − 1)/2 draws in Python
    (10 minutes at n = 10⁵). ``numpy.random.RandomState([seed])`` is the same Mersenne Twister
    seeded the same way (``init_by_array`` of the seed's 32-bit words) and ``random_sample``
    makes its doubles as ``random()`` does, so the same draws come out a row at a time, ~20
    times faster, and give the same graph (tests/test_spectra.py compares them).
    """
    if p <= 0:
        return frozenset()
    if p >= 1:
        return frozenset(itertools.combinations(range(n), 2))
    draws = np.random.RandomState([seed])  # a private stream, as networkx's own
    edges: list[Edge] = []
    for i in range(n - 1):
        kept = np.flatnonzero(draws.random_sample(n - 1 - i) < p)
        if len(kept):
            edges.extend(zip(itertools.repeat(i), (kept + (i + 1)).tolist(), strict=False))
    return frozenset(edges)


@dataclass(frozen=True)
class Segment:
    """A half-open interval ``[start_ns, stop_ns)`` with one graph in force."""

    start_ns: int
    stop_ns: int
    graph: str | None  # the scheduled graph's name
    empty: bool  # inside an empty interval: no edges whatever the schedule


class Topology:
    """The piecewise-constant topology over ``[t0, end]``.

    ``neighbours(t_ns)`` is the list of sorted neighbour lists in force at ``t_ns`` (a switch
    takes effect at its instant). ``segments`` lists every interval; ``changes`` the instants
    where the edge set or the schedule changes.
    """

    def __init__(self, scenario: Scenario):
        sc = scenario
        n = sc.agents.n
        self.n = n
        t0, end = to_ns(sc.time.t0), to_ns(sc.time.end_time)
        self.graphs: dict[str, EdgeSet] = {
            name: build_graph(name, spec, n, sc.seed) for name, spec in sc.topology.graphs.items()
        }
        steps = _schedule_steps(sc, t0, end)
        self.used_graphs: list[str] = list(dict.fromkeys(name for _, name in steps))
        empties = sorted((to_ns(a), to_ns(b)) for a, b in sc.topology.empty_intervals)
        instants = {t for t, _ in steps} | {t for iv in empties for t in iv}
        cuts = sorted(t for t in instants if t0 <= t <= end) + [max(end, t0) + 1]
        step_times = [t for t, _ in steps]
        in_empty = _union(empties)
        empty_starts = [s for s, _ in in_empty]
        segs: list[Segment] = []
        for a, b in zip(cuts[:-1], cuts[1:], strict=True):
            name = steps[bisect.bisect_right(step_times, a) - 1][1]
            k = bisect.bisect_right(empty_starts, a) - 1  # the last union interval from ≤ a
            empty = k >= 0 and a < in_empty[k][1]
            if segs and segs[-1].graph == name and segs[-1].empty == empty:
                segs[-1] = Segment(segs[-1].start_ns, b, name, empty)
            else:
                segs.append(Segment(a, b, name, empty))
        self.segments = segs
        self.starts = [s.start_ns for s in segs]
        self._adj = {name: _adjacency(edges, n) for name, edges in self.graphs.items()}
        self.empty_intervals_ns = empties
        self._last: tuple[int, int, list[list[int]]] = (0, 0, [])  # (an empty span)

    @cached_property
    def _no_edges(self) -> NeighbourLists:
        """Every agent's empty neighbour list (an empty interval's), made when first asked
        for (64 bytes an agent)."""
        return NeighbourLists(np.zeros(0, dtype=np.int64), self.n)

    def segment_index(self, t_ns: int) -> int:
        return max(bisect.bisect_right(self.starts, t_ns) - 1, 0)

    def links_of_segment(self, k: int) -> NeighbourLists:
        """Segment k's graph as its neighbour lists' arrays (:class:`NeighbourLists`: the
        lists themselves are made only if read)."""
        seg = self.segments[k]
        return self._no_edges if seg.empty or seg.graph is None else self._adj[seg.graph]

    def links(self, t_ns: int) -> NeighbourLists:
        """:meth:`links_of_segment` of the segment in force at ``t_ns``."""
        return self.links_of_segment(self.segment_index(t_ns))

    def neighbours_of_segment(self, k: int) -> list[list[int]]:
        return self.links_of_segment(k).rows

    def neighbours(self, t_ns: int) -> list[list[int]]:
        # every agent asks at every sample: remember the segment of the last answer
        lo, hi, adj = self._last
        if lo <= t_ns < hi:
            return adj
        k = self.segment_index(t_ns)
        seg = self.segments[k]
        adj = self.neighbours_of_segment(k)
        if seg.start_ns <= t_ns < seg.stop_ns:
            self._last = (seg.start_ns, seg.stop_ns, adj)
        return adj

    def edges_of_segment(self, k: int) -> EdgeSet:
        seg = self.segments[k]
        return self._none if seg.empty or seg.graph is None else self.graphs[seg.graph]

    @cached_property
    def _none(self) -> EdgeSet:
        """No edge among the agents (an empty interval's edge set)."""
        return EdgeSet(np.zeros(0, dtype=np.int64), self.n)

    def edges_at(self, t_ns: int) -> EdgeSet:
        return self.edges_of_segment(self.segment_index(t_ns))

    @cached_property
    def spectra(self) -> dict[str, Spectrum]:
        """λ2, λmax and connectedness of every graph, scheduled or not (``check``'s report)."""
        return {name: spectrum(edges, self.n) for name, edges in self.graphs.items()}

    def lambda2(self, name: str) -> Eigenvalue:
        """λ2 of graph ``name`` (computed once per distinct edge set)."""
        return lambda2(self.graphs[name], self.n)

    def connected(self, name: str) -> bool:
        return self.n <= 1 or is_connected(self.graphs[name], self.n)

    def lambda2_min(self) -> float:
        """λ̄2: the smallest λ2 over the schedule's non-empty graphs (0 if none); where a λ2
        could not be computed to tolerance, its lower bound (:mod:`fwat_des.model.spectra`)."""
        vals = [self.lambda2(g).value for g in self.used_graphs if self.graphs[g]]
        return min(vals) if vals else 0.0

    def lambda2_min_converged(self) -> bool:
        """Whether every λ2 behind :meth:`lambda2_min` was computed to tolerance."""
        return all(self.lambda2(g).converged for g in self.used_graphs if self.graphs[g])

    def max_degree(self) -> int:
        """The largest number of neighbours any agent has in any of the schedule's graphs."""
        return max(
            (int(self._adj[g].degrees().max(initial=0)) for g in self.used_graphs), default=0
        )

    def lambda_max(self) -> float:
        """The largest λmax over the schedule's graphs."""
        vals = [lambda_max(self.graphs[g], self.n).value for g in self.used_graphs]
        return max(vals) if vals else 0.0

    def events(self) -> list[tuple[float, str, str]]:
        """The topology's events as ``(t, kind, detail)``: the graph in force at t0
        (``start``), the switches and empty-interval starts in ``[t0, end)`` and the
        empty-interval ends in ``[t0, end]``. (A switch at ``end`` changes nothing: no input
        computed at ``end`` acts within the run.)"""
        first = self.segments[0]
        out: list[tuple[int, int, str, str]] = [(first.start_ns, -1, "start", str(first.graph))]
        t0, stop = first.start_ns, self.segments[-1].stop_ns  # stop: end + 1 ns
        end = stop - 1
        prev = first
        for seg in self.segments[1:]:
            if seg.graph != prev.graph and seg.start_ns < end:
                out.append((seg.start_ns, 1, "switch", f"{prev.graph} -> {seg.graph}"))
            prev = seg
        for a, b in self.empty_intervals_ns:
            if t0 <= a < end:
                out.append((a, 0, "empty_start", f"[{to_s(a):g}, {to_s(b):g})"))
            if t0 <= b < stop:
                out.append((b, 2, "empty_end", f"[{to_s(a):g}, {to_s(b):g})"))
        out.sort()
        return [(to_s(t), kind, detail) for t, _, kind, detail in out]


def _union(intervals: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """Sorted half-open intervals merged into disjoint ones covering the same instants (an
    instant's emptiness is then one bisection, not a scan of every interval)."""
    out: list[tuple[int, int]] = []
    for s, e in intervals:
        if out and s <= out[-1][1]:
            out[-1] = (out[-1][0], max(out[-1][1], e))
        else:
            out.append((s, e))
    return out


class NeighbourLists(Sequence):
    """A graph's sorted neighbour lists (agent i's is ``self[i]``, a list of ints), cut from
    the sorted keys ``i·n + j`` of both directions when first read, and the links and degrees
    as arrays (:meth:`pairs`, :meth:`degrees`: the vector engines read only these, so at 10⁵
    agents the lists, 136 bytes an agent, are never made for them)."""

    __slots__ = ("_keys", "_n", "_rows")

    def __init__(self, keys: np.ndarray, n: int):
        self._keys, self._n = keys, n
        self._rows: list[list[int]] | None = None

    @property
    def rows(self) -> list[list[int]]:
        """The lists (their entries one int object per agent, not one per link: 170 bytes an
        agent at d = 6)."""
        if self._rows is None:
            n, keys = self._n, self._keys
            cuts = np.searchsorted(keys, np.arange(n + 1, dtype=np.int64) * n).tolist()
            dst = list(map(list(range(n)).__getitem__, pair_arrays(keys, n)[1].tolist()))
            self._rows = [dst[a:b] for a, b in zip(cuts[:-1], cuts[1:], strict=True)]
        return self._rows

    def __getitem__(self, i):
        return self.rows[i]

    def __len__(self) -> int:
        return self._n

    def __iter__(self):
        return iter(self.rows)

    def __eq__(self, other) -> bool:
        if isinstance(other, NeighbourLists):
            other = other.rows
        return isinstance(other, list) and self.rows == other

    # unhashable, as a list
    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return repr(self.rows)

    def pairs(self) -> tuple[np.ndarray, np.ndarray]:
        """Every (agent, neighbour) in the lists' order, as the arrays of both."""
        return pair_arrays(self._keys, self._n)

    def degrees(self) -> np.ndarray:
        """Every agent's number of neighbours (int64)."""
        n = self._n
        return np.diff(np.searchsorted(self._keys, np.arange(n + 1, dtype=np.int64) * n))


def _adjacency(edges: Set[Edge], n: int) -> NeighbourLists:
    """The sorted neighbour lists of ``edges``."""
    return NeighbourLists(directed_keys(edges, n), n)


def _schedule_steps(sc: Scenario, t0: int, end: int) -> list[tuple[int, str]]:
    """The schedule as ``[(start_ns, graph)]`` from t0, covering ``[t0, end]``."""
    topo = sc.topology
    if topo.schedule is not None:
        return [(to_ns(t), name) for t, name in topo.schedule]
    assert topo.cycle is not None
    period = to_ns(topo.cycle.period)
    order = topo.cycle.order
    steps = []
    k = 0
    while t0 + k * period <= end:
        steps.append((t0 + k * period, order[k % len(order)]))
        k += 1
    return steps
