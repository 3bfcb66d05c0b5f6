"""Loop backends: ``python`` (the reference, :mod:`runner.engine`) and ``numba`` (compiled).

:func:`compile_with` picks one: the ``backend`` argument (``--backend``), else the diagram's
``sim: {backend: ...}``, else ``$BLOCKRUN_BACKEND``, else ``auto``. ``auto`` compiles with numba
when every block of the diagram can be compiled and otherwise runs the Python backend, saying in
one line which block could not be compiled and why. :mod:`.numba_backend` compiles the same loop
as the Python engine, calling the blocks' own functions (``numba_ops`` teaches numba
:mod:`runner.ops`); :mod:`.blas` gives numba scipy's BLAS and LAPACK without ``scipy.linalg``.

Threads (``--threads N``, ``sim: {threads: N}``, default 1): the numba backend runs a batch's
scenarios in N slices at once; a scenario's numbers are the same for every N. A single scenario
runs on one thread. The Python backend runs on one thread and says so in one line (never an
error: threads change no number, and ``auto`` may fall back to Python).
"""

from __future__ import annotations

import os
import sys
import time
from typing import Any, Callable

from ..errors import BlockrunError, DiagramError

__all__ = [
    "BACKENDS",
    "BackendError",
    "backend_note",
    "chosen_backend",
    "chosen_threads",
    "compile_with",
    "parse_threads",
]

BACKENDS = ("python", "numba", "auto")


class BackendError(BlockrunError):
    """``backend: numba`` asked for, and the diagram cannot be compiled (exit code 2)."""

    exit_code = 2


def chosen_backend(system, backend: str | None = None) -> str:
    """The backend asked for: argument, then ``sim.backend``, then ``$BLOCKRUN_BACKEND``, then auto."""
    name = backend or getattr(system.sim, "backend", None) or os.environ.get("BLOCKRUN_BACKEND") or "auto"
    if name not in BACKENDS:
        raise BackendError(f"unknown backend {name!r}; use one of {', '.join(BACKENDS)}")
    return name


def parse_threads(text: str | None, option: str = "--threads") -> int | None:
    """The value of ``--threads`` (None when not given): a whole number >= 1, else a DiagramError."""
    if text is None:
        return None
    try:
        value = int(str(text).strip(), 10)
    except ValueError:
        value = None
    if value is None or value < 1:
        raise DiagramError(
            f"{option} {text}: the number of threads is a whole number, at least 1",
            file="<command line>",
            suggestion=f"e.g. {option} 2 (1, the default, runs one thread)",
        )
    return value


def chosen_threads(system, threads: int | None = None) -> int:
    """The threads asked for: argument (``--threads``), then ``sim.threads``, then 1."""
    n = threads if threads is not None else getattr(system.sim, "threads", None) or 1
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise BackendError(f"threads must be a whole number of at least 1, not {n!r}")
    return n


def _numba_threads(system, threads: int) -> tuple[int, list[str]]:
    """``threads`` capped at what numba may use (with a note line); a single scenario runs on one."""
    from .numba_backend import thread_limit

    if system.batch == 1:
        return 1, []
    cap = thread_limit()
    if threads > cap:
        return cap, [
            f"note: threads {threads} is more than the {cap} this process may use "
            f"(numba's NUMBA_NUM_THREADS); running {cap}"
        ]
    return threads, []


_said: set[str] = set()
"""The notes :func:`_say` has printed in this process (a tune or a study compiles per batch)."""


def _say(line: str) -> None:
    """Print a note once per process, on a line of its own: on a terminal a progress bar may be
    on the current line (``\r`` without a newline), so the line is cleared first."""
    if line in _said:
        return
    _said.add(line)
    clear = "\r\033[K" if getattr(sys.stderr, "isatty", lambda: False)() else ""
    print(clear + line, file=sys.stderr)


