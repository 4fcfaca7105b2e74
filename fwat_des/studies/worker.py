"""The worker side of a sweep: one run of the plan, in whatever process the executor runs
it — its registrations restored, its time limit and the sweep's stop request watched, its
result returned as plain data (:func:`execute_run`).

Test hook (not part of the scenario schema): with the environment variable
``FWAT_DES_SWEEP_FAULTS=1`` in the process that starts the sweep, a run whose scenario
``name`` is ``fault:exit`` kills its worker with ``os._exit``, ``fault:raise`` raises,
``fault:hang`` sleeps until its time limit (or the sweep stops it), ``fault:stuck`` sleeps
without calling the progress callback (as a run stuck in one long call would), and
``fault:slow`` sleeps :data:`SLOW_FAULT_S` seconds before it runs.

Imports: the engine, the scenario, studies.executor (the stop flag), studies.measures.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Mapping
from typing import Any

from .executor import CANCELLED, stop_requested

#: where a run's kept tables travel in its result (never a column of the runs table)
KEPT_KEY = "_kept"

FAULTS_ENV = "FWAT_DES_SWEEP_FAULTS"
#: how long a ``fault:slow`` run sleeps before it runs
SLOW_FAULT_S = 1.0


class RunTimeout(Exception):
    """Raised inside a run that is over its time limit."""


class RunStopped(Exception):
    """Raised inside a run that the sweep asked to stop."""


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
        if task.get("keep"):  # sent back with the row; the sweep's process writes them
            out[KEPT_KEY] = {table: getattr(res, table) for table in task["keep"]}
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
