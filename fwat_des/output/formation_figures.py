"""Figures of a unicycle formation: the robots' paths in the plane, the total displacement
error, and the animation (GIF)."""

from __future__ import annotations

from pathlib import Path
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
    root_figure,
    t1_of,
    time_axis,
)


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
    start (faded) and at the end, and the desired shape h* placed on the final formation. Above
    ``MAX_LEGEND_AGENTS`` robots the legend names none of them (their number is noted)."""
    import numpy as np
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure as _Figure

    if ax is None:
        fig = _Figure(figsize=(5.2, 5.0), layout="constrained")
        FigureCanvasAgg(fig)
        ax = fig.add_subplot()
    else:
        fig = root_figure(ax)
    agents = sorted(states["agent"].unique())
    n = len(agents)
    extent = float(max(np.ptp(states["hx"].to_numpy()), np.ptp(states["hy"].to_numpy()), 1e-9))
    size = 0.04 * extent
    named = n <= MAX_LEGEND_AGENTS  # (more: no robot in the legend, their count noted)
    for k, i in enumerate(agents):
        rows = states[states["agent"] == i].sort_values("t")
        color = f"C{k % 10}"
        label = f"robot {i}" if named else "_nolegend_"
        ax.plot(rows["hx"], rows["hy"], color=color, lw=1.4, label=label)
        ax.plot(rows["px"], rows["py"], color=color, lw=0.6, ls=":", alpha=0.8)
        first, last = rows.iloc[0], rows.iloc[-1]
        _robot(ax, first.px, first.py, first.theta, size, color, alpha=0.35)
        _robot(ax, last.px, last.py, last.theta, size, color)
        ax.plot([first.hx], [first.hy], "o", ms=3, color=color, alpha=0.5)
    if reference is not None and {"hx", "hy"} <= set(reference.columns):
        for k, i in enumerate(agents):
            r = reference[reference["agent"] == i].sort_values("t")
            reference_line(ax, r["hx"], r["hy"], labelled=k == 0, lw=0.7)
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
    finish(ax, title, legend=True, note=None if named else f"{n} robots")
    return fig


def formation_error(states: pd.DataFrame, scenario: Scenario | None = None) -> pd.Series:
    """Total displacement error Σ_{i<j} ‖(h_j − h_i) − (h*_j − h*_i)‖ on each logged row."""
    import numpy as np
    import pandas as pd
    from scipy.spatial.distance import pdist

    n = int(states["agent"].max()) + 1
    offsets = _offsets(scenario, n)
    wide_x = states.pivot(index="t", columns="agent", values="hx").sort_index()
    wide_y = states.pivot(index="t", columns="agent", values="hy").sort_index()
    ex = wide_x.to_numpy() - offsets[:, 0]
    ey = wide_y.to_numpy() - offsets[:, 1]
    # each row's n(n − 1)/2 distances between the robots' displacements, in C (a loop over the
    # pairs in Python: 12.6 s for a thousand robots' 800 rows, against 1.8 s)
    total = [pdist(np.column_stack([x, y])).sum() for x, y in zip(ex, ey, strict=True)]
    return pd.Series(total, index=wide_x.index, name="displacement_error", dtype=float)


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

    fig, ax = new_figure(ax)
    err = formation_error(states, scenario)
    t = err.index.to_numpy(dtype=float)
    d = err.to_numpy(dtype=float)
    floor = max(float(np.nanmax(d)) * 1e-16, 1e-300) if len(d) else 1e-16
    ax.set_yscale("log")
    plain_log_ticks(ax.yaxis)
    ax.plot(t, np.maximum(d, floor), color="C0", lw=1.6, label="simulated", **markers(t))
    if reference is not None and {"hx", "hy"} <= set(reference.columns):
        ref = formation_error(reference, scenario)
        reference_line(ax, ref.index, np.maximum(ref.to_numpy(), floor))
    time_axis(ax, t, events, tf, t1=t1_of(scenario))
    ax.set_ylabel(r"$\sum_{i<j}\|(h_j - h_i) - (h^*_j - h^*_i)\|$ (m)")
    finish(ax, title, legend=True)
    return fig


#: the animation's resolution (dots per inch) and figure size (inches)
GIF_DPI, GIF_SIZE = 80, (4.4, 4.2)


def write_animation(
    path: str | Path,
    states: pd.DataFrame,
    *,
    scenario: Scenario | None = None,
    frames: int = 60,
    fps: int = 12,
) -> Path:
    """An animated GIF of a formation run: robots (triangles along their headings), the hand
    paths so far, the desired shape at the end, and the time (frames from
    :func:`animation_frames`, written by Pillow)."""
    images = animation_frames(states, scenario=scenario, frames=frames)
    # opaque frames as RGB, which Pillow turns into a GIF's palette better
    images = [im.convert("RGB") if im.getextrema()[3][0] == 255 else im for im in images]
    path = Path(path)
    images[0].save(
        path, format="GIF", save_all=True, append_images=images[1:], duration=1000 // fps, loop=0
    )
    return path


def animation_frames(
    states: pd.DataFrame,
    *,
    scenario: Scenario | None = None,
    frames: int = 60,
    blit: bool = True,
) -> list[Any]:
    """The animation's frames as RGBA images (PIL). The figure is drawn once without what
    moves (axes, ticks, labels: most of the cost is their text), and each frame is that
    background with the moving artists drawn over it, in the order a full draw draws them —
    robots (patches), the desired shape, the paths (lines), the clock; they stay inside the
    axes' padding, clear of the spines and ticks, so each frame has the pixels of a full draw
    of it (``blit=False``: each frame drawn whole, for tests/test_plotting.py)."""
    import numpy as np
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure as _Figure
    from matplotlib.patches import Polygon
    from PIL import Image

    fig = _Figure(figsize=GIF_SIZE, dpi=GIF_DPI)  # a fixed layout, worked out once
    fig.subplots_adjust(left=0.16, right=0.96, bottom=0.12, top=0.92)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    wide = {
        c: states.pivot(index="t", columns="agent", values=c).sort_index()
        for c in ("hx", "hy", "px", "py", "theta")
    }
    times = wide["hx"].index.to_numpy()
    picks = np.unique(np.linspace(0, len(times) - 1, frames).round().astype(int))
    hx, hy = wide["hx"].to_numpy(), wide["hy"].to_numpy()
    px, py, theta = (wide[c].to_numpy() for c in ("px", "py", "theta"))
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
    shape_line = ax.plot(ring[:, 0], ring[:, 1], color="0.6", lw=0.8, ls="--")[0]
    paths = [ax.plot([], [], color=f"C{k % 10}", lw=1.0)[0] for k in range(n)]
    robots = [
        Polygon(np.zeros((3, 2)), closed=True, fc=f"C{k % 10}", ec="black", lw=0.6)
        for k in range(n)
    ]
    for robot in robots:
        ax.add_patch(robot)
    clock = ax.set_title("", fontsize=10, loc="left")
    shape = np.array([[1.0, 0.0], [-0.6, 0.55], [-0.6, -0.55]]) * 0.045 * extent
    moving = [*robots, shape_line, *paths, clock]  # (a full draw's order: by zorder)
    assert [a.get_zorder() for a in moving] == sorted(a.get_zorder() for a in moving)
    background = None
    if blit:
        for artist in moving:
            artist.set_animated(True)
        canvas.draw()
        background = canvas.copy_from_bbox(fig.bbox)
    images = []
    for row in picks:
        for k in range(n):
            paths[k].set_data(hx[: row + 1, k], hy[: row + 1, k])
            c, s = np.cos(theta[row, k]), np.sin(theta[row, k])
            robots[k].set_xy(shape @ np.array([[c, s], [-s, c]]) + [px[row, k], py[row, k]])
        clock.set_text(f"t = {times[row]:5.2f} s")
        if background is None:
            canvas.draw()
        else:
            canvas.restore_region(background)
            for artist in moving:
                fig.draw_artist(artist)
        size = canvas.get_width_height()
        images.append(Image.frombuffer("RGBA", size, bytes(canvas.buffer_rgba()), "raw"))
    return images
