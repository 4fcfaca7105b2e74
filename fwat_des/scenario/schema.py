"""The scenario schema: the pydantic models a scenario file is validated into.

Field names are the TOML keys. Every model is frozen and forbids unknown keys; numbers are
strict (``seed = true`` and ``n = 4.5`` are errors, not conversions) and finite unless a field
says otherwise (``max_age = inf``). The models hold immutable values only: TOML arrays become
tuples and tables of names (``topology.graphs``, ``provenance``) a :class:`ReadOnlyDict`, so a
validated scenario stays what was validated. Loading, overrides and error reporting live in
:mod:`fwat_des.scenario`; the cross-field checks in :mod:`fwat_des.scenario.checks`.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Mapping
from typing import Annotated, Any, ClassVar, Literal

from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Discriminator,
    Field,
    StrictBool,
    StrictFloat,
    StrictInt,
    StrictStr,
    Tag,
)

from ..model.laws import LAWS
from ..model.links import DELAYS, LOSSES
from .frozen import ReadOnlyDict
from .schema_types import (
    MAX_AGENTS,
    MAX_SECONDS,
    Distribution,
    Distribution2,
    Duration,
    Instant,
    InstantPair,
    NonNegFloat,
    Offset,
    PosDuration,
    PosFloat,
    Probability,
    _Model,
)

# --------------------------------------------------------------------------------------
# sections


class TimeSection(_Model):
    t0: Instant = 0.0
    tf: Instant
    end: Instant | None = None

    @property
    def end_time(self) -> float:
        return self.tf if self.end is None else self.end


class AgentsSection(_Model):
    n: Annotated[StrictInt, Field(ge=1, le=MAX_AGENTS)]
    dynamics: Literal["single", "double", "unicycle"] = "single"
    x0: Distribution | None = None
    v0: Distribution | None = None
    position0: Distribution2 | None = None
    heading0: tuple[StrictFloat, ...] | None = None
    hand_length: PosFloat = 0.1
    omega0: tuple[StrictFloat, ...] | None = None
    offsets: tuple[Offset, ...] | None = None


class GuardSection(_Model):
    gain_cap: PosFloat | None = None
    freeze_before: Duration | None = None
    input_limit: PosFloat | None = None


def _known_law(name: str) -> str:
    if name not in LAWS:
        names = [repr(n) for n in LAWS.names()]
        raise ValueError(f"must be one of {', '.join(names[:-1])} or {names[-1]}")
    return name


#: a law's name: one registered in :data:`fwat_des.model.laws.LAWS`
LawName = Annotated[StrictStr, AfterValidator(_known_law)]


class ProtocolSection(_Model):
    """``law``, ``guard``, and the law's own parameters: the keys its ``Params`` declares
    (validated by :func:`fwat_des.scenario.plugin_params.resolve_protocol` when the scenario
    loads, since the schema cannot know the keys of laws registered after it). They read as
    attributes (``protocol.eta``) or with :meth:`get`."""

    model_config = ConfigDict(extra="allow", frozen=True, allow_inf_nan=False)

    law: LawName
    guard: GuardSection = GuardSection()

    def get(self, name: str, default: Any = None) -> Any:
        """The parameter ``name``, or ``default`` if the scenario does not set it."""
        return (self.__pydantic_extra__ or {}).get(name, default)

    def param(self, name: str) -> float:
        value = self.get(name)
        assert value is not None, name  # load_scenario checked the law's parameters
        return float(value)

    def law_params(self) -> dict[str, Any]:
        """The parameters of this scenario's law (its ``Params`` fields that are set)."""
        return {k: v for k in LAWS[self.law].parameters if (v := self.get(k)) is not None}


def _sampling_offsets_tag(v: Any) -> str | None:
    if isinstance(v, str):
        return "name"
    if isinstance(v, list | tuple):
        return "list"
    return None


class SamplingSection(_Model):
    period: PosDuration
    offsets: Annotated[
        Annotated[Literal["zero", "random"], Tag("name")]
        | Annotated[tuple[Duration, ...], Tag("list")],
        Discriminator(
            _sampling_offsets_tag,
            custom_error_type="offsets",
            custom_error_message="must be 'zero', 'random' or a list of n numbers",
        ),
    ] = "zero"
    jitter: Duration = 0.0


