"""Where a sweep's runs go, and what happens when a worker or the executor itself is lost.

The sweep's own executor is a process pool on the ``forkserver`` context (``spawn`` where
there is none), so that workers never inherit threads. Its workers

* ignore SIGINT: Ctrl-C at a terminal reaches the whole process group, and it is the
  parent that decides what stops (see :meth:`Pool.stop`);
* exit when the sweep's process dies, however it dies (SIGKILL included): each holds the
  reading end of a pipe whose only writer is the sweep, and a thread exits the worker when
  that pipe closes (on Linux, ``PR_SET_PDEATHSIG`` also kills a worker whose parent, the
  fork server, dies). The fork server and the resource tracker then exit by themselves, as
  the workers held them;
* see a shared stop flag, checked by every run at every log row (:func:`stop_requested`).

:func:`drive` keeps a window of runs in flight and sorts out what comes back. An *executor
fault* is not a run's fault: a run lost because the pool broke while other runs were in
flight, because the executor cancelled it or lost its connection (a Dask cluster closed or
unreachable), or because Dask gave up on its workers (``KilledWorker``) is run again. After
a process pool breaks, the runs that were in flight are run again one at a time: one that
breaks the pool while it runs alone has killed its worker, and after it has done so on
:data:`CRASH_ATTEMPTS` attempts it is recorded ``crashed``. A run the executor loses
(cancelled, connection lost) :data:`LOSS_ATTEMPTS` times stops the sweep with
:class:`SweepError`; it is not recorded, so ``--resume`` runs it.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
from collections import Counter, deque
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import (
    ALL_COMPLETED,
    FIRST_COMPLETED,
    BrokenExecutor,
    CancelledError,
    Executor,
    Future,
)
from concurrent.futures import wait as wait_futures
from contextlib import suppress
from pathlib import Path
from typing import Any

from ..model.machine import cores
from ..output.interrupts import deferred_signals, raise_swallowed
from .study import Run

__all__ = [
    "CRASH_ATTEMPTS",
    "LOSS_ATTEMPTS",
    "Pool",
    "SweepError",
    "default_workers",
    "drive",
    "stop_requested",
]

#: a run that kills its worker alone on this many attempts is recorded ``crashed``
CRASH_ATTEMPTS = 3
#: a run the executor loses this many times (cancelled, connection lost) stops the sweep
LOSS_ATTEMPTS = 3
#: this many runs crashed before any run came back means the workers cannot start
SYSTEMIC_CRASHES = 3
#: seconds the runs in flight get, after an interrupt, to see the stop flag and return
STOP_GRACE_S = 2.0
#: seconds between checks that a caller's executor is still there, while runs are in flight
PROBE_S = 5.0
#: what a run stopped by the stop flag returns instead of a row (never recorded)
CANCELLED = "cancelled"
#: exit status of a worker whose sweep process died
EXIT_ORPHANED = 75
PR_SET_PDEATHSIG = 1  # from <linux/prctl.h>


class SweepError(RuntimeError):
    """A sweep that could not go on (its executor broke or keeps losing runs): ``reason``,
    and once the sweep has stopped, ``saved`` of ``total`` runs recorded in ``directory``
    (None: no ``out`` was given, nothing was kept)."""

    def __init__(
        self,
        reason: str,
        saved: int | None = None,
        total: int | None = None,
        directory: Path | None = None,
    ):
        self.reason, self.saved, self.total, self.directory = reason, saved, total, directory
        shown = reason if saved is None else f"{reason}; {saved_text(saved, total, directory)}"
        super().__init__(shown)


def saved_text(saved: int, total: int | None, directory: Path | None) -> str:
    """``K of N runs saved in DIR ...``: what an interrupted or broken sweep leaves."""
    if directory is None:
        return f"{saved} of {total} runs done, not kept (no out directory was given)"
    return f"{saved} of {total} runs saved in {directory} (run again with resume to finish)"


# --------------------------------------------------------------------------------------
# the worker side

_stop_flag: Any = None  # the pool's shared flag, in a worker of the sweep's own pool


def stop_requested() -> bool:
    """Whether the sweep that owns this worker asked its runs to stop (after Ctrl-C)."""
    return _stop_flag is not None and bool(_stop_flag.value)


def _worker_init(stop_flag: Any, parent_alive: Any) -> None:
    global _stop_flag
    _stop_flag = stop_flag
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _die_with_parent()
    threading.Thread(
        target=_exit_when_closed, args=(parent_alive,), name="sweep-parent-watch", daemon=True
    ).start()


def _die_with_parent() -> None:
    """On Linux: SIGKILL this process when its parent (the fork server) dies."""
    if not sys.platform.startswith("linux"):
        return
    import ctypes

    with suppress(OSError, AttributeError):
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)


def _exit_when_closed(parent_alive: Any) -> None:
    """Block on the pipe the sweep holds open (it never writes): it closes when the sweep's
    process ends, and then this worker ends too, whatever run it is in."""
    with suppress(EOFError, OSError):
        parent_alive.recv_bytes()
    os._exit(EXIT_ORPHANED)


# --------------------------------------------------------------------------------------
# executors


def _pool_context() -> Any:
    import multiprocessing as mp

    if "forkserver" in mp.get_all_start_methods():
        ctx = mp.get_context("forkserver")
        ctx.set_forkserver_preload(
            ["fwat_des.engine.simulation", "fwat_des.studies.worker", "fwat_des.studies.measures"]
        )
        return ctx
    return mp.get_context("spawn")


def default_workers() -> int:
    """One worker per core this process may run on."""
    return cores()


class Pool:
    """The executor a sweep submits to: its own process pool (restartable, stoppable) or the
    caller's (whose running tasks it can only cancel)."""

    def __init__(self, executor: Executor | None, workers: int):
        self.own = executor is None
        self.workers = workers
        if executor is None:
            self.context = _pool_context()
            self.stop_flag = self.context.RawValue("b", 0)
            self.alive_r, self.alive_w = self.context.Pipe(duplex=False)
            executor = self._new()
        self.executor = executor

    def _new(self) -> Executor:
        from concurrent.futures import ProcessPoolExecutor

        return ProcessPoolExecutor(
            max_workers=self.workers,
            mp_context=self.context,
            initializer=_worker_init,
            initargs=(self.stop_flag, self.alive_r),
        )

    def submit(self, fn: Callable[[Any], Any], task: Any) -> Future:
        return self.executor.submit(fn, task)

    def gone(self) -> str | None:
        """Why the caller's executor can run nothing more (None: it can, as far as we know).

        A Dask client that gave up reconnecting to its scheduler never resolves the futures
        its executor handed out; its ``status`` says so. (The executor's client is not
        public: it is looked up by duck typing.)
        """
        client = getattr(self.executor, "_client", None)
        status = getattr(client, "status", None)
        if status in ("closing", "closed"):
            return f"the Dask client is {status} (its scheduler is gone)"
        return None

    def restart(self) -> None:
        if not self.own:
            raise SweepError("the executor broke (a worker died) and is not the sweep's to restart")
        # End the broken pool's workers first: Python 3.11's pool, while it marks itself
        # broken, can start one more worker for a concurrent submit and then wait forever
        # for it to exit, and shutdown() would wait on that.
        self._kill_workers()
        self.executor.shutdown(wait=True, cancel_futures=True)
        self.executor = self._new()

    def _kill_workers(self) -> None:
        # concurrent.futures has no public way to end its workers before Python 3.14
        for process in list((getattr(self.executor, "_processes", None) or {}).values()):
            with suppress(OSError, ValueError, AttributeError):
                process.kill()

    def close(self) -> None:
        """After a sweep that finished: let the workers exit."""
        if self.own:
            self.executor.shutdown(wait=True)
            self._release()

    def stop(self, inflight: Iterable[Future], grace: float = STOP_GRACE_S) -> None:
        """Stop at once: raise the stop flag (a run not started returns as it starts, a
        running one at its next log row), give the runs ``grace`` seconds, then end the
        workers. A second Ctrl-C cuts the grace short. A caller's executor only has our
        futures cancelled."""
        futures = list(inflight)
        if not self.own:
            if not self.gone():  # a gone client's futures cannot be cancelled (it logs errors)
                for future in futures:
                    future.cancel()
            return
        # Our own futures are not cancelled one by one: Python 3.11's pool, broken later,
        # would fail on them (InvalidStateError in its thread). The runs not started see the
        # flag as they start, and return at once.
        self.stop_flag.value = 1
        with suppress(KeyboardInterrupt):
            wait_futures(futures, timeout=grace)
        with suppress(KeyboardInterrupt), deferred_signals():
            self._kill_workers()
            self.executor.shutdown(wait=True, cancel_futures=True)
            self._release()

    def _release(self) -> None:
        for end in (self.alive_w, self.alive_r):
            end.close()


