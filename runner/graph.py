"""The diagram as a networkx graph of ports: algebraic-loop detection and the evaluation order.

Ports are the nodes of :func:`port_graph` (a ``networkx.DiGraph``): an edge runs from an output
to each input it drives, and inside a block from an input to each output that reads it directly
(its declared feedthrough). A cycle in this graph is an algebraic loop
(``networkx.find_cycle`` names it); feedback through an output that reads only the state is not.

The runner evaluates *units*: a block's outputs grouped by their feedthrough set. A plant whose
accelerations read ``u`` but whose positions do not is two units, so a controller can sit between
its positions and its input. :func:`unit_graph` is the graph of the units (an edge from the unit
that computes a signal to each unit that reads it directly), and the order is its
``networkx.topological_generations``, each generation in the blocks' order: computed once per
structure, never per step.

networkx costs 0.1 s to import, which a cached run's start-up should not pay. The order of a
structure is therefore kept in a small cache beside the compiled loops (``order/`` in the cache
folder, one JSON file per structure, keyed by a hash of the blocks, their outputs' feedthrough
sets and the connections): a structure met before is loaded, checked to be a valid order of its
units (every unit after the units it reads, each unit once: linear in the diagram), and used
without importing networkx; a structure met for the first time, or a cache entry that does not
check, is ordered by networkx and stored. A cached order also says that the structure has no
algebraic loop: it could not have been ordered otherwise. The same cache keeps the layers of the
diagram's picture (:func:`generations` of its boxes, ``gen-*.json``), which every rerun
recording draws: a recorded run of a diagram met before imports no networkx either.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Hashable, Iterable

from .errors import DiagramError
from .posix import make_private_dirs, private_or_missing

__all__ = [
    "Unit",
    "check_loops",
    "describe_cycle",
    "generations",
    "order_cache_dir",
    "port_graph",
    "schedule",
    "unit_graph",
]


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
    """The port graph as a ``networkx.DiGraph``: nodes ``(block, port, "in"|"out")``.

    Each node carries ``block``, ``port`` and ``kind``; an edge inside a block has
    ``kind="feedthrough"``, a wire ``kind="connection"``.
    """
    import networkx as nx  # noqa: PLC0415 - 0.1 s: not on a cached run's start-up (module docstring)

    g = nx.DiGraph(name=getattr(system, "name", ""))
    nodes, edges = _port_edges(system)
    g.add_nodes_from((n, {"block": n[0], "port": n[1], "kind": n[2]}) for n in nodes)
    g.add_edges_from(
        (a, b, {"kind": "feedthrough" if a[0] == b[0] and a[2] == "in" else "connection"}) for a, b in edges
    )
    return g


def generations(nodes: Iterable[Hashable], edges: Iterable[tuple[Hashable, Hashable]]) -> list[list] | None:
    """``networkx.topological_generations`` of the graph, or None when it has a cycle.

    Generation 0 holds the nodes without a predecessor, generation k those whose longest path
    from one has k edges; within a generation the nodes keep the order of ``nodes``.

    A graph of string nodes (the boxes of a picture: :func:`runner.draw.picture`, which every
    recording draws) met before takes its generations from the order cache (``gen-*.json``
    beside the orders, keyed by the nodes and edges), checked to be this graph's generations
    (:func:`_are_generations`, linear), without importing networkx.
    """
    nodes, edges = list(nodes), list(edges)
    named = all(type(n) is str for n in nodes) and all(type(a) is str and type(b) is str for a, b in edges)
    if named:
        got = _load_generations(nodes, edges)
        if got is not None:
            return got
    import networkx as nx  # noqa: PLC0415

    g = nx.DiGraph()
    g.add_nodes_from(nodes)
    g.add_edges_from(edges)
    order = {n: k for k, n in enumerate(g)}
    try:
        gens = list(nx.topological_generations(g))
    except nx.NetworkXUnfeasible:
        return None
    out = [sorted(gen, key=order.__getitem__) for gen in gens]
    if named:
        _store_generations(nodes, edges, out)
    return out


def _are_generations(nodes: list, edges: list, gens: list[list]) -> bool:
    """Whether ``gens`` are the graph's topological generations, each in the order of ``nodes``.

    Every node (and every end of an edge) in exactly one generation; every edge from an earlier
    generation to a later one; every node past generation 0 with a predecessor in the
    generation just before (so its generation is the length of its longest path from a node
    without predecessors, which is what defines it: nothing else passes).
    """
    at: dict = {}
    for k, gen in enumerate(gens):
        if not gen:
            return False
        for n in gen:
            if n in at:
                return False
            at[n] = k
    if set(at) != set(nodes) | {n for e in edges for n in e}:
        return False
    position = {n: i for i, n in enumerate(dict.fromkeys(list(nodes) + [n for e in edges for n in e]))}
    if any([position[n] for n in gen] != sorted(position[n] for n in gen) for gen in gens):
        return False
    fed: set = set()
    for a, b in edges:
        if at[a] >= at[b]:
            return False
        if at[a] == at[b] - 1:
            fed.add(b)
    return all(n in fed for n, k in at.items() if k > 0)


def _generations_path(nodes: list, edges: list) -> tuple[Path, list] | None:
    folder = order_cache_dir()
    if not _private(folder):
        return None
    graph = [ORDER_FORMAT, nodes, [list(e) for e in edges]]
    return folder / f"gen-{_key(graph)}.json", graph


def _load_generations(nodes: list, edges: list) -> list[list] | None:
    try:
        where = _generations_path(nodes, edges)
        if where is None:
            return None
        path, graph = where
        data = json.loads(path.read_text(encoding="utf-8"))
        if data.get("graph") != graph:
            return None
        gens = [[str(n) for n in gen] for gen in data["generations"]]
    except (OSError, ValueError, TypeError, KeyError, AttributeError):
        return None
    return gens if _are_generations(nodes, edges, gens) else None


def _store_generations(nodes: list, edges: list, gens: list[list]) -> None:
    """Best effort, as :func:`_store_order`."""
    try:
        where = _generations_path(nodes, edges)
    except OSError:
        return
    if where is None:
        return
    path, graph = where
    _write_private(path, {"graph": graph, "generations": gens})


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
    """Refuse an algebraic loop (a cycle of the port graph), naming the cycle."""
    if _load_order(system) is not None:  # ordered before: no loop
        return
    import networkx as nx  # noqa: PLC0415

    g = port_graph(system)
    if nx.is_directed_acyclic_graph(g):
        return
    cycle = nx.find_cycle(g)
    ports = sorted({f"{n[0]}.{n[1]}" for e in cycle for n in e[:2]})
    # located at the first connection on the cycle (file and line of its entry)
    wires = {(c.src_block, c.src_port, c.dst_block, c.dst_port): c for c in system.connections}
    on_cycle = [wires.get((a[0], a[1], b[0], b[1])) for a, b, *_ in cycle if a[2] == "out"]
    at = next((c.at for c in on_cycle if c is not None and c.at), None) or {
        "file": system.file,
        "path": "connections",
    }
    raise DiagramError(
        f"algebraic loop: {describe_cycle(cycle)} (ports on the cycle: {', '.join(ports)})",
        **at,
        suggestion="break it with a block that has state (an integrator, a low_pass, a delay) "
        "or a discrete block",
    )


@dataclass(frozen=True)
class Unit:
    """Outputs of one block that share a feedthrough set: evaluated by one call of ``output``."""

    block: str
    outputs: tuple[str, ...]
    feedthrough: frozenset[str]


def _unit_edges(system, units: list[Unit]) -> list[tuple[Unit, Unit]]:
    driver = system.driver_of()
    producer = {(u.block, o): u for u in units for o in u.outputs}
    return [(producer[driver[(u.block, i)]], u) for u in units for i in u.feedthrough]


def unit_graph(system, units: list[Unit] | None = None):
    """The evaluation units as a ``networkx.DiGraph`` (default: the units of :func:`schedule`).

    An edge runs from the unit that computes a signal to every unit that reads it directly; the
    runner's order is this graph's topological generations.
    """
    import networkx as nx  # noqa: PLC0415

    units = schedule(system) if units is None else units
    g = nx.DiGraph()
    g.add_nodes_from(units)
    g.add_edges_from(_unit_edges(system, units))
    return g


def _ordered(system, units: list[Unit]) -> list[Unit] | None:
    gens = generations(units, _unit_edges(system, units))
    return None if gens is None else [u for gen in gens for u in gen]


def _groups(system) -> dict[str, list[tuple[frozenset, list[str]]]]:
    groups: dict[str, list[tuple[frozenset, list[str]]]] = {}
    for name, b in system.blocks.items():
        by_ft: dict[frozenset, list[str]] = {}
        for o in b.output_names():
            by_ft.setdefault(b.feedthrough_of(o), []).append(o)
        groups[name] = sorted(by_ft.items(), key=lambda kv: (len(kv[0]), sorted(kv[0])))
    return groups


def schedule(system) -> list[Unit]:
    """All units in an order where every unit comes after the units its direct inputs need.

    A block's outputs are grouped by feedthrough set, then the groups are merged back as far as
    the graph allows (all in one call when no loop passes through the block; else the state-only
    outputs in one call and the rest in another), so a block is called as few times as possible.
    The order of a structure met before comes from the order cache (module docstring).
    """
    cached = _load_order(system)
    if cached is not None:
        return cached
    names = list(system.blocks)
    groups = _groups(system)

    def units_of(parts) -> list[Unit]:
        return [Unit(n, tuple(outs), ft) for n in names for ft, outs in parts[n]]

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
            if _ordered(system, units_of(trial)) is not None:
                parts = trial
                break
    order = _ordered(system, units_of(parts))
    if order is None:  # check_loops ran at load: only a broken System gets here
        raise RuntimeError("the evaluation units form a loop")
    _store_order(system, order)
    return order


# -- the order cache -----------------------------------------------------------------------------

ORDER_FORMAT = 1


def order_cache_dir() -> Path:
    """``$BLOCKRUN_CACHE_DIR/order``, else ``$XDG_CACHE_HOME/blockrun/order``, else ``~/.cache/...``."""
    env = os.environ.get("BLOCKRUN_CACHE_DIR")
    if env:
        return Path(env) / "order"
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "blockrun" / "order"


def _structure(system) -> list:
    """What the order depends on, as plain data: blocks in order, their outputs' feedthrough, wires."""
    blocks = [
        [name, [q.name for q in b.inputs], [[o, sorted(b.feedthrough_of(o))] for o in b.output_names()]]
        for name, b in system.blocks.items()
    ]
    wires = sorted([c.dst_block, c.dst_port, c.src_block, c.src_port] for c in system.connections)
    return [ORDER_FORMAT, blocks, wires]


