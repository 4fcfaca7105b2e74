"""Regression fingerprints: every shipped scenario × seeds 1, 2, 3 must reproduce the SHA-256
of its canonical tables stored in tests/fingerprints.csv (see tests/make_fingerprints.py).

After an intended change of the results, accept the new fingerprints with::

    python tests/make_fingerprints.py
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
_spec = importlib.util.spec_from_file_location("make_fingerprints", HERE / "make_fingerprints.py")
mf = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(mf)

ACCEPT = "python tests/make_fingerprints.py"
STORED = mf.read_csv()
CASES = [(r.scenario, int(r.seed)) for r in STORED.itertuples()]


def test_every_shipped_scenario_and_seed_has_a_fingerprint():
    expected = {(name, seed) for name in mf.scenario_files() for seed in mf.SEEDS}
    assert set(CASES) == expected, (
        f"tests/fingerprints.csv is out of date (missing {sorted(expected - set(CASES))}, "
        f"extra {sorted(set(CASES) - expected)}); regenerate with `{ACCEPT}`"
    )
    assert list(STORED.columns) == mf.COLUMNS


def test_canonical_text_is_exact():
    import fwat_des as fd

    sc = fd.load_scenario(mf.SCENARIOS / "paper_example1.toml", {"time.end": 0.01}, warn=False)
    text = mf.canonical_text(fd.simulate(sc))
    assert text.startswith("messages\n") and "\nevents\n" in text and "\nfinal\n" in text
    assert mf._f(-1e-13) == "0.0" and mf._f(float("nan")) == "nan"
    assert mf._f(0.1 + 0.2) == "0.3"


@pytest.mark.parametrize(("scenario", "seed"), CASES, ids=[f"{s}-seed{k}" for s, k in CASES])
def test_fingerprint(scenario, seed):
    row = STORED[(STORED.scenario == scenario) & (STORED.seed == str(seed))].iloc[0]
    assert json.loads(row.overrides) == mf.OVERRIDES.get(scenario, {}), (
        f"{scenario}: the overrides in tests/fingerprints.csv differ from make_fingerprints.py; "
        f"regenerate with `{ACCEPT}`"
    )
    got = mf.fingerprint(scenario, seed)
    if got != row.sha256:
        now = mf.versions()
        made = {k: row[k] for k in now}
        note = "" if now == made else f" (fingerprints made with {made}, running {now})"
        pytest.fail(
            f"fingerprint of scenarios/{scenario} with seed {seed} (overrides "
            f"{row.overrides}) changed: stored {row.sha256}, got {got}{note}. If the change of "
            f"results is intended, accept the new fingerprints with `{ACCEPT}`"
        )
