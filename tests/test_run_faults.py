"""Faults against the real ``blockrun`` command (issue 9): a kill mid-run or in the save, a late
Ctrl-C, a full disk, two runs into one folder. Each checks that the folder holds the earlier run's
files, whole and as its manifest lists them, or the new run's, complete; never a mix.

The child is ``tests/blockrun_child.py``: the real ``runner.cli.main`` with a pause or a fault at a
chosen moment. The runs are short (an oscillator, 10 000 steps).
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from runner.cli import STAGING
from runner.outdir import MANIFEST, verify

HERE = Path(__file__).resolve().parent
CHILD = HERE / "blockrun_child.py"
BLOCKRUN = Path(sys.executable).with_name("blockrun")


def _diagram(tmp: Path, t_end: float = 10.0) -> Path:
    """x'' = -4 x + k sin(2 pi t): 10 000 steps, a views PNG and an .rrd; k tags the run."""
    d = {
        "name": "osc",
        "sim": {"t_end": t_end, "dt": 1e-3},
        "blocks": {
            "src": {"type": "sine", "params": {"amplitude": 1.0, "frequency_hz": 1.0}},
            "k": {"type": "gain", "params": {"k": 1.0}},
            "v": {"type": "integrator", "params": {"x0": 0.0}},
            "x": {"type": "integrator", "params": {"x0": 1.0}},
            "g": {"type": "gain", "params": {"k": -4.0}},
            "s": {"type": "sum", "params": {"signs": "++"}},
        },
        "connections": [
            {"from": "src.y", "to": "k.u"},
            {"from": "k.y", "to": "s.u1"},
            {"from": "g.y", "to": "s.u2"},
            {"from": "s.y", "to": "v.u"},
            {"from": "v.y", "to": "x.u"},
            {"from": "x.y", "to": "g.u"},
        ],
        "views": [{"name": "x", "signals": ["x.y"]}],
    }
    p = tmp / "osc.yaml"
    p.write_text(yaml.safe_dump(d, sort_keys=False))
    return p


def _run(args: list[str], **kw) -> subprocess.CompletedProcess:
    return subprocess.run([str(BLOCKRUN), *args], capture_output=True, text=True, timeout=120, **kw)


def _child(stage: str, action: str, args: list[str], env: dict | None = None) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, str(CHILD), stage, action, "--", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )


def _wait_for(proc: subprocess.Popen, stage: str) -> None:
    """Read the child's stderr until it announces ``AT <stage>``."""
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        line = proc.stderr.readline()
        if line.strip() == f"AT {stage}":
            return
        if not line and proc.poll() is not None:
            break
    proc.kill()
    pytest.fail(f"the child never reached {stage} (exit {proc.poll()}): {proc.stderr.read()}")


def _tag_of(folder: Path) -> float:
    """The run's tag: the --set k.k it ran with, read back from the data (x.y differs by k)."""
    man = yaml.safe_load((folder / MANIFEST).read_text())
    return float(man["overrides"].get("k.k", 1.0))


def _x_of(k: float, tmp: Path) -> np.ndarray:
    """x.y of a clean run with gain k, in this process: the reference of a tag."""
    from runner.diagram import load
    from runner.engine import compile_system, run

    return run(compile_system(load(_diagram(tmp), sets={"k.k": k})))["x.y"]


def _assert_whole(folder: Path, k: float, tmp: Path, killed: bool = False) -> None:
    """The folder is exactly one complete run with gain k: manifest, files, data, nothing else
    (but the private staging folder of a run ``killed`` meanwhile, removed by the next run)."""
    assert verify(folder) == [], verify(folder)
    man = yaml.safe_load((folder / MANIFEST).read_text())
    assert _tag_of(folder) == k
    listed = set(man["files"])
    assert {"results.npz", "osc_views.png", "osc.rrd"} <= listed, listed
    left = {p.name for p in folder.iterdir()} - listed - {MANIFEST, ".blockrun.lock"}
    if killed:
        left = {n for n in left if not (n.startswith(STAGING) and (folder / n).is_dir())}
    assert not left, f"files of no run in the folder: {left}"
    with np.load(folder / "results.npz") as z:
        np.testing.assert_array_equal(z["x.y"], _x_of(k, tmp))
    assert (folder / "osc_views.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.fixture
def folder_with_a(tmp_path):
    """A folder holding a complete run A (k = 1)."""
    out = tmp_path / "out"
    r = _run([str(_diagram(tmp_path)), "--out", str(out), "--set", "k.k=1", "-q"])
    assert r.returncode == 0, r.stderr
    _assert_whole(out, 1.0, tmp_path)
    return out


@pytest.mark.parametrize("stage", ["midrun", "save", "commit"])
def test_sigkill_keeps_the_earlier_run_and_the_next_run_completes(folder_with_a, tmp_path, stage):
    out = folder_with_a
    p = _child(stage, "wait", [str(_diagram(tmp_path)), "--out", str(out), "--set", "k.k=2", "-q"])
    _wait_for(p, stage)
    p.send_signal(signal.SIGKILL)
    p.wait(timeout=30)
    p.stderr.close()
    p.stdout.close()
    # what the killed run left is only its private staging folder, never a file of run A changed
    assert verify(out) == []
    assert _tag_of(out) == 1.0
    with np.load(out / "results.npz") as z:
        np.testing.assert_array_equal(z["x.y"], _x_of(1.0, tmp_path))
    r = _run([str(_diagram(tmp_path)), "--out", str(out), "--set", "k.k=3", "-q"])
    assert r.returncode == 0, r.stderr
    _assert_whole(out, 3.0, tmp_path)  # the leftovers of the killed run are gone too


def test_ctrl_c_during_the_save_keeps_the_earlier_run(folder_with_a, tmp_path):
    out = folder_with_a
    p = _child("save", "int", [str(_diagram(tmp_path)), "--out", str(out), "--set", "k.k=2", "-q"])
    _, err = p.communicate(timeout=60)
    assert p.returncode == 1 and "interrupted" in err and "Traceback" not in err, err
    _assert_whole(out, 1.0, tmp_path)


def test_injected_enospc_in_the_save_keeps_the_earlier_run(folder_with_a, tmp_path):
    out = folder_with_a
    p = _child("save", "enospc", [str(_diagram(tmp_path)), "--out", str(out), "--set", "k.k=2", "-q"])
    _, err = p.communicate(timeout=60)
    lines = [ln for ln in err.splitlines() if ln != "AT save"]
    assert p.returncode == 1 and len(lines) == 1, err
    assert lines[0].startswith("error: ") and "no space left" in lines[0], err
    _assert_whole(out, 1.0, tmp_path)


def _mount_tmpfs(where: Path, size: str) -> bool:
    where.mkdir()
    if os.geteuid() != 0 or not shutil.which("mount"):
        return False
    p = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where)], capture_output=True
    )
    return p.returncode == 0


