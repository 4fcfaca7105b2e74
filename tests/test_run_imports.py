"""The everyday command loads only what it needs: ``fwat-des run`` of Example 1 (explicit
graphs, no terminal) never imports networkx, dask, tqdm or matplotlib — its figures are
drawn by the helper it starts (``fwat_des.output.drawer``), which imports matplotlib while
the command runs. Checked in a fresh interpreter: sys.modules after the command returns."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

import fwat_des

ROOT = Path(fwat_des.__file__).resolve().parents[1]
EXAMPLE1 = ROOT / "scenarios" / "paper_example1.toml"
NEVER = ("networkx", "dask", "distributed", "tqdm", "matplotlib.pyplot")


def loaded_after_run(tmp_path, *extra: str) -> set[str]:
    """The top-level names in sys.modules after ``main(["run", EXAMPLE1, ...])``."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH")) if p)
    args = ["run", str(EXAMPLE1), "--out", str(tmp_path / "out"), *extra]
    code = (
        "import sys\n"
        "from fwat_des.cli import main\n"
        f"rc = main({args!r})\n"
        "print(rc, ' '.join(sorted(sys.modules)))\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
        check=False,
        stdin=subprocess.DEVNULL,
    )
    rc, _, names = proc.stdout.strip().splitlines()[-1].partition(" ")
    assert rc == "0", proc.stderr
    return set(names.split())


@pytest.mark.parametrize("figures", [True, False])
def test_a_run_of_example_1_imports_only_what_it_needs(tmp_path, figures):
    loaded = loaded_after_run(tmp_path, *([] if figures else ["--no-figures"]))
    assert not {m for m in NEVER if m in loaded}
    assert "matplotlib" not in loaded  # with figures too: the helper drew them
    assert {"numpy", "pandas", "simpy", "pyarrow"} <= loaded  # it did run and write Parquet
    drawn = {p.name for p in (tmp_path / "out").glob("*.png")}
    assert drawn == ({"states.png", "disagreement.png"} if figures else set())


@pytest.mark.parametrize(
    ("graph", "networkx"),
    [
        ({"generator": "random_regular", "d": 3, "seed": 1}, False),  # paired by fwat_des
        ({"generator": "erdos_renyi", "p": 0.4, "seed": 1}, False),  # drawn in numpy
        ({"generator": "random_geometric", "radius": 0.5, "seed": 1}, True),
    ],
)
def test_networkx_is_loaded_only_for_the_generators_it_runs(graph, networkx):
    scenario = {
        "time": {"tf": 1.0},
        "agents": {"n": 8, "x0": {"uniform": [0.0, 1.0]}},
        "protocol": {"law": "fwat", "eta": 3.0},
        "sampling": {"period": 0.01},
        "topology": {"graphs": {"g": graph}, "schedule": [[0.0, "g"]]},
    }
    code = (
        "import sys, fwat_des\n"
        "from fwat_des.model.graphs import build_graph\n"
        f"sc = fwat_des.load_scenario({scenario!r}, warn=False)\n"
        "edges = build_graph('g', sc.topology.graphs['g'], 8, seed=0)\n"
        "print(len(edges), 'networkx' in sys.modules)\n"
    )
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH")) if p)
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300
    )
    assert proc.returncode == 0, proc.stderr
    count, loaded = proc.stdout.split()
    assert int(count) > 0 and loaded == str(networkx)
