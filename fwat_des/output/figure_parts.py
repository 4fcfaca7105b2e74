"""The pieces every figure of a run shares: the figure or given axes, the time axis with its
markings (switches, empty intervals, tf, t1, divergence), the continuous-time overlay line,
the legend and title."""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from ..scenario.schema import Scenario


#: Figure size (inches) and resolution of the PNGs.
FIGSIZE = (6.4, 3.8)
DPI = 120
#: Above this many agents the lines are coloured by a colormap and there is no legend.
MAX_LEGEND_AGENTS = 10
#: Above this many switches the switch instants are not drawn (they would grey the plot out).
MAX_SWITCH_LINES = 400

#: the graph labels at the switch lines: font size (points), the gid they carry, and the
#: estimate of their width (CHAR_EM font sizes a character) by which they are thinned
GRAPH_LABEL_SIZE = 7.0
GRAPH_LABEL_GID = "fwat-graph-label"
CHAR_EM = 0.7
#: what is known of the axes' width while the figure is built: its share of the figure before
#: the layout, of which the layout keeps at least this much (tick labels, outside legend)
LAYOUT_SHARE = 0.75
#: points between a switch line and its label, and at least between two labels
LABEL_OFFSET, LABEL_GAP = 2.0, 3.0
#: the t_f and t_1 marks above the axes: the font size of the t and of its subscript, the
#: points from the axes' top to the t's baseline and down from there to the subscript's, their
#: width in characters, and the gid prefix of their texts
MARK_SIZE, SUB_SIZE, MARK_RISE, MARK_DROP, MARK_CHARS = 11.0, 8.0, 4.5, 3.0, 1.5
MARK_GID = "fwat-mark-t_"
#: points between the axes' top and the titles: over the marks (the t's baseline, and its
#: ascender, at most a font size)
TITLE_PAD = MARK_RISE + MARK_SIZE + 2.0

SWITCH_COLOR = "0.55"
EMPTY_COLOR = "0.88"
TF_COLOR = "0.15"
DIVERGED_COLOR = "#c0392b"


def reference_line(ax: Axes, x: Any, y: Any, *, labelled: bool = True, lw: float = 0.8) -> None:
    """The continuous-time solution drawn over a run: thin black dashes (``y`` a column per
    agent: one ``plot`` call, one legend entry)."""
    lines = ax.plot(x, y, color="black", lw=lw, ls=(0, (3, 3)))
    for k, line in enumerate(lines):
        line.set_label("continuous time" if labelled and k == 0 else "_nolegend_")


#: the gid of the lines of one run drawn by ``label=``/``color=``: ``RUN_GID + k``
RUN_GID = "fwat-run-"


def run_style(ax: Axes, color: Any) -> tuple[Any, str]:
    """The colour and line gid of the next run overlaid on ``ax``: ``color`` if given, else
    the next colour of the default cycle after the runs already drawn there."""
    runs = {line.get_gid() for line in ax.lines if str(line.get_gid()).startswith(RUN_GID)}
    return (color if color is not None else f"C{len(runs) % 10}"), f"{RUN_GID}{len(runs)}"


def root_figure(ax: Axes) -> Figure:
    """The figure ``ax`` is drawn in (for an axes of a subfigure, the figure that holds it)."""
    return ax.figure.figure


def new_figure(ax: Axes | None) -> tuple[Figure, Axes]:
    if ax is not None:
        return root_figure(ax), ax
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from .margins import MarginLayout

    fig = Figure(figsize=FIGSIZE, layout=MarginLayout(top_pad=TITLE_PAD))
    FigureCanvasAgg(fig)
    return fig, fig.add_subplot()


def t1_of(scenario: Scenario | None) -> float | None:
    if scenario is None or scenario.protocol.law != "fwat-double":
        return None
    return scenario.protocol.get("t1")


def time_axis(
    ax: Axes, t: Any, events: pd.DataFrame, tf: float, *, t1: float | None = None
) -> None:
    """x limits, switches, empty intervals, t1 (end of tracking), tf and divergence."""
    lo = float(t.min()) if len(t) else 0.0
    hi = float(t.max()) if len(t) else tf
    hi = max(hi, lo)
    xt = ax.get_xaxis_transform()  # x in data, y in axes fraction
    ev = event_list(events)

    switches = [s for s, kind, _ in ev if kind == "switch" and lo <= s <= hi]
    if 0 < len(switches) <= MAX_SWITCH_LINES:
        ax.vlines(
            switches,
            0,
            1,
            transform=xt,
            colors=SWITCH_COLOR,
            lw=0.6,
            alpha=0.7,
            zorder=1.0,
            label="graph switch",
        )

    label: str | None = "no edges"
    for a, b in empty_spans(ev, lo, hi):
        ax.axvspan(a, b, color=EMPTY_COLOR, lw=0, zorder=0, label=label)
        label = None

    marks = [(tf, "f", "--")] + ([(t1, "1", ":")] if t1 is not None else [])
    right = max(hi, tf)  # a run that stopped early (diverged) still shows where tf is
    if not right > lo:
        right = lo + 1.0
    if len(switches) <= MAX_SWITCH_LINES:
        graph_labels(ax, ev, lo, right, marks=[when for when, _, _ in marks])
    for when, sub, style in marks:
        ax.axvline(when, color=TF_COLOR, ls=style, lw=1.0, zorder=1.5)
        time_mark(ax, when, sub)

    for s, kind, _ in ev:
        if kind == "diverged":
            ax.axvline(s, color=DIVERGED_COLOR, ls=":", lw=1.4, zorder=2, label="diverged")
            # above the axes, right (the title is left): never over a curve
            said = ax.get_title("right")
            text = f"diverged at t = {s:.4g} s"
            if text not in said:
                text = f"{said}; {text}" if said else text
                ax.set_title(
                    text, loc="right", color=DIVERGED_COLOR, fontsize=9, pad=TITLE_PAD, y=1.0
                )

    ax.set_xlim(lo, right)
    ax.set_xlabel("time t (s)")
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


