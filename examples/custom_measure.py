"""Your own sweep measure: a column of the runs table computed in each worker from the run's
Result — here the time the disagreement first falls below 1 % of its start — swept over
the Bernoulli loss rate with 2 worker processes.

    python examples/custom_measure.py
"""

from __future__ import annotations

import numpy as np

import fwat_des as fd


@fd.register_measure("time_to_1pct", columns=["time_to_1pct"])
def time_to_1pct(result: fd.Result) -> dict[str, float | None]:
    """The first logged time the disagreement max x − min x is ≤ 1 % of its value at t0."""
    spread = result.states.groupby("t")["x"].agg(lambda x: x.max() - x.min())
    below = spread.index[spread.to_numpy() <= 0.01 * spread.iloc[0]]
    return {"time_to_1pct": float(below[0]) if len(below) else None}


def main() -> None:
    sc = fd.load_scenario("scenarios/paper_example1.toml", {"log.every": 5}, warn=False)
    runs = fd.sweep(
        sc,
        {"loss_rate": [0.0, 0.3, 0.6]},
        repeats=2,
        workers=2,
        measures=["time_to_1pct"],
        progress=False,
    )
    table = runs.groupby("loss_rate")["time_to_1pct"].median()
    for rate, t in table.items():
        print(f"loss rate {rate:.1f}: disagreement under 1 % of its start at t = {t:.3f} s")
    assert np.all(np.isfinite(table.to_numpy()))


if __name__ == "__main__":
    main()
