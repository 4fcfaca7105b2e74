"""The shipped control laws, per agent, and the registry of laws (:data:`LAWS`).

Each law is one class on :class:`~fwat_des.model.law_base.Law` (the contract is written
there); the shipped laws are registered exactly as a user's law is. The matrix forms the
engine is checked against live, separately, in :mod:`fwat_des.reference`.

Imports: model.law_base, model.params, model.plugins.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Annotated, Any, TypeVar

import numpy as np
from pydantic import Field, StrictFloat

from .clock import NS_PER_S, to_ns
from .law_base import (
    EXP_MAX,
    Law,
    SecondOrderLaw,
    VectorLaw,
    _definer,
    exp,
    exps,
    in_order_totals,
    powers,
)
from .params import Instant, LawParams, PosFloat
from .plugins import PluginError, Registry

if TYPE_CHECKING:
    from ..scenario.schema import ProtocolSection

__all__ = [
    "EXP_MAX",
    "LAWS",
    "Law",
    "SecondOrderLaw",
    "VectorLaw",
    "exp",
    "exps",
    "law_class",
    "make_law",
    "register_law",
]


class _Eta(LawParams):
    eta: PosFloat


class _K(LawParams):
    k: PosFloat


class FwAT(Law):
    """``u_i = g(t) Σ_{j∈N_i} (e^{s_i} − e^{s_j})`` — the paper's eq. (our_consensus_law)."""

    name = "fwat"
    Params = _Eta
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
        total = in_order_totals(terms.T)  # (neighbour by neighbour, as input() adds them)
        return np.where(ok.any(axis=1), self.gain(t_ns) * total, 0.0)

    def inputs_at(self, t_ns, s, es, count, ok, esj):
        total = in_order_totals(np.where(ok, es[:, None] - esj, 0.0).T)
        live = ok.any(axis=1) & (t_ns < self.tf_ns)
        return np.where(live, self.gains(t_ns) * total, 0.0)


class Pal(Law):
    """``u_i = −g(t) (1 − e^{s_i})`` — Pal et al. 2020, eq. (Pal_consensus_law)."""

    name = "pal"
    Params = _Eta
    uses_exp = True

    def input(self, t_ns, s, rel, received):
        if t_ns >= self.tf_ns or not rel:
            return 0.0
        return -self.gain(t_ns) * (1.0 - exp(s))

    def inputs(self, t_ns, s, es, count, ok, esj):
        if t_ns >= self.tf_ns:
            return np.zeros(len(s))
        return np.where(count > 0, -self.gain(t_ns) * (1.0 - es), 0.0)

    def inputs_at(self, t_ns, s, es, count, ok, esj):
        live = (count > 0) & (t_ns < self.tf_ns)
        return np.where(live, -self.gains(t_ns) * (1.0 - es), 0.0)


class PrescribedTimeLinear(Law):
    """``u_i = κ/(tf − t) · s_i`` — prescribed-time linear baseline."""

    name = "pt-linear"

    class Params(LawParams):
        kappa: PosFloat

    def gain_constant(self):
        return self.params.kappa

    def input(self, t_ns, s, rel, received):
        if t_ns >= self.tf_ns:
            return 0.0
        return self.gain(t_ns) * s

    def inputs(self, t_ns, s, es, count, ok, esj):
        if t_ns >= self.tf_ns:
            return np.zeros(len(s))
        return self.gain(t_ns) * s

    def inputs_at(self, t_ns, s, es, count, ok, esj):
        return np.where(t_ns < self.tf_ns, self.gains(t_ns) * s, 0.0)


class Linear(Law):
    """``u_i = k · s_i`` for all t — classic asymptotic consensus."""

    name = "linear"
    Params = _K
    prescribed_time = False

    def input(self, t_ns, s, rel, received):
        return self.params.k * s

    def inputs(self, t_ns, s, es, count, ok, esj):
        return self.params.k * s

    def inputs_at(self, t_ns, s, es, count, ok, esj):
        return self.params.k * s


class FiniteTime(Law):
    """``u_i = k Σ_j sig(x_j − x_i)^α``, 0 < α < 1 — Wang & Xiao 2010."""

    name = "finite-time"
    prescribed_time = False

    class Params(LawParams):
        k: PosFloat
        alpha: Annotated[StrictFloat, Field(gt=0, lt=1)]

    uses_rel = True

    def input(self, t_ns, s, rel, received):
        alpha = self.params.alpha
        total = 0.0
        for r in rel:  # Σ_j sig(r)^α in neighbour order, inline (sig(0) adds nothing)
            if r != 0.0:
                total += math.copysign(abs(r) ** alpha, r)
        return self.params.k * total

    def inputs(self, t_ns, s, es, count, ok, esj, *, rel, measured):
        alpha = self.params.alpha
        return self.params.k * _signed_sums(rel, measured, lambda m: powers(m, alpha))

    inputs_at = inputs  # (no time in it)


