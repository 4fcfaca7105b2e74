"""What ``fwat-des check`` predicts about a run's outcome, held to runs: the residual d(tf)/d(t0)
of the sampled law (``fwat_des.scenario.predictions``), the nominal preview
(``fwat_des.output.preview``) and the delay margin of the both-delayed linear law."""

from __future__ import annotations

import math

import numpy as np
import pytest

import fwat_des as fd
from fwat_des import reference
from fwat_des.cli import main
from fwat_des.output.preview import check_diagnostics, nominal_preview
from fwat_des.output.report import check_report
from fwat_des.scenario.derived import topology_of
from fwat_des.scenario.diagnostics import diagnostics
from fwat_des.scenario.predictions import (
    NOMINAL_AUTO_S,
    delay_margin,
    residual_prediction,
    sampled_delay_limit,
)

EPS = np.finfo(float).eps
RING = {"graphs": {"r": {"generator": "cycle"}}, "schedule": [[0.0, "r"]]}
PATH = {"graphs": {"p": {"generator": "path"}}, "schedule": [[0.0, "p"]]}
STAR = {"graphs": {"s": {"generator": "star"}}, "schedule": [[0.0, "s"]]}
COMPLETE = {"graphs": {"k": {"generator": "complete"}}, "schedule": [[0.0, "k"]]}
#: the issue's case: ring of 5, fwat, η = 2, tf = 1 s, h = 1 ms, x0 = 10·U(0, 1) (seed 11)
ISSUE_X0 = tuple((10 * np.random.default_rng(11).uniform(0, 1, 5)).tolist())


def measured_ratio(sc) -> float:
    """d(tf)/d(t0) of the lock-step sampled reference (ideal network)."""
    df = reference.sampled(sc)
    assert df.attrs["status"] == "ok"
    d = df.groupby("t")["x"].agg(np.ptp)
    return float(d.loc[sc.time.tf] / d.iloc[0])


def law(name: str, gain: float) -> dict:
    return {"law": name, "kappa" if name == "pt-linear" else "eta": gain}


# --------------------------------------------------------------------------------------
# the residual at tf


# (law, gain, h, topology, n, extra overrides): rings, a path, a star, a complete graph, the
# conftest's switching schedule of three graphs with and without an empty interval
LINEAR_REGIME = [
    ("fwat", 0.6, 1e-3, RING, 5, {}),  # the issue's near-bound case: c = 1.146
    ("fwat", 0.6, 1e-2, RING, 5, {}),
    ("fwat", 1.0, 1e-3, PATH, 6, {}),
    ("fwat", 0.3, 2e-3, STAR, 7, {}),
    ("pal", 1.5, 1e-3, RING, 8, {}),
    ("pal", 0.3, 5e-3, COMPLETE, 4, {}),
    ("fwat", 1.0, 1e-3, None, 4, {"time.tf": 4.0}),
    ("fwat", 1.0, 1e-3, None, 4, {"time.tf": 4.0, "topology.empty_intervals": [[1.0, 1.5]]}),
    ("pal", 0.8, 1e-3, None, 4, {"time.tf": 4.0, "topology.empty_intervals": [[1.0, 1.5]]}),
]


@pytest.mark.parametrize(("name", "gain", "h", "topology", "n", "extra"), LINEAR_REGIME)
def test_residual_prediction_matches_the_sampled_run_in_the_linear_regime(
    make, name, gain, h, topology, n, extra
):
    """Initial spread 1e-3, so |s_i| ≤ 2e-3·degree and e^{s} = 1 + s to ~1e-3: the issue's
    factor 1.5 is far above the linearisation's error (first order in max |s_i|, times
    c·ln K ≈ 10 here: ~1e-2). The round-off floor is checked to be far below the ratio, so
    that rounding is not what is compared."""
    sections = {} if topology is None else {"topology": topology}
    sc = make(
        {
            "agents.n": n,
            "agents.x0": {"uniform": [0.0, 1e-3]},
            "protocol": law(name, gain),
            "time.tf": 1.0,
            "sampling.period": h,
            **extra,
        },
        **sections,
    )
    pred = residual_prediction(sc)
    assert pred["predicted"] and pred["method"] == "modal" and pred["linear_regime"]
    assert pred["roundoff_floor"] < pred["ratio"] / 100
    ratio = measured_ratio(sc)
    assert ratio / 1.5 <= pred["ratio"] <= 1.5 * ratio


