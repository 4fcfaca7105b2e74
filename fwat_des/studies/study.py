"""Study files: a base scenario, a grid of axes, repeats — validated, then planned.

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

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..scenario.load import Scenario, ScenarioError, apply_overrides, load_scenario, path_key
from ..scenario.messages import unknown_key
from ..scenario.tomlfile import read_toml
from . import study_schema
from .axes import DERIVED_AXES, Axis, name_axes, parse_axes
from .plan import SWEEP_STREAM, Run, digest, plan_runs, run_seed

__all__ = [
    "DERIVED_AXES",
    "SWEEP_STREAM",
    "Axis",
    "Run",
    "Study",
    "load_study",
    "make_study",
    "run_seed",
]

#: Study keys (``[sweep]``) and the keys ``[sweep.full]`` may replace when ``--full`` is
#: given, for the unknown-key check: those of the documented model
SWEEP_KEYS, FULL_KEYS = study_schema.SWEEP_KEYS, study_schema.FULL_KEYS


@dataclass(frozen=True)
class Study:
    """A validated study (or the arguments of :func:`fwat_des.sweep`)."""

    base: dict[str, Any]
    axes: tuple[Axis, ...]
    repeats: int = 1
    common_seed: tuple[str, ...] = ()
    measures: tuple[str, ...] = ()
    timeout: float | None = None
    #: the tables of each finished run kept beside its row (``states``, ``messages``, ...)
    keep: tuple[str, ...] = ()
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
        return digest({"base": self.base, "measures": list(self.measures)})[:16]

    def describe(self) -> dict[str, Any]:
        """A JSON-able description of the study, written as ``sweep.json``."""
        return {
            "name": self.name,
            "description": self.description,
            "source": self.source,
            "fingerprint": self.fingerprint(),
            "base": self.base,
            "axes": [a.describe() for a in self.axes],
            "repeats": self.repeats,
            "common_seed": list(self.common_seed),
            "measures": list(self.measures),
            "timeout": self.timeout,
            "keep": list(self.keep),
            "figures": list(self.figures),
            "tables": list(self.tables),
            "runs": len(self.plan),
        }


def make_study(
    base: Any,
    grid: Mapping[str, Sequence[Any]] | None = None,
    *,
    repeats: int = 1,
    cases: Mapping[str, Sequence[Mapping[str, Any]]] | None = None,
    common_seed: Sequence[str] = (),
    measures: Sequence[str] = (),
    timeout: float | None = None,
    keep: Sequence[str] = (),
    figures: Sequence[Mapping[str, Any]] = (),
    tables: Sequence[Mapping[str, Any]] = (),
    axis_names: Mapping[str, Mapping[str, str]] | None = None,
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
    axes = parse_axes(grid or {}, cases or {}, errors)
    if axis_names is not None:
        axes = name_axes(axes, axis_names, errors)
    if isinstance(repeats, bool) or not isinstance(repeats, int) or repeats < 1:
        errors.append((repeats_where, "must be an integer ≥ 1"))
        repeats = 1
    names = [a.name for a in axes]
    common = names_list(common_seed, "sweep.common_seed", errors)
    for k, axis_name in enumerate(common):
        if axis_name not in names:
            errors.append((f"sweep.common_seed.{k}", f"{axis_name!r} is not an axis of the grid"))
    from .measures import MEASURES

    meas = names_list(measures, "sweep.measures", errors)
    for k, m in enumerate(meas):
        if m not in MEASURES:
            errors.append(
                (f"sweep.measures.{k}", f"unknown measure {m!r}; known: {sorted(MEASURES.names())}")
            )
    if timeout is not None and (
        isinstance(timeout, bool)
        or not isinstance(timeout, int | float)
        or not math.isfinite(timeout)
        or timeout <= 0
    ):
        errors.append(("sweep.timeout", "must be a number of seconds > 0"))
    from .kept import KEEP_TABLES

    kept = names_list(keep, "sweep.keep", errors)
    for k, table in enumerate(kept):
        if table not in KEEP_TABLES:
            errors.append((f"sweep.keep.{k}", f"must be one of {', '.join(KEEP_TABLES)}"))
    from .summary import figure_errors

    columns = set(names) | {"repeat", "seed", "status"}
    errors += figure_errors(list(figures), list(tables), columns)
    errors += _metric_errors(figures, tables, [m for m in meas if m in MEASURES])
    if base_dict is not None:  # every grid point of the good axes, even if others are bad
        try:
            plan = plan_runs(base_dict, axes, repeats, common)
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
        keep=tuple(dict.fromkeys(kept)),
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
    from .aggregate import RATES
    from .measures import measure_columns
    from .store import METRIC_COLUMNS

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


def names_list(value: Any, where: str, errors: list[tuple[str, str]]) -> list[str]:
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


def _load_study_plugins(specs: Any, base: Path) -> list[tuple[str, str]]:
    """Import a study's ``plugins`` (files relative to the study file); the errors. The
    workers import the same (:func:`fwat_des.model.plugins.state`)."""
    from ..model.plugins import PluginError, load_plugin

    if not isinstance(specs, list) or not all(isinstance(s, str) for s in specs):
        return [("sweep.plugins", "must be a list of module names or .py files")]
    errors = []
    for k, spec in enumerate(specs):
        try:
            load_plugin(spec, base)
        except PluginError as exc:
            errors.append((f"sweep.plugins.{k}", str(exc)))
    return errors


def load_study(path: str | Path, *, full: bool = False) -> Study:
    """Load, validate and plan a study file (TOML, a ``[sweep]`` table).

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
            errors.append((f"sweep.{path_key(key)}", unknown_key(key, SWEEP_KEYS)))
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
    errors += _load_study_plugins(sweep.get("plugins", []), path.parent)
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
            keep=sweep.get("keep", []),
            figures=figures,
            tables=tables,
            axis_names=sweep.get("axes"),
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
