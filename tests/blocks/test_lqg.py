"""lqg: u[k] = -K xhat[k|k-1], the steady-state Kalman predictor on zs'', zus'', zs - zus and the sampled LQR.

References, none taken from the block's own output:

- the gains against a design done here another way: the sampled plant, cost and road noise by
  numerical quadrature of the matrix exponential (scipy ``quad_vec``, not Van Loan's block
  exponential), the gains by python-control's ``dlqr`` and ``dlqe``;
- a recorded run against those matrices, sample by sample (the block's update equation);
- the closed-loop RMS on 32 long random roads against the discrete Lyapunov prediction of the
  simulated loop written out here (the car's RK4 step with zr and u held, the road's exact OU
  step, the sensors' noise, the block's filter and gain), with a bound from the run length;
- the front over four weights against the continuous-time LQG (``control.lqr`` + ``control.lqe``,
  continuous Lyapunov), with the gap shrinking as Ts does;
- python against numba, a sweep against its single runs.
"""

from __future__ import annotations

import math
from pathlib import Path

import control
import numpy as np
import pytest
from scipy.integrate import quad_vec
from scipy.linalg import expm, solve_continuous_lyapunov, solve_discrete_lyapunov

from blocks.lqg import lqg_design
from blocks.road import Iso8608Road
from blocks.suspension_lqr import augmented_plant, lqr_problem, road_filter
from runner.api import simulate
from runner.testing import make, namespace

DIAGRAMS = Path(__file__).resolve().parents[2] / "diagrams"
SIGMA = np.array([0.05, 0.05, 5e-4])  # zs'', zus'' (m/s^2), deflection (m) per 1 ms sample
CAR_KEYS = ("ms", "mus", "Ks", "Cs", "Kus")
ROAD_KEYS = ("Gq", "n0", "n00", "v", "intensity")


def _car_road(prm):
    return {k: prm[k] for k in CAR_KEYS}, {k: prm[k] for k in ROAD_KEYS}


def _params(**over):
    b = make("lqg", **over)
    return b, b.params.model_dump()


def measurement_rows(car):
    """(Cm, Dm) of (zs'', zus'', zs - zus) on x = (zs, zs', zus, zus', zr), from the two equations."""
    ms, mus, Ks, Cs, Kus = (car[k] for k in CAR_KEYS)
    Cm = np.array(
        [
            [-Ks / ms, -Cs / ms, Ks / ms, Cs / ms, 0.0],
            [Ks / mus, Cs / mus, -(Ks + Kus) / mus, -Cs / mus, Kus / mus],
            [1.0, 0.0, -1.0, 0.0, 0.0],
        ]
    )
    return Cm, np.array([[1.0 / ms], [-1.0 / mus], [0.0]])


def independent_design(prm):
    """Sampled matrices by quadrature and the gains by python-control, for a block's parameters.

    Returns (Ad, Bd, Cm, Dm, Qd, Rd, Nd, Qw, Rv, K, L).
    """
    car, road = _car_road(prm)
    T = prm["sample_time"]
    A, Bu, G, _, _ = augmented_plant(car, road)
    _, _, Q, R, N = lqr_problem(prm["w_defl"], prm["w_tyre"], prm["r_force"], car, road)
    n = A.shape[0]
    Fz = np.zeros((n + 1, n + 1))
    Fz[:n, :n], Fz[:n, n:] = A, Bu
    Mc = np.block([[Q, N], [N.T, R]])
    tight = dict(epsabs=0.0, epsrel=1e-12)
    Md, _ = quad_vec(lambda s: expm(Fz * s).T @ Mc @ expm(Fz * s), 0.0, T, **tight)
    Qw, _ = quad_vec(lambda s: expm(A * s) @ G @ G.T @ expm(A * s).T, 0.0, T, **tight)
    Bd, _ = quad_vec(lambda s: expm(A * s) @ Bu, 0.0, T, **tight)
    Ad = expm(A * T)
    Qd, Rd, Nd = 0.5 * (Md[:n, :n] + Md[:n, :n].T), Md[n:, n:], Md[:n, n:]
    Qw = 0.5 * (Qw + Qw.T)
    K, _, _ = control.dlqr(Ad, Bd, Qd, Rd, Nd)
    Cm, Dm = measurement_rows(car)
    Rv = np.diag(np.array([prm["sigma_acc_s"], prm["sigma_acc_us"], prm["sigma_defl"]]) ** 2)
    L, _, _ = control.dlqe(Ad, np.eye(n), Cm, Qw, Rv)
    return Ad, Bd, Cm, Dm, Qd, Rd, Nd, Qw, Rv, np.asarray(K), np.asarray(L)


