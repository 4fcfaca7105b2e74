"""Signals as interrupts: SIGTERM behaves like Ctrl-C, and a few renames are never cut short.

:func:`signals_as_interrupts` (used by the command line around every verb) makes SIGINT and
SIGTERM raise :class:`Interrupted`, a :class:`KeyboardInterrupt` that remembers its signal,
so that the code that cleans up after Ctrl-C cleans up after SIGTERM too, and the CLI exits
with 128 + the signal's number (:func:`raise_swallowed` raises one again that some code
swallowed). :func:`deferred_signals` holds both signals back over a
short critical section (the renames that swap a finished directory in) and delivers them
after it.

Signal handlers can only be set from the main thread: elsewhere both are no-ops (Python
raises KeyboardInterrupt in the main thread only anyway).
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

__all__ = [
    "Interrupted",
    "deferred_signals",
    "exit_code",
    "ignored_signals",
    "raise_swallowed",
    "signals_as_interrupts",
]

#: The signals that mean "stop": Ctrl-C and a polite kill.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Interrupted(KeyboardInterrupt):
    """Ctrl-C (SIGINT) or SIGTERM, raised in the main thread; ``message`` is what the CLI
    prints for it."""

    def __init__(self, signum: int = signal.SIGINT, message: str = "interrupted"):
        super().__init__(message)
        self.signum = int(signum)
        self.message = message


def exit_code(exc: BaseException) -> int:
    """128 + the signal's number: 130 for Ctrl-C, 143 for SIGTERM (the shells' convention)."""
    return 128 + int(getattr(exc, "signum", signal.SIGINT))


#: the stop signals raised as :class:`Interrupted` inside :func:`signals_as_interrupts`
_raised: list[int] = []


def _raise_interrupted(signum: int, _frame: Any) -> None:
    _raised.append(int(signum))
    raise Interrupted(signum)


def raise_swallowed() -> None:
    """Raise :class:`Interrupted` again for a stop signal whose interrupt never got out.

    A handler's exception is raised wherever the main thread is, and some code swallows
    whatever it catches: a C extension setting up its module as it is imported prints
    ``Exception ignored in: ...`` and goes on, and the process would then go on as if
    nothing had come. Called where work waits for work (a sweep waiting for its runs: nothing
    there catches an interrupt, so one that came and was seen would have ended the wait)."""
    if _raised:
        signum = _raised[0]
        _raised.clear()
        raise Interrupted(signum)


def _in_main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


@contextmanager
def signals_as_interrupts() -> Iterator[None]:
    """SIGINT and SIGTERM raise :class:`Interrupted` inside the block; the previous handlers
    are restored after it."""
    if not _in_main_thread():
        yield
        return
    previous: dict[int, Any] = {s: signal.signal(s, _raise_interrupted) for s in STOP_SIGNALS}
    _raised.clear()
    try:
        yield
    finally:
        _restore(previous)
        _raised.clear()


def _restore(previous: dict[int, Any]) -> None:
    for s, handler in previous.items():
        # None: a handler not set from Python, which cannot be put back; the default then
        signal.signal(s, signal.SIG_DFL if handler is None else handler)


@contextmanager
def deferred_signals() -> Iterator[None]:
    """Hold SIGINT and SIGTERM back inside the block; one that came is delivered after it.

    (Blocking them with ``pthread_sigmask`` would not do: the kernel then hands the signal
    to another thread, and Python still runs its handler in the main thread at once.)
    """
    if not _in_main_thread():
        yield
        return
    caught: list[int] = []
    previous: dict[int, Any] = {
        s: signal.signal(s, lambda signum, _f: caught.append(signum)) for s in STOP_SIGNALS
    }
    try:
        yield
    finally:
        _restore(previous)
        if caught:
            handler = previous[caught[0]]
            if callable(handler):
                handler(caught[0], None)
            elif handler == signal.SIG_DFL:
                signal.raise_signal(caught[0])


@contextmanager
def ignored_signals() -> Iterator[None]:
    """Ignore SIGINT and SIGTERM inside the block (while an interrupt is being reported)."""
    if not _in_main_thread():
        yield
        return
    previous: dict[int, Any] = {s: signal.signal(s, signal.SIG_IGN) for s in STOP_SIGNALS}
    try:
        yield
    finally:
        _restore(previous)
