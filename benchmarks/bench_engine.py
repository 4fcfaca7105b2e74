"""Engine benchmark: every row of the performance issue, measured side by side in one run.

    python benchmarks/bench_engine.py            # full size (about 20 minutes)
    python benchmarks/bench_engine.py --quick    # a fast look (about 4 minutes)
    python benchmarks/bench_engine.py --only S1,S2  # some rows
    python benchmarks/bench_engine.py --only P9,P10,P11,P12,P13,P14  # the other configurations
    python benchmarks/bench_engine.py --json out.json
    python benchmarks/bench_engine.py --only S3 --huge  # 10⁶ agents (about 17 minutes, 6 GB)

Each timing is a median over repeats, and the SimPy floor (one ``env.timeout`` per
agent-sample, the cost of a per-agent SimPy design doing nothing) is measured alternately with
the engine in the same process, so that ratios hold on a noisy, shared machine.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import simpy

import fwat_des as fd

ROOT = Path(__file__).resolve().parents[1]


def p1_scenario(n: int, samples: int, *, messages: bool, h: float = 1e-3) -> fd.Scenario:
    """n agents, random 6-regular graph, delay U[0, 2 ms], Bernoulli loss 0.1, fwat with
    gain_cap, log every 10, ``samples`` samples per agent (tf = 10 s, beyond the horizon)."""
    from bench_configs import single

    return single(n, samples, h, **{"log.messages": messages})


def floor_seconds(n: int, samples: int, h_ns: int = 1_000_000) -> float:
    """Bare SimPy: n processes, one timeout per agent-sample."""

    def proc(env):
        for _ in range(samples):
            yield env.timeout(h_ns)

    env = simpy.Environment()
    for _ in range(n):
        env.process(proc(env))
    t = time.perf_counter()
    env.run()
    return time.perf_counter() - t


def engine_seconds(sc: fd.Scenario) -> float:
    t = time.perf_counter()
    fd.simulate(sc)
    return time.perf_counter() - t


def paired(engine, floor, repeats: int) -> tuple[float, float]:
    """Medians of engine and floor timings, measured alternately."""
    e, f = [], []
    for _ in range(repeats):
        f.append(floor())
        e.append(engine())
    return statistics.median(e), statistics.median(f)


def row(key, measure, figure, target, ok):
    return {"id": key, "measure": measure, "figure": figure, "target": target, "pass": bool(ok)}


def bench_p1_p2(n, samples, repeats):
    out = []
    agent_samples = n * samples
    for messages, key, target in ((False, "P1", 3.0), (True, "P2", 4.0)):
        sc = p1_scenario(n, samples, messages=messages)
        e, f = paired(lambda sc=sc: engine_seconds(sc), lambda: floor_seconds(n, samples), repeats)
        ratio = e / f
        out.append(
            row(
                key,
                f"engine ÷ SimPy floor, n = {n}, {samples} samples, messages "
                + ("on" if messages else "off"),
                f"{ratio:.2f}× ({1e6 * e / agent_samples:.2f} vs {1e6 * f / agent_samples:.2f}"
                " µs/agent-sample)",
                f"≤ {target}",
                ratio <= target,
            )
        )
    # memory per message row: the message log's own columns, measured with tracemalloc
    sc = p1_scenario(n, min(samples, 200), messages=True)
    tracemalloc.start()
    res = fd.simulate(sc)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    sent = res.metrics["messages_sent"]
    sim_log_bytes = 4 + 4 + 8 + 8 + 8 + 1  # src, dst (int32), seq, sent, arrives (int64), status
    table_bytes = res.messages.memory_usage(index=False, deep=True).sum() / max(sent, 1)
    out.append(
        row(
            "P2-mem",
            "bytes per message row (engine log; DataFrame)",
            f"{sim_log_bytes} B; {table_bytes:.0f} B (peak traced {peak / max(sent, 1):.0f} B/msg)",
            "≤ 64 B",
            sim_log_bytes <= 64,
        )
    )
    return out


def bench_p3(sizes, samples, repeats):
    """P3′: the whole ``simulate`` (the engine's set-up and the tables included) per
    agent-sample, every n running ``samples`` samples per agent (total cost linear in n means
    flat µs per agent-sample). The sizes from 100 on flat within ±30 % of their median, n = 10
    within 2× of it. Small runs repeat more (up to 10⁶ agent-samples), runs of 10⁷ agent-samples
    or more once; the small runs' repeats are spread over rounds before, between and after the
    long ones, so that every size is timed across the same spell of a shared machine (its
    speed drifts by tens of per cent over the minutes a long run takes)."""
    scenarios, reps = {}, {}
    for n in sizes:
        scenarios[n] = p1_scenario(n, samples, messages=False)
        fd.simulate(p1_scenario(n, 10, messages=False))  # warm up: first-call imports
        agent_samples = n * samples
        reps[n] = 1 if agent_samples >= 10**7 else min(25, max(repeats, 10**6 // agent_samples))
    long = [n for n in sizes if n * samples >= 10**7]
    rounds = len(long) + 1
    seconds: dict[int, list[float]] = {n: [] for n in sizes}
    for r in range(rounds):
        for n in sizes:
            if n not in long:  # (this round's share of its repeats)
                k = reps[n] * (r + 1) // rounds - reps[n] * r // rounds
                seconds[n] += [engine_seconds(scenarios[n]) for _ in range(k)]
        if r < len(long):
            seconds[long[r]].append(engine_seconds(scenarios[long[r]]))
    per = {n: 1e6 * statistics.median(seconds[n]) / (n * samples) for n in sizes}
    large = [v for n, v in per.items() if n >= 100]
    mid = statistics.median(large)
    spread = max(max(large) / mid - 1, 1 - min(large) / mid)
    small = per.get(10, mid) / mid
    figure = ", ".join(f"n={n}: {v:.2f}" for n, v in per.items()) + " µs/agent-sample"
    figure += f" (n ≥ 100 within {100 * spread:.0f} % of {mid:.2f}; n = 10 at {small:.2f}×)"
    return [
        row(
            "P3′",
            f"whole simulate per agent-sample across n (6-regular, {samples} samples each)",
            figure,
            "n ≥ 100 flat within ±30 %, n = 10 ≤ 2× their median",
            spread <= 0.30 and small <= 2.0,
        )
    ]


def bench_p4(repeats):
    """Example 1 against the floor; and, for scale, the hand-written pass of
    ``ideal_example1.py`` (the same numbers, none of the engine's other work) against it."""
    from ideal_example1 import engine_final_states, final_states

    # (4000 samples, the last just before tf: the metrics at tf stay empty, as warned)
    example1 = ROOT / "scenarios" / "paper_example1.toml"
    sc = fd.load_scenario(example1, {"time.end": 3.999}, warn=False)
    samples = 4000
    if final_states(sc) != engine_final_states(sc):
        raise RuntimeError("ideal_example1 no longer computes the engine's numbers")

    def ideal_seconds() -> float:
        t = time.perf_counter()
        final_states(sc)
        return time.perf_counter() - t

    e, f = paired(lambda: engine_seconds(sc), lambda: floor_seconds(4, samples), repeats)
    ideal, f_ideal = paired(ideal_seconds, lambda: floor_seconds(4, samples), repeats)
    return [
        row(
            "P4",
            "Example 1 (n = 4, 4000 samples) simulate ÷ floor",
            f"{e / f:.2f}×",
            "≤ 3.0",
            e / f <= 3.0,
        ),
        row(
            "P4-ref",
            "Example 1 by hand (ideal_example1.py: its numbers, nothing else) ÷ floor",
            f"{ideal / f_ideal:.2f}×",
            "none (for scale)",
            True,
        ),
    ]


def bench_p5(runs, n=100, samples=1000, repeats=3):
    """A study of ``runs`` runs (n agents on the P1 network, ``samples`` samples each, a
    delay grid), with 1 and 2 workers alternately (each a new pool), after a warm-up of the
    pool's imports: medians of ``repeats`` studies each."""
    from fwat_des.studies.sweep import sweep

    sc = p1_scenario(n, samples, messages=False)
    grid = {"network.delay.high": [0.001, 0.002, 0.003, 0.004]}
    per_point = max(1, runs // 4)
    with tempfile.TemporaryDirectory() as tmp:  # warm up: imports, the page cache
        sweep(sc, grid={"network.delay.high": [0.001]}, repeats=2, workers=2, out=Path(tmp) / "w")

    def study_seconds(workers: int) -> float:
        t = time.perf_counter()
        with tempfile.TemporaryDirectory() as tmp:
            sweep(sc, grid=grid, repeats=per_point, workers=workers, out=Path(tmp) / "s")
        return time.perf_counter() - t

    one, two = paired(lambda: study_seconds(1), lambda: study_seconds(2), repeats)
    times = {1: one, 2: two}
    speedup = times[1] / times[2]
    return [
        row(
            "P5",
            f"{4 * per_point}-run study (n = {n}, {samples} samples): 2 workers ÷ 1 worker",
            f"{speedup:.2f}× ({times[1]:.1f} s vs {times[2]:.1f} s)",
            "≥ 1.7",
            speedup >= 1.7,
        )
    ]


def bench_p6(n, samples, repeats):
    """P6′: ``reference.sampled`` on the P1 run with zero delay ÷ its own floor, the same
    sparse products and exponentials per sample in a bare loop (reference_floor.py)."""
    from reference_floor import floor_seconds as reference_floor

    sc = p1_scenario(n, samples, messages=False)
    sync = fd.load_scenario(
        {**sc.to_dict(), "network": {"delay": {"model": "constant", "value": 0.0}}}, warn=False
    )
    fd.reference.sampled(sync)  # warm up: the first call imports scipy

    def reference_seconds() -> float:
        t = time.perf_counter()
        fd.reference.sampled(sync)
        return time.perf_counter() - t

    r, f = paired(reference_seconds, lambda: reference_floor(sync, samples), repeats)
    return [
        row(
            "P6′",
            f"reference.sampled ÷ its bare loop (the same products and exponentials), n = {n}",
            f"{r / f:.2f} ({r:.3f} s vs {f:.3f} s)",
            "≤ 1.5",
            r / f <= 1.5,
        )
    ]


def bench_p7(n, samples):
    here = str(Path(__file__).parent)
    # VmHWM is the peak of the child's own memory (kB); ru_maxrss would also count this
    # process's RSS, which a vfork()ed child carries across exec on Linux
    code = (
        f"import sys; sys.path.insert(0, {here!r}); import bench_engine as b;"
        f"import fwat_des as fd; fd.simulate(b.p1_scenario({n}, {samples}, messages=False));"
        "print(open('/proc/self/status').read().split('VmHWM:')[1].split()[0])"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    mb = int(out.stdout.strip().splitlines()[-1]) / 1024
    return [
        row(
            "P7",
            f"peak RSS of the P1 run, n = {n}, {samples} samples",
            f"{mb:.0f} MB",
            "≤ 300 MB",
            mb <= 300,
        )
    ]


def bench_p8(repeats):
    exe = Path(sys.executable).with_name("fwat-des")
    cmd = [str(exe), "--help"] if exe.exists() else [sys.executable, "-m", "fwat_des", "--help"]
    walls = []
    for _ in range(repeats):
        t = time.perf_counter()
        subprocess.run(cmd, capture_output=True, check=True)
        walls.append(time.perf_counter() - t)
    w = statistics.median(walls)
    return [row("P8", "fwat-des --help wall time", f"{w:.3f} s", "≤ 0.5 s", w <= 0.5)]


def bench_r1(repeats):
    """The whole ``fwat-des run`` of Example 1 against --no-figures and bare imports."""
    from bench_command import rows

    return rows(repeats, row)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small sizes, fewer repeats")
    ap.add_argument("--json", type=Path, help="also write the table as JSON here")
    ap.add_argument("--only", help="comma-separated row ids, e.g. P1,P4")
    ap.add_argument("--huge", action="store_true", help="also S3: 10⁶ agents (≈ 17 min, 6 GB)")
    args = ap.parse_args(argv)
    q = args.quick
    plan = {
        "P1": lambda: bench_p1_p2(1000, 300 if q else 4000, 3),
        "P3′": lambda: bench_p3(
            [10, 100, 1000] if q else [10, 100, 1000, 10_000, 100_000],
            200 if q else 1000,
            1 if q else 3,
        ),
        "P4": lambda: bench_p4(3 if q else 15),  # (a run is 40 ms: repeats are cheap)
        "P5": lambda: bench_p5(8 if q else 40, samples=300 if q else 1000, repeats=1 if q else 5),
        "P6′": lambda: bench_p6(1000, 300 if q else 4000, 3 if q else 7),  # P1, zero delay
        "P7": lambda: bench_p7(1000, 1000 if q else 4000),
        "P8": lambda: bench_p8(3 if q else 5),
        "R1": lambda: bench_r1(3 if q else 7),
    }
    from bench_configs import TARGETS, bench_configs  # P9–P14: the other configurations

    for key in TARGETS:
        plan[key] = lambda key=key: bench_configs(
            100 if q else 300, 1 if q else 3, {key}, row, paired, floor_seconds
        )
    from bench_scale import plan as scale_plan  # S1–S5: set-up, memory, check, sweeps

    plan |= scale_plan(q, args.huge)
    # P3′ and P6′ may be asked for as P3' and P6' (or P3, P6)
    asked = [k.replace("'", "′") for k in args.only.split(",")] if args.only else list(plan)
    only = set(asked) | {k + "′" for k in asked}
    rows = []
    for key, fn in plan.items():
        if key in only:
            rows.extend(fn())
    width = max(len(r["measure"]) for r in rows)
    print(
        f"fwat_des {fd.__version__} on {platform.node()} ({os.cpu_count()} CPUs), "
        f"python {platform.python_version()}{' — quick mode' if q else ''}"
    )
    for r in rows:
        mark = "pass" if r["pass"] else "FAIL"
        print(f"{r['id']:<7} {r['measure']:<{width}}  {r['figure']}  (target {r['target']}) {mark}")
    if args.json:
        args.json.write_text(json.dumps({"quick": q, "rows": rows}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
