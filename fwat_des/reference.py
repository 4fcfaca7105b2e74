"""Centralised reference solutions in matrix form, for the single-integrator laws (SPEC §1.1).

Two solutions of the same scenario, both computed on the whole state vector ``x`` (shape
``(n,)``) with the graph Laplacian ``L = BᵀB`` and the oriented incidence matrix ``B``
(row ``e = (i, j)``, ``i < j``: +1 at ``i``, −1 at ``j``), never with per-agent sums, so that
their agreement with the per-agent DES engine means something:

* :func:`sampled` — the lock-step sampled-data system ``x_{k+1} = x_k + h·u(t_k, x_k)`` on the
  integer clock (synchronous, zero delay, lossless, exact sensing), on the engine's log grid;
* :func:`continuous` — the continuous-time solution ``ẋ = u(t, x)``; laws with a terminal time
  ``tf`` are integrated in the time scale ``τ`` where they are autonomous.

The laws in matrix form, with ``g = c/(tf − t)`` (``c = eta`` or ``kappa``) for ``t < tf`` and
``u = 0`` for ``t ≥ tf``::

    fwat         u = g · L e^{−Lx}                     (paper eq. our_consensus_law)
    pal          u = −g · (1 − e^{−Lx})                (paper eq. Pal_consensus_law)
    pt-linear    u = −g · L x
    linear       u = −k · L x                          (all t)
    finite-time  u = −k · Bᵀ sig(Bx)^α                 (all t)
    fixed-time   u = −Bᵀ [a·sig(Bx)^μ + b·sig(Bx)^ν]   (all t)

with ``sig(y)^a = sign(y)|y|^a`` element-wise. Since ``s = −Lx`` these are SPEC §1.1's
per-agent forms, e.g. ``(L e^{s})_i = Σ_j (e^{s_i} − e^{s_j})``.

Scenarios whose dynamics is not ``"single"`` (law fwat-double: double integrators and
unicycle hands) are passed on to :mod:`fwat_des.reference_second`.

Guards (``[protocol.guard]``, SPEC §2): ``gain_cap`` makes ``g = min(c/(tf − t), gain_cap)``
(laws with tf only); ``freeze_before = ε`` makes ``u = 0`` for ``t ≥ tf − ε`` (every law);
``input_limit`` clips ``u`` element-wise to ``[−limit, limit]`` after the law.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray
from scipy.integrate import solve_ivp
from scipy.sparse.csgraph import connected_components

from .clock import NS_PER_S, log_times_ns, to_ns, to_s
from .graphs import Topology
from .initial import initial_states
from .scenario import LAW_PARAMETERS, Scenario, validated

_csr_matvec: Callable[..., None] | None
try:  # the kernel behind ``L @ x`` for CSR: ~2 µs less per product than the operator's checks
    from scipy.sparse._sparsetools import csr_matvec as _csr_matvec
except ImportError:  # pragma: no cover - a SciPy that moved it: ``L @ x``, the same numbers
    _csr_matvec = None

__all__ = ["LAWS", "SINGLE_LAWS", "SPARSE_ABOVE", "TF_LAWS", "continuous", "sampled"]

#: The single-integrator laws this module solves itself.
SINGLE_LAWS = ("fwat", "pal", "pt-linear", "linear", "finite-time", "fixed-time")
#: Every law with a reference (fwat-double: double integrators and unicycle hands, solved by
#: :mod:`fwat_des.reference_second`).
LAWS = (*SINGLE_LAWS, "fwat-double")
#: The laws with a terminal time tf (gain c/(tf − t), u = 0 from tf on).
TF_LAWS = ("fwat", "pal", "pt-linear")
#: Graphs on more than this many agents use scipy.sparse CSR matrices, smaller ones dense.
SPARSE_ABOVE = 100

RTOL = 1e-12  # solve_ivp relative tolerance
ATOL = 1e-14  # solve_ivp absolute tolerance, times the state scale max|x0|
SETTLE_TIME = 1e-15  # s: the τ integration to tf goes at least until this much time is left
SNAP = 1e-11  # finite-/fixed-time: consensus declared when every |x_i − x_j| ≤ SNAP·scale
TAU_MAX = 700.0  # τ/c at which the τ integration stops in any case ((tf−t0)·e^{−700} s left)

Matrix = NDArray[np.float64] | sp.csr_matrix


# --------------------------------------------------------------------------------------
# graph operators and laws


@dataclass(frozen=True)
class _Operators:
    """Incidence ``B`` (m, n), Laplacian ``L = BᵀB`` (n, n) and components of one edge set."""

    B: Matrix
    L: Matrix
    empty: bool
    labels: NDArray[np.integer[Any]]  # connected component of each agent
    max_degree: int
    minus_L: Matrix  # −L: (−L) @ x is −(L @ x) exactly (every product and sum negated)
    #: ``L e^{−Lx}`` of one state vector x through SciPy's CSR kernel, called directly (sparse
    #: graphs; the sampled reference's inner loop): ``L @ x``'s numbers without its checks
    fwat_drift: Callable[[NDArray[np.float64]], NDArray[np.float64]] | None = None


def _fwat_kernel(
    L: sp.csr_matrix, matvec: Callable[..., None]
) -> Callable[[NDArray[np.float64]], NDArray[np.float64]]:
    """:attr:`_Operators.fwat_drift` of the CSR Laplacian ``L``, by SciPy's ``csr_matvec``."""
    n, indptr, indices, data, minus_data = L.shape[0], L.indptr, L.indices, L.data, -L.data
    zeros, exp = np.zeros, np.exp

    def fwat_drift(x: NDArray[np.float64]) -> NDArray[np.float64]:
        y = zeros(n)
        matvec(n, n, indptr, indices, minus_data, x, y)  # −Lx
        exp(y, out=y)
        out = zeros(n)
        matvec(n, n, indptr, indices, data, y, out)  # L e^{−Lx}
        return out

    return fwat_drift