def test_the_issue_near_bound_case_and_its_closed_form(make):
    """Ring of 5, η = 0.6 (1.15× the bound), h = 1 ms: the slowest mode's product over the
    K = 1000 samples is ∏_{m=1}^{K} (1 − c/m) = Γ(K + 1 − c)/(Γ(1 − c)·Γ(K + 1)), c = η·λ2²
    (the issue: 4.8e-5), to the product's round-off (1000 factors: ~1e-13 relative)."""
    sc = make(
        {"agents.n": 5, "agents.x0": {"uniform": [0.0, 1e-3]}, "protocol.eta": 0.6},
        topology=RING,
        time={"t0": 0.0, "tf": 1.0},
    )
    pred = residual_prediction(sc)
    c = 0.6 * (2 - 2 * math.cos(2 * math.pi / 5)) ** 2
    K = 1000
    closed = math.exp(math.lgamma(K + 1 - c) - math.lgamma(1 - c) - math.lgamma(K + 1))
    assert math.gamma(1 - c) < 0  # (the product itself is negative: its modulus)
    assert pred["segments"][0]["slow_factor"] == pytest.approx(closed, rel=1e-10)
    assert pred["slow_ratio"] == pytest.approx(4.8e-5, rel=0.01)
    assert not pred["meets"]


@pytest.mark.parametrize(
    ("topology", "n", "extra"),
    [
        (RING, 5, {"time.tf": 1.0, "sampling.period": 2e-3}),
        (PATH, 6, {"time.tf": 1.0, "sampling.period": 2e-3}),
        (
            None,
            4,
            {"time.tf": 4.0, "sampling.period": 1e-2, "topology.empty_intervals": [[1.0, 1.5]]},
        ),
    ],
)
def test_pt_linear_prediction_is_exact(make, topology, n, extra):
    """pt-linear is linear: its sampled factors are exactly 1 − g·dt·λ, and the modal product
    is the run up to rounding. x0 has mean zero, so each sample rounds the state at
    ~(degree + 3)·ε of the disagreement's own size (L·x, the gain, the update), and the rest
    of the product damps that error as it damps the disagreement: over K samples the relative
    error is ≲ (degree + 3)·K·ε, checked below to be under 1e-12 before the prediction is held
    to 1e-12 (the end window, c = κ·λmax ≤ 3.2, amplifies by at most |1 − c| = 2.2 at the last
    sample, on the fastest mode only: inside the margin of the worst-case sum)."""
    x0 = np.random.default_rng(5).uniform(-1, 1, n)
    x0 -= x0.mean()
    sections = {} if topology is None else {"topology": topology}
    sc = make(
        {"agents.n": n, "agents.x0": x0.tolist(), "protocol": law("pt-linear", 0.8), **extra},
        **sections,
    )
    pred = residual_prediction(sc)
    assert pred["exact"]
    ratio = measured_ratio(sc)
    K = round((sc.time.tf - sc.time.t0) / sc.sampling.period)
    assert (2 + 3) * K * EPS < 1e-12
    assert pred["ratio"] == pytest.approx(ratio, rel=1e-12, abs=0)


@pytest.mark.parametrize(
    ("eta", "n", "topology", "tf"),
    [(2.0, 5, RING, 1.0), (3.0, 4, None, 4.0)],
)
def test_roundoff_floor_predicts_what_rounding_leaves(make, eta, n, topology, tf):
    """Where the end window amplifies rounding (c = η·λmax² = 26 and 35: ∏|1 − c/m| = 6e6
    and 2e9) the linear prediction is far below what the run leaves; the floor ε·A·scale/d0
    gives its order of magnitude (not a bound). What a run leaves is a sum of roundings of
    either sign, so one run may leave far less (they cancel: with numpy 2.4 one of these runs
    left 1/20 of the floor); over five seeds of x0 the largest reaches a tenth of the floor,
    and none exceeds ten times the floor by more than a sample's count of roundings against the
    floor's one: 3·d (d the largest degree: each of d terms e^{s_i} − e^{s_j}, two exponentials
    and a difference)."""
    sections = {} if topology is None else {"topology": topology}
    quotients = []
    for seed in range(1, 6):
        sc = make(
            {
                "seed": seed,
                "agents.n": n,
                "agents.x0": {"uniform": [0.0, 1e-3]},
                "protocol.eta": eta,
                "time.tf": tf,
            },
            **sections,
        )
        pred = residual_prediction(sc)
        ratio = measured_ratio(sc)
        assert pred["ratio"] < ratio / 1000
        quotients.append(ratio / pred["roundoff_floor"])
    topo = topology_of(sc)
    d = max(max(map(len, topo.neighbours_of_segment(k))) for k in range(len(topo.segments)))
    assert max(quotients) >= 1 / 10
    assert max(quotients) <= 10 * 3 * d
    assert not pred["meets"]
    lines = check_report(sc, diagnostics(sc))
    assert any("round-off alone may leave more than the residual" in line for line in lines)


