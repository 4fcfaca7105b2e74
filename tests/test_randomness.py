"""Statistics of the link models, keyed streams and determinism."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from conftest import BASE, make_scenario

import fwat_des as fd
from fwat_des.engine.clocks import sample_times
from fwat_des.engine.cohorts.banks import directed_link_keys
from fwat_des.engine.network import Network
from fwat_des.engine.simulation import Simulation
from fwat_des.model import streams as streams_module
from fwat_des.model.links import DELAYS
from fwat_des.model.streams import KINDS, BufferedDraws, StreamBank, seed_words, stream
from fwat_des.scenario.initial import initial_states

LONG = {"time": {"tf": 4.0, "end": 8.0}, "log": {"every": 100}}


def test_bernoulli_loss_rate_within_4_sigma(make):
    p = 0.3
    res = fd.simulate(make(network={"loss": {"model": "bernoulli", "p": p}}, **LONG))
    n = res.metrics["messages_sent"]
    lost = res.metrics["messages_lost"]
    sigma = math.sqrt(n * p * (1 - p))
    assert n > 40_000
    assert abs(lost - n * p) < 4 * sigma


def test_gilbert_elliott_stationary_loss_rate(make):
    p_gb, p_bg = 0.02, 0.08
    res = fd.simulate(
        make(network={"loss": {"model": "gilbert_elliott", "p_gb": p_gb, "p_bg": p_bg}}, **LONG)
    )
    rate = res.metrics["messages_lost"] / res.metrics["messages_sent"]
    assert rate == pytest.approx(p_gb / (p_gb + p_bg), abs=0.03)
    # losses come in bursts: runs of consecutive losses on one link average 1 / p_bg
    m = res.messages[(res.messages.src == 0) & (res.messages.dst == 3)].sort_values("sent_at")
    lost = (m.status == "lost").to_numpy()
    starts = np.flatnonzero(lost[1:] & ~lost[:-1]).size + int(lost[0])
    assert lost.sum() / starts == pytest.approx(1 / p_bg, rel=0.25)


def test_same_seed_identical_frames(make):
    net = {
        "delay": {"model": "uniform", "low": 0.0, "high": 0.003},
        "loss": {"model": "bernoulli", "p": 0.2},
    }
    kw = {
        "network": net,
        "sampling": {"period": 1e-3, "offsets": "random", "jitter": 1e-4},
        "sensing": {"noise": 1e-3},
    }
    a = fd.simulate(make(**kw))
    b = fd.simulate(make(**kw))
    pd.testing.assert_frame_equal(a.states, b.states, check_exact=True)
    pd.testing.assert_frame_equal(a.messages, b.messages, check_exact=True)
    pd.testing.assert_frame_equal(a.events, b.events, check_exact=True)
    c = fd.simulate(make({"seed": 2}, **kw))
    assert not a.messages.status.equals(c.messages.status)


def test_streams_are_keyed_per_entity(make):
    """Adding an agent or a link override leaves every other entity's draws unchanged."""
    sc4 = make(agents={"n": 4, "x0": {"uniform": [0.0, 1.0]}})
    sc5 = make(
        agents={"n": 5, "x0": {"uniform": [0.0, 1.0]}},
        topology={
            "graphs": {"g": {"edges": [[0, 1], [1, 2], [2, 3], [3, 4]]}},
            "schedule": [[0.0, "g"]],
        },
    )
    assert np.array_equal(initial_states(sc4)["x"], initial_states(sc5)["x"][:4])
    net = {"delay": {"model": "uniform", "low": 0.0, "high": 1.0}}
    a = Network(make(network=net))
    b = Network(
        make(
            network={
                **net,
                "links": [{"src": 2, "dst": 3, "loss": {"model": "bernoulli", "p": 0.5}}],
            }
        )
    )
    da = [a.link(0, 1).fate() for _ in range(5)]
    db = [b.link(0, 1).fate() for _ in range(5)]
    assert da == db
    assert [a.link(1, 0).fate() for _ in range(5)] != da  # each direction its own stream


def test_offsets_and_jitter_sample_times(make):
    sc = make(sampling={"period": 1e-3, "offsets": "random", "jitter": 2e-4})
    sim = Simulation(sc)
    times = [np.array(list(sample_times(sim, i))) for i in range(4)]
    offsets = [t[0] for t in times]
    assert len(set(offsets)) == 4
    for t in times:
        assert np.all(np.diff(t) > 0)
        k = np.arange(len(t))
        resid = t - (t[0] + k * 1_000_000)
        assert np.abs(resid).max() <= 2 * 200_000 + 1  # jitter within its half-width (both ends)
    fixed = make(sampling={"period": 1e-3, "offsets": [0.0, 1e-4, 2e-4, 9e-4]})
    sim = Simulation(fixed)
    assert [next(iter(sample_times(sim, i))) for i in range(4)] == [0, 100_000, 200_000, 900_000]


