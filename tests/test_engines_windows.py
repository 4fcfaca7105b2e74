"""The vector engine with unsynchronised clocks works out a window of samples at a time, in
dependency levels (``engine/cohorts/vector_async.py``, its network ``network_async.py``). Its
results are the agents engine's bit for bit — states, messages (rows, order, statuses), events,
metrics — on scenarios that reach what the windows must get right: samples of one instant in
the per-agent engine's order (equal offsets), zero-delay messages within an instant, messages
overtaking each other and outliving their window, an agent sampling twice in a window (jitter,
windows shorter than a period), topology switches and empty intervals under both removal
policies, outages, ``max_age``, sensing by messages and with noise, the guards, and a run that
diverges inside a window; for single and double integrators and for unicycle formations (whose
headings are integrated at each window's close). (``tests/test_engines.py``'s and
``tests/test_engines_second.py``'s random scenarios run the windows too.)
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from conftest import make_scenario
from test_engines import assert_same_results

from fwat_des.engine.cohorts import vector2_async, vector_async
from fwat_des.engine.cohorts.vector_async import WindowCohorts
from fwat_des.engine.simulation import Simulation
from fwat_des.model.engines import WINDOW_MIN_AGENTS, choose_engine, why_engine, windowed
from fwat_des.model.laws import FwAT, make_law

N = WINDOW_MIN_AGENTS + 16
RR = {"g": {"generator": "random_regular", "d": 4, "seed": 5}}


def _sections(**over: Any) -> dict[str, Any]:
    d: dict[str, Any] = {
        "agents": {"n": N, "x0": {"uniform": [0.0, 1.0]}},
        "time": {"t0": 0.0, "tf": 0.05, "end": 0.06},
        "sampling": {"period": 1e-3, "offsets": "random"},
        "topology": {"graphs": RR, "schedule": [[0.0, "g"]]},
        "network": {
            "delay": {"model": "uniform", "low": 0.0, "high": 0.0025},
            "loss": {"model": "bernoulli", "p": 0.2},
        },
        "log": {"every": 3, "messages": True},
    }
    for key, value in over.items():
        d[key] = value
    return d


SWITCHING = {
    "graphs": RR | {"c": {"generator": "cycle"}},
    "schedule": [[0.0, "g"], [0.013, "c"], [0.031, "g"]],
    "empty_intervals": [[0.02, 0.024]],
}
EQUAL_OFFSETS = [0.0, 0.0, 2.5e-4, 2.5e-4, 5e-4] * (N // 5) + [0.0] * (N % 5)

CASES: dict[str, dict[str, Any]] = {
    "offsets-delay-loss": {},
    "jitter": {"sampling": {"period": 1e-3, "offsets": "random", "jitter": 3e-4}},
    "equal-offsets-zero-delay-by-messages": {
        "sampling": {"period": 1e-3, "offsets": EQUAL_OFFSETS},
        "network": {"loss": {"model": "bernoulli", "p": 0.1}},
        "sensing": {"mode": "messages", "noise": 0.01},
    },
    # equal offsets moved by ±1 ns: ties at most instants, in orders other than the agents'
    "ties-in-their-processes-order": {
        "sampling": {"period": 1e-3, "offsets": EQUAL_OFFSETS, "jitter": 1e-9},
    },
    "switching-drop-max-age-outage": {
        "topology": SWITCHING,
        "network": {
            "delay": {"model": "exponential", "mean": 0.002},
            "max_age": 0.003,
            "outages": [[0.04, 0.045]],
        },
    },
    "switching-deliver-gilbert-elliott": {
        "topology": SWITCHING,
        "network": {
            "delay": {"model": "uniform", "low": 0.0, "high": 0.004},
            "loss": {"model": "gilbert_elliott", "p_gb": 0.1, "p_bg": 0.3},
            "on_link_removed": "deliver",
        },
    },
    # jitter: links send different numbers of messages in a window, drawn in one call from
    # the banks, here with some links in banks of their own (delay and loss)
    "jitter-links-of-their-own": {
        "sampling": {"period": 1e-3, "offsets": "random", "jitter": 3e-4},
        "topology": {"graphs": {"c": {"generator": "cycle"}}, "schedule": [[0.0, "c"]]},
        "network": {
            "delay": {"model": "uniform", "low": 0.0, "high": 0.0025},
            "loss": {"model": "bernoulli", "p": 0.2},
            "links": [
                {"src": 0, "dst": 1, "delay": {"model": "uniform", "low": 0.0, "high": 0.001}},
                {"src": 1, "dst": 0, "delay": {"model": "uniform", "low": 0.0, "high": 0.001}},
                {"src": 5, "dst": 6, "loss": {"model": "bernoulli", "p": 0.6}},
            ],
        },
    },
    "pal-guards": {
        "protocol": {
            "law": "pal",
            "eta": 1.0,
            "guard": {"freeze_before": 0.01, "input_limit": 2.0},
        },
    },
    "pt-linear-noise": {
        "protocol": {"law": "pt-linear", "kappa": 1.0},
        "sensing": {"noise": 0.05},
    },
    "linear-log-every-sample": {"protocol": {"law": "linear", "k": 3.0}, "log": {"every": 1}},
    # the sign-power laws read each relative measurement (Law.uses_rel)
    "finite-time-jitter-by-messages-noise": {
        "protocol": {"law": "finite-time", "k": 1.0, "alpha": 0.5},
        "sampling": {"period": 1e-3, "offsets": "random", "jitter": 3e-4},
        "sensing": {"mode": "messages", "noise": 0.01},
        "network": {"delay": {"model": "uniform", "low": 0.0, "high": 0.0025}, "max_age": 0.003},
    },
    "fixed-time-switching": {
        "protocol": {"law": "fixed-time", "a": 1.0, "b": 0.5, "mu": 0.5, "nu": 1.5},
        "topology": SWITCHING,
    },
    "diverges-inside-a-window": {
        "agents": {"n": N, "x0": {"uniform": [0.0, 60.0]}},
        "log": {"every": 10, "messages": True, "blowup": 1e4},
    },
}


# double integrators under fwat-double (the windows of engine/cohorts/vector2_async.py)
DOUBLE = {
    "n": N,
    "dynamics": "double",
    "x0": {"uniform": [0.0, 0.2]},
    "v0": {"uniform": [-0.1, 0.1]},
}
FWAT2 = {"law": "fwat-double", "eta": 2.0, "eta2": 2.0, "t1": 0.02, "guard": {"gain_cap": 40.0}}
CASES |= {
    "double-offsets-delay-loss": {"agents": DOUBLE, "protocol": FWAT2},
    "double-jitter-switching-deliver": {
        "agents": DOUBLE,
        "protocol": FWAT2,
        "sampling": {"period": 1e-3, "offsets": "random", "jitter": 3e-4},
        "topology": SWITCHING,
        "network": {
            "delay": {"model": "uniform", "low": 0.0, "high": 0.004},
            "on_link_removed": "deliver",
            "max_age": 0.003,
        },
    },
    "double-ties-by-messages-noise": {
        "agents": DOUBLE,
        "protocol": FWAT2 | {"guard": {"gain_cap": 40.0, "input_limit": 5.0}},
        "sampling": {"period": 1e-3, "offsets": EQUAL_OFFSETS, "jitter": 1e-9},
        "sensing": {"mode": "messages", "noise": 0.01},
    },
    "double-diverges-inside-a-window": {
        "agents": DOUBLE | {"x0": {"uniform": [0.0, 30.0]}},
        "protocol": FWAT2 | {"guard": {}},
        "log": {"every": 10, "messages": True, "blowup": 1e4},
    },
}


# unicycles forming a ring under fwat-double: the hands in the same windows, each heading
# integrated at the window's close through the samples the agent keeps
UNICYCLE = {
    "n": N,
    "dynamics": "unicycle",
    "position0": {"uniform": [0.0, 0.2]},
    "heading0": [2 * math.pi * ((k * 0.618034) % 1.0) for k in range(N)],
    "hand_length": 0.1,
    "offsets": [
        [0.1 * math.cos(2 * math.pi * k / N), 0.1 * math.sin(2 * math.pi * k / N)] for k in range(N)
    ],
}
FWAT2_LIMITED = FWAT2 | {"guard": {"gain_cap": 40.0, "input_limit": 5.0}}  # (unguarded: u = ∞)
CASES |= {
    "unicycle-offsets-delay-loss": {
        "agents": UNICYCLE,
        "protocol": FWAT2_LIMITED,
        "log": {"every": 10, "messages": True},
    },
    "unicycle-jitter-switching-by-messages": {
        "agents": UNICYCLE,
        "protocol": FWAT2_LIMITED,
        "sampling": {"period": 1e-3, "offsets": "random", "jitter": 3e-4},
        "topology": SWITCHING,
        "sensing": {"mode": "messages", "noise": 0.01},
    },
    # robot 0 spins at 2·10⁵ rad/s with its hand 1 µm out: over the substep cap between two
    # samples, its heading NaN from its first sample on, the run diverged at the next log row
    "unicycle-spins-past-the-substep-cap": {
        "agents": UNICYCLE | {"omega0": [2e5] + [0.0] * (N - 1), "hand_length": 1e-6},
        "protocol": FWAT2_LIMITED,
        "log": {"every": 7, "messages": True},
    },
    # hands driven out at 1–2 m/s: one passes log.blowup between two log rows
    "unicycle-diverges-inside-a-window": {
        "agents": UNICYCLE | {"v0": {"uniform": [1.0, 2.0]}},
        "protocol": FWAT2_LIMITED,
        "log": {"every": 10, "messages": True, "blowup": 0.35},
    },
}


def _scenario(case: str):
    return make_scenario(**_sections(**CASES[case]))


@pytest.mark.parametrize("case", sorted(CASES))
def test_the_windows_give_the_agents_engines_results(case):
    sc = _scenario(case)
    second = case.startswith(("double", "unicycle"))
    windows = vector2_async.SecondOrderWindowCohorts if second else WindowCohorts
    assert type(Simulation(sc).cohorts) is windows  # (what is compared)
    assert_same_results(sc)


def test_the_cases_reach_what_they_are_named_for():
    diverged = assert_same_results(_scenario("diverges-inside-a-window"))
    assert diverged.metrics["status"] == "diverged"
    # it stopped between two log rows, that is inside a window
    stop = diverged.metrics["diverged_at"]
    assert round(stop * 1e3) % 10 != 0 and diverged.metrics["messages_in_flight"] > 0
    second = assert_same_results(_scenario("double-diverges-inside-a-window"))
    assert second.metrics["status"] == "diverged"
    assert round(second.metrics["diverged_at"] * 1e3) % 10 != 0
    hands = assert_same_results(_scenario("unicycle-diverges-inside-a-window"))
    assert hands.metrics["status"] == "diverged"
    assert round(hands.metrics["diverged_at"] * 1e3) % 10 != 0
    spins = assert_same_results(_scenario("unicycle-spins-past-the-substep-cap"))
    assert spins.metrics["diverged_at"] == 0.007  # (the first log row after t0)
    assert "non-finite or blown-up px, py, theta" in spins.events.detail.iloc[-1]
    # the headings turn between log rows, each integrated through several samples a window
    turning = assert_same_results(_scenario("unicycle-offsets-delay-loss")).states
    assert turning.groupby("agent").theta.diff().abs().max() > 1e-3
    res = assert_same_results(_scenario("switching-deliver-gilbert-elliott"))
    assert res.metrics["messages_stale"] > 0  # (messages overtook each other)
    msgs = assert_same_results(_scenario("equal-offsets-zero-delay-by-messages")).messages
    at_once = msgs[(msgs.arrives_at == msgs.sent_at) & (msgs.status == "delivered")]
    assert at_once.groupby("sent_at").src.nunique().max() > 1  # (several senders an instant)
    msgs = assert_same_results(_scenario("ties-in-their-processes-order")).messages
    first = msgs.drop_duplicates(["sent_at", "src"])  # (each sender's first row, in row order)
    assert (first.groupby("sent_at").src.diff() < 0).any()  # (a higher index sent first)


@pytest.mark.parametrize(
    "case",
    ["jitter", "switching-drop-max-age-outage", "diverges-inside-a-window"]
    + ["double-jitter-switching-deliver", "double-diverges-inside-a-window"]
    + ["unicycle-jitter-switching-by-messages", "unicycle-diverges-inside-a-window"],
)
def test_windows_shorter_than_a_period_give_the_same_results(monkeypatch, case):
    """Windows of a few samples: periods cut anywhere, agents that sample in one window and
    not the next, an agent twice in a window (jitter)."""
    monkeypatch.setattr(vector_async.WindowCohorts, "WINDOW_SAMPLES", 7)
    assert_same_results(_scenario(case))


def test_auto_takes_the_windows_from_enough_agents_for_the_laws_with_inputs_at():
    def choice(n: int, engine: str = "auto", law=None, **sampling):
        sc = make_scenario(**_sections(agents={"n": n, "x0": {"uniform": [0, 1]}}))
        sc = sc.model_copy(update={"sampling": sc.sampling.model_copy(update=sampling)})
        return choose_engine(sc, law or make_law(sc.protocol, sc.time.tf), engine), sc

    assert choice(WINDOW_MIN_AGENTS)[0] == "vector"
    assert choice(WINDOW_MIN_AGENTS - 1)[0] == "agents"
    assert choice(WINDOW_MIN_AGENTS, offsets="zero", jitter=1e-4)[0] == "vector"
    formation = _scenario("unicycle-offsets-delay-loss")  # (N ≥ WINDOW_MIN_AGENTS unicycles)
    law2 = make_law(formation.protocol, formation.time.tf)
    assert choose_engine(formation, law2, "auto") == "vector" and windowed(formation, law2)
    assert why_engine(formation, law2).startswith("engine: vector (unsynchronised clocks")

    class OwnInput(FwAT):  # a user's law: its own input and inputs, no inputs_at
        def input(self, t_ns, s, rel, received):
            return super().input(t_ns, s, rel, received)

        def inputs(self, t_ns, s, es, count, ok, esj):
            return super().inputs(t_ns, s, es, count, ok, esj)

    engine, sc = choice(WINDOW_MIN_AGENTS)
    law = OwnInput(sc.protocol, sc.time.tf)
    assert law.has_inputs and not law.has_inputs_at and not windowed(sc, law)
    assert choice(WINDOW_MIN_AGENTS, law=law)[0] == "agents"
    assert choice(WINDOW_MIN_AGENTS, "vector", law=law)[0] == "vector"  # (instant by instant)


def test_window_runs_are_reproducible():
    sc = _scenario("jitter")
    a, b = Simulation(sc), Simulation(sc)
    a.run()
    b.run()
    assert np.array_equal(a.dynamics.x, b.dynamics.x)
    assert a.network.counts() == b.network.counts()


@pytest.mark.parametrize("window_samples", [None, N // 4])
def test_every_agent_waits_on_the_windows_and_the_clocks_let_blocks_go(monkeypatch, window_samples):
    """A window works out every agent's samples in it when it opens, so each agent's process
    waits on one event, shared by all, that succeeds as each window ending at a log row (or
    the end) closes: each agent yields that event once a row, and the run's event heap holds
    a few entries a window, not one a sample (80 agents × 61 samples, 21 rows). Windows cut
    short by their size (``N // 4``: a quarter of a period each) wake nobody. The jittered
    clocks, read by the windows alone, let a block of instants go once the windows are past
    it: with blocks of 8 samples, never more than the two a window can span are held (they
    were kept for the agents' processes to read before), and the results are still the
    agents engine's."""
    from fwat_des.engine import clocks
    from fwat_des.engine.cohorts import base

    monkeypatch.setattr(clocks, "JITTER_BLOCK", 8)
    if window_samples is not None:
        monkeypatch.setattr(WindowCohorts, "WINDOW_SAMPLES", window_samples)
    sc = make_scenario(
        **_sections(
            **CASES["jitter"],
            time={"t0": 0.0, "tf": 1.0, "end": 0.06},
            protocol={"law": "fwat", "eta": 1.0, "guard": {"gain_cap": 15.0}},
        )
    )
    assert_same_results(sc)  # (both engines with blocks of 8)
    sim = Simulation(sc)
    assert isinstance(sim.cohorts, WindowCohorts)
    held: list[int] = []
    columns = sim.clocks.columns

    def spy(k0: int, k1: int) -> np.ndarray:
        got = columns(k0, k1)
        held.append(len(sim.clocks._blocks))
        return got

    monkeypatch.setattr(sim.clocks, "columns", spy)
    waited: dict[int, list[Any]] = {}  # (the events themselves: ids are reused)
    windowed = base._windowed

    def counted(cohorts):
        me = len(waited)
        waited[me] = []
        for ev in windowed(cohorts):
            waited[me].append(ev)
            yield ev

    monkeypatch.setattr(base, "_windowed", counted)
    ends: list[int] = []  # each window's last instant
    end_of = sim.cohorts._end_of

    def recorded(start: int) -> int:
        ends.append(end_of(start))
        return ends[-1]

    monkeypatch.setattr(sim.cohorts, "_end_of", recorded)
    steps, step = [0], sim.env.step

    def stepped() -> None:
        steps[0] += 1
        step()

    monkeypatch.setattr(sim.env, "step", stepped)
    sim.run()
    assert sim.diverged_at is None
    samples = N * len(range(0, sim.end_ns + 1, sim.h_ns))
    closing = set(sim.log_times) | {sim.end_ns}
    rows = [e for e in ends if e in closing]  # (the windows that end at a row or the end)
    assert len(rows) == len(sim.log_times) and len(waited) == N
    assert len(ends) > 3 * len(rows) if window_samples else len(ends) == len(rows)
    first = waited[0]
    assert len(first) == len(rows) == len({id(ev) for ev in first})  # (one a row)
    assert all(evs == first for evs in waited.values())  # (the same events: shared)
    assert len(ends) + len(rows) <= steps[0] < samples / 10  # (a timeout a window, a close a row)
    assert len(held) > 7 and max(held) <= 2


@pytest.mark.parametrize(
    ("base", "h", "jitter", "clamps"), [(200_000, 10**6, 10**5, 0), (0, 3, 5, 2)]
)
def test_jittered_instants_follow_their_recursion(base, h, jitter, clamps):
    """``engine/clocks.py``'s block-wise instants against the recursion written out draw by
    draw, over several blocks, for two agents at once (the same draws, bases ``base`` and
    ``base + 1``); (0, 3, 5): jitter beyond the period, so both clamps (t0 and the previous
    instant + 1) act (the stream of agent 4 draws −0.9 first)."""
    from fwat_des.engine.clocks import JITTER_BLOCK, jittered
    from fwat_des.model.streams import stream

    t0, end = 0, base + (3 * JITTER_BLOCK + 7) * h
    bases = [base, base + 1]
    rng, carry, blocks = stream(7, "jitter", 4), np.full(2, t0), []
    for j in range(4):
        d = rng.uniform(-1, 1, JITTER_BLOCK)
        block, carry = jittered(bases, h, jitter, np.stack([d, d]), j * JITTER_BLOCK, carry, t0)
        blocks.append(block)
    rows = np.concatenate(blocks, axis=1)
    draws = stream(7, "jitter", 4).uniform(-1, 1, 4 * JITTER_BLOCK).tolist()
    acted = set()
    for row, b in zip(rows, bases, strict=True):
        want, prev = [], t0 - 1
        for k, d in enumerate(draws):
            free = b + k * h + round(d * jitter)
            t = max(free, t0, prev + 1)
            if t > end:
                break
            if t != free and b == base:
                acted.add("t0" if t == t0 and prev + 1 <= t0 else "previous")
            want.append(t)
            prev = t
        assert [t for t in row.tolist() if t <= end] == want and len(want) > 3 * JITTER_BLOCK
    assert len(acted) == clamps


@pytest.mark.parametrize("seed", range(6))
def test_the_levels_are_the_longest_chains_of_dependencies(seed):
    """``levels`` against the longest chain below each sample worked out sample by sample in
    event order (a dependency is always earlier): random windows with ties (several samples
    at one instant share a level), dependencies before the window (−1) and repeated ones."""
    from fwat_des.engine.cohorts.levels import levels

    rng = np.random.default_rng(seed)
    S, k = int(rng.integers(1, 400)), int(rng.integers(0, 7))
    T = np.sort(rng.integers(0, S // 2 + 2, S))
    first = np.searchsorted(T, T, side="left")  # each sample's instant's first sample
    prev = np.where(rng.random(S) < 0.2, -1, (rng.random(S) * first).astype(np.int64) - 1)
    dep = np.where(
        rng.random((S, k)) < 0.3, -1, (rng.random((S, k)) * first[:, None]).astype(np.int64) - 1
    )
    want = [0] * S
    for s in range(S):  # an instant at a time (its samples together): every dependency is final
        if first[s] != s:
            continue
        members = range(s, int(np.searchsorted(T, T[s], side="right")))
        below = [d for m in members for d in [int(prev[m]), *dep[m].tolist()] if d >= 0]
        for m in members:
            want[m] = max([want[d] + 1 for d in below], default=0)
    order, bounds, per = levels(T, prev, dep)
    got = np.empty(S, dtype=np.int64)
    for lv, (c0, c1) in enumerate(zip(bounds[:-1], bounds[1:], strict=True)):
        got[order[c0:c1]] = lv
        assert np.all(np.diff(order[c0:c1]) > 0)  # event order within a level
    assert got.tolist() == want == per.tolist() and bounds[-1] == S
    # a guess is kept only where it is those levels: the right one, or wrong ones, same result
    right = np.array(want, dtype=np.int64)
    for guess in (right, right + 1, np.roll(right, 1), right[:-1]):
        o, b, p = levels(T, prev, dep, guess)
        assert np.array_equal(o, order) and b == bounds and p.tolist() == want


@pytest.mark.parametrize(("jitter", "samples"), [(4.5e-4, 2**14), (3e-4, 7), (1e-9, 2**14)])
def test_a_neighbours_last_sample_is_found_without_a_search(monkeypatch, jitter, samples):
    """With a jitter below h/2 each neighbour's last sample before an instant is worked out
    from the nominal instants with one look (``WindowCohorts._last_before``): here against a
    binary search of the window's samples, in every window (t0 clamps act: offsets below the
    jitter; windows shorter than a period too), and the run against the agents engine's."""
    monkeypatch.setattr(vector_async.WindowCohorts, "WINDOW_SAMPLES", samples)
    worked_out = vector_async.WindowCohorts._last_before
    looks = []

    def checked(self, nb, T, span, a_ba, t_ba, head, cnt):
        got = worked_out(self, nb, T, span, a_ba, t_ba, head, cnt)
        width = span[1] - span[0] + 1
        q = nb * width + (T - span[0])[:, None]
        p = np.searchsorted(a_ba * width + (t_ba - span[0]), q) - 1
        pc = np.maximum(p, 0)
        assert np.array_equal(got, np.where((p >= 0) & (a_ba[pc] == nb), p, -1))
        looks.append(int((got >= 0).sum()))
        return got

    monkeypatch.setattr(vector_async.WindowCohorts, "_last_before", checked)
    sampling = {"period": 1e-3, "offsets": "random", "jitter": jitter}
    sc = make_scenario(**_sections(sampling=sampling, protocol={"law": "linear", "k": 3.0}))
    assert assert_same_results(sc).metrics["status"] == "ok"
    assert len(looks) >= 20 and sum(looks) > 0  # (every log row ends a window)


@pytest.mark.parametrize("case", ["switching-deliver-gilbert-elliott", "jitter"])
def test_arrivals_too_spread_to_offset_are_ordered_one_by_one(monkeypatch, case):
    """A window's arrivals whose times are too far apart to offset in int64 are ordered one by
    one (forced here): messages in flight, made stale by one of the window's arriving before
    them, included; the same results."""
    from fwat_des.engine.cohorts import network_vec

    calls = []
    slow = network_vec._arrival_order_slow

    def spy(*args):
        calls.append(args[-1] is not None)  # (its bound: the in-flight part's)
        return slow(*args)

    monkeypatch.setattr(network_vec, "_arrival_order_slow", spy)
    monkeypatch.setattr(network_vec, "OFFSET_LIMIT", 0)
    assert_same_results(_scenario(case))
    assert any(calls) and not all(calls)
