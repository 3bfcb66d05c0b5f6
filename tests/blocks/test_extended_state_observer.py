"""extended_state_observer: hand-computed derivatives, closed-loop estimation of f, the printed sign."""

import math

import numpy as np
import pytest
from pydantic import ValidationError

from runner.api import simulate
from runner.testing import as_batch, der, make, namespace, out

B0 = 0.0279


def closed_loop(eso, f, T, dt=1e-3, w_c=5.0, b0=B0, y0=0.0, blowup=1e6):
    """RK4 over y'' = b0 u + f(t) closed by u = (u0 - z3) / b0, u0 = -kp z1 - kd z2 (linear PD).

    The controller is the nlsef (gamma = 1) and disturbance_rejection blocks; the plant is written
    here. Returns t, y, z (T x 3) at t_k = k dt, stopping early if |z| exceeds ``blowup``.
    """
    nl = make("nlsef", kp=w_c**2, kd=2 * w_c, gamma1=1.0, gamma2=1.0)
    drs = make("disturbance_rejection", b0=b0)
    pe, pn, pd = namespace(eso), namespace(nl), namespace(drs)

    def rhs(t, s):
        y, yd, z1, z2, z3 = s
        (u0,) = nl.output(t, (), (0.0, 0.0, z1, z2), pn)
        (u,) = drs.output(t, (), (u0, z3), pd)
        dz = eso.derivatives(t, (z1, z2, z3), (y, u), pe)
        return (yd, b0 * u + f(t)) + tuple(dz)

    n = int(round(T / dt))
    s = (y0, 0.0, 0.0, 0.0, 0.0)
    ts, ys, zs = [], [], []
    for k in range(n + 1):
        t = k * dt
        ts.append(t), ys.append(s[0]), zs.append(s[2:])
        if not all(abs(v) < blowup for v in s):
            break
        k1 = rhs(t, s)
        k2 = rhs(t + dt / 2, tuple(a + dt / 2 * b for a, b in zip(s, k1)))
        k3 = rhs(t + dt / 2, tuple(a + dt / 2 * b for a, b in zip(s, k2)))
        k4 = rhs(t + dt, tuple(a + dt * b for a, b in zip(s, k3)))
        s = tuple(a + dt / 6 * (b + 2 * c + 2 * d + e) for a, b, c, d, e in zip(s, k1, k2, k3, k4))
    return np.array(ts), np.array(ys), np.array(zs)


def test_linear_form_lag_matches_observer_transfer_function():
    wo = 20.0
    eso = make("extended_state_observer", form="linear", w=wo, b0=B0)
    t, y, z = closed_loop(eso, lambda t: 1.0 + math.sin(t), T=2.0 + 4 * math.pi)
    # with the exact b0 the linear ESO's z3 is f filtered by (wo / (s + wo))^3
    H = (wo / (1j + wo)) ** 3
    assert abs(1 - H) == pytest.approx(0.1495, abs=5e-4)
    m = t >= 2.0
    err = z[m, 2] - (1.0 + np.sin(t[m]))
    assert np.max(np.abs(err)) == pytest.approx(abs(1 - H), rel=0.10)
    # sharper: the steady-state error phasor (sin, cos coefficients) is that of H(j) - 1
    A = np.column_stack([np.sin(t[m]), np.cos(t[m]), np.ones(m.sum())])
    a, b, c = np.linalg.lstsq(A, err, rcond=None)[0]
    assert abs(complex(a, b) - (H - 1)) < 0.01 * abs(1 - H)
    assert abs(c) < 1e-6  # no error on the constant part of f
    assert np.max(np.abs(y[m])) < 0.1  # the loop is closed and stable


def test_nonlinear_form_tracks_constant_disturbance():
    eso = make("extended_state_observer")  # Han's form, w = 2, delta = 0.01, b0 = 0.0279
    # inside fal's linear zone the error polynomial is s^3 + beta1 s^2 + beta2 delta^-1/2 s
    # + beta3 delta^-3/4: its slowest poles decay as exp(-1.9 t), so allow 6 s
    poles = np.roots([1.0, 60.0, 60.0 / 0.01**0.5, 680.0 / 0.01**0.75])
    assert np.all(poles.real < -1.5)
    t, y, z = closed_loop(eso, lambda t: 1.0, T=8.0, y0=0.05)
    m = t >= 6.0
    assert np.max(np.abs(z[m, 2] - 1.0)) < 1e-3
    assert np.max(np.abs(z[m, 0] - y[m])) < 1e-4
    assert np.max(np.abs(z[:, 2] - 1.0)) > 0.5  # it did start far away (z3(0) = 0)


