"""JSON Schemas (draft-07) of diagram and study files, for editors and for checking files by hand.

The diagram schema is built from the pydantic models of :mod:`runner.diagram` and from the block
registry (plug-in blocks included): ``type`` is an enum of the registered names, and each type's
``params`` are its parameter model with types, ``enum``\\ s for ``Literal``\\ s, ranges, units and
defaults (the units, ranges and defaults also written into the descriptions, which editors show on
hover). Connection endpoints are ``block.port`` patterns. yaml-language-server reads the schema
from a modeline on the first line of a diagram::

    # yaml-language-server: $schema=schema/diagram.schema.json

What a schema cannot check (it sees one file and no block's ports): whether an endpoint names a
block and port of the diagram, algebraic loops, widths and units of connected ports, the files of
subsystems and the overrides into them, the values of a sweep against the swept parameter, and
cross-field rules of a block's parameters (``lower <= upper``, a proper transfer function). The
loader (``blockrun validate``) checks all of them.

Where the loader is more lenient the schema is stricter on purpose: pydantic's lax mode reads the
string ``"1.5"`` and ``true`` as numbers, the schema wants a number; block names and endpoints
are ASCII letters, digits and ``_`` (the loader also takes other Unicode letters). Values a
block's before-validator converts are described by its ``json_schema_input_type`` (the bump
road's plain start times, a lower-case ISO road class).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from .block import registry
from .diagram import ConnectionSpec, DiagramSpec, SimConfig, SweepSpec, ViewSpec

__all__ = [
    "DRAFT",
    "SCHEMA_DIR",
    "add_subcommand",
    "builtin_types",
    "diagram_schema",
    "run_subcommand",
    "schema_text",
    "study_schema",
]

DRAFT = "http://json-schema.org/draft-07/schema#"
SCHEMA_DIR = Path("diagrams") / "schema"
"""Where the shipped schema files live, relative to the repository root."""

NAME_PATTERN = r"^[A-Za-z0-9_]+$"
ENDPOINT_PATTERN = r"^[A-Za-z0-9_]+(\.[A-Za-z0-9_]+)+$"
DOTTED_PATTERN = r"^[A-Za-z0-9_]+(\.[A-Za-z0-9_]+)+$"
SETTING_PATTERN = r"^[A-Za-z0-9_]+(\.[A-Za-z0-9_]+)*$"  # block.param, or a study switch name
REFERENCE_PATTERN = r"^\$[A-Za-z_][A-Za-z0-9_]*$"  # "$b0": the value of a parameter the file declares
FLOAT_MAX = sys.float_info.max  # a finite bound: rejects .inf where the loader does


# ---------------------------------------------------------------------------------------------
# pydantic (JSON Schema 2020-12 flavour) -> draft-07
# ---------------------------------------------------------------------------------------------


def builtin_types() -> dict[str, type]:
    """The block types shipped in the ``blocks`` package (what the committed schema lists)."""
    return {n: c for n, c in registry().items() if c.__module__.split(".")[0] == "blocks"}


def _to_draft07(node: Any) -> Any:
    """Rewrite what pydantic emits for 2020-12 into draft-07: ``prefixItems``, ``$ref`` siblings."""
    if isinstance(node, list):
        return [_to_draft07(e) for e in node]
    if not isinstance(node, dict):
        return node
    out = {k: _to_draft07(v) for k, v in node.items()}
    if "prefixItems" in out:  # a fixed-length tuple
        out["items"] = out.pop("prefixItems")
        out.setdefault("additionalItems", False)
    if "$ref" in out and len(out) > 1:  # draft-07 ignores every keyword beside $ref
        ref = out.pop("$ref")
        out = {"allOf": [{"$ref": ref}], **out}
    out.pop("title", None)
    return out


def _model_schema(model, prefix: str, definitions: dict[str, Any]) -> dict[str, Any]:
    """``model``'s validation schema with its nested models moved into ``definitions``."""
    raw = model.model_json_schema(mode="validation", ref_template=f"#/definitions/{prefix}{{model}}")
    for name, sub in raw.pop("$defs", {}).items():
        definitions[f"{prefix}{name}"] = _to_draft07(sub)
    return _to_draft07(raw)


