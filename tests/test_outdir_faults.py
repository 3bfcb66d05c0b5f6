"""Faults against runner.outdir: SIGKILL and Ctrl-C mid-write and during the save, a full disk,
two runs into one folder. Each asserts that the folder holds the earlier run complete or the new
run complete (checked file by file against what each run wrote), never a mix.

The writer is tests/outdir_child.py in a child process (the files of one run, tagged A or B).
"""

from __future__ import annotations

import errno
import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import uuid
from pathlib import Path

import numpy as np
import pytest

from runner.outdir import MANIFEST, OutputFolder, OutputFolderError, preflight, verify

CHILD = Path(__file__).parent / "outdir_child.py"
sys.path.insert(0, str(Path(__file__).parent))
from outdir_child import npz_bytes, tag_value  # noqa: E402

RUN_FILES = ("results.npz", "metrics.json", "run.png", "run.rrd")


def start(*args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, str(CHILD), *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


def run_child(*args: str) -> subprocess.CompletedProcess:
    p = subprocess.run([sys.executable, str(CHILD), *args], capture_output=True, text=True, timeout=120)
    return p


def wait_for(proc: subprocess.Popen, word: str) -> None:
    line = proc.stdout.readline()
    err = proc.stderr.read() if proc.poll() is not None else ""
    assert line.startswith(word), f"child said {line!r}; stderr: {err}"


def expected(tag: str, size: int = 200_000) -> dict[str, str]:
    """sha256 of each file run ``tag`` writes, computed here, not read from the folder."""
    h = lambda b: hashlib.sha256(b).hexdigest()  # noqa: E731
    return {
        "results.npz": h(npz_bytes(tag, size)),
        "metrics.json": h(json.dumps({"tag": tag}, indent=1, allow_nan=False).encode()),
        "run.png": h(f"png of {tag}".encode()),
        "run.rrd": h(f"rrd of {tag}".encode() * 100),
    }


def state(folder: Path) -> str:
    """'A' or 'B' when the visible files are exactly run A's or run B's; else a description."""
    have = {
        n: hashlib.sha256((folder / n).read_bytes()).hexdigest() for n in RUN_FILES if (folder / n).exists()
    }
    for tag in ("A", "B"):
        if have == expected(tag):
            with np.load(folder / "results.npz") as z:  # loadable, and the values are the run's
                assert np.all(z["x"] == tag_value(tag))
            return tag
    return f"a mix: {sorted(have)}"


@pytest.fixture()
def folder_with_a(tmp_path):
    folder = tmp_path / "out"
    p = run_child("write", str(folder), "A")
    assert p.returncode == 0 and "COMMITTED" in p.stdout, p.stderr
    assert state(folder) == "A" and verify(folder) == []
    return folder


def kill_at(folder: Path, stage: str) -> None:
    proc = start("write", str(folder), "B", "--stop-at", stage)
    try:
        wait_for(proc, f"AT {stage}")
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == -signal.SIGKILL


def reopen(folder: Path) -> None:
    """What the next run does first: lock, complete or drop an unfinished commit, sweep temporaries."""
    with OutputFolder(folder):
        pass


@pytest.mark.parametrize("stage", ["midwrite", "staged"])
def test_sigkill_before_the_commit_keeps_the_earlier_run(folder_with_a, stage):
    folder = folder_with_a
    kill_at(folder, stage)
    assert state(folder) == "A" and verify(folder) == []
    assert any(".tmp-" in p.name for p in folder.iterdir()), "the kill came too late to test anything"
    reopen(folder)
    assert state(folder) == "A" and not any(".tmp-" in p.name for p in folder.iterdir())
    p = run_child("write", str(folder), "B")  # the folder is usable again, the lock gone with the process
    assert p.returncode == 0, p.stderr
    assert state(folder) == "B" and verify(folder) == []


@pytest.mark.parametrize("stage", ["journal", "replace", "manifest"])
def test_sigkill_during_the_save_is_completed_by_the_next_run(folder_with_a, stage):
    folder = folder_with_a
    kill_at(folder, stage)
    if stage == "replace":  # one file renamed, the others not: on disk now, the journal says so
        assert state(folder).startswith("a mix")
        assert "an unfinished commit (.manifest.pending.json)" in verify(folder)
    reopen(folder)
    assert state(folder) == "B" and verify(folder) == []
    man = json.loads((folder / MANIFEST).read_text())
    assert man["tag"] == "B" and man["status"] == "ok" and man["seed"] == 7


def test_ctrl_c_mid_write_keeps_the_earlier_run_and_no_temporaries(folder_with_a):
    folder = folder_with_a
    proc = start("write", str(folder), "B", "--stop-at", "midwrite", "--signal", "INT")
    out, err = proc.communicate(timeout=60)
    assert proc.returncode != 0 and "KeyboardInterrupt" in err and "COMMITTED" not in out
    assert state(folder) == "A" and verify(folder) == []
    assert sorted(p.name for p in folder.iterdir()) == sorted(RUN_FILES + (MANIFEST,))


def test_ctrl_c_during_the_renames_finishes_them(folder_with_a):
    folder = folder_with_a
    proc = start("write", str(folder), "B", "--stop-at", "replace", "--signal", "INT")
    out, err = proc.communicate(timeout=60)
    assert proc.returncode != 0 and "KeyboardInterrupt" in err
    assert state(folder) == "B" and verify(folder) == []


def test_no_plots_run_leaves_no_png_of_the_earlier_run(folder_with_a):
    folder = folder_with_a
    p = run_child("write", str(folder), "B", "--no-plots")
    assert p.returncode == 0, p.stderr
    assert not (folder / "run.png").exists() and verify(folder) == []
    assert json.loads((folder / MANIFEST).read_text())["removed"] == ["run.png"]


def test_a_second_run_into_a_held_folder_is_refused(tmp_path):
    folder = tmp_path / "out"
    holder = start("hold", str(folder))
    try:
        wait_for(holder, "LOCKED")
        with pytest.raises(OutputFolderError) as info:
            with OutputFolder(folder):
                pass
        msg = str(info.value)
        assert f"pid {holder.pid}: blockrun hold" in msg and "in use by another run" in msg
        p = run_child("write", str(folder), "B")  # another process: refused too, nothing written
        assert p.returncode != 0 and f"pid {holder.pid}" in p.stderr
        assert not (folder / MANIFEST).exists()
    finally:
        holder.kill()
        holder.wait()
    with OutputFolder(folder):  # the lock went with the process
        pass


# ---------------------------------------------------------------------------------------------
# A real full disk: a small tmpfs, where this test may mount one (root in a container)
# ---------------------------------------------------------------------------------------------


@pytest.fixture()
def small_tmpfs(tmp_path):
    mnt = tmp_path / f"tmpfs-{uuid.uuid4().hex[:6]}"
    mnt.mkdir()
    if shutil.which("mount") is None:
        pytest.skip("no mount here; the injected ENOSPC test (test_outdir.py) covers the writer")
    p = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=4m", "tmpfs", str(mnt)], capture_output=True)
    if p.returncode != 0:
        pytest.skip("cannot mount a tmpfs here; the injected ENOSPC test (test_outdir.py) covers the writer")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


def test_a_full_disk_during_the_save_keeps_the_earlier_run(small_tmpfs):
    folder = small_tmpfs / "out"
    p = run_child("write", str(folder), "A", "--size", "20000")  # ~320 kB of results
    assert p.returncode == 0, p.stderr
    sha_a = {n: hashlib.sha256((folder / n).read_bytes()).hexdigest() for n in RUN_FILES}
    assert sha_a == expected("A", 20000)
    p = run_child(
        "write", str(folder), "B", "--size", "250000"
    )  # 4 MB: passes preflight, no room at the write
    assert p.returncode != 0 and "No space left on device" in p.stderr
    assert {n: hashlib.sha256((folder / n).read_bytes()).hexdigest() for n in RUN_FILES} == sha_a
    assert verify(folder) == [] and not any(".tmp-" in q.name for q in folder.iterdir())


def test_preflight_finds_a_full_and_a_read_only_device(small_tmpfs):
    filler = small_tmpfs / "filler"
    with open(filler, "wb") as f:
        try:
            f.write(b"\0" * (8 << 20))
        except OSError as e:
            assert e.errno == errno.ENOSPC
    with pytest.raises(OutputFolderError) as info:
        preflight(small_tmpfs / "out")
    assert "no space left" in str(info.value) or "MB free" in str(info.value)
    filler.unlink()
    assert preflight(small_tmpfs / "out") > 0
    if subprocess.run(["mount", "-o", "remount,ro", str(small_tmpfs)], capture_output=True).returncode != 0:
        pytest.skip("cannot remount read-only here")
    with pytest.raises(OutputFolderError, match="read-only file system"):
        preflight(small_tmpfs / "out")
    assert os.path.isdir(small_tmpfs / "out")
