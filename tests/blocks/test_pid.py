"""pid: u = sat(Kp (b r - y) + xi + Kd N (c r - y - xd)), xi' = Ki (r - y) [+ anti-windup], xd' = N (c r - y - xd).

References: hand values of the equations at a point; closed forms of the open-loop response to a
ramp setpoint (RK4 is exact on the polynomial integral, and its error on e^(-N t) is bounded from
its series); the loop of diagrams/examples/pid_tf.yaml built from generic blocks, and the same
closed loop written by hand here and solved by scipy's solve_ivp, for each anti-windup mode.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from pydantic import ValidationError
from scipy.integrate import solve_ivp

from runner.api import simulate
from runner.testing import der, make, namespace, out

EXAMPLES = Path(__file__).resolve().parents[2] / "diagrams" / "examples"


def test_output_and_derivatives_at_a_point():
    g = dict(Kp=2.0, Ki=3.0, Kd=0.1, N=10.0, b=0.5, c=0.0, Kb=4.0)
    x, u = (0.3, -0.1), (1.0, 0.2)  # xi, xd; r, y
    v = 2.0 * (0.5 * 1.0 - 0.2) + 0.3 + 0.1 * 10.0 * (0.0 - 0.2 + 0.1)  # = 0.8
    pid = make("pid", **g)
    assert pid.states == ("xi", "xd") and pid.feedthrough_of("u") == frozenset({"r", "y"})
    assert out(pid, 0.0, x, u)[0] == pytest.approx(v, rel=1e-15)
    assert der(pid, 0.0, x, u) == pytest.approx((3.0 * 0.8, 10.0 * (-0.2 + 0.1)), rel=1e-15)
    lim = dict(g, u_min=-0.5, u_max=0.6)
    assert out(make("pid", **lim), 0.0, x, u)[0] == 0.6
    assert der(make("pid", **lim, anti_windup="none"), 0.0, x, u)[0] == pytest.approx(2.4, rel=1e-15)
    back = der(make("pid", **lim, anti_windup="back_calculation"), 0.0, x, u)[0]
    assert back == pytest.approx(3.0 * 0.8 + 4.0 * (0.6 - v), rel=1e-15)
    assert der(make("pid", **lim, anti_windup="clamping"), 0.0, x, u)[0] == 0.0  # above u_max, Ki e > 0
    assert der(make("pid", **lim, anti_windup="clamping"), 0.0, x, (0.1, 0.2))[0] < 0.0  # e < 0: integrates
    assert make("pid", i0=0.7).initial_state(namespace(make("pid", i0=0.7))) == (0.7, 0.0)


def _open_loop(params, slope, y0, t_end=1.0):
    return {
        "name": "pid_open",
        "sim": {"t_end": t_end, "dt": 1e-3, "solver": "rk4"},
        "blocks": {
            "r": {"type": "ramp", "params": {"slope": slope}},
            "y": {"type": "constant", "params": {"value": y0}},
            "ctrl": {"type": "pid", "params": params},
        },
        "connections": [{"from": "r.y", "to": "ctrl.r"}, {"from": "y.y", "to": "ctrl.y"}],
    }


def test_open_loop_ramp_matches_the_closed_form_with_weights_and_i0():
    """r = s t, y = y0: u = Kp (b s t - y0) + i0 + Ki (s t^2 / 2 - y0 t) + Kd (c s (1 - e^-Nt) - N y0 e^-Nt)."""
    Kp, Ki, Kd, N, b, c, i0, s, y0 = 2.0, 3.0, 0.5, 20.0, 0.4, 0.7, 0.25, 1.5, 0.3
    prm = dict(Kp=Kp, Ki=Ki, Kd=Kd, N=N, b=b, c=c, i0=i0)
    res = simulate(_open_loop(prm, s, y0))
    t, u = res.t, res["ctrl.u"][:, 0]
    decay = np.exp(-N * t)
    exact = (
        Kp * (b * s * t - y0)
        + i0
        + Ki * (s * t**2 / 2 - y0 * t)
        + Kd * (c * s * (1 - decay) - N * y0 * decay)
    )
    # xi is a quadratic in t and xd's forced part linear: RK4 is exact on both. What is left is xd's
    # transient (c s / N + y0) e^-Nt, which RK4 steps by its factor R(h) = 1 - h + h^2/2 - h^3/6 +
    # h^4/24 (h = N dt) instead of e^-h: off by |R^k - e^-kh| after k steps
    h = N * 1e-3
    k = np.arange(len(t))
    rk4 = 1 - h + h**2 / 2 - h**3 / 6 + h**4 / 24
    bound = Kd * (N * abs(y0) + c * s) * np.max(np.abs(rk4**k - np.exp(-h * k))) + 1e-12
    assert np.max(np.abs(u - exact)) <= bound
    lim = simulate(_open_loop(dict(prm, u_min=-0.2, u_max=1.0), s, y0))["ctrl.u"][:, 0]
    np.testing.assert_allclose(lim, np.clip(u, -0.2, 1.0), rtol=0, atol=1e-15)  # limits: a clip of u


def _pid_tf_loop(t, s):
    """pid_tf.yaml by hand: y'' + 3 y' + 2 y = u, u = clip(8 e + xi + 20 (e - xd), -5, 5), xi' = 4 e, xd' = 20 (e - xd)."""
    y, ydot, xi, xd = s
    e = 1.0 - y
    u = min(max(8.0 * e + xi + 20.0 * (e - xd), -5.0), 5.0)
    return [ydot, u - 3.0 * ydot - 2.0 * y, 4.0 * e, 20.0 * (e - xd)]


