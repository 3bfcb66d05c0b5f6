"""``blockrun study STUDY.yaml``: every variant on every seed, as batches; study.json, table, plots.

    blockrun study STUDY.yaml [--out DIR] [--seeds A:B] [--train]
                              [--workers N [--force-workers] | --scheduler ADDRESS | --scheduler-file FILE]
                              [--scheduler-timeout S] [--threads N] [--resume] [--chunk K] [--t-end T]
                              [--dt H] [--no-plots] [--quiet]

The output folder is the run's (:mod:`runner.outdir`): ``out/<name>`` (``name:`` a plain word) or
``--out``; checked before any simulation (a file, read-only, full, not creatable: one line, exit
2), locked for the whole study (a second study into it is refused, naming the first), and
``study.json``, ``table.txt``, ``table.json`` and ``front.png`` are staged and committed at once
with ``manifest.json``: a study that fails, is interrupted or meets a full disk leaves the
previous study's files whole. The chunks live in ``chunks/`` (see :mod:`.execute`).

Exit codes: 0 ok (also when some variants failed on some seeds: study.json marks them), 1 a
chunk could not be computed, a file could not be written, or the run was interrupted, 2 bad input.
"""

from __future__ import annotations

import argparse
import os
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
    g.add_argument(
        "--workers",
        type=int,
        default=1,
        metavar="N",
        help="local worker processes (default 1; at most the usable cores unless --force-workers)",
    )
    g.add_argument(
        "--scheduler", metavar="ADDRESS", help="a Dask distributed scheduler, e.g. tcp://127.0.0.1:8786"
    )
    g.add_argument(
        "--scheduler-file", metavar="FILE", help="the JSON file a Dask scheduler wrote (dask-jobqueue, SLURM)"
    )
    p.add_argument(
        "--scheduler-timeout",
        type=float,
        default=None,
        metavar="S",
        help="seconds to reach the Dask scheduler before giving up (default 10)",
    )
    p.add_argument("--force-workers", action="store_true", help="allow more --workers than the usable cores")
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
        help="write record_<variant>.rrd: every seed, their mean and 95 %% band (or only SEED)",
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
    timeout = getattr(args, "scheduler_timeout", None)
    if timeout is not None and not (timeout > 0 and timeout < 1e6):
        raise DiagramError(
            f"--scheduler-timeout {timeout}: must be a positive number of seconds",
            file="<command line>",
            suggestion="e.g. --scheduler-timeout 30",
        )
    for name in ("t_end", "dt"):
        v = getattr(args, name)
        if v is not None and not v > 0:
            raise DiagramError(
                f"--{name.replace('_', '-')} {v}: must be positive",
                file="<command line>",
                suggestion="give a time in s",
            )


def check_study_name(study, what: str = "the study name") -> str:
    """The study's ``name:`` if it is a plain word (it names ``out/<name>``); else DiagramError."""
    from ..errors import DiagramError
    from ..outdir import check_name

    try:
        return check_name(study.name, what)
    except ValueError as e:
        raise DiagramError(
            str(e),
            file=study.file,
            path="name",
            line=study.lines.line(("name",)) if study.lines is not None else None,
            suggestion="use a plain word, e.g. name: tradeoff_fig9 (the folder is out/<name>, or --out)",
        ) from None


def cap_workers(workers: int, force: bool = False, log=None) -> int:
    """``workers``, at most the usable cores (with a note) unless ``force``."""
    from ..posix import usable_cores

    n = usable_cores()
    if workers > n and not force:
        if log:
            log(
                f"note: --workers {workers} capped at {n}, the usable cores (--force-workers to use {workers})"
            )
        return n
    return workers


