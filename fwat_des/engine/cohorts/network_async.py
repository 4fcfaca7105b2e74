"""The network of an unsynchronised run (offsets, jitter) worked out a *window* at a time, for
the vector engine's windows (:mod:`fwat_des.engine.cohorts.vector_async`).

What the network does never depends on the states: each message's fate comes from its link's
streams, its send instant from its sender's clock. So, for a window of sample instants, every
message the window's samples send is known before any state is: its delay and loss (drawn on each
link in send order: :meth:`WindowNetwork.send`), its arrival, and — for each read of a link by its
receiver — which message the receiver holds then (:meth:`WindowNetwork.held`). The engine then
only moves payloads. The semantics are :mod:`fwat_des.engine.network`'s (read its docstring
first); ``tests/test_engines.py`` holds the tables to the agents engine's, bit for bit:

1. **send**: each link draws its messages' delays and losses from its own streams
   (:class:`~fwat_des.engine.cohorts.banks.LinkBanks`), in send order; a message sent in an
   outage is lost. A window's messages are logged in send order (the samples' event order, then
   neighbour order) when the window closes, only those the run sent (a run that diverged inside
   the window sent nothing after).
2. **arrival**: per link in arrival order (ties by send time), a message newer by send time than
   all delivered before is ``delivered`` and becomes the held one, else ``stale``. So at a read at
   R the receiver holds the newest (by send time) message that arrived by R — strictly before R
   for phase 1, up to R for phase 2 — if it is newer than what it held when the window opened,
   and that otherwise. Statuses are settled when the window closes, for arrivals up to its end.
3. **link removed** (:meth:`WindowNetwork.remove_edges`, between windows: a window never
   crosses a topology switch): arrivals before the removal are delivered, the receiver forgets
   the held message, what is in flight is dropped (``link_down``) or left to arrive.
4. **end of run** (:meth:`WindowNetwork.finish`): arrivals up to the stop are delivered, the rest
   stay in flight.

A payload lives in one array space per column (:attr:`WindowNetwork.pay`): the message each link
held when the window opened (``[0, L)``), the messages in flight then (``[L, L + F)``), the
window's samples (``[L + F, L + F + S)``: the engine writes each sample's payload there), and a
last slot for "none" (never used unmasked).
"""

from __future__ import annotations

import math

import numpy as np

from ...model.clock import to_ns
from ...scenario.schema import Scenario
from ..network import DELIVERED, IN_FLIGHT, LINK_DOWN, LOST, STALE, message_counts
from .banks import LinkBanks
from .network_vec import VectorMessageLog, arrival_order

_NEVER = -(2**62)
_NO = np.zeros(0, dtype=np.int64)


