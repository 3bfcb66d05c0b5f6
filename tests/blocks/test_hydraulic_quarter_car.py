"""hydraulic_quarter_car: six states, the corrected pressure equation (paper, section 5.1;
paper-notes, hydraulic items).

References: the valve's first-order lag solved by hand, the linear quarter car (Ap = 0), an
analytic linearisation derived here from the equations (checked against a finite-difference
Jacobian of the block), and a dense grid of signs and magnitudes for the root term.
"""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from runner.api import simulate
from runner.testing import as_batch, der, make, namespace, out

MS, MUS, KS, CS, KUS = 285.0, 41.0, 17765.0, 535.0, 190125.0
ALPHA, BETA, GAMMA, TAU, KV, AP, PS = 4.515e13, 1.0, 1.545e9, 1 / 30, 4e-3, 3.35e-4, 10.3425e6
SCALE = np.array([1e-2, 1e-1, 1e-3, 1e-1, 1e6, 1e-3])  # typical magnitudes of X1..X6


def hand_jacobian(P0, x0, Ps=PS):
    """d f / d (X, zr, u) at X5 = P0, X6 = x0 (any X1..X4: the rest is linear)."""
    if x0 > 0:
        r = Ps - P0
        dv_dx, dv_dP = math.sqrt(r), -x0 / (2 * math.sqrt(r))
    elif x0 < 0:
        r = Ps + P0
        dv_dx, dv_dP = math.sqrt(r), x0 / (2 * math.sqrt(r))
    else:  # at x_sp = 0 both sides give sqrt(Ps - 0) when P0 = 0
        assert P0 == 0.0
        dv_dx, dv_dP = math.sqrt(Ps), 0.0
    A = np.zeros((6, 6))
    A[0, 1] = A[2, 3] = 1.0
    A[1, :] = [-KS / MS, -CS / MS, KS / MS, CS / MS, AP / MS, 0]
    A[3, :] = [KS / MUS, CS / MUS, -(KS + KUS) / MUS, -CS / MUS, -AP / MUS, 0]
    A[4, :] = [0, -ALPHA * AP, 0, ALPHA * AP, -BETA + GAMMA * dv_dP, GAMMA * dv_dx]
    A[5, 5] = -1 / TAU
    Bm = np.zeros((6, 2))
    Bm[3, 0] = KUS / MUS
    Bm[5, 1] = KV / TAU
    return A, Bm


def fd(f, z0, h):
    z0 = np.asarray(z0, float)
    cols = []
    for j in range(len(z0)):
        e = np.zeros_like(z0)
        e[j] = h[j]
        cols.append((np.asarray(f(z0 + e)) - np.asarray(f(z0 - e))) / (2 * h[j]))
    return np.array(cols).T


# -- equations at hand-computed points ------------------------------------------------------
def test_force_acts_up_on_the_body_and_down_on_the_wheel():
    car = make("hydraulic_quarter_car")
    dP = 2e6
    d = der(car, 0.0, (0, 0, 0, 0, dP, 0.0), (0.0, 0.0))
    assert d[1] == pytest.approx(AP * dP / MS, rel=1e-12)
    assert d[3] == pytest.approx(-AP * dP / MUS, rel=1e-12)
    assert d[4] == pytest.approx(-BETA * dP, rel=1e-12)  # closed valve: only the leakage
    y = dict(zip(car.output_names(), out(car, 0.0, (0, 0, 0, 0, dP, 0.0), (0.0, 0.0))))
    assert y["force"] == pytest.approx(AP * dP, rel=1e-12)
    assert y["dP"] == dP and y["x_sp"] == 0.0


