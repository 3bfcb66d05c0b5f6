"""Subsystems flattened: every block of every included file under its dotted path (``ctrl.eso``).

A subsystem is a diagram file of its own whose ``inputs:`` and ``outputs:`` are the ports it
exposes. Flattening copies its blocks into the parent under ``<name>.``, applies the parent's
parameter overrides (``params: {eso.b0: 0.03}``, also nested: ``inner.g.k``) and records the exposed
ports, which :mod:`runner.diagram.connect` resolves once everything is flat.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import DiagramError
from .models import BlockSpec, DiagramSpec
from .source import YamlLines, parse, read_text

__all__ = ["FlatBlock", "Flat", "flatten"]

Override = tuple[Any, dict]  # (value, where the parent set it: {file, path, line})


@dataclass
class FlatBlock:
    """A block at its flat path, with its raw parameters and where it was declared."""

    path: str
    type: str
    params: dict[str, Any]
    file: str
    yaml_path: str
    line: int | None
    # where a parameter value was set when not in this block's own file: {param: location}
    origins: dict[str, dict] = field(default_factory=dict)


@dataclass
class Flat:
    """Everything flattening collects: blocks, raw connections, exposed ports, the files read."""

    blocks: dict[str, FlatBlock] = field(default_factory=dict)
    # (from, to, file, YAML path, line); "" for the side of an exposed port
    connections: list[tuple[str, str, str, str, int | None]] = field(default_factory=list)
    exposed_in: dict[str, dict[str, list[str]]] = field(default_factory=dict)  # sub -> port -> inputs
    exposed_out: dict[str, dict[str, str]] = field(default_factory=dict)  # sub -> port -> output
    sources: dict[str, str] = field(default_factory=dict)
    lines: dict[str, YamlLines] = field(default_factory=dict)  # per file, from the parse that read it
    files: dict[str, Path] = field(default_factory=dict)  # subsystem label -> its resolved path

    def line_in(self, fb: FlatBlock, loc) -> int | None:
        """The line of ``loc`` in the file that declares ``fb``."""
        lines = self.lines.get(fb.file)
        if lines is None:
            text = self.sources.get(fb.file)
            if not text:
                return None
            lines = self.lines[fb.file] = YamlLines(text)
        return lines.line(loc)


def _split_overrides(spec: DiagramSpec, label: str, overrides: dict[str, Override]):
    """(own parameters per block, their origins, overrides passed on into each subsystem)."""
    local: dict[str, dict[str, Any]] = {n: dict(b.params) for n, b in spec.blocks.items()}
    origins: dict[str, dict[str, dict]] = {n: {} for n in spec.blocks}
    nested: dict[str, dict[str, Override]] = {}
    for key, (value, where) in overrides.items():
        head, _, rest = key.partition(".")
        if head not in spec.blocks or not rest:
            close = difflib.get_close_matches(head, list(spec.blocks), n=1)
            raise DiagramError(
                f"parameter override {key!r} names no block {head!r} in {label}",
                suggestion=f"did you mean '{close[0]}'?"
                if close
                else f"use block.param with a block of {label}",
                **where,
            )
        if spec.blocks[head].type == "subsystem":
            if "." not in rest:
                raise DiagramError(
                    f"override {key!r} must name a block inside subsystem {head!r}",
                    suggestion="use sub.block.param",
                    **where,
                )
            nested.setdefault(head, {})[rest] = (value, where)
        else:
            if "." in rest:
                raise DiagramError(
                    f"override {key!r}: {head!r} is a block, not a subsystem",
                    suggestion="use block.param",
                    **where,
                )
            local[head][rest] = value
            origins[head][rest] = where
    return local, origins, nested


def _include(
    b: BlockSpec,
    name: str,
    fpath: str,
    file: Path,
    label: str,
    lines: YamlLines,
    flat: Flat,
    nested: dict[str, Override],
    stack: tuple[str, ...],
) -> None:
    """Flatten the subsystem ``name`` (declared by ``b`` in ``label``) under ``fpath.``."""
    ypath = f"blocks.{name}"
    if not b.file:
        raise DiagramError(
            "a subsystem needs `file:`",
            file=label,
            path=ypath,
            line=lines.line(("blocks", name)),
            suggestion="give the path of its YAML file, relative to this one",
        )
    at_file = {"file": label, "path": f"{ypath}.file", "line": lines.line(("blocks", name, "file"))}
    sub_file = (file.parent / b.file).resolve()
    if str(sub_file) in stack:
        raise DiagramError(
            f"subsystem {b.file!r} includes itself", suggestion="break the recursion", **at_file
        )
    sub_label = str(Path(label).parent / b.file) if label else b.file
    sub_spec, text, sub_lines = parse(read_text(sub_file, sub_label, at=at_file), sub_label)
    flat.sources[sub_label] = text
    flat.files[sub_label] = sub_file
    flat.lines[sub_label] = sub_lines
    sub_over = {
        k: (
            v,
            {"file": label, "path": f"{ypath}.params.{k}", "line": lines.line(("blocks", name, "params", k))},
        )
        for k, v in b.params.items()
    }
    sub_over.update(nested)
    flatten(sub_spec, sub_file, sub_label, sub_lines, f"{fpath}.", flat, sub_over, stack + (str(sub_file),))
    flat.exposed_in[fpath] = {
        p: [f"{fpath}.{t}" for t in ([ts] if isinstance(ts, str) else ts)]
        for p, ts in sub_spec.inputs.items()
    }
    flat.exposed_out[fpath] = {p: f"{fpath}.{s}" for p, s in sub_spec.outputs.items()}


def flatten(
    spec: DiagramSpec,
    file: Path,
    label: str,
    lines: YamlLines,
    prefix: str,
    flat: Flat,
    overrides: dict[str, Override],
    stack: tuple[str, ...],
) -> None:
    """Add ``spec``'s blocks (as ``prefix + name``) and connections to ``flat``.

    ``overrides`` maps ``"block.param"`` or ``"sub.block.param"`` (relative to this file) to
    ``(value, location)``, the location being where the parent set it, for messages.
    """
    local, origins, nested = _split_overrides(spec, label, overrides)
    for name, b in spec.blocks.items():
        fpath = f"{prefix}{name}"
        if b.type == "subsystem":
            _include(b, name, fpath, file, label, lines, flat, nested.get(name, {}), stack)
            continue
        if b.file is not None:
            raise DiagramError(
                "`file:` is only for subsystems",
                file=label,
                path=f"blocks.{name}.file",
                line=lines.line(("blocks", name, "file")),
                suggestion="remove it or set `type: subsystem`",
            )
        flat.blocks[fpath] = FlatBlock(
            fpath, b.type, local[name], label, f"blocks.{name}", lines.line(("blocks", name)), origins[name]
        )
    for i, c in enumerate(spec.connections):
        flat.connections.append(
            (
                f"{prefix}{c.src}",
                f"{prefix}{c.dst}",
                label,
                f"connections[{i}]",
                lines.line(("connections", i)),
            )
        )
    # exposed ports are checked once everything is flat (they may point into nested subsystems)
    for pname, targets in spec.inputs.items():
        for t in [targets] if isinstance(targets, str) else targets:
            flat.connections.append(
                ("", f"{prefix}{t}", label, f"inputs.{pname}", lines.line(("inputs", pname)))
            )
    for pname, s in spec.outputs.items():
        flat.connections.append(
            (f"{prefix}{s}", "", label, f"outputs.{pname}", lines.line(("outputs", pname)))
        )