@pytest.mark.parametrize(
    "over",
    [
        {},  # the defaults: w_defl = w_tyre = 1, the linear car, the ADRC's sensors, the ISO road
        {"w_defl": 10.0, "w_tyre": 0.5, "r_force": 0.01, "ms": 300.0, "Cs": 800.0, "sigma_defl": 1e-3,
         "v": 20.0, "Gq": 2.56e-4, "sample_time": 5e-4},
    ],
    ids=["defaults", "other"],
)  # fmt: skip
def test_gains_equal_an_independent_design(over):
    """The block's K and L (read back from its update E = [Ad - Bd K - L (Cm - Dm K) | L]) against
    matrices integrated here by quadrature (quad_vec, epsrel 1e-12), two ways:

    - python-control's dlqr / dlqe on them, to 1e-5: their Riccati solver (scipy's) leaves a
      relative residual of ~1.6e-5 on this problem (eigenvalues within 1e-3 of 1 at Ts = 1 ms;
      the road gain moves by ~3e-6 when Bd changes in its 16th digit), which bounds what they give;
    - the optimality conditions to rounding (1e-9): with P_K the cost of the loop closed by the
      block's K (a Lyapunov equation), K = (Rd + Bd' P_K Bd)^-1 (Bd' P_K Ad + Nd'); with S_L the
      prior error covariance of the predictor with the block's L, L = Ad S_L Cm' (Cm S_L Cm' + Rv)^-1.
    """
    b, prm = _params(**over)
    p = namespace(b, dt=prm["sample_time"])
    Ad, Bd, Cm, Dm, Qd, Rd, Nd, Qw, Rv, K, L = independent_design(prm)
    Kb = -p.k[None, :]
    Lb = p.E[:, 5:]
    np.testing.assert_allclose(Kb, K, rtol=1e-5, atol=0)
    np.testing.assert_allclose(Lb, L, rtol=1e-5, atol=1e-9 * np.max(np.abs(L)))
    Ak = Ad - Bd @ Kb
    PK = solve_discrete_lyapunov(Ak.T, Qd - Nd @ Kb - Kb.T @ Nd.T + Kb.T @ Rd @ Kb)
    np.testing.assert_allclose(Kb, np.linalg.solve(Rd + Bd.T @ PK @ Bd, Bd.T @ PK @ Ad + Nd.T), rtol=1e-9)
    Al = Ad - Lb @ Cm
    SL = solve_discrete_lyapunov(Al, Qw + Lb @ Rv @ Lb.T)
    L_opt = Ad @ SL @ Cm.T @ np.linalg.inv(Cm @ SL @ Cm.T + Rv)
    # 1e-7 here: the error loop Ad - L Cm has a slow pair at |lambda| = 0.99989 (the absolute
    # height, 9 s), whose Lyapunov equation amplifies the last digits of the test's quadrature Qw
    # by ~1 / (1 - |lambda|^2) = 5e3 (with the block's own Qw the same check holds to 1e-9)
    np.testing.assert_allclose(Lb, L_opt, rtol=1e-7, atol=1e-12 * np.max(np.abs(L_opt)))
    E = np.hstack([Ad - Bd @ Kb - Lb @ (Cm - Dm @ Kb), Lb])
    np.testing.assert_allclose(p.E[:, :5], E[:, :5], rtol=1e-9, atol=1e-12 * np.max(np.abs(E)))
    assert b.sample_time == prm["sample_time"] and b.feedthrough_of("u") == frozenset()


