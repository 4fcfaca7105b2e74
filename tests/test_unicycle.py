"""Unicycle robots: the body follows from the hand exactly as the kinematics say."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import fwat_des as fd

RING = {"graphs": {"ring": {"generator": "cycle"}}, "schedule": [[0.0, "ring"]]}
FORMATION = {
    "agents": {
        "n": 4,
        "dynamics": "unicycle",
        "position0": {"uniform": [0.0, 1.5]},
        "heading0": [0.0, math.pi / 2, math.pi / 3, math.pi / 6],
        "offsets": [[0.0, 0.0], [1.0, 0.0], [1.0, -1.0], [0.0, -1.0]],
    },
    "protocol": {"law": "fwat-double", "eta": 2.0, "eta2": 2.0, "t1": 4.0},
    "time": {"t0": 0.0, "tf": 8.0},
}


def unicycle_rhs(ell, u):
    """Full body kinematics with the paper's inner loop (eq. robot_motion and the feedback
    linearisation), state (px, py, θ, v, ω), held hand acceleration u."""

    def f(_t, y):
        _px, _py, th, v, w = y
        c, s = math.cos(th), math.sin(th)
        gx = -s * v * w - ell * c * w * w
        gy = c * v * w - ell * s * w * w
        ax, ay = u[0] - gx, u[1] - gy
        return [c * v, s * v, w, c * ax + s * ay, (-s * ax + c * ay) / ell]

    return f


def test_body_matches_the_full_unicycle_ode_given_the_same_inputs(make):
    sc = make(
        {"sampling.period": 0.01, "time.end": 1.0, "log.every": 1, "seed": 3},
        topology=RING,
        **FORMATION,
    )
    res = fd.simulate(sc)
    st = res.states
    ell = sc.agents.hand_length
    times = np.unique(st.t.to_numpy())
    worst = {"p": 0.0, "theta": 0.0, "speed": 0.0, "omega": 0.0, "hand": 0.0}
    for i in range(4):
        rows = st[st.agent == i].sort_values("t")
        y = rows[["px", "py", "theta", "speed", "omega"]].to_numpy()[0]
        for k in range(len(times) - 1):
            u = rows[["ux", "uy"]].to_numpy()[k]
            sol = solve_ivp(
                unicycle_rhs(ell, u),
                (times[k], times[k + 1]),
                y,
                method="DOP853",
                rtol=1e-12,
                atol=1e-13,
            )
            y = sol.y[:, -1]
            des = rows.iloc[k + 1]
            worst["p"] = max(worst["p"], abs(y[0] - des.px), abs(y[1] - des.py))
            worst["theta"] = max(worst["theta"], abs(y[2] - des.theta))
            worst["speed"] = max(worst["speed"], abs(y[3] - des.speed))
            worst["omega"] = max(worst["omega"], abs(y[4] - des.omega))
            hand = (y[0] + ell * math.cos(y[2]), y[1] + ell * math.sin(y[2]))
            worst["hand"] = max(worst["hand"], abs(hand[0] - des.hx), abs(hand[1] - des.hy))
    assert worst["hand"] < 1e-9, (
        worst
    )  # the hand is exactly the held-acceleration double integrator
    assert worst["p"] < 1e-9 and worst["theta"] < 1e-8, worst
    assert worst["speed"] < 1e-8 and worst["omega"] < 1e-7, worst


def test_hand_is_body_plus_hand_length_to_round_off(make):
    res = fd.simulate(make({"time.end": 2.0, "log.every": 5}, topology=RING, **FORMATION))
    st = res.states
    ell = 0.1
    assert np.abs(st.px + ell * np.cos(st.theta) - st.hx).max() < 1e-14
    assert np.abs(st.py + ell * np.sin(st.theta) - st.hy).max() < 1e-14


def test_unicycle_hands_equal_double_integrators_with_the_same_law(make):
    """Each hand coordinate of a formation is a double integrator on x = h − h*: a double-
    integrator run per coordinate, from the same initial hand state, gives the same hands."""
    sc = make({"time.end": 2.0, "log.every": 10, "seed": 5}, topology=RING, **FORMATION)
    uni = fd.simulate(sc).states
    first = uni[uni.t == 0.0].sort_values("agent")
    ell = 0.1
    for c, (col, ucol) in enumerate((("hx", "ux"), ("hy", "uy"))):
        h0 = first[col].to_numpy()
        th = first.theta.to_numpy()
        v0 = first.speed.to_numpy() * (np.cos(th) if c == 0 else np.sin(th))  # at rest: 0
        offsets = [row[c] for row in FORMATION["agents"]["offsets"]]
        dbl = make(
            {"time.end": 2.0, "log.every": 10},
            topology=RING,
            agents={
                "n": 4,
                "dynamics": "double",
                "x0": h0.tolist(),
                "v0": v0.tolist(),
                "offsets": offsets,
            },
            protocol=FORMATION["protocol"],
            time=FORMATION["time"],
        )
        d = fd.simulate(dbl).states
        assert ell > 0
        np.testing.assert_allclose(d.x.to_numpy(), uni[col].to_numpy(), rtol=0, atol=1e-12)
        np.testing.assert_allclose(d.u.to_numpy(), uni[ucol].to_numpy(), rtol=1e-12, atol=1e-12)


def test_the_vectorised_headings_sines_and_cosines_are_maths():
    """``UnicycleArrays.turned`` takes each angle's sine and cosine from one ``cmath.exp`` of
    i·angle; they must be ``math.sin``'s and ``math.cos``'s bit for bit (the per-agent engine's
    heading uses those): checked on angles from 1e-300 to 1e300 in size, both signs, and on
    the special values (NaN stays NaN; ±∞ raises ``math.sin``'s ValueError)."""
    from fwat_des.model.dynamics_arrays import _sin_cos

    rng = np.random.default_rng(7)
    angles = rng.standard_normal(50_000) * 10.0 ** rng.uniform(-300, 300, 50_000)
    angles = np.concatenate([angles, rng.uniform(-50, 50, 50_000), [0.0, -0.0, 5e-324, np.nan]])
    sin, cos = _sin_cos(angles)
    want_sin = np.array([math.sin(a) for a in angles.tolist()])
    want_cos = np.array([math.cos(a) for a in angles.tolist()])
    fin = np.isfinite(want_sin)
    assert np.array_equal(sin[fin].view(np.int64), want_sin[fin].view(np.int64))
    assert np.array_equal(cos[fin].view(np.int64), want_cos[fin].view(np.int64))
    assert np.isnan(sin[~fin]).all() and np.isnan(cos[~fin]).all() and (~fin).sum() == 1
    for bad in (math.inf, -math.inf):
        with pytest.raises(ValueError):
            math.sin(bad)
        with pytest.raises(ValueError):
            _sin_cos(np.array([bad]))
