"""Bad study files: each problem is a ScenarioError naming its path, before anything runs.

The table below writes one bad study file per case (TOML text, next to a small valid base
scenario) and asserts *exactly* the paths reported — the left part of ``path: message`` — and a
distinctive fragment of each message. ``{dir}`` in an expected path stands for the folder of
the study file (paths of files are reported as given, relative to it). The CLI runs a few of
the rows: exit code 2, one ``path: message`` line per problem on stderr, nothing written.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

import fwat_des as fd
from fwat_des.cli import main
from fwat_des.studies.study import load_study

#: A small valid base scenario (validated only: nothing here runs it).
BASE_TOML = """\
name = "tiny"
seed = 3

[time]
tf = 1.0

[agents]
n = 4
x0 = { uniform = [0.0, 1.0] }

[protocol]
law = "fwat"
eta = 3.0

[sampling]
period = 2e-3

[topology.graphs]
G1 = { edges = [[0, 1], [0, 3], [2, 1]] }
G2 = { edges = [[0, 3], [2, 1], [2, 3]] }

[topology]
cycle = { period = 0.25, order = ["G1", "G2"] }

[network]
loss = { model = "bernoulli", p = 0.0 }
"""

#: The head of every study below; a row appends its own keys and tables.
HEAD = '[sweep]\nbase = "base.toml"\n'
#: A grid that loads, for rows whose problem is elsewhere.
GRID = '[sweep.grid]\n"protocol.eta" = [3.0, 4.0]\n"protocol.law" = ["fwat", "pal"]\n'
LINES = '[[sweep.figures]]\nkind = "lines"\nx = "protocol.eta"\n'
KNOWN_MEASURES = "known: ['check', 'end_window', 'first_sample']"
STUDY = "study.toml"
#: Other files a row may need, written next to the base.
FILES = {
    "bad_n.toml": BASE_TOML.replace("n = 4", "n = 4.5"),
    "bad_tf.toml": BASE_TOML.replace("tf = 1.0", "tf = -1.0"),
    "bad_syntax.toml": BASE_TOML.replace("[protocol]", "[protocol"),
}

# (id, study text, [(expected path, message fragment)], full)
CASES: list[tuple[str, str | bytes, list[tuple[str, str]], bool]] = [
    # --- the file and its tables
    (
        "unknown-top-level-key",
        HEAD + GRID + "[sweeps]\nrepeats = 2\n",
        [("sweeps", "unknown key (a study file has one table, [sweep])")],
        False,
    ),
    (
        "no-sweep-table",
        'base = "base.toml"\nrepeats = 2\n',
        [
            ("base", "unknown key (a study file has one table, [sweep])"),
            ("repeats", "unknown key"),
            ("sweep", "required (a table)"),
        ],
        False,
    ),
    (
        "unknown-key-in-sweep",
        HEAD + "repeat = 3\n" + GRID,
        [("sweep.repeat", "unknown key; did you mean 'repeats'?")],
        False,
    ),
    (
        "unknown-key-in-full",
        HEAD + GRID + "[sweep.full]\nrepeat = 3\n",
        [("sweep.full.repeat", "unknown key; allowed: ['repeats', 'grid', 'cases']")],
        False,
    ),
    (
        "not-valid-toml-truncated",
        HEAD + GRID + '[sweep.full]\ngrid = { "protocol.eta" = [3.0, ',
        [("{dir}/study.toml", "not valid TOML")],
        False,
    ),
    (
        "not-valid-toml-duplicate-key",
        HEAD + 'base = "other.toml"\n',
        [("{dir}/study.toml", "not valid TOML: Cannot overwrite a value (at line 3")],
        False,
    ),
    (
        "not-utf8",
        HEAD.encode() + b'name = "caf\xe9"\n',
        [("{dir}/study.toml", "not valid TOML: not UTF-8 text (byte 0xe9 at offset")],
        False,
    ),
    (
        "name-not-a-string",
        HEAD + "name = 3\ndescription = []\n" + GRID,
        [("sweep.name", "must be a string"), ("sweep.description", "must be a string")],
        False,
    ),
    # --- the base scenario
    (
        "base-missing-file",
        '[sweep]\nbase = "nope.toml"\n' + GRID,
        [("sweep.base (nope.toml): {dir}/nope.toml", "no such file")],
        False,
    ),
    (
        "base-not-given",
        "[sweep]\nrepeats = 2\n" + GRID,
        [("sweep.base", "required (a scenario file, relative to the study file)")],
        False,
    ),
    (
        "base-not-a-string",
        "[sweep]\nbase = 7\n" + GRID,
        [("sweep.base", "required (a scenario file")],
        False,
    ),
    (
        "base-structurally-invalid",
        '[sweep]\nbase = "bad_n.toml"\n' + GRID,
        [("sweep.base (bad_n.toml): agents.n", "must be an integer")],
        False,
    ),
    (
        "base-semantically-invalid",
        '[sweep]\nbase = "bad_tf.toml"\n' + GRID,
        [("sweep.base (bad_tf.toml): time.tf", "must be > t0")],
        False,
    ),
    (
        "base-not-valid-toml",
        '[sweep]\nbase = "bad_syntax.toml"\n' + GRID,
        [("sweep.base (bad_syntax.toml): {dir}/bad_syntax.toml", "not valid TOML")],
        False,
    ),
    # --- path axes
    (
        "unknown-axis-path",
        HEAD + '[sweep.grid]\n"protocol.gain" = [1.0, 2.0]\n',
        [('sweep.grid."protocol.gain"[0, 1]', "protocol.gain: unknown key")],  # said once
        False,
    ),
    (
        "axis-path-into-a-number",
        HEAD + '[sweep.grid]\n"protocol.eta.max" = [1.0]\n',
        [
            (
                'sweep.grid."protocol.eta.max"[0] = 1.0',
                "protocol.eta.max: cannot index into a value that is not a table or list",
            )
        ],
        False,
    ),
    (
        "axis-path-list-index-out-of-range",
        HEAD + '[sweep.grid]\n"topology.cycle.order.5" = ["G1"]\n',
        [
            (
                'sweep.grid."topology.cycle.order.5"[0] = "G1"',
                "topology.cycle.order.5: no item 5 in a list of 2",
            )
        ],
        False,
    ),
    (
        "empty-axis",
        HEAD + '[sweep.grid]\n"protocol.eta" = [3.0]\nloss_rate = []\n',
        [("sweep.grid.loss_rate", "empty axis: give at least one value")],
        False,
    ),
    (
        "axis-value-invalid-at-one-point",
        HEAD + '[sweep.grid]\n"sampling.period" = [1e-3, 0.0, 2e-3]\n',
        [('sweep.grid."sampling.period"[1] = 0.0', "sampling.period: must be > 0")],
        False,
    ),
    (
        # bad at both grid points that hold it: reported once, against the value
        "axis-value-invalid-across-other-axis",
        HEAD + '[sweep.grid]\n"protocol.eta" = [3.0, -1.0]\n"protocol.law" = ["fwat", "pal"]\n',
        [('sweep.grid."protocol.eta"[1] = -1.0', "protocol.eta: must be > 0")],
        False,
    ),
    (
        "axis-value-wrong-type",
        HEAD + '[sweep.grid]\n"agents.n" = [4, "five"]\n',
        [('sweep.grid."agents.n"[1] = "five"', "agents.n: must be an integer")],
        False,
    ),
    (
        "axis-not-a-list",
        HEAD + '[sweep.grid]\n"protocol.eta" = 3.0\n',
        [('sweep.grid."protocol.eta"', "must be a list of values")],
        False,
    ),
    (
        "axis-is-a-string",
        HEAD + '[sweep.grid]\n"protocol.law" = "pal"\n',
        [('sweep.grid."protocol.law"', "must be a list of values")],
        False,
    ),
    (
        "axis-duplicate-value",
        HEAD + '[sweep.grid]\n"protocol.eta" = [3.0, 4.0, 3.0]\n',
        [('sweep.grid."protocol.eta"[2]', "duplicate value (same as [0])")],
        False,
    ),
    (
        "grid-not-a-table",
        HEAD + 'grid = ["protocol.eta"]\n',
        [("sweep.grid", "must be a table of axis → list of values")],
        False,
    ),
    (
        "seed-as-axis",
        HEAD + "[sweep.grid]\nseed = [1, 2]\nrun_id = [1]\n",
        [
            ("sweep.grid.seed", "'seed' cannot be an axis (each run's seed is derived"),
            ("sweep.grid.run_id", "'run_id' cannot be an axis"),
        ],
        False,
    ),
    # --- repeats and seeds
    *[
        (
            f"repeats-{name}",
            HEAD + f"repeats = {value}\n" + GRID,
            [("sweep.repeats", "must be an integer ≥ 1")],
            False,
        )
        for name, value in [
            ("zero", "0"),
            ("negative", "-2"),
            ("boolean", "true"),
            ("float", "2.0"),
            ("string", '"3"'),
        ]
    ],
    (
        "full-repeats-named-in-full",
        HEAD + GRID + "[sweep.full]\nrepeats = 0\n",
        [("sweep.full.repeats", "must be an integer ≥ 1")],
        True,
    ),
    (
        "full-grid-not-a-table",
        HEAD + GRID + "[sweep.full]\ngrid = 3\ncases = []\n",
        [("sweep.full.grid", "must be a table"), ("sweep.full.cases", "must be a table")],
        False,
    ),
    (
        "common-seed-not-a-list",
        HEAD + 'common_seed = "protocol.law"\n' + GRID,
        [("sweep.common_seed", "must be a list of names")],
        False,
    ),
    (
        "common-seed-not-an-axis",
        HEAD + 'common_seed = ["protocol.law", "network.loss.p", 3]\n' + GRID,
        [
            ("sweep.common_seed.1", "'network.loss.p' is not an axis of the grid"),
            ("sweep.common_seed.2", "must be a string"),
        ],
        False,
    ),
    (
        "timeout-not-positive",
        HEAD + "timeout = -1\n" + GRID,
        [("sweep.timeout", "must be a number of seconds > 0")],
        False,
    ),
    (
        "timeout-infinite",
        HEAD + "timeout = inf\n" + GRID,
        [("sweep.timeout", "must be a number of seconds > 0")],
        False,
    ),
    # --- measures, figures, tables
    (
        "unknown-measure",
        HEAD + 'measures = ["check", "end-window"]\n' + GRID,
        [("sweep.measures.1", f"unknown measure 'end-window'; {KNOWN_MEASURES}")],
        False,
    ),
    (
        "measures-not-a-list",
        HEAD + 'measures = "check"\n' + GRID,
        [("sweep.measures", "must be a list of names")],
        False,
    ),
    (
        "figure-unknown-kind",
        HEAD + GRID + '[[sweep.figures]]\nkind = "scatter"\nmetric = "settling_time"\n',
        [("sweep.figures.0.kind", "must be one of ['heatmap', 'lines']")],
        False,
    ),
    (
        "figure-unknown-axis",
        HEAD + GRID + LINES + 'metric = "settling_time"\nhue = "law"\n',
        [("sweep.figures.0.hue", "'law' is not an axis of the grid")],
        False,
    ),
    (
        "figure-heatmap-without-y",
        HEAD
        + GRID
        + '[[sweep.figures]]\nkind = "heatmap"\nmetric = "settling_time"\nx = "protocol.eta"\n',
        [("sweep.figures.0.y", "required (an axis of the grid)")],
        False,
    ),
    (
        "figure-unknown-key",
        HEAD + GRID + LINES + 'metric = "settling_time"\ncolour = "red"\n',
        [("sweep.figures.0.colour", "unknown key for a lines")],
        False,
    ),
    (
        "figure-without-metric",
        HEAD + GRID + LINES,
        [("sweep.figures.0.metric", "required (a column name, or a list of them for lines)")],
        False,
    ),
    (
        "figure-unknown-metric",
        HEAD + GRID + LINES + 'metric = "settle_time"\n',
        [("sweep.figures.0.metric", "unknown metric 'settle_time'; known: ['average_drift'")],
        False,
    ),
    (
        # a measure's column is a metric only when the study asks for the measure
        "figure-metric-of-unlisted-measure",
        HEAD + GRID + LINES + 'metric = ["disagreement_at_tf", "roundoff_growth"]\n',
        [("sweep.figures.0.metric.1", "unknown metric 'roundoff_growth'")],
        False,
    ),
    (
        "figures-not-a-list-of-tables",
        HEAD + 'figures = ["heatmap"]\n' + GRID,
        [("sweep.figures", "must be a list of tables ([[sweep.figures]])")],
        False,
    ),
    (
        "table-unknown-metric-and-axis",
        HEAD + GRID + '[[sweep.tables]]\nby = ["law"]\nmetrics = ["settling_time", "drift"]\n',
        [
            ("sweep.tables.0.by", "must be a list of axes of the grid"),
            ("sweep.tables.0.metrics.1", "unknown metric 'drift'"),
        ],
        False,
    ),
    # --- cases and derived axes
    (
        "cases-not-a-list",
        HEAD + '[sweep.cases]\nguard = { label = "none" }\n',
        [("sweep.cases.guard", "must be a non-empty list of {label, set} tables")],
        False,
    ),
    (
        "cases-empty-list",
        HEAD + "[sweep.cases]\nguard = []\n",
        [("sweep.cases.guard", "must be a non-empty list of {label, set} tables")],
        False,
    ),
    (
        "case-without-label-and-unknown-key",
        HEAD + '[[sweep.cases.guard]]\nsett = { "protocol.eta" = 4.0 }\n',
        [
            ("sweep.cases.guard.0.sett", "unknown key"),
            ("sweep.cases.guard.0.label", "required (a non-empty string)"),
        ],
        False,
    ),
    (
        "case-set-not-a-table",
        HEAD + '[[sweep.cases.guard]]\nlabel = "capped"\nset = ["protocol.guard.gain_cap"]\n',
        [("sweep.cases.guard.0.set", "must be a table of dotted path → value")],
        False,
    ),
    (
        "case-duplicate-label",
        HEAD + '[[sweep.cases.guard]]\nlabel = "none"\n[[sweep.cases.guard]]\nlabel = "none"\n',
        [("sweep.cases.guard[1]", "duplicate label (same as [0])")],
        False,
    ),
    (
        "case-invalid-value",
        HEAD
        + '[[sweep.cases.guard]]\nlabel = "none"\n'
        + '[[sweep.cases.guard]]\nlabel = "capped"\nset = { "protocol.guard.gain_cap" = -5.0 }\n',
        [('sweep.cases.guard[1] = "capped"', "protocol.guard.gain_cap: must be > 0")],
        False,
    ),
    (
        "case-name-is-a-grid-axis",
        HEAD
        + '[sweep.grid]\n"protocol.eta" = [3.0]\n[[sweep.cases."protocol.eta"]]\nlabel = "a"\n',
        [('sweep.cases."protocol.eta"', "'protocol.eta' is already an axis of sweep.grid")],
        False,
    ),
    (
        "derived-loss-rate-out-of-range",
        HEAD + '[sweep.grid]\nloss_rate = [0.1, 1.0]\nloss_model = ["gilbert_elliott"]\n',
        [("sweep.grid.loss_rate[1] = 1.0", "must be a number in [0, 1)")],
        False,
    ),
    (
        "derived-unknown-loss-model",
        HEAD + '[sweep.grid]\nloss_rate = [0.1]\nloss_model = ["bernoulli", "bursty"]\n',
        [('sweep.grid.loss_model[1] = "bursty"', "must be 'bernoulli' or 'gilbert_elliott'")],
        False,
    ),
    (
        "derived-burst-too-short-for-rate",
        HEAD
        + "[sweep.grid]\nloss_rate = [0.9]\n"
        + 'loss_model = ["gilbert_elliott"]\nloss_burst = [2.0]\n',
        [("sweep.grid.loss_rate[0] = 0.9", "too high for a mean burst of 2 messages")],
        False,
    ),
    (
        "derived-axis-without-its-partner",
        HEAD + "[sweep.grid]\nempty_length = [0.0, 0.1]\n",
        [("sweep.grid.empty_length[0, 1]", "needs the axis 'empty_start' too")],
        False,
    ),
    (
        "derived-negative-length",
        HEAD + "[sweep.grid]\nempty_start = [0.2]\nempty_length = [-0.1]\n",
        [("sweep.grid.empty_length[0] = -0.1", "must be a number in [0, inf]")],
        False,
    ),
    # --- everything at once
    (
        "several-problems-at-once",
        '[sweep]\nbase = "bad_n.toml"\nrepeats = 0\ntypo = 1\nmeasures = ["nope"]\n'
        + '[sweep.grid]\n"network.loss.p" = [0.1, 1.5]\n"protocol.eta" = []\n'
        + '[[sweep.figures]]\nkind = "pie"\n[other]\n',
        [
            ("other", "unknown key (a study file has one table, [sweep])"),
            ("sweep.typo", "unknown key"),
            ("sweep.base (bad_n.toml): agents.n", "must be an integer"),
            ('sweep.grid."protocol.eta"', "empty axis"),
            ("sweep.repeats", "must be an integer ≥ 1"),
            ("sweep.measures.0", "unknown measure 'nope'"),
            ("sweep.figures.0.kind", "must be one of ['heatmap', 'lines']"),
        ],
        False,
    ),
    (
        # with a valid base every grid point is checked too, next to the other problems
        "several-problems-with-grid-points",
        HEAD
        + 'repeats = true\ncommon_seed = ["zzz"]\n'
        + '[sweep.grid]\n"network.loss.p" = [0.1, 1.5]\n"protocol.law" = ["fwat", "nope"]\n',
        [
            ("sweep.repeats", "must be an integer ≥ 1"),
            ("sweep.common_seed.0", "'zzz' is not an axis of the grid"),
            ('sweep.grid."network.loss.p"[1] = 1.5', "network.loss.p: must be ≤ 1"),
            ('sweep.grid."protocol.law"[1] = "nope"', "protocol.law: must be one of 'fwat'"),
        ],
        False,
    ),
]
CASE_IDS = [c[0] for c in CASES]
assert len(set(CASE_IDS)) == len(CASE_IDS)


def write_study(directory: Path, text: str | bytes) -> Path:
    (directory / "base.toml").write_text(BASE_TOML, encoding="utf-8")
    for name, content in FILES.items():
        (directory / name).write_text(content, encoding="utf-8")
    path = directory / STUDY
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text, encoding="utf-8")
    return path


def expected_of(directory: Path, expected: list[tuple[str, str]]) -> list[tuple[str, str]]:
    return [(p.replace("{dir}", str(directory)), m) for p, m in expected]


def errors_of(path: Path, full: bool = False) -> list[tuple[str, str]]:
    with pytest.raises(fd.ScenarioError) as info:
        load_study(path, full=full)
    return info.value.errors


def assert_reported(errors: list[tuple[str, str]], expected: list[tuple[str, str]]) -> None:
    """Exactly the expected paths (each once), each message holding its fragment."""
    assert sorted(p for p, _ in errors) == sorted(p for p, _ in expected), errors
    for path, fragment in expected:
        message = dict(errors)[path]
        assert fragment in message, (path, message)


# --------------------------------------------------------------------------------------
# the table


def test_base_and_a_good_study_load(tmp_path):
    """The rows' base and their shared grid are valid: every error below is the row's own."""
    study = load_study(write_study(tmp_path, HEAD + GRID + LINES + 'metric = "settling_time"\n'))
    assert len(study.plan) == 4
    assert [a.name for a in study.axes] == ["protocol.eta", "protocol.law"]


@pytest.mark.parametrize(("text", "expected", "full"), [c[1:] for c in CASES], ids=CASE_IDS)
def test_bad_study_names_every_problem(tmp_path, text, expected, full):
    path = write_study(tmp_path, text)
    assert_reported(errors_of(path, full), expected_of(tmp_path, expected))


def test_full_size_problems_are_checked_only_with_full(tmp_path):
    """A bad [sweep.full] repeats is the full size's problem: the default size still loads."""
    (row,) = [c for c in CASES if c[0] == "full-repeats-named-in-full"]
    path = write_study(tmp_path, row[1])
    assert len(load_study(path).plan) == 4
    assert errors_of(path, full=True) == [("sweep.full.repeats", "must be an integer ≥ 1")]


