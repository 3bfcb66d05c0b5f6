"""study.json, the table and the front plots, from the chunks' results.

``study.json`` (absolute values; one entry per seed, in the order of ``seeds``; null where the
variant failed)::

    {"study", "diagram", "seeds", "sim", "windows",
     "variants": {name: {block.param: value}},          # the diagram --set values of each
     "measures": {variant: {window.measure: [...]}},
     "passive": {window.measure: [...]},                # the passive car on the same roads
     "objective": {variant: [...]},                     # weighted ratios to passive, lower is better
     "failed": {variant: {seed: {status, time, signal, message}}}}

The table: per variant the mean over seeds of each measure as a ratio to passive, with the 95 %
confidence interval of that mean (Student t), and the paired comparison of the reference variant
(``adaptive``) against every other: on how many seeds its objective is lower (a failed seed is a
loss for the variant that failed, both failed or equal is a tie) and a two-sided sign test
(``scipy.stats.binomtest`` on wins out of wins + losses).
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from .measures import try_objective
from .plan import Plan

__all__ = ["assemble", "format_table", "mean_ci", "paired", "ratios", "table_data", "write_plots"]


def assemble(plan: Plan, results: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """The study.json data from the plan and every chunk's result."""
    study = plan.study
    seeds = plan.seeds
    pos = {s: i for i, s in enumerate(seeds)}
    first = study.variants[0].name
    wins = [*plan.windows[first], "all"]  # the windows within the run (--t-end drops some)
    keys = [k for k in study.window_keys() if k.split(".", 1)[0] in wins]
    passive_measures = {m for m in study.spec.measures if all(r in plan.tasks[0].passive for r in _roles(m))}
    car_keys = [k for k in keys if k.split(".", 1)[1] in passive_measures]
    weights = plan.objective
    undefined: list[str] = []
    measures = {v.name: {k: [None] * len(seeds) for k in keys} for v in study.variants}
    objectives = {v.name: [None] * len(seeds) for v in study.variants}
    passive: dict[str, list] = {k: [None] * len(seeds) for k in car_keys}
    failed: dict[str, dict[str, Any]] = {v.name: {} for v in study.variants}
    odd_passive: list[str] = []  # variants whose passive car differs (they change its road)
    for t in plan.tasks:  # plan order: variants in file order, so passive comes from the first
        r = results[t.file_name]
        for seed, out in zip(r["seeds"], r["outcomes"]):
            i = pos[seed]
            if out["status"] != "ok":
                failed[t.variant][str(seed)] = {
                    k: out.get(k) for k in ("status", "time", "signal", "message")
                }
                continue
            for k in keys:
                measures[t.variant][k][i] = out["values"].get(k)
            if weights:
                objectives[t.variant][i], why = try_objective(out["values"], out["passive"], weights)
                if why and len(undefined) < 20:
                    undefined.append(f"variant {t.variant} seed {seed}: {why}; its objective is null")
            for k in car_keys:
                if passive[k][i] is None:
                    passive[k][i] = out["passive"].get(k)
                elif out["passive"].get(k) != passive[k][i] and t.variant not in odd_passive:
                    odd_passive.append(t.variant)
    notes = [
        f"variant {v} changes the passive car's numbers (it overrides the road or the passive "
        "car): its objective uses its own passive run, the table's ratios the first variant's"
        for v in odd_passive
    ] + undefined
    return {
        "study": study.name,
        "diagram": os.path.normpath(study.diagram_label),
        "seeds": list(seeds),
        "sim": dict(plan.sim),
        "windows": {w: list(span) for w, span in plan.windows[first].items()},
        "variants": {v.name: {k: _yaml_number(x) for k, x in v.sets.items()} for v in study.variants},
        "measures": measures,
        "passive": passive,
        "objective": objectives,
        "failed": {v: f for v, f in failed.items() if f},
        "objective_terms": dict(weights),
    } | ({"notes": notes} if notes else {})


def _roles(measure: str) -> tuple[str, ...]:
    from .measures import get_measure

    return get_measure(measure).roles


def _yaml_number(x: Any) -> Any:
    """A non-finite float as YAML spells it (``.inf``, ``-.inf``, ``.nan``): JSON has no such number."""
    if isinstance(x, float) and not math.isfinite(x):
        return ".nan" if math.isnan(x) else (".inf" if x > 0 else "-.inf")
    return x


def ratios(data: dict[str, Any], variant: str, key: str) -> list[float | None]:
    """Per seed: the variant's value over the passive car's (None where either is missing); the
    value itself for a key the study has no passive run of (a generic measure)."""
    vals, base = data["measures"][variant][key], data["passive"].get(key)
    if key not in data["passive"]:
        return list(vals)
    if base is None:
        return [None] * len(vals)
    return [v / p if v is not None and p not in (None, 0.0) else None for v, p in zip(vals, base)]


