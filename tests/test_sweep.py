"""Sweeps: determinism across executors, crash isolation, time limits, resume."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pandas as pd
import pytest
import tomli_w

import fwat_des as fd
from fwat_des.cli import main
from fwat_des.studies.study import make_study, run_seed
from fwat_des.studies.sweep import FAULTS_ENV, run_study

#: Everything but the wall clock is reproducible (the time limit is the caller's choice).
VOLATILE = ["wall_time_s", "time_limit_s"]

BASE = {
    "seed": 5,
    "time": {"tf": 1.0},
    "agents": {"n": 4, "x0": {"uniform": [0.0, 1.0]}},
    "protocol": {"law": "fwat", "eta": 3.0, "kappa": 2.0},
    "sampling": {"period": 2e-3},
    "topology": {
        "graphs": {
            "G1": {"edges": [[0, 1], [0, 3], [2, 1]]},
            "G2": {"edges": [[0, 3], [2, 1], [2, 3]]},
        },
        "cycle": {"period": 0.25, "order": ["G1", "G2"]},
    },
    "network": {
        "delay": {"model": "constant", "value": 0.0},
        "loss": {"model": "bernoulli", "p": 0.0},
    },
    "log": {"every": 5},
}
GRID = {
    "network.delay.value": [0.0, 0.004],
    "network.loss.p": [0.0, 0.2],
    "protocol.law": ["fwat", "pal", "pt-linear"],
}


def stable(frame: pd.DataFrame) -> pd.DataFrame:
    return frame.drop(columns=VOLATILE).reset_index(drop=True)


@pytest.fixture(scope="module")
def reference_rows() -> pd.DataFrame:
    return fd.sweep(BASE, GRID, repeats=2, workers=1)


def write_study(tmp_path: Path, grid=GRID, repeats=2, **extra) -> Path:
    (tmp_path / "base.toml").write_text(tomli_w.dumps(BASE))
    study = {"sweep": {"base": "base.toml", "repeats": repeats, "grid": grid, **extra}}
    path = tmp_path / "study.toml"
    path.write_text(tomli_w.dumps(study))
    return path


# --------------------------------------------------------------------------------------
# the table and determinism


def test_one_row_per_run_with_axes_seed_status_metrics(reference_rows):
    rows = reference_rows
    assert len(rows) == 2 * 2 * 3 * 2
    for col in [*GRID, "repeat", "seed", "status", "error", "run_id", "disagreement_at_tf"]:
        assert col in rows.columns
    assert list(rows.columns[:4]) == [*GRID, "repeat"]
    assert set(rows["status"]) == {"ok"}
    assert rows["run_id"].is_unique and rows["seed"].is_unique
    # sorted by identity: grid order as listed, then repeat
    assert rows["protocol.law"].tolist()[:6] == ["fwat", "fwat", "pal", "pal", "pt-linear"] * 1 + [
        "pt-linear"
    ]
    assert rows["repeat"].tolist()[:2] == [0, 1]


@pytest.mark.parametrize("workers", [2, 4])
def test_workers_give_identical_rows(reference_rows, workers):
    rows = fd.sweep(BASE, GRID, repeats=2, workers=workers)
    pd.testing.assert_frame_equal(stable(rows), stable(reference_rows))


def test_dask_local_cluster_gives_identical_rows(reference_rows):
    distributed = pytest.importorskip("distributed")
    with (
        distributed.LocalCluster(
            n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        rows = fd.sweep(BASE, GRID, repeats=2, executor=client.get_executor(), workers=2)
    pd.testing.assert_frame_equal(stable(rows), stable(reference_rows))


def test_any_executor_gives_identical_rows(reference_rows):
    with ThreadPoolExecutor(3) as pool:
        rows = fd.sweep(BASE, GRID, repeats=2, executor=pool)
    pd.testing.assert_frame_equal(stable(rows), stable(reference_rows))


def test_seed_depends_on_values_and_repeat_not_on_positions():
    small = make_study(BASE, {"network.delay.value": [0.0, 0.004]}, repeats=2)
    grown = make_study(BASE, {"network.delay.value": [0.001, 0.0, 0.004]}, repeats=3)
    seeds = {(r.columns["network.delay.value"], r.repeat): (r.seed, r.run_id) for r in grown.plan}
    for run in small.plan:
        assert seeds[(run.columns["network.delay.value"], run.repeat)] == (run.seed, run.run_id)
    assert len({r.seed for r in grown.plan}) == len(grown.plan)
    assert run_seed(5, {"a": 1}, 0) != run_seed(6, {"a": 1}, 0)
    assert run_seed(5, {"a": 1}, 0) == run_seed(5, {"a": 1}, 0) < 2**63


def test_common_seed_pairs_runs_across_an_axis():
    study = make_study(
        BASE, {"protocol.law": ["fwat", "pal"]}, repeats=3, common_seed=["protocol.law"]
    )
    by_law = {
        law: [r.seed for r in study.plan if r.columns["protocol.law"] == law]
        for law in ("fwat", "pal")
    }
    assert by_law["fwat"] == by_law["pal"]
    assert len({r.run_id for r in study.plan}) == 6


def test_each_run_is_the_scenario_with_its_seed(reference_rows):
    row = reference_rows.iloc[7]
    sc = fd.load_scenario(
        BASE,
        overrides={**{k: row[k] for k in GRID}, "seed": int(row["seed"])},
        warn=False,
    )
    metrics = fd.simulate(sc).metrics
    assert metrics["disagreement_at_tf"] == row["disagreement_at_tf"]
    assert metrics["messages_lost"] == row["messages_lost"]


# --------------------------------------------------------------------------------------
# failures, crashes, time limits


def test_raise_is_failed_and_os_exit_is_crashed_and_the_rest_completes(monkeypatch):
    monkeypatch.setenv(FAULTS_ENV, "1")
    grid = {
        "name": ["fine", "fault:raise", "fault:exit"],
        "network.delay.value": [0.0, 0.002, 0.004],
    }
    rows = fd.sweep(BASE, grid, repeats=2, workers=2)
    assert len(rows) == 18
    by_name = rows.groupby("name")["status"].agg(set).to_dict()
    assert by_name == {"fine": {"ok"}, "fault:raise": {"failed"}, "fault:exit": {"crashed"}}
    failed = rows[rows["status"] == "failed"]
    assert failed["error"].str.contains("RuntimeError: injected fault").all()
    assert failed["disagreement_at_tf"].isna().all()
    assert rows.loc[rows["status"] == "crashed", "error"].str.contains("worker").all()
    assert rows.loc[rows["status"] == "ok", "error"].isna().all()


def test_a_pool_that_breaks_between_a_wait_and_a_submit_loses_no_run(monkeypatch):
    """A worker can die just after a wait returned only good results: the next submit then
    raises. That run never started, so it goes back to the queue, and the sweep takes its
    broken-pool path (what is in flight finishes or is retried, the pool restarts): every run
    is recorded once. (Before, the submit's error escaped the sweep, now and then, in the
    test above.) The pool here is threads, broken by hand at the third submit."""
    from concurrent.futures.process import BrokenProcessPool

    from fwat_des.studies.executor import Pool as _Pool

    calls = {"submit": 0, "restart": 0}
    submit, restart = _Pool.submit, _Pool.restart

    def breaking_submit(self, fn, task):
        calls["submit"] += 1
        if calls["submit"] == 3:
            raise BrokenProcessPool("A child process terminated abruptly")
        return submit(self, fn, task)

    def counted_restart(self):
        calls["restart"] += 1
        restart(self)

    monkeypatch.setattr(_Pool, "_new", lambda self: ThreadPoolExecutor(self.workers))
    monkeypatch.setattr(_Pool, "submit", breaking_submit)
    monkeypatch.setattr(_Pool, "restart", counted_restart)
    rows = fd.sweep(BASE, {"network.delay.value": [0.0, 0.002]}, repeats=3, workers=2)
    assert rows["status"].tolist() == ["ok"] * 6
    assert calls == {"submit": 7, "restart": 1}


def test_faults_are_off_without_the_environment_variable(monkeypatch):
    monkeypatch.delenv(FAULTS_ENV, raising=False)
    rows = fd.sweep(BASE, {"name": ["fault:exit"]}, repeats=1, workers=1)
    assert rows["status"].tolist() == ["ok"]


def test_a_run_over_the_time_limit_is_timeout(monkeypatch):
    monkeypatch.setenv(FAULTS_ENV, "1")
    rows = fd.sweep(BASE, {"name": ["fine", "fault:hang"]}, repeats=1, workers=2, timeout=1.0)
    assert rows["status"].tolist() == ["ok", "timeout"]
    assert "time limit of 1 s" in rows["error"].iloc[1]


def test_time_limit_stops_a_long_simulation():
    rows = fd.sweep(BASE, {"sampling.period": [2e-5]}, repeats=1, workers=1, timeout=0.2)
    assert rows["status"].tolist() == ["timeout"]


# --------------------------------------------------------------------------------------
# resume


class CountingExecutor(ThreadPoolExecutor):
    def __init__(self):
        super().__init__(2)
        self.submitted = 0

    def submit(self, fn, /, *args, **kwargs):
        self.submitted += 1
        return super().submit(fn, *args, **kwargs)


def test_resume_runs_only_the_missing_runs(tmp_path, reference_rows):
    out = tmp_path / "sweep"
    study = make_study(BASE, GRID, repeats=2)
    with CountingExecutor() as pool:
        run_study(study, out, executor=pool)
    # lose 5 rows, as if the sweep had been interrupted before they finished
    table = pd.read_parquet(out / "runs.parquet")
    table.iloc[5:].to_parquet(out / "runs.parquet", index=False)
    with CountingExecutor() as pool:
        rows = run_study(study, out, executor=pool, resume=True)
        assert pool.submitted == 5
    pd.testing.assert_frame_equal(stable(rows), stable(reference_rows))
    kept = rows.iloc[5:].reset_index(drop=True)
    pd.testing.assert_frame_equal(kept, table.iloc[5:].reset_index(drop=True))  # not rerun
    # a grown grid (one more value, one more repeat) runs only the new runs
    grown = make_study(BASE, {**GRID, "network.loss.p": [0.0, 0.2, 0.3]}, repeats=3)
    with CountingExecutor() as pool:
        rows = run_study(grown, out, executor=pool, resume=True)
        assert pool.submitted == len(grown.plan) - 24
    assert len(rows) == 2 * 3 * 3 * 3


def test_resume_refuses_another_base(tmp_path):
    out = tmp_path / "sweep"
    run_study(make_study(BASE, {"protocol.law": ["fwat"]}, repeats=1), out, workers=1)
    other = make_study({**BASE, "seed": 6}, {"protocol.law": ["fwat"]}, repeats=1)
    with pytest.raises(fd.ScenarioError, match="another base scenario"):
        run_study(other, out, resume=True)
    with pytest.raises(fd.ScenarioError, match="not empty"):
        run_study(other, out)


def test_interrupted_cli_sweep_resumes_to_the_same_table(tmp_path, reference_rows):
    """Kill the CLI mid-sweep (SIGKILL: no cleanup), read what is there, resume."""
    study = write_study(tmp_path, timeout=30.0)
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    cmd = [sys.executable, "-m", "fwat_des", "sweep", str(study), "--out", str(out)]
    proc = subprocess.Popen(
        [*cmd, "--workers", "1", "--no-figures"],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + 60
    parts = out / ".parts"
    while time.monotonic() < deadline and proc.poll() is None:
        if parts.is_dir() and len(list(parts.glob("*.json"))) >= 6:
            break
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    recorded = len(list(parts.glob("*.json")))
    assert 6 <= recorded < 24, "the sweep was not caught in the middle"
    if (out / "runs.parquet").exists():  # a torn table is never left behind
        assert len(pd.read_parquet(out / "runs.parquet")) <= recorded
    assert main(["sweep", str(study), "--out", str(out), "--resume", "--no-figures"]) == 0
    rows = pd.read_parquet(out / "runs.parquet")
    pd.testing.assert_frame_equal(stable(rows), stable(reference_rows))
    assert not parts.exists()
