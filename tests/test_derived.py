"""A loaded scenario's topology and initial states are derived once — loading (its warnings),
checking and running it share them — and never outlive it or go stale."""

from __future__ import annotations

import gc
from pathlib import Path

import numpy as np
import pytest

import fwat_des as fd
from fwat_des.model import graphs
from fwat_des.scenario import derived
from fwat_des.scenario.diagnostics import diagnostics
from fwat_des.scenario.initial import initial_states

EXAMPLE = Path(__file__).resolve().parents[1] / "scenarios" / "paper_example1.toml"
LINKED = {"network.links": [{"src": 0, "dst": 1, "delay": {"model": "constant", "value": 0.01}}]}


@pytest.fixture
def builds(monkeypatch):
    """How many Topology objects are built."""
    count = {"n": 0}
    init = graphs.Topology.__init__

    def counting(self, sc):
        count["n"] += 1
        init(self, sc)

    monkeypatch.setattr(graphs.Topology, "__init__", counting)
    return count


def test_load_check_and_run_build_the_topology_once(builds):
    # warnings, the link-override check, diagnostics and the engine each need it
    sc = fd.load_scenario(EXAMPLE, {"time.end": 4.0, **LINKED})
    diagnostics(sc)
    fd.simulate(sc)
    fd.reference.sampled(sc)
    assert builds["n"] == 1


def test_a_changed_copy_derives_its_own(builds):
    sc = fd.load_scenario(EXAMPLE, {"time.end": 4.0}, warn=False)
    ring = fd.load_scenario(
        sc,
        {
            "topology.graphs": {"r": {"generator": "cycle"}},
            "topology.cycle": None,
            "topology.schedule": [[0.0, "r"]],
        },
        warn=False,
    )
    assert derived.topology_of(ring).used_graphs == ["r"]
    assert derived.topology_of(sc).used_graphs == ["G1", "G2", "G3"]
    # a model the schema did not validate is derived afresh every time, never kept
    raw = fd.Scenario.model_construct(**dict(sc))
    assert derived.topology_of(raw) is not derived.topology_of(raw)


def test_initial_states_are_drawn_once_and_read_only():
    sc = fd.load_scenario(EXAMPLE, warn=False)
    first, again = derived.initial_states_of(sc), derived.initial_states_of(sc)
    assert first["x"] is again["x"]
    assert np.array_equal(first["x"], initial_states(sc)["x"])  # the same draws
    with pytest.raises(ValueError):
        first["x"][0] = 1.0


def test_what_is_derived_goes_with_the_scenario():
    sc = fd.load_scenario(EXAMPLE, warn=False)
    derived.topology_of(sc)
    key = id(sc)
    assert key in derived._DERIVED
    del sc
    gc.collect()
    assert key not in derived._DERIVED


def test_directed_pairs_are_every_used_graphs_links_sorted():
    """The links' numbering of the vector engines: both directions of every edge of every
    graph the schedule uses (not the unused one), once each, sorted."""
    from fwat_des.engine.cohorts.banks import directed_pairs

    topology = {
        "graphs": {
            "a": {"edges": [[0, 1], [2, 1], [3, 0]]},
            "b": {"edges": [[1, 0], [2, 3]]},
            "unused": {"edges": [[0, 2]]},
            "none": {"edges": []},
        },
        "schedule": [[0.0, "a"], [1.0, "none"], [2.0, "b"]],
    }
    sc = fd.load_scenario(EXAMPLE, {"topology": topology}, warn=False)
    want = sorted({(0, 1), (1, 0), (1, 2), (2, 1), (0, 3), (3, 0), (2, 3), (3, 2)})
    pairs = directed_pairs(derived.topology_of(sc))
    assert pairs.dtype == np.int64 and pairs.shape == (len(want), 2)
    assert [tuple(p) for p in pairs.tolist()] == want
