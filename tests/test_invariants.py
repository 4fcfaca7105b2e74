"""Invariants of the engine: what must hold in every run, whatever the numbers."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

import fwat_des as fd
from fwat_des.model.clock import to_ns
from fwat_des.model.graphs import Topology


def test_fwat_preserves_average_with_ideal_network(make):
    res = fd.simulate(make({"time.end": 4.5}))
    means = res.states.groupby("t")["x"].mean()
    x0_mean = means.iloc[0]
    assert np.max(np.abs(means - x0_mean)) < 1e-14 * max(1.0, abs(x0_mean)) * 100
    assert res.metrics["average_drift"] < 1e-13


def test_pal_average_can_only_rise(make):
    res = fd.simulate(make({"protocol.law": "pal", "protocol.eta": 2.0}))
    means = res.states.groupby("t")["x"].mean().to_numpy()
    assert np.all(np.diff(means) >= -1e-15)
    assert means[-1] - means[0] > 1e-3  # and it does rise: pal does not preserve the average


def test_states_bit_for_bit_constant_during_empty_interval(make):
    res = fd.simulate(make({"topology.empty_intervals": [[1.0, 1.5]], "log.every": 1}))
    st = res.states
    inside = st[(st.t >= 1.0) & (st.t < 1.5)]
    wide = inside.pivot(index="t", columns="agent", values="x").to_numpy()
    assert len(wide) == 500
    assert np.array_equal(wide, np.broadcast_to(wide[0], wide.shape))  # exactly, not approx
    assert (inside["u"] == 0.0).all()
    # and the states do move before and after it
    before = st[(st.t >= 0.9) & (st.t < 1.0)].pivot(index="t", columns="agent", values="x")
    assert not np.array_equal(before.to_numpy()[0], before.to_numpy()[-1])
    # the two events are there
    kinds = set(res.events.kind)
    assert {"empty_start", "empty_end"} <= kinds


@pytest.mark.parametrize(
    "network",
    [
        {
            "delay": {"model": "uniform", "low": 0.0, "high": 0.004},
            "loss": {"model": "bernoulli", "p": 0.2},
        },
        {"delay": {"model": "exponential", "mean": 0.002}, "loss": {"model": "none"}},
        {
            "delay": {"model": "lognormal", "median": 0.002, "sigma": 0.8, "offset": 0.0005},
            "loss": {"model": "gilbert_elliott", "p_gb": 0.05, "p_bg": 0.3},
            "on_link_removed": "deliver",
        },
        {"delay": {"model": "constant", "value": 0.3}, "max_age": 0.01},
    ],
)
def test_message_conservation_and_edges(make, network):
    sc = make(network=network, **{"log": {"every": 10}})
    res = fd.simulate(sc)
    m = res.metrics
    counts = res.messages.status.value_counts()
    total = sum(
        int(counts.get(s, 0)) for s in ("delivered", "lost", "stale", "link_down", "in_flight")
    )
    assert total == m["messages_sent"] == len(res.messages)
    for s in ("delivered", "lost", "stale", "link_down"):
        assert int(counts.get(s, 0)) == m[f"messages_{s}"]
    # no message crosses a non-edge: {src, dst} is an edge of the graph in force at sent_at
    topo = Topology(sc)
    msgs = res.messages
    for src, dst, sent in zip(msgs.src, msgs.dst, msgs.sent_at, strict=True):
        assert (min(src, dst), max(src, dst)) in topo.edges_at(to_ns(sent))
    # arrival times are within the delay model's support
    arrived = msgs[msgs.status.isin(["delivered", "stale"])]
    delay = arrived.arrives_at - arrived.sent_at
    assert (delay >= -1e-12).all()
    spec = sc.network.delay
    if spec.model == "uniform":
        assert (delay <= spec.high + 1e-9).all()
    if spec.model == "constant":
        assert np.allclose(delay, spec.value, atol=1e-9)
    if spec.model == "lognormal":
        assert (delay >= spec.offset - 1e-9).all()
    # lost, link_down and in_flight messages have not arrived
    assert msgs[~msgs.status.isin(["delivered", "stale"])].arrives_at.isna().all()


def test_stale_rule_rederived_from_the_table(make):
    """Per link, in arrival order, a message older (by send time) than one already delivered
    is stale; every other arrival is delivered. Re-derive that from the table."""
    sc = make(
        network={"delay": {"model": "uniform", "low": 0.0, "high": 0.01}}, **{"time": {"tf": 1.0}}
    )
    res = fd.simulate(sc)
    msgs = res.messages
    arrived = msgs[msgs.status.isin(["delivered", "stale"])]
    assert (arrived.status == "stale").sum() > 100  # reordering does happen
    for (_src, _dst), grp in arrived.groupby(["src", "dst"]):
        newest = -np.inf
        for sent, status in zip(
            grp.sort_values(["arrives_at", "sent_at"]).sent_at,
            grp.sort_values(["arrives_at", "sent_at"]).status,
            strict=True,
        ):
            expected = "delivered" if sent > newest else "stale"
            newest = max(newest, sent)
            assert status == expected


def test_link_removal_policies(make):
    net = {"delay": {"model": "constant", "value": 0.004}}
    drop = fd.simulate(make(network={**net, "on_link_removed": "drop"}))
    deliver = fd.simulate(make(network={**net, "on_link_removed": "deliver"}))
    # the switch every 0.5 s removes edges while messages are in flight
    assert drop.metrics["messages_link_down"] > 0
    assert deliver.metrics["messages_link_down"] == 0
    assert drop.metrics["messages_sent"] == deliver.metrics["messages_sent"]
    # a dropped message had been sent within one delay before a switch that removed its edge
    down = drop.messages[drop.messages.status == "link_down"]
    phase = np.mod(down.sent_at.to_numpy() + 0.004, 0.5)
    assert np.all((phase < 0.004 + 1e-9) | (phase > 0.5 - 1e-9))


def test_never_heard_neighbour_contributes_no_term(make):
    """n = 2, one edge, every message 1 → 0 lost: agent 0 never hears s_1, so its fwat input is
    0 and x_0 stays put; agent 1 hears s_0 and moves."""
    sc = make(
        agents={"n": 2, "x0": [0.0, 1.0]},
        topology={"graphs": {"e": {"edges": [[0, 1]]}}, "schedule": [[0.0, "e"]]},
        network={"links": [{"src": 1, "dst": 0, "loss": {"model": "bernoulli", "p": 1.0}}]},
        **{"protocol": {"law": "fwat", "eta": 1.0}, "time": {"tf": 1.0}},
    )
    res = fd.simulate(sc)
    x = res.states.pivot(index="t", columns="agent", values="x")
    assert (x[0] == 0.0).all()
    assert x[1].iloc[-1] < 0.9
    assert res.metrics["messages_lost"] == res.metrics["messages_sent"] / 2


def test_max_age_drops_old_messages(make):
    """A constant delay longer than max_age: every message is too old when it arrives."""
    sc = make(network={"delay": {"model": "constant", "value": 0.002}, "max_age": 0.001})
    res = fd.simulate(sc)
    assert res.states["u"].abs().max() == 0.0
    sc2 = make(network={"delay": {"model": "constant", "value": 0.002}, "max_age": 0.003})
    assert fd.simulate(sc2).states["u"].abs().max() > 0.0


def test_delay_longer_than_horizon_nothing_arrives(make):
    sc = make(network={"delay": {"model": "constant", "value": 10.0}, "on_link_removed": "deliver"})
    res = fd.simulate(sc)
    assert res.metrics["messages_delivered"] == 0
    assert res.metrics["messages_in_flight"] == res.metrics["messages_sent"] > 0
    assert res.metrics["status"] == "ok"
    assert (res.states["u"] == 0.0).all()


def test_single_agent_and_pair(make):
    one = fd.simulate(
        make(
            agents={"n": 1, "x0": [0.3]},
            topology={"graphs": {"g": {"edges": []}}, "schedule": [[0.0, "g"]]},
        )
    )
    assert (one.states.x == 0.3).all()
    assert one.metrics["disagreement_at_tf"] == 0.0
    two = fd.simulate(
        make(
            agents={"n": 2, "x0": [0.0, 1.0]},
            topology={"graphs": {"g": {"generator": "path"}}, "schedule": [[0.0, "g"]]},
        )
    )
    assert two.metrics["disagreement_at_tf"] < 1e-6


def test_sparse_spectrum_matches_dense():
    """Beyond DENSE_MAX_N agents, λ2 and λmax come from sparse methods (tests/test_spectra.py
    holds them to exact spectra): on a small graph they agree with the dense eigenvalues to
    the methods' relative tolerance RTOL (twice it, for the dense values' own rounding)."""
    import networkx as nx

    from fwat_des.model import spectra

    g = nx.random_regular_graph(4, 300, seed=2)
    edges = frozenset((min(a, b), max(a, b)) for a, b in g.edges())
    dense = spectra.spectrum(edges, 300)
    assert dense.connected
    for method in ("lanczos", "shift-invert"):
        l2 = spectra.lambda2(edges, 300, method=method).value
        lmax = spectra.lambda_max(edges, 300, method=method).value
        assert l2 == pytest.approx(dense.lambda2, rel=2 * spectra.RTOL)
        assert lmax == pytest.approx(dense.lambda_max, rel=2 * spectra.RTOL)


@pytest.mark.parametrize("policy", ["drop", "deliver"])
def test_links_removed_and_re_added_never_deliver_an_old_message(make, policy):
    """Example 1's graphs switch every 0.5 s, so links disappear and come back while messages
    with delays up to 0.3 s are in flight. Per directed link, in arrival order, the delivered
    messages' send times strictly increase — across removals and re-additions — and anything
    older than a delivered message is stale, never delivered again."""
    sc = make(
        network={"delay": {"model": "uniform", "low": 0.0, "high": 0.3}, "on_link_removed": policy},
        **{"time": {"tf": 2.0}, "log": {"every": 50}},
    )
    res = fd.simulate(sc)
    msgs = res.messages
    if policy == "drop":
        assert res.metrics["messages_link_down"] > 0
    arrived = msgs[msgs.status.isin(["delivered", "stale"])]
    assert (arrived.status == "stale").sum() > 0
    for _link, grp in arrived.groupby(["src", "dst"]):
        grp = grp.sort_values(["arrives_at", "sent_at"])
        newest = -np.inf
        for sent, status in zip(grp.sent_at, grp.status, strict=True):
            assert status == ("delivered" if sent > newest else "stale")
            newest = max(newest, sent)
        delivered = grp[grp.status == "delivered"].sent_at.to_numpy()
        assert np.all(np.diff(delivered) > 0)
    if policy == "deliver":
        # some messages did cross a removal and arrive while (or after) their link was down
        topo = Topology(sc)
        crossed = [
            (min(s, d), max(s, d)) not in topo.edges_at(to_ns(a))
            for s, d, a in zip(arrived.src, arrived.dst, arrived.arrives_at, strict=True)
        ]
        assert any(crossed)


PAIR = {"graphs": {"p": {"generator": "path"}}, "schedule": [[0.0, "p"]]}


def _burst(make, max_age: float, engine: str):
    """Two agents, messages 1 ms late; every message 0 → 1 sent in [1.0, 1.5) is lost."""
    sc = make(
        {
            "agents.n": 2,
            "agents.x0": [0.0, 1.0],
            "protocol": {"law": "fwat", "eta": 1.0, "guard": {"gain_cap": 50.0}},
            "network": {
                "delay": {"model": "constant", "value": 0.001},
                "links": [{"src": 0, "dst": 1, "outages": [[1.0, 1.5]]}],
                "max_age": max_age,
            },
        },
        topology=PAIR,
    )
    return fd.simulate(sc, engine=engine)


@pytest.mark.parametrize("engine", ["agents", "scalar", "vector"])
def test_a_loss_burst_longer_than_max_age_removes_the_neighbours_term(make, engine):
    """A neighbour heard longer ago than max_age contributes no term. During a
    burst with p = 1 on 0 → 1, agent 1 keeps using 0's last message for max_age = 0.1 s, then
    holds u = 0 (fwat: no term left) until the first message after the burst arrives; agent 0
    still hears agent 1 and keeps moving. With max_age = inf agent 1 keeps moving too."""
    res = _burst(make, 0.1, engine)
    msgs = res.messages
    to1 = msgs[(msgs.src == 0) & (msgs.dst == 1)]
    in_burst = (to1.sent_at >= 1.0) & (to1.sent_at < 1.5)
    assert (to1.status[in_burst] == "lost").all() and in_burst.sum() == 500
    last = to1.sent_at == to1.sent_at.max()  # sent at the end, still travelling
    assert (to1.status[~in_burst & ~last] == "delivered").all()
    assert (to1.status[last] == "in_flight").all()
    assert res.metrics["messages_lost"] == 500
    s = res.states
    u1 = s[s.agent == 1].set_index("t").u
    u0 = s[s.agent == 0].set_index("t").u
    # last message before the burst: sent at 0.999, usable up to 1.099; the next one is sent
    # at 1.5 and arrives at 1.501
    assert (u1.loc[1.0:1.099] != 0).all()
    assert (u1.loc[1.1:1.5] == 0).all()
    assert (u1.loc[1.501:1.6] != 0).all()
    assert (u0.loc[1.1:1.5] != 0).all()
    x1 = s[s.agent == 1].set_index("t").x
    assert x1.loc[1.1:1.501].nunique() == 1  # held still, bit for bit
    stale = _burst(make, float("inf"), engine)
    u1_inf = stale.states[stale.states.agent == 1].set_index("t").u
    assert (u1_inf.loc[1.1:1.5] != 0).all()
    assert res.metrics["status"] == stale.metrics["status"] == "ok"


def test_outage_draws_leave_every_other_message_unchanged(make):
    """Messages sent in an outage still draw their delay and loss: the fates of all other
    messages are those of the same scenario without the outage."""
    base = {
        "network": {
            "delay": {"model": "uniform", "low": 0.0, "high": 0.01},
            "loss": {"model": "bernoulli", "p": 0.2},
        },
        "time": {"tf": 2.0},
    }
    plain = fd.simulate(make(base))
    jammed = make({**base, "network.outages": [[0.5, 0.7]]})
    out = fd.simulate(jammed).messages
    ref = plain.messages
    same = ["src", "dst", "seq", "sent_at"]
    pd.testing.assert_frame_equal(out[same], ref[same])  # the same messages are sent
    inside = (ref.sent_at >= 0.5) & (ref.sent_at < 0.7)
    assert inside.sum() > 0 and (out.status[inside] == "lost").all()
    # outside the outage: the same losses, and the same arrival instants (the delay draws)
    lost_ref, lost_out = ref.status == "lost", out.status == "lost"
    np.testing.assert_array_equal(lost_out[~inside], lost_ref[~inside])
    both = ~inside & ref.arrives_at.notna() & out.arrives_at.notna()
    assert both.sum() > 0.5 * len(ref)
    np.testing.assert_array_equal(out.arrives_at[both], ref.arrives_at[both])


def test_disagreement_is_the_same_whatever_the_row_order(make):
    """``disagreement`` takes a reshape on the engine's row layout and a groupby otherwise:
    both give max_i x_i − min_i x_i per logged t, computed here by hand."""
    from fwat_des.output.metrics import disagreement

    st = fd.simulate(make(time={"t0": 0.0, "tf": 1.0, "end": 1.0})).states
    by_hand = {t: g.x.max() - g.x.min() for t, g in st.groupby("t")}
    fast = disagreement(st)
    shuffled = disagreement(st.sample(frac=1.0, random_state=3))
    assert fast.index.name == shuffled.index.name == "t"
    pd.testing.assert_series_equal(fast, shuffled, check_exact=True)
    assert fast.to_dict() == by_hand
    uneven = disagreement(st.iloc[1:])  # one t with fewer rows: the groupby path
    assert uneven.iloc[0] == st[st.t == 0.0].x.iloc[1:].max() - st[st.t == 0.0].x.iloc[1:].min()
    assert uneven.iloc[1:].equals(fast.iloc[1:])


@pytest.mark.parametrize("engine", ["agents", "scalar", "vector"])
def test_a_run_makes_no_cyclic_garbage_as_it_goes(make, engine):
    """The engine pauses Python's cyclic collector during a run, which is only sound if a run
    makes no reference cycles per sample: what a collection finds right after a run must not
    grow with its length (10× the samples here: one cycle per agent-sample would leave 16 000),
    and the collector's state is given back as it was."""
    import gc

    from fwat_des.engine.simulation import Simulation

    def cycles_after(end: float) -> int:
        sc = make(
            {
                "agents.n": 8,
                "time.end": end,
                "network.delay": {"model": "uniform", "low": 0.0, "high": 0.002},
            },
            topology={"graphs": {"c": {"generator": "cycle"}}, "schedule": [[0.0, "c"]]},
        )
        gc.collect()
        gc.disable()
        try:
            sim = Simulation(sc, engine=engine)
            sim.run()
            found = gc.collect()  # with the run itself alive: only what it threw away
            del sim
            return found
        finally:
            gc.enable()

    short, long = cycles_after(0.2), cycles_after(2.0)
    assert long <= short + 50
    assert long < 1000
    assert gc.isenabled()
    gc.disable()
    try:
        fd.simulate(make({"time.end": 0.05}), engine=engine)
        assert not gc.isenabled()  # a caller's disabled collector stays disabled
    finally:
        gc.enable()
    # simulate pauses it for the set-up and the tables too, and gives it back on an error
    fd.simulate(make({"time.end": 0.05}), engine=engine)
    assert gc.isenabled()
    with pytest.raises(ValueError):
        fd.simulate(make({"time.end": 0.05}), engine="no such engine")
    assert gc.isenabled()
