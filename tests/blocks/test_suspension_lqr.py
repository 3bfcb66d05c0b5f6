"""The LQR / Lyapunov anchor (blocks/suspension_lqr.py) against independent answers.

* Passive RMS: the module's Lyapunov solution against (1) a long batch simulation of a blockrun
  diagram of the ``iso8608_road`` and ``quarter_car`` blocks and (2) the frequency-domain integral
  of |H(f)|^2 S(f), H written here by hand from the paper's two equations and S the road PSD
  printed in the road block's docstring.
* LQR: the Riccati solution against ``control.lqr``; the optimal cost against the Lyapunov cost of
  the closed loop; a simulation of the closed loop built from gain blocks; optimality (the passive
  car and perturbed gains never do better); the monotone trade-off.
* Transmissibility: python-control's Bode magnitudes against the hand-written transfer functions
  at 0 Hz and at the two undamped natural frequencies; a controlled car against a 2 x 2 solve of
  the two equations in the Laplace domain.
"""

import itertools
import math

import control
import numpy as np
import pytest
from scipy import integrate

from blocks.suspension_lqr import (
    MEASURES,
    OUTPUTS,
    augmented_plant,
    closed_loop_rms,
    closed_loop_ss,
    hrovat_front,
    lqr_gain,
    lqr_problem,
    passive_rms,
    passive_transmissibility,
    quarter_car_ss,
    road_filter,
    transmissibility,
    weighted_cost,
)
from runner.api import simulate

MS, MUS, KS, CS, KUS = 285.0, 41.0, 17765.0, 535.0, 190125.0  # QuarterCarParams defaults
# the iso8608_road defaults: Gq = 512e-6 m^3 (neither class nor Gq given), n0 0.1, n00 0.011, v 15, intensity 0.5
GQ, N0, N00, V, INTENSITY = 512e-6, 0.1, 0.011, 15.0, 0.5


def hand_transfer(s, Cs=CS):
    """zr -> (zs'', zs - zus, Kus (zus - zr), zs) of the passive car, solved by hand (Cus = 0).

    k = Ks + Cs s;  Delta = (mus s^2 + Kus)(ms s^2 + k) + ms s^2 k
    zs / zr = Kus k / Delta,  zus / zr = Kus (ms s^2 + k) / Delta.
    """
    k = KS + Cs * s
    delta = (MUS * s**2 + KUS) * (MS * s**2 + k) + MS * s**2 * k
    zs = KUS * k / delta
    zus = KUS * (MS * s**2 + k) / delta
    return s**2 * zs, zs - zus, KUS * (zus - 1.0), zs


def road_psd(f):
    """One-sided PSD of zr from the road block's docstring: 2 intensity Gq n0^2 v / (f^2 + f0^2)."""
    return 2 * INTENSITY * GQ * N0**2 * V / (f**2 + (N00 * V) ** 2)


def undamped_natural_frequencies():
    """Roots of (Kus - mus w^2)(Ks - ms w^2) - ms w^2 Ks = 0 (Hz), body and wheel hop."""
    w2 = np.roots([MS * MUS, -(MS * KS + MUS * KS + MS * KUS), KS * KUS])
    return np.sort(np.sqrt(w2.real)) / (2 * math.pi)


# -- passive RMS, three ways ------------------------------------------------------------------
@pytest.fixture(scope="module")
def passive():
    return passive_rms()


def test_the_road_filter_reads_the_road_block(passive):
    rf = road_filter()
    assert rf.a == pytest.approx(2 * math.pi * N00 * V, rel=1e-14)
    assert rf.b == pytest.approx(2 * math.pi * N0 * math.sqrt(GQ * V * INTENSITY), rel=1e-14)
    assert rf.psd(3.0) == pytest.approx(road_psd(3.0), rel=1e-14)
    assert road_filter({"road_class": "C"}).Gq == 256e-6
    with pytest.raises(ValueError, match="n00 > 0"):
        road_filter({"n00": 0.0})
    with pytest.raises(ValueError, match="Cus = 0"):
        passive_rms({"Cus": 100.0, "zr_dot_input": True})


