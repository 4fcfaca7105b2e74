"""The reference documentation and the JSON Schemas: every key documented, the generated
files up to date, the scenario schema accepting every shipped scenario and refusing unknown
keys (checked by a small JSON Schema validator written here: no new dependency), and
``fwat-des schema``."""

from __future__ import annotations

import json
import math
import tomllib
from typing import Any

import pytest

from fwat_des.cli import main
from fwat_des.cli.docgen import COMMAND, ROOT, generated, stale
from fwat_des.model.laws import LAWS
from fwat_des.model.links import DELAYS, LOSSES
from fwat_des.output.metrics import METRICS
from fwat_des.scenario.json_schema import key_paths, scenario_json_schema
from fwat_des.scenario.keydocs import KEY_DOCS, MODEL_DOCS, PARAM_DOCS
from fwat_des.scenario.load import load_scenario
from fwat_des.studies import study_schema
from fwat_des.studies.aggregate import RATES
from fwat_des.studies.axes import AXIS_TEXT_KEYS
from fwat_des.studies.measures import MEASURES
from fwat_des.studies.plan import RUN_COLUMNS
from fwat_des.studies.study import SWEEP_KEYS, ScenarioError, load_study
from fwat_des.studies.summary import figure_errors

SCENARIOS = sorted((ROOT / "scenarios").glob("*.toml"))
STUDIES = sorted((ROOT / "scenarios" / "studies").glob("*.toml"))
STUDY_FILES = [p for p in STUDIES if "sweep" in tomllib.loads(p.read_text(encoding="utf-8"))]
BASES = [p for p in STUDIES if p not in STUDY_FILES]
EXAMPLE1 = ROOT / "scenarios" / "paper_example1.toml"


# ------------------------------------------------------------------------------------------
# a JSON Schema validator (draft 2020-12, the keywords the schemas use; any other keyword is
# an error of the test, so that a schema cannot pass by using one it does not check)

ANNOTATIONS = {"description", "title", "default", "$schema", "$defs", "discriminator"}


def problems(value: Any, node: Any, root: dict[str, Any], at: str = "") -> list[str]:
    """Why ``value`` does not match ``node`` (empty if it does)."""
    if node is True or node == {}:
        return []
    if node is False:
        return [f"{at}: not allowed"]
    unknown = set(node) - KEYWORDS - ANNOTATIONS
    assert not unknown, f"the test's validator does not know {unknown}"
    out: list[str] = []
    for key, check in CHECKS.items():
        if key in node:
            out += check(value, node, root, at)
    return out


def _type(value, node, root, at):
    kinds = {
        "object": isinstance(value, dict),
        "array": isinstance(value, list),
        "string": isinstance(value, str),
        "boolean": isinstance(value, bool),
        "integer": isinstance(value, int) and not isinstance(value, bool),
        "number": isinstance(value, int | float) and not isinstance(value, bool),
    }
    return [] if kinds[node["type"]] else [f"{at}: not a {node['type']}"]


def _number(value) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _bound(op):
    def check(value, node, root, at, _op=op):
        key, test = _op
        if _number(value) and not math.isnan(value) and not test(value, node[key]):
            return [f"{at}: {value} fails {key} {node[key]}"]
        return []

    return check


def _properties(value, node, root, at):
    if not isinstance(value, dict):
        return []
    out = []
    props = node.get("properties", {})
    for key, item in value.items():
        if key in props:
            out += problems(item, props[key], root, f"{at}.{key}")
        elif "additionalProperties" in node:
            out += problems(item, node["additionalProperties"], root, f"{at}.{key}")
    return out


def _required(value, node, root, at):
    if not isinstance(value, dict):
        return []
    return [f"{at}.{k}: required" for k in node["required"] if k not in value]


def _items(value, node, root, at):
    if not isinstance(value, list):
        return []
    first = len(node.get("prefixItems", []))
    out = []
    for k, item in enumerate(value):
        if k < first:
            out += problems(item, node["prefixItems"][k], root, f"{at}[{k}]")
        elif "items" in node:
            out += problems(item, node["items"], root, f"{at}[{k}]")
    return out


