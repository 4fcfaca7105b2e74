"""Agent dynamics: exact closed forms of the held (zero-order-hold) input between samples.

Contract ("given the state and held input at t_k, give the state at any t"): a dynamics model
keeps, per agent, the anchor instant ``t_k``, the state there and the held input, and

* ``value(i, t_ns)`` — the coupled quantity x_i(t) neighbours sense, at any t ≥ t_k, exactly;
* ``commit(i, t_ns, u)`` — at a sample instant: the state at ``t_ns`` becomes the new anchor
  and ``u`` is held from then on;
* ``snapshot(t_ns)`` — every state and input column at ``t_ns`` (for the log);
* ``state_columns`` / ``input_columns`` — the states table's columns.

States are evaluated lazily, so sensing and logging never depend on the order of same-time
events: ``value(i, t)`` before and after agent i's own commit at t are the same number.
"""

from __future__ import annotations

import math

import numpy as np

from .clock import NS_PER_S


class _SingleIntegratorColumns:
    """What both kinds of single integrators share: the table columns, the initial values."""

    state_columns = ("x",)
    position_columns: tuple[str, ...] = ("x",)  # judged against log.blowup
    input_columns = ("u",)
    extra_columns: tuple[str, ...] = ()

    def __init__(self, initial: dict[str, np.ndarray], t0_ns: int):
        x0 = initial["x"]
        self.n = len(x0)
        self._x0 = np.array(x0, dtype=float).reshape(self.n, 1)

    def initial_consensus_values(self) -> np.ndarray:
        """The initial values of the quantity that must agree, shape (n, d)."""
        return self._x0


class SingleIntegrator(_SingleIntegratorColumns):
    """ẋ_i = u_i with u held: ``x(t) = x_k + u_k (t − t_k)``."""

    def __init__(self, initial: dict[str, np.ndarray], t0_ns: int):
        super().__init__(initial, t0_ns)
        self.x = [float(v) for v in initial["x"]]
        self.u = [0.0] * self.n
        self.t = [t0_ns] * self.n

    def value(self, i: int, t_ns: int) -> float:
        return self.x[i] + self.u[i] * ((t_ns - self.t[i]) / NS_PER_S)

    def relative(self, js: list[int], t_ns: int, xi: float) -> list[float]:
        """``[value(j, t_ns) − xi for j in js]`` (one call for a neighbour list)."""
        x, u, tk = self.x, self.u, self.t
        return [x[j] + u[j] * ((t_ns - tk[j]) / NS_PER_S) - xi for j in js]

    def commit(self, i: int, t_ns: int, u: float) -> float:
        """Re-anchor agent i at ``t_ns`` with held input ``u``; returns the state there."""
        x = self.x[i] + self.u[i] * ((t_ns - self.t[i]) / NS_PER_S)
        self.x[i] = x
        self.t[i] = t_ns
        self.u[i] = u
        return x

    def snapshot(self, t_ns: int) -> dict[str, np.ndarray]:
        x, u, tk = self.x, self.u, self.t
        xs = [x[i] + u[i] * ((t_ns - tk[i]) / NS_PER_S) for i in range(self.n)]  # value(i, t)
        return {"x": np.array(xs), "u": np.array(u)}


class SingleIntegratorArrays(_SingleIntegratorColumns):
    """:class:`SingleIntegrator` kept in numpy arrays, for the vector engine
    (:mod:`fwat_des.engine.cohorts.vector`): ``values(t)`` is every agent's state at ``t`` and
    ``commit_many`` re-anchors several agents at once — the same closed form, element-wise,
    so the same numbers as the per-agent methods."""

    def __init__(self, initial: dict[str, np.ndarray], t0_ns: int):
        super().__init__(initial, t0_ns)
        self.x = np.array([float(v) for v in initial["x"]], dtype=float)
        self.u = np.zeros(self.n)
        self.t = np.full(self.n, t0_ns, dtype=np.int64)

    def values(self, t_ns: int) -> np.ndarray:
        return self.x + self.u * ((t_ns - self.t) / NS_PER_S)

    def commit_many(
        self, agents: np.ndarray | slice, t_ns: int, x: np.ndarray, u: np.ndarray
    ) -> None:
        """Agents ``agents`` (indices, or a slice) are at ``x`` at ``t_ns`` (from
        :meth:`values`) and hold ``u``."""
        self.x[agents] = x
        self.t[agents] = t_ns
        self.u[agents] = u

    def snapshot(self, t_ns: int) -> dict[str, np.ndarray]:
        return {"x": self.values(t_ns), "u": self.u.copy()}


