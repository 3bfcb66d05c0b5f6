"""From a loaded study to chunks: each variant checked against the diagram, seeds cut into batches.

A chunk is one variant on a block of consecutive seeds (``chunk:`` of them, the last block
shorter), run as ONE batch: the diagram with the variant's overrides and a ``zip`` sweep over
``sim.seed``. The cut depends on the study alone, never on the number of workers, so the numbers
are the same however the chunks are spread.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field
from typing import Any

from .. import __version__
from ..errors import DiagramError
from .measures import CAR_PORTS, MEASURES, bump_window, check_wk
from .spec import Study, Variant

__all__ = ["ChunkTask", "Plan", "make_plan"]

CAR_TYPES = ("quarter_car", "hydraulic_quarter_car")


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
    car: dict[str, str]  # role -> signal of the controlled car (acc, defl, tyre, alpha)
    passive: dict[str, str]  # role -> signal of the passive car
    measures: tuple[str, ...]
    windows: dict[str, tuple[float, float]]
    limits: dict[str, float]
    plugins: tuple[str, ...] = ()
    threads: int = 1  # of a batch under the numba backend; no number depends on it (not in key)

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


def _drives_zero(system, car: str) -> bool:
    src = system.driver_of().get((car, "u"))
    if src is None or system.blocks[src[0]].type_name != "constant":
        return False
    return all(float(p.value) == 0.0 for p in system.block_params[src[0]])


def _cars(study: Study, system) -> tuple[str, str]:
    """(controlled car, passive car): the study's names, else the diagram's metrics, else guessed."""
    spec, metrics = study.spec, system.metrics or {}
    cars = [n for n, b in system.blocks.items() if b.type_name in CAR_TYPES]
    base = (
        spec.baseline or metrics.get("baseline") or next((c for c in cars if _drives_zero(system, c)), None)
    )
    car = spec.car or (metrics.get("cars") or [None])[0] or next((c for c in cars if c != base), None)
    for role, name, key in (("passive", base, "baseline"), ("controlled", car, "car")):
        if name is None or name not in cars:
            raise _err(
                study,
                f"the {role} car {name!r} is no quarter car of {study.diagram_label}",
                (key,),
                f"name it with {key}: (cars: {', '.join(cars) or 'none'})",
            )
    return car, base


def _alpha_signal(study: Study, system) -> str | None:
    alpha = study.spec.alpha or (system.metrics or {}).get("alpha")
    if alpha is None:
        cands = sorted(a for a in system.aliases if a.rsplit(".", 1)[-1] == "alpha")
        alpha = cands[0] if cands else None
    return alpha


def _windows(study: Study, system, v: Variant) -> dict[str, tuple[float, float]]:
    out = {}
    for name, w in study.spec.windows.items():
        if not isinstance(w, str):
            out[name] = (float(w[0]), float(w[1]))
            continue
        blocks = [n for n, b in system.blocks.items() if b.type_name == "bump_road"]
        block = w if w in blocks else (blocks[0] if w == "bumps" and len(blocks) == 1 else None)
        if block is None:
            raise _err(
                study,
                f"window {name}: {w!r} is no bump_road block of {study.diagram_label}",
                ("windows", name),
                f"bump_road blocks: {', '.join(blocks) or 'none'}; or give [t0, t1]",
            )
        out[name] = bump_window(system.block_params[block][0])
    return out


def _signals(study: Study, system, car: str, base: str) -> tuple[dict, dict]:
    roles = {MEASURES[m].role for m in study.spec.measures}
    car_sig = {r: f"{car}.{CAR_PORTS[r]}" for r in roles if r in CAR_PORTS}
    base_sig = {r: f"{base}.{CAR_PORTS[r]}" for r in roles if r in CAR_PORTS}
    if "alpha" in roles:
        alpha = _alpha_signal(study, system)
        if alpha is None:
            raise _err(
                study,
                "an alpha measure is asked for, but the diagram has no alpha signal",
                ("alpha",),
                "name it with alpha: (e.g. ctrl.alpha)",
            )
        car_sig["alpha"] = alpha
    names = {f"{b}.{q.name}" for b, blk in system.blocks.items() for q in blk.outputs} | set(system.aliases)
    for sig in list(car_sig.values()) + list(study.spec.limits):
        if sig not in names:
            where = ("limits", sig) if sig in study.spec.limits else ("alpha",)
            raise _err(
                study,
                f"signal {sig!r} is no output of {study.diagram_label}",
                where,
                "use block.port (or a subsystem output)",
            )
    return car_sig, base_sig


def _fingerprint(study: Study, system, v: Variant, seeds, t_end, dt, windows, plugins, signals) -> str:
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
    check_wk(spec.measures, study.file, study.lines.line(("measures",)))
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
        car, base = _cars(study, system)
        car_sig, base_sig = _signals(study, system, car, base)
        wins = _windows(study, system, v)
        plan.windows[v.name] = wins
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
                    wins,
                    dict(spec.limits),
                    tuple(plugins),
                    plan.threads,
                )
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