def _loop(t_end, dt, seeds=(1,), ctrl=None, extra=None):
    """ISO road -> linear car <- lqg on the three noisy sensors (the ADRC's noise levels)."""
    d = {
        "name": "lqg_loop",
        "sim": {"t_end": t_end, "dt": dt, "solver": "rk4", "seed": seeds[0]},
        "blocks": {
            "road": {"type": "iso8608_road"},
            "car": {"type": "quarter_car", "params": {"travel_limit": 1.0}},
            "acc_s": {"type": "accelerometer", "params": {"std": float(SIGMA[0])}},
            "acc_us": {"type": "accelerometer", "params": {"std": float(SIGMA[1])}},
            "pot": {"type": "potentiometer", "params": {"std": float(SIGMA[2])}},
            "ctrl": {"type": "lqg", "params": dict(ctrl or {})},
        },
        "connections": [
            {"from": "road.zr", "to": "car.zr"},
            {"from": "ctrl.u", "to": "car.u"},
            {"from": "car.zs_ddot", "to": "acc_s.a"},
            {"from": "car.zus_ddot", "to": "acc_us.a"},
            {"from": "car.deflection", "to": "pot.d"},
            {"from": "acc_s.m", "to": "ctrl.zs_ddot"},
            {"from": "acc_us.m", "to": "ctrl.zus_ddot"},
            {"from": "pot.m", "to": "ctrl.deflection"},
        ],
    }
    if len(seeds) > 1:
        d["sweep"] = {"params": {"sim.seed": list(seeds)}}
    d.update(extra or {})
    return d


def test_a_recorded_run_follows_the_predictor_sample_by_sample_and_holds_u():
    """dt = 0.2 ms, Ts = 1 ms: u changes only at the hits, u[k] = -K xhat[k] and
    xhat[k+1] = Ad xhat + Bd u + L (y - Cm xhat - Dm u) with the recorded measurements y[k]:
    the plant matrices by quadrature, K and L the block's (checked against their optimality
    conditions above; python-control's are good to 1e-5 only)."""
    b, prm = _params()
    Ad, Bd, Cm, Dm, *_ = independent_design(prm)
    p = namespace(b, dt=1e-3)
    K, L = -p.k[None, :], p.E[:, 5:]
    res = simulate(_loop(0.6, 2e-4), backend="python")
    assert res.ok, res.message
    xh = np.stack([res[f"ctrl.{s}"][:, 0] for s in ("zs", "zs_dot", "zus", "zus_dot", "zr")], axis=1)
    y = np.stack([res[s][:, 0] for s in ("acc_s.m", "acc_us.m", "pot.m")], axis=1)
    u = res["ctrl.u"][:, 0]
    hits = np.arange(0, len(res.t), 5)  # every 5th step is a sample hit
    between = np.setdiff1d(np.arange(1, len(res.t)), hits)
    np.testing.assert_array_equal(u[between], u[between - 1])  # held between the hits
    assert np.count_nonzero(np.diff(u[hits])) > 0.9 * (len(hits) - 1)  # ... and moves at them
    np.testing.assert_allclose(u[hits], -(xh[hits] @ K[0]), rtol=1e-9, atol=1e-9 * np.max(np.abs(u)))
    k, k1 = hits[:-1], hits[1:]
    innov = y[k] - xh[k] @ Cm.T - u[k, None] * Dm[:, 0]
    want = xh[k] @ Ad.T + u[k, None] * Bd[:, 0] + innov @ L.T
    scale = np.max(np.abs(xh), axis=0)
    np.testing.assert_allclose(xh[k1], want, rtol=1e-7, atol=1e-8 * float(np.max(scale)))
    assert np.max(np.abs(xh[:, 4])) > 1e-3  # the road estimate is not trivially zero


