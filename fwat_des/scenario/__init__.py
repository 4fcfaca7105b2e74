"""The scenario: the file contract — schema, loading, overrides, checks, initial states.

``schema`` (the pydantic models a scenario file is validated into), ``load``
(``load_scenario``, dotted overrides, error paths), ``checks`` (cross-field checks),
``sizes`` (what a run would cost, refused up front), ``diagnostics`` (what ``fwat-des
check`` predicts, and the load-time warnings), ``initial`` (initial states), ``tomlfile``
(bounded reading of TOML files). ``ScenarioError`` itself is :mod:`fwat_des.model.errors`'.

Imports: :mod:`fwat_des.model` only.
"""

from ..model.errors import ScenarioError, ScenarioWarning
from .load import apply_overrides, load_scenario, parse_override
from .schema import Scenario

__all__ = [
    "Scenario",
    "ScenarioError",
    "ScenarioWarning",
    "apply_overrides",
    "load_scenario",
    "parse_override",
]
