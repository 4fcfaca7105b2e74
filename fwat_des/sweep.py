"""Sweeps (SPEC §6): run every grid point of a study, with repeats, through an executor.

``fd.sweep(sc, grid={...}, repeats=10, executor=None)`` returns one row per run: every axis
as its own column, ``repeat``, ``seed``, ``status`` (``ok | diverged | failed | crashed |
timeout``), every metric, the study's measures, ``error`` and ``run_id``. Rows are sorted by
run identity (grid order, then repeat), never by completion, and each run's seed comes from
the base seed and the run's identity (:func:`fwat_des.study.run_seed`): 1, 2 or N workers,
or a Dask cluster, give the same rows (all but ``wall_time_s``).

Robustness. A run that raises is caught in its worker and recorded ``failed`` with the error
text. A run over the time limit is stopped in its worker (the engine's progress callback
checks the clock at every log row, and in a process-pool worker a SIGALRM backs it up) and
recorded ``timeout``. A run that kills its worker process (``os._exit``, a segfault, the OOM
killer) breaks a process pool: the pool is restarted, and the runs that were in flight are
run again one at a time, so that the one that kills its worker again is recorded
``crashed`` and every other run completes. An executor that loses a task otherwise (a Dask
``KilledWorker``) records it ``crashed``. The default executor is a process pool on the
``forkserver`` context (``spawn`` where there is none), so that workers never inherit threads.

Test hook (not part of the scenario schema): with the environment variable
``FWAT_DES_SWEEP_FAULTS=1`` in the process that starts the sweep, a run whose scenario
``name`` is ``fault:exit`` kills its worker with ``os._exit``, ``fault:raise`` raises, and
``fault:hang`` sleeps until its time limit.
"""

from __future__ import annotations

import os
import sys
import time
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, BrokenExecutor, Executor, Future, wait
from pathlib import Path
from typing import Any

from .scenario import ScenarioError
from .study import Run, Study, make_study, run_scenario_dict
from .sweep_store import METRIC_COLUMNS, RUNS, RunStore, read_meta, write_meta

__all__ = ["SweepError", "execute_run", "run_study", "sweep", "table_columns"]

FAULTS_ENV = "FWAT_DES_SWEEP_FAULTS"
FAILED = ("failed", "crashed", "timeout")
#: this many runs crashing alone, before any run came back, means the workers cannot start
SYSTEMIC_CRASHES = 3


class SweepError(RuntimeError):
    """A sweep that could not go on (its executor broke); the rows so far are saved."""


class RunTimeout(Exception):
    """Raised inside a run that is over its time limit."""


# --------------------------------------------------------------------------------------
# the worker side


def execute_run(task: Mapping[str, Any]) -> dict[str, Any]:
    """Run one sweep task in a worker: ``status``, the metrics, the measures and ``error``.

    Never raises for a problem of the run itself (it becomes ``failed`` or ``timeout``).
    """
    from .engine import simulate
    from .scenario import load_scenario
    from .sweep_measures import apply_measures

    limit = task.get("timeout")
    out: dict[str, Any] = {"status": "failed", "error": None}
    try:
        with _deadline(limit) as progress:
            sc = load_scenario(task["scenario"], warn=False)
            if task.get("faults"):
                _inject_fault(sc.name, progress)
            res = simulate(sc, progress=progress)
            out.update({k: v for k, v in res.metrics.items() if k != "status"})
            out.update(apply_measures(res, task.get("measures", ())))
        out["status"] = res.metrics["status"]
    except RunTimeout:
        out = {"status": "timeout", "error": f"exceeded the time limit of {limit:g} s"}
    except Exception as exc:
        text = " ".join(str(exc).split())
        out = {
            "status": "failed",
            "error": f"{type(exc).__name__}: {text}" if text else type(exc).__name__,
        }
    return out