def sampled_loop(K, E, dt, car=None, road=None):
    """The loop the runner steps at dt = Ts, as x[k+1] = Acl x[k] + noise, x = (car 4, road q, xhat 5).

    Car: RK4 over one step with zr and u held (for a linear system with constant inputs, RK4 is
    x+ = R x + S (zr, u) with R = sum_{i<=4} (h A)^i / i!, S = h sum_{i<=3} (h A)^i / (i + 1)! B).
    Road: q+ = phi q + sigma_d w (the iso8608_road block's exact OU step). Sensors at t_k: the
    car's zs'', zus'' (reading u[k] and zr = q[k]) and deflection plus white noise per sample.
    Controller: u = -K xhat, xhat+ = E (xhat, y). Returns (Acl, W, Cz) with Cz the rows of zs'',
    deflection and tyre force at t_k.
    """
    from blocks.suspension_lqr import quarter_car_ss

    Ac, Bc, Cc, Dc = quarter_car_ss(car)
    M = dt * Ac
    P = [np.linalg.matrix_power(M, i) for i in range(5)]
    R = sum(P[i] / math.factorial(i) for i in range(5))
    S = dt * sum(P[i] / math.factorial(i + 1) for i in range(4)) @ Bc
    rp = Iso8608Road.Params() if road is None else Iso8608Road.Params(**road)
    a = 2 * math.pi * rp.n00 * rp.v
    b = 2 * math.pi * rp.n0 * math.sqrt(rp.gq * rp.v * rp.intensity)
    phi, sd = math.exp(-a * dt), b * math.sqrt(-math.expm1(-2 * a * dt) / (2 * a))
    Cm, Dm = measurement_rows(car or {"ms": 285.0, "mus": 41.0, "Ks": 17765.0, "Cs": 535.0, "Kus": 190125.0})
    K = np.atleast_2d(K)
    Eh, Ey = E[:, :5], E[:, 5:]
    Acl = np.zeros((10, 10))
    Acl[:4, :4], Acl[:4, 4] = R, S[:, 0]
    Acl[:4, 5:] = -S[:, 1:2] @ K
    Acl[4, 4] = phi
    Acl[5:, :] = Ey @ np.hstack([Cm, -Dm @ K])
    Acl[5:, 5:] += Eh
    W = np.zeros((10, 10))
    W[4, 4] = sd**2
    W[5:, 5:] = Ey @ np.diag(SIGMA**2) @ Ey.T
    Cz = np.zeros((3, 10))
    Cz[0, :4], Cz[0, 5:] = Cc[0], -Dc[0, 1] * K
    Cz[1, :4] = Cc[1]
    Cz[2, :4], Cz[2, 4] = Cc[2], Dc[2, 0]
    return Acl, W, Cz


ROADS, T_RUN, T_SKIP, DT = 32, 60.0, 5.0, 1e-3


