"""The integrator of the continuous-time references: scipy's DOP853 at tight tolerances
with dense output, within an evaluation budget (:func:`dop853`, :class:`Budget`), and
solutions joined piece by piece (:class:`Joined`, :func:`evaluate`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray
from scipy.integrate import solve_ivp

RTOL = 1e-12  # solve_ivp relative tolerance
ATOL = 1e-14  # solve_ivp absolute tolerance, times the state scale max|x0|
SETTLE_TIME = 1e-15  # s: the τ integration to tf goes at least until this much time is left
TAU_MAX = 700.0  # τ/c at which the τ integration stops in any case ((tf−t0)·e^{−700} s left)


class Joined:
    """Two consecutive solve_ivp solutions seen as one: ``.t``, ``.y`` and ``.sol(s)``."""

    def __init__(self, first, second):
        self.first, self.second = first, second
        self.t = np.concatenate([first.t, second.t[1:]])
        self.y = np.concatenate([first.y, second.y[:, 1:]], axis=1)

    def sol(self, s: NDArray[np.float64]) -> NDArray[np.float64]:
        s = np.asarray(s, dtype=float)
        out = np.empty((self.y.shape[0], s.size))
        split = s <= self.first.t[-1]
        for part, sol in ((split, self.first), (~split, self.second)):
            if part.any():
                out[:, part] = sol.sol(s[part])
        return out


def evaluate(sol, s: NDArray[np.float64], x_end: NDArray[np.float64]) -> NDArray[np.float64]:
    """States at ``s`` (len(s), n) from a dense solution, ``x_end`` beyond its last point."""
    values = np.tile(x_end, (len(s), 1))
    inside = s <= sol.t[-1]
    if inside.any():
        values[inside] = sol.sol(s[inside]).T
    return values


class Budget:
    """At most ``limit`` right-hand-side evaluations over a whole solution (None: no limit):
    an explicit solver on a stiff problem takes ever smaller steps, and a caller that only
    wants an overlay must not wait minutes for it."""

    def __init__(self, limit: int | None):
        self.limit = limit
        self.used = 0
        #: accepted solver steps over the whole solution (``attrs["solver_steps"]``): with the
        #: per-step tolerance, what bounds the global error of a contracting solution
        self.steps = 0

    def wrap(self, rhs: Callable) -> Callable:
        limit = self.limit
        if limit is None:
            return rhs

        def counted(s, y):
            self.used += 1
            if self.used > limit:
                raise RuntimeError(
                    f"more than {limit} right-hand-side evaluations (a stiff problem for "
                    "DOP853: a large gain, a large initial disagreement)"
                )
            return rhs(s, y)

        return counted


def dop853(
    rhs: Callable,
    span: tuple[float, float],
    x: NDArray[np.float64],
    atol: float,
    budget: Budget,
    who: str,
    note: str = "",
    **kw,
):
    """``solve_ivp`` by DOP853 at ``RTOL`` with dense output, within ``budget``; a failure is
    a RuntimeError naming ``who``, the span and ``note``."""
    sol = solve_ivp(
        budget.wrap(rhs), span, x, method="DOP853", rtol=RTOL, atol=atol, dense_output=True, **kw
    )
    if sol.status < 0:
        raise RuntimeError(f"{who}: integration failed on {span}{note}: {sol.message}")
    budget.steps += len(sol.t) - 1
    return sol
