"""The loaded diagram: a flat, validated, immutable :class:`System` that the engine compiles."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from ..block import Block
from .models import DiagramSpec, SimConfig, ViewSpec

__all__ = ["Connection", "StructuralGroup", "System"]


@dataclass
class Connection:
    src_block: str
    src_port: str
    dst_block: str
    dst_port: str
    where: str  # YAML path, for messages
    at: dict = field(default_factory=dict)  # {file, path, line} of the connection, for messages

    @property
    def src(self) -> str:
        return f"{self.src_block}.{self.src_port}"

    @property
    def dst(self) -> str:
        return f"{self.dst_block}.{self.dst_port}"


@dataclass
class StructuralGroup:
    """Variants that share every structural parameter value: one set of blocks, one compiled batch."""

    variants: tuple[int, ...]  # indices into System.variants, ascending
    blocks: dict[str, Block]
    connections: list[Connection]


@dataclass
class System:
    """A flattened, validated diagram: what the runner compiles. Immutable during a run."""

    name: str
    file: str
    sim: SimConfig
    blocks: dict[str, Block]  # flat dotted path -> instance (the first structural group's)
    connections: list[Connection]
    variants: list[dict[str, Any]]  # per variant: {"block.param": value} (overrides applied)
    block_params: dict[str, list[Any]]  # flat path -> per-variant validated Params
    variant_seeds: list[int]
    # a subsystem's outputs are its public names: every exposed name -> its internal block.port
    # (chains resolved once, at load), and each internal port that has one -> its public name
    aliases: dict[str, str] = field(default_factory=dict)
    public_names: dict[str, str] = field(default_factory=dict)
    groups: list[StructuralGroup] = field(default_factory=list)  # empty: one group, all variants
    log: list[str] | None = None
    views: list[ViewSpec] | None = None
    metrics: dict[str, Any] | None = None
    recording: dict[str, Any] | None = None
    sets: dict[str, Any] = field(default_factory=dict)  # the --set overrides given to load
    source: str = ""  # the diagram's YAML text
    sources: dict[str, str] = field(default_factory=dict)  # every file read (subsystems too)
    spec: DiagramSpec | None = None

    @property
    def batch(self) -> int:
        return len(self.variants)

    @property
    def n_groups(self) -> int:
        """How many structural groups (compiled batches) a run of this system makes."""
        return max(1, len(self.groups))

    def group(self, k: int) -> "System":
        """The system restricted to structural group ``k``: its blocks, variants and parameters."""
        if not self.groups:
            return self
        g = self.groups[k]
        pick = list(g.variants)
        whole = StructuralGroup(tuple(range(len(pick))), g.blocks, g.connections)
        return dataclasses.replace(
            self,
            blocks=g.blocks,
            connections=g.connections,
            groups=[whole],
            variants=[self.variants[v] for v in pick],
            variant_seeds=[self.variant_seeds[v] for v in pick],
            block_params={n: [ps[v] for v in pick] for n, ps in self.block_params.items()},
        )

    def scenario(self, i: int) -> "System":
        """Variant ``i`` of a system of one structural group, as a system of its own (batch 1).

        Its blocks, numbers and seed are variant ``i``'s, so it runs as ``i``'s single run would.
        """
        if self.n_groups > 1:
            raise ValueError("scenario(i) takes a system of one structural group (see group(k))")
        return dataclasses.replace(
            self,
            groups=[],
            variants=[self.variants[i]],
            variant_seeds=[self.variant_seeds[i]],
            block_params={n: [ps[i]] for n, ps in self.block_params.items()},
        )

    def resolve(self, name: str) -> str:
        """The internal ``block.port`` of a signal given by its public or internal name."""
        return self.aliases.get(name, name)

    def public(self, internal: str) -> str:
        """The name a signal is shown and saved under: a subsystem output's public name, else ``block.port``."""
        return self.public_names.get(internal, internal)

    def names_of(self, internal: str) -> list[str]:
        """Every name of an output port: its public name first, then the internal one and other aliases."""
        public = self.public(internal)
        names = [public] + ([internal] if internal != public else [])
        return names + [a for a, t in self.aliases.items() if t == internal and a != public]

    def signal_names(self) -> list[str]:
        """Every name a ``log:``, ``views:`` or ``recording:`` pattern may match."""
        internal = [f"{b}.{q.name}" for b, blk in self.blocks.items() for q in blk.outputs]
        return internal + [a for a in self.aliases if a not in internal]

    def driver_of(self) -> dict[tuple[str, str], tuple[str, str]]:
        """(block, input port) -> the (block, output port) that drives it."""
        return {(c.dst_block, c.dst_port): (c.src_block, c.src_port) for c in self.connections}
