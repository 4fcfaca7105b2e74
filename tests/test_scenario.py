"""Scenario validation: every bad input is a ScenarioError naming its dotted path.

The table below mutates one valid, paper-like base scenario (Example 1) in one place per
case and asserts the exact path (and a fragment of the message) that must be reported.
"""

from __future__ import annotations

import copy
import json
import math
import re
import tomllib
import warnings
from typing import Any

import numpy as np
import pytest
import tomli_w
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from fwat_des.model.laws import LAWS
from fwat_des.scenario import (
    Scenario,
    ScenarioError,
    ScenarioWarning,
    apply_overrides,
    load_scenario,
    parse_override,
)

# Example 1 of the paper, every section written out so that each can be mutated.
BASE: dict[str, Any] = {
    "name": "base",
    "seed": 7,
    "time": {"t0": 0.0, "tf": 4.0, "end": 4.5},
    "agents": {"n": 4, "dynamics": "single", "x0": {"uniform": [0.0, 1.0]}},
    "protocol": {"law": "fwat", "eta": 3.0},
    "sampling": {"period": 1e-3, "offsets": "zero", "jitter": 0.0},
    "sensing": {"mode": "local", "noise": 0.0},
    "topology": {
        "graphs": {
            "G1": {"edges": [[0, 1], [0, 3], [2, 1]]},
            "G2": {"edges": [[0, 3], [2, 1], [2, 3]]},
            "G3": {"edges": [[1, 0], [0, 3], [3, 2]]},
            "ring": {"generator": "cycle"},
        },
        "cycle": {"period": 0.5, "order": ["G1", "G2", "G3"]},
        "empty_intervals": [[1.0, 1.5], [2.0, 2.25]],
    },
    "network": {
        "delay": {"model": "constant", "value": 0.0},
        "loss": {"model": "none"},
        "on_link_removed": "drop",
        "max_age": math.inf,
        "links": [{"src": 0, "dst": 1, "loss": {"model": "bernoulli", "p": 0.5}}],
    },
    "log": {"every": 1, "messages": True, "settle_tol": 1e-3, "blowup": 1e12},
}

DELETE = object()

#: The base with a piecewise-constant schedule instead of the cycle.
SCHEDULE = [
    ("topology.cycle", DELETE),
    ("topology.schedule", [[0.0, "G1"], [1.0, "G2"], [2.0, "ring"]]),
]
#: The base with double integrators and fwat-double (Example 2's law on Example 1's graphs).
DOUBLE = [
    ("agents.dynamics", "double"),
    ("agents.v0", {"uniform": [0.0, 0.5]}),
    ("protocol", {"law": "fwat-double", "eta": 3.0, "eta2": 2.0, "t1": 3.0}),
]
#: The base turned into the formation example (unicycles).
UNICYCLE = [
    (
        "agents",
        {
            "n": 4,
            "dynamics": "unicycle",
            "position0": {"uniform": [0.0, 1.5]},
            "heading0": [0.0, math.pi / 2, math.pi / 3, math.pi / 6],
            "offsets": [[0.0, 0.0], [1.0, 0.0], [1.0, -1.0], [0.0, -1.0]],
        },
    ),
    ("protocol", {"law": "fwat-double", "eta": 2.0, "eta2": 2.0, "t1": 3.0}),
    ("topology.cycle.order", ["ring"]),
]


def mutate(base: dict[str, Any], changes: list[tuple[str, Any]]) -> dict[str, Any]:
    """A deep copy of ``base`` with each dotted ``path`` set to a value (or deleted with
    ``DELETE``). Integer parts index lists (one past the end appends); missing tables are
    created."""
    out = copy.deepcopy(base)
    for path, value in changes:
        parts: list[Any] = [int(p) if p.lstrip("-").isdigit() else p for p in path.split(".")]
        node: Any = out
        for part in parts[:-1]:
            if isinstance(node, dict) and part not in node:
                node[part] = {}
            node = node[part]
        last = parts[-1]
        if value is DELETE:
            del node[last]
        elif isinstance(node, list) and last == len(node):
            node.append(copy.deepcopy(value))  # one past the end appends
        else:
            node[last] = copy.deepcopy(value)
    return out


def errors_of(data: Any, **kwargs: Any) -> list[tuple[str, str]]:
    with pytest.raises(ScenarioError) as info:
        load_scenario(data, warn=False, **kwargs)
    assert isinstance(info.value, ValueError)
    assert info.value.errors, "a ScenarioError must list its problems"
    return info.value.errors


def split_path(path: str) -> list[str]:
    """A reported path's parts; a quoted part ("a.b") is a key containing dots or quotes."""
    return [
        json.loads(q) if q else bare for q, bare in re.findall(r'("(?:[^"\\]|\\.)*")|([^.]+)', path)
    ]


def assert_clean_paths(data: Any, errors: list[tuple[str, str]]) -> None:
    """Every path is the user's keys and indices: all but its last part exist in ``data``
    (no pydantic branch labels such as 'constant' or 'function-after[...]'), and every
    message is short and free of pydantic boilerplate."""
    for path, message in errors:
        assert message and len(message) < 200 and "Input should" not in message, message
        assert not message.startswith("Value error"), message
        if not path:
            continue
        node = data
        parts = split_path(path)
        for depth, part in enumerate(parts):
            if isinstance(node, list) and part.lstrip("-").isdigit():
                assert int(part) < len(node), path
                node = node[int(part)]
            elif isinstance(node, dict) and part in node:
                node = node[part]
            else:
                # only a missing key (required) or a scalar's part may be absent
                assert depth == len(parts) - 1, (path, part)
                assert "[" not in part and "function" not in part, path


# --------------------------------------------------------------------------------------
# the table: (id, changes to BASE, path that must be reported, message fragment)

