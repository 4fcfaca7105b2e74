"""fwat_des.testing helpers and the fwat_des pytest plugin's fixtures (used without import)."""

from __future__ import annotations

import numpy as np
import pytest

import fwat_des as fd
from fwat_des.testing import (
    assert_average_preserved,
    assert_consensus_by,
    assert_matches_reference,
    assert_messages_conserved,
)

LOSSY = {"network.loss.model": "bernoulli", "network.loss.p": 0.3}


@pytest.fixture(scope="module")
def good_run():
    from fwat_des.testing.pytest_plugin import scenario_dict

    sc = fd.load_scenario(scenario_dict("fwat", graph="example1", **{"time.tf": 2.0}), warn=False)
    return fd.simulate(sc)


def test_plugin_is_registered(pytestconfig):
    assert pytestconfig.pluginmanager.has_plugin("fwat_des")


def test_fixture_fwat_scenario_defaults(fwat_scenario):
    sc = fwat_scenario()
    assert sc.protocol.law == "fwat" and sc.agents.n == 4
    res = fd.simulate(sc)
    assert res.metrics["status"] == "ok"


@pytest.mark.parametrize(
    "law", ["fwat", "pal", "pt-linear", "linear", "finite-time", "fixed-time", "fwat-double"]
)
def test_fixture_fwat_scenario_every_law(fwat_scenario, law):
    sc = fwat_scenario(law=law, n=5, graph="complete", **{"time.end": 0.2})
    assert sc.protocol.law == law and sc.agents.n == 5


def test_fixture_fwat_scenario_overrides(fwat_scenario):
    sc = fwat_scenario(
        graph="path", network__delay__model="constant", network__delay__value=0.002, seed=9
    )
    assert sc.seed == 9
    assert sc.network.delay.value == pytest.approx(0.002)


def test_fixture_fwat_graphs(fwat_graphs):
    assert set(fwat_graphs) == {"path", "ring", "star", "complete", "G1", "G2", "G3"}
    assert len(fwat_graphs["complete"]) == 6 and len(fwat_graphs["ring"]) == 4
    assert fwat_graphs["G1"] == [[0, 1], [0, 3], [2, 1]]


def test_fixture_fwat_rng(fwat_rng):
    assert isinstance(fwat_rng, np.random.Generator)
    assert fwat_rng.random() == np.random.default_rng(12345).random()


# ---------------------------------------------------------------- assert_consensus_by


def test_consensus_by_passes(good_run):
    assert_consensus_by(good_run, t=2.0, tol=1e-6)


def test_consensus_by_fails_early(good_run):
    with pytest.raises(AssertionError, match="disagreement at t = 0.5"):
        assert_consensus_by(good_run, t=0.5, tol=1e-6)


def test_consensus_by_fails_after_end(good_run):
    with pytest.raises(AssertionError, match="no logged row"):
        assert_consensus_by(good_run, t=100.0, tol=1.0)


def test_consensus_by_formation_uses_offsets(fwat_scenario):
    # double integrators with offsets agree on x − x*, never on x
    sc = fwat_scenario(law="fwat-double", graph="ring", **{"agents.offsets": [0.0, 0.3, 0.6, 0.9]})
    res = fd.simulate(sc)
    assert res.metrics["status"] == "ok"
    assert_consensus_by(res, t=1.0, tol=1e-5)
    at_tf = res.states[res.states.t == 1.0].x
    assert at_tf.max() - at_tf.min() > 0.8


# ---------------------------------------------------------------- assert_average_preserved


def test_average_preserved_passes(good_run):
    assert_average_preserved(good_run, tol=1e-12)


def test_average_preserved_fails_for_pal(fwat_scenario):
    res = fd.simulate(fwat_scenario(law="pal"))
    with pytest.raises(AssertionError, match="drifts by"):
        assert_average_preserved(res, tol=1e-6)


