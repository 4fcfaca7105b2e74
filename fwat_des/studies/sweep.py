"""Sweeps: run every grid point of a study, with repeats, through an executor.

``fd.sweep(sc, grid={...}, repeats=10, executor=None)`` returns one row per run: every axis
as its own column, ``repeat``, ``seed``, ``status`` (``ok | diverged | failed | crashed |
timeout``), every metric, the study's measures, ``error``, ``attempts`` (how many times the
run was started), ``time_limit_s`` (the limit it ran under, null for none) and ``run_id``.
Rows are sorted by run identity (grid order, then repeat), never by completion, and each
run's seed comes from the base seed and the run's identity
(:func:`fwat_des.studies.study.run_seed`): 1, 2 or N workers, or a Dask cluster, give the same rows
(all but ``wall_time_s`` and ``attempts``). Every column has one Arrow type whatever the
rows hold (``error`` is always a string column, ...).

Robustness. A run that raises is caught in its worker and recorded ``failed`` with the error
text. A run over the time limit is stopped in its worker (the engine's progress callback
checks the clock at every log row, and in a process-pool worker a SIGALRM backs it up) and
recorded ``timeout``. A run lost to an executor fault is not the run's fault and is run
again (:mod:`fwat_des.studies.executor`): a worker killed from outside, a Dask cluster closed
or unreachable, a ``KilledWorker``. A run that kills its worker process itself (``os._exit``,
a segfault, the OOM killer) breaks a process pool: the pool is restarted, the runs that were
in flight are run again one at a time, and the one that kills its worker while alone on
three attempts is recorded ``crashed``; every other run completes. A run the executor keeps
losing stops the sweep (:class:`SweepError`) with every finished row saved. The default
executor is a process pool whose workers exit when the sweep's process dies.

Interrupts. Ctrl-C (or SIGTERM, under the command line) cancels the runs not started at
once, stops the running ones at their next log row (their workers are ended after 2 s, or
at a second Ctrl-C) and raises :class:`SweepInterrupted`; every finished row stays saved.

Resume. With ``resume=True`` the rows in ``out`` are kept and only the rest runs: the runs
not recorded (never run, or lost to an executor fault); the ``timeout`` runs when the time
limit is now longer than the one they ran out of (or there is none); and, with
``retry_crashed=True``, the ``crashed`` runs. ``ok``, ``diverged`` and ``failed`` (raised by
the run itself) are results and are kept.

Test hook (not part of the scenario schema): with the environment variable
``FWAT_DES_SWEEP_FAULTS=1`` in the process that starts the sweep, a run whose scenario
``name`` is ``fault:exit`` kills its worker with ``os._exit``, ``fault:raise`` raises,
``fault:hang`` sleeps until its time limit (or the sweep stops it), ``fault:stuck`` sleeps
without calling the progress callback (as a run stuck in one long call would), and
``fault:slow`` sleeps :data:`SLOW_FAULT_S` seconds before it runs.
"""

from __future__ import annotations

import math
import os
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Executor, Future
from contextlib import suppress
from pathlib import Path
from typing import Any

from ..output.interrupts import Interrupted
from ..scenario.load import ScenarioError
from .executor import (
    CANCELLED,
    Pool,
    SweepError,
    default_workers,
    drive,
    saved_text,
    stop_requested,
)
from .progress import Progress
from .store import (
    META,
    RunStore,
    SweepWarning,
    directory_problems,
    read_meta,
    table_schema,
    write_meta,
)
from .study import Run, Study, make_study, run_scenario_dict

__all__ = [
    "SweepError",
    "SweepInterrupted",
    "SweepWarning",
    "execute_run",
    "run_study",
    "sweep",
    "table_columns",
    "table_schema",
]

FAULTS_ENV = "FWAT_DES_SWEEP_FAULTS"
#: how long a ``fault:slow`` run sleeps before it runs
SLOW_FAULT_S = 1.0


class SweepInterrupted(Interrupted):
    """A sweep stopped by Ctrl-C or SIGTERM: ``saved`` of ``total`` runs are recorded in
    ``directory`` (None: no ``out`` was given, and nothing was kept)."""

    def __init__(self, signum: int, saved: int, total: int, directory: Path | None):
        self.saved, self.total, self.directory = saved, total, directory
        super().__init__(signum, f"interrupted: {saved_text(saved, total, directory)}")


