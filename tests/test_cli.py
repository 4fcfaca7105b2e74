"""The command line: run, check, plot, exit codes, and what a run directory holds."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pandas as pd
import pytest

import fwat_des
from fwat_des.cli import main
from fwat_des.cli import verbs as cli
from fwat_des.output import rundir

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
RUN_FILES = (
    "states.parquet",
    "messages.parquet",
    "events.parquet",
    "metrics.json",
    "scenario.toml",
    "states.png",
    "disagreement.png",
)
CONTRACT_METRICS = (
    "status",
    "diverged_at",
    "disagreement_at_tf",
    "consensus_error_at_tf",
    "average_drift",
    "settling_time",
    "max_abs_input",
    "messages_sent",
    "messages_delivered",
    "messages_lost",
    "messages_stale",
    "messages_link_down",
    "lambda2_min",
    "eta_bound",
    "wall_time_s",
)

# A small, fast scenario: 4 agents, tf = 1, h = 2e-3 (500 samples), two path graphs switching
# every 0.25 s and an empty interval. (With h = 1e-2 the end window, 17 samples long, diverges.)
SMALL = """\
name = "small"
seed = 11

[time]
tf = 1.0
end = 1.2

[agents]
n = 4
x0 = {{ uniform = [0.0, 1.0] }}

[protocol]
law = "fwat"
eta = {eta}

[sampling]
period = 2e-3

[topology.graphs]
G1 = {{ edges = [[0, 1], [0, 3], [2, 1]] }}
G2 = {{ edges = [[0, 3], [2, 1], [2, 3]] }}

[topology]
cycle = {{ period = 0.25, order = ["G1", "G2"] }}
empty_intervals = [[0.5, 0.6]]
"""

# x0 ~ U[0, 40] on a ring with h = 1e-3: e^{s_i} overflows on the first sample.
DIVERGING = """\
name = "diverging"
seed = 1

[time]
tf = 1.0

[agents]
n = 4
x0 = { uniform = [0.0, 40.0] }

[protocol]
law = "fwat"
eta = 3.0

[sampling]
period = 1e-3

[topology.graphs]
ring = { generator = "cycle" }

