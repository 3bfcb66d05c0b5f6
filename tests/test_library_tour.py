"""diagrams/examples/library_tour.yaml: every block's recorded output against its formula applied
to its recorded inputs (numpy, scipy, hand loops), under both backends."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy import signal
from scipy.interpolate import RegularGridInterpolator

from runner.api import simulate

TOUR = Path(__file__).resolve().parents[1] / "diagrams" / "examples" / "library_tour.yaml"


@pytest.fixture(scope="module")
def runs():
    return {b: simulate(TOUR, backend=b) for b in ("python", "numba")}


def _half_away(x):
    return np.sign(x) * np.floor(np.abs(x) + 0.5)


@pytest.mark.parametrize("backend", ["python", "numba"])
def test_every_block_is_its_formula_on_its_recorded_inputs(runs, backend):
    r = runs[backend]
    assert r.ok, r.message
    t, dt = r.t, 0.001
    s, c = r["s.y"][:, 0], r["c.y"][:, 0]
    got = lambda name: r[name][:, 0]  # noqa: E731
    exact = np.testing.assert_array_equal
    exact(got("mag.y"), np.abs(s))
    exact(got("dz.y"), s - np.clip(s, -0.5, 0.5))
    np.testing.assert_allclose(got("q.y"), 0.25 * _half_away(s / 0.25), rtol=0, atol=1e-15)
    exact(got("lo.y"), np.minimum(s, c))
    exact(got("hi.y"), np.maximum(s, c))
    exact(got("pick.y"), np.where(c >= 0.0, s, s - np.clip(s, -0.5, 0.5)))
    np.testing.assert_allclose(got("th.y"), np.tanh(s), rtol=1e-15, atol=0)
    np.testing.assert_allclose(
        got("curve.y"),
        np.interp(s, [-2.0, -1.0, 0.0, 1.0, 2.0], [4.0, 1.0, 0.0, 1.0, 4.0]),
        rtol=1e-13,
        atol=1e-15,
    )
    grid = RegularGridInterpolator(([-2.0, 0.0, 2.0], [-1.0, 1.0]), [[0.0, 1.0], [2.0, 3.0], [5.0, 4.0]])
    pts = np.column_stack([np.clip(s, -2.0, 2.0), np.clip(c, -1.0, 1.0)])
    np.testing.assert_allclose(got("map.y"), grid(pts), rtol=1e-13, atol=1e-14)
    # rate limiter: y_k = y_{k-1} + clip(u_k - y_{k-1}, falling dt, rising dt), y_{-1} = 0
    y, want = 0.0, np.empty_like(s)
    for k, u in enumerate(s):
        y = y + min(max(u - y, -3.0 * dt), 1.5 * dt)
        want[k] = y
    np.testing.assert_allclose(got("rate.y"), want, rtol=0, atol=1e-12)
    # variable delay: the input's samples, linearly interpolated at t - tau(t), 0 before t = tau
    tau = 0.25 + 0.1 * c
    back = t - np.clip(tau, dt, 0.5)
    want = np.where(back < 0.0, 0.0, np.interp(back, t, s))
    np.testing.assert_allclose(got("late.y"), want, rtol=0, atol=1e-12)
    # x[k+1] = 0.9 x[k] + 0.1 u[k] sampled every 10 steps, y = x, held between the samples
    hits = np.arange(0, len(t), 10)
    _, yd, _ = signal.dlsim(([[0.9]], [[0.1]], [[1.0]], [[0.0]], 0.01), s[hits])
    np.testing.assert_allclose(got("filt.y"), np.repeat(yd[:, 0], 10)[: len(t)], rtol=1e-13, atol=1e-15)


def test_the_backends_agree_on_every_signal(runs):
    py, nb = runs["python"], runs["numba"]
    for name, a in py.signals.items():
        np.testing.assert_allclose(nb[name], a, rtol=1e-12, atol=1e-13, err_msg=name)
