"""Scenario files: the schema, ``load_scenario``, dotted-path overrides, ``ScenarioError``.

A scenario is validated once, here, into a frozen pydantic model (:class:`Scenario`). Every
problem is reported at once, each as ``(path, message)`` with a dotted path such as
``network.loss.p``. Structural problems (types, ranges, unknown keys) are found by pydantic;
the cross-field checks of SPEC §3 (tf > t0, lists of length n, graphs that exist, ...) run
afterwards on a structurally valid scenario (:func:`fwat_des.checks.semantic_errors`).

Paths are the user's keys and list indices only: pydantic's labels for union branches (a
delay model's name, ``function-after[...]``, ...) are removed by walking the schema alongside
each error's location (:func:`_error_path`).
"""

from __future__ import annotations

import json
import math
import tomllib
import types
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any, Literal, Union, get_args, get_origin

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
    ValidationError,
    field_validator,
)
from pydantic.fields import FieldInfo

__all__ = [
    "LAW_PARAMETERS",
    "MAX_AGENTS",
    "MAX_SECONDS",
    "Scenario",
    "ScenarioError",
    "ScenarioWarning",
    "apply_overrides",
    "load_scenario",
    "parse_override",
    "path_key",
]


class ScenarioError(ValueError):
    """A scenario (or study) that cannot be run.

    Attributes
    ----------
    errors : list of (str, str)
        Every problem found, as ``(dotted path, message)``.
    """

    def __init__(self, errors: list[tuple[str, str]]):
        self.errors = list(errors)
        super().__init__("\n".join(f"{p}: {m}" if p else m for p, m in self.errors))


class ScenarioWarning(UserWarning):
    """A scenario that runs but deserves a second look (disconnected graph, η below bound)."""


# --------------------------------------------------------------------------------------
# building blocks

#: Every time (instant or duration) in seconds must lie within ±MAX_SECONDS, so that it fits
#: the integer-nanosecond clock (int64 holds ±9.2e9 s) with room for sums like t + delay.
MAX_SECONDS = 1e9
#: Largest number of agents accepted (dense spectra and per-agent processes beyond that are
#: not what this simulator is for; it also keeps absurd values from overflowing).
MAX_AGENTS = 10_000

Float = StrictFloat
PosFloat = Annotated[StrictFloat, Field(gt=0)]
NonNegFloat = Annotated[StrictFloat, Field(ge=0)]
Pair = Annotated[list[StrictFloat], Field(min_length=2, max_length=2)]
#: An instant on the simulation clock, in seconds.
Instant = Annotated[StrictFloat, Field(ge=-MAX_SECONDS, le=MAX_SECONDS)]
#: A duration in seconds, ≥ 0 (or > 0 for PosDuration).
Duration = Annotated[StrictFloat, Field(ge=0, le=MAX_SECONDS)]
PosDuration = Annotated[StrictFloat, Field(gt=0, le=MAX_SECONDS)]
InstantPair = Annotated[list[Instant], Field(min_length=2, max_length=2)]
Probability = Annotated[StrictFloat, Field(ge=0, le=1)]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class Uniform(_Model):
    uniform: Pair

    @field_validator("uniform")
    @classmethod
    def _ordered(cls, v: list[float]) -> list[float]:
        if v[0] > v[1]:
            raise ValueError(f"low = {v[0]:g} must be ≤ high = {v[1]:g}")
        return v


class Normal(_Model):
    normal: Pair

    @field_validator("normal")
    @classmethod
    def _std_nonneg(cls, v: list[float]) -> list[float]:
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
    Annotated[list[StrictFloat], Tag("list")]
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
    Annotated[list[Pair], Tag("list")]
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
    heading0: list[StrictFloat] | None = None
    hand_length: PosFloat = 0.1
    omega0: list[StrictFloat] | None = None
    offsets: list[Offset] | None = None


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
        Annotated[Literal["zero", "random"], Tag("name")] | Annotated[list[Duration], Tag("list")],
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


Edge = Annotated[list[StrictInt], Field(min_length=2, max_length=2)]


class EdgesGraph(_Model):
    edges: list[Edge]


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
    order: Annotated[list[StrictStr], Field(min_length=1)]


