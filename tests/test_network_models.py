"""User-defined delay and loss models: the registries, the public base classes, the scipy and
trace models, and that every network implementation runs them with identical tables."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import fwat_des as fd
from fwat_des.model.engines import choose_engine
from fwat_des.model.laws import make_law
from fwat_des.model.links import DELAYS, LOSSES
from fwat_des.model.streams import stream
from fwat_des.testing import check_delay_model, check_loss_model

ROOT = Path(__file__).resolve().parents[1]
TRACE = ROOT / "scenarios" / "traces" / "wifi_trace.csv"

#: parameters for the conformance check of every shipped model (a new shipped model must
#: add its own here: the test below compares the keys with the registry)
DELAY_PARAMS = {
    "constant": {"value": 1e-3},
    "uniform": {"low": 0.0, "high": 2e-3},
    "exponential": {"mean": 1e-3, "offset": 1e-4},
    "lognormal": {"median": 1e-3, "sigma": 0.5},
    "scipy": {"dist": "gamma", "a": 2.0, "scale": 5e-4},
    "trace": {"path": str(TRACE)},
}
LOSS_PARAMS = {
    "none": {},
    "bernoulli": {"p": 0.2},
    "gilbert_elliott": {"p_gb": 0.1, "p_bg": 0.4},
    "trace": {"path": str(TRACE), "at_end": "hold"},
}

BASE = {
    "seed": 3,
    "time": {"tf": 0.1, "end": 0.12},
    "agents": {"n": 16, "x0": {"uniform": [0.0, 1.0]}},
    "protocol": {"law": "fwat", "eta": 3.0},
    "sampling": {"period": 1e-3},
    "topology": {"graphs": {"ring": {"generator": "cycle"}}, "schedule": [[0.0, "ring"]]},
    "network": {"loss": {"model": "bernoulli", "p": 0.1}},
    "log": {"every": 10},
}
GAMMA = {"model": "scipy", "dist": "gamma", "a": 2.0, "scale": 1e-3}


def scenario(delay=None, loss=None, **changes):
    data = copy.deepcopy(BASE)
    if delay is not None:
        data["network"]["delay"] = delay
    if loss is not None:
        data["network"]["loss"] = loss
    return fd.load_scenario(data, changes or None, warn=False)


def errors_of(data, overrides=None):
    with pytest.raises(fd.ScenarioError) as info:
        fd.load_scenario(data, overrides, warn=False)
    return info.value.errors


def assert_same_messages(sc, pairs):
    """The messages table of every engine in ``pairs`` equals the agents engine's."""
    first = fd.simulate(sc, engine="agents").messages
    assert len(first) > 1000
    for engine in pairs:
        pd.testing.assert_frame_equal(fd.simulate(sc, engine=engine).messages, first)


# ------------------------------------------------------------------------------------------
# the registries and the conformance checks of the shipped models


def test_the_shipped_models_are_registered_as_a_users():
    assert set(DELAY_PARAMS) == set(DELAYS.names())
    assert set(LOSS_PARAMS) == set(LOSSES.names())
    for registry in (DELAYS, LOSSES):
        for name, cls in registry.items():
            assert registry.shipped(name) and cls.name == name


@pytest.mark.parametrize("name", sorted(DELAY_PARAMS))
def test_every_shipped_delay_model_passes_the_conformance_check(name):
    check_delay_model(DELAYS[name], **DELAY_PARAMS[name])


@pytest.mark.parametrize("name", sorted(LOSS_PARAMS))
def test_every_shipped_loss_model_passes_the_conformance_check(name):
    check_loss_model(LOSSES[name], **LOSS_PARAMS[name])


# ------------------------------------------------------------------------------------------
# model = "scipy"


def test_a_scipy_gamma_delay_runs_identically_on_both_network_implementations():
    sc = scenario(delay=GAMMA)
    assert choose_engine(sc, make_law(sc.protocol, sc.time.tf), "auto") == "vector"
    assert_same_messages(sc, ["auto", "scalar"])
    # random offsets: the vector engine's partial cohorts (their own network)
    assert_same_messages(scenario(delay=GAMMA, **{"sampling.offsets": "random"}), ["vector"])


def test_scipy_draws_are_the_distributions_on_the_links_stream():
    sc = scenario(delay=GAMMA)
    model = DELAYS["scipy"](sc.network.delay.params(), stream(3, "delay", 2, 3), link=(2, 3))
    from scipy import stats

    expected = stats.gamma(2.0, scale=1e-3).rvs(size=50, random_state=stream(3, "delay", 2, 3))
    assert np.array_equal(model.block_ns(50), np.rint(expected * 1e9).astype(np.int64))