class _deadline:
    """A progress callback raising :class:`RunTimeout` after ``limit`` seconds (checked at
    every log row), backed by SIGALRM where the run is on a process's main thread."""

    def __init__(self, limit: float | None):
        self.limit = limit
        self.alarm = False

    def __enter__(self) -> Callable[[float], None] | None:
        if self.limit is None:
            return None
        end = time.monotonic() + self.limit

        def progress(_t: float) -> None:
            if time.monotonic() > end:
                raise RunTimeout

        import signal
        import threading

        if hasattr(signal, "setitimer") and threading.current_thread() is threading.main_thread():

            def on_alarm(_sig, _frame):
                raise RunTimeout

            self.previous = signal.signal(signal.SIGALRM, on_alarm)
            signal.setitimer(signal.ITIMER_REAL, self.limit)
            self.alarm = True
        return progress

    def __exit__(self, *exc: Any) -> None:
        if self.alarm:
            import signal

            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, self.previous)


def _inject_fault(name: str | None, progress: Callable[[float], None] | None) -> None:
    if name == "fault:exit":
        os._exit(70)
    if name == "fault:raise":
        raise RuntimeError("injected fault")
    if name == "fault:hang":
        while True:
            time.sleep(0.01)
            if progress is not None:
                progress(0.0)


# --------------------------------------------------------------------------------------
# executors


def _pool_context() -> Any:
    import multiprocessing as mp

    if "forkserver" in mp.get_all_start_methods():
        ctx = mp.get_context("forkserver")
        ctx.set_forkserver_preload(["fwat_des.engine", "fwat_des.sweep", "fwat_des.sweep_measures"])
        return ctx
    return mp.get_context("spawn")


class _Pool:
    """The executor a sweep submits to: its own process pool (restartable) or the caller's."""

    def __init__(self, executor: Executor | None, workers: int):
        self.own = executor is None
        self.workers = workers
        self.executor = executor if executor is not None else self._new()

    def _new(self) -> Executor:
        from concurrent.futures import ProcessPoolExecutor

        return ProcessPoolExecutor(max_workers=self.workers, mp_context=_pool_context())

    def submit(self, task: Mapping[str, Any]) -> Future:
        return self.executor.submit(execute_run, task)

    def restart(self) -> None:
        if not self.own:
            raise SweepError(
                "the executor broke (a worker died) and is not ours to restart; "
                "the rows so far are saved: run again with --resume"
            )
        self.executor.shutdown(wait=True, cancel_futures=True)
        self.executor = self._new()

    def close(self, cancel: bool = False) -> None:
        if self.own:
            self.executor.shutdown(wait=not cancel, cancel_futures=cancel)


def default_workers() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


# --------------------------------------------------------------------------------------
# the parent side


def table_columns(study: Study) -> list[str]:
    """The columns of the runs table, in order."""
    from .sweep_measures import measure_columns

    return (
        [a.name for a in study.axes]
        + ["repeat", "seed", "status"]
        + list(METRIC_COLUMNS)
        + measure_columns(list(study.measures))
        + ["error", "run_id"]
    )


def _row(run: Run, result: Mapping[str, Any]) -> dict[str, Any]:
    row = dict(run.columns)
    row.update(repeat=run.repeat, seed=run.seed)
    row.update(result)
    row["run_id"] = run.run_id
    return row


def _task(study: Study, run: Run, timeout: float | None, faults: bool) -> dict[str, Any]:
    return {
        "scenario": run_scenario_dict(study, run),
        "measures": list(study.measures),
        "timeout": timeout,
        "faults": faults,
    }


