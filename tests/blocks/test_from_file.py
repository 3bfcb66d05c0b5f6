"""from_file: interpolation against numpy and hand formulas, CSV and .npz, both backends, a sweep,
paths relative to the file that names them, and one clear error per bad file (also from the CLI)."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from runner.api import load, simulate
from runner.diagram import datafile
from runner.errors import DiagramError

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "diagrams" / "examples" / "from_file.yaml"

# irregular sample times starting after t = 0 and ending before t_end: both holds are exercised
TS = np.array([0.013, 0.05, 0.0731, 0.12, 0.2, 0.2004, 0.31, 0.4])
A = np.array([0.5, -1.25, 2.0, 2.0, 0.1, 3.3, -0.7, 1.0])
B = np.array([10.0, 11.0, 9.5, 8.0, 8.5, 9.0, 12.0, 7.25])


def write_csv(path: Path, cols: dict[str, np.ndarray]) -> Path:
    names = list(cols)
    rows = [",".join(names)] + [
        ",".join(repr(float(cols[n][i])) for n in names) for i in range(len(cols[names[0]]))
    ]
    path.write_text("\n".join(rows) + "\n", encoding="utf-8")
    return path


def data_files(folder: Path) -> dict[str, Path]:
    folder.mkdir(parents=True, exist_ok=True)
    csv = write_csv(folder / "ab.csv", {"t": TS, "a": A, "b": B})
    npz = folder / "ab.npz"
    np.savez(npz, time=TS, a=A, b=B)
    return {"csv": csv, "npz": npz}


def diagram(blocks: dict, connections=(), t_end=0.45, dt=1e-3, **extra) -> dict:
    return {
        "name": "from_file_test",
        "sim": {"t_end": t_end, "dt": dt, "solver": "rk4", "seed": 1},
        "blocks": blocks,
        "connections": list(connections),
        **extra,
    }


def source(path: Path, **params) -> dict:
    p = {"file": str(path), "columns": ["a", "b"]}
    if path.suffix == ".npz":
        p["time_column"] = "time"
    return {"type": "from_file", "params": {**p, **params}}


def hand_zoh(ts, ys, t):
    """The last sample at or before each t (the first one before the data), by a plain loop."""
    out = []
    for tt in t:
        k = 0
        for i, ti in enumerate(ts):
            if ti <= tt:
                k = i
        out.append(ys[k])
    return np.array(out)


# -- interpolation -------------------------------------------------------------------------------


@pytest.mark.parametrize("kind", ["csv", "npz"])
def test_linear_interpolation_is_numpys_and_holds_outside(tmp_path, kind):
    f = data_files(tmp_path)[kind]
    res = simulate(diagram({"src": source(f)}), backend="python")
    assert res.ok, res.message
    t = res.t
    assert t[0] < TS[0] and t[-1] > TS[-1]  # before and after the data
    for col, ys in (("a", A), ("b", B)):
        want = np.interp(t, TS, ys)  # numpy also holds the end values outside
        np.testing.assert_allclose(res[f"src.{col}"][:, 0], want, rtol=0, atol=1e-12 * np.max(np.abs(ys)))
    at = [int(np.argmin(np.abs(t - 0.2)))]
    assert res["src.a"][at[0], 0] == A[4]  # exactly a sample on a sample time


@pytest.mark.parametrize("kind", ["csv", "npz"])
def test_zoh_holds_the_last_sample_at_or_before_t(tmp_path, kind):
    f = data_files(tmp_path)[kind]
    res = simulate(diagram({"src": source(f, interpolation="zoh")}), backend="python")
    assert res.ok, res.message
    np.testing.assert_array_equal(res["src.a"][:, 0], hand_zoh(TS, A, res.t))
    np.testing.assert_array_equal(res["src.b"][:, 0], hand_zoh(TS, B, res.t))


def test_rk4_integrates_the_linear_interpolant_exactly(tmp_path):
    """Knots on the step grid: each step sees a linear function, which RK4 integrates exactly, so
    the integral is the trapezoid rule on the samples (an answer independent of the block)."""
    ts = np.array([0.0, 0.1, 0.25, 0.3, 0.5])
    ys = np.array([1.0, -2.0, 0.5, 4.0, 4.0])
    f = write_csv(tmp_path / "knots.csv", {"t": ts, "y": ys})
    d = diagram(
        {
            "src": {"type": "from_file", "params": {"file": str(f), "columns": ["y"]}},
            "i": {"type": "integrator"},
        },
        [{"from": "src.y", "to": "i.u"}],
        t_end=0.5,
        dt=0.01,
    )
    res = simulate(d, backend="python")
    trapezoid = np.concatenate([[0.0], np.cumsum(np.diff(ts) * (ys[1:] + ys[:-1]) / 2)])
    rows = [int(round(x / 0.01)) for x in ts]
    np.testing.assert_allclose(res["i.y"][rows, 0], trapezoid, rtol=0, atol=1e-12)


def test_a_sampled_read_is_held_through_each_step(tmp_path):
    """sample_time: the file read at each hit and held, also for the solver stages in between:
    an integrator of a zoh read once per 0.05 s period gets sum(y(t_hit) * 0.05)."""
    f = data_files(tmp_path)["csv"]
    d = diagram(
        {"src": source(f, columns=["a"], sample_time=0.05), "i": {"type": "integrator"}},
        [{"from": "src.a", "to": "i.u"}],
        t_end=0.4,
        dt=0.01,
    )
    res = simulate(d, backend="python")
    hits = np.arange(9) * 0.05  # 0, 0.05, ..., 0.4
    held = np.interp(hits, TS, A)  # linear interpolation at each hit time
    np.testing.assert_allclose(res["i.y"][-1, 0], np.sum(held[:8] * 0.05), rtol=1e-12)
    rows = np.arange(41)  # steps of 0.01 s: five per period
    np.testing.assert_allclose(res["src.a"][:, 0], held[rows // 5], rtol=0, atol=1e-12 * np.max(np.abs(A)))


# -- both backends and a batch -------------------------------------------------------------------


def test_both_backends_agree_on_every_mode(tmp_path):
    """Every mode in one diagram, compiled once by numba: the same numbers as the Python backend."""
    f = data_files(tmp_path)
    blocks = {
        "lin": source(f["csv"]),
        "zoh": source(f["npz"], interpolation="zoh"),
        "step": source(f["npz"], columns=["b"], interpolation="zoh", sample_time=0.0),
        "per": source(f["csv"], columns=["a"], sample_time=0.02, units={"a": "m"}),
        "sum": {"type": "sum", "params": {"signs": "++++-"}},
        "i": {"type": "integrator"},
    }
    conns = [
        {"from": "lin.a", "to": "sum.u1"},
        {"from": "zoh.b", "to": "sum.u2"},
        {"from": "step.b", "to": "sum.u3"},
        {"from": "per.a", "to": "sum.u4"},
        {"from": "lin.b", "to": "sum.u5"},
        {"from": "sum.y", "to": "i.u"},
    ]
    d = diagram(blocks, conns)
    py = simulate(d, backend="python")
    nb = simulate(d, backend="numba")
    assert py.ok and nb.ok, (py.message, nb.message)
    np.testing.assert_array_equal(py["zoh.b"][:, 0], hand_zoh(TS, B, py.t))
    for name, a in py.signals.items():
        scale = float(np.max(np.abs(a))) or 1.0
        assert float(np.max(np.abs(a - nb[name]))) <= 1e-12 * scale, name


def test_a_sweep_of_another_block_sees_the_same_data_read_once(tmp_path, monkeypatch):
    f = data_files(tmp_path)["csv"]
    reads = []
    real = datafile._read_bytes
    monkeypatch.setattr(datafile, "_read_bytes", lambda *a, **k: reads.append(a[0]) or real(*a, **k))
    datafile._cache.clear()
    d = diagram(
        {"src": source(f, interpolation="zoh"), "g": {"type": "gain"}, "i": {"type": "integrator"}},
        [{"from": "src.a", "to": "g.u"}, {"from": "g.y", "to": "i.u"}],
        sweep={"mode": "grid", "params": {"g.k": [1.0, -2.0, 3.5]}},
    )
    swept = simulate(d, backend="python")
    assert len(reads) == 1, reads  # one read for the load and the three variants' prepare
    assert swept.ok and swept["i.y"].shape[1] == 3
    want = hand_zoh(TS, A, swept.t)
    for i, k in enumerate((1.0, -2.0, 3.5)):
        np.testing.assert_array_equal(swept["src.a"][:, i], want)
        np.testing.assert_allclose(swept["g.y"][:, i], k * want, rtol=1e-15)
        single = diagram(
            {
                "src": source(f, interpolation="zoh"),
                "g": {"type": "gain", "params": {"k": k}},
                "i": {"type": "integrator"},
            },
            [{"from": "src.a", "to": "g.u"}, {"from": "g.y", "to": "i.u"}],
        )
        np.testing.assert_allclose(
            swept["i.y"][:, i], simulate(single, backend="python")["i.y"][:, 0], rtol=1e-12
        )


def test_a_sweep_of_the_interpolation_runs_each_mode(tmp_path):
    f = data_files(tmp_path)["csv"]
    d = diagram(
        {"src": source(f)}, sweep={"mode": "grid", "params": {"src.interpolation": ["linear", "zoh"]}}
    )
    res = simulate(d, backend="python")
    np.testing.assert_allclose(res["src.a"][:, 0], np.interp(res.t, TS, A), atol=1e-12 * 3.3)
    np.testing.assert_array_equal(res["src.a"][:, 1], hand_zoh(TS, A, res.t))


# -- paths ---------------------------------------------------------------------------------------


def _write_yaml(path: Path, data: dict) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


def test_the_path_is_relative_to_the_file_that_names_it(tmp_path, monkeypatch):
    monkeypatch.chdir(ROOT)  # not the diagrams' folder
    data_files(tmp_path / "top" / "data")
    (tmp_path / "top" / "subs").mkdir()
    write_csv(tmp_path / "top" / "subs" / "own.csv", {"t": TS, "a": -A, "b": B})
    sub = {
        "name": "src_sub",
        "blocks": {"src": {"type": "from_file", "params": {"file": "own.csv", "columns": ["a"]}}},
        "connections": [],
        "outputs": {"a": "src.a"},
    }
    _write_yaml(tmp_path / "top" / "subs" / "src.yaml", sub)
    top = diagram(
        {
            "here": {"type": "from_file", "params": {"file": "data/ab.csv", "columns": ["a"]}},
            "own": {"type": "subsystem", "file": "subs/src.yaml"},  # its own file, beside it
            "over": {
                "type": "subsystem",
                "file": "subs/src.yaml",
                "params": {"src.file": "data/ab.npz", "src.time_column": "time"},
            },
        }
    )
    res = simulate(_write_yaml(tmp_path / "top" / "d.yaml", top), backend="python")
    assert res.ok, res.message
    want = np.interp(res.t, TS, A)
    np.testing.assert_allclose(res["here.a"][:, 0], want, atol=1e-12 * 3.3)
    np.testing.assert_allclose(res["own.a"][:, 0], -want, atol=1e-12 * 3.3)  # subs/own.csv
    np.testing.assert_allclose(res["over.a"][:, 0], want, atol=1e-12 * 3.3)  # the parent's data/ab.npz
    system = load(tmp_path / "top" / "d.yaml")
    assert system.block_params["own.src"][0].file == str((tmp_path / "top" / "subs" / "own.csv").resolve())


def test_a_swept_path_is_relative_to_the_diagram_and_a_set_one_to_the_current_folder(tmp_path, monkeypatch):
    (tmp_path / "d").mkdir()
    write_csv(tmp_path / "d" / "one.csv", {"t": TS, "a": A, "b": B})
    write_csv(tmp_path / "d" / "two.csv", {"t": TS, "a": 2 * A, "b": B})
    (tmp_path / "cwd").mkdir()
    write_csv(tmp_path / "cwd" / "three.csv", {"t": TS, "a": 3 * A, "b": B})
    monkeypatch.chdir(tmp_path / "cwd")
    d = diagram(
        {"src": {"type": "from_file", "params": {"file": "one.csv", "columns": ["a"]}}},
        sweep={"mode": "grid", "params": {"src.file": ["one.csv", "two.csv"]}},
    )
    res = simulate(_write_yaml(tmp_path / "d" / "d.yaml", d), backend="python")
    want = np.interp(res.t, TS, A)
    np.testing.assert_allclose(res["src.a"], np.column_stack([want, 2 * want]), atol=1e-12 * 6.6)
    d.pop("sweep")
    path = _write_yaml(tmp_path / "d" / "e.yaml", d)
    res = simulate(load(path, sets={"src.file": "three.csv"}), backend="python")
    np.testing.assert_allclose(res["src.a"][:, 0], 3 * want, atol=1e-12 * 9.9)
    with pytest.raises(DiagramError, match=r"cannot read data file 'one.csv'.*\(from --set src.file\)"):
        load(path, sets={"src.file": "one.csv"})  # not in the current folder


def test_a_symlink_is_followed_and_the_target_checked(tmp_path):
    f = data_files(tmp_path / "real")["csv"]
    (tmp_path / "link.csv").symlink_to(f)
    (tmp_path / "dirlink.csv").symlink_to(tmp_path / "real")
    system = load(_write_yaml(tmp_path / "d.yaml", diagram({"src": source(Path("link.csv"))})))
    assert system.block_params["src"][0].file == str(f.resolve())
    with pytest.raises(DiagramError, match="is a folder"):
        load(_write_yaml(tmp_path / "e.yaml", diagram({"src": source(Path("dirlink.csv"))})))


# -- bad files: one line from the CLI, exit 2 ----------------------------------------------------


def _bad_cases(folder: Path) -> dict[str, tuple[str, list[str], list[str]]]:
    """case -> (file as written, extra CLI arguments, what the message must say)."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "a_folder.csv").mkdir()
    (folder / "big.csv").write_text("t,a\n" + "0.0,1.0\n" * 200_000, encoding="utf-8")  # 1.5 MiB
    write_csv(folder / "cols.csv", {"t": TS, "x": A, "y": B})
    write_csv(
        folder / "repeat.csv", {"t": np.array([0.0, 0.1, 0.1, 0.2]), "a": np.zeros(4), "b": np.zeros(4)}
    )
    (folder / "text.csv").write_text("t,a,b\n0,1,2\n0.1,one,2\n", encoding="utf-8")
    return {
        "missing": ("nowhere.csv", [], ["cannot read data file 'nowhere.csv'", "No such file"]),
        "folder": ("a_folder.csv", [], ["data file 'a_folder.csv' is a folder"]),
        "too large": ("big.csv", ["--max-input", "1"], ["data file 'big.csv' is 1.", "limit of 1 MiB"]),
        "missing column": ("cols.csv", [], ["data file 'cols.csv' has no column 'a' (its columns: t, x, y)"]),
        "non-increasing time": (
            "repeat.csv",
            [],
            ["data file 'repeat.csv'", "not strictly increasing", "0.1 after 0.1"],
        ),
        "non-numeric cell": (
            "text.csv",
            [],
            ["data file 'text.csv' line 3, column 'a': 'one' is not a number"],
        ),
    }


