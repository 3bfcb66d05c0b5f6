"""study and tune on the run's guard rails (issue 18): the output folder, faults, one-line errors, workers.

A small quarter-car study (tests/test_tune.py's ``damped`` diagram, 2 variants x 2 seeds) under the
Python backend with short end times keeps each case to a few seconds. Exit codes and the absence
of tracebacks are checked through ``main()`` in-process (stderr captured) and, where the process
itself matters (signals, stdout at exit, a second study at once), through the ``blockrun`` script.
"""

from __future__ import annotations

import builtins
import errno
import hashlib
import io
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path

import pytest
import yaml

from runner.cli import main
from runner.outdir import LOCK_NAME, verify
from runner.study import execute
from runner.study import tune as tune_mod
from tests.test_cli import blockrun_cmd
from tests.test_linearize import QC
from tests.test_tune import _files

ROOT = Path(__file__).resolve().parents[1]
FAST = ["--t-end", "0.05", "--no-plots", "-q"]


@pytest.fixture(autouse=True)
def _python_backend(monkeypatch):
    monkeypatch.setenv("BLOCKRUN_BACKEND", "python")  # no numba compile: these are about files


def _one_line(capsys) -> str:
    """The single stderr line of a command that failed; no traceback."""
    cap = capsys.readouterr()
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), cap.err
    assert "Traceback" not in cap.err + cap.out
    return lines[0]


def _study(tmp_path: Path, name: str = "damped_study") -> Path:
    s = _files(tmp_path)
    if name != "damped_study":
        s.write_text(s.read_text().replace("name: damped_study", f"name: {json.dumps(name)}"))
    return s


def _env(**extra) -> dict[str, str]:
    env = dict(os.environ, BLOCKRUN_BACKEND="python", PYTHONPATH=str(ROOT))
    env.update(extra)
    return env


def _no_simulation(monkeypatch):
    def boom(*a, **k):
        raise AssertionError("a simulation ran before the check")

    monkeypatch.setattr(execute, "run_chunk", boom)
    monkeypatch.setattr(tune_mod, "_simulate", boom)


# --- the name and the output folder ------------------------------------------------------------


@pytest.mark.parametrize("name", ["../../x", "ABSOLUTE", "a b", ""])
def test_a_study_name_that_is_no_plain_word_is_one_line_exit_2(tmp_path, monkeypatch, capsys, name):
    absolute = tmp_path / "abs_study"
    name = str(absolute) if name == "ABSOLUTE" else name
    run = tmp_path / "run"
    run.mkdir()
    monkeypatch.chdir(run)
    s = _study(tmp_path, name)
    _no_simulation(monkeypatch)
    assert main(["study", str(s), *FAST]) == 2
    line = _one_line(capsys)
    assert "name" in line and "letters, digits and underscores" in line
    assert main(["tune", str(s), "--no-test", "-q"]) == 2
    _one_line(capsys)
    # nothing was written anywhere: not under out/, not above it, not at the absolute path
    assert list(run.iterdir()) == [] and not (tmp_path / "x").exists()
    assert not absolute.exists()


def test_the_default_folder_is_out_slash_name(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["study", str(_study(tmp_path)), *FAST]) == 0
    folder = tmp_path / "out" / "damped_study"
    assert json.loads((folder / "study.json").read_text())["seeds"] == [5, 6]
    assert verify(folder) == []  # manifest.json lists study.json, table.txt, table.json


