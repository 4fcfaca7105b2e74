"""The SimPy process of one agent: sample, send, compute, hold.

The life of one sample of agent i at instant t (integer ns), all in :meth:`Agent.run`:

1. *phase 1* (:meth:`Agent.sense_and_send`), when i's sample event fires (a timeout shared
   by the agents sampling at t, :meth:`fwat_des.engine.simulation.Simulation.sample`): i senses the
   relative states of its current neighbours — exactly, with Gaussian noise, or, with
   ``sensing.mode = "messages"``, from the states in the freshest messages that arrived before
   t — and, if the law needs messages, broadcasts ``s_i`` to its current neighbours
   (:meth:`fwat_des.engine.network.Network.broadcast`).
2. i waits on the instant's shared *phase-2* event, scheduled behind every sample event of
   the same instant, so that every message due at t — zero-delay messages sent in phase 1 by
   agents sampling at t included — has been delivered before anyone computes.
3. *phase 2* (:meth:`Agent.compute_and_hold`): i reads the freshest message it holds from each
   current neighbour, computes u_i with its law, applies the guards (``freeze_before``,
   ``input_limit``), checks it, and holds it (:meth:`commit` of its dynamics) until its next
   sample.

A non-finite input or a state beyond ``log.blowup`` is not committed: it ends the run as
diverged (:meth:`fwat_des.engine.simulation.Simulation.diverge`).
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Generator
from typing import TYPE_CHECKING, Any, cast

from ..model.clock import NS_PER_S, to_ns
from ..model.dynamics import DoubleIntegrator, SingleIntegrator
from ..model.law_base import in_order_sum
from ..model.streams import BufferedDraws, stream
from .clocks import sample_times
from .network import Network

if TYPE_CHECKING:
    from simpy.events import Event

    from ..model.laws import SecondOrderLaw
    from .simulation import Simulation


def noise_draws(sc, i: int) -> BufferedDraws:
    """Agent i's sensing-noise draws: standard normals from its own stream."""
    return BufferedDraws(stream(sc.seed, "noise", i), lambda r, size: r.standard_normal(size))


class SampledAgent:
    """What both agents of the agents engine share: the clock (:meth:`run`), the sensing noise,
    the message numbers, the largest input, and the network (the agents engine's
    :class:`fwat_des.engine.network.Network`); :class:`Agent` and :class:`SecondOrderAgent`
    live the two phases."""

    def __init__(self, sim: Simulation, i: int):
        self.sim = sim
        self.i = i
        sc = sim.scenario
        network = sim.network
        assert isinstance(network, Network), "the agents engine's network is network.Network"
        self.network = network
        self.noise = sc.sensing.noise
        self.noise_draws = noise_draws(sc, i) if self.noise > 0 else None
        self.sense_by_messages = sc.sensing.mode == "messages"
        self.sends = sim.law.sends or self.sense_by_messages
        self.seq = 0
        self.max_abs_input = 0.0

    def run(self) -> Generator[Event, Any, None]:
        sim = self.sim
        for t in sample_times(sim, self.i):
            yield sim.sample(t)
            self.sense_and_send(t)
            yield sim.phase2(t)
            self.compute_and_hold(t)

    def noisy(self, measurements: list[float]) -> list[float]:
        if self.noise_draws is None:
            return measurements
        return [m + self.noise * self.noise_draws.next() for m in measurements]

    def sense_and_send(self, t: int) -> None:
        """Phase 1 at ``t``: sense, and broadcast if the law or the sensing needs messages."""
        raise NotImplementedError

    def compute_and_hold(self, t: int) -> None:
        """Phase 2 at ``t``: read the messages held, compute the input, hold it."""
        raise NotImplementedError


