"""Initial states drawn from a scenario: one stream per (kind, agent), so adding an agent
leaves every other agent's draw unchanged."""

from __future__ import annotations

import numpy as np

from ..model.pcg import PCG64Rows
from ..model.streams import seed_words, streams
from .schema import Scenario
from .schema_types import Normal, Uniform


def _draw(spec, kind: str, seed: int, n: int, dim: int) -> np.ndarray:
    """Shape (n,) for dim 1, (n, 2) for dim 2."""
    if spec is None:
        return np.zeros((n,) if dim == 1 else (n, dim))
    if isinstance(spec, tuple):
        return np.array(spec, dtype=float)
    ids = np.arange(n).reshape(n, 1)
    if isinstance(spec, Uniform):  # Generator.uniform: low + (high − low)·U, every agent at once
        low, high = spec.uniform
        u = PCG64Rows(seed_words(seed, kind, ids)).doubles(np.arange(n), dim).T
        out = low + (high - low) * u
        return out[:, 0].copy() if dim == 1 else out
    out = np.empty((n, dim))
    for i, rng in enumerate(streams(seed, kind, ids)):
        if isinstance(spec, Normal):
            out[i] = rng.normal(spec.normal[0], spec.normal[1], size=dim)
        else:  # pragma: no cover
            raise TypeError(spec)
    return out[:, 0] if dim == 1 else out


def initial_states(sc: Scenario) -> dict[str, np.ndarray]:
    """The initial state arrays of the scenario's agents.

    Returns
    -------
    dict
        ``x`` (n,) for single and double integrators, plus ``v`` (n,) for double; for
        unicycles ``position`` (n, 2), ``heading`` (n,), ``speed`` (n,), ``omega`` (n,).
    """
    ag = sc.agents
    n = ag.n
    if ag.dynamics == "unicycle":
        return {
            "position": _draw(ag.position0, "position0", sc.seed, n, 2),
            "heading": np.array(ag.heading0, dtype=float),
            "speed": _draw(ag.v0, "v0", sc.seed, n, 1),
            "omega": np.array(ag.omega0 if ag.omega0 is not None else [0.0] * n, dtype=float),
        }
    out = {"x": _draw(ag.x0, "x0", sc.seed, n, 1)}
    if ag.dynamics == "double":
        out["v"] = _draw(ag.v0, "v0", sc.seed, n, 1)
    return out
