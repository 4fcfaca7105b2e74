"""Figures of a run, as functions of its tables (so they work from a ``Result`` and from the
files ``fwat-des run`` writes).

matplotlib is imported here only, and only inside functions: importing :mod:`fwat_des` (or
running ``fwat-des --help``) never loads it. Figures are built as plain
:class:`matplotlib.figure.Figure` objects on an Agg canvas, never through ``pyplot``: nothing
is shown, no global backend or figure registry is touched, and a caller who passes ``ax=``
draws into a figure of their own.

Which figures exist depends on the dynamics, and the dynamics is read off the state columns
of the table (:func:`dynamics_of`). :data:`FIGURES` maps each dynamics to its figures, in the
order :func:`write_figures` writes them; each figure is a function

    fn(states, events, *, tf, ax=None, title=None, **kw) -> Figure

To add figures for double integrators or formations, write such a function and register it,
e.g. ``FIGURES["unicycle"]["trajectories"] = plot_trajectories``. Its name is both the PNG's
stem and a ``kind`` of :func:`plot_result` / ``Result.plot``.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from .results import Result
    from .schema import Scenario

__all__ = [
    "FIGURES",
    "dynamics_of",
    "plot_disagreement",
    "plot_result",
    "plot_states",
    "write_figures",
]

FigureFunction = Callable[..., "Figure"]

#: Figure size (inches) and resolution of the PNGs.
FIGSIZE = (6.4, 3.8)
DPI = 120
#: Above this many agents the lines are coloured by a colormap and there is no legend.
MAX_LEGEND_AGENTS = 10
#: Above this many switches the switch instants are not drawn (they would grey the plot out).
MAX_SWITCH_LINES = 400

_SWITCH_COLOR = "0.55"
_EMPTY_COLOR = "0.88"
_TF_COLOR = "0.15"
_DIVERGED_COLOR = "#c0392b"


# --------------------------------------------------------------------------------------
# dispatch


def dynamics_of(states: pd.DataFrame) -> str:
    """``"single"``, ``"double"`` or ``"unicycle"``, from the state columns present."""
    cols = set(states.columns)
    if {"px", "py"} <= cols or {"hx", "hy"} <= cols:
        return "unicycle"
    if {"x", "v"} <= cols:
        return "double"
    if "x" in cols:
        return "single"
    raise ValueError(f"cannot tell the dynamics from the state columns {sorted(cols)}")


def plot_result(result: Result, kind: str = "states", **kwargs: Any) -> Figure:
    """Draw figure ``kind`` of a :class:`~fwat_des.results.Result`.

    ``kind`` is a name in ``FIGURES[dynamics]`` (for single integrators: ``"states"`` or
    ``"disagreement"``). Keyword arguments (``ax``, ``title``, ...) go to the figure function;
    ``tf`` and ``title`` default to the scenario's.
    """
    dyn = dynamics_of(result.states)
    figures = FIGURES.get(dyn, {})
    if kind not in figures:
        known = ", ".join(repr(k) for k in figures) or "none yet"
        raise ValueError(f"no figure {kind!r} for dynamics {dyn!r} (known: {known})")
    kwargs.setdefault("tf", result.scenario.time.tf)
    kwargs.setdefault("title", result.scenario.name)
    return figures[kind](result.states, result.events, **kwargs)


def write_figures(
    directory: str | Path,
    states: pd.DataFrame,
    events: pd.DataFrame,
    *,
    tf: float,
    dpi: int = DPI,
    animation: bool = True,
    **kwargs: Any,
) -> list[Path]:
    """Write every figure of the states' dynamics as ``directory/NAME.png``.

    For single integrators: ``states.png`` and ``disagreement.png``; double integrators add
    ``velocity.png`` and ``tracking.png`` (the paper's Fig. 4); formations write
    ``trajectories.png``, ``displacement_error.png``, ``tracking.png`` (Fig. 6) and, with
    ``animation``, ``formation.gif``. Extra keyword arguments (``title``, ``reference``,
    ``scenario``) go to every figure function. Returns the paths written (none for a
    dynamics without registered figures).
    """
    directory = Path(directory)
    paths = []
    dynamics = dynamics_of(states)
    for name, fn in FIGURES.get(dynamics, {}).items():
        fig = fn(states, events, tf=tf, **kwargs)
        path = directory / f"{name}.png"
        fig.savefig(path, dpi=dpi)
        paths.append(path)
    if dynamics == "unicycle" and animation and len(states):
        path = directory / "formation.gif"
        write_animation(path, states, scenario=kwargs.get("scenario"))
        paths.append(path)
    return paths


# --------------------------------------------------------------------------------------
# figures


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
) -> Figure:
    """Each agent's ``column`` (default the state x) against t, as the paper's Fig. 3b.

    Graph switches are thin grey vertical lines, empty-graph intervals are shaded, tf is a
    dashed line labelled t_f, and a divergence is marked in red. ``reference`` (a table like
    ``states``, e.g. :func:`fwat_des.reference.continuous`) is drawn over it in thin black
    dashes, labelled "continuous time".
    """
    import numpy as np

    fig, ax = _figure(ax)
    wide = (
        states.drop_duplicates(["t", "agent"], keep="last")
        .pivot(index="t", columns="agent", values=column)
        .sort_index()
    )
    t = wide.index.to_numpy(dtype=float)
    n = wide.shape[1]
    if n > MAX_LEGEND_AGENTS:
        from matplotlib import colormaps

        colors = colormaps["viridis"](np.linspace(0.0, 0.95, n))
        lines = ax.plot(t, wide.to_numpy(dtype=float), lw=0.9, **_markers(t))
        for line, color in zip(lines, colors, strict=True):
            line.set_color(color)
    else:
        for agent in wide.columns:
            y = wide[agent].to_numpy(dtype=float)
            ax.plot(t, y, lw=1.5, label=f"agent {agent}", **_markers(t))
    if reference is not None and column in reference.columns and len(reference):
        ref = reference.pivot(index="t", columns="agent", values=column).sort_index()
        rt = ref.index.to_numpy(dtype=float)
        for k, agent in enumerate(ref.columns):
            _reference_line(ax, rt, ref[agent].to_numpy(dtype=float), labelled=k == 0)
    _time_axis(ax, t, events, tf, t1=_t1(scenario))
    ax.set_ylabel(ylabel or rf"${column}_i(t)$")
    _finish(ax, title, legend=True, note=f"{n} agents" if n > MAX_LEGEND_AGENTS else None)
    return fig


def plot_disagreement(
    states: pd.DataFrame,
    events: pd.DataFrame,
    *,
    tf: float,
    ax: Axes | None = None,
    title: str | None = None,
    reference: pd.DataFrame | None = None,
    scenario: Scenario | None = None,
) -> Figure:
    """The disagreement max_i x_i − min_i x_i against t, on a log axis, with the same markings.

    A log axis cannot show zero: values below 1e-16 of the largest (round-off level) are drawn
    at that floor, which is then marked; a disagreement that is zero throughout is said so.
    ``reference`` (a continuous-time table) adds its disagreement in thin black dashes.
    """
    import numpy as np

    from .results import disagreement

    fig, ax = _figure(ax)
    spread = disagreement(states, scenario)
    t = spread.index.to_numpy(dtype=float)
    d = spread.to_numpy(dtype=float)
    finite = np.isfinite(d)
    t, d = t[finite], d[finite]
    ax.set_yscale("log")
    top = float(d.max()) if len(d) else 0.0
    if top > 0:
        floor = max(top * 1e-16, float(np.finfo(float).tiny))
        clipped = d < floor
        ax.plot(t, np.maximum(d, floor), color="C0", lw=1.6, label="simulated", **_markers(t))
        if reference is not None and len(reference):
            ref = disagreement(reference, scenario)
            _reference_line(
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
    _time_axis(ax, t, events, tf, t1=_t1(scenario))
    ax.set_ylabel(r"disagreement  max$_i\,x_i$ − min$_i\,x_i$")
    _finish(ax, title, legend=True)
    return fig


def plot_velocity(states: pd.DataFrame, events: pd.DataFrame, **kw: Any) -> Figure:
    """v_i(t) for double integrators (paper Fig. 4b)."""
    kw.pop("reference", None)
    return plot_states(states, events, column="v", ylabel=r"$v_i(t)$", **kw)


def plot_tracking(states: pd.DataFrame, events: pd.DataFrame, **kw: Any) -> Figure:
    """The tracking error e = v + φ1 of each agent (paper Fig. 4a, "z"); for formations the
    norm of the 2-vector. Held between samples like the input."""
    kw.pop("reference", None)
    if "ex" in states.columns:
        import numpy as np

        states = states.assign(e=np.hypot(states["ex"], states["ey"]))
        return plot_states(states, events, column="e", ylabel=r"$\|e_i(t)\|$", **kw)
    return plot_states(states, events, column="e", ylabel=r"$e_i(t) = v_i + \phi_{1,i}$", **kw)


def _offsets(scenario: Scenario | None, n: int) -> Any:
    import numpy as np

    if scenario is None or scenario.agents.offsets is None:
        return np.zeros((n, 2))
    return np.asarray(scenario.agents.offsets, dtype=float).reshape(n, 2)


def _robot(ax: Axes, x: float, y: float, theta: float, size: float, color: Any, *, alpha=1.0):
    """A robot as a triangle pointing along its heading."""
    import numpy as np
    from matplotlib.patches import Polygon

    c, s = np.cos(theta), np.sin(theta)
    shape = np.array([[1.0, 0.0], [-0.6, 0.55], [-0.6, -0.55]]) * size
    pts = shape @ np.array([[c, s], [-s, c]]) + [x, y]
    ax.add_patch(Polygon(pts, closed=True, fc=color, ec="black", lw=0.6, alpha=alpha, zorder=4))


def plot_trajectories(
    states: pd.DataFrame,
    events: pd.DataFrame,
    *,
    tf: float,
    ax: Axes | None = None,
    title: str | None = None,
    reference: pd.DataFrame | None = None,
    scenario: Scenario | None = None,
) -> Figure:
    """Formation in the plane (paper Fig. 6, upper): each hand's path, the robots drawn at the
    start (faded) and at the end, and the desired shape h* placed on the final formation."""
    import numpy as np
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure as _Figure

    if ax is None:
        fig = _Figure(figsize=(5.2, 5.0), layout="constrained")
        FigureCanvasAgg(fig)
        ax = fig.add_subplot()
    else:
        fig = _root_figure(ax)
    agents = sorted(states["agent"].unique())
    n = len(agents)
    extent = float(max(np.ptp(states["hx"].to_numpy()), np.ptp(states["hy"].to_numpy()), 1e-9))
    size = 0.04 * extent
    for k, i in enumerate(agents):
        rows = states[states["agent"] == i].sort_values("t")
        color = f"C{k % 10}"
        ax.plot(rows["hx"], rows["hy"], color=color, lw=1.4, label=f"robot {i}")
        ax.plot(rows["px"], rows["py"], color=color, lw=0.6, ls=":", alpha=0.8)
        first, last = rows.iloc[0], rows.iloc[-1]
        _robot(ax, first.px, first.py, first.theta, size, color, alpha=0.35)
        _robot(ax, last.px, last.py, last.theta, size, color)
        ax.plot([first.hx], [first.hy], "o", ms=3, color=color, alpha=0.5)
    if reference is not None and {"hx", "hy"} <= set(reference.columns):
        for k, i in enumerate(agents):
            r = reference[reference["agent"] == i].sort_values("t")
            _reference_line(ax, r["hx"], r["hy"], labelled=k == 0, lw=0.7)
    final = states[states["t"] == states["t"].max()].sort_values("agent")
    offsets = _offsets(scenario, n)
    centre = final[["hx", "hy"]].to_numpy().mean(axis=0) - offsets.mean(axis=0)
    target = offsets + centre
    ring = np.vstack([target, target[:1]])
    ax.plot(ring[:, 0], ring[:, 1], color="0.3", lw=0.8, ls="--", label="desired shape h*")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.plot([], [], color="0.3", lw=0.6, ls=":", label="body centre")
    _finish(ax, title, legend=True)
    return fig


def formation_error(states: pd.DataFrame, scenario: Scenario | None = None) -> pd.Series:
    """Total displacement error Σ_{i<j} ‖(h_j − h_i) − (h*_j − h*_i)‖ on each logged row."""
    import numpy as np
    import pandas as pd

    n = int(states["agent"].max()) + 1
    offsets = _offsets(scenario, n)
    wide_x = states.pivot(index="t", columns="agent", values="hx").sort_index()
    wide_y = states.pivot(index="t", columns="agent", values="hy").sort_index()
    ex = wide_x.to_numpy() - offsets[:, 0]
    ey = wide_y.to_numpy() - offsets[:, 1]
    total = np.zeros(len(wide_x))
    for i in range(n):
        for j in range(i + 1, n):
            total += np.hypot(ex[:, j] - ex[:, i], ey[:, j] - ey[:, i])
    return pd.Series(total, index=wide_x.index, name="displacement_error")


def plot_displacement_error(
    states: pd.DataFrame,
    events: pd.DataFrame,
    *,
    tf: float,
    ax: Axes | None = None,
    title: str | None = None,
    reference: pd.DataFrame | None = None,
    scenario: Scenario | None = None,
) -> Figure:
    """Total displacement error against t (paper Fig. 6, lower), on a log axis."""
    import numpy as np

    fig, ax = _figure(ax)
    err = formation_error(states, scenario)
    t = err.index.to_numpy(dtype=float)
    d = err.to_numpy(dtype=float)
    floor = max(float(np.nanmax(d)) * 1e-16, 1e-300) if len(d) else 1e-16
    ax.set_yscale("log")
    ax.plot(t, np.maximum(d, floor), color="C0", lw=1.6, label="simulated", **_markers(t))
    if reference is not None and {"hx", "hy"} <= set(reference.columns):
        ref = formation_error(reference, scenario)
        _reference_line(ax, ref.index, np.maximum(ref.to_numpy(), floor))
    _time_axis(ax, t, events, tf, t1=_t1(scenario))
    ax.set_ylabel(r"$\sum_{i<j}\|(h_j - h_i) - (h^*_j - h^*_i)\|$ (m)")
    _finish(ax, title, legend=True)
    return fig


def write_animation(
    path: str | Path,
    states: pd.DataFrame,
    *,
    scenario: Scenario | None = None,
    frames: int = 60,
    fps: int = 12,
) -> Path:
    """An animated GIF of a formation run: robots (triangles along their headings), the hand
    paths so far, the desired shape at the end, and the time (matplotlib animation, Pillow
    writer). Artists are made once and updated per frame."""
    import numpy as np
    from matplotlib.animation import FuncAnimation, PillowWriter
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure as _Figure
    from matplotlib.patches import Polygon

    fig = _Figure(figsize=(4.4, 4.2))  # a fixed layout: constrained layout per frame is slow
    fig.subplots_adjust(left=0.16, right=0.96, bottom=0.12, top=0.92)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    wide = {
        c: states.pivot(index="t", columns="agent", values=c).sort_index()
        for c in ("hx", "hy", "px", "py", "theta")
    }
    times = wide["hx"].index.to_numpy()
    picks = np.unique(np.linspace(0, len(times) - 1, frames).round().astype(int))
    hx, hy = wide["hx"].to_numpy(), wide["hy"].to_numpy()
    n = hx.shape[1]
    offsets = _offsets(scenario, n)
    target = offsets + (np.array([hx[-1].mean(), hy[-1].mean()]) - offsets.mean(axis=0))
    xs, ys = np.concatenate([hx.ravel(), target[:, 0]]), np.concatenate([hy.ravel(), target[:, 1]])
    extent = max(np.ptp(xs), np.ptp(ys), 1e-9)
    pad = 0.1 * extent
    ax.set_xlim(xs.min() - pad, xs.max() + pad)
    ax.set_ylim(ys.min() - pad, ys.max() + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ring = np.vstack([target, target[:1]])
    ax.plot(ring[:, 0], ring[:, 1], color="0.6", lw=0.8, ls="--")
    paths = [ax.plot([], [], color=f"C{k % 10}", lw=1.0)[0] for k in range(n)]
    robots = [
        Polygon(np.zeros((3, 2)), closed=True, fc=f"C{k % 10}", ec="black", lw=0.6)
        for k in range(n)
    ]
    for robot in robots:
        ax.add_patch(robot)
    clock = ax.set_title("", fontsize=10, loc="left")
    shape = np.array([[1.0, 0.0], [-0.6, 0.55], [-0.6, -0.55]]) * 0.045 * extent

    def draw(row: int) -> list:
        for k in range(n):
            paths[k].set_data(hx[: row + 1, k], hy[: row + 1, k])
            th = wide["theta"].to_numpy()[row, k]
            c, s = np.cos(th), np.sin(th)
            centre = [wide["px"].to_numpy()[row, k], wide["py"].to_numpy()[row, k]]
            robots[k].set_xy(shape @ np.array([[c, s], [-s, c]]) + centre)
        clock.set_text(f"t = {times[row]:5.2f} s")
        return [*paths, *robots, clock]

    anim = FuncAnimation(fig, draw, frames=list(picks), blit=False)
    path = Path(path)
    anim.save(str(path), writer=PillowWriter(fps=fps), dpi=80)
    return path


FIGURES: dict[str, dict[str, FigureFunction]] = {
    "single": {"states": plot_states, "disagreement": plot_disagreement},
    "double": {
        "tracking": plot_tracking,
        "velocity": plot_velocity,
        "states": plot_states,
        "disagreement": plot_disagreement,
    },
    "unicycle": {
        "trajectories": plot_trajectories,
        "displacement_error": plot_displacement_error,
        "tracking": plot_tracking,
    },
}


# --------------------------------------------------------------------------------------
# shared pieces


def _reference_line(ax: Axes, x: Any, y: Any, *, labelled: bool = True, lw: float = 0.8) -> None:
    """The continuous-time solution drawn over a run: thin black dashes."""
    ax.plot(
        x, y, color="black", lw=lw, ls=(0, (3, 3)), label="continuous time" if labelled else None
    )


def _root_figure(ax: Axes) -> Figure:
    """The figure ``ax`` is drawn in (for an axes of a subfigure, the figure that holds it)."""
    return ax.figure.figure


def _figure(ax: Axes | None) -> tuple[Figure, Axes]:
    if ax is not None:
        return _root_figure(ax), ax
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=FIGSIZE, layout="constrained")
    FigureCanvasAgg(fig)
    return fig, fig.add_subplot()


def _t1(scenario: Scenario | None) -> float | None:
    if scenario is None or scenario.protocol.law != "fwat-double":
        return None
    return scenario.protocol.t1


def _time_axis(
    ax: Axes, t: Any, events: pd.DataFrame, tf: float, *, t1: float | None = None
) -> None:
    """x limits, switches, empty intervals, t1 (end of tracking), tf and divergence."""
    lo = float(t.min()) if len(t) else 0.0
    hi = float(t.max()) if len(t) else tf
    hi = max(hi, lo)
    xt = ax.get_xaxis_transform()  # x in data, y in axes fraction
    ev = _events(events)

    switches = [s for s, kind, _ in ev if kind == "switch" and lo <= s <= hi]
    if 0 < len(switches) <= MAX_SWITCH_LINES:
        ax.vlines(
            switches,
            0,
            1,
            transform=xt,
            colors=_SWITCH_COLOR,
            lw=0.6,
            alpha=0.7,
            zorder=1.0,
            label="graph switch",
        )

    label: str | None = "no edges"
    for a, b in _empty_spans(ev, lo, hi):
        ax.axvspan(a, b, color=_EMPTY_COLOR, lw=0, zorder=0, label=label)
        label = None

    marks = [(tf, r"$t_f$", "--")] + ([(t1, r"$t_1$", ":")] if t1 is not None else [])
    for when, text, style in marks:
        ax.axvline(when, color=_TF_COLOR, ls=style, lw=1.0, zorder=1.5)
        ax.annotate(
            text,
            xy=(when, 1.0),
            xycoords=xt,
            xytext=(0, 2),
            textcoords="offset points",
            ha="center",
            va="bottom",
            fontsize=11,
        )

    right = max(hi, tf)  # a run that stopped early (diverged) still shows where tf is
    if not right > lo:
        right = lo + 1.0
    for s, kind, _ in ev:
        if kind == "diverged":
            ax.axvline(s, color=_DIVERGED_COLOR, ls=":", lw=1.4, zorder=2, label="diverged")
            left_half = s < lo + 0.5 * (right - lo)
            ax.annotate(
                f"diverged at t = {s:.4g} s",
                xy=(s, 0.5),
                xycoords=xt,
                xytext=(5 if left_half else -5, 0),
                textcoords="offset points",
                ha="left" if left_half else "right",
                va="center",
                color=_DIVERGED_COLOR,
                fontsize=9,
            )

    ax.set_xlim(lo, right)
    ax.set_xlabel(r"time $t$ (s)")
    if len(switches) > MAX_SWITCH_LINES:
        ax.text(
            0.99,
            0.01,
            f"{len(switches)} graph switches (not drawn)",
            transform=ax.transAxes,
            ha="right",
            va="bottom",
            fontsize=7,
            color="0.4",
        )


def _markers(t: Any) -> dict[str, Any]:
    """Dots on a line with few points (a run that diverged early), else nothing."""
    return {"marker": "o", "ms": 3.5} if len(t) < 30 else {}


def _events(events: pd.DataFrame | None) -> list[tuple[float, str, str]]:
    if events is None or len(events) == 0:
        return []
    rows = zip(events["t"], events["kind"], events["detail"], strict=True)
    return sorted((float(t), str(k), "" if d is None else str(d)) for t, k, d in rows)


def _empty_spans(
    ev: list[tuple[float, str, str]], lo: float, hi: float
) -> list[tuple[float, float]]:
    """Empty-graph intervals from paired ``empty_start``/``empty_end`` events, clipped to the
    plotted range (an interval that starts before the table or outlasts it is still shaded)."""
    spans = []
    start: float | None = None
    for s, kind, _ in ev:
        if kind == "empty_start":
            if start is None:
                start = s
        elif kind == "empty_end":
            spans.append((lo if start is None else start, s))
            start = None
    if start is not None:
        spans.append((start, hi))
    return [(max(a, lo), min(b, hi)) for a, b in spans if min(b, hi) > max(a, lo)]


def _finish(ax: Axes, title: str | None, *, legend: bool, note: str | None = None) -> None:
    for side in ("top", "right"):
        ax.spines[side].set_visible(False)
    ax.grid(True, which="major", color="0.92", lw=0.6)
    ax.set_axisbelow(True)
    if title:
        ax.set_title(title, fontsize=10, loc="left", pad=16)
    if legend:
        handles, labels = ax.get_legend_handles_labels()
        if handles:
            ax.legend(
                handles,
                labels,
                loc="upper left",
                bbox_to_anchor=(1.01, 1.0),
                frameon=False,
                fontsize=8.5,
                handlelength=1.8,
            )
    if note:
        ax.text(0.99, 0.98, note, transform=ax.transAxes, ha="right", va="top", fontsize=8)
