"""fwat_des: a discrete-event simulator of free-will arbitrary time (FwAT) consensus over
unreliable networks.

>>> import fwat_des as fd
>>> sc = fd.load_scenario("scenarios/paper_example1.toml")   # doctest: +SKIP
>>> res = fd.simulate(sc)                                     # doctest: +SKIP

The parts of the package, and how they depend on each other, are in ARCHITECTURE.md.
"""

from typing import TYPE_CHECKING as _TYPE_CHECKING
from typing import Any as _Any

from .output.manifest import package_version as _package_version

__version__ = _package_version()

__all__ = [
    "DelayModel",
    "Law",
    "LawParams",
    "LossModel",
    "ModelParams",
    "Result",
    "Scenario",
    "ScenarioError",
    "ScenarioWarning",
    "load_scenario",
    "load_plugin",
    "load_run",
    "load_study",
    "reference",
    "register_delay_model",
    "register_law",
    "register_measure",
    "register_loss_model",
    "simulate",
    "sweep",
    "__version__",
]

if _TYPE_CHECKING:
    from . import reference
    from .engine.simulation import simulate
    from .model.law_base import Law
    from .model.laws import register_law
    from .model.link_base import DelayModel, LossModel, ModelParams
    from .model.links import register_delay_model, register_loss_model
    from .model.params import LawParams
    from .model.plugins import load_plugin
    from .output.results import Result, load_run
    from .scenario import Scenario, ScenarioError, ScenarioWarning, load_scenario
    from .studies.kept import load_study
    from .studies.measures import register_measure
    from .studies.sweep import sweep

#: every name is loaded on first use (pydantic, numpy, simpy, scipy, pandas), so that
#: ``fwat-des --help`` stays fast
_LAZY = {
    "Scenario": ("fwat_des.scenario", "Scenario"),
    "ScenarioError": ("fwat_des.scenario", "ScenarioError"),
    "ScenarioWarning": ("fwat_des.scenario", "ScenarioWarning"),
    "load_scenario": ("fwat_des.scenario", "load_scenario"),
    "sweep": ("fwat_des.studies.sweep", "sweep"),
    "Law": ("fwat_des.model.law_base", "Law"),
    "LawParams": ("fwat_des.model.params", "LawParams"),
    "register_law": ("fwat_des.model.laws", "register_law"),
    "load_plugin": ("fwat_des.model.plugins", "load_plugin"),
    "register_measure": ("fwat_des.studies.measures", "register_measure"),
    "load_run": ("fwat_des.output.results", "load_run"),
    "load_study": ("fwat_des.studies.kept", "load_study"),
    "DelayModel": ("fwat_des.model.link_base", "DelayModel"),
    "LossModel": ("fwat_des.model.link_base", "LossModel"),
    "ModelParams": ("fwat_des.model.link_base", "ModelParams"),
    "register_delay_model": ("fwat_des.model.links", "register_delay_model"),
    "register_loss_model": ("fwat_des.model.links", "register_loss_model"),
    "simulate": ("fwat_des.engine.simulation", "simulate"),
    "Result": ("fwat_des.output.results", "Result"),
    "reference": ("fwat_des.reference", None),
}


def __getattr__(name: str) -> _Any:
    if name not in _LAZY:
        raise AttributeError(f"module 'fwat_des' has no attribute {name!r}")
    import importlib

    module, attribute = _LAZY[name]
    value = importlib.import_module(module)
    return value if attribute is None else getattr(value, attribute)


def __dir__() -> list[str]:
    return sorted(__all__)
