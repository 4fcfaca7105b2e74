"""A user's own delay and loss models through the public API: registered, run on every
engine with identical tables, refused clearly where they break the contract, and the
conformance checks failing (naming the property) on models that break it."""

from __future__ import annotations

import copy
import itertools

import numpy as np
import pandas as pd
import pytest
from pydantic import Field

import fwat_des as fd
from fwat_des.model.links import DELAYS, LOSSES
from fwat_des.model.plugins import PluginError
from fwat_des.testing import check_delay_model, check_loss_model

BASE = {
    "seed": 4,
    "time": {"tf": 0.1, "end": 0.12},
    "agents": {"n": 16, "x0": {"uniform": [0.0, 1.0]}},
    "protocol": {"law": "fwat", "eta": 3.0},
    "sampling": {"period": 1e-3},
    "topology": {"graphs": {"ring": {"generator": "cycle"}}, "schedule": [[0.0, "ring"]]},
    "log": {"every": 10},
}


class ShiftedExponential(fd.DelayModel):
    """shift + Exp(mean): written against the public API only."""

    name = "test-shifted-exp"

    class Params(fd.ModelParams):
        shift: float = Field(ge=0)
        mean: float = Field(gt=0)

    def draw(self, rng, size):
        return self.params.shift + rng.exponential(self.params.mean, size)


class EveryKth(fd.LossModel):
    """Loses each message with probability p, drawn from the link's stream."""

    name = "test-every-kth"

    class Params(fd.ModelParams):
        p: float = Field(ge=0, le=1)

    def draw(self, rng, size):
        return rng.random(size) < self.params.p


@pytest.fixture
def registered():
    fd.register_delay_model(ShiftedExponential)
    fd.register_loss_model(EveryKth)
    yield
    DELAYS.unregister(ShiftedExponential.name)
    LOSSES.unregister(EveryKth.name)


def run_scenario(delay, loss=None, **changes):
    data = copy.deepcopy(BASE)
    data["network"] = {"delay": delay, "loss": loss or {"model": "none"}}
    return fd.load_scenario(data, changes or None, warn=False)


def test_a_users_models_run_identically_on_every_engine(registered):
    delay = {"model": "test-shifted-exp", "shift": 5e-4, "mean": 1e-3}
    loss = {"model": "test-every-kth", "p": 0.2}
    for offsets, engines in (("zero", ["scalar", "vector"]), ("random", ["vector"])):
        sc = run_scenario(delay, loss, **{"sampling.offsets": offsets})
        first = fd.simulate(sc, engine="agents").messages
        assert 0.1 < (first.status == "lost").mean() < 0.3
        assert ((first.arrives_at - first.sent_at).dropna() >= 5e-4 - 1e-12).all()
        for engine in engines:
            pd.testing.assert_frame_equal(fd.simulate(sc, engine=engine).messages, first)


def test_a_users_models_pass_the_conformance_checks():
    check_delay_model(ShiftedExponential, shift=5e-4, mean=1e-3)
    check_loss_model(EveryKth, p=0.3)
    assert ShiftedExponential.name not in DELAYS  # registered for the check only


def test_a_users_parameters_are_validated_with_the_scenarios_messages(registered):
    data = copy.deepcopy(BASE)
    data["network"] = {"delay": {"model": "test-shifted-exp", "shift": -1.0}}
    with pytest.raises(fd.ScenarioError) as info:
        fd.load_scenario(data, warn=False)
    assert info.value.errors == [
        ("network.delay.shift", "must be ≥ 0"),
        ("network.delay.mean", "required by model 'test-shifted-exp'"),
    ]


def test_an_unknown_model_names_the_users_models_too(registered):
    data = copy.deepcopy(BASE)
    data["network"] = {"delay": {"model": "gamma"}}
    with pytest.raises(fd.ScenarioError) as info:
        fd.load_scenario(data, warn=False)
    ((path, message),) = info.value.errors
    assert path == "network.delay.model"
    assert message.startswith("unknown model 'gamma'; must be one of 'constant'")
    assert "'test-shifted-exp'" in message


