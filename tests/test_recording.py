"""Rerun recordings, checked by reading the .rrd back with rerun's own reader.

Every value in the file is compared bit for bit with the in-memory results at the recorded rows;
the reader code here is written against rerun's chunk API directly, not runner.recording's own
reader, so a bug in the writer cannot hide behind the same bug in a shared reader. Strict mode
is on (rerun turns its swallowed warnings into errors) and the viewers' analytics are off: HOME
points at a temporary folder whose rerun config says so.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
import urllib.request
from pathlib import Path

import numpy as np
import pyarrow.compute as pc
import pytest
import yaml

import runner
from runner.api import load
from runner.block import Block, BlockParams, Port, param, register
from runner.cli import main
from runner.engine import compile_system, run
from runner.errors import DiagramError
from runner.recording import (
    NullRecorder,
    RecordingConfig,
    load_recorded,
    make_recorder,
    pick_variants,
    read_recording,
    rerun_binary,
    row_stride,
)

rr = pytest.importorskip("rerun")
from rerun.chunk import RrdReader  # noqa: E402

# ---------------------------------------------------------------------------------------------
# Fixtures: no telemetry, strict mode
# ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module", autouse=True)
def quiet_rerun(tmp_path_factory):
    """HOME and XDG dirs in a temporary folder with rerun analytics disabled; strict mode on."""
    home = tmp_path_factory.mktemp("home")
    mp = pytest.MonkeyPatch()
    for k in ("HOME", "XDG_CONFIG_HOME", "XDG_DATA_HOME", "XDG_CACHE_HOME"):
        mp.setenv(
            k,
            str(
                home
                if k == "HOME"
                else home
                / {"XDG_CONFIG_HOME": ".config", "XDG_DATA_HOME": ".local/share", "XDG_CACHE_HOME": ".cache"}[
                    k
                ]
            ),
        )
    subprocess.run([rerun_binary(), "analytics", "disable"], check=True, capture_output=True)
    cfg = json.loads((home / ".config" / "rerun" / "analytics.json").read_text())
    assert cfg["analytics_enabled"] is False
    rr.set_strict_mode(True)
    yield home
    rr.set_strict_mode(False)
    mp.undo()


# ---------------------------------------------------------------------------------------------
# Test diagrams (generic blocks only)
# ---------------------------------------------------------------------------------------------


def oscillator(t_end=2.0, dt=1e-3, **extra):
    """x'' = -4 x + sin(2 pi 2 t), plus a width-2 mux signal."""
    d = {
        "name": "osc",
        "sim": {"t_end": t_end, "dt": dt},
        "blocks": {
            "src": {"type": "sine", "params": {"amplitude": 1.0, "frequency_hz": 2.0}},
            "v": {"type": "integrator", "params": {"x0": 0.0}},
            "x": {"type": "integrator", "params": {"x0": 1.0}},
            "g": {"type": "gain", "params": {"k": -4.0}},
            "s": {"type": "sum", "params": {"signs": "++"}},
            "m": {"type": "mux", "params": {"n": 2}},
        },
        "connections": [
            {"from": "src.y", "to": "s.u1"},
            {"from": "g.y", "to": "s.u2"},
            {"from": "s.y", "to": "v.u"},
            {"from": "v.y", "to": "x.u"},
            {"from": "x.y", "to": "g.u"},
            {"from": "x.y", "to": "m.u1"},
            {"from": "v.y", "to": "m.u2"},
        ],
    }
    d.update(extra)
    return d


def write_nested(tmp: Path) -> Path:
    """A diagram with a subsystem inside a subsystem: blocks ctrl.kp, ctrl.inner.g, ..."""
    (tmp / "sub").mkdir(parents=True, exist_ok=True)
    (tmp / "sub" / "inner.yaml").write_text(
        textwrap.dedent("""\
        name: inner
        blocks:
          g: {type: gain, params: {k: 1.0}}
        inputs: {u: g.u}
        outputs: {y: g.y}
        """)
    )
    (tmp / "sub" / "pd.yaml").write_text(
        textwrap.dedent("""\
        name: pd
        blocks:
          kp: {type: gain, params: {k: 4.0}}
          kd: {type: gain, params: {k: 2.0}}
          s: {type: sum, params: {signs: "--"}}
          inner: {type: subsystem, file: inner.yaml}
        connections:
          - {from: kp.y, to: s.u1}
          - {from: kd.y, to: s.u2}
          - {from: s.y, to: inner.u}
        inputs: {x: kp.u, v: kd.u}
        outputs: {u: inner.y}
        """)
    )
    main = tmp / "nested.yaml"
    main.write_text(
        textwrap.dedent("""\
        name: nested
        sim: {t_end: 1.0, dt: 0.001}
        blocks:
          v: {type: integrator, params: {x0: 0.0}}
          x: {type: integrator, params: {x0: 1.0}}
          ctrl: {type: subsystem, file: sub/pd.yaml, params: {kd.k: 3.0}}
        connections:
          - {from: ctrl.u, to: v.u}
          - {from: v.y, to: x.u}
          - {from: x.y, to: ctrl.x}
          - {from: v.y, to: ctrl.v}
        recording: {rate_hz: full}
        """)
    )
    return main


def record(diagram, out: Path, mode="file", **load_kw):
    system = load(diagram, **load_kw)
    comp = compile_system(system)
    recorder = make_recorder(system, out, mode=mode)
    res = run(comp, recorder=recorder)
    return system, comp, recorder, res


# ---------------------------------------------------------------------------------------------
# An independent reader: rerun's chunks -> {entity: (steps, sim_time ns, values)}
# ---------------------------------------------------------------------------------------------


def columns(rb):
    """The component columns of a record batch as Python lists (time columns left out)."""
    import pyarrow as pa

    return {
        f.name: rb.column(f.name).to_pylist()
        for f in rb.schema
        if not (pa.types.is_timestamp(f.type) or pa.types.is_duration(f.type))
    }


def read_back(path):
    got: dict[str, list] = {}
    static: dict[str, dict] = {}
    for ch in RrdReader(str(path)).stream():
        rb = ch.to_record_batch()
        ent = str(ch.entity_path)
        if ch.is_static:
            static.setdefault(ent, {}).update(columns(rb))
            continue
        assert set(ch.timeline_names) == {"step", "sim_time"}, ent
        col = rb.column("Scalars:scalars")
        lens = pc.list_value_length(col).to_numpy(zero_copy_only=False)
        vals = pc.list_flatten(col).to_numpy(zero_copy_only=False)
        assert len(set(lens.tolist())) == 1
        steps = rb.column("step").to_numpy(zero_copy_only=False)
        ns = rb.column("sim_time").cast("int64").to_numpy(zero_copy_only=False)
        got.setdefault(ent, []).append((steps, ns, vals.reshape(len(steps), int(lens[0]))))
    out = {}
    for ent, parts in got.items():
        steps = np.concatenate([p[0] for p in parts])
        o = np.argsort(steps)
        out[ent] = (
            steps[o],
            np.concatenate([p[1] for p in parts])[o],
            np.concatenate([p[2] for p in parts])[o],
        )
    return out, static, got


def bits(a):
    return np.ascontiguousarray(a, dtype=np.float64).view(np.uint64)


def blueprint_of(path):
    reader = RrdReader(str(path))
    stores = reader.blueprints()
    assert len(stores) == 1, "the blueprint travels inside the .rrd"
    views, queries, kinds = {}, {}, []
    for ch in reader.stream(store=stores[0]):
        rb = ch.to_record_batch()
        ent = str(ch.entity_path)
        cols = columns(rb)
        if "ViewBlueprint:display_name" in cols:
            views[ent] = (
                cols["ViewBlueprint:display_name"][-1][-1],
                cols["ViewBlueprint:class_identifier"][-1][-1],
            )
        if "ViewContents:query" in cols:
            queries[ent.rsplit("/ViewContents", 1)[0]] = cols["ViewContents:query"][-1]
        if "ContainerBlueprint:container_kind" in cols:
            kinds.append(cols["ContainerBlueprint:container_kind"][-1][-1])
    return {name: (cls, queries.get(ent, [])) for ent, (name, cls) in views.items()}, kinds


def kind_names(kinds):
    from rerun.blueprint.components import ContainerKind

    return {ContainerKind(k).name.title() for k in kinds}


def expected_entity(name: str, variant: str = "") -> str:
    return variant + "/" + name.replace(".", "/")


# ---------------------------------------------------------------------------------------------
# Entities, timelines, values
# ---------------------------------------------------------------------------------------------


def test_every_signal_bit_for_bit_full_rate(tmp_path):
    system, comp, recorder, res = record(oscillator(recording={"rate_hz": "full"}), tmp_path)
    assert recorder.error is None and recorder.warnings == []
    assert recorder.path == tmp_path / "osc.rrd"
    series, _static, _ = read_back(recorder.path)
    assert set(series) == {expected_entity(n) for n in res.signals}
    for name, arr in res.signals.items():
        steps, ns, vals = series[expected_entity(name)]
        np.testing.assert_array_equal(steps, np.arange(len(res.t)))  # every row, in order
        np.testing.assert_array_equal(ns, np.round(res.t * 1e9).astype(np.int64))
        want = arr[:, 0].reshape(len(res.t), -1)  # (T, width)
        assert vals.shape == want.shape
        assert np.array_equal(bits(vals), bits(want)), name
    # the width-2 port is one entity with two series
    assert series["/m/y"][2].shape == (len(res.t), 2)


def test_default_rate_decimates_on_a_fixed_grid(tmp_path):
    # dt = 0.2 ms: the automatic 500 Hz keeps every 10th row (steps 0, 10, 20, ...)
    system, comp, recorder, res = record(oscillator(t_end=1.0, dt=2e-4), tmp_path)
    assert recorder.error is None and recorder.stride == 10
    series, _, _ = read_back(recorder.path)
    rows = np.arange(0, len(res.t), 10)
    for name, arr in res.signals.items():
        steps, ns, vals = series[expected_entity(name)]
        np.testing.assert_array_equal(steps, rows)
        assert np.array_equal(bits(vals), bits(arr[rows, 0].reshape(len(rows), -1)))
    meta = read_recording(recorder.path).meta
    assert meta["rate_hz"] == pytest.approx(500.0)
    assert meta["row_stride"] == 10


def test_row_stride_by_hand():
    cfg = RecordingConfig()
    assert row_stride(cfg, 2e-4, 100_001, 60) == 10  # 500 Hz at 0.2 ms
    assert row_stride(cfg, 1e-3, 20_001, 60) == 2
    assert row_stride(cfg, 1e-2, 2_001, 60) == 1  # coarser than 500 Hz: every row
    assert row_stride(RecordingConfig(rate_hz="full"), 2e-4, 100_001, 60) == 1
    assert row_stride(RecordingConfig(rate_hz=1000), 2e-4, 100_001, 60) == 5
    assert row_stride(RecordingConfig(rate_hz=300), 1e-3, 100, 1) == 4  # 250 Hz: never above the rate
    # the budget: 200 s at 0.2 ms, 60 values per row; 500 Hz would be 100 001 rows x 60 = 6 M values
    s = row_stride(cfg, 2e-4, 1_000_001, 60)
    assert -(-1_000_001 // s) * 60 <= cfg.max_values
    assert -(-1_000_001 // (s - 1)) * 60 > cfg.max_values  # and no coarser than needed
    # an explicit rate is honoured whatever the size
    assert row_stride(RecordingConfig(rate_hz=500), 2e-4, 1_000_001, 60) == 10


def test_twenty_seconds_sixty_signals_stay_small(tmp_path):
    """The default rate keeps a 20 s run at dt = 0.2 ms with 60 signals well under 50 MB."""
    blocks = {"src": {"type": "sine", "params": {"frequency_hz": 3.0}}}
    conns = []
    for i in range(59):
        blocks[f"g{i}"] = {"type": "gain", "params": {"k": 1.0 + i}}
        conns.append({"from": "src.y", "to": f"g{i}.u"})
    d = {
        "name": "sixty",
        "sim": {"t_end": 20.0, "dt": 2e-4, "solver": "euler"},
        "blocks": blocks,
        "connections": conns,
    }
    system, comp, recorder, res = record(d, tmp_path)
    assert recorder.error is None and len(res.signals) == 60
    size = recorder.path.stat().st_size
    assert size < 25e6, f"{size / 1e6:.1f} MB"
    series, _, _ = read_back(recorder.path)
    assert len(series) == 60 and len(series["/g58/y"][0]) == 10_001  # 500 Hz over 20 s


def test_columns_sent_in_chunks_during_the_run(tmp_path):
    d = oscillator(t_end=20.0, dt=1e-3, recording={"rate_hz": "full", "chunk_rows": 2000})
    system = load(d)
    comp = compile_system(system)
    recorder = make_recorder(system, tmp_path)
    seen = {}
    orig_end = recorder.end

    def end(res, rows_sent):
        seen["before_end"] = recorder.rows_recorded
        seen["rows_sent"] = rows_sent
        orig_end(res, rows_sent)

    recorder.end = end
    res = run(comp, recorder=recorder)
    assert recorder.error is None
    assert seen["before_end"] >= 16_000, "rows must go out while the run goes on, not all at the end"
    series, _, raw = read_back(recorder.path)
    assert len(raw["/x/y"]) >= 5  # several chunks per entity
    steps, _, vals = series["/x/y"]
    np.testing.assert_array_equal(steps, np.arange(len(res.t)))
    assert np.array_equal(bits(vals[:, 0]), bits(res["x.y"][:, 0]))


@pytest.mark.parametrize("setup_done", ["after_the_first_write", "at_the_end"])
def test_background_setup_beside_a_compiled_loop(tmp_path, setup_done):
    """The CLI's recorder sets up beside a numba loop: the same file as one set up before it.

    The set-up is held until the first write has been called (rows then wait in the buffers and
    go out with the next write) or until the end (every row goes out at the end).
    """
    from runner.backends import compile_with

    d = oscillator(t_end=20.0, dt=1e-3, recording={"rate_hz": "full", "chunk_rows": 2000})
    system = load(d)
    comp = compile_with(system, "numba")
    assert comp.backend == "numba"
    rec = make_recorder(system, tmp_path / "bg", background=True)
    go, deferred = __import__("threading").Event(), []
    real_begin, real_write, real_end = rec._begin, rec.write, rec.end

    def begin(comp, R):
        assert go.wait(60)
        real_begin(comp, R)

    def write(lo, hi):
        deferred.append(rec._setup is not None and rec._setup.is_alive())
        real_write(lo, hi)
        if setup_done == "after_the_first_write":
            go.set()
            rec._setup.join() if rec._setup is not None else None

    def end(res, rows_sent):
        go.set()
        real_end(res, rows_sent)

    rec._begin, rec.write, rec.end = begin, write, end
    res = run(comp, recorder=rec)
    assert res.status == "ok" and rec.error is None and rec.warnings == []
    assert deferred[0] is True and len(deferred) > 3  # the loop ran on while the set-up waited
    ref_rec = make_recorder(system, tmp_path / "fg")  # set up before the loop, as before
    ref = run(comp, recorder=ref_rec)
    assert ref_rec.error is None and ref_rec._setup is None
    series, static, raw = read_back(rec.path)
    ref_series, ref_static, _ = read_back(ref_rec.path)
    assert set(series) == set(ref_series) == {expected_entity(n) for n in res.signals}
    for name, arr in res.signals.items():
        steps, ns, vals = series[expected_entity(name)]
        np.testing.assert_array_equal(steps, np.arange(len(res.t)))  # every row once, in order
        np.testing.assert_array_equal(ns, ref_series[expected_entity(name)][1])
        assert np.array_equal(bits(vals), bits(arr[:, 0].reshape(len(res.t), -1))), name
        assert np.array_equal(bits(ref.signals[name]), bits(arr)), name
    if setup_done == "after_the_first_write":
        assert len(raw["/x/y"]) >= 3  # later rows still went out in chunks during the run
    assert set(static) == set(ref_static)
    for ent in ("/blockrun/diagram", "/blockrun/meta", "/blockrun/graph"):
        strip = lambda cols: {k: v for k, v in cols.items() if not k.startswith("rerun.controls.")}  # noqa: E731
        assert strip(static[ent]) == strip(ref_static[ent]), ent  # (row ids are random)
    (views, kinds), (ref_views, ref_kinds) = blueprint_of(rec.path), blueprint_of(ref_rec.path)
    assert views == ref_views and sorted(kinds) == sorted(ref_kinds)  # (the chunks' order is free)


def test_background_setup_runs_inline_under_the_python_backend(tmp_path):
    system = load(oscillator())
    rec = make_recorder(system, tmp_path, background=True)
    comp = compile_system(system)
    rec.begin(comp, [np.zeros((len(range(comp.N // comp.L + 1)),) + r.shape) for r in comp.records])
    assert rec._setup is None and rec._rec is not None  # set up at once: the loop holds the GIL
    rec.close()


def test_nested_subsystem_paths(tmp_path):
    main_file = write_nested(tmp_path / "src")
    system, comp, recorder, res = record(main_file, tmp_path / "out")
    assert recorder.error is None
    series, _, _ = read_back(recorder.path)
    # ctrl.inner.g.y is the subsystem's output ctrl.u: recorded under that public name
    want = {"/v/y", "/x/y", "/ctrl/kp/y", "/ctrl/kd/y", "/ctrl/s/y", "/ctrl/u"}
    assert set(series) == want
    steps, _, vals = series["/ctrl/u"]
    assert np.array_equal(bits(vals[:, 0]), bits(res["ctrl.inner.g.y"][steps, 0]))


def test_diverged_run_records_the_valid_rows_only(tmp_path):
    d = oscillator(t_end=2.0, dt=1e-3, recording={"rate_hz": "full"})
    d["blocks"]["g"]["params"]["k"] = 1e6  # x'' = 1e6 x + ...: overflows within the run
    d["blocks"]["g"]["type"] = "gain"
    d["blocks"]["s2"] = {"type": "product"}
    d["connections"] = [c for c in d["connections"] if c["to"] != "x.u"] + [
        {"from": "s2.y", "to": "x.u"},
        {"from": "v.y", "to": "s2.u1"},
        {"from": "x.y", "to": "s2.u2"},
    ]
    system, comp, recorder, res = record(d, tmp_path)
    assert res.status == "diverged" and recorder.error is None
    series, static, _ = read_back(recorder.path)
    steps, _, vals = series["/x/y"]
    assert len(steps) == len(res.t) and np.all(np.isfinite(vals))
    run_doc = json.loads(static["/blockrun/run"]["TextDocument:text"][-1][-1])
    assert run_doc["status"] == "diverged" and run_doc["rows"] == len(res.t)
    assert rrd_verify(recorder.path).returncode == 0


@register("_test_interrupt_after")
class _InterruptAfter(Block):
    """y = t; raises KeyboardInterrupt (a Ctrl-C) from t >= t_stop on."""

    class Params(BlockParams):
        t_stop: float = param(0.5, "s", "when to interrupt")

    outputs = (Port("y"),)

    def output(self, t, x, u, p):
        if t >= p.t_stop:
            raise KeyboardInterrupt
        return (t,)


def test_interrupted_run_records_what_was_kept(tmp_path):
    d = oscillator(t_end=20.0, recording={"rate_hz": "full", "chunk_rows": 1000})
    d["blocks"]["stop"] = {"type": "_test_interrupt_after", "params": {"t_stop": 7.3}}
    system, comp, recorder, res = record(d, tmp_path)
    assert res.status == "interrupted" and recorder.error is None
    assert 0 < len(res.t) < comp.N
    series, static, _ = read_back(recorder.path)
    for name, arr in res.signals.items():
        steps, _, vals = series[expected_entity(name)]
        np.testing.assert_array_equal(steps, np.arange(len(res.t)))
        assert np.array_equal(bits(vals), bits(arr[:, 0].reshape(len(res.t), -1))), name
    assert json.loads(static["/blockrun/run"]["TextDocument:text"][-1][-1])["status"] == "interrupted"
    assert rrd_verify(recorder.path).returncode == 0


def test_log_every_and_rate_together(tmp_path):
    # results keep every 4th step (2 ms rows); 200 Hz asks for one row in 5 ms: every 3rd row (6 ms)
    d = oscillator(t_end=1.0, dt=5e-4, recording={"rate_hz": 200})
    d["sim"]["log_every"] = 4
    system, comp, recorder, res = record(d, tmp_path)
    assert recorder.stride == 3
    series, _, _ = read_back(recorder.path)
    rows = np.arange(0, len(res.t), 3)
    steps, ns, vals = series["/x/y"]
    np.testing.assert_array_equal(steps, rows * 4)
    np.testing.assert_array_equal(ns, np.rint(res.t[rows] * 1e9).astype(np.int64))
    assert np.array_equal(bits(vals[:, 0]), bits(res["x.y"][rows, 0]))


def test_selection_and_views_by_subsystem_port_names(tmp_path):
    main_file = write_nested(tmp_path / "src")
    text = main_file.read_text().replace(
        "recording: {rate_hz: full}",
        "recording: {signals: [ctrl.u, x.*]}\nviews:\n  - {name: force, signals: [ctrl.u]}",
    )
    main_file.write_text(text)
    system, comp, recorder, res = record(main_file, tmp_path / "out")
    series, _, _ = read_back(recorder.path)
    assert set(series) == {"/ctrl/u", "/x/y"}  # ctrl.u, the public name of ctrl.inner.g.y
    views, _ = blueprint_of(recorder.path)
    assert views["force"][1] == ["/ctrl/u"]


# ---------------------------------------------------------------------------------------------
# The file itself: rerun's verifier, blueprint
# ---------------------------------------------------------------------------------------------


def rrd_verify(path):
    return subprocess.run(
        [rerun_binary(), "rrd", "verify", str(path)], capture_output=True, text=True, timeout=60
    )


def test_rrd_verify_passes(tmp_path):
    main_file = write_nested(tmp_path / "src")
    _, _, recorder, _ = record(main_file, tmp_path / "out")
    p = rrd_verify(recorder.path)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "verified without error" in (p.stdout + p.stderr)


def test_default_blueprint_one_panel_per_block(tmp_path):
    system, comp, recorder, res = record(oscillator(), tmp_path)
    views, kinds = blueprint_of(recorder.path)
    ts = {n: q for n, (cls, q) in views.items() if cls == "TimeSeries"}
    assert set(ts) == {"src", "v", "x", "g", "s", "m"}
    for blk, q in ts.items():
        assert sorted(q) == sorted(expected_entity(n) for n in res.signals if n.startswith(blk + "."))
    assert any(cls == "TextDocument" for cls, _ in views.values())  # the diagram's YAML
    assert kind_names(kinds) >= {"Grid", "Tabs"}


def test_the_recording_holds_the_diagram_as_a_graph(tmp_path):
    """The run's .rrd carries the block diagram (GraphNodes/GraphEdges) and a Graph view for it."""
    system, comp, recorder, res = record(oscillator(), tmp_path)
    cols = {}
    for ch in RrdReader(str(recorder.path)).stream():
        if str(ch.entity_path) == "/blockrun/graph":
            rb = ch.to_record_batch()
            cols.update({n: rb.column(n).to_pylist()[0] for n in rb.schema.names})
    assert sorted(cols["GraphNodes:node_ids"]) == sorted(system.blocks)
    pairs = {(e["first"], e["second"]) for e in cols["GraphEdges:edges"]}
    assert pairs == {(c.src_block, c.dst_block) for c in system.connections}
    views, _ = blueprint_of(recorder.path)
    assert any(cls == "Graph" for cls, _ in views.values())