def test_pressure_equation_at_a_hand_computed_point():
    car = make("hydraulic_quarter_car")
    x = (0.01, 0.2, -0.002, -0.1, 3e6, 1e-3)
    d = der(car, 0.0, x, (0.0, 0.5))
    want = -BETA * 3e6 - ALPHA * AP * (0.2 + 0.1) + GAMMA * 1e-3 * math.sqrt(PS - 3e6)
    assert d[4] == pytest.approx(want, rel=1e-12)
    x = (0.0, 0.0, 0.0, 0.0, 3e6, -1e-3)  # spool the other way: the root sees Ps + dP
    assert der(car, 0.0, x, (0.0, 0.0))[4] == pytest.approx(
        -BETA * 3e6 - GAMMA * 1e-3 * math.sqrt(PS + 3e6), rel=1e-12
    )
    x = (0.0, 0.0, 0.0, 0.0, 1.5 * PS, 1e-3)  # beyond the supply pressure the flow reverses
    assert der(car, 0.0, x, (0.0, 0.0))[4] == pytest.approx(
        -BETA * 1.5 * PS - GAMMA * 1e-3 * math.sqrt(0.5 * PS), rel=1e-12
    )


def test_spool_follows_a_step_as_a_first_order_lag_with_time_constant_tau():
    U, dt = 0.25, 1.0 / 1200.0  # tau = 40 dt
    res = simulate(
        {
            "name": "valve",
            "sim": {"t_end": 0.5, "dt": dt},
            "blocks": {
                "road": {"type": "constant"},
                "u": {"type": "step", "params": {"t0": 0.0, "after": U}},
                "car": {"type": "hydraulic_quarter_car"},
            },
            "connections": [{"from": "road.y", "to": "car.zr"}, {"from": "u.y", "to": "car.u"}],
        }
    )
    assert res.status == "ok"
    x_sp = res["car.x_sp"][:, 0]
    exact = KV * U * (1 - np.exp(-res.t / TAU))
    assert np.max(np.abs(x_sp - exact)) < 1e-8 * KV * U  # RK4 at dt = tau / 40
    k = int(round(TAU / dt))
    assert x_sp[k] / (KV * U) == pytest.approx(1 - math.exp(-1), rel=1e-7)
    # and the equation itself, for any other state
    car = make("hydraulic_quarter_car", tau=0.05, Kv=2e-3)
    for x6, u in [(0.0, 1.0), (3e-3, -2.0), (-1e-3, 0.0)]:
        d = der(car, 0.0, (0.01, -0.3, 0.002, 0.4, 5e6, x6), (0.01, u))
        assert d[5] == pytest.approx((-x6 + 2e-3 * u) / 0.05, rel=1e-13)


def test_without_piston_area_it_is_the_passive_car():
    hyd = make("hydraulic_quarter_car", Ap=0.0)
    lin = make("quarter_car")
    rng = np.random.default_rng(5)
    for _ in range(20):
        x = tuple(rng.normal(0, 0.05, 4))
        xh = x + (float(rng.normal(0, 3e6)), float(rng.normal(0, 1e-3)))
        zr, u = float(rng.normal(0, 0.02)), float(rng.normal(0, 2.0))
        assert der(hyd, 0.0, xh, (zr, u))[:4] == pytest.approx(der(lin, 0.0, x, (zr, 0.0)), rel=1e-14)
        yh, yl = out(hyd, 0.0, xh, (zr, u)), out(lin, 0.0, x, (zr, 0.0))
        assert yh[:9] == pytest.approx(yl, rel=1e-14) and yh[11] == 0.0
    # whole runs on a bump, the valve driven hard: identical motion
    blocks = {
        "road": {"type": "bump_road", "params": {"bumps": [0.5]}},
        "u": {"type": "sine", "params": {"amplitude": 2.0, "frequency_hz": 3.0}},
        "zero": {"type": "constant"},
        "hyd": {"type": "hydraulic_quarter_car", "params": {"Ap": 0.0}},
        "lin": {"type": "quarter_car"},
    }
    conns = [
        {"from": "road.zr", "to": "hyd.zr"},
        {"from": "road.zr", "to": "lin.zr"},
        {"from": "u.y", "to": "hyd.u"},
        {"from": "zero.y", "to": "lin.u"},
    ]
    res = simulate({"name": "ap0", "sim": {"t_end": 2.0, "dt": 1e-3}, "blocks": blocks, "connections": conns})
    for name in ("zs", "zus", "zs_ddot", "deflection", "tire_force"):
        np.testing.assert_allclose(res[f"hyd.{name}"], res[f"lin.{name}"], rtol=1e-12, atol=1e-15)
    assert np.max(np.abs(res["lin.zs"])) > 0.05  # the bump did move the car


