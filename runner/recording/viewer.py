"""The rerun viewer as a separate process: a native viewer (``--spawn``) or the web viewer
(``--serve``, bound to 127.0.0.1 only), started and waited for; never part of the run."""

from __future__ import annotations

import os
import re
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable
from urllib.parse import quote

__all__ = ["rerun_binary", "start_viewer", "Viewer"]


def rerun_binary() -> str:
    """Path of the ``rerun`` executable shipped with rerun-sdk (not its Python wrapper)."""
    try:
        import rerun_cli  # noqa: PLC0415

        exe = Path(rerun_cli.__file__).parent / ("rerun.exe" if os.name == "nt" else "rerun")
        if exe.is_file():
            return str(exe)
    except ImportError:
        pass
    found = shutil.which("rerun")
    if found:
        return found
    raise FileNotFoundError("the rerun executable (installed with rerun-sdk) was not found")


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _port_open(port: int) -> bool:
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=0.2):
            return True
    except OSError:
        return False


@dataclass
class _Proc:
    popen: subprocess.Popen
    log: Any
    kind: str
    ports: tuple[int, ...] = ()

    def tail(self) -> str:
        try:
            self.log.seek(0)
            text = self.log.read().decode(errors="replace")
        except (OSError, ValueError):
            return ""
        lines = [ln for ln in text.splitlines() if ln.strip()]
        if not lines:
            return ""
        return re.sub(r" at \S+\.rs:\d+:?", "", lines[-1])[-300:]  # drop Rust source locations


@dataclass
class Viewer:
    """A started viewer: its process, the gRPC URL to stream to, the web address (serve mode)."""

    proc: _Proc
    grpc_url: str
    address: str | None = None


def start_viewer(mode: str, path: Path, warn: Callable[[str], None]) -> Viewer | None:
    """Start a native viewer (``spawn``) or the web-viewer server (``serve``) on 127.0.0.1.

    Problems are passed to ``warn`` (the recording is still written to ``path``); None then.
    """
    try:
        exe = rerun_binary()
    except FileNotFoundError as e:
        warn(f"{e}; no viewer, the recording is saved to {path}")
        return None
    grpc_port = _free_port()
    log = tempfile.TemporaryFile()
    if mode == "spawn":
        if sys.platform.startswith("linux") and not (
            os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
        ):
            warn(
                f"no display for the native viewer (DISPLAY is not set); open the recording "
                f"later with `rerun {path}`"
            )
            return None
        cmd = [exe, "--bind", "127.0.0.1", "--port", str(grpc_port), "--expect-data-soon"]
        popen = subprocess.Popen(
            cmd, stdin=subprocess.DEVNULL, stdout=log, stderr=log, start_new_session=True
        )  # the viewer outlives the run
        ports: tuple[int, ...] = (grpc_port,)
    else:
        web_port = _free_port()
        cmd = [
            exe,
            "--serve-web",
            "--bind",
            "127.0.0.1",
            "--port",
            str(grpc_port),
            "--web-viewer-port",
            str(web_port),
        ]
        popen = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=log, stderr=log)
        ports = (grpc_port, web_port)
    proc = _Proc(popen, log, mode, ports)
    if not _wait_for_ports(proc, ports, mode, path, warn):
        return None
    grpc_url = f"rerun+http://127.0.0.1:{grpc_port}/proxy"
    address = f"http://127.0.0.1:{ports[1]}/?url={quote(grpc_url, safe='')}" if mode == "serve" else None
    return Viewer(proc, grpc_url, address)


def _wait_for_ports(proc: _Proc, ports: tuple[int, ...], mode: str, path: Path, warn) -> bool:
    popen = proc.popen
    deadline = time.monotonic() + 20.0
    while not all(_port_open(p) for p in ports):
        if popen.poll() is not None or time.monotonic() > deadline:
            why = proc.tail() or (f"exit code {popen.returncode}" if popen.poll() is not None else "timeout")
            if popen.poll() is None:
                popen.kill()
                popen.wait()
            what = "native viewer" if mode == "spawn" else "web viewer"
            warn(f"the {what} did not start ({why}); the recording is saved to {path}")
            return False
        time.sleep(0.05)
    return True
