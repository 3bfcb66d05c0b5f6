"""Running one chunk: a variant on a block of seeds as ONE batch, then the measures of every seed.

A seed on which the variant diverges (or crosses a bound) is marked failed (status, time,
signal) and the other seeds of the batch still get their numbers: the engine masks a failed
scenario and carries on with the rest (``Results.variant_status``, :mod:`runner.watch`). A
failed seed is run once more on its own with every signal recorded, so its status, time and
signal are what ``blockrun DIAGRAM --seed S`` reports. Every number is the same as a run of that
seed on its own: a batch computes each scenario with the same operations (checked by the tests
against ``blockrun DIAGRAM --seed S --set ...``).
"""

from __future__ import annotations

import multiprocessing
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ..diagram.datafile import absolute_data_paths
from .measures import measure_values
from .plan import ChunkTask

__all__ = ["DIE_ONCE_ENV", "run_chunk"]

DIE_ONCE_ENV = "BLOCKRUN_STUDY_DIE_ONCE"
"""Fault injection for the tests: a marker file path; the first worker process (never the main
process) to start a chunk creates it and exits hard, as a crashed worker would."""


def _maybe_die() -> None:
    marker = os.environ.get(DIE_ONCE_ENV)
    if not marker or multiprocessing.parent_process() is None:
        return
    try:
        fd = os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
    except FileExistsError:
        return
    os.close(fd)
    os._exit(3)


def _diagram_data(task: ChunkTask, seeds: list[int]) -> dict[str, Any]:
    """The diagram as data with absolute subsystem paths and a zip sweep over ``sim.seed``."""
    path = Path(task.diagram)
    data = yaml.safe_load(path.read_text(encoding="utf-8"))
    for b in (data.get("blocks") or {}).values():
        if isinstance(b, dict) and isinstance(b.get("file"), str):
            b["file"] = str((path.parent / b["file"]).resolve())
    absolute_data_paths(data, path.parent)  # from_file paths, relative to the diagram
    data["sweep"] = {"mode": "zip", "params": {"sim.seed": [int(s) for s in seeds]}}
    return data


def _simulate(task: ChunkTask, seeds: list[int], log: list[str] | None | str = "task"):
    from ..api import load, simulate

    system = load(_diagram_data(task, seeds), sets=task.sets, t_end=task.t_end, dt=task.dt, label=task.label)
    return simulate(system, log=task.log if log == "task" else log, threads=task.threads)


def _failure_of(task: ChunkTask, seed: int, in_batch: dict[str, Any]) -> dict[str, Any]:
    """Status, time and signal of a failed seed as its own run reports them.

    The batch records only the study's signals, so it may see the failure later (or a bound
    before a divergence) than a run recording everything; the seed is run once more on its own,
    every signal recorded. ``in_batch`` (the engine's status of the scenario) stands if that run
    does not fail.
    """
    alone = _simulate(task, [seed], log=None)
    return _failure(alone) if alone.status != "ok" else in_batch


def _failure(res) -> dict[str, Any]:
    sig = f"{res.stop_block}.{res.stop_port}" if res.stop_block and res.stop_port else res.stop_block
    return {"status": res.status, "time": res.stop_time, "signal": sig, "message": res.message}


def _engine_status(res, n: int) -> list[dict | None]:
    """Per scenario its failure (None = ok), from ``Results.variant_status``."""
    per = res.variant_status
    if len(per) != n:
        raise RuntimeError(f"the engine gave {len(per)} scenario statuses for a batch of {n}")
    return [
        None
        if st["status"] == "ok"
        else {
            "status": st["status"],
            "time": st["time"],
            "signal": st.get("signal") or st.get("block"),
            "message": st.get("message", ""),
        }
        for st in per
    ]


def _limit_failure(task: ChunkTask, t: np.ndarray, res, i: int) -> dict | None:
    for sig, lim in task.limits.items():
        a = np.abs(np.asarray(res[sig][:, i], float))
        over = ~(a <= lim)
        if over.any():
            k = int(np.argmax(over))
            return {
                "status": "limit",
                "time": float(t[k]),
                "signal": sig,
                "message": f"|{sig}| = {a[k]:.4g} passes the limit {lim:g} at t = {t[k]:.6g} s",
            }
    return None


def _measure(task: ChunkTask, res, i: int) -> dict[str, Any]:
    t = np.asarray(res.t, float)
    bad = _limit_failure(task, t, res, i)
    if bad is not None:
        return bad
    car = {role: res[sig][:, i] for role, sig in task.car.items()}
    base = {role: res[sig][:, i] for role, sig in task.passive.items()}
    return {
        "status": "ok",
        "values": measure_values(t, car, list(task.measures), task.windows),
        "passive": measure_values(t, base, list(task.measures), task.windows),
    }


def _run_seeds(task: ChunkTask, seeds: list[int], outcomes: dict[int, dict], batches: list[int]) -> None:
    res = _simulate(task, seeds)
    batches.append(len(seeds))
    per = _engine_status(res, len(seeds))
    if any(p is not None and p["status"] == "interrupted" for p in per):
        raise KeyboardInterrupt
    with np.errstate(all="ignore"):
        for i, s in enumerate(seeds):
            outcomes[s] = _measure(task, res, i) if per[i] is None else _failure_of(task, s, per[i])


def run_chunk(task: ChunkTask) -> dict[str, Any]:
    """Run one chunk; return ``{"key", "variant", "index", "seeds", "outcomes", "batches", "wall"}``.

    ``outcomes`` holds one entry per seed, in the chunk's order: ``{"status": "ok", "values":
    {window.measure: v}, "passive": {...}}`` or ``{"status", "time", "signal", "message"}``.
    ``batches`` lists the size of every batch run (one per chunk).
    """
    _maybe_die()
    if task.plugins:
        from ..block import load_plugins

        load_plugins(list(task.plugins))
    t0 = time.perf_counter()
    outcomes: dict[int, dict] = {}
    batches: list[int] = []
    _run_seeds(task, list(task.seeds), outcomes, batches)
    return {
        "key": task.key,
        "variant": task.variant,
        "index": task.index,
        "seeds": list(task.seeds),
        "outcomes": [outcomes[s] for s in task.seeds],
        "batches": batches,
        "wall": time.perf_counter() - t0,
    }
