"""A scenario in a few lines: what ``repr(scenario)`` and a notebook's ``_repr_html_`` show
(the whole of it is ``scenario.to_dict()``, or the ``scenario.toml`` of a run).

Imports: nothing of fwat_des at module level (the scenario it is given).
"""

from __future__ import annotations

from typing import Any


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {_fmt(v)}" for k, v in value.items()) + "}"
    if isinstance(value, list):
        return (
            "[" + ", ".join(_fmt(v) for v in value[:4]) + (", ..." if len(value) > 4 else "") + "]"
        )
    return str(value)


def _model(spec: dict[str, Any]) -> str:
    """``uniform(low = 0, high = 0.002)``: a model and its parameters."""
    params = ", ".join(f"{k} = {_fmt(v)}" for k, v in spec.items() if k != "model")
    return f"{spec.get('model')}({params})"


def headline(sc: Any) -> dict[str, str]:
    """The scenario's essentials, one short line per section."""
    d = sc.to_dict()
    pr = d["protocol"]
    params = ", ".join(f"{k} = {_fmt(v)}" for k, v in pr.items() if k not in ("law", "guard"))
    law = f"{pr['law']}({params})"
    if pr.get("guard"):
        law += " with " + ", ".join(f"{k} = {_fmt(v)}" for k, v in pr["guard"].items())
    t, h = sc.time, sc.sampling.period
    samples = round((t.end_time - t.t0) / h)
    sampling = f"h = {h:g} s ({samples} samples)"
    if sc.sampling.offsets != "zero" or sc.sampling.jitter:
        sampling += f", offsets {_fmt(d['sampling']['offsets'])}, jitter {sc.sampling.jitter:g}"
    topo = sc.topology
    graphs = ", ".join(list(topo.graphs)[:6]) + (", ..." if len(topo.graphs) > 6 else "")
    if topo.cycle is not None:
        order = " → ".join(topo.cycle.order[:6])
        switching = f"cycle {order} every {topo.cycle.period:g} s"
    else:
        switching = f"schedule of {len(topo.schedule or ())} step(s)"
    topology = f"{switching} (graphs {graphs})"
    if topo.empty_intervals:
        topology += f", {len(topo.empty_intervals)} empty interval(s)"
    net = d["network"]
    network = f"delay {_model(net['delay'])}, loss {_model(net['loss'])}"
    if net.get("links"):
        network += f", {len(net['links'])} link override(s)"
    if net.get("outages"):
        network += f", {len(net['outages'])} outage(s)"
    sensing = d["sensing"]["mode"] + (f", noise {sc.sensing.noise:g}" if sc.sensing.noise else "")
    if sensing.startswith("messages") and d["sensing"].get("self"):
        sensing += f", own state {d['sensing']['self']}"
    out = {
        "name": str(sc.name),
        "seed": str(sc.seed),
        "agents": f"{sc.agents.n} {sc.agents.dynamics}",
        "protocol": law,
        "time": f"t0 = {t.t0:g}, tf = {t.tf:g}, end = {t.end_time:g} s",
        "sampling": sampling,
        "topology": topology,
        "network": network,
        "sensing": sensing,
    }
    if sc.plugins:
        out["plugins"] = ", ".join(sc.plugins)
    return out


def text(sc: Any) -> str:
    lines = [f"  {k}: {v}" for k, v in headline(sc).items()]
    return "Scenario(\n" + "\n".join(lines) + "\n)"


def html(sc: Any) -> str:
    from html import escape

    rows = "".join(
        f"<tr><th style='text-align:left'>{escape(k)}</th><td>{escape(v)}</td></tr>"
        for k, v in headline(sc).items()
    )
    return f"<b>fwat_des Scenario</b><table>{rows}</table>"
