"""The network of a synchronous run, worked out ahead in numpy, a block of instants at a time.

In a synchronous run (no offsets, no jitter) every agent samples at t0 + k·h, and every agent with
neighbours sends to each of them at every instant. Everything the network does with those messages —
their fates, when they arrive, which are delivered and which stale, which one each receiver holds at
each read — depends on the sample instants, the topology schedule and the links' streams, never on
the agents' states. Only the payloads do. So :class:`Schedule` works out the network's part for a
block of instants at once (:meth:`Schedule._block`), and the cohort engines' steps
(:mod:`fwat_des.engine.cohorts.scalar`, :mod:`fwat_des.engine.cohorts.vector`) only move payloads,
through a front end (:class:`ScheduledNetwork` in lists, :class:`ScheduledVectorNetwork` in arrays):

* a **broadcast** stores the senders' payloads for the instant;
* a **read** first applies the block's *hold changes* due by then ("link ℓ now holds the
  message sent at instant k"), then reads the held payloads.

The semantics are :mod:`fwat_des.engine.network`'s, message by message (read its docstring first);
``tests/test_engines.py`` holds the engines to the same tables, bit for bit:

1. **send**: each link draws its messages' fates (delay, loss) from its own streams, in send
   order (:class:`fwat_des.engine.cohorts.network_vec.LinkBanks`: the values
   :class:`fwat_des.engine.network.Link` draws); a message sent in an outage is lost. A block's
   messages are logged in send order (instant, sender, neighbour) as the block is worked out.
2. **arrival**: per link in arrival order (ties by send time), a message newer by send time than
   all delivered before is ``delivered`` and becomes the held one, else ``stale``. A message
   arriving strictly between two instants is seen by both phases of the next; one arriving at
   an instant only by its phase 2. Arrivals after a block's last instant wait for the next.
3. **link removed** (:meth:`Schedule.remove_edges`, between blocks: a block never crosses a
   topology switch): arrivals before the removal are delivered, the receiver forgets the held
   message, what is in flight is dropped (``link_down``) or left to arrive.
4. **end of run** (:meth:`Schedule.finish`): a run that stops early (divergence) never sent the
   block's later messages, and its messages arriving after the stop are in flight.

On an ideal network (zero delays, no loss, no outage: the paper's faithful form) every message
arrives as it is sent and is delivered, so a block skips the fates, the messages in flight and
the sorts (:meth:`Schedule._deliver_as_sent`; the same blocks, ``tests/test_engines.py``).
"""

from __future__ import annotations

import math

import numpy as np

from ...model.clock import to_ns
from ...model.edges import pair_arrays
from ..network import DELIVERED, IN_FLIGHT, LINK_DOWN, LOST, STALE, message_counts
from .banks import LinkBanks, degrees, directed_link_keys, neighbour_pairs
from .network_vec import VectorMessageLog, arrival_order

NEVER = -(2**62)
NO_IDS = np.zeros(0, dtype=np.int64)


