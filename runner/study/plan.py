"""From a loaded study to chunks: each variant checked against the diagram, seeds cut into batches.

A chunk is one variant on a block of consecutive seeds (``chunk:`` of them, the last block
shorter), run as ONE batch: the diagram with the variant's overrides and a ``zip`` sweep over
``sim.seed``. The cut depends on the study alone, never on the number of workers, so the numbers
are the same however the chunks are spread.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field, replace
from typing import Any

from .. import __version__
from ..errors import DiagramError
from ..measures import BindingError, get_measure, resolve_roles, resolve_window
from .spec import Study, Variant

__all__ = ["ChunkTask", "Plan", "make_plan"]


@dataclass(frozen=True)
class ChunkTask:
    """Everything a worker needs to run one chunk: plain data only (pickles for Dask)."""

    key: str  # fingerprint of what the numbers depend on
    variant: str
    index: int  # the chunk's number within its variant
    diagram: str  # absolute path of the diagram file
    label: str  # the diagram as the user names it (messages)
    sets: dict[str, Any]
    seeds: tuple[int, ...]
    t_end: float | None
    dt: float | None
    car: dict[str, str]  # role -> signal of the measured run (acc, defl, ..., signal, reference)
    passive: dict[str, str]  # role -> signal of the passive run on the same road (may be empty)
    measures: tuple[str, ...]
    windows: dict[str, tuple[float, float]]
    limits: dict[str, float]
    plugins: tuple[str, ...] = ()
    threads: int = 1  # of a batch under the numba backend; no number depends on it (not in key)
    objective: dict[str, float] = field(default_factory=dict)  # the terms within the run (Plan.objective)

    @property
    def file_name(self) -> str:
        return f"{self.variant}__{self.index:04d}.json"

    @property
    def log(self) -> list[str]:
        return sorted(set(self.car.values()) | set(self.passive.values()) | set(self.limits))


@dataclass
class Plan:
    study: Study
    seeds: list[int]
    t_end: float | None
    dt: float | None
    windows: dict[str, dict[str, tuple[float, float]]]  # variant -> resolved windows
    tasks: list[ChunkTask] = field(default_factory=list)
    sim: dict[str, Any] = field(default_factory=dict)  # t_end, dt, solver of the runs
    threads: int = 1  # of each batch (1 under the Python backend)
    notes: list[str] = field(default_factory=list)  # said once by the caller
    objective: dict[str, float] = field(default_factory=dict)  # the terms computed (see make_plan)


def _err(study: Study, msg: str, loc: tuple, sugg: str) -> DiagramError:
    path = ".".join(str(p) for p in loc)
    return DiagramError(msg, file=study.file, path=path, line=study.lines.line(loc), suggestion=sugg)


def _load_variant(study: Study, v: Variant, t_end, dt):
    from ..api import load

    try:
        return load(study.diagram_path, sets=v.sets, t_end=t_end, dt=dt, label=study.diagram_label)
    except DiagramError as e:
        where = f"{e.file}: {e.path}" if e.path else e.file
        raise _err(
            study,
            f"variant {v.name}: {e.message} (in {where})",
            ("variants", v.family),
            e.suggestion or "fix the override",
        ) from None


def _binding_error(study: Study, e: BindingError, where: str) -> DiagramError:
    loc = (e.key,) if e.key in type(study.spec).model_fields else ()
    return _err(study, f"{where}{e.message} ({study.diagram_label})", loc or ("measures",), e.suggestion)


def _windows(study: Study, system, v: Variant) -> dict[str, tuple[float, float]]:
    out = {}
    for name, w in study.spec.windows.items():
        if not isinstance(w, str):
            out[name] = (float(w[0]), float(w[1]))
            continue
        try:
            out[name] = tuple(float(x) for x in resolve_window(system, w))
        except BindingError as e:
            raise _err(
                study, f"window {name}: {e.message} {study.diagram_label}", ("windows", name), e.suggestion
            ) from None
    return out


def _signals(study: Study, system) -> tuple[dict, dict]:
    """(role -> signal of the measured run, role -> signal of the passive run), every one checked."""
    spec = study.spec
    roles = {r for m in spec.measures for r in get_measure(m).roles}
    hints = {"car": spec.car, "baseline": spec.baseline, "alpha": spec.alpha}
    try:
        b = resolve_roles(system, roles, spec.signals, hints)
    except BindingError as e:
        raise _binding_error(study, e, "") from None
    names = set(system.signal_names()) if hasattr(system, "signal_names") else set()
    names |= {f"{b_}.{q.name}" for b_, blk in system.blocks.items() for q in blk.outputs} | set(
        system.aliases
    )

    def where(role: str) -> tuple:  # the study key that named the signal
        if role in spec.signals:
            return ("signals", role)
        return ("alpha",) if role == "alpha" and spec.alpha else ("measures",)

    checks = [(s, where(r)) for r, s in b.run.items()]
    checks += [(s, ("measures",)) for s in b.passive.values()]
    checks += [(s, ("limits", s)) for s in spec.limits]
    for sig, loc in checks:
        if sig not in names:
            raise _err(
                study,
                f"signal {sig!r} is no output of {study.diagram_label}",
                loc,
                "use block.port (or a subsystem output)",
            )
    return b.run, b.passive


def _check_windows(study: Study, wins: dict, t_run: float, shortened: bool, plan: Plan) -> dict:
    """Windows within the run: an error, or with ``--t-end`` a note and the window's terms dropped."""
    keep = {}
    for name, (w0, w1) in wins.items():
        if w1 <= t_run + 1e-9:
            keep[name] = (w0, w1)
            continue
        if not shortened:
            raise _err(
                study,
                f"window {name} [{w0:g}, {w1:g}] s ends after the run's end t_end = {t_run:g} s",
                ("windows", name),
                "end the window by t_end, or raise t_end (the study's t_end: or the diagram's sim.t_end)",
            )
        note = (
            f"note: window {name} [{w0:g}, {w1:g}] s ends after --t-end {t_run:g} s: its measures are left out"
            + (
                ", and its objective terms dropped"
                if any(k.startswith(name + ".") for k in study.spec.objective)
                else ""
            )
        )
        if note not in plan.notes:
            plan.notes.append(note)
    return keep


