"""For scale, beside P3: the plain-Python arithmetic of the fwat law on P3's network, alone.

    python benchmarks/arithmetic_floor.py [n] [samples]      # defaults: 10, 20000

At each instant: every agent's state (x + u·h), its relative sum s_i over its neighbours, e^s_i,
then its input g·Σ_j (e^s_i − e^s_j) and the commit — no SimPy, no messages, no delays or
losses, no guards, no checks, no logging. Any pass in Python that computes these numbers costs at
least this much per agent-sample; P3's n = 10 runs on the same graph (``p1_scenario``).
"""

from __future__ import annotations

import math
import sys
import time

from bench_engine import p1_scenario

from fwat_des.model.graphs import Topology
from fwat_des.scenario.initial import initial_states


def arithmetic_us(n: int, samples: int) -> float:
    sc = p1_scenario(n, samples, messages=False)
    adj = Topology(sc).neighbours(0)
    x = [float(v) for v in initial_states(sc)["x"]]
    u = [0.0] * n
    h, g = sc.sampling.period, sc.protocol.eta / sc.time.tf
    t = time.perf_counter()
    for _ in range(samples):
        xt = [x[j] + u[j] * h for j in range(n)]
        es = []
        for i in range(n):
            xi, s = xt[i], 0.0
            for j in adj[i]:
                s += xt[j] - xi
            es.append(math.exp(s))
        for i in range(n):
            e, total = es[i], 0.0
            for j in adj[i]:
                total += e - es[j]
            x[i] = xt[i]
            u[i] = g * total
    return 1e6 * (time.perf_counter() - t) / (n * samples)


def main(argv: list[str]) -> int:
    n = int(argv[0]) if argv else 10
    samples = int(argv[1]) if len(argv) > 1 else 20000
    best = min(arithmetic_us(n, samples) for _ in range(3))
    print(f"fwat arithmetic alone, n = {n}, 6-regular: {best:.2f} µs per agent-sample")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
