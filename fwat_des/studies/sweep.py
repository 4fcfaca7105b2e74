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

The worker side (one run, its time limit, the test hook of injected faults):
:mod:`fwat_des.studies.worker`.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Mapping, Sequence
from concurrent.futures import Executor, Future
from contextlib import suppress
from pathlib import Path
from typing import Any

from ..output.interrupts import Interrupted
from ..scenario.load import ScenarioError
from .executor import (
    Pool,
    SweepError,
    default_workers,
    drive,
    saved_text,
)
from .kept import write_kept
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
from .worker import FAULTS_ENV, KEPT_KEY, execute_run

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


class SweepInterrupted(Interrupted):
    """A sweep stopped by Ctrl-C or SIGTERM: ``saved`` of ``total`` runs are recorded in
    ``directory`` (None: no ``out`` was given, and nothing was kept)."""

    def __init__(self, signum: int, saved: int, total: int, directory: Path | None):
        self.saved, self.total, self.directory = saved, total, directory
        super().__init__(signum, f"interrupted: {saved_text(saved, total, directory)}")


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
        "keep": list(study.keep),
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
    if out is None and study.keep:
        raise ScenarioError([("keep", "keeping tables needs a sweep directory (out=...)")])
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
        result = dict(result)
        tables = result.pop(KEPT_KEY, None)
        if tables:  # complete on disk before its row is recorded
            write_kept(directory, run.run_id, tables, run_scenario_dict(study, run))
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
    keep: Sequence[str] = (),
    axes: Mapping[str, Mapping[str, str]] | None = None,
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
    cases, common_seed, measures, keep
        As in a study file: compound axes (``{name: [{"label": ..., "set": {...}}, ...]}``),
        axes left out of the seed (paired runs), extra columns (``"check"``, ...), the
        tables of each finished run to keep in ``out`` (``["states"]``; read them back with
        :func:`fwat_des.load_study`).
    axes : mapping of str to mapping, optional
        Figure labels of some axes, as ``[sweep.axes]`` of a study file:
        ``{"network.delay.high": {"label": "largest delay", "unit": "s"}}``.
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
        keep=keep,
        axis_names=axes,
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