def test_closed_loop_rms_on_long_random_roads_matches_the_discrete_lyapunov_prediction():
    """32 roads x 60 s (the first 5 s dropped), dt = Ts = 1 ms, numba: RMS of zs'', deflection and
    tyre force against sqrt(c X c') of the sampled loop, X = solve_discrete_lyapunov(Acl, W).

    The bound. Each road gives m = (1/N) sum_k z_k^2 over N samples of a stationary Gaussian
    process with autocovariance R(tau) = c Acl^tau X c'. For Gaussian z, Cov(z_0^2, z_tau^2) =
    2 R(tau)^2, so Var(m) = (2/N) sum_{|tau|<N} (1 - |tau|/N) R(tau)^2, and over B independent
    roads (road and sensor noise both from the seed) the mean's variance is Var(m)/B. The RMS's
    relative std is half the mean square's: sd_rel = sqrt(Var(m)/B) / (2 R(0)) (0.3-0.5 % here).
    The start from rest is a known bias: the window's expected mean square is computed exactly by
    the covariance recursion X[k+1] = Acl X[k] Acl' + W from X[0] = 0 and is within 0.3 % of the
    stationary value (asserted). The test asserts |RMS_sim / RMS_lyap - 1| <= 4 sd_rel + bias.
    """
    _, prm = _params()
    p = namespace(make("lqg"), dt=DT)
    Acl, W, Cz = sampled_loop(-p.k, p.E, DT)
    assert np.max(np.abs(np.linalg.eigvals(Acl))) < 1.0
    X = solve_discrete_lyapunov(Acl, W)
    R0 = np.einsum("ij,jk,ik->i", Cz, X, Cz)
    rms_lyap = np.sqrt(R0)
    n_steps, k0 = round(T_RUN / DT), round(T_SKIP / DT)
    n = n_steps + 1 - k0
    # autocovariance sum and the exact expectation over the window from rest
    Y, s2 = X @ Cz.T, np.zeros(3)
    for tau in range(n):
        r = np.einsum("ij,ji->i", Cz, Y)
        s2 += (2.0 if tau else 1.0) * (1.0 - tau / n) * r**2
        if abs(r).max() < 1e-6 * R0.min():
            break
        Y = Acl @ Y
    sd_rel = np.sqrt(2.0 * s2 / n / ROADS) / (2.0 * R0)
    Xk, acc = np.zeros_like(X), np.zeros(3)
    for k in range(n_steps + 1):
        if k >= k0:
            acc += np.einsum("ij,jk,ik->i", Cz, Xk, Cz)
        Xk = Acl @ Xk @ Acl.T + W
    bias = np.sqrt(acc / n) / rms_lyap - 1.0
    assert np.all(np.abs(bias) < 3e-3), bias
    assert np.all(sd_rel < 6e-3), sd_rel  # the run is long enough for a bound of a few %

    res = simulate(_loop(T_RUN, DT, seeds=tuple(range(1, ROADS + 1))), backend="numba")
    assert res.ok, res.message
    sim = np.array(
        [np.sqrt(np.mean(res[s][k0:] ** 2)) for s in ("car.zs_ddot", "car.deflection", "car.tire_force")]
    )
    err = sim / rms_lyap - 1.0
    assert np.all(np.abs(err - bias) <= 4.0 * sd_rel), (sim, rms_lyap, err, sd_rel)


def lifted_rms(K, E, h, Ts):
    """Stationary RMS (zs'', deflection, tyre force) over every runner step when the runner steps
    at h and the block samples every Ts = m h: the loop is periodic, so it is lifted over one
    period. State z = (car 4, q, xhat 5, u held). At a hit the output u = -K xhat is taken,
    the measurements (reading that u) update xhat and the car steps with u; at the other m - 1
    steps only the car (RK4, zr and u held) and the road (OU) step. Noise: the road's w at every
    step, the sensors' at the hits (what the block reads). The covariance at the hits solves a
    discrete Lyapunov equation of the period map; the m phases are averaged."""
    from blocks.suspension_lqr import quarter_car_ss

    m = round(Ts / h)
    Ac, Bc, Cc, Dc = quarter_car_ss()
    M = h * Ac
    P = [np.linalg.matrix_power(M, i) for i in range(5)]
    R = sum(P[i] / math.factorial(i) for i in range(5))
    S = h * sum(P[i] / math.factorial(i + 1) for i in range(4)) @ Bc
    rp = Iso8608Road.Params()
    a = 2 * math.pi * rp.n00 * rp.v
    b = 2 * math.pi * rp.n0 * math.sqrt(rp.gq * rp.v * rp.intensity)
    phi, sd = math.exp(-a * h), b * math.sqrt(-math.expm1(-2 * a * h) / (2 * a))
    Cm, Dm = measurement_rows({"ms": 285.0, "mus": 41.0, "Ks": 17765.0, "Cs": 535.0, "Kus": 190125.0})
    Eh, Ey = E[:, :5], E[:, 5:]
    n = 11
    U = np.zeros(n)
    U[5:10] = -np.ravel(K)  # u at a hit, as a row on z
    Y = np.hstack([Cm, np.zeros((3, 6))]) + Dm @ U[None, :]
    Ahit = np.zeros((n, n))
    Ahit[:4, :4], Ahit[:4, 4] = R, S[:, 0]
    Ahit[:4, :] += S[:, 1:2] @ U[None, :]
    Ahit[4, 4] = phi
    Ahit[5:10, :] = Ey @ Y
    Ahit[5:10, 5:10] += Eh
    Ahit[10, :] = U
    Ghit = np.zeros((n, 4))
    Ghit[4, 0], Ghit[5:10, 1:] = sd, Ey * SIGMA
    Ahold = np.zeros((n, n))
    Ahold[:4, :4], Ahold[:4, 4], Ahold[:4, 10] = R, S[:, 0], S[:, 1]
    Ahold[4, 4], Ahold[5:, 5:] = phi, np.eye(6)
    Ghold = np.zeros((n, 4))
    Ghold[4, 0] = sd

    def rows(u_row):
        C = np.zeros((3, n))
        C[0, :4], C[1, :4], C[2, :4], C[2, 4] = Cc[0], Cc[1], Cc[2], Dc[2, 0]
        C[0] += Dc[0, 1] * u_row
        return C

    held = np.zeros(n)
    held[10] = 1.0
    maps = [(Ahit, Ghit, rows(U))] + [(Ahold, Ghold, rows(held))] * (m - 1)
    F, Wp = np.eye(n), np.zeros((n, n))
    for A_, G_, _ in maps:
        F, Wp = A_ @ F, A_ @ Wp @ A_.T + G_ @ G_.T
    X = solve_discrete_lyapunov(F, Wp)
    acc = np.zeros(3)
    for A_, G_, C in maps:
        acc += np.einsum("ij,jk,ik->i", C, X, C)
        X = A_ @ X @ A_.T + G_ @ G_.T
    return np.sqrt(acc / m)


