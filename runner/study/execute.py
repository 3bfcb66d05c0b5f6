"""Where chunks run: in this process, in local worker processes, or on a Dask cluster.

Each chunk's result is saved in the study's output folder, in ``<out>/chunks/`` (outside the
folder's commit: the chunks are what survives a killed run, and ``manifest.json`` never lists or
removes them), as soon as it arrives:

* ``<variant>__<index>.json`` (``{"task", "result"}``, with the chunk's fingerprint ``key``) and
  beside it ``<variant>__<index>.sha256``, the sha256 of the JSON file's bytes; both written
  atomically (a hidden temporary, fsync'd, renamed; removed again when the write fails, e.g. on a
  full disk). A temporary that a killed run left is removed by the next study into the folder.
* ``study.owner``: which study the chunks belong to (its name and file).

``resume`` keeps every saved chunk whose fingerprint still matches AND whose checksum matches its
bytes; any other saved chunk (edited, cut off, of another end time ...) is run again, with one
note per reason. ``resume`` into the folder of ANOTHER study (``study.owner`` names another name
or file) is refused (exit 2) before anything runs: its chunks are that study's work; run without
``--resume`` to replace them, or give another ``--out``.

A chunk whose worker dies (a broken process pool, Dask's ``KilledWorker``) is submitted again, up
to ``MAX_ATTEMPTS`` times in all. Local workers end with the study (:func:`runner.posix.die_with_parent`,
and terminated when the study leaves the pool by an exception or Ctrl-C); a Dask client is closed
on every way out.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import sys
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..errors import BlockrunError, DiagramError
from ..outdir import atomic_path
from ..posix import die_with_parent
from ..yamlio import printable
from .batch import run_chunk
from .plan import ChunkTask, task_dict

__all__ = [
    "DASK_TIMEOUT",
    "MAX_ATTEMPTS",
    "ChunkStore",
    "StudyRunError",
    "connect_dask",
    "run_tasks",
]

MAX_ATTEMPTS = 3
DASK_TIMEOUT = 10.0
"""Seconds to reach a Dask scheduler (``--scheduler-timeout``) before the study gives up."""

CHUNKS_DIR = "chunks"
OWNER_NAME = "study.owner"
_TMP_RE = re.compile(r"^\..+\.tmp-\d+-[0-9a-f]{8}(\.[^./]*)?$")


class StudyRunError(BlockrunError):
    """A chunk that could not be computed (its worker kept dying, or it raised): exit code 1."""

    exit_code = 1


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


class ChunkStore:
    """The saved chunk results of one study output folder (``<out>/chunks/``, see the module)."""

    def __init__(self, out_dir: str | Path, owner: dict[str, str] | None = None):
        self.dir = Path(out_dir) / CHUNKS_DIR
        self.owner = owner

    def path(self, task: ChunkTask) -> Path:
        name = task.file_name
        if name != os.path.basename(name) or name.startswith("."):  # variant names are words
            raise ValueError(f"{name!r} is no plain chunk file name")
        return self.dir / name

    def sum_path(self, task: ChunkTask) -> Path:
        return self.path(task).with_suffix(".sha256")

    def open(self, resume: bool) -> None:
        """Before the chunks run (the caller holds the folder's lock): sweep, check the owner, clear.

        Removes temporaries of killed runs; with ``resume`` refuses the chunks of another study
        (DiagramError, exit 2); without, removes every saved chunk. Writes ``study.owner``.
        """
        if self.dir.is_dir():
            for p in self.dir.iterdir():
                if _TMP_RE.match(p.name) and p.is_file():
                    with contextlib.suppress(OSError):
                        p.unlink()
        if resume and self.owner is not None:
            theirs = self._read_owner()
            if theirs is not None and theirs != self.owner:
                raise DiagramError(
                    f"--resume: {printable(self.dir)} holds the chunks of another study "
                    f"({printable(theirs.get('study'))!r}, {printable(theirs.get('file'))}), "
                    f"not of {printable(self.owner['study'])!r} ({printable(self.owner['file'])})",
                    file=str(self.dir.parent),
                    suggestion="run without --resume to replace them, or choose another --out",
                )
        if not resume:
            self.clear()
        if self.owner is not None:
            self.dir.mkdir(parents=True, exist_ok=True)
            with atomic_path(self.dir / OWNER_NAME) as tmp:
                tmp.write_text(json.dumps(self.owner, indent=1), encoding="utf-8")

    def _read_owner(self) -> dict | None:
        try:
            data = json.loads((self.dir / OWNER_NAME).read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return None
        return data if isinstance(data, dict) else None

    def check(self, task: ChunkTask) -> tuple[dict[str, Any] | None, str | None]:
        """(the saved result of ``task``, None) if it is whole and of this task, else (None, why)."""
        p = self.path(task)
        try:
            raw = p.read_bytes()
        except FileNotFoundError:
            return None, None
        except OSError as e:
            return None, f"unreadable ({printable(e.strerror or e)})"
        try:
            want = self.sum_path(task).read_text(encoding="ascii").strip()
        except (OSError, ValueError):
            return None, "no checksum beside it"
        if _sha256(raw) != want:
            return None, "its content differs from its checksum"
        try:
            data = json.loads(raw.decode("utf-8"))
        except ValueError:
            return None, "not valid JSON"
        res = data.get("result") if isinstance(data, dict) else None
        if not isinstance(res, dict) or res.get("key") != task.key or res.get("seeds") != list(task.seeds):
            return None, "of another version of the study (its fingerprint differs)"
        if not isinstance(res.get("outcomes"), list) or len(res["outcomes"]) != len(task.seeds):
            return None, "its outcomes do not match its seeds"
        return res, None

    def get(self, task: ChunkTask) -> dict[str, Any] | None:
        """The saved result of ``task`` if it is whole (checksum) and of this task (fingerprint)."""
        return self.check(task)[0]

    def put(self, task: ChunkTask, result: dict[str, Any]) -> None:
        """Save ``result``: the JSON, then its checksum, each atomically (nothing half-written)."""
        self.dir.mkdir(parents=True, exist_ok=True)
        raw = json.dumps({"task": task_dict(task), "result": result}, default=_plain).encode("utf-8")
        # the old checksum goes first: a kill between the two renames leaves a chunk without a
        # valid checksum (recomputed on --resume), never an old checksum over a new chunk
        self.sum_path(task).unlink(missing_ok=True)
        with atomic_path(self.path(task)) as tmp:
            tmp.write_bytes(raw)
        with atomic_path(self.sum_path(task)) as tmp:
            tmp.write_text(_sha256(raw) + "\n", encoding="ascii")

    def clear(self) -> None:
        if self.dir.is_dir():
            for pat in ("*.json", "*.sha256"):
                for p in self.dir.glob(pat):
                    p.unlink()


def _plain(o):
    if hasattr(o, "item"):
        return o.item()
    if isinstance(o, tuple):
        return list(o)
    return str(o)


def _run_serial(todo: list[ChunkTask], on_result: Callable) -> None:
    for t in todo:
        on_result(t, run_chunk(t))


def _run_pool(todo: list[ChunkTask], workers: int, on_result: Callable) -> None:
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    attempts: Counter = Counter()
    pending = list(todo)
    while pending:
        for t in pending:
            attempts[t.file_name] += 1
            if attempts[t.file_name] > MAX_ATTEMPTS:
                raise StudyRunError(
                    f"chunk {t.variant} #{t.index} (seeds {t.seeds[0]}-{t.seeds[-1]}): "
                    f"its worker died {MAX_ATTEMPTS} times; see the worker's output"
                )
        retry: list[ChunkTask] = []
        ex = ProcessPoolExecutor(max_workers=workers, initializer=die_with_parent, initargs=(os.getpid(),))
        try:
            futs = {ex.submit(run_chunk, t): t for t in pending}
            _collect(as_completed(futs), futs, retry, on_result, BrokenProcessPool)
        except BaseException:  # Ctrl-C, SIGTERM, a failed chunk, a full disk: no worker runs on
            _stop_pool(ex)
            raise
        ex.shutdown(wait=True)
        if retry:
            print(f"  a worker died: {len(retry)} chunk(s) submitted again", file=sys.stderr)
        pending = sorted(retry, key=lambda t: (t.variant, t.index))


def _stop_pool(ex) -> None:
    """End a pool now: cancel what waits, terminate the workers (a chunk may run for minutes)."""
    procs = list((getattr(ex, "_processes", None) or {}).values())
    ex.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        with contextlib.suppress(Exception):
            p.terminate()
    for p in procs:
        with contextlib.suppress(Exception):
            p.join(5)
            if p.is_alive():  # pragma: no cover - a worker that ignores SIGTERM
                p.kill()


def _collect(done, futs: dict, retry: list, on_result: Callable, broken: type) -> None:
    """Results of the pool's futures as they finish; the chunks of a broken pool go to ``retry``."""
    for f in done:
        t = futs[f]
        try:
            r = f.result()
        except broken:
            retry.append(t)
            continue
        except Exception as e:  # a chunk that raises is a bug to report
            raise StudyRunError(f"chunk {t.variant} #{t.index} failed: {type(e).__name__}: {e}") from e
        on_result(t, r)


def _scheduler_address(scheduler: str | None, scheduler_file: str | None) -> str:
    """The address to reach: ``--scheduler``, or the ``address`` in ``--scheduler-file`` (checked)."""
    if scheduler_file is None:
        return str(scheduler)
    where = printable(scheduler_file)
    try:
        with open(scheduler_file, "rb") as f:
            info = json.loads(f.read(1 << 20).decode("utf-8"))
    except OSError as e:
        raise DiagramError(
            f"--scheduler-file {where}: {printable(e.strerror or e)}",
            file="<command line>",
            suggestion="give the file the Dask scheduler wrote (dask scheduler --scheduler-file FILE)",
        ) from None
    except ValueError:
        info = None
    if not isinstance(info, dict) or not isinstance(info.get("address"), str):
        raise DiagramError(
            f"--scheduler-file {where}: not a Dask scheduler file (JSON with an address)",
            file="<command line>",
            suggestion="give the file the Dask scheduler wrote (dask scheduler --scheduler-file FILE)",
        )
    return info["address"]


def _probe(address: str, timeout: float) -> None:
    """Open one connection to ``address`` and complete Dask's handshake within ``timeout`` s.

    ``distributed.Client`` waits for ever on a TCP port that accepts but does not speak Dask's
    protocol; this probe gives up (cancels the handshake) after ``timeout``.
    """
    import asyncio

    from distributed.comm import connect
    from distributed.security import Security

    async def go() -> None:
        args = Security().get_connection_args("client")
        comm = await asyncio.wait_for(connect(address, timeout=timeout, **args), timeout)
        await comm.close()

    try:
        asyncio.run(go())
    except ValueError as e:  # the address itself (distributed.comm.parse_address ...)
        raise DiagramError(
            f"--scheduler {printable(address)!r}: {printable(e)}",
            file="<command line>",
            suggestion="e.g. --scheduler tcp://127.0.0.1:8786 or tls://host:8786",
        ) from None
    except (asyncio.TimeoutError, TimeoutError):
        raise StudyRunError(
            f"did not reach a Dask scheduler at {printable(address)} within {timeout:g} s "
            "(nothing there, or not a Dask scheduler); check the address, or --scheduler-timeout"
        ) from None
    except Exception as e:  # noqa: BLE001 - a refused connection, or an answer that is not Dask's
        raise StudyRunError(
            f"did not reach a Dask scheduler at {printable(address)}: {type(e).__name__}: "
            f"{printable(str(e)[:200])}"
        ) from None


def connect_dask(scheduler: str | None, scheduler_file: str | None = None, timeout: float = DASK_TIMEOUT):
    """A ``distributed.Client`` of ``--scheduler ADDRESS`` or ``--scheduler-file FILE``, checked.

    A bad address or file is a DiagramError (exit 2); a scheduler that is not reached within
    ``timeout`` seconds (or that is no Dask scheduler) a StudyRunError (exit 1), both one line.
    """
    try:
        from distributed import Client
    except ImportError:  # pragma: no cover - a declared dependency
        raise DiagramError(
            "--scheduler needs dask.distributed", file="<command line>", suggestion="pip install distributed"
        ) from None
    address = _scheduler_address(scheduler, scheduler_file)
    _probe(address, timeout)
    try:
        if scheduler_file is not None:
            return Client(scheduler_file=scheduler_file, timeout=timeout)
        return Client(address, timeout=timeout)
    except (OSError, TimeoutError) as e:
        raise StudyRunError(f"cannot reach the Dask scheduler at {printable(address)}: {e}") from None


def _run_dask(todo: list[ChunkTask], client, on_result: Callable) -> None:
    from distributed import as_completed

    try:
        from distributed.scheduler import KilledWorker
    except ImportError:  # pragma: no cover - older layout
        from distributed import KilledWorker
    attempts: Counter = Counter()

    def submit(t: ChunkTask):
        attempts[t.file_name] += 1
        key = f"blockrun-study-{t.key}-{t.variant}-{t.index}-{attempts[t.file_name]}"
        return client.submit(run_chunk, t, key=key, pure=False)

    futs, futures = {}, []
    for t in todo:
        f = submit(t)
        futs[f.key] = t
        futures.append(f)
    pending = as_completed(futures)
    for f in pending:
        t = futs[f.key]
        if f.status == "error":
            exc = f.exception()
            if isinstance(exc, KilledWorker) and attempts[t.file_name] < MAX_ATTEMPTS:
                g = submit(t)
                futs[g.key] = t
                pending.add(g)
                continue
            raise StudyRunError(
                f"chunk {t.variant} #{t.index} failed on the cluster: {type(exc).__name__}: {exc}"
            )
        on_result(t, f.result())


def run_tasks(
    tasks: list[ChunkTask],
    store: ChunkStore,
    *,
    workers: int = 1,
    scheduler: str | None = None,
    scheduler_file: str | None = None,
    scheduler_timeout: float = DASK_TIMEOUT,
    resume: bool = False,
    log: Callable[[str], None] | None = None,
) -> dict[str, dict[str, Any]]:
    """Run (or, with ``resume``, reuse) every chunk; return ``{file_name: result}``.

    Results are saved as they arrive. ``workers`` > 1 uses local processes; ``scheduler`` (or
    ``scheduler_file``) a Dask distributed cluster (then ``workers`` is ignored), reached (or
    given up) within ``scheduler_timeout`` seconds, before any chunk runs.
    """
    client = (
        connect_dask(scheduler, scheduler_file, scheduler_timeout) if scheduler or scheduler_file else None
    )
    try:
        return _run_all(tasks, store, workers, client, resume, log)
    finally:
        if client is not None:
            with contextlib.suppress(Exception):
                client.close()


def _resumed(tasks: list[ChunkTask], store: ChunkStore, log) -> dict[str, dict[str, Any]]:
    """The saved chunks that are whole and of this study; one note per reason for the others."""
    results: dict[str, dict[str, Any]] = {}
    why: dict[str, list[str]] = {}
    for t in tasks:
        r, reason = store.check(t)
        if r is not None:
            results[t.file_name] = r
        elif reason is not None:
            why.setdefault(reason, []).append(t.file_name)
    if log:
        for reason, names in why.items():
            shown = ", ".join(names[:3]) + (f" and {len(names) - 3} more" if len(names) > 3 else "")
            log(f"  resume: {len(names)} saved chunk(s) run again, {reason}: {shown}")
    return results


def _run_all(tasks, store: ChunkStore, workers: int, client, resume: bool, log) -> dict[str, dict[str, Any]]:
    store.open(resume)
    results = _resumed(tasks, store, log) if resume else {}
    todo = [t for t in tasks if t.file_name not in results]
    n_total, t0 = len(tasks), time.perf_counter()
    if log and results:
        log(f"  resume: {len(results)} of {n_total} chunks already saved")

    def on_result(t: ChunkTask, r: dict[str, Any]) -> None:
        store.put(t, r)
        results[t.file_name] = r
        if log:
            n_bad = sum(o["status"] != "ok" for o in r["outcomes"])
            bad = f", {n_bad} failed" if n_bad else ""
            log(
                f"  [{len(results):3d}/{n_total}] {t.variant} seeds {t.seeds[0]}-{t.seeds[-1]}: "
                f"{r['wall']:.1f} s{bad}  ({time.perf_counter() - t0:.0f} s elapsed)"
            )

    if not todo:
        return results
    if client is not None:
        _run_dask(todo, client, on_result)
    elif workers > 1:
        _run_pool(todo, workers, on_result)
    else:
        _run_serial(todo, on_result)
    return results
