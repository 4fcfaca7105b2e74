"""Second-order dynamics kept in numpy arrays, for the vector engine
(:mod:`fwat_des.engine.cohorts.vector2`): :class:`~fwat_des.model.dynamics.DoubleIntegrator` and
:class:`~fwat_des.model.dynamics.Unicycle` for every agent at once.

The closed forms are the per-agent ones, element-wise and written in the same order of
operations, so the numbers are the same to the bit: ``x + v τ + u τ τ / 2`` and ``v + u τ``
with ``τ = (t − t_k) / 10⁹`` from the integer clock; the unicycle's heading by the same RK4
substeps, each agent with its own count, its sines, cosines and norms from :mod:`math` (numpy's
may differ from them in the last bit). The initial values are the per-agent model's
(:meth:`from_model`), so both engines start from the same numbers.
"""

from __future__ import annotations

import cmath
import math

import numpy as np

from .clock import NS_PER_S
from .dynamics import DoubleIntegrator, Unicycle, unicycle_row


def _each(fn, *args: np.ndarray) -> np.ndarray:
    """``fn`` (a :mod:`math` function) of each value (of each tuple of values), as an array."""
    return np.fromiter(map(fn, *(a.tolist() for a in args)), float, len(args[0]))


def _sin_cos(angle: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`math.sin` and :func:`math.cos` of each value, from one :func:`cmath.exp` of
    ``i·value`` each: CPython works out exp(0 + iy) as exp(0)·cos y + i·exp(0)·sin y with the
    C library's cos and sin, the functions behind ``math.cos`` and ``math.sin``, and exp(0) is
    1, so the same numbers (NaN for NaN, and a ValueError for ±∞ as ``math.sin`` raises) for
    one Python call instead of two (``tests/test_unicycle.py`` holds them to ``math``'s)."""
    z = np.zeros(len(angle), dtype=complex)
    z.imag = angle
    e = np.fromiter(map(cmath.exp, z.tolist()), complex, len(angle))
    return e.imag, e.real


class DoubleIntegratorArrays:
    """Every agent's anchor (``t``), position ``x``, velocity ``v``, held input ``u`` and
    reported tracking error ``e`` as arrays (agents × coordinates), and its ``offsets`` x*;
    ``positions(t)`` and ``velocities(t)`` are every agent's (or some ``rows``') at ``t``."""

    def __init__(self, model: DoubleIntegrator):
        self.dims = model.dims
        self.state_columns = model.state_columns
        self.position_columns = model.position_columns
        self.input_columns = model.input_columns
        self.extra_columns = model.extra_columns
        self.n = n = model.n
        d = self.dims
        self._x0 = model.initial_consensus_values()
        self.offsets = np.array(model.offsets, dtype=float).reshape(n, d)
        self.x = np.array(model.x, dtype=float).reshape(n, d)
        self.v = np.array(model.v, dtype=float).reshape(n, d)
        self.u = np.zeros((n, d))
        self.e = np.zeros((n, d))
        self.t = np.array(model.t, dtype=np.int64)

    @classmethod
    def from_model(cls, model: DoubleIntegrator) -> DoubleIntegratorArrays:
        """The arrays of a per-agent model (a unicycle's with its headings)."""
        if isinstance(model, Unicycle):
            return UnicycleArrays(model)
        return cls(model)

    def initial_consensus_values(self) -> np.ndarray:
        return self._x0

    def _tau(self, t_ns: int, rows: np.ndarray | slice) -> np.ndarray:
        return ((t_ns - self.t[rows]) / NS_PER_S)[:, None]

    def positions(self, t_ns: int, rows: np.ndarray | slice = slice(None)) -> np.ndarray:
        tau = self._tau(t_ns, rows)
        return self.x[rows] + self.v[rows] * tau + self.u[rows] * tau * tau / 2

    def velocities(self, t_ns: int, rows: np.ndarray | slice = slice(None)) -> np.ndarray:
        return self.v[rows] + self.u[rows] * self._tau(t_ns, rows)

    def commit_many(self, agents: np.ndarray, t_ns: int, pos, vel, u, e) -> None:
        """Agents ``agents`` are at ``pos`` with velocity ``vel`` at ``t_ns`` (from
        :meth:`positions`, :meth:`velocities`), re-anchor there and hold ``u`` (reporting
        ``e``)."""
        self._advance(agents, t_ns)
        self.x[agents] = pos
        self.v[agents] = vel
        self.t[agents] = t_ns
        self.u[agents] = u
        self.e[agents] = e

    def _advance(self, agents: np.ndarray, t_ns: int) -> None:
        """Hook for state beyond the hand (the unicycle's heading), before re-anchoring."""

    def snapshot(self, t_ns: int) -> dict[str, np.ndarray]:
        return {
            "x": self.positions(t_ns)[:, 0],
            "v": self.velocities(t_ns)[:, 0],
            "u": self.u[:, 0].copy(),
            "e": self.e[:, 0].copy(),
        }


class UnicycleArrays(DoubleIntegratorArrays):
    """:class:`~fwat_des.model.dynamics.Unicycle` in arrays: the hands as double integrators,
    the headings integrated from each agent's anchor by the per-agent RK4 substeps."""

    def __init__(self, model: Unicycle):
        super().__init__(model)
        self.ell = model.ell
        self.theta = np.array(model.theta, dtype=float)
        self.max_turn = model.MAX_TURN_PER_SUBSTEP
        self.max_substeps = model.MAX_SUBSTEPS

    def headings(self, t_ns: int, rows: np.ndarray | slice = slice(None)) -> np.ndarray:
        """θ(t) of ``rows`` (:meth:`Unicycle.heading`, agent by agent, in arrays)."""
        tau = (t_ns - self.t[rows]) / NS_PER_S
        return self.turned(self.theta[rows], tau, self.v[rows], self.u[rows])

    def turned(self, theta, tau, v, u) -> np.ndarray:
        """Headings ``theta`` after ``tau`` seconds (each its own) of hand velocities ``v`` +
        ``u``·s (agents × 2): :meth:`Unicycle.heading`'s RK4 substeps, element-wise."""
        theta = theta.copy()
        moving = np.flatnonzero(tau > 0.0)
        if not len(moving):
            return theta
        tau = tau[moving]
        a, b = v.take(moving, axis=0), u.take(moving, axis=0)  # (v[moving]'s rows, faster)
        ax, ay, bx, by = a[:, 0], a[:, 1], b[:, 0], b[:, 1]
        ell = self.ell
        bound = (_each(math.hypot, ax, ay) + _each(math.hypot, bx, by) * tau) / ell
        turn = bound * tau / self.max_turn
        wild = ~(turn <= self.max_substeps)  # (NaN too): the heading is NaN
        steps = np.where(wild, 0, np.maximum(1, np.ceil(np.where(wild, 0, turn))))
        dt = tau / np.maximum(steps, 1)
        th = np.where(wild, np.nan, theta[moving])
        s = np.zeros(len(tau))
        for k in range(int(steps.max(initial=0))):
            live = np.flatnonzero(steps > k)  # agents with a k-th substep
            if len(live) < len(tau):
                th_l, s_l, dt_l = th[live], s[live], dt[live]
                co = (ax[live], ay[live], bx[live], by[live])
            else:
                th_l, s_l, dt_l, co = th, s, dt, (ax, ay, bx, by)

            def rate(angle: np.ndarray, at: np.ndarray, co=co) -> np.ndarray:
                cx, cy, dx, dy = co
                sin, cos = _sin_cos(angle)
                return (-sin * (cx + dx * at) + cos * (cy + dy * at)) / ell

            half = dt_l / 2
            mid = s_l + half
            k1 = rate(th_l, s_l)
            k2 = rate(th_l + half * k1, mid)
            k3 = rate(th_l + half * k2, mid)
            k4 = rate(th_l + dt_l * k3, s_l + dt_l)
            th[live] = th_l + dt_l / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            s[live] = s_l + dt_l
        theta[moving] = th
        return theta

    def _advance(self, agents: np.ndarray, t_ns: int) -> None:
        self.theta[agents] = self.headings(t_ns, agents)

    def snapshot(self, t_ns: int) -> dict[str, np.ndarray]:
        hand, hv = self.positions(t_ns), self.velocities(t_ns)
        th = self.headings(t_ns)
        return unicycle_row(self.ell, hand, hv, th, self.u.copy(), self.e.copy())
