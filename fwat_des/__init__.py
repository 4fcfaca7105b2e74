"""fwat_des: a discrete-event simulator of free-will arbitrary time (FwAT) consensus over
unreliable networks.

>>> import fwat_des as fd
>>> sc = fd.load_scenario("scenarios/paper_example1.toml")   # doctest: +SKIP
>>> res = fd.simulate(sc)                                     # doctest: +SKIP
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from .scenario import Scenario, ScenarioError, ScenarioWarning, load_scenario
from .sweep import sweep  # light: the module fwat_des.sweep and this function share a name

__version__ = "0.1.0"

__all__ = [
    "Result",
    "Scenario",
    "ScenarioError",
    "ScenarioWarning",
    "load_scenario",
    "reference",
    "simulate",
    "sweep",
    "__version__",
]

if TYPE_CHECKING:
    from . import reference
    from .engine import simulate
    from .results import Result


def __getattr__(name: str) -> Any:
    # heavy modules (simpy, scipy, pandas) load on first use, so `fwat-des --help` stays fast
    if name == "simulate":
        from .engine import simulate

        return simulate
    if name == "Result":
        from .results import Result

        return Result
    if name == "reference":
        import importlib

        return importlib.import_module(".reference", __name__)
    raise AttributeError(f"module 'fwat_des' has no attribute {name!r}")