def _key(structure: list) -> str:
    return hashlib.sha256(json.dumps(structure, separators=(",", ":")).encode()).hexdigest()[:24]


def _valid(system, order: list[Unit]) -> bool:
    """Every output computed exactly once, each unit after the units it reads (linear time).

    A unit of several outputs must be outputs of its block whose feedthrough sets make up the
    unit's; the outputs must exist (``b.feedthrough_of`` of an unknown name is checked by the
    count at the end: every output of every block, each once)."""
    seen: set[tuple[str, str]] = set()
    driver = system.driver_of()
    for u in order:
        b = system.blocks.get(u.block)
        if b is None:
            return False
        if not u.outputs or not set(u.outputs) <= set(b.output_names()):
            return False
        reads: frozenset[str] = frozenset().union(*(b.feedthrough_of(o) for o in u.outputs))
        if reads != u.feedthrough or any((u.block, o) in seen for o in u.outputs):
            return False  # a merged unit reads the union of its outputs' feedthrough
        for i in u.feedthrough:
            if driver.get((u.block, i)) not in seen:
                return False
        seen.update((u.block, o) for o in u.outputs)
    return len(seen) == sum(len(b.outputs) for b in system.blocks.values())


def _private(folder: Path) -> bool:
    """The order cache is used only where no other user could have written it or could read it back."""
    return private_or_missing(folder.parent) and private_or_missing(folder)


