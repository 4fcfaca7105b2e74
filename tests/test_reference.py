"""Oracles for fwat_des.reference: closed forms, sampled product formulas, an independent
per-agent lock-step, guards, divergence and the h → 0 convergence order.

Every expected value is derived here, independently of the module under test: Laplacians are
built by hand, modal solutions from ``numpy.linalg.eigh``, the per-agent lock-step from the
the law's sums over neighbours.
"""

from __future__ import annotations

import copy
import math
import warnings
from typing import Any

import numpy as np
import pytest
from conftest import BASE, integration_bound, roundoff_bound
from conftest import EXAMPLE1_GRAPHS as EXAMPLE1
from scipy.linalg import expm

import fwat_des.reference as ref
from fwat_des.model.clock import log_times_ns
from fwat_des.scenario import apply_overrides, load_scenario
from fwat_des.scenario.initial import initial_states

LAW_PARAMS = {
    "fwat": {"eta": 3.0},
    "pal": {"eta": 3.0},
    "pt-linear": {"kappa": 1.0},
    "linear": {"k": 1.0},
    "finite-time": {"k": 0.3, "alpha": 0.5},
    "fixed-time": {"a": 0.3, "b": 0.3, "mu": 0.5, "nu": 1.5},
}


def make(overrides: dict[str, Any] | None = None, **sections: Any):
    """Example 1 of the paper with whole sections replaced and dotted paths set."""
    d = copy.deepcopy(BASE)
    d.update(copy.deepcopy(sections))
    return load_scenario(apply_overrides(d, overrides or {}), warn=False)


def law_section(law: str, **extra: Any) -> dict[str, Any]:
    return {"law": law, **LAW_PARAMS[law], **extra}


def single_graph(edges: list[list[int]]) -> dict[str, Any]:
    return {"graphs": {"g": {"edges": edges}}, "cycle": {"period": 1.0, "order": ["g"]}}


RING5 = [[0, 1], [1, 2], [2, 3], [3, 4], [4, 0]]


def hand_laplacian(edges: list[list[int]], n: int) -> np.ndarray:
    A = np.zeros((n, n))
    for i, j in edges:
        A[i, j] = A[j, i] = 1.0
    return np.diag(A.sum(axis=1)) - A


def states(df, t: float) -> np.ndarray:
    """x of every agent at log time t (exact float match)."""
    rows = df[df.t == t].sort_values("agent")
    assert len(rows), t
    return rows.x.to_numpy()


def wide(df, column: str) -> np.ndarray:
    """A long frame's column as (times, n)."""
    n = df.agent.nunique()
    return df[column].to_numpy().reshape(-1, n)


# --------------------------------------------------------------------------------------
# continuous: closed forms


def _two_agent(law: str, x0: list[float], **protocol: Any):
    return make(
        {"time.end": 5.0},
        agents={"n": 2, "x0": x0},
        protocol={"law": law, **protocol},
        topology=single_graph([[0, 1]]),
    )


TIMES = np.concatenate([np.linspace(0.0, 5.0, 51), [4.0 - 1e-3, 4.0 - 1e-6, 4.0 - 1e-9]])


