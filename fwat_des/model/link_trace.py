"""``model = "trace"``: replay a measured trace of delays or losses from a CSV or Parquet file.

``network.delay = {model = "trace", path = "traces/wifi.csv"}`` gives the k-th message of a
link the delay of the file's k-th row (column ``delay``, in seconds, ≥ 0);
``network.loss = {model = "trace", path = ...}`` loses it if the row's ``lost`` is true
(``true``/``false`` or 1/0). ``column`` names another column. With columns ``src`` and ``dst``
the file holds one trace per directed link (its rows in file order), and every link that
carries a message must have rows; without them every link replays the same trace. At the end
of its rows a link starts again from the first (``at_end = "loop"``, the default) or keeps the
last value (``at_end = "hold"``). ``path`` is relative to the scenario file (to the current
folder for a scenario given as a table) and stored absolute once loaded. The file is checked
when the scenario loads: a missing file, a missing or bad column, a negative or missing delay
is an error naming the path and the row (rows counted from 1, the header not counted).

Imports: model.link_base, model.params (pandas to read the file).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import StrictStr

from .link_base import DelayModel, LossModel, ParamsError
from .params import Params

#: the file suffixes read, and how
FORMATS = {".csv": "csv", ".parquet": "parquet", ".pq": "parquet"}


class TraceDelayParams(Params):
    path: StrictStr
    column: StrictStr = "delay"
    at_end: Literal["loop", "hold"] = "loop"


class TraceLossParams(Params):
    path: StrictStr
    column: StrictStr = "lost"
    at_end: Literal["loop", "hold"] = "loop"


#: (path, column, kind) → (file stamp, {link or None: values}), the traces read so far
_TRACES: dict[tuple[str, str, str], tuple[tuple[int, int], dict[Any, np.ndarray]]] = {}


def _row(k: int, fmt: str) -> str:
    return f"row {k + 1}" + (f" (line {k + 2})" if fmt == "csv" else "")


def _read(path: Path, column: str, kind: str) -> dict[Any, np.ndarray]:
    """The file's values of ``column`` by directed link (key None: one trace for all);
    ParamsError naming the key, the path and the row at fault."""
    import pandas as pd

    fmt = FORMATS.get(path.suffix.lower())
    if fmt is None:
        raise ParamsError([("path", f"{path}: must be a .csv or .parquet file")])
    if not path.is_file():
        raise ParamsError([("path", f"{path}: no such file")])
    try:
        table = pd.read_csv(path) if fmt == "csv" else pd.read_parquet(path)
    except Exception as exc:
        what = f"{path}: cannot read it ({type(exc).__name__}: {exc})"
        raise ParamsError([("path", what)]) from None
    if column not in table.columns:
        have = ", ".join(map(str, table.columns)) or "none"
        raise ParamsError([("column", f"{path}: no column {column!r} (its columns: {have})")])
    if not len(table):
        raise ParamsError([("path", f"{path}: no rows")])
    values = _values(table[column], path, column, kind, fmt)
    links = [c for c in ("src", "dst") if c in table.columns]
    if not links:
        return {None: values}
    if len(links) == 1:
        raise ParamsError([("path", f"{path}: a {links[0]} column needs its twin (src and dst)")])
    ids = []
    for c in ("src", "dst"):
        col = pd.to_numeric(table[c], errors="coerce").to_numpy(dtype=float)
        bad = np.flatnonzero(~((col >= 0) & (col == np.floor(col))))
        if len(bad):
            k = int(bad[0])
            raise ParamsError(
                [("path", f"{path}, {_row(k, fmt)}: {c} = {table[c].iloc[k]!r} is not an agent")]
            )
        ids.append(col.astype(np.int64))
    out: dict[Any, np.ndarray] = {}
    order = np.lexsort((np.arange(len(values)), ids[1], ids[0]))  # by link, then file order
    src, dst, vals = ids[0][order], ids[1][order], values[order]
    starts = np.flatnonzero(np.r_[True, (src[1:] != src[:-1]) | (dst[1:] != dst[:-1])])
    for a, b in zip(starts, np.r_[starts[1:], len(vals)], strict=True):
        out[(int(src[a]), int(dst[a]))] = vals[a:b]
    return out


def _values(col: Any, path: Path, column: str, kind: str, fmt: str) -> np.ndarray:
    """A column as delays in seconds (finite, ≥ 0) or losses (bool)."""
    import pandas as pd

    raw = col.to_numpy()
    if kind == "delay":
        num = pd.to_numeric(col, errors="coerce").to_numpy(dtype=float)
        bad = np.flatnonzero(~(np.isfinite(num) & (num >= 0)))
        if len(bad):
            k = int(bad[0])
            what = "negative" if np.isfinite(num[k]) else "not a finite number"
            raise ParamsError(
                [("path", f"{path}, {_row(k, fmt)}: {column} = {raw[k]!r} s is {what}")]
            )
        return num
    words = {"true": True, "false": False, "1": True, "0": False}
    out = np.empty(len(raw), dtype=bool)
    for k, v in enumerate(raw.tolist()):
        flag = words.get(str(v).strip().lower()) if not isinstance(v, bool) else v
        if isinstance(v, int | float) and not isinstance(v, bool) and v in (0, 1):
            flag = bool(v)
        if flag is None:
            raise ParamsError(
                [("path", f"{path}, {_row(k, fmt)}: {column} = {v!r} is not true/false or 1/0")]
            )
        out[k] = flag
    return out


def load_trace(path: str, column: str, kind: str) -> dict[Any, np.ndarray]:
    """The trace of ``kind`` ("delay" or "loss") in ``column`` of the file ``path``, read once
    (again if the file changed)."""
    file = Path(path)
    try:
        st = file.stat()
        stamp = (st.st_mtime_ns, st.st_size)
    except OSError:
        stamp = (0, -1)
    key = (str(file), column, kind)
    hit = _TRACES.get(key)
    if hit is not None and hit[0] == stamp:
        return hit[1]
    table = _read(file, column, kind)
    _TRACES[key] = (stamp, table)
    return table


def _prepare(params: Any, base: Path | None, kind: str) -> Any:
    file = Path(params.path).expanduser()
    if not file.is_absolute():
        file = Path(base if base is not None else ".") / file
    file = file.resolve()
    load_trace(str(file), params.column, kind)  # (its errors name the path and row)
    return type(params).model_validate(params.model_dump() | {"path": str(file)})


def _missing_links(params: Any, kind: str, links: list[tuple[int, int]]) -> list[tuple[str, str]]:
    traces = load_trace(params.path, params.column, kind)
    if None in traces:
        return []
    missing = [link for link in links if link not in traces]
    if not missing:
        return []
    more = f" (nor for {len(missing) - 1} other link(s))" if len(missing) > 1 else ""
    a, b = missing[0]
    return [("path", f"{params.path} has no rows for link {a} → {b}{more}, which may send")]


class _Replay:
    """A link's trace, replayed from its first row, then looped or held at its end."""

    def _setup(self, params: Any, link: Any, kind: str) -> None:
        traces = load_trace(params.path, params.column, kind)
        if None in traces:
            values = traces[None]
        elif link is None:
            raise ValueError(f"trace {params.path} holds one trace per link: give the link")
        else:
            found = traces.get(tuple(link))
            if found is None:
                raise ValueError(
                    f"trace {params.path} has no rows for link {link[0]} → {link[1]} "
                    "(a trace with src and dst columns must cover every link that sends)"
                )
            values = found
        self.values = values
        self.loop = params.at_end == "loop"
        self.position = 0

    def next_values(self, size: int) -> np.ndarray:
        k = self.position + np.arange(size)
        m = len(self.values)
        self.position += size
        return self.values[k % m if self.loop else np.minimum(k, m - 1)]


