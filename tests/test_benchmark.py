"""The benchmark runs and prints its table (no timing is asserted: speed is measured in
benchmarks/, not in tests)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_engine.py"


def _run(tmp_path, *args):
    out = tmp_path / "bench.json"
    proc = subprocess.run(
        [sys.executable, str(BENCH), "--quick", "--json", str(out), *args],
        capture_output=True,
        text=True,
        check=True,
        timeout=600,
    )
    return proc.stdout, json.loads(out.read_text())


def test_quick_benchmark_rows_print_a_table(tmp_path):
    stdout, data = _run(tmp_path, "--only", "P4,P6',P8")  # P6' asks for row P6′
    ids = [r["id"] for r in data["rows"]]
    assert ids == ["P4", "P4-ref", "P6′", "P8"]
    for r in data["rows"]:
        assert {"measure", "figure", "target", "pass"} <= set(r)
        assert r["id"] in stdout and r["target"] in stdout


@pytest.mark.slow
def test_quick_benchmark_every_row(tmp_path):
    _stdout, data = _run(tmp_path)
    ids = {r["id"] for r in data["rows"]}
    assert {"P1", "P2", "P2-mem", "P3′", "P4", "P5", "P6′", "P7", "P8", "R1", "R1-imp"} <= ids
    assert {"S1", "S2", "S4", "S5"} <= ids  # the scale rows (benchmarks/bench_scale.py)
    configs = {"P9", "P10", "P11", "P12", "P13", "P13-msg", "P13-user", "P14"}
    assert configs <= ids  # (bench_configs.py)


def test_the_configuration_rows_run_the_engines_they_name(monkeypatch):
    """Each row of benchmarks/bench_configs.py is a valid scenario of its configuration, and
    ``auto`` (or P13's agents engine) runs it on the engine the row's text names."""
    monkeypatch.syspath_prepend(str(BENCH.parent))
    from bench_configs import TARGETS, configurations

    from fwat_des.model.engines import choose_engine
    from fwat_des.model.laws import make_law

    rows = configurations(samples=5)
    assert {key for key, *_ in rows} == set(TARGETS)
    engines = {
        what: choose_engine(sc, make_law(sc.protocol, sc.time.tf), engine)
        for _key, what, sc, engine in rows
    }
    assert engines["double, fwat-double, synchronous"] == "vector"
    assert engines["unicycle formation, fwat-double on the hands"] == "vector"
    assert engines["the agents engine on P1"] == "agents"
    assert engines["single, fwat, offsets = random"] == "vector"  # (its windows)
    assert engines["single, fwat, jitter = 0.1 h"] == "vector"
    assert engines["double, fwat-double, offsets = random"] == "vector"
    assert engines["unicycle formation, offsets = random"] == "vector"
    assert engines["P1, finite-time law"] == "vector"
    assert engines["P1, fixed-time law"] == "vector"
    assert engines["P1, finite-time law, offsets = random"] == "vector"  # (its windows)
    assert engines["P1, fixed-time law, jitter = 0.1 h"] == "vector"
    for _key, _what, sc, _engine in rows:
        assert sc.agents.n == 1000 and sc.log.messages is False


@pytest.mark.slow
def test_the_scale_rows_print_their_ratios(tmp_path):
    stdout, data = _run(tmp_path, "--only", "S1,S5")
    assert [r["id"] for r in data["rows"]] == ["S1", "S5"]
    assert "floor" in data["rows"][0]["figure"] and "vs" in data["rows"][1]["figure"]


@pytest.mark.slow
def test_the_whole_command_row_prints_its_ratios(tmp_path):
    stdout, data = _run(tmp_path, "--only", "R1")
    assert [r["id"] for r in data["rows"]] == ["R1", "R1-imp"]
    share, ratios = data["rows"][0]["figure"], data["rows"][1]["figure"]
    assert "%" in share and "--no-figures" in share and share.split()[0] in stdout
    assert ratios.count("×") == 2 and "imports" in ratios
