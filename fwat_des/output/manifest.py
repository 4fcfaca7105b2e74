"""What an output directory says about itself: its manifest, and files written whole or not at
all.

Every directory ``fwat-des run`` or ``fwat-des sweep`` writes carries ``.fwat-des.json`` (the
verb, the files it wrote, the package version), written last, so that a later ``--overwrite``
knows what it may replace (:mod:`fwat_des.cli.outdir`). Files are written through
:func:`atomic_write_bytes`: to ``.NAME.hhhhhhhh.tmp`` beside them, then renamed.
"""

from __future__ import annotations

import json
import os
import re
import uuid
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

#: the manifest every output directory carries, written last
MANIFEST = ".fwat-des.json"
#: the verbs that write output directories
VERBS = ("run", "sweep")
#: the tables of a run directory (``NAME.parquet``) and its other files besides the figures
TABLES = ("states", "messages", "events")
METRICS_FILE, SCENARIO_FILE, REFERENCE_FILE = "metrics.json", "scenario.toml", "reference.parquet"
#: the files of a run directory besides its figures
RUN_FILES = frozenset(
    {f"{t}.parquet" for t in TABLES} | {METRICS_FILE, SCENARIO_FILE, REFERENCE_FILE}
)
#: the file formats figures can be written in (``--format``), the first the default
FIGURE_FORMATS = ("png", "pdf", "svg")


def figure_files(stems: Iterable[str]) -> set[str]:
    """``STEM.EXT`` for every stem and every figure format."""
    return {f"{stem}.{ext}" for stem in stems for ext in FIGURE_FORMATS}


def parse_formats(text: str | Sequence[str]) -> tuple[str, ...]:
    """The figure formats of ``--format png,pdf`` (or of a list), in order, each once.

    Raises
    ------
    ValueError
        For an empty list or a format not in :data:`FIGURE_FORMATS` (every one named).
    """
    items = text.split(",") if isinstance(text, str) else list(text)
    names = [str(item).strip().lower().lstrip(".") for item in items]
    names = [n for n in names if n]
    known = ", ".join(FIGURE_FORMATS)
    if not names:
        raise ValueError(f"name at least one format ({known}; a comma-separated list)")
    unknown = [n for n in names if n not in FIGURE_FORMATS]
    if unknown:
        listed = ", ".join(repr(n) for n in dict.fromkeys(unknown))
        word = "format" if len(set(unknown)) == 1 else "formats"
        raise ValueError(f"unknown {word} {listed} (known: {known}; e.g. png,pdf)")
    return tuple(dict.fromkeys(names))


def run_output_names() -> frozenset[str]:
    """Every name a run directory can hold: its files, its figures, its manifest."""
    from .plotting import ANIMATION, FIGURES

    figures = figure_files(name for kinds in FIGURES.values() for name in kinds)
    return RUN_FILES | figures | {ANIMATION, MANIFEST}


#: :func:`atomic_write_bytes`'s temporary name for ``NAME``: ``.NAME.hhhhhhhh.tmp``
ATOMIC_TMP = re.compile(r"^\.(?P<name>.+)\.[0-9a-f]{8}\.tmp$")


def package_version() -> str:
    """fwat_des's installed version (pyproject.toml's), or ``"unknown"`` from a bare tree."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("fwat_des")
    except PackageNotFoundError:  # pragma: no cover - a source tree that was not installed
        return "unknown"


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` whole or not at all (a temporary sibling, renamed)."""
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex[:8]}.tmp")
    try:
        tmp.write_bytes(data)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_manifest(directory: Path, verb: str, names: Sequence[str]) -> None:
    """Record in ``directory`` that ``verb`` wrote ``names`` there (atomically; the names of
    an earlier manifest of the same verb that are still there are kept)."""
    previous = read_manifest(directory)
    files = set(names)
    if previous is not None and previous["verb"] == verb:
        files |= {n for n in previous["files"] if (directory / n).exists()}
    data: dict[str, Any] = {"written_by": "fwat-des", "version": package_version(), "verb": verb}
    data["files"] = sorted(files)
    text = json.dumps(data, indent=2, ensure_ascii=False) + "\n"
    atomic_write_bytes(directory / MANIFEST, text.encode("utf-8"))


def read_manifest(directory: Path) -> dict[str, Any] | None:
    """The manifest of ``directory``: ``{"verb": ..., "files": [...]}``, or None where there is
    none or it is unreadable (the directory is then judged by its names alone)."""
    try:
        data = json.loads((directory / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict) or data.get("verb") not in VERBS:
        return None
    files = data.get("files")
    if not isinstance(files, list):
        return None
    plain = [f for f in files if isinstance(f, str) and f and os.sep not in f and "/" not in f]
    return {"verb": data["verb"], "files": plain}