class Agent(SampledAgent):
    """Agent i with single-integrator dynamics and a first-order law: its sensing, its
    messages, its law, its held input."""

    def __init__(self, sim: Simulation, i: int):
        super().__init__(sim, i)
        dynamics = sim.dynamics
        assert isinstance(dynamics, SingleIntegrator), "a first-order law: single integrators"
        self.dynamics = dynamics
        # what phase 1 measured, used in phase 2 of the same instant
        self._s = 0.0
        self._rel: list[float] = []
        self._x = 0.0  # (i's own state at the instant: no one else moves it in between)
        # sensing.self = "as_sent": i's own past (anchor time, state, held input), to read
        # its state at a message's send time by the closed form between samples
        self.as_sent = sim.scenario.sensing.self == "as_sent"
        # a message is s_i alone unless receivers read states from it
        self.bare_payload = not (self.as_sent or self.sense_by_messages)
        if self.as_sent:
            self._past = OwnPast(sim.t0_ns, dynamics.value(i, sim.t0_ns), sim.scenario)

    # phase 1 ---------------------------------------------------------------------------
    def sense_and_send(self, t: int) -> None:
        sim, i = self.sim, self.i
        nbrs = sim.topology.neighbours(t)[i]
        value = self.dynamics.value
        xi = value(i, t)
        if self.as_sent:  # x_j(t_sent) − x_i(t_sent): both as the message was sent
            held = self.network.held_all(i, nbrs, t, inclusive=False)
            rel = [msg[1] - self._past.state_at(msg[2]) for msg in held]
        elif self.sense_by_messages:
            held = self.network.held_all(i, nbrs, t, inclusive=False)
            rel = [msg[1] - xi for msg in held]
        else:
            rel = self.dynamics.relative(nbrs, t, xi)
        if self.noise_draws is not None:
            rel = self.noisy(rel)
        s = in_order_sum(rel)
        self._s, self._rel, self._x = s, rel, xi
        if self.sends and nbrs:
            # s_i alone when only the law reads it; i's state (and the send time) when the
            # receivers sense by messages
            if self.bare_payload:
                payload: Any = s
            else:
                payload = (s, xi, t) if self.as_sent else (s, xi)
            self.network.broadcast(i, nbrs, self.seq, t, payload)
        self.seq += 1

    # phase 2 ---------------------------------------------------------------------------
    def compute_and_hold(self, t: int) -> None:
        sim, i = self.sim, self.i
        law = sim.law
        if law.sends:
            held = self.network.held_all(i, sim.topology.neighbours(t)[i], t)
            received = held if self.bare_payload else [msg[0] for msg in held]
        else:
            received = []
        try:
            u = law.input(t, self._s, self._rel, received)
        except (OverflowError, ZeroDivisionError):
            u = math.nan
        u = sim.guarded(t, u)
        dyn = self.dynamics
        x = self._x
        if not (math.isfinite(u) and math.isfinite(x) and abs(x) <= sim.blowup):
            sim.diverge_agent(t, i, x, u, dyn.u[i], dyn.t[i])
            return
        if abs(u) > self.max_abs_input:
            self.max_abs_input = abs(u)
        dyn.commit(i, t, u)
        if self.as_sent:
            self._past.hold(t, x, u)


class OwnPast:
    """An agent's own trajectory so far, as the anchors of its closed form: at ``t_k`` the
    state ``x_k`` and the input held from then, so ``x(t) = x_k + u_k (t − t_k)`` for any
    past t (the same expression as :class:`~fwat_des.model.dynamics.SingleIntegrator`).
    Anchors older than ``network.max_age`` (no message that old is read) are dropped."""

    def __init__(self, t0_ns: int, x0: float, sc: Any):
        self.t = [t0_ns]
        self.x = [x0]
        self.u = [0.0]
        age = sc.network.max_age
        self.keep_ns = None if math.isinf(age) else to_ns(age)

    def hold(self, t_ns: int, x: float, u: float) -> None:
        self.t.append(t_ns)
        self.x.append(x)
        self.u.append(u)
        if self.keep_ns is not None and len(self.t) > 64:
            k = bisect.bisect_right(self.t, t_ns - self.keep_ns) - 1
            if k > 32:
                del self.t[:k], self.x[:k], self.u[:k]

    def state_at(self, t_ns: int) -> float:
        k = bisect.bisect_right(self.t, t_ns) - 1
        if k < 0:  # (before the oldest anchor kept: not a message max_age lets through)
            k = 0
        return self.x[k] + self.u[k] * ((t_ns - self.t[k]) / NS_PER_S)


