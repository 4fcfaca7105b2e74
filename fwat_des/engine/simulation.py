"""``simulate()``: wires an Environment, the topology, the network and the agents, runs, and
returns a :class:`~fwat_des.output.results.Result`.

Same-instant order (SimPy processes events at one time by priority, then insertion order):

====================  ========  ======================================================
what                  priority  why
====================  ========  ======================================================
topology change       0         a switch takes effect at its instant for sensing and sending
agent sample (ph. 1)  1         a timeout shared by the instant's agents: sense, send
phase 2 (shared)      2         after every phase 1 of the instant: read, compute, hold
log row               3         after every agent has committed its input for the instant
end of run            4         last of all at ``end``
====================  ========  ======================================================

Everything else is order-free: states are closed forms evaluated lazily, messages are data.
(In a synchronous run a cohort engine steps every agent at the instant's last sample event and
writes the instant's log row there itself: nothing between it and the LOG priority changes a
state. The log process writes the rows between samples, at tf or end.)

Three engines live the same life of a sample and give the same numbers, bit for bit:

* ``"agents"`` — each agent's process does its own sample's work (:mod:`fwat_des.engine.agent`,
  :mod:`fwat_des.engine.network`): any dynamics, any law;
* ``"scalar"`` — each agent's process keeps its clock and joins its instant's cohort, whose
  samples are computed together in plain Python (:mod:`fwat_des.engine.cohorts.scalar`): single
  integrators with any first-order law;
* ``"vector"`` — the same cohorts, computed together in numpy
  (:mod:`fwat_des.engine.cohorts.vector`): single integrators with the fwat, pal, pt-linear and
  linear laws; double integrators and unicycle hands with fwat-double
  (:mod:`fwat_des.engine.cohorts.vector2`).

In a synchronous run both cohort engines get their network worked out ahead, a block of instants at
a time (:mod:`fwat_des.engine.cohorts.schedule`: what the network does never depends on the states);
with offsets or jitter the scalar engine takes :mod:`fwat_des.engine.network`, and the vector
engine works out a window of samples at a time, in dependency levels
(:mod:`fwat_des.engine.cohorts.vector_async`, for a law with ``inputs_at``; otherwise
:mod:`fwat_des.engine.cohorts.network_vec`, instant by instant).

``engine="auto"`` (the default) follows :func:`fwat_des.model.engines.choose_engine`: for
synchronous sampling (no offsets, no jitter), the vector engine from ``VECTOR_MIN_AGENTS``
agents on (for the laws it runs) and the scalar engine below (or for the other first-order
laws); with offsets or jitter, the vector engine's windows from ``WINDOW_MIN_AGENTS`` agents on
(single integrators, a law with ``inputs_at``; double integrators, ``inputs2_at``); the agents
engine otherwise.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Generator
from typing import Any

import numpy as np
import pandas as pd
import simpy
from simpy.events import Event

from ..model.clock import log_times_ns, to_ns, to_s
from ..model.collector import paused_collector
from ..model.dynamics import (
    DoubleIntegrator,
    SingleIntegrator,
    SingleIntegratorArrays,
    make_dynamics,
)
from ..model.dynamics_arrays import DoubleIntegratorArrays
from ..model.engines import choose_engine, synchronous, windowed
from ..model.laws import Law, make_law
from ..output.metrics import compute_metrics, finite_or_none
from ..output.results import EVENT_COLUMNS, Result
from ..scenario.derived import initial_states_of, topology_of
from ..scenario.load import Scenario, validated
from .agent import Agent, SampledAgent, SecondOrderAgent
from .clocks import Clocks
from .cohorts import scalar
from .cohorts import vector as cohort
from .cohorts.banks import directed_link_keys
from .cohorts.base import CohortAgent
from .cohorts.network_async import WindowNetwork
from .cohorts.network_vec import VectorNetwork
from .cohorts.schedule_fronts import ScheduledNetwork, ScheduledVectorNetwork
from .cohorts.vector2 import SecondOrderCohorts
from .cohorts.vector2_async import SecondOrderWindowCohorts
from .cohorts.vector_async import WindowCohorts
from .network import Network

#: any engine's network: what the run (``remove_edges``, ``finish``) and its result (``log``,
#: ``counts``) use of it
AnyNetwork = Network | ScheduledNetwork | VectorNetwork | ScheduledVectorNetwork | WindowNetwork
#: any engine's dynamics (subclasses included): columns, ``snapshot``, initial values
AnyDynamics = SingleIntegrator | SingleIntegratorArrays | DoubleIntegrator | DoubleIntegratorArrays

TOPOLOGY, SAMPLE, PHASE2, LOG, END = 0, 1, 2, 3, 4


class _At(Event):
    """An event that fires at ``now + delay`` with a given priority (like SimPy's Timeout)."""

    def __init__(self, env: simpy.Environment, delay: float, priority: int):
        # (delay: integer ns here; SimPy's clock is typed int | float)
        super().__init__(env)
        self._ok = True
        self._value = None
        # SimPy orders its heap by any integer priority; its annotation names only the two
        # of EventPriority (URGENT = 0, NORMAL = 1)
        env.schedule(self, priority, delay)  # type: ignore[arg-type]


class Simulation:
    """One run: the shared pieces every agent process reads."""

    def __init__(
        self,
        scenario: Scenario,
        progress: Callable[[float], None] | None = None,
        engine: str = "auto",
    ):
        sc = scenario
        self.scenario = sc
        self.progress = progress
        self.t0_ns = to_ns(sc.time.t0)
        self.tf_ns = to_ns(sc.time.tf)
        self.end_ns = to_ns(sc.time.end_time)
        self.h_ns = to_ns(sc.sampling.period)
        self.env = simpy.Environment(initial_time=self.t0_ns)
        self.clocks = Clocks(sc, self.h_ns, self.t0_ns, self.end_ns)
        self.topology = topology_of(sc)
        self.law: Law = make_law(sc.protocol, sc.time.tf)
        self.engine = choose_engine(sc, self.law, engine)
        guard = sc.protocol.guard
        self.freeze_ns = (
            self.tf_ns - to_ns(guard.freeze_before) if guard.freeze_before is not None else math.inf
        )
        self.input_limit = guard.input_limit
        self.blowup = sc.log.blowup
        self.synchronous = synchronous(sc)
        self.network: AnyNetwork
        self.dynamics: AnyDynamics
        self.agents: list[SampledAgent] | list[CohortAgent]
        if self.engine in ("scalar", "vector"):
            cohorts: type[scalar.ScalarCohorts | cohort.Cohorts] = scalar.ScalarCohorts
            if self.engine == "vector":
                cohorts = cohort.Cohorts if self.law.order == 1 else SecondOrderCohorts
                if windowed(sc, self.law):
                    cohorts = WindowCohorts if self.law.order == 1 else SecondOrderWindowCohorts
            self.cohorts: scalar.ScalarCohorts | cohort.Cohorts = cohorts(self)
            self.network = self.cohorts.network
            self.dynamics = self.cohorts.dynamics(initial_states_of(sc), self.t0_ns)
            self.agents = [CohortAgent(self, i) for i in range(sc.agents.n)]
        else:
            self.network = Network(sc, directed_link_keys(self.topology))
            self.dynamics = make_dynamics(sc, initial_states_of(sc), self.t0_ns)
            agent_class: type[SampledAgent] = Agent if self.law.order == 1 else SecondOrderAgent
            self.agents = [agent_class(self, i) for i in range(sc.agents.n)]
        self.samples: dict[int, Event] = {}
        self._phase2: dict[int, Event] = {}
        self.done = self.env.event()
        self.stop_ns = self.end_ns
        self.diverged_at: int | None = None
        self.diverged_detail = ""
        self.log_times = log_times_ns(
            sc.time.t0, sc.time.tf, sc.time.end_time, sc.sampling.period, sc.log.every
        )
        dyn = self.dynamics
        cols = dyn.state_columns + dyn.input_columns + dyn.extra_columns
        self.rows = {c: np.empty((len(self.log_times), sc.agents.n)) for c in cols}
        self.rows_logged = 0
        # the log rows a cohort engine's step writes itself (CohortAgent.run): in a
        # synchronous run, those at sample instants, where it has just checked every state
        self.rows_by_step: dict[int, int] = {}
        if self.engine in ("scalar", "vector") and self.synchronous:
            self.rows_by_step = {
                t: row for row, t in enumerate(self.log_times) if (t - self.t0_ns) % self.h_ns == 0
            }

    def guarded(self, t_ns: int, u: float) -> float:
        """The guards after the law: ``freeze_before``, then ``input_limit``."""
        if t_ns >= self.freeze_ns:
            return 0.0
        limit = self.input_limit
        if limit is not None and not math.isnan(u):
            return min(max(u, -limit), limit)
        return u

    def guarded_many(self, t_ns: int, us: list[float]) -> list[float]:
        """:meth:`guarded` of each of ``us``, inputs at ``t_ns``."""
        if t_ns >= self.freeze_ns:
            return [0.0] * len(us)
        limit = self.input_limit
        if limit is None:
            return us
        return [u if math.isnan(u) else min(max(u, -limit), limit) for u in us]

    # shared events ---------------------------------------------------------------------
    def sample(self, t_ns: int) -> Event:
        """The sample event at ``t_ns``, shared by every agent sampling then.

        It is the timeout each agent's process waits on for its sample at ``t_ns``: one event
        (one heap entry) per instant instead of one per agent. The order is a per-agent
        timeout's: an event's callbacks run in the order the processes yielded it, and a
        process yields its next sample's event when it resumes, as it would schedule its own
        timeout then; agents that share an instant share a priority (SAMPLE), and nothing else
        is scheduled at (t, SAMPLE) that could have run between their timeouts.
        """
        return self._shared(self.samples, t_ns, SAMPLE)

    def sample_event(self, t_ns: int) -> Event:
        """A new sample event at ``t_ns``, for callers that share it, and forget it, themselves
        (:class:`fwat_des.engine.cohorts.base.CohortAgent`, in a synchronous run)."""
        return _At(self.env, t_ns - self.env.now, SAMPLE)

    def phase2(self, t_ns: int) -> Event:
        """The instant's phase-2 event, shared by every agent sampling at ``t_ns``."""
        return self._shared(self._phase2, t_ns, PHASE2)

    def _shared(self, events: dict[int, Event], t_ns: int, priority: int) -> Event:
        ev = events.get(t_ns)
        if ev is None:
            ev = events[t_ns] = _At(self.env, t_ns - self.env.now, priority)
            # (__delitem__, not pop: a callback returns None; a lambda: a def costs more per event)
            ev.callbacks.append(lambda _ev: events.__delitem__(t_ns))
        return ev

    def diverge_agent(
        self,
        t_ns: int,
        i: int,
        state: Any,
        u: Any,
        held: Any,
        since_ns: int,
        state_ok: bool | None = None,
    ) -> None:
        """Agent ``i`` diverged at ``t_ns``: its ``state`` there is past ``log.blowup`` or not
        finite, or the input ``u`` it computed there is not finite. The event says which, and
        names the input that produced the state — the one ``held`` since ``since_ns``, not the
        new ``u`` (which was computed from that state and never applied). ``state_ok`` is the
        caller's verdict on the state where it is not "every value finite and within blowup"."""
        if state_ok is None:
            values = [*state] if isinstance(state, tuple | list) else [state]
            state_ok = all(math.isfinite(v) and abs(v) <= self.blowup for v in values)
        if state_ok:
            detail = f"agent {i}: input u = {_fmt(u)} at state {_fmt(state)}"
        else:
            detail = (
                f"agent {i}: state {_fmt(state)} at t = {to_s(t_ns):.6g} s, reached under "
                f"u = {_fmt(held)} held since t = {to_s(since_ns):.6g} s"
            )
        self.diverge(t_ns, detail)

    def diverge(self, t_ns: int, detail: str) -> None:
        if self.diverged_at is None:
            self.diverged_at = t_ns
            self.diverged_detail = detail
            self.stop_ns = t_ns
            self.done.succeed()

    # processes -------------------------------------------------------------------------
    def topology_process(self) -> Generator[Event, Any, None]:
        topo = self.topology
        env = self.env
        for k in range(1, len(topo.segments)):
            seg = topo.segments[k]
            if seg.start_ns > self.end_ns:
                return
            yield _At(env, seg.start_ns - env.now, TOPOLOGY)
            removed = topo.edges_of_segment(k - 1) - topo.edges_of_segment(k)
            if removed:
                self.network.remove_edges(sorted(removed), seg.start_ns)

    def log_row(self, row: int, t: int, snap: dict[str, np.ndarray]) -> None:
        """Row ``row`` of the states table, at ``t``: ``snap`` (checked)."""
        for c, v in snap.items():
            self.rows[c][row] = v
        self.rows_logged = row + 1
        if self.progress is not None:
            self.progress(to_s(t))

    def sound_row(self, t: int, snap: dict[str, np.ndarray]) -> bool:
        """Whether the log row ``snap`` at ``t`` is sound: positions within ``log.blowup``,
        every other column finite. If not, the run diverges at ``t``, naming the columns."""
        positions, blowup = self.dynamics.position_columns, self.blowup
        # a cheap test per column first (NaN fails ≤); on failure, which columns and why
        fine = all(_sound(v, blowup if c in positions else None) for c, v in snap.items())
        if fine:
            return True
        bad = [c for c, v in snap.items() if not np.all(np.isfinite(v))]
        bad = bad or [c for c in positions if np.max(np.abs(snap[c])) > blowup]
        self.diverge(t, f"non-finite or blown-up {', '.join(bad)} at a log row")
        return False

    def log_process(self) -> Generator[Event, Any, None]:
        """The log rows at their instants (priority LOG), each checked first; the end of
        the run after the last. (Rows in :attr:`rows_by_step` are written by the step.)"""
        env = self.env
        dyn = self.dynamics
        for row, t in enumerate(self.log_times):
            if t in self.rows_by_step:
                continue
            yield _At(env, t - env.now, LOG)
            snap = dyn.snapshot(t)
            if not self.sound_row(t, snap):
                return
            self.log_row(row, t, snap)
        if env.now < self.log_times[-1]:  # (the last rows were the step's)
            yield _At(env, self.log_times[-1] - env.now, LOG)

        def end(_ev: Event) -> None:
            self.done.succeed()

        _At(env, 0, END).callbacks.append(end)

    def run(self) -> None:
        env = self.env
        for agent in self.agents:
            env.process(agent.run())
        cohorts = getattr(self, "cohorts", None)
        if isinstance(cohorts, WindowCohorts):
            env.process(cohorts.windows())
        env.process(self.topology_process())
        env.process(self.log_process())
        # Python's cyclic collector would walk every live process, event and array at each
        # of its passes. A run makes no cyclic garbage as it goes (its own structure is
        # collected after it; tests/test_invariants.py), so the collector waits for the end.
        with paused_collector():
            env.run(until=self.done)
        self.network.finish(self.stop_ns)


def simulate(
    scenario: Scenario,
    *,
    progress: Callable[[float], None] | None = None,
    engine: str = "auto",
) -> Result:
    """Run one scenario through the discrete-event engine.

    Parameters
    ----------
    scenario : Scenario
        From :func:`fwat_des.load_scenario`. Any other model (``model_copy``,
        ``Scenario(...)``, ``model_construct``) is validated first, as a file is.
    progress : callable, optional
        Called with the simulation time (s) of each log row.
    engine : {"auto", "agents", "vector"}
        Which engine lives the samples (module docstring); they give identical results.

    Returns
    -------
    Result
        ``states``, ``messages``, ``events`` and ``metrics``; its ``scenario`` is
        the validated one.

    Raises
    ------
    ScenarioError
        For a scenario that :func:`fwat_des.load_scenario` would refuse, with every problem.
    """
    scenario = validated(scenario)
    wall = time.perf_counter()
    with paused_collector():  # (set-up, run and tables: model/collector.py)
        sim = Simulation(scenario, progress, engine)
        sim.run()
        return build_result(sim, wall)


def build_result(sim: Simulation, wall: float) -> Result:
    """The run's tables and metrics, once it has ended; ``wall``: the ``perf_counter`` when
    the run began (``wall_time_s`` counts the engine's set-up, the run and these tables)."""
    sc = sim.scenario
    n = sc.agents.n
    rows = sim.rows_logged
    times = np.array(sim.log_times[:rows], dtype=np.int64) / 1e9
    data: dict[str, Any] = {
        "t": np.repeat(times, n),
        "agent": np.tile(np.arange(n, dtype=np.int64), rows),
    }
    for c, arr in sim.rows.items():
        data[c] = arr[:rows].reshape(-1)
    states = pd.DataFrame(data)
    messages = sim.network.log.frame()
    events = [
        (t, kind, detail) for t, kind, detail in sim.topology.events() if t <= to_s(sim.stop_ns)
    ]
    status = "ok"
    diverged_at = None
    if sim.diverged_at is not None:
        status = "diverged"
        diverged_at = to_s(sim.diverged_at)
        events.append((diverged_at, "diverged", sim.diverged_detail))
    events_df = pd.DataFrame(events, columns=EVENT_COLUMNS)
    x0 = sim.dynamics.initial_consensus_values()
    metrics = compute_metrics(states, sc, x0.mean(axis=0), status=status, diverged_at=diverged_at)
    metrics["max_abs_input"] = max((a.max_abs_input for a in sim.agents), default=0.0)
    metrics.update(sim.network.counts())
    lam2: float | None = sim.topology.lambda2_min()
    if not sim.topology.lambda2_min_converged():
        lam2 = None  # only bounds are known (fwat_des.model.spectra): a metric is not a bound
    metrics["lambda2_min"] = lam2
    metrics["eta_bound"] = finite_or_none(1.0 / lam2**2) if lam2 else None
    metrics["wall_time_s"] = time.perf_counter() - wall
    return Result(states, messages, events_df, metrics, sc)


#: a log row's column of at most this many values is checked in Python (numpy's reductions
#: cost microseconds a call: 15 µs for a row of four agents, against 1 µs)
SMALL_ROW = 32


def _sound(v: np.ndarray, bound: float | None) -> bool:
    """Whether every value of ``v`` is within ±``bound`` (None: finite); NaN is neither."""
    if v.size > SMALL_ROW:
        return bool(np.abs(v).max() <= bound if bound is not None else np.isfinite(v).all())
    values = v.ravel().tolist()
    if bound is None:
        return all(-math.inf < a < math.inf for a in values)
    return all(-bound <= a <= bound for a in values)


def _fmt(value: Any) -> str:
    """A number, or a tuple of them (a coordinate vector), to 6 significant digits."""
    if isinstance(value, tuple | list):
        return "(" + ", ".join(f"{float(v):.6g}" for v in value) + ")"
    return f"{float(value):.6g}"
