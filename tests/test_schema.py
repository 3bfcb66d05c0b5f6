"""The JSON Schemas for editors: current, valid draft-07, in agreement with the loader.

The schema is checked against the loader (``runner.diagram.load``), which is the reference: every
shipped diagram passes both; edits that the loader rejects and a schema can express (an unknown
parameter, a wrong type, a bad enum value, a range) are rejected by the schema at the same YAML
path; the malformed corpus is rejected by both, except the files listed in NOT_EXPRESSIBLE, whose
problem a schema of one file cannot see (the schema must then accept them, so the list is exact).
"""

from __future__ import annotations

import copy
import functools
import json
import os
import sys
from pathlib import Path

import jsonschema
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from runner.block import registry
from runner.cli import main
from runner.diagram import load
from runner.errors import DiagramError
from runner.schema import builtin_types, diagram_schema, schema_text, study_schema

ROOT = Path(__file__).resolve().parents[1]
DIAGRAMS = ROOT / "diagrams"
SCHEMA_FILE = DIAGRAMS / "schema" / "diagram.schema.json"
STUDY_FILE = DIAGRAMS / "schema" / "study.schema.json"
STUDIES = sorted((DIAGRAMS / "studies").glob("*.yaml"))
SHIPPED = sorted(p for p in DIAGRAMS.rglob("*.yaml") if p not in STUDIES)
MALFORMED = ROOT / "tests" / "malformed"
CORPUS = sorted(MALFORMED.glob("*.yaml"))

_CROSS = "a relation between two values (draft-07 has no way to compare one value with another)"
_REF = "whether a name refers to a declared block or port (a schema cannot look values up)"
_PORTS = "the ports of a block come from its parameters and code, not from the file"
_OTHER_FILE = "the problem is in, or about, another file (the schema sees one file)"
NOT_EXPRESSIBLE = {
    "algebraic_loop": "a cycle through direct feedthrough: needs the blocks' feedthrough graph",
    "driven_twice": "uniqueness of the `to` field across connections cannot be stated in draft-07",
    "input_as_output": _PORTS,
    "output_as_input": _PORTS,
    "unknown_port": _PORTS,
    "unknown_input_port": _PORTS,
    "unknown_block_in_connection": _REF,
    "not_driven": "every input connected: needs the ports of every block",
    "unit_mismatch": _PORTS,
    "width_mismatch": _PORTS,
    "log_pattern_unmatched": "a glob matched against the diagram's signals",
    "sample_time_not_multiple": "a parameter compared with sim.dt: " + _CROSS,
    "saturation_order": "lower <= upper: " + _CROSS,
    "t_end_below_dt": "t_end >= dt: " + _CROSS,
    "sweep_zip_lengths": "equal lengths of several lists: " + _CROSS,
    "sweep_unknown_block": _REF,
    "sweep_unknown_param": "a swept name checked against the block's type: " + _REF,
    "sub_bad_exposed_output": _OTHER_FILE,
    "sub_bad_override": _OTHER_FILE,
    "sub_include_cycle": _OTHER_FILE,
    "sub_includes_itself": _OTHER_FILE,
    "sub_missing_file": _OTHER_FILE,
    "sub_not_utf8": _OTHER_FILE,
    "sub_override_unknown_param": _OTHER_FILE,
    "sub_unknown_input": _OTHER_FILE,
    "sub_unknown_output": _OTHER_FILE,
    # issue 9's input checks
    "duplicate_block": "a repeated key is gone once the YAML is parsed (the editor's parser flags it)",
    "duplicate_key": "a repeated key is gone once the YAML is parsed (the editor's parser flags it)",
    "sub_duplicate_key": _OTHER_FILE,
    "inf_param": "JSON has no infinity: the schema sees no such number",
    "nan_gain": "JSON has no NaN: the schema sees no such number",
    "nan_in_sweep": "JSON has no NaN: the schema sees no such number",
    "limits_unmatched": "a glob matched against the diagram's signals",
    "limits_unordered": "low < high: " + _CROSS,
    "ragged_matrix": "equal row lengths of a list of lists: " + _CROSS,
    "seed_sweep_out_of_range": "a swept sim.seed is a value of a sweep list, checked by the loader: " + _REF,
    "subsystem_run_directly": "a subsystem file is a valid diagram file; only running it is refused",
}
NOT_YAML = {  # the schema sees parsed data; the editor's YAML parser reports these itself
    "not_utf8": "not UTF-8 text",
    "python_tag": "a YAML tag safe_load refuses",
    "yaml_syntax": "a syntax error",
}