class SecondOrderAgent(SampledAgent):
    """Agent i with double-integrator (or unicycle-hand) dynamics and ``fwat-double``.

    Per coordinate c it senses ``s_i = Σ_j (x_j − x_i)`` and ``r_i = Σ_j (v_j − v_i)`` on the
    consensus variable x − x*, broadcasts ``(s_i, r_i)`` (and, for ``sensing.mode =
    "messages"``, its own x and v), and in phase 2 computes ``(u, e)`` per coordinate from the
    ``(s_j, r_j)`` it holds. The coordinates are decoupled (L ⊗ I2: the exponentials are
    element-wise).
    """

    def __init__(self, sim: Simulation, i: int):
        super().__init__(sim, i)
        dynamics = sim.dynamics
        assert isinstance(dynamics, DoubleIntegrator), "a second-order law: double integrators"
        self.dynamics = dynamics
        # a law of order 2 (make_law): it has input2
        self.law = cast("SecondOrderLaw", sim.law)
        self.dims = dynamics.dims
        # what phase 1 measured, per coordinate, used in phase 2 of the same instant
        self._s: tuple[float, ...] = ()
        self._r: tuple[float, ...] = ()

    def sense_and_send(self, t: int) -> None:
        sim, i, dims = self.sim, self.i, self.dims
        nbrs = sim.topology.neighbours(t)[i]
        dyn = self.dynamics
        xi, vi = dyn.value(i, t), dyn.velocity(i, t)
        if self.sense_by_messages:
            held = self.network.held_all(i, nbrs, t, inclusive=False)
            pairs = [(msg[2], msg[3]) for msg in held]
        else:
            pairs = [(dyn.value(j, t), dyn.velocity(j, t)) for j in nbrs]
        s: list[float] = []
        r: list[float] = []
        for c in range(dims):
            s.append(in_order_sum(self.noisy([xj[c] - xi[c] for xj, _ in pairs])))
            r.append(in_order_sum(self.noisy([vj[c] - vi[c] for _, vj in pairs])))
        self._s, self._r = tuple(s), tuple(r)
        if self.sends and nbrs:
            self.network.broadcast(i, nbrs, self.seq, t, (self._s, self._r, xi, vi))
        self.seq += 1

    def compute_and_hold(self, t: int) -> None:
        sim, i = self.sim, self.i
        msgs = self.network.held_all(i, sim.topology.neighbours(t)[i], t)
        dyn = self.dynamics
        vi = dyn.velocity(i, t)
        us: list[float] = []
        es: list[float] = []
        for c in range(self.dims):
            received = [(m[0][c], m[1][c]) for m in msgs]
            try:
                u, e = self.law.input2(t, self._s[c], self._r[c], vi[c], received)
            except (OverflowError, ZeroDivisionError):
                u, e = math.nan, math.nan
            us.append(sim.guarded(t, u))
            es.append(e)
        pos = dyn.position(i, t)
        values = [*us, *pos, *vi]
        # blowup is judged on positions (the hand for unicycles), as in the reference
        if not all(math.isfinite(v) for v in values) or max(map(abs, pos)) > sim.blowup:
            state = (*pos, *vi)
            ok = all(map(math.isfinite, state)) and max(map(abs, pos)) <= sim.blowup
            sim.diverge_agent(t, i, state, tuple(us), dyn.u[i], dyn.t[i], state_ok=ok)
            return
        size = max(map(abs, us))
        if size > self.max_abs_input:
            self.max_abs_input = size
        dyn.commit(i, t, tuple(us), tuple(es))
