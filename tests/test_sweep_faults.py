"""Sweeps under fault injection: killed workers, a closed Dask cluster, signals to the sweep's
process and to its group, a killed parent. Executor faults are not run faults; interrupts
are quick and quiet; no process outlives the sweep.

The subprocess tests poll for what they wait for, with deadlines generous enough for a slow,
loaded 2-core machine; no sleep is an assertion.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
import types
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any

import pandas as pd
import pytest
from test_sweep import BASE, stable, write_study

import fwat_des as fd
from fwat_des.studies.study import make_study
from fwat_des.studies.sweep import FAULTS_ENV, SweepError, run_study

ROOT = Path(__file__).resolve().parents[1]
linux_only = pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="reads /proc")


# --------------------------------------------------------------------------------------
# helpers: processes and polling


def wait_until(condition: Callable[[], bool], timeout: float, step: float = 0.05) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if condition():
            return True
        time.sleep(step)
    return condition()


def poll(value: Callable[[], Any], timeout: float, step: float = 0.05) -> Any:
    """The first value of ``value()`` that is not None, or None after ``timeout`` seconds."""
    end = time.monotonic() + timeout
    while (found := value()) is None and time.monotonic() < end:
        time.sleep(step)
    return found


def children(pid: int) -> list[int]:
    found: list[int] = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            found += [int(c) for c in (task / "children").read_text().split()]
        except OSError:
            pass
    return found


def descendants(pid: int) -> set[int]:
    out: set[int] = set()
    todo = children(pid)
    while todo:
        c = todo.pop()
        if c not in out:
            out.add(c)
            todo += children(c)
    return out


def alive(pid: int) -> bool:
    """Running (a zombie is dead: it only waits for whoever adopted it to reap it)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def kill_all(pids) -> None:
    for pid in pids:
        try:
            os.kill(pid, signal.SIGKILL)
        except OSError:
            pass


def workers_of(pid: int) -> list[int]:
    """The process-pool workers under ``pid``: the children of its fork server."""
    for c in children(pid):
        try:
            cmdline = Path(f"/proc/{c}/cmdline").read_bytes()
        except OSError:
            continue
        if b"multiprocessing.forkserver" in cmdline:
            return [w for w in children(c) if alive(w)]
    return []


def parts(out: Path) -> int:
    return len(list((out / ".parts").glob("*.json"))) if (out / ".parts").is_dir() else 0