class FixedTime(Law):
    """``u_i = Σ_j [a·sig(x_j − x_i)^μ + b·sig(x_j − x_i)^ν]``, 0 < μ < 1 < ν."""

    name = "fixed-time"
    prescribed_time = False

    class Params(LawParams):
        a: PosFloat
        b: PosFloat
        mu: Annotated[StrictFloat, Field(gt=0, lt=1)]
        nu: Annotated[StrictFloat, Field(gt=1)]

    uses_rel = True

    def input(self, t_ns, s, rel, received):
        p = self.params
        a, b, mu, nu = p.a, p.b, p.mu, p.nu
        # a·sig(r)^μ + b·sig(r)^ν = copysign(a·|r|^μ + b·|r|^ν, r), exactly: a, b > 0 and a
        # rounding to nearest is symmetric in the sign; summed in neighbour order, a zero
        # relative state adding nothing (the total starts at +0.0, so it is never −0.0)
        copysign, total = math.copysign, 0.0
        for r in rel:
            if r != 0.0:
                m = abs(r)
                total += copysign(a * m**mu + b * m**nu, r)
        return total

    def inputs(self, t_ns, s, es, count, ok, esj, *, rel, measured):
        p = self.params
        return _signed_sums(rel, measured, lambda m: p.a * powers(m, p.mu) + p.b * powers(m, p.nu))

    inputs_at = inputs  # (no time in it)


def _signed_sums(rel: np.ndarray, measured: np.ndarray, size) -> np.ndarray:
    """Each row's ``Σ copysign(size(|r|), r)`` over its measured, nonzero slots (NaN counts:
    ``r != 0.0``), as the sign-power laws' ``input`` adds them: neighbour by neighbour, a
    skipped slot adding 0.0, which leaves every partial sum as it is (none is −0.0)."""
    nz = measured & (rel != 0.0)
    r = rel[nz]
    terms = np.zeros(rel.shape)
    terms[nz] = np.copysign(size(np.abs(r)), r)
    return in_order_totals(terms.T)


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
    order = 2
    sends = True

    class Params(LawParams):
        eta: PosFloat
        eta2: PosFloat
        t1: Instant

    def __init__(self, protocol: ProtocolSection, tf: float):
        super().__init__(protocol, tf)
        self.eta2 = self.params.eta2
        self.t1_ns = to_ns(self.params.t1)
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
        return self._finish(t_ns, s1, s2, v, exp)

    def inputs2(self, t_ns, s, r, v, es, ok, esj, rj):
        if t_ns >= self.tf_ns:
            return np.zeros(len(s)), v.copy()
        s1, s2 = _coupling_sums(es, r, ok, esj, rj)
        return self._finish(t_ns, s1, s2, v, exps)

    def inputs2_at(self, t_ns, s, r, v, es, ok, esj, rj):
        """:meth:`inputs2` with ``t_ns`` an array, each agent at its own instant."""
        s1, s2 = _coupling_sums(es, r, ok, esj, rj)
        H = np.maximum((self.tf_ns - t_ns) / NS_PER_S, self._floor)  # horizon(), element-wise
        g = self.params.eta / H
        e = v - g * s1
        u = g * s2 + (g / H) * s1
        early, late = (int(t_ns.min()), int(t_ns.max())) if len(t_ns) else (self.tf_ns, 0)
        if early < self.t1_ns:  # (some in the tracking phase; all, usually: no mask then)
            H1 = np.maximum((self.t1_ns - t_ns) / NS_PER_S, self._floor1)
            tracked = u - (self.eta2 / H1) * (1.0 - exps(-e))
            u = tracked if late < self.t1_ns else np.where(t_ns < self.t1_ns, tracked, u)
        if late < self.tf_ns:  # (every one before tf: the usual case)
            return u, e
        live = t_ns < self.tf_ns
        return np.where(live, u, 0.0), np.where(live, e, v)

    def _finish(self, t_ns, s1, s2, v, exp_of):
        """The input and tracking error from the sums s1 = Σ (e^{s_i} − e^{s_j}) and
        s2 = Σ (e^{s_i} r_i − e^{s_j} r_j), for t < tf: one agent's (floats, ``exp``) or many
        agents' (arrays, ``exps``), the same operations in the same order."""
        H = self.horizon(t_ns)
        g = self.params.eta / H
        e = v - g * s1
        u = g * s2 + (g / H) * s1
        if t_ns < self.t1_ns:
            H1 = max((self.t1_ns - t_ns) / NS_PER_S, self._floor1)
            u = u - (self.eta2 / H1) * (1.0 - exp_of(-e))
        return u, e


