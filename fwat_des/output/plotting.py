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

from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.figure import Figure

    from .results import Result


from .figure_parts import DPI
from .formation_figures import plot_displacement_error, plot_trajectories, write_animation
from .time_figures import plot_disagreement, plot_states, plot_tracking, plot_velocity

__all__ = [
    "FIGURES",
    "dynamics_of",
    "plot_disagreement",
    "plot_result",
    "plot_states",
    "save_figure",
    "write_figures",
]

FigureFunction = Callable[..., "Figure"]

#: the animation :func:`write_figures` adds for formations
ANIMATION = "formation.gif"


def dynamics_of(states: pd.DataFrame) -> str:
    """``"single"``, ``"double"`` or ``"unicycle"``, from the state columns present."""
    return dynamics_of_columns(states.columns)


def dynamics_of_columns(columns: Iterable[str]) -> str:
    """:func:`dynamics_of` a table with these columns."""
    cols = set(columns)
    if {"px", "py"} <= cols or {"hx", "hy"} <= cols:
        return "unicycle"
    if {"x", "v"} <= cols:
        return "double"
    if "x" in cols:
        return "single"
    raise ValueError(f"cannot tell the dynamics from the state columns {sorted(cols)}")


def plot_result(result: Result, kind: str = "states", **kwargs: Any) -> Figure:
    """Draw figure ``kind`` of a :class:`~fwat_des.output.results.Result`.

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
    formats: Sequence[str] = ("png",),
    part: tuple[int, int] = (0, 1),
    **kwargs: Any,
) -> list[Path]:
    """Write every figure of the states' dynamics as ``directory/NAME.EXT``, one file per
    format of ``formats`` (``"png"``, ``"pdf"``, ``"svg"``). ``part = (k, m)``: only the
    figures of process k of m drawing a run's figures between them (:func:`figure_share`).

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
    names = figure_names(dynamics, animation=animation and len(states) > 0)
    for name in figure_share(names, *part):
        if name == ANIMATION:
            path = directory / ANIMATION
            write_animation(path, states, scenario=kwargs.get("scenario"))
            paths.append(path)
        else:
            fig = FIGURES[dynamics][name](states, events, tf=tf, **kwargs)
            paths += save_figure(fig, directory / name, formats, dpi=dpi)
    return paths


def figure_names(dynamics: str, *, animation: bool = True) -> list[str]:
    """The figures :func:`write_figures` draws for ``dynamics``, in order (the animation's
    file name last, where there is one)."""
    names = list(FIGURES.get(dynamics, {}))
    return [*names, ANIMATION] if dynamics == "unicycle" and animation else names


def figure_share(names: Sequence[str], k: int, m: int) -> list[str]:
    """The figures of ``names`` that process ``k`` of ``m`` draws: the animation (by far the
    slowest) alone in the last process, the other figures in turn among the rest."""
    if m == 1:
        return list(names)
    rest = [name for name in names if name != ANIMATION]
    if len(rest) < len(names):
        return [ANIMATION] if k == m - 1 else rest[k :: m - 1]
    return rest[k::m]


def save_figure(fig: Figure, stem: Path, formats: Sequence[str], *, dpi: int = DPI) -> list[Path]:
    """Write ``fig`` as ``stem.EXT`` for each format; returns the paths.

    The figure's layout is worked out once, here, and its engine then removed: with an
    engine, ``savefig`` draws every figure twice (once with drawing disabled, to lay it out)
    and would lay it out again for every file. The pixels are the same (the layout is
    computed at the ``dpi`` it is drawn at).
    """
    engine = fig.get_layout_engine()
    if engine is not None:
        from matplotlib import rc_context

        fig.set_dpi(dpi)
        engine.execute(fig)
        with rc_context({"figure.autolayout": False, "figure.constrained_layout.use": False}):
            fig.set_layout_engine(None)  # None: no engine at all ("none" keeps a placeholder)
    paths = []
    for ext in formats:
        path = stem.with_name(f"{stem.name}.{ext}")
        fig.savefig(path, dpi=dpi, format=ext)
        paths.append(path)
    return paths


def figures_are_shipped() -> bool:
    """Whether :data:`FIGURES` holds fwat_des's own figures only (no figure registered)."""
    return {k: dict(v) for k, v in FIGURES.items()} == _SHIPPED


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
_SHIPPED = {k: dict(v) for k, v in FIGURES.items()}
