"""Write tests/fingerprints.csv: a SHA-256 per shipped scenario × seed of its canonical tables.

Run from the repository root after an intended change of the simulation's results::

    python tests/make_fingerprints.py

Each fingerprint hashes, in this order, the message table (src, dst, seq, sent_at,
arrives_at rounded to 1e-12 s, status), the events table (t, kind, detail) and the states at
the last logged time (every column, values formatted with ``repr``). Runs are kept short
(≈ 1 s each): a scenario whose full horizon is expensive is run with the overrides listed in
``OVERRIDES`` (a shorter tf/end, and t1 for fwat-double), recorded in the CSV's
``overrides`` column.
"""

from __future__ import annotations

import csv
import hashlib
import json
import platform
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import simpy

import fwat_des as fd

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = ROOT / "scenarios"
CSV_PATH = Path(__file__).resolve().parent / "fingerprints.csv"
SEEDS = (1, 2, 3)
COLUMNS = ["scenario", "seed", "overrides", "sha256", "numpy", "simpy", "python"]

_SECOND_ORDER_SHORT = {"time.tf": 1.5, "time.end": 1.6, "protocol.t1": 0.75}
#: Per scenario file, the overrides that keep a run ≈ 1 s (the file's own settings otherwise).
OVERRIDES: dict[str, dict[str, Any]] = {
    "paper_example1.toml": {},
    "pal_vs_fwat.toml": {"time.tf": 1.0, "time.end": 1.1},
    "paper_example2.toml": _SECOND_ORDER_SHORT,
    "paper_example2_realistic.toml": _SECOND_ORDER_SHORT,
    "paper_formation.toml": _SECOND_ORDER_SHORT,
    "paper_formation_realistic.toml": _SECOND_ORDER_SHORT,
}


def _f(x: Any) -> str:
    """repr of a float rounded to 1e-12 (−0.0 written as 0.0)."""
    v = float(x)
    if v != v:
        return "nan"
    return repr(round(v, 12) + 0.0)


def canonical_text(res: fd.Result) -> str:
    """The canonical text the fingerprint hashes (see the module docstring)."""
    m = res.messages
    lines = ["messages"]
    cols = [m[c].tolist() for c in ("src", "dst", "seq", "sent_at", "arrives_at")]
    status = m["status"].astype(str).tolist()
    for src, dst, seq, sent, arr, st in zip(*cols, status, strict=True):
        lines.append(f"{int(src)},{int(dst)},{int(seq)},{_f(sent)},{_f(arr)},{st}")
    lines.append("events")
    for t, kind, detail in res.events[["t", "kind", "detail"]].itertuples(index=False):
        lines.append(f"{float(t)!r},{kind!s},{detail!s}")
    lines.append("final")
    s = res.states
    last = s[s["t"] == s["t"].max()]
    lines.append(",".join(s.columns))
    for row in last.itertuples(index=False):
        lines.append(",".join(repr(v.item() if hasattr(v, "item") else v) for v in row))
    return "\n".join(lines) + "\n"


def fingerprint(scenario_file: str, seed: int) -> str:
    """SHA-256 of the canonical tables of one shipped scenario run with ``seed``."""
    overrides = {**OVERRIDES.get(scenario_file, {}), "seed": seed}
    sc = fd.load_scenario(SCENARIOS / scenario_file, overrides=overrides, warn=False)
    res = fd.simulate(sc)
    return hashlib.sha256(canonical_text(res).encode()).hexdigest()


def versions() -> dict[str, str]:
    return {
        "numpy": np.__version__,
        "simpy": simpy.__version__,
        "python": platform.python_version(),
    }


def scenario_files() -> list[str]:
    return sorted(p.name for p in SCENARIOS.glob("*.toml"))


def rows() -> list[dict[str, str]]:
    out = []
    for name in scenario_files():
        for seed in SEEDS:
            out.append(
                {
                    "scenario": name,
                    "seed": str(seed),
                    "overrides": json.dumps(OVERRIDES.get(name, {}), sort_keys=True),
                    "sha256": fingerprint(name, seed),
                    **versions(),
                }
            )
    return out


def read_csv(path: Path = CSV_PATH) -> pd.DataFrame:
    return pd.read_csv(path, dtype=str, keep_default_na=False)


def main() -> int:
    data = rows()
    with CSV_PATH.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS)
        w.writeheader()
        w.writerows(data)
    print(f"wrote {len(data)} fingerprints to {CSV_PATH}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
