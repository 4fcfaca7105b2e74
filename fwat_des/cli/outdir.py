"""Output directories of ``fwat-des run`` and ``fwat-des sweep``: which ones may be written or
replaced.

The policy (:func:`out_problems`): ``--overwrite`` replaces only a directory that holds
nothing but a previous output of the same verb. Every output directory carries a manifest,
``.fwat-des.json`` (the verb and the files written), written last; a directory without one
(written by an older version) is judged by the names each verb writes. A directory that
contains the input files or the current directory is never replaced. (The manifest:
:mod:`fwat_des.output.manifest`; what interrupted or killed writers leave beside an output
directory: :mod:`fwat_des.output.leftovers`.)
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path

from ..output.manifest import (
    ATOMIC_TMP,
    MANIFEST,
    RUN_FILES,
    figure_files,
    read_manifest,
    run_output_names,
)

#: how many offending names an error message lists
SHOWN_NAMES = 5


# --------------------------------------------------------------------------------------
# what is an output


def sweep_output_names(directory: Path) -> frozenset[str]:
    """Every top-level file name the sweep directory ``directory`` can hold: its tables, the
    figures its ``sweep.json`` names or the default ones, ``summary.md``."""
    from ..studies.figures import figure_name
    from ..studies.store import META, RUNS
    from ..studies.summary import DEFAULT_FIGURE_NAMES, SUMMARY

    names = {RUNS, META, SUMMARY, MANIFEST} | figure_files(DEFAULT_FIGURE_NAMES)
    try:
        meta = json.loads((directory / META).read_text(encoding="utf-8"))
        specs = meta.get("figures") or []
        names |= figure_files(figure_name(spec) for spec in specs)
    except (OSError, ValueError, AttributeError, KeyError, TypeError):
        pass  # no sweep.json, or not readable: the default figures only
    return frozenset(names)


def not_written_by(directory: Path, verb: str) -> list[str]:
    """The entries of ``directory`` that ``verb`` did not write there (sorted names)."""
    manifest = read_manifest(directory)
    known = set(run_output_names() if verb == "run" else sweep_output_names(directory))
    if manifest is not None and manifest["verb"] == verb:
        known |= set(manifest["files"])
    foreign = []
    for entry in sorted(os.scandir(directory), key=lambda e: e.name):
        if not _is_output(entry, verb, known):
            foreign.append(entry.name + ("/" if entry.is_dir() else ""))
    return foreign


def output_verb(directory: Path) -> str | None:
    """The verb whose output ``directory`` holds: its manifest's, else guessed from the names
    (``sweep.json`` or ``runs.parquet``: a sweep; a run's table or metrics: a run)."""
    manifest = read_manifest(directory)
    if manifest is not None:
        return str(manifest["verb"])
    from ..studies.store import META, PARTS, RUNS

    names = {e.name for e in os.scandir(directory)}
    if names & {META, RUNS, PARTS}:
        return "sweep"
    if names & RUN_FILES:
        return "run"
    return None


def _is_output(entry: os.DirEntry, verb: str, known: set[str]) -> bool:
    regular = entry.is_file(follow_symlinks=False)
    if regular and entry.name in known:
        return True
    if verb != "sweep":
        return False
    if regular:  # an atomic write of a known file, interrupted
        match = ATOMIC_TMP.match(entry.name)
        return match is not None and match["name"] in known
    from ..studies.kept import KEPT, kept_names
    from ..studies.store import PARTS

    if entry.name == KEPT and entry.is_dir(follow_symlinks=False):
        names = kept_names()
        return all(
            run.is_dir(follow_symlinks=False)
            and all(
                f.is_file(follow_symlinks=False) and f.name in names for f in os.scandir(run.path)
            )
            for run in os.scandir(entry.path)
        )
    if entry.name == PARTS and entry.is_dir(follow_symlinks=False):
        return all(
            part.is_file(follow_symlinks=False)
            and (
                part.name.endswith(".json")
                and not part.name.startswith(".")
                or ATOMIC_TMP.match(part.name) is not None
            )
            for part in os.scandir(entry.path)
        )
    return False


# --------------------------------------------------------------------------------------
# the policy


def out_problems(
    out: Path,
    *,
    verb: str,
    overwrite: bool,
    shown: str,
    inputs: Sequence[tuple[str, str | Path]] = (),
    replace: bool = True,
) -> list[tuple[str, str]]:
    """Why ``out`` cannot be the output directory of ``verb``, as ``("--out", message)`` pairs
    (none: it can).

    ``out`` must be, or be creatable as, a writable directory. An existing non-empty one is
    replaced only with ``overwrite``, and only when it holds nothing but a previous output of
    ``verb`` and contains neither an input file (``inputs``: ``(what, path)`` pairs, e.g.
    ``("scenario file", "d/my.toml")``) nor the current directory. ``replace=False``
    (``sweep --resume``: the directory is added to, never replaced) checks only that it can be
    written. ``shown`` is ``out`` as the user gave it.
    """
    out = Path(os.path.abspath(out))
    if not os.path.lexists(out):
        parent = _existing_ancestor(out.parent)
        if not parent.is_dir():
            return [("--out", f"cannot create {shown}: {parent} is not a directory")]
        return _writable_problems(parent, shown)
    if not out.is_dir():
        return [("--out", f"{shown} exists and is not a directory")]
    if not os.access(out, os.R_OK | os.X_OK):
        return [("--out", f"cannot read {shown} (no permission) to see what it holds")]
    problems = _writable_problems(out.parent, shown) if verb == "run" or overwrite else []
    if verb == "sweep":
        problems += _writable_problems(out, shown)
    if problems or not replace:
        return problems
    empty = not any(os.scandir(out))
    if empty and verb != "run":  # a sweep writes into an empty directory, a run replaces it
        return []
    reasons = _replacement_problems(out, verb, inputs, empty=empty)
    if not reasons:
        if empty or overwrite:
            return []
        hint = (
            "--resume to add the missing runs, or --overwrite" if verb == "sweep" else "--overwrite"
        )
        return [("--out", f"{shown} exists and is not empty (use {hint} to replace it)")]
    if overwrite or empty:
        return [("--out", f"refusing to replace {shown}: {why}") for why in reasons]
    head = f"{shown} exists and is not empty, and --overwrite would not replace it"
    return [("--out", f"{head}: {why}") for why in reasons]


def run_out_problems(
    out: Path, scenario: str | Path, *, overwrite: bool, shown: str
) -> list[tuple[str, str]]:
    """:func:`out_problems` for ``fwat-des run SCENARIO --out OUT``."""
    return out_problems(
        out, verb="run", overwrite=overwrite, shown=shown, inputs=[("scenario file", scenario)]
    )


def sweep_out_problems(
    out: Path, study: str | Path, *, overwrite: bool, resume: bool, shown: str
) -> list[tuple[str, str]]:
    """:func:`out_problems` for ``fwat-des sweep STUDY --out OUT``: the study file and its base
    scenario file are inputs; with ``resume`` the directory is only added to."""
    inputs: list[tuple[str, str | Path]] = [("study file", study)]
    base = _study_base(Path(study))
    if base is not None:
        inputs.append(("base scenario file", base))
    return out_problems(
        out, verb="sweep", overwrite=overwrite, shown=shown, inputs=inputs, replace=not resume
    )


def _replacement_problems(
    out: Path, verb: str, inputs: Sequence[tuple[str, str | Path]], *, empty: bool
) -> list[str]:
    reasons = []
    if _contains(out, Path.cwd()):
        reasons.append("it contains the current directory")
    named = set()  # inputs at the top of out, not listed again as files in the way
    for what, path in inputs:
        if Path(path).exists() and _contains(out, Path(path)):
            reasons.append(f"it contains the {what} {path}")
            if os.path.samefile(Path(path).parent, out):
                named.add(Path(path).name)
    if empty:
        return reasons
    other = output_verb(out)
    if other is not None and other != verb:
        reasons.append(f"it holds the output of fwat-des {other}, not of fwat-des {verb}")
        return reasons
    foreign = [name for name in not_written_by(out, verb) if name not in named]
    if foreign:
        listed = ", ".join(foreign[:SHOWN_NAMES])
        if len(foreign) > SHOWN_NAMES:
            listed += f" and {len(foreign) - SHOWN_NAMES} more"
        reasons.append(f"it holds files that fwat-des {verb} did not write: {listed}")
    return reasons


def _contains(directory: Path, path: Path) -> bool:
    """Whether ``path`` is ``directory`` or inside it, literally or once symlinks resolve."""
    dirs = {Path(os.path.abspath(directory)), Path(os.path.realpath(directory))}
    paths = {Path(os.path.abspath(path)), Path(os.path.realpath(path))}
    return any(p == d or d in p.parents for p in paths for d in dirs)


def _existing_ancestor(path: Path) -> Path:
    while not os.path.lexists(path) and path.parent != path:
        path = path.parent
    return path


def _writable_problems(directory: Path, shown: str) -> list[tuple[str, str]]:
    if os.access(directory, os.W_OK | os.X_OK):
        return []
    why = "no permission, or a read-only file system"
    return [("--out", f"cannot write {shown}: {directory} is not writable ({why})")]


def _study_base(study: Path) -> Path | None:
    """The base scenario file a study file names (``sweep.base``, relative to it), if any."""
    import tomllib

    try:  # a study file is small; anything else is load_study's to report
        if not study.is_file() or study.stat().st_size > 1 << 20:
            return None
        base = tomllib.loads(study.read_text(encoding="utf-8"))["sweep"]["base"]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return study.parent / base if isinstance(base, str) and base else None