[topology]
schedule = [[0.0, "ring"]]
"""

# Two problems: a negative η and an unknown key.
TWO_ERRORS = SMALL.format(eta="-3.0").replace("period = 2e-3", "period = 2e-3\nbogus = 1")


def write(tmp_path: Path, text: str, name: str = "scenario.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


@pytest.fixture
def small(tmp_path: Path) -> Path:
    return write(tmp_path, SMALL.format(eta="3.0"), "small.toml")


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, str]:
    """One `fwat-des run` of SMALL, shared by the tests that only read its output."""
    base = tmp_path_factory.mktemp("run")
    scenario = write(base, SMALL.format(eta="3.0"), "small.toml")
    out = base / "out"
    import contextlib
    import io

    stdout = io.StringIO()
    with contextlib.redirect_stdout(stdout):
        assert main(["run", str(scenario), "--out", str(out)]) == 0
    return scenario, out, stdout.getvalue()


def _no_nan(token: str):
    raise ValueError(f"non-strict JSON constant {token}")


# --------------------------------------------------------------------------------------
# run


def test_run_writes_every_file_and_prints_a_summary(run_dir):
    _, out, summary = run_dir
    for name in RUN_FILES:
        assert (out / name).is_file(), name
    assert "small" in summary
    assert "status" in summary and "ok" in summary
    assert "fwat" in summary and "n = 4" in summary
    assert "sent" in summary and "wall time" in summary
    assert str(out) in summary
    # nothing left behind next to the output directory
    assert sorted(p.name for p in out.parent.iterdir()) == ["out", "small.toml"]


def test_run_metrics_json_is_strict_and_has_the_contract_names(run_dir):
    _, out, _ = run_dir
    text = (out / "metrics.json").read_text(encoding="utf-8")
    metrics = json.loads(text, parse_constant=_no_nan)
    for name in CONTRACT_METRICS:
        assert name in metrics, name
    assert metrics["status"] == "ok"
    assert metrics["diverged_at"] is None
    assert text.startswith("{\n  ")  # indent 2


def test_run_scenario_toml_reloads_with_seed_and_provenance(run_dir):
    scenario, out, _ = run_dir
    sc = fwat_des.load_scenario(out / "scenario.toml", warn=False)
    original = fwat_des.load_scenario(scenario, warn=False)
    assert sc.seed == 11
    assert sc.model_copy(update={"provenance": None}) == original
    prov = sc.provenance
    assert prov is not None
    assert prov["fwat_des"] == fwat_des.__version__
    for key in ("python", "platform", "numpy", "scipy", "simpy", "pandas", "networkx"):
        assert prov[key], key
    for key in ("pydantic", "matplotlib", "date"):
        assert prov[key], key


def test_run_tables_equal_a_direct_simulation(run_dir):
    scenario, out, _ = run_dir
    res = fwat_des.simulate(fwat_des.load_scenario(scenario, warn=False))
    for table in ("states", "messages", "events"):
        got = pd.read_parquet(out / f"{table}.parquet")
        pd.testing.assert_frame_equal(got, getattr(res, table))
    metrics = json.loads((out / "metrics.json").read_text(encoding="utf-8"))
    for key, value in res.metrics.items():
        if key != "wall_time_s":
            assert metrics[key] == value, key


def test_run_pngs_are_real_images(run_dir):
    _, out, _ = run_dir
    for name in ("states.png", "disagreement.png"):
        data = (out / name).read_bytes()
        assert data.startswith(PNG_SIGNATURE), name
        assert len(data) > 5_000, name


def test_bad_input_reports_every_problem_and_writes_nothing(tmp_path, capsys):
    scenario = write(tmp_path, TWO_ERRORS)
    out = tmp_path / "out"
    assert main(["run", str(scenario), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    lines = err.splitlines()
    assert "protocol.eta: must be > 0" in lines
    assert "sampling.bogus: unknown key" in lines
    assert "Traceback" not in err
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["scenario.toml"]


def test_missing_scenario_file_exits_2(tmp_path, capsys):
    assert main(["run", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "nope.toml: no such file" in err
    assert not (tmp_path / "out").exists()


def test_existing_non_empty_out_is_refused(small, tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("precious")
    assert main(["run", str(small), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("--out: ")
    assert "--overwrite" in err
    assert sorted(p.name for p in out.iterdir()) == ["keep.txt"]


def test_overwrite_replaces_the_directory(small, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["run", str(small), "--out", str(out)]) == 0
    assert (out / "states.png").is_file()
    assert main(["run", str(small), "--out", str(out), "--overwrite", "--no-figures"]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert "states.png" not in names and "states.parquet" in names  # replaced, not merged
    assert not any(p.name.startswith(".") for p in tmp_path.iterdir())


def test_existing_empty_out_is_accepted(small, tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    assert main(["run", str(small), "--out", str(out), "--no-figures"]) == 0
    assert (out / "metrics.json").is_file()
    assert not (out / "states.png").exists()


def test_set_overrides_are_applied_and_recorded(small, tmp_path, capsys):
    out = tmp_path / "out"
    argv = ["run", str(small), "--out", str(out), "--no-figures"]
    argv += ["--set", "protocol.eta=5", "--set", "seed=3"]
    assert main(argv) == 0
    data = tomllib.loads((out / "scenario.toml").read_text(encoding="utf-8"))
    assert data["protocol"]["eta"] == 5.0
    assert data["seed"] == 3
    assert data["provenance"]["overrides"] == "protocol.eta=5; seed=3"
    assert "eta = 5" in capsys.readouterr().out


def test_malformed_set_exits_2(small, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["run", str(small), "--out", str(out), "--set", "protocol.eta"]) == 2
    err = capsys.readouterr().err
    assert "--set: expected PATH=VALUE" in err
    assert not out.exists()


def test_scenario_warnings_are_plain_lines(tmp_path, capsys):
    scenario = write(tmp_path, SMALL.format(eta="1.0"))  # below 1/λ̄2² ≈ 2.914
    assert main(["check", str(scenario)]) == 0
    err = capsys.readouterr().err
    assert "warning: protocol.eta: 1 is below the paper's bound" in err
    assert "Traceback" not in err and "ScenarioWarning" not in err


def test_diverged_run_is_a_result(tmp_path, capsys):
    scenario = write(tmp_path, DIVERGING)
    out = tmp_path / "out"
    assert main(["run", str(scenario), "--out", str(out)]) == 0
    summary = capsys.readouterr().out
    assert "DIVERGED at t = " in summary
    metrics = json.loads((out / "metrics.json").read_text(encoding="utf-8"), parse_constant=_no_nan)
    assert metrics["status"] == "diverged"
    assert metrics["diverged_at"] is not None
    assert (out / "states.png").read_bytes().startswith(PNG_SIGNATURE)


def test_unexpected_error_exits_1_without_traceback(small, tmp_path, capsys, monkeypatch):
    import fwat_des.engine.simulation

    def boom(*args, **kwargs):
        raise RuntimeError("boom")

    monkeypatch.setattr(fwat_des.engine.simulation, "simulate", boom)
    out = tmp_path / "out"
    assert main(["run", str(small), "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert err.strip() == "error: RuntimeError: boom"
    assert not out.exists()


def test_a_broken_pipe_inside_a_verb_is_an_error_and_leaves_stdout_alone(
    small, tmp_path, capfd, monkeypatch
):
    """A BrokenPipeError from one of the command's own pipes (a process pool's, the figures'
    helper's) is not stdout's reader leaving: before, the command said nothing, exited 141
    and pointed this process's stdout at /dev/null — the rest of a notebook's (or a test
    session's) output gone with it."""
    import fwat_des.engine.simulation

    def broken(*args, **kwargs):
        raise BrokenPipeError(32, "Broken pipe")

    monkeypatch.setattr(fwat_des.engine.simulation, "simulate", broken)
    before = os.fstat(sys.stdout.fileno())
    out = tmp_path / "out"
    assert main(["run", str(small), "--out", str(out), "--no-figures"]) == 1
    after = os.fstat(sys.stdout.fileno())
    assert (after.st_dev, after.st_ino) == (before.st_dev, before.st_ino)
    print("still here")
    captured = capfd.readouterr()
    assert "still here" in captured.out
    assert captured.err.strip() == "error: BrokenPipeError: [Errno 32] Broken pipe"
    assert not out.exists()


def test_failure_while_writing_leaves_nothing(small, tmp_path, capsys, monkeypatch):
    def broken(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(rundir, "write_run_files", broken)
    assert main(["run", str(small), "--out", str(tmp_path / "out")]) == 1
    assert "error: OSError: disk full" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["small.toml"]


def test_usage_errors_exit_2(small, capsys):
    assert main(["run", str(small)]) == 2  # --out is required
    assert main([]) == 2
    assert main(["frobnicate"]) == 2
    assert "usage" in capsys.readouterr().err


def test_json_safe_makes_strict_json():
    import numpy as np

    value = {"a": float("nan"), "b": [np.float64(np.inf), np.int64(3)], "c": np.bool_(True)}
    assert rundir.json_safe(value) == {"a": None, "b": [None, 3], "c": True}
    json.dumps(rundir.json_safe(value), allow_nan=False)


def test_progress_bar_only_on_a_terminal(small, monkeypatch, capsys):
    sc = fwat_des.load_scenario(small, warn=False)
    with cli._progress_bar(sc) as progress:  # capsys' stderr is not a terminal
        assert progress is None

    class Terminal:
        def __init__(self):
            self.text = ""

        def isatty(self):
            return True

        def write(self, s):
            self.text += s

        def flush(self):
            pass

    term = Terminal()
    monkeypatch.setattr(sys, "stderr", term)
    monkeypatch.setattr(cli, "PROGRESS_DELAY_S", 0.0)
    with cli._progress_bar(sc) as progress:
        assert progress is not None
        for t in (0.25, 0.5, 1.2):
            progress(t)
    assert "simulating" in term.text and "/1.2 s" in term.text


# --------------------------------------------------------------------------------------
# check


def test_check_prints_the_diagnostics(small, capsys):
    assert main(["check", str(small)]) == 0
    out = capsys.readouterr().out
    assert "λ2" in out and "λmax" in out
    assert "G1" in out and "G2" in out
    assert "0.5858" in out  # λ2 of a path of 4 agents = 2 − √2
    assert "η bound 1/λ̄2² = 2.914" in out
    assert "margin η/bound = 1.029" in out
    assert "unstable window before tf" in out and "samples" in out
    assert "round-off amplification" in out
    assert "first sample: no overshoot" in out


def test_check_flags_overshoot_and_amplification(tmp_path, capsys):
    assert main(["check", str(write(tmp_path, DIVERGING))]) == 0
    out = capsys.readouterr().out
    assert "first sample: OVERSHOOTS" in out
    assert "consider protocol.guard.gain_cap" in out


def test_check_bad_input_exits_2(tmp_path, capsys):
    assert main(["check", str(write(tmp_path, TWO_ERRORS))]) == 2
    captured = capsys.readouterr()
    assert "protocol.eta: must be > 0" in captured.err
    assert "sampling.bogus: unknown key" in captured.err
    assert captured.out == ""


def test_check_applies_set(small, capsys):
    assert main(["check", str(small), "--set", "protocol.eta=6"]) == 0
    assert "η = 6" in capsys.readouterr().out


# --------------------------------------------------------------------------------------
# plot


def test_plot_regenerates_the_figures(small, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["run", str(small), "--out", str(out), "--no-figures"]) == 0
    assert not (out / "states.png").exists()
    assert main(["plot", str(out)]) == 0
    for name in ("states.png", "disagreement.png"):
        data = (out / name).read_bytes()
        assert data.startswith(PNG_SIGNATURE) and len(data) > 5_000
    assert "states.png" in capsys.readouterr().out


def test_plot_of_a_directory_that_is_not_a_run_exits_2(tmp_path, capsys):
    assert main(["plot", str(tmp_path / "missing")]) == 2
    (tmp_path / "empty").mkdir()
    assert main(["plot", str(tmp_path / "empty")]) == 2
    err = capsys.readouterr().err
    assert "no such directory" in err and "states.parquet: missing" in err
    assert "Traceback" not in err


# --------------------------------------------------------------------------------------
# as a program


def _env() -> dict[str, str]:
    env = dict(os.environ, CI="true")
    root = str(Path(fwat_des.__file__).resolve().parents[1])
    env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH")) if p)
    return env


def test_python_m_fwat_des_help_is_light():
    proc = subprocess.run(
        [sys.executable, "-m", "fwat_des", "--help"],
        capture_output=True,
        text=True,
        env=_env(),
        timeout=60,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    for verb in ("run", "check", "plot"):
        assert verb in proc.stdout
    code = (
        "import sys; from fwat_des.cli import main; rc = main(['--help']); "
        "heavy = [m for m in ('numpy', 'pandas', 'simpy', 'scipy', 'matplotlib') "
        "if m in sys.modules]; print(rc, heavy)"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env=_env(),
        timeout=60,
        check=False,
    )
    assert proc.stdout.strip().splitlines()[-1] == "0 []"


def test_subprocess_run_without_a_terminal(tmp_path):
    scenario = write(tmp_path, SMALL.format(eta="3.0"))
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "fwat_des", "run", str(scenario), "--out", str(out)]
    proc = subprocess.run(
        cmd + ["--no-figures"],
        capture_output=True,
        text=True,
        env=_env(),
        timeout=120,
        check=False,
        stdin=subprocess.DEVNULL,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""  # no progress bar, no warnings
    assert "status" in proc.stdout
    bad = write(tmp_path, TWO_ERRORS, "bad.toml")
    proc = subprocess.run(
        [sys.executable, "-m", "fwat_des", "run", str(bad), "--out", str(tmp_path / "o2")],
        capture_output=True,
        text=True,
        env=_env(),
        timeout=60,
        check=False,
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 2
    assert not (tmp_path / "o2").exists()


def test_run_engine_option(input_only, tmp_path, capsys):
    from fwat_des.cli import verbs as cli
    from fwat_des.model import engines

    assert cli.ENGINES is engines.ENGINES  # (one list: --help reads the engine's own)
    out = tmp_path / "vec"
    base = ["run", "scenarios/paper_example1.toml", "--set", "time.end=0.2", "--no-figures"]
    assert cli.main([*base, "--out", str(out), "--engine", "vector"]) == 0
    assert (out / "states.parquet").exists()
    bad = tmp_path / "bad"
    args = [*base, "--out", str(bad), "--engine", "vector"]
    assert cli.main([*args, "--set", "protocol.law=test-input-only"]) == 2
    err = capsys.readouterr().err
    assert "--engine: the vector engine runs single integrators" in err
    assert "law 'test-input-only' has no vectorised form" in err
    assert "Traceback" not in err and not bad.exists()
    second = [*base[:2], "--out", str(bad), "--engine", "scalar", "--set", "time.end=0.2"]
    second[1] = "scenarios/paper_formation.toml"
    assert cli.main([*second, "--no-figures"]) == 2
    assert "--engine: the scalar engine runs single integrators" in capsys.readouterr().err
    assert not bad.exists()


def test_check_says_which_engine_runs(input_only, capsys):
    from fwat_des.cli import verbs as cli

    assert cli.main(["check", "scenarios/paper_example1.toml"]) == 0
    assert capsys.readouterr().out.splitlines()[-1] == (
        "engine: scalar (each instant's samples in one Python pass; below 16 synchronous agents)"
    )
    ring = ["--set", 'topology.graphs={r={generator="cycle"}}']
    ring += ["--set", 'topology.cycle={period=0.5,order=["r"]}', "--set", "agents.n=20"]
    assert cli.main(["check", "scenarios/paper_example1.toml", *ring]) == 0
    assert capsys.readouterr().out.splitlines()[-1].startswith("engine: vector")
    assert cli.main(["check", "scenarios/paper_formation.toml"]) == 0
    assert capsys.readouterr().out.splitlines()[-1] == (
        "engine: agents (below 16 synchronous agents)"
    )
    finite = ["--set", "protocol.law=finite-time", "--set", "protocol.k=1.0"]
    finite += ["--set", "protocol.alpha=0.5"]
    assert cli.main(["check", "scenarios/paper_example1.toml", *ring, *finite]) == 0
    assert capsys.readouterr().out.splitlines()[-1].startswith("engine: vector")
    mine = ["--set", "protocol.law=test-input-only"]
    assert cli.main(["check", "scenarios/paper_example1.toml", *ring, *mine]) == 0
    assert capsys.readouterr().out.splitlines()[-1] == (
        "engine: scalar (each instant's samples in one Python pass; law 'test-input-only' has "
        "no vectorised form: the vector engine runs fwat, pal, pt-linear, linear, "
        "finite-time or fixed-time)"
    )
    assert (
        cli.main(["check", "scenarios/paper_example1.toml", "--set", "sampling.jitter=1e-5"]) == 0
    )
    assert capsys.readouterr().out.splitlines()[-1] == (
        "engine: agents (unsynchronised clocks, below 64 agents: each agent samples on its own)"
    )
    many = [*ring[:-1], "agents.n=64", "--set", "sampling.jitter=1e-5"]
    assert cli.main(["check", "scenarios/paper_example1.toml", *many]) == 0
    assert capsys.readouterr().out.splitlines()[-1] == (
        "engine: vector (unsynchronised clocks: a window of samples at a time, in numpy passes "
        "by dependency level; the default here)"
    )
    assert cli.main(["check", "scenarios/paper_example1.toml", *many, *finite]) == 0
    assert capsys.readouterr().out.splitlines()[-1].startswith("engine: vector (unsynchronised")
    assert cli.main(["check", "scenarios/paper_example1.toml", *many, *mine]) == 0
    assert capsys.readouterr().out.splitlines()[-1] == (
        "engine: agents (unsynchronised clocks: each agent samples on its own; law "
        "'test-input-only' has no vectorised form)"
    )


def test_check_names_the_gain_cap_it_compares_against(capsys):
    """Example 1's graphs have λmax² = 11.66 (λmax = 2 + √2 for G1–G3, paths of 4): a cap
    stabilises the end window if gain_cap·h·λmax² ≤ 2, i.e. gain_cap ≤ 2/(1e-3·11.66) = 171.6."""
    from fwat_des.cli import main

    assert (
        main(["check", "scenarios/paper_example1.toml", "--set", "protocol.guard.gain_cap=300"])
        == 0
    )
    out = capsys.readouterr().out
    assert "gain_cap = 300 is too large" in out and "gain_cap ≤ 171.6)" in out