def _size(key, test):
    def check(value, node, root, at):
        if isinstance(value, list | dict) and not test(len(value), node[key]):
            return [f"{at}: {len(value)} items fails {key} {node[key]}"]
        return []

    return check


def _ref(value, node, root, at):
    name = node["$ref"].removeprefix("#/$defs/")
    return problems(value, root["$defs"][name], root, at)


def _any_of(value, node, root, at):
    results = [problems(value, alt, root, at) for alt in node["anyOf"]]
    return [] if any(not r for r in results) else [f"{at}: no alternative fits: {results}"]


def _one_of(value, node, root, at):
    results = [problems(value, alt, root, at) for alt in node["oneOf"]]
    fits = sum(not r for r in results)
    return [] if fits == 1 else [f"{at}: {fits} alternatives fit (must be 1): {results}"]


def _all_of(value, node, root, at):
    return [p for alt in node["allOf"] for p in problems(value, alt, root, at)]


def _if(value, node, root, at):
    if not problems(value, node["if"], root, at):
        return problems(value, node.get("then", {}), root, at)
    return []


CHECKS = {
    "type": _type,
    "enum": lambda v, n, r, at: [] if v in n["enum"] else [f"{at}: {v!r} not in {n['enum']}"],
    "const": lambda v, n, r, at: [] if v == n["const"] else [f"{at}: {v!r} ≠ {n['const']!r}"],
    "minimum": _bound(("minimum", lambda v, b: v >= b)),
    "maximum": _bound(("maximum", lambda v, b: v <= b)),
    "exclusiveMinimum": _bound(("exclusiveMinimum", lambda v, b: v > b)),
    "exclusiveMaximum": _bound(("exclusiveMaximum", lambda v, b: v < b)),
    "properties": _properties,
    "additionalProperties": lambda v, n, r, at: (
        [] if "properties" in n else _properties(v, n, r, at)
    ),
    "required": _required,
    "items": _items,
    "prefixItems": lambda v, n, r, at: [] if "items" in n else _items(v, n, r, at),
    "minItems": _size("minItems", lambda n, b: n >= b),
    "maxItems": _size("maxItems", lambda n, b: n <= b),
    "minProperties": _size("minProperties", lambda n, b: n >= b),
    "$ref": _ref,
    "anyOf": _any_of,
    "oneOf": _one_of,
    "allOf": _all_of,
    "if": _if,
    "not": lambda v, n, r, at: [f"{at}: matches 'not'"] if not problems(v, n["not"], r, at) else [],
}
KEYWORDS = set(CHECKS) | {"then"}


@pytest.fixture(scope="module")
def scenario_schema():
    return scenario_json_schema()


def test_the_validator_catches_what_it_should(scenario_schema):
    # the validator itself, on the schema's own rules: without these it could pass anything
    assert problems({"seed": -1}, {"properties": {"seed": {"minimum": 0}}}, {}) != []
    assert problems([1, "a"], {"prefixItems": [{"type": "number"}, {"type": "number"}]}, {})
    assert problems({"a": 1}, {"additionalProperties": False}, {}) != []
    assert problems(1, {"oneOf": [{"type": "number"}, {"type": "integer"}]}, {}) != []
    assert problems({}, {"if": {}, "then": {"required": ["x"]}}, {}) != []


# ------------------------------------------------------------------------------------------
# every key documented, every entry a key


def test_every_scenario_key_is_documented_and_every_entry_is_a_key():
    paths = key_paths()
    assert [p for p in paths if p not in KEY_DOCS] == []
    assert [p for p in KEY_DOCS if p not in paths] == []
    for path, (meaning, example) in KEY_DOCS.items():
        assert meaning.strip() and example.strip(), path


def test_every_shipped_parameter_and_model_is_documented():
    want = set()
    for kind, registry in (("law", LAWS), ("delay", DELAYS), ("loss", LOSSES)):
        for name in registry.shipped_names():
            want |= {(kind, name, key) for key in registry[name].Params.model_fields}
            if kind != "law":
                assert (kind, name) in MODEL_DOCS, (kind, name)
    assert want == set(PARAM_DOCS)
    assert {k for k in MODEL_DOCS if k not in {(k[0], k[1]) for k in want}} <= {
        ("loss", "none")  # (no parameters)
    }


