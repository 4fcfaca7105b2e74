"""What runs a scenario runs a validated one, and a validated scenario cannot change.

``simulate``, ``reference.sampled``/``continuous`` and ``sweep`` take a Scenario; one that
:func:`load_scenario` returned runs as it is, any other (``model_copy(update=...)``,
``Scenario(...)``, ``model_validate``, ``model_construct``) is validated first, as a file is.
The models hold tuples and read-only dicts, and :meth:`Scenario.to_dict` still gives the
plain dict of TOML types that run directories and study fingerprints are made of.
"""

from __future__ import annotations

import copy
import glob
import hashlib
import json
import pickle
import tomllib
from operator import delitem, ior, setitem
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import tomli_w

import fwat_des as fd
from fwat_des import reference
from fwat_des.scenario.schema import EdgesGraph, Scenario, TopologySection

ROOT = Path(__file__).resolve().parent.parent
EXAMPLE1 = ROOT / "scenarios" / "paper_example1.toml"
STUDY_BASE = ROOT / "scenarios" / "studies" / "example1_network.toml"


@pytest.fixture
def sc() -> Scenario:
    """Example 1 over its first second (two switches)."""
    return fd.load_scenario(EXAMPLE1, {"time.tf": 1.0, "time.end": 1.0}, warn=False)


def section(sc: Scenario, name: str, **changes: Any) -> dict[str, Any]:
    """``model_copy`` update of one section: what a user changing a field writes."""
    return {name: getattr(sc, name).model_copy(update=changes)}


def errors_of(call, *args: Any, **kwargs: Any) -> list[tuple[str, str]]:
    with pytest.raises(fd.ScenarioError) as info:
        call(*args, **kwargs)
    return info.value.errors


# --------------------------------------------------------------------------------------
# models that did not come from load_scenario are validated


def test_simulate_refuses_a_copy_with_a_negative_period(sc):
    # before: status ok with an empty states table
    bad = sc.model_copy(update=section(sc, "sampling", period=-0.1))
    assert errors_of(fd.simulate, bad) == [("sampling.period", "must be > 0")]


def test_simulate_refuses_a_copy_with_a_negative_eta(sc):
    # before: the run diverged
    bad = sc.model_copy(update=section(sc, "protocol", eta=-3.0))
    assert errors_of(fd.simulate, bad) == [("protocol.eta", "must be > 0")]


def test_simulate_refuses_a_copy_with_an_unknown_law(sc):
    # before: KeyError inside the engine
    bad = sc.model_copy(update=section(sc, "protocol", law="nope"))
    [(path, message)] = errors_of(fd.simulate, bad)
    assert path == "protocol.law" and message.startswith("must be one of 'fwat'")


def test_every_problem_of_a_copy_is_reported(sc):
    structural = sc.model_copy(
        update={**section(sc, "sampling", period=-0.1), **section(sc, "protocol", eta=-3.0)}
    )
    assert errors_of(fd.simulate, structural) == [
        ("protocol.eta", "must be > 0"),
        ("sampling.period", "must be > 0"),
    ]
    # cross-field problems only (each field is valid on its own): two agents, edges on 0..3
    semantic = sc.model_copy(update={**section(sc, "time", tf=-1.0), **section(sc, "agents", n=2)})
    errors = errors_of(fd.simulate, semantic)
    assert ("time.tf", "must be > t0 = 0") in errors
    assert ("topology.graphs.G1.edges.0", "agents must be in 0..1, got [0, 3]") not in errors
    assert ("topology.graphs.G1.edges.1", "agents must be in 0..1, got [0, 3]") in errors
    assert ("topology.graphs.G3.edges.2", "agents must be in 0..1, got [3, 2]") in errors


@pytest.mark.parametrize("make", ["constructor", "model_validate"])
def test_models_made_without_load_scenario_get_the_cross_field_checks(sc, make):
    data = sc.to_dict()
    data["time"]["tf"] = -1.0  # structurally valid, but tf ≤ t0
    model = Scenario(**data) if make == "constructor" else Scenario.model_validate(data)
    assert ("time.tf", "must be > t0 = 0") in errors_of(fd.simulate, model)


def test_simulate_validates_a_model_construct(sc):
    # model_construct checks nothing: a plain list of edges, one of them to agent 99
    topology = TopologySection.model_construct(
        graphs={"G1": EdgesGraph.model_construct(edges=[[0, 1], [0, 99]])},
        cycle=sc.topology.cycle,
    )
    bad = Scenario.model_construct(**{**sc.__dict__, "topology": topology})
    assert errors_of(fd.simulate, bad) == [
        ("topology.graphs.G1.edges.1", "agents must be in 0..3, got [0, 99]"),
        ("topology.cycle.order.1", "unknown graph 'G2'"),
        ("topology.cycle.order.2", "unknown graph 'G3'"),
    ]
    missing = Scenario.model_construct(time=sc.time, agents=sc.agents)
    assert errors_of(fd.simulate, missing) == [
        ("protocol", "required"),
        ("sampling", "required"),
        ("topology", "required"),
    ]


