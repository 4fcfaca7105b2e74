"""``Result``: what one run leaves behind, as plain data (its metrics: :mod:`.metrics`)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pandas as pd

from ..scenario.schema import Scenario

if TYPE_CHECKING:
    from matplotlib.axes import Axes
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

    def plot(
        self,
        kind: str = "states",
        *,
        ax: Axes | None = None,
        label: str | None = None,
        color: Any = None,
        reference: pd.DataFrame | bool | None = True,
        **kwargs: Any,
    ) -> Figure:
        """Draw a figure of this run, as ``fwat-des run`` draws it.

        Parameters
        ----------
        kind : str
            ``"states"`` or ``"disagreement"`` (single integrators); double integrators add
            ``"velocity"`` and ``"tracking"``; formations ``"trajectories"``,
            ``"displacement_error"`` and ``"tracking"``.
        ax : matplotlib Axes, optional
            Draw into it (a subplot of your own); default a new figure.
        label, color : optional
            Name and colour this run (``states``, ``disagreement``): runs overlaid on one
            ``ax`` get one legend entry each and, without ``color``, the next colours.
        reference : bool or DataFrame
            The continuous-time solution drawn over the run: True (default) computes it
            where ``fwat-des run`` does (:func:`fwat_des.output.rundir.continuous_overlay`,
            remembered for the next plot); False or None draws none; a table draws that.
        **kwargs
            ``title``, ``tf`` and the figure function's own options.

        Returns
        -------
        matplotlib.figure.Figure
            The figure drawn into (``ax``'s, if given).
        """
        from . import plotting

        if reference is True:
            if "reference" not in self.extra:
                from .rundir import continuous_overlay

                self.extra["reference"] = continuous_overlay(self)
            reference = self.extra["reference"]
        if reference is not None and reference is not False:
            kwargs["reference"] = reference
        for key, value in (("ax", ax), ("label", label), ("color", color)):
            if value is not None:
                kwargs[key] = value
        kwargs.setdefault("scenario", self.scenario)
        return plotting.plot_result(self, kind, **kwargs)

    def wide(self, column: str = "x") -> pd.DataFrame:
        """``column`` of the states table as a (log time × agent) table."""
        if column not in self.states.columns:
            raise KeyError(f"no column {column!r} in the states table ({list(self.states)})")
        return self.states.pivot(index="t", columns="agent", values=column).sort_index()

    def save(
        self,
        directory: str | Path,
        *,
        figures: bool = True,
        overwrite: bool = False,
        format: str | Sequence[str] = "png",
    ):
        """Write the run directory ``fwat-des run`` writes: the tables, ``metrics.json``, the
        resolved ``scenario.toml`` and (``figures``) the figures; :func:`load_run` reads it
        back. All at once: the directory appears only when complete.

        An existing non-empty ``directory`` is replaced only with ``overwrite``, and only if
        it holds nothing but an earlier run's output (never files of your own). ``format``:
        the figures' file format, ``"png"``, ``"pdf"`` or ``"svg"``, or several
        (``"png,pdf"`` or ``["png", "pdf"]``), as ``fwat-des run --format``.

        Returns
        -------
        list of str
            The names of the files written.
        """
        from .manifest import parse_formats
        from .rundir import save_result

        formats = parse_formats(format)  # a bad one: ValueError before anything is written
        return save_result(
            self, Path(directory), figures=figures, overwrite=overwrite, formats=formats
        )

    # -- notebooks -----------------------------------------------------------------------------

    def summary(self) -> dict[str, Any]:
        """The headline of this run: what ``repr`` and ``_repr_html_`` show."""
        sc, m = self.scenario, self.metrics
        head = {
            "status": m.get("status"),
            "agents": f"{sc.agents.n} {sc.agents.dynamics}",
            "law": sc.protocol.law,
            "horizon": f"t0 = {sc.time.t0:g}, tf = {sc.time.tf:g}, end = {sc.time.end_time:g} s",
        }
        if m.get("diverged_at") is not None:
            head["diverged_at"] = m["diverged_at"]
        for key in ("disagreement_at_tf", "settling_time", "average_drift", "max_abs_input"):
            if m.get(key) is not None:
                head[key] = m[key]
        head["tables"] = (
            f"states {len(self.states)} rows, messages {len(self.messages)}, "
            f"events {len(self.events)}"
        )
        return head

    def __repr__(self) -> str:
        parts = [f"{k}={_short(v)}" for k, v in self.summary().items()]
        name = f"{self.scenario.name!r}, " if self.scenario.name else ""
        return f"Result({name}{', '.join(parts)})"

    def _repr_html_(self) -> str:
        from html import escape

        rows = "".join(
            f"<tr><th style='text-align:left'>{escape(k)}</th><td>{escape(_short(v))}</td></tr>"
            for k, v in self.summary().items()
        )
        title = escape(self.scenario.name or "run")
        return f"<b>fwat_des Result</b> — {title}<table>{rows}</table>"


def _short(value: Any) -> str:
    return f"{value:.4g}" if isinstance(value, float) else str(value)


def load_run(directory: str | Path) -> Result:
    """The :class:`Result` of a run directory written by ``fwat-des run`` or
    :meth:`Result.save`: its tables, metrics and resolved scenario.

    Raises
    ------
    FileNotFoundError
        Naming the file missing from ``directory``.
    ScenarioError
        If its ``scenario.toml`` does not load (a plug-in's law not registered, say).
    """
    import json

    from ..scenario.load import load_scenario
    from .manifest import TABLES

    directory = Path(directory)
    needed = [f"{t}.parquet" for t in TABLES] + ["metrics.json", "scenario.toml"]
    missing = [name for name in needed if not (directory / name).is_file()]
    if missing:
        raise FileNotFoundError(f"{directory}: not a run directory (no {', '.join(missing)})")
    tables = {t: pd.read_parquet(directory / f"{t}.parquet") for t in TABLES}
    metrics = json.loads((directory / "metrics.json").read_text(encoding="utf-8"))
    scenario = load_scenario(directory / "scenario.toml", warn=False)
    return Result(
        tables["states"],
        tables["messages"],
        tables["events"],
        metrics,
        scenario,
        extra={"directory": str(directory)},
    )
