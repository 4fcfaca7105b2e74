"""The lock-step oracle for second-order dynamics: with synchronous sampling, zero delay, no
loss and exact sensing, the DES (per-agent fwat-double, messages, SimPy processes; unicycle
bodies driven through their hands) equals the centralised matrix form of the paper's eq.
(control_2nd) in ``reference.sampled`` on every logged row, to 1e-10.

c = η·λmax² = 32 on the ring of 4 amplifies round-off ~3e8 over the last ~16 samples before tf
(Example 2 of the paper), so the whole-horizon cases use a stable gain_cap
(cap·h·λmax² ≤ 2), and the uncapped paper examples are compared up to that window.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import fwat_des as fd
from fwat_des.scenario.diagnostics import diagnostics

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
SWITCHING = {
    "topology.graphs": {
        "ring": {"generator": "cycle"},
        "path": {"generator": "path"},
        "full": {"generator": "complete"},
    },
    "topology.schedule": [[0.0, "ring"], [1.3, "path"], [2.2, "full"], [4.1, "ring"]],
    "topology.empty_intervals": [[0.5, 0.8], [3.4, 3.6]],
}
CAP = {"protocol.guard.gain_cap": 30.0}  # complete graph of 4: λmax = 4; 30·1e-3·16 = 0.48


def _columns(sc):
    return ["x", "v", "u"] if sc.agents.dynamics == "double" else ["hx", "hy", "ux", "uy"]


def _compare(sc, *, before=None):
    res = fd.simulate(sc)
    ref = fd.reference.sampled(sc)
    assert res.metrics["status"] == ref.attrs["status"] == "ok"
    np.testing.assert_array_equal(res.states.t.to_numpy(), ref.t.to_numpy())
    np.testing.assert_array_equal(res.states.agent.to_numpy(), ref.agent.to_numpy())
    keep = np.ones(len(ref), bool) if before is None else ref.t.to_numpy() < before
    out = {}
    for col in _columns(sc):
        a, b = res.states[col].to_numpy()[keep], ref[col].to_numpy()[keep]
        out[col] = float(np.abs(a - b).max() / max(1.0, np.abs(b).max()))
    return out


@pytest.mark.parametrize("name", ["paper_example2.toml", "paper_formation.toml"])
@pytest.mark.parametrize("seed", [1, 2])
def test_paper_examples_with_switching_and_empty_intervals_capped(name, seed):
    sc = fd.load_scenario(SCENARIOS / name, {"seed": seed, **SWITCHING, **CAP}, warn=False)
    errs = _compare(sc)
    assert max(errs.values()) <= 1e-10, errs


@pytest.mark.parametrize("name", ["paper_example2.toml", "paper_formation.toml"])
def test_uncapped_paper_examples_until_the_predicted_window(name):
    sc = fd.load_scenario(SCENARIOS / name, {"log.every": 1})
    window = diagnostics(sc)["unstable_window_s"]
    errs = _compare(sc, before=sc.time.tf - window)
    assert max(errs.values()) <= 1e-10, errs


def test_formation_offsets_and_guards(make):
    """A double-integrator formation on a line (offsets), with every guard set."""
    sc = make(
        {
            "agents": {
                "n": 5,
                "dynamics": "double",
                "x0": {"uniform": [0.0, 1.0]},
                "v0": [0.1, -0.2, 0.0, 0.3, 0.05],
                "offsets": [0.0, 0.5, 1.0, 1.5, 2.0],
            },
            "protocol": {
                "law": "fwat-double",
                "eta": 2.0,
                "eta2": 2.0,
                "t1": 2.0,
                "guard": {"gain_cap": 20.0, "freeze_before": 0.05, "input_limit": 2.0},
            },
            "time": {"t0": 0.0, "tf": 5.0},
            "log.every": 7,
        },
        topology={"graphs": {"path": {"generator": "path"}}, "schedule": [[0.0, "path"]]},
    )
    errs = _compare(sc)
    assert max(errs.values()) <= 1e-10, errs
