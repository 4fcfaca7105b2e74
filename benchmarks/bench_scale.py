"""Scale rows of the engine benchmark (S1, S2, S4, S5): set-up, memory and ``check`` at 10⁵
agents, and a sweep's overhead over its runs; S3, 10⁶ agents, only with ``--huge`` (about 17
minutes and 6 GB: not in CI, not in the default run). Run through ``bench_engine.py``
(``--only S1,S2``, ``--huge``) or alone::

    python benchmarks/bench_scale.py [--quick] [--only S1,S5] [--huge]

Each ratio is measured in one run, its parts side by side (this machine is shared): the SimPy
floor at the same n is timed in the same process as the set-up it is compared with. Memory
is measured in a fresh interpreter (its peak RSS, less the same interpreter's after imports).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))

from bench_engine import p1_scenario, row  # noqa: E402

import fwat_des as fd  # noqa: E402

#: what every measuring interpreter starts with: the run's API, the P1 scenario, and its own
#: peak RSS (VmHWM: ru_maxrss of a child can carry the parent's peak over its exec on Linux —
#: after S1, 1 GB that the child never had)
CHILD_PREAMBLE = """
import json, sys, time
sys.path.insert(0, "benchmarks")
import fwat_des as fd
from bench_engine import floor_seconds, p1_scenario

def peak_rss():
    status = open("/proc/self/status").read()
    return int(status.split("VmHWM:")[1].split()[0]) * 1024
