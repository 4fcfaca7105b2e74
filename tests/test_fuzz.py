"""Fuzzing the scenario loader and the engine: a valid scenario dict, mutated at random dotted
paths (keys deleted, values replaced by NaN, inf, huge, negative, strings, None, lists, …,
new keys inserted), must either load or raise ``fwat_des.ScenarioError`` — never another
exception — and every scenario that loads must simulate (status ok or diverged) with finite
tables."""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st

import fwat_des as fd
from fwat_des.model.engines import scalar_runs
from fwat_des.model.engines import vector_runs as supports
from fwat_des.model.laws import make_law

#: A small valid scenario touching most sections (≈ 100 samples, 3 agents).
BASE: dict[str, Any] = {
    "name": "fuzz",
    "seed": 5,
    "time": {"t0": 0.0, "tf": 0.1, "end": 0.12},
    "agents": {"n": 3, "dynamics": "single", "x0": {"uniform": [0.0, 1.0]}},
    "protocol": {"law": "fwat", "eta": 2.0, "guard": {"gain_cap": 1e3}},
    "sampling": {"period": 1e-3, "offsets": "zero", "jitter": 0.0},
    "sensing": {"mode": "local", "noise": 0.0},
    "topology": {
        "graphs": {"a": {"edges": [[0, 1], [1, 2]]}, "b": {"generator": "cycle"}},
        "schedule": [[0.0, "a"], [0.05, "b"]],
        "empty_intervals": [[0.02, 0.03]],
    },
    "network": {
        "delay": {"model": "uniform", "low": 0.0, "high": 0.002},
        "loss": {"model": "bernoulli", "p": 0.1},
        "on_link_removed": "drop",
        "links": [{"src": 0, "dst": 1, "loss": {"model": "none"}}],
    },
    "log": {"every": 1, "messages": True, "settle_tol": 1e-3, "blowup": 1e12},
}

FWAT_DOUBLE = {"law": "fwat-double", "eta": 2.0, "eta2": 2.0, "t1": 0.05}
#: Coherent valid variants (dotted path → value), so mutations also reach other branches.
ALTERNATIVES: dict[str, dict[str, Any]] = {
    "double": {
        "agents.dynamics": "double",
        "agents.v0": {"uniform": [0.0, 0.5]},
        "protocol": FWAT_DOUBLE,
    },
    "unicycle": {
        "agents": {
            "n": 3,
            "dynamics": "unicycle",
            "position0": {"uniform": [0.0, 1.0]},
            "heading0": [0.0, 1.0, 2.0],
            "hand_length": 0.1,
            "offsets": [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]],
        },
        "protocol": FWAT_DOUBLE,
    },
    "pal": {"protocol": {"law": "pal", "eta": 2.0}},
    "pt-linear": {"protocol": {"law": "pt-linear", "kappa": 2.0}},
    "linear": {"protocol": {"law": "linear", "k": 1.0}},
    "finite-time": {"protocol": {"law": "finite-time", "k": 1.0, "alpha": 0.5}},
    "fixed-time": {"protocol": {"law": "fixed-time", "a": 1.0, "b": 1.0, "mu": 0.5, "nu": 1.5}},
    "random-offsets": {"sampling.offsets": "random", "sampling.jitter": 1e-4},
    "list-offsets": {"sampling.offsets": [0.0, 1e-4, 5e-4]},
    "messages-sensing": {"sensing.mode": "messages", "sensing.noise": 1e-3},
    "deliver": {"network.on_link_removed": "deliver", "network.max_age": 0.01},
    "constant-delay": {"network.delay": {"model": "constant", "value": 1e-3}},
    "exponential-delay": {"network.delay": {"model": "exponential", "mean": 1e-3}},
    "lognormal-delay": {"network.delay": {"model": "lognormal", "median": 1e-3, "sigma": 0.5}},
    "no-loss": {"network.loss": {"model": "none"}},
    "ge-loss": {"network.loss": {"model": "gilbert_elliott", "p_gb": 0.1, "p_bg": 0.5}},
    "cycle": {
        "topology.schedule": None,
        "topology.cycle": {"period": 0.02, "order": ["a", "b"]},
    },
    "random-graph": {"topology.graphs.b": {"generator": "erdos_renyi", "p": 0.5}},
}


def _apply(d: dict, name: str) -> None:
    for path, value in ALTERNATIVES[name].items():
        if value is None:
            _mutate(d, path, "delete", None)
        else:
            node, key = _parent(d, path)
            node[key] = copy.deepcopy(value)


WEIRD = st.sampled_from(
    [
        math.nan,
        math.inf,
        -math.inf,
        1e308,
        -1e308,
        10**30,
        2**63,
        -1,
        -0.5,
        0,
        0.0,
        1,
        0.5,
        3,
        1e-300,
        True,
        False,
        None,
        "",
        "x",
        "nan",
        [],
        [1, 2],
        [[0, 1]],
        [None],
        {},
        {"uniform": [0.0, 1.0]},
        {"model": "constant", "value": 0.001},
    ]
)


