"""What each recorded signal costs per step under numba: the buffers, the loop's writes, the checks.

    python bench/record_cost.py                    # a 31-block chain, 100 000 steps
    python bench/record_cost.py --blocks 61 --steps 200000 --repeat 5

The chain of ``runner.testing.chain_diagram`` (generated loop, ``BLOCKRUN_LOOP=generated``) runs
twice in this process: recording every signal (one per block) and recording one. The difference
of the two runs' wall time (``Results.wall_time``: the buffers, the compiled loop, the checks
between chunks), divided by the extra signals and the steps, is the cost of a recorded signal
per step. The same split is printed for the parts: the run's time in the compiled chunk calls,
in ``ScenarioWatch.check`` (the non-finite and limit scans) and in allocating the buffers,
measured by wrapping those functions. Best of ``--repeat`` runs each; the load average first.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
os.environ.setdefault("BLOCKRUN_LOOP", "generated")

PARTS = {"chunk": 0.0, "check": 0.0, "buffers": 0.0}


def _timed(name, fn):
    def wrapper(*a, **k):
        t0 = time.perf_counter()
        try:
            return fn(*a, **k)
        finally:
            PARTS[name] += time.perf_counter() - t0

    return wrapper


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--blocks", type=int, default=31)
    ap.add_argument("--steps", type=int, default=100_000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()

    from runner import watch
    from runner.backends import compile_with, numba_backend
    from runner.block import load_plugins
    from runner.diagram import load
    from runner.engine import run
    from runner.testing import chain_diagram

    load_plugins()
    numba_backend._call = _timed("chunk", numba_backend._call)
    numba_backend._buffers = _timed("buffers", numba_backend._buffers)
    watch.ScenarioWatch.check = _timed("check", watch.ScenarioWatch.check)
    print(f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())} on {os.cpu_count()} cores")
    t_end = args.steps * 1e-3
    full = chain_diagram(args.blocks, t_end=t_end)
    one = dict(full, log=["src.y"])
    best = {}
    for label, d in (("all", full), ("one", one)):
        comp = compile_with(load(d), "numba")
        run(comp)  # warm-up
        rows = []
        for _ in range(args.repeat):
            for k in PARTS:
                PARTS[k] = 0.0
            res = run(comp)
            assert res.status == "ok", res.message
            rows.append((res.wall_time, dict(PARTS), len(res.signals)))
        best[label] = min(rows, key=lambda r: r[0])
    (w_all, p_all, n_all), (w_one, p_one, n_one) = best["all"], best["one"]
    extra, steps = n_all - n_one, args.steps + 1
    print(f"{args.blocks}-block chain, {steps} steps: {n_all} signals recorded vs {n_one}")
    print(f"  {'':10s} {'all s':>8s} {'one s':>8s}  ns per extra signal per step")
    for name, a, b in [("run", w_all, w_one)] + [(k, p_all[k], p_one[k]) for k in PARTS]:
        print(f"  {name:10s} {a:8.4f} {b:8.4f}  {1e9 * (a - b) / extra / steps:6.2f}")
    print(f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())} at the end")
    return 0


if __name__ == "__main__":
    sys.exit(main())
