"""The quarter-car report: the paper's measures and its figure layout, after a run (domain code).

Registered with the framework as a post-run report (:func:`runner.report.register_report`) and
as the owner of the ``metrics:`` section (:func:`runner.diagram.register_section`), through the
same ``blockrun.blocks`` entry point a user's block package uses.

Quarter-car measures (paper, section 1 for comfort and working space; paper-notes for the tyre)::

    acc_rms     RMS body acceleration zs''                       (comfort)       m/s^2
    defl_rms    RMS suspension deflection zs - zus               (working space) m
    defl_peak   max |zs - zus|                                                   m
    tire_rms    RMS dynamic tyre force Kus (zus - zr)            (road holding)  N
    load_ratio  tire_rms / ((ms + mus) g)                                        -

each also as a relative change against the baseline (passive) car on the same road and seed,
plus the range and mean of alpha and its mean in named time windows. Further statistics of any
signal (``rms``, ``peak``, ``mean``, ``max``, ``min``, ``std``) and, for sweeps, a linear fit of a
statistic against the swept parameter (slope, intercept, R^2, spread of stat / x).

The ``metrics:`` section of a diagram (validated at load; every key optional)::

    metrics:
      baseline: passive            # the reference car (default: a car whose u is a constant 0)
      cars: [car]                  # the compared cars (default: every other quarter car)
      alpha: ctrl.alpha            # the alpha signal (default: a signal named *.alpha)
      window: [1.0, 10.0]          # averaging window of every measure, s (default: the whole run)
      windows: {plain: [0, 7], bumps: bumps, after: after_bumps}   # mean alpha in each; by
                                   # name (bumps, before_bumps, after_bumps) from the bump road,
                                   # or in s (a window named bumps off the bumps gets a note)
      stats: {f_peak: {signal: ctrl.f, stat: peak, window: [1, 4]}}
      fit: {x: road.h, y: [f_peak]}                   # sweeps: stat against the swept parameter
      plot: auto                   # auto | paper | sweep | none

Without a section, diagrams holding quarter cars get the default measures. ``after_run`` never
lets a missing signal or a failed plot break a run: it reports what it could not do.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import AfterValidator, BaseModel, ConfigDict, Field, ValidationError, model_validator

from runner.diagram import System, register_section
from runner.diagram.source import Wording, from_validation
from runner.errors import DiagramError
from runner.jsonutil import json_default
from runner.measures import (
    Binding,
    BindingError,
    Samples,
    get_measure,
    register_measure,
    register_roles,
    register_window,
)
from runner.report import ReportOutput, plot_line, register_report, save_figure

__all__ = [
    "MetricsSpec",
    "compute_metrics",
    "format_table",
    "write_plots",
    "after_run",
    "rms",
    "linear_fit",
    "CAR_TYPES",
    "G",
]

G = 9.81  # m/s^2, for the dynamic load ratio
CAR_TYPES = ("quarter_car", "hydraulic_quarter_car")
CAR_SIGNALS = ("zs_ddot", "deflection", "tire_force")

MEASURES = (  # key, label, unit
    ("acc_rms", "RMS body acceleration", "m/s^2"),
    ("defl_rms", "RMS deflection", "m"),
    ("defl_peak", "peak deflection", "m"),
    ("tire_rms", "RMS dynamic tyre force", "N"),
    ("load_ratio", "dynamic load ratio", "-"),
)

PASSIVE_COLOR, ADAPTIVE_COLOR = "tab:blue", "tab:red"  # the paper's Figs 7-9


# ---------------------------------------------------------------------------------------------
# The section
# ---------------------------------------------------------------------------------------------


def _ordered_window(v: tuple[float, float] | None) -> tuple[float, float] | None:
    if v is not None and not v[0] < v[1]:
        raise ValueError(f"window start {v[0]} must be below its end {v[1]}")
    return v


Window = Annotated[tuple[float, float], AfterValidator(_ordered_window)]


BumpWindow = Literal["bumps", "before_bumps", "after_bumps"]
"""A window named by the bump road: from the first bump's start to the last one's end, before it,
or after it (to the end of the run); follows edits of the bumps."""

BUMP_TOLERANCE = 1e-3
"""s: a numeric window named ``bumps`` further than this from the bump road's span gets a note."""


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid")


class StatSpec(_Model):
    signal: str
    stat: Literal["rms", "peak", "mean", "max", "min", "std"] = "rms"
    window: Window | None = None


class FitSpec(_Model):
    x: str = Field(description="the swept parameter (block.param)")
    y: list[str] = Field(description="names of stats to fit against x")


