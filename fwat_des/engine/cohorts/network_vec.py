"""The network of the vector engine (:mod:`fwat_des.engine.cohorts.vector`) for partial cohorts
(offsets, jitter): :mod:`fwat_des.engine.network`'s semantics, with every directed link's state in
arrays and messages travelling in chunks, an instant at a time. (A synchronous run's network is
worked out ahead instead, :mod:`fwat_des.engine.cohorts.schedule`; both draw from
:class:`LinkBanks`.)

The life of one message here is the life of one message there (read that module's docstring
first); what differs is only how it is stored:

1. **send** (:meth:`VectorNetwork.broadcast`): the senders of one instant send on all their
   links at once. Each link draws its delay and its loss from its own keyed stream, exactly the
   values :class:`fwat_des.engine.network.Link` would draw
   (:class:`fwat_des.model.streams.StreamBank`); a message sent in an outage is lost whatever its
   draw. The messages not lost form one *chunk*: their arrival instants, links, log ids and payloads
   (the engine's columns: the sender's state ``x`` and ``e^s`` for a single integrator), sent at
   one instant.
2. **arrival** (:meth:`VectorNetwork.deliver`), eagerly, before each phase of every instant and
   at switches: every message due is taken out of its chunk. Per link, in arrival order, a
   message newer (by send time) than all delivered before becomes the held one, an older one is
   ``stale``. A link's statuses and held message depend only on its own messages' send and
   arrival times, so delivering eagerly (here) or lazily, when read (there), gives the same
   table: the equivalence tests run both engines on the same scenarios.
3. **link removed** (:meth:`VectorNetwork.remove_edges`), **end of run** (:meth:`finish`): as
   there.
"""

from __future__ import annotations

import math

import numpy as np

from ...model.clock import to_ns
from ...scenario.schema import Scenario
from ..network import (
    DELIVERED,
    IN_FLIGHT,
    LINK_DOWN,
    LOST,
    STALE,
    message_counts,
    message_frame,
)
from .banks import LinkBanks

_NEVER = -(2**62)
#: arrival keys are offset per link in int64; wider spreads are ordered one by one
OFFSET_LIMIT = 2**62


class _Chunk:
    """Messages sent at one instant and not lost, still in flight, one row each: ``ints``
    (arrival instant, link, log id) and ``floats`` (the payload's columns)."""

    __slots__ = ("sent", "ints", "floats", "first")

    def __init__(self, sent: int, ints: np.ndarray, floats: np.ndarray):
        self.sent = sent
        self.ints = ints
        self.floats = floats
        self.first = int(ints[:, 0].min())

    def split(self, due: np.ndarray) -> _Chunk | None:
        """Keep what is not ``due``; return the rest as a chunk (or None if nothing is left)."""
        keep = ~due
        if not keep.any():
            return None
        return _Chunk(
            self.sent, np.compress(keep, self.ints, axis=0), np.compress(keep, self.floats, axis=0)
        )


class VectorMessageLog:
    """:class:`fwat_des.engine.network.MessageLog` in growable numpy columns (33 bytes a row)."""

    _COLUMNS = (
        ("src", np.int32),
        ("dst", np.int32),
        ("seq", np.int64),
        ("sent_at", np.int64),
        ("arrives_at", np.int64),
        ("status", np.int8),
    )

    #: rows reserved up front at most (untouched reserved memory costs address space only)
    RESERVE_MAX = 2**25

    def __init__(self, record: bool, expected: int = 0):
        self.record = record
        self.counts = [0] * 5
        self.sent = 0
        self.size = 0
        # reserve the expected rows at once: growing by doubling would copy every row once
        cap = min(expected, self.RESERVE_MAX) if record else 0
        self.cols = {name: np.empty(cap, dtype) for name, dtype in self._COLUMNS}

    def count(self, k: int, lost: int) -> None:
        """``k`` messages sent, ``lost`` of them lost at once."""
        self.sent += k
        self.counts[LOST] += lost
        self.counts[IN_FLIGHT] += k - lost

    def new(self, src, dst, seq, sent_ns: int | np.ndarray, arrives, status) -> np.ndarray:
        """Append the rows of messages counted already (with ``record``); returns their ids."""
        k = len(status)
        start, end = self.size, self.size + k
        cols = self.cols
        if end > len(cols["status"]):
            cap = max(end, 2 * len(cols["status"]), 1024)
            for name, dtype in self._COLUMNS:
                grown = np.empty(cap, dtype)
                grown[:start] = cols[name][:start]
                cols[name] = grown
        cols["src"][start:end] = src
        cols["dst"][start:end] = dst
        cols["seq"][start:end] = seq
        cols["sent_at"][start:end] = sent_ns
        cols["arrives_at"][start:end] = arrives
        cols["status"][start:end] = status
        self.size = end
        return np.arange(start, end, dtype=np.int64)

    def arrived(self, count: int, delivered: int) -> None:
        """``count`` in-flight messages arrived, ``delivered`` of them newest (counts only)."""
        self.counts[IN_FLIGHT] -= count
        self.counts[DELIVERED] += delivered
        self.counts[STALE] += count - delivered

    def settle(self, msg_id: np.ndarray | None, new: int | np.ndarray, count: int) -> None:
        """``count`` in-flight messages (rows ``msg_id``) get status ``new`` (or statuses)."""
        self.counts[IN_FLIGHT] -= count
        if np.ndim(new):
            delivered = int(np.count_nonzero(new == DELIVERED))
            self.counts[DELIVERED] += delivered
            self.counts[STALE] += count - delivered
        else:
            self.counts[new] += count
        if msg_id is not None:
            self.cols["status"][msg_id] = new

    def frame(self):
        k = self.size
        c = {name: col[:k] for name, col in self.cols.items()}
        return message_frame(
            c["src"], c["dst"], c["seq"], c["sent_at"], c["arrives_at"], c["status"]
        )


