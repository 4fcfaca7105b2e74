"""The everyday command, whole: ``fwat-des run scenarios/paper_example1.toml --out DIR``, each
time in a fresh interpreter, against the same run with ``--no-figures`` and against a bare
``python -c "import ..."`` of the dependencies the run loads — the three measured alternately,
so that a machine that slows down slows all three.

    python benchmarks/bench_engine.py --only R1 [--quick]

(rows R1 and R1-imp of ``bench_engine.py``). Wall time is what one waits for; the CPU time of the
child (user + system) is printed beside it, steadier on a shared machine.
"""

from __future__ import annotations

import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "paper_example1.toml"
#: what ``fwat-des run`` of Example 1 imports besides fwat_des (the overlay needs
#: scipy.integrate, the figures matplotlib), for the bare-imports line
DEPENDENCIES = (
    "numpy, pandas, simpy, pydantic, tomli_w, pyarrow.parquet, scipy.integrate, "
    "matplotlib.figure, matplotlib.backends.backend_agg"
)
#: the target: the figures' share of the whole command
FIGURES_SHARE = 0.30


def timed(cmd: list[str]) -> tuple[float, float]:
    """Wall and CPU seconds (the child's user + system) of one command, which must succeed."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    subprocess.run(cmd, capture_output=True, check=True)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def commands(out: Path) -> dict[str, list[str]]:
    exe = Path(sys.executable).with_name("fwat-des")
    run = [str(exe)] if exe.exists() else [sys.executable, "-m", "fwat_des"]
    run += ["run", str(SCENARIO), "--out", str(out), "--overwrite"]
    return {
        "run": run,
        "no-figures": [*run, "--no-figures"],
        "imports": [sys.executable, "-c", f"import {DEPENDENCIES}"],
    }


def measure(repeats: int) -> dict[str, tuple[float, float]]:
    """Median (wall, CPU) seconds of each command, measured alternately after a warm-up."""
    with tempfile.TemporaryDirectory() as tmp:
        cmds = commands(Path(tmp) / "out")
        for cmd in cmds.values():  # warm-up: the file system cache, .pyc files
            timed(cmd)
        samples: dict[str, list[tuple[float, float]]] = {k: [] for k in cmds}
        for _ in range(repeats):
            for key, cmd in cmds.items():
                samples[key].append(timed(cmd))
    return {
        k: (statistics.median(w for w, _ in v), statistics.median(c for _, c in v))
        for k, v in samples.items()
    }


def rows(repeats: int, row) -> list[dict]:
    """The benchmark's R1 rows (``row`` builds one, as in bench_engine.py)."""
    m = measure(repeats)
    (run_w, run_c), (bare_w, bare_c), (imp_w, imp_c) = m["run"], m["no-figures"], m["imports"]
    share_w, share_c = (run_w - bare_w) / run_w, (run_c - bare_c) / run_c
    return [
        row(
            "R1",
            "fwat-des run Example 1, whole command (fresh interpreter): figures' share",
            f"{share_w:.0%} (run {run_w:.2f} s, --no-figures {bare_w:.2f} s; "
            f"CPU {share_c:.0%}: {run_c:.2f} vs {bare_c:.2f} s)",
            f"≤ {FIGURES_SHARE:.0%}",
            share_w <= FIGURES_SHARE,
        ),
        row(
            "R1-imp",
            "the same ÷ a bare import of its dependencies; --no-figures ÷ that import",
            f"{run_w / imp_w:.2f}×, {bare_w / imp_w:.2f}× (imports {imp_w:.2f} s, "
            f"CPU {imp_c:.2f} s)",
            "none (for scale)",
            True,
        ),
    ]