BAD: list[tuple[str, list[tuple[str, Any]], str, str]] = [
    # unknown keys, at several depths
    ("unknown-top", [("colour", "red")], "colour", "unknown key"),
    ("unknown-section-key", [("time.stop", 3.0)], "time.stop", "unknown key"),
    ("unknown-in-delay", [("network.delay.jitter", 0.1)], "network.delay.jitter", "unknown key"),
    (
        "unknown-in-edges-graph",
        [("topology.graphs.G1.weight", 2)],
        "topology.graphs.G1.weight",
        "unknown key",
    ),
    (
        "unknown-in-generated-graph",
        [("topology.graphs.ring.d", 2)],
        "topology.graphs.ring.d",
        "unknown key",
    ),
    ("unknown-in-distribution", [("agents.x0.scale", 1.0)], "agents.x0.scale", "unknown key"),
    ("unknown-in-guard", [("protocol.guard.gain", 1.0)], "protocol.guard.gain", "unknown key"),
    ("unknown-in-link", [("network.links.0.weight", 1.0)], "network.links.0.weight", "unknown key"),
    ("unknown-in-loss-none", [("network.loss.p", 0.1)], "network.loss.p", "unknown key"),
    # wrong types
    ("seed-bool", [("seed", True)], "seed", "must be an integer"),
    ("n-float", [("agents.n", 4.5)], "agents.n", "must be an integer"),
    ("n-whole-float", [("agents.n", 4.0)], "agents.n", "must be an integer"),
    ("tf-string", [("time.tf", "4")], "time.tf", "must be a number"),
    ("period-bool", [("sampling.period", True)], "sampling.period", "must be a number"),
    ("eta-bool", [("protocol.eta", False)], "protocol.eta", "must be a number"),
    ("messages-int", [("log.messages", 1)], "log.messages", "true or false"),
    ("name-int", [("name", 5)], "name", "must be a string"),
    (
        "edge-float",
        [("topology.graphs.G1.edges.0", [0, 1.5])],
        "topology.graphs.G1.edges.0.1",
        "must be an integer",
    ),
    ("section-none", [("time", None)], "time", "must be a table"),
    ("section-list", [("agents", [4])], "agents", "must be a table"),
    ("graphs-list", [("topology.graphs", ["G1"])], "topology.graphs", "must be a table"),
    ("delay-number", [("network.delay", 0.01)], "network.delay", "must be a table"),
    ("links-not-tables", [("network.links", [5])], "network.links.0", "must be a table"),
    ("x0-string", [("agents.x0", "random")], "agents.x0", "expected a list of numbers"),
    ("n-none", [("agents.n", None)], "agents.n", "must be an integer"),
    ("provenance-int", [("provenance", {"tool": 1})], "provenance.tool", "must be a string"),
    # non-finite numbers
    ("tf-nan", [("time.tf", math.nan)], "time.tf", "finite"),
    ("t0-minus-inf", [("time.t0", -math.inf)], "time.t0", "finite"),
    ("eta-inf", [("protocol.eta", math.inf)], "protocol.eta", "finite"),
    ("delay-inf", [("network.delay.value", math.inf)], "network.delay.value", "finite"),
    ("x0-nan", [("agents.x0", [0.0, math.nan, 0.0, 0.0])], "agents.x0.1", "finite"),
    ("max-age-nan", [("network.max_age", math.nan)], "network.max_age", "nan"),
    (
        "empty-interval-inf",
        [("topology.empty_intervals.0.1", math.inf)],
        "topology.empty_intervals.0.1",
        "finite",
    ),
    (
        "schedule-start-nan",
        SCHEDULE + [("topology.schedule.1.0", math.nan)],
        "topology.schedule.1.0",
        "finite",
    ),
    # ranges
    ("period-zero", [("sampling.period", 0.0)], "sampling.period", "must be > 0"),
    ("period-negative", [("sampling.period", -1e-3)], "sampling.period", "must be > 0"),
    ("period-below-ns", [("sampling.period", 1e-12)], "sampling.period", "1e-09"),
    (
        "loss-p-above-1",
        [("network.loss", {"model": "bernoulli", "p": 1.5})],
        "network.loss.p",
        "must be ≤ 1",
    ),
    (
        "loss-p-negative",
        [("network.loss", {"model": "bernoulli", "p": -0.1})],
        "network.loss.p",
        "must be ≥ 0",
    ),
    ("delay-negative", [("network.delay.value", -0.01)], "network.delay.value", "must be ≥ 0"),
    (
        "alpha-1",
        [("protocol", {"law": "finite-time", "k": 1.0, "alpha": 1.0})],
        "protocol.alpha",
        "must be < 1",
    ),
    (
        "alpha-0",
        [("protocol", {"law": "finite-time", "k": 1.0, "alpha": 0.0})],
        "protocol.alpha",
        "must be > 0",
    ),
    (
        "nu-1",
        [("protocol", {"law": "fixed-time", "a": 1.0, "b": 1.0, "mu": 0.5, "nu": 1.0})],
        "protocol.nu",
        "must be > 1",
    ),
    (
        "mu-1",
        [("protocol", {"law": "fixed-time", "a": 1.0, "b": 1.0, "mu": 1.0, "nu": 2.0})],
        "protocol.mu",
        "must be < 1",
    ),
    ("eta-zero", [("protocol.eta", 0.0)], "protocol.eta", "must be > 0"),
    ("n-zero", [("agents.n", 0)], "agents.n", "must be ≥ 1"),
    ("n-absurd", [("agents.n", 10**30)], "agents.n", "must be ≤"),
    # (10⁶ agents run in one machine's memory: benchmarks/bench_scale.py's S3)
    ("n-over-cap", [("agents.n", 10**6 + 1)], "agents.n", "must be ≤ 1000000"),
    ("seed-negative", [("seed", -1)], "seed", "must be ≥ 0"),
    ("every-zero", [("log.every", 0)], "log.every", "must be ≥ 1"),
    ("noise-negative", [("sensing.noise", -0.1)], "sensing.noise", "must be ≥ 0"),
    ("blowup-zero", [("log.blowup", 0.0)], "log.blowup", "must be > 0"),
    (
        "gain-cap-negative",
        [("protocol.guard.gain_cap", -1.0)],
        "protocol.guard.gain_cap",
        "must be > 0",
    ),
    ("max-age-zero", [("network.max_age", 0.0)], "network.max_age", "must be > 0"),
    ("tf-beyond-clock", [("time.tf", 1e300), ("time.end", DELETE)], "time.tf", "must be ≤"),
    (
        "erdos-renyi-p",
        [("topology.graphs.ring", {"generator": "erdos_renyi", "p": 2.0})],
        "topology.graphs.ring.p",
        "must be ≤ 1",
    ),
    (
        "geometric-radius",
        [("topology.graphs.ring", {"generator": "random_geometric", "radius": -1.0})],
        "topology.graphs.ring.radius",
        "must be ≥ 0",
    ),
    # each delay model's parameters
    (
        "uniform-delay-no-high",
        [("network.delay", {"model": "uniform", "low": 0.1})],
        "network.delay.high",
        "required",
    ),
    (
        "uniform-delay-low-negative",
        [("network.delay", {"model": "uniform", "low": -0.1, "high": 0.1})],
        "network.delay.low",
        "must be ≥ 0",
    ),
    (
        "uniform-delay-low-gt-high",
        [("network.delay", {"model": "uniform", "low": 0.2, "high": 0.1})],
        "network.delay.low",
        "must be ≤ high",
    ),
    (
        "exponential-mean-zero",
        [("network.delay", {"model": "exponential", "mean": 0.0})],
        "network.delay.mean",
        "must be > 0",
    ),
    (
        "exponential-offset-negative",
        [("network.delay", {"model": "exponential", "mean": 0.01, "offset": -1.0})],
        "network.delay.offset",
        "must be ≥ 0",
    ),
    (
        "lognormal-no-median",
        [("network.delay", {"model": "lognormal", "sigma": 0.5})],
        "network.delay.median",
        "required",
    ),
    (
        "lognormal-sigma-negative",
        [("network.delay", {"model": "lognormal", "median": 0.01, "sigma": -0.5})],
        "network.delay.sigma",
        "must be ≥ 0",
    ),
    (
        "constant-delay-string",
        [("network.delay.value", "fast")],
        "network.delay.value",
        "must be a number",
    ),
    (
        "unknown-delay-model",
        [("network.delay", {"model": "gamma", "shape": 2.0})],
        "network.delay.model",
        "unknown model 'gamma'",
    ),
    (
        "delay-without-model",
        [("network.delay", {"value": 0.01})],
        "network.delay.model",
        "required",
    ),
    # each loss model's parameters
    ("bernoulli-no-p", [("network.loss", {"model": "bernoulli"})], "network.loss.p", "required"),
    (
        "gilbert-no-p-gb",
        [("network.loss", {"model": "gilbert_elliott", "p_bg": 0.1})],
        "network.loss.p_gb",
        "required",
    ),
    (
        "gilbert-loss-bad",
        [("network.loss", {"model": "gilbert_elliott", "p_gb": 0.1, "p_bg": 0.1, "loss_bad": 1.5})],
        "network.loss.loss_bad",
        "must be ≤ 1",
    ),
    (
        "unknown-loss-model",
        [("network.loss", {"model": "burst"})],
        "network.loss.model",
        "unknown model 'burst'",
    ),
    ("link-loss-bad", [("network.links.0.loss.p", 2.0)], "network.links.0.loss.p", "must be ≤ 1"),
    # laws and their parameters
    ("unknown-law", [("protocol.law", "fwat2")], "protocol.law", "must be one of"),
    ("fwat-without-eta", [("protocol.eta", DELETE)], "protocol.eta", "required by law 'fwat'"),
    ("pt-linear-without-kappa", [("protocol.law", "pt-linear")], "protocol.kappa", "required"),
    (
        "fixed-time-without-nu",
        [("protocol", {"law": "fixed-time", "a": 1.0, "b": 1.0, "mu": 0.5})],
        "protocol.nu",
        "required",
    ),
    ("fwat-double-without-eta2", DOUBLE + [("protocol.eta2", DELETE)], "protocol.eta2", "required"),
    # topology: schedules and cycles
    (
        "cycle-unknown-graph",
        [("topology.cycle.order", ["G1", "G9"])],
        "topology.cycle.order.1",
        "unknown graph 'G9'",
    ),
    ("cycle-empty-order", [("topology.cycle.order", [])], "topology.cycle.order", "at least 1"),
    ("cycle-period-zero", [("topology.cycle.period", 0.0)], "topology.cycle.period", "must be > 0"),
    (
        "schedule-unknown-graph",
        SCHEDULE + [("topology.schedule.1.1", "G9")],
        "topology.schedule.1",
        "unknown graph 'G9'",
    ),
    (
        "schedule-and-cycle",
        SCHEDULE + [("topology.cycle", BASE["topology"]["cycle"])],
        "topology",
        "not both",
    ),
    ("neither-schedule-nor-cycle", [("topology.cycle", DELETE)], "topology", "required"),
    (
        "schedule-not-at-t0",
        SCHEDULE + [("topology.schedule.0.0", 0.5)],
        "topology.schedule.0",
        "t0",
    ),
    (
        "schedule-not-increasing",
        SCHEDULE + [("topology.schedule.2.0", 1.0)],
        "topology.schedule.2",
        "must be > 1",
    ),
    (
        "schedule-step-too-short",
        SCHEDULE + [("topology.schedule.1", [1.0])],
        "topology.schedule.1",
        "(2 items), got 1",
    ),
    (
        "schedule-step-too-long",
        SCHEDULE + [("topology.schedule.1", [1.0, "G2", "G3"])],
        "topology.schedule.1",
        "(2 items), got 3",
    ),
    (
        "schedule-step-not-list",
        SCHEDULE + [("topology.schedule.1", "G2")],
        "topology.schedule.1",
        "must be a list",
    ),
    (
        "schedule-start-string",
        SCHEDULE + [("topology.schedule.1", ["one", "G2"])],
        "topology.schedule.1.0",
        "must be a number",
    ),
    ("schedule-empty", SCHEDULE + [("topology.schedule", [])], "topology.schedule", "at least 1"),
    (
        "empty-interval-reversed",
        [("topology.empty_intervals.1", [2.0, 2.0])],
        "topology.empty_intervals.1",
        "must be < end",
    ),
    (
        "empty-interval-one-number",
        [("topology.empty_intervals.0", [1.0])],
        "topology.empty_intervals.0",
        "at least 2",
    ),
    # topology: graphs
    (
        "edge-unknown-agent",
        [("topology.graphs.G2.edges.0", [0, 4])],
        "topology.graphs.G2.edges.0",
        "0..3",
    ),
    (
        "edge-negative-agent",
        [("topology.graphs.G2.edges.0", [-1, 2])],
        "topology.graphs.G2.edges.0",
        "0..3",
    ),
    (
        "edge-self-loop",
        [("topology.graphs.G1.edges.2", [2, 2])],
        "topology.graphs.G1.edges.2",
        "self loop",
    ),
    (
        "edge-duplicate",
        [("topology.graphs.G1.edges.2", [1, 0])],
        "topology.graphs.G1.edges.2",
        "duplicate edge",
    ),
    (
        "edge-three-agents",
        [("topology.graphs.G1.edges.0", [0, 1, 2])],
        "topology.graphs.G1.edges.0",
        "at most 2",
    ),
    (
        "unknown-generator",
        [("topology.graphs.ring.generator", "hypercube")],
        "topology.graphs.ring.generator",
        "unknown generator 'hypercube'",
    ),
    (
        "graph-neither-edges-nor-generator",
        [("topology.graphs.G1", {"nodes": 4})],
        "topology.graphs.G1",
        "expected {edges",
    ),
    (
        "graph-seed-bool",
        [("topology.graphs.ring.seed", True)],
        "topology.graphs.ring.seed",
        "must be an integer",
    ),
    (
        "random-regular-d-too-big",
        [("topology.graphs.ring", {"generator": "random_regular", "d": 4})],
        "topology.graphs.ring.d",
        "no 4-regular graph",
    ),
    (
        "random-regular-odd",
        [
            ("agents.n", 5),
            ("agents.x0", [0.0, 1.0, 2.0, 3.0, 4.0]),
            ("topology.graphs.ring", {"generator": "random_regular", "d": 3}),
        ],
        "topology.graphs.ring.d",
        "no 3-regular graph on n = 5",
    ),
    (
        "random-regular-no-d",
        [("topology.graphs.ring", {"generator": "random_regular"})],
        "topology.graphs.ring.d",
        "required",
    ),
    ("no-graphs", [("topology.graphs", {})], "topology.graphs", "at least 1"),
    # agents
    ("x0-wrong-length", [("agents.x0", [0.0, 1.0])], "agents.x0", "n = 4"),
    ("x0-missing", [("agents.x0", DELETE)], "agents.x0", "required"),
    (
        "x0-uniform-reversed",
        [("agents.x0", {"uniform": [1.0, 0.0]})],
        "agents.x0.uniform",
        "must be ≤ high",
    ),
    (
        "x0-uniform-one-number",
        [("agents.x0", {"uniform": [1.0]})],
        "agents.x0.uniform",
        "at least 2",
    ),
    ("x0-normal-negative-std", [("agents.x0", {"normal": [0.0, -1.0]})], "agents.x0.normal", "std"),
    ("v0-for-single", [("agents.v0", [0.0] * 4)], "agents.v0", "not used"),
    ("unknown-dynamics", [("agents.dynamics", "triple")], "agents.dynamics", "must be one of"),
    (
        "unicycle-without-position0",
        UNICYCLE + [("agents.position0", DELETE)],
        "agents.position0",
        "required",
    ),
    (
        "unicycle-heading0-short",
        UNICYCLE + [("agents.heading0", [0.0])],
        "agents.heading0",
        "n = 4",
    ),
    (
        "unicycle-offsets-numbers",
        UNICYCLE + [("agents.offsets", [0.0, 1.0, 2.0, 3.0])],
        "agents.offsets.0",
        "[x, y] pair",
    ),
    (
        "unicycle-position0-not-pairs",
        UNICYCLE + [("agents.position0", [[0.0, 0.0]] * 3 + [[1.0]])],
        "agents.position0.3",
        "at least 2",
    ),
    (
        "offsets-garbage",
        DOUBLE + [("agents.offsets", [0.0, "a", 0.0, 0.0])],
        "agents.offsets.1",
        "number or an [x, y] pair",
    ),
    # sampling
    ("offsets-wrong-length", [("sampling.offsets", [0.0, 0.0])], "sampling.offsets", "n = 4"),
    (
        "offsets-at-period",
        [("sampling.offsets", [0.0, 0.0, 1e-3, 0.0])],
        "sampling.offsets.2",
        "[0, period",
    ),
    (
        "offsets-negative",
        [("sampling.offsets", [0.0, 0.0, -1e-4, 0.0])],
        "sampling.offsets.2",
        "must be ≥ 0",
    ),
    (
        "offsets-unknown-word",
        [("sampling.offsets", "staggered")],
        "sampling.offsets",
        "must be one of 'zero' or 'random'",
    ),
    ("offsets-number", [("sampling.offsets", 0.5)], "sampling.offsets", "'zero', 'random'"),
    ("jitter-half-period", [("sampling.jitter", 5e-4)], "sampling.jitter", "period / 2"),
    # time
    ("tf-equals-t0", [("time.tf", 0.0)], "time.tf", "must be > t0"),
    ("tf-before-t0", [("time.t0", 5.0), ("time.end", 6.0)], "time.tf", "must be > t0"),
    ("end-before-t0", [("time.end", -1.0)], "time.end", "must be ≥ t0"),
    ("period-beyond-end", [("sampling.period", 5.0)], "sampling.period", "end − t0"),
    ("tf-missing", [("time.tf", DELETE)], "time.tf", "required"),
    # network links
    ("link-unknown-dst", [("network.links.0.dst", 4)], "network.links.0.dst", "0..3"),
    ("link-unknown-src", [("network.links.0.src", 9)], "network.links.0.src", "0..3"),
    ("link-negative-src", [("network.links.0.src", -1)], "network.links.0.src", "must be ≥ 0"),
    ("link-src-is-dst", [("network.links.0.dst", 0)], "network.links.0", "src and dst"),
    ("link-missing-dst", [("network.links.0.dst", DELETE)], "network.links.0.dst", "required"),
    (
        "link-uniform-delay-reversed",
        [("network.links.0.delay", {"model": "uniform", "low": 0.3, "high": 0.1})],
        "network.links.0.delay.low",
        "must be ≤ high",
    ),
    ("link-duplicate", [("network.links.1", {"src": 0, "dst": 1})], "network.links.1", "duplicate"),
    (
        "on-link-removed",
        [("network.on_link_removed", "keep")],
        "network.on_link_removed",
        "must be one of",
    ),
    # dynamics and laws
    ("t1-after-tf", DOUBLE + [("protocol.t1", 5.0)], "protocol.t1", "t0 < t1 < tf"),
    ("t1-at-t0", DOUBLE + [("protocol.t1", 0.0)], "protocol.t1", "t0 < t1 < tf"),
    (
        "double-with-fwat",
        DOUBLE + [("protocol", {"law": "fwat", "eta": 3.0})],
        "protocol.law",
        "fwat-double",
    ),
    (
        "single-with-fwat-double",
        [("protocol", {"law": "fwat-double", "eta": 2.0, "eta2": 2.0, "t1": 3.0})],
        "protocol.law",
        "needs dynamics",
    ),
    ("unicycle-with-x0", UNICYCLE + [("agents.x0", [0.0] * 4)], "agents.x0", "not used"),
    ("sensing-mode", [("sensing.mode", "radio")], "sensing.mode", "must be one of"),
    # outages (loss bursts with p = 1)
    ("outage-reversed", [("network.outages", [[1.0, 0.5]])], "network.outages.0", "must be <"),
    ("outage-empty", [("network.outages", [[1.0, 1.0]])], "network.outages.0", "must be <"),
    ("outage-one-bound", [("network.outages", [[1.0]])], "network.outages.0", "at least 2"),
    ("outage-nan", [("network.outages", [[0.0, math.nan]])], "network.outages.0.1", "finite"),
    ("outage-not-list", [("network.outages", 1.0)], "network.outages", "list"),
    (
        "link-outage-reversed",
        [("network.links", [{"src": 0, "dst": 1, "outages": [[0.2, 0.1]]}])],
        "network.links.0.outages.0",
        "must be <",
    ),
    (
        "link-outage-string",
        [("network.links", [{"src": 0, "dst": 1, "outages": [["a", 0.1]]}])],
        "network.links.0.outages.0.0",
        "number",
    ),
]