def test_continuous_fwat_two_agents_artanh_closed_form():
    eta, x0 = 2.0, [0.1, 1.3]
    df = ref.continuous(_two_agent("fwat", x0, eta=eta), TIMES)
    t = np.unique(TIMES)
    X = wide(df, "x")
    # d = x1 − x0: dd/dτ = −4 sinh d, so tanh(d/2) = tanh(d0/2)·e^{−4τ}, e^{−τ/η} = (tf−t)/tf
    d0, m0 = x0[1] - x0[0], np.mean(x0)
    r = np.maximum(4.0 - t, 0.0) / 4.0
    d = 2 * np.arctanh(np.tanh(d0 / 2) * r ** (4 * eta))
    # the difference of two states errs by at most twice a state's bound
    err_d = 2 * integration_bound(df, scale=max(x0), n=2)
    err_mean = roundoff_bound(df, scale=max(x0), n=2)
    np.testing.assert_allclose(X[:, 1] - X[:, 0], d, rtol=0, atol=err_d)
    np.testing.assert_allclose(X.mean(axis=1), m0, rtol=0, atol=err_mean)
    np.testing.assert_allclose(X[t >= 4.0], m0, rtol=0, atol=err_d / 2 + err_mean)
    # u0 = g(e^{s0} − e^{s1}) = 2g sinh d, u1 = −u0; 0 from tf on. An error δ in d moves
    # 2 sinh d by at most 2·cosh(d0)·δ; the exponentials add a few ulps (rtol 1e-13)
    U = wide(df, "u")
    before = t <= 3.9
    g = eta / (4.0 - t[before])
    err_u = 2 * math.cosh(d0) * err_d
    np.testing.assert_allclose(U[before, 0] / g, 2 * np.sinh(d[before]), rtol=1e-13, atol=err_u)
    np.testing.assert_allclose(U[before, 1], -U[before, 0], rtol=1e-12)
    assert np.all(U[t >= 4.0] == 0.0)


def test_continuous_pal_two_agents_closed_form_mean_rises():
    eta, x0 = 1.5, [0.2, 1.0]
    df = ref.continuous(_two_agent("pal", x0, eta=eta), TIMES)
    t = np.unique(TIMES)
    X = wide(df, "x")
    # dx0/dτ = e^d − 1, dx1/dτ = e^{−d} − 1: dd/dτ = −2 sinh d, dm/dτ = cosh d − 1,
    # so tanh(d/2) = tanh(d0/2)·r^{2η} and m = m0 + ln cosh(d0/2) − ln cosh(d/2)
    d0, m0 = x0[1] - x0[0], np.mean(x0)
    r = np.maximum(4.0 - t, 0.0) / 4.0
    d = 2 * np.arctanh(np.tanh(d0 / 2) * r ** (2 * eta))
    m = m0 + np.log(np.cosh(d0 / 2)) - np.log(np.cosh(d / 2))
    scale = max(x0) + math.log(math.cosh(d0 / 2))  # the mean rises: the states stay below this
    err_d = 2 * integration_bound(df, scale=scale, n=2)
    np.testing.assert_allclose(X[:, 1] - X[:, 0], d, rtol=0, atol=err_d)
    # the mean errs by a state's bound, plus what an error in d feeds it through
    # ∂(cosh d − 1)/∂d = sinh d: at most err_d·∫ sinh d dτ = err_d·d0/2 (dd/dτ = −2 sinh d)
    err_m = err_d / 2 + err_d * d0 / 2
    np.testing.assert_allclose(X.mean(axis=1), m, rtol=0, atol=err_m)
    assert X[-1].mean() > m0 + 0.07  # the mean only rises: ln cosh(0.4) ≈ 0.0768
    U = wide(df, "u")
    before = t <= 3.9
    g = eta / (4.0 - t[before])
    # an error δ in d moves e^{±d} − 1 by at most e^{d0}·δ
    err_u = math.exp(d0) * err_d
    np.testing.assert_allclose(U[before, 0] / g, np.exp(d[before]) - 1, rtol=1e-13, atol=err_u)
    np.testing.assert_allclose(U[before, 1] / g, np.exp(-d[before]) - 1, rtol=1e-13, atol=err_u)


X5 = np.array([0.9, -0.3, 0.4, 1.7, 0.0])


def ring5(law: str, overrides: dict[str, Any] | None = None, **protocol: Any):
    """A fixed ring of 5 with x0 = X5, end = 5 unless overridden."""
    return make(
        {"time.end": 5.0, **(overrides or {})},
        agents={"n": 5, "x0": X5.tolist()},
        protocol={"law": law, **protocol},
        topology=single_graph(RING5),
    )


