"""Start-up: how long a cached ``blockrun DIAGRAM`` takes to reach its first step, and where it goes.

    python bench/startup.py                          # fig9, t_end 0.5, numba and python, 5 repeats
    python bench/startup.py --repeats 9 --backends numba
    python bench/startup.py --diagram diagrams/fig4.yaml --top 20

Every run is a fresh interpreter (``python bench/startup.py --child ...``), the same as the
``blockrun`` console script: the child imports :mod:`runner.cli` and calls ``entry()`` with
``DIAGRAM --t-end T --no-plots --out TMP --backend B`` (and ``--no-rerun`` for the runs without
the recording). One warm-up run per configuration comes first and is not counted (it fills the
numba cache if it is cold and the OS file cache); the figures are medians over ``--repeats``.

Nothing in blockrun is edited for this: the child wraps a few functions as their modules are
imported (a ``sys.meta_path`` finder that patches the module after it has run) and prints one
``@@startup EVENT TIME`` line to stderr at each event; Python's own ``-X importtime`` lines go to
the same stream, so every import is charged to the phase it happened in. The phases:

interpreter
    from spawning the process to the first line of the child (Python itself, ``site``)
cli import
    ``import runner.cli``
parse + plug-ins
    ``runner.cli.main`` up to the end of ``runner.block.load_plugins`` (the block libraries)
load/validate
    ``runner.cli._load``: YAML, flattening, parameters, connections, the graph
compile
    ``runner.backends.compile_with``: plan, emit, ``prepare``; under numba also importing
    numba and the generated module (``cache import``) and the zero-step call that loads the
    compiled loop from numba's cache (``cache load``)
recorder
    ``runner.recording.make_recorder`` (rerun's import, the recording's set-up)
to first step
    the rest, up to the first call of the compiled loop that runs steps (numba:
    ``numba_backend._call`` with ``k1 > 0``; python: the loop's ``chunk_fn``)

"first step" is the time from spawning to that call; "exit" the time until the process ended
(with t_end 0.5 mostly the run, saving and the summary); "CPU" the process's CPU time (every
thread), which depends less on the machine's load than the wall time. The configurations run
round robin, one run of each per repeat. ``imports`` is the time spent in
imports (``-X importtime``, top-level imports only, so nothing counts twice) inside each phase,
and the last table the import time per top-level package (sums of each module's own time).
``-X importtime`` itself adds a few ms; ``--no-importtime`` leaves it out (no import columns).
The children run with bytecode caching on (``$PYTHONDONTWRITEBYTECODE`` removed from their
environment, so the warm-up writes ``__pycache__``, ignored by git), as an installed blockrun
runs; ``--keep-env-bytecode`` keeps the variable, and every run then compiles blockrun's own
sources again (pip compiles site-packages at install, so those have their .pyc either way).
Modules imported with ``importlib.import_module`` (the block libraries from their entry points,
the generated loop module) are not seen by ``-X importtime``: their time shows in their phase
but not in its imports column.

The machine's load average is printed first: figures taken while other jobs run are slower,
the shares and the differences between configurations hold better.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MARK = "@@startup"

PHASES = (
    ("interpreter", "spawn", "child"),
    ("cli import", "child", "cli"),
    ("parse + plug-ins", "cli", "plugins_end"),
    ("load/validate", "plugins_end", "load_end"),
    ("compile", "load_end", "compile_end"),
    ("recorder", "compile_end", "recorder_end"),
    ("to first step", "recorder_end", "first_step"),
)
"""(label, from event, to event): consecutive, so the phases add up to the first step."""

SUB = (
    ("  cache import", "import_start", "import_end"),
    ("  cache load", "load0_start", "load0_end"),
)
"""Parts of the numba compile phase (events inside ``compile``)."""


# -- the child: one run, its events on stderr --------------------------------------------------


def _mark(event: str) -> None:
    sys.stderr.write(f"{MARK} {event} {time.time():.6f} {time.process_time():.6f}\n")
    sys.stderr.flush()


def _around(mod, name: str, start: str | None, end: str | None) -> None:
    """Replace ``mod.name`` by a wrapper marking ``start`` before and ``end`` after each call."""
    fn = getattr(mod, name)

    def wrapper(*a, **kw):
        if start:
            _mark(start)
        try:
            return fn(*a, **kw)
        finally:
            if end:
                _mark(end)

    setattr(mod, name, wrapper)


def _patch_numba_backend(mod) -> None:
    call, seen = mod._call, {"first": False}

    def _call(comp, k0, k1, *rest):
        if k1 == 0:
            _mark("load0_start")
            try:
                return call(comp, k0, k1, *rest)
            finally:
                _mark("load0_end")
        if not seen["first"]:
            seen["first"] = True
            _mark("first_step")
        return call(comp, k0, k1, *rest)

    mod._call = _call
    _around(mod, "_import", "import_start", "import_end")


def _patch_engine_compile(mod) -> None:
    group = mod._compile_group

    def _compile_group(*a, **kw):
        comp = group(*a, **kw)
        chunk, seen = comp.chunk_fn, {"first": False}

        def chunk_fn(k, k1, *rest):
            if k1 > k and not seen["first"]:
                seen["first"] = True
                _mark("first_step")
            return chunk(k, k1, *rest)

        comp.chunk_fn = chunk_fn
        return comp

    mod._compile_group = _compile_group


PATCHES = {
    "runner.cli": lambda m: _around(m, "_load", None, "load_end"),
    "runner.block": lambda m: _around(m, "load_plugins", None, "plugins_end"),
    "runner.backends": lambda m: _around(m, "compile_with", None, "compile_end"),
    "runner.recording": lambda m: _around(m, "make_recorder", None, "recorder_end"),
    "runner.backends.numba_backend": _patch_numba_backend,
    "runner.engine.compile": _patch_engine_compile,
}


class _PatchFinder:
    """Finds nothing itself: lets the other finders find ``PATCHES``' modules, then patches them."""

    def find_spec(self, name, path=None, target=None):
        if name not in PATCHES:
            return None
        for finder in sys.meta_path:
            if finder is self or not hasattr(finder, "find_spec"):
                continue
            spec = finder.find_spec(name, path, target)
            if spec is not None:
                break
        else:
            return None
        run = spec.loader.exec_module

        def exec_module(module, _run=run, _patch=PATCHES[name]):
            _run(module)
            _patch(module)

        spec.loader.exec_module = exec_module
        return spec


