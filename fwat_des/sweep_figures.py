"""Figures and Markdown tables of a sweep, as functions of its runs table.

Same conventions as :mod:`fwat_des.plotting`: matplotlib imported inside functions only,
plain :class:`~matplotlib.figure.Figure` objects on an Agg canvas, never ``pyplot``.

* :func:`plot_heatmap` — a metric over two axes (median over repeats, or a rate), one panel
  per value of a ``facet`` axis (and of a ``row`` axis), one shared colour scale;
* :func:`plot_lines` — a metric over one axis: the median over repeats and the inter-quartile
  band, one line per value of ``hue`` (or per metric, for several), one panel per ``facet``.

A metric is a column of the table or a rate: ``divergence_rate`` (share of runs that
diverged) or ``failure_rate`` (failed, crashed or timed out). Failed runs never enter a
metric's median; a run that diverged, or never settled, counts as +∞ (drawn as "lost").
A study file lists its figures as ``[[sweep.figures]]`` tables (``kind``, ``metric``, ``x``,
``y``, ``facet``, ``row``, ``hue``, ``where``, ``log``, ``name``, ``title``) and its tables
as ``[[sweep.tables]]`` (``by``, ``metrics``, ``where``, ``title``); without any,
:func:`default_figures` picks some from the axes.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.figure import Figure

__all__ = [
    "RATES",
    "default_figures",
    "figure_errors",
    "plot_heatmap",
    "plot_lines",
    "summary_markdown",
    "write_sweep_outputs",
]

RATES = ("divergence_rate", "failure_rate")
FAILED = ("failed", "crashed", "timeout")
PANEL = (3.4, 2.9)
DPI = 120
FIGURE_KEYS = {
    "heatmap": {"kind", "metric", "x", "y", "facet", "row", "where", "log", "name", "title"},
    "lines": {"kind", "metric", "x", "hue", "facet", "where", "log", "xlog", "name", "title"},
}
TABLE_KEYS = {"by", "metrics", "where", "title"}
_LOST_COLOR = "0.25"


# --------------------------------------------------------------------------------------
# validation (run before anything)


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
    from .scenario import path_key

    return [
        (f"{at}.{path_key(k)}", f"{k!r} is not an axis of the grid") for k in where if k not in axes
    ]


# --------------------------------------------------------------------------------------
# aggregation


def _select(runs: pd.DataFrame, where: Mapping[str, Any] | None) -> pd.DataFrame:
    for axis, value in (where or {}).items():
        runs = runs[runs[axis] == value]
    return runs


def _values(runs: pd.DataFrame, metric: str) -> Any:
    """Per run: the metric (failed runs NaN; diverged or never-settled +inf), or the 0/1 of a
    rate."""
    import numpy as np

    status = runs["status"].astype(str)
    if metric == "divergence_rate":
        return np.where(status.isin(FAILED), np.nan, (status == "diverged").astype(float))
    if metric == "failure_rate":
        return status.isin(FAILED).astype(float).to_numpy()
    v = runs[metric].astype("Float64").to_numpy(dtype=float, na_value=np.nan)
    v[np.isnan(v) & ~status.isin(FAILED).to_numpy()] = np.inf
    v[status.isin(FAILED).to_numpy()] = np.nan
    return v


def _stats(values: Any, metric: str) -> tuple[float, float, float]:
    """(centre, q25, q75): the mean for a rate, else the median and the quartiles."""
    import numpy as np

    v = np.asarray(values, dtype=float)
    v = v[~np.isnan(v)]
    if len(v) == 0:
        return math.nan, math.nan, math.nan
    if metric in RATES:
        m = float(v.mean())
        return m, m, m
    q = np.quantile(v, [0.25, 0.75], method="nearest")
    return float(np.median(v)), float(q[0]), float(q[1])


def _levels(runs: pd.DataFrame, axis: str | None) -> list[Any]:
    if axis is None:
        return [None]
    return list(dict.fromkeys(runs[axis].tolist()))  # grid order (the table is in grid order)


def _label(axis: str) -> str:
    return {
        "network.delay.value": "delay (s)",
        "loss_rate": "mean loss rate",
        "empty_start": "empty interval start (s)",
        "empty_length": "empty interval length (s)",
        "sampling.period": "sampling period h (s)",
        "protocol.eta": "η",
        "agents.x0.uniform.1": "initial spread s (x0 ~ U[0, s])",
    }.get(axis, axis)


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        if v == 0:
            return "0"
        if math.isinf(v):
            return "∞"
        return f"{v:.3g}"
    return str(v)


# --------------------------------------------------------------------------------------
# figures


def _figure(ncols: int, nrows: int, extra_w: float = 0.0) -> tuple[Figure, Any]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(PANEL[0] * ncols + extra_w, PANEL[1] * nrows + 0.5), layout="constrained")
    FigureCanvasAgg(fig)
    axs = fig.subplots(nrows, ncols, squeeze=False)
    return fig, axs


def _style(ax: Any) -> None:
    for side in ("top", "right"):
        ax.spines[side].set_visible(False)
    ax.grid(True, which="major", color="0.92", lw=0.6)
    ax.set_axisbelow(True)


def plot_heatmap(
    runs: pd.DataFrame,
    *,
    metric: str,
    x: str,
    y: str,
    facet: str | None = None,
    row: str | None = None,
    where: Mapping[str, Any] | None = None,
    log: bool | None = None,
    title: str | None = None,
) -> Figure:
    """``metric`` over ``x`` × ``y`` (median over repeats and any other axis; a rate is the
    share of runs), one panel per ``facet`` × ``row`` value, one colour scale."""
    import numpy as np
    from matplotlib import colormaps
    from matplotlib.colors import LogNorm, Normalize

    runs = _select(runs, where)
    xs, ys = _levels(runs, x), _levels(runs, y)
    fs, rs = _levels(runs, facet), _levels(runs, row)
    grids = {}
    for r in rs:
        for f in fs:
            sub = runs
            if facet is not None:
                sub = sub[sub[facet] == f]
            if row is not None:
                sub = sub[sub[row] == r]
            z = np.full((len(ys), len(xs)), np.nan)
            vals = _values(sub, metric)
            keys_x, keys_y = sub[x].tolist(), sub[y].tolist()
            for i, yv in enumerate(ys):
                for j, xv in enumerate(xs):
                    mask = np.array(
                        [a == xv and b == yv for a, b in zip(keys_x, keys_y, strict=True)],
                        dtype=bool,
                    )
                    if mask.any():
                        z[i, j] = _stats(vals[mask], metric)[0]
            grids[(r, f)] = z
    finite = np.concatenate([g[np.isfinite(g)] for g in grids.values()] or [np.array([])])
    positive = finite[finite > 0]
    if log is None:
        log = metric not in RATES and len(positive) > 0 and positive.max() / positive.min() > 100
    if log and len(positive):
        norm: Any = LogNorm(vmin=positive.min(), vmax=max(positive.max(), positive.min() * 10))
    elif metric in RATES:
        norm = Normalize(0.0, 1.0)
    else:
        lo, hi = (finite.min(), finite.max()) if len(finite) else (0.0, 1.0)
        norm = Normalize(lo, hi if hi > lo else lo + 1.0)
    cmap = colormaps["viridis" if metric not in RATES else "magma_r"]
    fig, axs = _figure(len(fs), len(rs), extra_w=0.9)
    image = None
    lost = False
    for a, r in enumerate(rs):
        for b, f in enumerate(fs):
            ax = axs[a][b]
            z = grids[(r, f)]
            shown = np.where(np.isfinite(z), z, np.nan)
            if log:
                shown = np.where(shown > 0, shown, norm.vmin)
            image = ax.imshow(shown, origin="lower", aspect="auto", cmap=cmap, norm=norm)
            for i in range(len(ys)):
                for j in range(len(xs)):
                    v = z[i, j]
                    if np.isinf(v):
                        lost = True
                        ax.add_patch(_cell(j, i, _LOST_COLOR))
                        ax.text(j, i, "lost", ha="center", va="center", fontsize=6.5, color="white")
                    elif np.isfinite(v) and len(xs) * len(ys) <= 80:
                        light = cmap(norm(max(v, norm.vmin) if log else v))
                        dark = sum(light[:3]) / 3 < 0.5
                        ax.text(
                            j,
                            i,
                            f"{float(v):.2g}",
                            ha="center",
                            va="center",
                            fontsize=6,
                            color="white" if dark else "black",
                        )
            ax.set_xticks(
                range(len(xs)), [_fmt(v) for v in xs], fontsize=7, rotation=45 if len(xs) > 6 else 0
            )
            ax.set_yticks(range(len(ys)), [_fmt(v) for v in ys], fontsize=7)
            if a == len(rs) - 1:
                ax.set_xlabel(_label(x), fontsize=8)
            if b == 0:
                ax.set_ylabel(_label(y) if row is None else f"{_fmt(r)}\n{_label(y)}", fontsize=8)
            if facet is not None:
                ax.set_title(_facet_title(facet, f), fontsize=9, loc="left")
    if image is not None:
        label = metric + (" (median over repeats)" if metric not in RATES else "")
        cb = fig.colorbar(image, ax=axs, shrink=0.9, pad=0.02)
        cb.set_label(label, fontsize=8)
        cb.ax.tick_params(labelsize=7)
    _suptitle(
        fig,
        title,
        where,
        note="dark cells: every or most runs diverged / never settled" if lost else None,
    )
    return fig


def _cell(j: int, i: int, color: str) -> Any:
    from matplotlib.patches import Rectangle

    return Rectangle((j - 0.5, i - 0.5), 1, 1, color=color, lw=0)


def plot_lines(
    runs: pd.DataFrame,
    *,
    metric: str | Sequence[str],
    x: str,
    hue: str | None = None,
    facet: str | None = None,
    where: Mapping[str, Any] | None = None,
    log: bool | None = None,
    xlog: bool = False,
    title: str | None = None,
) -> Figure:
    """The median of ``metric`` over ``x`` with its inter-quartile band, one line per ``hue``
    value (or per metric when several are given), one panel per ``facet`` value."""
    import numpy as np

    runs = _select(runs, where)
    metrics = [metric] if isinstance(metric, str) else list(metric)
    xs, fs, hs = _levels(runs, x), _levels(runs, facet), _levels(runs, hue)
    numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in xs)
    pos = {v: (float(v) if numeric else k) for k, v in enumerate(xs)}
    fig, axs = _figure(len(fs), 1, extra_w=1.4)
    any_positive, all_positive = False, True
    lost = False
    styles = ["-", "--", ":", "-."]
    for b, f in enumerate(fs):
        ax = axs[0][b]
        _style(ax)
        sub_f = runs if facet is None else runs[runs[facet] == f]
        for mi, m in enumerate(metrics):
            for hi, h in enumerate(hs):
                sub = sub_f if hue is None else sub_f[sub_f[hue] == h]
                vals = _values(sub, m)
                keys = sub[x].tolist()
                pts = []
                for xv in xs:
                    mask = np.array([k == xv for k in keys], dtype=bool)
                    if mask.any():
                        pts.append((pos[xv], *_stats(vals[mask], m)))
                if not pts:
                    continue
                px, med, q1, q3 = (np.array(c, dtype=float) for c in zip(*pts, strict=True))
                lost = lost or bool(np.isinf(med).any())
                ok = np.isfinite(med)
                med = np.where(ok, med, np.nan)
                q1 = np.where(np.isfinite(q1), q1, np.nan)
                q3 = np.where(
                    np.isfinite(q3),
                    q3,
                    np.nanmax(np.r_[med[ok], q1[np.isfinite(q1)], 1.0]) if ok.any() else np.nan,
                )
                finite = med[ok]
                any_positive = any_positive or bool((finite > 0).any())
                all_positive = all_positive and bool((finite > 0).all())
                color = f"C{hi}" if hue is not None else f"C{mi}"
                parts = [str(_fmt(h))] if hue is not None else []
                if len(metrics) > 1:
                    parts.append(m)
                label = ", ".join(parts) if b == 0 and parts else None
                ax.plot(
                    px,
                    med,
                    color=color,
                    ls=styles[mi % len(styles)] if hue is not None else "-",
                    marker="o",
                    ms=3.5,
                    lw=1.5,
                    label=label,
                )
                if m not in RATES:
                    ax.fill_between(px, q1, q3, color=color, alpha=0.18, lw=0)
        if log is None:
            use_log = any_positive and all_positive and not any(m in RATES for m in metrics)
        else:
            use_log = log
        if use_log:
            ax.set_yscale("log")
        if xlog:
            ax.set_xscale("symlog", linthresh=min((abs(v) for v in pos.values() if v), default=1.0))
        if not numeric:
            ax.set_xticks(list(pos.values()), [_fmt(v) for v in xs], fontsize=7)
        ax.set_xlabel(_label(x), fontsize=8)
        if b == 0:
            ax.set_ylabel(metrics[0] if len(metrics) == 1 else "value", fontsize=8)
        ax.tick_params(labelsize=7)
        if facet is not None:
            ax.set_title(_facet_title(facet, f), fontsize=9, loc="left")
    handles, labels = axs[0][0].get_legend_handles_labels()
    if handles:
        fig.legend(
            handles,
            labels,
            loc="outside right upper",
            frameon=False,
            fontsize=7.5,
            title=hue if hue is not None else None,
            title_fontsize=8,
        )
    note = "median and inter-quartile band over repeats"
    if lost:
        note += "; gaps: median run diverged or never settled"
    _suptitle(fig, title, where, note=note)
    return fig


def _suptitle(
    fig: Figure, title: str | None, where: Mapping[str, Any] | None, note: str | None
) -> None:
    parts = [title] if title else []
    if where:
        parts.append(", ".join(f"{k} = {_fmt(v)}" for k, v in where.items()))
    if parts:
        fig.suptitle(" — ".join(parts), fontsize=10, x=0.01, ha="left")
    if note:
        fig.supxlabel(note, fontsize=6.5, color="0.4", x=0.99, ha="right")


def _facet_title(axis: str, value: Any) -> str:
    """A panel's title: a label as it is, a number with its axis (``sampling.period = 0.001``)."""
    return str(value) if isinstance(value, str) else f"{_label(axis)} = {_fmt(value)}"


