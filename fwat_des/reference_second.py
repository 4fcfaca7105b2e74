"""Centralised reference solutions in matrix form for ``law = "fwat-double"`` (SPEC §1.2, §1.3).

The counterpart of :mod:`fwat_des.reference` (whose conventions it follows) for double
integrators (``dynamics = "double"``) and for the hand points of unicycle robots
(``dynamics = "unicycle"``, formation control). Both solutions work on the whole state,
``x`` of shape ``(n, d)`` (``d = 1`` for double integrators, ``d = 2`` for hands: one column
per coordinate) with the Laplacian ``L`` of the graph in force, never with per-agent sums:

* :func:`sampled` — the lock-step sampled-data system with the exact zero-order hold of the
  double integrator, on the integer clock, on the engine's log grid;
* :func:`continuous` — the continuous-time solution, with the stiff start handled by the
  closed form of the tracking error.

The law (paper eq. control_2nd), with ``H = tf − t``, ``g = η/H`` and ``L`` the Laplacian now
(``L = 0`` in an empty interval)::

    φ1 = −g·L e^{−Lx}                      (the velocity reference is −φ1)
    z  = v + φ1                            (tracking error; SPEC §1.2 calls it e)
    u  = −(∂φ1/∂x)·v − ∂φ1/∂t − [t < t1]·(η2/(t1 − t))·(1 − e^{−z})     for t < tf
    u  = 0                                                              for t ≥ tf
    ∂φ1/∂x = g·L diag(e^{−Lx}) L,   ∂φ1/∂t = −(g/H)·L e^{−Lx}

so ``u = −g·L(e^{−Lx} ⊙ Lv) + (g/H)·L e^{−Lx} − [t < t1](η2/(t1 − t))(1 − e^{−z})``. With
``s = −Lx`` and ``r = −Lv`` this is SPEC §1.2's per-agent form: ``(L e^{s})_i = S1_i`` and
``−(L(e^{s} ⊙ Lv))_i = (L(e^{s} ⊙ r))_i = S2_i``, so ``φ1_i = −g S1_i`` and
``u_i = g S2_i + (g/H) S1_i − [t < t1](η2/(t1 − t))(1 − e^{−z_i})``.

*Formation offsets* (``agents.offsets``, h* of SPEC §1.3; default 0): the law acts on
``x = position − offset``; every table reports the position itself. *Unicycles*: the hand
``h = p + ℓ(cos θ, sin θ)`` (``ℓ = agents.hand_length``) with the inner loop of SPEC §1.3 obeys
``ḧ = u`` exactly, so each coordinate of the hands is a double integrator with the same ``L``
(``L̄ = L ⊗ I2``, element-wise exponentials); the initial hand velocity is
``ḣ = (cos θ·v − ℓ sin θ·ω, sin θ·v + ℓ cos θ·ω)``.

Facts used by :func:`continuous` (all exact): ``ż = u + (∂φ1/∂x)v + ∂φ1/∂t``, so on any
interval with one graph ``ż = −[t < t1](η2/(t1 − t))(1 − e^{−z})``: before t1
``z(t) = ln(1 + (e^{z(a)} − 1)·((t1 − t)/(t1 − a))^{η2})`` from the start ``a`` of the
interval, ``z(t1) = 0``, and from t1 on ``z`` is constant on each interval. ``φ1`` depends on
``L``, so at a switch ``z`` jumps (``v`` and ``x`` do not): ``z(a+) = z(a−) + φ1_new − φ1_old``.
Hence ``x`` alone obeys ``ẋ = v = z(t) + g L e^{−Lx}``. Without a switch in ``[t1, tf)`` z ≡ 0
from t1 on and this is the single-integrator fwat law from ``x(t1)`` (SPEC §1.2); a switch (or
an empty-interval bound) after t1 leaves a constant ``z ≠ 0`` that nothing removes.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray

from .clock import NS_PER_S, log_times_ns, to_ns, to_s
from .graphs import Topology
from .initial import initial_states
from .reference import (
    ATOL,
    RTOL,
    SETTLE_TIME,
    TAU_MAX,
    Budget,
    _evaluate,
    _Joined,
    _OperatorCache,
    _Operators,
    dop853,
)
from .schema import Scenario

__all__ = ["DYNAMICS", "LAW", "columns", "continuous", "sampled"]

#: The law this module solves, and the dynamics it solves it for.
LAW = "fwat-double"
DYNAMICS = ("double", "unicycle")

_COLUMNS = {
    "double": ("x", "v", "u"),
    "unicycle": ("hx", "hy", "hvx", "hvy", "ux", "uy"),
}

Array = NDArray[np.float64]


def columns(dynamics: str) -> tuple[str, ...]:
    """The frame's columns after ``t, agent``: positions, velocities, inputs."""
    return _COLUMNS[dynamics]


