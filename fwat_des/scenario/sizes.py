"""Memory a scenario will take, estimated before any of it is spent.

Four things grow with a scenario's keys until they exhaust the machine: its graphs (edges
held by the topology and by the engine's links), its agents (their processes and states), its
states table (agents × log rows) and its messages table (one row per message sent).
:func:`memory_errors` estimates each from the scenario alone — no graph is drawn — and
refuses, as ``(path, message)``, a scenario whose total would not fit in
:data:`MEMORY_SHARE` of this machine's memory, naming the key to change.

The bytes per edge, per agent and per message row were measured (peak resident memory of a
run, less that of the same run with a handful of edges or agents, or no message log; see the
constants).
"""

from __future__ import annotations

import math
import os
from typing import Any

from ..model.clock import to_ns
from .schema import EdgesGraph, Scenario

#: a run may take at most this share of the machine's memory (graphs, agents, states and
#: messages)
MEMORY_SHARE = 0.5

#: bytes an undirected edge costs while a run holds it, by engine, with an ideal network:
#: the topology's edge set and neighbour lists, the engine's per-link state (peak resident
#: memory of a run on a complete graph of 1000 agents, less that of a run on a path: vector
#: 775, scalar 814; less that of a run without edges: agents 5870; rounded up)
EDGE_BYTES = {"vector": 900, "scalar": 900, "agents": 6500}
#: and per random link model (a delay that draws, a loss that draws): each directed link
#: keeps its own generator and buffer (measured: vector 1620, agents 2200 a model)
EDGE_BYTES_PER_RANDOM_MODEL = {"vector": 1700, "scalar": 1700, "agents": 2300}
#: the cohort engines' per model from :data:`~fwat_des.model.streams.PCG_ROWS_FROM` directed
#: links on, for the models whose draws are uniform (uniform delay, Bernoulli and
#: Gilbert–Elliott loss): the links' streams are stepped together, four words of state and a
#: few buffered draws a link (measured on a complete graph of 1000 agents, delay U[0, 2 ms]
#: and Bernoulli loss against an ideal network: vector 309, scalar 243 a model, messages in
#: flight included)
EDGE_BYTES_PER_STEPPED_MODEL = {"vector": 400, "scalar": 400}
#: bytes an agent costs besides its edges: its SimPy process, its states in the engine, a
#: share of an instant's message block (measured on paths of 50 000 agents against 1000, delay
#: U[0, 2 ms] and Bernoulli loss, less their edges: vector 1460, agents about 2000)
AGENT_BYTES = {"vector": 2000, "scalar": 2000, "agents": 2500}
#: bytes a message costs at the peak of a run that logs it and writes its table: the log row
#: and the table built from it, with the conversion's temporaries (measured on 5e6 messages:
#: vector 69, agents 110). The cohort engines' 33-byte columns grow by doubling past 2²⁵
#: rows (3 × 33 bytes a row while one is copied), hence the margin
MESSAGE_BYTES = {"vector": 130, "scalar": 130, "agents": 140}


def memory_bytes() -> int:
    """This machine's physical memory in bytes."""
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):  # pragma: no cover - not POSIX
        return 16 * 2**30


def _gib(b: float) -> str:
    """``b`` bytes in GiB, three significant figures at most (a message stays one line)."""
    gib = b / 2**30
    return f"{gib:.1f} GiB" if gib < 100 else f"{gib:.3g} GiB"


# ---------------------------------------------------------------------------------------------
# graphs


def geometric_pair_probability(r: float) -> float:
    """P(|X − Y| ≤ r) for X, Y uniform in the unit square: the share of pairs joined by a
    random geometric graph of radius r (networkx's, Euclidean, in [0, 1]²).

    For r ≤ 1, πr² − 8r³/3 + r⁴/2; for 1 ≤ r ≤ √2, 1/3 − 2r² − r⁴/2 + 4(2r² + 1)√(r² − 1)/3
    + 2r²(arcsin(1/r) − arccos(1/r)) (the distance distribution between two uniform points).
    """
    if r <= 0:
        return 0.0
    if r <= 1:
        return math.pi * r**2 - 8 * r**3 / 3 + r**4 / 2
    if r >= math.sqrt(2):
        return 1.0
    s = math.sqrt(r * r - 1)
    a = math.asin(1 / r) - math.acos(1 / r)
    return 1 / 3 - 2 * r**2 - r**4 / 2 + 4 * (2 * r**2 + 1) * s / 3 + 2 * r**2 * a


