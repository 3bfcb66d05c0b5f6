"""kalman_filter: convergence to the true states, the Riccati gain, covariance, noise rejection."""

import numpy as np
import pytest
import scipy.linalg as sla
from pydantic import ValidationError

from blocks.kalman import kalman_gain
from runner.api import simulate
from runner.testing import as_batch, make, namespace, out, upd, x0

TS = 1e-3


def run_filter(b, m1, m2, m3):
    """Feed sample k of the measurements at t_k; returns the outputs at t_k (before the update)."""
    p, x = namespace(b), x0(b)
    est = np.empty((len(m1), 4))
    for k in range(len(m1)):
        est[k] = b.output(k * TS, x, (), p)[:4]
        x = b.update(k * TS, x, (m1[k], m2[k], m3[k]), p)
    return est, x


def sinusoids(t):
    """An analytic trajectory: body at 1.1 Hz with an offset, wheel hop at 10 and 12 Hz (zero mean)."""
    w1, w2, w3 = 2 * np.pi * 1.1, 2 * np.pi * 10.0, 2 * np.pi * 12.0
    zs = 0.05 * np.sin(w1 * t + 0.3) + 0.02
    zs_d = 0.05 * w1 * np.cos(w1 * t + 0.3)
    zs_dd = -0.05 * w1**2 * np.sin(w1 * t + 0.3)
    zus = 0.004 * np.sin(w2 * t) + 0.002 * np.cos(w3 * t)
    zus_d = 0.004 * w2 * np.cos(w2 * t) - 0.002 * w3 * np.sin(w3 * t)
    zus_dd = -0.004 * w2**2 * np.sin(w2 * t) - 0.002 * w3**2 * np.cos(w3 * t)
    return np.column_stack([zs, zs_d, zus, zus_d]), zs_dd, zus_dd


def model(Ts=TS, sa=0.05, sus=0.05, sd=5e-4, sp=0.1):
    """The filter's model written out by hand (two double integrators, zero-order-held input)."""
    F = np.kron(np.eye(2), [[1.0, Ts], [0.0, 1.0]])
    G = np.kron(np.eye(2), [[Ts**2 / 2], [Ts]])
    H = np.array([[1.0, 0, -1.0, 0], [0, 0, 1.0, 0]])
    Q = G @ np.diag([sa**2, sus**2]) @ G.T
    R = np.diag([sd**2, sp**2])
    return F, G, H, Q, R


def test_model_consistent_trajectory_converges_exactly():
    # zus = 0 (the pseudo-measurement is then exact) and a piecewise-constant body acceleration:
    # the sampled truth obeys the exact zero-order-hold kinematics, so the error must vanish
    N = 15001
    t = np.arange(N) * TS
    a = 2.0 * np.sin(3.0 * t) + 0.5
    truth = np.zeros((N, 4))
    truth[0, :2] = (0.03, -0.1)
    for k in range(N - 1):
        z, v = truth[k, :2]
        truth[k + 1, :2] = (z + TS * v + TS**2 / 2 * a[k], v + TS * a[k])
    est, _ = run_filter(make("kalman_filter"), a, np.zeros(N), truth[:, 0] - truth[:, 2])
    err = np.max(np.abs(est - truth), axis=1)
    assert err[0] == pytest.approx(0.1)  # starts from x0 = 0
    assert err[-1] < 1e-8
    assert np.max(err[-1000:]) < 1e-3 * np.max(err[1000:2000])


def test_noise_free_sinusoids_converge_to_true_states():
    N = 15000
    t = np.arange(N) * TS
    truth, zs_dd, zus_dd = sinusoids(t)
    est, _ = run_filter(make("kalman_filter"), zs_dd, zus_dd, truth[:, 0] - truth[:, 2])
    err = np.abs(est - truth)[-2000:]
    # the accelerations are held over a sample, so the estimate lags by about Ts / 2: allow each
    # component Ts times the largest rate of its true value (zs' for zs, zs'' for zs', ...)
    rates = np.array(
        [
            np.max(np.abs(truth[:, 1])),
            np.max(np.abs(zs_dd)),
            np.max(np.abs(truth[:, 3])),
            np.max(np.abs(zus_dd)),
        ]
    )
    assert np.all(np.max(err, axis=0) < TS * rates)
    assert np.max(np.abs(est - truth)[:10], axis=0)[1] > 0.3  # starting from far away
    # zs - zus is measured: its estimate is far better than either position
    d_err = np.abs((est[:, 0] - est[:, 2]) - (truth[:, 0] - truth[:, 2]))[-2000:]
    assert np.max(d_err) < 3e-4


