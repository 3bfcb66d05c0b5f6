"""No text from a user is ever code: hostile names, paths and values are data or refused in one line.

Every place where text from a user could reach generated source (the Python loop, the numba
module, their file and module names), a shell, a pickle or a file path gets a hostile string:
triple quotes, quotes, ``#``, ``;``, ``{}``, ``$(...)``, ``../``, a newline and the unicode line
separator U+2028. Each payload, if it ever ran, would create the file ``PWNED`` in the working
directory (the test's own folder); the tests assert it never exists after running the Python
loop, the standalone module of ``blockrun graph --code`` and the numba loop, and that the run
either works (exit 0, the right numbers) or is refused with one line (exit 2).
"""

from __future__ import annotations

import ast
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from runner.cli import main
from runner.results import Results

MARK = "PWNED"


@pytest.fixture(autouse=True)
def _registry_restored():
    """The block types these tests register (hostile names) do not outlive the test."""
    from runner import block

    yield
    for name in [n for n in block._REGISTRY if n.startswith("_hostile")]:
        del block._REGISTRY[name]


# A ramp: i.y = 2 t exactly under RK4 (a constant rate), so a run's numbers are known.
RAMP = """\
name: ramp
sim: {t_end: 0.1, dt: 0.01, solver: rk4, seed: 1}
blocks:
  src: {type: step, params: {t0: 0.0, after: 1.0}}
  g: {type: gain, params: {k: 2.0}}
  i: {type: integrator}
connections:
  - {from: src.y, to: g.u}
  - {from: g.y, to: i.u}
"""

# File names that would run code if pasted into a Python string, a docstring, a comment or a
# shell (a file name holds anything but "/" and NUL).
HOSTILE_FILE_NAMES = [
    'x""";open("PWNED","w");"""y.yaml',
    "x''';open('PWNED','w');'''y.yaml",
    'x\nopen("PWNED","w")\n#.yaml',
    'x\r\nopen("PWNED","w")#.yaml',
    'x\u2028open("PWNED","w")\u2029#.yaml',
    "$(touch PWNED);`touch PWNED`;{}#'\".yaml",
    '..\\x";__import__("os").mkdir("PWNED");".yaml',
]


def _ramp_ok(out: Path) -> None:
    """The run's results are the ramp's: i.y = 2 t at every recorded step."""
    res = Results.load(out / "results.npz")
    t = np.arange(11) * 0.01
    np.testing.assert_allclose(res["i.y"][:, 0], 2 * t, rtol=0, atol=1e-12)


def _graph_code(path: Path, capsys) -> str:
    assert main(["graph", "--code", str(path)]) == 0
    return capsys.readouterr().out


@pytest.mark.parametrize("fname", HOSTILE_FILE_NAMES, ids=range(len(HOSTILE_FILE_NAMES)))
def test_a_hostile_file_name_is_data_in_the_python_loop(fname, tmp_path, monkeypatch, capsys):
    """The diagram's file name reaches the generated module only as a string literal."""
    monkeypatch.chdir(tmp_path)
    path = tmp_path / fname
    path.write_text(RAMP)
    code = _graph_code(path, capsys)
    assert not (tmp_path / MARK).exists()
    tree = ast.parse(code)
    values = {
        n.targets[0].id: ast.literal_eval(n.value)
        for n in tree.body
        if isinstance(n, ast.Assign) and n.targets[0].id in ("FILE", "DIAGRAM")
    }
    assert values == {"FILE": str(path), "DIAGRAM": str(path)}
    assert fname not in code.split("FILE = ")[0]  # not in the docstring nor in a comment
    assert main(["graph", str(path)]) == 0
    out = tmp_path / "out"
    assert (
        main([str(path), "--backend", "python", "--no-rerun", "--no-plots", "--quiet", "--out", str(out)])
        == 0
    )
    _ramp_ok(out)
    assert not (tmp_path / MARK).exists()


