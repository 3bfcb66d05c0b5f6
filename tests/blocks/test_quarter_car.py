"""quarter_car: the linear active quarter car (paper, section 1).

References are independent of the block's code: the state-space matrices are written here from
the paper's two equations, the Jacobian is taken from the block's derivatives by finite
differences, equilibria are solved by hand, and the random-road RMS comes from the Lyapunov
equation of road filter + car.
"""

import math

import numpy as np
import pytest
import scipy.linalg as sl
import scipy.signal as ss
from pydantic import ValidationError

from runner.api import simulate
from runner.testing import as_batch, der, make, namespace, out

MS, MUS, KS, CS, KUS = 285.0, 41.0, 17765.0, 535.0, 190125.0
OUT_NAMES = (
    "zs",
    "zs_dot",
    "zus",
    "zus_dot",
    "zs_ddot",
    "zus_ddot",
    "deflection",
    "deflection_rate",
    "tire_force",
)


def paper_matrices(ms=MS, mus=MUS, Ks=KS, Cs=CS, Kus=KUS):
    """x = (zs, zs', zus, zus'), inputs (zr, u), from the paper's equations by hand."""
    A = np.array(
        [
            [0, 1, 0, 0],
            [-Ks / ms, -Cs / ms, Ks / ms, Cs / ms],
            [0, 0, 0, 1],
            [Ks / mus, Cs / mus, -(Ks + Kus) / mus, -Cs / mus],
        ]
    )
    B = np.array([[0, 0], [0, 1 / ms], [0, 0], [Kus / mus, -1 / mus]])
    return A, B


def fd_jacobian(f, x0, h):
    x0 = np.asarray(x0, float)
    J = np.zeros((len(f(x0)), len(x0)))
    for j in range(len(x0)):
        e = np.zeros_like(x0)
        e[j] = h[j]
        J[:, j] = (np.asarray(f(x0 + e)) - np.asarray(f(x0 - e))) / (2 * h[j])
    return J


# -- a hand-computed point ------------------------------------------------------------------
def test_derivatives_and_outputs_at_a_hand_computed_point():
    car = make("quarter_car")
    x = (0.02, -0.1, 0.005, 0.3)
    zr, u = 0.01, 150.0
    fs = KS * (0.02 - 0.005) + CS * (-0.1 - 0.3)  # 266.475 - 214 = 52.475 N
    zs_dd = (-fs + u) / MS
    zus_dd = (fs - KUS * (0.005 - 0.01) - u) / MUS
    d = der(car, 0.0, x, (zr, u))
    assert d == pytest.approx((-0.1, zs_dd, 0.3, zus_dd), rel=1e-12)
    y = dict(zip(OUT_NAMES, out(car, 0.0, x, (zr, u))))
    assert y["zs_ddot"] == pytest.approx(zs_dd, rel=1e-12)
    assert y["zus_ddot"] == pytest.approx(zus_dd, rel=1e-12)
    assert y["deflection"] == pytest.approx(0.015, rel=1e-12)
    assert y["deflection_rate"] == pytest.approx(-0.4, rel=1e-12)
    assert y["tire_force"] == pytest.approx(KUS * (0.005 - 0.01), rel=1e-12)
    assert (y["zs"], y["zs_dot"], y["zus"], y["zus_dot"]) == x


def test_tyre_damping_uses_the_extra_input():
    car = make("quarter_car", Cus=300.0, zr_dot_input=True)
    assert [q.name for q in car.inputs] == ["zr", "u", "zr_dot"]
    x = (0.0, 0.0, 0.01, 0.2)
    d = der(car, 0.0, x, (0.0, 0.0, 0.5))
    want = (KS * (0 - 0.01) + CS * (0 - 0.2) - KUS * 0.01 - 300.0 * (0.2 - 0.5)) / MUS
    assert d[3] == pytest.approx(want, rel=1e-12)
    y = dict(zip(OUT_NAMES, out(car, 0.0, x, (0.0, 0.0, 0.5))))
    assert y["tire_force"] == pytest.approx(KUS * 0.01 + 300.0 * (0.2 - 0.5), rel=1e-12)