def _fill(path: Path) -> None:
    """Fill the device of ``path`` to the last byte (64 KiB blocks, then smaller ones: a file that
    fits in what 64 KiB blocks leave would otherwise be saved)."""
    with open(path, "wb", buffering=0) as f:
        for block in (65536, 4096, 512, 1):
            try:
                while True:
                    f.write(b"\0" * block)
            except OSError:
                pass
    with pytest.raises(OSError):
        with open(path, "ab", buffering=0) as f:
            f.write(b"\0")


def test_a_full_tmpfs_refuses_the_run_before_it_and_keeps_the_earlier_run(tmp_path):
    """A real full device: a run that fits, then one that cannot fit (exit 2 before simulating),
    then one during which the disk fills up (its save fails: exit 1); run A stays whole."""
    disk = tmp_path / "disk"
    if not _mount_tmpfs(disk, "6m"):
        pytest.skip("cannot mount a tmpfs here; test_injected_enospc_in_the_save covers the writer")
    try:
        out = disk / "out"
        r = _run([str(_diagram(tmp_path, t_end=2.0)), "--out", str(out), "--set", "k.k=1", "-q"])
        assert r.returncode == 0, r.stderr
        r = _run([str(_diagram(tmp_path, t_end=300.0)), "--out", str(out), "--set", "k.k=2", "-q"])
        assert r.returncode == 2 and "free" in r.stderr and len(r.stderr.splitlines()) == 1, r.stderr
        assert verify(out) == [] and _tag_of(out) == 1.0
        # the disk fills up while a run is under way: its save fails, run A stays whole
        gate = tmp_path / "gate"
        p = _child(
            "midrun",
            "gate",
            [str(_diagram(tmp_path, t_end=10.0)), "--out", str(out), "--set", "k.k=2", "-q"],
            env={**os.environ, "BLOCKRUN_GATE": str(gate)},
        )
        _wait_for(p, "midrun")
        _fill(disk / "filler")
        gate.touch()
        _, err = p.communicate(timeout=60)
        assert p.returncode == 1 and "Traceback" not in err, err
        # ours is one line; rerun's file sink logs its own ENOSPC lines before it (not ours to quiet)
        ours = [ln for ln in err.splitlines() if ln.startswith("error: ")]
        assert len(ours) == 1 and "no space left" in ours[0] and err.splitlines()[-1] == ours[0], err
        assert verify(out) == [] and _tag_of(out) == 1.0
        with np.load(out / "results.npz") as z:
            assert z["x.y"].shape[0] == 2001  # run A's (t_end 2 s), whole
    finally:
        subprocess.run(["umount", str(disk)], capture_output=True)


def test_a_second_run_into_a_held_folder_is_refused(folder_with_a, tmp_path):
    out = folder_with_a
    p = _child("midrun", "wait", [str(_diagram(tmp_path)), "--out", str(out), "--set", "k.k=2", "-q"])
    try:
        _wait_for(p, "midrun")
        r = _run([str(_diagram(tmp_path)), "--out", str(out), "--set", "k.k=3", "-q"])
        assert r.returncode == 2 and len(r.stderr.splitlines()) == 1, r.stderr
        assert str(p.pid) in r.stderr, r.stderr
    finally:
        p.kill()
        p.wait(timeout=30)
        p.stderr.close()
        p.stdout.close()
    _assert_whole(out, 1.0, tmp_path, killed=True)


def test_a_run_without_recording_leaves_no_rrd_of_the_earlier_run(folder_with_a, tmp_path):
    out = folder_with_a
    r = _run([str(_diagram(tmp_path)), "--out", str(out), "--set", "k.k=2", "--no-rerun", "--no-plots", "-q"])
    assert r.returncode == 0, r.stderr
    assert verify(out) == [] and _tag_of(out) == 2.0
    assert not (out / "osc.rrd").exists() and not (out / "osc_views.png").exists()
    with np.load(out / "results.npz") as z:
        np.testing.assert_array_equal(z["x.y"], _x_of(2.0, tmp_path))
