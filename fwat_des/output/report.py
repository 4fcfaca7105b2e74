"""The text reports of the command line: the run summary and the ``check`` diagnostics."""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from ..scenario.schema import Scenario
    from .results import Result


def summary_lines(res: Result, out: Path, written: list[str]) -> list[str]:
    """The one-screen summary ``fwat-des run`` prints."""
    sc = res.scenario
    m = res.metrics
    pr = sc.protocol

    params = ", ".join(f"{p} = {fmt(v)}" for p, v in pr.law_params().items())
    guards = [f"{k} = {fmt(v)}" for k, v in pr.guard.model_dump(exclude_none=True).items()]
    rows: list[tuple[str, str]] = [
        ("scenario", f"{sc.name or '(unnamed)'}  (seed {sc.seed})"),
        ("agents", f"n = {sc.agents.n}, {sc.agents.dynamics}"),
        ("law", f"{pr.law} ({params})" + (f", guards: {', '.join(guards)}" if guards else "")),
        (
            "time",
            f"t0 = {fmt(sc.time.t0)} s, tf = {fmt(sc.time.tf)} s, end = {fmt(sc.time.end_time)} s, "
            f"h = {fmt(sc.sampling.period)} s",
        ),
    ]
    if m.get("status") == "diverged":
        detail = ""
        ev = res.events
        if len(ev):
            hit = ev[ev["kind"] == "diverged"]
            if len(hit):
                detail = f" ({hit['detail'].iloc[0]})"
        rows.append(("status", f"DIVERGED at t = {fmt(m.get('diverged_at'))} s{detail}"))
    else:
        rows.append(("status", str(m.get("status"))))
    never = "n/a" if m.get("status") == "diverged" else "never"
    rows += [
        ("disagreement at tf", fmt(m.get("disagreement_at_tf"))),
        ("consensus error at tf", fmt(m.get("consensus_error_at_tf"))),
        ("average drift", fmt(m.get("average_drift"))),
        ("settling time", fmt(m.get("settling_time"), " s", none=never)),
        ("max |u|", fmt(m.get("max_abs_input"))),
        ("min λ2, η bound 1/λ2²", f"{fmt(m.get('lambda2_min'))}, {fmt(m.get('eta_bound'))}"),
    ]
    counts = [
        (key, m.get(f"messages_{key}"))
        for key in ("delivered", "lost", "stale", "link_down", "in_flight")
    ]
    rows.append(
        (
            "messages",
            f"{m.get('messages_sent', 0)} sent: "
            + ", ".join(f"{v} {k.replace('_', ' ')}" for k, v in counts if v is not None),
        )
    )
    rows.append(("wall time", fmt(m.get("wall_time_s"), " s", digits=3)))
    rows.append(("wrote", f"{out}{os.sep}"))
    width = max(len(k) for k, _ in rows)
    lines = [f"{key:<{width}}  {value}" for key, value in rows]
    lines.append(f"{'':<{width}}  " + " ".join(written))
    return lines


#: Round-off amplification above which the end window makes round-off visible / fatal.
VISIBLE_AMPLIFICATION = 1e8


FATAL_AMPLIFICATION = 1e16


