"""Spectra of graph Laplacians (fwat_des.model.spectra): exact values of the graphs that have them,
agreement with dense eigvalsh, bounded effort and a stated fallback, one computation per
distinct graph, only where used.

Tolerances. Dense ``eigvalsh`` is backward stable: each eigenvalue is within p(n)·eps·‖L‖₂
of the exact one, p(n) ≤ n in practice and ‖L‖₂ ≤ 2Δ (Δ the largest degree), so
``dense_abs(n, Δ) = n·eps·2Δ``. The closed forms (sin² forms, no cancellation) are exact to
a few ulp: rel 1e-13. The sparse methods stop when the residual is within RTOL of the
eigenvalue, so the value is within RTOL·λ of an eigenvalue: rel 2·RTOL (the factor covers the
dense reference's own rounding, ≤ 1e-10 relative to λ ≥ 1e-2 here).
"""

from __future__ import annotations

import itertools
import math
import random
import time
import warnings

import networkx as nx
import numpy as np
import pytest

from fwat_des.model import spectra
from fwat_des.model.graphs import gnp_edges
from fwat_des.model.spectra import RTOL, laplacian
from fwat_des.scenario import ScenarioError, ScenarioWarning, load_scenario

pytestmark = pytest.mark.filterwarnings("ignore:protocol.eta")

EPS = float(np.finfo(float).eps)
CLOSED_REL = 1e-13


def dense_abs(n: int, max_degree: int) -> float:
    return n * EPS * 2 * max_degree


def edges_of(g: nx.Graph) -> frozenset[tuple[int, int]]:
    """The edge set on agents 0..n-1: integer nodes keep their labels (networkx 3.2
    inserts a random regular graph's nodes in edge order, so relabelling by insertion order
    would permute them); others (a grid's (i, j)) are numbered in sorted order."""
    if not all(isinstance(v, int) for v in g):
        g = nx.convert_node_labels_to_integers(g, ordering="sorted")
    return frozenset((min(a, b), max(a, b)) for a, b in g.edges())


def cycle(n):
    return frozenset((i, i + 1) for i in range(n - 1)) | {(0, n - 1)}


def path(n):
    return frozenset((i, i + 1) for i in range(n - 1))


def complete(n):
    return frozenset(itertools.combinations(range(n), 2))


def star(n):
    return frozenset((0, j) for j in range(1, n))


def hypercube(k):
    """Q_k: agents are k-bit words, joined when they differ in one bit."""
    n = 2**k
    return frozenset((v, v | 1 << b) for v in range(n) for b in range(k) if not v & 1 << b), n


