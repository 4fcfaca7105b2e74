"""The scalar engine: the samples of one instant, of every agent sampling at it, in one pass
of plain Python float math — the vector engine's cohorts for networks too small for numpy.

Agents are SimPy processes here too (:class:`fwat_des.engine.cohorts.base.CohortAgent`): each keeps
its own clock and joins its instant's cohort. The cohort then lives :mod:`fwat_des.engine.agent`'s
two phases for its members, single integrators with any first-order law
(:meth:`ScalarCohorts.step`):

1. *phase 1*, member by member in join order (the order of the per-agent engine's sample
   events): its state and its neighbours' (closed forms, the same expression as
   :meth:`fwat_des.model.dynamics.SingleIntegrator.value`), the relative measurements (exact, with
   noise, or from messages that arrived before t) and their sum s_i, and its broadcast
   (``network.broadcast``: in a synchronous run the network worked out ahead,
   :class:`fwat_des.engine.cohorts.schedule_fronts.ScheduledNetwork`; with offsets or jitter the
   per-agent engine's, :class:`fwat_des.engine.network.Network`: the same calls);
2. *phase 2*, member by member in the same order: the freshest message held from each
   neighbour (arrivals up to t, zero-delay messages of this instant included), ``Law.input``,
   the guards, the divergence check and the commit.

The numbers are the per-agent engine's, bit for bit (``tests/test_engines.py``): the same
operations in the same order, without the second process resume per agent-sample and the method
calls around each measurement. For ``fwat`` with exact sensing in a synchronous run (the
paper's law as the shipped scenarios run it) :meth:`ScalarCohorts.step_fwat` does the same in
one pass per phase, with no list per agent.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

from ...model.clock import NS_PER_S
from ...model.dynamics import SingleIntegrator
from ...model.laws import EXP_MAX, FwAT
from ..agent import noise_draws
from ..network import Network
from .banks import directed_link_keys
from .base import Joining
from .schedule_fronts import ScheduledNetwork

if TYPE_CHECKING:
    from ..simulation import Simulation


class ScalarCohorts(Joining):
    """The scalar engine's shared state and the step of one instant."""

    def __init__(self, sim: Simulation):
        sc = sim.scenario
        self.sim = sim
        n = sc.agents.n
        self.n = n
        # a synchronous run's network is worked out ahead (fwat_des.engine.cohorts.schedule); a
        # partial cohort's (offsets, jitter) message by message (fwat_des.engine.network)
        self.law = sim.law
        self.by_messages = sc.sensing.mode == "messages"
        self.sends = self.law.sends or self.by_messages
        self.network: ScheduledNetwork | Network
        scheduled = None
        if sim.synchronous:
            scheduled = ScheduledNetwork(
                sc, sim.topology, sim.t0_ns, sim.h_ns, sim.end_ns, sends=self.sends
            )
            self.network = scheduled
        else:
            self.network = Network(sc, directed_link_keys(sim.topology))
        self.noise = sc.sensing.noise
        self.noise_draws = [noise_draws(sc, i) for i in range(n)] if self.noise > 0 else None
        self.seq = [0] * n
        self.max_abs = [0.0] * n
        self.init_joining(n)
        # the paper's law with exact sensing in a synchronous run: one pass per phase
        if (
            type(self.law) is FwAT
            and scheduled is not None  # (a synchronous run)
            and not self.by_messages
            and self.noise_draws is None
            and math.isinf(sc.network.max_age)
        ):
            self._scheduled = scheduled
            # an ideal network's receivers hold each neighbour's message of the instant at its
            # phase 2: step_fwat reads it from the senders' payloads, not from held ones
            scheduled.track_held = not scheduled.ideal
            # this run's step, bound once: no dispatch per instant (mypy refuses assigning
            # to a method, which is what is meant here)
            self.step = self.step_fwat  # type: ignore[method-assign]

    def dynamics(self, initial, t0_ns: int) -> SingleIntegrator:
        self.dyn = SingleIntegrator(initial, t0_ns)
        return self.dyn

    def step(self, t: int, members: Sequence[int]) -> None:
        sim, net, law = self.sim, self.network, self.law
        adj = sim.topology.neighbours(t)
        dyn = self.dyn
        x, u, tk = dyn.x, dyn.u, dyn.t
        xt: list[float] | _States
        if len(members) == self.n:
            xt = [x[j] + u[j] * ((t - tk[j]) / NS_PER_S) for j in range(self.n)]
        else:  # a partial cohort (offsets, jitter): the states it reads, as it reads them
            xt = _States(x, u, tk, t)
        # phase 1: sense and send, member by member (each member's reads come before any
        # member's sends: they see arrivals strictly before t, and no message sent at t is one)
        if self.by_messages:
            held_x = net.held_many(members, adj, t, inclusive=False, field=1)
            rels = [[xj - xt[i] for xj in h] for i, h in zip(members, held_x, strict=True)]
        else:
            rels = []
            for i in members:
                xi = xt[i]
                rels.append([xt[j] - xi for j in adj[i]])
        if self.noise_draws is not None:
            noise = self.noise
            for k, i in enumerate(members):
                draw = self.noise_draws[i].next
                rels[k] = [r + noise * draw() for r in rels[k]]
        sums = []
        for rel in rels:
            s = 0.0
            for r in rel:
                s += r
            sums.append(s)
        if self.sends:
            net.broadcast_many(
                members, adj, self.seq, t, [(s, xt[i]) for i, s in zip(members, sums, strict=True)]
            )
        seq = self.seq
        for i in members:
            seq[i] += 1
        # phase 2: read what is held, compute, hold ---------------------------------------
        if law.sends:
            received = net.held_many(members, adj, t, field=0)  # the neighbours' s_j
        else:
            received = [[]] * len(members)
        try:
            us = law.input_many(t, sums, rels, received)
        except (OverflowError, ZeroDivisionError):  # find whose, and give it NaN
            us = [
                _input_or_nan(law, t, s, r, rc)
                for s, r, rc in zip(sums, rels, received, strict=True)
            ]
        us = sim.guarded_many(t, us)
        isfinite, blowup, max_abs = math.isfinite, sim.blowup, self.max_abs
        for i, ui in zip(members, us, strict=True):
            xi = xt[i]
            if not (isfinite(ui) and isfinite(xi) and abs(xi) <= blowup):
                sim.diverge_agent(t, i, xi, ui, u[i], tk[i])
                continue
            if abs(ui) > max_abs[i]:
                max_abs[i] = abs(ui)
            x[i] = xi  # SingleIntegrator.commit, with the state at t already in hand
            tk[i] = t
            u[i] = ui

    def step_fwat(self, t: int, members: Sequence[int]) -> None:
        """:meth:`step` for ``fwat`` with exact, noiseless sensing in a synchronous run (every
        agent a member; no ``max_age``): the same operations on the same numbers, with the
        loops of :meth:`step`, ``FwAT.input`` and ``Simulation.guarded`` fused into one pass per
        phase. A message's payload is e^{s_i} alone (the one number its receivers read of
        it), computed once by its sender as their ``exp(s_j)`` would be; nothing in it can
        raise; the instant's payloads are stored at once. On an ideal network (zero delays,
        no loss, no outage) each receiver holds its neighbours' messages of the instant at
        phase 2, so it reads them from the senders' payloads themselves. (``seq`` is not
        counted: the scheduled network numbers a message by its instant.)"""
        sim, law = self.sim, self.law
        adj = sim.topology.neighbours(t)
        dyn = self.dyn
        x, u, tk = dyn.x, dyn.u, dyn.t
        net = self._scheduled
        # phase 1: sense (exact), send e^{s_i} ----------------------------------------------
        pay, cur = net.sending(t)
        xt = [x[j] + u[j] * ((t - tk[j]) / NS_PER_S) for j in members]
        exp, inf = math.exp, math.inf
        es = []
        for i in members:
            xi = xt[i]
            s = 0.0
            for j in adj[i]:
                s += xt[j] - xi
            es.append(exp(s) if s < EXP_MAX else inf)  # laws.exp, inline
        pay[cur : cur + self.n] = es
        # phase 2: u_i = g Σ (e^{s_i} − e^{s_j}) over the messages held, guards, checks --------
        if net.ideal:  # (the payloads just sent are the ones held now: read them there)
            held, ins = es, adj
        else:
            held, ins = net.holding(adj, t)
        frozen = t >= law.tf_ns or t >= sim.freeze_ns
        g = 0.0 if frozen else law.gain(t)
        limit = sim.input_limit
        max_abs = self.max_abs
        bound = sim.blowup  # (finite, so NaN and ±inf fail −bound ≤ x ≤ bound too)
        for i in members:
            ui = 0.0
            if not frozen:
                ei = es[i]
                total = 0.0
                heard = False
                for link in ins[i]:
                    ej = held[link]
                    if ej is not None:
                        total += ei - ej
                        heard = True
                if heard:
                    ui = g * total
                    if limit is not None and ui == ui:  # (NaN stays NaN)
                        ui = min(max(ui, -limit), limit)
            xi = xt[i]
            if not (-inf < ui < inf and -bound <= xi <= bound):
                sim.diverge_agent(t, i, xi, ui, u[i], tk[i])
                continue
            size = ui if ui > 0.0 else -ui  # abs(ui), inline
            if size > max_abs[i]:
                max_abs[i] = size
            x[i] = xi
            tk[i] = t
            u[i] = ui


def _input_or_nan(law, t: int, s: float, rel: list[float], received: list[float]) -> float:
    try:
        return law.input(t, s, rel, received)
    except (OverflowError, ZeroDivisionError):
        return math.nan


class _States(dict[int, float]):
    """Agent j's state at ``t`` on first reading ``[j]``."""

    def __init__(self, x: list[float], u: list[float], tk: list[int], t: int):
        super().__init__()
        self.x, self.u, self.tk, self.t = x, u, tk, t

    def __missing__(self, j: int) -> float:
        v = self[j] = self.x[j] + self.u[j] * ((self.t - self.tk[j]) / NS_PER_S)
        return v
