"""Oracles for fwat_des.reference_second (fwat-double: double integrators, unicycle hands).

Every expected value is derived here, independently of the module under test: the
per-agent lock-step from the law's sums over neighbours (pure Python floats), the tracking
error from its closed form, the continuous solution from a direct integration of the full
2n-dimensional system ``ẋ = v, v̇ = u(t, x, v)``, hands from the unicycle's formulas.
"""

from __future__ import annotations

import copy
import math
import warnings
from typing import Any

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp

import fwat_des.reference as ref
import fwat_des.reference.second_sampled as ref2
from fwat_des.model.clock import log_times_ns
from fwat_des.scenario import apply_overrides, load_scenario
from fwat_des.scenario.initial import initial_states

RING = [[0, 1], [1, 2], [2, 3], [3, 0]]
PATH = [[0, 1], [1, 2], [2, 3]]
SQUARE = [[0.0, 0.0], [1.0, 0.0], [1.0, -1.0], [0.0, -1.0]]
HEADINGS = [0.0, math.pi / 2, math.pi / 3, math.pi / 6]

# Example 2 of the paper: ring of 4, η = η2 = 2, t1 = 3, tf = 6
EXAMPLE2: dict[str, Any] = {
    "seed": 1,
    "time": {"t0": 0.0, "tf": 6.0, "end": 6.5},
    "agents": {
        "n": 4,
        "dynamics": "double",
        "x0": {"uniform": [0.0, 1.0]},
        "v0": {"uniform": [0.0, 0.5]},
    },
    "protocol": {"law": "fwat-double", "eta": 2.0, "eta2": 2.0, "t1": 3.0},
    "sampling": {"period": 1e-3},
    "log": {"every": 500},
    "topology": {"graphs": {"ring": {"edges": RING}}, "cycle": {"period": 1.0, "order": ["ring"]}},
}

# the formation of the paper: 4 unicycles on the ring, η = η2 = 2, t1 = 4, tf = 8
FORMATION: dict[str, Any] = {
    "seed": 1,
    "time": {"t0": 0.0, "tf": 8.0},
    "agents": {
        "n": 4,
        "dynamics": "unicycle",
        "position0": {"uniform": [0.0, 1.5]},
        "heading0": HEADINGS,
        "offsets": SQUARE,
    },
    "protocol": {"law": "fwat-double", "eta": 2.0, "eta2": 2.0, "t1": 4.0},
    "sampling": {"period": 1e-3},
    "log": {"every": 100},
    "topology": {"graphs": {"ring": {"edges": RING}}, "cycle": {"period": 8.0, "order": ["ring"]}},
}

#: p0 ~ U[0, 3]² with this seed: min initial tracking error ≈ −16.2 (the paper's Fig. 6: "e ≈ −15")
LARGE_SEED = 6


def make(base: dict[str, Any], overrides: dict[str, Any] | None = None, **sections: Any):
    d = copy.deepcopy(base)
    d.update(copy.deepcopy(sections))
    return load_scenario(apply_overrides(d, overrides or {}), warn=False)


def laplacian(edges: list[list[int]], n: int) -> np.ndarray:
    A = np.zeros((n, n))
    for i, j in edges:
        A[i, j] = A[j, i] = 1.0
    return np.diag(A.sum(axis=1)) - A


L_RING = laplacian(RING, 4)


def wide(df, column: str) -> np.ndarray:
    n = df.agent.nunique()
    return df[column].to_numpy().reshape(-1, n)


def at(df, t: float, column: str) -> np.ndarray:
    rows = df[df.t == t].sort_values("agent")
    assert len(rows), t
    return rows[column].to_numpy()


def hands(sc) -> tuple[np.ndarray, np.ndarray]:
    """The hand: h = p + ℓ(cos θ, sin θ), ḣ = (cos θ v − ℓ sin θ ω, sin θ v + ℓ cos θ ω)."""
    init = initial_states(sc)
    p, th, v, om = init["position"], init["heading"], init["speed"], init["omega"]
    ell = sc.agents.hand_length
    h = np.column_stack([p[:, 0] + ell * np.cos(th), p[:, 1] + ell * np.sin(th)])
    hv = np.column_stack(
        [np.cos(th) * v - ell * np.sin(th) * om, np.sin(th) * v + ell * np.cos(th) * om]
    )
    return h, hv


def closed_form_z(z_a, t_a: float, t, t1: float, eta2: float):
    """e(t) = ln(1 + (e^{e(ta)} − 1)((t1 − t)/(t1 − ta))^{η2})."""
    r = ((t1 - np.asarray(t)) / (t1 - t_a))[:, None]
    return np.log1p(np.expm1(np.asarray(z_a))[None, :] * r**eta2)