def test_passive_rms_matches_the_frequency_domain_integral(passive):
    edges = [0.0, 0.5, 1.0, 2.0, 5.0, 9.0, 14.0, 30.0, 100.0, 1000.0]
    for j, name in enumerate(MEASURES):

        def integrand(f, j=j):
            return abs(hand_transfer(2j * math.pi * f)[j]) ** 2 * road_psd(f)

        var = sum(
            integrate.quad(integrand, a, b, limit=400, epsrel=1e-11)[0] for a, b in itertools.pairwise(edges)
        )
        var += integrate.quad(integrand, edges[-1], np.inf, limit=400, epsrel=1e-11)[0]
        assert passive[name] == pytest.approx(math.sqrt(var), rel=1e-6), name


def test_passive_wk_weighted_rms_matches_the_frequency_domain_integral(passive):
    """a_w: the Lyapunov answer with the 8-state Wk realisation appended, against the integral of
    |Wk(f)|^2 |H_acc(f)|^2 S(f) with Wk from ISO 2631-1's formulas (blocks.comfort.wk_weighting)."""
    from blocks.comfort import wk_weighting

    def integrand(f):
        return abs(wk_weighting(f) * hand_transfer(2j * math.pi * f)[0]) ** 2 * road_psd(f)

    edges = [0.0, 0.4, 1.0, 2.0, 4.0, 9.0, 14.0, 30.0, 100.0, 1000.0]
    var = sum(
        integrate.quad(integrand, a, b, limit=400, epsrel=1e-11)[0] for a, b in itertools.pairwise(edges)
    )
    var += integrate.quad(integrand, edges[-1], np.inf, limit=400)[0]
    assert passive["rms_acc_wk"] == pytest.approx(math.sqrt(var), rel=1e-6)
    assert 0.4 * passive["rms_acc"] < passive["rms_acc_wk"] < passive["rms_acc"]


def test_passive_rms_matches_a_long_simulation_of_the_blockrun_diagram(passive):
    """256 roads x 25 s (after 5 s of settling) of the iso8608_road + quarter_car diagram, RK4 1 ms."""
    B, T, dt, skip = 256, 30.0, 1e-3, 5.0
    res = simulate(
        {
            "name": "passive_iso_lqr",
            "sim": {"t_end": T, "dt": dt, "seed": 3},
            "blocks": {
                "road": {"type": "iso8608_road"},
                "u0": {"type": "constant", "params": {"value": 0.0}},
                "car": {"type": "quarter_car"},
            },
            "connections": [{"from": "road.zr", "to": "car.zr"}, {"from": "u0.y", "to": "car.u"}],
            "log": ["car.zs_ddot", "car.deflection", "car.tire_force"],
            "sweep": {"params": {"sim.seed": list(range(500, 500 + B))}},
        }
    )
    assert res.status == "ok"
    k = int(skip / dt)
    for sig, name in zip(("car.zs_ddot", "car.deflection", "car.tire_force"), MEASURES):
        got = np.sqrt(np.mean(res[sig][k:] ** 2))
        assert got == pytest.approx(passive[name], rel=0.03), name


def test_passive_a_w_matches_a_simulation_with_the_wk_filter_block(passive):
    """ISO 2631-1 a_w on 64 roads x 15 s: a wk_filter block on the body acceleration, and apply_wk
    on the recorded acceleration (the study's way), against the Lyapunov answer."""
    from blocks.comfort import apply_wk

    B, T, dt, skip = 64, 20.0, 1e-3, 5.0
    res = simulate(
        {
            "name": "passive_iso_wk",
            "sim": {"t_end": T, "dt": dt, "seed": 4},
            "blocks": {
                "road": {"type": "iso8608_road"},
                "u0": {"type": "constant", "params": {"value": 0.0}},
                "car": {"type": "quarter_car"},
                "wk": {"type": "wk_filter"},
            },
            "connections": [
                {"from": "road.zr", "to": "car.zr"},
                {"from": "u0.y", "to": "car.u"},
                {"from": "car.zs_ddot", "to": "wk.u"},
            ],
            "log": ["car.zs_ddot", "wk.y"],
            "sweep": {"params": {"sim.seed": list(range(700, 700 + B))}},
        }
    )
    assert res.status == "ok"
    k = int(skip / dt)
    aw_block = np.sqrt(np.mean(res["wk.y"][k:] ** 2))
    assert aw_block == pytest.approx(passive["rms_acc_wk"], rel=0.03)
    aw_post = np.sqrt(np.mean(apply_wk(res["car.zs_ddot"], dt)[k:] ** 2))
    assert aw_post == pytest.approx(aw_block, rel=2e-3)


