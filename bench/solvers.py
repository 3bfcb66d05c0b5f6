"""The variable-step solvers against scipy's ``solve_ivp``: error against work, on the same problems.

    python bench/solvers.py                 # Van der Pol mu = 1000 (stiff) and mu = 1, fig9 dopri5 vs rk4
    python bench/solvers.py --quick         # fewer tolerances, no fig9

Problems (``blocks/oscillators.py``'s ``van_der_pol``, x(0) = 2, x'(0) = 0):

Both blockrun runs set ``max_step`` to the run's length, so the steps are the error control's
alone (the record grid is filled from each step's interpolant), as solve_ivp's are.

* stiff: mu = 1000 on [0, 3000] s, recorded every 1 s; blockrun ``rodas3`` (numba, compiled once
  before timing) against ``solve_ivp`` Radau, BDF and LSODA at the same rtol (atol = rtol / 1000);
* non-stiff: mu = 1 on [0, 20] s, recorded every 0.1 s; blockrun ``dopri5`` against RK45 and DOP853.

The error is the largest |x - x_ref| on the record grid, x_ref from Radau (stiff) or DOP853
(non-stiff) at rtol = atol = 1e-12. Function evaluations are blockrun's (``Results.meta
["solver_stats"]``: the finite-difference Jacobian columns counted) and scipy's ``nfev``
(its finite-difference Jacobians counted too, as ``nfev``). Wall times are the best of
``--repeat`` runs; blockrun's is ``Results.wall_time`` (the loop and its checks, no compile). The
load average is printed first: on a shared machine compare ratios measured in one run.

fig9 (the paper's Fig. 9, hydraulic car and ADRC, 20 s): dopri5 at rtol 1e-6 against rk4 at
dt = 0.2 ms, both numba: the Fig. 9 measures (RMS body acceleration, RMS and peak deflection of
the active car) and their relative difference, steps and wall time.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _vdp_yaml(folder: Path, mu: float, t_end: float, dt: float, solver: str, rtol: float) -> Path:
    p = folder / f"vdp_{solver}_{mu:g}_{rtol:g}.yaml"
    p.write_text(
        f"name: vdp\nsim: {{t_end: {t_end}, dt: {dt}, solver: {solver}, rtol: {rtol}, atol: {rtol * 1e-3}, "
        f"max_step: {t_end}}}\n"
        f"blocks:\n  osc: {{type: van_der_pol, params: {{mu: {mu}, x0: 2.0}}}}\n"
    )
    return p


def _blockrun(path: Path, repeat: int):
    from runner.api import simulate

    best = None
    for _ in range(repeat):
        r = simulate(str(path), backend="numba")
        if best is None or r.wall_time < best.wall_time:
            best = r
    return best


def _scipy(method: str, mu: float, t_end: float, t_eval, rtol: float, repeat: int):
    from scipy.integrate import solve_ivp

    def f(t, y):
        return [y[1], mu * (1.0 - y[0] * y[0]) * y[1] - y[0]]

    best, sol = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        sol = solve_ivp(
            f, (0.0, t_end), [2.0, 0.0], method=method, rtol=rtol, atol=rtol * 1e-3, t_eval=t_eval
        )
        best = min(best, time.perf_counter() - t0)
    return sol, best


def problem(
    name: str, mu: float, t_end: float, dt: float, ours: str, theirs: list[str], ref: str, rtols, repeat
):
    from scipy.integrate import solve_ivp

    t_eval = np.arange(0, round(t_end / dt) + 1) * dt

    def f(t, y):
        return [y[1], mu * (1.0 - y[0] * y[0]) * y[1] - y[0]]

    x_ref = solve_ivp(f, (0, t_end), [2.0, 0.0], method=ref, rtol=1e-12, atol=1e-12, t_eval=t_eval).y[0]
    print(
        f"\n{name}: Van der Pol mu = {mu:g} on [0, {t_end:g}] s, record every {dt:g} s (reference {ref} 1e-12)"
    )
    print(f"  {'solver':16s} {'rtol':>7s} {'max err':>10s} {'f evals':>9s} {'steps':>7s} {'wall ms':>9s}")
    with tempfile.TemporaryDirectory() as tmp:
        for rtol in rtols:
            path = _vdp_yaml(Path(tmp), mu, t_end, dt, ours, rtol)
            _blockrun(path, 1)  # compile (or load) first
            r = _blockrun(path, repeat)
            st = r.meta["solver_stats"]
            err = np.max(np.abs(r.signals["osc.x"].ravel() - x_ref))
            ours_ms = r.wall_time * 1e3
            print(
                f"  {'blockrun ' + ours:16s} {rtol:7.0e} {err:10.2e} {st['evaluations']:9d} {st['steps']:7d} "
                f"{ours_ms:9.2f}"
            )
            for m in theirs:
                sol, wall = _scipy(m, mu, t_end, t_eval, rtol, repeat)
                err = np.max(np.abs(sol.y[0] - x_ref))
                print(
                    f"  {'scipy ' + m:16s} {rtol:7.0e} {err:10.2e} {sol.nfev:9d} {'-':>7s} "
                    f"{wall * 1e3:9.2f}   blockrun {wall / r.wall_time:6.1f}x faster, "
                    f"{st['evaluations'] / sol.nfev:4.2f}x the f evals"
                )


def fig9(repeat: int) -> None:
    from runner.api import simulate

    path = ROOT / "diagrams" / "fig9.yaml"
    rows = {}
    for label, sets in (
        ("rk4 dt 0.2 ms", {}),
        ("dopri5 rtol 1e-6", {"sim.solver": "dopri5", "sim.rtol": "1e-6"}),
    ):
        simulate(str(path), sets=dict(sets, **{"sim.t_end": "0.01"}), backend="numba")  # compile first
        best = None
        for _ in range(repeat):
            r = simulate(str(path), sets=sets, backend="numba")
            best = r if best is None or r.wall_time < best.wall_time else best
        rows[label] = best
    print("\nfig9 (20 s): the Fig. 9 measures, rk4 against dopri5")
    names = {"car.zs_ddot": "RMS zs''", "car.deflection": "RMS deflection"}
    base = rows["rk4 dt 0.2 ms"]
    for label, r in rows.items():
        st = r.meta.get("solver_stats", {"steps": r.n_steps})
        parts = []
        for sig, what in names.items():
            v = float(np.sqrt(np.mean(r.signals[sig] ** 2)))
            vb = float(np.sqrt(np.mean(base.signals[sig] ** 2)))
            parts.append(f"{what} {v:.6g} ({(v - vb) / vb * 100:+.4f} %)")
        peak = float(np.max(np.abs(r.signals["car.deflection"])))
        pb = float(np.max(np.abs(base.signals["car.deflection"])))
        parts.append(f"peak deflection {peak:.6g} ({(peak - pb) / pb * 100:+.4f} %)")
        print(f"  {label:18s} {', '.join(parts)}; steps {st['steps']}, wall {r.wall_time:.3f} s")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    os.environ.setdefault("BLOCKRUN_CACHE_DIR", str(Path(tempfile.gettempdir()) / "blockrun-bench-cache"))
    import blocks  # noqa: F401

    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    rtols = [1e-4, 1e-6] if args.quick else [1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8]
    problem("stiff", 1000.0, 3000.0, 1.0, "rodas3", ["Radau", "BDF", "LSODA"], "Radau", rtols, args.repeat)
    problem("non-stiff", 1.0, 20.0, 0.1, "dopri5", ["RK45", "DOP853"], "DOP853", rtols, args.repeat)
    if not args.quick:
        fig9(args.repeat)
    return 0


if __name__ == "__main__":
    sys.exit(main())
