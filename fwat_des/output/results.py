"""``Result``: what one run leaves behind, as plain data (its metrics: :mod:`.metrics`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import pandas as pd

from ..scenario.schema import Scenario

if TYPE_CHECKING:
    from matplotlib.figure import Figure


EVENT_COLUMNS = ["t", "kind", "detail"]


@dataclass
class Result:
    """What one run leaves behind.

    Attributes
    ----------
    states : DataFrame
        Long format, one row per (log time, agent): ``t, agent``, the state columns
        (``x`` for single integrators) and the input columns (``u``).
    messages : DataFrame
        ``src, dst, seq, sent_at, arrives_at, status`` (empty if ``log.messages = false``).
    events : DataFrame
        ``t, kind, detail``: ``switch``, ``empty_start``, ``empty_end``, ``diverged``.
    metrics : dict
        Scalars, JSON-serialisable (:data:`fwat_des.output.metrics.METRICS`).
    scenario : Scenario
        The scenario that was run.
    """

    states: pd.DataFrame
    messages: pd.DataFrame
    events: pd.DataFrame
    metrics: dict[str, Any]
    scenario: Scenario
    extra: dict[str, Any] = field(default_factory=dict)

    def plot(self, kind: str = "states", **kwargs: Any) -> Figure:
        """Draw a figure of this run (see :mod:`fwat_des.output.plotting`)."""
        from . import plotting

        return plotting.plot_result(self, kind, **kwargs)
