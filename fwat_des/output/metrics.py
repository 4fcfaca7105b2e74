"""The metrics of a run, all functions of its tables: disagreement, consensus error, average
drift and settling time (``compute_metrics``), and the quantity that must agree
(``consensus_values``)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd

from ..scenario.schema import Scenario

#: Every metric of a run (``Result.metrics``), in order: scalars, JSON-serialisable.
METRICS = (
    "status",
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


def consensus_values(states: pd.DataFrame, scenario: Scenario | None = None) -> pd.DataFrame:
    """The quantity that must agree, long format ``t, agent, c0[, c1]``.

    Single integrators: x. Double integrators: x − x* (``agents.offsets``). Unicycles: the hand
    minus its formation offset, h − h*, one column per coordinate.
    """
    out = states[["t", "agent"]].copy()
    values = _consensus(states, scenario)
    for k in range(values.shape[1]):
        out[f"c{k}"] = values[:, k]
    return out


def _consensus(states: pd.DataFrame, scenario: Scenario | None) -> np.ndarray:
    """:func:`consensus_values`' columns c0[, c1] as one array (rows × coordinates)."""
    cols = ["hx", "hy"] if "hx" in states.columns else ["x"]
    # (column by column: a frame's states[cols] took 1.3 ms even for a 1000-row table)
    values = np.column_stack([states[c].to_numpy(dtype=float) for c in cols])
    if scenario is not None and scenario.agents.offsets is not None:
        offsets = np.asarray(scenario.agents.offsets, dtype=float)
        values = values - offsets.reshape(len(offsets), -1)[states["agent"].to_numpy()]
    return values


def disagreement(states: pd.DataFrame, scenario: Scenario | None = None) -> pd.Series:
    """max_i x_i(t) − min_i x_i(t) on each logged row (max over coordinates; x = h − h* for
    formations when the scenario is given)."""
    if states.empty:
        return pd.Series(dtype=float, name="disagreement")
    return _spread(states["t"].to_numpy(), _consensus(states, scenario))


def _spread(t: np.ndarray, values: np.ndarray) -> pd.Series:
    """The disagreement of consensus values (rows × coordinates) logged at times ``t``."""
    starts = np.flatnonzero(np.r_[True, t[1:] != t[:-1]])
    size = len(t) // len(starts)
    if np.all(t[starts[1:]] > t[starts[:-1]]) and np.array_equal(
        starts, np.arange(0, len(t), size)
    ):
        # rows grouped by t, in increasing t, equally many per t (the engine's own layout):
        # the groupby below, as one reshape (max and min are exact: the same numbers)
        arr = values.reshape(len(starts), size, values.shape[1])
        spread = (arr.max(axis=1) - arr.min(axis=1)).max(axis=1)
        return pd.Series(spread, index=pd.Index(t[starts], name="t"), name="disagreement")
    g = pd.DataFrame(values).groupby(t, sort=True)
    spread = (g.max() - g.min()).max(axis=1)
    spread.index.name = "t"
    spread.name = "disagreement"
    return spread


def settling_time(spread: pd.Series, tol: float) -> float | None:
    """First logged t after which the disagreement stays ≤ tol · disagreement(t0)."""
    if spread.empty:
        return None
    d0 = float(spread.iloc[0])
    above = np.flatnonzero(spread.to_numpy() > tol * d0)
    if len(above) == 0:
        return float(spread.index[0])
    last = above[-1]
    if last + 1 >= len(spread):
        return None
    return float(spread.index[last + 1])


def finite_or_none(v: float | None) -> float | None:
    return None if v is None or not math.isfinite(v) else float(v)


def compute_metrics(
    states: pd.DataFrame,
    scenario: Scenario,
    initial_mean: np.ndarray,
    *,
    status: str,
    diverged_at: float | None,
) -> dict[str, Any]:
    """The table-derived metrics: disagreement, consensus error and drift at tf, settling."""
    t = states["t"].to_numpy()
    values = _consensus(states, scenario)
    at_tf = t == scenario.time.tf
    out: dict[str, Any] = {"status": status, "diverged_at": diverged_at}
    if at_tf.any() and status == "ok":
        vals = values[at_tf]
        out["disagreement_at_tf"] = float((vals.max(axis=0) - vals.min(axis=0)).max())
        out["consensus_error_at_tf"] = float(np.abs(vals - initial_mean).max())
        out["average_drift"] = float(np.abs(vals.mean(axis=0) - initial_mean).max())
    else:
        out["disagreement_at_tf"] = None
        out["consensus_error_at_tf"] = None
        out["average_drift"] = None
    spread = _spread(t, values) if len(t) else disagreement(states)
    out["settling_time"] = (
        settling_time(spread, scenario.log.settle_tol) if status == "ok" else None
    )
    return out