# --------------------------------------------------------------------------------------
# the law


@dataclass(frozen=True)
class _Params:
    eta: float
    eta2: float
    t1: float  # s, = to_s(to_ns(protocol.t1))
    gain_cap: float | None
    freeze_before: float | None
    input_limit: float | None

    def clip(self, u: Array) -> Array:
        if self.input_limit is None:
            return u
        return np.clip(u, -self.input_limit, self.input_limit)


def _params(sc: Scenario) -> _Params:
    pr = sc.protocol
    if pr.law != LAW or sc.agents.dynamics not in DYNAMICS:
        raise ValueError(
            f"reference_second solves law '{LAW}' with dynamics {DYNAMICS}, got law "
            f"'{pr.law}' with dynamics '{sc.agents.dynamics}'"
        )
    gd = pr.guard
    return _Params(
        pr.param("eta"),
        pr.param("eta2"),
        to_s(to_ns(pr.param("t1"))),
        gd.gain_cap,
        gd.freeze_before,
        gd.input_limit,
    )


def _law(p: _Params, x: Array, v: Array, H: float, H1: float | None, ops: _Operators) -> Array:
    """u for ``x = position − offset`` and ``v`` (n, d), ``H`` s to tf, ``H1`` s to t1 (None:
    tracking off); no clipping, no t ≥ tf test. g = η/H, the ∂φ1/∂t term uses g/H."""
    if ops.empty:  # φ1 = 0: z = v, no coupling
        z = v
        u = np.zeros_like(v)
    else:
        L = ops.L
        g = p.eta / H
        E = np.exp(-(L @ x))
        LE = L @ E
        z = v - g * LE
        u = (g / H) * LE - g * (L @ (E * (L @ v)))
    if H1 is not None:
        u = u + (p.eta2 / H1) * np.expm1(-z)  # − (η2/H1)(1 − e^{−z})
    return u


def _phi1(eta: float, H: float | Array, x: Array, ops: _Operators) -> Array:
    """φ1 = −(η/H)·L e^{−Lx} for x (n,) or (n, m) (H scalar or (m,))."""
    if ops.empty:
        return np.zeros_like(x)
    return -(eta / H) * (ops.L @ np.exp(-(ops.L @ x)))


# --------------------------------------------------------------------------------------
# initial states and frames


def _initial(sc: Scenario) -> tuple[Array, Array, Array]:
    """Positions, velocities and offsets, each (n, d)."""
    ag = sc.agents
    n = ag.n
    init = initial_states(sc)
    if ag.dynamics == "double":
        P = np.array(init["x"], dtype=float).reshape(n, 1)
        V = np.array(init["v"], dtype=float).reshape(n, 1)
        d = 1
    else:
        p0 = np.array(init["position"], dtype=float).reshape(n, 2)
        th = np.array(init["heading"], dtype=float)
        sp = np.array(init["speed"], dtype=float)
        om = np.array(init["omega"], dtype=float)
        ell = float(ag.hand_length)
        c, s = np.cos(th), np.sin(th)
        P = p0 + ell * np.column_stack([c, s])
        V = np.column_stack([c * sp - ell * s * om, s * sp + ell * c * om])
        d = 2
    off = np.zeros((n, d))
    if ag.offsets is not None:
        off = np.array(ag.offsets, dtype=float).reshape(n, d)
    return P, V, off


