"""What both cohort engines share: the cohort agent — a SimPy process per agent that keeps
its own clock and, at each of its sample instants, joins that instant's cohort (in the vector
engine's windows, waits on the windows' closes instead) — and
:class:`Joining`, the cohorts' membership (every agent at every instant in a synchronous run;
whoever samples then, otherwise)."""

from __future__ import annotations

from collections.abc import Callable, Generator, Sequence
from typing import TYPE_CHECKING, Any, NamedTuple

from ..clocks import sample_times

if TYPE_CHECKING:
    from simpy.events import Event

    from ..simulation import Simulation


class AgentCalls(NamedTuple):
    """What the agents' processes call, made once for all of them (:meth:`Joining.agent_calls`)."""

    sample: Callable
    samples: dict
    join: Callable
    step: Callable
    everyone: Sequence[int]
    rows: dict
    log_row: Callable
    snapshot: Callable
    sound: Callable
    new_sample: Callable


class CohortAgent:
    """Agent i in the vector engine: its clock, as a SimPy process."""

    __slots__ = ("sim", "i")

    def __init__(self, sim: Simulation, i: int):
        self.sim = sim
        self.i = i

    @property
    def max_abs_input(self) -> float:
        return float(self.sim.cohorts.max_abs[self.i])

    def run(self) -> Generator[Event, Any, None]:
        """The agent's SimPy process: one of the generators below, by the run's clocks (each
        keeps only what it uses: a generator's frame holds every local of its function, and
        at 10⁵ agents the one generator for every case was 176 bytes an agent more)."""
        sim, i = self.sim, self.i
        cohorts = sim.cohorts
        if getattr(cohorts, "windowed", False):  # (vector_async.WindowCohorts)
            return _windowed(cohorts)
        times = sample_times(sim, i)
        # (every agent's locals are the same objects: Joining.agent_calls)
        calls = cohorts.agent_calls()
        if not sim.synchronous:
            return _joining(i, times, calls.sample, calls.samples, calls.join)
        if i < len(calls.everyone) - 1:
            return _waiting(times, calls.samples, calls.new_sample)
        return _stepping(sim, times, calls)


def _windowed(cohorts) -> Generator[Event, Any, None]:
    """Offsets or jitter in the vector engine's windows: the windows' process works out every
    agent's samples of a window together, at the window's first instant, so each agent waits
    on one event, shared by every agent, that succeeds as each window ending at a log row,
    topology switch or the end closes, as the synchronous agents wait on one event per
    instant (WindowCohorts.windows; ``closed`` is None after the last)."""
    ev = cohorts.closed
    while ev is not None:
        yield ev
        ev = cohorts.closed


def _joining(i, times, sample, samples, join) -> Generator[Event, Any, None]:
    """Unsynchronised clocks: at each sample, join the instant's cohort."""
    for t in times:
        ev = samples.get(t)  # sim.sample(t), inline
        yield ev if ev is not None else sample(t)
        join(t, i)


def _waiting(times, samples, new_sample) -> Generator[Event, Any, None]:
    """Synchronous, agents 0 … n − 2: every agent samples at every instant; the first to ask
    for an instant's sample event makes it, and their resumes at it do nothing (the last
    agent steps them all)."""
    for t in times:
        ev = samples.get(t)
        if ev is None:
            ev = samples[t] = new_sample(t)
        yield ev


def _stepping(sim, times, calls: AgentCalls) -> Generator[Event, Any, None]:
    """Synchronous, agent n − 1 (the last to resume at an instant's sample event): it forgets
    the event, steps them all and writes the instant's log row, if there is one, checked as
    the log process checks its rows (the step has checked every state and input it
    committed, but not a unicycle's heading; a run that diverged stops before its row)."""
    samples, step, everyone, rows = calls.samples, calls.step, calls.everyone, calls.rows
    log_row, snapshot, sound, new_sample = (
        calls.log_row,
        calls.snapshot,
        calls.sound,
        calls.new_sample,
    )
    for t in times:
        ev = samples.get(t)
        if ev is None:
            ev = samples[t] = new_sample(t)
        yield ev
        del samples[t]
        step(t, everyone)
        row = rows.get(t)
        if row is not None and sim.diverged_at is None:
            snap = snapshot(t)
            if sound(t, snap):
                log_row(row, t, snap)


class Joining:
    """How agents join their instant's cohort, and when its step runs (both cohort engines).

    The step runs at the instant's phase-2 event, with the members in the order they joined.
    In a synchronous run (no offsets, no jitter) every agent samples at every instant, so the
    cohort is everyone, in index order, and the step runs as soon as agent n − 1 resumes at the
    instant's sample event (:meth:`CohortAgent.run`): the other agents' resumes at that event do
    nothing, so their order does not matter, and nothing scheduled between the sample events
    (priority 1) and phase 2 (priority 2) of an instant changes a state or a message.
    """

    sim: Simulation

    def init_joining(self, n: int) -> None:
        self.everyone = range(n)  # (a list's ints would be 40 bytes an agent)
        self._members: dict[int, list[int]] = {}
        self._calls: AgentCalls | None = None

    def agent_calls(self) -> AgentCalls:
        """What every :meth:`CohortAgent.run` keeps in its locals, bound methods included, made
        once for all agents: made by each, they would be 64 bytes apiece an agent (0.4 KB of
        an agent's 10⁵-agent footprint)."""
        if self._calls is None:
            sim = self.sim
            self._calls = AgentCalls(
                *(sim.sample, sim.samples, self.join, self.step, self.everyone),
                *(sim.rows_by_step, sim.log_row, sim.dynamics.snapshot, sim.sound_row),
                sim.sample_event,
            )
        return self._calls

    def step(self, t_ns: int, members: Sequence[int]) -> None:
        raise NotImplementedError

    def join(self, t_ns: int, i: int) -> None:
        """Agent i samples at ``t_ns`` (a run with offsets or jitter)."""
        members = self._members.get(t_ns)
        if members is None:
            members = self._members[t_ns] = [i]
            self.sim.phase2(t_ns).callbacks.append(
                lambda _ev: self.step(t_ns, self._members.pop(t_ns))
            )
        else:
            members.append(i)
