"""Scenario files: the schema, ``load_scenario``, dotted-path overrides, ``ScenarioError``.

A scenario is validated once, here, into a frozen pydantic model (:class:`Scenario`). Every
problem is reported at once, each as ``(path, message)`` with a dotted path such as
``network.loss.p``. Structural problems (types, ranges, unknown keys) are found by pydantic;
the cross-field checks of SPEC §3 (tf > t0, lists of length n, graphs that exist, ...) run
afterwards on a structurally valid scenario.
"""

from __future__ import annotations

import copy
import math
import tomllib
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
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

__all__ = [
    "LAW_PARAMETERS",
    "Scenario",
    "ScenarioError",
    "ScenarioWarning",
    "apply_overrides",
    "load_scenario",
    "parse_override",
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

Float = StrictFloat
PosFloat = Annotated[StrictFloat, Field(gt=0)]
NonNegFloat = Annotated[StrictFloat, Field(ge=0)]
Pair = Annotated[list[StrictFloat], Field(min_length=2, max_length=2)]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class Uniform(_Model):
    uniform: Pair


class Normal(_Model):
    normal: Pair

    @field_validator("normal")
    @classmethod
    def _std_nonneg(cls, v: list[float]) -> list[float]:
        if v[1] < 0:
            raise ValueError("std (second number) must be ≥ 0")
        return v


def _dist_tag(v: Any) -> str | None:
    if isinstance(v, list):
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

#: Like Distribution, but each agent's value is a 2-vector (unicycle positions, offsets).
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


# --------------------------------------------------------------------------------------
# sections


class TimeSection(_Model):
    t0: Float = 0.0
    tf: Float
    end: Float | None = None

    @property
    def end_time(self) -> float:
        return self.tf if self.end is None else self.end


class AgentsSection(_Model):
    n: Annotated[StrictInt, Field(ge=1)]
    dynamics: Literal["single", "double", "unicycle"] = "single"
    x0: Distribution | None = None
    v0: Distribution | None = None
    position0: Distribution2 | None = None
    heading0: list[StrictFloat] | None = None
    hand_length: PosFloat = 0.1
    omega0: list[StrictFloat] | None = None
    offsets: list[StrictFloat] | list[Pair] | None = None


class GuardSection(_Model):
    gain_cap: PosFloat | None = None
    freeze_before: NonNegFloat | None = None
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
    t1: Float | None = None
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


class SamplingSection(_Model):
    period: PosFloat
    offsets: Literal["zero", "random"] | list[NonNegFloat] = "zero"
    jitter: NonNegFloat = 0.0


class SensingSection(_Model):
    mode: Literal["local", "messages"] = "local"
    noise: NonNegFloat = 0.0


Edge = Annotated[list[StrictInt], Field(min_length=2, max_length=2)]


class EdgesGraph(_Model):
    edges: list[Edge]


class _Generated(_Model):
    seed: StrictInt | None = None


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
    p: Annotated[StrictFloat, Field(ge=0, le=1)]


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
        custom_error_message="expected {edges = [[i, j], ...]} or {generator = \"...\"}",
    ),
]


class CycleSchedule(_Model):
    period: PosFloat
    order: Annotated[list[StrictStr], Field(min_length=1)]


class TopologySection(_Model):
    graphs: Annotated[dict[str, GraphSpec], Field(min_length=1)]
    cycle: CycleSchedule | None = None
    schedule: Annotated[list[list[Any]], Field(min_length=1)] | None = None
    empty_intervals: list[Pair] = []

    @field_validator("schedule")
    @classmethod
    def _steps(cls, v: list[list[Any]] | None) -> list[list[Any]] | None:
        if v is None:
            return v
        problems = []
        for k, step in enumerate(v):
            ok = (
                len(step) == 2
                and isinstance(step[0], int | float)
                and not isinstance(step[0], bool)
                and math.isfinite(step[0])
                and isinstance(step[1], str)
            )
            if not ok:
                problems.append(f"step {k} must be [start, \"graph name\"], got {step!r}")
        if problems:
            raise ValueError("; ".join(problems))
        return [[float(s[0]), s[1]] for s in v]


class _Delay(_Model):
    pass


class ConstantDelay(_Delay):
    model: Literal["constant"]
    value: NonNegFloat = 0.0


class UniformDelay(_Delay):
    model: Literal["uniform"]
    low: NonNegFloat
    high: NonNegFloat


class ExponentialDelay(_Delay):
    model: Literal["exponential"]
    mean: PosFloat
    offset: NonNegFloat = 0.0


class LognormalDelay(_Delay):
    model: Literal["lognormal"]
    median: PosFloat
    sigma: NonNegFloat
    offset: NonNegFloat = 0.0


DelaySpec = Annotated[
    ConstantDelay | UniformDelay | ExponentialDelay | LognormalDelay,
    Field(discriminator="model"),
]

Probability = Annotated[StrictFloat, Field(ge=0, le=1)]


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