def test_views_become_the_blueprint(tmp_path):
    d = oscillator(
        views=[
            {"name": "position", "signals": ["x.y", "v.*"]},
            {"name": "forcing", "signals": ["src.y", "g.y"]},
        ]
    )
    system, comp, recorder, res = record(d, tmp_path)
    views, kinds = blueprint_of(recorder.path)
    ts = {n: q for n, (cls, q) in views.items() if cls == "TimeSeries"}
    assert ts == {"position": ts["position"], "forcing": ts["forcing"]}
    assert sorted(ts["position"]) == ["/v/y", "/x/y"]
    assert sorted(ts["forcing"]) == ["/g/y", "/src/y"]
    assert "Vertical" in kind_names(kinds)  # stacked rows, like a figure
    # colours follow the order of each view's patterns (matplotlib's tab10, as in the PNG plots)
    _, static, _ = read_back(recorder.path)
    rgba = lambda c: ((c >> 24) & 255, (c >> 16) & 255, (c >> 8) & 255)  # noqa: E731
    tab10 = [(31, 119, 180), (255, 127, 14)]
    assert [rgba(static[e]["SeriesLines:colors"][-1][0]) for e in ("/x/y", "/v/y")] == tab10
    assert [rgba(static[e]["SeriesLines:colors"][-1][0]) for e in ("/src/y", "/g/y")] == tab10