def test_continuous_pt_linear_ring_modal_solution():
    kappa = 0.7
    x0 = X5
    df = ref.continuous(ring5("pt-linear", kappa=kappa), TIMES)
    t = np.unique(TIMES)
    lam, V = np.linalg.eigh(hand_laplacian(RING5, 5))
    lam = np.maximum(lam, 0.0)  # λ1 = 0 (eigh may give −1e-16, and 0^{−ε} = inf at tf)
    r = np.maximum(4.0 - t, 0.0) / 4.0
    delta = (V.T @ x0)[None, :] * r[:, None] ** (kappa * lam[None, :])
    err_x = integration_bound(df, scale=np.abs(x0).max(), n=5)
    np.testing.assert_allclose(wide(df, "x"), delta @ V.T, rtol=0, atol=err_x)
    np.testing.assert_allclose(wide(df, "x")[t >= 4.0], x0.mean(), rtol=0, atol=err_x)
    before = t <= 3.9
    u = -(kappa / (4.0 - t[before]))[:, None] * (delta[before] @ V.T @ hand_laplacian(RING5, 5))
    # u = −g·L x: an error in x is multiplied by at most g·λmax (λmax ≤ 4 on a ring)
    err_u = (kappa / (4.0 - t[before]))[:, None] * 4 * err_x
    assert np.all(np.abs(wide(df, "u")[before] - u) <= err_u)


def test_continuous_pt_linear_below_bound_still_reaches_limit_at_tf():
    kappa = 0.05  # κλ2 ≈ 0.07: the modes are still ~8% of x0 with 1e-15 s left
    t = np.array([3.0, 4.0 - 1e-12, np.nextafter(4.0, 0.0), 4.0, 5.0])
    df = ref.continuous(ring5("pt-linear", kappa=kappa), t)
    lam, V = np.linalg.eigh(hand_laplacian(RING5, 5))
    lam = np.maximum(lam, 0.0)
    r = (4.0 - t[:3]) / 4.0
    X = wide(df, "x")
    modal = ((V.T @ X5)[None, :] * r[:, None] ** (kappa * lam[None, :])) @ V.T
    np.testing.assert_allclose(X[:3], modal, rtol=0, atol=1e-10)
    assert np.ptp(X[2]) > 0.05
    np.testing.assert_allclose(X[3:], X5.mean(), rtol=0, atol=1e-8)


def test_continuous_linear_switching_matches_expm():
    k = 0.8
    x0 = np.array([0.9, -0.3, 0.4, 1.7, 0.0])
    path = [[0, 1], [1, 2], [2, 3], [3, 4]]
    sc = make(
        {"time.end": 5.0},
        agents={"n": 5, "x0": x0.tolist()},
        protocol={"law": "linear", "k": k},
        topology={
            "graphs": {"ring": {"edges": RING5}, "path": {"edges": path}},
            "schedule": [[0.0, "ring"], [1.5, "path"]],
        },
    )
    times = [0.0, 0.5, 1.5, 2.0, 4.0, 5.0]
    df = ref.continuous(sc, times)
    X = wide(df, "x")
    L1, L2 = hand_laplacian(RING5, 5), hand_laplacian(path, 5)
    x15 = expm(-k * L1 * 1.5) @ x0
    want = [expm(-k * L1 * s) @ x0 for s in (0.0, 0.5)]
    want += [expm(-k * L2 * (s - 1.5)) @ x15 for s in (1.5, 2.0, 4.0, 5.0)]
    err_x = integration_bound(df, scale=np.abs(x0).max(), n=5)
    np.testing.assert_allclose(X, np.array(want), rtol=0, atol=err_x)
    # no tf: the input keeps acting after tf
    U = wide(ref.continuous(sc, [5.0]), "u")
    # u = −k·L x: an error in x is multiplied by at most k·λmax (λmax ≤ 4 on a path)
    np.testing.assert_allclose(U[0], -k * L2 @ want[-1], rtol=0, atol=k * 4 * err_x)
    assert np.abs(U).max() > 1e-3


