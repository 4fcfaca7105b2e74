"""``model = "scipy"``: a delay drawn from any continuous distribution of ``scipy.stats``.

``network.delay = {model = "scipy", dist = "gamma", a = 2.0, scale = 1e-3}``: ``dist`` names
the distribution, ``loc`` and ``scale`` (seconds) shift and stretch it as in scipy, and the
other keys are its shape parameters (``dist.shapes``: ``a`` for gamma, ``b`` for pareto, ...).
They are checked when the scenario loads: an unknown distribution (with the nearest names), a
missing or unknown shape parameter, parameters scipy's own argument check refuses, and a
support that reaches below 0 (a delay cannot be negative) are errors naming the key. The
delays are ``dist.rvs(..., random_state=rng)`` on the link's own stream.

Imports: model.link_base, model.params (scipy when a scenario uses the model).
"""

from __future__ import annotations

import difflib
import math
from functools import cache
from typing import Any

import numpy as np
from pydantic import ConfigDict, StrictStr

from .link_base import DelayModel, ParamsError
from .params import Float, Params, PosFloat


class ScipyParams(Params):
    """``dist``, ``loc``, ``scale`` and the distribution's shape parameters (the extra keys)."""

    model_config = ConfigDict(extra="allow", frozen=True, allow_inf_nan=False)

    dist: StrictStr
    loc: Float = 0.0
    scale: PosFloat = 1.0

    def shapes(self) -> dict[str, float]:
        """The shape parameters, by name."""
        return dict(self.__pydantic_extra__ or {})


@cache
def continuous_names() -> tuple[str, ...]:
    """The names of ``scipy.stats``' continuous distributions."""
    from scipy import stats

    return tuple(
        sorted(n for n in dir(stats) if isinstance(getattr(stats, n, None), stats.rv_continuous))
    )


def _distribution(name: str) -> Any:
    """``scipy.stats.NAME`` if it is a continuous distribution; ParamsError otherwise."""
    from scipy import stats

    dist = getattr(stats, name, None) if name.isidentifier() else None
    if isinstance(dist, stats.rv_continuous):
        return dist
    close = difflib.get_close_matches(name, continuous_names(), n=3)
    hint = f"; did you mean {' or '.join(repr(c) for c in close)}?" if close else ""
    raise ParamsError([("dist", f"{name!r} is not a continuous distribution of scipy.stats{hint}")])


def _shape_names(dist: Any) -> list[str]:
    return [s.strip() for s in (dist.shapes or "").split(",") if s.strip()]


class ScipyDelay(DelayModel):
    """A delay drawn from a ``scipy.stats`` continuous distribution (module docstring)."""

    name = "scipy"
    Params = ScipyParams

    @classmethod
    def prepare(cls, params: Any, base: Any) -> Any:
        dist = _distribution(params.dist)
        names = _shape_names(dist)
        given = params.shapes()
        takes = ", ".join([*names, "loc", "scale"])
        errors = [
            (key, f"unknown key; dist {params.dist!r} takes {takes}")
            for key in given
            if key not in names
        ]
        shapes = []
        for key in names:
            value = given.get(key)
            if value is None:
                errors.append((key, f"required by dist {params.dist!r}"))
            elif isinstance(value, bool) or not isinstance(value, int | float):
                errors.append((key, "must be a number"))
            elif not math.isfinite(value):
                errors.append((key, "must be a finite number"))
            else:
                shapes.append(float(value))
        if errors:
            raise ParamsError(errors)
        if not bool(np.all(dist._argcheck(*shapes))):
            values = ", ".join(f"{k} = {v:g}" for k, v in zip(names, shapes, strict=True))
            raise ParamsError([(names[0], f"scipy.stats.{params.dist} refuses {values}")])
        low = float(dist.support(*shapes, loc=params.loc, scale=params.scale)[0])
        if not low >= 0:
            raise ParamsError(
                [("loc", f"the delays would start at {low:g} s: a delay must be ≥ 0 (raise loc)")]
            )
        return ScipyParams.model_validate(
            {"dist": params.dist, "loc": params.loc, "scale": params.scale}
            | dict(zip(names, shapes, strict=True))
        )

    def __init__(self, params: Any, rng: Any, link: Any = None):
        super().__init__(params, rng, link)
        shapes = [float(params.shapes()[k]) for k in _shape_names(_distribution(params.dist))]
        self.frozen = _distribution(params.dist)(*shapes, loc=params.loc, scale=params.scale)

    def draw(self, rng: Any, size: int) -> np.ndarray:
        return np.asarray(self.frozen.rvs(size=size, random_state=rng), dtype=np.float64)

    def support(self) -> tuple[float, float]:
        """The delays' range in seconds (``dist.support``)."""
        lo, hi = self.frozen.support()
        return float(lo), float(hi)
