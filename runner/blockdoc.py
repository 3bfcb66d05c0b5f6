"""The block reference (docs/blocks.md), generated from the registry: ``blockrun blocks --markdown``.

For each registered type: its summary and equations (the docstring's text before its first
numpydoc section), its ports with units and widths, its states, its parameters with units,
ranges and defaults, and a YAML example (the docstring's ``.. code-block:: yaml``, else one
built from the defaults).
"""

from __future__ import annotations

import inspect
import json
import re
import sys
import types
import typing
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel

from .block import registry

__all__ = [
    "DOC_PATH",
    "block_section",
    "docstring_parts",
    "example_yaml",
    "reference_markdown",
    "run_subcommand",
]

DOC_PATH = Path("docs") / "blocks.md"
_SECTION = re.compile(r"^([A-Z][A-Za-z ]+)\n-{3,}\s*$", re.MULTILINE)


def docstring_parts(doc: str) -> tuple[str, str, dict[str, str]]:
    """(summary line, description before the first section, {section title: body})."""
    doc = inspect.cleandoc(doc or "")
    matches = list(_SECTION.finditer(doc))
    head = doc[: matches[0].start()] if matches else doc
    sections = {}
    for i, m in enumerate(matches):
        end = matches[i + 1].start() if i + 1 < len(matches) else len(doc)
        sections[m.group(1).strip()] = doc[m.end() : end].strip("\n")
    summary, _, rest = head.strip().partition("\n")
    return summary.strip(), rest.strip("\n"), sections


def _code_blocks(text: str) -> list[str]:
    """The bodies of ``.. code-block:: yaml`` directives in ``text`` (dedented)."""
    out = []
    lines = text.splitlines()
    for i, line in enumerate(lines):
        if line.strip() == ".. code-block:: yaml":
            indent = len(line) - len(line.lstrip())
            body = []
            for nxt in lines[i + 1 :]:
                if nxt.strip() and len(nxt) - len(nxt.lstrip()) <= indent:
                    break
                body.append(nxt)
            out.append(inspect.cleandoc("\n".join(body)))
    return out


def _without_code_blocks(text: str) -> str:
    lines, out, skip_indent = text.splitlines(), [], None
    for line in lines:
        ind = len(line) - len(line.lstrip())
        if skip_indent is not None:
            if not line.strip() or ind > skip_indent:
                continue
            skip_indent = None
        if line.strip() == ".. code-block:: yaml":
            skip_indent = ind
            continue
        out.append(line)
    return "\n".join(out).strip("\n")


def example_yaml(cls) -> str:
    """A YAML line declaring one block of ``cls``: the docstring's example, else from the defaults."""
    found = _code_blocks(inspect.getdoc(cls) or "")
    if found:
        return found[0]
    desc = cls.describe()
    params = {
        p["name"]: p["default"] for p in desc["params"] if not p["required"] and p["default"] is not None
    }
    spec: dict[str, Any] = {"type": desc["type"]}
    if params:
        spec["params"] = params
    text = yaml.safe_dump({desc["type"]: spec}, default_flow_style=None, sort_keys=False, width=100)
    return text.strip()


def _range(cons: dict[str, Any]) -> str:
    sym = {"gt": ">", "ge": ">=", "lt": "<", "le": "<="}
    return ", ".join(f"{sym[k]} {v:g}" for k, v in cons.items()) or ""


def _type_text(ann: Any) -> str:
    """``float | None``, ``Literal['a', 'b']``, ``list[Bump]`` from an annotation."""
    origin, args = typing.get_origin(ann), typing.get_args(ann)
    if origin is typing.Literal:
        return " \\| ".join(repr(a) for a in args)
    if origin in (typing.Union, types.UnionType):
        return " \\| ".join(_type_text(a) for a in args)
    if origin is not None:
        return f"{getattr(origin, '__name__', str(origin))}[{', '.join(_type_text(a) for a in args)}]"
    if ann is type(None):
        return "None"
    return getattr(ann, "__name__", str(ann))


def _default_text(v: Any) -> str:
    def plain(x: Any) -> Any:
        if isinstance(x, BaseModel):
            return x.model_dump(exclude_none=True)
        if isinstance(x, (list, tuple)):
            return [plain(e) for e in x]
        return x

    return json.dumps(plain(v), default=str)


def _cell(v: Any) -> str:
    return str(v).replace("|", "\\|").replace("\n", " ")


def _ports(cls) -> list[tuple[str, Any]]:
    inst = cls.example() or cls  # the docstring example's ports where the defaults build none
    return [("in", q) for q in inst.inputs] + [("out", q) for q in inst.outputs]