def test_every_runs_table_column_and_shipped_measure_is_documented():
    columns = [*METRICS, *RATES, "repeat", "seed", *RUN_COLUMNS]
    assert sorted(study_schema.COLUMN_DOCS) == sorted(columns)
    for name in MEASURES.shipped_names():
        assert MEASURES[name].description, name


def test_the_study_loader_knows_exactly_the_documented_keys(tmp_path):
    # every documented key of [sweep], of a figure and of a table passes the loader's
    # unknown-key checks, and a key the model does not have is refused
    (tmp_path / "base.toml").write_text(EXAMPLE1.read_text(encoding="utf-8"))
    sweep = {key: None for key in study_schema.Sweep.model_fields} | {"repet": 1}
    text = "[sweep]\n" + "".join(f"{k} = 1\n" for k in sweep)
    (tmp_path / "study.toml").write_text(text)
    with pytest.raises(ScenarioError) as exc:
        load_study(tmp_path / "study.toml")
    unknown = [p for p, m in exc.value.errors if m.startswith("unknown key")]
    assert unknown == ["sweep.repet"]
    heatmap = {k: "a" for k in study_schema.Heatmap.model_fields} | {"kind": "heatmap"}
    lines = {k: "a" for k in study_schema.Lines.model_fields} | {"kind": "lines", "hue": "a"}
    table = {k: ["a"] for k in study_schema.Table.model_fields} | {"colour": 1}
    errors = figure_errors([heatmap, lines], [table], {"a"})
    assert [p for p, m in errors if "unknown key" in m] == ["sweep.tables.0.colour"]
    # the keys that parse_axes and name_axes check by their own lists
    assert AXIS_TEXT_KEYS == tuple(study_schema.AxisText.model_fields)
    assert tuple(study_schema.Case.model_fields) == ("label", "set")


# ------------------------------------------------------------------------------------------
# the generated files


def test_the_committed_docs_and_schemas_are_up_to_date():
    differ = stale()
    assert differ == [], f"out of date: {differ}; rewrite them with `{COMMAND}`"


def test_a_changed_generated_file_is_found_stale(tmp_path):
    for rel, text in generated().items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(text, encoding="utf-8")
    assert stale(tmp_path) == []
    path = tmp_path / "docs" / "scenario.md"
    path.write_text(path.read_text(encoding="utf-8").replace("tf", "tF", 1), encoding="utf-8")
    (tmp_path / "docs" / "study.schema.json").unlink()
    assert stale(tmp_path) == ["docs/scenario.md", "docs/study.schema.json"]


def test_the_docs_name_every_key_and_cite_no_specification():
    scenario_md, study_md = generated()["docs/scenario.md"], generated()["docs/study.md"]
    for path in KEY_DOCS:
        assert f"`{path.split('.', 1)[-1] if '.' in path else path}`" in scenario_md, path
    for key in SWEEP_KEYS:
        assert f"| `{key}` |" in study_md, key
    for text in (scenario_md, study_md, (ROOT / "README.md").read_text(encoding="utf-8")):
        assert "SPEC" not in text and "§" not in text and "specification" not in text.lower()
    assert COMMAND in scenario_md.splitlines()[0] and COMMAND in study_md.splitlines()[0]


# ------------------------------------------------------------------------------------------
# the scenario schema against the loader


@pytest.mark.parametrize("path", SCENARIOS + BASES, ids=lambda p: p.name)
def test_the_schema_accepts_every_shipped_scenario(path, scenario_schema):
    load_scenario(path, warn=False)  # (the loader accepts it: the schema must too)
    data = tomllib.loads(path.read_text(encoding="utf-8"))
    assert problems(data, scenario_schema, scenario_schema) == []


def _example(**changes: Any) -> dict[str, Any]:
    data = tomllib.loads(EXAMPLE1.read_text(encoding="utf-8"))
    for path, value in changes.items():
        *head, last = path.split("__")
        node = data
        for part in head:
            node = node.setdefault(part, {})
        node[last] = value
    return data