def child(argv: list[str]) -> int:
    _mark("child")
    sys.meta_path.insert(0, _PatchFinder())
    import runner.cli

    _mark("cli")
    sys.argv = ["blockrun", *argv]
    entry = getattr(runner.cli, "entry", None)
    if entry is None:  # pragma: no cover - an old checkout
        return runner.cli.main(argv)
    entry()  # what the console script calls: exits with main's code
    return 0


# -- the parent: spawn, parse, summarise -------------------------------------------------------

_IMPORT = re.compile(r"^import time:\s+(\d+) \|\s+(\d+) \|( *)(\S+)\s*$")


MAIN = ("spawn", "child", "cli", "plugins_end", "load_end", "compile_end", "recorder_end", "first_step")


def parse(stderr: str, spawn: float) -> dict:
    """Events (first time of each, seconds from spawning), imports per phase and per package.

    ``imports`` maps a phase's label (and a sub-phase's) to the seconds of the top-level imports
    that ran in it.
    """
    events: dict[str, float] = {"spawn": 0.0}
    cpu: dict[str, float] = {"spawn": 0.0}
    imports: dict[str, float] = {}
    packages: dict[str, float] = {}
    phase, sub = "spawn", None
    start_of = {a: label for label, a, _ in PHASES}
    sub_of = {a: label for label, a, _ in SUB}
    for line in stderr.splitlines():
        if line.startswith(MARK):
            _, ev, t, c = line.split()
            events.setdefault(ev, float(t) - spawn)
            cpu.setdefault(ev, float(c))
            if ev in MAIN:
                phase = ev
            if ev in sub_of:
                sub = sub_of[ev]
            elif ev.endswith("_end") and ev not in MAIN:
                sub = None
            continue
        m = _IMPORT.match(line)
        if m:
            self_us, cum_us, indent, name = int(m[1]), int(m[2]), len(m[3]), m[4]
            root = name.split(".")[0]
            packages[root] = packages.get(root, 0.0) + self_us / 1e6
            if indent == 1:  # a top-level import: its cumulative time holds the nested ones
                for label in (start_of.get(phase), sub):
                    if label:
                        imports[label] = imports.get(label, 0.0) + cum_us / 1e6
    return {"events": events, "cpu": cpu, "imports": imports, "packages": packages}


def _phases(run: dict) -> dict[str, tuple[float, float, float]]:
    """label -> (seconds, CPU seconds, seconds of imports in it), for the phases seen."""
    ev, cpu = dict(run["events"]), dict(run["cpu"])
    if "recorder_end" not in ev:  # no recorder made (--no-rerun): an empty phase
        ev["recorder_end"], cpu["recorder_end"] = ev["compile_end"], cpu["compile_end"]
    out = {}
    for label, a, b in PHASES + SUB:
        if a in ev and b in ev:
            out[label] = (ev[b] - ev[a], cpu[b] - cpu[a], run["imports"].get(label, 0.0))
    return out


