"""SIGINT and SIGTERM as interrupts (every CLI verb), and renames that are never cut short."""

from __future__ import annotations

import os
import signal
import time

import pytest

from fwat_des.cli import main
from fwat_des.output.interrupts import (
    Interrupted,
    deferred_signals,
    exit_code,
    ignored_signals,
    signals_as_interrupts,
)


def test_sigterm_raises_interrupted_inside_and_the_old_handler_comes_back():
    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(Interrupted) as info, signals_as_interrupts():
        os.kill(os.getpid(), signal.SIGTERM)
        signal.sigtimedwait([], 0)  # let the handler run here, inside the block
    assert info.value.signum == signal.SIGTERM and exit_code(info.value) == 143
    assert isinstance(info.value, KeyboardInterrupt)  # what cleanup code already catches
    assert signal.getsignal(signal.SIGTERM) == before


def test_deferred_signals_deliver_after_the_block():
    done = []
    with pytest.raises(KeyboardInterrupt), deferred_signals():
        os.kill(os.getpid(), signal.SIGINT)
        signal.sigtimedwait([], 0)
        done.append("the block ran to its end")
    assert done == ["the block ran to its end"]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_ignored_signals_ignore_and_restore():
    with ignored_signals():
        os.kill(os.getpid(), signal.SIGINT)
        signal.sigtimedwait([], 0)
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_every_verb_exits_128_plus_the_signal(monkeypatch, tmp_path, capsys):
    """A verb stopped by SIGTERM exits 143 with one line and no traceback (before: exit 1,
    ``error: interrupted``, and SIGTERM was not caught at all)."""
    from fwat_des.cli import verbs as cli

    def stopped(_args):
        os.kill(os.getpid(), signal.SIGTERM)
        signal.sigtimedwait([], 0)
        return 0

    monkeypatch.setattr(cli, "cmd_check", stopped)
    (tmp_path / "s.toml").write_text("")
    assert main(["check", str(tmp_path / "s.toml")]) == 143
    assert capsys.readouterr().err == "interrupted\n"


def _swallowing_an_interrupt() -> None:
    """What a C extension's module set-up does with an exception raised inside it: prints
    ``Exception ignored`` and goes on."""
    try:
        os.kill(os.getpid(), signal.SIGINT)
        signal.sigtimedwait([], 0)  # (the handler runs here)
    except KeyboardInterrupt:
        pass


def test_an_interrupt_some_code_swallowed_is_raised_again_where_work_waits():
    from fwat_des.output.interrupts import raise_swallowed

    with signals_as_interrupts():
        raise_swallowed()  # (none came: nothing)
        _swallowing_an_interrupt()
        with pytest.raises(Interrupted) as info:
            raise_swallowed()
        assert info.value.signum == signal.SIGINT
        raise_swallowed()  # (raised once)
        _swallowing_an_interrupt()
    with signals_as_interrupts():
        raise_swallowed()  # (one from before the block is not this block's)


def test_a_sweep_whose_interrupt_was_swallowed_stops_at_its_next_probe(monkeypatch):
    """The sweep's driver waits for its runs a probe at a time: an interrupt swallowed while
    a run was being submitted (a lazy import, say) stops it at the next probe, as one that got
    out would have (before, a sweep with a run that never ended never stopped)."""
    from concurrent.futures import Future

    from fwat_des.studies import executor
    from fwat_des.studies.plan import Run

    class NeverDone:  # a pool whose runs never end
        own, stopped = False, False

        def submit(self, fn, task):
            _swallowing_an_interrupt()
            return Future()

        def gone(self):  # (so that the test ends if the interrupt is never raised again)
            return "never stopped" if time.monotonic() > deadline else None

        def stop(self, inflight):
            self.stopped = True

    monkeypatch.setattr(executor, "PROBE_S", 0.01)
    deadline = time.monotonic() + 10.0
    pool = NeverDone()
    run = Run(index=0, run_id="r0", repeat=0, seed=1, columns={}, overrides={})
    with signals_as_interrupts(), pytest.raises(Interrupted):
        executor.drive(
            pool,  # type: ignore[arg-type]
            [run],
            lambda p, r, attempt: p.submit(None, r),
            lambda r, result, attempts: None,
            window=1,
        )
    assert pool.stopped
