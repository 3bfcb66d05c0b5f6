"""runner.outdir: names, the folder inside --out, preflight, the lock, atomic staged files, manifest."""

from __future__ import annotations

import errno
import hashlib
import json
import os
from pathlib import Path

import numpy as np
import pytest

from runner import outdir
from runner.errors import DiagramError
from runner.outdir import (
    LOCK_NAME,
    MANIFEST,
    MOVED_DIR,
    FolderLock,
    OutputFolder,
    OutputFolderError,
    atomic_path,
    check_name,
    preflight,
    resolve_out_dir,
    verify,
)


def sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def visible(folder: Path) -> set[str]:
    return {p.name for p in folder.iterdir() if not p.name.startswith(".")}


def hidden(folder: Path) -> set[str]:
    return {p.name for p in folder.iterdir() if p.name.startswith(".")}


# ---------------------------------------------------------------------------------------------
# Names and the folder
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["fig9", "fig9_linear_paper", "msd", "_x", "1", "é_α"])
def test_plain_names(name):
    assert check_name(name) == name


@pytest.mark.parametrize(
    "name",
    ["../../somewhere", "/etc", "a/b", "a.b", "..", ".", "", "a b", "x\x1b[2J", "a" * 101, 3, None, "-rf"],
)
def test_names_that_are_not_words(name):
    with pytest.raises(ValueError):
        check_name(name)


def test_resolve_default_folder(tmp_path):
    assert resolve_out_dir(tmp_path / "out", "fig9") == tmp_path / "out" / "fig9"


@pytest.mark.parametrize("name", ["../../somewhere", "/tmp/x", "a/../../b"])
def test_resolve_refuses_names_leading_out(tmp_path, name):
    with pytest.raises(OutputFolderError) as info:
        resolve_out_dir(tmp_path / "out", name)
    assert isinstance(info.value, DiagramError) and info.value.exit_code == 2
    assert "\n" not in str(info.value) and info.value.suggestion


def test_resolve_refuses_a_symlink_out_of_the_base(tmp_path):
    base, elsewhere = tmp_path / "out", tmp_path / "elsewhere"
    base.mkdir()
    elsewhere.mkdir()
    (base / "fig9").symlink_to(elsewhere)
    with pytest.raises(OutputFolderError, match="leads outside"):
        resolve_out_dir(base, "fig9")
    (base / "inner").mkdir()
    (base / "ok").symlink_to(base / "inner")  # a link that stays inside is fine
    assert resolve_out_dir(base, "ok") == base / "ok"


def test_base_itself_may_be_a_symlink(tmp_path):
    real = tmp_path / "data"
    real.mkdir()
    (tmp_path / "out").symlink_to(real)
    assert resolve_out_dir(tmp_path / "out", "fig9") == tmp_path / "out" / "fig9"


def test_explicit_out_is_the_users_choice(tmp_path):
    assert resolve_out_dir("out", "../../bad", tmp_path / "mine") == tmp_path / "mine"


# ---------------------------------------------------------------------------------------------
# Preflight
# ---------------------------------------------------------------------------------------------


def test_preflight_creates_the_folder_and_leaves_nothing(tmp_path):
    folder = tmp_path / "a" / "b"
    free = preflight(folder)
    assert folder.is_dir() and list(folder.iterdir()) == [] and free > 0


