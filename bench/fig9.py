"""Benchmark: the tuned Fig. 9 diagram end to end, against a hand-written loop of the same equations.

    python bench/fig9.py [--repeat 3] [--no-hand]

The diagram (diagrams/fig9.yaml: ISO road + bumps, hydraulic car with force loop, passive car,
three noisy sensors, Kalman filter at 1 ms, ADRC and the alpha adaptation; RK4, dt = 0.2 ms, 20 s,
100 000 steps, every signal recorded) is loaded, compiled and run with a rerun recording written
to a temporary folder, then reported (metrics, plot). The hand-written loop integrates the same
equations with plain Python floats (numpy only for the 4x4 Kalman filter), draws the same noise
streams, records the same 52 signals into one preallocated array, and is checked against the
diagram's results (max difference printed). Both run in this process, best of ``--repeat``.
Prints wall times, us per step and the ratio of the diagram run (engine + recording) to the hand
loop (target: within 1.5x).
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from runner.diagram import load  # noqa: E402
from runner.engine import run, stream_seed  # noqa: E402

DIAGRAM = Path(__file__).resolve().parents[1] / "diagrams" / "fig9.yaml"


def blockrun_once(out_dir: Path, record: bool = True, backend: str = "python"):
    """load + compile + run (with the rerun recording) + report: (results, system, times)."""
    from runner.backends import compile_with

    t0 = time.perf_counter()
    system = load(DIAGRAM)
    comp = compile_with(system, backend)
    t1 = time.perf_counter()
    recorder = None
    if record:
        from runner.recording import make_recorder

        recorder = make_recorder(system, out_dir, mode="file", background=True)  # as the CLI does
    res = run(comp, recorder=recorder)
    if recorder is not None and hasattr(recorder, "close"):
        recorder.close()
    t2 = time.perf_counter()
    from runner.report import after_run

    after_run(system, res, out_dir, Path(out_dir) / "results.npz", plots=True)
    t3 = time.perf_counter()
    rec_path = getattr(recorder, "path", None)
    return (
        res,
        system,
        {
            "load+compile": t1 - t0,
            "compile": getattr(comp, "compile_time", None),
            "cache_hit": getattr(comp, "cache_hit", False),
            "run": t2 - t1,
            "report": t3 - t2,
            "total": t3 - t0,
            "engine_wall": res.wall_time,
            "rrd": rec_path,
            "rrd_error": getattr(recorder, "error", None),
        },
    )


# ---------------------------------------------------------------------------------------------
# The hand-written loop
# ---------------------------------------------------------------------------------------------


def hand_loop(system):
    """Fig. 9 written out by hand. Returns (t, rows) with rows[k] = the 52 recorded signals."""
    P = {n: system.block_params[n][0] for n in system.blocks}
    sim = system.sim
    h, N = sim.dt, int(round(sim.t_end / sim.dt))
    # road: exact OU step
    iso = P["iso"]
    a_ou = 2 * math.pi * iso.n00 * iso.v
    b_ou = 2 * math.pi * iso.n0 * math.sqrt(iso.Gq * iso.v * iso.intensity)
    phi = math.exp(-a_ou * h)
    sig_ou = b_ou * math.sqrt(-math.expm1(-2 * a_ou * h) / (2 * a_ou))
    bp = P["bumps"]
    bumps = []
    for b in bp.bumps:
        dur = (b.length or bp.length) / bp.v
        bumps.append((b.t1, b.t1 + dur, b.h if b.h is not None else bp.h, 2 * math.pi / dur))
    # cars
    c, pc = P["car"], P["passive"]
    ms, mus, Ks, Cs, Kus = c.ms, c.mus, c.Ks, c.Cs, c.Kus
    Ap, Ps, ah, bh, gh, tau, Kv = c.Ap, c.Ps, c.alpha_h, c.beta_h, c.gamma_h, c.tau, c.Kv
    pms, pmus, pKs, pCs, pKus = pc.ms, pc.mus, pc.Ks, pc.Cs, pc.Kus
    lp = P["loop"]
    Kf, lead, ff, vfl = lp.Kf, lp.tau / lp.tau_c, 1.0 if lp.feedforward else 0.0, lp.v_floor * lp.Ps
    tau_c, lPs = lp.tau_c, lp.Ps
    # sensors
    s1, s2, s3 = P["ctrl.acc_s"], P["ctrl.acc_us"], P["ctrl.pot"]
    # Kalman filter
    kf = P["ctrl.kf"]
    Ts = kf.sample_time
    per = int(round(Ts / h))
    F = np.array([[1, Ts, 0, 0], [0, 1, 0, 0], [0, 0, 1, Ts], [0, 0, 0, 1.0]])
    Gm = np.array([[Ts * Ts / 2, 0], [Ts, 0], [0, Ts * Ts / 2], [0, Ts]])
    H = np.array([[1.0, 0, -1, 0], [0, 0, 1, 0]])
    Q = Gm @ np.diag([kf.sigma_acc_s**2, kf.sigma_acc_us**2]) @ Gm.T
    R = np.diag([kf.sigma_defl**2, kf.sigma_pseudo**2])
    I4 = np.eye(4)
    xh, Pk = np.zeros(4), kf.p0 * np.eye(4)
    # ADRC
    td, eso, nl, drs = P["ctrl.td"], P["ctrl.eso"], P["ctrl.nlsef"], P["ctrl.drs"]
    r_td, h_td = td.r, (td.h or h)
    h0 = td.h0 or h_td
    w = eso.w
    be1, be2, be3 = eso.beta1 or 30 * w, eso.beta2 or 15 * w * w, eso.beta3 or 85 * w**3
    b0e, dl = eso.b0, eso.delta
    k2, k3 = dl**-0.5, dl**-0.75
    kp, kd = nl.kp or nl.w**2, nl.kd or 2 * nl.w
    g1, g2, eta = nl.gamma1, nl.gamma2, nl.eta
    n1, n2 = eta ** (g1 - 1), eta ** (g2 - 1)
    b0d = drs.b0
    lpf, mit, env, sat = P["ctrl.lpf"], P["ctrl.mit"], P["ctrl.env"], P["ctrl.sat"]
    K_l, tau_l, rho, wc, thr = lpf.K, lpf.tau, mit.rho, env.wc, env.threshold
    lo, hi = sat.lower, sat.upper
    sq2 = math.sqrt(2.0)
    v0 = P["ctrl.ref"].value

    def sign(x):
        return (x > 0) - (x < 0)

    def fal(e, a, d, s):
        ae = abs(e)
        return e * s if ae <= d else ae**a * sign(e)

    def fhan(x1, x2):
        d = r_td * h0 * h0
        a0 = h0 * x2
        y = x1 + a0
        a1 = math.sqrt(d * (d + 8.0 * abs(y)))
        a2 = a0 + sign(y) * (a1 - d) / 2.0
        sy = (sign(y + d) - sign(y - d)) / 2.0
        a = (a0 + y - a2) * sy + a2
        sa = (sign(a + d) - sign(a - d)) / 2.0
        return -r_td * (a / d - sign(a)) * sa - r_td * sign(a)

    def bump(t):
        z = zd = 0.0
        for t1, t2, hb, wb in bumps:
            if t1 <= t <= t2:
                z += 0.5 * hb * (1 - math.cos(wb * (t - t1)))
                zd += 0.5 * hb * wb * math.sin(wb * (t - t1))
        return z, zd

    # the same noise streams as the runner (per block, keyed by path or own seed)
    def stream(path, own):
        rng = np.random.Generator(np.random.PCG64(stream_seed(sim.seed, path, own)))
        return rng.standard_normal(N + 1).tolist()

    Nq, N1, N2, N3 = (
        stream("iso", iso.seed),
        stream("ctrl.acc_s", s1.seed),
        stream("ctrl.acc_us", s2.seed),
        stream("ctrl.pot", s3.seed),
    )

    def cont(X, zr, kfo, v1, v2):
        """Outputs needed by the derivatives, and the derivatives, at one stage."""
        zs, vs, zus, vus, dP, xsp, zl, pzs, pvs, pzus, pvus, z1, z2, z3, ly, e1, e2 = X
        alpha = min(max(e2 - thr, lo), hi)  # envelope output (C = [0, 1]) then saturation
        y = kfo[0] - alpha * kfo[2]
        e = z1 - y
        u0 = kp * fal(v1 - z1, g1, eta, n1) + kd * fal(v2 - z2, g2, eta, n2)
        u = (u0 - z3) / b0d
        ly_dot = (K_l * z3 - ly) / tau_l
        adot = rho * math.sqrt(abs(ly * ly_dot))
        # force loop
        N_ = ah * Ap * (vs - vus) + bh * dP
        vst = math.sqrt(max(abs(lPs - sign(N_) * dP), vfl))
        r = Kf * (u - Ap * dP) + ff * N_ / (gh * Kv * vst)
        uv = lead * r + (1 - lead) * zl
        # hydraulic car
        force = Ap * dP
        fs = Ks * (zs - zus) + Cs * (vs - vus)
        ft = Kus * (zus - zr)
        rr = Ps - sign(xsp) * dP
        vv = sign(rr) * math.sqrt(abs(rr))
        # passive car
        pfs = pKs * (pzs - pzus) + pCs * (pvs - pvus)
        dX = (
            vs,
            (-fs + force) / ms,
            vus,
            (fs - ft - force) / mus,
            -bh * dP - ah * Ap * (vs - vus) + gh * xsp * vv,
            (-xsp + Kv * uv) / tau,
            (r - zl) / tau_c,
            pvs,
            -pfs / pms,
            pvus,
            (pfs - pKus * (pzus - zr)) / pmus,
            z2 - be1 * e,
            z3 - be2 * fal(e, 0.5, dl, k2) + b0e * u,
            -be3 * fal(e, 0.25, dl, k3),
            ly_dot,
            wc * (-sq2 * e1 - e2 + adot),
            wc * e1,
        )
        return dX, (alpha, y, e, u0, u, ly_dot, adot, uv, r, force, fs, ft, pfs)

    X = [0.0] * 17
    q = 0.0
    v1 = v2 = 0.0
    kfo = (0.0, 0.0, 0.0, 0.0, math.sqrt(kf.p0), math.sqrt(kf.p0))
    rows = np.empty((N + 1, 52))
    for k in range(N + 1):
        t = k * h
        bz, bzd = bump(t)
        zr = q + bz
        if k % per == 0:  # the filter's outputs change at its hits only
            kfo = (
                float(xh[0]),
                float(xh[1]),
                float(xh[2]),
                float(xh[3]),
                math.sqrt(Pk[0, 0]),
                math.sqrt(Pk[2, 2]),
            )
        dX1, o = cont(X, zr, kfo, v1, v2)
        alpha, y, e, u0, u, ly_dot, adot, uv, r, force, fs, ft, pfs = o
        zs, vs, zus, vus, dP, xsp, zl, pzs, pvs, pzus, pvus, z1, z2, z3, ly, e1, e2 = X
        zs_dd, zus_dd = dX1[1], dX1[3]
        m1 = zs_dd + s1.bias + s1.std * N1[k]
        m2 = zus_dd + s2.bias + s2.std * N2[k]
        m3 = (zs - zus) + s3.bias + s3.std * N3[k]
        rows[k] = (
            q,
            bz,
            bzd,
            zr,
            zs,
            vs,
            zus,
            vus,
            zs_dd,
            zus_dd,
            zs - zus,
            vs - vus,
            ft,
            dP,
            xsp,
            force,
            uv,
            u - force,
            pzs,
            pvs,
            pzus,
            pvus,
            dX1[8],
            dX1[10],
            pzs - pzus,
            pvs - pvus,
            pKus * (pzus - zr),
            0.0,
            m1,
            m2,
            m3,
            *kfo,
            y,
            v0,
            v1,
            v2,
            z1,
            z2,
            z3,
            -be3 * fal(e, 0.25, dl, k3),
            u0,
            u,
            ly,
            ly_dot,
            adot,
            e2 - thr,
            alpha,
        )
        if k == N:
            break
        # discrete updates at t (stage-0 inputs), committed after the continuous step
        q_n = phi * q + sig_ou * Nq[k]
        v1_n, v2_n = v1 + h_td * v2, v2 + h_td * fhan(v1 - v0, v2)
        if k % per == 0:
            K = Pk @ H.T @ np.linalg.inv(H @ Pk @ H.T + R)
            xc = xh + K @ (np.array([m3, 0.0]) - H @ xh)
            IKH = I4 - K @ H
            Pc = IKH @ Pk @ IKH.T + K @ R @ K.T
            xh_n = F @ xc + Gm @ np.array([m1, m2])
            Pk_n = F @ Pc @ F.T + Q
            Pk_n = 0.5 * (Pk_n + Pk_n.T)
        # RK4 on the 17 continuous states (road, filter, TD held during the step)
        zr2 = q + bump(t + h / 2)[0]
        zr4 = q + bump(t + h)[0]
        Y = [x + h / 2 * d for x, d in zip(X, dX1)]
        dX2, _ = cont(Y, zr2, kfo, v1, v2)
        Y = [x + h / 2 * d for x, d in zip(X, dX2)]
        dX3, _ = cont(Y, zr2, kfo, v1, v2)
        Y = [x + h * d for x, d in zip(X, dX3)]
        dX4, _ = cont(Y, zr4, kfo, v1, v2)
        X = [x + h / 6 * (a + 2 * b + 2 * cc + d) for x, a, b, cc, d in zip(X, dX1, dX2, dX3, dX4)]
        q, v1, v2 = q_n, v1_n, v2_n
        if k % per == 0:
            xh, Pk = xh_n, Pk_n
    return np.arange(N + 1) * h, rows


HAND_NAMES = [
    "iso.zr",
    "bumps.zr",
    "bumps.zr_dot",
    "road.y",
    "car.zs",
    "car.zs_dot",
    "car.zus",
    "car.zus_dot",
    "car.zs_ddot",
    "car.zus_ddot",
    "car.deflection",
    "car.deflection_rate",
    "car.tire_force",
    "car.dP",
    "car.x_sp",
    "car.force",
    "loop.u",
    "loop.error",
    "passive.zs",
    "passive.zs_dot",
    "passive.zus",
    "passive.zus_dot",
    "passive.zs_ddot",
    "passive.zus_ddot",
    "passive.deflection",
    "passive.deflection_rate",
    "passive.tire_force",
    "u0.y",
    "ctrl.acc_s.m",
    "ctrl.acc_us.m",
    "ctrl.pot.m",
    "ctrl.kf.zs",
    "ctrl.kf.zs_dot",
    "ctrl.kf.zus",
    "ctrl.kf.zus_dot",
    "ctrl.kf.zs_std",
    "ctrl.kf.zus_std",
    "ctrl.y.y",
    "ctrl.ref.y",
    "ctrl.td.v1",
    "ctrl.td.v2",
    "ctrl.eso.z1",
    "ctrl.eso.z2",
    "ctrl.eso.z3",
    "ctrl.eso.z3_dot",
    "ctrl.nlsef.u0",
    "ctrl.drs.u",
    "ctrl.lpf.y",
    "ctrl.lpf.y_dot",
    "ctrl.mit.alpha_dot",
    "ctrl.env.y",
    "ctrl.sat.y",
]


# ---------------------------------------------------------------------------------------------
# The same hand loop under numba.njit (the limit a compiled backend can approach)
# ---------------------------------------------------------------------------------------------


def _hand_constants(system):
    """The hand loop's constants, as ``hand_loop`` derives them, in one tuple (and the noise)."""
    P = {n: system.block_params[n][0] for n in system.blocks}
    sim = system.sim
    h, N = sim.dt, int(round(sim.t_end / sim.dt))
    iso = P["iso"]
    a_ou = 2 * math.pi * iso.n00 * iso.v
    b_ou = 2 * math.pi * iso.n0 * math.sqrt(iso.Gq * iso.v * iso.intensity)
    phi, sig_ou = math.exp(-a_ou * h), b_ou * math.sqrt(-math.expm1(-2 * a_ou * h) / (2 * a_ou))
    bp = P["bumps"]
    bumps = []
    for b in bp.bumps:
        dur = (b.length or bp.length) / bp.v
        bumps.append((b.t1, b.t1 + dur, b.h if b.h is not None else bp.h, 2 * math.pi / dur))
    c, pc, lp = P["car"], P["passive"], P["loop"]
    s1, s2, s3 = P["ctrl.acc_s"], P["ctrl.acc_us"], P["ctrl.pot"]
    kf = P["ctrl.kf"]
    td, eso, nl, drs = P["ctrl.td"], P["ctrl.eso"], P["ctrl.nlsef"], P["ctrl.drs"]
    lpf, mit, env, sat = P["ctrl.lpf"], P["ctrl.mit"], P["ctrl.env"], P["ctrl.sat"]
    w, dl = eso.w, eso.delta
    h_td = td.h or h
    g1, g2, eta = nl.gamma1, nl.gamma2, nl.eta
    consts = (
        h,
        phi,
        sig_ou,
        c.ms,
        c.mus,
        c.Ks,
        c.Cs,
        c.Kus,
        c.Ap,
        c.Ps,
        c.alpha_h,
        c.beta_h,
        c.gamma_h,
        c.tau,
        c.Kv,
        pc.ms,
        pc.mus,
        pc.Ks,
        pc.Cs,
        pc.Kus,
        lp.Kf,
        lp.tau / lp.tau_c,
        1.0 if lp.feedforward else 0.0,
        lp.v_floor * lp.Ps,
        lp.tau_c,
        lp.Ps,
        s1.bias,
        s1.std,
        s2.bias,
        s2.std,
        s3.bias,
        s3.std,
        td.r,
        h_td,
        td.h0 or h_td,
        eso.beta1 or 30 * w,
        eso.beta2 or 15 * w * w,
        eso.beta3 or 85 * w**3,
        eso.b0,
        dl,
        dl**-0.5,
        dl**-0.75,
        nl.kp or nl.w**2,
        nl.kd or 2 * nl.w,
        g1,
        g2,
        eta,
        eta ** (g1 - 1),
        eta ** (g2 - 1),
        drs.b0,
        lpf.K,
        lpf.tau,
        mit.rho,
        env.wc,
        env.threshold,
        sat.lower,
        sat.upper,
        P["ctrl.ref"].value,
        kf.p0,
    )
    Ts = kf.sample_time
    F = np.array([[1, Ts, 0, 0], [0, 1, 0, 0], [0, 0, 1, Ts], [0, 0, 0, 1.0]])
    Gm = np.array([[Ts * Ts / 2, 0], [Ts, 0], [0, Ts * Ts / 2], [0, Ts]])
    H = np.array([[1.0, 0, -1, 0], [0, 0, 1, 0]])
    Q = Gm @ np.diag([kf.sigma_acc_s**2, kf.sigma_acc_us**2]) @ Gm.T
    R = np.diag([kf.sigma_defl**2, kf.sigma_pseudo**2])

    def stream(path, own):
        return np.random.Generator(np.random.PCG64(stream_seed(sim.seed, path, own))).standard_normal(N + 1)

    noise = np.stack(
        [
            stream("iso", iso.seed),
            stream("ctrl.acc_s", s1.seed),
            stream("ctrl.acc_us", s2.seed),
            stream("ctrl.pot", s3.seed),
        ]
    )
    return N, int(round(Ts / h)), consts, np.array(bumps), F, Gm, H, Q, R, noise


