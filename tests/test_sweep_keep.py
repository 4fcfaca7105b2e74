"""A sweep that keeps its runs' tables (``keep = ["states"]``) and reads them back
(``fd.load_study``): the kept tables are the runs' own, bit for bit, beside their rows."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

import fwat_des as fd
from fwat_des.cli import main
from fwat_des.studies.study import make_study, scenario_of

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE1 = str(ROOT / "scenarios" / "paper_example1.toml")
SHORT = {"time.end": 4.05, "log.every": 50}


def test_kept_states_are_each_run_s_own_and_come_back_with_its_row(tmp_path):
    sc = fd.load_scenario(EXAMPLE1, SHORT, warn=False)
    grid = {"loss_rate": [0.0, 0.3]}
    out = tmp_path / "sweep"
    runs = fd.sweep(
        sc, grid, repeats=2, workers=2, keep=["states", "events"], out=out, progress=False
    )
    study = fd.load_study(out)
    assert study.runs.equals(runs)
    assert len(study.kept) == 4 and repr(study).endswith("4 runs: 4 ok; 4 kept)")
    plan = make_study(sc, grid, repeats=2).plan
    for run in plan:
        kept = study.result(run.run_id)
        alone = fd.simulate(scenario_of(make_study(sc, grid, repeats=2), run))
        assert kept.states.equals(alone.states) and kept.events.equals(alone.events)
        assert kept.messages.empty  # (not kept)
        row = runs.set_index("run_id").loc[run.run_id]
        assert kept.metrics["disagreement_at_tf"] == row["disagreement_at_tf"]
        assert kept.scenario.seed == row["seed"]
    fig = study.result(plan[0].run_id).plot("disagreement", reference=False)
    assert fig.axes
    with pytest.raises(KeyError, match="not kept"):
        fd.load_study(tmp_path / "sweep").result("nope")


def test_keep_is_checked(tmp_path):
    sc = fd.load_scenario(EXAMPLE1, SHORT, warn=False)
    with pytest.raises(fd.ScenarioError) as info:
        fd.sweep(sc, {"loss_rate": [0.0]}, repeats=1, keep=["state"], out=tmp_path / "s")
    assert info.value.errors == [("sweep.keep.0", "must be one of states, messages, events")]
    with pytest.raises(fd.ScenarioError, match="needs a sweep directory"):
        fd.sweep(sc, {"loss_rate": [0.0]}, repeats=1, keep=["states"], progress=False)
    with pytest.raises(FileNotFoundError, match="not a sweep directory"):
        fd.load_study(tmp_path)


def test_cli_keep_and_overwrite_a_sweep_that_kept_tables(tmp_path):
    (tmp_path / "base.toml").write_text(Path(EXAMPLE1).read_text())
    study = tmp_path / "study.toml"
    study.write_text(
        textwrap.dedent(
            """
            [sweep]
            base = "base.toml"
            repeats = 1
            keep = ["states"]
            grid = { "loss_rate" = [0.0, 0.2] }
            """
        )
    )
    out = tmp_path / "out"
    args = ["sweep", str(study), "--out", str(out), "--no-figures", "--workers", "1"]
    assert main([*args, "--keep", "messages"]) == 0
    first = fd.load_study(out)
    assert len(first.kept) == 2
    assert not first.result(first.kept[0]).messages.empty  # --keep adds to the study's keep
    # the kept directory is the sweep's own output: --overwrite replaces it
    assert main([*args, "--overwrite"]) == 0
    assert fd.load_study(out).result(first.kept[0]).messages.empty