def _load_order(system) -> list[Unit] | None:
    try:
        structure = _structure(system)
        folder = order_cache_dir()
        if not _private(folder):
            return None
        path = folder / f"{_key(structure)}.json"
        data = json.loads(path.read_text(encoding="utf-8"))
        if data.get("structure") != json.loads(json.dumps(structure)):
            return None
        order = [
            Unit(str(b), tuple(str(o) for o in outs), frozenset(str(i) for i in ft))
            for b, outs, ft in data["order"]
        ]
    except (OSError, ValueError, TypeError, KeyError, AttributeError):
        return None
    return order if _valid(system, order) else None


def _store_order(system, order: list[Unit]) -> None:
    """Best effort: a cache that cannot be written costs the next start-up 0.1 s, nothing else."""
    structure = _structure(system)
    folder = order_cache_dir()
    if not _private(folder):
        return
    path = folder / f"{_key(structure)}.json"
    data = {
        "structure": structure,
        "order": [[u.block, list(u.outputs), sorted(u.feedthrough)] for u in order],
    }
    _write_private(path, data)


def _write_private(path: Path, data) -> None:
    """``data`` as JSON in ``path`` (its folder made private), whole or not at all; errors ignored."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        make_private_dirs(path.parent)
        tmp.write_text(json.dumps(data, separators=(",", ":")), encoding="utf-8")
        os.replace(tmp, path)
    except OSError:
        try:
            tmp.unlink()
        except OSError:
            pass
