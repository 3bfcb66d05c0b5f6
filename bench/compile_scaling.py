"""What a structure costs before its first step, as the diagram grows; and the first run on an empty cache.

    python bench/compile_scaling.py                       # chains of 10, 31, 100 blocks; msd, fig9
    python bench/compile_scaling.py --sizes 10,31,100,301 --modes one,segments,python
    python bench/compile_scaling.py --first-run           # + first `blockrun` run, auto vs python

Part 1, compile scaling. Generic chains of N blocks (a step source, then rings of a sum, an
integrator and a gain: x_i' = x_{i-1} - k_i x_i, RK4), and the shipped diagrams given with
``--diagrams``. Each case runs in a fresh interpreter with an empty cache folder
(``$BLOCKRUN_CACHE_DIR``), so every compile is cold. Per case and loop:

``generated``  the numba loop generated for the diagram, one function (``BLOCKRUN_LOOP=generated``;
               the default up to ``runner.backends.numba_tape.TAPE_ABOVE`` units)
``tape``       the tape interpreter over per-kernel code (``BLOCKRUN_LOOP=tape``; the default
               above, for diagrams whose states and parameters it can hold)
``python``     the Python backend (its "compile" is planning and ``compile()`` of the source)

``--warm`` runs every size of a loop kind in one cache folder, smallest first, so that the
later sizes show what a structure costs when its block types were compiled by another diagram.

the CPU and wall seconds of load + compile + the first step, then the time per step of a run
(us per step, and per block per step). The CPU time is the process's (every thread), which the
machine's load changes less than the wall time.

Part 2, ``--first-run``: a user's first ``blockrun DIAGRAM`` on an empty cache under the
default ``auto`` against ``--backend python``, end to end (a fresh process, ``--no-plots
--no-rerun``), wall and CPU of the run's own process (the background compile is apart: its
CPU is reported from its log folder's process accounting, i.e. the children's rusage is not
the run's). Under ``auto`` a run whose interpreted estimate is below the compile's starts on
the Python loop at once (runner/backends/background.py).

The machine's load average is printed first.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def chain(n_blocks: int, t_end: float = 1.0, dt: float = 1e-3) -> dict:
    """runner.testing.chain_diagram, recording only the last ring's output."""
    from runner.testing import chain_diagram

    d = chain_diagram(n_blocks, t_end=t_end, dt=dt)
    d["log"] = [f"x{max(1, (n_blocks - 1) // 3) - 1}.y"]
    return d


def child(case: str, mode: str, steps: int) -> dict:
    """In a fresh interpreter: load, compile, first step, then a timed run; figures as a dict."""
    t_cpu, t_wall = time.process_time(), time.perf_counter()
    from runner.backends import compile_with
    from runner.block import load_plugins
    from runner.diagram import load
    from runner.engine import run

    load_plugins()
    if case.startswith("chain"):
        n = int(case[5:])
        system = load(chain(n, t_end=steps * 1e-3))
    else:
        system = load(ROOT / case, t_end=None)
        dt = system.sim.dt
        system = load(ROOT / case, t_end=steps * dt)
    comp = compile_with(system, "python" if mode == "python" else "numba")
    cpu_compile, wall_compile = time.process_time() - t_cpu, time.perf_counter() - t_wall
    res = run(comp)
    n_steps = round(system.sim.t_end / system.sim.dt)
    return {
        "case": case,
        "mode": mode,
        "blocks": len(system.blocks),
        "cpu": cpu_compile,
        "wall": wall_compile,
        "us_step": 1e6 * res.wall_time / max(1, n_steps),
        "status": res.status,
        "loop": getattr(comp, "loop", "python"),
    }


