"""Every directed link's message fates — delay and loss, drawn from the link's own keyed
streams — for many links at once (:class:`LinkBanks`): exactly the values
:class:`fwat_des.engine.network.Link` draws one message at a time (the models of
:mod:`fwat_des.model.links`, through :class:`fwat_des.model.streams.StreamBank`). Both vector
networks draw from them: :mod:`.schedule` (a synchronous run, worked out ahead) and
:mod:`.network_vec` (partial cohorts)."""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from functools import cached_property
from typing import Any

import numpy as np

from ...model.clock import NS_PER_S
from ...model.edges import directed_keys, pair_arrays
from ...model.graphs import NeighbourLists
from ...model.links import (
    DELAYS,
    LOSSES,
    BernoulliLoss,
    ConstantDelay,
    ExponentialDelay,
    GilbertElliottLoss,
    LognormalDelay,
    NoLoss,
    UniformDelay,
)
from ...model.streams import PCG_ROWS_FROM, StreamBank, streams
from ...scenario.schema import Scenario
from ..network import (
    FATE_BLOCK,
    link_specs,
    outages_ns,
)

#: the models whose raw draws a bank scales for many links at once (their exact classes: a
#: subclass may draw otherwise); every other model draws link by link (:class:`ModelDraws`)
BANKED_DELAYS = (UniformDelay, ExponentialDelay, LognormalDelay)


class ModelDraws:
    """The draws of one model on many links, each link its own instance on its own stream,
    drawing :data:`~fwat_des.engine.network.FATE_BLOCK` values at a time as
    :class:`fwat_des.engine.network.Link` does: the same numbers, for any model."""

    def __init__(self, models: list[Any], method: str, dtype: Any):
        self.models = models
        self._method = method  # "block_ns" or "block"
        self._bufs = [np.empty(0, dtype=dtype) for _ in models]
        self._pos = [0] * len(models)
        self.dtype = dtype

    def take_block(self, rows: np.ndarray, k: int) -> np.ndarray:
        """The next ``k`` draws of each of ``rows``, shape (k, len(rows))."""
        out = np.empty((k, len(rows)), dtype=self.dtype)
        for j, r in enumerate(rows.tolist()):
            got = 0
            while got < k:
                buf, p = self._bufs[r], self._pos[r]
                if p == len(buf):
                    buf = self._bufs[r] = getattr(self.models[r], self._method)(FATE_BLOCK)
                    p = 0
                n = min(k - got, len(buf) - p)
                out[got : got + n, j] = buf[p : p + n]
                self._pos[r] = p + n
                got += n
        return out


def _link_models(kind: str, cls: Any, spec: Any, seed: int, pairs: np.ndarray) -> list[Any]:
    """One instance of ``cls`` per link of ``pairs``, on the link's own stream."""
    params = spec.params()
    rngs = streams(seed, kind, pairs) if cls.uses_rng else [None] * len(pairs)
    return [
        cls(params, rng, link=(int(a), int(b)))
        for rng, (a, b) in zip(rngs, pairs.tolist(), strict=True)
    ]


#: values buffered in one bank, over all its rows (≈ 16 MB of doubles), and in a bank of
#: PCG_ROWS_FROM rows or more (≈ 8 MB): at 10⁵ agents of degree 6, 2 a link (13 held 1.2 KB an
#: agent in two banks, 3 held 288 bytes). Banks that long step their streams in numpy, at a
#: cost per value whatever the block, so that a short block costs no speed
BANK_VALUES, LONG_BANK_VALUES = 2**21, 2**20