def test_average_preserved_needs_x(fwat_scenario):
    res = fd.simulate(fwat_scenario(**{"time.end": 0.01}))
    res.states = res.states.rename(columns={"x": "y"})
    with pytest.raises(AssertionError, match="'x' column"):
        assert_average_preserved(res, tol=1.0)


# ---------------------------------------------------------------- assert_matches_reference


def test_matches_reference_passes(good_run):
    assert_matches_reference(good_run, good_run.scenario, tol=1e-6)


def test_matches_reference_passes_double(fwat_scenario):
    # up to 50 ms before tf: the last c/2 = 16 samples (c = η·λmax² = 32) amplify round-off
    # by ~3e8 (`fwat-des check`), so there the engine and the lock-step, which add the same
    # terms in another order, part by whatever the platform's last bits are; before it they
    # agree to a few ulps per sample (≈ 1e-13 over 950 samples)
    sc = fwat_scenario(law="fwat-double", graph="ring", **{"time.end": 0.95})
    assert_matches_reference(fd.simulate(sc), sc, tol=1e-12)


def test_matches_reference_fails_lossy(fwat_scenario):
    sc = fwat_scenario(**LOSSY)
    res = fd.simulate(sc)
    with pytest.raises(AssertionError, match=r"at t = .*, agent \d+, column 'x'"):
        assert_matches_reference(res, sc, tol=1e-6)


def test_matches_reference_fails_on_grid_mismatch(good_run):
    res = fd.Result(
        good_run.states.iloc[:-4], good_run.messages, good_run.events, good_run.metrics,
        good_run.scenario,
    )  # fmt: skip
    with pytest.raises(AssertionError, match="not on both log grids"):
        assert_matches_reference(res, good_run.scenario, tol=1.0)


# ---------------------------------------------------------------- assert_messages_conserved


def test_messages_conserved_passes(good_run, fwat_scenario):
    assert_messages_conserved(good_run)
    sc = fwat_scenario(
        **LOSSY,
        **{"network.delay.model": "uniform", "network.delay.low": 0.0, "network.delay.high": 0.01},
        **{"topology.empty_intervals": [[0.3, 0.4]], "time.end": 1.0, "time.tf": 2.0},
    )
    res = fd.simulate(sc)
    counts = res.messages.status.astype(str).value_counts()
    assert counts.get("lost", 0) > 0 and counts.get("in_flight", 0) > 0
    assert_messages_conserved(res)


def _copy(res, messages=None, metrics=None):
    return fd.Result(
        res.states,
        res.messages if messages is None else messages,
        res.events,
        dict(res.metrics) if metrics is None else metrics,
        res.scenario,
    )


def test_messages_conserved_fails_on_tampered_table(good_run):
    msgs = good_run.messages.iloc[:-1]  # one message vanished from the table
    with pytest.raises(AssertionError, match="messages_sent"):
        assert_messages_conserved(_copy(good_run, messages=msgs))


def test_messages_conserved_fails_on_tampered_status(good_run):
    msgs = good_run.messages.copy()
    msgs["status"] = msgs["status"].astype(str)
    msgs.loc[msgs.index[0], "status"] = "lost"
    with pytest.raises(AssertionError, match="messages_lost"):
        assert_messages_conserved(_copy(good_run, messages=msgs))


def test_messages_conserved_fails_on_unknown_status(good_run):
    msgs = good_run.messages.copy()
    msgs["status"] = msgs["status"].astype(str)
    msgs.loc[msgs.index[0], "status"] = "eaten"
    with pytest.raises(AssertionError, match="unknown statuses"):
        assert_messages_conserved(_copy(good_run, messages=msgs))


def test_messages_conserved_fails_on_tampered_metrics(good_run):
    metrics = dict(good_run.metrics)
    metrics["messages_delivered"] += 1
    with pytest.raises(AssertionError, match="messages_delivered"):
        assert_messages_conserved(_copy(good_run, metrics=metrics))
