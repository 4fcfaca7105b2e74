"""The command line: ``fwat-des run | check | sweep | plot``.

Exit codes **(contract)**: 0 done (a diverged run is a result, reported in the summary);
2 bad input (one line per problem on stderr, ``path: message``, nothing written); 1 anything
else (one line ``error: ...`` on stderr); 130 interrupted by Ctrl-C and 143 by SIGTERM, which
every verb treats as Ctrl-C (one line on stderr). No traceback unless ``--traceback`` is
given.

Only the standard library is imported at module level, and the package's heavy modules
(numpy, pandas, simpy, scipy, matplotlib) only once a verb runs, so ``fwat-des --help`` is
fast.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..model.engines import ENGINES  # (a light module: --help stays fast)
from .common import (
    EXIT_BAD_INPUT,
    EXIT_BROKEN_PIPE,
    EXIT_ERROR,
    EXIT_OK,
    BadInput,
    StdoutClosed,
    _describe,
    _err,
    _out,
    format_option,
    formats_of,
    load_plugins,
    plugin_option,
)
from .common import write_sweep_outputs as _write_sweep_outputs

if TYPE_CHECKING:
    from ..output.drawer import FigureHelper
    from ..scenario.load import Scenario

__all__ = ["main"]

#: The progress bar appears only for runs longer than this (wall-clock seconds).
PROGRESS_DELAY_S = 0.5


# --------------------------------------------------------------------------------------
# entry point


def build_parser() -> argparse.ArgumentParser:
    from ..output.manifest import package_version

    parser = argparse.ArgumentParser(
        prog="fwat-des",
        description="Discrete-event simulator of free-will arbitrary time (FwAT) consensus "
        "over unreliable networks.",
        epilog="Exit codes: 0 done (a diverged run is a result), 2 bad input, 1 anything else, "
        "130 interrupted (Ctrl-C), 143 terminated (SIGTERM).",
    )
    parser.add_argument("--version", action="version", version=f"fwat-des {package_version()}")
    parser.add_argument(
        "--traceback", action="store_true", help="show the Python traceback of an unexpected error"
    )
    verbs = parser.add_subparsers(dest="verb", metavar="VERB")

    def scenario_args(p: argparse.ArgumentParser) -> None:
        p.add_argument("scenario", metavar="SCENARIO.toml", help="scenario file (TOML)")
        p.add_argument(
            "--set",
            dest="overrides",
            action="append",
            default=[],
            metavar="PATH=VALUE",
            help="override one scenario value before validation, e.g. --set protocol.eta=5 "
            "or --set 'topology.empty_intervals=[[1.0, 1.5]]' (VALUE in TOML syntax; a bare "
            "word is a string); repeatable",
        )
        plugin_option(p)

    run = verbs.add_parser(
        "run",
        help="simulate a scenario and write its tables, metrics and figures",
        description="Simulate a scenario. Writes DIR/states.parquet, messages.parquet, "
        "events.parquet, metrics.json, scenario.toml (the resolved scenario with provenance) "
        "and the figures (PNG; --format for PDF or SVG), all at once: DIR appears only when "
        "complete. An existing DIR is replaced only with --overwrite, and only if it holds "
        "nothing but an earlier run's output (never the scenario file, the current directory "
        "or files of your own).",
    )
    scenario_args(run)
    run.add_argument("--out", required=True, metavar="DIR", help="output directory")
    run.add_argument(
        "--overwrite",
        action="store_true",
        help="replace DIR if it holds an earlier run's output (refused if it holds anything "
        "else: the files in the way are named)",
    )
    run.add_argument("--no-figures", action="store_true", help="do not draw the figures")
    format_option(run, "the figures")
    run.add_argument(
        "--engine",
        choices=ENGINES,
        default="auto",
        help="which engine lives the samples (same results): per agent; per instant in plain "
        "Python (single integrators); or per instant in numpy (any dynamics, with a law that "
        "has a vectorised form); default auto, which `fwat-des check` names",
    )
    run.set_defaults(func=cmd_run)

    check = verbs.add_parser(
        "check",
        help="validate a scenario and predict its numerical problems",
        description="Validate a scenario and print its diagnostics: the spectra of its graphs, "
        "the η bound and margin, the unstable window before tf, the round-off amplification "
        "there, whether the first sample overshoots, the disagreement predicted at tf, the "
        "nominal run (the sampled reference on the ideal network; for scenarios it takes "
        "under a second, or with --nominal) and, for the linear law with both states delayed, "
        "its delay margin.",
    )
    scenario_args(check)
    check.add_argument(
        "--residual-tol",
        default=None,
        metavar="TOL",
        help="warn when the predicted d(tf)/d(t0) exceeds TOL (a number > 0; default 1e-6)",
    )
    check.add_argument(
        "--nominal",
        action="store_true",
        help="always preview the nominal run, however long it takes (plain check previews it "
        "when it is estimated to take under 0.5 s)",
    )
    check.set_defaults(func=cmd_check)

    from .sweep import add_sweep_parser

    add_sweep_parser(verbs)
    from .schema_verb import add_schema_parser

    add_schema_parser(verbs)

    plot = verbs.add_parser(
        "plot",
        help="redraw the figures of a run or sweep directory",
        description="Redraw the figures of a run directory from its parquet tables, or "
        "of a sweep directory (runs.parquet) with its summary.md.",
    )
    plot.add_argument(
        "dir", metavar="DIR", help="a directory written by 'fwat-des run' or 'fwat-des sweep'"
    )
    format_option(plot, "the figures")
    plot.set_defaults(func=cmd_plot)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code (the console script exits with it)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help / --version (0) and usage errors (2)
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    if args.verb is None:
        parser.print_usage(sys.stderr)
        _err("fwat-des: error: a VERB is required (run, check, sweep, schema, plot)")
        return EXIT_BAD_INPUT

    from ..model.errors import ScenarioError
    from ..output.interrupts import exit_code, ignored_signals, signals_as_interrupts

    with signals_as_interrupts():  # SIGTERM is Ctrl-C: the verbs clean up after both
        try:
            load_plugins(getattr(args, "plugins", []))
            return args.func(args)
        except (ScenarioError, BadInput) as exc:
            for path, message in exc.errors:
                _err(f"{path}: {message}" if path else message)
            return EXIT_BAD_INPUT
        except StdoutClosed:  # `fwat-des schema | head`: the reader left; say nothing
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # (nor at exit)
            return EXIT_BROKEN_PIPE
        except KeyboardInterrupt as exc:
            with ignored_signals():  # a second Ctrl-C while this is said: no traceback
                _err(getattr(exc, "message", "interrupted"))
                return exit_code(exc)
        except Exception as exc:
            if args.traceback:
                raise
            _err(f"error: {_describe(exc)}")
            return EXIT_ERROR


# --------------------------------------------------------------------------------------
# run


def cmd_run(args: argparse.Namespace) -> int:
    from ..output.drawer import FigureHelper

    # the figures' helper imports matplotlib on the other core while this loads and runs
    helper = None if args.no_figures else FigureHelper.start()
    try:
        return _run(args, helper)
    finally:
        if helper is not None:
            helper.close()


def _run(args: argparse.Namespace, helper: FigureHelper | None) -> int:
    from ..output.leftovers import clean_siblings
    from .outdir import run_out_problems

    overrides, errors = _parse_overrides(args.overrides)
    out = Path(os.path.abspath(args.out))
    clean_siblings(out)  # what a killed run left beside it: its temporary or old directory
    errors += run_out_problems(out, args.scenario, overwrite=args.overwrite, shown=args.out)
    formats = formats_of(args, errors)
    sc = _load_collecting(args.scenario, overrides, errors)
    if sc is not None and args.engine != "auto":
        from ..model.engines import choose_engine
        from ..model.laws import make_law

        try:
            choose_engine(sc, make_law(sc.protocol, sc.time.tf), args.engine)
        except ValueError as exc:
            errors.append(("--engine", str(exc)))
    if errors:
        raise BadInput(errors)
    assert sc is not None

    from ..engine.simulation import simulate
    from ..output.report import summary_lines
    from ..output.rundir import provenance, write_run

    with _progress_bar(sc) as progress:
        res = simulate(sc, progress=progress, engine=args.engine)
    prov = provenance(args.scenario, args.overrides)
    written = write_run(out, res, prov, args.no_figures, formats=formats, helper=helper)
    for line in summary_lines(res, out, written):
        _out(line)
    return EXIT_OK


def _parse_overrides(texts: Sequence[str]) -> tuple[dict[str, Any], list[tuple[str, str]]]:
    from ..scenario.load import parse_override

    overrides: dict[str, Any] = {}
    errors = []
    for text in texts:
        path, _, _ = text.partition("=")
        if "=" not in text or not path.strip():
            errors.append(("--set", f"expected PATH=VALUE, got {text!r}"))
            continue
        key, value = parse_override(text)
        overrides[key] = value
    return overrides, errors


def _load_collecting(
    source: str, overrides: Mapping[str, Any], errors: list[tuple[str, str]]
) -> Scenario | None:
    """Load a scenario, printing its warnings; its errors are appended to ``errors``."""
    from ..scenario.load import ScenarioError

    try:
        return _load(source, overrides)
    except ScenarioError as exc:
        errors.extend(exc.errors)
        return None


def _load(source: str, overrides: Mapping[str, Any]) -> Scenario:
    """``load_scenario`` with its ScenarioWarnings printed as ``warning: ...`` lines."""
    import warnings

    from ..scenario.load import ScenarioWarning, load_scenario

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ScenarioWarning)
        try:
            return load_scenario(source, dict(overrides) or None)
        finally:
            for w in caught:
                prefix = (
                    "" if issubclass(w.category, ScenarioWarning) else f"{w.category.__name__}: "
                )
                _err(f"warning: {prefix}{w.message}")


@contextmanager
def _progress_bar(sc: Scenario) -> Iterator[Callable[[float], None] | None]:
    """A tqdm bar of simulated time on stderr, only when stderr is a terminal."""
    isatty = getattr(sys.stderr, "isatty", None)
    if not (isatty and isatty()):
        yield None
        return
    from tqdm import tqdm

    t0, end = sc.time.t0, sc.time.end_time
    bar = tqdm(
        total=end - t0,
        file=sys.stderr,
        unit="s",
        delay=PROGRESS_DELAY_S,
        leave=False,
        dynamic_ncols=True,
        bar_format="{desc}{percentage:3.0f}%|{bar}| t = {n:.4g}/{total:.4g} s "
        "[{elapsed}<{remaining}]",
        desc="simulating ",
    )

    def progress(t: float) -> None:
        bar.update(max(0.0, (t - t0) - bar.n))

    try:
        yield progress
    finally:
        bar.close()


# --------------------------------------------------------------------------------------
# check


def cmd_check(args: argparse.Namespace) -> int:
    from ..scenario.predictions import RESIDUAL_TOL

    overrides, errors = _parse_overrides(args.overrides)
    tol: float | None = RESIDUAL_TOL
    if args.residual_tol is not None:
        tol = _positive_number(args.residual_tol)
        if tol is None:
            errors.append(("--residual-tol", f"must be a number > 0, got {args.residual_tol!r}"))
    sc = _load_collecting(args.scenario, overrides, errors)
    if errors:
        raise BadInput(errors)
    assert sc is not None and tol is not None

    from ..output.preview import check_diagnostics
    from ..output.report import check_report

    diag = check_diagnostics(sc, residual_tol=tol, nominal=True if args.nominal else None)
    for line in check_report(sc, diag):
        _out(line)
    _out(engine_line(sc))
    return EXIT_OK


def _positive_number(text: str) -> float | None:
    """``text`` as a finite float > 0, or None."""
    import math

    try:
        value = float(text)
    except ValueError:
        return None
    return value if math.isfinite(value) and value > 0 else None


def engine_line(sc) -> str:
    """Which engine ``run`` takes by default, and why."""
    from ..model.engines import why_engine
    from ..model.laws import make_law

    return why_engine(sc, make_law(sc.protocol, sc.time.tf))


# --------------------------------------------------------------------------------------
# plot


def cmd_plot(args: argparse.Namespace) -> int:
    import tomllib

    directory = Path(args.dir)
    errors: list[tuple[str, str]] = []
    formats = formats_of(args, errors)
    if not directory.is_dir():
        errors.append((args.dir, "no such directory"))
    if errors:
        raise BadInput(errors)
    if (directory / "runs.parquet").is_file():
        return _plot_sweep(directory, formats)
    for name in ("states.parquet", "events.parquet", "scenario.toml"):
        if not (directory / name).is_file():
            errors.append((str(directory / name), "missing (not a run directory?)"))
    if errors:
        raise BadInput(errors)
    toml_path = directory / "scenario.toml"
    try:
        data = tomllib.loads(toml_path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise BadInput([(str(toml_path), f"not valid TOML: {exc}")]) from None
    tf = data.get("time", {}).get("tf") if isinstance(data.get("time"), dict) else None
    if not isinstance(tf, int | float) or isinstance(tf, bool):
        raise BadInput([(f"{toml_path}: time.tf", "required (a number)")])

    from ..output.rundir import draw_run_directory

    paths = draw_run_directory(directory, formats)
    if paths:
        _out("wrote " + " ".join(str(p) for p in paths))
    else:
        _out("no figures for these dynamics yet")
    return EXIT_OK


# --------------------------------------------------------------------------------------
# sweep


def _plot_sweep(directory: Path, formats: tuple[str, ...]) -> int:
    import pandas as pd

    if not (directory / "sweep.json").is_file():
        raise BadInput([(str(directory / "sweep.json"), "missing (not a sweep directory?)")])
    runs = pd.read_parquet(directory / "runs.parquet")
    paths = _write_sweep_outputs(directory, runs, formats)
    _out("wrote " + " ".join(str(p) for p in paths))
    return EXIT_OK
