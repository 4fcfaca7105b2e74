"""``sensing.self = "as_sent"``: each neighbour's delayed state is compared with the agent's own
state at the same send time, so that ``linear`` with a constant delay τ realises the
classical ẋ = −kL x(t − τ) (Olfati-Saber & Murray 2004: stable iff τ < π/(2kλmax)).

The sampled margin the tests hold the engine to. An agent samples at t_k = k·h, reads in
phase 1 the freshest message that arrived strictly before t_k, and a message sent at t_m
arrives at t_m + τ; with τ = D·h the freshest one read at t_k was sent at t_{k−D−1}. Its
payload is the sender's state then, compared with the agent's own state then, so per
Laplacian mode λ, with a = h·k·λ and d = D + 1:

    y_{k+1} = y_k − a·y_{k−d},   characteristic polynomial z^{d+1} − z^d + a,

whose roots lie inside the unit circle iff 0 < a < 2·cos(dπ/(2d + 1)) (Levin & May 1976),
the sampled counterpart of k·λ·τ < π/2. The slowest-to-fail mode is λmax.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import fwat_des as fd

EXAMPLE1 = str(Path(__file__).resolve().parents[1] / "scenarios" / "paper_example1.toml")
H = 0.01  # s: the sampling period of these tests (3000 samples over 30 s)


def sampled_margin(d: int) -> float:
    """The largest stable a = h·k·λ for a read delay of d samples."""
    return 2 * math.cos(d * math.pi / (2 * d + 1))


def largest_root(a: float, d: int) -> float:
    poly = np.zeros(d + 2)
    poly[0], poly[1], poly[-1] = 1.0, -1.0, a
    return float(np.max(np.abs(np.roots(poly))))


def test_the_sampled_margin_is_where_the_roots_cross_the_unit_circle():
    for d in (1, 2, 5, 20, 44):
        a = sampled_margin(d)
        assert largest_root(0.99 * a, d) < 1 < largest_root(1.01 * a, d)


def scenario(graph: str, n: int, tau: float, own: str = "as_sent", **more) -> fd.Scenario:
    return fd.load_scenario(
        EXAMPLE1,
        {
            "agents.n": n,
            "agents.x0": {"uniform": [0.0, 1.0]},
            "protocol": {"law": "linear", "k": 1.0},
            "sampling.period": H,
            "sensing": {"mode": "messages", "self": own},
            "topology": {"graphs": {"g": {"generator": graph}}, "schedule": [[0.0, "g"]]},
            "network.delay": {"model": "constant", "value": tau},
            "time": {"t0": 0.0, "tf": 30.0, "end": 30.0},
            "log.every": 100,
            **more,
        },
        warn=False,
    )


def growth(res: fd.Result) -> float:
    """The disagreement at the end over its largest value in the first second."""
    st = res.states
    spread = st.groupby("t")["x"].agg(lambda x: x.max() - x.min())
    return float(spread.iloc[-1] / spread[spread.index <= 1.0].max())


@pytest.mark.parametrize(
    ("graph", "lmax"), [("path", 2 + 2 * math.cos(math.pi / 5)), ("star", 5.0)]
)
def test_linear_with_a_constant_delay_is_stable_just_below_the_margin_only(graph, lmax):
    """On a path and a star of 5 (λmax = 2 + 2cos(π/5), 5): the largest read delay d (in
    samples) with h·k·λmax below the sampled margin, then that d + 3 (beyond it); the slowest
    mode's root moves from inside to outside the unit circle, and the run converges, then
    grows. (The continuous margin π/(2kλmax) lies between the two delays too.)"""
    a = H * 1.0 * lmax
    d_stable = max(d for d in range(1, 200) if a < sampled_margin(d))
    d_unstable = d_stable + 3
    assert largest_root(a, d_stable) < 1 < largest_root(a, d_unstable)
    tau_stable, tau_unstable = (d_stable - 1) * H, (d_unstable - 1) * H
    assert tau_stable < math.pi / (2 * lmax) < tau_unstable + 2 * H
    below = fd.simulate(scenario(graph, 5, tau_stable))
    above = fd.simulate(scenario(graph, 5, tau_unstable))
    # what `fwat-des check` says of each: the same sampled margin, derived on its own
    from fwat_des.scenario.predictions import delay_margin

    assert delay_margin(below.scenario)["inside_sampled"] is True
    assert delay_margin(above.scenario)["inside_sampled"] is False
    assert below.metrics["status"] == "ok" and growth(below) < 1
    assert growth(above) > 1
    # the existing mode, own current state against the neighbour's delayed one: converges
    assert growth(fd.simulate(scenario(graph, 5, tau_unstable, own="current"))) < 1


def test_the_agents_engine_runs_it_and_the_others_say_so():
    sc = scenario("path", 20, 0.05)
    from fwat_des.model.engines import choose_engine, why_engine
    from fwat_des.model.laws import make_law

    law = make_law(sc.protocol, sc.time.tf)
    assert choose_engine(sc, law, "auto") == "agents"
    assert "as_sent" in why_engine(sc, law)
    for engine in ("scalar", "vector"):
        with pytest.raises(ValueError, match="'as_sent' runs on the agents engine"):
            fd.simulate(sc, engine=engine)


def test_as_sent_needs_messages_and_single_integrators():
    with pytest.raises(fd.ScenarioError) as info:
        fd.load_scenario(EXAMPLE1, {"sensing.self": "as_sent"}, warn=False)
    assert info.value.errors == [("sensing.self", "'as_sent' needs sensing.mode = 'messages'")]
    with pytest.raises(fd.ScenarioError) as info:
        fd.load_scenario(EXAMPLE1, {"sensing.self": "later"}, warn=False)
    assert info.value.errors[0][0] == "sensing.self"


def test_current_is_the_default_and_changes_nothing():
    """Not set, the key is not written (a study's fingerprint, a digest of its base, is
    unchanged) and the run is the one of ``self = "current"``."""
    current = scenario("path", 5, 0.05, own="current")
    data = current.to_dict()
    del data["sensing"]["self"]
    unset = fd.load_scenario(data, warn=False)
    assert "self" not in unset.to_dict()["sensing"]
    a, b = fd.simulate(current), fd.simulate(unset)
    assert a.states.equals(b.states) and a.messages.equals(b.messages)


def test_own_state_at_a_send_time_between_samples_is_the_closed_form():
    """With unsynchronised clocks a message is sent between the receiver's samples: the
    receiver's state then is x_k + u_k (t_sent − t_k). Two agents, one edge: with
    as_sent and zero noise the relative state agent 0 senses, x_1(t_s) − x_0(t_s), is
    exactly what its input is made of (linear: u_0 = k·s_0)."""
    sc = fd.load_scenario(
        EXAMPLE1,
        {
            "agents.n": 2,
            "agents.x0": [0.0, 1.0],
            "protocol": {"law": "linear", "k": 1.0},
            "sampling": {"period": 0.01, "offsets": [0.0, 0.004]},
            "sensing": {"mode": "messages", "self": "as_sent"},
            "topology": {"graphs": {"e": {"edges": [[0, 1]]}}, "schedule": [[0.0, "e"]]},
            "network.delay": {"model": "constant", "value": 0.0},
            "time": {"t0": 0.0, "tf": 0.2, "end": 0.2},
            "log.every": 1,
        },
        warn=False,
    )
    st = fd.simulate(sc).states
    x0 = st[st["agent"] == 0].set_index("t")
    x1 = st[st["agent"] == 1].set_index("t")

    # agent 0 samples at 0, 10, 20 ms, agent 1 at 4, 14, 24 ms. At 20 ms agent 0 reads the
    # message agent 1 sent at 14 ms (zero delay); both states at 14 ms follow from the rows
    # logged at 10 ms (each agent's state and the input it holds then) by the closed form.
    def at_14ms(rows):
        return rows.loc[0.01, "x"] + rows.loc[0.01, "u"] * 0.004

    as_sent = at_14ms(x1) - at_14ms(x0)
    assert x0.loc[0.02, "u"] == pytest.approx(as_sent, rel=4 * np.finfo(float).eps)
    current = at_14ms(x1) - x0.loc[0.02, "x"]  # what the other mode would sense
    assert abs(as_sent - current) > 1e-3
