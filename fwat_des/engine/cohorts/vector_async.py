"""The vector engine with unsynchronised clocks (offsets, jitter): the samples of a *window* of
time worked out together, level by level.

With offsets or jitter every agent samples at its own instants, so the cohort of an instant is
one agent and a per-instant numpy pass (:mod:`fwat_des.engine.cohorts.vector`) pays numpy's
per-call costs for each sample. But what a sample needs is known ahead: the sample instants come
from the agents' clocks, the network's part from the links' streams
(:mod:`fwat_des.engine.cohorts.network_async`), and sample (i, t) depends only on the samples
before t of i and of its neighbours (their states at t are closed forms from them, their messages
were sent by them) — and, for a zero-delay message sent at t itself, on the phase 1 of a
neighbour sampling at t too. So a window's samples are sorted into *levels*
(:mod:`fwat_des.engine.cohorts.levels`): each sample's level is above those of the samples it
depends on, and samples at one instant share a level. A level is then lived as one cohort
(:meth:`WindowCohorts._level`): phase 1 for all its members (each at its own instant, reading
states and messages as of that instant), then phase 2 — the life of one sample of
:mod:`fwat_des.engine.agent`, element-wise, the same operations in the same order.

A window (:meth:`WindowCohorts._window`) runs from the first sample after the previous one to the
next log row, topology switch or end of run (or fewer instants, for a large network), worked out
at its first sample's instant by the windows' own process (:meth:`WindowCohorts.windows`). The
agents' processes wait on one event, shared by all, that succeeds as each window ending at a
log row, switch or the end closes, as in a synchronous run they wait on one event an instant.
Nothing between reads a state. A sample that diverges ends the run at its instant: what the
window worked out after it is dropped, and the run stops there (at that instant's phase 2).

The order of samples at one instant is the per-agent engine's: that of their previous samples
(the order their processes asked for the instant's event), agent index for the first.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Generator
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from ...model.clock import NS_PER_S
from .levels import event_order, levels
from .network_async import WindowNetwork
from .vector import Cohorts

if TYPE_CHECKING:
    from simpy.events import Event

    from ...model.law_base import WindowLaw
    from ..clocks import Clocks
    from ..simulation import Simulation

_LATE = 2**62  # "no sample left"


class WindowCohorts(Cohorts):
    """The vector engine's cohorts for a run with offsets or jitter (a law with ``inputs_at``)."""

    #: samples worked out at a time, about (speed and memory only: a window never needs more
    #: than its own samples and the messages in flight)
    WINDOW_SAMPLES = 2**14

    n: int
    h: int
    jittered: bool
    nxt: np.ndarray
    rank: np.ndarray
    samples_before: int
    k_next: np.ndarray
    k_first: np.ndarray
    clocks: Clocks
    _finite_blowup: bool
    net: WindowNetwork
    wlaw: WindowLaw

    def __init__(self, sim: Simulation):
        super().__init__(sim)
        net = self.network
        assert isinstance(net, WindowNetwork), "partial_network: a WindowNetwork"
        self.net = net
        self.wlaw = cast("WindowLaw", sim.law)  # (windowed(): the law has inputs_at)
        n = sim.scenario.agents.n
        self.n = n
        self.h = sim.h_ns
        clocks: Clocks = sim.clocks
        self.clocks = clocks
        self.jittered = clocks.jittered
        if self.jittered:  # the windows read the instants too, and each agent's next sample
            clocks.read()
            self.k_next = np.zeros(n, dtype=np.int64)
            first = clocks.columns(0, 1)[:, 0]
        else:  # (each agent's instants are nxt + k·h)
            first = clocks.bases
        self.nxt = np.where(first <= sim.end_ns, first, _LATE)
        # the event order of each agent's last sample, as a number that grows with it (the
        # first samples' processes started in agent order)
        self.rank = np.arange(n, dtype=np.int64) - n
        self.samples_before = 0  # the samples of earlier windows
        self._link_rows: dict[int, tuple[np.ndarray, ...]] = {}
        self._levels: np.ndarray | None = None  # the last window's levels (levels())
        self._finite_blowup = math.isfinite(sim.blowup)
        self.closed: Event | None = sim.env.event()  # the window's close (windows())
        self._cut_short: bool = False  # the last window ended by its size, not a row or switch

    def partial_network(self, sc, pairs: np.ndarray, samples: int, width: int) -> WindowNetwork:
        return WindowNetwork(sc, pairs, samples, width=width)

    #: the agents' processes wait on the windows' closes (base.CohortAgent.run)
    windowed = True

    def windows(self) -> Generator[Event, Any, None]:
        """The windows, as a SimPy process: each worked out at its first sample's instant
        (priority SAMPLE: after a topology switch there, before its log row), then closed at a
        log row, switch or the end (the event the agents' processes wait on succeeds; the
        next one, or None after the last, follows)."""
        env, end = self.sim.env, self.sim.end_ns
        closed = self.closed
        assert closed is not None, "one windows process a run"
        while self.n:
            start = int(self.nxt.min())
            if start > end or self.sim.diverged_at is not None:
                break
            yield env.timeout(start - env.now)
            with np.errstate(all="ignore"):  # (overflow and NaN: divergence, not warnings)
                self._window(start)
            if self._cut_short:  # (by its size, at large n: a period takes several)
                continue
            self.closed = after = env.event()
            closed.succeed()
            closed = after
        self.closed = None
        closed.succeed()

    def guarded_at(self, t: np.ndarray, u: np.ndarray) -> np.ndarray:
        """:meth:`guarded`, each member at its own instant ``t``."""
        sim = self.sim
        if sim.freeze_ns <= t[-1]:  # (t in event order: increasing)
            u = np.where((t >= sim.freeze_ns).reshape(-1, *[1] * (u.ndim - 1)), 0.0, u)
        if sim.input_limit is not None:
            u = np.clip(u, -sim.input_limit, sim.input_limit)  # (0 stays 0)
        return u

    # the window ---------------------------------------------------------------------------
    def _end_of(self, start: int) -> int:
        sim, topo = self.sim, self.sim.topology
        k = bisect.bisect_left(sim.log_times, start)
        ends = [sim.end_ns, topo.segments[topo.segment_index(start)].stop_ns - 1]
        if k < len(sim.log_times):
            ends.append(sim.log_times[k])
        by_size = start + max(1, self.h * self.WINDOW_SAMPLES // max(self.n, 1)) - 1
        self._cut_short = by_size < min(ends)
        return min(by_size, *ends)

    def _instants(self, end: int) -> tuple[np.ndarray, np.ndarray]:
        """Every agent's samples up to ``end``, by agent then time: (agents, instants)."""
        nxt, h = self.nxt, self.h
        if not self.jittered:
            cnt = np.where(nxt <= end, (end - nxt) // h + 1, 0)
            a = np.repeat(np.arange(self.n, dtype=np.int64), cnt)
            k = np.arange(len(a), dtype=np.int64) - np.repeat(np.cumsum(cnt) - cnt, cnt)
            self.nxt = nxt + cnt * h
            return a, nxt[a] + k * h
        # (t_k ≥ base + k·h − jitter: no sample after k_last is due by ``end``)
        clocks, k_next = self.clocks, self.k_next
        k_last = (end - clocks.bases + clocks.jitter_ns) // h
        k0, k1 = int(k_next.min()), int(k_last.max()) + 1
        cols = clocks.columns(k0, max(k0, k1) + 1)  # (and each agent's next one)
        due = (np.arange(k0, k0 + cols.shape[1]) >= k_next[:, None]) & (cols <= end)
        cnt = due.sum(axis=1)
        self.k_first, self.k_next = k_next, k_next + cnt  # (each agent's first in the window)
        self.nxt = np.where(self.nxt <= end, cols[np.arange(self.n), self.k_next - k0], nxt)
        return np.repeat(np.arange(self.n, dtype=np.int64), cnt), cols[due]

    def _last_before(self, nb, T, span, a_ba, t_ba, head, cnt) -> np.ndarray:
        """Per sample (instants ``T``, event order) and neighbour slot (agents ``nb``): the
        neighbour's last sample in the window before the instant (its index by agent), −1 if
        none. Without jitter an agent's samples are its first one's + k·h: no search; with a
        jitter J below h/2, sample g of agent j lies within J of its nominal instant
        ``base_j + g·h`` (a clamp to t0 only moves it up to t0 ≤ base_j), so the nominal
        instants leave one sample in doubt, the first g whose ``base_j + g·h + J`` is not
        before the instant: one look at it."""
        h = self.h
        if not self.jittered:
            first = np.where(cnt > 0, t_ba[np.minimum(head, len(t_ba) - 1)], _LATE)
            k = (T[:, None] - first[nb] - 1) // h  # (the last k with first + k·h < T)
            return np.where(k >= 0, head[nb] + k, -1)
        J = self.clocks.jitter_ns
        if 2 * J < h:
            Tq = T[:, None]
            g = np.maximum(-((self.clocks.bases[nb] + J - Tq) // h), 0)  # ⌈(T − J − base)/h⌉
            local = g - self.k_first[nb]  # (its index among the agent's samples in the window)
            c = cnt[nb]
            inside = (local >= 0) & (local < c)
            at = head[nb] + np.clip(local, 0, np.maximum(c - 1, 0))
            before = inside & (t_ba[np.minimum(at, len(t_ba) - 1)] < Tq)
            last = np.clip(local, 0, c) - 1 + before
            return np.where(last >= 0, head[nb] + last, -1)
        start, end = span
        width = end - start + 1
        p = np.searchsorted(a_ba * width + (t_ba - start), nb * width + (T - start)[:, None]) - 1
        pc = np.maximum(p, 0)
        return np.where((p >= 0) & (a_ba[pc] == nb), p, -1)

    def _links(self, hood) -> tuple[np.ndarray, ...]:
        """A graph's links, sorted: their ids, senders, receivers, and the column of each in its
        sender's and in its receiver's neighbour row."""
        got = self._link_rows.get(id(hood))
        if got is None:
            rows, cols = np.nonzero(hood.ok)
            out = hood.out_link[rows, cols]
            by_out = np.argsort(out, kind="stable")
            into = hood.in_link[rows, cols]
            by_in = np.argsort(into, kind="stable")
            got = (out[by_out], rows[by_out], cols[by_out], rows[by_in], cols[by_in])
            self._link_rows[id(hood)] = got
        return got

    def _window(self, start: int) -> None:
        n = self.n
        end = self._end_of(start)
        a_ba, t_ba = self._instants(end)
        S = len(a_ba)
        if not S:
            return
        # by agent (ba): each agent's first sample and count, each sample's index among them
        cnt = np.bincount(a_ba, minlength=n)
        head = np.cumsum(cnt) - cnt
        k_ba = np.arange(S, dtype=np.int64) - head[a_ba]
        first = k_ba == 0
        up = np.maximum(np.arange(S) - 1, 0)  # (the previous sample, where not first)
        ev, pos = event_order(t_ba, first, up, self.rank[a_ba], self.samples_before)
        # each neighbour's last sample before each sample's instant (−1: before the window)
        hood = self.hood(start)
        a, T = a_ba[ev], t_ba[ev]
        prev = np.where(first, -1, pos[up])[ev]
        nb = hood.nb.take(a, axis=0)  # (take: the rows, as indexing gives them, faster)
        last = self._last_before(nb, T, (start, end), a_ba, t_ba, head, cnt)
        dep = np.where(last >= 0, pos[last], -1)
        # levels; from here on, samples are numbered in level order (``lv``: event → level)
        order, bounds, self._levels = levels(T, prev, dep, self._levels)
        lv = np.empty(S, dtype=np.int64)
        lv[order] = np.arange(S)
        own = np.where(prev >= 0, n + lv[np.maximum(prev, 0)], a)[order]
        a, T = a[order], T[order]
        around = np.where(dep >= 0, n + lv[np.maximum(dep, 0)], nb).take(order, axis=0)
        w = _Window(a, T, own, hood.ok.take(a, axis=0), hood.deg[a])
        w.nb = nb.take(order, axis=0)
        if not self.by_messages:  # (the agents of ``both``'s columns: itself, its neighbours)
            w.who = np.concatenate([a[:, None], w.nb], axis=1)
        # the anchors: the agents' at the window's start, then each sample's (at its instant),
        # and the closed forms' elapsed times, known ahead: own state, neighbours' states
        w.AT = AT = np.concatenate([self._anchor_times(), T])
        if self.by_messages:  # (the neighbours' states come in messages)
            w.since_own = (T - AT[own]) / NS_PER_S
        else:  # own anchor and the neighbours' side by side: one closed form for all
            w.both = np.concatenate([own[:, None], around], axis=1)
            w.since_both = (T[:, None] - AT.take(w.both)) / NS_PER_S
            w.since_own = w.since_both[:, 0]
        self._anchors(w)
        lv_ba = lv[pos]  # each sample's level position, by agent
        msgs = None
        if self.sends:
            net = self.net
            links, src, out_col, dst, in_col = self._links(hood)
            count = cnt[src]
            mstart = np.cumsum(count) - count
            mba = np.repeat(head[src] - mstart, count) + np.arange(int(count.sum()))
            net.send((start, end, S), links, mstart, count, t_ba[mba], lv_ba[mba])
            msgs = (mba, np.repeat(out_col, count))
            if hood.dmax:
                rcount = cnt[dst]
                rstart = np.cumsum(rcount) - rcount
                rba = np.repeat(head[dst] - rstart, rcount) + np.arange(int(rcount.sum()))
                rlink, at = np.repeat(links, rcount), t_ba[rba]
                cell = (lv_ba[rba], np.repeat(in_col, rcount))
                if self.law.sends:
                    w.reads2 = self._reads(net, rlink, at, cell, w.ok.shape, inclusive=True)
                if self.by_messages:
                    w.reads1 = self._reads(net, rlink, at, cell, w.ok.shape, inclusive=False)
        for c0, c1 in zip(bounds[:-1], bounds[1:], strict=True):
            self._level(c0, c1, w)
        w.good = self._verdicts(w)  # (a sample's state and input are final once it has run)
        self._close(w, end, (a_ba, t_ba, k_ba, head, cnt, lv_ba, pos), order, msgs)

    # the dynamics' part (single integrators here; vector2_async: second order) --------------
    def _anchor_times(self) -> np.ndarray:
        return self.dyn.t

    def _anchors(self, w: _Window) -> None:
        """The anchors' states (agents, then samples) and the samples' inputs."""
        S, dyn = len(w.T), self.dyn
        w.AX, w.AU = np.concatenate([dyn.x, np.empty(S)]), np.concatenate([dyn.u, np.empty(S)])

    def _commit(self, w: _Window, agents: np.ndarray, at: np.ndarray) -> None:
        """``agents`` re-anchor at their samples ``at`` (level positions)."""
        n, dyn = self.n, self.dyn
        dyn.x[agents], dyn.u[agents], dyn.t[agents] = w.AX[n + at], w.AU[n + at], w.AT[n + at]

    def _diverged(self, w: _Window, b: int) -> tuple:
        """``Simulation.diverge_agent``'s arguments after the instant, for sample ``b``."""
        n, A = self.n, int(w.own[b])
        return float(w.AX[n + b]), float(w.U[b]), float(w.AU[A]), int(w.AT[A])

    def _sizes(self, w: _Window) -> np.ndarray:
        """Each sample's largest input magnitude."""
        return np.abs(w.U)

    def _reads(self, net, links, at, cell, shape, *, inclusive: bool):
        """Per (sample, neighbour slot): the held payload's index and whether it is usable."""
        src, usable = net.held(links, at, inclusive=inclusive)
        full_src = np.full(shape, net.pay.shape[1] - 1, dtype=np.int64)
        full_ok = np.zeros(shape, dtype=bool)
        full_src[cell], full_ok[cell] = src, usable
        return full_src, full_ok

    def _sensed(self, w: _Window, c0: int, c1: int) -> np.ndarray:
        """The level's slots it senses: its neighbours (by messages: those with a usable one)."""
        ok = w.ok[c0:c1]
        if self.by_messages and ok.shape[1]:
            assert w.reads1 is not None
            ok = ok & w.reads1[1][c0:c1]
        return ok

    def _level(self, c0: int, c1: int, w: _Window) -> None:
        """One level's samples (level positions ``c0:c1``, in event order): phase 1, then
        phase 2 — :meth:`Cohorts._step`'s operations, each member at its own instant."""
        a, T, own, ok_all, deg, reads1, reads2 = w.head()
        AX, AU = w.AX, w.AU
        net, law = self.net, self.wlaw
        n = self.n
        M, t = a[c0:c1], T[c0:c1]
        ok = self._sensed(w, c0, c1)
        m, k = ok.shape
        # phase 1: sense ---------------------------------------------------------------
        if self.by_messages:
            A = own[c0:c1]
            xi = AX[A] + AU[A] * w.since_own[c0:c1]
            if k:
                assert reads1 is not None
                rel = net.pay[0][reads1[0][c0:c1]] - xi[:, None]
            else:
                rel = np.zeros((m, 0))
            count = ok.sum(axis=1)
        else:  # own state and the neighbours' (closed forms), then the relative states
            C = w.both[c0:c1]
            X = AX[C] + AU[C] * w.since_both[c0:c1]
            xi = X[:, 0]
            rel = X[:, 1:] - xi[:, None]
            count = deg[c0:c1]
        s, es, more = self.summed(rel, ok, M, count)
        if self.sends:  # the payloads of this level's messages
            base = net.base
            net.pay[0][base + c0 : base + c1] = xi
            net.pay[1][base + c0 : base + c1] = es if es is not None else 0.0
        # phase 2: read what is held, compute, hold ---------------------------------------
        if reads2 is not None:
            rok = ok_all[c0:c1] & reads2[1][c0:c1]
            esj = net.pay[1][reads2[0][c0:c1]]
        else:
            rok, esj = np.zeros((m, 0), dtype=bool), np.zeros((m, 0))
        w.U[c0:c1] = self.guarded_at(t, law.inputs_at(t, s, es, count, rok, esj, **more))
        AX[n + c0 : n + c1], AU[n + c0 : n + c1] = xi, w.U[c0:c1]

    def _verdicts(self, w: _Window) -> np.ndarray:
        """Each sample's verdict: its input finite, its state finite and within ``log.blowup``."""
        xi = w.AX[self.n :]
        fine = np.isfinite(w.U) & (np.abs(xi) <= self.sim.blowup)  # (NaN fails ≤)
        return fine if self._finite_blowup else fine & np.isfinite(xi)

    def _close(self, w: _Window, end: int, by_agent, order: np.ndarray, msgs) -> None:
        """The window's end: the samples up to a divergence (if one) committed, their messages
        logged, the arrivals up to the end (or divergence) settled (``order``: event order)."""
        a, T, good = w.a, w.T, w.good
        a_ba, t_ba, k_ba, head, cnt, lv_ba, pos = by_agent
        sim = self.sim
        stop = None
        has = cnt > 0
        # each agent's last sample that ran and last that was kept (by agent; head − 1: none)
        ran_last = kept_last = head + cnt - 1
        kept_ba = None
        if not good.all():
            bad = np.flatnonzero(~good)
            b = int(bad[np.argmin(order[bad])])  # (the first in event order: the earliest)
            stop = int(T[b])
            kept_ba = (t_ba < stop) | ((t_ba == stop) & good[lv_ba])
            kept_last = _last_true(kept_ba, head, cnt)
            ran_last = _last_true(t_ba <= stop, head, cnt)
            i, args = int(a[b]), self._diverged(w, b)
            sim.phase2(stop).callbacks.append(lambda _ev: sim.diverge_agent(stop, i, *args))
        if msgs is not None:
            mba, out_col = msgs
            seq = self.seq[a_ba[mba]] + k_ba[mba]

            def send_order(sent_by):
                sel = slice(None) if sent_by is None else t_ba[mba] <= sent_by
                return np.lexsort((out_col[sel], pos[mba[sel]]))

            self.net.close(stop, end if stop is None else stop, seq, send_order)
        # each agent's last kept sample becomes its anchor, its last sample its rank
        self.seq += np.where(has, ran_last - head + 1, 0)
        sizes = self._sizes(w)[lv_ba]
        if kept_ba is not None:
            sizes = np.where(kept_ba, sizes, 0.0)
        ag = np.flatnonzero(has)
        self.max_abs[ag] = np.maximum(self.max_abs[ag], np.maximum.reduceat(sizes, head[ag]))
        kept = np.flatnonzero(has & (kept_last >= head))
        self._commit(w, kept, lv_ba[kept_last[kept]])
        ran = np.flatnonzero(has & (ran_last >= head))
        self.rank[ran] = self.samples_before + pos[ran_last[ran]]
        self.samples_before += len(T)


class _Window:
    """A window's samples in level order: agent, instant, the anchor of its own state (index
    into the anchors: agents, then samples; sensing exactly, ``both``: its own, then each
    neighbour's), its neighbour slots and degree, its reads (held payload index, usable)
    before and at its instant, and what the dynamics keep (anchors, elapsed times, inputs,
    verdicts)."""

    def __init__(self, a, T, own, ok, deg):
        self.a, self.T, self.own, self.ok, self.deg = a, T, own, ok, deg
        self.reads1: tuple[np.ndarray, np.ndarray] | None = None
        self.reads2: tuple[np.ndarray, np.ndarray] | None = None
        self.U: np.ndarray = np.empty(len(T))
        self.good = np.ones(len(T), dtype=bool)
        self.AX, self.AU = np.empty(0), np.empty(0)
        self.since_own: np.ndarray = np.empty(0)  # the time since each sample's own anchor
        self.AT = np.empty(0, dtype=np.int64)
        # (exact sensing) the own anchor, then each neighbour slot's, and their elapsed times
        self.both = np.empty((0, 0), dtype=np.int64)
        self.since_both = np.empty((0, 0))
        self.nb = np.empty((0, 0), dtype=np.int64)  # each neighbour slot's agent
        self.who = np.empty((0, 0), dtype=np.int64)  # ``both``'s agents: itself, then ``nb``
        # (second order: velocities, tracking errors, the agents' offsets x*)
        self.AV, self.E = np.empty(0), np.empty(0)
        self.offsets: np.ndarray = np.empty(0)
        self.offsets_zero = False

    def head(self) -> tuple:
        return self.a, self.T, self.own, self.ok, self.deg, self.reads1, self.reads2


def _last_true(mask: np.ndarray, head: np.ndarray, cnt: np.ndarray) -> np.ndarray:
    """Per agent (samples by agent, time order): the index of its last sample where ``mask``
    holds (``head − 1`` if none: below its first)."""
    idx = np.where(mask, np.arange(len(mask)), -1)
    has = cnt > 0
    out = head - 1
    got = np.maximum.reduceat(idx, head[has]) if has.any() else idx[:0]
    out[has] = np.maximum(got, head[has] - 1)
    return out
