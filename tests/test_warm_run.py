"""The whole warm run (issue 17, item 4): what a cached ``blockrun DIAGRAM`` no longer pays for.

Behaviour, not timing (``bench/warm_run.py`` measures the time): each check looks at what a run
imports, at what the garbage collector does, or at what a shortcut returns, against an answer
computed apart (networkx itself, the run's own ``results.npz``).
"""

from __future__ import annotations

import json
import random
from pathlib import Path

import networkx as nx
import numpy as np
import pytest

from runner import graph
from runner.recording.reader import read_recording
from tests.test_startup import modules_after

ROOT = Path(__file__).resolve().parents[1]
MSD = str(ROOT / "diagrams" / "examples" / "msd.yaml")


# -- a recorded run met before imports no networkx ------------------------------------------------


def _cli_run(out: Path, *extra: str) -> str:
    """A child's code: ``blockrun msd.yaml`` (1 s, Python backend), then what it imported."""
    argv = [MSD, "--out", str(out), "--backend", "python", "--t-end", "1", "--quiet", *extra]
    return f"""
        import runner.cli
        code = runner.cli.main({argv!r})
        print(json.dumps({{"mods": sorted(sys.modules), "code": code}}))
        """


def test_a_recorded_run_met_before_imports_no_networkx(tmp_path):
    env = {"BLOCKRUN_CACHE_DIR": str(tmp_path / "cache")}
    first = modules_after(_cli_run(tmp_path / "a", "--no-plots"), env)
    assert first["code"] == 0 and "networkx" in first["mods"]  # a structure met the first time
    assert list((tmp_path / "cache" / "order").glob("gen-*.json"))  # the picture's layers, stored
    out = modules_after(_cli_run(tmp_path / "b", "--no-plots"), env)
    assert out["code"] == 0
    assert "rerun" in out["mods"] and "pyarrow" in out["mods"]  # it did record
    assert [m for m in out["mods"] if m.split(".")[0] == "networkx"] == []
    # the recording holds the run's samples bit for bit (read with rerun's own reader)
    rec = read_recording(tmp_path / "b" / "msd.rrd")
    with np.load(tmp_path / "b" / "results.npz") as z:
        steps, x = z["step"], z["x.y"][:, 0]
        rec_steps, rec_x = rec.signal("x.y")
        stride = rec.meta["row_stride"]  # the recording keeps every stride-th row (its rate)
        assert len(steps) == 1001 and 1 <= stride <= 10
        np.testing.assert_array_equal(rec_steps, steps[::stride])
        np.testing.assert_array_equal(rec_x, x[::stride])
    # the diagram's graph is in the recording as in a run that ordered it with networkx
    assert rec.meta["signals"].keys() == read_recording(tmp_path / "a" / "msd.rrd").meta["signals"].keys()


# -- the picture's layers from the cache ----------------------------------------------------------


def _networkx_generations(nodes, edges):
    """networkx's own answer, each generation in the order of the nodes (then of the edges)."""
    g = nx.DiGraph()
    g.add_nodes_from(nodes)
    g.add_edges_from(edges)
    pos = {n: k for k, n in enumerate(g)}
    return [sorted(gen, key=pos.__getitem__) for gen in nx.topological_generations(g)]


def _random_dag(rnd: random.Random):
    n = rnd.randint(1, 25)
    names = [f"b{k}.{rnd.choice('xyz')}{k}" for k in range(n)]
    edges = [(names[a], names[b]) for a in range(n) for b in range(a + 1, n) if rnd.random() < 0.2]
    nodes = list(names)
    rnd.shuffle(nodes)
    return nodes[: rnd.randint(0, n)], edges  # some nodes only as ends of edges


@pytest.fixture()
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("BLOCKRUN_CACHE_DIR", str(tmp_path / "cache"))
    return tmp_path / "cache" / "order"


