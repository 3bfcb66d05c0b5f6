"""Loop backends: ``python`` (the reference, :mod:`runner.engine`) and ``numba`` (compiled).

:func:`compile_with` picks one: the ``backend`` argument (``--backend``), else the diagram's
``sim: {backend: ...}``, else ``$BLOCKRUN_BACKEND``, else ``auto``. ``auto`` compiles with numba
when every block of the diagram can be compiled and otherwise runs the Python backend, saying in
one line which block could not be compiled and why. :mod:`.numba_backend` compiles the same loop
as the Python engine, calling the blocks' own functions (``numba_ops`` teaches numba
:mod:`runner.ops`); :mod:`.blas` gives numba scipy's BLAS and LAPACK without ``scipy.linalg``.
"""

from __future__ import annotations

import os
import sys
from typing import Callable

from ..errors import BlockrunError

__all__ = ["BACKENDS", "BackendError", "backend_note", "chosen_backend", "compile_with"]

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


def _say(line: str) -> None:
    print(line, file=sys.stderr)


def compile_with(
    system,
    backend: str | None = None,
    *,
    log: list[str] | None = None,
    scalar: bool | None = None,
    say: Callable[[str], None] = _say,
):
    """Compile ``system`` with the chosen backend; ``auto`` falls back to Python with one line."""
    from ..engine import compile_system

    name = chosen_backend(system, backend)
    if name == "python" or scalar is False:  # scalar=False: arrays of shape (1,), a Python-only mode
        return compile_system(system, scalar=scalar, log=log)
    from .blas import preload

    preload()  # numba's BLAS and LAPACK without importing scipy.linalg (see runner.backends.blas)
    try:
        from .numba_backend import NotCompilable, compile_numba
    except ImportError as e:  # numba missing or broken on this platform
        if name == "numba":
            raise BackendError(f"the numba backend is not available: {e}") from None
        say(f"note: numba is not available ({e}); running the Python backend")
        return compile_system(system, scalar=scalar, log=log)
    try:
        return compile_numba(system, log=log)
    except NotCompilable as e:
        if name == "numba":
            raise BackendError(f"backend numba: {e}; use --backend python (or auto)") from None
        say(f"note: {e}; running the Python backend")
        return compile_system(system, scalar=scalar, log=log)


def backend_note(comp) -> str | None:
    """``backend numba: compiled in 1.23 s (from the cache)`` for a compiled loop; None for Python."""
    loops = [c for _, c in comp.parts] if hasattr(comp, "parts") else [comp]
    if getattr(loops[0], "backend", "python") == "python":
        return None
    seconds = sum(c.compile_time for c in loops)
    cached = " (from the cache)" if all(c.cache_hit for c in loops) else ""
    return f"backend numba: compiled in {seconds:.2f} s{cached}, not counted in the wall time"