def _operators(edges: frozenset[tuple[int, int]], n: int) -> _Operators:
    """B (row e = (i, j), i < j: +1 at i, −1 at j) and L = BᵀB; CSR above SPARSE_ABOVE."""
    pairs = np.array(sorted(edges), dtype=np.intp).reshape(-1, 2)
    m = len(pairs)
    rows = np.repeat(np.arange(m), 2)
    vals = np.tile([1.0, -1.0], m)
    B = sp.csr_matrix((vals, (rows, pairs.ravel())), shape=(m, n))
    L = (B.T @ B).tocsr()
    _, labels = connected_components(L, directed=False)
    degree = int(np.rint(L.diagonal().max())) if n else 0
    if n <= SPARSE_ABOVE:
        L = L.toarray()
        return _Operators(B.toarray(), L, m == 0, labels, degree, -L)
    fwat_drift = _fwat_kernel(L, _csr_matvec) if _csr_matvec is not None else None
    return _Operators(B, L, m == 0, labels, degree, -L, fwat_drift)


def _sig(y: NDArray[np.float64], a: float) -> NDArray[np.float64]:
    """``sign(y)·|y|^a``, element-wise."""
    return np.sign(y) * np.abs(y) ** a


@dataclass(frozen=True)
class _Law:
    """One law: its drift ``F`` (u = g·F with tf, u = F without) and its guards."""

    name: str
    p: dict[str, float]
    c: float  # gain numerator eta / kappa (laws with tf), 1.0 otherwise
    has_tf: bool
    gain_cap: float | None
    freeze_before: float | None
    input_limit: float | None

    def drift(self, x: NDArray[np.float64], ops: _Operators) -> NDArray[np.float64]:
        """The law without its gain: shape of ``x``, (n,) or (n, m) for m states at once."""
        if ops.empty:
            return np.zeros_like(x)
        L, B, p = ops.L, ops.B, self.p
        if self.name == "fwat":
            if ops.fwat_drift is not None and x.ndim == 1:
                return ops.fwat_drift(x)
            y = ops.minus_L @ x
            return L @ np.exp(y, out=y)  # L e^{−Lx}
        if self.name == "pal":
            return np.expm1(-(L @ x))  # −(1 − e^{−Lx})
        if self.name == "pt-linear":
            return -(L @ x)
        if self.name == "linear":
            return -p["k"] * (L @ x)
        y = B @ x
        if self.name == "finite-time":
            return -p["k"] * (B.T @ _sig(y, p["alpha"]))
        return -(B.T @ (p["a"] * _sig(y, p["mu"]) + p["b"] * _sig(y, p["nu"])))

    def drift_of(self, ops: _Operators) -> Callable[[NDArray[np.float64]], NDArray[np.float64]]:
        """:meth:`drift` on one graph, as a function of one state vector (for ``fwat`` on a
        sparse graph, :attr:`_Operators.fwat_drift` itself: no call in between)."""
        if self.name == "fwat" and not ops.empty and ops.fwat_drift is not None:
            return ops.fwat_drift
        return lambda x: self.drift(x, ops)

    def clip(self, u: NDArray[np.float64]) -> NDArray[np.float64]:
        if self.input_limit is None:
            return u
        return np.clip(u, -self.input_limit, self.input_limit)


