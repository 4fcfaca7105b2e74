"""Errors that name the scenario value at fault: ``ScenarioError`` and ``ScenarioWarning``.

Every part raises them (the schema and the checks, a graph that cannot be drawn, a study
axis, ``simulate`` given a scenario it cannot trust), so they live at the bottom; the public
names are ``fwat_des.ScenarioError`` and ``fwat_des.ScenarioWarning``.
"""

from __future__ import annotations

import json


class ScenarioError(ValueError):
    """A scenario (or study) that cannot be run.

    Attributes
    ----------
    errors : list of (str, str)
        Every problem found, as ``(dotted path, message)``.
    """

    def __init__(self, errors: list[tuple[str, str]]):
        self.errors = list(errors)
        super().__init__("\n".join(f"{p}: {m}" if p else m for p, m in self.errors))


class ScenarioWarning(UserWarning):
    """A scenario that runs but deserves a second look (disconnected graph, η below bound)."""


def path_key(key: str | int) -> str:
    """One part of a dotted path: a key containing '.' or '"' (or an empty key) is quoted,
    so that ``topology.graphs."a.b"`` stays unambiguous."""
    if isinstance(key, str) and (not key or "." in key or '"' in key):
        return json.dumps(key, ensure_ascii=False)
    return str(key)