@functools.lru_cache(maxsize=1)
def _shared_validator() -> jsonschema.Draft7Validator:
    return jsonschema.Draft7Validator(diagram_schema(builtin_types()))


@pytest.fixture(scope="module")
def validator() -> jsonschema.Draft7Validator:
    return _shared_validator()


def _header(file: Path) -> dict[str, str]:
    out = {}
    for raw in file.read_bytes().decode("utf-8", "replace").splitlines():
        if not raw.startswith("#"):
            break
        key, sep, value = raw[1:].strip().partition(":")
        if sep:
            out.setdefault(key.strip(), value.strip())
    return out


def _fmt(parts) -> str:
    out = ""
    for p in parts:
        out += f"[{p}]" if isinstance(p, int) else ("." if out else "") + str(p)
    return out


def _error_paths(err: jsonschema.ValidationError) -> set[str]:
    """The YAML paths an error points at: its location, plus the key a required /
    additionalProperties / propertyNames error is about; nested anyOf errors included."""
    base = list(err.absolute_path)
    found = {_fmt(base)}
    if err.validator == "required" and isinstance(err.instance, dict):
        found |= {_fmt(base + [k]) for k in err.validator_value if k not in err.instance}
    if err.validator == "additionalProperties" and isinstance(err.instance, dict):
        known = set(err.schema.get("properties", {}))
        found |= {_fmt(base + [k]) for k in err.instance if k not in known}
    if "propertyNames" in list(err.schema_path):  # the error is about a key, not a value
        found.add(_fmt(base + [str(err.instance)]))  # a key YAML read as a number is still a key
    for sub in err.context or []:
        found |= _error_paths(sub)
    return found


def _paths(validator, data) -> set[str]:
    out: set[str] = set()
    for e in validator.iter_errors(data):
        out |= _error_paths(e)
    return out


def _loader_rejects(data, tmp_path: Path) -> DiagramError | None:
    f = tmp_path / "probe.yaml"
    f.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    try:
        load(f)
    except DiagramError as e:
        return e
    return None


# -- the files ---------------------------------------------------------------------------------


def test_committed_schemas_are_current():
    assert SCHEMA_FILE.read_text(encoding="utf-8") == schema_text(diagram_schema(builtin_types())), (
        "run: blockrun schema -o diagrams/schema/diagram.schema.json"
    )
    assert STUDY_FILE.read_text(encoding="utf-8") == schema_text(study_schema()), (
        "run: blockrun schema --study -o diagrams/schema/study.schema.json"
    )


def test_schemas_are_draft07():
    for f in (SCHEMA_FILE, STUDY_FILE):
        schema = json.loads(f.read_text(encoding="utf-8"))
        assert schema["$schema"] == "http://json-schema.org/draft-07/schema#"
        jsonschema.Draft7Validator.check_schema(schema)
        assert "$defs" not in json.dumps(schema) and "prefixItems" not in json.dumps(schema)


def test_cli_writes_the_schema(tmp_path, capsys):
    out = tmp_path / "s.json"
    assert main(["schema", "-o", str(out)]) == 0
    assert json.loads(out.read_text())["title"] == "blockrun diagram"
    capsys.readouterr()
    assert main(["schema", "--study"]) == 0
    assert json.loads(capsys.readouterr().out)["title"] == "blockrun study"


