"""Valid inputs that are surely not meant are warned of, by the loader and on the command
line, and the shipped scenarios have none."""

from __future__ import annotations

import warnings
from pathlib import Path

import pytest

import fwat_des as fd
from fwat_des.cli import main
from fwat_des.scenario.suspicious import suspicious_inputs

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE1 = str(ROOT / "scenarios" / "paper_example1.toml")


def warnings_of(overrides) -> list[str]:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", fd.ScenarioWarning)
        fd.load_scenario(EXAMPLE1, overrides)
    return [str(w.message) for w in caught if issubclass(w.category, fd.ScenarioWarning)]


def test_an_end_before_tf_is_warned_of():
    (text,) = [w for w in warnings_of({"time.end": 3.5}) if w.startswith("time.end")]
    assert "before tf = 4" in text and "disagreement_at_tf" in text


def test_a_link_override_on_a_pair_that_is_never_an_edge_is_warned_of():
    links = [
        {"src": 1, "dst": 2, "loss": {"model": "bernoulli", "p": 0.5}},  # an edge of G1, G2
        {"src": 2, "dst": 0, "loss": {"model": "bernoulli", "p": 0.5}},  # in no graph
    ]
    found = [w for w in warnings_of({"network.links": links}) if w.startswith("network.links")]
    assert found == [
        "network.links.1: agents 2 → 0 are neighbours in no graph of the schedule: the "
        "override changes nothing"
    ]


@pytest.mark.parametrize("path", sorted((ROOT / "scenarios").glob("*.toml")), ids=lambda p: p.stem)
def test_the_shipped_scenarios_have_nothing_suspicious(path):
    assert suspicious_inputs(fd.load_scenario(path, warn=False)) == []


def test_run_and_check_print_them(tmp_path, capsys):
    assert main(["check", EXAMPLE1, "--set", "time.end=3.5"]) == 0
    assert "warning: time.end: 3.5 is before tf = 4" in capsys.readouterr().err
    out = tmp_path / "r"
    args = ["run", EXAMPLE1, "--set", "time.end=3.5", "--out", str(out), "--no-figures"]
    assert main(args) == 0
    assert "warning: time.end: 3.5 is before tf = 4" in capsys.readouterr().err