_HAND_KERNEL = None


def _hand_kernel():
    """Compile the kernel once per process (no cache: the repository is not a cache folder)."""
    global _HAND_KERNEL
    if _HAND_KERNEL is not None:
        return _HAND_KERNEL
    import numba

    @numba.njit
    def sign(x):
        return (x > 0) - (x < 0)

    @numba.njit
    def fal(e, a, d, s):
        ae = abs(e)
        return e * s if ae <= d else ae**a * sign(e)

    @numba.njit
    def bump(t, bumps):
        z = zd = 0.0
        for i in range(bumps.shape[0]):
            t1, t2, hb, wb = bumps[i, 0], bumps[i, 1], bumps[i, 2], bumps[i, 3]
            if t1 <= t <= t2:
                z += 0.5 * hb * (1 - math.cos(wb * (t - t1)))
                zd += 0.5 * hb * wb * math.sin(wb * (t - t1))
        return z, zd

    @numba.njit
    def cont(X, zr, kfo, v1, v2, c, dX):
        (
            h,
            phi,
            sig_ou,
            ms,
            mus,
            Ks,
            Cs,
            Kus,
            Ap,
            Ps,
            ah,
            bh,
            gh,
            tau,
            Kv,
            pms,
            pmus,
            pKs,
            pCs,
            pKus,
            Kf,
            lead,
            ff,
            vfl,
            tau_c,
            lPs,
            b1,
            sd1,
            b2,
            sd2,
            b3,
            sd3,
            r_td,
            h_td,
            h0,
            be1,
            be2,
            be3,
            b0e,
            dl,
            k2,
            k3,
            kp,
            kd,
            g1,
            g2,
            eta,
            n1,
            n2,
            b0d,
            K_l,
            tau_l,
            rho,
            wc,
            thr,
            lo,
            hi,
            v0,
            p0,
        ) = c
        zs, vs, zus, vus, dP, xsp, zl, pzs, pvs, pzus, pvus, z1, z2, z3, ly, e1, e2 = X
        alpha = min(max(e2 - thr, lo), hi)
        y = kfo[0] - alpha * kfo[2]
        e = z1 - y
        u0 = kp * fal(v1 - z1, g1, eta, n1) + kd * fal(v2 - z2, g2, eta, n2)
        u = (u0 - z3) / b0d
        ly_dot = (K_l * z3 - ly) / tau_l
        adot = rho * math.sqrt(abs(ly * ly_dot))
        N_ = ah * Ap * (vs - vus) + bh * dP
        vst = math.sqrt(max(abs(lPs - sign(N_) * dP), vfl))
        r = Kf * (u - Ap * dP) + ff * N_ / (gh * Kv * vst)
        uv = lead * r + (1 - lead) * zl
        force = Ap * dP
        fs = Ks * (zs - zus) + Cs * (vs - vus)
        ft = Kus * (zus - zr)
        rr = Ps - sign(xsp) * dP
        vv = sign(rr) * math.sqrt(abs(rr))
        pfs = pKs * (pzs - pzus) + pCs * (pvs - pvus)
        vals = (
            vs,
            (-fs + force) / ms,
            vus,
            (fs - ft - force) / mus,
            -bh * dP - ah * Ap * (vs - vus) + gh * xsp * vv,
            (-xsp + Kv * uv) / tau,
            (r - zl) / tau_c,
            pvs,
            -pfs / pms,
            pvus,
            (pfs - pKus * (pzus - zr)) / pmus,
            z2 - be1 * e,
            z3 - be2 * fal(e, 0.5, dl, k2) + b0e * u,
            -be3 * fal(e, 0.25, dl, k3),
            ly_dot,
            wc * (-1.4142135623730951 * e1 - e2 + adot),
            wc * e1,
        )
        for j in range(17):
            dX[j] = vals[j]
        return (alpha, y, e, u0, u, ly_dot, adot, uv, r, force, fs, ft, pfs)

    @numba.njit
    def kernel(N, per, c, bumps, F, Gm, H, Q, R, noise, rows):
        h, phi, sig_ou = c[0], c[1], c[2]
        pKus, r_td, h_td, h0, be3, dl, k3 = c[19], c[32], c[33], c[34], c[37], c[39], c[41]
        b1, sd1, b2, sd2, b3, sd3, v0, p0 = c[26], c[27], c[28], c[29], c[30], c[31], c[57], c[58]
        thr = c[54]
        X, Y = np.zeros(17), np.zeros(17)
        dX1, dX2, dX3, dX4 = np.zeros(17), np.zeros(17), np.zeros(17), np.zeros(17)
        q = v1 = v2 = 0.0
        xh, Pk = np.zeros(4), p0 * np.eye(4)
        xh_n, Pk_n = xh, Pk
        kfo = (0.0, 0.0, 0.0, 0.0, math.sqrt(p0), math.sqrt(p0))
        I4 = np.eye(4)
        for k in range(N + 1):
            t = k * h
            bz, bzd = bump(t, bumps)
            zr = q + bz
            if k % per == 0:
                kfo = (xh[0], xh[1], xh[2], xh[3], math.sqrt(Pk[0, 0]), math.sqrt(Pk[2, 2]))
            o = cont(X, zr, kfo, v1, v2, c, dX1)
            alpha, y, e, u0, u, ly_dot, adot, uv, r, force, fs, ft, pfs = o
            zs, vs, zus, vus, dP, xsp, zl, pzs, pvs, pzus, pvus, z1, z2, z3, ly, e1, e2 = X
            m1 = dX1[1] + b1 + sd1 * noise[1, k]
            m2 = dX1[3] + b2 + sd2 * noise[2, k]
            m3 = (zs - zus) + b3 + sd3 * noise[3, k]
            row = (
                q,
                bz,
                bzd,
                zr,
                zs,
                vs,
                zus,
                vus,
                dX1[1],
                dX1[3],
                zs - zus,
                vs - vus,
                ft,
                dP,
                xsp,
                force,
                uv,
                u - force,
                pzs,
                pvs,
                pzus,
                pvus,
                dX1[8],
                dX1[10],
                pzs - pzus,
                pvs - pvus,
                pKus * (pzus - zr),
                0.0,
                m1,
                m2,
                m3,
                kfo[0],
                kfo[1],
                kfo[2],
                kfo[3],
                kfo[4],
                kfo[5],
                y,
                v0,
                v1,
                v2,
                z1,
                z2,
                z3,
                -be3 * fal(e, 0.25, dl, k3),
                u0,
                u,
                ly,
                ly_dot,
                adot,
                e2 - thr,
                alpha,
            )
            for j in range(52):
                rows[k, j] = row[j]
            if k == N:
                break
            q_n = phi * q + sig_ou * noise[0, k]
            d = r_td * h0 * h0
            a0 = h0 * v2
            yy = v1 - v0 + a0
            a1 = math.sqrt(d * (d + 8.0 * abs(yy)))
            a2 = a0 + sign(yy) * (a1 - d) / 2.0
            a = (a0 + yy - a2) * (sign(yy + d) - sign(yy - d)) / 2.0 + a2
            fh = -r_td * (a / d - sign(a)) * (sign(a + d) - sign(a - d)) / 2.0 - r_td * sign(a)
            v1_n, v2_n = v1 + h_td * v2, v2 + h_td * fh
            if k % per == 0:
                K = Pk @ H.T @ np.linalg.inv(H @ Pk @ H.T + R)
                xc = xh + K @ (np.array((m3, 0.0)) - H @ xh)
                IKH = I4 - K @ H
                Pc = IKH @ Pk @ IKH.T + K @ R @ K.T
                xh_n = F @ xc + Gm @ np.array((m1, m2))
                Pk_n = F @ Pc @ F.T + Q
                Pk_n = 0.5 * (Pk_n + Pk_n.T)
            zr2 = q + bump(t + h / 2, bumps)[0]
            zr4 = q + bump(t + h, bumps)[0]
            for j in range(17):
                Y[j] = X[j] + h / 2 * dX1[j]
            cont(Y, zr2, kfo, v1, v2, c, dX2)
            for j in range(17):
                Y[j] = X[j] + h / 2 * dX2[j]
            cont(Y, zr2, kfo, v1, v2, c, dX3)
            for j in range(17):
                Y[j] = X[j] + h * dX3[j]
            cont(Y, zr4, kfo, v1, v2, c, dX4)
            for j in range(17):
                X[j] = X[j] + h / 6 * (dX1[j] + 2 * dX2[j] + 2 * dX3[j] + dX4[j])
            q, v1, v2 = q_n, v1_n, v2_n
            if k % per == 0:
                xh, Pk = xh_n, Pk_n
        return rows

    _HAND_KERNEL = kernel
    return kernel


