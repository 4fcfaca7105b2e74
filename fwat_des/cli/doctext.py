"""The words of the generated docs' tables: a JSON Schema node as a type with its
constraints (``number > 0, ≤ 1e+09``), a default as written in TOML (:mod:`.docgen`,
:mod:`.docgen_study`)."""

from __future__ import annotations

import json
import math
from typing import Annotated, Any

from pydantic import BaseModel, TypeAdapter

from ..scenario.json_schema import scrub


def toml_value(v: Any) -> str:
    """A default as it would be written in TOML."""
    if isinstance(v, BaseModel):
        v = v.model_dump(exclude_none=True)
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return f"{v:g}" if ("e" in f"{v:g}" or "." in f"{v:g}") else f"{v:.1f}"
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {toml_value(x)}" for k, x in v.items()) + "}"
    if isinstance(v, list | tuple):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    return str(v)


def default_text(field: Any) -> str:
    """``required``, ``not set`` or the default in TOML."""
    if field.is_required():
        return "required"
    value = field.get_default(call_default_factory=True)
    return "not set" if value is None else f"`{toml_value(value)}`"


_BOUNDS = (
    ("minimum", "≥"),
    ("exclusiveMinimum", ">"),
    ("maximum", "≤"),
    ("exclusiveMaximum", "<"),
)
_NAMES = {
    "DelaySpec": "delay model table",
    "LossSpec": "loss model table",
    "Uniform": "{uniform = [low, high]}",
    "Normal": "{normal = [mean, std]}",
    "GuardSection": "table",
}


def type_text(node: dict[str, Any]) -> str:
    """A JSON Schema node in words: ``number > 0, ≤ 1e+09``, ``list of [number, string]``."""
    if "$ref" in node:
        return _NAMES.get(node["$ref"].rsplit("/", 1)[-1], "table")
    if "const" in node:
        return json.dumps(node["const"])
    if "enum" in node:
        return " | ".join(json.dumps(v, ensure_ascii=False) for v in node["enum"])
    for key in ("anyOf", "oneOf"):
        if key in node:
            alts = [a for a in node[key] if a != {"type": "null"}]
            text = " or ".join(dict.fromkeys(type_text(a) for a in alts))
            return text if len(alts) > 1 or len(node) == 1 else f"{text}{_bounds(node)}"
    kind = node.get("type")
    if kind == "array":
        if "prefixItems" in node:
            inner = ", ".join(type_text(a) for a in node["prefixItems"])
            return f"[{inner}]"
        items = node.get("items")
        size = ""
        if node.get("minItems") is not None and node.get("minItems") == node.get("maxItems"):
            inner = type_text(items) if items else "value"
            return "[" + ", ".join([inner] * node["minItems"]) + "]"
        if node.get("minItems"):
            size = f" (≥ {node['minItems']} items)"
        return f"list{size} of {type_text(items) if items else 'values'}"
    if kind == "object":
        extra = node.get("additionalProperties")
        if isinstance(extra, dict):
            return f"table of NAME → {type_text(extra)}"
        return "table"
    return f"{kind if isinstance(kind, str) else 'value'}{_bounds(node)}"


def _bounds(node: dict[str, Any]) -> str:
    parts = [f"{sign} {node[k]:g}" for k, sign in _BOUNDS if k in node]
    return f" ({', '.join(parts)})" if parts else ""


def field_type(field: Any, config: Any = None) -> str:
    """The words of one field's type and constraints (from its own JSON Schema)."""
    node = scrub(  # as the shipped schema: one form, whichever pydantic wrote it
        TypeAdapter(Annotated[field.annotation, field], config=config).json_schema()
    )
    node.pop("default", None)
    return type_text(node)


def cell(text: str) -> str:
    """Text fit for a Markdown table cell."""
    return text.replace("|", "\\|").replace("\n", " ")
