"""A floor for row P13: the least a per-message agent engine in plain Python does on P1.

    python benchmarks/message_floor.py [n] [samples]      # defaults: 1000, 300

Each agent is a SimPy process living P1's sample as the agents engine does (a sample event
and a phase-2 event shared by the instant's agents), and doing only what every per-message
engine must: sense its neighbours' states (s_i = Σ_j (x_j − x_i), added in order), send s_i
to each neighbour — the message's fate (a U[0, 2 ms] delay in ns, or lost with p = 0.1)
drawn ahead in blocks, the message pushed on its receiver's heap of arrivals — then, in
phase 2, take every arrival due from its heap, keep the newest per link, and compute
``fwat``'s input from what it holds, ``u_i = g Σ_j (e^{s_i} − e^{s_j})`` with ``g =
min(η/(tf − t), cap)``, and step its state. Nothing else: no topology schedule, no link
models, outages, ``max_age`` or guards beyond the cap, no divergence checks, no log rows
and no tables — which is what the agents engine adds to it.
"""

from __future__ import annotations

import math
import sys
import time
from heapq import heappop, heappush

import networkx as nx
import numpy as np
import simpy

H_NS = 1_000_000  # P1's sampling period, 1 ms
TF_S, ETA, CAP = 10.0, 1.0, 15.0  # P1's law: fwat with gain_cap


def message_floor_seconds(n: int, samples: int, degree: int = 6, seed: int = 1) -> float:
    """Seconds of ``samples`` samples of ``n`` agents on a random ``degree``-regular graph."""
    graph = nx.random_regular_graph(degree, n, seed=seed)
    nbrs = [sorted(graph.neighbors(i)) for i in range(n)]
    rng = np.random.default_rng(seed)
    x = rng.uniform(0.0, 1.0, n).tolist()
    # each agent's fates, sample by sample and neighbour by neighbour: a delay in ns, or −1
    delays = rng.integers(0, 2_000_001, size=(n, samples, degree))
    lost = rng.random((n, samples, degree)) < 0.1
    fates = [np.where(lost[i], -1, delays[i]).tolist() for i in range(n)]
    env = simpy.Environment()
    shared: dict[tuple[int, int], simpy.Event] = {}

    def event(t: int, phase: int) -> simpy.Event:
        ev = shared.get((t, phase))
        if ev is None:
            ev = shared[(t, phase)] = env.timeout(t - env.now)
            ev.callbacks.append(lambda _ev, key=(t, phase): shared.__delitem__(key))
        return ev

    arrivals: list[list[tuple]] = [[] for _ in range(n)]
    held: list[dict[int, tuple[int, float]]] = [{} for _ in range(n)]

    def agent(i: int):
        mine, inbox, newest = nbrs[i], arrivals[i], held[i]
        for k in range(samples):
            t = k * H_NS
            yield event(t, 0)
            xi = x[i]
            s = 0.0
            for j in mine:
                s += x[j] - xi
            for j, fate in zip(mine, fates[i][k], strict=True):
                if fate >= 0:
                    heappush(arrivals[j], (t + fate, t, i, s))
            yield event(t, 1)
            while inbox and inbox[0][0] <= t:
                _, sent, j, sj = heappop(inbox)
                if sent > newest.get(j, (-1, 0.0))[0]:
                    newest[j] = (sent, sj)
            es, total = math.exp(s), 0.0
            for j in mine:
                got = newest.get(j)
                if got is not None:
                    total += es - math.exp(got[1])
            x[i] = xi + min(ETA / (TF_S - t / 1e9), CAP) * total * (H_NS / 1e9)

    for i in range(n):
        env.process(agent(i))
    start = time.perf_counter()
    env.run()
    return time.perf_counter() - start


def main(argv: list[str]) -> int:
    n = int(argv[0]) if argv else 1000
    samples = int(argv[1]) if len(argv) > 1 else 300
    seconds = message_floor_seconds(n, samples)
    per = 1e6 * seconds / (n * samples)
    print(f"n = {n}, {samples} samples: {seconds:.2f} s, {per:.2f} µs/agent-sample")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
