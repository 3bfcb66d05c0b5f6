"""``blockrun compare A B [C ...]``: what a variant changed (issue 21).

Each argument is one run: a run folder (what ``blockrun DIAGRAM --out DIR`` writes: its
``results.npz`` holds every signal at every recorded step, its ``manifest.json`` the ``--set``
overrides, its ``.rrd`` the resolved parameters and ``sim:`` settings) or a ``.rrd`` recording
alone (read with :mod:`runner.recording.reader`; its rows are the recording's, at its rate).

The first run is the reference ``b``; every other run ``a`` is compared with it, signal by
signal, matched by public name (``ctrl.alpha``): the max absolute and relative difference, the
first time beyond tolerance (``numpy.isclose``: ``|a - b| <= atol + rtol |b|``, NaN equal to
NaN) and the RMS of the difference. Runs on other time grids are compared on the common time
range, interpolated linearly onto the reference's grid (the output says so); grids that do not
overlap are refused (exit 2).

Exit 0 when every compared signal is within tolerance, 1 when any is beyond it, 2 on bad input
(one line naming the file). The output folder (``--out``, default ``out/compare_<A>_<B>``) gets
``compare.rrd`` (every run's signals under ``/runs/<label>/...``, a blueprint overlaying the runs
per view of the diagram), ``compare.png`` (the same overlay) and ``compare.json`` (the report),
written through :class:`runner.outdir.OutputFolder`.
"""

from __future__ import annotations

import json
import math
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .errors import DiagramError
from .jsonutil import strict_dumps

__all__ = ["Run", "load_run", "compare_runs", "format_report", "add_subcommand", "run_subcommand"]

RTOL = 1e-5
ATOL = 1e-8
"""Default tolerances: numpy.isclose's."""

LABEL_KEYS = 4
"""A run's label names at most this many of the settings that differ."""


# ---------------------------------------------------------------------------------------------
# One run, as read from its folder or recording
# ---------------------------------------------------------------------------------------------


@dataclass
class Run:
    """One run's signals (one scenario: ``(T,)`` or ``(T, N)``) and what it was run with."""

    path: Path  # the argument as given
    name: str  # the folder's name, or the recording's file stem
    source: Path  # the file the signals come from (results.npz or the .rrd)
    t: np.ndarray
    signals: dict[str, np.ndarray]  # public name -> (T,) or (T, N)
    names: dict[str, list[str]]  # public name -> every name a view pattern may match
    settings: dict[str, Any]  # see _settings; None: not stored
    views: list[tuple[str, list[str]]] | None  # the diagram's views: (name, patterns)
    batch: int = 1
    steps: np.ndarray | None = None  # the runner step of each row
    label: str = ""  # set by compare_runs: what differs
    key: str = ""  # the label as an entity path part (/runs/<key>/...)
    notes: list[str] = field(default_factory=list)


def _bad(path, message: str, suggestion: str = "") -> DiagramError:
    return DiagramError(message, file=str(path), suggestion=suggestion)


def _static_docs(rrd: Path) -> dict[str, str]:
    """The static text documents of a recording (``/blockrun/meta`` ...), its series not decoded."""
    from rerun.chunk import RrdReader  # noqa: PLC0415

    docs: dict[str, str] = {}
    for ch in RrdReader(str(rrd)).stream():
        if not ch.is_static:
            continue
        rb = ch.to_record_batch()
        if "TextDocument:text" in rb.schema.names:
            docs[str(ch.entity_path)] = rb.column("TextDocument:text").to_pylist()[-1][-1]
    return docs


def _views_of(diagram_text: str | None, label: str) -> list[tuple[str, list[str]]] | None:
    """The ``views:`` of a diagram's YAML text, or None (no text, no views, unreadable)."""
    if not diagram_text:
        return None
    from .yamlio import parse  # noqa: PLC0415

    try:
        data = parse(diagram_text, label).data
    except DiagramError:
        return None
    views = data.get("views") if isinstance(data, dict) else None
    if not isinstance(views, list):
        return None
    out = []
    for v in views:
        if isinstance(v, dict) and isinstance(v.get("signals"), list):
            out.append((str(v.get("name", "")), [str(p) for p in v["signals"]]))
    return out or None


