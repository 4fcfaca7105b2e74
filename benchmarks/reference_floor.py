"""The floor of row P6′: the sampled reference's arithmetic on P1's graph, alone.

    python benchmarks/reference_floor.py [n] [samples]      # defaults: 1000, 4000

Per sample, what ``reference.sampled`` must compute for the ``fwat`` law with ``gain_cap``:
``y = e^{−Lx}`` (one sparse product, one exponential), ``u = g·L y`` (a second product),
``x += u·h`` — with the same SciPy CSR kernel the reference calls, on preallocated arrays.
Nothing else: no divergence checks, no topology look-ups, no log rows, no table.
"""

from __future__ import annotations

import sys
import time

import numpy as np
from bench_engine import p1_scenario

from fwat_des.reference.operators import operators_of
from fwat_des.scenario.derived import initial_states_of, topology_of


def floor_seconds(sc, samples: int) -> float:
    """Seconds of ``samples`` bare steps on the scenario's (first) graph."""
    from scipy.sparse._sparsetools import csr_matvec

    topo = topology_of(sc)
    n = sc.agents.n
    L = operators_of(topo.edges_of_segment(0), n).L
    indptr, indices, data, minus = L.indptr, L.indices, L.data, -L.data
    x = np.array(initial_states_of(sc)["x"], dtype=float)
    y, u, step = np.empty(n), np.empty(n), np.empty(n)
    h = sc.sampling.period
    tf, t0, cap, c = sc.time.tf, sc.time.t0, sc.protocol.guard.gain_cap, sc.protocol.eta
    t = time.perf_counter()
    for k in range(samples):
        y.fill(0.0)
        csr_matvec(n, n, indptr, indices, minus, x, y)  # −Lx
        np.exp(y, out=y)
        u.fill(0.0)
        csr_matvec(n, n, indptr, indices, data, y, u)  # L e^{−Lx}
        u *= min(c / (tf - (t0 + k * h)), cap)
        x += np.multiply(u, h, out=step)
    return time.perf_counter() - t


def main(argv: list[str]) -> int:
    n = int(argv[0]) if argv else 1000
    samples = int(argv[1]) if len(argv) > 1 else 4000
    sc = p1_scenario(n, samples, messages=False)
    best = min(floor_seconds(sc, samples) for _ in range(3))
    print(f"n = {n}, {samples} samples: {best:.3f} s, {1e6 * best / samples:.1f} µs per sample")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
