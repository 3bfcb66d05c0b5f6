"""Benchmark: `blockrun study` on the Fig. 9 trade-off study (6 variants, batches over sim.seed).

    python bench/study.py [--study diagrams/studies/tradeoff_fig9.yaml] [--seeds 1000:1019]
                          [--t-end 2] [--workers 2] [--chunk 20] [--scheduler ADDRESS]

Runs the study (every variant on every seed, chunks of ``--chunk`` seeds as one batch each) into a
temporary folder and prints the wall time, the runs and steps done, the cost per step and
scenario, and the time that cost gives for the issue's target size (100 seeds x 6 variants, 100 000
steps each). Without blocks/comfort.py (the Wk filter) the study's rms_acc_wk is replaced by
rms_acc, said in the output. Also times one batch per chunk size in this process (``--sizes``),
to show what a chunk of n seeds costs per scenario.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

import yaml

from runner.study.cli import run_study
from runner.study.measures import wk_available

ROOT = Path(__file__).resolve().parents[1]


def study_copy(path: Path, tmp: Path) -> Path:
    """The study with absolute diagram path; rms_acc_wk -> rms_acc when the Wk filter is missing."""
    data = yaml.safe_load(path.read_text())
    data["diagram"] = str((path.parent / data["diagram"]).resolve())
    why = wk_available()
    if why:
        print(f"note: {why}; rms_acc_wk replaced by rms_acc for this benchmark")
        data["measures"] = [m for m in data["measures"] if m != "rms_acc_wk"]
        data["objective"] = {k.replace("rms_acc_wk", "rms_acc"): w for k, w in data["objective"].items()}
        if data.get("front", {}).get("comfort"):
            data["front"]["comfort"] = data["front"]["comfort"].replace("rms_acc_wk", "rms_acc")
    out = tmp / path.name
    out.write_text(yaml.safe_dump(data, sort_keys=False))
    return out


def batch_costs(study: Path, sizes: list[int], t_end: float) -> None:
    """One chunk of n seeds (variant adaptive) in this process: us per step and per scenario."""
    from runner.study.batch import run_chunk
    from runner.study.plan import make_plan
    from runner.study.spec import load_study

    st = load_study(study)
    for n in sizes:
        plan = make_plan(st, list(range(1000, 1000 + n)), t_end=t_end, chunk=n)
        task = plan.tasks[0]
        r = run_chunk(task)
        steps = round(plan.sim["t_end"] / plan.sim["dt"])
        print(
            f"  one batch of {n:3d} seeds: {r['wall']:6.2f} s, {1e6 * r['wall'] / steps:7.0f} us/step, "
            f"{1e6 * r['wall'] / steps / n:6.1f} us per step and scenario"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--study", default=str(ROOT / "diagrams" / "studies" / "tradeoff_fig9.yaml"))
    ap.add_argument("--seeds", default="1000:1019")
    ap.add_argument("--t-end", type=float, default=2.0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--chunk", type=int, default=20)
    ap.add_argument("--scheduler")
    ap.add_argument("--sizes", default="1,10,50", help="batch sizes to time alone ('' for none)")
    args = ap.parse_args()
    print(f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}")
    with tempfile.TemporaryDirectory() as tmp:
        study = study_copy(Path(args.study), Path(tmp))
        if args.sizes:
            batch_costs(study, [int(s) for s in args.sizes.split(",")], args.t_end)
        t0 = time.perf_counter()
        out = run_study(
            study,
            Path(tmp) / "out",
            seeds=args.seeds,
            workers=args.workers,
            scheduler=args.scheduler,
            chunk=args.chunk,
            t_end=args.t_end,
            plots=False,
        )
        wall = time.perf_counter() - t0
        data = out["data"]
        n_runs = len(data["seeds"]) * len(data["variants"])
        steps = round(data["sim"]["t_end"] / data["sim"]["dt"])
        per = wall / (n_runs * steps)
        where = args.scheduler or f"{args.workers} worker process(es)"
        print(
            f"study {data['study']}: {len(data['variants'])} variants x {len(data['seeds'])} seeds = {n_runs} runs "
            f"of {steps} steps, chunks of {args.chunk}, {where}: {wall:.1f} s wall"
        )
        print(f"  {1e6 * per:.1f} us per step and run (wall, all workers together)")
        print(
            f"  at that rate 600 runs x 100 000 steps (the issue's target) take {600 * 100_000 * per / 60:.1f} min"
        )


if __name__ == "__main__":
    main()
