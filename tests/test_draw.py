"""`blockrun draw`: the pictures show every block and signal, in the layers the docs promise,
the shipped pictures are current, and the diagram goes into a recording as a rerun graph.

Expected layers are worked out by hand from the definitions in runner/draw.py (execution order:
integrators first; flow: a depth-first walk from the step source), not read from the code.
"""

from __future__ import annotations

import re
import shutil
import uuid
from pathlib import Path

import pytest

from runner.cli import main
from runner.diagram import load
from runner.draw import (
    GRAPH_ENTITY,
    dot_hash,
    graph_view,
    log_graph,
    picture,
    picture_hash,
    render,
    to_dot,
    to_mermaid,
)

ROOT = Path(__file__).resolve().parents[1]
DIAGRAMS = ROOT / "diagrams"
EXAMPLES = sorted((DIAGRAMS / "examples").glob("*.yaml"))
HAS_DOT = shutil.which("dot") is not None


@pytest.fixture(scope="module")
def msd():
    return load(DIAGRAMS / "examples" / "msd.yaml")


@pytest.fixture(scope="module")
def fig5():
    return load(DIAGRAMS / "fig5.yaml", label="diagrams/fig5.yaml")


def test_execution_layers_and_feedback(msd):
    pic = picture(msd)
    assert {b: box.layer for b, box in pic.boxes.items()} == {
        "force": 0,
        "v": 0,
        "x": 1,
        "c": 1,
        "k": 2,
        "sum": 3,
        "inv_m": 4,
    }
    assert {(w.src, w.dst) for w in pic.wires if w.feedback} == {("inv_m", "v")}


def test_flow_layers_and_feedback(msd):
    pic = picture(msd, layers="flow")
    assert {b: box.layer for b, box in pic.boxes.items()} == {
        "force": 0,
        "sum": 1,
        "inv_m": 2,
        "v": 3,
        "x": 4,
        "c": 4,
        "k": 5,
    }
    assert {(w.src, w.dst) for w in pic.wires if w.feedback} == {("k", "sum"), ("c", "sum")}


@pytest.mark.parametrize("layers", ["execution", "flow"])
def test_forward_wires_run_left_to_right(fig5, layers):
    pic = picture(fig5, layers=layers)
    for w in pic.wires:
        if not w.feedback:
            assert pic.boxes[w.src].layer < pic.boxes[w.dst].layer, w
    assert any(w.feedback for w in pic.wires)  # the control loop is closed


def test_dot_has_every_block_port_and_connection(fig5):
    dot = to_dot(picture(fig5))
    for name, blk in fig5.blocks.items():
        assert f'"{name}" [label=' in dot
        for p in blk.input_names():
            assert f'port="i_{p}"' in dot
        for p in blk.output_names():
            assert f'port="o_{p}"' in dot
    edges = re.findall(r'^  "([^"]+)":"o_([^"]+)":e -> "([^"]+)":"i_([^"]+)":w', dot, re.MULTILINE)
    assert sorted(edges) == sorted(
        (c.src_block, c.src_port, c.dst_block, c.dst_port) for c in fig5.connections
    )
    assert 'subgraph "cluster_ctrl"' in dot and "subsystems/adaptive_adrc.yaml" in dot


def test_collapsed_subsystem_shows_its_exposed_ports(fig5):
    pic = picture(fig5, collapse=True)
    assert set(pic.boxes) == {"iso", "bumps", "road", "car", "ctrl"}
    ctrl = pic.boxes["ctrl"]
    assert ctrl.type == "subsystem"
    assert set(ctrl.inputs) == {"zs_ddot", "zus_ddot", "deflection"} and ctrl.outputs == ["u"]
    got = {(w.src, w.src_port, w.dst, w.dst_port) for w in pic.wires}
    assert got == {
        ("iso", "zr", "road", "u1"),
        ("bumps", "zr", "road", "u2"),
        ("road", "y", "car", "zr"),
        ("ctrl", "u", "car", "u"),
        ("car", "zs_ddot", "ctrl", "zs_ddot"),
        ("car", "zus_ddot", "ctrl", "zus_ddot"),
        ("car", "deflection", "ctrl", "deflection"),
    }
    assert "cluster" not in to_dot(pic)


def test_mermaid(fig5):
    text = to_mermaid(picture(fig5))
    assert text.startswith("flowchart LR\n")
    assert len(re.findall(r"-\.?->\|", text)) == len(fig5.connections)
    assert 'subgraph b_ctrl_sub ["ctrl: subsystem subsystems/adaptive_adrc.yaml"]' in text


def _current(svg: Path, system, layers: str) -> None:
    text = svg.read_text(encoding="utf-8")
    assert picture_hash(text) == dot_hash(to_dot(picture(system, layers=layers))), (
        f"{svg} is out of date: run blockrun draw (see the diagram's header)"
    )
    for name in system.blocks:
        assert f">{name.rsplit('.', 1)[-1]}<" in text


def test_fig5_svg_is_current(fig5):
    _current(DIAGRAMS / "fig5.svg", fig5, "flow")


