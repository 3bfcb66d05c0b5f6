"""Benchmark: the passive quarter car under PD feedback, against a hand-written RK4 loop.

    python bench/peer_qcm.py [--repeat 3] [--batch 1000]

Model (the same one peer frameworks are timed on): quarter car ms 285, mus 41, Ks 17765, Cs 535,
Kus 190125; u = -1000 zs - 500 zs' from separate gain and sum blocks; road 0.05 sin(2 pi 1.5 t);
RK4, dt 1 ms, 20 s, every signal recorded. Prints, in one process, us per step at batch 1 and
per scenario at batch 1000 (recording only ``car.zs``: a large batch records what its ``log:``
names) under both backends (python, numba; the batch under numba on 1 and on 2 threads,
``--threads``), the hand-written plain-Python loop of the same equations, the same hand loop
under ``numba.njit`` (the limit; the batch also under ``numba.prange`` on 1 and 2 threads), and
peak memory. The numba backend's compile time is printed apart (cold, or loaded from the cache
in the user's cache folder).
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import time
import tracemalloc

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from runner.diagram import load  # noqa: E402
from runner.engine import run  # noqa: E402

MS, MUS, KS, CS, KUS = 285.0, 41.0, 17765.0, 535.0, 190125.0
T_END, DT = 20.0, 1e-3


def diagram(batch: int = 1) -> dict:
    d = {
        "name": "peer_qcm",
        "sim": {"t_end": T_END, "dt": DT, "solver": "rk4"},
        "blocks": {
            "road": {"type": "sine", "params": {"amplitude": 0.05, "frequency_hz": 1.5}},
            "car": {"type": "quarter_car", "params": {"ms": MS, "mus": MUS, "Ks": KS, "Cs": CS, "Kus": KUS}},
            "kp": {"type": "gain", "params": {"k": -1000.0}},
            "kd": {"type": "gain", "params": {"k": -500.0}},
            "sum": {"type": "sum", "params": {"signs": "++"}},
        },
        "connections": [
            {"from": "road.y", "to": "car.zr"},
            {"from": "car.zs", "to": "kp.u"},
            {"from": "car.zs_dot", "to": "kd.u"},
            {"from": "kp.y", "to": "sum.u1"},
            {"from": "kd.y", "to": "sum.u2"},
            {"from": "sum.y", "to": "car.u"},
        ],
    }
    if batch > 1:
        d["sweep"] = {"params": {"kp.k": {"start": -1000.0, "stop": -500.0, "num": batch}}}
        d["log"] = ["car.zs"]
    return d


def hand_loop(record: bool = True):
    """Plain-Python RK4 of the same closed loop, recording the same 13 signals into arrays."""
    n = int(round(T_END / DT))
    h = DT
    w = 2 * math.pi * 1.5
    rec = [np.empty(n + 1) for _ in range(13)] if record else None

    def f(t, zs, vs, zus, vus):
        zr = 0.05 * math.sin(w * t)
        u = -1000.0 * zs - 500.0 * vs
        fs = KS * (zs - zus) + CS * (vs - vus)
        return vs, (-fs + u) / MS, vus, (fs - KUS * (zus - zr) - u) / MUS, zr, u

    zs = vs = zus = vus = 0.0
    for k in range(n + 1):
        t = k * h
        a1, b1, c1, d1, zr, u = f(t, zs, vs, zus, vus)
        if record:
            r = (
                zr,
                zs,
                vs,
                zus,
                vus,
                b1,
                d1,
                zs - zus,
                vs - vus,
                KUS * (zus - zr),
                -1000.0 * zs,
                -500.0 * vs,
                u,
            )
            for arr, v in zip(rec, r):
                arr[k] = v
        if k == n:
            break
        a2, b2, c2, d2, _, _ = f(
            t + h / 2, zs + h / 2 * a1, vs + h / 2 * b1, zus + h / 2 * c1, vus + h / 2 * d1
        )
        a3, b3, c3, d3, _, _ = f(
            t + h / 2, zs + h / 2 * a2, vs + h / 2 * b2, zus + h / 2 * c2, vus + h / 2 * d2
        )
        a4, b4, c4, d4, _, _ = f(t + h, zs + h * a3, vs + h * b3, zus + h * c3, vus + h * d3)
        zs += h / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
        vs += h / 6 * (b1 + 2 * b2 + 2 * b3 + b4)
        zus += h / 6 * (c1 + 2 * c2 + 2 * c3 + c4)
        vus += h / 6 * (d1 + 2 * d2 + 2 * d3 + d4)
    return rec


def _hand_numba_functions():
    """The hand loop's equations under numba.njit (the limit a compiled backend can approach)."""
    import numba

    w = 2 * math.pi * 1.5

    @numba.njit
    def f(t, zs, vs, zus, vus, kp):
        zr = 0.05 * math.sin(w * t)
        u = kp * zs - 500.0 * vs
        fs = KS * (zs - zus) + CS * (vs - vus)
        return vs, (-fs + u) / MS, vus, (fs - KUS * (zus - zr) - u) / MUS, zr, u

    @numba.njit
    def one(n, h, kp, rec, full):
        zs = vs = zus = vus = 0.0
        for k in range(n + 1):
            t = k * h
            a1, b1, c1, d1, zr, u = f(t, zs, vs, zus, vus, kp)
            if full:
                r = (
                    zr,
                    zs,
                    vs,
                    zus,
                    vus,
                    b1,
                    d1,
                    zs - zus,
                    vs - vus,
                    KUS * (zus - zr),
                    kp * zs,
                    -500.0 * vs,
                    u,
                )
                for j in range(13):
                    rec[j, k] = r[j]
            else:
                rec[0, k] = zs
            if k == n:
                break
            a2, b2, c2, d2, _, _ = f(
                t + h / 2, zs + h / 2 * a1, vs + h / 2 * b1, zus + h / 2 * c1, vus + h / 2 * d1, kp
            )
            a3, b3, c3, d3, _, _ = f(
                t + h / 2, zs + h / 2 * a2, vs + h / 2 * b2, zus + h / 2 * c2, vus + h / 2 * d2, kp
            )
            a4, b4, c4, d4, _, _ = f(t + h, zs + h * a3, vs + h * b3, zus + h * c3, vus + h * d3, kp)
            zs += h / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
            vs += h / 6 * (b1 + 2 * b2 + 2 * b3 + b4)
            zus += h / 6 * (c1 + 2 * c2 + 2 * c3 + c4)
            vus += h / 6 * (d1 + 2 * d2 + 2 * d3 + d4)

    @numba.njit
    def batch(n, h, kps, rec):
        for s in range(kps.shape[0]):
            one(n, h, kps[s], rec[s], False)

    @numba.njit(parallel=True)
    def batch_prange(n, h, kps, rec):
        for s in numba.prange(kps.shape[0]):
            one(n, h, kps[s], rec[s], False)

    return one, batch, batch_prange


