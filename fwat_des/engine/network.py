"""The network: delay and loss models, per-directed-link state, mailboxes, the message log.

The life of one message, all in this file:

1. **send** (:meth:`Network.broadcast`, called by the sender at its sample instant, to each
   current neighbour): the link draws a delay (always, so the delay stream never depends on
   losses) and a loss decision (Gilbert–Elliott advances once per message). A message sent
   in one of the link's *outages* (``network.outages``, ``network.links.*.outages``: a loss
   burst with p = 1) is lost whatever the draw. A lost message is logged ``lost``; otherwise
   it joins its receiver's queue of arrivals (:class:`Arrivals`, a heap by arrival, then send
   time) stamped with ``arrives_at = sent_at + delay`` — data, not a SimPy event.
2. **arrival** is processed lazily, in arrival order, whenever the receiver reads its
   neighbours (:meth:`Arrivals.deliver_until`: every arrival due at the receiver then, on any
   of its links), when a link is removed, or when the run ends. A message newer (by send
   time) than everything delivered before on its link becomes the link's held one
   (``delivered``); an older one is discarded (``stale``).
3. **link removed** while the message is in flight (:meth:`Network.remove_edge`): arrivals
   before the removal instant are delivered first, the receiver forgets the held message, and
   what is still in flight on the link is dropped (``link_down``) or, with
   ``on_link_removed = "deliver"``, left to arrive.
4. **end of run** (:meth:`Network.finish`): arrivals up to the stop time are delivered; the
   rest are ``in_flight``.

Timing of same-instant messages: a message arriving exactly at a sample instant is delivered
*between* the two phases of that instant (after the senders of phase 1, before anyone computes
in phase 2): phase-1 reads see arrivals strictly before now, phase-2 reads arrivals up to now.
Only sensing by messages reads in phase 1; otherwise a zero-delay message on a link with
nothing in flight is delivered as it is sent — the same held message, status and time, without
a trip through the queue (the ideal network of the paper's examples).
"""

from __future__ import annotations

import math
from array import array
from heapq import heapify, heappop, heappush
from typing import Any

import numpy as np
import pandas as pd

from ..model.clock import NS_PER_S, to_ns
from ..model.links import make_link_model
from ..model.streams import LinkStreams
from ..scenario.schema import Scenario

STATUSES = ("delivered", "lost", "stale", "link_down", "in_flight")
#: the ``status`` column's dtype (made once: its categories' Index cost 0.3 ms a table)
STATUS_DTYPE = pd.CategoricalDtype(pd.Index(STATUSES))
DELIVERED, LOST, STALE, LINK_DOWN, IN_FLIGHT = range(5)


# ---------------------------------------------------------------------------------------------
# the message log: one row of 6 integers per message (48 bytes), made columns at the end


class MessageLog:
    """Every message sent, as rows ``(src, dst, seq, sent_at, arrives_at, status)`` of one flat
    integer array; or, with ``record=False``, only the counts. A message's id is the index of
    its status in ``rows``: its status changes in place.

    Counted as they happen: the messages sent, lost, stale and dropped with their link (the
    rare fates); the delivered and those in flight are worked out when the run ends
    (:meth:`Network.counts`: every message is one of the five), so that a delivery — the
    usual fate, at almost every read — counts nothing."""

    WIDTH = 6

    def __init__(self, record: bool):
        self.record = record
        self.counts = [0] * len(STATUSES)
        self.sent = 0
        self.rows = array("q")

    def set_status(self, msg_id: int, new: int) -> None:
        """A message in flight gets the status ``new`` (stale or link_down)."""
        self.counts[new] += 1
        if msg_id >= 0:
            self.rows[msg_id] = new

    def frame(self) -> pd.DataFrame:
        r = np.frombuffer(self.rows, dtype=np.int64) if self.rows else np.zeros(0, np.int64)
        r = r.reshape(-1, self.WIDTH)
        # copies: the table must not pin the array
        return message_frame(
            r[:, 0].astype(np.int32),
            r[:, 1].astype(np.int32),
            r[:, 2].copy(),
            r[:, 3].copy(),
            r[:, 4].copy(),
            r[:, 5].astype(np.int8),
        )


