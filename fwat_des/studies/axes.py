"""The axes of a study's grid: dotted paths, cases and derived axes, parsed and validated
(:func:`parse_axes`), and the dotted overrides each grid point sets (:func:`point_overrides`;
derived axes become ``network.loss`` or ``topology.empty_intervals`` there).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

from ..scenario.load import path_key
from ..scenario.messages import unknown_key

#: Derived axes: name → (group, what the value is). See :func:`_derived_overrides`.
DERIVED_AXES: dict[str, tuple[str, str]] = {
    "loss_rate": ("loss", "mean loss rate of every link, in [0, 1)"),
    "loss_model": ("loss", "'bernoulli' or 'gilbert_elliott' (default 'bernoulli')"),
    "loss_burst": ("loss", "mean burst length in messages, Gilbert–Elliott (default 4)"),
    "empty_start": ("empty", "start of the one empty-graph interval (s)"),
    "empty_length": ("empty", "its length (s); 0 means no empty interval"),
}
DEFAULT_BURST = 4.0


def canonical(value: Any) -> str:
    return json.dumps(value, sort_keys=True, separators=(",", ":"), ensure_ascii=False)


@dataclass(frozen=True)
class Axis:
    """One axis of the grid: its column ``name``, its ``kind`` (path | case | derived), the
    ``values`` it sets (for cases: the ``set`` tables) and the ``labels`` the column holds;
    ``label`` and ``unit`` name it on figure axes (``[sweep.axes.NAME]``)."""

    name: str
    kind: str
    values: tuple[Any, ...]
    labels: tuple[Any, ...]
    label: str | None = None
    unit: str | None = None

    def describe(self) -> dict[str, Any]:
        """The axis as ``sweep.json`` records it."""
        entry: dict[str, Any] = {"name": self.name, "kind": self.kind}
        entry |= {"values": list(self.values), "labels": list(self.labels)}
        return entry | {k: v for k, v in (("label", self.label), ("unit", self.unit)) if v}

    def where(self, k: int) -> str:
        """``sweep.grid."network.loss.p"[2] = 1.5`` — the study path of value ``k``."""
        table = "sweep.cases" if self.kind == "case" else "sweep.grid"
        shown = inline(self.labels[k]) if self.kind == "case" else inline(self.values[k])
        return f"{table}.{path_key(self.name)}[{k}] = {shown}"


def parse_axes(grid: Any, cases: Any, errors: list[tuple[str, str]]) -> list[Axis]:
    axes: list[Axis] = []
    if not isinstance(grid, Mapping):
        errors.append(("sweep.grid", "must be a table of axis → list of values"))
        grid = {}
    if not isinstance(cases, Mapping):
        errors.append(("sweep.cases", "must be a table of axis → list of cases"))
        cases = {}
    for name, values in grid.items():
        where = f"sweep.grid.{path_key(name)}"
        if not _axis_name_ok(name, where, errors):
            continue
        if isinstance(values, str) or not isinstance(values, Sequence):
            errors.append((where, "must be a list of values"))
            continue
        if len(values) == 0:
            errors.append((where, "empty axis: give at least one value"))
            continue
        values = tuple(values)
        duplicates(values, where, errors)
        kind = "derived" if name in DERIVED_AXES else "path"
        labels = tuple(v if _scalar(v) else inline(v) for v in values)
        axes.append(Axis(name, kind, values, labels))
    for name, items in cases.items():
        where = f"sweep.cases.{path_key(name)}"
        if not _axis_name_ok(name, where, errors):
            continue
        if name in grid:
            errors.append((where, f"{name!r} is already an axis of sweep.grid"))
            continue
        if isinstance(items, str | Mapping) or not isinstance(items, Sequence) or not items:
            errors.append((where, "must be a non-empty list of {label, set} tables"))
            continue
        sets: list[dict[str, Any]] = []
        case_labels: list[Any] = []
        for k, case in enumerate(items):
            at = f"{where}.{k}"
            if not isinstance(case, Mapping):
                errors.append((at, "must be a table {label = ..., set = {...}}"))
                continue
            for key in case:
                if key not in ("label", "set"):
                    errors.append((f"{at}.{path_key(key)}", "unknown key"))
            label = case.get("label")
            if not isinstance(label, str) or not label:
                errors.append((f"{at}.label", "required (a non-empty string)"))
            sets_k = case.get("set", {})
            if not isinstance(sets_k, Mapping) or not all(isinstance(p, str) for p in sets_k):
                errors.append((f"{at}.set", "must be a table of dotted path → value"))
                sets_k = {}
            sets.append(dict(sets_k))
            case_labels.append(label)
        duplicates(tuple(case_labels), where, errors, what="label")
        axes.append(Axis(name, "case", tuple(sets), tuple(case_labels)))
    return axes


#: keys of one ``[sweep.axes.NAME]`` table
AXIS_TEXT_KEYS = ("label", "unit")


def name_axes(axes: list[Axis], table: Any, errors: list[tuple[str, str]]) -> list[Axis]:
    """``axes`` with the figure label and unit ``[sweep.axes]`` gives some of them
    (``{"network.delay.high": {"label": "largest delay", "unit": "s"}}``)."""
    if not isinstance(table, Mapping):
        errors.append(("sweep.axes", "must be a table of axis → {label, unit}"))
        return axes
    by_name = {a.name: a for a in axes}
    for name, entry in table.items():
        where = f"sweep.axes.{path_key(name)}"
        if name not in by_name:
            known = ", ".join(repr(a) for a in by_name) or "none"
            errors.append((where, f"not an axis of sweep.grid or sweep.cases (axes: {known})"))
            continue
        if not isinstance(entry, Mapping):
            errors.append((where, "must be a table {label = ..., unit = ...}"))
            continue
        text: dict[str, str] = {}
        for key, value in entry.items():
            if key not in AXIS_TEXT_KEYS:
                errors.append((f"{where}.{path_key(key)}", unknown_key(key, AXIS_TEXT_KEYS)))
            elif not isinstance(value, str) or not value.strip():
                errors.append((f"{where}.{key}", "must be a non-empty string"))
            else:
                text[key] = value
        by_name[name] = replace(by_name[name], label=text.get("label"), unit=text.get("unit"))
    return [by_name[a.name] for a in axes]


def _axis_name_ok(name: Any, where: str, errors: list[tuple[str, str]]) -> bool:
    reserved = {"repeat", "seed", "status", "error", "attempts", "time_limit_s", "run_id"}
    if not isinstance(name, str) or not name:
        errors.append((where, "an axis must be a non-empty dotted path"))
        return False
    if name in reserved:
        hint = (
            " (each run's seed is derived from the base seed, the grid point and the repeat)"
            if name == "seed"
            else ""
        )
        errors.append((where, f"{name!r} cannot be an axis{hint}"))
        return False
    return True


def duplicates(values: tuple[Any, ...], where: str, errors, what: str = "value") -> None:
    seen: dict[str, int] = {}
    for k, v in enumerate(values):
        key = canonical(v)
        if key in seen:
            errors.append((f"{where}[{k}]", f"duplicate {what} (same as [{seen[key]}])"))
        seen.setdefault(key, k)


def _scalar(v: Any) -> bool:
    return v is None or isinstance(v, bool | int | float | str)


def inline(v: Any) -> str:
    """A short TOML-like rendering of a value, for error paths and table cells."""
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, Mapping):
        return "{" + ", ".join(f"{path_key(k)} = {inline(x)}" for k, x in v.items()) + "}"
    if isinstance(v, list | tuple):
        return "[" + ", ".join(inline(x) for x in v) + "]"
    return str(v)


def point_overrides(
    axes: Sequence[Axis], ks: Sequence[int]
) -> tuple[dict[str, Any], list[tuple[int, str]]]:
    """The dotted overrides of grid point ``ks`` (one value index per axis), and the problems
    of its derived axes as (axis position, message)."""
    overrides: dict[str, Any] = {}
    derived: dict[str, dict[str, tuple[int, Any]]] = {}
    for pos, (axis, k) in enumerate(zip(axes, ks, strict=True)):
        if axis.kind == "path":
            overrides[axis.name] = axis.values[k]
        elif axis.kind == "case":
            overrides.update(axis.values[k])
        else:
            derived.setdefault(DERIVED_AXES[axis.name][0], {})[axis.name] = (pos, axis.values[k])
    problems: list[tuple[int, str]] = []
    for group, members in derived.items():
        overrides.update(_derived_overrides(group, members, problems))
    return overrides, problems


def _derived_overrides(
    group: str, members: dict[str, tuple[int, Any]], problems: list[tuple[int, str]]
) -> dict[str, Any]:
    def number(name: str, default: float | None, lo: float, hi: float, strict_hi: bool = False):
        if name not in members:
            if default is None:
                other = min(p for p, _ in members.values())
                problems.append((other, f"needs the axis {name!r} too"))
            return default
        pos, v = members[name]
        ok = isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
        ok = ok and lo <= v and (v < hi if strict_hi else v <= hi)
        if not ok:
            problems.append(
                (pos, f"must be a number in [{lo:g}, {hi:g}{')' if strict_hi else ']'}")
            )
            return None
        return float(v)

    if group == "loss":
        model_pos, model = members.get("loss_model", (None, "bernoulli"))
        if model not in ("bernoulli", "gilbert_elliott"):
            assert model_pos is not None  # (the default model is a good one)
            problems.append((model_pos, "must be 'bernoulli' or 'gilbert_elliott'"))
            return {}
        rate = number("loss_rate", None, 0.0, 1.0, strict_hi=model == "gilbert_elliott")
        burst = number("loss_burst", DEFAULT_BURST, 1.0, math.inf)
        if rate is None or burst is None:
            return {}
        if model == "bernoulli":
            return {"network.loss": {"model": "bernoulli", "p": rate}}
        p_bg = 1.0 / burst
        p_gb = rate * p_bg / (1.0 - rate)  # stationary P(bad) = p_gb / (p_gb + p_bg) = rate
        if p_gb > 1.0:
            pos = members["loss_rate"][0]
            problems.append((pos, f"too high for a mean burst of {burst:g} messages"))
            return {}
        return {
            "network.loss": {
                "model": "gilbert_elliott",
                "p_gb": p_gb,
                "p_bg": p_bg,
                "loss_good": 0.0,
                "loss_bad": 1.0,
            }
        }
    start = number("empty_start", None, -math.inf, math.inf)
    length = number("empty_length", None, 0.0, math.inf)
    if start is None or length is None:
        return {}
    return {"topology.empty_intervals": [[start, start + length]] if length > 0 else []}
