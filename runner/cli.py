"""The ``blockrun`` command.

    blockrun DIAGRAM.yaml [--out DIR] [--set block.param=value ...] [--t-end T] [--dt H] [--seed S]
    blockrun validate DIAGRAM.yaml
    blockrun blocks [--json]
    blockrun graph DIAGRAM.yaml [--code]
    blockrun solvers

Exit codes: 0 ok, 1 simulation failure (divergence, interruption), 2 bad input.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import shutil
import sys
import time
from pathlib import Path
from typing import Any, Callable

from . import __version__
from .errors import BlockrunError, DiagramError

# Importing this module is cheap (no numpy, pydantic, yaml): the console script's start-up runs
# inside entry(), with the cyclic garbage collector paused (see entry), and each command imports
# what it needs. bench/startup.py measures the start-up; tests/test_startup.py keeps the heavy
# modules out of it.


def printable(text) -> str:
    """:func:`runner.yamlio.printable` (imported when an error is printed)."""
    from .yamlio import printable as _printable

    return _printable(text)


def seed_arg(text: str) -> int:
    """``--seed``'s type: :func:`runner.strict.seed_arg` (its messages, its name in argparse's)."""
    from .strict import seed_arg as _seed_arg

    return _seed_arg(text)


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--blocks",
        action="append",
        default=[],
        metavar="MODULE",
        help="import block types from this Python module (repeatable)",
    )


def _diagram_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("diagram", help="the diagram YAML file")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="BLOCK.PARAM=VALUE",
        help="override a parameter (dotted into subsystems: ctrl.eso.w=2.5, or a subsystem's own: ctrl.b0=0.028)",
    )
    p.add_argument("--t-end", type=float, help="end time [s]")
    p.add_argument("--dt", type=float, help="step [s]")
    p.add_argument("--seed", type=seed_arg, help="seed of the random blocks, in [0, 2^63)")
    p.add_argument(
        "--max-input",
        type=float,
        metavar="MB",
        help="largest diagram or subsystem file read, in MiB (default 16; the YAML node limit scales with it)",
    )


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The command line; ``only``: with just that subcommand (the others' modules stay unimported).

    ``main`` builds the whole parser for ``--help`` and anything it cannot tell apart, and only
    the command's own parser when the first word names it (a run imports no ``draw``, ``study``,
    ``view``, ``linearize``).
    """
    ap = argparse.ArgumentParser(prog="blockrun", description="Run block diagrams written in YAML.")
    ap.add_argument("--version", action="version", version=f"blockrun {__version__}")
    sub = ap.add_subparsers(dest="cmd")
    for name in SUBCOMMANDS:
        if only is None or name == only:
            COMMANDS[name][0](ap, sub)
    return ap


def _add_run(ap, sub) -> None:
    r = sub.add_parser("run", help="run a diagram (the default command)")
    ap.set_defaults(_run_parser=r)
    _diagram_args(r)
    _common(r)
    r.add_argument("--out", help="output folder (default out/<name>/)")
    g = r.add_mutually_exclusive_group()
    g.add_argument("--no-rerun", action="store_true", help="do not write a rerun recording")
    g.add_argument("--spawn", action="store_true", help="also open the native rerun viewer")
    g.add_argument("--serve", action="store_true", help="also serve the web viewer on 127.0.0.1")
    r.add_argument("--no-plots", action="store_true", help="do not write PNG plots")
    r.add_argument(
        "--no-limits",
        action="store_true",
        help="run through the signal bounds (travel_limit, pressures, limits:) instead of stopping",
    )
    r.add_argument(
        "--backend",
        choices=("python", "numba", "auto"),
        help="loop backend: numba (compiled), python, or auto (numba where every block compiles; default)",
    )
    r.add_argument(
        "--threads",
        metavar="N",
        help="threads a batch runs on under the numba backend (default: sim.threads, else 1); "
        "the numbers do not depend on it",
    )
    r.add_argument("--quiet", "-q", action="store_true", help="print only errors")


