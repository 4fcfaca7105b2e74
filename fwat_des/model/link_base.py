"""The contract of a delay or loss model of a directed link: the base classes
:class:`DelayModel` and :class:`LossModel`.

A model is one small class: given the link's own random stream, draw its next messages'
delays (seconds) or losses, a block at a time. ``network.delay = {model = "NAME", ...}`` (and
``network.loss``, ``network.links.N.delay``/``loss``) names it; the other keys of the table are
its parameters, the fields of its ``Params`` (a :class:`ModelParams`),
validated when the scenario loads (``network.delay.mean: must be > 0``). The model reads them
as ``self.params``.

Every link makes its own instance, ``cls(params, rng, link=(src, dst))``, with ``rng`` the
link's keyed stream (``stream(seed, "delay" | "loss", src, dst)``, None for a model that says
``uses_rng = False``): a model is reproducible and independent per link. Draws must depend
on the stream only, never on the block size (a block of 7 then one of 5 are the 12 draws of a
block of 12): every engine draws the same numbers, though not in the same blocks.
:func:`fwat_des.testing.check_delay_model` checks this and the rest of the contract.

A subclass defines ``draw(rng, size)``; the shipped models define ``block_ns`` / ``block``
themselves (their exact arithmetic is part of every fingerprint).

Imports: model.clock, model.params.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from .clock import NS_PER_S
from .params import MAX_SECONDS, Params


class ModelParams(Params):
    """The parameters of a delay or loss model (``fwat_des.ModelParams``): its keys in its
    ``network.delay`` / ``network.loss`` table (``model`` is taken)."""


class NoModelParams(ModelParams):
    """A model without parameters."""


class ParamsError(ValueError):
    """Parameters a model refuses when a scenario loads (:meth:`DelayModel.prepare`):
    ``errors`` is a list of ``(key, message)``, each reported as ``network.delay.KEY: ...``."""

    def __init__(self, errors: list[tuple[str, str]]):
        self.errors = list(errors)
        super().__init__("; ".join(f"{k}: {m}" if k else m for k, m in self.errors))


class _LinkModel:
    name: ClassVar[str]
    Params: ClassVar[type[Params]] = NoModelParams
    #: whether the model draws from the link's stream (False: the link makes none for it)
    uses_rng: ClassVar[bool] = True
    kind: ClassVar[str]  # "delay" or "loss"

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        # a draw() newer than the block_ns()/block() it would inherit (a subclass of a shipped
        # model) is the model's: the inherited block would silently ignore it
        base = next((k for k in cls.__mro__[1:] if "kind" in vars(k)), None)
        if base is None or "kind" in vars(cls):
            return
        direct = "block_ns" if cls.kind == "delay" else "block"
        mro = cls.__mro__
        draw = next(k for k, c in enumerate(mro) if "draw" in vars(c))
        block = next(k for k, c in enumerate(mro) if direct in vars(c))
        if mro[draw] is not base and draw < block:
            setattr(cls, direct, vars(base)[direct])

    def __init__(self, params: Any, rng: np.random.Generator | None, link: Any = None):
        #: the model's parameters, an instance of its ``Params``
        self.params = params
        #: the link's own stream (None for ``uses_rng = False``)
        self.rng = rng
        #: the directed link ``(src, dst)`` (None where a model is drawn outside a run)
        self.link = link

    @classmethod
    def prepare(cls, params: Any, base: Path | None) -> Any:
        """Called once when a scenario loads, after ``Params`` validated: return the
        parameters to keep (e.g. a file name made absolute against ``base``, the scenario
        file's folder, or None), or raise :class:`ParamsError` naming the keys at fault."""
        return params

    @classmethod
    def check_links(cls, params: Any, links: list[tuple[int, int]]) -> list[tuple[str, str]]:
        """The problems, as ``(key, message)``, of running on the directed ``links`` (every
        link of the scenario's graphs the model serves), checked when the scenario loads;
        a model that can run on any link keeps this default (not called)."""
        return []

    def _refuse(self, what: str) -> ValueError:
        where = "" if self.link is None else f" on link {self.link[0]} → {self.link[1]}"
        return ValueError(f"{self.kind} model {self.name!r}{where}: {what}")


class DelayModel(_LinkModel):
    """Base class of a delay model.

    A subclass sets ``name`` (its ``model = "NAME"``) and ``Params`` (its keys), and defines
    ``draw(rng, size)``: the link's next ``size`` delays in seconds (a float array, ≥ 0) from
    ``rng``, the link's own stream. Register it with :func:`fwat_des.register_delay_model`.
    """

    kind = "delay"

    def draw(self, rng: np.random.Generator | None, size: int) -> np.ndarray:
        """The link's next ``size`` delays in seconds (each ≥ 0), drawn from ``rng``."""
        raise NotImplementedError

    def block_ns(self, size: int) -> np.ndarray:
        """The next ``size`` delays on the integer clock (ns): :meth:`draw` rounded to the ns.
        A delay beyond ``MAX_SECONDS`` (1e9 s: a message that never arrives within any run)
        is held there, so that ``sent_at + delay`` fits the clock."""
        d = np.asarray(self.draw(self.rng, size), dtype=np.float64)
        if d.shape != (size,):
            raise self._refuse(f"draw(rng, {size}) returned shape {d.shape}, not ({size},)")
        bad = ~(d >= 0)  # (NaN too)
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            raise self._refuse(f"drew the delay {d[k]!r} s (draw {k} of a block): must be ≥ 0")
        return np.rint(np.minimum(d, MAX_SECONDS) * NS_PER_S).astype(np.int64)


class LossModel(_LinkModel):
    """Base class of a loss model.

    A subclass sets ``name`` and ``Params``, and defines ``draw(rng, size)``: whether each of
    the link's next ``size`` messages is lost (a bool array) from ``rng``, the link's own
    stream. Register it with :func:`fwat_des.register_loss_model`.
    """

    kind = "loss"

    def draw(self, rng: np.random.Generator | None, size: int) -> np.ndarray:
        """Whether each of the link's next ``size`` messages is lost, drawn from ``rng``."""
        raise NotImplementedError

    def block(self, size: int) -> np.ndarray:
        """The next ``size`` losses (bool): :meth:`draw`, checked."""
        out = np.asarray(self.draw(self.rng, size))
        if out.shape != (size,):
            raise self._refuse(f"draw(rng, {size}) returned shape {out.shape}, not ({size},)")
        if out.dtype != np.bool_:
            if not np.isin(out, (0, 1)).all():
                raise self._refuse("draw() must return booleans (or 0/1)")
            out = out.astype(bool)
        return out


def checks_links(cls: type[_LinkModel]) -> bool:
    """Whether ``cls`` has its own :meth:`_LinkModel.check_links`."""
    return cls.check_links.__func__ is not _LinkModel.check_links.__func__  # type: ignore[attr-defined]


def _defines(cls: type, attr: str, base: type) -> bool:
    """Whether a class between ``cls`` and ``base`` (excluded) defines ``attr``."""
    for k in cls.__mro__:
        if k is base:
            return False
        if attr in vars(k):
            return True
    return False


def link_model_problems(name: str, cls: Any, base: type[_LinkModel]) -> list[str]:
    """What keeps ``cls`` from registering as a model of ``base``'s kind under ``name``."""
    kind = base.kind
    if not (isinstance(cls, type) and issubclass(cls, base)):
        return [f"expected a subclass of fwat_des.{base.__name__}, got {cls!r}"]
    problems = []
    if getattr(cls, "name", None) != name:
        problems.append(f"its name attribute is {getattr(cls, 'name', None)!r}")
    if not (isinstance(cls.Params, type) and issubclass(cls.Params, Params)):
        problems.append("Params must be a subclass of fwat_des.model.params.Params")
    elif "model" in cls.Params.model_fields:
        problems.append("parameter 'model' is the key that names the model")
    direct = "block_ns" if kind == "delay" else "block"
    if not (_defines(cls, "draw", base) or _defines(cls, direct, base)):
        problems.append("it defines no draw(rng, size)")
    return problems
