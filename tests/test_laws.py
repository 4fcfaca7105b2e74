"""The law contract, checked for every entry of the law table (sklearn-style)."""

from __future__ import annotations

import math

import networkx as nx
import numpy as np
import pytest

from fwat_des.model.clock import to_ns
from fwat_des.model.laws import LAWS, make_law
from fwat_des.scenario.schema import ProtocolSection

PARAMS = {
    "fwat": {"eta": 3.0},
    "pal": {"eta": 2.0},
    "pt-linear": {"kappa": 2.0},
    "linear": {"k": 1.5},
    "finite-time": {"k": 1.0, "alpha": 0.5},
    "fixed-time": {"a": 1.0, "b": 0.5, "mu": 0.5, "nu": 1.5},
}
TF = 4.0


def law_of(name, **guard):
    return make_law(ProtocolSection(law=name, guard=guard, **PARAMS[name]), TF)


def per_agent_inputs(law, t, x, adj):
    """Run the law for every agent the way agents do (local sensing, fresh messages)."""
    n = len(x)
    rel = [[x[j] - x[i] for j in adj[i]] for i in range(n)]
    s = [sum(r) for r in rel]
    return np.array([law.input(to_ns(t), s[i], rel[i], [s[j] for j in adj[i]]) for i in range(n)])


def matrix_form(name, t, x, L, B):
    """The law in matrix form, written independently of fwat_des.model.laws."""
    p = PARAMS[name]
    g = (p.get("eta") or p.get("kappa") or 0) / (TF - t)

    def sig(y, a):
        return np.sign(y) * np.abs(y) ** a

    if name == "fwat":
        return g * L @ np.exp(-L @ x)
    if name == "pal":
        return -g * (1 - np.exp(-L @ x))
    if name == "pt-linear":
        return -g * L @ x
    if name == "linear":
        return -p["k"] * L @ x
    if name == "finite-time":
        return -p["k"] * B.T @ sig(B @ x, p["alpha"])
    return -B.T @ (p["a"] * sig(B @ x, p["mu"]) + p["b"] * sig(B @ x, p["nu"]))


def test_table_covers_spec_laws():
    assert {name for name, cls in LAWS.items() if cls.order == 1} == set(PARAMS)
    assert {name for name, cls in LAWS.items() if cls.order == 2} == {"fwat-double"}


DOUBLE = {"eta": 2.0, "eta2": 2.0, "t1": 3.0}


