"""Benchmark: what a batch of B scenarios costs per scenario under the Python backend.

    python bench/small_batch.py [--diagrams fig9,peer] [--sizes 1,2,3,5,10,30,100,300]
                                [--t-end 0.1] [--repeat 3]

For each diagram (``fig4``, ``fig7``, ``fig8``, ``fig9`` from diagrams/, ``peer``: the quarter car
of bench/peer_qcm.py; ``all`` for every one) and batch size B, in one process: the array loop of
the B scenarios (``scalar=False``, the only batch path before the float loops), the path the
engine chooses (``compile_system`` default: one float loop per scenario up to
``SCALAR_LOOPS_UP_TO``, arrays above), and the single run on floats that both are compared with.
Prints us per step and scenario (the run's wall time / steps / B, best of ``--repeat``), the ratio
to the single run and which path the choice took. The batches are ``sim.seed`` sweeps (fig4-9,
every variant its own road and sensor noise) and a ``kp.k`` sweep (peer), recording every signal
(peer: ``car.zs`` as in bench/peer_qcm.py). Every batch's result is checked against the single
runs of its first and last scenario (np.array_equal).
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
import yaml

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
sys.path.insert(0, os.path.dirname(__file__))

from runner.diagram import load  # noqa: E402
from runner.engine import SCALAR_LOOPS_UP_TO, compile_system, run  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
FIGURES = ("fig4", "fig7", "fig8", "fig9")


def figure_batch(name: str, batch: int, t_end: float):
    """diagrams/<name>.yaml as a zip sweep over ``batch`` seeds (its own sweep and metrics dropped)."""
    path = ROOT / "diagrams" / f"{name}.yaml"
    data = yaml.safe_load(path.read_text(encoding="utf-8"))
    for b in (data.get("blocks") or {}).values():
        if isinstance(b, dict) and isinstance(b.get("file"), str):
            b["file"] = str((path.parent / b["file"]).resolve())
    data.pop("metrics", None)
    data["sweep"] = {"mode": "zip", "params": {"sim.seed": list(range(1, batch + 1))}}
    return load(data, t_end=t_end)


def peer_batch(batch: int, t_end: float):
    """bench/peer_qcm.py's quarter car, ``kp.k`` swept over ``batch`` values, recording car.zs."""
    import peer_qcm

    data = peer_qcm.diagram()
    data["sim"]["t_end"] = t_end
    data["log"] = ["car.zs"]
    data["sweep"] = {"params": {"kp.k": {"start": -1000.0, "stop": -500.0, "num": batch}}}
    return load(data)


def timed(comp, repeat: int) -> tuple[float, object]:
    """Best wall time of ``repeat`` runs of ``comp`` and the first run's result.

    A compiled loop's noise generators go on where the previous run stopped: only the first run
    of a freshly compiled loop draws what a fresh run does.
    """
    best, first = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        res = run(comp)
        best = min(best, time.perf_counter() - t0)
        assert res.ok, res.message
        first = first or res
    return best, first


def check_equal(system, res) -> None:
    """The batch's first and last scenario against their own single runs, bit for bit."""
    for i in sorted({0, system.batch - 1}):
        alone = run(compile_system(system.scenario(i)))
        for name, a in res.signals.items():
            assert np.array_equal(a[:, i], alone[name][:, 0]), (
                f"scenario {i}: {name} differs from its single run"
            )


def one_diagram(name: str, sizes: list[int], t_end: float | None, repeat: int) -> None:
    """The table of one diagram: arrays and the chosen path per B, against the single run."""
    if t_end is None:
        t_end = 2.0 if name == "peer" else 0.1
    make = (lambda b: peer_batch(b, t_end)) if name == "peer" else (lambda b: figure_batch(name, b, t_end))
    single = compile_system(make(1).scenario(0))
    t_single, _ = timed(single, 2 * repeat + 1)
    n = single.N
    rows = []
    for B in sizes:
        system = make(B)
        vector = compile_system(system, scalar=False)
        t0 = time.perf_counter()
        chosen = compile_system(system)
        t_compile = time.perf_counter() - t0
        t_vec, res_vec = timed(vector, repeat)
        path = chosen.meta["batch_path"]
        if path == "vector":  # the same loop as the arrays column
            t_cho, res_cho = t_vec, res_vec
        else:
            t_cho, res_cho = timed(chosen, repeat)
        check_equal(system, res_cho)
        if B > 1:
            check_equal(system, res_vec)
        t_single = min(t_single, timed(single, 1)[0])  # the reference, measured between the batches
        rows.append((B, 1e6 * t_vec / n / B, 1e6 * t_cho / n / B, path, t_compile))
    us_single = 1e6 * t_single / n
    print(
        f"\n{name}: {n} steps, single run on floats {us_single:.2f} us/step (best of {2 * repeat + 1 + len(sizes)})"
    )
    print(f"  {'B':>4s}  {'arrays':>9s} {'x single':>8s}   {'chosen':>9s} {'x single':>8s}  path    compile")
    for B, v, c, path, t_compile in rows:
        print(
            f"  {B:4d}  {v:9.2f} {v / us_single:8.2f}   {c:9.2f} {c / us_single:8.2f}  {path:7s} {t_compile:.3f} s"
        )
    print(f"  (load average {os.getloadavg()[0]:.1f})", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--diagrams", default="fig9,peer", help="comma-separated: fig4,fig7,fig8,fig9,peer or all"
    )
    ap.add_argument("--sizes", default="1,2,3,5,10,30,100,300")
    ap.add_argument(
        "--t-end", type=float, help="s simulated per run (default 0.1 for fig*, dt 0.2 ms; 2 for peer)"
    )
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    names = list(FIGURES) + ["peer"] if args.diagrams == "all" else args.diagrams.split(",")
    sizes = [int(s) for s in args.sizes.split(",")]
    print(
        f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, numpy {np.__version__}; "
        f"us per step and scenario, best of {args.repeat}; float loops up to a batch of {SCALAR_LOOPS_UP_TO}"
    )
    for name in names:
        one_diagram(name, sizes, args.t_end, args.repeat)
    print(f"\nload average at the end: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
