"""A recording says which run it is: its name (the diagram and what the run changed), its
application id (one per diagram), and as recording properties the ``--set`` values, every
recorded variant's parameters, the seed and the run's status. Each is read back with rerun's
``RrdReader`` and checked against the run's inputs (the command line given here, the diagram
file read with yaml) and its results.npz."""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from runner.cli import main

ROOT = Path(__file__).resolve().parents[1]
MSD = ROOT / "diagrams" / "examples" / "msd.yaml"

BLOWUP = """\
name: blow_up
sim: {t_end: 2.0, dt: 0.001}
blocks:
  x: {type: integrator, params: {x0: 1.0}}
  g: {type: gain, params: {k: 1000.0}}
connections:
  - {from: x.y, to: g.u}
  - {from: g.y, to: x.u}
"""


def run(tmp: Path, diagram: Path, *args) -> tuple[int, Path]:
    out = tmp / f"out{len(list(tmp.glob('out*')))}"
    argv = [str(diagram), "--out", str(out), "--backend", "python", "--no-plots", "-q", *map(str, args)]
    with contextlib.redirect_stdout(io.StringIO()):  # stderr stays: capfd reads rerun's warnings
        code = main(argv)
    return code, out


def identity(rrd: Path) -> tuple[str, str, dict[str, dict]]:
    """(application id, recording name, property -> {field: values}) as rerun reads the file."""
    from rerun.chunk import RrdReader

    reader = RrdReader(str(rrd))
    (store,) = reader.recordings()
    props: dict[str, dict] = {}
    for ch in reader.stream():
        ent = str(ch.entity_path)
        if ent == "/__properties" or ent.startswith("/__properties/"):
            row = ch.to_record_batch().to_pylist()[-1]
            key = ent.removeprefix("/__properties").lstrip("/") or ""
            props.setdefault(key, {}).update({k: v for k, v in row.items() if not k.startswith("rerun.")})
    name = props.get("", {}).get("RecordingInfo:name", [None])[0]
    return store.application_id, name, props


def msd_seed() -> int:
    return int(yaml.safe_load(MSD.read_text())["sim"]["seed"])


def npz_status(out: Path) -> str:
    with np.load(out / "results.npz") as z:
        return json.loads(str(z["__info__"]))["status"]


def test_default_run_is_plain_name_per_diagram_app_id(tmp_path, capfd):
    code, out = run(tmp_path, MSD)  # the diagram as it is (10 s of simulated time)
    assert code == 0
    app, name, props = identity(out / "msd.rrd")
    assert name == "msd"
    assert app == "blockrun-msd"
    assert "Application ID requires migration" not in capfd.readouterr().err  # rerun's own stderr
    assert props["blockrun"]["diagram"] == ["msd"] and props["blockrun"]["seed"] == [msd_seed()]
    assert props["blockrun"]["batch"] == [1]
    assert "overrides" not in props and "params" not in props and "variants" not in props
    assert props["run"]["status"] == [npz_status(out)] == ["ok"]
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["status"] == "ok"


def test_overrides_and_seed_are_in_the_name_and_the_properties(tmp_path):
    code, out = run(tmp_path, MSD, "--t-end", "0.1", "--set", "k.k=20", "--set", "c.k=1.5", "--seed", "3")
    assert code == 0
    app, name, props = identity(out / "msd.rrd")
    assert name == "msd k.k=20 c.k=1.5 seed 3 t_end 0.1"
    assert app == "blockrun-msd"
    assert props["overrides"] == {"k.k": [20.0], "c.k": [1.5]}
    assert props["params"] == {"k.k": [20.0], "c.k": [1.5]}
    assert props["blockrun"]["seed"] == [3] and props["blockrun"]["name"] == [name]
    # the run's own record of its inputs agrees
    with np.load(out / "results.npz") as z:
        info = json.loads(str(z["__info__"]))
        assert info["meta"]["overrides"] == {"k.k": 20, "c.k": 1.5}
        assert info["seeds"] == [3]


def test_a_seed_alone(tmp_path):
    diagram = tmp_path / "msd.yaml"
    diagram.write_text(MSD.read_text().replace("t_end: 10.0", "t_end: 0.1"))
    _, out = run(tmp_path, diagram, "--seed", str(msd_seed() + 2))
    assert identity(out / "msd.rrd")[1] == f"msd seed {msd_seed() + 2}"
    _, out = run(tmp_path, diagram, "--seed", str(msd_seed()))  # the diagram's own seed: nothing changed
    assert identity(out / "msd.rrd")[1] == "msd"


def test_a_sweep_records_each_variants_parameters(tmp_path):
    diagram = tmp_path / "msd.yaml"
    text = MSD.read_text().replace("t_end: 10.0", "t_end: 0.1")
    diagram.write_text(
        text + "sweep: {mode: grid, params: {k.k: [10, 20, 30, 40]}}\nrecording: {variants: [0, 2, 3]}\n"
    )
    code, out = run(tmp_path, diagram, "--set", "c.k=1.5")
    assert code == 0
    app, name, props = identity(out / "msd.rrd")
    assert name == "msd c.k=1.5" and app == "blockrun-msd"
    assert props["variants"]["index"] == [0, 2, 3]
    assert props["variants"]["label"] == ["k.k=10", "k.k=30", "k.k=40"]
    assert props["variants"]["seed"] == [msd_seed()] * 3
    assert props["params"] == {"c.k": [1.5] * 3, "k.k": [10.0, 30.0, 40.0]}
    assert props["overrides"] == {"c.k": [1.5]}
    assert props["blockrun"]["batch"] == [4]
    assert props["run"]["status"] == ["ok"] and props["run"]["variant_status"] == ["ok"] * 3


def test_a_diverged_run_says_so(tmp_path, capfd):
    diagram = tmp_path / "blowup.yaml"
    diagram.write_text(BLOWUP)
    code, out = run(tmp_path, diagram)
    assert code == 1  # exp(1000 t) overflows
    app, name, props = identity(out / "blow_up.rrd")
    assert npz_status(out) == "diverged"
    assert props["run"]["status"] == ["diverged"]
    with np.load(out / "results.npz") as z:
        assert props["run"]["message"] == [json.loads(str(z["__info__"]))["message"]]
    assert "became non-finite" in props["run"]["message"][0]
    assert app == "blockrun-blow_up" and name == "blow_up"
    assert "Application ID requires migration" not in capfd.readouterr().err


@pytest.mark.parametrize(
    "name, want",
    [
        ("fig9", "blockrun-fig9"),
        ("a b/c", "blockrun-a_b_c"),
        ("x-1_y", "blockrun-x-1_y"),
        ("é", "blockrun-_"),
    ],
)
def test_application_id(name, want):
    """rerun 0.41 takes letters, digits, - and _ in an application id (it warns and hashes
    others); a diagram name is letters, digits and underscores, but the id never depends on that."""
    from types import SimpleNamespace

    from runner.recording.writer import application_id

    assert application_id(SimpleNamespace(name=name)) == want