def test_a_subclass_of_a_shipped_model_draws_with_its_own_draw():
    """A draw() written below a shipped model's block_ns() is the one that runs, on every
    engine (the banks' batched draws are for the shipped classes only)."""
    from fwat_des.model.links import UniformDelay

    class Fixed(UniformDelay):
        name = "test-fixed-uniform"

        def draw(self, rng, size):
            return np.full(size, 3e-3)

    fd.register_delay_model(Fixed)
    try:
        sc = run_scenario({"model": "test-fixed-uniform", "low": 0.0, "high": 1e-3})
        first = fd.simulate(sc, engine="agents").messages
        arrived = first[first.status != "in_flight"]
        assert np.allclose(arrived.arrives_at - arrived.sent_at, 3e-3, atol=1e-12)
        pd.testing.assert_frame_equal(fd.simulate(sc, engine="vector").messages, first)
    finally:
        DELAYS.unregister("test-fixed-uniform")


# ------------------------------------------------------------------------------------------
# refusals


class NoDraw(fd.DelayModel):
    name = "test-no-draw"


class Misnamed(fd.DelayModel):
    name = "test-misnamed"

    def draw(self, rng, size):
        return np.zeros(size)


class ModelKey(fd.LossModel):
    name = "test-model-key"

    class Params(fd.ModelParams):
        model: str = "x"

    def draw(self, rng, size):
        return np.zeros(size, dtype=bool)


@pytest.mark.parametrize(
    ("register", "cls", "fragment"),
    [
        (fd.register_delay_model, NoDraw, "it defines no draw(rng, size)"),
        (fd.register_delay_model, EveryKth, "expected a subclass of fwat_des.DelayModel"),
        (fd.register_loss_model, ShiftedExponential, "expected a subclass of fwat_des.LossModel"),
        (fd.register_loss_model, ModelKey, "parameter 'model' is the key that names the model"),
    ],
)
def test_a_model_that_breaks_the_contract_is_refused_at_registration(register, cls, fragment):
    with pytest.raises(PluginError, match=fragment.replace("(", r"\(").replace(")", r"\)")):
        register(cls)


def test_a_misnamed_or_shipped_name_is_refused():
    with pytest.raises(PluginError, match="its name attribute is 'test-misnamed'"):
        DELAYS.register("other", Misnamed)
    Misnamed.name = "uniform"
    try:
        with pytest.raises(PluginError, match="one of fwat_des's own"):
            fd.register_delay_model(Misnamed)
    finally:
        Misnamed.name = "test-misnamed"


class Negative(fd.DelayModel):
    name = "test-negative"

    def draw(self, rng, size):
        return rng.uniform(-1e-3, 1e-3, size)


class WrongShape(fd.LossModel):
    name = "test-wrong-shape"

    def draw(self, rng, size):
        return np.zeros(size + 1, dtype=bool)


def test_a_negative_delay_is_refused_naming_the_model_and_link():
    fd.register_delay_model(Negative)
    try:
        sc = run_scenario({"model": "test-negative"})
        for engine in ("agents", "vector"):
            with pytest.raises(ValueError, match=r"delay model 'test-negative' on link \d+ → \d+"):
                fd.simulate(sc, engine=engine)
    finally:
        DELAYS.unregister("test-negative")


def test_a_draw_of_the_wrong_shape_is_refused():
    fd.register_loss_model(WrongShape)
    try:
        sc = run_scenario({"model": "constant"}, {"model": "test-wrong-shape"})
        with pytest.raises(ValueError, match=r"returned shape \(257,\), not \(256,\)"):
            fd.simulate(sc, engine="agents")
    finally:
        LOSSES.unregister("test-wrong-shape")


# ------------------------------------------------------------------------------------------
# the conformance checks fail on models that break the contract, naming the property


class GlobalState(fd.DelayModel):
    name = "test-global-state"

    def draw(self, rng, size):
        return np.random.random(size) * 1e-3  # noqa: NPY002  (the global state, on purpose)