def _frame(dynamics: str, t: Array, P: Array, V: Array, U: Array) -> pd.DataFrame:
    """Long frame from (T, n, d) positions, velocities, inputs."""
    rows, n, d = P.shape
    out: dict[str, Array] = {
        "t": np.repeat(t, n),
        "agent": np.tile(np.arange(n, dtype=np.int64), rows),
    }
    names = columns(dynamics)
    for k, block in enumerate((P, V, U)):
        for c in range(d):
            out[names[k * d + c]] = block[:, :, c].ravel()
    return pd.DataFrame(out)


# --------------------------------------------------------------------------------------
# sampled


def sampled(scenario: Scenario) -> pd.DataFrame:
    """The centralised lock-step sampled-data solution of fwat-double, on the engine's log grid.

    Parameters
    ----------
    scenario : Scenario
        ``law = "fwat-double"``, ``dynamics = "double"`` or ``"unicycle"``. ``[network]``,
        ``[sensing]``, sampling offsets and jitter are ignored: every agent samples at
        ``t_k = t0 + k·h``, exactly and at once, with fresh exact information.

    Returns
    -------
    DataFrame
        Long format, rows ordered by ``t`` then ``agent``, one block per time of
        ``clock.log_times_ns(t0, tf, end, h, log.every)``. Columns: double
        ``t, agent, x, v, u``; unicycle ``t, agent, hx, hy, hvx, hvy, ux, uy`` (hand positions,
        hand velocities, hand accelerations). Positions are the positions themselves (offsets
        not subtracted); ``u`` is the input held since the latest sample ``t_k ≤ t``.
        ``attrs["status"]`` is ``"ok"`` or ``"diverged"``, ``attrs["diverged_at"]`` the time
        (s) or None.

    Notes
    -----
    Integer nanoseconds throughout: ``t_k = t0_ns + k·h_ns ≤ end_ns``; the graph at t_k is
    ``Topology.edges_at(t_k)``; ``u_k = 0`` if ``t_k ≥ tf_ns`` (or, with ``freeze_before = ε``,
    ``t_k ≥ tf_ns − to_ns(ε)``); the tracking term is on iff ``t_k < t1_ns``. Horizons in
    seconds ``H = (tf_ns − t_k)/1e9``, ``H1 = (t1_ns − t_k)/1e9``; with ``gain_cap`` they
    become ``max(H, η/gain_cap)`` and ``max(H1, η2/gain_cap)``; then ``g = η/H`` and the law
    of the module docstring; ``input_limit`` clips u element-wise afterwards. Update with
    ``τ = h_ns/1e9``: ``x ← x + v*τ + u*(τ*τ/2)``, ``v ← v + u*τ`` (x the position); a log
    time T with latest sample t_k gets the same closed form with ``τ = (T − t_k)/1e9``.

    Divergence: if at a sample some position or velocity is non-finite, or some
    ``|position| > log.blowup``, or the input is non-finite, the run stops there: the frame
    keeps the log times before it, ``diverged_at`` = that sample time. A log row that is not
    finite (a held input overflowing between samples) also ends the frame, at that row's time.
    No numpy warnings are raised.
    """
    sc = scenario
    p = _params(sc)
    dyn = sc.agents.dynamics
    topo = Topology(sc)
    n = sc.agents.n
    ops = _OperatorCache(topo, n)
    P, V, off = _initial(sc)
    d = P.shape[1]
    t0_ns, h_ns = to_ns(sc.time.t0), to_ns(sc.sampling.period)
    tf_ns, end_ns, t1_ns = to_ns(sc.time.tf), to_ns(sc.time.end_time), to_ns(p.t1)
    stop_ns = tf_ns
    if p.freeze_before is not None:
        stop_ns = min(stop_ns, tf_ns - to_ns(p.freeze_before))
    cap = p.gain_cap
    log_ns = np.array(
        log_times_ns(sc.time.t0, sc.time.tf, sc.time.end_time, sc.sampling.period, sc.log.every),
        dtype=np.int64,
    )
    sample_of_log = (log_ns - t0_ns) // h_ns
    last_sample = (end_ns - t0_ns) // h_ns
    blowup = sc.log.blowup
    tau = h_ns / NS_PER_S
    half_tau2 = tau * tau / 2

    XP = np.empty((len(log_ns), n, d))
    XV = np.empty((len(log_ns), n, d))
    XU = np.empty((len(log_ns), n, d))
    zeros = np.zeros((n, d))
    row, diverged_at = 0, None
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        for k in range(last_sample + 1):
            t_k = t0_ns + k * h_ns
            if (
                not (np.all(np.isfinite(P)) and np.all(np.isfinite(V)))
                or np.max(np.abs(P)) > blowup
            ):
                diverged_at = to_s(t_k)
                break
            if t_k >= stop_ns:
                u = zeros
            else:
                H = (tf_ns - t_k) / NS_PER_S
                H1 = (t1_ns - t_k) / NS_PER_S if t_k < t1_ns else None
                if cap is not None:
                    H = max(H, p.eta / cap)
                    if H1 is not None:
                        H1 = max(H1, p.eta2 / cap)
                u = _law(p, P - off, V, H, H1, ops.of_segment(topo.segment_index(t_k)))
                u = p.clip(u)
                if not np.all(np.isfinite(u)):
                    diverged_at = to_s(t_k)
                    break
            while row < len(log_ns) and sample_of_log[row] == k:
                s = (int(log_ns[row]) - t_k) / NS_PER_S
                XP[row] = P + V * s + u * (s * s / 2)
                XV[row] = V + u * s
                XU[row] = u
                row += 1
            if k < last_sample:
                P = P + V * tau + u * half_tau2
                V = V + u * tau
        bad = ~(
            np.all(np.isfinite(XP[:row]), axis=(1, 2)) & np.all(np.isfinite(XV[:row]), axis=(1, 2))
        )
        if bad.any():
            row = int(np.argmax(bad))
            diverged_at = to_s(int(log_ns[row]))
    df = _frame(dyn, log_ns[:row] / NS_PER_S, XP[:row], XV[:row], XU[:row])
    df.attrs["status"] = "ok" if diverged_at is None else "diverged"
    df.attrs["diverged_at"] = diverged_at
    return df