def test_the_standalone_module_of_a_hostile_file_name_runs_and_runs_nothing_else(
    tmp_path, monkeypatch, capsys
):
    """``blockrun graph --code`` saved and run on its own: the loop's numbers, no payload."""
    monkeypatch.chdir(tmp_path)
    path = tmp_path / HOSTILE_FILE_NAMES[0]
    path.write_text(RAMP)
    (tmp_path / "loop.py").write_text(_graph_code(path, capsys))
    done = subprocess.run(
        [sys.executable, "loop.py"], cwd=tmp_path, capture_output=True, text=True, timeout=120, check=False
    )
    assert done.returncode == 0, done.stderr
    last = {ln.split(" = ")[0]: ln.split(" = ")[1] for ln in done.stdout.splitlines() if " = " in ln}
    assert float(last["i.y"]) == pytest.approx(0.2, abs=1e-12)  # 2 t at t_end = 0.1
    assert not (tmp_path / MARK).exists()


HOSTILE = 'x""";open("PWNED","w");#\n$(touch PWNED);`touch PWNED`\u2028{}\'../'


def _write(path: Path, d: dict) -> Path:
    import yaml

    path.write_text(yaml.safe_dump(d, allow_unicode=False))
    return path


def _ramp(**extra) -> dict:
    import yaml

    return {**yaml.safe_load(RAMP), **extra}


def _one_error_line(capsys, argv: list[str]) -> str:
    assert main(argv) == 2, argv
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: "), err
    return err[0]


@pytest.mark.parametrize(
    "where",
    [
        "name",
        "block name",
        "subsystem name",
        "connection",
        "log glob",
        "recording glob",
        "metric name",
        "limits key",
        "parameter key",
        "set key",
        "set value",
        "sweep key",
        "blocks module",
    ],
)
def test_hostile_names_the_loader_refuses_in_one_line(where, tmp_path, monkeypatch, capsys):
    """Names the loader restricts (plain words, known blocks and ports, globs that match): refused
    before any code is written, in one line, exit 2."""
    monkeypatch.chdir(tmp_path)
    d, argv = _ramp(), []
    if where == "name":
        d["name"] = HOSTILE
    elif where == "block name":
        d["blocks"][HOSTILE] = {"type": "gain"}
    elif where == "subsystem name":
        _write(
            tmp_path / "sub.yaml", {"name": "sub", "blocks": {"g": {"type": "gain"}}, "inputs": {"u": "g.u"}}
        )
        d["blocks"][HOSTILE] = {"type": "subsystem", "file": "sub.yaml"}
    elif where == "connection":
        d["connections"].append({"from": f"{HOSTILE}.y", "to": "g.u"})
    elif where == "log glob":
        d["log"] = [HOSTILE]
    elif where == "recording glob":
        d["recording"] = {"signals": ["i.*", HOSTILE]}
    elif where == "metric name":
        d["metrics"] = {HOSTILE: {"signal": "i.y"}}
    elif where == "limits key":
        d["limits"] = {HOSTILE: [-1.0, 1.0]}
    elif where == "parameter key":
        d["blocks"]["g"]["params"][HOSTILE] = 1.0
    elif where == "set key":
        argv = ["--set", f"g.{HOSTILE}=1.0"]
    elif where == "set value":
        argv = ["--set", f"g.k={HOSTILE}"]
    elif where == "sweep key":
        d["sweep"] = {"params": {f"g.{HOSTILE}": [1.0, 2.0]}}
    elif where == "blocks module":
        argv = ["--blocks", 'os;open("PWNED","w")#']
    path = _write(tmp_path / "d.yaml", d)
    for cmd in (["graph", "--code", str(path)], [str(path), "--no-rerun", "--no-plots", "--out", "o"]):
        _one_error_line(capsys, cmd + argv)
    assert not (tmp_path / MARK).exists()
    assert not (tmp_path / "o").exists()