class BlockDependent(fd.DelayModel):
    name = "test-block-dependent"

    def draw(self, rng, size):
        return np.full(size, size * 1e-6)  # depends on the block size


class SameOnEveryLink(fd.LossModel):
    name = "test-same-on-every-link"

    def draw(self, rng, size):
        return np.random.default_rng(0).random(size) < 0.5  # ignores the link's stream


class Correlated(fd.DelayModel):
    """Link's own stream, plus a large term shared by every link: correlated links."""

    name = "test-correlated"

    def draw(self, rng, size):
        shared = np.random.default_rng(1).random(size)
        return (shared + 0.1 * rng.random(size)) * 1e-3


_counter = itertools.count()


class SharedCounter(fd.DelayModel):
    """Delays from one counter shared by all links: its numbers depend on which link draws
    first, which differs between engines."""

    name = "test-shared-counter"
    uses_rng = False

    def draw(self, rng, size):
        return np.array([next(_counter) % 7 for _ in range(size)], dtype=float) * 1e-4


@pytest.mark.parametrize(
    ("check", "cls", "fragment"),
    [
        (check_delay_model, GlobalState, "no global state"),
        (check_delay_model, GlobalState, "reproducible: two instances"),
        (check_delay_model, BlockDependent, "block size: blocks of 7 then 5"),
        (check_loss_model, SameOnEveryLink, "independent: links (0, 1) and (1, 0) draw the same"),
        (check_delay_model, Correlated, "independent: the rank correlation"),
        (check_delay_model, SharedCounter, "engines agree: messages of the vector engine"),
        (check_delay_model, Negative, "delay model 'test-negative' on link 0 → 1: drew"),
        (check_delay_model, NoDraw, "registers: delay model 'test-no-draw'"),
    ],
)
def test_the_conformance_check_names_the_property_that_fails(check, cls, fragment):
    with pytest.raises(AssertionError) as info:
        check(cls)
    assert fragment in str(info.value), str(info.value)
    assert cls.name not in DELAYS and cls.name not in LOSSES


# ------------------------------------------------------------------------------------------
# an installed package's model, through its entry point, in `fwat-des run`

PLUGIN = """
import numpy as np
import fwat_des as fd


class Fixed(fd.DelayModel):
    name = "test-ep-fixed"

    class Params(fd.ModelParams):
        ms: float

    def draw(self, rng, size):
        return np.full(size, self.params.ms * 1e-3)
"""


def test_an_entry_point_model_runs_in_the_cli_with_no_code_of_the_users(tmp_path):
    import os
    import subprocess
    import sys

    import tomli_w

    (tmp_path / "epdelays.py").write_text(PLUGIN)
    info = tmp_path / "epdelays-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: epdelays\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[fwat_des.delays]\ntest-ep-fixed = epdelays:Fixed\n")
    data = copy.deepcopy(BASE)
    data["agents"]["n"] = 4
    data["network"] = {"delay": {"model": "test-ep-fixed", "ms": 2.0}}
    (tmp_path / "s.toml").write_bytes(tomli_w.dumps(data).encode())
    env = {**os.environ, "PYTHONPATH": str(tmp_path)}
    cmd = [sys.executable, "-m", "fwat_des", "run", "s.toml", "--out", "o", "--no-figures"]
    done = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    msgs = pd.read_parquet(tmp_path / "o" / "messages.parquet")
    arrived = msgs[msgs.status != "in_flight"]
    assert np.allclose(arrived.arrives_at - arrived.sent_at, 2e-3, atol=1e-12)
    # and a bad parameter is the usual path: message, exit 2
    data["network"]["delay"]["ms"] = "x"
    (tmp_path / "s.toml").write_bytes(tomli_w.dumps(data).encode())
    done = subprocess.run(
        cmd + ["--overwrite"], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 2
    assert "network.delay.ms: must be a number" in done.stderr + done.stdout
