"""Conformance of a user's law, in the style of scikit-learn's ``check_estimator``.

:func:`check_law` runs a law class through every property fwat_des holds its own laws to
and raises one :class:`AssertionError` naming each property that fails, with the numbers.

>>> from fwat_des.testing import check_law
>>> check_law(MyLaw, k=2.0, limit=0.5)   # doctest: +SKIP
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from ..model.law_base import in_order_sum

#: the round-off allowed between the lock-step oracle and the DES, in ulp of the state scale
#: per sample: the DES sums each agent's neighbours one by one, the oracle multiplies by L,
#: so the relative sums differ by at most (degree + 2) ulp per sample (degree 2 on the
#: check's ring); over K samples of a law that does not amplify differences (a consensus
#: law contracts them) that is at most K·(degree + 2)·eps. The check allows 10 times that.
ORACLE_ULPS_PER_SAMPLE = 10 * (2 + 2)


def _scenario(cls: Any, params: dict[str, Any], n: int, **changes: Any) -> dict[str, Any]:
    """A small scenario on a ring of ``n`` agents, for law ``cls``: h = 1 ms, tf = 0.2 s
    (a second-order law: tf = 1 s, for its tracking phase), 50 samples beyond."""
    second = cls.order == 2
    tf = 1.0 if second else 0.2
    data: dict[str, Any] = {
        "name": f"check-{cls.name}",
        "seed": 5,
        "time": {"t0": 0.0, "tf": tf, "end": tf + 0.05},
        "agents": {
            "n": n,
            "dynamics": "double" if second else "single",
            "x0": {"uniform": [0.0, 1.0]},
        },
        "protocol": {"law": cls.name, **params},
        "sampling": {"period": 1e-3},
        "topology": {"graphs": {"ring": {"generator": "cycle"}}, "schedule": [[0.0, "ring"]]},
        "network": {"delay": {"model": "uniform", "low": 0.0, "high": 2e-3}},
        "log": {"every": 5},
    }
    if second:
        data["agents"]["v0"] = {"uniform": [0.0, 0.5]}
    from ..scenario.load import apply_overrides

    return apply_overrides(data, changes)


def _engines(cls: Any) -> list[str]:
    """The engines that claim the law: the agents engine always; the scalar engine for a
    first-order law; the vector engine for one with its own ``inputs`` (``inputs2`` for a
    second-order law)."""
    out = ["agents"]
    if cls.order == 1:
        out.append("scalar")
    if cls.has_inputs:
        out.append("vector")
    return out


def _first_difference(a: Any, b: Any) -> str:
    """Where two tables first differ (both NaN counts as equal)."""
    if list(a.columns) != list(b.columns) or len(a) != len(b):
        return f"columns {list(a.columns)} vs {list(b.columns)}, rows {len(a)} vs {len(b)}"
    for col in a.columns:
        if not a[col].equals(b[col]):
            x, y = a[col].to_numpy(), b[col].to_numpy()
            k = next(
                i for i in range(len(x)) if not (x[i] == y[i] or (x[i] != x[i] and y[i] != y[i]))
            )
            return f"column {col!r}, row {k}: {x[k].item()!r} vs {y[k].item()!r}"
    return "dtypes differ"


def check_law(cls: Any, **params: Any) -> None:
    """Check a law class against the contract every shipped law meets.

    The properties, each named in the error if it fails:

    * **registers**: the class is a valid law (``fwat_des.register_law`` accepts it); it is
      registered for the check if it was not, and unregistered after;
    * **parameters**: ``params`` load as its ``[protocol]`` keys;
    * **engines agree**: it runs on every engine it claims (agents; scalar for a first-order
      law; vector with its own ``inputs`` or ``inputs2``), on a ring of 20 agents with random
      delays, and the engines' states and messages tables are identical;
    * **zero at consensus**: the input is 0 when every relative state is 0;
    * **zero from tf**: a prescribed-time law's input is 0 at tf and after;
    * **finite**: inputs are finite for relative states in [−5, 5] before tf;
    * **matrix form** (if it has ``matrix``): the DES follows ``fwat_des.reference.sampled``
      on the ideal network (synchronous, zero delay, no loss), to
      :data:`ORACLE_ULPS_PER_SAMPLE` ulp per sample.

    Parameters
    ----------
    cls : type
        A subclass of :class:`fwat_des.Law`.
    **params
        Its parameters (``[protocol]`` keys), for the scenarios the check runs.

    Raises
    ------
    AssertionError
        Listing every property that failed.
    """
    from ..model.laws import LAWS, register_law

    run_checks("law", LAWS, register_law, cls, lambda: _check(cls, params))


def run_checks(
    kind: str,
    registry: Any,
    register: Callable[[Any], Any],
    cls: Any,
    check: Callable[[], list[str]],
) -> None:
    """``check()`` with ``cls`` registered (for the check only, if it was not), and one
    AssertionError listing every failure it returns; a class the registry refuses fails
    the property **registers**."""
    from ..model.plugins import PluginError

    name = getattr(cls, "name", None)
    added = False
    if registry.get(name) is not cls:
        try:
            register(cls)
        except PluginError as exc:
            raise AssertionError(f"registers: {exc}") from None
        added = True
    try:
        failures = check()
    finally:
        if added:
            registry.unregister(name)
    if failures:
        raise AssertionError(
            f"{kind} {name!r} fails {len(failures)} check(s):\n"
            + "\n".join(f"- {f}" for f in failures)
        )


def _check(cls: Any, params: dict[str, Any]) -> list[str]:
    from ..engine.simulation import simulate
    from ..model.clock import to_ns
    from ..scenario.load import ScenarioError, load_scenario

    failures: list[str] = []
    try:
        sc = load_scenario(_scenario(cls, params, 8 if cls.order == 2 else 20), warn=False)
    except ScenarioError as exc:
        return [f"parameters: {exc}"]

    # engines agree, bit for bit
    results = {}
    for engine in _engines(cls):
        try:
            results[engine] = simulate(sc, engine=engine)
        except Exception as exc:  # the law's own code may raise anything
            failures.append(
                f"engines agree: the {engine} engine raised {type(exc).__name__}: {exc}"
            )
    first = results.get("agents")
    if first is not None and first.metrics["status"] != "ok":
        failures.append(
            f"runs: the check's scenario (a ring of {sc.agents.n}, random delays) "
            f"{first.metrics['status']} at t = {first.metrics.get('diverged_at')} s"
        )
    for engine, res in results.items():
        if first is None or engine == "agents":
            continue
        for table in ("states", "messages"):
            a, b = getattr(first, table), getattr(res, table)
            if not a.equals(b):
                failures.append(
                    f"engines agree: {table} of the {engine} engine differ from the agents "
                    f"engine's: {_first_difference(a, b)}"
                )

    # direct properties of the per-agent input
    from ..model.laws import make_law

    law = make_law(sc.protocol, sc.time.tf)
    rng = np.random.default_rng(0)
    t_mid = to_ns((sc.time.t0 + sc.time.tf) / 2)
    call = _per_agent_call(law, cls.order)
    for degree in (1, 2, 5):
        u = call(t_mid, [0.0] * degree, [0.0] * degree)
        if u != 0.0:
            failures.append(f"zero at consensus: input {u!r} with {degree} neighbours at rest")
            break
    if cls.prescribed_time:
        for t in (to_ns(sc.time.tf), to_ns(sc.time.tf) + 1_000_000):
            rel = rng.uniform(-1, 1, 3).tolist()
            u = call(t, rel, rng.uniform(-1, 1, 3).tolist())
            if u != 0.0:
                failures.append(
                    f"zero from tf: input {u!r} at t = {t / 1e9:g} s (tf = {sc.time.tf:g})"
                )
                break
    for _ in range(200):
        degree = int(rng.integers(1, 7))
        rel = rng.uniform(-5, 5, degree).tolist()
        received = rng.uniform(-5, 5, degree).tolist()
        u = call(t_mid, rel, received)
        if not math.isfinite(u):
            failures.append(f"finite: input {u!r} at relative states {rel}, received {received}")
            break

    # the matrix form, by the lock-step oracle
    if cls.order == 1 and cls.has_matrix and not failures:
        failures += _check_matrix(cls, params)
    return failures


def _per_agent_call(law: Any, order: int) -> Callable[[int, list[float], list[float]], float]:
    """``u`` of one agent from its relative states and its neighbours' sums."""
    if order == 2:

        def second(t: int, rel: list[float], received: list[float]) -> float:
            u, _ = law.input2(t, in_order_sum(rel), 0.0, 0.0, [(s, 0.0) for s in received])
            return float(u)

        return second

    def first(t: int, rel: list[float], received: list[float]) -> float:
        return float(law.input(t, in_order_sum(rel), rel, received))

    return first


