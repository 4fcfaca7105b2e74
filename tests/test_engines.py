"""The three engines (``engine="agents"``, one agent's sample per process step; ``"scalar"``,
the cohort of an instant in one plain-Python pass; ``"vector"``, the cohort in one numpy pass)
give the same results bit for bit: states, messages (row order, statuses, times), events and
metrics — on hand-picked scenarios that reach every branch of the network and the laws, and on
random scenarios (Hypothesis). Each scenario runs on the agents engine and on every other
engine that runs it.

A difference here is a semantic difference between ``agent.py`` and ``scalar.py`` (same
network, ``network.py``) or ``cohort.py``/``network_vec.py``; the lock-step oracle
(``test_oracle.py``) holds for all three.
"""

from __future__ import annotations

import copy
import itertools
from typing import Any

import numpy as np
import pandas as pd
import pytest
from conftest import make_scenario
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import fwat_des as fd
from fwat_des.engine.cohorts import network_vec, schedule
from fwat_des.engine.simulation import Simulation
from fwat_des.model.engines import VECTOR_MIN_AGENTS, choose_engine, scalar_runs, vector_runs
from fwat_des.model.laws import make_law


def assert_same_results(sc) -> fd.Result:
    """``sc`` on the agents engine and on each other engine that runs it: identical results."""
    law = make_law(sc.protocol, sc.time.tf)
    engines = [e for e, runs in (("vector", vector_runs), ("scalar", scalar_runs)) if runs(law, sc)]
    assert engines, "no second engine runs this scenario: nothing is compared"
    a = fd.simulate(sc, engine="agents")
    ma = {k: v for k, v in a.metrics.items() if k != "wall_time_s"}
    for engine in engines:
        b = fd.simulate(sc, engine=engine)
        pd.testing.assert_frame_equal(a.states, b.states, check_exact=True)
        pd.testing.assert_frame_equal(a.messages, b.messages, check_exact=True)
        pd.testing.assert_frame_equal(a.events, b.events, check_exact=True)
        assert ma == {k: v for k, v in b.metrics.items() if k != "wall_time_s"}, engine
    return a


RR = {"g": {"generator": "random_regular", "d": 4, "seed": 3}, "h": {"generator": "cycle"}}
DENSE = {"k": {"generator": "complete"}, "e": {"generator": "erdos_renyi", "p": 0.5, "seed": 2}}
UNIFORM_300MS = {"model": "uniform", "low": 0.0, "high": 0.3}

