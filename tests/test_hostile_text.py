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
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from runner.cli import main
from runner.results import Results

MARK = "PWNED"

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