class WindowNetwork(LinkBanks):
    """:class:`LinkBanks`, with each link's held message and the messages in flight in arrays
    (sorted by link, then send order), and the current window's messages."""

    def __init__(self, sc: Scenario, pairs: np.ndarray, samples_per_agent: int, width: int = 2):
        super().__init__(sc, pairs, samples_per_agent)
        L = self.n_links
        net = sc.network
        self.width = width
        self.drop_on_removal = net.on_link_removed == "drop"
        self.max_age_ns = math.inf if math.isinf(net.max_age) else to_ns(net.max_age)
        self.log = VectorMessageLog(sc.log.messages, L * samples_per_agent)
        # per link: whether the receiver holds a message, the newest send time ever delivered
        # (the held one's while one is held), the held payload
        self.held_flag = np.zeros(L, dtype=bool)
        self.newest_sent = np.full(L, _NEVER, dtype=np.int64)
        self.held_pay = np.zeros((width, L))
        # in flight: arrival, send time, link, id, payload; sorted by link, then id
        self.fl: tuple[np.ndarray, ...] = (_NO, _NO, _NO, _NO)
        self.fl_pay = np.zeros((width, 0))
        self.next_id = 0
        self.pay = np.zeros((width, 1))
        self.base = L  # where the window's samples' payloads begin in ``pay``

    # a window ---------------------------------------------------------------------------
    def send(self, span, link, start, count, sent, slot) -> None:
        """A window (``span``: its first and last instants and its number of samples) begins,
        with its messages, by link then send order: ``count[k]`` on link ``link[k]``
        (distinct, increasing), from ``start[k]`` on in the arrays of their send instants
        ``sent`` and of the payload slots of the samples that send them, ``slot`` (their index
        in :attr:`pay` less :attr:`base`). Draws their fates (each link's in send order: round
        r is every link's r-th message) and prepares the reads (:meth:`held`)."""
        self._span, self._samples = span[:2], span[2]
        m = len(sent)
        delay = np.zeros(m, dtype=np.int64)
        lost = np.zeros(m, dtype=bool)
        full = int(count.min()) if len(count) else 0
        most = int(count.max()) if len(count) else 0
        if most > full and self.ragged(most):  # each link its own count: one call
            rounds = np.arange(most, dtype=np.int64)[:, None]
            sends = rounds < count
            at = np.where(sends, start + rounds, 0)  # (0: a pad, its fate not used)
            d, lo = self.fates(link, sent[at], count)
            delay[at[sends]], lost[at[sends]] = d[sends], lo[sends]
            full = most
        elif full:  # the rounds every link sends in: one call
            at = start[None, :] + np.arange(full, dtype=np.int64)[:, None]
            delay[at], lost[at] = self.fates(link, sent[at])
        for r in range(full, most):  # then round by round
            on = np.flatnonzero(count > r)
            at = start[on] + r
            d, lo = self.fates(link[on], sent[at][None, :])
            delay[at], lost[at] = d[0], lo[0]
        self.w = (np.repeat(link, count), sent, sent + delay, lost, slot)
        self._prepare()

    def _prepare(self) -> None:
        """The candidates of the window's reads: the messages in flight and the window's not
        lost, newer than what their links held, by link then send order, each with the earliest
        arrival among it and its link's later ones (a read at R holds the last candidate whose
        earliest arrival is by R)."""
        link, sent, arr, lost, slot = self.w
        L, F = self.n_links, len(self.fl[0])
        self.base = L + F
        pay = np.empty((self.width, L + F + self._samples + 1))
        pay[:, :L] = self.held_pay
        pay[:, L : L + F] = self.fl_pay
        pay[:, -1] = 0.0
        self.pay = pay
        keep = ~lost
        f_arr, f_sent, f_link, _ids = self.fl
        newer = f_sent > self.newest_sent[f_link]  # (the window's are: sent after any before)
        c_link = np.concatenate([f_link[newer], link[keep]])
        c_sent = np.concatenate([f_sent[newer], sent[keep]])
        c_arr = np.concatenate([f_arr[newer], arr[keep]])
        c_src = np.concatenate([np.arange(L, L + F, dtype=np.int64)[newer], self.base + slot[keep]])
        by_link = np.argsort(c_link, kind="stable")  # (two sorted runs: in flight, window)
        c_link, c_sent, c_arr, c_src = (a[by_link] for a in (c_link, c_sent, c_arr, c_src))
        lo, hi = self._span
        width = hi - lo + 3
        key = c_link * width + np.clip(c_arr - (lo - 1), 0, width - 1)
        # (a later link's keys are all larger: the minimum never crosses into an earlier link)
        self.c_key = np.minimum.accumulate(key[::-1])[::-1] if len(key) else key
        self.c_sent, self.c_src, self.c_width, self.c_lo = c_sent, c_src, width, lo

    def held(self, links: np.ndarray, at: np.ndarray, *, inclusive: bool):
        """Per read (link, instant): the held payload's index in :attr:`pay` (the last slot if
        none) and whether it is usable there (held, and not older than ``max_age``)."""
        q = links * self.c_width + (at - (self.c_lo - 1))
        p = np.searchsorted(self.c_key, q, side="right" if inclusive else "left") - 1
        if len(self.c_key):
            pc = np.maximum(p, 0)
            found = (p >= 0) & (self.c_key[pc] >= links * self.c_width)
            src = np.where(found, self.c_src[pc], links)
            sent = np.where(found, self.c_sent[pc], self.newest_sent[links])
        else:
            found = np.zeros(links.shape, dtype=bool)
            src, sent = links, self.newest_sent[links]
        ok = found | self.held_flag[links]
        if not math.isinf(self.max_age_ns):
            ok &= (at - sent) <= self.max_age_ns
        return np.where(ok, src, self.pay.shape[1] - 1), ok

    def close(self, sent_by: int | None, settle_at: int, seq: np.ndarray, order) -> None:
        """The window ends: its messages sent up to ``sent_by`` (all if None) are logged —
        with their senders' ``seq`` (one per message), in send order (``order()``: the
        messages' positions in it, asked for only to log them) — and join those in flight;
        then every arrival up to ``settle_at`` is settled."""
        link, sent, arr, lost, slot = self.w
        if sent_by is not None:
            ran = sent <= sent_by
            link, sent, arr, lost, slot, seq = (a[ran] for a in (link, sent, arr, lost, slot, seq))
        m = len(link)
        if m:
            log = self.log
            n_lost = int(np.count_nonzero(lost))
            log.count(m, n_lost)
            if log.record:
                by_send = order(sent_by)
                ids = np.empty(m, dtype=np.int64)
                lk = link[by_send]
                ids[by_send] = log.new(
                    self.src[lk],
                    self.dst[lk],
                    seq[by_send],
                    sent[by_send],
                    arr[by_send],
                    np.where(lost[by_send], np.int8(LOST), np.int8(IN_FLIGHT)),
                )
            else:
                ids = np.arange(self.next_id, self.next_id + m, dtype=np.int64)
            self.next_id += m
        else:
            ids = _NO
        # what arrives by ``settle_at`` is settled: those in flight, then the window's (on a
        # link, all newer than those in flight), each by link in send order; the rest stays in
        # flight (merged by link). A payload by its index in ``pay``: in flight from L on, the
        # window's from ``base`` on
        L, F = self.n_links, len(self.fl[0])
        keep = ~lost
        now_w, later_w = keep & (arr <= settle_at), keep & (arr > settle_at)
        now_c = self.fl[0] <= settle_at
        at_c = np.arange(L, L + F, dtype=np.int64)
        window = (arr, sent, link, ids, self.base + slot)
        c_arr, c_sent, c_link, c_ids, c_at = (a[now_c] for a in (*self.fl, at_c))
        w_arr, w_sent, w_link, w_ids, w_at = (a[now_w] for a in window)
        flying = zip((*self.fl, at_c), window, strict=True)
        parts = [np.concatenate([a[~now_c], b[later_w]]) for a, b in flying]
        by_link = np.argsort(parts[2], kind="stable")  # (two sorted runs)
        f_arr, f_sent, f_link, f_ids, f_at = (a[by_link] for a in parts)
        self.fl = (f_arr, f_sent, f_link, f_ids)
        pay = self.pay
        self.fl_pay = pay.take(f_at, axis=1)  # (take: pay[:, f_at]'s values, faster)
        self.w = (_NO, _NO, _NO, np.zeros(0, dtype=bool), _NO)
        # (one of the window's arriving first on a link makes those in flight after it stale)
        first = _first_arrivals(w_link, w_arr, L)[c_link]
        self._arrive(c_arr, c_sent, c_link, c_ids, lambda held: pay.take(c_at[held], axis=1), first)
        self._arrive(w_arr, w_sent, w_link, w_ids, lambda held: pay.take(w_at[held], axis=1))

    # arrivals -----------------------------------------------------------------------------
    def _settle(self, due: np.ndarray) -> None:
        """The messages in flight ``due`` arrive."""
        sel = np.flatnonzero(due)
        if not len(sel):
            return
        arr, sent, link, ids = (a[sel] for a in self.fl)
        pay = self.fl_pay.take(sel, axis=1)
        rest = ~due
        self.fl = tuple(a[rest] for a in self.fl)
        self.fl_pay = self.fl_pay[:, rest]
        self._arrive(arr, sent, link, ids, lambda held: pay.take(held, axis=1))

    def _arrive(self, arr, sent, link, ids, pays, bound=None) -> None:
        """Messages arrive (by link, send order on each; ``pays(positions)``: their payloads;
        ``bound``: :func:`arrival_order`'s): their statuses, and what each link holds after."""
        if not len(link):
            return
        prior = self.newest_sent[link]
        delivered, last = arrival_order(link, sent, arr, prior, by_link=True, bound=bound)
        held = np.flatnonzero(last)
        self.held_flag[link[held]] = True
        self.newest_sent[link[held]] = sent[held]
        self.held_pay[:, link[held]] = pays(held)
        log = self.log
        if log.record:
            new = np.where(delivered, np.int8(DELIVERED), np.int8(STALE))
            log.settle(ids, new, len(ids))
        else:
            log.arrived(len(ids), int(np.count_nonzero(delivered)))

    def remove_edges(self, edges: list[tuple[int, int]], t_ns: int) -> None:
        """The undirected edges ``edges`` disappear at ``t_ns`` (between two windows)."""
        self._settle(self.fl[0] < t_ns)
        gone = self.index.both_ways(edges)
        if not gone:
            return
        gone_a = np.array(gone, dtype=np.int64)
        self.held_flag[gone_a] = False  # the receivers forget their neighbours' messages
        if self.drop_on_removal:
            down = np.isin(self.fl[2], gone_a)
            if down.any():
                ids = self.fl[3][down] if self.log.record else None
                self.log.settle(ids, LINK_DOWN, int(down.sum()))
                self.fl = tuple(a[~down] for a in self.fl)
                self.fl_pay = self.fl_pay[:, ~down]

    def finish(self, t_ns: int) -> None:
        self._settle(self.fl[0] <= t_ns)

    def counts(self) -> dict[str, int]:
        return message_counts(self.log)


def _first_arrivals(link: np.ndarray, arr: np.ndarray, n_links: int) -> np.ndarray:
    """Per link, the earliest of the arrivals ``arr`` on it (messages sorted by ``link``; a
    link with none: never)."""
    out = np.full(n_links, -_NEVER, dtype=np.int64)
    if len(link):
        starts = np.flatnonzero(np.append(True, link[1:] != link[:-1]))
        out[link[starts]] = np.minimum.reduceat(arr, starts)
    return out
