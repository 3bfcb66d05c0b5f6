"""The diagram as a networkx graph: algebraic-loop detection and the evaluation order.

Ports are the nodes: an edge runs from an output to each input it drives, and inside a block
from an input to each output that reads it directly (its declared feedthrough). A cycle in this
graph is an algebraic loop; feedback through an output that reads only the state is not.

The runner evaluates *units*: a block's outputs grouped by their feedthrough set. A plant whose
accelerations read ``u`` but whose positions do not is two units, so a controller can sit between
its positions and its input. The order is computed once (topological generations), never per step.
"""

from __future__ import annotations

from dataclasses import dataclass

import networkx as nx

from .errors import DiagramError


def port_graph(system) -> nx.DiGraph:
    g = nx.DiGraph()
    for name, b in system.blocks.items():
        for q in b.inputs:
            g.add_node((name, q.name, "in"))
        for o in b.outputs:
            g.add_node((name, o.name, "out"))
            for i in sorted(b.feedthrough_of(o.name)):
                g.add_edge((name, i, "in"), (name, o.name, "out"))
    for c in system.connections:
        g.add_edge((c.src_block, c.src_port, "out"), (c.dst_block, c.dst_port, "in"))
    return g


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
    g = port_graph(system)
    try:
        cycle = nx.find_cycle(g)
    except nx.NetworkXNoCycle:
        return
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
        units = [Unit(n, tuple(outs), ft) for n in names for ft, outs in parts[n]]
        producer = {(u.block, o): u for u in units for o in u.outputs}
        g = nx.DiGraph()
        g.add_nodes_from(units)
        for u in units:
            for i in u.feedthrough:
                g.add_edge(producer[driver[(u.block, i)]], u)
        return units, g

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
            _, g = build(trial)
            if nx.is_directed_acyclic_graph(g):
                parts = trial
                break
    units, g = build(parts)
    index = {u: k for k, u in enumerate(units)}
    order: list[Unit] = []
    for gen in nx.topological_generations(g):
        order.extend(sorted(gen, key=index.__getitem__))
    return order