@pytest.mark.parametrize(
    ("delay", "path", "fragment"),
    [
        (
            {"model": "scipy", "dist": "gama", "a": 2.0},
            "network.delay.dist",
            "did you mean 'gamma'",
        ),
        ({"model": "scipy", "dist": "binom"}, "network.delay.dist", "not a continuous"),
        ({"model": "scipy", "dist": "gamma"}, "network.delay.a", "required by dist 'gamma'"),
        (
            {"model": "scipy", "dist": "gamma", "a": 2.0, "b": 1.0},
            "network.delay.b",
            "takes a, loc",
        ),
        ({"model": "scipy", "dist": "gamma", "a": -1.0}, "network.delay.a", "refuses a = -1"),
        ({"model": "scipy", "dist": "gamma", "a": "x"}, "network.delay.a", "must be a number"),
        ({"model": "scipy", "dist": "norm", "scale": 1e-3}, "network.delay.loc", "must be ≥ 0"),
        ({"model": "scipy", "dist": "gamma", "a": 2.0, "scale": 0.0}, "network.delay.scale", "> 0"),
        ({"model": "scipy", "a": 2.0}, "network.delay.dist", "required by model 'scipy'"),
    ],
)
def test_scipy_parameters_are_checked_when_the_scenario_loads(delay, path, fragment):
    data = copy.deepcopy(BASE)
    data["network"]["delay"] = delay
    errors = errors_of(data)
    assert any(p == path and fragment in m for p, m in errors), errors


def test_a_scipy_pareto_delay_loads_and_overrides_reach_its_shape():
    pareto = {"model": "scipy", "dist": "pareto", "b": 2.5, "scale": 1e-3}
    sc = scenario(delay=pareto, **{"network.delay.b": 3.0})
    assert sc.network.delay.params().shapes() == {"b": 3.0}
    assert fd.load_scenario(sc.to_dict(), warn=False) == sc


# ------------------------------------------------------------------------------------------
# model = "trace"


def test_the_shipped_trace_scenario_runs_identically_on_both_network_implementations():
    path = ROOT / "scenarios" / "trace_replay.toml"
    wider = {"agents.n": 16, "agents.x0": {"uniform": [0.0, 1.0]}, "time.tf": 0.5, "time.end": 0.6}
    sc = fd.load_scenario(path, wider, warn=False)
    assert sc.network.delay.params().path == str(TRACE)  # relative to the scenario file
    assert_same_messages(sc, ["auto", "scalar"])
    assert choose_engine(sc, make_law(sc.protocol, sc.time.tf), "auto") == "vector"
    shipped = fd.load_scenario(path)  # 6 agents: the scalar engine's scheduled network
    assert_same_messages(shipped, ["scalar"])


def test_a_trace_replays_its_rows_message_by_message_then_loops_or_holds(tmp_path):
    file = tmp_path / "t.csv"
    file.write_text("delay,lost\n0.001,0\n0.002,1\n0.003,0\n")
    for at_end, expected in (("loop", [1, 2, 3, 1, 2]), ("hold", [1, 2, 3, 3, 3])):
        sc = scenario(delay={"model": "trace", "path": str(file), "at_end": at_end})
        model = DELAYS["trace"](sc.network.delay.params(), None, link=(0, 1))
        assert model.block_ns(5).tolist() == [e * 1_000_000 for e in expected]
    sc = scenario(loss={"model": "trace", "path": str(file)})
    assert LOSSES["trace"](sc.network.loss.params(), None).block(4).tolist() == [0, 1, 0, 0]
    msgs = fd.simulate(sc).messages
    first = msgs[msgs.seq == 1]  # every link's second message is lost, the rest are not
    assert (first.status == "lost").all() and (msgs[msgs.seq == 0].status != "lost").all()


def test_a_per_link_trace_gives_each_link_its_rows_and_parquet_reads_the_same(tmp_path):
    rows = [(0, 1, 0.001), (1, 0, 0.004), (0, 1, 0.002), (1, 0, 0.005)]
    table = pd.DataFrame(rows, columns=["src", "dst", "delay"])
    table.to_parquet(tmp_path / "t.parquet")
    table.to_csv(tmp_path / "t.csv", index=False)
    trace = DELAYS["trace"]
    for name in ("t.parquet", "t.csv"):
        params = trace.prepare(trace.Params(path=str(tmp_path / name)), None)
        assert trace(params, None, link=(0, 1)).block_ns(3).tolist() == [
            1_000_000,
            2_000_000,
            1_000_000,
        ]
        assert trace(params, None, link=(1, 0)).block_ns(1).tolist() == [4_000_000]
        with pytest.raises(ValueError, match=r"has no rows for link 2 → 3 \(a trace with src"):
            trace(params, None, link=(2, 3))


