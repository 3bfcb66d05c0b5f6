"""``blockrun tune STUDY.yaml``: search a study's ``tune:`` ranges for the lowest objective.

The study file declares the ranges (the study tool itself ignores the section)::

    tune:
      ctrl.mit.rho: [0.5, 20]             # [low, high]: searched on a linear scale
      ctrl.kf.sigma_pseudo: [1e-3, 0.1, log]   # a third entry "log": searched on log10

The search minimises the mean over the train seeds of the study's objective of its reference
variant (``adaptive``) with ``scipy.optimize.differential_evolution(vectorized=True)``: each call
of the objective is one generation, every candidate on every train seed, run as ONE batch (a zip
sweep over the seed and the searched parameters, through the study's chunk machinery in
:mod:`.batch`). A candidate that fails on a seed (diverges, an exception, a ``limits:`` bound)
gets :data:`FAILED_OBJECTIVE`, the worst value there is; the rest of its batch runs on. When no
candidate of the initial population has an objective on every seed (an objective the runs cannot
give, e.g. a settling time past the end of the run), the search stops with an error (exit 1) and
writes no preset: a score is never made up.

Outputs, all in the output folder (``--out``, default ``out/<study>_tune``; the run's folder
machinery, :mod:`runner.outdir`: checked before the search, locked, one commit with
``manifest.json``):

* ``tune_log.jsonl``: a header line, then one JSON line per generation (its candidates, their
  objectives and per-seed values, failures, the best so far). Written as the search goes, so that
  it survives a kill and ``--resume`` can replay it; not listed in ``manifest.json``.
* ``best.json``, the preset ``<figure>_tuned.yaml`` (the figure with the best values as its
  subsystem parameters) and ``test_study.yaml`` (the study on that preset): committed together
  when the search is done;
* ``test/``: the test study's own output folder, run after that commit.

Nothing is written outside the folder unless ``--preset PATH`` names a file: a copy of the preset
goes there too, only if PATH does not exist yet, or with ``--force`` (then it is replaced; no
backup is kept). PATH is checked before the search (a folder, a device such as ``/dev/full``,
an existing file without ``--force``, a folder that cannot be written: one line, exit 2).

``--resume`` replays the search from the log: differential evolution is deterministic for a
seed, so every logged generation is served from the log without running, and the search
continues where it stopped. A log line that cannot be read (cut by a kill, edited) is dropped with
one note and its generation runs again; a log whose header cannot be read is one line, exit 2.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ..errors import DiagramError
from ..yamlio import printable
from .measures import try_objective

__all__ = ["FAILED_OBJECTIVE", "TuneSpace", "add_subcommand", "load_space", "run_subcommand", "run_tune"]

FAILED_OBJECTIVE = 1.0e3
"""The objective of a candidate that fails on any train seed (a working one is ~1-10)."""

LOG_NAME = "tune_log.jsonl"


@dataclass
class TuneSpace:
    """The searched parameters: names, bounds (in search units) and which are on log10."""

    names: list[str]
    low: list[float]
    high: list[float]
    log: list[bool]

    def bounds(self) -> list[tuple[float, float]]:
        return [
            (math.log10(lo), math.log10(hi)) if lg else (lo, hi)
            for lo, hi, lg in zip(self.low, self.high, self.log)
        ]

    def values(self, z) -> dict[str, float]:
        """Parameter values of one point ``z`` in search units."""
        return {n: float(10.0**v if lg else v) for n, v, lg in zip(self.names, z, self.log)}


def _space_error(study, key, msg, sugg) -> DiagramError:
    loc = ("tune",) if key is None else ("tune", key)
    return DiagramError(
        msg,
        file=study.file,
        path=".".join(loc),
        line=study.lines.line(loc),
        suggestion=sugg,
    )


def _bounds_of(study, key: str, rng) -> tuple[float, float, bool]:
    ok = isinstance(rng, list) and len(rng) in (2, 3)
    ok = ok and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in rng[:2])
    ok = ok and (len(rng) == 2 or rng[2] in ("log", "lin"))
    if not ok:
        raise _space_error(
            study, key, f"tune range {rng!r} is not [low, high] or [low, high, log]", "e.g. [0.5, 20]"
        )
    lo, hi = float(rng[0]), float(rng[1])
    is_log = len(rng) == 3 and rng[2] == "log"
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi) or (is_log and lo <= 0):
        raise _space_error(
            study, key, f"tune range [{lo:g}, {hi:g}] needs low < high (and low > 0 on log)", "fix the bounds"
        )
    return lo, hi, is_log


def _own_params(study) -> set[str]:
    """The names the diagram's own ``params:`` declares (a tune key without a dot may be one)."""
    try:
        data = yaml.safe_load(study.diagram_path.read_text(encoding="utf-8")) or {}
    except (OSError, yaml.YAMLError):
        return set()
    own = data.get("params") if isinstance(data, dict) else None
    return set(own) if isinstance(own, dict) else set()