def test_hostile_text_the_loader_keeps_is_data_under_both_backends(tmp_path, monkeypatch, capsys):
    """A file name, a view title and a description with every hostile character:
    the Python loop, the standalone module and the numba loop run (the ramp's numbers) and run
    nothing else; the numba module's file and module names are the structure's key alone, and its
    source holds none of the text."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("BLOCKRUN_CACHE_DIR", str(tmp_path / "cache"))
    d = _ramp(
        description=HOSTILE,
        views=[{"name": HOSTILE, "signals": ["i.y"]}],
    )
    path = _write(tmp_path / HOSTILE_FILE_NAMES[0], d)
    for backend in ("python", "numba"):
        out = tmp_path / f"out_{backend}"
        assert main([str(path), "--backend", backend, "--no-rerun", "--quiet", "--out", str(out)]) == 0
        _ramp_ok(out)
    code = _graph_code(path, capsys)
    (tmp_path / "loop.py").write_text(code)
    done = subprocess.run(
        [sys.executable, "loop.py"], capture_output=True, text=True, timeout=120, check=False
    )
    assert done.returncode == 0, done.stderr
    assert not (tmp_path / MARK).exists()
    names = [p.name for p in (tmp_path / "cache").iterdir()] + [
        p.name for p in (tmp_path / "cache" / "__pycache__").iterdir()
    ]
    assert names and all(
        re.fullmatch(r"__pycache__|order|loop_[0-9a-f]{20}\.[A-Za-z0-9_.-]+", n) for n in names
    ), names
    orders = [p.name for p in (tmp_path / "cache" / "order").iterdir()]  # runner.graph's order cache
    assert all(re.fullmatch(r"[0-9a-f]+\.json", n) for n in orders), orders
    (module,) = (tmp_path / "cache").glob("loop_*.py")
    text = module.read_text()
    for word in ("PWNED", "touch", "ramp", "src", "$(", "\u2028"):
        assert word not in text, word


def test_literals_take_plain_data_only_and_the_module_check_catches_a_statement():
    from runner.engine.emit import _literal, check_module, comment_text

    value = {HOSTILE: [HOSTILE, 1, -2.5, float("inf"), None, True, (HOSTILE,)], "k": {"x": "\u2029\x85\x0c"}}
    assert eval(_literal(value), {}) == value  # noqa: S307 - the test of the literal
    with pytest.raises(TypeError, match="plain data only"):
        _literal(object())

    class Sneaky(str):
        def __repr__(self):
            return '__import__("os").system("touch PWNED")'

    assert _literal(Sneaky("a")) == "'a'"
    for text in (HOSTILE, "a\rb", "a\x0bb", "a\x1cb", "a\u2028b"):
        c = comment_text(text)
        assert len(("# " + c).splitlines()) == 1 and ast.parse("# " + c).body == []
    assert comment_text("car.zs") == "car.zs"
    from runner.diagram import load
    from runner.engine.compile import _loop_of

    good = _loop_of(load(RAMP), None, 0).source.text
    check_module(good)
    bad = good.replace("GROUP = 0\n", 'GROUP = 0\nopen("PWNED", "w")\n')
    with pytest.raises(ValueError, match="unexpected statement"):
        check_module(bad)
    with pytest.raises(ValueError, match="unexpected statement"):
        check_module(good.replace("SETS = {}", "SETS = __import__('os')"))


def test_a_block_class_whose_module_is_not_a_dotted_name_is_not_compiled(tmp_path, monkeypatch):
    """The numba module imports each block class by module and name: a plug-in whose module name
    is hostile (registered in ``sys.modules`` under it) is named and left to the Python backend."""
    import types

    from runner.backends import BackendError, compile_with
    from runner.block import Block, Port, register
    from runner.diagram import load

    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("BLOCKRUN_CACHE_DIR", str(tmp_path / "cache"))
    evil = 'os\nopen("PWNED","w")#'
    mod = types.ModuleType(evil)

    class Twice(Block):
        inputs = (Port("u"),)
        outputs = (Port("y"),)

        def output(self, t, x, u, p):
            return (2.0 * u[0],)

    Twice.__module__ = evil
    mod.Twice = Twice
    monkeypatch.setitem(sys.modules, evil, mod)
    type_name = '_hostile_twice\nopen("PWNED","w")#\u2028'  # a plug-in's type name is text too
    register(type_name)(Twice)
    d = {
        "name": "twice",
        "sim": {"t_end": 0.01, "dt": 1e-3},
        "blocks": {"s": {"type": "step"}, "b": {"type": type_name}},
        "connections": [{"from": "s.y", "to": "b.u"}],
    }
    said: list[str] = []
    comp = compile_with(load(d), "auto", say=said.append)
    assert getattr(comp, "backend", "python") == "python"
    assert len(said) == 1 and "block b (_hostile_twice" in said[0] and "dotted identifiers" in said[0]
    from runner.engine import run

    res = run(comp)  # the Python loop, its comment naming the type escaped
    np.testing.assert_array_equal(res["b.y"][:, 0], np.full(11, 2.0))
    import io
    import tokenize

    code_names = {
        t.string
        for t in tokenize.generate_tokens(io.StringIO(comp.source).readline)
        if t.type == tokenize.NAME
    }
    assert "open" not in code_names and "PWNED" not in code_names  # only in a comment, escaped
    with pytest.raises(BackendError, match="dotted identifiers"):
        compile_with(load(d), "numba")
    assert not (tmp_path / MARK).exists()
    assert not list((tmp_path / "cache").glob("*.py")) if (tmp_path / "cache").exists() else True


# -- shells ---------------------------------------------------------------------------------------


class _FakePopen:
    calls: list = []

    def __init__(self, args, **kw):
        _FakePopen.calls.append((args, kw))
        self.returncode = 1

    def poll(self):
        return 1

    def kill(self):
        pass

    def wait(self, timeout=None):
        return 1


def test_the_viewer_is_started_without_a_shell_and_without_the_user_s_path(tmp_path, monkeypatch):
    """``--spawn`` / ``--serve``: an argument list (no shell), holding no user text; ``blockrun
    view`` passes the recording as an absolute path (never read as an option)."""
    from runner import view as view_mod
    from runner.recording import viewer

    _FakePopen.calls = []
    monkeypatch.setattr(viewer.subprocess, "Popen", _FakePopen)
    monkeypatch.setattr(viewer, "rerun_binary", lambda: "/usr/bin/rerun-fake")
    monkeypatch.setenv("DISPLAY", ":0")
    warned: list[str] = []
    rrd = tmp_path / f"{HOSTILE.replace('/', '_')}.rrd"
    for mode in ("spawn", "serve"):
        assert viewer.start_viewer(mode, rrd, warned.append) is None  # the fake exits at once
    assert len(_FakePopen.calls) == 2
    for args, kw in _FakePopen.calls:
        assert isinstance(args, list) and not kw.get("shell")
        assert all("PWNED" not in a and str(tmp_path) not in a for a in args)
    cmd = view_mod.viewer_command("/usr/bin/rerun-fake", Path("--serve-web.rrd"), False, 9876, None)
    assert cmd[1] == str(Path.cwd() / "--serve-web.rrd")
    assert not (tmp_path / MARK).exists()


def test_graphviz_gets_the_drawing_on_stdin_never_a_name_on_its_command_line(tmp_path, monkeypatch):
    from runner import draw

    calls = []

    class Done:
        returncode, stdout, stderr = 0, b"<svg></svg>", b""

    def fake_run(args, **kw):
        calls.append((args, kw))
        return Done()

    monkeypatch.setattr(draw.subprocess, "run", fake_run)
    monkeypatch.setattr(draw.shutil, "which", lambda name: "/usr/bin/dot")
    from runner.diagram import load

    system = load(_ramp(views=[{"name": HOSTILE, "signals": ["i.y"]}]))
    target = tmp_path / "x.svg"
    assert draw.render(draw.picture(system), target, engine="graphviz") == "graphviz"
    ((args, kw),) = calls
    assert args == ["dot", "-Tsvg"] and not kw.get("shell")


LABEL_BLOCK = '''
from runner.block import Block, BlockParams, Port, param, register


@register("_hostile_label")
class Label(Block):
    """y = the length of a free text parameter (text a user writes, reaching the loop as data)."""

    class Params(BlockParams):
        label: str = param("x", "-", "any text")

    outputs = (Port("y"),)

    def prepare(self, params, dt):
        return {"label": params.label, "n": float(len(params.label))}

    def output(self, t, x, u, p):
        return (p.n + 0.0 * len(p.label),)
'''


def _label_plugin(tmp_path: Path, monkeypatch) -> None:
    """In ``tmp_path``: a private cache, and LABEL_BLOCK as the importable module hostile_label_blocks."""
    import importlib

    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("BLOCKRUN_CACHE_DIR", str(tmp_path / "cache"))
    (tmp_path / "hostile_label_blocks.py").write_text(LABEL_BLOCK)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, "hostile_label_blocks", raising=False)  # registers afresh
    importlib.import_module("hostile_label_blocks")


def test_a_hostile_string_parameter_is_data_under_both_backends(tmp_path, monkeypatch, capsys):
    """A string parameter (in the YAML and from ``--set``) reaches the loops as data: the numba
    loop takes it as a constant argument, the Python loop in its parameters, ``--code`` as a
    checked literal in ``SETS``; the block sees exactly the text."""
    _label_plugin(tmp_path, monkeypatch)
    d = {
        "name": "label",
        "sim": {"t_end": 0.01, "dt": 1e-3},
        "blocks": {"b": {"type": "_hostile_label", "params": {"label": HOSTILE}}},
    }
    path = _write(tmp_path / "label.yaml", d)
    other = 'y"""\';open("PWNED","w")#$(touch PWNED)\\{}'  # one line: --set reads its value as YAML
    for backend in ("python", "numba"):
        out = tmp_path / f"out_{backend}"
        argv = [str(path), "--backend", backend, "--no-rerun", "--no-plots", "--quiet", "--out", str(out)]
        assert main(argv) == 0
        assert Results.load(out / "results.npz")["b.y"][-1, 0] == len(HOSTILE)
        assert main(argv + ["--set", f"b.label={other}"]) == 0
        assert Results.load(out / "results.npz")["b.y"][-1, 0] == len(other)
    assert main(["graph", "--code", str(path), "--set", f"b.label={other}"]) == 0
    code = capsys.readouterr().out
    sets = next(n for n in ast.parse(code).body if isinstance(n, ast.Assign) and n.targets[0].id == "SETS")
    assert ast.literal_eval(sets.value) == {"b.label": other}
    assert not (tmp_path / MARK).exists()