class LinkIndex:
    """The numbers of the directed links ``(i, j)`` among ``n`` agents: link k is the k-th
    smallest key ``i·n + j``. Looked up by pair (``index[(i, j)]``, ``get``, ``in``) or many
    pairs at once (:meth:`ids`); 8 bytes a link (a dict of tuples was about 170 at 10⁵
    agents)."""

    __slots__ = ("keys", "n")

    def __init__(self, pairs: np.ndarray, n: int, keys: np.ndarray | None = None):
        """``keys``: the pairs' keys, if the caller has them (held, not copied)."""
        self.n = max(int(n), 1)
        self.keys = pairs[:, 0] * self.n + pairs[:, 1] if keys is None else keys
        if len(self.keys) != len(pairs):
            raise ValueError("the keys must be the pairs'")
        if len(self.keys) > 1 and not (np.diff(self.keys) > 0).all():
            raise ValueError("the links must be given sorted by (i, j), each once")

    def __len__(self) -> int:
        return len(self.keys)

    def ids(self, src: Any, dst: Any) -> np.ndarray:
        """The number of each link ``(src[k], dst[k])``, −1 where it is not a link."""
        src, dst = np.asarray(src, dtype=np.int64), np.asarray(dst, dtype=np.int64)
        if not len(self.keys):
            return np.full(src.shape, -1, dtype=np.int64)
        q = src * self.n + dst
        pos = np.minimum(self._positions(q.ravel()).reshape(q.shape), len(self.keys) - 1)
        found = (self.keys[pos] == q) & (src >= 0) & (dst >= 0) & (dst < self.n)
        return np.where(found, pos, -1)

    #: from this many keys on a lookup sorts them first: numpy's binary search of 6·10⁵
    #: unsorted keys among 6·10⁵ (every link's reverse, at 10⁵ agents) takes 0.4 s, of the
    #: same keys sorted 0.03 s, the sort 0.13 s
    SORT_FROM = 4096

    def _positions(self, q: np.ndarray) -> np.ndarray:
        """``searchsorted(keys, q)``: for many keys out of order, in sorted order; for the
        links' own keys in their order (a graph's send order), their numbers directly."""
        keys = self.keys
        if len(q) == len(keys) and np.array_equal(q, keys):
            return np.arange(len(q), dtype=np.int64)
        if len(q) < self.SORT_FROM or bool((q[1:] >= q[:-1]).all()):
            return np.searchsorted(keys, q)
        order = np.argsort(q)
        pos = np.empty(len(q), dtype=np.int64)
        pos[order] = self._positions(q[order])
        return pos

    def require(self, src: Any, dst: Any) -> np.ndarray:
        """:meth:`ids` of pairs that must all be links (KeyError naming the first that is not)."""
        ids = self.ids(src, dst)
        missing = np.flatnonzero(ids < 0)
        if len(missing):
            k = int(missing[0])
            raise KeyError((int(np.ravel(src)[k]), int(np.ravel(dst)[k])))
        return ids

    def both_ways(self, edges: Any) -> list[int]:
        """The links ``(i, j)`` then ``(j, i)`` of each edge, those that are links."""
        e = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
        ids = self.ids(np.column_stack([e[:, 0], e[:, 1]]), np.column_stack([e[:, 1], e[:, 0]]))
        ids = ids.ravel()
        return ids[ids >= 0].tolist()

    def get(self, pair: tuple[int, int], default: Any = None) -> Any:
        k = int(self.ids([pair[0]], [pair[1]])[0])
        return default if k < 0 else k

    def __getitem__(self, pair: tuple[int, int]) -> int:
        k = self.get(pair)
        if k is None:
            raise KeyError(pair)
        return k

    def __contains__(self, pair: object) -> bool:
        return isinstance(pair, tuple) and self.get(pair) is not None


#: values per row at most: a refill of a bank of generators costs a Python call a row, so a
#: row's block is as long as the budget allows (a 1000-agent network of degree 6: 349 values, a
#: 300-sample run one refill, not two), up to this
MAX_BLOCK = 1024


def _all(sel: np.ndarray | None) -> Any:
    """:meth:`LinkBanks._select`'s positions as an index (None: every link)."""
    return slice(None) if sel is None else sel


