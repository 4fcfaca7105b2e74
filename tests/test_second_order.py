"""Double integrators under fwat-double: the tracking phase, the average after t1, and empty
intervals, against the closed forms of the tracking phase."""

from __future__ import annotations

import math

import numpy as np
import pytest

import fwat_des as fd

RING = {"graphs": {"ring": {"generator": "cycle"}}, "schedule": [[0.0, "ring"]]}
DOUBLE = {
    "agents": {
        "n": 4,
        "dynamics": "double",
        "x0": {"uniform": [0.0, 1.0]},
        "v0": {"uniform": [0.0, 0.5]},
    },
    "protocol": {"law": "fwat-double", "eta": 2.0, "eta2": 2.0, "t1": 3.0},
    "time": {"t0": 0.0, "tf": 6.0},
}


def closed_form_e(e0: np.ndarray, t: float, *, t0=0.0, t1=3.0, eta2=2.0) -> np.ndarray:
    """ė = −η2/(t1 − t)(1 − e^{−e}) solved exactly."""
    return np.log1p(np.expm1(e0) * ((t1 - t) / (t1 - t0)) ** eta2)


def _run(make, h, end, **over):
    sc = make(
        {"sampling.period": h, "time.end": end, "log.every": 1, **over}, topology=RING, **DOUBLE
    )
    return sc, fd.simulate(sc)


def test_sampled_tracking_error_approaches_the_closed_form(make):
    t = 1.5
    errs = []
    for h in (4e-3, 2e-3, 1e-3):
        _sc, res = _run(make, h, t)
        st = res.states.pivot(index="t", columns="agent", values="e")
        e0 = st.loc[0.0].to_numpy()
        errs.append(np.abs(st.loc[t].to_numpy() - closed_form_e(e0, t)).max())
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert errs[-1] < 1e-3
    assert np.all((orders > 0.8) & (orders < 1.2)), (errs, orders)


def test_tracking_error_is_small_at_t1_and_the_average_is_kept_after(make):
    _sc, res = _run(make, 1e-3, 6.0)
    st = res.states
    e_t1 = st[st.t == 3.0].e.abs().max()
    assert e_t1 < 1e-6
    mean = st.groupby("t").x.mean()
    after = mean.loc[3.0:6.0]
    assert np.abs(after - after.iloc[0]).max() < 1e-6
    before = mean.loc[0.0:3.0]
    assert np.abs(before - before.iloc[0]).max() > 1e-2  # not kept before t1: v0 ≠ 0
    assert res.metrics["disagreement_at_tf"] < 1e-6


def test_empty_interval_switches_the_coupling_off_not_the_tracking(make):
    """During an empty interval before t1, φ1 = 0, so e = v and v follows the tracking closed
    form from its value at the interval's start; after t1 (u = 0) velocities are constant."""
    over = {"topology.empty_intervals": [[1.0, 1.5], [4.0, 4.5]]}
    _sc, res = _run(make, 5e-4, 4.6, **over)
    v = res.states.pivot(index="t", columns="agent", values="v")
    x = res.states.pivot(index="t", columns="agent", values="x")
    va = v.loc[1.0].to_numpy()
    for t in (1.1, 1.25, 1.4):
        expected = closed_form_e(va, t, t0=1.0)
        assert np.abs(v.loc[t].to_numpy() - expected).max() < 5e-4  # O(h)
    e = res.states.pivot(index="t", columns="agent", values="e")
    inside = e.loc[1.0:1.4999]
    np.testing.assert_array_equal(inside.to_numpy(), v.loc[1.0:1.4999].to_numpy())
    # after t1, an empty interval leaves nothing: v constant, x moves in straight lines
    late_v = v.loc[4.0:4.4999].to_numpy()
    assert np.array_equal(late_v, np.broadcast_to(late_v[0], late_v.shape))
    late_x = x.loc[4.0:4.4999]
    slope = (late_x.iloc[-1] - late_x.iloc[0]) / (late_x.index[-1] - late_x.index[0])
    np.testing.assert_allclose(slope.to_numpy(), late_v[0], rtol=1e-9, atol=1e-12)


def test_double_integrator_states_are_exact_between_samples(make):
    """Logged between samples (a tf that is not a sample instant), x and v are the closed forms
    of the held input."""
    sc, res = _run(make, 7e-3, 6.5, **{"time.tf": 6.0})
    st = res.states.pivot(index="t", columns="agent")
    k = math.floor(6.0 / 7e-3)
    tk, tau = k * 7e-3, 6.0 - k * 7e-3
    assert 6.0 in st.index and tk != 6.0
    tk_row = st.loc[st.index[np.argmin(np.abs(st.index - tk))]]
    x = tk_row["x"] + tk_row["v"] * tau + tk_row["u"] * tau**2 / 2
    np.testing.assert_allclose(st.loc[6.0]["x"], x, rtol=1e-12)
    np.testing.assert_allclose(
        st.loc[6.0]["v"], tk_row["v"] + tk_row["u"] * tau, rtol=1e-12, atol=1e-15
    )


@pytest.mark.parametrize("noise", [0.0, 1e-4])
def test_double_integrators_over_a_lossy_delayed_network(make, noise):
    sc = make(
        {
            "sampling.period": 1e-3,
            "log.every": 20,
            "sensing.noise": noise,
            "protocol.guard.gain_cap": 50.0,
        },
        topology=RING,
        network={
            "delay": {"model": "uniform", "low": 0.0, "high": 0.002},
            "loss": {"model": "bernoulli", "p": 0.05},
        },
        **DOUBLE,
    )
    res = fd.simulate(sc)
    m = res.metrics
    assert m["status"] == "ok"
    assert m["messages_lost"] > 0 and m["messages_stale"] > 0
    assert m["disagreement_at_tf"] < 1e-3
