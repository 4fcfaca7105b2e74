"""The JSON Schema of a scenario file (``fwat-des schema``, docs/scenario.schema.json), made
from the pydantic models of :mod:`.schema`, the meanings of :mod:`.keydocs` and the registered
laws and delay and loss models' ``Params``.

Pydantic writes the structure; this module adds each key's meaning (``description``), writes
``[protocol]`` and the delay and loss tables from the registries (a shipped law's or model's
keys are checked; a plug-in's name and keys are allowed, as the loader allows them once the
plug-in is imported) and drops what JSON cannot hold (``max_age = inf`` as a default).
:func:`key_fields` lists the dotted path of every key of the models, which the docs and the
test that every key is documented read.

Imports: model (the registries), scenario.schema, scenario.keydocs.
"""

from __future__ import annotations

import math
import types
import typing
from typing import Any

from pydantic import BaseModel

from ..model.laws import LAWS
from ..model.links import DELAYS, LOSSES
from .keydocs import KEY_DOCS, MODEL_DOCS, PARAM_DOCS
from .schema import GuardSection, ProtocolSection, Scenario, _LinkModelSpec

#: the JSON Schema dialect written
DIALECT = "https://json-schema.org/draft/2020-12/schema"


def _models_in(annotation: Any) -> list[type[BaseModel]] | None:
    """The models a field holds (through Optional, tuple[..., ...], dict[str, ...], unions and
    Annotated), or None if it holds a plain value anywhere (a list of numbers, a string)."""
    origin = typing.get_origin(annotation)
    if origin is typing.Annotated:
        return _models_in(typing.get_args(annotation)[0])
    if origin in (typing.Union, types.UnionType):
        found: list[type[BaseModel]] = []
        for arg in typing.get_args(annotation):
            if arg is type(None):
                continue
            inner = _models_in(arg)
            if inner is None:
                return None
            found += inner
        return found
    if origin is tuple:  # tuple[X, ...]
        return _models_in(typing.get_args(annotation)[0])
    if origin is dict:
        return _models_in(typing.get_args(annotation)[-1])
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    return None


def _named(annotation: Any) -> bool:
    """Whether the field is a table of named entries (``dict[str, ...]``)."""
    if typing.get_origin(annotation) is typing.Annotated:
        return _named(typing.get_args(annotation)[0])
    if typing.get_origin(annotation) in (typing.Union, types.UnionType):
        return any(_named(a) for a in typing.get_args(annotation))
    return typing.get_origin(annotation) is dict


def key_fields(model: type[BaseModel] = Scenario, prefix: str = "") -> list[tuple[str, Any]]:
    """The dotted path and pydantic field of every key of ``model``, in field order: a
    sub-table's keys (not the table itself), ``NAME`` for an entry of a table of names,
    nothing for an entry of an array of tables. A delay or loss table is one key (its keys
    are its model's). A key several alternatives share (a graph's ``seed``) is listed once."""
    out: list[tuple[str, Any]] = []
    seen: set[str] = set()
    for name, field in model.model_fields.items():
        path = f"{prefix}{name}"
        models = _models_in(field.annotation)
        if not models or any(issubclass(m, _LinkModelSpec) for m in models):
            found = [(path, field)]
        else:
            sub = f"{path}.NAME." if _named(field.annotation) else f"{path}."
            found = [item for m in models for item in key_fields(m, sub)]
        for item in found:
            if item[0] not in seen:
                seen.add(item[0])
                out.append(item)
    return out


def key_paths() -> list[str]:
    """The dotted path of every key of a scenario file (:func:`key_fields`)."""
    return [path for path, _ in key_fields()]


def scrub(node: Any) -> Any:
    """The schema without pydantic's titles, without null (TOML has none: a key not set is
    left out), without defaults JSON cannot hold, and a lone ``allOf`` unwrapped."""
    if isinstance(node, dict):
        if "allOf" in node and len(node["allOf"]) == 1:  # pydantic < 2.9: a $ref with siblings
            node = {**{k: v for k, v in node.items() if k != "allOf"}, **node["allOf"][0]}
        out: dict[str, Any] = {}
        for k, v in node.items():
            if k == "title" and isinstance(v, str):
                continue
            if k == "default" and (v is None or not _json_safe(v)):
                continue
            if k == "anyOf" and {"type": "null"} in v:
                rest = [scrub(x) for x in v if x != {"type": "null"}]
                out.update(rest[0] if len(rest) == 1 else {"anyOf": rest})
                continue
            out[k] = scrub(v)
        return out
    if isinstance(node, list):
        return [scrub(v) for v in node]
    return node


def _json_safe(v: Any) -> bool:
    if isinstance(v, float):
        return math.isfinite(v)
    if isinstance(v, dict):
        return all(_json_safe(x) for x in v.values())
    if isinstance(v, list | tuple):
        return all(_json_safe(x) for x in v)
    return True


def _params_schema(params: type[BaseModel], kind: str, name: str) -> dict[str, Any]:
    """A ``Params`` class as an object schema, its keys described."""
    schema = scrub(params.model_json_schema())
    for key, prop in schema.get("properties", {}).items():
        meaning = PARAM_DOCS.get((kind, name, key))
        if meaning:
            prop["description"] = meaning
    schema.pop("description", None)
    return schema