def _bounds(study: Study, n_seeds: int, size: int, steps: int, n_log: int) -> None:
    bd = study.spec.bounds
    runs = n_seeds * len(study.variants)
    if runs * steps > bd.scenario_steps:
        raise _err(
            study,
            f"{runs} runs x {steps} steps = {runs * steps:.3g} scenario-steps passes "
            f"bounds.scenario_steps = {bd.scenario_steps:.3g}",
            ("bounds",),
            "run fewer seeds or a shorter t_end, or raise bounds: {scenario_steps: N}",
        )
    mb = min(size, n_seeds) * (steps + 1) * max(1, n_log) * 8 / 1e6
    if mb > bd.chunk_mb:
        raise _err(
            study,
            f"a chunk of {min(size, n_seeds)} seeds records {n_log} signals x {steps + 1} samples = "
            f"{mb:.0f} MB, more than bounds.chunk_mb = {bd.chunk_mb:g}",
            ("chunk",),
            "lower chunk: (or --chunk), or raise bounds: {chunk_mb: N}",
        )


def _fingerprint(study: Study, system, v: Variant, seeds, t_end, dt, windows, plugins, signals) -> str:
    from ..diagram.datafile import data_digests

    data = {
        "version": __version__,
        "signals": signals,
        "sources": sorted(system.sources.values()),
        "sets": v.sets,
        "seeds": list(seeds),
        "t_end": t_end,
        "dt": dt,
        "measures": study.spec.measures,
        "windows": windows,
        "limits": study.spec.limits,
        "plugins": list(plugins),
        **({"data": digests} if (digests := data_digests(system)) else {}),  # from_file contents
    }
    blob = json.dumps(data, sort_keys=True, default=str).encode()
    return hashlib.sha256(blob).hexdigest()[:20]


