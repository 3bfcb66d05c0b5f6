"""The numba compile apart from the run: no run waits for the compiler.

Under ``--backend auto`` a ``blockrun`` run whose compiled loop is not in the cache does not
wait for the compiler (fig9: ~20 s, longer on a busy machine) when the interpreted run would be
over first (:func:`python_first`): it starts the compile in a separate, detached process and
runs the Python loop at once; the compiled loop is ready for the next run of the same
structure. A run that would take longer interpreted than the compile takes compiles first, as
before, saying so: a run keeps the loop it started on (there is no hand-over in the middle of a
run). The numbers do not depend on the loop: the backends are bit-identical.

* **One compile per structure at a time.** The child holds an exclusive lock on
  ``<cache>/<key>.compiling`` for the whole compile (the kernel drops it when the process ends,
  however it ends); a run that finds it held does not start another, and reads from the file
  since when the compile has been running (the progress line shows it).
* **Never a half-written entry.** numba writes its own cache files atomically, and the marker
  that makes a later run trust the entry (``<module>.ok``, :mod:`.numba_backend`) is written
  (under a temporary name, then renamed) only after the loop compiled and ran its zero-step
  check; a child killed before that leaves no marker, and the next run starts a new compile.
* **No text from the user reaches a shell or code.** The child is ``python -m
  runner.backends.background SPEC`` without a shell; SPEC is a JSON file in the cache folder
  holding how to load the diagram (its path or its data, the overrides, the plug-in modules),
  which the child loads with the same safe loader as the run.
* The child runs at a lower priority (``nice`` 10), with its output in ``<key>.log``.
  ``$BLOCKRUN_BACKGROUND_COMPILE=0`` turns all this off: ``auto`` then compiles before the run,
  as ``--backend numba`` always does.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from ..posix import has_flock, lock_exclusive, make_private_dirs

__all__ = ["ENV", "compiling_since", "enabled", "ensure_compiling", "main", "python_first"]

ENV = "BLOCKRUN_BACKGROUND_COMPILE"


def enabled() -> bool:
    """False when ``$BLOCKRUN_BACKGROUND_COMPILE`` is ``0``/``no``/``off``/``false``, or without ``flock``."""
    if not has_flock():  # (no fcntl: the one-compile-per-structure lock cannot be held)
        return False
    return os.environ.get(ENV, "1").strip().lower() not in ("0", "no", "off", "false")


PY_UNIT_STEP = 5e-6
"""Seconds per unit and step of the Python loop on floats (fig9: 128 us per step for 22 units on
this project's machine, the peer quarter car 16 us for 7: 5.8 and 2.3 us; the larger taken)."""
PY_ARRAYS = (20e-6, 1.1e-6)
"""Per unit and step of the Python loop on arrays of B scenarios: a + b B seconds (fig9, B = 100:
22.9 us per step and scenario for 22 units, 1.04 us per unit and scenario)."""
COMPILE_UNIT = 0.6
"""Seconds of a cold numba compile per unit (fig9: 18 s for 22 units, the peer car 2.2 s for 7)."""


def python_first(system) -> tuple[bool, float, float]:
    """Whether the Python loop would finish before the compile does: (yes, its estimate, the compile's).

    Without a hand-over in the middle of a run (a run keeps the loop it started on), a long
    interpreted run would cost more than waiting for the compiler: a 100-seed sweep of fig9 is
    ~230 s interpreted against ~35 s compiled. So the run takes the Python loop only when its
    estimated time is at most the compile's; otherwise it compiles first (saying so) and the
    background compile is not needed. The estimates are coarse (the constants above, measured on
    this project's machine kind); what matters is their ratio, which the machine's load scales alike.
    """
    from ..engine import SCALAR_LOOPS_UP_TO
    from ..graph import schedule

    units = sum(len(schedule(system.group(k))) for k in range(system.n_groups))
    steps = round(system.sim.t_end / system.sim.dt)
    B = system.batch
    if B <= SCALAR_LOOPS_UP_TO:
        py = PY_UNIT_STEP * units * steps * B
    else:
        py = (PY_ARRAYS[0] + PY_ARRAYS[1] * B) * units * steps
    cc = 1.0 + COMPILE_UNIT * units
    return py <= cc, py, cc


def _lock_path(key: str) -> Path:
    from .numba_backend import cache_dir

    return cache_dir() / f"{key}.compiling"


def _try_lock(path: Path):
    """An open file holding the exclusive lock on ``path``, or None when another process holds it."""
    make_private_dirs(path.parent)
    f = open(path, "a+", encoding="utf-8")  # noqa: SIM115 - the lock lives as long as the file
    try:
        lock_exclusive(f.fileno())
    except OSError:
        f.close()
        return None
    return f


def compiling_since(key: str) -> float | None:
    """The wall time (``time.time()``) since which a compile of ``key`` runs, else None."""
    path = _lock_path(key)
    if not path.exists():
        return None
    held = _try_lock(path)
    if held is not None:  # nobody compiles it now
        held.close()
        return None
    try:
        return float(json.loads(path.read_text(encoding="utf-8"))["since"])
    except (OSError, ValueError, KeyError, TypeError):
        return time.time()


def ensure_compiling(key: str, recipe: dict[str, Any]) -> float:
    """Start the compile of ``key`` in the background unless one runs; return since when it runs.

    ``recipe``: ``{"source": path or diagram data, "sets": {...}, "t_end", "dt", "plugins": [...]}``
    (JSON-able), what the child needs to load the same structure. This process takes the lock
    and hands its open file to the child (``pass_fds``: the lock belongs to the open file, so it
    is the child's from then on), so no second compile can start in between.
    """
    from .numba_backend import cache_dir

    held = _try_lock(_lock_path(key))
    if held is None:
        return compiling_since(key) or time.time()
    folder = cache_dir()
    since = time.time()
    try:
        held.seek(0)
        held.truncate()
        held.write(json.dumps({"since": since, "parent": os.getpid()}))
        held.flush()
        spec = folder / f"{key}.spec.json"
        tmp = spec.with_name(f".{spec.name}.{os.getpid()}.tmp")
        tmp.write_text(json.dumps({"key": key, **recipe}, default=str), encoding="utf-8")
        os.replace(tmp, spec)
        with open(folder / f"{key}.log", "ab") as log:
            subprocess.Popen(  # noqa: S603 - a fixed argument list, no shell
                [sys.executable, "-m", "runner.backends.background", str(spec), str(held.fileno())],
                stdin=subprocess.DEVNULL,
                stdout=log,
                stderr=log,
                pass_fds=(held.fileno(),),
                start_new_session=True,  # a Ctrl-C of the run does not stop the compile
                env=dict(os.environ, BLOCKRUN_BACKEND="numba", **{ENV: "0"}),
            )
    finally:
        held.close()  # the child's copy keeps the lock
    return since


def main(argv: list[str] | None = None) -> int:
    """The child: load the recipe's diagram and compile its loop into the cache, holding the lock."""
    argv = sys.argv[1:] if argv is None else argv
    spec_path = Path(argv[0])
    recipe = json.loads(spec_path.read_text(encoding="utf-8"))
    key = str(recipe["key"])
    if len(argv) > 1:  # the lock handed over by the run that started this compile
        held = os.fdopen(int(argv[1]), "a+", encoding="utf-8")
    else:  # started by hand
        held = _try_lock(_lock_path(key))
        if held is None:
            print(f"{key}: another process compiles it", flush=True)
            return 0
    try:
        held.seek(0)
        try:
            since = float(json.loads(held.read() or "{}").get("since", time.time()))
        except ValueError:
            since = time.time()
        held.seek(0)
        held.truncate()
        held.write(json.dumps({"since": since, "pid": os.getpid()}))
        held.flush()
        try:
            os.nice(10)
        except OSError:
            pass
        from ..block import load_plugins
        from ..diagram import load
        from .numba_backend import compile_numba

        load_plugins(list(recipe.get("plugins") or []))
        t0 = time.perf_counter()
        system = load(
            recipe["source"], sets=recipe.get("sets") or None, t_end=recipe.get("t_end"), dt=recipe.get("dt")
        )
        comp = compile_numba(system)
        hit = all(c.cache_hit for _, c in comp.parts) if hasattr(comp, "parts") else comp.cache_hit
        print(
            f"{key}: {'already cached' if hit else 'compiled'} in {time.perf_counter() - t0:.1f} s "
            f"({system.name})",
            flush=True,
        )
        try:
            spec_path.unlink()
        except OSError:
            pass
        return 0
    finally:
        held.close()


if __name__ == "__main__":  # pragma: no cover - the child process
    sys.exit(main())