def one_run(args, backend: str, record: bool, out_dir: str) -> dict:
    cmd = [args.python]
    if args.importtime:
        cmd += ["-X", "importtime"]
    cmd += [str(Path(__file__).resolve()), "--child", args.diagram, "--t-end", str(args.t_end)]
    cmd += ["--no-plots", "--out", out_dir, "--backend", backend, "--quiet"]
    if not record:
        cmd.append("--no-rerun")
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    if not args.keep_env_bytecode:  # an installed blockrun reads its .pyc files; see the docstring
        env.pop("PYTHONDONTWRITEBYTECODE", None)
    spawn = time.time()
    p = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
    end = time.time() - spawn
    if p.returncode != 0:
        sys.exit(f"child failed ({p.returncode}): {' '.join(cmd)}\n{p.stderr[-3000:]}")
    run = parse(p.stderr, spawn)
    if "first_step" not in run["events"]:
        sys.exit(f"no first step seen in: {' '.join(cmd)}")
    run["exit"] = end
    return run


def _ms(x: float) -> str:
    return f"{1000 * x:7.0f}"


def _median(values) -> float:
    values = list(values)
    return statistics.median(values) if values else float("nan")


def report(label: str, runs: list[dict], importtime: bool, top: int) -> None:
    """One configuration: the first step, the phases (medians) and the imports by package."""
    phases = [_phases(r) for r in runs]
    first = [r["events"]["first_step"] for r in runs]
    total = _median(first)
    print(
        f"\n{label}: first step at {total:.3f} s (median of {len(runs)}; min {min(first):.3f}, "
        f"max {max(first):.3f}; CPU {_median(r['cpu']['first_step'] for r in runs):.3f} s), "
        f"exit at {_median(r['exit'] for r in runs):.3f} s"
    )
    print(
        f"  {'phase':20s} {'ms':>7s} {'CPU ms':>7s}" + (f" {'imports':>7s}" if importtime else "") + "  share"
    )
    for name, *_ in PHASES + SUB:
        vals = [p[name] for p in phases if name in p]
        if not vals:
            continue
        sec, cpu, imp = (_median(v[i] for v in vals) for i in range(3))
        share = f"{100 * sec / total:5.1f} %" if not name.startswith("  ") else ""
        print(f"  {name:20s} {_ms(sec)} {_ms(cpu)}" + (f" {_ms(imp)}" if importtime else "") + f"  {share}")
    if importtime:
        pk: dict[str, list[float]] = {}
        for r in runs:
            for k, v in r["packages"].items():
                pk.setdefault(k, []).append(v)
        rows = sorted(((_median(v + [0.0] * (len(runs) - len(v))), k) for k, v in pk.items()), reverse=True)
        print(
            f"  imports in all: {1000 * _median(sum(r['packages'].values()) for r in runs):.0f} ms; "
            "by package (own time, ms): " + ", ".join(f"{k} {1000 * v:.0f}" for v, k in rows[:top])
        )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--diagram", default="diagrams/fig9.yaml")
    ap.add_argument("--t-end", type=float, default=0.5)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--backends", default="numba,python")
    ap.add_argument("--python", default=sys.executable, help="the interpreter (default: this one)")
    ap.add_argument("--no-importtime", dest="importtime", action="store_false")
    ap.add_argument(
        "--keep-env-bytecode",
        action="store_true",
        help="keep $PYTHONDONTWRITEBYTECODE if set (every run then compiles blockrun's sources)",
    )
    ap.add_argument("--top", type=int, default=12, help="packages listed in the import table")
    ap.add_argument("--json", help="also write every run's events to this file")
    args = ap.parse_args()
    print(
        f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())} on {os.cpu_count()} cores; "
        f"{args.diagram}, t_end {args.t_end:g} s, {args.repeats} repeats, fresh interpreter each"
    )
    configs = [(b, rec) for b in args.backends.split(",") for rec in (False, True)]
    every: dict[str, list[dict]] = {}
    with tempfile.TemporaryDirectory(prefix="blockrun-startup-") as tmp:
        out = {c: str(Path(tmp) / f"{c[0]}-{int(c[1])}") for c in configs}
        for c in configs:  # warm-up: numba's cache, the OS's file cache
            one_run(args, *c, out[c])
        for _ in range(args.repeats):  # round robin: a change of load hits every configuration
            for c in configs:
                label = f"{c[0]}, {'with the recording' if c[1] else '--no-rerun'}"
                every.setdefault(label, []).append(one_run(args, *c, out[c]))
    for label, runs in every.items():
        report(label, runs, args.importtime, args.top)
    print(f"\nload average {' '.join(f'{x:.2f}' for x in os.getloadavg())} at the end")
    if args.json:
        Path(args.json).write_text(json.dumps(every, indent=1))
    return 0


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        sys.exit(child(sys.argv[2:]))
    sys.exit(main())
