"""A floor for row P13: the least a per-message agent engine in plain Python does on P1.

    python benchmarks/message_floor.py [n] [samples]      # defaults: 1000, 300

Each agent is a SimPy process living P1's sample as the agents engine does (a sample event
and a phase-2 event shared by the instant's agents), and doing only what every per-message
engine must: sense its neighbours' states (s_i = Σ_j (x_j − x_i), added in order), send s_i
to each neighbour — the message's fate (a U[0, 2 ms] delay in ns, or lost with p = 0.1)
drawn ahead for the whole run, the message pushed on its receiver's heap of arrivals — then, in
phase 2, take every arrival due from its heap, keep the newest per link, and compute
``fwat``'s input from what it holds, ``u_i = g Σ_j (e^{s_i} − e^{s_j})`` with ``g =
min(η/(tf − t), cap)``, and step its state. Nothing else: no topology schedule, no link
models, outages, ``max_age`` or guards beyond the cap, no divergence checks, no log rows
and no tables — which is what the agents engine adds to it. It is written as tightly as
plain Python allows (locals, an agent's links by position, the fates one iterator, the cyclic
collector paused as the engines pause it), so that it is a floor: an earlier, looser version
of it (a helper call per event, nested fate lists, a dict per receiver, the collector on) was
1.45× slower.
"""

from __future__ import annotations

import math
import sys
import time
from heapq import heappop, heappush

import networkx as nx
import numpy as np
import simpy

from fwat_des.model.collector import paused_collector

H_NS = 1_000_000  # P1's sampling period, 1 ms
TF_S, ETA, CAP = 10.0, 1.0, 15.0  # P1's law: fwat with gain_cap


def message_floor_seconds(n: int, samples: int, degree: int = 6, seed: int = 1) -> float:
    """Seconds of ``samples`` samples of ``n`` agents on a random ``degree``-regular graph,
    with Python's cyclic collector paused as the engines pause it."""
    graph = nx.random_regular_graph(degree, n, seed=seed)
    nbrs = [sorted(graph.neighbors(i)) for i in range(n)]
    rng = np.random.default_rng(seed)
    x = rng.uniform(0.0, 1.0, n).tolist()
    # each agent's fates in the order it sends (sample by sample, neighbour by neighbour):
    # a delay in ns, or −1 for a lost message
    delays = rng.integers(0, 2_000_001, size=(n, samples * degree))
    lost = rng.random((n, samples * degree)) < 0.1
    fates = [np.where(lost[i], -1, delays[i]).tolist() for i in range(n)]
    env = simpy.Environment()
    samples_at: dict[int, simpy.Event] = {}  # the sample and phase-2 events of each instant
    phase2_at: dict[int, simpy.Event] = {}
    arrivals: list[list[tuple]] = [[] for _ in range(n)]  # per receiver, a heap by arrival

    def agent(i: int):
        mine, inbox = nbrs[i], arrivals[i]
        outboxes = [arrivals[j] for j in mine]
        slot = {j: q for q, j in enumerate(mine)}
        newest_sent, held = [-1] * degree, [None] * degree  # per link, the newest delivered
        my_fates, exp = iter(fates[i]), math.exp
        for k in range(samples):
            t = k * H_NS
            ev = samples_at.get(t)
            if ev is None:
                ev = samples_at[t] = env.timeout(t - env.now)
            yield ev
            xi = x[i]
            s = 0.0
            for j in mine:
                s += x[j] - xi
            for box in outboxes:
                fate = next(my_fates)
                if fate >= 0:
                    heappush(box, (t + fate, t, i, s))
            ev = phase2_at.get(t)
            if ev is None:
                ev = phase2_at[t] = env.timeout(t - env.now)
            yield ev
            while inbox and inbox[0][0] <= t:
                _, sent, j, sj = heappop(inbox)
                q = slot[j]
                if sent > newest_sent[q]:
                    newest_sent[q], held[q] = sent, sj
            es, total = exp(s), 0.0
            for sj in held:
                if sj is not None:
                    total += es - exp(sj)
            x[i] = xi + min(ETA / (TF_S - t / 1e9), CAP) * total * (H_NS / 1e9)

    for i in range(n):
        env.process(agent(i))
    with paused_collector():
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
