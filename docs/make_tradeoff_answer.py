"""Numbers and plots of docs/tradeoff.md's answer (issue 13): the tuned presets on the test roads.

Run from the repository root after ``blockrun tune`` (its test studies in out/tune_<figure>/)::

    .venv/bin/python docs/make_tradeoff_answer.py transmissibility   # blockrun linearize, a minute
    .venv/bin/python docs/make_tradeoff_answer.py timing OUT_DIR ...  # alpha against the bumps (runs)
    .venv/bin/python docs/make_tradeoff_answer.py answer OUT_DIR ...  # the claims, from study.json
    .venv/bin/python docs/make_tradeoff_answer.py front OUT_DIR ...   # one sheet: passive, LQR, alpha, adaptive

``OUT_DIR`` is a tune output folder (``out/tune_fig9_linear``): its ``test/study.json`` and
``test_study.yaml``. ``timing`` runs the study's reference variant once more on the test seeds as
one batch (recording alpha and the deflection, which study.json does not keep) and writes
``timing.json`` there.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

F_GRID = np.logspace(-1, np.log10(30.0), 300)


def _lin(sets: dict, label: str):
    from runner.api import load
    from runner.linearize import linearize

    system = load(ROOT / "diagrams" / "fig9_linear.yaml", sets=sets)
    outs = ["car.zs_ddot", "car.deflection", "car.tire_force"]
    lin = linearize(
        system, ["road.y"], outs + ["passive.zs_ddot", "passive.deflection", "passive.tire_force"], at=3.0
    )
    z = np.exp(2j * math.pi * F_GRID * lin.period)
    resp = np.array([np.asarray(lin.sys(zz)).reshape(-1) for zz in z])  # (f, outputs)
    print(
        f"{label}: {len(lin.states)} states, poles max Re {max(np.log(lin.sys.poles().astype(complex)).real) / lin.period:.3f} 1/s"
    )
    return np.abs(resp)


def transmissibility(out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from blocks.suspension_lqr import closed_loop_ss, lqr_gain, passive_transmissibility
    from blocks.suspension_lqr import transmissibility as tr

    curves = {}
    for a in (0.0, 1.0):
        curves[a] = _lin({"ctrl.alpha_sw.fixed": a}, f"fixed alpha {a:g}")
    passive_hand = passive_transmissibility(F_GRID)
    K, _, _ = lqr_gain(1.0, 1.0)
    lqr = tr(*closed_loop_ss(K), F_GRID)
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.4))
    panels = (
        ("zs_ddot", "body acceleration / road height (1/s$^2$)"),
        ("deflection", "deflection / road height (-)"),
        ("tire_force", "dynamic tyre force / road height (N/m)"),
    )
    rows = {}
    for j, (ax, (key, label)) in enumerate(zip(axes, panels)):
        ax.loglog(F_GRID, curves[0.0][:, 3 + j], "k-", lw=2, label="passive (linearised diagram)")
        ax.loglog(F_GRID, passive_hand[key], "y:", lw=1.5, label="passive (by hand)")
        ax.loglog(F_GRID, curves[0.0][:, j], "C0-", label="ADRC, fixed alpha = 0")
        ax.loglog(F_GRID, curves[1.0][:, j], "C3-", label="ADRC, fixed alpha = 1")
        ax.loglog(F_GRID, lqr[key], "C2--", lw=1, label="LQR (w_defl 1, w_tyre 1)")
        ax.set_xlabel("frequency (Hz)")
        ax.set_ylabel(label)
        ax.grid(True, which="both", alpha=0.3)
        for name, c in (
            ("passive", curves[0.0][:, 3 + j]),
            ("alpha0", curves[0.0][:, j]),
            ("alpha1", curves[1.0][:, j]),
        ):
            i = int(np.argmax(c))
            rows[f"{key}.{name}"] = {
                "peak": float(c[i]),
                "f_peak": float(F_GRID[i]),
                "at_1.2Hz": float(np.interp(1.2, F_GRID, c)),
                "at_4Hz": float(np.interp(4.0, F_GRID, c)),
                "at_11Hz": float(np.interp(11.3, F_GRID, c)),
            }
    axes[0].legend(loc="lower right", fontsize=7)
    fig.suptitle(
        "Transmissibility from road height (Bode magnitude): fig9_linear linearised by `blockrun linearize` "
        "(alpha held; Kalman filter settled, at = 3 s)",
        fontsize=10,
    )
    fig.tight_layout()
    fig.savefig(out / "transmissibility_adrc.png", dpi=110)
    err = float(np.max(np.abs(curves[0.0][:, 3] / passive_hand["zs_ddot"] - 1)))
    print(f"passive from the linearised diagram vs by hand: max relative difference {err:.2e} (zs'')")
    (out / "transmissibility_adrc.json").write_text(json.dumps(rows, indent=1))
    for k, v in rows.items():
        print(k, {a: round(b, 4) for a, b in v.items()})


def _test_plan(run_dir: Path):
    from runner.study.spec import load_study

    study = load_study(run_dir / "test_study.yaml")
    data = json.loads((run_dir / "test" / "study.json").read_text())
    return study, data


def timing(run_dirs: list[Path]) -> None:
    """Per bump: does alpha reach 0.3 before the deflection peak? alpha's first crossing after the bump start."""
    from runner.study.batch import _simulate
    from runner.study.plan import make_plan

    for run_dir in run_dirs:
        study, data = _test_plan(run_dir)
        ref = [v for v in study.variants if v.name == study.spec.reference]
        study.variants = ref
        seeds = data["seeds"]
        t_end, dt = data["sim"]["t_end"], data["sim"]["dt"]
        plan = make_plan(study, seeds, t_end=t_end, dt=dt, chunk=len(seeds))
        task = plan.tasks[0]
        res = _simulate(task, seeds)
        t = np.asarray(res.t)
        from runner.api import load

        system = load(study.diagram_path)
        bp = system.block_params["bumps"][0]
        starts = [float(b.t1) for b in bp.bumps]
        dur = (bp.length) / bp.v
        alpha = np.asarray(res[task.car["alpha"]])
        defl = np.abs(np.asarray(res[task.car["defl"]]))
        rows = []
        for i, s in enumerate(seeds):
            for b, t1 in enumerate(starts):
                end = min(t1 + dur + 0.5, starts[b + 1] if b + 1 < len(starts) else t_end)
                w = (t >= t1) & (t <= end)
                k_pk = np.flatnonzero(w)[int(np.argmax(defl[w, i]))]
                before = (t >= t1) & (t <= t[k_pk])
                cross = np.flatnonzero(w & (alpha[:, i] >= 0.3))
                rows.append(
                    {
                        "seed": s,
                        "bump": b,
                        "t_peak": float(t[k_pk] - t1),
                        "alpha_at_peak": float(alpha[k_pk, i]),
                        "reached_before_peak": bool(np.any(alpha[before, i] >= 0.3)),
                        "t_cross": float(t[cross[0]] - t1) if cross.size else None,
                    }
                )
        n_ok = sum(r["reached_before_peak"] for r in rows)
        crosses = [r["t_cross"] for r in rows if r["t_cross"] is not None]
        peaks = [r["t_peak"] for r in rows]
        summ = {
            "bumps": len(rows),
            "alpha_0.3_before_peak": n_ok,
            "share": n_ok / len(rows),
            "t_peak_median": float(np.median(peaks)),
            "t_cross_median": float(np.median(crosses)) if crosses else None,
            "t_cross_range": [float(min(crosses)), float(max(crosses))] if crosses else None,
            "never_crossed": len(rows) - len(crosses),
            "bump_duration": dur,
        }
        (run_dir / "timing.json").write_text(json.dumps({"summary": summ, "rows": rows}, indent=1))
        print(run_dir.name, json.dumps(summ))