def compile_with(
    system,
    backend: str | None = None,
    *,
    log: list[str] | None = None,
    scalar: bool | None = None,
    say: Callable[[str], None] = _say,
    threads: int | None = None,
    background: dict[str, Any] | None = None,
):
    """Compile ``system`` with the chosen backend; ``auto`` falls back to Python with one line.

    ``threads`` (default: ``sim.threads``, else 1) is the numba backend's thread count for a
    batch; the Python backend ignores it with one line. ``background`` (a recipe to load the same
    structure, see :func:`runner.backends.background.ensure_compiling`): under ``auto``, a loop
    that is not in the cache is compiled in a separate process while this run takes the Python
    loop (the compiled object then has ``compiling`` set: ``(key, since)``).
    """
    from ..engine import compile_system

    name = chosen_backend(system, backend)
    n_threads = chosen_threads(system, threads)

    def python(why: str | None = None):
        if why:
            say(why)
        if n_threads > 1:
            say(f"note: threads {n_threads} not used: the Python backend runs on one thread")
        return compile_system(system, scalar=scalar, log=log)

    if name == "python" or scalar is False:  # scalar=False: arrays of shape (1,), a Python-only mode
        return python()
    from .blas import preload

    preload()  # numba's BLAS and LAPACK without importing scipy.linalg (see runner.backends.blas)
    try:
        from .numba_backend import NotCached, NotCompilable, compile_numba, numba_version

        numba_version()  # the module imports numba only when it compiles or loads: is it there?
    except ImportError as e:  # numba missing or broken on this platform (PackageNotFoundError too)
        if name == "numba":
            raise BackendError(f"the numba backend is not available: {e}") from None
        return python(f"note: numba is not available ({e}); running the Python backend")
    used, notes = _numba_threads(system, n_threads)
    try:
        if name == "auto" and background is not None:
            from . import background as bg

            if bg.enabled():
                try:
                    comp = compile_numba(system, log=log, threads=used, only_cached=True)
                except NotCached as e:
                    first, py_s, cc_s = bg.python_first(system)
                    if not first:
                        say(
                            f"note: compiling the loop of this structure (its first run; about {cc_s:.0f} s "
                            f"here, interpreted it would take about {py_s:.0f} s)"
                        )
                        comp = compile_numba(system, log=log, threads=used)
                        for line in notes:
                            say(line)
                        return comp
                    since = bg.ensure_compiling(e.key, background)
                    comp = python(
                        "note: the compiled loop of this structure is not cached yet: it compiles in the "
                        "background (the next run uses it); this run takes the Python loop"
                    )
                    comp.compiling = (e.key, since)
                    return comp
                for line in notes:
                    say(line)
                return comp
        comp = compile_numba(system, log=log, threads=used)
    except NotCompilable as e:
        if name == "numba":
            raise BackendError(f"backend numba: {e}; use --backend python (or auto)") from None
        return python(f"note: {e}; running the Python backend")
    for line in notes:
        say(line)
    return comp


def backend_note(comp) -> str | None:
    """``backend numba: compiled in 1.23 s (from the cache)`` for a compiled loop; None for Python."""
    loops = [c for _, c in comp.parts] if hasattr(comp, "parts") else [comp]
    if getattr(loops[0], "backend", "python") == "python":
        if getattr(comp, "compiling", None) is None:
            return None
        from .background import compiling_since

        key, since = comp.compiling
        now = compiling_since(key)
        state = f"still compiling ({time.time() - now:.0f} s so far)" if now is not None else "compiled"
        return f"backend python while numba compiles apart: the compiled loop is {state}, for the next run"
    seconds = sum(c.compile_time for c in loops)
    cached = " (from the cache)" if all(c.cache_hit for c in loops) else ""
    threads = max(getattr(c, "threads", 1) for c in loops)
    on = f"; {threads} threads" if threads > 1 else ""
    return f"backend numba: compiled in {seconds:.2f} s{cached}, not counted in the wall time{on}"
