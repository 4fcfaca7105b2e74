"""The building blocks of the scenario schema (:mod:`.schema`): strict numbers, instants and
durations that fit the integer-nanosecond clock, probabilities, per-agent distributions and
formation offsets, and the base model every section derives from (frozen, unknown keys
forbidden, no inf or nan)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Annotated, Any

from pydantic import (
    BaseModel,
    ConfigDict,
    Discriminator,
    Field,
    StrictFloat,
    Tag,
    field_validator,
)

from ..model.params import (  # noqa: F401  (the scenario's number types are the model's)
    MAX_SECONDS,
    Duration,
    Float,
    Instant,
    NonNegFloat,
    PosDuration,
    PosFloat,
    Probability,
)

#: Largest number of agents accepted: a 6-regular network of 10⁶ agents runs in 5.7 GB
#: (``python benchmarks/bench_scale.py --only S3 --huge``); beyond it, per-agent processes are
#: not what this simulator is for, and the cap keeps absurd values from overflowing. Whether
#: a run fits this machine's memory is checked at load (:mod:`fwat_des.scenario.sizes`).
MAX_AGENTS = 1_000_000

Pair = Annotated[tuple[StrictFloat, ...], Field(min_length=2, max_length=2)]
InstantPair = Annotated[tuple[Instant, ...], Field(min_length=2, max_length=2)]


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