def mean_ci(values: list[float | None]) -> tuple[float | None, float | None, float | None, int]:
    """(mean, low, high, n): the mean of the finite values and its 95 % Student-t interval."""
    from scipy import stats

    x = np.array([v for v in values if v is not None and math.isfinite(v)], float)
    n = x.size
    if n == 0:
        return None, None, None, 0
    m = float(x.mean())
    if n == 1:
        return m, None, None, 1
    half = float(stats.t.ppf(0.975, n - 1) * x.std(ddof=1) / math.sqrt(n))
    return m, m - half, m + half, n


def paired(ref: list[float | None], other: list[float | None]) -> dict[str, Any]:
    """Wins, losses, ties of ``ref`` against ``other`` (lower wins) and the sign test's p-value."""
    from scipy import stats

    wins = losses = ties = 0
    for a, b in zip(ref, other):
        if a is None and b is None:
            ties += 1
        elif a is None:
            losses += 1
        elif b is None or a < b:
            wins += 1
        elif a > b:
            losses += 1
        else:
            ties += 1
    n = wins + losses
    p = float(stats.binomtest(wins, n, 0.5).pvalue) if n else None
    return {"wins": wins, "losses": losses, "ties": ties, "n": len(ref), "p_sign": p}


def table_data(data: dict[str, Any], reference: str) -> dict[str, Any]:
    """The numbers of the table: ratio statistics per variant and key, paired comparisons."""
    from .measures import get_measure

    keys = [  # ratios to passive; the values of measures the study has no passive run of (not alpha's)
        k
        for k in next(iter(data["measures"].values()))
        if k in data["passive"] or get_measure(k.split(".", 1)[1]).relative
    ]
    stats_ = {
        v: {k: dict(zip(("mean", "low", "high", "n"), mean_ci(ratios(data, v, k)))) for k in keys}
        for v in data["measures"]
    }
    for v, obj in data["objective"].items():
        stats_[v]["objective"] = dict(zip(("mean", "low", "high", "n"), mean_ci(obj)))
    comp = {}
    if reference in data["objective"]:
        for v in data["objective"]:
            if v == reference:
                continue
            comp[v] = {"objective": paired(data["objective"][reference], data["objective"][v])}
            for k in keys:
                comp[v][k] = paired(data["measures"][reference][k], data["measures"][v][k])
    return {"reference": reference, "keys": keys, "ratios": stats_, "paired": comp}


def _cell(st: dict) -> str:
    if st["mean"] is None:
        return "-"
    if st["low"] is None:
        return f"{st['mean']:.3f}"
    return f"{st['mean']:.3f} [{st['low']:.3f}, {st['high']:.3f}]"


def format_table(data: dict[str, Any], tab: dict[str, Any]) -> str:
    """The print-ready table (ratios to passive, then the paired comparisons)."""
    variants = list(data["measures"])
    n = len(data["seeds"])
    lines = [
        (
            f"study {data['study']}: {data['diagram']}, {len(variants)} variants x {n} seeds "
            f"({data['seeds'][0]}-{data['seeds'][-1]})"
        ),
        "  ratio to passive on the same road: mean [95 % interval of the mean] over seeds"
        + ("" if all(k in data["passive"] for k in tab["keys"]) else " (the value where no passive run)"),
    ]
    rows = tab["keys"] + (
        ["objective"] if any(any(v is not None for v in o) for o in data["objective"].values()) else []
    )
    width = max(26, *(len(_cell(tab["ratios"][v][k])) + 2 for v in variants for k in rows))
    lines.append(f"  {'':20s}" + "".join(f"{v:>{width}s}" for v in variants))
    for k in rows:
        lines.append(f"  {k:20s}" + "".join(f"{_cell(tab['ratios'][v][k]):>{width}s}" for v in variants))
    for v, f in data.get("failed", {}).items():
        lines.append(
            f"  {v}: failed on {len(f)} seed(s): "
            + ", ".join(
                f"{s} ({o['status']} at t = {o['time']:.3g} s, {o['signal']})"
                if o.get("time") is not None
                else f"{s} ({o['status']})"
                for s, o in list(f.items())[:5]
            )
            + (" ..." if len(f) > 5 else "")
        )
    if tab["paired"]:
        ref = tab["reference"]
        terms = [k for k in data.get("objective_terms", []) if k in tab["keys"]]
        cols = (["objective"] + terms) if rows and rows[-1] == "objective" else tab["keys"]
        lines.append(f"  paired: seeds on which {ref} is lower (wins/N) and the sign test's p")
        lines.append(f"  {ref + ' vs':20s}" + "".join(f"{c:>22s}" for c in cols))
        for v, comp in tab["paired"].items():
            cells = []
            for c in cols:
                pc = comp[c]
                p = "-" if pc["p_sign"] is None else f"{pc['p_sign']:.2g}"
                cells.append(f"{pc['wins']}/{pc['n']} p={p}")
            lines.append(f"  {v:20s}" + "".join(f"{c:>22s}" for c in cells))
    return "\n".join(lines)


