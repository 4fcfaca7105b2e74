"""Your own protocol: a saturated linear law, u_i = k · sat(s_i), registered once and run by
every engine that can, checked against a lock-step written here in numpy, and swept
against the paper's law.

    python examples/saturated_law.py            # runs it, prints the headline numbers
    fwat-des run scenarios/paper_example1.toml --plugin examples/saturated_law.py \\
        --set protocol.law=saturated --set protocol.limit=0.5 --out out/saturated

Importing this file (``--plugin``, ``plugins = [...]`` in a scenario or study, or an entry
point of an installed package) registers the law; the demonstration runs only as a script.
"""

from __future__ import annotations

import numpy as np
from pydantic import Field

import fwat_des as fd


@fd.register_law
class Saturated(fd.Law):
    """u_i = k · sat(s_i), sat(y) = max(−limit, min(limit, y)): linear consensus whose
    actuators saturate. No prescribed time: it acts for all t."""

    name = "saturated"
    prescribed_time = False

    class Params(fd.LawParams):
        k: float = Field(1.0, gt=0)
        limit: float = Field(gt=0)

    def input(self, t_ns, s, rel, received):
        limit = self.params.limit
        return self.params.k * max(-limit, min(limit, s))

    def matrix(self, t_ns, x, L):
        # the same law for all agents at once (for fwat_des.reference.sampled): s = −L x
        return self.params.k * np.clip(-(L @ x), -self.params.limit, self.params.limit)


def lock_step(sc: fd.Scenario) -> np.ndarray:
    """The law's own lock-step on the ideal network, in numpy: x ← x + h·k·sat(−Lx)."""
    import networkx as nx

    from fwat_des.scenario.initial import initial_states

    n, p = sc.agents.n, sc.protocol
    L = nx.laplacian_matrix(nx.cycle_graph(n), nodelist=range(n)).toarray().astype(float)
    x = np.array(initial_states(sc)["x"], dtype=float)
    h = sc.sampling.period
    steps = round((sc.time.end_time - sc.time.t0) / h)
    for _ in range(steps):
        x = x + h * p.k * np.clip(-(L @ x), -p.limit, p.limit)
    return x


def scenario(n: int, spread: float = 10.0) -> fd.Scenario:
    return fd.load_scenario(
        "scenarios/paper_example1.toml",
        {
            "agents.n": n,
            "agents.x0": {"uniform": [0.0, spread]},
            "protocol": {"law": "saturated", "k": 2.0, "limit": 0.5, "eta": 3.0},
            "topology": {"graphs": {"ring": {"generator": "cycle"}}, "schedule": [[0.0, "ring"]]},
            "time": {"t0": 0.0, "tf": 1.0, "end": 1.0},
            "log": {"every": 1000},
        },
        warn=False,
    )


def main() -> None:
    for n in (4, 64):
        sc = scenario(n)
        res = fd.simulate(sc)  # auto: the scalar engine (the law has no vectorised inputs)
        u_max = res.states["u"].abs().max()
        x_end = res.states[res.states["t"] == res.states["t"].max()]["x"].to_numpy()
        gap = np.max(np.abs(x_end - lock_step(sc))) / np.max(np.abs(x_end))
        print(
            f"n = {n}: max |u| = {u_max:.3g} (limit · k = 1), relative gap to own lock-step "
            f"{gap:.2g}"
        )
    try:
        fd.simulate(scenario(64), engine="vector")
    except ValueError as exc:
        print(f"engine='vector' refused: {exc}")
    # against the paper's law (which needs its own eta; the saturated law ignores it)
    runs = fd.sweep(
        scenario(16, spread=1.0),
        {"protocol.law": ["saturated", "fwat"]},
        repeats=1,
        workers=2,
        progress=False,
    )
    print(
        runs[["protocol.law", "status", "max_abs_input", "disagreement_at_tf"]].to_string(
            index=False
        )
    )


if __name__ == "__main__":
    main()
