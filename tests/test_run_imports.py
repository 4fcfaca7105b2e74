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


def test_a_generated_graph_still_loads_networkx_when_it_needs_it():
    from fwat_des.model.graphs import build_graph

    spec = fwat_des.load_scenario(
        {
            "time": {"tf": 1.0},
            "agents": {"n": 8, "x0": {"uniform": [0.0, 1.0]}},
            "protocol": {"law": "fwat", "eta": 3.0},
            "sampling": {"period": 0.01},
            "topology": {
                "graphs": {"g": {"generator": "random_regular", "d": 3, "seed": 1}},
                "schedule": [[0.0, "g"]],
            },
        },
        warn=False,
    ).topology.graphs["g"]
    edges = build_graph("g", spec, 8, seed=0)
    assert len(edges) == 8 * 3 // 2 and all(i < j for i, j in edges)