def test_suggested_eta_and_h_meet_the_tolerance(make):
    """The near-bound ring misses 1e-6 (ratio 5e-5); the suggested η and h are the slowest
    mode's to leading order, so the run at either is held to the tolerance with the same
    factor 1.5 as the prediction itself."""
    base = {"agents.n": 5, "agents.x0": {"uniform": [0.0, 1e-3]}, "protocol.eta": 0.6}
    sc = make({**base, "time.tf": 1.0}, topology=RING)
    sug = residual_prediction(sc, 1e-6)["suggest"]
    assert sug["gain_name"] == "eta" and sug["gain"] > 0.6 and sug["h"] < 1e-3
    at_eta = make({**base, "time.tf": 1.0, "protocol.eta": sug["gain"]}, topology=RING)
    assert measured_ratio(at_eta) <= 1.5e-6
    assert residual_prediction(at_eta, 1e-6)["meets"]
    # (29 000 samples: log one in 1000; the row at tf is always logged)
    at_h = make(
        {**base, "time.tf": 1.0, "sampling.period": sug["h"], "log.every": 1000}, topology=RING
    )
    assert measured_ratio(at_h) <= 1.5e-6


def test_residual_not_predicted_is_said(make):
    linear = make({"protocol": {"law": "linear", "k": 1.0}})
    assert residual_prediction(linear) == {
        "predicted": False,
        "tolerance": 1e-6,
        "reason": "law linear has no prescribed time",
    }
    lines = check_report(linear, diagnostics(linear))
    assert "residual at tf: not predicted (law linear has no prescribed time)" in lines
    flat = make({"agents.x0": [1.0, 1.0, 1.0, 1.0]})
    assert residual_prediction(flat)["reason"] == "no initial disagreement"


def test_large_scenarios_get_the_slowest_mode_estimate(make):
    """Beyond MODAL_MAX_AGENTS the prediction is the slowest mode's product. On the complete
    graph every non-zero mode is λ = n, so the disagreement is that one mode and the estimate
    is the linearised run: c = η·n = 1.5 (a residual ~K^{−1.5} far above the round-off floor),
    spread 1e-5 so that |s_i| ≤ n·1e-5 = 4e-3, and the factor 1.5 as for the modal
    prediction."""
    n = 401
    sc = make(
        {
            "agents.n": n,
            "agents.x0": {"uniform": [0.0, 1e-5]},
            "protocol": law("pal", 1.5 / n),
            "time.tf": 1.0,
            "log.every": 100,
        },
        topology=COMPLETE,
    )
    pred = residual_prediction(sc)
    assert pred["method"] == "slowest mode" and pred["linear_regime"]
    assert pred["ratio"] == pred["slow_ratio"]
    assert pred["roundoff_floor"] < pred["ratio"] / 100
    ratio = measured_ratio(sc)
    assert ratio / 1.5 <= pred["ratio"] <= 1.5 * ratio


# --------------------------------------------------------------------------------------
# the nominal preview


def test_nominal_preview_reports_the_issue_case_diverging_at_4_ms(make, tmp_path, capsys):
    sc = make(
        {"agents.n": 5, "agents.x0": list(ISSUE_X0), "protocol.eta": 2.0, "time.tf": 1.0},
        topology=RING,
    )
    assert not diagnostics(sc)["first_sample"]["overshoots"]  # what check said before
    nom = check_diagnostics(sc)["nominal"]  # plain check: cheap enough to run
    assert nom["ran"] and nom["status"] == "diverged" and nom["diverged_at"] == 0.004
    assert nom["disagreement_at_tf"] is None and nom["average_drift"] is None
    assert fd.simulate(sc).metrics["diverged_at"] == 0.004  # and the engine agrees
    lines = check_report(sc, check_diagnostics(sc))
    assert any(
        line.startswith("nominal run") and "DIVERGES at t = 0.004 s" in line for line in lines
    )


