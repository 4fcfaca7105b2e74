"""What ``fwat-des check`` predicts about a run's outcome, from the linearised sampled law:
the disagreement left at tf (:func:`residual_prediction`), the delay margin of the
both-delayed linear law (:func:`delay_margin`, :func:`sampled_delay_limit`) and what the
nominal preview would cost (:func:`nominal_cost_s`).

**The residual at tf.** Near consensus (``|s_i| ≪ 1``, so ``e^{s} ≈ 1 + s``) the prescribed-time
laws are linear, ``u = −g(t)·L^p x`` with ``g = c/(tf − t)``::

    fwat       c = η,  p = 2      (u = g·L e^{−Lx} ≈ g·L(1 − Lx) = −g·L²x, since L·1 = 0)
    pal        c = η,  p = 1      (u = −g(1 − e^{−Lx}) ≈ −g·Lx)
    pt-linear  c = κ,  p = 1      (exactly: u = −g·Lx, no linearisation)

The sample at ``t_k = t0 + k·h`` holds ``u_k`` for ``dt_k = min(t_{k+1}, tf) − t_k``, so each
Laplacian mode λ of the graph in force at t_k is multiplied by ``1 − g_k·dt_k·λ^p``: with
``tf − t_k = m·h`` that is ``1 − c·λ^p/m``, and over a horizon of K samples the slowest mode
keeps ``∏_{m=1}^{K} (1 − c/m) ≈ K^{−c}/Γ(1 − c)``. The guards ``gain_cap`` (g = min(g, cap))
and ``freeze_before`` (u = 0 from tf − ε on) are applied; ``input_limit`` (a clip) is not.

Modes are not shared between graphs, so the prediction follows the state itself rather than a
mode: for n ≤ :data:`MODAL_MAX_AGENTS` (and a bounded amount of work) x0 is carried through
every segment of the schedule in that segment's eigenbasis (``x ← V·diag(∏ f)·Vᵀx``; an empty
interval multiplies by 1), and the predicted ratio is ``ptp(x(tf))/ptp(x0)`` — exact for
``pt-linear``, the linearisation for the others. Larger scenarios get the slowest-mode
estimate ``∏_segments ∏_samples |1 − g·dt·λ2(segment)^p|``: the slowest mode's decay where one
graph holds throughout, an estimate only (not a bound) when graphs switch, since the mode of
one graph spreads over several of the next.
"""

from __future__ import annotations

import math
from collections.abc import Set
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..model.clock import NS_PER_S, to_ns
from ..model.laws import LAWS

if TYPE_CHECKING:
    from ..model.graphs import Topology
    from .schema import Scenario

#: the default tolerance on the predicted d(tf)/d(t0) (``check --residual-tol``)
RESIDUAL_TOL = 1e-6
#: the modal prediction eigen-decomposes every graph: up to this many agents ...
MODAL_MAX_AGENTS = 400
#: ... and up to this much work: (mode × sample) factors and basis changes (~0.2 s of numpy)
MODAL_MAX_WORK = 20_000_000
#: the laws predicted: gain parameter and the power p of λ in the linearised factor
PREDICTED_LAWS = {"fwat": ("eta", 2), "pal": ("eta", 1), "pt-linear": ("kappa", 1)}
#: the linear regime of fwat and pal: |s_i| ≤ this at t0 (e^{s} = 1 + s within s/2 ≈ 5 %)
LINEAR_REGIME_S = 0.1
#: samples in one block of the modal product (bounds its memory at n × this)
_BLOCK = 4096


@dataclass(frozen=True)
class _Sampling:
    """The samples before tf that move the state: their segment and ``g_k·dt_k``."""

    segment: np.ndarray  # (K,) segment index of each coupled sample
    step: np.ndarray  # (K,) g_k·dt_k (s·1/s: dimensionless up to λ^p)