def bank_block(rows: int, draws_needed: int) -> int:
    """Values per row: up to :data:`MAX_BLOCK`, fewer for many rows or short runs (speed only)."""
    budget = BANK_VALUES if rows < PCG_ROWS_FROM else LONG_BANK_VALUES
    return max(2, min(MAX_BLOCK, budget // max(rows, 1), draws_needed))


class LinkBanks:
    """Every directed link of the schedule's graphs, numbered, with its delay and loss models
    (banks of its streams' draws, :class:`fwat_des.model.streams.StreamBank`) and its outages."""

    def __init__(self, sc: Scenario, pairs: Any, samples_per_agent: int, keys=None):
        """``pairs``: the directed links ``(i, j)``, sorted (:func:`directed_pairs`);
        ``keys``: their keys i·n + j, if the caller has them (:class:`LinkIndex`)."""
        self.n_links = L = len(pairs)
        arr = np.asarray(pairs, dtype=np.int64).reshape(L, 2)
        self.src = arr[:, 0].copy()
        self.index = LinkIndex(arr, sc.agents.n, keys)
        net = sc.network
        # outages: (start, end, links or None for all)
        self.outages = [
            (a, b, None if key is None else np.array([self.index.get(key, -1)]))
            for key, spans in outages_ns(sc).items()
            for a, b in spans
        ]
        self._setup_delays(sc.seed, arr, self._groups(net, 0), samples_per_agent)
        self._setup_losses(sc.seed, arr, self._groups(net, 1), samples_per_agent)

    @property
    def ideal(self) -> bool:
        """Whether every message arrives the instant it is sent and none is lost: zero
        constant delays, no loss model, no outage (the paper's faithful form)."""
        drawn = self.delay_groups or self.delay_models or self.loss_models or self.outages
        return not (drawn or self.bern_groups or self.ge_groups or self.delay_const.any())

    @cached_property
    def dst(self) -> np.ndarray:
        """Each link's receiver (asked for by the message log only: not held otherwise)."""
        return self.index.keys % self.index.n

    # models: links grouped by their (shared) spec object -----------------------------------
    def _groups(self, net: Any, which: int) -> list[tuple[Any, np.ndarray]]:
        """The links by the delay (``which`` 0) or loss (1) spec they draw from: the
        ``[network]`` one, and each ``[[network.links]]`` override's own (links in order).
        Per override, not per link: a 10⁵-agent network has 6·10⁵ links and a few overrides."""
        default = link_specs(net, None)[which]
        own: dict[int, tuple[Any, list[int]]] = {}
        for lk in net.links:
            k = self.index.get((lk.src, lk.dst))
            spec = link_specs(net, lk)[which]
            if k is not None and spec is not default:
                own.setdefault(id(spec), (spec, []))[1].append(k)
        rows = np.ones(self.n_links, dtype=bool)
        for _spec, ks in own.values():
            rows[ks] = False
        groups = [(default, np.flatnonzero(rows))] if rows.any() else []
        return groups + [(spec, np.array(sorted(ks), dtype=np.int64)) for spec, ks in own.values()]

    def _setup_delays(self, seed, pairs, groups, samples):
        self.delay_const = np.zeros(self.n_links, dtype=np.int64)
        self.delay_groups = []  # (links, bank)
        self.delay_models = []  # (links, ModelDraws): models drawn link by link
        for spec, links in groups:
            cls = DELAYS[spec.model]
            if cls not in (ConstantDelay, *BANKED_DELAYS):
                models = _link_models("delay", cls, spec, seed, pairs[links])
                self.delay_models.append((links, ModelDraws(models, "block_ns", np.int64)))
                continue
            model = cls(spec.params(), None)
            if isinstance(model, ConstantDelay):  # (uses_rng False: no stream)
                self.delay_const[links] = model.value_ns
                continue
            self.delay_const[links] = model.offset_ns
            block = bank_block(self.n_links, samples)
            uniform = type(model) is UniformDelay  # its raw draws are Generator.random's
            bank = StreamBank(seed, "delay", pairs[links], model.raw, block, model.scale, uniform)
            self.delay_groups.append((links, bank))
        self._delay_rows = self._row_maps(self.delay_groups)
        self._delay_model_rows = self._row_maps(self.delay_models)

    def _setup_losses(self, seed, pairs, groups, samples):
        L = self.n_links
        self.bern_groups = []  # (links, bank, p)
        self.ge_groups = []  # (links, bank, loss_good, loss_bad, p_gb, p_bg, bad)
        self.loss_models = []  # (links, ModelDraws): models drawn link by link

        def uniforms(rng, out):
            rng.random(out=out)

        for spec, links in groups:
            cls = LOSSES[spec.model]
            if cls is NoLoss:
                continue
            if cls is BernoulliLoss:
                block = bank_block(L, samples)
                bank = StreamBank(seed, "loss", pairs[links], uniforms, block, uniform=True)
                self.bern_groups.append((links, bank, spec.params().p))
            elif cls is not GilbertElliottLoss:
                models = _link_models("loss", cls, spec, seed, pairs[links])
                self.loss_models.append((links, ModelDraws(models, "block", np.bool_)))
            else:  # gilbert_elliott: one draw for the first state, two per message
                spec = spec.params()
                block = bank_block(L, 2 * samples + 1)
                bank = StreamBank(seed, "loss", pairs[links], uniforms, block, uniform=True)
                total = spec.p_gb + spec.p_bg
                p_bad = spec.p_gb / total if total > 0 else 0.0
                bad = bank.take(np.arange(len(links)))[:, 0] < p_bad
                self.ge_groups.append(
                    (links, bank, spec.loss_good, spec.loss_bad, spec.p_gb, spec.p_bg, bad)
                )
        self._bern_rows = self._row_maps(self.bern_groups)
        self._ge_rows = self._row_maps(self.ge_groups)
        self._loss_model_rows = self._row_maps(self.loss_models)

    def _row_maps(self, groups) -> tuple[np.ndarray, np.ndarray] | None:
        """For each link: its group (−1 if none) and its row in the group's bank; None if no
        group, or one of every link (whose rows are the links: :meth:`_select`; two arrays a
        link, 192 bytes an agent at 10⁵ agents of degree 6, for the delay and loss banks)."""
        if not groups or len(groups[0][0]) == self.n_links:
            return None
        group = np.full(self.n_links, -1, dtype=np.int64)
        row = np.zeros(self.n_links, dtype=np.int64)
        for g, (links, *_rest) in enumerate(groups):
            group[links] = g
            row[links] = np.arange(len(links))
        return group, row

    def _select(self, links: np.ndarray, rows_map, g: int, group_links: np.ndarray):
        """(positions in ``links`` of group g's links or None for all of them, bank rows)."""
        if len(group_links) == self.n_links:  # the group is every link: rows are link ids
            return None, links
        group, row = rows_map
        sel = np.flatnonzero(group[links] == g)
        return sel, row[links[sel]]

    def _lost_ge(self, links: np.ndarray) -> np.ndarray:
        """The Gilbert–Elliott links' next message each: lost? (the others: False)."""
        lost = np.zeros(len(links), dtype=bool)
        for g, (group_links, bank, good, bad_p, p_gb, p_bg, bad) in enumerate(self.ge_groups):
            sel, rows = self._select(links, self._ge_rows, g, group_links)
            u = bank.take(rows, 2)
            state = bad[rows]
            out = u[:, 0] < np.where(state, bad_p, good)
            bad[rows] = state ^ (u[:, 1] < np.where(state, p_bg, p_gb))
            if sel is None:
                lost = out
            else:
                lost[sel] = out
        return lost

    def begin(self, t_ns: int) -> None:
        """A cohort step at ``t_ns`` begins (a network that works its messages out as they are
        sent has nothing to do here; :class:`~.schedule_fronts.ScheduledVectorNetwork` works
        out the instant's block)."""

    def _block(self) -> int | None:
        """The shortest block of the banks (None without one)."""
        blocks = [bank.block for _l, bank, *_r in self.delay_groups + self.bern_groups]
        return min(blocks) if blocks else None

    def ragged(self, rounds: int) -> bool:
        """Whether :meth:`fates` can draw up to ``rounds`` messages a link, each link a count
        of its own, in one call: every random model drawn from a bank (not link by link, not a
        Markov chain), and ``rounds`` within a block."""
        block = self._block()
        banked = not (self.delay_models or self.loss_models or self.ge_groups)
        return banked and (block is None or rounds <= block)

    def fates(
        self, links: np.ndarray, t_ns: np.ndarray, counts: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """The delays (ns) and losses of the messages on each of ``links`` (distinct) sent at
        the instants ``t_ns`` — shape (count,), increasing, or (count, len(links)), each
        message's own — as arrays of shape (count, len(links)): each link's next draws, a bank
        block at a time. Both are drawn for every message, so that neither
        stream depends on the other; a message sent in one of its link's outages is lost
        whatever its draw. With ``counts`` (where :meth:`ragged`), link k sends only its first
        ``counts[k]`` messages: its entries past them are not its draws."""
        count = len(t_ns)
        d = np.repeat(self.delay_const[links][None, :], count, axis=0)
        lost = np.zeros((count, len(links)), dtype=bool)
        if counts is not None:
            assert self.ragged(count), "fates: counts of their own only from banks"
            self._banked(links, d, lost, 0, counts)
        else:
            step = self._block() or count
            for c0 in range(0, count, step):
                c = min(step, count - c0)
                self._banked(links, d, lost, c0, c)
                for g, (group_links, draws) in enumerate(self.delay_models):
                    sel, rows = self._select(links, self._delay_model_rows, g, group_links)
                    if sel is None or len(sel):
                        d[c0 : c0 + c, _all(sel)] += draws.take_block(rows, c)
                for g, (group_links, draws) in enumerate(self.loss_models):
                    sel, rows = self._select(links, self._loss_model_rows, g, group_links)
                    if sel is None or len(sel):
                        lost[c0 : c0 + c, _all(sel)] = draws.take_block(rows, c)
        if self.ge_groups:  # a Markov chain: message by message (never with counts)
            for c in range(count):
                lost[c] |= self._lost_ge(links)
        self._outages(links, t_ns, lost)
        return d, lost

    def _banked(self, links, d, lost, c0: int, k) -> None:
        """The banks' draws into rows ``c0`` on of ``d`` and ``lost``: ``k`` for each link (an
        int, or one count for each link)."""

        def take(bank, sel, rows):
            if np.ndim(k):  # (a count for each link)
                return bank.take(rows, k if sel is None else k[sel]).T
            return bank.take_block(rows, k)

        for g, (group_links, bank) in enumerate(self.delay_groups):
            sel, rows = self._select(links, self._delay_rows, g, group_links)
            draw = np.rint(take(bank, sel, rows) * NS_PER_S).astype(np.int64)
            d[c0 : c0 + len(draw), _all(sel)] += draw
        for g, (group_links, bank, p) in enumerate(self.bern_groups):
            sel, rows = self._select(links, self._bern_rows, g, group_links)
            out = take(bank, sel, rows) < p
            lost[c0 : c0 + len(out), _all(sel)] = out

    def _outages(self, links: np.ndarray, t_ns: np.ndarray, lost: np.ndarray) -> None:
        """Messages sent in one of their link's outages are lost (``lost`` set in place)."""
        for lo, hi, jammed in self.outages:
            during = (t_ns >= lo) & (t_ns < hi)
            if not during.any():
                continue
            if t_ns.ndim == 2:  # (each message its own send instant)
                lost |= during if jammed is None else during & np.isin(links, jammed)
                continue
            on = slice(None) if jammed is None else np.isin(links, jammed)
            lost[np.ix_(during, np.arange(len(links))[on])] = True


# the links of a topology's graphs --------------------------------------------------------


def directed_link_keys(topology) -> np.ndarray:
    """Every directed link of the graphs the schedule uses as its key ``i·n + j``, sorted: the
    links' numbering. (Sorted and made unique in numpy: a set of 6·10⁵ tuples and its sort took
    3 s at 10⁵ agents; for one graph, its cached :func:`directed_keys` themselves.)"""
    n = max(topology.n, 1)
    graphs = [topology.graphs[g] for g in topology.used_graphs]
    keys = [directed_keys(edges, n) for edges in graphs if edges]
    if not keys:
        return np.zeros(0, dtype=np.int64)
    return keys[0] if len(keys) == 1 else np.unique(np.concatenate(keys))


def directed_pairs(topology) -> np.ndarray:
    """:func:`directed_link_keys` as rows ``(i, j)`` of an int64 array."""
    return np.column_stack(pair_arrays(directed_link_keys(topology), max(topology.n, 1)))


def neighbour_pairs(adj: Sequence[list[int]]) -> tuple[np.ndarray, np.ndarray]:
    """The links ``(i, j)`` of neighbour lists, in their order (sender, then neighbour), as
    the arrays of their senders and receivers (a topology's lists know them:
    :class:`~fwat_des.model.graphs.NeighbourLists`)."""
    if isinstance(adj, NeighbourLists):
        return adj.pairs()
    deg = degrees(adj)
    src = np.repeat(np.arange(len(adj), dtype=np.int64), deg)
    dst = np.fromiter(itertools.chain.from_iterable(adj), dtype=np.int64, count=int(deg.sum()))
    return src, dst


def degrees(adj: Sequence[list[int]]) -> np.ndarray:
    """Every agent's number of neighbours in neighbour lists (int64; a topology's lists know
    them without being read)."""
    if isinstance(adj, NeighbourLists):
        return adj.degrees()
    return np.fromiter(map(len, adj), dtype=np.int64, count=len(adj))
