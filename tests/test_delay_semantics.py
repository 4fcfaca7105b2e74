"""What a delay means (README, "What a delay means"), shown by runs of two agents on one edge:
in messages mode a phase-1 read sees only the messages that arrived strictly before now, so a
delay τ is ⌊τ/h⌋ + 1 samples (a zero delay is one sample); ``fwat``'s s_j, read in phase 2,
sees the messages that arrived up to now; under local sensing ``linear``, ``pal`` and
``pt-linear`` (and ``finite-time``, ``fixed-time``) send nothing, so the network does not
enter their runs."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

import fwat_des as fd

EDGE = {"graphs": {"e": {"edges": [[0, 1]]}}, "schedule": [[0.0, "e"]]}
H = 0.1
ENGINES = ("agents", "scalar")


def two_agents(make, **overrides):
    base = {
        "agents.n": 2,
        "agents.x0": [0.0, 1.0],
        "time.tf": 2.0,
        "sampling.period": H,
        "protocol": {"law": "linear", "k": 1.0},
    }
    return make({**base, **overrides}, topology=EDGE)


def table(res) -> tuple[np.ndarray, np.ndarray]:
    """x and u at the samples t_k = k·h, shape (samples, 2)."""
    st = res.states
    st = st[np.isclose((st["t"] / H) % 1.0, 0.0) | np.isclose((st["t"] / H) % 1.0, 1.0)]
    x = st.pivot(index="t", columns="agent", values="x").to_numpy()
    u = st.pivot(index="t", columns="agent", values="u").to_numpy()
    return x, u


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize(
    ("tau", "d"),
    [(0.0, 1), (0.05, 1), (0.15, 2), (0.2, 3), (0.25, 3)],
)
def test_messages_mode_delays_by_floor_tau_over_h_plus_one_samples(make, engine, tau, d):
    """linear, k = 1, messages mode: u_i(t_k) = x_j(t_{k−d}) − x_i(t_k) exactly (the agent's
    own subtraction), with d = ⌊τ/h⌋ + 1 — τ = 0.2 = 2h arrives exactly at t_{k+2} and is not
    seen before t_{k+3}; u = 0 until the first message is seen (t < d·h)."""
    sc = two_agents(
        make, **{"sensing.mode": "messages", "network.delay": {"model": "constant", "value": tau}}
    )
    x, u = table(fd.simulate(sc, engine=engine))
    assert np.all(u[:d] == 0.0)
    k = np.arange(d, len(u) - 1)  # the samples before tf (u = k·s for all t: linear)
    expected = x[k - d][:, ::-1] - x[k]
    np.testing.assert_array_equal(u[k], expected)
    if d > 1:  # and not one sample less: the test can tell the delays apart
        assert not np.allclose(u[k], x[k - d + 1][:, ::-1] - x[k])


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize(("tau", "lag"), [(0.0, 0), (H, 1), (0.15, 2)])
def test_fwat_reads_s_j_in_phase_2_up_to_now(make, engine, tau, lag):
    """fwat, local sensing: u_i(t_k) = g_k·(e^{s_i(t_k)} − e^{s_j(t_{k−lag})}), with s from the
    states and lag = ⌈τ/h⌉: a message arriving exactly at t_k (τ = 0, τ = h) is read at t_k.
    Before the first message u = 0 (no neighbour heard from). The law's exp of ~1 and a
    difference of two: equal to the formula to a few ulps of the terms (rel 1e-12)."""
    sc = two_agents(
        make,
        **{
            "protocol": {"law": "fwat", "eta": 1.0},
            "network.delay": {"model": "constant", "value": tau},
        },
    )
    x, u = table(fd.simulate(sc, engine=engine))
    s = x[:, ::-1] - x  # s_i = x_j − x_i on one edge
    assert np.all(u[:lag] == 0.0)
    k = np.arange(lag, 15)  # well before the end window
    g = (1.0 / (sc.time.tf - k * H))[:, None]
    expected = g * (np.exp(s[k]) - np.exp(s[k - lag][:, ::-1]))
    np.testing.assert_allclose(u[k], expected, rtol=1e-12, atol=0)
    other = g * (np.exp(s[k]) - np.exp(s[k - lag - 1 if lag else k][:, ::-1]))
    if lag:
        assert not np.allclose(u[k], other, rtol=1e-6)


@pytest.mark.parametrize(
    "protocol",
    [
        {"law": "linear", "k": 1.0},
        {"law": "pal", "eta": 1.0},
        {"law": "pt-linear", "kappa": 1.0},
        {"law": "finite-time", "k": 1.0, "alpha": 0.5},
        {"law": "fixed-time", "a": 1.0, "b": 1.0, "mu": 0.5, "nu": 1.5},
    ],
)
def test_local_sensing_laws_do_not_use_the_network(make, protocol):
    """Under local sensing linear, pal and pt-linear (and finite-time, fixed-time) send no
    message: a slow, lossy network leaves their states bit for bit as the ideal one does."""
    ideal = fd.simulate(two_agents(make, protocol=protocol))
    bad_network = {
        "network.delay": {"model": "constant", "value": 0.35},
        "network.loss": {"model": "bernoulli", "p": 0.9},
    }
    noisy = fd.simulate(two_agents(make, protocol=protocol, **bad_network))
    assert ideal.metrics["messages_sent"] == noisy.metrics["messages_sent"] == 0
    assert len(noisy.messages) == 0
    pd.testing.assert_frame_equal(ideal.states, noisy.states)
    # fwat does send: the same network changes its run
    fwat = {"protocol": {"law": "fwat", "eta": 1.0}}
    a = fd.simulate(two_agents(make, **fwat))
    b = fd.simulate(two_agents(make, **fwat, **bad_network))
    assert b.metrics["messages_sent"] > 0
    assert not a.states["x"].equals(b.states["x"])
    assert math.isfinite(b.metrics["disagreement_at_tf"])
