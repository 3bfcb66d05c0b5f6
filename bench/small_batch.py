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


def wall(comp) -> tuple[float, object]:
    """Wall time of one run of ``comp`` (compiled already) and its result."""
    t0 = time.perf_counter()
    res = run(comp)
    return time.perf_counter() - t0, res


def check_equal(system, res) -> None:
    """The batch's first and last scenario against their own single runs, bit for bit.

    ``res`` must come from the first run of a freshly compiled loop: a compiled loop's noise
    generators go on where its previous run stopped.
    """
    assert res.ok, res.message
    for i in sorted({0, system.batch - 1}):
        alone = run(compile_system(system.scenario(i)))
        for name, a in res.signals.items():
            assert np.array_equal(a[:, i], alone[name][:, 0]), (
                f"scenario {i}: {name} differs from its single run"
            )


SEPARATE_UP_TO = 30
"""Up to this batch size the reference is the B scenarios' own single runs, timed between the batch's
runs (the same load); above it, B times the best single run of scenario 0."""


def one_size(make, B: int, repeat: int) -> dict:
    """Best-of-``repeat`` times (s) of the array loop, the chosen path and B separate single runs."""
    system = make(B)
    vector = compile_system(system, scalar=False)
    t0 = time.perf_counter()
    chosen = compile_system(system)
    t_compile = time.perf_counter() - t0
    path = chosen.meta["batch_path"]
    singles = [compile_system(system.scenario(i)) for i in range(B)] if B <= SEPARATE_UP_TO else []
    best = {"vector": float("inf"), "chosen": float("inf"), "separate": float("inf")}
    for r in range(repeat):
        t, res = wall(vector)
        best["vector"] = min(best["vector"], t)
        if r == 0:
            check_equal(system, res)
        if path != "vector":  # else the same loop as the arrays
            t, res = wall(chosen)
            best["chosen"] = min(best["chosen"], t)
            if r == 0:
                check_equal(system, res)
        if singles:
            best["separate"] = min(best["separate"], sum(wall(c)[0] for c in singles))
    if path == "vector":
        best["chosen"] = best["vector"]
    return dict(best, path=path, compile=t_compile, N=chosen.N)


def one_diagram(name: str, sizes: list[int], t_end: float | None, repeat: int) -> None:
    """The table of one diagram: arrays and the chosen path per B, against separate single runs."""
    if t_end is None:
        t_end = 2.0 if name == "peer" else 0.1
    make = (lambda b: peer_batch(b, t_end)) if name == "peer" else (lambda b: figure_batch(name, b, t_end))
    single = compile_system(make(1).scenario(0))
    t_single = min(wall(single)[0] for _ in range(2 * repeat + 1))
    rows = []
    for B in sizes:
        rows.append((B, one_size(make, B, repeat)))
        t_single = min(t_single, wall(single)[0])
    n = single.N
    us_single = 1e6 * t_single / n
    print(
        f"\n{name}: {n} steps; one run on floats {us_single:.2f} us/step (best of {2 * repeat + 1 + len(sizes)})"
    )
    print(
        f"  {'B':>4s}  {'arrays':>8s} {'ratio':>6s}   {'chosen':>8s} {'ratio':>6s}  {'path':7s} {'runs apart':>10s}  compile"
    )
    for B, r in rows:
        sep = r["separate"] if r["separate"] < float("inf") else B * t_single
        ref = 1e6 * sep / n / B
        v, c = 1e6 * r["vector"] / n / B, 1e6 * r["chosen"] / n / B
        print(
            f"  {B:4d}  {v:8.2f} {v / ref:6.2f}   {c:8.2f} {c / ref:6.2f}  {r['path']:7s} {ref:10.2f}"
            f"{'' if r['separate'] < float('inf') else '*'} {r['compile']:6.3f} s"
        )
    print(
        f"  us per step and scenario; ratio: to the B scenarios run apart (their single runs, timed between\n"
        f"  the batch's runs; * above {SEPARATE_UP_TO}: B x the best single run) (load average {os.getloadavg()[0]:.1f})",
        flush=True,
    )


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
