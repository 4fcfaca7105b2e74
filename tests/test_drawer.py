"""The figures' helper of ``fwat-des run`` (:mod:`fwat_des.output.drawer`): what it and its
twin draw between them is what the command draws itself — the same files, byte for byte, in
the same order; it ends quietly without a job; a helper that fails leaves the drawing to the
command; leaving it ends the helper and its twin."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

import fwat_des as fd
from fwat_des.model import plugins
from fwat_des.output import drawer, plotting
from fwat_des.output.rundir import write_run_files

ROOT = Path(fd.__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"
#: short runs of the shipped scenarios, one per dynamics (end before tf: meant here)
SHORT = {"time.end": 1.0, "sampling.period": 1e-2, "log.every": 1}
RUNS = {
    "single": ("paper_example1.toml", {}),
    "double": ("paper_example2.toml", SHORT),
    "unicycle": ("paper_formation.toml", {**SHORT, "time.end": 0.2}),
}
PROVENANCE = {"source": "test"}


@pytest.fixture(scope="module")
def tables(tmp_path_factory):
    """Per dynamics: a run directory holding the tables only, and the run's Result."""
    out = {}
    for dynamics, (name, overrides) in RUNS.items():
        res = fd.simulate(fd.load_scenario(SCENARIOS / name, overrides, warn=False))
        directory = tmp_path_factory.mktemp(dynamics)
        write_run_files(directory, res, PROVENANCE, figures=())
        out[dynamics] = (directory, res)
    return out


def copy_of(directory: Path, tmp_path: Path, name: str) -> Path:
    target = tmp_path / name
    shutil.copytree(directory, target)
    return target


@pytest.mark.parametrize("dynamics", list(RUNS))
def test_the_helper_draws_what_the_command_draws_itself(tables, tmp_path, dynamics):
    directory, res = tables[dynamics]
    formats = ("png", "svg") if dynamics == "single" else ("png",)
    helped, itself = copy_of(directory, tmp_path, "helped"), tmp_path / "itself"
    itself.mkdir()
    helper = drawer.FigureHelper.spawn()
    assert helper is not None
    with helper:
        names = helper.draw(helped, formats)
    assert names is not None, "the helper failed"
    # the command's own drawing: write_run_files without a helper, from the Result
    own = write_run_files(itself, res, PROVENANCE, figures=formats)
    assert names == own[-len(names) :]  # the figures come last, in the same order
    expected = plotting.figure_names(dynamics)
    assert [n.rsplit(".", 1)[0] for n in names if not n.endswith(".svg")] == [
        n.rsplit(".", 1)[0] for n in expected
    ]
    for name in names:
        if name.endswith((".png", ".gif")):  # (SVG carries the date and random ids)
            assert (helped / name).read_bytes() == (itself / name).read_bytes(), name
        else:
            assert (helped / name).stat().st_size > 1000, name


FORMATS = ["png", "pdf"]


def files(share):
    """The files of figures ``share`` in FORMATS (the animation: one file whatever they are)."""
    one = [plotting.ANIMATION]
    return [f for n in share for f in (one if n in one else [f"{n}.{e}" for e in FORMATS])]


def test_the_shares_of_two_processes_make_up_one_processs_figures_in_its_order():
    for dynamics in ("single", "double", "unicycle"):
        names = plotting.figure_names(dynamics)
        first, second = plotting.figure_share(names, 0, 2), plotting.figure_share(names, 1, 2)
        assert sorted(first + second) == sorted(names) and first and second
        assert not set(first) & set(second)
        assert plotting.figure_share(names, 0, 1) == names
        assert drawer.in_order(files(second) + files(first), names, FORMATS) == files(names)
    # the animation, by far the slowest, is the second process's alone
    assert plotting.figure_share(plotting.figure_names("unicycle"), 1, 2) == [plotting.ANIMATION]


@pytest.mark.skipif(sys.platform != "linux", reason="the twin is forked on Linux only")
def test_the_helper_may_fork_its_twin_once_it_has_imported_what_drawing_needs():
    """No thread but the main one and the fork-safe ones after the imports, in the helper's
    environment — else every run's figures would be drawn by one process."""
    code = (
        "from fwat_des.output import drawer\n"
        "drawer.import_drawing()\n"
        "import os\n"
        "print(drawer.can_fork(), sorted(open(f'/proc/self/task/{t}/comm').read().strip() "
        "for t in os.listdir('/proc/self/task')))\n"
    )
    env = {**os.environ, **drawer.HELPER_ENV}
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("True"), f"threads at the fork: {proc.stdout}"


