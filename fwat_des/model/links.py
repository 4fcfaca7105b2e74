"""The shipped delay and loss models of a directed link — "given the link's random stream,
give its next messages' delays or losses", a block at a time — and the registries of models
(:data:`DELAYS`, :data:`LOSSES`) every part reads.

Each model is a class on :class:`~fwat_des.model.link_base.DelayModel` or
:class:`~fwat_des.model.link_base.LossModel` (the contract is written there), built from its
parameters (``network.delay``, ``network.loss``, or a ``[[network.links]]`` override: the
spec's ``params()``) and the link's own keyed stream (:func:`fwat_des.model.streams.stream`
with kind ``"delay"`` or ``"loss"`` and ids ``(src, dst)``). A model that never draws says so
(``uses_rng = False``) and its link creates no stream for it. The values depend only on the
stream, never on the block size: a model's block is its stream's next draws, in order — so the
agents engine's links (:mod:`fwat_des.engine.network`) and the vector engines' banks of many
links at once (:class:`fwat_des.engine.cohorts.banks.LinkBanks`) draw the same numbers. The
shipped models are registered exactly as a user's (:func:`register_delay_model`); ``scipy`` and
``trace`` live in :mod:`.link_scipy` and :mod:`.link_trace`.
"""

from __future__ import annotations

import math
from typing import Any, TypeVar

import numpy as np

from .clock import NS_PER_S, to_ns
from .link_base import DelayModel, LossModel, link_model_problems
from .link_scipy import ScipyDelay
from .link_trace import TraceDelay, TraceLoss
from .params import Duration, NonNegFloat, Params, PosDuration, Probability
from .plugins import PluginError, Registry
from .streams import BufferedDraws, LinkStreams, stream


class ConstantParams(Params):
    value: Duration = 0.0


class UniformParams(Params):
    low: Duration
    high: Duration


class ExponentialParams(Params):
    mean: PosDuration
    offset: Duration = 0.0


class LognormalParams(Params):
    median: PosDuration
    sigma: NonNegFloat
    offset: Duration = 0.0


class BernoulliParams(Params):
    p: Probability


class GilbertElliottParams(Params):
    p_gb: Probability
    p_bg: Probability
    loss_good: Probability = 0.0
    loss_bad: Probability = 1.0


class ConstantDelay(DelayModel):
    name = "constant"
    Params = ConstantParams
    uses_rng = False

    def __init__(self, params, rng, link=None):
        super().__init__(params, rng, link)
        self.value_ns = to_ns(params.value)

    def block_ns(self, size: int) -> np.ndarray:
        return np.full(size, self.value_ns, dtype=np.int64)


class _RandomDelay(DelayModel):
    """A delay ``offset + draw`` (rounded to the ns), draws from the link's own stream.

    A draw is ``scale(raw)``: ``raw`` fills an array from the stream (NumPy's standard
    distribution), ``scale`` maps it to the model's parameters element-wise — Generator's own
    formulas, written out, so that a block of many links' raw draws is scaled at once
    (:class:`fwat_des.model.streams.StreamBank`); the numbers are Generator's.
    """

    def __init__(self, params, rng, link=None):
        super().__init__(params, rng, link)
        self.spec = params
        self.offset_ns = to_ns(getattr(params, "offset", 0.0))

    def block_ns(self, size: int) -> np.ndarray:
        return self.offset_ns + np.rint(self.sample(self.rng, size) * NS_PER_S).astype(np.int64)

    def sample(self, rng, size):
        out = np.empty(size)
        self.raw(rng, out)
        return self.scale(out)

    def raw(self, rng: np.random.Generator, out: np.ndarray) -> None:
        """Fill ``out`` with the stream's next standard draws (each model's own)."""
        raise NotImplementedError

    def scale(self, v):
        return v


class UniformDelay(_RandomDelay):
    name = "uniform"
    Params = UniformParams

    def raw(self, rng, out):
        rng.random(out=out)

    def scale(self, v):  # Generator.uniform: low + (high − low)·U
        low = self.spec.low
        return low + (self.spec.high - low) * v


class ExponentialDelay(_RandomDelay):
    name = "exponential"
    Params = ExponentialParams

    def raw(self, rng, out):
        rng.standard_exponential(out=out)

    def scale(self, v):  # Generator.exponential: mean·E
        return self.spec.mean * v


class LognormalDelay(_RandomDelay):
    name = "lognormal"
    Params = LognormalParams

    def raw(self, rng, out):
        out[:] = rng.lognormal(math.log(self.spec.median), self.spec.sigma, len(out))