def test_table_is_large_and_distinct():
    ids = [case[0] for case in BAD]
    assert len(ids) == len(set(ids))
    assert len(BAD) >= 30
    mutated = [repr(mutate(BASE, changes)) for _, changes, _, _ in BAD]
    assert len(set(mutated)) == len(mutated)


@pytest.mark.parametrize(
    ("changes", "path", "fragment"), [c[1:] for c in BAD], ids=[c[0] for c in BAD]
)
def test_bad_scenario_reports_its_path(changes, path, fragment):
    data = mutate(BASE, changes)
    errors = errors_of(data)
    paths = [p for p, _ in errors]
    assert path in paths, errors
    messages = [m for p, m in errors if p == path]
    assert any(fragment in m for m in messages), errors
    assert_clean_paths(data, errors)


def test_base_and_variants_are_valid_without_warnings():
    for changes in ([], SCHEDULE, DOUBLE, UNICYCLE):
        with warnings.catch_warnings():
            warnings.simplefilter("error", ScenarioWarning)
            sc = load_scenario(mutate(BASE, changes))
        assert isinstance(sc, Scenario)


def test_loaded_fields():
    sc = load_scenario(BASE)
    assert sc.time.t0 == 0.0 and sc.time.tf == 4.0 and sc.time.end_time == 4.5
    assert sc.agents.n == 4 and sc.agents.dynamics == "single"
    assert sc.protocol.law == "fwat" and sc.protocol.eta == 3.0
    assert sc.protocol.guard.gain_cap is None
    assert sc.sampling.period == 1e-3 and sc.sampling.offsets == "zero"
    assert sc.topology.cycle is not None and sc.topology.cycle.order == ("G1", "G2", "G3")
    assert sc.network.delay.model == "constant" and sc.network.max_age == math.inf
    assert sc.network.links[0].loss.p == 0.5
    # defaults of absent sections
    minimal = mutate(
        BASE, [("sensing", DELETE), ("network", DELETE), ("log", DELETE), ("time.end", DELETE)]
    )
    sc = load_scenario(minimal)
    assert sc.time.end_time == 4.0
    assert sc.network.loss.model == "none" and sc.network.on_link_removed == "drop"
    assert sc.log.every == 1 and sc.sensing.mode == "local"
    # TOML integers are accepted where numbers are expected
    assert load_scenario(mutate(BASE, [("time.tf", 4), ("time.end", 5)])).time.tf == 4.0
    # max_age = inf is allowed (nan is not: see the table)
    assert load_scenario(mutate(BASE, [("network.max_age", 0.5)])).network.max_age == 0.5


