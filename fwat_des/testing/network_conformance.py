"""Conformance of a user's delay or loss model, in the style of scikit-learn's
``check_estimator``.

:func:`check_delay_model` and :func:`check_loss_model` run a model class through every
property fwat_des holds its own models to and raise one :class:`AssertionError` naming each
property that fails, with the numbers.

>>> from fwat_des.testing import check_delay_model
>>> check_delay_model(ShiftedPareto, shift=1e-3, b=2.5, scale=1e-3)   # doctest: +SKIP
"""

from __future__ import annotations

import math
import random
from typing import Any

import numpy as np

#: draws per link for the statistical checks
DRAWS = 4000
#: the rank correlation of two independent streams' draws has mean 0 and standard deviation
#: 1/√(DRAWS − 1) whatever the distribution (ranks are uniform); |r| beyond 6 standard
#: deviations happens by chance with probability below 1e-8 (Chebyshev would give 1/36; the
#: statistic is close to normal at this size): a larger |r| means the streams are not
#: independent
INDEPENDENCE_SIGMAS = 6.0
#: the links the per-link checks draw on (the last two share no agent with the first)
LINKS = ((0, 1), (1, 0), (2, 5), (7, 3))
#: the split of a block of 12 (and of 512: across the links' 256-message blocks) checked
SPLITS = ((7, 5), (300, 212))


def _scenario(kind: str, spec: dict[str, Any], *, synchronous: bool) -> dict[str, Any]:
    """16 agents on a ring (a synchronous run picks the vector engine's schedule; random
    offsets its partial cohorts), with ``spec`` as the model of ``kind``."""
    other = (
        {"model": "bernoulli", "p": 0.2}
        if kind == "delay"
        else {"model": "uniform", "low": 0.0, "high": 2e-3}
    )
    return {
        "name": f"check-{kind}-{spec['model']}",
        "seed": 11,
        "time": {"t0": 0.0, "tf": 0.1, "end": 0.12},
        "agents": {"n": 16, "x0": {"uniform": [0.0, 1.0]}},
        "protocol": {"law": "fwat", "eta": 3.0},
        "sampling": {"period": 1e-3, "offsets": "zero" if synchronous else "random"},
        "topology": {"graphs": {"ring": {"generator": "cycle"}}, "schedule": [[0.0, "ring"]]},
        "network": {kind: spec, "loss" if kind == "delay" else "delay": other},
        "log": {"every": 10},
    }


def check_delay_model(cls: Any, **params: Any) -> None:
    """Check a delay model class against the contract every shipped delay model meets.

    The properties, each named in the error if it fails:

    * **registers**: ``fwat_des.register_delay_model`` accepts the class (it is registered
      for the check if it was not, and unregistered after);
    * **parameters**: ``params`` load as the keys of ``network.delay``;
    * **support**: delays are integers of ns, ≥ 0 (and within the model's ``support()`` in
      seconds, if it has one);
    * **reproducible**: two instances on the same link's stream draw the same delays;
    * **block size**: a block of 7 then one of 5 are the 12 draws of a block of 12 (and 300
      then 212 those of 512);
    * **independent**: on different links the draws differ, and their rank correlation is
      within :data:`INDEPENDENCE_SIGMAS` standard deviations of 0;
    * **no global state**: drawing leaves ``numpy.random``'s and ``random``'s states as they
      were;
    * **engines agree**: the agents engine's messages table equals the scalar and vector
      engines' (the vector network of a synchronous run, and its partial cohorts).

    Parameters
    ----------
    cls : type
        A subclass of :class:`fwat_des.DelayModel`.
    **params
        Its parameters (the keys of ``network.delay`` besides ``model``).

    Raises
    ------
    AssertionError
        Listing every property that failed.
    """
    _check_model("delay", cls, params)


def check_loss_model(cls: Any, **params: Any) -> None:
    """Check a loss model class against the contract every shipped loss model meets: the
    properties of :func:`check_delay_model`, for losses (**support**: booleans)."""
    _check_model("loss", cls, params)


def _check_model(kind: str, cls: Any, params: dict[str, Any]) -> None:
    from ..model.links import DELAYS, LOSSES, register_delay_model, register_loss_model
    from .conformance import run_checks

    registry = DELAYS if kind == "delay" else LOSSES
    register = register_delay_model if kind == "delay" else register_loss_model
    run_checks(f"{kind} model", registry, register, cls, lambda: _properties(kind, cls, params))


def _properties(kind: str, cls: Any, params: dict[str, Any]) -> list[str]:
    from ..scenario.load import ScenarioError, load_scenario

    spec = {"model": cls.name, **params}
    try:
        sc = load_scenario(_scenario(kind, spec, synchronous=True), warn=False)
    except ScenarioError as exc:
        return [f"parameters: {exc}"]
    model_params = getattr(sc.network, kind).params()
    failures: list[str] = []
    try:
        failures += _draw_properties(kind, cls, model_params, sc.seed)
    except Exception as exc:  # the model's own code may raise anything
        failures.append(f"draws: {type(exc).__name__}: {exc}")
    failures += _engines_agree(kind, spec)
    return failures


