"""Figures (fwat_des.output.plotting): functions of the tables, dispatch on the state columns."""

from __future__ import annotations

import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import fwat_des
import fwat_des.output.metrics
from fwat_des.output import formation_figures, plotting
from fwat_des.output.figure_parts import empty_spans, mark_texts

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def result():
    """Example-1 graphs on a short horizon, with an empty interval: switches, shading, tf."""
    res = three_graph_run(0.25, empty=[(0.5, 0.6)], name="plot-test")
    assert res.metrics["status"] == "ok"
    return res


def three_graph_run(cycle_period: float, empty=(), name: str = "labels"):
    """Example 1's three graphs in turn every ``cycle_period`` s, t in [0, 1.2], tf = 1,
    with the ``empty`` intervals."""
    sc = fwat_des.load_scenario(
        {
            "name": name,
            "seed": 5,
            "time": {"tf": 1.0, "end": 1.2},
            "agents": {"n": 4, "x0": {"uniform": [0.0, 1.0]}},
            "protocol": {"law": "fwat", "eta": 3.0},
            "sampling": {"period": 2e-3},
            "topology": {
                "graphs": {
                    "G1": {"edges": [[0, 1], [0, 3], [2, 1]]},
                    "G2": {"edges": [[0, 3], [2, 1], [2, 3]]},
                    "G3": {"edges": [[1, 0], [0, 3], [3, 2]]},
                },
                "cycle": {"period": cycle_period, "order": ["G1", "G2", "G3"]},
                "empty_intervals": [list(e) for e in empty],
            },
        },
        warn=False,
    )
    return fwat_des.simulate(sc)


def _states(values: np.ndarray, times: np.ndarray) -> pd.DataFrame:
    """A long states table from an array (times × agents)."""
    n = values.shape[1]
    return pd.DataFrame(
        {
            "t": np.repeat(times, n),
            "agent": np.tile(np.arange(n), len(times)),
            "x": values.reshape(-1),
            "u": 0.0,
        }
    )


NO_EVENTS = pd.DataFrame({"t": [], "kind": [], "detail": []})


def test_plot_states_draws_each_agent_and_the_markings(result):
    fig = plotting.plot_states(result.states, result.events, tf=1.0)
    ax = fig.axes[0]
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels[:4] == ["agent 0", "agent 1", "agent 2", "agent 3"]
    assert "graph switch" in labels and "no edges" in labels
    # one line per agent, each spanning the whole log
    agent_lines = [ln for ln in ax.get_lines() if ln.get_label().startswith("agent")]
    assert len(agent_lines) == 4
    assert agent_lines[0].get_xdata()[-1] == pytest.approx(1.2)
    # tf: a dashed vertical line at 1.0, labelled t_f
    dashed = [ln for ln in ax.get_lines() if ln.get_linestyle() == "--"]
    assert any(np.allclose(ln.get_xdata(), 1.0) for ln in dashed)
    assert [t.get_text() for t in mark_texts(ax, "f")] == ["t", "f"]
    # the empty interval [0.5, 0.6) is shaded
    spans = [p for p in ax.patches if p.get_label() == "no edges"]
    assert len(spans) == 1
    # (a Rectangle from matplotlib 3.9 on, a Polygon before: read its extent either way)
    box = spans[0].get_path().get_extents(spans[0].get_patch_transform())
    assert box.x0 == pytest.approx(0.5) and box.width == pytest.approx(0.1)
    # switches at 0.25, 0.5, ...: one collection of vertical lines
    switches = [c for c in ax.collections if c.get_label() == "graph switch"]
    assert len(switches) == 1 and len(switches[0].get_segments()) >= 4


def test_plot_disagreement_is_on_a_log_axis(result):
    fig = plotting.plot_disagreement(result.states, result.events, tf=1.0)
    ax = fig.axes[0]
    assert ax.get_yscale() == "log"
    line = ax.get_lines()[0]
    spread = fwat_des.output.metrics.disagreement(result.states)
    np.testing.assert_allclose(line.get_ydata(), spread.to_numpy())