# --------------------------------------------------------------------------------------
# defaults, tables, writing


def default_figures(runs: pd.DataFrame, axes: Sequence[str]) -> list[dict[str, Any]]:
    """Figures for a study that names none: heatmaps over the first two varying axes (numeric
    ones first) faceted by the third, lines over the first faceted by the next."""
    varying = [a for a in axes if runs[a].nunique(dropna=False) > 1]

    def numeric(a: str) -> bool:
        return all(isinstance(v, int | float) and not isinstance(v, bool) for v in runs[a].unique())

    varying.sort(key=lambda a: not numeric(a))
    metrics = ["disagreement_at_tf", "consensus_error_at_tf"]
    if (runs["status"] == "diverged").any():
        metrics.append("divergence_rate")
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
        for m in ("disagreement_at_tf", "settling_time"):
            spec = {"kind": "lines", "metric": m, "x": varying[0]}
            if len(varying) >= 2:
                spec["hue"] = varying[1]
            if len(varying) >= 3:
                spec["facet"] = varying[2]
            figs.append(spec)
    return figs


def figure_name(spec: Mapping[str, Any]) -> str:
    if spec.get("name"):
        return str(spec["name"])
    metric = spec["metric"] if isinstance(spec["metric"], str) else "_".join(spec["metric"])
    return f"{spec['kind']}_{metric}"