class VectorNetwork(LinkBanks):
    """:class:`LinkBanks`, with every link's state in arrays and its messages in chunks."""

    def __init__(self, sc: Scenario, pairs: np.ndarray, samples_per_agent: int, width: int = 2):
        super().__init__(sc, pairs, samples_per_agent)
        L = self.n_links
        net = sc.network
        self.drop_on_removal = net.on_link_removed == "drop"
        self.max_age_ns = math.inf if math.isinf(net.max_age) else to_ns(net.max_age)
        # at most every link sends at every sample (exactly so for a fixed graph)
        self.log = VectorMessageLog(sc.log.messages, L * samples_per_agent)
        # per link: whether the receiver holds a message, the send time of the newest message
        # ever delivered (the held one's, while one is held), and the held payload: ``width``
        # numbers (the engine's columns, e.g. x and e^s)
        self.held = np.zeros(L, dtype=bool)
        self.newest_sent = np.full(L, _NEVER, dtype=np.int64)
        self.held_pay = [np.zeros(L) for _ in range(width)]
        self.chunks: list[_Chunk] = []

    # the life of a message --------------------------------------------------------------
    def broadcast(self, links, seq, t_ns: int, pay) -> None:
        """Messages on ``links`` (in send order) sent at ``t_ns``, carrying the payload columns
        ``pay`` and the senders' ``seq`` numbers (one entry per link in each)."""
        delays, lost = self.fates(links, np.array([t_ns], dtype=np.int64))
        arrives, lost = t_ns + delays[0], lost[0]
        log = self.log
        n_lost = int(np.count_nonzero(lost))
        log.count(len(links), n_lost)
        if log.record:
            status = np.where(lost, np.int8(LOST), np.int8(IN_FLIGHT))
            ids = log.new(self.src[links], self.dst[links], seq, t_ns, arrives, status)
        else:
            ids = np.zeros(len(links), dtype=np.int64)  # unused
        ints = np.column_stack([arrives, links, ids])
        floats = np.column_stack(pay)
        if n_lost:
            if n_lost == len(links):
                return
            keep = ~lost
            ints, floats = np.compress(keep, ints, axis=0), np.compress(keep, floats, axis=0)
        self.chunks.append(_Chunk(t_ns, ints, floats))

    def broadcast_from(self, rows, links, seq, t_ns: int, pay) -> None:
        """:meth:`broadcast`, with ``seq`` and the payload columns ``pay`` one entry per sender
        (``rows``: each link's sender's)."""
        self.broadcast(links, seq[rows], t_ns, [p[rows] for p in pay])

    def deliver(self, t_ns: int, *, inclusive: bool = True) -> None:
        """Every message arriving before (or at) ``t_ns``, in arrival order per link."""
        parts: list[tuple[_Chunk, np.ndarray | None]] = []
        remaining: list[_Chunk] = []
        for ch in self.chunks:
            if ch.first > t_ns or (ch.first == t_ns and not inclusive):
                remaining.append(ch)
                continue
            arrives = ch.ints[:, 0]
            due = arrives <= t_ns if inclusive else arrives < t_ns
            rest = ch.split(due)
            if rest is None:
                parts.append((ch, None))
            else:
                parts.append((ch, due))
                remaining.append(rest)
        self.chunks = remaining
        if parts:
            self._arrive(parts)

    def _arrive(self, parts) -> None:
        """The due messages, oldest chunk first (so in send order on every link)."""
        ints = [ch.ints if m is None else np.compress(m, ch.ints, axis=0) for ch, m in parts]
        floats = [ch.floats if m is None else np.compress(m, ch.floats, axis=0) for ch, m in parts]
        sizes = [len(i) for i in ints]
        if len(parts) > 1:
            ints, floats = [np.concatenate(ints)], [np.concatenate(floats)]
        (arrives, link, msg_id), pay = ints[0].T, floats[0]
        sent = np.repeat(np.array([ch.sent for ch, _ in parts], dtype=np.int64), sizes)
        prior = self.newest_sent[link]
        delivered = sent > prior  # right for a link with one message due
        last = delivered
        if len(parts) > 1:  # links with several messages due: their arrival order matters
            several = np.flatnonzero(np.bincount(link, minlength=self.n_links)[link] > 1)
            if len(several):
                d, lst = arrival_order(
                    link[several], sent[several], arrives[several], prior[several]
                )
                last = delivered.copy()
                delivered[several], last[several] = d, lst
        pick = np.flatnonzero(last)
        self._hold(link[pick], sent[pick], pay[pick])
        if self.log.record:
            new = np.where(delivered, DELIVERED, STALE).astype(np.int8)
            self.log.settle(msg_id, new, len(link))
        else:
            self.log.arrived(len(link), int(np.count_nonzero(delivered)))

    def _hold(self, links, sent, pay) -> None:
        self.held[links] = True
        self.newest_sent[links] = sent
        for c, held in enumerate(self.held_pay):
            held[links] = pay[:, c]

    def usable(self, links: np.ndarray, t_ns: int) -> np.ndarray:
        """Whether the receiver holds a message on each of ``links`` young enough to use."""
        ok = self.held[links]
        if not math.isinf(self.max_age_ns):
            ok &= (t_ns - self.newest_sent[links]) <= self.max_age_ns
        return ok

    def remove_edges(self, edges: list[tuple[int, int]], t_ns: int) -> None:
        """The undirected edges ``edges`` disappear at ``t_ns``."""
        self.deliver(t_ns, inclusive=False)
        links = self.index.both_ways(edges)
        if not links:
            return
        gone = np.array(links, dtype=np.int64)
        self.held[gone] = False  # the receivers forget their neighbours' messages
        if not self.drop_on_removal:
            return
        remaining = []
        for ch in self.chunks:
            down = np.isin(ch.ints[:, 1], gone)
            if down.any():
                k = int(down.sum())
                ids = ch.ints[:, 2][down] if self.log.record else None
                self.log.settle(ids, LINK_DOWN, k)
                rest = ch.split(down)
                if rest is not None:
                    remaining.append(rest)
            else:
                remaining.append(ch)
        self.chunks = remaining

    def finish(self, t_ns: int) -> None:
        self.deliver(t_ns, inclusive=True)

    def counts(self) -> dict[str, int]:
        return message_counts(self.log)


