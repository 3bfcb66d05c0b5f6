"""The diagram as a networkx graph: the port graph, the units' order and the order cache.

Checks against what the diagram says (ports, wires, declared feedthrough), not against the
module's own output: every unit comes after the units that compute the inputs it reads, every
output is computed once, the port graph has exactly the diagram's ports and edges, and a cached
order is the order networkx computes for the same structure.
"""

from __future__ import annotations

import json
from pathlib import Path

import networkx as nx
import pytest

from runner import graph
from runner.api import port_graph, schedule, unit_graph
from runner.diagram import load
from runner.errors import DiagramError

ROOT = Path(__file__).resolve().parents[1]
FIG9 = ROOT / "diagrams" / "fig9.yaml"
MSD = ROOT / "diagrams" / "examples" / "msd.yaml"


@pytest.fixture()
def cache(tmp_path, monkeypatch):
    folder = tmp_path / "cache"
    monkeypatch.setenv("BLOCKRUN_CACHE_DIR", str(folder))
    return folder / "order"


def _respects_feedthrough(system, order) -> None:
    """Each unit after the producers of every input it reads; each output exactly once."""
    driver = system.driver_of()
    done: set = set()
    for u in order:
        b = system.blocks[u.block]
        for o in u.outputs:
            assert b.feedthrough_of(o) <= u.feedthrough
        for i in u.feedthrough:
            assert driver[(u.block, i)] in done, (u, i)
        for o in u.outputs:
            assert (u.block, o) not in done
            done.add((u.block, o))
    assert done == {(n, o) for n, b in system.blocks.items() for o in b.output_names()}


def test_port_graph_is_the_diagrams_ports_and_edges(cache):
    s = load(MSD)
    g = port_graph(s)
    assert isinstance(g, nx.DiGraph)
    n_ports = sum(len(b.inputs) + len(b.outputs) for b in s.blocks.values())
    n_ft = sum(len(b.feedthrough_of(o)) for b in s.blocks.values() for o in b.output_names())
    assert g.number_of_nodes() == n_ports
    assert g.number_of_edges() == len(s.connections) + n_ft
    # the feedback through the integrators is no algebraic loop: the graph is acyclic
    assert nx.is_directed_acyclic_graph(g)
    assert g.nodes[("sum", "y", "out")] == {"block": "sum", "port": "y", "kind": "out"}
    assert g.edges[("v", "y", "out"), ("c", "u", "in")]["kind"] == "connection"
    # integrators read no input directly: no edge from v.u to v.y
    assert not g.has_edge(("v", "u", "in"), ("v", "y", "out"))


@pytest.mark.parametrize("path", [MSD, FIG9])
def test_the_order_is_networkxs_topological_generations(path, cache):
    s = load(path)
    order = schedule(s)
    _respects_feedthrough(s, order)
    gu = unit_graph(s, order)
    pos = {n: k for k, n in enumerate(s.blocks)}
    gens = [
        sorted(gen, key=lambda u: (pos[u.block], order.index(u))) for gen in nx.topological_generations(gu)
    ]
    assert order == [u for gen in gens for u in gen]


def test_a_cached_order_is_the_computed_order_and_needs_no_networkx(cache, monkeypatch):
    s = load(FIG9)
    assert not cache.exists() or not any(cache.iterdir())
    first = schedule(s)  # computed (networkx) and stored
    files = list(cache.glob("*.json"))
    assert len(files) == 1
    calls = []
    monkeypatch.setattr(graph, "generations", lambda *a: calls.append(a))
    again = schedule(load(FIG9))
    assert again == first and calls == []  # loaded, not recomputed


def test_a_tampered_cache_entry_is_recomputed(cache):
    s = load(FIG9)
    good = schedule(s)
    (f,) = cache.glob("*.json")
    data = json.loads(f.read_text())
    data["order"] = list(reversed(data["order"]))  # every unit before its drivers
    f.write_text(json.dumps(data))
    assert schedule(load(FIG9)) == good
    data["order"][0][1] = ["no_such_output"]
    f.write_text(json.dumps(data))
    assert schedule(load(FIG9)) == good
    f.write_text("{not json")
    assert schedule(load(FIG9)) == good


def test_a_change_of_structure_is_a_new_entry_and_a_loop_is_still_found(cache, tmp_path):
    d = tmp_path / "loop.yaml"
    d.write_text(
        "name: loop\nsim: {t_end: 0.1, dt: 0.01}\nblocks:\n  src: {type: step}\n"
        "  s: {type: sum, params: {signs: '+-'}}\n  g1: {type: gain}\n  g2: {type: gain}\n"
        "connections:\n  - {from: src.y, to: s.u1}\n  - {from: s.y, to: g1.u}\n"
        "  - {from: g1.y, to: g2.u}\n  - {from: g2.y, to: s.u2}\n"
    )
    schedule(load(MSD))
    with pytest.raises(DiagramError, match="algebraic loop: .*g1.y"):
        load(d)
    ok = tmp_path / "ok.yaml"  # the same blocks with the loop cut: ordered and cached apart
    ok.write_text(d.read_text().replace("  - {from: g2.y, to: s.u2}\n", "  - {from: src.y, to: s.u2}\n"))
    schedule(load(ok))
    assert len(list(cache.glob("*.json"))) == 2
    with pytest.raises(DiagramError, match="algebraic loop"):
        load(d)


def test_generations_match_networkx_on_random_graphs():
    import random

    rnd = random.Random(7)
    for _ in range(50):
        n = rnd.randint(1, 30)
        nodes = list(range(n))
        rnd.shuffle(nodes)
        edges = [(a, b) for a in range(n) for b in range(a + 1, n) if rnd.random() < 0.15]
        gens = graph.generations(nodes, edges)
        # longest path from a source, computed independently
        depth = {v: 0 for v in range(n)}
        for v in range(n):  # edges run from lower to higher numbers: one pass in that order
            for a, b in edges:
                if b == v:
                    depth[v] = max(depth[v], depth[a] + 1)
        assert [sorted(g) for g in gens] == [
            sorted(v for v in range(n) if depth[v] == k) for k in range(max(depth.values()) + 1)
        ]
        order = {v: i for i, v in enumerate(nodes)}
        assert all(g == sorted(g, key=order.__getitem__) for g in gens)
    assert graph.generations([1, 2], [(1, 2), (2, 1)]) is None