def load_space(study) -> TuneSpace:
    """The ``tune:`` section of a loaded study, checked (DiagramError, exit 2, on a mistake)."""
    raw = getattr(study.spec, "tune", None) or {}
    if not isinstance(raw, dict) or not raw:
        raise _space_error(
            study, None, "the study has no tune: section", "add tune: {block.param: [low, high], ...}"
        )
    space = TuneSpace([], [], [], [])
    own = _own_params(study)
    for key, rng in raw.items():
        if "." not in str(key) and str(key) not in own:
            raise _space_error(
                study,
                key,
                f"tune key {key!r} is no block.param (nor a parameter the diagram declares)",
                "e.g. ctrl.mit.rho, or ctrl.b0 (a subsystem's parameter)",
            )
        lo, hi, lg = _bounds_of(study, key, rng)
        space.names.append(str(key))
        space.low.append(lo)
        space.high.append(hi)
        space.log.append(lg)
    return space


# -- one generation: candidates x seeds as one batch --------------------------------------------
@dataclass
class _Scenario:
    candidate: int
    seed: int
    sets: dict[str, float]


def _sweep_data(task, scenarios: list[_Scenario]) -> dict[str, Any]:
    from .batch import _diagram_data

    data = _diagram_data(task, [s.seed for s in scenarios])
    for name in scenarios[0].sets:
        data["sweep"]["params"][name] = [s.sets[name] for s in scenarios]
    return data


def _batch_system(task, scenarios: list[_Scenario]):
    """The one batch of ``scenarios`` (a zip sweep over seed and searched parameters) as a System."""
    from ..api import load

    searched = set(scenarios[0].sets)
    sets = {k: v for k, v in task.sets.items() if k not in searched}
    data = _sweep_data(task, scenarios)
    return load(data, sets=sets, t_end=task.t_end, dt=task.dt, label=task.label)


def _simulate(task, scenarios: list[_Scenario], log="task"):
    from ..api import simulate

    system = _batch_system(task, scenarios)
    return simulate(system, log=task.log if log == "task" else log, threads=task.threads)


def _run_scenarios(task, scen: list[_Scenario], out: dict[int, dict], ids: list[int], nbatch: list) -> None:
    """Outcomes of scenarios ``ids`` as one batch (a failed scenario is masked, the rest carry on)."""
    from .batch import _engine_status, _measure

    res = _simulate(task, [scen[i] for i in ids])
    nbatch.append(len(ids))
    per = _engine_status(res, len(ids))
    if any(p is not None and p["status"] == "interrupted" for p in per):
        raise KeyboardInterrupt
    with np.errstate(all="ignore"):
        for j, i in enumerate(ids):
            out[i] = per[j] if per[j] is not None else _measure(task, res, j)