# --------------------------------------------------------------------------------------
# continuous


def _z_before_t1(z_a: Array, a: float, t1: float, eta2: float, t: float | Array) -> Array:
    """``z(t) = ln(1 + (e^{z_a} − 1)·q)``, ``q = ((t1 − t)/(t1 − a))^{η2}``, for a ≤ t ≤ t1.

    Evaluated as ``logaddexp(ln(1 − q), z_a + ln q)`` with ``ln q = η2·log1p(−(t − a)/(t1 − a))``
    and ``1 − q = −expm1(ln q)``: exact for any z_a (``expm1(z_a)`` is −1 below z_a ≈ −37),
    ``z(a) = z_a`` and ``z(t1) = 0`` exactly. ``t`` scalar (z (n,)) or (m,) (z (n, m)).
    """
    t = np.asarray(t, dtype=float)
    with np.errstate(divide="ignore"):
        lq = eta2 * np.log1p(-(t - a) / (t1 - a))
        l1mq = np.log(-np.expm1(lq))
    if t.ndim == 0:
        return np.logaddexp(l1mq, z_a + lq)
    return np.logaddexp(l1mq[None, :], z_a[:, None] + lq[None, :])


@dataclass(frozen=True)
class _Piece:
    """``[a, b]`` (s) with one graph (topology segment), wholly before or after t1."""

    a: float
    b: float
    segment: int