@pytest.mark.parametrize("kind", ["file", "readonly", "dev_full", "proc"])
def test_an_unusable_out_is_one_line_exit_2_before_any_simulation(tmp_path, monkeypatch, capsys, kind):
    s = _study(tmp_path)
    if kind == "file":
        out = tmp_path / "a_file"
        out.write_text("mine")
    elif kind == "readonly":
        out = tmp_path / "ro" / "o"
        (tmp_path / "ro").mkdir()
        # as root chmod does not stop a write: a read-only bind is not available either, so the
        # probe's write is made to fail as the kernel would (EROFS)
        real = os.open

        def ro_open(path, flags, *a, **k):
            if str(path).startswith(str(tmp_path / "ro")) and flags & (os.O_WRONLY | os.O_RDWR):
                raise OSError(errno.EROFS, "Read-only file system", str(path))
            return real(path, flags, *a, **k)

        monkeypatch.setattr(os, "open", ro_open)
    elif kind == "dev_full":
        out = Path("/dev/full")
    else:
        out = Path("/proc/x")
    _no_simulation(monkeypatch)
    for cmd in (["study", str(s), *FAST], ["tune", str(s), "--no-test", "-q"]):
        assert main([*cmd, "--out", str(out)]) == 2
        line = _one_line(capsys)
        assert str(out) in line
    if kind == "file":
        assert out.read_text() == "mine"