def double_matrix_form(t, x, v, L, *, tf=TF, eta=2.0, eta2=2.0, t1=3.0):
    """Paper eq. (control_2nd) in matrix form, written independently of fwat_des.model.laws."""
    g = eta / (tf - t)
    w = np.exp(-L @ x)
    phi1 = -g * L @ w
    z = v + phi1
    dphi_dx = g * L @ np.diag(w) @ L
    dphi_dt = -(g / (tf - t)) * L @ w
    u = -dphi_dx @ v - dphi_dt
    if t < t1:
        u = u - eta2 / (t1 - t) * (1 - np.exp(-z))
    return u, z


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("t", [0.0, 2.5, 3.0, 5.9])
def test_fwat_double_agrees_with_the_papers_matrix_form(seed, t):
    g = nx.gnp_random_graph(6, 0.6, seed=seed)
    adj = [sorted(g.neighbors(i)) for i in range(6)]
    L = nx.laplacian_matrix(g, nodelist=range(6)).toarray().astype(float)
    rng = np.random.default_rng(seed)
    x, v = rng.uniform(0, 1, 6), rng.uniform(-0.5, 0.5, 6)
    law = make_law(ProtocolSection(law="fwat-double", **DOUBLE), 6.0)
    s = [sum(x[j] - x[i] for j in adj[i]) for i in range(6)]
    r = [sum(v[j] - v[i] for j in adj[i]) for i in range(6)]
    out = [law.input2(to_ns(t), s[i], r[i], v[i], [(s[j], r[j]) for j in adj[i]]) for i in range(6)]
    u_ref, z_ref = double_matrix_form(t, x, v, L, tf=6.0)
    np.testing.assert_allclose([o[0] for o in out], u_ref, rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose([o[1] for o in out], z_ref, rtol=1e-12, atol=1e-13)


def test_fwat_double_without_neighbours_only_tracks():
    law = make_law(ProtocolSection(law="fwat-double", **DOUBLE), 6.0)
    for v in (-0.7, 0.0, 0.4):
        u, e = law.input2(to_ns(1.0), 0.0, 0.0, v, [])
        assert e == v
        assert u == pytest.approx(-2.0 / (3.0 - 1.0) * (1 - math.exp(-v)), rel=1e-15)
    assert law.input2(to_ns(3.5), 0.0, 0.0, 0.4, []) == (0.0, 0.4)  # after t1: nothing left
    assert law.input2(to_ns(6.0), 1.0, 1.0, 0.4, [(0.0, 0.0)])[0] == 0.0  # at tf


@pytest.mark.parametrize("name", sorted(PARAMS))
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_law_agrees_with_matrix_form(name, seed):
    g = nx.gnp_random_graph(7, 0.5, seed=seed)
    adj = [sorted(g.neighbors(i)) for i in range(7)]
    L = nx.laplacian_matrix(g, nodelist=range(7)).toarray().astype(float)
    B = nx.incidence_matrix(g, nodelist=range(7), oriented=True).toarray().T
    x = np.random.default_rng(seed).uniform(0, 1, 7)
    law = law_of(name)
    for t in (0.0, 1.3, 3.9):
        u = per_agent_inputs(law, t, x, adj)
        np.testing.assert_allclose(u, matrix_form(name, t, x, L, B), rtol=1e-12, atol=1e-13)


@pytest.mark.parametrize("name", sorted(PARAMS))
def test_zero_input_at_consensus_and_shape(name):
    law = law_of(name)
    adj = [[1, 2], [0, 2], [0, 1]]
    u = per_agent_inputs(law, 1.0, np.full(3, 0.7), adj)
    assert u.shape == (3,)
    assert all(isinstance(v, float) for v in u.tolist())
    assert np.all(u == 0.0)


@pytest.mark.parametrize("name", sorted(PARAMS))
def test_deterministic(name):
    adj = [[1], [0, 2], [1]]
    x = np.array([0.1, 0.5, 0.9])
    a = per_agent_inputs(law_of(name), 2.0, x, adj)
    b = per_agent_inputs(law_of(name), 2.0, x, adj)
    assert np.array_equal(a, b)


@pytest.mark.parametrize("name", ["fwat", "pal", "pt-linear"])
def test_prescribed_time_laws_stop_at_tf(name):
    law = law_of(name)
    adj = [[1], [0]]
    x = np.array([0.0, 1.0])
    assert np.all(per_agent_inputs(law, TF, x, adj) == 0.0)
    assert np.all(per_agent_inputs(law, TF + 1.0, x, adj) == 0.0)
    assert np.all(per_agent_inputs(law, TF - 1e-9, x, adj) != 0.0)


@pytest.mark.parametrize("name", ["fwat", "pal", "pt-linear"])
def test_gain_cap_bounds_the_time_gain(name):
    cap = 50.0
    law = law_of(name, gain_cap=cap)
    c = PARAMS[name].get("eta") or PARAMS[name]["kappa"]
    for t in (0.0, TF - c / cap, TF - 1e-3, TF - 1e-9):
        g = law.gain(to_ns(t))
        assert g == pytest.approx(min(c / (TF - t), cap), rel=1e-12)


def test_fwat_overflow_is_not_an_exception():
    law = law_of("fwat")
    u = law.input(0, 800.0, [800.0], [-800.0])
    assert math.isinf(u) and u > 0


@pytest.mark.parametrize("name", sorted(PARAMS))
def test_input_many_is_input_agent_by_agent(name):
    """The scalar engine's ``input_many`` gives each agent exactly ``input``'s number: with
    neighbours, without (an agent alone, no message heard), after tf, with a huge sum."""
    law = law_of(name, gain_cap=30.0)
    g = nx.gnp_random_graph(8, 0.4, seed=4)
    adj = [sorted(g.neighbors(i)) for i in range(8)] + [[]]
    x = np.random.default_rng(4).uniform(0, 1, 9)
    rels = [[x[j] - x[i] for j in adj[i]] for i in range(9)]
    sums = [sum(r) for r in rels]
    received = [[sums[j] for j in adj[i]] for i in range(9)]
    received[0] = []  # neighbours never heard from
    sums[1], received[2] = 800.0, [800.0, *received[2]]  # e^s overflows to inf
    for t in (0.0, 2.7, TF - 1e-6, TF, TF + 1.0):
        t_ns = to_ns(t)
        want = [law.input(t_ns, s, r, rc) for s, r, rc in zip(sums, rels, received, strict=True)]
        got = law.input_many(t_ns, sums, rels, received)
        assert len(got) == 9
        assert [repr(v) for v in got] == [repr(v) for v in want]  # bit for bit, inf and NaN too


def _compensated(values, start=0):
    """Python 3.12's ``sum`` of floats, in effect: compensated (here correctly rounded)."""
    values = list(values)
    return math.fsum(values) + start


@pytest.mark.parametrize("name", ["finite-time", "fixed-time"])
def test_laws_add_their_terms_in_order_whatever_pythons_sum_does(name, monkeypatch):
    """The terms are added one by one to 0.0, as the engines add a neighbour list's (numpy's
    column by column): the same numbers on every Python, though ``sum()`` of floats is
    compensated from 3.12 on. With the laws' ``sum`` made compensated, nothing changes."""
    from fwat_des.model import laws

    monkeypatch.setattr(laws, "sum", _compensated, raising=False)
    law = law_of(name)
    rel = [0.1, 1e16, -1e16, 0.3, 0.7, -0.2]  # (added in order, 1e16 swallows the 0.1)
    assert law.input(0, 0.0, rel, []) == _defined_input(name, rel)


def _defined_input(name: str, rel: list[float]) -> float:
    """The sign-power laws' input by their definition, written independently of
    fwat_des.model.laws: k·sig(r)^α, or a·sig(r)^μ + b·sig(r)^ν, a term per relative state
    (sig(0) = 0), added one by one to 0.0 in order."""
    p = PARAMS[name]

    def sig(y, a):
        return math.copysign(abs(y) ** a, y) if y != 0.0 else 0.0

    total = 0.0
    for r in rel:
        if name == "finite-time":
            total += sig(r, p["alpha"])
        else:
            total += p["a"] * sig(r, p["mu"]) + p["b"] * sig(r, p["nu"])
    return p["k"] * total if name == "finite-time" else total


@pytest.mark.parametrize("name", ["finite-time", "fixed-time"])
def test_sign_power_laws_are_their_term_by_term_definition_bit_for_bit(name):
    """The laws fold each term's sign into one ``copysign`` (fixed-time: of a·|r|^μ + b·|r|^ν)
    and skip zero relative states: the same numbers, bit for bit, as the definition's terms
    k·sig(r)^α, a·sig(r)^μ + b·sig(r)^ν (sig(0) = 0) added in order — for both signs, zeros of
    both signs, subnormals and values over many decades."""
    law = law_of(name)
    rng = np.random.default_rng(11)
    cases = [[0.0, -0.0], [-0.0], [5e-324, -5e-324, 0.0], [-1e-300, 2e-310, -3.0]]
    for _ in range(200):
        k = int(rng.integers(0, 9))
        r = rng.choice([-1.0, 1.0], k) * 10.0 ** rng.uniform(-30, 30, k)
        r[rng.random(k) < 0.2] = 0.0
        cases.append(r.tolist())
    for rel in cases:
        assert repr(law.input(0, 0.0, rel, [])) == repr(_defined_input(name, rel)), rel


def test_exps_are_the_scalar_exp_of_each_value():
    """The vector forms' e^y is the scalar laws' ``exp`` of each value, bit for bit: ordinary
    values (the fast path), and arrays with values past the overflow bound, inf and NaN
    (which give inf, as ``exp`` does for anything not below ``EXP_MAX``) and −inf (0)."""
    from fwat_des.model.law_base import EXP_MAX, exp, exps

    rng = np.random.default_rng(3)
    plain = rng.normal(0.0, 30.0, 500)
    odd = np.concatenate([plain, [EXP_MAX, 710.0, 1e300, math.inf, -math.inf, math.nan, -800.0]])
    for values in (plain, odd, plain[:0]):
        got = exps(values)
        assert got.tolist() == [exp(v) for v in values.tolist()] and got.dtype == np.float64
    assert exps(odd)[-7:].tolist() == [math.inf] * 4 + [0.0, math.inf, math.exp(-800.0)]


def test_powers_are_pythons_power_of_each_value():
    """The vectorised sign-power laws' |r|^p is Python's ``**`` of each value, bit for bit
    (int64 views: the sign of zero counts): over 600 decades, subnormals, 0, inf and NaN;
    where ``**`` overflows (it raises) the power is NaN, which the agents engine makes of the
    input too."""
    from fwat_des.model.law_base import powers

    rng = np.random.default_rng(5)
    values = np.concatenate(
        [10.0 ** rng.uniform(-320, 300, 2000), [0.0, 5e-324, 1.0, math.inf, math.nan]]
    )
    for p in (0.3, 0.5, 1.5, 2.7):

        def expected(v, p=p):
            try:
                return v**p
            except OverflowError:
                return math.nan

        want = np.array([expected(v) for v in values.tolist()])
        got = powers(values, p)
        assert got.dtype == np.float64 and len(got) == len(values)
        same = (got.view(np.int64) == want.view(np.int64)) | (np.isnan(got) & np.isnan(want))
        assert same.all(), (p, values[~same][:3])
    assert np.isnan(powers(np.array([1e300, 2.0]), 2.7)[0])  # (an overflow: the case above)
    assert powers(np.array([1e300, 2.0]), 2.7)[1] == 2.0**2.7


@pytest.mark.parametrize("name", ["finite-time", "fixed-time"])
def test_the_sign_power_laws_vectorised_form_is_input_row_by_row(name):
    """``inputs`` (and ``inputs_at``, the same: no time in the laws) of rows of relative
    measurements in neighbour slots — some slots without one, zeros of both signs, NaN, inf,
    values that overflow |r|^ν — is ``input`` of each row's measured values, bit for bit; an
    input that raises OverflowError is NaN, as the agents engine makes it."""
    protocol = {**PARAMS[name]} | ({"nu": 30.0} if name == "fixed-time" else {})
    law = make_law(ProtocolSection(law=name, **protocol), TF)
    rng = np.random.default_rng(7)
    m, k = 400, 6
    rel = rng.choice([-1.0, 1.0], (m, k)) * 10.0 ** rng.uniform(-20, 12, (m, k))
    odd = rng.random((m, k))
    rel[odd < 0.10] = 0.0
    rel[(odd >= 0.10) & (odd < 0.13)] = -0.0
    rel[(odd >= 0.13) & (odd < 0.15)] = math.nan
    rel[(odd >= 0.15) & (odd < 0.16)] = -math.inf
    measured = rng.random((m, k)) < 0.8
    rel = np.where(measured, rel, 0.0)  # (a slot without a measurement holds 0.0)

    def scalar(row: int) -> float:
        try:
            return law.input(0, 0.0, rel[row][measured[row]].tolist(), [])
        except OverflowError:
            return math.nan

    want = np.array([scalar(i) for i in range(m)])
    assert np.isnan(want).any() and np.isfinite(want).any()  # (both kinds of rows occur)
    z = np.zeros(m)
    for form in (law.inputs, law.inputs_at):
        got = form(z, z, None, measured.sum(axis=1), np.zeros((m, 0), bool), np.zeros((m, 0)),
                   rel=rel, measured=measured)  # fmt: skip
        same = (got.view(np.int64) == want.view(np.int64)) | (np.isnan(got) & np.isnan(want))
        assert same.all(), np.flatnonzero(~same)[:5]