def test_nominal_preview_is_the_ideal_networks_run(make):
    """The preview's numbers are the engine's on the ideal network. The two differ only in
    the order of their sums (per agent, per matrix): ≤ (degree + 2)·ε·max|x| per sample, K
    samples, amplified by the end window's A = ∏|1 − c/m| (``roundoff_amplification``):
    d(tf) agrees to that over d(tf); the drift (~ε) to the same absolute amount; max |u| (at
    the first samples, before any amplification) to K·ε relative."""
    base = {"agents.x0": {"uniform": [0.0, 0.5]}, "protocol.eta": 1.0}
    sc = make(base)  # conftest's BASE: three graphs switching, tf = 4 s, h = 1 ms
    nom = nominal_preview(sc)
    ideal = fd.simulate(sc).metrics
    assert nom["status"] == "ok"
    K, amp = 4000, diagnostics(sc)["roundoff_amplification"]
    absolute = K * (2 + 2) * EPS * 0.5 * amp
    assert absolute < 1e-3 * nom["disagreement_at_tf"]  # the bound says something
    assert abs(nom["disagreement_at_tf"] - ideal["disagreement_at_tf"]) <= absolute
    assert abs(nom["average_drift"] - ideal["average_drift"]) <= absolute
    assert nom["max_abs_input"] == pytest.approx(ideal["max_abs_input"], rel=K * EPS)
    lossy = make(
        {
            **base,
            "network.loss": {"model": "bernoulli", "p": 0.5},
            "network.delay": {"model": "constant", "value": 0.01},
        }
    )
    previewed = nominal_preview(lossy)  # the network does not enter the preview
    assert previewed == {**nom, "wall_s": previewed["wall_s"]}


def test_a_law_the_reference_cannot_run_is_said_not_previewed(make, capsys):
    class NoMatrix(fd.Law):
        name = "test-no-matrix"
        prescribed_time = False

        def input(self, t_ns, s, rel, received):
            return s

    from fwat_des.model import plugins

    fd.register_law(NoMatrix)
    try:
        sc = make({"protocol": {"law": "test-no-matrix"}})
        nom = check_diagnostics(sc)["nominal"]
        assert not nom["ran"] and "has no matrix form" in nom["reason"]
        lines = check_report(sc, check_diagnostics(sc))
        assert any(
            line.startswith("nominal run: not previewed (law 'test-no-matrix'") for line in lines
        )
    finally:
        plugins.REGISTRIES["law"].unregister("test-no-matrix")


def test_plain_check_skips_a_costly_preview_and_nominal_forces_it(make):
    """The cost estimate is samples·(6e-5 + 1.5e-7·(n + edges)) s + 1e-6 s per logged value
    (``fwat_des.scenario.predictions``); 200 agents for 4 s at h = 1 ms: ~0.5 s of loop and
    ~1 s of log rows, so plain check leaves it out (and the preview costs about that)."""
    sc = make({"agents.n": 200, "protocol.eta": 30.0}, topology=RING)
    d = check_diagnostics(sc)
    assert d["nominal_cost_s"] > NOMINAL_AUTO_S
    assert not d["nominal"]["ran"] and "--nominal runs it" in d["nominal"]["reason"]
    assert check_diagnostics(sc, nominal=True)["nominal"]["ran"]
    assert check_diagnostics(sc, nominal=False)["nominal"] == {
        "ran": False,
        "reason": "not asked for",
    }


@pytest.mark.slow
def test_the_cost_estimate_bounds_the_preview(make):
    """A preview estimated at NOMINAL_AUTO_S takes less than a second (the estimate's
    constants are twice the ones measured on a loaded 2-core machine)."""
    sc = make({"agents.n": 50, "log.every": 1, "time.tf": 2.0}, topology=RING)
    est = diagnostics(sc)["nominal_cost_s"]
    assert 0.1 < est <= NOMINAL_AUTO_S
    assert nominal_preview(sc)["wall_s"] < 1.0


# --------------------------------------------------------------------------------------
# the command line


