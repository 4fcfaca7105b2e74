"""Scenario files: ``load_scenario``, dotted-path overrides, ``ScenarioError``.

A scenario is validated once, here, into a frozen pydantic model (:class:`Scenario`, whose
schema is :mod:`fwat_des.scenario.schema`). Every
problem is reported at once, each as ``(path, message)`` with a dotted path such as
``network.loss.p``. Structural problems (types, ranges, unknown keys) are found by pydantic;
the cross-field checks (tf > t0, lists of length n, graphs that exist, ...) run
afterwards on a structurally valid scenario (:func:`fwat_des.scenario.checks.semantic_errors`).

Paths are the user's keys and list indices only: pydantic's labels for union branches (a
delay model's name, ``function-after[...]``, ...) are removed by walking the schema alongside
each error's location (:func:`_error_path`).
"""

from __future__ import annotations

import tomllib
import types
import warnings
import weakref
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any, Literal, Union, get_args, get_origin

from pydantic import (
    BaseModel,
    Discriminator,
    Tag,
    ValidationError,
)
from pydantic.fields import FieldInfo

from ..model.errors import ScenarioError, ScenarioWarning, path_key
from .messages import message, unknown_key
from .schema import Scenario

__all__ = [
    "Scenario",
    "ScenarioError",
    "ScenarioWarning",
    "apply_overrides",
    "load_scenario",
    "parse_override",
    "path_key",
    "validated",
]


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


def _error_path(loc: tuple[Any, ...]) -> tuple[list[str | int], Any]:
    """The user's path in pydantic's ``loc`` (walking the schema, union-branch labels
    dropped) and the model that holds its last key (None if not a model).

    (Keys are strings here: :func:`_read` reports any other key before validation.)
    """
    parts: list[str | int] = []
    tp: Any = Scenario
    holder: Any = None
    for part in loc:
        if tp is None:
            parts.append(part)
            holder = None
            continue
        tp, labelled = _unwrap(tp)
        if labelled:
            tp = _branch(tp, part)
            continue
        parts.append(part)
        origin = get_origin(tp)
        holder = tp if isinstance(tp, type) and issubclass(tp, BaseModel) else None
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
    return parts, holder


def _structural_errors(exc: ValidationError) -> list[tuple[str, str]]:
    out = []
    for err in exc.errors():
        parts, holder = _error_path(tuple(err["loc"]))
        if err["type"] == "extra_forbidden" and holder is not None and parts:
            known = [k for k in holder.model_fields if k != "model"]
            out.append((".".join(path_key(p) for p in parts), unknown_key(parts[-1], known)))
            continue
        if err["type"] in ("union_tag_invalid", "union_tag_not_found"):
            key = str((err.get("ctx") or {}).get("discriminator", "")).strip("'")
            if key and key.isidentifier():
                parts.append(key)
        out.append((".".join(path_key(p) for p in parts), message(err)))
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
    from .tomlfile import read_toml

    return read_toml(Path(source))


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
    from .plugin_params import load_scenario_plugins, resolve_network, resolve_protocol

    base = Path(source).parent if isinstance(source, str | Path) else None
    # (the schema cannot know a plug-in's keys: its own Params validate them, first)
    law_errors = load_scenario_plugins(raw, base) + resolve_protocol(raw)
    law_errors += resolve_network(raw, base)
    try:
        scenario = Scenario.model_validate(raw)
    except ValidationError as exc:
        raise ScenarioError(law_errors + _structural_errors(exc)) from None
    except (TypeError, ValueError, RecursionError) as exc:  # pragma: no cover - last resort
        raise ScenarioError([("", f"invalid scenario: {exc}")]) from None
    if law_errors:
        raise ScenarioError(law_errors)
    from .checks import semantic_errors
    from .derived import remember

    remember(scenario)  # its topology and initial states, derived once (checks, warnings, run)
    from .diagnostics import semantic_warnings

    errors = semantic_errors(scenario)
    if errors:
        raise ScenarioError(errors)
    if warn:
        from .suspicious import suspicious_inputs

        for text in suspicious_inputs(scenario) + semantic_warnings(scenario):
            warnings.warn(text, ScenarioWarning, stacklevel=2)
    _VALIDATED[id(scenario)] = scenario
    return scenario


#: The scenarios :func:`load_scenario` returned, by identity, while they live. Such a model
#: stays valid: its fields cannot be set nor its sequences changed in place, and a changed
#: copy (``model_copy``) is another object, not in here.
_VALIDATED: weakref.WeakValueDictionary[int, Scenario] = weakref.WeakValueDictionary()


def validated(scenario: Scenario) -> Scenario:
    """``scenario`` if :func:`load_scenario` returned it, else ``scenario`` validated again.

    What runs a scenario calls this first. A model from ``model_copy(update=...)`` or
    ``model_construct`` skipped every check, one from ``Scenario(...)`` or ``model_validate``
    the cross-field ones: it is validated here as :func:`load_scenario` validates a file
    (without the warnings), and the validated copy is returned. The look-up of a loaded
    scenario costs about a microsecond; validating again, about what loading it cost.

    Raises
    ------
    ScenarioError
        With every ``(path, message)`` found.
    """
    if _VALIDATED.get(id(scenario)) is scenario:
        return scenario
    if not isinstance(scenario, Scenario):
        kind = type(scenario).__name__
        raise ScenarioError([("", f"expected a Scenario (from load_scenario), got {kind}")])
    return load_scenario(scenario, warn=False)
