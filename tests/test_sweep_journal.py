"""The sweep directory under damage and reuse: a corrupt table, bad journal files, a cut
``sweep.json``, stable column types, what --resume runs again, --overwrite that keeps the old
study until the new one is complete, and what the CLI says about all of it."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq
import pytest
from test_sweep import BASE, CountingExecutor, stable, write_study

import fwat_des as fd
from fwat_des.cli import main
from fwat_des.studies.study import make_study
from fwat_des.studies.sweep import FAULTS_ENV, run_study

ROOT = Path(__file__).resolve().parents[1]
GRID = {"network.delay.value": [0.0, 0.004], "protocol.law": ["fwat", "pal"]}


@pytest.fixture(scope="module")
def finished(tmp_path_factory) -> tuple[Path, pd.DataFrame]:
    """A finished CLI sweep of 8 runs: (its study file, its table)."""
    root = tmp_path_factory.mktemp("finished")
    study = write_study(root, grid=GRID, repeats=2)
    assert main(["sweep", str(study), "--out", str(root / "out"), "--no-figures"]) == 0
    return study, pd.read_parquet(root / "out" / "runs.parquet")


def sweep_dir(tmp_path: Path, finished, journal: bool = True) -> tuple[Path, Path]:
    """A copy of the finished sweep as an interrupted one leaves it: its table and sweep.json,
    and (``journal``) every row in ``.parts/`` as the store writes them."""
    study_file, table = finished
    study = write_study(tmp_path, grid=GRID, repeats=2)
    out = tmp_path / "out"
    out.mkdir()
    source = study_file.parent / "out"
    for name in ("runs.parquet", "sweep.json"):
        (out / name).write_bytes((source / name).read_bytes())
    if journal:
        (out / ".parts").mkdir()
        for row in table.astype(object).where(table.notna(), None).to_dict("records"):
            text = json.dumps(row, allow_nan=True)
            (out / ".parts" / f"{row['run_id']}.json").write_text(text)
    return study, out


def resume(study: Path, out: Path, *extra: str) -> int:
    return main(["sweep", str(study), "--out", str(out), "--resume", "--no-figures", *extra])


# --------------------------------------------------------------------------------------
# a damaged journal


def test_a_corrupt_table_is_rebuilt_from_the_journal(tmp_path, finished, capsys):
    """Before, --resume failed on the unreadable runs.parquet (exit 1) although the journal
    held every row."""
    study, out = sweep_dir(tmp_path, finished)
    data = (out / "runs.parquet").read_bytes()
    (out / "runs.parquet").write_bytes(data[: len(data) // 2])
    assert resume(study, out) == 0
    err = capsys.readouterr().err
    assert f"warning: {out / 'runs.parquet'}: unreadable" in err and "rebuilt" in err
    rows = pd.read_parquet(out / "runs.parquet")
    pd.testing.assert_frame_equal(rows, finished[1])


BAD_PARTS = {
    "a-list": "[1, 2]",
    "no-run-id": '{"status": "ok"}',
    "run-id-a-number": '{"run_id": 7, "status": "ok"}',
    "unknown-status": '{"run_id": "RID", "status": "fine"}',
    "repeat-a-string": '{"run_id": "RID", "status": "ok", "repeat": "zero"}',
    "count-a-float": '{"run_id": "RID", "status": "ok", "messages_sent": 1.5}',
    "error-a-number": '{"run_id": "RID", "status": "failed", "error": 3}',
    "seed-not-its-runs": '{"run_id": "RID", "status": "ok", "seed": 1, "repeat": 0}',
    "not-json": '{"run_id": "RID", "sta',
}


@pytest.mark.parametrize("text", BAD_PARTS.values(), ids=BAD_PARTS.keys())
def test_a_bad_part_file_is_named_ignored_and_its_run_run_again(tmp_path, finished, text):
    """Before: TypeError or KeyError without the file's name, or a row that broke the table
    at the first rewrite after one run. Now the file is named in a warning and its run runs
    again; the table ends up whole and as before."""
    study_file, table = finished
    _, out = sweep_dir(tmp_path, finished, journal=False)
    rid = table["run_id"].iloc[3]
    table.iloc[[i for i in range(len(table)) if i != 3]].to_parquet(out / "runs.parquet")
    (out / ".parts").mkdir()
    bad = out / ".parts" / f"{rid}.json"
    bad.write_text(text.replace("RID", rid))
    study = make_study(BASE, GRID, repeats=2)
    with CountingExecutor() as pool, pytest.warns(UserWarning, match=str(bad)) as caught:
        rows = run_study(study, out, executor=pool, resume=True)
        assert pool.submitted == 1
    assert "ignored, its run is run again" in str(caught[0].message)
    pd.testing.assert_frame_equal(stable(rows), stable(table))


def test_a_cut_sweep_json_is_a_clear_bad_input(tmp_path, finished, capsys):
    """Before: a bare JSONDecodeError, exit 1."""
    study, out = sweep_dir(tmp_path, finished)
    text = (out / "sweep.json").read_text()
    (out / "sweep.json").write_text(text[: len(text) // 2])
    assert resume(study, out) == 2
    err = capsys.readouterr().err
    assert f"{out / 'sweep.json'}: not valid JSON" in err and "--overwrite" in err
    assert "Traceback" not in err and "JSONDecodeError" not in err
    assert main(["plot", str(out)]) == 2


# --------------------------------------------------------------------------------------
# the table's types


def test_every_column_keeps_its_arrow_type_whatever_the_rows(monkeypatch, tmp_path):
    """Before, ``error`` was a null column in a table without errors and a string column in
    one with errors (and every all-null column likewise)."""
    monkeypatch.setenv(FAULTS_ENV, "1")
    grid = {"name": ["fine"], "network.delay.value": [0.0, 0.004]}
    clean = fd.sweep(BASE, grid, repeats=1, workers=1, out=tmp_path / "clean", measures=["check"])
    grid = {"name": ["fault:raise"], "network.delay.value": [0.0, 0.004]}
    broken = fd.sweep(BASE, grid, repeats=1, workers=1, out=tmp_path / "bad", measures=["check"])
    assert clean["error"].isna().all() and broken["error"].notna().all()
    schemas = [pq.read_schema(tmp_path / d / "runs.parquet") for d in ("clean", "bad")]
    types = [[(f.name, str(f.type)) for f in s] for s in schemas]
    assert types[0] == types[1]
    assert dict(types[0])["error"] == "string" and dict(types[0])["messages_sent"] == "int64"
    assert dict(types[0])["pred_c"] == "double" and dict(types[0])["attempts"] == "int64"
    assert clean.dtypes.to_dict() == broken.dtypes.to_dict()


# --------------------------------------------------------------------------------------
# what --resume runs again


def rewrite(out: Path, table: pd.DataFrame, **by_row: dict) -> None:
    """Set some rows' columns (row index → {column: value}) in runs.parquet."""
    table = table.copy()
    for i, values in by_row.items():
        for column, value in values.items():
            table.loc[int(i), column] = value
    table.to_parquet(out / "runs.parquet")