CASES: dict[str, dict[str, Any]] = {
    "example1-ideal": {},
    "example1-delay-loss-drop": {
        "network": {"delay": UNIFORM_300MS, "loss": {"model": "bernoulli", "p": 0.2}},
        "time": {"tf": 2.0},
    },
    "example1-deliver-policy": {
        "network": {"delay": UNIFORM_300MS, "on_link_removed": "deliver"},
        "time": {"tf": 2.0},
    },
    "switching-ge-overrides-max-age": {
        "agents": {"n": 30, "x0": {"uniform": [0, 1]}},
        "topology": {
            "graphs": RR,
            "schedule": [[0.0, "g"], [0.3, "h"], [0.6, "g"]],
            "empty_intervals": [[0.2, 0.25]],
        },
        "network": {
            "delay": {"model": "exponential", "mean": 0.002, "offset": 0.0005},
            "loss": {"model": "gilbert_elliott", "p_gb": 0.1, "p_bg": 0.3},
            "links": [
                {"src": 0, "dst": 1, "delay": {"model": "constant", "value": 0.01}},
                {"src": 2, "dst": 3, "loss": {"model": "bernoulli", "p": 0.5}},
                {"src": 3, "dst": 2, "loss": {"model": "none"}},
            ],
            "max_age": 0.004,
        },
        "time": {"tf": 1.0},
        "protocol": {"law": "fwat", "eta": 1.0, "guard": {"gain_cap": 20.0}},
    },
    # degrees up to 19: numpy's pairwise summation would differ from agent.py's sums here
    "dense-graphs-sums-in-neighbour-order": {
        "agents": {"n": 20, "x0": {"uniform": [0, 1]}},
        "topology": {"graphs": DENSE, "cycle": {"period": 0.1, "order": ["k", "e"]}},
        "network": {"delay": {"model": "uniform", "low": 0.0, "high": 0.003}},
        "time": {"tf": 0.5},
        "protocol": {"law": "fwat", "eta": 0.5, "guard": {"gain_cap": 10.0}},
    },
    "messages-sensing-noise-lognormal-pal": {
        "agents": {"n": 20, "x0": {"uniform": [0, 1]}},
        "topology": {"graphs": RR, "schedule": [[0.0, "g"]]},
        "sensing": {"mode": "messages", "noise": 0.01},
        "network": {"delay": {"model": "lognormal", "median": 0.001, "sigma": 0.5}},
        "time": {"tf": 0.5},
        "protocol": {"law": "pal", "eta": 1.0},
    },
    "local-noise": {"sensing": {"mode": "local", "noise": 0.01}, "time": {"tf": 1.0}},
    # an ideal network (zero delay, no loss): its blocks are delivered as sent, read through
    # the held payloads by the scalar engine's general step
    "ideal-messages-sensing-noise-pal": {
        "sensing": {"mode": "messages", "noise": 0.01},
        "protocol": {"law": "pal", "eta": 1.0},
        "time": {"tf": 1.0},
    },
    "ideal-max-age": {"network": {"max_age": 0.004}, "time": {"tf": 1.0}},
    "pt-linear": {"protocol": {"law": "pt-linear", "kappa": 2.0}, "time": {"tf": 1.0}},
    "linear-constant-delay-loss": {
        "protocol": {"law": "linear", "k": 2.0},
        "time": {"tf": 1.0},
        "network": {
            "delay": {"model": "constant", "value": 0.002},
            "loss": {"model": "bernoulli", "p": 0.3},
        },
    },
    "random-offsets-jitter": {
        "sampling": {"period": 1e-3, "offsets": "random", "jitter": 1e-4},
        "time": {"tf": 1.0},
        "network": {"delay": {"model": "uniform", "low": 0.0, "high": 0.002}},
    },
    "listed-offsets-t0": {
        "sampling": {"period": 1e-3, "offsets": [0.0, 0.0, 5e-4, 5e-4]},
        "time": {"t0": 0.25, "tf": 1.0},
        "topology": {"graphs": {"c": {"generator": "complete"}}, "schedule": [[0.25, "c"]]},
    },
    "diverges": {"agents": {"n": 4, "x0": [0.0, 10.0, 30.0, 5.0]}},
    # stopped with messages in flight, some of them due before the end of their block
    "diverges-delay-loss": {
        "agents": {"n": 4, "x0": [0.0, 10.0, 30.0, 5.0]},
        "network": {
            "delay": {"model": "uniform", "low": 0.0, "high": 0.005},
            "loss": {"model": "bernoulli", "p": 0.2},
        },
    },
    "guards": {
        "protocol": {
            "law": "fwat",
            "eta": 3.0,
            "guard": {"freeze_before": 0.01, "input_limit": 2.0},
        },
        "time": {"tf": 1.0},
        "agents": {"n": 4, "x0": [0.0, 10.0, 30.0, 5.0]},
    },
    "messages-table-off": {
        "log": {"messages": False},
        "network": {"delay": UNIFORM_300MS},
        "time": {"tf": 1.0},
    },
    # the sign-power laws: the vector engine reads their relative measurements one by one
    "finite-time-delay-loss": {
        "protocol": {"law": "finite-time", "k": 1.0, "alpha": 0.5},
        "time": {"tf": 1.0},
        "network": {"delay": UNIFORM_300MS, "loss": {"model": "bernoulli", "p": 0.2}},
    },
    "fixed-time-by-messages-jitter": {
        "protocol": {"law": "fixed-time", "a": 1.0, "b": 0.5, "mu": 0.5, "nu": 1.5},
        "sensing": {"mode": "messages"},
        "sampling": {"period": 1e-3, "jitter": 1e-4},
        "network": {"delay": {"model": "exponential", "mean": 0.004}},
        "time": {"tf": 1.0},
    },
    "finite-time-offsets-noise-switching": {
        "agents": {"n": 30, "x0": {"uniform": [0, 1]}},
        "protocol": {"law": "finite-time", "k": 2.0, "alpha": 0.3},
        "topology": {"graphs": RR, "schedule": [[0.0, "g"], [0.3, "h"]]},
        "sampling": {"period": 1e-3, "offsets": "random"},
        "sensing": {"noise": 0.01},
        "time": {"tf": 0.6},
    },
    # no neighbours for 5 ms, then |x_j − x_i|^30 overflows (states within log.blowup): the
    # input is NaN, the run diverges there
    "fixed-time-overflows": {
        "agents": {"n": 20, "x0": {"uniform": [0.0, 1e11]}},
        "protocol": {"law": "fixed-time", "a": 1.0, "b": 1.0, "mu": 0.5, "nu": 30.0},
        "topology": {"graphs": RR, "schedule": [[0.0, "g"]], "empty_intervals": [[0.0, 0.005]]},
        "time": {"tf": 0.1},
    },
    # tf and end between samples: their rows are the log process's, the others the step's
    "log-rows-off-the-sample-grid": {
        "time": {"tf": 0.9995, "end": 1.0015},
        "log": {"every": 7},
        "network": {"delay": {"model": "uniform", "low": 0.0, "high": 0.002}},
    },
    "delay-beyond-the-horizon": {
        "network": {"delay": {"model": "constant", "value": 5.0}},
        "time": {"tf": 1.0},
    },
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_engines_agree_bit_for_bit(case):
    res = assert_same_results(make_scenario(**CASES[case]))
    assert len(res.states) > 0


def test_the_cases_reach_what_they_are_named_for():
    """The equivalence above is only worth what the scenarios exercise."""
    results = {
        c: assert_same_results(make_scenario(**CASES[c]))
        for c in ("example1-delay-loss-drop", "example1-deliver-policy", "diverges")
        + ("diverges-delay-loss", "fixed-time-overflows")
    }
    m = {c: r.metrics for c, r in results.items()}
    assert m["example1-delay-loss-drop"]["messages_stale"] > 0
    assert m["example1-delay-loss-drop"]["messages_link_down"] > 0
    assert m["example1-delay-loss-drop"]["messages_lost"] > 0
    assert m["example1-deliver-policy"]["messages_link_down"] == 0
    assert m["diverges"]["status"] == "diverged"
    assert m["diverges-delay-loss"]["status"] == "diverged"
    assert m["diverges-delay-loss"]["messages_in_flight"] > 0
    assert m["fixed-time-overflows"]["status"] == "diverged"
    assert m["fixed-time-overflows"]["diverged_at"] == 0.005
    assert "input u = nan" in results["fixed-time-overflows"].events.detail.iloc[-1]


@pytest.mark.parametrize("engine", ["agents", "scalar", "vector"])
def test_progress_is_called_at_each_log_row_in_order(engine):
    """Each engine reports every row it logs, once, in time order: in a synchronous run the
    cohort engines' steps write the rows at sample instants, the log process the rest."""
    sc = make_scenario(**CASES["log-rows-off-the-sample-grid"])
    seen: list[float] = []
    res = fd.simulate(sc, engine=engine, progress=seen.append)
    logged = sorted(set(res.states.t))
    assert seen == logged
    assert 0.9995 in logged and 1.0015 in logged and 0.007 in logged


def test_the_cases_run_both_of_the_scalar_engines_steps():
    """``fwat`` with exact sensing in a synchronous run takes the fused ``step_fwat``; noise,
    sensing by messages, ``max_age``, the other laws and partial cohorts take ``step``."""

    def step(case: str) -> str:
        return Simulation(make_scenario(**CASES[case]), engine="scalar").cohorts.step.__name__

    fused = ["example1-ideal", "example1-delay-loss-drop", "example1-deliver-policy", "guards"]
    fused += ["diverges", "diverges-delay-loss", "messages-table-off", "delay-beyond-the-horizon"]
    assert {c: step(c) for c in fused} == dict.fromkeys(fused, "step_fwat")
    plain = ["switching-ge-overrides-max-age", "local-noise", "pt-linear", "random-offsets-jitter"]
    plain += ["messages-sensing-noise-lognormal-pal", "finite-time-delay-loss"]
    assert {c: step(c) for c in plain} == dict.fromkeys(plain, "step")


@pytest.mark.parametrize("engine", ["scalar", "vector"])
@pytest.mark.parametrize(
    "case",
    ["example1-ideal", "diverges", "ideal-no-log-short-blocks", "ideal-messages-sensing-noise-pal"],
)
def test_an_ideal_networks_blocks_are_the_general_ones(monkeypatch, engine, case):
    """With zero delays, no loss and no outage a block's messages are delivered as they are
    sent (``Schedule._deliver_as_sent``, no fates, no messages in flight): each block's hold
    changes read by read, its arrivals' verdicts and the whole results are those of the
    general block (``_send``, ``_arrive``, ``_hold_changes``) on the same run, where the
    scalar engine's ``step_fwat`` reads the held payloads, not the senders' own — through
    topology switches that drop (Example 1), a divergence that unsends a block's last
    instants, one-instant blocks without a message table, and sensing by messages (both
    phases' reads through the held payloads, on either block)."""
    from fwat_des.engine.cohorts.banks import LinkBanks

    sc = make_scenario(
        **(CASES[case] if case in CASES else {"log": {"messages": False}, "time": {"tf": 1.0}})
    )
    if case == "ideal-no-log-short-blocks":
        monkeypatch.setattr(schedule.Schedule, "BLOCK_MESSAGES", 1)
        monkeypatch.setattr(schedule.Schedule, "BLOCK_MESSAGES_MAX", 1)
    runs: dict[bool, tuple[list[Any], fd.Result]] = {}
    block = schedule.Schedule._block

    def spy(self):
        block(self)
        ends = [0, *self.upd_end]
        by_read = [
            sorted(zip(self.upd_link[a:b].tolist(), self.upd_sent[a:b].tolist(), strict=True))
            for a, b in itertools.pairwise(ends)
        ]
        ids, arr, delivered = self.verdicts
        order = np.argsort(ids)
        blocks.append((by_read, ids[order].tolist(), arr[order].tolist(), delivered.tolist()))

    monkeypatch.setattr(schedule.Schedule, "_block", spy)
    deliver = schedule.Schedule._deliver_as_sent
    taken: list[bool] = []

    def spy_deliver(self, *args):
        taken.append(True)
        return deliver(self, *args)

    monkeypatch.setattr(schedule.Schedule, "_deliver_as_sent", spy_deliver)
    for ideal in (True, False):
        blocks: list[Any] = []
        taken.clear()
        with monkeypatch.context() as m:
            if not ideal:
                m.setattr(LinkBanks, "ideal", property(lambda self: False))
            res = fd.simulate(sc, engine=engine)
        assert bool(taken) == ideal
        runs[ideal] = (blocks, res)
    (fast, a), (general, b) = runs[True], runs[False]
    assert fast == general and len(fast) > (case != "diverges")  # (that one stops in its first)
    pd.testing.assert_frame_equal(a.states, b.states, check_exact=True)
    pd.testing.assert_frame_equal(a.messages, b.messages, check_exact=True)
    drop = ("wall_time_s",)
    assert {k: v for k, v in a.metrics.items() if k not in drop} == {
        k: v for k, v in b.metrics.items() if k not in drop
    }
    assert (a.metrics["status"] == "diverged") == (case == "diverges")


@pytest.mark.parametrize("most", [None, 1])  # 16 instants a block; one (as at 10⁵ agents)
@pytest.mark.parametrize(
    "case", ["example1-delay-loss-drop", "switching-ge-overrides-max-age", "diverges-delay-loss"]
)
def test_short_blocks_give_the_same_results(monkeypatch, case, most):
    """The scalar and vector engines' network worked out 16 instants at a time, or one (many
    more block edges, messages arriving blocks after they were sent, their payloads carried
    from block to block): still the agents engine's."""
    monkeypatch.setattr(schedule.Schedule, "BLOCK_MESSAGES", 1)
    blocks: list[tuple[str, int]] = []
    block = schedule.Schedule._block

    def spy(self):
        block(self)
        blocks.append((type(self).__name__, self.k1 - self.k0))

    monkeypatch.setattr(schedule.Schedule, "_block", spy)
    if most is not None:
        monkeypatch.setattr(schedule.Schedule, "BLOCK_MESSAGES_MAX", most)
    sc = make_scenario(**CASES[case])
    assert_same_results(sc)
    fronts = {name for name, _ in blocks}
    assert fronts == {"ScheduledNetwork", "ScheduledVectorNetwork"}, fronts
    if most is not None:
        assert {size for _, size in blocks} == {1}


def test_wide_arrival_spread_takes_the_one_by_one_path(monkeypatch):
    """Messages due together whose arrival times are too far apart to offset in int64 are
    ordered one by one; forced here, with the same results."""
    calls = []
    slow = network_vec._arrival_order_slow

    def spy(*args):
        calls.append(1)
        return slow(*args)

    monkeypatch.setattr(network_vec, "_arrival_order_slow", spy)
    monkeypatch.setattr(network_vec, "OFFSET_LIMIT", 0)
    assert_same_results(make_scenario(**CASES["example1-delay-loss-drop"]))
    assert calls


# ---------------------------------------------------------------------------------------------
# random scenarios

GRAPHS = {
    "ring": {"generator": "cycle"},
    "path": {"generator": "path"},
    "star": {"generator": "star"},
    "full": {"generator": "complete"},
    "er": {"generator": "erdos_renyi", "p": 0.4, "seed": 1},
}
DELAYS = [
    {"model": "constant", "value": 0.0},
    {"model": "constant", "value": 0.003},
    {"model": "uniform", "low": 0.0, "high": 0.004},
    {"model": "exponential", "mean": 0.002},
    {"model": "lognormal", "median": 0.002, "sigma": 0.7, "offset": 0.001},
]
LOSSES = [
    {"model": "none"},
    {"model": "bernoulli", "p": 0.3},
    {"model": "gilbert_elliott", "p_gb": 0.2, "p_bg": 0.4, "loss_good": 0.05},
]
LAWS = [
    {"law": "fwat", "eta": 0.5, "guard": {"gain_cap": 20.0}},
    {"law": "fwat", "eta": 2.0},
    {"law": "pal", "eta": 1.0},
    {"law": "pt-linear", "kappa": 1.0, "guard": {"input_limit": 1.0}},
    {"law": "linear", "k": 3.0},
    {"law": "finite-time", "k": 1.0, "alpha": 0.6},
    {"law": "fixed-time", "a": 1.0, "b": 0.5, "mu": 0.5, "nu": 1.5},
]


def draw_sections(draw, n: int) -> dict[str, Any]:
    """A random scenario's sampling, sensing, topology (switching, empty intervals), network
    (per-link overrides included) and log sections, for ``n`` agents; 0.12 s long."""
    names = draw(st.lists(st.sampled_from(sorted(GRAPHS)), min_size=1, max_size=3))
    times = sorted(draw(st.sets(st.integers(1, 9), max_size=len(names) - 1)))
    schedule = [[0.0, names[0]]] + [[t / 100, g] for t, g in zip(times, names[1:], strict=False)]
    empty = draw(st.lists(st.integers(0, 9), max_size=2, unique=True))
    links = []
    for _ in range(draw(st.integers(0, 2))):
        src, dst = draw(st.integers(0, n - 1)), draw(st.integers(0, n - 1))
        if src != dst and (src, dst) not in [(lk["src"], lk["dst"]) for lk in links]:
            links.append({"src": src, "dst": dst, "loss": draw(st.sampled_from(LOSSES))})
    return {
        "seed": draw(st.integers(0, 2**32)),
        "time": {"t0": 0.0, "tf": 0.1, "end": 0.12},
        "sampling": {
            "period": draw(st.sampled_from([1e-3, 2.5e-3])),
            "offsets": draw(st.sampled_from(["zero", "zero", "random"])),
            "jitter": draw(st.sampled_from([0.0, 2e-4])),
        },
        "sensing": {
            "mode": draw(st.sampled_from(["local", "messages"])),
            "noise": draw(st.sampled_from([0.0, 0.01])),
        },
        "topology": {
            "graphs": {g: GRAPHS[g] for g in set(names)},
            "schedule": schedule,
            "empty_intervals": [[e / 100, e / 100 + 0.005] for e in sorted(empty)],
        },
        "network": {
            "delay": draw(st.sampled_from(DELAYS)),
            "loss": draw(st.sampled_from(LOSSES)),
            "on_link_removed": draw(st.sampled_from(["drop", "deliver"])),
            "max_age": draw(st.sampled_from([float("inf"), 0.003])),
            "links": links,
        },
        "log": {"every": draw(st.sampled_from([1, 7])), "messages": draw(st.booleans())},
    }


@st.composite
def scenarios(draw) -> dict[str, Any]:
    n = draw(st.integers(1, 12))
    return draw_sections(draw, n) | {
        "agents": {"n": n, "x0": {"uniform": [0.0, draw(st.sampled_from([1.0, 5.0]))]}},
        "protocol": copy.deepcopy(draw(st.sampled_from(LAWS))),
    }


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenarios())
def test_engines_agree_on_random_scenarios(d):
    assert_same_results(fd.load_scenario(d, warn=False))