@pytest.mark.parametrize("file", SHIPPED, ids=lambda p: str(p.relative_to(DIAGRAMS)))
def test_shipped_diagram_has_modeline_and_validates(file, validator):
    first = file.read_text(encoding="utf-8").splitlines()[0]
    rel = os.path.relpath(SCHEMA_FILE, file.parent).replace(os.sep, "/")
    assert first == f"# yaml-language-server: $schema={rel}"
    assert (file.parent / rel).resolve() == SCHEMA_FILE.resolve()
    data = yaml.safe_load(file.read_text(encoding="utf-8"))
    errors = [f"{_fmt(e.absolute_path)}: {e.message}" for e in validator.iter_errors(data)]
    assert not errors
    if "inputs" not in data:  # a subsystem file loads only inside a diagram (checked there)
        load(file)  # the loader agrees


@pytest.mark.parametrize("file", STUDIES, ids=lambda p: str(p.relative_to(DIAGRAMS)))
def test_shipped_study_has_modeline_and_validates(file):
    from runner.study.spec import load_study

    first = file.read_text(encoding="utf-8").splitlines()[0]
    rel = os.path.relpath(STUDY_FILE, file.parent).replace(os.sep, "/")
    assert first == f"# yaml-language-server: $schema={rel}"
    data = yaml.safe_load(file.read_text(encoding="utf-8"))
    validator = jsonschema.Draft7Validator(study_schema())
    errors = [f"{_fmt(e.absolute_path)}: {e.message}" for e in validator.iter_errors(data)]
    assert not errors
    load_study(file)  # the study loader agrees


# -- what the schema describes ------------------------------------------------------------------


def test_types_are_an_enum_of_the_registry(validator):
    enum = validator.schema["definitions"]["block"]["properties"]["type"]["enum"]
    assert set(enum) == set(builtin_types()) | {"subsystem"}


def test_parameter_descriptions_carry_units_ranges_defaults(validator):
    props = validator.schema["definitions"]["params.quarter_car"]["properties"]
    for name, field in registry()["quarter_car"].Params.model_fields.items():
        unit = field.json_schema_extra["unit"]
        desc = props[name]["description"]
        assert props[name]["x-unit"] == unit
        if unit != "-":
            assert f"[{unit}]" in desc
        assert f"default {json.dumps(field.default)}" in desc
    assert (
        "range > 0" in validator.schema["definitions"]["params.bump_road"]["properties"]["v"]["description"]
    )


@pytest.fixture
def base() -> dict:
    return yaml.safe_load((DIAGRAMS / "fig9.yaml").read_text(encoding="utf-8"))


def _edit(data: dict, path: list, value) -> dict:
    data = copy.deepcopy(data)
    node = data
    for p in path[:-1]:
        node = node.setdefault(p, {}) if isinstance(node, dict) else node[p]
    node[path[-1]] = value
    return data


EDITS = {  # name: (YAML path, value, the path an error must name)
    "misspelt parameter": (["blocks", "car", "params", "Pss"], 1.0e7, "blocks.car.params.Pss"),
    "wrong type": (["blocks", "bumps", "params", "h"], "tall", "blocks.bumps.params.h"),
    "bad block mode": (["blocks", "u0", "type"], "constnat", "blocks.u0.type"),
    "bad sweep mode": (["sweep"], {"mode": "product", "params": {"bumps.h": [0.1]}}, "sweep.mode"),
    "bad literal": (["blocks", "iso", "params", "road_class"], "Z", "blocks.iso.params.road_class"),
    "bad solver": (["sim", "solver"], "rk45", "sim.solver"),
    "out of range": (["blocks", "bumps", "params", "v"], -15.0, "blocks.bumps.params.v"),
    "negative bump time": (["blocks", "bumps", "params", "bumps"], [7.0, -1.0], "blocks.bumps.params.bumps"),
    "file on a block": (["blocks", "car", "file"], "x.yaml", "blocks.car.file"),
    "bad endpoint": (["connections", 0, "from"], "iso", "connections[0].from"),
    "bad metrics stat": (
        ["metrics", "stats"],
        {"s": {"signal": "car.zs", "stat": "median"}},
        "metrics.stats.s.stat",
    ),
    "bad recording rate": (["recording"], {"rate_hz": "fast"}, "recording.rate_hz"),
}


