"""Planning a study: every run of the grid in order, its identity, its seed, its overrides
(:func:`plan_runs`), each grid point validated before anything runs.

A run's identity is its grid point (axis names and *values*, canonically encoded, so adding
a value to an axis changes no other run) and its repeat; its seed is drawn from
``SeedSequence(base_seed, spawn_key=(SWEEP_STREAM, digest words..., repeat))``
(:func:`run_seed`). Axes listed in ``common_seed`` are left out of the seed.
"""

from __future__ import annotations

import hashlib
import itertools
import struct
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from ..scenario.load import ScenarioError, load_scenario, path_key
from .axes import DERIVED_AXES, Axis, canonical, inline, point_overrides

#: The columns after the metrics and measures: what the sweep itself records of each run.
RUN_COLUMNS = ("error", "attempts", "time_limit_s", "run_id")

#: First element of every sweep seed's spawn key (the engine's stream kinds are 1..9).
SWEEP_STREAM = 0x5EE9


@dataclass(frozen=True)
class Run:
    """One run of the plan: grid point, repeat, identity, seed and the overrides to apply."""

    index: int
    run_id: str
    repeat: int
    seed: int
    columns: dict[str, Any]
    overrides: dict[str, Any]


def digest(value: Any) -> str:
    return hashlib.sha256(canonical(value).encode("utf-8")).hexdigest()


def run_seed(base_seed: int, point: Mapping[str, Any], repeat: int) -> int:
    """The seed of one run: ``SeedSequence(base_seed, spawn_key=(SWEEP_STREAM, w0..w3,
    repeat))``, w0..w3 the first 128 bits of sha256 of the canonical JSON of ``point``
    ({axis name: value}); a 63-bit integer."""
    import numpy as np

    words = struct.unpack("<4I", hashlib.sha256(canonical(dict(point)).encode()).digest()[:16])
    ss = np.random.SeedSequence(base_seed, spawn_key=(SWEEP_STREAM, *words, int(repeat)))
    return int(ss.generate_state(1, np.uint64)[0]) >> 1


def run_id_of(point: Mapping[str, Any], repeat: int) -> str:
    return digest({"point": dict(point), "repeat": int(repeat)})[:20]


def plan_runs(
    base: dict[str, Any], axes: Sequence[Axis], repeats: int, common: Sequence[str]
) -> list[Run]:
    """Every run, in grid order (axes as listed, values as listed), then repeat. Every grid
    point is validated; all problems are raised together, each naming its axis and value."""
    errors: list[tuple[str, str]] = []
    found: list[tuple[tuple[int, ...], int | None, str]] = []
    points = list(itertools.product(*(range(len(a.values)) for a in axes)))
    runs: list[Run] = []
    for ks in points:
        overrides, problems = point_overrides(axes, ks)
        for pos, message in problems:
            errors.append((axes[pos].where(ks[pos]), message))
        if problems:
            continue
        try:
            load_scenario(base, overrides, warn=False)
        except ScenarioError as exc:
            for path, message in exc.errors:
                found.append(
                    (ks, _owner(axes, ks, path), f"{path}: {message}" if path else message)
                )
            continue
        identity = {
            a.name: (
                a.values[k] if a.kind != "case" else {"label": a.labels[k], "set": a.values[k]}
            )
            for a, k in zip(axes, ks, strict=True)
        }
        seeded = {name: v for name, v in identity.items() if name not in common}
        columns = {a.name: a.labels[k] for a, k in zip(axes, ks, strict=True)}
        for r in range(repeats):
            runs.append(
                Run(
                    index=len(runs),
                    run_id=run_id_of(identity, r),
                    repeat=r,
                    seed=run_seed(int(base.get("seed", 0)), seeded, r),
                    columns=columns,
                    overrides=overrides,
                )
            )
    # an error is the axis value's if every grid point with that value has it, else the point's
    seen: dict[tuple[int, int, str], int] = {}
    for ks, owner, text in found:
        if owner is not None:
            seen[(owner, ks[owner], text)] = seen.get((owner, ks[owner], text), 0) + 1
    for ks, owner, text in found:
        if owner is not None and seen[(owner, ks[owner], text)] == len(points) // len(
            axes[owner].values
        ):
            errors.append((axes[owner].where(ks[owner]), text))
        else:
            point = ", ".join(
                f"{path_key(a.name)} = {inline(a.labels[k])}" for a, k in zip(axes, ks, strict=True)
            )
            errors.append((f"sweep.grid[{point}]", text))
    if errors:
        raise ScenarioError(_root_causes_first(list(dict.fromkeys(errors)), axes))
    return runs


def _root_causes_first(
    errors: list[tuple[str, str]], axes: Sequence[Axis]
) -> list[tuple[str, str]]:
    """The same problem at several values of one axis said once (``sweep.grid."x"[0, 1]``),
    and an unknown key — the usual root cause of the rest — before the others."""
    value_at = {a.where(k): (a, k) for a in axes for k in range(len(a.values))}
    # in order of first appearance: (where, text, None) as it is, or (axis, text, its values)
    said: list[tuple[Any, str, list[int] | None]] = []
    per_axis: dict[tuple[str, str], list[int]] = {}
    for where, text in errors:
        if where not in value_at:
            said.append((where, text, None))
            continue
        axis, k = value_at[where]
        if (axis.name, text) not in per_axis:
            per_axis[(axis.name, text)] = []
            said.append((axis, text, per_axis[(axis.name, text)]))
        per_axis[(axis.name, text)].append(k)
    result = []
    for where, text, ks in said:
        if ks is not None and len(ks) == 1:
            where = where.where(ks[0])
        elif ks is not None:
            table = "sweep.cases" if where.kind == "case" else "sweep.grid"
            where = f"{table}.{path_key(where.name)}[{', '.join(map(str, ks))}]"
        result.append((where, text))
    return sorted(result, key=lambda e: "unknown key" not in e[1])


def _owner(axes: Sequence[Axis], ks: Sequence[int], path: str) -> int | None:
    """The one axis whose override an error at ``path`` comes from (None if not one)."""

    def touches(p: str) -> bool:
        return path == p or path.startswith(p + ".") or p.startswith(path + ".")

    owners = []
    for pos, axis in enumerate(axes):
        if axis.kind == "path":
            paths = [axis.name]
        elif axis.kind == "case":
            paths = list(axis.values[ks[pos]])
        else:
            group = DERIVED_AXES[axis.name][0]
            paths = ["network.loss"] if group == "loss" else ["topology.empty_intervals"]
        if any(touches(p) for p in paths):
            owners.append(pos)
    return owners[0] if len(owners) == 1 else None