def best(fn, repeat):
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def _compile(system, backend, threads=1):
    from runner.backends import compile_with

    t0 = time.perf_counter()
    comp = compile_with(system, backend, threads=threads)
    return comp, time.perf_counter() - t0


def _batch_runs(batch, batch_prange, B: int, n: int) -> dict[str, tuple]:
    """label -> (function timed, what it prints after the figure) for the batch, numba side."""
    import numba

    kps = np.linspace(-1000.0, -500.0, B)
    brec = np.empty((B, 1, n + 1))
    batch(n, DT, kps[:2], brec[:2])  # compile
    batch_prange(n, DT, kps[:2], brec[:2])
    runs = {}
    for threads in (1, min(2, numba.config.NUMBA_NUM_THREADS)):
        comp, tc = _compile(load(diagram(B)), "numba", threads)
        runs[f"blockrun numba  batch {B}, {comp.threads} thread(s)"] = (
            lambda c=comp: run(c),
            "recording car.zs",
        )

    def prange(threads):
        numba.set_num_threads(threads)
        batch_prange(n, DT, kps, brec)

    runs[f"the hand loop under numba.njit, batch {B}, one thread"] = (lambda: batch(n, DT, kps, brec), "")
    for threads in (1, min(2, numba.config.NUMBA_NUM_THREADS)):
        runs[f"the hand loop under numba.prange, batch {B}, {threads} thread(s)"] = (
            lambda t=threads: prange(t),
            "threading layer {layer}",
        )
    return runs


def _batches(batch, batch_prange, B: int, n: int, repeat: int, us, reference) -> None:
    """The batch under numba on 1 and 2 threads and the hand loops, timed in turns (best of each).

    The machine is shared: taking the runs in turns, each round, gives every variant the same
    chance of an idle core (the ratios are what counts).
    """
    import numba

    runs = _batch_runs(batch, batch_prange, B, n)
    times = {label: [] for label in runs}
    zs = {}
    for _ in range(max(2, repeat)):
        for label, (fn, _) in runs.items():
            t0 = time.perf_counter()
            out = fn()
            times[label].append(time.perf_counter() - t0)
            if out is not None:
                assert out.ok and np.max(np.abs(out["car.zs"][:, 0] - reference)) < 1e-12
                zs[label] = out["car.zs"]
    for label, (_, note) in runs.items():
        extra = f" ({note.format(layer=numba.threading_layer())})" if note else ""
        print(f"{label}: {us(min(times[label]), B):7.3f} us/step per scenario{extra}")
    first, *others = zs.values()
    same = all(np.array_equal(first, z) for z in others)
    print(f"  numba batch on 1 and 2 threads: car.zs {'bit-identical' if same else 'DIFFERS'}")