# -- linearisation --------------------------------------------------------------------------
@pytest.mark.parametrize("P0,x0", [(0.0, 0.0), (2e6, 1e-3), (-4e6, 2e-4), (3e6, -5e-4), (-1e6, -2e-3)])
def test_small_signal_linearisation_matches_a_finite_difference_jacobian(P0, x0):
    car = make("hydraulic_quarter_car")
    p = namespace(car)
    z0 = np.array([0.01, -0.05, 0.002, 0.1, P0, x0, 0.003, 0.4])  # six states, zr, u

    def f(z):
        return car.derivatives(0.0, tuple(map(float, z[:6])), (float(z[6]), float(z[7])), p)

    h = np.r_[SCALE * 1e-4, 1e-6, 1e-4]
    if x0 != 0.0:
        h[5] = min(h[5], abs(x0) / 10)  # stay on one side of the spool's sign switch
    J = fd(f, z0, h)
    A, Bm = hand_jacobian(P0, x0)
    S = np.r_[SCALE, 1e-2, 1.0]
    Js = J / SCALE[:, None] * S[None, :]  # scaled: every entry in comparable units
    Hs = np.hstack([A, Bm]) / SCALE[:, None] * S[None, :]
    np.testing.assert_allclose(Js, Hs, rtol=1e-6, atol=1e-9 * np.abs(Hs).max())


def test_linearised_rest_is_stable():
    A, _ = hand_jacobian(0.0, 0.0)
    car = make("hydraulic_quarter_car")
    p = namespace(car)
    J = fd(lambda x: car.derivatives(0.0, tuple(map(float, x)), (0.0, 0.0), p), np.zeros(6), SCALE * 1e-4)
    ev = np.linalg.eigvals(J)
    assert np.all(ev.real < 0)
    np.testing.assert_allclose(np.sort_complex(ev), np.sort_complex(np.linalg.eigvals(A)), rtol=1e-6)


# -- the root term --------------------------------------------------------------------------
def dense_grid():
    x6 = np.array([-1e-2, -1e-5, -1e-12, -0.0, 0.0, 1e-12, 1e-5, 1e-2])
    x5 = np.r_[
        np.linspace(-3 * PS, 3 * PS, 601),
        [PS, -PS, PS * (1 + 1e-12), PS * (1 - 1e-12), -PS * (1 + 1e-12), 1e12, -1e12],
    ]
    return np.array([(a, b) for a in x5 for b in x6])


def test_root_term_never_nan_on_a_dense_grid_of_signs():
    car = make("hydraulic_quarter_car")
    g = dense_grid()
    n = len(g)
    x = (np.full(n, 0.01), np.full(n, 0.1), np.zeros(n), np.full(n, -0.2), g[:, 0], g[:, 1])
    db = der(car, 0.0, x, (np.zeros(n), np.ones(n)))
    assert all(np.all(np.isfinite(v)) for v in db)
    # the floats path at the same points agrees (and raises nothing)
    for k in range(0, len(g), 37):
        df = der(car, 0.0, tuple(float(v[k]) for v in x), (0.0, 1.0))
        assert all(math.isfinite(v) for v in df)
        assert df == pytest.approx(tuple(v[k] for v in db), rel=1e-14, abs=0)