# ---------------------------------------------------------------------------------------------
# which engine runs what


def _choice(engine="auto", **sections):
    sc = make_scenario(**sections)
    return choose_engine(sc, make_law(sc.protocol, sc.time.tf), engine)


def test_auto_takes_the_vector_engine_for_synchronous_networks_of_enough_agents():
    many = {"agents": {"n": VECTOR_MIN_AGENTS, "x0": {"uniform": [0, 1]}}}
    ring = {"graphs": {"r": {"generator": "cycle"}}, "schedule": [[0.0, "r"]]}
    assert _choice(**many, topology=ring) == "vector"
    assert _choice() == "scalar"  # Example 1: 4 agents
    assert _choice(**many, topology=ring, sampling={"period": 1e-3, "jitter": 1e-5}) == "agents"
    assert _choice(sampling={"period": 1e-3, "offsets": "random"}) == "agents"
    assert _choice("vector") == "vector"
    assert _choice("agents") == "agents"


def test_the_vector_engine_refuses_what_it_does_not_run(input_only):
    mine = {"law": "test-input-only"}
    with pytest.raises(ValueError, match="law 'test-input-only' has no vectorised form"):
        _choice("vector", protocol=mine)
    many = {"n": 40, "x0": {"uniform": [0, 1]}}
    assert _choice(protocol=mine, agents=many) == "scalar"
    offsets = {"period": 1e-3, "offsets": "random"}
    assert _choice(protocol=mine, agents={**many, "n": 64}, sampling=offsets) == "agents"
    with pytest.raises(ValueError, match="engine must be one of"):
        _choice("fast")