def _law(sc: Scenario) -> _Law:
    """The scenario's law and guards; ValueError for a law this module does not solve."""
    pr = sc.protocol
    if sc.agents.dynamics != "single" or pr.law not in SINGLE_LAWS:
        raise ValueError(
            f"reference solves single-integrator laws {SINGLE_LAWS}, got law '{pr.law}' with "
            f"dynamics '{sc.agents.dynamics}'"
        )
    p = {name: pr.param(name) for name in LAW_PARAMETERS[pr.law]}
    has_tf = pr.law in TF_LAWS
    c = p["kappa"] if pr.law == "pt-linear" else p.get("eta", 1.0)
    gd = pr.guard
    return _Law(
        pr.law,
        p,
        c if has_tf else 1.0,
        has_tf,
        gd.gain_cap if has_tf else None,
        gd.freeze_before,
        gd.input_limit,
    )


class _OperatorCache:
    """The operators of each topology segment, built once per distinct graph."""

    def __init__(self, topo: Topology, n: int):
        self.topo, self.n = topo, n
        self._by_graph: dict[str | None, _Operators] = {}

    def of_segment(self, k: int) -> _Operators:
        seg = self.topo.segments[k]
        key = None if seg.empty or seg.graph is None else seg.graph
        if key not in self._by_graph:
            self._by_graph[key] = _operators(self.topo.edges_of_segment(k), self.n)
        return self._by_graph[key]


def _frame(t: NDArray[np.float64], X: NDArray[np.float64], U: NDArray[np.float64]) -> pd.DataFrame:
    rows, n = X.shape
    columns = {
        "t": np.repeat(t, n),
        "agent": np.tile(np.arange(n, dtype=np.int64), rows),
        "x": X.ravel(),
        "u": U.ravel(),
    }
    return pd.DataFrame(columns, copy=False)  # (copy=True would stack t, x and u)


# --------------------------------------------------------------------------------------
# sampled