def _axes_keys(plan: Plan, keys: list[str]) -> dict[str, str | None]:
    front = plan.study.spec.front
    obj = list(plan.study.spec.objective)

    def pick(given, measures):
        if given:
            return given if given in keys else None  # a window --t-end dropped: no axis
        for m in measures:
            for k in obj + keys:
                if k.endswith("." + m):
                    return k
        return None

    return {
        "comfort": pick(front.comfort, ["rms_acc_wk", "rms_acc"]),
        "deflection": pick(front.deflection, ["peak_defl", "rms_defl"]),
        "tyre": pick(front.tyre, ["rms_tyre"]),
    }


_FAMILY_COLORS = ("tab:green", "tab:orange", "tab:purple", "tab:brown", "tab:gray", "tab:olive", "tab:cyan")


def _plot_variant(ax, data: dict[str, Any], v, family: list, xk: str, yk: str, color: str, top: int):
    """One variant on the front: its seeds as faint dots, its mean with the 95 % interval.

    Returns the mean point, or None where a measure has no value.
    """
    xr, yr = ratios(data, v.name, xk), ratios(data, v.name, yk)
    both = [(a, b) for a, b in zip(xr, yr) if a is not None and b is not None]
    if both:
        ax.plot(*zip(*both), ".", color=color, alpha=0.15, ms=3)
    (mx, lx, hx, _), (my, ly, hy, _) = mean_ci(xr), mean_ci(yr)
    if mx is None or my is None:
        return None
    ax.errorbar(
        mx,
        my,
        xerr=None if lx is None else [[mx - lx], [hx - mx]],
        yerr=None if ly is None else [[my - ly], [hy - my]],
        fmt="o",
        color=color,
        ms=5,
        capsize=2,
        zorder=top,
    )
    label = v.name if len(family) == 1 else f"{v.value:g}" if isinstance(v.value, float) else v.name
    ax.annotate(label, (mx, my), textcoords="offset points", xytext=(4, 4), fontsize=7)
    return (mx, my)


def write_plots(plan: Plan, data: dict[str, Any], out_dir: str | Path) -> list[Path]:
    """``front.png``: comfort against deflection and against tyre force, ratios to passive.

    The family of expanded variants (fixed alpha) is a line through its means, the others are
    points; error bars are the 95 % interval of the mean, faint dots the single seeds; passive
    is (1, 1).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = [k for k in next(iter(data["measures"].values())) if k in data["passive"]]
    ax_keys = _axes_keys(plan, keys)
    pairs = [(ax_keys["deflection"], ax_keys["comfort"]), (ax_keys["tyre"], ax_keys["comfort"])]
    pairs = [(x, y) for x, y in pairs if x and y]
    if not pairs:
        return []
    fams: dict[str, list] = {}
    for v in plan.study.variants:
        fams.setdefault(v.family, []).append(v)
    fig, axes = plt.subplots(1, len(pairs), figsize=(5.5 * len(pairs), 4.6), squeeze=False)
    for ax, (xk, yk) in zip(axes[0], pairs):
        ref = plan.study.spec.reference
        order = sorted(fams.items(), key=lambda kv: any(v.name == ref for v in kv[1]))  # reference on top
        for j, (fam, vs) in enumerate(order):
            top = 4 if any(v.name == ref for v in vs) else 2
            color = "tab:red" if top == 4 else _FAMILY_COLORS[j % len(_FAMILY_COLORS)]
            if len(vs) > 1:
                vs = sorted(vs, key=lambda v: v.value if isinstance(v.value, (int, float)) else 0)
            pts = [pt for v in vs if (pt := _plot_variant(ax, data, v, vs, xk, yk, color, top)) is not None]
            if len(pts) > 1:
                ax.plot(*zip(*pts), "-", color=color, lw=1, label=f"{fam} (fixed)")
            elif pts:
                ax.plot([], [], "o", color=color, label=vs[0].name)
        ax.plot([1.0], [1.0], "s", color="tab:blue", ms=7, label="passive")
        ax.set_xlabel(f"{xk} / passive")
        ax.set_ylabel(f"{yk} / passive")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(
        f"{data['study']}: {len(data['seeds'])} seeds, mean and 95 % interval; dots: single seeds",
        fontsize=10,
    )
    fig.tight_layout()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "front.png"
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return [path]
