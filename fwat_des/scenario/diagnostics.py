"""What ``fwat-des check`` predicts before a run, and the warnings ``load_scenario`` gives.

:func:`semantic_warnings` — a disconnected graph, η below the paper's bound (runs, but
deserves a second look); :func:`diagnostics` — spectra, the η bound and margin, the window
before tf where the sampled law is unstable, the round-off amplification over it and whether
the first sample overshoots.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..model.clock import to_ns
from ..model.errors import path_key
from ..model.laws import LAWS
from .predictions import (
    RESIDUAL_TOL,
    delay_margin,
    nominal_cost_s,
    residual_prediction,
    roundoff_amplification,
)
from .schema import Scenario

__all__ = ["diagnostics", "roundoff_amplification", "semantic_warnings"]


def semantic_warnings(sc: Scenario) -> list[str]:
    """Problems that do not stop a run: disconnected graphs, η below the paper's bound.

    Runs on a scenario that passed :func:`semantic_errors`.
    """
    from .derived import topology_of

    topo = topology_of(sc)
    out = []
    for name in topo.used_graphs:
        where = f"topology.graphs.{path_key(name)}"
        if not topo.connected(name):
            out.append(f"{where}: graph is disconnected (λ2 = 0)")
            continue
        lam = topo.lambda2(name)
        if not lam.converged:
            out.append(
                f"{where}: λ2 could not be computed to tolerance in bounded effort; "
                f"{lam.low:.4g} ≤ λ2 ≤ {lam.high:.4g} (the η bounds use the lower end; the "
                "run's lambda2_min and eta_bound are left empty)"
            )
    lam2 = topo.lambda2_min()
    law = sc.protocol.law
    eta, eta2 = sc.protocol.get("eta"), sc.protocol.get("eta2")
    if law in ("fwat", "fwat-double") and lam2 > 0 and eta is not None:
        bound = 1.0 / lam2**2
        if eta <= bound:
            out.append(f"protocol.eta: {eta:g} is below the paper's bound 1/λ̄2² = {bound:.4g}")
    if law == "pal" and lam2 > 0 and eta is not None and eta <= 1 / lam2:
        out.append(f"protocol.eta: {eta:g} is below Pal's bound 1/λ̄2 = {1 / lam2:.4g}")
    if law == "fwat-double" and eta2 is not None and eta2 <= 1:
        out.append(f"protocol.eta2: {eta2:g} ≤ 1; the paper needs η2 > 1")
    return out


def diagnostics(sc: Scenario, *, residual_tol: float = RESIDUAL_TOL) -> dict[str, Any]:
    """What ``fwat-des check`` reports: spectra, η bound and margin, end-window instability,
    round-off amplification, first-sample overshoot, the predicted residual at tf
    (``residual``: :func:`~fwat_des.scenario.predictions.residual_prediction` with
    ``residual_tol``), the delay margin of the both-delayed linear law (``delay_margin``,
    None where it does not apply) and the estimated cost of the nominal preview
    (``nominal_cost_s``). The nominal preview itself runs the sampled reference, a part above
    this one: :func:`fwat_des.output.preview.check_diagnostics` adds it (``nominal``)."""
    from .derived import initial_states_of, topology_of

    topo = topology_of(sc)
    n = sc.agents.n
    graphs = {name: _graph_entry(topo, name) for name in topo.graphs}
    lam2 = topo.lambda2_min()
    lmax = topo.lambda_max()
    pr = sc.protocol
    h = sc.sampling.period
    out: dict[str, Any] = {"graphs": graphs, "lambda2_min": lam2, "lambda_max": lmax}
    gain = pr.get("kappa") if pr.law == "pt-linear" else pr.get("eta")
    out["eta_bound"] = (1 / lam2**2) if lam2 > 0 else None
    if pr.law == "pal":
        out["eta_bound_pal"] = (1 / lam2) if lam2 > 0 else None
    if pr.get("eta") is not None and out["eta_bound"] is not None:
        out["eta_margin"] = pr.get("eta") / out["eta_bound"]
    # (the linearisation below is the shipped laws'; a registered law's is not known)
    if LAWS.shipped(pr.law) and LAWS[pr.law].prescribed_time and gain is not None:
        # linearised, one sample multiplies mode k by 1 − g·h·λ_k^p: p = 2 for the exponential
        # diffusive laws (fwat, fwat-double), p = 1 for pal and pt-linear
        lam = lmax**2 if pr.law in ("fwat", "fwat-double") else lmax
        c = gain * lam
        out["c"] = c
        out["unstable_window_s"] = c * h / 2
        out["unstable_samples"] = c / 2
        out["roundoff_amplification"] = roundoff_amplification(c)
        if pr.guard.gain_cap is not None:
            out["gain_cap_stable"] = pr.guard.gain_cap * h * lam <= 2
        # the largest cap that stabilises the end window: g·h·λ ≤ 2
        out["gain_cap_limit"] = 2 / (h * lam) if lam > 0 else None
    if pr.law == "fwat-double":
        out["first_sample"] = _first_sample_tracking(sc, topo)
    if sc.agents.dynamics == "single" and pr.law in ("fwat", "pal"):
        x0 = initial_states_of(sc)["x"]
        edges = topo.edges_at(to_ns(sc.time.t0))
        out["first_sample"] = _first_sample(x0, edges, n, pr.law, pr.param("eta"), sc)
    out["residual"] = residual_prediction(sc, residual_tol, topo)
    out["delay_margin"] = delay_margin(sc, topo)
    out["nominal_cost_s"] = nominal_cost_s(sc, topo)
    return out


def _graph_entry(topo, name: str) -> dict[str, Any]:
    """One graph's row of ``check``: its spectrum; where λ2 or λmax could not be computed to
    tolerance, the shown value is the conservative end of ``lambda2_bounds`` (the lower) or
    ``lambda_max_bounds`` (the upper)."""
    from ..model.spectra import lambda_max

    lam2, lmax = topo.lambda2(name), lambda_max(topo.graphs[name], topo.n)
    entry: dict[str, Any] = {
        "lambda2": lam2.value,
        "lambda_max": lmax.value,
        "connected": topo.connected(name),
        "edges": len(topo.graphs[name]),
        "in_schedule": name in topo.used_graphs,
        "spectrum_method": lam2.method
        if lam2.method == lmax.method
        else f"{lam2.method}, {lmax.method}",
    }
    if not lam2.converged:
        entry["lambda2_bounds"] = [lam2.low, lam2.high]
    if not lmax.converged:
        entry["lambda_max_bounds"] = [lmax.low, lmax.high]
    return entry


def _first_sample(x0: np.ndarray, edges, n: int, law: str, eta: float, sc: Scenario) -> dict:
    from ..model.spectra import sparse_laplacian

    L = sparse_laplacian(edges, n)
    s = -(L @ x0)
    g = eta / (sc.time.tf - sc.time.t0)
    if sc.protocol.guard.gain_cap is not None:
        g = min(g, sc.protocol.guard.gain_cap)
    with np.errstate(over="ignore", invalid="ignore"):
        u = g * (L @ np.exp(s)) if law == "fwat" else g * (np.exp(s) - 1.0)
        x1 = x0 + sc.sampling.period * u
    d0 = float(np.ptp(x0)) if n else 0.0
    d1 = float(np.ptp(x1)) if np.all(np.isfinite(x1)) else math.inf
    return {
        "max_abs_s": float(np.max(np.abs(s))) if n else 0.0,
        "max_abs_u": float(np.max(np.abs(u))) if np.all(np.isfinite(u)) else math.inf,
        "disagreement_t0": d0,
        "disagreement_after_first_sample": d1,
        "overshoots": bool(d1 > d0),
    }


def _first_sample_tracking(sc: Scenario, topo) -> dict:
    """fwat-double at t0: the initial tracking error e0 = v0 + φ1(t0, x0) per agent and
    coordinate, and whether the tracking term's first step overshoots it.

    The term −η2/(t1 − t0)·(1 − e^{−e}) is ~e^{|e|} for negative e: one sample of it changes e
    by about h·η2/(t1 − t0)·(e^{−e0} − 1), which "overshoots" when that exceeds |e0| (the
    sampled law then oscillates or overflows)."""
    from ..model.spectra import sparse_laplacian
    from .derived import initial_states_of

    pr, ag = sc.protocol, sc.agents
    n = ag.n
    init = initial_states_of(sc)
    if ag.dynamics == "unicycle":
        ell = ag.hand_length
        th = init["heading"]
        c, s = np.cos(th), np.sin(th)
        x = init["position"] + ell * np.column_stack([c, s])
        v = np.column_stack(
            [
                c * init["speed"] - ell * s * init["omega"],
                s * init["speed"] + ell * c * init["omega"],
            ]
        )
    else:
        x, v = init["x"].reshape(n, 1), init["v"].reshape(n, 1)
    if ag.offsets is not None:
        x = x - np.asarray(ag.offsets, dtype=float).reshape(x.shape)
    L = sparse_laplacian(topo.edges_at(to_ns(sc.time.t0)), n)
    g = pr.param("eta") / (sc.time.tf - sc.time.t0)
    gain1 = pr.param("eta2") / (pr.param("t1") - sc.time.t0)
    with np.errstate(over="ignore", invalid="ignore"):
        e0 = v - g * (L @ np.exp(-(L @ x)))
        term = gain1 * np.abs(-np.expm1(-e0))
    finite = bool(np.all(np.isfinite(term)))
    limit = pr.guard.input_limit
    applied = np.minimum(term, limit) if limit is not None else term
    with np.errstate(over="ignore", invalid="ignore"):
        step = sc.sampling.period * applied
    return {
        "min_e0": float(np.min(e0)),
        "max_abs_e0": float(np.max(np.abs(e0))),
        "max_tracking_input": float(np.max(term)) if finite else math.inf,
        "limited_by_input_limit": limit is not None and bool(np.any(term > limit)),
        "overshoots": bool(np.any(~np.isfinite(step) | (step > np.abs(e0)))),
    }
