"""Connections: endpoints resolved through exposed subsystem ports to block ports, then checked.

Every input is driven exactly once, from an output of the same width and unit. A subsystem's
``outputs:`` become aliases (``ctrl.alpha`` -> ``ctrl.alpha_sw.y``), resolved here once, nested
chains included; its ``inputs:`` fan out to the blocks they name.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass

from ..block import Block
from ..errors import DiagramError
from .flatten import Flat
from .system import Connection

__all__ = ["resolve_aliases", "public_names", "connect"]


def resolve_aliases(flat: Flat) -> dict[str, str]:
    """Every exposed output ``sub.port`` -> the internal ``block.port`` it names (chains followed)."""
    aliases = {
        f"{sub}.{p}": internal for sub, outs in flat.exposed_out.items() for p, internal in outs.items()
    }
    for name in aliases:
        seen = {name}
        while aliases[name] in aliases and aliases[name] not in seen:
            seen.add(aliases[name])
            aliases[name] = aliases[aliases[name]]
    return aliases


def public_names(aliases: dict[str, str]) -> dict[str, str]:
    """internal block.port -> its public name: the outermost exposed name (fewest dots, first declared)."""
    best: dict[str, str] = {}
    for alias, internal in aliases.items():
        if internal not in best or alias.count(".") < best[internal].count("."):
            best[internal] = alias
    return best


@dataclass
class _Endpoints:
    """Resolves connection endpoints of one flat diagram to (block, port) pairs."""

    flat: Flat
    blocks: dict[str, Block]
    aliases: dict[str, str]

    def output(self, ep: str, where: dict) -> tuple[str, str]:
        return self.port(self.aliases.get(ep, ep), "output", where)

    def inputs(self, ep: str, where: dict) -> list[tuple[str, str]]:
        """The block inputs an endpoint reaches (an exposed subsystem input may fan out)."""
        blk, _, port = ep.rpartition(".")
        exposed = self.flat.exposed_in.get(blk)
        if exposed is None:
            return [self.port(ep, "input", where)]
        if port not in exposed:
            close = difflib.get_close_matches(port, list(exposed), n=1)
            raise DiagramError(
                f"subsystem {blk} has no input {port!r}",
                **where,
                suggestion=f"did you mean '{close[0]}'?"
                if close
                else f"its inputs: {', '.join(exposed) or 'none'}",
            )
        return [p for t in exposed[port] for p in self.inputs(t, where)]

    def port(self, ep: str, kind: str, where: dict) -> tuple[str, str]:
        blk, _, port = ep.rpartition(".")
        if not blk:
            raise DiagramError(
                f"{ep!r} is not of the form block.port", **where, suggestion="write e.g. car.zs"
            )
        if blk not in self.blocks:
            self._unknown_block(blk, port, kind, where)
        b = self.blocks[blk]
        names = b.output_names() if kind == "output" else b.input_names()
        if port in names:
            return blk, port
        if port in (b.input_names() if kind == "output" else b.output_names()):
            raise DiagramError(
                f"{blk}.{port} is an {'input' if kind == 'output' else 'output'}, not an {kind}",
                **where,
                suggestion="connections go from an output to an input",
            )
        close = difflib.get_close_matches(port, list(names), n=1)
        raise DiagramError(
            f"block {blk} ({b.type_name}) has no {kind} port {port!r}",
            **where,
            suggestion=f"did you mean '{close[0]}'?"
            if close
            else f"its {kind}s: {', '.join(names) or 'none'}",
        )

    def _unknown_block(self, blk: str, port: str, kind: str, where: dict) -> None:
        flat = self.flat
        if blk in flat.exposed_out or blk in flat.exposed_in:
            ports = list((flat.exposed_out if kind == "output" else flat.exposed_in).get(blk, {}))
            raise DiagramError(
                f"subsystem {blk} has no {kind} {port!r}",
                **where,
                suggestion=f"its {kind}s: {', '.join(ports) or 'none'}",
            )
        close = difflib.get_close_matches(blk, list(self.blocks) + list(flat.exposed_out), n=1)
        raise DiagramError(
            f"unknown block {blk!r}",
            **where,
            suggestion=f"did you mean '{close[0]}'?" if close else "declare it under blocks:",
        )


def _check_pair(blocks: dict[str, Block], sb: str, sp: str, db: str, dp: str, where: dict) -> None:
    """Width and unit of an output agree with the input it drives."""
    so, di = blocks[sb].port(sp), blocks[db].port(dp)
    if so.width != di.width:
        raise DiagramError(
            f"width mismatch: {sb}.{sp} has width {so.width}, {db}.{dp} expects {di.width}",
            **where,
            suggestion="use mux/demux to change widths",
        )
    if so.unit is not None and di.unit is not None and so.unit != di.unit:
        raise DiagramError(
            f"unit mismatch: {sb}.{sp} is in {so.unit}, {db}.{dp} expects {di.unit}",
            **where,
            suggestion="insert a gain block to convert, or connect the right port",
        )


def connect(flat: Flat, blocks: dict[str, Block], aliases: dict[str, str]) -> list[Connection]:
    """The checked connections of ``blocks``; every input driven exactly once."""
    ends = _Endpoints(flat, blocks, aliases)
    conns: list[Connection] = []
    driven: dict[tuple[str, str], str] = {}
    for src, dst, file, ypath, line in flat.connections:
        at = {"file": file, "line": line}
        if not src:  # an exposed input: only check that the target exists
            ends.inputs(dst, {**at, "path": ypath})
            continue
        if not dst:  # an exposed output
            ends.output(src, {**at, "path": ypath})
            continue
        sb, sp = ends.output(src, {**at, "path": f"{ypath}.from"})
        for db, dp in ends.inputs(dst, {**at, "path": f"{ypath}.to"}):
            if (db, dp) in driven:
                raise DiagramError(
                    f"input {db}.{dp} is driven twice (also by {driven[(db, dp)]})",
                    **at,
                    path=f"{ypath}.to",
                    suggestion="drive each input from exactly one output (use a sum block to add signals)",
                )
            _check_pair(blocks, sb, sp, db, dp, {**at, "path": ypath})
            driven[(db, dp)] = f"{sb}.{sp}"
            conns.append(Connection(sb, sp, db, dp, f"{file}: {ypath}", {**at, "path": ypath}))
    for fpath, b in blocks.items():
        for q in b.inputs:
            if (fpath, q.name) not in driven:
                fb = flat.blocks[fpath]
                raise DiagramError(
                    f"input {fpath}.{q.name} is not connected",
                    file=fb.file,
                    path="connections",
                    line=fb.line,
                    suggestion=f"add {{from: <block>.<port>, to: "
                    f"{fpath.rsplit('.', 1)[-1]}.{q.name}}} (a constant block gives a fixed value)",
                )
    return conns