def test_pid_block_example_reproduces_pid_tf_and_solve_ivp():
    blk = simulate(EXAMPLES / "pid_block.yaml")
    gen = simulate(EXAMPLES / "pid_tf.yaml")
    np.testing.assert_array_equal(blk.t, gen.t)
    y = blk["plant.y"][:, 0]
    # the same equations, summed in another order and another state scaling: rounding apart
    assert np.max(np.abs(y - gen["plant.y"][:, 0])) <= 1e-12
    assert np.max(np.abs(blk["ctrl.u"][:, 0] - gen["sat.y"][:, 0])) <= 1e-12 * 5.0
    ref = solve_ivp(
        _pid_tf_loop,
        (0.0, blk.t[-1]),
        [0.0] * 4,
        t_eval=blk.t,
        method="LSODA",
        rtol=1e-11,
        atol=1e-12,
        max_step=0.01,
    )
    assert np.max(np.abs(y - ref.y[0])) < 1e-6  # as tests/test_examples.py checks pid_tf
    assert abs(y[-1] - 1.0) < 1e-3 and np.any(blk["ctrl.u"][:, 0] == 5.0)


# -- the anti-windup modes in a loop that starts saturated -----------------------------------------
G = dict(Kp=6.0, Ki=1.5, Kd=0.5, N=20.0, b=0.6, c=0.3, u_min=-2.5, u_max=2.5, Kb=2.0)


def _loop(mode, refs=(1.0, -1.0), t_end=10.0):
    """pid on P(s) = 1 / (s^2 + 3 s + 2), r a step to each of ``refs`` (a sweep: upper and lower limit)."""
    return {
        "name": "pid_aw",
        "sim": {"t_end": t_end, "dt": 1e-3, "solver": "rk4"},
        "blocks": {
            "ref": {"type": "step", "params": {"t0": 0.0, "after": refs[0]}},
            "ctrl": {"type": "pid", "params": dict(G, anti_windup=mode)},
            "plant": {"type": "transfer_function", "params": {"num": [1.0], "den": [1.0, 3.0, 2.0]}},
        },
        "connections": [
            {"from": "ref.y", "to": "ctrl.r"},
            {"from": "plant.y", "to": "ctrl.y"},
            {"from": "ctrl.u", "to": "plant.u"},
        ],
        "sweep": {"mode": "grid", "params": {"ref.after": list(refs)}},
    }


def _v(s, r):
    y, _, xi, xd = s
    return G["Kp"] * (G["b"] * r - y) + xi + G["Kd"] * G["N"] * (G["c"] * r - y - xd)


def _rhs(r, mode, held=False):
    """The loop by hand: y'' + 3 y' + 2 y = u, u = clip(v), the integral per anti-windup mode."""

    def f(t, s):
        y, ydot, xi, xd = s
        v = _v(s, r)
        u = min(max(v, G["u_min"]), G["u_max"])
        dxi = G["Ki"] * (r - y)
        if mode == "back_calculation":
            dxi += G["Kb"] * (u - v)
        if held:
            dxi = 0.0
        return [ydot, u - 3.0 * ydot - 2.0 * y, dxi, G["N"] * (G["c"] * r - y - xd)]

    return f


TIGHT = dict(method="DOP853", rtol=1e-12, atol=1e-13, dense_output=True)


