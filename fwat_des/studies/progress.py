"""A sweep's progress on stderr: runs done, failed and the ETA.

On a terminal, a tqdm bar; elsewhere (a log file, CI), when asked, one plain line every
:data:`PLAIN_PROGRESS_S` seconds, since a bar's carriage returns are noise there.
"""

from __future__ import annotations

import sys
import time

#: the statuses counted as failed
FAILED = ("failed", "crashed", "timeout")
#: seconds between the plain progress lines written where stderr is not a terminal
PLAIN_PROGRESS_S = 60.0


class Progress:
    """Runs done, failed and the ETA on stderr: a tqdm bar on a terminal; elsewhere, when
    asked, one plain line every :data:`PLAIN_PROGRESS_S` seconds."""

    def __init__(self, total: int, initial: int, enabled: bool | None):
        isatty = getattr(sys.stderr, "isatty", None)
        tty = bool(isatty and isatty())
        self.total, self.done, self.initial = total, initial, initial
        self.failed = 0
        self.bar = None
        self.lines = enabled is True and not tty and total > initial
        self.start = self.last_line = time.monotonic()
        if enabled is not False and tty and total > initial:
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
        self.done += 1
        if status in FAILED:
            self.failed += 1
        if self.bar is not None:
            self.bar.set_postfix_str(f"failed {self.failed}", refresh=False)
            self.bar.update(1)
        now = time.monotonic()
        if self.lines and now - self.last_line >= PLAIN_PROGRESS_S:
            self.last_line = now
            elapsed = now - self.start
            left = (self.total - self.done) * elapsed / max(1, self.done - self.initial)
            print(
                f"sweep: {self.done} of {self.total} runs done ({self.failed} failed), "
                f"{clock(elapsed)} elapsed, about {clock(left)} left",
                file=sys.stderr,
                flush=True,
            )

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def clock(seconds: float) -> str:
    minutes, s = divmod(int(round(seconds)), 60)
    hours, m = divmod(minutes, 60)
    return f"{hours}:{m:02d}:{s:02d}" if hours else f"{m}:{s:02d}"