def _paths(node: Any, prefix: str = "") -> list[str]:
    out = []
    if isinstance(node, dict):
        items = node.items()
    elif isinstance(node, list):
        items = enumerate(node)
    else:
        return out
    for k, v in items:
        p = f"{prefix}{k}"
        out.append(p)
        out.extend(_paths(v, p + "."))
    return out


PATHS = sorted(
    set(_paths(BASE)).union(
        *(_paths(v, k + ".") for a in ALTERNATIVES.values() for k, v in a.items())
    )
    | {k for a in ALTERNATIVES.values() for k in a}
)


def _parent(d: dict, path: str) -> tuple[Any, Any]:
    parts = path.split(".")
    node: Any = d
    for part in parts[:-1]:
        key: Any = int(part) if isinstance(node, list) else part
        node = node[key]
    last: Any = int(parts[-1]) if isinstance(node, list) else parts[-1]
    return node, last


def _mutate(d: dict, path: str, op: str, value: Any) -> None:
    try:
        node, key = _parent(d, path)
    except (KeyError, IndexError, TypeError, ValueError):
        return  # an earlier mutation removed or replaced the parent
    if not isinstance(node, dict | list):
        return
    try:
        if op == "delete":
            del node[key]
        elif op == "insert":  # an unknown key next to this one
            if isinstance(node, dict):
                node[f"{key}_extra"] = value
            else:
                node.append(value)
        else:
            node[key] = copy.deepcopy(value)
    except (KeyError, IndexError, TypeError):
        return


#: Plausible values too, so that a fair share of the mutants load and reach the engine.
PLAUSIBLE = st.one_of(
    st.floats(0.0, 0.2), st.integers(0, 4), st.sampled_from([1e-4, 0.05, 0.5, 2.0, 10.0])
)
mutation = st.tuples(
    st.sampled_from(PATHS),
    st.sampled_from(["delete", "set", "set", "insert"]),
    st.one_of(WEIRD, PLAUSIBLE),
)
alternative = st.sampled_from(sorted(ALTERNATIVES))


def _cost_ok(sc: fd.Scenario) -> bool:
    """Keep the runs short: few agents, ≤ ~200 samples per agent."""
    end = sc.time.end if sc.time.end is not None else sc.time.tf
    span = end - sc.time.t0
    return sc.agents.n <= 6 and span / sc.sampling.period <= 200


def _check_finite(res: fd.Result) -> None:
    assert res.metrics["status"] in ("ok", "diverged")
    num = res.states.select_dtypes("number").to_numpy(dtype=float)
    assert np.isfinite(num).all(), "non-finite values in the states table"
    m = res.messages
    if len(m):
        assert np.isfinite(m[["sent_at"]].to_numpy(dtype=float)).all()
        arr = m["arrives_at"].to_numpy(dtype=float)
        assert not np.isinf(arr).any()
    if len(res.events):
        assert np.isfinite(res.events["t"].to_numpy(dtype=float)).all()


def fuzz_once(
    alts: list[str], mutations: list[tuple[str, str, Any]], *, in_hypothesis=True
) -> None:
    d = copy.deepcopy(BASE)
    for name in alts:
        _apply(d, name)
    for path, op, value in mutations:
        _mutate(d, path, op, value)
    try:
        sc = fd.load_scenario(d, warn=False)
    except fd.ScenarioError:
        if in_hypothesis:
            event("rejected")
        return
    if in_hypothesis:
        assume(_cost_ok(sc))
        event("simulated")
    else:
        assert _cost_ok(sc)
    _check_finite(fd.simulate(sc))
    law = make_law(sc.protocol, sc.time.tf)
    if supports(law, sc):  # the vector engine, too
        _check_finite(fd.simulate(sc, engine="vector"))
    if scalar_runs(law, sc):  # auto took the scalar or vector engine: agents too
        _check_finite(fd.simulate(sc, engine="agents"))


def test_base_is_valid_and_runs():
    sc = fd.load_scenario(BASE, warn=False)
    res = fd.simulate(sc)
    assert res.metrics["status"] == "ok"
    assert len(res.messages) > 0


@pytest.mark.parametrize("name", sorted(ALTERNATIVES))
def test_each_alternative_is_valid_and_runs(name):
    d = copy.deepcopy(BASE)
    _apply(d, name)
    sc = fd.load_scenario(d, warn=False)
    assert _cost_ok(sc)
    _check_finite(fd.simulate(sc))


FUZZ = given(
    alts=st.lists(alternative, max_size=3),
    mutations=st.lists(mutation, max_size=4),
)


@settings(
    max_examples=60,
    deadline=None,
    suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow],
)
@FUZZ
def test_fuzz_scenarios(alts, mutations):
    fuzz_once(alts, mutations)


@pytest.mark.slow
@settings(
    max_examples=2000,
    deadline=None,
    suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow],
)
@FUZZ
def test_fuzz_scenarios_slow(alts, mutations):
    fuzz_once(alts, mutations)
