"""runner.ops on plain floats (the scalar fast path) gives what numpy gives on arrays (the batch
path), special values included: a NaN is never hidden by min/max and sin(inf) is NaN, not an
exception, so one scenario and a batch of it stop at the same sample."""

from __future__ import annotations

import math

import numpy as np
import pytest

from runner import ops

SPECIAL = [-2.5, -1.0, -1e-300, -0.0, 0.0, 1e-300, 0.3, 1.0, 7.5, 1e308, math.inf, -math.inf, math.nan]

UNARY = {
    "sqrt": np.sqrt,
    "abs": np.abs,
    "sign": np.sign,
    "sin": np.sin,
    "cos": np.cos,
    "exp": np.exp,
    "tanh": np.tanh,
}
BINARY = {"minimum": np.minimum, "maximum": np.maximum}


def _same(a, b) -> bool:
    return (math.isnan(a) and math.isnan(b)) or (a == b and math.copysign(1, a) == math.copysign(1, b))


@pytest.mark.parametrize("name", sorted(UNARY))
def test_unary_ops_on_floats_equal_numpy(name):
    with np.errstate(all="ignore"):
        for x in SPECIAL:
            got, want = getattr(ops, name)(x), float(UNARY[name](np.array([x]))[0])
            assert type(got) is float and _same(got, want), (name, x, got, want)


@pytest.mark.parametrize("name", sorted(BINARY))
def test_min_and_max_on_floats_equal_numpy(name):
    for a in SPECIAL:
        for b in SPECIAL:
            got, want = getattr(ops, name)(a, b), float(BINARY[name](np.array([a]), np.array([b]))[0])
            # numpy picks either zero when they compare equal: the sign of a zero is not compared
            assert (math.isnan(got) and math.isnan(want)) or got == want, (name, a, b, got, want)
