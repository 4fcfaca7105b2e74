"""The single-integrator continuous-time solution ``ẋ = u(t, x)``; laws with a terminal time
``tf`` are integrated in the time scale ``τ`` where they are autonomous.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray

from ..model.clock import to_ns, to_s
from ..model.graphs import Topology
from ..scenario.derived import initial_states_of, topology_of
from ..scenario.schema import Scenario
from .operators import OperatorCache, Operators
from .single_law import MatrixLaw, matrix_law, single_frame
from .solver import ATOL, RTOL, SETTLE_TIME, TAU_MAX, Budget, Joined, dop853, evaluate

SNAP = 1e-11  # finite-/fixed-time: consensus declared when every |x_i − x_j| ≤ SNAP·scale


@dataclass(frozen=True)
class _Piece:
    """``[a, b]`` (s) with one graph, integrated in τ (``tau``) or in t."""

    a: float
    b: float
    segment: int
    tau: bool


class _Continuous:
    """The continuous-time solution of one scenario, piece by piece over ``[t0, t_stop]``."""

    def __init__(
        self,
        sc: Scenario,
        law: MatrixLaw,
        topo: Topology,
        t_max: float,
        budget: Budget | None = None,
    ):
        self.budget = budget or Budget(None)
        self.law, self.topo = law, topo
        self.n = sc.agents.n
        self.ops = OperatorCache(topo, self.n)
        self.t0, self.tf = sc.time.t0, sc.time.tf
        self.x0 = np.array(initial_states_of(sc)["x"], dtype=float)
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
            return evaluate(sol, ts, sol.y[:, -1]), sol.y[:, -1]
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
        return evaluate(sol, ts, x_end), x_end

    def _piece_in_tau(
        self, p: _Piece, ops: Operators, x: NDArray[np.float64], ts: NDArray[np.float64]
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
        return evaluate(sol, self.tau(ts), x_end), x_end

    def _settle(self, rhs: Callable, s_a: float, x: NDArray[np.float64], ops: Operators):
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
        return Joined(sol, more)

    def _solve(self, rhs: Callable, span: tuple[float, float], x: NDArray[np.float64], **kw):
        scale = f" ({'τ' if self.law.has_tf else 't'} span)"
        return dop853(rhs, span, x, self.atol, self.budget, "reference.continuous", scale, **kw)

    @staticmethod
    def _consensus(x: NDArray[np.float64], ops: Operators) -> NDArray[np.float64]:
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
    sc = scenario
    law = matrix_law(sc, own_matrix=False)
    t = np.unique(np.asarray(times, dtype=float).ravel())
    t0, end = sc.time.t0, sc.time.end_time
    if t.size and (not np.all(np.isfinite(t)) or t[0] < t0 or t[-1] > end):
        raise ValueError(f"times must lie in [t0, end] = [{t0:g}, {end:g}]")
    t_max = float(t[-1]) if t.size else t0
    solver = _Continuous(sc, law, topology_of(sc), t_max, Budget(max_evaluations))
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        X = solver.states(t)
        U = solver.inputs(t, X)
    df = single_frame(t, X, U)
    df.attrs["status"] = "ok"
    df.attrs["diverged_at"] = None
    df.attrs["solver_steps"] = solver.budget.steps
    return df
