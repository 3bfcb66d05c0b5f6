"""Every number docs/reproduction.md quotes from the figures' runs, measured again.

    .venv/bin/python docs/make_reproduction_numbers.py [--out FILE.json] [--only SECTION ...]

Each figure run is what ``blockrun DIAGRAM --seed S --set K=V ... --backend numba`` computes (the
API call is the same load and run); the figures come from ``blocks/quarter_car_report.py``'s
``compute_metrics`` (the numbers of ``metrics.json``) and a few direct reads of the signals.
Sections: seeds (seeds 1-10 of fig7, fig9, fig9_linear), fig7, fig8, fig9, fig9_linear, fig4,
cliff (the ESO's b0 on fig9), search (the hand search's steps). Prints one line per number and
writes them all to ``--out`` (default ``out/reproduction_numbers.json``).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from blocks import quarter_car_report as report  # noqa: E402
from runner.api import load, simulate  # noqa: E402

DIAGRAMS = ROOT / "diagrams"
PAPER_NOTES_SET = {"ctrl.eso.w": 2.0, "ctrl.env.threshold": 1.7, "ctrl.kf.sigma_pseudo": 0.1}
OUT: dict = {}


def held(alpha: float) -> dict:
    """The set that holds alpha at a value (the subsystem's alpha switch).

    Before the switch the same numbers came from {"ctrl.sat.lower": a, "ctrl.sat.upper": a}.
    """
    return {"ctrl.alpha_sw.fixed": alpha}


def run(name_or_dict, seed=None, sets=None, limits=True):
    """One figure run with the numba backend: (system, results, metrics of variant 0)."""
    src = name_or_dict if isinstance(name_or_dict, dict) else DIAGRAMS / f"{name_or_dict}.yaml"
    system = load(src, sets=sets or {}, seed=seed)
    res = simulate(system, backend="numba", limits=limits)
    m = report.compute_metrics(system, res)
    return system, res, m["variants"][0] if m["variants"] else None


def put(key: str, value) -> None:
    OUT[key] = value
    print(f"{key} = {value}")


def windows(v: dict) -> dict:
    """The mean alpha of each metrics window, to 3 decimals (None where the run stopped before it)."""
    return {k: None if a is None else round(a, 3) for k, a in v["alpha"]["windows"].items()}


def pct(x: float) -> float:
    return round(100.0 * x, 1)


def rms(a) -> float:
    return float(np.sqrt(np.mean(np.asarray(a, dtype=float) ** 2)))


def first_time(t, mask) -> float | None:
    idx = np.flatnonzero(mask)
    return float(t[idx[0]]) if idx.size else None


def seeds_section() -> None:
    """The table 'All seed results': change against passive on seeds 1-10."""
    for fig in ("fig7", "fig9", "fig9_linear"):
        rows = {}
        for s in range(1, 11):
            _, _, v = run(fig, seed=s)
            ch = v["change"]["car"]
            rows[s] = {
                "acc": pct(ch["acc_rms"]),
                "defl": pct(ch["defl_rms"]),
                "tyre": pct(ch["tire_rms"]),
                "alpha_mean": round(v["alpha"]["mean"], 3),
                "alpha_windows": windows(v),
            }
            put(f"seeds.{fig}.{s}", rows[s])
        for lo, hi in ((1, 5), (6, 10)):
            r = [rows[s] for s in range(lo, hi + 1)]
            for k in ("acc", "defl", "tyre"):
                put(f"seeds.{fig}.{lo}-{hi}.{k}", [x[k] for x in r])
            if fig == "fig7":
                put(f"seeds.{fig}.{lo}-{hi}.alpha_mean", [x["alpha_mean"] for x in r])
            else:
                for w in ("plain", "bumps", "after"):
                    vals = [x["alpha_windows"][w] for x in r]
                    put(f"seeds.{fig}.{lo}-{hi}.alpha.{w}", [min(vals), max(vals)])
    tyre9 = [OUT[f"seeds.fig9.{s}"]["tyre"] for s in range(1, 11)]
    put("seeds.fig9.tyre_range", [min(tyre9), max(tyre9)])
    put("seeds.fig9.tyre_worse_on", sum(x > 0 for x in tyre9))
    for fig in ("fig7", "fig9", "fig9_linear"):
        for k in ("acc", "defl"):
            vals = [OUT[f"seeds.{fig}.{s}"][k] for s in range(1, 11)]
            put(f"seeds.{fig}.{k}_range", [min(vals), max(vals)])


def table(v: dict) -> dict:
    """passive, car and change of the report's five measures, rounded as the docs print them."""
    out = {}
    for k in ("acc_rms", "defl_rms", "defl_peak", "tire_rms", "load_ratio"):
        out[k] = [
            float(f"{v['cars']['passive'][k]:.4g}"),
            float(f"{v['cars']['car'][k]:.4g}"),
            pct(v["change"]["car"][k]),
        ]
    return out


def fig7_section() -> None:
    _, tuned, v = run("fig7")
    put("fig7.tuned", table(v))
    put("fig7.tuned.alpha", [v["alpha"]["min"], v["alpha"]["max"], round(v["alpha"]["mean"], 3)])
    _, paper, vp = run("paper/fig7")
    put("fig7.paper", table(vp))
    put(
        "fig7.paper.alpha",
        [round(vp["alpha"]["min"], 3), round(vp["alpha"]["max"], 3), round(vp["alpha"]["mean"], 3)],
    )
    u_t, u_p = rms(tuned["ctrl.u"]), rms(paper["ctrl.u"])
    put("fig7.force_rms.tuned_paper", [round(u_t, 1), round(u_p, 2), pct(u_p / u_t)])
    t, a = paper.t, paper["ctrl.alpha"][:, 0]
    t99 = first_time(t, a > 0.99)
    put("fig7.paper.alpha_passes_0.99_at", t99)
    put("fig7.paper.alpha_min_after_that", float(a[t >= t99].min()))


def bump_times(system, block):
    p = system.block_params[block][0]
    return [(b.t1, b.t1 + (b.length or p.length) / p.v) for b in p.bumps]


def fig8_section() -> None:
    system, res, v = run("fig8")
    put("fig8.tuned", table(v))
    put("fig8.tuned.alpha_windows", windows(v))
    t, a = res.t, res["ctrl.alpha"][:, 0]
    bumps = bump_times(system, "road")
    rise, fall, peak = [], [], []
    for i, (t1, t2) in enumerate(bumps):
        nxt = bumps[i + 1][0] if i + 1 < len(bumps) else t[-1] + 1.0
        rise.append(round(first_time(t, (t >= t1) & (a > 0.3)) - t1, 3))
        above = np.flatnonzero((t >= t2) & (t < nxt) & (a >= 0.05))
        fall.append(round(float(t[above[-1] + 1]) - t2, 3))
        peak.append(round(float(a[(t >= t1) & (t < nxt)].max()), 4))
    put("fig8.tuned.alpha_before_first_bump_max", float(a[t < bumps[0][0]].max()))
    put("fig8.tuned.alpha_passes_0.3_after_bump_start", rise)
    put("fig8.tuned.alpha_peak_per_bump", peak)
    put("fig8.tuned.alpha_below_0.05_after_bump_end", fall)
    _, paper, vp = run("paper/fig8")
    put("fig8.paper", table(vp))
    put("fig8.paper.alpha_windows", windows(vp))
    ap = paper["ctrl.alpha"][:, 0]
    put("fig8.paper.alpha_first_0.99_at", first_time(t, ap > 0.99))
    gap = (t >= bumps[0][1] + 2.0) & (t < bumps[1][0])
    put("fig8.paper.alpha_min_between_bumps_1_2", round(float(ap[gap].min()), 3))
    put("fig8.paper.alpha_min_after_first_0.99", round(float(ap[t >= first_time(t, ap > 0.99)].min()), 3))


def fig9_section() -> None:
    _, res, v = run("fig9")
    put("fig9.tuned", table(v))
    put("fig9.tuned.alpha_windows", windows(v))
    put("fig9.tuned.force_cmd_rms", round(rms(res["ctrl.u"]), 1))
    put("fig9.tuned.loop_error_rms", round(rms(res["loop.error"]), 1))
    put("fig9.tuned.valve_max_abs", round(float(np.abs(res["loop.u"]).max()), 2))
    put("fig9.tuned.force_max_abs", round(float(np.abs(res["car.force"]).max()), 1))
    _, pres, vp = run("paper/fig9", limits=False)
    put("fig9.paper.status", [pres.status, pres.stop_time, pres.stop_block, pres.stop_port])
    put("fig9.paper.alpha_windows", windows(vp))
    travel = np.abs(pres["car.deflection"][:, 0])
    for lim in (0.1, 0.2, 0.3):
        put(f"fig9.paper.travel_passes_{lim}_at", first_time(pres.t, travel > lim))
    _, lres, _ = run("paper/fig9")
    put("fig9.paper.with_limits", [lres.status, lres.stop_time, lres.message])


def fig9_linear_section() -> None:
    _, _, v = run("fig9_linear")
    put("fig9_linear.tuned", table(v))
    put("fig9_linear.tuned.alpha_windows", windows(v))
    _, pres, vp = run("paper/fig9_linear")
    put("fig9_linear.paper", table(vp))
    a = pres["ctrl.alpha"][:, 0]
    below = np.flatnonzero(a < 0.99)
    put("fig9_linear.paper.alpha_at_least_0.99_from", float(pres.t[below[-1] + 1]) if below.size else 0.0)
    _, tres, _ = run("fig9_linear")
    put("fig9_linear.force_rms.tuned_paper", [round(rms(tres["ctrl.u"]), 1), round(rms(pres["ctrl.u"]), 2)])
    _, f8t, _ = run("fig8")
    _, f8p, _ = run("paper/fig8")
    put("fig8.force_rms.tuned_paper", [round(rms(f8t["ctrl.u"]), 1), round(rms(f8p["ctrl.u"]), 2)])


def fig4_section() -> None:
    for preset in ("fig4", "paper/fig4"):
        system, res = load(DIAGRAMS / f"{preset}.yaml"), None
        res = simulate(system, backend="numba")
        m = report.compute_metrics(system, res)
        for name, fit in m["fit"].items():
            put(
                f"{preset}.fit.{name}",
                {k: (round(x, 5) if isinstance(x, float) else x) for k, x in fit.items()},
            )
        h = np.array([v["road.h"] for v in system.variants])
        f_peak = np.abs(res["ctrl.f"]).max(axis=0)
        f_rms = np.sqrt(np.mean(res["ctrl.f"][res.t >= 1.0] ** 2, axis=0))
        put(f"{preset}.f_peak", [round(float(x), 3) for x in f_peak])
        put(f"{preset}.f_peak_over_h", [round(float(x), 1) for x in f_peak / h])
        put(f"{preset}.f_rms_over_h", [round(float(x), 1) for x in f_rms / h])
        put(f"{preset}.alpha_all_zero", bool(np.all(res["ctrl.alpha"] == 0.0)))


CLIFF = [0.0279, 0.0280, 0.0282, 0.0283, 0.0284, 0.0285, 0.029, 0.03]


def cliff_section() -> None:
    ps = 1.03425e7
    for b0 in CLIFF:
        sets = {"ctrl.eso.b0": b0}
        _, lim, _ = run("fig9", sets=sets)
        put(f"cliff.{b0}.limits", [lim.status, lim.stop_time, lim.message])
        _, thr, _ = run("fig9", sets=sets, limits=False)
        d = np.abs(thr["car.deflection"][:, 0])
        put(
            f"cliff.{b0}.through",
            {
                "status": thr.status,
                "rms_defl": float(f"{rms(d):.3g}"),
                "peak_defl": float(f"{d.max():.3g}"),
                "max_dP_over_Ps": round(float(np.abs(thr["car.dP"]).max() / ps), 2),
                "defl_passes_0.3_at": first_time(thr.t, d > 0.3),
            },
        )


def changes(fig: str, seeds, sets: dict, diagram=None) -> dict:
    out = {"acc": [], "defl": [], "tyre": [], "alpha_mean": [], "alpha_max": [], "plain_alpha": []}
    for s in seeds:
        _, _, v = run(diagram or fig, seed=s, sets=sets)
        ch = v["change"]["car"]
        out["acc"].append(pct(ch["acc_rms"]))
        out["defl"].append(pct(ch["defl_rms"]))
        out["tyre"].append(pct(ch["tire_rms"]))
        out["alpha_mean"].append(round(v["alpha"]["mean"], 3))
        out["alpha_max"].append(round(v["alpha"]["max"], 3))
        out["plain_alpha"].append(round(v["alpha"]["windows"].get("plain", float("nan")), 3))
    return out


def kf_feedforward_fig9() -> dict:
    """fig9 with the force loop's feed-forward fed from the Kalman filter's velocity estimates."""
    d = yaml.safe_load((DIAGRAMS / "fig9.yaml").read_text())
    d["blocks"]["ctrl"]["file"] = str(DIAGRAMS / "subsystems" / "adaptive_adrc.yaml")
    for c in d["connections"]:
        if c == {"from": "car.zs_dot", "to": "loop.zs_dot"}:
            c["from"] = "ctrl.zs_dot_hat"
        if c == {"from": "car.zus_dot", "to": "loop.zus_dot"}:
            c["from"] = "ctrl.zus_dot_hat"
    return d


def search_section() -> None:
    """The hand search's steps (docs/reproduction.md, 'How the tuned values were found')."""
    s15, s110 = range(1, 6), range(1, 11)
    pn = PAPER_NOTES_SET
    put("search.1.paper_notes_set.fig7", changes("fig7", s15, pn))
    put("search.2.alpha_held_0.fig7", changes("fig7", s15, {**pn, **held(0.0)}))
    put("search.2.alpha_held_1.fig7", changes("fig7", s15, {**pn, **held(1.0)}))
    for sp in (0.03, 0.01, 0.003):
        put(
            f"search.3.sigma_{sp}.held_0.fig7",
            changes("fig7", s15, {**pn, **held(0.0), "ctrl.kf.sigma_pseudo": sp}),
        )
    step3 = {**pn, "ctrl.kf.sigma_pseudo": 0.01}
    put("search.3.sigma_0.01.adaptive.fig7", changes("fig7", s15, step3))
    for kd in (6.0, 8.0):
        put(f"search.4.kd_{kd}.fig7", changes("fig7", s15, {**step3, "ctrl.nlsef.kd": kd}))
    put("search.4.nlsef_w_3.fig7", changes("fig7", s15, {**step3, "ctrl.nlsef.w": 3.0}))
    w3 = {**step3, "ctrl.eso.w": 3.0}
    put("search.4.eso_w_3.thr_1.7.fig7", changes("fig7", s15, w3))
    for thr in (2.0, 2.3):
        for fig in ("fig7", "fig8", "fig9"):
            put(f"search.4.eso_w_3.thr_{thr}.{fig}", changes(fig, s15, {**w3, "ctrl.env.threshold": thr}))
    for thr in (1.7, 2.0):
        for fig in ("fig7", "fig9"):
            sets = {**step3, "ctrl.eso.w": 2.5, "ctrl.env.threshold": thr}
            put(f"search.4.eso_w_2.5.thr_{thr}.{fig}", changes(fig, s15, sets))
    kf = kf_feedforward_fig9()
    put("search.5.kf_feedforward.fig9", changes("fig9", s15, {}, diagram=kf))
    # paper-notes, checked: the loop with the estimates' feed-forward and the ESO at w = 2 (step 3's set)
    put("search.5.kf_feedforward.step3.fig9", changes("fig9", s15, step3, diagram=kf))
    put("search.6.fig9_linear_all", changes("fig9_linear", s110, {}))


SECTIONS = {
    "seeds": seeds_section,
    "fig7": fig7_section,
    "fig8": fig8_section,
    "fig9": fig9_section,
    "fig9_linear": fig9_linear_section,
    "fig4": fig4_section,
    "cliff": cliff_section,
    "search": search_section,
}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "out" / "reproduction_numbers.json"))
    ap.add_argument("--only", nargs="*", choices=sorted(SECTIONS), help="sections to run (default: all)")
    args = ap.parse_args(argv)
    for name in args.only or SECTIONS:
        SECTIONS[name]()
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(OUT, indent=1, default=str))
    print(f"written: {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