class _Progress:
    """A tqdm bar (runs done, failed, ETA) on stderr, only when asked or on a terminal."""

    def __init__(self, total: int, initial: int, enabled: bool | None):
        if enabled is None:
            isatty = getattr(sys.stderr, "isatty", None)
            enabled = bool(isatty and isatty())
        self.failed = 0
        self.bar = None
        if enabled and total > initial:
            from tqdm import tqdm

            self.bar = tqdm(
                total=total,
                initial=initial,
                file=sys.stderr,
                unit="run",
                desc="sweep",
                dynamic_ncols=True,
                smoothing=0.05,
            )

    def update(self, status: str) -> None:
        if status in FAILED:
            self.failed += 1
        if self.bar is not None:
            self.bar.set_postfix_str(f"failed {self.failed}", refresh=False)
            self.bar.update(1)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def run_study(
    study: Study,
    out: str | Path | None = None,
    *,
    executor: Executor | None = None,
    workers: int | None = None,
    resume: bool = False,
    timeout: float | None = None,
    progress: bool | None = None,
) -> Any:
    """Run every run of ``study`` not already recorded in ``out``; return the runs table.

    Parameters
    ----------
    study : Study
        From :func:`fwat_des.study.load_study` or :func:`fwat_des.study.make_study`.
    out : path, optional
        The sweep directory: ``runs.parquet`` (appended as runs finish) and ``sweep.json``.
        Without it the rows are kept in a temporary directory, removed at the end.
    executor : concurrent.futures.Executor, optional
        Where runs go (e.g. ``distributed.Client(...).get_executor()``); by default a
        process pool of ``workers`` processes, restarted if a worker dies.
    workers : int, optional
        Pool size (default: the CPUs available); with ``executor``, how many runs to keep in
        flight is 2 × workers (default 32).
    resume : bool
        Keep the rows already in ``out`` (same base scenario and measures; the grid and the
        repeats may have grown) and run only the missing runs.
    timeout : float, optional
        Per-run time limit in seconds (default the study's); a run over it is ``timeout``.
    progress : bool, optional
        Show a progress bar on stderr (default: only when stderr is a terminal).
    """
    import tempfile

    limit = timeout if timeout is not None else study.timeout
    faults = os.environ.get(FAULTS_ENV, "") not in ("", "0")
    scratch = None
    if out is None:
        scratch = tempfile.TemporaryDirectory(prefix="fwat-sweep-")
        out = scratch.name
    directory = Path(out)
    directory.mkdir(parents=True, exist_ok=True)
    order = {run.run_id: run.index for run in study.plan}
    store = RunStore(directory, table_columns(study), order)
    if resume and (directory / "sweep.json").is_file():
        _check_resumable(directory, study, store)
    elif any(directory.iterdir()):
        raise ScenarioError([("--out", f"{directory} is not empty (use --resume to finish it)")])
    write_meta(directory, study.describe())
    todo = [run for run in study.plan if run.run_id not in store.rows]
    n_workers = workers or (default_workers() if executor is None else 16)
    bar = _Progress(len(study.plan), len(study.plan) - len(todo), progress)
    try:
        if todo:
            pool = _Pool(executor, n_workers)
            cancel = True
            try:
                _drive(pool, study, todo, store, bar, limit, faults, window=2 * n_workers)
                cancel = False
            finally:
                pool.close(cancel=cancel)
        frame = store.finish()
    except BaseException:
        store.flush()
        raise
    finally:
        bar.close()
        if scratch is not None:
            scratch.cleanup()
    return frame


def _check_resumable(directory: Path, study: Study, store: RunStore) -> None:
    meta = read_meta(directory)
    if meta.get("fingerprint") != study.fingerprint():
        raise ScenarioError(
            [("--resume", f"{directory} holds a sweep of another base scenario or measures")]
        )
    found = store.load()
    stray = [rid for rid in found if rid not in store.order]
    if stray:
        raise ScenarioError(
            [
                (
                    "--resume",
                    f"{directory} holds {len(stray)} run(s) that are not in this study's grid "
                    "(values or axes were removed); use a new --out",
                )
            ]
        )