def sampled(scenario: Scenario) -> pd.DataFrame:
    """The centralised lock-step sampled-data solution, on the engine's log grid.

    Parameters
    ----------
    scenario : Scenario
        A single-integrator scenario. ``[network]``, ``[sensing]``, sampling offsets and
        jitter are ignored: every agent samples at ``t_k = t0 + k·h``, exactly and at once.
        One that did not come from :func:`fwat_des.load_scenario` is validated first
        (:class:`~fwat_des.ScenarioError` with every problem).

    Returns
    -------
    DataFrame
        Long format, columns ``t`` (s), ``agent``, ``x``, ``u``, rows ordered by ``t`` then
        ``agent``, one block per time of ``clock.log_times_ns(t0, tf, end, h, log.every)``.
        ``x`` is the state at ``t`` (the ZOH closed form from the latest sample ``t_k ≤ t``)
        and ``u`` the input held since ``t_k``. ``attrs["status"]`` is ``"ok"`` or
        ``"diverged"``; ``attrs["diverged_at"]`` the sample time (s) or None.

    Notes
    -----
    All instants are integer nanoseconds: samples ``t_k = t0 + k·h ≤ end`` (a sample at
    exactly end included); the graph at ``t_k`` is ``Topology.edges_at(t_k)``; for laws with
    tf, ``u_k = 0`` when ``t_k ≥ tf`` (integer comparison) and otherwise
    ``g = c/((tf − t_k)/1e9)``. The update is the exact zero-order hold
    ``x_{k+1} = x_k + u_k·(h/1e9)``, and a log time ``T`` gets ``x_k + u_k·((T − t_k)/1e9)``.

    If at sample ``t_k`` the state is non-finite or some ``|x_i| > log.blowup``, or the
    (clipped) input is non-finite, the run stops: the frame keeps the log times ``T < t_k``
    and ``diverged_at = t_k``. Overflow inside the law is expected there and not warned of.
    """
    sc = validated(scenario)
    if sc.agents.dynamics != "single":
        from . import reference_second

        return reference_second.sampled(sc)
    law = _law(sc)
    topo = Topology(sc)
    n = sc.agents.n
    ops_cache = _OperatorCache(topo, n)
    t0_ns, h_ns = to_ns(sc.time.t0), to_ns(sc.sampling.period)
    tf_ns, end_ns = to_ns(sc.time.tf), to_ns(sc.time.end_time)
    freeze_ns = None if law.freeze_before is None else tf_ns - to_ns(law.freeze_before)
    log_ns = np.array(
        log_times_ns(sc.time.t0, sc.time.tf, sc.time.end_time, sc.sampling.period, sc.log.every),
        dtype=np.int64,
    )
    sample_of_log = (log_ns - t0_ns) // h_ns  # the latest sample at or before each log time
    last_sample = (end_ns - t0_ns) // h_ns
    blowup = sc.log.blowup
    # (blowup/2)², or −inf where it overflows: x·x ≤ it implies max |x_i| < blowup, whatever
    # the rounding of the dot product
    half2 = (blowup / 2) ** 2 if blowup < 1e150 else -math.inf
    dt = h_ns / NS_PER_S

    X = np.empty((len(log_ns), n))
    U = np.empty((len(log_ns), n))
    zeros = np.zeros(n)
    step = np.empty(n)
    x = np.array(initial_states(sc)["x"], dtype=float)
    row, diverged_at = 0, None
    # the samples of the log rows as Python ints (one comparison per sample), and the first
    # sample whose input is 0 (freeze_before, tf)
    log_k, log_t = sample_of_log.tolist() + [-1], log_ns.tolist()
    quiet_ns = min(
        freeze_ns if freeze_ns is not None else math.inf, tf_ns if law.has_tf else math.inf
    )
    clip, cap, has_tf, c = law.input_limit is not None, law.gain_cap, law.has_tf, law.c
    # the drift on the current topology segment's graph, looked up again only past its end
    stops = [seg.stop_ns for seg in topo.segments]
    seg = topo.segment_index(t0_ns)
    drift, seg_stop = law.drift_of(ops_cache.of_segment(seg)), stops[seg]
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        for k in range(last_sample + 1):
            t_k = t0_ns + k * h_ns
            # max |x_i| ≤ blowup, tested exactly only if the sum of squares (cheaper, and
            # ≥ max²) is above (blowup/2)² (NaN compares False: diverged too)
            if not x.dot(x) <= half2 and not np.abs(x).max() <= blowup:
                diverged_at = to_s(t_k)
                break
            if t_k >= quiet_ns:
                u = zeros
            else:
                if t_k >= seg_stop:
                    seg = topo.segment_index(t_k)
                    seg_stop = stops[seg]
                    drift = law.drift_of(ops_cache.of_segment(seg))
                u = drift(x)
                if has_tf:
                    g = c / ((tf_ns - t_k) / NS_PER_S)
                    if cap is not None:
                        g = min(g, cap)
                    u *= g
                if clip:
                    u = law.clip(u)
                # u·u is non-finite if an element is (and, rarely, if it overflows)
                if not math.isfinite(u.dot(u)) and not np.isfinite(u).all():
                    diverged_at = to_s(t_k)
                    break
            while log_k[row] == k:
                X[row] = x + u * ((log_t[row] - t_k) / NS_PER_S)
                U[row] = u
                row += 1
            if k < last_sample:
                x += np.multiply(u, dt, out=step)  # x + u·dt, in place
        bad = ~np.all(np.isfinite(X[:row]), axis=1)  # a held input overflowing before t_{k+1}
        if bad.any():
            row = int(np.argmax(bad))
            diverged_at = to_s(int(log_ns[row]))
    df = _frame(log_ns[:row] / NS_PER_S, X[:row], U[:row])
    df.attrs["status"] = "ok" if diverged_at is None else "diverged"
    df.attrs["diverged_at"] = diverged_at
    return df


