"""Cross-field checks of a scenario: what the schema alone cannot see (tf > t0, lists of length
n, graphs that exist, ...), every problem as ``(path, message)``; then the sizes a run would
take (:mod:`.sizes`). The warnings and predictions of ``fwat-des check``: :mod:`.diagnostics`."""

from __future__ import annotations

from typing import Any

from ..model.clock import to_ns
from ..model.errors import path_key
from ..model.laws import LAWS
from .schema import EdgesGraph, Scenario

#: Largest number of switches a periodic cycle may make over [t0, end] (each is a segment the
#: topology keeps in memory).
MAX_CYCLE_STEPS = 1_000_000


def _per_agent(errors, path: str, value: Any, n: int) -> None:
    if isinstance(value, tuple) and len(value) != n:
        errors.append((path, f"must have n = {n} entries, got {len(value)}"))


def semantic_errors(sc: Scenario) -> list[tuple[str, str]]:
    """Every cross-field problem of a structurally valid scenario, as (path, message)."""
    e: list[tuple[str, str]] = []
    n = sc.agents.n
    t0, tf, end = sc.time.t0, sc.time.tf, sc.time.end_time

    # time and sampling
    if not tf > t0:
        e.append(("time.tf", f"must be > t0 = {t0:g}"))
    if sc.time.end is not None and not end >= t0:
        e.append(("time.end", f"must be ≥ t0 = {t0:g}"))
    sa = sc.sampling
    if to_ns(sa.period) < 1:
        e.append(("sampling.period", "must be ≥ 1e-09 (the clock counts whole ns)"))
    elif end >= t0 and sa.period > end - t0:
        e.append(("sampling.period", f"must be ≤ end − t0 = {end - t0:g}"))
    if isinstance(sa.offsets, tuple):
        _per_agent(e, "sampling.offsets", sa.offsets, n)
        for k, o in enumerate(sa.offsets):
            if not 0 <= o < sa.period:
                e.append((f"sampling.offsets.{k}", f"must be in [0, period = {sa.period:g})"))
    if sa.jitter * 2 >= sa.period:
        e.append(("sampling.jitter", f"must be < period / 2 = {sa.period / 2:g}"))

    # agents and dynamics
    ag = sc.agents
    law = sc.protocol.law
    if ag.dynamics in ("single", "double") and ag.x0 is None:
        e.append(("agents.x0", "required"))
    if ag.dynamics == "unicycle":
        if ag.position0 is None:
            e.append(("agents.position0", "required for dynamics = 'unicycle'"))
        if ag.heading0 is None:
            e.append(("agents.heading0", "required for dynamics = 'unicycle'"))
        if ag.x0 is not None:
            e.append(("agents.x0", "not used by dynamics = 'unicycle' (use position0)"))
    for key in ("x0", "v0", "position0", "heading0", "omega0", "offsets"):
        _per_agent(e, f"agents.{key}", getattr(ag, key), n)
    if ag.offsets is not None:
        want_pairs = ag.dynamics == "unicycle"
        for k, item in enumerate(ag.offsets):
            if isinstance(item, tuple) != want_pairs:
                kind = "an [x, y] pair" if want_pairs else "a number"
                e.append((f"agents.offsets.{k}", f"must be {kind} for dynamics = '{ag.dynamics}'"))
    if sc.sensing.self == "as_sent":
        if sc.sensing.mode != "messages":
            e.append(("sensing.self", "'as_sent' needs sensing.mode = 'messages'"))
        if ag.dynamics != "single":
            e.append(("sensing.self", "'as_sent' is for single integrators"))
    if ag.dynamics == "single" and LAWS[law].order != 1:
        e.append(("protocol.law", f"'{law}' needs dynamics = 'double' or 'unicycle'"))
    if ag.dynamics != "single" and LAWS[law].order != 2:
        e.append(
            ("protocol.law", f"dynamics = '{ag.dynamics}' needs a second-order law ('fwat-double')")
        )
    if ag.dynamics == "single":
        for key in ("v0", "position0", "heading0", "omega0"):
            if getattr(ag, key) is not None:
                e.append((f"agents.{key}", "not used by dynamics = 'single'"))
    if ag.dynamics == "double":
        for key in ("position0", "heading0", "omega0"):
            if getattr(ag, key) is not None:
                e.append((f"agents.{key}", "not used by dynamics = 'double'"))

    # protocol
    pr = sc.protocol
    t1 = pr.get("t1")
    if law == "fwat-double" and t1 is not None and not t0 < t1 < tf:
        e.append(("protocol.t1", f"must satisfy t0 < t1 < tf ({t0:g} < t1 < {tf:g})"))

    # topology
    topo = sc.topology
    for name, spec in topo.graphs.items():
        base = f"topology.graphs.{path_key(name)}"
        if isinstance(spec, EdgesGraph):
            seen = set()
            for k, (i, j) in enumerate(spec.edges):
                if not (0 <= i < n and 0 <= j < n):
                    e.append((f"{base}.edges.{k}", f"agents must be in 0..{n - 1}, got [{i}, {j}]"))
                elif i == j:
                    e.append((f"{base}.edges.{k}", f"self loop [{i}, {j}]"))
                elif (min(i, j), max(i, j)) in seen:
                    e.append((f"{base}.edges.{k}", f"duplicate edge [{i}, {j}]"))
                seen.add((min(i, j), max(i, j)))
        elif spec.generator == "random_regular":
            if spec.d >= n or (n * spec.d) % 2:
                e.append((f"{base}.d", f"no {spec.d}-regular graph on n = {n} agents"))
    if topo.cycle is None and topo.schedule is None:
        e.append(("topology", "exactly one of 'schedule' and 'cycle' is required"))
    elif topo.cycle is not None and topo.schedule is not None:
        e.append(("topology", "exactly one of 'schedule' and 'cycle' is allowed, not both"))
    if topo.cycle is not None:
        for k, name in enumerate(topo.cycle.order):
            if name not in topo.graphs:
                e.append((f"topology.cycle.order.{k}", f"unknown graph '{name}'"))
        period_ns = to_ns(topo.cycle.period)
        if period_ns < 1:
            e.append(("topology.cycle.period", "must be ≥ 1e-09 (the clock counts whole ns)"))
        elif (to_ns(end) - to_ns(t0)) // period_ns > MAX_CYCLE_STEPS:
            too_many = f"switches more than {MAX_CYCLE_STEPS} times over [t0, end]"
            e.append(("topology.cycle.period", too_many))
    if topo.schedule is not None:
        prev = None
        for k, (start, name) in enumerate(topo.schedule):
            if name not in topo.graphs:
                e.append((f"topology.schedule.{k}", f"unknown graph '{name}'"))
            if k == 0 and start != t0:
                e.append(("topology.schedule.0", f"must start at t0 = {t0:g}, got {start:g}"))
            if prev is not None and not start > prev:
                e.append((f"topology.schedule.{k}", f"start {start:g} must be > {prev:g}"))
            prev = start
    for k, (a, b) in enumerate(topo.empty_intervals):
        if not a < b:
            e.append((f"topology.empty_intervals.{k}", f"start {a:g} must be < end {b:g}"))

    # network
    for k, (a, b) in enumerate(sc.network.outages):
        if not a < b:
            e.append((f"network.outages.{k}", f"start {a:g} must be < end {b:g}"))
    seen_links: dict[tuple[int, int], int] = {}
    for k, link in enumerate(sc.network.links):
        for j, (a, b) in enumerate(link.outages):
            if not a < b:
                e.append((f"network.links.{k}.outages.{j}", f"start {a:g} must be < end {b:g}"))
        for key in ("src", "dst"):
            if getattr(link, key) >= n:
                e.append((f"network.links.{k}.{key}", f"must be an agent in 0..{n - 1}"))
        if link.src == link.dst:
            e.append((f"network.links.{k}", "src and dst must differ"))
        first = seen_links.setdefault((link.src, link.dst), k)
        if first != k:
            dup = f"duplicate override of link {link.src} → {link.dst} (see network.links.{first})"
            e.append((f"network.links.{k}", dup))
    for path, model in _delay_models(sc):
        if model.model == "uniform" and model.low > model.high:
            e.append((f"{path}.low", f"must be ≤ high = {model.high:g}"))
    if not e:
        e.extend(_link_model_errors(sc))
    if not e:
        from .sizes import memory_errors

        e.extend(memory_errors(sc))
    return e