def message_frame(src, dst, seq, sent_at, arrives_at, status) -> pd.DataFrame:
    """The ``messages`` table from the log's integer columns, which the table may
    keep (not copied: tens of millions of rows)."""
    arrives = arrives_at / NS_PER_S
    arrives[(status != DELIVERED) & (status != STALE)] = np.nan
    columns = {
        "src": src.astype(np.int64),
        "dst": dst.astype(np.int64),
        "seq": np.asarray(seq, dtype=np.int64),
        "sent_at": sent_at / NS_PER_S,
        "arrives_at": arrives,
        "status": pd.Categorical.from_codes(status, dtype=STATUS_DTYPE, validate=False),
    }
    return pd.DataFrame(columns, copy=False)  # (copy=True would stack same-typed columns)


# ---------------------------------------------------------------------------------------------
# links


def link_specs(net, override) -> tuple[Any, Any]:
    """A directed link's (delay, loss) specs: its ``[[network.links]]`` override's, else the
    ``[network]`` defaults."""
    if override is None:
        return net.delay, net.loss
    delay = override.delay if override.delay is not None else net.delay
    return delay, override.loss if override.loss is not None else net.loss


def outages_ns(sc: Scenario) -> dict[tuple[int, int] | None, list[tuple[int, int]]]:
    """``network.outages`` (key None: every link) and each link's own, in integer ns."""
    out: dict[tuple[int, int] | None, list[tuple[int, int]]] = {}
    if sc.network.outages:
        out[None] = [(to_ns(a), to_ns(b)) for a, b in sc.network.outages]
    for lk in sc.network.links:
        if lk.outages:
            out[(lk.src, lk.dst)] = [(to_ns(a), to_ns(b)) for a, b in lk.outages]
    return out


#: messages whose fates (delay, loss) a link draws at a time
FATE_BLOCK = 256


class Arrivals(list):
    """One receiver's messages in flight, on all its links: a heap of
    ``(arrives, sent, src, link, payload, id)`` by arrival, then send time, then sender (on
    one link, sends are strictly increasing in time: no two of its messages tie, and the
    sender orders those of different links, so the tuples never compare further)."""

    __slots__ = ()

    def deliver_until(self, limit: int, log: MessageLog) -> None:
        """Process, in arrival order, the messages arriving by ``limit`` (inclusive)."""
        rows = log.rows
        while self and self[0][0] <= limit:
            _arrives, sent, _src, link, payload, msg_id = heappop(self)
            if sent > link.newest_sent:
                link.newest_sent = sent
                link.held = payload
                if msg_id >= 0:
                    rows[msg_id] = DELIVERED
            else:
                log.set_status(msg_id, STALE)


class Link:
    """One directed link src → dst: its models, its receiver's arrivals, the held message."""

    __slots__ = (
        "src",
        "dst",
        "delay",
        "loss",
        "outages",
        "fates",
        "next_fate",
        "arrivals",
        "held",
        "newest_sent",
    )

    def __init__(self, src: int, dst: int, delay, loss, arrivals: Arrivals, outages=()):
        self.src = src
        self.dst = dst
        self.delay = delay
        self.loss = loss
        self.outages = tuple(outages)  # [start, end) in ns: every message sent is lost
        self.fates = array("q")  # a block of fates (:meth:`fate`), the next at next_fate
        self.next_fate = FATE_BLOCK  # (none drawn yet)
        self.arrivals = arrivals  # the receiver's (shared by its links)
        # the payload of the held message (the newest delivered), or None; its send time is
        # then newest_sent, the send time of the newest message ever delivered
        self.held: Any = None
        self.newest_sent = -(2**62)

    def fate(self) -> int:
        """The next message's fate by the link's models: its delay in ns, or ``~delay`` (< 0)
        if the loss model loses it. Both are drawn for every message, so that neither stream
        depends on the other; they are drawn :data:`FATE_BLOCK` messages at a time."""
        k = self.next_fate
        if k == FATE_BLOCK:
            d = self.delay.block_ns(FATE_BLOCK)
            self.fates = array("q", np.where(self.loss.block(FATE_BLOCK), ~d, d).tobytes())
            k = 0
        self.next_fate = k + 1
        return self.fates[k]

    def has_in_flight(self) -> bool:
        """Whether a message of this link is still in its receiver's arrivals."""
        return any(m[3] is self for m in self.arrivals)

    def drop_in_flight(self) -> list[tuple]:
        """Take this link's messages out of its receiver's arrivals (the link is down);
        returns them."""
        queue = self.arrivals
        dropped = [m for m in queue if m[3] is self]
        if dropped:
            queue[:] = [m for m in queue if m[3] is not self]
            heapify(queue)
        return dropped