def test_series_styling_names_units_colors(tmp_path):
    system, comp, recorder, res = record(oscillator(), tmp_path)
    _, static, _ = read_back(recorder.path)
    assert static["/x/y"]["SeriesLines:names"][-1] == ["x.y"]
    assert static["/m/y"]["SeriesLines:names"][-1] == ["m.y[0]", "m.y[1]"]
    c = static["/m/y"]["SeriesLines:colors"][-1]
    assert len(c) == 2 and c[0] != c[1]


# ---------------------------------------------------------------------------------------------
# Self-describing: YAML, parameters, seed, version; a run reproduced from the file alone
# ---------------------------------------------------------------------------------------------


NOISY = """\
name: noisy
sim: {t_end: 0.5, dt: 0.001, seed: 3}
blocks:
  src: {type: sine, params: {amplitude: 2.0, frequency_hz: 1.5}}
  acc: {type: accelerometer, params: {std: 0.3}}           # its noise follows sim.seed
  acc2: {type: accelerometer, params: {std: 0.1, seed: 42}}
  ctrl: {type: subsystem, file: sub/pd.yaml}
  v: {type: integrator}
  x: {type: integrator, params: {x0: 1.0}}
  s: {type: sum, params: {signs: "++"}}
connections:
  - {from: src.y, to: acc.a}
  - {from: acc.m, to: s.u1}
  - {from: ctrl.u, to: s.u2}
  - {from: s.y, to: v.u}
  - {from: v.y, to: x.u}
  - {from: x.y, to: ctrl.x}
  - {from: v.y, to: ctrl.v}
  - {from: x.y, to: acc2.a}
"""