def evaluate(task, weights: dict[str, float], candidates: list[dict[str, float]], seeds: list[int]):
    """Objectives of ``candidates`` on ``seeds`` as one batch.

    Returns (objective per candidate, per-seed objectives [candidate][seed] or None where
    failed, failures {"<candidate>:<seed>": status}, batch sizes run).
    """
    scen = [_Scenario(c, s, cand) for c, cand in enumerate(candidates) for s in seeds]
    out: dict[int, dict] = {}
    nbatch: list[int] = []
    _run_scenarios(task, scen, out, list(range(len(scen))), nbatch)
    per_seed = [[None] * len(seeds) for _ in candidates]
    failed: dict[str, str] = {}
    for i, sc in enumerate(scen):
        o = out[i]
        val, why = try_objective(o["values"], o["passive"], weights) if o["status"] == "ok" else (None, None)
        if val is None or not math.isfinite(val):
            failed[f"{sc.candidate}:{sc.seed}"] = why or o.get("status", "no value")
            val = None
        per_seed[sc.candidate][seeds.index(sc.seed)] = val
    obj = [FAILED_OBJECTIVE if any(v is None for v in row) else float(np.mean(row)) for row in per_seed]
    return obj, per_seed, failed, nbatch


# -- the search -------------------------------------------------------------------------------------
@dataclass
class _Search:
    """The objective DE calls, with the log, the replay cache and the progress bar."""

    task: Any
    weights: dict[str, float]
    space: TuneSpace
    seeds: list[int]
    log_path: Path
    total: int  # generations expected (the initial population + maxiter)
    show: bool
    cache: dict[tuple, tuple[float, list]] = field(default_factory=dict)
    why: dict[str, int] = field(default_factory=dict)  # why a seed had no objective: how often
    generation: int = 0
    best: tuple[float, list[float] | None] = (math.inf, None)
    t0: float = field(default_factory=time.perf_counter)
    computed: int = 0

    def __call__(self, Z: np.ndarray) -> np.ndarray:
        Z = np.atleast_2d(np.asarray(Z, float))
        cols = [tuple(float(v) for v in Z[:, j]) for j in range(Z.shape[1])]
        if all(c in self.cache for c in cols):
            objs = [self.cache[c][0] for c in cols]
        else:
            objs = self._compute(cols)
        for c, o in zip(cols, objs):
            if o < self.best[0]:
                self.best = (o, list(c))
        self.generation += 1
        if self.best[0] >= FAILED_OBJECTIVE:  # the whole initial population: no objective anywhere
            if self.show:
                sys.stderr.write("\n")  # the error on a line of its own, after the progress bar
            raise self.no_objective()
        self._progress()
        return np.asarray(objs, float)

    def _compute(self, cols: list[tuple]) -> list[float]:
        t = time.perf_counter()
        cands = [self.space.values(c) for c in cols]
        obj, per_seed, failed, nbatch = evaluate(self.task, self.weights, cands, self.seeds)
        for why in failed.values():
            self.why[why] = self.why.get(why, 0) + 1
        for c, o, ps in zip(cols, obj, per_seed):
            self.cache[c] = (o, ps)
        self.computed += 1
        k = int(np.argmin(obj))
        best_here = obj[k] if obj[k] < self.best[0] else self.best[0]
        line = {
            "generation": self.generation,
            "z": [list(c) for c in cols],
            "candidates": cands,
            "objective": obj,
            "per_seed": per_seed,
            "failed": failed,
            "batches": nbatch,
            "wall": round(time.perf_counter() - t, 3),
            "best_objective": best_here,
            "best": cands[k] if obj[k] <= self.best[0] else self.space.values(self.best[1]),
        }
        with self.log_path.open("a", encoding="utf-8") as f:
            f.write(json.dumps(line) + "\n")
        return obj

    def no_objective(self):
        """The error of a search in which no candidate had an objective on every seed (exit 1).

        An objective that cannot be computed is never a score: scoring every candidate
        :data:`FAILED_OBJECTIVE` would "find" an arbitrary one and write it as the preset.
        """
        from .execute import StudyRunError

        reasons = sorted(self.why.items(), key=lambda kv: -kv[1])
        said = "; ".join(f"{why} ({n} runs)" for why, n in reasons[:3]) or "no value"
        return StudyRunError(
            f"no candidate of the first {self.generation} generation(s) has an objective on every train "
            f"seed: {said}; nothing tuned, no preset written (the log is {self.log_path})"
        )

    def _progress(self) -> None:
        if not self.show:
            return
        frac = min(self.generation / max(self.total, 1), 1.0)
        el = time.perf_counter() - self.t0
        left = el / self.computed * max(self.total - self.generation, 0) if self.computed else 0.0
        bar = "#" * int(30 * frac)
        sys.stderr.write(
            f"\r  [{bar:<30s}] generation {self.generation}/{self.total}  best {self.best[0]:.4f}  "
            f"{el:6.0f} s, ~{left:5.0f} s left"
        )
        sys.stderr.flush()