@pytest.mark.parametrize("form", ["nonlinear", "linear"])
def test_printed_sign_diverges(form):
    kw = {"form": form, "w": 2.0 if form == "nonlinear" else 20.0}
    good = make("extended_state_observer", **kw)
    bad = make("extended_state_observer", sign="printed", **kw)
    t, _, z = closed_loop(good, lambda t: 1.0 + math.sin(t), T=3.0)
    assert np.all(np.isfinite(z)) and np.max(np.abs(z)) < 10.0
    t, _, z = closed_loop(bad, lambda t: 1.0 + math.sin(t), T=3.0)
    assert np.max(np.abs(z[-1])) >= 1e6 and t[-1] < 3.0  # blew up before the end


def test_hand_computed_derivatives():
    # e = z1 - y = 0.05 (outside delta = 0.01): fal(e, 1/2) = sqrt(0.05), fal(e, 1/4) = 0.05**0.25
    b = make("extended_state_observer", w=2.0, b0=0.5, delta=0.01)
    b1, b2, b3 = 60.0, 60.0, 680.0  # 30 w, 15 w^2, 85 w^3
    x, u = (0.15, 0.2, 0.3), (0.1, 2.0)
    assert der(b, 0.0, x, u) == pytest.approx(
        (0.2 - b1 * 0.05, 0.3 - b2 * 0.22360679774997896 + 0.5 * 2.0, -b3 * 0.47287080450158792)
    )
    # e = -0.004 (inside the zone): fal(e, a) = e / 0.01**(1 - a)
    x = (0.096, 0.2, 0.3)
    d = der(b, 0.0, x, u)
    assert d == pytest.approx((0.2 + b1 * 0.004, 0.3 + b2 * 0.04 + 1.0, b3 * 0.12649110640673517))
    assert out(b, 0.0, x, u) == pytest.approx((0.096, 0.2, 0.3, d[2]))
    # delta = 0: the paper's pure powers, even inside the old zone
    b = make("extended_state_observer", w=2.0, b0=0.5, delta=0.0)
    assert der(b, 0.0, x, u)[2] == pytest.approx(b3 * 0.004**0.25)
    # linear form: Gao's gains 3 wo, 3 wo^2, wo^3
    b = make("extended_state_observer", form="linear", w=10.0, b0=0.5)
    assert der(b, 0.0, x, u) == pytest.approx((0.2 + 30 * 0.004, 0.3 + 300 * 0.004 + 1.0, 1000 * 0.004))
    # printed sign: +beta_i
    b = make("extended_state_observer", form="linear", w=10.0, b0=0.5, sign="printed")
    assert der(b, 0.0, x, u) == pytest.approx((0.2 - 30 * 0.004, 0.3 - 300 * 0.004 + 1.0, -1000 * 0.004))
    # gains given directly override w
    b = make("extended_state_observer", beta1=1.0, beta2=2.0, beta3=3.0, b0=1.0, delta=0.0)
    assert der(b, 0.0, (1.0, 0.0, 0.0), (0.0, 0.0)) == pytest.approx((-1.0, -2.0, -3.0))


def test_fal_is_continuous_at_delta():
    b = make("extended_state_observer", delta=0.01)
    for y in (0.01, -0.01):
        lo = der(b, 0.0, (0.0, 0.0, 0.0), (y * (1 - 1e-9), 0.0))
        hi = der(b, 0.0, (0.0, 0.0, 0.0), (y * (1 + 1e-9), 0.0))
        assert lo == pytest.approx(hi, rel=1e-7)


def test_feedthrough_only_z3_dot_reads_y():
    b = make("extended_state_observer")
    assert b.feedthrough_of("z3_dot") == frozenset({"y"})
    x, u = (0.01, -0.2, 0.4), (0.02, 3.0)
    base = out(b, 0.0, x, u)
    for k in range(2):
        pert = list(u)
        pert[k] += 0.37
        y = out(b, 0.0, x, pert)
        for j, name in enumerate(b.output_names()):
            if b.input_names()[k] in b.feedthrough_of(name):
                assert y[j] != base[j]
            else:
                assert y[j] == base[j]


@pytest.mark.parametrize("form", ["nonlinear", "linear"])
def test_floats_and_batch_agree(form):
    b = make("extended_state_observer", form=form)
    rng = np.random.default_rng(1)
    x = tuple(rng.normal(size=6) * s for s in (0.05, 0.2, 1.0))
    y, uc = rng.normal(size=6) * 0.05, rng.normal(size=6) * 10
    y[0] = x[0][0] + 0.003  # one point inside the linear zone
    db, ob = der(b, 0.0, x, (y, uc)), out(b, 0.0, x, (y, uc))
    for i in range(6):
        xi, ui = tuple(float(v[i]) for v in x), (float(y[i]), float(uc[i]))
        df, of = der(b, 0.0, xi, ui), out(b, 0.0, xi, ui)
        assert all(type(v) is float for v in df + of)
        assert np.allclose([v[i] for v in db], df, rtol=1e-13, atol=0)
        assert np.allclose([v[i] for v in ob], of, rtol=1e-13, atol=0)
    # parameters varied across a batch arrive as (B,) arrays in the namespace
    p = namespace(b)
    b0s = np.array([0.01, 0.02, 0.03])
    pb = type(p)(**{**vars(p), "b0": b0s})
    xb, ub = as_batch((0.01, 0.0, 0.1), 3), as_batch((0.0, 5.0), 3)
    dz2 = b.derivatives(0.0, xb, ub, pb)[1]
    for i in range(3):
        pf = type(p)(**{**vars(p), "b0": float(b0s[i])})
        assert dz2[i] == pytest.approx(b.derivatives(0.0, (0.01, 0.0, 0.1), (0.0, 5.0), pf)[1], rel=1e-14)