# -- the LQR ----------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "w_defl, w_tyre, r_force",
    [(0.05, 0.0, 0.0), (1.0, 0.0, 0.0), (30.0, 0.0, 0.0), (1.0, 1.0, 0.0), (2.0, 0.5, 0.1)],
)
def test_riccati_solution_and_gain_match_control_lqr(w_defl, w_tyre, r_force):
    K, P, _ = lqr_gain(w_defl, w_tyre, r_force)
    A, B, Q, R, N = lqr_problem(w_defl, w_tyre, r_force)
    Kc, Pc, Ec = control.lqr(A, B, Q, R, N)
    np.testing.assert_allclose(K, Kc, rtol=1e-7, atol=1e-9 * np.max(np.abs(Kc)))
    np.testing.assert_allclose(P, Pc, rtol=1e-7, atol=1e-9 * np.max(np.abs(Pc)))
    # closed-loop poles: compare the characteristic polynomials (no ordering of conjugate pairs)
    np.testing.assert_allclose(np.poly(np.linalg.eigvals(A - B @ K)).real, np.poly(Ec).real, rtol=1e-7)


@pytest.mark.parametrize("w_defl, w_tyre", [(0.1, 0.0), (1.0, 0.0), (1.0, 1.0), (100.0, 0.2)])
def test_optimal_cost_equals_the_lyapunov_cost_of_its_closed_loop(passive, w_defl, w_tyre):
    K, _, cost = lqr_gain(w_defl, w_tyre)
    rms = closed_loop_rms(K)
    assert weighted_cost(rms, w_defl, w_tyre, passive) == pytest.approx(cost, rel=1e-8)


@pytest.mark.parametrize("w_tyre", [0.0, 1.0])
def test_lqr_beats_passive_and_any_perturbed_gain_at_every_weight(passive, w_tyre):
    front = hrovat_front(np.logspace(-2, 3, 26), w_tyre=w_tyre)
    assert np.all(front["cost"] <= front["passive_cost"] * (1 + 1e-12))
    assert np.all(front["passive_cost"] == pytest.approx(1 + front["w_defl"] + w_tyre, rel=1e-12))
    A, Bu, *_ = augmented_plant()
    rng = np.random.default_rng(5)
    for wd in (0.03, 1.0, 300.0):
        K, _, cost = lqr_gain(wd, w_tyre)
        for _ in range(20):
            Kp = K * (1 + 0.05 * rng.normal(size=K.shape))
            if np.max(np.linalg.eigvals(A - Bu @ Kp).real) < 0:
                assert weighted_cost(closed_loop_rms(Kp), wd, w_tyre, passive) >= cost * (1 - 1e-10)


def test_the_front_is_a_monotone_trade_off():
    """More weight on deflection: never more deflection, never less of the rest of the cost."""
    for w_tyre in (0.0, 1.0):
        fr = hrovat_front(np.logspace(-2, 3, 41), w_tyre=w_tyre)
        p = fr["passive"]
        rest = fr["rms_acc"] ** 2 / p["rms_acc"] ** 2 + w_tyre * fr["rms_tyre"] ** 2 / p["rms_tyre"] ** 2
        assert np.all(np.diff(fr["rms_defl"]) < 0)
        assert np.all(np.diff(rest) > 0)
    fr = hrovat_front(np.logspace(-2, 3, 41))
    assert np.all(np.diff(fr["rms_acc"]) > 0)
    # a point of the front at the passive deflection is far more comfortable than passive
    acc_at_passive_defl = np.interp(p["rms_defl"], fr["rms_defl"][::-1], fr["rms_acc"][::-1])
    assert acc_at_passive_defl < 0.5 * fr["passive"]["rms_acc"]