def _fingerprint(study, space: TuneSpace, seeds, t_end, dt, population, de_seed) -> str:
    from ..api import load

    system = load(study.diagram_path, label=study.diagram_label)
    blob = {
        "study": study.text,
        "sources": sorted(system.sources.values()),
        "space": [space.names, space.low, space.high, space.log],
        "seeds": seeds,
        "t_end": t_end,
        "dt": dt,
        "population": population,
        "de_seed": de_seed,
    }
    return hashlib.sha256(json.dumps(blob, sort_keys=True, default=str).encode()).hexdigest()[:20]


def _log_error(path: Path, what: str) -> DiagramError:
    return DiagramError(
        f"--resume: {printable(path)} {what}",
        file=str(path),
        suggestion="run without --resume to start afresh, or give another --out",
    )


def _good_record(rec: Any) -> bool:
    """A generation line of the log: z, objective and per_seed of one length, numbers in z."""
    if not isinstance(rec, dict):
        return False
    z, o, ps = rec.get("z"), rec.get("objective"), rec.get("per_seed")
    if not (
        isinstance(z, list) and isinstance(o, list) and isinstance(ps, list) and len(z) == len(o) == len(ps)
    ):
        return False
    num = (int, float)
    return all(
        isinstance(zz, list) and all(isinstance(v, num) and not isinstance(v, bool) for v in zz) for zz in z
    ) and all(isinstance(v, num) and not isinstance(v, bool) for v in o)


def _read_log(path: Path, key: str, log=None) -> dict[tuple, tuple[float, list]]:
    """The cache of a previous search's log (which must be of the same search).

    The log is rewritten (atomically) with its header and its readable lines only, so that the
    lines this search appends never follow a line cut off by a kill.
    """
    from ..outdir import atomic_path

    cache: dict[tuple, tuple[float, list]] = {}
    try:
        text = path.read_bytes().decode("utf-8")
    except OSError as e:
        raise _log_error(path, f"cannot be read ({printable(e.strerror or e)})") from None
    except UnicodeDecodeError:
        raise _log_error(path, "is not a tune log (not UTF-8 text)") from None
    lines = text.splitlines()
    try:
        head = json.loads(lines[0]) if lines else None
    except ValueError:
        head = None
    if not isinstance(head, dict) or "key" not in head:
        raise _log_error(path, "is not a tune log (its first line is no search header)")
    if head.get("key") != key:
        raise _log_error(
            path, "is the log of another search (study, ranges, seeds, t_end, dt, population or seed differ)"
        )
    kept, dropped = [lines[0]], 0
    for ln in lines[1:]:
        try:
            rec = json.loads(ln)
        except ValueError:
            rec = None
        if not _good_record(rec):  # cut off by an interruption, or edited: that generation runs again
            dropped += 1
            continue
        kept.append(ln)
        for z, o, ps in zip(rec["z"], rec["objective"], rec["per_seed"]):
            cache[tuple(float(v) for v in z)] = (float(o), ps)
    if dropped or not text.endswith("\n"):
        if dropped and log:
            log(
                f"note: {dropped} unreadable line(s) of {printable(path)} dropped; their generations run again"
            )
        with atomic_path(path) as tmp:
            tmp.write_text("\n".join(kept) + "\n", encoding="utf-8")
    return cache


def _initial_population(space: TuneSpace, population: int, de_seed: int) -> np.ndarray:
    """A Latin hypercube of ``population`` points in search units (the DE's ``init``)."""
    from scipy.stats import qmc

    unit = qmc.LatinHypercube(d=len(space.names), seed=de_seed).random(population)
    b = np.array(space.bounds())
    return b[:, 0] + unit * (b[:, 1] - b[:, 0])


def _round(v: float) -> float:
    return float(f"{v:.4g}")