class DoubleIntegrator:
    """ẍ_i = u_i per coordinate with u held: ``x = x_k + v_k τ + u τ²/2``, ``v = v_k + u τ``.

    ``value`` and ``velocity`` return the *consensus variable* x − x* (``agents.offsets``,
    default 0) and its velocity, as tuples of ``dims`` coordinates; the table keeps positions.
    The last tracking error the law reported is logged as ``e`` (held like the input).
    """

    dims = 1
    state_columns: tuple[str, ...] = ("x", "v")
    position_columns: tuple[str, ...] = ("x",)
    input_columns: tuple[str, ...] = ("u",)
    extra_columns: tuple[str, ...] = ("e",)

    def __init__(self, initial: dict[str, np.ndarray], t0_ns: int, offsets: np.ndarray):
        pos, vel = self._initial(initial)
        self.n = len(pos)
        d = self.dims
        self.offsets = [tuple(float(c) for c in row) for row in np.reshape(offsets, (self.n, d))]
        self.x = [tuple(float(c) for c in row) for row in np.reshape(pos, (self.n, d))]
        self.v = [tuple(float(c) for c in row) for row in np.reshape(vel, (self.n, d))]
        self.u = [(0.0,) * d for _ in range(self.n)]
        self.e = [(0.0,) * d for _ in range(self.n)]
        self.t = [t0_ns] * self.n
        self._x0 = np.array(
            [
                [p - o for p, o in zip(xi, oi, strict=True)]
                for xi, oi in zip(self.x, self.offsets, strict=True)
            ]
        )

    def _initial(self, initial):
        return initial["x"], initial["v"]

    def initial_consensus_values(self) -> np.ndarray:
        return self._x0

    def position(self, i: int, t_ns: int) -> tuple[float, ...]:
        tau = (t_ns - self.t[i]) / NS_PER_S
        return tuple(
            x + v * tau + u * tau * tau / 2
            for x, v, u in zip(self.x[i], self.v[i], self.u[i], strict=True)
        )

    def value(self, i: int, t_ns: int) -> tuple[float, ...]:
        return tuple(p - o for p, o in zip(self.position(i, t_ns), self.offsets[i], strict=True))

    def velocity(self, i: int, t_ns: int) -> tuple[float, ...]:
        tau = (t_ns - self.t[i]) / NS_PER_S
        return tuple(v + u * tau for v, u in zip(self.v[i], self.u[i], strict=True))

    def commit(self, i: int, t_ns: int, u: tuple[float, ...], e: tuple[float, ...]) -> None:
        self._advance(i, t_ns)
        self.x[i] = self.position(i, t_ns)
        self.v[i] = self.velocity(i, t_ns)
        self.t[i] = t_ns
        self.u[i] = u
        self.e[i] = e

    def _advance(self, i: int, t_ns: int) -> None:
        """Hook for state beyond the hand (the unicycle's heading), before re-anchoring."""

    def snapshot(self, t_ns: int) -> dict[str, np.ndarray]:
        pos = np.array([self.position(i, t_ns) for i in range(self.n)])
        vel = np.array([self.velocity(i, t_ns) for i in range(self.n)])
        return {
            "x": pos[:, 0],
            "v": vel[:, 0],
            "u": np.array(self.u)[:, 0],
            "e": np.array(self.e)[:, 0],
        }