def test_a_per_link_trace_must_cover_every_link_it_serves_when_the_scenario_loads(tmp_path):
    file = tmp_path / "t.csv"
    file.write_text("src,dst,delay\n0,1,0.001\n1,0,0.002\n")
    spec = {"model": "trace", "path": str(file)}
    data = copy.deepcopy(BASE)
    data["network"]["delay"] = spec
    assert errors_of(data) == [
        (
            "network.delay.path",
            f"{file} has no rows for link 0 → 15 (nor for 29 other link(s)), which may send",
        )
    ]
    # as the override of its own links it serves only those, and loads
    data["network"]["delay"] = {"model": "constant", "value": 1e-3}
    data["network"]["links"] = [
        {"src": 0, "dst": 1, "delay": spec},
        {"src": 1, "dst": 0, "delay": spec},
    ]
    sc = fd.load_scenario(data, warn=False)
    msgs = fd.simulate(sc).messages
    first = msgs[(msgs.src == 0) & (msgs.dst == 1) & (msgs.status != "lost")].iloc[0]
    assert first.arrives_at - first.sent_at == pytest.approx(1e-3, abs=1e-12)
    # an override on a link of no graph: nothing to check
    data["network"]["links"] = [{"src": 0, "dst": 8, "delay": spec}]
    fd.load_scenario(data, warn=False)


def test_a_trace_path_is_relative_to_the_scenario_file(tmp_path):
    (tmp_path / "traces").mkdir()
    (tmp_path / "traces" / "d.csv").write_text("delay\n0.001\n")
    data = copy.deepcopy(BASE)
    data["network"]["delay"] = {"model": "trace", "path": "traces/d.csv"}
    import tomli_w

    (tmp_path / "s.toml").write_bytes(tomli_w.dumps(data).encode())
    sc = fd.load_scenario(tmp_path / "s.toml", warn=False)
    assert sc.network.delay.path == str((tmp_path / "traces" / "d.csv").resolve())
    # (stored absolute: the resolved scenario loads again from anywhere)
    assert fd.load_scenario(sc.to_dict(), warn=False) == sc


@pytest.mark.parametrize(
    ("text", "suffix", "spec", "path", "fragment"),
    [
        (None, ".csv", {}, "network.delay.path", "no such file"),
        ("delay\n0.001\n", ".txt", {}, "network.delay.path", "must be a .csv or .parquet"),
        ("latency\n0.001\n", ".csv", {}, "network.delay.column", "no column 'delay'"),
        ("delay\n0.001\n-0.002\n", ".csv", {}, "network.delay.path", "row 2 (line 3)"),
        ("delay\n0.001\nfast\n", ".csv", {}, "network.delay.path", "not a finite number"),
        ("delay\n", ".csv", {}, "network.delay.path", "no rows"),
        ("src,delay\n0,0.001\n", ".csv", {}, "network.delay.path", "needs its twin"),
        ("src,dst,delay\n0,-1,0.001\n", ".csv", {}, "network.delay.path", "not an agent"),
        ("delay\n0.001\n", ".csv", {"at_end": "stop"}, "network.delay.at_end", "one of"),
        ("delay\n0.001\n", ".csv", {"colour": 1}, "network.delay.colour", "unknown key"),
    ],
)
def test_a_bad_trace_is_an_error_naming_the_path_and_row(
    tmp_path, text, suffix, spec, path, fragment
):
    file = tmp_path / f"trace{suffix}"
    if text is not None:
        file.write_text(text)
    data = copy.deepcopy(BASE)
    data["network"]["delay"] = {"model": "trace", "path": str(file), **spec}
    errors = errors_of(data)
    assert any(p == path and fragment in m for p, m in errors), errors
    if path == "network.delay.path":
        assert all(str(file) in m for p, m in errors if p == path)


def test_a_bad_lost_flag_names_its_row(tmp_path):
    file = tmp_path / "l.csv"
    file.write_text("lost\n0\ntrue\nmaybe\n")
    data = copy.deepcopy(BASE)
    data["network"]["loss"] = {"model": "trace", "path": str(file)}
    assert errors_of(data) == [
        ("network.loss.path", f"{file}, row 3 (line 4): lost = 'maybe' is not true/false or 1/0")
    ]


def test_a_trace_in_a_link_override_is_checked_under_its_own_path(tmp_path):
    data = copy.deepcopy(BASE)
    data["network"]["links"] = [
        {"src": 0, "dst": 1, "delay": {"model": "trace", "path": str(tmp_path / "x.csv")}}
    ]
    assert [p for p, _ in errors_of(data)] == ["network.links.0.delay.path"]