def test_lqr_closed_loop_rms_matches_a_simulation_with_gain_blocks():
    """u = -K x wired from gain blocks on the car's states and the road height."""
    K, _, _ = lqr_gain(1.0, 1.0)
    want = closed_loop_rms(K)
    sources = ("car.zs", "car.zs_dot", "car.zus", "car.zus_dot", "road.zr")
    blocks = {
        "road": {"type": "iso8608_road"},
        "car": {"type": "quarter_car"},
        "u": {"type": "sum", "params": {"signs": "-----"}},
    }
    conns = [{"from": "road.zr", "to": "car.zr"}, {"from": "u.y", "to": "car.u"}]
    for i, src in enumerate(sources):
        blocks[f"k{i}"] = {"type": "gain", "params": {"k": float(K[0, i])}}
        conns += [{"from": src, "to": f"k{i}.u"}, {"from": f"k{i}.y", "to": f"u.u{i + 1}"}]
    B, T, dt, skip = 128, 30.0, 1e-3, 5.0
    res = simulate(
        {
            "name": "lqr_iso",
            "sim": {"t_end": T, "dt": dt, "seed": 9},
            "blocks": blocks,
            "connections": conns,
            "log": ["car.zs_ddot", "car.deflection", "car.tire_force"],
            "sweep": {"params": {"sim.seed": list(range(900, 900 + B))}},
        }
    )
    assert res.status == "ok"
    k = int(skip / dt)
    for sig, name in zip(("car.zs_ddot", "car.deflection", "car.tire_force"), MEASURES):
        assert np.sqrt(np.mean(res[sig][k:] ** 2)) == pytest.approx(want[name], rel=0.04), name


# -- transmissibility -------------------------------------------------------------------------
def test_passive_transmissibility_at_0_hz_and_the_natural_frequencies():
    f_body, f_hop = undamped_natural_frequencies()
    assert f_body == pytest.approx(1.20, abs=0.01) and f_hop == pytest.approx(11.33, abs=0.02)
    f = np.array([0.0, f_body, f_hop])
    got = passive_transmissibility(f)
    want = np.abs(np.array(hand_transfer(2j * math.pi * f)))
    for j, name in enumerate(OUTPUTS):
        np.testing.assert_allclose(got[name], want[j], rtol=1e-9, atol=1e-9 * np.max(want[j]), err_msg=name)
    assert got["zs"][0] == pytest.approx(1.0, abs=1e-12)  # the body follows a constant road
    for name in ("zs_ddot", "deflection", "tire_force"):
        assert got[name][0] == pytest.approx(0.0, abs=1e-9)
    # the undamped car is resonant at both frequencies: the damped one peaks near them
    fine = np.linspace(0.3, 20.0, 4000)
    zs = passive_transmissibility(fine)["zs"]
    assert fine[np.argmax(zs)] == pytest.approx(f_body, rel=0.1)


