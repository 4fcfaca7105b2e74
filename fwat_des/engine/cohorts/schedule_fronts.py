"""The two front ends of a synchronous run's scheduled network (:mod:`.schedule`): the same
calls as :class:`fwat_des.engine.network.Network`, with the payloads in lists
(:class:`ScheduledNetwork`, the scalar engine) or in arrays (:class:`ScheduledVectorNetwork`,
the vector engine). A broadcast stores the senders' payloads for the instant; a read applies
the block's hold changes due by then, then reads the held payloads."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .banks import neighbour_pairs
from .schedule import NO_IDS, Schedule


class ScheduledNetwork(Schedule):
    """The scalar engine's front end (:mod:`fwat_des.engine.cohorts.scalar`):
    :class:`fwat_des.engine.network.Network`'s calls, with payloads as they are sent (one per sender
    and instant) and, per link, the held
    payload in a list."""

    def __init__(self, sc, topology, t0_ns: int, h_ns: int, end_ns: int, *, sends: bool):
        super().__init__(sc, topology, t0_ns, h_ns, end_ns, sends=sends)
        self.held: list[Any] = [None] * self.n_links  # per link: the held payload, or None
        # whether the held payloads are kept (not for a caller that reads them otherwise:
        # ScalarCohorts.step_fwat on an ideal network)
        self.track_held = True
        self.held_k: list[int] = [0] * self.n_links  # per link: the held message's send instant
        # the payloads sent at instants pay_base, pay_base + 1, ..., n slots per instant (by
        # sender), kept while a message sent then may still be read; the current instant's
        # slots start at cur
        self.pay: list[Any] = []
        self.pay_base = 0
        self.cur = 0
        # the block's hold changes: (link, its payload's slot) pairs, their send instants
        self._changes: list[tuple[int, int]] = []
        self._uk: list[int] = []
        self._ins: dict[int, list[list[int]]] = {}  # id(neighbour lists) -> in-links

    def broadcast_many(self, srcs, adj, seq, t_ns: int, payloads) -> None:
        """Agents ``srcs`` send their ``payloads`` to their neighbours at ``t_ns``
        (:meth:`fwat_des.engine.network.Network.broadcast_many`): the block has the messages
        already; the payloads are kept for their reads."""
        pay, cur = self.sending(t_ns)
        for i, payload in zip(srcs, payloads, strict=True):
            pay[cur + i] = payload

    def held_many(
        self, dsts, adj, t_ns: int, *, inclusive: bool = True, field: int
    ) -> list[list[Any]]:
        """Field ``field`` of the payloads each of ``dsts`` holds from each of its neighbours
        ``adj[i]`` at ``t_ns`` (arrivals up to ``t_ns``, or strictly before it), in order,
        skipping those it holds none from (never heard, or heard longer ago than ``max_age``):
        :meth:`fwat_des.engine.network.Network.held_many`."""
        held, ins = self.holding(adj, t_ns, inclusive=inclusive)
        f = field
        if self.max_age_ns == math.inf:
            return [[p[f] for p in map(held.__getitem__, ins[i]) if p is not None] for i in dsts]
        oldest = t_ns - self.max_age_ns
        t0, h, held_k = self.t0, self.h, self.held_k
        return [
            [held[k][f] for k in ins[i] if held[k] is not None and t0 + held_k[k] * h >= oldest]
            for i in dsts
        ]

    def sending(self, t_ns: int) -> tuple[list[Any], int]:
        """Where the payloads sent at ``t_ns`` go: sender i's is ``pay[cur + i]``, for callers
        that put them there themselves
        (:meth:`fwat_des.engine.cohorts.scalar.ScalarCohorts.step_fwat`)."""
        if t_ns != self.cur_t:
            self._at(t_ns)
        return self.pay, self.cur

    def holding(self, adj, t_ns: int, *, inclusive: bool = True):
        """What is held at ``t_ns`` (arrivals up to it, or strictly before): the payload per
        link (``None``: nothing yet) and, per receiver, the links from its neighbours
        ``adj[i]``, in neighbour order. Ages are not checked: see :meth:`held_many`."""
        if t_ns != self.cur_t:
            self._at(t_ns)
        upto = self.upd_end[self.rp0 + inclusive]
        if self.applied < upto:
            self._apply(upto)
        ins = self._ins.get(id(adj))
        if ins is None:  # per receiver i, the links (j, i) from its neighbours, in their order
            src, dst = neighbour_pairs(adj)
            back = iter(self.link_id.require(dst, src).tolist())
            ins = self._ins[id(adj)] = [[next(back) for _ in nbrs] for nbrs in adj]
        return self.held, ins

    def _instant(self, k: int) -> None:
        self.cur = (k - self.pay_base) * self.n

    def _prepare(self, carried: np.ndarray) -> None:
        t0, h, n = self.t0, self.h, self.n
        uk = (self.upd_sent - t0) // h
        # forget the payloads no message still to be read was sent with; room for the block's
        keep = min(self.k0, int(uk.min())) if len(uk) else self.k0
        if len(self.fl[1]):
            keep = min(keep, int(self.fl[1].min() - t0) // h)
        if keep > self.pay_base:
            del self.pay[: (keep - self.pay_base) * n]
            self.pay_base = keep
        self.pay.extend([None] * ((self.k1 - self.k0) * n))
        if not self.track_held:
            return
        slots = (uk - self.pay_base) * n + self.banks.src[self.upd_link]
        # (pairs: a slice of them applied in 60 % of the time of two lists read by index)
        self._changes = list(zip(self.upd_link.tolist(), slots.tolist(), strict=True))
        if self.max_age_ns != math.inf:
            self._uk = uk.tolist()

    def _apply(self, upto: int) -> None:
        if not self.track_held:
            self.applied = upto
            return
        held, pay, first = self.held, self.pay, self.applied
        if self.max_age_ns == math.inf:  # (the held messages' ages are never asked)
            for link, slot in self._changes[first:upto]:
                held[link] = pay[slot]
        else:
            held_k = self.held_k
            for (link, slot), k in zip(
                self._changes[first:upto], self._uk[first:upto], strict=True
            ):
                held[link] = pay[slot]
                held_k[link] = k
        self.applied = upto

    def _forget(self, links: list[int]) -> None:
        for k in links:
            self.held[k] = None


class ScheduledVectorNetwork(Schedule):
    """The vector engine's front end (:mod:`fwat_des.engine.cohorts.vector`):
    :class:`fwat_des.engine.cohorts.network_vec.VectorNetwork`'s calls and arrays (``index``,
    ``held_pay``, :meth:`usable`), with the payloads in arrays, one row per sender and instant
    (the same payload goes to each of a sender's neighbours)."""

    def __init__(self, sc, topology, t0_ns, h_ns, end_ns, *, sends: bool, width: int = 2):
        super().__init__(sc, topology, t0_ns, h_ns, end_ns, sends=sends)
        self.index = self.link_id
        self.src = self.banks.src
        L = self.n_links
        self.held = np.zeros(L, dtype=bool)
        self.held_sent = np.zeros(L, dtype=np.int64)
        # per link, the held payload: ``width`` numbers (the engine's columns, e.g. x and e^s)
        self.held_pay = [np.zeros(L) for _ in range(width)]
        # the payloads a message still in flight or about to be held may carry, one row per
        # (instant k, sender i), keyed k·n + i: first those of the messages in flight at the
        # block's start (``_keys``, sorted), then the block's own, n rows an instant
        self._pay = [np.zeros(0) for _ in range(width)]
        self._keys = NO_IDS
        self._own = 0  # the key of the block's first own row
        self._rows = NO_IDS  # the hold changes' payload rows
        self._width = 0

    def begin(self, t_ns: int) -> None:
        """A cohort step at ``t_ns`` begins: the instant's block is worked out now, before the
        step makes its arrays (at 10⁵ agents the step's relative states and payloads, 0.2 KB an
        agent, were alive through the block's own peak)."""
        if t_ns != self.cur_t:
            self._at(t_ns)

    def broadcast_from(self, rows, links, seq, t_ns: int, pay) -> None:
        """Every agent sends at ``t_ns`` on ``links`` (the instant's, in send order; ``rows``:
        each one's sender) the payload columns ``pay`` (one entry per agent in each): kept
        for their reads, once per sender. (``seq``: the block's log has them already.)"""
        if t_ns != self.cur_t:
            self._at(t_ns)
        A, n = self._width, self.n
        if len(links) != A or len(pay[0]) != n:
            raise RuntimeError(
                f"{len(links)} messages from {len(pay[0])} agents sent at {t_ns} ns, the block has "
                f"{A} from {n}"
            )
        r = len(self._keys) + (self.rp0 // 2) * n
        for col, values in zip(self._pay, pay, strict=True):
            col[r : r + n] = values

    def deliver(self, t_ns: int, *, inclusive: bool = True) -> None:
        """The hold changes due by the read at ``t_ns`` (phase 2; phase 1 if not inclusive)."""
        if t_ns != self.cur_t:
            self._at(t_ns)
        self._apply(self.upd_end[self.rp0 + inclusive])

    def usable(self, links: np.ndarray, t_ns: int) -> np.ndarray:
        """Whether the receiver holds a message on each of ``links`` young enough to use."""
        ok = self.held[links]
        if not math.isinf(self.max_age_ns):
            ok &= (t_ns - self.held_sent[links]) <= self.max_age_ns
        return ok

    def _key(self, sent: np.ndarray, links: np.ndarray) -> np.ndarray:
        """The payload keys k·n + i of messages sent at ``sent`` (ns) on ``links``."""
        key = sent - self.t0
        key //= self.h
        key *= self.n
        key += self.src[links]
        return key

    def _row(self, keys: np.ndarray, carried: np.ndarray, C: int) -> np.ndarray:
        """The rows of payload ``keys`` in the store of a block whose own rows start at key
        ``self._own`` after its ``C`` carried ones (``carried``, sorted)."""
        own = self._own
        return np.where(keys >= own, C + keys - own, np.searchsorted(carried, keys))

    def _carry(self) -> np.ndarray:
        """The keys of the messages in flight, each once, sorted (a sender's payload of one
        instant rides on all its messages then). The messages are in send order (instant,
        then sender), so their keys come sorted; not relied on: a sort if they do not.
        (``np.unique`` hashes: 0.3 s for the 8·10⁵ keys of a block at 10⁵ agents, against
        10 ms here.)"""
        keys = self._key(self.fl[1], self.fl[2])
        if len(keys) > 1 and not (keys[1:] >= keys[:-1]).all():
            keys.sort()
        first = np.ones(len(keys), dtype=bool)
        np.not_equal(keys[1:], keys[:-1], out=first[1:])
        return keys[first]

    def _prepare(self, carried: np.ndarray) -> None:
        C = len(carried)
        # the carried messages' payloads, from the previous block's rows
        rows = self._row(carried, self._keys, len(self._keys))
        self._width = A = 0 if self.block_lost is None else self.block_lost.shape[1]
        size = C + ((self.k1 - self.k0) * self.n if A else 0)
        old, self._pay = self._pay, []
        while old:  # a column at a time, each old one gone once taken
            col = np.empty(size)
            np.take(old.pop(0), rows, out=col[:C])  # (no temporary of the carried payloads)
            self._pay.append(col)
        self._keys, self._own = carried, self.k0 * self.n
        self._rows = self._row(self._key(self.upd_sent, self.upd_link), carried, C)

    def _apply(self, upto: int) -> None:
        lo = self.applied
        if upto <= lo:
            return
        links, rows = self.upd_link[lo:upto], self._rows[lo:upto]
        self.held[links] = True
        if self.max_age_ns != math.inf:  # (the held messages' ages are never asked)
            self.held_sent[links] = self.upd_sent[lo:upto]
        for held, pay in zip(self.held_pay, self._pay, strict=True):
            held[links] = pay[rows]
        self.applied = upto

    def _forget(self, links: list[int]) -> None:
        self.held[np.array(links, dtype=np.int64)] = False