class TraceDelay(_Replay, DelayModel):
    """Delays replayed from a trace file (module docstring)."""

    name = "trace"
    Params = TraceDelayParams
    uses_rng = False

    @classmethod
    def prepare(cls, params: Any, base: Path | None) -> Any:
        return _prepare(params, base, "delay")

    @classmethod
    def check_links(cls, params: Any, links: list[tuple[int, int]]) -> list[tuple[str, str]]:
        return _missing_links(params, "delay", links)

    def __init__(self, params: Any, rng: Any, link: Any = None):
        super().__init__(params, rng, link)
        self._setup(params, link, "delay")

    def draw(self, rng: Any, size: int) -> np.ndarray:
        return self.next_values(size)


class TraceLoss(_Replay, LossModel):
    """Losses replayed from a trace file (module docstring)."""

    name = "trace"
    Params = TraceLossParams
    uses_rng = False

    @classmethod
    def prepare(cls, params: Any, base: Path | None) -> Any:
        return _prepare(params, base, "loss")

    @classmethod
    def check_links(cls, params: Any, links: list[tuple[int, int]]) -> list[tuple[str, str]]:
        return _missing_links(params, "loss", links)

    def __init__(self, params: Any, rng: Any, link: Any = None):
        super().__init__(params, rng, link)
        self._setup(params, link, "loss")

    def draw(self, rng: Any, size: int) -> np.ndarray:
        return self.next_values(size)