class NetworkSection(_Model):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=True)
    delay: DelaySpec = ConstantDelay(model="constant", value=0.0)
    loss: LossSpec = NoLoss(model="none")
    on_link_removed: Literal["drop", "deliver"] = "drop"
    max_age: Annotated[StrictFloat, Field(gt=0)] = math.inf
    links: list[LinkOverride] = []

    @field_validator("max_age")
    @classmethod
    def _max_age(cls, v: float) -> float:
        if math.isnan(v):
            raise ValueError("must be a number > 0 or inf")
        return v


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
        """The scenario as a plain dict (defaults filled in), loadable again."""
        return self.model_dump(mode="python", exclude_none=True)


# --------------------------------------------------------------------------------------
# overrides


def parse_override(text: str) -> tuple[str, Any]:
    """Parse ``PATH=VALUE`` (VALUE in TOML syntax; a bare word is a string)."""
    if "=" not in text:
        raise ScenarioError([(text, "expected PATH=VALUE")])
    path, raw = text.split("=", 1)
    path, raw = path.strip(), raw.strip()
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


def apply_overrides(data: dict[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
    """Return a copy of ``data`` with each dotted ``path: value`` set.

    Integer parts index lists (``topology.empty_intervals.0``); missing tables are created.
    """
    out = copy.deepcopy(data)
    errors: list[tuple[str, str]] = []
    for path, value in overrides.items():
        parts = _split_path(path)
        node: Any = out
        for depth, part in enumerate(parts):
            last = depth == len(parts) - 1
            where = ".".join(str(p) for p in parts[: depth + 1])
            if isinstance(node, list):
                if not isinstance(part, int) or not -len(node) <= part < len(node):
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
                node[part] = copy.deepcopy(value)
            else:
                node = node[part]
    if errors:
        raise ScenarioError(errors)
    return out


# --------------------------------------------------------------------------------------
# loading

_MESSAGES = {
    "missing": "required",
    "extra_forbidden": "unknown key",
    "finite_number": "must be a finite number",
    "float_type": "must be a number",
    "int_type": "must be an integer",
    "bool_type": "must be true or false",
    "string_type": "must be a string",
    "list_type": "must be a list",
    "dict_type": "must be a table",
    "model_type": "must be a table",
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
    if kind == "too_short":
        return f"must have at least {ctx['min_length']} item(s)"
    if kind == "too_long":
        return f"must have at most {ctx['max_length']} item(s)"
    if kind == "union_tag_invalid":
        return f"unknown {ctx['discriminator']} {ctx['tag']}; expected one of {ctx['expected_tags']}"
    if kind == "union_tag_not_found":
        return f"missing key {ctx['discriminator']}"
    msg = str(err["msg"])
    return msg.removeprefix("Value error, ")


def _path(raw: Any, loc: tuple[Any, ...], kind: str) -> str:
    """Dotted path of ``loc`` in the raw data, skipping pydantic's union-branch labels."""
    parts: list[str] = []
    node = raw
    for part in loc:
        if isinstance(node, Mapping) and part in node:
            node = node[part]
        elif isinstance(node, list) and isinstance(part, int) and 0 <= part < len(node):
            node = node[part]
        elif isinstance(node, Mapping) and kind in ("missing", "extra_forbidden"):
            node = None  # a key that is absent (missing) or present but unknown
        else:
            continue  # a union tag such as 'constant' or 'function-after[...]'
        parts.append(str(part))
    return ".".join(parts)


def _structural_errors(raw: Mapping[str, Any], exc: ValidationError) -> list[tuple[str, str]]:
    out = []
    for err in exc.errors():
        path = _path(raw, tuple(err["loc"]), err["type"])
        if err["type"] in ("union_tag_invalid", "union_tag_not_found"):
            key = (err.get("ctx") or {}).get("discriminator", "").strip("'")
            if key and "(" not in key and not path.endswith(key):
                path = f"{path}.{key}" if path else key
        out.append((path, _message(err)))
    return out


def _read(source: str | Path | Mapping[str, Any]) -> dict[str, Any]:
    if isinstance(source, Mapping):
        return copy.deepcopy(dict(source))
    path = Path(source)
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ScenarioError([(str(path), "no such file")]) from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError([(str(path), f"not valid TOML: {exc}")]) from None
    except OSError as exc:
        raise ScenarioError([(str(path), f"cannot read: {exc.strerror}")]) from None


def load_scenario(
    source: str | Path | Mapping[str, Any],
    overrides: Mapping[str, Any] | None = None,
    *,
    warn: bool = True,
) -> Scenario:
    """Load and validate a scenario.

    Parameters
    ----------
    source : path or mapping
        A TOML file, or the same structure as a dict.
    overrides : mapping of str to value, optional
        Dotted paths to set before validation, e.g. ``{"network.delay.value": 0.01}``.
    warn : bool
        Emit :class:`ScenarioWarning` for a disconnected graph or η below the paper's bound.

    Raises
    ------
    ScenarioError
        With every ``(path, message)`` found.
    """
    raw = _read(source)
    if overrides:
        raw = apply_overrides(raw, overrides)
    try:
        scenario = Scenario.model_validate(raw)
    except ValidationError as exc:
        raise ScenarioError(_structural_errors(raw, exc)) from None
    from .checks import semantic_errors, semantic_warnings

    errors = semantic_errors(scenario)
    if errors:
        raise ScenarioError(errors)
    if warn:
        for message in semantic_warnings(scenario):
            warnings.warn(message, ScenarioWarning, stacklevel=2)
    return scenario
