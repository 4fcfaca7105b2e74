"""What the study figures and tables show of the runs table: a metric's values over a
selection of runs, their median and quartiles, rates (divergence, failure), and the labels of
axes and values."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import pandas as pd


RATES = ("divergence_rate", "failure_rate")
FAILED = ("failed", "crashed", "timeout")


def select(runs: pd.DataFrame, where: Mapping[str, Any] | None) -> pd.DataFrame:
    for axis, value in (where or {}).items():
        runs = runs[runs[axis] == value]
    return runs


def metric_values(runs: pd.DataFrame, metric: str) -> Any:
    """Per run: the metric (failed runs NaN; diverged or never-settled +inf), or the 0/1 of a
    rate."""
    import numpy as np

    status = runs["status"].astype(str)
    if metric == "divergence_rate":
        return np.where(status.isin(FAILED), np.nan, (status == "diverged").astype(float))
    if metric == "failure_rate":
        return status.isin(FAILED).astype(float).to_numpy()
    v = runs[metric].astype("Float64").to_numpy(dtype=float, na_value=np.nan)
    v[np.isnan(v) & ~status.isin(FAILED).to_numpy()] = np.inf
    v[status.isin(FAILED).to_numpy()] = np.nan
    return v


def stats(values: Any, metric: str) -> tuple[float, float, float]:
    """(centre, q25, q75): the mean for a rate, else the median and the quartiles."""
    import numpy as np

    v = np.asarray(values, dtype=float)
    v = v[~np.isnan(v)]
    if len(v) == 0:
        return math.nan, math.nan, math.nan
    if metric in RATES:
        m = float(v.mean())
        return m, m, m
    q = np.quantile(v, [0.25, 0.75], method="nearest")
    return float(np.median(v)), float(q[0]), float(q[1])


def levels(runs: pd.DataFrame, axis: str | None) -> list[Any]:
    if axis is None:
        return [None]
    return list(dict.fromkeys(runs[axis].tolist()))  # grid order (the table is in grid order)


#: the keys whose values are times in seconds (their axes are labelled "(s)")
SECONDS_KEYS = frozenset(
    {"value", "low", "high", "mean", "offset", "median", "period", "jitter"}
    | {"t0", "tf", "end", "t1", "max_age", "freeze_before"}
)


def axis_label(axis: str, names: Mapping[str, str] | None = None) -> str:
    """A readable label of an axis: the study's own (``names``, from ``[sweep.axes]``), a
    fixed one for the common axes, else its dotted path without the section
    (``network.delay.high`` → ``delay high (s)``)."""
    if names and axis in names:
        return names[axis]
    known = {
        "network.delay.value": "delay (s)",
        "loss_rate": "mean loss rate",
        "loss_model": "loss model",
        "loss_burst": "mean loss burst (messages)",
        "empty_start": "empty interval start (s)",
        "empty_length": "empty interval length (s)",
        "sampling.period": "sampling period h (s)",
        "protocol.eta": "η",
        "protocol.kappa": "κ",
        "protocol.law": "law",
        "agents.n": "agents n",
        "agents.x0.uniform.1": "initial spread s (x0 ~ U[0, s])",
    }
    if axis in known:
        return known[axis]
    parts = axis.split(".")
    if len(parts) < 2 or not all(p.replace("_", "").isalnum() for p in parts):
        return axis
    words = parts[1:] if parts[0] in ("network", "protocol", "agents") else parts
    text = " ".join(w.replace("_", " ") for w in words)
    return text + (" (s)" if parts[-1] in SECONDS_KEYS else "")


def fmt_value(v: Any) -> str:
    if isinstance(v, float):
        if v == 0:
            return "0"
        if math.isinf(v):
            return "∞"
        return f"{v:.3g}"
    return str(v)
