"""disturbance_rejection: u = (u0 - z3) / b0."""

import numpy as np
import pytest
from pydantic import ValidationError

from runner.testing import make, namespace, out


def test_hand_computed_points():
    b = make("disturbance_rejection")  # b0 = 0.0279
    assert out(b, 0.0, (), (1.2, 0.3))[0] == pytest.approx(32.258064516129)  # 0.9 / 0.0279
    b = make("disturbance_rejection", b0=0.15)  # the paper's b0
    assert out(b, 0.0, (), (0.0, 1.5))[0] == pytest.approx(-10.0)
    assert out(b, 0.0, (), (-0.45, -0.15))[0] == pytest.approx(-2.0)


def test_cancels_the_disturbance():
    # with y'' = b0 u + f and z3 = f, the plant sees y'' = u0
    b0, f, u0 = 0.0279, 3.7, -0.8
    (u,) = out(make("disturbance_rejection", b0=b0), 0.0, (), (u0, f))
    assert b0 * u + f == pytest.approx(u0)


def test_feedthrough_both_inputs():
    b = make("disturbance_rejection")
    assert b.feedthrough_of("u") == frozenset({"u0", "z3"})
    base = out(b, 0.0, (), (1.0, 2.0))
    assert out(b, 0.0, (), (1.1, 2.0)) != base and out(b, 0.0, (), (1.0, 2.1)) != base


def test_floats_and_batch_agree():
    b = make("disturbance_rejection", b0=0.5)
    u0, z3 = np.array([0.1, -2.0, 3.0]), np.array([1.0, 0.5, -0.25])
    (yb,) = out(b, 0.0, (), (u0, z3))
    for i in range(3):
        (yf,) = out(b, 0.0, (), (float(u0[i]), float(z3[i])))
        assert type(yf) is float and yb[i] == pytest.approx(yf, rel=1e-15)
    p = namespace(b)
    (y,) = b.output(0.0, (), (1.0, 0.0), type(p)(b0=np.array([0.5, 2.0])))
    assert np.allclose(y, [2.0, 0.5])


@pytest.mark.parametrize("bad", [{"b0": 0.0}, {"b0": -0.0279}, {"b0": "x"}, {"gain": 1.0}])
def test_bad_parameters_rejected(bad):
    with pytest.raises(ValidationError):
        make("disturbance_rejection", **bad)
