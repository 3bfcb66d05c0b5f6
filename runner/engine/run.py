"""The run loop: call the compiled chunk function step range by step range, watch for trouble,
feed the recorder, and return :class:`~runner.results.Results` (never raising on divergence)."""

from __future__ import annotations

import signal as _signal
import time
from typing import Callable

import numpy as np

from ..results import Results
from ..watch import ScenarioWatch, record_aliases, results_of, summarize, watch_for
from .compile import Compiled, GroupedCompiled
from .parts import part_progress
from .substeps import SolverStop, initial_solver_values, solver_stats

__all__ = ["run", "install_sigint"]


def _draw(comp: Compiled, n_steps: int) -> tuple:
    """Standard normals for the next ``n_steps`` steps: one array (or list) per noise channel."""
    out = []
    for _n, nch, gens in comp.noise_blocks:
        if comp.scalar:
            rng, _ = gens[0]
            z = rng.standard_normal((n_steps, nch))
            out.extend(z[:, c].tolist() for c in range(nch))
        else:
            z = np.empty((n_steps, nch, comp.B))
            for rng, cols in gens:
                z[:, :, cols] = rng.standard_normal((n_steps, nch))[:, :, None]
            out.extend(z[:, c, :] for c in range(nch))
    return tuple(out)


def _where_raised(comp: Compiled, exc: BaseException) -> tuple[str | None, str | None, str]:
    """(block, port, what) of an exception raised in the loop.

    The innermost frame of the generated source gives the line, and the line the call it holds:
    a block's output unit (its ports), derivatives or update.
    """
    tb, line = exc.__traceback__, None
    while tb is not None:
        if tb.tb_frame.f_code.co_filename.startswith("<blockrun:"):
            line = tb.tb_lineno
        tb = tb.tb_next
    if line is None or line not in comp.line_origin:
        return None, None, "the runner"
    block, kind, ports = comp.line_origin[line]
    if kind == "F":
        return block, ports[0] if ports else None, f"its output ({', '.join(ports)})"
    what = {"D": "its derivatives", "G": "its event function", "Z": "its reset"}.get(
        kind, "its discrete update"
    )
    return block, None, what


def _bad_states(comp: Compiled, S) -> list[tuple[str, np.ndarray]]:
    """``[("block.state", (B,) bool)]`` of the states that are not finite (columns per scenario)."""
    out = []
    for (blk, sname, _kind), v in zip(comp.layout, S[: comp.n_states]):
        a = np.asarray(v, dtype=float)
        if np.all(np.isfinite(a)):
            continue
        cols = ~np.isfinite(a.reshape(1 if comp.scalar else comp.B, -1)).all(axis=1)
        out.append((f"{blk}.{sname}", cols))
    return out


def _stop_by_exception(comp: Compiled, exc: BaseException, k_stop: int) -> tuple:
    """``ScenarioWatch.stop_all`` arguments for an exception raised in the loop at step ``k_stop``."""
    t_stop = k_stop * comp.system.sim.dt
    rows = (k_stop - 1) // comp.L + 1 if k_stop > 0 else 0
    if isinstance(exc, SolverStop):  # the substeps' own stop: it says where
        return (
            exc.status,
            exc.message + "; results kept up to the previous step",
            rows,
            exc.time,
            exc.block,
            None,
        )
    if isinstance(exc, KeyboardInterrupt):
        return "interrupted", f"interrupted at t = {t_stop:.6g} s (step {k_stop})", rows, t_stop
    diverged = isinstance(exc, ArithmeticError | ValueError)
    blk, port, what = _where_raised(comp, exc)
    at_port = f", port {port}" if port else ""
    message = (
        f"{'diverged' if diverged else 'failed'} at t = {t_stop:.6g} s in block {blk or '?'}{at_port} "
        f"({type(exc).__name__} in {what}: {exc}); results kept up to the previous step"
    )
    return "diverged" if diverged else "failed", message, rows, t_stop, blk, port


