"""The sweep directory on disk: ``runs.parquet``, its journal of finished runs, ``sweep.json``.

Every finished run is written at once as one small JSON file ``.parts/RUN_ID.json`` (to a
temporary name, then renamed: a file is there whole or not at all), and ``runs.parquet`` is
rewritten from every recorded row — to a temporary file renamed over the old one — at most
once a second while the sweep runs and once at its end. A sweep killed at any instant thus
leaves a readable ``runs.parquet`` (missing at most the last second's rows) and a journal
with every finished run; ``--resume`` reads both, and at the end of a complete sweep the
journal is folded into ``runs.parquet`` and removed. (JSON parts keep every float exactly,
inf and nan included, and are cheap to write one per run.)

What ``--resume`` reads is checked, row by row: a part file or a row of ``runs.parquet``
that is not a run's row (not a JSON object, no ``run_id``, an unknown ``status``, a value of
the wrong type, axis values or seed that are not its run's) is ignored with a warning naming
the file, and its run is run again; an unreadable ``runs.parquet`` is rebuilt from the
journal. Every column has one Arrow type whatever the rows hold (:func:`write_table`), so
that two tables of one study always have the same schema.

``--overwrite`` of a finished or partial sweep runs the new study into a sibling directory
(:func:`staging_dir`) and swaps it in only once it is complete (:func:`swap_in`): until then
the old study is untouched, and an interrupted overwrite is resumable where it is.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import time
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..output.interrupts import deferred_signals
from ..output.manifest import atomic_write_bytes
from ..output.metrics import METRICS
from ..scenario.load import ScenarioError
from .plan import RUN_COLUMNS

if TYPE_CHECKING:
    import pyarrow as pa

    from .study import Run, Study

RUNS = "runs.parquet"
META = "sweep.json"
PARTS = ".parts"
#: seconds between rewrites of runs.parquet while a sweep runs
FLUSH_EVERY_S = 1.0

#: A run's metrics after ``status`` (fwat_des.output.metrics.METRICS), in column order.
METRIC_COLUMNS = METRICS[1:]
COUNT_COLUMNS = tuple(c for c in METRIC_COLUMNS if c.startswith("messages_"))
#: Every status of a sweep's run.
STATUSES = ("ok", "diverged", "failed", "crashed", "timeout")


class SweepWarning(UserWarning):
    """Something found in a sweep directory and worked around (a damaged journal file)."""


def write_meta(directory: Path, meta: Mapping[str, Any]) -> None:
    text = json.dumps(meta, indent=2, ensure_ascii=False, allow_nan=True, default=str)
    atomic_write_bytes(directory / META, (text + "\n").encode("utf-8"))


def read_meta(directory: Path) -> dict[str, Any]:
    """``sweep.json``; a damaged one is a :class:`ScenarioError` naming it."""
    path = directory / META
    advice = (
        "it says which study the runs belong to, so they cannot be reused: run the study "
        "again with --overwrite (or into a new --out)"
    )
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError:
        raise ScenarioError([(str(path), f"not UTF-8 text; {advice}")]) from None
    except json.JSONDecodeError as exc:
        raise ScenarioError(
            [(str(path), f"not valid JSON ({exc.msg} at line {exc.lineno}): cut short? {advice}")]
        ) from None
    if not isinstance(meta, dict):
        raise ScenarioError([(str(path), f"not a JSON object; {advice}")])
    return meta


def holds_sweep(directory: Path) -> bool:
    """Whether ``directory`` holds (part of) a sweep: its description, table or journal."""
    return any((directory / name).exists() for name in (META, RUNS, PARTS))


def directory_problems(directory: Path, resume: bool, shown: str) -> list[tuple[str, str]]:
    """Why ``directory`` cannot take this sweep (``--out``/``--resume`` errors), or []."""
    if not directory.exists() and not directory.is_symlink():
        return []
    if not directory.is_dir():
        return [("--out", f"{shown} exists and is not a directory")]
    if not any(directory.iterdir()):
        return []
    if not resume:
        what = "a sweep" if holds_sweep(directory) else "other files"
        hint = (
            "use --resume to finish it (only the runs not yet recorded run), or --overwrite "
            "to replace it"
            if holds_sweep(directory)
            else "give a new or empty directory"
        )
        return [("--out", f"{shown} is not empty: it holds {what}; {hint}")]
    if (directory / META).is_file():
        return []
    if holds_sweep(directory):
        return [
            (
                "--resume",
                f"{shown}{os.sep}{META} is missing, so the runs there cannot be matched to this "
                "study: run it again with --overwrite (or into a new --out)",
            )
        ]
    return [("--resume", f"{shown} holds no sweep ({META} is missing) and is not empty")]


# --------------------------------------------------------------------------------------
# the table: one Arrow type per column


def table_schema(study: Study) -> pa.Schema:
    """The columns of the runs table and their Arrow types, the same whatever the rows."""
    import pyarrow as pa

    from .measures import boolean_columns, measure_columns

    fields = [pa.field(a.name, _labels_type(a.labels), metadata={"axis": "1"}) for a in study.axes]
    fields += [pa.field("repeat", pa.int64()), pa.field("seed", pa.int64())]
    fields.append(pa.field("status", pa.string()))
    fields += [
        pa.field(c, pa.int64() if c in COUNT_COLUMNS else pa.float64()) for c in METRIC_COLUMNS
    ]
    booleans = boolean_columns(list(study.measures))
    fields += [
        pa.field(c, pa.bool_() if c in booleans else pa.float64())
        for c in measure_columns(list(study.measures))
    ]
    kinds = {"error": pa.string(), "attempts": pa.int64(), "time_limit_s": pa.float64()}
    fields += [pa.field(c, kinds.get(c, pa.string())) for c in RUN_COLUMNS]
    return pa.schema(fields)


def _labels_type(labels: Sequence[Any]) -> pa.DataType:
    """The Arrow type of an axis column, from the labels it holds."""
    import pyarrow as pa

    try:
        kind = pa.array(list(labels)).type
    except (pa.ArrowException, TypeError, ValueError):
        return pa.string()
    return pa.string() if pa.types.is_null(kind) else kind


def write_table(frame: Any, schema: pa.Schema) -> bytes:
    """``frame`` as Parquet bytes, every column of the type ``schema`` gives it."""
    import io

    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pandas(frame, schema=schema, preserve_index=False)
    buf = io.BytesIO()
    pq.write_table(table, buf)
    return buf.getvalue()


def rows_to_frame(rows: Iterable[Mapping[str, Any]], schema: pa.Schema) -> Any:
    """One DataFrame from row dicts, with the same dtypes however many rows there are:
    floats float64 (null → NaN), counts nullable Int64, repeat and seed int64, strings
    objects (null → None); the axis columns as pandas infers them."""
    import pandas as pd
    import pyarrow as pa

    columns = schema.names
    frame = pd.DataFrame.from_records([[r.get(c) for c in columns] for r in rows], columns=columns)
    for field in schema:
        c, kind = field.name, field.type
        if field.metadata and field.metadata.get(b"axis"):
            continue
        if c in ("repeat", "seed"):
            frame[c] = frame[c].astype("int64")
        elif pa.types.is_integer(kind):
            frame[c] = frame[c].astype("Int64")
        elif pa.types.is_floating(kind):
            frame[c] = pd.to_numeric(frame[c], errors="coerce").astype("float64")
        elif pa.types.is_boolean(kind):
            frame[c] = frame[c].astype("boolean")
        elif pa.types.is_string(kind):
            frame[c] = frame[c].astype(object).where(frame[c].notna(), None)
    return frame


def _fits(value: Any, kind: pa.DataType) -> bool:
    import pyarrow as pa

    if value is None:
        return True
    if pa.types.is_boolean(kind):
        return isinstance(value, bool)
    if isinstance(value, bool):
        return False
    if pa.types.is_integer(kind):
        return isinstance(value, int)
    if pa.types.is_floating(kind):
        return isinstance(value, int | float)
    if pa.types.is_string(kind):
        return isinstance(value, str)
    return True


def _same(a: Any, b: Any) -> bool:
    """Equal, or both NaN."""
    nan = isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b)
    return nan or a == b


class RunStore:
    """The rows of one sweep directory: those found there (``--resume``) and those recorded
    since, kept in plan order; ``schema`` gives the table's columns and their types."""

    def __init__(self, directory: Path, schema: pa.Schema, plan: Sequence[Run]):
        self.directory = directory
        self.parts = directory / PARTS
        self.schema = schema
        self.plan = {run.run_id: run for run in plan}
        self.order = {run.run_id: run.index for run in plan}
        self.rows: dict[str, dict[str, Any]] = {}
        self._last_flush = time.monotonic()

    # reading -----------------------------------------------------------------------------
    def row_problem(self, row: Any, name: str | None = None) -> str | None:
        """What makes ``row`` not a row of this sweep (None if it is one)."""
        if not isinstance(row, dict):
            return f"not a run's row (a JSON {type(row).__name__}, not an object)"
        rid = row.get("run_id")
        if not isinstance(rid, str) or not rid:
            return "not a run's row (no run_id string)"
        if name is not None and name != rid:
            return f"its run_id {rid!r} is not its file name"
        if row.get("status") not in STATUSES:
            return f"status {row.get('status')!r} is not one of {', '.join(STATUSES)}"
        for field in self.schema:
            value = row.get(field.name)
            if not _fits(value, field.type):
                return f"{field.name} = {value!r} is not of type {field.type}"
        run = self.plan.get(rid)
        if run is not None:
            expected = {**run.columns, "repeat": run.repeat, "seed": run.seed}
            for column, value in expected.items():
                if not _same(row.get(column), value):
                    return f"{column} = {row.get(column)!r}, but its run has {value!r}"
        return None

    def load(self) -> list[str]:
        """Read the rows already recorded (``runs.parquet``, then the journal over it);
        returns what was found wrong, one message per file or row, naming it."""
        notes: list[str] = []
        found: dict[str, dict[str, Any]] = {}
        path = self.directory / RUNS
        if path.is_file():
            import pyarrow.parquet as pq

            try:
                rows = pq.read_table(path).to_pylist()
            except Exception as exc:  # any damage: the journal still holds the rows
                rows = []
                notes.append(
                    f"{path}: unreadable ({_describe(exc)}); rebuilt from the journal in "
                    f"{PARTS}{os.sep}, and the runs not there are run again"
                )
            for i, row in enumerate(rows):
                problem = self.row_problem(row)
                if problem:
                    notes.append(f"{path}: row {i}: {problem}; ignored, its run is run again")
                else:
                    found[row["run_id"]] = row
        if self.parts.is_dir():
            for part in sorted(self.parts.glob("*.json")):
                try:
                    row = json.loads(part.read_text(encoding="utf-8"))
                except (OSError, ValueError) as exc:
                    row, problem = None, f"unreadable ({_describe(exc)})"
                else:
                    problem = self.row_problem(row, name=part.stem)
                if problem:
                    notes.append(f"{part}: {problem}; ignored, its run is run again")
                else:
                    found[row["run_id"]] = row
        self.rows.update(found)
        return notes

    # writing -----------------------------------------------------------------------------
    def record(self, row: Mapping[str, Any]) -> None:
        row = dict(row)
        self.parts.mkdir(parents=True, exist_ok=True)
        text = json.dumps(row, allow_nan=True, ensure_ascii=False, default=str)
        atomic_write_bytes(self.parts / f"{row['run_id']}.json", text.encode("utf-8"))
        self.rows[row["run_id"]] = row
        if time.monotonic() - self._last_flush >= FLUSH_EVERY_S:
            self.flush()

    def frame(self) -> Any:
        ordered = sorted(
            self.rows.values(),
            key=lambda r: (self.order.get(r["run_id"], len(self.order)), r["run_id"]),
        )
        return rows_to_frame(ordered, self.schema)

    def flush(self) -> Any:
        """Rewrite ``runs.parquet`` atomically from every row recorded; returns the frame."""
        frame = self.frame()
        atomic_write_bytes(self.directory / RUNS, write_table(frame, self.schema))
        self._last_flush = time.monotonic()
        return frame

    def finish(self) -> Any:
        """The final table: written, and the journal removed (everything is in it now)."""
        import pandas as pd

        self.flush()
        shutil.rmtree(self.parts, ignore_errors=True)
        return pd.read_parquet(self.directory / RUNS)  # exactly what is on disk