def test_resume_keeps_results_and_reruns_crashed_only_when_asked(tmp_path, finished):
    study_file, table = finished
    _, out = sweep_dir(tmp_path, finished, journal=False)
    crashed = {"status": "crashed", "error": "its worker process died"}
    failed = {"status": "failed", "error": "RuntimeError: x"}
    rewrite(out, table, **{"1": crashed, "2": crashed, "5": failed})
    study = make_study(BASE, GRID, repeats=2)
    with CountingExecutor() as pool:
        rows = run_study(study, out, executor=pool, resume=True)
        assert pool.submitted == 0
    assert rows["status"].tolist().count("crashed") == 2
    with CountingExecutor() as pool:
        rows = run_study(study, out, executor=pool, resume=True, retry_crashed=True)
        assert pool.submitted == 2
    assert rows["status"].tolist().count("ok") == 7 and rows["status"].iloc[5] == "failed"


@pytest.mark.parametrize(("limit", "reruns"), [(0.5, 0), (1.0, 0), (2.0, 1), (None, 1)], ids=str)
def test_resume_reruns_a_timeout_only_under_a_longer_limit(tmp_path, finished, limit, reruns):
    """A timeout is a result of its limit: resumed under the same or a shorter one it is
    kept, under a longer one (or none) it runs again."""
    study_file, table = finished
    _, out = sweep_dir(tmp_path, finished, journal=False)
    rewrite(out, table, **{"4": {"status": "timeout", "time_limit_s": 1.0}})
    study = make_study(BASE, GRID, repeats=2)
    with CountingExecutor() as pool:
        rows = run_study(study, out, executor=pool, resume=True, timeout=limit)
        assert pool.submitted == reruns
    assert rows["status"].iloc[4] == ("ok" if reruns else "timeout")


def test_retry_crashed_needs_resume(tmp_path, capsys):
    study = write_study(tmp_path, grid=GRID, repeats=1)
    assert main(["sweep", str(study), "--out", str(tmp_path / "o"), "--retry-crashed"]) == 2
    assert "--retry-crashed: only with --resume" in capsys.readouterr().err


