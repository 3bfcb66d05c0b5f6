"""Per-step costs of the library blocks whose data grow: a delay's buffer and a data file's rows.

    python bench/library_costs.py                      # numba, delays of 10 .. 100 000 steps, files of 1e3 .. 1e6 rows
    python bench/library_costs.py --backend python --steps 20000

Each case is a sine into one ``transport_delay`` (``tau = max_delay``: the buffer holds
max_delay / dt + 3 samples) or one ``from_file`` reading a column of N rows (a binary search per
evaluation), recording only the block's output. A cost that grows with the delay or the file's
length would show as a ratio well above 1 against the smallest case (the ring buffer is written in
place; the file is searched, not scanned). The figure is the best of ``--repeat`` runs' wall time per
step, compiles excluded (a warm-up run first). Prints the load average, then us per step and the
ratio to the first size.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def delay_diagram(n_steps_delay: int, dt: float, t_end: float) -> dict:
    tau = n_steps_delay * dt
    return {
        "name": f"delay{n_steps_delay}",
        "sim": {"t_end": t_end, "dt": dt, "solver": "rk4"},
        "blocks": {
            "s": {"type": "sine", "params": {"frequency_hz": 0.7}},
            "d": {"type": "transport_delay", "params": {"tau": tau, "max_delay": tau}},
        },
        "connections": [{"from": "s.y", "to": "d.u"}],
        "log": ["d.y"],
    }


def file_diagram(path: Path, t_end: float, dt: float) -> dict:
    return {
        "name": "datafile",
        "sim": {"t_end": t_end, "dt": dt, "solver": "rk4"},
        "blocks": {"f": {"type": "from_file", "params": {"file": str(path), "columns": ["u"]}}},
        "log": ["f.u"],
    }


def us_per_step(d: dict, backend: str, repeat: int) -> float:
    from runner.api import simulate

    simulate(d, backend=backend)  # compile (or load) once, outside the timing
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        res = simulate(d, backend=backend)
        best = min(best, time.perf_counter() - t0)
        assert res.ok, res.message
    return 1e6 * best / round(d["sim"]["t_end"] / d["sim"]["dt"])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--backend", default="numba", choices=["numba", "python"])
    ap.add_argument("--steps", type=int, default=200_000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    dt = 1e-3
    t_end = args.steps * dt
    print(f"load average {os.getloadavg()[0]:.2f}; backend {args.backend}; {args.steps} steps per run")
    print("transport_delay (tau = max_delay):")
    base = None
    for n in (10, 1_000, 100_000):
        us = us_per_step(delay_diagram(n, dt, t_end), args.backend, args.repeat)
        base = base or us
        print(f"  delay {n:>7d} steps  {us:8.4f} us/step  ratio {us / base:5.2f}")
    print("from_file (linear interpolation, one column):")
    base = None
    with tempfile.TemporaryDirectory() as tmp:
        for rows in (1_000, 100_000, 1_000_000):
            t = np.linspace(0.0, t_end, rows)
            path = Path(tmp) / f"rows{rows}.npz"
            np.savez(path, t=t, u=np.sin(t))
            us = us_per_step(file_diagram(path, t_end, dt), args.backend, args.repeat)
            base = base or us
            print(f"  file {rows:>9d} rows   {us:8.4f} us/step  ratio {us / base:5.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