def hand_loop_numba(system):
    """``hand_loop``'s equations under numba.njit: rows[k] = the 52 recorded signals."""
    N, per, consts, bumps, F, Gm, H, Q, R, noise = _hand_constants(system)
    rows = np.empty((N + 1, 52))
    return _hand_kernel()(N, per, consts, bumps, F, Gm, H, Q, R, noise, rows)


def _report_backend(backend: str, repeat: int):
    """Best of ``repeat`` runs with and without the recording; prints the figures, returns them."""
    best = best_norec = None
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(repeat):
            res, system, times = blockrun_once(Path(tmp) / f"r{i}", record=True, backend=backend)
            if best is None or times["run"] < best[2]["run"]:
                best = (res, system, times)
            _, _, t_nr = blockrun_once(Path(tmp) / f"n{i}", record=False, backend=backend)
            if best_norec is None or t_nr["run"] < best_norec["run"]:
                best_norec = t_nr
        res, system, times = best
        n = res.n_steps
        rrd = times["rrd"]
        size = Path(rrd).stat().st_size / 1e6 if rrd and Path(rrd).exists() else float("nan")
    print(f"blockrun fig9, backend {backend} ({res.status}): {n} steps, {len(res.signals)} signals recorded")
    if times["compile"] is not None:
        print(
            f"  numba compile         {first_compile[backend]:8.3f} s first in this process"
            f"{' (cache hit)' if first_hit[backend] else ' (cold)'}, {times['compile']:.3f} s when cached"
        )
    print(f"  load + compile        {times['load+compile']:8.3f} s")
    print(
        f"  run + rerun recording {times['run']:8.3f} s   {1e6 * times['run'] / n:7.2f} us/step"
        f"   (recording {size:.1f} MB{'; ' + str(times['rrd_error']) if times['rrd_error'] else ''})"
    )
    print(f"  run, no recording     {best_norec['run']:8.3f} s   {1e6 * best_norec['run'] / n:7.2f} us/step")
    print(f"  recording adds        {100 * (times['run'] / best_norec['run'] - 1):+7.1f} %")
    print(f"  metrics + plot        {times['report']:8.3f} s")
    print(f"  end to end            {times['total']:8.3f} s")
    return res, system, times, best_norec