@pytest.mark.parametrize("mode", ["none", "back_calculation"])
def test_anti_windup_none_and_back_calculation_match_solve_ivp(mode):
    res = simulate(_loop(mode))
    t = res.t
    peaks = []
    for i, r in enumerate((1.0, -1.0)):
        ref = solve_ivp(_rhs(r, mode), (0.0, t[-1]), [0.0] * 4, t_eval=t, max_step=0.01, **TIGHT)
        y = res["plant.y"][:, i]
        # RK4 at 1 ms on a loop whose right-hand side has kinks where u leaves its limits
        assert np.max(np.abs(y - ref.y[0])) < 1e-7
        u_ref = np.clip(_v(ref.y, r), G["u_min"], G["u_max"])
        assert np.max(np.abs(res["ctrl.u"][:, i] - u_ref)) < 1e-6
        assert np.max(np.abs(res["ctrl.u"][:, i])) == 2.5  # the loop does saturate
        peaks.append(np.max(r * y))
    assert peaks[0] == pytest.approx(peaks[1], rel=1e-12)  # the two limits, symmetric
    if mode == "back_calculation":  # the correction matters: far from the loop without it
        plain = solve_ivp(_rhs(1.0, "none"), (0.0, t[-1]), [0.0] * 4, t_eval=t, max_step=0.01, **TIGHT)
        assert np.max(np.abs(res["plant.y"][:, 0] - plain.y[0])) > 1e-2


def test_anti_windup_clamping_matches_solve_ivp_through_its_switch():
    """Clamped (xi held) from t = 0 while v > u_max and e > 0, then free; solve_ivp finds the switch
    as an event. The runner meets the switch within a step (the stages of that step disagree on
    the mode), which changes xi by at most Ki |e| dt; that error then moves y by at most that
    times sup |h|, h the response of y to a unit step of xi in the unlimited loop (found here)."""
    res = simulate(_loop("clamping"))
    t = res.t
    dt = t[1] - t[0]
    unlimited = dict(G, u_min=-np.inf, u_max=np.inf)

    def free_linear(tt, s):  # the unlimited loop at r = 0: the response to an offset of xi
        y, ydot, xi, xd = s
        v = unlimited["Kp"] * -y + xi + G["Kd"] * G["N"] * (-y - xd)
        return [ydot, v - 3.0 * ydot - 2.0 * y, -G["Ki"] * y, G["N"] * (-y - xd)]

    h = solve_ivp(free_linear, (0.0, t[-1]), [0.0, 0.0, 1.0, 0.0], t_eval=t, **TIGHT).y[0]
    for i, r in enumerate((1.0, -1.0)):
        limit = G["u_max"] if r > 0 else G["u_min"]
        leave = lambda tt, s: _v(s, r) - limit  # noqa: E731
        leave.terminal = True
        a = solve_ivp(_rhs(r, "none", held=True), (0.0, t[-1]), [0.0] * 4, events=leave, **TIGHT)
        ts, s1 = a.t_events[0][0], a.y_events[0][0]
        before = t[t < ts]
        assert np.all(r * (r - a.sol(before)[0]) > 0) and np.all(r * (_v(a.sol(before), r) - limit) >= 0)
        b = solve_ivp(_rhs(r, "none"), (ts, t[-1]), s1, **TIGHT)
        after = t[t > ts]
        v_after = _v(b.sol(after), r)
        assert np.all((v_after < G["u_max"]) & (v_after > G["u_min"]))  # one switch: free from ts on
        ref = np.where(t < ts, a.sol(np.minimum(t, ts))[0], b.sol(np.maximum(t, ts))[0])
        e_switch = abs(r - s1[0])
        bound = G["Ki"] * e_switch * dt * np.max(np.abs(h)) + 1e-7
        y = res["plant.y"][:, i]
        assert np.max(np.abs(y - ref)) <= bound
        none = simulate(_loop("none", refs=(r,)))["plant.y"][:, 0]
        assert np.max(np.abs(none - ref)) > 100 * bound  # clamping changes the answer by far more


def test_a_sweep_over_the_modes_gives_each_single_run():
    d = _loop("none", refs=(1.0,), t_end=2.0)
    modes = ["none", "back_calculation", "clamping"]
    d["sweep"] = {"mode": "grid", "params": {"ctrl.anti_windup": modes, "ctrl.Kp": [6.0, 3.0]}}
    swept = simulate(d)
    for i, (mode, kp) in enumerate((m, k) for m in modes for k in (6.0, 3.0)):
        single = _loop(mode, refs=(1.0,), t_end=2.0)
        single["blocks"]["ctrl"]["params"]["Kp"] = kp
        one = simulate(single)
        np.testing.assert_allclose(swept["plant.y"][:, i], one["plant.y"][:, 0], rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize(
    "bad, match",
    [
        (dict(u_min=1.0, u_max=0.0), "must not exceed"),
        (dict(N=0.0), "greater than 0"),
        (dict(anti_windup="conditional"), "anti_windup"),
        (dict(Kb=-1.0), "greater than or equal"),
    ],
)
def test_bad_parameters_are_refused(bad, match):
    with pytest.raises(ValidationError, match=match):
        make("pid", **bad)
