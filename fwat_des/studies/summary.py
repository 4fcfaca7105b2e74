"""A study's outputs besides its runs: the figure and table specs checked before anything
runs (:func:`figure_errors`), the figures drawn for a study that names none
(:func:`default_figures`), the Markdown summary and the writing of both
(:func:`write_sweep_outputs`)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import pandas as pd


from . import study_schema
from .aggregate import RATES, fmt_value, metric_values, select, stats
from .figures import DPI, axis_names, draw, figure_name

__all__ = ["default_figures", "figure_errors", "summary_markdown", "write_sweep_outputs"]

#: the keys of a figure by kind, and of a table (the documented model's)
FIGURE_KEYS, TABLE_KEYS = study_schema.FIGURE_KEYS, study_schema.TABLE_KEYS


def figure_errors(
    figures: Sequence[Mapping[str, Any]], tables: Sequence[Mapping[str, Any]], axes: set[str]
) -> list[tuple[str, str]]:
    """Problems of the figure and table specs of a study: unknown keys, unknown axes."""
    errors = []
    for k, fig in enumerate(figures):
        at = f"sweep.figures.{k}"
        kind = fig.get("kind")
        if kind not in FIGURE_KEYS:
            errors.append((f"{at}.kind", f"must be one of {sorted(FIGURE_KEYS)}"))
            continue
        for key in fig:
            if key not in FIGURE_KEYS[kind]:
                errors.append((f"{at}.{key}", f"unknown key for a {kind}"))
        metrics = fig.get("metric")
        metrics = [metrics] if isinstance(metrics, str) else metrics
        if (
            not isinstance(metrics, list)
            or not metrics
            or not all(isinstance(m, str) for m in metrics)
        ):
            errors.append((f"{at}.metric", "required (a column name, or a list of them for lines)"))
        need = ("x", "y") if kind == "heatmap" else ("x",)
        for key in ("x", "y", "facet", "row", "hue"):
            if key in need and key not in fig:
                errors.append((f"{at}.{key}", "required (an axis of the grid)"))
            elif key in fig and fig[key] not in axes:
                errors.append((f"{at}.{key}", f"{fig[key]!r} is not an axis of the grid"))
        errors += _where_errors(fig.get("where", {}), f"{at}.where", axes)
    for k, table in enumerate(tables):
        at = f"sweep.tables.{k}"
        for key in table:
            if key not in TABLE_KEYS:
                errors.append((f"{at}.{key}", "unknown key"))
        by = table.get("by", [])
        if not isinstance(by, list) or not all(a in axes for a in by):
            errors.append((f"{at}.by", "must be a list of axes of the grid"))
        metrics = table.get("metrics")
        if (
            not isinstance(metrics, list)
            or not metrics
            or not all(isinstance(m, str) for m in metrics)
        ):
            errors.append((f"{at}.metrics", "required (a list of column names or rates)"))
        errors += _where_errors(table.get("where", {}), f"{at}.where", axes)
    return errors


def _where_errors(where: Any, at: str, axes: set[str]) -> list[tuple[str, str]]:
    if not isinstance(where, Mapping):
        return [(at, "must be a table of axis = value")]
    from ..scenario.load import path_key

    return [
        (f"{at}.{path_key(k)}", f"{k!r} is not an axis of the grid") for k in where if k not in axes
    ]


#: the metrics of the figures drawn for a study that names none (the third heatmap only when
#: some run diverged)
DEFAULT_HEATMAPS = ("disagreement_at_tf", "consensus_error_at_tf", "divergence_rate")
DEFAULT_LINES = ("disagreement_at_tf", "settling_time")
#: the Markdown summary written beside the figures
SUMMARY = "summary.md"


def default_figures(runs: pd.DataFrame, axes: Sequence[str]) -> list[dict[str, Any]]:
    """Figures for a study that names none: heatmaps over the first two varying axes (numeric
    ones first) faceted by the third, lines over the first faceted by the next."""
    varying = [a for a in axes if runs[a].nunique(dropna=False) > 1]

    def numeric(a: str) -> bool:
        return all(isinstance(v, int | float) and not isinstance(v, bool) for v in runs[a].unique())

    varying.sort(key=lambda a: not numeric(a))
    metrics = list(DEFAULT_HEATMAPS[:2])
    if (runs["status"] == "diverged").any():
        metrics.append(DEFAULT_HEATMAPS[2])
    figs: list[dict[str, Any]] = []
    if len(varying) >= 2:
        for m in metrics:
            spec = {"kind": "heatmap", "metric": m, "x": varying[0], "y": varying[1]}
            if len(varying) >= 3:
                spec["facet"] = varying[2]
            if len(varying) >= 4:
                spec["row"] = varying[3]
            figs.append(spec)
    if varying:
        for m in DEFAULT_LINES:
            spec = {"kind": "lines", "metric": m, "x": varying[0]}
            if len(varying) >= 2:
                spec["hue"] = varying[1]
            if len(varying) >= 3:
                spec["facet"] = varying[2]
            figs.append(spec)
    return figs


#: every name :func:`default_figures` can give (without the ``.png``)
DEFAULT_FIGURE_NAMES = frozenset(
    [figure_name({"kind": "heatmap", "metric": m}) for m in DEFAULT_HEATMAPS]
    + [figure_name({"kind": "lines", "metric": m}) for m in DEFAULT_LINES]
)


def summary_markdown(runs: pd.DataFrame, meta: Mapping[str, Any]) -> str:
    """The study's headline table(s) in Markdown: medians (rates: shares) per group."""
    lines = [f"# {meta.get('name') or 'sweep'}", ""]
    if meta.get("description"):
        lines += [str(meta["description"]).strip(), ""]
    counts = runs["status"].value_counts()
    status = ", ".join(
        f"{int(counts[s])} {s}"
        for s in ("ok", "diverged", "failed", "crashed", "timeout")
        if s in counts
    )
    lines += [f"{len(runs)} runs: {status}.", ""]
    tables = list(meta.get("tables") or [])
    if not tables:
        # grouped by every varying axis: by two only, the medians mixed the third's values
        axes = [a["name"] for a in meta.get("axes", []) if len(a["values"]) > 1]
        tables = [
            {
                "by": axes,
                "metrics": [
                    "disagreement_at_tf",
                    "consensus_error_at_tf",
                    "average_drift",
                    "settling_time",
                    "divergence_rate",
                ],
            }
        ]
    for table in tables:
        sub = select(runs, table.get("where"))
        by, metrics = list(table.get("by", [])), list(table["metrics"])
        if table.get("title") or table.get("where"):
            head = table.get("title") or ""
            if table.get("where"):
                head += (" — " if head else "") + ", ".join(
                    f"{k} = {fmt_value(v)}" for k, v in table["where"].items()
                )
            lines += [f"## {head}", ""]
        lines.append(
            "| "
            + " | ".join(by + ["runs"] + [m + ("" if m in RATES else " (median)") for m in metrics])
            + " |"
        )
        lines.append("|" + "---|" * (len(by) + 1 + len(metrics)))
        groups: list[tuple[Any, pd.DataFrame]] = (
            [((), sub)] if not by else list(sub.groupby(by, sort=False, dropna=False))
        )
        for key, g in groups:
            key = key if isinstance(key, tuple) else (key,)
            cells = [fmt_value(k) for k in key] + [str(len(g))]
            for m in metrics:
                centre = stats(metric_values(g, m), m)[0]
                cells.append("–" if math.isnan(centre) else fmt_value(centre))
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def write_sweep_outputs(
    directory: str | Path,
    runs: pd.DataFrame,
    meta: Mapping[str, Any],
    formats: Sequence[str] = ("png",),
) -> list[Path]:
    """Write the study's figures (one file per format of ``formats``: ``"png"``, ``"pdf"``,
    ``"svg"``) and ``summary.md`` into ``directory``; return the paths."""
    from ..output.manifest import atomic_write_bytes
    from ..output.plotting import save_figure

    directory = Path(directory)
    axes = [a["name"] for a in meta.get("axes", [])]
    specs = list(meta.get("figures") or []) or default_figures(runs, axes)
    paths = []
    names = axis_names(meta)
    for spec in specs:
        fig = draw(runs, spec, names)
        paths += save_figure(fig, directory / figure_name(spec), formats, dpi=DPI)
    summary = directory / SUMMARY
    atomic_write_bytes(summary, summary_markdown(runs, meta).encode("utf-8"))
    paths.append(summary)
    return paths