def _check_matrix(cls: Any, params: dict[str, Any]) -> list[str]:
    from .. import reference
    from ..engine.simulation import simulate
    from ..scenario.load import load_scenario

    ideal = _scenario(cls, params, 12, **{"network.delay": {"model": "constant", "value": 0.0}})
    sc = load_scenario(ideal, warn=False)
    des = simulate(sc).states
    try:
        ref = reference.sampled(sc)
    except Exception as exc:
        return [f"matrix form: reference.sampled raised {type(exc).__name__}: {exc}"]
    if len(ref) != len(des) or not np.array_equal(ref["t"].to_numpy(), des["t"].to_numpy()):
        return [f"matrix form: the reference logs {len(ref)} rows, the DES {len(des)}"]
    x_ref, x_des = ref["x"].to_numpy(), des["x"].to_numpy()
    scale = max(float(np.max(np.abs(x_ref))), 1e-300)
    samples = round((sc.time.end_time - sc.time.t0) / sc.sampling.period)
    tol = ORACLE_ULPS_PER_SAMPLE * samples * np.finfo(float).eps
    err = np.abs(x_des - x_ref) / scale
    k = int(np.argmax(err))
    if not err[k] <= tol:
        row = des.iloc[k]
        return [
            f"matrix form: the DES departs from reference.sampled at t = {row['t']:g} s, agent "
            f"{int(row['agent'])}: x = {x_des[k]!r} vs {x_ref[k]!r} (relative {err[k]:.3g} > "
            f"{tol:.3g})"
        ]
    return []