_PATHS = {
    "missing column": "blocks.src.params.columns:",
    "non-increasing time": "blocks.src.params.time_column:",
}


def test_each_bad_file_is_one_line_naming_it_exit_2(tmp_path):
    cases = _bad_cases(tmp_path)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    for case, (written, args, says) in cases.items():
        d = _write_yaml(tmp_path / f"{case.replace(' ', '_')}.yaml", diagram({"src": source(Path(written))}))
        p = subprocess.run(
            [sys.executable, "-m", "runner.cli", str(d), "--backend", "python", *args],
            cwd=ROOT,
            env=env,
            capture_output=True,
            text=True,
            timeout=120,
        )
        err = p.stderr.strip()
        assert p.returncode == 2, (case, p.returncode, err)
        assert "\n" not in err and "Traceback" not in err, (case, err)
        assert err.startswith(f"error: {d}:"), (case, err)
        assert _PATHS.get(case, "blocks.src.params.file:") in err, (case, err)
        for s in says:
            assert s in err, (case, s, err)


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs on this platform")
def test_a_fifo_is_refused_without_reading(tmp_path):
    os.mkfifo(tmp_path / "pipe.csv")
    with pytest.raises(DiagramError, match=r"data file 'pipe.csv' is a FIFO"):
        load(_write_yaml(tmp_path / "d.yaml", diagram({"src": source(Path("pipe.csv"))})))


