"""A bank of link streams refilled two ways: a Generator per row, or the rows' PCG64 streams
stepped together in numpy (:class:`fwat_des.model.pcg.PCG64Rows`), the two timed alternately
in one run, for several numbers of rows (links). What ``PCG_ROWS_FROM`` is chosen from.

    python benchmarks/bench_pcg.py [values]          # values a row, default 300

Each bank is a U[0, 2 ms] delay bank of the block the engines give it, drawn 10 values a row
at a time until every row has had ``values`` (what a 300-sample run asks of it); medians of 7.
The two banks' values are checked equal.
"""

from __future__ import annotations

import statistics
import sys
import time

import numpy as np

import fwat_des.model.streams as streams
from fwat_des.engine.cohorts.banks import bank_block


def refill_seconds(rows: int, values: int, stepped: bool) -> tuple[float, np.ndarray]:
    """Seconds to draw ``values`` values for each of ``rows`` rows, and the last values."""
    saved = streams.PCG_ROWS_FROM
    streams.PCG_ROWS_FROM = 0 if stepped else 2**62
    try:
        ids = np.arange(rows)
        bank = streams.StreamBank(
            1,
            "delay",
            ids,
            lambda rng, out: rng.random(out=out),
            bank_block(rows, values),
            lambda v: 0.0 + 0.002 * v,
            uniform=True,
        )
        t = time.perf_counter()
        for _ in range(0, values, 10):
            last = bank.take_block(ids, 10)
        return time.perf_counter() - t, last
    finally:
        streams.PCG_ROWS_FROM = saved


def main(argv: list[str]) -> int:
    values = int(argv[0]) if argv else 300
    print(f"a bank's refills, {values} values a row; PCG_ROWS_FROM = {streams.PCG_ROWS_FROM}")
    for rows in (250, 500, 1000, 2000, 4000, 6000, 12000, 30000):
        gen, step = [], []
        for _ in range(7):
            g, a = refill_seconds(rows, values, stepped=False)
            s, b = refill_seconds(rows, values, stepped=True)
            assert a.tobytes() == b.tobytes(), "the two ways gave different values"
            gen.append(g)
            step.append(s)
        g, s = statistics.median(gen), statistics.median(step)
        print(
            f"{rows:6d} rows: generators {1e3 * g:7.1f} ms, stepped {1e3 * s:7.1f} ms, "
            f"stepped ÷ generators {s / g:.2f}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
