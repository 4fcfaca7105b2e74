"""The ``fwat-double`` law in matrix form, for the references of double integrators and
unicycle hands.

The counterpart of :mod:`.single_law` (whose conventions it follows) for double
integrators (``dynamics = "double"``) and for the hand points of unicycle robots
(``dynamics = "unicycle"``, formation control). Both solutions work on the whole state,
``x`` of shape ``(n, d)`` (``d = 1`` for double integrators, ``d = 2`` for hands: one column
per coordinate) with the Laplacian ``L`` of the graph in force, never with per-agent sums:

* :func:`sampled` — the lock-step sampled-data system with the exact zero-order hold of the
  double integrator, on the integer clock, on the engine's log grid;
* :func:`continuous` — the continuous-time solution, with the stiff start handled by the
  closed form of the tracking error.

The law (paper eq. control_2nd), with ``H = tf − t``, ``g = η/H`` and ``L`` the Laplacian now
(``L = 0`` in an empty interval)::

    φ1 = −g·L e^{−Lx}                      (the velocity reference is −φ1)
    z  = v + φ1                            (tracking error; the tables call it e)
    u  = −(∂φ1/∂x)·v − ∂φ1/∂t − [t < t1]·(η2/(t1 − t))·(1 − e^{−z})     for t < tf
    u  = 0                                                              for t ≥ tf
    ∂φ1/∂x = g·L diag(e^{−Lx}) L,   ∂φ1/∂t = −(g/H)·L e^{−Lx}

so ``u = −g·L(e^{−Lx} ⊙ Lv) + (g/H)·L e^{−Lx} − [t < t1](η2/(t1 − t))(1 − e^{−z})``. With
``s = −Lx`` and ``r = −Lv`` this is the per-agent form of :mod:`fwat_des.model.laws`:
``(L e^{s})_i = S1_i`` and ``−(L(e^{s} ⊙ Lv))_i = (L(e^{s} ⊙ r))_i = S2_i``, so
``φ1_i = −g S1_i`` and
``u_i = g S2_i + (g/H) S1_i − [t < t1](η2/(t1 − t))(1 − e^{−z_i})``.

*Formation offsets* (``agents.offsets``, the formation targets h*; default 0): the law acts on
``x = position − offset``; every table reports the position itself. *Unicycles*: the hand
``h = p + ℓ(cos θ, sin θ)`` (``ℓ = agents.hand_length``) with its inner loop
(:mod:`fwat_des.model.dynamics`) obeys ``ḧ = u`` exactly, so each coordinate of the hands is a
double integrator with the same ``L``
(``L̄ = L ⊗ I2``, element-wise exponentials); the initial hand velocity is
``ḣ = (cos θ·v − ℓ sin θ·ω, sin θ·v + ℓ cos θ·ω)``.

Facts used by :func:`continuous` (all exact): ``ż = u + (∂φ1/∂x)v + ∂φ1/∂t``, so on any
interval with one graph ``ż = −[t < t1](η2/(t1 − t))(1 − e^{−z})``: before t1
``z(t) = ln(1 + (e^{z(a)} − 1)·((t1 − t)/(t1 − a))^{η2})`` from the start ``a`` of the
interval, ``z(t1) = 0``, and from t1 on ``z`` is constant on each interval. ``φ1`` depends on
``L``, so at a switch ``z`` jumps (``v`` and ``x`` do not): ``z(a+) = z(a−) + φ1_new − φ1_old``.
Hence ``x`` alone obeys ``ẋ = v = z(t) + g L e^{−Lx}``. Without a switch in ``[t1, tf)`` z ≡ 0
from t1 on and this is the single-integrator fwat law from ``x(t1)``; a switch (or
an empty-interval bound) after t1 leaves a constant ``z ≠ 0`` that nothing removes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from ..model.clock import to_ns, to_s
from ..scenario.derived import initial_states_of
from ..scenario.schema import Scenario
from .operators import Operators

#: The law this module solves, and the dynamics it solves it for.
LAW = "fwat-double"
DYNAMICS = ("double", "unicycle")

_COLUMNS = {
    "double": ("x", "v", "u"),
    "unicycle": ("hx", "hy", "hvx", "hvy", "ux", "uy"),
}

Array = NDArray[np.float64]


def columns(dynamics: str) -> tuple[str, ...]:
    """The frame's columns after ``t, agent``: positions, velocities, inputs."""
    return _COLUMNS[dynamics]