def _flat_params(params: dict[str, list[dict]] | None, variant: int) -> dict[str, Any] | None:
    """``{"k.k": 30.0, ...}``: a recording's resolved parameters of ``variant``."""
    if not isinstance(params, dict):
        return None
    out = {}
    for blk, per in params.items():
        if isinstance(per, list) and per:
            for k, v in (per[min(variant, len(per) - 1)] or {}).items():
                out[f"{blk}.{k}"] = v
    return out


def _settings(
    *,
    diagram=None,
    file=None,
    overrides=None,
    params=None,
    variant=None,
    seed=None,
    sim=None,
    t_end=None,
    dt=None,
    backend=None,
    status=None,
) -> dict[str, Any]:
    sim = sim or {}
    return {
        "diagram": diagram,
        "file": file,
        "overrides": overrides,  # the --set items (dict), None where not stored
        "params": params,  # resolved block parameters (flat dict), None where not stored
        "variant": variant,  # the sweep's parameters of the compared variant (batch runs)
        "seed": seed,
        "dt": sim.get("dt", dt),
        "t_end": sim.get("t_end", t_end),
        "solver": sim.get("solver"),
        "log_every": sim.get("log_every"),
        "backend": backend,
        "status": status,
    }


def _pick(arr: np.ndarray, variant: int) -> np.ndarray:
    """Variant ``variant`` of a results.npz array (its batch axis is always there)."""
    return np.asarray(arr, dtype=float)[:, variant]


def _check_variant(path, variant: int, batch: int, recorded: list[int] | None = None) -> None:
    have = recorded if recorded is not None else list(range(batch))
    if variant not in have:
        raise _bad(
            path,
            f"has no variant {variant} (batch of {batch}"
            + (f", recorded variants {', '.join(map(str, have))}" if recorded is not None else "")
            + ")",
            "choose one with --variant",
        )


def _load_folder(path: Path, variant: int) -> Run:
    """A run folder: the signals of results.npz; the settings from it, manifest.json and the .rrd."""
    from .results import Results  # noqa: PLC0415

    npz = path / "results.npz"
    rrds = sorted(p for p in path.glob("*.rrd") if p.is_file())
    if not npz.is_file():
        if len(rrds) == 1:
            run = _load_rrd(rrds[0], variant)
            run.path, run.name = path, path.name
            return run
        raise _bad(
            path,
            "is not a run folder (no results.npz" + (f", {len(rrds)} .rrd files)" if rrds else " or .rrd)"),
            "give a folder that blockrun DIAGRAM --out DIR wrote, or a .rrd file",
        )
    try:
        res = Results.load(npz)
    except Exception as e:  # noqa: BLE001 - any unreadable file is bad input
        raise _bad(npz, f"cannot be read ({type(e).__name__}: {e})", "run the diagram again") from None
    if res.t.ndim != 1 or any(np.asarray(a).shape[:1] != res.t.shape for a in res.signals.values()):
        raise _bad(npz, "holds arrays that do not match its time axis", "run the diagram again")
    variant = variant if res.batch > 1 else 0  # --variant picks within a batch; one scenario is itself
    _check_variant(npz, variant, res.batch)
    meta = res.meta or {}
    man = _read_manifest(path / "manifest.json")
    overrides = meta.get("overrides", man.get("overrides") if man else None)
    rec_meta, diagram_text = None, None
    if len(rrds) == 1:
        try:
            docs = _static_docs(rrds[0])
            rec_meta = json.loads(docs.get("/blockrun/meta", "null"))
            diagram_text = docs.get("/blockrun/diagram")
        except Exception:  # noqa: BLE001 - the recording only adds settings; results.npz is the run
            rec_meta = None
    rec_meta = rec_meta if isinstance(rec_meta, dict) else {}
    sim = rec_meta.get("sim") or meta.get("sim") or {}
    seeds = res.seeds or []
    dfile = meta.get("diagram_file") or rec_meta.get("file")
    if diagram_text is None and dfile:
        diagram_text = _read_text(Path(dfile))
    t = np.asarray(res.t, dtype=float)
    signals = {k: _pick(v, variant) for k, v in res.signals.items()}
    names = {k: [k] + [a for a, s in res.aliases.items() if s == k and a != k] for k in signals}
    vparams = res.variants[variant] if res.batch > 1 else None
    run = Run(
        path=path,
        name=path.name or str(path),
        source=npz,
        t=t,
        signals=signals,
        names=names,
        settings=_settings(
            diagram=res.name,
            file=dfile,
            overrides=overrides if isinstance(overrides, dict) else None,
            params=_flat_params(rec_meta.get("params"), variant),
            variant=vparams,
            seed=seeds[variant] if variant < len(seeds) else None,
            sim=sim,
            dt=res.dt,
            t_end=float(t[-1]) if len(t) and res.status == "ok" else None,
            backend=meta.get("backend", "python"),  # the Python engine's results name none
            status=res.status,
        ),
        views=_views_of(diagram_text, str(dfile or path)),
        batch=res.batch,
        steps=np.asarray(res.steps, dtype=np.int64).reshape(-1),
    )
    return run


