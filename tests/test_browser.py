"""A real browser renders a recording served by ``--serve``.

The web viewer is served on 127.0.0.1 by the recorder, headless Chromium (Debian's ``chromium``)
opens it, driven over the DevTools protocol by the small stdlib client below (HTTP for the
target list, a minimal websocket for the commands). The viewer is a WebGL canvas, so the check
is on pixels: the screenshot must show the series colours the recorder assigned, in the amounts
a drawn line gives, which a blank page, an error page or the viewer's empty welcome screen do not.

Chromium resolves no host name but 127.0.0.1 (``--host-resolver-rules``): the viewer's own
telemetry and update checks cannot leave the machine, and the test checks that every response
came from 127.0.0.1.
"""

from __future__ import annotations

import base64
import io
import json
import os
import shutil
import socket
import struct
import subprocess
import tempfile
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from runner.api import load
from runner.engine import compile_system, run
from runner.recording import PALETTE, make_recorder, rerun_binary

pytestmark = [pytest.mark.browser, pytest.mark.slow]

CHROMIUM = next(
    (p for p in (shutil.which(n) for n in ("chromium", "chromium-browser", "google-chrome")) if p), None
)


# ---------------------------------------------------------------------------------------------
# A minimal DevTools client: stdlib only
# ---------------------------------------------------------------------------------------------


class WebSocket:
    """Just enough RFC 6455 for the DevTools protocol: masked text frames out, frames in."""

    def __init__(self, url: str, timeout: float = 60.0):
        assert url.startswith("ws://"), url
        hostport, _, path = url[len("ws://") :].partition("/")
        host, _, port = hostport.partition(":")
        self.sock = socket.create_connection((host, int(port)), timeout=timeout)
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall(
            (
                f"GET /{path} HTTP/1.1\r\nHost: {hostport}\r\nUpgrade: websocket\r\n"
                f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
                "Sec-WebSocket-Version: 13\r\n\r\n"
            ).encode()
        )
        buf = b""
        while b"\r\n\r\n" not in buf:
            chunk = self.sock.recv(4096)
            if not chunk:
                raise ConnectionError("websocket handshake: connection closed")
            buf += chunk
        head, _, self.buf = buf.partition(b"\r\n\r\n")
        if b" 101 " not in head.split(b"\r\n", 1)[0]:
            raise ConnectionError(f"websocket handshake refused: {head[:200]!r}")

    def _read(self, n: int) -> bytes:
        while len(self.buf) < n:
            chunk = self.sock.recv(1 << 20)
            if not chunk:
                raise ConnectionError("websocket closed")
            self.buf += chunk
        out, self.buf = self.buf[:n], self.buf[n:]
        return out

    def send(self, text: str) -> None:
        data = text.encode()
        n = len(data)
        head = bytes([0x81])  # FIN + text
        if n < 126:
            head += bytes([0x80 | n])
        elif n < 1 << 16:
            head += bytes([0x80 | 126]) + struct.pack(">H", n)
        else:
            head += bytes([0x80 | 127]) + struct.pack(">Q", n)
        mask = os.urandom(4)
        masked = (np.frombuffer(data, np.uint8) ^ np.resize(np.frombuffer(mask, np.uint8), n)).tobytes()
        self.sock.sendall(head + mask + masked)

    def recv(self) -> str:
        message = b""
        while True:
            b0, b1 = self._read(2)
            n = b1 & 0x7F
            if n == 126:
                n = struct.unpack(">H", self._read(2))[0]
            elif n == 127:
                n = struct.unpack(">Q", self._read(8))[0]
            if b1 & 0x80:  # servers do not mask, but be lenient
                mask = self._read(4)
                payload = bytes(b ^ mask[i % 4] for i, b in enumerate(self._read(n)))
            else:
                payload = self._read(n)
            op = b0 & 0x0F
            if op == 0x8:
                raise ConnectionError("websocket closed by the browser")
            if op in (0x9, 0xA):  # ping / pong
                continue
            message += payload
            if b0 & 0x80:
                return message.decode()

    def close(self) -> None:
        self.sock.close()