class SensingSection(_Model):
    mode: Literal["local", "messages"] = "local"
    noise: NonNegFloat = 0.0
    #: with mode = "messages": the own state a neighbour's delayed state is compared with —
    #: "current" (x_j(t − τ) − x_i(t); also when not set) or "as_sent", at the message's send
    #: time (x_j(t − τ) − x_i(t − τ): the classical ẋ = −kL x(t − τ)). (None, not "current",
    #: by default: a scenario that does not set it is written, and fingerprinted, as before.)
    self: Literal["current", "as_sent"] | None = None


Edge = Annotated[tuple[StrictInt, ...], Field(min_length=2, max_length=2)]


class EdgesGraph(_Model):
    edges: tuple[Edge, ...]


class _Generated(_Model):
    seed: Annotated[StrictInt, Field(ge=0, le=2**32 - 1)] | None = None


class CycleGen(_Generated):
    generator: Literal["cycle"]


class PathGen(_Generated):
    generator: Literal["path"]


class CompleteGen(_Generated):
    generator: Literal["complete"]


class StarGen(_Generated):
    generator: Literal["star"]


class RandomRegularGen(_Generated):
    generator: Literal["random_regular"]
    d: Annotated[StrictInt, Field(ge=0)]


class ErdosRenyiGen(_Generated):
    generator: Literal["erdos_renyi"]
    p: Probability


class RandomGeometricGen(_Generated):
    generator: Literal["random_geometric"]
    radius: NonNegFloat


GeneratedGraph = Annotated[
    CycleGen
    | PathGen
    | CompleteGen
    | StarGen
    | RandomRegularGen
    | ErdosRenyiGen
    | RandomGeometricGen,
    Field(discriminator="generator"),
]


def _graph_tag(v: Any) -> str | None:
    if isinstance(v, BaseModel):
        v = v.__dict__
    if isinstance(v, Mapping):
        if "edges" in v:
            return "edges"
        if "generator" in v:
            return "generator"
    return None


GraphSpec = Annotated[
    Annotated[EdgesGraph, Tag("edges")] | Annotated[GeneratedGraph, Tag("generator")],
    Discriminator(
        _graph_tag,
        custom_error_type="graph",
        custom_error_message='expected {edges = [[i, j], ...]} or {generator = "..."}',
    ),
]


class CycleSchedule(_Model):
    period: PosDuration
    order: Annotated[tuple[StrictStr, ...], Field(min_length=1)]


def _two_items(v: Any) -> Any:
    if isinstance(v, list | tuple) and len(v) != 2:
        raise ValueError(f'must be [start, "graph name"] (2 items), got {len(v)} item(s)')
    return v


#: One step of a piecewise-constant schedule: ``[start, "graph name"]``.
ScheduleStep = Annotated[tuple[Instant, StrictStr], BeforeValidator(_two_items)]


class TopologySection(_Model):
    graphs: Annotated[dict[str, GraphSpec], Field(min_length=1), AfterValidator(ReadOnlyDict)]
    cycle: CycleSchedule | None = None
    schedule: Annotated[tuple[ScheduleStep, ...], Field(min_length=1)] | None = None
    empty_intervals: tuple[InstantPair, ...] = ()


def _known_model(registry: Any) -> Any:
    def check(name: str) -> str:
        if name not in registry:
            names = ", ".join(repr(n) for n in registry.names())
            raise ValueError(f"unknown model {name!r}; must be one of {names}")
        return name

    return check


class _LinkModelSpec(_Model):
    """``{model = "NAME", ...}``: a registered model and its own parameters, the keys its
    ``Params`` declares (validated by
    :func:`fwat_des.scenario.plugin_params.resolve_network` when the scenario loads, since the
    schema cannot know the keys of models registered after it). They read as attributes
    (``delay.mean``); :meth:`params` is them as the model's ``Params``."""

    model_config = ConfigDict(extra="allow", frozen=True, allow_inf_nan=False)
    _registry: ClassVar[Any]

    model: StrictStr

    def params(self) -> Any:
        """The parameters as an instance of the model's ``Params`` (made once per spec)."""
        try:
            return _PARAMS[self]
        except KeyError:
            pass
        except TypeError:  # (unhashable values: made each time)
            return self._make_params()
        value = _PARAMS[self] = self._make_params()
        return value

    def _make_params(self) -> Any:
        return self._registry[self.model].Params.model_validate(self.__pydantic_extra__ or {})


