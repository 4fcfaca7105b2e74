"""The ``sweep`` verb of the command line: run a study into a directory, resumably.

``--out DIR`` takes a new or empty directory. ``--resume`` finishes the sweep in DIR (see
:mod:`fwat_des.sweep` for what runs again; ``--retry-crashed`` adds the crashed runs).
``--overwrite`` of a directory that holds a sweep runs the new one into a sibling,
``.DIR.new``, and swaps it in only once it is complete (figures and summary included): an
interrupted overwrite leaves the old sweep untouched and the new one resumable with
``--overwrite --resume``.

On Ctrl-C or SIGTERM the verb prints ``interrupted: K of N runs saved in DIR — continue with
fwat-des sweep ...`` and exits 130 (143 for SIGTERM); when the executor cannot go on, the same
line after ``error: ...`` and exit 1.
"""

from __future__ import annotations

import argparse
import os
import shlex
import shutil
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from .common import (
    EXIT_ERROR,
    EXIT_OK,
    BadInput,
    _err,
    _out,
    format_option,
    formats_of,
    plugin_option,
)
from .common import write_sweep_outputs as _write_sweep_outputs

STATUS_ORDER = ("ok", "diverged", "failed", "crashed", "timeout")


def add_sweep_parser(verbs: Any) -> None:
    """The ``sweep`` subcommand and its options."""
    sweep = verbs.add_parser(
        "sweep",
        help="run a study: a grid of scenario variants with repeats, in parallel",
        description="Run every grid point of a study with its repeats, in parallel. "
        "Each finished run's row is appended to DIR/runs.parquet at once; a run that fails, "
        "times out or kills its worker is recorded and the others go on, and a run lost to "
        "the executor (a worker killed from outside, a lost cluster) is run again. Then "
        "draws the study's figures and writes DIR/summary.md. Exit code 0 when the sweep "
        "completes, even if some runs failed; 130 on Ctrl-C and 143 on SIGTERM, with every "
        "finished run saved and the command that continues printed.",
    )
    sweep.add_argument("study", metavar="STUDY.toml", help="study file (TOML, a [sweep] table)")
    sweep.add_argument("--out", required=True, metavar="DIR", help="sweep directory")
    plugin_option(sweep)
    sweep.add_argument(
        "--workers", type=int, metavar="N", help="worker processes (default: the CPUs available)"
    )
    sweep.add_argument(
        "--resume",
        action="store_true",
        help="keep the runs already in DIR and run the rest: those not recorded, and those "
        "that timed out if --timeout is now longer (or there is no limit); ok, diverged, "
        "failed and crashed runs are kept",
    )
    sweep.add_argument(
        "--retry-crashed",
        action="store_true",
        help="with --resume: also run again the runs recorded crashed (that killed their "
        "worker on every attempt)",
    )
    sweep.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run on a Dask cluster (needs the [cluster] extra), e.g. tcp://host:8786",
    )
    sweep.add_argument(
        "--timeout", type=float, metavar="SECONDS", help="per-run time limit (run → 'timeout')"
    )
    sweep.add_argument(
        "--full", action="store_true", help="the study's full size ([sweep.full]), not the default"
    )
    sweep.add_argument(
        "--keep",
        action="append",
        default=[],
        choices=("states", "messages", "events"),
        help="keep this table of every finished run in DIR/kept/RUN_ID/ (besides the study's "
        "keep = [...]); repeatable; fwat_des.load_study(DIR) reads them back",
    )
    sweep.add_argument(
        "--overwrite",
        action="store_true",
        help="replace DIR if it exists and is not empty; a sweep there is replaced only once "
        "the new one is complete (with --resume: finish an interrupted overwrite)",
    )
    sweep.add_argument(
        "--no-figures", action="store_true", help="do not draw the figures nor write summary.md"
    )
    format_option(sweep, "the study's figures")
    sweep.add_argument(
        "--progress",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="progress on stderr: a bar on a terminal, elsewhere a plain line a minute "
        "(default: on)",
    )
    sweep.set_defaults(func=cmd_sweep)


