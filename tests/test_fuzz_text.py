"""Fuzzing scenario *text* through the loader and the command line .

Two valid scenario files — the shipped ``paper_example1.toml`` and a tiny one touching most
sections — are mutated as text (a line deleted, duplicated or swapped with another, a token
replaced by junk such as ``nan``, ``1e400``, ``"x"``, ``[]``, random unicode and control
characters inserted, the file truncated at a random byte), written, then given to
``load_scenario``, ``fwat-des check`` and ``fwat-des run`` in-process. What must hold:

* ``load_scenario`` loads the file or raises :class:`fwat_des.ScenarioError` — nothing else;
* the CLI returns 2 exactly when the file does not load, printing nothing but the loader's
  ``path: message`` lines and writing nothing; else 0 (``check`` prints its report, ``run``
  writes its run directory) or 1 (one ``error: ...`` line, nothing written) — never a
  traceback, never an uncaught exception.

``run`` is called only on mutants that are quick to run (few agents and samples, gains and
initial states near the originals'): its continuous-time overlay takes minutes on stiff ones.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

import fwat_des as fd
from fwat_des.cli import main
from fwat_des.output.manifest import MANIFEST
from fwat_des.scenario.initial import initial_states

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
EXAMPLE1_PATH = SCENARIOS / "paper_example1.toml"
EXAMPLE1 = EXAMPLE1_PATH.read_text(encoding="utf-8")

#: A tiny valid scenario (3 agents, 60 samples) touching most sections.
TINY = """\
name = "tiny-text"
seed = 5

[time]
t0 = 0.0
tf = 0.05
end = 0.06

[agents]
n = 3
dynamics = "single"
x0 = [0.0, 0.5, 1.0]

[protocol]
law = "fwat"
eta = 2.0

[protocol.guard]
gain_cap = 1e3

[sampling]
period = 1e-3
offsets = "zero"
jitter = 0.0

[sensing]
mode = "messages"
noise = 0.0

[topology.graphs]
a = { edges = [[0, 1], [1, 2]] }
b = { generator = "cycle" }

[topology]
schedule = [[0.0, "a"], [0.02, "b"]]
empty_intervals = [[0.03, 0.035]]

[network]
delay = { model = "uniform", low = 0.0, high = 0.002 }
loss = { model = "bernoulli", p = 0.1 }
on_link_removed = "drop"

[[network.links]]
src = 0
dst = 1
loss = { model = "none" }