def _describe(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


# --------------------------------------------------------------------------------------
# overwriting a sweep: the new one beside the old, swapped in when complete


def staging_dir(out: Path) -> Path:
    """Where ``--overwrite`` runs the new sweep while ``out`` still holds the old one."""
    return out.with_name(f".{out.name}.new")


def _aside(out: Path) -> Path:
    return out.with_name(f".{out.name}.old")


def swap_in(staged: Path, out: Path) -> None:
    """Put the finished sweep ``staged`` at ``out`` and remove the one that was there.

    The two renames run with SIGINT and SIGTERM held back; a process killed between them
    leaves the old sweep aside, and :func:`recover_swap` puts it back.
    """
    aside = _aside(out)
    with deferred_signals():
        if aside.exists():
            shutil.rmtree(aside)
        if out.exists():
            os.rename(out, aside)
        os.rename(staged, out)
    shutil.rmtree(aside, ignore_errors=True)


def recover_swap(out: Path) -> None:
    """Undo what a swap cut short left: the old sweep aside with ``out`` missing goes back
    (the new one stays staged, resumable); an old sweep aside beside ``out`` is removed."""
    aside = _aside(out)
    if not (aside.is_dir() and holds_sweep(aside)):
        return
    if out.exists() or out.is_symlink():
        shutil.rmtree(aside, ignore_errors=True)
    else:
        os.rename(aside, out)
