"""The layout of a run's time figures: margins worked out from the few texts at the edges of
its one axes, instead of matplotlib's constrained layout.

Constrained layout finds the margins from the drawn extent of every artist, twice per
figure — on this machine a third of what drawing one of these figures costs. The figures
drawn here have one axes with the same anatomy (tick labels and a label left and below,
titles and the marks above, perhaps a legend outside at the right), so the margins follow
from the sizes of those texts alone: measured with the renderer, as matplotlib measures
them when it draws (the measurements are cached and reused by the draw). Any other figure —
one a user has added axes or a colorbar to — is laid out by constrained layout.
"""

from __future__ import annotations

from typing import Any

from matplotlib.layout_engine import ConstrainedLayoutEngine, LayoutEngine

#: points of blank space at the figure's edges (constrained layout's own default)
EDGE_PAD = 3.0
#: points between the axes' right edge and an outside legend, as a fraction of the axes'
#: width (the ``bbox_to_anchor`` x of 1.01 the figures place it at)
LEGEND_GAP = 0.01


class MarginLayout(LayoutEngine):
    """Margins for a figure with one axes, from its tick labels, axis labels, titles and
    outside legend; ``top_pad``: points above the axes that its titles start at (the marks
    drawn between the axes and the titles)."""

    _adjust_compatible = True
    _colorbar_gridspec = False

    def __init__(self, *, top_pad: float, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.top_pad = top_pad

    def execute(self, fig: Any) -> None:
        axes = fig.get_axes()
        if len(axes) != 1:
            ConstrainedLayoutEngine().execute(fig)
            return
        ax = axes[0]
        renderer = fig._get_renderer()  # noqa: SLF001 (what constrained layout measures with)
        width, height = fig.get_size_inches() * 72.0
        # twice: the ticks (their labels' widths) depend on the axes' size they are fitted to
        for _ in range(2):
            left, bottom, right, top = margins(ax, renderer, fig.dpi / 72.0, self.top_pad)
            left, right = left / width, 1.0 - right / width
            bottom, top = bottom / height, 1.0 - top / height
            if not (left < right and bottom < top):  # too small a figure for its texts
                ConstrainedLayoutEngine().execute(fig)
                return
            fig.subplots_adjust(left=left, right=right, bottom=bottom, top=top)


def margins(ax: Any, renderer: Any, px_per_pt: float, top_pad: float) -> tuple[float, ...]:
    """Left, bottom, right and top margins (points) that ``ax``'s texts need."""

    def size(texts: Any) -> tuple[float, float]:
        """Width and height (points) of the largest of ``texts`` that is drawn."""
        boxes = [t.get_window_extent(renderer) for t in texts if t.get_visible() and t.get_text()]
        if not boxes:
            return 0.0, 0.0
        return max(b.width for b in boxes) / px_per_pt, max(b.height for b in boxes) / px_per_pt

    def tick_room(axis: Any, which: str, labels: list[Any]) -> float:
        """Points from the axes' edge to the far side of ``axis``'s drawn tick ``labels``."""
        w, h = size(labels)
        if not w:
            return 0.0
        ticks = axis.get_major_ticks()
        tick = ticks[0] if ticks else None
        out = (tick.get_tick_padding() + tick.get_pad()) if tick is not None else 7.0
        return out + (w if which == "y" else h)

    def label_room(axis: Any, which: str) -> float:
        w, h = size([axis.label])
        extent = w if which == "y" else h  # the y label is turned 90°
        return extent + axis.labelpad if extent else 0.0

    x_labels = drawn_labels(ax.xaxis)
    left = EDGE_PAD + tick_room(ax.yaxis, "y", drawn_labels(ax.yaxis)) + label_room(ax.yaxis, "y")
    bottom = EDGE_PAD + tick_room(ax.xaxis, "x", x_labels) + label_room(ax.xaxis, "x")

    # the three titles (centre, left, right): matplotlib has a getter for their strings only
    titles = [ax.title, getattr(ax, "_left_title", ax.title), getattr(ax, "_right_title", ax.title)]
    title_h = size(titles)[1]
    offset_h = size([ax.yaxis.get_offset_text()])[1]
    top = EDGE_PAD + max(top_pad + title_h if title_h else top_pad, offset_h + 3.0)

    # the right edge: an outside legend, else half an x tick label (the last is centred on
    # it; the widest is taken)
    right = EDGE_PAD + 0.5 * size(x_labels)[0]
    legend = ax.get_legend()
    if legend is not None and legend.get_visible() and outside(legend):
        axes_w = ax.get_position().width * ax.figure.get_figwidth() * 72.0
        box = legend.get_window_extent(renderer)
        # the legend's frame starts borderaxespad (in font sizes) beyond its anchor
        gap = LEGEND_GAP * axes_w + legend.borderaxespad * legend.prop.get_size_in_points()
        right = max(right, EDGE_PAD + box.width / px_per_pt + gap)
    return left, bottom, right, top


def drawn_labels(axis: Any) -> list[Any]:
    """The labels of ``axis``'s major and minor ticks inside its view interval: the ones
    drawn (the locators give a tick beyond either end too, whose label is not)."""
    axis.get_majorticklabels(), axis.get_minorticklabels()  # (they update the ticks)
    transform = axis.get_transform()
    lo, hi = sorted(transform.transform(axis.get_view_interval()))
    slack = 1e-10 * (hi - lo)
    out = []
    for tick in [*axis.get_major_ticks(), *axis.get_minor_ticks()]:
        loc = transform.transform(tick.get_loc())
        if lo - slack <= loc <= hi + slack:
            out.append(tick.label1)
    return out


def outside(legend: Any) -> bool:
    """Whether ``legend`` is anchored beyond the axes' right edge."""
    anchor = legend.get_bbox_to_anchor()
    axes_box = legend.axes.bbox
    return bool(anchor.x0 >= axes_box.x1 - 0.5)
