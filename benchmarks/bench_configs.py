"""Rows P9–P14: the configurations besides P1's (synchronous single integrators), each ÷ the
SimPy floor measured alternately in the same process.

    python benchmarks/bench_engine.py --only P9,P10,P11,P12,P13,P14

n = 1 000 agents, random 6-regular graph, delay U[0, 2 ms], Bernoulli loss 0.1, ``gain_cap``,
log every 10, messages off (P1's network), 300 samples per agent (100 in quick mode). Each
row runs what ``engine = "auto"`` picks for the configuration (named in the row), except P13,
which times the agents engine itself.
"""

from __future__ import annotations

import math
from typing import Any

import fwat_des as fd
from fwat_des.model.engines import choose_engine
from fwat_des.model.laws import make_law

N = 1000
FINITE = {"law": "finite-time", "k": 1.0, "alpha": 0.5}
FIXED = {"law": "fixed-time", "a": 1.0, "b": 0.5, "mu": 0.5, "nu": 1.5}
TARGETS = {"P9": 3.0, "P10": 3.0, "P11": 3.0, "P12": 4.0, "P13": 6.0, "P14": 3.0}


def _network(n: int, samples: int, h: float) -> dict[str, Any]:
    # tf well beyond the horizon: the laws in their benign regime (a short tf makes the first
    # samples overshoot and the run end `diverged` within a few samples)
    return {
        "seed": 1,
        "time": {"t0": 0.0, "tf": 10.0, "end": (samples - 1) * h},
        "sampling": {"period": h},
        "topology": {
            "graphs": {"g": {"generator": "random_regular", "d": 6, "seed": 1}},
            "schedule": [[0.0, "g"]],
        },
        "network": {
            "delay": {"model": "uniform", "low": 0.0, "high": 0.002},
            "loss": {"model": "bernoulli", "p": 0.1},
        },
        "log": {"every": 10, "messages": False},
    }


def single(n: int, samples: int, h: float = 1e-3, **over: Any) -> fd.Scenario:
    """P1's scenario (single integrators, fwat with gain_cap), with dotted overrides."""
    data = _network(n, samples, h) | {
        "agents": {"n": n, "x0": {"uniform": [0.0, 1.0]}},
        "protocol": {"law": "fwat", "eta": 1.0, "guard": {"gain_cap": 15.0}},
    }
    return fd.load_scenario(data, overrides=over, warn=False)


def double(n: int, samples: int, h: float = 1e-3, **over: Any) -> fd.Scenario:
    """Double integrators under fwat-double (tracking phase to t1 = 5 s, tf = 10 s)."""
    data = _network(n, samples, h) | {
        "agents": {
            "n": n,
            "dynamics": "double",
            # (a spread of 1 overflows e^{-e} within a few samples on a degree-6 graph)
            "x0": {"uniform": [0.0, 0.2]},
            "v0": {"uniform": [0.0, 0.1]},
        },
        "protocol": {
            "law": "fwat-double",
            "eta": 1.0,
            "eta2": 2.0,
            "t1": 5.0,
            "guard": {"gain_cap": 15.0},
        },
    }
    return fd.load_scenario(data, overrides=over, warn=False)


def formation(n: int, samples: int, h: float = 1e-3, **over: Any) -> fd.Scenario:
    """n unicycles forming a circle of radius 3 m (hands 0.1 m out), fwat-double on the hands."""
    ring = [
        [3.0 * math.cos(2 * math.pi * k / n), 3.0 * math.sin(2 * math.pi * k / n)] for k in range(n)
    ]
    data = _network(n, samples, h) | {
        "agents": {
            "n": n,
            "dynamics": "unicycle",
            "position0": {"uniform": [0.0, 3.0]},
            "heading0": [2 * math.pi * ((k * 0.618034) % 1.0) for k in range(n)],
            "hand_length": 0.1,
            "offsets": ring,
        },
        "protocol": {
            "law": "fwat-double",
            "eta": 1.0,
            "eta2": 2.0,
            "t1": 5.0,
            "guard": {"gain_cap": 15.0, "input_limit": 10.0},
        },
    }
    return fd.load_scenario(data, overrides=over, warn=False)