def matrix_u(t, x, v, L, eta, eta2, t1, tf):
    """Paper eq. control_2nd written out with ∂φ1/∂x, ∂φ1/∂t (for the direct integration)."""
    if t >= tf:
        return np.zeros_like(v)
    g = eta / (tf - t)
    E = np.exp(-L @ x)
    phi1 = -g * L @ E
    dphi_dx = g * L @ np.diag(E) @ L
    dphi_dt = -(g / (tf - t)) * L @ E
    u = -dphi_dx @ v - dphi_dt
    if t < t1:
        u -= (eta2 / (t1 - t)) * (1 - np.exp(-(v + phi1)))
    return u


#: What the reference (``rtol = 1e-12`` per step) is held to against :func:`direct` (ten
#: times tighter) on states of order 1: ten steps' worth of its local tolerance. The second-
#: order flow is not contracting (v integrates into x), so no a-priori bound holds; the
#: smallest margin seen (switching graphs) is 3× (3.5e-12).
DIRECT_TOLERANCE = 10 * 1e-12


def direct(x0, v0, laplacian_at, cuts, t_eval, eta, eta2, t1, tf):
    """The full system ẋ = v, v̇ = u integrated directly, piecewise between ``cuts``."""
    y = np.concatenate([x0, v0])
    n = len(x0)
    out = {}
    # the tracking gain η2/(t1 − t) makes the system stiff at t1: the tracking term is
    # switched off 1e-6 s early (z ≈ c·(1e-6)^{η2} is negligible there)
    t1_cut = t1 - 1e-6
    cuts = sorted(set(cuts) | {t1_cut})
    for a, b in zip(cuts[:-1], cuts[1:], strict=True):
        L = laplacian_at(a)
        ts = [t for t in t_eval if a <= t <= b]
        on = t1 if b <= t1_cut else -np.inf

        def f(t, yy, L=L, on=on):
            return np.concatenate([yy[n:], matrix_u(t, yy[:n], yy[n:], L, eta, eta2, on, tf)])

        sol = solve_ivp(f, (a, b), y, method="DOP853", rtol=1e-13, atol=1e-15, dense_output=True)
        assert sol.status == 0
        for t in ts:
            out[t] = sol.sol(t)
        y = sol.y[:, -1]
    return np.array([out[t][:n] for t in t_eval]), np.array([out[t][n:] for t in t_eval])


# --------------------------------------------------------------------------------------
# sampled vs an independent per-agent lock-step


SWITCHING = {
    "graphs": {"ring": {"edges": RING}, "path": {"edges": PATH}},
    "cycle": {"period": 0.5, "order": ["ring", "path"]},
    "empty_intervals": [[1.0, 1.5], [4.0, 4.25]],
}


