"""An immutable mapping for the scenario models (:mod:`fwat_des.scenario.schema`): their tables of
names, ``topology.graphs`` and ``provenance``. (Their sequences are tuples.)"""

from __future__ import annotations

from typing import Any


class ReadOnlyDict(dict[str, Any]):
    """A dict that refuses every change (TypeError).

    It compares, serialises and pickles as a dict does (``.copy()`` gives a plain dict), and
    it is hashable, as the frozen models that hold it are.
    """

    def _read_only(self, *args: Any, **kwargs: Any) -> Any:
        raise TypeError(
            "a scenario cannot be changed in place; make a changed copy with "
            "load_scenario(scenario, overrides={...})"
        )

    __setitem__ = __delitem__ = __ior__ = _read_only
    clear = pop = popitem = setdefault = update = _read_only

    # dict declares __hash__ = None (unhashable); a read-only dict may be hashed
    def __hash__(self) -> int:  # type: ignore[override]
        return hash(frozenset(self.items()))

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (dict(self),))
