"""The vector engine's windows for double integrators and unicycle hands (``fwat-double`` and
any second-order law with ``inputs2_at``): :mod:`fwat_des.engine.cohorts.vector_async`'s windows
and levels, each level living :mod:`fwat_des.engine.cohorts.vector2`'s second-order sample (read
both first) with every member at its own instant.

Per coordinate c, a member senses ``s_c = Σ_j (x_j,c − x_i,c)`` on the consensus variable
x − x* and ``r_c = Σ_j (v_j,c − v_i,c)`` (closed forms from each agent's anchor: its sample in
the window before the member's instant, or its state when the window opened), each relative
measurement with its noise draw in the agent's order; its messages carry ``(e^{s_c}, r_c)`` (and
x − x*, v when sensing by messages); phase 2 is ``Law.inputs2_at``, the guards, the divergence
check (inputs, positions and velocities finite, positions within ``log.blowup``). Unicycles run
their hands so; a heading depends on its own hand only and nothing reads it before the log row at
the window's end, so each agent's is integrated at the window's close, sample by sample through
the samples it keeps (:meth:`SecondOrderWindowCohorts._headings`: the per-agent engine's RK4
substeps from each sample's anchor, element-wise across agents).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, cast

import numpy as np

from ...model.dynamics_arrays import UnicycleArrays
from .vector2 import SecondOrderCohorts
from .vector_async import WindowCohorts, _Window

if TYPE_CHECKING:
    from ..simulation import Simulation


class SecondOrderWindowCohorts(WindowCohorts, SecondOrderCohorts):
    """Windows of double-integrator (or unicycle-hand) samples. A message's payload columns are
    :class:`SecondOrderCohorts`'."""

    def __init__(self, sim: Simulation):
        super().__init__(sim)
        self.law2 = cast("_WindowLaw2", sim.law)

    def _anchor_times(self) -> np.ndarray:
        return self.dyn2.t

    def _anchors(self, w: _Window) -> None:
        S, d, dyn = len(w.T), self.dims, self.dyn2
        w.AX = np.concatenate([dyn.x, np.empty((S, d))])  # positions
        w.AV = np.concatenate([dyn.v, np.empty((S, d))])
        w.AU = np.concatenate([dyn.u, np.empty((S, d))])
        w.E = np.empty((S, d))
        w.U = np.empty((S, d))
        w.offsets = dyn.offsets
        # (all x* +0.0, the usual case without a formation: x − 0.0 is x, bit for bit)
        w.offsets_zero = not (dyn.offsets.any() or np.signbit(dyn.offsets).any())

    def _level(self, c0: int, c1: int, w: _Window) -> None:
        a, T, own, ok_all, deg, reads1, reads2 = w.head()
        AX, AV, AU = w.AX, w.AV, w.AU
        net, law, d = self.net, self.law2, self.dims
        n = self.n
        M, t = a[c0:c1], T[c0:c1]
        ok = self._sensed(w, c0, c1)
        m, k = ok.shape
        # phase 1: sense (DoubleIntegratorArrays' closed forms) ----------------------------
        if self.by_messages:
            A = own[c0:c1]
            tau = w.since_own[c0:c1][:, None]
            av, aut = AV.take(A, axis=0), AU.take(A, axis=0) * tau
            pos = AX.take(A, axis=0) + av * tau + aut * tau / 2
            vi = av + aut
            xi = pos if w.offsets_zero else pos - w.offsets.take(M, axis=0)  # x − x*
            count = ok.sum(axis=1)
        else:  # the own anchor and the neighbours' side by side (column 0: its own)
            # (``take`` along the rows: the same values as indexing, several times faster for
            # an array of more than one dimension)
            count = deg[c0:c1]
            C = w.both[c0:c1]
            tb = w.since_both[c0:c1][:, :, None]
            bv, but = AV.take(C, axis=0), AU.take(C, axis=0) * tb
            P = AX.take(C, axis=0) + bv * tb + but * tb / 2
            X = P if w.offsets_zero else P - w.offsets.take(w.who[c0:c1], axis=0)
            V = bv + but
            pos, xi, vi = P[:, 0], X[:, 0], V[:, 0]
            Xj, Vj = X[:, 1:], V[:, 1:]

        def rel_of(c: int, which: int, mine: np.ndarray, out: np.ndarray) -> np.ndarray:
            if not self.by_messages:
                return np.subtract((Xj if which == 0 else Vj)[:, :, c], mine[:, c, None], out=out)
            if not k:
                return out
            assert reads1 is not None
            got = net.pay[(2 + which) * d + c][reads1[0][c0:c1]]
            return np.subtract(got, mine[:, c, None], out=out)

        s, r, es = self.summed2(M, ok, count, xi, vi, rel_of)
        if self.sends:  # the payloads of this level's messages
            at_pay = slice(net.base + c0, net.base + c1)
            for c in range(d):
                net.pay[2 * c][at_pay], net.pay[2 * c + 1][at_pay] = es[c], r[:, c]
                if self.by_messages:
                    net.pay[2 * d + c][at_pay], net.pay[3 * d + c][at_pay] = xi[:, c], vi[:, c]
        # phase 2: read what is held, compute, hold -----------------------------------------
        if k and reads2 is not None:
            rok, src = ok_all[c0:c1] & reads2[1][c0:c1], reads2[0][c0:c1]
        else:
            rok, src = np.zeros((m, 0), dtype=bool), np.zeros((m, 0), dtype=np.int64)
        # the coordinates' rows stacked (coordinate 0's members, then 1's): one call for all,
        # each row one member's one coordinate, as input2 is called for each
        esj = _stacked([net.pay[2 * c][src] for c in range(d)])
        rj = _stacked([net.pay[2 * c + 1][src] for c in range(d)])
        u, e = law.inputs2_at(
            _stacked([t] * d), s.T.ravel(), r.T.ravel(), vi.T.ravel(), _stacked(es),
            _stacked([rok] * d), esj, rj,
        )  # fmt: skip
        u, e = u.reshape(d, m).T, e.reshape(d, m).T
        u = self.guarded_at(t, u)
        w.U[c0:c1], w.E[c0:c1] = u, e
        AX[n + c0 : n + c1], AV[n + c0 : n + c1], AU[n + c0 : n + c1] = pos, vi, u

    def _verdicts(self, w: _Window) -> np.ndarray:
        """Each sample's verdict: its inputs, position and velocity finite, its position within
        ``log.blowup``."""
        pos, vel = w.AX[self.n :], w.AV[self.n :]
        fine = np.isfinite(w.U).all(axis=1) & np.isfinite(pos).all(axis=1)
        fine &= np.isfinite(vel).all(axis=1)
        return fine & (np.abs(pos).max(axis=1) <= self.sim.blowup)

    def _commit(self, w: _Window, agents: np.ndarray, at: np.ndarray) -> None:
        n, dyn = self.n, self.dyn2
        if isinstance(dyn, UnicycleArrays):  # (from the anchors at the window's start)
            dyn.theta[agents] = self._headings(w, dyn, agents, at)
        dyn.x[agents], dyn.v[agents] = w.AX[n + at], w.AV[n + at]
        dyn.u[agents], dyn.e[agents], dyn.t[agents] = w.AU[n + at], w.E[at], w.AT[n + at]

    def _headings(self, w: _Window, dyn: UnicycleArrays, agents, at) -> np.ndarray:
        """The headings of unicycles ``agents`` at their samples ``at`` (level positions):
        integrated sample by sample through the window, as each commit of the per-agent
        engine does (:meth:`Unicycle.heading` from each sample's anchor: its velocity, its
        held input, the time since)."""
        n, own = self.n, w.own
        chain = [n + at]  # each agent's samples back to its anchor at the window's start
        while (chain[-1] >= n).any():
            cur = chain[-1]
            chain.append(np.where(cur >= n, own[np.maximum(cur - n, 0)], cur))
        theta = dyn.theta[agents]
        for cur in reversed(chain[:-1]):  # the agents' first samples first
            live = np.flatnonzero(cur >= n)
            q = cur[live] - n
            anchor = own[q]
            v, u = w.AV.take(anchor, axis=0), w.AU.take(anchor, axis=0)
            theta[live] = dyn.turned(theta[live], w.since_own[q], v, u)
        return theta

    def _diverged(self, w: _Window, b: int) -> tuple:
        n, A = self.n, int(w.own[b])
        pos, vel = w.AX[n + b], w.AV[n + b]
        state = (*pos.tolist(), *vel.tolist())
        state_ok = bool(np.isfinite(state).all()) and bool(np.abs(pos).max() <= self.sim.blowup)
        held = tuple(w.AU[A].tolist())
        return state, tuple(w.U[b].tolist()), held, int(w.AT[A]), state_ok

    def _sizes(self, w: _Window) -> np.ndarray:
        return np.abs(w.U).max(axis=1)


def _stacked(parts: list[np.ndarray]) -> np.ndarray:
    """The parts' rows one after the other (the one part itself)."""
    return parts[0] if len(parts) == 1 else np.concatenate(parts)


class _WindowLaw2:
    """What the windows need of a second-order law: ``inputs2_at``
    (:meth:`fwat_des.model.laws.FwATDouble.inputs2_at`)."""

    def inputs2_at(self, t_ns, s, r, v, es, ok, esj, rj) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError
