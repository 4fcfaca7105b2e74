"""The assertion helpers of :mod:`fwat_des.testing` (see there).

Each takes a :class:`fwat_des.Result` and raises :class:`AssertionError` naming what failed,
where and by how much; they return ``None`` on success.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from ..engine.network import STATUSES as MESSAGE_STATUSES
from ..model.dynamics import DYNAMICS

if TYPE_CHECKING:
    from ..output.results import Result
    from ..scenario.schema import Scenario

__all__ = [
    "assert_average_preserved",
    "assert_consensus_by",
    "assert_matches_reference",
    "assert_messages_conserved",
]

#: Message statuses whose counts must add up to ``messages_sent``.
STATUSES = MESSAGE_STATUSES
#: Input columns: not compared against the reference (they are held, not states).
_INPUT_COLUMNS = tuple(
    dict.fromkeys(c for cls in DYNAMICS.values() for c in (*cls.input_columns, *cls.extra_columns))
)


def assert_consensus_by(result: Result, t: float, tol: float) -> None:
    """Assert that the agents agree to within ``tol`` from time ``t`` on.

    Parameters
    ----------
    result : Result
        A finished run.
    t : float
        Time (s). The check uses the first logged row at or after ``t``.
    tol : float
        Largest allowed disagreement max_i x_i − min_i x_i (max over coordinates; for
        double integrators with offsets and formations, of x − x* or h − h*, using
        ``result.scenario``).

    Raises
    ------
    AssertionError
        If no row is logged at or after ``t``, or the disagreement there exceeds ``tol``.
    """
    from ..output.metrics import disagreement

    spread = disagreement(result.states, result.scenario)
    later = spread[spread.index >= t]
    if later.empty:
        last = float(spread.index.max()) if len(spread) else float("nan")
        raise AssertionError(
            f"assert_consensus_by: no logged row at or after t = {t!r} (last logged t = {last!r}, "
            f"status = {result.metrics.get('status')!r})"
        )
    t_row = float(later.index[0])
    value = float(later.iloc[0])
    if not value <= tol:
        raise AssertionError(
            f"assert_consensus_by: disagreement at t = {t_row!r} (first logged row ≥ {t!r}) is "
            f"{value:.6g} > tol = {tol:.6g}"
        )


def _state_column(result: Result) -> str:
    cols = result.states.columns
    if "x" not in cols:
        raise AssertionError(
            "assert_average_preserved: needs an 'x' column (single or double integrators); "
            f"the states table has {list(cols)}"
        )
    return "x"


def assert_average_preserved(result: Result, tol: float) -> None:
    """Assert that the average state stays at its initial value on every logged row.

    Parameters
    ----------
    result : Result
        A finished run of single or double integrators (column ``x``).
    tol : float
        Largest allowed |mean_i x_i(t) − mean_i x_i(t0)|.

    Raises
    ------
    AssertionError
        Naming the logged row with the largest drift, if it exceeds ``tol``.
    """
    col = _state_column(result)
    means = result.states.groupby("t", sort=True)[col].mean()
    if means.empty:
        raise AssertionError("assert_average_preserved: the states table is empty")
    drift = (means - means.iloc[0]).abs()
    worst = drift.idxmax() if drift.notna().all() else drift[drift.isna()].index[0]
    value = float(drift.loc[worst])
    if not value <= tol:
        raise AssertionError(
            f"assert_average_preserved: the mean of {col!r} drifts by {value:.6g} > tol = "
            f"{tol:.6g} at t = {float(worst)!r} (mean {float(means.loc[worst])!r}, initial "
            f"{float(means.iloc[0])!r})"
        )


def assert_matches_reference(result: Result, scenario: Scenario, tol: float) -> None:
    """Assert that the DES states follow the centralised sampled-data reference.

    Compares ``result.states`` with :func:`fwat_des.reference.sampled` of ``scenario`` on
    every logged row, for every state column both tables have (``x``; ``x, v``; the hands
    ``hx, hy`` of unicycles), relative to the state scale: the error in a column is
    |x_DES − x_ref| / max(max|x_ref|, 1e-300) over that column.

    Parameters
    ----------
    result : Result
        A finished run.
    scenario : Scenario
        The scenario to compute the reference of (usually ``result.scenario``).
    tol : float
        Largest allowed relative error.

    Raises
    ------
    AssertionError
        If the log grids differ, or naming the worst row (t), agent and column and both values.
    """
    from .. import reference

    ref = reference.sampled(scenario)
    des = result.states
    cols = [
        c
        for c in ref.columns
        if c in des.columns and c not in ("t", "agent") and c not in _INPUT_COLUMNS
    ]
    if not cols:
        raise AssertionError(
            f"assert_matches_reference: no state column in common (DES {list(des.columns)}, "
            f"reference {list(ref.columns)})"
        )
    merged = des[["t", "agent", *cols]].merge(
        ref[["t", "agent", *cols]], on=["t", "agent"], how="outer", suffixes=("", "_ref")
    )
    missing = merged[merged[cols + [c + "_ref" for c in cols]].isna().any(axis=1)]
    if len(missing):
        row = missing.iloc[0]
        raise AssertionError(
            f"assert_matches_reference: {len(missing)} rows not on both log grids (or NaN), "
            f"first at t = {float(row['t'])!r}, agent {int(row['agent'])} "
            f"(DES {len(des)} rows, reference {len(ref)} rows)"
        )
    worst_err, worst_where = -1.0, None
    for c in cols:
        r = merged[c + "_ref"].to_numpy(dtype=float)
        d = merged[c].to_numpy(dtype=float)
        scale = max(float(np.max(np.abs(r))), 1e-300)
        err = np.abs(d - r) / scale
        k = int(np.argmax(err))
        if err[k] > worst_err:
            worst_err, worst_where = float(err[k]), (c, k, scale)
    assert worst_where is not None
    c, k, scale = worst_where
    if not worst_err <= tol:
        row = merged.iloc[k]
        raise AssertionError(
            f"assert_matches_reference: relative error {worst_err:.6g} > tol = {tol:.6g} at "
            f"t = {float(row['t'])!r}, agent {int(row['agent'])}, column {c!r}: DES "
            f"{float(row[c])!r}, reference {float(row[c + '_ref'])!r} (scale {scale:.6g})"
        )


def assert_messages_conserved(result: Result) -> None:
    """Assert that every message sent is accounted for, in the table and in the metrics.

    Checks sent = delivered + lost + stale + link_down + in_flight in the messages table
    (every row has one of those statuses), that no message arrives before it was sent, and
    that the metrics
    ``messages_sent``, ``messages_delivered``, ``messages_lost``, ``messages_stale``,
    ``messages_link_down`` (and ``messages_in_flight`` when present) equal the table's counts.

    Parameters
    ----------
    result : Result
        A finished run with ``log.messages = true``.

    Raises
    ------
    AssertionError
        Listing every count that disagrees.
    """
    msgs: pd.DataFrame = result.messages
    m = result.metrics
    problems: list[str] = []
    status = msgs["status"].astype(str)
    unknown = sorted(set(status) - set(STATUSES))
    if unknown:
        problems.append(f"unknown statuses {unknown}")
    counts = {s: int((status == s).sum()) for s in STATUSES}
    sent = len(msgs)
    total = sum(counts.values())
    if total != sent:
        problems.append(
            f"table: sent {sent} != delivered + lost + stale + link_down + in_flight = {total}"
        )
    if "messages_sent" in m and int(m["messages_sent"]) != sent:
        problems.append(f"metrics messages_sent = {m['messages_sent']} but the table has {sent}")
    for s in STATUSES:
        key = f"messages_{s}"
        if key in m and int(m[key]) != counts[s]:
            problems.append(f"metrics {key} = {m[key]} but the table has {counts[s]}")
    if "messages_sent" in m:
        parts = [f"messages_{s}" for s in STATUSES if f"messages_{s}" in m]
        msum = sum(int(m[p]) for p in parts)
        if len(parts) == len(STATUSES) and msum != int(m["messages_sent"]):
            problems.append(f"metrics: messages_sent = {m['messages_sent']} != sum {msum}")
    early = msgs["arrives_at"].to_numpy(dtype=float) < msgs["sent_at"].to_numpy(dtype=float)
    if early.any():
        problems.append(f"{int(early.sum())} messages arrive before they were sent")
    if problems:
        raise AssertionError("assert_messages_conserved: " + "; ".join(problems))
