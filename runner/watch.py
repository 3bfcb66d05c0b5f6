"""Each scenario of a batch stops on its own: a divergence or a crossed bound masks that scenario
and the others carry on.

Both backends record into buffers of shape ``(T, B, ...)`` (the Python backend's scalar fast
path: ``(T, ...)``) and call :meth:`ScenarioWatch.check` after every chunk of steps. A scenario
whose recorded values turn non-finite, whose states turn non-finite between records, or whose
signal leaves its bound (:mod:`runner.limits`) is marked stopped at the earliest of these (a tie
goes to the divergence); from its stop on its samples are NaN (:meth:`ScenarioWatch.mask`), so
the columns of a batch are what each scenario's own run keeps, and a run ends early only when
every scenario has stopped. One scenario (``B == 1``) therefore stops exactly as before.

The status per scenario is ``Results.variant_status``: ``{"status": "ok" | "diverged" | "limit"
| "failed" | "interrupted", "time", "block", "signal", "message"}``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Callable, Sequence

import numpy as np

__all__ = ["ScenarioStop", "ScenarioWatch", "record_aliases", "results_of", "summarize", "watch_for"]


@dataclass(frozen=True)
class ScenarioStop:
    """How one scenario ended early: ``row`` is the first recorded row it does not keep."""

    status: str
    message: str
    row: int
    time: float | None = None
    block: str | None = None
    port: str | None = None

    @property
    def signal(self) -> str | None:
        return f"{self.block}.{self.port}" if self.block and self.port else self.block

    def as_dict(self) -> dict[str, Any]:
        return {
            "status": self.status,
            "time": self.time,
            "block": self.block,
            "port": self.port,
            "signal": self.signal,
            "message": self.message,
        }


_OK = {"status": "ok", "time": None, "block": None, "port": None, "signal": None, "message": ""}


def _columns(seg: np.ndarray, scalar: bool) -> np.ndarray:
    """A chunk of one buffer as (rows, B, components)."""
    if scalar:
        seg = seg.reshape((seg.shape[0], 1) + seg.shape[1:])
    return seg.reshape(seg.shape[0], seg.shape[1], -1)


def _first_rows(bad: np.ndarray) -> np.ndarray:
    """Per column of ``bad`` (rows, B), the first True row, else ``rows``."""
    return np.where(bad.any(axis=0), np.argmax(bad, axis=0), bad.shape[0])


class ScenarioWatch:
    """Per-scenario stops over the chunks of a run.

    Parameters
    ----------
    records : per record buffer ``(name, block, port)``, in the buffers' order
    B : scenarios in the batch
    dt : the step [s]; ``L`` steps per recorded row; ``N`` steps in the run
    scalar : the buffers have no batch axis (the Python backend's one-scenario path)
    checker : the run's :class:`~runner.limits.LimitChecker`, or None (no bounds / ``--no-limits``)
    unit_of : signal name -> unit, for limit messages
    ids : the scenarios' numbers in the whole run (a structural group of a sweep holds some of
        them), default ``range(B)``; ``of`` the run's number of scenarios (default ``B``)
    """

    def __init__(
        self,
        records: Sequence[tuple[str, str, str]],
        B: int,
        dt: float,
        L: int,
        N: int,
        *,
        scalar: bool = False,
        checker: Any = None,
        unit_of: Callable[[str, str], str | None] | None = None,
        ids: Sequence[int] | None = None,
        of: int | None = None,
    ):
        self.records, self.B, self.dt, self.L, self.N = list(records), B, dt, L, N
        self.ids = list(ids) if ids is not None else list(range(B))
        self.of = of if of is not None else B
        self.scalar, self.checker = scalar, checker if checker else None
        self.unit_of = unit_of or (lambda block, signal: None)
        self.stops: list[ScenarioStop | None] = [None] * B

    # -- state --------------------------------------------------------------------------------

    @property
    def live(self) -> np.ndarray:
        """(B,) bool: scenarios still running."""
        return np.array([s is None for s in self.stops])

    @property
    def all_stopped(self) -> bool:
        return all(s is not None for s in self.stops)

    @property
    def any_stopped(self) -> bool:
        return any(s is not None for s in self.stops)

    def _var(self) -> Callable[[int], str]:
        return (lambda b: f" (variant {self.ids[b]})") if self.of > 1 else (lambda b: "")

    # -- checks -------------------------------------------------------------------------------

    def check(self, R: Sequence[np.ndarray], lo: int, hi: int, k1: int, bad_states=None) -> None:
        """Look at rows [lo, hi) of the buffers after the steps up to ``k1``.

        ``bad_states()`` (optional) gives ``[(label "block.state", (B,) bool non-finite)]`` of
        the states after the chunk, for a divergence that has not reached a record yet.
        """
        live = self.live
        if not live.any():
            return
        div_row, div_rec = self._non_finite(R, lo, hi, live)
        crossings = self._crossings(R, lo, hi, live)
        var = self._var()
        for b in np.flatnonzero(live):
            c = crossings[b]
            if div_row[b] < hi and (c is None or div_row[b] <= c.row):
                name, blk, port = self.records[div_rec[b]]
                t = float(div_row[b]) * self.L * self.dt
                msg = (
                    f"diverged at t = {t:.6g} s: {name} became non-finite in block {blk}{var(b)}; "
                    "results kept up to the last finite sample"
                )
                self.stops[b] = ScenarioStop("diverged", msg, int(div_row[b]), t, blk, port)
            elif c is not None:
                msg = replace(c, variant=self.ids[b]).message(self.unit_of(c.block, c.signal), self.of)
                port = c.signal.rpartition(".")[2]
                self.stops[b] = ScenarioStop("limit", msg, c.row + 1, c.time, c.block, port)
        if bad_states is not None and self.live.any():
            self._states(bad_states(), k1)

    def _non_finite(self, R, lo: int, hi: int, live: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per scenario the first row in [lo, hi) with a non-finite record (else ``hi``), and which."""
        row = np.full(self.B, hi)
        rec = np.zeros(self.B, dtype=int)
        if hi <= lo:
            return row, rec
        for i, arr in enumerate(R):
            seg = _columns(arr[lo:hi], self.scalar)
            if seg.size == 0:
                continue
            fin = np.isfinite(seg).all(axis=2)
            if fin.all():
                continue
            first = lo + _first_rows(~fin)
            better = live & (first < row)
            row[better], rec[better] = first[better], i
        return row, rec

    def _crossings(self, R, lo: int, hi: int, live: np.ndarray) -> list:
        if self.checker is None or hi <= lo:
            return [None] * self.B
        return self.checker.check_each(R, lo, hi, live)

    def _states(self, bad: list[tuple[str, np.ndarray]], k1: int) -> None:
        k = min(k1, self.N)
        t = k * self.dt
        var = self._var()
        for label, cols in bad:
            for b in np.flatnonzero(np.asarray(cols) & self.live):
                blk, _, st = label.rpartition(".")
                msg = f"diverged by t = {t:.6g} s: state {label} of block {blk} became non-finite{var(b)}"
                self.stops[b] = ScenarioStop("diverged", msg, (k - 1) // self.L + 1, t, blk, st)

    def interrupt(self, k: int, rows: int) -> None:
        """Ctrl-C after step ``k``: every scenario still running stops, ``rows`` rows kept."""
        t = k * self.dt
        self.stop_all("interrupted", f"interrupted at t = {t:.6g} s (step {k})", rows, t)

    def stop_all(
        self, status: str, message: str, row: int, time: float | None, block=None, port=None
    ) -> None:
        """Every scenario still running stops here (an exception, Ctrl-C)."""
        for b, s in enumerate(self.stops):
            if s is None:
                self.stops[b] = ScenarioStop(status, message, row, time, block, port)

    # -- results ------------------------------------------------------------------------------

    def mask(self, R: Sequence[np.ndarray], lo: int, hi: int) -> None:
        """NaN in rows [lo, hi) of every stopped scenario from its stop row on (batches only)."""
        if self.scalar or hi <= lo:
            return
        for b, s in enumerate(self.stops):
            if s is not None and s.row < hi:
                start = max(lo, s.row)
                for arr in R:
                    arr[start:hi, b] = np.nan

    def rows_kept(self, T: int) -> int:
        """Rows of the result: all of them while a scenario ran to the end, else the longest kept."""
        if not self.all_stopped:
            return T
        return max(0, min(T, max(s.row for s in self.stops)))

    def variant_status(self) -> list[dict[str, Any]]:
        return [dict(_OK) if s is None else s.as_dict() for s in self.stops]


def summarize(per: Sequence[dict[str, Any]]) -> tuple[str, str, float | None, str | None, str | None]:
    """(status, message, time, block, port) of a run from the status of its scenarios.

    All ok: ``"ok"``. A Ctrl-C: ``"interrupted"``. One scenario: its own. Several: the earliest
    stop's status, and a message that counts them and names the first few.
    """
    bad = [(i, s) for i, s in enumerate(per) if s["status"] != "ok"]
    if not bad:
        return "ok", "", None, None, None
    stopped = [s for _, s in bad if s["status"] == "interrupted"]
    if stopped:  # Ctrl-C ends the run, whatever else happened
        others = len(bad) - len(stopped)
        more = f"; {others} variant(s) had stopped before" if others else ""
        return "interrupted", stopped[0]["message"] + more, stopped[0]["time"], None, None
    first_i, first = min(bad, key=lambda p: (p[1]["time"] if p[1]["time"] is not None else np.inf, p[0]))
    port = first.get("port")
    if len(per) == 1:
        return first["status"], first["message"], first["time"], first["block"], port
    if len(bad) == len(per) and len({s["message"] for _, s in bad}) == 1:
        return first["status"], first["message"], first["time"], first["block"], port
    shown = "; ".join(s["message"] for _, s in bad[:3]) + ("; ..." if len(bad) > 3 else "")
    ran = "the others ran to the end" if len(bad) < len(per) else "none ran to the end"
    msg = f"{len(bad)} of {len(per)} variants stopped early ({ran}): {shown}"
    return first["status"], msg, first["time"], first["block"], port


def watch_for(comp: Any, limits: bool, *, scalar: bool) -> ScenarioWatch:
    """The watch of one compiled loop of either backend (its records, its group's bounds).

    ``scalar``: the loop's buffers have no batch axis (the Python backend's one-scenario path).
    """
    from .limits import LimitChecker, record_bounds, unit_of

    dt = comp.system.sim.dt
    checker = None
    if limits:
        bounds = record_bounds(comp.system, comp.records)
        checker = LimitChecker([(r.name, r.block) for r in comp.records], bounds, comp.L * dt, scalar)
    return ScenarioWatch(
        [(r.name, r.block, r.port) for r in comp.records],
        comp.B,
        dt,
        comp.L,
        comp.N,
        scalar=scalar,
        checker=checker,
        unit_of=lambda block, signal: unit_of(comp, block, signal),
        ids=getattr(comp, "variant_ids", None),
        of=getattr(comp, "batch_of", None),
    )


def record_aliases(system: Any, records) -> dict[str, str]:
    """Every other name of a recorded signal -> the public name it is stored under."""
    return {other: r.name for r in records for other in system.names_of(f"{r.block}.{r.port}")[1:]}


def results_of(comp: Any, watch: ScenarioWatch, R, *, wall: float, n_steps: int, scalar: bool, meta=None):
    """The :class:`~runner.results.Results` of a finished run of either backend.

    ``R``: the record buffers (``(T, ...)`` on the scalar path, else ``(T, B, ...)``); the rows kept
    and the status come from ``watch``.
    """
    from .results import Results

    system, T = comp.system, comp.N // comp.L + 1
    rows = watch.rows_kept(T)
    per = watch.variant_status()
    status, message, stop_time, stop_block, stop_port = summarize(per)
    steps = np.arange(rows) * comp.L
    signals = {}
    for r, arr in zip(comp.records, R):
        a = arr[:rows]
        signals[r.name] = a.reshape((rows, 1) + r.shape) if scalar else a
    return Results(
        name=system.name,
        t=steps * system.sim.dt,
        signals=signals,
        variants=system.variants,
        seeds=system.variant_seeds,
        dt=system.sim.dt,
        steps=steps,
        status=status,
        message=message,
        stop_time=stop_time,
        stop_block=stop_block,
        stop_port=stop_port,
        wall_time=wall,
        n_steps=n_steps,
        aliases=record_aliases(system, comp.records),
        variant_status=per,
        meta=dict(meta or {}),
    )
