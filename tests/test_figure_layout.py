"""How a run's time figures are laid out and written: plain-text tick labels and marks (no
mathtext), and margins worked out from the texts at the axes' edges — every text inside the
figure, none over another, the legend beside the axes."""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd
import pytest
from matplotlib import mathtext
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.layout_engine import ConstrainedLayoutEngine
from matplotlib.ticker import LogFormatterSciNotation
from matplotlib.transforms import Bbox
from test_plotting import three_graph_run

from fwat_des.output import plotting
from fwat_des.output.figure_parts import plain_tick
from fwat_des.output.margins import MarginLayout


@pytest.fixture(scope="module")
def run():
    return three_graph_run(0.25, empty=[(0.5, 0.6)], name="layout")


@pytest.mark.parametrize(
    ("label", "plain"),
    [
        (r"$\mathdefault{10^{-12}}$", "10⁻¹²"),
        (r"$\mathdefault{10^{0}}$", "10⁰"),
        (r"$\mathdefault{10^{3}}$", "10³"),
        (r"$\mathdefault{2\times10^{-3}}$", "2×10⁻³"),
        (r"$\mathdefault{-10^{2}}$", "−10²"),  # a symlog axis's negative decade
        (r"$\mathdefault{0}$", "0"),
        ("", ""),  # an unlabelled minor tick
        ("0.5", "0.5"),  # not mathtext at all
        (r"$\mathdefault{10^{-0.50}}$", r"$\mathdefault{10^{-0.50}}$"),  # no superscript "."
        (r"$\alpha$", r"$\alpha$"),  # mathtext it does not know: left for mathtext to draw
    ],
)
def test_a_log_axis_label_is_written_in_plain_text(label, plain):
    assert plain_tick(label) == plain


def test_the_plain_labels_are_the_log_scales_own_labels_rewritten():
    """Each drawn tick label is what matplotlib's log formatter writes for that tick,
    rewritten: the same ticks, the same labelled ones."""
    states = pd.DataFrame(
        {"t": np.repeat([0.0, 1.0], 2), "agent": [0, 1] * 2, "x": [0.0, 1.0, 0.5, 0.5 + 1e-9]}
        | {"u": 0.0}
    )
    fig = plotting.plot_disagreement(states, pd.DataFrame(columns=["t", "kind", "detail"]), tf=1)
    fig.canvas.draw()
    axis = fig.axes[0].yaxis
    reference = LogFormatterSciNotation(10.0)
    reference.set_axis(axis)
    locs = axis.get_majorticklocs()
    expected = [plain_tick(s) for s in reference.format_ticks(locs)]
    assert [t.get_text() for t in axis.get_majorticklabels()] == expected
    assert any(s.startswith("10") for s in expected)


def test_a_runs_figures_use_no_mathtext(run, monkeypatch, tmp_path):
    """Mathtext's parser is what made these figures slow: drawing them must not call it."""

    def refuse(self, s, *args, **kwargs):
        raise AssertionError(f"mathtext parsed {s!r}")

    monkeypatch.setattr(mathtext.MathTextParser, "parse", refuse)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a glyph missing from the font warns
        paths = plotting.write_figures(tmp_path, run.states, run.events, tf=1.0, title="t")
    assert sorted(p.name for p in paths) == ["disagreement.png", "states.png"]