class MetricsSpec(_Model):
    baseline: str | None = None
    cars: list[str] | None = None
    alpha: str | None = None
    window: Window | None = None
    windows: dict[str, Window | BumpWindow] = Field(default_factory=dict)
    stats: dict[str, StatSpec] = Field(default_factory=dict)
    fit: FitSpec | None = None
    plot: Literal["auto", "paper", "sweep", "none"] = "auto"

    @model_validator(mode="after")
    def _fit_names(self):
        if self.fit is not None:
            for y in self.fit.y:
                if y not in self.stats:
                    raise ValueError(
                        f"fit.y names {y!r}, which is not under stats "
                        f"({', '.join(self.stats) or 'none defined'})"
                    )
        return self


def _signal_names(system: System) -> list[str]:
    return system.signal_names()


def _is_car(system: System, name: str) -> bool:
    b = system.blocks.get(name)
    return b is not None and b.type_name in CAR_TYPES


def _drives_zero(system: System, car: str) -> bool:
    """The car's ``u`` is driven by a constant block of value 0 (a passive car)."""
    src = system.driver_of().get((car, "u"))
    if src is None:
        return False
    b = system.blocks[src[0]]
    if b.type_name != "constant":
        return False
    return all(float(p.value) == 0.0 for p in system.block_params[src[0]])


def resolve(system: System) -> tuple[MetricsSpec, str | None, list[str], str | None]:
    """(spec, baseline, cars, alpha signal) with the defaults filled in (no validation errors)."""
    spec = MetricsSpec.model_validate(system.metrics or {})
    all_cars = [n for n in system.blocks if _is_car(system, n)]
    baseline = spec.baseline
    if baseline is None:
        passive = [c for c in all_cars if _drives_zero(system, c)]
        baseline = passive[0] if passive else None
    cars = spec.cars if spec.cars is not None else [c for c in all_cars if c != baseline]
    alpha = spec.alpha
    if alpha is None:
        cands = sorted(n for n in _signal_names(system) if n.rsplit(".", 1)[-1] == "alpha")
        alpha = cands[0] if cands else None
    return spec, baseline, cars, alpha


def _check_section(system: System, lines) -> None:
    """Load hook: validate ``metrics:`` (keys, signal names, cars, windows, fit parameter)."""
    if system.metrics is None:
        return
    label = system.file

    def err(msg, path, sugg):
        loc = tuple(
            int(p) if p.isdigit() else p for p in path.replace("[", ".").replace("]", "").split(".") if p
        )
        return DiagramError(msg, file=label, path=path, line=lines.line(loc), suggestion=sugg)

    try:
        spec = MetricsSpec.model_validate(system.metrics)
    except ValidationError as e:
        wording = Wording(
            owner="in metrics",
            model=MetricsSpec,
            value_hint="see the metrics: schema in the report's docstring",
        )
        raise from_validation(
            e, system.metrics, file=label, lines=lines, prefix=("metrics",), wording=wording
        ) from None
    names = _signal_names(system)
    import difflib

    def check_signal(sig: str, path: str) -> None:
        if sig not in names:
            close = difflib.get_close_matches(sig, names, n=1)
            raise err(
                f"metrics signal {sig!r} is no output of the diagram",
                path,
                f"did you mean '{close[0]}'?" if close else "use block.port (or a subsystem output)",
            )

    for key in ("baseline",):
        v = getattr(spec, key)
        if v is not None and not _is_car(system, v):
            cars = [n for n in system.blocks if _is_car(system, n)]
            raise err(
                f"metrics.{key} {v!r} is not a quarter car",
                f"metrics.{key}",
                f"the cars of this diagram: {', '.join(cars) or 'none'}",
            )
    for i, c in enumerate(spec.cars or []):
        if not _is_car(system, c):
            cars = [n for n in system.blocks if _is_car(system, n)]
            raise err(
                f"metrics.cars entry {c!r} is not a quarter car",
                f"metrics.cars[{i}]",
                f"the cars of this diagram: {', '.join(cars) or 'none'}",
            )
    if spec.alpha is not None:
        check_signal(spec.alpha, "metrics.alpha")
    for name, st in spec.stats.items():
        check_signal(st.signal, f"metrics.stats.{name}.signal")
    # a window beyond t_end is no error (a --t-end override shortens runs): it gives a note
    wins = [("metrics.window", spec.window)]
    wins += [(f"metrics.windows.{k}", w) for k, w in spec.windows.items() if not isinstance(w, str)]
    wins += [(f"metrics.stats.{k}.window", s.window) for k, s in spec.stats.items()]
    for path, w in wins:
        if w is not None and w[0] < 0:
            raise err(
                f"window {list(w)} starts before t = 0", path, "give times in s from the start of the run"
            )
    if spec.windows and spec.alpha is None and resolve(system)[3] is None:
        raise err(
            "metrics.windows averages alpha, but the diagram has no alpha signal",
            "metrics.windows",
            "name it with metrics.alpha",
        )
    if spec.fit is not None:
        swept = list(system.variants[0]) if system.variants and system.variants[0] else []
        if spec.fit.x not in swept:
            raise err(
                f"metrics.fit.x {spec.fit.x!r} is not a swept parameter",
                "metrics.fit.x",
                f"swept: {', '.join(swept)}" if swept else "add a sweep: section over it",
            )