def expected_edges(spec: Any, n: int) -> float:
    """The number of edges a graph spec gives on n agents (its mean for a random one)."""
    if isinstance(spec, EdgesGraph):
        return float(len(spec.edges))
    pairs = n * (n - 1) / 2
    gen = spec.generator
    if gen == "cycle":
        return float(n if n > 2 else max(n - 1, 0))
    if gen in ("path", "star"):
        return float(max(n - 1, 0))
    if gen == "complete":
        return pairs
    if gen == "random_regular":
        return n * spec.d / 2
    if gen == "erdos_renyi":
        return spec.p * pairs
    if gen == "random_geometric":
        return geometric_pair_probability(spec.radius) * pairs
    raise ValueError(gen)  # pragma: no cover - the schema admits no other


#: for each generator, the keys that make its graph smaller
_SMALLER = {
    "complete": "fewer agents (agents.n) or a sparser generator",
    "random_regular": "a smaller d",
    "erdos_renyi": "a smaller p",
    "random_geometric": "a smaller radius",
}


def _engine(sc: Scenario) -> str:
    """The engine ``run`` takes by default (its structures set the bytes per edge)."""
    from ..model.engines import choose_engine
    from ..model.laws import make_law

    return choose_engine(sc, make_law(sc.protocol, sc.time.tf), "auto")


def _random_models(sc: Scenario) -> list[bool]:
    """Of (delay, loss), those that draw from a per-link stream on some link: for each,
    whether all its drawing models draw uniforms (a bank that can step its streams)."""
    from ..model.links import DELAYS, LOSSES, BernoulliLoss, GilbertElliottLoss, UniformDelay

    net = sc.network
    delays = [net.delay] + [lk.delay for lk in net.links if lk.delay is not None]
    losses = [net.loss] + [lk.loss for lk in net.links if lk.loss is not None]
    models = [DELAYS[d.model] for d in delays], [LOSSES[lo.model] for lo in losses]
    uniform = (UniformDelay, BernoulliLoss, GilbertElliottLoss)
    drawing = [[m for m in kind if getattr(m, "uses_rng", True)] for kind in models]
    return [all(m in uniform for m in kind) for kind in drawing if kind]


def edge_bytes(sc: Scenario, links: float = 0, engine: str | None = None) -> int:
    """Bytes one undirected edge costs in a run of ``sc`` over ``links`` directed links in
    all (see :data:`EDGE_BYTES`, :data:`EDGE_BYTES_PER_STEPPED_MODEL`) on ``engine`` (by
    default the one ``run`` takes)."""
    from ..model.streams import PCG_ROWS_FROM

    engine = engine or _engine(sc)
    stepped = EDGE_BYTES_PER_STEPPED_MODEL.get(engine) if links >= PCG_ROWS_FROM else None
    per_model = [
        stepped if stepped is not None and uniform else EDGE_BYTES_PER_RANDOM_MODEL[engine]
        for uniform in _random_models(sc)
    ]
    return EDGE_BYTES[engine] + sum(per_model)


# ---------------------------------------------------------------------------------------------
# messages


def _graph_time(sc: Scenario) -> dict[str, tuple[float, int]]:
    """Per scheduled graph over [t0, end]: (seconds in force, how many times it starts)."""
    t0, end = sc.time.t0, sc.time.end_time
    topo = sc.topology
    out: dict[str, tuple[float, int]] = {}

    def add(name: str, seconds: float, starts: int) -> None:
        s, k = out.get(name, (0.0, 0))
        out[name] = (s + max(seconds, 0.0), k + starts)

    if topo.schedule is not None:
        steps = [(t, name) for t, name in topo.schedule if t <= end]
        for k, (start, name) in enumerate(steps):
            stop = steps[k + 1][0] if k + 1 < len(steps) else end
            add(name, stop - start, 1)
    elif topo.cycle is not None:
        period, order = topo.cycle.period, topo.cycle.order
        switches = (to_ns(end) - to_ns(t0)) // to_ns(period) + 1
        last = (end - t0) - (switches - 1) * period  # the last step's length (≤ period)
        for j, name in enumerate(order):
            count = switches // len(order) + (1 if j < switches % len(order) else 0)
            short = period - last if j == (switches - 1) % len(order) else 0.0
            add(name, count * period - short, count)
    return out


