"""What a subsystem file offers the diagram that uses it: its ports (with units and widths, from
the blocks they reach) and its own parameters (``params:``). ``blockrun blocks FILE`` prints it and
docs/blocks.md lists the shipped subsystems with it."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from . import params as prm
from .connect import resolve_aliases
from .flatten import Flat, flatten
from .source import parse, read_text

__all__ = ["interface"]


def _inputs_reached(flat: Flat, ep: str) -> list[str]:
    """The block inputs ``ep`` (a ``block.port`` or an exposed input of a nested subsystem) reaches."""
    blk, _, port = ep.rpartition(".")
    if blk in flat.exposed_in:
        return [b for t in flat.exposed_in[blk].get(port, []) for b in _inputs_reached(flat, t)]
    return [ep]


def _port(blocks, ep: str, kind: str) -> dict[str, Any]:
    blk, _, port = ep.rpartition(".")
    b = blocks.get(blk)
    q = b.port(port) if b is not None else None
    if q is None:
        return {"unit": None, "width": 1, "reaches": ep}
    return {"unit": q.unit, "width": q.width, "reaches": f"{blk}.{port}", "type": b.type_name}


def interface(path: str | Path, label: str | None = None) -> dict[str, Any]:
    """``{name, description, file, inputs, outputs, params}`` of the subsystem file at ``path``.

    Raises DiagramError when the file (or a file it includes) does not load; the values are the
    file's defaults.
    """
    path = Path(path)
    lbl = label or str(path)
    spec, text, lines = parse(read_text(path, lbl), lbl)
    flat = Flat(sources={lbl: text}, lines={lbl: lines})
    flatten(spec, path.resolve(), lbl, lines, "", flat, {}, (str(path.resolve()),))
    validated = prm.validate_params(flat, [{}], {}, lbl, lines)
    blocks = prm.build_group(flat, validated, [0], lbl)
    aliases = resolve_aliases(flat)
    inputs = []
    for name, targets in spec.inputs.items():
        reached = [
            r for t in ([targets] if isinstance(targets, str) else targets) for r in _inputs_reached(flat, t)
        ]
        ports = [_port(blocks, r, "input") for r in reached]
        units = sorted({str(p["unit"]) for p in ports if p["unit"] is not None})
        inputs.append(
            {
                "name": name,
                "unit": units[0] if len(units) == 1 else None,
                "width": ports[0]["width"] if ports else 1,
                "reaches": [p["reaches"] for p in ports],
            }
        )
    outputs = []
    for name, src in spec.outputs.items():
        p = _port(blocks, aliases.get(src, src), "output")
        outputs.append({"name": name, "unit": p["unit"], "width": p["width"], "reaches": [p["reaches"]]})
    own = [
        d.describe() | {"drives": flat.expand(d.path)} for d in flat.declared.values() if "." not in d.path
    ]
    return {
        "name": spec.name,
        "description": spec.description,
        "file": lbl,
        "inputs": inputs,
        "outputs": outputs,
        "params": own,
    }