def _loop(comp: Compiled, S, R, recorder, progress, chunk: int, watch: ScenarioWatch) -> tuple[int, int]:
    """Run the chunks until the end or until every scenario stopped: (steps done, rows sent)."""
    N, L = comp.N, comp.L
    T = N // L + 1
    k, rows_sent = 0, 0
    try:
        while k < N:
            k1 = min(N, k + chunk)
            k_stop, exc = comp.chunk_fn(k, k1, S, _draw(comp, k1 - k), R)
            if exc is not None:
                watch.stop_all(*_stop_by_exception(comp, exc, k_stop))
                watch.mask(R, k // L, T)
                return k, rows_sent
            lo, hi = k // L, (k1 - 1) // L + 1
            watch.check(R, lo, hi, k1, lambda: _bad_states(comp, S))
            watch.mask(R, lo, hi)
            if watch.all_stopped:
                return k1, rows_sent
            if recorder is not None:
                recorder.write(rows_sent, hi)
                rows_sent = hi
            k = k1
            if progress is not None:
                progress(k, N)
        comp.final_fn(N, S, _draw(comp, 1), R)
        watch.check(R, (N - 1) // L + 1, T, N)
        watch.mask(R, (N - 1) // L + 1, T)
        return N, rows_sent
    except KeyboardInterrupt:
        watch.interrupt(k, min(T, k // L + 1) if k else 0)
        watch.mask(R, 0, T)
        return k, rows_sent


def run(
    comp: Compiled | GroupedCompiled,
    *,
    recorder=None,
    progress: Callable[[int, int], None] | None = None,
    chunk: int | None = None,
    limits: bool = True,
) -> Results:
    """Run a compiled system; never raises on divergence or Ctrl-C (see ``Results.status``).

    With ``limits`` (the default) a recorded signal leaving its bound (a block's declared
    ``output_bounds`` or the diagram's ``limits:``) stops the run with status ``"limit"``.
    """
    own_run = getattr(comp, "run", None)
    if callable(own_run):  # another backend's compiled loop runs itself (runner.backends)
        return own_run(recorder=recorder, progress=progress, limits=limits)
    if isinstance(comp, GroupedCompiled):
        return _run_groups(comp, recorder=recorder, progress=progress, chunk=chunk, limits=limits)
    B = comp.B
    T = comp.N // comp.L + 1
    R = [np.full((T,) + (() if comp.scalar else (B,)) + r.shape, np.nan) for r in comp.records]
    S = [v.copy() if isinstance(v, np.ndarray) else v for v in comp.state_init]
    if "SV" in comp.bindings:  # the substeps start afresh (no step size, no previous event values)
        comp.bindings["SV"][:] = initial_solver_values(len(comp.plan.events), len(comp.plan.continuous))
    n_noise = sum(nch for _, nch, _ in comp.noise_blocks)
    if chunk is None:
        chunk = 4096 if not n_noise else int(max(64, min(4096, 4e6 // max(1, n_noise * B))))
    if recorder is not None:
        recorder.begin(comp, R)
    t_wall = time.perf_counter()
    old = np.seterr(all="ignore")
    try:
        watch = watch_for(comp, limits, scalar=comp.scalar)
        k, rows_sent = _loop(comp, S, R, recorder, progress, chunk, watch)
    finally:
        np.seterr(**old)
    wall = time.perf_counter() - t_wall
    meta = dict(comp.meta)
    if "SV" in comp.bindings:
        meta["solver_stats"] = solver_stats(comp.bindings["SV"])
    res = results_of(comp, watch, R, wall=wall, n_steps=k, scalar=comp.scalar, meta=meta)
    if recorder is not None:
        recorder.end(res, rows_sent)
    return res


def _merge(
    comp: GroupedCompiled, parts: list[tuple[tuple[int, ...], Results]], T: int
) -> dict[str, np.ndarray]:
    """Each group's signals written into the columns of its variants (NaN where a group lacks one).

    A part's array is dropped once copied, so the merge holds about one copy of the results.
    """
    signals: dict[str, np.ndarray] = {}
    for rec in comp.records:
        merged = np.full((T, comp.B) + rec.shape, np.nan)  # NaN too for parts not run (Ctrl-C)
        for cols, r in parts:
            if rec.name in r.signals:
                a = r.signals.pop(rec.name)
                merged[: a.shape[0], list(cols)] = a
        signals[rec.name] = merged
    return signals


def _statuses(comp: GroupedCompiled, parts: list[tuple[tuple[int, ...], Results]]) -> list[dict]:
    """Each variant's status from the part that ran it; a part not run (Ctrl-C) is interrupted."""
    per: list[dict | None] = [None] * comp.B
    for cols, r in parts:
        for j, c in enumerate(cols):
            per[c] = r.variant_status[j]
    stop = next((st for _, r in parts for st in r.variant_status if st["status"] == "interrupted"), None)
    return [p if p is not None else dict(stop or {"status": "interrupted"}) for p in per]


def _run_groups(comp: GroupedCompiled, *, recorder=None, progress=None, chunk=None, limits=True) -> Results:
    """Run every structural group, then merge the results in the order of the variants."""
    system = comp.system
    parts = []
    bars = part_progress(progress, [len(cols) for cols, _ in comp.parts])
    for (cols, c), bar in zip(comp.parts, bars):
        parts.append((cols, run(c, progress=bar, chunk=chunk, limits=limits)))
        if parts[-1][1].status == "interrupted":
            break  # Ctrl-C stops the batch; the parts not run stay NaN
    longest = max((r for _, r in parts), key=lambda r: len(r.t))
    T = len(longest.t)
    signals = _merge(comp, parts, T)
    per = _statuses(comp, parts)
    status, message, stop_time, stop_block, stop_port = summarize(per)
    res = Results(
        name=system.name,
        t=longest.t,
        signals=signals,
        variants=system.variants,
        seeds=system.variant_seeds,
        dt=system.sim.dt,
        steps=longest.steps,
        status=status,
        message=message,
        stop_time=stop_time,
        stop_block=stop_block,
        stop_port=stop_port,
        wall_time=sum(r.wall_time for _, r in parts),
        n_steps=max(r.n_steps for _, r in parts),
        aliases=record_aliases(system, comp.records),
        variant_status=per,
    )
    res.meta.update(comp.meta)
    stats = [r.meta["solver_stats"] for _, r in parts if "solver_stats" in r.meta]
    if stats:
        res.meta["solver_stats"] = {k: sum(s[k] for s in stats) for k in stats[0]}
    if recorder is not None:  # the groups ran apart: the recording gets the merged rows at the end
        recorder.begin(comp, [signals[r.name] for r in comp.records])
        recorder.write(0, T)
        recorder.end(res, T)
    return res


def install_sigint() -> None:
    """Make Ctrl-C raise KeyboardInterrupt (the default), even under runners that change it."""
    _signal.signal(_signal.SIGINT, _signal.default_int_handler)