[log]
every = 1
messages = true
settle_tol = 1e-3
"""
SEEDS = {"example1": EXAMPLE1, "tiny": TINY}

#: What ``fwat-des run`` writes whatever the scenario (figures are off here).
RUN_FILES = (
    "states.parquet",
    "messages.parquet",
    "events.parquet",
    "metrics.json",
    "scenario.toml",
)
JUNK = [
    "nan",
    "inf",
    "-inf",
    "1e400",
    "-1e400",
    "1e308",
    "-1",
    "0",
    "-0.0",
    "1e-9",
    "2",
    "0.5",
    '"x"',
    '""',
    "[]",
    "[1, 2]",
    "{}",
    "{ a = 1 }",
    "true",
    "false",
    "1979-05-27",
    "'''",
    "=",
]
#: Values — numbers, strings, booleans — the tokens a mutation may replace (not the digits of
#: a name such as ``x0``: the insertions garble names).
TOKEN = re.compile(r'"[^"\n]*"|\btrue\b|\bfalse\b|(?<![\w.])[-+]?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?')
#: Any character but surrogates (which cannot be written as UTF-8), control characters too.
CHARS = st.characters(blacklist_categories=("Cs",))


# --------------------------------------------------------------------------------------
# mutations of the text

index = st.integers(min_value=0, max_value=10**6)  # taken modulo the size: shrinks to 0
mutation = st.one_of(
    st.tuples(st.just("delete"), index),
    st.tuples(st.just("duplicate"), index, index),
    st.tuples(st.just("swap"), index, index),
    st.tuples(st.just("token"), index, st.sampled_from(JUNK)),
    st.tuples(st.just("insert"), index, st.text(CHARS, min_size=1, max_size=4)),
)


def mutate(text: str, mutations: list[tuple[Any, ...]], cut: int | None) -> bytes:
    """Apply the text ``mutations`` in turn, then truncate the UTF-8 bytes at ``cut``."""
    for op, k, *rest in mutations:
        lines = text.splitlines(keepends=True) or [""]
        i = k % len(lines)
        if op == "delete":
            del lines[i]
        elif op == "duplicate":
            lines.insert(rest[0] % (len(lines) + 1), lines[i])
        elif op == "swap":
            j = rest[0] % len(lines)
            lines[i], lines[j] = lines[j], lines[i]
        elif op == "token":
            spans = [m.span() for m in TOKEN.finditer(text)]
            if spans:
                a, b = spans[k % len(spans)]
                text = text[:a] + rest[0] + text[b:]
            continue
        else:  # insert
            pos = k % (len(text) + 1)
            text = text[:pos] + rest[0] + text[pos:]
            continue
        text = "".join(lines)
    data = text.encode("utf-8")
    return data if cut is None else data[: cut % (len(data) + 1)]


# --------------------------------------------------------------------------------------
# what must hold


def quick(sc: fd.Scenario) -> bool:
    """Cheap enough for ``run`` in a fuzz loop: few agents and samples, gains and initial
    states of the originals' size (the continuous-time overlay of ``run`` is an explicit
    solver: on a stiff mutant, η = 1e5 or x0 ~ U[0, 1e5], it takes minutes)."""
    span = sc.time.end_time - sc.time.t0
    if sc.agents.n > 6 or span / sc.sampling.period > 5000:
        return False
    pr = sc.protocol
    gains = [getattr(pr, name, None) for name in ("eta", "eta2", "kappa", "k", "a", "b")]
    if any(g is not None and abs(g) > 10 for g in gains):
        return False
    states = [np.asarray(v, dtype=float) for v in initial_states(sc).values()]
    return all(np.isfinite(v).all() and np.abs(v).max(initial=0.0) <= 10 for v in states)


def cli(*argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(list(argv))
    return code, out.getvalue(), err.getvalue()


def load(path: Path) -> tuple[fd.Scenario | None, list[tuple[str, str]]]:
    """The scenario, or the loader's errors; any exception but ScenarioError propagates."""
    try:
        return fd.load_scenario(path, warn=False), []
    except fd.ScenarioError as exc:
        assert exc.errors, "a ScenarioError without errors"
        for p, m in exc.errors:
            assert isinstance(p, str) and isinstance(m, str) and m, (p, m)
        return None, exc.errors


def assert_bad_input(code: int, out: str, err: str, errors: list[tuple[str, str]]) -> None:
    """Exit 2: the loader's problems, one ``path: message`` line each, and nothing else."""
    assert code == 2, err
    assert out == ""
    assert err == "".join(f"{p}: {m}\n" if p else f"{m}\n" for p, m in errors)
    assert any(re.match(r"\S.*?: \S", line) for line in err.splitlines()), err


def assert_error_line(err: str) -> None:
    """Exit 1: one line ``error: Type: text`` (after any warnings), no traceback."""
    lines = [line for line in err.splitlines() if not line.startswith("warning: ")]
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    event(f"exit 1: {lines[0][:60]}")


def check_text(data: bytes, *, run: bool = True) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "scenario.toml"
        path.write_bytes(data)
        sc, errors = load(path)
        event("rejected" if sc is None else "loaded")

        code, out, err = cli("check", str(path))
        assert "Traceback" not in out + err
        if sc is None:
            assert_bad_input(code, out, err, errors)
        elif code == 0:
            assert out.startswith(f"scenario {sc.name or '(unnamed)'}: valid\n"), out
            assert all(line.startswith("warning: ") for line in err.splitlines()), err
        else:
            assert code == 1, (code, err)
            assert_error_line(err)

        if not run or (sc is not None and not quick(sc)):
            return
        target = Path(tmp) / "out"
        code, out, err = cli("run", str(path), "--out", str(target), "--no-figures")
        assert "Traceback" not in out + err
        if sc is None:
            assert_bad_input(code, out, err, errors)
            assert not target.exists()
        elif code == 0:
            event("ran")
            assert_run_dir(target, sc, out)
        else:
            assert code == 1, (code, err)
            assert_error_line(err)
            assert not target.exists()  # written all at once, or not at all


def assert_run_dir(target: Path, sc: fd.Scenario, out: str) -> None:
    """Exit 0: the run directory holds the tables, metrics and resolved scenario, and the
    summary's last line names exactly the files written (besides the hidden manifest)."""
    assert (target / MANIFEST).is_file()
    names = sorted(p.name for p in target.iterdir() if p.name != MANIFEST)
    assert set(RUN_FILES) <= set(names), names
    lines = out.splitlines()
    assert lines[-2].split()[-1] == f"{target}{os.sep}", out
    assert sorted(lines[-1].split()) == names, out
    metrics = json.loads((target / "metrics.json").read_text(encoding="utf-8"))
    assert metrics["status"] in ("ok", "diverged")
    # the resolved scenario runs again: same scenario, its provenance added
    again = fd.load_scenario(target / "scenario.toml", warn=False).to_dict()
    assert again.pop("provenance", None)
    expected = sc.to_dict()
    expected.pop("provenance", None)
    assert again == expected


