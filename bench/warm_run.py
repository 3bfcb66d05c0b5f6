"""The whole warm run: where a cached ``blockrun DIAGRAM`` spends its CPU and wall time, phase by phase.

    python bench/warm_run.py                                  # fig9 as a user runs it, 5 repeats
    python bench/warm_run.py --repeats 7 --diagram diagrams/fig7.yaml
    python bench/warm_run.py --python /work/main/.venv/bin/python --python .venv/bin/python
                                                              # two checkouts, alternated
    python bench/warm_run.py --checkout /tmp/base --checkout .  # two checkouts, one venv

Every run is a fresh interpreter (``python bench/warm_run.py --child ...``), the same as the
``blockrun`` console script: the child imports :mod:`runner.cli` and calls ``entry()`` with
``DIAGRAM --out TMP --quiet`` (plus ``--extra`` arguments), recording and plots on, as a user's
``blockrun diagrams/fig9.yaml`` runs. One warm-up run per interpreter comes first and is not
counted (it fills the numba cache if it is cold, and the OS's file cache); the figures are
medians over ``--repeats``. With several ``--python`` the interpreters take turns, one run each
per repeat, so a change of the machine's load hits all of them; each child runs in the checkout
its interpreter imports ``runner`` from (an editable install), so ``--python`` of another
checkout's venv measures that checkout. ``--checkout DIR`` measures the checkout in ``DIR`` with
this interpreter instead (``PYTHONPATH=DIR``, run in ``DIR``: a ``git worktree`` of another
commit, without a venv of its own); ``--python`` and ``--checkout`` mix, in turns.

As in ``bench/startup.py`` nothing in blockrun is edited for this: the child wraps a few
functions as their modules are imported (a ``sys.meta_path`` finder that patches the module
after it has run) and prints one ``@@warm EVENT WALL CPU`` line to stderr at each event (CPU is
``time.process_time``: every thread of the process). A function that a checkout does not have is
simply not marked, and its phase is left out. The phases, in the order a run meets them:

start-up
    spawning to the end of ``runner.block.load_plugins``: the interpreter, ``import runner.cli``,
    argument parsing, the block libraries
load
    ``runner.cli._load``: YAML, flattening, parameters, connections, the graph
cache load
    ``runner.backends.compile_with``: the plan and, under numba, loading the cached loop
recorder set-up
    ``runner.recording.make_recorder`` (rerun's import; the rest of its set-up is a thread)
loop
    from there to the run's ``recorder.end``: the simulation, with the recording's writer thread
    working beside it (its CPU is counted here)
recording end
    ``RerunRecorder.end``: the last rows and documents, waiting for the writer thread
save
    ``Results.save``: ``results.npz``
views PNG
    ``runner.report.write_views_png``; its first line imports matplotlib (shown apart as
    "matplotlib import": from ``matplotlib``'s first line to the end of ``matplotlib.pyplot``)
metrics
    ``blocks.quarter_car_report.compute_metrics``
paper PNG
    ``blocks.quarter_car_report.write_plots``
rest
    everything else up to the process's exit: the summary, committing the output folder,
    ``RerunRecorder.wait`` (its flush), the interpreter's shut-down

"total" is the wall time from spawning to exit and the CPU time the parent's ``getrusage``
gives for the child (user + system, every thread), the figure the issue's target is about. A
phase's CPU is the process's CPU while the phase ran (a thread working beside it is charged to
it), so the phases add up to the child's CPU but not a thread's work to its own phase. The
size of ``results.npz`` and of the other files is printed too.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

MARK = "@@warm"

PHASES = (
    ("start-up", "spawn", "plugins_end"),
    ("load", "plugins_end", "load_end"),
    ("cache load", "load_end", "compile_end"),
    ("recorder set-up", "compile_end", "recorder_end"),
    ("loop", "recorder_end", "rec_end_start"),
    ("recording end", "rec_end_start", "rec_end_end"),
    ("save", "save_start", "save_end"),
    ("views PNG", "views_start", "views_end"),
    ("metrics", "metrics_start", "metrics_end"),
    ("paper PNG", "plots_start", "plots_end"),
)
"""(label, from event, to event); "rest" is what the others leave of the total."""

SUB = (("  matplotlib import", "mpl_start", "mpl_end"),)
"""Parts of a phase (not counted again in "rest"): importing ``matplotlib`` up to the end of
``matplotlib.pyplot``, inside the first PNG."""

TIMED = {"matplotlib": ("mpl_start", None), "matplotlib.pyplot": (None, "mpl_end")}
"""Modules whose own execution is marked: (event before, event after)."""


# -- the child: one run, its events on stderr --------------------------------------------------


def _mark(event: str) -> None:
    sys.stderr.write(f"{MARK} {event} {time.time():.6f} {time.process_time():.6f}\n")
    sys.stderr.flush()


def _around(owner, name: str, start: str | None, end: str | None) -> None:
    """Replace ``owner.name`` (a module's function or a class's method) by a marking wrapper."""
    fn = getattr(owner, name, None)
    if fn is None:  # a checkout without it: its phase is left out
        return

    def wrapper(*a, **kw):
        if start:
            _mark(start)
        try:
            return fn(*a, **kw)
        finally:
            if end:
                _mark(end)

    setattr(owner, name, wrapper)


def _patch_writer(mod) -> None:
    cls = getattr(mod, "RerunRecorder", None)
    if cls is not None:
        _around(cls, "end", "rec_end_start", "rec_end_end")
        _around(cls, "wait", "rec_wait_start", "rec_wait_end")


def _patch_results(mod) -> None:
    _around(mod.Results, "save", "save_start", "save_end")


def _patch_qc_report(mod) -> None:
    _around(mod, "compute_metrics", "metrics_start", "metrics_end")
    _around(mod, "write_plots", "plots_start", "plots_end")


PATCHES = {
    "runner.cli": lambda m: _around(m, "_load", None, "load_end"),
    "runner.block": lambda m: _around(m, "load_plugins", None, "plugins_end"),
    "runner.backends": lambda m: _around(m, "compile_with", None, "compile_end"),
    "runner.recording": lambda m: _around(m, "make_recorder", None, "recorder_end"),
    "runner.recording.writer": _patch_writer,
    "runner.results": _patch_results,
    "runner.report": lambda m: _around(m, "write_views_png", "views_start", "views_end"),
    "blocks.quarter_car_report": _patch_qc_report,
}


class _PatchFinder:
    """Finds nothing itself: lets the other finders find ``PATCHES``' modules, then patches them."""

    def find_spec(self, name, path=None, target=None):
        if name not in PATCHES and name not in TIMED:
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

        def exec_module(module, _run=run, _patch=PATCHES.get(name), _marks=TIMED.get(name, (None, None))):
            if _marks[0]:
                _mark(_marks[0])
            _run(module)
            if _marks[1]:
                _mark(_marks[1])
            if _patch:
                _patch(module)

        spec.loader.exec_module = exec_module
        return spec


