"""Extra per-run columns a study can ask for (``sweep.measures = [...]``), computed in the
worker from the run's :class:`~fwat_des.output.results.Result`.

A measure is a name, the columns it fills (the same for every run, so that failed runs have
them too, as nulls) and a function ``fn(result) -> {column: value}`` (numbers, or None; a
column named in ``booleans`` holds True/False). Add one with :func:`register_measure`
(``fwat_des.register_measure``), as the shipped ones are; the sweep's workers see it.

* ``check`` — what ``fwat-des check`` predicts for the run's scenario: ``c`` = η·λmax² (η·λmax
  for ``pal``/``pt-linear``), the unstable window before tf, the round-off amplification over
  it, and the disagreement growth of the first sample;
* ``end_window`` — what happened in that window: the disagreement at its start and its growth
  to tf, also relative to round-off (ε·max|x| at the window start);
* ``first_sample`` — the measured disagreement growth of the first logged step (with
  ``log.every = 1``: of the first sample).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from ..model.plugins import PluginError, Registry

if TYPE_CHECKING:
    from ..output.results import Result

EPS = 2.220446049250313e-16


def _check(res: Result) -> dict[str, Any]:
    from ..scenario.diagnostics import diagnostics

    d = diagnostics(res.scenario)
    first = d.get("first_sample") or {}
    d0 = first.get("disagreement_t0")
    d1 = first.get("disagreement_after_first_sample")
    return {
        "lambda_max": d.get("lambda_max"),
        "pred_c": d.get("c"),
        "pred_unstable_window_s": d.get("unstable_window_s"),
        "pred_amplification": d.get("roundoff_amplification"),
        "pred_first_sample_growth": (d1 / d0) if d0 and d1 is not None else None,
        "pred_overshoots": first.get("overshoots"),
    }


def _spread_at(res: Result, t: float) -> tuple[float | None, float | None]:
    """(disagreement, max |x|) on the last logged row at or before ``t``."""
    st = res.states
    if st.empty:
        return None, None
    times = st["t"].to_numpy()
    before = times[times <= t + 1e-12]
    if len(before) == 0:
        return None, None
    rows = st[st["t"] == before.max()]
    x = rows["x"].to_numpy(dtype=float)
    return float(x.max() - x.min()), float(abs(x).max())


def _end_window(res: Result) -> dict[str, Any]:
    from ..scenario.diagnostics import diagnostics

    out: dict[str, Any] = {"disagreement_window_start": None, "end_growth": None}
    out["roundoff_growth"] = None
    c = diagnostics(res.scenario).get("c")
    sc = res.scenario
    if c is None or "x" not in res.states.columns:
        return out
    t_w = sc.time.tf - c * sc.sampling.period / 2
    d_w, x_w = _spread_at(res, t_w)
    out["disagreement_window_start"] = d_w
    d_tf = res.metrics.get("disagreement_at_tf")
    if d_w is None or d_tf is None:
        return out
    out["end_growth"] = d_tf / d_w if d_w > 0 else None
    floor = EPS * max(x_w or 0.0, 1e-300)
    out["roundoff_growth"] = d_tf / floor
    return out


def _first_sample(res: Result) -> dict[str, Any]:
    st = res.states
    out: dict[str, Any] = {"first_sample_growth": None}
    if "x" not in st.columns or st.empty:
        return out
    times = sorted(set(st["t"].tolist()))
    if len(times) < 2:
        return out
    d = [
        float(st.loc[st["t"] == t, "x"].max() - st.loc[st["t"] == t, "x"].min()) for t in times[:2]
    ]
    if d[0] > 0 and math.isfinite(d[1]):
        out["first_sample_growth"] = d[1] / d[0]
    return out


@dataclass(frozen=True)
class Measure:
    """A sweep measure: ``fn(result) -> {column: value}`` filling ``columns``."""

    name: str
    columns: tuple[str, ...]
    fn: Callable[[Result], Mapping[str, Any]]
    booleans: tuple[str, ...] = ()
    #: what it measures, in a sentence (docs/study.md lists the shipped ones)
    description: str = ""

    @property
    def plugin_module(self) -> str | None:
        """The module that defines the function (where a worker finds it)."""
        return getattr(self.fn, "__module__", None)


def _check_measure(name: str, m: Any) -> None:
    from ..output.metrics import METRICS
    from .plan import RUN_COLUMNS

    if not isinstance(m, Measure) or not callable(m.fn):
        raise PluginError(f"measure {name!r}: expected a function of the run's Result")
    taken = set(METRICS) | set(RUN_COLUMNS) | {"repeat", "seed", "status"}
    bad = [c for c in m.columns if not isinstance(c, str) or not c or c in taken]
    if not m.columns or bad or len(set(m.columns)) != len(m.columns):
        raise PluginError(
            f"measure {name!r}: columns must be distinct new names (not a metric or a run "
            f"column), got {list(m.columns)}"
        )
    if not set(m.booleans) <= set(m.columns):
        raise PluginError(f"measure {name!r}: booleans must be among its columns")


#: name → :class:`Measure`
MEASURES: Registry[Measure] = Registry("measure", _check_measure)


def register_measure(
    name: str,
    fn: Callable[[Result], Mapping[str, Any]] | None = None,
    *,
    columns: Sequence[str],
    booleans: Sequence[str] = (),
    description: str = "",
    replace: bool = False,
) -> Any:
    """Register a sweep measure (also a decorator: ``@register_measure("name", columns=...)``).

    Parameters
    ----------
    name : str
        What ``sweep.measures = [...]`` (or ``fd.sweep(measures=[...])``) names.
    fn : callable
        ``fn(result) -> {column: value}``, run in the worker on each finished run's
        :class:`~fwat_des.output.results.Result`; a missing column is null.
    columns : sequence of str
        The columns it fills in the runs table (float64; those in ``booleans``: bool).
    description : str
        What it measures, in a sentence.
    """

    def add(f: Callable[[Result], Mapping[str, Any]]) -> Callable[[Result], Mapping[str, Any]]:
        measure = Measure(name, tuple(columns), f, tuple(booleans), description)
        MEASURES.register(name, measure, replace=replace)
        return f

    return add if fn is None else add(fn)


for _measure in (
    Measure(
        "check",
        (
            "lambda_max",
            "pred_c",
            "pred_unstable_window_s",
            "pred_amplification",
            "pred_first_sample_growth",
            "pred_overshoots",
        ),
        _check,
        ("pred_overshoots",),
        "What fwat-des check predicts for the run's scenario: λmax, c = η·λmax² (η·λmax for "
        "pal and pt-linear), the unstable window before tf, the round-off amplification over "
        "it, the disagreement growth of the first sample and whether it overshoots.",
    ),
    Measure(
        "end_window",
        ("disagreement_window_start", "end_growth", "roundoff_growth"),
        _end_window,
        (),
        "What happened in the unstable window before tf (as check predicts it): the "
        "disagreement at its start and its growth to tf, also relative to round-off "
        "(ε·max|x| at the window start).",
    ),
    Measure(
        "first_sample",
        ("first_sample_growth",),
        _first_sample,
        (),
        "The measured disagreement growth over the first logged step (with log.every = 1: "
        "over the first sample).",
    ),
):
    MEASURES.ship(_measure.name, _measure)


def measure_columns(names: tuple[str, ...] | list[str]) -> list[str]:
    return [c for name in names for c in MEASURES[name].columns]


def boolean_columns(names: tuple[str, ...] | list[str]) -> set[str]:
    return {c for name in names for c in MEASURES[name].booleans}


def apply_measures(res: Result, names: tuple[str, ...] | list[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name in names:
        m = MEASURES[name]
        values = m.fn(res)
        out.update({c: values.get(c) for c in m.columns})
    return out