def test_a_symlink_loop_and_a_nul_byte_are_errors_naming_the_path(tmp_path):
    (tmp_path / "loop.csv").symlink_to("loop.csv")
    for written, says in (("loop.csv", "Symlink loop"), ("a\x00b.csv", "null byte")):
        d = diagram({"src": {"type": "from_file", "params": {"file": written, "columns": ["a"]}}})
        with pytest.raises(DiagramError) as e:
            load(_write_yaml(tmp_path / "d.yaml", d))
        msg = str(e.value)
        assert "cannot resolve data file" in msg and says in msg and "blocks.src.params.file" in msg, msg


@pytest.mark.parametrize(
    ("name", "make", "says"),
    [
        (
            "obj.npz",
            lambda p: np.savez(p, t=np.arange(3.0), a=np.array([1, "x", None], dtype=object)),
            "cannot be read as .npz",
        ),
        (
            "two_d.npz",
            lambda p: np.savez(p, t=np.arange(3.0), a=np.ones((3, 2))),
            "not a 1-D array of numbers",
        ),
        ("ragged.npz", lambda p: np.savez(p, t=np.arange(3.0), a=np.ones(4)), "different lengths"),
        (
            "nan.npz",
            lambda p: np.savez(p, t=np.arange(3.0), a=np.array([0.0, math.nan, 1.0])),
            "not finite at row 1",
        ),
        ("junk.npz", lambda p: p.write_bytes(b"not a zip"), "is not a .npz archive"),
        ("short.csv", lambda p: p.write_text("t,a\n0,1\n1\n"), "line 3 has 1 cells, the header 2"),
        ("empty.csv", lambda p: p.write_text(""), "is empty"),
        ("one_row.csv", lambda p: p.write_text("t,a\n0,1\n"), "needs at least 2"),
        ("data.txt", lambda p: p.write_text("t,a\n0,1\n1,2\n"), "neither .csv nor .npz"),
    ],
)
def test_other_bad_files(tmp_path, name, make, says):
    make(tmp_path / name)
    d = diagram({"src": {"type": "from_file", "params": {"file": name, "columns": ["a"]}}})
    with pytest.raises(DiagramError) as e:
        load(_write_yaml(tmp_path / "d.yaml", d))
    assert says in str(e.value) and f"data file {name!r}" in str(e.value), str(e.value)