def test_continuous_finite_time_two_agents_settles_in_finite_time():
    k, alpha, x0 = 0.5, 0.5, [0.0, 1.0]
    sc = _two_agent("finite-time", x0, k=k, alpha=alpha)
    df = ref.continuous(sc, TIMES)
    t = np.unique(TIMES)
    # dd/dt = −2k d^α: d^{1−α} = d0^{1−α} − 2k(1−α)t, zero from T* = d0^{1−α}/(2k(1−α)) = 2
    d = np.maximum(1.0 - 2 * k * (1 - alpha) * t, 0.0) ** (1 / (1 - alpha))
    X = wide(df, "x")
    np.testing.assert_allclose(X[:, 1] - X[:, 0], d, rtol=0, atol=1e-9)
    np.testing.assert_allclose(X.mean(axis=1), 0.5, rtol=0, atol=1e-13)
    assert np.all(X[t >= 2.01] == X[-1]) and np.all(wide(df, "u")[t >= 2.01] == 0.0)


def test_continuous_fixed_time_two_agents_arctan_closed_form():
    a, b, x0 = 0.4, 0.9, [0.0, 3.0]
    sc = _two_agent("fixed-time", x0, a=a, b=b, mu=0.5, nu=1.5)
    df = ref.continuous(sc, TIMES)
    t = np.unique(TIMES)
    # dd/dt = −2(a d^{1/2} + b d^{3/2}); w = √d: dw/dt = −(a + b w²), so
    # arctan(w·√(b/a)) = arctan(w0·√(b/a)) − √(ab)·t
    phase = np.maximum(np.arctan(math.sqrt(3.0 * b / a)) - math.sqrt(a * b) * t, 0.0)
    d = (a / b) * np.tan(phase) ** 2
    X = wide(df, "x")
    np.testing.assert_allclose(X[:, 1] - X[:, 0], d, rtol=0, atol=1e-9)
    np.testing.assert_allclose(X.mean(axis=1), 1.5, rtol=0, atol=1e-13)


def test_continuous_fwat_example1_average_consensus_at_tf():
    sc = make({"time.end": 4.5})
    x0 = initial_states(sc)["x"]
    df = ref.continuous(sc, np.linspace(0.0, 4.5, 19)[::-1])  # any order
    assert np.all(np.diff(df.t.to_numpy()) >= 0)
    X = wide(df, "x")
    t = np.unique(df.t)
    err_mean = roundoff_bound(df, scale=np.abs(x0).max(), n=4)
    err_x = integration_bound(df, scale=np.abs(x0).max(), n=4)
    np.testing.assert_allclose(X.mean(axis=1), x0.mean(), rtol=0, atol=err_mean)
    np.testing.assert_allclose(X[t >= 4.0], x0.mean(), rtol=0, atol=err_x + err_mean)
    assert np.ptp(X[t == 2.0]) > 1e-3  # not trivially at consensus before tf
    assert np.all(wide(df, "u")[t >= 4.0] == 0.0)


def test_continuous_pt_linear_gain_cap_and_freeze_closed_forms():
    kappa, cap, eps = 0.7, 2.0, 0.5
    lam, V = np.linalg.eigh(hand_laplacian(RING5, 5))
    t = np.array([0.0, 1.0, 3.0, 3.5, 3.8, 4.0, 4.5])
    # gain_cap: r^{κλ} until t_cap = tf − κ/cap = 3.65, then e^{−cap·λ(t − t_cap)} until tf
    x0 = X5
    sc = ring5("pt-linear", kappa=kappa, guard={"gain_cap": cap})
    t_cap = 4.0 - kappa / cap
    r = (4.0 - np.minimum(t, t_cap)) / 4.0
    decay = r[:, None] ** (kappa * lam) * np.exp(
        -cap * lam[None, :] * (np.clip(t, t_cap, 4.0) - t_cap)[:, None]
    )
    df = ref.continuous(sc, t)
    X = wide(df, "x")
    err_x = integration_bound(df, scale=np.abs(x0).max(), n=5)
    np.testing.assert_allclose(X, ((V.T @ x0) * decay) @ V.T, rtol=0, atol=err_x)
    assert np.ptp(X[-1]) > 1e-3  # capped: no consensus at tf
    # freeze_before: r^{κλ} until tf − ε, then constant
    sc = ring5("pt-linear", kappa=kappa, guard={"freeze_before": eps})
    r = (4.0 - np.minimum(t, 4.0 - eps)) / 4.0
    df = ref.continuous(sc, t)
    X = wide(df, "x")
    err_x = integration_bound(df, scale=np.abs(x0).max(), n=5)
    np.testing.assert_allclose(X, ((V.T @ x0) * r[:, None] ** (kappa * lam)) @ V.T, atol=err_x)