def test_a_law_s_parameters_are_its_protocol_keys():
    """Each shipped law loads with exactly its ``Params`` fields in ``[protocol]`` and gives
    them back; the keys of the other laws are accepted beside them (a study sweeping
    ``protocol.law`` keeps all), and a key no law declares is refused."""
    values = {"eta": 3.0, "eta2": 2.0, "t1": 3.0, "kappa": 2.0, "k": 1.0, "alpha": 0.5}
    values |= {"a": 1.0, "b": 1.0, "mu": 0.5, "nu": 2.0}
    for name, cls in LAWS.items():
        own = {k: values[k] for k in cls.parameters}
        base = mutate(BASE, DOUBLE) if cls.order == 2 else BASE
        sc = load_scenario(mutate(base, [("protocol", {"law": name, **own})]), warn=False)
        assert sc.protocol.law_params() == own, name
    every = {"law": "fwat", **values}
    assert load_scenario(mutate(BASE, [("protocol", every)]), warn=False).protocol.eta == 3.0
    with pytest.raises(ScenarioError) as info:
        load_scenario(mutate(BASE, [("protocol.etta", 3.0)]), warn=False)
    assert info.value.errors == [("protocol.etta", "unknown key; did you mean 'eta'?")]


# --------------------------------------------------------------------------------------
# all problems at once