def answer(run_dirs: list[Path]) -> None:
    for run_dir in run_dirs:
        data = json.loads((run_dir / "test" / "study.json").read_text())
        obj = data["objective"]
        n = len(data["seeds"])
        fixed = [v for v in obj if v.startswith("alpha_")]
        ad = obj["adaptive"]

        def win(a, b):
            return a is not None and (b is None or a < b)

        per = {v: sum(win(a, b) for a, b in zip(ad, obj[v])) for v in fixed}
        all_ = sum(all(win(a, obj[v][i]) for v in fixed) for i, a in enumerate(ad))
        mx = data["measures"]["adaptive"].get("plain.max_alpha")
        plain_ok = sum(x is not None and x < 0.05 for x in mx) if mx else None
        comfort = [
            a / p
            for a, p in zip(
                data["measures"]["adaptive"]["plain.rms_acc_wk"], data["passive"]["plain.rms_acc_wk"]
            )
            if a is not None
        ]
        comfort_all = [
            a / p
            for a, p in zip(data["measures"]["adaptive"]["all.rms_acc"], data["passive"]["all.rms_acc"])
            if a is not None
        ]
        means = {v: float(np.mean([x for x in obj[v] if x is not None])) for v in obj}
        best_fixed = min(fixed, key=lambda v: means[v])
        out = {
            "roads": n,
            "wins_vs": per,
            "wins_vs_every_fixed": all_,
            "plain_max_alpha_below_0.05": plain_ok,
            "comfort_wk_plain_ratio_mean": float(np.mean(comfort)),
            "comfort_wk_plain_better_roads": sum(c < 1 for c in comfort),
            "rms_acc_all_ratio_mean": float(np.mean(comfort_all)),
            "rms_acc_all_better_roads": sum(c < 1 for c in comfort_all),
            "objective_mean": means,
            "best_fixed": best_fixed,
            "failed": {k: len(v) for k, v in data.get("failed", {}).items()},
        }
        m, pas = data["measures"], data["passive"]
        oracle = []
        for i in range(n):
            try:
                pk = min(m[v]["bumps.peak_defl"][i] for v in fixed) / pas["bumps.peak_defl"][i]
                o = (
                    m["alpha_0"]["plain.rms_acc_wk"][i] / pas["plain.rms_acc_wk"][i]
                    + pk
                    + 0.5 * m["alpha_0"]["all.rms_tyre"][i] / pas["all.rms_tyre"][i]
                )
            except TypeError:
                o = None
            oracle.append(o)
        out["oracle_objective_mean"] = float(np.mean([o for o in oracle if o is not None]))
        out["oracle_beats_alpha_0_roads"] = sum(
            o is not None and b is not None and o < b for o, b in zip(oracle, obj["alpha_0"])
        )
        (run_dir / "answer.json").write_text(json.dumps(out, indent=1))
        print(run_dir.name, json.dumps(out, indent=1))


