"""The texts on a run's time figures: each switch line names the graph that starts there
(thinned where switches are dense), and "diverged at" sits above the axes, where no curve
is. Positions are checked on the drawn figure, with the renderer's own text extents."""

from __future__ import annotations

import itertools

import numpy as np
import pandas as pd
import pytest
from matplotlib.transforms import Bbox
from test_plotting import three_graph_run  # the figures tests' scenario

from fwat_des.output import plotting
from fwat_des.output.figure_parts import (
    GRAPH_LABEL_GID,
    MAX_SWITCH_LINES,
    event_list,
    graph_segments,
    mark_texts,
)


def run(cycle_period: float, empty=()):
    """Three graphs in turn every ``cycle_period`` s, t in [0, 1.2], tf = 1."""
    return three_graph_run(cycle_period, empty)


def drawn(fig):
    """The figure drawn (so that every text has its final place) and its renderer."""
    fig.canvas.draw()
    return fig.canvas.get_renderer()


def graph_label_texts(ax):
    return [t for t in ax.texts if t.get_gid() == GRAPH_LABEL_GID]


def mark_box(ax, renderer, sub="f"):
    """The box around the mark t_sub (its t and its subscript, two texts)."""
    texts = mark_texts(ax, sub)
    assert [t.get_text() for t in texts] == ["t", sub]
    return Bbox.union([t.get_window_extent(renderer) for t in texts])


def texts_of(fig, predicate):
    """Every non-empty text of the figure (titles included) whose string passes."""
    return [
        a
        for a in fig.findobj(match=lambda a: hasattr(a, "get_text") and hasattr(a, "get_fontsize"))
        if a.get_text() and predicate(a.get_text())
    ]


def assert_apart(boxes):
    """No two of the boxes (display units) overlap."""
    for a, b in itertools.combinations(boxes, 2):
        assert not a.overlaps(b), (a, b)


def test_the_graph_that_starts_is_named_at_each_switch():
    res = run(0.25, empty=[(0.5, 0.6)])
    # the segments: G1 from 0, G2 at 0.25, the empty interval at 0.5 (G3's switch falls in
    # it), G3 again where it ends, then G1 and G2 (the last at tf = 1)
    events = event_list(res.events)
    assert graph_segments(events) == [
        (0.0, "G1"),
        (0.25, "G2"),
        (0.5, "empty"),
        (0.6, "G3"),
        (0.75, "G1"),
        (1.0, "G2"),
    ]
    for kind in ("states", "disagreement"):
        fig = res.plot(kind, reference=False)
        ax = fig.axes[0]
        labels = graph_label_texts(ax)
        got = [(t.xy[0], t.get_text()) for t in labels]
        assert got[:3] == [(0.0, "G1"), (0.25, "G2"), (0.5, "empty")]
        assert set(got) <= set(graph_segments(events))  # the others may be thinned out
        renderer = drawn(fig)
        boxes = [t.get_window_extent(renderer) for t in labels]
        tf_box = mark_box(ax, renderer)
        assert_apart([*boxes, tf_box])
        frame = ax.get_window_extent(renderer)
        for box in boxes:  # in the top margin, within the axes' width
            assert box.y0 >= frame.y1 and frame.x0 <= box.x0 and box.x1 <= frame.x1 + 1


def test_dense_switches_get_a_label_every_so_often_none_overlapping():
    res = run(0.01)  # 119 switches over 1.2 s: their labels cannot all fit
    switches = int((res.events["kind"] == "switch").sum())
    assert 100 < switches <= MAX_SWITCH_LINES
    fig = res.plot("states", reference=False)
    ax = fig.axes[0]
    labels = graph_label_texts(ax)
    assert 5 <= len(labels) < switches / 4
    renderer = drawn(fig)
    assert_apart([t.get_window_extent(renderer) for t in labels])


def test_without_a_start_event_the_first_switch_names_the_first_graph():
    events = [(0.5, "switch", "A -> B"), (0.8, "switch", "B -> A")]
    assert graph_segments(events) == [(float("-inf"), "A"), (0.5, "B"), (0.8, "A")]


def test_too_many_switches_to_draw_get_no_labels():
    times = np.linspace(0.0, 1.0, 50)
    states = pd.DataFrame({"t": times, "agent": 0, "x": 1.0 - times, "u": 0.0})
    t = np.linspace(0.001, 0.999, MAX_SWITCH_LINES + 1)
    events = pd.DataFrame({"t": t, "kind": "switch", "detail": "A -> B"})
    fig = plotting.plot_states(states, events, tf=1.0)
    assert graph_label_texts(fig.axes[0]) == []


@pytest.mark.parametrize("kind", ["states", "disagreement"])
@pytest.mark.parametrize("when", [0.1, 0.9])  # the old label sat beside the line, mid-height
def test_diverged_at_is_above_the_axes_clear_of_every_curve(kind, when):
    times = np.linspace(0.0, when, 40)
    n = 4
    # curves over the whole height of the axes, up to the divergence
    values = np.outer(np.cos(6 * times), np.linspace(-1.0, 1.0, n)) + np.linspace(0, 1, n)
    states = pd.DataFrame(
        {
            "t": np.repeat(times, n),
            "agent": np.tile(np.arange(n), len(times)),
            "x": values.reshape(-1),
            "u": 0.0,
        }
    )
    events = pd.DataFrame(
        {"t": [0.0, when], "kind": ["start", "diverged"], "detail": ["G1", "agent 0: u = inf"]}
    )
    fig = plotting.FIGURES["single"][kind](states, events, tf=1.0, title="a long-ish title")
    ax = fig.axes[0]
    [text] = texts_of(fig, lambda s: s.startswith("diverged at t = "))
    assert text.get_text() == f"diverged at t = {when:.4g} s"
    renderer = drawn(fig)
    box = text.get_window_extent(renderer)
    frame = ax.get_window_extent(renderer)
    # curves are clipped to the axes: a text wholly above the axes' top cannot cover one
    assert box.y0 >= frame.y1
    [title] = texts_of(fig, lambda s: s == "a long-ish title")
    others = [title, *graph_label_texts(ax)]
    boxes = [t.get_window_extent(renderer) for t in others]
    assert_apart([box, mark_box(ax, renderer), *boxes])


def test_runs_overlaid_on_one_axes_are_labelled_once():
    res = run(0.25)
    fig = res.plot("states", reference=False, label="first")
    ax = fig.axes[0]
    once = sorted((t.xy[0], t.get_text()) for t in graph_label_texts(ax))
    res.plot("states", ax=ax, reference=False, label="second")
    assert sorted((t.xy[0], t.get_text()) for t in graph_label_texts(ax)) == once


def test_a_table_that_starts_late_names_the_graph_then_in_force():
    times = np.linspace(0.6, 1.0, 50)
    states = pd.DataFrame({"t": times, "agent": 0, "x": 1.0 - times, "u": 0.0})
    events = pd.DataFrame(
        {"t": [0.0, 0.25, 0.5, 0.8], "kind": ["start", "switch", "switch", "switch"]}
        | {"detail": ["G1", "G1 -> G2", "G2 -> G3", "G3 -> G1"]}
    )
    fig = plotting.plot_states(states, events, tf=1.0)
    got = [(t.xy[0], t.get_text()) for t in graph_label_texts(fig.axes[0])]
    assert got == [(0.6, "G3"), (0.8, "G1")]  # G3 since 0.5, at the left edge