def _link_model_errors(sc: Scenario) -> list[tuple[str, str]]:
    """What a delay or loss model that cannot run on every link (a per-link trace) says of
    the links it would serve: the links of the schedule's graphs (an override: its own)."""
    from ..model.errors import ScenarioError
    from ..model.link_base import checks_links
    from ..model.links import DELAYS, LOSSES

    net = sc.network
    todo = []  # (path, model class, spec, the override's link or None, links served elsewhere)
    for kind, registry in (("delay", DELAYS), ("loss", LOSSES)):
        links = [(k, lk, getattr(lk, kind)) for k, lk in enumerate(net.links)]
        overridden = {(lk.src, lk.dst) for _, lk, spec in links if spec is not None}
        entries: list[tuple[str, Any, tuple[int, int] | None, set[tuple[int, int]]]] = [
            (f"network.{kind}", getattr(net, kind), None, overridden)
        ]
        entries += [
            (f"network.links.{k}.{kind}", spec, (lk.src, lk.dst), set())
            for k, lk, spec in links
            if spec is not None
        ]
        for where, spec, only, skip in entries:
            cls = registry[spec.model]
            if checks_links(cls):
                todo.append((where, cls, spec, only, skip))
    if not todo:
        return []
    from .derived import topology_of

    try:
        topology = topology_of(sc)
    except ScenarioError:
        return []  # (simulate reports it)
    pairs = sorted(
        {p for g in topology.used_graphs for i, j in topology.graphs[g] for p in ((i, j), (j, i))}
    )
    errors = []
    for where, cls, spec, only, skip in todo:
        if only is not None:
            targets = [only] if only in set(pairs) else []
        else:
            targets = [p for p in pairs if p not in skip]
        for key, message in cls.check_links(spec.params(), targets):
            errors.append((f"{where}.{path_key(key)}" if key else where, message))
    return errors


def _delay_models(sc: Scenario):
    yield "network.delay", sc.network.delay
    for k, link in enumerate(sc.network.links):
        if link.delay is not None:
            yield f"network.links.{k}.delay", link.delay
