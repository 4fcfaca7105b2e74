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
    assert set(res.events.kind) == {"switch"}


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