def configurations(samples: int) -> list[tuple[str, str, fd.Scenario, str]]:
    """(row, what, scenario, engine) for every row."""
    n, h = N, 1e-3
    return [
        (
            "P9",
            "single, fwat, offsets = random",
            single(n, samples, **{"sampling.offsets": "random"}),
            "auto",
        ),
        (
            "P10",
            "single, fwat, jitter = 0.1 h",
            single(n, samples, **{"sampling.jitter": 0.1 * h}),
            "auto",
        ),
        ("P11", "double, fwat-double, synchronous", double(n, samples), "auto"),
        (
            "P11",
            "double, fwat-double, offsets = random",
            double(n, samples, **{"sampling.offsets": "random"}),
            "auto",
        ),
        ("P12", "unicycle formation, fwat-double on the hands", formation(n, samples), "auto"),
        (
            "P12",
            "unicycle formation, offsets = random",
            formation(n, samples, **{"sampling.offsets": "random"}),
            "auto",
        ),
        ("P13", "the agents engine on P1", single(n, samples), "agents"),
        (
            "P14",
            "P1, sensing by messages",
            single(n, samples, **{"sensing.mode": "messages"}),
            "auto",
        ),
        ("P14", "P1, sensing noise 0.01", single(n, samples, **{"sensing.noise": 0.01}), "auto"),
        ("P14", "P1, max_age = 5 ms", single(n, samples, **{"network.max_age": 0.005}), "auto"),
        ("P14", "P1, finite-time law", single(n, samples, protocol=FINITE), "auto"),
        ("P14", "P1, fixed-time law", single(n, samples, protocol=FIXED), "auto"),
        # (their neighbours with unsynchronised clocks: P9's and P10's with these laws)
        (
            "P14",
            "P1, finite-time law, offsets = random",
            single(n, samples, protocol=FINITE, **{"sampling.offsets": "random"}),
            "auto",
        ),
        (
            "P14",
            "P1, fixed-time law, jitter = 0.1 h",
            single(n, samples, protocol=FIXED, **{"sampling.jitter": 0.1 * h}),
            "auto",
        ),
    ]


def bench_configs(samples: int, repeats: int, keys: set[str], row, paired, floor_seconds) -> list:
    """The rows in ``keys``, each its engine ÷ the floor (medians of ``repeats``)."""
    import time

    out = []
    for key, what, sc, engine in configurations(samples):
        if key not in keys:
            continue
        chosen = choose_engine(sc, make_law(sc.protocol, sc.time.tf), engine)  # (named in the row)

        def run(sc=sc, engine=engine) -> float:
            t = time.perf_counter()
            fd.simulate(sc, engine=engine)
            return time.perf_counter() - t

        e, f = paired(run, lambda: floor_seconds(N, samples), repeats)
        ratio, per = e / f, N * samples
        out.append(
            row(
                key,
                f"{what} ({chosen} engine) ÷ SimPy floor, n = {N}, {samples} samples",
                f"{ratio:.2f}× ({1e6 * e / per:.2f} vs {1e6 * f / per:.2f} µs/agent-sample)",
                f"≤ {TARGETS[key]:g}",
                ratio <= TARGETS[key],
            )
        )
        if key == "P13":
            out.append(_per_message_row(run, samples, repeats, row, paired))
            out.append(_user_law_row(samples, repeats, row, paired, floor_seconds))
    return out


def _user_law_row(samples: int, repeats: int, row, paired, floor_seconds):
    """P13-user: what a user's law with ``input`` alone (fwat's formula, registered for the
    row) runs on for P1 — the engine ``auto`` takes — ÷ the floor, for scale."""
    import time

    from fwat_des.model.laws import LAWS, FwAT

    class UserFwat(FwAT):  # its own input (FwAT's), so no vectorised form and no fused step
        name = "bench-user-fwat"

        def input(self, t_ns, s, rel, received):
            return super().input(t_ns, s, rel, received)

    n = N
    fd.register_law(UserFwat)
    try:
        sc = single(
            n, samples, protocol={"law": UserFwat.name, "eta": 1.0, "guard": {"gain_cap": 15.0}}
        )
        chosen = choose_engine(sc, make_law(sc.protocol, sc.time.tf), "auto")

        def run() -> float:
            t = time.perf_counter()
            fd.simulate(sc)
            return time.perf_counter() - t

        e, f = paired(run, lambda: floor_seconds(n, samples), repeats)
    finally:
        LAWS.unregister(UserFwat.name)
    per = n * samples
    return row(
        "P13-user",
        f"a user's law with input() alone (fwat's formula) on P1 ({chosen} engine) ÷ SimPy "
        f"floor, n = {n}",
        f"{e / f:.2f}× ({1e6 * e / per:.2f} vs {1e6 * f / per:.2f} µs/agent-sample)",
        "none (for scale)",
        True,
    )


def _per_message_row(run, samples: int, repeats: int, row, paired):
    """P13-msg: the agents engine ÷ the least a per-message engine in plain Python does on P1
    (message_floor.py), for scale: what its features cost over a bare per-message loop."""
    from message_floor import message_floor_seconds

    e, m = paired(run, lambda: message_floor_seconds(N, samples), repeats)
    per = N * samples
    return row(
        "P13-msg",
        f"the agents engine on P1 ÷ a bare per-message engine (message_floor.py), n = {N}",
        f"{e / m:.2f}× ({1e6 * e / per:.2f} vs {1e6 * m / per:.2f} µs/agent-sample)",
        "none (for scale)",
        True,
    )