def test_plot_disagreement_handles_zeros_without_warnings():
    times = np.linspace(0.0, 1.0, 11)
    values = np.zeros((11, 3))
    values[:5] = np.linspace(1.0, 0.1, 5)[:, None] * np.array([0.0, 0.5, 1.0])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # (matplotlib < 3.11 calls pyparsing ≥ 3.3 by its deprecated names: not ours)
        warnings.filterwarnings("ignore", category=DeprecationWarning, module="pyparsing")
        warnings.filterwarnings("ignore", category=DeprecationWarning, module="matplotlib")
        fig = plotting.plot_disagreement(_states(values, times), NO_EVENTS, tf=1.0)
        fig.canvas.draw()
        ax = fig.axes[0]
        y = ax.get_lines()[0].get_ydata()
        assert np.all(y > 0)  # zeros drawn at the round-off floor
        assert "below round-off (drawn here)" in [t.get_text() for t in ax.get_legend().get_texts()]
        # zero throughout: said so, no line
        flat = _states(np.full((11, 3), 0.25), times)
        fig = plotting.plot_disagreement(flat, NO_EVENTS, tf=1.0)
        fig.canvas.draw()
        assert any("0 throughout" in t.get_text() for t in fig.axes[0].texts)


def test_plot_into_a_given_axes(result):
    from matplotlib.figure import Figure

    fig = Figure()
    left, right = fig.subplots(1, 2)
    assert plotting.plot_states(result.states, result.events, tf=1.0, ax=left) is fig
    assert plotting.plot_disagreement(result.states, result.events, tf=1.0, ax=right) is fig
    assert left.get_lines() and right.get_lines()


def test_plot_into_a_subfigure_returns_the_figure_that_holds_it(result):
    """A figure function returns a Figure (what ``savefig`` needs), also for the axes of a
    subfigure: the root figure, not the SubFigure."""
    from matplotlib.figure import Figure

    fig = Figure()
    top, bottom = fig.subfigures(2, 1)
    ax = top.subplots()
    out = plotting.plot_states(result.states, result.events, tf=1.0, ax=ax)
    assert out is fig and isinstance(out, Figure)
    assert ax.get_lines()


def test_result_plot_dispatches_on_kind(result):
    fig = result.plot()
    assert fig.axes[0].get_ylabel() == "xᵢ(t)"
    assert fig.axes[0].get_yscale() == "linear"
    assert result.plot("disagreement").axes[0].get_yscale() == "log"
    with pytest.raises(ValueError, match="no figure 'phase'"):
        result.plot("phase")


def test_write_figures_writes_pngs(result, tmp_path):
    paths = plotting.write_figures(tmp_path, result.states, result.events, tf=1.0, title="t")
    assert [p.name for p in paths] == ["states.png", "disagreement.png"]
    for p in paths:
        data = p.read_bytes()
        assert data.startswith(PNG_SIGNATURE) and len(data) > 5_000


def test_dynamics_of_reads_the_state_columns():
    assert plotting.dynamics_of(pd.DataFrame(columns=["t", "agent", "x", "u"])) == "single"
    assert plotting.dynamics_of(pd.DataFrame(columns=["t", "agent", "x", "v", "u"])) == "double"
    uni = ["t", "agent", "px", "py", "theta", "hx", "hy", "speed", "omega", "ux", "uy"]
    assert plotting.dynamics_of(pd.DataFrame(columns=uni)) == "unicycle"
    with pytest.raises(ValueError):
        plotting.dynamics_of(pd.DataFrame(columns=["t", "agent"]))


def test_second_order_figures_are_written(tmp_path):
    """Double integrators: the paper's Fig. 4 panels; formations: Fig. 6 and the GIF."""
    from pathlib import Path

    import fwat_des as fd

    root = Path(__file__).resolve().parents[1] / "scenarios"
    short = {"time.end": 1.0, "sampling.period": 1e-2, "log.every": 1}
    for name, expected in (
        ("paper_example2.toml", ["tracking", "velocity", "states", "disagreement"]),
        ("paper_formation.toml", ["trajectories", "displacement_error", "tracking"]),
    ):
        sc = fd.load_scenario(root / name, short, warn=False)  # (end before tf: meant here)
        res = fd.simulate(sc)
        out = tmp_path / name
        out.mkdir()
        paths = plotting.write_figures(out, res.states, res.events, tf=sc.time.tf, scenario=sc)
        stems = [p.stem for p in paths if p.suffix == ".png"]
        assert stems == expected
        for p in paths:
            assert p.stat().st_size > 5000
        if sc.agents.dynamics == "unicycle":
            from PIL import Image

            gif = out / "formation.gif"
            assert gif in paths
            assert Image.open(gif).n_frames > 10


