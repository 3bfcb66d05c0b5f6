"""How much recording to rerun adds to a run: the same compiled diagram with and without a recorder.

    python bench/recording.py                       # a built-in diagram of ~60 signals, 20 s at 0.2 ms
    python bench/recording.py --diagram diagrams/fig9.yaml
    python bench/recording.py --t-end 5 --repeat 5 --compare-log 20000

Both runs happen in the same process on the same compiled step loop, alternately, ``--repeat``
times; the figures are the fastest of each. The recorded time includes creating the recorder,
sending every column, the metadata, the blueprint and closing the file (what ``blockrun`` pays
by default); importing rerun is done once before, and printed apart. The target is an overhead
of at most 10 %.

``--compare-log N`` also times one ``rr.log`` call per sample against one ``send_columns`` call
for N samples of one signal: the reason the recorder sends columns.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def builtin_diagram(n_chains: int = 6, t_end: float = 20.0, dt: float = 2e-4) -> dict:
    """``n_chains`` forced, damped, saturated oscillators (10 blocks and 10 signals each)."""
    blocks: dict = {}
    conns: list = []
    for c in range(n_chains):
        p = f"c{c}_"
        f = 0.5 + 0.7 * c
        blocks.update(
            {
                p + "src": {"type": "sine", "params": {"amplitude": 1.0 + c, "frequency_hz": f}},
                p + "bias": {"type": "step", "params": {"t0": 1.0 + c, "after": 0.2}},
                p + "s": {"type": "sum", "params": {"signs": "+--+"}},
                p + "v": {"type": "integrator"},
                p + "x": {"type": "integrator", "params": {"x0": 0.1 * c}},
                p + "kx": {"type": "gain", "params": {"k": (2 * np.pi * (1.5 + 0.3 * c)) ** 2}},
                p + "kv": {"type": "gain", "params": {"k": 2.0 + 0.5 * c}},
                p + "sat": {"type": "saturation", "params": {"lower": -0.05, "upper": 0.05}},
                p + "sq": {"type": "product"},
                p + "e": {"type": "integrator"},  # energy-like integral of x^2
            }
        )
        conns += [
            {"from": p + "src.y", "to": p + "s.u1"},
            {"from": p + "kx.y", "to": p + "s.u2"},
            {"from": p + "kv.y", "to": p + "s.u3"},
            {"from": p + "bias.y", "to": p + "s.u4"},
            {"from": p + "s.y", "to": p + "v.u"},
            {"from": p + "v.y", "to": p + "x.u"},
            {"from": p + "sat.y", "to": p + "kx.u"},
            {"from": p + "x.y", "to": p + "sat.u"},
            {"from": p + "v.y", "to": p + "kv.u"},
            {"from": p + "x.y", "to": p + "sq.u1"},
            {"from": p + "x.y", "to": p + "sq.u2"},
            {"from": p + "sq.y", "to": p + "e.u"},
        ]
    return {
        "name": "bench_recording",
        "sim": {"t_end": t_end, "dt": dt, "solver": "rk4"},
        "blocks": blocks,
        "connections": conns,
    }


class Timed:
    """Wraps a recorder and adds up the time spent in its begin/write/end: its own cost."""

    def __init__(self, inner):
        self.inner, self.seconds = inner, 0.0

    def _timed(self, name, *args):
        t0 = time.perf_counter()
        try:
            return getattr(self.inner, name)(*args)
        finally:
            self.seconds += time.perf_counter() - t0

    def begin(self, comp, R):
        self._timed("begin", comp, R)

    def write(self, lo, hi):
        self._timed("write", lo, hi)

    def end(self, res, rows_sent):
        self._timed("end", res, rows_sent)


def compare_log(n: int) -> tuple[float, float]:
    """Seconds for n per-sample ``rr.log`` calls and for one ``send_columns`` of the same samples."""
    import uuid

    import rerun as rr

    tmp = Path(tempfile.mkdtemp(prefix="blockrun-bench-log-"))
    try:
        vals = np.sin(np.arange(n) * 1e-3)
        rec = rr.RecordingStream("blockrun-bench", recording_id=str(uuid.uuid4()))
        rec.save(str(tmp / "log.rrd"))
        t0 = time.perf_counter()
        for k in range(n):
            rec.set_time("step", sequence=k)
            rec.set_time("sim_time", duration=k * 1e-3)
            rec.log("sig/y", rr.Scalars(vals[k]))
        rec.flush()
        t_log = time.perf_counter() - t0
        rec.disconnect()
        rec = rr.RecordingStream("blockrun-bench", recording_id=str(uuid.uuid4()))
        rec.save(str(tmp / "cols.rrd"))
        t0 = time.perf_counter()
        steps = np.arange(n)
        rec.send_columns(
            "sig/y",
            indexes=[rr.TimeColumn("step", sequence=steps), rr.TimeColumn("sim_time", duration=steps * 1e-3)],
            columns=rr.Scalars.columns(scalars=vals),
        )
        rec.flush()
        t_cols = time.perf_counter() - t0
        rec.disconnect()
        return t_log, t_cols
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--diagram", help="a diagram YAML file (default: a built-in one)")
    ap.add_argument("--t-end", type=float, help="end time [s] (built-in default 20)")
    ap.add_argument("--dt", type=float, help="step [s] (built-in default 2e-4)")
    ap.add_argument("--repeat", type=int, default=3, help="runs of each kind (the fastest counts)")
    ap.add_argument("--out", help="folder for the .rrd (default: a temporary one, removed)")
    ap.add_argument(
        "--compare-log",
        type=int,
        metavar="N",
        default=0,
        help="also time N per-sample rr.log calls against one send_columns",
    )
    args = ap.parse_args(argv)

    t_imp = time.perf_counter()
    import rerun  # noqa: F401  (once, outside the timings)

    t_imp = time.perf_counter() - t_imp
    from runner.api import load
    from runner.engine import compile_system, run
    from runner.recording import make_recorder

    if args.diagram:
        system = load(Path(args.diagram), t_end=args.t_end, dt=args.dt)
    else:
        system = load(builtin_diagram(t_end=args.t_end or 20.0, dt=args.dt or 2e-4))
    comp = compile_system(system)
    out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="blockrun-bench-"))
    plain, recorded, inside = [], [], []
    size = rows = 0
    stride = 1
    try:
        run(comp)  # warm-up (caches, page faults)
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            res = run(comp)
            plain.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            recorder = make_recorder(system, out)
            timed = Timed(recorder)
            res_r = run(comp, recorder=timed)
            recorded.append(time.perf_counter() - t0)
            inside.append(timed.seconds)
            if recorder.error:
                print(f"error: recording failed: {recorder.error}", file=sys.stderr)
                return 1
            assert res_r.status == res.status
            size, rows, stride = recorder.path.stat().st_size, recorder.rows_recorded, recorder.stride
            n_series = len(recorder.series)
    finally:
        if not args.out:
            shutil.rmtree(out, ignore_errors=True)
    a, b = min(plain), min(recorded)
    print(
        f"diagram {system.name}: {comp.N} steps of {system.sim.dt:g} s, batch {system.batch}, "
        f"{len(comp.records)} signals recorded in memory"
    )
    print(f"recording: {n_series} series x {rows} rows (every {stride}. row), {size / 1e6:.1f} MB")
    print(f"without recording: {a:8.3f} s   (fastest of {args.repeat})")
    print(
        f"with recording:    {b:8.3f} s   (fastest of {args.repeat}; rerun import {t_imp:.2f} s once, apart)"
    )
    print(f"overhead:          {100 * (b / a - 1):+7.1f} %   (ratio {b / a:.3f}; target <= 10 %)")
    c = float(np.median(inside))
    print(
        f"in the recorder:   {c:8.3f} s   ({100 * c / a:.1f} % of the run without recording; median of "
        f"{args.repeat}: begin + every write + end, the part of the overhead that is not timing noise)"
    )
    if args.compare_log:
        t_log, t_cols = compare_log(args.compare_log)
        print(
            f"{args.compare_log} samples of one signal: rr.log per sample {t_log:.3f} s, "
            f"send_columns {t_cols:.4f} s ({t_log / t_cols:.0f}x)"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
