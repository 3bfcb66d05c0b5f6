"""``blockrun study STUDY.yaml``: every variant on every seed, as batches; study.json, table, plots.

    blockrun study STUDY.yaml [--out DIR] [--seeds A:B] [--train] [--workers N | --scheduler ADDRESS]
                              [--threads N] [--resume] [--chunk K] [--t-end T] [--dt H] [--no-plots]
                              [--quiet]

Exit codes: 0 ok (also when some variants failed on some seeds: study.json marks them), 1 a
chunk could not be computed or the run was interrupted, 2 bad input.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

__all__ = ["add_subcommand", "run_study", "run_subcommand"]


def add_subcommand(subparsers) -> argparse.ArgumentParser:
    """Register ``study`` on the ``blockrun`` parser's subparsers."""
    p = subparsers.add_parser("study", help="run every variant of a study on every seed (batches)")
    p.add_argument("study", help="the study YAML file")
    p.add_argument("--out", help="output folder (default out/<study name>/)")
    p.add_argument("--seeds", metavar="A:B", help="inclusive seed range (overrides the file's test seeds)")
    p.add_argument("--train", action="store_true", help="run the train seeds instead of the test seeds")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--workers", type=int, default=1, metavar="N", help="local worker processes (default 1)")
    g.add_argument(
        "--scheduler", metavar="ADDRESS", help="a Dask distributed scheduler, e.g. tcp://127.0.0.1:8786"
    )
    p.add_argument(
        "--threads",
        metavar="N",
        help="threads of each batch under the numba backend (default: the diagram's sim.threads, else 1; "
        "with --workers W the study uses W x N)",
    )
    p.add_argument("--resume", action="store_true", help="keep the chunks already saved in the output folder")
    p.add_argument("--chunk", type=int, metavar="K", help="seeds per chunk (default: the file's chunk, 50)")
    p.add_argument("--t-end", type=float, help="end time of every run [s]")
    p.add_argument("--dt", type=float, help="step [s]")
    p.add_argument("--no-plots", action="store_true", help="do not write front.png")
    p.add_argument(  # runner/study/record.py
        "--record",
        nargs="?",
        const="all",
        metavar="SEED",
        help="write recordings/<variant>.rrd: every seed, their mean and 95 %% band (or only SEED)",
    )
    p.add_argument("--quiet", "-q", action="store_true", help="print only errors")
    p.add_argument(
        "--blocks",
        action="append",
        default=[],
        metavar="MODULE",
        help="import block types from this Python module (repeatable)",
    )
    return p


def _check_args(args) -> None:
    from ..errors import DiagramError

    if args.workers is not None and args.workers < 1:
        raise DiagramError(
            f"--workers {args.workers}: need at least 1", file="<command line>", suggestion="e.g. --workers 2"
        )
    if args.chunk is not None and args.chunk < 1:
        raise DiagramError(
            f"--chunk {args.chunk}: need at least 1 seed per chunk",
            file="<command line>",
            suggestion="e.g. --chunk 20",
        )
    for name in ("t_end", "dt"):
        v = getattr(args, name)
        if v is not None and not v > 0:
            raise DiagramError(
                f"--{name.replace('_', '-')} {v}: must be positive",
                file="<command line>",
                suggestion="give a time in s",
            )


def run_study(
    study_file: str | Path,
    out: str | Path | None = None,
    *,
    seeds: str | None = None,
    train: bool = False,
    workers: int = 1,
    scheduler: str | None = None,
    resume: bool = False,
    chunk: int | None = None,
    t_end: float | None = None,
    dt: float | None = None,
    plots: bool = True,
    plugins: tuple[str, ...] = (),
    log=None,
    threads: int | None = None,
    record: str | int | bool | None = None,
) -> dict:
    """Run a study and write its outputs; return ``{"data", "table", "files", "wall"}``.

    ``record``: True / ``"all"`` (every seed) or a seed: one rerun recording per variant."""
    from .execute import ChunkStore, run_tasks
    from .plan import make_plan
    from .spec import load_study, parse_seed_range
    from .summary import assemble, format_table, table_data, write_plots

    t0 = time.perf_counter()
    study = load_study(study_file)
    seed_list = study.seeds("train" if train else "test", parse_seed_range(seeds) if seeds else None)
    plan = make_plan(
        study, seed_list, t_end=t_end, dt=dt, chunk=chunk, plugins=tuple(plugins), threads=threads
    )
    from .record import parse_record, record_study

    which = parse_record(record, seed_list)
    out_dir = Path(out) if out else Path("out") / study.name
    out_dir.mkdir(parents=True, exist_ok=True)
    if log:
        n_runs = len(seed_list) * len(study.variants)
        log(
            f"{study.name}: {len(study.variants)} variants x {len(seed_list)} seeds = {n_runs} runs "
            f"in {len(plan.tasks)} chunks, "
            + (f"on {scheduler}" if scheduler else f"{workers} worker(s)")
            + (f", {plan.threads} threads per batch" if plan.threads > 1 else "")
        )
        for note in plan.notes:
            log(note)
    results = run_tasks(
        plan.tasks, ChunkStore(out_dir), workers=workers, scheduler=scheduler, resume=resume, log=log
    )
    data = assemble(plan, results)
    tab = table_data(data, study.spec.reference)
    table = format_table(data, tab)
    files = [out_dir / "study.json", out_dir / "table.txt", out_dir / "table.json"]
    files[0].write_text(json.dumps(data, indent=1, allow_nan=False))
    files[1].write_text(table + "\n")
    files[2].write_text(json.dumps(tab, indent=1, allow_nan=False))
    if which is not False:
        files += record_study(plan, out_dir, which, data, log)
    if plots:
        try:
            files += write_plots(plan, data, out_dir)
        except Exception as e:  # noqa: BLE001 - a plot never loses the numbers
            if log:
                log(f"  plots not written: {type(e).__name__}: {e}")
    return {"data": data, "table": table, "files": files, "wall": time.perf_counter() - t0}


def run_subcommand(args) -> int:
    """``blockrun study ...``; DiagramError (exit 2) and BlockrunError propagate to the caller."""
    _check_args(args)
    from ..backends import parse_threads

    threads = parse_threads(args.threads)

    def log(msg: str) -> None:
        if not args.quiet:
            print(msg, file=sys.stderr, flush=True)

    from ..block import load_plugins

    load_plugins(args.blocks or [])
    out = run_study(
        args.study,
        args.out,
        seeds=args.seeds,
        train=args.train,
        workers=args.workers or 1,
        scheduler=args.scheduler,
        resume=args.resume,
        chunk=args.chunk,
        t_end=args.t_end,
        dt=args.dt,
        plots=not args.no_plots,
        plugins=tuple(args.blocks or []),
        log=log,
        threads=threads,
        record=args.record,
    )
    if not args.quiet:
        print(out["table"])
        for f in out["files"]:
            print(f"  {f}")
        print(f"  wall {out['wall']:.1f} s")
    return 0