def test_measure_columns_are_metrics_when_the_measure_is_listed(tmp_path):
    """The counterpart of ``figure-metric-of-unlisted-measure``: with the measure, it loads."""
    (row,) = [c for c in CASES if c[0] == "figure-metric-of-unlisted-measure"]
    text = row[1].replace(HEAD, HEAD + 'measures = ["end_window"]\n')
    study = load_study(write_study(tmp_path, text))
    assert study.measures == ("end_window",)
    assert study.figures[0]["metric"] == ["disagreement_at_tf", "roundoff_growth"]


def test_figure_where_path_quotes_a_dotted_axis(tmp_path):
    text = HEAD + GRID + LINES + 'metric = "settling_time"\nwhere = { "network.loss.p" = 0.1 }\n'
    errors = errors_of(write_study(tmp_path, text))
    assert [p for p, _ in errors] == ['sweep.figures.0.where."network.loss.p"']


# --------------------------------------------------------------------------------------
# the CLI

CLI_ROWS = [
    "several-problems-at-once",
    "several-problems-with-grid-points",
    "base-structurally-invalid",
    "not-valid-toml-truncated",
    "figure-unknown-metric",
    "unknown-axis-path",
]


def _row(name: str) -> tuple[str | bytes, list[tuple[str, str]], bool]:
    (row,) = [c for c in CASES if c[0] == name]
    return row[1], row[2], row[3]