def _add_validate(ap, sub) -> None:
    v = sub.add_parser("validate", help="load and check a diagram without running it")
    _diagram_args(v)
    _common(v)


def _add_blocks(ap, sub) -> None:
    b = sub.add_parser(
        "blocks",
        help="list every block type with ports, units and parameters (defaults are the block's own; "
        "where the tuned preset diagrams/subsystems/adaptive_adrc.yaml differs, e.g. ESO w and the "
        "envelope threshold, its value is shown as 'tuned preset: X')",
    )
    b.add_argument(
        "file",
        nargs="?",
        help="a subsystem file: print its inputs and outputs (units, widths) and its own parameters",
    )
    b.add_argument("--json", action="store_true", help="machine-readable output")
    b.add_argument("--markdown", action="store_true", help="the block reference (docs/blocks.md)")
    _common(b)


def _add_graph(ap, sub) -> None:
    gr = sub.add_parser("graph", help="print the execution order and the state layout")
    _diagram_args(gr)
    _common(gr)
    gr.add_argument(
        "--code",
        action="store_true",
        help="also print the generated step loop (the whole output is then a Python module)",
    )


def _add_solvers(ap, sub) -> None:
    sub.add_parser("solvers", help="list the integrators")


def _add_schema(ap, sub) -> None:
    from . import schema  # editor help and pictures (issue 12)

    schema.add_subcommand(sub)


def _add_draw(ap, sub) -> None:
    from . import draw

    draw.add_subcommand(sub)


def _add_study(ap, sub) -> None:
    from .study.cli import add_subcommand as add_study

    add_study(sub)


def _add_view(ap, sub) -> None:
    from . import view

    vw = sub.add_parser(
        "view", help="open an existing recording (.rrd) in the rerun viewer, every server on 127.0.0.1"
    )
    view.add_arguments(vw)


def _add_tune(ap, sub) -> None:
    from .study.tune import add_subcommand as add_tune

    add_tune(sub)


def _add_linearize(ap, sub) -> None:
    from .linearize import add_subcommand as add_linearize

    add_linearize(sub)


def _parse_sets(items: list[str]) -> dict[str, Any]:
    from .strict import parse_set

    return dict(parse_set(it) for it in items)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] not in SUBCOMMANDS and not argv[0].startswith("-"):
        argv.insert(0, "run")
    elif argv and argv[0].startswith("-") and argv[0] not in ("-h", "--help", "--version"):
        argv.insert(0, "run")
    ap = build_parser(only=argv[0] if argv and argv[0] in SUBCOMMANDS else None)
    if argv and argv[0] in ("-h", "--help"):  # the top-level help shows the run's options too
        run_parser = ap.get_default("_run_parser")
        print(ap.format_help())
        print("blockrun DIAGRAM.yaml runs it (the default command 'run'):\n")
        print(run_parser.format_help())
        return 0
    args = ap.parse_args(argv)
    if args.cmd is None:
        ap.print_help()
        return 2
    try:
        from .block import load_plugins

        try:
            load_plugins(getattr(args, "blocks", []) or [])
        except ImportError as e:
            raise DiagramError(
                f"cannot import block module: {e}",
                file="<command line>",
                suggestion="check --blocks and that the module is on PYTHONPATH",
            ) from None
        if args.cmd != "run":  # a run resumes it before its loop (see _run_into)
            resume_gc()
        return COMMANDS[args.cmd][1](args)
    except DiagramError as e:
        print(f"error: {printable(e)}", file=sys.stderr)
        return 2
    except BlockrunError as e:
        print(f"error: {printable(e)}", file=sys.stderr)
        return e.exit_code
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 1
    finally:
        resume_gc()


_gc_paused = False
"""True while :func:`entry` holds the cyclic garbage collector (the start-up of one command)."""

_console = False
"""True in the console script (:func:`entry`): only it pauses the collector."""


