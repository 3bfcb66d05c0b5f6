"""bump_road: (1 - cos) bumps as the road profile (paper, section 5.2; paper-notes, bump item).

Reference: zr = 0.5 h (1 - cos(wb (t - t1))) on [t1, t2], wb = 2 pi / (t2 - t1), written here
with numpy, and its slope by finite differences.
"""

import math

import numpy as np
import pytest
from pydantic import ValidationError

from runner.api import simulate
from runner.testing import make, out


def reference(t, bumps):
    """bumps: (t1, t2, h) triples; overlapping bumps add."""
    t = np.asarray(t, float)
    z = np.zeros_like(t)
    for t1, t2, h in bumps:
        wb = 2 * np.pi / (t2 - t1)
        on = (t >= t1) & (t <= t2)
        z += np.where(on, 0.5 * h * (1 - np.cos(wb * (t - t1))), 0.0)
    return z


def zr_of(b, t):
    return np.array([out(b, float(tk), (), ())[0] for tk in np.atleast_1d(t)])


def test_default_is_one_5_m_bump_of_10_cm_at_54_kmh():
    b = make("bump_road")
    t = np.linspace(0, 2, 2001)
    np.testing.assert_allclose(zr_of(b, t), reference(t, [(1.0, 1.0 + 5.0 / 15.0, 0.1)]), rtol=0, atol=1e-15)
    assert out(b, 1.0 + 2.5 / 15.0, (), ())[0] == pytest.approx(0.1, rel=1e-14)  # crest = h


def test_several_bumps_lengths_durations_and_heights():
    b = make(
        "bump_road",
        v=10.0,
        h=0.08,
        length=4.0,
        bumps=[0.5, {"t1": 1.5, "length": 2.0}, {"t1": 2.2, "duration": 0.25, "h": -0.03}, 3.0],
    )
    ref = [(0.5, 0.9, 0.08), (1.5, 1.7, 0.08), (2.2, 2.45, -0.03), (3.0, 3.4, 0.08)]
    t = np.linspace(0, 4, 40001)
    np.testing.assert_allclose(zr_of(b, t), reference(t, ref), rtol=0, atol=1e-15)


def test_overlapping_bumps_add():
    b = make("bump_road", bumps=[{"t1": 1.0, "duration": 1.0}, {"t1": 1.5, "duration": 1.0}])
    t = np.linspace(0.8, 2.7, 1901)
    np.testing.assert_allclose(
        zr_of(b, t), reference(t, [(1.0, 2.0, 0.1), (1.5, 2.5, 0.1)]), rtol=0, atol=1e-15
    )


@pytest.mark.parametrize("t1,dur", [(1.0, 1.0 / 3.0), (0.0, 0.2), (2.5, 0.7)])
def test_continuous_at_both_ends(t1, dur):
    b = make("bump_road", bumps=[{"t1": t1, "duration": dur}])
    t2 = t1 + dur
    wb = 2 * math.pi / dur
    for edge in (t1, t2):
        assert abs(out(b, edge, (), ())[0]) < 1e-15
        for eps in (1e-3, 1e-5, 1e-7):
            for s in (edge - eps, edge + eps):
                if s < 0:
                    continue
                z, zd = out(b, s, (), ())
                # (1 - cos) starts and ends with zero value and zero slope: |zr| <= h wb^2 eps^2 / 4
                assert abs(z) <= 0.1 * wb**2 * eps**2 / 4 * (1 + 1e-6) + 1e-16
                assert abs(zd) <= 0.1 * wb**2 * eps / 2 * (1 + 1e-6) + 1e-16


def test_slope_output_is_the_derivative():
    b = make("bump_road", bumps=[1.0, {"t1": 1.5, "duration": 0.5, "h": 0.05}])
    t = np.linspace(0.9, 2.1, 1201) + 3.3e-4  # off the bump edges, where the curvature jumps
    h = 1e-6
    fd = (zr_of(b, t + h) - zr_of(b, t - h)) / (2 * h)
    zd = np.array([out(b, float(tk), (), ())[1] for tk in t])
    np.testing.assert_allclose(zd, fd, rtol=0, atol=1e-6)


@pytest.mark.parametrize(
    "bad",
    [
        dict(v=0.0),
        dict(length=0.0),
        dict(length=-1.0),
        dict(bumps=[{"t1": 1.0, "length": 2.0, "duration": 0.2}]),
        dict(bumps=[{"t1": -1.0}]),
        dict(bumps=[{"t1": 1.0, "duration": 0.0}]),
        dict(bumps=[{"start": 1.0}]),
        dict(bumps=["soon"]),
        dict(height=0.1),
    ],
)
def test_bad_parameters_rejected(bad):
    with pytest.raises(ValidationError):
        make("bump_road", **bad)


def test_declarations():
    b = make("bump_road")
    assert b.inputs == () and b.states == () and b.time_only
    assert all(b.feedthrough_of(o) == frozenset() for o in b.output_names())


def test_h_length_and_v_are_structural_and_a_sweep_over_them_matches_the_formula():
    """h, length and v shape the constant tuple of bumps: a sweep runs one group per value."""
    cls = make("bump_road").__class__
    assert {"bumps", "h", "length", "v"} <= cls.structural_params()
    hs, vs = [0.05, 0.1, 0.2], [10.0, 15.0, 20.0]
    res = simulate(
        {
            "name": "bumps",
            "sim": {"t_end": 2.0, "dt": 1e-3},
            "blocks": {"road": {"type": "bump_road", "params": {"bumps": [0.5, 1.2]}}},
            "sweep": {"mode": "zip", "params": {"road.h": hs, "road.v": vs}},
        }
    )
    assert res.status == "ok"
    for j, (h, v) in enumerate(zip(hs, vs)):
        d = 5.0 / v
        np.testing.assert_allclose(
            res["road.zr"][:, j], reference(res.t, [(0.5, 0.5 + d, h), (1.2, 1.2 + d, h)]), rtol=0, atol=1e-15
        )


def test_through_the_runner_with_a_speed_sweep():
    res = simulate(
        {
            "name": "bumps",
            "sim": {"t_end": 3.0, "dt": 1e-3},
            "blocks": {"road": {"type": "bump_road", "params": {"bumps": [1.0, 2.0]}}},
            "sweep": {"params": {"road.v": [10.0, 20.0]}},
        }
    )
    assert res.status == "ok"
    for j, v in enumerate([10.0, 20.0]):
        d = 5.0 / v
        np.testing.assert_allclose(
            res["road.zr"][:, j],
            reference(res.t, [(1.0, 1.0 + d, 0.1), (2.0, 2.0 + d, 0.1)]),
            rtol=0,
            atol=1e-14,
        )