def run_study(
    study_file: str | Path,
    out: str | Path | None = None,
    *,
    seeds: str | None = None,
    train: bool = False,
    workers: int = 1,
    scheduler: str | None = None,
    scheduler_file: str | None = None,
    scheduler_timeout: float | None = None,
    force_workers: bool = False,
    resume: bool = False,
    chunk: int | None = None,
    t_end: float | None = None,
    dt: float | None = None,
    plots: bool = True,
    plugins: tuple[str, ...] = (),
    log=None,
    threads: int | None = None,
    command: list[str] | None = None,
    record: str | int | bool | None = None,
) -> dict:
    """Run a study and write its outputs; return ``{"data", "table", "files", "wall"}``.

    Raises DiagramError (exit 2) for bad input or an unusable output folder (before any
    simulation), StudyRunError (exit 1) for a chunk that failed or a file that could not be
    written (the previous study's files are then as they were). ``record``: True / ``"all"``
    (every seed) or a seed: one rerun recording per variant, ``record_<variant>.rrd``.
    """
    from .. import __version__
    from ..outdir import OutputFolder, os_error_message, resolve_out_dir
    from .execute import DASK_TIMEOUT, ChunkStore, StudyRunError, run_tasks
    from .plan import make_plan
    from .spec import load_study, parse_seed_range
    from .summary import assemble, format_table, table_data

    t0 = time.perf_counter()
    study = load_study(study_file)
    check_study_name(study)
    seed_list = study.seeds("train" if train else "test", parse_seed_range(seeds) if seeds else None)
    plan = make_plan(
        study, seed_list, t_end=t_end, dt=dt, chunk=chunk, plugins=tuple(plugins), threads=threads
    )
    from .record import parse_record

    which = parse_record(record, seed_list)
    out_dir = resolve_out_dir("out", study.name, out)
    if not (scheduler or scheduler_file):
        workers = cap_workers(workers, force_workers, log)
    owner = {"study": study.name, "file": str(Path(study_file).resolve())}
    with OutputFolder(
        out_dir, command=list(command or sys.argv), seed=seed_list, version=__version__
    ) as folder:
        if log:
            n_runs = len(seed_list) * len(study.variants)
            where = scheduler or (f"the scheduler of {scheduler_file}" if scheduler_file else None)
            log(
                f"{study.name}: {len(study.variants)} variants x {len(seed_list)} seeds = {n_runs} runs "
                f"in {len(plan.tasks)} chunks, "
                + (f"on {where}" if where else f"{workers} worker(s)")
                + (f", {plan.threads} threads per batch" if plan.threads > 1 else "")
            )
            for note in plan.notes:
                log(note)
        try:
            results = run_tasks(
                plan.tasks,
                ChunkStore(out_dir, owner),
                workers=workers,
                scheduler=scheduler,
                scheduler_file=scheduler_file,
                scheduler_timeout=scheduler_timeout or DASK_TIMEOUT,
                resume=resume,
                log=log,
            )
            data = assemble(plan, results)
            tab = table_data(data, study.spec.reference)
            table = format_table(data, tab)
            folder.write_json("study.json", data)
            folder.write_text("table.txt", table + "\n")
            folder.write_json("table.json", tab)
            if which is not False:
                _stage_recordings(folder, plan, which, data, log)
            if plots:
                _stage_plots(folder, plan, data, log)
            folder.commit(status="ok", study=str(study_file))
        except OSError as e:
            raise StudyRunError(f"not written: {os_error_message(e, out_dir)}") from None
    files = [out_dir / n for n in folder.manifest["files"]]
    return {"data": data, "table": table, "files": files, "wall": time.perf_counter() - t0}


def _stage_recordings(folder, plan, which, data, log) -> None:
    """``record_<variant>.rrd`` (study.record.record_study) written in a private folder, then staged."""
    import shutil

    from ..cli import _staging
    from .record import record_study

    staging = _staging(folder)
    try:
        for p in record_study(plan, staging, which, data, log):
            name = f"record_{p.stem}.rrd"
            os.replace(p, folder.reserve(name))
            folder.done(name)
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def _stage_plots(folder, plan, data, log) -> None:
    """front.png (summary.write_plots) drawn in a private folder, then staged in ``folder``."""
    import shutil

    from ..cli import _adopt, _staging
    from .summary import write_plots

    staging = _staging(folder)
    try:
        try:
            write_plots(plan, data, staging)
        except Exception as e:  # noqa: BLE001 - a plot never loses the numbers
            if log:
                log(f"  plots not written: {type(e).__name__}: {e}")
            return
        for name in _adopt(folder, staging):
            if log:
                log(f"  {name} not written: a folder is in the way in {folder.path}")
    finally:
        shutil.rmtree(staging, ignore_errors=True)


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
        scheduler_file=args.scheduler_file,
        scheduler_timeout=args.scheduler_timeout,
        force_workers=args.force_workers,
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