class Network:
    """All directed links of the scenario, created on first use."""

    def __init__(self, sc: Scenario, link_keys: np.ndarray | None = None):
        """``link_keys``: the run's directed links as sorted keys ``i·n + j``
        (:func:`~fwat_des.engine.cohorts.banks.directed_link_keys`), whose streams are then
        seeded together (:class:`~fwat_des.model.streams.LinkStreams`)."""
        self.seed = sc.seed
        self.streams = (
            None
            if link_keys is None
            else {k: LinkStreams(sc.seed, k, link_keys, sc.agents.n) for k in ("delay", "loss")}
        )
        self.net = sc.network
        self.overrides = {(lk.src, lk.dst): lk for lk in sc.network.links}
        self.drop_on_removal = sc.network.on_link_removed == "drop"
        self.max_age_ns = math.inf if math.isinf(sc.network.max_age) else to_ns(sc.network.max_age)
        self.log = MessageLog(sc.log.messages)
        self.outages = outages_ns(sc)
        # a zero-delay message to a link with nothing in flight is delivered as it is sent
        # when nothing reads a link between the two phases of an instant (module docstring)
        self.deliver_at_send = sc.sensing.mode != "messages"
        self.links: dict[tuple[int, int], Link] = {}
        self.arrivals = [Arrivals() for _ in range(sc.agents.n)]  # per receiver
        # _out[i]: (the neighbour list i last broadcast to, its links i → j in that order);
        # _in[i]: (the neighbour list i last read from, its links j → i in that order)
        self._out: list[tuple[list[int], list[Link]] | None] = [None] * sc.agents.n
        self._in: list[tuple[list[int], list[Link]] | None] = [None] * sc.agents.n

    def link(self, src: int, dst: int) -> Link:
        link = self.links.get((src, dst))
        if link is None:
            dspec, lspec = link_specs(self.net, self.overrides.get((src, dst)))
            streams = self.streams or {}
            delay = make_link_model("delay", dspec, self.seed, src, dst, streams.get("delay"))
            loss = make_link_model("loss", lspec, self.seed, src, dst, streams.get("loss"))
            jams = self.outages.get(None, []) + self.outages.get((src, dst), [])
            link = Link(src, dst, delay, loss, self.arrivals[dst], jams)
            self.links[(src, dst)] = link
        return link

    def broadcast(self, src: int, dsts: list[int], seq: int, t_ns: int, payload: Any) -> None:
        """Agent ``src`` sends ``payload`` to each of its current neighbours ``dsts``, in order:
        each message's fate is drawn, it is logged, and unless lost it joins its receiver's
        arrivals."""
        # the links of one neighbour list, found once: topology keeps one list per graph
        out = self._out[src]
        if out is None or out[0] is not dsts:
            out = (dsts, [self.link(src, d) for d in dsts])
            self._out[src] = out
        log = self.log
        log.sent += len(dsts)
        rows = log.rows if log.record else None
        block = FATE_BLOCK
        for link in out[1]:
            k = link.next_fate  # link.fate(), inline
            if k == block:
                fate = link.fate()
            else:
                link.next_fate = k + 1
                fate = link.fates[k]
            if fate > 0 and not link.outages and rows is None:  # the usual message
                heappush(link.arrivals, (t_ns + fate, t_ns, src, link, payload, -1))
            else:
                self._send(link, fate, src, seq, t_ns, payload, rows)

    def _send(self, link: Link, fate: int, src: int, seq: int, t_ns: int, payload, rows) -> None:
        """One message of :meth:`broadcast` with fate ``fate``, in every case: logged (with
        ``rows``), lost, delivered at once, or put in flight."""
        if fate > 0 and not link.outages:
            status = IN_FLIGHT
            arrives = t_ns + fate
        # the fate is drawn even in an outage: the streams never shift
        elif fate < 0 or (link.outages and any(a <= t_ns < b for a, b in link.outages)):
            status = LOST
            arrives = t_ns + (~fate if fate < 0 else fate)
        elif fate == 0 and self.deliver_at_send and not link.has_in_flight():
            status = DELIVERED  # deliver_until's, now: it is the newest ever sent
            arrives = t_ns
            link.newest_sent = t_ns
            link.held = payload
        else:
            status = IN_FLIGHT
            arrives = t_ns + fate
        msg_id = -1
        if rows is not None:  # the log's row; the status is its last field
            rows.extend((src, link.dst, seq, t_ns, arrives, status))
            msg_id = len(rows) - 1
        if status == LOST:
            self.log.counts[LOST] += 1
        elif status == IN_FLIGHT:
            heappush(link.arrivals, (arrives, t_ns, src, link, payload, msg_id))

    def broadcast_many(self, srcs, adj, seq, t_ns: int, payloads) -> None:
        """:meth:`broadcast` of each of ``srcs`` with neighbours, in order: ``adj[i]``,
        ``seq[i]`` and its payload (the scalar engine's cohorts)."""
        for i, payload in zip(srcs, payloads, strict=True):
            if adj[i]:
                self.broadcast(i, adj[i], seq[i], t_ns, payload)

    def held_many(self, dsts, adj, t_ns: int, *, inclusive: bool = True, field: int):
        """Field ``field`` of the payloads of :meth:`held_all`, for each of ``dsts`` from its
        neighbours ``adj[i]``, in order."""
        return [
            [p[field] for p in self.held_all(i, adj[i], t_ns, inclusive=inclusive)] for i in dsts
        ]

    def held_all(self, dst: int, srcs: list[int], t_ns: int, *, inclusive: bool = True) -> list:
        """The payloads ``dst`` holds from each of ``srcs`` at ``t_ns``, in order, skipping
        those it holds none from (never heard, or heard longer ago than ``max_age``)."""
        # the links of one neighbour list, found once (made if none was sent on yet: a link
        # draws nothing until it sends, so making it early changes no number)
        got = self._in[dst]
        if got is None or got[0] is not srcs:
            got = (srcs, [self.link(src, dst) for src in srcs])
            self._in[dst] = got
        limit = t_ns if inclusive else t_ns - 1
        arrivals = self.arrivals[dst]
        if arrivals and arrivals[0][0] <= limit:
            arrivals.deliver_until(limit, self.log)
        max_age = self.max_age_ns
        if max_age == math.inf:  # (every message held is read)
            return [link.held for link in got[1] if link.held is not None]
        out = []
        for link in got[1]:
            held = link.held
            if held is not None and t_ns - link.newest_sent <= max_age:
                out.append(held)
        return out

    def remove_edges(self, edges: list[tuple[int, int]], t_ns: int) -> None:
        for i, j in edges:
            self.remove_edge(i, j, t_ns)

    def remove_edge(self, i: int, j: int, t_ns: int) -> None:
        """The undirected edge {i, j} disappears at ``t_ns``: the receivers' arrivals before
        then are delivered (on every link: no read of theirs comes earlier)."""
        for src, dst in ((i, j), (j, i)):
            link = self.links.get((src, dst))
            if link is None:
                continue
            link.arrivals.deliver_until(t_ns - 1, self.log)
            link.held = None  # the receiver forgets its neighbour's message
            if self.drop_on_removal:
                for msg in link.drop_in_flight():
                    self.log.set_status(msg[5], LINK_DOWN)

    def finish(self, t_ns: int) -> None:
        """Deliver what arrives by ``t_ns``; whatever is still travelling stays in flight."""
        for arrivals in self.arrivals:
            arrivals.deliver_until(t_ns, self.log)

    def counts(self) -> dict[str, int]:
        """The message metrics, after :meth:`finish`: what is still in the arrivals is in
        flight, and every other message not lost, stale or dropped was delivered."""
        log = self.log
        c = log.counts
        c[IN_FLIGHT] = sum(map(len, self.arrivals))
        c[DELIVERED] = log.sent - c[LOST] - c[STALE] - c[LINK_DOWN] - c[IN_FLIGHT]
        return message_counts(log)


def message_counts(log) -> dict[str, int]:
    """The message metrics from a log's ``sent`` and ``counts`` by status."""
    c = log.counts
    return {
        "messages_sent": log.sent,
        "messages_delivered": c[DELIVERED],
        "messages_lost": c[LOST],
        "messages_stale": c[STALE],
        "messages_link_down": c[LINK_DOWN],
        "messages_in_flight": c[IN_FLIGHT],
    }


__all__ = ["Network", "Link", "Arrivals", "MessageLog", "STATUSES"]