def test_the_animations_frames_are_those_of_a_full_draw(tmp_path):
    """Each frame is the background drawn once with the moving artists drawn over it: the
    same pixels as drawing the whole figure for that frame."""
    from pathlib import Path

    import fwat_des as fd

    root = Path(__file__).resolve().parents[1] / "scenarios"
    short = {"time.end": 1.0, "sampling.period": 1e-2, "log.every": 1}
    sc = fd.load_scenario(root / "paper_formation.toml", short, warn=False)
    res = fd.simulate(sc)
    fast = formation_figures.animation_frames(res.states, scenario=sc, frames=8)
    full = formation_figures.animation_frames(res.states, scenario=sc, frames=8, blit=False)
    assert len(fast) == len(full) == 8
    for a, b in zip(fast, full, strict=True):
        assert a.tobytes() == b.tobytes()
    assert len({im.tobytes() for im in fast}) == 8  # (the robots do move)


def test_a_large_formations_legend_names_no_robot():
    """Past MAX_LEGEND_AGENTS robots the paths' legend would list every one (and run off the
    figure): it keeps the shape's and the body's entries and notes the robots' count."""
    from fwat_des.output.figure_parts import MAX_LEGEND_AGENTS

    def legend_and_notes(n: int):
        rows = [
            {"t": t, "agent": i, "px": i + t, "py": t, "theta": 0.0, "hx": i + t + 0.1, "hy": t}
            for t in (0.0, 1.0)
            for i in range(n)
        ]
        fig = formation_figures.plot_trajectories(pd.DataFrame(rows), pd.DataFrame(), tf=1.0)
        ax = fig.axes[0]
        return [t.get_text() for t in ax.get_legend().get_texts()], [x.get_text() for x in ax.texts]

    labels, notes = legend_and_notes(MAX_LEGEND_AGENTS)
    assert labels[:2] == ["robot 0", "robot 1"] and len(labels) == MAX_LEGEND_AGENTS + 2
    assert notes == []
    labels, notes = legend_and_notes(MAX_LEGEND_AGENTS + 1)
    assert labels == ["desired shape h*", "body centre"]
    assert notes == [f"{MAX_LEGEND_AGENTS + 1} robots"]


def test_formation_error_is_zero_on_the_target_shape():
    offsets = [[0.0, 0.0], [1.0, 0.0], [1.0, -1.0], [0.0, -1.0]]
    shift = np.array([2.0, 3.0])
    rows = [
        {"t": t, "agent": i, "hx": o[0] + shift[0] + (1 - t) * i, "hy": o[1] + shift[1]}
        for t in (0.0, 1.0)
        for i, o in enumerate(offsets)
    ]
    import fwat_des as fd

    sc = fd.load_scenario(
        {
            "time": {"tf": 1.0},
            "agents": {
                "n": 4,
                "dynamics": "unicycle",
                "position0": [[0, 0]] * 4,
                "heading0": [0.0] * 4,
                "offsets": offsets,
            },
            "protocol": {"law": "fwat-double", "eta": 2.0, "eta2": 2.0, "t1": 0.5},
            "sampling": {"period": 0.1},
            "topology": {"graphs": {"r": {"generator": "cycle"}}, "schedule": [[0.0, "r"]]},
        },
        warn=False,
    )
    err = formation_figures.formation_error(pd.DataFrame(rows), sc)
    assert err.loc[1.0] == pytest.approx(0.0, abs=1e-15)
    # at t = 0 agent i is displaced by i along x: Σ_{i<j} |j − i| = 1+2+3+1+2+1 = 10
    assert err.loc[0.0] == pytest.approx(10.0)