# --------------------------------------------------------------------------------------
# what the CLI says about a directory


def test_a_partial_study_without_resume_names_resume_first(tmp_path, finished, capsys):
    study, out = sweep_dir(tmp_path, finished)
    assert main(["sweep", str(study), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "--resume" in err and err.index("--resume") < err.index("--overwrite")


def test_resume_never_says_use_resume(tmp_path, finished, capsys):
    """A directory with a table but no sweep.json, and one with other files: before, both
    said "use --resume" to a command that had --resume."""
    study, out = sweep_dir(tmp_path, finished)
    (out / "sweep.json").unlink()
    assert resume(study, out) == 2
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    assert resume(study, other) == 2
    err = capsys.readouterr().err
    assert "sweep.json is missing" in err and "use --resume" not in err
    assert (other / "notes.txt").read_text() == "mine"


def test_plain_progress_lines_where_stderr_is_not_a_terminal(tmp_path, monkeypatch, capsys):
    import fwat_des.studies.progress as progress

    monkeypatch.setattr(progress, "PLAIN_PROGRESS_S", 0.0)  # a line per run
    study = write_study(tmp_path, grid={"protocol.law": ["fwat", "pal"]}, repeats=2)
    assert main(["sweep", str(study), "--out", str(tmp_path / "a"), "--no-figures"]) == 0
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("sweep: ")]
    assert [ln.split(" runs")[0] for ln in lines] == [f"sweep: {k} of 4" for k in (1, 2, 3, 4)]
    assert "about" in lines[0]
    args = ["sweep", str(study), "--out", str(tmp_path / "b"), "--no-figures", "--no-progress"]
    assert main(args) == 0
    assert "sweep: " not in capsys.readouterr().err


# --------------------------------------------------------------------------------------
# --overwrite replaces the old study only once the new one is complete


def test_an_interrupted_overwrite_keeps_the_old_study_and_resumes_the_new(
    tmp_path, finished, monkeypatch, capsys
):
    """Before, --overwrite deleted the old study first: Ctrl-C after one run left one row.
    Now the new study runs beside it (``.out.new``), the old one stays whole until the new
    one is complete, and --overwrite --resume finishes the new one and swaps it in.

    The new study's second run hangs (``fault:hang``) until the sweep is told to stop, so the
    interrupt always lands mid-study, however slowly this machine runs (with three slow runs
    instead, the sweep now and then exited 0 on a loaded machine); the resume runs without
    fault injection, where that run is an ordinary one."""
    _, out = sweep_dir(tmp_path, finished, journal=False)
    old = pd.read_parquet(out / "runs.parquet")
    study = write_study(tmp_path, grid={"name": ["fault:slow", "fault:hang"]}, repeats=1)
    env = {**os.environ, "PYTHONPATH": str(ROOT), FAULTS_ENV: "1"}
    cmd = [sys.executable, "-m", "fwat_des", "sweep", str(study), "--out", str(out)]
    proc = subprocess.Popen(
        [*cmd, "--overwrite", "--workers", "1", "--no-figures"],
        env=env,
        stderr=subprocess.PIPE,
        stdout=subprocess.DEVNULL,
        text=True,
    )
    staged = tmp_path / ".out.new"
    deadline = time.monotonic() + 120
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if any(len(list((d / ".parts").glob("*.json"))) for d in (out, staged)):
                break
            time.sleep(0.02)
        assert proc.poll() is None, "the sweep ended before it was interrupted"
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    pd.testing.assert_frame_equal(pd.read_parquet(out / "runs.parquet"), old)
    assert f"the old sweep in {out} is untouched" in err and str(staged) in err
    assert "--overwrite --resume" in err
    monkeypatch.delenv(FAULTS_ENV, raising=False)
    args = ["sweep", str(study), "--out", str(out), "--overwrite", "--resume", "--no-figures"]
    assert main(args) == 0
    rows = pd.read_parquet(out / "runs.parquet")
    assert rows["name"].tolist() == ["fault:slow", "fault:hang"] and set(rows["status"]) == {"ok"}
    assert not staged.exists() and not (tmp_path / ".out.old").exists()


def test_a_swap_cut_between_its_renames_is_undone(tmp_path):
    from fwat_des.studies.store import recover_swap

    out, aside = tmp_path / "out", tmp_path / ".out.old"
    aside.mkdir()
    (aside / "sweep.json").write_text("{}")
    recover_swap(out)  # the old sweep was moved aside, the new one not yet in: put it back
    assert (out / "sweep.json").is_file() and not aside.exists()
