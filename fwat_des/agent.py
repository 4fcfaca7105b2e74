"""The SimPy process of one agent: sample, send, compute, hold (SPEC §2, Sampling).

The life of one sample of agent i at instant t (integer ns), all in :meth:`Agent.run`:

1. *phase 1* (:meth:`Agent.sense_and_send`), when i's sample timeout fires: i senses the
   relative states of its current neighbours — exactly, with Gaussian noise, or, with
   ``sensing.mode = "messages"``, from the states in the freshest messages that arrived before
   t — and, if the law needs messages, broadcasts ``s_i`` to its current neighbours
   (:meth:`fwat_des.network.Network.send`).
2. i waits on the instant's shared *phase-2* event, scheduled behind every sample timeout of
   the same instant, so that every message due at t — zero-delay messages sent in phase 1 by
   agents sampling at t included — has been delivered before anyone computes.
3. *phase 2* (:meth:`Agent.compute_and_hold`): i reads the freshest message it holds from each
   current neighbour, computes u_i with its law, applies the guards (``freeze_before``,
   ``input_limit``), checks it, and holds it (:meth:`commit` of its dynamics) until its next
   sample.

A non-finite input or a state beyond ``log.blowup`` is not committed: it ends the run as
diverged (:meth:`fwat_des.engine.Simulation.diverge`).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import TYPE_CHECKING

from .clock import to_ns
from .streams import BufferedDraws, stream

if TYPE_CHECKING:
    from .engine import Simulation


def sample_times(sim: Simulation, i: int) -> Iterator[int]:
    """Agent i's sample instants ``t0 + o_i + k·h (+ jitter)`` up to ``end`` (integer ns)."""
    sc = sim.scenario
    h = to_ns(sc.sampling.period)
    offsets = sc.sampling.offsets
    if offsets == "zero":
        o = 0
    elif offsets == "random":
        o = min(int(stream(sc.seed, "offset", i).integers(0, h)), h - 1)
    else:
        o = to_ns(offsets[i])
    jitter = sc.sampling.jitter
    draws = None
    if jitter > 0:
        draws = BufferedDraws(stream(sc.seed, "jitter", i), lambda r, size: r.uniform(-1, 1, size))
    jitter_ns = to_ns(jitter)
    base = sim.t0_ns + o
    prev = sim.t0_ns - 1
    k = 0
    while True:
        t = base + k * h
        if draws is not None:
            t += round(draws.next() * jitter_ns)
        t = max(t, sim.t0_ns, prev + 1)
        if t > sim.end_ns:
            return
        yield t
        prev = t
        k += 1


class Agent:
    """Agent i: its sensing, its messages, its law, its held input."""

    def __init__(self, sim: Simulation, i: int):
        self.sim = sim
        self.i = i
        sc = sim.scenario
        self.noise = sc.sensing.noise
        self.noise_draws = (
            BufferedDraws(stream(sc.seed, "noise", i), lambda r, size: r.standard_normal(size))
            if self.noise > 0
            else None
        )
        self.sense_by_messages = sc.sensing.mode == "messages"
        self.sends = sim.law.sends or self.sense_by_messages
        self.seq = 0
        self.max_abs_input = 0.0
        # what phase 1 measured, used in phase 2 of the same instant
        self._s = 0.0
        self._rel: list[float] = []

    def run(self):
        sim = self.sim
        env = sim.env
        for t in sample_times(sim, self.i):
            yield env.timeout(t - env.now)
            self.sense_and_send(t)
            yield sim.phase2(t)
            self.compute_and_hold(t)

    # phase 1 ---------------------------------------------------------------------------
    def sense_and_send(self, t: int) -> None:
        sim, i = self.sim, self.i
        nbrs = sim.topology.neighbours(t)[i]
        value = sim.dynamics.value
        xi = value(i, t)
        if self.sense_by_messages:
            held = sim.network.held
            rel = []
            for j in nbrs:
                msg = held(i, j, t, inclusive=False)
                if msg is not None:
                    rel.append(msg[1] - xi)
        else:
            rel = [value(j, t) - xi for j in nbrs]
        if self.noise_draws is not None:
            rel = [r + self.noise * self.noise_draws.next() for r in rel]
        s = 0.0
        for r in rel:
            s += r
        self._s, self._rel = s, rel
        if self.sends and nbrs:
            payload = (s, xi)
            send = sim.network.send
            for j in nbrs:
                send(i, j, self.seq, t, payload)
        self.seq += 1

    # phase 2 ---------------------------------------------------------------------------
    def compute_and_hold(self, t: int) -> None:
        sim, i = self.sim, self.i
        received: list[float] = []
        if sim.law.sends:
            held = sim.network.held
            for j in sim.topology.neighbours(t)[i]:
                msg = held(i, j, t)
                if msg is not None:
                    received.append(msg[0])
        try:
            u = sim.law.input(t, self._s, self._rel, received)
        except (OverflowError, ZeroDivisionError):
            u = math.nan
        if t >= sim.freeze_ns:
            u = 0.0
        limit = sim.input_limit
        if limit is not None and not math.isnan(u):
            u = min(max(u, -limit), limit)
        x = sim.dynamics.value(i, t)
        if not (math.isfinite(u) and math.isfinite(x) and abs(x) <= sim.blowup):
            sim.diverge(t, f"agent {i}: u = {u:.6g}, x = {x:.6g}")
            return
        if abs(u) > self.max_abs_input:
            self.max_abs_input = abs(u)
        sim.dynamics.commit(i, t, u)