def write_preset(study, values: dict[str, float], path: Path, header: list[str]) -> Path:
    """The figure with ``values`` as its blocks' (subsystems') parameters, as the diagram file ``path``."""
    from ..outdir import atomic_path

    text = preset_text(study, values, path, header)
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return path


def preset_text(study, values: dict[str, float], path: Path, header: list[str]) -> str:
    """The text of the preset that will be at ``path`` (its file references relative to it)."""
    src = study.diagram_path
    data = yaml.safe_load(src.read_text(encoding="utf-8"))
    blocks = data.get("blocks") or {}
    for b in blocks.values():
        if isinstance(b, dict) and isinstance(b.get("file"), str):
            b["file"] = os.path.relpath((src.parent / b["file"]).resolve(), path.parent.resolve())
    from ..diagram.datafile import absolute_data_paths

    absolute_data_paths(data, src.parent, relative_to=path.parent.resolve())  # from_file paths too
    for name, v in values.items():
        head, _, rest = name.partition(".")
        if not rest and isinstance(data.get("params"), dict) and isinstance(data["params"].get(name), dict):
            data["params"][name]["default"] = v  # the diagram's own parameter
            continue
        b = blocks.get(head)
        if not isinstance(b, dict) or (b.get("type") != "subsystem" and "." in rest):
            raise DiagramError(
                f"tune parameter {name!r}: {head!r} is no block (or subsystem) of {study.diagram_label}",
                file=study.file,
                path=f"tune.{name}",
                line=study.lines.line(("tune", name)),
                suggestion="use block.param or subsystem.block.param",
            )
        b.setdefault("params", {})[rest] = v
    data["name"] = f"{data.get('name', src.stem)}_tuned"
    data["description"] = f"{data.get('description', '')} [tuned by blockrun tune]".strip()
    data.pop("sweep", None)
    rel_schema = os.path.relpath(
        src.parent.resolve() / "schema" / "diagram.schema.json", path.parent.resolve()
    )
    text = f"# yaml-language-server: $schema={rel_schema}\n" + "".join(f"# {h}\n" for h in header)
    text += yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=110)
    return text


def _test_study_text(study, preset_name: str) -> str:
    """``test_study.yaml``: the study on the preset ``preset_name`` beside it, without tune:."""
    data = yaml.safe_load(study.text)
    data.pop("tune", None)
    data["name"] = f"{study.name}_tuned"
    data["diagram"] = preset_name
    return "# written by blockrun tune: the study on the tuned preset (test seeds)\n" + yaml.safe_dump(
        data, sort_keys=False, default_flow_style=None, width=110
    )


def _reference_task(study, seeds, t_end, dt, plugins, threads=None, notes=None):
    """The reference variant's one chunk of every train seed; ``notes`` gets the plan's notes."""
    from .plan import make_plan

    ref = study.spec.reference
    only = [v for v in study.variants if v.name == ref]
    saved = study.variants
    study.variants = only  # check and plan the reference variant alone
    try:
        plan = make_plan(study, seeds, t_end=t_end, dt=dt, chunk=len(seeds), plugins=plugins, threads=threads)
    finally:
        study.variants = saved
    if notes is not None:
        notes.extend(plan.notes)
    return plan.tasks[0]


def check_preset(preset: str | Path | None, force: bool = False) -> Path | None:
    """``--preset PATH`` checked before the search: a regular file to create (or, with ``force``, replace).

    Refused (DiagramError, exit 2): a folder, anything that is not a regular file (``/dev/full``),
    an existing file without ``force``, a folder that cannot be created or written. The folder
    of PATH is created; a probe file in it is removed again.
    """
    if preset is None:
        return None
    path = Path(preset)
    where = printable(path)

    def bad(what: str, todo: str) -> DiagramError:
        return DiagramError(f"--preset {where}: {what}", file="<command line>", suggestion=todo)

    if path.is_dir():
        raise bad("is a folder", "name a file, e.g. --preset diagrams/tuned/fig9_tuned.yaml")
    if path.exists() or path.is_symlink():
        if not path.is_file() or path.is_symlink():
            raise bad("is not a regular file", "name a plain file")
        if not force:
            raise bad("exists already", "add --force to replace it, or name another file")
    from ..outdir import os_error_message

    probe = path.parent / f".blockrun-probe-{os.getpid()}-{os.urandom(4).hex()}"
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        probe.write_bytes(b"\0" * 4096)
    except OSError as e:
        raise bad(f"cannot be written: {os_error_message(e, path.parent)}", "name another file") from None
    finally:
        with contextlib.suppress(OSError):
            probe.unlink()
    return path