# exact spectra, derived by hand: the cycle's eigenvalues are 2 − 2cos(2πk/n), the path's
# 2 − 2cos(πk/n) (k = 0..n−1), the complete graph's 0 and n, the star's 0, 1 and n, the
# hypercube Q_k's 2j (j = 0..k, multiplicity C(k, j))
def exact_cycle(n):
    return 2 - 2 * math.cos(2 * math.pi / n), 2 - 2 * math.cos(2 * math.pi * (n // 2) / n)


def exact_path(n):
    return 2 - 2 * math.cos(math.pi / n), 2 - 2 * math.cos(math.pi * (n - 1) / n)


def approx_exact(value, exact, n, max_degree):
    """Dense results within dense_abs; closed forms within CLOSED_REL (the reference
    2 − 2cos(·) itself loses up to 4·eps absolutely to cancellation)."""
    if n <= spectra.DENSE_MAX_N:
        return value == pytest.approx(exact, rel=0, abs=dense_abs(n, max_degree))
    return value == pytest.approx(exact, rel=CLOSED_REL, abs=4 * EPS)


@pytest.mark.parametrize("n", [5, 6, 301, 1000, 20_000, 100_000, 100_001])
def test_cycles_and_paths_have_their_exact_spectra(n):
    for edges, (l2, lmax) in ((cycle(n), exact_cycle(n)), (path(n), exact_path(n))):
        assert approx_exact(spectra.lambda2(edges, n).value, l2, n, 2)
        assert approx_exact(spectra.lambda_max(edges, n).value, lmax, n, 2)


@pytest.mark.parametrize("n", [4, 7, 500, 1001, 1500])
def test_complete_graphs_and_stars_have_their_exact_spectra(n):
    for edges, l2, lmax in ((complete(n), n, n), (star(n), 1.0, n)):
        assert approx_exact(spectra.lambda2(edges, n).value, l2, n, n - 1)
        assert approx_exact(spectra.lambda_max(edges, n).value, lmax, n, n - 1)


@pytest.mark.parametrize("k", [3, 8, 14])
def test_hypercubes_have_their_exact_spectra(k):
    """Q_14 (16 384 agents) has no closed form here: Lanczos finds λ2 = 2 (multiplicity 14)
    and λmax = 2k."""
    edges, n = hypercube(k)
    tol = dict(rel=2 * RTOL, abs=dense_abs(n, k))
    assert spectra.lambda2(edges, n).value == pytest.approx(2.0, **tol)
    assert spectra.lambda_max(edges, n).value == pytest.approx(2.0 * k, **tol)


@pytest.mark.parametrize("n", [3, 4, 5, 10, 31, 64])
@pytest.mark.parametrize("family", ["cycle", "path", "complete", "star"])
def test_closed_forms_agree_with_dense_eigvalsh(family, n):
    edges = {"cycle": cycle, "path": path, "complete": complete, "star": star}[family](n)
    ev = np.linalg.eigvalsh(laplacian(edges, n))
    l2, lmax = spectra.closed_form(family, n)
    tol = dense_abs(n, n - 1)
    assert l2 == pytest.approx(ev[1], rel=0, abs=tol)
    assert lmax == pytest.approx(ev[-1], rel=0, abs=tol)
    detected = spectra.lambda2(edges, n, method="closed form")  # (K3 is also C3)
    assert detected.value == pytest.approx(ev[1], rel=0, abs=tol)


def _random_graphs():
    yield "regular", edges_of(nx.random_regular_graph(4, 300, seed=2)), 300
    yield "erdos_renyi", edges_of(nx.gnp_random_graph(120, 0.08, seed=5)), 120
    yield "geometric", edges_of(nx.random_geometric_graph(400, 0.12, seed=3)), 400
    yield "grid", edges_of(nx.grid_2d_graph(15, 20)), 300
    yield "lollipop", edges_of(nx.lollipop_graph(30, 60)), 90


@pytest.mark.parametrize("method", ["shift-invert", "lanczos"])
@pytest.mark.parametrize(("name", "edges", "n"), list(_random_graphs()), ids=lambda v: str(v)[:12])
def test_sparse_methods_agree_with_dense_eigvalsh(method, name, edges, n):
    if not spectra.is_connected(edges, n):
        pytest.skip("disconnected: λ2 = 0 by definition")
    ev = np.linalg.eigvalsh(laplacian(edges, n))
    max_degree = max(np.bincount(np.array(sorted(edges)).reshape(-1)))
    tol = dict(rel=2 * RTOL, abs=dense_abs(n, max_degree))
    got2 = spectra.lambda2(edges, n, method=method)
    gotmax = spectra.lambda_max(edges, n, method=method)
    assert got2.converged and got2.method == method
    assert got2.value == pytest.approx(ev[1], **tol)
    assert gotmax.value == pytest.approx(ev[-1], **tol)


def test_each_large_graph_takes_the_method_made_for_it():
    n = 40 * 30
    grid = edges_of(nx.grid_2d_graph(40, 30))
    regular = edges_of(nx.random_regular_graph(6, 4000, seed=1))
    assert spectra.lambda2(cycle(5000), 5000).method == "closed form (cycle)"
    assert spectra.lambda2(grid, n).method == "shift-invert"  # small gap, thin envelope
    assert spectra.lambda2(regular, 4000).method == "lanczos"  # large gap, fills in


def _slow_graph():
    """A 40 × 30 grid, and its exact λ2 and λmax: the grid P_a × P_b has the eigenvalues of
    P_a plus those of P_b."""
    a, b = 40, 30
    pa = [2 - 2 * math.cos(math.pi * k / a) for k in range(a)]
    pb = [2 - 2 * math.cos(math.pi * k / b) for k in range(b)]
    ev = sorted(x + y for x in pa for y in pb)
    return edges_of(nx.grid_2d_graph(a, b)), a * b, ev[1], ev[-1]


def test_without_the_effort_to_converge_the_result_is_rigorous_bounds(monkeypatch):
    """No factorisation allowed and five operator calls: neither λ2 nor λmax converges; the
    result says so, and its bounds hold the exact values (λ2 shown as the lower bound,
    λmax as the upper)."""
    edges, n, l2, lmax = _slow_graph()
    monkeypatch.setattr(spectra, "FACTOR_MAX_ENTRIES", 0)
    monkeypatch.setattr(spectra, "MAX_OPERATOR_CALLS", 5)
    gotmax = spectra._lambda_max(edges, n, None)  # (uncached: no later test sees these)
    got2 = spectra._lambda2(edges, n, None)
    assert not got2.converged and got2.method == "bounds"
    assert got2.low <= l2 <= got2.high and got2.value == got2.low > 0
    assert not gotmax.converged
    assert gotmax.low <= lmax <= gotmax.high and gotmax.value == gotmax.high


def test_the_time_limit_stops_the_iterations(monkeypatch):
    edges, n, l2, _ = _slow_graph()
    monkeypatch.setattr(spectra, "FACTOR_MAX_ENTRIES", 0)
    monkeypatch.setattr(spectra, "TIME_LIMIT_S", 0.0)
    t = time.monotonic()
    got = spectra._lambda2(edges, n, None)
    assert not got.converged and got.low <= l2 <= got.high
    assert time.monotonic() - t < 30  # bounds only: two breadth-first passes' worth


def _grid_scenario(**extra):
    edges, n, _, _ = _slow_graph()
    return {
        "time": {"t0": 0.0, "tf": 0.02},
        "agents": {"n": n, "x0": {"uniform": [0.0, 1.0]}},
        "protocol": {"law": "fwat", "eta": 3.0},
        "sampling": {"period": 0.01},
        "topology": {
            "graphs": {"grid": {"edges": [list(e) for e in sorted(edges)]}, **extra},
            "schedule": [[0.0, "grid"]],
        },
    }


def test_an_unconverged_lambda2_is_a_warning_bounds_in_check_and_no_metric(monkeypatch):
    from fwat_des import simulate
    from fwat_des.scenario.diagnostics import diagnostics

    monkeypatch.setattr(spectra, "FACTOR_MAX_ENTRIES", 0)
    monkeypatch.setattr(spectra, "MAX_OPERATOR_CALLS", 5)
    spectra._lambda2_cached.cache_clear()
    spectra._lambda_max_cached.cache_clear()
    with pytest.warns(ScenarioWarning, match=r"topology\.graphs\.grid: λ2 could not be computed"):
        sc = load_scenario(_grid_scenario())
    d = diagnostics(sc)["graphs"]["grid"]
    low, high = d["lambda2_bounds"]
    assert d["lambda2"] == low < high
    metrics = simulate(sc).metrics
    assert metrics["lambda2_min"] is None and metrics["eta_bound"] is None
    spectra._lambda2_cached.cache_clear()
    spectra._lambda_max_cached.cache_clear()


def test_spectra_are_computed_once_per_graph_and_only_where_used():
    """Loading needs λ2 of the scheduled graph only (not the unused one, not λmax); a second
    load of an equal graph is a cache hit."""
    spectra._lambda2_cached.cache_clear()
    spectra._lambda_max_cached.cache_clear()
    sc = _grid_scenario(unused={"generator": "random_regular", "d": 4})
    load_scenario(sc)
    l2, lmax = spectra._lambda2_cached.cache_info(), spectra._lambda_max_cached.cache_info()
    assert (l2.misses, l2.currsize, lmax.misses) == (1, 1, 0)
    load_scenario(sc)
    assert spectra._lambda2_cached.cache_info().misses == 1
    assert spectra._lambda2_cached.cache_info().hits >= 1


def test_erdos_renyi_graphs_are_networkx_s_own():
    for n, p, seed in [(50, 0.3, 0), (200, 0.05, 7), (1000, 0.01, 2**31 - 2), (7, 0.99, 3)]:
        want = edges_of(nx.gnp_random_graph(n, p, seed=seed))
        assert gnp_edges(n, p, seed) == want


def test_random_regular_graphs_are_networkx_s_own_and_a_hopeless_one_is_refused(monkeypatch):
    from fwat_des.model import graphs

    spec = type("Spec", (), {"generator": "random_regular", "d": 4, "seed": 3})()
    assert graphs._generate("g", spec, 40, 0) == edges_of(nx.random_regular_graph(4, 40, seed=3))
    # fwat_des pairs the stubs itself, with networkx's algorithm and draws: every case here,
    # among them ones that need several pairing passes and restarts (d near n), is the same
    # edge set as networkx's
    for n, d, seed in [
        (2, 1, 0),
        (6, 5, 1),
        (10, 7, 2),
        (12, 9, 5),
        (20, 15, 3),
        (21, 4, 7),
        (300, 3, 11),
        (10_000, 6, 2**31 - 2),
    ]:
        want = edges_of(nx.random_regular_graph(d, n, seed=seed))
        assert graphs.regular_edges(d, n, random.Random(seed)) == want, (n, d, seed)
    for seed in range(25):  # many restarts each
        for n, d in ((8, 5), (9, 6), (14, 11)):
            want = edges_of(nx.random_regular_graph(d, n, seed=seed))
            assert graphs.regular_edges(d, n, random.Random(seed)) == want, (n, d, seed)
    assert graphs.regular_edges(0, 5, random.Random(0)) == frozenset()
    monkeypatch.setattr(graphs, "REGULAR_TIME_LIMIT_S", 1.0)
    hopeless = type("Spec", (), {"generator": "random_regular", "d": 190, "seed": 1})()
    t = time.monotonic()
    with pytest.raises(ScenarioError) as info:
        graphs._generate("g", hopeless, 200, 0)
    assert time.monotonic() - t < 30
    ((where, message),) = info.value.errors
    assert where == "topology.graphs.g.d" and "use a smaller d" in message


def test_the_deterministic_generators_give_networkx_s_graphs():
    """They build their edge sets directly: the same as networkx's."""
    from fwat_des.model import graphs

    for n in (1, 2, 3, 10):
        for gen, make in (
            ("cycle", lambda n: nx.cycle_graph(n) if n > 2 else nx.path_graph(n)),
            ("path", nx.path_graph),
            ("complete", nx.complete_graph),
            ("star", lambda n: nx.star_graph(n - 1)),
        ):
            spec = type("Spec", (), {"generator": gen, "seed": None})()
            want = frozenset((min(a, b), max(a, b)) for a, b in make(n).edges() if a != b)
            assert graphs._generate(f"{gen}{n}", spec, n, 0) == want


def test_a_cycle_of_100000_agents_loads_in_bounded_time():
    """It used to run ARPACK for over ten minutes (λ2 ≈ 3.9e-9); the closed form is instant.
    The bound leaves a slow CI machine ~25× the ~2 s measured on a busy 2-core machine."""
    sc = {
        "time": {"t0": 0.0, "tf": 1.0},
        "agents": {"n": 100_000, "x0": {"uniform": [0.0, 1.0]}},
        "protocol": {"law": "fwat", "eta": 1e20},
        "sampling": {"period": 0.01},
        "topology": {"graphs": {"c": {"generator": "cycle"}}, "schedule": [[0.0, "c"]]},
    }
    t = time.monotonic()
    with warnings.catch_warnings():
        warnings.simplefilter("error", ScenarioWarning)  # η above the bound: no warning
        load_scenario(sc)
    assert time.monotonic() - t < 60


def _graphs_with_isolated_agents(count: int, seed: int):
    """Random edge sets on 1–40 agents, some of them isolated, some empty, some complete."""
    rng = random.Random(seed)
    for _ in range(count):
        n = rng.randint(1, 40)
        pairs = list(itertools.combinations(range(n), 2))
        yield n, frozenset(rng.sample(pairs, rng.randint(0, len(pairs))))


def test_the_matrices_are_those_scipy_builds_from_the_edges():
    """The adjacency and Laplacian are built from the sorted keys i·n + j: the same canonical
    CSR (row pointers, sorted columns, values; an isolated agent's zero diagonal not stored)
    as scipy's COO → CSR of both directions and its D − A, so every product sums the same
    terms in the same order."""
    import scipy.sparse as sp

    for n, edges in _graphs_with_isolated_agents(200, 5):
        e = np.array(sorted(edges), dtype=np.int64).reshape(-1, 2)
        i, j = np.concatenate([e[:, 0], e[:, 1]]), np.concatenate([e[:, 1], e[:, 0]])
        adj = sp.csr_matrix((np.ones(len(i)), (i, j)), shape=(n, n))
        lap = (sp.diags(np.asarray(adj.sum(axis=1)).ravel()) - adj).tocsr()
        g = spectra.LaplacianGraph(edges, n)
        for got, want in ((g.adjacency, adj), (g.laplacian, lap)):
            assert got.has_sorted_indices and got.shape == want.shape
            for part in ("indptr", "indices", "data"):
                assert np.array_equal(getattr(got, part), getattr(want, part)), (n, part)


def test_an_edge_set_behaves_as_the_frozenset_of_its_tuples():
    """A topology's graphs are EdgeSets (sorted keys, not tuples): against the frozenset of
    the same tuples, on random graphs with isolated agents, empty and complete ones —
    size, membership (including pairs the wrong way round, out of range, not pairs),
    iteration in sorted order, equality both ways, set operations, the difference on the
    keys, hashing (equal sets alike whatever their n), pickling, and the directed keys
    the spectra and engines take from them."""
    import pickle

    from fwat_des.model.edges import EdgeSet, directed_keys

    previous = None
    for n, edges in _graphs_with_isolated_agents(200, 7):
        es = EdgeSet.of(edges, n)
        assert len(es) == len(edges) and list(es) == sorted(edges)
        assert es == edges and edges == es and not (es != edges)
        probes = [*itertools.islice(edges, 5), (0, n), (-1, n + 2), (1, 0), (0, 0), "ab", (0,)]
        probes += [(a, b) for a in range(min(n, 6)) for b in range(min(n, 6))]
        for pair in probes:
            assert (pair in es) == (pair in edges), pair
        other = frozenset(itertools.islice(edges, len(edges) // 2))
        assert es & other == edges & other and es | other == edges | other
        assert es - other == edges - other and es <= edges and (es < edges) is False
        half = EdgeSet.of(other, n)
        diff = es - half
        assert isinstance(diff, EdgeSet) and diff == edges - other
        assert hash(EdgeSet.of(edges, n + 3)) == hash(es) and EdgeSet.of(edges, n + 3) == es
        back = pickle.loads(pickle.dumps(es))
        assert back == es and back.n == es.n and hash(back) == hash(es)
        # (both directions of every tuple, sorted: worked out here, not through an EdgeSet)
        want = sorted(k for a, b in edges for k in (a * n + b, b * n + a))
        assert directed_keys(es, n).tolist() == want
        if previous is not None and previous[0] == n and previous[1] != edges:
            assert EdgeSet.of(previous[1], n) != es
        previous = (n, edges)
    assert EdgeSet.of([], 5) == frozenset() and not EdgeSet.of([], 5)


def test_neighbour_lists_and_link_numbering_come_from_the_same_keys():
    """Topology's neighbour lists (sorted, by agent) and the cohort engines' numbering of the
    directed links (sorted pairs, unique over the used graphs) against plain loops."""
    from fwat_des.engine.cohorts.banks import directed_pairs, neighbour_pairs
    from fwat_des.model.graphs import _adjacency

    for n, edges in _graphs_with_isolated_agents(200, 6):
        want: list[list[int]] = [[] for _ in range(n)]
        for a, b in edges:
            want[a].append(b)
            want[b].append(a)
        adj = _adjacency(edges, n)
        assert adj._rows is None  # (made when first read)
        assert adj.degrees().tolist() == [len(row) for row in want] and len(adj) == n
        src, dst = adj.pairs()
        assert adj._rows is None  # (not made for the arrays)
        assert adj == [sorted(row) for row in want]
        assert list(adj) == [adj[i] for i in range(n)] == [sorted(row) for row in want]
        assert adj[1:3] == [sorted(row) for row in want[1:3]]
        plain = neighbour_pairs([list(row) for row in adj])  # the lists' own arrays, as of
        assert np.array_equal(src, plain[0]) and np.array_equal(dst, plain[1])  # plain lists
    graphs = {"a": frozenset({(0, 1), (1, 2)}), "b": frozenset({(0, 1), (2, 3)}), "c": frozenset()}
    topo = type("Topo", (), {"n": 4, "graphs": graphs, "used_graphs": ["a", "c", "b"]})()
    got = directed_pairs(topo).tolist()
    want_pairs = {p for g in graphs.values() for a, b in g for p in ((a, b), (b, a))}
    assert got == [list(p) for p in sorted(want_pairs)]


def test_the_vector_engine_never_makes_the_neighbour_lists(monkeypatch):
    """A synchronous vector run and a windowed one read a topology's neighbour lists only as
    arrays (at 10⁵ agents the lists are 136 bytes an agent); the agents engine reads the
    lists."""
    from conftest import make_scenario

    import fwat_des as fd
    from fwat_des.engine import simulation

    kept = []
    original = simulation.build_result

    def spy(sim, wall):
        kept.append(sim.topology)
        return original(sim, wall)

    monkeypatch.setattr(simulation, "build_result", spy)
    graphs = {"g": {"generator": "random_regular", "d": 4, "seed": 3}}
    for sampling, engine in (({}, "vector"), ({"offsets": "random"}, "vector"), ({}, "agents")):
        sc = make_scenario(
            agents={"n": 30, "x0": {"uniform": [0, 1]}},
            topology={"graphs": graphs, "schedule": [[0.0, "g"]]},
            sampling={"period": 1e-3, **sampling},
            time={"tf": 0.05},
        )
        fd.simulate(sc, engine=engine)
        made = [adj._rows is not None for adj in kept[-1]._adj.values()]
        assert made == [engine == "agents"], (sampling, engine)
