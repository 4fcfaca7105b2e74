"""The scenario schema (SPEC §3): the pydantic models a scenario file is validated into.

Field names are the TOML keys. Every model is frozen and forbids unknown keys; numbers are
strict (``seed = true`` and ``n = 4.5`` are errors, not conversions) and finite unless a field
says otherwise (``max_age = inf``). The models hold immutable values only: TOML arrays become
tuples and tables of names (``topology.graphs``, ``provenance``) a :class:`ReadOnlyDict`, so a
validated scenario stays what was validated. Loading, overrides and error reporting live in
:mod:`fwat_des.scenario`; the cross-field checks in :mod:`fwat_des.checks`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Annotated, Any, Literal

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
    field_validator,
)

from .frozen import ReadOnlyDict

# --------------------------------------------------------------------------------------
# building blocks

#: Every time (instant or duration) in seconds must lie within ±MAX_SECONDS, so that it fits
#: the integer-nanosecond clock (int64 holds ±9.2e9 s) with room for sums like t + delay.
MAX_SECONDS = 1e9
#: Largest number of agents accepted (dense spectra and per-agent processes beyond that are
#: not what this simulator is for; it also keeps absurd values from overflowing).
MAX_AGENTS = 100_000

Float = StrictFloat
PosFloat = Annotated[StrictFloat, Field(gt=0)]
NonNegFloat = Annotated[StrictFloat, Field(ge=0)]
Pair = Annotated[tuple[StrictFloat, ...], Field(min_length=2, max_length=2)]
#: An instant on the simulation clock, in seconds.
Instant = Annotated[StrictFloat, Field(ge=-MAX_SECONDS, le=MAX_SECONDS)]
#: A duration in seconds, ≥ 0 (or > 0 for PosDuration).
Duration = Annotated[StrictFloat, Field(ge=0, le=MAX_SECONDS)]
PosDuration = Annotated[StrictFloat, Field(gt=0, le=MAX_SECONDS)]
InstantPair = Annotated[tuple[Instant, ...], Field(min_length=2, max_length=2)]
Probability = Annotated[StrictFloat, Field(ge=0, le=1)]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class Uniform(_Model):
    uniform: Pair

    @field_validator("uniform")
    @classmethod
    def _ordered(cls, v: tuple[float, ...]) -> tuple[float, ...]:
        if v[0] > v[1]:
            raise ValueError(f"low = {v[0]:g} must be ≤ high = {v[1]:g}")
        return v


class Normal(_Model):
    normal: Pair

    @field_validator("normal")
    @classmethod
    def _std_nonneg(cls, v: tuple[float, ...]) -> tuple[float, ...]:
        if v[1] < 0:
            raise ValueError("std (second number) must be ≥ 0")
        return v


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _dist_tag(v: Any) -> str | None:
    if isinstance(v, list | tuple):
        return "list"
    if isinstance(v, BaseModel):
        v = v.__dict__
    if isinstance(v, Mapping):
        for key in ("uniform", "normal"):
            if key in v:
                return key
    return None


#: A per-agent initial value: a list (one number per agent) or a distribution.
Distribution = Annotated[
    Annotated[tuple[StrictFloat, ...], Tag("list")]
    | Annotated[Uniform, Tag("uniform")]
    | Annotated[Normal, Tag("normal")],
    Discriminator(
        _dist_tag,
        custom_error_type="distribution",
        custom_error_message="expected a list of numbers, {uniform = [low, high]} "
        "or {normal = [mean, std]}",
    ),
]

#: Like Distribution, but each agent's value is a 2-vector (unicycle positions).
Distribution2 = Annotated[
    Annotated[tuple[Pair, ...], Tag("list")]
    | Annotated[Uniform, Tag("uniform")]
    | Annotated[Normal, Tag("normal")],
    Discriminator(
        _dist_tag,
        custom_error_type="distribution",
        custom_error_message="expected a list of [x, y] pairs, {uniform = [low, high]} "
        "or {normal = [mean, std]}",
    ),
]


def _offset_tag(v: Any) -> str | None:
    if isinstance(v, list | tuple):
        return "pair"
    return "number" if _is_number(v) else None


#: A formation target of one agent: a number (double) or an [x, y] pair (unicycle).
Offset = Annotated[
    Annotated[StrictFloat, Tag("number")] | Annotated[Pair, Tag("pair")],
    Discriminator(
        _offset_tag,
        custom_error_type="offset",
        custom_error_message="must be a number or an [x, y] pair",
    ),
]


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


LawName = Literal["fwat", "pal", "pt-linear", "linear", "finite-time", "fixed-time", "fwat-double"]

#: Parameters each law needs (all required; other known parameters are ignored).
LAW_PARAMETERS: dict[str, tuple[str, ...]] = {
    "fwat": ("eta",),
    "pal": ("eta",),
    "pt-linear": ("kappa",),
    "linear": ("k",),
    "finite-time": ("k", "alpha"),
    "fixed-time": ("a", "b", "mu", "nu"),
    "fwat-double": ("eta", "eta2", "t1"),
}


class ProtocolSection(_Model):
    law: LawName
    eta: PosFloat | None = None
    eta2: PosFloat | None = None
    t1: Instant | None = None
    kappa: PosFloat | None = None
    k: PosFloat | None = None
    alpha: Annotated[StrictFloat, Field(gt=0, lt=1)] | None = None
    a: PosFloat | None = None
    b: PosFloat | None = None
    mu: Annotated[StrictFloat, Field(gt=0, lt=1)] | None = None
    nu: Annotated[StrictFloat, Field(gt=1)] | None = None
    guard: GuardSection = GuardSection()

    def param(self, name: str) -> float:
        value = getattr(self, name)
        assert value is not None, name  # load_scenario checked the law's parameters
        return float(value)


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


class ConstantDelay(_Model):
    model: Literal["constant"]
    value: Duration = 0.0


class UniformDelay(_Model):
    model: Literal["uniform"]
    low: Duration
    high: Duration


class ExponentialDelay(_Model):
    model: Literal["exponential"]
    mean: PosDuration
    offset: Duration = 0.0


class LognormalDelay(_Model):
    model: Literal["lognormal"]
    median: PosDuration
    sigma: NonNegFloat
    offset: Duration = 0.0


DelaySpec = Annotated[
    ConstantDelay | UniformDelay | ExponentialDelay | LognormalDelay,
    Field(discriminator="model"),
]


class NoLoss(_Model):
    model: Literal["none"]


class BernoulliLoss(_Model):
    model: Literal["bernoulli"]
    p: Probability


class GilbertElliottLoss(_Model):
    model: Literal["gilbert_elliott"]
    p_gb: Probability
    p_bg: Probability
    loss_good: Probability = 0.0
    loss_bad: Probability = 1.0


LossSpec = Annotated[NoLoss | BernoulliLoss | GilbertElliottLoss, Field(discriminator="model")]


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
    delay: DelaySpec = ConstantDelay(model="constant", value=0.0)
    loss: LossSpec = NoLoss(model="none")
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
    """A validated scenario (SPEC §3). Field names are the TOML keys."""

    name: StrictStr | None = None
    seed: Annotated[StrictInt, Field(ge=0)] = 0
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


def _plain_data(value: Any) -> Any:
    """Models as dicts of their fields (in field order, those holding None left out),
    mappings as dicts, sequences as lists."""
    if isinstance(value, BaseModel):
        fields = value.__dict__
        return {
            k: _plain_data(fields[k]) for k in type(value).model_fields if fields.get(k) is not None
        }
    if isinstance(value, Mapping):
        return {k: _plain_data(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain_data(v) for v in value]
    return value