def pause_gc() -> None:
    """Hold the cyclic garbage collector during the start-up (imports, loading, compiling).

    The start-up allocates some 150 000 objects that all live on, and the collector would walk
    them over and over as they accumulate (about 40 ms of a cached fig9 start on this project's
    machine). Only :func:`entry`, the console script, pauses it: ``main`` called in-process
    (tests, other programs) leaves the collector alone.
    """
    global _gc_paused
    if gc.isenabled():
        gc.disable()
        _gc_paused = True


def pause_gc_after_loop() -> None:
    """In the console script, hold the collector again once the loop is over, to the exit.

    What a run does after its loop is bounded (the recording's last rows, ``results.npz``, the
    PNGs, the output folder's commit) and imports much (rerun, pyarrow, matplotlib: several
    hundred thousand objects that live to the end), which the collector would walk several
    times over (0.1-0.3 s of CPU on a cached fig9 run); the few cycles it would free (a closed
    figure) go with the process. :func:`resume_gc` at the end of :func:`main` then freezes
    everything, so that the interpreter's own collections at its exit do not walk it either.
    A no-op outside :func:`entry`.
    """
    if _console:
        pause_gc()


def resume_gc() -> None:
    """Undo :func:`pause_gc` (no-op otherwise): what the start-up made is moved out of the
    collector's way (``gc.freeze``: it lives until the end anyway), and collection goes on."""
    global _gc_paused
    if _gc_paused:
        _gc_paused = False
        gc.freeze()
        gc.enable()


def _load(args):
    from .diagram import load
    from .diagram.source import InputLimits

    return load(
        Path(args.diagram),
        sets=_parse_sets(args.set),
        t_end=args.t_end,
        dt=args.dt,
        seed=args.seed,
        label=args.diagram,
        limits=InputLimits.from_mib(args.max_input),
    )


def cmd_validate(args) -> int:
    system = _load(args)
    n_states = sum(len(b.states) + len(b.discrete_states) for b in system.blocks.values())
    print(
        f"{args.diagram}: ok ({len(system.blocks)} blocks, {len(system.connections)} connections, "
        f"{n_states} states, batch {system.batch})"
    )
    return 0


def cmd_solvers(args) -> int:
    from .solvers import solvers

    for name, tab in solvers().items():
        print(f"{name:8s} order {tab.order}, {tab.stages} stage(s): {tab.description}")
    return 0


def _run_schema(args) -> int:
    from .schema import run_subcommand

    return run_subcommand(args)


def _run_view(args) -> int:
    from .view import cmd_view

    return cmd_view(args)


def _run_draw(args) -> int:
    from .draw import run_subcommand

    return run_subcommand(args)


TUNED_PRESET = "diagrams/subsystems/adaptive_adrc.yaml"


def _tuned_preset() -> dict[str, dict[str, Any]]:
    """``{block type: {param: value}}`` the tuned ADRC preset sets (``{}`` outside the repository)."""
    from .yamlio import parse

    path = Path(__file__).resolve().parents[1] / TUNED_PRESET
    try:
        data = parse(path.read_text(encoding="utf-8"), str(path)).data
    except (OSError, DiagramError):
        return {}
    from .diagram.declared import reference_name

    own = {k: v.get("default") for k, v in ((data or {}).get("params") or {}).items() if isinstance(v, dict)}
    out: dict[str, dict[str, Any]] = {}
    for b in (data or {}).get("blocks", {}).values():
        if isinstance(b, dict) and isinstance(b.get("params"), dict):
            resolved = {
                k: own.get(reference_name(v), v) if reference_name(v) else v for k, v in b["params"].items()
            }
            out.setdefault(b.get("type"), {}).update(resolved)
    return out