def child(argv: list[str]) -> int:
    sys.meta_path.insert(0, _PatchFinder())
    import runner.cli

    sys.argv = ["blockrun", *argv]
    runner.cli.entry()  # what the console script calls: exits with main's code
    return 0


# -- the parent: spawn, parse, summarise -------------------------------------------------------


def _checkout(python: str) -> Path:
    """The folder holding the ``runner`` package that ``python`` imports (its checkout)."""
    out = subprocess.run(
        [python, "-c", "import runner, pathlib; print(pathlib.Path(runner.__file__).resolve().parents[1])"],
        capture_output=True,
        text=True,
        check=True,
        cwd="/",  # not a checkout: ``-c`` puts the working folder first on sys.path
    )
    return Path(out.stdout.strip())


def one_run(args, python: str, cwd: Path, out_dir: str, path: str | None = None) -> dict:
    cmd = [python, str(Path(__file__).resolve()), "--child", args.diagram, "--out", out_dir, "--quiet"]
    cmd += args.extra
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    if path is not None:  # --checkout: this interpreter, that checkout's runner and blocks first
        env["PYTHONPATH"] = path
    env.pop("PYTHONDONTWRITEBYTECODE", None)  # an installed blockrun reads its .pyc files
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    spawn = time.time()
    p = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True)
    wall = time.time() - spawn
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if p.returncode != 0:
        sys.exit(f"child failed ({p.returncode}): {' '.join(cmd)}\n{p.stderr[-3000:]}")
    events, cpu = {"spawn": 0.0}, {"spawn": 0.0}
    for line in p.stderr.splitlines():
        if line.startswith(MARK):
            _, ev, t, c = line.split()
            events.setdefault(ev, float(t) - spawn)
            cpu.setdefault(ev, float(c))
    total_cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    sizes = {f.name: f.stat().st_size for f in Path(out_dir).iterdir() if f.is_file()}
    return {"events": events, "cpu": cpu, "wall": wall, "total_cpu": total_cpu, "sizes": sizes}


