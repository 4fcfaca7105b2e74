"""Delay and loss models of a directed link: "given the link's random stream, give its next
messages' delays or losses", a block at a time.

Each model is built from its ``[network]`` spec (``network.delay``, ``network.loss``, or a
``[[network.links]]`` override) and the link's own keyed stream
(:func:`fwat_des.model.streams.stream` with kind ``"delay"`` or ``"loss"`` and ids
``(src, dst)``). A model that never draws says so (``uses_rng = False``) and its link creates
no stream for it. The values depend only on the stream, never on the block size: a model's
block is its stream's next draws, in order — so the agents engine's links
(:mod:`fwat_des.engine.network`) and the vector engines' banks of many links at once
(:class:`fwat_des.engine.cohorts.network_vec.LinkBanks`) draw the same numbers.
"""

from __future__ import annotations

import math

import numpy as np

from .clock import NS_PER_S, to_ns
from .streams import BufferedDraws


class ConstantDelay:
    uses_rng = False

    def __init__(self, spec, rng):
        self.value_ns = to_ns(spec.value)

    def block_ns(self, size: int) -> np.ndarray:
        return np.full(size, self.value_ns, dtype=np.int64)


class _RandomDelay:
    """A delay ``offset + draw`` (rounded to the ns), draws from the link's own stream.

    A draw is ``scale(raw)``: ``raw`` fills an array from the stream (NumPy's standard
    distribution), ``scale`` maps it to the model's parameters element-wise — Generator's own
    formulas, written out, so that a block of many links' raw draws is scaled at once
    (:class:`fwat_des.model.streams.StreamBank`); the numbers are Generator's.
    """

    uses_rng = True

    def __init__(self, spec, rng):
        self.spec = spec
        self.rng = rng
        # (read from the model's fields: a missing attribute is slow on a pydantic model)
        self.offset_ns = to_ns(vars(spec).get("offset", 0.0))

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
    def raw(self, rng, out):
        rng.random(out=out)

    def scale(self, v):  # Generator.uniform: low + (high − low)·U
        low = self.spec.low
        return low + (self.spec.high - low) * v


class ExponentialDelay(_RandomDelay):
    def raw(self, rng, out):
        rng.standard_exponential(out=out)

    def scale(self, v):  # Generator.exponential: mean·E
        return self.spec.mean * v


class LognormalDelay(_RandomDelay):
    def raw(self, rng, out):
        out[:] = rng.lognormal(math.log(self.spec.median), self.spec.sigma, len(out))


DELAYS: dict[str, type[ConstantDelay] | type[_RandomDelay]] = {
    "constant": ConstantDelay,
    "uniform": UniformDelay,
    "exponential": ExponentialDelay,
    "lognormal": LognormalDelay,
}


class NoLoss:
    uses_rng = False

    def __init__(self, spec, rng):
        pass

    def block(self, size: int) -> np.ndarray:
        return np.zeros(size, dtype=bool)


class BernoulliLoss:
    uses_rng = True

    def __init__(self, spec, rng):
        self.p = spec.p
        self.rng = rng

    def block(self, size: int) -> np.ndarray:
        return self.rng.random(size) < self.p


class GilbertElliottLoss:
    """Two-state Markov loss: lose with ``loss_good``/``loss_bad`` in the current state, then
    move good → bad with ``p_gb`` or bad → good with ``p_bg``. The first state is drawn from the
    stationary distribution, P(bad) = p_gb / (p_gb + p_bg)."""

    uses_rng = True

    def __init__(self, spec, rng):
        self.spec = spec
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


LOSSES: dict[str, type[NoLoss] | type[BernoulliLoss] | type[GilbertElliottLoss]] = {
    "none": NoLoss,
    "bernoulli": BernoulliLoss,
    "gilbert_elliott": GilbertElliottLoss,
}