def test_the_link_index_numbers_links_as_their_sorted_pairs():
    """The links' numbering, looked up one pair or many at once, against a dict of the sorted
    pairs; pairs that are not links (or not agents) are −1, None, KeyError, not in."""
    from fwat_des.engine.cohorts.banks import LinkIndex

    n = 7
    rng = np.random.default_rng(3)
    pairs = sorted({(int(i), int(j)) for i, j in rng.integers(0, n, size=(30, 2)) if i != j})
    index = LinkIndex(np.array(pairs, dtype=np.int64), n)
    want = {p: k for k, p in enumerate(pairs)}
    every = [(i, j) for i in range(-1, n + 1) for j in range(-1, n + 1)]
    got = index.ids([i for i, _ in every], [j for _, j in every])
    assert got.tolist() == [want.get(p, -1) for p in every]
    for p in every:
        assert index.get(p) == want.get(p) and (p in index) == (p in want)
        if p not in want:
            with pytest.raises(KeyError):
                index[p]
    edges = [(0, 1), (2, 3), (6, 5)]
    assert index.both_ways(edges) == [
        want[p] for i, j in edges for p in ((i, j), (j, i)) if p in want
    ]
    assert len(index) == len(pairs)
    assert index.require([p[0] for p in pairs], [p[1] for p in pairs]).tolist() == list(
        range(len(pairs))
    )
    missing = next(p for p in every if p not in want)
    with pytest.raises(KeyError, match=str(missing).replace("(", r"\(").replace(")", r"\)")):
        index.require([pairs[0][0], missing[0]], [pairs[0][1], missing[1]])
    with pytest.raises(ValueError, match="sorted"):
        LinkIndex(np.array(pairs[::-1], dtype=np.int64), n)
    assert LinkIndex(np.zeros((0, 2), dtype=np.int64), n).ids([0], [1]).tolist() == [-1]
    keys = np.array([i * n + j for i, j in pairs], dtype=np.int64)
    given = LinkIndex(np.array(pairs, dtype=np.int64), n, keys)
    src, dst = [p[0] for p in pairs], [p[1] for p in pairs]
    assert given.keys is keys and given.ids(src, dst).tolist() == list(range(len(pairs)))
    with pytest.raises(ValueError, match="keys"):
        LinkIndex(np.array(pairs, dtype=np.int64), n, keys[:-1])


@pytest.mark.parametrize("growth", [1.0, 1.25, 3.0])
def test_the_messages_in_flight_are_kept_in_order_through_growth_and_removal(growth, monkeypatch):
    """The scheduled network's in-flight columns (buffers with room to grow) against a list of
    rows: random blocks of rows written after them, random masks taken out, in any order; a
    buffer that must grow at every write (growth 1.0) keeps the rows it had."""
    from fwat_des.engine.cohorts.schedule import InFlight

    monkeypatch.setattr(InFlight, "GROWTH", growth)
    rng = np.random.default_rng(11)
    fl, want = InFlight(), []
    next_row = 0
    for _ in range(200):
        if rng.random() < 0.5:
            k = int(rng.integers(0, 40))
            rows = [[next_row + r, 10 * (next_row + r), -(next_row + r), r] for r in range(k)]
            next_row += k
            for c, col in enumerate(fl.grow(k)):
                col[:] = [row[c] for row in rows]
            want += rows
        else:
            mask = rng.random(len(want)) < 0.7
            fl.keep(mask)
            want = [row for row, m in zip(want, mask, strict=True) if m]
        got = np.column_stack(fl.cols) if want else np.zeros((0, 4), dtype=np.int64)
        assert got.tolist() == want
        assert [fl[c].tolist() for c in range(4)] == [[row[c] for row in want] for c in range(4)]
        assert fl.m == len(want) and all(len(b) >= fl.m for b in fl._bufs)


def test_the_carried_payload_keys_are_each_key_once_sorted_in_any_order():
    """The vector front end's keys (instant·n + sender) of the messages in flight at a block's
    start: each once, sorted — from the send order's sorted keys (the usual case) and, were
    they ever out of order, from any order — against Python's set."""
    from types import SimpleNamespace

    from fwat_des.engine.cohorts.schedule_fronts import ScheduledVectorNetwork

    rng = np.random.default_rng(5)
    for size in (0, 1, 2, 50, 3000):
        keys = np.sort(rng.integers(0, 40, size))
        for given in (keys, rng.permutation(keys)):
            stub = SimpleNamespace(fl=(None, given, None), _key=lambda sent, links: sent.copy())
            got = ScheduledVectorNetwork._carry(stub)
            assert got.tolist() == sorted(set(given.tolist()))
