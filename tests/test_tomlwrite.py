"""The resolved scenario a run writes is TOML a person reads — small tables and arrays inline,
on one line, no key that does not apply — and reads back as exactly the same data."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import fwat_des as fd
from fwat_des.scenario.tomlwrite import WIDTH, applicable, dumps

SCENARIOS = sorted((Path(__file__).resolve().parents[1] / "scenarios").glob("*.toml"))


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.name)
def test_every_shipped_scenario_round_trips(path):
    sc = fd.load_scenario(path, warn=False)
    data = applicable(sc.to_dict())
    text = dumps(data)
    assert tomllib.loads(text) == data
    assert fd.load_scenario(tomllib.loads(text), warn=False).to_dict() == sc.to_dict()
    assert max(map(len, text.splitlines())) <= WIDTH


def test_edge_lists_are_written_inline_and_hand_length_only_for_unicycles(tmp_path):
    out = tmp_path / "run"
    sc = fd.load_scenario(
        SCENARIOS[0].parent / "paper_example1.toml", {"time.end": 0.01}, warn=False
    )
    fd.simulate(sc).save(out, figures=False)
    text = (out / "scenario.toml").read_text(encoding="utf-8")
    # the file's own graph, [[0, 1], [0, 3], [2, 1]], on its own line
    assert "G1 = { edges = [[0, 1], [0, 3], [2, 1]] }" in text.splitlines()
    assert "hand_length" not in text  # a single integrator has no hand
    assert "[protocol.guard]" not in text  # an empty table says nothing
    unicycles = fd.load_scenario(SCENARIOS[0].parent / "paper_formation.toml", warn=False)
    assert applicable(unicycles.to_dict())["agents"]["hand_length"] == 0.1


def test_long_arrays_wrap_and_long_tables_become_tables():
    data = {
        "xs": list(range(60)),
        "links": [
            {"src": k, "dst": k + 1, "delay": {"model": "constant", "value": 0.5}} for k in range(3)
        ],
        "t": {"deep": {"name": "x" * 120}},
    }
    text = dumps(data)
    assert tomllib.loads(text) == data
    assert text.count("[[links]]") == 3
    assert "[t.deep]" in text
    assert all(len(line) <= WIDTH for line in text.splitlines() if "xxx" not in line)


KEYS = st.text(min_size=1, max_size=8)
SCALARS = (
    st.booleans()
    | st.integers(min_value=-(2**63), max_value=2**63 - 1)
    | st.floats(allow_nan=False)  # inf and -inf included; NaN ≠ NaN, tested below
    | st.text(max_size=12)
)
VALUES = st.recursive(
    SCALARS,
    lambda inner: st.lists(inner, max_size=5) | st.dictionaries(KEYS, inner, max_size=4),
    max_leaves=20,
)


@settings(max_examples=300, deadline=None)
@given(st.dictionaries(KEYS, VALUES, max_size=6))
def test_any_toml_data_reads_back_the_same(data):
    """Keys that need quotes, strings with quotes, backslashes, control characters, DEL and
    non-ASCII text, floats from 5e-324 to inf and −0.0, 64-bit integers, nested arrays and
    tables: what is written is read back equal, float for float (``repr`` round-trips)."""
    back = tomllib.loads(dumps(data))
    assert back == data
    assert typed(back) == typed(data)  # −0.0 stays −0.0, 1 stays 1 and not 1.0


def typed(value):
    """``value`` with every scalar as (type, repr) and tables in key order: equal for equal
    data, whatever the order the file wrote the keys in."""
    if isinstance(value, dict):
        return sorted((k, typed(v)) for k, v in value.items())
    if isinstance(value, list):
        return [typed(v) for v in value]
    return (type(value).__name__, repr(value))


def test_nan_is_written_as_toml_nan():
    assert math.isnan(tomllib.loads(dumps({"x": math.nan}))["x"])
