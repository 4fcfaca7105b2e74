"""Agent dynamics: exact closed forms of the held (zero-order-hold) input between samples.

Contract ("given the state and held input at t_k, give the state at any t"): a dynamics model
keeps, per agent, the anchor instant ``t_k``, the state there and the held input, and

* ``value(i, t_ns)`` — the coupled quantity x_i(t) neighbours sense, at any t ≥ t_k, exactly;
* ``commit(i, t_ns, u)`` — at a sample instant: the state at ``t_ns`` becomes the new anchor
  and ``u`` is held from then on;
* ``snapshot(t_ns)`` — every state and input column at ``t_ns`` (for the log);
* ``state_columns`` / ``input_columns`` — the table columns (SPEC §4).

States are evaluated lazily, so sensing and logging never depend on the order of same-time
events: ``value(i, t)`` before and after agent i's own commit at t are the same number.
"""

from __future__ import annotations

import numpy as np

from .clock import NS_PER_S


class SingleIntegrator:
    """ẋ_i = u_i with u held: ``x(t) = x_k + u_k (t − t_k)``."""

    state_columns = ("x",)
    input_columns = ("u",)

    def __init__(self, initial: dict[str, np.ndarray], t0_ns: int):
        x0 = initial["x"]
        self.n = len(x0)
        self.x = [float(v) for v in x0]
        self.u = [0.0] * self.n
        self.t = [t0_ns] * self.n
        self._x0 = np.array(x0, dtype=float).reshape(self.n, 1)

    def initial_consensus_values(self) -> np.ndarray:
        """The initial values of the quantity that must agree, shape (n, d)."""
        return self._x0

    def value(self, i: int, t_ns: int) -> float:
        return self.x[i] + self.u[i] * ((t_ns - self.t[i]) / NS_PER_S)

    def commit(self, i: int, t_ns: int, u: float) -> float:
        """Re-anchor agent i at ``t_ns`` with held input ``u``; returns the state there."""
        x = self.x[i] + self.u[i] * ((t_ns - self.t[i]) / NS_PER_S)
        self.x[i] = x
        self.t[i] = t_ns
        self.u[i] = u
        return x

    def snapshot(self, t_ns: int) -> dict[str, np.ndarray]:
        x = np.array(self.x)
        u = np.array(self.u)
        dt = (t_ns - np.array(self.t, dtype=np.int64)) / NS_PER_S
        return {"x": x + u * dt, "u": u}


DYNAMICS = {"single": SingleIntegrator}