def test_preflight_a_file(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(OutputFolderError, match="is a file, not a folder"):
        preflight(f)


def test_preflight_a_parent_is_a_file(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(OutputFolderError, match="has a parent that is a file"):
        preflight(tmp_path / "file" / "sub")


def test_preflight_not_enough_space(tmp_path):
    st = os.statvfs(tmp_path)
    with pytest.raises(OutputFolderError, match="MB free"):
        preflight(tmp_path, need_bytes=st.f_bavail * st.f_frsize * 2)


def test_preflight_unwritable(tmp_path, monkeypatch):
    real_open = os.open

    def refuse(path, flags, *a):
        if ".blockrun-probe-" in str(path):
            raise PermissionError(errno.EACCES, "Permission denied", str(path))
        return real_open(path, flags, *a)

    monkeypatch.setattr(os, "open", refuse)
    with pytest.raises(OutputFolderError, match="is not writable"):
        preflight(tmp_path)


def test_preflight_errors_are_one_line(tmp_path):
    (tmp_path / "f").write_text("")
    with pytest.raises(OutputFolderError) as info:
        preflight(tmp_path / "f")
    msg = str(info.value)
    assert "\n" not in msg and msg == f"{tmp_path / 'f'}: is a file, not a folder; choose a folder with --out"


# ---------------------------------------------------------------------------------------------
# The lock
# ---------------------------------------------------------------------------------------------


def test_lock_names_its_holder_and_is_removed(tmp_path):
    with FolderLock(tmp_path, ["blockrun", "fig9.yaml"]):
        text = (tmp_path / LOCK_NAME).read_text()
        assert text == f"pid {os.getpid()}: blockrun fig9.yaml\n"
        with pytest.raises(OutputFolderError) as info:
            FolderLock(tmp_path).acquire()  # a second open file description: refused
        assert f"pid {os.getpid()}: blockrun fig9.yaml" in str(info.value)
        assert "in use by another run" in str(info.value)
    assert not (tmp_path / LOCK_NAME).exists()
    with FolderLock(tmp_path):  # free again
        pass


def test_a_stale_lock_file_is_taken_over(tmp_path):
    (tmp_path / LOCK_NAME).write_text("pid 999999: a killed run\n")
    with FolderLock(tmp_path, "new"):
        assert (tmp_path / LOCK_NAME).read_text() == f"pid {os.getpid()}: new\n"


def test_two_output_folders_in_one_process(tmp_path):
    with OutputFolder(tmp_path):
        with pytest.raises(OutputFolderError, match="in use"):
            with OutputFolder(tmp_path):
                pass


# ---------------------------------------------------------------------------------------------
# Atomic, staged files and the manifest
# ---------------------------------------------------------------------------------------------


def test_atomic_path_replaces_only_on_success(tmp_path):
    final = tmp_path / "a.json"
    final.write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_path(final) as tmp:
            tmp.write_text("half")
            raise RuntimeError
    assert final.read_text() == "old" and visible(tmp_path) == {"a.json"} and hidden(tmp_path) == set()
    with atomic_path(final) as tmp:
        assert tmp.suffix == ".json" and tmp.parent == tmp_path
        tmp.write_text("new")
    assert final.read_text() == "new" and hidden(tmp_path) == set()


def run_once(folder: Path, tag: str, plots=True, rrd=True, **kw) -> dict:
    with OutputFolder(
        folder, command=["blockrun", "d.yaml"], overrides={"g.k": 2.0}, seed=3, version="9.9", **kw
    ) as out:
        with out.open("results.npz") as f:
            np.savez(f, x=np.array([float(len(tag))]))
        out.write_json("metrics.json", {"tag": tag})
        if plots:
            with out.atomic("d.png") as tmp:
                tmp.write_bytes(b"png " + tag.encode())
        if rrd:
            tmp = out.reserve("d.rrd")
            tmp.write_bytes(b"rrd " + tag.encode())
            out.done("d.rrd")
        m = folder / "metrics.json"
        assert not m.exists() or f'"tag": "{tag}"' not in m.read_text()  # nothing in place before the commit
        return out.commit(status="ok")


def test_files_appear_only_at_the_commit_and_the_manifest_lists_them(tmp_path):
    man = run_once(tmp_path, "A")
    assert visible(tmp_path) == {"results.npz", "metrics.json", "d.png", "d.rrd", MANIFEST}
    assert hidden(tmp_path) == set()  # no temporaries, no lock left
    on_disk = json.loads((tmp_path / MANIFEST).read_text())
    assert on_disk == man
    assert on_disk["command"] == ["blockrun", "d.yaml"] and on_disk["overrides"] == {"g.k": 2.0}
    assert on_disk["seed"] == 3 and on_disk["blockrun"] == "9.9" and on_disk["status"] == "ok"
    for name in ("results.npz", "metrics.json", "d.png", "d.rrd"):
        assert on_disk["files"][name] == {
            "bytes": (tmp_path / name).stat().st_size,
            "sha256": sha(tmp_path / name),
        }
    assert verify(tmp_path) == []
    with np.load(tmp_path / "results.npz") as z:
        assert z["x"][0] == 1.0


def test_no_commit_leaves_the_earlier_run(tmp_path):
    run_once(tmp_path, "A")
    before = {n: sha(tmp_path / n) for n in visible(tmp_path)}
    with pytest.raises(KeyboardInterrupt):
        with OutputFolder(tmp_path) as out:
            out.write_json("metrics.json", {"tag": "B"})
            with out.open("results.npz") as f:
                f.write(b"half of an npz")
                raise KeyboardInterrupt
    assert {n: sha(tmp_path / n) for n in visible(tmp_path)} == before and hidden(tmp_path) == set()
    assert verify(tmp_path) == []


def test_stale_files_of_the_earlier_run_are_removed(tmp_path):
    run_once(tmp_path, "A")
    (tmp_path / "notes.txt").write_text("mine")  # not blockrun's: stays
    man = run_once(tmp_path, "BB", plots=False, rrd=False)  # --no-plots --no-rerun
    assert visible(tmp_path) == {"results.npz", "metrics.json", MANIFEST, "notes.txt"}
    assert man["removed"] == ["d.png", "d.rrd"] and verify(tmp_path) == []


def test_stale_files_moved_aside_on_request(tmp_path):
    run_once(tmp_path, "A")
    png = (tmp_path / "d.png").read_bytes()
    man = run_once(tmp_path, "BB", plots=False, stale="move")
    assert man["moved_aside"] == ["d.png"] and (tmp_path / MOVED_DIR / "d.png").read_bytes() == png
    assert not (tmp_path / "d.png").exists()


def test_a_folder_of_todays_blockrun_is_moved_aside_not_deleted(tmp_path):
    for name in ("results.npz", "metrics.json", "fig9.png", "fig9.rrd"):
        (tmp_path / name).write_bytes(b"old " + name.encode())
    (tmp_path / "README.txt").write_text("mine")
    man = run_once(tmp_path, "A", plots=False, rrd=False)
    assert man["moved_aside"] == ["fig9.png", "fig9.rrd"]
    assert (tmp_path / MOVED_DIR / "fig9.png").read_bytes() == b"old fig9.png"
    assert visible(tmp_path) == {"results.npz", "metrics.json", MANIFEST, "README.txt", MOVED_DIR}


def test_a_users_folder_without_results_is_left_alone(tmp_path):
    (tmp_path / "holiday.png").write_bytes(b"mine")
    man = run_once(tmp_path, "A", plots=False, rrd=False)
    assert man["moved_aside"] == [] and (tmp_path / "holiday.png").read_bytes() == b"mine"


def test_a_hostile_manifest_removes_nothing_outside(tmp_path):
    folder = tmp_path / "run"
    folder.mkdir()
    victim = tmp_path / "victim.txt"
    victim.write_text("keep")
    (folder / "keep.txt").write_text("keep")
    (folder / MANIFEST).write_text(
        json.dumps({"files": {"../victim.txt": {}, str(victim): {}, ".blockrun.lock": {}, "": {}}})
    )
    run_once(folder, "A")
    assert victim.read_text() == "keep" and (folder / "keep.txt").read_text() == "keep"


def test_leftover_temporaries_are_swept(tmp_path):
    run_once(tmp_path, "A")
    junk = tmp_path / ".results.tmp-12345-0123abcd.npz"
    junk.write_bytes(b"partial")
    other = tmp_path / ".my-own-hidden-file"
    other.write_text("mine")
    with OutputFolder(tmp_path):
        pass
    assert not junk.exists() and other.exists()


def test_bad_file_names(tmp_path):
    with OutputFolder(tmp_path) as out:
        for bad in ("../x", "a/b", ".hidden", MANIFEST, LOCK_NAME, ""):
            with pytest.raises(ValueError):
                out.path_for(bad)


def test_use_outside_with_is_refused(tmp_path):
    out = OutputFolder(tmp_path)
    with pytest.raises(RuntimeError):
        out.reserve("a.txt")


def test_reserved_but_not_done_is_discarded(tmp_path):
    run_once(tmp_path, "A")
    with OutputFolder(tmp_path) as out:
        tmp = out.reserve("d.rrd")
        tmp.write_bytes(b"a recording that failed half way")
        out.write_json("metrics.json", {"tag": "B"})
        man = out.commit()
    assert "d.rrd" not in man["files"] and "d.rrd" in man["removed"] and hidden(tmp_path) == set()


def test_matplotlib_savefig_through_atomic(tmp_path):
    matplotlib = pytest.importorskip("matplotlib")
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    with OutputFolder(tmp_path) as out:
        with out.atomic("p.png") as tmp:
            fig.savefig(tmp, dpi=20)
        out.commit()
    plt.close(fig)
    assert (tmp_path / "p.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_verify_reports_changes(tmp_path):
    run_once(tmp_path, "A")
    (tmp_path / "d.png").write_bytes(b"tampered")
    (tmp_path / "d.rrd").unlink()
    assert sorted(verify(tmp_path)) == ["d.png: differs from the manifest", "d.rrd: missing"]
    assert verify(tmp_path / "nope") == ["no readable manifest.json"]


def test_an_injected_enospc_leaves_the_earlier_run(tmp_path, monkeypatch):
    run_once(tmp_path, "A")
    before = {n: sha(tmp_path / n) for n in visible(tmp_path)}
    real = outdir.OutputFolder.write_text

    def full(self, name, text):
        if name == "metrics.json":
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(self, name, text)

    monkeypatch.setattr(outdir.OutputFolder, "write_text", full)
    with pytest.raises(OSError) as info:
        run_once(tmp_path, "BB")
    assert info.value.errno == errno.ENOSPC
    assert "no space left" in outdir.os_error_message(info.value, tmp_path / "metrics.json")
    assert {n: sha(tmp_path / n) for n in visible(tmp_path)} == before and hidden(tmp_path) == set()


def test_a_rerun_file_sink_into_a_reserved_name_verifies_after_the_commit(tmp_path):
    """The .rrd path: rerun writes the temporary, the commit renames it; the footer survives."""
    import subprocess
    import uuid

    rr = pytest.importorskip("rerun")
    from runner.view import rerun_binary

    with OutputFolder(tmp_path) as out:
        tmp = out.reserve("run.rrd")
        rec = rr.RecordingStream("blockrun", recording_id=str(uuid.uuid4()))
        rec.save(str(tmp))
        rec.send_columns(
            "car/zs",
            indexes=[rr.TimeColumn("step", sequence=np.arange(100))],
            columns=rr.Scalars.columns(scalars=np.cos(np.arange(100) / 9.0)),
        )
        rec.disconnect()  # flushes and closes the file sink: the file is complete
        assert not (tmp_path / "run.rrd").exists()
        out.done("run.rrd")
        out.commit()
    p = subprocess.run(
        [rerun_binary(), "rrd", "verify", str(tmp_path / "run.rrd")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 0, p.stderr
    assert verify(tmp_path) == []
