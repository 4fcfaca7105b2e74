"""Sensing modes: exact local sensing, Gaussian noise, and sensing through messages."""

from __future__ import annotations

import numpy as np
import pandas as pd

import fwat_des as fd

PAIR = {"graphs": {"e": {"edges": [[0, 1]]}}, "schedule": [[0.0, "e"]]}


def test_messages_mode_senses_the_previous_samples_states(make):
    """With sensing.mode = "messages", s_i comes from the states neighbours put in their
    messages, and (phase 1 reads arrivals strictly before now) a zero-delay message sent at t is
    used from the next sample on. n = 2, linear law u = k·s: at t0 nothing has been heard
    (u = 0); at t1 = h agent 0 senses x_1(t0) − x_0(t1) exactly."""
    k, h = 10.0, 0.01
    sc = make(
        {
            "protocol": {"law": "linear", "k": k},
            "sensing.mode": "messages",
            "agents.n": 2,
            "agents.x0": [0.0, 1.0],
            "sampling.period": h,
            "time.tf": 1.0,
        },
        topology=PAIR,
    )
    res = fd.simulate(sc)
    st = res.states.pivot(index="t", columns="agent")
    assert (st["u"].loc[0.0] == 0.0).all()
    x0_t1 = st["x"].loc[h, 0]
    assert st["u"].loc[h, 0] == k * (1.0 - x0_t1)
    # and from then on it tracks the one-sample-old state: the law still reaches agreement
    assert res.metrics["disagreement_at_tf"] < 1e-3
    # messages carry states even for a law that sends nothing with local sensing
    assert res.metrics["messages_sent"] == 2 * len(np.arange(0, 1.0 + h / 2, h))
    local = fd.simulate(
        make(
            {
                "protocol": {"law": "linear", "k": k},
                "agents.n": 2,
                "agents.x0": [0.0, 1.0],
                "sampling.period": h,
                "time.tf": 1.0,
            },
            topology=PAIR,
        )
    )
    assert local.metrics["messages_sent"] == 0


def test_messages_mode_with_loss_keeps_the_freshest_state(make):
    sc = make(
        {"sensing.mode": "messages", "protocol": {"law": "pal", "eta": 2.0}},
        network={"loss": {"model": "bernoulli", "p": 0.5}},
    )
    res = fd.simulate(sc)
    assert res.metrics["status"] == "ok"
    assert res.metrics["disagreement_at_tf"] < 0.05


def test_sensing_noise_is_seeded_and_changes_the_run(make):
    # the gain cap keeps the end of the horizon stable: uncapped, g = η/(tf − t) would amplify
    # the measurement noise without bound as t → tf
    cap = {"protocol.guard.gain_cap": 100.0}
    clean = fd.simulate(make(cap))
    noisy_a = fd.simulate(make({**cap, "sensing.noise": 1e-3}))
    noisy_b = fd.simulate(make({**cap, "sensing.noise": 1e-3}))
    other = fd.simulate(
        make(
            {
                **cap,
                "sensing.noise": 1e-3,
                "seed": 9,
                "agents.x0": clean.states[clean.states.t == 0].x.tolist(),
            }
        )
    )
    pd.testing.assert_frame_equal(noisy_a.states, noisy_b.states, check_exact=True)
    assert not noisy_a.states.x.equals(clean.states.x)
    assert not noisy_a.states.x.equals(other.states.x)
    # noise of std 1e-3 per measurement: the final agreement is noise-limited, not exact
    assert noisy_a.metrics["disagreement_at_tf"] > clean.metrics["disagreement_at_tf"]
