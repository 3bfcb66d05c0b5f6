"""runner.view (``blockrun view FILE.rrd [--web]``): the viewer's servers listen on 127.0.0.1 only."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
import urllib.request
import uuid
from pathlib import Path

import numpy as np
import pytest

from runner import view

ROOT = Path(__file__).parent.parent
needs_proc_net = pytest.mark.skipif(
    not Path("/proc/net/tcp").exists(), reason="reads listening sockets from /proc"
)


def _listening(port: int) -> list[str]:
    """Local addresses listening on ``port`` (from /proc/net/tcp and tcp6)."""
    found = []
    for f in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            rows = Path(f).read_text().splitlines()[1:]
        except OSError:
            continue
        for row in rows:
            cols = row.split()
            addr, p = cols[1].rsplit(":", 1)
            if int(p, 16) == port and cols[3] == "0A":  # LISTEN
                found.append(addr)
    return found


@pytest.fixture(scope="module")
def rrd(tmp_path_factory) -> Path:
    rr = pytest.importorskip("rerun")
    path = tmp_path_factory.mktemp("rec") / "small.rrd"
    rec = rr.RecordingStream("blockrun", recording_id=str(uuid.uuid4()))
    rec.save(str(path))
    rec.send_columns(
        "car/zs",
        indexes=[rr.TimeColumn("step", sequence=np.arange(50))],
        columns=rr.Scalars.columns(scalars=np.sin(np.arange(50) / 5.0)),
    )
    rec.disconnect()
    assert path.stat().st_size > 0
    return path


def _ports(address: str) -> tuple[int, int]:
    web_port = int(address.split(":")[2].split("/")[0])
    grpc_port = int(address.rsplit("%3A", 1)[1].split("%2F")[0])
    return web_port, grpc_port


def _gone(port: int, timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if not _listening(port):
            return True
        time.sleep(0.1)
    return False


def test_the_command_binds_loopback():
    cmd = view.viewer_command("rerun", Path("x.rrd"), True, 1234, 5678)
    assert cmd[cmd.index("--bind") + 1] == "127.0.0.1"
    assert "--serve-web" in cmd and cmd[cmd.index("--web-viewer-port") + 1] == "5678"
    cmd = view.viewer_command("rerun", Path("x.rrd"), False, 1234, None)
    assert cmd[cmd.index("--bind") + 1] == "127.0.0.1" and "--serve-web" not in cmd


@needs_proc_net
def test_web_viewer_listens_on_loopback_only_and_stops(rrd):
    proc = view.start_viewer(rrd, web=True)
    try:
        web_port, grpc_port = _ports(proc.address)
        assert (
            proc.address.startswith("http://127.0.0.1:")
            and "url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A" in proc.address
        )
        assert set(proc.ports) == {web_port, grpc_port}
        for port in (web_port, grpc_port):
            assert _listening(port) == ["0100007F"], port  # 127.0.0.1, no 0.0.0.0, no ::
        page = urllib.request.urlopen(f"http://127.0.0.1:{web_port}/", timeout=10).read().decode()
        assert "rerun" in page.lower()
    finally:
        proc.stop()
    assert proc.popen.poll() is not None
    assert _gone(web_port) and _gone(grpc_port)


@needs_proc_net
def test_view_command_prints_the_address_and_ctrl_c_stops_the_real_viewer(rrd):
    p = subprocess.Popen(
        [sys.executable, "-m", "runner.view", str(rrd), "--web"],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        line = p.stdout.readline()
        assert line.startswith("web viewer: http://127.0.0.1:"), line + p.stderr.read() if p.poll() else line
        web_port, grpc_port = _ports(line.split()[2])
        assert _listening(web_port) == ["0100007F"] and _listening(grpc_port) == ["0100007F"]
        p.send_signal(signal.SIGINT)
        assert p.wait(timeout=30) == 0
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert _gone(web_port) and _gone(grpc_port)  # the binary itself stopped, not only a wrapper


def test_a_missing_recording_is_one_line_exit_2(tmp_path, capsys):
    rc = view.main([str(tmp_path / "nope.rrd"), "--web"])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.splitlines()) == 1 and err.startswith("error: ") and "nope.rrd" in err


def test_a_folder_is_not_a_recording(tmp_path, capsys):
    assert view.main([str(tmp_path)]) == 2
    assert "not a regular file" in capsys.readouterr().err


def test_native_without_a_display_says_use_web(rrd, monkeypatch):
    if not sys.platform.startswith("linux"):
        pytest.skip("the display check is for Linux")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(RuntimeError, match="use --web"):
        view.start_viewer(rrd)
