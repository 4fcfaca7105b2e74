"""The vector engine: the samples of one instant, of every agent sampling at it, in one pass.

Agents are SimPy processes here too (:class:`CohortAgent`): each keeps its own clock (offsets,
jitter, :func:`fwat_des.engine.agent.sample_times`) and, at each of its sample instants, joins that
instant's *cohort*. The life of one sample — :mod:`fwat_des.engine.agent`'s two phases — is then
lived by all members together, at the instant's phase-2 event (in a synchronous run, when
agent n − 1 wakes at the instant's sample event: :class:`Joining`), as numpy operations over them
(:meth:`Cohorts.step`):

1. *phase 1*: every member's state and its neighbours' (lazy closed forms,
   :class:`~fwat_des.model.dynamics.SingleIntegratorArrays`); the relative measurements (exact, with
   noise, or from messages that arrived before t) and their sums s_i, added neighbour by
   neighbour in neighbour order as ``agent.py`` adds them; the messages, in the order the
   per-agent engine sends them (``network.broadcast``:
   :class:`~fwat_des.engine.cohorts.schedule_fronts.ScheduledVectorNetwork` in a synchronous run,
   :class:`~fwat_des.engine.cohorts.network_vec.VectorNetwork` with offsets or jitter);
2. the arrivals due at t, zero-delay messages of this instant included (``network.deliver``);
3. *phase 2*: the law for all members (``Law.inputs``), the guards, the divergence check,
   and the commit of the held inputs.

Doing every member's phase 1 at the phase-2 event changes nothing: phase 1 reads states at t
(closed forms, order-free) and messages that arrived strictly before t, and nothing between
the sample events (priority 1) and the phase-2 event (priority 2) of one instant changes
either. The numbers are the per-agent engine's, bit for bit (``tests/test_engines.py`` runs
both on the same scenarios); only the cost differs: a few dozen numpy operations per instant
instead of a few Python calls per message.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import cached_property
from typing import TYPE_CHECKING, cast

import numpy as np

from ...model.dynamics import SingleIntegratorArrays
from ...model.law_base import in_order_totals
from ...model.laws import exps
from ...model.streams import StreamBank
from .banks import bank_block, degrees, directed_pairs, neighbour_pairs
from .base import Joining
from .network_vec import VectorNetwork
from .schedule_fronts import ScheduledVectorNetwork

if TYPE_CHECKING:
    from ...model.laws import VectorLaw
    from ..simulation import Simulation


class _Neighbourhood:
    """One graph's neighbour lists as padded arrays (agents × max degree): ``nb`` (a pad is
    the agent itself, so a pad's exact relative state is 0), ``ok`` (real neighbours), the
    links out of and into each agent, and the send order (agent, then neighbour)."""

    def __init__(self, adj: Sequence[list[int]], net: VectorNetwork | ScheduledVectorNetwork):
        n = len(adj)
        self.n = n
        self.deg = degrees(adj)
        self.dmax = k = int(self.deg.max()) if n else 0
        self.nb = np.repeat(np.arange(n, dtype=np.int64)[:, None], k, axis=1)
        self.in_link = np.full((n, k), -1, dtype=np.int64)
        # each agent's neighbours in its row, in their order (column c: its c-th neighbour)
        src, dst = neighbour_pairs(adj)
        col = self._columns()
        self.nb[src, col] = dst
        self.in_link[src, col] = net.index.require(dst, src)
        self.ok = np.arange(k)[None, :] < self.deg[:, None]
        self._all = np.arange(n, dtype=np.int64)
        # every agent's sends (np.nonzero(ok)'s order: agent, then neighbour): their senders
        # and links
        self._full = _Members(self, None, src, net.index.require(src, dst))

    def _columns(self) -> np.ndarray:
        """Each send's column in its sender's row (the c-th neighbour's: c), in send order."""
        deg = self.deg
        return np.arange(int(deg.sum()), dtype=np.int64) - np.repeat(np.cumsum(deg) - deg, deg)

    @cached_property
    def out_link(self) -> np.ndarray:
        """The links out of each agent (agents × max degree, −1 in the pads): for cohorts of
        some agents only (the whole cohort's are its send order's)."""
        full = self._full
        out = np.full(self.nb.shape, -1, dtype=np.int64)
        out[full.send_row, self._columns()] = full.send_link
        return out

    def of(self, members: np.ndarray) -> _Members:
        """The arrays restricted to ``members`` (in their order)."""
        if len(members) == self.n and np.array_equal(members, self._all):
            return self._full
        return _Members(self, members)


class _Members:
    """A cohort's rows of a :class:`_Neighbourhood` (the whole arrays for every agent)."""

    def __init__(self, hood: _Neighbourhood, M: np.ndarray | None, send_row=None, send_link=None):
        """``M``: the members (None: every agent, whose sends ``send_row``, ``send_link``
        are given)."""

        def rows(a: np.ndarray) -> np.ndarray:
            return a if M is None else a[M]

        self.nb, self.ok, self.deg = rows(hood.nb), rows(hood.ok), rows(hood.deg)
        self.in_link = rows(hood.in_link)
        if M is None:
            self.send_row, self.send_link = send_row, send_link
        else:
            self.send_row, send_col = np.nonzero(self.ok)  # member order, then neighbour order
            self.send_link = hood.out_link[M][self.send_row, send_col]


class Cohorts(Joining):
    """The vector engine's shared state and the step of one instant."""

    def __init__(self, sim: Simulation):
        sc = sim.scenario
        self.sim = sim
        n = sc.agents.n
        topo = sim.topology
        h = sim.h_ns
        samples = (sim.end_ns - sim.t0_ns) // h + 2
        self.law = cast("VectorLaw", sim.law)  # (choose_engine: vector_runs(law))
        self.by_messages = sc.sensing.mode == "messages"
        self.sends = self.law.sends or self.by_messages
        # a synchronous run's network is worked out ahead (fwat_des.engine.cohorts.schedule); a
        # partial cohort's (offsets, jitter) instant by instant
        # (fwat_des.engine.cohorts.network_vec)
        self.network: ScheduledVectorNetwork | VectorNetwork
        width = self.payload_width()
        if sim.synchronous:
            self.network = ScheduledVectorNetwork(
                sc, topo, sim.t0_ns, h, sim.end_ns, sends=self.sends, width=width
            )
        else:
            self.network = self.partial_network(sc, directed_pairs(topo), samples, width)
        self.noise = sc.sensing.noise
        self.noise_bank = None
        if self.noise > 0:
            dmax = max(topo.max_degree(), 1) * self.draws_per_neighbour()
            block = max(bank_block(n, samples * dmax), dmax)
            ids = np.arange(n).reshape(n, 1)
            self.noise_bank = StreamBank(
                sc.seed, "noise", ids, lambda r, out: r.standard_normal(out=out), block
            )
        self.seq = np.zeros(n, dtype=np.int64)
        self.max_abs = np.zeros(n)
        self._hoods: dict[int, _Neighbourhood] = {}
        self._everyone = np.arange(n, dtype=np.int64)
        self.init_joining(n)

    def partial_network(self, sc, pairs: np.ndarray, samples: int, width: int):
        """The network of a run with offsets or jitter: messages instant by instant."""
        return VectorNetwork(sc, pairs, samples, width=width)

    def noisy(self, rel: np.ndarray, ok: np.ndarray, M: np.ndarray, count: np.ndarray):
        """``rel`` (members × neighbour slots) with each member's next sensing-noise draws
        added to its ``count`` measurements, in slot order (the slots ``ok`` with sensing by
        messages)."""
        if self.noise_bank is None or not rel.shape[1] or count.max() <= 0:
            return rel
        m, k = rel.shape
        draws = self.noise_bank.take(M, count)
        col = np.cumsum(ok, axis=1) - 1 if self.by_messages else np.arange(k)[None, :]
        col = np.clip(np.broadcast_to(col, (m, k)), 0, draws.shape[1] - 1)
        return rel + self.noise * np.take_along_axis(draws, col, axis=1)

    def summed(self, rel: np.ndarray, ok: np.ndarray, M: np.ndarray, count: np.ndarray):
        """Phase 1's sums ``s`` (with noise, pads and unusable slots 0) and e^s (None if the
        law does not use it), from the members' relative measurements ``rel``; and what the
        law reads besides: for a law that ``uses_rel``, the measurements themselves (0.0 in a
        slot without one) and which slots hold one (``Law.inputs``' keywords)."""
        exact_pads = not self.by_messages and self.noise_bank is None
        rel = self.noisy(rel, ok, M, count)
        if not (exact_pads and np.isfinite(rel).all()):
            rel = np.where(ok, rel, 0.0)
        s = in_order_totals(rel.T)  # (each row's terms in neighbour order, as agent.py)
        law = self.law
        more = {"rel": rel, "measured": ok} if law.uses_rel else {}
        return s, (exps(s) if law.uses_exp else None), more

    def guarded(self, t_ns: int, u: np.ndarray) -> np.ndarray:
        """The guards after the law (:meth:`Simulation.guarded`, element-wise):
        ``freeze_before``, then ``input_limit``."""
        sim = self.sim
        if t_ns >= sim.freeze_ns:
            return np.zeros_like(u)
        if sim.input_limit is not None:
            return np.clip(u, -sim.input_limit, sim.input_limit)
        return u

    def payload_width(self) -> int:
        """A message's payload columns: the sender's state x and e^s."""
        return 2

    def draws_per_neighbour(self) -> int:
        """Sensing-noise draws per sensed neighbour and sample: one."""
        return 1

    def dynamics(self, initial, t0_ns: int) -> SingleIntegratorArrays:
        self.dyn = SingleIntegratorArrays(initial, t0_ns)
        return self.dyn

    def hood(self, t_ns: int) -> _Neighbourhood:
        adj = self.sim.topology.links(t_ns)
        hood = self._hoods.get(id(adj))
        if hood is None:
            hood = self._hoods[id(adj)] = _Neighbourhood(adj, self.network)
        return hood

    def step(self, t_ns: int, members: Sequence[int]) -> None:
        if members is self.everyone:
            M = self._everyone
        else:
            M = np.fromiter(members, dtype=np.int64)
        # overflow and NaN are results here (reported as divergence), not warnings
        with np.errstate(all="ignore"):
            self._step(t_ns, M)

    def _step(self, t: int, M: np.ndarray) -> None:
        sim, net, law = self.sim, self.network, self.law
        net.begin(t)
        hood = self.hood(t)
        g = hood.of(M)
        m, k = len(M), hood.dmax
        # (everyone: a slice, not an index array — the same elements, cheaper to take)
        at = slice(None) if M is self._everyone else M
        xt = self.dyn.values(t)
        xi = xt[at]
        # phase 1: sense ---------------------------------------------------------------
        if self.by_messages:
            net.deliver(t, inclusive=False)
            ok = g.ok & net.usable(g.in_link, t) if k else g.ok
            rel = net.held_pay[0][g.in_link] - xi[:, None] if k else np.zeros((m, 0))
            count = ok.sum(axis=1)
        else:
            ok = g.ok
            rel = xt[g.nb] - xi[:, None]
            count = g.deg
        s, es, more = self.summed(rel, ok, M, count)
        # phase 1: send ----------------------------------------------------------------
        if self.sends and len(g.send_row):
            e = es if es is not None else np.zeros(m)
            net.broadcast_from(g.send_row, g.send_link, self.seq[at], t, (xi, e))
        self.seq[at] += 1
        # phase 2: read what is held, compute, hold ---------------------------------------
        if law.sends and k:
            net.deliver(t, inclusive=True)
            rok = g.ok & net.usable(g.in_link, t)
            esj = net.held_pay[1][g.in_link]
        else:
            rok, esj = np.zeros((m, 0), dtype=bool), np.zeros((m, 0))
        u = self.guarded(t, law.inputs(t, s, es, count, rok, esj, **more))
        # (blowup is finite: NaN and ±inf states fail |x| ≤ blowup too)
        good = np.isfinite(u) & (np.abs(xi) <= sim.blowup)
        if not good.all():
            b = int(np.argmin(good))
            i = int(M[b])
            sim.diverge_agent(t, i, float(xi[b]), float(u[b]), self.dyn.u[i], int(self.dyn.t[i]))
            at, u, xi = M[good], u[good], xi[good]
        self.max_abs[at] = np.maximum(self.max_abs[at], np.abs(u))
        self.dyn.commit_many(at, t, xi, u)