def _model_table(kind: str, registry: Any) -> dict[str, Any]:
    """``{model = NAME, ...}``: one alternative per shipped model (its keys checked), and any
    other name with any keys (a plug-in's)."""
    names = list(registry.shipped_names())
    alternatives = []
    for name in names:
        params = _params_schema(registry[name].Params, kind, name)
        params.setdefault("properties", {})
        params["properties"] = {"model": {"const": name}, **params["properties"]}
        params["required"] = ["model", *params.get("required", [])]
        params["type"] = "object"
        params["description"] = MODEL_DOCS.get((kind, name), "")
        alternatives.append(params)
    alternatives.append(
        {
            "type": "object",
            "description": f"a {kind} model a plug-in registers",
            "properties": {"model": {"type": "string", "not": {"enum": names}}},
            "required": ["model"],
        }
    )
    return {"oneOf": alternatives}


def _protocol_schema(defs: dict[str, Any]) -> dict[str, Any]:
    """``[protocol]``: law, guard and every shipped law's parameters (the first law that
    declares a key gives its constraint, as the loader does); the chosen law's required
    parameters are required; other keys are allowed (a plug-in law's)."""
    properties: dict[str, Any] = {
        "law": {"anyOf": [{"enum": list(LAWS.shipped_names())}, {"type": "string"}]},
        "guard": {"$ref": f"#/$defs/{GuardSection.__name__}"},
    }
    conditions = []
    for name in LAWS.shipped_names():
        params = _params_schema(LAWS[name].Params, "law", name)
        for key, prop in params.get("properties", {}).items():
            properties.setdefault(key, prop)
        if params.get("required"):
            conditions.append(
                {
                    "if": {"properties": {"law": {"const": name}}, "required": ["law"]},
                    "then": {"required": params["required"]},
                }
            )
    schema: dict[str, Any] = {
        "type": "object",
        "properties": properties,
        "required": ["law"],
        "additionalProperties": True,
    }
    if conditions:
        schema["allOf"] = conditions
    return schema


def _describe(node: dict[str, Any], path: str, defs: dict[str, Any]) -> None:
    """Put each key's meaning into its property schema, recursively through the sections."""
    target = node
    if "$ref" in target:
        target = defs[target["$ref"].rsplit("/", 1)[-1]]
    for key, prop in target.get("properties", {}).items():
        full = f"{path}{key}"
        if full in KEY_DOCS:
            meaning, example = KEY_DOCS[full]
            prop["description"] = f"{meaning} Example: {example}"
        for sub in _sub_schemas(prop, defs):
            _describe(sub, f"{full}.", defs)
        extra = prop.get("additionalProperties")
        if isinstance(extra, dict):
            for sub in _sub_schemas(extra, defs):
                _describe(sub, f"{full}.NAME.", defs)
        items = prop.get("items")
        if isinstance(items, dict):
            for sub in _sub_schemas(items, defs):
                _describe(sub, f"{full}.", defs)


def _sub_schemas(prop: dict[str, Any], defs: dict[str, Any]) -> list[dict[str, Any]]:
    """The object schemas a property may be (through $ref, anyOf and oneOf)."""
    if "$ref" in prop:
        return [defs[prop["$ref"].rsplit("/", 1)[-1]]]
    found = []
    for key in ("anyOf", "oneOf"):
        for alt in prop.get(key, []):
            found += _sub_schemas(alt, defs)
    return [f for f in found if "properties" in f]


def scenario_json_schema() -> dict[str, Any]:
    """The JSON Schema of a scenario file (draft 2020-12), for editors and validators."""
    schema = scrub(Scenario.model_json_schema())
    defs = schema["$defs"]
    defs[ProtocolSection.__name__] = _protocol_schema(defs)
    defs["DelaySpec"] = _model_table("delay", DELAYS)
    defs["LossSpec"] = _model_table("loss", LOSSES)
    for section in defs.values():  # a section's own default: its keys say theirs
        for prop in section.get("properties", {}).values():
            if "$ref" in prop:
                prop.pop("default", None)
    for prop in schema["properties"].values():
        prop.pop("default", None) if "$ref" in prop else None
    _describe(schema, "", defs)
    schema.pop("description", None)
    return {
        "$schema": DIALECT,
        "title": "fwat_des scenario file",
        "description": "A scenario of fwat_des (TOML). Keys and meanings: docs/scenario.md.",
        **schema,
    }


_BOUND_KEYS = ("minimum", "maximum", "exclusiveMinimum", "exclusiveMaximum")


def canonical(node: Any) -> Any:
    """A JSON Schema in one form, whichever pydantic version wrote it: integral bounds as
    integers (``0``, not ``0.0``), no ``additionalProperties: true`` (the default), and
    ``type: string`` beside an ``enum`` or ``const`` of strings (pydantic 2.6 writes none of
    these as pydantic 2.14 does). Printed with sorted keys, the text is then the same."""
    if isinstance(node, list):
        return [canonical(v) for v in node]
    if not isinstance(node, dict):
        return node
    out = {k: canonical(v) for k, v in node.items()}
    for key in _BOUND_KEYS:
        value = out.get(key)
        if isinstance(value, float) and value.is_integer():
            out[key] = int(value)
    if out.get("additionalProperties") is True:
        del out["additionalProperties"]
    values = out.get("enum", [out["const"]] if "const" in out else None)
    if values and all(isinstance(v, str) for v in values):
        out.setdefault("type", "string")
    return out