def test_cached_generations_are_networkxs_and_need_no_networkx(cache, monkeypatch):
    rnd = random.Random(17)
    graphs = [_random_dag(rnd) for _ in range(40)]
    expected = [_networkx_generations(n, e) for n, e in graphs]
    assert [graph.generations(n, e) for n, e in graphs] == expected  # computed and stored
    assert len(list(cache.glob("gen-*.json"))) == len({json.dumps(g) for g in graphs})
    monkeypatch.setitem(__import__("sys").modules, "networkx", None)  # importing it now fails
    assert [graph.generations(n, e) for n, e in graphs] == expected  # loaded


def test_a_tampered_generations_entry_is_recomputed(cache):
    nodes = ["src", "a", "b", "c", "d"]
    edges = [("src", "a"), ("a", "b"), ("src", "c"), ("c", "b"), ("b", "d"), ("a", "d")]
    good = _networkx_generations(nodes, edges)
    assert good == [["src"], ["a", "c"], ["b"], ["d"]]
    assert graph.generations(nodes, edges) == good
    (f,) = cache.glob("gen-*.json")
    data = json.loads(f.read_text())
    for bad in (
        [["src"], ["a", "c"], ["b", "d"]],  # d beside its predecessor b
        [["src"], ["a", "c"], ["b"], [], ["d"]],  # a gap
        [["src"], ["c", "a"], ["b"], ["d"]],  # out of the nodes' order
        [["src"], ["a"], ["c"], ["b"], ["d"]],  # c later than its longest path
        [["src"], ["a", "c"], ["b"]],  # d missing
        [["src"], ["a", "c"], ["b"], ["d", "e"]],  # a node the graph does not have
        [["src"], ["a", "c", "a"], ["b"], ["d"]],  # a node twice
    ):
        f.write_text(json.dumps(dict(data, generations=bad)))
        assert graph.generations(nodes, edges) == good, bad
    f.write_text("{not json")
    assert graph.generations(nodes, edges) == good
    assert graph.generations(["p", "q"], [("p", "q"), ("q", "p")]) is None  # a cycle: nothing stored
    assert len(list(cache.glob("gen-*.json"))) == 1


# -- the collector after the loop -----------------------------------------------------------------


def _collections_after_the_loop(out: Path, console: bool) -> dict:
    """A child running the command line (``entry``, the console script, or ``main`` in-process):
    the garbage collections between the end of the loop and the end of ``main``."""
    argv = [MSD, "--out", str(out), "--backend", "python", "--t-end", "1", "--quiet"]
    return modules_after(f"""
        import gc
        import runner.cli, runner.engine
        seen = {{"after": False, "collections": 0}}
        loop, main = runner.engine.run, runner.cli.main
        def run(*a, **k):
            res = loop(*a, **k)
            seen["after"] = True
            return res
        def counted(*a, **k):
            try:
                return main(*a, **k)
            finally:
                seen["after"] = False
        def count(phase, info):
            if phase == "start" and seen["after"]:
                seen["collections"] += 1
        runner.engine.run, runner.cli.main = run, counted
        gc.callbacks.append(count)
        if {console!r}:
            sys.argv = ["blockrun", *{argv!r}]
            try:
                runner.cli.entry()
            except SystemExit as e:
                code = e.code
        else:
            code = counted({argv!r})
        print(json.dumps({{"mods": [], "code": code, "collections": seen["collections"],
                          "enabled": gc.isenabled(), "frozen": gc.get_freeze_count(),
                          "mpl": "matplotlib.pyplot" in sys.modules}}))
        """)


def test_the_console_script_holds_the_collector_from_the_loop_to_the_exit(tmp_path):
    console = _collections_after_the_loop(tmp_path / "a", console=True)
    assert console["code"] == 0 and console["mpl"] is True  # the views PNG was drawn
    assert console["collections"] == 0  # none while the recording ends, the PNG is drawn, ...
    assert console["enabled"] is True  # given back at the end of main, with everything frozen
    assert console["frozen"] > 100_000  # (the reports' imports too: matplotlib, rerun)
    in_process = _collections_after_the_loop(tmp_path / "b", console=False)
    assert in_process["code"] == 0 and in_process["collections"] > 0  # main() leaves it alone
    assert (tmp_path / "a" / "msd_views.png").read_bytes() == (tmp_path / "b" / "msd_views.png").read_bytes()
