"""Study files: validation before anything runs, derived axes and cases, the CLI
verb, figures and the shipped studies."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest
import tomli_w
from test_sweep import BASE

import fwat_des as fd
from fwat_des.cli import main
from fwat_des.studies.figures import plot_heatmap, plot_lines
from fwat_des.studies.study import load_study, make_study, run_scenario_dict
from fwat_des.studies.summary import summary_markdown

STUDIES = Path(__file__).resolve().parents[1] / "scenarios" / "studies"
PNG = b"\x89PNG\r\n\x1a\n"


def write(tmp_path: Path, sweep: dict, name: str = "study.toml") -> Path:
    (tmp_path / "base.toml").write_text(tomli_w.dumps(BASE))
    path = tmp_path / name
    path.write_text(tomli_w.dumps({"sweep": {"base": "base.toml", **sweep}}))
    return path


def errors_of(tmp_path: Path, sweep: dict) -> list[tuple[str, str]]:
    with pytest.raises(fd.ScenarioError) as info:
        load_study(write(tmp_path, sweep))
    return info.value.errors


# --------------------------------------------------------------------------------------
# bad study files


def test_unknown_axis_path_is_named(tmp_path):
    """The same problem at every value of the axis is said once, an unknown key first (the
    follow-on ``required`` of a model's table after it)."""
    errors = errors_of(tmp_path, {"grid": {"network.delay.vale": [0.0, 0.1]}})
    assert errors[0] == (
        'sweep.grid."network.delay.vale"[0, 1]',
        "network.delay.vale: unknown key; did you mean 'value'?",
    )
    typo = [
        {"model": "uniform", "low": 0.0, "hihg": 0.001},
        {"model": "uniform", "low": 0.0, "hihg": 0.002},
    ]
    errors = errors_of(tmp_path, {"grid": {"network.delay": typo, "loss_rate": [0.0, 0.1]}})
    assert errors == [
        (
            'sweep.grid."network.delay"[0, 1]',
            "network.delay.hihg: unknown key; did you mean 'high'?",
        ),
        ('sweep.grid."network.delay"[0, 1]', "network.delay.high: required by model 'uniform'"),
    ]


def test_empty_axis_is_named(tmp_path):
    errors = errors_of(tmp_path, {"grid": {"protocol.eta": []}})
    assert errors == [('sweep.grid."protocol.eta"', "empty axis: give at least one value")]


def test_invalid_value_at_one_grid_point_names_axis_and_value(tmp_path):
    errors = errors_of(tmp_path, {"grid": {"network.loss.p": [0.0, 0.1, 1.5]}})
    assert errors == [('sweep.grid."network.loss.p"[2] = 1.5', "network.loss.p: must be ≤ 1")]


def test_every_problem_at_once(tmp_path):
    errors = errors_of(
        tmp_path,
        {
            "repeats": 0,
            "typo": 1,
            "grid": {
                "network.loss.p": [0.1, 1.5],
                "protocol.law": ["fwat", "nope"],
                "seed": [1, 2],
                "agents.x0": [],
            },
        },
    )
    paths = [p for p, _ in errors]
    assert "sweep.typo" in paths and "sweep.repeats" in paths
    assert 'sweep.grid."network.loss.p"[1] = 1.5' in paths
    assert 'sweep.grid."protocol.law"[1] = "nope"' in paths
    assert "sweep.grid.seed" in paths and 'sweep.grid."agents.x0"' in paths


def test_combination_error_names_the_grid_point(tmp_path):
    # t0 and tf are each fine, but not together: no single axis is to blame
    errors = errors_of(tmp_path, {"grid": {"time.t0": [0.0, 2.0], "time.tf": [1.0, 3.0]}})
    assert len(errors) == 1
    path, message = errors[0]
    assert path.startswith("sweep.grid[")
    assert '"time.t0" = 2.0' in path and '"time.tf" = 1.0' in path


def test_bad_base_and_unknown_keys(tmp_path):
    (tmp_path / "s.toml").write_text('[sweep]\nbase = "missing.toml"\n[other]\n')
    with pytest.raises(fd.ScenarioError) as info:
        load_study(tmp_path / "s.toml")
    assert ("other", "unknown key (a study file has one table, [sweep])") in info.value.errors
    assert any(p.startswith("sweep.base") and m == "no such file" for p, m in info.value.errors)


def test_bad_figure_and_measure_specs(tmp_path):
    errors = errors_of(
        tmp_path,
        {
            "grid": {"protocol.eta": [3.0, 4.0]},
            "measures": ["nope"],
            "figures": [
                {"kind": "heatmap", "metric": "disagreement_at_tf", "x": "protocol.eta", "y": "zzz"}
            ],
            "common_seed": ["zzz"],
        },
    )
    paths = [p for p, _ in errors]
    assert {"sweep.measures.0", "sweep.figures.0.y", "sweep.common_seed.0"} <= set(paths)


def test_cli_bad_study_exits_2_and_writes_nothing(tmp_path, capsys):
    study = write(tmp_path, {"grid": {"network.loss.p": [0.0, 1.5], "network.delay.vale": [1.0]}})
    out = tmp_path / "out"
    assert main(["sweep", str(study), "--out", str(out)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert 'sweep.grid."network.loss.p"[1] = 1.5: network.loss.p: must be ≤ 1' in err
    assert (
        'sweep.grid."network.delay.vale"[0] = 1.0: network.delay.vale: unknown key; '
        "did you mean 'value'?"
    ) in err
    assert not out.exists()


# --------------------------------------------------------------------------------------
# derived axes and cases


def test_gilbert_elliott_loss_rate_matches_bernoulli():
    study = make_study(
        BASE,
        {"loss_rate": [0.0, 0.3], "loss_model": ["bernoulli", "gilbert_elliott"]},
        repeats=1,
    )
    losses = [run_scenario_dict(study, r)["network"]["loss"] for r in study.plan]
    assert losses[1] == {
        "model": "gilbert_elliott",
        "p_gb": 0.0,
        "p_bg": 0.25,
        "loss_good": 0.0,
        "loss_bad": 1.0,
    }
    ge = losses[3]
    assert ge["p_gb"] / (ge["p_gb"] + ge["p_bg"]) == pytest.approx(0.3)
    assert losses[2] == {"model": "bernoulli", "p": 0.3}


def test_empty_interval_axes_and_cases():
    study = make_study(
        BASE,
        {"empty_start": [0.5], "empty_length": [0.0, 0.25]},
        cases={
            "guard": [
                {"label": "none"},
                {"label": "capped", "set": {"protocol.guard.gain_cap": 20.0}},
            ]
        },
        repeats=1,
    )
    dicts = [run_scenario_dict(study, r) for r in study.plan]
    assert [d["topology"]["empty_intervals"] for d in dicts] == [
        [],
        [],
        [[0.5, 0.75]],
        [[0.5, 0.75]],
    ]
    assert [r.columns["guard"] for r in study.plan] == ["none", "capped", "none", "capped"]
    assert dicts[1]["protocol"]["guard"]["gain_cap"] == 20.0


def test_derived_axis_values_are_checked():
    with pytest.raises(fd.ScenarioError) as info:
        make_study(BASE, {"loss_rate": [0.2, 1.5], "empty_length": [1.0]}, repeats=1)
    paths = [p for p, _ in info.value.errors]
    assert "sweep.grid.loss_rate[1] = 1.5" in paths
    assert any("needs the axis 'empty_start'" in m for _, m in info.value.errors)


# --------------------------------------------------------------------------------------
# the CLI verb, figures and tables


def test_cli_sweep_writes_table_figures_and_summary(tmp_path, capsys):
    study = write(
        tmp_path,
        {
            "name": "tiny",
            "repeats": 2,
            "grid": {"network.delay.value": [0.0, 0.004], "protocol.law": ["fwat", "pal"]},
            "tables": [{"by": ["protocol.law"], "metrics": ["average_drift", "divergence_rate"]}],
        },
    )
    out = tmp_path / "out"
    assert main(["sweep", str(study), "--out", str(out), "--workers", "2"]) == 0
    text = capsys.readouterr().out
    assert "runs       8: 8 ok" in text
    rows = pd.read_parquet(out / "runs.parquet")
    assert len(rows) == 8 and not (out / ".parts").exists()
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert "heatmap_disagreement_at_tf.png" in pngs and "lines_settling_time.png" in pngs
    assert all((out / p).read_bytes()[:8] == PNG for p in pngs)
    summary = (out / "summary.md").read_text()
    assert "| protocol.law | runs | average_drift (median) | divergence_rate |" in summary
    # an existing directory is refused without --resume or --overwrite
    assert main(["sweep", str(study), "--out", str(out)]) == 2
    # plot DIR recognises a sweep directory and redraws
    for p in out.glob("*.png"):
        p.unlink()
    assert main(["plot", str(out)]) == 0
    assert (out / "heatmap_disagreement_at_tf.png").is_file()
    # --resume on a finished sweep runs nothing and keeps the table
    assert main(["sweep", str(study), "--out", str(out), "--resume", "--no-figures"]) == 0
    pd.testing.assert_frame_equal(pd.read_parquet(out / "runs.parquet"), rows)


def fake_runs() -> pd.DataFrame:
    rows = []
    for law in ("fwat", "pal"):
        for d in (0.0, 0.01):
            for p in (0.0, 0.3):
                for r in range(3):
                    status = "diverged" if (law == "pal" and p == 0.3 and r < 2) else "ok"
                    err = None if status == "diverged" else 1e-6 * (1 + r) * (1 + 100 * d)
                    rows.append(
                        {
                            "protocol.law": law,
                            "delay": d,
                            "loss": p,
                            "repeat": r,
                            "status": status,
                            "disagreement_at_tf": err,
                            "settling_time": 2.0 + r,
                        }
                    )
    rows.append(
        {
            "protocol.law": "fwat",
            "delay": 0.0,
            "loss": 0.0,
            "repeat": 9,
            "status": "failed",
            "disagreement_at_tf": None,
            "settling_time": None,
        }
    )
    return pd.DataFrame(rows)


def test_heatmap_and_lines_figures():
    runs = fake_runs()
    fig = plot_heatmap(runs, metric="disagreement_at_tf", x="delay", y="loss", facet="protocol.law")
    assert len(fig.axes) == 3  # two panels and the colour bar
    texts = [t.get_text() for t in fig.axes[1].texts]
    assert "lost" in texts  # pal at loss 0.3: 2 of 3 runs diverged → median lost
    fig = plot_heatmap(runs, metric="divergence_rate", x="delay", y="loss", facet="protocol.law")
    assert "0.67" in [t.get_text() for t in fig.axes[1].texts]
    fig = plot_lines(runs, metric="settling_time", x="delay", hue="protocol.law", facet="loss")
    assert len(fig.axes) == 2
    assert len(fig.axes[0].lines) == 2 and len(fig.axes[0].collections) == 2  # IQR bands


def test_summary_markdown_medians_and_rates():
    text = summary_markdown(
        fake_runs(),
        {
            "name": "t",
            "tables": [{"by": ["protocol.law"], "metrics": ["settling_time", "divergence_rate"]}],
        },
    )
    assert "25 runs: 20 ok, 4 diverged, 1 failed." in text
    assert "| fwat | 13 | 3 | 0 |" in text
    assert "| pal | 12 | 3 | 0.333 |" in text


# --------------------------------------------------------------------------------------
# the shipped studies


@pytest.mark.parametrize("name", ["robustness", "empty_intervals", "pal_vs_fwat", "sampling"])
def test_shipped_studies_are_valid_at_both_sizes(name):
    small = load_study(STUDIES / f"{name}.toml")
    full = load_study(STUDIES / f"{name}.toml", full=True)
    assert 0 < len(small.plan) < len(full.plan)
    assert small.figures and small.tables
    ids = {r.run_id: r.seed for r in full.plan}
    for run in small.plan:  # the default size is a subset of the full size, same seeds
        if run.run_id in ids:
            assert ids[run.run_id] == run.seed