class Schedule:
    """The network of a synchronous run worked out ahead: every directed link of the used
    graphs numbered (:func:`directed_pairs`), messages in flight as arrays, the current block.

    The engines' side of it, the payloads and what each receiver holds, is a front end's:
    :class:`ScheduledNetwork` (the scalar engine's, in lists) or :class:`ScheduledVectorNetwork`
    (the vector engine's, in arrays). A front end applies the block's *hold changes*
    (``upd_link``, ``upd_sent``: link ℓ now holds the message sent on it then) up to
    ``upd_end[r]`` before read ``r`` of the block: ``r = 2·b`` is phase 1 of the block's instant
    b (arrivals strictly before it), ``2·b + 1`` its phase 2 (arrivals up to it).
    """

    #: messages worked out at a time, about: a block has BLOCK_MIN to BLOCK_MAX instants
    #: (fewer at a topology switch and at the end), and fewer than BLOCK_MIN where that many
    #: would be more than BLOCK_MESSAGES_MAX messages (down to one instant: 6·10⁵ messages at
    #: 10⁵ agents of degree 6, where 16 instants held 1 GB of block arrays at once). Speed and
    #: memory only; small blocks stay in cache
    BLOCK_MESSAGES = 2**14
    BLOCK_MIN, BLOCK_MAX = 16, 1024
    BLOCK_MESSAGES_MAX = 2**18

    def __init__(self, sc, topology, t0_ns: int, h_ns: int, end_ns: int, *, sends: bool):
        self.topology = topology
        self.t0, self.h = t0_ns, h_ns
        self.instants = len(range(t0_ns, end_ns + 1, h_ns))
        self.sends = sends  # whether agents send at all (the law's messages, or sensing)
        # every directed link of the used graphs, numbered: its models, streams, outages
        keys = directed_link_keys(topology)
        pairs = np.column_stack(pair_arrays(keys, sc.agents.n))
        self.banks = LinkBanks(sc, pairs, self.instants, keys=keys)
        self.link_id = self.banks.index
        self.ideal = self.banks.ideal  # (then a block's messages are delivered as sent)
        self.n_links = L = self.banks.n_links
        self.newest_sent = np.full(L, NEVER, dtype=np.int64)  # per link, ever delivered
        self.drop_on_removal = sc.network.on_link_removed == "drop"
        self.max_age_ns = math.inf if math.isinf(sc.network.max_age) else to_ns(sc.network.max_age)
        self.n = sc.agents.n
        self.log = VectorMessageLog(sc.log.messages, self._expected_messages() if sends else 0)
        self._sends: dict[int, np.ndarray] = {}  # id(neighbour lists) -> links in send order
        # messages in flight not yet arrived: arrival, send time, link, id
        self.fl = InFlight()
        self.next_id = 0
        # the current block: instants [k0, k1), its messages, its arrivals' statuses
        self.k0 = self.k1 = 0
        self.block_lost: np.ndarray | None = None  # (instants, links) of the block's messages
        self.block_first_id = 0
        self.verdicts = (NO_IDS, NO_IDS, np.zeros(0, dtype=bool))  # ids, arrivals, delivered
        self.upd_link = self.upd_sent = NO_IDS
        self.upd_end: list[int] = []
        self.applied = 0
        self.cur_t = -1  # the instant of the last call, and its first read
        self.rp0 = 0

    def _expected_messages(self) -> int:
        """Messages if the run goes to its end: the log reserves them (address space only)."""
        topo, t0, h, total = self.topology, self.t0, self.h, 0
        for k, seg in enumerate(topo.segments):
            first = max(0, -((t0 - seg.start_ns) // h))
            last = min(self.instants, -((t0 - seg.stop_ns) // h))
            if last > first:
                total += (last - first) * int(degrees(topo.links_of_segment(k)).sum())
        return total

    # a front end's part -------------------------------------------------------------------
    def _instant(self, k: int) -> None:
        """Instant k begins (after its block is worked out)."""

    def _carry(self) -> np.ndarray:
        """What a front end keeps of the messages in flight as a block begins, before it sends
        (given to :meth:`_prepare`): here their ids."""
        return self.fl[3]

    def _prepare(self, carried: np.ndarray) -> None:
        """The block's hold changes are ready; ``carried``: :meth:`_carry`'s, at its start."""

    def _apply(self, upto: int) -> None:
        """Apply the hold changes up to ``upto``."""
        raise NotImplementedError

    def _forget(self, links: list[int]) -> None:
        """The receivers on ``links`` forget the held messages."""
        raise NotImplementedError

    # the engine's calls -------------------------------------------------------------------
    def remove_edges(self, edges: list[tuple[int, int]], t_ns: int) -> None:
        """The undirected edges ``edges`` disappear at ``t_ns`` (between two blocks)."""
        self._settle()
        gone = self.link_id.both_ways(edges)
        if not gone:
            return
        gone_a = np.array(gone, dtype=np.int64)
        on_gone = np.isin(self.fl[2], gone_a)
        self._commit(verdicts_of(self._arrive(on_gone & (self.fl[0] < t_ns))))
        self._forget(gone)
        if self.drop_on_removal:
            down = np.isin(self.fl[2], gone_a)
            if down.any():
                msg_id = self.fl[3][down]
                self.log.settle(msg_id if self.log.record else None, LINK_DOWN, len(msg_id))
                self.fl.keep(~down)

    def finish(self, t_ns: int) -> None:
        """The run stopped at ``t_ns``: only the instants up to it sent; arrivals up to it are
        delivered, the rest stay in flight."""
        last = (t_ns - self.t0) // self.h  # the last instant that ran
        if self.block_lost is not None and last < self.k1 - 1:
            self._unsend(max(last + 1, self.k0))
        ids, arr, delivered = self.verdicts
        due = arr <= t_ns
        self._commit((ids[due], arr[due], delivered[due]))
        self.verdicts = (NO_IDS, NO_IDS, np.zeros(0, dtype=bool))
        self._commit(verdicts_of(self._arrive(self.fl[0] <= t_ns)))

    def counts(self) -> dict[str, int]:
        return message_counts(self.log)

    # instants and blocks --------------------------------------------------------------------
    def _at(self, t_ns: int) -> None:
        """The engine's first call at ``t_ns``: the block worked out, the instant begun."""
        k, r = divmod(t_ns - self.t0, self.h)
        if r:
            raise RuntimeError(f"a synchronous run's network called at {t_ns} ns, not an instant")
        while k >= self.k1:
            self._block()
        self.cur_t = t_ns
        self.rp0 = 2 * (k - self.k0)
        self._instant(k)

    def _settle(self) -> None:
        """The block's hold changes all applied and its arrivals' statuses logged."""
        self._apply(len(self.upd_link))
        self._commit(self.verdicts)
        self.verdicts = (NO_IDS, NO_IDS, np.zeros(0, dtype=bool))

    def _block(self) -> None:
        """Work out the next block: instants from ``k1`` to the next topology switch, about
        :attr:`BLOCK_MESSAGES` messages."""
        self._settle()
        topo, t0, h = self.topology, self.t0, self.h
        k0 = self.k1
        t_first = t0 + k0 * h
        seg_k = topo.segment_index(t_first)
        stop = topo.segments[seg_k].stop_ns
        links = self._send_order(topo.links_of_segment(seg_k)) if self.sends else NO_IDS
        per = max(len(links), 1)
        least = max(1, min(self.BLOCK_MIN, self.BLOCK_MESSAGES_MAX // per))
        size = max(least, min(self.BLOCK_MAX, self.BLOCK_MESSAGES // per))
        k1 = max(min(self.instants, k0 + size, -((t0 - stop) // h)), k0 + 1)
        self.k0, self.k1 = k0, k1
        B = k1 - k0
        t = t0 + h * np.arange(k0, k1, dtype=np.int64)
        carried = self._carry()
        self.block_first_id = self.next_id
        if self.ideal:
            self._deliver_as_sent(links, k0, t)
            self._prepare(carried)
            return
        self.block_lost = self._send(links, k0, t) if len(links) else None
        ids, arr, sent, link, delivered = self._arrive(self.fl[0] <= int(t[-1]))
        self.verdicts = (ids, arr, delivered)
        # (each array gone once used: at 10⁵ agents the block's were the run's peak of memory)
        sent, link = sent[delivered], link[delivered]
        self._hold_changes(arr[delivered], sent, link, B)
        del ids, arr, sent, link, delivered
        self._prepare(carried)

    def _deliver_as_sent(self, links: np.ndarray, k0: int, t: np.ndarray) -> None:
        """The block of an ideal network (:attr:`LinkBanks.ideal`): what :meth:`_send`,
        :meth:`_arrive` and :meth:`_hold_changes` work out for it, without the fates, the
        messages in flight or the sorts. Each message arrives as it is sent, newer than any
        before it on its link: it is delivered, and held from its instant's phase 2 (read
        2·b + 1) until the next instant's."""
        B, A = len(t), len(links)
        m = B * A
        first_id = self.next_id
        self.next_id += m
        log = self.log
        log.count(m, 0)
        sent = np.repeat(t, A)
        if log.record:
            self._log_rows(links, k0, t, sent, sent, np.full(m, IN_FLIGHT, dtype=np.int8))
        self.block_lost = np.zeros((B, A), dtype=bool) if A else None
        self.verdicts = (np.arange(first_id, first_id + m), sent, np.ones(m, dtype=bool))
        if A:
            self.newest_sent[links] = t[-1]
        self.upd_link, self.upd_sent = np.tile(links, B), sent
        self.upd_end = np.repeat(np.arange(B + 1) * A, 2)[1:-1].tolist()
        self.applied = 0

    def _hold_changes(self, a, s, lk, B: int) -> None:
        """The block's hold changes from its delivered messages (arrivals ``a``, send times
        ``s``, links ``lk``): each, for the reads from the first instant at or
        after its arrival (phase 1 only if it arrived strictly before that instant); of a
        link's changes due by the same read, only the last (its newest) is kept. ``_arrive``
        gives the due messages by link, in send order on each, so the changes of one link
        come in arrival order (delivered ones arrive in send order)."""
        t_first, h = self.t0 + self.k0 * self.h, self.h
        # b = max(ceil((a − t_first) / h), 0), window = 2·b + (t_first + b·h == a): in place
        # (at 10⁵ agents each temporary is 48 bytes an agent, at the block's peak)
        window = t_first - a
        window //= h
        np.negative(window, out=window)
        np.maximum(window, 0, out=window)
        at_instant = window * h
        at_instant += t_first
        at_instant = at_instant == a
        window *= 2
        window += at_instant
        del at_instant
        last = np.ones(len(lk), dtype=bool)
        last[:-1] = (lk[1:] != lk[:-1]) | (window[1:] != window[:-1])
        window = window[last]
        # (windows < 2·BLOCK_MAX: a stable sort of int16 keys is a radix sort)
        by_window = np.argsort(window.astype(np.int16), kind="stable")
        order = np.flatnonzero(last)[by_window]
        self.upd_link, self.upd_sent = lk[order], s[order]
        self.upd_end = np.searchsorted(window[by_window], np.arange(2 * B), side="right").tolist()
        self.applied = 0

    def _send_order(self, adj: list[list[int]]) -> np.ndarray:
        """The links of one graph's neighbour lists in send order (sender, then neighbour)."""
        links = self._sends.get(id(adj))
        if links is None:
            links = self._sends[id(adj)] = self.link_id.require(*neighbour_pairs(adj))
        return links

    def _send(self, links: np.ndarray, k0: int, t: np.ndarray) -> np.ndarray:
        """The block's messages on ``links`` at instants ``t``: fates, log rows, in flight."""
        B, A = len(t), len(links)
        arrives, lost = self.banks.fates(links, t)  # (outages included)
        arrives += t[:, None]  # (the delays' own array)
        m = B * A
        first_id = self.next_id
        self.next_id += m
        log = self.log
        n_lost = int(np.count_nonzero(lost))
        log.count(m, n_lost)
        if log.record:
            status = np.where(lost.ravel(), np.int8(LOST), np.int8(IN_FLIGHT))
            self._log_rows(links, k0, t, np.repeat(t, A), arrives.ravel(), status)
        # the messages not lost written after those in flight, a column at a time (at 10⁵
        # agents a block's full-size temporaries were the run's peak of memory)
        sent = ~lost.ravel()
        arr, at_t, on_link, ids = self.fl.grow(m - n_lost)
        np.compress(sent, arrives.ravel(), out=arr)
        del arrives
        kept = np.flatnonzero(sent)
        del sent
        if B == 1:  # (one instant a block from BLOCK_MESSAGES_MAX messages an instant on)
            at_t.fill(t[0])
            np.take(links, kept, out=on_link)
        else:
            at, on = np.divmod(kept, A)  # each kept message's instant and link, in the block
            np.take(t, at, out=at_t)
            np.take(links, on, out=on_link)
            del at, on
        np.add(kept, first_id, out=ids)
        return lost

    def _log_rows(self, links, k0: int, t, sent, arrives, status) -> None:
        """The message log's rows of a block's messages on ``links`` at instants ``t``, in
        send order (instant, sender, neighbour): their send and arrival times, statuses."""
        B, A = len(t), len(links)
        self.log.new(
            np.tile(self.banks.src[links], B),
            np.tile(self.banks.dst[links], B),
            np.repeat(np.arange(k0, k0 + B, dtype=np.int64), A),
            sent,
            arrives,
            status,
        )

    def _unsend(self, k: int) -> None:
        """The block's messages from instant ``k`` on were never sent (the run stopped)."""
        lost = self.block_lost
        assert lost is not None, "finish() unsends only a block that sent"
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
        self.fl.keep(self.fl[3] < cut)
        ids, arr, delivered = self.verdicts
        kept = ids < cut
        self.verdicts = (ids[kept], arr[kept], delivered[kept])

    # arrivals ---------------------------------------------------------------------------
    def _arrive(self, due: np.ndarray):
        """The in-flight messages ``due``, taken out: ids, arrivals, send times, links, and
        whether each is delivered (:func:`fwat_des.engine.cohorts.network_vec.arrival_order`: per
        link in arrival order, newer by send time than all delivered before), by link and in send
        order on each (as ``fl`` has them on each link: older messages first)."""
        sel = np.flatnonzero(due)
        if not len(sel):
            return NO_IDS, NO_IDS, NO_IDS, NO_IDS, np.zeros(0, dtype=bool)
        by_link = sel[np.argsort(self.fl[2][sel], kind="stable")]
        del sel
        arr, sent, link, ids = (a[by_link] for a in self.fl.cols)
        del by_link
        self.fl.keep(~due)
        delivered, last = arrival_order(link, sent, arr, self.newest_sent[link], by_link=True)
        held = np.flatnonzero(last)
        self.newest_sent[link[held]] = sent[held]
        return ids, arr, sent, link, delivered

    def _commit(self, verdicts) -> None:
        """Log the statuses of arrived messages: ``(ids, arrivals, delivered)``."""
        ids, _arr, delivered = verdicts
        if len(ids):
            new = np.where(delivered, np.int8(DELIVERED), np.int8(STALE))
            self.log.settle(ids if self.log.record else None, new, len(ids))


class InFlight:
    """The messages in flight, as four int64 columns (arrival, send time, link, id), in buffers
    with room to grow: a block's messages are written after them and its arrivals taken out in
    place, so that the same memory serves block after block (at 10⁵ agents, new columns of
    changing sizes twice a block left the C allocator's heap with holes no later array fitted:
    0.3 KB an agent of the run's peak)."""

    __slots__ = ("_bufs", "m")

    #: a buffer grows to this times what it must hold
    GROWTH = 1.25

    def __init__(self):
        self._bufs = [np.zeros(0, dtype=np.int64) for _ in range(4)]
        self.m = 0

    def __getitem__(self, c: int) -> np.ndarray:
        """Column ``c`` (a view, until the next change)."""
        return self._bufs[c][: self.m]

    @property
    def cols(self) -> list[np.ndarray]:
        return [b[: self.m] for b in self._bufs]

    def grow(self, k: int) -> list[np.ndarray]:
        """Room for ``k`` more messages, after those in flight: the four columns' new rows,
        to be written."""
        m = self.m
        if m + k > len(self._bufs[0]):
            cap = int(self.GROWTH * (m + k))
            for c, old in enumerate(self._bufs):  # (a column at a time)
                new = np.empty(cap, dtype=np.int64)
                new[:m] = old[:m]
                self._bufs[c] = new
                del old
        self.m = m + k
        return [b[m : m + k] for b in self._bufs]

    def keep(self, which: np.ndarray) -> None:
        """Only the messages ``which`` (a mask) stay, in their order."""
        k = int(np.count_nonzero(which))
        for b in self._bufs:
            b[:k] = b[: self.m][which]
        self.m = k


def verdicts_of(arrived):
    """``(ids, arrivals, delivered)`` of :meth:`Schedule._arrive`'s answer."""
    ids, arr, _sent, _link, delivered = arrived
    return ids, arr, delivered
