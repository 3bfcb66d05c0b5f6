"""Session-wide test settings: no telemetry leaves the machine.

The suite runs the Python backend unless ``BLOCKRUN_BACKEND`` says otherwise.

Every test runs with HOME and the XDG folders in a throw-away directory in which rerun's
analytics are disabled, so neither the SDK nor a viewer started by a test reads the user's
config or sends usage data.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest


@pytest.fixture(scope="session", autouse=True)
def _no_telemetry():
    home = Path(tempfile.mkdtemp(prefix="blockrun-test-home-"))
    old = {k: os.environ.get(k) for k in ("HOME", "XDG_CONFIG_HOME", "XDG_DATA_HOME", "XDG_CACHE_HOME")}
    os.environ.update(
        HOME=str(home),
        XDG_CONFIG_HOME=str(home / ".config"),
        XDG_DATA_HOME=str(home / ".local/share"),
        XDG_CACHE_HOME=str(home / ".cache"),
    )
    # the suite runs the Python backend (the reference) unless told otherwise; the numba backend
    # has its own tests (tests/test_numba_backend.py), which ask for it explicitly
    old_backend = os.environ.get("BLOCKRUN_BACKEND")
    os.environ.setdefault("BLOCKRUN_BACKEND", "python")
    rerun = Path(sys.executable).with_name("rerun")
    if rerun.exists():
        subprocess.run([str(rerun), "analytics", "disable"], capture_output=True, timeout=60)
    yield
    old["BLOCKRUN_BACKEND"] = old_backend
    for k, v in old.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v
