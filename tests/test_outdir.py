"""Output directories: ``--overwrite`` replaces only what fwat-des wrote, bad ``--out`` paths
are refused before anything runs, and no interruption (SIGINT, SIGTERM, SIGKILL, a signal
inside the final swap) loses the old directory or leaves a temporary one behind."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import pytest
import tomli_w

from fwat_des.cli import main, outdir
from fwat_des.engine import simulation as engine
from fwat_des.output import leftovers, rundir

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "scenarios" / "paper_example1.toml"
#: paper_example1 over a longer horizon, every sample logged: about 3 s of simulation and
#: several seconds of writing (tables, the continuous-time overlay, figures) on a loaded
#: 2-core machine — a write phase long enough to be caught by polling every 10 ms
LONG = ["--set", "time.end=8.0", "--set", "log.every=1"]


@pytest.fixture
def scenario(tmp_path: Path) -> Path:
    path = tmp_path / "example1.toml"
    shutil.copy(EXAMPLE, path)
    return path


def run(scenario: Path, out: Path, *extra: str) -> int:
    return main(["run", str(scenario), "--out", str(out), "--no-figures", *extra])


def names(directory: Path) -> list[str]:
    return sorted(p.name for p in directory.iterdir())


def siblings(out: Path) -> list[str]:
    """The hidden temporary or old directories beside ``out``."""
    return sorted(p.name for p in out.parent.iterdir() if p.name.startswith(f".{out.name}."))


def seed_of(run_dir: Path) -> int:
    return tomllib.loads((run_dir / "scenario.toml").read_text(encoding="utf-8"))["seed"]


def write_study(directory: Path, name: str = "study.toml") -> Path:
    """A one-run study whose base is the example (copied beside it)."""
    shutil.copy(EXAMPLE, directory / "base.toml")
    path = directory / name
    study = {"sweep": {"base": "base.toml", "grid": {"protocol.eta": [3.0]}}}
    path.write_text(tomli_w.dumps(study), encoding="utf-8")
    return path


def fake_sweep_dir(directory: Path) -> None:
    """What an older version's interrupted sweep leaves: tables, journal, a figure."""
    directory.mkdir()
    (directory / "runs.parquet").write_bytes(b"PAR1")
    (directory / "sweep.json").write_text('{"figures": [{"name": "mine", "kind": "lines"}]}')
    (directory / ".parts").mkdir()
    (directory / ".parts" / "0000-abcd.json").write_text("{}")
    (directory / "mine.png").write_bytes(b"png")
    (directory / "heatmap_divergence_rate.png").write_bytes(b"png")


# --------------------------------------------------------------------------------------
# --overwrite replaces only a previous output of the same verb