register_section("metrics", _check_section, MetricsSpec)


# ---------------------------------------------------------------------------------------------
# Numbers
# ---------------------------------------------------------------------------------------------


def rms(a: np.ndarray, axis=0) -> np.ndarray:
    """Root mean square along ``axis`` (NaN-free input assumed)."""
    a = np.asarray(a, dtype=float)
    return np.sqrt(np.mean(a * a, axis=axis))


def _stat(a: np.ndarray, kind: str) -> np.ndarray:
    if kind == "rms":
        return rms(a)
    if kind == "peak":
        return np.max(np.abs(a), axis=0)
    return {"mean": np.mean, "max": np.max, "min": np.min, "std": np.std}[kind](a, axis=0)


def linear_fit(x, y) -> dict[str, float]:
    """Least-squares y = slope x + intercept, its R^2, and the spread of y / x (max/min - 1)."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    A = np.vstack([x, np.ones_like(x)]).T
    (slope, icpt), *_ = np.linalg.lstsq(A, y, rcond=None)
    ss_res = float(np.sum((y - A @ np.array([slope, icpt])) ** 2))
    ss_tot = float(np.sum((y - y.mean()) ** 2))
    ratio = y[x != 0] / x[x != 0]
    out = {
        "slope": float(slope),
        "intercept": float(icpt),
        "r2": 1.0 - ss_res / ss_tot if ss_tot > 0 else float("nan"),
    }
    if ratio.size:
        out["ratio_min"], out["ratio_max"] = float(ratio.min()), float(ratio.max())
        out["ratio_spread"] = float(ratio.max() / ratio.min() - 1.0) if ratio.min() > 0 else float("nan")
    return out


def _mask(t: np.ndarray, w: Window | None) -> np.ndarray:
    if w is None:
        return np.ones(t.shape, dtype=bool)
    return (t >= w[0] - 1e-12) & (t <= w[1] + 1e-12)


def _change(new: float, ref: float) -> float | None:
    if not (math.isfinite(new) and math.isfinite(ref)) or ref == 0.0:
        return None
    return new / ref - 1.0


def compute_metrics(system: System, res) -> dict[str, Any]:
    """Every measure of every variant as plain Python data (what ``metrics.json`` holds).

    ``{"name", "status", "message", "window", "baseline", "cars", "alpha", "variants": [
    {"index", "params", "seed", "cars": {car: {measure: value}}, "change": {car: {measure: rel}},
    "alpha": {"min", "max", "mean", "windows": {name: mean}}, "stats": {name: value}}],
    "fit": {stat: {...}}, "notes": [...]}``. Missing signals give notes, never exceptions.
    """
    spec, baseline, cars, alpha = resolve(system)
    notes: list[str] = []
    t = np.asarray(res.t, dtype=float)
    t_hi = float(t[-1]) if t.size else 0.0
    stopped = [i for i, st in enumerate(res.variant_status) if st.get("status", "ok") != "ok"]
    if res.status != "ok" and res.batch > 1 and len(stopped) < res.batch:
        notes.append(
            f"{len(stopped)} of {res.batch} variants stopped early (variants {', '.join(map(str, stopped[:10]))}"
            f"{', ...' if len(stopped) > 10 else ''}; each one's status is in results.npz): their "
            "measures are left out, the others ran to the end"
        )
    elif res.status != "ok":
        notes.append(f"the run {res.status} ({res.message}); measures cover t <= {t_hi:g} s only")
    win = spec.window
    m = _mask(t, win)
    if t.size == 0 or not m.any():
        notes.append("no samples in the averaging window")
    windows = resolve_windows(system, spec, float(system.sim.t_end), notes)
    out: dict[str, Any] = {
        "name": system.name,
        "status": res.status,
        "message": res.message,
        "window": list(win) if win else [0.0, t_hi],
        "baseline": baseline,
        "cars": list(cars),
        "alpha": alpha,
        "variants": [],
        "fit": {},
        "notes": notes,
    }
    B = res.batch if hasattr(res, "batch") else len(system.variants)

    def get(name: str):
        if name in res:
            return np.asarray(res[name], dtype=float)
        return None

    car_data: dict[str, dict[str, np.ndarray]] = {}
    for car in ([baseline] if baseline else []) + list(cars):
        sig = {}
        for s in CAR_SIGNALS:
            a = get(f"{car}.{s}")
            if a is None:
                notes.append(f"{car}.{s} was not recorded: its measures are left out (add it to log:)")
            else:
                sig[s] = a
        car_data[car] = sig
    alpha_a = get(alpha) if alpha else None
    if alpha and alpha_a is None:
        notes.append(f"{alpha} was not recorded: alpha's range is left out")
    stats_a = {}
    for name, st in spec.stats.items():
        a = get(st.signal)
        if a is None:
            notes.append(f"stat {name}: {st.signal} was not recorded")
        stats_a[name] = a

    for vi in range(B):
        v: dict[str, Any] = {
            "index": vi,
            "params": dict(system.variants[vi]) if vi < len(system.variants) else {},
            "seed": int(system.variant_seeds[vi]) if vi < len(system.variant_seeds) else None,
            "cars": {car: _car_measures(system, car, sig, m, vi) for car, sig in car_data.items()},
            "change": {},
            "stats": {},
        }
        if baseline and baseline in v["cars"]:
            ref = v["cars"][baseline]
            for car in cars:
                v["change"][car] = {
                    k: _change(val, ref[k]) for k, val in v["cars"].get(car, {}).items() if k in ref
                }
        if alpha_a is not None and m.any():
            v["alpha"] = _alpha_measures(alpha_a[:, vi], t, m, windows, notes if vi == 0 else [])
        for name, st in spec.stats.items():
            a = stats_a.get(name)
            if a is None:
                continue
            sm = _mask(t, st.window if st.window is not None else win)
            v["stats"][name] = float(_stat(a[sm, vi], st.stat)) if sm.any() else None
            if not sm.any() and vi == 0:
                notes.append(f"stat {name}: its window holds no samples")
        out["variants"].append(v)

    if spec.fit is not None and B >= 2:
        out["fit"] = _fits(spec.fit, out["variants"], notes)
    return out


# The report's measure keys (metrics.json) -> the registered measures computing them.
REPORT_MEASURES = {
    "acc_rms": "rms_acc",
    "defl_rms": "rms_defl",
    "defl_peak": "peak_defl",
    "tire_rms": "rms_tyre",
}
ROLE_PORTS = {"acc": "zs_ddot", "defl": "deflection", "tyre": "tire_force"}  # role -> car output


def _car_measures(
    system: System, car: str, sig: dict[str, np.ndarray], m: np.ndarray, vi: int
) -> dict[str, float]:
    """The measures of one car in one variant over the window mask ``m`` (the registered
    functions the study uses, under the report's keys)."""
    vals: dict[str, float] = {}
    if not m.any():
        return vals
    t = np.arange(m.size, dtype=float)  # the car measures read no times
    roles = {r: sig[p][:, vi] for r, p in ROLE_PORTS.items() if p in sig}
    x = Samples(t, roles, m)
    for key, name in REPORT_MEASURES.items():
        meas = get_measure(name)
        if all(r in roles for r in meas.roles):
            vals[key] = float(meas.fn(x))
    if "tire_rms" in vals:
        pv = system.block_params[car][vi]
        vals["load_ratio"] = vals["tire_rms"] / ((float(pv.ms) + float(pv.mus)) * G)
    return vals


# -- the quarter car's study measures, roles and the bump window (runner.measures) ----------------


def _rms_of(role: str):
    def fn(x: Samples) -> float:
        return float(rms(x[role]))

    return fn


register_measure("rms_acc", ("acc",), _rms_of("acc"), "m/s^2", "RMS body acceleration")
register_measure("rms_defl", ("defl",), _rms_of("defl"), "m", "RMS deflection")
register_measure("peak_defl", ("defl",), lambda x: float(np.max(np.abs(x["defl"]))), "m", "peak deflection")
register_measure("rms_tyre", ("tyre",), _rms_of("tyre"), "N", "RMS dynamic tyre force")
register_measure(
    "mean_alpha", ("alpha",), lambda x: float(np.mean(x["alpha"])), "-", "mean alpha", relative=False
)
register_measure(
    "max_alpha", ("alpha",), lambda x: float(np.max(x["alpha"])), "-", "max alpha", relative=False
)


def study_roles(system: System, needed: set, hints: dict) -> Binding:
    """The quarter-car roles of a study: ``acc``/``defl``/``tyre`` of the controlled car and of
    the passive one (the study's ``car:``/``baseline:``, else the diagram's ``metrics:``, else a
    car driven by a constant 0 is the passive one), ``alpha`` of the controller."""
    spec, base, cars, alpha = resolve(system)
    all_cars = [n for n in system.blocks if _is_car(system, n)]
    base = hints.get("baseline") or base
    car = hints.get("car") or next((c for c in cars if c != base), None)
    out = Binding()
    if needed & set(ROLE_PORTS):
        for role, name, key in (("passive", base, "baseline"), ("controlled", car, "car")):
            if name is None or name not in all_cars:
                raise BindingError(
                    f"the {role} car {name!r} is no quarter car of the diagram",
                    key,
                    f"name it with {key}: (cars: {', '.join(all_cars) or 'none'})",
                )
        for r in needed & set(ROLE_PORTS):
            out.run[r], out.passive[r] = f"{car}.{ROLE_PORTS[r]}", f"{base}.{ROLE_PORTS[r]}"
    if "alpha" in needed:
        alpha = hints.get("alpha") or alpha
        if alpha is None:
            raise BindingError(
                "an alpha measure is asked for, but the diagram has no alpha signal",
                "alpha",
                "name it with alpha: (e.g. ctrl.alpha)",
            )
        out.run["alpha"] = alpha
    return out


register_roles(("acc", "defl", "tyre", "alpha"), study_roles)


def bump_window(params) -> tuple[float, float]:
    """(first bump start, last bump end) of a ``bump_road`` block's validated parameters."""
    spans = []
    for b in params.bumps:
        dur = (
            b.duration
            if b.duration is not None
            else (b.length if b.length is not None else params.length) / params.v
        )
        spans.append((float(b.t1), float(b.t1) + dur))
    return min(s for s, _ in spans), max(e for _, e in spans)


def study_bump_window(system: System, text: str) -> tuple[float, float]:
    """A study window ``bumps`` (the diagram's one bump road) or the name of a bump_road block."""
    blocks = [n for n, b in system.blocks.items() if b.type_name == "bump_road"]
    block = text if text in blocks else (blocks[0] if text == "bumps" and len(blocks) == 1 else None)
    if block is None:
        raise BindingError(
            f"{text!r} is no bump_road block of the diagram",
            "windows",
            f"bump_road blocks: {', '.join(blocks) or 'none'}; or give [t0, t1]",
        )
    return bump_window(system.block_params[block][0])


register_window("bumps", study_bump_window)


def bump_span(system: System) -> tuple[float, float] | None:
    """(first start, last end) in s of the bumps of the diagram's bump_road blocks (variant 0)."""
    spans = []
    for path, blk in system.blocks.items():
        if getattr(blk, "type_name", None) != "bump_road":
            continue
        p = system.block_params.get(path, [blk.params])[0]
        for b in p.bumps:
            dur = b.duration if b.duration is not None else (b.length or p.length) / p.v
            spans.append((float(b.t1), float(b.t1) + dur))
    if not spans:
        return None
    return min(a for a, _ in spans), max(b for _, b in spans)


def resolve_windows(system: System, spec: MetricsSpec, t_end: float, notes: list[str]) -> dict[str, tuple]:
    """The named windows in numbers: ``bumps`` / ``before_bumps`` / ``after_bumps`` from the bump
    road; a numeric window named ``bumps`` that misses the bumps' span gets a note."""
    span = bump_span(system)
    out: dict[str, tuple] = {}
    for name, w in spec.windows.items():
        if isinstance(w, str):
            if span is None:
                notes.append(f"window {name}: {w!r} needs a bump_road block; the diagram has none")
                continue
            out[name] = {"bumps": span, "before_bumps": (0.0, span[0]), "after_bumps": (span[1], t_end)}[w]
            continue
        out[name] = tuple(w)
        if (
            name == "bumps"
            and span is not None
            and max(abs(w[0] - span[0]), abs(w[1] - span[1])) > BUMP_TOLERANCE
        ):
            notes.append(
                f"window bumps {list(w)} does not match the bumps ({span[0]:g} .. {span[1]:g} s); "
                "write `bumps: bumps` to follow them"
            )
    return out


def _alpha_measures(
    a: np.ndarray, t: np.ndarray, m: np.ndarray, windows: dict[str, tuple], notes: list[str]
) -> dict:
    """Range and mean of alpha over the window, and its mean in each named window."""
    am = a[m]
    out = {"min": float(am.min()), "max": float(am.max()), "mean": float(am.mean()), "windows": {}}
    for wname, w in windows.items():
        wm = _mask(t, w)
        out["windows"][wname] = float(a[wm].mean()) if wm.any() else None
        if not wm.any():
            notes.append(f"window {wname} {list(w)} holds no samples")
    return out


def _fits(fit_spec: FitSpec, variants: list[dict], notes: list[str]) -> dict[str, dict]:
    """A linear fit of each named statistic against the swept parameter."""
    out = {}
    x = [vv["params"].get(fit_spec.x) for vv in variants]
    for yname in fit_spec.y:
        y = [vv["stats"].get(yname) for vv in variants]
        if any(val is None for val in x + y):
            notes.append(f"fit of {yname}: values missing")
            continue
        fit = linear_fit(np.asarray(x, float), np.asarray(y, float))
        fit.update({"x": fit_spec.x, "y": yname, "xs": [float(a) for a in x], "ys": [float(a) for a in y]})
        out[yname] = fit
    return out


# ---------------------------------------------------------------------------------------------
# The table
# ---------------------------------------------------------------------------------------------


def _fmt(v: float | None, width: int = 10) -> str:
    if v is None or not math.isfinite(v):
        return f"{'-':>{width}s}"
    return f"{v:{width}.4g}"


def _pct(v: float | None) -> str:
    if v is None or not math.isfinite(v):
        return f"{'':>9s}"
    if abs(v) >= 10:  # a run-away: the digits mean nothing
        return f"{'>+999%' if v > 0 else '<-999%':>9s}"
    return f"{100 * v:+8.1f}%"


def format_table(metrics: dict[str, Any]) -> str:
    """The print-ready table: one block per variant for single runs, one row per variant for sweeps."""
    lines: list[str] = []
    base, cars = metrics["baseline"], metrics["cars"]
    w = metrics["window"]
    variants = metrics["variants"]
    head = f"  metrics over t = {w[0]:g} .. {w[1]:g} s"
    if base:
        head += f" (change against {base})"
    lines.append(head)
    if not variants:
        return "\n".join(lines + [f"  note: {n}" for n in metrics["notes"]])
    if len(variants) == 1:
        v = variants[0]
        shown = ([base] if base else []) + [c for c in cars]
        if any(v["cars"].get(c) for c in shown):
            hdr = f"  {'measure':30s}" + "".join(f"{c:>11s}" for c in shown)
            if base:
                hdr += "".join(f"{'change':>12s}" if len(cars) == 1 else f"{'d ' + c:>12s}" for c in cars)
            lines.append(hdr)
            for key, label, unit in MEASURES:
                if not any(key in v["cars"].get(c, {}) for c in shown):
                    continue
                row = f"  {label + ' [' + unit + ']':30s}" + "".join(
                    " " + _fmt(v["cars"].get(c, {}).get(key)) for c in shown
                )
                if base:
                    row += "".join("   " + _pct(v["change"].get(c, {}).get(key)) for c in cars)
                lines.append(row)
        if "alpha" in v:
            a = v["alpha"]
            lines.append(f"  {'alpha range':30s} {a['min']:.3g} .. {a['max']:.3g}   mean {a['mean']:.3g}")
            for wname, mean in a["windows"].items():
                lines.append(f"  {'alpha mean, ' + wname:30s} {_fmt(mean, 0)}")
        for name, val in v["stats"].items():
            lines.append(f"  {name:30s} {_fmt(val, 0)}")
    else:
        keys = list(variants[0]["params"]) or ["variant"]
        short = [k.split(".", 1)[-1] if k != "sim.seed" else "seed" for k in keys]
        cols: list[tuple[str, Any, bool]] = []  # (header, value of a variant, is a change)
        for c in cars:
            pre = "" if len(cars) == 1 else f"{c}:"
            for key, _label, _unit in MEASURES[:3]:
                cols.append((pre + key, lambda vv, c=c, key=key: vv["cars"].get(c, {}).get(key), False))
            if base:
                cols.append((pre + "d_acc", lambda vv, c=c: vv["change"].get(c, {}).get("acc_rms"), True))
                cols.append((pre + "d_defl", lambda vv, c=c: vv["change"].get(c, {}).get("defl_rms"), True))
        if "alpha" in variants[0]:
            cols.append(("alpha_max", lambda vv: vv.get("alpha", {}).get("max"), False))
            for wname in variants[0]["alpha"]["windows"]:
                cols.append(
                    (
                        f"alpha_{wname}",
                        lambda vv, wname=wname: vv.get("alpha", {}).get("windows", {}).get(wname),
                        False,
                    )
                )
        for name in variants[0]["stats"]:
            cols.append((name, lambda vv, name=name: vv["stats"].get(name), False))
        lines.append(
            "  "
            + f"{'#':>3s} "
            + "".join(f"{s[-10:]:>10s} " for s in short)
            + "".join(f"{n[-11:]:>12s}" for n, _, _ in cols)
        )
        for vv in variants:
            vals = [vv["params"].get(k, vv["index"]) for k in keys] if vv["params"] else [vv["index"]]
            row = f"  {vv['index']:3d} " + "".join(
                (f"{x:10.4g} " if isinstance(x, (int, float)) else f"{str(x)[-10:]:>10s} ") for x in vals
            )
            for _n, fn, is_change in cols:
                val = fn(vv)
                row += ("   " + _pct(val)) if is_change else ("  " + _fmt(val))
            lines.append(row)
    for yname, fit in metrics.get("fit", {}).items():
        s = f"  fit {yname} = {fit['slope']:.4g} {fit['x']} + {fit['intercept']:.3g}:  R^2 = {fit['r2']:.5f}"
        if "ratio_spread" in fit:
            s += (
                f", {yname}/{fit['x'].split('.')[-1]} from {fit['ratio_min']:.4g} to {fit['ratio_max']:.4g} "
                f"(spread {100 * fit['ratio_spread']:.1f} %)"
            )
        lines.append(s)
    lines.extend(f"  note: {n}" for n in metrics["notes"])
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------
# Plots
# ---------------------------------------------------------------------------------------------


def _pct_short(v: float | None) -> str:
    if v is None or not math.isfinite(v):
        return "-"
    return f"{100 * v:+.1f} %" if abs(v) < 10 else (">+1000 %" if v > 0 else "<-1000 %")


def _clip_runaway(ax, res, base, cars, port, vi) -> None:
    """A run that blew up would squash every line flat: keep the y-range at 3x the baseline's
    (or the controlled car's early range) and mark where the car leaves it."""
    t = np.asarray(res.t)
    ref = None
    if base and f"{base}.{port}" in res:
        ref = float(np.nanmax(np.abs(res[f"{base}.{port}"][:, vi]))) if t.size else None
    if not ref:
        return
    lim = 3.0 * ref
    for car in cars:
        key = f"{car}.{port}"
        if key not in res:
            continue
        a = np.abs(np.asarray(res[key][:, vi], dtype=float))
        out = ~(a <= lim)
        if out.any():
            t_out = float(t[int(np.argmax(out))])
            ax.set_ylim(-lim, lim)
            ax.axvline(t_out, color="k", ls="--", lw=0.8)
            ax.text(
                t_out,
                -0.92 * lim,
                f" {car} leaves 3x the passive range at t = {t_out:.2f} s",
                fontsize=8,
                va="bottom",
            )


def _plot_kind(system: System, metrics: dict[str, Any]) -> str:
    spec = MetricsSpec.model_validate(system.metrics or {})
    if spec.plot != "auto":
        return spec.plot
    if metrics.get("fit"):
        return "sweep"
    if metrics["cars"] or metrics["baseline"]:
        return "paper"
    return "none"


def _paper_figure(plt, res, metrics: dict[str, Any], t: np.ndarray, title: str):
    """The paper's layout: acceleration, deflection and alpha; baseline blue, controlled red."""
    base, cars, alpha = metrics["baseline"], metrics["cars"], metrics["alpha"]
    rows = [
        ("zs_ddot", "body acceleration\n$\\ddot z_s$ [m/s$^2$]"),
        ("deflection", "deflection\n$z_s - z_{us}$ [m]"),
    ]
    n_rows = len(rows) + (1 if alpha and alpha in res else 0)
    fig, axes = plt.subplots(n_rows, 1, figsize=(9, 2.3 * n_rows + 0.6), sharex=True)
    axes = np.atleast_1d(axes)
    vi = 0
    for ax, (port, label) in zip(axes, rows):
        if base and f"{base}.{port}" in res:
            plot_line(
                ax,
                t,
                res[f"{base}.{port}"][:, vi],
                color=PASSIVE_COLOR,
                lw=0.8,
                label="passive" if base == "passive" else f"passive ({base})",
            )
        for j, car in enumerate(cars):
            if f"{car}.{port}" in res:
                plot_line(
                    ax,
                    t,
                    res[f"{car}.{port}"][:, vi],
                    color=ADAPTIVE_COLOR if j == 0 else f"C{j + 2}",
                    lw=0.8,
                    label="adaptive ADRC" if car == "car" else f"adaptive ADRC ({car})",
                )
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        _clip_runaway(ax, res, base, cars, port, vi)
    axes[0].legend(loc="upper right", fontsize=8, ncol=2)
    if n_rows > len(rows):
        ax = axes[-1]
        plot_line(ax, t, res[alpha][:, vi], color=ADAPTIVE_COLOR, lw=1.0)
        ax.set_ylabel("$\\alpha$")
        ax.set_ylim(-0.05, 1.05)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    v0 = metrics["variants"][0] if metrics["variants"] else None
    if v0 and base and cars and v0["change"].get(cars[0]):
        ch = v0["change"][cars[0]]
        fmt = lambda k: _pct_short(ch.get(k))  # noqa: E731
        title += f"   RMS acc {fmt('acc_rms')}, RMS defl {fmt('defl_rms')} vs passive"
    if res.batch > 1:
        title += f"   (variant 0 of {res.batch})"
    return fig, title


def _sweep_figure(plt, system: System, res, metrics: dict[str, Any], t: np.ndarray):
    """A fitted sweep: the statistic's signal per variant, and the statistic against the parameter."""
    fits = metrics.get("fit", {})
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    spec = MetricsSpec.model_validate(system.metrics or {})
    first = next(iter(fits.values()), None)
    sig = spec.stats[first["y"]].signal if first else None
    ax = axes[0]
    if sig and sig in res:
        a = res[sig]
        cmap = plt.get_cmap("viridis")
        for vi in range(a.shape[1]):
            xv = metrics["variants"][vi]["params"].get(first["x"])
            plot_line(
                ax,
                t,
                a[:, vi],
                lw=0.8,
                color=cmap(vi / max(1, a.shape[1] - 1)),
                label=f"{first['x'].split('.')[-1]} = {xv:.3g}",
            )
        ax.set_xlabel("t [s]")
        ax.set_ylabel(sig)
        ax.legend(fontsize=7, ncol=2)
        ax.grid(alpha=0.3)
    ax = axes[1]
    for j, (yname, fit) in enumerate(fits.items()):
        xs, ys = np.asarray(fit["xs"]), np.asarray(fit["ys"])
        ax.plot(xs, ys, "o", color=f"C{j}", label=f"{yname}")
        xx = np.linspace(0.0, xs.max() * 1.05, 50)
        ax.plot(
            xx,
            fit["slope"] * xx + fit["intercept"],
            "-",
            color=f"C{j}",
            lw=0.8,
            label=f"fit: R$^2$ = {fit['r2']:.4f}",
        )
    if first:
        ax.set_xlabel(first["x"])
    if first:
        ax.set_ylabel(f"statistic of {sig}")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return fig


def write_plots(system: System, res, metrics: dict[str, Any], out_dir: str | Path) -> list[Path]:
    """PNGs in ``out_dir``: the paper's layout (acceleration, deflection, alpha; baseline blue,
    controlled red) and, for fitted sweeps, the statistic against the swept parameter."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    kind = _plot_kind(system, metrics)
    if kind == "none":
        return []
    t = np.asarray(res.t)
    title = system.name + (f" ({res.status}: stopped at t = {t[-1]:.3g} s)" if res.status != "ok" else "")
    if kind == "paper":
        fig, title = _paper_figure(plt, res, metrics, t, title)
        margins = {"left": 1.15}  # two-line axis labels
    else:
        fig = _sweep_figure(plt, system, res, metrics, t)
        margins = {"left": 0.9, "wgap": 1.0, "bottom": 0.55}
    return [save_figure(fig, title, out / f"{system.name}.png", **margins)]


# ---------------------------------------------------------------------------------------------
# After a run
# ---------------------------------------------------------------------------------------------


def _has_metrics(system: System) -> bool:
    return system.metrics is not None or any(_is_car(system, n) for n in system.blocks)


def after_run(system: System, res, out_dir: str | Path, plots: bool = True) -> tuple[str, list[str]]:
    """Compute the metrics, save ``<out>/metrics.json``, write the plots; return (table, lines).

    Never raises: whatever cannot be done is reported in the returned lines.
    """
    extra: list[str] = []
    if not _has_metrics(system):
        return "", extra
    out = Path(out_dir)
    table = ""
    metrics = None
    try:
        with np.errstate(all="ignore"):  # a diverged run holds huge values: no warnings for them
            metrics = compute_metrics(system, res)
        table = format_table(metrics)
    except Exception as e:  # noqa: BLE001 - a report must never end the run
        extra.append(f"metrics not computed: {type(e).__name__}: {e}")
    if metrics is not None:
        try:
            out.mkdir(parents=True, exist_ok=True)
            path = out / "metrics.json"
            path.write_text(json.dumps(_clean(metrics), indent=1, default=json_default, allow_nan=False))
            extra.append(f"metrics: {path}")
        except (OSError, ValueError, TypeError) as e:
            extra.append(f"metrics.json not written: {e}")
    if plots and metrics is not None:
        try:
            for p in write_plots(system, res, metrics, out):
                extra.append(f"plot: {p}")
        except Exception as e:  # noqa: BLE001
            extra.append(f"plots not written: {type(e).__name__}: {e}")
    return table, extra


def _report(system: System, res, out_dir: str | Path, plots: bool) -> ReportOutput | None:
    """The registered post-run report: the table, metrics.json and the paper-style PNG."""
    if not _has_metrics(system):
        return None
    table, lines = after_run(system, res, out_dir, plots=plots)
    return ReportOutput(table=table, lines=lines)


register_report("quarter_car", _report)


def _clean(o):
    """Non-finite floats to None (JSON has no NaN), recursively."""
    if isinstance(o, dict):
        return {k: _clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean(v) for v in o]
    if isinstance(o, (float, np.floating)):
        return float(o) if math.isfinite(o) else None
    return o