def test_several_structural_problems_reported_together():
    data = mutate(
        BASE,
        [
            ("seed", True),
            ("agents.n", 4.5),
            ("network.delay.value", -1.0),
            ("network.loss", {"model": "bernoulli", "p": 2.0}),
            ("topology.graphs.G1.weight", 1),
            ("bogus", 1),
            ("time.tf", math.nan),
        ],
    )
    paths = {p for p, _ in errors_of(data)}
    assert {
        "seed",
        "agents.n",
        "network.delay.value",
        "network.loss.p",
        "topology.graphs.G1.weight",
        "bogus",
        "time.tf",
    } <= paths


def test_several_semantic_problems_reported_together():
    data = mutate(
        BASE,
        [
            ("topology.cycle.order", ["G1", "nope"]),
            ("topology.graphs.G1.edges.2", [2, 2]),
            ("sampling.jitter", 6e-4),
            ("network.links.0.dst", 0),
            ("agents.x0", [0.0, 1.0, 2.0]),
            ("topology.empty_intervals.0", [1.5, 1.0]),
            ("time.tf", 0.0),
        ],
    )
    paths = {p for p, _ in errors_of(data)}
    assert {
        "topology.cycle.order.1",
        "topology.graphs.G1.edges.2",
        "sampling.jitter",
        "network.links.0",
        "agents.x0",
        "topology.empty_intervals.0",
        "time.tf",
    } <= paths