# -- declarations ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    "bad",
    [
        dict(ms=0.0),
        dict(mus=-1.0),
        dict(Ks=0.0),
        dict(Cs=-1.0),
        dict(Kus=0.0),
        dict(Cus=-5.0),
        dict(Cus=100.0),
        dict(mass=1.0),
        dict(ms="heavy"),
    ],
)
def test_bad_parameters_rejected(bad):
    with pytest.raises(ValidationError):
        make("quarter_car", **bad)


@pytest.mark.parametrize("kw", [dict(), dict(Cus=200.0, zr_dot_input=True)])
def test_declared_feedthrough_holds_numerically(kw):
    car = make("quarter_car", **kw)
    rng = np.random.default_rng(0)
    names = car.input_names()
    for _ in range(5):
        x = tuple(rng.normal(0, 0.05, 4))
        u = tuple(rng.normal(0, [0.05, 300.0, 0.5][: len(names)]))
        y0 = out(car, 0.0, x, u)
        for i, name in enumerate(names):
            up = list(u)
            up[i] += 0.37 if name != "u" else 123.0
            y1 = out(car, 0.0, x, tuple(up))
            for o, a, b in zip(car.output_names(), y0, y1):
                if name in car.feedthrough_of(o):
                    assert a != b, f"{o} is declared to read {name} but does not"
                else:
                    assert a == b, f"{o} reads {name} but does not declare it"
    # what physics says, stated once more
    assert car.feedthrough_of("zs_ddot") == {"u"}
    assert car.feedthrough_of("zs") == car.feedthrough_of("deflection") == frozenset()


def test_floats_and_batch_arrays_agree():
    car = make("quarter_car")
    rng = np.random.default_rng(1)
    B = 7
    xs = rng.normal(0, 0.05, (B, 4))
    us = np.column_stack([rng.normal(0, 0.02, B), rng.normal(0, 500, B)])
    yb = out(car, 0.0, tuple(xs.T), tuple(us.T))
    db = der(car, 0.0, tuple(xs.T), tuple(us.T))
    for k in range(B):
        yf = out(car, 0.0, tuple(map(float, xs[k])), tuple(map(float, us[k])))
        df = der(car, 0.0, tuple(map(float, xs[k])), tuple(map(float, us[k])))
        assert all(type(v) is float for v in yf + df)
        np.testing.assert_allclose([a[k] for a in yb], yf, rtol=1e-14, atol=0)
        np.testing.assert_allclose([a[k] for a in db], df, rtol=1e-14, atol=0)
    # as_batch: the same scenario repeated
    xb, ub = as_batch((0.01, 0.0, 0.0, 0.0), B), as_batch((0.0, 10.0), B)
    np.testing.assert_array_equal(
        np.array(out(car, 0.0, xb, ub))[:, 0], out(car, 0.0, (0.01, 0.0, 0.0, 0.0), (0.0, 10.0))
    )


# -- modes and equilibria -------------------------------------------------------------------
def test_natural_frequencies_from_a_finite_difference_jacobian():
    car = make("quarter_car")
    p = namespace(car)
    J = fd_jacobian(lambda x: car.derivatives(0.0, tuple(x), (0.0, 0.0), p), np.zeros(4), [1e-4] * 4)
    A, _ = paper_matrices()
    np.testing.assert_allclose(J, A, rtol=1e-8, atol=1e-8)
    wn = np.sort(np.abs(np.linalg.eigvals(J))[::2]) / (2 * math.pi)
    # classical two-mass estimates: body on Ks in series with Kus, wheel on Ks + Kus
    f_body = math.sqrt(KS * KUS / (KS + KUS) / MS) / (2 * math.pi)  # 1.20 Hz
    f_hop = math.sqrt((KS + KUS) / MUS) / (2 * math.pi)  # 11.33 Hz
    assert wn[0] == pytest.approx(f_body, rel=0.01)
    assert wn[1] == pytest.approx(f_hop, rel=0.01)
    assert wn[1] == pytest.approx(11.3, abs=0.05)
    # the body on its spring alone (rigid tyre) is the often-quoted 1.26 Hz
    assert math.sqrt(KS / MS) / (2 * math.pi) == pytest.approx(1.26, abs=0.005)
    assert wn[0] == pytest.approx(1.26, rel=0.05)


