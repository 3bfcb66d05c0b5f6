"""butterworth: order-n low-pass at wc with unit DC gain, x' = wc (A x + B u), y = C x."""

import numpy as np
import pytest
from pydantic import ValidationError
from scipy import signal

from runner.api import simulate
from runner.testing import der, make, namespace, out, x0
from tests.blocks.test_low_pass import sine_response


@pytest.mark.parametrize(
    "order, wc, omegas, t_settle",
    [
        (2, 4.0, [2.0, 4.0, 12.0], 6.0),
        (3, 10.0, [3.0, 10.0, 25.0], 4.0),
        (1, 1.0, [0.5, 1.0, 3.0], 10.0),
    ],
)
def test_sine_gain_and_phase_match_freqs(order, wc, omegas, t_settle):
    g = sine_response("butterworth", {"order": order, "wc": wc}, omegas, ["y"], t_settle=t_settle)["y"]
    _, H = signal.freqs(*signal.butter(order, wc, analog=True), worN=omegas)
    assert np.allclose(np.abs(g), np.abs(H), rtol=0.01, atol=0)
    assert np.allclose(np.angle(g), np.angle(H), rtol=0.01, atol=0)
    # -3 dB at the cut-off whatever the order, phase -n pi / 4 there
    assert abs(g[1]) == pytest.approx(1 / np.sqrt(2), rel=0.01)
    assert np.angle(g[1]) == pytest.approx(-order * np.pi / 4, rel=0.01)


def test_second_order_textbook_polynomial():
    # H(s) = 1 / ((s/wc)^2 + sqrt(2) s/wc + 1), checked without scipy
    wc = 4.0
    g = sine_response("butterworth", {"order": 2, "wc": wc}, [1.0, 8.0, 20.0], ["y"], t_settle=6.0)["y"]
    s = 1j * np.array([1.0, 8.0, 20.0]) / wc
    H = 1.0 / (s**2 + np.sqrt(2) * s + 1.0)
    assert np.allclose(g, H, rtol=0.005, atol=0)


@pytest.mark.parametrize("order", [1, 2, 4, 6])
def test_unit_dc_gain(order):
    res = simulate(
        {
            "name": "bw_step",
            "sim": {"t_end": 12.0, "dt": 2e-3},
            "blocks": {
                "u": {"type": "constant", "params": {"value": -0.7}},
                "f": {"type": "butterworth", "params": {"order": order, "wc": 6.0}},
            },
            "connections": [{"from": "u.y", "to": "f.u"}],
        }
    )
    assert res["f.y"][-1, 0] == pytest.approx(-0.7, abs=1e-6)


def test_hand_computed_derivative():
    # order 2 at wc: x1' = wc (-sqrt(2) x1 - x2 + u), x2' = wc x1, y = x2
    b = make("butterworth", order=2, wc=4.0)
    assert b.states == ("x1", "x2") and x0(b) == (0.0, 0.0)
    assert der(b, 0.0, (0.5, 0.25), (1.0,)) == pytest.approx((4.0 * (-np.sqrt(2) * 0.5 - 0.25 + 1.0), 2.0))
    assert out(b, 0.0, (0.5, 0.25), (1.0,)) == pytest.approx((0.25,))


def test_no_feedthrough():
    for order in (1, 2, 5):
        b = make("butterworth", order=order)
        x = tuple(np.linspace(0.1, 0.5, order))
        assert b.feedthrough_of("y") == frozenset()
        assert out(b, 0.0, x, (1.0,)) == out(b, 0.0, x, (-9.0,))


@pytest.mark.parametrize("order", [1, 2, 3])
def test_floats_and_batch_agree(order):
    b = make("butterworth", order=order, wc=3.0)
    rng = np.random.default_rng(order)
    x, u = rng.normal(size=(order, 4)), rng.normal(size=4)
    db, ob = der(b, 0.0, tuple(x), (u,)), out(b, 0.0, tuple(x), (u,))
    for i in range(4):
        xi, ui = tuple(float(v) for v in x[:, i]), (float(u[i]),)
        df, of = der(b, 0.0, xi, ui), out(b, 0.0, xi, ui)
        assert all(type(v) is float for v in df + of)
        assert np.allclose([v[i] for v in db + ob], df + of, rtol=1e-14, atol=1e-15)
    # wc varied across a batch
    p = namespace(b)
    wcs = np.array([1.0, 2.0, 5.0])
    dbat = b.derivatives(0.0, tuple(x[:, 0]), (u[0],), type(p)(**{**vars(p), "wc": wcs}))
    for i in range(3):
        df = b.derivatives(0.0, tuple(x[:, 0]), (u[0],), type(p)(**{**vars(p), "wc": float(wcs[i])}))
        assert np.allclose([v[i] for v in dbat], df, rtol=1e-14)


@pytest.mark.parametrize(
    "bad", [{"order": 0}, {"order": 9}, {"order": 2.5}, {"wc": 0.0}, {"wc": -4.0}, {"cutoff": 4.0}]
)
def test_bad_parameters_rejected(bad):
    with pytest.raises(ValidationError):
        make("butterworth", **bad)


@pytest.mark.parametrize("order", range(1, 9))
def test_realisation_table_equals_scipy_tf2ss(order):
    """The stored prototype gives exactly scipy's controllable canonical form of butter(n, 1, analog)."""
    from blocks.adaptation import butterworth_realisation

    num, den = signal.butter(order, 1.0, btype="low", analog=True)
    A, B, C, D = signal.tf2ss(num, den)
    rows, b, c = butterworth_realisation(order)
    np.testing.assert_array_equal(np.array(rows), A)
    np.testing.assert_array_equal(np.array(b), B[:, 0])
    np.testing.assert_array_equal(np.array(c), C[0])
    assert not np.any(D)