@pytest.mark.parametrize(
    "bad",
    [
        {"w": 0.0},
        {"w": -2.0},
        {"b0": 0.0},
        {"delta": -0.01},
        {"beta1": 0.0},
        {"form": "quadratic"},
        {"sign": "minus"},
        {"alpha1": 1.0},
    ],
)
def test_bad_parameters_rejected(bad):
    with pytest.raises(ValidationError):
        make("extended_state_observer", **bad)


def adrc_diagram(eso_params, t_end, f_offset=1.0, f_amp=1.0, w_c=5.0, b0=B0):
    """The full ADRC chain in a diagram around y'' = b0 u + f, f = f_offset + f_amp sin t.

    Plant from generic blocks (gain, sum, two integrators); controller td -> nlsef (gamma = 1, a PD
    law) -> disturbance_rejection, with the ESO closing the loop.
    """
    return {
        "name": "adrc_double_integrator",
        "sim": {"t_end": t_end, "dt": 1e-3, "solver": "rk4"},
        "blocks": {
            "f": {
                "type": "sine",
                "params": {"amplitude": f_amp, "frequency_hz": 1 / (2 * math.pi), "offset": f_offset},
            },
            "bu": {"type": "gain", "params": {"k": b0}},
            "acc": {"type": "sum", "params": {"signs": "++"}},
            "vel": {"type": "integrator"},
            "y": {"type": "integrator"},
            "ref": {"type": "constant", "params": {"value": 0.0}},
            "td": {"type": "tracking_differentiator"},
            "eso": {"type": "extended_state_observer", "params": eso_params},
            "nlsef": {"type": "nlsef", "params": {"kp": w_c**2, "kd": 2 * w_c, "gamma1": 1.0, "gamma2": 1.0}},
            "drs": {"type": "disturbance_rejection", "params": {"b0": b0}},
        },
        "connections": [
            {"from": "drs.u", "to": "bu.u"},
            {"from": "bu.y", "to": "acc.u1"},
            {"from": "f.y", "to": "acc.u2"},
            {"from": "acc.y", "to": "vel.u"},
            {"from": "vel.y", "to": "y.u"},
            {"from": "ref.y", "to": "td.v0"},
            {"from": "td.v1", "to": "nlsef.v1"},
            {"from": "td.v2", "to": "nlsef.v2"},
            {"from": "y.y", "to": "eso.y"},
            {"from": "drs.u", "to": "eso.u"},
            {"from": "eso.z1", "to": "nlsef.z1"},
            {"from": "eso.z2", "to": "nlsef.z2"},
            {"from": "nlsef.u0", "to": "drs.u0"},
            {"from": "eso.z3", "to": "drs.z3"},
        ],
    }


def test_in_a_diagram_linear_lag_and_printed_sign():
    wo = 20.0
    res = simulate(adrc_diagram({"form": "linear", "w": wo, "b0": B0}, t_end=2.0 + 2 * math.pi))
    assert res.ok, res.message
    t, z3, f = res.t, res["eso.z3"][:, 0], res["f.y"][:, 0]
    m = t >= 2.0
    H = (wo / (1j + wo)) ** 3
    assert np.max(np.abs(z3[m] - f[m])) == pytest.approx(abs(1 - H), rel=0.10)
    # z3_dot is f' through the same filter: cos t -> amplitude |H| after the transient
    assert np.max(np.abs(res["eso.z3_dot"][m, 0])) == pytest.approx(abs(H), rel=0.01)
    # the nonlinear (default) observer holds a constant disturbance
    res = simulate(adrc_diagram({}, t_end=8.0, f_amp=0.0))
    assert res.ok and np.max(np.abs(res["eso.z3"][res.t >= 6.0, 0] - 1.0)) < 1e-3
    # and the paper's printed sign makes the run diverge
    res = simulate(adrc_diagram({"sign": "printed"}, t_end=2.0))
    z1 = res["eso.z1"][:, 0]
    assert not res.ok or not np.all(np.abs(z1[np.isfinite(z1)]) < 1e6)