def _range_text(prop: dict[str, Any]) -> str:
    words = []
    for key, sym in (
        ("exclusiveMinimum", ">"),
        ("minimum", ">="),
        ("exclusiveMaximum", "<"),
        ("maximum", "<="),
    ):
        for member in [prop, *prop.get("anyOf", [])]:
            if key in member and member[key] != FLOAT_MAX:
                words.append(f"{sym} {member[key]:g}")
    return ", ".join(words)


def _describe_params(schema: dict[str, Any]) -> dict[str, Any]:
    """Fold unit, range and default of each parameter into its description (editors show it)."""
    for name, prop in schema.get("properties", {}).items():
        unit = prop.pop("unit", None)
        parts = [prop.get("description", "") or name]
        if unit and unit != "-":
            parts[0] += f" [{unit}]"
        rng = _range_text(prop)
        if rng:
            parts.append(f"range {rng}")
        if "default" in prop:
            parts.append(f"default {json.dumps(prop['default'])}")
        elif name in schema.get("required", []):
            parts.append("required")
        prop["description"] = "; ".join(parts)
        if unit is not None:
            prop["x-unit"] = unit
    return schema


# ---------------------------------------------------------------------------------------------
# The pieces of a diagram
# ---------------------------------------------------------------------------------------------


def _block_types(
    definitions: dict[str, Any], types: dict[str, type]
) -> tuple[list[str], list[dict[str, Any]]]:
    """(type names, one if/then rule per type giving its params schema)."""
    names, rules = [], []
    for type_name, cls in sorted(types.items()):
        key = f"params.{type_name}"
        params = _referable(_describe_params(_model_schema(cls.Params, f"{key}.", definitions)))
        doc = (cls.__doc__ or "").strip().splitlines()
        params["description"] = f"parameters of {type_name}" + (f": {doc[0]}" if doc else "")
        definitions[key] = params
        names.append(type_name)
        rules.append(
            {
                "if": {"properties": {"type": {"const": type_name}}, "required": ["type"]},
                "then": {
                    "properties": {
                        "params": {"$ref": f"#/definitions/{key}"},
                        "file": {"not": {}, "description": "only subsystems have a file"},
                    }
                },
            }
        )
    rules.append(
        {
            "if": {"properties": {"type": {"const": "subsystem"}}, "required": ["type"]},
            "then": {
                "required": ["file"],
                "properties": {
                    "params": {
                        "type": "object",
                        "description": "the subsystem's own parameters (name: value) and overrides "
                        "of its blocks' parameters (block.param: value)",
                        "propertyNames": {"type": "string", "pattern": SETTING_PATTERN},
                    }
                },
            },
        }
    )
    return names, rules


def _referable(schema: dict[str, Any]) -> dict[str, Any]:
    """Every parameter may also be ``$name``: the value of a parameter the file declares.

    A number, list or flag keeps its own keywords (they do not apply to strings) and also takes a
    string of the reference's pattern; a string, an enum or an optional value gets the reference
    as one more alternative.
    """
    ref = {"$ref": "#/definitions/reference"}
    for name, prop in list(schema.get("properties", {}).items()):
        kind = prop.get("type")
        if "anyOf" in prop:
            prop["anyOf"].append(ref)
        elif kind in ("number", "integer", "array", "boolean", "object") and not {
            "enum",
            "const",
            "pattern",
        } & set(prop):
            prop["type"] = [kind, "string"]
            prop["pattern"] = REFERENCE_PATTERN
        else:
            keep = {k: prop.pop(k) for k in ("description", "default", "x-unit") if k in prop}
            schema["properties"][name] = {**keep, "anyOf": [prop, ref]}
    return schema


