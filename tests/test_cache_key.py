"""The numba loop's cache key is the structure only (issue 17, point 3), and its folder is private.

A diagram with continuous states, two sample times, noise and matrix parameters is compiled once;
then its ``name:``, ``description:``, ``t_end``, ``dt``, seed, a gain, the Kalman filter's noise
figures (which change its prepared matrices), ``log_every``, the ``recording:`` section and the
``limits:`` are changed one at a time, and it is run as a batch of seeds and of matrices. Each must load the same module file (the key) and compile nothing new
(the compiled dispatcher keeps its one overload), and give the Python backend's numbers bit for
bit (the reference).

The cache folder's checks (issue 18): numba's index is a pickle and the loop a module, so a folder
or a loop file that another user owns or can write is refused in one line naming
``$BLOCKRUN_CACHE_DIR`` (exit 2), and a new folder is created with mode 0o700.
"""

from __future__ import annotations

import copy
import os
import stat

import numpy as np
import pytest

from runner.api import simulate
from runner.backends.numba_backend import UnsafeCacheError, compile_numba
from runner.cli import main
from runner.diagram import load
from runner.engine import run

BASE = {
    "name": "keyed",
    "description": "a structure to key",
    "sim": {"t_end": 0.05, "dt": 5e-4, "solver": "rk4", "seed": 3},
    "blocks": {
        "ref": {"type": "sine", "params": {"amplitude": 2.0, "frequency_hz": 3.0}},
        "acc": {"type": "accelerometer", "params": {"std": 0.05}},
        "acc2": {"type": "accelerometer", "params": {"std": 0.05}},
        "kf": {"type": "kalman_filter", "params": {"sample_time": 0.001}},
        "plant": {"type": "transfer_function", "params": {"num": [1.0], "den": [0.5, 1.0]}},
        "sensor": {"type": "zero_order_hold", "params": {"sample_time": 0.005}},
        "err": {"type": "sum", "params": {"signs": "+-"}},
        "ki": {"type": "gain", "params": {"k": 0.7}},
    },
    "connections": [
        {"from": "ref.y", "to": "acc.a"},
        {"from": "ref.y", "to": "acc2.a"},
        {"from": "acc.m", "to": "kf.m1"},
        {"from": "acc2.m", "to": "kf.m2"},
        {"from": "sensor.y", "to": "kf.m3"},
        {"from": "ref.y", "to": "err.u1"},
        {"from": "sensor.y", "to": "err.u2"},
        {"from": "err.y", "to": "ki.u"},
        {"from": "ki.y", "to": "plant.u"},
        {"from": "plant.y", "to": "sensor.u"},
    ],
}


def _set(d: dict, path: str, value) -> dict:
    d = copy.deepcopy(d)
    *head, last = path.split(".")
    at = d
    for k in head:
        at = at.setdefault(k, {})
    at[last] = value
    return d


CHANGES = [
    ("name", "renamed"),
    ("description", "another text"),
    ("sim.t_end", 0.03),
    ("sim.dt", 2.5e-4),  # the sample times stay multiples of the step: 4 and 20 steps
    ("sim.dt", 1e-3),  # ... now 1 and 5 steps
    ("sim.seed", 11),
    ("blocks.ki.params.k", 1.9),
    ("blocks.kf.params.sigma_pseudo", 0.02),  # the filter's prepared R
    ("blocks.kf.params.sigma_acc_s", 0.3),  # ... and Q
    ("blocks.acc.params.std", 0.5),
    ("sim.log_every", 3),
    ("recording", {"rate_hz": 100, "signals": ["kf.*"]}),
    ("limits", {"ki.y": [-100.0, 100.0]}),
    ("sweep", {"params": {"sim.seed": [1, 2, 5]}}),  # a batch of seeds
    ("sweep", {"params": {"kf.sigma_pseudo": [0.01, 0.1]}}),  # a batch of matrices
]


def _same_bits(a, b) -> None:
    assert sorted(a.signals) == sorted(b.signals)
    for name, x in a.signals.items():
        np.testing.assert_array_equal(x, b.signals[name], err_msg=name)


def test_only_the_structure_keys_the_compiled_loop(tmp_path, monkeypatch):
    monkeypatch.setenv("BLOCKRUN_CACHE_DIR", str(tmp_path))
    first = compile_numba(load(BASE))
    assert not first.cache_hit
    fn = first.chunk_fn
    assert len(fn.overloads) == 1
    _same_bits(run(first), simulate(BASE, backend="python"))
    for path, value in CHANGES:
        d = _set(BASE, path, value)
        comp = compile_numba(load(d))
        assert comp.path == first.path, path  # the same source: the same key and module
        assert comp.cache_hit, path
        assert comp.chunk_fn is fn and len(fn.overloads) == 1, f"{path}: compiled again"
        nb = run(comp)
        _same_bits(nb, simulate(d, backend="python"))
    assert sorted(p.name for p in tmp_path.glob("*.py")) == [first.path.name]


