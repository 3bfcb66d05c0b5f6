"""low_pass: T_{K,w}(s) = K / (tau s + 1), with y_dot = (K u - y) / tau."""

import numpy as np
import pytest
from pydantic import ValidationError
from scipy import signal

from runner.api import simulate
from runner.testing import der, make, namespace, out


def sine_response(block, params, omegas, ports, t_settle, dt=1e-3):
    """Drive ``block`` with sin(w t), one batch variant per w, and fit each port's steady state.

    Returns {port: complex gains}, a + j b from the least-squares fit y = a sin + b cos + c over
    two periods after ``t_settle`` (for the input sin(w t) the output is Im(H(jw) e^{jwt})).
    """
    t_end = t_settle + 2 * 2 * np.pi / min(omegas)
    res = simulate(
        {
            "name": "sine_response",
            "sim": {"t_end": float(np.ceil(t_end)), "dt": dt, "solver": "rk4"},
            "blocks": {"src": {"type": "sine"}, "blk": {"type": block, "params": params}},
            "connections": [{"from": "src.y", "to": "blk.u"}],
            "sweep": {"mode": "zip", "params": {"src.frequency_hz": [w / (2 * np.pi) for w in omegas]}},
        }
    )
    assert res.ok, res.message
    gains = {}
    for port in ports:
        y = res[f"blk.{port}"]
        g = []
        for i, w in enumerate(omegas):
            m = (res.t >= t_settle) & (res.t <= t_settle + 2 * 2 * np.pi / w)
            A = np.column_stack([np.sin(w * res.t[m]), np.cos(w * res.t[m]), np.ones(m.sum())])
            a, b, _ = np.linalg.lstsq(A, y[m, i], rcond=None)[0]
            g.append(complex(a, b))
        gains[port] = np.array(g)
    return gains


def test_sine_gain_and_phase_match_freqs():
    K, tau = 0.1, 0.1
    omegas = [2.0, 10.0, 40.0]
    g = sine_response("low_pass", {"K": K, "tau": tau}, omegas, ["y", "y_dot"], t_settle=2.0)
    _, H = signal.freqs([K], [tau, 1.0], worN=omegas)
    _, Hd = signal.freqs([K, 0.0], [tau, 1.0], worN=omegas)  # y_dot = s T(s) u
    for got, want in ((g["y"], H), (g["y_dot"], Hd)):
        assert np.allclose(np.abs(got), np.abs(want), rtol=0.01, atol=0)
        assert np.allclose(np.angle(got), np.angle(want), rtol=0.01, atol=0)
    # the paper's 0.1 / (0.1 s + 1) at its corner: gain K / sqrt(2), phase -45 degrees
    assert abs(g["y"][1]) == pytest.approx(0.1 / np.sqrt(2), rel=0.01)
    assert np.angle(g["y"][1]) == pytest.approx(-np.pi / 4, rel=0.01)


def test_step_response_is_analytic():
    res = simulate(
        {
            "name": "lp_step",
            "sim": {"t_end": 0.5, "dt": 1e-3},
            "blocks": {
                "u": {"type": "constant", "params": {"value": 2.0}},
                "lp": {"type": "low_pass", "params": {"K": 0.5, "tau": 0.2}},
            },
            "connections": [{"from": "u.y", "to": "lp.u"}],
        }
    )
    y_ref = 0.5 * 2.0 * (1 - np.exp(-res.t / 0.2))
    assert np.allclose(res["lp.y"][:, 0], y_ref, rtol=0, atol=1e-9)
    assert np.allclose(res["lp.y_dot"][:, 0], 0.5 * 2.0 / 0.2 * np.exp(-res.t / 0.2), rtol=0, atol=1e-8)


def test_hand_computed_derivative_and_output():
    b = make("low_pass")  # K 0.1, tau 0.1
    assert der(b, 0.0, (0.02,), (1.0,)) == pytest.approx(((0.1 - 0.02) / 0.1,))  # 0.8
    assert out(b, 0.0, (0.02,), (1.0,)) == pytest.approx((0.02, 0.8))


def test_declared_feedthrough():
    b = make("low_pass")
    assert b.feedthrough_of("y") == frozenset() and b.feedthrough_of("y_dot") == frozenset({"u"})
    y0, yd0 = out(b, 0.0, (0.3,), (1.0,))
    y1, yd1 = out(b, 0.0, (0.3,), (-4.0,))
    assert y1 == y0 and yd1 != yd0


def test_floats_and_batch_agree():
    b = make("low_pass", K=2.0, tau=0.3)
    x, u = np.array([0.1, -0.4, 2.0]), np.array([1.0, 0.0, -3.0])
    db, ob = der(b, 0.0, (x,), (u,)), out(b, 0.0, (x,), (u,))
    for i in range(3):
        df, of = der(b, 0.0, (float(x[i]),), (float(u[i]),)), out(b, 0.0, (float(x[i]),), (float(u[i]),))
        assert all(type(v) is float for v in df + of)
        assert np.allclose([db[0][i], ob[0][i], ob[1][i]], df + of, rtol=1e-15)
    p = namespace(b)
    taus = np.array([0.1, 0.2, 0.4])
    (d,) = b.derivatives(0.0, (0.0,), (1.0,), type(p)(K=2.0, tau=taus))
    assert np.allclose(d, 2.0 / taus)


@pytest.mark.parametrize("bad", [{"tau": 0.0}, {"tau": -0.1}, {"K": "big"}, {"w": 10.0}])
def test_bad_parameters_rejected(bad):
    with pytest.raises(ValidationError):
        make("low_pass", **bad)