class RunTimeout(Exception):
    """Raised inside a run that is over its time limit."""


class RunStopped(Exception):
    """Raised inside a run that the sweep asked to stop."""


# --------------------------------------------------------------------------------------
# the worker side


def execute_run(task: Mapping[str, Any]) -> dict[str, Any]:
    """Run one sweep task in a worker: ``status``, the metrics, the measures and ``error``.

    Never raises for a problem of the run itself (it becomes ``failed`` or ``timeout``).
    """
    from ..engine.simulation import simulate
    from ..model.plugins import restore
    from ..scenario.load import load_scenario
    from .measures import apply_measures

    limit = task.get("timeout")
    out: dict[str, Any] = {"status": "failed", "error": None}
    try:
        restore(task.get("plugins"))  # this process's registrations, as the parent's
        with _deadline(limit) as progress:
            progress(0.0)  # stopped before it began
            sc = load_scenario(task["scenario"], warn=False)
            if task.get("faults"):
                _inject_fault(sc.name, progress)
            res = simulate(sc, progress=progress)
            out.update({k: v for k, v in res.metrics.items() if k != "status"})
            out.update(apply_measures(res, task.get("measures", ())))
        out["status"] = res.metrics["status"]
    except RunStopped:
        out = {"status": CANCELLED, "error": None}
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
    """The run's progress callback: raises :class:`RunStopped` once the sweep asks its runs
    to stop, and :class:`RunTimeout` after ``limit`` seconds (checked at every log row,
    backed by SIGALRM where the run is on a process's main thread)."""

    def __init__(self, limit: float | None):
        self.limit = limit
        self.alarm = False

    def __enter__(self) -> Callable[[float], None]:
        end = math.inf if self.limit is None else time.monotonic() + self.limit

        def progress(_t: float) -> None:
            if stop_requested():
                raise RunStopped
            if time.monotonic() > end:
                raise RunTimeout

        if self.limit is None:
            return progress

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


def _inject_fault(name: str | None, progress: Callable[[float], None]) -> None:
    if name == "fault:exit":
        os._exit(70)
    if name == "fault:raise":
        raise RuntimeError("injected fault")
    if name == "fault:stuck":
        while True:
            time.sleep(0.01)
    if name in ("fault:hang", "fault:slow"):
        end = time.monotonic() + (math.inf if name == "fault:hang" else SLOW_FAULT_S)
        while time.monotonic() < end:
            time.sleep(0.01)
            progress(0.0)


# --------------------------------------------------------------------------------------
# the table


def table_columns(study: Study) -> list[str]:
    """The columns of the runs table, in order (their types: :func:`table_schema`)."""
    return table_schema(study).names


def _row(run: Run, result: Mapping[str, Any], attempts: int, limit: float | None) -> dict:
    row = dict(run.columns)
    row.update(repeat=run.repeat, seed=run.seed)
    row.update(result)
    row.update(attempts=attempts, time_limit_s=limit, run_id=run.run_id)
    return row


def _task(study: Study, run: Run, timeout: float | None, faults: bool) -> dict[str, Any]:
    return {
        "scenario": run_scenario_dict(study, run),
        "measures": list(study.measures),
        "timeout": timeout,
        "faults": faults,
    }


def _to_run(row: Mapping[str, Any] | None, limit: float | None, retry_crashed: bool) -> bool:
    """Whether a run recorded as ``row`` (None: not recorded) runs again under ``resume``."""
    if row is None:
        return True
    if row["status"] == "crashed":
        return retry_crashed
    if row["status"] == "timeout":
        ran_out_of = row.get("time_limit_s")
        longer = isinstance(ran_out_of, int | float) and limit is not None and limit > ran_out_of
        return limit is None or longer
    return False


# --------------------------------------------------------------------------------------
# the parent side