# --------------------------------------------------------------------------------------
# the originals and hand-picked mutants


@pytest.mark.parametrize("name", sorted(SEEDS))
def test_originals_load_check_and_run(name, tmp_path):
    path = tmp_path / "scenario.toml"
    path.write_text(SEEDS[name], encoding="utf-8")
    sc = fd.load_scenario(path, warn=False)
    assert quick(sc)
    code, out, err = cli("check", str(path))
    assert code == 0 and out.startswith(f"scenario {sc.name}: valid"), err
    code, out, err = cli("run", str(path), "--out", str(tmp_path / "out"), "--no-figures")
    assert code == 0, err
    assert_run_dir(tmp_path / "out", sc, out)


def _line(text: str, start: str) -> int:
    (k,) = [i for i, line in enumerate(text.splitlines()) if line.startswith(start)]
    return k


def _token(text: str, key: str) -> int:
    """The index (among TOKEN matches) of the value of the first ``key = `` in ``text``."""
    at = re.search(rf"(^|[{{,] ){re.escape(key)} = ", text, re.MULTILINE).end()
    return [m.start() for m in TOKEN.finditer(text)].index(at)


THE_FILE = "{path}"
HAND_PICKED = [
    # (id, seed, mutations, cut, expected errors (path, message fragment))
    (
        "delete-n",
        "example1",
        [("delete", _line(EXAMPLE1, "n = "))],
        None,
        [("agents.n", "required")],
    ),
    (
        "eta-nan",
        "example1",
        [("token", _token(EXAMPLE1, "eta"), "nan")],
        None,
        [("protocol.eta", "must be a finite number")],
    ),
    (
        "n-string",
        "tiny",
        [("token", _token(TINY, "n"), '"x"')],
        None,
        [("agents.n", "must be an integer")],
    ),
    (
        "loss-p-huge",
        "tiny",
        [("token", _token(TINY, "p"), "2")],
        None,
        [("network.loss.p", "must be ≤ 1")],
    ),
    (
        "duplicate-seed-line",
        "tiny",
        [("duplicate", _line(TINY, "seed = "), _line(TINY, "seed = "))],
        None,
        [(THE_FILE, "not valid TOML: Cannot overwrite a value")],
    ),
    (
        "nul-character",
        "tiny",
        [("insert", TINY.index("tf = "), "\x00")],
        None,
        [(THE_FILE, "not valid TOML")],
    ),
    (
        "truncated-inside-a-table",
        "example1",
        [],
        EXAMPLE1.encode().index(b"[topology]") + 5,
        [(THE_FILE, "not valid TOML")],
    ),
    (
        "truncated-inside-a-character",
        "example1",
        [],
        EXAMPLE1.encode().index("λ".encode()) + 1,
        [(THE_FILE, "not valid TOML: not UTF-8 text")],
    ),
]


@pytest.mark.parametrize(
    ("seed", "mutations", "cut", "expected"),
    [row[1:] for row in HAND_PICKED],
    ids=[row[0] for row in HAND_PICKED],
)
def test_hand_picked_mutants_are_bad_input(tmp_path, seed, mutations, cut, expected):
    path = tmp_path / "scenario.toml"
    path.write_bytes(mutate(SEEDS[seed], mutations, cut))
    sc, errors = load(path)
    assert sc is None
    assert [p for p, _ in errors] == [p.replace(THE_FILE, str(path)) for p, _ in expected]
    for (_, message), (_, fragment) in zip(errors, expected, strict=True):
        assert fragment in message
    for verb in (["check", str(path)], ["run", str(path), "--out", str(tmp_path / "out")]):
        assert_bad_input(*cli(*verb), errors)
    assert not (tmp_path / "out").exists()