def _print_interface(args) -> int:
    """``blockrun blocks FILE``: a subsystem's ports and parameters (exit 2 if it does not load)."""
    from .diagram.declared import bounds_text
    from .diagram.interface import interface

    itf = interface(args.file)
    if args.json:
        print(json.dumps(itf, indent=2, default=str))
        return 0
    print(f"{itf['name']} ({itf['file']}): {itf['description']}")
    for kind in ("inputs", "outputs"):
        print(f"  {kind}:")
        for q in itf[kind] or []:
            unit = f" [{q['unit']}]" if q["unit"] else ""
            width = f" x{q['width']}" if q["width"] > 1 else ""
            print(f"    {q['name']}{unit}{width}  -> {', '.join(q['reaches'])}")
    print("  params:" if itf["params"] else "  params: (none)")
    for d in itf["params"]:
        unit = f" [{d['unit']}]" if d["unit"] and d["unit"] != "-" else ""
        bounds = f" in {bounds_text(d['bounds'])}" if d["bounds"] is not None else ""
        print(f"    {d['name']}{unit} = {d['default']!r}{bounds}  {d['description']}")
        print(f"        sets {', '.join(d['drives'])}")
    return 0


def cmd_blocks(args) -> int:
    from .block import registry

    if args.markdown:
        from .blockdoc import run_subcommand

        return run_subcommand(args)
    if args.file:
        return _print_interface(args)

    desc = [cls.describe() for cls in registry().values()]
    if args.json:
        from .jsonutil import strict_dumps

        print(strict_dumps(desc, indent=2))  # a default of -inf (a limit) is the string "-inf"
        return 0
    tuned = _tuned_preset()
    if tuned:
        print(
            f"# defaults are each block's own; 'tuned preset: X' marks where {TUNED_PRESET} "
            "(the tuned ADRC of the figures) sets another value\n"
        )
    for d in desc:
        print(f"{d['type']}: {d['summary']}")
        fmt = lambda ps: (
            ", ".join(  # noqa: E731
                f"{p['name']}"
                + (f"[{p['unit']}]" if p["unit"] else "")
                + (f"x{p['width']}" if p["width"] > 1 else "")
                for p in ps
            )
            or "-"
        )
        print(f"    in:  {fmt(d['inputs'])}")
        print(f"    out: {fmt(d['outputs'])}")
        if d["states"] or d["discrete_states"]:
            print(f"    states: {', '.join(d['states'] + d['discrete_states'])}")
        for p in d["params"]:
            dflt = "required" if p["required"] else f"= {p['default']!r}"
            unit = f" [{p['unit']}]" if p["unit"] and p["unit"] != "-" else ""
            desc_ = f"  {p['description']}" if p["description"] else ""
            mark = " (structural)" if p.get("structural") else ""
            t = tuned.get(d["type"], {})
            if p["name"] in t and p["name"] != "seed" and t[p["name"]] != p["default"]:
                mark += f" (tuned preset: {t[p['name']]!r})"
            print(f"    {p['name']}{unit} {dflt}{mark}{desc_}")
    return 0


def _graph_tables(system, comp) -> list[str]:
    """The order table (one line per evaluation unit, numbered as the generated code's calls) and
    the state layout."""
    lines = [f"{system.name}: execution order (one line per evaluation unit; [ft: ...] = direct inputs)"]
    for i, u in enumerate(comp.units):
        ft = f"  [ft: {', '.join(sorted(u.feedthrough))}]" if u.feedthrough else ""
        lines.append(
            f"  {i:3d}  {u.block}.{{{', '.join(u.outputs)}}}{ft}  ({system.blocks[u.block].type_name})"
        )
    lines.append("state layout:")
    if not comp.layout:
        lines.append("  (no states)")
    for i, (blk, s, kind) in enumerate(comp.layout):
        lines.append(f"  {i:3d}  {blk}.{s}  ({kind})")
    if system.n_groups > 1:
        lines.append(
            f"structural group 0 of {system.n_groups} shown (variants "
            f"{', '.join(map(str, system.groups[0].variants))})"
        )
    return lines


def cmd_graph(args) -> int:
    from .engine import compile_system

    system = _load(args)
    comp = compile_system(system)
    tables = _graph_tables(system, comp)
    if not args.code:
        print("\n".join(tables))
        return 0
    # with the code, the whole output is one valid Python module: the tables become comments
    print("\n".join(f"# {ln}" for ln in tables))
    print("#")
    print(comp.source, end="")
    return 0