def write_noisy(tmp: Path) -> Path:
    """Noise from the run seed and from a block's own seed, inside a diagram with subsystems."""
    write_nested(tmp)  # for sub/pd.yaml and sub/inner.yaml
    p = tmp / "noisy.yaml"
    p.write_text(NOISY)
    return p


def test_metadata_stored(tmp_path):
    src = write_noisy(tmp_path / "src")
    system, comp, recorder, res = record(src, tmp_path / "out", sets={"ctrl.kp.k": 6.0}, t_end=0.4)
    assert recorder.error is None
    _, static, _ = read_back(recorder.path)
    assert static["/blockrun/diagram"]["TextDocument:text"][-1][-1] == src.read_text()
    meta = json.loads(static["/blockrun/meta"]["TextDocument:text"][-1][-1])
    assert meta["blockrun_version"] == runner.__version__
    assert meta["seed"] == 3 and meta["variant_seeds"] == [3]
    assert meta["sim"]["t_end"] == 0.4
    assert meta["params"]["ctrl.kp"] == [{"k": 6.0}]
    assert meta["params"]["acc2"] == [{"std": 0.1, "bias": 0.0, "seed": 42}]
    assert meta["params"]["ctrl.kd"] == [system.block_params["ctrl.kd"][0].model_dump(mode="json")]
    assert set(meta["sources"]) == set(system.sources)  # the main file and both subsystem files
    for label, text in meta["sources"].items():
        assert text == system.sources[label]
    assert any(t == (tmp_path / "src" / "sub" / "inner.yaml").read_text() for t in meta["sources"].values())
    assert static["/__properties/blockrun"]["version"][-1] == [runner.__version__]