def test_outside_error_refuses_a_run_past_the_data(tmp_path):
    f = data_files(tmp_path)["csv"]  # 0.013 .. 0.4 s
    with pytest.raises(DiagramError, match=r"covers t = 0.013 to 0.4 s, the run reads t = 0 to 0.45 s"):
        load(diagram({"src": source(f, outside="error")}))
    g = write_csv(
        tmp_path / "cover.csv", {"t": np.array([0.0, 0.45]), "a": np.array([0.0, 1.0]), "b": np.ones(2)}
    )
    assert simulate(diagram({"src": source(g, outside="error")}), backend="python").ok


@pytest.mark.parametrize(
    ("params", "says"),
    [
        ({"columns": ["a b"]}, "is no port name"),
        ({"columns": ["a", "a"]}, "named twice"),
        ({"columns": ["t"]}, "cannot also be an output column"),
        ({"units": {"c": "m"}}, "units names 'c'"),
        ({"interpolation": "cubic"}, "linear"),
        ({"sample_time": -1.0}, "greater than or equal to 0"),
    ],
)
def test_bad_parameters_are_validation_errors(tmp_path, params, says):
    f = data_files(tmp_path)["csv"]
    with pytest.raises(DiagramError, match="blocks.src.params") as e:
        load(diagram({"src": source(f, **params)}))
    assert says in str(e.value)


