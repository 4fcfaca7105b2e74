"""Centralised reference solutions in matrix form: the oracles the engine is held to.

:func:`sampled` — the lock-step sampled-data system ``x_{k+1} = x_k + h·u(t_k, x_k)`` (and its
exact zero-order-hold analogue for double integrators) on the integer clock, synchronous,
zero delay, lossless, exact sensing, on the engine's log grid; :func:`continuous` — the
continuous-time solution. Both work on the whole state with the graph Laplacian, never with
per-agent sums, and share no law code with the engine, so that their agreement with it means
something.

Single integrators: ``single_law`` (the laws in matrix form), ``single_sampled``,
``single_continuous``; ``fwat-double`` (double integrators and unicycle hands):
``second_law``, ``second_sampled``, ``second_continuous``; shared: ``operators`` (B, L per
graph), ``solver`` (DOP853 within a budget).

Imports: :mod:`fwat_des.model` and :mod:`fwat_des.scenario`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from . import second_continuous, second_sampled, single_continuous, single_sampled
from .operators import SPARSE_ABOVE
from .second_law import LAW as SECOND_LAW
from .single_law import SINGLE_LAWS, TF_LAWS

if TYPE_CHECKING:
    import pandas as pd
    from numpy.typing import ArrayLike

    from ..scenario.schema import Scenario

#: Every law with a reference solution here.
LAWS = (*SINGLE_LAWS, SECOND_LAW)

__all__ = ["LAWS", "SINGLE_LAWS", "SPARSE_ABOVE", "TF_LAWS", "continuous", "sampled"]


def sampled(scenario: Scenario) -> pd.DataFrame:
    """The centralised lock-step sampled-data solution, on the engine's log grid.

    Parameters
    ----------
    scenario : Scenario
        ``[network]``, ``[sensing]``, sampling offsets and jitter are ignored: every agent
        samples at ``t_k = t0 + k·h``, exactly and at once. One that did not come from
        :func:`fwat_des.load_scenario` is validated first.

    Returns
    -------
    DataFrame
        Like ``Result.states``: ``t``, ``agent``, the state and input columns, one block per
        log time. ``attrs["status"]`` is ``"ok"`` or ``"diverged"``, ``attrs["diverged_at"]``
        the sample time (s) or None.

    Raises
    ------
    ScenarioError
        For a scenario :func:`fwat_des.load_scenario` would refuse.
    ValueError
        For a law without a matrix form here.

    Notes
    -----
    Single integrators: :func:`fwat_des.reference.single_sampled.sampled`; ``fwat-double``:
    :func:`fwat_des.reference.second_sampled.sampled` (the exact zero-order hold).
    """
    from ..scenario.load import validated

    sc = validated(scenario)
    if sc.agents.dynamics == "single":
        return single_sampled.sampled(sc)
    return second_sampled.sampled(sc)


def continuous(
    scenario: Scenario, times: ArrayLike, *, max_evaluations: int | None = None
) -> pd.DataFrame:
    """The continuous-time solution at the given times.

    Parameters
    ----------
    scenario : Scenario
        The sampling period, network and sensing are ignored. One that did not come from
        :func:`fwat_des.load_scenario` is validated first.
    times : array_like of float
        Times in seconds, in any order, inside ``[t0, end]``. Duplicates are merged.
    max_evaluations : int, optional
        Give up (RuntimeError) after this many right-hand-side evaluations; default no limit.

    Returns
    -------
    DataFrame
        Long format like ``Result.states``, rows ordered by ``t`` then ``agent``;
        ``attrs["solver_steps"]``, the integrator's accepted steps over the whole solution.

    Raises
    ------
    ScenarioError
        For a scenario :func:`fwat_des.load_scenario` would refuse.
    ValueError
        For a law without a matrix form here, or a time outside ``[t0, end]``.
    RuntimeError
        If the integrator fails or needs more than ``max_evaluations``.

    Notes
    -----
    Single integrators: :func:`fwat_des.reference.single_continuous.continuous` (laws with
    tf in the time scale τ where they are autonomous); ``fwat-double``:
    :func:`fwat_des.reference.second_continuous.continuous` (the stiff start by the closed
    form of the tracking error).
    """
    from ..scenario.load import validated

    sc = validated(scenario)
    if sc.agents.dynamics == "single":
        return single_continuous.continuous(sc, times, max_evaluations=max_evaluations)
    return second_continuous.continuous(sc, times, max_evaluations=max_evaluations)