def time_mark(ax: Axes, when: float, sub: str) -> None:
    """``t`` with the subscript ``sub`` (t_f, t_1), centred above the axes at x = ``when``: two
    plain texts (with the gid ``MARK_GID + sub``), not mathtext, whose parser costs a figure
    more than the rest of its text."""
    common: dict[str, Any] = dict(
        xy=(when, 1.0),
        xycoords=ax.get_xaxis_transform(),
        textcoords="offset points",
        va="baseline",
        fontstyle="italic",
        gid=MARK_GID + sub,
    )
    ax.annotate("t", xytext=(0.5, MARK_RISE), ha="right", fontsize=MARK_SIZE, **common)
    ax.annotate(sub, xytext=(0.5, MARK_RISE - MARK_DROP), ha="left", fontsize=SUB_SIZE, **common)


def mark_texts(ax: Axes, sub: str) -> list[Any]:
    """The texts of the mark ``t_sub`` (``"f"``, ``"1"``) drawn on ``ax`` by :func:`time_axis`."""
    return [t for t in ax.texts if t.get_gid() == MARK_GID + sub]


def graph_segments(ev: list[tuple[float, str, str]]) -> list[tuple[float, str]]:
    """Where each graph starts, as ``(t, name)``: the graph at t0 (the ``start`` event, or
    the first switch's ``A -> B`` in a table without one), every switch outside an empty
    interval, ``"empty"`` where an empty interval starts and the graph in force where it
    ends."""
    out: list[tuple[float, str]] = []
    current: str | None = None
    empty_since: float | None = None
    for s, kind, detail in ev:
        if kind == "start":
            current = detail
            out.append((s, detail))
        elif kind == "switch":
            before, _, after = detail.partition(" -> ")
            if current is None and not out and after:
                out.append((float("-inf"), before))  # no start event: at the plot's left edge
            current = after or detail
            if empty_since is None:
                out.append((s, current))
        elif kind == "empty_start" and empty_since is None:
            empty_since = s
            out.append((s, "empty"))
        elif kind == "empty_end":
            empty_since = None
            if current is not None:
                out.append((s, current))
    return out


def graph_labels(
    ax: Axes, ev: list[tuple[float, str, str]], lo: float, hi: float, *, marks: list[float]
) -> None:
    """Name the graph that starts at each switch line, in the top margin beside it.

    Left to right, a label is drawn only where it fits: one that would overlap the one
    before, the t_f (t_1) mark or run past the right edge is left out — dense switches get
    a label every so often. Widths are estimated (:data:`CHAR_EM` per character, the axes at
    :data:`LAYOUT_SHARE` of their width before the layout), so that they err on the wide
    side.
    """
    if not hi > lo:
        return
    width_pt = ax.get_position().width * root_figure(ax).get_figwidth() * 72.0 * LAYOUT_SHARE
    per_pt = (hi - lo) / width_pt  # data units per point
    half_mark = 0.5 * MARK_SIZE * CHAR_EM * MARK_CHARS * per_pt  # t_f, either side of tf

    def extent(s: float, name: str) -> tuple[float, float]:
        a = s + LABEL_OFFSET * per_pt
        return a, a + (len(name) * GRAPH_LABEL_SIZE * CHAR_EM + LABEL_GAP) * per_pt

    # runs overlaid on one axes: the labels already there stay, and are not drawn twice
    from matplotlib.text import Annotation

    there = {
        (float(t.xy[0]), t.get_text())  # the label's annotated point (s, 1)
        for t in ax.texts
        if isinstance(t, Annotation) and t.get_gid() == GRAPH_LABEL_GID
    }
    taken = [(m - half_mark, m + half_mark) for m in marks] + [extent(*p) for p in there]
    xt = ax.get_xaxis_transform()
    segments = graph_segments(ev)
    for k, (s, name) in enumerate(segments):
        if k + 1 < len(segments) and segments[k + 1][0] <= lo:
            continue  # over before the plotted range starts
        s = max(s, lo)
        a, b = extent(s, name)
        if s > hi or b > hi or (s, name) in there or any(a < y and x < b for x, y in taken):
            continue
        taken.append((a, b))
        ax.annotate(
            name,
            xy=(s, 1.0),
            xycoords=xt,
            xytext=(LABEL_OFFSET, 2),
            textcoords="offset points",
            ha="left",
            va="bottom",
            fontsize=GRAPH_LABEL_SIZE,
            color="0.35",
            gid=GRAPH_LABEL_GID,
        )


