"""Numerical faults end as ``status = "diverged"`` with a time — never a crash or a NaN — and
the guards keep the same scenarios finite. Each case is predicted by ``fwat-des check``."""

from __future__ import annotations

import re
import warnings

import numpy as np
import pytest

import fwat_des as fd
from fwat_des.engine.simulation import Simulation
from fwat_des.scenario.diagnostics import diagnostics

RING = {"graphs": {"r": {"generator": "cycle"}}, "schedule": [[0.0, "r"]]}
REGULAR = {"graphs": {"g": {"generator": "random_regular", "d": 6}}, "schedule": [[0.0, "g"]]}


def assert_finite_tables(res):
    for col in ("x", "u"):
        assert np.all(np.isfinite(res.states[col].to_numpy()))


def test_large_initial_spread_overflows_and_is_reported(make):
    sc = make({"agents.x0": {"uniform": [0.0, 40.0]}}, topology=RING)
    assert diagnostics(sc)["first_sample"]["overshoots"]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # nothing may leak to the user's console
        res = fd.simulate(sc)
    assert res.metrics["status"] == "diverged"
    assert 0.0 < res.metrics["diverged_at"] < 0.01
    assert res.metrics["disagreement_at_tf"] is None
    assert_finite_tables(res)
    assert (res.states.t < res.metrics["diverged_at"]).all()
    assert res.events.kind.iloc[-1] == "diverged"
    assert res.events.t.iloc[-1] == res.metrics["diverged_at"]


def test_input_limit_keeps_the_overflow_finite(make):
    sc = make(
        {"agents.x0": {"uniform": [0.0, 40.0]}, "protocol.guard.input_limit": 10.0}, topology=RING
    )
    res = fd.simulate(sc)
    assert res.metrics["status"] == "ok"
    assert res.metrics["max_abs_input"] <= 10.0
    assert_finite_tables(res)


def test_end_of_horizon_instability_and_gain_cap(make):
    """50 agents, 6-regular: c = η·λmax² ≈ 103, so the last ~51 ms before tf amplify round-off
    by ~1e29: the run diverges inside that window. gain_cap = 15 makes every step
    stable (cap·h·λmax² ≤ 2) and the run ends in consensus."""
    base = {"agents.n": 50, "protocol.eta": 1.0, "log.every": 100, "time.tf": 1.0}
    sc = make(base, topology=REGULAR)
    d = diagnostics(sc)
    assert d["roundoff_amplification"] > 1e20
    res = fd.simulate(sc)
    assert res.metrics["status"] == "diverged"
    assert 1.0 - d["unstable_window_s"] <= res.metrics["diverged_at"] < 1.0
    assert_finite_tables(res)
    capped = make({**base, "protocol.guard.gain_cap": 15.0}, topology=REGULAR)
    assert diagnostics(capped)["gain_cap_stable"]
    res = fd.simulate(capped)
    assert res.metrics["status"] == "ok"
    assert res.metrics["disagreement_at_tf"] < 1e-6


def test_blowup_threshold(make):
    """A linear law with a huge gain oscillates with growing amplitude; |x| > blowup ends it."""
    sc = make(
        {"protocol": {"law": "linear", "k": 2000.0}, "log.blowup": 1e6, "time.tf": 1.0},
        topology=RING,
    )
    res = fd.simulate(sc)
    assert res.metrics["status"] == "diverged"
    assert np.abs(res.states.x).max() <= 1e6
    assert_finite_tables(res)


def test_formation_from_the_papers_start_overflows_as_check_predicts():
    """The formation of the paper: from p0 ~ U[0, 3]² the initial tracking error is large
    (e0 = −23 for seed 0) and the sampled law at h = 1 ms overflows within 10 ms; `check`
    flags the first sample. The faithful start ([0, 1.5]²) is not flagged, and an actuator
    limit keeps the paper's start finite."""
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / "scenarios"
    paper_start = {"seed": 0, "agents.position0": {"uniform": [0.0, 3.0]}, "time.end": 0.05}
    # (a horizon that stops before tf on purpose: the warning that says so is not the point)
    sc = fd.load_scenario(root / "paper_formation.toml", paper_start, warn=False)
    first = diagnostics(sc)["first_sample"]
    assert first["overshoots"] and first["min_e0"] < -15
    res = fd.simulate(sc)
    assert res.metrics["status"] == "diverged"
    assert res.metrics["diverged_at"] <= 0.01
    for col in ("hx", "hy", "px", "py", "theta", "ux", "uy"):
        assert np.all(np.isfinite(res.states[col].to_numpy()))
    faithful = fd.load_scenario(root / "paper_formation.toml")
    assert not diagnostics(faithful)["first_sample"]["overshoots"]
    limited = fd.load_scenario(
        root / "paper_formation_realistic.toml", {"time.end": 0.05}, warn=False
    )
    assert fd.simulate(limited).metrics["status"] == "ok"


def test_a_table_too_large_for_memory_is_refused_with_advice(make):
    """rows = agents × log rows: 10 000 agents logged every sample for 1e6 samples would need
    ~1.5 TB; the scenario is refused, naming log.every and a value that fits. (Its 2e10
    messages would not fit either: they are not logged here, tests/test_sizes.py has them.)"""
    from fwat_des import ScenarioError

    base = {"agents.n": 10_000, "time.end": 1000.0, "time.tf": 1000.0, "log.messages": False}
    with pytest.raises(ScenarioError) as info:
        make(
            {**base, "log.every": 1},
            topology={"graphs": {"r": {"generator": "cycle"}}, "schedule": [[0.0, "r"]]},
        )
    ((path, message),) = info.value.errors
    assert path == "log.every" and "log.every =" in message
    every = int(message.split("log.every = ")[1].split(")")[0])
    make(
        {**base, "log.every": every},
        topology={"graphs": {"r": {"generator": "cycle"}}, "schedule": [[0.0, "r"]]},
    )


