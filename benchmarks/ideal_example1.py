"""A lower bound for P4: Example 1 written out by hand, with nothing but what its numbers need.

Four SimPy processes (one shared sample event per instant, as the engine has), and at each
instant one pass that evaluates the states, the relative sums, e^{s_i}, logs each message as a
row of integers, hands each neighbour e^{s_j} at once (the ideal network: zero delay, no
loss), computes the fwat input and commits it. No delay or loss models, no guards, no
divergence checks, no log rows, no tables and no metrics. It computes the engine's numbers:
:func:`final_states` is checked against ``simulate`` bit for bit before it is timed.

Any implementation of the engine does at least this much work per instant; its time ÷ the
SimPy floor is therefore a floor for P4's ratio.
"""

from __future__ import annotations

import math
from array import array

import simpy

import fwat_des as fd
from fwat_des.engine.simulation import Simulation
from fwat_des.model.clock import NS_PER_S, to_ns
from fwat_des.scenario.initial import initial_states


def final_states(sc: fd.Scenario) -> list[float]:
    """Run ``sc`` (Example 1: synchronous, ideal network, fwat without guards) and return
    every agent's state at its last sample."""
    sim = Simulation(sc)  # for the topology and the clock only
    topo = sim.topology
    n = sc.agents.n
    env = simpy.Environment(initial_time=sim.t0_ns)
    x = [float(v) for v in initial_states(sc)["x"]]
    u = [0.0] * n
    tk = [sim.t0_ns] * n
    tf_ns, eta = sim.tf_ns, sc.protocol.eta
    rows = array("q")
    events: dict[int, simpy.Event] = {}
    joined = [0]

    def step(t: int) -> None:
        adj = topo.neighbours(t)
        xt = [x[j] + u[j] * ((t - tk[j]) / NS_PER_S) for j in range(n)]
        es = []
        for i in range(n):
            xi = xt[i]
            s = 0.0
            for j in adj[i]:
                s += xt[j] - xi
            es.append(math.exp(s))
            for j in adj[i]:
                rows.extend((i, j, 0, t, t, 0))
        g = eta / ((tf_ns - t) / NS_PER_S) if t < tf_ns else 0.0
        for i in range(n):
            e = es[i]
            total = 0.0
            for j in adj[i]:
                total += e - es[j]
            x[i] = xt[i]
            tk[i] = t
            u[i] = g * total if adj[i] else 0.0

    def at(t: int) -> simpy.Event:
        ev = events.get(t)
        if ev is None:
            ev = events[t] = env.timeout(t - env.now)
            ev.callbacks.append(lambda _ev: events.pop(t))
        return ev

    def agent():
        for t in range(sim.t0_ns, sim.end_ns + 1, sim.h_ns):
            yield at(t)
            joined[0] += 1
            if joined[0] == n:
                joined[0] = 0
                step(t)

    for _ in range(n):
        env.process(agent())
    env.run()
    return x


def engine_final_states(sc: fd.Scenario) -> list[float]:
    sim = Simulation(sc)
    sim.run()
    return [sim.dynamics.value(i, to_ns(sc.time.end_time)) for i in range(sc.agents.n)]