def test_formation_error_sums_every_pairs_distance():
    """Against the sum written out pair by pair (math.hypot, in order): the two differ only
    by rounding, each of the 21 distances and additions within an ulp or two — 1e-13 is a
    hundred times that bound (21 · 2.2e-16 ≈ 5e-15) relative to the sum."""
    import math

    rng = np.random.default_rng(4)
    n, times = 7, (0.0, 0.5, 1.0)
    hx, hy = rng.uniform(-3, 3, (len(times), n)), rng.uniform(-3, 3, (len(times), n))
    rows = [
        {"t": t, "agent": i, "hx": hx[r, i], "hy": hy[r, i]}
        for r, t in enumerate(times)
        for i in range(n)
    ]
    err = formation_figures.formation_error(pd.DataFrame(rows))
    for r, t in enumerate(times):
        want = 0.0
        for i in range(n):
            for j in range(i + 1, n):
                want += math.hypot(hx[r, j] - hx[r, i], hy[r, j] - hy[r, i])
        assert err.loc[t] == pytest.approx(want, rel=1e-13, abs=0.0)


def test_many_agents_use_a_colormap_and_no_legend():
    times = np.linspace(0.0, 1.0, 50)
    values = np.outer(1.0 - times, np.linspace(0.0, 1.0, 25))
    fig = plotting.plot_states(_states(values, times), NO_EVENTS, tf=1.0)
    ax = fig.axes[0]
    [agents] = ax.collections[-1:]  # one LineCollection, one artist whatever the agents
    assert len(agents.get_segments()) == 25 and len(set(map(tuple, agents.get_colors()))) == 25
    assert len(ax.get_lines()) == 1  # tf
    assert ax.get_legend() is None
    assert any(t.get_text() == "25 agents" for t in ax.texts)


def test_diverged_run_is_marked():
    times = np.array([0.0, 0.01])
    values = np.array([[0.0, 1.0], [0.5, 0.6]])
    events = pd.DataFrame({"t": [0.02], "kind": ["diverged"], "detail": ["agent 0: u = inf"]})
    fig = plotting.plot_states(_states(values, times), events, tf=1.0)
    ax = fig.axes[0]
    assert "diverged" in [t.get_text() for t in ax.get_legend().get_texts()]
    assert ax.get_title("right").startswith("diverged at t = 0.02")  # above the axes
    assert ax.get_xlim()[1] == pytest.approx(1.0)  # tf still shown


def test_empty_spans_pairs_and_clips():
    ev = [(0.2, "empty_start", ""), (0.4, "empty_end", ""), (0.9, "empty_start", "")]
    assert empty_spans(ev, 0.0, 1.0) == [(0.2, 0.4), (0.9, 1.0)]
    assert empty_spans([(0.3, "empty_end", "")], 0.0, 1.0) == [(0.0, 0.3)]


def test_matplotlib_is_loaded_only_when_plotting(tmp_path):
    root = str(Path(fwat_des.__file__).resolve().parents[1])
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH")) if p)
    code = (
        "import sys, numpy as np, pandas as pd\n"
        "import fwat_des, fwat_des.output.plotting as p, fwat_des.output.results\n"
        "import fwat_des.engine.simulation, fwat_des.output.metrics\n"
        "assert 'matplotlib' not in sys.modules\n"
        "s = pd.DataFrame({'t': [0.0, 0.0, 1.0, 1.0], 'agent': [0, 1, 0, 1],\n"
        "                  'x': [0.0, 1.0, 0.5, 0.5], 'u': 0.0})\n"
        "e = pd.DataFrame({'t': [], 'kind': [], 'detail': []})\n"
        f"p.write_figures({str(tmp_path)!r}, s, e, tf=1.0)\n"
        "assert 'matplotlib' in sys.modules and 'matplotlib.pyplot' not in sys.modules\n"
        "print('ok')\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env=env,
        timeout=60,
        check=False,
    )
    assert proc.stdout.strip() == "ok", proc.stderr
    assert (tmp_path / "states.png").is_file()
