"""The vector engine for second-order agents: double integrators and unicycle hands with a law
of ``order = 2`` that has a vectorised form (``inputs2``; ``fwat-double``).

The life of one sample is :class:`fwat_des.engine.agent.SecondOrderAgent`'s, lived by every
member of an instant's cohort at once, as :mod:`fwat_des.engine.cohorts.vector` lives the first-
order one (read its docstring first: cohorts, the scheduled network, why doing phase 1 at the
phase-2 event changes nothing). Per coordinate c:

1. *phase 1*: the members' consensus variables x − x* and velocities at t and their
   neighbours' (closed forms, :class:`~fwat_des.model.dynamics_arrays.DoubleIntegratorArrays`;
   with ``sensing.mode = "messages"``, the x and v carried by the freshest messages that arrived
   before t); the sums ``s_c = Σ_j (x_j,c − x_i,c)`` and ``r_c = Σ_j (v_j,c − v_i,c)``, added
   neighbour by neighbour in neighbour order, each relative measurement with its noise draw in
   the agent's order (coordinate by coordinate, the positions' draws before the velocities');
   the messages carry ``(e^{s_c}, r_c)`` per coordinate (and x, v when sensing by messages);
2. the arrivals due at t (zero-delay messages of this instant included);
3. *phase 2*: ``Law.inputs2`` per coordinate from the usable messages held, the guards, the
   divergence check (inputs, positions and velocities finite, positions within ``log.blowup``)
   and the commit (a unicycle's heading integrated to t first).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, cast

import numpy as np

from ...model.dynamics import DoubleIntegrator, Unicycle, make_dynamics
from ...model.dynamics_arrays import DoubleIntegratorArrays
from ...model.law_base import in_order_totals
from ...model.laws import exps
from .vector import Cohorts

if TYPE_CHECKING:
    from ...model.law_base import SecondOrderVectorLaw


class SecondOrderCohorts(Cohorts):
    """The vector engine's shared state and the step of one instant, for second-order agents.

    A message's payload columns: ``e^{s_c}`` and ``r_c`` for each coordinate c (columns 2c and
    2c + 1), then, with sensing by messages, the sender's x − x* and v (columns 2·dims + c and
    3·dims + c)."""

    @property
    def dims(self) -> int:
        """Coordinates per agent: 1 for double integrators, 2 for unicycle hands."""
        unicycle = self.sim.scenario.agents.dynamics == "unicycle"
        return Unicycle.dims if unicycle else DoubleIntegrator.dims

    def payload_width(self) -> int:
        return (4 if self.by_messages else 2) * self.dims

    def draws_per_neighbour(self) -> int:
        return 2 * self.dims  # per coordinate, the position's and the velocity's

    def dynamics(self, initial, t0_ns: int) -> DoubleIntegratorArrays:  # type: ignore[override]
        model = make_dynamics(self.sim.scenario, initial, t0_ns)
        self.dyn2 = DoubleIntegratorArrays.from_model(model)
        return self.dyn2

    def summed2(self, M, ok, count, xi, vi, rel_of):
        """Phase 1's sums per coordinate c — ``s`` of the consensus variables' relative
        measurements, ``r`` of the velocities' (``rel_of(c, which, own, out)``: 0 positions, 1
        velocities; written into ``out`` and returned) — each measurement with its noise draw
        in the agent's order (coordinate by coordinate, the positions' draws before the
        velocities'), and e^s per coordinate."""
        m, k = ok.shape
        d = self.dims
        draws = None
        if self.noise_bank is not None and k and count.max() > 0:
            draws = self.noise_bank.take(M, 2 * d * count)
            col = np.cumsum(ok, axis=1) - 1 if self.by_messages else np.arange(k)[None, :]
            col = np.broadcast_to(col, (m, k))
        # a pad (the agent itself) measures exactly 0.0 when sensing is exact and the states
        # finite; otherwise pads and unusable messages are set to 0.0, which adds nothing
        exact_pads = not self.by_messages and draws is None
        # neighbour by neighbour, the 2·dims sums' terms side by side (s_0, r_0, s_1, …): one
        # addition adds them all, each in neighbour order
        terms = np.empty((k, 2 * d, m))
        for c in range(d):
            for which, own in enumerate((xi, vi)):
                into = terms[:, 2 * c + which].T  # (rel_of writes there)
                rel = rel_of(c, which, own, into)
                if draws is not None:
                    at = np.clip((2 * c + which) * count[:, None] + col, 0, draws.shape[1] - 1)
                    np.add(rel, self.noise * np.take_along_axis(draws, at, axis=1), out=into)
        if not (exact_pads and np.isfinite(terms).all()):
            terms = np.where(ok.T[:, None, :], terms, 0.0)
        sums = in_order_totals(terms)
        s, r = sums[0::2].T, sums[1::2].T
        return s, r, list(exps(s.T.ravel()).reshape(d, m))  # (all coordinates in one call)

    def _step(self, t: int, M: np.ndarray) -> None:
        sim, net = self.sim, self.network
        net.begin(t)
        law = cast("SecondOrderVectorLaw", self.law)
        dyn, d = self.dyn2, self.dims
        hood = self.hood(t)
        g = hood.of(M)
        m, k = len(M), hood.dmax
        P, V = dyn.positions(t), dyn.velocities(t)
        X = P - dyn.offsets  # the consensus variable x − x*
        xi, vi = X.take(M, axis=0), V.take(M, axis=0)  # (X[M]'s rows: take is faster)
        # phase 1: sense -----------------------------------------------------------------
        if self.by_messages:
            net.deliver(t, inclusive=False)
            ok = g.ok & net.usable(g.in_link, t) if k else g.ok
            count = ok.sum(axis=1)
        else:
            ok, count = g.ok, g.deg

        def rel_of(c: int, which: int, own: np.ndarray, out: np.ndarray) -> np.ndarray:
            if self.by_messages:
                if not k:
                    return out
                held = net.held_pay[(2 + which) * d + c]
                return np.subtract(held[g.in_link], own[:, c, None], out=out)
            return np.subtract((X if which == 0 else V)[:, c][g.nb], own[:, c, None], out=out)

        s, r, es = self.summed2(M, ok, count, xi, vi, rel_of)
        # phase 1: send --------------------------------------------------------------------
        if self.sends and len(g.send_row):
            pay = []
            for c in range(d):
                pay += [es[c], r[:, c]]
            if self.by_messages:
                pay += [xi[:, c] for c in range(d)] + [vi[:, c] for c in range(d)]
            net.broadcast_from(g.send_row, g.send_link, self.seq[M], t, pay)
        self.seq[M] += 1
        # phase 2: read what is held, compute, hold ---------------------------------------
        if k:
            net.deliver(t, inclusive=True)
            rok = g.ok & net.usable(g.in_link, t)
        else:
            rok = np.zeros((m, 0), dtype=bool)
        u, e = np.empty((m, d)), np.empty((m, d))
        for c in range(d):
            esj = net.held_pay[2 * c][g.in_link] if k else np.zeros((m, 0))
            rj = net.held_pay[2 * c + 1][g.in_link] if k else np.zeros((m, 0))
            u[:, c], e[:, c] = law.inputs2(t, s[:, c], r[:, c], vi[:, c], es[c], rok, esj, rj)
        u = self.guarded(t, u)
        pos = P.take(M, axis=0)
        fine = np.isfinite(u).all(axis=1) & np.isfinite(pos).all(axis=1)
        fine &= np.isfinite(vi).all(axis=1)
        good = fine & (np.abs(pos).max(axis=1) <= sim.blowup)
        if not good.all():
            b = int(np.argmin(good))
            i = int(M[b])
            state = (*pos[b].tolist(), *vi[b].tolist())
            state_ok = bool(np.isfinite(state).all()) and bool(np.abs(pos[b]).max() <= sim.blowup)
            held_u = tuple(dyn.u[i].tolist())
            since = int(dyn.t[i])
            sim.diverge_agent(t, i, state, tuple(u[b].tolist()), held_u, since, state_ok=state_ok)
            M, u, e, pos, vi = M[good], u[good], e[good], pos[good], vi[good]
        self.max_abs[M] = np.maximum(self.max_abs[M], np.abs(u).max(axis=1))
        dyn.commit_many(M, t, pos, vi, u, e)