@pytest.mark.parametrize("F", [500.0, -2000.0])
def test_static_equilibrium_under_a_constant_actuator_force(F):
    """u acts between body and wheel: the body rises F / Ks, the wheel stays (tyre unloaded)."""
    car = make("quarter_car")
    xe = (F / KS, 0.0, 0.0, 0.0)
    assert der(car, 0.0, xe, (0.0, F)) == pytest.approx((0.0,) * 4, abs=1e-12)
    res = simulate(
        {
            "name": "static",
            "sim": {"t_end": 20.0, "dt": 2e-3},
            "blocks": {
                "road": {"type": "constant", "params": {"value": 0.0}},
                "f": {"type": "step", "params": {"t0": 0.0, "after": F}},
                "car": {"type": "quarter_car"},
            },
            "connections": [{"from": "road.y", "to": "car.zr"}, {"from": "f.y", "to": "car.u"}],
        }
    )
    assert res.status == "ok"
    assert res["car.zs"][-1, 0] == pytest.approx(F / KS, rel=1e-4)
    assert res["car.zus"][-1, 0] == pytest.approx(0.0, abs=1e-6 * abs(F / KS))
    assert res["car.deflection"][-1, 0] == pytest.approx(F / KS, rel=1e-4)


def test_static_equilibrium_under_a_body_load_and_a_road_offset():
    """A load W on the body (the weight, say) sinks it W/Ks + W/Kus; a road offset lifts both."""
    car = make("quarter_car")
    p = namespace(car)
    W, h = -285.0 * 9.81, 0.03
    # an external load on the body only is u = W on the body and W on the wheel's reaction:
    # write it with the block's accelerations plus W/ms on the body (hand superposition)
    xe = (h + W / KS + W / KUS, 0.0, h + W / KUS, 0.0)
    d = car.derivatives(0.0, xe, (h, 0.0), p)
    assert d[1] + W / MS == pytest.approx(0.0, abs=1e-12)
    assert d[3] == pytest.approx(0.0, abs=1e-9)
    assert car.output(0.0, xe, (h, 0.0), p)[8] == pytest.approx(W, rel=1e-12)  # tyre carries W


