"""Where chunks run: in this process, in local worker processes, or on a Dask cluster.

Each chunk's result is written to ``<out>/chunks/<variant>__<index>.json`` as soon as it
arrives (atomically: a temporary file, then a rename), with the chunk's fingerprint. ``resume``
keeps every saved chunk whose fingerprint still matches and runs only the rest. A chunk whose
worker dies (a broken process pool, Dask's ``KilledWorker``) is submitted again, up to
``MAX_ATTEMPTS`` times in all.
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..errors import BlockrunError
from .batch import run_chunk
from .plan import ChunkTask, task_dict

__all__ = ["MAX_ATTEMPTS", "ChunkStore", "StudyRunError", "run_tasks"]

MAX_ATTEMPTS = 3


class StudyRunError(BlockrunError):
    """A chunk that could not be computed (its worker kept dying, or it raised): exit code 1."""

    exit_code = 1


class ChunkStore:
    """The saved chunk results of one study output folder."""

    def __init__(self, out_dir: str | Path):
        self.dir = Path(out_dir) / "chunks"

    def path(self, task: ChunkTask) -> Path:
        return self.dir / task.file_name

    def get(self, task: ChunkTask) -> dict[str, Any] | None:
        """The saved result of ``task`` if its fingerprint matches, else None."""
        try:
            data = json.loads(self.path(task).read_text())
        except (OSError, ValueError):
            return None
        res = data.get("result") if isinstance(data, dict) else None
        if not isinstance(res, dict) or res.get("key") != task.key or res.get("seeds") != list(task.seeds):
            return None
        return res

    def put(self, task: ChunkTask, result: dict[str, Any]) -> None:
        self.dir.mkdir(parents=True, exist_ok=True)
        tmp = self.path(task).with_suffix(f".tmp{os.getpid()}")
        tmp.write_text(json.dumps({"task": task_dict(task), "result": result}, default=_plain))
        os.replace(tmp, self.path(task))

    def clear(self) -> None:
        if self.dir.is_dir():
            for p in self.dir.glob("*.json"):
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
        with ProcessPoolExecutor(max_workers=workers) as ex:
            futs = {ex.submit(run_chunk, t): t for t in pending}
            try:
                _collect(as_completed(futs), futs, retry, on_result, BrokenProcessPool)
            except KeyboardInterrupt:
                ex.shutdown(wait=False, cancel_futures=True)
                raise
        if retry:
            print(f"  a worker died: {len(retry)} chunk(s) submitted again", file=sys.stderr)
        pending = sorted(retry, key=lambda t: (t.variant, t.index))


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


def _run_dask(todo: list[ChunkTask], address: str, on_result: Callable) -> None:
    from distributed import Client, as_completed

    try:
        from distributed.scheduler import KilledWorker
    except ImportError:  # pragma: no cover - older layout
        from distributed import KilledWorker
    try:
        client = Client(address, timeout="20s")
    except (OSError, TimeoutError) as e:
        raise StudyRunError(f"cannot reach the Dask scheduler at {address}: {e}") from None
    attempts: Counter = Counter()
    try:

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
    finally:
        client.close()


def run_tasks(
    tasks: list[ChunkTask],
    store: ChunkStore,
    *,
    workers: int = 1,
    scheduler: str | None = None,
    resume: bool = False,
    log: Callable[[str], None] | None = None,
) -> dict[str, dict[str, Any]]:
    """Run (or, with ``resume``, reuse) every chunk; return ``{file_name: result}``.

    Results are saved as they arrive. ``workers`` > 1 uses local processes; ``scheduler`` a
    Dask distributed cluster at that address (then ``workers`` is ignored).
    """
    results: dict[str, dict[str, Any]] = {}
    if resume:
        for t in tasks:
            r = store.get(t)
            if r is not None:
                results[t.file_name] = r
    else:
        store.clear()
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
    if scheduler:
        _run_dask(todo, scheduler, on_result)
    elif workers > 1:
        _run_pool(todo, workers, on_result)
    else:
        _run_serial(todo, on_result)
    return results