@pytest.mark.parametrize("name", list(EDITS))
def test_edit_fails_in_schema_and_loader(name, base, validator, tmp_path):
    path, value, where = EDITS[name]
    data = _edit(base, path, value)
    assert where in _paths(validator, data), sorted(_paths(validator, data))
    sub = DIAGRAMS / "subsystems"
    (tmp_path / "subsystems").mkdir()
    (tmp_path / "subsystems" / "adaptive_adrc.yaml").write_text((sub / "adaptive_adrc.yaml").read_text())
    err = _loader_rejects(data, tmp_path)
    assert err is not None and err.path.startswith(where.split("[")[0].rsplit(".", 1)[0])


ACCEPTED = {  # edits the loader accepts through a before-validator: the schema must accept them too
    "lower-case road class": (["blocks", "iso", "params", "road_class"], "c"),
    "one bump time": (["blocks", "bumps", "params", "bumps"], 7.0),
    "sweep of seeds": (["sweep"], {"params": {"sim.seed": [1, 2]}}),
    "range sweep": (
        ["sweep"],
        {"mode": "zip", "params": {"bumps.h": {"start": 0.05, "stop": 0.1, "num": 2}}},
    ),
}


@pytest.mark.parametrize("name", list(ACCEPTED))
def test_edit_passes_schema_and_loader(name, base, validator, tmp_path):
    path, value = ACCEPTED[name]
    data = _edit(base, path, value)
    if path[0] == "blocks" and path[-1] == "road_class":
        data["blocks"]["iso"]["params"].pop("Gq")  # road_class and Gq are exclusive
    assert not _paths(validator, data)
    sub = DIAGRAMS / "subsystems"
    (tmp_path / "subsystems").mkdir()
    (tmp_path / "subsystems" / "adaptive_adrc.yaml").write_text((sub / "adaptive_adrc.yaml").read_text())
    assert _loader_rejects(data, tmp_path) is None


BUMPS_VALUES = [  # the shorthand of plain numbers, its mixtures and mistakes
    2.0,
    0,
    [2.0, 4.0],
    [2.0, {"t1": 6.0, "length": 3.0, "h": 0.05}],
    [{"t1": 1.0, "duration": 0.2}],
    [],
    -1.0,
    [2.0, -4.0],
    ["2.0x"],
    [{"length": 3.0}],
    [{"t1": 1.0, "len": 3.0}],
    [{"t1": 1.0, "length": -3.0}],
    [True],
    {"t1": 1.0},
    "soon",
]


@pytest.mark.parametrize("bumps", BUMPS_VALUES, ids=repr)
def test_bump_shorthand_agrees_with_loader(bumps, validator, tmp_path):
    data = {
        "name": "b",
        "sim": {"t_end": 0.01, "dt": 0.001},
        "blocks": {"r": {"type": "bump_road", "params": {"bumps": bumps}}},
    }
    by_schema = not list(validator.iter_errors(data))
    by_loader = _loader_rejects(data, tmp_path) is None
    assert by_schema == by_loader


def test_every_block_type_with_defaults_agrees(validator, tmp_path):
    for name, cls in builtin_types().items():
        if any(f.is_required() for f in cls.Params.model_fields.values()):
            continue
        data = {"name": "one", "sim": {"t_end": 0.01, "dt": 0.001}, "blocks": {"b": {"type": name}}}
        assert not list(validator.iter_errors(data)), name
        err = _loader_rejects(data, tmp_path)
        assert err is None or "not connected" in err.message, (name, err)