class _Corrupting:
    """The scalar engine's scheduled network's payloads (a list) as seen by the senders of
    one instant (agent 0's slot at ``cur``): agent 0's payload gets s = NaN there — ``step``'s
    payload (s, x) one by one, ``step_fwat``'s e^s all senders' at once, where it is inf, as
    ``laws.exp`` gives for NaN."""

    def __init__(self, pay, cur):
        self.pay, self.cur = pay, cur

    def __setitem__(self, slot, payload):
        if isinstance(slot, slice):
            assert slot.start == self.cur, "step_fwat stores one instant's payloads at once"
            payload = [float("inf"), *payload[1:]]
        elif slot == self.cur:
            payload = (float("nan"), *payload[1:])
        self.pay[slot] = payload


@pytest.mark.parametrize(
    "engine, extra",
    [
        ("agents", {}),
        ("scalar", {}),  # fwat with exact sensing: ScalarCohorts.step_fwat
        ("scalar", {"network.max_age": 1.0}),  # ScalarCohorts.step
        ("vector", {}),
    ],
)
def test_nan_in_a_neighbours_message_ends_the_run_as_diverged(make, monkeypatch, engine, extra):
    """A NaN can only reach a message through a fault (a neighbour whose own state is NaN has
    diverged already), so it is injected: from t = 0.5 s agent 0's messages carry s = NaN.
    They arrive 1 ms later; its neighbours' inputs are then not finite and the run ends there,
    with finite tables up to that instant and no warning."""
    from fwat_des.engine import network
    from fwat_des.engine.cohorts import schedule_fronts

    at = 500_000_000  # ns
    if engine == "agents":
        orig = network.Network.broadcast

        def corrupt(self, src, dsts, seq, t_ns, payload):
            if src == 0 and t_ns >= at:  # (s alone, or s first and the sender's state)
                nan = float("nan")
                payload = (nan, *payload[1:]) if isinstance(payload, tuple) else nan
            return orig(self, src, dsts, seq, t_ns, payload)

        monkeypatch.setattr(network.Network, "broadcast", corrupt)
    elif engine == "scalar":  # synchronous: the network worked out ahead
        orig_sending = schedule_fronts.ScheduledNetwork.sending

        def corrupt_sending(self, t_ns):
            pay, cur = orig_sending(self, t_ns)
            return (_Corrupting(pay, cur) if t_ns >= at else pay), cur

        monkeypatch.setattr(schedule_fronts.ScheduledNetwork, "sending", corrupt_sending)
    else:  # the vector engine's broadcast_from(rows, links, seq, t, (x, e^s)), one payload
        vcls = schedule_fronts.ScheduledVectorNetwork  # a sender; synchronous: scheduled
        orig_v = vcls.broadcast_from

        def corrupt(self, rows, links, seq, t_ns, pay):
            x, e = pay
            if t_ns >= at:  # s = NaN: its message carries e^NaN, inf as exp() says
                e = np.where(np.arange(len(e)) == 0, np.inf, e)
            return orig_v(self, rows, links, seq, t_ns, (x, e))

        monkeypatch.setattr(vcls, "broadcast_from", corrupt)
    sc = make(
        {
            "agents.n": 6,
            "protocol.guard.gain_cap": 50.0,
            "network.delay": {"model": "constant", "value": 0.001},
            **extra,
        },
        topology=RING,
    )
    if engine == "scalar":  # each of the scalar engine's steps is the one named above
        step = Simulation(sc, engine="scalar").cohorts.step.__name__
        assert step == ("step" if extra else "step_fwat")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        res = fd.simulate(sc, engine=engine)
    assert res.metrics["status"] == "diverged"
    assert res.metrics["diverged_at"] == 0.501
    detail = res.events.detail.iloc[-1]
    assert detail.startswith(("agent 1:", "agent 5:"))  # a neighbour of 0 on the ring
    assert_finite_tables(res)
    assert res.states.t.max() < 0.501
    monkeypatch.undo()  # without the fault the same scenario settles
    assert fd.simulate(sc, engine=engine).metrics["status"] == "ok"


@pytest.mark.parametrize("engine", ["agents", "scalar", "vector"])
def test_the_divergence_event_names_the_input_that_produced_the_state(make, engine):
    """The state that blew up was reached under the input held since the agent's last
    sample — the one its states row logged there — not the new input computed from it."""

    sc = make({"agents.x0": {"uniform": [0.0, 40.0]}}, topology=RING)
    res = fd.simulate(sc, engine=engine)
    (detail,) = res.events.detail[res.events.kind == "diverged"]
    found = re.fullmatch(
        r"agent (\d+): state (\S+) at t = (\S+) s, reached under u = (\S+) held since t = (\S+) s",
        detail,
    )
    assert found, detail
    i, state, t, held, since = found.groups()
    row = res.states[(res.states.agent == int(i)) & (res.states.t == float(since))].iloc[0]
    # 6 significant digits are printed: compare to that precision
    assert float(held) == pytest.approx(row.u, rel=1e-5)
    assert float(state) == pytest.approx(row.x + row.u * (float(t) - row.t), rel=1e-5)
    assert abs(float(state)) > sc.log.blowup


def test_a_non_finite_input_at_a_finite_state_is_named_as_such(make):
    base = {"agents.n": 50, "protocol.eta": 1.0, "log.every": 1, "time.tf": 1.0}
    res = fd.simulate(make(base, topology=REGULAR))
    (detail,) = res.events.detail[res.events.kind == "diverged"]
    assert re.fullmatch(r"agent \d+: input u = -?inf at state \S+", detail), detail
