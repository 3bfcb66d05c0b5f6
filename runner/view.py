"""``blockrun view FILE.rrd [--web]``: open an existing recording, every server on 127.0.0.1.

The ``rerun`` command binds its servers to 0.0.0.0 unless told otherwise, so the README's
``rerun out/fig9/fig9.rrd`` opens a port to the network. This starts the real viewer binary (not
its Python wrapper, so that stopping it stops the viewer) with ``--bind 127.0.0.1`` and ports of
its own:

* native: ``rerun FILE --bind 127.0.0.1 --port Q`` (the viewer's gRPC server on loopback);
* ``--web``: ``rerun FILE --serve-web --bind 127.0.0.1 --port Q --web-viewer-port P``, and the
  address ``http://127.0.0.1:P/?url=rerun+http://127.0.0.1:Q/proxy`` is printed.

``blockrun view`` then waits for the viewer (Ctrl-C stops it) and exits 0; a file that is not
there or not a regular file is one line and exit code 2. ``blockrun view --catalog DIR`` serves a
folder of runs through rerun's catalog server instead (``runner/catalog.py``).
"""

from __future__ import annotations

import argparse
import os
import signal
import socket
import stat
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import quote

from .errors import DiagramError
from .yamlio import printable

__all__ = ["ViewerProcess", "add_arguments", "cmd_view", "main", "start_viewer"]

LOOPBACK = "127.0.0.1"
START_TIMEOUT = 30.0


def rerun_binary() -> str:
    """The ``rerun`` executable shipped with rerun-sdk (one search: ``runner.recording.viewer``)."""
    from .recording.viewer import rerun_binary as _find  # noqa: PLC0415

    return _find()


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((LOOPBACK, 0))
        return s.getsockname()[1]


def _port_open(port: int) -> bool:
    try:
        with socket.create_connection((LOOPBACK, port), timeout=0.2):
            return True
    except OSError:
        return False


@dataclass
class ViewerProcess:
    """A started viewer: the process, its loopback ports and (web) the address to open."""

    popen: subprocess.Popen
    ports: tuple[int, ...]
    address: str | None
    log: object

    def stop(self, timeout: float = 10.0) -> int:
        """Terminate the viewer (kill it after ``timeout``); its exit code."""
        if self.popen.poll() is None:
            self.popen.terminate()
            try:
                self.popen.wait(timeout)
            except subprocess.TimeoutExpired:
                self.popen.kill()
                self.popen.wait()
        return self.popen.returncode

    def tail(self) -> str:
        try:
            self.log.seek(0)
            lines = self.log.read().decode("utf-8", "replace").strip().splitlines()
        except (OSError, ValueError):
            return ""
        return printable(lines[-1])[:300] if lines else ""


def check_recording(path: str | Path) -> Path:
    """``path`` if it is a readable regular file; else a DiagramError (exit code 2)."""
    p = Path(path)
    try:
        st = os.stat(p)
    except OSError as e:
        raise DiagramError(
            f"cannot open the recording ({e.strerror})",
            file=str(p),
            suggestion="give the path of an .rrd file, e.g. out/fig9/fig9.rrd",
        ) from None
    if not stat.S_ISREG(st.st_mode):
        raise DiagramError("is not a regular file", file=str(p), suggestion="give the path of an .rrd file")
    if not os.access(p, os.R_OK):
        raise DiagramError("is not readable", file=str(p), suggestion="check its permissions")
    return p


def viewer_command(exe: str, path: Path, web: bool, grpc_port: int, web_port: int | None) -> list[str]:
    """The command line: every server bound to 127.0.0.1; the recording as an absolute path (a
    name starting with ``-`` is never read as an option)."""
    cmd = [exe, os.path.abspath(path), "--bind", LOOPBACK, "--port", str(grpc_port)]
    if web:
        cmd += ["--serve-web", "--web-viewer-port", str(web_port)]
    return cmd


