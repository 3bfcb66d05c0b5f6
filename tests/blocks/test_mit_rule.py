"""mit_rule: alpha_dot = rho sqrt(|T(f) T(f')|) and the paper's other readings."""

import numpy as np
import pytest
from pydantic import ValidationError
from scipy.integrate import quad

from runner.api import simulate
from runner.testing import make, namespace, out


def ad(b, tf, tfd):
    return out(b, 0.0, (), (tf, tfd))[0]


def test_hand_computed_points():
    # Tf Tf' = 0.04 and -0.036, rho = 2 (the tuned gain)
    b = make("mit_rule")
    assert ad(b, 0.5, 0.08) == pytest.approx(0.4)  # 2 sqrt(0.04)
    assert ad(b, 0.3, -0.12) == pytest.approx(0.37947331922020555)  # 2 sqrt(0.036)
    assert ad(b, 0.0, 5.0) == 0.0
    s = make("mit_rule", form="signed")
    assert ad(s, 0.5, 0.08) == pytest.approx(0.08)
    assert ad(s, 0.3, -0.12) == pytest.approx(-0.072)
    c = make("mit_rule", form="clipped")
    assert ad(c, 0.5, 0.08) == pytest.approx(0.4)
    assert ad(c, 0.3, -0.12) == 0.0
    p = make("mit_rule", rho=200.0)  # the paper's gain
    assert ad(p, -0.01, -0.04) == pytest.approx(4.0)  # 200 sqrt(4e-4)


def test_abs_form_is_never_negative():
    b = make("mit_rule")
    rng = np.random.default_rng(6)
    tf, tfd = rng.normal(size=(2, 200))
    y = ad(b, tf, tfd)
    assert np.all(y >= 0) and np.all(np.isfinite(y))
    assert np.allclose(y**2, 4.0 * np.abs(tf * tfd))


def test_feedthrough_both_inputs():
    b = make("mit_rule")
    assert b.feedthrough_of("alpha_dot") == frozenset({"Tf", "Tf_dot"})
    assert ad(b, 0.5, 0.08) != ad(b, 0.6, 0.08) and ad(b, 0.5, 0.08) != ad(b, 0.5, 0.09)


@pytest.mark.parametrize("form", ["abs", "signed", "clipped"])
def test_floats_and_batch_agree(form):
    b = make("mit_rule", form=form)
    tf, tfd = np.array([0.5, 0.3, -0.2, 0.0]), np.array([0.08, -0.12, -0.5, 1.0])
    yb = ad(b, tf, tfd)
    assert yb.shape == (4,)
    for i in range(4):
        yf = ad(b, float(tf[i]), float(tfd[i]))
        assert type(yf) is float and yb[i] == pytest.approx(yf, rel=1e-15, abs=0)
    p = namespace(b)
    (y,) = b.output(0.0, (), (0.5, 0.08), type(p)(**{**vars(p), "rho": np.array([1.0, 2.0])}))
    assert np.allclose(y, np.array([1.0, 2.0]) * ad(b, 0.5, 0.08) / 2.0)


@pytest.mark.parametrize("bad", [{"rho": 0.0}, {"rho": -2.0}, {"form": "sqrt"}, {"gamma": 4.0}])
def test_bad_parameters_rejected(bad):
    with pytest.raises(ValidationError):
        make("mit_rule", **bad)


def test_adaptation_chain_in_a_diagram_gives_the_analytic_mean():
    # f = A sin(w t) -> T(f) = 0.1 / (0.1 s + 1) -> alpha_dot = rho sqrt|T(f) T(f)'| -> envelope.
    # In steady state T(f) T(f)' = |T|^2 A^2 w sin(2 theta) / 2, so the mean of alpha_dot is
    # rho |T| A sqrt(w / 2) E[sqrt|sin|], E[sqrt|sin|] = (1/pi) int_0^pi sqrt(sin x) dx; the
    # Butterworth has unit DC gain, so the envelope's mean over a ripple period is that minus the
    # threshold.
    A, w, rho, thr = 5.0, 10.0, 1.0, 0.2
    T = abs(0.1 / (0.1 * 1j * w + 1))
    mean_sqrt_sin = quad(lambda x: np.sqrt(np.sin(x)), 0, np.pi)[0] / np.pi
    want = rho * T * A * np.sqrt(w / 2) * mean_sqrt_sin - thr
    res = simulate(
        {
            "name": "adaptation_chain",
            "sim": {"t_end": 8.0, "dt": 1e-3},
            "blocks": {
                "f": {"type": "sine", "params": {"amplitude": A, "frequency_hz": w / (2 * np.pi)}},
                "lpf": {"type": "low_pass", "params": {"K": 0.1, "tau": 0.1}},
                "mit": {"type": "mit_rule", "params": {"rho": rho}},
                "env": {"type": "envelope", "params": {"wc": 4.0, "threshold": thr}},
                "sat": {"type": "saturation", "params": {"lower": 0.0, "upper": 1.0}},
            },
            "connections": [
                {"from": "f.y", "to": "lpf.u"},
                {"from": "lpf.y", "to": "mit.Tf"},
                {"from": "lpf.y_dot", "to": "mit.Tf_dot"},
                {"from": "mit.alpha_dot", "to": "env.u"},
                {"from": "env.y", "to": "sat.u"},
            ],
        }
    )
    assert res.ok, res.message
    m = (res.t >= 6.0) & (res.t < 6.0 + 4 * np.pi / w)  # four ripple periods (pi / w each)
    assert np.mean(res["env.y"][m, 0]) == pytest.approx(want, rel=0.01)
    assert np.all(res["mit.alpha_dot"][:, 0] >= 0)
    sat = res["sat.y"][:, 0]
    assert np.all((sat >= 0) & (sat <= 1)) and sat[0] == 0.0  # alpha starts at 0 (below threshold)