def _draws(kind: str, model: Any, size: int) -> np.ndarray:
    return model.block_ns(size) if kind == "delay" else model.block(size)


def _draw_properties(kind: str, cls: Any, params: Any, seed: int) -> list[str]:
    from ..model.streams import stream

    def make(link: tuple[int, int]) -> Any:
        rng = stream(seed, kind, *link) if cls.uses_rng else None
        return cls(params, rng, link=link)

    failures: list[str] = []
    np_state, py_state = np.random.get_state(), random.getstate()  # noqa: NPY002
    first = make(LINKS[0])
    values = _draws(kind, first, DRAWS)
    after = np.random.get_state()  # noqa: NPY002  (what the check watches)
    if random.getstate() != py_state or not all(
        np.array_equal(a, b) if isinstance(a, np.ndarray) else a == b
        for a, b in zip(np_state, after, strict=True)
    ):
        failures.append("no global state: drawing changed numpy.random's or random's state")
    failures += _support(kind, first, values)
    again = _draws(kind, make(LINKS[0]), DRAWS)
    if not np.array_equal(values, again):
        k = int(np.flatnonzero(values != again)[0])
        failures.append(
            f"reproducible: two instances on link {LINKS[0]}'s stream differ at draw {k}: "
            f"{values[k]!r} vs {again[k]!r}"
        )
    for a, b in SPLITS:
        whole = _draws(kind, make(LINKS[0]), a + b)
        split = make(LINKS[0])
        parts = np.concatenate([_draws(kind, split, a), _draws(kind, split, b)])
        if not np.array_equal(whole, parts):
            k = int(np.flatnonzero(whole != parts)[0])
            failures.append(
                f"block size: blocks of {a} then {b} differ from one of {a + b} at draw {k}: "
                f"{parts[k]!r} vs {whole[k]!r}"
            )
            break
    if cls.uses_rng:
        failures += _independence(
            kind, values, {link: _draws(kind, make(link), DRAWS) for link in LINKS[1:]}
        )
    return failures


def _support(kind: str, model: Any, values: np.ndarray) -> list[str]:
    if values.shape != (DRAWS,):
        return [f"support: a block of {DRAWS} has shape {values.shape}"]
    if kind == "loss":
        return [] if values.dtype == np.bool_ else [f"support: losses of dtype {values.dtype}"]
    if values.dtype != np.int64:
        return [f"support: delays of dtype {values.dtype}, not int64 ns"]
    out = []
    if (values < 0).any():
        out.append(f"support: a negative delay {int(values.min())} ns")
    support = getattr(model, "support", None)
    if callable(support):
        lo, hi = support()
        lo_ns = math.floor(lo * 1e9) if math.isfinite(lo) else -math.inf
        hi_ns = math.ceil(hi * 1e9) if math.isfinite(hi) else math.inf
        if values.min() < lo_ns or values.max() > hi_ns:
            out.append(
                f"support: delays from {values.min()} to {values.max()} ns outside the "
                f"model's support [{lo:g}, {hi:g}] s"
            )
    return out


def _independence(kind: str, values: np.ndarray, others: dict[Any, np.ndarray]) -> list[str]:
    from scipy.stats import rankdata

    if np.all(values == values[0]):
        return []  # a model that draws one value: nothing to correlate
    bound = INDEPENDENCE_SIGMAS / math.sqrt(DRAWS - 1)
    ranks = rankdata(values)
    for link, other in others.items():
        if np.array_equal(values, other):
            return [f"independent: links {LINKS[0]} and {link} draw the same {kind}s"]
        if np.all(other == other[0]):
            continue
        r = float(np.corrcoef(ranks, rankdata(other))[0, 1])
        if not abs(r) <= bound:
            return [
                f"independent: the rank correlation of links {LINKS[0]} and {link} is "
                f"{r:.4f}, beyond ±{bound:.4f} ({INDEPENDENCE_SIGMAS:g} standard deviations "
                f"of independent draws, {DRAWS} each)"
            ]
    return []


def _engines_agree(kind: str, spec: dict[str, Any]) -> list[str]:
    from ..engine.simulation import simulate
    from ..scenario.load import load_scenario
    from .conformance import _first_difference

    failures = []
    for synchronous, engines in ((True, ("scalar", "vector")), (False, ("vector",))):
        sc = load_scenario(_scenario(kind, spec, synchronous=synchronous), warn=False)
        try:
            first = simulate(sc, engine="agents").messages
        except Exception as exc:
            return [f"engines agree: the agents engine raised {type(exc).__name__}: {exc}"]
        for engine in engines:
            what = f"the {engine} engine ({'synchronous' if synchronous else 'random offsets'})"
            try:
                other = simulate(sc, engine=engine).messages
            except Exception as exc:
                failures.append(f"engines agree: {what} raised {type(exc).__name__}: {exc}")
                continue
            if not first.equals(other):
                failures.append(
                    f"engines agree: messages of {what} differ from the agents engine's: "
                    f"{_first_difference(first, other)}"
                )
    return failures