class DevTools:
    """Commands and events of one page target."""

    def __init__(self, ws_url: str):
        self.ws = WebSocket(ws_url)
        self.next_id = 0
        self.events: list[dict] = []

    def __call__(self, method: str, **params):
        self.next_id += 1
        self.ws.send(json.dumps({"id": self.next_id, "method": method, "params": params}))
        while True:
            msg = json.loads(self.ws.recv())
            if msg.get("id") == self.next_id:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg.get("result", {})
            self.events.append(msg)


class Chromium:
    """Headless Chromium with remote debugging on 127.0.0.1 and a fresh profile."""

    def __init__(self, exe: str, profile: Path, width: int = 1400, height: int = 900):
        self.profile = profile
        flags = [
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--enable-unsafe-swiftshader",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--no-first-run",
            "--no-default-browser-check",
            "--disable-extensions",
            "--metrics-recording-only",
            "--disable-breakpad",
            "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1",
            f"--user-data-dir={profile}",
            "--remote-debugging-address=127.0.0.1",
            "--remote-debugging-port=0",
            f"--window-size={width},{height}",
        ]
        self.log = tempfile.TemporaryFile()
        self.proc = subprocess.Popen(
            [exe, *flags, "about:blank"], stdin=subprocess.DEVNULL, stdout=self.log, stderr=self.log
        )
        port_file = profile / "DevToolsActivePort"
        deadline = time.monotonic() + 30
        while not (port_file.exists() and port_file.read_text().strip()):
            if self.proc.poll() is not None or time.monotonic() > deadline:
                self.log.seek(0)
                raise RuntimeError(
                    "chromium did not start: " + self.log.read().decode(errors="replace")[-500:]
                )
            time.sleep(0.05)
        self.port = int(port_file.read_text().split()[0])
        with urllib.request.urlopen(f"http://127.0.0.1:{self.port}/json/list", timeout=10) as f:
            targets = json.load(f)
        page = next(t for t in targets if t["type"] == "page")
        self.page = DevTools(page["webSocketDebuggerUrl"])

    def close(self) -> None:
        try:
            self.page.ws.close()
        finally:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


# ---------------------------------------------------------------------------------------------
# Pixels
# ---------------------------------------------------------------------------------------------


def decode_png(data: bytes) -> np.ndarray:
    from PIL import Image  # pillow comes with matplotlib, a dependency of blockrun

    return np.asarray(Image.open(io.BytesIO(data)).convert("RGB")).astype(np.int16)


def near(img: np.ndarray, rgb, tol: int = 40) -> tuple[int, float]:
    """Pixels within ``tol`` (per channel) of colour ``rgb``, and the fraction of image columns
    holding one: a plotted series spans the panel, a legend dot or an icon does not."""
    m = np.all(np.abs(img - np.asarray(rgb, np.int16)) <= tol, axis=-1)
    return int(m.sum()), float(m.any(axis=0).mean())


def drawn(img: np.ndarray) -> bool:
    """Both series of the test's panel are on screen."""
    return all(n > 600 and span > 0.4 for n, span in (near(img, PALETTE[0]), near(img, PALETTE[1])))


def not_blank(img: np.ndarray) -> bool:
    return len(np.unique(img.reshape(-1, 3), axis=0)) > 50 and img.std() > 10


def screenshot(page, path: Path) -> np.ndarray:
    data = base64.b64decode(page("Page.captureScreenshot", format="png")["data"])
    path.write_bytes(data)
    return decode_png(data)


# ---------------------------------------------------------------------------------------------


@pytest.fixture()
def quiet_home(tmp_path, monkeypatch):
    """HOME in a temporary folder with rerun analytics disabled (for the rerun server)."""
    home = tmp_path / "home"
    home.mkdir()
    for k, sub in (
        ("HOME", ""),
        ("XDG_CONFIG_HOME", ".config"),
        ("XDG_DATA_HOME", ".local/share"),
        ("XDG_CACHE_HOME", ".cache"),
    ):
        monkeypatch.setenv(k, str(home / sub) if sub else str(home))
    subprocess.run([rerun_binary(), "analytics", "disable"], check=True, capture_output=True)
    assert json.loads((home / ".config/rerun/analytics.json").read_text())["analytics_enabled"] is False
    return home


