"""Generic blocks at hand-computed points, their declared feedthrough and their parameter checks."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import ValidationError

from runner.testing import as_batch, der, make, out


def test_sources():
    assert out(make("constant", value=2.5), 3.0, (), ()) == (2.5,)
    st = make("step", t0=1.0, before=-1.0, after=4.0)
    assert out(st, 0.999, (), ()) == (-1.0,) and out(st, 1.0, (), ()) == (4.0,)
    s = make("sine", amplitude=2.0, frequency_hz=0.5, phase=0.25, offset=1.0)
    assert out(s, 0.3, (), ())[0] == pytest.approx(1.0 + 2.0 * math.sin(math.pi * 0.3 + 0.25), abs=1e-15)
    assert out(make("clock"), 1.25, (), ()) == (1.25,)


def test_static_maths():
    assert out(make("gain", k=-3.0), 0.0, (), (2.0,)) == (-6.0,)
    assert out(make("sum", signs="+-+"), 0.0, (), (1.0, 2.0, 4.0)) == (3.0,)
    assert out(make("sum", signs="-"), 0.0, (), (1.5,)) == (-1.5,)
    assert out(make("product"), 0.0, (), (3.0, -2.0)) == (-6.0,)
    sat = make("saturation", lower=-1.0, upper=0.5)
    assert [out(sat, 0, (), (v,))[0] for v in (-3.0, 0.2, 9.0)] == [-1.0, 0.2, 0.5]
    b = as_batch((np.array([-3.0, 0.2, 9.0]),), 1)[0][0]
    np.testing.assert_array_equal(out(sat, 0, (), (b,))[0], [-1.0, 0.2, 0.5])


def test_mux_demux_widths_and_batches():
    m = make("mux", n=3)
    assert [q.name for q in m.inputs] == ["u1", "u2", "u3"] and m.outputs[0].width == 3
    np.testing.assert_array_equal(out(m, 0, (), (1.0, 2.0, 3.0))[0], [1.0, 2.0, 3.0])
    yb = out(m, 0, (), (np.array([1.0, 4.0]), np.array([2.0, 5.0]), np.array([3.0, 6.0])))[0]
    assert yb.shape == (2, 3)
    d = make("demux", n=3)
    assert out(d, 0, (), (np.array([1.0, 2.0, 3.0]),)) == (1.0, 2.0, 3.0)
    y1, y2, y3 = out(d, 0, (), (yb,))
    np.testing.assert_array_equal(y2, [2.0, 5.0])


def test_integrator_and_linear_blocks():
    i = make("integrator", x0=2.0)
    assert i.feedthrough_of("y") == frozenset()
    assert der(i, 0, (2.0,), (5.0,)) == (5.0,) and out(i, 0, (2.0,), (5.0,)) == (2.0,)
    ss = make("state_space", A=[[0, 1], [-2, -3]], B=[[0], [1]], C=[[1, 0]], D=[[0.0]])
    assert ss.feedthrough_of("y") == frozenset() and ss.states == ("x1", "x2")
    assert der(ss, 0, (1.0, 2.0), (0.5,)) == pytest.approx((2.0, -2 - 6 + 0.5))
    ssd = make("state_space", A=[[-1]], B=[[1]], C=[[2]], D=[[3.0]])
    assert ssd.feedthrough_of("y") == frozenset({"u"})
    assert out(ssd, 0, (1.0,), (2.0,)) == (2.0 + 6.0,)


@pytest.mark.parametrize(
    "type_name, params",
    [
        ("saturation", {"lower": 1.0, "upper": 0.0}),
        ("sum", {"signs": "+*"}),
        ("sum", {"signs": ""}),
        ("mux", {"n": 0}),
        ("state_space", {"A": [[0, 1]], "B": [[0]], "C": [[1, 0]]}),
        ("state_space", {"A": [[0]], "B": [[1], [2]], "C": [[1]]}),
        ("transfer_function", {"num": [1, 2, 3], "den": [1, 2]}),
        ("transfer_function", {"num": [1], "den": [0, 0]}),
        ("transfer_function", {"num": [1e308], "den": [1e-308, 1]}),
        ("sine", {"frequency_hz": -1.0}),
        ("zero_order_hold", {"sample_time": 0.0}),
        ("gain", {"k": "big"}),
    ],
)
def test_bad_parameters_rejected(type_name, params):
    with pytest.raises(ValidationError):
        make(type_name, **params)


def test_mimo_state_space_per_row_feedthrough_and_lsim():
    """Two outputs: y1 = x1 (no D), y2 = x2 + u: y1 reads the state only, y2 reads u directly."""
    from scipy import signal

    from runner.api import simulate

    A, B, C, D = [[0, 1], [-4, -0.4]], [[0], [1]], [[1, 0], [0, 1]], [[0], [1]]
    ss = make("state_space", A=A, B=B, C=C, D=D)
    assert ss.feedthrough_of("y1") == frozenset() and ss.feedthrough_of("y2") == frozenset({"u"})
    assert ss.outputs[0].width == 2
    # feedback through y1 (no D) is no loop; y = C x + D u checked against lsim
    d = {
        "name": "mimo",
        "sim": {"t_end": 3.0, "dt": 1e-3},
        "blocks": {
            "r": {"type": "sine", "params": {"frequency_hz": 0.5}},
            "e": {"type": "sum", "params": {"signs": "+-"}},
            "p": {"type": "state_space", "params": {"A": A, "B": B, "C": C, "D": D}},
        },
        "connections": [
            {"from": "r.y", "to": "e.u1"},
            {"from": "p.y1", "to": "e.u2"},
            {"from": "e.y", "to": "p.u"},
        ],
    }
    res = simulate(d)
    # closed loop: u = r - x1  ->  x' = (A - B C1) x + B r, outputs x1 and x2 + (r - x1)
    Acl = np.array(A, float) - np.array(B, float) @ np.array([[1.0, 0.0]])
    Ccl = np.array([[1.0, 0.0], [-1.0, 1.0]])
    _, y, _ = signal.lsim(signal.StateSpace(Acl, B, Ccl, [[0.0], [1.0]]), res["r.y"][:, 0], res.t)
    np.testing.assert_allclose(res["p.y"][:, 0, :], y, atol=1e-6)
    np.testing.assert_array_equal(res["p.y1"][:, 0], res["p.y"][:, 0, 0])
