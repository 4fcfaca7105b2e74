"""Inputs that are valid but surely not meant: warned of (``ScenarioWarning``) when the
scenario loads, and printed by ``fwat-des run`` and ``check`` as ``warning: ...`` lines.

Imports: model (the topology), scenario.schema.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .schema import Scenario


def suspicious_inputs(sc: Scenario) -> list[str]:
    """The warnings, each ``path: what it does and why it is probably not meant``."""
    out = []
    t = sc.time
    if t.end is not None and t.end < t.tf:
        out.append(
            f"time.end: {t.end:g} is before tf = {t.tf:g}: the run stops before its prescribed "
            "time, so the metrics at tf (disagreement_at_tf, consensus_error_at_tf) are empty"
        )
    if sc.network.links:
        from .derived import topology_of

        topo = topology_of(sc)
        edges = set().union(*(topo.graphs[name] for name in topo.used_graphs))
        for k, link in enumerate(sc.network.links):
            pair = (min(link.src, link.dst), max(link.src, link.dst))
            if pair not in edges:
                out.append(
                    f"network.links.{k}: agents {link.src} → {link.dst} are neighbours in no "
                    "graph of the schedule: the override changes nothing"
                )
    return out
