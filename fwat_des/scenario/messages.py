"""The words of an error message for one of pydantic's errors: ``must be > 0``,
``unknown key``, ``required`` — the same for the schema's own sections and a plug-in's
parameters."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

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


def unknown_key(key: Any, known: Any) -> str:
    """``unknown key``, with the closest of the ``known`` keys if one is close (difflib)."""
    import difflib

    close = difflib.get_close_matches(str(key), [str(k) for k in known], n=1, cutoff=0.6)
    return f"unknown key; did you mean {close[0]!r}?" if close else "unknown key"


def _bound(value: Any) -> str:
    """A bound as a user wrote it: an integer in full (``1000000``, not ``1e+06``)."""
    return str(value) if isinstance(value, int) else f"{value:g}"


def message(err: Mapping[str, Any]) -> str:
    kind = err["type"]
    ctx = err.get("ctx") or {}
    if kind in _MESSAGES:
        return _MESSAGES[kind]
    if kind == "greater_than":
        return f"must be > {_bound(ctx['gt'])}"
    if kind == "greater_than_equal":
        return f"must be ≥ {_bound(ctx['ge'])}"
    if kind == "less_than":
        return f"must be < {_bound(ctx['lt'])}"
    if kind == "less_than_equal":
        return f"must be ≤ {_bound(ctx['le'])}"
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