def drawn_texts(fig):
    """Renderer and every visible, non-empty text of the drawn figure."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    texts = [
        a
        for a in fig.findobj(match=lambda a: hasattr(a, "get_text") and hasattr(a, "get_fontsize"))
        if a.get_visible() and a.get_text()
    ]
    return renderer, texts


def frames(fig, renderer):
    ax = fig.axes[0]
    return ax.get_window_extent(renderer), Bbox.from_bounds(0, 0, *fig.canvas.get_width_height())


@pytest.mark.parametrize("kind", ["states", "disagreement"])
@pytest.mark.parametrize("scale", [1.0, 1e-7, 3e5])  # short, long and offset tick labels
def test_every_text_is_inside_the_figure_and_the_legend_beside_the_axes(run, kind, scale):
    states = run.states.assign(x=run.states["x"] * scale - (2.0 if scale > 1 else 0.0))
    fig = plotting.FIGURES["single"][kind](
        states, run.events, tf=1.0, title="a title of some length — fwat"
    )
    assert isinstance(fig.get_layout_engine(), MarginLayout)
    renderer, texts = drawn_texts(fig)
    axes_box, figure_box = frames(fig, renderer)
    # everything drawn (tick labels, titles, legend, marks) within the figure
    drawn = fig.get_tightbbox(renderer)  # inches
    inches = fig.bbox_inches
    tol = 0.5 / fig.dpi  # half a pixel
    assert inches.x0 - tol <= drawn.x0 and drawn.x1 <= inches.x1 + tol, (drawn, inches)
    assert inches.y0 - tol <= drawn.y0 and drawn.y1 <= inches.y1 + tol, (drawn, inches)
    ax = fig.axes[0]
    legend = ax.get_legend().get_window_extent(renderer)
    assert legend.x0 >= axes_box.x1 and not legend.overlaps(axes_box)
    # the axis labels clear of the tick labels, the title clear of the marks and labels
    ticks = [t.get_window_extent(renderer) for t in ax.yaxis.get_majorticklabels()]
    ylabel = ax.yaxis.label.get_window_extent(renderer)
    assert all(ylabel.x1 <= b.x0 for b in ticks if b.width)
    xticks = [t.get_window_extent(renderer) for t in ax.xaxis.get_majorticklabels()]
    xlabel = ax.xaxis.label.get_window_extent(renderer)
    assert all(xlabel.y1 <= b.y0 for b in xticks if b.width)
    above = [t.get_window_extent(renderer) for t in ax.texts if t.get_text()]
    [title] = [t for t in texts if t.get_text().startswith("a title")]
    assert all(not title.get_window_extent(renderer).overlaps(b) for b in above)
    # the axes take most of the figure: the margins are what the texts need, not more
    assert axes_box.width > 0.6 * figure_box.width and axes_box.height > 0.6 * figure_box.height


def test_a_figure_given_more_axes_is_laid_out_by_constrained_layout(run, monkeypatch):
    calls = []
    monkeypatch.setattr(ConstrainedLayoutEngine, "execute", lambda self, fig: calls.append(fig))
    fig = run.plot("states", reference=False)
    fig.canvas.draw()
    assert calls == []
    fig.add_axes((0.1, 0.1, 0.2, 0.2))  # a user's inset: the one-axes margins do not apply
    fig.canvas.draw()
    assert calls == [fig]


def test_the_margins_follow_the_texts(run):
    """Longer y tick labels widen the left margin by their extra width (within a pixel)."""
    lefts = []
    for scale in (1.0, 1e6):
        states = run.states.assign(x=run.states["x"] * scale + 1e7 * (scale > 1))
        fig = plotting.plot_states(states, run.events, tf=1.0)
        renderer, _ = drawn_texts(fig)
        ax = fig.axes[0]
        widest = max(t.get_window_extent(renderer).width for t in ax.yaxis.get_majorticklabels())
        lefts.append((ax.get_window_extent(renderer).x0, widest))
    (left_a, wide_a), (left_b, wide_b) = lefts
    assert wide_b > wide_a
    assert left_b - left_a == pytest.approx(wide_b - wide_a, abs=1.0)


def test_a_figure_too_small_for_its_texts_is_not_turned_inside_out():
    fig = Figure(figsize=(0.6, 0.5), layout=MarginLayout(top_pad=17.5))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.plot([0, 1], [0, 1])
    ax.set_title("a title", loc="left", y=1.0)
    ax.set_ylabel("y")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # constrained layout's "cannot fit" warning
        fig.canvas.draw()
    pos = ax.get_position()
    assert pos.width >= 0 and pos.height >= 0