#: spec → its Params (equal specs have equal parameters; a spec's entry goes with it)
_PARAMS: weakref.WeakKeyDictionary[Any, Any] = weakref.WeakKeyDictionary()


class DelaySpec(_LinkModelSpec):
    _registry = DELAYS
    model: Annotated[StrictStr, AfterValidator(_known_model(DELAYS))]


class LossSpec(_LinkModelSpec):
    _registry = LOSSES
    model: Annotated[StrictStr, AfterValidator(_known_model(LOSSES))]


class LinkOverride(_Model):
    src: Annotated[StrictInt, Field(ge=0)]
    dst: Annotated[StrictInt, Field(ge=0)]
    delay: DelaySpec | None = None
    loss: LossSpec | None = None
    outages: tuple[InstantPair, ...] = ()  # this link's own outages (besides network.outages)


def _check_max_age(v: float) -> float:
    if math.isnan(v):
        raise ValueError("must be a number > 0 or inf, not nan")
    if not v > 0:
        raise ValueError("must be > 0")
    if math.isfinite(v) and v > MAX_SECONDS:
        raise ValueError(f"must be ≤ {MAX_SECONDS:g} or inf")
    return v


class NetworkSection(_Model):
    delay: DelaySpec = DelaySpec.model_validate({"model": "constant", "value": 0.0})
    loss: LossSpec = LossSpec(model="none")
    on_link_removed: Literal["drop", "deliver"] = "drop"
    max_age: Annotated[StrictFloat, Field(allow_inf_nan=True), AfterValidator(_check_max_age)] = (
        math.inf
    )
    links: tuple[LinkOverride, ...] = ()
    # extension: half-open intervals [start, end) in which every message sent is lost (a loss
    # burst with p = 1), on every link; the links' draws go on as usual meanwhile
    outages: tuple[InstantPair, ...] = ()


class LogSection(_Model):
    every: Annotated[StrictInt, Field(ge=1)] = 1
    messages: StrictBool = True
    settle_tol: PosFloat = 1e-3
    blowup: PosFloat = 1e12


class Scenario(_Model):
    """A validated scenario. Field names are the TOML keys."""

    name: StrictStr | None = None
    seed: Annotated[StrictInt, Field(ge=0)] = 0
    #: modules or ``.py`` files imported before the rest is read (they register laws and
    #: models); files relative to the scenario file, stored resolved
    plugins: tuple[StrictStr, ...] | None = None
    time: TimeSection
    agents: AgentsSection
    protocol: ProtocolSection
    sampling: SamplingSection
    sensing: SensingSection = SensingSection()
    topology: TopologySection
    network: NetworkSection = NetworkSection()
    log: LogSection = LogSection()
    provenance: Annotated[dict[str, StrictStr], AfterValidator(ReadOnlyDict)] | None = None

    def to_dict(self) -> dict[str, Any]:
        """The scenario as a plain dict of TOML types (defaults filled in), loadable again.

        It is read from the fields as they are, without serialising, so that it is also the
        input to validate again for a model that skipped validation (``model_construct``).
        """
        return _plain_data(self)

    def __repr__(self) -> str:
        """The essentials, a line per section (the whole: :meth:`to_dict`)."""
        from .summary import text

        return text(self)

    def _repr_html_(self) -> str:
        from .summary import html

        return html(self)


def _plain_data(value: Any) -> Any:
    """Models as dicts of their fields (in field order, those holding None left out; a
    plug-in's keys, a model's extras, right after its first field: ``law``), mappings as
    dicts, sequences as lists."""
    if isinstance(value, BaseModel):
        fields = value.__dict__
        out = {
            k: _plain_data(fields[k]) for k in type(value).model_fields if fields.get(k) is not None
        }
        extra = value.__pydantic_extra__
        if extra:
            items = list(out.items())
            more = [(k, _plain_data(v)) for k, v in extra.items() if v is not None]
            out = dict(items[:1] + more + items[1:])
        return out
    if isinstance(value, Mapping):
        return {k: _plain_data(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain_data(v) for v in value]
    return value
