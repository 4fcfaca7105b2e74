"""The contract of a control law, per agent: the base class :class:`Law` and what each
engine needs of it.

A law is one small class with one method: given what agent i sensed and received at a sample
instant, return u_i. The engine calls it from :mod:`fwat_des.engine.agent`; the matrix forms that
the engine is checked against live, separately, in :mod:`fwat_des.reference`.

Contract (checked by ``tests/test_laws.py`` for every law of
:data:`fwat_des.model.laws.LAWS`):

``u = law.input(t_ns, s, rel, received)`` where

* ``t_ns`` — the sample instant on the integer clock;
* ``s`` — the relative-state sum ``s_i = Σ_{j∈N_i} (x_j − x_i)`` agent i sensed;
* ``rel`` — the individual relative measurements ``x_j − x_i`` (same order as ``N_i``);
* ``received`` — the ``s_j`` carried by the freshest usable message of each neighbour that has
  one (neighbours never heard from contribute no term).

``law.sends`` says whether the law needs messages (only ``fwat`` here). A law with a prescribed
time returns 0 for ``t ≥ tf`` (decided on the integer clock). Exponentials overflow to ``inf`` (like
numpy); the agent reports a non-finite input as divergence, unless ``input_limit`` saturates it.

A law's parameters are a pydantic model, its ``Params`` (:class:`~fwat_des.model.params.LawParams`):
its fields are the law's keys in ``[protocol]``, validated when the scenario loads; the law reads
them as ``self.params``. :data:`fwat_des.model.laws.LAWS` is the registry every part reads (the
schema, ``check``, the engines, the references, the sweep axes, the messages); the shipped laws
are registered in it exactly as a user's law is.

Imports: model.clock, model.params.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from itertools import repeat
from typing import TYPE_CHECKING, Any, ClassVar, Protocol

import numpy as np

from .clock import NS_PER_S, to_ns
from .params import LawParams, NoParams

if TYPE_CHECKING:
    from ..scenario.schema import ProtocolSection


#: above this e^y is taken as inf (math.exp raises from ≈ 709.7827)
EXP_MAX = 709.78


def exp(y: float) -> float:
    """``math.exp`` that overflows to ``inf`` (as numpy does) instead of raising."""
    return math.exp(y) if y < EXP_MAX else math.inf


def in_order_sum(values: Iterable[float]) -> float:
    """The values added one by one, in order, to 0.0 — as every engine adds a neighbour
    list's terms (``sum()`` of floats is compensated from Python 3.12 on: other numbers)."""
    total = 0.0
    for v in values:
        total += v
    return total


def in_order_totals(terms: np.ndarray) -> np.ndarray:
    """:func:`in_order_sum` element-wise, for the vectorised forms: ``terms[0]``, ``terms[1]``,
    … (neighbour slots first, then any shape: agents, several sums side by side) added one by
    one, in order, to 0.0. A pad or skipped term must be 0.0: x + 0.0 == x for every partial
    sum (none is −0.0: the first addition to 0.0 gives +0.0 or a non-zero)."""
    total = np.zeros(terms.shape[1:])
    for term in terms:
        total += term
    return total


def exps(values: np.ndarray) -> np.ndarray:
    """:func:`exp` of each value: the same numbers as the scalar law computes (``np.exp`` may
    differ from ``math.exp`` in the last bit)."""
    if not len(values) or values.max() < EXP_MAX:  # (the usual case: no mask; NaN fails <)
        return np.fromiter(map(math.exp, values.tolist()), float, len(values))
    big = ~(values < EXP_MAX)  # as exp(): NaN too (the scalar law never sees one)
    out = np.fromiter(map(math.exp, np.where(big, 0.0, values).tolist()), float, len(values))
    out[big] = math.inf
    return out


def powers(values: np.ndarray, p: float) -> np.ndarray:
    """``v ** p`` of each value, as the scalar laws compute it (Python's ``**``: the C
    library's ``pow``; numpy's ``power`` may differ in the last bit), NaN where ``**``
    overflows: it raises OverflowError there, which the agents engine reads as a non-finite
    input (NaN), so the input the value is a term of is NaN either way."""
    flat = values.tolist()
    try:
        return np.fromiter(map(pow, flat, repeat(p)), float, len(flat))
    except OverflowError:
        return np.array([_pow_or_nan(v, p) for v in flat], dtype=float)


def _pow_or_nan(v: float, p: float) -> float:
    try:
        return v**p
    except OverflowError:
        return math.nan