first_compile: dict[str, float] = {}
first_hit: dict[str, bool] = {}


def _seed_batch(n_seeds: int) -> float:
    """fig9 over ``n_seeds`` road seeds in one numba batch, end to end (load, compile, run)."""
    from runner.backends import compile_with

    text = DIAGRAM.read_text() + (
        f"\nsweep: {{params: {{sim.seed: {list(range(1, n_seeds + 1))}}}}}\n"
        "log: [car.zs_ddot, car.deflection, car.tire_force, passive.zs_ddot, ctrl.alpha]\n"
    )
    tmp = DIAGRAM.with_name(f".bench_seeds_{os.getpid()}.yaml")  # beside fig9: its subsystem paths hold
    tmp.write_text(text)
    try:
        t0 = time.perf_counter()
        comp = compile_with(load(tmp), "numba")
        res = run(comp)
        total = time.perf_counter() - t0
    finally:
        tmp.unlink()
    print(
        f"fig9 over {n_seeds} road seeds, numba, one batch: {total:.2f} s end to end "
        f"(compile {comp.compile_time:.2f} s{' cached' if comp.cache_hit else ' cold'}, run {res.wall_time:.2f} s "
        f"= {1e6 * res.wall_time / res.n_steps / n_seeds:.2f} us/step per scenario; {res.status})"
    )
    return total


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-hand", action="store_true", help="skip the hand-written loop")
    ap.add_argument("--seeds", type=int, default=100, help="road seeds in the numba batch (0: skip)")
    args = ap.parse_args(argv)
    print(
        f"python {platform.python_version()}, numpy {np.__version__}, {platform.machine()}, "
        f"{os.cpu_count()} cpu(s); diagram {DIAGRAM.name}; load average {os.getloadavg()[0]:.1f}"
    )
    from runner.backends import compile_with

    for backend in ("python", "numba"):
        t0 = time.perf_counter()
        c = compile_with(load(DIAGRAM), backend)
        first_compile[backend], first_hit[backend] = time.perf_counter() - t0, getattr(c, "cache_hit", False)
    figures = {b: _report_backend(b, args.repeat) for b in ("python", "numba")}
    res, system, times, best_norec = figures["python"]
    res_nb, _, times_nb, norec_nb = figures["numba"]
    n = res.n_steps
    worst_backends = max(
        float(np.max(np.abs(res_nb[k] - a)) / (np.max(np.abs(a)) or 1.0)) for k, a in res.signals.items()
    )
    print(
        f"backends agree: max |difference| / max |signal| over {len(res.signals)} signals = {worst_backends:.2e}"
    )
    if args.seeds:
        _seed_batch(args.seeds)
    if args.no_hand:
        return 0
    hand_best = math.inf
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        t_h, rows = hand_loop(system)
        hand_best = min(hand_best, time.perf_counter() - t0)
    worst = max(
        float(np.max(np.abs(rows[:, j] - res[name][:, 0]) / (np.max(np.abs(res[name][:, 0])) or 1.0)))
        for j, name in enumerate(HAND_NAMES)
    )
    print(
        f"hand-written loop (floats + numpy KF, same noise, 52 signals recorded): {hand_best:8.3f} s   "
        f"{1e6 * hand_best / n:7.2f} us/step"
    )
    print(f"  agreement with the diagram: max |difference| / max |signal| over 52 signals = {worst:.2e}")
    print(
        f"ratio blockrun python (run + recording) / hand loop = {times['run'] / hand_best:.2f}x   "
        f"(without recording {best_norec['run'] / hand_best:.2f}x)"
    )
    hand_numba_report(system, res, n, args.repeat, norec_nb)
    print(f"load average {os.getloadavg()[0]:.1f} at the end (other processes share the cores)")
    return 0


def hand_numba_report(system, res, n, repeat, norec_nb) -> None:
    """The hand loop's equations under numba.njit, if this file provides them."""
    fn = globals().get("hand_loop_numba")
    if fn is None:
        print("numba-compiled hand loop: not written for fig9 (see the report)")
        return
    fn(system)  # compile
    best_t = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        rows = fn(system)
        best_t = min(best_t, time.perf_counter() - t0)
    worst = max(
        float(np.max(np.abs(rows[:, j] - res[name][:, 0]) / (np.max(np.abs(res[name][:, 0])) or 1.0)))
        for j, name in enumerate(HAND_NAMES)
    )
    print(
        f"the hand loop under numba.njit: {1e6 * best_t / n:7.2f} us/step (agreement {worst:.2e}); "
        f"blockrun numba without recording is {norec_nb['run'] / best_t:.2f}x of it"
    )


if __name__ == "__main__":
    sys.exit(main())
