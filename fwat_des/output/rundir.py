"""The run directory: what ``fwat-des run`` leaves on disk, written atomically.

Tables as Parquet, ``metrics.json`` (strict JSON), the resolved ``scenario.toml`` with its
provenance, the continuous-time overlay and the figures — first into a temporary sibling of
the output directory, renamed into place only when complete.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .manifest import METRICS_FILE, REFERENCE_FILE, SCENARIO_FILE, TABLES

if TYPE_CHECKING:
    from .drawer import FigureHelper
    from .results import Result

#: the continuous-time overlay is computed for runs up to this many agents, at most at
#: this many instants
OVERLAY_MAX_AGENTS, OVERLAY_MAX_TIMES = 50, 1000
#: ... and given up (no overlay) beyond this many right-hand-side evaluations: the shipped
#: scenarios need at most ~9 000; a stiff one (η = 1e5) would keep DOP853 busy for minutes
OVERLAY_MAX_EVALUATIONS = 200_000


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


def provenance(source: str, overrides: Sequence[str]) -> dict[str, str]:
    import datetime
    import importlib.metadata
    import platform

    from .manifest import package_version

    prov = {
        "fwat_des": package_version(),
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


def write_run(
    out: Path,
    res: Result,
    provenance: dict[str, str],
    no_figures: bool,
    *,
    formats: Sequence[str] = ("png",),
    helper: FigureHelper | None = None,
) -> list[str]:
    """Write every file into a temporary sibling of ``out``, then rename it into place.
    ``helper``: the :class:`~fwat_des.output.drawer.FigureHelper` to draw the figures.

    The temporary directory is removed on any exception (KeyboardInterrupt included); while
    it is written, a lock inside it tells :func:`~fwat_des.output.leftovers.clean_siblings`
    (run by the next ``fwat-des run`` into the same parent) that it is not the debris of a
    killed run. The manifest (:mod:`fwat_des.output.manifest`) is written last, before the
    swap.
    """
    import shutil
    import tempfile

    from .leftovers import writer_lock
    from .manifest import write_manifest

    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent))
    try:
        with writer_lock(tmp) as lock:
            os.chmod(tmp, 0o777 & ~_umask())
            names = write_run_files(
                tmp, res, provenance, figures=() if no_figures else formats, helper=helper
            )
            write_manifest(tmp, "run", names)
            lock.unlink()  # still held until the swap is done; never part of the output
            _replace_dir(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return names


def save_result(
    res: Result,
    directory: Path,
    *,
    figures: bool,
    overwrite: bool,
    formats: Sequence[str] = ("png",),
) -> list[str]:
    """:meth:`~fwat_des.output.results.Result.save`: :func:`write_run`, where ``directory``
    may be replaced (as ``fwat-des run --overwrite`` decides: only an earlier run's output,
    never files of one's own or the current directory)."""
    from .manifest import read_manifest, run_output_names

    if os.path.lexists(directory):
        if not directory.is_dir():
            raise NotADirectoryError(f"{directory} exists and is not a directory")
        entries = list(os.scandir(directory))
        if entries:
            if not overwrite:
                raise FileExistsError(
                    f"{directory} exists and is not empty (overwrite=True replaces an earlier "
                    "run's output)"
                )
            manifest = read_manifest(directory)
            known = set(run_output_names())
            if manifest is not None and manifest["verb"] == "run":
                known |= set(manifest["files"])
            foreign = sorted(
                e.name
                for e in entries
                if not (e.is_file(follow_symlinks=False) and e.name in known)
            )
            cwd = Path.cwd().resolve()
            if foreign or cwd == directory.resolve() or directory.resolve() in cwd.parents:
                why = (
                    f"it holds {', '.join(foreign[:5])}, not written by fwat-des run"
                    if foreign
                    else "it contains the current directory"
                )
                raise FileExistsError(f"refusing to replace {directory}: {why}")
    prov = provenance("fwat_des.Result.save", [])
    return write_run(directory, res, prov, not figures, formats=formats)


def write_run_files(
    directory: Path,
    res: Result,
    provenance: Mapping[str, str],
    *,
    figures: Sequence[str] = ("png",),
    helper: FigureHelper | None = None,
) -> list[str]:
    """The files of a run directory, written into ``directory``; returns their names.
    ``figures``: the formats to draw the figures in (none: no figures), by ``helper`` where
    it is given and suits the run (:meth:`~fwat_des.output.drawer.FigureHelper.suits`),
    else here."""
    import json

    from ..scenario.tomlwrite import applicable, dumps

    names = []
    for table in TABLES:
        getattr(res, table).to_parquet(
            directory / f"{table}.parquet", engine="pyarrow", index=False
        )
        names.append(f"{table}.parquet")
    text = json.dumps(json_safe(res.metrics), indent=2, allow_nan=False)
    (directory / METRICS_FILE).write_text(text + "\n", encoding="utf-8")
    names.append(METRICS_FILE)
    data = applicable(res.scenario.to_dict())
    data["provenance"] = dict(provenance)
    header = (
        "# The resolved scenario of this run (defaults filled in, --set overrides applied),\n"
        "# written by fwat-des run; `fwat-des run scenario.toml --out DIR` runs it again.\n\n"
    )
    (directory / SCENARIO_FILE).write_text(header + dumps(data), encoding="utf-8")
    names.append(SCENARIO_FILE)
    reference = continuous_overlay(res)
    if reference is not None:
        reference.to_parquet(directory / REFERENCE_FILE, engine="pyarrow", index=False)
        names.append(REFERENCE_FILE)
    drawn = None
    if figures and helper is not None and helper.suits(len(res.states)):
        drawn = helper.draw(directory, figures)
    if drawn is not None:
        names += drawn
    elif figures:
        from .plotting import write_figures

        paths = write_figures(
            directory,
            res.states,
            res.events,
            tf=res.scenario.time.tf,
            title=figure_title(res.scenario.name, res.scenario.protocol.law),
            reference=reference,
            scenario=res.scenario,
            formats=figures,
        )
        names += [p.name for p in paths]
    return names


def draw_run_directory(
    directory: Path, formats: Sequence[str], part: tuple[int, int] = (0, 1)
) -> list[Path]:
    """Draw the figures of the run directory ``directory`` from its files (``states`` and
    ``events`` tables, ``scenario.toml``, the overlay if there is one) into it, as
    :func:`write_run_files` draws them from a :class:`Result`; returns the paths written.
    The files must exist and the scenario must name ``time.tf`` (``fwat-des plot`` checks).
    ``part``: which of the figures (:func:`~fwat_des.output.plotting.write_figures`)."""
    import tomllib

    import pandas as pd

    from ..scenario.load import ScenarioError, load_scenario
    from .plotting import write_figures

    data = tomllib.loads((directory / SCENARIO_FILE).read_text(encoding="utf-8"))
    states = pd.read_parquet(directory / "states.parquet")
    events = pd.read_parquet(directory / "events.parquet")
    ref_path = directory / REFERENCE_FILE
    reference = pd.read_parquet(ref_path) if ref_path.is_file() else None
    protocol = data.get("protocol")
    protocol = protocol if isinstance(protocol, dict) else {}
    try:
        scenario = load_scenario(data, warn=False)
    except ScenarioError:
        scenario = None  # figures that need offsets or t1 then do without them
    return write_figures(
        directory,
        states,
        events,
        tf=float(data["time"]["tf"]),
        title=figure_title(data.get("name"), protocol.get("law")),
        reference=reference,
        scenario=scenario,
        formats=formats,
        part=part,
    )


def figure_title(name: Any, law: Any) -> str | None:
    """``name — law`` for the figures (either part may be missing)."""
    parts = [str(p) for p in (name, law) if isinstance(p, str)]
    return " — ".join(parts) or None


def continuous_overlay(res: Result) -> Any:
    """The continuous-time solution on (a subsample of) the run's log grid, to draw the run
    over — or None where there is none (unsupported dynamics, too many agents, a reference
    that fails for this scenario)."""
    import warnings

    import numpy as np

    from .. import reference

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
            ref = reference.continuous(sc, times, max_evaluations=OVERLAY_MAX_EVALUATIONS)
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
    """Move the complete ``tmp`` to ``out``, replacing what is there (checked beforehand).

    SIGINT and SIGTERM are held back for the renames, so that ``out`` is always either the old
    directory or the new one, never missing with the old one aside as ``.NAME.*.old`` (only a
    SIGKILL can leave that, and the next run puts it back: ``leftovers.clean_siblings``).
    """
    import shutil
    import uuid

    from .interrupts import deferred_signals

    if not (out.exists() or out.is_symlink()):
        os.rename(tmp, out)
        return
    old = out.parent / f".{out.name}.{uuid.uuid4().hex[:8]}.old"
    swapped = False
    try:
        with deferred_signals():
            os.rename(out, old)
            try:
                os.rename(tmp, out)
            except BaseException:
                os.rename(old, out)
                raise
            swapped = True
    finally:  # a signal held back arrives as the block ends: the old directory still goes
        if swapped:
            if old.is_symlink() or not old.is_dir():
                old.unlink()
            else:
                shutil.rmtree(old, ignore_errors=True)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