def test_run_reproduced_from_the_file_alone(tmp_path):
    src = write_noisy(tmp_path / "src")
    # overrides that are not in the YAML: they must come back from the recording
    system, comp, recorder, res = record(
        src, tmp_path / "out", sets={"ctrl.kp.k": 6.0, "acc.std": 0.2}, t_end=0.4, seed=9
    )
    assert recorder.error is None and recorder.stride == 2
    moved = tmp_path / "elsewhere" / "copy.rrd"
    moved.parent.mkdir()
    shutil.copy(recorder.path, moved)
    shutil.rmtree(tmp_path / "src")
    shutil.rmtree(tmp_path / "out")

    system2 = load_recorded(moved)
    res2 = run(compile_system(system2))
    series, _, _ = read_back(moved)
    assert set(series) == {expected_entity(n) for n in res2.signals}
    for name, arr in res2.signals.items():
        steps, _, vals = series[expected_entity(name)]
        assert np.array_equal(bits(vals[:, 0]), bits(arr[steps, 0])), name
    # and the noise did depend on the run seed: another seed gives other values
    res3 = run(compile_system(load_recorded(moved, workdir=tmp_path / "w3")))
    assert np.array_equal(res3["acc.m"], res2["acc.m"])
    other = load(
        str(next((tmp_path / "w3").rglob("noisy.yaml"))),
        seed=10,
        sets={"ctrl.kp.k": 6.0, "acc.std": 0.2},
        t_end=0.4,
    )
    assert not np.array_equal(run(compile_system(other))["acc.m"], res2["acc.m"])