#: what a log axis's mathtext tick label is written with in plain text
_SUPERSCRIPT = str.maketrans("0123456789-−+", "⁰¹²³⁴⁵⁶⁷⁸⁹⁻⁻⁺")


def plain_tick(label: str, *, minus: str = "\u2212") -> str:
    """A log axis's mathtext tick label (``$\\mathdefault{2\\times10^{-3}}$``) as plain text
    (``2×10⁻³``): drawn without the mathtext parser and its layout, which cost a figure more
    than everything else in it. A label this does not know is returned as it is (mathtext
    still draws it)."""
    import re

    if not (len(label) > 1 and label[0] == label[-1] == "$"):
        return label
    inner = label[1:-1]
    if inner.startswith("\\mathdefault{") and inner.endswith("}"):
        inner = inner[len("\\mathdefault{") : -1]
    inner = inner.replace("\\times", "×")
    inner = re.sub(r"\^\{?([-+]?\d+)\}?", lambda m: m.group(1).translate(_SUPERSCRIPT), inner)
    if any(c in inner for c in "\\{}^_$"):
        return label
    return minus + inner[1:] if inner.startswith("-") else inner


def plain_log_ticks(axis: Any) -> None:
    """Label the log-scaled ``axis`` (``ax.xaxis``/``ax.yaxis``) as the log scale would, in plain
    text (:func:`plain_tick`): the same ticks and the same labels, without mathtext. Formatters
    other than the log scale's own (a user's) are left alone."""
    from matplotlib.ticker import LogFormatterSciNotation

    base = axis.get_transform().base
    for formatter, setter in (
        (axis.get_major_formatter(), axis.set_major_formatter),
        (axis.get_minor_formatter(), axis.set_minor_formatter),
    ):
        if type(formatter) is LogFormatterSciNotation:
            setter(
                _plain_log_formatter()(
                    base,
                    labelOnlyBase=formatter.labelOnlyBase,
                    minor_thresholds=formatter.minor_thresholds,
                )
            )


@functools.cache
def _plain_log_formatter() -> type:
    """The log scale's formatter with :func:`plain_tick` labels (a class made once, when
    matplotlib is first needed)."""
    import matplotlib as mpl
    from matplotlib.ticker import LogFormatterSciNotation

    class PlainLogFormatter(LogFormatterSciNotation):
        def __call__(self, x: float, pos: int | None = None) -> str:
            minus = "\u2212" if mpl.rcParams["axes.unicode_minus"] else "-"
            return plain_tick(super().__call__(x, pos), minus=minus)

    return PlainLogFormatter


def markers(t: Any) -> dict[str, Any]:
    """Dots on a line with few points (a run that diverged early), else nothing."""
    return {"marker": "o", "ms": 3.5} if len(t) < 30 else {}


def event_list(events: pd.DataFrame | None) -> list[tuple[float, str, str]]:
    if events is None or len(events) == 0:
        return []
    rows = zip(events["t"], events["kind"], events["detail"], strict=True)
    return sorted((float(t), str(k), "" if d is None else str(d)) for t, k, d in rows)


def empty_spans(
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


def finish(ax: Axes, title: str | None, *, legend: bool, note: str | None = None) -> None:
    for side in ("top", "right"):
        ax.spines[side].set_visible(False)
    ax.grid(True, which="major", color="0.92", lw=0.6)
    ax.set_axisbelow(True)
    if title:
        # y given: matplotlib then does not look for tick labels above the axes (there are
        # none) to lift the title over, which costs a tenth of drawing the figure
        ax.set_title(title, fontsize=10, loc="left", pad=TITLE_PAD, y=1.0)
    if legend:
        handles, labels = ax.get_legend_handles_labels()
        unique = dict(zip(labels, handles, strict=True))  # one entry per label (overlaid runs)
        if unique:
            # beside a figure's only axes; inside one of several (it would cover the next)
            alone = len(root_figure(ax).axes) == 1
            ax.legend(
                list(unique.values()),
                list(unique),
                loc="upper left" if alone else "best",
                bbox_to_anchor=(1.01, 1.0) if alone else None,
                frameon=not alone,
                fontsize=8.5,
                handlelength=1.8,
            )
    if note:
        ax.text(0.99, 0.98, note, transform=ax.transAxes, ha="right", va="top", fontsize=8)