def cmd_sweep(args: argparse.Namespace) -> int:
    import time

    from ..output.interrupts import Interrupted
    from ..output.manifest import write_manifest
    from ..scenario.load import ScenarioError
    from ..studies.store import directory_problems, holds_sweep, recover_swap, staging_dir, swap_in
    from ..studies.study import load_study
    from .outdir import sweep_out_problems

    errors: list[tuple[str, str]] = []
    if args.workers is not None and args.workers < 1:
        errors.append(("--workers", "must be ≥ 1"))
    if args.timeout is not None and not args.timeout > 0:
        errors.append(("--timeout", "must be > 0 seconds"))
    if args.retry_crashed and not args.resume:
        errors.append(("--retry-crashed", "only with --resume (it runs crashed runs again)"))
    formats = formats_of(args, errors)
    out = Path(os.path.abspath(args.out))
    recover_swap(out)
    target, staged, resume = out, False, args.resume
    # what --out may be, and what --overwrite may replace (only an earlier sweep's output);
    # --overwrite --resume finishes a staged new sweep, which then replaces out: checked too
    where = sweep_out_problems(
        out,
        args.study,
        overwrite=args.overwrite,
        resume=args.resume and not args.overwrite,
        shown=args.out,
    )
    errors += where
    if where:
        pass
    elif args.overwrite and out.is_dir() and any(out.iterdir()):
        target, staged = staging_dir(out), True
        resume = args.resume and holds_sweep(target)
        if target.exists() and not (target.is_dir() and (holds_sweep(target) or _empty(target))):
            errors.append(("--overwrite", f"{target} is in the way and is not a sweep"))
    elif args.resume or (out.is_dir() and holds_sweep(out)):
        errors += directory_problems(out, args.resume, args.out)
    study = None
    try:
        study = load_study(args.study, full=args.full)
        if args.keep:
            import dataclasses

            study = dataclasses.replace(study, keep=tuple(dict.fromkeys([*study.keep, *args.keep])))
    except ScenarioError as exc:
        errors.extend(exc.errors)
    if errors:
        raise BadInput(errors)
    assert study is not None

    executor, workers, client = None, args.workers, None
    if args.scheduler:
        try:
            from distributed import Client
        except ImportError:
            raise BadInput(
                [("--scheduler", "needs dask.distributed: pip install 'fwat_des[cluster]'")]
            ) from None
        client = Client(args.scheduler, timeout="20s")
        executor = client.get_executor()
        workers = max(1, sum(client.nthreads().values()))

    from ..studies.sweep import SweepError, run_study

    if staged and not resume and target.exists():
        shutil.rmtree(target)  # an earlier overwrite's unfinished new sweep: this one replaces it
    start = time.perf_counter()
    runs = None
    written = ["runs.parquet", "sweep.json"]
    try:
        with _warnings_shown():
            runs = run_study(
                study,
                target,
                executor=executor,
                workers=workers,
                resume=resume,
                retry_crashed=args.retry_crashed,
                timeout=args.timeout,
                progress=args.progress,
            )
        if not args.no_figures:
            written += [p.name for p in _write_sweep_outputs(target, runs, formats)]
        write_manifest(target, "sweep", written)  # last: what a later --overwrite may replace
        if staged:
            swap_in(target, out)
    except KeyboardInterrupt as exc:
        saved = getattr(exc, "saved", len(study.plan) if runs is not None else None)
        where = _where(args, saved, len(study.plan), staged, target)
        raise Interrupted(getattr(exc, "signum", 2), f"interrupted: {where}") from None
    except SweepError as exc:
        _err(f"error: {exc.reason}")
        _err(_where(args, exc.saved, len(study.plan), staged, target))
        return EXIT_ERROR
    finally:
        if client is not None:
            client.close()
    elapsed = time.perf_counter() - start
    counts = runs["status"].value_counts()
    status = ", ".join(f"{int(counts[s])} {s}" for s in STATUS_ORDER if s in counts)
    _out(f"study      {study.name or args.study}")
    _out(f"runs       {len(runs)}: {status}")
    failed = runs[runs["status"].isin(["failed", "crashed", "timeout"])]
    for _, row in failed.head(5).iterrows():
        _out(f"  {row['status']:<8} run {row['run_id']}: {row['error']}")
    if len(failed) > 5:
        _out(f"  ... and {len(failed) - 5} more (see the error column of runs.parquet)")
    _out(f"wall time  {elapsed:.1f} s")
    _out(f"wrote      {out}{os.sep}")
    _out("           " + " ".join(written))
    return EXIT_OK


def _empty(directory: Path) -> bool:
    return not any(directory.iterdir())


def _where(args: argparse.Namespace, saved: int | None, total: int, staged: bool, target: Path):
    """What an unfinished sweep left and the command that continues it."""
    command = ["fwat-des", "sweep", args.study, "--out", args.out]
    command += ["--full"] * args.full
    if args.timeout is not None:
        command += ["--timeout", f"{args.timeout:g}"]
    command += ["--overwrite", "--resume"] if staged else ["--resume"]
    count = "its runs" if saved is None else f"{saved} of {total} runs"
    if staged:
        left = f"the old sweep in {args.out} is untouched; {count} of the new one are saved in "
        left += str(target)
    else:
        left = f"{count} saved in {args.out}"
    return f"{left} — continue with {shlex.join(command)}"


@contextmanager
def _warnings_shown() -> Iterator[None]:
    """Print the sweep's warnings (a damaged journal file, ...) as ``warning: ...`` at once."""
    from ..studies.store import SweepWarning

    with warnings.catch_warnings():
        warnings.simplefilter("always", SweepWarning)
        shown = warnings.showwarning

        def show(message, category, filename, lineno, file=None, line=None):
            if issubclass(category, SweepWarning):
                _err(f"warning: {message}")
            else:
                shown(message, category, filename, lineno, file, line)

        warnings.showwarning = show
        yield
