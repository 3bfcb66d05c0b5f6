"""Recorded studies (``blockrun study ... --record [SEED]``): one rerun recording per variant.

``<out>/record_<variant>.rrd`` holds the study's signals (the measured roles, the passive
run's, the limited ones) of every seed under ``/seed_S/<block>/<port>``, and across the seeds
that ran to the end their mean and a 95 % band of that mean (mean +- 1.96 s / sqrt(n), s the
sample standard deviation) as series of their own under ``/mean/``, ``/band_lo/``, ``/band_hi/``
(n >= 2). With a SEED, only that seed (no mean). The variant's name, its diagram parameters and
its seeds are recording properties (``/__properties/study``, ``/__properties/params``), so the
rerun catalog can query them.

The signals come from a second pass: each of the plan's chunks is run again as the same batch
with nothing else changed (a variant gives exactly what its own run gives, so the recorded
numbers are the ones the measures were computed from); the study's numbers never wait for it.
"""

from __future__ import annotations

import math
import uuid
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import DiagramError
from ..recording.writer import property_value
from .plan import ChunkTask, Plan

__all__ = ["BAND_Z", "parse_record", "record_study"]

BAND_Z = 1.96  # the normal quantile of a two-sided 95 % band of the mean


def parse_record(value: str | int | None, seeds: list[int]) -> int | None | bool:
    """``--record`` -> True (every seed), a seed of the study, or False (not given)."""
    if value is None or value is False:
        return False
    if value is True or value == "all":
        return True
    text = str(value).strip()
    if not text.isdigit() or int(text) not in set(seeds):
        shown = f"{seeds[0]}..{seeds[-1]}" if seeds else "none"
        raise DiagramError(
            f"--record {value!r} is no seed of this study (its seeds: {shown})",
            file="<command line>",
            suggestion="give one of the study's seeds, or --record alone for every seed",
        )
    return int(text)


def _entity(root: str, signal: str) -> str:
    import rerun as rr  # noqa: PLC0415

    parts = [root, *signal.split(".")]
    return "/" + "/".join(rr.escape_entity_path_part(p) for p in parts)


class _VariantRecording:
    """One variant's .rrd: per-seed series as chunks arrive, then the mean and band."""

    def __init__(self, path: Path, plan: Plan, variant: str, seeds: list[int], signals: list[str]):
        import rerun as rr  # noqa: PLC0415

        self.rr = rr
        self.signals = signals
        self.rec = rr.RecordingStream("blockrun-study", recording_id=str(uuid.uuid4()))
        path.parent.mkdir(parents=True, exist_ok=True)
        self.rec.save(str(path))
        v = next(x for x in plan.study.variants if x.name == variant)
        self.rec.send_property(
            "study",
            rr.AnyValues(study=plan.study.name, variant=variant, seeds=[int(s) for s in seeds]),
        )
        if v.sets:
            # numbers as floats, as a run's recording stores them: the catalog serves both in one table
            self.rec.send_property(
                "params", rr.AnyValues(**{k: property_value(x) for k, x in v.sets.items()})
            )
        self.sum: dict[str, np.ndarray] = {}
        self.sq: dict[str, np.ndarray] = {}
        self.n = 0
        self.index: list[Any] | None = None

    def _send(self, entity: str, values: np.ndarray) -> None:
        self.rec.send_columns(entity, indexes=self.index, columns=self.rr.Scalars.columns(scalars=values))

    def add(self, t: np.ndarray, seed: int, series: dict[str, np.ndarray], ok: bool) -> None:
        if self.index is None:
            rr = self.rr
            steps = np.arange(t.size, dtype=np.int64)
            ns = np.round(np.asarray(t, float) * 1e9).astype("timedelta64[ns]")
            self.index = [rr.TimeColumn("step", sequence=steps), rr.TimeColumn("sim_time", duration=ns)]
            self.t = t
        for sig in self.signals:
            a = np.asarray(series[sig], float)
            self._send(_entity(f"seed_{seed}", sig), a)
            if ok and a.size == self.t.size:
                self.sum[sig] = self.sum.get(sig, 0.0) + a
                self.sq[sig] = self.sq.get(sig, 0.0) + a * a
        if ok:
            self.n += 1

    def finish(self) -> None:
        if self.n >= 1 and self.index is not None:
            for sig in self.signals:
                mean = self.sum[sig] / self.n
                self._send(_entity("mean", sig), mean)
                if self.n >= 2:
                    var = np.maximum(self.sq[sig] - self.n * mean * mean, 0.0) / (self.n - 1)
                    half = BAND_Z * np.sqrt(var) / math.sqrt(self.n)
                    self._send(_entity("band_lo", sig), mean - half)
                    self._send(_entity("band_hi", sig), mean + half)
        self.rec.flush()
        self.rec.disconnect()


def record_study(plan: Plan, out_dir: Path, which: bool | int, data: dict[str, Any], log=None) -> list[Path]:
    """Write ``record_<variant>.rrd`` of every variant (``which``: True, or one seed)."""
    from .batch import _simulate

    failed = data.get("failed", {})
    files = []
    by_variant: dict[str, list[ChunkTask]] = {}
    for t in plan.tasks:
        by_variant.setdefault(t.variant, []).append(t)
    for variant, tasks in by_variant.items():
        seeds = [s for t in tasks for s in t.seeds if which is True or s == which]
        path = Path(out_dir) / "recordings" / f"{variant}.rrd"
        signals = tasks[0].log
        rec = _VariantRecording(path, plan, variant, seeds, signals)
        try:
            for t in tasks:
                run = [s for s in t.seeds if which is True or s == which]
                if not run:
                    continue
                res = _simulate(t, run)
                tt = np.asarray(res.t, float)
                for i, s in enumerate(run):
                    ok = str(s) not in failed.get(variant, {})
                    rec.add(tt, s, {sig: np.asarray(res[sig])[:, i] for sig in signals}, ok)
        finally:
            rec.finish()
        files.append(path)
        if log:
            log(f"  recording {path} ({len(seeds)} seed(s))")
    return files