def run_tune(
    study_file: str | Path,
    out: str | Path | None = None,
    *,
    train_seeds: str | None = None,
    test_seeds: str | None = None,
    maxiter: int = 5,
    population: int = 8,
    de_seed: int = 1,
    resume: bool = False,
    t_end: float | None = None,
    dt: float | None = None,
    preset: str | Path | None = None,
    force: bool = False,
    test: bool = True,
    workers: int = 1,
    plugins: tuple[str, ...] = (),
    log=None,
    progress: bool = True,
    threads: int | None = None,
) -> dict[str, Any]:
    """Search the study's ``tune:`` ranges; write log, best.json, preset, test study. Return a summary.

    Raises DiagramError (exit 2) for bad input, an unusable output folder or ``--preset`` (all
    before the search), StudyRunError (exit 1) when a file cannot be written.
    """
    from .. import __version__
    from ..outdir import OutputFolder, os_error_message, resolve_out_dir
    from .cli import check_study_name
    from .execute import StudyRunError
    from .spec import load_study, parse_seed_range

    t0 = time.perf_counter()
    study = load_study(study_file)
    check_study_name(study)
    space = load_space(study)
    seeds = study.seeds("train", parse_seed_range(train_seeds) if train_seeds else None)
    if not study.spec.objective:
        raise _space_error(study, None, "the study has no objective: to minimise", "add objective: {...}")
    notes: list[str] = []
    task = _reference_task(study, seeds, t_end, dt, plugins, threads, notes)
    out_dir = resolve_out_dir("out", f"{study.name}_tune", out)
    preset_path = check_preset(preset, force)
    with OutputFolder(out_dir, command=list(sys.argv), seed=de_seed, version=__version__) as folder:
        try:
            summary = _search_into(
                folder, study, space, task, seeds, notes, maxiter, population, de_seed, resume,
                t_end, dt, preset_path, force, log, progress, test,
            )  # fmt: skip
        except OSError as e:
            raise StudyRunError(f"not written: {os_error_message(e, out_dir)}") from None
        summary["wall"] = time.perf_counter() - t0
        if test:  # its own output folder, test/, after the search's commit
            summary["test"] = _run_test_study(
                Path(summary["test_study"]), out_dir, test_seeds, workers, t_end, dt, plugins, log, threads
            )
    return summary


