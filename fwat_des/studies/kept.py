"""The tables a sweep keeps of each finished run (``keep = ["states"]``), and a sweep
directory read back (:func:`load_study`).

A kept run is ``DIR/kept/RUN_ID/``: the tables asked for as Parquet and ``scenario.json``,
the run's resolved scenario. It is written by the sweep's own process (a worker sends its
tables back with its row) before the row is recorded, all at once (a temporary sibling
renamed into place), so a recorded row's kept tables are complete; a run interrupted
before its row was recorded leaves no kept directory behind (an orphan temporary one is
removed by the next write).

Imports: the output (Result), the scenario, studies.store.
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import pandas as pd

    from ..output.results import Result

#: the sub-directory of the kept runs, and what can be kept
KEPT = "kept"
KEEP_TABLES = ("states", "messages", "events")
SCENARIO_JSON = "scenario.json"


def write_kept(directory: Path, run_id: str, tables: Mapping[str, Any], scenario: Any) -> None:
    """``DIR/kept/RUN_ID/`` with ``tables`` and the run's scenario dict, all at once."""
    root = directory / KEPT
    root.mkdir(exist_ok=True)
    final, tmp = root / run_id, root / f".{run_id}.tmp"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    try:
        for name, frame in tables.items():
            frame.to_parquet(tmp / f"{name}.parquet", engine="pyarrow", index=False)
        text = json.dumps(scenario, allow_nan=True, ensure_ascii=False)
        (tmp / SCENARIO_JSON).write_text(text, encoding="utf-8")
        if final.exists():  # (the same run again: resume after a crash between the two)
            shutil.rmtree(final)
        os.replace(tmp, final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def kept_names() -> frozenset[str]:
    """The files a kept run's directory may hold (what ``--overwrite`` may replace)."""
    return frozenset({f"{t}.parquet" for t in KEEP_TABLES} | {SCENARIO_JSON})


@dataclass
class StudyResults:
    """A sweep directory: its runs table, its description and the kept runs' results.

    Attributes
    ----------
    runs : DataFrame
        ``runs.parquet``: one row per recorded run.
    meta : dict
        ``sweep.json``: the study (base scenario, axes, repeats, measures, keep).
    directory : Path
    """

    runs: pd.DataFrame
    meta: dict[str, Any]
    directory: Path
    _cache: dict[str, Result] = field(default_factory=dict, repr=False)

    @property
    def kept(self) -> list[str]:
        """The run ids whose tables were kept, in the order of the runs table."""
        root = self.directory / KEPT
        have = {p.name for p in root.iterdir() if p.is_dir()} if root.is_dir() else set()
        return [r for r in self.runs["run_id"] if r in have]

    def result(self, run_id: str) -> Result:
        """The :class:`~fwat_des.output.results.Result` of a kept run: its kept tables (the
        others empty), its row's metrics, its resolved scenario."""
        if run_id not in self._cache:
            self._cache[run_id] = _load_kept(self.directory, run_id, self.runs)
        return self._cache[run_id]

    def results(self) -> Iterator[tuple[Any, Result]]:
        """Each kept run's row and result, in the order of the runs table."""
        rows = self.runs.set_index("run_id", drop=False)
        for run_id in self.kept:
            yield rows.loc[run_id], self.result(run_id)

    def __repr__(self) -> str:
        counts = self.runs["status"].value_counts().to_dict() if len(self.runs) else {}
        status = ", ".join(f"{v} {k}" for k, v in counts.items()) or "no runs"
        return (
            f"StudyResults({str(self.directory)!r}, {len(self.runs)} runs: {status}; "
            f"{len(self.kept)} kept)"
        )


def load_study(directory: str | Path) -> StudyResults:
    """A sweep directory written by ``fwat-des sweep`` or :func:`fwat_des.sweep`: its rows,
    and the results of the runs whose tables it kept (``keep = ["states"]``).

    Raises
    ------
    FileNotFoundError
        If ``directory`` holds no ``runs.parquet``.
    """
    import pandas as pd

    from .store import META, RUNS, read_meta

    directory = Path(directory)
    if not (directory / RUNS).is_file():
        raise FileNotFoundError(f"{directory}: not a sweep directory (no {RUNS})")
    meta = read_meta(directory) if (directory / META).is_file() else {}
    return StudyResults(pd.read_parquet(directory / RUNS), meta, directory)


def _load_kept(directory: Path, run_id: str, runs: pd.DataFrame) -> Result:
    import pandas as pd

    from ..output.metrics import METRICS
    from ..output.results import EVENT_COLUMNS, Result
    from ..scenario.load import load_scenario

    where = directory / KEPT / run_id
    if not where.is_dir():
        raise KeyError(f"run {run_id!r}: its tables were not kept (see keep = [...])")
    scenario = load_scenario(
        json.loads((where / SCENARIO_JSON).read_text(encoding="utf-8")), warn=False
    )
    tables = {
        t: pd.read_parquet(where / f"{t}.parquet") if (where / f"{t}.parquet").is_file() else None
        for t in KEEP_TABLES
    }
    row = runs.set_index("run_id").loc[run_id]
    metrics = {m: _plain(row[m]) for m in METRICS if m in row.index}
    empty_events = pd.DataFrame({c: [] for c in EVENT_COLUMNS})
    return Result(
        tables["states"] if tables["states"] is not None else pd.DataFrame(),
        tables["messages"] if tables["messages"] is not None else pd.DataFrame(),
        tables["events"] if tables["events"] is not None else empty_events,
        metrics,
        scenario,
        extra={"run_id": run_id, "kept": [t for t, v in tables.items() if v is not None]},
    )


def _plain(value: Any) -> Any:
    """A table cell as a Python value (None for a missing one)."""
    import pandas as pd

    if value is None or (not isinstance(value, str) and pd.isna(value)):
        return None
    return value.item() if hasattr(value, "item") else value