def test_the_lifted_model_at_dt_equal_ts_is_the_sampled_loop():
    """The periodic model with m = 1 equals the single-rate model of the previous test."""
    p = namespace(make("lqg"), dt=DT)
    Acl, W, Cz = sampled_loop(-p.k, p.E, DT)
    X = solve_discrete_lyapunov(Acl, W)
    np.testing.assert_allclose(lifted_rms(-p.k, p.E, DT, DT), np.sqrt(np.diag(Cz @ X @ Cz.T)), rtol=1e-9)


@pytest.mark.slow
def test_at_the_diagrams_step_the_rms_matches_the_lifted_prediction():
    """dt = 0.2 ms (the diagrams' step), Ts = 1 ms: 32 roads x 30 s after 5 s, numba (~10 s),
    against :func:`lifted_rms`. The bound here comes from the run itself: the 32 roads are
    independent, so the mean of their RMS values has the standard error s / sqrt(32) (s their
    sample spread; 32 values estimate s to about +-13 %); the test asserts the mean within
    4 standard errors plus the relative bias of a mean of RMS values against the RMS of the
    mean square (at most s^2 / (2 mean^2), below 1e-3 here)."""
    p = namespace(make("lqg"), dt=2e-4)
    want = lifted_rms(-p.k, p.E, 2e-4, 1e-3)
    res = simulate(_loop(35.0, 2e-4, seeds=tuple(range(101, 133))), backend="numba")
    assert res.ok, res.message
    k0 = round(5.0 / 2e-4)
    for i, sig in enumerate(("car.zs_ddot", "car.deflection", "car.tire_force")):
        per_road = np.sqrt(np.mean(res[sig][k0:] ** 2, axis=0))
        mean, se = per_road.mean(), per_road.std(ddof=1) / math.sqrt(per_road.size)
        bias = (per_road.std(ddof=1) / mean) ** 2 / 2
        assert abs(mean / want[i] - 1.0) <= 4.0 * se / mean + bias, (sig, mean, want[i], se)


def continuous_lqg(w_defl, w_tyre=1.0, T=1e-3):
    """RMS (zs'', deflection, tyre force) of the continuous LQG: control.lqr + control.lqe, the
    sensors' noise as white noise of intensity sigma^2 T (the same information per unit time as
    samples of std sigma every T), continuous Lyapunov."""
    A, Bu, G, Cz, Dz = augmented_plant()
    _, _, Q, R, N = lqr_problem(w_defl, w_tyre)
    K, _, _ = control.lqr(A, Bu, Q, R, N)
    Cm, _ = measurement_rows({"ms": 285.0, "mus": 41.0, "Ks": 17765.0, "Cs": 535.0, "Kus": 190125.0})
    V = np.diag(SIGMA**2 * T)
    L, _, _ = control.lqe(A, G, Cm, np.eye(1), V)
    Acl = np.block([[A, -Bu @ K], [L @ Cm, A - Bu @ K - L @ Cm]])
    GG = np.block([[G @ G.T, np.zeros((5, 5))], [np.zeros((5, 5)), L @ V @ L.T]])
    X = solve_continuous_lyapunov(Acl, -GG)
    C = np.hstack([Cz, -Dz @ K])
    return np.sqrt(np.diag(C @ X @ C.T))