def _search_into(
    folder, study, space, task, seeds, notes, maxiter, population, de_seed, resume, t_end, dt,
    preset_path, force, log, progress, test,
) -> dict[str, Any]:  # fmt: skip
    """The search, its log in ``folder``, then best.json, the preset and test_study.yaml committed."""
    from scipy.optimize import differential_evolution

    from ..outdir import atomic_path

    log_path = folder.path / LOG_NAME
    key = _fingerprint(study, space, seeds, t_end, dt, population, de_seed)
    search = _Search(task, dict(task.objective), space, seeds, log_path, maxiter + 1, progress)
    if resume and log_path.is_file():
        search.cache = _read_log(log_path, key, log)
    else:
        _start_log(log_path, key, study.name, space, seeds, maxiter, population, de_seed, t_end, dt)
    if log:
        log(
            f"{study.name}: tune {len(space.names)} parameters, population {population}, "
            f"{maxiter} generations, train seeds {seeds[0]}-{seeds[-1]} ({len(seeds)}): "
            f"{population * len(seeds)} runs per batch"
            + (f" on {task.threads} threads" if task.threads > 1 else "")
            + (f"; {len(search.cache)} candidates in the log" if search.cache else "")
        )
        for note in notes:
            log(note)
    init = _initial_population(space, population, de_seed)
    res = differential_evolution(
        search, space.bounds(), maxiter=maxiter, init=init, seed=de_seed, vectorized=True,
        updating="deferred", polish=False, tol=0.0, atol=0.0,
    )  # fmt: skip
    if progress:
        sys.stderr.write("\n")
    best_obj, best_z = search.best  # a value: a search without one stopped after its first generation
    best = {k: _round(v) for k, v in space.values(best_z).items()}
    summary = {
        "study": study.name,
        "objective": best_obj,
        "best": best,
        "best_exact": space.values(best_z),
        "train_seeds": seeds,
        "generations": search.generation,
        "computed": search.computed,
        "maxiter": maxiter,
        "population": population,
        "de_seed": de_seed,
        "t_end": t_end,
        "dt": dt,
        "scipy_message": str(res.message),
        "wall": None,
    }
    name = f"{study.diagram_path.stem}_tuned.yaml"
    header = _preset_header(study, summary)
    text = preset_text(study, best, folder.path_for(name), header)
    folder.write_text(name, text)
    summary["preset"] = str(folder.path / name)
    if preset_path is not None:  # the copy the user asked for, checked before the search
        if preset_path.exists() and not force:
            raise DiagramError(
                f"--preset {printable(preset_path)}: appeared during the search; not replaced",
                file="<command line>",
                suggestion="add --force to replace it, or name another file",
            )
        text_there = preset_text(study, best, preset_path, header)
        with atomic_path(preset_path) as tmp:
            tmp.write_text(text_there, encoding="utf-8")
        summary["preset"] = str(preset_path)
        summary["preset_copy"] = str(folder.path / name)
    folder.write_text("test_study.yaml", _test_study_text(study, name))
    summary["test_study"] = str(folder.path / "test_study.yaml")
    if test:  # run after the commit, into its own folder
        summary["test"] = {"study": summary["test_study"], "out": str(folder.path / "test")}
    folder.write_json("best.json", summary, allow_nan=True)
    folder.commit(status="ok", study=str(study.file))
    return summary


def _start_log(log_path: Path, key, name, space, seeds, maxiter, population, de_seed, t_end, dt) -> None:
    """The search log's first line: what the search is (a resume checks it against ``key``)."""
    from ..outdir import atomic_path

    head = {
        "key": key,
        "study": name,
        "space": space.names,
        "low": space.low,
        "high": space.high,
        "log": space.log,
        "seeds": seeds,
        "maxiter": maxiter,
        "population": population,
        "de_seed": de_seed,
        "t_end": t_end,
        "dt": dt,
        "failed_objective": FAILED_OBJECTIVE,
    }
    with atomic_path(log_path) as tmp:
        tmp.write_text(json.dumps(head) + "\n", encoding="utf-8")


def _preset_header(study, summary: dict[str, Any]) -> list[str]:
    """The comment lines at the top of the preset: what found it, on which seeds."""
    seeds, t_end, dt, best = summary["train_seeds"], summary["t_end"], summary["dt"], summary["best"]
    return [
        f"{os.path.normpath(study.diagram_label)} with the set `blockrun tune {study.file}` found (issue 13):",
        f"differential evolution, population {summary['population']}, {summary['maxiter']} generations, "
        f"seed {summary['de_seed']},",
        f"train seeds {seeds[0]}-{seeds[-1]}"
        + (f", t_end {t_end:g} s" if t_end else "")
        + (f", dt {dt:g} s" if dt else "")
        + f"; mean objective on them {summary['objective']:.4f} (values rounded to 4 digits).",
        "Tuned: " + ", ".join(f"{k} = {v:g}" for k, v in best.items()),
    ]


def _run_test_study(tfile: Path, out_dir: Path, test_seeds, workers, t_end, dt, plugins, log, threads=None):
    """The study of the preset on the test seeds: ``{"study", "out", "table"}``."""
    from .cli import run_study

    tres = run_study(
        tfile,
        out_dir / "test",
        seeds=test_seeds,
        workers=workers,
        t_end=t_end,
        dt=dt,
        plugins=plugins,
        log=log,
        threads=threads,
    )
    return {"study": str(tfile), "out": str(out_dir / "test"), "table": tres["table"]}