def per_agent_lock_step(x0, v0, off, eta, eta2, cap, n_end: int):
    """The tracking law per agent, sums over neighbours, one coordinate, h = 0.01, tf = 6, t1 = 3.

    Sample k: graph ring/path alternating every 50 samples, none for 100 ≤ k < 150 and
    400 ≤ k < 425; H = (600 − k)h, H1 = (300 − k)h, capped at η/cap and η2/cap.
    """
    h = 0.01
    n = len(x0)
    nb_of = {}
    for name, edges in (("ring", RING), ("path", PATH)):
        nb: list[list[int]] = [[] for _ in range(n)]
        for i, j in edges:
            nb[i].append(j)
            nb[j].append(i)
        nb_of[name] = nb
    none: list[list[int]] = [[] for _ in range(n)]
    x, v = list(x0), list(v0)
    xs, vs, us = [], [], []
    for k in range(n_end + 1):
        if 100 <= k < 150 or 400 <= k < 425:
            nb = none
        else:
            nb = nb_of["ring" if (k // 50) % 2 == 0 else "path"]
        u = [0.0] * n
        if k < 600:
            H = max((600 - k) * h, eta / cap)
            g = eta / H
            y = [x[i] - off[i] for i in range(n)]
            s = [sum(y[j] - y[i] for j in nb[i]) for i in range(n)]
            r = [sum(v[j] - v[i] for j in nb[i]) for i in range(n)]
            for i in range(n):
                S1 = sum(math.exp(s[i]) - math.exp(s[j]) for j in nb[i])
                S2 = sum(math.exp(s[i]) * r[i] - math.exp(s[j]) * r[j] for j in nb[i])
                e = v[i] - g * S1
                u[i] = g * S2 + (g / H) * S1
                if k < 300:
                    H1 = max((300 - k) * h, eta2 / cap)
                    u[i] -= (eta2 / H1) * (1 - math.exp(-e))
        xs.append(list(x))
        vs.append(list(v))
        us.append(u)
        x = [x[i] + v[i] * h + u[i] * h * h / 2 for i in range(n)]
        v = [v[i] + u[i] * h for i in range(n)]
    return np.array(xs), np.array(vs), np.array(us)


def lock_step_scenario(dynamics: str):
    over = {"sampling.period": 0.01, "log.every": 1, "time.end": 6.2}
    guard = {"gain_cap": 50.0}
    if dynamics == "double":
        return make(
            EXAMPLE2,
            {**over, "agents.offsets": [0.3, -0.2, 0.0, 0.1]},
            topology=SWITCHING,
            protocol={**EXAMPLE2["protocol"], "guard": guard},
        )
    return make(
        FORMATION,
        {
            **over,
            "time.tf": 6.0,
            "protocol.t1": 3.0,
            "agents.v0": [0.2, -0.1, 0.0, 0.3],
            "agents.omega0": [0.5, 0.0, -1.0, 0.2],
        },
        topology=SWITCHING,
        protocol={**FORMATION["protocol"], "t1": 3.0, "guard": guard},
    )


@pytest.mark.parametrize("dynamics", ["double", "unicycle"])
def test_sampled_matches_independent_per_agent_lock_step(dynamics):
    sc = lock_step_scenario(dynamics)
    df = ref.sampled(sc)  # through the dispatch in fwat_des.reference
    assert df.attrs == {"status": "ok", "diverged_at": None}
    if dynamics == "double":
        init = initial_states(sc)
        coords = [(init["x"], init["v"], sc.agents.offsets, "x", "v", "u")]
    else:
        h0, hv0 = hands(sc)
        off = np.array(SQUARE)
        coords = [
            (h0[:, c], hv0[:, c], off[:, c], f"h{a}", f"hv{a}", f"u{a}") for c, a in enumerate("xy")
        ]
    for x0, v0, off, cx, cv, cu in coords:
        X, V, U = per_agent_lock_step(list(x0), list(v0), list(off), 2.0, 2.0, 50.0, 620)
        keep = slice(0, 591)  # to t = 5.9: the last samples before tf amplify round-off
        np.testing.assert_allclose(wide(df, cx)[keep], X[keep], rtol=1e-14, atol=1e-14)
        np.testing.assert_allclose(wide(df, cv)[keep], V[keep], rtol=1e-13, atol=1e-14)
        np.testing.assert_allclose(wide(df, cu)[keep], U[keep], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(wide(df, cx), X, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(wide(df, cu), U, rtol=1e-6, atol=1e-7)
        assert np.abs(U).max() > 1.0  # the law does something
        assert np.all(U[600:] == 0.0)


def test_sampled_frame_layout_columns_and_rows_between_samples():
    sc = make(EXAMPLE2, {"sampling.period": 0.1, "log.every": 3, "time.end": 6.25})
    df = ref2.sampled(sc)
    assert list(df.columns) == ["t", "agent", "x", "v", "u"]
    grid = np.array(log_times_ns(0.0, 6.0, 6.25, 0.1, 3)) / 1e9
    np.testing.assert_array_equal(df.t.to_numpy(), np.repeat(grid, 4))
    np.testing.assert_array_equal(df.agent.to_numpy(), np.tile(np.arange(4), len(grid)))
    # t = 6.25 is between the samples 6.2 and 6.3: closed form with τ = 0.05, u = 0 there
    full = ref2.sampled(make(EXAMPLE2, {"sampling.period": 0.1, "time.end": 6.25, "log.every": 1}))
    x62, v62 = at(full, 6.2, "x"), at(full, 6.2, "v")
    np.testing.assert_array_equal(at(df, 6.25, "u"), 0.0)
    np.testing.assert_allclose(at(df, 6.25, "x"), x62 + 0.05 * v62, rtol=0, atol=1e-15)
    # and before tf: x_k + v_k τ + u_k τ²/2 at t = 0.15 from the sample at 0.1
    mid = ref2.sampled(make(EXAMPLE2, {"sampling.period": 0.1, "time.end": 0.15, "log.every": 1}))
    np.testing.assert_array_equal(np.unique(mid.t), [0.0, 0.1, 0.15])
    x1, v1, u1 = at(mid, 0.1, "x"), at(mid, 0.1, "v"), at(mid, 0.1, "u")
    np.testing.assert_allclose(at(mid, 0.15, "x"), x1 + v1 * 0.05 + u1 * 0.05**2 / 2, atol=1e-15)
    np.testing.assert_allclose(at(mid, 0.15, "v"), v1 + u1 * 0.05, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(at(mid, 0.15, "u"), u1)
    # the update from the sample at 0 to the one at 0.1 is the same closed form with τ = h
    x0, v0, u0 = at(mid, 0.0, "x"), at(mid, 0.0, "v"), at(mid, 0.0, "u")
    np.testing.assert_allclose(x1, x0 + v0 * 0.1 + u0 * 0.1**2 / 2, rtol=0, atol=1e-15)
    np.testing.assert_allclose(v1, v0 + u0 * 0.1, rtol=0, atol=1e-15)
    uni = ref2.sampled(make(FORMATION, {"sampling.period": 0.5, "log.every": 1}))
    assert list(uni.columns) == ["t", "agent", "hx", "hy", "hvx", "hvy", "ux", "uy"]
    assert uni.agent.dtype.kind == "i"


def test_offsets_shift_positions_and_coordinates_decouple():
    off = [0.5, -1.0, 2.0, 0.25]
    sc_off = make(EXAMPLE2, {"agents.offsets": off, "log.every": 100})
    x0 = initial_states(sc_off)["x"]
    sc_zero = make(EXAMPLE2, {"agents.x0": (x0 - np.array(off)).tolist(), "log.every": 100})
    a, b = ref.sampled(sc_off), ref.sampled(sc_zero)
    early = np.unique(a.t) <= 5.5  # later, round-off near tf is amplified
    np.testing.assert_allclose((wide(a, "x") - off)[early], wide(b, "x")[early], atol=1e-13)
    np.testing.assert_allclose(wide(a, "u")[early], wide(b, "u")[early], atol=1e-12)
    np.testing.assert_allclose(wide(a, "x") - np.array(off), wide(b, "x"), atol=1e-8)
    times = [0.0, 2.0, 3.0, 5.0, 6.0]
    ca, cb = ref.continuous(sc_off, times), ref.continuous(sc_zero, times)
    np.testing.assert_allclose(wide(ca, "x") - np.array(off), wide(cb, "x"), atol=1e-12)
    # the y-coordinate of the hands is a double-integrator system of its own
    uni = make(FORMATION, {"log.every": 500})
    h0, hv0 = hands(uni)
    dbl = make(
        EXAMPLE2,
        {
            "agents.x0": h0[:, 1].tolist(),
            "agents.v0": hv0[:, 1].tolist(),
            "agents.offsets": [o[1] for o in SQUARE],
            "time.tf": 8.0,
            "time.end": 8.0,
            "protocol.t1": 4.0,
            "log.every": 500,
        },
    )
    su, sd = ref.sampled(uni), ref.sampled(dbl)
    early = np.unique(su.t) <= 7.5
    np.testing.assert_allclose(wide(su, "hy")[early], wide(sd, "x")[early], rtol=0, atol=1e-13)
    np.testing.assert_allclose(wide(su, "hvy")[early], wide(sd, "v")[early], rtol=0, atol=1e-13)
    np.testing.assert_allclose(wide(su, "hy"), wide(sd, "x"), rtol=0, atol=1e-8)
    cu, cd = ref.continuous(uni, times), ref.continuous(dbl, times)
    np.testing.assert_allclose(wide(cu, "hy"), wide(cd, "x"), rtol=0, atol=1e-12)


# --------------------------------------------------------------------------------------
# continuous: closed forms and a direct integration


def test_continuous_matches_direct_integration_fixed_graph():
    sc = make(EXAMPLE2)
    init = initial_states(sc)
    t_eval = [0.0, 0.5, 1.0, 2.0, 2.9, 2.999, 3.0, 3.5, 4.0, 5.0, 5.5]
    X, V = direct(init["x"], init["v"], lambda t: L_RING, [0.0, 3.0, 5.5], t_eval, 2, 2, 3, 6)
    df = ref.continuous(sc, t_eval)
    # DIRECT_TOLERANCE (x; ten times that for v, whose scale g·λ·|x| is up to ~10 here)
    np.testing.assert_allclose(wide(df, "x"), X, rtol=0, atol=DIRECT_TOLERANCE)
    np.testing.assert_allclose(wide(df, "v"), V, rtol=0, atol=10 * DIRECT_TOLERANCE)
    U = np.array([matrix_u(t, X[k], V[k], L_RING, 2, 2, 3, 6) for k, t in enumerate(t_eval)])
    np.testing.assert_allclose(wide(df, "u"), U, rtol=0, atol=1e-9)


def test_continuous_matches_direct_integration_with_switches_and_empty_intervals():
    sc = make(EXAMPLE2, topology=SWITCHING)
    init = initial_states(sc)

    def lap(t):
        if 1.0 <= t < 1.5 or 4.0 <= t < 4.25:
            return np.zeros((4, 4))
        return laplacian(RING if int(t / 0.5 + 1e-9) % 2 == 0 else PATH, 4)

    cuts = sorted({0.5 * k for k in range(12)} | {4.25, 5.75})
    t_eval = [0.25, 0.75, 1.25, 1.75, 2.999, 3.0, 3.75, 4.1, 4.5, 5.0, 5.75]
    X, V = direct(init["x"], init["v"], lap, cuts, t_eval, 2, 2, 3, 6)
    df = ref.continuous(sc, t_eval)
    # DIRECT_TOLERANCE (x; ten times that for v, whose scale g·λ·|x| is up to ~10 here)
    np.testing.assert_allclose(wide(df, "x"), X, rtol=0, atol=DIRECT_TOLERANCE)
    np.testing.assert_allclose(wide(df, "v"), V, rtol=0, atol=10 * DIRECT_TOLERANCE)
    # switches after t1 leave z = v + φ1 ≠ 0 (constant until the next switch), so this is
    # not the single-integrator fwat law from x(t1); but 1ᵀφ1 = 0 for every graph, so
    # mean(z) = mean(z(t1)) = 0: the average of x is still preserved from t1 on, x(tf) is
    # its consensus and v(tf) = 0 (the last graph is connected)
    L_last = laplacian(PATH, 4)  # [5.5, 6)
    z = V[-1] - (2.0 / 0.25) * L_last @ np.exp(-L_last @ X[-1])
    assert np.abs(z).max() > 1e-3 and abs(z.mean()) < 1e-13
    late = ref.continuous(sc, [3.0, 6.0, 6.5])
    x_t1, x_tf = at(late, 3.0, "x"), at(late, 6.0, "x")
    np.testing.assert_allclose(x_tf, x_t1.mean(), rtol=0, atol=1e-9)
    np.testing.assert_allclose(at(late, 6.0, "v"), 0.0, rtol=0, atol=1e-14)  # mean(z) exactly
    np.testing.assert_allclose(at(late, 6.5, "x"), x_tf, rtol=0, atol=1e-14)


def test_continuous_empty_interval_over_tf_keeps_velocity_after_tf():
    # no edges on [4.5, 6.5): from 4.5 on u = 0, so v(tf) = v(4.5) ≠ 0 and x drifts past tf
    topo = {**EXAMPLE2["topology"], "empty_intervals": [[4.5, 6.5]]}
    sc = make(EXAMPLE2, topology=topo)
    df = ref.continuous(sc, [4.5, 5.0, 6.0, 6.5])
    X, V, U = wide(df, "x"), wide(df, "v"), wide(df, "u")
    assert np.abs(V[0]).max() > 1e-4
    assert np.all(V == V[0]) and np.all(U == 0.0)
    np.testing.assert_allclose(
        X[1:], X[0] + np.array([0.5, 1.5, 2.0])[:, None] * V[0], rtol=0, atol=1e-15
    )
    assert np.ptp(X[2]) > 1e-4  # no consensus at tf
    s = ref.sampled(make(EXAMPLE2, {"log.every": 250}, topology=topo))
    assert np.all(wide(s, "u")[np.unique(s.t) >= 4.5] == 0.0)


def test_continuous_tracking_error_closed_form_and_average():
    sc = make(EXAMPLE2)
    init = initial_states(sc)
    x0, v0 = init["x"], init["v"]
    t = np.concatenate([np.linspace(0.0, 3.0, 31), [3.0 - 1e-6], np.linspace(3.5, 6.5, 7)])
    df = ref.continuous(sc, t)
    tt = np.unique(t)
    X, V = wide(df, "x"), wide(df, "v")
    live = tt < 6.0
    g = 2.0 / (6.0 - tt[live])
    Z = V[live] - g[:, None] * (np.exp(-X[live] @ L_RING) @ L_RING)  # e = v + φ1
    z0 = v0 - (2.0 / 6.0) * L_RING @ np.exp(-L_RING @ x0)
    assert np.abs(z0).min() > 0.05
    before = tt[live] < 3.0
    want = closed_form_z(z0, 0.0, tt[live][before], 3.0, 2.0)
    np.testing.assert_allclose(Z[before], want, rtol=0, atol=1e-12)
    np.testing.assert_allclose(Z[~before], 0.0, rtol=0, atol=1e-12)  # z(t1) = 0, and on
    # the average of x is preserved from t1 on, not before
    mean = X.mean(axis=1)
    np.testing.assert_allclose(mean[tt >= 3.0], mean[tt == 3.0][0], rtol=0, atol=1e-13)
    assert abs(mean[tt == 3.0][0] - x0.mean()) > 0.1
    # ẋ = v: central differences of x
    d = 1e-5
    probe = np.array([0.5, 2.0, 4.0, 5.0])
    Xp = wide(ref.continuous(sc, probe + d), "x")
    Xm = wide(ref.continuous(sc, probe - d), "x")
    Vp = wide(ref.continuous(sc, probe), "v")
    np.testing.assert_allclose((Xp - Xm) / (2 * d), Vp, rtol=0, atol=1e-8)


def test_continuous_consensus_at_tf_and_rest_after():
    sc = make(EXAMPLE2)
    t = np.array([5.0, 5.9, 6.0 - 1e-3, 6.0 - 1e-6, 6.0, 6.25, 6.5])
    df = ref.continuous(sc, t)
    X, V, U = wide(df, "x"), wide(df, "v"), wide(df, "u")
    assert np.ptp(X[4]) < 1e-8
    assert np.ptp(X[0]) > 1e-6  # not trivially at consensus earlier
    assert np.all(V[4:] == 0.0) and np.all(U[4:] == 0.0)
    # v → 0 as t → tf; v = g·L e^{−Lx} carries the error g·λmax²·δx (δx ≈ 1e-12)
    assert np.abs(V[1]).max() < 1e-8 and np.abs(V[2]).max() < 1e-5
    assert np.all(X[5:] == X[4])
    init = initial_states(sc)
    # x(tf) = the average of x(t1), not of x(t0)
    x_t1 = at(ref.continuous(sc, [3.0]), 3.0, "x")
    np.testing.assert_allclose(X[4], x_t1.mean(), rtol=0, atol=1e-12)
    assert abs(X[4].mean() - init["x"].mean()) > 0.1


def test_empty_interval_tracking_drives_v_to_zero_closed_form():
    # no edges during [1, 2) ⊂ [t0, t1): φ1 = 0, z = v, v(t) = closed form, x = x(1) + ∫ v
    topo = {**EXAMPLE2["topology"], "empty_intervals": [[1.0, 2.0]]}
    sc = make(EXAMPLE2, {"sampling.period": 1e-3, "log.every": 100}, topology=topo)
    t = np.linspace(1.0, 1.9, 10)
    df = ref.continuous(sc, t)
    X, V, U = wide(df, "x"), wide(df, "v"), wide(df, "u")
    v_a, x_a = V[0], X[0]
    want = closed_form_z(v_a, 1.0, t, 3.0, 2.0)
    np.testing.assert_allclose(V, want, rtol=0, atol=1e-13)
    np.testing.assert_allclose(U, -(2.0 / (3.0 - t))[:, None] * (1 - np.exp(-V)), atol=1e-12)
    for k in (3, 9):
        for i in range(4):

            def vi(s, i=i):
                return math.log1p(math.expm1(v_a[i]) * ((3.0 - s) / 2.0) ** 2)

            integral = quad(vi, 1.0, t[k], epsabs=1e-14, epsrel=1e-13)[0]
            assert X[k, i] == pytest.approx(x_a[i] + integral, abs=1e-12)
    # the sampled law there is the tracking term alone: u_k = −(η2/(t1 − t_k))(1 − e^{−v_k})
    s = ref.sampled(make(EXAMPLE2, {"log.every": 1}, topology=topo))
    ts = np.unique(s.t)
    inside = (ts >= 1.0) & (ts < 2.0)
    Vs, Us = wide(s, "v")[inside], wide(s, "u")[inside]
    np.testing.assert_allclose(
        Us, -(2.0 / (3.0 - ts[inside]))[:, None] * (1 - np.exp(-Vs)), rtol=1e-13, atol=1e-15
    )
    np.testing.assert_allclose(Vs[::100], want, rtol=0, atol=5e-4)  # h = 1e-3 vs closed form


def test_empty_interval_after_t1_holds_velocity():
    # after t1 there is no tracking term: without neighbours u = 0, v constant, x linear
    topo = {**EXAMPLE2["topology"], "empty_intervals": [[4.0, 4.5]]}
    sc = make(EXAMPLE2, {"log.every": 1}, topology=topo)
    s = ref.sampled(sc)
    ts = np.unique(s.t)
    inside = (ts >= 4.0) & (ts < 4.5)
    assert np.all(wide(s, "u")[inside] == 0.0)
    assert np.all(wide(s, "v")[inside] == wide(s, "v")[ts == 4.0])
    c = ref.continuous(sc, [4.0, 4.2, 4.5, 6.0])
    V, X = wide(c, "v"), wide(c, "x")
    np.testing.assert_allclose(V[1], V[0], rtol=0, atol=0)
    np.testing.assert_allclose(X[2], X[0] + 0.5 * V[0], rtol=0, atol=1e-14)
    assert np.ptp(X[3]) < 1e-8


def test_continuous_huge_tracking_errors_exact_with_eta2_two():
    # no edges on [0, 3.5): z = v, x(t1) = x0 + ∫ ln(1 + (e^{v0} − 1)(1 − t/t1)²) dt, which for
    # η2 = 2 is elementary: t1·F(v0) with F(v) = ∫_0^1 ln(1 + c r²) dr, c = e^v − 1
    def F(v: float) -> float:
        if v > 0:
            c = math.expm1(v)
            return math.log1p(c) - 2 + 2 * math.atan(math.sqrt(c)) / math.sqrt(c)
        a = math.sqrt(-math.expm1(v))  # c = −a², ln((1 + a)/(1 − a)) = 2 ln(1 + a) − v
        return v - 2 + (2 * math.log1p(a) - v) / a

    v0 = [85.0, -85.0, 20.0, -20.0]  # e^{±85}: far beyond what expm1/log1p alone resolve
    topo = {**EXAMPLE2["topology"], "empty_intervals": [[0.0, 3.5]]}
    sc = make(EXAMPLE2, {"agents.x0": [0.0, 1.0, 2.0, 3.0], "agents.v0": v0}, topology=topo)
    df = ref.continuous(sc, [0.0, 1e-6, 3.0, 3.25])
    X, V = wide(df, "x"), wide(df, "v")
    np.testing.assert_array_equal(V[0], v0)
    np.testing.assert_allclose(V[1], closed_form_z(v0, 0.0, [1e-6], 3.0, 2.0)[0], atol=1e-12)
    x_t1 = np.array([0.0, 1.0, 2.0, 3.0]) + 3.0 * np.array([F(v) for v in v0])
    np.testing.assert_allclose(X[2], x_t1, rtol=1e-11, atol=1e-10)  # measured ≤ 2e-12·|x|, 2e-11
    assert np.all(V[2:] == 0.0) and np.all(X[3] == X[2])  # z(t1) = 0; after t1, no edges


def test_sampled_tracking_error_approaches_closed_form_at_order_one():
    errs = []
    t_eval = 1.5
    for m in (1, 2, 4):
        sc = make(EXAMPLE2, {"sampling.period": 1e-3 / m, "log.every": 500 * m})
        df = ref.sampled(sc)
        x, v = at(df, t_eval, "x"), at(df, t_eval, "v")
        e = v - (2.0 / (6.0 - t_eval)) * L_RING @ np.exp(-L_RING @ x)
        init = initial_states(sc)
        e0 = init["v"] - (2.0 / 6.0) * L_RING @ np.exp(-L_RING @ init["x"])
        errs.append(np.abs(e - closed_form_z(e0, 0.0, [t_eval], 3.0, 2.0)[0]).max())
    errs = np.array(errs)
    order = np.log2(errs[:-1] / errs[1:])
    assert errs[0] < 1e-3 and np.all((order > 0.8) & (order < 1.2)), (errs, order)


def test_sampled_converges_to_continuous_at_order_one():
    errs = []
    t_eval = 4.5  # in (t1, tf)
    for m in (1, 2, 4):
        sc = make(EXAMPLE2, {"sampling.period": 1e-3 / m, "log.every": 500 * m})
        x_s = at(ref.sampled(sc), t_eval, "x")
        x_c = ref.continuous(sc, [t_eval]).x.to_numpy()
        errs.append(np.abs(x_s - x_c).max())
    errs = np.array(errs)
    order = np.log2(errs[:-1] / errs[1:])
    assert np.all((order > 0.8) & (order < 1.2)), (errs, order)


# --------------------------------------------------------------------------------------
# formation (unicycle hands)


def test_formation_sampled_tracks_continuous_and_forms_the_square():
    sc = make(FORMATION)
    z0 = hands(sc)[1] - (2.0 / 8.0) * L_RING @ np.exp(-L_RING @ (hands(sc)[0] - SQUARE))
    assert -3.0 < z0.min() < -1.0  # a moderate initial tracking error (≈ −1.9)
    s = ref.sampled(sc)
    assert s.attrs["status"] == "ok"
    t = np.unique(s.t)
    c = ref.continuous(sc, t)
    for col in ("hx", "hy"):
        assert np.abs(s[col].to_numpy() - c[col].to_numpy()).max() < 3e-4  # measured 1.6e-4
    for df, tol in ((c, 1e-9), (s, 1e-4)):
        H = np.column_stack([at(df, 8.0, "hx"), at(df, 8.0, "hy")])
        np.testing.assert_allclose(H - H[0], np.array(SQUARE), rtol=0, atol=tol)
    assert np.all(c[c.t >= 8.0][["hvx", "hvy", "ux", "uy"]].to_numpy() == 0.0)


def test_formation_large_initial_error_sampled_overflows_within_10ms():
    sc = make(
        FORMATION, {"seed": LARGE_SEED, "agents.position0": {"uniform": [0.0, 3.0]}, "log.every": 1}
    )
    h0, hv0 = hands(sc)
    z0 = hv0 - (2.0 / 8.0) * L_RING @ np.exp(-L_RING @ (h0 - SQUARE))
    assert z0.min() < -15.0  # e^{−z} ≈ 1e7: accelerations of order 1e6 m/s² at t0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        df = ref.sampled(sc)
    assert df.attrs["status"] == "diverged"
    assert 0.0 < df.attrs["diverged_at"] <= 0.01
    assert len(df) and df.t.max() < df.attrs["diverged_at"]
    assert np.all(np.isfinite(df.drop(columns=["t", "agent"]).to_numpy()))
    assert np.abs(df[["ux", "uy"]].to_numpy()).max() > 1e6
    # the continuous solution is fine there (a direct integration of the full system agrees
    # before t1) and forms the square
    t_eval = [1e-6, 1e-3, 0.01, 1.0, 3.0]
    X, V = direct(
        h0[:, 1] - 1.0 * np.array(SQUARE)[:, 1],
        hv0[:, 1],
        lambda t: L_RING,
        [0.0, 3.0],
        t_eval,
        2,
        2,
        4,
        8,
    )
    c = ref.continuous(sc, t_eval)
    np.testing.assert_allclose(wide(c, "hy") - np.array(SQUARE)[:, 1], X, rtol=0, atol=1e-11)
    np.testing.assert_allclose(wide(c, "hvy"), V, rtol=0, atol=1e-10)
    c = ref.continuous(sc, [0.0, 0.01, 4.0, 8.0])
    H = np.column_stack([at(c, 8.0, "hx"), at(c, 8.0, "hy")])
    np.testing.assert_allclose(H - H[0], np.array(SQUARE), rtol=0, atol=1e-8)


# --------------------------------------------------------------------------------------
# guards, divergence, rejections


def test_sampled_guards_freeze_and_input_limit():
    sc = make(
        EXAMPLE2,
        {"log.every": 1, "protocol.guard.freeze_before": 0.5, "protocol.guard.input_limit": 0.2},
    )
    df = ref.sampled(sc)
    t = np.unique(df.t)
    U, V = wide(df, "u"), wide(df, "v")
    assert np.abs(U).max() == 0.2
    assert np.all(U[t >= 5.5] == 0.0) and np.abs(U[(t >= 5.4) & (t < 5.5)]).max() > 0
    assert np.all(V[t >= 5.5] == V[t == 5.5])


def test_sampled_blowup_threshold_and_clean_divergence():
    free = ref.sampled(make(EXAMPLE2, {"log.every": 1}))
    first = free[free.x.abs() > 1.05].t.min()  # x reaches 1.09 in Example 2
    df = ref.sampled(make(EXAMPLE2, {"log.blowup": 1.05, "log.every": 1}))
    assert df.attrs["status"] == "diverged"
    assert df.attrs["diverged_at"] == pytest.approx(first, abs=1e-12)
    assert df.t.max() < first and len(df) == len(free[free.t < first])
    np.testing.assert_array_equal(df.x.to_numpy(), free[free.t < first].x.to_numpy())


@pytest.mark.parametrize(
    "guard", [{"gain_cap": 10.0}, {"freeze_before": 0.1}, {"input_limit": 1.0}]
)
def test_continuous_rejects_guards(guard):
    name = next(iter(guard))
    sc = make(EXAMPLE2, {f"protocol.guard.{name}": guard[name]})
    with pytest.raises(ValueError, match=f"protocol.guard.{name}"):
        ref.continuous(sc, [1.0])


def test_rejects_other_laws_and_times_outside():
    sc = make(EXAMPLE2)
    with pytest.raises(ValueError, match="t0, end"):
        ref.continuous(sc, [7.0])
    single = load_scenario(
        {
            "time": {"tf": 1.0},
            "agents": {"n": 2, "x0": [0.0, 1.0]},
            "protocol": {"law": "fwat", "eta": 1.0},
            "sampling": {"period": 0.1},
            "topology": {
                "graphs": {"g": {"edges": [[0, 1]]}},
                "cycle": {"period": 1.0, "order": ["g"]},
            },
        },
        warn=False,
    )
    with pytest.raises(ValueError, match="fwat-double"):
        ref2.sampled(single)
    assert "fwat-double" in ref.LAWS


@pytest.mark.slow
def test_formation_large_initial_error_needs_h_1e_6_to_track():
    # measured (seed 6, p0 ~ U[0, 3]²): max hand error vs continuous 45 m at h = 1e-5,
    # 10.7 m at h = 5e-6, 1.3e-4 m at h = 1e-6 (8e6 samples, minutes)
    sc = make(FORMATION, {"seed": LARGE_SEED, "agents.position0": {"uniform": [0.0, 3.0]}})
    for h, tracks in ((1e-5, False), (1e-6, True)):
        sch = make(
            FORMATION,
            {
                "seed": LARGE_SEED,
                "agents.position0": {"uniform": [0.0, 3.0]},
                "sampling.period": h,
                "log.every": round(0.5 / h),
            },
        )
        s = ref.sampled(sch)
        assert s.attrs["status"] == "ok"
        c = ref.continuous(sc, np.unique(s.t))
        err = np.abs(s[["hx", "hy"]].to_numpy() - c[["hx", "hy"]].to_numpy()).max()
        assert (err < 1e-3) == tracks, (h, err)
