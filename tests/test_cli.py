"""The `blockrun` command: subcommands, results files, overrides, user blocks, failures.

Most tests call `runner.cli.main([...])` in-process with capsys; a few run the installed
`blockrun` script in a subprocess, where exit codes, tracebacks and signals are real.
Expected values come from hand calculations (an integrator of a constant is a ramp; RK4's
growth factor on x' = x is 1 + z + z^2/2 + z^3/6 + z^4/24), never from a previous run.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from runner.block import registry
from runner.cli import main
from runner.results import Results
from runner.solvers import solvers

RAMP = """\
name: ramp
sim: {t_end: 1.0, dt: 0.01, solver: rk4, seed: 1}
blocks:
  src: {type: step, params: {t0: 0.0, after: 1.0}}
  g: {type: gain, params: {k: 2.0}}
  i: {type: integrator}
connections:
  - {from: src.y, to: g.u}
  - {from: g.y, to: i.u}
"""  # i.y = 2 t exactly (RK4 integrates a constant rate without error)

SUB = """\
name: ctrl
blocks:
  g: {type: gain, params: {k: 2.0}}
inputs: {u: g.u}
outputs: {y: g.y}
"""

WITH_SUB = """\
name: with_sub
sim: {t_end: 1.0, dt: 0.01}
blocks:
  src: {type: step, params: {after: 1.0}}
  ctrl: {type: subsystem, file: sub.yaml}
  i: {type: integrator}
connections:
  - {from: src.y, to: ctrl.u}
  - {from: ctrl.y, to: i.u}
"""

BAD = """\
name: bad
sim: {t_end: 1.0, dt: 0.01}
blocks:
  src: {type: step}
  g: {type: gian}
connections:
  - {from: src.y, to: g.u}
