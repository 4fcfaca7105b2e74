"""Sizes that would exhaust memory or time are estimated before they are spent and refused
as ``path: message`` naming the key to change: graphs, the states and messages tables, the
input file; check never builds a dense Laplacian.

The machine's memory is fixed here (``memory``): refusals must not depend on the machine.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from conftest import scenario_dict

from fwat_des.cli import main
from fwat_des.scenario import ScenarioError, load_scenario, sizes
from fwat_des.scenario.tomlfile import MAX_FILE_BYTES
from fwat_des.studies.study import load_study

pytestmark = pytest.mark.filterwarnings("ignore:protocol.eta")


@pytest.fixture
def memory(monkeypatch):
    """Pretend the machine has ``memory(bytes)`` of memory (16 GiB unless told)."""

    def set_memory(b: int = 16 * 2**30) -> int:
        monkeypatch.setattr(sizes, "memory_bytes", lambda: b)
        return b

    set_memory()
    return set_memory


def one_graph(spec, n, **overrides):
    return scenario_dict(
        {"agents.n": n, **overrides},
        topology={"graphs": {"g": spec}, "schedule": [[0.0, "g"]]},
    )


def errors_of(data) -> list[tuple[str, str]]:
    with pytest.raises(ScenarioError) as info:
        load_scenario(data, warn=False)
    return info.value.errors


def test_a_complete_graph_of_20000_agents_is_refused_before_it_is_built(memory):
    """2·10⁸ edges at ~1.8 kB each; it used to be built until memory ran out."""
    t = time.monotonic()
    ((where, message),) = errors_of(one_graph({"generator": "complete"}, 20_000))
    assert time.monotonic() - t < 30  # nothing drawn: a slow machine's load of 20 000 x0
    assert where == "topology.graphs.g"
    assert "2e+08 edges" in message and "fewer agents (agents.n)" in message


def test_the_cli_refuses_a_graph_too_large_with_exit_2(memory, tmp_path, capsys):
    path = tmp_path / "big.toml"
    path.write_text(
        "[time]\nt0 = 0.0\ntf = 1.0\n[agents]\nn = 20000\nx0 = { uniform = [0.0, 1.0] }\n"
        '[protocol]\nlaw = "fwat"\neta = 3.0\n[sampling]\nperiod = 0.01\n'
        '[topology]\ngraphs = { k = { generator = "complete" } }\nschedule = [[0.0, "k"]]\n',
        encoding="utf-8",
    )
    for argv in (["check", str(path)], ["run", str(path), "--out", str(tmp_path / "out")]):
        assert main(argv) == 2
        assert "topology.graphs.k: would have 2e+08 edges" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("spec", "advice"),
    [
        ({"generator": "random_regular", "d": 5000}, "a smaller d"),
        ({"generator": "erdos_renyi", "p": 0.5}, "a smaller p"),
        ({"generator": "random_geometric", "radius": 0.5}, "a smaller radius"),
    ],
)
def test_each_generator_s_refusal_names_its_own_key(memory, spec, advice):
    ((where, message),) = errors_of(one_graph(spec, 100_000))
    assert where == "topology.graphs.g" and advice in message


def test_explicit_edges_and_graphs_together_are_counted(memory):
    per_edge = sizes.EDGE_BYTES["scalar"]  # 4 synchronous agents, law fwat: the scalar engine
    edges = [[i, j] for i in range(4) for j in range(i + 1, 4)]  # 6 edges
    memory(int(2 * 5.5 * per_edge))  # room for 5.5 edges (half the memory)
    ((where, message),) = errors_of(one_graph({"edges": edges}, 4))
    assert where == "topology.graphs.g" and "list fewer edges" in message
    memory(int(2 * 10 * per_edge))  # room for 10: each graph of 6 fits, both do not
    data = one_graph({"edges": edges}, 4)
    data["topology"]["graphs"]["h"] = {"edges": edges}
    ((where, message),) = errors_of(data)
    assert where == "topology.graphs" and "together" in message


def test_random_link_models_cost_more_per_edge():
    ideal = load_scenario(scenario_dict(), warn=False)
    noisy = load_scenario(
        scenario_dict({"network.loss": {"model": "bernoulli", "p": 0.1}}), warn=False
    )
    assert (
        sizes.edge_bytes(noisy)
        == sizes.edge_bytes(ideal) + sizes.EDGE_BYTES_PER_RANDOM_MODEL["scalar"]
    )


def test_links_stepped_together_cost_their_own_bytes_per_model():
    """From PCG_ROWS_FROM directed links on, a uniform model's streams are stepped together
    (their own, smaller figure); a model that draws otherwise keeps a stream per link."""
    from fwat_des.model.streams import PCG_ROWS_FROM

    bern = load_scenario(
        scenario_dict({"network.loss": {"model": "bernoulli", "p": 0.1}}), warn=False
    )
    ideal = sizes.edge_bytes(load_scenario(scenario_dict(), warn=False), PCG_ROWS_FROM)
    assert (
        sizes.edge_bytes(bern, PCG_ROWS_FROM - 1)
        == ideal + sizes.EDGE_BYTES_PER_RANDOM_MODEL["scalar"]
    )
    assert (
        sizes.edge_bytes(bern, PCG_ROWS_FROM)
        == ideal + sizes.EDGE_BYTES_PER_STEPPED_MODEL["scalar"]
    )
    expo = load_scenario(
        scenario_dict({"network.delay": {"model": "exponential", "mean": 0.001}}), warn=False
    )
    assert (
        sizes.edge_bytes(expo, PCG_ROWS_FROM) == ideal + sizes.EDGE_BYTES_PER_RANDOM_MODEL["scalar"]
    )


def test_agents_that_do_not_fit_beside_their_graphs_are_refused(memory):
    """A path of 10⁶ agents has few edges but its agents' own bytes: refused at agents.n
    when they do not fit in the memory share."""
    data = one_graph({"generator": "path"}, 10**6)
    sc_bytes = 10**6 * sizes.AGENT_BYTES["vector"]
    memory(int(2 * 0.9 * sc_bytes))  # half the memory: 90 % of what the agents need
    ((where, message),) = errors_of(data)
    assert where == "agents.n" and "use fewer agents" in message


def test_expected_edges_are_the_generated_counts():
    """Exact for the deterministic generators and regular graphs; for Erdős–Rényi the count
    is binomial(n(n−1)/2, p): within 5σ."""
    from fwat_des.model.graphs import build_graph

    sc = load_scenario(
        scenario_dict(
            {"agents.n": 300},
            topology={
                "graphs": {
                    "c": {"generator": "cycle"},
                    "p": {"generator": "path"},
                    "k": {"generator": "complete"},
                    "s": {"generator": "star"},
                    "r": {"generator": "random_regular", "d": 6},
                    "e": {"generator": "erdos_renyi", "p": 0.05},
                },
                "schedule": [[0.0, "c"]],
            },
        ),
        warn=False,
    )
    for name, spec in sc.topology.graphs.items():
        got = len(build_graph(name, spec, 300, sc.seed))
        want = sizes.expected_edges(spec, 300)
        if name == "e":
            pairs = 300 * 299 / 2
            assert abs(got - want) <= 5 * math.sqrt(pairs * 0.05 * 0.95)
        else:
            assert got == want


@pytest.mark.parametrize("r", [0.01, 0.1, 0.5, 0.9, 1.0, 1.2, 1.4])
def test_the_geometric_pair_probability_is_the_distance_distribution(r):
    """P(|X − Y| ≤ r) for uniform points of the unit square, against 10⁶ sampled pairs: the
    sampled share is binomial, so within 5σ = 5·sqrt(P(1 − P)/10⁶) (plus 1e-12 at P = 1)."""
    rng = np.random.default_rng(4)
    x, y = rng.random((2, 10**6, 2))
    share = float(np.mean(np.hypot(*(x - y).T) <= r))
    p = sizes.geometric_pair_probability(r)
    assert abs(share - p) <= 5 * math.sqrt(p * (1 - p) / 10**6) + 1e-12
    assert sizes.geometric_pair_probability(math.sqrt(2)) == 1.0
    assert sizes.geometric_pair_probability(1.0 - 1e-12) == pytest.approx(
        sizes.geometric_pair_probability(1.0 + 1e-12), abs=1e-9
    )


def test_a_messages_table_too_large_for_memory_is_refused_naming_log_messages(memory):
    """tf = end = 10⁶ s at h = 1 ms: 10⁹ samples, 6·10⁹ messages on a 4-agent path-like graph
    (the states table, logged every 10⁵ samples, is small). It used to grow by 17 MB/s."""
    data = scenario_dict(
        {"time.tf": 1e6, "time.end": 1e6, "log.every": 100_000},
        topology={"graphs": {"g": {"edges": [[0, 1], [1, 2], [2, 3]]}}, "schedule": [[0, "g"]]},
    )
    t = time.monotonic()
    ((where, message),) = errors_of(data)
    assert time.monotonic() - t < 30
    assert where == "log.messages" and "6e+09 rows" in message
    assert "log.messages = false" in message and "time.end" in message
    data["log"]["messages"] = False
    load_scenario(data, warn=False)


def test_states_and_messages_too_large_are_both_named(memory):
    data = scenario_dict(
        {"agents.n": 10_000, "time.end": 1000.0, "time.tf": 1000.0, "log.every": 1},
        topology={"graphs": {"r": {"generator": "cycle"}}, "schedule": [[0.0, "r"]]},
    )
    assert sorted(p for p, _ in errors_of(data)) == ["log.every", "log.messages"]


@pytest.mark.parametrize(
    ("overrides", "sends"),
    [({}, True), ({"protocol.law": "linear", "protocol.eta": None, "protocol.k": 1.0}, False)],
)
def test_the_message_estimate_bounds_a_run_s_count_closely(overrides, sends):
    """Example 1 (three graphs switching every 0.5 s): the estimate counts one message per
    directed link per sample, plus one sample per switch (an upper bound); a law that does
    not send, with local sensing, sends nothing."""
    from fwat_des import simulate

    sc = load_scenario(scenario_dict({"time.end": 4.5, **overrides}), warn=False)
    sent = simulate(sc).metrics["messages_sent"]
    estimate = sizes.expected_messages(sc)
    if not sends:
        assert sent == estimate == 0
        return
    switches = 10  # [0, 4.5] cut every 0.5 s: 10 steps, each graph 3 edges
    assert sent <= estimate <= sent + switches * 2 * 3


def test_sensing_by_messages_counts_messages():
    sc = load_scenario(
        scenario_dict(
            {"protocol.law": "linear", "protocol.eta": None, "protocol.k": 1.0},
            sensing={"mode": "messages"},
        ),
        warn=False,
    )
    assert sizes.expected_messages(sc) > 0


# ---------------------------------------------------------------------------------------------
# input files


def test_dev_zero_is_refused_after_at_most_the_cap(capsys):
    t = time.monotonic()
    with pytest.raises(ScenarioError) as info:
        load_scenario("/dev/zero")
    assert info.value.errors == [("/dev/zero", "larger than 64 MiB (not a scenario file?)")]
    with pytest.raises(ScenarioError) as info:
        load_study("/dev/zero")
    assert info.value.errors == [("/dev/zero", "larger than 64 MiB (not a study file?)")]
    assert time.monotonic() - t < 30  # two reads of 64 MiB from /dev/zero
    for verb in (["check"], ["run", "--out", "/nonexistent/out"]):
        assert main([*verb[:1], "/dev/zero", *verb[1:]]) == 2
        assert "/dev/zero: larger than 64 MiB" in capsys.readouterr().err


def test_a_regular_file_over_the_cap_is_refused(tmp_path):
    big = tmp_path / "big.toml"
    with big.open("wb") as fh:
        fh.truncate(MAX_FILE_BYTES + 1)  # sparse: no disk used
    with pytest.raises(ScenarioError) as info:
        load_scenario(big)
    assert info.value.errors == [(str(big), "larger than 64 MiB (not a scenario file?)")]


def test_a_scenario_of_100000_agents_with_edge_lists_is_well_under_the_cap(tmp_path):
    """The cap leaves room: x0 and a 6-regular graph of 10⁵ agents (3·10⁵ edges of 5-digit
    agents) written out are ~7 MB."""
    rng = np.random.default_rng(1)
    x0 = rng.random(100_000)
    pairs = rng.integers(10_000, 100_000, size=(300_000, 2))
    text = "x0 = [" + ", ".join(f"{v:.17g}" for v in x0) + "]\n"
    text += "edges = [" + ", ".join(f"[{a}, {b}]" for a, b in pairs.tolist()) + "]\n"
    assert len(text.encode()) < MAX_FILE_BYTES / 4


# ---------------------------------------------------------------------------------------------
# check without a dense Laplacian


def test_check_s_first_sample_needs_no_dense_laplacian(monkeypatch):
    """A dense Laplacian of 10⁵ agents is 80 GB (check raised MemoryError where run took
    39 s). With the dense builder disabled, check of a 5000-agent cycle gives the first
    sample of x' = x + h·g·L·e^{−Lx}, computed here with rolls (L x = 2x − x₋ − x₊).

    Each entry of Lx sums three terms of size ≤ 2 max|x|: its error is ≤ ~4 eps; exp and the
    second product keep relative errors of a few eps·(1 + |s|), |s| ≤ 2: rel 1e-12 is ~1000
    times that."""
    from fwat_des.model import spectra
    from fwat_des.scenario.diagnostics import diagnostics
    from fwat_des.scenario.initial import initial_states

    def no_dense(edges, n):
        raise AssertionError(f"a dense Laplacian of {n} agents")

    monkeypatch.setattr(spectra, "laplacian", no_dense)
    n = 5000
    sc = load_scenario(
        one_graph({"generator": "cycle"}, n, **{"agents.x0": {"uniform": [0.0, 1.0]}}),
        warn=False,
    )
    first = diagnostics(sc)["first_sample"]
    x = initial_states(sc)["x"]

    def lap(v):
        return 2 * v - np.roll(v, 1) - np.roll(v, -1)

    s = -lap(x)
    g = sc.protocol.eta / (sc.time.tf - sc.time.t0)
    x1 = x + sc.sampling.period * g * lap(np.exp(s))
    assert first["max_abs_s"] == pytest.approx(np.max(np.abs(s)), rel=1e-12)
    assert first["disagreement_after_first_sample"] == pytest.approx(np.ptp(x1), rel=1e-12)


def test_check_of_100000_agents_runs(tmp_path, capsys):
    """It raised MemoryError (a dense 10⁵ × 10⁵ Laplacian); ~3.5 s on a busy 2-core machine
    (load, two topologies, closed-form spectra, sparse first-sample products)."""
    path = tmp_path / "big.toml"
    path.write_text(
        "[time]\nt0 = 0.0\ntf = 1.0\n[agents]\nn = 100000\nx0 = { uniform = [0.0, 1.0] }\n"
        '[protocol]\nlaw = "fwat"\neta = 3.0\n[sampling]\nperiod = 0.01\n'
        '[topology]\ngraphs = { c = { generator = "cycle" } }\nschedule = [[0.0, "c"]]\n',
        encoding="utf-8",
    )
    assert main(["check", str(path)]) == 0
    assert "first sample" in capsys.readouterr().out


# ---------------------------------------------------------------------------------------------
# inputs whose cost grew faster than their size


def test_many_empty_intervals_load_in_linear_time():
    """Each topology segment scanned every empty interval: 8000 intervals (a 100 kB file)
    took 28 s to load, 50 000 would take ~20 min. 20 000 now load in ~3 s; the bound leaves
    a slow machine 10 times that."""
    intervals = [[2.0 * i + 0.5, 2.0 * i + 1.5] for i in range(20_000)]
    data = one_graph(
        {"generator": "cycle"},
        4,
        **{
            "time.tf": 1e5,
            "sampling.period": 1.0,
            "log.every": 1000,
            "topology.empty_intervals": intervals,
        },
    )
    t = time.monotonic()
    load_scenario(data, warn=True)
    assert time.monotonic() - t < 30


def test_overlapping_empty_intervals_empty_exactly_their_union():
    """The segments' emptiness is unchanged: an instant is empty iff some interval holds it
    (checked against that rule on overlapping, touching and nested intervals)."""
    from fwat_des.model.clock import to_ns
    from fwat_des.model.graphs import Topology

    rng = np.random.default_rng(3)
    starts = rng.uniform(0.0, 3.5, 40)
    intervals = sorted(
        [float(a), float(a + w)] for a, w in zip(starts, rng.uniform(0.01, 0.4, 40), strict=True)
    )
    intervals += [[1.0, 1.2], [1.2, 1.3], [2.0, 2.5], [2.1, 2.2]]
    sc = load_scenario(scenario_dict({"topology.empty_intervals": intervals}), warn=False)
    topo = Topology(sc)
    spans = [(to_ns(a), to_ns(b)) for a, b in intervals]
    for seg in topo.segments:
        assert seg.empty == any(a <= seg.start_ns < b for a, b in spans)