def _pathsim(res, t_end: float, numba_us: float) -> None:
    """PathSim 0.27 on the same model (bench/pathsim_qcm.py), if installed: us/step and agreement."""
    if t_end <= 0:
        return
    try:
        import pathsim
    except ImportError:
        print('PathSim: not installed (pip install -e ".[bench]"), not measured')
        return
    sys.path.insert(0, os.path.dirname(__file__))
    from pathsim_qcm import time_pathsim

    ref_t = res["python"].t
    ref = res["python"]["car.zs"][:, 0]
    for form, what in (("blocks", "car one ODE block, gains and sum apart"), ("terms", "every term a block")):
        us_ps, t, zs = time_pathsim(t_end, form)
        k = ref_t <= t[-1]
        diff = np.max(np.abs(np.interp(ref_t[k], t, zs) - ref[k]))
        print(
            f"PathSim {pathsim.__version__} ({what}): {us_ps:8.1f} us/step over {t_end:g} s "
            f"(max |zs difference| to blockrun {diff:.1e} m); blockrun numba is {us_ps / numba_us:.0f}x faster"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--batch", type=int, default=1000)
    ap.add_argument("--pathsim-t-end", type=float, default=2.0, help="seconds simulated by PathSim (0: skip)")
    args = ap.parse_args()
    n = int(round(T_END / DT))
    load1 = os.getloadavg()[0]
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
        f"numpy {np.__version__}; load average {load1:.1f} at the start"
    )
    us = lambda t, b=1: 1e6 * t / n / b  # noqa: E731

    res = {}
    for backend in ("python", "numba"):
        comp, tc = _compile(load(diagram()), backend)
        t1, r = best(lambda: run(comp), args.repeat)
        assert r.ok, r.message
        res[backend] = r
        t_numba1 = t1
        note = (
            f"; compile {tc:.2f} s{' (cached)' if getattr(comp, 'cache_hit', False) else ''}"
            if backend == "numba"
            else ""
        )
        print(
            f"blockrun {backend:6s} batch 1: {us(t1):7.3f} us/step ({len(r.signals)} signals recorded{note})"
        )
    same = np.max(np.abs(res["python"]["car.zs"] - res["numba"]["car.zs"]))
    print(f"  backends agree: max |zs difference| = {same:.1e} m")
    th, rec = best(hand_loop, args.repeat)
    th_norec, _ = best(lambda: hand_loop(record=False), args.repeat)
    diff = np.max(np.abs(res["python"]["car.zs"][:, 0] - rec[1]))
    print(
        f"hand-written plain-Python RK4: {us(th):7.3f} us/step recording the same signals, "
        f"{us(th_norec):.2f} without (max |zs difference| to blockrun {diff:.1e} m)"
    )
    one, batch, batch_prange = _hand_numba_functions()
    hrec = np.empty((13, n + 1))
    one(n, DT, -1000.0, hrec, True)  # compile
    tn, _ = best(lambda: one(n, DT, -1000.0, hrec, True), args.repeat)
    print(
        f"the same hand loop under numba.njit: {us(tn):7.3f} us/step recording the same signals "
        f"(max |zs difference| {np.max(np.abs(hrec[1] - rec[1])):.1e} m)"
    )

    _pathsim(res, args.pathsim_t_end, us(t_numba1))

    B = args.batch
    comp, tc = _compile(load(diagram(B)), "python")
    tb, r = best(lambda: run(comp), max(1, args.repeat - 1))
    assert r.ok, r.message
    assert np.max(np.abs(r["car.zs"][:, 0] - res["python"]["car.zs"][:, 0])) < 1e-12
    print(f"blockrun python batch {B}: {us(tb, B):7.3f} us/step per scenario ({tb:.2f} s, recording car.zs)")
    _batches(batch, batch_prange, B, n, args.repeat, us, res["python"]["car.zs"][:, 0])

    comp, _ = _compile(load(diagram()), "python")
    compb, _ = _compile(load(diagram(B)), "python")
    for label, c in (("batch 1", comp), (f"batch {B}", compb)):
        tracemalloc.start()
        r = run(c)
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        recorded = sum(a.nbytes for a in r.signals.values())
        print(
            f"peak memory (python) {label}: {peak / 1e6:7.1f} MB traced; recorded arrays {recorded / 1e6:7.1f} MB; "
            f"other {(peak - recorded) / 1e6:6.1f} MB"
        )
    print(f"load average {os.getloadavg()[0]:.1f} at the end (other processes share the cores)")


if __name__ == "__main__":
    main()