def test_error_text_is_one_line_per_problem():
    err = errors_of(
        mutate(BASE, [("network.loss", {"model": "bernoulli", "p": 2.0}), ("seed", True)])
    )
    text = str(ScenarioError(err))
    assert "network.loss.p: must be ≤ 1" in text.splitlines()
    assert "seed: must be an integer" in text.splitlines()


# --------------------------------------------------------------------------------------
# garbage never crashes


@pytest.mark.parametrize(
    "data",
    [
        [1, 2],
        None,
        5,
        b"bytes",
        {},
        {1: 2},
        {"time": None, "agents": None, "protocol": None, "sampling": None, "topology": None},
        {"time": [], "agents": "x", "protocol": 3, "sampling": {}, "topology": {"graphs": 1}},
        mutate(BASE, [("topology.graphs.G1.edges", [[None, None]])]),
        mutate(BASE, [("topology.graphs.G1.edges", [None])]),
        mutate(BASE, [("topology.graphs.G1", None)]),
        mutate(BASE, [("topology.graphs", {"G1": {"edges": {"a": 1}}})]),
        mutate(BASE, [("network.delay.model", [1])]),
        mutate(BASE, [("network.delay.model", None)]),
        mutate(BASE, [("network.links", {"src": 0})]),
        mutate(BASE, [("agents.x0", {"uniform": None})]),
        mutate(BASE, [("agents.x0", {"uniform": [[0.0], [1.0]]})]),
        mutate(BASE, [("sampling.offsets", None), ("sampling.jitter", None)]),
        mutate(BASE, [("protocol.guard", [1])]),
        mutate(BASE, [("topology.empty_intervals", [[None, "a"], 3])]),
        mutate(BASE, [("topology.cycle", "G1")]),
        mutate(BASE, [("topology.cycle", DELETE), ("topology.schedule", [[None, None], {}])]),
        mutate(BASE, [("log", {"every": 1e400})]),
        mutate(BASE, [("time.tf", 10**400)]),
        mutate(BASE, [("provenance", [1])]),
    ],
)
def test_garbage_is_a_scenario_error(data):
    errors = errors_of(data)
    if isinstance(data, dict):
        assert_clean_paths(data, errors)


def test_garbage_source_names_the_problem():
    assert errors_of([1, 2])[0] == ("", "a scenario must be a TOML file or a table, got list")


_json = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-10, 10)
    | st.floats(allow_nan=True)
    | st.text(max_size=4),
    lambda inner: (
        st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=4), inner, max_size=3)
    ),
    max_leaves=6,
)
_PATHS = [
    "seed",
    "time",
    "time.tf",
    "agents",
    "agents.x0",
    "agents.n",
    "agents.offsets",
    "protocol",
    "protocol.law",
    "protocol.guard",
    "sampling.offsets",
    "sampling.period",
    "topology.graphs",
    "topology.graphs.G1",
    "topology.graphs.G1.edges",
    "topology.cycle",
    "topology.cycle.order",
    "topology.empty_intervals",
    "network.delay",
    "network.delay.model",
    "network.loss",
    "network.links",
    "network.links.0",
    "network.max_age",
    "log",
    "provenance",
]


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(_PATHS), _json)
# a period so short that the tables outgrow memory: the size messages stay one short line too
@example("sampling.period", 2.384185791015625e-07)
@example("sampling.period", 1e-300)
def test_fuzzed_values_never_crash(path, value):
    data = mutate(BASE, [(path, value)])
    try:
        load_scenario(data, warn=False)
    except ScenarioError as exc:
        assert exc.errors
        assert_clean_paths(data, exc.errors)