def test_read_recording_helper(tmp_path):
    system, comp, recorder, res = record(oscillator(recording={"rate_hz": 250}), tmp_path)
    r = read_recording(recorder.path)
    steps, vals = r.signal("m.y")
    np.testing.assert_array_equal(steps, np.arange(0, len(res.t), 4))
    assert np.array_equal(bits(vals), bits(res["m.y"][steps, 0]))
    assert r.run["status"] == "ok" and r.meta["name"] == "osc"


# ---------------------------------------------------------------------------------------------
# Batches
# ---------------------------------------------------------------------------------------------


def swept(n, **rec):
    d = oscillator(t_end=0.5, sweep={"params": {"g.k": [-1.0 - i for i in range(n)]}})
    if rec:
        d["recording"] = rec
    return d


def test_pick_variants():
    assert pick_variants(1, RecordingConfig()) == [0]
    assert pick_variants(5, RecordingConfig()) == [0, 1, 2, 3, 4]
    # 12 variants, 8 kept: evenly spread with both ends: round(11 k / 7)
    assert pick_variants(12, RecordingConfig()) == [0, 2, 3, 5, 6, 8, 9, 11]
    assert pick_variants(12, RecordingConfig(variants="all")) == list(range(12))
    assert pick_variants(12, RecordingConfig(variants=[7, 3, 3])) == [3, 7]
    assert pick_variants(100, RecordingConfig(max_variants=3)) == [0, 50, 99]


def test_batch_variants_under_their_own_subtree(tmp_path):
    system, comp, recorder, res = record(swept(12, rate_hz="full"), tmp_path)
    assert recorder.error is None and res.batch == 12
    series, static, _ = read_back(recorder.path)
    kept = [0, 2, 3, 5, 6, 8, 9, 11]
    assert set(series) == {expected_entity(n, f"/v{v:02d}") for n in res.signals for v in kept}
    for v in kept:
        for name, arr in res.signals.items():
            steps, _, vals = series[expected_entity(name, f"/v{v:02d}")]
            np.testing.assert_array_equal(steps, np.arange(len(res.t)))
            assert np.array_equal(bits(vals), bits(arr[:, v].reshape(len(res.t), -1))), (name, v)
    meta = json.loads(static["/blockrun/meta"]["TextDocument:text"][-1][-1])
    assert meta["recorded_variants"] == kept and len(meta["variants"]) == 12
    assert [p["k"] for p in meta["params"]["g"]] == [-1.0 - i for i in range(12)]
    assert "v11" in static["/blockrun/variants"]["TextDocument:text"][-1][-1]
    # default panels overlay the variants of one block
    views, _ = blueprint_of(recorder.path)
    assert sorted(views["x"][1]) == sorted(f"/v{v:02d}/x/y" for v in kept)


def test_batch_selection_and_signals(tmp_path):
    system, comp, recorder, res = record(swept(4, variants=[1, 3], signals=["x.*", "m.y"]), tmp_path)
    series, _, _ = read_back(recorder.path)
    assert set(series) == {"/v1/x/y", "/v3/x/y", "/v1/m/y", "/v3/m/y"}
    steps, _, vals = series["/v3/m/y"]
    assert np.array_equal(bits(vals), bits(res["m.y"][steps, 3]))


