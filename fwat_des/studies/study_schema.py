"""The study file as a pydantic model, for its documentation and its JSON Schema: the keys of
``[sweep]``, of ``[sweep.full]``, of a figure and of a table, each with its meaning.

The loader (:mod:`.study`, :mod:`.summary`) validates a study by hand, with its own messages;
its key lists (``SWEEP_KEYS``, ``FULL_KEYS``, ``FIGURE_KEYS``, ``TABLE_KEYS``) are read from
these models, so that the documentation and the loader cannot name different keys. The models
describe; they do not validate studies (a grid's values, for one, are checked against the base
scenario, which no schema knows).

:data:`COLUMN_DOCS` says what each column of a study's runs table (``runs.parquet``) holds
besides its axes and measures: a run's metrics (also its ``metrics.json``), the rates figures
and tables may name, and the run's own columns.

Imports: scenario.json_schema, studies.axes (the derived axes), studies.kept (what can be kept).
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from ..scenario.json_schema import DIALECT, scrub
from .axes import DERIVED_AXES
from .kept import KEEP_TABLES


class _Doc(BaseModel):
    model_config = ConfigDict(extra="forbid")


_WHERE = "Only the runs with these axis values: a table axis = value."


class Heatmap(_Doc):
    """``kind = "heatmap"``: a metric over two axes, one panel per facet × row value."""

    kind: Literal["heatmap"] = Field(description="The figure's kind.")
    metric: str = Field(
        description="The metric shown (a column of runs.parquet or a rate): the median over "
        "repeats and the other axes; a rate is the share of runs."
    )
    x: str = Field(description="The axis along the columns.")
    y: str = Field(description="The axis along the rows.")
    facet: str | None = Field(None, description="One panel per value of this axis.")
    row: str | None = Field(None, description="One row of panels per value of this axis.")
    where: dict[str, Any] | None = Field(None, description=_WHERE)
    log: bool | None = Field(None, description="Log colour scale (default: chosen from the data).")
    name: str | None = Field(None, description="File name, without suffix (default kind_metric).")
    title: str | None = Field(None, description="The figure's title.")


class Lines(_Doc):
    """``kind = "lines"``: a metric's median over one axis with its inter-quartile band."""

    kind: Literal["lines"] = Field(description="The figure's kind.")
    metric: str | list[str] = Field(
        description="The metric shown, or a list of them (one line each)."
    )
    x: str = Field(description="The axis along x.")
    hue: str | None = Field(None, description="One line per value of this axis.")
    facet: str | None = Field(None, description="One panel per value of this axis.")
    where: dict[str, Any] | None = Field(None, description=_WHERE)
    log: bool | None = Field(None, description="Log y scale (default: chosen from the data).")
    xlog: bool = Field(False, description="Log x scale.")
    name: str | None = Field(None, description="File name, without suffix (default kind_metric).")
    title: str | None = Field(None, description="The figure's title.")


class Table(_Doc):
    """``[[sweep.tables]]``: a table of summary.md, one row per group of runs."""

    by: list[str] = Field(
        default_factory=list, description="The axes whose values make the groups (rows)."
    )
    metrics: list[str] = Field(
        description="The metrics shown: the median of each (a rate: the share of runs)."
    )
    where: dict[str, Any] | None = Field(None, description=_WHERE)
    title: str | None = Field(None, description="The table's heading.")


class Case(_Doc):
    """One value of a case axis (``[[sweep.cases.NAME]]``)."""

    label: str = Field(description="The value the axis's column holds for this case.")
    set: dict[str, Any] = Field(
        default_factory=dict,
        description="Dotted scenario paths and the values this case gives them (together).",
    )


class AxisText(_Doc):
    """``[sweep.axes.NAME]``: how figures name an axis."""

    label: str | None = Field(None, description="The axis's label on figures.")
    unit: str | None = Field(None, description="Its unit, shown as 'label (unit)'.")


class Full(_Doc):
    """``[sweep.full]``: what ``--full`` replaces."""

    repeats: int | None = Field(None, ge=1, description="Repeats at the full size.")
    grid: dict[str, list[Any]] | None = Field(
        None, description="Axes replaced (or added) at the full size, axis by axis."
    )
    cases: dict[str, list[Case]] | None = Field(
        None, description="Case axes replaced (or added) at the full size."
    )


_DERIVED = "; ".join(f"{k}: {v[1]}" for k, v in DERIVED_AXES.items())


