"""Results in a notebook: short reprs, the run directory round trip (simulate → save →
load_run → plot), the wide table, and runs overlaid on one axes."""

from __future__ import annotations

from pathlib import Path

import pytest

import fwat_des as fd

EXAMPLE1 = str(Path(__file__).resolve().parents[1] / "scenarios" / "paper_example1.toml")


@pytest.fixture(scope="module")
def run() -> fd.Result:
    return fd.simulate(fd.load_scenario(EXAMPLE1, {"time.end": 4.2}, warn=False))


def test_reprs_are_short_and_say_what_matters(run):
    text = repr(run)
    assert len(text) < 400 and "\n" not in text  # (it dumped 2 882 characters of tables)
    for part in ("status=ok", "law=fwat", "disagreement_at_tf=", "states 1684 rows"):
        assert part in text, text
    assert "<table>" in run._repr_html_() and "disagreement_at_tf" in run._repr_html_()
    sc_text = repr(run.scenario)
    assert len(sc_text.splitlines()) <= 12 and "protocol: fwat(eta = 3)" in sc_text
    assert "cycle G1 → G2 → G3 every 0.5 s" in sc_text
    assert "<table>" in run.scenario._repr_html_()


def test_save_and_load_run_round_trip(run, tmp_path):
    names = run.save(tmp_path / "r")
    assert {"states.parquet", "metrics.json", "scenario.toml", "states.png"} <= set(names)
    back = fd.load_run(tmp_path / "r")
    for table in ("states", "messages", "events"):
        assert getattr(back, table).equals(getattr(run, table)), table
    assert back.metrics == run.metrics
    assert back.scenario.model_copy(update={"provenance": None}) == run.scenario
    assert back.scenario.provenance["source"] == "fwat_des.Result.save"
    fig = back.plot("disagreement")  # the notebook round trip ends in a figure
    assert fig.axes and fig.axes[0].get_yscale() == "log"


def test_save_replaces_only_an_earlier_run(run, tmp_path):
    out = tmp_path / "r"
    run.save(out, figures=False)
    with pytest.raises(FileExistsError, match="overwrite=True"):
        run.save(out)
    run.save(out, overwrite=True)  # an earlier run's output: replaced
    (out / "notes.txt").write_text("mine")
    with pytest.raises(FileExistsError, match="it holds notes.txt, not written by fwat-des run"):
        run.save(out, overwrite=True)
    assert (out / "notes.txt").read_text() == "mine"
    with pytest.raises(FileNotFoundError, match="not a run directory"):
        fd.load_run(tmp_path)


def test_wide_is_time_by_agent(run):
    wide = run.wide("x")
    assert wide.shape == (run.states["t"].nunique(), 4)
    assert list(wide.columns) == [0, 1, 2, 3]
    row = run.states[run.states["t"] == wide.index[7]].sort_values("agent")["x"].to_numpy()
    assert (wide.iloc[7].to_numpy() == row).all()
    with pytest.raises(KeyError, match="no column 'v'"):
        run.wide("v")


def test_runs_overlaid_on_one_axes_get_their_own_colour_and_legend_entry(run):
    from matplotlib.figure import Figure

    other = fd.simulate(fd.load_scenario(EXAMPLE1, {"time.end": 4.2, "seed": 8}, warn=False))
    fig = Figure()
    left, right = fig.subplots(1, 2)
    run.plot("states", ax=left, label="seed 7")
    other.plot("states", ax=left, label="seed 8")
    labels = [t.get_text() for t in left.get_legend().get_texts()]
    assert labels.count("seed 7") == 1 and labels.count("seed 8") == 1
    assert labels.count("continuous time") == 1  # the overlay, drawn by default, once
    colours = {
        line.get_gid(): line.get_color()
        for line in left.lines
        if str(line.get_gid()).startswith("fwat-run-")
    }
    assert len(set(colours.values())) == 2  # one colour per run
    # one of several axes: the legend stays inside it (outside, it covered the next one)
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig).draw()
    renderer = fig.canvas.get_renderer()
    box = left.get_window_extent(renderer)
    assert left.get_legend().get_window_extent(renderer).x1 <= box.x1 + 1  # (1 px: rounding)
    run.plot("disagreement", ax=right, reference=False, color="k", label="seed 7")
    assert not [ln for ln in right.lines if ln.get_label() == "continuous time"]
