"""Figures of a sweep, as functions of its runs table (its Markdown tables and the default
figures: :mod:`.summary`).

Same conventions as :mod:`fwat_des.output.plotting`: matplotlib imported inside functions only,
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
:func:`fwat_des.studies.summary.default_figures` picks some from the axes.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.figure import Figure


from ..output.figure_parts import plain_log_ticks
from .aggregate import RATES, axis_label, fmt_value, levels, metric_values, select, stats

__all__ = ["draw", "figure_name", "plot_heatmap", "plot_lines"]

PANEL = (3.4, 2.9)
DPI = 120
_LOST_COLOR = "0.25"


def _figure(
    ncols: int, nrows: int, extra_w: float = 0.0, sharey: bool = False
) -> tuple[Figure, Any]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(PANEL[0] * ncols + extra_w, PANEL[1] * nrows + 0.5), layout="constrained")
    FigureCanvasAgg(fig)
    axs = fig.subplots(nrows, ncols, squeeze=False, sharey=sharey)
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
    axis_names: Mapping[str, str] | None = None,
) -> Figure:
    """``metric`` over ``x`` × ``y`` (median over repeats and any other axis; a rate is the
    share of runs), one panel per ``facet`` × ``row`` value, one colour scale."""
    import numpy as np
    from matplotlib import colormaps
    from matplotlib.colors import LogNorm, Normalize

    runs = select(runs, where)
    xs, ys = levels(runs, x), levels(runs, y)
    fs, rs = levels(runs, facet), levels(runs, row)
    grids = {}
    for r in rs:
        for f in fs:
            sub = runs
            if facet is not None:
                sub = sub[sub[facet] == f]
            if row is not None:
                sub = sub[sub[row] == r]
            z = np.full((len(ys), len(xs)), np.nan)
            vals = metric_values(sub, metric)
            keys_x, keys_y = sub[x].tolist(), sub[y].tolist()
            for i, yv in enumerate(ys):
                for j, xv in enumerate(xs):
                    mask = np.array(
                        [a == xv and b == yv for a, b in zip(keys_x, keys_y, strict=True)],
                        dtype=bool,
                    )
                    if mask.any():
                        z[i, j] = stats(vals[mask], metric)[0]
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
                range(len(xs)),
                [fmt_value(v) for v in xs],
                fontsize=7,
                rotation=45 if len(xs) > 6 else 0,
            )
            ax.set_yticks(range(len(ys)), [fmt_value(v) for v in ys], fontsize=7)
            if a == len(rs) - 1:
                ax.set_xlabel(axis_label(x, axis_names), fontsize=8)
            if b == 0:
                ax.set_ylabel(
                    axis_label(y, axis_names)
                    if row is None
                    else f"{fmt_value(r)}\n{axis_label(y, axis_names)}",
                    fontsize=8,
                )
            if facet is not None:
                ax.set_title(_facet_title(facet, f, axis_names), fontsize=9, loc="left")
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
    axis_names: Mapping[str, str] | None = None,
) -> Figure:
    """The median of ``metric`` over ``x`` with its inter-quartile band, one line per ``hue``
    value (or per metric when several are given), one panel per ``facet`` value."""
    import numpy as np

    runs = select(runs, where)
    metrics = [metric] if isinstance(metric, str) else list(metric)
    xs, fs, hs = levels(runs, x), levels(runs, facet), levels(runs, hue)
    numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in xs)
    pos = {v: (float(v) if numeric else k) for k, v in enumerate(xs)}
    fig, axs = _figure(len(fs), 1, extra_w=1.4, sharey=True)  # panels compared by eye
    medians: list[Any] = []
    lost = False
    styles = ["-", "--", ":", "-."]
    for b, f in enumerate(fs):
        ax = axs[0][b]
        _style(ax)
        sub_f = runs if facet is None else runs[runs[facet] == f]
        for mi, m in enumerate(metrics):
            for hi, h in enumerate(hs):
                sub = sub_f if hue is None else sub_f[sub_f[hue] == h]
                vals = metric_values(sub, m)
                keys = sub[x].tolist()
                pts = []
                for xv in xs:
                    mask = np.array([k == xv for k in keys], dtype=bool)
                    if mask.any():
                        pts.append((pos[xv], *stats(vals[mask], m)))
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
                medians.append(med[ok])
                color = f"C{hi}" if hue is not None else f"C{mi}"
                parts = [str(fmt_value(h))] if hue is not None else []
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
        if xlog:
            ax.set_xscale("symlog", linthresh=min((abs(v) for v in pos.values() if v), default=1.0))
            plain_log_ticks(ax.xaxis)
        if not numeric:
            ax.set_xticks(list(pos.values()), [fmt_value(v) for v in xs], fontsize=7)
        ax.set_xlabel(axis_label(x, axis_names), fontsize=8)
        if b == 0:
            ax.set_ylabel(metrics[0] if len(metrics) == 1 else "value", fontsize=8)
        ax.tick_params(labelsize=7)
        if facet is not None:
            ax.set_title(_facet_title(facet, f, axis_names), fontsize=9, loc="left")
    # a log axis where the medians are positive and span more than a decade (a linear one
    # showed 2.60–2.72 s as "2.72×10⁰"), the same on every panel (they share y)
    values = np.concatenate(medians) if medians else np.array([])
    if log is None:
        positive = len(values) > 0 and bool((values > 0).all())
        log = positive and not any(m in RATES for m in metrics)
        log = log and float(values.max()) > 10 * float(values.min())
    if log:
        for ax in axs[0]:
            ax.set_yscale("log")
            plain_log_ticks(ax.yaxis)
    handles, labels = axs[0][0].get_legend_handles_labels()
    if handles:
        fig.legend(
            handles,
            labels,
            loc="outside right upper",
            frameon=False,
            fontsize=7.5,
            title=axis_label(hue, axis_names) if hue is not None else None,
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
        parts.append(", ".join(f"{k} = {fmt_value(v)}" for k, v in where.items()))
    if parts:
        fig.suptitle(" — ".join(parts), fontsize=10, x=0.01, ha="left")
    if note:
        fig.supxlabel(note, fontsize=6.5, color="0.4", x=0.99, ha="right")


def _facet_title(axis: str, value: Any, axis_names: Mapping[str, str] | None) -> str:
    """A panel's title: a label as it is, a number with its axis (``sampling.period = 0.001``)."""
    if isinstance(value, str):
        return value
    return f"{axis_label(axis, axis_names)} = {fmt_value(value)}"


def figure_name(spec: Mapping[str, Any]) -> str:
    if spec.get("name"):
        return str(spec["name"])
    metric = spec["metric"] if isinstance(spec["metric"], str) else "_".join(spec["metric"])
    return f"{spec['kind']}_{metric}"


def draw(
    runs: pd.DataFrame, spec: Mapping[str, Any], axis_names: Mapping[str, str] | None = None
) -> Figure:
    """The figure of one ``[[sweep.figures]]`` table; ``axis_names`` are the axes' own labels
    (:func:`axis_names` of a study's ``sweep.json``)."""
    kw = {k: v for k, v in spec.items() if k not in ("kind", "name")}
    plot = plot_heatmap if spec["kind"] == "heatmap" else plot_lines
    return plot(runs, axis_names=axis_names, **kw)


def axis_names(meta: Mapping[str, Any]) -> dict[str, str]:
    """The figure labels a study gives its axes: ``label (unit)``, the default label with the
    unit, or the label alone."""
    names = {}
    for axis in meta.get("axes", []):
        label, unit = axis.get("label"), axis.get("unit")
        if label or unit:
            text = label or axis_label(axis["name"]).removesuffix(" (s)")
            names[axis["name"]] = f"{text} ({unit})" if unit else text
    return names