def test_without_a_job_the_helper_ends_quietly(tmp_path):
    helper = drawer.FigureHelper.spawn()
    assert helper is not None
    out, _ = helper.proc.communicate(b"", timeout=300)
    assert helper.proc.returncode == 0
    assert out == b""
    helper.close()


def test_a_helper_that_fails_leaves_the_figures_to_the_command(tables, tmp_path):
    directory, res = tables["single"]
    helper = drawer.FigureHelper.spawn()
    assert helper is not None
    with helper:  # a job it cannot do: no such directory
        assert helper.draw(tmp_path / "missing", ("png",)) is None

    class Failing:
        @staticmethod
        def suits(rows):
            return True

        def draw(self, directory, formats):
            return None

    target = copy_of(directory, tmp_path, "run")
    names = write_run_files(target, res, PROVENANCE, figures=("png",), helper=Failing())
    assert names[-2:] == ["states.png", "disagreement.png"]
    assert all((target / n).stat().st_size > 1000 for n in names[-2:])


def _members(pgid: int) -> list[str]:
    """The processes of group ``pgid`` that are not zombies."""
    found = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
        except OSError:
            continue
        fields = stat.rsplit(")", 1)[1].split()  # after "pid (comm)": state, ppid, pgrp
        if int(fields[2]) == pgid and fields[0] != "Z":
            found.append(entry)
    return found


@pytest.mark.skipif(sys.platform != "linux", reason="reads /proc")
def test_leaving_the_helper_ends_it_and_its_twin():
    helper = drawer.FigureHelper.spawn()
    assert helper is not None
    pgid = helper.proc.pid
    deadline = time.monotonic() + 120  # until the twin is forked: two in the group
    while len(_members(pgid)) < 2 and time.monotonic() < deadline:
        time.sleep(0.05)
    assert len(_members(pgid)) == 2
    helper.close()
    deadline = time.monotonic() + 30
    while _members(pgid) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert _members(pgid) == []


def test_the_helper_draws_only_runs_it_knows_all_of(monkeypatch):
    """A plug-in loaded or an item or figure registered here is unknown to the helper (a
    fresh interpreter), which would draw without it: the command then draws itself."""
    monkeypatch.setattr(plugins, "_LOADED", [])
    for registry in plugins.REGISTRIES.values():
        monkeypatch.setattr(registry, "_user", {})
    assert not plugins.user_code()
    assert drawer.FigureHelper.suits(10)
    assert not drawer.FigureHelper.suits(drawer.MAX_HELPER_ROWS + 1)

    fd.register_measure("drawer_test", lambda res: {"one": 1.0}, columns=["one"])
    try:
        assert plugins.user_code() and not drawer.FigureHelper.suits(10)
    finally:
        plugins.REGISTRIES["measure"].unregister("drawer_test")
    assert drawer.FigureHelper.suits(10)

    monkeypatch.setattr(plugins, "_LOADED", [("module", "someones_plugin", "")])
    assert not drawer.FigureHelper.suits(10)
    monkeypatch.setattr(plugins, "_LOADED", [])

    assert plotting.figures_are_shipped()
    monkeypatch.setitem(plotting.FIGURES["single"], "mine", plotting.plot_states)
    assert not plotting.figures_are_shipped() and not drawer.FigureHelper.suits(10)


def test_the_helper_starts_only_where_it_can_help(monkeypatch):
    """Not with matplotlib imported here already (drawing here is then cheaper than waiting
    for the helper's imports), nor on one core (the two processes would take turns)."""
    import matplotlib.figure

    monkeypatch.delitem(sys.modules, "matplotlib.figure")  # (as in a fresh command)
    monkeypatch.setattr(drawer, "cores", lambda: 1)
    assert drawer.FigureHelper.start() is None
    monkeypatch.setattr(drawer, "cores", lambda: 2)
    helper = drawer.FigureHelper.start()
    assert helper is not None
    helper.close()
    monkeypatch.setitem(sys.modules, "matplotlib.figure", matplotlib.figure)
    assert drawer.FigureHelper.start() is None