@pytest.mark.parametrize(
    "changes",
    [
        {"sead": 1},  # an unknown top-level key
        {"time__tff": 4.0},  # an unknown key of a section
        {"sampling__period": 0.0},  # a bound
        {"agents__dynamics": "triple"},
        {"network__delay": {"model": "uniform", "low": 0.0, "hihg": 0.01}},  # a model's key
        {"network__delay": {"model": "uniform", "low": 0.0}},  # a model's required key
        {"network__loss": {"model": "bernoulli", "p": 1.5}},
        {"topology__graphs": {"G1": {"generator": "cycle", "d": 3}}},  # not its generator's
        {"protocol": {"law": "fwat"}},  # the law's required eta
        {"log__every": 1.5},
    ],
    ids=lambda c: next(iter(c)),
)
def test_the_schema_refuses_what_the_loader_refuses(changes, scenario_schema):
    data = _example(**changes)
    with pytest.raises(Exception):  # noqa: B017,PT011 (the loader's ScenarioError)
        load_scenario(data, warn=False)
    assert problems(data, scenario_schema, scenario_schema) != []


def test_the_schema_allows_a_plugins_keys(scenario_schema):
    # a plug-in's law and model are known to the loader only once imported: the schema lets
    # their names and keys through, as it cannot list them
    data = _example(
        protocol={"law": "saturated", "limit": 0.5},
        network__delay={"model": "shifted_pareto", "b": 2.0, "scale": 1e-3},
    )
    assert problems(data, scenario_schema, scenario_schema) == []
    assert problems(_example(**{"protocol__k": 2.0}), scenario_schema, scenario_schema) == []


# ------------------------------------------------------------------------------------------
# the study schema


@pytest.fixture(scope="module")
def the_study_schema():
    return study_schema.study_json_schema()


@pytest.mark.parametrize("path", STUDY_FILES, ids=lambda p: p.name)
def test_the_study_schema_accepts_every_shipped_study(path, the_study_schema):
    data = tomllib.loads(path.read_text(encoding="utf-8"))
    assert problems(data, the_study_schema, the_study_schema) == []


def test_the_study_schema_refuses_unknown_keys(the_study_schema):
    data = tomllib.loads(STUDY_FILES[0].read_text(encoding="utf-8"))
    for bad in (
        {"sweep": {**data["sweep"], "repeat": 3}},
        {
            "sweep": {
                **data["sweep"],
                "figures": [{"kind": "lines", "metric": "m", "x": "a", "y": "b"}],
            }
        },
        {"sweep": {**data["sweep"], "tables": [{"metrics": ["m"], "group": ["a"]}]}},
        {"sweep": {**data["sweep"], "keep": ["metrics"]}},
    ):
        assert problems(bad, the_study_schema, the_study_schema) != []


# ------------------------------------------------------------------------------------------
# fwat-des schema


@pytest.mark.parametrize(
    ("args", "shipped"),
    [([], "scenario.schema.json"), (["--study"], "study.schema.json")],
)
def test_schema_verb_prints_the_shipped_schema(args, shipped, capsys):
    assert main(["schema", *args]) == 0
    out = capsys.readouterr().out
    assert json.loads(out) == json.loads((ROOT / "docs" / shipped).read_text(encoding="utf-8"))


def test_schema_verb_is_in_the_help(capsys):
    assert main(["--help"]) == 0
    assert "schema" in capsys.readouterr().out


def test_the_schema_line_of_the_example_is_a_comment_that_names_the_shipped_schema():
    first = EXAMPLE1.read_text(encoding="utf-8").splitlines()[0]
    assert first.startswith("#:schema ")
    target = (EXAMPLE1.parent / first.split(maxsplit=1)[1]).resolve()
    assert target == (ROOT / "docs" / "scenario.schema.json").resolve()


def test_a_reader_that_leaves_early_gets_no_error(tmp_path):
    """`fwat-des schema | head -1`: the rest of the output has nowhere to go; the command
    stops quietly (exit 141, as a shell reports a process ended by SIGPIPE)."""
    import subprocess
    import sys

    code = "import sys; from fwat_des.cli import main; sys.exit(main(['schema']))"
    proc = subprocess.Popen(
        [sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    proc.stdout.close()  # the reader leaves before the command writes (it is still importing)
    _, err = proc.communicate(timeout=60)
    assert err == b""
    assert proc.returncode == 141
