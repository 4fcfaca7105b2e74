"""The vector engine on second-order agents (double integrators and unicycle hands under
``fwat-double``) gives the agents engine's results bit for bit: states, messages (row order,
statuses, times), events and metrics — on hand-picked scenarios that reach every branch of the
second-order step (sensing exactly, with noise and by messages; switching and empty graphs;
links removed under both policies; ``max_age``; the guards; divergence; unsynchronised clocks)
and on random scenarios (Hypothesis).

A difference here is a semantic difference between ``agent.py``'s ``SecondOrderAgent`` and
``cohorts/vector2.py`` (or the arrays of ``model/dynamics_arrays.py``)."""

from __future__ import annotations

import copy
from typing import Any

import pytest
from conftest import EXAMPLE1_GRAPHS, make_scenario
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_engines import assert_same_results, draw_sections

import fwat_des as fd
from fwat_des.engine.simulation import Simulation
from fwat_des.model.engines import VECTOR_MIN_AGENTS, choose_engine, why_engine
from fwat_des.model.laws import make_law

DOUBLE_AGENTS = {
    "n": 4,
    "dynamics": "double",
    "x0": {"uniform": [0.0, 0.2]},
    "v0": {"uniform": [-0.1, 0.1]},
}
UNICYCLE_AGENTS = {
    "n": 4,
    "dynamics": "unicycle",
    "position0": {"uniform": [0.0, 0.2]},
    "heading0": [0.0, 1.5707963267948966, 1.0471975511965976, 0.5235987755982988],
    "hand_length": 0.1,
    "offsets": [[0.0, 0.0], [0.1, 0.0], [0.1, -0.1], [0.0, -0.1]],
}
# the paper's formation from its own start (body centres in [0, 3]²)
PAPER_START = UNICYCLE_AGENTS | {
    "position0": {"uniform": [0.0, 3.0]},
    "offsets": [[0.0, 0.0], [1.0, 0.0], [1.0, -1.0], [0.0, -1.0]],
}
FWAT2 = {"law": "fwat-double", "eta": 2.0, "eta2": 2.0, "t1": 0.3, "guard": {"gain_cap": 40.0}}
TIME = {"t0": 0.0, "tf": 0.6, "end": 0.7}
RING = {"graphs": {"ring": {"generator": "cycle"}}, "schedule": [[0.0, "ring"]]}
SWITCHING = {
    "graphs": copy.deepcopy(EXAMPLE1_GRAPHS),
    "cycle": {"period": 0.05, "order": ["G1", "G2", "G3"]},
    "empty_intervals": [[0.2, 0.26]],
}
UNIFORM = {"model": "uniform", "low": 0.0, "high": 0.003}
LOSS = {"model": "bernoulli", "p": 0.2}


def case(agents=DOUBLE_AGENTS, **sections: Any) -> dict[str, Any]:
    return {"agents": agents, "protocol": FWAT2, "time": TIME, "topology": SWITCHING} | sections