def make_plan(
    study: Study,
    seeds: list[int],
    *,
    t_end: float | None = None,
    dt: float | None = None,
    chunk: int | None = None,
    plugins: tuple[str, ...] = (),
    threads: int | None = None,
) -> Plan:
    """Check every variant against the diagram and cut the seeds into chunks.

    ``threads`` (default: the diagram's ``sim.threads``) is each batch's thread count under the
    numba backend; under the Python backend it is 1, with one note in ``plan.notes``.

    Raises DiagramError (exit 2) for a bad override, car, window, signal or a diagram that
    sweeps already.
    """
    spec = study.spec
    t_end = t_end if t_end is not None else spec.t_end
    dt = dt if dt is not None else spec.dt
    size = chunk or spec.chunk
    shortened = t_end is not None and t_end != spec.t_end  # --t-end: windows past it are dropped
    plan = Plan(study, list(seeds), t_end, dt, {})
    for v in study.variants:
        system = _load_variant(study, v, t_end, dt)
        if getattr(getattr(system, "spec", None), "sweep", None) is not None or system.batch != 1:
            raise _err(
                study,
                f"the diagram {study.diagram_label} has a sweep: section",
                ("diagram",),
                "a study sweeps the seeds itself: use a diagram without sweep:",
            )
        plan.sim = {"t_end": system.sim.t_end, "dt": system.sim.dt, "solver": system.sim.solver}
        car_sig, base_sig = _signals(study, system)
        wins = _check_windows(study, _windows(study, system, v), float(system.sim.t_end), shortened, plan)
        plan.windows[v.name] = wins
        steps = round(system.sim.t_end / system.sim.dt)
        logged = set(car_sig.values()) | set(base_sig.values()) | set(spec.limits)
        _bounds(study, len(seeds), size, steps, len(logged))
        plan.threads = _threads(system, threads, plan.notes)
        for i in range(0, len(seeds), size):
            block = tuple(seeds[i : i + size])
            key = _fingerprint(study, system, v, block, t_end, dt, wins, plugins, [car_sig, base_sig])
            plan.tasks.append(
                ChunkTask(
                    key,
                    v.name,
                    i // size,
                    str(study.diagram_path),
                    study.diagram_label,
                    dict(v.sets),
                    block,
                    t_end,
                    dt,
                    car_sig,
                    base_sig,
                    tuple(spec.measures),
                    dict(wins),
                    dict(spec.limits),
                    tuple(plugins),
                    plan.threads,
                )
            )
    first = study.variants[0].name
    plan.objective = {
        k: w for k, w in spec.objective.items() if k.split(".", 1)[0] in (*plan.windows[first], "all")
    }
    plan.tasks = [replace(t, objective=dict(plan.objective)) for t in plan.tasks]
    if spec.objective and not plan.objective:
        raise _err(
            study,
            f"every objective term reads a window past the run's end t_end = {plan.sim['t_end']:g} s",
            ("objective",),
            "raise --t-end, or give the study an objective term in a window within the run",
        )
    return plan


def _threads(system, threads: int | None, notes: list[str]) -> int:
    """The threads of a batch: ``threads``, else ``sim.threads``; 1 under the Python backend."""
    from ..backends import chosen_backend, chosen_threads

    n = chosen_threads(system, threads)
    if n > 1 and chosen_backend(system) == "python":
        note = f"note: threads {n} not used: the Python backend runs on one thread"
        if note not in notes:
            notes.append(note)
        return 1
    return n


def task_dict(task: ChunkTask) -> dict[str, Any]:
    """The task as JSON-able data (saved beside its results)."""
    return asdict(task)