def test_reproduce_a_batch(tmp_path):
    system, comp, recorder, res = record(swept(3), tmp_path)
    res2 = run(compile_system(load_recorded(recorder.path)))
    for name in res.signals:
        assert np.array_equal(res2[name], res[name])


# ---------------------------------------------------------------------------------------------
# The recording: section is validated at load
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "section, path, words",
    [
        ("{rate_hz: -5}", "recording.rate_hz", "positive"),
        ("{rate_hz: fast}", "recording.rate_hz", "full"),
        ("{rate: 100}", "recording.rate", "rate_hz"),
        ("{signals: [car.*]}", "recording.signals[0]", "matches no signal"),
        ("{signals: [x.yy]}", "recording.signals[0]", "x.y"),
        ("{variants: [0, 4]}", "recording.variants[1]", "0..0"),
        ("{max_variants: 0}", "recording.max_variants", "greater than"),
    ],
)
def test_bad_recording_section(section, path, words):
    text = yaml.safe_dump(oscillator(), sort_keys=False) + f"recording: {section}\n"
    with pytest.raises(DiagramError) as ei:
        load(text)
    e = ei.value
    assert e.path == path and words in str(e)
    assert e.line == text.splitlines().index(f"recording: {section}") + 1


def test_bad_view_pattern():
    text = yaml.safe_dump(oscillator(views=[{"name": "a", "signals": ["x.y", "car.zs"]}]), sort_keys=False)
    with pytest.raises(DiagramError) as ei:
        load(text)
    assert ei.value.path == "views[0].signals[1]" and "car.zs" in str(ei.value)


# ---------------------------------------------------------------------------------------------
# Failures cost nothing else; a disabled recorder writes nothing
# ---------------------------------------------------------------------------------------------


def write_osc(tmp: Path) -> Path:
    p = tmp / "osc.yaml"
    tmp.mkdir(parents=True, exist_ok=True)
    p.write_text(yaml.safe_dump(oscillator(), sort_keys=False))
    return p


