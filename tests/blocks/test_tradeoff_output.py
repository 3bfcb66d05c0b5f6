"""tradeoff_output: y = zs - alpha zus."""

import numpy as np
import pytest
from pydantic import ValidationError

from runner.testing import make, out


def test_hand_computed_points():
    b = make("tradeoff_output")
    assert out(b, 0.0, (), (0.02, 0.01, 0.5)) == pytest.approx((0.015,))
    assert out(b, 0.0, (), (0.02, 0.01, 0.0)) == pytest.approx((0.02,))  # comfort: the body position
    assert out(b, 0.0, (), (0.02, 0.01, 1.0)) == pytest.approx((0.01,))  # handling: the deflection
    assert out(b, 0.0, (), (-0.03, 0.04, 0.25)) == pytest.approx((-0.04,))


def test_feedthrough_all_inputs():
    b = make("tradeoff_output")
    assert b.feedthrough_of("y") == frozenset({"zs", "zus", "alpha"})
    base = out(b, 0.0, (), (0.02, 0.01, 0.5))
    for k in range(3):
        u = [0.02, 0.01, 0.5]
        u[k] += 0.1
        assert out(b, 0.0, (), tuple(u)) != base


def test_floats_and_batch_agree():
    b = make("tradeoff_output")
    zs, zus, al = np.array([0.1, -0.2, 0.0]), np.array([0.05, 0.3, -0.1]), np.array([0.0, 0.5, 1.0])
    (yb,) = out(b, 0.0, (), (zs, zus, al))
    for i in range(3):
        (yf,) = out(b, 0.0, (), (float(zs[i]), float(zus[i]), float(al[i])))
        assert type(yf) is float and yb[i] == pytest.approx(yf, rel=1e-15, abs=0)
    (y,) = out(b, 0.0, (), (0.1, 0.05, al))  # only alpha batched
    assert np.allclose(y, 0.1 - al * 0.05)


def test_no_parameters():
    with pytest.raises(ValidationError):
        make("tradeoff_output", alpha=0.5)