def start_sweep(study: Path, out: Path, *extra: str) -> subprocess.Popen:
    """``fwat-des sweep`` in its own session (so that a signal to its group spares pytest)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT), FAULTS_ENV: "1"}
    cmd = [sys.executable, "-m", "fwat_des", "sweep", str(study), "--out", str(out)]
    return subprocess.Popen(
        [*cmd, "--no-figures", *extra],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


# --------------------------------------------------------------------------------------
# executor faults are retried


@linux_only
@pytest.mark.slow
def test_workers_killed_from_outside_lose_no_run(monkeypatch, tmp_path):
    """SIGKILL a busy pool worker four times, each time after the sweep has recorded one more
    run. Before, the runs that were running alone when their worker was killed were recorded
    ``crashed`` (and --resume kept them); now each is run again and every run is ``ok``, the
    killed ones with ``attempts`` > 1, and the rows are those of a sweep without faults.
    (``fault:slow`` runs take 1 s: a kill lands in one.)"""
    grid = {"name": ["fault:slow"], "network.delay.value": [0.0, 0.004]}
    monkeypatch.delenv(FAULTS_ENV, raising=False)
    reference = fd.sweep(BASE, grid, repeats=6, workers=1)  # the same seeds, no sleep
    monkeypatch.setenv(FAULTS_ENV, "1")
    study = make_study(BASE, grid, repeats=6)
    out = tmp_path / "sweep"
    kills: list[int] = []

    def a_worker() -> int | None:
        found = workers_of(os.getpid())
        return found[0] if found else None

    def killer() -> None:
        while len(kills) < 4:
            seen = parts(out)
            if not wait_until(lambda s=seen: parts(out) > s, 60):
                return
            victim = poll(a_worker, 30)
            try:
                os.kill(victim, signal.SIGKILL)
            except (TypeError, ProcessLookupError):  # none found, or it just ended
                continue
            kills.append(victim)

    thread = threading.Thread(target=killer, daemon=True)
    thread.start()
    rows = run_study(study, out, workers=2)
    thread.join(60)
    assert len(kills) == 4
    assert "crashed" not in set(rows["status"])
    assert rows["attempts"].max() >= 2 and rows["attempts"].min() == 1
    pd.testing.assert_frame_equal(
        stable(rows).drop(columns="attempts"), stable(reference).drop(columns="attempts")
    )


def test_a_run_that_kills_its_worker_alone_every_time_is_crashed_after_three(monkeypatch):
    monkeypatch.setenv(FAULTS_ENV, "1")
    rows = fd.sweep(BASE, {"name": ["fine", "fault:exit"]}, repeats=1, workers=2)
    assert rows["status"].tolist() == ["ok", "crashed"]
    assert rows["attempts"].tolist()[1] >= 3
    assert "died each time it ran alone (3 times)" in rows["error"].iloc[1]


def _closing_cluster_sweep(tmp_path, study, client, cluster, when: Callable[[], bool]):
    closer = threading.Thread(target=lambda: wait_until(when, 60) and cluster.close(), daemon=True)
    closer.start()
    try:
        with pytest.raises(SweepError) as info:
            run_study(study, tmp_path / "sweep", executor=client.get_executor(), workers=2)
    finally:
        closer.join(60)
    return info.value


@pytest.mark.slow
def test_a_closed_dask_cluster_records_no_crash_and_resume_finishes(monkeypatch, tmp_path):
    """Close the Dask cluster mid-sweep. Before, the healthy runs in flight were recorded
    ``crashed`` (CancelledError) and --resume with a new cluster kept them; now they are not
    recorded, the sweep stops saying so, and --resume on a new cluster gives every run."""
    distributed = pytest.importorskip("distributed")
    monkeypatch.setenv(FAULTS_ENV, "1")
    grid = {"name": ["fault:slow"], "network.delay.value": [0.0, 0.004]}
    study = make_study(BASE, grid, repeats=4)
    out = tmp_path / "sweep"

    def cluster():
        return distributed.LocalCluster(
            n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None
        )

    with cluster() as first, distributed.Client(first) as client:
        error = _closing_cluster_sweep(tmp_path, study, client, first, lambda: parts(out) >= 2)
    assert "saved in" in str(error) and error.saved is not None and 2 <= error.saved < 8
    kept = pd.read_parquet(out / "runs.parquet")
    assert set(kept["status"]) == {"ok"}  # nothing recorded crashed
    with cluster() as second, distributed.Client(second) as client:
        rows = run_study(study, out, executor=client.get_executor(), workers=2, resume=True)
    assert rows["status"].tolist() == ["ok"] * 8
    with cluster() as third, distributed.Client(third) as client:
        whole = fd.sweep(BASE, grid, repeats=4, executor=client.get_executor(), workers=2)
    pd.testing.assert_frame_equal(stable(rows), stable(whole))


class VanishedClientExecutor(ThreadPoolExecutor):
    """What a Dask executor is once its client gave up reconnecting to a scheduler that is
    gone: the futures it handed out never resolve, and its client says ``closed``."""

    def __init__(self):
        super().__init__(1)
        self._client = types.SimpleNamespace(status="running")

    def submit(self, fn, /, *args, **kwargs):
        self._client.status = "closed"
        return Future()  # never resolved


def test_an_executor_whose_client_is_gone_stops_the_sweep(monkeypatch, tmp_path):
    """Before, the sweep waited forever on futures that a closed Dask client never
    resolves (seen with a TCP scheduler closed mid-sweep)."""
    import fwat_des.studies.executor as executors

    monkeypatch.setattr(executors, "PROBE_S", 0.05)
    study = make_study(BASE, {"protocol.law": ["fwat"]}, repeats=2)
    raised: list[BaseException] = []

    def sweep() -> None:  # in a thread, so that a hang is a failure and not a stuck suite
        try:
            run_study(study, tmp_path / "sweep", executor=VanishedClientExecutor())
        except BaseException as exc:  # looked at below
            raised.append(exc)

    thread = threading.Thread(target=sweep, daemon=True)
    thread.start()
    thread.join(60)
    assert not thread.is_alive(), "the sweep still waits on futures that never resolve"
    assert isinstance(raised[0], SweepError), raised
    assert "the Dask client is closed" in str(raised[0]) and "0 of 2 runs saved" in str(raised[0])


@linux_only
@pytest.mark.slow
def test_a_dask_worker_killed_from_outside_is_run_again(monkeypatch, tmp_path):
    """A Dask worker process killed under a run, with the scheduler told to give up at once
    (``allowed-failures = 0``, so that the future fails with KilledWorker): before, the run
    was recorded ``crashed``; now it is run again."""
    distributed = pytest.importorskip("distributed")
    dask = pytest.importorskip("dask")
    monkeypatch.setenv(FAULTS_ENV, "1")
    study = make_study(BASE, {"name": ["fault:slow"]}, repeats=4)
    out = tmp_path / "sweep"
    with (
        dask.config.set({"distributed.scheduler.allowed-failures": 0}),
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        pids = list(client.run(os.getpid).values())
        killed = threading.Thread(
            target=lambda: wait_until(lambda: parts(out) >= 1, 60) and os.kill(pids[0], 9),
            daemon=True,
        )
        killed.start()
        rows = run_study(study, out, executor=client.get_executor(), workers=2)
        killed.join(60)
    assert rows["status"].tolist() == ["ok"] * 4, rows[["status", "error", "attempts"]]
    assert rows["attempts"].max() == 2


# --------------------------------------------------------------------------------------
# interrupts: quick, quiet, honest about what is kept


def test_an_interrupted_sweep_without_out_does_not_offer_resume(monkeypatch):
    """``fd.sweep(..., out=None)`` keeps nothing: its interrupt must not say the rows are
    saved or offer --resume."""
    from fwat_des.studies.sweep import SweepInterrupted

    monkeypatch.setenv(FAULTS_ENV, "1")
    # Python's own Ctrl-C handler, whatever an earlier test's library left installed (the full
    # suite once hung here: the SIGINT never became a KeyboardInterrupt)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    main = threading.main_thread().ident
    timer = threading.Timer(1.5, signal.pthread_kill, (main, signal.SIGINT))  # a real Ctrl-C
    timer.start()
    try:
        with pytest.raises(SweepInterrupted) as info:
            # (the time limit only bounds the test should the interrupt be lost: it then
            # fails, the runs ending `timeout`, instead of waiting for ever)
            fd.sweep(BASE, {"name": ["fault:hang"]}, repeats=2, workers=1, timeout=60.0)
    finally:
        timer.cancel()
        signal.signal(signal.SIGINT, previous)
    text = str(info.value)
    assert "not kept" in text and "resume" not in text and "saved" not in text


def test_a_broken_sweep_without_out_does_not_offer_resume(monkeypatch):
    monkeypatch.setenv(FAULTS_ENV, "1")
    with pytest.raises(SweepError) as info:
        fd.sweep(BASE, {"name": ["fault:exit"], "network.loss.p": [0.0, 0.1, 0.2]}, repeats=1)
    text = str(info.value)
    assert "every worker process dies" in text
    assert "not kept" in text and "resume" not in text


@linux_only
@pytest.mark.parametrize(
    ("fault", "signals"),
    [
        ("fault:hang", [signal.SIGINT]),
        ("fault:stuck", [signal.SIGINT, signal.SIGINT]),
        ("fault:hang", [signal.SIGTERM]),
    ],
    ids=["ctrl-c", "ctrl-c-twice", "sigterm"],
)
def test_ctrl_c_cancels_queued_runs_and_exits_at_once(tmp_path, fault, signals):
    """Ctrl-C at a terminal (SIGINT to the whole group) with four runs done, two running
    forever and two queued. Before, the parent waited for the running runs, the queued ones
    started after the interrupt, and a second Ctrl-C printed tracebacks. Now: exit 130 with
    one line saying what is saved and how to continue, no traceback, no process left.
    ``fault:hang`` sees the stop flag at its next check; ``fault:stuck`` never checks, and
    the second Ctrl-C ends its workers at once. SIGTERM to the group (which kills the
    workers outright) is the same, with exit 143. The 20 s bound is ~10× what it takes."""
    study = write_study(tmp_path, grid={"name": ["fault:slow", fault]}, repeats=4)
    out = tmp_path / "out"
    proc = start_sweep(study, out, "--workers", "2")
    tree: set[int] = set()
    try:
        assert wait_until(lambda: parts(out) >= 4 or proc.poll() is not None, 120)
        tree = descendants(proc.pid)
        start = time.monotonic()
        for signum in signals:
            os.killpg(proc.pid, signum)
            time.sleep(0.2)
        _, err = proc.communicate(timeout=20)
        elapsed = time.monotonic() - start
    finally:
        proc.kill()
        kill_all(tree | descendants(proc.pid))
    assert proc.returncode == 128 + signals[0], err
    assert elapsed < 20
    assert "Traceback" not in err
    assert f"interrupted: 4 of 8 runs saved in {out}" in err
    assert f"continue with fwat-des sweep {study} --out {out} --resume" in err
    assert wait_until(lambda: not any(alive(p) for p in tree), 30)


@linux_only
def test_sigterm_to_the_sweep_process_is_ctrl_c(tmp_path):
    """SIGTERM to the sweep's process alone. Before, it died at once and left the fork
    server, both workers and the resource tracker running; now it stops like Ctrl-C (exit
    143, what is saved said) and takes its processes with it."""
    study = write_study(tmp_path, grid={"name": ["fault:hang"]}, repeats=4)
    out = tmp_path / "out"
    proc = start_sweep(study, out, "--workers", "2")
    tree: set[int] = set()
    try:
        assert wait_until(lambda: len(workers_of(proc.pid)) == 2 or proc.poll() is not None, 120)
        tree = descendants(proc.pid)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=20)
    finally:
        proc.kill()
        kill_all(tree | descendants(proc.pid))
    assert proc.returncode == 143, err
    assert "Traceback" not in err and "interrupted: 0 of 4 runs saved" in err
    assert wait_until(lambda: not any(alive(p) for p in tree), 30)


@linux_only
def test_no_process_outlives_a_killed_sweep(tmp_path):
    """SIGKILL to the sweep's process alone (no cleanup can run): before, the fork server,
    both workers and the resource tracker stayed alive indefinitely; now the workers see the
    sweep's pipe close and exit, and the fork server and the tracker follow."""
    study = write_study(tmp_path, grid={"name": ["fault:hang"]}, repeats=4)
    out = tmp_path / "out"
    proc = start_sweep(study, out, "--workers", "2")
    tree: set[int] = set()
    try:
        assert wait_until(lambda: len(workers_of(proc.pid)) == 2 or proc.poll() is not None, 120)
        tree = descendants(proc.pid)
        assert len(tree) >= 4  # fork server, resource tracker, two workers
        proc.kill()
        proc.wait(20)
        gone = wait_until(lambda: not any(alive(p) for p in tree), 30)
    finally:
        kill_all(tree)
    assert gone, [p for p in tree if alive(p)]
