"""Control laws, per agent.

A law is one small class with one method: given what agent i sensed and received at a sample
instant, return u_i. The engine calls it from :mod:`fwat_des.engine.agent`; the matrix forms that
the engine is checked against live, separately, in :mod:`fwat_des.reference`.

Contract (checked by ``tests/test_laws.py`` for every entry of :data:`LAWS`):

``u = law.input(t_ns, s, rel, received)`` where

* ``t_ns`` — the sample instant on the integer clock;
* ``s`` — the relative-state sum ``s_i = Σ_{j∈N_i} (x_j − x_i)`` agent i sensed;
* ``rel`` — the individual relative measurements ``x_j − x_i`` (same order as ``N_i``);
* ``received`` — the ``s_j`` carried by the freshest usable message of each neighbour that has
  one (neighbours never heard from contribute no term).

``law.sends`` says whether the law needs messages (only ``fwat`` here). A law with a prescribed
time returns 0 for ``t ≥ tf`` (decided on the integer clock). Exponentials overflow to ``inf`` (like
numpy); the agent reports a non-finite input as divergence, unless ``input_limit`` saturates it.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, ClassVar, Protocol

import numpy as np

from .clock import NS_PER_S, to_ns

if TYPE_CHECKING:
    from ..scenario.schema import ProtocolSection

#: above this e^y is taken as inf (math.exp raises from ≈ 709.7827)
EXP_MAX = 709.78


def exp(y: float) -> float:
    """``math.exp`` that overflows to ``inf`` (as numpy does) instead of raising."""
    return math.exp(y) if y < EXP_MAX else math.inf


def exps(values: np.ndarray) -> np.ndarray:
    """:func:`exp` of each value: the same numbers as the scalar law computes (``np.exp`` may
    differ from ``math.exp`` in the last bit)."""
    big = ~(values < EXP_MAX)  # as exp(): NaN too (the scalar law never sees one)
    out = np.fromiter(map(math.exp, np.where(big, 0.0, values).tolist()), float, len(values))
    out[big] = math.inf
    return out


class Law:
    """Base class: stores the parameters and the time gain g = c/(tf − t) (capped by ``gain_cap``).

    A law may also have ``inputs(t_ns, s, es, count, ok, esj)``: :meth:`input` for many agents at
    once (the vector engine, :mod:`fwat_des.engine.cohorts.vector`), with ``s`` their sums, ``es`` =
    e^s (when ``uses_exp``), ``count`` how many relative measurements each made, and ``ok``/``esj``
    (agents × neighbour slots) which neighbours' messages are usable and their e^{s_j}. It must give
    exactly the numbers :meth:`input` gives (same operations in the same order).
    """

    name: ClassVar[str]
    #: the ``[protocol]`` keys the law needs (all required)
    parameters: ClassVar[tuple[str, ...]] = ()
    order: ClassVar[int] = 1  # 1: single integrators (input), 2: double/unicycle (input2)
    sends: ClassVar[bool] = False
    uses_exp: ClassVar[bool] = False
    prescribed_time: ClassVar[bool] = True  # u = 0 for t ≥ tf

    def __init__(self, protocol: ProtocolSection, tf: float):
        self.p = protocol
        self.tf_ns = to_ns(tf)
        cap = protocol.guard.gain_cap
        c = self.gain_constant()
        # (None: a law without a time gain, which never calls gain())
        self._c = math.nan if c is None else c
        self.cap = math.inf if cap is None else cap
        # (tf − t) is replaced by max(tf − t, c / gain_cap), so that g = min(c / (tf − t), cap)
        self._floor = (c / cap) if (cap is not None and c is not None) else 0.0

    def gain_constant(self) -> float | None:
        """The constant c of the time gain g = c / (tf − t): η, or κ for pt-linear."""
        return self.p.eta

    def horizon(self, t_ns: int) -> float:
        """``tf − t`` in seconds, floored at c / gain_cap; only called for t < tf."""
        return max((self.tf_ns - t_ns) / NS_PER_S, self._floor)

    def gain(self, t_ns: int) -> float:
        """g(t) = min(c / (tf − t), gain_cap); only called for t < tf."""
        return min(self._c / ((self.tf_ns - t_ns) / NS_PER_S), self.cap)

    def input(self, t_ns: int, s: float, rel: list[float], received: list[float]) -> float:
        raise NotImplementedError

    def input_many(self, t_ns: int, sums, rels, receiveds) -> list[float]:
        """:meth:`input` for many agents at ``t_ns`` (the scalar engine's cohorts): the same
        numbers, agent by agent; a law may do its per-instant part once."""
        return [self.input(t_ns, s, r, rc) for s, r, rc in zip(sums, rels, receiveds, strict=True)]


class VectorLaw(Protocol):
    """What the vector engine needs of a law (:mod:`fwat_des.engine.cohorts.vector`): a :class:`Law`
    that
    also has ``inputs`` (:func:`fwat_des.model.engines.vector_runs`)."""

    @property
    def sends(self) -> bool: ...

    @property
    def uses_exp(self) -> bool: ...

    def inputs(
        self,
        t_ns: int,
        s: np.ndarray,
        es: np.ndarray | None,
        count: np.ndarray,
        ok: np.ndarray,
        esj: np.ndarray,
    ) -> np.ndarray: ...


class SecondOrderLaw(Protocol):
    """What the agents engine needs of a law of ``order = 2`` (:class:`FwATDouble`):
    ``input2``, per coordinate, giving the input and the tracking error."""

    def input2(
        self, t_ns: int, s: float, r: float, v: float, received: list[tuple[float, float]]
    ) -> tuple[float, float]: ...


class FwAT(Law):
    """``u_i = g(t) Σ_{j∈N_i} (e^{s_i} − e^{s_j})`` — the paper's eq. (our_consensus_law)."""

    name = "fwat"
    parameters = ("eta",)
    sends = True
    uses_exp = True

    def input(self, t_ns, s, rel, received):
        if t_ns >= self.tf_ns or not received:
            return 0.0
        es = exp(s)
        total = 0.0
        for sj in received:
            total += es - (math.exp(sj) if sj < EXP_MAX else math.inf)  # exp(sj), inline
        return self.gain(t_ns) * total

    def input_many(self, t_ns, sums, rels, receiveds):
        if t_ns >= self.tf_ns:
            return [0.0] * len(sums)
        g = self.gain(t_ns)
        out = []
        for s, received in zip(sums, receiveds, strict=True):
            if not received:
                out.append(0.0)
                continue
            es = exp(s)
            total = 0.0
            for sj in received:
                total += es - (math.exp(sj) if sj < EXP_MAX else math.inf)
            out.append(g * total)
        return out

    def inputs(self, t_ns, s, es, count, ok, esj):
        if t_ns >= self.tf_ns:
            return np.zeros(len(s))
        terms = np.where(ok, es[:, None] - esj, 0.0)
        total = np.zeros(len(s))
        for k in range(ok.shape[1]):  # neighbour by neighbour, as input() adds them
            total += terms[:, k]
        return np.where(ok.any(axis=1), self.gain(t_ns) * total, 0.0)


class Pal(Law):
    """``u_i = −g(t) (1 − e^{s_i})`` — Pal et al. 2020, eq. (Pal_consensus_law)."""

    name = "pal"
    parameters = ("eta",)
    uses_exp = True

    def input(self, t_ns, s, rel, received):
        if t_ns >= self.tf_ns or not rel:
            return 0.0
        return -self.gain(t_ns) * (1.0 - exp(s))

    def inputs(self, t_ns, s, es, count, ok, esj):
        if t_ns >= self.tf_ns:
            return np.zeros(len(s))
        return np.where(count > 0, -self.gain(t_ns) * (1.0 - es), 0.0)


class PrescribedTimeLinear(Law):
    """``u_i = κ/(tf − t) · s_i`` — prescribed-time linear baseline."""

    name = "pt-linear"
    parameters = ("kappa",)

    def gain_constant(self):
        return self.p.kappa

    def input(self, t_ns, s, rel, received):
        if t_ns >= self.tf_ns:
            return 0.0
        return self.gain(t_ns) * s

    def inputs(self, t_ns, s, es, count, ok, esj):
        if t_ns >= self.tf_ns:
            return np.zeros(len(s))
        return self.gain(t_ns) * s


class Linear(Law):
    """``u_i = k · s_i`` for all t — classic asymptotic consensus."""

    name = "linear"
    parameters = ("k",)
    prescribed_time = False

    def gain_constant(self):
        return None

    def input(self, t_ns, s, rel, received):
        return self.p.param("k") * s

    def inputs(self, t_ns, s, es, count, ok, esj):
        return self.p.param("k") * s


def _sig(y: float, a: float) -> float:
    return math.copysign(abs(y) ** a, y) if y != 0.0 else 0.0


class FiniteTime(Law):
    """``u_i = k Σ_j sig(x_j − x_i)^α``, 0 < α < 1 — Wang & Xiao 2010."""

    name = "finite-time"
    parameters = ("k", "alpha")
    prescribed_time = False

    def gain_constant(self):
        return None

    def input(self, t_ns, s, rel, received):
        alpha = self.p.param("alpha")
        return self.p.param("k") * sum(_sig(r, alpha) for r in rel)


class FixedTime(Law):
    """``u_i = Σ_j [a·sig(x_j − x_i)^μ + b·sig(x_j − x_i)^ν]``, 0 < μ < 1 < ν."""

    name = "fixed-time"
    parameters = ("a", "b", "mu", "nu")
    prescribed_time = False

    def gain_constant(self):
        return None

    def input(self, t_ns, s, rel, received):
        p = self.p
        a, b, mu, nu = p.param("a"), p.param("b"), p.param("mu"), p.param("nu")
        return sum(a * _sig(r, mu) + b * _sig(r, nu) for r in rel)


class FwATDouble(Law):
    """The double-integrator law, paper eq. (control_2nd), per agent and per coordinate.

    ``input2(t_ns, s, r, v, received) -> (u, e)`` with ``s``, ``r`` agent i's relative-state and
    relative-velocity sums, ``v`` its own velocity and ``received`` the ``(s_j, r_j)`` of each
    neighbour heard from::

        S1 = Σ_j (e^{s_i} − e^{s_j}),   S2 = Σ_j (e^{s_i}·r_i − e^{s_j}·r_j)
        φ1 = −g·S1,   e = v + φ1
        u  = g·S2 + (g/(tf − t))·S1 − [t < t1]·(η2/(t1 − t))·(1 − e^{−e})     (t < tf)

    With ``gain_cap`` every (tf − t) is max(tf − t, η/cap) and (t1 − t) is max(t1 − t, η2/cap).
    Without neighbours the coupling vanishes and the tracking term drives v to 0.
    """

    name = "fwat-double"
    parameters = ("eta", "eta2", "t1")
    order = 2
    sends = True

    def __init__(self, protocol: ProtocolSection, tf: float):
        super().__init__(protocol, tf)
        self.eta2 = protocol.param("eta2")
        self.t1_ns = to_ns(protocol.param("t1"))
        cap = protocol.guard.gain_cap
        self._floor1 = self.eta2 / cap if cap is not None else 0.0

    def input(self, t_ns, s, rel, received):  # pragma: no cover - second order only
        raise TypeError("fwat-double is a second-order law: use input2")

    def input2(
        self, t_ns: int, s: float, r: float, v: float, received: list[tuple[float, float]]
    ) -> tuple[float, float]:
        if t_ns >= self.tf_ns:
            return 0.0, v
        es = exp(s)
        s1 = 0.0
        s2 = 0.0
        for sj, rj in received:
            esj = exp(sj)
            s1 += es - esj
            s2 += es * r - esj * rj
        H = self.horizon(t_ns)
        g = self.p.param("eta") / H
        e = v - g * s1
        u = g * s2 + (g / H) * s1
        if t_ns < self.t1_ns:
            H1 = max((self.t1_ns - t_ns) / NS_PER_S, self._floor1)
            u -= (self.eta2 / H1) * (1.0 - exp(-e))
        return u, e


#: law name → class; adding a law is one class plus one line here.
LAWS: dict[str, type[Law]] = {
    cls.name: cls
    for cls in (FwAT, Pal, PrescribedTimeLinear, Linear, FiniteTime, FixedTime, FwATDouble)
}


#: the laws with ``inputs``, which the vector engine runs
VECTOR_LAWS: tuple[str, ...] = tuple(name for name, cls in LAWS.items() if hasattr(cls, "inputs"))


def vector_laws_text() -> str:
    """``"fwat, pal, pt-linear or linear"``, for messages."""
    return f"{', '.join(VECTOR_LAWS[:-1])} or {VECTOR_LAWS[-1]}"


def make_law(protocol: ProtocolSection, tf: float) -> Law:
    return LAWS[protocol.law](protocol, tf)