def test_a_cold_process_finds_the_loop_of_another_name_and_step(tmp_path, monkeypatch):
    """Across processes: numba's on-disk cache answers a run of another name and dt (no compile)."""
    import subprocess
    import sys

    monkeypatch.setenv("BLOCKRUN_CACHE_DIR", str(tmp_path))
    code = (
        "import sys, json; sys.path.append({tests!r}); from test_cache_key import TINY, _set;"
        "from runner.backends.numba_backend import compile_numba; from runner.diagram import load;"
        "d = _set(_set(TINY, 'name', sys.argv[1]), 'sim.dt', float(sys.argv[2]));"
        "c = compile_numba(load(d)); print(json.dumps([c.cache_hit, c.path.name, len(c.chunk_fn.stats.cache_misses)]))"
    ).format(tests=os.path.dirname(__file__))
    import json

    out = []
    for name, dt in (("one", "1e-3"), ("two", "5e-4")):
        done = subprocess.run(
            [sys.executable, "-c", code, name, dt], capture_output=True, text=True, timeout=600, check=False
        )
        assert done.returncode == 0, done.stderr
        out.append(json.loads(done.stdout.splitlines()[-1]))
    assert out[0][0] is False and out[1][0] is True
    assert out[0][1] == out[1][1]
    assert out[1][2] == 0  # numba's cache had the machine code: nothing compiled


# -- the folder ------------------------------------------------------------------------------------

TINY = {
    "name": "tiny",
    "sim": {"t_end": 0.01, "dt": 1e-3},
    "blocks": {"s": {"type": "sine"}, "g": {"type": "gain", "params": {"k": 3.0}}},
    "connections": [{"from": "s.y", "to": "g.u"}],
}


def test_a_new_cache_folder_is_private(tmp_path, monkeypatch):
    folder = tmp_path / "a" / "cache"
    monkeypatch.setenv("BLOCKRUN_CACHE_DIR", str(folder))
    compile_numba(load(TINY))
    assert stat.S_IMODE(os.stat(folder).st_mode) == 0o700
    assert stat.S_IMODE(os.stat(folder / "__pycache__").st_mode) == 0o700
    for f in list(folder.iterdir()) + list((folder / "__pycache__").iterdir()):
        assert not os.stat(f).st_mode & 0o022, f


@pytest.mark.parametrize("mode", [0o777, 0o775, 0o757])
def test_a_cache_folder_others_can_write_is_refused(tmp_path, monkeypatch, mode):
    folder = tmp_path / "cache"
    folder.mkdir()
    os.chmod(folder, mode)
    monkeypatch.setenv("BLOCKRUN_CACHE_DIR", str(folder))
    with pytest.raises(UnsafeCacheError) as e:
        compile_numba(load(TINY))
    text = str(e.value)
    assert "BLOCKRUN_CACHE_DIR" in text and f"chmod go-w {folder}" in text and f"{mode:o}" in text
    assert "\n" not in text
    assert list(folder.iterdir()) == []  # nothing written into it, nothing loaded from it


def test_a_loop_file_others_can_write_is_refused(tmp_path, monkeypatch):
    monkeypatch.setenv("BLOCKRUN_CACHE_DIR", str(tmp_path))
    d = _set(TINY, "blocks.g2", {"type": "gain"})  # a structure of this test's own (compiled here)
    d["connections"].append({"from": "g.y", "to": "g2.u"})
    first = compile_numba(load(d))
    index = next((tmp_path / "__pycache__").glob("*.nbi"))
    os.chmod(index, 0o666)
    with pytest.raises(UnsafeCacheError, match=f"chmod go-w {index}"):
        compile_numba(load(d))
    os.chmod(index, 0o644)
    os.chmod(first.path, 0o646)
    with pytest.raises(UnsafeCacheError, match="writable by its group or by other users"):
        compile_numba(load(d))


def test_a_cache_folder_of_another_user_is_refused(tmp_path, monkeypatch):
    """The owner check (as root in this sandbox every folder is ours: the uid is pretended)."""
    folder = tmp_path / "cache"
    folder.mkdir(mode=0o700)
    monkeypatch.setenv("BLOCKRUN_CACHE_DIR", str(folder))
    real = os.getuid()
    monkeypatch.setattr(os, "getuid", lambda: real + 4242)
    with pytest.raises(
        UnsafeCacheError, match=f"belongs to another user \\(uid {real}, not {real + 4242}\\)"
    ):
        compile_numba(load(TINY))


def test_a_symlinked_cache_folder_of_another_user_is_refused(tmp_path, monkeypatch):
    target = tmp_path / "theirs"
    target.mkdir(mode=0o700)
    link = tmp_path / "cache"
    link.symlink_to(target)
    monkeypatch.setenv("BLOCKRUN_CACHE_DIR", str(link))
    real_stat, uid = os.stat, os.getuid()

    def stat_as_theirs(p, *a, **kw):  # the link's target belongs to someone else
        st = real_stat(p, *a, **kw)
        if os.path.realpath(p) == str(target) and kw.get("follow_symlinks", True):
            return os.stat_result((st.st_mode, st.st_ino, st.st_dev, st.st_nlink, uid + 7) + tuple(st)[5:])
        return st

    monkeypatch.setattr(os, "stat", stat_as_theirs)
    with pytest.raises(UnsafeCacheError, match="belongs to another user"):
        compile_numba(load(TINY))


def test_the_command_line_says_it_in_one_line_and_exits_2(tmp_path, monkeypatch, capsys):
    import yaml

    folder = tmp_path / "cache"
    folder.mkdir()
    os.chmod(folder, 0o777)
    monkeypatch.setenv("BLOCKRUN_CACHE_DIR", str(folder))
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(TINY))
    for backend in ("numba", "auto"):
        rc = main([str(path), "--backend", backend, "--no-rerun", "--no-plots", "--out", str(tmp_path / "o")])
        err = capsys.readouterr().err.strip().splitlines()
        assert rc == 2 and len(err) == 1, err
        assert (
            err[0].startswith(f"error: {folder}: the numba cache folder is writable")
            and "BLOCKRUN_CACHE_DIR" in err[0]
        )