CASES: dict[str, dict[str, Any]] = {
    "double-ideal": case(topology=RING),
    "double-switching-delay-loss-drop": case(network={"delay": UNIFORM, "loss": LOSS}),
    "double-deliver-policy-max-age": case(
        network={"delay": UNIFORM, "on_link_removed": "deliver", "max_age": 0.01}
    ),
    "double-by-messages-noise": case(
        sensing={"mode": "messages", "noise": 0.01},
        network={"delay": UNIFORM, "loss": LOSS, "max_age": 0.02},
    ),
    "double-noise": case(sensing={"noise": 0.05}, network={"delay": UNIFORM}),
    "double-random-offsets": case(
        sampling={"period": 1e-3, "offsets": "random"}, network={"delay": UNIFORM, "loss": LOSS}
    ),
    "double-jitter-by-messages": case(
        sampling={"period": 1e-3, "jitter": 2e-4},
        sensing={"mode": "messages"},
        network={"delay": {"model": "exponential", "mean": 0.001}},
    ),
    "double-guards": case(
        protocol=FWAT2 | {"guard": {"freeze_before": 0.05, "input_limit": 0.5}},
        network={"delay": UNIFORM},
    ),
    # the input overflows at the second sample (the state is fine: detail names the input)
    "double-diverges-input": case(
        agents=DOUBLE_AGENTS | {"x0": [0.0, 1.0, 3.0, 0.5], "v0": {"uniform": [-0.5, 0.5]}},
        protocol=FWAT2 | {"t1": 0.05, "guard": {}},
        time={"t0": 0.0, "tf": 0.1},
    ),
    # the initial velocities carry positions past log.blowup (detail names the state)
    "double-diverges-state": case(
        agents=DOUBLE_AGENTS | {"v0": {"uniform": [0.5, 1.0]}},
        log={"blowup": 0.23},
        network={"delay": UNIFORM, "loss": LOSS},
    ),
    "double-messages-off-log-off-grid": case(
        time={"t0": 0.0, "tf": 0.4995, "end": 0.5015},
        log={"every": 7, "messages": False},
        network={"delay": UNIFORM, "loss": LOSS},
    ),
    "unicycle-ring-delay-loss": case(
        agents=UNICYCLE_AGENTS, topology=RING, network={"delay": UNIFORM, "loss": LOSS}
    ),
    "unicycle-switching-by-messages-noise": case(
        agents=UNICYCLE_AGENTS,
        sensing={"mode": "messages", "noise": 0.01},
        network={"delay": UNIFORM, "on_link_removed": "deliver"},
    ),
    "unicycle-random-offsets": case(
        agents=UNICYCLE_AGENTS, topology=RING, sampling={"period": 1e-3, "offsets": "random"}
    ),
    # robot 0 spins at 2·10⁵ rad/s (its hand, 1 µm out, at 0.2 m/s): 2·10⁴ heading substeps
    # asked for between two samples (over the cap), so the heading is NaN and the run
    # diverges at the next log row
    "unicycle-spins-past-the-substep-cap": case(
        agents=UNICYCLE_AGENTS | {"omega0": [2e5, 0.0, 0.0, 0.0], "hand_length": 1e-6},
        topology=RING,
        log={"every": 3},
    ),
    # the paper's formation from its own start, unguarded: overflows at the first samples
    "unicycle-diverges": case(agents=PAPER_START, topology=RING, protocol=FWAT2 | {"guard": {}}),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_vector_engine_agrees_with_the_agents_engine_bit_for_bit(name):
    res = assert_same_results(make_scenario(**CASES[name]))
    assert len(res.states) > 0 or res.metrics["diverged_at"] == 0.0


def test_the_cases_reach_what_they_are_named_for():
    """The equivalence above is only worth what the scenarios exercise."""
    m = {
        c: assert_same_results(make_scenario(**CASES[c])).metrics
        for c in (
            "double-switching-delay-loss-drop",
            "double-deliver-policy-max-age",
            "double-diverges-input",
            "double-diverges-state",
            "unicycle-diverges",
        )
    }
    drop = m["double-switching-delay-loss-drop"]
    assert drop["messages_stale"] > 0 and drop["messages_link_down"] > 0
    assert drop["messages_lost"] > 0
    assert m["double-deliver-policy-max-age"]["messages_link_down"] == 0
    spins = assert_same_results(make_scenario(**CASES["unicycle-spins-past-the-substep-cap"]))
    assert spins.metrics["diverged_at"] == 0.003
    assert "non-finite or blown-up px, py, theta" in spins.events.detail.iloc[-1]
    for name in ("double-diverges-input", "double-diverges-state", "unicycle-diverges"):
        assert m[name]["status"] == "diverged", name
    assert m["double-diverges-input"]["diverged_at"] == 0.001
    assert 0.05 < m["double-diverges-state"]["diverged_at"] < TIME["end"]
    # the guards' case saturates its inputs, the messages case holds too-old messages unused
    guards = fd.simulate(make_scenario(**CASES["double-guards"]), engine="vector")
    assert guards.metrics["max_abs_input"] == 0.5
    frozen = guards.states[guards.states.t >= TIME["tf"] - 0.05]
    assert (frozen.u == 0.0).all()


def test_the_cases_run_on_the_engine_they_name():
    """Each case's vector run is the second-order cohort step, on the scheduled network in a
    synchronous run; with offsets or jitter, the windows (engine/cohorts/vector2_async.py)."""
    for name, sections in CASES.items():
        sim = Simulation(make_scenario(**sections), engine="vector")
        windows = "offsets" in name or "jitter" in name
        want = (
            ("SecondOrderWindowCohorts", "WindowNetwork")
            if windows
            else ("SecondOrderCohorts", "Scheduled")
        )
        assert type(sim.cohorts).__name__ == want[0], name
        assert type(sim.network).__name__.startswith(want[1]), name
    assert any("offsets" in name or "jitter" in name for name in CASES)


@pytest.mark.parametrize("name", ["double-random-offsets", "unicycle-random-offsets"])
def test_a_law_without_inputs2_at_runs_instant_by_instant_with_the_same_results(name):
    """A user's second-order law with its own ``inputs2`` but no ``inputs2_at``: with offsets
    the vector engine runs it an instant at a time (the second-order cohort step on the
    partial cohorts' network), still the agents engine's results bit for bit."""
    from fwat_des.model.laws import LAWS, FwATDouble

    class Instants(FwATDouble):
        """fwat-double with its own input2 and inputs2 (the same numbers), no inputs2_at."""

        name = "instants-double"

        def input2(self, t_ns, s, r, v, received):
            return super().input2(t_ns, s, r, v, received)

        def inputs2(self, t_ns, s, r, v, es, ok, esj, rj):
            return super().inputs2(t_ns, s, r, v, es, ok, esj, rj)

    LAWS.register("instants-double", Instants)
    try:
        sections = copy.deepcopy(CASES[name])
        sections["protocol"] = sections["protocol"] | {"law": "instants-double"}
        sc = make_scenario(**sections)
        assert Instants.has_inputs and not Instants.has_inputs_at
        sim = Simulation(sc, engine="vector")
        assert type(sim.cohorts).__name__ == "SecondOrderCohorts"
        assert type(sim.network).__name__ == "VectorNetwork"
        assert_same_results(sc)
    finally:
        LAWS.unregister("instants-double")


# ---------------------------------------------------------------------------------------------
# random scenarios


@st.composite
def second_order_scenarios(draw) -> dict[str, Any]:
    unicycle = draw(st.booleans())
    n = draw(st.integers(1, 8))
    if unicycle:
        agents: dict[str, Any] = {
            "n": n,
            "dynamics": "unicycle",
            "position0": {"uniform": [0.0, draw(st.sampled_from([0.2, 1.0]))]},
            "heading0": draw(
                st.lists(st.sampled_from([0.0, 0.5, 1.5, -2.0, 3.0]), min_size=n, max_size=n)
            ),
            "hand_length": draw(st.sampled_from([0.1, 0.5])),
        }
    else:
        agents = {
            "n": n,
            "dynamics": "double",
            "x0": {"uniform": [0.0, draw(st.sampled_from([0.2, 1.0]))]},
            "v0": {"uniform": [-0.1, 0.1]},
        }
    guard = draw(st.sampled_from([{}, {"gain_cap": 20.0}, {"input_limit": 1.0}]))
    return draw_sections(draw, n) | {
        "agents": agents,
        "protocol": {
            "law": "fwat-double",
            "eta": draw(st.sampled_from([0.1, 0.5])),
            "eta2": 2.0,
            "t1": draw(st.sampled_from([0.03, 0.08])),
            "guard": guard,
        },
    }


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(second_order_scenarios())
def test_engines_agree_on_random_second_order_scenarios(d):
    assert_same_results(fd.load_scenario(d, warn=False))


def test_the_agents_engine_adds_in_order_whatever_pythons_sum_does(monkeypatch):
    """Python's ``sum()`` of floats is compensated from 3.12 on; the vector engine adds a
    neighbour list's terms one by one. With the agents engine's ``sum`` made compensated (any
    Python), it still gives the vector engine's numbers: it never leans on ``sum()``."""
    import math

    from fwat_des.engine import agent

    def compensated(values, start=0):
        return math.fsum(values) + start

    monkeypatch.setattr(agent, "sum", compensated, raising=False)
    complete = {"graphs": {"k": {"generator": "complete"}}, "schedule": [[0.0, "k"]]}
    agents = DOUBLE_AGENTS | {"n": 6, "x0": {"uniform": [0.0, 1.0]}}
    assert_same_results(make_scenario(**case(agents=agents, topology=complete)))


# ---------------------------------------------------------------------------------------------
# which engine runs what


def _law_and(sc):
    return make_law(sc.protocol, sc.time.tf)


def test_auto_takes_the_vector_engine_for_synchronous_second_order_networks():
    many = DOUBLE_AGENTS | {"n": VECTOR_MIN_AGENTS}
    sc = make_scenario(**case(agents=many, topology=RING))
    assert choose_engine(sc, _law_and(sc), "auto") == "vector"
    assert why_engine(sc, _law_and(sc)).startswith("engine: vector")
    few = make_scenario(**case(topology=RING))
    assert choose_engine(few, _law_and(few), "auto") == "agents"
    assert f"below {VECTOR_MIN_AGENTS} synchronous agents" in why_engine(few, _law_and(few))
    unsync = make_scenario(
        **case(agents=many, topology=RING, sampling={"period": 1e-3, "offsets": "random"})
    )
    assert choose_engine(unsync, _law_and(unsync), "auto") == "agents"
    assert "unsynchronised" in why_engine(unsync, _law_and(unsync))
    assert choose_engine(unsync, _law_and(unsync), "vector") == "vector"


def test_a_second_order_law_without_inputs2_runs_on_the_agents_engine_only():
    from fwat_des.model.laws import LAWS, FwATDouble

    class Plain(FwATDouble):
        """fwat-double with its own input2 (the same numbers): no vectorised form of its own."""

        name = "plain-double"

        def input2(self, t_ns, s, r, v, received):
            return super().input2(t_ns, s, r, v, received)

    LAWS.register("plain-double", Plain)
    try:
        sc = make_scenario(**case(protocol=FWAT2 | {"law": "plain-double"}, topology=RING))
        assert not Plain.has_inputs
        with pytest.raises(ValueError, match="has no vectorised form .its own inputs2"):
            choose_engine(sc, _law_and(sc), "vector")
        assert "no vectorised form" in why_engine(sc, _law_and(sc))
    finally:
        LAWS.unregister("plain-double")
