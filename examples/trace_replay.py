"""Replaying a measured network: ``scenarios/trace_replay.toml`` gives every link the delays
and lost flags of ``scenarios/traces/wifi_trace.csv``, message by message, on every engine.

    python examples/trace_replay.py            # runs it, prints the headline numbers
    fwat-des run scenarios/trace_replay.toml --out out/trace

The same scenario is run on the agents engine and on the scheduled network of the scalar
engine (what ``engine="auto"`` picks for six synchronous agents) with identical tables, and
the first messages of a link are shown to be the trace's first rows.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

import fwat_des as fd

ROOT = Path(__file__).resolve().parent.parent
SCENARIO = ROOT / "scenarios" / "trace_replay.toml"


def main() -> None:
    sc = fd.load_scenario(SCENARIO)
    trace = pd.read_csv(sc.network.delay.path)  # the path, stored absolute once loaded
    agents = fd.simulate(sc, engine="agents")
    scalar = fd.simulate(sc)  # auto: the scalar engine and its scheduled network
    same = agents.messages.equals(scalar.messages) and agents.states.equals(scalar.states)
    m = agents.messages
    link = m[(m["src"] == 0) & (m["dst"] == 1)].sort_values("seq").head(len(trace))
    lost = (link["status"] == "lost").to_numpy()
    kept = ~lost & ~np.isnan(link["arrives_at"].to_numpy())
    delays = (link["arrives_at"] - link["sent_at"]).to_numpy()[kept]
    replayed = np.array_equal(lost, trace["lost"].to_numpy(bool)[: len(link)]) and np.allclose(
        delays, trace["delay"].to_numpy()[: len(link)][kept], atol=1e-9
    )
    print(f"link 0 → 1 replays the trace's {len(trace)} rows (delays and losses): {replayed}")
    print(
        f"agents and scalar engines identical: {same}; {len(m)} messages, "
        f"{agents.metrics['messages_lost']} lost, {agents.metrics['messages_stale']} stale"
    )
    print(f"disagreement at tf: {agents.metrics['disagreement_at_tf']:.3g}")
    if not (same and replayed):
        raise SystemExit("the replay or the engines differ")


if __name__ == "__main__":
    main()