def test_continuous_input_limit_bounds_u_and_matches_fine_sampling():
    over = {
        "agents.x0": {"uniform": [0.0, 3.0]},
        "protocol.guard.input_limit": 0.5,
        "sampling.period": 1e-4,
        "log.every": 5000,
    }
    sc = make(over)
    times = np.linspace(0.0, 4.0, 9)
    cont = ref.continuous(sc, times)
    assert np.abs(cont.u).max() <= 0.5
    assert np.isclose(np.abs(cont.u).max(), 0.5)  # the limit is active
    samp = ref.sampled(sc)
    np.testing.assert_allclose(samp.x.to_numpy(), cont.x.to_numpy(), rtol=0, atol=2e-4)


def test_continuous_rejects_times_outside_and_dispatches_second_order():
    sc = make()
    with pytest.raises(ValueError, match="t0, end"):
        ref.continuous(sc, [4.5])
    double = make(
        agents={"n": 4, "dynamics": "double", "x0": [0.0, 1.0, 2.0, 3.0]},
        protocol={"law": "fwat-double", "eta": 2.0, "eta2": 2.0, "t1": 3.0},
    )
    # second-order scenarios go to fwat_des.reference_second (its own tests check it)
    assert list(ref.sampled(double).columns) == ["t", "agent", "x", "v", "u"]


# --------------------------------------------------------------------------------------
# sampled: product formulas and invariants


def test_sampled_frame_layout_and_log_grid():
    sc = make(
        {"time.tf": 1.0, "time.end": 1.25, "sampling.period": 0.1, "log.every": 3},
        protocol=law_section("linear"),
    )
    df = ref.sampled(sc)
    assert list(df.columns) == ["t", "agent", "x", "u"]
    grid = np.array(log_times_ns(0.0, 1.0, 1.25, 0.1, 3)) / 1e9
    np.testing.assert_array_equal(np.unique(df.t), [0.0, 0.3, 0.6, 0.9, 1.0, 1.2, 1.25])
    np.testing.assert_array_equal(df.t.to_numpy(), np.repeat(grid, 4))
    np.testing.assert_array_equal(df.agent.to_numpy(), np.tile(np.arange(4), len(grid)))
    assert df.agent.dtype.kind == "i"
    assert df.attrs == {"status": "ok", "diverged_at": None}


def test_sampled_pt_linear_modes_follow_product_formula():
    kappa, h, N = 0.8, 0.01, 100  # tf = N·h = 1
    x0 = X5
    sc = ring5("pt-linear", {"time.tf": 1.0, "time.end": 1.2, "sampling.period": h}, kappa=kappa)
    df = ref.sampled(sc)
    L = hand_laplacian(RING5, 5)
    lam, V = np.linalg.eigh(L)
    # each mode is multiplied by (1 − h·κ·λ/(tf − t_k)) per sample before tf, by 1 after
    factors = np.ones((121, 5))
    factors[1 : N + 1] = 1 - h * kappa * lam[None, :] / ((N - np.arange(N)) * h)[:, None]
    delta = (V.T @ x0)[None, :] * np.cumprod(factors, axis=0)
    X = delta @ V.T
    np.testing.assert_allclose(wide(df, "x"), X, rtol=0, atol=1e-12)
    gain = np.zeros(121)
    gain[:N] = kappa / ((N - np.arange(N)) * h)
    np.testing.assert_allclose(wide(df, "u"), -gain[:, None] * (X @ L), rtol=0, atol=1e-10)
    assert np.all(wide(df, "u")[N:] == 0.0)