class Sweep(_Doc):
    """``[sweep]``: the one table of a study file."""

    plugins: list[str] | None = Field(
        None,
        description="Modules or .py files (relative to the study file) imported first, in "
        "this process and in every worker: laws, models and measures they register.",
    )
    keep: list[Literal[KEEP_TABLES]] | None = Field(  # type: ignore[valid-type]
        None,
        description="Tables of every finished run written to DIR/kept/RUN_ID/ "
        "(fwat_des.load_study(DIR) reads them back).",
    )
    name: str | None = Field(None, description="The study's name (summary.md's heading).")
    description: str | None = Field(None, description="What the study asks (in summary.md).")
    base: str = Field(description="The base scenario file, relative to the study file.")
    repeats: int = Field(
        1,
        ge=1,
        description="Runs per grid point, each with its own seed (from the base seed, "
        "the grid point and the repeat).",
    )
    grid: dict[str, list[Any]] = Field(
        default_factory=dict,
        description="The axes: a dotted scenario path (or a derived axis) → its values; every "
        f"combination is run. Derived axes: {_DERIVED}.",
    )
    cases: dict[str, list[Case]] = Field(
        default_factory=dict,
        description="Case axes: NAME → a list of {label, set}, several paths changed together.",
    )
    common_seed: list[str] = Field(
        default_factory=list,
        description="Axes left out of the run's seed: runs differing only in them share their "
        "random draws (a paired comparison).",
    )
    measures: list[str] = Field(
        default_factory=list, description="Extra per-run columns (the measures below)."
    )
    timeout: float | None = Field(
        None, gt=0, description="Seconds a run may take before it is recorded 'timeout'."
    )
    figures: list[Annotated[Heatmap | Lines, Field(discriminator="kind")]] = Field(
        default_factory=list,
        description="The figures drawn (default: heatmaps and lines over the varying axes).",
    )
    tables: list[Table] = Field(
        default_factory=list,
        description="The tables of summary.md (default: medians grouped by every varying axis).",
    )
    axes: dict[str, AxisText] = Field(
        default_factory=dict, description="Figure labels and units of axes, by axis name."
    )
    full: Full | None = Field(None, description="What --full replaces (repeats, grid, cases).")


class StudyFile(_Doc):
    """A study file: one table, ``[sweep]``."""

    sweep: Sweep


def keys(model: type[BaseModel]) -> tuple[str, ...]:
    """The keys of a model, in order."""
    return tuple(model.model_fields)


SWEEP_KEYS = keys(Sweep)
FULL_KEYS = keys(Full)
FIGURE_KEYS = {"heatmap": set(keys(Heatmap)), "lines": set(keys(Lines))}
TABLE_KEYS = set(keys(Table))


#: column of the runs table → what it holds (the metrics in ``fwat_des.output.metrics``' order)
COLUMN_DOCS: dict[str, str] = {
    "status": "'ok' or 'diverged' (a run's result); in a sweep also 'failed' (an error), "
    "'crashed' (it killed its worker three times) or 'timeout'.",
    "diverged_at": "The time the run diverged (a non-finite input or a state beyond "
    "log.blowup), else empty.",
    "disagreement_at_tf": "max_i x_i − min_i x_i at tf (of x − x* for formations; the largest "
    "over coordinates); empty if the run diverged or tf is not logged.",
    "consensus_error_at_tf": "max_i |x_i(tf) − mean_j x_j(t0)|: how far from the initial "
    "average the agents end.",
    "average_drift": "|mean x(tf) − mean x(t0)|: how much the average moved.",
    "settling_time": "First logged t after which the disagreement stays ≤ log.settle_tol · "
    "its value at t0; empty if it never settles (figures: +inf).",
    "max_abs_input": "The largest |u_i| any agent applied.",
    "messages_sent": "Messages sent (each broadcast counts one per neighbour).",
    "messages_delivered": "Messages that arrived and became the one held from their sender.",
    "messages_lost": "Messages lost (loss model or outage).",
    "messages_stale": "Messages that arrived after a newer one from the same sender.",
    "messages_link_down": "Messages dropped in flight when their edge disappeared.",
    "messages_in_flight": "Messages still travelling at the end of the run.",
    "lambda2_min": "λ̄2: the smallest λ2 over the schedule's non-empty graphs.",
    "eta_bound": "1/λ̄2²: the bound on η above which fwat reaches consensus at tf (ideal network).",
    "wall_time_s": "Wall-clock seconds the run took: its set-up, the run, its tables and metrics.",
    "divergence_rate": "(figures and tables) the share of runs that diverged, failed runs "
    "left out.",
    "failure_rate": "(figures and tables) the share of runs that failed, crashed or timed out.",
    "repeat": "The repeat of the grid point, from 0.",
    "seed": "The run's seed, drawn from the base seed, the grid point and the repeat.",
    "error": "What went wrong in a failed, crashed or timed-out run.",
    "attempts": "How many times the run was started (a run lost with its worker is retried).",
    "time_limit_s": "The timeout the run had, in seconds.",
    "run_id": "The run's identity (its grid point and repeat); kept/RUN_ID/ holds its tables.",
}


def study_json_schema() -> dict[str, Any]:
    """The JSON Schema of a study file (draft 2020-12), for editors and validators."""
    schema = scrub(StudyFile.model_json_schema())
    grid = schema["$defs"]["Sweep"]["properties"]["grid"]
    grid["properties"] = {
        name: {"type": "array", "description": f"derived axis: {what}"}
        for name, (_, what) in DERIVED_AXES.items()
    }
    return {
        "$schema": DIALECT,
        "title": "fwat_des study file",
        "description": "A study of fwat_des (TOML, one table [sweep]). Keys: docs/study.md.",
        **{k: v for k, v in schema.items() if k not in ("description",)},
    }
