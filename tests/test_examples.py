"""The newcomer examples in diagrams/examples/ run and match answers computed independently:
the closed-form step response of a mass-spring-damper, scipy's solve_ivp on hand-written
equations of the saturated PID loop, and the exact discretisation of the multirate loop."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

from runner.api import simulate

EXAMPLES = Path(__file__).resolve().parents[1] / "diagrams" / "examples"


def test_mass_spring_damper_matches_closed_form():
    res = simulate(EXAMPLES / "msd.yaml")
    t, x = res.t, res["x.y"][:, 0]
    m, c, k, force = 2.0, 0.8, 30.0, 1.0
    wn = math.sqrt(k / m)
    zeta = c / (2.0 * math.sqrt(k * m))
    wd = wn * math.sqrt(1.0 - zeta**2)
    exact = (
        force
        / k
        * (1.0 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1.0 - zeta**2) * np.sin(wd * t)))
    )
    assert np.max(np.abs(x - exact)) < 1e-9  # RK4 at 1 ms: global error ~ (wn dt)^4
    assert abs(res["v.y"][-1, 0] - np.gradient(exact, t)[-1]) < 1e-4


def _pid_loop(t, s):
    """y'' + 3 y' + 2 y = u, u = clip(8 e + 4 int(e) + (e - xd) / 0.05, -5, 5), xd' = (e - xd) / 0.05."""
    y, ydot, ie, xd = s
    e = 1.0 - y
    u = min(max(8.0 * e + 4.0 * ie + (e - xd) / 0.05, -5.0), 5.0)
    return [ydot, u - 3.0 * ydot - 2.0 * y, e, (e - xd) / 0.05]


def test_pid_loop_matches_solve_ivp_and_settles():
    res = simulate(EXAMPLES / "pid_tf.yaml")
    t, y, u = res.t, res["plant.y"][:, 0], res["sat.y"][:, 0]
    ref = solve_ivp(
        _pid_loop,
        (0.0, t[-1]),
        [0.0, 0.0, 0.0, 0.0],
        t_eval=t,
        method="LSODA",
        rtol=1e-11,
        atol=1e-12,
        max_step=0.01,
    )
    assert np.max(np.abs(y - ref.y[0])) < 1e-6
    assert np.any(u >= 5.0) and np.all(np.abs(u) <= 5.0)  # the limit is reached and holds
    assert abs(y[-1] - 1.0) < 1e-3  # integral action: no steady-state error
    assert abs(u[-1] - 2.0) < 1e-2  # the plant's DC gain is 1/2


def test_multirate_matches_exact_discretisation():
    res = simulate(EXAMPLES / "multirate.yaml")
    t, y, ys, u = res.t, res["plant.y"][:, 0], res["sensor.y"][:, 0], res["hold.y"][:, 0]
    period, tau, gain = 0.05, 0.5, 0.1
    a = math.exp(-period / tau)
    n = round(20.0 / period) + 2  # 20 s: past the run, for the convergence check
    yk, xk = np.zeros(n), np.zeros(n)
    for k in range(n - 1):  # y at the hits under a held u; x the integral controller's state
        yk[k + 1] = a * yk[k] + (1.0 - a) * xk[k]
        xk[k + 1] = xk[k] + gain * (1.0 - yk[k])

    def y_exact(when):
        k = np.floor(when / period + 1e-9).astype(int)
        return xk[k] + (yk[k] - xk[k]) * np.exp(-(when - k * period) / tau)

    k = np.floor(t / period + 1e-9).astype(int)
    assert np.max(np.abs(u - xk[k])) < 1e-9
    assert np.max(np.abs(y - y_exact(t))) < 1e-9
    sensed_at = np.floor(t / 0.01 + 1e-9) * 0.01  # the 10 ms sensor holds its last sample
    assert np.max(np.abs(ys - y_exact(sensed_at))) < 1e-9
    assert abs(y_exact(np.array([20.0]))[0] - 1.0) < 1e-3  # the loop converges to r = 1
