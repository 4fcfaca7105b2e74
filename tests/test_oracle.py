"""The engine's central correctness test: with synchronous sampling, zero delay, no
loss and exact sensing, the DES — per-agent sums, messages, SimPy processes — reproduces the
centralised lock-step sampled-data system in matrix form (``fwat_des.reference.sampled``),
which shares no law code with it, on every logged row.

The tolerance is 1e-12 relative to the state's scale. Where η·λmax² is large, the last samples
before tf amplify the round-off difference between the two formulations by ∏|1 − c/m| (3e8
for c = 32); there the comparison uses ``gain_cap`` (said per case below).
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import EXAMPLE1_GRAPHS

import fwat_des as fd
from fwat_des.scenario.diagnostics import diagnostics

EX1 = {"graphs": EXAMPLE1_GRAPHS, "cycle": {"period": 0.5, "order": ["G1", "G2", "G3"]}}
RING6 = {"graphs": {"ring": {"generator": "cycle"}}, "schedule": [[0.0, "ring"]]}
SWITCHING = {
    "graphs": {
        "ring": {"generator": "cycle"},
        "star": {"generator": "star"},
        "er": {"generator": "erdos_renyi", "p": 0.6, "seed": 3},
    },
    "schedule": [[0.0, "ring"], [0.37, "star"], [1.1, "er"], [2.05, "ring"]],
    "empty_intervals": [[0.6, 0.9], [2.5, 2.75]],
}
GEOMETRIC = {
    "graphs": {
        "geo": {"generator": "random_geometric", "radius": 0.6},
        "path": {"generator": "path"},
    },
    "cycle": {"period": 0.25, "order": ["geo", "path"]},
    "empty_intervals": [[1.0, 1.2]],
}

CASES = {
    # name: (overrides, topology, n)
    "fwat-example1-empty": (
        {"protocol": {"law": "fwat", "eta": 3.0, "guard": {"gain_cap": 100.0}}, "time.end": 4.3},
        {**EX1, "empty_intervals": [[1.0, 1.5], [3.2, 3.3]]},
        4,
    ),
    # c = η·λmax² = 3·6² = 108 on this switching schedule (star: λmax = 6): round-off would be
    # amplified ~1e31 near tf, so these cases compare with gain_cap (cap·h·λmax² ≤ 2: stable)
    "fwat-gain-cap": (
        {"protocol": {"law": "fwat", "eta": 3.0, "guard": {"gain_cap": 40.0}}},
        SWITCHING,
        6,
    ),
    "fwat-switching-capped": (
        {"protocol": {"law": "fwat", "eta": 2.0, "guard": {"gain_cap": 10.0}}, "seed": 5},
        SWITCHING,
        6,
    ),
    # Example 1 itself: c = 3·(2 + √2)² ≈ 35, amplification ~1e9 in the last ~17 ms; compared
    # on the whole horizon with a stable cap here, and uncapped up to the window below
    "fwat-example1-capped": (
        {"protocol": {"law": "fwat", "eta": 3.0, "guard": {"gain_cap": 100.0}}},
        EX1,
        4,
    ),
    "pal": ({"protocol": {"law": "pal", "eta": 2.0}}, SWITCHING, 6),
    "pal-ring": ({"protocol": {"law": "pal", "eta": 1.5}, "seed": 11}, RING6, 6),
    "pt-linear": ({"protocol": {"law": "pt-linear", "kappa": 1.5}}, SWITCHING, 6),
    "pt-linear-geo": ({"protocol": {"law": "pt-linear", "kappa": 2.0}, "seed": 4}, GEOMETRIC, 8),
    "linear": ({"protocol": {"law": "linear", "k": 2.0}, "time.end": 5.0}, GEOMETRIC, 8),
    "fwat-guards": (
        {
            "protocol": {
                "law": "fwat",
                "eta": 3.0,
                "guard": {"gain_cap": 100.0, "freeze_before": 0.05, "input_limit": 0.3},
            },
            "agents.x0": {"uniform": [0.0, 2.0]},
        },
        EX1,
        4,
    ),
}


def _compare(sc, engine="auto"):
    res = fd.simulate(sc, engine=engine)
    ref = fd.reference.sampled(sc)
    assert res.metrics["status"] == ref.attrs.get("status", "ok") == "ok"
    assert len(res.states) == len(ref)
    np.testing.assert_array_equal(res.states["t"].to_numpy(), ref["t"].to_numpy())
    np.testing.assert_array_equal(res.states["agent"].to_numpy(), ref["agent"].to_numpy())
    scale = max(1.0, float(np.abs(ref["x"]).max()))
    err_x = float(np.abs(res.states["x"].to_numpy() - ref["x"].to_numpy()).max())
    uscale = max(1.0, float(np.abs(ref["u"]).max()))
    err_u = float(np.abs(res.states["u"].to_numpy() - ref["u"].to_numpy()).max())
    return res, err_x / scale, err_u / uscale


@pytest.mark.parametrize("engine", ["agents", "scalar", "vector"])
@pytest.mark.parametrize("case", sorted(CASES))
@pytest.mark.parametrize("seed_offset", [0, 1])
def test_des_equals_lockstep(make, case, seed_offset, engine):
    overrides, topology, n = CASES[case]
    overrides = dict(overrides)
    overrides["seed"] = overrides.get("seed", 1) + 100 * seed_offset
    overrides.setdefault("time.end", overrides.get("time.end", 4.2))
    sc = make({**overrides, "agents.n": n, "log.every": 5}, topology=topology)
    res, rel_x, rel_u = _compare(sc, engine)
    assert rel_x <= 1e-12, f"{case}: state mismatch {rel_x:.3g}"
    assert rel_u <= 1e-10, f"{case}: input mismatch {rel_u:.3g}"


@pytest.mark.parametrize("engine", ["agents", "scalar", "vector"])
def test_large_random_regular_network_equals_lockstep(make, engine):
    """200 agents on a random 6-regular graph switching to a ring, an empty interval: the
    size where ``engine="auto"`` runs the vector engine."""
    topology = {
        "graphs": {
            "rr": {"generator": "random_regular", "d": 6, "seed": 2},
            "ring": {"generator": "cycle"},
        },
        "schedule": [[0.0, "rr"], [0.4, "ring"], [0.7, "rr"]],
        "empty_intervals": [[0.2, 0.25]],
    }
    sc = make(
        {
            "agents.n": 200,
            "protocol": {"law": "fwat", "eta": 1.0, "guard": {"gain_cap": 15.0}},
            "time.tf": 1.0,
            "log.every": 10,
        },
        topology=topology,
    )
    res, rel_x, rel_u = _compare(sc, engine)
    assert rel_x <= 1e-12 and rel_u <= 1e-10, (rel_x, rel_u)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_uncapped_example1_matches_until_the_predicted_window(make, seed):
    """Uncapped Example 1: equal to 1e-12 on every row before the window tf − c·h/2 where
    `fwat-des check` predicts the end-of-horizon amplification; inside it the two formulations'
    round-off differences grow, but no further than the predicted factor allows."""
    sc = make({"seed": seed, "log.every": 1, "time.end": 4.2}, topology=EX1)
    d = diagnostics(sc)
    res = fd.simulate(sc)
    ref = fd.reference.sampled(sc)
    t = res.states.t.to_numpy()
    diff = np.abs(res.states.x.to_numpy() - ref.x.to_numpy())
    before = t < 4.0 - d["unstable_window_s"]
    assert diff[before].max() <= 1e-12
    assert diff.max() <= 1e-15 * d["roundoff_amplification"]
