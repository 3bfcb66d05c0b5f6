"""Benchmark: `blockrun study` on the Fig. 9 trade-off study (6 variants, batches over sim.seed).

    python bench/study.py [--study diagrams/studies/tradeoff_fig9.yaml] [--seeds 1000:1019]
                          [--t-end 2] [--workers 2] [--chunk 20] [--scheduler ADDRESS]

Runs the study (every variant on every seed, chunks of ``--chunk`` seeds as one batch each) into a
temporary folder and prints the wall time, the runs and steps done, the cost per step and
scenario, and the time that cost gives for the issue's target size (100 seeds x 6 variants, 100 000
steps each). Without blocks/comfort.py (the Wk filter) the study's rms_acc_wk is replaced by
rms_acc, said in the output. Also times one batch per chunk size in this process (``--sizes``),
to show what a chunk of n seeds costs per scenario.

``--compare`` (issue 18: a study costs what its batches cost): in this process, every variant's
chunk of the same seeds once as a plain batch (the diagram with a zip sweep over the seeds,
recording the same signals, no measures) and once as the study's chunk (the batch and every
measure of every seed); prints the CPU per scenario-step of both and their ratio. The first
batch of each kind is run once before timing (the numba compile and the cache load)::

    python bench/study.py --study diagrams/studies/tradeoff_fig9_linear.yaml --seeds 1:10 --compare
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
from runner.study.measures import get_measure

ROOT = Path(__file__).resolve().parents[1]


def study_copy(path: Path, tmp: Path) -> Path:
    """The study with absolute diagram path; rms_acc_wk -> rms_acc when the Wk filter is missing."""
    data = yaml.safe_load(path.read_text())
    data["diagram"] = str((path.parent / data["diagram"]).resolve())
    if "rms_acc_wk" in data["measures"] and get_measure("rms_acc_wk") is None:
        print("note: no rms_acc_wk registered (blocks/comfort.py); replaced by rms_acc for this benchmark")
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


def compare(study: Path, seeds: str, t_end: float | None) -> None:
    """CPU per scenario-step of the study's chunks against plain batches of the same runs."""
    from runner.study.batch import _simulate, run_chunk
    from runner.study.plan import make_plan
    from runner.study.spec import load_study, parse_seed_range

    st = load_study(study)
    lo, hi = parse_seed_range(seeds)
    plan = make_plan(st, list(range(lo, hi + 1)), t_end=t_end, chunk=hi - lo + 1)
    steps = round(plan.sim["t_end"] / plan.sim["dt"])
    first = plan.tasks[0]
    _simulate(first, list(first.seeds))  # warm: compile / load the numba cache once
    run_chunk(first)
    plain = chunk = 0.0
    for task in plan.tasks:
        c0 = time.process_time()
        _simulate(task, list(task.seeds))
        c1 = time.process_time()
        run_chunk(task)
        c2 = time.process_time()
        plain, chunk = plain + (c1 - c0), chunk + (c2 - c1)
    n = len(plan.tasks) * len(first.seeds) * steps
    print(
        f"compare {st.name}: {len(plan.tasks)} variants x {len(first.seeds)} seeds x {steps} steps, "
        f"{plan.threads} thread(s) per batch, CPU time in this process"
    )
    print(f"  plain batches  {1e6 * plain / n:6.2f} us per scenario-step ({plain:.1f} s)")
    print(f"  study chunks   {1e6 * chunk / n:6.2f} us per scenario-step ({chunk:.1f} s)")
    print(f"  ratio study / plain: {chunk / plain:.2f} (target <= 1.3)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--study", default=str(ROOT / "diagrams" / "studies" / "tradeoff_fig9.yaml"))
    ap.add_argument("--seeds", default="1000:1019")
    ap.add_argument("--t-end", type=float, default=2.0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--chunk", type=int, default=20)
    ap.add_argument("--scheduler")
    ap.add_argument("--sizes", default="1,10,50", help="batch sizes to time alone ('' for none)")
    ap.add_argument("--compare", action="store_true", help="only: study chunks against plain batches")
    args = ap.parse_args()
    print(f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}")
    with tempfile.TemporaryDirectory() as tmp:
        study = study_copy(Path(args.study), Path(tmp))
        if args.compare:
            t_end = args.t_end if "--t-end" in sys.argv else None  # default: the study's own runs
            compare(study, args.seeds, t_end)
            return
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