def test_a_second_study_into_the_same_folder_is_refused_and_the_first_is_whole(tmp_path, capsys):
    s = _study(tmp_path)
    out = tmp_path / "o"
    first = subprocess.Popen(
        [*blockrun_cmd(), "study", str(s), "--out", str(out), "--seeds", "1:20", "--chunk", "1",
         "--t-end", "0.3", "--no-plots", "-q"],
        env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        t0 = time.monotonic()
        while not (out / LOCK_NAME).exists() and first.poll() is None and time.monotonic() - t0 < 60:
            time.sleep(0.05)
        assert first.poll() is None, "the first study ended before the second could start"
        assert main(["study", str(s), "--out", str(out), *FAST]) == 2
        line = _one_line(capsys)
        assert "in use by another run" in line and f"pid {first.pid}" in line
    finally:
        so, se = first.communicate(timeout=120)
    assert first.returncode == 0, se
    data = json.loads((out / "study.json").read_text())
    assert data["seeds"] == list(range(1, 21))  # the first study's results, all of them
    assert verify(out) == []


# --- a full disk, kills and resume ----------------------------------------------------------------


class _FullFile:
    """A file object that takes ``room`` bytes, then fails as a full disk does (ENOSPC)."""

    def __init__(self, f, room: int):
        self._f, self._room = f, room

    def write(self, data):
        if len(data) > self._room:
            self._f.write(data[: self._room])
            self._f.flush()
            self._room = 0
            raise OSError(errno.ENOSPC, "No space left on device")
        self._room -= len(data)
        return self._f.write(data)

    def __getattr__(self, k):
        return getattr(self._f, k)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self._f.close()


def _disk_full_for(monkeypatch, matches, room: int = 100) -> None:
    """Every file opened for writing whose name ``matches`` gets ``room`` bytes, then ENOSPC."""
    real = io.open

    def fake(file, mode="r", *a, **k):
        f = real(file, mode, *a, **k)
        if (
            isinstance(file, (str, os.PathLike))
            and any(c in mode for c in "wax")
            and matches(Path(file).name)
        ):
            return _FullFile(f, room)
        return f

    monkeypatch.setattr(builtins, "open", fake)
    monkeypatch.setattr(io, "open", fake)


def _temporaries(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*") if ".tmp" in p.name)


def test_a_full_disk_while_study_json_is_written_keeps_the_previous_one(tmp_path, monkeypatch, capsys):
    s = _study(tmp_path)
    out = tmp_path / "o"
    assert main(["study", str(s), "--out", str(out), *FAST]) == 0
    before = {n: (out / n).read_bytes() for n in ("study.json", "table.txt", "table.json", "manifest.json")}
    _disk_full_for(monkeypatch, lambda n: n.lstrip(".").startswith("study") and n != "study.owner")
    assert main(["study", str(s), "--out", str(out), "--t-end", "0.04", "--no-plots", "-q"]) == 1
    line = _one_line(capsys)
    assert "No space left" in line or "no space left" in line
    monkeypatch.undo()
    assert {n: (out / n).read_bytes() for n in before} == before  # the previous study, whole
    json.loads(before["study.json"])
    assert _temporaries(out) == [] and verify(out) == []


def test_a_full_disk_while_a_chunk_is_saved_leaves_no_temporary(tmp_path, monkeypatch, capsys):
    s = _study(tmp_path)
    out = tmp_path / "o"
    _disk_full_for(monkeypatch, lambda n: "adaptive__" in n)
    assert main(["study", str(s), "--out", str(out), *FAST]) == 1
    assert "No space left" in _one_line(capsys)
    monkeypatch.undo()
    assert _temporaries(out) == []
    assert not (out / "chunks" / "adaptive__0000.json").exists()
    assert not (out / "study.json").exists()


def _fresh(tmp_path: Path, s: Path) -> dict:
    ref = tmp_path / "ref"
    assert main(["study", str(s), "--out", str(ref), *FAST]) == 0
    return json.loads((ref / "study.json").read_text())


def test_resume_verifies_each_chunk_by_checksum_and_recomputes_a_bad_one(tmp_path, capsys):
    s = _study(tmp_path)
    out = tmp_path / "o"
    assert main(["study", str(s), "--out", str(out), *FAST]) == 0
    ref = json.loads((out / "study.json").read_text())
    chunks = out / "chunks"
    # edit a value in one chunk (its fingerprint is intact, its checksum no longer matches) and
    # cut another in half (not JSON any more): both are run again, each with its note
    a = chunks / "adaptive__0000.json"
    data = json.loads(a.read_text())
    data["result"]["outcomes"][0]["values"]["all.rms_acc"] = 12345.0
    a.write_text(json.dumps(data))
    st = chunks / "stiff__0000.json"
    st.write_bytes(st.read_bytes()[:50])
    assert main(["study", str(s), "--out", str(out), "--resume", "--t-end", "0.05", "--no-plots"]) == 0
    err = capsys.readouterr().err
    assert "Traceback" not in err
    notes = [ln for ln in err.splitlines() if "run again" in ln]
    assert len(notes) == 1 and "2 saved chunk(s)" in notes[0] and "checksum" in notes[0], err
    got = json.loads((out / "study.json").read_text())
    assert got["measures"] == ref["measures"]  # 12345 is gone: recomputed, not kept
    assert got["measures"]["adaptive"]["all.rms_acc"][0] != 12345.0
    # and the saved chunks are whole again: a second resume computes nothing
    assert main(["study", str(s), "--out", str(out), "--resume", "--t-end", "0.05", "--no-plots"]) == 0
    err = capsys.readouterr().err
    assert "2 of 2 chunks already saved" in err and "elapsed" not in err


def test_chunks_of_a_killed_study_are_resumed(tmp_path, capsys):
    s = _study(tmp_path)
    out = tmp_path / "o"
    args = ["--seeds", "1:15", "--chunk", "1", "--t-end", "0.3", "--no-plots"]
    p = subprocess.Popen(
        [*blockrun_cmd(), "study", str(s), "--out", str(out), *args],
        env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    t0 = time.monotonic()
    while len(list((out / "chunks").glob("*.sha256"))) < 3 and time.monotonic() - t0 < 60:
        time.sleep(0.02)
    p.kill()
    p.wait(30)
    saved = len(list((out / "chunks").glob("[!.]*.sha256")))  # not a temporary the kill left
    assert 3 <= saved < 30 and not (out / "study.json").exists()
    assert main(["study", str(s), "--out", str(out), *args, "--resume"]) == 0
    err = capsys.readouterr().err
    assert f"resume: {saved} of 30 chunks already saved" in err, err
    # a chunk the kill caught between its JSON and its checksum is run again, with a note
    notes = [ln for ln in err.splitlines() if "run again" in ln]
    assert all("no checksum beside it" in ln for ln in notes), notes
    assert _temporaries(out) == []
    assert main(["study", str(s), "--out", str(tmp_path / "ref"), *args, "-q"]) == 0
    got = json.loads((out / "study.json").read_text())["measures"]
    assert got == json.loads((tmp_path / "ref" / "study.json").read_text())["measures"]


def test_resume_into_another_studys_folder_is_refused(tmp_path, monkeypatch, capsys):
    one = tmp_path / "one"
    one.mkdir()
    s1 = _study(one)
    other = tmp_path / "other"
    other.mkdir()
    s2 = _study(other, "other_study")
    out = tmp_path / "o"
    assert main(["study", str(s1), "--out", str(out), *FAST]) == 0
    before = {p.name: p.read_bytes() for p in (out / "chunks").iterdir()}
    _no_simulation(monkeypatch)
    assert main(["study", str(s2), "--out", str(out), "--resume", *FAST]) == 2
    line = _one_line(capsys)
    assert "another study" in line and "damped_study" in line and "without --resume" in line
    assert {p.name: p.read_bytes() for p in (out / "chunks").iterdir()} == before


# --- tune: nothing outside --out, the preset checked first ------------------------------------------


def test_tune_writes_its_preset_into_out_and_nothing_beside_the_diagram(tmp_path, monkeypatch):
    s = _study(tmp_path)
    before = sorted(p.name for p in tmp_path.iterdir())
    out = tmp_path / "o"
    assert main(["tune", str(s), "--out", str(out), "--maxiter", "0", "--population", "5", "--t-end",
                 "0.2", "-q", "--no-test"]) == 0  # fmt: skip
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([*before, "o"])  # no tuned/ beside it
    best = json.loads((out / "best.json").read_text())
    preset = out / "damped_tuned.yaml"
    assert best["preset"] == str(preset)
    data = yaml.safe_load(preset.read_text())
    assert data["blocks"]["k"]["params"]["k"] == best["best"]["k.k"]
    assert verify(out) == []  # best.json, the preset and test_study.yaml, in the manifest
    man = json.loads((out / "manifest.json").read_text())
    assert set(man["files"]) == {"best.json", "damped_tuned.yaml", "test_study.yaml"}


def test_tune_test_study_runs_on_the_preset_in_out(tmp_path):
    s = _study(tmp_path)
    out = tmp_path / "o"
    assert main(["tune", str(s), "--out", str(out), "--maxiter", "0", "--population", "5", "--t-end",
                 "0.1", "-q"]) == 0  # fmt: skip
    k = json.loads((out / "best.json").read_text())["best"]["k.k"]
    assert yaml.safe_load((out / "test_study.yaml").read_text())["diagram"] == "damped_tuned.yaml"
    sj = json.loads((out / "test" / "study.json").read_text())
    assert sj["seeds"] == [5, 6] and verify(out / "test") == []
    # the tuned value is what the test study ran: its adaptive variant equals a run with k set
    from runner.api import simulate

    res = simulate(tmp_path / "damped.yaml", sets={"k.k": k}, seed=5, t_end=0.1)
    acc = res["car.zs_ddot"][:, 0]
    assert sj["measures"]["adaptive"]["all.rms_acc"][0] == pytest.approx(
        float((acc**2).mean() ** 0.5), rel=1e-9
    )


def test_preset_never_replaces_a_file_without_force_and_is_checked_before_the_search(
    tmp_path, monkeypatch, capsys
):
    s = _study(tmp_path)
    mine = tmp_path / "mine.yaml"
    mine.write_text("# my file\n")
    args = ["tune", str(s), "--out", str(tmp_path / "o"), "--maxiter", "0", "--population", "5",
            "--t-end", "0.2", "-q", "--no-test"]  # fmt: skip
    calls = []
    real = tune_mod._simulate
    monkeypatch.setattr(tune_mod, "_simulate", lambda *a, **k: calls.append(1) or real(*a, **k))
    for bad, what in [(mine, "exists already"), (tmp_path, "is a folder"), (Path("/dev/full"), "")]:
        assert main([*args, "--preset", str(bad)]) == 2
        line = _one_line(capsys)
        assert what in line and "--preset" in line
    assert main([*args, "--preset", "/dev/full", "--force"]) == 2
    assert "not a regular file" in _one_line(capsys)
    assert calls == [] and mine.read_text() == "# my file\n"  # refused before any candidate ran
    assert main([*args, "--preset", str(mine), "--force"]) == 0
    assert calls and yaml.safe_load(mine.read_text())["name"] == "damped_tuned"


def test_tune_de_seed_out_of_range_is_one_line(tmp_path, capsys):
    assert main(["tune", str(_study(tmp_path)), "--de-seed", "-1", "--no-test", "-q"]) == 2
    assert "--de-seed -1" in _one_line(capsys)


def test_a_corrupted_tune_log_on_resume_is_a_note_or_one_line(tmp_path, capsys):
    s = _study(tmp_path)
    out = tmp_path / "o"
    args = ["tune", str(s), "--out", str(out), "--maxiter", "1", "--population", "5", "--t-end", "0.2",
            "--no-test"]  # fmt: skip
    assert main([*args, "-q"]) == 0
    first = json.loads((out / "best.json").read_text())
    log = out / "tune_log.jsonl"
    lines = log.read_text().splitlines()
    # a generation line edited into nonsense and a cut last line: dropped with a note, run again
    log.write_text("\n".join([lines[0], '{"z": "x"}', lines[2][:40]]))
    capsys.readouterr()
    assert main([*args, "--resume", "-q"]) == 0
    again = json.loads((out / "best.json").read_text())
    assert again["computed"] == 2 and again["best_exact"] == first["best_exact"]
    assert all(json.loads(x) for x in log.read_text().splitlines())  # every line whole again
    assert len(log.read_text().splitlines()) == 3
    # a header that is not one: one line, exit 2
    log.write_bytes(b"\xff\xfe garbage\n")
    assert main([*args, "--resume", "-q"]) == 2
    assert "tune_log.jsonl" in _one_line(capsys)
    log.write_text("[1, 2]\n")
    assert main([*args, "--resume", "-q"]) == 2
    assert "not a tune log" in _one_line(capsys)


def test_the_dropped_log_lines_are_said_once(tmp_path, capsys):
    s = _study(tmp_path)
    out = tmp_path / "o"
    args = ["tune", str(s), "--out", str(out), "--maxiter", "0", "--population", "5", "--t-end", "0.2",
            "--no-test"]  # fmt: skip
    assert main([*args, "-q"]) == 0
    log = out / "tune_log.jsonl"
    log.write_text(log.read_text() + "not json\n")
    capsys.readouterr()
    assert main([*args, "--resume"]) == 0
    err = capsys.readouterr().err
    assert sum("1 unreadable line(s)" in ln for ln in err.splitlines()) == 1


# --- the scheduler ------------------------------------------------------------------------------------


def test_a_malformed_scheduler_address_is_one_line_exit_2(tmp_path, capsys):
    assert main(["study", str(_study(tmp_path)), "--out", str(tmp_path / "o"), "--scheduler",
                 "no such::address", *FAST]) == 2  # fmt: skip
    assert "no such::address" in _one_line(capsys)


def test_a_tcp_port_that_is_not_dask_gives_up_after_the_timeout(tmp_path, capsys):
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)
    conns = []
    threading.Thread(target=lambda: conns.extend(srv.accept() for _ in range(8)), daemon=True).start()
    try:
        t0 = time.monotonic()
        rc = main(["study", str(_study(tmp_path)), "--out", str(tmp_path / "o"), "--scheduler",
                   f"tcp://127.0.0.1:{srv.getsockname()[1]}", "--scheduler-timeout", "1.5", *FAST])  # fmt: skip
        wall = time.monotonic() - t0
    finally:
        srv.close()
    assert rc == 1 and wall < 30
    line = _one_line(capsys)
    assert "did not reach a Dask scheduler" in line and "1.5 s" in line
    assert execute.DASK_TIMEOUT == 10.0  # the default


def test_scheduler_file_is_accepted_and_a_missing_one_is_one_line(tmp_path, capsys):
    from distributed import LocalCluster

    s = _study(tmp_path)
    assert main(["study", str(s), "--out", str(tmp_path / "x"), "--scheduler-file",
                 str(tmp_path / "nope.json"), *FAST]) == 2  # fmt: skip
    assert "nope.json" in _one_line(capsys)
    (tmp_path / "bad.json").write_text("garbage")
    assert main(["study", str(s), "--out", str(tmp_path / "x"), "--scheduler-file",
                 str(tmp_path / "bad.json"), *FAST]) == 2  # fmt: skip
    assert "not a Dask scheduler file" in _one_line(capsys)
    ref = _fresh(tmp_path, s)
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cl:
        f = tmp_path / "scheduler.json"
        f.write_text(json.dumps({"address": cl.scheduler_address}))
        assert main(["study", str(s), "--out", str(tmp_path / "d"), "--scheduler-file", str(f), *FAST]) == 0
    assert json.loads((tmp_path / "d" / "study.json").read_text())["measures"] == ref["measures"]


# --- linearize and draw: a full output is one line ------------------------------------------------------


def test_linearize_json_into_a_full_device_is_one_line(tmp_path, capsys):
    f = tmp_path / "qc.yaml"
    f.write_text(yaml.safe_dump(QC))
    argv = ["linearize", str(f), "--inputs", "car.zr", "--outputs", "car.deflection"]
    assert main([*argv, "--json", "/dev/full"]) == 2
    assert "/dev/full" in _one_line(capsys)


def test_draw_into_a_full_stdout_is_one_line_without_traceback(tmp_path):
    with open("/dev/full", "w") as full:
        p = subprocess.run(
            [*blockrun_cmd(), "draw", str(ROOT / "diagrams" / "examples" / "msd.yaml")],
            stdout=full, stderr=subprocess.PIPE, text=True, env=_env(), timeout=120,
        )  # fmt: skip
    lines = p.stderr.strip().splitlines()
    assert p.returncode == 1 and len(lines) == 1 and "standard output" in lines[0], p.stderr
    assert "Traceback" not in p.stderr and "Exception ignored" not in p.stderr


# --- workers end with their parent; their number is capped ---------------------------------------


def _marked(marker: str) -> list[int]:
    """Pids of live processes whose environment holds ``marker`` (the study and its workers)."""
    pids = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            env = (d / "environ").read_bytes()
            state = (d / "stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if marker.encode() in env and state != "Z":
            pids.append(int(d.name))
    return pids


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM, signal.SIGINT])
def test_a_killed_study_leaves_no_worker_processes(tmp_path, sig):
    """Chunks of ~20 s (t_end 150 s): a worker that only stops after its chunk outlives the wait."""
    s = _study(tmp_path)
    marker = f"BLOCKRUN_TEST_MARK={uuid.uuid4().hex}"
    key, _, value = marker.partition("=")
    force = ["--force-workers"] if len(os.sched_getaffinity(0)) < 2 else []  # two workers in any case
    p = subprocess.Popen(
        [*blockrun_cmd(), "study", str(s), "--out", str(tmp_path / "o"), "--seeds", "1:8", "--chunk", "2",
         "--t-end", "150", "--no-plots", "-q", "--workers", "2", *force],
        env=_env(**{key: value}), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        t0 = time.monotonic()
        while len(_marked(marker)) < 3 and p.poll() is None and time.monotonic() - t0 < 60:
            time.sleep(0.05)
        workers = [q for q in _marked(marker) if q != p.pid]
        assert p.poll() is None and len(workers) >= 2, "the workers did not start"
        p.send_signal(sig)
        p.wait(30)
        t0 = time.monotonic()
        while _marked(marker) and time.monotonic() - t0 < 15:
            time.sleep(0.1)
        assert _marked(marker) == [], "worker processes outlived the study"
    finally:
        if p.poll() is None:
            p.kill()
        for q in _marked(marker):
            os.kill(q, signal.SIGKILL)


def test_workers_are_capped_at_the_usable_cores_unless_forced(tmp_path, monkeypatch, capsys):
    from runner.posix import usable_cores

    n = len(os.sched_getaffinity(0))
    assert usable_cores() == n
    seen = []
    serial = execute._run_serial

    def pool(todo, workers, on_result):  # in this process: only the number asked for matters
        seen.append(workers)
        serial(todo, on_result)

    monkeypatch.setattr(execute, "_run_pool", pool)
    monkeypatch.setattr(execute, "_run_serial", lambda todo, on_result: pool(todo, 1, on_result))
    s = _study(tmp_path)
    out = tmp_path / "o"
    argv = ["study", str(s), "--out", str(out), "--workers", str(n + 5), "--t-end", "0.05", "--no-plots"]
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert seen == [n], seen
    assert sum(f"--workers {n + 5} capped at {n}" in ln for ln in err.splitlines()) == 1
    seen.clear()
    assert main([*argv, "--force-workers", "-q"]) == 0
    assert seen == [n + 5]


def test_the_chunk_checksum_is_of_the_saved_bytes(tmp_path):
    s = _study(tmp_path)
    out = tmp_path / "o"
    assert main(["study", str(s), "--out", str(out), *FAST]) == 0
    for j in (out / "chunks").glob("*.json"):
        want = hashlib.sha256(j.read_bytes()).hexdigest()
        assert j.with_suffix(".sha256").read_text().strip() == want


class _FakeClient:
    """Stands for a distributed.Client: its submit fails as the case asks; close is counted."""

    def __init__(self, exc: BaseException):
        self.exc, self.closed = exc, 0

    def submit(self, *a, **k):
        raise self.exc

    def close(self):
        self.closed += 1


@pytest.mark.parametrize("exc", [KeyboardInterrupt(), OSError(errno.ENOSPC, "No space left on device")])
def test_the_dask_client_is_closed_on_every_way_out(tmp_path, monkeypatch, exc):
    from runner.study.plan import make_plan
    from runner.study.spec import load_study

    study = load_study(_study(tmp_path))
    plan = make_plan(study, [5], t_end=0.05)
    client = _FakeClient(exc)
    monkeypatch.setattr(execute, "connect_dask", lambda *a, **k: client)
    with pytest.raises(type(exc)):
        execute.run_tasks(plan.tasks, execute.ChunkStore(tmp_path / "o"), scheduler="tcp://127.0.0.1:1")
    assert client.closed == 1


def test_a_system_without_flock_is_one_line_naming_it(tmp_path, monkeypatch, capsys):
    """What Windows would see (no fcntl): one line that names the lock and the systems that work."""
    from runner import posix

    monkeypatch.setattr(posix, "_fcntl", None)
    assert main(["study", str(_study(tmp_path)), "--out", str(tmp_path / "o"), *FAST]) == 2
    line = _one_line(capsys)
    assert "fcntl.flock" in line and "Linux and macOS" in line


def test_posix_only_calls_live_in_runner_posix(monkeypatch):
    """fcntl and prctl appear in runner/posix.py only; without fcntl the background compile is off
    (auto then compiles before the run) instead of failing."""
    import ast

    root = Path(__file__).resolve().parents[1]
    for f in [*(root / "runner").rglob("*.py"), *(root / "blocks").rglob("*.py")]:
        if f.name == "posix.py":
            continue
        tree = ast.parse(f.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                assert all(a.name != "fcntl" for a in node.names), f
            if isinstance(node, ast.ImportFrom):
                assert node.module != "fcntl", f
            if isinstance(node, ast.Attribute):
                assert node.attr not in ("flock", "prctl"), (f, node.lineno)
    from runner import posix
    from runner.backends import background

    monkeypatch.setenv(background.ENV, "1")
    assert background.enabled()
    monkeypatch.setattr(posix, "_fcntl", None)
    assert not background.enabled()
