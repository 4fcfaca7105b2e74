"""SIGINT and SIGTERM as interrupts (every CLI verb), and renames that are never cut short."""

from __future__ import annotations

import os
import signal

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
