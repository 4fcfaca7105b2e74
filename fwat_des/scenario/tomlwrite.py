"""The scenario as TOML a person reads: small tables and arrays written inline, on one line
(``x0 = { uniform = [0.0, 1.0] }``, ``edges = [[0, 1], [0, 3], [2, 1]]``), longer arrays
wrapped with several items a line, and the keys that do not apply to the scenario left out.

:func:`dumps` writes plain TOML data (dicts, lists, str, int, float, bool); what it writes,
read with :mod:`tomllib`, is the same data exactly (floats by their shortest ``repr``, which
parses back to the same double). :func:`applicable` is the resolved scenario less the keys
that change nothing in it.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping, Sequence
from typing import Any

__all__ = ["applicable", "dumps"]

#: the width an inline value may take before it is wrapped or written as a table
WIDTH = 96
_BARE = re.compile(r"[A-Za-z0-9_-]+")


def applicable(data: Mapping[str, Any]) -> dict[str, Any]:
    """``data`` (a scenario's :meth:`~fwat_des.Scenario.to_dict`) without the keys that do
    not apply to it: ``agents.hand_length`` for bodies other than unicycles, and tables left
    empty (``[protocol.guard]`` without a guard). Loading the result gives the same scenario:
    each key left out holds its default."""
    out = {k: dict(v) if isinstance(v, Mapping) else v for k, v in data.items()}
    agents = out.get("agents")
    if isinstance(agents, dict) and agents.get("dynamics", "single") != "unicycle":
        agents.pop("hand_length", None)
    protocol = out.get("protocol")
    if isinstance(protocol, dict) and protocol.get("guard") == {}:
        del protocol["guard"]
    return out


def dumps(data: Mapping[str, Any]) -> str:
    """TOML text of ``data``; top-level keys first, then one ``[table]`` per section."""
    lines: list[str] = []
    _table(data, (), lines)
    return "\n".join(lines).lstrip("\n") + "\n"


def _table(
    data: Mapping[str, Any], path: tuple[str, ...], lines: list[str], item: bool = False
) -> None:
    """``data`` as the table at ``path`` (``item``: one table of the array of tables there).
    A table, or an array of tables, that fits on a line is written inline; one that does not
    becomes ``[path.key]`` / ``[[path.key]]``; a long array of anything else is wrapped."""
    inline, tables, arrays = [], [], []
    for key, value in data.items():
        text = _inline(value)
        fits = len(key) + 3 + len(text) <= WIDTH
        if isinstance(value, Mapping) and (not path or not fits):  # sections are tables
            tables.append((key, value))
        elif _tables(value) and not fits:
            arrays.append((key, value))
        elif isinstance(value, list | tuple) and not fits:
            inline.append((key, _wrapped(value)))
        else:
            inline.append((key, text))
    name = ".".join(map(_key, path))
    if item:
        lines += ["", f"[[{name}]]"]
    elif path and (inline or not (tables or arrays)):
        lines += ["", f"[{name}]"]
    lines += [f"{_key(k)} = {text}" for k, text in inline]
    for key, value in tables:
        _table(value, (*path, key), lines)
    for key, items in arrays:
        for entry in items:
            _table(entry, (*path, key), lines, item=True)


def _tables(value: Any) -> bool:
    """Whether ``value`` is a non-empty array of tables (``[[key]]`` when it is too wide)."""
    return (
        isinstance(value, list | tuple)
        and bool(value)
        and all(isinstance(v, Mapping) for v in value)
    )


def _inline(value: Any) -> str:
    """``value`` on one line (an inline table, an array, a scalar), however long."""
    if isinstance(value, Mapping):
        parts = [f"{_key(k)} = {_inline(v)}" for k, v in value.items()]
        return "{ " + ", ".join(parts) + " }" if parts else "{}"
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_inline(v) for v in value) + "]"
    return _scalar(value)


def _wrapped(value: Sequence[Any]) -> str:
    """A long array, several items a line, indented by four spaces."""
    rows: list[str] = []
    for item in map(_inline, value):
        if rows and len(rows[-1]) + 2 + len(item) <= WIDTH - 5:  # 4 spaces, a comma
            rows[-1] += ", " + item
        else:
            rows.append(item)
    return "[\n" + "".join(f"    {row},\n" for row in rows) + "]"


def _scalar(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        text = repr(value)
        return text if any(c in text for c in ".en") else text + ".0"
    if isinstance(value, str):
        return _string(value)
    raise TypeError(f"not TOML data: {value!r}")


def _key(key: str) -> str:
    return key if _BARE.fullmatch(key) else _string(key)


def _string(text: str) -> str:
    """A TOML basic string: a JSON string is one, but for DEL, which TOML wants escaped."""
    return json.dumps(text, ensure_ascii=False).replace("\x7f", "\\u007f")