class _Coordinate:
    """The continuous solution of one coordinate: x (n,) and v (n,) over ``[t0, t_stop]``."""

    def __init__(
        self,
        p: _Params,
        topo: Topology,
        ops: _OperatorCache,
        t0: float,
        tf: float,
        t_max: float,
        budget: Budget,
    ):
        self.p, self.topo, self.ops = p, topo, ops
        self.budget = budget
        self.t0, self.tf, self.t1 = t0, tf, p.t1
        self.t_stop = max(min(t_max, tf), t0)

    def pieces(self) -> list[_Piece]:
        out = []
        t1 = self.t1
        for k, seg in enumerate(self.topo.segments):
            a, b = max(to_s(seg.start_ns), self.t0), min(to_s(seg.stop_ns), self.t_stop)
            if not b > a:
                continue
            cuts = [a, t1, b] if a < t1 < b else [a, b]
            for lo, hi in zip(cuts[:-1], cuts[1:], strict=True):
                out.append(_Piece(lo, hi, k))
        return out

    # time scale: τ(t) = −η·ln((tf − t)/(tf − t0)), tf − t(τ) = (tf − t0)·e^{−τ/η}
    def tau(self, t: Array) -> Array:
        rem = np.maximum(self.tf - np.asarray(t, dtype=float), 0.0) / (self.tf - self.t0)
        with np.errstate(divide="ignore"):
            return -self.p.eta * np.log(rem)

    def solve(self, x0: Array, v0: Array, times: Array) -> tuple[Array, Array]:
        """x and v at ``times`` (sorted, in [t0, end]), each (len(times), n)."""
        n = len(x0)
        scale = float(np.max(np.abs(x0))) if n else 0.0
        self.atol = ATOL * (scale if scale > 0 else 1.0)
        X = np.full((len(times), n), np.nan)
        V = np.full((len(times), n), np.nan)
        x = np.array(x0, dtype=float)
        # z = v + φ1 at the start, on the first piece's graph (no piece: t_max = t0)
        pieces = self.pieces()
        if pieces:
            a, prev = pieces[0].a, self.ops.of_segment(pieces[0].segment)
        else:
            a, prev = self.t0, self.ops.of_segment(self.topo.segment_index(to_ns(self.t0)))
        z = v0 + _phi1(self.p.eta, self.tf - a, x, prev)
        t_end = self.t0
        for pc in pieces:
            ops = self.ops.of_segment(pc.segment)
            if ops is not prev:  # a switch: v and x are continuous, z = v + φ1 jumps
                H = self.tf - pc.a
                z = z + (_phi1(self.p.eta, H, x, ops) - _phi1(self.p.eta, H, x, prev))
            prev = ops
            sel = (times >= pc.a) & (times < pc.b)
            if pc.a < self.t1:
                x, z, xs, vs = self._before_t1(pc, ops, x, z, times[sel])
            else:
                x, xs, vs = self._after_t1(pc, ops, x, z, times[sel])
            X[sel], V[sel] = xs, vs
            t_end = pc.b
        last = times >= t_end
        if not last.any():
            return X, V
        if t_end < self.tf:  # stopped before tf: only t_end itself is asked for
            X[last] = x
            V[last] = z - _phi1(self.p.eta, self.tf - t_end, x, prev)
            return X, V
        # from tf on u = 0: v(tf) = lim v = z projected on ker L (component averages of z)
        if prev.empty:
            v_tf = z
        else:
            v_tf = (np.bincount(prev.labels, weights=z) / np.bincount(prev.labels))[prev.labels]
        dt = times[last] - self.tf
        X[last] = x[None, :] + dt[:, None] * v_tf[None, :]
        V[last] = v_tf
        return X, V

    def _before_t1(
        self, pc: _Piece, ops: _Operators, x: Array, z_a: Array, ts: Array
    ) -> tuple[Array, Array, Array, Array]:
        """ẋ = z(t) + g L e^{−Lx} in t over ``[a, b]`` (b ≤ t1), z from its closed form."""
        p, tf, a, t1 = self.p, self.tf, pc.a, self.t1

        def zfun(t):
            return _z_before_t1(z_a, a, t1, p.eta2, t)

        if ops.empty:

            def rhs(t: float, y: Array) -> Array:
                return zfun(t)

        else:
            L = ops.L

            def rhs(t: float, y: Array) -> Array:
                return zfun(t) + (p.eta / (tf - t)) * (L @ np.exp(-(L @ y)))

        sol = self._solve(rhs, (a, pc.b), x)
        x_b = sol.y[:, -1]
        xs = _evaluate(sol, ts, x_b)
        vs = zfun(ts).T - _phi1(p.eta, tf - ts, xs.T, ops).T
        return x_b, zfun(pc.b), xs, vs

    def _after_t1(
        self, pc: _Piece, ops: _Operators, x: Array, z: Array, ts: Array
    ) -> tuple[Array, Array, Array]:
        """z constant: ẋ = z + g L e^{−Lx}, in τ (dx/dτ = z·(tf − t)/η + L e^{−Lx})."""
        p, tf = self.p, self.tf
        if ops.empty:
            xs = x[None, :] + (ts - pc.a)[:, None] * z[None, :]
            return x + (pc.b - pc.a) * z, xs, np.tile(z, (len(ts), 1))
        L = ops.L
        c = (tf - self.t0) / p.eta
        if np.any(z != 0.0):

            def rhs(s: float, y: Array) -> Array:
                return (c * np.exp(-s / p.eta)) * z + L @ np.exp(-(L @ y))

        else:

            def rhs(s: float, y: Array) -> Array:
                return L @ np.exp(-(L @ y))

        s_a, s_b = self.tau(np.array([pc.a, pc.b]))
        if np.isfinite(s_b):
            sol = self._solve(rhs, (s_a, s_b), x)
        else:
            sol = self._settle(rhs, s_a, x, ops)
        x_b = sol.y[:, -1]
        xs = _evaluate(sol, self.tau(ts), x_b)
        vs = z[None, :] - _phi1(p.eta, tf - ts, xs.T, ops).T
        return x_b, xs, vs

    def _settle(self, rhs: Callable, s_a: float, x: Array, ops: _Operators):
        """As :meth:`fwat_des.reference._Continuous._settle`: up to ``τ = η·ln((tf − t0)/1e-15)``,
        then on while ``max|dx/dτ|`` is above the noise floor (at most to ``τ = 700·η``)."""
        eta = self.p.eta
        s_1 = max(s_a, eta * np.log((self.tf - self.t0) / SETTLE_TIME))
        sol = self._solve(rhs, (s_a, s_1), x)
        x_1 = sol.y[:, -1]
        ftol = 100.0 * max(1.0, 2.0 * ops.max_degree) ** 2
        ftol *= RTOL * float(np.max(np.abs(x_1))) + self.atol

        def settled(s: float, y: Array) -> float:
            return float(np.max(np.abs(rhs(s, y)))) - ftol

        # solve_ivp reads an event's options from attributes of the function
        settled.terminal, settled.direction = True, -1  # type: ignore[attr-defined]
        s_end = TAU_MAX * eta
        if settled(s_1, x_1) <= 0 or s_1 >= s_end:
            return sol
        more = self._solve(rhs, (s_1, s_end), x_1, events=settled)
        return _Joined(sol, more)

    def _solve(self, rhs: Callable, span: tuple[float, float], x: Array, **kw):
        return dop853(rhs, span, x, self.atol, self.budget, "reference_second.continuous", **kw)