def test_each_agents_instants_come_from_its_own_streams(make, monkeypatch):
    """The clocks work every agent's instants out together, a block of samples at a time, and
    let a block go once every agent has read it: agent i's instants are still those of its own
    ``offset`` and ``jitter`` streams, written out here draw by draw, over several blocks (the
    offset streams made three at a time here: a batch boundary among the four agents)."""
    from fwat_des.engine import clocks
    from fwat_des.engine.clocks import JITTER_BLOCK

    monkeypatch.setattr(clocks, "_SEEDED_AT_ONCE", 3)

    h, jit = 1_000_000, 300_000
    sc = make(
        sampling={"period": 1e-3, "offsets": "random", "jitter": 3e-4},
        time={"t0": 0.0, "tf": 1.0, "end": (2 * JITTER_BLOCK + 9) * 1e-3},
    )
    sim = Simulation(sc)
    iters = [sample_times(sim, i) for i in range(4)]
    got: list[list[int]] = [[] for _ in range(4)]
    for _ in range(2 * JITTER_BLOCK + 9):  # (the agents read in turn, as their processes do)
        for i, it in enumerate(iters):
            got[i] += [t for t in [next(it, None)] if t is not None]
    assert not sim.clocks._blocks  # (every block read by every agent: let go)
    for i in range(4):
        base = min(int(stream(sc.seed, "offset", i).integers(0, h)), h - 1)
        want, prev = [], -1
        for k, d in enumerate(stream(sc.seed, "jitter", i).uniform(-1, 1, 3 * JITTER_BLOCK)):
            t = max(base + k * h + round(d * jit), 0, prev + 1)
            if t > sim.end_ns:
                break
            want.append(t)
            prev = t
        assert got[i] == want and len(want) > 2 * JITTER_BLOCK


# ---------------------------------------------------------------------------------------------
# many streams at once (the vector engine): the same generators and the same draws


@pytest.mark.parametrize("seed", [0, 1, 7, 2**40 + 3, 12345678901234567890, 2**130 + 5])
def test_seed_words_are_numpys_seed_sequence_state(seed):
    """(2**130 + 5: a seed of five words, one more than the pool: the constant words mixed in
    after the pool is filled, as the kind is.)"""
    ids = np.array([[0, 1], [5, 7], [999, 3], [0, 0], [2**31, 17], [2**32 - 1, 4]])
    words = seed_words(seed, "delay", ids)
    for w, (i, j) in zip(words, ids.tolist(), strict=True):
        ref = np.random.SeedSequence(seed, spawn_key=(KINDS["delay"], i, j))
        np.testing.assert_array_equal(w, ref.generate_state(4, np.uint64))
    one = seed_words(seed, "noise", np.arange(4).reshape(4, 1))
    for i in range(4):
        ref = np.random.SeedSequence(seed, spawn_key=(KINDS["noise"], i))
        np.testing.assert_array_equal(one[i], ref.generate_state(4, np.uint64))


@pytest.mark.parametrize("kind", ["delay", "loss"])
def test_link_streams_hand_out_each_links_own_stream(kind):
    """The agents engine's links seeded together: each generator draws what ``stream`` of
    its link draws, for a link among the keys and outside them; nothing is seeded before
    the first link asks."""
    n, seed = 50, 2**40 + 3
    pairs = [(0, 1), (1, 0), (3, 49), (49, 3), (7, 8), (8, 7)]
    keys = np.array(sorted(i * n + j for i, j in pairs), dtype=np.int64)
    banked = streams_module.LinkStreams(seed, kind, keys, n)
    assert banked._words is None
    for i, j in [*pairs, (2, 5), (49, 48)]:  # (the last two: not among the keys)
        got = banked.get(i, j).random(7)
        np.testing.assert_array_equal(got, stream(seed, kind, i, j).random(7))
    assert banked._words is not None and len(banked._words) == len(keys)


def test_a_networks_links_draw_the_same_fates_seeded_together_or_one_by_one():
    sc = make_scenario(
        network={
            "delay": {"model": "uniform", "low": 0.0, "high": 0.002},
            "loss": {"model": "bernoulli", "p": 0.3},
        }
    )
    topology = Simulation(sc).topology
    together, alone = Network(sc, directed_link_keys(topology)), Network(sc)
    assert together.streams is not None and alone.streams is None
    for i, j in [(0, 1), (1, 0), (2, 3), (3, 2)]:
        a, b = together.link(i, j), alone.link(i, j)
        assert [a.fate() for _ in range(300)] == [b.fate() for _ in range(300)]