class _Progress:
    """A one-line progress bar on stderr for runs longer than a couple of seconds."""

    def __init__(self, enabled: bool, compiling: tuple[str, float] | None = None):
        self.enabled, self.t0, self.shown = enabled, time.perf_counter(), False
        self.compiling = compiling  # (key, since): the numba loop compiles in the background

    def label(self) -> str:
        """Which loop runs; while the compiled one is being built apart, for how long it has been."""
        if self.compiling is None:
            return ""
        from .backends.background import compiling_since

        since = compiling_since(self.compiling[0])
        if since is None:
            return "  python loop (numba loop compiled for the next run)"
        return f"  python loop (numba compiling for {time.time() - since:.0f} s)"

    def __call__(self, k: int, n: int) -> None:
        if not self.enabled:
            return
        el = time.perf_counter() - self.t0
        if el < 2.0 and not self.shown:
            return
        self.shown = True
        frac = k / max(n, 1)
        eta = el / frac - el if frac > 0 else 0.0
        bar = "#" * int(30 * frac)
        sys.stderr.write(
            f"\r  [{bar:<30s}] {100 * frac:5.1f}%  {el:5.1f} s, {eta:5.1f} s left{self.label()}\033[K"
        )
        sys.stderr.flush()

    def done(self) -> None:
        if self.shown:
            sys.stderr.write("\n")


STAGING = ".blockrun-staging-"
"""Prefix of the private folder (inside the output folder) a run writes before its commit."""


def _need_bytes(system, comp) -> int:
    """The recorded arrays' size: what results.npz (and about as much the .rrd) will take."""
    import numpy as np

    rows = comp.N // comp.L + 1
    width = sum(int(np.prod(r.shape)) if r.shape else 1 for r in comp.records)
    return int(rows * width * system.batch * 8)


def _staging(out) -> Path:
    """A fresh private folder in the output folder; earlier ones (a killed run's) are removed."""
    for p in out.path.glob(f"{STAGING}*"):
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p, ignore_errors=True)
    staging = out.path / f"{STAGING}{os.getpid()}-{os.urandom(4).hex()}"
    staging.mkdir()
    return staging


def _adopt(out, staging: Path) -> list[str]:
    """Every file the run and its reports wrote in ``staging`` becomes a staged file of ``out``.

    Returns the names not taken, each because a folder is in the way of its final name.
    """
    blocked = []
    for p in sorted(staging.iterdir()):
        if not p.is_file() or p.is_symlink():
            continue
        final = out.path / p.name
        if final.is_dir() and not final.is_symlink():
            blocked.append(p.name)
            continue
        os.replace(p, out.reserve(p.name))
        out.done(p.name)
    return blocked


def cmd_run(args) -> int:
    from .backends import compile_with, parse_threads
    from .outdir import OutputFolder, resolve_out_dir

    threads = parse_threads(args.threads)
    system = _load(args)
    folder = resolve_out_dir("out", system.name, args.out)
    recipe = {  # how a background compile loads the same structure (runner.backends.background)
        "source": str(Path(args.diagram).resolve()),
        "sets": dict(system.sets),
        "t_end": args.t_end,
        "dt": args.dt,
        "plugins": list(args.blocks or []),
    }
    comp = compile_with(system, args.backend, threads=threads, background=recipe)
    with OutputFolder(
        folder,
        command=sys.argv,
        overrides=system.sets,
        seed=system.variant_seeds if system.batch > 1 else system.sim.seed,
        version=__version__,
        need_bytes=_need_bytes(system, comp),
    ) as out:
        staging = _staging(out)
        try:
            done = _run_into(args, system, comp, out, staging)
        finally:
            shutil.rmtree(staging, ignore_errors=True)
    if done is None:
        return 1
    res, recorder, text = done
    if text is not None:
        print(text)
    if recorder is not None and hasattr(recorder, "wait"):
        recorder.wait()
    if res.status != "ok":
        print(f"error: {printable(res.message)}", file=sys.stderr)
        return 1
    return 0