def phases(run: dict) -> dict[str, tuple[float, float]]:
    """label -> (wall seconds, CPU seconds) of the phases seen, and "rest"."""
    ev, cpu = run["events"], run["cpu"]
    if "recorder_end" not in ev and "compile_end" in ev:  # --no-rerun: no set-up, the loop from here
        ev, cpu = dict(ev, recorder_end=ev["compile_end"]), dict(cpu, recorder_end=cpu["compile_end"])
    if "rec_end_start" not in ev and "save_start" in ev:  # no recorder: the loop ends at the save
        ev, cpu = dict(ev, rec_end_start=ev["save_start"]), dict(cpu, rec_end_start=cpu["save_start"])
    out = {}
    for label, a, b in PHASES:
        if a in ev and b in ev:
            out[label] = (ev[b] - ev[a], cpu[b] - cpu[a])
    out["rest"] = (
        run["wall"] - sum(w for w, _ in out.values()),
        run["total_cpu"] - sum(c for _, c in out.values()),
    )
    out["total"] = (run["wall"], run["total_cpu"])
    for label, a, b in SUB:
        if a in ev and b in ev:
            out[label] = (ev[b] - ev[a], cpu[b] - cpu[a])
    return out


def _median(values) -> float:
    values = list(values)
    return statistics.median(values) if values else float("nan")


def report(label: str, runs: list[dict]) -> None:
    rows = [phases(r) for r in runs]
    print(f"\n{label} (median of {len(runs)})")
    print(f"  {'phase':20s} {'wall s':>7s} {'CPU s':>7s}  CPU share")
    total_cpu = _median(r["total"][1] for r in rows)
    order = []
    for p in PHASES:
        order.append(p[0])
        if p[0] == "views PNG":
            order += [q[0] for q in SUB]
    for name in order + ["rest", "total"]:
        vals = [r[name] for r in rows if name in r]
        if not vals:
            continue
        w, c = _median(v[0] for v in vals), _median(v[1] for v in vals)
        share = f"{100 * c / total_cpu:5.1f} %" if name != "total" and not name.startswith(" ") else ""
        print(f"  {name:20s} {w:7.3f} {c:7.3f}  {share}")
    cpus = [r["total"][1] for r in rows]
    print(f"  total CPU min {min(cpus):.3f}, max {max(cpus):.3f} s")
    sizes = runs[-1]["sizes"]
    print("  files: " + ", ".join(f"{k} {v / 1e6:.2f} MB" for k, v in sorted(sizes.items())))


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--diagram", default="diagrams/fig9.yaml")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument(
        "--python",
        action="append",
        help="an interpreter to measure (repeat to compare checkouts; default: this one)",
    )
    ap.add_argument(
        "--checkout",
        action="append",
        metavar="DIR",
        help="a checkout to measure with this interpreter (PYTHONPATH=DIR; repeat to compare)",
    )
    ap.add_argument("--extra", nargs=argparse.REMAINDER, default=[], help="more blockrun arguments")
    args = ap.parse_args()
    cases = []  # (label, interpreter, checkout, PYTHONPATH or None), measured in turns
    for p in args.python or ([] if args.checkout else [sys.executable]):
        py = os.path.abspath(p) if os.sep in p else p
        root = _checkout(py)
        cases.append((f"{root} ({py})", py, root, None))
    for d in args.checkout or []:
        root = Path(d).resolve()
        cases.append((f"{root} (PYTHONPATH, {sys.executable})", sys.executable, root, str(root)))
    print(
        f"load average {_load()} on {os.cpu_count()} cores; {args.diagram} {' '.join(args.extra)}, "
        f"{args.repeats} repeats, fresh interpreter each"
    )
    every: dict[str, list[dict]] = {c[0]: [] for c in cases}
    with tempfile.TemporaryDirectory(prefix="blockrun-warm-") as tmp:
        outs = {c[0]: str(Path(tmp) / f"run{i}") for i, c in enumerate(cases)}
        for label, py, root, path in cases:  # warm-up: numba's cache, the OS's file cache
            one_run(args, py, root, outs[label], path)
        for _ in range(args.repeats):  # round robin
            for label, py, root, path in cases:
                every[label].append(one_run(args, py, root, outs[label], path))
    for label, *_ in cases:
        report(label, every[label])
    print(f"\nload average {_load()} at the end")
    return 0


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        sys.exit(child(sys.argv[2:]))
    sys.exit(main())
