"""The single-integrator laws in matrix form, with their guards (:class:`MatrixLaw`).

With ``g = c/(tf − t)`` (``c = eta`` or ``kappa``) for ``t < tf`` and ``u = 0`` for
``t ≥ tf``::

    fwat         u = g · L e^{−Lx}                     (paper eq. our_consensus_law)
    pal          u = −g · (1 − e^{−Lx})                (paper eq. Pal_consensus_law)
    pt-linear    u = −g · L x
    linear       u = −k · L x                          (all t)
    finite-time  u = −k · Bᵀ sig(Bx)^α                 (all t)
    fixed-time   u = −Bᵀ [a·sig(Bx)^μ + b·sig(Bx)^ν]   (all t)

with ``sig(y)^a = sign(y)|y|^a`` element-wise. Since ``s = −Lx`` these are the per-agent
forms of :mod:`fwat_des.model.laws`, e.g. ``(L e^{s})_i = Σ_j (e^{s_i} − e^{s_j})`` — written
again here, with no code in common, so that the engine's agreement with them means
something.

Guards (``[protocol.guard]``): ``gain_cap`` makes ``g = min(c/(tf − t), gain_cap)`` (laws
with tf only); ``freeze_before = ε`` makes ``u = 0`` for ``t ≥ tf − ε`` (every law);
``input_limit`` clips ``u`` element-wise to ``[−limit, limit]`` after the law.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from ..model.laws import LAWS as LAW_CLASSES
from ..model.laws import make_law
from ..scenario.schema import Scenario
from .operators import Matrix, Operators

#: The single-integrator laws written here in matrix form (:meth:`MatrixLaw.drift`).
SINGLE_LAWS = ("fwat", "pal", "pt-linear", "linear", "finite-time", "fixed-time")
#: Those with a terminal time tf (gain c/(tf − t), u = 0 from tf on): the laws' own flag.
TF_LAWS = tuple(name for name in SINGLE_LAWS if LAW_CLASSES[name].prescribed_time)
#: Graphs on more than this many agents use scipy.sparse CSR matrices, smaller ones dense.


def _sig(y: NDArray[np.float64], a: float) -> NDArray[np.float64]:
    """``sign(y)·|y|^a``, element-wise."""
    return np.sign(y) * np.abs(y) ** a


@dataclass(frozen=True)
class MatrixLaw:
    """One law: its drift ``F`` (u = g·F with tf, u = F without) and its guards."""

    name: str
    p: dict[str, float]
    c: float  # gain numerator eta / kappa (laws with tf), 1.0 otherwise
    has_tf: bool
    gain_cap: float | None
    freeze_before: float | None
    input_limit: float | None
    #: a registered law's own ``matrix(t_ns, x, L) -> u`` (its gain included), for a law not
    #: written here; None for the laws above
    matrix: Callable[[int, NDArray[np.float64], Matrix], NDArray[np.float64]] | None = None

    def drift(self, x: NDArray[np.float64], ops: Operators) -> NDArray[np.float64]:
        """The law without its gain: shape of ``x``, (n,) or (n, m) for m states at once."""
        if ops.empty:
            return np.zeros_like(x)
        L, B, p = ops.L, ops.B, self.p
        if self.name == "fwat":
            if ops.fwat_drift is not None and x.ndim == 1:
                return ops.fwat_drift(x)
            y = ops.minus_L @ x
            return L @ np.exp(y, out=y)  # L e^{−Lx}
        if self.name == "pal":
            return np.expm1(-(L @ x))  # −(1 − e^{−Lx})
        if self.name == "pt-linear":
            return -(L @ x)
        if self.name == "linear":
            return -p["k"] * (L @ x)
        y = B @ x
        if self.name == "finite-time":
            return -p["k"] * (B.T @ _sig(y, p["alpha"]))
        return -(B.T @ (p["a"] * _sig(y, p["mu"]) + p["b"] * _sig(y, p["nu"])))

    def drift_of(self, ops: Operators) -> Callable[[NDArray[np.float64]], NDArray[np.float64]]:
        """:meth:`drift` on one graph, as a function of one state vector (for ``fwat`` on a
        sparse graph, :attr:`Operators.fwat_drift` itself: no call in between)."""
        if self.name == "fwat" and not ops.empty and ops.fwat_drift is not None:
            return ops.fwat_drift
        return lambda x: self.drift(x, ops)

    def clip(self, u: NDArray[np.float64]) -> NDArray[np.float64]:
        if self.input_limit is None:
            return u
        return np.clip(u, -self.input_limit, self.input_limit)


def matrix_law(sc: Scenario, *, own_matrix: bool = True) -> MatrixLaw:
    """The scenario's law and guards; ValueError for a law this module does not solve.

    A registered law not written here runs by its own ``matrix`` method (``own_matrix``:
    the sampled reference; the continuous one has no use for it) and is refused without one.
    """
    pr = sc.protocol
    cls = LAW_CLASSES[pr.law]
    if sc.agents.dynamics == "single" and cls.order == 1 and pr.law not in SINGLE_LAWS:
        if not own_matrix:
            raise ValueError(
                f"the continuous-time reference solves the laws {SINGLE_LAWS}; law "
                f"'{pr.law}' is not one of them (reference.sampled runs its matrix form)"
            )
        if not cls.has_matrix:
            raise ValueError(
                f"law '{pr.law}' has no matrix form: the sampled reference runs a law written "
                f"in it, or its own {cls.__name__}.matrix(t_ns, x, L) -> u"
            )
        gd = pr.guard
        law = make_law(pr, sc.time.tf)
        return MatrixLaw(
            pr.law,
            {},
            1.0,
            cls.prescribed_time,
            None,
            gd.freeze_before,
            gd.input_limit,
            matrix=law.matrix,  # type: ignore[attr-defined]
        )
    if sc.agents.dynamics != "single" or pr.law not in SINGLE_LAWS:
        raise ValueError(
            f"reference solves single-integrator laws {SINGLE_LAWS}, got law '{pr.law}' with "
            f"dynamics '{sc.agents.dynamics}'"
        )
    p = {name: pr.param(name) for name in cls.parameters}
    has_tf = pr.law in TF_LAWS
    c = p["kappa"] if pr.law == "pt-linear" else p.get("eta", 1.0)
    gd = pr.guard
    return MatrixLaw(
        pr.law,
        p,
        c if has_tf else 1.0,
        has_tf,
        gd.gain_cap if has_tf else None,
        gd.freeze_before,
        gd.input_limit,
    )


def single_frame(
    t: NDArray[np.float64], X: NDArray[np.float64], U: NDArray[np.float64]
) -> pd.DataFrame:
    rows, n = X.shape
    columns = {
        "t": np.repeat(t, n),
        "agent": np.tile(np.arange(n, dtype=np.int64), rows),
        "x": X.ravel(),
        "u": U.ravel(),
    }
    return pd.DataFrame(columns, copy=False)  # (copy=True would stack t, x and u)