def _block_schema(definitions: dict[str, Any], types: dict[str, type]) -> dict[str, Any]:
    names, rules = _block_types(definitions, types)
    return {
        "type": "object",
        "description": "a block: {type: <block type>, params: {...}}, or a subsystem: "
        "{type: subsystem, file: <path relative to this file>, params: {block.param: value}}",
        "properties": {
            "type": {
                "enum": names + ["subsystem"],
                "description": "a block type (`blockrun blocks`) or subsystem",
            },
            "params": {"type": "object", "description": "parameters (`blockrun blocks` lists them)"},
            "file": {"type": "string", "description": "subsystems only: the YAML file, relative to this one"},
        },
        "required": ["type"],
        "additionalProperties": False,
        "allOf": rules,
    }


def _connection_schema() -> dict[str, Any]:
    endpoint = {"type": "string", "pattern": ENDPOINT_PATTERN}
    return {
        "type": "object",
        "description": ConnectionSpec.__doc__ or "a signal: from an output to an input",
        "properties": {
            "from": {**endpoint, "description": "an output, block.port (e.g. car.zs)"},
            "to": {**endpoint, "description": "an input, block.port (e.g. kf.m3)"},
        },
        "required": ["from", "to"],
        "additionalProperties": False,
    }


def _sweep_schema(definitions: dict[str, Any]) -> dict[str, Any]:
    schema = _model_schema(SweepSpec, "sweep.", definitions)
    values = schema["properties"]["params"]["additionalProperties"]
    for member in values.get("anyOf", []):
        if member.get("type") == "array":
            member["minItems"] = 1
    schema["properties"]["params"].update(
        {
            "minProperties": 1,
            "propertyNames": {"type": "string", "pattern": SETTING_PATTERN},
            "patternProperties": {
                r"^sim\.seed$": {
                    "type": "array",
                    "minItems": 1,
                    "items": {"type": "integer", "minimum": 0},
                    "description": "one seed per variant",
                }
            },
        }
    )
    schema["properties"]["params"]["description"] = (
        "block.param (dotted into subsystems), a declared parameter (ctrl.b0) or sim.seed: "
        "a list of values or {start, stop, num}"
    )
    return schema


def _finite(schema: dict[str, Any]) -> dict[str, Any]:
    """Bound every number of a model that forbids inf (``allow_inf_nan=False``)."""
    for prop in schema.get("properties", {}).values():
        for member in [prop, *prop.get("anyOf", [])]:
            if member.get("type") == "number":
                member.setdefault("maximum", FLOAT_MAX)
                member.setdefault("minimum", -FLOAT_MAX)
    return schema


def _section(name: str, definitions: dict[str, Any]) -> dict[str, Any]:
    """The schema of a section validated by its own module (``metrics:``, ``recording:``).

    The owners register their models with :func:`runner.diagram.sections.register_section`; a
    section whose owner declares no model accepts any mapping.
    """
    from .diagram.sections import section_models

    cls = section_models().get(name)
    if cls is None:
        return {"type": "object"}
    return _model_schema(cls, f"{name}.", definitions)


def _nullable(schema: dict[str, Any]) -> dict[str, Any]:
    return {"anyOf": [schema, {"type": "null"}]}


def _sim_schema(definitions: dict[str, Any]) -> dict[str, Any]:
    sim = _finite(_model_schema(SimConfig, "sim.", definitions))
    from .solvers import solvers

    sim["properties"]["solver"]["enum"] = list(solvers())
    return _describe_params(sim)