def test_sampled_linear_modes_and_row_between_samples():
    k, h = 2.0, 0.01
    x0 = np.array([0.9, -0.3, 0.4, 1.7, 0.0])
    sc = make(
        {"time.tf": 1.0, "time.end": 1.005, "sampling.period": h},
        agents={"n": 5, "x0": x0.tolist()},
        protocol={"law": "linear", "k": k},
        topology=single_graph(RING5),
    )
    df = ref.sampled(sc)
    L = hand_laplacian(RING5, 5)
    lam, V = np.linalg.eigh(L)
    steps = np.arange(101)
    X = ((V.T @ x0)[None, :] * (1 - h * k * lam[None, :]) ** steps[:, None]) @ V.T
    got = wide(df, "x")
    np.testing.assert_allclose(got[:101], X, rtol=0, atol=1e-13)
    # end = 1.005 is between samples: x_100 + u_100·0.005 with u_100 = −kLx_100
    np.testing.assert_allclose(got[101], X[100] - 0.005 * k * L @ X[100], rtol=0, atol=1e-13)
    np.testing.assert_allclose(wide(df, "u")[101], -k * L @ X[100], rtol=0, atol=1e-13)


def test_sparse_operators_for_large_n():
    n, k, h = 150, 1.0, 0.05
    assert n > ref.SPARSE_ABOVE
    ring = [[i, (i + 1) % n] for i in range(n)]
    sc = make(
        {"time.tf": 2.0, "sampling.period": h},
        agents={"n": n, "x0": {"uniform": [0.0, 1.0]}},
        protocol={"law": "linear", "k": k},
        topology=single_graph(ring),
    )
    x0 = initial_states(sc)["x"]
    lam, V = np.linalg.eigh(hand_laplacian(ring, n))
    X = ((V.T @ x0)[None, :] * (1 - h * k * lam[None, :]) ** np.arange(41)[:, None]) @ V.T
    np.testing.assert_allclose(wide(ref.sampled(sc), "x"), X, rtol=0, atol=1e-12)
    t = np.array([0.0, 0.7, 2.0])
    exact = ((V.T @ x0)[None, :] * np.exp(-k * lam[None, :] * t[:, None])) @ V.T
    df = ref.continuous(sc, t)
    err_x = integration_bound(df, scale=np.abs(x0).max(), n=n)
    np.testing.assert_allclose(wide(df, "x"), exact, rtol=0, atol=err_x)


