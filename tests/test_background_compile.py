"""No run waits for the compiler: under ``auto`` a structure whose loop is not cached runs on the
Python loop at once while a separate process compiles the loop for the next run
(runner/backends/background.py). The numbers do not depend on which loop ran: the first
(interpreted) run and the second (compiled, from the cache) run agree bit for bit.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from runner.backends import background as bg

ROOT = Path(__file__).resolve().parents[1]
MSD = ROOT / "diagrams" / "examples" / "msd.yaml"
pytestmark = pytest.mark.slow  # each test compiles a small loop once (a few seconds)


def _cli() -> list[str]:
    exe = Path(sys.executable).with_name("blockrun")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "runner.cli"]


def _env(cache: Path, **extra) -> dict:
    env = dict(os.environ, BLOCKRUN_BACKEND="auto", BLOCKRUN_CACHE_DIR=str(cache))
    env.update(extra)
    return env


def _run(out: Path, env: dict, *extra: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [*_cli(), str(MSD), "--out", str(out), "--no-plots", "--no-rerun", "--t-end", "2", *extra],
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
        cwd=ROOT,
    )


def _wait_marker(cache: Path, timeout: float = 300.0) -> Path:
    t0 = time.time()
    while time.time() - t0 < timeout:
        ok = list(cache.glob("*.ok"))
        if ok and not any(bg.compiling_since(p.stem.rsplit("_", 1)[-1]) for p in ok):
            return ok[0]
        time.sleep(0.2)
    raise AssertionError(f"no compiled loop after {timeout} s: {sorted(p.name for p in cache.iterdir())}")


def _arrays(npz: Path) -> dict[str, np.ndarray]:
    with np.load(npz, allow_pickle=False) as z:
        return {k: z[k] for k in z.files if z[k].dtype.kind == "f"}


def test_first_run_interpreted_while_compiling_then_cached_and_identical(tmp_path):
    cache = tmp_path / "cache"
    first = _run(tmp_path / "a", _env(cache))
    assert first.returncode == 0, first.stderr
    assert "compiles in the background" in first.stderr
    assert "backend python while numba compiles apart" in first.stdout
    assert not list(cache.glob("*.ok")) or "compiled, for the next run" in first.stdout
    _wait_marker(cache)
    second = _run(tmp_path / "b", _env(cache))
    assert second.returncode == 0, second.stderr
    assert "backend numba: compiled in" in second.stdout and "(from the cache)" in second.stdout
    a, b = _arrays(tmp_path / "a" / "results.npz"), _arrays(tmp_path / "b" / "results.npz")
    assert a.keys() == b.keys() and len(a) >= 7
    for k in a:
        assert np.array_equal(a[k], b[k], equal_nan=True), k
    # the log says it compiled once
    (log,) = cache.glob("*.log")
    assert log.read_text().count("compiled in") == 1


def test_one_compile_per_structure_at_a_time(tmp_path):
    cache = tmp_path / "cache"
    p1 = _run(tmp_path / "a", _env(cache))
    p2 = _run(tmp_path / "b", _env(cache))  # while the first one's compile runs
    assert p1.returncode == 0 and p2.returncode == 0, p1.stderr + p2.stderr
    _wait_marker(cache)
    (log,) = cache.glob("*.log")
    text = log.read_text()
    assert text.count("compiled in") == 1, text
    assert "already cached" not in text and "another process" not in text
    if "still compiling" not in p2.stdout:  # the compile may have been over by then
        assert "compiled, for the next run" in p2.stdout or "backend numba" in p2.stdout


def test_a_killed_compile_leaves_no_marker_and_the_next_run_compiles_again(tmp_path, monkeypatch):
    cache = tmp_path / "cache"
    monkeypatch.setenv("BLOCKRUN_CACHE_DIR", str(cache))
    key = "k" * 20
    recipe = {"source": str(MSD), "sets": {}, "t_end": 2.0, "dt": None, "plugins": []}
    since = bg.ensure_compiling(key, recipe)
    assert abs(since - time.time()) < 60
    assert bg.compiling_since(key) == pytest.approx(since)  # held from the start: no race
    t0 = time.time()
    pid = None
    while pid is None and time.time() - t0 < 60:
        pid = json.loads((cache / f"{key}.compiling").read_text() or "{}").get("pid")
        time.sleep(0.05)
    assert pid is not None
    os.killpg(pid, signal.SIGKILL)  # the child leads its own session
    t0 = time.time()
    while bg.compiling_since(key) is not None and time.time() - t0 < 30:
        time.sleep(0.05)
    assert bg.compiling_since(key) is None  # the kernel dropped the lock with the process
    assert not list(cache.glob("*.ok"))  # no half-written entry is trusted
    p = _run(tmp_path / "a", _env(cache))
    assert p.returncode == 0 and "compiles in the background" in p.stderr
    _wait_marker(cache)


def test_background_compile_off_compiles_before_the_run(tmp_path):
    cache = tmp_path / "cache"
    p = _run(tmp_path / "a", _env(cache, BLOCKRUN_BACKGROUND_COMPILE="0"))
    assert p.returncode == 0, p.stderr
    assert "backend numba: compiled in" in p.stdout and "(from the cache)" not in p.stdout
    assert not list(cache.glob("*.log"))


def test_progress_line_names_the_loop_and_the_compile_time(tmp_path, monkeypatch):
    from runner.cli import _Progress

    monkeypatch.setenv("BLOCKRUN_CACHE_DIR", str(tmp_path))
    key = "p" * 20
    held = bg._try_lock(bg._lock_path(key))
    held.write(json.dumps({"since": time.time() - 12.0}))
    held.flush()
    # the lock is per open file: a second open in this process does not get it either
    assert bg._try_lock(bg._lock_path(key)) is None
    label = _Progress(enabled=True, compiling=(key, 0.0)).label()
    assert "python loop" in label and "compiling for 12 s" in label
    held.close()
    assert "compiled for the next run" in _Progress(enabled=True, compiling=(key, 0.0)).label()
    assert _Progress(enabled=True).label() == ""


def test_a_run_longer_interpreted_than_the_compile_compiles_first(tmp_path):
    cache = tmp_path / "cache"
    p = _run(tmp_path / "a", _env(cache), "--t-end", "300")  # 300 000 steps: ~10 s interpreted
    assert p.returncode == 0, p.stderr
    assert "note: compiling the loop of this structure" in p.stderr
    assert "backend numba: compiled in" in p.stdout and "(from the cache)" not in p.stdout
    assert not list(cache.glob("*.log"))  # no background compile was needed


def test_python_first_decides_by_the_estimated_times(tmp_path):
    import yaml

    from runner.diagram import load

    first, py, cc = bg.python_first(load(ROOT / "diagrams" / "fig9.yaml"))
    assert first and py < cc  # one fig9 run: ~11 s interpreted against ~14 s to compile
    data = yaml.safe_load(MSD.read_text())
    data["sweep"] = {"params": {"k.k": [10.0 + i for i in range(100)]}}
    data["sim"]["t_end"] = 100.0
    first, py, cc = bg.python_first(load(data))
    assert not first and py > 10 * cc  # 100 variants of 100 000 steps: compile first


def test_a_first_run_that_takes_the_python_loop_imports_no_numba(tmp_path):
    """Finding that a structure is not cached needs its key and the cache folder, not numba (0.3 s
    to import): the interpreted first run of a small diagram costs what --backend python costs."""
    cache = tmp_path / "cache"
    code = (
        "import sys\nfrom runner import cli\n"
        f"rc = cli.main([{str(MSD)!r}, '--out', {str(tmp_path / 'a')!r}, '--no-plots', '--no-rerun', "
        "'--t-end', '2', '-q'])\n"
        "print(rc, 'numba' in sys.modules)\n"
    )
    p = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=300, env=_env(cache), cwd=ROOT
    )
    assert p.stdout.split() == ["0", "False"], (p.stdout, p.stderr)
    assert "compiles in the background" in p.stderr
    _wait_marker(cache)  # the compile apart did import numba, and its loop is the next run's
    second = _run(tmp_path / "b", _env(cache))
    assert "(from the cache)" in second.stdout, second.stdout