def add_subcommand(subparsers) -> argparse.ArgumentParser:
    """Register ``tune`` on the ``blockrun`` parser's subparsers."""
    p = subparsers.add_parser("tune", help="search a study's tune: ranges (differential evolution, batches)")
    p.add_argument("study", help="the study YAML file (with a tune: section)")
    p.add_argument("--out", help="output folder (default out/<study name>_tune/)")
    p.add_argument("--seeds", metavar="A:B", help="train seeds, inclusive (default: the file's seeds.train)")
    p.add_argument("--test-seeds", metavar="A:B", help="test seeds of the final study (default: seeds.test)")
    p.add_argument(
        "--maxiter", type=int, default=5, metavar="N", help="generations after the first (default 5)"
    )
    p.add_argument("--population", type=int, default=8, metavar="P", help="candidates per generation (>= 5)")
    p.add_argument("--de-seed", type=int, default=1, metavar="S", help="seed of the search (default 1)")
    p.add_argument("--resume", action="store_true", help="continue the search of the log in --out")
    p.add_argument("--t-end", type=float, help="end time of every run [s]")
    p.add_argument("--dt", type=float, help="step [s]")
    p.add_argument(
        "--preset",
        metavar="FILE",
        help="also write the tuned diagram here (it is always in --out as <figure>_tuned.yaml); "
        "only a new file, unless --force",
    )
    p.add_argument("--force", action="store_true", help="let --preset replace an existing file (no backup)")
    p.add_argument("--no-test", action="store_true", help="do not run the test-seed study of the result")
    p.add_argument("--workers", type=int, default=1, metavar="N", help="local processes for the test study")
    p.add_argument(
        "--threads",
        metavar="N",
        help="threads of each batch under the numba backend (default: the diagram's sim.threads, else 1)",
    )
    p.add_argument("--quiet", "-q", action="store_true", help="print only errors")
    p.add_argument(
        "--blocks", action="append", default=[], metavar="MODULE", help="import block types (repeatable)"
    )
    return p


def _check(args) -> None:
    bad = None
    if args.population < 5:
        bad = (
            f"--population {args.population}: differential evolution needs at least 5",
            "e.g. --population 8",
        )
    elif args.maxiter < 0:
        bad = (f"--maxiter {args.maxiter}: must be >= 0", "e.g. --maxiter 5")
    elif args.workers < 1:
        bad = (f"--workers {args.workers}: need at least 1", "e.g. --workers 2")
    elif not 0 <= args.de_seed < 2**32:
        bad = (f"--de-seed {args.de_seed}: must be 0 ... 2**32 - 1", "e.g. --de-seed 1")
    for name in ("t_end", "dt"):
        v = getattr(args, name)
        if bad is None and v is not None and not v > 0:
            bad = (f"--{name.replace('_', '-')} {v}: must be positive", "give a time in s")
    if bad:
        raise DiagramError(bad[0], file="<command line>", suggestion=bad[1])


def run_subcommand(args) -> int:
    """``blockrun tune ...``; DiagramError (exit 2) propagates to the caller."""
    _check(args)
    from ..backends import parse_threads

    threads = parse_threads(args.threads)

    def log(msg: str) -> None:
        if not args.quiet:
            print(msg, file=sys.stderr, flush=True)

    out = run_tune(
        args.study,
        args.out,
        train_seeds=args.seeds,
        test_seeds=args.test_seeds,
        maxiter=args.maxiter,
        population=args.population,
        de_seed=args.de_seed,
        resume=args.resume,
        t_end=args.t_end,
        dt=args.dt,
        preset=args.preset,
        force=args.force,
        test=not args.no_test,
        workers=args.workers,
        plugins=tuple(args.blocks or []),
        log=log,
        progress=not args.quiet,
        threads=threads,
    )
    if not args.quiet:
        print(
            f"best objective {out['objective']:.4f} on train seeds {out['train_seeds'][0]}-{out['train_seeds'][-1]}"
        )
        for k, v in out["best"].items():
            print(f"  {k} = {v:g}")
        print(f"  preset {out['preset']}")
        if "test" in out:
            print(out["test"]["table"])
        print(f"  wall {out['wall']:.1f} s")
    return 0