# --------------------------------------------------------------------------------------
# the law


@dataclass(frozen=True)
class SecondParams:
    eta: float
    eta2: float
    t1: float  # s, = to_s(to_ns(protocol.t1))
    gain_cap: float | None
    freeze_before: float | None
    input_limit: float | None

    def clip(self, u: Array) -> Array:
        if self.input_limit is None:
            return u
        return np.clip(u, -self.input_limit, self.input_limit)


def second_params(sc: Scenario) -> SecondParams:
    pr = sc.protocol
    if pr.law != LAW or sc.agents.dynamics not in DYNAMICS:
        raise ValueError(
            f"the reference solves law '{LAW}' with dynamics {DYNAMICS}, got law "
            f"'{pr.law}' with dynamics '{sc.agents.dynamics}'"
        )
    gd = pr.guard
    return SecondParams(
        pr.param("eta"),
        pr.param("eta2"),
        to_s(to_ns(pr.param("t1"))),
        gd.gain_cap,
        gd.freeze_before,
        gd.input_limit,
    )


def second_law(
    p: SecondParams, x: Array, v: Array, H: float, H1: float | None, ops: Operators
) -> Array:
    """u for ``x = position − offset`` and ``v`` (n, d), ``H`` s to tf, ``H1`` s to t1 (None:
    tracking off); no clipping, no t ≥ tf test. g = η/H, the ∂φ1/∂t term uses g/H."""
    if ops.empty:  # φ1 = 0: z = v, no coupling
        z = v
        u = np.zeros_like(v)
    else:
        L = ops.L
        g = p.eta / H
        E = np.exp(-(L @ x))
        LE = L @ E
        z = v - g * LE
        u = (g / H) * LE - g * (L @ (E * (L @ v)))
    if H1 is not None:
        u = u + (p.eta2 / H1) * np.expm1(-z)  # − (η2/H1)(1 − e^{−z})
    return u


def phi1(eta: float, H: float | Array, x: Array, ops: Operators) -> Array:
    """φ1 = −(η/H)·L e^{−Lx} for x (n,) or (n, m) (H scalar or (m,))."""
    if ops.empty:
        return np.zeros_like(x)
    return -(eta / H) * (ops.L @ np.exp(-(ops.L @ x)))


# --------------------------------------------------------------------------------------
# initial states and frames


def second_initial(sc: Scenario) -> tuple[Array, Array, Array]:
    """Positions, velocities and offsets, each (n, d)."""
    ag = sc.agents
    n = ag.n
    init = initial_states_of(sc)
    if ag.dynamics == "double":
        P = np.array(init["x"], dtype=float).reshape(n, 1)
        V = np.array(init["v"], dtype=float).reshape(n, 1)
        d = 1
    else:
        p0 = np.array(init["position"], dtype=float).reshape(n, 2)
        th = np.array(init["heading"], dtype=float)
        sp = np.array(init["speed"], dtype=float)
        om = np.array(init["omega"], dtype=float)
        ell = float(ag.hand_length)
        c, s = np.cos(th), np.sin(th)
        P = p0 + ell * np.column_stack([c, s])
        V = np.column_stack([c * sp - ell * s * om, s * sp + ell * c * om])
        d = 2
    off = np.zeros((n, d))
    if ag.offsets is not None:
        off = np.array(ag.offsets, dtype=float).reshape(n, d)
    return P, V, off


def second_frame(dynamics: str, t: Array, P: Array, V: Array, U: Array) -> pd.DataFrame:
    """Long frame from (T, n, d) positions, velocities, inputs."""
    rows, n, d = P.shape
    out: dict[str, Array] = {
        "t": np.repeat(t, n),
        "agent": np.tile(np.arange(n, dtype=np.int64), rows),
    }
    names = columns(dynamics)
    for k, block in enumerate((P, V, U)):
        for c in range(d):
            out[names[k * d + c]] = block[:, :, c].ravel()
    return pd.DataFrame(out)