def test_gain_converges_to_riccati_and_covariance_stays_spd():
    b = make("kalman_filter")
    p, x = namespace(b), x0(b)
    F, G, H, Q, R = model()
    assert np.allclose(p.F, F) and np.allclose(p.Q, Q) and np.allclose(p.R, R)
    rng = np.random.default_rng(7)
    for k in range(20000):  # the covariance recursion does not depend on the data
        x = b.update(k * TS, x, tuple(rng.normal(size=3) * [1.0, 1.0, 0.01]), p)
        P = x[1]
        if k % 97 == 0:
            assert np.array_equal(P, P.T)
            assert np.linalg.eigvalsh(P).min() > 0
    P_inf = sla.solve_discrete_are(F.T, H.T, Q, R)  # prior covariance of the steady-state filter
    K_inf = P_inf @ H.T @ np.linalg.inv(H @ P_inf @ H.T + R)
    assert np.allclose(kalman_gain(x[1], p.H, p.R), K_inf, rtol=1e-6, atol=1e-12)
    assert np.allclose(x[1], P_inf, rtol=1e-6, atol=1e-16)
    # the steady-state filter is stable
    assert np.max(np.abs(np.linalg.eigvals(F - F @ K_inf @ H))) < 1.0


def test_noisy_sensors_beat_double_integration():
    # 8 noise realisations at once (a batch); accelerometers 0.05 m/s^2, potentiometer 0.5 mm
    N, B = 15000, 8
    t = np.arange(N) * TS
    truth, zs_dd, zus_dd = sinusoids(t)
    rng = np.random.default_rng(8)
    m1 = zs_dd[:, None] + 0.05 * rng.normal(size=(N, B))
    m2 = zus_dd[:, None] + 0.05 * rng.normal(size=(N, B))
    m3 = (truth[:, 0] - truth[:, 2])[:, None] + 5e-4 * rng.normal(size=(N, B))
    b = make("kalman_filter")
    p = namespace(b)
    x = tuple(np.repeat(v[None], B, axis=0) for v in x0(b))  # batch states, as the runner holds them
    est, std = np.empty((N, 4, B)), np.empty((N, 2))
    di = np.empty((N, 4, B))  # plain double integration, even from the true initial state
    s = np.repeat(truth[0][:, None], B, axis=1)
    for k in range(N):
        o = b.output(k * TS, x, (), p)
        est[k], std[k] = o[:4], (np.max(o[4]), np.max(o[5]))
        x = b.update(k * TS, x, (m1[k], m2[k], m3[k]), p)
        di[k] = s
        s = s + [TS * s[1] + TS**2 / 2 * m1[k], TS * m1[k], TS * s[3] + TS**2 / 2 * m2[k], TS * m2[k]]
    late = slice(N // 2, N)
    # expected double-integration error: position variance q t^3 / 3 with q = 0.05^2 Ts
    rms_theory = np.sqrt(np.mean(0.05**2 * TS * t[late] ** 3 / 3))
    for i in (0, 2):
        rms_kf = np.sqrt(np.mean((est[late, i] - truth[late, i, None]) ** 2))
        rms_di = np.sqrt(np.mean((di[late, i] - truth[late, i, None]) ** 2))
        assert rms_di > 0.3 * rms_theory  # the reference drifts as a double integrator should
        assert rms_kf < 0.1 * rms_di and rms_kf < 0.05 * rms_theory  # an order of magnitude
        assert rms_kf < np.max(std[late, i // 2])  # and the filter is not overconfident
    # the estimated deflection is better than the potentiometer's own 0.5 mm
    d_err = (est[late, 0] - est[late, 2]) - (truth[late, 0] - truth[late, 2])[:, None]
    assert np.sqrt(np.mean(d_err**2)) < 5e-4


def test_timing_first_step_by_hand():
    # the output at t_k is the prior; after the update at t_0 it is F x[0|0] + G a[0]
    b = make("kalman_filter", p0=1.0)
    x = x0(b)
    assert out(b, 0.0, x, ()) == (0.0, 0.0, 0.0, 0.0, 1.0, 1.0)
    F, G, H, Q, R = model()
    m1, m2, m3 = 1.5, -2.0, 0.01
    K = H.T @ np.linalg.inv(H @ H.T + R)  # P0 = I
    xc = K @ np.array([m3, 0.0])
    want = F @ xc + G @ np.array([m1, m2])
    xn, Pn = upd(b, 0.0, x, (m1, m2, m3))
    assert np.allclose(xn, want, rtol=1e-12)
    Pc = (np.eye(4) - K @ H) @ (np.eye(4) - K @ H).T + K @ R @ K.T
    assert np.allclose(Pn, F @ Pc @ F.T + Q, rtol=1e-12)
    assert np.allclose(out(b, 0.0, (xn, Pn), ())[:4], want)


def test_no_feedthrough_but_update_reads_every_input():
    b = make("kalman_filter")
    for o in b.output_names():
        assert b.feedthrough_of(o) == frozenset()
    x = (np.array([0.01, 0.1, -0.002, 0.3]), np.eye(4) * 0.1)
    base = out(b, 0.0, x, (0.0, 0.0, 0.0))
    xn0 = upd(b, 0.0, x, (0.1, 0.2, 0.01))[0]
    for k in range(3):
        u = [0.1, 0.2, 0.01]
        u[k] += 0.05
        assert out(b, 0.0, x, tuple(u)) == base
        assert not np.allclose(upd(b, 0.0, x, tuple(u))[0], xn0)


def test_floats_and_batch_agree():
    b = make("kalman_filter")
    rng = np.random.default_rng(9)
    B = 5
    xs = rng.normal(size=(B, 4)) * 0.1
    A = rng.normal(size=(B, 4, 4))
    Ps = A @ np.swapaxes(A, -1, -2) + 0.1 * np.eye(4)
    us = rng.normal(size=(3, B)) * [[1.0], [1.0], [0.01]]
    xb, Pb = upd(b, 0.0, (xs, Ps), tuple(us))
    ob = out(b, 0.0, (xs, Ps), ())
    assert xb.shape == (B, 4) and Pb.shape == (B, 4, 4)
    for i in range(B):
        xf, Pf = upd(b, 0.0, (xs[i], Ps[i]), tuple(float(v) for v in us[:, i]))
        assert np.allclose(xb[i], xf, rtol=1e-12) and np.allclose(Pb[i], Pf, rtol=1e-12)
        of = out(b, 0.0, (xs[i], Ps[i]), ())
        assert all(type(v) is float for v in of)
        assert np.allclose([v[i] for v in ob], of, rtol=1e-14)
    # an unbatched initial state with batch inputs broadcasts
    x1, P1 = upd(b, 0.0, x0(b), as_batch((0.1, 0.2, 0.003), 3))
    assert x1.shape == (3, 4) and P1.shape == (4, 4)  # P does not depend on the data
    # parameters varied across a batch: the runner stacks the prepared matrices to (B, 4, 4)
    vs = [make("kalman_filter", sigma_pseudo=s) for s in (0.05, 0.1, 1.0)]
    ps = [namespace(v) for v in vs]
    pb = type(ps[0])(**{k: np.stack([getattr(q, k) for q in ps]) for k in vars(ps[0])})
    xb, Pb = b.update(0.0, x0(b), (0.1, 0.2, 0.003), pb)
    for i, (v, q) in enumerate(zip(vs, ps)):
        xf, Pf = v.update(0.0, x0(v), (0.1, 0.2, 0.003), q)
        assert np.allclose(xb[i], xf, rtol=1e-12) and np.allclose(Pb[i], Pf, rtol=1e-12)


def diagram(t_end, dt, **kf):
    return {
        "name": "kf_engine",
        "sim": {"t_end": t_end, "dt": dt, "solver": "rk4"},
        "blocks": {
            "a1": {"type": "sine", "params": {"amplitude": 3.0, "frequency_hz": 1.0}},
            "a2": {"type": "constant", "params": {"value": 0.0}},
            "d": {"type": "sine", "params": {"amplitude": -3.0 / (2 * np.pi) ** 2, "frequency_hz": 1.0}},
            "kf": {"type": "kalman_filter", "params": kf},
        },
        "connections": [
            {"from": "a1.y", "to": "kf.m1"},
            {"from": "a2.y", "to": "kf.m2"},
            {"from": "d.y", "to": "kf.m3"},
        ],
    }


def test_in_a_diagram_held_between_hits_and_batch_matches_scalar():
    # runner step 0.2 ms, filter 1 ms: outputs change only every 5th step (10000 steps: the run
    # crosses the engine's chunk boundaries)
    res = simulate(diagram(2.0, 2e-4, sample_time=1e-3))
    assert res.ok, res.message
    zs = res["kf.zs"][:, 0]
    changes = np.nonzero(np.diff(zs))[0] + 1
    assert changes.size > 100 and np.all(changes % 5 == 0)
    # zs = -A sin(2 pi t), A = 3 / (2 pi)^2, zus = 0: tracked after the transient, within the
    # half-sample lag plus up to one sample of hold, 1.5 Ts max|zs'|
    A = 3.0 / (2 * np.pi) ** 2
    ref = -A * np.sin(2 * np.pi * res.t)
    assert np.max(np.abs(zs - ref)[res.t > 0.6]) < 1.5 * TS * 2 * np.pi * A
    # a sweep over a noise parameter runs as a batch and agrees with the scalar runs
    d = diagram(0.5, 1e-3)
    d["sweep"] = {"params": {"kf.sigma_pseudo": [0.05, 1.0]}}
    rb = simulate(d)
    assert rb.ok and rb["kf.zus"].shape[1] == 2
    for i, s in enumerate((0.05, 1.0)):
        rs = simulate(diagram(0.5, 1e-3, sigma_pseudo=s))
        assert np.allclose(rb["kf.zus"][:, i], rs["kf.zus"][:, 0], rtol=1e-10, atol=1e-15)


@pytest.mark.parametrize(
    "bad",
    [
        {"sample_time": 0.0},
        {"sigma_acc_s": 0.0},
        {"sigma_acc_us": -1.0},
        {"sigma_defl": 0.0},
        {"sigma_pseudo": -0.1},
        {"p0": 0.0},
        {"Q": 1.0},
    ],
)
def test_bad_parameters_rejected(bad):
    with pytest.raises(ValidationError):
        make("kalman_filter", **bad)
