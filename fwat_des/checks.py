"""Cross-field checks of a scenario (SPEC §3) and the diagnostics of ``fwat-des check``."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .clock import to_ns
from .scenario import LAW_PARAMETERS, EdgesGraph, Scenario, path_key

SINGLE_LAWS = ("fwat", "pal", "pt-linear", "linear", "finite-time", "fixed-time")
TF_LAWS = ("fwat", "pal", "pt-linear", "fwat-double")


#: Largest number of switches a periodic cycle may make over [t0, end] (each is a segment the
#: topology keeps in memory).
MAX_CYCLE_STEPS = 1_000_000


def _per_agent(errors, path: str, value: Any, n: int) -> None:
    if isinstance(value, tuple) and len(value) != n:
        errors.append((path, f"must have n = {n} entries, got {len(value)}"))


def semantic_errors(sc: Scenario) -> list[tuple[str, str]]:
    """Every cross-field problem of a structurally valid scenario, as (path, message)."""
    e: list[tuple[str, str]] = []
    n = sc.agents.n
    t0, tf, end = sc.time.t0, sc.time.tf, sc.time.end_time

    # time and sampling
    if not tf > t0:
        e.append(("time.tf", f"must be > t0 = {t0:g}"))
    if sc.time.end is not None and not end >= t0:
        e.append(("time.end", f"must be ≥ t0 = {t0:g}"))
    sa = sc.sampling
    if to_ns(sa.period) < 1:
        e.append(("sampling.period", "must be ≥ 1e-09 (the clock counts whole ns)"))
    elif end >= t0 and sa.period > end - t0:
        e.append(("sampling.period", f"must be ≤ end − t0 = {end - t0:g}"))
    if isinstance(sa.offsets, tuple):
        _per_agent(e, "sampling.offsets", sa.offsets, n)
        for k, o in enumerate(sa.offsets):
            if not 0 <= o < sa.period:
                e.append((f"sampling.offsets.{k}", f"must be in [0, period = {sa.period:g})"))
    if sa.jitter * 2 >= sa.period:
        e.append(("sampling.jitter", f"must be < period / 2 = {sa.period / 2:g}"))

    # agents and dynamics
    ag = sc.agents
    law = sc.protocol.law
    if ag.dynamics in ("single", "double") and ag.x0 is None:
        e.append(("agents.x0", "required"))
    if ag.dynamics == "unicycle":
        if ag.position0 is None:
            e.append(("agents.position0", "required for dynamics = 'unicycle'"))
        if ag.heading0 is None:
            e.append(("agents.heading0", "required for dynamics = 'unicycle'"))
        if ag.x0 is not None:
            e.append(("agents.x0", "not used by dynamics = 'unicycle' (use position0)"))
    for key in ("x0", "v0", "position0", "heading0", "omega0", "offsets"):
        _per_agent(e, f"agents.{key}", getattr(ag, key), n)
    if ag.offsets is not None:
        want_pairs = ag.dynamics == "unicycle"
        for k, item in enumerate(ag.offsets):
            if isinstance(item, tuple) != want_pairs:
                kind = "an [x, y] pair" if want_pairs else "a number"
                e.append((f"agents.offsets.{k}", f"must be {kind} for dynamics = '{ag.dynamics}'"))
    if ag.dynamics == "single" and law not in SINGLE_LAWS:
        e.append(("protocol.law", f"'{law}' needs dynamics = 'double' or 'unicycle'"))
    if ag.dynamics != "single" and law != "fwat-double":
        e.append(("protocol.law", f"dynamics = '{ag.dynamics}' needs law = 'fwat-double'"))
    if ag.dynamics == "single":
        for key in ("v0", "position0", "heading0", "omega0"):
            if getattr(ag, key) is not None:
                e.append((f"agents.{key}", "not used by dynamics = 'single'"))
    if ag.dynamics == "double":
        for key in ("position0", "heading0", "omega0"):
            if getattr(ag, key) is not None:
                e.append((f"agents.{key}", "not used by dynamics = 'double'"))

    # protocol
    pr = sc.protocol
    for name in LAW_PARAMETERS[law]:
        if getattr(pr, name) is None:
            e.append((f"protocol.{name}", f"required by law '{law}'"))
    if law == "fwat-double" and pr.t1 is not None and not t0 < pr.t1 < tf:
        e.append(("protocol.t1", f"must satisfy t0 < t1 < tf ({t0:g} < t1 < {tf:g})"))

    # topology
    topo = sc.topology
    for name, spec in topo.graphs.items():
        base = f"topology.graphs.{path_key(name)}"
        if isinstance(spec, EdgesGraph):
            seen = set()
            for k, (i, j) in enumerate(spec.edges):
                if not (0 <= i < n and 0 <= j < n):
                    e.append((f"{base}.edges.{k}", f"agents must be in 0..{n - 1}, got [{i}, {j}]"))
                elif i == j:
                    e.append((f"{base}.edges.{k}", f"self loop [{i}, {j}]"))
                elif (min(i, j), max(i, j)) in seen:
                    e.append((f"{base}.edges.{k}", f"duplicate edge [{i}, {j}]"))
                seen.add((min(i, j), max(i, j)))
        elif spec.generator == "random_regular":
            if spec.d >= n or (n * spec.d) % 2:
                e.append((f"{base}.d", f"no {spec.d}-regular graph on n = {n} agents"))
    if topo.cycle is None and topo.schedule is None:
        e.append(("topology", "exactly one of 'schedule' and 'cycle' is required"))
    elif topo.cycle is not None and topo.schedule is not None:
        e.append(("topology", "exactly one of 'schedule' and 'cycle' is allowed, not both"))
    if topo.cycle is not None:
        for k, name in enumerate(topo.cycle.order):
            if name not in topo.graphs:
                e.append((f"topology.cycle.order.{k}", f"unknown graph '{name}'"))
        period_ns = to_ns(topo.cycle.period)
        if period_ns < 1:
            e.append(("topology.cycle.period", "must be ≥ 1e-09 (the clock counts whole ns)"))
        elif (to_ns(end) - to_ns(t0)) // period_ns > MAX_CYCLE_STEPS:
            too_many = f"switches more than {MAX_CYCLE_STEPS} times over [t0, end]"
            e.append(("topology.cycle.period", too_many))
    if topo.schedule is not None:
        prev = None
        for k, (start, name) in enumerate(topo.schedule):
            if name not in topo.graphs:
                e.append((f"topology.schedule.{k}", f"unknown graph '{name}'"))
            if k == 0 and start != t0:
                e.append(("topology.schedule.0", f"must start at t0 = {t0:g}, got {start:g}"))
            if prev is not None and not start > prev:
                e.append((f"topology.schedule.{k}", f"start {start:g} must be > {prev:g}"))
            prev = start
    for k, (a, b) in enumerate(topo.empty_intervals):
        if not a < b:
            e.append((f"topology.empty_intervals.{k}", f"start {a:g} must be < end {b:g}"))

    # network
    for k, (a, b) in enumerate(sc.network.outages):
        if not a < b:
            e.append((f"network.outages.{k}", f"start {a:g} must be < end {b:g}"))
    seen_links: dict[tuple[int, int], int] = {}
    for k, link in enumerate(sc.network.links):
        for j, (a, b) in enumerate(link.outages):
            if not a < b:
                e.append((f"network.links.{k}.outages.{j}", f"start {a:g} must be < end {b:g}"))
        for key in ("src", "dst"):
            if getattr(link, key) >= n:
                e.append((f"network.links.{k}.{key}", f"must be an agent in 0..{n - 1}"))
        if link.src == link.dst:
            e.append((f"network.links.{k}", "src and dst must differ"))
        first = seen_links.setdefault((link.src, link.dst), k)
        if first != k:
            dup = f"duplicate override of link {link.src} → {link.dst} (see network.links.{first})"
            e.append((f"network.links.{k}", dup))
    for path, model in _delay_models(sc):
        if model.model == "uniform" and model.low > model.high:
            e.append((f"{path}.low", f"must be ≤ high = {model.high:g}"))
    if not e:
        from .sizes import memory_errors

        e.extend(memory_errors(sc))
    return e


def _delay_models(sc: Scenario):
    yield "network.delay", sc.network.delay
    for k, link in enumerate(sc.network.links):
        if link.delay is not None:
            yield f"network.links.{k}.delay", link.delay


def semantic_warnings(sc: Scenario) -> list[str]:
    """Problems that do not stop a run: disconnected graphs, η below the paper's bound.

    Runs on a scenario that passed :func:`semantic_errors`.
    """
    from .graphs import Topology

    topo = Topology(sc)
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
    if law in ("fwat", "fwat-double") and lam2 > 0 and sc.protocol.eta is not None:
        bound = 1.0 / lam2**2
        if sc.protocol.eta <= bound:
            out.append(
                f"protocol.eta: {sc.protocol.eta:g} is below the paper's bound 1/λ̄2² = {bound:.4g}"
            )
    if law == "pal" and lam2 > 0 and sc.protocol.eta is not None and sc.protocol.eta <= 1 / lam2:
        out.append(f"protocol.eta: {sc.protocol.eta:g} is below Pal's bound 1/λ̄2 = {1 / lam2:.4g}")
    if law == "fwat-double" and sc.protocol.eta2 is not None and sc.protocol.eta2 <= 1:
        out.append(f"protocol.eta2: {sc.protocol.eta2:g} ≤ 1; the paper needs η2 > 1")
    return out


def roundoff_amplification(c: float) -> float:
    """∏_{1 ≤ m ≤ c/2} |1 − c/m|: the growth of round-off over the last samples before tf.

    Linearised near tf with m samples left, one sample multiplies a mode by 1 − c/m
    (SPEC §1.4); capped at 1e304 to stay finite.
    """
    if not math.isfinite(c):
        return math.exp(700.0)
    # every factor is ≥ 1 (m ≤ c/2): the partial sums only grow, so stop at the cap
    log_sum = 0.0
    for m in range(1, int(c / 2) + 1):
        log_sum += math.log(abs(1.0 - c / m))
        if log_sum >= 700.0:
            return math.exp(700.0)
    return math.exp(log_sum)


def diagnostics(sc: Scenario) -> dict[str, Any]:
    """What ``fwat-des check`` reports: spectra, η bound and margin, end-window instability,
    round-off amplification and first-sample overshoot."""
    from .graphs import Topology
    from .initial import initial_states

    topo = Topology(sc)
    n = sc.agents.n
    graphs = {name: _graph_entry(topo, name) for name in topo.graphs}
    lam2 = topo.lambda2_min()
    lmax = topo.lambda_max()
    pr = sc.protocol
    h = sc.sampling.period
    out: dict[str, Any] = {"graphs": graphs, "lambda2_min": lam2, "lambda_max": lmax}
    gain = pr.kappa if pr.law == "pt-linear" else pr.eta
    out["eta_bound"] = (1 / lam2**2) if lam2 > 0 else None
    if pr.law == "pal":
        out["eta_bound_pal"] = (1 / lam2) if lam2 > 0 else None
    if pr.eta is not None and out["eta_bound"] is not None:
        out["eta_margin"] = pr.eta / out["eta_bound"]
    if pr.law in TF_LAWS and gain is not None:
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
    if pr.law == "fwat-double":
        out["first_sample"] = _first_sample_tracking(sc, topo)
    if sc.agents.dynamics == "single" and pr.law in ("fwat", "pal"):
        x0 = initial_states(sc)["x"]
        edges = topo.edges_at(to_ns(sc.time.t0))
        out["first_sample"] = _first_sample(x0, edges, n, pr.law, pr.param("eta"), sc)
    return out


def _graph_entry(topo, name: str) -> dict[str, Any]:
    """One graph's row of ``check``: its spectrum; where λ2 or λmax could not be computed to
    tolerance, the shown value is the conservative end of ``lambda2_bounds`` (the lower) or
    ``lambda_max_bounds`` (the upper)."""
    from .spectra import lambda_max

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
    from .spectra import sparse_laplacian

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
    sampled law then oscillates or overflows; SPEC §1.4)."""
    from .initial import initial_states
    from .spectra import sparse_laplacian

    pr, ag = sc.protocol, sc.agents
    n = ag.n
    init = initial_states(sc)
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