def _coupled_samples(sc: Scenario, topo: Topology, gain: float) -> _Sampling:
    t0, h = to_ns(sc.time.t0), to_ns(sc.sampling.period)
    tf = to_ns(sc.time.tf)
    quiet = tf
    guard = sc.protocol.guard
    if guard.freeze_before is not None:
        quiet = min(quiet, tf - to_ns(guard.freeze_before))
    count = max(0, -(-(quiet - t0) // h))  # samples t_k < quiet
    t_k = t0 + h * np.arange(count, dtype=np.int64)
    g = gain / ((tf - t_k) / NS_PER_S)
    if guard.gain_cap is not None:
        g = np.minimum(g, guard.gain_cap)
    dt = (np.minimum(t_k + h, tf) - t_k) / NS_PER_S
    segment = np.searchsorted(np.asarray(topo.starts, dtype=np.int64), t_k, side="right") - 1
    return _Sampling(np.maximum(segment, 0), g * dt)


def _product(steps: np.ndarray, mu: np.ndarray) -> np.ndarray:
    """``∏_k (1 − steps_k·μ)`` for every μ, by blocks of samples, as sign·exp(Σ log|f|)."""
    log_sum = np.zeros(len(mu))
    negative = np.zeros(len(mu), dtype=bool)
    with np.errstate(divide="ignore"):
        for a in range(0, len(steps), _BLOCK):
            f = np.where(mu > 0, 1.0 - np.outer(steps[a : a + _BLOCK], mu), 1.0)
            log_sum += np.log(np.abs(f)).sum(axis=0)
            negative ^= (np.count_nonzero(f < 0, axis=0) % 2).astype(bool)
    with np.errstate(over="ignore"):
        return np.where(negative, -1.0, 1.0) * np.exp(np.minimum(log_sum, 709.0))


def _runs(segment: np.ndarray) -> list[tuple[int, int, int]]:
    """``(segment, first, stop)`` for each run of equal segment indices."""
    if len(segment) == 0:
        return []
    cuts = np.flatnonzero(np.diff(segment)) + 1
    starts = np.r_[0, cuts]
    stops = np.r_[cuts, len(segment)]
    return [(int(segment[a]), int(a), int(b)) for a, b in zip(starts, stops, strict=True)]


def _slow_ratio(topo: Topology, samples: _Sampling, p: int) -> tuple[float, list[dict]]:
    """The slowest-mode estimate and each segment's factor ∏|1 − g·dt·λ2^p|."""
    total, rows = 1.0, []
    for seg, a, b in _runs(samples.segment):
        edges = topo.edges_of_segment(seg)
        lam2 = _lambda2_of(topo, seg) if edges else 0.0
        factor = abs(float(_product(samples.step[a:b], np.array([lam2**p]))[0]))
        total *= factor
        s = topo.segments[seg]
        rows.append(
            {
                "start": s.start_ns / NS_PER_S,
                "graph": None if s.empty else s.graph,
                "samples": b - a,
                "lambda2": lam2,
                "slow_factor": factor,
            }
        )
    return total, rows


def _lambda2_of(topo: Topology, seg: int) -> float:
    name = topo.segments[seg].graph
    assert name is not None
    return topo.lambda2(name).value


def _modal_ratio(topo: Topology, samples: _Sampling, p: int, x0: np.ndarray) -> float:
    """ptp(x(tf))/ptp(x0) of the linear sampled system, carried segment by segment."""
    from ..model.spectra import laplacian

    x = np.array(x0, dtype=float)
    x = x - x.mean()  # the mean is invariant (1ᵀL = 0): leave it out of the round-off
    # one eigh per distinct graph
    bases: dict[Set[tuple[int, int]], tuple[np.ndarray, np.ndarray]] = {}
    for seg, a, b in _runs(samples.segment):
        edges = topo.edges_of_segment(seg)
        if not edges:
            continue
        if edges not in bases:
            lam, V = np.linalg.eigh(laplacian(edges, topo.n))
            bases[edges] = (np.maximum(lam, 0.0) ** p, V)
        mu, V = bases[edges]
        x = V @ (_product(samples.step[a:b], mu) * (V.T @ x))
    return float(np.ptp(x) / np.ptp(x0))


def residual_prediction(
    sc: Scenario, tol: float = RESIDUAL_TOL, topo: Topology | None = None
) -> dict[str, Any]:
    """The predicted d(tf)/d(t0) of the sampled law in its linear regime.

    Parameters
    ----------
    sc : Scenario
    tol : float
        The tolerance on the ratio: above it, ``meets`` is False and ``suggest`` gives the
        gain (η or κ) and the period h that would meet it (see Notes).
    topo : Topology, optional
        The scenario's topology, if already built.

    Returns
    -------
    dict
        ``predicted`` (bool; False with a ``reason``: a law not listed in
        :data:`PREDICTED_LAWS`, other dynamics, no initial disagreement), ``ratio``,
        ``method`` ("modal" or "slowest mode"), ``max_abs_s0`` (max |s_i| at t0) and
        ``linear_regime`` (it is ≤ :data:`LINEAR_REGIME_S`, or the law is linear),
        ``exact`` (pt-linear by the modal method, no input_limit), ``segments`` (per run
        of samples on one segment: start, graph, samples, λ2, the slowest mode's factor),
        ``slow_ratio``, ``roundoff_floor`` (:func:`roundoff_floor`), ``tolerance``,
        ``meets`` (ratio and floor both ≤ tol) and, when the ratio is over it, ``suggest``
        = {``gain_name``, ``gain``, ``h``}.

    Notes
    -----
    The suggestions are the slowest mode's, to leading order: its ratio behaves as
    ``K^{−c·λ2^p}`` (K samples), so the gain is raised by ``ln(2r/tol)/(λ2^p·ln K)`` (aimed
    at tol/2, for a margin), then again by the same rule from the ratio the prediction's own
    method gives at that gain, until it meets ``tol``;
    h is lowered by ``(tol/r)^{1/(c·λ2^p)}`` (``K ∝ 1/h``; not iterated). A larger gain
    also widens the end window (``check``'s round-off line says what it costs).
    """
    from .derived import initial_states_of, topology_of

    pr = sc.protocol
    out: dict[str, Any] = {"predicted": False, "tolerance": tol}
    if pr.law not in PREDICTED_LAWS or not LAWS.shipped(pr.law):
        if not LAWS[pr.law].prescribed_time:
            out["reason"] = f"law {pr.law} has no prescribed time"
        elif pr.law == "fwat-double":
            out["reason"] = "fwat-double (second order) is not predicted"
        else:
            out["reason"] = f"law {pr.law}: no linearised sampled form known here"
        return out
    if sc.agents.dynamics != "single":
        out["reason"] = f"{sc.agents.dynamics} dynamics: only single integrators are predicted"
        return out
    x0 = np.asarray(initial_states_of(sc)["x"], dtype=float)
    if len(x0) < 2 or np.ptp(x0) == 0:
        out["reason"] = "no initial disagreement"
        return out
    name, p = PREDICTED_LAWS[pr.law]
    gain = pr.param(name)
    topo = topology_of(sc) if topo is None else topo
    n = sc.agents.n
    # a huge gain overflows the factors: the ratio is then inf (said so), never a warning
    with np.errstate(all="ignore"):
        samples = _coupled_samples(sc, topo, gain)
        slow, rows = _slow_ratio(topo, samples, p)
        # the work: n factors a sample, two n × n products a run of samples on one segment
        work = n * len(samples.step) + 2 * n * n * len(rows)
        modal = n <= MODAL_MAX_AGENTS and work <= MODAL_MAX_WORK
        ratio = _modal_ratio(topo, samples, p, x0) if modal else slow
        floor = roundoff_floor(topo, samples, p, x0, fwat=pr.law == "fwat")
    ratio = ratio if math.isfinite(ratio) else math.inf
    out["max_abs_s0"] = _max_abs_s(topo, x0, to_ns(sc.time.t0))
    out["linear_regime"] = pr.law == "pt-linear" or out["max_abs_s0"] <= LINEAR_REGIME_S
    out.update(
        predicted=True,
        ratio=ratio,
        method="modal" if modal else "slowest mode",
        exact=modal and pr.law == "pt-linear" and pr.guard.input_limit is None,
        segments=rows,
        slow_ratio=slow,
        roundoff_floor=floor,
        meets=bool(max(ratio, floor) <= tol),
    )
    if not ratio <= tol:
        out["suggest"] = _suggest(sc, topo, p, gain, name, ratio, tol, x0, modal)
    return out


def _max_abs_s(topo: Topology, x0: np.ndarray, t0_ns: int) -> float:
    """max_i |s_i| = max |(L x0)_i| on the graph at t0."""
    from ..model.spectra import sparse_laplacian

    edges = topo.edges_at(t0_ns)
    return float(np.max(np.abs(sparse_laplacian(edges, topo.n) @ x0))) if edges else 0.0


def roundoff_floor(
    topo: Topology, samples: _Sampling, p: int, x0: np.ndarray, *, fwat: bool
) -> float:
    """The order of magnitude of d(tf)/d(t0) that round-off alone leaves: ``ε·A·scale/d0``.

    Every sample rounds the state's disagreement by about ``ε·scale`` (``scale`` = max|x0|,
    plus 1 for ``fwat``, whose e^{s_i} ≈ 1 are rounded to ε), and the fastest mode carries
    what is rounded in the end window to tf amplified by ``A = ∏_k max(1, |1 − g_k·dt_k·
    λmax^p|)`` (:func:`roundoff_amplification` in the unguarded case): that much survives
    even when the linear prediction is far below it. Within a factor ~10, not a bound.
    """
    lmax = topo.lambda_max()
    if len(samples.step) == 0 or lmax <= 0:
        return 0.0
    f = np.abs(1.0 - samples.step * lmax**p)
    log_amp = float(np.log(np.maximum(f, 1.0)).sum())
    scale = float(np.max(np.abs(x0))) + (1.0 if fwat else 0.0)
    eps = float(np.finfo(float).eps)
    return float(eps * math.exp(min(log_amp, 700.0)) * scale / np.ptp(x0))


def roundoff_amplification(c: float) -> float:
    """∏_{1 ≤ m ≤ c/2} |1 − c/m|: the growth of round-off over the last samples before tf.

    Linearised near tf with m samples left, one sample multiplies a mode by 1 − c/m; capped
    at 1e304 to stay finite.
    """
    if not math.isfinite(c):
        return math.exp(700.0)
    # every factor is ≥ 1 (m ≤ c/2): the partial sums only grow, so stop at the cap
    log_sum = 0.0
    for m in range(1, int(c / 2) + 1):
        log_sum += math.log(abs(1.0 - c / m))
        if log_sum >= 700.0:
            return math.exp(700.0)
    return math.exp(log_sum)


def _suggest(
    sc: Scenario, topo: Topology, p: int, gain: float, name: str, r: float, tol: float, x0, modal
) -> dict[str, Any]:
    """The gain and the period that bring the predicted ratio ``r`` to ``tol`` (Notes of
    :func:`residual_prediction`): the gain by up to :data:`SUGGEST_STEPS` steps of the
    slowest mode's leading order, each checked by the prediction's own method."""
    lam2 = topo.lambda2_min()
    out: dict[str, Any] = {"gain_name": name, "gain": None, "h": None}
    K = -(-to_ns(sc.time.tf - sc.time.t0) // to_ns(sc.sampling.period))
    if lam2 <= 0 or K < 2 or not math.isfinite(r) or r <= 0:
        return out
    mu = lam2**p
    g, ratio = gain, r
    with np.errstate(all="ignore"):
        for _ in range(SUGGEST_STEPS):  # ln r ≈ const − g·μ·ln K, aimed at tol/2 (a margin)
            g += max(math.log(2 * ratio / tol), 0.0) / (mu * math.log(K))
            samples = _coupled_samples(sc, topo, g)
            ratio = (
                _modal_ratio(topo, samples, p, x0) if modal else _slow_ratio(topo, samples, p)[0]
            )
            if ratio <= tol:
                out["gain"] = g
                break
            if not math.isfinite(ratio):
                break
    # the period: r ∝ h^{c} with c = gain·μ (the slowest mode's exponent), K = T/h
    out["h"] = sc.sampling.period * (tol / r) ** (1.0 / (gain * mu))
    return out


#: steps of the gain suggestion before giving up (it is then not given)
SUGGEST_STEPS = 12


# ------------------------------------------------------------------------------------------
# the delay margin of the both-delayed linear law


def sampled_delay_limit(d: int) -> float:
    """The largest stable ``a = h·k·λ`` of ``x_{j+1} = x_j − a·x_{j−d}`` (a d-sample delay).

    Its characteristic polynomial is ``z^{d+1} − z^d + a``. For small a > 0 its roots are d
    near 0 and one near ``1 − a``, all inside the unit circle; they leave it only through a
    root ``z = e^{iθ}`` on the circle, where ``z^d (z − 1) = −a``. Since
    ``z − 1 = 2i·sin(θ/2)·e^{iθ/2}``, the modulus gives ``a = 2 sin(θ/2)`` and the argument
    ``dθ + θ/2 + π/2 ≡ π (mod 2π)``, whose first solution in (0, π] is ``θ = π/(2d + 1)``.
    Hence the system is asymptotically stable iff ``0 < a < 2·sin(π/(2(2d + 1)))`` (a
    classical result, e.g. Levin & May 1976: ``2 cos(dπ/(2d + 1))``, the same number). d = 0
    gives 2 (the undelayed step); as d grows it tends to ``π/(2d)``, i.e. ``τ < π/(2kλ)``
    with τ = d·h, the continuous-time margin of Olfati-Saber & Murray (2004).
    """
    if d < 0:
        raise ValueError(f"d must be ≥ 0, got {d}")
    return 2.0 * math.sin(math.pi / (2 * (2 * d + 1)))


def delay_margin(sc: Scenario, topo: Topology | None = None) -> dict[str, Any] | None:
    """The delay margin of ``linear`` with a constant delay when both states are delayed.

    Only for ``protocol.law = "linear"``, ``network.delay.model = "constant"``,
    ``sensing.mode = "messages"`` and ``sensing.self = "as_sent"`` (agent i pairs each
    neighbour's x_j(t_sent) with its own x_i(t_sent)); None otherwise.

    Returns
    -------
    dict
        ``tau`` (s), ``k``, ``lambda_max``; ``continuous_margin_s`` = π/(2kλmax) (ẋ = −kL
        x(t − τ) is stable iff τ < it) and ``inside_continuous``; ``samples_delay`` d, the
        sample delay of the sampled system ``x_{j+1} = x_j − h·k·L·x_{j−d}`` — ``⌊τ/h⌋ + 1``,
        since a phase-1 read at t_j sees only the messages that arrived strictly before t_j
        (a zero delay is one sample); ``hk_lambda_max`` = h·k·λmax against
        ``sampled_limit`` = :func:`sampled_delay_limit` (d), ``inside_sampled``; and
        ``sampled_margin_s`` = d*·h, d* the largest d whose limit exceeds h·k·λmax (τ < d*·h
        is stable sampled; None if even d = 1 is not).
    """
    pr = sc.protocol
    delay = sc.network.delay
    if not (
        pr.law == "linear"
        and delay.model == "constant"
        and sc.sensing.mode == "messages"
        and getattr(sc.sensing, "self", "current") == "as_sent"
    ):
        return None
    if topo is None:
        from .derived import topology_of

        topo = topology_of(sc)
    k, lmax, h = pr.param("k"), topo.lambda_max(), sc.sampling.period
    tau = float(delay.params().value)
    d = to_ns(tau) // to_ns(h) + 1
    a = h * k * lmax
    limit = sampled_delay_limit(d)
    continuous = math.pi / (2 * k * lmax) if lmax > 0 else math.inf
    # the largest d with 2 sin(π/(2(2d + 1))) > a: π/(2(2d + 1)) > asin(a/2)
    if lmax <= 0:
        d_max: int | None = None
    elif a >= sampled_delay_limit(1):
        d_max = None
    else:
        d_max = int(math.floor((math.pi / (2 * math.asin(a / 2)) - 1) / 2))
        while d_max > 1 and sampled_delay_limit(d_max) <= a:  # guard the floor's rounding
            d_max -= 1
        while sampled_delay_limit(d_max + 1) > a:
            d_max += 1
    return {
        "tau": tau,
        "k": k,
        "lambda_max": lmax,
        "continuous_margin_s": continuous,
        "inside_continuous": tau < continuous,
        "samples_delay": d,
        "hk_lambda_max": a,
        "sampled_limit": limit,
        "inside_sampled": a < limit,
        "sampled_margin_s": None if d_max is None else d_max * h,
        "unequal_links": any(link.delay is not None for link in sc.network.links),
    }


# ------------------------------------------------------------------------------------------
# the cost of the nominal preview

#: seconds per sample of ``reference.sampled`` (its Python loop): single integrators
#: (measured 3–4e-5 s on a 2-core machine at load 4, taken ×1.5–2) ...
NOMINAL_S_PER_SAMPLE = 6e-5
#: ... double integrators and unicycle hands (the zero-order hold: measured 1.7e-4 s, ×2) ...
NOMINAL_S_PER_SAMPLE_SECOND = 3.5e-4
#: ... plus per agent and per edge and sample (its numpy products: ~7e-8 measured, ×2) ...
NOMINAL_S_PER_ELEMENT = 1.5e-7
#: ... plus per logged value (the log rows and the frame)
NOMINAL_S_PER_LOGGED = 1e-6
#: plain ``check`` previews the nominal run when its estimate is below this (seconds)
NOMINAL_AUTO_S = 0.5


def nominal_cost_s(sc: Scenario, topo: Topology | None = None) -> float:
    """The estimated wall time of ``reference.sampled`` on ``sc``: ``samples·(a + b·(n +
    edges)) + c·n·log rows`` with the constants above (a by the dynamics; edges: the
    largest graph's)."""
    if topo is None:
        from .derived import topology_of

        topo = topology_of(sc)
    h = to_ns(sc.sampling.period)
    samples = (to_ns(sc.time.end_time) - to_ns(sc.time.t0)) // h + 1
    edges = max((len(topo.graphs[g]) for g in topo.used_graphs), default=0)
    rows = samples // sc.log.every + 2
    n = sc.agents.n
    single = sc.agents.dynamics == "single"
    per_sample = NOMINAL_S_PER_SAMPLE if single else NOMINAL_S_PER_SAMPLE_SECOND
    return float(
        samples * (per_sample + NOMINAL_S_PER_ELEMENT * (n + edges))
        + NOMINAL_S_PER_LOGGED * n * rows
    )