def _read_manifest(p: Path) -> dict | None:
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def _read_text(p: Path) -> str | None:
    try:
        return p.read_text(encoding="utf-8") if p.is_file() and p.stat().st_size < (16 << 20) else None
    except (OSError, UnicodeDecodeError):
        return None


def _load_rrd(path: Path, variant: int) -> Run:
    """A recording alone: its series (at the recording's rate) and the settings it stores."""
    from .recording.reader import read_recording  # noqa: PLC0415

    try:
        rec = read_recording(path)
    except Exception as e:  # noqa: BLE001 - unreadable, truncated, not blockrun's
        msg = str(e).splitlines()[0] if str(e).strip() else type(e).__name__
        raise _bad(
            path, f"cannot be read as a blockrun recording ({msg})", "give a .rrd that blockrun wrote"
        ) from None
    meta = rec.meta
    recorded = [int(v) for v in meta.get("recorded_variants", [0])]
    batch = int(meta.get("batch", 1))
    variant = variant if batch > 1 else 0
    _check_variant(path, variant, batch, recorded)
    sim = meta.get("sim") or {}
    dt = float(sim.get("dt", 0.0))
    internal_aliases = meta.get("aliases") or {}
    t, t_steps = None, None
    signals, names = {}, {}
    for pub, d in (meta.get("signals") or {}).items():
        ent = (d.get("entities") or {}).get(str(variant))
        if ent is None or ent not in rec.series:
            continue
        steps, _ns, vals = rec.series[ent]
        ts = steps.astype(float) * dt  # the engine's formula for Results.t
        if t is None:
            t, t_steps = ts, steps
        elif len(ts) != len(t) or not np.array_equal(ts, t):
            raise _bad(path, f"holds signal {pub} on another time axis than the others", "record it again")
        signals[pub] = np.asarray(vals, dtype=float)
        internal = f"{d.get('block')}.{d.get('port')}"
        names[pub] = list(
            dict.fromkeys([pub, internal] + [a for a, s in internal_aliases.items() if s == internal])
        )
    if t is None:
        raise _bad(path, "holds no recorded signal", "give a recording with signals")
    run_doc = rec.run or {}
    variants = meta.get("variants") or [{}]
    seeds = meta.get("variant_seeds") or [meta.get("seed")]
    return Run(
        path=path,
        name=f"{path.parent.name}/{path.stem}" if path.parent.name else path.stem,
        source=path,
        t=t,
        signals=signals,
        names=names,
        settings=_settings(
            diagram=meta.get("name"),
            file=meta.get("file"),
            overrides=None,  # a recording does not store the --set items apart: its params do
            params=_flat_params(meta.get("params"), variant),
            variant=variants[variant] if batch > 1 and variant < len(variants) else None,
            seed=seeds[variant] if variant < len(seeds) else None,
            sim=sim,
            status=run_doc.get("status"),
        ),
        views=_views_of(rec.diagram, str(path)),
        batch=batch,
        steps=np.asarray(t_steps, dtype=np.int64),
        notes=[f"{path.name}: the recording's rows (rate {meta.get('rate_hz', '?'):g} Hz)"]
        if isinstance(meta.get("rate_hz"), (int, float))
        else [],
    )


def load_run(arg: str | Path, variant: int = 0) -> Run:
    """One run from a run folder or a ``.rrd`` file; :class:`DiagramError` (exit 2) otherwise."""
    path = Path(arg)
    if not path.exists():
        raise _bad(path, "does not exist", "give a run folder (blockrun DIAGRAM --out DIR) or a .rrd file")
    if path.is_dir():
        return _load_folder(path, variant)
    if path.suffix == ".rrd":
        return _load_rrd(path, variant)
    raise _bad(path, "is neither a run folder nor a .rrd file", "give the folder a run wrote, or its .rrd")