@pytest.mark.parametrize("name", CLI_ROWS)
def test_cli_sweep_bad_study_exits_2_and_writes_nothing(tmp_path, capsys, name):
    text, expected, full = _row(name)
    path = write_study(tmp_path, text)
    out = tmp_path / "out"
    argv = ["sweep", str(path), "--out", str(out)] + (["--full"] if full else [])
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.splitlines()
    # one line per problem, in the order load_study reports them
    assert lines == [f"{p}: {m}" for p, m in errors_of(path, full)]
    for p, fragment in expected_of(tmp_path, expected):
        assert any(line.startswith(f"{p}: ") and fragment in line for line in lines), p
    assert "Traceback" not in captured.err
    assert not out.exists()


def test_cli_sweep_reports_study_and_option_problems_together(tmp_path, capsys):
    text, expected, _ = _row("unknown-measure")
    path = write_study(tmp_path, text)
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--workers", "0", "--timeout", "0"]) == 2
    lines = capsys.readouterr().err.splitlines()
    assert lines[:2] == ["--workers: must be ≥ 1", "--timeout: must be > 0 seconds"]
    assert [line.split(": ", 1)[0] for line in lines[2:]] == [p for p, _ in expected]
    assert not out.exists()


def test_cli_sweep_bad_study_in_a_subprocess(tmp_path):
    """The console script itself: exit status 2, no traceback, nothing written."""
    text, expected, _ = _row("several-problems-at-once")
    path = write_study(tmp_path, text)
    exe = Path(sys.executable).with_name("fwat-des")
    cmd = [str(exe)] if exe.is_file() else [sys.executable, "-m", "fwat_des"]
    env = {**os.environ, "PYTHONIOENCODING": "utf-8"}
    proc = subprocess.run(
        [*cmd, "sweep", path.name, "--out", "out"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        encoding="utf-8",
        env=env,
        timeout=120,
    )
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr + proc.stdout
    paths = [line.split(": ", 1)[0] for line in proc.stderr.splitlines()]
    # the base's problem keeps its prefix "sweep.base (bad_n.toml)" before its own path
    assert sorted(paths) == sorted(p.split(": ", 1)[0] for p, _ in expected)
    assert not (tmp_path / "out").exists()
