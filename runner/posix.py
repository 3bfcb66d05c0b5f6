"""What blockrun needs of a POSIX system, in one place: the folder lock, workers tied to their parent.

blockrun runs on Linux (tested) and should on macOS and the BSDs; it does not run on Windows,
because the output folder's lock is ``fcntl.flock`` (:func:`lock_exclusive`). Everything here
that the system cannot do fails with one :class:`UnsupportedSystemError` line naming the system,
never an ImportError at import time: ``import runner.posix`` works everywhere.

* :func:`lock_exclusive` / :func:`unlock`: a non-blocking exclusive ``flock`` on an open file
  (the kernel drops it when the process ends, however it ends).
* :func:`die_with_parent`: called in a worker process (a ``ProcessPoolExecutor`` initializer), the
  worker ends when its parent ends, even by SIGKILL: ``prctl(PR_SET_PDEATHSIG, SIGKILL)`` on Linux,
  elsewhere a daemon thread that polls ``os.getppid()`` every 0.5 s.
* :func:`make_private_dirs`: a folder and each missing parent created with mode 0o700 (``mkdir``'s
  ``parents=True`` gives the parents the umask's mode, so a cache's root would be readable by all).
* :func:`owner_problem` / :func:`private_or_missing`: whether another user could write a path.
* :func:`usable_cores`: the cores this process may run on (``os.sched_getaffinity`` where there
  is one, else ``os.cpu_count``).
"""

from __future__ import annotations

import os
import signal
import stat
import sys
import threading
import time

from .errors import BlockrunError

__all__ = [
    "UnsupportedSystemError",
    "die_with_parent",
    "has_flock",
    "lock_exclusive",
    "make_private_dirs",
    "owner_problem",
    "private_or_missing",
    "unlock",
    "usable_cores",
]

try:  # absent on Windows
    import fcntl as _fcntl
except ImportError:  # pragma: no cover - not on the systems the tests run on
    _fcntl = None

PR_SET_PDEATHSIG = 1
"""From <linux/prctl.h>."""

WATCH_PERIOD = 0.5
"""Seconds between two looks at the parent pid where there is no PR_SET_PDEATHSIG."""


class UnsupportedSystemError(BlockrunError):
    """A POSIX facility blockrun needs is missing on this system (exit code 2)."""

    exit_code = 2


def _require_fcntl():
    if _fcntl is None:  # pragma: no cover
        raise UnsupportedSystemError(
            f"the output folder's lock needs fcntl.flock, which {sys.platform} does not have; "
            "blockrun runs on Linux and macOS (on Windows use WSL)"
        )
    return _fcntl


def has_flock() -> bool:
    """Whether this system has ``fcntl.flock`` (every POSIX system; not Windows)."""
    return _fcntl is not None


def lock_exclusive(fd: int) -> None:
    """An exclusive ``flock`` on ``fd`` at once; BlockingIOError when another process holds it."""
    f = _require_fcntl()
    f.flock(fd, f.LOCK_EX | f.LOCK_NB)


def unlock(fd: int) -> None:
    """Release the ``flock`` on ``fd`` (closing the file does too)."""
    f = _require_fcntl()
    f.flock(fd, f.LOCK_UN)


def make_private_dirs(folder) -> None:
    """Create ``folder`` and every missing parent with mode 0o700 (existing ones are left alone)."""
    from pathlib import Path

    missing = []
    p = Path(folder)
    while not os.path.lexists(p) and p != p.parent:
        missing.append(p)
        p = p.parent
    for m in reversed(missing):
        m.mkdir(mode=0o700, exist_ok=True)


def owner_problem(path) -> tuple[str, str] | None:
    """Why another user could write ``path`` (what, and how to fix it), or None when only this user can.

    A symbolic link counts as what it points to, and the link itself must be this user's too.
    Without POSIX owners (Windows) there is nothing to check: None. ``path`` must exist.
    """
    if not hasattr(os, "getuid"):
        return None
    uid = os.getuid()
    link, st = os.lstat(path), os.stat(path)
    if stat.S_ISLNK(link.st_mode) and link.st_uid != uid:
        return f"is a symbolic link owned by another user (uid {link.st_uid})", "remove it"
    if st.st_uid != uid:
        return f"belongs to another user (uid {st.st_uid}, not {uid})", "use a folder of your own"
    if st.st_mode & 0o022:
        mode = f"mode {stat.S_IMODE(st.st_mode):o}"
        return f"is writable by its group or by other users ({mode})", f"chmod go-w {path}"
    return None


def private_or_missing(path) -> bool:
    """Whether ``path`` is missing, or only this user can write it (:func:`owner_problem`)."""
    try:
        return owner_problem(path) is None
    except FileNotFoundError:
        return True
    except OSError:
        return False


def usable_cores() -> int:
    """The number of cores this process may run on (at least 1)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # pragma: no cover - macOS has no sched_getaffinity
        return max(1, os.cpu_count() or 1)


def _prctl_pdeathsig(sig: int) -> bool:
    """``prctl(PR_SET_PDEATHSIG, sig)`` through libc; False where it is not available."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0) == 0
    except (OSError, AttributeError):  # pragma: no cover - a libc without prctl
        return False


def _watch_parent(parent: int) -> None:  # pragma: no cover - the fallback of other systems
    while True:
        if os.getppid() != parent:
            os._exit(1)
        time.sleep(WATCH_PERIOD)


def die_with_parent(parent: int) -> None:
    """End this (worker) process when process ``parent`` ends, however the parent ends.

    For a ``ProcessPoolExecutor(initializer=die_with_parent, initargs=(os.getpid(),))``. A parent
    that ended before the call (the worker was re-parented already) ends the worker at once.
    """
    if not _prctl_pdeathsig(signal.SIGKILL):  # pragma: no cover - other systems
        threading.Thread(target=_watch_parent, args=(parent,), daemon=True, name="blockrun-parent").start()
    if os.getppid() != parent:  # the parent died before the prctl took effect
        os._exit(1)