def per_agent_lock_step(sc, law: str, p: dict[str, float]):
    """The law per agent, sums over neighbours, graph = Example 1 cycle at t_k."""
    n, h = sc.agents.n, sc.sampling.period
    N = round(sc.time.tf / h)
    per_graph = round(0.5 / h)
    names = ["G1", "G2", "G3"]
    nbrs = {}
    for name in names:
        nb: list[list[int]] = [[] for _ in range(n)]
        for i, j in EXAMPLE1[name]["edges"]:
            nb[i].append(j)
            nb[j].append(i)
        nbrs[name] = nb
    x = list(initial_states(sc)["x"])
    xs, us = [], []
    for k in range(N + 1):
        nb = nbrs[names[(k // per_graph) % 3]]
        s = [sum(x[j] - x[i] for j in nb[i]) for i in range(n)]
        g = p.get("eta", p.get("kappa", 0.0)) / ((N - k) * h) if k < N else 0.0
        diffs = [[x[j] - x[i] for j in nb[i]] for i in range(n)]
        u = []
        for i in range(n):
            if law == "fwat":
                ui = g * sum(math.exp(s[i]) - math.exp(s[j]) for j in nb[i])
            elif law == "pal":
                ui = -g * (1 - math.exp(s[i]))
            elif law == "pt-linear":
                ui = g * s[i]
            elif law == "linear":
                ui = p["k"] * s[i]
            elif law == "finite-time":
                ui = p["k"] * sum(math.copysign(abs(y) ** p["alpha"], y) for y in diffs[i])
            else:
                ui = sum(
                    p["a"] * math.copysign(abs(y) ** p["mu"], y)
                    + p["b"] * math.copysign(abs(y) ** p["nu"], y)
                    for y in diffs[i]
                )
            u.append(ui)
        xs.append(list(x))
        us.append(u)
        x = [x[i] + h * u[i] for i in range(n)]
    return np.array(xs), np.array(us)


@pytest.mark.parametrize("law", list(LAW_PARAMS))
def test_sampled_matches_independent_per_agent_lock_step(law):
    sc = make({"sampling.period": 0.01}, protocol=law_section(law))
    X, U = per_agent_lock_step(sc, law, LAW_PARAMS[law])
    df = ref.sampled(sc)
    assert df.attrs["status"] == "ok"
    keep = slice(0, 351)  # up to t = 3.5: the sampled fwat amplifies round-off near tf
    np.testing.assert_allclose(wide(df, "x")[keep], X[keep], rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(wide(df, "u")[keep], U[keep], rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(wide(df, "x")[-1], X[-1], rtol=1e-6)


def test_sampled_empty_interval_holds_states_bit_for_bit():
    sc = make({"topology.empty_intervals": [[1.0, 2.0]], "log.every": 10})
    df = ref.sampled(sc)
    t = np.unique(df.t)
    X, U = wide(df, "x"), wide(df, "u")
    inside = (t >= 1.0) & (t <= 2.0)
    assert inside.sum() == 101
    assert np.all(X[inside] == X[t == 1.0])  # bit for bit
    assert np.all(U[(t >= 1.0) & (t < 2.0)] == 0.0)
    assert not np.all(X[t == 0.99] == X[t == 1.0])  # moving until the interval starts
    assert np.abs(U[t == 2.0]).max() > 0  # and again from its end


def test_sampled_gain_cap_never_exceeds_cap():
    kappa, cap, h, N = 1.0, 20.0, 1e-3, 1000
    x0 = np.array([0.9, -0.3, 0.4, 1.7, 0.0])
    L = hand_laplacian(RING5, 5)

    def run(guard):
        sc = make(
            {"time.tf": 1.0, "sampling.period": h},
            agents={"n": 5, "x0": x0.tolist()},
            protocol={"law": "pt-linear", "kappa": kappa, "guard": guard},
            topology=single_graph(RING5),
        )
        df = ref.sampled(sc)
        X, U = wide(df, "x")[:N], wide(df, "u")[:N]
        LX = X @ L
        return -np.sum(U * LX, axis=1) / np.sum(LX * LX, axis=1), X  # u = −g·Lx

    g_free, _ = run({})
    assert g_free.max() > 10 * cap  # the cap matters
    g, X = run({"gain_cap": cap})
    assert g.max() <= cap * (1 + 1e-12)
    want = np.minimum(kappa / ((N - np.arange(N)) * h), cap)
    np.testing.assert_allclose(g, want, rtol=1e-9)
    lam, V = np.linalg.eigh(L)
    factors = np.vstack([np.ones((1, 5)), 1 - h * want[:-1, None] * lam[None, :]])
    np.testing.assert_allclose(X, ((V.T @ x0) * np.cumprod(factors, axis=0)) @ V.T, atol=1e-12)


def test_sampled_input_limit_bounds_u():
    over = {"agents.x0": {"uniform": [0.0, 3.0]}}
    free = ref.sampled(make(over))
    assert np.abs(free.u).max() > 5.0
    limited = ref.sampled(make({**over, "protocol.guard.input_limit": 0.5}))
    assert np.abs(limited.u).max() == 0.5
    step = np.abs(np.diff(wide(limited, "x"), axis=0)).max()
    assert step <= 0.5 * 1e-3 * (1 + 1e-9)  # one log row per sample here


def test_sampled_freeze_before_stops_input():
    sc = make(
        {"protocol.guard.freeze_before": 0.25, "log.every": 50}, protocol=law_section("pt-linear")
    )
    df = ref.sampled(sc)
    t = np.unique(df.t)
    X, U = wide(df, "x"), wide(df, "u")
    assert np.all(U[t >= 3.75] == 0.0) and np.all(np.abs(U[t < 3.75]).max(axis=1) > 0)
    assert np.all(X[t >= 3.75] == X[t == 3.75])


def test_sampled_fwat_large_disagreement_diverges_cleanly():
    sc = make(
        {"agents.n": 10, "agents.x0": {"uniform": [0.0, 40.0]}},
        topology={
            "graphs": {"ring": {"generator": "cycle"}},
            "cycle": {"period": 0.5, "order": ["ring"]},
        },
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        df = ref.sampled(sc)
    assert df.attrs["status"] == "diverged"
    at = df.attrs["diverged_at"]
    assert isinstance(at, float) and 0.0 < at < 4.0
    assert len(df) and df.t.max() < at
    assert np.all(np.isfinite(df[["x", "u"]].to_numpy()))


def test_sampled_blowup_threshold_stops_at_first_sample_above_it():
    k, h, blowup = 1.0, 0.6, 10.0  # h·k·λmax = 2.17 > 2: the sampled linear law is unstable
    sc = ring5(
        "linear",
        {"time.tf": 30.0, "time.end": 30.0, "sampling.period": h, "log.blowup": blowup},
        k=k,
    )
    df = ref.sampled(sc)
    lam, V = np.linalg.eigh(hand_laplacian(RING5, 5))
    steps = np.arange(51)
    X = ((V.T @ X5)[None, :] * (1 - h * k * lam[None, :]) ** steps[:, None]) @ V.T
    first = int(np.argmax(np.abs(X).max(axis=1) > blowup))
    assert 0 < first < 50
    assert df.attrs["status"] == "diverged"
    assert df.attrs["diverged_at"] == pytest.approx(first * h, abs=1e-12)
    np.testing.assert_allclose(wide(df, "x"), X[:first], rtol=0, atol=1e-9)


# --------------------------------------------------------------------------------------
# sampled → continuous as h → 0


def _order_errors(law: str, t_eval: float) -> np.ndarray:
    errs = []
    for m in (1, 2, 4):
        sc = make({"sampling.period": 1e-3 / m, "log.every": 500 * m}, protocol=law_section(law))
        x_s = states(ref.sampled(sc), t_eval)
        x_c = ref.continuous(sc, [t_eval]).x.to_numpy()
        errs.append(np.abs(x_s - x_c).max())
    return np.array(errs)


def test_sampled_converges_to_continuous_at_order_one():
    e = _order_errors("fwat", 3.0)
    order = np.log2(e[:-1] / e[1:])
    assert np.all((order >= 0.8) & (order <= 1.2)), (e, order)


@pytest.mark.slow
@pytest.mark.parametrize("law", list(LAW_PARAMS))
@pytest.mark.parametrize("t_eval", [0.5, 3.0])
def test_sampled_convergence_order_every_law(law, t_eval):
    e = _order_errors(law, t_eval)
    order = np.log2(e[:-1] / e[1:])
    if law in ("finite-time", "fixed-time") and t_eval == 3.0:
        # at consensus: the sampled law chatters with amplitude ∝ h^{1/(1−α)} = h²
        assert np.all(order > 1.8), (e, order)
    else:
        assert np.all((order >= 0.8) & (order <= 1.2)), (e, order)