# ---------------------------------------------------------------------------------------------
# What differs between the runs
# ---------------------------------------------------------------------------------------------


def _fmt(v: Any) -> str:
    if isinstance(v, bool) or v is None:
        return repr(v) if v is not None else "?"
    if isinstance(v, float):
        return f"{v:.12g}"
    if isinstance(v, (int, str)):
        return str(v)
    return json.dumps(v, default=str)


def setting_rows(runs: list[Run]) -> list[tuple[str, str, list[Any]]]:
    """(key, how a label shows it, values per run) of every setting, flattened.

    ``param k.k`` (resolved parameters), ``--set k.k`` (the overrides), ``variant k.k`` (a
    sweep's), then seed, dt, t_end, solver, log_every, diagram, file, backend, status. A value
    not stored is None (``?``); an override a run did not give is ``(none)``.
    """
    rows: list[tuple[str, str, list[Any]]] = []
    for kind, what in (("params", "param"), ("overrides", "--set"), ("variant", "variant")):
        maps = [r.settings.get(kind) for r in runs]
        keys = list(dict.fromkeys(k for m in maps if isinstance(m, dict) for k in m))
        for k in keys:
            vals = [(m.get(k, "(none)") if isinstance(m, dict) else None) for m in maps]
            rows.append((f"{what} {k}", k + "={}", vals))
    for k, shown in (
        ("seed", "seed {}"),
        ("dt", "dt {}"),
        ("t_end", "t_end {}"),
        ("solver", "{}"),
        ("log_every", "log_every {}"),
        ("diagram", "{}"),
        ("file", "{}"),
        ("backend", "backend {}"),
        ("status", "{}"),
    ):
        rows.append((k, shown, [r.settings.get(k) for r in runs]))
    return rows


def _differs(vals: list[Any]) -> bool:
    """True when the runs that store the setting do not all agree on it."""
    known = [json.dumps(v, sort_keys=True, default=str) for v in vals if v is not None]
    return len(set(known)) > 1


LABEL_ORDER = (
    "param",
    "--set",
    "variant",
    "seed",
    "dt",
    "t_end",
    "solver",
    "log_every",
    "diagram",
    "backend",
)


def _safe_key(text: str) -> str:
    out = "".join(c if (c.isascii() and c.isalnum()) or c in "-_" else "_" for c in text)
    while "__" in out:
        out = out.replace("__", "_")
    return out.strip("_")[:60] or "run"


def label_runs(runs: list[Run]) -> list[tuple[str, list[Any]]]:
    """Give every run its label (what differs, else its folder name) and key; the differing rows."""
    rows = setting_rows(runs)
    diff = [(k, shown, vals) for k, shown, vals in rows if _differs(vals)]
    # a --set or a sweep's value of a parameter every run's resolved parameters hold, and hold
    # equal, labels nothing (the runs ran with the same value, given one way or another)
    same_param = {
        k.split(" ", 1)[1]
        for k, _s, v in rows
        if k.startswith("param ") and all(x is not None for x in v) and not _differs(v)
    }
    diff_l = [
        row
        for row in diff
        if not (row[0].startswith(("--set ", "variant ")) and row[0].split(" ", 1)[1] in same_param)
    ]

    def group(prefix: str) -> list:
        return [row for row in diff_l if row[0].startswith(prefix)]

    def known(kind: str) -> bool:
        return all(isinstance(r.settings.get(kind), dict) for r in runs)

    # the parameters as the user gave them (--set, then a sweep's), when every run stores them;
    # else the resolved ones
    if group("--set ") and known("overrides"):
        labelled = group("--set ")
    elif group("variant ") and known("variant"):
        labelled = group("variant ")
    else:
        labelled = group("param ")
    others = [
        row
        for row in diff_l
        if not row[0].startswith(("param ", "--set ", "variant ")) and row[0] not in ("file", "status")
    ]
    others.sort(key=lambda row: next((i for i, p in enumerate(LABEL_ORDER) if row[0].startswith(p)), 99))
    labelled = labelled + others
    labels = []
    for i, _r in enumerate(runs):
        parts = [
            (s.replace("={}", " default") if v[i] == "(none)" else s.format(_fmt(v[i])))
            for _k, s, v in labelled[:LABEL_KEYS]
            if v[i] is not None
        ]
        labels.append(", ".join(parts))
    if len(set(labels)) < len(labels) or not all(labels):
        labels = [r.name for r in runs]
    if len(set(labels)) < len(labels):
        labels = [f"{lab} #{i}" for i, lab in enumerate(labels)]
    from .yamlio import printable  # noqa: PLC0415

    labels = [printable(lab) for lab in labels]
    keys: list[str] = []
    for lab in labels:
        key = _safe_key(lab)
        while key in keys:
            key = f"{key}_{len(keys)}"
        keys.append(key)
    for r, lab, key in zip(runs, labels, keys):
        r.label, r.key = lab, key
    return [(k, v) for k, _s, v in diff]


