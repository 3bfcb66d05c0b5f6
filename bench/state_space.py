"""What a ``state_space`` block costs per step under numba, against the same model as separate blocks.

    python bench/state_space.py                    # n = 3, 6, 12 states, 200 000 steps each
    python bench/state_space.py --sizes 2,4 --steps 50000 --repeat 5
    python bench/state_space.py --one-output      # C = the last state only (one output y)

The model is the chain of ``runner.testing.chain_diagram``: a unit step, then n rings
x_i' = x_{i-1} - k_i x_i (k_i = 1 + 0.01 i), RK4, dt = 1 ms. Written once as separate blocks
(per ring a sum, an integrator and a gain: 3 n + 1 blocks) and once as one ``state_space`` block
with the bidiagonal A, B = e_1 and C = the identity (n outputs ``y1..yn``, so the block's width-n
output ``y`` and its rows are all computed, as a user's multi-output block is; with
``--one-output`` C is the last row of the identity, one scalar output) after the same step. Both run in this process under the numba backend's generated loop
(``BLOCKRUN_LOOP=generated``: the tape takes neither, a matrix parameter has no tape row), each
recording only the last state; the figure is the best of ``--repeat`` runs' wall time per step
(compiles are not counted: a warm-up run of each comes first). The two give the same model, so
their last states agree to rounding (printed; not bit-identical: the sums run in another order).

Prints the machine's load average, then per n: us per step of each and the ratio.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
os.environ.setdefault("BLOCKRUN_LOOP", "generated")


def separate(n: int, t_end: float) -> dict:
    from runner.testing import chain_diagram

    d = chain_diagram(3 * n + 1, t_end=t_end)
    d["name"] = f"rings{n}"
    d["log"] = [f"x{n - 1}.y"]
    return d


def as_state_space(n: int, t_end: float, one_output: bool = False) -> dict:
    A = [[0.0] * n for _ in range(n)]
    for i in range(n):
        A[i][i] = -(1.0 + 0.01 * i)
        if i:
            A[i][i - 1] = 1.0
    B = [[1.0]] + [[0.0]] * (n - 1)
    C = [[1.0 if j == i else 0.0 for j in range(n)] for i in (range(n - 1, n) if one_output else range(n))]
    return {
        "name": f"ss{n}",
        "sim": {"t_end": t_end, "dt": 1e-3, "solver": "rk4"},
        "blocks": {
            "src": {"type": "step", "params": {"t0": 0.0, "after": 1.0}},
            "ss": {"type": "state_space", "params": {"A": A, "B": B, "C": C}},
        },
        "connections": [{"from": "src.y", "to": "ss.u"}],
        "log": ["ss.y" if one_output else f"ss.y{n}"],
    }


def per_step(diagram: dict, repeat: int) -> tuple[float, np.ndarray]:
    """Best wall seconds per step over ``repeat`` runs (after a warm-up run), and the last run's record."""
    from runner.api import simulate
    from runner.backends import compile_with
    from runner.diagram import load
    from runner.engine import run

    comp = compile_with(load(diagram), "numba")
    run(comp)  # warm-up
    best, res = float("inf"), None
    for _ in range(repeat):
        res = simulate(load(diagram), backend="numba")
        steps = res.n_steps
        best = min(best, res.wall_time / steps)
    assert res.status == "ok", res.message
    return best, next(iter(res.signals.values()))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", default="3,6,12", help="numbers of states (comma-separated)")
    ap.add_argument("--steps", type=int, default=200_000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--one-output", action="store_true", help="C = e_n': one scalar output")
    args = ap.parse_args()
    from runner.block import load_plugins

    load_plugins()
    print(f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())} on {os.cpu_count()} cores")
    print(f"{'n':>3s} {'blocks us/step':>15s} {'state_space us/step':>20s} {'ratio':>6s}  max |diff| of x_n")
    t_end = args.steps * 1e-3
    for n in (int(s) for s in args.sizes.split(",")):
        t_sep, y_sep = per_step(separate(n, t_end), args.repeat)
        t_ss, y_ss = per_step(as_state_space(n, t_end, args.one_output), args.repeat)
        diff = float(np.max(np.abs(y_sep - y_ss)))
        print(f"{n:3d} {1e6 * t_sep:15.3f} {1e6 * t_ss:20.3f} {t_ss / t_sep:6.2f}  {diff:.3g}")
    print(f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())} at the end")
    return 0


if __name__ == "__main__":
    sys.exit(main())