def test_run_overwrite_refuses_the_scenario_directory_and_names_what_is_in_the_way(
    tmp_path, capsys
):
    d = tmp_path / "d"
    d.mkdir()
    scenario = d / "my.toml"
    shutil.copy(EXAMPLE, scenario)
    (d / "notes.txt").write_text("mine")
    assert main(["run", str(scenario), "--out", str(d), "--overwrite"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err == [
        f"--out: refusing to replace {d}: it contains the scenario file {scenario}",
        f"--out: refusing to replace {d}: it holds files that fwat-des run did not write: "
        "notes.txt",
    ]
    assert names(d) == ["my.toml", "notes.txt"]
    assert siblings(d) == []


def test_run_without_overwrite_says_overwrite_would_not_help(tmp_path, scenario, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    assert run(scenario, out) == 2
    err = capsys.readouterr().err
    assert "--overwrite would not replace it" in err and "keep.txt" in err
    assert names(out) == ["keep.txt"]


def test_run_overwrite_refuses_a_run_directory_holding_its_own_input(tmp_path, scenario, capsys):
    out = tmp_path / "out"
    assert run(scenario, out) == 0
    before = (out / "scenario.toml").read_bytes()
    again = out / "scenario.toml"  # `fwat-des run out/scenario.toml --out out --overwrite`
    assert main(["run", str(again), "--out", str(out), "--overwrite", "--no-figures"]) == 2
    assert f"it contains the scenario file {again}" in capsys.readouterr().err
    assert again.read_bytes() == before


def test_run_overwrite_replaces_a_previous_run_and_records_a_manifest(tmp_path, scenario):
    out = tmp_path / "out"
    assert run(scenario, out) == 0
    manifest = json.loads((out / outdir.MANIFEST).read_text(encoding="utf-8"))
    assert manifest["verb"] == "run"
    assert set(manifest["files"]) == set(names(out)) - {outdir.MANIFEST}
    assert run(scenario, out, "--overwrite", "--set", "seed=8") == 0
    assert seed_of(out) == 8
    assert siblings(out) == []


def test_an_older_versions_run_directory_is_replaced_only_if_it_holds_run_files(
    tmp_path, scenario, capsys
):
    out = tmp_path / "out"
    assert run(scenario, out) == 0
    (out / outdir.MANIFEST).unlink()  # as an older version wrote it
    (out / "states.png").write_bytes(b"png")
    assert run(scenario, out, "--overwrite", "--set", "seed=8") == 0
    (out / outdir.MANIFEST).unlink()
    (out / "report.pdf").write_bytes(b"mine")
    assert run(scenario, out, "--overwrite") == 2
    assert "did not write: report.pdf" in capsys.readouterr().err
    assert (out / "report.pdf").read_bytes() == b"mine"


def test_a_run_refuses_a_sweep_directory_and_a_sweep_refuses_a_run_directory(
    tmp_path, scenario, capsys
):
    sweep_dir = tmp_path / "sweep"
    fake_sweep_dir(sweep_dir)
    assert run(scenario, sweep_dir, "--overwrite") == 2
    err = capsys.readouterr().err
    assert "it holds the output of fwat-des sweep, not of fwat-des run" in err
    run_dir = tmp_path / "run"
    assert run(scenario, run_dir) == 0
    study = write_study(tmp_path)
    assert main(["sweep", str(study), "--out", str(run_dir), "--overwrite"]) == 2
    assert "it holds the output of fwat-des run, not of fwat-des sweep" in capsys.readouterr().err
    assert (run_dir / "states.parquet").is_file()


def test_run_refuses_an_out_that_contains_the_current_directory(
    tmp_path, scenario, monkeypatch, capsys
):
    out = tmp_path / "out"
    assert run(scenario, out) == 0
    monkeypatch.chdir(out)
    assert run(scenario, out, "--overwrite") == 2
    assert "it contains the current directory" in capsys.readouterr().err
    monkeypatch.chdir(tmp_path)
    empty = tmp_path / "empty"  # a run replaces even an empty directory: not the cwd
    empty.mkdir()
    monkeypatch.chdir(empty)
    assert run(scenario, empty) == 2
    assert "it contains the current directory" in capsys.readouterr().err


def test_sweep_overwrite_refuses_the_study_directory(tmp_path, capsys):
    d = tmp_path / "d"
    d.mkdir()
    study = write_study(d, "small.toml")
    assert main(["sweep", str(study), "--out", str(d), "--overwrite"]) == 2
    err = capsys.readouterr().err
    assert f"it contains the study file {study}" in err
    assert f"it contains the base scenario file {d / 'base.toml'}" in err
    assert names(d) == ["base.toml", "small.toml"]


def test_sweep_overwrite_policy_on_older_sweep_directories(tmp_path):
    """An interrupted sweep of an older version (no manifest): its tables, journal, the
    figures its sweep.json names and the default ones are outputs; anything else is not."""
    out = tmp_path / "sweep"
    fake_sweep_dir(out)
    study = write_study(tmp_path)
    check = dict(overwrite=True, resume=False, shown="sweep")
    assert outdir.sweep_out_problems(out, study, **check) == []
    (out / ".parts" / "notes.txt").write_text("mine")
    (out / "photo.png").write_bytes(b"mine")
    [(where, message)] = outdir.sweep_out_problems(out, study, **check)
    assert where == "--out"
    assert message.endswith("fwat-des sweep did not write: .parts/, photo.png")
    # --resume adds to the directory and never replaces it: nothing to refuse
    assert outdir.sweep_out_problems(out, study, **{**check, "resume": True}) == []


def test_sweep_writes_a_manifest_and_overwrite_then_replaces_it(tmp_path, capsys):
    study = write_study(tmp_path)
    out = tmp_path / "out"
    argv = ["sweep", str(study), "--out", str(out), "--workers", "1", "--no-figures"]
    assert main(argv) == 0
    manifest = json.loads((out / outdir.MANIFEST).read_text(encoding="utf-8"))
    assert manifest["verb"] == "sweep"
    assert set(manifest["files"]) == {"runs.parquet", "sweep.json"}
    assert main([*argv, "--overwrite"]) == 0
    assert names(out) == sorted([outdir.MANIFEST, "runs.parquet", "sweep.json"])


def test_output_names_cover_what_the_figure_writers_draw():
    import pandas as pd

    from fwat_des.output.plotting import FIGURES
    from fwat_des.studies.figures import figure_name
    from fwat_des.studies.summary import DEFAULT_FIGURE_NAMES, default_figures

    run_names = outdir.run_output_names()
    assert {f"{n}.png" for kinds in FIGURES.values() for n in kinds} <= run_names
    # four varying axes and a diverged run: every default figure is drawn
    runs = pd.DataFrame(
        {a: [0.0, 1.0] for a in "abcd"} | {"status": ["ok", "diverged"]}  # type: ignore[operator]
    )
    drawn = {f"{figure_name(spec)}.png" for spec in default_figures(runs, list("abcd"))}
    assert drawn == {f"{name}.png" for name in DEFAULT_FIGURE_NAMES}


# --------------------------------------------------------------------------------------
# bad --out paths are refused before anything runs


@pytest.fixture
def no_simulation(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("simulated although --out is unusable")

    monkeypatch.setattr(engine, "simulate", refuse)


@pytest.fixture
def read_only_dir(tmp_path, monkeypatch):
    """A directory nobody may write in: chmod for a user; for root (whom permissions do not
    stop) os.access answers as on a read-only file system."""
    d = tmp_path / "ro"
    d.mkdir()
    if getattr(os, "geteuid", lambda: 0)() != 0:
        d.chmod(0o555)
        yield d
        d.chmod(0o755)
        return
    real = os.access

    def access(path, mode, **kwargs):
        if os.path.abspath(path) == str(d) and mode & os.W_OK:
            return False
        return real(path, mode, **kwargs)

    monkeypatch.setattr(os, "access", access)
    yield d


def test_run_out_under_a_file_exits_2_before_simulating(tmp_path, scenario, no_simulation, capsys):
    (tmp_path / "FILE").write_text("x")
    assert run(scenario, tmp_path / "FILE" / "sub") == 2
    assert capsys.readouterr().err == (
        f"--out: cannot create {tmp_path / 'FILE' / 'sub'}: {tmp_path / 'FILE'} is not a "
        "directory\n"
    )


def test_sweep_out_under_a_file_exits_2(tmp_path, capsys):
    (tmp_path / "FILE").write_text("x")
    study = write_study(tmp_path)
    for extra in ([], ["--resume"]):
        out = tmp_path / "FILE" / "a" / "sub"
        assert main(["sweep", str(study), "--out", str(out), *extra]) == 2
        assert f"{tmp_path / 'FILE'} is not a directory" in capsys.readouterr().err


def test_out_in_a_read_only_directory_exits_2_before_simulating(
    read_only_dir, scenario, no_simulation, capsys
):
    assert run(scenario, read_only_dir / "out") == 2
    assert f"{read_only_dir} is not writable" in capsys.readouterr().err
    study = write_study(read_only_dir.parent)
    assert main(["sweep", str(study), "--out", str(read_only_dir / "out")]) == 2
    assert f"{read_only_dir} is not writable" in capsys.readouterr().err


# --------------------------------------------------------------------------------------
# interruptions


@pytest.mark.parametrize(
    "module, function",
    [
        ("engine.simulation", "simulate"),
        ("output.rundir", "write_run_files"),
        ("output.plotting", "write_figures"),
    ],
)
def test_interrupt_anywhere_in_a_run_leaves_the_old_directory_and_no_temporary_one(
    tmp_path, scenario, monkeypatch, capsys, module, function
):
    import importlib

    out = tmp_path / "out"
    assert main(["run", str(scenario), "--out", str(out)]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(importlib.import_module(f"fwat_des.{module}"), function, interrupted)
    assert main(["run", str(scenario), "--out", str(out), "--overwrite"]) == 130  # 128 + SIGINT
    assert "interrupted" in capsys.readouterr().err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert siblings(out) == []


def test_sigterm_while_writing_unwinds_like_an_interrupt(tmp_path, scenario, monkeypatch, capsys):
    out = tmp_path / "out"
    assert run(scenario, out) == 0
    before = names(out)
    write_files = rundir.write_run_files

    def terminated(*args, **kwargs):
        written = write_files(*args, **kwargs)
        os.kill(os.getpid(), signal.SIGTERM)
        return written

    monkeypatch.setattr(rundir, "write_run_files", terminated)
    terms = []

    def net(signum, frame):  # only records: without fwat-des's own handler the run goes on
        terms.append(signum)

    previous = signal.signal(signal.SIGTERM, net)
    try:
        code = run(scenario, out, "--overwrite", "--set", "seed=8")
        assert signal.getsignal(signal.SIGTERM) is net  # main put the caller's handler back
    finally:
        signal.signal(signal.SIGTERM, previous)
    assert code == 128 + signal.SIGTERM and terms == []
    assert "interrupted" in capsys.readouterr().err
    assert names(out) == before and seed_of(out) == 7 and siblings(out) == []


def test_a_signal_between_the_swap_renames_is_held_until_the_swap_is_done(
    tmp_path, scenario, monkeypatch, capsys
):
    """SIGINT right after ``out`` is renamed aside: ``out`` must not stay missing."""
    out = tmp_path / "out"
    assert run(scenario, out) == 0
    real = os.rename

    def rename(src, dst):
        real(src, dst)
        if Path(src) == out:  # out → .out.*.old done, the new one not yet in place
            signal.raise_signal(signal.SIGINT)

    monkeypatch.setattr(os, "rename", rename)
    assert run(scenario, out, "--overwrite", "--set", "seed=8") == 130
    assert "interrupted" in capsys.readouterr().err
    assert seed_of(out) == 8 and (out / outdir.MANIFEST).is_file()
    assert siblings(out) == []


def test_an_interrupt_at_the_second_rename_puts_the_old_directory_back(
    tmp_path, scenario, monkeypatch
):
    out = tmp_path / "out"
    assert run(scenario, out) == 0
    real = os.rename

    def rename(src, dst):
        if Path(dst) == out and Path(src).suffix == ".tmp":  # the new one into place
            raise KeyboardInterrupt
        real(src, dst)

    monkeypatch.setattr(os, "rename", rename)
    assert run(scenario, out, "--overwrite", "--set", "seed=8") == 130
    monkeypatch.undo()
    assert seed_of(out) == 7 and siblings(out) == []


# --------------------------------------------------------------------------------------
# what a killed run leaves: removed or put back by the next run


def make_tmp(parent: Path, name: str, lock: str | None) -> Path:
    d = parent / f".{name}.abcd1234.tmp"
    d.mkdir()
    (d / "states.parquet").write_bytes(b"PAR1")
    if lock is not None:
        (d / leftovers.LOCK).write_text(lock)
    return d


def age(path: Path) -> None:
    """Make ``path`` look untouched for twice the staleness threshold."""
    then = time.time() - 2 * leftovers.STALE_AFTER_S
    os.utime(path, (then, then))


def test_the_next_run_removes_temporary_directories_no_live_process_holds(tmp_path, scenario):
    killed = make_tmp(tmp_path, "a", lock="12345\n")  # locked, written, then SIGKILL
    fresh = make_tmp(tmp_path, "b", lock=None)  # just created, lock not yet taken
    older = make_tmp(tmp_path, "c", lock=None)  # an older version's, long ago
    age(older)
    foreign = make_tmp(tmp_path, "e", lock=None)  # same name shape, someone else's files
    (foreign / "thesis.tex").write_text("mine")
    age(foreign)
    live = tmp_path / ".d.abcd1234.tmp"
    live.mkdir()
    with leftovers.writer_lock(live):  # a concurrent run, writing
        age(live)
        assert run(scenario, tmp_path / "out") == 0
        assert live.is_dir()
    assert not killed.exists() and not older.exists()
    assert fresh.is_dir() and foreign.is_dir()


def test_the_next_run_puts_back_an_old_directory_whose_out_is_missing(tmp_path, scenario, capsys):
    out = tmp_path / "out"
    assert run(scenario, out) == 0
    before = names(out)
    hidden = tmp_path / ".out.0123abcd.old"
    out.rename(hidden)  # SIGKILL between the swap's renames
    assert run(scenario, out) == 2  # out is back, and it is not empty
    assert "use --overwrite" in capsys.readouterr().err
    assert names(out) == before and siblings(out) == []


def test_the_next_run_removes_an_old_directory_only_if_it_holds_outputs(tmp_path, scenario):
    out = tmp_path / "out"
    assert run(scenario, out) == 0
    stale = tmp_path / ".out.0123abcd.old"
    shutil.copytree(out, stale)  # SIGKILL after the swap, before the removal
    kept = tmp_path / ".out.4567cdef.old"
    kept.mkdir()
    (kept / "notes.txt").write_text("mine")  # an older version's --overwrite hid this
    assert run(scenario, out, "--overwrite") == 0
    assert not stale.exists()
    assert (kept / "notes.txt").read_text() == "mine"


# --------------------------------------------------------------------------------------
# real signals to a real process


def start_long_run(scenario: Path, out: Path) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-m", "fwat_des", "run", str(scenario), "--out", str(out)]
    return subprocess.Popen(
        [*cmd, "--overwrite", "--set", "seed=8", *LONG],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )


def wait_for_writing(proc: subprocess.Popen, out: Path, timeout: float = 120.0) -> Path:
    """The temporary directory, once the run has started writing its tables into it."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        for tmp in out.parent.glob(f".{out.name}.*.tmp"):
            if (tmp / "states.parquet").exists():
                return tmp
        time.sleep(0.01)
    proc.kill()
    pytest.fail(f"the run never started writing (exit {proc.poll()}): {proc.stderr.read()}")


@pytest.mark.slow
@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_while_writing_leaves_no_temporary_directory(tmp_path, scenario, signum):
    out = tmp_path / "out"
    assert run(scenario, out) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    proc = start_long_run(scenario, out)
    wait_for_writing(proc, out)
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + signum, err
    assert err.strip().endswith("interrupted")
    assert siblings(out) == []
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


@pytest.mark.slow
def test_a_killed_runs_temporary_directory_is_removed_by_the_next_run(tmp_path, scenario):
    out = tmp_path / "out"
    assert run(scenario, out) == 0
    proc = start_long_run(scenario, out)
    tmp = wait_for_writing(proc, out)
    proc.kill()  # SIGKILL: nothing can clean up
    proc.communicate(timeout=60)
    assert tmp.is_dir() and seed_of(out) == 7
    assert run(scenario, tmp_path / "other") == 0
    assert not tmp.exists() and seed_of(out) == 7