# ---------------------------------------------------------------------------------------------
# Signal by signal
# ---------------------------------------------------------------------------------------------


def _grid_problem(t: np.ndarray) -> str | None:
    if t.ndim != 1 or len(t) == 0:
        return "has no time rows"
    if not np.all(np.isfinite(t)):
        return "has a time axis that is not finite"
    if len(t) > 1 and not np.all(np.diff(t) > 0):
        return "has a time axis that does not increase"
    return None


@dataclass
class Grid:
    """How run ``a`` meets the reference's grid: the rows of each compared, and how.

    ``same``: the same grid; ``subset``: the same times over the common range (``rows`` of the
    reference against ``run_rows`` of the run, no interpolation); otherwise the run is
    interpolated linearly onto the reference's ``rows``.
    """

    same: bool
    rows: np.ndarray  # indices into the reference grid
    lo: float
    hi: float
    run_rows: np.ndarray | None = None  # indices into the run's grid (same times), or None

    @property
    def interpolated(self) -> bool:
        return self.run_rows is None


def match_grid(ref: Run, run: Run) -> Grid:
    """The rows of ``ref``'s grid ``run`` is compared on; DiagramError when the grids cannot meet."""
    for r in (ref, run):
        why = _grid_problem(r.t)
        if why:
            raise _bad(r.source, why, "run it again")
    if len(ref.t) == len(run.t) and np.array_equal(ref.t, run.t):
        rows = np.arange(len(ref.t))
        return Grid(True, rows, float(ref.t[0]), float(ref.t[-1]), rows)
    lo, hi = max(ref.t[0], run.t[0]), min(ref.t[-1], run.t[-1])
    rows = np.flatnonzero((ref.t >= lo) & (ref.t <= hi))
    if len(rows) < 2 or len(run.t) < 2:
        raise DiagramError(
            f"the time grids of {ref.path} ([{ref.t[0]:g}, {ref.t[-1]:g}] s, {len(ref.t)} rows) and "
            f"{run.path} ([{run.t[0]:g}, {run.t[-1]:g}] s, {len(run.t)} rows) share fewer than two rows",
            file=str(run.path),
            suggestion="compare runs that cover a common time range",
        )
    run_rows = np.flatnonzero((run.t >= lo) & (run.t <= hi))
    exact = len(run_rows) == len(rows) and np.array_equal(run.t[run_rows], ref.t[rows])
    return Grid(False, rows, float(lo), float(hi), run_rows if exact else None)