def test_folder_in_the_way_of_the_file(tmp_path, capsys):
    out = tmp_path / "out"
    (out / "osc.rrd").mkdir(parents=True)
    rc = main([str(write_osc(tmp_path)), "--out", str(out), "--no-plots"])
    text = capsys.readouterr().out
    assert rc == 0
    z = np.load(out / "results.npz")  # the results are saved all the same
    ref = run(compile_system(load(oscillator())))
    np.testing.assert_array_equal(z["x.y"], ref["x.y"])
    assert "recording not written" in text and "osc.rrd" in text and "Is a directory" in text
    assert "recording: " not in text


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs /dev/full (Linux) to fake a full disk")
def test_a_symlink_to_a_device_is_replaced_not_written_through(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    os.symlink("/dev/full", out / "osc.rrd")
    rc = main([str(write_osc(tmp_path)), "--out", str(out), "--no-plots"])
    text = capsys.readouterr().out
    assert rc == 0 and (out / "results.npz").is_file()
    # every file is written under a temporary name and renamed into place (issue 9): a symlink at
    # the final name is replaced, never written through (the full disk itself: the tmpfs tests)
    assert (out / "osc.rrd").is_file() and not (out / "osc.rrd").is_symlink()
    assert (out / "osc.rrd").stat().st_size > 0 and "recording: " in text


def _mount_tiny_tmpfs(where: Path) -> bool:
    where.mkdir()
    if os.geteuid() != 0 or not shutil.which("mount"):
        return False
    p = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=512k", "tmpfs", str(where)], capture_output=True)
    return p.returncode == 0


def test_disk_fills_during_the_run(tmp_path):
    """The file grows past a 512 kB filesystem mid-run: the run finishes, the error says why."""
    small = tmp_path / "small"
    if not _mount_tiny_tmpfs(small):
        pytest.skip("cannot mount a small tmpfs here (needs root and mount rights) to fill a disk mid-run")
    try:
        system = load(oscillator(t_end=20.0, recording={"rate_hz": "full", "chunk_rows": 1000}))
        comp = compile_system(system)
        recorder = make_recorder(system, small)
        res = run(comp, recorder=recorder)
        ref = run(compile_system(system))
        assert res.status == "ok"
        np.testing.assert_array_equal(res["x.y"], ref["x.y"])
        assert recorder.error is not None and "No space left on device" in recorder.error
        assert "partial file removed" in recorder.error and not (small / "osc.rrd").exists()
    finally:
        subprocess.run(["umount", str(small)], capture_output=True)


def test_errors_never_raise_out_of_the_recorder(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    system = load(oscillator())
    recorder = make_recorder(system, blocker / "out")  # the folder cannot be created
    res = run(compile_system(system), recorder=recorder)
    assert res.status == "ok"
    assert "cannot create the folder" in recorder.error


def test_disabled_recorder_writes_nothing(tmp_path):
    system = load(oscillator(recording={"enabled": False}))
    recorder = make_recorder(system, tmp_path / "out")
    assert isinstance(recorder, NullRecorder)
    res = run(compile_system(system), recorder=recorder)
    assert res.status == "ok" and recorder.path is None and recorder.error is None
    assert not (tmp_path / "out").exists() and list(tmp_path.iterdir()) == []
    # the CLI's --no-rerun: results, no .rrd
    rc = main(
        [str(write_osc(tmp_path / "d")), "--out", str(tmp_path / "o2"), "--no-rerun", "--no-plots", "-q"]
    )
    assert rc == 0 and not list((tmp_path / "o2").glob("*.rrd"))


def test_off_imports_no_rerun():
    code = textwrap.dedent("""\
        import sys
        from runner.api import load
        from runner.recording import make_recorder
        s = load({"name": "a", "blocks": {"c": {"type": "constant"}}})
        r = make_recorder(s, "/nonexistent/never", mode="off")
        r.begin(None, []); r.write(0, 1); r.end(None, 1)
        print("rerun" in sys.modules)
        """)
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == "False"


# ---------------------------------------------------------------------------------------------
# The CLI: file by default, spawn, serve on 127.0.0.1
# ---------------------------------------------------------------------------------------------


def test_cli_default_saves_a_file(tmp_path, capsys, monkeypatch):
    out = tmp_path / "out"
    started = []
    monkeypatch.setattr(subprocess, "Popen", lambda *a, **k: started.append(a))
    rc = main([str(write_osc(tmp_path)), "--out", str(out), "--no-plots"])
    monkeypatch.undo()
    text = capsys.readouterr().out
    assert rc == 0 and started == []  # no viewer, no server: nothing started, nothing listens
    assert (out / "osc.rrd").is_file() and f"recording: {out / 'osc.rrd'}" in text
    assert "web viewer" not in text
    assert rrd_verify(out / "osc.rrd").returncode == 0


def test_spawn_without_a_display_still_saves(tmp_path, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    if not sys.platform.startswith("linux"):
        pytest.skip("the display check is for Linux")
    system, comp, recorder, res = record(oscillator(), tmp_path, mode="spawn")
    assert recorder.error is None and recorder.path.is_file()
    assert any("no display" in w for w in recorder.warnings)
    assert rrd_verify(recorder.path).returncode == 0


def _listening(port: int) -> list[str]:
    """Local addresses listening on ``port`` (from /proc/net/tcp and tcp6)."""
    found = []
    for f in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            rows = Path(f).read_text().splitlines()[1:]
        except OSError:
            continue
        for row in rows:
            cols = row.split()
            addr, p = cols[1].rsplit(":", 1)
            if int(p, 16) == port and cols[3] == "0A":  # LISTEN
                found.append(addr)
    return found


@pytest.mark.skipif(not Path("/proc/net/tcp").exists(), reason="reads listening sockets from /proc")
def test_serve_binds_loopback_only(tmp_path):
    system, comp, recorder, res = record(oscillator(), tmp_path, mode="serve")
    try:
        assert recorder.error is None and recorder.warnings == []
        addr = recorder.address
        assert addr.startswith("http://127.0.0.1:") and "url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A" in addr
        web_port = int(addr.split(":")[2].split("/")[0])
        grpc_port = int(addr.rsplit("%3A", 1)[1].split("%2F")[0])
        for port in (web_port, grpc_port):
            assert _listening(port) == ["0100007F"], port  # 127.0.0.1 only, no 0.0.0.0 / ::
        page = urllib.request.urlopen(f"http://127.0.0.1:{web_port}/", timeout=10).read().decode()
        assert "rerun" in page.lower()
        assert recorder.path.is_file() and rrd_verify(recorder.path).returncode == 0
    finally:
        proc = recorder._proc.popen if recorder._proc else None
        recorder.close()
    assert proc is None or proc.poll() is not None


@pytest.fixture()
def xvfb():
    """A virtual X display (Debian's xvfb; the native viewer renders with mesa's llvmpipe)."""
    exe = shutil.which("Xvfb")
    if exe is None:
        pytest.skip("no Xvfb here (apt-get install xvfb mesa-vulkan-drivers) for the native viewer")
    proc = subprocess.Popen(
        [exe, "-displayfd", "1", "-screen", "0", "1280x800x24", "-nolisten", "tcp"],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    try:
        display = proc.stdout.readline().strip()
        if not display:
            pytest.skip("Xvfb did not start")
        yield f":{display}"
    finally:
        proc.terminate()
        proc.wait(timeout=10)


def test_spawn_streams_to_a_native_viewer(tmp_path, monkeypatch, xvfb):
    monkeypatch.setenv("DISPLAY", xvfb)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    system, comp, recorder, res = record(oscillator(), tmp_path, mode="spawn")
    viewer = recorder._proc.popen if recorder._proc else None
    try:
        assert recorder.error is None and recorder.warnings == [], recorder.warnings
        assert viewer is not None and viewer.poll() is None  # it outlives the run
        port = recorder._proc.ports[0]
        if Path("/proc/net/tcp").exists():
            assert _listening(port) == ["0100007F"]  # 127.0.0.1 only
        assert recorder.address is None
        recorder.wait()  # returns at once: the viewer is the user's window
        recorder.close()
        assert viewer.poll() is None
        assert rrd_verify(recorder.path).returncode == 0
    finally:
        if viewer is not None and viewer.poll() is None:
            viewer.terminate()
            viewer.wait(timeout=10)


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs /dev/full (Linux) to fake a full disk")
def test_serve_with_an_unwritable_file_stops_its_server(tmp_path, monkeypatch):
    started = []
    real_popen = subprocess.Popen
    monkeypatch.setattr(
        subprocess, "Popen", lambda *a, **k: started.append(real_popen(*a, **k)) or started[-1]
    )
    os.symlink("/dev/full", tmp_path / "osc.rrd")  # the server starts, then the file fails
    system, comp, recorder, res = record(oscillator(), tmp_path, mode="serve")
    assert res.status == "ok" and "No space left on device" in recorder.error
    assert len(started) == 1 and started[0].poll() is not None  # no empty viewer left running
    assert recorder.address is None and recorder._proc is None