def check_report(sc: Scenario, diag: Mapping[str, Any]) -> list[str]:
    """The lines ``fwat-des check`` prints for a scenario and its ``diagnostics``."""
    pr = sc.protocol
    h = sc.sampling.period
    lines = [
        f"scenario {sc.name or '(unnamed)'}: valid",
        f"  n = {sc.agents.n} ({sc.agents.dynamics}), law {pr.law}, h = {fmt(h)} s, "
        f"t0 = {fmt(sc.time.t0)} s, tf = {fmt(sc.time.tf)} s, end = {fmt(sc.time.end_time)} s",
        "",
        "graphs",
    ]
    graphs = diag.get("graphs", {})
    table = [("name", "λ2", "λmax", "connected", "edges", "")]
    for name, g in graphs.items():
        table.append(
            (
                name,
                fmt(g["lambda2"]),
                fmt(g["lambda_max"]),
                "yes" if g["connected"] else "NO",
                str(g["edges"]),
                "" if g.get("in_schedule", True) else "(not in the schedule)",
            )
        )
    widths = [max(len(row[k]) for row in table) for k in range(len(table[0]))]
    for row in table:
        lines.append(
            "  " + "  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)).rstrip()
        )

    for name, g in graphs.items():
        for key, shown, symbol in (
            ("lambda2_bounds", "lower", "λ2"),
            ("lambda_max_bounds", "upper", "λmax"),
        ):
            if key in g:
                low, high = g[key]
                lines.append(
                    f"  {name}: {symbol} not computed to tolerance in bounded effort: "
                    f"{fmt(low)} ≤ {symbol} ≤ {fmt(high)} (shown: the {shown} bound)"
                )
    lam2 = diag.get("lambda2_min")
    lines += [
        "",
        f"λ̄2 (smallest λ2 over the schedule) = {fmt(lam2)}, λmax = {fmt(diag.get('lambda_max'))}",
    ]
    if pr.law in ("fwat", "fwat-double", "pal"):
        bound = diag.get("eta_bound")
        if bound is None:
            lines.append("η bound 1/λ̄2²: none (a graph of the schedule is disconnected)")
        else:
            margin = diag.get("eta_margin")
            verdict = (
                "meets the paper's bound"
                if margin is not None and margin > 1
                else "BELOW the paper's bound"
            )
            lines.append(
                f"η bound 1/λ̄2² = {fmt(bound)}; η = {fmt(pr.get('eta'))}, "
                f"margin η/bound = {fmt(margin)} ({verdict})"
            )
        if pr.law == "pal" and diag.get("eta_bound_pal") is not None:
            b = diag["eta_bound_pal"]
            ok = pr.get("eta") is not None and pr.get("eta") > b
            lines.append(
                f"Pal's bound 1/λ̄2 = {fmt(b)}; margin η/bound = {fmt((pr.get('eta') or 0) / b)} "
                f"({'meets' if ok else 'BELOW'} Pal's bound)"
            )

    lines.append("")
    if "c" in diag:
        c = diag["c"]
        c_text = {"pt-linear": "κ·λmax", "pal": "η·λmax"}.get(pr.law, "η·λmax²")
        gain = "κ" if pr.law == "pt-linear" else "η"
        square = "" if pr.law in ("pal", "pt-linear") else "²"
        lines.append(
            f"end window: the sampled law is unstable once tf − t < c·h/2, c = {c_text} = {fmt(c)}"
        )
        lines.append(
            f"  unstable window before tf: {fmt(diag['unstable_window_s'])} s "
            f"= {fmt(diag['unstable_samples'])} samples ({gain}·h·λmax{square}/2)"
        )
        amp = diag["roundoff_amplification"]
        if amp > FATAL_AMPLIFICATION:
            verdict = "round-off grows to the size of the state: expect divergence"
        elif amp > VISIBLE_AMPLIFICATION:
            verdict = "round-off will be amplified to visible levels"
        else:
            verdict = "harmless"
        guarded = guard_note(sc, diag)
        if guarded:
            verdict = f"unguarded, {verdict}" if amp > VISIBLE_AMPLIFICATION else verdict
        elif amp > VISIBLE_AMPLIFICATION:
            verdict += "; consider protocol.guard.gain_cap"
        lines.append(f"  round-off amplification ∏|1 − c/m| = {amp:.3g}: {verdict}")
        if guarded:
            lines.append(f"  {guarded}")
        elif "gain_cap_stable" in diag:
            lines.append(
                f"  protocol.guard.gain_cap = {fmt(pr.guard.gain_cap)} is too large to "
                "stabilise the end window (needs gain_cap·h·"
                + ("λmax" if pr.law in ("pal", "pt-linear") else "λmax²")
                + " ≤ 2"
                + (
                    f": gain_cap ≤ {fmt(diag['gain_cap_limit'])})"
                    if diag.get("gain_cap_limit") is not None
                    else ")"
                )
            )
    else:
        lines.append(f"end window: law {pr.law} has no prescribed time, no end-window instability")

    first = diag.get("first_sample")
    if first is not None and "min_e0" in first:
        head = "OVERSHOOTS" if first["overshoots"] else "no overshoot"
        lines.append(
            f"first sample: {head} (initial tracking error e0 down to {fmt(first['min_e0'])}; "
            f"the tracking term asks for up to {fmt(first['max_tracking_input'])}"
            + (
                " — lower h, smaller initial errors or protocol.guard.input_limit)"
                if first["overshoots"]
                else ", clipped by protocol.guard.input_limit)"
                if first["limited_by_input_limit"]
                else ")"
            )
        )
    elif first is not None:
        d0, d1 = first["disagreement_t0"], first["disagreement_after_first_sample"]
        head = "OVERSHOOTS" if first["overshoots"] else "no overshoot"
        lines.append(
            f"first sample: {head} (disagreement {fmt(d0)} → {fmt(d1)}; "
            f"max |s_i| = {fmt(first['max_abs_s'])}, max |u_i| = {fmt(first['max_abs_u'])})"
        )
    lines += residual_lines(sc, diag.get("residual"))
    if "nominal" in diag:
        lines.append(nominal_line(diag["nominal"]))
    if diag.get("delay_margin") is not None:
        lines += delay_margin_lines(diag["delay_margin"])
    return lines


#: segments of the schedule listed one by one in the residual prediction, at most
SHOWN_SEGMENTS = 6