# -- against scipy.signal.lsim --------------------------------------------------------------
def test_matches_lsim_of_the_paper_state_space_on_a_random_input():
    rng = np.random.default_rng(42)
    n = 4
    fz, fu = rng.uniform(0.3, 15, n), rng.uniform(0.3, 15, n)
    az, au = rng.uniform(0.002, 0.01, n), rng.uniform(50, 300, n)
    pz, pu = rng.uniform(0, 2 * math.pi, n), rng.uniform(0, 2 * math.pi, n)
    blocks = {
        "car": {"type": "quarter_car"},
        "zr": {"type": "sum", "params": {"signs": "+" * n}},
        "u": {"type": "sum", "params": {"signs": "+" * n}},
    }
    conns = [{"from": "zr.y", "to": "car.zr"}, {"from": "u.y", "to": "car.u"}]
    for i in range(n):
        blocks[f"sz{i}"] = {
            "type": "sine",
            "params": {"amplitude": float(az[i]), "frequency_hz": float(fz[i]), "phase": float(pz[i])},
        }
        blocks[f"su{i}"] = {
            "type": "sine",
            "params": {"amplitude": float(au[i]), "frequency_hz": float(fu[i]), "phase": float(pu[i])},
        }
        conns += [{"from": f"sz{i}.y", "to": f"zr.u{i + 1}"}, {"from": f"su{i}.y", "to": f"u.u{i + 1}"}]
    T, dt = 5.0, 1e-3
    res = simulate(
        {
            "name": "lsim",
            "sim": {"t_end": T, "dt": dt, "solver": "rk4"},
            "blocks": blocks,
            "connections": conns,
        }
    )
    assert res.status == "ok"
    # the reference on a 10x finer grid (lsim interpolates the input linearly)
    tf = np.linspace(0, T, int(round(T / dt)) * 10 + 1)
    zr = sum(a * np.sin(2 * math.pi * f * tf + ph) for a, f, ph in zip(az, fz, pz))
    u = sum(a * np.sin(2 * math.pi * f * tf + ph) for a, f, ph in zip(au, fu, pu))
    A, Bm = paper_matrices()
    C = np.vstack([np.eye(4), A[1], A[3], [1, 0, -1, 0], [0, 1, 0, -1], [0, 0, KUS, 0]])
    D = np.vstack([np.zeros((4, 2)), Bm[1], Bm[3], [0, 0], [0, 0], [-KUS, 0]])
    _, y, _ = ss.lsim((A, Bm, C, D), np.column_stack([zr, u]), tf)
    y = y[::10]
    for j, name in enumerate(OUT_NAMES):
        got = res[f"car.{name}"][:, 0]
        scale = np.max(np.abs(y[:, j]))
        assert np.max(np.abs(got - y[:, j])) < 1e-5 * scale, name


# -- random road: stationary RMS against the Lyapunov equation --------------------------------
def lyapunov_rms(Gq, v=15.0, n0=0.1, n00=0.011, intensity=0.5):
    """Stationary RMS of body acceleration and deflection, road filter + passive car."""
    a = 2 * math.pi * n00 * v
    b = 2 * math.pi * n0 * math.sqrt(Gq * v * intensity)
    Ac, Bc = paper_matrices()
    A = np.zeros((5, 5))
    A[0, 0] = -a
    A[1:, 1:] = Ac
    A[1:, 0] = Bc[:, 0]  # zr = q
    G = np.zeros((5, 1))
    G[0, 0] = b
    P = sl.solve_continuous_lyapunov(A, -G @ G.T)
    c_acc = A[2]  # zs'' row: reads the state only
    c_def = np.array([0, 1, 0, -1, 0])
    return math.sqrt(c_acc @ P @ c_acc), math.sqrt(c_def @ P @ c_def)


def test_passive_car_on_the_iso_road_matches_the_lyapunov_rms():
    B, T, dt, skip = 128, 30.0, 1e-3, 5.0
    res = simulate(
        {
            "name": "passive_iso",
            "sim": {"t_end": T, "dt": dt, "seed": 7},
            "blocks": {
                "road": {"type": "iso8608_road", "params": {"road_class": "C"}},
                "u0": {"type": "constant", "params": {"value": 0.0}},
                "car": {"type": "quarter_car"},
            },
            "connections": [{"from": "road.zr", "to": "car.zr"}, {"from": "u0.y", "to": "car.u"}],
            "log": ["car.zs_ddot", "car.deflection"],
            "sweep": {"params": {"sim.seed": list(range(100, 100 + B))}},
        }
    )
    assert res.status == "ok"
    k = int(skip / dt)
    acc, dfl = res["car.zs_ddot"][k:], res["car.deflection"][k:]
    assert acc.shape[1] == B
    rms_acc, rms_def = lyapunov_rms(256e-6)
    assert np.sqrt(np.mean(acc**2)) == pytest.approx(rms_acc, rel=0.03)
    assert np.sqrt(np.mean(dfl**2)) == pytest.approx(rms_def, rel=0.03)