def test_check_residual_tol_and_nominal_options(make, tmp_path, capsys):
    path = tmp_path / "ring.toml"
    x0 = ", ".join(repr(v) for v in ISSUE_X0)
    path.write_text(
        "[time]\ntf = 1.0\n[agents]\nn = 5\n"
        f"x0 = [{x0}]\n"
        '[protocol]\nlaw = "fwat"\neta = 2.0\n[sampling]\nperiod = 1e-3\n'
        '[topology]\ngraphs = { r = { generator = "cycle" } }\nschedule = [[0.0, "r"]]\n',
        encoding="utf-8",
    )
    assert main(["check", str(path)]) == 0  # plain check: cheap enough to preview
    assert "DIVERGES at t = 0.004 s" in capsys.readouterr().out
    assert main(["check", str(path), "--residual-tol", "1e-8", "--nominal"]) == 0
    out = capsys.readouterr().out
    assert "residual at tf: predicted d(tf)/d(t0) = " in out
    assert "DIVERGES at t = 0.004 s" in out
    assert (
        main(
            [
                "check",
                str(path),
                "--set",
                "agents.x0={uniform = [0.0, 1e-3]}",
                "--set",
                "protocol.eta=0.6",
                "--residual-tol",
                "1e-8",
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert "warning: above the residual tolerance 1e-08: η ≥ " in out
    for bad in ("abc", "0", "-1e-6", "nan", "inf"):
        args = ["check", str(path), f"--residual-tol={bad}", "--set", "protocol.eta=-1"]
        assert main(args) == 2
        err = capsys.readouterr()
        assert f"--residual-tol: must be a number > 0, got {bad!r}" in err.err
        assert "protocol.eta: must be > 0" in err.err  # every problem at once
        assert err.out == ""


# --------------------------------------------------------------------------------------
# the delay margin of the both-delayed linear law


@pytest.mark.parametrize("d", range(13))
def test_sampled_delay_limit_is_where_the_roots_leave_the_unit_circle(d):
    """z^{d+1} − z^d + a = 0: the largest root modulus crosses 1 at a = 2 sin(π/(2(2d+1))),
    found here by bisection on numpy's roots (to 1e-12 in a; root moduli are accurate to
    ~1e-14 at these degrees), and the crossing root sits at angle π/(2d + 1)."""

    def radius(a: float) -> float:
        coeffs = np.zeros(d + 2)
        coeffs[0], coeffs[1] = 1.0, -1.0
        coeffs[-1] += a
        return float(np.abs(np.roots(coeffs)).max())

    lo, hi = 1e-9, 2.0
    assert radius(lo) < 1 and radius(hi) >= 1 - 1e-12
    while hi - lo > 1e-12:
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if radius(mid) < 1 else (lo, mid)
    assert sampled_delay_limit(d) == pytest.approx((lo + hi) / 2, abs=1e-9)
    a = sampled_delay_limit(d)
    coeffs = np.zeros(d + 2)
    coeffs[0], coeffs[1] = 1.0, -1.0
    coeffs[-1] += a
    roots = np.roots(coeffs)
    on_circle = roots[np.argmax(np.abs(roots))]
    assert abs(abs(on_circle) - 1) < 1e-9
    assert abs(np.angle(on_circle)) == pytest.approx(math.pi / (2 * d + 1), abs=1e-6)
    if d:  # large d: the continuous-time margin π/(2d) (a = h·k·λ, τ = d·h)
        assert math.pi / (2 * d + 1) * (1 - 1 / (2 * d)) < a < math.pi / (2 * d + 1) * 1.01


def as_sent(sc):
    """The scenario with ``sensing.self = "as_sent"`` (the key of the both-delayed mode)."""
    return sc.model_copy(update={"sensing": sc.sensing.model_copy(update={"self": "as_sent"})})


def test_delay_margin_in_the_both_delayed_mode(make):
    """Path of 4 (λmax = 2 + √2), k = 1, h = 1 ms, τ = 0.3 s: π/(2kλmax) = 0.4601 s, d = 301,
    h·k·λmax = 3.414e-3 against 2 sin(π/1206) = 5.210e-3 (inside); the sampled margin is the
    largest d whose limit exceeds 3.414e-3, times h."""
    base = {
        "protocol": {"law": "linear", "k": 1.0},
        "sensing.mode": "messages",
        "network.delay": {"model": "constant", "value": 0.3},
    }
    sc = make(base, topology=PATH)
    assert delay_margin(sc) is None  # the current mode: no margin (it converges for any τ)
    dm = delay_margin(as_sent(sc))
    lmax = 2 + math.sqrt(2)
    assert dm["continuous_margin_s"] == pytest.approx(math.pi / (2 * lmax), rel=1e-12)
    assert dm["inside_continuous"] and dm["inside_sampled"]
    assert dm["samples_delay"] == 301
    assert dm["hk_lambda_max"] == pytest.approx(1e-3 * lmax, rel=1e-12)
    d_max = round(dm["sampled_margin_s"] / 1e-3)
    assert sampled_delay_limit(d_max) > dm["hk_lambda_max"] >= sampled_delay_limit(d_max + 1)
    outside = delay_margin(as_sent(make({**base, "network.delay.value": 0.5}, topology=PATH)))
    assert not outside["inside_continuous"] and not outside["inside_sampled"]
    lines = check_report(as_sent(sc), diagnostics(as_sent(sc)))
    assert any(line.startswith("delay margin (linear, both states delayed") for line in lines)
    assert any("d = ⌊τ/h⌋ + 1 = 301 samples" in line and "(inside;" in line for line in lines)
