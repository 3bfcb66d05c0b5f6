"""envelope: Butterworth of alpha_dot minus a threshold, or the literal integral."""

import numpy as np
import pytest
from pydantic import ValidationError
from scipy import signal

from runner.api import simulate
from runner.testing import der, make, namespace, out, x0
from tests.blocks.test_low_pass import sine_response


def test_defaults_are_the_tuned_set():
    b = make("envelope")
    p = b.params
    assert (p.wc, p.order, p.threshold, p.form) == (4.0, 2, 1.7, "butterworth")
    assert b.states == ("x1", "x2")


@pytest.mark.parametrize("wc, threshold", [(4.0, 1.7), (1.5, 0.0)])
def test_sine_gain_and_phase_match_freqs(wc, threshold):
    omegas = [0.5 * wc, wc, 3.0 * wc]
    g = sine_response("envelope", {"wc": wc, "threshold": threshold}, omegas, ["y"], t_settle=24.0 / wc)["y"]
    _, H = signal.freqs(*signal.butter(2, wc, analog=True), worN=omegas)
    assert np.allclose(np.abs(g), np.abs(H), rtol=0.01, atol=0)
    assert np.allclose(np.angle(g), np.angle(H), rtol=0.01, atol=0)


def test_threshold_is_subtracted():
    # a constant alpha_dot c settles to c - threshold; at t = 0 the output is -threshold
    res = simulate(
        {
            "name": "env_dc",
            "sim": {"t_end": 8.0, "dt": 1e-3},
            "blocks": {
                "u": {"type": "constant", "params": {"value": 2.5}},
                "env": {"type": "envelope", "params": {"wc": 4.0, "threshold": 1.7}},
            },
            "connections": [{"from": "u.y", "to": "env.u"}],
        }
    )
    assert res["env.y"][0, 0] == pytest.approx(-1.7)
    assert res["env.y"][-1, 0] == pytest.approx(2.5 - 1.7, abs=1e-8)


def test_integrate_form_is_the_running_integral():
    # alpha_dot = 1 + sin(2 t) >= 0: integral t + (1 - cos 2t) / 2, it only grows
    res = simulate(
        {
            "name": "env_int",
            "sim": {"t_end": 5.0, "dt": 1e-3},
            "blocks": {
                "u": {"type": "sine", "params": {"amplitude": 1.0, "frequency_hz": 1 / np.pi, "offset": 1.0}},
                "env": {"type": "envelope", "params": {"form": "integrate", "threshold": 0.2}},
            },
            "connections": [{"from": "u.y", "to": "env.u"}],
        }
    )
    t = res.t
    assert np.allclose(res["env.y"][:, 0], t + (1 - np.cos(2 * t)) / 2 - 0.2, rtol=0, atol=1e-9)
    assert np.all(np.diff(res["env.y"][:, 0]) >= -1e-12)  # the literal reading latches
    assert make("envelope", form="integrate").states == ("x1",)


def test_hand_computed_derivative_and_output():
    b = make("envelope", wc=4.0, threshold=1.7)
    assert der(b, 0.0, (0.5, 0.25), (1.0,)) == pytest.approx((4.0 * (-np.sqrt(2) * 0.5 - 0.25 + 1.0), 2.0))
    assert out(b, 0.0, (0.5, 0.25), (1.0,)) == pytest.approx((0.25 - 1.7,))
    b = make("envelope", form="integrate", threshold=0.5)
    assert der(b, 0.0, (0.3,), (2.0,)) == (2.0,)
    assert out(b, 0.0, (0.3,), (2.0,)) == pytest.approx((-0.2,))
    assert x0(b) == (0.0,)


def test_no_feedthrough():
    for form in ("butterworth", "integrate"):
        b = make("envelope", form=form)
        x = (0.4, 0.1)[: len(b.states)]
        assert b.feedthrough_of("y") == frozenset()
        assert out(b, 0.0, x, (1.0,)) == out(b, 0.0, x, (-9.0,))


@pytest.mark.parametrize("form", ["butterworth", "integrate"])
def test_floats_and_batch_agree(form):
    b = make("envelope", form=form)
    n = len(b.states)
    rng = np.random.default_rng(5)
    x, u = rng.normal(size=(n, 4)), rng.normal(size=4)
    db, ob = der(b, 0.0, tuple(x), (u,)), out(b, 0.0, tuple(x), (u,))
    for i in range(4):
        xi, ui = tuple(float(v) for v in x[:, i]), (float(u[i]),)
        df, of = der(b, 0.0, xi, ui), out(b, 0.0, xi, ui)
        assert all(type(v) is float for v in df + of)
        assert np.allclose([v[i] for v in db + ob], df + of, rtol=1e-14, atol=1e-15)
    p = namespace(b)
    thr = np.array([0.0, 1.0, 1.7])
    (y,) = b.output(0.0, tuple(x[:, 0]), (0.0,), type(p)(**{**vars(p), "threshold": thr}))
    assert np.allclose(y, out(b, 0.0, tuple(x[:, 0]), (0.0,))[0] + p.threshold - thr)


@pytest.mark.parametrize(
    "bad", [{"wc": 0.0}, {"order": 0}, {"form": "peak"}, {"threshold": "high"}, {"rho": 2.0}]
)
def test_bad_parameters_rejected(bad):
    with pytest.raises(ValidationError):
        make("envelope", **bad)
