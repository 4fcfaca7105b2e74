"""``fwat-des schema [--study]``: the JSON Schema of a scenario file (or of a study file), for
editors (taplo / Even Better TOML's ``#:schema`` line) and validators. The same text is
shipped as docs/scenario.schema.json and docs/study.schema.json."""

from __future__ import annotations

import argparse
import json
from typing import Any

from .common import EXIT_OK, _out


def schema_text(study: bool = False) -> str:
    """The JSON Schema as written to docs/ (indented, ending in a newline)."""
    if study:
        from ..studies.study_schema import study_json_schema

        schema = study_json_schema()
    else:
        from ..scenario.json_schema import scenario_json_schema

        schema = scenario_json_schema()
    from ..scenario.json_schema import canonical

    text = json.dumps(
        canonical(schema), indent=2, ensure_ascii=False, allow_nan=False, sort_keys=True
    )
    return text + "\n"


def add_schema_parser(verbs: Any) -> None:
    """The ``schema`` subcommand."""
    p = verbs.add_parser(
        "schema",
        help="print the JSON Schema of a scenario file (--study: of a study file)",
        description="Print the JSON Schema of a scenario file, or with --study of a study "
        "file: every key with its type, constraints and meaning, for an editor that checks "
        "and completes TOML (docs/scenario.schema.json and docs/study.schema.json hold the "
        "same; the keys in prose: docs/scenario.md, docs/study.md).",
    )
    p.add_argument("--study", action="store_true", help="the schema of a study file")
    p.set_defaults(func=cmd_schema)


def cmd_schema(args: argparse.Namespace) -> int:
    _out(schema_text(args.study).rstrip("\n"))
    return EXIT_OK
