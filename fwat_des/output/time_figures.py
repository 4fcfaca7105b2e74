"""Figures over time of a run's tables: states, disagreement (log scale), velocities and the
tracking error of double integrators."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from ..scenario.schema import Scenario


from .figure_parts import (
    MAX_LEGEND_AGENTS,
    finish,
    markers,
    new_figure,
    plain_log_ticks,
    reference_line,
    run_style,
    t1_of,
    time_axis,
)


def plot_states(
    states: pd.DataFrame,
    events: pd.DataFrame,
    *,
    tf: float,
    ax: Axes | None = None,
    column: str = "x",
    ylabel: str | None = None,
    title: str | None = None,
    reference: pd.DataFrame | None = None,
    scenario: Scenario | None = None,
    label: str | None = None,
    color: Any = None,
) -> Figure:
    """Each agent's ``column`` (default the state x) against t, as the paper's Fig. 3b.

    Graph switches are thin grey vertical lines, empty-graph intervals are shaded, tf is a
    dashed line labelled t_f, and a divergence is marked in red. ``reference`` (a table like
    ``states``, e.g. :func:`fwat_des.reference.continuous`) is drawn over it in thin black
    dashes, labelled "continuous time". With ``label`` or ``color`` (runs overlaid on one
    ``ax``) every agent of this run is drawn in one colour — ``color``, or the next of the
    cycle after the runs already on ``ax`` — with one legend entry, ``label``.
    """

    fig, ax = new_figure(ax)
    wide = (
        states.drop_duplicates(["t", "agent"], keep="last")
        .pivot(index="t", columns="agent", values=column)
        .sort_index()
    )
    t = wide.index.to_numpy(dtype=float)
    n = wide.shape[1]
    if label is not None or color is not None:
        run_color, gid = run_style(ax, color)
        lines = ax.plot(t, wide.to_numpy(dtype=float), lw=1.2, color=run_color, **markers(t))
        for k, line in enumerate(lines):
            line.set_gid(gid)
            line.set_label(label if k == 0 and label is not None else "_nolegend_")
    elif n > MAX_LEGEND_AGENTS:
        agent_lines(ax, t, wide.to_numpy(dtype=float))
    else:
        for agent in wide.columns:
            y = wide[agent].to_numpy(dtype=float)
            ax.plot(t, y, lw=1.5, label=f"agent {agent}", **markers(t))
    if reference is not None and column in reference.columns and len(reference):
        ref = reference.pivot(index="t", columns="agent", values=column).sort_index()
        reference_line(ax, ref.index.to_numpy(dtype=float), ref.to_numpy(dtype=float))
    time_axis(ax, t, events, tf, t1=t1_of(scenario))
    ax.set_ylabel(ylabel or f"{column}ᵢ(t)")
    finish(ax, title, legend=True, note=f"{n} agents" if n > MAX_LEGEND_AGENTS else None)
    return fig


def agent_lines(ax: Axes, t: Any, values: Any) -> None:
    """Many agents' lines (``values``: times × agents), coloured along viridis: one
    LineCollection, one artist to draw whatever the number of agents (dots on few points)."""
    import numpy as np
    from matplotlib import colormaps
    from matplotlib.collections import LineCollection

    n = values.shape[1]
    colors = colormaps["viridis"](np.linspace(0.0, 0.95, n))
    if markers(t):  # a run that diverged early: its few points are dotted
        for line, color in zip(ax.plot(t, values, lw=0.9, **markers(t)), colors, strict=True):
            line.set_color(color)
        return
    segments = [np.column_stack([t, values[:, k]]) for k in range(n)]  # (times × 2) each
    ax.add_collection(LineCollection(segments, colors=colors, lw=0.9))
    ax.autoscale_view()


def plot_disagreement(
    states: pd.DataFrame,
    events: pd.DataFrame,
    *,
    tf: float,
    ax: Axes | None = None,
    title: str | None = None,
    reference: pd.DataFrame | None = None,
    scenario: Scenario | None = None,
    label: str | None = None,
    color: Any = None,
) -> Figure:
    """The disagreement max_i x_i − min_i x_i against t, on a log axis, with the same markings.

    A log axis cannot show zero: values below 1e-16 of the largest (round-off level) are drawn
    at that floor, which is then marked; a disagreement that is zero throughout is said so.
    ``reference`` (a continuous-time table) adds its disagreement in thin black dashes.
    ``label`` and ``color`` name and colour this run's line (runs overlaid on one ``ax`` take
    the next colours of the cycle).
    """
    import numpy as np

    from .metrics import disagreement

    fig, ax = new_figure(ax)
    spread = disagreement(states, scenario)
    t = spread.index.to_numpy(dtype=float)
    d = spread.to_numpy(dtype=float)
    finite = np.isfinite(d)
    t, d = t[finite], d[finite]
    ax.set_yscale("log")
    plain_log_ticks(ax.yaxis)
    top = float(d.max()) if len(d) else 0.0
    if top > 0:
        floor = max(top * 1e-16, float(np.finfo(float).tiny))
        clipped = d < floor
        run_color, gid = run_style(ax, color)
        ax.plot(
            t,
            np.maximum(d, floor),
            color=run_color,
            lw=1.6,
            label=label if label is not None else "simulated",
            gid=gid,
            **markers(t),
        )
        if reference is not None and len(reference):
            ref = disagreement(reference, scenario)
            reference_line(
                ax, ref.index.to_numpy(dtype=float), np.maximum(ref.to_numpy(dtype=float), floor)
            )
        if clipped.any():
            ax.axhline(floor, color="0.4", lw=0.8, ls=":", label="below round-off (drawn here)")
    else:
        ax.set_ylim(1e-16, 1.0)
        ax.text(
            0.5,
            0.5,
            "disagreement is 0 throughout",
            transform=ax.transAxes,
            ha="center",
            va="center",
            color="0.3",
        )
    time_axis(ax, t, events, tf, t1=t1_of(scenario))
    ax.set_ylabel("disagreement  maxᵢ xᵢ − minᵢ xᵢ")
    finish(ax, title, legend=True)
    return fig


def plot_velocity(states: pd.DataFrame, events: pd.DataFrame, **kw: Any) -> Figure:
    """v_i(t) for double integrators (paper Fig. 4b)."""
    kw.pop("reference", None)
    return plot_states(states, events, column="v", ylabel="vᵢ(t)", **kw)


def plot_tracking(states: pd.DataFrame, events: pd.DataFrame, **kw: Any) -> Figure:
    """The tracking error e = v + φ1 of each agent (paper Fig. 4a, "z"); for formations the
    norm of the 2-vector. Held between samples like the input."""
    kw.pop("reference", None)
    if "ex" in states.columns:
        import numpy as np

        states = states.assign(e=np.hypot(states["ex"], states["ey"]))
        return plot_states(states, events, column="e", ylabel="‖eᵢ(t)‖", **kw)
    return plot_states(states, events, column="e", ylabel="eᵢ(t) = vᵢ + φ₁,ᵢ", **kw)
