"""Shared test helpers: small scenario dicts built from one base, with dotted overrides."""

from __future__ import annotations

import copy
import math
from typing import Any

import pytest

from fwat_des.model import plugins
from fwat_des.model.law_base import Law
from fwat_des.model.laws import register_law
from fwat_des.model.params import LawParams
from fwat_des.scenario import apply_overrides, load_scenario

EXAMPLE1_GRAPHS = {
    "G1": {"edges": [[0, 1], [0, 3], [2, 1]]},
    "G2": {"edges": [[0, 3], [2, 1], [2, 3]]},
    "G3": {"edges": [[1, 0], [0, 3], [3, 2]]},
}

BASE: dict[str, Any] = {
    "seed": 1,
    "time": {"t0": 0.0, "tf": 4.0},
    "agents": {"n": 4, "x0": {"uniform": [0.0, 1.0]}},
    "protocol": {"law": "fwat", "eta": 3.0},
    "sampling": {"period": 1e-3},
    "topology": {
        "graphs": copy.deepcopy(EXAMPLE1_GRAPHS),
        "cycle": {"period": 0.5, "order": ["G1", "G2", "G3"]},
    },
}


def scenario_dict(overrides: dict[str, Any] | None = None, **sections: Any) -> dict[str, Any]:
    """BASE with whole sections replaced (keyword) and dotted paths set (``overrides``)."""
    d = copy.deepcopy(BASE)
    for key, value in sections.items():
        d[key] = copy.deepcopy(value)
    return apply_overrides(d, overrides or {})


def make_scenario(overrides: dict[str, Any] | None = None, **sections: Any):
    return load_scenario(scenario_dict(overrides, **sections), warn=False)


@pytest.fixture
def registries():
    """What a test registers (or a plug-in it loads registers) is gone after it."""
    before = {kind: set(r.user_items()) for kind, r in plugins.REGISTRIES.items()}
    loaded = list(plugins._LOADED)
    yield
    for kind, registry in plugins.REGISTRIES.items():
        for name in set(registry.user_items()) - before.get(kind, set()):
            registry.unregister(name)
    plugins._LOADED[:] = loaded


class InputOnly(Law):
    """A user's law with ``input`` alone (no vectorised form): u_i = k Σ_j sig(x_j − x_i)^½,
    written as a user would."""

    name = "test-input-only"
    prescribed_time = False

    class Params(LawParams):
        k: float = 1.0

    def input(self, t_ns, s, rel, received):
        return self.params.k * sum(math.copysign(abs(r) ** 0.5, r) for r in rel)


@pytest.fixture
def input_only(registries):
    """``protocol.law = "test-input-only"`` (:class:`InputOnly`), for this test."""
    register_law(InputOnly)
    return InputOnly


@pytest.fixture
def make():
    """A scenario factory: ``make({"network.delay.value": 0.01})``."""
    return make_scenario


# --------------------------------------------------------------------------------------
# tolerances of fwat_des.reference.continuous, derived from its integrator


def integration_bound(df, scale: float, n: int) -> float:
    """A bound on the global error of any state of a ``reference.continuous`` solution.

    DOP853 keeps each accepted step's local error below ``RTOL·|x| + ATOL·max|x0|`` per
    component (``fwat_des.reference``), i.e. below ``(RTOL + ATOL)·scale`` with ``scale``
    the largest |x| of the solution. On the solutions tested against closed forms the flow
    does not amplify perturbations in the 2-norm (its Jacobian is symmetric negative
    semidefinite: ``−κL`` for the linear laws, ``−L·diag(e^{−Lx})·L`` for fwat; for two
    agents every law contracts the difference), so the global error is at most the sum of
    the local ones: ``‖error‖ ≤ steps·√n·(RTOL + ATOL)·scale``, ``steps`` the integrator's
    accepted steps (``df.attrs["solver_steps"]``). Machine- and version-independent: a
    different rounding changes the steps taken, and the bound counts them.
    """
    from fwat_des.reference.solver import ATOL, RTOL

    return df.attrs["solver_steps"] * n**0.5 * (RTOL + ATOL) * scale


def roundoff_bound(df, scale: float, n: int) -> float:
    """A bound on the drift of a quantity the law conserves exactly (the average, 1ᵀL = 0).

    A Runge–Kutta step preserves linear invariants up to rounding: DOP853's update
    ``y + h·Σ_{i<12} b_i K_i`` rounds each component by at most ``13·ε·scale`` (12 terms and
    the addition), and the right-hand side sums to zero only up to ``n·ε·scale`` relative to
    the step. Over ``steps`` accepted steps: ``steps·(13 + n)·ε·scale``.
    """
    import numpy as np

    return df.attrs["solver_steps"] * (13 + n) * float(np.finfo(float).eps) * scale