class Law:
    """Base class of a law: its parameters, and the time gain g = c/(tf − t) capped by
    ``gain_cap``.

    A subclass sets ``name`` (its ``protocol.law``), ``Params`` (its keys in ``[protocol]``), and
    defines ``input`` (``order = 1``: single integrators) or ``input2`` (``order = 2``: double
    integrators and unicycle hands). Optional faster forms of the same numbers: ``input_many``
    (many agents at one instant, the scalar engine), ``inputs(t_ns, s, es, count, ok, esj)`` (the
    vector engine: ``s`` the agents' sums, ``es`` = e^s when ``uses_exp``, ``count`` how many
    relative measurements each made, ``ok``/``esj`` (agents × neighbour slots) which neighbours'
    messages are usable and their e^{s_j}; with ``uses_rel`` also the keywords ``rel`` and
    ``measured`` (agents × neighbour slots, in neighbour order: each relative measurement, 0.0
    in a slot without one, and which slots hold one) for a law that reads them one by one),
    ``inputs_at`` (the same with ``t_ns`` an array, one
    instant per agent: the vector engine's windows with unsynchronised clocks, which step a law
    without it instant by instant), for ``order = 2`` ``inputs2`` (the vector engine, one
    coordinate: :class:`SecondOrderVectorLaw`; ``inputs2_at`` its windows' form, whose rows
    are (agent, coordinate) pairs, each worked out on its own as ``input2`` is) and
    ``matrix(t_ns, x, L) -> u`` (the law for all agents in matrix form, what
    :func:`fwat_des.reference.sampled` runs for a law it does not know).
    A form inherited from a class older than the one that defines ``input`` (``input2``)
    does not count: a subclass that changes ``input`` and not ``inputs`` has no vectorised form.
    """

    name: ClassVar[str]
    Params: ClassVar[type[LawParams]] = NoParams
    #: the ``[protocol]`` keys the law declares (its ``Params`` fields)
    parameters: ClassVar[tuple[str, ...]] = ()
    order: ClassVar[int] = 1  # 1: single integrators (input), 2: double/unicycle (input2)
    sends: ClassVar[bool] = False
    uses_exp: ClassVar[bool] = False
    #: whether the first-order vectorised forms (``inputs``, ``inputs_at``) read the relative
    #: measurements one by one, not only their sum: the vector engine then passes ``rel`` and
    #: ``measured``
    uses_rel: ClassVar[bool] = False
    prescribed_time: ClassVar[bool] = True  # u = 0 for t ≥ tf
    #: whether the vectorised form (``inputs``; ``inputs2`` for ``order = 2``) and ``matrix``
    #: are the law's own (set for each subclass)
    has_inputs: ClassVar[bool] = False
    has_matrix: ClassVar[bool] = False
    #: whether the law has its own ``inputs_at`` (``inputs2_at`` for ``order = 2``): agents at
    #: different instants at once
    has_inputs_at: ClassVar[bool] = False

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        cls.parameters = tuple(cls.Params.model_fields)
        primary, vectorised = ("input2", "inputs2") if cls.order == 2 else ("input", "inputs")
        cls.has_inputs = _own_form(cls, vectorised, primary)
        cls.has_matrix = _own_form(cls, "matrix", primary)
        cls.has_inputs_at = _own_form(cls, "inputs2_at" if cls.order == 2 else "inputs_at", primary)
        if not _own_form(cls, "input_many", primary):
            cls.input_many = Law.input_many  # type: ignore[method-assign]

    def __init__(self, protocol: ProtocolSection, tf: float):
        self.p = protocol
        #: the law's parameters, an instance of its ``Params``
        self.params: Any = self.Params.model_validate(
            {k: v for k in self.parameters if (v := protocol.get(k)) is not None}
        )
        self.tf_ns = to_ns(tf)
        cap = protocol.guard.gain_cap
        c = self.gain_constant()
        # (None: a law without a time gain, which never calls gain())
        self._c = math.nan if c is None else c
        self.cap = math.inf if cap is None else cap
        # (tf − t) is replaced by max(tf − t, c / gain_cap), so that g = min(c / (tf − t), cap)
        self._floor = (c / cap) if (cap is not None and c is not None) else 0.0

    def gain_constant(self) -> float | None:
        """The constant c of the time gain g = c / (tf − t): the parameter ``eta`` if the law
        has one (κ for pt-linear); None for a law without a time gain."""
        eta = getattr(self.params, "eta", None)
        return None if eta is None else float(eta)

    def horizon(self, t_ns: int) -> float:
        """``tf − t`` in seconds, floored at c / gain_cap; only called for t < tf."""
        return max((self.tf_ns - t_ns) / NS_PER_S, self._floor)

    def gain(self, t_ns: int) -> float:
        """g(t) = min(c / (tf − t), gain_cap); only called for t < tf."""
        return min(self._c / ((self.tf_ns - t_ns) / NS_PER_S), self.cap)

    def gains(self, t_ns: np.ndarray) -> np.ndarray:
        """:meth:`gain` at each of the instants ``t_ns`` (the same numbers); anything where
        t ≥ tf (the caller masks those, with numpy's warnings off: the vector engine's)."""
        return np.minimum(self._c / ((self.tf_ns - t_ns) / NS_PER_S), self.cap)

    def input(self, t_ns: int, s: float, rel: list[float], received: list[float]) -> float:
        raise NotImplementedError

    def input_many(self, t_ns: int, sums, rels, receiveds) -> list[float]:
        """:meth:`input` for many agents at ``t_ns`` (the scalar engine's cohorts): the same
        numbers, agent by agent; a law may do its per-instant part once."""
        return [self.input(t_ns, s, r, rc) for s, r, rc in zip(sums, rels, receiveds, strict=True)]