def diagram_schema(types: dict[str, type] | None = None) -> dict[str, Any]:
    """The JSON Schema (draft-07) of a diagram file.

    Parameters
    ----------
    types : {name: Block subclass}, optional
        The block types the schema knows; default: every type registered now
        (:func:`runner.block.registry`).

    Returns
    -------
    dict
        A schema; ``json.dumps`` it. Plug-in block types are in it when their modules were
        imported first (``runner.block.load_plugins``).
    """
    definitions: dict[str, Any] = {}
    base = _model_schema(DiagramSpec, "diagram.", definitions)
    props = base["properties"]
    definitions["reference"] = {
        "type": "string",
        "pattern": REFERENCE_PATTERN,
        "description": "$name: the value of the parameter name declared under params: in this file",
    }
    definitions["block"] = _block_schema(definitions, registry() if types is None else types)
    definitions["connection"] = _connection_schema()
    props["sim"] = _sim_schema(definitions)
    props["blocks"] = {
        "type": "object",
        "description": "name: block (names are letters, digits, _)",
        "propertyNames": {"type": "string", "pattern": NAME_PATTERN},
        "additionalProperties": {"$ref": "#/definitions/block"},
    }
    props["connections"] = {
        "type": "array",
        "items": {"$ref": "#/definitions/connection"},
        "description": "signals, each {from: block.port, to: block.port}",
    }
    props["inputs"] = {
        "type": "object",
        "description": "subsystem files: exposed input: block.port or a list",
        "additionalProperties": {
            "anyOf": [
                {"type": "string", "pattern": ENDPOINT_PATTERN},
                {"type": "array", "items": {"type": "string", "pattern": ENDPOINT_PATTERN}},
            ]
        },
    }
    props["outputs"] = {
        "type": "object",
        "description": "subsystem files: exposed output: block.port",
        "additionalProperties": {"type": "string", "pattern": ENDPOINT_PATTERN},
    }
    props["params"]["description"] = (
        "the file's own parameters (name: {default, unit, bounds, description}); its blocks use one "
        "as $name, and the diagram that includes the file sets it as sub.name"
    )
    props["params"]["propertyNames"] = {"type": "string", "pattern": r"^[A-Za-z_][A-Za-z0-9_]*$"}
    props["sweep"] = _nullable(_sweep_schema(definitions))
    props["views"] = _nullable({"type": "array", "items": _model_schema(ViewSpec, "view.", definitions)})
    props["metrics"] = _nullable(_section("metrics", definitions))
    props["recording"] = _nullable(_section("recording", definitions))
    props["log"]["description"] = "block.port globs of the signals to record, e.g. [car.*, ctrl.alpha]"
    for key in ("name", "description"):
        props[key]["type"] = "string"
    props["name"]["pattern"] = NAME_PATTERN  # it names out/<name> (runner.outdir.check_name)
    props["name"]["maxLength"] = 100
    if "limits" in props:
        props["limits"] = _nullable(_section("limits", definitions))
    return {
        "$schema": DRAFT,
        "title": "blockrun diagram",
        "description": "A blockrun block diagram (generated by `blockrun schema`; do not edit).",
        "type": "object",
        "properties": props,
        "required": base.get("required", ["name", "blocks"]),
        "additionalProperties": False,
        "definitions": dict(sorted(definitions.items())),
    }


# ---------------------------------------------------------------------------------------------
# Study files
# ---------------------------------------------------------------------------------------------


