"""A plug-in's parameters in the scenario file, validated by its own ``Params`` model.

The schema cannot list the keys of laws (and models) registered after it was written, so a
section whose keys belong to a plug-in (``[protocol]``) accepts them structurally, and
:func:`resolve_protocol` validates them before the schema does, with the same messages
(``protocol.limit: must be > 0``, ``protocol.eta: required by law 'fwat'``) and puts the
validated values (defaults filled in) back into the raw data.

Imports: model (the registries), scenario.messages.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from pydantic import TypeAdapter, ValidationError

from ..model.errors import path_key
from .messages import message, unknown_key

#: the keys of ``[protocol]`` that are not a law's parameters
PROTOCOL_KEYS = ("law", "guard")


def validate_params(
    params: type, data: Mapping[str, Any], where: str, missing: str = "required"
) -> tuple[dict[str, Any] | None, list[tuple[str, str]]]:
    """``params.model_validate(data)`` as plain data (defaults filled in), or the errors as
    ``(path, message)`` under ``where`` (``missing`` is the message for a required key)."""
    try:
        value = params.model_validate(dict(data))  # type: ignore[attr-defined]
    except ValidationError as exc:
        out = []
        for err in exc.errors():
            path = ".".join([where, *(path_key(p) for p in err["loc"])])
            if err["type"] == "missing":
                text = missing
            elif err["type"] == "extra_forbidden" and len(err["loc"]) == 1:
                text = unknown_key(err["loc"][0], params.model_fields)  # type: ignore[attr-defined]
            else:
                text = message(err)
            out.append((path, text))
        return None, list(dict.fromkeys(out))
    return value.model_dump(), []


_ADAPTERS: dict[tuple[type, str], TypeAdapter[Any]] = {}


def _field_adapter(params: type, key: str) -> TypeAdapter[Any]:
    """A validator of one field of ``params`` (its type and constraints)."""
    adapter = _ADAPTERS.get((params, key))
    if adapter is None:
        from typing import Annotated

        field = params.model_fields[key]  # type: ignore[attr-defined]
        config = getattr(params, "model_config", None)
        adapter = TypeAdapter(Annotated[field.annotation, field], config=config)  # type: ignore[arg-type]
        _ADAPTERS[(params, key)] = adapter
    return adapter


def load_scenario_plugins(raw: dict[str, Any], base: Path | None) -> list[tuple[str, str]]:
    """Import the scenario's ``plugins`` (before its laws are looked up) and store each file
    as an absolute path, so that the resolved scenario runs again from anywhere; the errors.
    """
    from ..model.plugins import PluginError, load_plugin, resolve_spec

    specs = raw.get("plugins")
    if specs is None or not isinstance(specs, list):
        return []  # (the schema says what a bad value is)
    errors: list[tuple[str, str]] = []
    for k, spec in enumerate(specs):
        if not isinstance(spec, str):
            continue
        try:
            load_plugin(spec, base)
        except PluginError as exc:
            errors.append((f"plugins.{k}", str(exc)))
        else:
            specs[k] = resolve_spec(spec, base)
    return errors


def resolve_protocol(raw: dict[str, Any]) -> list[tuple[str, str]]:
    """Validate the law parameters in ``raw["protocol"]`` (in place) and return the errors.

    The chosen law's ``Params`` validates its keys together (a required one missing is
    ``required by law 'NAME'``); a key of another registered law (a study that sweeps
    ``protocol.law`` keeps every law's parameters in one table) is validated by the first
    law that declares it; a key no law declares is an unknown key. An unknown law is left
    to the schema's message.
    """
    from ..model.laws import LAWS
    from ..model.plugins import PluginError

    protocol = raw.get("protocol")
    if not isinstance(protocol, dict):
        return []
    name = protocol.get("law")
    errors: list[tuple[str, str]] = []
    try:
        cls = LAWS.get(name) if isinstance(name, str) else None
    except PluginError as exc:  # an installed package's law that does not load
        cls = None
        errors.append(("protocol.law", str(exc)))
    for key in [k for k, v in protocol.items() if v is None and k not in PROTOCOL_KEYS]:
        del protocol[key]  # None: not set (as for every optional key of the schema)
    rest = {k: v for k, v in protocol.items() if k not in PROTOCOL_KEYS}
    if cls is not None:
        fields = cls.Params.model_fields
        own = {k: v for k, v in rest.items() if k in fields}
        values, errs = validate_params(
            cls.Params, own, "protocol", missing=f"required by law '{name}'"
        )
        errors += errs
        if values is not None:
            protocol.update(values)
        rest = {k: v for k, v in rest.items() if k not in fields}
    for key, value in rest.items():
        owner = next((c for _, c in LAWS.items() if key in c.Params.model_fields), None)
        if owner is None:
            known = [*PROTOCOL_KEYS, *(cls.Params.model_fields if cls is not None else ())]
            known += [k for _, c in LAWS.items() for k in c.Params.model_fields]
            errors.append((f"protocol.{path_key(key)}", unknown_key(key, dict.fromkeys(known))))
            continue
        try:
            protocol[key] = _field_adapter(owner.Params, key).validate_python(value)
        except ValidationError as exc:
            for err in exc.errors():
                path = ".".join(["protocol", path_key(key), *(path_key(p) for p in err["loc"])])
                errors.append((path, message(err)))
    return list(dict.fromkeys(errors))


def resolve_network(raw: dict[str, Any], base: Path | None) -> list[tuple[str, str]]:
    """Validate the model parameters of ``network.delay``, ``network.loss`` and each
    ``network.links.N.delay``/``loss`` (in place) and return the errors.

    A table ``{model = "NAME", ...}`` of a registered model: its ``Params`` validates the
    other keys (``network.delay.mean: must be > 0``, ``required``, ``unknown key``), then the
    model's ``prepare`` (a file relative to ``base``, the scenario's folder); the validated
    values (defaults filled in) replace the table's. Anything else (no table, no or an unknown
    model) is left to the schema's message.
    """
    network = raw.get("network")
    if not isinstance(network, dict):
        return []
    tables: list[tuple[str, str, dict[str, Any]]] = []
    for kind in ("delay", "loss"):
        tables.append((kind, f"network.{kind}", network))
    links = network.get("links")
    if isinstance(links, list):
        for k, link in enumerate(links):
            if isinstance(link, dict):
                tables += [(kind, f"network.links.{k}.{kind}", link) for kind in ("delay", "loss")]
    errors: list[tuple[str, str]] = []
    for kind, where, holder in tables:
        spec = holder.get(kind)
        if isinstance(spec, dict):
            errors += _resolve_model(kind, spec, where, base)
    return list(dict.fromkeys(errors))


def _resolve_model(
    kind: str, spec: dict[str, Any], where: str, base: Path | None
) -> list[tuple[str, str]]:
    from ..model.link_base import ParamsError
    from ..model.links import DELAYS, LOSSES

    name = spec.get("model")
    cls = (DELAYS if kind == "delay" else LOSSES).get(name) if isinstance(name, str) else None
    if cls is None:
        return []
    rest = {k: v for k, v in spec.items() if k != "model"}
    values, errors = validate_params(cls.Params, rest, where, missing=f"required by model '{name}'")
    if values is None:
        return errors
    try:
        params = cls.prepare(cls.Params.model_validate(values), base)
    except ParamsError as exc:
        return [(f"{where}.{path_key(k)}" if k else where, m) for k, m in exc.errors]
    spec.clear()
    spec.update({"model": name, **params.model_dump()})
    return []