@pytest.mark.parametrize(("chunk", "span"), [(None, None), (5, None), (None, 1), (None, 90)])
@pytest.mark.parametrize("seed", [0, 1, 2**32 - 1, 2**40 + 3, 2**64 - 1, 12345678901234567890123])
def test_pcg64_rows_are_numpys_pcg64(seed, chunk, span, monkeypatch):
    """The bank's own PCG64 stepping gives Generator(PCG64(SeedSequence(...))).random()'s
    doubles bit for bit, for seeds of one to three words and ids up to 2³² − 1, drawn in
    pieces of any length and for any subset of streams; rows stepped all at once or a few
    at a time (``chunk``: pcg.CHUNK, 2¹⁶ rows, made 5), and steps one at a time (``span``:
    pcg.SPAN made 1) or several at once (made 90: 2 to 32 steps for 42 to 1 rows; the
    default gives up to 32 here)."""
    from fwat_des.model import pcg as pcg_module
    from fwat_des.model.pcg import PCG64Rows
    from fwat_des.model.streams import streams

    if chunk is not None:
        monkeypatch.setattr(pcg_module, "CHUNK", chunk)
    if span is not None:
        monkeypatch.setattr(pcg_module, "SPAN", span)

    rng = np.random.default_rng(seed % 2**32)
    ids = np.concatenate([rng.integers(0, 2**32, size=(40, 2)), [[0, 0], [2**32 - 1, 1]]])
    pcg = PCG64Rows(seed_words(seed, "delay", ids))
    refs = streams(seed, "delay", ids)
    for k in (1, 3, 70, 2, 0, 33, 5):
        rows = np.sort(rng.choice(len(ids), size=rng.integers(1, len(ids) + 1), replace=False))
        got = pcg.doubles(rows, k)
        want = np.stack([refs[r].random(k) for r in rows.tolist()], axis=1)
        assert got.tobytes() == want.tobytes()


def _uniform(r, out):
    r.random(out=out)


@pytest.mark.parametrize(
    ("raw", "vectorised"),
    [
        (_uniform, False),
        (_uniform, True),  # the bank steps the streams itself: no Generator objects
        (lambda r, out: r.standard_exponential(out=out), False),
        (lambda r, out: r.standard_normal(out=out), False),
    ],
    ids=["uniform", "uniform-pcg-rows", "exponential", "normal"],
)
@pytest.mark.parametrize("block", [2, 7, 256])
def test_stream_bank_hands_out_what_each_stream_would(raw, vectorised, block, monkeypatch):
    """Rows asked for 0–3 draws at a time, in random subsets, get exactly the values a
    BufferedDraws on ``stream(seed, kind, *ids)`` hands out, whatever the block size — also
    when the bank steps the uniform streams itself (``uniform=True``, which it does from
    ``PCG_ROWS_FROM`` rows on: here from any number), and when a refill draws its rows into
    several tiles (two rows a tile here)."""
    ids = np.array([[0, 1], [5, 7], [999, 3], [0, 0], [2**31, 17]])
    monkeypatch.setattr(streams_module, "PCG_ROWS_FROM", 0 if vectorised else 10**9)
    monkeypatch.setattr(streams_module, "_TILE", 2)
    bank = StreamBank(3, "loss", ids, raw, block=block, uniform=vectorised)
    assert (bank._pcg is not None) == vectorised

    def sample(rng, size):
        out = np.empty(size)
        raw(rng, out)
        return out

    refs = [BufferedDraws(stream(3, "loss", *row), sample) for row in ids.tolist()]
    rng = np.random.default_rng(0)
    for _ in range(150):
        rows = np.sort(rng.choice(len(ids), size=rng.integers(1, len(ids) + 1), replace=False))
        k = rng.integers(0, min(3, block) + 1, size=len(rows))
        out = bank.take(rows, k)
        for r, kk, o in zip(rows.tolist(), k.tolist(), out, strict=True):
            assert list(o[:kk]) == [refs[r].next() for _ in range(kk)]


def test_stream_bank_scales_raw_draws_like_the_scalar_model():
    spec = fd.load_scenario(
        {**BASE, "network": {"delay": {"model": "uniform", "low": 0.001, "high": 0.004}}},
        warn=False,
    ).network.delay
    model = DELAYS["uniform"](spec, stream(9, "delay", 0, 1))
    bank = StreamBank(9, "delay", np.array([[0, 1]]), model.raw, block=5, scale=model.scale)
    got = [float(bank.take(np.array([0]))[0, 0]) for _ in range(12)]
    want = model.sample(model.rng, 12).tolist()
    assert got == want
    assert all(0.001 <= v < 0.004 for v in got)


