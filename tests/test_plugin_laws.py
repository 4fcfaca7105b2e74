"""A user's own law, written against the public API only: registered once, run by every
engine that can run it as written (and refused by the others), by the sampled reference
through its own matrix form, from the command line through ``--plugin``, ``plugins = [...]``
and an installed package's entry point, and by a sweep's worker processes."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import tomllib
import types
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import networkx as nx
import numpy as np
import pytest
from pydantic import Field

import fwat_des as fd
from fwat_des.cli import main
from fwat_des.model import plugins
from fwat_des.model.laws import LAWS, Linear
from fwat_des.scenario.initial import initial_states
from fwat_des.testing import assert_matches_reference, check_law
from fwat_des.testing.pytest_plugin import LAW_DEFAULTS

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE1 = str(ROOT / "scenarios" / "paper_example1.toml")
EPS = np.finfo(float).eps


class Saturated(fd.Law):
    """u_i = k·sat(s_i): the law of the issue that asked for plug-ins."""

    name = "test-saturated"
    prescribed_time = False

    class Params(fd.LawParams):
        k: float = Field(1.0, gt=0)
        limit: float = Field(gt=0)

    def input(self, t_ns, s, rel, received):
        limit = self.params.limit
        return self.params.k * max(-limit, min(limit, s))


class SaturatedWithForms(Saturated):
    """The same law with its vectorised form (the vector engine) and its matrix form (the
    sampled reference), each written on its own."""

    name = "test-saturated-forms"

    def input(self, t_ns, s, rel, received):
        return super().input(t_ns, s, rel, received)

    def inputs(self, t_ns, s, es, count, ok, esj):
        return self.params.k * np.minimum(np.maximum(s, -self.params.limit), self.params.limit)

    def matrix(self, t_ns, x, L):
        return self.params.k * np.clip(-(L @ x), -self.params.limit, self.params.limit)


class SaturatedLinear(Linear):
    """The trap of the issue: ``linear`` with a saturated ``input`` and nothing else — its
    inherited ``inputs`` is the unsaturated law."""

    name = "test-saturated-linear"

    class Params(fd.LawParams):
        k: float = 1.0
        limit: float = 2.0

    def input(self, t_ns, s, rel, received):
        return self.params.k * max(-self.params.limit, min(self.params.limit, s))


def last_column(result: fd.Result) -> np.ndarray:
    st = result.states
    return st[st["t"] == st["t"].max()].sort_values("agent")["x"].to_numpy()


@pytest.fixture
def saturated(registries):
    for cls in (Saturated, SaturatedWithForms, SaturatedLinear):
        fd.register_law(cls)
    return Saturated


def ring(n: int, law: str = "test-saturated", **protocol) -> fd.Scenario:
    """A ring of n on the ideal network: synchronous, zero delay, no loss."""
    return fd.load_scenario(
        EXAMPLE1,
        {
            "agents.n": n,
            "agents.x0": {"uniform": [0.0, 10.0]},
            "protocol": {"law": law, "k": 2.0, "limit": 0.5, **protocol},
            "topology": {"graphs": {"r": {"generator": "cycle"}}, "schedule": [[0.0, "r"]]},
            "time": {"t0": 0.0, "tf": 1.0, "end": 1.0},
            "log": {"every": 100},
        },
        warn=False,
    )


# --------------------------------------------------------------------------------------
# engines


@pytest.mark.parametrize("n", [4, 64])
def test_the_saturated_law_runs_on_every_engine_that_accepts_it_as_its_own_lock_step(saturated, n):
    """With engine='auto' (the scalar engine: the law has no vectorised form) and on the
    agents engine, bit for bit alike; the final states are those of x ← x + h·k·sat(−Lx)
    written here in numpy. The engine sums each agent's two neighbours one by one, numpy
    multiplies by L: each sample's s differs by ≤ 4 ulp of max|x|, the step by h·k (≤ 1)
    times that, and the map contracts differences (h·k·λmax = 0.008 < 2, sat' ∈ {0, 1}):
    after K samples ≤ K·4·eps·max|x|."""
    sc = ring(n)
    auto = fd.simulate(sc)
    agents = fd.simulate(sc, engine="agents")
    assert auto.states.equals(agents.states) and auto.messages.equals(agents.messages)
    assert auto.metrics["max_abs_input"] <= 2.0 * 0.5  # k · limit: the law ran saturated

    L = nx.laplacian_matrix(nx.cycle_graph(n), nodelist=range(n)).toarray().astype(float)
    x = np.array(initial_states(sc)["x"], dtype=float)
    steps = 1000
    for _ in range(steps):
        x = x + 1e-3 * 2.0 * np.clip(-(L @ x), -0.5, 0.5)
    bound = steps * 4 * EPS * np.max(np.abs(x))
    assert np.max(np.abs(last_column(auto) - x)) <= bound


def test_the_vector_engine_refuses_a_law_without_its_own_inputs(saturated):
    with pytest.raises(ValueError, match=r"law 'test-saturated' has no vectorised form"):
        fd.simulate(ring(64), engine="vector")
    check = fd.load_scenario(ring(64).to_dict(), warn=False)
    assert fd.simulate(check).metrics["status"] == "ok"  # auto takes an engine that can


def test_a_law_that_changes_input_does_not_run_an_inherited_vectorised_form(saturated):
    """``linear``'s ``inputs`` is not the saturated law's: with 64 synchronous agents (the
    vector engine's ground) auto must take the scalar engine, and the input stays within
    k·limit (before: the vector engine ran the unsaturated law, max |u| 19.3 for 2.0)."""
    assert not LAWS["test-saturated-linear"].has_inputs
    res = fd.simulate(ring(64, "test-saturated-linear", limit=2.0, k=1.0))
    assert res.metrics["max_abs_input"] <= 2.0
    with pytest.raises(ValueError, match="no vectorised form"):
        fd.simulate(ring(64, "test-saturated-linear", limit=2.0, k=1.0), engine="vector")


def test_a_law_with_its_own_inputs_runs_on_the_vector_engine_bit_for_bit(saturated):
    sc = ring(64, "test-saturated-forms")
    vector = fd.simulate(sc)  # auto: the vector engine from 16 synchronous agents
    agents = fd.simulate(sc, engine="agents")
    assert vector.states.equals(agents.states) and vector.messages.equals(agents.messages)
    assert "engine: vector" in fd_check_line(sc)


def fd_check_line(sc: fd.Scenario) -> str:
    from fwat_des.model.engines import why_engine
    from fwat_des.model.laws import make_law

    return why_engine(sc, make_law(sc.protocol, sc.time.tf))


# --------------------------------------------------------------------------------------
# references


def test_the_sampled_reference_runs_the_law_s_own_matrix_form(saturated):
    """The lock-step oracle holds for a user's law: with the ideal network the DES follows
    ``reference.sampled`` to the round-off bound of the law above (K·4·eps relative)."""
    sc = ring(12, "test-saturated-forms")
    assert_matches_reference(fd.simulate(sc), sc, tol=1000 * 4 * EPS)


def test_the_references_refuse_a_law_they_cannot_run(saturated):
    sc = ring(4)
    with pytest.raises(ValueError, match=r"law 'test-saturated' has no matrix form.*matrix\("):
        fd.reference.sampled(sc)
    with pytest.raises(ValueError, match="continuous-time reference solves the laws"):
        fd.reference.continuous(ring(4, "test-saturated-forms"), [0.5])


# --------------------------------------------------------------------------------------
# parameters and registration


def errors_of(overrides) -> list[tuple[str, str]]:
    with pytest.raises(fd.ScenarioError) as info:
        fd.load_scenario(EXAMPLE1, overrides, warn=False)
    return info.value.errors


def test_the_law_s_params_are_its_protocol_keys(saturated):
    law = {"protocol.law": "test-saturated", "protocol.eta": None}
    assert errors_of({**law, "protocol.limit": -1.0}) == [("protocol.limit", "must be > 0")]
    assert errors_of(law) == [("protocol.limit", "required by law 'test-saturated'")]
    assert errors_of({**law, "protocol.limit": 1.0, "protocol.limt": 2.0}) == [
        ("protocol.limt", "unknown key; did you mean 'limit'?")
    ]
    sc = fd.load_scenario(EXAMPLE1, {**law, "protocol.limit": 1.0}, warn=False)
    assert sc.to_dict()["protocol"] == {
        "law": "test-saturated",
        "k": 1.0,
        "limit": 1.0,
        "guard": {},
    }
    # every problem at once: the law's and the schema's
    both = errors_of({**law, "protocol.limit": 0.0, "agents.n": 0})
    assert ("protocol.limit", "must be > 0") in both and any(p == "agents.n" for p, _ in both)


def test_registration_refuses_what_is_not_a_law(registries):
    class NoInput(fd.Law):
        name = "test-no-input"

    class WrongName(Saturated):
        name = "test-wrong"

    class TakesLaw(Saturated):
        name = "test-takes-law"

        class Params(fd.LawParams):
            guard: float = 1.0

    with pytest.raises(plugins.PluginError, match="defines no input"):
        fd.register_law(NoInput)
    with pytest.raises(plugins.PluginError, match="expected a subclass of fwat_des.Law"):
        LAWS.register("test-x", object)  # type: ignore[arg-type]
    with pytest.raises(plugins.PluginError, match="its name attribute is 'test-wrong'"):
        LAWS.register("test-other", WrongName)
    with pytest.raises(plugins.PluginError, match="'guard' is a key of \\[protocol\\]"):
        fd.register_law(TakesLaw)
    with pytest.raises(plugins.PluginError, match="one of fwat_des's own"):

        class Fwat(Saturated):
            name = "fwat"

        fd.register_law(Fwat)
    fd.register_law(Saturated)
    fd.register_law(Saturated)  # the same class again: a module imported twice

    class Again(Saturated):
        name = "test-saturated"

    with pytest.raises(plugins.PluginError, match="already registered .*replace=True"):
        fd.register_law(Again)
    fd.register_law(Again, replace=True)
    assert LAWS["test-saturated"] is Again


# --------------------------------------------------------------------------------------
# the command line: --plugin, plugins = [...], entry points

PLUGIN = ROOT / "examples" / "saturated_law.py"
RUN = ["--set", "protocol.law=saturated", "--set", "protocol.limit=0.5", "--no-figures"]
RUN += ["--set", "time.end=0.5"]


def test_cli_runs_a_law_from_a_plugin_file(registries, tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", EXAMPLE1, "--plugin", str(PLUGIN), "--out", str(out), *RUN]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "ok" and metrics["max_abs_input"] <= 0.5  # k = 1 by default
    assert main(["check", EXAMPLE1, "--plugin", str(PLUGIN), *RUN[:4]]) == 0
    assert "engine: scalar" in capsys.readouterr().out


def test_cli_refuses_a_plugin_that_fails(registries, tmp_path, capsys):
    broken = tmp_path / "broken.py"
    broken.write_text("raise RuntimeError('no law today')\n")
    args = ["run", EXAMPLE1, "--out", str(tmp_path / "o"), "--plugin", str(broken)]
    assert main([*args, "--plugin", "no_such_module_here"]) == 2
    err = capsys.readouterr().err
    assert "--plugin: plug-in" in err and "RuntimeError: no law today" in err
    assert "no_such_module_here': no module of that name" in err
    assert "Traceback" not in err and not (tmp_path / "o").exists()


def test_a_scenario_names_its_plugins_relative_to_itself(registries, tmp_path):
    (tmp_path / "laws").mkdir()
    (tmp_path / "laws" / "sat.py").write_text(PLUGIN.read_text())
    text = Path(EXAMPLE1).read_text().replace('law = "fwat"', 'law = "saturated"\nlimit = 0.5')
    (tmp_path / "s.toml").write_text('plugins = ["laws/sat.py"]\n' + text)
    out = tmp_path / "run"
    args = ["run", str(tmp_path / "s.toml"), "--out", str(out), "--no-figures"]
    assert main([*args, "--set", "time.end=0.5"]) == 0
    written = tomllib.loads((out / "scenario.toml").read_text())
    assert written["plugins"] == [str((tmp_path / "laws" / "sat.py").resolve())]
    bad = tmp_path / "bad.toml"
    bad.write_text('plugins = ["laws/none.py"]\n' + text)
    with pytest.raises(fd.ScenarioError) as info:
        fd.load_scenario(bad)
    assert info.value.errors[0][0] == "plugins.0" and "no such file" in info.value.errors[0][1]


def test_an_installed_package_s_entry_point_works_with_no_code_of_the_user_s(tmp_path):
    """A package that declares ``[project.entry-points."fwat_des.laws"]``: its law runs in
    ``fwat-des run`` (a fresh process) with no --plugin."""
    (tmp_path / "mylaws.py").write_text(
        textwrap.dedent(
            """
            import fwat_des as fd

            class Doubled(fd.Law):
                name = "entry-doubled"
                prescribed_time = False

                class Params(fd.LawParams):
                    k: float = 1.0

                def input(self, t_ns, s, rel, received):
                    return 2 * self.params.k * s
            """
        )
    )
    info = tmp_path / "mylaws-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: mylaws\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[fwat_des.laws]\nentry-doubled = mylaws:Doubled\n")
    env = {**os.environ, "PYTHONPATH": str(tmp_path), "MPLBACKEND": "Agg"}
    out = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, "-m", "fwat_des", "run", EXAMPLE1, "--out", str(out), "--no-figures"]
        + ["--set", "protocol.law=entry-doubled", "--set", "time.end=0.5"],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert json.loads((out / "metrics.json").read_text())["status"] == "ok"
    (info / "entry_points.txt").write_text("[fwat_des.laws]\nbroken = mylaws:Nothing\n")
    proc = subprocess.run(
        [sys.executable, "-m", "fwat_des", "check", EXAMPLE1, "--set", "protocol.law=broken"],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 2, proc.stderr
    assert "protocol.law: entry point 'broken' = 'mylaws:Nothing'" in proc.stderr
    assert "AttributeError" in proc.stderr and "Traceback" not in proc.stderr


# --------------------------------------------------------------------------------------
# sweeps: the workers hold the same registrations


def test_sweep_workers_run_a_law_and_a_measure_registered_here(saturated):
    """Registered in this process (a module the workers import by reference), swept over
    its own parameter with 2 worker processes; the measure's column is filled in the
    workers."""

    fd.register_measure("test-limit", limit_measure, columns=["limit_seen"])
    runs = fd.sweep(
        ring(8),
        {"protocol.limit": [0.25, 0.5]},
        repeats=1,
        workers=2,
        measures=["test-limit"],
        progress=False,
    )
    assert list(runs["status"]) == ["ok", "ok"]
    assert list(runs["limit_seen"]) == [0.25, 0.5]
    assert list(runs["max_abs_input"]) == [2.0 * 0.25, 2.0 * 0.5]  # k · limit, saturated


def limit_measure(result: fd.Result) -> dict[str, float]:
    return {"limit_seen": result.scenario.protocol.limit}


def test_a_study_file_names_its_plugins(registries, tmp_path):
    base = tmp_path / "base.toml"
    base.write_text(Path(EXAMPLE1).read_text())
    (tmp_path / "study.toml").write_text(
        textwrap.dedent(
            f"""
            [sweep]
            plugins = ["{PLUGIN}"]
            base = "base.toml"
            repeats = 1
            grid = {{ "protocol.law" = ["saturated"], "protocol.limit" = [0.1, 0.2] }}
            """
        )
    )
    out = tmp_path / "sweep"
    assert main(["sweep", str(tmp_path / "study.toml"), "--out", str(out), "--workers", "2"]) == 0
    import pandas as pd

    runs = pd.read_parquet(out / "runs.parquet")
    assert list(runs["status"]) == ["ok", "ok"]
    assert list(runs["max_abs_input"]) == [0.1, 0.2]  # k = 1 times the limit: saturated


def test_a_law_of_an_interactive_session_is_refused_for_the_process_pool(saturated, monkeypatch):
    """A notebook's ``__main__`` has no file: the pool's workers could not import the law.
    The sweep says so before anything runs; an in-process executor runs it."""

    class Notebook(Saturated):
        name = "test-notebook"

    Notebook.__module__ = "__main__"
    fd.register_law(Notebook)
    monkeypatch.setitem(sys.modules, "__main__", types.ModuleType("__main__"))
    sc = ring(4, "test-notebook")
    with pytest.raises(fd.ScenarioError, match="defined in an interactive session"):
        fd.sweep(sc, {"protocol.limit": [0.5]}, repeats=1, progress=False)
    with ThreadPoolExecutor(1) as pool:
        runs = fd.sweep(sc, {"protocol.limit": [0.5]}, repeats=1, executor=pool, progress=False)
    assert list(runs["status"]) == ["ok"]


# --------------------------------------------------------------------------------------
# conformance

SHIPPED = LAW_DEFAULTS  # each shipped law's parameters for small connected graphs


@pytest.mark.parametrize("name", list(SHIPPED))
def test_the_shipped_laws_pass_check_law(name):
    assert set(SHIPPED) == set(LAWS.names())  # (every shipped law is checked)
    check_law(LAWS[name], **SHIPPED[name])


def test_check_law_passes_a_sound_user_law_and_names_each_broken_property(registries):
    check_law(SaturatedWithForms, k=2.0, limit=0.5)
    assert "test-saturated-forms" not in LAWS  # registered for the check only

    class Broken(SaturatedWithForms):
        name = "test-broken"

        def input(self, t_ns, s, rel, received):
            return super().input(t_ns, s, rel, received) + 0.1  # not zero at consensus

        def inputs(self, t_ns, s, es, count, ok, esj):
            return super().inputs(t_ns, s, es, count, ok, esj)  # without the + 0.1

        def matrix(self, t_ns, x, L):
            return super().matrix(t_ns, x, L)

    with pytest.raises(AssertionError) as info:
        check_law(Broken, k=2.0, limit=0.5)
    text = str(info.value)
    assert "engines agree: states of the vector engine differ" in text
    assert "zero at consensus: input 0.1" in text
    with pytest.raises(AssertionError, match="parameters: protocol.limit: must be > 0"):
        check_law(SaturatedWithForms, limit=-1.0)


class Damped(fd.Law):
    """A second-order law of one's own: u = k·(s + r) − d·v (PD consensus), e = v."""

    name = "test-damped"
    order = 2
    prescribed_time = False

    class Params(fd.LawParams):
        k: float = 1.0
        d: float = 2.0

    def input2(self, t_ns, s, r, v, received):
        return self.params.k * (s + r) - self.params.d * v, v


def test_a_second_order_law_of_one_s_own_runs_double_integrators(registries):
    check_law(Damped, k=1.0, d=2.0)
    fd.register_law(Damped)
    sc = fd.load_scenario(
        EXAMPLE1,
        {
            "agents.dynamics": "double",
            "agents.v0": [0.0, 0.0, 0.0, 0.0],
            "protocol": {"law": "test-damped"},
            "time.end": 1.0,
        },
        warn=False,
    )
    res = fd.simulate(sc)
    assert res.metrics["status"] == "ok"
    with pytest.raises(fd.ScenarioError, match="needs dynamics"):
        fd.load_scenario(EXAMPLE1, {"protocol": {"law": "test-damped"}}, warn=False)
    with pytest.raises(ValueError, match="the reference solves law 'fwat-double'"):
        fd.reference.sampled(sc)