def draw(runs: pd.DataFrame, spec: Mapping[str, Any]) -> Figure:
    kw = {k: v for k, v in spec.items() if k not in ("kind", "name")}
    return (plot_heatmap if spec["kind"] == "heatmap" else plot_lines)(runs, **kw)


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
        axes = [a["name"] for a in meta.get("axes", []) if len(a["values"]) > 1][:2]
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
        sub = _select(runs, table.get("where"))
        by, metrics = list(table.get("by", [])), list(table["metrics"])
        if table.get("title") or table.get("where"):
            head = table.get("title") or ""
            if table.get("where"):
                head += (" — " if head else "") + ", ".join(
                    f"{k} = {_fmt(v)}" for k, v in table["where"].items()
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
            cells = [_fmt(k) for k in key] + [str(len(g))]
            for m in metrics:
                centre = _stats(_values(g, m), m)[0]
                cells.append("–" if math.isnan(centre) else _fmt(centre))
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def write_sweep_outputs(
    directory: str | Path, runs: pd.DataFrame, meta: Mapping[str, Any]
) -> list[Path]:
    """Write the study's figures (PNG) and ``summary.md`` into ``directory``; return the paths."""
    from .sweep_store import atomic_write_bytes

    directory = Path(directory)
    axes = [a["name"] for a in meta.get("axes", [])]
    specs = list(meta.get("figures") or []) or default_figures(runs, axes)
    paths = []
    for spec in specs:
        fig = draw(runs, spec)
        path = directory / f"{figure_name(spec)}.png"
        fig.savefig(path, dpi=DPI)
        paths.append(path)
    summary = directory / "summary.md"
    atomic_write_bytes(summary, summary_markdown(runs, meta).encode("utf-8"))
    paths.append(summary)
    return paths
