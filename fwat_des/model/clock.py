"""The integer clock: simulation time is kept in integer nanoseconds, never accumulated floats.

Every instant the engine schedules (samples, switches, arrivals, log rows) is an integer
number of nanoseconds since the epoch t = 0. Seconds are derived from it only where a float is
needed (a law's gain, a held input's integration), by one correctly rounded division, so that
"t ≥ tf" is decided exactly and ``tf − t`` is never a tiny float residue.
"""

from __future__ import annotations

NS_PER_S = 1_000_000_000


def to_ns(t: float) -> int:
    """Seconds → integer nanoseconds (rounded to the nearest)."""
    return round(t * NS_PER_S)


def to_s(t_ns: int) -> float:
    """Integer nanoseconds → seconds (a single correctly rounded division)."""
    return t_ns / NS_PER_S


def log_times_ns(t0: float, tf: float, end: float, period: float, every: int) -> list[int]:
    """The log grid: ``t0 + k·every·period`` up to ``end``, plus rows at exactly tf and end.

    tf is included only if it lies in ``[t0, end]``.
    """
    t0_ns, tf_ns, end_ns = to_ns(t0), to_ns(tf), to_ns(end)
    step = to_ns(period) * every
    times = set(range(t0_ns, end_ns + 1, step))
    times.add(end_ns)
    if t0_ns <= tf_ns <= end_ns:
        times.add(tf_ns)
    return sorted(times)