# --------------------------------------------------------------------------------------
# overrides


def test_override_list_index():
    sc = load_scenario(BASE, overrides={"topology.empty_intervals.0": [0.5, 0.75]})
    assert sc.topology.empty_intervals[0] == (0.5, 0.75)
    assert sc.topology.empty_intervals[1] == (2.0, 2.25)
    sc = load_scenario(BASE, overrides={"topology.graphs.G1.edges.0.1": 2})
    assert sc.topology.graphs["G1"].edges[0] == (0, 2)


def test_override_creates_missing_table():
    assert "guard" not in BASE["protocol"]
    sc = load_scenario(BASE, overrides={"protocol.guard.gain_cap": 1e4})
    assert sc.protocol.guard.gain_cap == 1e4
    assert "guard" not in BASE["protocol"]  # the input is not modified


def test_override_out_of_range_index_names_the_path():
    with pytest.raises(ScenarioError) as info:
        load_scenario(BASE, overrides={"topology.empty_intervals.5": [0.5, 0.75]})
    assert info.value.errors[0][0] == "topology.empty_intervals.5"
    with pytest.raises(ScenarioError) as info:
        apply_overrides(BASE, {"topology.cycle.order.x": "G1"})
    assert info.value.errors[0][0] == "topology.cycle.order.x"
    with pytest.raises(ScenarioError) as info:
        apply_overrides(BASE, {"seed.value": 1, "time.tf.x": 2})
    assert [p for p, _ in info.value.errors] == ["seed.value", "time.tf.x"]


def test_override_bad_value_is_validated():
    errors = errors_of(BASE, overrides={"network.delay.value": -1.0, "protocol.law": "nope"})
    paths = {p for p, _ in errors}
    assert {"network.delay.value", "protocol.law"} <= paths


def test_apply_overrides_does_not_touch_input():
    before = copy.deepcopy(BASE)
    out = apply_overrides(BASE, {"network.delay.value": 0.01, "topology.empty_intervals.1.0": 2.1})
    assert BASE == before
    assert out["network"]["delay"]["value"] == 0.01
    assert out["topology"]["empty_intervals"][1] == [2.1, 2.25]


@pytest.mark.parametrize(
    ("text", "path", "value"),
    [
        ("protocol.law=pal", "protocol.law", "pal"),
        ("seed=3", "seed", 3),
        ("network.delay.value=0.01", "network.delay.value", 0.01),
        ("time.tf = 4", "time.tf", 4),
        ("network.max_age=inf", "network.max_age", math.inf),
        ("log.messages=false", "log.messages", False),
        ("topology.empty_intervals.0=[1.0, 2.0]", "topology.empty_intervals.0", [1.0, 2.0]),
        ('name="a b"', "name", "a b"),
        (
            "network.loss={model='bernoulli', p=0.1}",
            "network.loss",
            {"model": "bernoulli", "p": 0.1},
        ),
    ],
)
def test_parse_override(text, path, value):
    got_path, got = parse_override(text)
    assert got_path == path
    assert got == value and type(got) is type(value)


def test_parse_override_needs_path_and_value():
    for text in ("nonsense", "=3"):
        with pytest.raises(ScenarioError):
            parse_override(text)


def test_parsed_overrides_load():
    overrides = dict(
        parse_override(t) for t in ("protocol.law=pal", "seed=11", "network.delay.value=0.002")
    )
    sc = load_scenario(BASE, overrides=overrides, warn=False)
    assert sc.protocol.law == "pal" and sc.seed == 11 and sc.network.delay.value == 0.002


# --------------------------------------------------------------------------------------
# files

EXAMPLE1_TOML = """
name = "example-1"
seed = 7

[time]
t0 = 0.0
tf = 4.0
end = 4.5

[agents]
n = 4
dynamics = "single"
x0 = { uniform = [0.0, 1.0] }

[protocol]
law = "fwat"
eta = 3.0

[sampling]
period = 1e-3

[topology.graphs]
G1 = { edges = [[0, 1], [0, 3], [2, 1]] }
G2 = { edges = [[0, 3], [2, 1], [2, 3]] }
G3 = { edges = [[1, 0], [0, 3], [3, 2]] }

[topology]
cycle = { period = 0.5, order = ["G1", "G2", "G3"] }
empty_intervals = [[1.0, 1.5]]

[network]
delay = { model = "constant", value = 0.0 }
max_age = inf

[[network.links]]
src = 0
dst = 1
loss = { model = "bernoulli", p = 0.5 }
"""


def test_load_from_toml_file(tmp_path):
    path = tmp_path / "example1.toml"
    path.write_text(EXAMPLE1_TOML, encoding="utf-8")
    with warnings.catch_warnings():
        warnings.simplefilter("error", ScenarioWarning)
        sc = load_scenario(path)
    assert sc == load_scenario(tomllib.loads(EXAMPLE1_TOML))
    assert load_scenario(str(path), overrides={"seed": 3}).seed == 3
    assert sc.name == "example-1" and sc.network.links[0].loss.p == 0.5