def arrival_order(link, sent, arrives, prior, *, by_link: bool = False, bound=None):
    """Several messages may be due on one link. With a link's messages in send order, one
    is delivered iff it is newer than all delivered before and no later-sent message of the
    link arrived strictly before it (arrival order, ties by send time). Returns that, and
    the message each link holds afterwards (its newest, if it beats ``prior``). ``by_link``:
    the messages are sorted by link already. ``bound`` (optional, per message): the earliest
    arrival on its link of messages sent after all of these (not among them)."""
    # by link, in send order within each (already, or sorted so: its copies in that order)
    if by_link:
        order, lk, ar, st, pr, bd = np.arange(len(link)), link, arrives, sent, prior, bound
    else:
        order = np.argsort(link, kind="stable")
        lk, ar, st, pr = link[order], arrives[order], sent[order], prior[order]
        bd = None if bound is None else bound[order]
    m = len(lk)
    end = np.empty(m, dtype=bool)  # the last (newest) message of each link
    np.not_equal(lk[1:], lk[:-1], out=end[:-1])
    end[-1] = True
    start = np.empty(m, dtype=bool)
    start[0] = True
    start[1:] = end[:-1]
    # suffix minimum of arrival within each link, excluding the message itself
    group = np.cumsum(start) - 1
    base = int(ar.min())
    span = int(ar.max()) - base + 1
    if span * (int(group[-1]) + 1) >= OFFSET_LIMIT:  # too wide to offset: one by one
        return _arrival_order_slow(order, lk, st, ar, pr, bd)
    key = ar - base
    key += group * span  # each link's keys lie above all earlier links'
    later = np.empty(m, dtype=np.int64)
    later[:-1] = np.minimum.accumulate(key[::-1])[::-1][1:]
    later[end] = 2**62
    if bd is not None:  # (a bound past every arrival: the next link's first key, above all)
        np.minimum(later, np.minimum(bd, base + span) - base + group * span, out=later)
    del group
    ok = (st > pr) & (key <= later)
    delivered = np.empty(m, dtype=bool)
    delivered[order] = ok
    last = np.zeros(m, dtype=bool)
    last[order[end]] = ok[end]
    return delivered, last


def _arrival_order_slow(order, lk, st, ar, prior, bound):
    m = len(lk)
    delivered = np.zeros(m, dtype=bool)
    last = np.zeros(m, dtype=bool)
    newest: dict[int, tuple[int, int]] = {}
    for k in np.lexsort((st, ar, lk)).tolist():
        link, sent = int(lk[k]), int(st[k])
        if bound is not None and int(ar[k]) > int(bound[k]):  # (a newer one arrived first)
            continue
        if sent > max(int(prior[k]), newest.get(link, (_NEVER, -1))[0]):
            delivered[order[k]] = True
            newest[link] = (sent, k)
    for _sent, k in newest.values():
        last[order[k]] = True
    return delivered, last