def _coupling_sums(es, r, ok, esj, rj) -> tuple[np.ndarray, np.ndarray]:
    """``S1 = Σ_j (e^{s_i} − e^{s_j})`` and ``S2 = Σ_j (e^{s_i} r_i − e^{s_j} r_j)`` over each
    row's usable neighbours (``ok``), added neighbour by neighbour as ``input2`` adds them. A
    neighbour not heard from adds 0.0, which leaves every partial sum as it is (none is −0.0:
    the first addition to 0.0 gives +0.0 or a non-zero), and its terms are never read."""
    # neighbour by neighbour, the two sums' terms side by side (one addition adds both)
    terms = np.empty((ok.shape[1], 2, len(es)))
    np.subtract(es, esj.T, out=terms[:, 0])
    np.subtract(es * r, (esj * rj).T, out=terms[:, 1])
    if not ok.all():
        terms = np.where(ok.T[:, None, :], terms, 0.0)
    sums = in_order_totals(terms)
    return sums[0], sums[1]


# ------------------------------------------------------------------------------------------
# the registry


def _check_law(name: str, cls: Any) -> None:
    """A law class fit to register under ``name``; PluginError saying what is wrong."""
    if not (isinstance(cls, type) and issubclass(cls, Law)):
        raise PluginError(f"law {name!r}: expected a subclass of fwat_des.Law, got {cls!r}")
    problems = []
    if getattr(cls, "name", None) != name:
        problems.append(f"its name attribute is {getattr(cls, 'name', None)!r}")
    if not (isinstance(cls.Params, type) and issubclass(cls.Params, LawParams)):
        problems.append("Params must be a subclass of fwat_des.LawParams")
    else:
        taken = [k for k in cls.Params.model_fields if k in ("law", "guard")]
        if taken:
            problems.append(f"parameter {taken[0]!r} is a key of [protocol] already")
    if cls.order not in (1, 2):
        problems.append(f"order must be 1 or 2, not {cls.order!r}")
    primary = "input2" if cls.order == 2 else "input"
    if _definer(cls, primary) is None or getattr(cls, primary) is getattr(Law, primary, None):
        problems.append(f"it defines no {primary}()")
    if problems:
        raise PluginError(f"law {name!r} cannot be registered: {'; '.join(problems)}")


#: law name → class: the one list of laws every part of fwat_des reads
LAWS: Registry[type[Law]] = Registry("law", _check_law)

L = TypeVar("L", bound=type[Law])


def register_law(cls: L | None = None, *, replace: bool = False) -> Any:
    """Register a law class under its ``name`` (also a decorator: ``@register_law``).

    Then ``protocol.law = NAME`` runs it on every engine that can (the vector engine only
    with its own ``inputs``), ``check`` and the sweep axes know it, and its ``Params`` are
    its ``[protocol]`` keys. Registering the same class again is a no-op; another class under
    a taken name needs ``replace=True``.
    """

    def add(law: L) -> L:
        LAWS.register(getattr(law, "name", None), law, replace=replace)  # type: ignore[arg-type]
        return law

    return add if cls is None else add(cls)


for _cls in (FwAT, Pal, PrescribedTimeLinear, Linear, FiniteTime, FixedTime, FwATDouble):
    LAWS.ship(_cls.name, _cls)


def vector_laws(order: int = 1) -> tuple[str, ...]:
    """The laws of ``order`` with their own vectorised form (``inputs``, ``inputs2``), which
    the vector engine runs."""
    return tuple(
        name for name, cls in LAWS.items() if cls.has_inputs and getattr(cls, "order", 1) == order
    )


def vector_laws_text(order: int = 1) -> str:
    """``"fwat, pal, pt-linear or linear"``, for messages."""
    names = vector_laws(order)
    if len(names) < 2:
        return names[0] if names else "no law"
    return f"{', '.join(names[:-1])} or {names[-1]}"


def law_class(name: str) -> type[Law]:
    """The class registered as ``name``; ValueError naming the known laws otherwise."""
    cls = LAWS.get(name)
    if cls is None:
        raise ValueError(f"unknown law {name!r}; known: {', '.join(LAWS.names())}")
    return cls


def make_law(protocol: ProtocolSection, tf: float) -> Law:
    return law_class(protocol.law)(protocol, tf)