"""


def write(folder: Path, name: str, text: str) -> Path:
    p = folder / name
    p.write_text(text)
    return p


def run_cli(capsys, *argv) -> tuple[int, str, str]:
    rc = main([str(a) for a in argv])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def blockrun_cmd() -> list[str]:
    exe = Path(sys.executable).with_name("blockrun")
    if exe.exists():
        return [str(exe)]
    found = shutil.which("blockrun")
    return [found] if found else [sys.executable, "-m", "runner.cli"]


@pytest.fixture
def here(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    return tmp_path


# --- validate, solvers, blocks, graph ---------------------------------------------------------


def test_validate_ok(here, capsys):
    f = write(here, "ramp.yaml", RAMP)
    rc, out, err = run_cli(capsys, "validate", f)
    assert rc == 0 and err == ""
    assert out.strip() == f"{f}: ok (3 blocks, 2 connections, 1 states, batch 1)"
    assert list(here.iterdir()) == [f]  # validate writes nothing


def test_validate_counts_a_sweep_and_subsystem_blocks(here, capsys):
    write(here, "sub.yaml", SUB)
    f = write(
        here, "s.yaml", WITH_SUB + "sweep: {params: {ctrl.g.k: [1.0, 2.0, 3.0], src.after: [1.0, 2.0]}}\n"
    )
    rc, out, err = run_cli(capsys, "validate", f)
    assert rc == 0, err
    assert "3 blocks" in out and "batch 6" in out  # ctrl.g is one flat block; a 3 x 2 grid


def test_solvers_lists_every_registered_integrator(capsys):
    rc, out, _ = run_cli(capsys, "solvers")
    assert rc == 0
    lines = {ln.split()[0]: ln for ln in out.splitlines() if ln.strip()}
    assert set(lines) == set(solvers())
    assert "order 1" in lines["euler"] and "order 4" in lines["rk4"]


def test_blocks_text_lists_every_type_with_ports_units_and_params(capsys):
    rc, out, _ = run_cli(capsys, "blocks")
    assert rc == 0
    heads = [ln.split(":")[0] for ln in out.splitlines() if ln and not ln.startswith((" ", "#"))]
    assert heads == list(registry())  # every type, once, sorted
    section = out.split("\ngain:")[1].split("\n", 5)
    assert "in:  u" in section[1] and "out: y" in section[2]
    assert "k = 1.0" in out.split("\ngain:")[1].split("\ngain")[0]
    car = out.split("\nquarter_car:")[1].split("\nsaturation:")[0]
    assert "zr[m]" in car and "u[N]" in car and "zs_ddot[m/s^2]" in car
    assert "Ks [N/m] = 17765.0" in car  # the paper's spring rate, with its unit


def _strict_json(text: str):
    def bad(c):
        raise ValueError(f"{c} is not JSON")

    return json.loads(text, parse_constant=bad)


def test_blocks_json_matches_every_declaration(capsys):
    rc, out, _ = run_cli(capsys, "blocks", "--json")
    assert rc == 0
    desc = {d["type"]: d for d in _strict_json(out)}
    reg = registry()
    assert set(desc) == set(reg)
    for name, cls in reg.items():
        d = desc[name]
        for key in ("summary", "inputs", "outputs", "states", "discrete_states", "params"):
            assert key in d, (name, key)
        inst = cls.example()  # required parameters (state_space ...): the docstring example's ports
        if inst is None:
            inst = cls
        assert [(p["name"], p["unit"], p["width"]) for p in d["inputs"]] == [
            (q.name, q.unit, q.width) for q in inst.inputs
        ], name
        assert [(p["name"], p["unit"], p["width"]) for p in d["outputs"]] == [
            (q.name, q.unit, q.width) for q in inst.outputs
        ], name
        assert [p["name"] for p in d["params"]] == list(cls.Params.model_fields), name
        for p in d["params"]:
            assert set(p) >= {"name", "type", "default", "required", "unit", "description"}
    # a few by hand
    gain = desc["gain"]
    assert gain["inputs"] == [{"name": "u", "unit": None, "width": 1}]
    assert gain["params"][0]["name"] == "k" and gain["params"][0]["default"] == 1.0
    mux = desc["mux"]
    assert mux["outputs"] == [{"name": "y", "unit": None, "width": 2}]  # n = 2 by default
    sat = {p["name"]: p for p in desc["saturation"]["params"]}
    assert sat["lower"]["default"] == 0.0 and sat["upper"]["default"] == 1.0
    ss = {p["name"]: p for p in desc["state_space"]["params"]}
    assert ss["A"]["required"] and not ss["D"]["required"]
    car = {p["name"]: p for p in desc["quarter_car"]["params"]}
    assert (car["ms"]["default"], car["ms"]["unit"]) == (285.0, "kg")
    assert desc["integrator"]["states"] == ["x"]


GRAPH = """\
name: graph
sim: {t_end: 0.1, dt: 0.01}
blocks:
  road: {type: iso8608_road}
  car: {type: quarter_car}
  k: {type: gain, params: {k: -1000.0}}
  ref: {type: constant}
  e: {type: sum, params: {signs: "+-"}}
  i: {type: integrator}
connections:
  - {from: road.zr, to: car.zr}
  - {from: ref.y, to: e.u1}
  - {from: car.zs, to: e.u2}
  - {from: e.y, to: k.u}
  - {from: k.y, to: car.u}
  - {from: car.zs_ddot, to: i.u}
