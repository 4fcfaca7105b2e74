"""pytest plugin of fwat_des: fixtures for testing protocols and scenarios.

Registered through the ``pytest11`` entry point ``fwat_des``, so installing the package makes
these fixtures available in any test suite without an import:

``fwat_scenario``
    A factory ``fwat_scenario(law="fwat", n=4, graph="cycle", **overrides)`` returning a
    small, valid, loaded :class:`fwat_des.Scenario` (tf = 1 s, h = 1 ms, ideal network).
    Overrides are dotted paths, given as ``**{"network.delay.value": 0.01}`` or with double
    underscores for dots, ``network__delay__value=0.01``.
``fwat_graphs``
    Small standard graphs as edge lists (``[[i, j], ...]``): ``path``, ``ring``, ``star``,
    ``complete`` on 4 agents and the paper's Example 1 ``G1``, ``G2``, ``G3``.
``fwat_rng``
    A :class:`numpy.random.Generator` seeded with 12345, fresh for each test.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from ..scenario.load import Scenario, apply_overrides, load_scenario

__all__ = ["fwat_graphs", "fwat_rng", "fwat_scenario", "scenario_dict"]

#: The paper's Example 1 graphs (0-based agents).
EXAMPLE1 = {
    "G1": [[0, 1], [0, 3], [2, 1]],
    "G2": [[0, 3], [2, 1], [2, 3]],
    "G3": [[1, 0], [0, 3], [3, 2]],
}

#: Default parameters of each law for the factory (valid for small connected graphs).
LAW_DEFAULTS: dict[str, dict[str, Any]] = {
    "fwat": {"eta": 3.0},
    "pal": {"eta": 3.0},
    "pt-linear": {"kappa": 3.0},
    "linear": {"k": 1.0},
    "finite-time": {"k": 1.0, "alpha": 0.5},
    "fixed-time": {"a": 1.0, "b": 1.0, "mu": 0.5, "nu": 1.5},
    "fwat-double": {"eta": 2.0, "eta2": 2.0, "t1": 0.5},
}


def standard_graphs(n: int = 4) -> dict[str, list[list[int]]]:
    """Edge lists of the path, ring, star and complete graphs on ``n`` agents, and (always on
    4 agents) the paper's Example 1 graphs ``G1``, ``G2``, ``G3``."""
    graphs = {
        "path": [[i, i + 1] for i in range(n - 1)],
        "ring": [[i, (i + 1) % n] for i in range(n)] if n > 2 else [[0, 1]],
        "star": [[0, i] for i in range(1, n)],
        "complete": [[i, j] for i in range(n) for j in range(i + 1, n)],
    }
    graphs.update(copy.deepcopy(EXAMPLE1))
    return graphs


def scenario_dict(
    law: str = "fwat", n: int = 4, graph: str = "cycle", **overrides: Any
) -> dict[str, Any]:
    """The scenario dict behind the ``fwat_scenario`` fixture (see the module docstring).

    ``graph`` is a networkx generator name (``cycle``, ``path``, ``complete``, ``star``), a
    name of :func:`standard_graphs` (``ring``, ``G1``, …) or ``"example1"`` (the paper's
    switching cycle G1 → G2 → G3 every 0.5 s; needs n = 4).
    """
    if law not in LAW_DEFAULTS:
        raise ValueError(f"unknown law {law!r}; choose from {sorted(LAW_DEFAULTS)}")
    d: dict[str, Any] = {
        "name": f"fwat-scenario-{law}-{graph}-{n}",
        "seed": 1,
        "time": {"t0": 0.0, "tf": 1.0},
        "agents": {"n": n, "x0": {"uniform": [0.0, 1.0]}},
        "protocol": {"law": law, **LAW_DEFAULTS[law]},
        "sampling": {"period": 1e-3},
    }
    if law == "fwat-double":
        d["agents"]["dynamics"] = "double"
        d["agents"]["v0"] = {"uniform": [0.0, 0.5]}
    std = standard_graphs(n)
    if graph == "example1":
        d["topology"] = {
            "graphs": {k: {"edges": v} for k, v in EXAMPLE1.items()},
            "cycle": {"period": 0.5, "order": ["G1", "G2", "G3"]},
        }
    elif graph in std:
        d["topology"] = {"graphs": {"g": {"edges": std[graph]}}, "schedule": [[0.0, "g"]]}
    else:
        d["topology"] = {"graphs": {"g": {"generator": graph}}, "schedule": [[0.0, "g"]]}
    dotted = {k.replace("__", "."): v for k, v in overrides.items()}
    return apply_overrides(d, dotted)


@pytest.fixture
def fwat_scenario() -> Callable[..., Scenario]:
    """Factory of small valid scenarios: ``fwat_scenario(law="fwat", n=4, graph="cycle",
    **dotted_overrides)`` → a loaded :class:`fwat_des.Scenario` (warnings off)."""

    def factory(law: str = "fwat", n: int = 4, graph: str = "cycle", **overrides: Any):
        return load_scenario(scenario_dict(law, n, graph, **overrides), warn=False)

    return factory


@pytest.fixture
def fwat_graphs() -> dict[str, list[list[int]]]:
    """Small standard graphs on 4 agents as edge lists: ``path``, ``ring``, ``star``,
    ``complete`` and the paper's Example 1 ``G1``, ``G2``, ``G3``."""
    return standard_graphs(4)


@pytest.fixture
def fwat_rng() -> np.random.Generator:
    """A seeded :class:`numpy.random.Generator` (seed 12345), fresh for each test."""
    return np.random.default_rng(12345)
