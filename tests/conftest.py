"""Shared test helpers: small scenario dicts built from one base, with dotted overrides."""

from __future__ import annotations

import copy
from typing import Any

import pytest

from fwat_des.scenario import apply_overrides, load_scenario

EXAMPLE1_GRAPHS = {
    "G1": {"edges": [[0, 1], [0, 3], [2, 1]]},
    "G2": {"edges": [[0, 3], [2, 1], [2, 3]]},
    "G3": {"edges": [[1, 0], [0, 3], [3, 2]]},
}

BASE: dict[str, Any] = {
    "seed": 1,
    "time": {"t0": 0.0, "tf": 4.0},
    "agents": {"n": 4, "x0": {"uniform": [0.0, 1.0]}},
    "protocol": {"law": "fwat", "eta": 3.0},
    "sampling": {"period": 1e-3},
    "topology": {
        "graphs": copy.deepcopy(EXAMPLE1_GRAPHS),
        "cycle": {"period": 0.5, "order": ["G1", "G2", "G3"]},
    },
}


def scenario_dict(overrides: dict[str, Any] | None = None, **sections: Any) -> dict[str, Any]:
    """BASE with whole sections replaced (keyword) and dotted paths set (``overrides``)."""
    d = copy.deepcopy(BASE)
    for key, value in sections.items():
        d[key] = copy.deepcopy(value)
    return apply_overrides(d, overrides or {})


def make_scenario(overrides: dict[str, Any] | None = None, **sections: Any):
    return load_scenario(scenario_dict(overrides, **sections), warn=False)


@pytest.fixture
def make():
    """A scenario factory: ``make({"network.delay.value": 0.01})``."""
    return make_scenario
