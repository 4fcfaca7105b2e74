"""The ``fwat-double`` lock-step: the sampled law with the exact zero-order hold of the double
integrator, on the integer clock, on the engine's log grid (see :mod:`.second_law`).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from ..model.clock import NS_PER_S, log_times_ns, to_ns, to_s
from ..scenario.derived import topology_of
from ..scenario.schema import Scenario
from .operators import OperatorCache
from .second_law import second_frame, second_initial, second_law, second_params


def sampled(scenario: Scenario) -> pd.DataFrame:
    """The centralised lock-step sampled-data solution of fwat-double, on the engine's log grid.

    Parameters
    ----------
    scenario : Scenario
        ``law = "fwat-double"``, ``dynamics = "double"`` or ``"unicycle"``. ``[network]``,
        ``[sensing]``, sampling offsets and jitter are ignored: every agent samples at
        ``t_k = t0 + k·h``, exactly and at once, with fresh exact information.

    Returns
    -------
    DataFrame
        Long format, rows ordered by ``t`` then ``agent``, one block per time of
        ``clock.log_times_ns(t0, tf, end, h, log.every)``. Columns: double
        ``t, agent, x, v, u``; unicycle ``t, agent, hx, hy, hvx, hvy, ux, uy`` (hand positions,
        hand velocities, hand accelerations). Positions are the positions themselves (offsets
        not subtracted); ``u`` is the input held since the latest sample ``t_k ≤ t``.
        ``attrs["status"]`` is ``"ok"`` or ``"diverged"``, ``attrs["diverged_at"]`` the time
        (s) or None.

    Notes
    -----
    Integer nanoseconds throughout: ``t_k = t0_ns + k·h_ns ≤ end_ns``; the graph at t_k is
    ``Topology.edges_at(t_k)``; ``u_k = 0`` if ``t_k ≥ tf_ns`` (or, with ``freeze_before = ε``,
    ``t_k ≥ tf_ns − to_ns(ε)``); the tracking term is on iff ``t_k < t1_ns``. Horizons in
    seconds ``H = (tf_ns − t_k)/1e9``, ``H1 = (t1_ns − t_k)/1e9``; with ``gain_cap`` they
    become ``max(H, η/gain_cap)`` and ``max(H1, η2/gain_cap)``; then ``g = η/H`` and the law
    of the module docstring; ``input_limit`` clips u element-wise afterwards. Update with
    ``τ = h_ns/1e9``: ``x ← x + v*τ + u*(τ*τ/2)``, ``v ← v + u*τ`` (x the position); a log
    time T with latest sample t_k gets the same closed form with ``τ = (T − t_k)/1e9``.

    Divergence: if at a sample some position or velocity is non-finite, or some
    ``|position| > log.blowup``, or the input is non-finite, the run stops there: the frame
    keeps the log times before it, ``diverged_at`` = that sample time. A log row that is not
    finite (a held input overflowing between samples) also ends the frame, at that row's time.
    No numpy warnings are raised.
    """
    sc = scenario
    p = second_params(sc)
    dyn = sc.agents.dynamics
    topo = topology_of(sc)
    n = sc.agents.n
    ops = OperatorCache(topo, n)
    P, V, off = second_initial(sc)
    d = P.shape[1]
    t0_ns, h_ns = to_ns(sc.time.t0), to_ns(sc.sampling.period)
    tf_ns, end_ns, t1_ns = to_ns(sc.time.tf), to_ns(sc.time.end_time), to_ns(p.t1)
    stop_ns = tf_ns
    if p.freeze_before is not None:
        stop_ns = min(stop_ns, tf_ns - to_ns(p.freeze_before))
    cap = p.gain_cap
    log_ns = np.array(
        log_times_ns(sc.time.t0, sc.time.tf, sc.time.end_time, sc.sampling.period, sc.log.every),
        dtype=np.int64,
    )
    sample_of_log = (log_ns - t0_ns) // h_ns
    last_sample = (end_ns - t0_ns) // h_ns
    blowup = sc.log.blowup
    tau = h_ns / NS_PER_S
    half_tau2 = tau * tau / 2

    XP = np.empty((len(log_ns), n, d))
    XV = np.empty((len(log_ns), n, d))
    XU = np.empty((len(log_ns), n, d))
    zeros = np.zeros((n, d))
    row, diverged_at = 0, None
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        for k in range(last_sample + 1):
            t_k = t0_ns + k * h_ns
            if (
                not (np.all(np.isfinite(P)) and np.all(np.isfinite(V)))
                or np.max(np.abs(P)) > blowup
            ):
                diverged_at = to_s(t_k)
                break
            if t_k >= stop_ns:
                u = zeros
            else:
                H = (tf_ns - t_k) / NS_PER_S
                H1 = (t1_ns - t_k) / NS_PER_S if t_k < t1_ns else None
                if cap is not None:
                    H = max(H, p.eta / cap)
                    if H1 is not None:
                        H1 = max(H1, p.eta2 / cap)
                u = second_law(p, P - off, V, H, H1, ops.of_segment(topo.segment_index(t_k)))
                u = p.clip(u)
                if not np.all(np.isfinite(u)):
                    diverged_at = to_s(t_k)
                    break
            while row < len(log_ns) and sample_of_log[row] == k:
                s = (int(log_ns[row]) - t_k) / NS_PER_S
                XP[row] = P + V * s + u * (s * s / 2)
                XV[row] = V + u * s
                XU[row] = u
                row += 1
            if k < last_sample:
                P = P + V * tau + u * half_tau2
                V = V + u * tau
        bad = ~(
            np.all(np.isfinite(XP[:row]), axis=(1, 2)) & np.all(np.isfinite(XV[:row]), axis=(1, 2))
        )
        if bad.any():
            row = int(np.argmax(bad))
            diverged_at = to_s(int(log_ns[row]))
    df = second_frame(dyn, log_ns[:row] / NS_PER_S, XP[:row], XV[:row], XU[:row])
    df.attrs["status"] = "ok" if diverged_at is None else "diverged"
    df.attrs["diverged_at"] = diverged_at
    return df