DIAGRAM = {
    "name": "browser_demo",
    "sim": {"t_end": 4.0, "dt": 0.002},
    "blocks": {
        "src": {"type": "sine", "params": {"amplitude": 1.0, "frequency_hz": 0.5}},
        "v": {"type": "integrator"},
        "x": {"type": "integrator", "params": {"x0": 1.0}},
        "g": {"type": "gain", "params": {"k": -4.0}},
        "s": {"type": "sum", "params": {"signs": "++"}},
    },
    "connections": [
        {"from": "src.y", "to": "s.u1"},
        {"from": "g.y", "to": "s.u2"},
        {"from": "s.y", "to": "v.u"},
        {"from": "v.y", "to": "x.u"},
        {"from": "x.y", "to": "g.u"},
    ],
    # one panel with two series: colours PALETTE[0] (blue) and PALETTE[1] (orange)
    "views": [{"name": "oscillator", "signals": ["x.y", "src.y"]}],
    "log": ["x.y", "src.y"],
}


@pytest.mark.skipif(
    CHROMIUM is None,
    reason="no Chromium on this machine (Debian: apt-get install chromium; .ci/run installs it)",
)
def test_web_viewer_renders_the_recording(tmp_path, quiet_home):
    import rerun as rr

    rr.set_strict_mode(True)
    try:
        system = load(DIAGRAM)
        recorder = make_recorder(system, tmp_path / "out", mode="serve")
        res = run(compile_system(system), recorder=recorder)
    finally:
        rr.set_strict_mode(False)
    browser = None
    try:
        assert res.status == "ok" and recorder.error is None and recorder.warnings == []
        assert recorder.address.startswith("http://127.0.0.1:")
        browser = Chromium(CHROMIUM, tmp_path / "profile")
        page = browser.page
        page("Page.enable")
        page("Network.enable")
        page("Page.navigate", url=recorder.address)
        shot = tmp_path / "web_viewer.png"
        img = None
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            time.sleep(2.0)
            img = screenshot(page, shot)
            if drawn(img):
                time.sleep(2.0)  # one more frame, for a settled picture
                img = screenshot(page, shot)
                break
        keep = os.environ.get("BLOCKRUN_SCREENSHOT_DIR")
        if keep:
            Path(keep).mkdir(parents=True, exist_ok=True)
            shutil.copy(shot, Path(keep) / shot.name)
        assert img is not None and not_blank(img), f"blank page; see {shot}"
        # the two series are drawn: lines across the panel, far more than a legend dot
        assert drawn(img), (
            f"series not rendered (blue {near(img, PALETTE[0])}, orange "
            f"{near(img, PALETTE[1])}: pixels, column fraction); see {shot}"
        )
        # control: the same viewer without the recording (its welcome screen) must not pass
        page("Page.navigate", url=recorder.address.split("?", 1)[0])
        control = tmp_path / "welcome.png"
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            time.sleep(2.0)
            ctl = screenshot(page, control)
            if not_blank(ctl):
                break
        if keep:
            shutil.copy(control, Path(keep) / control.name)
        assert not_blank(ctl) and not drawn(ctl), f"the check cannot tell; see {control}"
        # nothing but 127.0.0.1 answered (telemetry and update checks stay on the machine)
        answered = {
            e["params"]["response"]["url"]
            for e in page.events
            if e.get("method") == "Network.responseReceived"
        }
        assert answered, "no responses recorded"
        hosts = {u.split("/")[2].rsplit(":", 1)[0] for u in answered if u.startswith("http")}
        assert hosts <= {"127.0.0.1"}, hosts
    finally:
        if browser is not None:
            browser.close()
        recorder.close()
