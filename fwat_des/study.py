"""Study files (SPEC §6): a base scenario, a grid of axes, repeats — validated, then planned.

A study is validated like a scenario: unknown keys are errors, every problem is reported at
once as ``(path, message)``, and *every grid point* is loaded (``warn=False``) before anything
runs. An error at a grid point names the axis and the value that caused it::

    sweep.grid."network.loss.p"[2] = 1.5: network.loss.p: must be ≤ 1

Axes come in three kinds, all of them columns of the runs table under their own name:

* **paths** — ``[sweep.grid]`` keys that are dotted scenario paths (``"network.delay.value"``,
  ``"topology.empty_intervals.0"``); a value may be a table (it replaces that subtree);
* **cases** — ``[[sweep.cases.NAME]]``: each case a ``label`` and a table ``set`` of dotted
  paths changed together (e.g. a whole graph with its size and its guard); the column holds
  the label;
* **derived** — grid keys named in :data:`DERIVED_AXES` (no dots), which are turned into
  scenario paths from the values of their group at each grid point: ``loss_rate``,
  ``loss_model``, ``loss_burst`` → ``network.loss`` (Bernoulli or Gilbert–Elliott at equal
  mean loss); ``empty_start``, ``empty_length`` → ``topology.empty_intervals``.

A run's identity is its grid point (axis names and *values*, canonically encoded, so adding a
value to an axis changes no other run) and its repeat; its seed is drawn from
``SeedSequence(base_seed, spawn_key=(SWEEP_STREAM, digest words..., repeat))``
(:func:`run_seed`). Axes listed in ``common_seed`` are left out of the seed: runs that differ
only in them share their random draws (a paired comparison, e.g. ``fwat`` against ``pal`` on
the same graphs and initial states).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import struct
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .scenario import Scenario, ScenarioError, apply_overrides, load_scenario, path_key
from .tomlfile import read_toml

__all__ = [
    "DERIVED_AXES",
    "Axis",
    "Run",
    "Study",
    "load_study",
    "make_study",
    "run_seed",
]

#: First element of every sweep seed's spawn key (the engine's stream kinds are 1..9).
SWEEP_STREAM = 0x5EE9
#: Study keys (``[sweep]``), for the unknown-key check.
SWEEP_KEYS = (
    "name",
    "description",
    "base",
    "repeats",
    "grid",
    "cases",
    "common_seed",
    "measures",
    "timeout",
    "figures",
    "tables",
    "full",
)
#: Keys ``[sweep.full]`` may replace when ``--full`` is given.
FULL_KEYS = ("repeats", "grid", "cases")
#: Derived axes: name → (group, what the value is). See :func:`_derived_overrides`.
DERIVED_AXES: dict[str, tuple[str, str]] = {
    "loss_rate": ("loss", "mean loss rate of every link, in [0, 1)"),
    "loss_model": ("loss", "'bernoulli' or 'gilbert_elliott' (default 'bernoulli')"),
    "loss_burst": ("loss", "mean burst length in messages, Gilbert–Elliott (default 4)"),
    "empty_start": ("empty", "start of the one empty-graph interval (s)"),
    "empty_length": ("empty", "its length (s); 0 means no empty interval"),
}
DEFAULT_BURST = 4.0


@dataclass(frozen=True)
class Axis:
    """One axis of the grid: its column ``name``, its ``kind`` (path | case | derived), the
    ``values`` it sets (for cases: the ``set`` tables) and the ``labels`` the column holds."""

    name: str
    kind: str
    values: tuple[Any, ...]
    labels: tuple[Any, ...]

    def where(self, k: int) -> str:
        """``sweep.grid."network.loss.p"[2] = 1.5`` — the study path of value ``k``."""
        table = "sweep.cases" if self.kind == "case" else "sweep.grid"
        shown = _inline(self.labels[k]) if self.kind == "case" else _inline(self.values[k])
        return f"{table}.{path_key(self.name)}[{k}] = {shown}"


@dataclass(frozen=True)
class Run:
    """One run of the plan: grid point, repeat, identity, seed and the overrides to apply."""

    index: int
    run_id: str
    repeat: int
    seed: int
    columns: dict[str, Any]
    overrides: dict[str, Any]


@dataclass(frozen=True)
class Study:
    """A validated study (or the arguments of :func:`fwat_des.sweep`)."""

    base: dict[str, Any]
    axes: tuple[Axis, ...]
    repeats: int = 1
    common_seed: tuple[str, ...] = ()
    measures: tuple[str, ...] = ()
    timeout: float | None = None
    figures: tuple[dict[str, Any], ...] = ()
    tables: tuple[dict[str, Any], ...] = ()
    name: str | None = None
    description: str | None = None
    source: str | None = None
    plan: tuple[Run, ...] = field(default=(), repr=False)

    @property
    def base_seed(self) -> int:
        return int(self.base.get("seed", 0))

    def fingerprint(self) -> str:
        """What must not change for ``--resume`` to reuse recorded rows: the base scenario
        and the measures (the grid and the repeats may grow)."""
        return _digest({"base": self.base, "measures": list(self.measures)})[:16]

    def describe(self) -> dict[str, Any]:
        """A JSON-able description of the study, written as ``sweep.json``."""
        return {
            "name": self.name,
            "description": self.description,
            "source": self.source,
            "fingerprint": self.fingerprint(),
            "base": self.base,
            "axes": [
                {"name": a.name, "kind": a.kind, "values": list(a.values), "labels": list(a.labels)}
                for a in self.axes
            ],
            "repeats": self.repeats,
            "common_seed": list(self.common_seed),
            "measures": list(self.measures),
            "timeout": self.timeout,
            "figures": list(self.figures),
            "tables": list(self.tables),
            "runs": len(self.plan),
        }


# --------------------------------------------------------------------------------------
# identity and seeds


def _canonical(value: Any) -> str:
    return json.dumps(value, sort_keys=True, separators=(",", ":"), ensure_ascii=False)


def _digest(value: Any) -> str:
    return hashlib.sha256(_canonical(value).encode("utf-8")).hexdigest()


def run_seed(base_seed: int, point: Mapping[str, Any], repeat: int) -> int:
    """The seed of one run: ``SeedSequence(base_seed, spawn_key=(SWEEP_STREAM, w0..w3,
    repeat))``, w0..w3 the first 128 bits of sha256 of the canonical JSON of ``point``
    ({axis name: value}); a 63-bit integer."""
    import numpy as np

    words = struct.unpack("<4I", hashlib.sha256(_canonical(dict(point)).encode()).digest()[:16])
    ss = np.random.SeedSequence(base_seed, spawn_key=(SWEEP_STREAM, *words, int(repeat)))
    return int(ss.generate_state(1, np.uint64)[0]) >> 1


def _run_id(point: Mapping[str, Any], repeat: int) -> str:
    return _digest({"point": dict(point), "repeat": int(repeat)})[:20]


# --------------------------------------------------------------------------------------
# building a study


def make_study(
    base: Any,
    grid: Mapping[str, Sequence[Any]] | None = None,
    *,
    repeats: int = 1,
    cases: Mapping[str, Sequence[Mapping[str, Any]]] | None = None,
    common_seed: Sequence[str] = (),
    measures: Sequence[str] = (),
    timeout: float | None = None,
    figures: Sequence[Mapping[str, Any]] = (),
    tables: Sequence[Mapping[str, Any]] = (),
    name: str | None = None,
    description: str | None = None,
    source: str | None = None,
    base_where: str = "base",
    repeats_where: str = "sweep.repeats",
) -> Study:
    """Validate a study and plan its runs; raises :class:`ScenarioError` with every problem.

    ``base`` is a scenario (path, dict or Scenario). The rest is as in a study file.
    """
    errors: list[tuple[str, str]] = []
    base_dict: dict[str, Any] | None = None
    try:
        sc = load_scenario(base, warn=False)
        base_dict = sc.to_dict()
        base_dict.pop("provenance", None)
    except ScenarioError as exc:
        errors += [(f"{base_where}: {p}" if p else base_where, m) for p, m in exc.errors]
    axes = _axes(grid or {}, cases or {}, errors)
    if isinstance(repeats, bool) or not isinstance(repeats, int) or repeats < 1:
        errors.append((repeats_where, "must be an integer ≥ 1"))
        repeats = 1
    names = [a.name for a in axes]
    common = _names_list(common_seed, "sweep.common_seed", errors)
    for k, axis_name in enumerate(common):
        if axis_name not in names:
            errors.append((f"sweep.common_seed.{k}", f"{axis_name!r} is not an axis of the grid"))
    from .sweep_measures import MEASURES

    meas = _names_list(measures, "sweep.measures", errors)
    for k, m in enumerate(meas):
        if m not in MEASURES:
            errors.append(
                (f"sweep.measures.{k}", f"unknown measure {m!r}; known: {sorted(MEASURES)}")
            )
    if timeout is not None and (
        isinstance(timeout, bool)
        or not isinstance(timeout, int | float)
        or not math.isfinite(timeout)
        or timeout <= 0
    ):
        errors.append(("sweep.timeout", "must be a number of seconds > 0"))
    from .sweep_figures import figure_errors

    columns = set(names) | {"repeat", "seed", "status"}
    errors += figure_errors(list(figures), list(tables), columns)
    errors += _metric_errors(figures, tables, [m for m in meas if m in MEASURES])
    if base_dict is not None:  # every grid point of the good axes, even if others are bad
        try:
            plan = _plan(base_dict, axes, repeats, common)
        except ScenarioError as exc:
            errors += exc.errors
    if errors:
        raise ScenarioError(errors)
    assert base_dict is not None  # (a bad base is an error)
    return Study(
        base=base_dict,
        axes=tuple(axes),
        repeats=repeats,
        common_seed=tuple(common),
        measures=tuple(meas),
        timeout=None if timeout is None else float(timeout),
        figures=tuple(dict(f) for f in figures),
        tables=tuple(dict(t) for t in tables),
        name=name,
        description=description,
        source=source,
        plan=tuple(plan),
    )


def _metric_errors(
    figures: Sequence[Mapping[str, Any]],
    tables: Sequence[Mapping[str, Any]],
    measures: Sequence[str],
) -> list[tuple[str, str]]:
    """Figure and table metrics that are no column of the runs table (nor a rate): caught
    here, not by a KeyError once every run is done."""
    from .sweep_figures import RATES
    from .sweep_measures import measure_columns
    from .sweep_store import METRIC_COLUMNS

    known = sorted({*METRIC_COLUMNS, *measure_columns(list(measures)), *RATES})
    named: list[tuple[str, Any]] = []  # (path, metric); other shapes: see figure_errors
    for k, fig in enumerate(figures):
        metric = fig.get("metric")
        if isinstance(metric, str):
            named.append((f"sweep.figures.{k}.metric", metric))
        elif isinstance(metric, list):
            named += [(f"sweep.figures.{k}.metric.{j}", m) for j, m in enumerate(metric)]
    for k, table in enumerate(tables):
        metrics = table.get("metrics")
        if isinstance(metrics, list):
            named += [(f"sweep.tables.{k}.metrics.{j}", m) for j, m in enumerate(metrics)]
    return [
        (at, f"unknown metric {m!r}; known: {known}")
        for at, m in named
        if isinstance(m, str) and m not in known
    ]


def _names_list(value: Any, where: str, errors: list[tuple[str, str]]) -> list[str]:
    if isinstance(value, str) or not isinstance(value, Sequence):
        errors.append((where, "must be a list of names"))
        return []
    out = []
    for k, v in enumerate(value):
        if isinstance(v, str):
            out.append(v)
        else:
            errors.append((f"{where}.{k}", "must be a string"))
    return out


def _axes(grid: Any, cases: Any, errors: list[tuple[str, str]]) -> list[Axis]:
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
        _duplicates(values, where, errors)
        kind = "derived" if name in DERIVED_AXES else "path"
        labels = tuple(v if _scalar(v) else _inline(v) for v in values)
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
        _duplicates(tuple(case_labels), where, errors, what="label")
        axes.append(Axis(name, "case", tuple(sets), tuple(case_labels)))
    return axes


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


def _duplicates(values: tuple[Any, ...], where: str, errors, what: str = "value") -> None:
    seen: dict[str, int] = {}
    for k, v in enumerate(values):
        key = _canonical(v)
        if key in seen:
            errors.append((f"{where}[{k}]", f"duplicate {what} (same as [{seen[key]}])"))
        seen.setdefault(key, k)


def _scalar(v: Any) -> bool:
    return v is None or isinstance(v, bool | int | float | str)


def _inline(v: Any) -> str:
    """A short TOML-like rendering of a value, for error paths and table cells."""
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, Mapping):
        return "{" + ", ".join(f"{path_key(k)} = {_inline(x)}" for k, x in v.items()) + "}"
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_inline(x) for x in v) + "]"
    return str(v)


# --------------------------------------------------------------------------------------
# grid points


def _point_overrides(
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


def _plan(
    base: dict[str, Any], axes: Sequence[Axis], repeats: int, common: Sequence[str]
) -> list[Run]:
    """Every run, in grid order (axes as listed, values as listed), then repeat. Every grid
    point is validated; all problems are raised together, each naming its axis and value."""
    errors: list[tuple[str, str]] = []
    found: list[tuple[tuple[int, ...], int | None, str]] = []
    points = list(itertools.product(*(range(len(a.values)) for a in axes)))
    runs: list[Run] = []
    for ks in points:
        overrides, problems = _point_overrides(axes, ks)
        for pos, message in problems:
            errors.append((axes[pos].where(ks[pos]), message))
        if problems:
            continue
        try:
            load_scenario(base, overrides, warn=False)
        except ScenarioError as exc:
            for path, message in exc.errors:
                found.append(
                    (ks, _owner(axes, ks, path), f"{path}: {message}" if path else message)
                )
            continue
        identity = {
            a.name: (
                a.values[k] if a.kind != "case" else {"label": a.labels[k], "set": a.values[k]}
            )
            for a, k in zip(axes, ks, strict=True)
        }
        seeded = {name: v for name, v in identity.items() if name not in common}
        columns = {a.name: a.labels[k] for a, k in zip(axes, ks, strict=True)}
        for r in range(repeats):
            runs.append(
                Run(
                    index=len(runs),
                    run_id=_run_id(identity, r),
                    repeat=r,
                    seed=run_seed(int(base.get("seed", 0)), seeded, r),
                    columns=columns,
                    overrides=overrides,
                )
            )
    # an error is the axis value's if every grid point with that value has it, else the point's
    seen: dict[tuple[int, int, str], int] = {}
    for ks, owner, text in found:
        if owner is not None:
            seen[(owner, ks[owner], text)] = seen.get((owner, ks[owner], text), 0) + 1
    for ks, owner, text in found:
        if owner is not None and seen[(owner, ks[owner], text)] == len(points) // len(
            axes[owner].values
        ):
            errors.append((axes[owner].where(ks[owner]), text))
        else:
            point = ", ".join(
                f"{path_key(a.name)} = {_inline(a.labels[k])}"
                for a, k in zip(axes, ks, strict=True)
            )
            errors.append((f"sweep.grid[{point}]", text))
    if errors:
        raise ScenarioError(list(dict.fromkeys(errors)))
    return runs


def _owner(axes: Sequence[Axis], ks: Sequence[int], path: str) -> int | None:
    """The one axis whose override an error at ``path`` comes from (None if not one)."""

    def touches(p: str) -> bool:
        return path == p or path.startswith(p + ".") or p.startswith(path + ".")

    owners = []
    for pos, axis in enumerate(axes):
        if axis.kind == "path":
            paths = [axis.name]
        elif axis.kind == "case":
            paths = list(axis.values[ks[pos]])
        else:
            group = DERIVED_AXES[axis.name][0]
            paths = ["network.loss"] if group == "loss" else ["topology.empty_intervals"]
        if any(touches(p) for p in paths):
            owners.append(pos)
    return owners[0] if len(owners) == 1 else None


# --------------------------------------------------------------------------------------
# study files


def load_study(path: str | Path, *, full: bool = False) -> Study:
    """Load, validate and plan a study file (TOML, a ``[sweep]`` table; SPEC §6).

    ``base`` is relative to the study file. With ``full``, the keys of ``[sweep.full]``
    (``repeats``, ``grid``, ``cases``) replace the default ones (the grid axis by axis).
    Raises :class:`ScenarioError` with every problem found, before anything runs.
    """
    path = Path(path)
    data = read_toml(path, "study")
    errors: list[tuple[str, str]] = []
    for key in data:
        if key != "sweep":
            errors.append((path_key(key), "unknown key (a study file has one table, [sweep])"))
    sweep = data.get("sweep")
    if not isinstance(sweep, dict):
        errors.append(("sweep", "required (a table)"))
        raise ScenarioError(errors)
    for key in sweep:
        if key not in SWEEP_KEYS:
            errors.append((f"sweep.{path_key(key)}", "unknown key"))
    sweep = dict(sweep)
    grid = (
        dict(sweep.get("grid", {}))
        if isinstance(sweep.get("grid", {}), dict)
        else sweep.get("grid")
    )
    cases = (
        dict(sweep.get("cases", {}))
        if isinstance(sweep.get("cases", {}), dict)
        else sweep.get("cases")
    )
    repeats = sweep.get("repeats", 1)
    full_table = sweep.get("full", {})
    if not isinstance(full_table, dict):
        errors.append(("sweep.full", "must be a table"))
        full_table = {}
    for key in full_table:
        if key not in FULL_KEYS:
            errors.append(
                (f"sweep.full.{path_key(key)}", f"unknown key; allowed: {list(FULL_KEYS)}")
            )
    for key in ("grid", "cases"):  # else silently ignored, with or without --full
        if not isinstance(full_table.get(key, {}), dict):
            errors.append((f"sweep.full.{key}", "must be a table"))
    repeats_where = "sweep.repeats"
    if full:
        if "repeats" in full_table:
            repeats_where = "sweep.full.repeats"
        repeats = full_table.get("repeats", repeats)
        if isinstance(grid, dict) and isinstance(full_table.get("grid", {}), dict):
            grid.update(full_table.get("grid", {}))
        if isinstance(cases, dict) and isinstance(full_table.get("cases", {}), dict):
            cases.update(full_table.get("cases", {}))
    base = sweep.get("base")
    if not isinstance(base, str) or not base:
        errors.append(("sweep.base", "required (a scenario file, relative to the study file)"))
        base_source: Any = None
    else:
        base_source = path.parent / base
    for key in ("name", "description"):
        if key in sweep and not isinstance(sweep[key], str):
            errors.append((f"sweep.{key}", "must be a string"))
    figures, tables = sweep.get("figures", []), sweep.get("tables", [])
    if not isinstance(figures, list) or not all(isinstance(v, dict) for v in figures):
        errors.append(("sweep.figures", "must be a list of tables ([[sweep.figures]])"))
        figures = []
    if not isinstance(tables, list) or not all(isinstance(v, dict) for v in tables):
        errors.append(("sweep.tables", "must be a list of tables ([[sweep.tables]])"))
        tables = []
    try:
        study = make_study(
            base_source,
            grid,
            repeats=repeats,
            cases=cases,
            common_seed=sweep.get("common_seed", []),
            measures=sweep.get("measures", []),
            timeout=sweep.get("timeout"),
            figures=figures,
            tables=tables,
            name=sweep.get("name") if isinstance(sweep.get("name"), str) else None,
            description=sweep.get("description")
            if isinstance(sweep.get("description"), str)
            else None,
            source=str(path),
            base_where=f"sweep.base ({base})",
            repeats_where=repeats_where,
        )
    except ScenarioError as exc:
        errors += [
            e for e in exc.errors if not (base_source is None and e[0].startswith("sweep.base"))
        ]
    if errors:
        raise ScenarioError(errors)
    return study


def run_scenario_dict(study: Study, run: Run) -> dict[str, Any]:
    """The scenario of one run as a plain dict: the base, the run's overrides, its seed."""
    return apply_overrides(study.base, {**run.overrides, "seed": run.seed})


def scenario_of(study: Study, run: Run) -> Scenario:
    return load_scenario(run_scenario_dict(study, run), warn=False)