def test_mutations_change_the_text():
    """Each operator does what it says (so that the fuzzing below explores something)."""
    text = "a = 1\nb = 2\n"
    assert mutate(text, [("delete", 1)], None) == b"a = 1\n"
    assert mutate(text, [("duplicate", 0, 2)], None) == b"a = 1\nb = 2\na = 1\n"
    assert mutate(text, [("swap", 0, 1)], None) == b"b = 2\na = 1\n"
    assert mutate(text, [("token", 1, "nan")], None) == b"a = 1\nb = nan\n"
    assert mutate(text, [("insert", 1, "\u2028")], None) == "a\u2028 = 1\nb = 2\n".encode()
    assert mutate(text, [], 3) == b"a ="


# --------------------------------------------------------------------------------------
# fuzzing

FUZZ = given(
    seed=st.sampled_from(sorted(SEEDS)),
    mutations=st.lists(mutation, min_size=1, max_size=3),
    cut=st.one_of(st.none(), st.none(), st.none(), index),  # truncated about once in four
)
FAST = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@FAST
@FUZZ
def test_fuzz_text_through_the_cli(seed, mutations, cut):
    check_text(mutate(SEEDS[seed], mutations, cut))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@FUZZ
def test_fuzz_text_through_load_scenario(seed, mutations, cut):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "scenario.toml"
        path.write_bytes(mutate(SEEDS[seed], mutations, cut))
        sc, errors = load(path)
        event("rejected" if sc is None else "loaded")
        if sc is not None:  # what loads is a valid scenario: loading it again agrees
            assert fd.load_scenario(sc.to_dict(), warn=False) == sc


@pytest.mark.slow
@settings(max_examples=1500, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@FUZZ
def test_fuzz_text_through_the_cli_slow(seed, mutations, cut):
    check_text(mutate(SEEDS[seed], mutations, cut))


# --------------------------------------------------------------------------------------
# problems the fuzzing found (outside the loader and the CLI), fixed


def test_check_with_a_huge_finite_eta_reports(tmp_path):
    path = tmp_path / "scenario.toml"
    path.write_bytes(mutate(EXAMPLE1, [("token", _token(EXAMPLE1, "eta"), "1e308")], None))
    assert fd.load_scenario(path, warn=False).protocol.eta == 1e308
    code, out, err = cli("check", str(path))
    assert code == 0, err


@pytest.mark.slow
def test_run_with_a_large_eta_finishes(tmp_path):
    path = tmp_path / "scenario.toml"
    path.write_bytes(mutate(EXAMPLE1, [("token", _token(EXAMPLE1, "eta"), "1e5")], None))
    cmd = [sys.executable, "-m", "fwat_des", "run", str(path), "--out", str(tmp_path / "out")]
    proc = subprocess.run([*cmd, "--no-figures"], capture_output=True, timeout=60)
    assert proc.returncode == 0


@pytest.mark.parametrize("eta", [1e5, 1e9])
def test_check_with_a_large_eta_is_quick_and_capped(tmp_path, eta):
    """The round-off amplification is a product over ~c/2 samples (c = η·λmax²): it stops
    at its cap instead of looping c/2 times."""
    path = tmp_path / "scenario.toml"
    path.write_bytes(mutate(EXAMPLE1, [("token", _token(EXAMPLE1, "eta"), repr(eta))], None))
    code, out, err = cli("check", str(path))
    assert code == 0, err
    from fwat_des.scenario.diagnostics import diagnostics

    d = diagnostics(fd.load_scenario(path, warn=False))
    assert d["roundoff_amplification"] == pytest.approx(math.exp(700.0))


def test_a_stiff_overlay_is_given_up_not_waited_for(tmp_path, monkeypatch):
    """η = 1e5 makes the continuous solution stiff for DOP853: beyond the evaluation budget
    the reference raises, and a run has no overlay (instead of hanging)."""
    from fwat_des import reference
    from fwat_des.output import rundir

    path = tmp_path / "scenario.toml"
    path.write_bytes(mutate(EXAMPLE1, [("token", _token(EXAMPLE1, "eta"), "1e5")], None))
    sc = fd.load_scenario(path, {"time.end": 0.5, "time.tf": 0.5}, warn=False)
    with pytest.raises(RuntimeError, match="right-hand-side evaluations"):
        reference.continuous(sc, [0.0, 0.25, 0.5], max_evaluations=2000)
    monkeypatch.setattr(rundir, "OVERLAY_MAX_EVALUATIONS", 2000)
    res = fd.simulate(sc)
    assert rundir.continuous_overlay(res) is None
    # and an ordinary scenario still gets its overlay within the same budget
    ok = fd.simulate(fd.load_scenario(EXAMPLE1_PATH, {"time.end": 0.5}, warn=False))
    assert rundir.continuous_overlay(ok) is not None