# --------------------------------------------------------------------------------------
# continuous


class _Joined:
    """Two consecutive solve_ivp solutions seen as one: ``.t``, ``.y`` and ``.sol(s)``."""

    def __init__(self, first, second):
        self.first, self.second = first, second
        self.t = np.concatenate([first.t, second.t[1:]])
        self.y = np.concatenate([first.y, second.y[:, 1:]], axis=1)

    def sol(self, s: NDArray[np.float64]) -> NDArray[np.float64]:
        s = np.asarray(s, dtype=float)
        out = np.empty((self.y.shape[0], s.size))
        split = s <= self.first.t[-1]
        for part, sol in ((split, self.first), (~split, self.second)):
            if part.any():
                out[:, part] = sol.sol(s[part])
        return out


@dataclass(frozen=True)
class _Piece:
    """``[a, b]`` (s) with one graph, integrated in τ (``tau``) or in t."""

    a: float
    b: float
    segment: int
    tau: bool


def _evaluate(sol, s: NDArray[np.float64], x_end: NDArray[np.float64]) -> NDArray[np.float64]:
    """States at ``s`` (len(s), n) from a dense solution, ``x_end`` beyond its last point."""
    values = np.tile(x_end, (len(s), 1))
    inside = s <= sol.t[-1]
    if inside.any():
        values[inside] = sol.sol(s[inside]).T
    return values


class Budget:
    """At most ``limit`` right-hand-side evaluations over a whole solution (None: no limit):
    an explicit solver on a stiff problem takes ever smaller steps, and a caller that only
    wants an overlay must not wait minutes for it."""

    def __init__(self, limit: int | None):
        self.limit = limit
        self.used = 0
        #: accepted solver steps over the whole solution (``attrs["solver_steps"]``): with the
        #: per-step tolerance, what bounds the global error of a contracting solution
        self.steps = 0

    def wrap(self, rhs: Callable) -> Callable:
        limit = self.limit
        if limit is None:
            return rhs

        def counted(s, y):
            self.used += 1
            if self.used > limit:
                raise RuntimeError(
                    f"more than {limit} right-hand-side evaluations (a stiff problem for "
                    "DOP853: a large gain, a large initial disagreement)"
                )
            return rhs(s, y)

        return counted


def dop853(
    rhs: Callable,
    span: tuple[float, float],
    x: NDArray[np.float64],
    atol: float,
    budget: Budget,
    who: str,
    note: str = "",
    **kw,
):
    """``solve_ivp`` by DOP853 at ``RTOL`` with dense output, within ``budget``; a failure is
    a RuntimeError naming ``who``, the span and ``note``."""
    sol = solve_ivp(
        budget.wrap(rhs), span, x, method="DOP853", rtol=RTOL, atol=atol, dense_output=True, **kw
    )
    if sol.status < 0:
        raise RuntimeError(f"{who}: integration failed on {span}{note}: {sol.message}")
    budget.steps += len(sol.t) - 1
    return sol


