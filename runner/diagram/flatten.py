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
from .declared import Declared, check_bounds, driven_error, reference_name, unknown_reference
from .models import BlockSpec, DiagramSpec
from .source import YamlLines, parse, read_text

__all__ = ["FlatBlock", "Flat", "flatten", "driven_by"]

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
    # the files' own parameters (`params:`) at their flat paths, and every flat "block.param" (or
    # nested subsystem parameter) that one of them sets through a `$name` reference -> its path
    declared: dict[str, Declared] = field(default_factory=dict)
    driven: dict[str, str] = field(default_factory=dict)

    def expand(self, key: str) -> list[str]:
        """The flat ``block.param`` keys that setting ``key`` sets: itself, or what a declared parameter drives."""
        d = self.declared.get(key)
        if d is None:
            return [key]
        return [k for t in d.targets for k in self.expand(t)]

    def line_in(self, fb: FlatBlock, loc) -> int | None:
        """The line of ``loc`` in the file that declares ``fb``."""
        lines = self.lines.get(fb.file)
        if lines is None:
            text = self.sources.get(fb.file)
            if not text:
                return None
            lines = self.lines[fb.file] = YamlLines(text)
        return lines.line(loc)


def _declare(
    spec: DiagramSpec, label: str, lines: YamlLines, prefix: str, flat: Flat, overrides: dict[str, Override]
) -> tuple[dict[str, Declared], dict[str, Override]]:
    """This file's own parameters (their values from the parent's overrides, else the defaults),
    and the overrides left for its blocks."""
    own: dict[str, Declared] = {}
    for name, ps in spec.params.items():
        if name in overrides:
            value, where = overrides[name]
        else:
            where = {"file": label, "path": f"params.{name}", "line": lines.line(("params", name))}
            if "default" not in ps.model_fields_set:
                raise DiagramError(
                    f"parameter {prefix}{name} has no default and no value",
                    suggestion=f"give it where the file is used: params: {{{name}: ...}}, or a default",
                    **where,
                )
            value = ps.default
            where = {
                **where,
                "path": f"params.{name}.default",
                "line": lines.line(("params", name, "default")),
            }
        if reference_name(value) is not None:
            raise DiagramError(
                f"the default of parameter {prefix}{name} is a reference ({value})",
                suggestion="a default is a value: a number, a list, a string",
                **where,
            )
        d = own[name] = flat.declared[f"{prefix}{name}"] = Declared(
            f"{prefix}{name}", ps, value, where, label
        )
        check_bounds(d, value, where)
    return own, {k: v for k, v in overrides.items() if k not in spec.params}


def _resolve(
    own: dict[str, Declared], v: Any, key: str, flat: Flat, spec: DiagramSpec, label: str, where: dict
) -> tuple[Any, dict | None]:
    """(the value, where it was set) of the parameter value ``v`` at flat ``key``: a ``$name``
    reference is replaced by the value of ``name`` (and ``key`` noted as driven by it)."""
    ref = reference_name(v)
    if ref is None:
        return v, None
    d = own.get(ref)
    if d is None:
        raise unknown_reference(ref, spec.params, label, where)
    d.targets.append(key)
    flat.driven[key] = d.path
    return d.value, d.where


def _split_overrides(
    spec: DiagramSpec,
    label: str,
    overrides: dict[str, Override],
    prefix: str,
    flat: Flat,
    own: dict[str, Declared],
):
    """(own parameters per block, their origins, overrides passed on into each subsystem)."""
    local: dict[str, dict[str, Any]] = {n: dict(b.params) for n, b in spec.blocks.items()}
    origins: dict[str, dict[str, dict]] = {n: {} for n in spec.blocks}
    nested: dict[str, dict[str, Override]] = {}
    for key, (value, where) in overrides.items():
        head, _, rest = key.partition(".")
        if head not in spec.blocks or not rest:
            close = difflib.get_close_matches(head, list(spec.blocks) + list(spec.params), n=1)
            raise DiagramError(
                f"parameter override {key!r} names no block {head!r}"
                + (" and no parameter" if not rest else "")
                + f" in {label}",
                suggestion=f"did you mean '{close[0]}'?"
                if close
                else f"use block.param with a block of {label}"
                + (f", or one of its parameters ({', '.join(spec.params)})" if spec.params else ""),
                **where,
            )
        ref = reference_name(spec.blocks[head].params.get(rest))
        if ref is not None:  # the file sets it through one of its parameters: the parent may not
            if ref not in own:
                raise unknown_reference(ref, spec.params, label, where)
            root = flat.declared[_root(flat, own[ref].path)]
            uses = [f"{prefix}{t}" for t, _ in _references(spec, ref)]
            raise driven_error(f"{prefix}{key}", root, uses, where, "override")
        if spec.blocks[head].type == "subsystem":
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
    own: dict[str, Declared],
    spec: DiagramSpec,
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
    sub_over = {}
    for k, v in b.params.items():
        at = {"file": label, "path": f"{ypath}.params.{k}", "line": lines.line(("blocks", name, "params", k))}
        value, set_at = _resolve(own, v, f"{fpath}.{k}", flat, spec, label, at)
        sub_over[k] = (value, set_at or at)
    sub_over.update(nested)
    flatten(sub_spec, sub_file, sub_label, sub_lines, f"{fpath}.", flat, sub_over, stack + (str(sub_file),))
    flat.exposed_in[fpath] = {
        p: [f"{fpath}.{t}" for t in ([ts] if isinstance(ts, str) else ts)]
        for p, ts in sub_spec.inputs.items()
    }
    flat.exposed_out[fpath] = {p: f"{fpath}.{s}" for p, s in sub_spec.outputs.items()}


def _root(flat: Flat, key: str) -> str:
    """The outermost declared parameter that sets ``key`` (``key`` itself when none does)."""
    while key in flat.driven:
        key = flat.driven[key]
    return key


def driven_by(flat: Flat, key: str, where: dict, how: str) -> DiagramError:
    """The error of setting ``key``, which a declared parameter sets: it names the outermost one."""
    root = _root(flat, key)
    return driven_error(key, flat.declared[root], flat.expand(root), where, how)


def _references(spec: DiagramSpec, ref: str) -> list[tuple[str, Any]]:
    """(``block.param``, value) of every use of ``$ref`` in ``spec``'s blocks."""
    return [
        (f"{n}.{k}", v)
        for n, b in spec.blocks.items()
        for k, v in b.params.items()
        if reference_name(v) == ref
    ]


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
    own, overrides = _declare(spec, label, lines, prefix, flat, overrides)
    local, origins, nested = _split_overrides(spec, label, overrides, prefix, flat, own)
    for name, b in spec.blocks.items():
        fpath = f"{prefix}{name}"
        if b.type == "subsystem":
            _include(b, name, fpath, file, label, lines, flat, nested.get(name, {}), stack, own, spec)
            continue
        for pname, v in list(local[name].items()):
            if pname in origins[name]:
                continue  # the parent set it (never a driven one: _split_overrides refused that)
            at = {
                "file": label,
                "path": f"blocks.{name}.params.{pname}",
                "line": lines.line(("blocks", name, "params", pname)),
            }
            local[name][pname], set_at = _resolve(own, v, f"{fpath}.{pname}", flat, spec, label, at)
            if set_at is not None:
                origins[name][pname] = set_at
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
