"""Continuous-time references: the DES converges to them as h → 0 at order 1 (forward Euler
with exact zero-order hold), and the references themselves match closed forms."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import EXAMPLE1_GRAPHS

import fwat_des as fd
from fwat_des.model.graphs import build_graph
from fwat_des.model.spectra import laplacian

EX1 = {"graphs": EXAMPLE1_GRAPHS, "cycle": {"period": 0.5, "order": ["G1", "G2", "G3"]}}
RING5 = {"graphs": {"ring": {"generator": "cycle"}}, "schedule": [[0.0, "ring"]]}


def _error_at(make, overrides, topology, h, t):
    sc = make({**overrides, "sampling.period": h, "time.end": t, "log.every": 1}, topology=topology)
    res = fd.simulate(sc)
    des = res.states[res.states.t == t].sort_values("agent").x.to_numpy()
    ref = fd.reference.continuous(sc, [t]).sort_values("agent").x.to_numpy()
    return float(np.abs(des - ref).max())


@pytest.mark.parametrize(
    "law",
    [
        {"protocol": {"law": "fwat", "eta": 3.0}},
        {"protocol": {"law": "pal", "eta": 2.0}},
        {"protocol": {"law": "pt-linear", "kappa": 2.0}},
    ],
    ids=["fwat", "pal", "pt-linear"],
)
def test_des_converges_to_continuous_at_order_one(make, law):
    """Switching Example-1 graphs; error at t = 3 < tf = 4 for h, h/2, h/4."""
    errs = [_error_at(make, law, EX1, h, 3.0) for h in (4e-3, 2e-3, 1e-3)]
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert errs[-1] < 1e-2
    assert np.all((orders > 0.85) & (orders < 1.15)), (errs, orders)


def test_pt_linear_des_against_closed_modal_solution(make):
    """pt-linear on a ring of 5: each Laplacian mode decays like ((tf−t)/(tf−t0))^{κλ_k}.
    The DES error against that closed form halves with h."""
    kappa, tf, t = 1.5, 4.0, 3.0
    errs = []
    for h in (4e-3, 2e-3, 1e-3):
        sc = make(
            {
                "protocol": {"law": "pt-linear", "kappa": kappa},
                "agents.n": 5,
                "sampling.period": h,
                "time.end": t,
            },
            topology=RING5,
        )
        res = fd.simulate(sc)
        x0 = res.states[res.states.t == 0.0].sort_values("agent").x.to_numpy()
        lam, V = np.linalg.eigh(laplacian(build_graph("ring", sc.topology.graphs["ring"], 5, 1), 5))
        closed = V @ (((tf - t) / tf) ** (kappa * lam) * (V.T @ x0))
        des = res.states[res.states.t == t].sort_values("agent").x.to_numpy()
        errs.append(np.abs(des - closed).max())
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all((orders > 0.85) & (orders < 1.15)), (errs, orders)