def test_a_unit_is_checked_at_the_connection(tmp_path):
    f = data_files(tmp_path)["csv"]
    d = diagram(
        {"src": source(f, units={"a": "m/s"}), "car": {"type": "quarter_car"}, "u": {"type": "constant"}},
        [{"from": "src.a", "to": "car.zr"}, {"from": "u.y", "to": "car.u"}],
    )
    with pytest.raises(DiagramError, match="unit mismatch"):
        load(d)


# -- the shipped example -------------------------------------------------------------------------


def test_the_example_lag_follows_the_step_profile_in_closed_form():
    """tau x' = u - x with u the file's steps: x = u_k + (x(t_k) - u_k) exp(-(t - t_k) / tau)."""
    res = simulate(EXAMPLE, backend="python")
    assert res.ok, res.message
    prof = np.loadtxt(EXAMPLE.parent / "data" / "step_profile.csv", delimiter=",", skiprows=1)
    ts, us, tau = prof[:, 0], prof[:, 1], 0.2
    t, want, x0 = res.t, np.empty_like(res.t), 0.0
    for k in range(len(ts)):
        t_hi = ts[k + 1] if k + 1 < len(ts) else np.inf
        on = (t >= ts[k]) & (t < t_hi)
        want[on] = us[k] + (x0 - us[k]) * np.exp(-(t[on] - ts[k]) / tau)
        if k + 1 < len(ts):
            x0 = us[k] + (x0 - us[k]) * math.exp(-(t_hi - ts[k]) / tau)
    np.testing.assert_allclose(res["x.y"][:, 0], want, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(res["setpoint.u"][:, 0], hand_zoh(ts, us, t))


# -- a study: chunks load the diagram as data; its data path and content count ------------------

STUDY_DIAGRAM = """\
name: datacar
sim: {t_end: 0.3, dt: 0.001, solver: rk4, seed: 1, backend: python}
blocks:
  road: {type: from_file, params: {file: roads/road.csv, columns: [zr], units: {zr: m}}}
  car: {type: quarter_car}
  passive: {type: quarter_car}
  u0: {type: constant}
  k: {type: gain, params: {k: -2000.0}}
connections:
  - {from: road.zr, to: car.zr}
  - {from: road.zr, to: passive.zr}
  - {from: u0.y, to: passive.u}
  - {from: car.deflection, to: k.u}
  - {from: k.y, to: car.u}
metrics: {baseline: passive, cars: [car]}
"""

STUDY = """\
name: s
diagram: ../model/d.yaml
seeds: {test: [3, 4]}
variants:
  adaptive: {k.k: -2000.0}
  uncontrolled: {k.k: 0.0}
measures: [rms_acc, rms_defl]
chunk: 2
"""


def _road(path: Path, h: float) -> None:
    t = np.linspace(0.0, 0.3, 61)
    write_csv(path, {"t": t, "zr": h * np.sin(2 * np.pi * 3.0 * t) ** 2})


def test_a_study_reads_the_path_relative_to_the_diagram_and_keys_on_the_data(tmp_path, monkeypatch):
    from runner.study.cli import run_study
    from runner.study.measures import measure_values

    monkeypatch.chdir(tmp_path)  # neither the study's nor the diagram's folder
    (tmp_path / "model" / "roads").mkdir(parents=True)
    (tmp_path / "model" / "d.yaml").write_text(STUDY_DIAGRAM, encoding="utf-8")
    (tmp_path / "study").mkdir()
    study = tmp_path / "study" / "s.yaml"
    study.write_text(STUDY, encoding="utf-8")
    _road(tmp_path / "model" / "roads" / "road.csv", 0.02)
    first = run_study(study, tmp_path / "o", plots=False)["data"]
    assert not first.get("failed"), first
    alone = simulate(tmp_path / "model" / "d.yaml", sets={"k.k": -2000.0})
    mine = measure_values(
        alone.t, {"acc": alone["car.zs_ddot"][:, 0], "defl": alone["car.deflection"][:, 0]}, ["rms_acc"], {}
    )
    assert first["measures"]["adaptive"]["all.rms_acc"][0] == mine["all.rms_acc"] > 0.0
    assert first["measures"]["uncontrolled"]["all.rms_acc"] == first["passive"]["all.rms_acc"]
    # new data, same diagram text: resume must not reuse the saved chunks
    _road(tmp_path / "model" / "roads" / "road.csv", 0.04)
    second = run_study(study, tmp_path / "o", resume=True, plots=False)["data"]
    for a, b in zip(
        first["measures"]["adaptive"]["all.rms_acc"], second["measures"]["adaptive"]["all.rms_acc"]
    ):
        assert b == pytest.approx(2.0 * a, rel=1e-9)  # a linear car: twice the road, twice the response


def test_max_input_lets_a_larger_file_through_the_load_and_the_run(tmp_path):
    """An .npz of 17.6 MB: refused within the default 16 MiB, read under --max-input 20, and its
    block's prepare (after the load, outside its limits) is not refused either."""
    from runner.diagram.source import InputLimits

    n = 1_100_000
    np.savez(tmp_path / "big.npz", t=np.linspace(0.0, 1.0, n), a=np.linspace(0.0, 2.0, n))
    d = _write_yaml(
        tmp_path / "d.yaml",
        diagram({"src": {"type": "from_file", "params": {"file": "big.npz", "columns": ["a"]}}}),
    )
    with pytest.raises(DiagramError, match="data file 'big.npz' is 16.8 MiB, more than the limit of 16 MiB"):
        load(d)
    system = load(d, limits=InputLimits.from_mib(20))
    datafile._cache.clear()  # prepare reads it again
    res = simulate(system, backend="python")
    np.testing.assert_allclose(res["src.a"][:, 0], 2.0 * res.t, rtol=1e-12)


def test_a_compressed_npz_is_bounded_by_its_uncompressed_size(tmp_path):
    np.savez_compressed(tmp_path / "z.npz", t=np.arange(200_000.0), a=np.zeros(200_000))  # 3.2 MB inflated
    assert (tmp_path / "z.npz").stat().st_size < 1 << 20
    d = _write_yaml(
        tmp_path / "d.yaml",
        diagram({"src": {"type": "from_file", "params": {"file": "z.npz", "columns": ["a"]}}}),
    )
    from runner.diagram.source import InputLimits

    with pytest.raises(
        DiagramError, match="data file 'z.npz' holds 3.05 MiB uncompressed, more than the limit of 1 MiB"
    ):
        load(d, limits=InputLimits.from_mib(1))