def continuous(
    scenario: Scenario, times: ArrayLike, *, max_evaluations: int | None = None
) -> pd.DataFrame:
    """The continuous-time solution of fwat-double at the given times.

    Parameters
    ----------
    scenario : Scenario
        ``law = "fwat-double"``, ``dynamics = "double"`` or ``"unicycle"`` (hands), no guards.
        The sampling period, network and sensing are ignored.
    times : array_like of float
        Times in seconds, in any order, inside ``[t0, end]``. Duplicates are merged.
    max_evaluations : int, optional
        Give up (RuntimeError) after this many right-hand-side evaluations; default no limit.

    Returns
    -------
    DataFrame
        The columns of :func:`sampled` (double ``t, agent, x, v, u``; unicycle
        ``t, agent, hx, hy, hvx, hvy, ux, uy``), rows ordered by ``t`` then ``agent``. ``u`` is
        the law at ``(t, x(t), v(t))``, 0 from tf on. ``attrs`` as in :func:`sampled` (always
        ``"ok"``).

    Raises
    ------
    ValueError
        For another law or dynamics, a guard (``protocol.guard.*`` is not modelled here), or a
        time outside ``[t0, end]``.
    RuntimeError
        If the integrator fails.

    Notes
    -----
    Each coordinate is solved on its own (they are decoupled), piecewise over the topology
    segments split at t1. On a piece ``[a, b)`` before t1 the tracking error is the closed form
    ``z(t) = ln(1 + (e^{z(a)} − 1)((t1 − t)/(t1 − a))^{η2})`` (no stiff z-dynamics is
    integrated) and ``ẋ = z(t) + g L e^{−Lx}`` is integrated in t. From t1 on ``z`` is constant
    per piece (0 unless a switch after t1 made it jump) and ``x`` is integrated in the time
    scale ``dτ/dt = η/(tf − t)``: ``dx/dτ = z·(tf − t)/η + L e^{−Lx}``, the last piece as in
    :func:`fwat_des.reference.continuous` until t = tf in floating point and x has settled;
    that is x(tf). In an empty interval ``L = 0``: ``ẋ = z``. Then ``v = z − φ1(t, x)``;
    ``v(tf) = lim v`` = the average of z over each connected component of the last graph (0
    when z ≡ 0), and from tf on ``v = v(tf)``, ``x = x(tf) + v(tf)(t − tf)``. DOP853,
    ``rtol = 1e-12``, ``atol = 1e-14·max|x0|`` (x = position − offset), dense output.
    Measured: x agrees with a direct integration of the 2n-dimensional system to ~1e-12
    (relative ~2e-12 for tracking errors of ±85); ``v = z + g L e^{−Lx}`` carries the absolute
    error ``g·λmax²·δx`` of x, which grows like 1/(tf − t) close to tf (~1e-7 at tf − 1e-3 in
    Example 2), while ``v(tf)`` itself is exact.
    """
    sc = scenario
    p = _params(sc)
    for name in ("gain_cap", "freeze_before", "input_limit"):
        if getattr(p, name) is not None:
            raise ValueError(
                f"protocol.guard.{name}: guards are not modelled by reference_second.continuous"
            )
    t = np.unique(np.asarray(times, dtype=float).ravel())
    t0, end, tf = sc.time.t0, sc.time.end_time, sc.time.tf
    if t.size and (not np.all(np.isfinite(t)) or t[0] < t0 or t[-1] > end):
        raise ValueError(f"times must lie in [t0, end] = [{t0:g}, {end:g}]")
    topo = Topology(sc)
    n = sc.agents.n
    ops = _OperatorCache(topo, n)
    P0, V0, off = _initial(sc)
    d = P0.shape[1]
    X = np.empty((len(t), n, d))
    V = np.empty((len(t), n, d))
    U = np.zeros((len(t), n, d))
    t_max = float(t[-1]) if t.size else t0
    budget = Budget(max_evaluations)  # over all coordinates
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        for c in range(d):
            solver = _Coordinate(p, topo, ops, t0, tf, t_max, budget)
            X[:, :, c], V[:, :, c] = solver.solve(P0[:, c] - off[:, c], V0[:, c], t)
        for r, ti in enumerate(t):
            if ti >= tf:
                continue
            H1 = p.t1 - ti if ti < p.t1 else None
            seg = ops.of_segment(topo.segment_index(to_ns(ti)))
            U[r] = _law(p, X[r], V[r], tf - ti, H1, seg)
    df = _frame(sc.agents.dynamics, t, X + off[None, :, :], V, U)
    df.attrs["status"] = "ok"
    df.attrs["diverged_at"] = None
    df.attrs["solver_steps"] = budget.steps  # over all coordinates
    return df