@settings(max_examples=300, deadline=None)
@given(dP=st.floats(-1e9, 1e9), x_sp=st.floats(-0.05, 0.05), Ps=st.floats(1e3, 1e8), u=st.floats(-100, 100))
def test_root_term_never_nan_for_any_sign(dP, x_sp, Ps, u):
    car = make("hydraulic_quarter_car", Ps=Ps)
    d = der(car, 0.0, (0.0, 0.1, 0.0, -0.1, dP, x_sp), (0.0, u))
    assert all(math.isfinite(v) for v in d)
    r = Ps - math.copysign(1.0, x_sp) * dP if x_sp != 0 else Ps
    v = math.copysign(math.sqrt(abs(r)), r)
    assert d[4] == pytest.approx(-BETA * dP - ALPHA * AP * 0.2 + GAMMA * x_sp * v, rel=1e-9, abs=1e-6)


# -- declarations ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    "bad",
    [
        dict(tau=0.0),
        dict(Kv=0.0),
        dict(Ap=-1e-4),
        dict(Ps=0.0),
        dict(alpha_h=-1.0),
        dict(gamma_h=0.0),
        dict(beta_h=-1.0),
        dict(ms=0.0),
        dict(Cus=10.0),
        dict(Pr=1e5),
    ],
)
def test_bad_parameters_rejected(bad):
    with pytest.raises(ValidationError):
        make("hydraulic_quarter_car", **bad)


def test_supply_pressure_presets():
    assert make("hydraulic_quarter_car").params.Ps == pytest.approx(10.3425e6)  # tuned default
    paper = make("hydraulic_quarter_car", Ps=10e5)  # the paper's 10 bar
    assert paper.params.Ap * paper.params.Ps == pytest.approx(335.0)


@pytest.mark.parametrize("kw", [dict(), dict(Cus=100.0, zr_dot_input=True)])
def test_declared_feedthrough_holds_numerically(kw):
    car = make("hydraulic_quarter_car", **kw)
    rng = np.random.default_rng(2)
    names = car.input_names()
    assert car.feedthrough_of("zs_ddot") == frozenset() and "u" not in car.feedthrough_of("zus_ddot")
    for _ in range(5):
        x = tuple(rng.normal(0, SCALE))
        u = tuple(rng.normal(0, [0.02, 1.0, 0.3][: len(names)]))
        y0 = out(car, 0.0, x, u)
        for i, name in enumerate(names):
            up = list(u)
            up[i] += 0.37
            y1 = out(car, 0.0, x, tuple(up))
            for o, a, b in zip(car.output_names(), y0, y1):
                if name in car.feedthrough_of(o):
                    assert a != b, f"{o} is declared to read {name} but does not"
                else:
                    assert a == b, f"{o} reads {name} but does not declare it"


def test_floats_and_batch_arrays_agree():
    car = make("hydraulic_quarter_car")
    rng = np.random.default_rng(4)
    B = 8
    X = rng.normal(0, SCALE, (B, 6))
    X[:, 4] *= 8  # some beyond Ps
    U = np.column_stack([rng.normal(0, 0.02, B), rng.normal(0, 2, B)])
    yb, db = out(car, 0.0, tuple(X.T), tuple(U.T)), der(car, 0.0, tuple(X.T), tuple(U.T))
    for k in range(B):
        xf, uf = tuple(map(float, X[k])), tuple(map(float, U[k]))
        yf, df = out(car, 0.0, xf, uf), der(car, 0.0, xf, uf)
        assert all(type(v) is float for v in yf + df)
        np.testing.assert_allclose([a[k] for a in yb], yf, rtol=1e-14, atol=0)
        np.testing.assert_allclose([a[k] for a in db], df, rtol=1e-14, atol=0)
    yr = out(car, 0.0, as_batch((0.0,) * 4 + (1e6, 0.0), 3), as_batch((0.0, 0.0), 3))
    assert np.all(np.array(yr)[:, 0] == out(car, 0.0, (0.0,) * 4 + (1e6, 0.0), (0.0, 0.0)))