def test_toml_syntax_error(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text("[time\ntf = 4.0\n", encoding="utf-8")
    errors = errors_of(path)
    assert errors[0][0] == str(path)
    assert "TOML" in errors[0][1]


def test_missing_file_and_directory(tmp_path):
    missing = tmp_path / "nope.toml"
    assert errors_of(missing) == [(str(missing), "no such file")]
    assert errors_of(str(missing)) == [(str(missing), "no such file")]
    assert errors_of(tmp_path)[0][0] == str(tmp_path)


def test_not_utf8_file(tmp_path):
    path = tmp_path / "latin1.toml"
    path.write_bytes(b'name = "\xe9"\n')
    assert errors_of(path)[0][0] == str(path)


def test_toml_file_with_errors_reports_paths(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(
        EXAMPLE1_TOML.replace("p = 0.5", "p = 1.5").replace("n = 4", "n = 4.5"), encoding="utf-8"
    )
    paths = {p for p, _ in errors_of(path)}
    assert {"network.links.0.loss.p", "agents.n"} <= paths


# --------------------------------------------------------------------------------------
# warnings


def test_disconnected_graph_in_schedule_warns():
    data = mutate(
        BASE,
        SCHEDULE
        + [
            ("topology.graphs.split", {"edges": [[0, 1], [2, 3]]}),
            ("topology.schedule.2.1", "split"),
        ],
    )
    with pytest.warns(ScenarioWarning, match="split.*disconnected"):
        load_scenario(data)


def test_disconnected_graph_outside_schedule_does_not_warn():
    data = mutate(BASE, [("topology.graphs.split", {"edges": [[0, 1], [2, 3]]})])
    with warnings.catch_warnings():
        warnings.simplefilter("error", ScenarioWarning)
        load_scenario(data)


def test_eta_below_bound_warns():
    # λ̄2 = 2 − √2 for the paths of Example 1: the bound is 1/λ̄2² ≈ 2.914
    with pytest.warns(ScenarioWarning, match="protocol.eta.*2.914"):
        load_scenario(mutate(BASE, [("protocol.eta", 2.0)]))


def test_warn_false_is_silent():
    data = mutate(BASE, [("protocol.eta", 2.0)])
    with warnings.catch_warnings():
        warnings.simplefilter("error", ScenarioWarning)
        load_scenario(data, warn=False)


# --------------------------------------------------------------------------------------
# round trips and inputs from Python


@pytest.mark.parametrize(
    "changes",
    [[], SCHEDULE, DOUBLE, UNICYCLE, [("sampling.offsets", [0.0, 1e-4, 2e-4, 3e-4])]],
    ids=["base", "schedule", "double", "unicycle", "offsets"],
)
def test_to_dict_round_trip(changes):
    sc = load_scenario(mutate(BASE, changes))
    d = sc.to_dict()
    assert load_scenario(d) == sc
    # and through TOML, as `fwat-des run` writes scenario.toml
    assert load_scenario(tomllib.loads(tomli_w.dumps(d))) == sc


def test_numpy_and_tuple_inputs_are_plain_values():
    data = mutate(
        BASE,
        SCHEDULE
        + [
            ("seed", np.int64(3)),
            ("agents.x0", np.array([0.0, 0.25, 0.5, 1.0])),
            ("topology.schedule", [(0.0, "G1"), (np.float64(1.0), "G2")]),
        ],
    )
    sc = load_scenario(data)
    assert sc.seed == 3 and type(sc.seed) is int
    assert sc.agents.x0 == (0.0, 0.25, 0.5, 1.0)
    assert load_scenario(BASE, overrides={"seed": np.int64(5)}).seed == 5


def test_loaded_scenario_can_be_loaded_again_with_overrides():
    sc = load_scenario(BASE)
    again = load_scenario(sc, overrides={"seed": 8})
    assert again.seed == 8 and again.topology == sc.topology


def test_odd_python_objects_are_rejected_not_crashed():
    import threading

    data = mutate(BASE, [])
    data["seed"], data["time"]["tf"] = threading.Lock(), object()  # cannot even be deep-copied
    errors = errors_of(data)
    assert {"seed", "time.tf"} <= {p for p, _ in errors}
    errors = errors_of(data, overrides={"name": threading.Lock()})
    assert {"seed", "time.tf", "name"} <= {p for p, _ in errors}


def test_scenario_is_frozen():
    sc = load_scenario(BASE)
    with pytest.raises(Exception):  # noqa: B017 - pydantic's frozen-instance error
        sc.seed = 1


def test_keys_with_dots_are_quoted_in_paths():
    data = mutate(BASE, [])
    data["topology"]["graphs"]["a.b"] = {"edges": [[1, 1]]}
    data["time"]["[key]"] = 1
    assert errors_of(data) == [("time.[key]", "unknown key")]
    del data["time"]["[key]"]
    assert errors_of(data) == [('topology.graphs."a.b".edges.0', "self loop [1, 1]")]
    assert split_path('topology.graphs."a.b".edges.0') == [
        "topology",
        "graphs",
        "a.b",
        "edges",
        "0",
    ]


@pytest.mark.parametrize(
    ("changes", "path", "message"),
    [
        ([("sampling.perod", 1e-3)], "sampling.perod", "unknown key; did you mean 'period'?"),
        ([("agents.dynamic", "single")], "agents.dynamic", "unknown key; did you mean 'dynamics'?"),
        (
            [("network.delay", {"model": "uniform", "low": 0.0, "high": 1.0, "hihg": 2.0})],
            "network.delay.hihg",
            "unknown key; did you mean 'high'?",
        ),
        (
            [("protocol.guard.gain_capp", 1.0)],
            "protocol.guard.gain_capp",
            "did you mean 'gain_cap'",
        ),
        ([("zzz", 1)], "zzz", "unknown key"),
    ],
)
def test_an_unknown_key_names_the_closest_known_one(changes, path, message):
    with pytest.raises(ScenarioError) as info:
        load_scenario(mutate(BASE, changes), warn=False)
    assert any(p == path and message in m for p, m in info.value.errors), info.value.errors
    if message == "unknown key":
        assert (path, "unknown key") in info.value.errors  # nothing close: no suggestion