def front(run_dirs: list[Path], out: Path) -> None:
    """One sheet: the LQR front, passive, fixed alpha and adaptive, plain road (0-7 s), absolute values."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from blocks.suspension_lqr import hrovat_front

    fr = {wt: hrovat_front(np.logspace(-4, 3, 99), w_tyre=wt) for wt in (0.0, 1.0)}
    fig, axes = plt.subplots(1, 2, figsize=(13, 5))
    pairs = (
        ("plain.rms_defl", "rms_defl", 1e3, "RMS deflection, plain road (mm)"),
        ("plain.rms_tyre", "rms_tyre", 1.0, "RMS dynamic tyre force, plain road (N)"),
    )
    for ax, (key, lkey, scale, label) in zip(axes, pairs):
        for wt, f in fr.items():
            ax.plot(
                f[lkey] * scale,
                f["rms_acc_wk"],
                "-",
                color="C2" if wt else "C8",
                lw=1,
                label=f"LQR front (full state, stationary), tyre weight {wt:g}",
            )
        p = fr[0.0]["passive"]
        ax.plot(p[lkey] * scale, p["rms_acc_wk"], "ks", mfc="none", ms=9, label="passive (Lyapunov)")
        for j, run_dir in enumerate(run_dirs):
            data = json.loads((run_dir / "test" / "study.json").read_text())
            m, pas = data["measures"], data["passive"]
            mk = "o^"[j % 2]
            name = run_dir.name.removeprefix("tune_")

            def mean(vals):
                v = [x for x in vals if x is not None]
                return float(np.mean(v))

            ax.plot(
                mean(pas[key]) * scale,
                mean(pas["plain.rms_acc_wk"]),
                "s",
                color="k",
                ms=6,
                label=f"passive, {name} (test roads)",
            )
            fixed = sorted((v for v in m if v.startswith("alpha_")), key=lambda v: float(v.split("_")[1]))
            xs = [mean(m[v][key]) * scale for v in fixed]
            ys = [mean(m[v]["plain.rms_acc_wk"]) for v in fixed]
            ax.plot(xs, ys, mk + "-", color="C0" if j == 0 else "C9", ms=5, label=f"fixed alpha 0..1, {name}")
            for v, x, y in zip(fixed, xs, ys):
                ax.annotate(v.split("_")[1], (x, y), textcoords="offset points", xytext=(3, 3), fontsize=7)
            ax.plot(
                mean(m["adaptive"][key]) * scale,
                mean(m["adaptive"]["plain.rms_acc_wk"]),
                mk,
                color="C3",
                ms=9,
                label=f"adaptive (tuned), {name}",
            )
        ax.set_xlabel(label)
        ax.set_ylabel("ISO 2631-1 a$_w$ (Wk), plain road (m/s$^2$)")
        ax.grid(True, alpha=0.3)
        ax.set_ylim(0, 1.6)
    axes[0].set_xlim(0, 60)
    axes[1].set_xlim(0, 3000)
    axes[0].legend(fontsize=7, loc="upper right")
    fig.suptitle(
        "One sheet: the linear optimum (LQR), passive, fixed alpha and the adaptive ADRC "
        "(means over the 100 test roads, plain-road window 0-7 s)",
        fontsize=10,
    )
    fig.tight_layout()
    fig.savefig(out / "tradeoff_front_all.png", dpi=110)
    print(f"wrote {out / 'tradeoff_front_all.png'}")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "what",
        choices=["transmissibility", "timing", "answer", "front", "probe", "separability", "probe_rate"],
    )
    ap.add_argument("--study", type=Path, default=ROOT / "diagrams" / "studies" / "tradeoff_fig9_linear.yaml")
    ap.add_argument("runs", nargs="*", type=Path)
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "img")
    a = ap.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    if a.what == "transmissibility":
        transmissibility(a.out)
    elif a.what == "timing":
        timing(a.runs)
    elif a.what == "probe_rate":
        probe_rate(a.out / "probe_rate.json")
    elif a.what == "separability":
        separability(list(range(1, 21)), a.out / "separability.json")
    elif a.what == "probe":
        probe(a.study, [1, 2, 3], 12.0, 0.0005, a.out / "probe.json")
    elif a.what == "answer":
        answer(a.runs)
    else:
        front(a.runs, a.out)


def _bump_rows(t, alpha, defl, starts, dur, t_end):
    rows = []
    for b, t1 in enumerate(starts):
        end = min(t1 + dur + 0.5, starts[b + 1] if b + 1 < len(starts) else t_end)
        w = (t >= t1) & (t <= end)
        k_pk = np.flatnonzero(w)[int(np.argmax(defl[w]))]
        before = (t >= t1) & (t <= t[k_pk])
        cross = np.flatnonzero(w & (alpha >= 0.3))
        rows.append(
            {
                "bump": b,
                "t_peak": float(t[k_pk] - t1),
                "reached_before_peak": bool(np.any(alpha[before] >= 0.3)),
                "t_cross": float(t[cross[0]] - t1) if cross.size else None,
            }
        )
    return rows


def probe(study_file: Path, seeds: list[int], t_end: float, dt: float, out: Path) -> None:
    """Fast detectors on the train seeds: objective, alpha on the plain road, alpha against the bumps."""
    from runner.study import tune as tm
    from runner.study.batch import _measure
    from runner.study.measures import try_objective
    from runner.study.spec import load_study

    study = load_study(study_file)
    task = tm._reference_task(study, seeds, t_end, dt, ())
    base = {"ctrl.eso.w": 3.0, "ctrl.nlsef.w": 2.0, "ctrl.kf.sigma_pseudo": 0.01}
    cands = []
    for wc, tau in ((4.0, 0.1), (40.0, 0.01)):
        for rho, thr in ((2.0, 2.3), (8.0, 2.3), (8.0, 4.0), (20.0, 4.0)):
            cands.append(
                base
                | {"ctrl.env.wc": wc, "ctrl.lpf.tau": tau, "ctrl.mit.rho": rho, "ctrl.env.threshold": thr}
            )
    scen = [tm._Scenario(c, s, cand) for c, cand in enumerate(cands) for s in seeds]
    res = tm._simulate(task, scen)
    print("status", res.status, res.message[:200] if res.message else "")
    t = np.asarray(res.t)
    from runner.api import load

    bp = load(study.diagram_path).block_params["bumps"][0]
    starts, dur = [float(b.t1) for b in bp.bumps], bp.length / bp.v
    out_rows = []
    for i, sc in enumerate(scen):
        m = _measure(task, res, i)
        obj = (
            try_objective(m["values"], m["passive"], study.spec.objective)[0] if m["status"] == "ok" else None
        )
        a = np.asarray(res[task.car["alpha"]][:, i])
        d = np.abs(np.asarray(res[task.car["defl"]][:, i]))
        plain = t <= 7.0
        rows = _bump_rows(t, a, d, starts, dur, t[-1])
        out_rows.append(
            {
                "candidate": cands[sc.candidate],
                "seed": sc.seed,
                "objective": obj,
                "plain_max_alpha": float(a[plain].max()),
                "bumps": rows,
            }
        )
    for c, cand in enumerate(cands):
        rs = [r for r in out_rows if r["candidate"] == cand]
        objs = [r["objective"] for r in rs]
        n_ok = sum(b["reached_before_peak"] for r in rs for b in r["bumps"])
        cr = [b["t_cross"] for r in rs for b in r["bumps"] if b["t_cross"] is not None]
        print(
            f"wc {cand['ctrl.env.wc']:4g} tau {cand['ctrl.lpf.tau']:5g} rho {cand['ctrl.mit.rho']:4g} thr {cand['ctrl.env.threshold']:3g}: "
            f"objective {np.mean(objs):.4f}, plain max alpha {max(r['plain_max_alpha'] for r in rs):.3f}, "
            f"alpha >= 0.3 before the peak on {n_ok}/{3 * len(rs)} bumps, first crossing after the bump start "
            f"{(min(cr) if cr else float('nan')):.3f}-{(max(cr) if cr else float('nan')):.3f} s, "
            f"peak at {np.median([b['t_peak'] for r in rs for b in r['bumps']]):.3f} s"
        )
    out.write_text(json.dumps(out_rows, indent=1))


def separability(seeds: list[int], out: Path) -> None:
    """Can a threshold on the detector's signals tell a bump from the road before the deflection peak?

    The default preset of fig9_linear on ``seeds`` (one batch, 12 s, dt 0.5 ms, sensor seeds
    unpinned). Per road: the max of |f| (ESO z3), |alpha_dot| (MIT rule, before the envelope) and
    |z3_dot| on the plain road (1-7 s); per bump: their max between the bump's start and its own
    deflection peak. A threshold that keeps 95 % of the roads quiet is the 95th percentile of the
    plain-road maxima; the share of bumps above it is what an ideal (lag-free) detector on that
    signal could catch before the peak.
    """
    from runner.api import simulate

    sigs = ["ctrl.f", "ctrl.mit.alpha_dot", "ctrl.eso.z3_dot"]
    unpin = {f"ctrl.{s}.seed": None for s in ("acc_s", "acc_us", "pot")}
    import yaml

    d = yaml.safe_load((ROOT / "diagrams" / "fig9_linear.yaml").read_text())
    d["blocks"]["ctrl"]["file"] = str(ROOT / "diagrams" / "subsystems" / "adaptive_adrc.yaml")
    d["sweep"] = {"mode": "zip", "params": {"sim.seed": list(seeds)}}
    res = simulate(d, sets=unpin, t_end=12.0, dt=0.0005, log=sigs + ["car.deflection"])
    t = np.asarray(res.t)
    defl = np.abs(np.asarray(res["car.deflection"]))
    plain = (t > 1.0) & (t < 7.0)
    result = {}
    for sname in sigs:
        a = np.abs(np.asarray(res[sname]))
        road_max = a[plain].max(axis=0)
        pre = []
        for i in range(len(seeds)):
            for t1 in (7.0, 9.0, 11.0):
                w = (t >= t1) & (t <= t1 + 0.5)
                k_pk = np.flatnonzero(w)[int(np.argmax(defl[w, i]))]
                pre.append(float(a[(t >= t1) & (t <= t[k_pk]), i].max()))
        thr = float(np.percentile(road_max, 95))
        caught = sum(p > thr for p in pre)
        result[sname] = {
            "plain_max_median": float(np.median(road_max)),
            "threshold_95": thr,
            "pre_peak_median": float(np.median(pre)),
            "bumps_above": caught,
            "bumps": len(pre),
        }
        print(
            sname,
            json.dumps({k: round(v, 3) if isinstance(v, float) else v for k, v in result[sname].items()}),
        )
    out.write_text(json.dumps({"seeds": list(seeds), "signals": result}, indent=1))


def probe_rate(out: Path) -> None:
    """The rate detector (departure): rho over a grid on the train roads 1-3, objective and alpha."""
    from runner.study import tune as tm
    from runner.study.batch import _measure
    from runner.study.measures import try_objective
    from runner.study.spec import load_study

    study = load_study(ROOT / "docs" / "tune" / "tradeoff_fig9_linear_rate.yaml")
    seeds = [1, 2, 3]
    task = tm._reference_task(study, seeds, 12.0, 0.0005, ())
    cands = [{"ctrl.mit.rho": r} for r in (0.001, 0.0013, 0.0016, 0.002, 0.0025, 0.003, 0.004, 0.006)]
    scen = [tm._Scenario(c, s, cand) for c, cand in enumerate(cands) for s in seeds]
    res = tm._simulate(task, scen)
    t = np.asarray(res.t)
    starts, dur = [7.0, 9.0, 11.0], 5.0 / 15.0
    rows = []
    for i, sc in enumerate(scen):
        m = _measure(task, res, i)
        obj = (
            try_objective(m["values"], m["passive"], study.spec.objective)[0] if m["status"] == "ok" else None
        )
        a = np.asarray(res[task.car["alpha"]][:, i])
        d = np.abs(np.asarray(res[task.car["defl"]][:, i]))
        rows.append(
            {
                "candidate": cands[sc.candidate],
                "seed": sc.seed,
                "objective": obj,
                "plain_max_alpha": float(a[t <= 7.0].max()),
                "plain_max_alpha_after_1s": float(a[(t >= 1.0) & (t <= 7.0)].max()),
                "first_alpha_0.05": float(t[np.argmax(a >= 0.05)]) if (a >= 0.05).any() else None,
                "bumps": _bump_rows(t, a, d, starts, dur, t[-1]),
            }
        )
    for cand in cands:
        rs = [r for r in rows if r["candidate"] == cand]
        n_ok = sum(b["reached_before_peak"] for r in rs for b in r["bumps"])
        print(
            f"rho {cand['ctrl.mit.rho']:g}: objective {np.mean([r['objective'] for r in rs]):.4f}, "
            f"plain max alpha {max(r['plain_max_alpha'] for r in rs):.3f} (after 1 s "
            f"{max(r['plain_max_alpha_after_1s'] for r in rs):.3f}; first >= 0.05 at {[r['first_alpha_0.05'] for r in rs]}), alpha >= 0.3 before the peak {n_ok}/9"
        )
    out.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