"""


def test_graph_prints_order_from_per_output_feedthrough_and_state_layout(here, capsys):
    f = write(here, "g.yaml", GRAPH)
    rc, out, err = run_cli(capsys, "graph", f)
    assert rc == 0, err
    head, layout = out.split("state layout:")
    order = [ln.split()[1] for ln in head.splitlines()[1:] if ln.strip()]

    def first(prefix_block, port):
        return next(i for i, u in enumerate(order) if u.startswith(prefix_block + ".{") and port in u)

    # the car's positions read only its state: they come before the controller, which comes
    # before the car's accelerations (they read u directly); no false algebraic loop
    assert first("car", "zs,") < first("e", "y") < first("k", "y") < first("car", "zs_ddot")
    assert first("ref", "y") < first("e", "y")
    assert first("car", "zs_ddot") < len(order)
    assert "[ft: u" in head.splitlines()[1 + first("car", "zs_ddot")]
    rows = [ln.split() for ln in layout.splitlines() if ln.strip()]
    states = {r[1]: r[2] for r in rows}
    assert [r[1] for r in rows[:4]] == ["car.zs", "car.zs_dot", "car.zus", "car.zus_dot"]
    assert states["car.zs"] == "(continuous)" and states["i.x"] == "(continuous)"
    assert states["road.q"] == "(discrete)"
    assert [int(r[0]) for r in rows] == list(range(len(rows)))


def test_graph_code_is_a_commented_python_module_that_runs_on_its_own(here, capsys):
    """`graph --code`: each call names its block's path and type with the order table's number;
    the whole output compiles, and saved and run as a script it gives the engine's own numbers."""
    from runner.api import simulate

    f = write(here, "g.yaml", GRAPH)
    rc, out, err = run_cli(capsys, "graph", f, "--code", "--set", "k.k=-800")
    assert rc == 0, err
    compile(out, "loop.py", "exec")  # valid Python as printed
    order = {}
    for ln in out.splitlines():
        parts = ln.split()
        if ln.startswith("#  ") and len(parts) > 2 and parts[1].isdigit() and ".{" in parts[2]:
            order[int(parts[1])] = (parts[2].split(".{")[0], ln.rsplit("(", 1)[1].rstrip(")"))
    calls = [ln.split("# ", 1)[1].split() for ln in out.splitlines() if "= F" in ln and "# " in ln]
    assert calls and len(order) == len({int(c[0]) for c in calls})
    for number, path, typ in calls:  # "# 3  car (quarter_car)"
        assert order[int(number)] == (path, typ.strip("()"))
    assert "# derivatives of car (quarter_car)" in out
    script = here / "loop.py"
    script.write_text(out)
    proc = subprocess.run(
        [sys.executable, str(script)], cwd=here, capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    printed = dict(ln.split(" = ", 1) for ln in proc.stdout.splitlines())
    res = simulate(f, sets={"k.k": -800})
    for name in ("car.zs", "i.y", "k.y", "road.zr"):
        assert printed[name] == repr(float(res[name][-1, 0])), name


# --- running: results.npz, overrides --------------------------------------------------------


def test_run_writes_results_npz_with_t_and_every_port(here, capsys):
    f = write(here, "ramp.yaml", RAMP)
    rc, out, err = run_cli(capsys, f, "--no-rerun", "--no-plots")  # default --out: out/<name>/
    assert rc == 0, err
    npz = here / "out" / "ramp" / "results.npz"
    assert npz.exists()
    assert str(Path("out") / "ramp" / "results.npz") in out
    with np.load(npz) as z:
        assert {"t", "src.y", "g.y", "i.y"} <= set(z.files)
        assert {k for k in z.files if "." in k} == {"src.y", "g.y", "i.y"}
        t = z["t"]
        np.testing.assert_allclose(t, np.arange(101) * 0.01, rtol=0, atol=1e-12)
        assert z["i.y"].shape == (101, 1)
        np.testing.assert_allclose(z["i.y"][:, 0], 2.0 * t, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(z["g.y"][:, 0], 2.0)
    assert Results.load(npz).status == "ok"


def _ramp_run(here, capsys, *extra, name="ramp.yaml", text=RAMP):
    f = here / name
    if not f.exists():
        write(here, name, text)
    out_dir = here / ("o" + str(len(list(here.glob("o*")))))
    rc, out, err = run_cli(capsys, f, "--no-rerun", "--no-plots", "-q", "--out", out_dir, *extra)
    assert rc == 0, err
    assert out == ""  # --quiet
    with np.load(out_dir / "results.npz") as z:
        return {k: z[k] for k in z.files}


def test_set_changes_the_parameter(here, capsys):
    base = _ramp_run(here, capsys)
    doubled = _ramp_run(here, capsys, "--set", "g.k=4.0")
    np.testing.assert_allclose(doubled["i.y"], 2.0 * base["i.y"], rtol=1e-14, atol=0)
    np.testing.assert_allclose(doubled["g.y"], 4.0)
    both = _ramp_run(here, capsys, "--set", "g.k=-1", "--set", "src.after=3")
    np.testing.assert_allclose(both["i.y"][:, 0], -3.0 * both["t"], atol=1e-12)


def test_set_into_a_subsystem(here, capsys):
    write(here, "sub.yaml", SUB)
    res = _ramp_run(here, capsys, "--set", "ctrl.g.k=6", name="with_sub.yaml", text=WITH_SUB)
    assert "ctrl.y" in res and "ctrl.g.y" not in res  # saved once, under the public name
    np.testing.assert_allclose(res["i.y"][:, 0], 6.0 * res["t"], atol=1e-12)


def test_t_end_and_dt_overrides(here, capsys):
    res = _ramp_run(here, capsys, "--t-end", "0.5")
    np.testing.assert_allclose(res["t"], np.arange(51) * 0.01, atol=1e-12)
    res = _ramp_run(here, capsys, "--dt", "0.05")
    np.testing.assert_allclose(res["t"], np.arange(21) * 0.05, atol=1e-12)
    np.testing.assert_allclose(res["i.y"][:, 0], 2.0 * res["t"], atol=1e-12)
    res = _ramp_run(here, capsys, "--t-end", "2", "--dt", "0.1")
    assert len(res["t"]) == 21 and abs(res["i.y"][-1, 0] - 4.0) < 1e-12


NOISY = """\
name: noisy
sim: {t_end: 1.0, dt: 0.001, seed: 1}
blocks:
  a: {type: constant, params: {value: 9.81}}
  acc: {type: accelerometer, params: {std: 0.05}}
connections:
  - {from: a.y, to: acc.a}
"""


def test_seed_override(here, capsys):
    r1 = _ramp_run(here, capsys, name="noisy.yaml", text=NOISY)
    r1b = _ramp_run(here, capsys, "--seed", "1", name="noisy.yaml", text=NOISY)
    r2 = _ramp_run(here, capsys, "--seed", "2", name="noisy.yaml", text=NOISY)
    np.testing.assert_array_equal(r1["acc.m"], r1b["acc.m"])  # same seed, same bits
    assert not np.array_equal(r1["acc.m"], r2["acc.m"])
    for r in (r1, r2):  # the noise is what the block promises: mean 9.81, std 0.05
        m = r["acc.m"][:, 0]
        assert abs(m.mean() - 9.81) < 4 * 0.05 / np.sqrt(m.size)
        assert abs(m.std() / 0.05 - 1) < 0.1


def test_summary_mentions_the_overrides(here, capsys):
    f = write(here, "ramp.yaml", RAMP)
    rc, out, _ = run_cli(
        capsys,
        f,
        "--no-rerun",
        "--no-plots",
        "--out",
        here / "o",
        "--t-end",
        "0.5",
        "--dt",
        "0.05",
        "--seed",
        "7",
    )
    assert rc == 0
    first = out.splitlines()[0]
    assert "t_end 0.5 s" in first and "dt 0.05 s" in first and "seed 7" in first and "10 steps" in first


# --- user block modules; a diagram alone never imports code ----------------------------------

USER_MODULE = '''
from pathlib import Path
from runner.block import Block, BlockParams, Port, param, register

Path({marker!r}).write_text("imported")


@register("cli_cube")
class Cube(Block):
    """y = c u^3 (a user block for the CLI tests)."""

    class Params(BlockParams):
        c: float = param(1.0, "-", "coefficient")

    inputs = (Port("u"),)
    outputs = (Port("y"),)

    def output(self, t, x, u, p):
        return (p.c * u[0] ** 3,)
'''

CUBE = """\
name: cube
sim: {t_end: 0.1, dt: 0.01}
blocks:
  s: {type: constant, params: {value: 2.0}}
  c: {type: cli_cube, params: {c: 0.5}}
connections:
  - {from: s.y, to: c.u}
"""


def test_blocks_module_in_process(here, capsys, monkeypatch):
    mod = "blockrun_cli_user_blocks"
    (here / f"{mod}.py").write_text(USER_MODULE.format(marker=str(here / "imported.txt")))
    monkeypatch.syspath_prepend(str(here))
    monkeypatch.delitem(sys.modules, mod, raising=False)
    f = write(here, "cube.yaml", CUBE)
    rc, out, err = run_cli(capsys, "validate", f, "--blocks", mod)
    assert rc == 0, err
    assert (here / "imported.txt").exists()
    rc, out, err = run_cli(capsys, f, "--blocks", mod, "--no-rerun", "--no-plots", "--out", here / "o")
    assert rc == 0, err
    with np.load(here / "o" / "results.npz") as z:
        np.testing.assert_allclose(z["c.y"], 0.5 * 2.0**3)
    rc, out, _ = run_cli(capsys, "blocks", "--json", "--blocks", mod)
    cube = next(d for d in _strict_json(out) if d["type"] == "cli_cube")
    assert cube["params"][0]["name"] == "c" and cube["inputs"][0]["name"] == "u"


def test_diagram_alone_never_imports_code(here, capsys, monkeypatch):
    """With the module importable, naming it in a diagram (as a type, a dotted path or a file)
    imports nothing: only --blocks does."""
    mod = "blockrun_cli_user_blocks2"
    marker = here / "imported.txt"
    (here / f"{mod}.py").write_text(USER_MODULE.format(marker=str(marker)).replace("cli_cube", "cli_cube2"))
    monkeypatch.syspath_prepend(str(here))
    monkeypatch.delitem(sys.modules, mod, raising=False)
    tries = {
        "by_type.yaml": CUBE.replace("cli_cube", "cli_cube2"),
        "by_module.yaml": CUBE.replace("type: cli_cube", f"type: {mod}.Cube"),
        "by_colon.yaml": CUBE.replace("type: cli_cube", f"type: '{mod}:Cube'"),
        "by_file.yaml": CUBE.replace("type: cli_cube", f"type: subsystem, file: {mod}.py"),
    }
    for name, text in tries.items():
        f = write(here, name, text)
        for argv in (("validate", f), (f, "--no-rerun", "--out", here / "o")):
            rc, out, err = run_cli(capsys, *argv)
            assert rc == 2, (name, out, err)
            assert len(err.splitlines()) == 1, err
        assert not marker.exists() and mod not in sys.modules, f"{name}: the diagram imported {mod}"
    rc, out, err = run_cli(capsys, "validate", here / "by_type.yaml", "--blocks", mod)
    assert rc == 0, err
    assert marker.exists() and mod in sys.modules


def test_blocks_module_from_pythonpath_subprocess(tmp_path):
    mod = "blockrun_cli_user_blocks3"
    (tmp_path / f"{mod}.py").write_text(USER_MODULE.format(marker=str(tmp_path / "imported.txt")))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")]))
    f = write(tmp_path, "cube.yaml", CUBE)
    p = subprocess.run(
        [
            *blockrun_cmd(),
            str(f),
            "--blocks",
            mod,
            "--no-rerun",
            "--no-plots",
            "-q",
            "--out",
            str(tmp_path / "o"),
        ],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
        timeout=120,
    )
    assert p.returncode == 0 and p.stderr == "", p.stderr
    with np.load(tmp_path / "o" / "results.npz") as z:
        np.testing.assert_allclose(z["c.y"], 4.0)


def test_python_tags_are_rejected_and_nothing_runs(here, capsys):
    marker = here / "pwned.txt"
    tags = [
        f"!!python/object/apply:os.system ['touch {marker}']",
        f"!!python/object/new:os.system ['touch {marker}']",
        "!!python/name:os.system",
        "!!python/module:os",
    ]
    for tag in tags:
        text = f"name: evil\nsim: {{t_end: 1.0}}\nblocks:\n  g: {{type: gain, params: {{k: {tag}}}}}\n"
        f = write(here, "evil.yaml", text)
        for argv in (("validate", f), (f, "--no-rerun", "--out", here / "o")):
            rc, out, err = run_cli(capsys, *argv)
            assert rc == 2 and "invalid YAML" in err and len(err.splitlines()) == 1, (tag, err)
        assert not marker.exists()
    assert not (here / "o").exists()


# --- exit codes and tracebacks in a real process ---------------------------------------------


def test_subprocess_exit_codes_and_no_traceback(tmp_path):
    bad = write(tmp_path, "bad.yaml", BAD)
    good = write(tmp_path, "ramp.yaml", RAMP)
    cases = [  # the rest of the CLI's error paths are covered in-process (test_malformed.py)
        (["validate", str(bad)], 2),
        ([str(bad), "--no-rerun"], 2),
        ([str(good), "--no-rerun", "--no-plots", "--out", str(tmp_path / "o")], 0),
    ]
    for argv, want in cases:
        p = subprocess.run(
            [*blockrun_cmd(), *argv], capture_output=True, text=True, cwd=tmp_path, timeout=120
        )
        assert p.returncode == want, (argv, p.stdout, p.stderr)
        assert "Traceback" not in p.stderr + p.stdout, (argv, p.stderr)
        if want == 2:
            lines = p.stderr.splitlines()
            assert len(lines) == 1 and lines[0].startswith("error: "), (argv, p.stderr)
            assert "did you mean 'gain'?" in lines[0] and "blocks.g.type" in lines[0]
        else:
            assert p.stderr == "", (argv, p.stderr)
    assert (tmp_path / "o" / "results.npz").exists()


# --- divergence ---------------------------------------------------------------------------


INF_AT_HALF = """\
name: inf_at_half
sim: {t_end: 1.0, dt: 0.01}
blocks:
  src: {type: step, params: {t0: 0.5, before: 1.0, after: 1.0e308}}
  g: {type: gain, params: {k: 10.0}}
connections:
  - {from: src.y, to: g.u}
"""  # g.y = 10 from t = 0 to 0.49, then 1e309 = inf at t = 0.5 (row 50)


@pytest.mark.filterwarnings("error")  # a numpy warning would be a second stderr line
def test_block_producing_inf_stops_with_time_block_and_port(here, capsys):
    f = write(here, "inf.yaml", INF_AT_HALF)
    rc, out, err = run_cli(capsys, f, "--no-rerun", "--no-plots", "--out", here / "o")
    assert rc == 1
    lines = err.splitlines()
    assert len(lines) == 1, f"expected one error line on stderr, got: {err!r}"
    msg = lines[0]
    assert msg.startswith("error: ")
    assert "t = 0.5 s" in msg and "g.y" in msg and "block g" in msg
    with np.load(here / "o" / "results.npz") as z:
        np.testing.assert_allclose(z["t"], np.arange(50) * 0.01, atol=1e-12)
        np.testing.assert_array_equal(z["g.y"][:, 0], 10.0)
        np.testing.assert_array_equal(z["src.y"][:, 0], 1.0)
    res = Results.load(here / "o" / "results.npz")
    assert res.status == "diverged" and res.stop_block == "g" and res.stop_port == "y"
    assert abs(res.stop_time - 0.5) < 1e-12


EXPLODE = """\
name: explode
sim: {t_end: 1.0, dt: 0.001, solver: rk4}
blocks:
  i: {type: integrator, params: {x0: 1.0}}
  g: {type: gain, params: {k: 1000.0}}
connections:
  - {from: i.y, to: g.u}
  - {from: g.y, to: i.u}
"""


@pytest.mark.filterwarnings("error")  # a numpy warning would be a second stderr line
def test_overflowing_loop_keeps_the_finite_rows(here, capsys):
    f = write(here, "explode.yaml", EXPLODE)
    rc, out, err = run_cli(capsys, f, "--no-rerun", "--no-plots", "--out", here / "o")
    assert rc == 1
    lines = err.splitlines()
    assert len(lines) == 1, f"expected one error line on stderr, got: {err!r}"
    assert "diverged at t = " in lines[0] and "block" in lines[0]
    # x' = 1000 x with RK4 at h = 1 ms: x_k = R^k, R = 1 + z + z^2/2 + z^3/6 + z^4/24, z = 1
    R = 1 + 1 + 1 / 2 + 1 / 6 + 1 / 24
    k_out = next(k for k in range(2000) if 1000.0 * R**k > np.finfo(float).max)  # g.y must be inf
    with np.load(here / "o" / "results.npz") as z:
        t, x, y = z["t"], z["i.y"][:, 0], z["g.y"][:, 0]
    n = len(t)
    assert k_out - 2 <= n <= k_out  # stopped where it overflowed, not before
    assert np.all(np.isfinite(x)) and np.all(np.isfinite(y))
    k = np.arange(n)
    np.testing.assert_allclose(x, R ** k.astype(float), rtol=1e-10)
    np.testing.assert_allclose(t, k * 1e-3, atol=1e-12)
    stop = float(lines[0].split("t = ")[1].split(" s")[0])
    assert abs(stop - n * 1e-3) < 1e-9  # the message's time is the first row not kept
    assert any(f"{p} " in lines[0] or f"{p}:" in lines[0] for p in ("i.y", "g.y", "i.x"))


# --- Ctrl-C ----------------------------------------------------------------------------------

MARK_MODULE = '''
from pathlib import Path
from runner.block import Block, BlockParams, Port, param, register

_done = [False]


@register("cli_mark_time")
class MarkTime(Block):
    """y = t; touches a file once t >= t_mark (lets a test know the loop is running)."""

    class Params(BlockParams):
        t_mark: float = param(0.5, "s", "when to touch the file")
        path: str = param("", "-", "the file")

    outputs = (Port("y", unit="s"),)

    def output(self, t, x, u, p):
        if not _done[0] and t >= p.t_mark:
            _done[0] = True
            Path(p.path).write_text(repr(t))
        return (t,)
'''

LONG = """\
name: long
sim: {{t_end: 100000.0, dt: 0.001, log_every: 1000}}
blocks:
  clk: {{type: cli_mark_time, params: {{t_mark: 0.5, path: {marker!r}}}}}
  sine: {{type: sine, params: {{frequency_hz: 1.0}}}}
  i: {{type: integrator}}
connections:
  - {{from: sine.y, to: i.u}}
"""


@pytest.mark.skipif(sys.platform == "win32", reason="SIGINT to a child process")
def test_ctrl_c_exits_1_and_keeps_the_rows(tmp_path):
    mod = "blockrun_cli_mark"
    (tmp_path / f"{mod}.py").write_text(MARK_MODULE)
    marker = tmp_path / "running.txt"
    f = write(tmp_path, "long.yaml", LONG.format(marker=str(marker)))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")]))
    out_dir = tmp_path / "o"
    p = subprocess.Popen(
        [*blockrun_cmd(), str(f), "--blocks", mod, "--no-rerun", "--no-plots", "--out", str(out_dir)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
        env=env,
    )
    try:
        deadline = time.monotonic() + 60
        while not marker.exists():
            assert p.poll() is None, p.communicate()
            assert time.monotonic() < deadline, "the run never started"
            time.sleep(0.05)
        time.sleep(1.0)  # let it run ~1 s
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 1, (out, err)
    assert "Traceback" not in err + out
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert "interrupted at t = " in lines[0]
    t_stop = float(lines[0].split("interrupted at t = ")[1].split(" s")[0])
    assert 0.5 <= t_stop < 100000.0
    res = Results.load(out_dir / "results.npz")
    assert res.status == "interrupted"
    n = len(res.t)
    assert n >= 1
    np.testing.assert_allclose(res.t, np.arange(n) * 1.0, atol=1e-9)  # a row every 1000 steps
    assert res.t[-1] <= t_stop + 1e-9 and t_stop - res.t[-1] <= 1.0 + 1e-9
    clk = res["clk.y"][:, 0]
    np.testing.assert_allclose(clk, res.t, atol=1e-9)
    # the integral of sin(2 pi t) over whole periods is 0: i.y at t = 0, 1, 2, ... is 0
    np.testing.assert_allclose(res["i.y"][:, 0], 0.0, atol=1e-9)
    assert "interrupted" in out  # the summary still prints, with the results path
    assert "results.npz" in out


@pytest.mark.filterwarnings("error")  # a numpy warning would be a second stderr line
def test_summary_keeps_stderr_clean_on_huge_values(here, capsys):
    """Finite values near the float limit must not print numpy overflow warnings."""
    f = write(
        here,
        "big.yaml",
        textwrap.dedent("""\
        name: big
        sim: {t_end: 0.1, dt: 0.01}
        blocks:
          c: {type: constant, params: {value: 1.0e300}}
        """),
    )
    rc, out, err = run_cli(capsys, f, "--no-rerun", "--no-plots", "--out", here / "o")
    assert rc == 0
    assert err == ""
    row = next(ln for ln in out.splitlines() if ln.strip().startswith("c.y"))
    assert row.split()[1:] == ["1e+300", "1e+300", "1e+300"]  # min, max, rms


def test_recording_too_large_is_rejected_before_allocating(here, capsys):
    """--t-end 1e9 at dt 0.01 asks for 1e11 rows x 3 signals (2.4 TB): a clear exit-2 message
    suggesting log_every, found at load (so `validate` says it too), not a MemoryError traceback."""
    from tests.test_fuzz_loader import memory_ceiling

    f = write(here, "ramp.yaml", RAMP)
    for argv in (
        ("validate", f, "--t-end", "1e9"),
        (f, "--t-end", "1e9", "--no-rerun", "--no-plots", "--out", here / "o"),
    ):
        with memory_ceiling(1 << 30):
            rc, out, err = run_cli(capsys, *argv)
        assert rc == 2, (argv, out, err)
        lines = err.splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: "), err
        assert "log_every" in lines[0]
    # the same run, recorded every 1e7 steps, is fine to load (1e4 rows)
    rc, out, err = run_cli(capsys, "validate", f, "--t-end", "1e9", "--set", "sim.log_every=10000000")
    assert rc == 0, err


def test_progress_bar_appears_only_after_two_seconds(monkeypatch, capsys):
    """The bar is silent for short runs and drawn on stderr once a run passes ~2 s."""
    from runner import cli

    clock = [100.0]
    monkeypatch.setattr(cli.time, "perf_counter", lambda: clock[0])
    bar = cli._Progress(enabled=True)
    clock[0] += 1.0
    bar(10, 100)
    assert capsys.readouterr().err == ""
    clock[0] += 2.0  # 3 s in, 30 % done: 7 s left
    bar(30, 100)
    err = capsys.readouterr().err
    assert " 30.0%" in err and "7.0 s left" in err and err.startswith("\r")
    bar.done()
    assert capsys.readouterr().err == "\n"
    off = cli._Progress(enabled=False)
    clock[0] += 10.0
    off(50, 100)
    assert capsys.readouterr().err == ""


def test_bad_threads_is_one_line_and_exit_2(tmp_path):
    """``--threads 0``, ``x`` or ``2.5`` and ``sim: {threads: 0}``: one error line, exit 2, no traceback."""
    good = write(tmp_path, "ramp.yaml", RAMP)
    bad_sim = write(tmp_path, "bad_sim.yaml", RAMP.replace("seed: 1}", "seed: 1, threads: 0}"))
    cases = [
        ([str(good), "--threads", "0"], "--threads 0: the number of threads is a whole number, at least 1"),
        ([str(good), "--threads", "x"], "--threads x: the number of threads is a whole number"),
        ([str(good), "--threads", "2.5"], "--threads 2.5: the number of threads is a whole number"),
        ([str(bad_sim)], "sim.threads"),
    ]
    for argv, want in cases:
        p = subprocess.run(
            [*blockrun_cmd(), *argv, "--no-rerun", "--no-plots", "--out", str(tmp_path / "o")],
            capture_output=True,
            text=True,
            cwd=tmp_path,
            timeout=120,
        )
        lines = p.stderr.splitlines()
        assert p.returncode == 2 and len(lines) == 1 and lines[0].startswith("error: "), (argv, p.stderr)
        assert want in lines[0] and "Traceback" not in p.stdout, (argv, lines)
    assert not (tmp_path / "o").exists()  # nothing ran


def test_threads_under_the_python_backend_is_one_note_and_the_same_run(here, capsys):
    write(here, "ramp.yaml", RAMP)
    rc, out, err = run_cli(
        capsys, "ramp.yaml", "--no-rerun", "--no-plots", "--backend", "python", "--threads", "2"
    )
    assert rc == 0 and err.strip() == "note: threads 2 not used: the Python backend runs on one thread"
    np.testing.assert_allclose(
        Results.load(here / "out" / "ramp" / "results.npz")["i.y"][:, 0],
        2.0 * np.arange(101) * 0.01,
        atol=1e-12,
    )