def start_viewer(path: str | Path, web: bool = False, *, timeout: float = START_TIMEOUT) -> ViewerProcess:
    """Start the viewer on ``path`` and wait until its ports answer on 127.0.0.1.

    Raises
    ------
    DiagramError
        The file is not a readable regular file.
    RuntimeError
        No display for the native viewer, no rerun binary, or the viewer did not start (the
        message carries the last line of its log).
    """
    p = check_recording(path)
    display = os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    if not web and sys.platform.startswith("linux") and not display:
        raise RuntimeError("no display for the native viewer (DISPLAY is not set); use --web")
    exe = rerun_binary()
    grpc_port = _free_port()
    web_port = _free_port() if web else None
    log = tempfile.TemporaryFile()
    popen = subprocess.Popen(
        viewer_command(exe, p, web, grpc_port, web_port), stdin=subprocess.DEVNULL, stdout=log, stderr=log
    )
    ports = (grpc_port,) + ((web_port,) if web_port else ())
    address = None
    if web:
        grpc_url = f"rerun+http://{LOOPBACK}:{grpc_port}/proxy"
        address = f"http://{LOOPBACK}:{web_port}/?url={quote(grpc_url, safe='')}"
    proc = ViewerProcess(popen, ports, address, log)
    deadline = time.monotonic() + timeout
    while not all(_port_open(q) for q in ports):
        if popen.poll() is not None or time.monotonic() > deadline:
            why = proc.tail() or (f"exit code {popen.returncode}" if popen.poll() is not None else "timeout")
            proc.stop()
            raise RuntimeError(f"the {'web ' if web else ''}viewer did not start ({why})")
        time.sleep(0.05)
    return proc


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The arguments of ``blockrun view`` (for the CLI's subparser)."""
    p.add_argument("recording", nargs="?", help="the .rrd file (e.g. out/fig9/fig9.rrd)")
    p.add_argument(
        "--web", action="store_true", help="serve the web viewer on 127.0.0.1 and print its address"
    )
    p.add_argument(
        "--catalog",
        metavar="DIR",
        help="serve every .rrd below DIR (runs, a recorded study) through rerun's catalog server on "
        "127.0.0.1 and print its address; the runs' parameters are queryable properties",
    )


def cmd_view(args: argparse.Namespace) -> int:
    """Start the viewer, print where it is, wait for it; Ctrl-C (or SIGTERM) stops it. Exit 0.

    ``--catalog DIR``: :func:`runner.catalog.cmd_catalog` instead."""
    if getattr(args, "catalog", None) is not None:
        if args.recording is not None or args.web:
            raise DiagramError(
                "--catalog serves a folder: give no recording and no --web with it",
                file="<command line>",
                suggestion="blockrun view --catalog DIR, or blockrun view FILE.rrd [--web]",
            )
        from .catalog import cmd_catalog  # noqa: PLC0415

        return cmd_catalog(args)
    if args.recording is None:
        raise DiagramError(
            "give a recording (.rrd) or --catalog DIR",
            file="<command line>",
            suggestion="e.g. blockrun view out/fig9/fig9.rrd",
        )
    try:
        proc = start_viewer(args.recording, web=args.web)
    except RuntimeError as e:
        print(f"error: {printable(e)}", file=sys.stderr)
        return 1
    if proc.address:
        print(f"web viewer: {proc.address}  (Ctrl-C stops it)", flush=True)
    else:
        print(f"viewer started on {printable(args.recording)} (close its window or press Ctrl-C)", flush=True)
    old = signal.signal(signal.SIGTERM, lambda *a: (_ for _ in ()).throw(KeyboardInterrupt()))
    try:
        proc.popen.wait()
    except KeyboardInterrupt:
        pass
    finally:
        signal.signal(signal.SIGTERM, old)
        proc.stop()
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python -m runner.view FILE [--web]`` (what ``blockrun view`` will call)."""
    ap = argparse.ArgumentParser(
        prog="blockrun view", description="Open a recording, servers on 127.0.0.1 only."
    )
    add_arguments(ap)
    args = ap.parse_args(argv)
    try:
        return cmd_view(args)
    except DiagramError as e:
        print(f"error: {printable(e)}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