def block_section(name: str, cls) -> str:
    """The Markdown section of one block type."""
    summary, body, _sections = docstring_parts(inspect.getdoc(cls) or "")
    desc = cls.describe()
    out = [f"## `{name}`", "", summary or "(no description)", ""]
    body = _without_code_blocks(body)
    if body:
        out += ["```text", body, "```", ""]
    ports = _ports(cls)
    if ports:
        out += ["| port | direction | unit | width | description |", "|---|---|---|---|---|"]
        out += [
            f"| `{q.name}` | {d} | {q.unit or 'any'} | {q.width} | {_cell(q.description)} |" for d, q in ports
        ]
        out.append("")
    states = [f"`{s}`" for s in desc["states"]] + [f"`{s}` (discrete)" for s in desc["discrete_states"]]
    if states:
        out += [f"States: {', '.join(states)}.", ""]
    if (ports or states) and any(f.is_required() for f in cls.Params.model_fields.values()):
        out += [
            "(Ports and states of the example below: their widths and number follow from the parameters.)",
            "",
        ]
    if desc["noise"]:
        out += [
            f"Noise: {', '.join(desc['noise'])} (one standard normal per step, from the block's own stream).",
            "",
        ]
    if desc["params"]:
        out += ["| parameter | type | unit | range | default | description |", "|---|---|---|---|---|---|"]
        fields = cls.Params.model_fields
        for p in desc["params"]:
            f = fields[p["name"]]
            default = (
                "required"
                if p["required"]
                else f"`{_cell(_default_text(f.get_default(call_default_factory=True)))}`"
            )
            out.append(
                f"| `{p['name']}` | {_type_text(f.annotation)} | {p['unit']} | {_range(p.get('constraints', {}))} "
                f"| {default} | {_cell(p['description'])} |"
            )
        out.append("")
    else:
        out += ["No parameters.", ""]
    out += ["```yaml", example_yaml(cls), "```", ""]
    return "\n".join(out)


def reference_markdown() -> str:
    """The whole block reference (the registered types, sorted by name)."""
    types = registry()
    head = [
        "# Block reference",
        "",
        (
            "Generated from the block registry by `blockrun blocks --markdown` (do not edit; "
            "`tests/test_blockdoc.py` checks that it is current). Units are SI; `-` is "
            "dimensionless, `any` accepts any signal. A block is declared in a diagram as "
            "`name: {type: TYPE, params: {...}}`."
        ),
        "",
        " ".join(f"[`{n}`](#{n})" for n in types),
        "",
    ]
    body = [block_section(n, c) for n, c in types.items()] + subsystems_markdown()
    return "\n".join(head + body).rstrip("\n") + "\n"


SUBSYSTEMS = Path("diagrams") / "subsystems"
"""The shipped subsystem files, relative to the repository root."""


def subsystems_markdown(root: Path | None = None) -> list[str]:
    """The section on the shipped subsystems: each one's ports and own parameters."""
    from .diagram.declared import bounds_text
    from .diagram.interface import interface

    root = root or Path(__file__).resolve().parents[1]
    files = sorted((root / SUBSYSTEMS).glob("*.yaml"))
    if not files:
        return []
    out = [
        "## Subsystems",
        "",
        "Subsystem files shipped in `diagrams/subsystems/`, used as `ctrl: {type: subsystem, file: ..., "
        "params: {...}}`. Their own parameters are set as `params: {name: value}` there, or "
        "`--set ctrl.name=value`, in sweeps, studies and tune ranges (`blockrun blocks FILE` prints "
        "this for any subsystem file).",
        "",
    ]
    for f in files:
        itf = interface(f, label=str(f.relative_to(root)))
        out += [f"### {itf['file']}", "", itf["description"], ""]
        out += ["| port | direction | unit | width | reaches |", "|---|---|---|---|---|"]
        for kind in ("inputs", "outputs"):
            for q in itf[kind]:
                out.append(
                    f"| `{q['name']}` | {kind[:-1]} | {q['unit'] or 'any'} | {q['width']} | "
                    + ", ".join(f"`{r}`" for r in q["reaches"])
                    + " |"
                )
        out.append("")
        if itf["params"]:
            out += [
                "| parameter | unit | bounds | default | sets | description |",
                "|---|---|---|---|---|---|",
            ]
            for d in itf["params"]:
                bounds = bounds_text(d["bounds"]) if d["bounds"] is not None else "-"
                sets = ", ".join(f"`{t}`" for t in d["drives"])
                out.append(
                    f"| `{d['name']}` | {d['unit']} | {bounds} | `{_default_text(d['default'])}` | {sets} | "
                    f"{_cell(d['description'])} |"
                )
            out.append("")
    return out


def run_subcommand(args) -> int:
    """``blockrun blocks --markdown [-o FILE]``: print (or write) the reference."""
    text = reference_markdown()
    out = getattr(args, "output", None)
    if not out:
        sys.stdout.write(text)
        return 0
    try:
        Path(out).write_text(text, encoding="utf-8")
    except OSError as e:
        print(f"error: {out}: cannot write ({e.strerror}); check the path", file=sys.stderr)
        return 2
    print(f"wrote {out}")
    return 0
