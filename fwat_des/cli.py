"""The command line (SPEC §5): ``fwat-des run | check | plot``.

Exit codes **(contract)**: 0 done (a diverged run is a result, reported in the summary);
2 bad input (one line per problem on stderr, ``path: message``, nothing written); 1 anything
else (one line ``error: ...`` on stderr). No traceback unless ``--traceback`` is given.

Only the standard library is imported at module level, and the package's heavy modules
(numpy, pandas, simpy, scipy, matplotlib) only once a verb runs, so ``fwat-des --help`` is
fast.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .results import Result
    from .scenario import Scenario

__all__ = ["main"]

EXIT_OK, EXIT_ERROR, EXIT_BAD_INPUT = 0, 1, 2

#: Packages whose versions go into a run's ``scenario.toml`` provenance table.
PROVENANCE_PACKAGES = (
    "numpy",
    "scipy",
    "simpy",
    "pandas",
    "networkx",
    "pydantic",
    "matplotlib",
    "pyarrow",
)
TABLES = ("states", "messages", "events")
#: The progress bar appears only for runs longer than this (wall-clock seconds).
PROGRESS_DELAY_S = 0.5


class BadInput(Exception):
    """Bad input found by the CLI itself; ``errors`` as ``(path, message)`` like ScenarioError."""

    def __init__(self, errors: list[tuple[str, str]]):
        self.errors = list(errors)
        super().__init__("; ".join(f"{p}: {m}" for p, m in errors))


# --------------------------------------------------------------------------------------
# entry point


def build_parser() -> argparse.ArgumentParser:
    from . import __version__

    parser = argparse.ArgumentParser(
        prog="fwat-des",
        description="Discrete-event simulator of free-will arbitrary time (FwAT) consensus "
        "over unreliable networks.",
        epilog="Exit codes: 0 done (a diverged run is a result), 2 bad input, 1 anything else.",
    )
    parser.add_argument("--version", action="version", version=f"fwat-des {__version__}")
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

    run = verbs.add_parser(
        "run",
        help="simulate a scenario and write its tables, metrics and figures",
        description="Simulate a scenario. Writes DIR/states.parquet, messages.parquet, "
        "events.parquet, metrics.json, scenario.toml (the resolved scenario with provenance) "
        "and PNG figures, all at once: DIR appears only when complete.",
    )
    scenario_args(run)
    run.add_argument("--out", required=True, metavar="DIR", help="output directory")
    run.add_argument(
        "--overwrite",
        action="store_true",
        help="replace DIR if it exists and is not empty (its contents are deleted)",
    )
    run.add_argument("--no-figures", action="store_true", help="do not draw the PNG figures")
    run.set_defaults(func=cmd_run)

    check = verbs.add_parser(
        "check",
        help="validate a scenario and predict its numerical problems",
        description="Validate a scenario and print its diagnostics: the spectra of its graphs, "
        "the η bound and margin, the unstable window before tf, the round-off amplification "
        "there, and whether the first sample overshoots.",
    )
    scenario_args(check)
    check.set_defaults(func=cmd_check)

    plot = verbs.add_parser(
        "plot",
        help="redraw the figures of a run directory",
        description="Redraw the PNG figures of a run directory from its parquet tables.",
    )
    plot.add_argument("dir", metavar="DIR", help="a directory written by 'fwat-des run'")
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
        _err("fwat-des: error: a VERB is required (run, check, plot)")
        return EXIT_BAD_INPUT

    from .scenario import ScenarioError

    try:
        return args.func(args)
    except (ScenarioError, BadInput) as exc:
        for path, message in exc.errors:
            _err(f"{path}: {message}" if path else message)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        _err("error: interrupted")
        return EXIT_ERROR
    except Exception as exc:
        if args.traceback:
            raise
        _err(f"error: {_describe(exc)}")
        return EXIT_ERROR


# --------------------------------------------------------------------------------------
# run


def cmd_run(args: argparse.Namespace) -> int:
    overrides, errors = _parse_overrides(args.overrides)
    out = Path(os.path.abspath(args.out))
    errors += _out_problems(out, args.overwrite, shown=args.out)
    sc = _load_collecting(args.scenario, overrides, errors)
    if errors:
        raise BadInput(errors)
    assert sc is not None

    from .engine import simulate

    with _progress_bar(sc) as progress:
        res = simulate(sc, progress=progress)
    written = _write_run(out, res, _provenance(args.scenario, args.overrides), args.no_figures)
    _print_summary(res, out, written)
    return EXIT_OK


def _parse_overrides(texts: Sequence[str]) -> tuple[dict[str, Any], list[tuple[str, str]]]:
    from .scenario import parse_override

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


def _out_problems(out: Path, overwrite: bool, *, shown: str) -> list[tuple[str, str]]:
    if not (out.exists() or out.is_symlink()):
        return []
    if not out.is_dir():
        return [("--out", f"{shown} exists and is not a directory")]
    if not any(out.iterdir()):
        return []
    if not overwrite:
        return [("--out", f"{shown} exists and is not empty (use --overwrite to replace it)")]
    cwd = Path.cwd()
    if out == cwd or out in cwd.parents:
        return [("--out", f"refusing to replace {shown}: it contains the current directory")]
    return []


def _load_collecting(
    source: str, overrides: Mapping[str, Any], errors: list[tuple[str, str]]
) -> Scenario | None:
    """Load a scenario, printing its warnings; its errors are appended to ``errors``."""
    from .scenario import ScenarioError

    try:
        return _load(source, overrides)
    except ScenarioError as exc:
        errors.extend(exc.errors)
        return None


def _load(source: str, overrides: Mapping[str, Any]) -> Scenario:
    """``load_scenario`` with its ScenarioWarnings printed as ``warning: ...`` lines."""
    import warnings

    from .scenario import ScenarioWarning, load_scenario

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


def _provenance(source: str, overrides: Sequence[str]) -> dict[str, str]:
    import datetime
    import importlib.metadata
    import platform

    from . import __version__

    prov = {
        "fwat_des": __version__,
        "python": platform.python_version(),
        "platform": platform.platform(),
    }
    for dist in PROVENANCE_PACKAGES:
        try:
            prov[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            prov[dist] = "not installed"
    prov["date"] = datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")
    prov["source"] = str(source)
    if overrides:
        prov["overrides"] = "; ".join(overrides)
    return prov


def _write_run(out: Path, res: Result, provenance: dict[str, str], no_figures: bool) -> list[str]:
    """Write every file into a temporary sibling of ``out``, then rename it into place."""
    import shutil
    import tempfile

    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent))
    try:
        os.chmod(tmp, 0o777 & ~_umask())
        names = write_run_files(tmp, res, provenance, figures=not no_figures)
        _replace_dir(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return names


def write_run_files(
    directory: Path, res: Result, provenance: Mapping[str, str], *, figures: bool = True
) -> list[str]:
    """The files of a run directory (SPEC §5), written into ``directory``; returns their names."""
    import json

    import tomli_w

    names = []
    for table in TABLES:
        getattr(res, table).to_parquet(
            directory / f"{table}.parquet", engine="pyarrow", index=False
        )
        names.append(f"{table}.parquet")
    text = json.dumps(json_safe(res.metrics), indent=2, allow_nan=False)
    (directory / "metrics.json").write_text(text + "\n", encoding="utf-8")
    names.append("metrics.json")
    data = res.scenario.to_dict()
    data["provenance"] = dict(provenance)
    header = (
        "# The resolved scenario of this run (defaults filled in, --set overrides applied),\n"
        "# written by fwat-des run; `fwat-des run scenario.toml --out DIR` runs it again.\n\n"
    )
    (directory / "scenario.toml").write_text(header + tomli_w.dumps(data), encoding="utf-8")
    names.append("scenario.toml")
    reference = continuous_overlay(res)
    if reference is not None:
        reference.to_parquet(directory / "reference.parquet", engine="pyarrow", index=False)
        names.append("reference.parquet")
    if figures:
        from .plotting import write_figures

        paths = write_figures(
            directory,
            res.states,
            res.events,
            tf=res.scenario.time.tf,
            title=figure_title(res.scenario.name, res.scenario.protocol.law),
            reference=reference,
        )
        names += [p.name for p in paths]
    return names


def figure_title(name: Any, law: Any) -> str | None:
    """``name — law`` for the figures (either part may be missing)."""
    parts = [str(p) for p in (name, law) if isinstance(p, str)]
    return " — ".join(parts) or None


#: the continuous-time overlay is computed for runs up to this many agents, at most at
#: this many instants
OVERLAY_MAX_AGENTS, OVERLAY_MAX_TIMES = 50, 1000


def continuous_overlay(res: Result) -> Any:
    """The continuous-time solution on (a subsample of) the run's log grid, to draw the run
    over — or None where there is none (unsupported dynamics, too many agents, a reference
    that fails for this scenario)."""
    import warnings

    import numpy as np

    from . import reference

    sc = res.scenario
    if sc.agents.n > OVERLAY_MAX_AGENTS or sc.protocol.law not in reference.LAWS:
        return None
    times = np.unique(res.states["t"].to_numpy())
    if len(times) > OVERLAY_MAX_TIMES:
        keep = np.unique(np.linspace(0, len(times) - 1, OVERLAY_MAX_TIMES).round().astype(int))
        times = times[keep]
    if sc.time.t0 <= sc.time.tf <= sc.time.end_time:
        times = np.union1d(times, [sc.time.tf])
    try:
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore")
            ref = reference.continuous(sc, times)
    except (ValueError, ArithmeticError, RuntimeError):
        return None
    finite = np.isfinite(ref.select_dtypes("number").to_numpy()).all()
    return ref if finite else None


def json_safe(value: Any) -> Any:
    """``value`` with numpy scalars made Python and non-finite floats made None (strict JSON)."""
    if isinstance(value, Mapping):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    if value is None or isinstance(value, bool | str):
        return value
    if isinstance(value, int):
        return int(value)
    if isinstance(value, float):
        return float(value) if math.isfinite(value) else None
    if hasattr(value, "item"):  # numpy scalar
        return json_safe(value.item())
    return str(value)


def _replace_dir(tmp: Path, out: Path) -> None:
    """Move the complete ``tmp`` to ``out``, replacing what is there (checked beforehand)."""
    import shutil
    import uuid

    if not (out.exists() or out.is_symlink()):
        os.rename(tmp, out)
        return
    old = out.parent / f".{out.name}.{uuid.uuid4().hex[:8]}.old"
    os.rename(out, old)
    try:
        os.rename(tmp, out)
    except BaseException:
        os.rename(old, out)
        raise
    if old.is_symlink() or not old.is_dir():
        old.unlink()
    else:
        shutil.rmtree(old, ignore_errors=True)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _print_summary(res: Result, out: Path, written: list[str]) -> None:
    sc = res.scenario
    m = res.metrics
    pr = sc.protocol
    from .scenario import LAW_PARAMETERS

    params = ", ".join(f"{p} = {_g(getattr(pr, p))}" for p in LAW_PARAMETERS[pr.law])
    guards = [f"{k} = {_g(v)}" for k, v in pr.guard.model_dump(exclude_none=True).items()]
    rows: list[tuple[str, str]] = [
        ("scenario", f"{sc.name or '(unnamed)'}  (seed {sc.seed})"),
        ("agents", f"n = {sc.agents.n}, {sc.agents.dynamics}"),
        ("law", f"{pr.law} ({params})" + (f", guards: {', '.join(guards)}" if guards else "")),
        (
            "time",
            f"t0 = {_g(sc.time.t0)} s, tf = {_g(sc.time.tf)} s, end = {_g(sc.time.end_time)} s, "
            f"h = {_g(sc.sampling.period)} s",
        ),
    ]
    if m.get("status") == "diverged":
        detail = ""
        ev = res.events
        if len(ev):
            hit = ev[ev["kind"] == "diverged"]
            if len(hit):
                detail = f" ({hit['detail'].iloc[0]})"
        rows.append(("status", f"DIVERGED at t = {_g(m.get('diverged_at'))} s{detail}"))
    else:
        rows.append(("status", str(m.get("status"))))
    never = "n/a" if m.get("status") == "diverged" else "never"
    rows += [
        ("disagreement at tf", _g(m.get("disagreement_at_tf"))),
        ("consensus error at tf", _g(m.get("consensus_error_at_tf"))),
        ("average drift", _g(m.get("average_drift"))),
        ("settling time", _g(m.get("settling_time"), " s", none=never)),
        ("max |u|", _g(m.get("max_abs_input"))),
        ("min λ2, η bound 1/λ2²", f"{_g(m.get('lambda2_min'))}, {_g(m.get('eta_bound'))}"),
    ]
    counts = [
        (key, m.get(f"messages_{key}"))
        for key in ("delivered", "lost", "stale", "link_down", "in_flight")
    ]
    rows.append(
        (
            "messages",
            f"{m.get('messages_sent', 0)} sent: "
            + ", ".join(f"{v} {k.replace('_', ' ')}" for k, v in counts if v is not None),
        )
    )
    rows.append(("wall time", _g(m.get("wall_time_s"), " s", digits=3)))
    rows.append(("wrote", f"{out}{os.sep}"))
    width = max(len(k) for k, _ in rows)
    for key, value in rows:
        _out(f"{key:<{width}}  {value}")
    _out(f"{'':<{width}}  " + " ".join(written))


# --------------------------------------------------------------------------------------
# check


def cmd_check(args: argparse.Namespace) -> int:
    overrides, errors = _parse_overrides(args.overrides)
    sc = _load_collecting(args.scenario, overrides, errors)
    if errors:
        raise BadInput(errors)
    assert sc is not None

    from .checks import diagnostics

    for line in check_report(sc, diagnostics(sc)):
        _out(line)
    return EXIT_OK


#: Round-off amplification above which the end window makes round-off visible / fatal.
VISIBLE_AMPLIFICATION = 1e8
FATAL_AMPLIFICATION = 1e16


def check_report(sc: Scenario, diag: Mapping[str, Any]) -> list[str]:
    """The lines ``fwat-des check`` prints for a scenario and its ``diagnostics``."""
    pr = sc.protocol
    h = sc.sampling.period
    lines = [
        f"scenario {sc.name or '(unnamed)'}: valid",
        f"  n = {sc.agents.n} ({sc.agents.dynamics}), law {pr.law}, h = {_g(h)} s, "
        f"t0 = {_g(sc.time.t0)} s, tf = {_g(sc.time.tf)} s, end = {_g(sc.time.end_time)} s",
        "",
        "graphs",
    ]
    graphs = diag.get("graphs", {})
    table = [("name", "λ2", "λmax", "connected", "edges", "")]
    for name, g in graphs.items():
        table.append(
            (
                name,
                _g(g["lambda2"]),
                _g(g["lambda_max"]),
                "yes" if g["connected"] else "NO",
                str(g["edges"]),
                "" if g.get("in_schedule", True) else "(not in the schedule)",
            )
        )
    widths = [max(len(row[k]) for row in table) for k in range(len(table[0]))]
    for row in table:
        lines.append(
            "  " + "  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)).rstrip()
        )

    lam2 = diag.get("lambda2_min")
    lines += [
        "",
        f"λ̄2 (smallest λ2 over the schedule) = {_g(lam2)}, λmax = {_g(diag.get('lambda_max'))}",
    ]
    if pr.law in ("fwat", "fwat-double", "pal"):
        bound = diag.get("eta_bound")
        if bound is None:
            lines.append("η bound 1/λ̄2²: none (a graph of the schedule is disconnected)")
        else:
            margin = diag.get("eta_margin")
            verdict = (
                "meets the paper's bound"
                if margin is not None and margin > 1
                else "BELOW the paper's bound"
            )
            lines.append(
                f"η bound 1/λ̄2² = {_g(bound)}; η = {_g(pr.eta)}, margin η/bound = {_g(margin)} "
                f"({verdict})"
            )
        if pr.law == "pal" and diag.get("eta_bound_pal") is not None:
            b = diag["eta_bound_pal"]
            ok = pr.eta is not None and pr.eta > b
            lines.append(
                f"Pal's bound 1/λ̄2 = {_g(b)}; margin η/bound = {_g((pr.eta or 0) / b)} "
                f"({'meets' if ok else 'BELOW'} Pal's bound)"
            )

    lines.append("")
    if "c" in diag:
        c = diag["c"]
        c_text = {"pt-linear": "κ·λmax", "pal": "η·λmax"}.get(pr.law, "η·λmax²")
        gain = "κ" if pr.law == "pt-linear" else "η"
        square = "" if pr.law in ("pal", "pt-linear") else "²"
        lines.append(
            f"end window: the sampled law is unstable once tf − t < c·h/2, c = {c_text} = {_g(c)}"
        )
        lines.append(
            f"  unstable window before tf: {_g(diag['unstable_window_s'])} s "
            f"= {_g(diag['unstable_samples'])} samples ({gain}·h·λmax{square}/2)"
        )
        amp = diag["roundoff_amplification"]
        if amp > FATAL_AMPLIFICATION:
            verdict = "round-off grows to the size of the state: expect divergence"
        elif amp > VISIBLE_AMPLIFICATION:
            verdict = "round-off will be amplified to visible levels"
        else:
            verdict = "harmless"
        guarded = _guard_note(sc, diag)
        if guarded:
            verdict = f"unguarded, {verdict}" if amp > VISIBLE_AMPLIFICATION else verdict
        elif amp > VISIBLE_AMPLIFICATION:
            verdict += "; consider protocol.guard.gain_cap"
        lines.append(f"  round-off amplification ∏|1 − c/m| = {amp:.3g}: {verdict}")
        if guarded:
            lines.append(f"  {guarded}")
        elif "gain_cap_stable" in diag:
            lines.append(
                f"  protocol.guard.gain_cap = {_g(pr.guard.gain_cap)} is too large to "
                "stabilise the end window (needs gain_cap·h·"
                + ("λmax" if pr.law in ("pal", "pt-linear") else "λmax²")
                + " ≤ 2)"
            )
    else:
        lines.append(f"end window: law {pr.law} has no prescribed time, no end-window instability")

    first = diag.get("first_sample")
    if first is not None:
        d0, d1 = first["disagreement_t0"], first["disagreement_after_first_sample"]
        head = "OVERSHOOTS" if first["overshoots"] else "no overshoot"
        lines.append(
            f"first sample: {head} (disagreement {_g(d0)} → {_g(d1)}; "
            f"max |s_i| = {_g(first['max_abs_s'])}, max |u_i| = {_g(first['max_abs_u'])})"
        )
    return lines


def _guard_note(sc: Scenario, diag: Mapping[str, Any]) -> str:
    guard = sc.protocol.guard
    if diag.get("gain_cap_stable"):
        return (
            f"guarded: protocol.guard.gain_cap = {_g(guard.gain_cap)} keeps the end window stable"
        )
    window = diag.get("unstable_window_s")
    if guard.freeze_before is not None and window is not None and guard.freeze_before >= window:
        return (
            f"guarded: protocol.guard.freeze_before = {_g(guard.freeze_before)} s covers the "
            "unstable window"
        )
    return ""


# --------------------------------------------------------------------------------------
# plot


def cmd_plot(args: argparse.Namespace) -> int:
    import tomllib

    directory = Path(args.dir)
    if not directory.is_dir():
        raise BadInput([(args.dir, "no such directory")])
    errors = []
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

    import pandas as pd

    from .plotting import write_figures

    states = pd.read_parquet(directory / "states.parquet")
    events = pd.read_parquet(directory / "events.parquet")
    ref_path = directory / "reference.parquet"
    reference = pd.read_parquet(ref_path) if ref_path.is_file() else None
    protocol = data.get("protocol") if isinstance(data.get("protocol"), dict) else {}
    title = figure_title(data.get("name"), protocol.get("law"))
    paths = write_figures(directory, states, events, tf=float(tf), title=title, reference=reference)
    if paths:
        _out("wrote " + " ".join(str(p) for p in paths))
    else:
        _out("no figures for these dynamics yet")
    return EXIT_OK


# --------------------------------------------------------------------------------------
# output helpers


def _g(value: Any, unit: str = "", *, digits: int = 4, none: str = "n/a") -> str:
    """A number for people: 4 significant digits, ``none`` for None."""
    if value is None:
        return none
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, int):
        return f"{value}{unit}"
    try:
        v = float(value)
    except (TypeError, ValueError):
        return str(value)
    return f"{v:.{digits}g}{unit}"


def _describe(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _write(stream: Any, text: str) -> None:
    try:
        print(text, file=stream)
    except UnicodeEncodeError:  # a terminal or pipe that cannot show λ, η, ≥, ...
        enc = getattr(stream, "encoding", None) or "ascii"
        print(text.encode(enc, "backslashreplace").decode(enc), file=stream)


def _out(text: str) -> None:
    _write(sys.stdout, text)


def _err(text: str) -> None:
    _write(sys.stderr, text)
