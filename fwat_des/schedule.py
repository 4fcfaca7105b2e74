"""The network of a synchronous run, worked out ahead in numpy, a block of instants at a time.

In a synchronous run (no offsets, no jitter) every agent samples at t0 + k·h, and every agent
with neighbours sends to each of them at every instant. Everything the network does with those
messages — their fates, when they arrive, which are delivered and which stale, which one each
receiver holds at each read — depends on the sample instants, the topology schedule and the
links' streams, never on the agents' states. Only the payloads do. So this module computes the
network's part for a block of instants at once (:meth:`ScheduledNetwork._block`), and the
scalar engine's cohort step (:mod:`fwat_des.scalar`) only moves payloads:

* a **broadcast** stores the sender's payload for the instant (one payload for all its links);
* a **read** (:meth:`ScheduledNetwork.held_all`) first applies the block's *hold changes* due
  by then ("link ℓ now holds the message sent at instant k"), then returns the held payloads.

The semantics are :mod:`fwat_des.network`'s, message by message (read its docstring first);
``tests/test_engines.py`` holds the two to the same tables, bit for bit:

1. **send**: each link draws its messages' fates (delay, loss) from its own streams, in send
   order: the block's draws are the stream's next ones (:class:`fwat_des.network.Link`'s
   models, :meth:`~fwat_des.network.Network.link`); a message sent in an outage is lost.
   A block's messages are logged in send order (instant, sender, neighbour) as it is worked out.
2. **arrival**: per link in arrival order (ties by send time), a message newer by send time than
   all delivered before is ``delivered`` and becomes the held one, else ``stale``. A message
   arriving strictly between two instants is seen by both phases of the next; one arriving at
   an instant only by its phase 2. Arrivals after a block's last instant wait for the next.
3. **link removed** (:meth:`ScheduledNetwork.remove_edges`, between blocks: a block never
   crosses a topology switch): arrivals before the removal are delivered, the receiver forgets
   the held message, what is in flight is dropped (``link_down``) or left to arrive.
4. **end of run** (:meth:`ScheduledNetwork.finish`): a run that stops early (divergence) never
   sent the block's later messages, and its messages arriving after the stop are in flight.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .clock import to_ns
from .network import DELIVERED, IN_FLIGHT, LINK_DOWN, LOST, STALE, Network, message_counts
from .network_vec import VectorMessageLog, arrival_order

_NEVER = -(2**62)
_EMPTY = np.zeros(0, dtype=np.int64)


class ScheduledNetwork:
    """The network of a synchronous run: links numbered as they first carry a message, their
    messages in flight as arrays, and what the current block's reads will find."""

    #: messages worked out at a time, about (a block has 16 to 1024 instants; fewer at a
    #: topology switch and at the end)
    BLOCK_MESSAGES = 2**18

    def __init__(self, sc, topology, t0_ns: int, h_ns: int, end_ns: int):
        self.topology = topology
        self.t0, self.h = t0_ns, h_ns
        self.instants = len(range(t0_ns, end_ns + 1, h_ns))
        self.models = Network(sc)  # the links' delay and loss models and outages
        self.drop_on_removal = sc.network.on_link_removed == "drop"
        self.max_age_ns = math.inf if math.isinf(sc.network.max_age) else to_ns(sc.network.max_age)
        self.n = sc.agents.n
        self.log = VectorMessageLog(sc.log.messages, self._expected_messages())
        # links: ids in order of first use
        self.link_id: dict[tuple[int, int], int] = {}
        self.src_of: list[int] = []
        self.dst_of: list[int] = []
        self.held: list[Any] = []  # per link: the held payload, or None
        self.held_k: list[int] = []  # per link: the held message's send instant
        self.newest_sent = np.zeros(0, dtype=np.int64)  # per link, ever delivered
        self._sends: dict[int, np.ndarray] = {}  # id(neighbour lists) -> links in send order
        self._in: list[tuple[list[int], list[int]] | None] = [None] * self.n
        # messages in flight not yet arrived: arrival, send time, link, id
        self.fl = (_EMPTY, _EMPTY, _EMPTY, _EMPTY)
        self.next_id = 0
        # the current block: instants [k0, k1), its messages, its arrivals' statuses
        self.k0 = self.k1 = 0
        self.block_lost: np.ndarray | None = None  # (instants, links) of the block's messages
        self.block_first_id = 0
        self.verdicts = (_EMPTY, _EMPTY, np.zeros(0, dtype=bool))  # ids, arrivals, delivered
        # the block's hold changes, applied in order: link, send instant; and how many are due
        # by each read (2·b: phase 1 of the block's instant b, 2·b + 1: its phase 2)
        self.upd_link: list[int] = []
        self.upd_k: list[int] = []
        self.upd_end: list[int] = []
        self.applied = 0
        # payloads by send instant, kept while a message sent then may still arrive
        self.pay: dict[int, list[Any]] = {}
        self._pay_lo = 0
        self.cur_t = -1  # the instant of the last call, its payload list and first read
        self.cur: list[Any] = []
        self.rp0 = 0

    def _expected_messages(self) -> int:
        """Messages if the run goes to its end: the log reserves them (address space only)."""
        topo, t0, h, total = self.topology, self.t0, self.h, 0
        for k, seg in enumerate(topo.segments):
            first = max(0, -((t0 - seg.start_ns) // h))
            last = min(self.instants, -((t0 - seg.stop_ns) // h))
            if last > first:
                total += (last - first) * sum(map(len, topo.neighbours_of_segment(k)))
        return total

    # the engine's calls -------------------------------------------------------------------
    def broadcast(self, src: int, dsts: list[int], seq: int, t_ns: int, payload: Any) -> None:
        """Agent ``src`` sends ``payload`` to its neighbours at ``t_ns``: the block already has
        the messages; the payload is stored for their reads."""
        if t_ns != self.cur_t:
            self._instant(t_ns)
        self.cur[src] = payload

    def held_all(self, dst: int, srcs: list[int], t_ns: int, *, inclusive: bool = True):
        """The payloads ``dst`` holds from each of ``srcs`` at ``t_ns`` (arrivals up to ``t_ns``,
        or strictly before it), in order, skipping those it holds none from (never heard, or
        heard longer ago than ``max_age``): :meth:`fwat_des.network.Network.held_all`."""
        if t_ns != self.cur_t:
            self._instant(t_ns)
        upto = self.upd_end[self.rp0 + inclusive]
        if self.applied < upto:
            self._apply(upto)
        c = self._in[dst]
        if c is None or c[0] is not srcs:
            c = self._in[dst] = (srcs, [self.link_id[(s, dst)] for s in srcs])
        held = self.held
        if self.max_age_ns == math.inf:
            return [p for p in map(held.__getitem__, c[1]) if p is not None]
        oldest = t_ns - self.max_age_ns
        t0, h, held_k = self.t0, self.h, self.held_k
        return [held[k] for k in c[1] if held[k] is not None and t0 + held_k[k] * h >= oldest]

    def remove_edges(self, edges: list[tuple[int, int]], t_ns: int) -> None:
        """The undirected edges ``edges`` disappear at ``t_ns`` (between two blocks)."""
        self._settle()
        ids = self.link_id
        gone = [ids[p] for i, j in edges for p in ((i, j), (j, i)) if p in ids]
        if not gone:
            return
        gone_a = np.array(gone, dtype=np.int64)
        on_gone = np.isin(self.fl[2], gone_a)
        self._commit(_verdicts(self._arrive(on_gone & (self.fl[0] < t_ns))))
        for k in gone:
            self.held[k] = None
        if self.drop_on_removal:
            down = np.isin(self.fl[2], gone_a)
            if down.any():
                msg_id = self.fl[3][down]
                self.log.settle(msg_id if self.log.record else None, LINK_DOWN, len(msg_id))
                self.fl = tuple(a[~down] for a in self.fl)

    def finish(self, t_ns: int) -> None:
        """The run stopped at ``t_ns``: only the instants up to it sent; arrivals up to it are
        delivered, the rest stay in flight."""
        last = (t_ns - self.t0) // self.h  # the last instant that ran
        if self.block_lost is not None and last < self.k1 - 1:
            self._unsend(max(last + 1, self.k0))
        ids, arr, delivered = self.verdicts
        due = arr <= t_ns
        self.verdicts = (ids[due], arr[due], delivered[due])
        self._commit(self.verdicts)
        self.verdicts = (_EMPTY, _EMPTY, np.zeros(0, dtype=bool))
        self._commit(_verdicts(self._arrive(self.fl[0] <= t_ns)))

    def counts(self) -> dict[str, int]:
        return message_counts(self.log)

    # instants and blocks --------------------------------------------------------------------
    def _instant(self, t_ns: int) -> None:
        k, r = divmod(t_ns - self.t0, self.h)
        if r:
            raise RuntimeError(f"a synchronous run's network called at {t_ns} ns, not an instant")
        while k >= self.k1:
            self._block()
        self.cur = self.pay[k] = [None] * self.n
        self.cur_t = t_ns
        self.rp0 = 2 * (k - self.k0)

    def _apply(self, upto: int) -> None:
        held, held_k, pay, src_of = self.held, self.held_k, self.pay, self.src_of
        for m in range(self.applied, upto):
            link, k = self.upd_link[m], self.upd_k[m]
            held[link] = pay[k][src_of[link]]
            held_k[link] = k
        self.applied = upto

    def _settle(self) -> None:
        """The block's hold changes all applied and its arrivals' statuses logged."""
        self._apply(len(self.upd_link))
        self._commit(self.verdicts)
        self.verdicts = (_EMPTY, _EMPTY, np.zeros(0, dtype=bool))

    def _block(self) -> None:
        """Work out the next block: instants from ``k1`` to the next topology switch, at most
        :attr:`BLOCK_MESSAGES` messages or so."""
        self._settle()
        topo, t0, h = self.topology, self.t0, self.h
        k0 = self.k1
        t_first = t0 + k0 * h
        seg_k = topo.segment_index(t_first)
        stop = topo.segments[seg_k].stop_ns
        links = self._send_order(topo.neighbours_of_segment(seg_k))
        size = max(16, min(1024, self.BLOCK_MESSAGES // max(len(links), 1)))
        k1 = max(min(self.instants, k0 + size, -((t0 - stop) // h)), k0 + 1)
        self.k0, self.k1 = k0, k1
        self._prune(min(k0, int(self.fl[1].min() - t0) // h if len(self.fl[1]) else k0))
        B = k1 - k0
        t = t0 + h * np.arange(k0, k1, dtype=np.int64)
        self.block_first_id = self.next_id
        self.block_lost = self._send(links, k0, t) if len(links) else None
        ids, arr, sent, link, delivered = self._arrive(self.fl[0] <= int(t[-1]))
        self.verdicts = (ids, arr, delivered)
        # hold changes: each delivered message, for the reads from the first instant at or
        # after its arrival (phase 1 only if it arrived strictly before that instant)
        a, s, lk = arr[delivered], sent[delivered], link[delivered]
        b = np.maximum(-((t_first - a) // h), 0)
        window = 2 * b + (t_first + b * h == a)
        order = np.argsort(window, kind="stable")  # per link, arrival order is kept
        self.upd_link = lk[order].tolist()
        self.upd_k = ((s[order] - t0) // h).tolist()
        self.upd_end = np.searchsorted(window[order], np.arange(2 * B), side="right").tolist()
        self.applied = 0

    def _send_order(self, adj: list[list[int]]) -> np.ndarray:
        """The links of one graph's neighbour lists in send order (sender, then neighbour)."""
        links = self._sends.get(id(adj))
        if links is None:
            ids = [self._link(i, j) for i, nbrs in enumerate(adj) for j in nbrs]
            links = self._sends[id(adj)] = np.array(ids, dtype=np.int64)
        return links

    def _link(self, src: int, dst: int) -> int:
        k = self.link_id.get((src, dst))
        if k is None:
            k = self.link_id[(src, dst)] = len(self.src_of)
            self.src_of.append(src)
            self.dst_of.append(dst)
            self.held.append(None)
            self.held_k.append(0)
            self.newest_sent = np.append(self.newest_sent, _NEVER)
        return k

    def _send(self, links: np.ndarray, k0: int, t: np.ndarray) -> np.ndarray:
        """The block's messages on ``links`` at instants ``t``: fates, log rows, in flight."""
        B, A = len(t), len(links)
        fates = np.empty((B, A), dtype=np.int64)
        lost = np.empty((B, A), dtype=bool)
        for a, k in enumerate(links.tolist()):
            src, dst = self.src_of[k], self.dst_of[k]
            link = self.models.links.get((src, dst)) or self.models.link(src, dst)
            fates[:, a] = link.delay.block_ns(B)
            lost[:, a] = link.loss.block(B)  # drawn even in an outage: streams never shift
            for lo, hi in link.outages:
                lost[:, a] |= (t >= lo) & (t < hi)
        arrives = t[:, None] + fates
        m = B * A
        ids = np.arange(self.next_id, self.next_id + m, dtype=np.int64)
        self.next_id += m
        log = self.log
        n_lost = int(np.count_nonzero(lost))
        log.count(m, n_lost)
        sent = np.repeat(t, A)
        if log.record:
            log.new(
                np.tile(np.array(self.src_of, dtype=np.int64)[links], B),
                np.tile(np.array(self.dst_of, dtype=np.int64)[links], B),
                np.repeat(np.arange(k0, k0 + B, dtype=np.int64), A),
                sent,
                arrives.ravel(),
                np.where(lost.ravel(), np.int8(LOST), np.int8(IN_FLIGHT)),
            )
        keep = ~lost.ravel()
        new = (arrives.ravel()[keep], sent[keep], np.tile(links, B)[keep], ids[keep])
        self.fl = tuple(np.concatenate([old, add]) for old, add in zip(self.fl, new, strict=True))
        return lost

    def _unsend(self, k: int) -> None:
        """The block's messages from instant ``k`` on were never sent (the run stopped)."""
        lost = self.block_lost
        A = lost.shape[1]
        cut = self.block_first_id + (k - self.k0) * A
        m = self.next_id - cut
        n_lost = int(np.count_nonzero(lost[k - self.k0 :]))
        log = self.log
        log.sent -= m
        log.counts[LOST] -= n_lost
        log.counts[IN_FLIGHT] -= m - n_lost
        if log.record:
            log.size -= m
        self.next_id = cut
        sent = self.fl[3] < cut
        self.fl = tuple(a[sent] for a in self.fl)
        ids, arr, delivered = self.verdicts
        sent = ids < cut
        self.verdicts = (ids[sent], arr[sent], delivered[sent])

    def _prune(self, k: int) -> None:
        """Forget the payloads sent before instant ``k``: no message sent then is in flight."""
        for old in range(self._pay_lo, k):
            self.pay.pop(old, None)
        self._pay_lo = max(self._pay_lo, k)

    # arrivals ---------------------------------------------------------------------------
    def _arrive(self, due: np.ndarray):
        """The in-flight messages ``due``, taken out: ids, arrivals, send times, links, and
        whether each is delivered (:func:`fwat_des.network_vec.arrival_order`: per link in
        arrival order, newer by send time than all delivered before). ``fl`` is in send order
        on every link (older messages first, a block's in instant order), and so is this."""
        sel = np.flatnonzero(due)
        if not len(sel):
            return _EMPTY, _EMPTY, _EMPTY, _EMPTY, np.zeros(0, dtype=bool)
        arr, sent, link, ids = (a[sel] for a in self.fl)
        self.fl = tuple(a[~due] for a in self.fl)
        delivered, last = arrival_order(link, sent, arr, self.newest_sent[link])
        held = np.flatnonzero(last)
        self.newest_sent[link[held]] = sent[held]
        return ids, arr, sent, link, delivered

    def _commit(self, verdicts) -> None:
        """Log the statuses of arrived messages: ``(ids, arrivals, delivered)``."""
        ids, _arr, delivered = verdicts
        if len(ids):
            new = np.where(delivered, np.int8(DELIVERED), np.int8(STALE))
            self.log.settle(ids if self.log.record else None, new, len(ids))


def _verdicts(arrived):
    """``(ids, arrivals, delivered)`` of :meth:`ScheduledNetwork._arrive`'s answer."""
    ids, arr, _sent, _link, delivered = arrived
    return ids, arr, delivered
