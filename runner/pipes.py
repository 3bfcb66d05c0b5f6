"""Quiet exits into a closed pipe: ``blockrun blocks | head`` ends without a BrokenPipeError traceback.

When the reader of stdout goes away (``head`` has its lines), the next write or the final flush
raises ``BrokenPipeError``; uncaught, Python prints a traceback, and at interpreter shutdown
"Exception ignored ... BrokenPipeError" with exit code 120. :func:`guarded` runs the command,
flushes stdout itself, and on a broken pipe points stdout at /dev/null (so the shutdown flush
cannot fail again) and returns :data:`EXIT_BROKEN_PIPE`.

The wiring: ``[project.scripts] blockrun = "runner.cli:entry"`` with
``def entry(): sys.exit(guarded(main))``. SIGPIPE keeps Python's default (ignored, so a closed
socket of the recorder is an exception, never a silent death of the run).
"""

from __future__ import annotations

import os
import sys
from typing import Any, Callable

__all__ = ["EXIT_BROKEN_PIPE", "guarded", "silence_stdout"]

EXIT_BROKEN_PIPE = 0
"""What a command returns when its reader went away: the reader had what it asked for."""


def silence_stdout() -> None:
    """Point file descriptor 1 at /dev/null, so later writes and the shutdown flush succeed."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):  # pragma: no cover - stdout without a descriptor
        pass


def guarded(fn: Callable[..., int], *args: Any, **kwargs: Any) -> int:
    """``fn(*args, **kwargs)`` with a closed stdout pipe turned into a quiet exit.

    Returns
    -------
    int
        ``fn``'s exit code, or :data:`EXIT_BROKEN_PIPE` when stdout's reader went away.
    """
    try:
        rc = fn(*args, **kwargs)
        sys.stdout.flush()  # a pipe that closed after the last write fails here, not at shutdown
        return rc
    except BrokenPipeError:
        silence_stdout()
        return EXIT_BROKEN_PIPE