class _Continuous:
    """The continuous-time solution of one scenario, piece by piece over ``[t0, t_stop]``."""

    def __init__(
        self, sc: Scenario, law: _Law, topo: Topology, t_max: float, budget: Budget | None = None
    ):
        self.budget = budget or Budget(None)
        self.law, self.topo = law, topo
        self.n = sc.agents.n
        self.ops = _OperatorCache(topo, self.n)
        self.t0, self.tf = sc.time.t0, sc.time.tf
        self.x0 = np.array(initial_states(sc)["x"], dtype=float)
        scale = float(np.max(np.abs(self.x0))) if self.n else 0.0
        self.scale = scale if scale > 0 else 1.0
        self.atol = ATOL * self.scale
        stop = t_max
        if law.freeze_before is not None:
            stop = min(stop, self.tf - law.freeze_before)
        if law.has_tf:
            stop = min(stop, self.tf)
        self.t_stop = max(stop, self.t0)
        self.t_cap = np.inf  # laws with tf: g is the constant gain_cap on [t_cap, tf)
        if law.has_tf and law.gain_cap is not None:
            self.t_cap = self.tf - law.c / law.gain_cap

    # time scale: τ(t) = −c·ln((tf − t)/(tf − t0)), t(τ) = tf − (tf − t0)·e^{−τ/c}
    def tau(self, t: NDArray[np.float64]) -> NDArray[np.float64]:
        rem = np.maximum(self.tf - t, 0.0) / (self.tf - self.t0)
        with np.errstate(divide="ignore"):
            return -self.law.c * np.log(rem)

    def gain_of_tau(self, s: float) -> float:
        return self.law.c / ((self.tf - self.t0) * np.exp(-s / self.law.c))

    def pieces(self) -> list[_Piece]:
        """The topology segments inside ``[t0, t_stop)``, split at ``t_cap``."""
        out = []
        for k, seg in enumerate(self.topo.segments):
            a, b = max(to_s(seg.start_ns), self.t0), min(to_s(seg.stop_ns), self.t_stop)
            if not b > a:
                continue
            cuts = [a, self.t_cap, b] if a < self.t_cap < b else [a, b]
            for lo, hi in zip(cuts[:-1], cuts[1:], strict=True):
                out.append(_Piece(lo, hi, k, self.law.has_tf and lo < self.t_cap))
        return out

    def states(self, times: NDArray[np.float64]) -> NDArray[np.float64]:
        """``x`` at ``times`` (sorted, in ``[t0, end]``), shape (len(times), n)."""
        X = np.empty((len(times), self.n))
        x = self.x0
        for p in self.pieces():
            sel = (times >= p.a) & (times < p.b)
            values, x = self._piece(p, x, times[sel])
            X[sel] = values
        X[times >= self.t_stop] = x
        return X

    def _piece(
        self, p: _Piece, x: NDArray[np.float64], ts: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Integrate from ``x`` over piece ``p``: (states at ``ts``, state at ``p.b``)."""
        ops = self.ops.of_segment(p.segment)
        if ops.empty:
            return np.tile(x, (len(ts), 1)), x
        law = self.law
        if p.tau:
            return self._piece_in_tau(p, ops, x, ts)
        gain = law.gain_cap if law.has_tf and law.gain_cap is not None else 1.0

        def rhs(_t: float, y: NDArray[np.float64]) -> NDArray[np.float64]:
            return law.clip(gain * law.drift(y, ops))

        if law.name not in ("finite-time", "fixed-time"):
            sol = self._solve(rhs, (p.a, p.b), x)
            return _evaluate(sol, ts, sol.y[:, -1]), sol.y[:, -1]
        # non-Lipschitz at consensus: stop there and project onto the component averages
        snap = SNAP * self.scale

        def spread(_t: float, y: NDArray[np.float64]) -> float:
            return float(np.max(np.abs(ops.B @ y))) - snap

        # solve_ivp reads an event's options from attributes of the function
        spread.terminal, spread.direction = True, -1  # type: ignore[attr-defined]
        if spread(p.a, x) <= 0:
            x = self._consensus(x, ops)
            return np.tile(x, (len(ts), 1)), x
        sol = self._solve(rhs, (p.a, p.b), x, events=spread)
        x_end = sol.y[:, -1]
        if sol.status == 1:
            x_end = self._consensus(x_end, ops)
        return _evaluate(sol, ts, x_end), x_end

    def _piece_in_tau(
        self, p: _Piece, ops: _Operators, x: NDArray[np.float64], ts: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """A piece before tf (and before t_cap) in the time scale τ, where dx/dτ = F(x)."""
        law = self.law
        if law.input_limit is None:

            def rhs(s: float, y: NDArray[np.float64]) -> NDArray[np.float64]:
                return law.drift(y, ops)

        else:

            def rhs(s: float, y: NDArray[np.float64]) -> NDArray[np.float64]:
                g = self.gain_of_tau(s)
                return law.clip(g * law.drift(y, ops)) / g

        s_a, s_b = self.tau(np.array([p.a, p.b]))
        if np.isfinite(s_b):
            sol = self._solve(rhs, (s_a, s_b), x)
        else:  # up to tf: integrate until x has stopped changing
            sol = self._settle(rhs, s_a, x, ops)
        x_end = sol.y[:, -1]
        return _evaluate(sol, self.tau(ts), x_end), x_end

    def _settle(self, rhs: Callable, s_a: float, x: NDArray[np.float64], ops: _Operators):
        """Integrate ``dx/dτ`` from ``s_a`` until t = tf in floating point and x is settled.

        First up to ``τ1 = c·ln((tf − t0)/1e-15)`` (less than 1e-15 s left before tf); then, if
        ``max|dx/dτ|`` is still above the integration's noise floor
        ``100·max(1, 2·max degree)²·(rtol·max|x| + atol)``, on until it falls below it (a
        terminal event) or ``τ = 700·c``.
        """
        law = self.law
        s_1 = max(s_a, law.c * np.log((self.tf - self.t0) / SETTLE_TIME))
        sol = self._solve(rhs, (s_a, s_1), x)
        x_1 = sol.y[:, -1]
        ftol = 100.0 * max(1.0, 2.0 * ops.max_degree) ** 2
        ftol *= RTOL * float(np.max(np.abs(x_1))) + self.atol

        def settled(s: float, y: NDArray[np.float64]) -> float:
            return float(np.max(np.abs(rhs(s, y)))) - ftol

        # solve_ivp reads an event's options from attributes of the function
        settled.terminal, settled.direction = True, -1  # type: ignore[attr-defined]
        s_end = TAU_MAX * law.c
        if settled(s_1, x_1) <= 0 or s_1 >= s_end:
            return sol
        more = self._solve(rhs, (s_1, s_end), x_1, events=settled)
        return _Joined(sol, more)

    def _solve(self, rhs: Callable, span: tuple[float, float], x: NDArray[np.float64], **kw):
        scale = f" ({'τ' if self.law.has_tf else 't'} span)"
        return dop853(rhs, span, x, self.atol, self.budget, "reference.continuous", scale, **kw)

    @staticmethod
    def _consensus(x: NDArray[np.float64], ops: _Operators) -> NDArray[np.float64]:
        """``x`` with each connected component replaced by its average."""
        sums = np.bincount(ops.labels, weights=x)
        counts = np.bincount(ops.labels)
        return (sums / counts)[ops.labels]

    def inputs(self, times: NDArray[np.float64], X: NDArray[np.float64]) -> NDArray[np.float64]:
        """``u`` at ``times`` for states ``X`` (len(times), n): the law, its guards, 0 after."""
        law = self.law
        U = np.zeros_like(X)
        active = np.ones(len(times), dtype=bool)
        if law.freeze_before is not None:
            active &= times < self.tf - law.freeze_before
        if law.has_tf:
            active &= times < self.tf
        segment = np.array([self.topo.segment_index(to_ns(t)) for t in times], dtype=np.intp)
        for k in np.unique(segment[active]):
            sel = active & (segment == k)
            u = law.drift(X[sel].T, self.ops.of_segment(int(k))).T
            if law.has_tf:
                g = law.c / (self.tf - times[sel])
                if law.gain_cap is not None:
                    g = np.minimum(g, law.gain_cap)
                u = g[:, None] * u
            U[sel] = law.clip(u)
        return U


def continuous(
    scenario: Scenario, times: ArrayLike, *, max_evaluations: int | None = None
) -> pd.DataFrame:
    """The continuous-time solution ``ẋ = u(t, x)`` at the given times.

    Parameters
    ----------
    scenario : Scenario
        A single-integrator scenario; the sampling period, network and sensing are ignored.
        One that did not come from :func:`fwat_des.load_scenario` is validated first.
    times : array_like of float
        Times in seconds, in any order, inside ``[t0, end]``. Duplicates are merged.
    max_evaluations : int, optional
        Give up (RuntimeError) after this many right-hand-side evaluations; default no limit.

    Returns
    -------
    DataFrame
        Long format, columns ``t``, ``agent``, ``x``, ``u``, rows ordered by ``t`` then
        ``agent``; ``u`` is the law (with its guards) at ``(t, x(t))``, 0 at and after tf for
        the laws with tf. ``attrs["status"] = "ok"``, ``attrs["diverged_at"] = None``;
        ``attrs["solver_steps"]``, the integrator's accepted steps over the whole solution.

    Raises
    ------
    ScenarioError
        For a scenario that :func:`fwat_des.load_scenario` would refuse.
    ValueError
        For a law this module does not solve, or a time outside ``[t0, end]``.
    RuntimeError
        If the integrator fails (e.g. e^{−Lx} overflowing for a huge initial disagreement), or
        needs more than ``max_evaluations``.

    Notes
    -----
    Everything is integrated piecewise over the topology segments (a switch is an instant
    where the right-hand side changes; an empty interval has u = 0) with scipy's DOP853,
    ``rtol = 1e-12`` and ``atol = 1e-14·max|x0|``, and evaluated by its dense output.

    *Laws with tf* (fwat, pal, pt-linear) are integrated in the time scale
    ``dτ/dt = c/(tf − t)``, i.e. ``t = tf − (tf − t0)·e^{−τ/c}``, where they become
    autonomous: ``dx/dτ = F(x)`` with ``F = L e^{−Lx}``, ``−(1 − e^{−Lx})``, ``−Lx``; switch
    instants are mapped to τ. The last piece before tf runs in τ at least until less than
    1e-15 s is left before tf (``τ = c·ln((tf − t0)/1e-15)``), then on while ``max|dx/dτ|``
    is above the integration's noise floor (the solution has not stopped changing; at most
    to ``τ = 700·c``); that state is x(tf), and x is constant from tf on. With ``input_limit``
    the τ form is ``dx/dτ = clip(g·F, ±limit)/g``. With ``gain_cap`` the gain is the constant
    cap on ``[tf − c/gain_cap, tf)``, and that piece is integrated in t. With
    ``freeze_before = ε`` x is constant from ``tf − ε``.

    *Laws without tf* (linear, finite-time, fixed-time) are integrated in t. finite-time and
    fixed-time are not Lipschitz at consensus (``|y|^α``, α < 1, forces ever smaller steps
    there), so each piece stops with a terminal event when every edge difference
    ``|x_i − x_j|`` is below ``1e-11·max|x0|`` and x is then replaced by the average of each
    connected component, the exact limit of these mean-preserving laws (without
    input_limit): the error is of the order of that threshold.
    """
    sc = validated(scenario)
    if sc.agents.dynamics != "single":
        from . import reference_second

        return reference_second.continuous(sc, times, max_evaluations=max_evaluations)
    law = _law(sc)
    t = np.unique(np.asarray(times, dtype=float).ravel())
    t0, end = sc.time.t0, sc.time.end_time
    if t.size and (not np.all(np.isfinite(t)) or t[0] < t0 or t[-1] > end):
        raise ValueError(f"times must lie in [t0, end] = [{t0:g}, {end:g}]")
    t_max = float(t[-1]) if t.size else t0
    solver = _Continuous(sc, law, Topology(sc), t_max, Budget(max_evaluations))
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        X = solver.states(t)
        U = solver.inputs(t, X)
    df = _frame(t, X, U)
    df.attrs["status"] = "ok"
    df.attrs["diverged_at"] = None
    df.attrs["solver_steps"] = solver.budget.steps
    return df