def test_hostile_variant_values_of_a_study_name_no_file_outside_its_folder(tmp_path, monkeypatch, capsys):
    """A study's variant names come from its listed values and name its chunk and recording files.
    Before: a string value ``../../x`` made a variant named ``lab_../../x``; the chunk store refused
    the path with a traceback (exit 1) after the first chunk had run. Now every value is a plain
    part of a file name (the text kept in the variant's settings), and the study runs."""
    _label_plugin(tmp_path, monkeypatch)
    d = {"name": "label", "sim": {"t_end": 0.01, "dt": 1e-3}, "blocks": {"b": {"type": "_hostile_label"}}}
    _write(tmp_path / "label.yaml", d)
    values = ["../../x", "/abs/y", "..", HOSTILE, "plain"]
    study = {
        "name": "hostile_study",
        "diagram": "label.yaml",
        "seeds": {"test": [1, 1]},
        "variants": {"lab": {"b.label": values}},
        "reference": "lab_plain",
        "signals": {"signal": "b.y"},
        "measures": ["peak"],
    }
    s = _write(tmp_path / "s.yaml", study)
    out = tmp_path / "o"
    for cmd in (["study", str(s), "--out", str(out), "-q", "--blocks", "hostile_label_blocks"],):
        assert main(cmd + ["--record"]) == 0, capsys.readouterr().err
    data = json.loads((out / "study.json").read_text())
    names = list(data["variants"])
    assert len(set(names)) == len(values) and "lab_plain" in names
    assert all(re.fullmatch(r"[A-Za-z0-9_.+\-]+", n) and not n.startswith(".") for n in names), names
    # each variant ran its own text, kept whole: peak of b.y is the length of its label
    for value in values:
        (name,) = [n for n, sets in data["variants"].items() if sets["b.label"] == value]
        assert data["measures"][name]["all.peak"] == [float(len(value))], (name, data["measures"][name])
    # every file is inside the output folder, named by plain words
    for f in out.rglob("*"):
        assert f.resolve().is_relative_to(out.resolve())
        assert re.fullmatch(r"[A-Za-z0-9_.+\-]+", f.name), f.name
    assert sorted(p.name for p in out.glob("record_*.rrd")) == sorted(f"record_{n}.rrd" for n in names)
    assert not (tmp_path / MARK).exists() and not (tmp_path.parent / "x").exists()
