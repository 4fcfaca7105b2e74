"""The engines and what each can run: the rule ``simulate(engine="auto")`` follows.

Three engines live the same life of a sample and give the same numbers, bit for bit
(:mod:`fwat_des.engine`): ``"agents"`` runs any dynamics and any law; ``"scalar"`` single
integrators with a first-order law; ``"vector"`` single integrators with a law that has a
vectorised form (``inputs``), and double integrators and unicycle hands with a second-order law
that has one (``inputs2``). ``"auto"`` takes, for synchronous sampling (no offsets, no jitter),
the vector engine from :data:`VECTOR_MIN_AGENTS` agents on and the scalar engine below (or for
the other first-order laws); with offsets or jitter, the vector engine's windows
(:func:`windowed`: single integrators with a law that has ``inputs_at``, double integrators
and unicycles with one that has ``inputs2_at``) from :data:`WINDOW_MIN_AGENTS`
agents on; the agents engine otherwise.

Plain functions of a scenario and its law (duck-typed): the load-time size estimate, the
command line and the engine all read the same rule.
"""

from __future__ import annotations

from typing import Any

#: the values of ``simulate(engine=...)`` and ``fwat-des run --engine``
ENGINES = ("auto", "agents", "scalar", "vector")
#: below this many agents the per-agent engine is faster than numpy's per-call overhead
VECTOR_MIN_AGENTS = 16
#: the same with unsynchronised clocks (the vector engine's windows: a few dozen numpy calls
#: per dependency level, a level being a few agents in a small network)
WINDOW_MIN_AGENTS = 64


def synchronous(sc: Any) -> bool:
    """Every agent samples at t0 + k·h exactly: no offsets, no jitter."""
    return sc.sampling.offsets == "zero" and sc.sampling.jitter == 0


def vector_runs(law: Any, sc: Any) -> bool:
    """Whether the vector engine runs this scenario: single integrators with a law that has its
    own ``inputs`` (not one inherited from a class whose ``input`` it changed), or double
    integrators or unicycles with a second-order law that has its own ``inputs2``."""
    if not law.has_inputs:
        return False
    return scalar_runs(law, sc) or (second_order(sc) and law.order == 2)


def windowed(sc: Any, law: Any) -> bool:
    """Whether the vector engine runs ``sc`` a window of samples at a time
    (:mod:`fwat_des.engine.cohorts.vector_async`): unsynchronised clocks, single integrators with
    a law that has its own ``inputs_at`` (one instant per agent) or double integrators and
    unicycles with one that has its own ``inputs2_at``. Otherwise, with offsets or jitter, it
    runs an instant at a time."""
    fits = scalar_runs(law, sc) or (second_order(sc) and law.order == 2)
    return not synchronous(sc) and fits and bool(law.has_inputs_at)


def second_order(sc: Any) -> bool:
    """Double integrators or unicycle hands: the dynamics of a second-order law."""
    return sc.agents.dynamics in ("double", "unicycle")


def scalar_runs(law: Any, sc: Any) -> bool:
    """Whether the scalar engine runs this scenario: single integrators, a first-order law,
    an agent's own current state in what it senses (``sensing.self``)."""
    return sc.agents.dynamics == "single" and law.order == 1 and _own_current(sc)


def _own_current(sc: Any) -> bool:
    return getattr(sc.sensing, "self", None) != "as_sent"


def choose_engine(sc: Any, law: Any, engine: str) -> str:
    """The engine that runs ``sc`` for ``simulate(engine=engine)``; ValueError for an engine
    that cannot run it as written (never a silent substitute)."""
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {', '.join(ENGINES)}, not {engine!r}")
    fits = vector_runs(law, sc)
    if engine == "vector" and not fits:
        from .laws import vector_laws_text

        if not _own_current(sc):
            lacks = "sensing.self = 'as_sent' runs on the agents engine"
        elif sc.agents.dynamics == "single" and law.order == 1:
            lacks = f"law '{sc.protocol.law}' has no vectorised form (its own inputs())"
        elif second_order(sc) and law.order == 2:
            lacks = f"law '{sc.protocol.law}' has no vectorised form (its own inputs2())"
        else:
            lacks = f"this scenario has {sc.agents.dynamics} agents and law {sc.protocol.law}"
        raise ValueError(
            f"the vector engine runs single integrators with a law that has a vectorised form "
            f"({vector_laws_text()}), and double integrators and unicycles with "
            f"{vector_laws_text(2)}; {lacks}"
        )
    if engine == "scalar" and not scalar_runs(law, sc):
        raise ValueError(
            "the scalar engine runs single integrators with a first-order law; "
            + (
                "sensing.self = 'as_sent' runs on the agents engine"
                if not _own_current(sc)
                else f"this scenario has {sc.agents.dynamics} agents and law {sc.protocol.law}"
            )
        )
    if engine == "auto":
        sync = synchronous(sc)
        if fits and sync and sc.agents.n >= VECTOR_MIN_AGENTS:
            return "vector"
        if windowed(sc, law) and sc.agents.n >= WINDOW_MIN_AGENTS:
            return "vector"
        return "scalar" if sync and scalar_runs(law, sc) else "agents"
    return engine


def why_engine(sc: Any, law: Any) -> str:
    """Which engine ``auto`` takes for ``sc``, and why (a line of ``fwat-des check``)."""
    from .laws import vector_laws_text

    engine = choose_engine(sc, law, "auto")
    if engine == "vector" and not synchronous(sc):
        return (
            "engine: vector (unsynchronised clocks: a window of samples at a time, in numpy "
            "passes by dependency level; the default here)"
        )
    if engine == "vector":
        return "engine: vector (each instant's samples in one numpy pass; the default here)"
    if engine == "scalar":
        why = (
            f"below {VECTOR_MIN_AGENTS} synchronous agents"
            if vector_runs(law, sc)
            else f"law '{sc.protocol.law}' has no vectorised form: "
            f"the vector engine runs {vector_laws_text()}"
        )
        return f"engine: scalar (each instant's samples in one Python pass; {why})"
    if not _own_current(sc):
        return "engine: agents (sensing.self = 'as_sent': each agent keeps its own past states)"
    if windowed(sc, law):
        return (
            f"engine: agents (unsynchronised clocks, below {WINDOW_MIN_AGENTS} agents: "
            "each agent samples on its own)"
        )
    if sc.agents.dynamics == "single" and not synchronous(sc) and scalar_runs(law, sc):
        why = (
            f"law '{sc.protocol.law}' has no form for agents at different instants (its own "
            "inputs_at)"
            if law.has_inputs
            else f"law '{sc.protocol.law}' has no vectorised form"
        )
        return f"engine: agents (unsynchronised clocks: each agent samples on its own; {why})"
    if sc.agents.dynamics == "single" or (vector_runs(law, sc) and not synchronous(sc)):
        return "engine: agents (unsynchronised clocks: each agent samples on its own)"
    if vector_runs(law, sc):
        return f"engine: agents (below {VECTOR_MIN_AGENTS} synchronous agents)"
    if second_order(sc) and law.order == 2:
        return (
            f"engine: agents (law '{sc.protocol.law}' has no vectorised form: the vector engine "
            f"runs {sc.agents.dynamics} agents with {vector_laws_text(2)})"
        )
    return "engine: agents (the scalar and vector engines run single integrators)"