def block_rms(w_defl, Ts, w_tyre=1.0):
    """The block's loop on the continuous car and road sampled exactly (no runner step), at Ts,
    with sensor noise std sigma sqrt(1 ms / Ts) (the same intensity as 1 ms samples)."""
    sig = SIGMA * math.sqrt(1e-3 / Ts)
    b = make("lqg", w_defl=w_defl, w_tyre=w_tyre, sample_time=Ts,
             sigma_acc_s=sig[0], sigma_acc_us=sig[1], sigma_defl=sig[2])  # fmt: skip
    p = namespace(b, dt=Ts)
    A, Bu, G, Cz, Dz = augmented_plant()
    Ad = expm(A * Ts)
    Bd, _ = quad_vec(lambda s: expm(A * s) @ Bu, 0.0, Ts, epsabs=0.0, epsrel=1e-12)
    Qw, _ = quad_vec(lambda s: expm(A * s) @ G @ G.T @ expm(A * s).T, 0.0, Ts, epsabs=0.0, epsrel=1e-12)
    Cm, Dm = measurement_rows({"ms": 285.0, "mus": 41.0, "Ks": 17765.0, "Cs": 535.0, "Kus": 190125.0})
    K = -p.k[None, :]
    Eh, Ey = p.E[:, :5], p.E[:, 5:]
    Acl = np.block([[Ad, -Bd @ K], [Ey @ Cm, Eh - Ey @ Dm @ K]])
    Wn = np.block([[Qw, np.zeros((5, 5))], [np.zeros((5, 5)), Ey @ np.diag(sig**2) @ Ey.T]])
    X = solve_discrete_lyapunov(Acl, 0.5 * (Wn + Wn.T))
    C = np.hstack([Cz, -Dz @ K])
    return np.sqrt(np.diag(C @ X @ C.T))


WEIGHTS = (0.1, 1.0, 10.0, 100.0)


def test_the_front_approaches_the_continuous_lqg_as_the_sample_time_shrinks():
    """Four deflection weights (w_tyre = 1): the block's RMS (zs'', deflection, tyre force) at
    Ts = 1 ms against the continuous LQG's, and at Ts = 0.25 ms.

    The bound. The sampled controller differs from the continuous one by the sample-and-hold
    and the one-sample predictor (the force acts on average 1.5 Ts late) and by seeing noise
    samples instead of a continuous record; all of it is first order in Ts. So the test asserts
    what identifies the gap as the discretisation's: on every weight the largest relative gap
    at Ts / 4 is at most 0.35 of that at Ts (first order: 0.25; a wrong gain or filter model
    would leave a gap that does not shrink), and at 1 ms every gap is below 1 % (measured: up to
    0.93 %, the tyre force at w_defl = 100). The test's RMS of the block's loop is the exact
    sampling of the continuous car and road (the runner's own loop is the previous test's).
    Both fronts are monotone in the weight: comfort is traded for deflection.
    """
    cont = np.array([continuous_lqg(w) for w in WEIGHTS])
    d1 = np.array([block_rms(w, 1e-3) for w in WEIGHTS])
    d4 = np.array([block_rms(w, 2.5e-4) for w in WEIGHTS])
    gap1, gap4 = np.abs(d1 / cont - 1.0), np.abs(d4 / cont - 1.0)
    assert np.all(gap1 < 0.01), gap1
    assert np.all(gap4.max(axis=1) <= 0.35 * gap1.max(axis=1)), (gap1, gap4)
    for rms in (cont, d1):
        assert np.all(np.diff(rms[:, 0]) > 0) and np.all(np.diff(rms[:, 1]) < 0)