"""


def _child(code: str) -> dict:
    """Run :data:`CHILD_PREAMBLE` and ``code`` in a fresh interpreter; it prints one JSON
    object last."""
    proc = subprocess.run(
        [sys.executable, "-c", CHILD_PREAMBLE + textwrap.dedent(code)],
        capture_output=True,
        text=True,
        check=False,
        cwd=ROOT,
    )
    if proc.returncode:
        raise RuntimeError(f"the measuring interpreter failed ({proc.returncode}):\n{proc.stderr}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


#: S1's measuring interpreters (the median of their ratios is the row's figure)
S1_REPEATS = 3


def bench_s1(n: int, repeats: int = S1_REPEATS) -> list[dict]:
    """Set-up per agent: ``load_scenario`` plus a two-sample ``simulate`` (everything before
    the first sample, and its tables), against the floor's cost per agent-sample at n timed
    right after it in the same interpreter. Each of ``repeats`` fresh interpreters (no graph
    or spectrum cached; every import a run makes done first) gives one ratio; the row is
    their median, so that one stretch of a loaded host does not make it."""
    runs = [
        _child(
            f"""
            fd.simulate(p1_scenario(10, 2, messages=False))  # the imports, as a user's second run
            t = time.perf_counter()
            sc = p1_scenario({n}, 2, messages=False)
            load = time.perf_counter() - t
            t = time.perf_counter()
            fd.simulate(sc)
            first = time.perf_counter() - t
            floor = floor_seconds({n}, 20) / (20 * {n})
            print(json.dumps({{"load": load, "first": first, "floor": floor}}))
            """
        )
        for _ in range(repeats)
    ]
    for r in runs:
        r["ratio"] = (r["load"] + r["first"]) / n / r["floor"]
    runs.sort(key=lambda r: r["ratio"])
    mid = runs[len(runs) // 2]
    ratio = mid["ratio"]
    spread = f"{runs[0]['ratio']:.0f}–{runs[-1]['ratio']:.0f}× in {repeats}"
    return [
        row(
            "S1",
            f"set-up per agent at n = {n} (load + a 2-sample run) ÷ floor per agent-sample",
            f"{ratio:.0f}× ({mid['load']:.1f} s load + {mid['first']:.1f} s run; floor "
            f"{1e6 * mid['floor']:.2f} µs; {spread} interpreters)",
            "≤ 20",
            ratio <= 20,
        )
    ]


def bench_s2(n: int, samples: int) -> list[dict]:
    """Peak RSS per agent (log every 100, messages off), less the states table and the
    interpreter with its imports."""
    got = _child(
        f"""
        sc = p1_scenario(10, 2, messages=False)
        fd.simulate(sc)  # every import a run makes, before the baseline
        base = peak_rss()
        sc = fd.load_scenario(p1_scenario({n}, {samples}, messages=False), {{"log.every": 100}},
                              warn=False)
        res = fd.simulate(sc)
        peak = peak_rss()
        table = int(res.states.memory_usage(index=False, deep=True).sum())
        print(json.dumps({{"base": base, "peak": peak, "table": table}}))
        """
    )
    per = (got["peak"] - got["base"] - got["table"]) / n
    return [
        row(
            "S2",
            f"peak RSS per agent at n = {n}, {samples} samples (less states table, imports)",
            f"{per / 1024:.1f} KB ({per:.0f} B; peak {got['peak'] / 2**20:.0f} MB)",
            "≤ 4 KB",
            per <= 4096,
        )
    ]


#: S3's bound on the run's peak resident memory
S3_PEAK_BYTES = 12 * 2**30


def bench_s3(n: int, samples: int) -> list[dict]:
    """n agents, ``samples`` samples, the P1 configuration, in a fresh interpreter: whether it
    runs to the end within :data:`S3_PEAK_BYTES` of peak RSS (the child's own VmHWM), with its
    set-up (``load_scenario``, which without warnings leaves the topology to its first use,
    and everything before the first sample) and its cost per
    agent-sample (the whole ``simulate``: set-up, run and tables), beside the SimPy floor's at
    the same n (10 samples, measured after the run in the same process)."""
    got = _child(
        f"""
        from fwat_des.engine.simulation import Simulation, build_result
        from fwat_des.model.collector import paused_collector

        fd.simulate(p1_scenario(10, 2, messages=False))  # every import a run makes
        t = time.perf_counter()
        sc = p1_scenario({n}, {samples}, messages=False)
        load = time.perf_counter() - t
        # simulate(sc), its steps timed: the engine's set-up, the run, the tables
        t = time.perf_counter()
        with paused_collector():
            sim = Simulation(sc, None, "auto")
            engine = time.perf_counter() - t
            sim.run()
            res = build_result(sim, t)
        whole = time.perf_counter() - t
        status, rows = res.metrics["status"], len(res.states)
        peak = peak_rss()
        del sim, res
        floor = floor_seconds({n}, 10) / (10 * {n})
        print(json.dumps({{"load": load, "engine": engine, "whole": whole, "peak": peak,
                           "status": status, "rows": rows, "floor": floor}}))
        """
    )
    per = got["whole"] / (n * samples)
    ok = got["status"] == "ok" and got["peak"] <= S3_PEAK_BYTES
    return [
        row(
            "S3",
            f"n = {n}, {samples} samples (P1 configuration): runs to the end, peak RSS",
            f"{got['status']}, peak {got['peak'] / 2**30:.1f} GB; set-up {got['load']:.1f} s "
            f"load_scenario + {got['engine']:.1f} s before the first sample (the topology "
            f"derived, the engine built); {1e6 * per:.2f} µs per agent-sample "
            f"(whole simulate, {got['whole']:.0f} s; floor {1e6 * got['floor']:.2f} µs)",
            "ends ok, ≤ 12 GB",
            ok,
        )
    ]


def bench_s4(n: int) -> list[dict]:
    """``fwat-des check`` (a fresh process, spectra included) ÷ one sample instant of the
    engine at n (the difference of a 22- and a 2-sample run, over 20)."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "big.toml"
        data = p1_scenario(n, 2, messages=False).to_dict()
        from fwat_des.scenario.tomlwrite import dumps

        path.write_text(dumps(data), encoding="utf-8")
        t = time.perf_counter()
        subprocess.run(
            [str(Path(sys.executable).parent / "fwat-des"), "check", str(path)],
            capture_output=True,
            check=False,
        )
        check = time.perf_counter() - t
    runs = {}
    for samples in (2, 22):
        sc = p1_scenario(n, samples, messages=False)
        t = time.perf_counter()
        fd.simulate(sc)
        runs[samples] = time.perf_counter() - t
    instant = max(runs[22] - runs[2], 1e-9) / 20
    ratio = check / instant
    return [
        row(
            "S4",
            f"fwat-des check at n = {n} ÷ one sample instant of the engine",
            f"{ratio:.0f}× ({check:.1f} s vs {instant:.3f} s)",
            "≤ 50",
            ratio <= 50,
        )
    ]


def bench_s5(runs: int) -> list[dict]:
    """A sweep of ``runs`` Example 1-sized runs on 1 worker (figures excluded) ÷ the sum of
    the runs' own ``simulate`` times, as each worker measured its run (``wall_time_s``)."""
    from fwat_des.studies.study import make_study
    from fwat_des.studies.sweep import run_study

    base = fd.load_scenario(ROOT / "scenarios" / "paper_example1.toml", warn=False)
    study = make_study(base, {"protocol.eta": [2.0, 3.0, 4.0, 5.0]}, repeats=max(1, runs // 4))
    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        table = run_study(study, Path(tmp) / "s", workers=1, progress=False)
        wall = time.perf_counter() - t
    own = float(table["wall_time_s"].sum())
    ratio = wall / own
    return [
        row(
            "S5",
            f"{len(study.plan)}-run sweep, 1 worker: wall ÷ the runs' own simulate times",
            f"{ratio:.2f} ({wall:.1f} s vs {own:.1f} s)",
            "≤ 1.10",
            ratio <= 1.10,
        )
    ]


def plan(quick: bool, huge: bool = False) -> dict:
    """The rows, by id, as ``bench_engine.py`` runs them (S3 only if ``huge``)."""
    n = 10_000 if quick else 100_000
    rows = {
        "S1": lambda: bench_s1(n),
        "S2": lambda: bench_s2(n, 20 if quick else 100),
        "S4": lambda: bench_s4(n),
        "S5": lambda: bench_s5(20 if quick else 200),
    }
    if huge:
        rows["S3"] = lambda: bench_s3(1_000_000, 100)
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="n = 10⁴ instead of 10⁵")
    ap.add_argument("--only", help="comma-separated row ids, e.g. S1,S5")
    ap.add_argument("--huge", action="store_true", help="also S3: 10⁶ agents (≈ 17 min, 6 GB)")
    args = ap.parse_args(argv)
    rows = []
    for key, fn in plan(args.quick, args.huge).items():
        if not args.only or key in args.only.split(","):
            rows.extend(fn())
    for r in rows:
        mark = "pass" if r["pass"] else "FAIL"
        print(f"{r['id']:<4} {r['measure']}  {r['figure']}  (target {r['target']}) {mark}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