def test_reference_solutions_refuse_a_copy_they_would_misread(sc):
    # before: sampled returned an empty "ok" frame, continuous solved for η = −3
    bad_period = sc.model_copy(update=section(sc, "sampling", period=-0.1))
    assert errors_of(reference.sampled, bad_period) == [("sampling.period", "must be > 0")]
    bad_eta = sc.model_copy(update=section(sc, "protocol", eta=-3.0))
    assert errors_of(reference.continuous, bad_eta, [0.0, 1.0]) == [("protocol.eta", "must be > 0")]


def test_sweep_refuses_a_bad_copy_before_running(sc):
    bad = sc.model_copy(update=section(sc, "sampling", period=-0.1))
    errors = errors_of(fd.sweep, bad, {"protocol.eta": [3.0, 4.0]}, workers=1)
    assert errors == [("base: sampling.period", "must be > 0")]


def test_a_valid_copy_runs_as_the_original(sc):
    copies = [
        sc.model_copy(),
        Scenario.model_construct(**sc.__dict__),
        pickle.loads(pickle.dumps(sc)),
    ]
    want = fd.simulate(sc).states
    for other in copies:
        res = fd.simulate(other)
        assert res.scenario == sc and res.metrics["status"] == "ok"
        # the same scenario through the same engine: the same numbers, bit for bit
        assert res.states.equals(want)


def test_the_loaded_scenario_is_not_validated_again(sc, monkeypatch):
    import fwat_des.scenario.load as scenario_module

    def fail(*args: Any, **kwargs: Any) -> Scenario:
        raise AssertionError("validated again")

    monkeypatch.setattr(scenario_module, "load_scenario", fail)
    assert scenario_module.validated(sc) is sc
    with pytest.raises(AssertionError, match="validated again"):
        scenario_module.validated(sc.model_copy())  # a copy is another object


def test_simulate_refuses_what_is_not_a_scenario(sc):
    errors = errors_of(fd.simulate, sc.to_dict())
    assert errors == [("", "expected a Scenario (from load_scenario), got dict")]


# --------------------------------------------------------------------------------------
# a validated scenario cannot be changed in place

EDITS = {
    "append an edge": (lambda s: s.topology.graphs["G1"].edges.append((0, 99)), AttributeError),
    "set an edge": (lambda s: setitem(s.topology.graphs["G1"].edges, 0, (0, 2)), TypeError),
    "set an edge's end": (lambda s: setitem(s.topology.graphs["G1"].edges[0], 1, 2), TypeError),
    "extend the cycle": (lambda s: s.topology.cycle.order.append("G1"), AttributeError),
    "set a bound of x0": (lambda s: setitem(s.agents.x0.uniform, 1, 9.0), TypeError),
    "add a graph": (
        lambda s: setitem(s.topology.graphs, "G4", s.topology.graphs["G1"]),
        TypeError,
    ),
    "delete a graph": (lambda s: delitem(s.topology.graphs, "G1"), TypeError),
    "update the graphs": (
        lambda s: s.topology.graphs.update(G1=s.topology.graphs["G2"]),
        TypeError,
    ),
    "pop a graph": (lambda s: s.topology.graphs.pop("G1"), TypeError),
    "popitem": (lambda s: s.topology.graphs.popitem(), TypeError),
    "clear the graphs": (lambda s: s.topology.graphs.clear(), TypeError),
    "setdefault": (lambda s: s.topology.graphs.setdefault("G4", None), TypeError),
    "merge into the graphs": (lambda s: ior(s.topology.graphs, {"G4": None}), TypeError),
    "add an outage": (lambda s: s.network.outages.append((0.0, 1.0)), AttributeError),
    "add a link": (lambda s: s.network.links.append(None), AttributeError),
    "edit the provenance": (lambda s: setitem(s.provenance, "source", "x"), TypeError),
    "clear the provenance": (lambda s: s.provenance.clear(), TypeError),
}


@pytest.mark.parametrize("name", EDITS)
def test_in_place_edits_are_refused_at_the_edit(name):
    sc = fd.load_scenario(EXAMPLE1, {"provenance": {"source": "here"}}, warn=False)
    before = sc.to_dict()
    edit, error = EDITS[name]
    with pytest.raises(error):
        edit(sc)
    assert sc.to_dict() == before


def test_read_only_tables_behave_as_dicts(sc):
    graphs = sc.topology.graphs
    assert list(graphs) == ["G1", "G2", "G3"]
    assert graphs == {k: graphs[k] for k in ("G1", "G2", "G3")}
    plain = graphs.copy()
    plain["G4"] = graphs["G1"]  # a copy is the user's own dict
    assert "G4" not in graphs
    for twin in (pickle.loads(pickle.dumps(sc)), copy.deepcopy(sc), copy.copy(sc)):
        assert twin == sc and type(twin.topology.graphs) is type(graphs)
    assert hash(sc) == hash(pickle.loads(pickle.dumps(sc)))


