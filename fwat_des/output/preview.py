"""The nominal preview of ``fwat-des check``: the scenario run by the lock-step sampled
reference on the ideal network (:func:`nominal_preview`), and everything ``check`` prints
as one dict (:func:`check_diagnostics`).

The preview lives here, not beside :func:`fwat_des.scenario.diagnostics.diagnostics`, since it
runs :func:`fwat_des.reference.sampled`, a part above the scenario's.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

import numpy as np

from ..scenario.predictions import NOMINAL_AUTO_S, RESIDUAL_TOL
from .metrics import _consensus, compute_metrics

if TYPE_CHECKING:
    from ..scenario.schema import Scenario

#: the input columns of the reference's frames (single, double: u; unicycle hands: ux, uy)
_INPUTS = ("u", "ux", "uy")


def nominal_preview(sc: Scenario) -> dict[str, Any]:
    """The nominal run: ``reference.sampled`` on the ideal network version of ``sc``.

    Synchronous sampling at t0 + k·h, zero delay, no loss, exact sensing (the sampled
    reference ignores ``[network]``, ``[sensing]``, offsets and jitter); the law, its guards,
    the schedule and the initial states are the scenario's.

    Returns
    -------
    dict
        ``ran`` (False with a ``reason`` for a law the sampled reference cannot run);
        ``status``, ``diverged_at`` (s or None), ``disagreement_t0``,
        ``disagreement_at_tf``, ``ratio`` (their quotient), ``average_drift`` (as the run's
        metrics: None once diverged), ``max_abs_input`` over the logged rows, ``every``
        (``log.every``: with every > 1 the largest |u| is over one sample in ``every``) and
        ``wall_s``.
    """
    from ..reference import sampled

    wall = time.perf_counter()
    try:
        states = sampled(sc)
    except ValueError as exc:
        return {"ran": False, "reason": str(exc)}
    status, diverged_at = states.attrs["status"], states.attrs["diverged_at"]
    values = _consensus(states, sc)
    first = states["t"].to_numpy() == sc.time.t0
    initial = values[first]
    metrics = compute_metrics(
        states, sc, initial.mean(axis=0), status=status, diverged_at=diverged_at
    )
    d0 = float((initial.max(axis=0) - initial.min(axis=0)).max()) if len(initial) else 0.0
    d_tf = metrics["disagreement_at_tf"]
    inputs = [c for c in _INPUTS if c in states.columns]
    u = states[inputs].to_numpy(dtype=float)
    return {
        "ran": True,
        "status": status,
        "diverged_at": diverged_at,
        "disagreement_t0": d0,
        "disagreement_at_tf": d_tf,
        "ratio": d_tf / d0 if d_tf is not None and d0 > 0 else None,
        "average_drift": metrics["average_drift"],
        "max_abs_input": float(np.abs(u).max()) if u.size else 0.0,
        "every": sc.log.every,
        "wall_s": time.perf_counter() - wall,
    }


def check_diagnostics(
    sc: Scenario, *, residual_tol: float = RESIDUAL_TOL, nominal: bool | None = None
) -> dict[str, Any]:
    """Everything ``fwat-des check`` prints: :func:`fwat_des.scenario.diagnostics.
    diagnostics` and ``nominal``, the :func:`nominal_preview`.

    ``nominal``: True runs the preview, False leaves it out, None (plain ``check``) runs it
    when its estimated cost (``nominal_cost_s``) is below ``NOMINAL_AUTO_S`` seconds; a
    preview not run is ``{"ran": False, "reason": ...}``.
    """
    from ..scenario.diagnostics import diagnostics

    out = diagnostics(sc, residual_tol=residual_tol)
    cost = out["nominal_cost_s"]
    if nominal or (nominal is None and cost <= NOMINAL_AUTO_S):
        out["nominal"] = nominal_preview(sc)
    elif nominal is None:
        out["nominal"] = {
            "ran": False,
            "reason": f"estimated {cost:.2g} s, over {NOMINAL_AUTO_S:g} s: --nominal runs it",
        }
    else:
        out["nominal"] = {"ran": False, "reason": "not asked for"}
    return out