def _run_into(args, system, comp, out, staging: Path):
    """Run, save and report into ``staging``, then commit ``out``: (res, recorder, summary) or None."""
    from .engine import install_sigint, run
    from .outdir import os_error_message

    recorder, rec_error = None, None
    if not args.no_rerun:
        try:
            from .recording import make_recorder

            mode = "spawn" if args.spawn else ("serve" if args.serve else "file")
            recorder = make_recorder(system, staging, mode=mode, background=True, shown_dir=out.path)
        except Exception as e:  # a recording that cannot be set up costs nothing else
            rec_error = f"{type(e).__name__}: {e}"
            recorder = None
    install_sigint()
    prog = _Progress(
        enabled=sys.stderr.isatty() and not args.quiet, compiling=getattr(comp, "compiling", None)
    )
    resume_gc()  # the start-up is over
    res = run(comp, recorder=recorder, progress=prog, limits=not args.no_limits)
    pause_gc_after_loop()  # bounded work from here to the exit
    prog.done()
    res.meta["diagram_file"] = args.diagram
    res.meta["overrides"] = dict(system.sets)
    res.meta["sim"] = system.sim.model_dump(mode="json")  # dt, t_end, solver, seed: for blockrun compare
    res.meta["units"] = _units(system, comp)
    try:
        disk = getattr(recorder, "disk_error", None)
        if disk is not None:  # the recording's device filled up: the run's files cannot all be saved
            raise disk
        res.save(staging)
        from .report import after_run  # the signal table and views PNG, and the registered reports

        table, extras = after_run(system, res, staging, staging / "results.npz", plots=not args.no_plots)
        blocked = _adopt(out, staging)
        rec_name = getattr(getattr(recorder, "path", None), "name", None)
        for name in blocked:
            why = f"cannot write {out.path / name}: Is a directory (a folder is where the file should go)"
            if name == rec_name:
                rec_error = rec_error or why
            else:
                extras.append(f"{name} not written: {why}")
        if recorder is not None:
            rec_error = rec_error or getattr(recorder, "error", None)
            if getattr(recorder, "path", None) and not rec_error:
                extras.insert(0, f"recording: {recorder.path}")
            if getattr(recorder, "address", None):
                extras.append(f"web viewer: {recorder.address}")
        if rec_error:
            extras.append(f"recording not written: {rec_error}")
        out.commit(status=res.status, diagram=args.diagram, message=res.message)
    except OSError as e:
        print(f"error: {os_error_message(e, out.path)}", file=sys.stderr)
        return None
    moved = (out.manifest or {}).get("moved_aside") or []
    if moved:
        extras.append(f"files of an earlier run moved to {out.path / 'earlier-run'}: {', '.join(moved)}")
    if args.quiet:
        return res, recorder, None
    text = summary(system, comp, res, out.path / "results.npz", extras, table)
    return res, recorder, text.replace(str(staging), str(out.path))


def _short(v) -> str:
    """A sweep value for the variants table: floats to 6 significant digits."""
    return f"{v:.6g}" if isinstance(v, float) else repr(v)


def _batch_path_lines(res) -> list[str]:
    """How a batch ran under the Python backend when not as one array loop (``meta["batch_path"]``)."""
    from .engine import SCALAR_LOOPS_UP_TO as n

    path = res.meta.get("batch_path")
    if res.batch == 1 or path not in ("scalar", "mixed"):
        return []
    if path == "scalar":
        return [
            f"  its {res.batch} scenarios ran one after the other on floats (cheaper than arrays up to {n})"
        ]
    return [
        f"  structural groups of up to {n} scenarios ran scenario by scenario on floats, larger ones on arrays"
    ]