def _study_sections() -> dict[str, Any]:
    """The sections of a study file whose shape the study model checks in Python."""
    seed_range = {
        "type": "array",
        "items": [{"type": "integer", "minimum": 0}] * 2,
        "minItems": 2,
        "additionalItems": False,
        "description": "[a, b]: the range of seeds",
    }
    window = {
        "anyOf": [
            {
                "type": "array",
                "items": [{"type": "number"}, {"type": "number"}],
                "minItems": 2,
                "additionalItems": False,
                "description": "[t0, t1] in s",
            },
            {"const": "bumps", "description": "while the diagram's bumps pass"},
        ]
    }
    override = {
        "type": "object",
        "propertyNames": {"type": "string", "pattern": SETTING_PATTERN},
        "description": "block.param (or a switch: name): value (an override) or [values] (one variant each)",
    }
    return {
        "name": {"type": "string", "description": "the study's name"},
        "description": {"type": "string"},
        "diagram": {"type": "string", "description": "the diagram file, relative to this one"},
        "seeds": {
            "type": "object",
            "properties": {"train": seed_range, "test": seed_range},
            "additionalProperties": False,
            "description": "seed ranges for training and testing",
        },
        "variants": {
            "type": "object",
            "propertyNames": {"type": "string", "pattern": NAME_PATTERN},
            "additionalProperties": override,
            "description": "name: the variant's parameters",
        },
        "windows": {
            "type": "object",
            "propertyNames": {"type": "string", "pattern": NAME_PATTERN},
            "additionalProperties": window,
            "description": "name: a time window",
        },
        "measures": {
            "type": "array",
            "items": {"type": "string"},
            "minItems": 1,
            "uniqueItems": True,
            "description": "measures computed in every window (e.g. acc_rms, defl_rms)",
        },
        "objective": {
            "type": "object",
            "minProperties": 1,
            "propertyNames": {"type": "string", "pattern": r"^[A-Za-z0-9_]+\.[A-Za-z0-9_]+$"},
            "additionalProperties": {"type": "number"},
            "description": "window.measure: weight; the study minimises the weighted sum",
        },
    }


def study_schema() -> dict[str, Any]:
    """The JSON Schema (draft-07) of a study file (``blockrun study``).

    Built from the study model (:class:`runner.study.spec.StudySpec`), with the sections whose
    shape the model checks in Python described here: ``seeds: {train: [a, b], test: [a, b]}``,
    ``variants: {name: {block.param or switch: value or [values]}}``, ``windows: {name: [t0, t1]
    or "bumps"}``, ``measures: [...]`` and ``objective: {window.measure: weight}``.
    """
    from .study.spec import StudySpec

    definitions: dict[str, Any] = {}
    model = _model_schema(StudySpec, "study.", definitions)
    props = dict(model["properties"])
    props.update({k: v for k, v in _study_sections().items() if k in props})
    out = {
        "$schema": DRAFT,
        "title": "blockrun study",
        "description": "A study: variants of a diagram run on training and test seeds and scored "
        "(generated by `blockrun schema --study`; do not edit).",
        "type": "object",
        "properties": props,
        "required": model.get("required", ["name", "diagram"]),
        "additionalProperties": False,
    }
    if definitions:
        out["definitions"] = definitions
    return out


def schema_text(schema: dict[str, Any]) -> str:
    """The file text of a schema: sorted, indented JSON with a final newline (stable for diffs)."""
    return json.dumps(schema, indent=1, sort_keys=False, ensure_ascii=False) + "\n"


# ---------------------------------------------------------------------------------------------
# blockrun schema [-o FILE] [--study]
# ---------------------------------------------------------------------------------------------


def add_subcommand(subparsers) -> argparse.ArgumentParser:
    """Register ``blockrun schema`` on an argparse subparsers object."""
    p = subparsers.add_parser("schema", help="write the JSON Schema of diagram (or study) files")
    p.add_argument("-o", "--output", metavar="FILE", help="write to FILE (default: print)")
    p.add_argument("--study", action="store_true", help="the schema of study files instead")
    p.add_argument(
        "--blocks",
        action="append",
        default=[],
        metavar="MODULE",
        help="import block types from this Python module (repeatable)",
    )
    return p


def run_subcommand(args) -> int:
    """Run ``blockrun schema`` (plug-in modules are imported by the caller first)."""
    text = schema_text(study_schema() if args.study else diagram_schema())
    if not args.output:
        sys.stdout.write(text)
        return 0
    out = Path(args.output)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(text, encoding="utf-8")
    except OSError as e:
        print(
            f"error: {args.output}: cannot write the schema ({e.strerror}); check the path", file=sys.stderr
        )
        return 2
    print(f"wrote {out}")
    return 0