class Unicycle(DoubleIntegrator):
    """Unicycle robots driven through their hand points.

    Robot i: body centre p, heading θ, speed v, turn rate ω; hand h = p + ℓ(cos θ, sin θ).
    The local inner loop ``[v̇; ω̇] = [[cos θ, sin θ], [−sin θ/ℓ, cos θ/ℓ]]·(u − g)`` makes ḧ = u
    exactly, so the hand *is* a held-acceleration double integrator in each coordinate and is
    kept in closed form (the base class). The heading follows from the hand velocity:
    ``θ̇ = ω = (−sin θ·ḣx + cos θ·ḣy)/ℓ`` with ḣ(τ) = ḣ_k + u τ linear in τ, integrated between
    samples by the classical 4th-order Runge–Kutta method with substeps of at most 0.01 rad of
    turning (|θ̇|·dt ≤ 0.01, local error ≲ 1e-12 rad per substep). The body then follows
    exactly: p = h − ℓ(cos θ, sin θ), v = cos θ·ḣx + sin θ·ḣy.

    A hand so fast that the bound asks for more than :attr:`MAX_SUBSTEPS` substeps between two
    instants (over 100 rad of turning) gives the heading NaN instead of integrating for ever:
    the run ends as diverged at its next log row (non-finite ``theta``).
    """

    dims = 2
    state_columns = ("px", "py", "theta", "hx", "hy", "speed", "omega")
    position_columns = ("hx", "hy")
    input_columns = ("ux", "uy")
    extra_columns = ("ex", "ey")
    MAX_TURN_PER_SUBSTEP = 0.01
    MAX_SUBSTEPS = 10_000

    def __init__(self, initial, t0_ns, offsets, hand_length: float):
        self.ell = hand_length
        self.theta = [float(a) for a in initial["heading"]]
        super().__init__(initial, t0_ns, offsets)

    def _initial(self, initial):
        ell = self.ell
        p, th = initial["position"], np.asarray(initial["heading"], dtype=float)
        v, w = initial["speed"], initial["omega"]
        c, s = np.cos(th), np.sin(th)
        hand = p + ell * np.column_stack([c, s])
        hand_vel = np.column_stack([c * v - ell * s * w, s * v + ell * c * w])
        return hand, hand_vel

    def heading(self, i: int, t_ns: int) -> float:
        """θ_i(t) for t ≥ t_k, integrated from the anchor (RK4)."""
        tau = (t_ns - self.t[i]) / NS_PER_S
        theta = self.theta[i]
        if tau <= 0.0:
            return theta
        (ax, ay), (bx, by) = self.v[i], self.u[i]
        ell = self.ell
        bound = (math.hypot(ax, ay) + math.hypot(bx, by) * tau) / ell
        turn = bound * tau / self.MAX_TURN_PER_SUBSTEP
        if not turn <= self.MAX_SUBSTEPS:  # (NaN too)
            return math.nan
        steps = max(1, math.ceil(turn))
        dt = tau / steps

        def rate(th: float, s: float) -> float:
            return (-math.sin(th) * (ax + bx * s) + math.cos(th) * (ay + by * s)) / ell

        s = 0.0
        for _ in range(steps):
            k1 = rate(theta, s)
            k2 = rate(theta + dt / 2 * k1, s + dt / 2)
            k3 = rate(theta + dt / 2 * k2, s + dt / 2)
            k4 = rate(theta + dt * k3, s + dt)
            theta += dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            s += dt
        return theta

    def _advance(self, i: int, t_ns: int) -> None:
        self.theta[i] = self.heading(i, t_ns)

    def snapshot(self, t_ns: int) -> dict[str, np.ndarray]:
        n, ell = self.n, self.ell
        hand = np.array([self.position(i, t_ns) for i in range(n)])
        hv = np.array([self.velocity(i, t_ns) for i in range(n)])
        th = np.array([self.heading(i, t_ns) for i in range(n)])
        return unicycle_row(ell, hand, hv, th, np.array(self.u), np.array(self.e))


def unicycle_row(ell: float, hand, hv, th, u, e) -> dict[str, np.ndarray]:
    """A unicycle log row from the hands' positions and velocities, the headings, the inputs
    and the tracking errors (agents × 2 arrays, headings a vector): the body follows exactly."""
    c, s = np.cos(th), np.sin(th)
    return {
        "px": hand[:, 0] - ell * c,
        "py": hand[:, 1] - ell * s,
        "theta": th,
        "hx": hand[:, 0],
        "hy": hand[:, 1],
        "speed": c * hv[:, 0] + s * hv[:, 1],
        "omega": (-s * hv[:, 0] + c * hv[:, 1]) / ell,
        "ux": u[:, 0],
        "uy": u[:, 1],
        "ex": e[:, 0],
        "ey": e[:, 1],
    }


#: ``agents.dynamics`` → its model (its classes name the state, input and extra columns of the
#: states table)
DYNAMICS: dict[str, type[SingleIntegrator] | type[DoubleIntegrator]] = {
    "single": SingleIntegrator,
    "double": DoubleIntegrator,
    "unicycle": Unicycle,
}


def table_columns(dynamics: str) -> tuple[str, ...]:
    """The states table's columns for ``dynamics``: ``t, agent``, states, inputs, extras."""
    cls = DYNAMICS[dynamics]
    return ("t", "agent", *cls.state_columns, *cls.input_columns, *cls.extra_columns)


def make_dynamics(scenario, initial: dict[str, np.ndarray], t0_ns: int):
    """The dynamics model of ``scenario.agents.dynamics``."""
    ag = scenario.agents
    n = ag.n
    if ag.dynamics == "single":
        return SingleIntegrator(initial, t0_ns)
    dims = 2 if ag.dynamics == "unicycle" else 1
    offsets = np.zeros((n, dims)) if ag.offsets is None else np.array(ag.offsets, dtype=float)
    if ag.dynamics == "double":
        return DoubleIntegrator(initial, t0_ns, offsets)
    return Unicycle(initial, t0_ns, offsets, ag.hand_length)