# --------------------------------------------------------------------------------------
# to_dict: the same plain dict as before (run directories' scenario.toml, study fingerprints)

# scenarios/studies/example1_network.toml with every default filled in, in the schema's field
# order (the order tomli_w writes): written out from the file and the schema's defaults.
STUDY_BASE_DICT: dict[str, Any] = {
    "name": "example-1-network",
    "seed": 7,
    "time": {"t0": 0.0, "tf": 4.0, "end": 4.5},
    "agents": {"n": 4, "dynamics": "single", "x0": {"uniform": [0.0, 1.0]}, "hand_length": 0.1},
    "protocol": {"law": "fwat", "eta": 3.0, "kappa": 2.0, "guard": {}},
    "sampling": {"period": 1e-3, "offsets": "zero", "jitter": 0.0},
    "sensing": {"mode": "local", "noise": 0.0},
    "topology": {
        "graphs": {
            "G1": {"edges": [[0, 1], [0, 3], [2, 1]]},
            "G2": {"edges": [[0, 3], [2, 1], [2, 3]]},
            "G3": {"edges": [[1, 0], [0, 3], [3, 2]]},
        },
        "cycle": {"period": 0.5, "order": ["G1", "G2", "G3"]},
        "empty_intervals": [],
    },
    "network": {
        "delay": {"model": "constant", "value": 0.0},
        "loss": {"model": "none"},
        "on_link_removed": "drop",
        "max_age": float("inf"),
        "links": [],
        "outages": [],
    },
    "log": {"every": 10, "messages": False, "settle_tol": 1e-3, "blowup": 1e12},
}


def _is_subtree(part: Any, whole: Any) -> bool:
    if isinstance(part, dict):
        return isinstance(whole, dict) and all(
            k in whole and _is_subtree(v, whole[k]) for k, v in part.items()
        )
    return type(part) is type(whole) and part == whole


def test_to_dict_is_the_file_with_its_defaults():
    with STUDY_BASE.open("rb") as fh:
        assert _is_subtree(tomllib.load(fh), STUDY_BASE_DICT)  # the expectation is the file's
    got = fd.load_scenario(STUDY_BASE, warn=False).to_dict()
    # json.dumps (no sort_keys) tells key order and 1 from 1.0: what tomli_w would write
    assert json.dumps(got) == json.dumps(STUDY_BASE_DICT)
    assert tomli_w.dumps(got) == tomli_w.dumps(STUDY_BASE_DICT)


def test_study_fingerprint_is_the_digest_of_the_plain_base():
    from fwat_des.studies.study import load_study

    study = load_study(ROOT / "scenarios" / "studies" / "sampling.toml")
    measures = ["check", "end_window", "first_sample"]  # the study file's
    canonical = json.dumps(
        {"base": STUDY_BASE_DICT, "measures": measures},
        sort_keys=True,
        separators=(",", ":"),
        ensure_ascii=False,
    )
    assert study.fingerprint() == hashlib.sha256(canonical.encode()).hexdigest()[:16]


def _pydantic_plain(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _pydantic_plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_pydantic_plain(v) for v in value]
    return value


@pytest.mark.parametrize(
    "path", sorted(glob.glob(str(ROOT / "scenarios" / "*.toml"))), ids=lambda p: Path(p).stem
)
def test_to_dict_agrees_with_pydantic_serialisation(path):
    sc = fd.load_scenario(path, {"provenance": {"source": path}}, warn=False)
    # pydantic's own serialiser, tuples made lists: how to_dict was computed before (the
    # same tables and values; the law's parameters, pydantic's extras, follow ``law``)
    want = _pydantic_plain(sc.model_dump(mode="python", exclude_none=True))
    got = sc.to_dict()
    assert json.dumps(got, sort_keys=True) == json.dumps(want, sort_keys=True)
    assert list(got["protocol"]) == ["law", *sc.protocol.law_params(), "guard"]
    assert tomllib.loads(tomli_w.dumps(got)) == got  # plain TOML types throughout
    assert fd.load_scenario(got, warn=False) == sc


def test_tuple_inputs_and_numpy_arrays_load_as_tuples():
    data = fd.load_scenario(EXAMPLE1, warn=False).to_dict()
    data["agents"]["x0"] = np.array([0.0, 0.25, 0.5, 1.0])
    data["topology"]["graphs"]["G1"]["edges"] = ((0, 1), (0, 3), (2, 1))
    sc = fd.load_scenario(data, warn=False)
    assert sc.agents.x0 == (0.0, 0.25, 0.5, 1.0)
    assert sc.topology.graphs["G1"].edges == ((0, 1), (0, 3), (2, 1))