class NoLoss(LossModel):
    name = "none"
    uses_rng = False

    def block(self, size: int) -> np.ndarray:
        return np.zeros(size, dtype=bool)


class BernoulliLoss(LossModel):
    name = "bernoulli"
    Params = BernoulliParams

    def __init__(self, params, rng, link=None):
        super().__init__(params, rng, link)
        self.p = params.p

    def block(self, size: int) -> np.ndarray:
        return self.rng.random(size) < self.p  # type: ignore[union-attr]


class GilbertElliottLoss(LossModel):
    """Two-state Markov loss: lose with ``loss_good``/``loss_bad`` in the current state, then
    move good → bad with ``p_gb`` or bad → good with ``p_bg``. The first state is drawn from the
    stationary distribution, P(bad) = p_gb / (p_gb + p_bg)."""

    name = "gilbert_elliott"
    Params = GilbertElliottParams

    def __init__(self, params, rng, link=None):
        super().__init__(params, rng, link)
        spec = self.spec = params
        self.u = BufferedDraws(rng, lambda r, size: r.random(size))
        total = spec.p_gb + spec.p_bg
        p_bad = spec.p_gb / total if total > 0 else 0.0
        self.bad = self.u.next() < p_bad

    def lost(self) -> bool:
        s = self.spec
        lost = self.u.next() < (s.loss_bad if self.bad else s.loss_good)
        flip = self.u.next() < (s.p_bg if self.bad else s.p_gb)
        if flip:
            self.bad = not self.bad
        return lost

    def block(self, size: int) -> np.ndarray:
        return np.fromiter((self.lost() for _ in range(size)), dtype=bool, count=size)


# ------------------------------------------------------------------------------------------
# the registries


def _check_delay(name: str, cls: Any) -> None:
    problems = link_model_problems(name, cls, DelayModel)
    if problems:
        raise PluginError(f"delay model {name!r} cannot be registered: {'; '.join(problems)}")


def _check_loss(name: str, cls: Any) -> None:
    problems = link_model_problems(name, cls, LossModel)
    if problems:
        raise PluginError(f"loss model {name!r} cannot be registered: {'; '.join(problems)}")


#: delay model name → class: the one list of delay models every part of fwat_des reads
DELAYS: Registry[type[DelayModel]] = Registry("delay", _check_delay)
#: loss model name → class
LOSSES: Registry[type[LossModel]] = Registry("loss", _check_loss)

D = TypeVar("D", bound=type[DelayModel])
S = TypeVar("S", bound=type[LossModel])


def register_delay_model(cls: D | None = None, *, replace: bool = False) -> Any:
    """Register a delay model class under its ``name`` (also a decorator).

    Then ``network.delay = {model = "NAME", ...}`` (or a link's ``delay``) runs it on every
    engine, its ``Params`` being the table's other keys. Registering the same class again is
    a no-op; another class under a taken name needs ``replace=True``.
    """

    def add(model: D) -> D:
        DELAYS.register(getattr(model, "name", None), model, replace=replace)  # type: ignore[arg-type]
        return model

    return add if cls is None else add(cls)


def register_loss_model(cls: S | None = None, *, replace: bool = False) -> Any:
    """Register a loss model class under its ``name`` (also a decorator): then
    ``network.loss = {model = "NAME", ...}`` runs it on every engine."""

    def add(model: S) -> S:
        LOSSES.register(getattr(model, "name", None), model, replace=replace)  # type: ignore[arg-type]
        return model

    return add if cls is None else add(cls)


def make_link_model(
    kind: str, spec: Any, seed: int, src: int, dst: int, streams: LinkStreams | None = None
) -> Any:
    """The model of ``spec`` (a scenario's delay or loss table) for link ``src`` → ``dst``,
    drawing from the link's own stream (from ``streams``, the run's links' streams of this
    kind seeded together, if given: the same stream)."""
    cls = (DELAYS if kind == "delay" else LOSSES)[spec.model]
    rng = None
    if cls.uses_rng:
        rng = stream(seed, kind, src, dst) if streams is None else streams.get(src, dst)
    return cls(spec.params(), rng, link=(src, dst))


for _delay in (
    ConstantDelay,
    UniformDelay,
    ExponentialDelay,
    LognormalDelay,
    ScipyDelay,
    TraceDelay,
):
    DELAYS.ship(_delay.name, _delay)
for _loss in (NoLoss, BernoulliLoss, GilbertElliottLoss, TraceLoss):
    LOSSES.ship(_loss.name, _loss)