def test_plugin_blocks_are_in_the_schema(tmp_path, monkeypatch, capsys):
    mod = tmp_path / "editor_schema_plugin.py"
    mod.write_text(
        "from runner.block import Block, BlockParams, Port, param, register\n"
        "@register('editor_schema_cube')\n"
        "class Cube(Block):\n"
        "    '''y = c u^3.'''\n"
        "    class Params(BlockParams):\n"
        "        c: float = param(1.0, 'm', 'coefficient', gt=0)\n"
        "    inputs = (Port('u'),)\n"
        "    outputs = (Port('y'),)\n"
        "    def output(self, t, x, u, p):\n"
        "        return (p.c * u[0] ** 3,)\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    assert main(["schema", "--blocks", "editor_schema_plugin"]) == 0
    schema = json.loads(capsys.readouterr().out)
    assert "editor_schema_cube" in schema["definitions"]["block"]["properties"]["type"]["enum"]
    c = schema["definitions"]["params.editor_schema_cube"]["properties"]["c"]
    assert c["exclusiveMinimum"] == 0 and "[m]" in c["description"]
    v = jsonschema.Draft7Validator(schema)
    good = {"name": "p", "blocks": {"q": {"type": "editor_schema_cube", "params": {"c": 2.0}}}}
    assert not list(v.iter_errors(good))
    assert list(v.iter_errors(_edit(good, ["blocks", "q", "params", "c"], -2.0)))
    sys.modules.pop("editor_schema_plugin", None)


# -- the malformed corpus -----------------------------------------------------------------------


def test_not_expressible_lists_name_corpus_files():
    names = {f.stem for f in CORPUS}
    assert set(NOT_EXPRESSIBLE) <= names and set(NOT_YAML) <= names


@pytest.mark.parametrize("file", CORPUS, ids=lambda p: p.stem)
def test_schema_agrees_with_loader_on_corpus(file, validator):
    head = _header(file)
    if file.stem in NOT_YAML:
        with pytest.raises(yaml.YAMLError if file.stem != "not_utf8" else UnicodeDecodeError):
            yaml.safe_load(file.read_text(encoding="utf-8"))
        return
    data = yaml.safe_load(file.read_text(encoding="utf-8"))
    found = _paths(validator, data)
    if "args" in head or file.stem in NOT_EXPRESSIBLE:
        # the file alone is valid to a schema (the problem is on the command line, or not one a
        # schema can express): the schema accepts it, so the list above stays exact
        assert not found, (file.stem, sorted(found))
        return
    expected = head["path"]
    assert found, f"{file.stem}: the loader rejects it ({head.get('problem')}), the schema accepts it"
    expected = "" if expected == "-" else expected
    # the schema names the loader's path, or a place inside the value there
    assert any(f == expected or f.startswith((expected + ".", expected + "[")) for f in found), (
        expected,
        sorted(found),
    )


# -- the study schema ---------------------------------------------------------------------------


STUDY = {
    "name": "b0_study",
    "diagram": "../fig7.yaml",
    "seeds": {"train": [1, 5], "test": [6, 10]},
    "variants": {"tuned": {"ctrl.eso.b0": 0.0279}, "grid": {"ctrl.eso.w": [2.0, 3.0, 4.0]}},
    "windows": {"plain": [0.0, 7.0], "bumps": "bumps"},
    "measures": ["acc_rms", "defl_rms"],
    "objective": {"plain.acc_rms": 1.0, "bumps.defl_rms": 0.5},
}


@pytest.mark.parametrize(
    "edit,ok",
    [
        (None, True),
        ((["seeds", "train"], [1]), False),
        ((["seeds", "train"], [1, -2]), False),
        ((["windows", "late"], "after"), False),
        ((["windows", "late"], [1.0, 2.0, 3.0]), False),
        ((["variants", "bad"], {"ctrl..b0": 1.0}), False),
        ((["variants", "held"], {"fixed_alpha": [0.0, 1.0]}), True),  # a switch: a plain name
        ((["variants", "plain"], {}), True),  # the diagram as it is
        ((["chunk"], 0), False),  # from the study model: chunk >= 1
        ((["objective", "acc_rms"], 1.0), False),
        ((["objective", "plain.acc_rms"], "high"), False),
        ((["measure"], ["acc_rms"]), False),
    ],
)
def test_study_schema(edit, ok):
    v = jsonschema.Draft7Validator(study_schema())
    data = STUDY if edit is None else _edit(STUDY, *edit)
    assert (not list(v.iter_errors(data))) == ok


# -- schema and parameter models agree on values drawn at random ---------------------------------

_ANY = st.recursive(
    st.none()
    | st.integers(-3000, 3000)
    | st.floats(-1e6, 1e6, allow_nan=False)
    | st.text(alphabet="abcxyzABCH+-*", max_size=4),
    lambda inner: (
        st.lists(inner, max_size=3)
        | st.dictionaries(st.sampled_from(["t1", "length", "h", "q"]), inner, max_size=3)
    ),
    max_leaves=6,
)
_LIKELY = (
    st.sampled_from(
        [
            0,
            1,
            2,
            0.5,
            3.0,
            0.01,
            0.05,
            -0.5,
            "++",
            "+-",
            "+-+",
            "C",
            "c",
            "Z",
            [1.0, 2.0],
            [{"t1": 1.0, "length": 2.0}],
            None,
        ]
    )
    | st.floats(0.0, 100.0)
    | st.integers(1, 5)
)
_VALUES = st.one_of(_LIKELY, _LIKELY, _LIKELY, _ANY)  # mostly plausible values, so both verdicts occur
# types whose parameter rules a schema can hold in full (no cross-field validators)
_FUZZED = [
    "gain",
    "mux",
    "step",
    "sum",
    "iso8608_road",
    "accelerometer",
    "bump_road",
    "constant",
    "unit_delay",
    "zero_order_hold",
    "integrator",
    "demux",
]


def _params_of(type_name: str):
    names = [*registry()[type_name].Params.model_fields, "Pss"]  # its own parameters and a typo
    return st.tuples(st.just(type_name), st.dictionaries(st.sampled_from(names), _VALUES, max_size=3))


@settings(max_examples=300, deadline=None, derandomize=True)
@given(case=st.sampled_from(_FUZZED).flatmap(_params_of))
def test_random_parameters_agree_with_the_model(case):
    """No booleans and no numbers written as strings: there the schema is stricter on purpose
    (see test_known_divergences)."""
    type_name, params = case
    data = {"name": "f", "blocks": {"b": {"type": type_name, "params": params}}}
    by_schema = not list(_shared_validator().iter_errors(data))
    cls = registry()[type_name]
    try:
        cls.Params.model_validate(params)
        by_model = True
    except ValueError:  # pydantic's ValidationError
        by_model = False
    assert by_schema == by_model, (type_name, params)


def test_known_divergences(validator):
    """The loader (pydantic, lax mode) turns "1.5" into a number; the schema does not,
    so an editor flags them. (PyYAML also reads an unquoted 1e-3 as a string, which the loader
    converts; yaml-language-server reads YAML 1.2, where 1e-3 is a number.)"""
    gain = registry()["gain"].Params
    assert gain.model_validate({"k": "1.5"}).k == 1.5
    data = {"name": "d", "blocks": {"g": {"type": "gain", "params": {"k": "1.5"}}}}
    assert list(validator.iter_errors(data))
    # a boolean is no number for either (issue 9): the model refuses it as the schema does
    with pytest.raises(ValueError, match="true/false|boolean|bool"):
        gain.model_validate({"k": True})
    data = {"name": "d", "blocks": {"g": {"type": "gain", "params": {"k": True}}}}
    assert list(validator.iter_errors(data))
