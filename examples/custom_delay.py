"""Your own network model: a shifted Pareto delay (a fixed propagation time plus a heavy
tail), written against the public API only, registered once, checked by the conformance
suite, and run on the agents engine and on the vector engine's network with identical
messages tables.

    python examples/custom_delay.py            # runs it, prints the headline numbers
    fwat-des run scenarios/paper_example1.toml --plugin examples/custom_delay.py \\
        --set 'network.delay={model="shifted_pareto", shift=5e-4, b=2.5, scale=1e-3}' \\
        --out out/pareto

Importing this file (``--plugin``, ``plugins = [...]`` in a scenario or study, or an entry
point in the group ``fwat_des.delays`` of an installed package) registers the model; the
demonstration runs only as a script.
"""

from __future__ import annotations

import numpy as np
from pydantic import Field

import fwat_des as fd


@fd.register_delay_model
class ShiftedPareto(fd.DelayModel):
    """delay = shift + scale · Lomax(b): at least ``shift`` seconds, a tail P(d > t) ~ t^−b.
    Its mean is shift + scale / (b − 1) for b > 1."""

    name = "shifted_pareto"

    class Params(fd.ModelParams):
        shift: float = Field(0.0, ge=0)
        b: float = Field(gt=0)
        scale: float = Field(gt=0)

    def draw(self, rng, size):
        # rng is this link's own stream: reproducible, and independent of every other link
        return self.params.shift + self.params.scale * rng.pareto(self.params.b, size)


PARETO = {"model": "shifted_pareto", "shift": 5e-4, "b": 2.5, "scale": 1e-3}


def scenario(offsets: str = "zero", tf: float = 0.5) -> fd.Scenario:
    """16 agents on a 4-regular graph (λ2 = 1.39: η = 1 is above the bound 1/λ2² = 0.52;
    a synchronous run with n ≥ 16, so engine="auto" picks the vector engine), fwat with a
    gain cap, 5 % Bernoulli loss, the shifted Pareto delay."""
    return fd.load_scenario(
        {
            "seed": 1,
            "time": {"tf": tf, "end": tf + 0.05},
            "agents": {"n": 16, "x0": {"uniform": [0.0, 1.0]}},
            "protocol": {"law": "fwat", "eta": 1.0, "guard": {"gain_cap": 50.0}},
            "sampling": {"period": 1e-3, "offsets": offsets},
            "topology": {
                "graphs": {"g": {"generator": "random_regular", "d": 4, "seed": 1}},
                "schedule": [[0.0, "g"]],
            },
            "network": {"delay": PARETO, "loss": {"model": "bernoulli", "p": 0.05}},
            "log": {"every": 50},
        },
        warn=False,
    )


def main() -> None:
    from fwat_des.testing import check_delay_model

    check_delay_model(ShiftedPareto, shift=5e-4, b=2.5, scale=1e-3)
    print("check_delay_model: every property holds")
    sc = scenario()
    agents = fd.simulate(sc, engine="agents")
    vector = fd.simulate(sc, engine="vector")
    same = agents.messages.equals(vector.messages) and agents.states.equals(vector.states)
    m = agents.messages
    arrived = m[m["status"].isin(["delivered", "stale"])]
    delays = (arrived["arrives_at"] - arrived["sent_at"]).to_numpy()
    mean = PARETO["shift"] + PARETO["scale"] / (PARETO["b"] - 1)
    print(
        f"agents and vector engines identical: {same}; {len(m)} messages, mean delay "
        f"{delays.mean() * 1e3:.3f} ms (model {mean * 1e3:.3f} ms), longest "
        f"{delays.max() * 1e3:.1f} ms, {np.mean(m['status'] == 'stale'):.1%} stale"
    )
    print(f"disagreement at tf: {agents.metrics['disagreement_at_tf']:.3g}")
    if not same:
        raise SystemExit("the engines differ")
    # random offsets: the vector engine's partial cohorts (slow at this size: a short run)
    cohorts = scenario("random", tf=0.1)
    if not fd.simulate(cohorts, engine="agents").messages.equals(
        fd.simulate(cohorts, engine="vector").messages
    ):
        raise SystemExit("the engines differ with random offsets")
    print("random offsets: agents and vector engines identical: True")


if __name__ == "__main__":
    main()