# --------------------------------------------------------------------------------------
# faults


def _fault_kind(exc: BaseException) -> str:
    """``broken`` (a process pool lost a worker), ``killed`` (Dask lost the run's workers),
    ``lost`` (cancelled, connection lost or timed out: the executor's fault) or ``error``."""
    if isinstance(exc, BrokenExecutor):
        return "broken"
    if type(exc).__name__ == "KilledWorker":  # distributed.KilledWorker, not imported here
        return "killed"
    if isinstance(exc, CancelledError | OSError | TimeoutError | EOFError):
        return "lost"
    return "error"


def _describe(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


# --------------------------------------------------------------------------------------
# the parent side


def drive(
    pool: Pool,
    todo: Sequence[Run],
    submit: Callable[[Pool, Run, int], Future],
    record: Callable[[Run, Mapping[str, Any], int], None],
    *,
    window: int,
) -> None:
    """Run ``todo`` on ``pool`` keeping ``window`` runs in flight: ``submit(pool, run,
    attempt)`` starts one (``attempt`` counts from 1; it must reach the task, so that an
    executor that names tasks by their arguments, as Dask does, does not hand back the
    failed attempt), ``record(run, result, attempts)`` records it when it finishes. The
    pool is closed (or stopped) on the way out.

    Raises :class:`SweepError` when the executor cannot go on, KeyboardInterrupt when
    interrupted; either way the runs in flight are stopped first and nothing of them is
    recorded, but what finished for real before they stopped.
    """
    driver = _Driver(pool, todo, submit, record, window)
    try:
        driver.run()
    except BaseException:
        pool.stop(driver.inflight)
        driver.record_finished()
        raise
    pool.close()


class _Driver:
    def __init__(self, pool, todo, submit, record, window):
        self.pool = pool
        self.submit_run = submit
        self.record_row = record
        self.window = window
        self.queue: deque[Run] = deque(todo)
        self.suspects: deque[Run] = deque()  # lost with others in flight: run again alone
        self.inflight: dict[Future, Run] = {}
        self.attempts: Counter[str] = Counter()
        self.deaths: Counter[str] = Counter()
        self.losses: Counter[str] = Counter()
        self.completed = 0  # runs that came back from a worker
        self.crashed = 0

    def run(self) -> None:
        while self.queue or self.suspects or self.inflight:
            if self.suspects and not self.inflight:
                self.run_alone(self.suspects.popleft())
                continue
            broken = False
            while self.queue and not self.suspects and len(self.inflight) < self.window:
                run = self.queue.popleft()
                future = self.submit(run)
                if future is None:  # the pool broke since the last wait: run never started
                    self.queue.appendleft(run)
                    broken = True
                    break
                self.inflight[future] = run
            done = self.wait(FIRST_COMPLETED)
            for future in sorted(done, key=lambda f: self.inflight[f].index):
                broken |= self.settle(self.inflight.pop(future), future, alone=False)
            if broken:
                wait_futures(list(self.inflight))  # a broken pool fails every future it holds
                for future, run in sorted(self.inflight.items(), key=lambda kv: kv[1].index):
                    self.settle(run, future, alone=False)
                self.inflight.clear()
                self.suspects = deque(sorted(self.suspects, key=lambda r: r.index))
                self.pool.restart()

    def run_alone(self, run: Run) -> None:
        future = self.submit(run)
        if future is None:
            self.suspects.appendleft(run)
            self.pool.restart()
            return
        self.inflight[future] = run
        self.wait(ALL_COMPLETED)
        del self.inflight[future]
        if self.settle(run, future, alone=True):
            self.pool.restart()

    def wait(self, until: str) -> set[Future]:
        """Wait for the runs in flight (the first or all), checking every :data:`PROBE_S`
        seconds that the executor is still there (and that no interrupt was swallowed)."""
        while self.inflight:
            raise_swallowed()  # (an interrupt some import swallowed: stop all the same)
            done, pending = wait_futures(list(self.inflight), timeout=PROBE_S, return_when=until)
            if (done and until == FIRST_COMPLETED) or not pending:
                return done
            why = self.pool.gone()
            if why:
                raise SweepError(f"the executor is gone: {why}")
        return set()

    def submit(self, run: Run) -> Future | None:
        try:
            future = self.submit_run(self.pool, run, self.attempts[run.run_id] + 1)
        except BrokenExecutor:
            if not self.pool.own:
                raise SweepError("the executor broke (a worker died)") from None
            return None
        except Exception as exc:
            raise SweepError(f"the executor refused a run ({_describe(exc)})") from None
        self.attempts[run.run_id] += 1
        return future

    def settle(self, run: Run, future: Future, *, alone: bool) -> bool:
        """Record, retry or give up on a run whose future is done; True if the pool broke."""
        try:
            result = future.result()
        except Exception as exc:  # every executor fault is sorted out in fault()
            return self.fault(run, exc, alone=alone)
        self.completed += 1
        self.record(run, result)
        return False

    def fault(self, run: Run, exc: Exception, *, alone: bool) -> bool:
        kind, rid = _fault_kind(exc), run.run_id
        if kind == "broken" and not alone:
            self.suspects.append(run)  # not known to be its fault: run again alone
        elif kind in ("broken", "killed"):
            self.deaths[rid] += 1
            if self.deaths[rid] < CRASH_ATTEMPTS:
                (self.suspects if kind == "broken" else self.queue).appendleft(run)
            elif kind == "broken":
                self.record_crash(
                    run,
                    f"its worker process died each time it ran alone ({self.deaths[rid]} times)",
                )
            else:
                self.record_crash(
                    run,
                    f"its worker died on each of {self.deaths[rid]} attempts ({_describe(exc)})",
                )
        elif kind == "lost":
            self.losses[rid] += 1
            if self.losses[rid] >= LOSS_ATTEMPTS:
                raise SweepError(
                    f"the executor lost run {rid} {self.losses[rid]} times ({_describe(exc)})"
                )
            self.queue.appendleft(run)
        else:
            self.record_crash(run, _describe(exc))
        return kind == "broken"

    def record(self, run: Run, result: Mapping[str, Any]) -> None:
        self.record_row(run, result, self.attempts[run.run_id])

    def record_crash(self, run: Run, why: str) -> None:
        self.record(run, {"status": "crashed", "error": why})
        self.crashed += 1
        if self.completed == 0 and self.crashed >= SYSTEMIC_CRASHES:
            raise SweepError(
                "every worker process dies before it returns a run: in a script, call the "
                "sweep under `if __name__ == '__main__':` (the workers import the main module)"
            )

    def record_finished(self) -> None:
        """After a stop: record the runs in flight that finished for real meanwhile."""
        for future, run in sorted(self.inflight.items(), key=lambda kv: kv[1].index):
            if future.done() and not future.cancelled() and future.exception() is None:
                result = future.result()
                if result.get("status") != CANCELLED:
                    self.record(run, result)
        self.inflight.clear()
