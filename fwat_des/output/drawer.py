"""The figures of ``fwat-des run``, drawn by a helper interpreter started with the command.

Most of what drawing costs a fresh ``fwat-des run`` is importing matplotlib (with its font
and text machinery) — about as long as the simulation of a small scenario and its tables
together. So ``fwat-des run`` starts this helper first (:meth:`FigureHelper.start`); while
the command loads the scenario and runs it, the helper imports matplotlib, pandas and the
scenario model on the other core. Ready, it forks a twin of itself (on Linux, where forking
a warmed-up interpreter costs milliseconds), and both draw one throw-away figure. When the
tables are written, the command hands the helper the temporary run directory
(:meth:`FigureHelper.draw`); the helper and its twin draw the figures from the files there
between them (:func:`~fwat_des.output.plotting.figure_share`), exactly as ``fwat-des plot`` would
(:func:`~fwat_des.output.rundir.draw_run_directory`), write them beside the tables, and the
helper replies with their names. The pixels are those the command would have drawn itself
(``tests/test_drawer.py``).

The helper is only an accelerator: where it cannot start, fails, is not worth it (a
process that has matplotlib imported already, one core only, a states table too large to
read twice) or would not know what the command knows (a plug-in loaded, a figure
registered: :meth:`FigureHelper.suits`), the command draws in its own process, with the
same code, and any error is then its own.

The protocol is one JSON line each way: ``{"directory": ..., "formats": [...]}`` on the
helper's stdin (passed on to the twin), ``{"written": [names]}`` or ``{"error": text}`` on
its stdout (the twin's on a pipe to the helper); end of input without a job (the command
failed or was interrupted) ends both quietly.
"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path

from ..model.machine import cores

#: a states table of more rows than this is drawn in the command's own process (the helper
#: would read it a second time, doubling the memory it takes)
MAX_HELPER_ROWS = 2_000_000

#: the helper's environment: BLAS without threads of its own, so that the helper can fork
#: its twin as a process of one thread (drawing uses no BLAS)
HELPER_ENV = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
#: threads that may run when the twin is forked: pyarrow's jemalloc starts this one at
#: import; jemalloc's fork handlers make forking safe with it
FORK_SAFE_THREADS = frozenset({"jemalloc_bg_thd"})


class FigureHelper:
    """The helper process of one ``fwat-des run`` (a context manager: leaving it ends the
    helper and its twin, whatever happened)."""

    def __init__(self, proc) -> None:
        self.proc = proc

    @classmethod
    def start(cls) -> FigureHelper | None:
        """Start the helper, or None where it would not help: matplotlib already imported
        here (drawing here costs less than waiting for the helper's imports), or one core
        only (the helper's imports would take turns with the command's)."""
        if "matplotlib.figure" in sys.modules or cores() < 2:
            return None
        return cls.spawn()

    @classmethod
    def spawn(cls) -> FigureHelper | None:
        """Start the helper (None if it cannot start)."""
        import subprocess

        package_root = str(Path(__file__).resolve().parents[2])
        path = os.environ.get("PYTHONPATH")
        env = {**os.environ, **HELPER_ENV}
        env["PYTHONPATH"] = os.pathsep.join([package_root, *([path] if path else [])])
        try:
            proc = subprocess.Popen(
                [sys.executable, "-m", "fwat_des.output.drawer"],
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                stderr=subprocess.DEVNULL,
                env=env,
                start_new_session=True,  # Ctrl-C goes to the command, which ends the helper
            )
        except OSError:
            return None
        return cls(proc)

    @staticmethod
    def suits(rows: int) -> bool:
        """Whether the helper may draw a run of ``rows`` state rows: not too many, and only
        fwat_des's own laws, models and figures in play (a plug-in loaded here, or a figure
        registered, is not known to the helper: the command then draws itself)."""
        from ..model.plugins import user_code

        plotting = sys.modules.get("fwat_des.output.plotting")
        shipped = plotting is None or plotting.figures_are_shipped()
        return rows <= MAX_HELPER_ROWS and shipped and not user_code()

    def draw(self, directory: Path, formats: Sequence[str]) -> list[str] | None:
        """The names of the figures the helper drew into ``directory`` — or None if it
        failed (the caller then draws them itself)."""
        job = json.dumps({"directory": str(directory), "formats": list(formats)}) + "\n"
        try:
            out, _ = self.proc.communicate(job.encode())
        except OSError:  # it died before reading the job
            return None
        reply = _last_json_line(out)
        if self.proc.returncode != 0 or not isinstance(reply.get("written"), list):
            return None
        return [str(name) for name in reply["written"]]

    def close(self) -> None:
        import signal

        if self.proc.poll() is None:
            try:  # the helper leads its own process group: its twin goes with it
                os.killpg(self.proc.pid, signal.SIGKILL)
            except (OSError, AttributeError):  # (no process groups: Windows)
                self.proc.kill()
        self.proc.wait()
        for stream in (self.proc.stdin, self.proc.stdout):
            if stream is not None:
                stream.close()

    def __enter__(self) -> FigureHelper:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _last_json_line(data: bytes) -> dict:
    try:
        reply = json.loads(data.decode().strip().splitlines()[-1])
    except (ValueError, IndexError, UnicodeDecodeError):
        return {}
    return reply if isinstance(reply, dict) else {}


def import_drawing() -> None:
    """Import what drawing a run directory's figures needs — pandas, the scenario model and
    its checks, matplotlib, PIL's image plugins — but pyarrow's Parquet reader: that may
    start threads (pyarrow 14 starts the AWS SDK's event loop with its file systems), and
    the twin is forked after this; :func:`warm_up` imports it in each process."""
    import matplotlib.backends.backend_agg  # noqa: F401
    import matplotlib.figure  # noqa: F401
    import pandas  # noqa: F401
    from PIL import Image

    from ..scenario import checks, load  # noqa: F401  (the figures read the scenario)
    from . import margins, metrics, plotting  # noqa: F401

    Image.preinit()  # (PIL loads these at the first save)


def warm_up() -> None:
    """Import pyarrow's Parquet reader, read a small table and draw a small figure with text
    (fonts loaded, caches filled), so that the job itself only reads and draws."""
    import io

    import matplotlib.backends.backend_agg as agg
    import pandas as pd
    import pyarrow.parquet  # noqa: F401  (pandas imports it at the first read)
    from matplotlib.figure import Figure

    buffer = io.BytesIO()
    pd.DataFrame({"t": [0.0, 1.0]}).to_parquet(buffer, engine="pyarrow")
    pd.read_parquet(io.BytesIO(buffer.getvalue()), engine="pyarrow")
    fig = Figure(figsize=(2, 1))
    ax = fig.add_subplot()
    ax.plot([0.0, 1.0], [0.0, 1.0], label="x")
    ax.set_title("t")
    ax.legend()
    agg.FigureCanvasAgg(fig).draw()


def can_fork() -> bool:
    """Whether this process may fork its twin: Linux (elsewhere forking an interpreter with
    these libraries loaded is not safe), and no thread running but the fork-safe ones."""
    if sys.platform != "linux" or not hasattr(os, "fork"):
        return False
    try:
        tasks = os.listdir("/proc/self/task")
        names = [Path(f"/proc/self/task/{t}/comm").read_text().strip() for t in tasks]
    except OSError:
        return False
    return sum(name not in FORK_SAFE_THREADS for name in names) == 1  # (the main thread)


def draw_job(line: str, part: tuple[int, int]) -> dict:
    """Draw this process's ``part`` of the job ``line``; the reply to send."""
    from .rundir import draw_run_directory

    try:
        job = json.loads(line)
        paths = draw_run_directory(Path(job["directory"]), tuple(job["formats"]), part)
    except Exception as exc:  # reported to the command, which then draws itself
        return {"error": f"{type(exc).__name__}: {exc}"}
    return {"written": [p.name for p in paths]}


def merged(first: list[str], second: list[str], line: str) -> list[str]:
    """The files of the job ``line`` drawn by helper and twin, in the order one process
    writes them (the figures' order read off the states table's columns)."""
    import pyarrow.parquet as pq

    from .plotting import dynamics_of_columns, figure_names

    job = json.loads(line)
    columns = pq.read_schema(Path(job["directory"]) / "states.parquet").names
    return in_order(first + second, figure_names(dynamics_of_columns(columns)), job["formats"])


def in_order(files: Sequence[str], order: Sequence[str], formats: Sequence[str]) -> list[str]:
    """``files`` (figures' file names, ``STEM.EXT``) in the order one process writes them:
    figure by figure in ``order`` (:func:`~fwat_des.output.plotting.figure_names`), each
    figure's formats in the order asked."""

    def key(name: str) -> tuple[int, int]:
        stem, _, ext = name.rpartition(".")
        figure = order.index(name) if name in order else order.index(stem)
        return figure, formats.index(ext) if ext in formats else 0

    return sorted(files, key=key)


def fork_twin() -> tuple[int, int, int] | None:
    """Fork the twin; in the helper, returns its pid, the job pipe's write end and the reply
    pipe's read end (None if there is no twin). The twin never returns from here."""
    import warnings

    if not can_fork():
        return None
    job_r, job_w = os.pipe()
    reply_r, reply_w = os.pipe()
    sys.stdout.flush()
    with warnings.catch_warnings():  # (Python ≥ 3.12 warns of any thread; see can_fork)
        warnings.simplefilter("ignore", DeprecationWarning)
        pid = os.fork()
    if pid:
        os.close(job_r)
        os.close(reply_w)
        return pid, job_w, reply_r
    code = 1
    try:  # the twin
        os.close(job_w)
        os.close(reply_r)
        os.close(sys.stdin.fileno())
        warm_up()
        with os.fdopen(job_r) as jobs:
            line = jobs.readline()
        if line.strip():
            with os.fdopen(reply_w, "w") as reply:
                reply.write(json.dumps(draw_job(line, (1, 2))) + "\n")
        code = 0
    finally:
        os._exit(code)


def serve() -> int:
    """The helper's life: import, fork the twin, warm up, wait for one job, draw its part,
    collect the twin's, reply."""
    import_drawing()
    twin = fork_twin()
    warm_up()
    line = sys.stdin.readline()
    if twin is not None:
        pid, job_w, reply_r = twin
        with os.fdopen(job_w, "w") as jobs:
            jobs.write(line)  # (an empty line: no job, the twin ends too)
    reply = draw_job(line, (0, 2) if twin else (0, 1)) if line.strip() else None
    if twin is not None:
        with os.fdopen(reply_r, "rb") as replies:
            second = _last_json_line(replies.read())
        os.waitpid(pid, 0)
        if reply is not None and "written" in reply:
            if isinstance(second.get("written"), list):
                reply["written"] = merged(reply["written"], second["written"], line)
            else:
                reply = {"error": "the twin: " + str(second.get("error", "no reply"))}
    if reply is None:
        return 0  # no job: the command ended without figures to draw
    print(json.dumps(reply), flush=True)
    return 0 if "written" in reply else 1


if __name__ == "__main__":
    code = serve()
    sys.stdout.flush()
    os._exit(code)  # skip the interpreter's tidy shutdown (a tenth of a second or more)