def run_study(
    study: Study,
    out: str | Path | None = None,
    *,
    executor: Executor | None = None,
    workers: int | None = None,
    resume: bool = False,
    retry_crashed: bool = False,
    timeout: float | None = None,
    progress: bool | None = None,
) -> Any:
    """Run every run of ``study`` not already recorded in ``out``; return the runs table.

    Parameters
    ----------
    study : Study
        From :func:`fwat_des.studies.study.load_study` or :func:`fwat_des.studies.study.make_study`.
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
        repeats may have grown) and run the rest: what is not recorded, and the ``timeout``
        runs if the time limit is now longer.
    retry_crashed : bool
        With ``resume``: run the runs recorded ``crashed`` again too.
    timeout : float, optional
        Per-run time limit in seconds (default the study's); a run over it is ``timeout``.
    progress : bool, optional
        Progress on stderr: a bar on a terminal, otherwise a plain line a minute. Default:
        the bar on a terminal only.

    Raises
    ------
    ScenarioError
        ``out`` cannot take this study (before anything runs).
    SweepInterrupted
        Ctrl-C or SIGTERM; the finished rows are saved in ``out``.
    SweepError
        The executor cannot go on; the finished rows are saved in ``out``.
    """
    import tempfile

    limit = timeout if timeout is not None else study.timeout
    faults = os.environ.get(FAULTS_ENV, "") not in ("", "0")
    # what each task carries so that its worker holds this process's laws and models
    from ..model.plugins import PluginError, pool_state, state

    try:
        registrations = state(main_by_value=True) if executor is not None else pool_state()
    except PluginError as exc:
        raise ScenarioError([("plugins", str(exc))]) from None
    scratch = None
    if out is None:
        scratch = tempfile.TemporaryDirectory(prefix="fwat-sweep-")
        out = scratch.name
    directory = Path(out)
    problems = directory_problems(directory, resume, str(directory))
    if problems:
        raise ScenarioError(problems)
    store = RunStore(directory, table_schema(study), study.plan)
    if resume and (directory / META).is_file():
        _check_resumable(directory, study, store)
    directory.mkdir(parents=True, exist_ok=True)
    write_meta(directory, study.describe())
    todo = [r for r in study.plan if _to_run(store.rows.get(r.run_id), limit, retry_crashed)]
    n_workers = workers or (default_workers() if executor is None else 16)
    bar = Progress(len(study.plan), len(study.plan) - len(todo), progress)

    def submit(pool: Pool, run: Run, attempt: int) -> Future:
        task = _task(study, run, limit, faults)
        return pool.submit(execute_run, {**task, "attempt": attempt, "plugins": registrations})

    def record(run: Run, result: Mapping[str, Any], attempts: int) -> None:
        row = _row(run, result, attempts, limit)
        store.record(row)
        bar.update(row["status"])

    kept = None if scratch is not None else directory
    try:
        if todo:
            drive(Pool(executor, n_workers), todo, submit, record, window=2 * n_workers)
        frame = store.finish()
    except KeyboardInterrupt as exc:
        with suppress(KeyboardInterrupt):
            store.flush()
        signum = getattr(exc, "signum", 2)
        raise SweepInterrupted(signum, len(store.rows), len(study.plan), kept) from None
    except SweepError as exc:
        with suppress(KeyboardInterrupt):
            store.flush()
        raise SweepError(exc.reason, len(store.rows), len(study.plan), kept) from None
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
    for note in store.load():
        warnings.warn(note, SweepWarning, stacklevel=3)
    stray = [rid for rid in store.rows if rid not in store.order]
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
    retry_crashed: bool = False,
    timeout: float | None = None,
    progress: bool | None = None,
) -> Any:
    """Run a scenario over a grid of dotted-path axes, ``repeats`` times each.

    Parameters
    ----------
    sc : Scenario, mapping or path
        The base scenario; its ``seed`` is the base seed of every run's derived seed.
    grid : mapping of str to list
        Axis → values, e.g. ``{"network.delay.value": [0.0, 0.01], "protocol.law": ["fwat",
        "pal"]}``; also the derived axes of :data:`fwat_des.studies.study.DERIVED_AXES`.
    repeats : int
        Runs per grid point, each with its own seed.
    executor : concurrent.futures.Executor, optional
        Default: a process pool of ``workers`` processes.
    cases, common_seed, measures
        As in a study file: compound axes (``{name: [{"label": ..., "set": {...}}, ...]}``),
        axes left out of the seed (paired runs), extra columns (``"check"``, ...).
    out, resume, retry_crashed, timeout, progress, workers
        See :func:`run_study`.

    Returns
    -------
    DataFrame
        One row per run, sorted by run identity (grid order, then repeat).

    Raises
    ------
    ScenarioError
        For a bad base scenario, axis or value — every problem, before anything runs.
    SweepInterrupted, SweepError
        See :func:`run_study`.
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
        study,
        out,
        executor=executor,
        workers=workers,
        resume=resume,
        retry_crashed=retry_crashed,
        progress=progress,
    )
