"""The ``fwat-double`` continuous-time solution, the stiff start handled by the closed form of
the tracking error (see :mod:`.second_law`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike

from ..model.clock import to_ns, to_s
from ..model.graphs import Topology
from ..scenario.derived import topology_of
from ..scenario.schema import Scenario
from .operators import OperatorCache, Operators
from .second_law import (
    Array,
    SecondParams,
    phi1,
    second_frame,
    second_initial,
    second_law,
    second_params,
)
from .solver import ATOL, RTOL, SETTLE_TIME, TAU_MAX, Budget, Joined, dop853, evaluate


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
        p: SecondParams,
        topo: Topology,
        ops: OperatorCache,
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
        z = v0 + phi1(self.p.eta, self.tf - a, x, prev)
        t_end = self.t0
        for pc in pieces:
            ops = self.ops.of_segment(pc.segment)
            if ops is not prev:  # a switch: v and x are continuous, z = v + φ1 jumps
                H = self.tf - pc.a
                z = z + (phi1(self.p.eta, H, x, ops) - phi1(self.p.eta, H, x, prev))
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
            V[last] = z - phi1(self.p.eta, self.tf - t_end, x, prev)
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
        self, pc: _Piece, ops: Operators, x: Array, z_a: Array, ts: Array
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
        xs = evaluate(sol, ts, x_b)
        vs = zfun(ts).T - phi1(p.eta, tf - ts, xs.T, ops).T
        return x_b, zfun(pc.b), xs, vs

    def _after_t1(
        self, pc: _Piece, ops: Operators, x: Array, z: Array, ts: Array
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
        xs = evaluate(sol, self.tau(ts), x_b)
        vs = z[None, :] - phi1(p.eta, tf - ts, xs.T, ops).T
        return x_b, xs, vs

    def _settle(self, rhs: Callable, s_a: float, x: Array, ops: Operators):
        """As :meth:`fwat_des.reference.single_continuous._Continuous._settle`: up to ``τ = η·ln((tf
        − t0)/1e-15)``,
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
        return Joined(sol, more)

    def _solve(self, rhs: Callable, span: tuple[float, float], x: Array, **kw):
        return dop853(rhs, span, x, self.atol, self.budget, "reference.continuous", **kw)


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
    p = second_params(sc)
    for name in ("gain_cap", "freeze_before", "input_limit"):
        if getattr(p, name) is not None:
            raise ValueError(
                f"protocol.guard.{name}: guards are not modelled by the continuous-time "
                "reference of fwat-double"
            )
    t = np.unique(np.asarray(times, dtype=float).ravel())
    t0, end, tf = sc.time.t0, sc.time.end_time, sc.time.tf
    if t.size and (not np.all(np.isfinite(t)) or t[0] < t0 or t[-1] > end):
        raise ValueError(f"times must lie in [t0, end] = [{t0:g}, {end:g}]")
    topo = topology_of(sc)
    n = sc.agents.n
    ops = OperatorCache(topo, n)
    P0, V0, off = second_initial(sc)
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
            U[r] = second_law(p, X[r], V[r], tf - ti, H1, seg)
    df = second_frame(sc.agents.dynamics, t, X + off[None, :, :], V, U)
    df.attrs["status"] = "ok"
    df.attrs["diverged_at"] = None
    df.attrs["solver_steps"] = budget.steps  # over all coordinates
    return df