def test_both_backends_give_the_same_signals_and_a_sweep_equals_each_single_run():
    """lqg_fig9_linear for 0.5 s: python against numba on every signal; a 3-variant sweep over
    ctrl.w_defl against the three single runs (the block's numbers per variant in one batch)."""
    path = DIAGRAMS / "lqg_fig9_linear.yaml"
    py = simulate(path, t_end=0.5, backend="python")
    nb = simulate(path, t_end=0.5, backend="numba")
    assert py.ok and nb.ok, (py.message, nb.message)
    for name, a in py.signals.items():
        scale = float(np.max(np.abs(a))) or 1.0
        assert float(np.max(np.abs(a - nb.signals[name]))) <= 1e-9 * scale, name
    assert np.max(np.abs(py["ctrl.u"])) > 10.0  # the controller acts

    import yaml

    d = yaml.safe_load(path.read_text(encoding="utf-8"))
    d["sim"]["t_end"] = 0.5
    weights = [0.3, 1.0, 3.0]
    swept_d = {**d, "sweep": {"params": {"ctrl.w_defl": weights}}}
    for backend in ("python", "numba"):
        swept = simulate(swept_d, backend=backend)
        assert swept.ok and swept.batch == 3, swept.message
        for i, w in enumerate(weights):
            single = simulate(d, sets={"ctrl.w_defl": w}, backend="python")
            for name, a in single.signals.items():
                scale = float(np.max(np.abs(a))) or 1.0
                err = float(np.max(np.abs(swept[name][:, i] - a[:, 0])))
                assert err <= 1e-9 * scale, (backend, w, name)
        u = swept["ctrl.u"]
        assert not np.allclose(u[:, 0], u[:, 2])  # the variants differ


def test_on_the_hydraulic_car_through_the_force_loop():
    """lqg_fig9.yaml for 1 s runs: the LQG commands a force, the hydraulic actuator produces one,
    every signal is finite (how well the loop tracks the command is measured in docs/tradeoff.md,
    not asserted: the force loop was not designed for this controller)."""
    res = simulate(DIAGRAMS / "lqg_fig9.yaml", t_end=1.0, backend="python")
    assert res.ok, res.message
    cmd, force = res["ctrl.u"][:, 0], res["car.force"][:, 0]
    assert np.max(np.abs(cmd)) > 10.0 and np.max(np.abs(force)) > 10.0
    assert all(np.all(np.isfinite(a)) for a in res.signals.values())


def test_bad_parameters_are_refused():
    from pydantic import ValidationError

    with pytest.raises(ValidationError):
        make("lqg", n00=0.0)  # no stationary road: the LQR's cost would be infinite
    with pytest.raises(ValidationError):
        make("lqg", sigma_defl=0.0)


def test_a_design_that_fails_is_one_line_and_exit_2(capsys, tmp_path):
    """A car the design cannot handle (a sprung mass of 1e-9 kg: the passive RMS used to scale
    the weights is 0) stops the run before it starts, with one error line."""
    from runner.cli import main
    from runner.errors import DiagramError

    with pytest.raises(DiagramError, match="no LQG design"):
        namespace(make("lqg", ms=1e-9))
    path = DIAGRAMS / "lqg_fig9_linear.yaml"
    args = [
        "--set",
        "ctrl.ms=1e-9",
        "--t-end",
        "0.01",
        "--out",
        str(tmp_path / "o"),
        "--no-rerun",
        "--no-plots",
    ]
    assert main([str(path), *args, "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no LQG design" in err[0] and "Traceback" not in err[0]
    assert str(path) in err[0] and "ctrl" in err[0]  # the file and the block, not "<diagram>"


def test_the_design_function_agrees_with_the_road_filter_of_suspension_lqr():
    """The design's continuous plant is suspension_lqr's (the road as its shaping filter)."""
    d = lqg_design(1.0, 1.0)
    rf = road_filter()
    assert d.A[4, 4] == pytest.approx(-rf.a) and d.G[4, 0] == pytest.approx(rf.b)
    np.testing.assert_allclose(d.Ad, expm(d.A * 1e-3), rtol=1e-12, atol=1e-12)  # two expm, rounding
