"""The diagram as a graph of ports: algebraic-loop detection and the evaluation order.

Ports are the nodes: an edge runs from an output to each input it drives, and inside a block
from an input to each output that reads it directly (its declared feedthrough). A cycle in this
graph is an algebraic loop; feedback through an output that reads only the state is not.

The runner evaluates *units*: a block's outputs grouped by their feedthrough set. A plant whose
accelerations read ``u`` but whose positions do not is two units, so a controller can sit between
its positions and its input. The order is computed once (topological generations), never per step.

The graphs are plain successor dicts walked by :func:`generations` (Kahn's algorithm): networkx
(0.1 s to import) is imported only to describe an algebraic loop that was found, so that the
message names the same cycle it always did.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Hashable, Iterable

from .errors import DiagramError


def _port_edges(system) -> tuple[list[tuple], list[tuple[tuple, tuple]]]:
    """Nodes and edges of the port graph, in the order :func:`port_graph` adds them."""
    nodes, edges = [], []
    for name, b in system.blocks.items():
        nodes.extend((name, q.name, "in") for q in b.inputs)
        for o in b.outputs:
            nodes.append((name, o.name, "out"))
            edges.extend(((name, i, "in"), (name, o.name, "out")) for i in sorted(b.feedthrough_of(o.name)))
    edges.extend(
        ((c.src_block, c.src_port, "out"), (c.dst_block, c.dst_port, "in")) for c in system.connections
    )
    return nodes, edges


def port_graph(system):
    """The port graph as a ``networkx.DiGraph`` (imports networkx)."""
    import networkx as nx  # noqa: PLC0415 - only for a loop's description (see the module's docstring)

    g = nx.DiGraph()
    nodes, edges = _port_edges(system)
    g.add_nodes_from(nodes)
    g.add_edges_from(edges)
    return g


def generations(nodes: Iterable[Hashable], edges: Iterable[tuple[Hashable, Hashable]]) -> list[list] | None:
    """Topological generations (as ``networkx.topological_generations``), or None on a cycle.

    Generation 0 holds the nodes without a predecessor, generation k those whose longest path
    from one has k edges; within a generation the nodes keep the order of ``nodes``.
    """
    succ: dict = {n: [] for n in nodes}
    indeg: dict = dict.fromkeys(succ, 0)
    for a, b in edges:
        succ.setdefault(a, []).append(b)
        succ.setdefault(b, [])
        indeg[b] = indeg.get(b, 0) + 1
        indeg.setdefault(a, 0)
    order = {n: k for k, n in enumerate(succ)}
    gen = [n for n in succ if indeg[n] == 0]
    out, seen = [], 0
    while gen:
        out.append(gen)
        seen += len(gen)
        nxt = []
        for n in gen:
            for m in succ[n]:
                indeg[m] -= 1
                if indeg[m] == 0:
                    nxt.append(m)
        gen = sorted(nxt, key=order.__getitem__)
    return out if seen == len(succ) else None


def describe_cycle(cycle) -> str:
    """Drake-style walk: 'a.y is connected to b.u, which is direct-feedthrough to b.y, which ...'."""
    nodes = [e[0] for e in cycle]
    start = next((i for i, n in enumerate(nodes) if n[2] == "out"), 0)
    nodes = nodes[start:] + nodes[:start] + [nodes[start]]
    text = f"{nodes[0][0]}.{nodes[0][1]}"
    for i, (a, b) in enumerate(zip(nodes, nodes[1:])):
        verb = "is connected to" if a[2] == "out" else "is direct-feedthrough to"
        text += (" " if i == 0 else ", which ") + f"{verb} {b[0]}.{b[1]}"
    return text


def check_loops(system) -> None:
    if generations(*_port_edges(system)) is not None:
        return
    import networkx as nx  # noqa: PLC0415 - the same cycle in the message as before

    cycle = nx.find_cycle(port_graph(system))
    ports = sorted({f"{n[0]}.{n[1]}" for e in cycle for n in e[:2]})
    raise DiagramError(
        f"algebraic loop: {describe_cycle(cycle)} (ports on the cycle: {', '.join(ports)})",
        file=system.file,
        path="connections",
        suggestion="break it with a block that has state (an integrator, a low_pass, a delay) "
        "or a discrete block",
    )


@dataclass(frozen=True)
class Unit:
    """Outputs of one block that share a feedthrough set: evaluated by one call of ``output``."""

    block: str
    outputs: tuple[str, ...]
    feedthrough: frozenset[str]


def schedule(system) -> list[Unit]:
    """All units in an order where every unit comes after the units its direct inputs need.

    A block's outputs are grouped by feedthrough set, then the groups are merged back as far as
    the graph allows (all in one call when no loop passes through the block; else the state-only
    outputs in one call and the rest in another), so a block is called as few times as possible.
    """
    driver = system.driver_of()
    names = list(system.blocks)
    groups: dict[str, list[tuple[frozenset, list[str]]]] = {}
    for name in names:
        b = system.blocks[name]
        by_ft: dict[frozenset, list[str]] = {}
        for o in b.output_names():
            by_ft.setdefault(b.feedthrough_of(o), []).append(o)
        groups[name] = sorted(by_ft.items(), key=lambda kv: (len(kv[0]), sorted(kv[0])))

    def build(parts: dict[str, list[tuple[frozenset, list[str]]]]):
        """The units and their generations (None when they form a loop)."""
        units = [Unit(n, tuple(outs), ft) for n in names for ft, outs in parts[n]]
        producer = {(u.block, o): u for u in units for o in u.outputs}
        edges = [(producer[driver[(u.block, i)]], u) for u in units for i in u.feedthrough]
        return units, generations(units, edges)

    def merged(gs, keep_stateless_apart: bool):
        if keep_stateless_apart and gs and not gs[0][0]:
            head, rest = [gs[0]], gs[1:]
        else:
            head, rest = [], gs
        if len(rest) <= 1:
            return head + rest
        ft = frozenset().union(*(f for f, _ in rest))
        outs = [o for _, os_ in rest for o in os_]
        return head + [(ft, outs)]

    parts = {n: list(gs) for n, gs in groups.items()}
    for name in names:
        if len(groups[name]) < 2:
            continue
        for keep_apart in (False, True):
            trial = dict(parts)
            trial[name] = merged(groups[name], keep_apart)
            if build(trial)[1] is not None:
                parts = trial
                break
    units, gens = build(parts)
    if gens is None:  # check_loops ran at load: only a broken System gets here
        raise RuntimeError("the evaluation units form a loop")
    return [u for gen in gens for u in gen]