def _definer(cls: type, attr: str) -> int | None:
    """The position in ``cls``'s MRO of the class that defines ``attr`` (None: none does)."""
    for k, base in enumerate(cls.__mro__):
        if attr in vars(base):
            return k
    return None


def _own_form(cls: type, form: str, primary: str) -> bool:
    """Whether ``cls``'s ``form`` (``inputs``, ``matrix``, ``input_many``) was written with its
    ``primary`` (``input``): defined by the same class or a newer one, and not the base's."""
    where, base = _definer(cls, form), _definer(cls, primary)
    if where is None or base is None or cls.__mro__[where] is Law:
        return False
    return where <= base


class VectorLaw(Protocol):
    """What the vector engine needs of a law (:mod:`fwat_des.engine.cohorts.vector`): a :class:`Law`
    that
    also has ``inputs`` (:func:`fwat_des.model.engines.vector_runs`)."""

    @property
    def sends(self) -> bool: ...

    @property
    def uses_exp(self) -> bool: ...

    @property
    def uses_rel(self) -> bool: ...

    def inputs(
        self,
        t_ns: int,
        s: np.ndarray,
        es: np.ndarray | None,
        count: np.ndarray,
        ok: np.ndarray,
        esj: np.ndarray,
        **measurements: np.ndarray,
    ) -> np.ndarray: ...


class WindowLaw(VectorLaw, Protocol):
    """What the vector engine's windows need of a law
    (:mod:`fwat_des.engine.cohorts.vector_async`): ``inputs`` with ``t_ns`` an array, each
    agent's own instant."""

    def inputs_at(
        self,
        t_ns: np.ndarray,
        s: np.ndarray,
        es: np.ndarray | None,
        count: np.ndarray,
        ok: np.ndarray,
        esj: np.ndarray,
        **measurements: np.ndarray,
    ) -> np.ndarray: ...


class SecondOrderVectorLaw(Protocol):
    """What the vector engine needs of a law of ``order = 2``
    (:mod:`fwat_des.engine.cohorts.vector2`): ``inputs2``, :meth:`SecondOrderLaw.input2` for
    many agents at one instant and one coordinate — ``s``, ``r``, ``v`` the agents' sums and
    velocities, ``es`` = e^s, ``ok`` (agents × neighbour slots) which neighbours' messages are
    usable, ``esj``/``rj`` their e^{s_j} and r_j — returning the inputs and tracking errors."""

    def inputs2(
        self,
        t_ns: int,
        s: np.ndarray,
        r: np.ndarray,
        v: np.ndarray,
        es: np.ndarray,
        ok: np.ndarray,
        esj: np.ndarray,
        rj: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]: ...


class SecondOrderLaw(Protocol):
    """What the agents engine needs of a law of ``order = 2`` (:class:`FwATDouble`):
    ``input2``, per coordinate, giving the input and the tracking error."""

    def input2(
        self, t_ns: int, s: float, r: float, v: float, received: list[tuple[float, float]]
    ) -> tuple[float, float]: ...
