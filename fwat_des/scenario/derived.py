"""What a loaded scenario derives, computed once per scenario object: its topology (graphs
generated, segments, adjacency, spectra on demand) and its initial states.

Loading a scenario, warning about it, checking it and running it each need these; at 10⁵
agents building them costs seconds (a random regular graph, 10⁵ initial-state streams), so
they are kept with the scenario while it lives. Only for a scenario the schema validated
(:func:`remember`, called by :func:`fwat_des.load_scenario`): its fields are immutable, so
what is derived from it cannot go stale. Any other model is derived afresh each time.
"""

from __future__ import annotations

import weakref
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from ..model.graphs import Topology
    from .schema import Scenario

__all__ = ["initial_states_of", "remember", "topology_of"]

#: the schema-validated scenarios, by identity, while they live
_KNOWN: weakref.WeakValueDictionary[int, Any] = weakref.WeakValueDictionary()
#: what each derived: id → {"topology": Topology, "initial": {name: read-only array}}
_DERIVED: dict[int, dict[str, Any]] = {}


def remember(sc: Scenario) -> None:
    """Mark ``sc`` (just validated by the schema) as one whose derived values may be kept."""
    key = id(sc)
    if _KNOWN.get(key) is not sc:
        _KNOWN[key] = sc
        _DERIVED.pop(key, None)  # (a dead object's id, reused)
        weakref.finalize(sc, _DERIVED.pop, key, None)


def _kept(sc: Scenario) -> dict[str, Any] | None:
    key = id(sc)
    return _DERIVED.setdefault(key, {}) if _KNOWN.get(key) is sc else None


def topology_of(sc: Scenario) -> Topology:
    """``Topology(sc)``, built once per validated scenario (it raises ScenarioError for a
    graph that cannot be drawn, and is then tried again on the next call)."""
    from ..model.graphs import Topology

    kept = _kept(sc)
    if kept is None:
        return Topology(sc)
    if "topology" not in kept:
        kept["topology"] = Topology(sc)
    return kept["topology"]


def initial_states_of(sc: Scenario) -> dict[str, np.ndarray]:
    """:func:`fwat_des.scenario.initial.initial_states` of ``sc``, drawn once per validated
    scenario; the arrays are read-only (copy one to change it)."""
    from .initial import initial_states

    kept = _kept(sc)
    if kept is None:
        return initial_states(sc)
    if "initial" not in kept:
        arrays = initial_states(sc)
        for a in arrays.values():
            a.setflags(write=False)
        kept["initial"] = arrays
    return dict(kept["initial"])