def test_controlled_transmissibility_matches_a_laplace_domain_solve():
    """Any full-state gain: solve the two car equations with u = -K (zs, s zs, zus, s zus, zr)."""
    K, _, _ = lqr_gain(1.0, 0.5)
    k1, k2, k3, k4, k5 = K[0]
    f = np.array([0.0, 0.3, 1.2, 4.0, 11.3, 40.0])
    got = transmissibility(*closed_loop_ss(K), f)
    for fk, i in zip(f, range(f.size)):
        s = 2j * math.pi * fk
        ks = KS + CS * s
        # [ms s^2 + ks + (k1 + k2 s), -ks + (k3 + k4 s)] [zs]   [-k5]
        # [-ks - (k1 + k2 s), mus s^2 + ks + Kus - (k3 + k4 s)] [zus] = [Kus + k5]   (zr = 1)
        M = np.array(
            [
                [MS * s**2 + ks + k1 + k2 * s, -ks + k3 + k4 * s],
                [-ks - k1 - k2 * s, MUS * s**2 + ks + KUS - k3 - k4 * s],
            ]
        )
        zs, zus = np.linalg.solve(M, np.array([-k5, KUS + k5]))
        want = (s**2 * zs, zs - zus, KUS * (zus - 1.0), zs)
        for j, name in enumerate(OUTPUTS):
            assert got[name][i] == pytest.approx(abs(want[j]), rel=1e-9, abs=1e-9), (name, fk)


def test_quarter_car_ss_matches_the_block_dynamics():
    """The matrices against the quarter_car block's derivatives and outputs at random points."""
    from runner.testing import der, make, out

    A, B, C, D = quarter_car_ss()
    car = make("quarter_car")
    names = car.output_names()
    rng = np.random.default_rng(2)
    for _ in range(5):
        x, u = rng.normal(0, 0.05, 4), np.array([rng.normal(0, 0.02), rng.normal(0, 300)])
        np.testing.assert_allclose(der(car, 0.0, tuple(x), tuple(u)), A @ x + B @ u, rtol=1e-12, atol=1e-9)
        y = dict(zip(names, out(car, 0.0, tuple(x), tuple(u))))
        np.testing.assert_allclose(C @ x + D @ u, [y[n] for n in OUTPUTS], rtol=1e-12, atol=1e-9)
    with pytest.raises(ValueError, match="1 input"):
        transmissibility(A, B, C, D, [1.0])


# -- the LQR on ISO 2631-1 comfort (Wk-weighted acceleration) ----------------------------------
@pytest.mark.parametrize("w_defl, w_tyre, r_force", [(0.1, 0.0, 1e-2), (1.0, 1.0, 1e-3), (10.0, 0.0, 1e-2)])
def test_wk_lqr_matches_control_lqr_and_its_own_cost(passive, w_defl, w_tyre, r_force):
    from blocks.suspension_lqr import lqr_wk

    K, cost, rms, (A, B, Q, R, P, G) = lqr_wk(w_defl, w_tyre, r_force)
    Kc, Pc, _ = control.lqr(A, B, Q, R)
    np.testing.assert_allclose(K, Kc, rtol=1e-6, atol=1e-8 * np.max(np.abs(Kc)))
    np.testing.assert_allclose(P, Pc, rtol=1e-6, atol=1e-8 * np.max(np.abs(Pc)))
    # tr(G'PG) is the optimum's cost including the force penalty, evaluated by Lyapunov
    force_term = r_force * rms["rms_force"] ** 2 / passive["rms_tyre"] ** 2
    assert float((G.T @ P @ G)[0, 0]) == pytest.approx(cost + force_term, rel=1e-7)
    # never worse than passive in the same (Wk) cost: passive has J = 1 + w_defl + w_tyre, no force
    assert cost + force_term <= 1 + w_defl + w_tyre


def test_wk_lqr_beats_the_unweighted_lqr_front_in_a_w_at_equal_deflection():
    """The unweighted LQR is one of the feedbacks the Wk-LQR chooses from (its gains on the Wk
    filter states being 0), so at the Wk-LQR's deflection the unweighted front has a higher a_w."""
    from blocks.suspension_lqr import lqr_wk

    front = hrovat_front(np.logspace(-3, 3, 121))
    order = np.argsort(front["rms_defl"])
    for w_defl in (0.1, 1.0, 10.0):
        _, _, wk, _ = lqr_wk(w_defl, 0.0, 1e-4)
        aw_plain = np.interp(wk["rms_defl"], front["rms_defl"][order], front["rms_acc_wk"][order])
        assert wk["rms_acc_wk"] < aw_plain, (w_defl, wk, aw_plain)