def expected_messages(sc: Scenario) -> float:
    """Messages a run sends: at each of its agents' samples, one to each neighbour (an upper
    bound: empty intervals and outages are not subtracted). 0 if nothing is sent."""
    from ..model.laws import LAWS

    if not (LAWS[sc.protocol.law].sends or sc.sensing.mode == "messages"):
        return 0.0
    h = sc.sampling.period
    total = 0.0
    for name, (seconds, starts) in _graph_time(sc).items():
        spec = sc.topology.graphs.get(name)
        if spec is not None:
            total += 2 * expected_edges(spec, sc.agents.n) * (seconds / h + starts)
    return total


# ---------------------------------------------------------------------------------------------
# the budget


def memory_errors(sc: Scenario) -> list[tuple[str, str]]:
    """Refuse a scenario whose graphs, states table and messages table would not fit.

    Runs on a scenario without other errors. The graphs come first (they are needed); the
    states table (``log.every``) and the messages table (``log.messages``) share what they
    leave.
    """
    from ..model.errors import path_key

    limit = MEMORY_SHARE * memory_bytes()
    n = sc.agents.n
    engine = _engine(sc)
    counts = {name: expected_edges(spec, n) for name, spec in sc.topology.graphs.items()}
    per_edge = edge_bytes(sc, 2 * sum(counts.values()), engine)
    errors: list[tuple[str, str]] = []
    graphs = 0.0
    for name, spec in sc.topology.graphs.items():
        edges = counts[name]
        need = edges * per_edge
        graphs += need
        if need > limit:
            if isinstance(spec, EdgesGraph):
                advice = "list fewer edges"
            else:
                advice = f"use {_SMALLER[spec.generator]}"
            errors.append(
                (
                    f"topology.graphs.{path_key(name)}",
                    f"would have {edges:.3g} edges ({_gib(need)} at {per_edge} bytes an edge), "
                    f"more than this machine can keep ({_gib(limit)}); {advice}",
                )
            )
    if errors:
        return errors
    if graphs > limit:
        return [
            (
                "topology.graphs",
                f"the graphs together would take {_gib(graphs)} ({per_edge} bytes an edge), "
                f"more than this machine can keep ({_gib(limit)}); use fewer or sparser graphs",
            )
        ]
    agents = n * AGENT_BYTES[engine]
    if graphs + agents > limit:
        return [
            (
                "agents.n",
                f"{n} agents would take {_gib(agents)} ({AGENT_BYTES[engine]} bytes an "
                f"agent) beside their graphs' {_gib(graphs)}, more than this machine can keep "
                f"({_gib(limit)}); use fewer agents",
            )
        ]
    left = limit - graphs - agents
    states = _states_bytes(sc)
    messages = expected_messages(sc) if sc.log.messages else 0.0
    message_bytes = messages * MESSAGE_BYTES[engine]
    # messages that fit in half of what is left are kept aside from the states table's room;
    # more, and they are the part to change (log.messages = false frees all of it)
    too_many_messages = message_bytes > left / 2 and states + message_bytes > left
    room = left if too_many_messages or message_bytes > left / 2 else left - message_bytes
    if states > room:
        every = math.ceil(sc.log.every * states / room)
        rows = states / _state_row_bytes(sc.agents.dynamics)
        errors.append(
            (
                "log.every",
                f"the states table would hold {rows:.3g} rows ({_gib(states)}), more than "
                f"this machine can keep ({_gib(room)}); log every ≥ {every} samples "
                f"(log.every = {every}) or shorten time.end",
            )
        )
    if too_many_messages:
        errors.append(
            (
                "log.messages",
                f"the messages table would hold {messages:.3g} rows ({_gib(message_bytes)}), "
                f"too many beside the states table ({_gib(left)} for both); set "
                "log.messages = false (counts stay in the metrics) or shorten time.end",
            )
        )
    return errors


def _state_row_bytes(dynamics: str) -> int:
    """Bytes of one states-table row: float64 columns, built once from preallocated arrays
    (so twice)."""
    from ..model.dynamics import table_columns

    return len(table_columns(dynamics)) * 8 * 2


def _states_bytes(sc: Scenario) -> float:
    """Bytes of the states table: agents × log rows (every log.every-th sample, and tf, end)."""
    t0, end = sc.time.t0, sc.time.end_time
    step = sc.sampling.period * sc.log.every
    rows = (int((end - t0) / step) + 3) * sc.agents.n
    return float(rows * _state_row_bytes(sc.agents.dynamics))
