"""The single-integrator lock-step: ``x_{k+1} = x_k + h·u(t_k, x_k)`` on the integer clock
(synchronous, zero delay, lossless, exact sensing), on the engine's log grid.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from ..model.clock import NS_PER_S, log_times_ns, to_ns, to_s
from ..scenario.derived import initial_states_of, topology_of
from ..scenario.schema import Scenario
from .operators import OperatorCache
from .single_law import matrix_law, single_frame


def sampled(scenario: Scenario) -> pd.DataFrame:
    """The centralised lock-step sampled-data solution, on the engine's log grid.

    Parameters
    ----------
    scenario : Scenario
        A single-integrator scenario. ``[network]``, ``[sensing]``, sampling offsets and
        jitter are ignored: every agent samples at ``t_k = t0 + k·h``, exactly and at once.
        One that did not come from :func:`fwat_des.load_scenario` is validated first
        (:class:`~fwat_des.ScenarioError` with every problem).

    Returns
    -------
    DataFrame
        Long format, columns ``t`` (s), ``agent``, ``x``, ``u``, rows ordered by ``t`` then
        ``agent``, one block per time of ``clock.log_times_ns(t0, tf, end, h, log.every)``.
        ``x`` is the state at ``t`` (the ZOH closed form from the latest sample ``t_k ≤ t``)
        and ``u`` the input held since ``t_k``. ``attrs["status"]`` is ``"ok"`` or
        ``"diverged"``; ``attrs["diverged_at"]`` the sample time (s) or None.

    Notes
    -----
    All instants are integer nanoseconds: samples ``t_k = t0 + k·h ≤ end`` (a sample at
    exactly end included); the graph at ``t_k`` is ``Topology.edges_at(t_k)``; for laws with
    tf, ``u_k = 0`` when ``t_k ≥ tf`` (integer comparison) and otherwise
    ``g = c/((tf − t_k)/1e9)``. The update is the exact zero-order hold
    ``x_{k+1} = x_k + u_k·(h/1e9)``, and a log time ``T`` gets ``x_k + u_k·((T − t_k)/1e9)``.

    If at sample ``t_k`` the state is non-finite or some ``|x_i| > log.blowup``, or the
    (clipped) input is non-finite, the run stops: the frame keeps the log times ``T < t_k``
    and ``diverged_at = t_k``. Overflow inside the law is expected there and not warned of.
    """
    sc = scenario
    law = matrix_law(sc)
    topo = topology_of(sc)
    n = sc.agents.n
    ops_cache = OperatorCache(topo, n)
    t0_ns, h_ns = to_ns(sc.time.t0), to_ns(sc.sampling.period)
    tf_ns, end_ns = to_ns(sc.time.tf), to_ns(sc.time.end_time)
    freeze_ns = None if law.freeze_before is None else tf_ns - to_ns(law.freeze_before)
    log_ns = np.array(
        log_times_ns(sc.time.t0, sc.time.tf, sc.time.end_time, sc.sampling.period, sc.log.every),
        dtype=np.int64,
    )
    sample_of_log = (log_ns - t0_ns) // h_ns  # the latest sample at or before each log time
    last_sample = (end_ns - t0_ns) // h_ns
    blowup = sc.log.blowup
    # (blowup/2)², or −inf where it overflows: x·x ≤ it implies max |x_i| < blowup, whatever
    # the rounding of the dot product
    half2 = (blowup / 2) ** 2 if blowup < 1e150 else -math.inf
    dt = h_ns / NS_PER_S

    X = np.empty((len(log_ns), n))
    U = np.empty((len(log_ns), n))
    zeros = np.zeros(n)
    step = np.empty(n)
    x = np.array(initial_states_of(sc)["x"], dtype=float)
    row, diverged_at = 0, None
    # the samples of the log rows as Python ints (one comparison per sample), and the first
    # sample whose input is 0 (freeze_before, tf)
    log_k, log_t = sample_of_log.tolist() + [-1], log_ns.tolist()
    quiet_ns = min(
        freeze_ns if freeze_ns is not None else math.inf, tf_ns if law.has_tf else math.inf
    )
    clip, cap, has_tf, c = law.input_limit is not None, law.gain_cap, law.has_tf, law.c
    # the drift on the current topology segment's graph, looked up again only past its end
    stops = [seg.stop_ns for seg in topo.segments]
    seg = topo.segment_index(t0_ns)
    drift, seg_stop = law.drift_of(ops_cache.of_segment(seg)), stops[seg]
    # a registered law's own matrix form, with the current segment's Laplacian
    own, L = law.matrix, ops_cache.of_segment(seg).L
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        for k in range(last_sample + 1):
            t_k = t0_ns + k * h_ns
            # max |x_i| ≤ blowup, tested exactly only if the sum of squares (cheaper, and
            # ≥ max²) is above (blowup/2)² (NaN compares False: diverged too)
            if not x.dot(x) <= half2 and not np.abs(x).max() <= blowup:
                diverged_at = to_s(t_k)
                break
            if t_k >= quiet_ns:
                u = zeros
            else:
                if t_k >= seg_stop:
                    seg = topo.segment_index(t_k)
                    seg_stop = stops[seg]
                    drift = law.drift_of(ops_cache.of_segment(seg))
                    L = ops_cache.of_segment(seg).L
                if own is not None:
                    u = np.asarray(own(t_k, x.copy(), L), dtype=float)
                elif has_tf:
                    u = drift(x)
                    g = c / ((tf_ns - t_k) / NS_PER_S)
                    if cap is not None:
                        g = min(g, cap)
                    u *= g
                else:
                    u = drift(x)
                if clip:
                    u = law.clip(u)
                # u·u is non-finite if an element is (and, rarely, if it overflows)
                if not math.isfinite(u.dot(u)) and not np.isfinite(u).all():
                    diverged_at = to_s(t_k)
                    break
            while log_k[row] == k:
                X[row] = x + u * ((log_t[row] - t_k) / NS_PER_S)
                U[row] = u
                row += 1
            if k < last_sample:
                x += np.multiply(u, dt, out=step)  # x + u·dt, in place
        bad = ~np.all(np.isfinite(X[:row]), axis=1)  # a held input overflowing before t_{k+1}
        if bad.any():
            row = int(np.argmax(bad))
            diverged_at = to_s(int(log_ns[row]))
    df = single_frame(log_ns[:row] / NS_PER_S, X[:row], U[:row])
    df.attrs["status"] = "ok" if diverged_at is None else "diverged"
    df.attrs["diverged_at"] = diverged_at
    return df