def _drive(
    pool: _Pool,
    study: Study,
    todo: Sequence[Run],
    store: RunStore,
    bar: _Progress,
    limit: float | None,
    faults: bool,
    *,
    window: int,
) -> None:
    """Submit ``todo`` keeping ``window`` runs in flight; record each row as it finishes.

    When the pool breaks, the runs in flight become suspects and are run again one at a time
    on a fresh pool: a suspect that breaks it again alone is the one that is ``crashed``.
    """
    queue = deque(todo)
    suspects: deque[Run] = deque()
    inflight: dict[Future, Run] = {}

    def record(run: Run, result: Mapping[str, Any]) -> None:
        row = _row(run, result)
        store.record(row)
        bar.update(row["status"])

    def crashed(run: Run, why: str) -> None:
        record(run, {"status": "crashed", "error": why})

    completed = 0  # runs that came back from a worker
    solo_crashes = 0
    while queue or suspects or inflight:
        if suspects and not inflight:
            run = suspects.popleft()
            future = pool.submit(_task(study, run, limit, faults))
            try:
                record(run, future.result())
                completed += 1
            except BrokenExecutor:
                crashed(run, "the worker process died while running it")
                solo_crashes += 1
                if completed == 0 and solo_crashes >= SYSTEMIC_CRASHES:
                    raise SweepError(
                        "every worker process dies before it returns a run: in a script, "
                        "call the sweep under `if __name__ == '__main__':` (the workers "
                        "import the main module); the rows so far are saved (--resume)"
                    ) from None
                pool.restart()
            except Exception as exc:
                crashed(run, f"{type(exc).__name__}: {exc}")
            continue
        broken = False
        while queue and not suspects and len(inflight) < window:
            run = queue.popleft()
            try:
                inflight[pool.submit(_task(study, run, limit, faults))] = run
            except BrokenExecutor:  # it broke since the last wait: this run never started
                queue.appendleft(run)
                broken = True
                break
        done, _ = wait(list(inflight), return_when=FIRST_COMPLETED)
        for future in done:
            run = inflight.pop(future)
            try:
                record(run, future.result())
                completed += 1
            except BrokenExecutor:
                broken = True
                suspects.append(run)
            except Exception as exc:
                crashed(run, f"{type(exc).__name__}: {exc}")
        if broken:
            wait(list(inflight))  # a broken pool fails every future it holds
            for future, run in sorted(inflight.items(), key=lambda kv: kv[1].index):
                try:
                    record(run, future.result())
                except Exception:
                    suspects.append(run)
            inflight.clear()
            suspects = deque(sorted(suspects, key=lambda r: r.index))
            pool.restart()


# --------------------------------------------------------------------------------------
# the public function


def sweep(
    sc: Any,
    grid: Mapping[str, Sequence[Any]] | None = None,
    repeats: int = 10,
    executor: Executor | None = None,
    *,
    cases: Mapping[str, Sequence[Mapping[str, Any]]] | None = None,
    common_seed: Sequence[str] = (),
    measures: Sequence[str] = (),
    workers: int | None = None,
    out: str | Path | None = None,
    resume: bool = False,
    timeout: float | None = None,
    progress: bool | None = None,
) -> Any:
    """Run a scenario over a grid of dotted-path axes, ``repeats`` times each (SPEC §6).

    Parameters
    ----------
    sc : Scenario, mapping or path
        The base scenario; its ``seed`` is the base seed of every run's derived seed.
    grid : mapping of str to list
        Axis → values, e.g. ``{"network.delay.value": [0.0, 0.01], "protocol.law": ["fwat",
        "pal"]}``; also the derived axes of :data:`fwat_des.study.DERIVED_AXES`.
    repeats : int
        Runs per grid point, each with its own seed.
    executor : concurrent.futures.Executor, optional
        Default: a process pool of ``workers`` processes.
    cases, common_seed, measures
        As in a study file: compound axes (``{name: [{"label": ..., "set": {...}}, ...]}``),
        axes left out of the seed (paired runs), extra columns (``"check"``, ...).
    out, resume, timeout, progress, workers
        See :func:`run_study`.

    Returns
    -------
    DataFrame
        One row per run, sorted by run identity (grid order, then repeat).

    Raises
    ------
    ScenarioError
        For a bad base scenario, axis or value — every problem, before anything runs.
    """
    study = make_study(
        sc,
        grid or {},
        repeats=repeats,
        cases=cases,
        common_seed=common_seed,
        measures=measures,
        timeout=timeout,
    )
    return run_study(
        study, out, executor=executor, workers=workers, resume=resume, progress=progress
    )


def is_sweep_dir(directory: Path) -> bool:
    return (directory / RUNS).is_file() and (directory / "sweep.json").is_file()
