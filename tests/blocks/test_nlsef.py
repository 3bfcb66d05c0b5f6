"""nlsef: u0 = kp fal(e1, gamma1, eta) + kd fal(e2, gamma2, eta); Han's continuous fal."""

import numpy as np
import pytest
from pydantic import ValidationError

from runner.testing import make, namespace, out


def u0(b, e1, e2):
    # e1 = v1 - z1, e2 = v2 - z2: put the error in the reference, the estimate at an offset
    return out(b, 0.0, (), (e1 + 0.3, e2 - 0.2, 0.3, -0.2))[0]


def test_hand_computed_points():
    b = make("nlsef")  # w = 2: kp = 4, kd = 4; gamma 0.75 / 1.5; eta 0.01
    # outside the zone: |e|^gamma sign(e)
    assert u0(b, 0.5, 0.0) == pytest.approx(4 * 0.5**0.75)  # 2.3784142300054421
    assert u0(b, 0.5, 0.0) == pytest.approx(2.3784142300054421)
    assert u0(b, 0.0, -0.2) == pytest.approx(-4 * 0.2**1.5)  # -0.35777087639996635
    assert u0(b, 0.0, -0.2) == pytest.approx(-0.35777087639996635)
    # inside: e / eta^(1 - gamma)
    assert u0(b, 0.004, 0.0) == pytest.approx(4 * 0.004 / 0.01**0.25)  # 0.05059644256269407
    assert u0(b, 0.0, 0.004) == pytest.approx(4 * 0.004 / 0.01**-0.5)  # 0.0016
    assert u0(b, 0.0, 0.004) == pytest.approx(0.0016)
    # gains given directly
    b = make("nlsef", kp=3.0, kd=0.5, gamma1=1.0, gamma2=1.0)
    assert u0(b, 0.2, -0.4) == pytest.approx(3 * 0.2 - 0.5 * 0.4)


def test_gamma_one_is_linear_pd():
    b = make("nlsef", w=3.0, gamma1=1.0, gamma2=1.0)
    rng = np.random.default_rng(2)
    for e1, e2 in rng.normal(size=(20, 2)) * [0.02, 0.5]:
        assert u0(b, e1, e2) == pytest.approx(9.0 * e1 + 6.0 * e2, rel=1e-12, abs=1e-15)


@pytest.mark.parametrize("g1, g2", [(0.75, 1.5), (0.5, 0.25), (1.2, 2.0)])
def test_continuous_at_eta_and_odd(g1, g2):
    eta = 0.01
    b = make("nlsef", gamma1=g1, gamma2=g2, eta=eta)
    for s in (1.0, -1.0):
        assert u0(b, s * eta * (1 - 1e-9), 0.0) == pytest.approx(u0(b, s * eta * (1 + 1e-9), 0.0), rel=1e-7)
        assert u0(b, 0.0, s * eta * (1 - 1e-9)) == pytest.approx(u0(b, 0.0, s * eta * (1 + 1e-9)), rel=1e-7)
        assert u0(b, s * eta, 0.0) == pytest.approx(s * 4.0 * eta**g1)  # both pieces give eta^gamma
    for e1, e2 in [(0.003, -0.007), (0.2, 0.05), (-1.3, 0.0123), (0.0, 0.0)]:
        assert u0(b, -e1, -e2) == pytest.approx(-u0(b, e1, e2), rel=1e-12, abs=1e-15)


def test_literal_form_jumps_at_eta():
    eta, g1 = 0.01, 0.75
    b = make("nlsef", form="literal", gamma1=g1, gamma2=1.0, eta=eta)
    inside, outside = u0(b, eta * (1 - 1e-12), 0.0), u0(b, eta * (1 + 1e-12), 0.0)
    # the printed e / eta^(gamma - 1) gives eta^(2 - gamma) at the edge, the outer piece eta^gamma
    assert inside == pytest.approx(4.0 * eta**1.25, rel=1e-9)  # 0.0126491
    assert outside == pytest.approx(4.0 * eta**0.75, rel=1e-9)  # 0.1264911
    assert outside / inside == pytest.approx(10.0)  # a jump by a factor eta^(2 gamma - 2) = 10
    # with gamma = 1 both readings coincide
    lit = make("nlsef", form="literal", gamma1=1.0, gamma2=1.0)
    fal = make("nlsef", gamma1=1.0, gamma2=1.0)
    assert u0(lit, 0.004, -0.02) == pytest.approx(u0(fal, 0.004, -0.02))


def test_eta_zero_is_pure_powers():
    b = make("nlsef", eta=0.0)
    assert u0(b, 0.004, 0.0) == pytest.approx(4 * 0.004**0.75)
    assert u0(b, 0.0, 0.0) == 0.0


def test_feedthrough_all_inputs():
    b = make("nlsef")
    assert b.feedthrough_of("u0") == frozenset({"v1", "v2", "z1", "z2"})
    base = out(b, 0.0, (), (0.1, 0.2, 0.05, 0.1))
    for k in range(4):
        u = [0.1, 0.2, 0.05, 0.1]
        u[k] += 0.01
        assert out(b, 0.0, (), tuple(u)) != base  # each input is read directly


def test_floats_and_batch_agree():
    b = make("nlsef")
    rng = np.random.default_rng(3)
    u = tuple(rng.normal(size=7) * 0.05 for _ in range(4))
    u[0][0] = u[2][0] + 0.002  # inside the zone
    (yb,) = out(b, 0.0, (), u)
    assert yb.shape == (7,)
    for i in range(7):
        (yf,) = out(b, 0.0, (), tuple(float(v[i]) for v in u))
        assert type(yf) is float
        assert yb[i] == pytest.approx(yf, rel=1e-13)
    # a batch-varied gain in the namespace
    p = namespace(b)
    pb = type(p)(**{**vars(p), "kp": np.array([1.0, 2.0, 3.0])})
    (y,) = b.output(0.0, (), (0.5, 0.0, 0.0, 0.0), pb)
    assert np.allclose(y, np.array([1.0, 2.0, 3.0]) * 0.5**0.75)


@pytest.mark.parametrize(
    "bad",
    [
        {"w": 0.0},
        {"kp": -1.0},
        {"kd": 0.0},
        {"gamma1": 0.0},
        {"gamma2": -1.0},
        {"eta": -0.1},
        {"form": "paper"},
        {"beta1": 1.0},
    ],
)
def test_bad_parameters_rejected(bad):
    with pytest.raises(ValidationError):
        make("nlsef", **bad)
