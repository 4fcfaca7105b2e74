"""Determinism: the same seed gives identical tables in separate processes
whatever PYTHONHASHSEED is, and unrelated additions (a link override on a link that never
carries a message, an extra isolated agent) leave every other agent's tables unchanged."""

from __future__ import annotations

import copy
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pandas as pd
import pytest
from pandas.testing import assert_frame_equal

import fwat_des as fd

RING4 = [[0, 1], [1, 2], [2, 3], [3, 0]]

#: Everything random at once: delays, loss, clock offsets, jitter, sensing noise, x0.
NOISY: dict = {
    "seed": 11,
    "time": {"t0": 0.0, "tf": 0.5, "end": 0.6},
    "agents": {"n": 4, "x0": {"uniform": [0.0, 1.0]}},
    "protocol": {"law": "fwat", "eta": 2.0},
    "sampling": {"period": 2e-3, "offsets": "random", "jitter": 2e-4},
    "sensing": {"noise": 1e-3},
    "topology": {"graphs": {"g": {"edges": RING4}}, "schedule": [[0.0, "g"]]},
    "network": {
        "delay": {"model": "exponential", "mean": 1e-3},
        "loss": {"model": "gilbert_elliott", "p_gb": 0.1, "p_bg": 0.5},
    },
}

CHILD = textwrap.dedent(
    """
    import json, sys
    import fwat_des as fd
    sc = fd.load_scenario(json.loads(sys.argv[1]), warn=False)
    res = fd.simulate(sc)
    out = sys.argv[2]
    res.states.to_parquet(out + "/states.parquet")
    res.messages.to_parquet(out + "/messages.parquet")
    res.events.to_parquet(out + "/events.parquet")
    """
)


def _run_child(tmp: Path, hashseed: str) -> dict[str, pd.DataFrame]:
    import json

    tmp.mkdir()
    env = {**os.environ, "PYTHONHASHSEED": hashseed}
    subprocess.run(
        [sys.executable, "-c", CHILD, json.dumps(NOISY), str(tmp)],
        check=True,
        env=env,
        timeout=120,
    )
    return {k: pd.read_parquet(tmp / f"{k}.parquet") for k in ("states", "messages", "events")}


def test_same_seed_same_tables_across_processes(tmp_path):
    a = _run_child(tmp_path / "a", "0")
    b = _run_child(tmp_path / "b", "12345")
    assert len(a["messages"]) > 0
    statuses = set(a["messages"].status.astype(str))
    assert {"delivered", "lost"} <= statuses
    for k in a:
        assert_frame_equal(a[k], b[k], check_exact=True)
    # and the in-process run agrees with both
    res = fd.simulate(fd.load_scenario(NOISY, warn=False))
    assert_frame_equal(res.states, a["states"], check_exact=True)
    assert_frame_equal(
        res.messages.reset_index(drop=True), a["messages"], check_exact=True, check_dtype=False
    )


def _run(d: dict) -> fd.Result:
    return fd.simulate(fd.load_scenario(d, warn=False))


@pytest.fixture(scope="module")
def base_run() -> fd.Result:
    return _run(NOISY)


def test_unrelated_link_override_changes_nothing(base_run):
    d = copy.deepcopy(NOISY)
    # 0 → 2 is not an edge of the ring: the link never carries a message
    d["network"]["links"] = [
        {"src": 0, "dst": 2, "loss": {"model": "bernoulli", "p": 0.9}},
        {"src": 2, "dst": 0, "delay": {"model": "constant", "value": 0.05}},
    ]
    res = _run(d)
    assert_frame_equal(res.states, base_run.states, check_exact=True)
    assert_frame_equal(res.messages, base_run.messages, check_exact=True)
    assert_frame_equal(res.events, base_run.events, check_exact=True)


def test_extra_isolated_agent_changes_nothing_for_the_others(base_run):
    d = copy.deepcopy(NOISY)
    d["agents"]["n"] = 5  # agent 4 has no edge
    res = _run(d)
    states = res.states[res.states.agent < 4].reset_index(drop=True)
    assert_frame_equal(states, base_run.states.reset_index(drop=True), check_exact=True)
    msgs = res.messages
    assert not ((msgs.src == 4) | (msgs.dst == 4)).any()
    assert_frame_equal(
        msgs.reset_index(drop=True), base_run.messages.reset_index(drop=True), check_exact=True
    )
    # the isolated agent never moves
    x4 = res.states[res.states.agent == 4].x
    assert (x4 == x4.iloc[0]).all()