def _as_columns(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    return a.reshape(len(a), -1)


def diff_signal(b: np.ndarray, a: np.ndarray, t: np.ndarray, rtol: float, atol: float) -> dict[str, Any]:
    """``a`` against the reference ``b`` (same rows, ``(T, N)``) at times ``t``.

    ``beyond`` where ``not numpy.isclose(a, b, rtol, atol, equal_nan=True)``; the absolute
    difference is 0 where ``a`` and ``b`` are equal (NaN and NaN, inf and inf), inf where one is
    not finite and they differ; the relative one divides it by ``|b|`` (0 over 0 is 0, x over 0
    inf).
    """
    with np.errstate(all="ignore"):
        same = (a == b) | (np.isnan(a) & np.isnan(b))
        d = np.abs(a - b)
        d = np.where(same, 0.0, np.where(np.isfinite(d), d, np.inf))
        rel = np.where(d == 0, 0.0, d / np.abs(b))
        rel = np.where(np.isnan(rel), np.inf, rel)
        beyond = ~np.isclose(a, b, rtol=rtol, atol=atol, equal_nan=True)
        rms = float(np.sqrt(np.mean(np.square(d)))) if d.size else 0.0
    out: dict[str, Any] = {
        "max_abs": float(d.max()) if d.size else 0.0,
        "max_abs_time": float(t[np.unravel_index(np.argmax(d), d.shape)[0]]) if d.size else None,
        "max_rel": float(rel.max()) if rel.size else 0.0,
        "rms": rms,
        "rows": int(len(t)),
        "beyond_rows": int(np.count_nonzero(beyond.any(axis=1))) if beyond.size else 0,
    }
    bad = np.flatnonzero(beyond.any(axis=1)) if beyond.size else np.array([], dtype=int)
    out["first_beyond"] = float(t[bad[0]]) if len(bad) else None
    out["beyond"] = bool(len(bad))
    return out


def _interp(run: Run, a: np.ndarray, t: np.ndarray) -> np.ndarray:
    cols = _as_columns(a)
    return np.column_stack([np.interp(t, run.t, cols[:, j]) for j in range(cols.shape[1])])


def compare_runs(runs: list[Run], rtol: float = RTOL, atol: float = ATOL) -> dict[str, Any]:
    """The report: the runs, what differs, and per signal and run the differences to the first."""
    if len(runs) < 2:
        raise DiagramError(
            "compare needs at least two runs", file="<command line>", suggestion="give A B [C ...]"
        )
    if not (rtol >= 0 and atol >= 0 and math.isfinite(rtol) and math.isfinite(atol)):
        raise DiagramError("--rtol and --atol must be finite and >= 0", file="<command line>")
    diff_rows = label_runs(runs)
    ref = runs[0]
    grids = [match_grid(ref, r) for r in runs[1:]]
    all_names = list(dict.fromkeys(n for r in runs for n in r.signals))
    common = [n for n in all_names if all(n in r.signals for r in runs)]
    only = {n: [r.label for r in runs if n in r.signals] for n in all_names if n not in common}
    if not common:
        raise DiagramError(
            f"{ref.path} and the other runs have no signal in common: nothing to compare",
            file=str(ref.path),
            suggestion="compare runs of the same diagram",
        )
    rows = []
    for name in common:
        b_all = _as_columns(ref.signals[name])
        for r, g in zip(runs[1:], grids):
            t = ref.t[g.rows]
            a_raw = _as_columns(r.signals[name])
            row = {"signal": name, "run": r.label, "reference": ref.label}
            if a_raw.shape[1] != b_all.shape[1]:
                row.update({"beyond": True, "shape": f"width {a_raw.shape[1]} against {b_all.shape[1]}"})
                rows.append(row)
                continue
            a = a_raw[g.run_rows] if g.run_rows is not None else _interp(r, a_raw, t)
            row.update(diff_signal(b_all[g.rows], a, t, rtol, atol))
            rows.append(row)
    settings = {}
    for k, vals in diff_rows:
        settings[k] = vals
    same = {
        k: v[0]
        for k, _s, v in setting_rows(runs)
        if not _differs(v)
        and any(x is not None for x in v)
        and not k.startswith(("param ", "--set ", "variant "))
    }
    grid_text = []
    for i, (r, g) in enumerate(zip(runs[1:], grids), start=1):
        if g.same:
            grid_text.append(f"[{i}] has the same time grid as [0] ({len(ref.t)} rows)")
        elif not g.interpolated:
            grid_text.append(
                f"[{i}] ({len(r.t)} rows) has the times of [0] ({len(ref.t)} rows) over the common range "
                f"[{g.lo:g}, {g.hi:g}] s: compared on those {len(g.rows)} rows"
            )
        else:
            grid_text.append(
                f"[{i}] ({len(r.t)} rows) is on another time grid than [0] ({len(ref.t)} rows): interpolated "
                f"linearly onto [0]'s grid, {len(g.rows)} rows in the common range [{g.lo:g}, {g.hi:g}] s"
            )
    beyond = sum(1 for row in rows if row.get("beyond"))
    return {
        "reference": ref.label,
        "runs": [
            {
                "label": r.label,
                "key": r.key,
                "path": str(r.path),
                "source": str(r.source),
                "rows": int(len(r.t)),
                "batch": r.batch,
                "notes": r.notes,
            }
            for r in runs
        ],
        "differs": settings,
        "same": same,
        "grids": grid_text,
        "interpolated": any(g.interpolated for g in grids),
        "grid_match": [
            {
                "run": r.label,
                "how": "same grid" if g.same else ("same times" if not g.interpolated else "interpolated"),
                "range": [g.lo, g.hi],
                "rows": int(len(g.rows)),
            }
            for r, g in zip(runs[1:], grids)
        ],
        "rtol": rtol,
        "atol": atol,
        "signals": rows,
        "only_in": only,
        "beyond": beyond,
        "exit": 1 if beyond else 0,
    }


# ---------------------------------------------------------------------------------------------
# Text and JSON
# ---------------------------------------------------------------------------------------------


def _num(v: Any, spec: str = ".4g") -> str:
    if v is None:
        return "-"
    return format(v, spec) if isinstance(v, float) and math.isfinite(v) else str(v)


def format_report(rep: dict[str, Any], variant: int = 0) -> str:
    """The text the command prints: what differs, the grids, the table per signal, the verdict."""
    lines = [f"compare: {len(rep['runs'])} runs, reference '{rep['reference']}'"]
    for i, r in enumerate(rep["runs"]):
        batch = f" (variant {variant} of a batch of {r['batch']})" if r["batch"] > 1 else ""
        lines.append(f"  [{i}] {r['label']}: {r['source']}{batch}")
        lines.extend(f"      {n}" for n in r["notes"])
    if rep["differs"]:
        lines.append("differs:")
        width = max(len(k) for k in rep["differs"])
        for k, vals in rep["differs"].items():
            lines.append(f"  {k:{width}s}  " + " | ".join(_fmt(v) for v in vals))
    else:
        lines.append("differs: nothing the runs store (diagram, --set, parameters, seed, sim settings)")
    if rep["same"]:
        lines.append("same: " + ", ".join(f"{k} {_fmt(v)}" for k, v in rep["same"].items() if k != "file"))
    lines.extend(f"time grid: {g}" for g in rep["grids"])
    lines.append(
        f"tolerance: |a - b| <= atol + rtol |b| (numpy.isclose), rtol {rep['rtol']:g}, atol {rep['atol']:g}, "
        f"b = '{rep['reference']}'"
    )
    sw = max([6] + [len(r["signal"]) for r in rep["signals"]])
    rw = max([3] + [len(r["run"]) for r in rep["signals"]])
    lines.append(
        f"  {'signal':{sw}s}  {'run':{rw}s}  {'max |a-b|':>11s} {'max rel':>11s} {'first t beyond':>15s}"
        f" {'rms':>11s}"
    )
    for r in rep["signals"]:
        if "shape" in r:
            lines.append(f"  {r['signal']:{sw}s}  {r['run']:{rw}s}  not compared: {r['shape']}  BEYOND")
            continue
        mark = "  BEYOND" if r["beyond"] else ""
        lines.append(
            f"  {r['signal']:{sw}s}  {r['run']:{rw}s}  {_num(r['max_abs']):>11s} {_num(r['max_rel']):>11s}"
            f" {_num(r['first_beyond'], '.6g'):>15s} {_num(r['rms']):>11s}{mark}"
        )
    for name, where in rep["only_in"].items():
        lines.append(f"  {name}: only in {', '.join(where)} (not compared)")
    n = len(rep["signals"])
    if rep["beyond"]:
        lines.append(f"result: {rep['beyond']} of {n} comparisons beyond tolerance (exit 1)")
    else:
        lines.append(f"result: all {n} comparisons within tolerance (exit 0)")
    for k, v in (rep.get("files") or {}).items():
        lines.append(f"  {k}: {v}")
    lines.extend(f"  {w}" for w in rep.get("warnings", []))
    from .yamlio import printable  # noqa: PLC0415 - paths, labels and --set text reach a terminal

    return "\n".join(printable(ln) for ln in lines)


def report_json(rep: dict[str, Any]) -> str:
    return strict_dumps(rep, indent=1)


# ---------------------------------------------------------------------------------------------
# The command
# ---------------------------------------------------------------------------------------------


def add_subcommand(sub) -> None:
    p = sub.add_parser(
        "compare",
        help="compare runs (run folders or .rrd files) signal by signal: what a variant changed",
        description="Compare runs signal by signal against the first (the reference): max absolute "
        "and relative difference, first time beyond tolerance, RMS. Exit 0 within tolerance, 1 beyond, "
        "2 bad input. Writes an overlay recording, PNG and JSON report under --out.",
    )
    p.add_argument(
        "runs", nargs="+", metavar="RUN", help="a run folder (blockrun DIAGRAM --out DIR) or a .rrd file"
    )
    p.add_argument("--rtol", type=float, default=RTOL, help=f"relative tolerance (default {RTOL:g})")
    p.add_argument("--atol", type=float, default=ATOL, help=f"absolute tolerance (default {ATOL:g})")
    p.add_argument(
        "--variant",
        type=int,
        default=0,
        help="the variant of each batch (sweep) run to compare (default 0); a run of one scenario is compared as it is",
    )
    p.add_argument("--out", help="output folder (default out/compare_<A>_<B>)")
    p.add_argument("--json", action="store_true", help="print the report as JSON instead of the table")
    p.add_argument("--no-files", action="store_true", help="write nothing (no recording, PNG or report)")


def default_name(runs: list[Run]) -> str:
    """``compare_<A>_<B>`` (``_and_N_more``) from the runs' names, as a plain word."""
    from .outdir import MAX_NAME  # noqa: PLC0415

    parts = [_safe_key(r.name).replace("-", "_") for r in runs[:2]]
    name = "compare_" + "_".join(parts)
    if len(runs) > 2:
        name += f"_and_{len(runs) - 2}_more"
    return name[:MAX_NAME].rstrip("_")


def _input_dirs(runs: list[Run]) -> list[str]:
    return [os.path.realpath(r.path if r.path.is_dir() else r.path.parent) for r in runs]


def write_outputs(
    runs: list[Run], rep: dict[str, Any], out: str | None, command: list[str]
) -> dict[str, str]:
    """compare.rrd, compare.png and compare.json into the output folder (one commit); their paths."""
    from . import __version__  # noqa: PLC0415
    from .outdir import OutputFolder, resolve_out_dir  # noqa: PLC0415
    from .yamlio import printable  # noqa: PLC0415

    folder = resolve_out_dir("out", default_name(runs), out)
    real = os.path.realpath(folder)
    if real in _input_dirs(runs):
        raise DiagramError(
            "is the folder of a compared run (writing there would replace its files)",
            file=str(folder),
            suggestion="choose another --out",
        )
    from .compare_plot import write_overlay_png, write_overlay_rrd  # noqa: PLC0415

    files: dict[str, str] = {}
    warnings: list[str] = []
    try:
        with OutputFolder(folder, command=command, version=__version__) as of:
            tmp = of.reserve("compare.rrd")
            try:
                write_overlay_rrd(runs, rep, tmp)
                of.done("compare.rrd")
                files["recording"] = str(folder / "compare.rrd")
            except OSError:
                raise
            except Exception as e:  # noqa: BLE001 - the numbers stand without the recording
                of.discard("compare.rrd")
                warnings.append(f"recording not written: {type(e).__name__}: {e}")
            try:
                with of.atomic("compare.png") as png:
                    write_overlay_png(runs, png)
                files["plot"] = str(folder / "compare.png")
            except OSError:
                raise
            except Exception as e:  # noqa: BLE001
                warnings.append(f"plot not written: {type(e).__name__}: {e}")
            files["report"] = str(folder / "compare.json")
            rep["files"], rep["warnings"] = files, warnings
            of.write_text("compare.json", report_json(rep) + "\n")
            of.commit(
                status="beyond tolerance" if rep["beyond"] else "within tolerance",
                runs=[str(r.path) for r in runs],
            )
    except OSError as e:
        raise DiagramError(
            f"cannot be written ({printable(e.strerror or str(e))})",
            file=str(folder),
            suggestion="free some space or choose another --out",
        ) from None
    return files


def run_subcommand(args) -> int:
    if len(args.runs) < 2:
        raise DiagramError(
            "compare needs at least two runs",
            file="<command line>",
            suggestion="blockrun compare A B [C ...]",
        )
    if args.variant < 0:
        raise DiagramError("--variant must be >= 0", file="<command line>")
    runs = [load_run(a, args.variant) for a in args.runs]
    rep = compare_runs(runs, rtol=args.rtol, atol=args.atol)
    if not args.no_files:
        write_outputs(runs, rep, args.out, list(sys.argv))
    if args.json:
        print(report_json(rep))
    else:
        print(format_report(rep, args.variant))
    return rep["exit"]