def residual_lines(sc: Scenario, res: Mapping[str, Any] | None) -> list[str]:
    """The predicted d(tf)/d(t0), segment by segment, and the warning over the tolerance."""
    if res is None:
        return []
    if not res.get("predicted"):
        return [f"residual at tf: not predicted ({res.get('reason')})"]
    how = "exact: the law is linear" if res["exact"] else "linearised sampled law"
    lines = [
        f"residual at tf: predicted d(tf)/d(t0) = {fmt(res['ratio'])} ({how}, {res['method']}); "
        f"round-off floor ≈ {res['roundoff_floor']:.1g}"
    ]
    if not res["linear_regime"]:
        lines.append(
            f"  (max |s_i| at t0 = {fmt(res['max_abs_s0'])}: outside the linear regime "
            "|s_i| ≪ 1, the prediction holds only once the states are close)"
        )
    segs = res["segments"]
    parts = [
        f"{'empty' if s['graph'] is None else s['graph']} from {fmt(s['start'])} s, "
        f"{s['samples']} samples: × {fmt(s['slow_factor'])}"
        for s in segs[:SHOWN_SEGMENTS]
    ]
    if len(segs) > SHOWN_SEGMENTS:
        parts.append(f"… {len(segs) - SHOWN_SEGMENTS} more")
    if parts:
        lines.append("  slowest mode (λ2 of each segment's graph): " + "; ".join(parts))
    tol = res["tolerance"]
    if res["ratio"] > tol:
        sug = res.get("suggest") or {}
        symbol = "κ" if sug.get("gain_name") == "kappa" else "η"
        ways = []
        if sug.get("gain") is not None:
            ways.append(f"{symbol} ≥ {fmt(sug['gain'])}")
        if sug.get("h") is not None:
            ways.append(f"h ≤ {fmt(sug['h'])} s")
        fix = (
            f": {' or '.join(ways)} would meet it (the slowest mode's, to leading order)"
            if ways
            else ": no gain or period meets it (the schedule never connects)"
        )
        lines.append(f"  warning: above the residual tolerance {fmt(tol)}{fix}")
    if res["roundoff_floor"] > tol:
        lines.append(
            f"  warning: round-off alone may leave more than the residual tolerance {fmt(tol)} "
            f"(~{res['roundoff_floor']:.0e}, within ~10×: the end window amplifies rounding); "
            "consider protocol.guard.gain_cap"
        )
    return lines


def nominal_line(nom: Mapping[str, Any]) -> str:
    """The nominal preview: diverges and when, or d(tf), drift and largest |u|."""
    if not nom.get("ran"):
        return f"nominal run: not previewed ({nom.get('reason')})"
    head = f"nominal run (sampled reference, ideal network, {fmt(nom['wall_s'], ' s', digits=2)})"
    over = "" if nom["every"] == 1 else f" over the logged samples (1 in {nom['every']})"
    big_u = f"max |u| = {fmt(nom['max_abs_input'])}{over}"
    if nom["status"] == "diverged":
        return f"{head}: DIVERGES at t = {fmt(nom['diverged_at'])} s ({big_u} before)"
    return (
        f"{head}: {nom['status']}, d(tf) = {fmt(nom['disagreement_at_tf'])} "
        f"(d(tf)/d(t0) = {fmt(nom['ratio'])}), average drift = {fmt(nom['average_drift'])}, "
        f"{big_u}"
    )


def delay_margin_lines(dm: Mapping[str, Any]) -> list[str]:
    """τ against π/(2kλmax) and against the sampled system's limit."""
    inside = {True: "inside", False: "OUTSIDE"}
    sampled_margin = dm["sampled_margin_s"]
    lines = [
        f"delay margin (linear, both states delayed, τ = {fmt(dm['tau'])} s): continuous "
        f"τ < π/(2kλmax) = {fmt(dm['continuous_margin_s'])} s "
        f"({inside[dm['inside_continuous']]})",
        f"  sampled, d = ⌊τ/h⌋ + 1 = {dm['samples_delay']} samples: h·k·λmax = "
        f"{fmt(dm['hk_lambda_max'])} vs 2·sin(π/(2(2d + 1))) = {fmt(dm['sampled_limit'])} "
        f"({inside[dm['inside_sampled']]}; stable for "
        + (f"τ < {fmt(sampled_margin)} s)" if sampled_margin is not None else "no delay)"),
    ]
    if dm.get("unequal_links"):
        lines.append("  (network.links override some delays: the margin is the default link's)")
    return lines


def guard_note(sc: Scenario, diag: Mapping[str, Any]) -> str:
    guard = sc.protocol.guard
    if diag.get("gain_cap_stable"):
        return (
            f"guarded: protocol.guard.gain_cap = {fmt(guard.gain_cap)} keeps the end window stable"
        )
    window = diag.get("unstable_window_s")
    if guard.freeze_before is not None and window is not None and guard.freeze_before >= window:
        return (
            f"guarded: protocol.guard.freeze_before = {fmt(guard.freeze_before)} s covers the "
            "unstable window"
        )
    return ""


def fmt(value: Any, unit: str = "", *, digits: int = 4, none: str = "n/a") -> str:
    """A number for people: 4 significant digits, ``none`` for None."""
    if value is None:
        return none
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, int):
        return f"{value}{unit}"
    try:
        v = float(value)
    except (TypeError, ValueError):
        return str(value)
    return f"{v:.{digits}g}{unit}"
