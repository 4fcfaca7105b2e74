"""The shipped scenarios run and meet the claims the README makes for them."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import fwat_des as fd

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"


@pytest.mark.parametrize("path", sorted(SCENARIOS.glob("*.toml")), ids=lambda p: p.stem)
def test_every_shipped_scenario_loads_and_runs(path):
    sc = fd.load_scenario(path)
    res = fd.simulate(sc)
    assert res.metrics["status"] == "ok"


def test_example1_reaches_average_consensus_by_tf_and_follows_the_paper():
    """README claim: disagreement at tf < 1e-6, the average kept to 1e-12, and the sampled run
    within 1e-3 of the continuous-time solution (the paper's Fig. 3b) on the whole horizon."""
    sc = fd.load_scenario(SCENARIOS / "paper_example1.toml")
    res = fd.simulate(sc)
    m = res.metrics
    assert m["disagreement_at_tf"] < 1e-6
    assert m["consensus_error_at_tf"] < 1e-6
    assert m["average_drift"] < 1e-12
    assert m["settling_time"] < sc.time.tf
    times = np.unique(res.states.t.to_numpy())
    cont = fd.reference.continuous(sc, times)
    assert np.abs(res.states.x.to_numpy() - cont.x.to_numpy()).max() < 1e-3
    assert set(res.events.kind) == {"start", "switch"}


def test_events_name_the_starting_graph_and_no_switch_at_the_end():
    """Example 1 cycles G1, G2, G3 every 0.5 s over [0, 4.5]: the events are the start in G1
    and the switches at 0.5, 1.0, ..., 4.0 — not one at t = end = 4.5, where no input
    computed acts any more."""
    res = fd.simulate(fd.load_scenario(SCENARIOS / "paper_example1.toml"))
    order = ["G1", "G2", "G3"]
    expected = [(0.0, "start", "G1")] + [
        (0.5 * k, "switch", f"{order[(k - 1) % 3]} -> {order[k % 3]}") for k in range(1, 9)
    ]
    assert list(res.events.itertuples(index=False, name=None)) == expected


def test_pal_vs_fwat_claims():
    """README claim: both agree by tf; fwat keeps the initial average, pal's mean rises."""
    fwat = fd.simulate(fd.load_scenario(SCENARIOS / "pal_vs_fwat.toml"))
    pal = fd.simulate(fd.load_scenario(SCENARIOS / "pal_vs_fwat.toml", {"protocol.law": "pal"}))
    for res in (fwat, pal):
        assert res.metrics["status"] == "ok"
        assert res.metrics["disagreement_at_tf"] < 1e-6
        assert res.metrics["settling_time"] < 4.0
    assert fwat.metrics["average_drift"] < 1e-12
    assert pal.metrics["average_drift"] > 0.05
    mean = pal.states.groupby("t").x.mean()
    assert mean.iloc[-1] > mean.iloc[0]


def _deviation_from_continuous(sc, res, cols):
    times = np.unique(res.states.t.to_numpy())
    times = times[times <= sc.time.tf]
    cont = fd.reference.continuous(sc, times)
    sub = res.states[res.states.t <= sc.time.tf]
    return max(float(np.abs(sub[c].to_numpy() - cont[c].to_numpy()).max()) for c in cols)


def test_example2_claims():
    """README: e reaches 0 by t1, agreement by tf, near the continuous solution."""
    sc = fd.load_scenario(SCENARIOS / "paper_example2.toml")
    res = fd.simulate(sc)
    st = res.states
    assert st[st.t == sc.protocol.t1].e.abs().max() < 1e-6
    assert res.metrics["disagreement_at_tf"] < 1e-8
    assert _deviation_from_continuous(sc, res, ["x"]) < 2e-4
    assert _deviation_from_continuous(sc, res, ["v"]) < 5e-4
    real = fd.simulate(fd.load_scenario(SCENARIOS / "paper_example2_realistic.toml"))
    assert real.metrics["messages_lost"] > 0 and real.metrics["messages_stale"] > 0
    assert real.metrics["disagreement_at_tf"] < 1e-5


def test_formation_claims():
    """README: the square is formed by tf (faithful and realistic); the realistic one late,
    with the tracking unfinished at t1, and arriving at speed."""
    from fwat_des.output.formation_figures import formation_error

    sc = fd.load_scenario(SCENARIOS / "paper_formation.toml")
    res = fd.simulate(sc)
    err = formation_error(res.states, sc)
    assert err.iloc[0] > 5.0 and err.loc[sc.time.tf] < 1e-6
    assert _deviation_from_continuous(sc, res, ["hx", "hy"]) < 1e-3
    real_sc = fd.load_scenario(SCENARIOS / "paper_formation_realistic.toml")
    real = fd.simulate(real_sc)
    st = real.states
    assert real.metrics["status"] == "ok"
    assert real.metrics["max_abs_input"] <= 10.0
    assert formation_error(st, real_sc).loc[real_sc.time.tf] < 1e-5
    e_t1 = np.hypot(st.ex, st.ey)[st.t == real_sc.protocol.t1].max()
    assert e_t1 > 1.0
    from fwat_des.output.metrics import disagreement

    spread = disagreement(st, real_sc)
    first_below = spread[spread < 1e-3 * spread.iloc[0]].index.min()
    assert 7.0 < first_below <= real_sc.time.tf
    assert st[st.t == real_sc.time.tf].speed.abs().min() > 1.0