@pytest.mark.parametrize("file", EXAMPLES, ids=lambda p: p.stem)
def test_example_svgs_are_current(file):
    _current(file.with_suffix(".svg"), load(file), "execution")


@pytest.mark.parametrize("suffix", [".svg", ".png"])
def test_matplotlib_picture_without_graphviz(msd, tmp_path, suffix):
    out = tmp_path / f"msd{suffix}"
    assert render(picture(msd), out, engine="matplotlib") == "matplotlib"
    data = out.read_bytes()
    if suffix == ".png":
        assert data.startswith(b"\x89PNG")
    else:
        text = data.decode("utf-8")
        assert picture_hash(text) == dot_hash(to_dot(picture(msd)))
        for name in msd.blocks:
            assert f">{name}<" in text


@pytest.mark.skipif(
    not HAS_DOT, reason="Graphviz's dot program is not installed (the matplotlib test covers the fallback)"
)
def test_graphviz_picture(fig5, tmp_path):
    out = tmp_path / "fig5.png"
    assert render(picture(fig5, collapse=True), out) == "graphviz"
    assert out.read_bytes().startswith(b"\x89PNG")


def test_cli(tmp_path, capsys):
    diagram = str(DIAGRAMS / "examples" / "pid_tf.yaml")
    for suffix in (".dot", ".mmd", ".svg"):
        assert main(["draw", diagram, "-o", str(tmp_path / f"p{suffix}")]) == 0
    assert (tmp_path / "p.dot").read_text().startswith('digraph "pid_tf"')
    assert (tmp_path / "p.mmd").read_text().startswith("flowchart LR")
    capsys.readouterr()
    assert main(["draw", diagram, "-o", str(tmp_path / "p.pdf")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "p.pdf" in err and "Traceback" not in err
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\nblocks: {g: {type: gian}}\n")
    assert main(["draw", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "blocks.g.type" in err


def test_graph_goes_into_a_recording(fig5, tmp_path):
    import rerun as rr
    import rerun.blueprint as rrb
    from rerun.chunk import RrdReader

    path = tmp_path / "graph.rrd"
    rr.set_strict_mode(True)
    rec = rr.RecordingStream("blockrun-test", recording_id=str(uuid.uuid4()))
    rec.save(str(path), default_blueprint=rrb.Blueprint(graph_view()))
    log_graph(rec, fig5)
    rec.flush()
    rec.disconnect()
    reader = RrdReader(str(path))
    cols = {}
    for ch in reader.stream():
        if str(ch.entity_path) == f"/{GRAPH_ENTITY}":
            rb = ch.to_record_batch()
            cols.update({n: rb.column(n).to_pylist()[0] for n in rb.schema.names})
    assert sorted(cols["GraphNodes:node_ids"]) == sorted(fig5.blocks)
    pairs = {(e["first"], e["second"]) for e in cols["GraphEdges:edges"]}
    assert pairs == {(c.src_block, c.dst_block) for c in fig5.connections}
    assert "kf (kalman_filter)" in cols["GraphNodes:labels"]
    stores = reader.blueprints()
    assert len(stores) == 1
    kinds = set()
    for ch in reader.stream(store=stores[0]):
        rb = ch.to_record_batch()
        if "ViewBlueprint:class_identifier" in rb.schema.names:
            kinds |= {v for row in rb.column("ViewBlueprint:class_identifier").to_pylist() for v in row}
    assert "Graph" in kinds


RUNNABLE = [f for f in sorted(DIAGRAMS.rglob("*.yaml")) if not {"subsystems", "studies"} & set(f.parts)]


@pytest.mark.parametrize("file", RUNNABLE, ids=lambda p: str(p.relative_to(DIAGRAMS)))
def test_every_shipped_diagram_draws(file):
    system = load(file)
    top = [
        c
        for c in system.connections
        if c.src_block.split(".")[0] != c.dst_block.split(".")[0] or "." not in c.src_block + c.dst_block
    ]  # what stays when subsystems are one box
    for collapse in (False, True):
        for layers in ("execution", "flow"):
            pic = picture(system, collapse=collapse, layers=layers)
            assert len(pic.wires) == (len(top) if collapse else len(system.connections))
            for w in pic.wires:  # every wire ends on a port its boxes show
                assert w.src_port in pic.boxes[w.src].outputs and w.dst_port in pic.boxes[w.dst].inputs
                assert w.feedback or pic.boxes[w.src].layer < pic.boxes[w.dst].layer


@pytest.mark.skipif(not HAS_DOT, reason="Graphviz's dot program is not installed")
@pytest.mark.parametrize("file", RUNNABLE, ids=lambda p: str(p.relative_to(DIAGRAMS)))
def test_graphviz_accepts_every_dot(file, tmp_path):
    import subprocess

    dot = to_dot(picture(load(file)))
    done = subprocess.run(["dot", "-Tsvg"], input=dot.encode(), capture_output=True, timeout=120, check=False)
    assert done.returncode == 0 and not done.stderr, done.stderr.decode()
