"""The sweep directory on disk: ``runs.parquet``, its journal of finished runs, ``sweep.json``.

Every finished run is written at once as one small JSON file ``.parts/RUN_ID.json`` (to a
temporary name, then renamed: a file is there whole or not at all), and ``runs.parquet`` is
rewritten from every recorded row — to a temporary file renamed over the old one — at most
once a second while the sweep runs and once at its end. A sweep killed at any instant thus
leaves a readable ``runs.parquet`` (missing at most the last second's rows) and a journal
with every finished run; ``--resume`` reads both, and at the end of a complete sweep the
journal is folded into ``runs.parquet`` and removed. (JSON parts keep every float exactly,
inf and nan included, and are cheap to write one per run.)
"""

from __future__ import annotations

import json
import os
import shutil
import time
import uuid
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

RUNS = "runs.parquet"
META = "sweep.json"
PARTS = ".parts"
#: seconds between rewrites of runs.parquet while a sweep runs
FLUSH_EVERY_S = 1.0

#: The metrics of SPEC §4 (after ``status``), in column order.
METRIC_COLUMNS = (
    "diverged_at",
    "disagreement_at_tf",
    "consensus_error_at_tf",
    "average_drift",
    "settling_time",
    "max_abs_input",
    "messages_sent",
    "messages_delivered",
    "messages_lost",
    "messages_stale",
    "messages_link_down",
    "messages_in_flight",
    "lambda2_min",
    "eta_bound",
    "wall_time_s",
)
COUNT_COLUMNS = tuple(c for c in METRIC_COLUMNS if c.startswith("messages_"))
#: Every run status (SPEC §6).
STATUSES = ("ok", "diverged", "failed", "crashed", "timeout")


def atomic_write_bytes(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex[:8]}.tmp")
    try:
        tmp.write_bytes(data)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_meta(directory: Path, meta: Mapping[str, Any]) -> None:
    text = json.dumps(meta, indent=2, ensure_ascii=False, allow_nan=True, default=str)
    atomic_write_bytes(directory / META, (text + "\n").encode("utf-8"))


def read_meta(directory: Path) -> dict[str, Any]:
    return json.loads((directory / META).read_text(encoding="utf-8"))


def rows_to_frame(rows: Iterable[Mapping[str, Any]], columns: list[str]) -> Any:
    """One DataFrame from row dicts, with the same dtypes however many rows there are:
    float metrics float64 (null → NaN), counts nullable Int64, repeat and seed int64."""
    import pandas as pd

    rows = list(rows)
    extra = sorted({k for r in rows for k in r} - set(columns))
    frame = pd.DataFrame.from_records(
        [[r.get(c) for c in columns + extra] for r in rows], columns=columns + extra
    )
    for c in frame.columns:
        if c in ("repeat", "seed"):
            frame[c] = frame[c].astype("int64")
        elif c in COUNT_COLUMNS:
            frame[c] = frame[c].astype("Int64")
        elif c in ("status", "error", "run_id"):
            frame[c] = frame[c].astype(object).where(frame[c].notna(), None)
        elif c in METRIC_COLUMNS or c.startswith(("pred_", "end_", "roundoff_", "first_")):
            if c == "pred_overshoots":
                frame[c] = frame[c].astype("boolean")
            else:
                frame[c] = pd.to_numeric(frame[c], errors="coerce").astype("float64")
    return frame


class RunStore:
    """The rows of one sweep directory: those found there (``--resume``) and those recorded
    since, kept in plan order (``order``: run_id → position)."""

    def __init__(self, directory: Path, columns: list[str], order: Mapping[str, int]):
        self.directory = directory
        self.parts = directory / PARTS
        self.columns = columns
        self.order = dict(order)
        self.rows: dict[str, dict[str, Any]] = {}
        self._last_flush = time.monotonic()

    # reading -----------------------------------------------------------------------------
    def load(self) -> dict[str, dict[str, Any]]:
        """Rows already recorded: ``runs.parquet`` plus the journal (whole files only)."""
        found: dict[str, dict[str, Any]] = {}
        path = self.directory / RUNS
        if path.is_file():
            import pyarrow.parquet as pq

            for row in pq.read_table(path).to_pylist():
                if row.get("run_id"):
                    found[row["run_id"]] = row
        if self.parts.is_dir():
            for part in sorted(self.parts.glob("*.json")):
                try:
                    row = json.loads(part.read_text(encoding="utf-8"))
                except (OSError, ValueError):
                    continue  # never written whole (cannot happen with rename) or unreadable
                found[row["run_id"]] = row
        self.rows.update(found)
        return found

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
        return rows_to_frame(ordered, self.columns)

    def flush(self) -> Any:
        """Rewrite ``runs.parquet`` atomically from every row recorded; returns the frame."""
        import io

        frame = self.frame()
        buf = io.BytesIO()
        frame.to_parquet(buf, engine="pyarrow", index=False)
        atomic_write_bytes(self.directory / RUNS, buf.getvalue())
        self._last_flush = time.monotonic()
        return frame

    def finish(self) -> Any:
        """The final table: written, and the journal removed (everything is in it now)."""
        import pandas as pd

        self.flush()
        shutil.rmtree(self.parts, ignore_errors=True)
        return pd.read_parquet(self.directory / RUNS)  # exactly what is on disk