def summary(system, comp, res, npz, extras, table: str) -> str:
    """The one-screen summary: the run line, the variants, the report's table, the files."""
    lines = []
    steps = max(res.n_steps, 1)
    us = 1e6 * res.wall_time / steps
    lines.append(
        f"{system.name}: {res.status}  t_end {system.sim.t_end:g} s, dt {system.sim.dt:g} s, "
        f"{system.sim.solver}, {comp.N} steps, batch {res.batch}, seed {system.sim.seed}"
    )
    if system.n_groups > 1:
        lines.append(
            f"  {system.n_groups} structural groups ran, each its own compiled batch "
            "(a sweep over parameters that set the structure or the code path)"
        )
    lines.extend(_batch_path_lines(res))
    st = res.meta.get("solver_stats")
    if st:  # the substeps' work (runner.engine.substeps), summed over the scenarios
        lines.append(
            f"  solver: {st['steps']} steps taken, {st['rejected']} rejected, {st['evaluations']} function "
            f"evaluations, {st['events']} events"
        )
    if res.status == "ok":
        lines.append(f"  wall {res.wall_time:.3f} s ({us:.2f} us/step), {len(res.signals)} signals recorded")
    else:  # the loop checks by chunks, past the stop: wall / steps would be no time per step
        stop = res.stop_time
        at = (
            f"step {round(stop / system.sim.dt)} of {comp.N}"
            if stop is not None
            else f"{comp.N} steps planned"
        )
        lines.append(f"  wall {res.wall_time:.3f} s, stopped at {at}, {len(res.signals)} signals recorded")
    from .backends import backend_note

    note = backend_note(comp)
    if note:
        lines.append(f"  {note}")
    if res.status != "ok":
        lines.append(f"  {res.message}")
    if res.batch > 1 and system.variants and system.variants[0]:
        keys = list(system.variants[0])
        lines.append("  variants: " + ", ".join(keys))
        per = res.variant_status or [{}] * res.batch
        for i, v in enumerate(system.variants[:20]):
            st = per[i] if i < len(per) else {}
            stop = f"  [{st['status']} at t = {st['time']:.6g} s]" if st.get("status", "ok") != "ok" else ""
            lines.append(f"    {i:3d}  " + "  ".join(f"{k}={_short(v[k])}" for k in keys) + stop)
        if len(system.variants) > 20:
            lines.append(f"    ... {len(system.variants) - 20} more")
    lines.append(table)
    lines.append(f"  results: {npz}")
    lines.extend(f"  {e}" for e in extras)
    return "\n".join(lines)


def _run_study(args) -> int:
    from .study.cli import run_subcommand

    return run_subcommand(args)


def _run_tune(args) -> int:
    from .study.tune import run_subcommand

    return run_subcommand(args)


def _run_linearize(args) -> int:
    from .linearize import run_subcommand

    return run_subcommand(args)


def _add_compare(ap, sub) -> None:
    from .compare import add_subcommand as add_compare

    add_compare(sub)


def _run_compare(args) -> int:
    from .compare import run_subcommand

    return run_subcommand(args)


def _units(system, comp) -> dict:
    from .export import signal_units

    return signal_units(system, comp.records)


def _add_export(ap, sub) -> None:
    from .export import add_subcommand as add_export

    add_export(sub)


def _run_export(args) -> int:
    from .export import run_subcommand

    return run_subcommand(args)


COMMANDS: dict[str, tuple[Callable, Callable[[Any], int]]] = {
    # name: (add its parser to the subparsers, run it); the one table of subcommands, in the
    # order of the help. A command's module is imported by these functions only when it is used.
    "run": (_add_run, cmd_run),
    "validate": (_add_validate, cmd_validate),
    "blocks": (_add_blocks, cmd_blocks),
    "graph": (_add_graph, cmd_graph),
    "solvers": (_add_solvers, cmd_solvers),
    "schema": (_add_schema, _run_schema),
    "draw": (_add_draw, _run_draw),
    "study": (_add_study, _run_study),
    "view": (_add_view, _run_view),
    "tune": (_add_tune, _run_tune),
    "linearize": (_add_linearize, _run_linearize),
    "compare": (_add_compare, _run_compare),
    "export": (_add_export, _run_export),
}
SUBCOMMANDS = tuple(COMMANDS)


def entry() -> None:
    """The console script: :func:`main`, quiet when stdout's reader goes away (``| head``)."""
    from .pipes import guarded

    global _console
    _console = True
    pause_gc()
    sys.exit(guarded(main))


if __name__ == "__main__":  # pragma: no cover
    entry()