def test_vector_engine_runs_are_reproducible():
    sc = make_scenario(**CASES["switching-ge-overrides-max-age"])
    a, b = fd.simulate(sc, engine="vector"), fd.simulate(sc, engine="vector")
    pd.testing.assert_frame_equal(a.messages, b.messages, check_exact=True)
    assert np.array_equal(a.states.x.to_numpy(), b.states.x.to_numpy())


@pytest.mark.parametrize("engine", ["vector", "scalar"])
def test_a_synchronous_runs_followers_resume_at_every_instant_of_their_clocks(monkeypatch, engine):
    """In a synchronous run agents 0 … n − 2 only wait (the last agent steps them all), so no
    table would show a follower that missed an instant or sampled past the end: each one's
    resumes are checked against its clock's instants directly."""
    from fwat_des.engine.cohorts import base

    resumes: list[list[int]] = []
    waiting = base._waiting

    def spy(times, samples, new_sample):
        mine: list[int] = []
        resumes.append(mine)
        for ev in waiting(times, samples, new_sample):
            yield ev
            mine.append(ev.env.now)

    monkeypatch.setattr(base, "_waiting", spy)
    sc = make_scenario(**CASES["example1-delay-loss-drop"])
    sim = Simulation(sc, engine=engine)
    sim.run()
    n = sc.agents.n
    assert sim.synchronous and len(resumes) == n - 1
    want = list(range(sim.t0_ns, sim.end_ns + 1, sim.h_ns))
    assert len(want) > 100 and all(list(sim.clocks.times(i)) == want for i in range(n))
    assert all(got == want for got in resumes)