@pytest.mark.parametrize("block", [3, 16])
def test_stream_bank_block_takes_are_the_streams_draws(block):
    """``take_block`` (k draws of many rows, rows side by side) hands out each row's next
    draws, at equal positions (its slice path) and unequal ones (its fallback)."""
    ids = np.array([[0, 1], [1, 0], [4, 2], [2, 4]])
    uniforms = lambda r, out: r.random(out=out)  # noqa: E731
    bank = StreamBank(5, "delay", ids, uniforms, block=block)
    refs = [BufferedDraws(stream(5, "delay", *row), lambda r, n: r.random(n)) for row in ids]
    order = np.array([2, 0, 3, 1])  # the rows in another order than the bank's
    for k, rows in [(2, order), (1, order[:2]), (block, order), (1, order), (block - 1, order)]:
        out = bank.take_block(rows, k)
        assert out.shape == (k, len(rows))
        for col, r in enumerate(rows.tolist()):
            assert out[:, col].tolist() == [refs[r].next() for _ in range(k)]


@pytest.mark.parametrize("block", [2, 3, 5])
def test_a_bank_refilled_whole_draws_into_its_buffer_the_streams_values(block, monkeypatch):
    """A stepped bank whose rows all run out together (every link sends at every instant)
    draws straight into its buffer, scaled there: each row still gets its own stream's
    values, scaled as the model scales them, at every refill (takes of 1 to ``block``
    draws of every row, the rows asked in the bank's order and another)."""
    monkeypatch.setattr(streams_module, "PCG_ROWS_FROM", 0)
    ids = np.array([[0, 1], [1, 0], [4, 2], [2, 4], [7, 3]])
    scale = lambda v: 0.5 + 3.0 * v  # noqa: E731 (an affine map, as Generator.uniform's)
    uniforms = lambda r, out: r.random(out=out)  # noqa: E731
    bank = StreamBank(5, "delay", ids, uniforms, block=block, scale=scale, uniform=True)
    refs = [BufferedDraws(stream(5, "delay", *row), lambda r, n: r.random(n)) for row in ids]
    every, other = np.arange(len(ids)), np.array([3, 0, 4, 1, 2])
    for step in range(12):
        k = 1 + step % block
        rows = every if step % 3 else other
        out = bank.take_block(rows, k)
        for col, r in enumerate(rows.tolist()):
            assert out[:, col].tolist() == [scale(refs[r].next()) for _ in range(k)]


@pytest.mark.parametrize(("key", "dim"), [("x0", 1), ("v0", 1), ("position0", 2)])
def test_uniform_initial_states_are_each_agents_own_stream(key, dim):
    """Drawn for every agent at once, agent i's initial value is still
    ``stream(seed, kind, i).uniform(low, high, size=dim)`` — exactly."""
    from fwat_des.scenario.initial import _draw
    from fwat_des.scenario.schema_types import Uniform

    spec = Uniform(uniform=(-2.5, 7.0))
    got = _draw(spec, key, 11, 300, dim)
    want = np.array([stream(11, key, i).uniform(-2.5, 7.0, size=dim) for i in range(300)])
    assert got.tobytes() == (want[:, 0] if dim == 1 else want).tobytes()


@pytest.mark.parametrize(
    "loss",
    [
        {"model": "bernoulli", "p": 0.2},
        {"model": "gilbert_elliott", "p_gb": 0.1, "p_bg": 0.3, "loss_good": 0.02, "loss_bad": 0.6},
    ],
)
@pytest.mark.parametrize("engine", ["auto", "agents"])
def test_a_run_is_the_same_whether_the_links_streams_are_stepped_in_numpy(
    loss, engine, monkeypatch
):
    """Large networks step their links' uniform streams in numpy (PCG64Rows), small ones
    through a Generator per link: forced either way, the same run gives the same tables."""
    sc = make_scenario(
        {"time.end": 0.4},
        network={"delay": {"model": "uniform", "low": 0.0, "high": 0.003}, "loss": loss},
    )
    runs = []
    for rows_from in (0, 10**9):  # every bank stepped in numpy; none
        monkeypatch.setattr(streams_module, "PCG_ROWS_FROM", rows_from)
        runs.append(fd.simulate(sc, engine=engine))
    stepped, per_link = runs
    assert len(stepped.messages) > 1000 and (stepped.messages["status"] == "lost").any()
    pd.testing.assert_frame_equal(stepped.messages, per_link.messages)
    pd.testing.assert_frame_equal(stepped.states, per_link.states)