def _two_items(v: Any) -> Any:
    if isinstance(v, list | tuple) and len(v) != 2:
        raise ValueError(f'must be [start, "graph name"] (2 items), got {len(v)} item(s)')
    return v


#: One step of a piecewise-constant schedule: ``[start, "graph name"]``.
ScheduleStep = Annotated[tuple[Instant, StrictStr], BeforeValidator(_two_items)]


class TopologySection(_Model):
    graphs: Annotated[dict[str, GraphSpec], Field(min_length=1)]
    cycle: CycleSchedule | None = None
    schedule: Annotated[list[ScheduleStep], Field(min_length=1)] | None = None
    empty_intervals: list[InstantPair] = []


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
    links: list[LinkOverride] = []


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
    provenance: dict[str, StrictStr] | None = None

    def to_dict(self) -> dict[str, Any]:
        """The scenario as a plain dict of TOML types (defaults filled in), loadable again."""
        return _plain_lists(self.model_dump(mode="python", exclude_none=True))


def _plain_lists(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _plain_lists(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain_lists(v) for v in value]
    return value


# --------------------------------------------------------------------------------------
# overrides


def parse_override(text: str) -> tuple[str, Any]:
    """Parse ``PATH=VALUE`` (VALUE in TOML syntax; a bare word is a string)."""
    if not isinstance(text, str) or "=" not in text:
        raise ScenarioError([(str(text), "expected PATH=VALUE")])
    path, raw = text.split("=", 1)
    path, raw = path.strip(), raw.strip()
    if not path:
        raise ScenarioError([(text, "expected PATH=VALUE (the path is empty)")])
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return path, value


def _split_path(path: str) -> list[str | int]:
    parts: list[str | int] = []
    for part in path.split("."):
        parts.append(int(part) if part.lstrip("-").isdigit() else part)
    return parts


def _copy_tree(value: Any) -> Any:
    """A copy of the tables and lists of ``value`` (leaves are shared: they are never mutated,
    and need not be copyable)."""
    if isinstance(value, Mapping):
        return {k: _copy_tree(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_copy_tree(v) for v in value]
    return value


def apply_overrides(data: Mapping[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
    """Return a copy of ``data`` with each dotted ``path: value`` set.

    Integer parts index lists (``topology.empty_intervals.0``); missing tables are created.
    Every path that cannot be set is reported in one :class:`ScenarioError`.
    """
    if not isinstance(data, Mapping):
        raise ScenarioError([("", f"a scenario must be a table, got {type(data).__name__}")])
    if not isinstance(overrides, Mapping):
        raise ScenarioError([("", "overrides must be a mapping of dotted paths to values")])
    out = _copy_tree(data)
    errors: list[tuple[str, str]] = []
    for path, value in overrides.items():
        if not isinstance(path, str) or not path:
            errors.append((str(path), "an override path must be a non-empty dotted string"))
            continue
        parts = _split_path(path)
        node: Any = out
        for depth, part in enumerate(parts):
            last = depth == len(parts) - 1
            where = ".".join(str(p) for p in parts[: depth + 1])
            if isinstance(node, list):
                if not isinstance(part, int):
                    errors.append((where, f"'{part}' is not a list index"))
                    break
                if not -len(node) <= part < len(node):
                    errors.append((where, f"no item {part} in a list of {len(node)}"))
                    break
            elif isinstance(node, dict):
                if isinstance(part, int):
                    part = str(part)
                if not last and part not in node:
                    node[part] = {}
            else:
                errors.append((where, "cannot index into a value that is not a table or list"))
                break
            if last:
                node[part] = _copy_tree(value)
            else:
                node = node[part]
    if errors:
        raise ScenarioError(errors)
    return out


# --------------------------------------------------------------------------------------
# error paths and messages

_MESSAGES = {
    "missing": "required",
    "extra_forbidden": "unknown key",
    "finite_number": "must be a finite number",
    "float_type": "must be a number",
    "float_parsing": "must be a number",
    "int_type": "must be an integer",
    "int_from_float": "must be an integer",
    "int_parsing": "must be an integer",
    "bool_type": "must be true or false",
    "bool_parsing": "must be true or false",
    "string_type": "must be a string",
    "list_type": "must be a list",
    "tuple_type": "must be a list",
    "dict_type": "must be a table",
    "model_type": "must be a table",
    "model_attributes_type": "must be a table",
    "invalid_key": "keys must be strings",
}


def _message(err: Mapping[str, Any]) -> str:
    kind = err["type"]
    ctx = err.get("ctx") or {}
    if kind in _MESSAGES:
        return _MESSAGES[kind]
    if kind == "greater_than":
        return f"must be > {ctx['gt']:g}"
    if kind == "greater_than_equal":
        return f"must be ≥ {ctx['ge']:g}"
    if kind == "less_than":
        return f"must be < {ctx['lt']:g}"
    if kind == "less_than_equal":
        return f"must be ≤ {ctx['le']:g}"
    if kind == "literal_error":
        return f"must be one of {ctx['expected']}"
    if kind in ("too_short", "too_long"):
        if kind == "too_short":
            want = f"at least {ctx.get('min_length')}"
        else:
            want = f"at most {ctx.get('max_length')}"
        got = ctx.get("actual_length")
        return f"must have {want} item(s)" + (f", got {got}" if got is not None else "")
    if kind == "union_tag_invalid":
        key = str(ctx.get("discriminator", "")).strip("'")
        tag = repr(ctx.get("tag"))
        tag = tag if len(tag) <= 40 else tag[:36] + "...'"
        return f"unknown {key} {tag}; must be one of {ctx.get('expected_tags')}"
    if kind == "union_tag_not_found":
        return "required"
    msg = str(err.get("msg", kind))
    return msg.removeprefix("Value error, ")


def _unwrap(tp: Any) -> tuple[Any, bool]:
    """Strip ``Annotated`` and ``Optional``; return (type, whether it is a labelled union)."""
    while True:
        origin = get_origin(tp)
        if origin is Annotated:
            base, *meta = get_args(tp)
            if any(
                isinstance(m, Discriminator) or (isinstance(m, FieldInfo) and m.discriminator)
                for m in meta
            ):
                return base, True
            tp = base
        elif origin is Union or origin is types.UnionType:
            args = [a for a in get_args(tp) if a is not type(None)]
            if len(args) == 1:
                tp = args[0]
            else:
                return tp, True  # pydantic labels every branch of a multi-member union
        else:
            return tp, False


def _branch(union: Any, tag: Any) -> Any:
    """The member of ``union`` that pydantic labels ``tag`` (None if unknown)."""
    for member in get_args(union):
        if get_origin(member) is Annotated:
            base, *meta = get_args(member)
            if any(isinstance(m, Tag) and m.tag == tag for m in meta):
                return member
        cls, _ = _unwrap(member)
        if isinstance(cls, type) and issubclass(cls, BaseModel):
            for f in cls.model_fields.values():
                if get_origin(f.annotation) is Literal and tag in get_args(f.annotation):
                    return cls
    return None


def _error_path(loc: tuple[Any, ...]) -> list[str | int]:
    """The user's path in pydantic's ``loc``: walk the schema and drop union-branch labels.

    (Keys are strings here: :func:`_read` reports any other key before validation.)
    """
    parts: list[str | int] = []
    tp: Any = Scenario
    for part in loc:
        if tp is None:
            parts.append(part)
            continue
        tp, labelled = _unwrap(tp)
        if labelled:
            tp = _branch(tp, part)
            continue
        parts.append(part)
        origin = get_origin(tp)
        if isinstance(tp, type) and issubclass(tp, BaseModel):
            field = tp.model_fields.get(part) if isinstance(part, str) else None
            tp = field.annotation if field is not None else None
        elif origin is list:
            tp = get_args(tp)[0]
        elif origin is tuple:
            args = get_args(tp)
            if len(args) == 2 and args[1] is Ellipsis:
                tp = args[0]
            else:
                tp = args[part] if isinstance(part, int) and 0 <= part < len(args) else None
        elif origin is dict:
            tp = get_args(tp)[1]
        else:
            tp = None
    return parts


def path_key(key: str | int) -> str:
    """One part of a dotted path: a key containing '.' or '"' (or an empty key) is quoted,
    so that ``topology.graphs."a.b"`` stays unambiguous."""
    if isinstance(key, str) and (not key or "." in key or '"' in key):
        return json.dumps(key, ensure_ascii=False)
    return str(key)


def _structural_errors(exc: ValidationError) -> list[tuple[str, str]]:
    out = []
    for err in exc.errors():
        parts = _error_path(tuple(err["loc"]))
        if err["type"] in ("union_tag_invalid", "union_tag_not_found"):
            key = str((err.get("ctx") or {}).get("discriminator", "")).strip("'")
            if key and key.isidentifier():
                parts.append(key)
        out.append((".".join(path_key(p) for p in parts), _message(err)))
    return list(dict.fromkeys(out))


# --------------------------------------------------------------------------------------
# loading


def _plain(value: Any, path: str, errors: list[tuple[str, str]]) -> Any:
    """A deep copy of ``value`` as plain dicts, lists and Python scalars (numpy scalars and
    arrays, tuples and other mappings are converted; non-string keys are reported)."""
    if isinstance(value, Mapping):
        out = {}
        for key, item in value.items():
            where = f"{path}.{path_key(key)}" if path else path_key(key)
            if not isinstance(key, str):
                errors.append((where, "keys must be strings"))
                continue
            out[key] = _plain(item, where, errors)
        return out
    if isinstance(value, list | tuple):
        return [_plain(v, f"{path}.{k}" if path else str(k), errors) for k, v in enumerate(value)]
    if type(value).__module__ == "numpy":
        tolist = getattr(value, "tolist", None)
        if tolist is not None:
            return _plain(tolist(), path, errors)
    return value  # a scalar (or something pydantic will reject): never mutated


def _read(source: Any) -> dict[str, Any]:
    if isinstance(source, Scenario):
        return source.to_dict()
    if isinstance(source, Mapping):
        errors: list[tuple[str, str]] = []
        try:
            data = _plain(source, "", errors)
        except RecursionError:
            raise ScenarioError([("", "nested too deeply (or refers to itself)")]) from None
        if errors:
            raise ScenarioError(errors)
        return data
    if not isinstance(source, str | Path):
        raise ScenarioError(
            [("", f"a scenario must be a TOML file or a table, got {type(source).__name__}")]
        )
    path = Path(source)
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ScenarioError([(str(path), "no such file")]) from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError([(str(path), f"not valid TOML: {exc}")]) from None
    except UnicodeDecodeError:
        raise ScenarioError([(str(path), "not valid TOML: not UTF-8 text")]) from None
    except OSError as exc:
        raise ScenarioError([(str(path), f"cannot read: {exc.strerror or exc}")]) from None


def load_scenario(
    source: str | Path | Mapping[str, Any] | Scenario,
    overrides: Mapping[str, Any] | None = None,
    *,
    warn: bool = True,
) -> Scenario:
    """Load and validate a scenario.

    Parameters
    ----------
    source : path, mapping or Scenario
        A TOML file, or the same structure as a dict (or an already loaded scenario, which is
        validated again, e.g. with overrides).
    overrides : mapping of str to value, optional
        Dotted paths to set before validation, e.g. ``{"network.delay.value": 0.01}``.
    warn : bool
        Emit :class:`ScenarioWarning` for a disconnected graph or η below the paper's bound.

    Raises
    ------
    ScenarioError
        With every ``(path, message)`` found: all structural problems (types, ranges, unknown
        keys) together, or, for a structurally valid scenario, all cross-field problems.
    """
    raw = _read(source)
    if overrides:
        raw = apply_overrides(raw, overrides)
        raw = _read(raw)  # override values may be numpy scalars, tuples, ...
    try:
        scenario = Scenario.model_validate(raw)
    except ValidationError as exc:
        raise ScenarioError(_structural_errors(exc)) from None
    except (TypeError, ValueError, RecursionError) as exc:  # pragma: no cover - last resort
        raise ScenarioError([("", f"invalid scenario: {exc}")]) from None
    from .checks import semantic_errors, semantic_warnings

    errors = semantic_errors(scenario)
    if errors:
        raise ScenarioError(errors)
    if warn:
        for message in semantic_warnings(scenario):
            warnings.warn(message, ScenarioWarning, stacklevel=2)
    return scenario