def run_child(case: str, mode: str, steps: int, cache: str | None = None) -> dict:
    """``child`` in a fresh interpreter, with the cache folder ``cache`` (default: a new empty one)."""
    with tempfile.TemporaryDirectory(prefix="blockrun-cs-") as fresh:
        env = dict(os.environ, BLOCKRUN_CACHE_DIR=cache or fresh, PYTHONPATH=str(ROOT))
        if mode in ("generated", "tape"):
            env["BLOCKRUN_LOOP"] = mode
        p = subprocess.run(
            [sys.executable, __file__, "--child", case, mode, str(steps)],
            capture_output=True,
            text=True,
            env=env,
            cwd=ROOT,
            timeout=3600,
        )
        if p.returncode != 0:
            return {"case": case, "mode": mode, "error": p.stderr.strip().splitlines()[-1:]}
        return json.loads(p.stdout.strip().splitlines()[-1])


def first_run(diagram: str, backend: str) -> dict:
    """One ``blockrun DIAGRAM`` on an empty cache: the run's own wall and CPU (children apart)."""
    with tempfile.TemporaryDirectory(prefix="blockrun-first-") as tmp:
        env = dict(os.environ, BLOCKRUN_CACHE_DIR=str(Path(tmp) / "cache"), BLOCKRUN_BACKEND=backend)
        exe = Path(sys.executable).with_name("blockrun")
        cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "runner.cli"]
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        p = subprocess.run(
            [*cmd, str(ROOT / diagram), "--out", str(Path(tmp) / "out"), "--no-plots", "--no-rerun"],
            capture_output=True,
            text=True,
            env=env,
            cwd=ROOT,
            timeout=3600,
        )
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
        loop = "numba" if "backend numba" in p.stdout else "python"
        return {
            "diagram": diagram,
            "backend": backend,
            "wall": wall,
            "cpu": cpu,
            "loop": loop,
            "rc": p.returncode,
        }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="10,31,100", help="chain sizes in blocks (comma-separated)")
    ap.add_argument("--modes", default="generated,tape,python")
    ap.add_argument("--diagrams", default="diagrams/examples/msd.yaml,diagrams/fig9.yaml")
    ap.add_argument("--steps", type=int, default=2000, help="steps of the timed run")
    ap.add_argument("--warm", action="store_true", help="one cache folder per loop kind across the sizes")
    ap.add_argument("--first-run", action="store_true", help="also time a first run, auto vs python")
    ap.add_argument(
        "--first-diagrams", default="diagrams/examples/msd.yaml,diagrams/fig9.yaml,diagrams/fig7.yaml"
    )
    ap.add_argument("--child", nargs=3, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        print(json.dumps(child(a.child[0], a.child[1], int(a.child[2]))))
        return
    print(f"load average {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f}; {os.cpu_count()} cores")
    cases = [f"chain{n}" for n in a.sizes.split(",") if n] + [d for d in a.diagrams.split(",") if d]
    modes = [m for m in a.modes.split(",") if m]
    print(
        f"{'case':<28} {'blocks':>6} {'loop':<9} {'CPU s':>8} {'wall s':>8} {'us/step':>9} {'ns/block/step':>14}"
    )
    shared = {m: tempfile.mkdtemp(prefix=f"blockrun-cs-{m}-") for m in modes} if a.warm else {}
    for case in cases:
        for mode in modes:
            r = run_child(case, mode, a.steps, shared.get(mode))
            if "error" in r:
                print(f"{case:<28} {'':>6} {mode:<9} error: {r['error']}")
                continue
            ns = 1e3 * r["us_step"] / max(1, r["blocks"])
            print(
                f"{case:<28} {r['blocks']:>6} {mode:<9} {r['cpu']:>8.2f} {r['wall']:>8.2f} "
                f"{r['us_step']:>9.3f} {ns:>14.2f}",
                flush=True,
            )
    if a.first_run:
        print("\nfirst run on an empty cache, end to end (the run's own process)")
        print(f"{'diagram':<32} {'backend':<8} {'ran':<7} {'wall s':>8} {'CPU s':>8}")
        for d in [d for d in a.first_diagrams.split(",") if d]:
            for backend in ("auto", "python"):
                r = first_run(d, backend)
                print(f"{d:<32} {backend:<8} {r['loop']:<7} {r['wall']:>8.2f} {r['cpu']:>8.2f}", flush=True)


if __name__ == "__main__":
    main()
